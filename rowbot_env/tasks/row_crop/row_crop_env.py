"""``RowBot/RowCrop-v0`` and ``-v1``: follow the crop rows, turn at the headland, put the nozzles on
every weed. The vector environment holds the task for N robots on the one simulation
core; the single environment is that vector environment with one robot, so the two
share every line of the task (and the vector env equals N single envs)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from gymnasium.vector.utils import batch_space

from rowbot_env.simulation.config import DYNAMICS_PRESETS, figure_eight_config, resolve_config
from rowbot_env.simulation.core import SAFE_STATE, check_scalar_action, info_dict
from rowbot_env.envs.tracking_env import TaskAttributes, check_render_mode, check_reset_options
from rowbot_env.envs.vector_env import TrackingVectorEnv
from rowbot_env.simulation.observation import Field, ObservationLayout
from rowbot_env.rendering.frames import draw_field_scene
from rowbot_env.tasks.row_crop.route import DriveLimits
from rowbot_env.tasks.row_crop.realities import INFO_KEYS, RowCropState, build_spec, rowcrop_config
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


class RowCropVectorEnv(TrackingVectorEnv):
    """``RowBot/RowCrop-v0`` for N robots at once; see :class:`RowCropEnv` for the task
    and :class:`rowbot_env.envs.vector_env.TrackingVectorEnv` for the vector API."""

    def __init__(self, num_envs: int = 1, **kwargs: Any) -> None:
        """The arguments of :class:`rowbot_env.envs.vector_env.TrackingVectorEnv`."""
        super().__init__(num_envs, **kwargs)
        self.observation_layout = ObservationLayout(self.task.preview_steps, ROWCROP_FIELDS,
                                                    frame=self.task.observation_frame)
        self.single_observation_space = self.observation_layout.space()
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.rowcrop = RowCropState(self.field_spec, self.num_envs, self.task.dt, self.task.a,
                                    self.task.max_error, self.observation_layout.size)
        self.core.report_plant = True  # theta changes within the episode (the tank)
        self._nominal_plant = self.task.model.plant(1, self.task.dt).columns

    def _resolve(self, config: dict[str, Any]) -> Any:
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
        self.field_spec = build_spec(cfg, limits)
        steps = cfg["episode_steps"]
        if steps is None:
            steps = math.ceil(self.field_spec.route.duration_s / base.dt - 1e-9) + END_MARGIN_STEPS
        extra = {k: cfg[k] for k in rowcrop_config()}
        return dataclasses.replace(base, trajectory=self.field_spec.route, episode_steps=steps,
                                   extra=extra)

    @property
    def config(self) -> dict[str, Any]:
        """The whole resolved configuration, accepted back by ``gym.make``."""
        return {k: v for k, v in self.task.as_dict().items() if k not in TRACKING_ONLY}

    @property
    def route(self) -> Any:
        """The route (:class:`rowbot_env.tasks.row_crop.route.RowRoute`)."""
        return self.field_spec.route

    # ------------------------------------------------------------ task extensions
    def _start_episodes(self, index: np.ndarray, starts: np.ndarray) -> None:
        """Robots ``index`` start an episode at ``starts`` ``(k, 5)``, their plants
        drawn if the task randomises them: the tank refilled (the configured plant
        again, else the drawn one), then the weeds and the GNSS error from their
        generators (:meth:`rowbot_env.tasks.row_crop.realities.RowCropState.reset`)."""
        core = self.core
        if not self.task.plants.enabled:  # the tank refilled: the configured plant again
            core.write_plant(np.repeat(self._nominal_plant, len(index), axis=1), index)
        self.rowcrop.reset(index, self._rngs, starts, core.plant.columns)

    def _task_reset(self, index: np.ndarray) -> None:
        """After a reset of robots ``index`` outside a step (``reset()``, a ``SAME_STEP``
        autoreset): their task state, observation and info."""
        core = self.core
        self._start_episodes(index, core.state_block[:, index].T)
        rows, row_of = core.reference_rows(core.steps)
        self.rowcrop.observe(index, core.state_block, np.vstack(core.command),
                             core.diverged.astype(np.float64), rows, row_of, SAFE_STATE,
                             self.task.observation_frame == "body")

    def _advance(self, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                      np.ndarray, np.ndarray | None]:
        """The step of every robot in one compiled call
        (:meth:`rowbot_env.tasks.row_crop.realities.RowCropState.step`: the plant of the
        period, RK4 of eq. 1, the accounting, the measurement, the observation, reward
        and ends); the robots that finished last step (``NEXT_STEP``) start an episode
        instead, their starts, plants, weeds and GNSS errors drawn first (in that order,
        from each robot's generator). ``(obs, rewards, terminated, truncated, resets)``
        as :meth:`rowbot_env.envs.vector_env.TrackingVectorEnv._advance`."""
        core = self.core
        reset = resets = None
        if self.autoreset_mode is AutoresetMode.NEXT_STEP and self._autoreset.any():
            resets = np.flatnonzero(self._autoreset)
            starts = core.initial_states(self._starting_rngs(resets))
            self._draw_plants(resets)
            self._start_episodes(resets, starts)
            reset = (resets, starts)
        obs, rewards, terminated, truncated = self.rowcrop.step(
            core, commands.T, reset, self._episode_steps, self._rngs)
        return obs, rewards, terminated, truncated, resets

    def _task_observation(self, obs: np.ndarray) -> np.ndarray:
        """The observation from the measured pose (the RTK-GNSS errors on h and psi:
        position error, heading, preview points) with the row-crop fields appended,
        as the last step or reset computed it."""
        return self.rowcrop.obs

    def _task_info(self, info: dict[str, Any]) -> dict[str, Any]:
        return {**info, **self.rowcrop.info}

    # ------------------------------------------------------------------- rendering
    def render(self) -> tuple[np.ndarray, ...] | None:
        """One ``rgb_array`` frame per robot: field, rows, weeds (orange ahead, dark green
        treated, red missed), the route, the travelled path and the robot with its
        wheels and nozzle array, a legend and a labelled 1 m scale bar
        (:func:`rowbot_env.rendering.frames.draw_field_scene`)."""
        if self.render_mode is None:
            return None
        state = self.core.state_array()
        nozzles = self.rowcrop.nozzles
        return tuple(draw_field_scene(
            self.field_spec.field, self.field_spec.route.polyline(), self._paths[i], state[i], self.task.a,
            self.field_spec.track_width, self.field_spec.nozzle_width, nozzles.xy[i][nozzles.valid[i]],
            nozzles.treated[i][nozzles.valid[i]], nozzles.passed[i][nozzles.valid[i]])
            for i in range(self.num_envs))


class RowCropEnv(TaskAttributes, gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    The task the paper's robot exists for (sec. I): a differential-drive field robot
    (eq. 1, the paper's theta, the "slow" motor controller) drives along the crop rows
    of a field at a working speed, turns at the headland into the next row, and sprays
    weeds with a drop-on-demand nozzle array only slightly wider than the row, while it
    gets lighter as the tank empties (theta changes through eq. 2). The reference
    h_d(t) is the route (:class:`rowbot_env.tasks.row_crop.route.RowRoute`: row centre lines joined by
    continuous-curvature U-turns, speed lowered in the turns within the command and
    acceleration limits), so every tracking controller runs on it unchanged.

    The field's realities are on by default (see :mod:`rowbot_env.tasks.row_crop.realities`): the tank
    (30 kg of 150 kg used over the route), a slow drift of delta_u, delta_omega and the
    lateral slip (eq. 3), bumps, and RTK-GNSS errors of about 1 cm and 5 mrad on the
    observation (never on the true state in ``info``). Set ``tank_kg``,
    ``drift_u_std``, ``drift_omega_std``, ``slip_std``, ``bump_rate_hz``,
    ``gnss_position_std``, ``gnss_heading_std`` to 0 for the clean task; ``slope_rad``
    adds a lateral slope.

    ## Action Space

    As ``RowBot/FigureEight-v0``: ``[u_ref (m/s), omega_ref (rad/s)]`` in the command box.

    ## Observation Space

    The figure eight's layout (its fields measured through the RTK-GNSS errors) followed
    by ``row_lateral_error`` [m] and ``spraying`` [-]: ``Box(-inf, inf, (14 + 2 K,),
    float32)``; the slices are in ``env.unwrapped.observation_layout``. On ``-v1`` the
    tracking fields are those of ``RowBot/FigureEight-v1`` (body frame, heading relative
    to the reference), so the observation is the same on a field turned or moved
    anywhere; ``row_lateral_error`` and ``spraying`` are the same on both.

    ## Rewards

    The figure eight's tracking reward ``exp(-e / e_s) - effort`` (e from h_d(t)) plus
    ``reward_weed_weight`` (1.0) per weed treated in the step minus
    ``reward_damage_weight`` (5.0) per wheel entering a crop row.

    ## Starting State

    At the start of row 0, h within ``start_position_std`` (0.02 m) and the heading
    within ``start_heading_std`` (0.03 rad) of the route, at rest; the weeds (Poisson,
    ``weed_density`` per m^2 in a ``weed_band_width`` band along each row) drawn from
    the same seeded generator, as the drift, the bumps and the GNSS errors.

    ## Episode End

    Terminated when the last row is done (the route's end), or early when h leaves the
    field (``field_margin`` beyond its edges), the tracking error passes ``max_error``
    (1.0 m) or the state diverges. Truncated ``END_MARGIN_STEPS`` after the route's end
    (``episode_steps``, derived from the route: nothing to compute when the field
    changes).

    ## Info

    The tracking info of the figure eight (true state, reference, command, plant, ...)
    and ``weeds_total``, ``weeds_passed``, ``weeds_treated``, ``weeds_missed``,
    ``crop_damage`` (events so far), ``row`` (-1 in the headland), ``lateral_error``
    (true signed offset from the row centre in a row, 0 in the headland), ``spraying``,
    ``mass_kg``, the drop-on-demand spraying's ``weeds_detected``, ``weeds_hit``,
    ``sprayed_area`` and ``broadcast_area`` [m^2] (so far;
    :class:`rowbot_env.tasks.row_crop.spray.DropOnDemand`, docs/herbicide.md) and
    ``is_success`` (True at the step that ends the route on the field; the key
    Stable-Baselines3's ``EvalCallback`` reads for its success rate).

    ## Arguments

    The tracking keywords of ``RowBot/FigureEight-v0`` except ``trajectory`` (the route
    is the task's) and :func:`rowbot_env.tasks.row_crop.realities.rowcrop_config`'s: ``field`` (None: 4
    rows of 10 m, 0.75 m apart, 2 m headland; a :class:`rowbot_env.CropField`; or a dict
    of ``CropField.regular`` keywords), ``field_seed``, ``working_speed``, ``turn``,
    the weeds, nozzle, wheels and realities, the reward weights, ``observation_frame``
    and ``wheel_row_clearance`` (None on -v0; 0.05 m on -v1: a field or track on which
    a wheel would drive within ``crop_half_width`` + 0.05 m of a row line, with h on a
    row's centre line, is refused with a message naming the track, the spacing and the
    valid tracks; the default field and track pass).

    ## Version History

    * Both versions: the info gained the drop-on-demand spraying's counts (issue 17:
      ``weeds_detected``, ``weeds_hit``, ``sprayed_area``, ``broadcast_area``; keywords
      ``nozzle_count``, ``detector_look_ahead``, ``detection_rate``,
      ``detector_latency_s``, ``latency_compensation``, ``spray_margin``). No new
      version: observation, reward, dynamics and episode end are unchanged, and at the
      default ``detection_rate`` of 1 (and at 0) the detector draws nothing, so every
      seed gives the episode it gave before (tested against ``detection_rate=0``). A
      rate strictly between 0 and 1 draws one uniform per weed at reset, after the
      weeds and the GNSS error: the weeds stay, the later draws (drift, bumps, GNSS) move.
    * v1: the observation is invariant to the field's orientation and position
      (``observation_frame="body"``, as ``RowBot/FigureEight-v1``; issue 17: the direct
      agents trained on -v0 failed at every heading but the ones they were trained at),
      and a field whose rows the wheels would drive on is refused
      (``wheel_row_clearance=0.05``; with the 1.0 m track and rows 0.5 m apart every
      controller damaged the crop 6 times a run, measured). Dynamics, reward, episode
      end and info unchanged: on the default field the baselines equivariant to rotations
      drive the same episodes as on -v0; eq. 8 is evaluated in the body frame
      (:class:`rowbot_baselines.kinematic.KinematicController`).
    * v0: kept registered and unchanged: the shipped agents were trained on it and see
      only its observation. Initial version. (The task now runs on compiled kernels with the same numbers:
      equal counts, rewards and true state on a recorded episode; the observation within
      one float32 ulp, since the GNSS error now enters the measured pose before the
      observation is rounded. Not a new version: no definition changed.)
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 20}  # noqa: RUF012

    @staticmethod
    def default_config() -> dict[str, Any]:
        return rowcrop_defaults()

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self._vector = RowCropVectorEnv(num_envs=1, render_mode=render_mode,
                                        autoreset_mode=AutoresetMode.DISABLED, **config)
        self.task = self._vector.task
        self.core = self._vector.core
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.task.dt))}
        self.action_space = self._vector.single_action_space
        self.observation_layout = self._vector.observation_layout
        self.observation_space = self._vector.single_observation_space
        self._command = np.zeros((2, 1))  # the step's command, written in place

    @property
    def np_random(self) -> np.random.Generator:
        """The robot's generator (the inner one-robot vector env's)."""
        return self._vector._rng(0)

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        self._vector._rngs[0] = self._np_random = value

    @property
    def config(self) -> dict[str, Any]:
        return self._vector.config

    @property
    def route(self) -> Any:
        return self._vector.route

    @property
    def rowcrop(self) -> RowCropState:
        return self._vector.rowcrop

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[np.ndarray, dict[str, Any]]:
        options = check_reset_options(options, ("state",))
        if "state" in options:
            # checked as the figure eight does: 5 finite numbers, not the inner (1, 5)
            options = {"state": np.array([float_vector("options['state']", options["state"], 5)])}
        obs, info = self._vector.reset(seed=None if seed is None else [seed], options=options)
        self._np_random = self._vector._rng(0)  # the generator of this episode (gym.Env)
        self._np_random_seed = self._vector._seeds[0]
        return obs[0], _first(info)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        vector = self._vector
        if vector._needs_reset:
            raise RuntimeError("call reset() before step()")
        # checked as the figure eight does (shape (2,)), not as the inner (1, 2) batch;
        # the one robot's step and info built directly (no batched masks to take apart)
        command = self._command
        command[0, 0], command[1, 0] = check_scalar_action(action)
        task = vector.rowcrop
        obs, reward, terminated, truncated = task.step(vector.core, command, None,
                                                       vector._episode_steps, vector._rngs)
        vector._record_paths(None)
        time, error, columns, diverged = vector.core.info_columns()
        info = info_dict(float(time[0]), float(error[0]), columns[:, 0], bool(diverged[0]))
        info.update(zip(INFO_KEYS, task.task_info[:, 0].tolist()))
        info["is_success"] = bool(task.success[0])
        return obs[0], float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def render(self) -> np.ndarray | None:
        frames = self._vector.render()
        return None if frames is None else frames[0]


def _first(info: dict[str, Any]) -> dict[str, Any]:
    """Robot 0's entries of a batched info, without the ``_key`` masks."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if key.startswith("_"):
            continue
        if isinstance(value, dict):
            out[key] = _first(value)
        else:
            item = value[0]
            out[key] = item.item() if isinstance(item, np.generic) else item
    return out


RowCropVectorEnv.single_env_class = RowCropEnv  # type: ignore[assignment]
