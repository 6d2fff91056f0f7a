"""The row-crop task as a task object (:class:`RowCropTask`): the configuration with its
field and route, the task's state of N robots (:class:`rowbot_env.tasks.row_crop.realities.RowCropState`:
weeds, nozzles, crop damage, tank, drift, GNSS), their starts and their step (one
compiled call for every robot), the observation, reward, ends, info and frames. The
single and the vector environment of :mod:`rowbot_env.tasks.row_crop.row_crop_env` both
run it."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np

from rowbot_env.envs.tracking_task import Generators, TrackingTask
from rowbot_env.rendering.frames import draw_field_scene
from rowbot_env.simulation.config import (
    DYNAMICS_PRESETS,
    TaskConfig,
    figure_eight_config,
    resolve_config,
)
from rowbot_env.simulation.core import SAFE_STATE, TrackingCore, info_dict
from rowbot_env.simulation.observation import Field, ObservationLayout
from rowbot_env.tasks.row_crop.realities import (
    INFO_KEYS,
    RowCropSpec,
    RowCropState,
    build_spec,
    rowcrop_config,
)
from rowbot_env.tasks.row_crop.route import DriveLimits
from rowbot_env.validation import float_vector

ROWCROP_FIELDS = (
    Field("row_lateral_error", 1, "m",
          "measured lateral offset of h from the centre line of the row it is in, left of "
          "the driving direction positive (0 in the headland)"),
    Field("spraying", 1, "-", "1 while the measured h is in a row (nozzles on), else 0"),
)
"""The fields the row-crop observation adds after the tracking layout."""
END_MARGIN_STEPS = 20
"""Truncation this many steps after the route's end (the episode terminates at it)."""
TRACKING_ONLY = ("trajectory", "trajectory_kwargs")


def rowcrop_defaults() -> dict[str, Any]:
    """Default configuration of ``RowBot/RowCrop-v0``: the tracking keywords (without
    ``trajectory``: the route is the task's) and the row-crop keywords."""
    tracking = {k: v for k, v in figure_eight_config().items() if k not in TRACKING_ONLY}
    tracking.update({
        "dynamics": "slow",  # the paper's robot with its motor controller's saturation
        "start_position_std": 0.02,  # [m] the robot is placed at the row start
        "start_heading_std": 0.03,  # [rad]
        "max_error": 1.0,  # [m] from h_d(t), as the figure eight
    })
    return {**tracking, **rowcrop_config()}


