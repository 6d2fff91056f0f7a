"""Eq. 1 integrated by RK4, written once, with the robot's parameters as run-time inputs.

The formulas of eq. 1 (:func:`rates`) and the RK4 sub-steps (:func:`rk4`) are written
once, as plain Python on numbers. Three back-ends evaluate that one source:

* ``"scalar"``: the functions as written, on Python floats (one robot; the single
  environment).
* ``"numba"``: the same functions compiled by Numba (``numba.njit``) and called in a
  loop over the robots of a batch: no system C compiler, no file written or loaded
  (the compile runs in memory, once per process, about a second).
* ``"numpy"``: the same functions evaluated on NumPy arrays (one entry per robot), for a
  machine without Numba.

A back-end differs only in what the names ``cos``, ``sin`` and ``clip`` (and ``rates``
inside ``rk4``) mean: :func:`_bind` makes a copy of a function whose global names are
bound to that back-end's. Every back-end gives a robot's new state as the same float64
numbers (IEEE arithmetic in the written order, the C library's ``sin`` and ``cos``):
the vector environment equals N single environments.

The robot's parameters enter as coefficient arrays (:class:`Plant`), one column per
robot, changeable between steps: a different theta per robot, re-drawn at each reset
(domain randomisation) or changing within an episode (a tank that empties), costs no
compile.

State ``[x, y, psi, u, omega]``: position of h [m] and heading [rad] in the world frame,
forward speed u [m/s] and yaw rate omega [rad/s] in the body frame. Command ``[u_ref,
omega_ref]`` [m/s, rad/s], held over the control period (zero-order hold).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from rowbot_env.simulation.backends import bind
from rowbot_env.validation import positive_float

SUBSTEP_FRACTION = 0.25
"""RK4 sub-step as a fraction of the fastest time constant (error per sub-step ~ 1e-5)."""
MAX_SUBSTEP_S = 0.05
"""Longest RK4 sub-step [s], whatever the time constants (keeps the kinematics accurate)."""
MAX_SUBSTEPS = 1000
"""Most RK4 sub-steps one control period may take: a plant needing more (a time constant
under ``SUBSTEP_FRACTION * dt / MAX_SUBSTEPS``, 12.5 us at dt = 0.05 s) is refused with
an error rather than silently costing seconds per step."""

COEFFICIENTS: tuple[str, ...] = (
    "k_uw", "k_uu", "k_wu", "k_ww", "inv_theta1", "inv_theta2",
    "u_dot_max", "omega_dot_max", "delta_x", "delta_y", "delta_u", "delta_omega",
)
"""Rows of :attr:`Plant.coefficients`: eq. 1 divided through by theta1 and theta2
(``k_uw = theta3/theta1``, ``k_uu = theta4/theta1``, ``k_wu = -theta5/theta2``,
``k_ww = theta6/theta2``, ``1/theta1``, ``1/theta2``), the acceleration limits
(``inf`` for none) and delta of eq. 3."""


# ----------------------------------------------------------------- the one source
def clip(value: float, low: float, high: float) -> float:
    """``value`` limited to ``[low, high]`` (the motor controller's saturation); NaN stays
    NaN. Comparisons, not ``min``/``max``: five times faster on Python floats."""
    return low if value < low else (high if value > high else value)


def rates(c: Any, s: Any, u: Any, w: Any, b_u: Any, b_w: Any, k_uw: Any, k_uu: Any,
          k_wu: Any, k_ww: Any, a: Any, u_dot_max: Any, w_dot_max: Any, d_x: Any,
          d_y: Any) -> tuple[Any, Any, Any, Any]:
    """Eq. 1 at heading ``(cos psi, sin psi) = (c, s)``: ``(x_dot, y_dot, u_dot,
    omega_dot)`` (``psi_dot = omega``). ``b_u = u_ref/theta1 + delta_u`` and ``b_w =
    omega_ref/theta2 + delta_omega`` are the command terms; the accelerations are
    saturated at ``u_dot_max``, ``w_dot_max`` (eq. 1 with the motor controller's limit,
    sec. IV); ``d_x``, ``d_y`` are delta_x, delta_y of eq. 3."""
    a_w = a * w
    x_dot = u * c - a_w * s + d_x
    y_dot = u * s + a_w * c + d_y
    u_dot = clip(k_uw * w * w - k_uu * u + b_u, -u_dot_max, u_dot_max)
    w_dot = clip(w * (k_wu * u - k_ww) + b_w, -w_dot_max, w_dot_max)
    return x_dot, y_dot, u_dot, w_dot


def rk4(x: Any, y: Any, psi: Any, u: Any, w: Any, c1: Any, s1: Any, u_ref: Any,
        w_ref: Any, k_uw: Any,
        k_uu: Any, k_wu: Any, k_ww: Any, inv_t1: Any, inv_t2: Any, u_dot_max: Any,
        w_dot_max: Any, d_x: Any, d_y: Any, d_u: Any, d_w: Any, a: Any, h: Any,
        n: int) -> tuple[Any, Any, Any, Any, Any]:
    """``n`` classical RK4 sub-steps of ``h`` seconds of eq. 1 under a constant command,
    from the state ``(x, y, psi, u, w)`` whose heading has ``cos psi = c1``, ``sin psi =
    s1`` (the caller has them from the last observation).

    The stages carry the heading as the unit vector ``(cos psi, sin psi)``, whose rates
    are ``(-omega sin psi, omega cos psi)`` (an equivalent form of ``psi_dot = omega``):
    the same fourth order, with one sine and cosine per sub-step instead of four; psi
    itself is integrated as before. Eq. 1 does not depend on the position, so stage
    positions are never formed."""
    b_u = u_ref * inv_t1 + d_u
    b_w = w_ref * inv_t2 + d_w
    hh = 0.5 * h
    h6 = h / 6.0
    h3 = h / 3.0
    for i in range(n):
        if i > 0:
            c1 = cos(psi)
            s1 = sin(psi)
        vx1, vy1, du1, dw1 = rates(c1, s1, u, w, b_u, b_w, k_uw, k_uu, k_wu, k_ww, a,
                                   u_dot_max, w_dot_max, d_x, d_y)
        turn = hh * w
        w2 = w + hh * dw1
        c2 = c1 - s1 * turn
        s2 = s1 + c1 * turn
        vx2, vy2, du2, dw2 = rates(c2, s2, u + hh * du1, w2, b_u, b_w, k_uw, k_uu, k_wu,
                                   k_ww, a, u_dot_max, w_dot_max, d_x, d_y)
        turn = hh * w2
        w3 = w + hh * dw2
        c3 = c1 - s2 * turn
        s3 = s1 + c2 * turn
        vx3, vy3, du3, dw3 = rates(c3, s3, u + hh * du2, w3, b_u, b_w, k_uw, k_uu, k_wu,
                                   k_ww, a, u_dot_max, w_dot_max, d_x, d_y)
        turn = h * w3
        w4 = w + h * dw3
        c4 = c1 - s3 * turn
        s4 = s1 + c3 * turn
        vx4, vy4, du4, dw4 = rates(c4, s4, u + h * du3, w4, b_u, b_w, k_uw, k_uu, k_wu,
                                   k_ww, a, u_dot_max, w_dot_max, d_x, d_y)
        x = x + (h6 * (vx1 + vx4) + h3 * (vx2 + vx3))
        y = y + (h6 * (vy1 + vy4) + h3 * (vy2 + vy3))
        psi = psi + (h6 * (w + w4) + h3 * (w2 + w3))
        u = u + (h6 * (du1 + du4) + h3 * (du2 + du3))
        w = w + (h6 * (dw1 + dw4) + h3 * (dw2 + dw3))
    return x, y, psi, u, w


RUNAWAY_POSITION_M = 1e6
RUNAWAY_SPEED_M_S = 100.0
RUNAWAY_YAW_RATE_RAD_S = 1000.0


def healthy(x: Any, y: Any, psi: Any, u: Any, w: Any) -> Any:
    """True where a state is finite and within the runaway limits (|x|, |y| <= 1e6 m,
    |u| <= 100 m/s, |omega| <= 1000 rad/s); a state past them has diverged. Written
    with operators only, so it is the same source on floats, arrays and in Numba
    (``psi - psi == 0`` is False for NaN and infinities)."""
    return ((abs(x) <= RUNAWAY_POSITION_M) & (abs(y) <= RUNAWAY_POSITION_M)
            & (abs(u) <= RUNAWAY_SPEED_M_S) & (abs(w) <= RUNAWAY_YAW_RATE_RAD_S)
            & (psi - psi == 0.0))


def plant_coefficients(t1: Any, t2: Any, t3: Any, t4: Any, t5: Any, t6: Any,
                       dt: float) -> tuple[Any, ...]:
    """The first six :data:`COEFFICIENTS` of a robot with theta1..theta6 (eq. 1 divided
    through by theta1 and theta2) and its RK4 sub-steps per control period ``dt``: ``(k_uw,
    k_uu, k_wu, k_ww, 1/theta1, 1/theta2, n, h = dt / n)``, n of at most
    ``SUBSTEP_FRACTION`` of the fastest time constant and at most ``MAX_SUBSTEP_S`` (as a
    float). Written once for arrays (NumPy) and for one robot (Numba)."""
    tau = minimum(t1 / t4, t2 / t6)
    n = maximum(1.0, ceil(dt / minimum(SUBSTEP_FRACTION * tau, MAX_SUBSTEP_S) - 1e-9))
    return t3 / t1, t4 / t1, -t5 / t2, t6 / t2, 1.0 / t1, 1.0 / t2, n, dt / n


cos, sin = math.cos, math.sin  # the scalar back-end's meaning of the names above
minimum, maximum, ceil = min, max, math.ceil


def _bind(function: Callable, name: str, **names: Any) -> Callable:
    """:func:`rowbot_env.simulation.backends.bind` publishing in this module."""
    return bind(function, name, globals(), **names)


def _np_clip(value: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    # The same numbers as min(max(value, low), high) per element.
    return np.minimum(np.maximum(value, low), high)


_rates_numpy = _bind(rates, "_rates_numpy", clip=_np_clip)
_plant_coefficients_numpy = _bind(plant_coefficients, "_plant_coefficients_numpy",
                                  minimum=np.minimum, maximum=np.maximum, ceil=np.ceil)
_rk4_numpy = _bind(rk4, "_rk4_numpy", cos=np.cos, sin=np.sin, rates=_rates_numpy)


# ------------------------------------------------------------------------- plants
def theta_checked(theta: Any, name: str = "theta") -> np.ndarray:
    """``theta`` as a float64 array ``(..., 6)`` of a physically valid plant, else
    ``ValueError`` naming ``name``: finite, theta1, theta2 > 0 (inertias [s]; they
    divide eq. 1) and theta4, theta6 > 0 (the damping of u and omega: a value <= 0 is a
    robot that accelerates by itself)."""
    if isinstance(theta, (str, bytes)):
        raise ValueError(f"{name} must be 6 finite numbers per robot, got {theta!r}")
    try:
        arr = np.array(theta, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 6 finite numbers per robot, got {theta!r}") from None
    if arr.ndim == 0 or arr.shape[-1] != 6:
        raise ValueError(f"{name} must have 6 entries theta1..theta6 per robot, got shape "
                         f"{arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {theta!r}")
    for k, what in ((0, "an inertia in seconds"), (1, "an inertia in seconds"),
                    (3, "a damping"), (5, "a damping")):
        bad = arr[..., k] <= 0.0
        if np.any(bad):
            raise ValueError(f"{name}[{k}] (theta{k + 1}, {what}) must be > 0, got "
                             f"{float(arr[..., k][bad].ravel()[0])!r}")
    return arr


def substeps_for(theta: np.ndarray, dt: float) -> np.ndarray:
    """RK4 sub-steps per control period ``dt`` for each row of ``theta`` ``(N, 6)``:
    the sub-step is at most ``SUBSTEP_FRACTION`` of the fastest time constant
    (``theta1/theta4`` of the speed, ``theta2/theta6`` of the yaw rate) and at most
    ``MAX_SUBSTEP_S``. ``ValueError`` if a plant needs more than ``MAX_SUBSTEPS``."""
    theta = np.reshape(theta, (-1, 6))
    with np.errstate(over="ignore", divide="ignore"):
        n = _plant_coefficients_numpy(*theta.T, dt)[6]  # the one formula
    worst = int(np.argmax(n)) if n.size else 0
    if n.size and not n[worst] <= MAX_SUBSTEPS:
        tau = np.minimum(theta[:, 0] / theta[:, 3], theta[:, 1] / theta[:, 5])
        raise ValueError(
            f"theta={tuple(float(v) for v in theta[worst])} with dt={dt!r} s needs "
            f"{n[worst]:.3g} RK4 sub-steps per control period (time constant "
            f"{tau[worst]:.3g} s), more than MAX_SUBSTEPS={MAX_SUBSTEPS}: make theta1/theta4 "
            f"and theta2/theta6 at least {SUBSTEP_FRACTION * dt / MAX_SUBSTEPS:.3g} s, or "
            f"shorten dt")
    return n.astype(np.int64)


def coefficients_of(theta: np.ndarray, accel_limit: np.ndarray,
                    disturbance: np.ndarray) -> np.ndarray:
    """The :data:`COEFFICIENTS` rows ``(12, n)`` of robots with ``theta`` ``(n, 6)``,
    ``accel_limit`` ``(n, 2)`` and ``disturbance`` ``(n, 5)``."""
    t1, t2, t3, t4, t5, t6 = np.reshape(theta, (-1, 6)).T
    limit = np.reshape(accel_limit, (-1, 2)).T
    delta = np.reshape(disturbance, (-1, 5)).T
    return np.array(np.broadcast_arrays(
        t3 / t1, t4 / t1, -t5 / t2, t6 / t2, 1.0 / t1, 1.0 / t2, limit[0], limit[1],
        delta[0], delta[1], delta[3], delta[4]))


_PASSED_ROWS = [6, 7, 8, 9, 11, 12]  # accel limits, delta x, y, u, omega (not delta psi)


class Plant:
    """The parameters of N robots as the integrator needs them, changeable between steps.

    Arguments:
        num_robots: N.
        dt: control period [s].
        a: distance from the wheel axle to the controlled point h [m] (all robots).

    :meth:`set` writes theta ``(n, 6)``, acceleration limits ``(n, 2)`` (``inf`` for
    none) and delta of eq. 3 ``(n, 5)`` for some or all robots; the coefficient rows
    (:data:`COEFFICIENTS`), the sub-step counts and lengths follow. :attr:`columns`
    holds the parameters as one ``(13, N)`` block (theta, accel_limit, disturbance
    rows); ``theta``, ``accel_limit`` and ``disturbance`` are ``(N, k)`` views of it.
    """

    def __init__(self, num_robots: int, dt: float, a: float) -> None:
        self.num_robots = n = int(num_robots)
        self.dt = positive_float("dt", dt)
        self.a = positive_float("a", a, allow_zero=True)
        self.columns = np.zeros((13, n))
        self.columns[[0, 1, 3, 5]] = 1.0
        self.columns[6:8] = np.inf
        self.coefficients = np.zeros((len(COEFFICIENTS), n))
        self.substeps = np.ones(n, dtype=np.int64)
        self.substep_s = np.full(n, self.dt)
        self._groups: list[tuple[int, np.ndarray | None]] | None = None
        self.compiled_writes = False
        """Whether :meth:`write` runs :func:`compiled_plant_write` (set by a core that
        runs on Numba; the function is looked up per call, so a plant pickles as data)."""
        self.write(slice(None), self.columns)

    def _view(self, rows: slice) -> np.ndarray:
        # Read-only: an in-place write would bypass set() and leave the coefficients stale.
        view = self.columns[rows].T
        view.flags.writeable = False
        return view

    theta = property(lambda self: self._view(slice(0, 6)),
                     doc="theta1..theta6 per robot, (N, 6) (a read-only view: use set() "
                         "to change).")
    accel_limit = property(lambda self: self._view(slice(6, 8)),
                           doc="(u_dot_max [m/s^2], omega_dot_max [rad/s^2]) per robot "
                               "(inf: no limit), (N, 2), read-only.")
    disturbance = property(lambda self: self._view(slice(8, 13)),
                           doc="delta of eq. 3 per robot, (N, 5), read-only.")

    def set(self, theta: Any = None, accel_limit: Any = None, disturbance: Any = None,
            index: Any = None) -> None:
        """Write the given parameters for robots ``index`` (default all), each as one row
        per robot or one row for all of them; ``ValueError`` (nothing written) for an
        invalid one."""
        # Any NumPy index of robots (an int, a list, a boolean mask, a slice) as 1-D rows.
        rows: slice | np.ndarray = slice(None)
        count = self.num_robots
        if index is not None:
            rows = np.atleast_1d(np.arange(self.num_robots)[index])
            count = len(rows)
        block = self.columns[:, rows].copy()
        if theta is not None:
            block[0:6] = np.broadcast_to(theta_checked(theta), (count, 6)).T
        if accel_limit is not None:
            limit = np.broadcast_to(np.asarray(accel_limit, dtype=np.float64), (count, 2))
            if not np.all(limit > 0.0):  # also refuses NaN
                raise ValueError(f"accel_limit must be > 0 (inf for no limit), got "
                                 f"{accel_limit!r}")
            block[6:8] = limit.T
        if disturbance is not None:
            delta = np.broadcast_to(np.asarray(disturbance, dtype=np.float64), (count, 5))
            if not np.all(np.isfinite(delta)) or np.any(delta[:, 2] != 0.0):
                raise ValueError(f"disturbance must be finite with disturbance[2] = 0 (no "
                                 f"delta on psi_dot, eq. 3), got {disturbance!r}")
            block[8:13] = delta.T
        substeps_for(block[0:6].T, self.dt)  # refuses unbounded work before writing
        self.write(rows, block)

    def write(self, rows: Any, block: np.ndarray) -> None:
        """:meth:`set` without the checks, for parameters known valid (e.g. drawn from a
        checked :class:`rowbot_env.simulation.randomization.PlantDistribution`): ``block`` is
        ``(13, n)`` rows of theta, accel_limit, disturbance for the robots ``rows``."""
        if self.compiled_writes and type(rows) is np.ndarray:
            # one compiled loop over the robots (the same source, the same numbers)
            if compiled_plant_write()(self.columns, self.coefficients, self.substeps,
                                   self.substep_s, rows.astype(np.intp, copy=False),
                                   np.ascontiguousarray(block), self.dt):
                self._groups = None
            return
        if block is not self.columns:
            self.columns[:, rows] = block
        *k, substeps, _ = _plant_coefficients_numpy(*block[0:6], self.dt)
        self.coefficients[0:6, rows] = k
        self.coefficients[6:12, rows] = block[_PASSED_ROWS]
        if not np.array_equal(self.substeps[rows], substeps):
            self.substeps[rows] = substeps
            self.substep_s = self.dt / self.substeps
            self._groups = None

    def substeps_changed(self) -> None:
        """Say that a compiled loop changed :attr:`substeps` in place."""
        self._groups = None

    def substep_groups(self) -> list[tuple[int, np.ndarray | None]]:
        """``(n, robots)`` per distinct sub-step count (``robots`` None: all)."""
        if self._groups is None:
            counts = np.unique(self.substeps)
            self._groups = ([(int(counts[0]), None)] if len(counts) == 1 else
                            [(int(c), np.flatnonzero(self.substeps == c)) for c in counts])
        return self._groups

    def scalar_arguments(self) -> tuple[float, ...]:
        """Robot 0's coefficients, ``a`` and sub-step ``(h, n)`` as the trailing
        arguments of :func:`rk4` on floats (the single environment)."""
        return (*(float(v) for v in self.coefficients[:, 0]), self.a,
                float(self.substep_s[0]), int(self.substeps[0]))


# -------------------------------------------------------------------- integrators
STEP_ROWS = 8
"""Rows of :meth:`Integrator.step`'s result: the new state x, y, psi, u, omega (0-4),
cos psi and sin psi of the new heading (5, 6), 1.0 where the robot is not
:func:`healthy` (diverged) else 0.0 (7)."""


class Integrator(Protocol):
    """How a batch of robots advances one control period: the one interface of every
    back-end. ``state`` is a ``(5, N)`` float64 block (rows x, y, psi, u, omega),
    ``heading`` ``(2, N)`` its cos psi, sin psi, ``command`` a ``(2, N)`` block (u_ref,
    omega_ref); returns a new ``(STEP_ROWS, N)`` block (:data:`STEP_ROWS`)."""

    name: str

    def step(self, state: np.ndarray, heading: np.ndarray, command: np.ndarray,
             plant: Plant) -> np.ndarray: ...


class NumpyIntegrator:
    """:func:`rk4` on NumPy arrays, once per distinct sub-step count of the batch."""

    name = "numpy"

    def step(self, state: np.ndarray, heading: np.ndarray, command: np.ndarray,
             plant: Plant) -> np.ndarray:
        coefficients, a = plant.coefficients, plant.a
        groups = plant.substep_groups()
        out = np.empty((STEP_ROWS, state.shape[1]))
        if len(groups) == 1:
            out[:5] = _rk4_numpy(*state, *heading, *command, *coefficients, a,
                                 plant.substep_s, groups[0][0])
        else:
            for n, robots in groups:
                out[:5, robots] = _rk4_numpy(*state[:, robots], *heading[:, robots],
                                             *command[:, robots], *coefficients[:, robots],
                                             a, plant.substep_s[robots], n)
        np.cos(out[2], out=out[5])
        np.sin(out[2], out=out[6])
        out[7] = ~healthy(*out[:5])
        return out


class NumbaIntegrator:
    """:func:`rk4` compiled by Numba, in a loop over the robots (each with its own
    sub-step count). Compiled in memory on first use, once per process."""

    name = "numba"

    def step(self, state: np.ndarray, heading: np.ndarray, command: np.ndarray,
             plant: Plant) -> np.ndarray:
        out = np.empty((STEP_ROWS, state.shape[1]))
        _numba_kernel()(state, heading, command, plant.coefficients, plant.a,
                        plant.substep_s, plant.substeps, out)
        return out


_NUMBA: dict[str, Any] = {}


def _numba_parts() -> tuple[Callable, Callable, Callable]:
    """``(jit, rk4, healthy)`` compiled by Numba (``ImportError`` without it)."""
    parts = _NUMBA.get("parts")
    if parts is None:
        import numba

        jit = numba.njit(cache=False, fastmath=False, error_model="numpy")
        rk4_nb = jit(_bind(rk4, "_rk4_numba_source", cos=math.cos, sin=math.sin,
                           rates=jit(_bind(rates, "_rates_numba_source", clip=jit(clip)))))
        _NUMBA["parts"] = parts = (jit, rk4_nb, jit(healthy))
    return parts


def _numba_kernel() -> Callable:
    """The compiled batch loop (built on first use; ``ImportError`` without Numba)."""
    kernel = _NUMBA.get("kernel")
    if kernel is not None:
        return kernel
    jit, rk4_nb, healthy_nb = _numba_parts()

    def batch(state, heading, command, coef, a, h, n, out):  # pragma: no cover (compiled)
        for i in range(state.shape[1]):
            x, y, psi, u, w = rk4_nb(
                state[0, i], state[1, i], state[2, i], state[3, i], state[4, i],
                heading[0, i], heading[1, i], command[0, i], command[1, i], coef[0, i], coef[1, i], coef[2, i],
                coef[3, i], coef[4, i], coef[5, i], coef[6, i], coef[7, i], coef[8, i],
                coef[9, i], coef[10, i], coef[11, i], a, h[i], n[i])
            out[0, i], out[1, i], out[2, i], out[3, i], out[4, i] = x, y, psi, u, w
            out[5, i] = math.cos(psi)
            out[6, i] = math.sin(psi)
            out[7, i] = 0.0 if healthy_nb(x, y, psi, u, w) else 1.0

    _NUMBA["kernel"] = kernel = jit(batch)
    return kernel


def fused_kernel() -> Callable:
    """One compiled loop over the robots that steps each (:func:`rk4`, as
    :class:`NumbaIntegrator`) and evaluates its outputs
    (:func:`rowbot_env.simulation.tracking_outputs.tracking_outputs`, the single source of the observation
    and the reward) while the robot's numbers are in registers: one call per vector
    step instead of some forty NumPy calls. Built on first use (``ImportError`` without
    Numba).

    ``kernel(state, heading, command, coef, a, h, n, integrate, steps, table,
    neg_error_scale, safe, out_state, obs, reference, error, exponent)``: robot i is integrated from ``state[:, i]`` (heading ``(cos psi, sin
    psi) = heading[:, i]``) under ``command[:, i]`` if
    ``integrate[i]`` (else it stays: a robot reset at this step); ``out_state`` gets the
    :data:`STEP_ROWS` rows of :meth:`Integrator.step`; its outputs read row
    ``steps[i]`` of the reference ``table`` ``(L, 6 + 2K)``: ``obs[i]`` (float32),
    ``reference[:, i]`` (the 6 reference values), ``error[i]`` and ``exponent[i]`` (of
    :func:`rowbot_env.simulation.tracking_outputs.reward`). A diverged robot's outputs are those of its
    state with NaN as 0 and clipped to ``[-safe, safe]``."""
    kernel = _NUMBA.get("fused")
    if kernel is not None:
        return kernel
    from rowbot_env.simulation import tracking_outputs as outputs

    jit, rk4_nb, healthy_nb = _numba_parts()
    observe = jit(_bind(outputs.tracking_outputs, "_tracking_outputs_numba_source",
                        hypot=jit(_bind(outputs.sqrt_hypot, "_sqrt_hypot_numba_source",
                                        sqrt=math.sqrt))))

    def bounded(v, safe):  # pragma: no cover (compiled): NaN as 0, within [-safe, safe]
        return 0.0 if v != v else (-safe if v < -safe else (safe if v > safe else v))

    bounded_nb = jit(bounded)

    def fused(state, heading, command, coef, a, h, n, integrate, steps, table,  # pragma: no cover
              neg_error_scale, safe, out_state, obs, reference, error, exponent):
        for i in range(state.shape[1]):
            x, y, psi, u, w = state[0, i], state[1, i], state[2, i], state[3, i], state[4, i]
            cu, cw = command[0, i], command[1, i]
            if integrate[i]:
                x, y, psi, u, w = rk4_nb(
                    x, y, psi, u, w, heading[0, i], heading[1, i], cu, cw,
                    coef[0, i], coef[1, i], coef[2, i], coef[3, i], coef[4, i], coef[5, i],
                    coef[6, i], coef[7, i], coef[8, i], coef[9, i], coef[10, i],
                    coef[11, i], a, h[i], n[i])
            out_state[0, i], out_state[1, i], out_state[2, i] = x, y, psi
            out_state[3, i], out_state[4, i] = u, w
            ok = healthy_nb(x, y, psi, u, w)
            if not ok:
                x, y, psi = bounded_nb(x, safe), bounded_nb(y, safe), bounded_nb(psi, safe)
                u, w = bounded_nb(u, safe), bounded_nb(w, safe)
            c = math.cos(psi)
            s = math.sin(psi)
            out_state[5, i] = c
            out_state[6, i] = s
            out_state[7, i] = 0.0 if ok else 1.0
            row = table[steps[i]]
            for k in range(6):
                reference[k, i] = row[k]
            error[i], exponent[i] = observe(x, y, c, s, u, w, cu, cw, row, obs[i],
                                            neg_error_scale)

    _NUMBA["fused"] = kernel = jit(fused)
    return kernel


def compiled_plant_write() -> Callable:
    """:meth:`Plant.write` for index arrays as one compiled loop (:func:`plant_coefficients`
    by Numba): ``write(columns, coefficients, substeps, substep_s, rows, block, dt) ->
    bool``, True if a sub-step count changed. Built on first use (``ImportError``
    without Numba)."""
    kernel = _NUMBA.get("plant_write")
    if kernel is not None:
        return kernel
    jit, _, _ = _numba_parts()
    coefficients_nb = jit(_bind(plant_coefficients, "_plant_coefficients_numba_source",
                                minimum=min, maximum=max, ceil=math.ceil))
    passed = np.array(_PASSED_ROWS)

    def write(columns, coefficients, substeps, substep_s, rows, block, dt):  # pragma: no cover
        changed = False
        for j in range(rows.shape[0]):
            r = rows[j]
            for k in range(13):
                columns[k, r] = block[k, j]
            k_uw, k_uu, k_wu, k_ww, i1, i2, n, h = coefficients_nb(
                block[0, j], block[1, j], block[2, j], block[3, j], block[4, j], block[5, j], dt)
            coefficients[0, r], coefficients[1, r], coefficients[2, r] = k_uw, k_uu, k_wu
            coefficients[3, r], coefficients[4, r], coefficients[5, r] = k_ww, i1, i2
            for k in range(6):
                coefficients[6 + k, r] = block[passed[k], j]
            if substeps[r] != n:
                substeps[r] = int(n)
                changed = True
            substep_s[r] = h
        return changed

    _NUMBA["plant_write"] = kernel = jit(write)
    return kernel


BACKENDS = ("auto", "numba", "numpy")
"""Valid values of the ``integrator`` keyword of the vector environment."""


def make_integrator(name: str = "auto") -> Integrator:
    """The batch integrator ``name``: ``"numba"`` (``ImportError`` without a working
    Numba), ``"numpy"``, or ``"auto"``: Numba if it imports and compiles, else NumPy
    with one ``RuntimeWarning``."""
    if not isinstance(name, str) or name not in BACKENDS:
        raise ValueError(f"integrator must be one of {list(BACKENDS)}, got {name!r}")
    if name == "numpy":
        return NumpyIntegrator()
    try:
        kernel = _numba_kernel()
        kernel(np.zeros((5, 1)), np.ones((2, 1)), np.zeros((2, 1)),
               np.ones((len(COEFFICIENTS), 1)), 0.1,
               np.full(1, 0.05), np.ones(1, dtype=np.int64), np.zeros((STEP_ROWS, 1)))
    except Exception as why:  # ImportError, or a broken Numba/LLVM install
        if name == "numba":
            raise ImportError(f"the 'numba' integrator is unavailable: {why!r}; install "
                              f"numba or pass integrator='numpy'") from why
        _warn_once(f"rowbot_env: Numba is unavailable ({why!r}); the batched RK4 runs on "
                   f"NumPy (slower, the same numbers)")
        return NumpyIntegrator()
    return NumbaIntegrator()


_WARNED: set[str] = set()


def _warn_once(message: str) -> None:
    if message not in _WARNED:
        _WARNED.add(message)
        warnings.warn(message, RuntimeWarning, stacklevel=3)
