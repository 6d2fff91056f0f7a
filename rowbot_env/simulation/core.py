"""The one simulation core shared by every environment and the vector environment.

:class:`TrackingCore` holds N robots tracking one reference: their states (eq. 1), the
clock, the last applied command; it steps them with :class:`rowbot_env.simulation.model.RobotModel`,
evaluates the reference, and builds the observation, the reward and the info. The
single environment runs it with N = 1 on Python floats (back-end ``SCALAR``), the vector
environment with N robots on NumPy arrays (back-end ``NUMPY``) or compiled by Numba: the
same source every way.

Speed notes (see ``docs/throughput.md``):

* one robot: everything stays Python floats until the observation and the info arrays
  are built, once per step; the model's parameters are closure constants.
* a batch on Numba: one compiled call per step runs every robot's RK4 of eq. 1 and its
  outputs (:func:`rowbot_env.simulation.dynamics.fused_kernel`; the observation written once in
  :mod:`rowbot_env.simulation.tracking_outputs`, the same numbers as the NumPy path). On NumPy (no Numba),
  the integrator and then :meth:`TrackingCore._outputs` on ``(k, N)`` blocks, ~1 us per
  NumPy call whatever N.
* the robots' parameters are run-time arrays (:class:`rowbot_env.simulation.dynamics.Plant`): a
  new theta, acceleration limit or delta per robot at any step costs no compile.
* a robot whose state turns non-finite or runs away (:data:`RUNAWAY_LIMITS`) ends its
  episode (``terminated``, ``info["diverged"]``) with a finite observation and reward.
* both: the reference only depends on the step count (t = steps * dt), so the core
  tabulates it on the control-step grid (:class:`ReferenceTable`) and reads rows
  instead of evaluating 4 (1 + K) sines per robot per step. A next-step autoreset
  writes the starts before the one evaluation of the step; after a partial reset (a
  same-step autoreset) only the reset robots are evaluated again.
"""

from __future__ import annotations

import math
from array import array
from collections.abc import Sequence
from typing import Any

import numpy as np

from rowbot_env.simulation.backends import NUMPY, SCALAR
from rowbot_env.simulation.dynamics import (
    RUNAWAY_POSITION_M,
    RUNAWAY_SPEED_M_S,
    RUNAWAY_YAW_RATE_RAD_S,
    STEP_ROWS,
    Integrator,
    NumbaIntegrator,
    compiled_plant_write,
    fused_kernel,
    healthy,
    make_integrator,
    rk4,
)
from rowbot_env.simulation.config import TaskConfig
from rowbot_env.simulation.observation import ObservationLayout
from rowbot_env.simulation.tracking_outputs import reward as reward_of
from rowbot_env.simulation.tracking_outputs import reward_numpy, tracking_outputs, tracking_outputs_numpy
from rowbot_env.simulation.trajectories import Trajectory
from rowbot_env.validation import float_vector, real_array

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
SAFE_STATE = 1e6
"""The bound of a diverged robot's state as its outputs see it (NaN as 0)."""
_SAFE = SAFE_STATE


