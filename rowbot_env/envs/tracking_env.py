"""The single environment of every task: one robot, the task object's one-robot path
(:mod:`rowbot_env.envs.tracking_task`)."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rowbot_env.envs.tracking_task import (
    TrackingTask,
    command_space,
    episode_steps,
    render_frame,
)
from rowbot_env.simulation.config import TaskConfig

__all__ = ["RESET_OPTIONS", "TaskAttributes", "TrackingEnv", "check_render_mode",
           "check_reset_options", "command_space", "episode_steps", "render_frame"]

RESET_OPTIONS = ("state",)
"""Keys accepted in ``reset(options=...)``."""


def check_render_mode(render_mode: str | None, valid: list[str]) -> str | None:
    """``render_mode`` if it is ``None`` or one of ``valid``, else ``ValueError``."""
    if render_mode is not None and render_mode not in valid:
        raise ValueError(f"render_mode must be None or one of {valid}, got {render_mode!r}")
    return render_mode


def check_reset_options(options: dict[str, Any] | None, valid: tuple[str, ...]) -> dict[str, Any]:
    """``options`` as a dict, ``ValueError`` for one that is not a dict or has an unknown
    key."""
    if options is not None and not isinstance(options, dict):
        raise ValueError(f"reset options must be None or a dict with keys {list(valid)}, "
                         f"got {options!r}")
    options = dict(options or {})
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ValueError(f"reset options {unknown} are unknown; valid options: {list(valid)}")
    if "state" in options and options["state"] is None:  # given, so honoured or refused
        raise ValueError("options['state'] must be the start state [x, y, psi, u, omega] "
                         "(one per env for a vector env); leave the key out for a start "
                         "drawn from the seeded generator, got None")
    return options



class TaskAttributes:
    """What a tracking environment (single or vector) declares, read from the task
    object it composes (:attr:`tracking_task`): baseline controllers read ``dt``, ``a``,
    ``command_limit`` and ``observation_layout``."""

    tracking_task: TrackingTask

    @property
    def task(self) -> TaskConfig:
        """The resolved configuration (:class:`rowbot_env.simulation.config.TaskConfig`)."""
        return self.tracking_task.task

    @property
    def core(self) -> Any:
        """The robots (:class:`rowbot_env.simulation.core.TrackingCore`)."""
        return self.tracking_task.core

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.task.dt

    @property
    def a(self) -> float:
        """Distance from the wheel axle to the controlled point h [m]."""
        return self.task.a

    @property
    def command_limit(self) -> tuple[float, float]:
        """Saturation of the commands ``(|u_ref| max [m/s], |omega_ref| max [rad/s])``."""
        return self.task.command_limit

    @property
    def config(self) -> dict[str, Any]:
        """The whole resolved configuration as one dict, accepted back by ``gym.make``."""
        return self.tracking_task.config

    @property
    def trajectory(self) -> Any:
        return self.task.trajectory


class TrackingEnv(TaskAttributes, gym.Env[np.ndarray, np.ndarray]):
    """Base class: one differential-drive robot (eq. 1) tracking a reference h_d(t).

    The one rule of every task's single environment: a subclass names its task's class
    (:attr:`task_class`, a :class:`rowbot_env.envs.tracking_task.TrackingTask`) and
    documents it; this class makes ``task_class(config, num_envs=1, single=True)``
    (:attr:`tracking_task`) and runs its one-robot path. Every key of the task's
    :meth:`default_config` is a keyword of ``gym.make``; an unknown keyword raises
    ``TypeError``.
    """

    task_class: type[TrackingTask] = TrackingTask
    metadata: dict[str, Any] = {  # noqa: RUF012  (Gymnasium's convention; instances copy it)
        "render_modes": ["human", "rgb_array"], "render_fps": 20}

    @classmethod
    def default_config(cls) -> dict[str, Any]:
        """The task's keywords with their defaults (:attr:`task_class`'s)."""
        return cls.task_class.default_config()

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.tracking_task = self.task_class(config, num_envs=1, single=True)
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.task.dt))}
        self.action_space = command_space(self.task)
        self.observation_layout = self.tracking_task.layout
        self.observation_space = self.observation_layout.space()
        self._path: list[tuple[float, float]] = []
        self._window: Any = None
        self._needs_reset = True

    CONFIGURED_PLANT_KEYWORDS = TrackingTask.CONFIGURED_PLANT_KEYWORDS
    """The ``gym.make`` keywords :meth:`configure_plant` takes."""

    def configure_plant(self, **keywords: Any) -> None:
        """Make this environment the one ``gym.make(id, **config, **keywords)`` would
        make, without building it: ``keywords`` among :data:`CONFIGURED_PLANT_KEYWORDS`
        (the robot, its motor controller and the start spread), checked as ``gym.make``
        checks them (``TypeError`` for another keyword, ``ValueError`` for a bad value;
        nothing changes then). ``dynamics`` without ``accel_limit`` replaces the
        configured acceleration limit, and the other way round. :attr:`config` and
        :attr:`task` then say the new robot, which runs from the next step (call it
        between episodes: the next ``reset`` draws its start with the new spread); the
        domain randomisation keywords keep their values, and ``info`` carries ``plant``
        exactly when it would in the environment ``gym.make`` builds. The task does the
        work (:meth:`rowbot_env.envs.tracking_task.TrackingTask.configure_plant`; the row
        crop's builds its route again when the acceleration limits change).
        (:class:`rowbot_agents.plants.RandomPlant` sets its plants through this.)"""
        self.tracking_task.configure_plant(**keywords)

    # --------------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = check_reset_options(options, RESET_OPTIONS)
        obs, info = self.tracking_task.reset_one(self.np_random, options.get("state"))
        self._needs_reset = False
        if self.render_mode is not None:
            self._path = [self._position()]
            if self.render_mode == "human":
                self.render()
        return obs, info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        result = self.tracking_task.step_one(action)
        if self.render_mode is not None:
            self._path.append(self._position())
            if self.render_mode == "human":
                self.render()
        return result

    # ------------------------------------------------------------------- rendering
    def _position(self) -> tuple[float, float]:
        x, y = self.tracking_task.positions()[0].tolist()
        return x, y

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to "
                            f"gym.make (valid: {self.metadata['render_modes']})")
            return None
        frame = self.tracking_task.frame(0, self._path)
        if self.render_mode == "rgb_array":
            return frame
        import matplotlib.pyplot as plt  # only for human mode

        if self._window is None:
            plt.ion()
            fig, ax = plt.subplots(figsize=(5, 5))
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame))
        fig, image = self._window
        image.set_data(frame)
        fig.canvas.draw_idle()
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
