"""The figure-eight task (eq. 57) as a task object: the tracking task of
:class:`rowbot_env.envs.tracking_task.TrackingTask` on the figure eight's configuration.
Its single environment runs on the core's Python floats."""

from __future__ import annotations

from typing import Any

from rowbot_env.envs.tracking_task import TrackingTask
from rowbot_env.simulation.config import figure_eight_config


class FigureEightTask(TrackingTask):
    """``RowBot/FigureEight-v0``'s task for N robots (see
    :class:`rowbot_env.tasks.figure_eight.figure_eight_env.FigureEightEnv`): the
    configuration of :func:`rowbot_env.simulation.config.figure_eight_config` (any
    trajectory of :mod:`rowbot_env.simulation.trajectories`, eq. 57 by default); the
    reference, the observation, the reward and the ends are the tracking core's."""

    @staticmethod
    def default_config() -> dict[str, Any]:
        return figure_eight_config()