class RowCropTask(TrackingTask):
    """``RowBot/RowCrop-v0``'s task for N robots (see
    :class:`rowbot_env.tasks.row_crop.row_crop_env.RowCropEnv` for what it is): the
    tracking task on the route, with the task's state beside the core
    (:attr:`rowcrop`). Its single environment runs a batch of one robot (the compiled
    step is the task's, for any N).

    Attributes:
        field_spec: the checked row-crop keywords, the field and the route
            (:class:`rowbot_env.tasks.row_crop.realities.RowCropSpec`).
        rowcrop: the task's state of the robots
            (:class:`rowbot_env.tasks.row_crop.realities.RowCropState`).
    """

    SCALAR_SINGLE = False

    @staticmethod
    def default_config() -> dict[str, Any]:
        return rowcrop_defaults()

    def __init__(self, config: dict[str, Any], num_envs: int = 1, single: bool = False,
                 integrator: str = "auto") -> None:
        super().__init__(config, num_envs, single, integrator)
        self._task_state()

    def _task_state(self) -> None:
        """The observation layout, the task's state and the refill plant of the
        configuration (at construction, and after the route changed)."""
        task = self.task
        self.layout = ObservationLayout(task.preview_steps, ROWCROP_FIELDS,
                                        frame=task.observation_frame)
        self.rowcrop = RowCropState(self.field_spec, self.num_envs, task.dt, task.a,
                                    task.max_error, self.layout.size)
        self.core.report_plant = True  # theta changes within the episode (the tank)
        self._nominal_plant = task.model.plant(1, task.dt).columns

    # ---------------------------------------------------------------- configuration
    def resolve(self, config: dict[str, Any]) -> TaskConfig:
        """The checked configuration; keeps its field and route as :attr:`field_spec`."""
        cfg, base, limits = self._tracking(config)
        spec = build_spec(cfg, limits)
        task = self._on_route(cfg, base, spec)
        self.field_spec, self._limits = spec, limits
        self._steps_keyword = cfg["episode_steps"]  # None: derived from the route
        return task

    @staticmethod
    def _tracking(config: dict[str, Any]) -> tuple[dict[str, Any], TaskConfig, DriveLimits]:
        """``(keywords, the tracking configuration without the route, the limits the
        route keeps)`` of ``config``; ``TypeError`` for an unknown keyword."""
        defaults = rowcrop_defaults()
        unknown = sorted(set(config) - set(defaults))
        if unknown:
            hint = " (the route is the task's own)" if set(unknown) & set(TRACKING_ONLY) else ""
            raise TypeError(f"unknown configuration keyword(s) {unknown}{hint}; valid "
                            f"keywords: {sorted(defaults)}")
        cfg = {**defaults, **config}
        tracking = {k: v for k, v in cfg.items() if k in figure_eight_config()}
        base = resolve_config(figure_eight_config(), tracking)
        accel = base.model.accel_limit or DYNAMICS_PRESETS["slow"]
        assert accel is not None  # the "slow" preset has limits
        u_max, omega_max = base.command_limit
        limits = DriveLimits(speed=u_max, yaw_rate=omega_max, accel=accel[0],
                             yaw_accel=accel[1], a=base.a)
        return cfg, base, limits

    @staticmethod
    def _on_route(cfg: dict[str, Any], base: TaskConfig, spec: RowCropSpec) -> TaskConfig:
        """The tracking configuration ``base`` on the route of ``spec``, truncated
        :data:`END_MARGIN_STEPS` after its end unless ``episode_steps`` is given."""
        steps = cfg["episode_steps"]
        if steps is None:
            steps = math.ceil(spec.route.duration_s / base.dt - 1e-9) + END_MARGIN_STEPS
        extra = {k: cfg[k] for k in rowcrop_config()}
        return dataclasses.replace(base, trajectory=spec.route, episode_steps=steps,
                                   extra=extra)

    @property
    def config(self) -> dict[str, Any]:
        return {k: v for k, v in self.task.as_dict().items() if k not in TRACKING_ONLY}

    def configure_plant(self, **keywords: Any) -> None:
        """As :meth:`rowbot_env.envs.tracking_task.TrackingTask.configure_plant`. The
        route keeps the acceleration limits of the dynamics (the speed in the turns), so
        a robot with other limits gets the route ``gym.make`` builds for them: then the
        route, the core and the task's state are built again (between episodes nothing
        else holds them). The tank refills to the new robot at every reset."""
        config = self.plant_keywords(**keywords)
        config["episode_steps"] = self._steps_keyword  # not the old route's, if derived
        cfg, base, limits = self._tracking(config)
        if limits == self._limits:  # the same route: only the robot changes
            task = dataclasses.replace(self.task, **{
                name: getattr(base, name) for name in TrackingCore.CONFIGURED_PLANT_FIELDS})
            self.core.configure_plant(task)
            self.core.report_plant = True
            self.task = task
            self._nominal_plant = task.model.plant(1, task.dt).columns
            return
        spec = build_spec(cfg, limits)
        self.task = self._on_route(cfg, base, spec)
        self.field_spec, self._limits = spec, limits
        self.core = TrackingCore(self.task, self.num_envs, integrator=self._integrator)
        self._task_state()

    # ------------------------------------------------------------------- episodes
    def draw_starts(self, index: np.ndarray, rngs: Generators) -> np.ndarray:
        """As :meth:`rowbot_env.envs.tracking_task.TrackingTask.draw_starts` (the same
        draws and numbers), in one compiled call over the robots
        (:func:`rowbot_env.tasks.row_crop.row_crop_kernels.draw_starts`) from the typed
        list of generators the task's other compiled calls draw from."""
        from rowbot_env.tasks.row_crop.row_crop_kernels import draw_starts

        index = np.asarray(index, dtype=np.intp).reshape(-1)
        starts = np.empty((len(index), 5))
        if len(index):
            mean, std = self.core.start_distribution()
            draw_starts(self.rowcrop.generators(rngs, index), index, mean, std, starts)
        return starts

    def _start_episodes(self, index: np.ndarray, starts: np.ndarray) -> None:
        """Robots ``index`` start an episode at ``starts`` ``(k, 5)``, their plants
        drawn if the task randomises them: the tank refilled (the configured plant
        again, else the drawn one), then the weeds and the GNSS error from their
        generators (:meth:`rowbot_env.tasks.row_crop.realities.RowCropState.reset`)."""
        core = self.core
        if not self.task.plants.enabled:  # the tank refilled: the configured plant again
            core.write_plant(np.repeat(self._nominal_plant, len(index), axis=1), index)
        self.rowcrop.reset(index, self.rngs, starts, core.plant.columns)
        if self.field_spec.payload_change == "fills":  # the robot starts light (eq. 2)
            block = core.plant.columns[:, index].copy()
            block[:6] *= self.rowcrop.start_scale
            core.write_plant(block, index)

    def reset(self, index: np.ndarray | None, starts: Any, rngs: Generators,
              checked: bool = True) -> None:
        """As :meth:`rowbot_env.envs.tracking_task.TrackingTask.reset`, then the task's
        state of robots ``index``, their observation and info."""
        super().reset(index, starts, rngs, checked)
        core = self.core
        every = np.arange(self.num_envs) if index is None else index
        self._start_episodes(every, core.state_block[:, every].T)
        rows, row_of = core.reference_rows(core.steps)
        self.rowcrop.observe(every, core.state_block, np.vstack(core.command),
                             core.diverged.astype(np.float64), rows, row_of, SAFE_STATE,
                             self.task.observation_frame == "body")

    def step(self, command: np.ndarray, resets: np.ndarray | None, episode_steps: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every robot's step in one compiled call
        (:meth:`rowbot_env.tasks.row_crop.realities.RowCropState.step`: the plant of the
        period, RK4 of eq. 1, the accounting, the measurement, the observation, reward
        and ends); robots ``resets`` start an episode instead, their starts, plants,
        weeds and GNSS errors drawn first (in that order, from each robot's generator)."""
        reset = None
        if resets is not None:
            starts = self.draw_starts(resets, self.rngs)
            self.draw_plants(resets)
            self._start_episodes(resets, starts)
            reset = (resets, starts)
        return self.rowcrop.step(self.core, command, reset, episode_steps, self.rngs)

    def observation(self) -> np.ndarray:
        """The observation from the measured pose (the RTK-GNSS errors on h and psi:
        position error, heading, preview points) with the row-crop fields appended,
        as the last step or reset computed it."""
        return self.rowcrop.obs

    def batch_info(self, columns: tuple[Any, Any, np.ndarray, Any]) -> dict[str, Any]:
        return {**info_dict(*columns), **self.rowcrop.info}

    # ------------------------------------------------------------------ one robot
    def info_one(self) -> dict[str, Any]:
        """The single environment's info of the last step or reset."""
        time, error, columns, diverged = self.core.info_columns()
        info = info_dict(float(time[0]), float(error[0]), columns[:, 0], bool(diverged[0]))
        rowcrop = self.rowcrop
        info.update(zip(INFO_KEYS, rowcrop.task_info[:, 0].tolist()))
        info["is_success"] = bool(rowcrop.success[0])
        return info

    def reset_one(self, rng: np.random.Generator, start: Any = None
                  ) -> tuple[np.ndarray, dict[str, Any]]:
        if start is None:
            start = self.draw_starts(np.zeros(1, dtype=np.intp), [rng])[0]
        else:  # checked as the figure eight does: 5 finite numbers
            start = float_vector("options['state']", start, 5)
        self.reset(None, [start], [rng])
        return self.rowcrop.obs[0], self.info_one()

    def step_one(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The single environment's step: the compiled step of the one robot
        (:meth:`rowbot_env.tasks.row_crop.realities.RowCropState.step_one`)."""
        # checked as the figure eight does (shape (2,)), not as a (1, 2) batch; the one
        # robot's step and info built directly (no batched masks to take apart)
        return self.rowcrop.step_one(self.core, action, self.task.episode_steps, self.rngs)

    # ------------------------------------------------------------------ rendering
    def frame(self, i: int, path: Any) -> np.ndarray:
        """Robot ``i``'s frame: field, rows, weeds (orange ahead, dark green treated, red
        missed), the route, the travelled path and the robot with its wheels and nozzle
        array, a legend and a labelled 1 m scale bar
        (:func:`rowbot_env.rendering.frames.draw_field_scene`)."""
        spec, nozzles = self.field_spec, self.rowcrop.nozzles
        valid = nozzles.valid[i]
        return draw_field_scene(
            spec.field, spec.route.polyline(), path, self.core.state_array()[i], self.task.a,
            spec.track_width, spec.nozzle_width, nozzles.xy[i][valid], nozzles.treated[i][valid],
            nozzles.passed[i][valid])
