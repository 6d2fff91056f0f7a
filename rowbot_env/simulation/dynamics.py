"""Eq. 1 integrated by RK4, written once, with the robot's parameters as run-time inputs.

The formulas of eq. 1 (:func:`rates`), the RK4 sub-steps (:func:`rk4`), the motor
controller's saturation (:func:`clip`), the divergence test and clamp (:func:`healthy`,
:func:`bounded`) and the plant's coefficients (:func:`plant_coefficients`) are plain
Python functions on floats, each written once. The single environment calls them as
they are; the batch runs the same functions compiled by Numba: they are registered
with :func:`numba.extending.register_jitable` in
:mod:`rowbot_env.simulation.compiled_batch`, whose ``numba.njit`` loops over the robots
inline them (no system C compiler, nothing written to disk; the compile runs in memory,
once per process). That module is imported on first use, so importing this one does not
import Numba. Both give a robot's new state as the same float64 numbers (IEEE
arithmetic in the written order, the C library's ``sin`` and ``cos``): the vector
environment equals N single environments.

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
from typing import Any, Protocol

import numpy as np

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
# Plain Python on floats: the single environment calls these as they are; the compiled
# batch loops (rowbot_env.simulation.compiled_batch) register them with
# numba.extending.register_jitable and inline them. Every name they use is defined above
# them or is a module of the standard library.
def clip(value: float, low: float, high: float) -> float:
    """``value`` limited to ``[low, high]`` (the motor controller's saturation); NaN stays
    NaN. Comparisons, not ``min``/``max``: five times faster on Python floats."""
    return low if value < low else (high if value > high else value)


def bounded(value: float, safe: float) -> float:
    """A diverged robot's state component as its outputs see it: NaN as 0, within
    ``[-safe, safe]``."""
    return 0.0 if value != value else clip(value, -safe, safe)


def rates(c: float, s: float, u: float, w: float, b_u: float, b_w: float, k_uw: float,
          k_uu: float, k_wu: float, k_ww: float, a: float, u_dot_max: float,
          w_dot_max: float, d_x: float, d_y: float) -> tuple[float, float, float, float]:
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


def rk4(x: float, y: float, psi: float, u: float, w: float, c1: float, s1: float,
        u_ref: float, w_ref: float, k_uw: float, k_uu: float, k_wu: float, k_ww: float,
        inv_t1: float, inv_t2: float, u_dot_max: float, w_dot_max: float, d_x: float,
        d_y: float, d_u: float, d_w: float, a: float, h: float,
        n: int) -> tuple[float, float, float, float, float]:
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
            c1 = math.cos(psi)
            s1 = math.sin(psi)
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


def healthy(x: float, y: float, psi: float, u: float, w: float) -> bool:
    """True where a state is finite and within the runaway limits (|x|, |y| <= 1e6 m,
    |u| <= 100 m/s, |omega| <= 1000 rad/s); a state past them has diverged (``psi - psi
    == 0`` is False for NaN and infinities)."""
    return (abs(x) <= RUNAWAY_POSITION_M and abs(y) <= RUNAWAY_POSITION_M
            and abs(u) <= RUNAWAY_SPEED_M_S and abs(w) <= RUNAWAY_YAW_RATE_RAD_S
            and psi - psi == 0.0)


def substep_count(t1: float, t2: float, t4: float, t6: float, dt: float) -> float:
    """RK4 sub-steps per control period ``dt`` of a robot with theta1, theta2, theta4,
    theta6 (as a float): the sub-step is at most ``SUBSTEP_FRACTION`` of the fastest time
    constant (``theta1/theta4`` of the speed, ``theta2/theta6`` of the yaw rate) and at
    most ``MAX_SUBSTEP_S``; ``inf`` for a plant that would need unbounded work."""
    longest = min(SUBSTEP_FRACTION * min(t1 / t4, t2 / t6), MAX_SUBSTEP_S)
    if not longest > 0.0:  # a time constant that underflowed to 0
        return math.inf
    n = dt / longest - 1e-9
    return max(1.0, float(math.ceil(n))) if n < 1e15 else math.inf


def plant_coefficients(t1: float, t2: float, t3: float, t4: float, t5: float, t6: float,
                       dt: float) -> tuple[float, float, float, float, float, float,
                                           float, float]:
    """The first six :data:`COEFFICIENTS` of a robot with theta1..theta6 (eq. 1 divided
    through by theta1 and theta2) and its RK4 sub-steps per control period ``dt``: ``(k_uw,
    k_uu, k_wu, k_ww, 1/theta1, 1/theta2, n, h = dt / n)`` (n of :func:`substep_count`,
    as a float)."""
    n = substep_count(t1, t2, t4, t6, dt)
    return t3 / t1, t4 / t1, -t5 / t2, t6 / t2, 1.0 / t1, 1.0 / t2, n, dt / n


SCALAR_FORMULAS = (clip, bounded, rates, rk4, healthy, substep_count, plant_coefficients)
"""The functions above, which the compiled batch loops inline
(:mod:`rowbot_env.simulation.compiled_batch` registers them)."""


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
    """RK4 sub-steps per control period ``dt`` for each row of ``theta`` ``(N, 6)``
    (:func:`substep_count`, on floats, one robot at a time: this runs when plants are
    made or checked, never per step). ``ValueError`` if a plant needs more than
    ``MAX_SUBSTEPS``."""
    theta = np.reshape(theta, (-1, 6))
    n = np.array([substep_count(t1, t2, t4, t6, dt)
                  for t1, t2, _, t4, _, t6 in theta.tolist()], dtype=np.float64)
    worst = int(np.argmax(n)) if n.size else 0
    if n.size and not n[worst] <= MAX_SUBSTEPS:
        t1, t2, _, t4, _, t6 = theta[worst].tolist()
        tau = min(t1 / t4, t2 / t6)
        raise ValueError(
            f"theta={tuple(float(v) for v in theta[worst])} with dt={dt!r} s needs "
            f"{n[worst]:.3g} RK4 sub-steps per control period (time constant "
            f"{tau:.3g} s), more than MAX_SUBSTEPS={MAX_SUBSTEPS}: make theta1/theta4 "
            f"and theta2/theta6 at least {SUBSTEP_FRACTION * dt / MAX_SUBSTEPS:.3g} s, or "
            f"shorten dt")
    return n.astype(np.int64)


PASSED_ROWS = (6, 7, 8, 9, 11, 12)
"""Rows of a plant's parameter block copied into its coefficients as they are (accel
limits, delta x, y, u, omega; not delta psi): :data:`COEFFICIENTS` rows 6-11."""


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
        ``(13, n)`` rows of theta, accel_limit, disturbance for the robots ``rows`` (any
        NumPy index of robots)."""
        index = np.arange(self.num_robots)[rows]
        index = np.atleast_1d(index).astype(np.intp, copy=False)
        block = np.ascontiguousarray(np.reshape(block, (13, -1)), dtype=np.float64)
        if self.compiled_writes:  # a batch: the compiled loop (the same source and numbers)
            from rowbot_env.simulation.compiled_batch import write_plant

            write_plant(self.columns, self.coefficients, self.substeps,
                                  self.substep_s, index, block, self.dt)
        else:  # one robot (or a plant of a few, made once): the same function on floats
            for j, r in enumerate(index.tolist()):
                column = block[:, j].tolist()
                self.columns[:, r] = column
                t1, t2, t3, t4, t5, t6 = column[0:6]
                *k, n, h = plant_coefficients(t1, t2, t3, t4, t5, t6, self.dt)
                self.coefficients[0:6, r] = k
                self.coefficients[6:12, r] = [column[p] for p in PASSED_ROWS]
                self.substeps[r] = int(n)
                self.substep_s[r] = h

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
    """How a batch of robots advances one control period. ``state`` is a ``(5, N)``
    float64 block (rows x, y, psi, u, omega), ``heading`` ``(2, N)`` its cos psi, sin psi,
    ``command`` a ``(2, N)`` block (u_ref, omega_ref); returns a new ``(STEP_ROWS, N)``
    block (:data:`STEP_ROWS`)."""

    name: str

    def step(self, state: np.ndarray, heading: np.ndarray, command: np.ndarray,
             plant: Plant) -> np.ndarray: ...