class TrackingCore:
    """N robots of one task.

    Arguments:
        config: the resolved task configuration.
        num_envs: number of robots N.
        scalar: hold one robot as Python floats (faster for N = 1).
        integrator: batched only, how the RK4 of eq. 1 runs: ``"auto"`` (default)
            compiled by Numba if it works, else NumPy (with a warning); ``"numba"`` or
            ``"numpy"`` (:func:`rowbot_env.simulation.dynamics.make_integrator`).
            :attr:`integrator` says which runs.

    The robots' parameters are :attr:`plant` (:class:`rowbot_env.simulation.dynamics.Plant`),
    the configuration's at first; :meth:`set_plant` changes them for some or all robots.
    """

    def __init__(self, config: TaskConfig, num_envs: int = 1, scalar: bool = False,
                 integrator: str = "auto") -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if scalar and num_envs != 1:
            raise ValueError(f"scalar=True needs num_envs=1, got num_envs={num_envs!r}")
        self.config = config
        self.trajectory = config.trajectory
        self.num_envs = int(num_envs)
        self.scalar = scalar
        self.ops = SCALAR if scalar else NUMPY
        self.dt = config.dt
        self.plant = config.model.plant(self.num_envs, config.dt)
        self.report_plant = config.plants.enabled
        """Whether ``info`` carries ``plant``: when the plants are randomised or were
        changed (:meth:`set_plant`, :meth:`write_plant`, e.g. by the row-crop task)."""
        self._plant_changed()
        self.integrator: Integrator | None = None if scalar else make_integrator(integrator)
        # the last step's outputs (set by _store and _step_fused)
        self._heading: Any = None
        self._rows: Any = None
        self._obs: Any = None
        self._obs_components: Any = None
        # the compiled step with its outputs, when the batch runs on Numba
        self._fused = isinstance(self.integrator, NumbaIntegrator)
        if self._fused:
            fused_kernel(), compiled_plant_write()  # built here, looked up at each step
            self.plant.compiled_writes = True
        self._integrate_all = np.ones(self.num_envs, dtype=np.bool_)
        self.layout = ObservationLayout(config.preview_steps)
        self._preview_offsets = tuple(k * config.preview_dt
                                      for k in range(1, config.preview_steps + 1))
        u_max, omega_max = config.command_limit
        self.command_limit = (u_max, omega_max)
        self._command_low = np.array([[-u_max], [-omega_max]])  # batched clip, (2, 1)
        self._command_high = np.array([[u_max], [omega_max]])
        const = self.ops.constant
        self._effort_scale = (const(0.5 * config.reward_effort_weight / (u_max * u_max)),
                              const(0.5 * config.reward_effort_weight / (omega_max * omega_max)))
        self._worst_reward = -config.reward_effort_weight  # tracking term 0, full effort
        self._neg_error_scale = const(-config.reward_error_scale)  # e / -s == -e / s
        self._neg_error_scale_f = float(self._neg_error_scale)  # the kernel's
        self._max_error = config.max_error
        self._table = ReferenceTable(self.trajectory, self.dt, self._preview_offsets, scalar)
        self._start: tuple[np.ndarray, np.ndarray] | None = None  # mean, std of x, y, psi
        n = self.num_envs
        if scalar:
            self.state: Any = (0.0,) * 5
            self.command: Any = (0.0, 0.0)
            self.steps: Any = 0
        else:  # batched: state and command are the rows of (5, N) and (2, N) blocks
            self._set_state(np.zeros((5, n)))
            self.command = tuple(np.zeros((2, n)))
            self.steps = np.zeros(n, dtype=np.int64)
        self._store(self._outputs(self.state, self.command, self.steps))

    @property
    def model(self) -> Any:
        """The configuration's nominal robot (:class:`rowbot_env.RobotModel`)."""
        return self.config.model

    @property
    def substeps(self) -> Any:
        """RK4 sub-steps per control period: an int for one robot, ``(N,)`` batched."""
        return int(self.plant.substeps[0]) if self.scalar else self.plant.substeps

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
        plant = self.plant
        if self.scalar:
            self._rk4_arguments = plant.scalar_arguments()
            self._plant_row = tuple(plant.columns[:, 0].tolist())

    def _set_state(self, block: np.ndarray) -> None:
        self._state_block = block
        self.state = tuple(block)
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
    def state_block(self) -> np.ndarray:
        """Batched: the true states as one ``(5, N)`` block (rows x, y, psi, u, omega)."""
        return self._state_block

    @property
    def reference_table(self) -> ReferenceTable:
        """The tabulated reference (:class:`ReferenceTable`)."""
        return self._table

    def state_array(self) -> np.ndarray:
        """True states ``[x, y, psi, u, omega]``: shape ``(5,)`` scalar, ``(N, 5)`` batched."""
        return self._pack(self.state)

    def _pack(self, comps: Sequence[Any]) -> np.ndarray:
        if self.scalar:
            return np.array(comps, dtype=np.float64)
        return np.stack(comps, axis=-1)

    def initial_state(self, rng: np.random.Generator) -> tuple[float, ...]:
        """A start drawn around the reference's start: h ~ N(h_d(0), start_position_std^2)
        per axis, psi ~ N(tangent heading, start_heading_std^2), at rest (u = omega = 0).
        Three normal draws from ``rng``, always (also with zero spread)."""
        return tuple(self.initial_states((rng,))[0].tolist())

    def initial_states(self, rngs: Sequence[np.random.Generator]) -> np.ndarray:
        """:meth:`initial_state` of one robot per generator, as a ``(len(rngs), 5)`` array
        (one draw call per generator, the arithmetic batched)."""
        if self._start is None:  # the trajectory is a function of time: evaluate once
            c = self.config
            x0, y0 = self.trajectory.evaluate_scalar(0.0)[:2]
            self._start = (np.array([x0, y0, self.trajectory.start_heading()]),
                           np.array([c.start_position_std, c.start_position_std,
                                     c.start_heading_std]))
        mean, std = self._start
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
        rows = [float_vector(name, s, 5) for s in starts]
        count = self.num_envs if index is None else len(np.atleast_1d(index))
        if len(rows) != count:
            raise ValueError(f"{name} must hold one start per reset robot ({count}), "
                             f"got {len(rows)}")
        if not self.scalar and index is not None:
            # The last observation went out to a caller: write the reset into a copy.
            # (An autoreset, reset_unchecked within a step, writes into that step's own.)
            self._obs = self._obs.copy()
        self.reset_unchecked(rows, index)

    def reset_unchecked(self, starts: Any, index: Any = None) -> None:
        """:meth:`reset` without the checks, for starts the caller made (e.g. from
        :meth:`initial_state`): one row of 5 finite floats per reset robot."""
        if self.scalar:
            self.state, self.command, self.steps = tuple(starts[0]), (0.0, 0.0), 0
            self._store(self._outputs(self.state, self.command, self.steps))
            return
        values = np.asarray(starts, dtype=np.float64).reshape(-1, 5)
        if index is None:
            n = self.num_envs
            self._set_state(np.ascontiguousarray(values.T))
            self.command = tuple(np.zeros((2, n)))
            self.steps = np.zeros(n, dtype=np.int64)
            self._store(self._outputs(self.state, self.command, self.steps))
            return
        idx = np.asarray(index, dtype=np.intp)
        self._write_starts(values, idx)
        zero = np.zeros(len(idx))
        self._store(self._outputs(tuple(values.T), (zero, zero), self.steps[idx]), idx)

    def _write_starts(self, values: np.ndarray, index: np.ndarray) -> None:
        """Batched: robots ``index`` at the starts ``values`` (``(len(index), 5)``), step
        0, zero last command; the outputs are not evaluated."""
        for k in range(5):
            self.state[k][index] = values[:, k]
        for k in range(2):
            self.command[k][index] = 0.0
        self.steps[index] = 0

    # ------------------------------------------------------------------------- step
    def step(self, command: Sequence[Any] | np.ndarray, reset: tuple[np.ndarray, Any] | None = None) -> None:
        """Saturate ``command = (u_ref, omega_ref)`` to the command limits (as the motor
        controller does) and advance every robot one control period (batched,
        ``command`` may be a ``(2, N)`` array).

        ``reset = (index, starts)`` (batched only) puts robots ``index`` at ``starts``
        (one row of 5 finite floats each, e.g. from :meth:`initial_states`) at t = 0
        instead of stepping them: the next-step autoreset of a vector environment, with
        the outputs evaluated once for all robots."""
        if self.scalar:
            clip = self.ops.clip
            u_max, omega_max = self.command_limit
            self.command = (clip(command[0], -u_max, u_max),
                            clip(command[1], -omega_max, omega_max))
            try:
                self.state = rk4(*self.state, *self._heading, *self.command,
                                 *self._rk4_arguments)  # type: ignore[call-arg]
            except (ValueError, OverflowError):  # math.cos(inf): the state ran away
                self.state = (math.nan,) * 5
            self.steps += 1
            self._store(self._outputs(self.state, self.command, self.steps))
            return
        block = self.saturated(np.asarray(command))
        if self._fused and self._step_fused(block, reset):
            return
        self.command = tuple(block)
        assert self.integrator is not None  # batched
        with np.errstate(all="ignore"):  # a runaway robot is flagged, not warned about
            result = self.integrator.step(self._state_block, self._heading, block,
                                          self.plant)
        self._set_state(result[:5])
        self.steps = self.steps + 1
        if reset is not None:  # the arrays above are this step's own: write in place
            index, starts = reset
            starts = np.asarray(starts, dtype=np.float64).reshape(-1, 5)
            self._write_starts(starts, index)
            result[5, index], result[6, index] = np.cos(starts[:, 2]), np.sin(starts[:, 2])
            result[7, index] = ~healthy(*starts.T)
        self._store(self._outputs(self.state, self.command, self.steps, result[5:7],
                                  result[7] > 0.0))

    def _step_fused(self, block: np.ndarray, reset: tuple[np.ndarray, Any] | None) -> bool:
        """The batched step of :meth:`step` in one compiled call
        (:func:`rowbot_env.simulation.dynamics.fused_kernel`: RK4 and outputs per robot, the same
        sources and numbers as the integrator followed by :meth:`_outputs`); False
        (nothing done) if a robot is past the reference table."""
        state, steps, integrate = self.batch_step_inputs(block, reset)
        table = self._table
        if not table.covers(int(steps.max())):
            return False
        n = self.num_envs
        plant = self.plant
        out_state = np.empty((STEP_ROWS, n))
        obs = np.empty((n, self.layout.size), dtype=np.float32)
        reference = np.empty((6, n))
        error, exponent = np.empty(n), np.empty(n)
        fused_kernel()(state, self._heading, block, plant.coefficients, plant.a,
                       plant.substep_s, plant.substeps, integrate, steps, table.table,
                       self._neg_error_scale_f, _SAFE, out_state, obs, reference, error,
                       exponent)
        self.store_batch_step(block, out_state, steps, reference, obs, error, exponent)
        return True

    def batch_step_inputs(self, block: np.ndarray, reset: tuple[np.ndarray, Any] | None
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Batched: the ``(state (5, N), steps (N,), integrate (N,))`` a compiled step
        starts from: the robots of ``reset = (index, starts)`` put at their starts at
        step 0 with a zero command (written into ``block``, the saturated ``(2, N)``
        command), not integrated; the others integrated to step + 1."""
        steps = self.steps + 1
        state, integrate = self._state_block, self._integrate_all
        if reset is not None:
            index, starts = reset
            starts = np.asarray(starts, dtype=np.float64).reshape(-1, 5)
            state = state.copy()
            state[:, index] = starts.T
            block[:, index] = 0.0
            steps[index] = 0
            integrate = integrate.copy()
            integrate[index] = False
        return state, steps, integrate

    @property
    def neg_error_scale(self) -> float:
        """``-reward_error_scale`` [m]: the tracking reward's exponent is error / this."""
        return self._neg_error_scale_f

    def saturated(self, command: np.ndarray) -> np.ndarray:
        """Batched: ``command`` ``(2, N)`` limited to the command box (a new array)."""
        block = np.empty((2, self.num_envs))  # the same numbers as ops.clip per row
        np.maximum(command, self._command_low, out=block)
        np.minimum(block, self._command_high, out=block)
        return block

    def store_batch_step(self, block: np.ndarray, out_state: np.ndarray, steps: np.ndarray,
                         reference: np.ndarray, obs: np.ndarray, error: np.ndarray,
                         exponent: np.ndarray) -> None:
        """Batched: take the results of a compiled step (``out_state``: the
        :data:`rowbot_env.simulation.dynamics.STEP_ROWS` rows; the reference ``(6, N)``,
        the observation, the tracking error and the reward's exponent) as the core's
        state and outputs; the reward is the tracking reward, the worst for a diverged
        robot."""
        self.command = tuple(block)
        self._set_state(out_state[:5])
        self.steps = steps
        self._heading = out_state[5:7]
        self._rows, self._obs = reference, obs
        self.tracking_error = error
        self.reward = reward_numpy(exponent, block[0], block[1], *self._effort_scale)
        self.diverged = diverged = out_state[7] > 0.0
        if diverged.any():
            self.reward[diverged] = self._worst_reward

    def _outputs(self, state: Sequence[Any], command: Sequence[Any], steps: Any,
                 heading: Any = None, diverged: Any = None) -> tuple:
        """Reference, observation components, tracking error, reward and divergence flag
        of robots in ``state`` after ``steps`` control steps having applied ``command``
        last (batched: ``heading`` ``(cos psi, sin psi)`` and ``diverged`` if the
        integrator gave them). A diverged robot's outputs are those of its state
        clipped to finite values, its reward the worst a step can give.

        The numbers come from :func:`rowbot_env.simulation.tracking_outputs.tracking_outputs` (on floats
        for one robot, on arrays for a batch; the compiled vector step runs the same
        source, :meth:`_step_fused`)."""
        ops = self.ops
        if self.scalar:
            diverged = not healthy(*state)
            if diverged:
                state = tuple(0.0 if v != v else min(max(v, -_SAFE), _SAFE) for v in state)
            rows: Any = self._table.row(steps)
            out: Any = [0.0] * self.layout.size
            observe = tracking_outputs
        else:
            if diverged is None:
                with np.errstate(invalid="ignore"):
                    diverged = ~healthy(*state)
            if diverged.any():
                state = tuple(np.clip(np.nan_to_num(state), -_SAFE, _SAFE))
                heading = None
            rows = self._table.rows(steps)
            out = np.empty((self.layout.size, len(steps)), dtype=np.float32)
            observe = tracking_outputs_numpy
        x, y, psi, u, w = state
        c, s = ops.cos_sin(psi) if heading is None else heading
        cu, cw = command
        tracking_error, exponent = observe(x, y, c, s, u, w, cu, cw, rows, out,
                                           self._neg_error_scale)
        reward = (reward_of if self.scalar else reward_numpy)(exponent, cu, cw,
                                                              *self._effort_scale)
        if self.scalar:
            if diverged:
                reward = self._worst_reward
        elif diverged.any():
            reward[diverged] = self._worst_reward
        return rows, out, tracking_error, reward, diverged, (c, s)

    def _store(self, outputs: tuple, index: Any = None) -> None:
        rows, obs, tracking_error, reward, diverged, heading = outputs
        if self.scalar:
            self._heading = heading
            self._rows, self._obs_components = rows, obs
            self.tracking_error, self.reward, self.diverged = tracking_error, reward, diverged
            return
        rows = rows[:6]  # the reference, for info
        if index is None:
            self._heading = np.asarray(heading)
            self._rows, self._obs = rows, obs.T
            self.tracking_error, self.reward, self.diverged = tracking_error, reward, diverged
        else:  # write the reset robots into this step's outputs
            self._heading = self._heading.copy()
            self._heading[:, index] = heading
            self._rows[:, index] = rows
            self._obs[index] = obs.T
            self.tracking_error = self.tracking_error.copy()  # callers may hold the old
            self.reward = self.reward.copy()
            self.diverged = self.diverged.copy()
            self.tracking_error[index] = tracking_error
            self.reward[index] = reward
            self.diverged[index] = diverged

    # ---------------------------------------------------------------------- outputs
    def observation(self) -> np.ndarray:
        """The flat observation: shape ``(D,)`` scalar, ``(N, D)`` batched, float32.

        Batched, the array is built once per step (and updated in place by a partial
        :meth:`reset` of that step); the next :meth:`step` makes a new one.
        """
        if self.scalar:
            return np.array(self._obs_components, dtype=np.float32)
        return self._obs

    def terminated(self) -> Any:
        """True where the tracking error exceeds ``max_error`` or the robot diverged."""
        if self.scalar:
            return self.diverged or not self.tracking_error <= self._max_error
        return ~(self.tracking_error <= self._max_error) | self.diverged

    def info(self, index: Any = None) -> dict[str, Any]:
        """``state``, ``reference`` (position, velocity, acceleration), ``tracking_error``
        [m], ``time`` [s], ``command`` (the saturated command applied last),
        ``diverged`` and, if :attr:`report_plant`, ``plant`` (theta, accel_limit,
        disturbance); batched, of the robots ``index`` (default all)."""
        return info_dict(*self.info_columns(index))

    def info_columns(self, index: Any = None) -> tuple[Any, Any, np.ndarray, Any]:
        """The numbers of :meth:`info` as ``(time, tracking_error, columns, diverged)``,
        ``columns`` holding state, reference, command and, if :attr:`report_plant`,
        the plant (:data:`INFO_ROWS`): ``(13 or 26,)`` for one robot, ``(13 or 26, n)``
        for a batch (fresh arrays: a vector environment edits them for its
        autoresets)."""
        plant = self.plant
        if self.scalar:
            values = (*self.state, *self._rows[:6], *self.command)
            if self.report_plant:
                values += self._plant_row
            columns = np.array(values, dtype=np.float64)
            return self.steps * self.dt, self.tracking_error, columns, self.diverged
        index = slice(None) if index is None else index
        columns = np.empty((INFO_ROWS if self.report_plant else 13, len(self.steps[index])))
        for k in range(5):
            columns[k] = self.state[k][index]
        columns[5:11] = self._rows[:6, index]
        columns[11], columns[12] = self.command[0][index], self.command[1][index]
        if self.report_plant:
            columns[13:26] = plant.columns[:, index]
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


def check_scalar_action(action: Any) -> tuple[float, float]:
    """Fast path of :func:`check_action` for one robot: two finite floats."""
    if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
        u_ref, omega_ref = float(action[0]), float(action[1])
        if math.isfinite(u_ref) and math.isfinite(omega_ref):
            return u_ref, omega_ref
    arr = check_action(action, (2,))
    return float(arr[0]), float(arr[1])
