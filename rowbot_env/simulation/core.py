"""The one simulation core shared by every environment and the vector environment.

:class:`TrackingCore` holds N robots tracking one reference: their states (eq. 1), the
clock, the last applied command; it steps them with the formulas of
:mod:`rowbot_env.simulation.dynamics`, reads the reference, and builds the observation,
the reward and the info (:mod:`rowbot_env.simulation.tracking_outputs`). Those formulas
are plain scalar Python functions, written once; two paths call them:

* :class:`OneRobotCore` (the single environment, ``scalar=True``): on Python floats, as
  they are; the model's parameters are floats kept between steps, and everything stays
  floats until the observation and the info arrays are built, once per step.
* :class:`BatchCore` (the vector environment): one call per step (and per reset) of the
  compiled loop :func:`rowbot_env.simulation.compiled_batch.step_outputs`, which inlines
  the same functions (``numba.extending.register_jitable``) and runs every robot's
  command clip, RK4 of eq. 1 and outputs while its numbers are in registers.

Speed notes (see ``docs/throughput.md``, "One back-end"):

* the robots' parameters are run-time arrays (:class:`rowbot_env.simulation.dynamics.Plant`): a
  new theta, acceleration limit or delta per robot at any step costs no compile.
* a robot whose state turns non-finite or runs away (:data:`RUNAWAY_LIMITS`) ends its
  episode (``terminated``, ``info["diverged"]``) with a finite observation and reward.
* both: the reference only depends on the step count (t = steps * dt), so the core
  tabulates it on the control-step grid (:class:`ReferenceTable`) and reads rows
  instead of evaluating 4 (1 + K) sines per robot per step; a robot past the table gets
  rows evaluated for its steps, read by the same compiled loop. A next-step autoreset
  writes the starts inside the step's one call; after a partial reset (a same-step
  autoreset) only the reset robots are evaluated again.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
from typing import Any

import numpy as np

from rowbot_env.simulation.config import TaskConfig
from rowbot_env.simulation.dynamics import (
    RUNAWAY_POSITION_M,
    RUNAWAY_SPEED_M_S,
    RUNAWAY_YAW_RATE_RAD_S,
    STEP_ROWS,
    Integrator,
    bounded,
    clip,
    healthy,
    make_integrator,
    rk4,
)
from rowbot_env.simulation.observation import ObservationLayout
from rowbot_env.simulation.tracking_outputs import reward as reward_of
from rowbot_env.simulation.tracking_outputs import tracking_outputs
from rowbot_env.simulation.trajectories import Trajectory
from rowbot_env.validation import bounded_vector, real_array

TABLE_MAX_STEPS = 1 << 16
"""Longest tabulated reference of a batch [control steps]: 65536 rows of 6 + 2 K float64
(8 MB at K = 5); robots past it evaluate the trajectory directly."""
SCALAR_TABLE_MAX_STEPS = 1 << 14
"""The same for one robot (2 MB at K = 5, 819 s at the default dt); kept small because a
``SyncVectorEnv`` holds one table per sub-environment."""


def reference_row(trajectory: Trajectory, t: Any, offsets: Sequence[float],
                  scalar: bool) -> list[Any]:
    """``[x, y, vx, vy, ax, ay]`` of h_d(t) followed by the preview positions
    ``h_d(t + offset)`` (x, y per offset): floats for ``scalar``, else arrays like ``t``."""
    evaluate = trajectory.evaluate_scalar if scalar else trajectory.evaluate
    row = list(evaluate(t))
    for offset in offsets:
        p = evaluate(t + offset)
        row.append(p[0])
        row.append(p[1])
    return row


class ReferenceTable:
    """The rows of :func:`reference_row` at t = n dt for the steps n = 0, 1, ..., computed
    on first use and kept: the reference only depends on the step count, so every episode
    after the first reads it instead of evaluating 1 + K points of the trajectory per
    step. The trajectory must be a function of time only, as every
    :class:`rowbot_env.Trajectory` is.

    ``scalar``: :meth:`row` of one step gives ``6 + 2 K`` floats, evaluated with the
    trajectory's ``evaluate_scalar`` (the single environment's numbers, bit for bit).
    Otherwise :meth:`rows` of an array of steps gives the ``(6 + 2K, n)`` block, from
    ``evaluate`` on NumPy arrays, filled in blocks into :attr:`table` ``(L, 6 + 2K)``
    (row n: step n), which the compiled vector step reads directly.
    """

    def __init__(self, trajectory: Trajectory, dt: float, offsets: Sequence[float],
                 scalar: bool) -> None:
        self.trajectory = trajectory
        self.dt = dt
        self.offsets = tuple(offsets)
        self.width = 6 + 2 * len(self.offsets)
        self.max_steps = SCALAR_TABLE_MAX_STEPS if scalar else TABLE_MAX_STEPS
        self._flat = array("d")  # scalar: row n at [n * width, (n + 1) * width)
        self.table = np.empty((0, self.width))  # batched: row n is step n

    def row(self, step: int) -> Sequence[float]:
        width = self.width
        start = step * width
        flat = self._flat
        if start < len(flat):
            return flat[start:start + width]
        row = reference_row(self.trajectory, step * self.dt, self.offsets, scalar=True)
        if start == len(flat) and step < self.max_steps:
            flat.extend(row)
        return row

    def _compute(self, steps: np.ndarray) -> np.ndarray:
        t = steps * self.dt  # the same product as TrackingCore.time
        row = reference_row(self.trajectory, t, self.offsets, scalar=False)
        return np.stack([np.broadcast_to(np.asarray(v, dtype=np.float64), t.shape) for v in row])

    def covers(self, top: int) -> bool:
        """Make :attr:`table` hold steps ``0..top``; False if ``top`` is past
        :attr:`max_steps` (those steps are evaluated directly by :meth:`rows`)."""
        size = len(self.table)
        if top < size:
            return True
        if top >= self.max_steps:
            return False
        new_size = min(self.max_steps, max(top + 1, 2 * size, 1024))
        self.table = np.concatenate([self.table, self._compute(np.arange(size, new_size)).T])
        return True

    def rows(self, steps: np.ndarray) -> np.ndarray:
        """The ``(6 + 2K, n)`` rows of the robots at ``steps``."""
        if steps.size and not self.covers(int(steps.max())):
            return self._compute(steps)
        return np.take(self.table, steps, axis=0).T


RUNAWAY_LIMITS = {"position_m": RUNAWAY_POSITION_M, "speed_m_s": RUNAWAY_SPEED_M_S,
                  "yaw_rate_rad_s": RUNAWAY_YAW_RATE_RAD_S}
"""A state past any of these (|x| or |y|, |u|, |omega|) or a non-finite one has diverged
(:func:`rowbot_env.simulation.dynamics.healthy`): its episode terminates with ``info["diverged"] =
True``."""
MAX_START_HEADING_RAD = 1e6
"""[rad] largest |psi| of a given start (an unwrapped heading; float64 keeps it to 1e-10
rad)."""
START_BOUNDS = (("x", RUNAWAY_POSITION_M, " m"), ("y", RUNAWAY_POSITION_M, " m"),
                ("psi", MAX_START_HEADING_RAD, " rad"), ("u", RUNAWAY_SPEED_M_S, " m/s"),
                ("omega", RUNAWAY_YAW_RATE_RAD_S, " rad/s"))
"""Bounds of a start given to :meth:`TrackingCore.reset`: a start past the runaway limits
would have diverged before its first step (issue 19: a reset state of 1e200)."""
SAFE_STATE = 1e6
"""The bound of a diverged robot's state as its outputs see it (NaN as 0,
:func:`rowbot_env.simulation.dynamics.bounded`)."""


MAX_NUM_ENVS = 1 << 20
"""The most robots of one core (issue 19: ``num_envs=10**9`` asked 97 GiB)."""


class TrackingCore:
    """N robots of one task.

    Arguments:
        config: the resolved task configuration.
        num_envs: number of robots N.
        scalar: hold one robot as Python floats (faster for N = 1).
        integrator: batched only: ``"auto"`` (default) or ``"numba"``, both the compiled
            batch loop (:func:`rowbot_env.simulation.dynamics.make_integrator`).

    ``TrackingCore(...)`` makes a :class:`OneRobotCore` for ``scalar=True`` (the formulas
    called on Python floats) and a :class:`BatchCore` otherwise (one compiled call per
    step); this class holds what both share. The robots' parameters are :attr:`plant`
    (:class:`rowbot_env.simulation.dynamics.Plant`), the configuration's at first;
    :meth:`set_plant` changes them for some or all robots.
    """

    scalar: bool
    state: Any
    """The robots' states: 5 floats (one robot) or the 5 rows of a ``(5, N)`` block."""
    command: Any
    """The saturated command applied last: 2 floats or 2 rows of ``(2, N)``."""
    steps: Any
    """Control steps since each robot's reset: an int or ``(N,)``."""

    def __new__(cls, config: Any = None, num_envs: Any = 1, scalar: bool = False,
                integrator: str = "auto") -> TrackingCore:
        # TrackingCore(...) picks the path; a subclass (also when unpickled) is itself.
        if cls is TrackingCore:
            cls = OneRobotCore if scalar else BatchCore
        return super().__new__(cls)

    def __init__(self, config: TaskConfig, num_envs: int = 1, scalar: bool = False,
                 integrator: str = "auto") -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) \
                or not 1 <= num_envs <= MAX_NUM_ENVS:
            raise ValueError(f"num_envs must be an integer from 1 to {MAX_NUM_ENVS} (about "
                             f"100 bytes of state per robot), got {num_envs!r}")
        if scalar and num_envs != 1:
            raise ValueError(f"scalar=True needs num_envs=1, got num_envs={num_envs!r}")
        self.config = config
        self.trajectory = config.trajectory
        self.num_envs = int(num_envs)
        self.dt = config.dt
        self.plant = config.model.plant(self.num_envs, config.dt)
        self.report_plant = config.plants.enabled
        """Whether ``info`` carries ``plant``: when the plants are randomised or were
        changed (:meth:`set_plant`, :meth:`write_plant`, e.g. by the row-crop task)."""
        self.layout = ObservationLayout(config.preview_steps, frame=config.observation_frame)
        self._body_frame = config.observation_frame == "body"
        self._preview_offsets = tuple(k * config.preview_dt
                                      for k in range(1, config.preview_steps + 1))
        u_max, omega_max = config.command_limit
        self.command_limit = (u_max, omega_max)
        self._effort_scale = (0.5 * config.reward_effort_weight / (u_max * u_max),
                              0.5 * config.reward_effort_weight / (omega_max * omega_max))
        self._worst_reward = -config.reward_effort_weight  # tracking term 0, full effort
        self._neg_error_scale = -config.reward_error_scale  # e / -s == -e / s
        self._max_error = config.max_error
        self._table = ReferenceTable(self.trajectory, self.dt, self._preview_offsets,
                                     self.scalar)
        self._start: tuple[np.ndarray, np.ndarray] | None = None  # mean, std of x, y, psi
        # the last step's outputs (set by the subclass at every step and reset)
        self._heading: Any = None
        self._rows: Any = None
        self.tracking_error: Any = None
        self.reward: Any = None
        self.diverged: Any = None

    @property
    def model(self) -> Any:
        """The configuration's nominal robot (:class:`rowbot_env.RobotModel`)."""
        return self.config.model

    def set_plant(self, theta: Any = None, accel_limit: Any = None, disturbance: Any = None,
                  index: Any = None) -> None:
        """Change the parameters of robots ``index`` (default all) from the next step on:
        ``theta`` ``(n, 6)``, ``accel_limit`` ``(n, 2)`` (``inf`` for none),
        ``disturbance`` delta of eq. 3 ``(n, 5)``, each one row per robot or one row for
        all (:meth:`rowbot_env.simulation.dynamics.Plant.set`)."""
        self.plant.set(theta, accel_limit, disturbance, index)
        self.report_plant = True  # from now on info says which plant each robot has
        self._plant_changed()

    CONFIGURED_PLANT_FIELDS = ("model", "dynamics", "plants", "start_position_std",
                               "start_heading_std")
    """The fields of a :class:`TaskConfig` that :meth:`configure_plant` may change."""

    def configure_plant(self, config: TaskConfig) -> None:
        """Take the robot and the start spread of ``config``, a checked configuration
        that differs from :attr:`config` only in :data:`CONFIGURED_PLANT_FIELDS`
        (``ValueError`` naming any other field that differs): every robot gets
        ``config.model``'s plant (:meth:`set_plant`, the numbers of a core made with
        ``config``), the next starts are drawn with its ``start_position_std`` and
        ``start_heading_std``, and :attr:`report_plant` is ``config.plants.enabled``, as
        in a core made with ``config``. For a new robot between episodes."""
        import dataclasses

        other = [f.name for f in dataclasses.fields(config)
                 if f.name not in self.CONFIGURED_PLANT_FIELDS
                 and getattr(config, f.name) is not getattr(self.config, f.name)
                 and getattr(config, f.name) != getattr(self.config, f.name)]
        if other:
            raise ValueError(f"configure_plant() changes only {list(self.CONFIGURED_PLANT_FIELDS)}"
                             f"; the configuration also differs in {other}")
        model = config.model
        self.set_plant(theta=model.theta,
                       accel_limit=(math.inf, math.inf) if model.accel_limit is None
                       else model.accel_limit,
                       disturbance=model.disturbance or (0.0,) * 5)
        self.config = config
        self.report_plant = config.plants.enabled
        self._start = None  # drawn again with the new spread

    def write_plant(self, block: np.ndarray, index: Any = None) -> None:
        """:meth:`set_plant` without the checks, for parameters known valid: ``block``
        ``(13, n)`` (:meth:`rowbot_env.simulation.dynamics.Plant.write`)."""
        self.plant.write(slice(None) if index is None else index, block)
        self.report_plant = True
        self._plant_changed()

    def _plant_changed(self) -> None:
        """Called after the plant changed (the one-robot path keeps floats of it)."""

    # ------------------------------------------------------------------ time and state
    @property
    def time(self) -> Any:
        """Simulation time [s] (``steps * dt``, so it never accumulates round-off)."""
        return self.steps * self.dt

    @property
    def heading(self) -> Any:
        """``(cos psi, sin psi)`` of every robot (``(2, N)`` batched)."""
        return self._heading

    @property
    def reference(self) -> Any:
        """``(x, y, vx, vy, ax, ay)`` of the reference at the current time."""
        return self._rows[:6]

    @property
    def reference_table(self) -> ReferenceTable:
        """The tabulated reference (:class:`ReferenceTable`)."""
        return self._table

    def initial_state(self, rng: np.random.Generator) -> tuple[float, ...]:
        """A start drawn around the reference's start: h ~ N(h_d(0), start_position_std^2)
        per axis, psi ~ N(tangent heading, start_heading_std^2), at rest (u = omega = 0).
        Three normal draws from ``rng``, always (also with zero spread)."""
        return tuple(self.initial_states((rng,))[0].tolist())

    def start_distribution(self) -> tuple[np.ndarray, np.ndarray]:
        """``(mean, std)`` of a start's ``(x, y, psi)`` (:meth:`initial_state`): h_d(0)
        and the tangent heading, and the configured spreads."""
        if self._start is None:  # the trajectory is a function of time: evaluate once
            c = self.config
            x0, y0 = self.trajectory.evaluate_scalar(0.0)[:2]
            self._start = (np.array([x0, y0, self.trajectory.start_heading()]),
                           np.array([c.start_position_std, c.start_position_std,
                                     c.start_heading_std]))
        return self._start

    def initial_states(self, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """:meth:`initial_state` of one robot per generator, as a ``(len(rngs), 5)`` array
        (one draw call per generator, the arithmetic batched)."""
        mean, std = self.start_distribution()
        starts = np.zeros((len(rngs), 5))
        if len(rngs):
            draws = np.empty((len(rngs), 3))
            for i, rng in enumerate(rngs):
                rng.standard_normal(out=draws[i])  # the numbers of standard_normal(3)
            starts[:, :3] = mean + std * draws
        return starts

    def reset(self, starts: Sequence[Sequence[float]], index: Any = None,
              name: str = "options['state']") -> None:
        """Put robots at exact ``starts`` (one 5-vector each) at t = 0 with zero last
        command; ``index`` selects which robots in a batch (default all). Only the reset
        robots are evaluated again. ``ValueError`` naming ``name`` for a bad start."""
        rows = [bounded_vector(name if len(starts) == 1 else f"{name}[{k}]", s, START_BOUNDS)
                for k, s in enumerate(starts)]
        count = self.num_envs if index is None else len(np.atleast_1d(index))
        if len(rows) != count:
            raise ValueError(f"{name} must hold one start per reset robot ({count}), "
                             f"got {len(rows)}")
        self._reset_outside_a_step(index)
        self.reset_unchecked(rows, index)

    def _reset_outside_a_step(self, index: Any) -> None:
        """Called by :meth:`reset` before :meth:`reset_unchecked`."""

    # ------------------------------------- the interface, one body per path (subclasses)
    @property
    def substeps(self) -> Any:
        """RK4 sub-steps per control period: an int for one robot, ``(N,)`` batched."""
        raise NotImplementedError

    def state_array(self) -> np.ndarray:
        """True states ``[x, y, psi, u, omega]``: shape ``(5,)`` one robot, ``(N, 5)``."""
        raise NotImplementedError

    def reset_unchecked(self, starts: Any, index: Any = None) -> None:
        """:meth:`reset` without the checks, for starts the caller made (e.g. from
        :meth:`initial_state`): one row of 5 finite floats per reset robot."""
        raise NotImplementedError

    def step(self, command: Any, reset: tuple[np.ndarray, Any] | None = None) -> None:
        """Saturate ``command = (u_ref, omega_ref)`` to the command limits and advance
        every robot one control period (:meth:`BatchCore.step` for ``reset``)."""
        raise NotImplementedError

    def observation(self) -> np.ndarray:
        """The flat observation: shape ``(D,)`` one robot, ``(N, D)`` batched, float32."""
        raise NotImplementedError

    def terminated(self) -> Any:
        """True where the tracking error exceeds ``max_error`` or the robot diverged."""
        raise NotImplementedError

    def info_columns(self, index: Any = None) -> tuple[Any, Any, np.ndarray, Any]:
        """The numbers of :meth:`info` as ``(time, tracking_error, columns, diverged)``."""
        raise NotImplementedError

    def info(self, index: Any = None) -> dict[str, Any]:
        """``state``, ``reference`` (position, velocity, acceleration), ``tracking_error``
        [m], ``time`` [s], ``command`` (the saturated command applied last),
        ``diverged`` and, if :attr:`report_plant`, ``plant`` (theta, accel_limit,
        disturbance); batched, of the robots ``index`` (default all)."""
        return info_dict(*self.info_columns(index))



class OneRobotCore(TrackingCore):
    """One robot held as Python floats (the single environment): the formulas of
    :mod:`rowbot_env.simulation.dynamics` and :mod:`rowbot_env.simulation.tracking_outputs`
    called as they are; the model's parameters are floats kept between steps. Made by
    ``TrackingCore(config, scalar=True)``."""

    scalar = True

    def __init__(self, config: TaskConfig, num_envs: int = 1, scalar: bool = True,
                 integrator: str = "auto") -> None:
        super().__init__(config, num_envs, True, integrator)
        self.integrator: Integrator | None = None
        self._plant_changed()
        self.state: Any = (0.0,) * 5
        self.command: Any = (0.0, 0.0)
        self.steps: Any = 0
        self._evaluate()

    @property
    def substeps(self) -> int:
        """RK4 sub-steps per control period."""
        return int(self.plant.substeps[0])

    def _plant_changed(self) -> None:
        plant = self.plant
        self._rk4_arguments = plant.scalar_arguments()
        self._plant_row = tuple(plant.columns[:, 0].tolist())

    def state_array(self) -> np.ndarray:
        """The true state ``[x, y, psi, u, omega]``, shape ``(5,)``."""
        return np.array(self.state, dtype=np.float64)

    def reset_unchecked(self, starts: Any, index: Any = None) -> None:
        """:meth:`reset` without the checks: ``starts`` one row of 5 finite floats."""
        self.state, self.command, self.steps = tuple(starts[0]), (0.0, 0.0), 0
        self._evaluate()

    def step(self, command: Any, reset: tuple[np.ndarray, Any] | None = None) -> None:
        """Saturate ``command = (u_ref, omega_ref)`` to the command limits (as the motor
        controller does) and advance the robot one control period."""
        u_max, omega_max = self.command_limit
        self.command = (clip(command[0], -u_max, u_max),
                        clip(command[1], -omega_max, omega_max))
        try:
            self.state = rk4(*self.state, *self._heading, *self.command,
                             *self._rk4_arguments)  # type: ignore[call-arg]
        except (ValueError, OverflowError):  # math.cos(inf): the state ran away
            self.state = (math.nan,) * 5
        self.steps += 1
        self._evaluate()

    def _evaluate(self) -> None:
        """Reference, observation, tracking error, reward and divergence flag of the
        current state (a diverged robot's outputs are those of its state
        :func:`bounded`, its reward the worst a step can give)."""
        state = self.state
        self.diverged = diverged = not healthy(*state)
        if diverged:
            state = tuple(bounded(v, SAFE_STATE) for v in state)
        x, y, psi, u, w = state
        self._heading = c, s = math.cos(psi), math.sin(psi)
        cu, cw = self.command
        self._rows = rows = self._table.row(self.steps)
        self._obs_components = out = [0.0] * self.layout.size
        self.tracking_error, exponent = tracking_outputs(x, y, c, s, u, w, cu, cw, rows, out,
                                                         self._neg_error_scale,
                                                         self._body_frame)
        self.reward = (self._worst_reward if diverged
                       else reward_of(exponent, cu, cw, *self._effort_scale))

    def observation(self) -> np.ndarray:
        """The flat observation, shape ``(D,)``, float32."""
        return np.array(self._obs_components, dtype=np.float32)

    def terminated(self) -> Any:
        """True if the tracking error exceeds ``max_error`` or the robot diverged."""
        return self.diverged or not self.tracking_error <= self._max_error

    def info_columns(self, index: Any = None) -> tuple[Any, Any, np.ndarray, Any]:
        """The numbers of :meth:`info` as ``(time, tracking_error, columns, diverged)``,
        ``columns`` ``(13 or 26,)``: state, reference, command and, if
        :attr:`report_plant`, the plant (:data:`INFO_ROWS`)."""
        values = (*self.state, *self._rows[:6], *self.command)
        if self.report_plant:
            values += self._plant_row
        columns = np.array(values, dtype=np.float64)
        return self.steps * self.dt, self.tracking_error, columns, self.diverged


class BatchCore(TrackingCore):
    """N robots held as ``(k, N)`` float64 blocks: every step and every reset is one call
    of the compiled loop :func:`rowbot_env.simulation.compiled_batch.step_outputs` (the
    same scalar formulas as :class:`OneRobotCore`, inlined by Numba). Made by
    ``TrackingCore(config, num_envs, scalar=False)``."""

    scalar = False

    def __init__(self, config: TaskConfig, num_envs: int = 1, scalar: bool = False,
                 integrator: str = "auto") -> None:
        super().__init__(config, num_envs, False, integrator)
        self.integrator = make_integrator(integrator)  # checks Numba works, loudly
        from rowbot_env.simulation import compiled_batch

        self._step_outputs = compiled_batch.step_outputs
        self.plant.compiled_writes = True
        n = self.num_envs
        self._moving_all = np.ones(n, dtype=np.bool_)
        self._command_limit = np.array(self.command_limit, dtype=np.float64)
        self._heading = np.ones((2, n))  # read only for moving robots
        self._obs: np.ndarray = np.empty((n, self.layout.size), dtype=np.float32)
        self.reset_unchecked(np.zeros((n, 5)))

    @property
    def substeps(self) -> np.ndarray:
        """RK4 sub-steps per control period, ``(N,)``."""
        return self.plant.substeps

    @property
    def state_block(self) -> np.ndarray:
        """The true states as one ``(5, N)`` block (rows x, y, psi, u, omega)."""
        return self._state_block

    @property
    def state(self) -> tuple[np.ndarray, ...]:
        """The robots' states as the 5 rows (x, y, psi, u, omega) of :attr:`state_block`,
        ``(N,)`` views each."""
        return tuple(self._state_block)

    @property
    def command(self) -> tuple[np.ndarray, ...]:
        """The saturated commands applied last as 2 rows (u_ref, omega_ref), ``(N,)``
        views of one ``(2, N)`` block."""
        return tuple(self._command_block)

    def state_array(self) -> np.ndarray:
        """True states ``[x, y, psi, u, omega]``, shape ``(N, 5)``."""
        return self._state_block.T.copy()

    def _reset_outside_a_step(self, index: Any) -> None:
        if index is not None:
            # The last observation went out to a caller: write the reset into a copy.
            # (An autoreset, reset_unchecked within a step, writes into that step's own.)
            self._obs = self._obs.copy()

    def reference_rows(self, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, row_of)``: robot i's reference row is ``rows[row_of[i]]`` at
        ``steps[i]`` (the tabulated reference; rows evaluated directly past it)."""
        n = len(steps)
        table = self._table
        if table.covers(int(steps.max()) if n else 0):
            return table.table, steps
        return np.ascontiguousarray(table.rows(steps).T), np.arange(n)

    def new_outputs(self, n: int) -> tuple[np.ndarray, ...]:
        """Empty outputs of a compiled step of ``n`` robots: ``(out_state, out_command,
        obs, reference, error, reward)``."""
        return (np.empty((STEP_ROWS, n)), np.empty((2, n)),
                np.empty((n, self.layout.size), dtype=np.float32), np.empty((6, n)),
                np.empty(n), np.empty(n))

    @property
    def step_parameters(self) -> tuple[Any, ...]:
        """The compiled step's constant arguments after the plant's: ``(command limit,
        -e_s, effort_u, effort_w, worst reward, SAFE_STATE, body frame)``."""
        return (self._command_limit, self._neg_error_scale, *self._effort_scale,
                self._worst_reward, SAFE_STATE, self._body_frame)

    def _run(self, state: np.ndarray, command: np.ndarray, steps: np.ndarray,
             moving: np.ndarray) -> tuple[np.ndarray, ...]:
        """One call of the compiled loop for the robots of the columns given (all, or the
        robots reset outside a step: then none is ``moving`` and the plant's arrays are
        not read). Steps past the reference table read rows evaluated for them."""
        rows, row_of = self.reference_rows(steps)
        plant = self.plant
        outputs = self.new_outputs(state.shape[1])
        limit, neg_error_scale, effort_u, effort_w, worst, safe, body = self.step_parameters
        self._step_outputs(state, self._heading, command, limit, plant.coefficients,
                           plant.a, plant.substep_s, plant.substeps, moving, row_of, rows,
                           neg_error_scale, effort_u, effort_w, worst, safe, body, *outputs)
        return outputs

    def step_inputs(self, command: Any, reset: tuple[np.ndarray, Any] | None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(state, command, steps, moving)`` a compiled step starts from: the robots of
        ``reset = (index, starts)`` at their starts at step 0, not moving; the others
        moving to step + 1 under ``command`` ``(2, N)``."""
        n = self.num_envs
        if (type(command) is np.ndarray and command.shape == (2, n)
                and command.dtype == np.float64 and command.flags.c_contiguous
                and command.flags.writeable):
            block = command  # read by the compiled step, never written
        else:  # a new, writable C block (a read-only view: a second compiled variant)
            block = np.array(np.broadcast_to(command, (2, n)), dtype=np.float64, order="C")
        steps: np.ndarray = self.steps + 1
        state, moving = self._state_block, self._moving_all
        if reset is not None:
            index, starts = reset
            starts = np.asarray(starts, dtype=np.float64).reshape(-1, 5)
            state = state.copy()
            state[:, index] = starts.T
            steps[index] = 0
            moving = moving.copy()
            moving[index] = False
        return state, block, steps, moving

    def step(self, command: Any, reset: tuple[np.ndarray, Any] | None = None) -> None:
        """Saturate ``command`` (``(2, N)``: u_ref, omega_ref per robot) to the command
        limits (as the motor controller does) and advance every robot one control period.

        ``reset = (index, starts)`` puts robots ``index`` at ``starts`` (one row of 5
        finite floats each, e.g. from :meth:`initial_states`) at t = 0 instead of
        stepping them: the next-step autoreset of a vector environment, with the outputs
        evaluated in the same call for all robots."""
        state, block, steps, moving = self.step_inputs(command, reset)
        self.store(self._run(state, block, steps, moving), steps)

    def store(self, outputs: tuple[np.ndarray, ...], steps: np.ndarray) -> None:
        """Keep the outputs of a compiled step of all robots (:meth:`new_outputs`, filled)
        as this step's."""
        out_state, out_command, obs, reference, error, reward = outputs
        self._state_block = out_state[:5]
        self._command_block = out_command
        self.steps = steps
        self._heading = out_state[5:7]
        self._rows, self._obs = reference, obs
        self.tracking_error, self.reward = error, reward
        self.diverged = out_state[7] > 0.0

    def reset_unchecked(self, starts: Any, index: Any = None) -> None:
        """:meth:`reset` without the checks, for starts the caller made (e.g. from
        :meth:`initial_states`): one row of 5 finite floats per reset robot; only those
        robots are evaluated."""
        values = np.ascontiguousarray(np.asarray(starts, dtype=np.float64).reshape(-1, 5).T)
        count = values.shape[1]
        zero = np.zeros((2, count))
        steps = np.zeros(count, dtype=np.int64)
        outputs = self._run(values, zero, steps, np.zeros(count, dtype=np.bool_))
        if index is None:  # none moves: the state is the starts, the command zero
            self.store(outputs, steps)
            return
        out_state, _, obs, reference, error, reward = outputs
        idx = np.asarray(index, dtype=np.intp)
        self._state_block[:, idx] = values
        self._command_block[:, idx] = 0.0
        self.steps[idx] = 0
        # write the reset robots into this step's outputs (callers may hold the old ones)
        self._heading = self._heading.copy()
        self._heading[:, idx] = out_state[5:7]
        self._rows[:, idx] = reference
        self._obs[idx] = obs
        self.tracking_error = self.tracking_error.copy()
        self.reward = self.reward.copy()
        self.diverged = self.diverged.copy()
        self.tracking_error[idx] = error
        self.reward[idx] = reward
        self.diverged[idx] = out_state[7] > 0.0

    # ---------------------------------------------------------------------- outputs
    def observation(self) -> np.ndarray:
        """The flat observations, shape ``(N, D)``, float32: built once per step (and
        updated in place by a partial :meth:`reset` of that step); the next :meth:`step`
        makes a new one."""
        return self._obs

    def terminated(self) -> Any:
        """True where the tracking error exceeds ``max_error`` or the robot diverged."""
        return ~(self.tracking_error <= self._max_error) | self.diverged

    def info_columns(self, index: Any = None) -> tuple[Any, Any, np.ndarray, Any]:
        """The numbers of :meth:`info` of the robots ``index`` (default all) as ``(time,
        tracking_error, columns, diverged)``, ``columns`` ``(13 or 26, n)`` holding state,
        reference, command and, if :attr:`report_plant`, the plant (:data:`INFO_ROWS`;
        fresh arrays: a vector environment edits them for its autoresets)."""
        index = slice(None) if index is None else index
        columns = np.empty((INFO_ROWS if self.report_plant else 13, len(self.steps[index])))
        columns[0:5] = self._state_block[:, index]
        columns[5:11] = self._rows[:6, index]
        columns[11:13] = self._command_block[:, index]
        if self.report_plant:
            columns[13:26] = self.plant.columns[:, index]
        return (self.steps[index] * self.dt, np.array(self.tracking_error[index]), columns,
                np.array(self.diverged[index]))


INFO_ROWS = 26
"""Rows of :meth:`TrackingCore.info_columns`: state (5), reference position, velocity,
acceleration (6), command (2), theta (6), accel_limit (2), disturbance (5)."""


def info_dict(time: Any, tracking_error: Any, columns: np.ndarray,
              diverged: Any) -> dict[str, Any]:
    """The info of :meth:`TrackingCore.info` from :meth:`TrackingCore.info_columns`: its
    arrays are views of ``columns`` (one allocation instead of eight)."""
    if columns.ndim == 1:  # one robot: plain slices (the cheapest view)
        v = columns
        state, position, velocity, acceleration, command = (
            v[0:5], v[5:7], v[7:9], v[9:11], v[11:13])
        plant = (v[13:19], v[19:21], v[21:26]) if len(v) == INFO_ROWS else None
    else:  # (13 or 26, n): views of the (n, 13 or 26) transpose
        v = columns.T
        state, position, velocity, acceleration, command = (
            v[..., 0:5], v[..., 5:7], v[..., 7:9], v[..., 9:11], v[..., 11:13])
        plant = ((v[..., 13:19], v[..., 19:21], v[..., 21:26]) if v.shape[1] == INFO_ROWS
                 else None)
    info = {
        "time": time,
        "tracking_error": tracking_error,
        "state": state,
        "reference": {"position": position, "velocity": velocity,
                      "acceleration": acceleration},
        "command": command,
        "diverged": diverged,
    }
    if plant is not None:
        info["plant"] = {"theta": plant[0], "accel_limit": plant[1], "disturbance": plant[2]}
    return info


def check_action(action: Any, shape: tuple[int, ...], name: str = "action") -> np.ndarray:
    """Return ``action`` as a float64 array of ``shape`` with finite entries, else raise
    ``ValueError`` naming ``name``, the value and what is valid (strings, bytes, bools
    and dicts are not numbers here)."""
    arr = real_array(name, action, f"numbers [u_ref m/s, omega_ref rad/s] of shape {shape}")
    if arr.shape != shape:
        raise ValueError(f"{name} must have shape {shape} ([u_ref m/s, omega_ref rad/s]"
                         f"{' per env' if len(shape) > 1 else ''}), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite numbers [u_ref m/s, omega_ref rad/s], got {action!r}")
    return arr


def check_batch_action(action: Any, n: int, name: str = "actions") -> np.ndarray:
    """:func:`check_action` of a batch of ``n`` actions ``(n, 2)``, returned as the
    ``(2, n)`` C-contiguous float64 block the batched step reads
    (:meth:`BatchCore.step_inputs` takes it as it is). A float array of that shape is
    transposed and converted in one copy and its finiteness tested on the copy; anything
    else goes through :func:`check_action` (its ``ValueError`` naming ``name``). Why: the
    check's conversion and then the step's own transposed copy (through
    ``np.broadcast_to``) were two copies and about 30 us of a vector step of 1024
    robots; this is one copy and about 8 us, the same numbers."""
    if type(action) is np.ndarray and action.shape == (n, 2) and action.dtype.kind == "f":
        block = action.T.astype(np.float64, order="C")
        if np.isfinite(block).all():
            return block
    return np.ascontiguousarray(check_action(action, (n, 2), name=name).T)


def check_scalar_action(action: Any) -> tuple[float, float]:
    """Fast path of :func:`check_action` for one robot: two finite floats."""
    if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
        u_ref, omega_ref = float(action[0]), float(action[1])
        if math.isfinite(u_ref) and math.isfinite(omega_ref):
            return u_ref, omega_ref
    arr = check_action(action, (2,))
    return float(arr[0]), float(arr[1])