class NumbaIntegrator:
    """:func:`rk4` compiled by Numba, in a loop over the robots (each with its own
    sub-step count; :func:`rowbot_env.simulation.compiled_batch.integrate`). Compiled in
    memory on first use, once per process."""

    name = "numba"

    def step(self, state: np.ndarray, heading: np.ndarray, command: np.ndarray,
             plant: Plant) -> np.ndarray:
        from rowbot_env.simulation.compiled_batch import integrate

        out = np.empty((STEP_ROWS, state.shape[1]))
        integrate(state, heading, command, plant.coefficients, plant.a, plant.substep_s,
                  plant.substeps, out)
        return out


BACKENDS = ("auto", "numba")
"""Valid values of the ``integrator`` keyword of the vector environment: both mean the
compiled batch loop (Numba is a required dependency; ``"auto"`` is kept for callers
that name it)."""


def make_integrator(name: str = "auto") -> Integrator:
    """The batch integrator: ``"auto"`` or ``"numba"``, both :class:`NumbaIntegrator`.
    ``ValueError`` for any other name (``"numpy"`` is gone: Numba is a required
    dependency, there is no second back-end); ``ImportError`` if Numba does not import
    or compile (there is no fallback to hide that)."""
    if not isinstance(name, str) or name not in BACKENDS:
        why = (" (the NumPy back-end was removed: numba is a required dependency and the "
               "compiled loop is the only batched path)" if name == "numpy" else "")
        raise ValueError(f"integrator must be one of {list(BACKENDS)}, got {name!r}{why}")
    integrator = NumbaIntegrator()
    try:
        integrator.step(np.zeros((5, 1)), np.ones((2, 1)), np.zeros((2, 1)),
                        Plant(1, 0.05, 0.1))
    except Exception as why:  # ImportError, or a broken Numba/LLVM install
        raise ImportError(f"rowbot_env needs a working numba for its batched step "
                          f"(integrator={name!r}): {why!r}") from why
    return integrator
