"""The differential-drive dynamic model of the paper, eq. 1, as one simulation core.

State (world frame for position and heading, body frame for velocities)::

    [x, y, psi, u, omega]
     x, y   [m]     position of the point h, a distance ``a`` ahead of the wheel axle (Fig. 2)
     psi    [rad]   heading, counter-clockwise from the world x axis
     u      [m/s]   forward speed (body frame)
     omega  [rad/s] yaw rate

Input: the velocity commands ``[u_ref, omega_ref]`` sent to the motor controller.

Eq. 1::

    x_dot     = u cos(psi) - a omega sin(psi)                     + delta_x
    y_dot     = u sin(psi) + a omega cos(psi)                     + delta_y
    psi_dot   = omega
    u_dot     = theta3/theta1 omega^2 - theta4/theta1 u + u_ref/theta1       + delta_u
    omega_dot = -theta5/theta2 u omega - theta6/theta2 omega + omega_ref/theta2 + delta_omega

``delta`` is the uncertainty term of eq. 3 (wheel slip, caster forces), zero by default as
in the paper. The motor controller may saturate the accelerations ``u_dot`` and
``omega_dot`` (the paper's "slow" and "fast" dynamics, sec. IV): see ``accel_limit``.

Integration is fixed-step RK4 with the command held over the control period (zero-order
hold) and ``n`` sub-steps per period. ``n`` comes from the model's fastest time constants
``theta1/theta4`` (speed) and ``theta2/theta6`` (yaw rate), so stiff published sets such as
the robotic wheelchair (theta2 = 0.0188 s) or the Khepera III integrate as accurately as
the paper's slow robot.

Every function works on a state given as a sequence of five components, each either a
Python float (one robot, back-end :data:`rowbot_env._ops.SCALAR`) or a 1-D array with one
entry per robot (a batch, back-end :data:`rowbot_env._ops.NUMPY`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rowbot_env._ops import NUMPY, SCALAR
from rowbot_env.validation import float_vector, positive_float

STATE_NAMES: tuple[str, ...] = ("x", "y", "psi", "u", "omega")
"""Names of the five state components, in order (SI units: m, m, rad, m/s, rad/s)."""
COMMAND_NAMES: tuple[str, ...] = ("u_ref", "omega_ref")
"""Names of the two command components, in order (m/s, rad/s)."""

SUBSTEP_FRACTION = 0.25
"""RK4 sub-step as a fraction of the fastest time constant (error per sub-step ~ 1e-5)."""
MAX_SUBSTEP_S = 0.05
"""Longest RK4 sub-step [s], whatever the time constants (keeps the kinematics accurate)."""

# Published parameter sets (../shared/robots.md). Units: theta1 [s], theta2 [s],
# theta3 [s m/rad^2], theta4 [-], theta5 [s/m], theta6 [-].
THETA_PRESETS: dict[str, tuple[float, float, float, float, float, float]] = {
    # The paper, sec. IV: the simulated robot.
    "paper": (1.0, 0.4, 0.2, 1.1, 0.2, 0.9),
    # The paper, sec. IV: initial estimate theta_hat_0 of the (adaptive) dynamic controllers.
    "paper_initial_estimate": (1.0, 1.0, 0.0, 1.0, 0.0, 1.0),
    # The paper, Fig. 6: initial estimate of the real run.
    "paper_real_initial_estimate": (0.74, 1.00, 0.00, 1.22, 0.11, 0.79),
    # Martins et al. 2008, Control Eng. Practice 16(11).
    "pioneer3dx_laser": (0.2604, 0.2509, -0.000499, 0.9965, 0.00263, 1.0768),
    # Martins & Brandao 2018, IntechOpen, doi 10.5772/intechopen.79397.
    "pioneer3dx": (0.5338, 0.2168, -0.0134, 0.9560, -0.0843, 1.0590),
    # Martins' model library, MATLAB File Exchange 44850.
    "pioneer2": (0.1992, 0.13736, 0.001954, 0.9907, 0.01554, 0.9866),
    "pioneer2_pc": (0.3037, 0.2768, -0.0004018, 0.9835, 0.003818, 1.0725),
    "wheelchair_55kg": (0.3759, 0.0188, 0.0128, 1.0027, -0.0015, 0.9808),
    "wheelchair_125kg": (0.4263, 0.0289, 0.0058, 0.9883, 0.0134, 0.9931),
    "khepera3": (0.0228, 0.0568, -0.0001, 1.0030, 0.0732, 0.9981),
}


def resolve_theta(theta: str | Sequence[float], name: str = "theta") -> tuple[float, ...]:
    """Return the 6 parameters theta1..theta6 of eq. 1 from a preset name or 6 numbers.

    Raises ``ValueError`` for an unknown preset, a wrong length, a non-finite entry, or
    ``theta1 <= 0`` / ``theta2 <= 0`` (they divide the accelerations in eq. 1).
    """
    if isinstance(theta, str):
        if theta not in THETA_PRESETS:
            raise ValueError(
                f"{name} preset {theta!r} is unknown; valid presets: {sorted(THETA_PRESETS)}"
            )
        return THETA_PRESETS[theta]
    values = float_vector(name, theta, 6)
    for index in (0, 1):
        if values[index] <= 0.0:
            raise ValueError(
                f"{name}[{index}] (theta{index + 1}, an inertia in seconds) must be > 0, "
                f"got {values[index]!r}"
            )
    return values


def theta_from_physical(
    *,
    R_a: float,
    k_a: float,
    k_b: float,
    r: float,
    R_t: float,
    I_e: float,
    B_e: float,
    m: float,
    I_z: float,
    b: float,
    d: float,
    k_PT: float,
    k_DT: float,
    k_PR: float,
    k_DR: float,
) -> tuple[float, float, float, float, float, float]:
    """Parameters theta1..theta6 from the robot's physical parameters, eq. 2 (De La Cruz &
    Carelli 2006).

    Arguments (SI units): ``R_a`` motor resistance [ohm]; ``k_a`` torque constant times gear
    ratio [N m/A]; ``k_b`` voltage constant times gear ratio [V s/rad]; ``r`` wheel radius
    [m]; ``R_t`` nominal tyre radius [m]; ``I_e`` motor moment of inertia [kg m^2]; ``B_e``
    motor viscous friction [N m s]; ``m`` mass [kg]; ``I_z`` moment of inertia about the
    vertical axis at the centre of mass [kg m^2]; ``b`` distance from the wheel axle to the
    centre of mass [m]; ``d`` distance between the wheels [m]; ``k_PT, k_DT, k_PR, k_DR``
    the PD gains of the motor controller for translation and rotation.
    """
    for key, value in dict(R_a=R_a, k_a=k_a, r=r, d=d, k_PT=k_PT, k_PR=k_PR).items():
        positive_float(key, value)
    g = R_a / k_a
    theta1 = (g * (m * R_t * r + 2.0 * I_e) + 2.0 * r * k_DT) / (2.0 * r * k_PT)
    theta2 = (g * (I_e * d**2 + 2.0 * R_t * r * (I_z + m * b**2)) + 2.0 * r * d * k_DR) / (
        2.0 * r * d * k_PR
    )
    theta3 = g * m * b * R_t / (2.0 * k_PT)
    theta4 = g * (k_a * k_b / R_a + B_e) / (r * k_PT) + 1.0
    theta5 = g * m * b * R_t / (d * k_PR)
    theta6 = g * (k_a * k_b / R_a + B_e) * d / (2.0 * r * k_PR) + 1.0
    return (theta1, theta2, theta3, theta4, theta5, theta6)


@dataclass(frozen=True)
class RobotModel:
    """Eq. 1 with its parameters, ready to integrate.

    Arguments:
        theta: theta1..theta6 of eq. 1 (use :func:`resolve_theta` for presets).
        a: distance from the wheel axle to the controlled point h [m], >= 0.
        accel_limit: ``(u_dot_max [m/s^2], omega_dot_max [rad/s^2])`` applied by the motor
            controller, or ``None`` for no saturation.
        disturbance: constant ``delta`` of eq. 3, ``(delta_x [m/s], delta_y [m/s], 0,
            delta_u [m/s^2], delta_omega [rad/s^2])``, or ``None`` for zero (the paper).
    """

    theta: tuple[float, ...]
    a: float = 0.10
    accel_limit: tuple[float, float] | None = None
    disturbance: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "theta", resolve_theta(self.theta))
        object.__setattr__(self, "a", positive_float("a", self.a, allow_zero=True))
        if self.accel_limit is not None:
            limits = float_vector("accel_limit", self.accel_limit, 2)
            for i, v in enumerate(limits):
                positive_float(f"accel_limit[{i}]", v)
            object.__setattr__(self, "accel_limit", limits)
        if self.disturbance is not None:
            delta = float_vector("disturbance", self.disturbance, 5)
            if delta[2] != 0.0:
                raise ValueError(
                    f"disturbance[2] (delta on psi_dot) must be 0 as in eq. 3, got {delta[2]!r}"
                )
            object.__setattr__(self, "disturbance", None if not any(delta) else delta)

    @property
    def time_constants_s(self) -> tuple[float, float]:
        """Time constants [s] of the speed (theta1/theta4) and yaw-rate (theta2/theta6) loops."""
        t1, t2, _, t4, _, t6 = self.theta
        tau_u = t1 / abs(t4) if t4 != 0.0 else math.inf
        tau_omega = t2 / abs(t6) if t6 != 0.0 else math.inf
        return tau_u, tau_omega

    def substeps(self, dt: float) -> int:
        """Number of RK4 sub-steps for a control period ``dt`` [s]."""
        h_max = min(SUBSTEP_FRACTION * min(self.time_constants_s), MAX_SUBSTEP_S)
        return max(1, math.ceil(dt / h_max - 1e-9))

    def _compiled(self, ops: Any) -> tuple[Any, Any, Any]:
        """``(rates, integrate, inputs)`` for back-end ``ops``, built once per model and
        back-end.

        ``inputs(u_ref, omega_ref) -> (b_u, b_w)`` are the command terms of eq. 1
        (``u_ref / theta1``, ``omega_ref / theta2``, plus delta); ``rates(cos_psi,
        sin_psi, u, omega, b_u, b_w) -> (x_dot, y_dot, u_dot, omega_dot)`` is eq. 1
        (``psi_dot = omega``) at heading psi; ``integrate(state, command, h, n,
        heading=None)`` runs ``n`` RK4 sub-steps of ``h`` seconds, with ``heading = (cos
        psi, sin psi)`` of ``state`` if the caller has them already (the core keeps them
        from the observation). The parameters are bound as closure constants, so one
        robot on Python floats pays no attribute look-ups; the formulas exist only here.

        The RK4 stages carry the heading as the unit vector ``(cos psi, sin psi)``, an
        equivalent form of ``psi_dot = omega`` (its rates are ``(-omega sin psi, omega
        cos psi)``): the same fourth order, no sine or cosine inside a sub-step (they
        cost more than all other operations of a batched step together), and ``psi``
        itself is integrated as before. ``docs/throughput.md`` gives the accuracy
        against 400 sub-steps: the same as the stages with sines to within 2 %.
        """
        cache = self.__dict__.setdefault("_compiled_cache", {})
        key = ops.name
        if key in cache:
            return cache[key]
        const = ops.constant
        t1, t2, t3, t4, t5, t6 = self.theta
        # Eq. 1 divided through by theta1, theta2 once (the command terms are formed once
        # per step in ``integrate``): u_dot = k_uw omega^2 - k_uu u + b_u,
        # omega_dot = omega (k_wu u - k_ww) + b_w.
        k_uw, k_uu = const(t3 / t1), const(t4 / t1)
        k_wu, k_ww = const(-t5 / t2), const(t6 / t2)
        inv_t1, inv_t2 = const(1.0 / t1), const(1.0 / t2)
        a = const(self.a)
        sin, cos, clip = ops.sin, ops.cos, ops.clip
        disturbance = self.disturbance
        dx, dy, _, du, dw = (const(v) for v in disturbance or (0.0,) * 5)
        saturated = self.accel_limit is not None
        u_dot_max, omega_dot_max = self.accel_limit if saturated else (0.0, 0.0)
        step_constants: list[Any] = [None, None]  # [h, (h, h/2, h/6, h/3) as constants]

        def inputs(u_ref: Any, omega_ref: Any) -> tuple[Any, Any]:
            """The command terms ``(b_u, b_w)`` of u_dot and omega_dot (with delta)."""
            b_u, b_w = u_ref * inv_t1, omega_ref * inv_t2
            if disturbance is not None:
                b_u, b_w = b_u + du, b_w + dw
            return b_u, b_w

        def rates(cos_psi: Any, sin_psi: Any, u: Any, omega: Any, b_u: Any,
                  b_w: Any) -> tuple:
            a_omega = a * omega
            x_dot = u * cos_psi - a_omega * sin_psi
            y_dot = u * sin_psi + a_omega * cos_psi
            u_dot = k_uw * omega * omega - k_uu * u + b_u
            omega_dot = omega * (k_wu * u - k_ww) + b_w
            if disturbance is not None:
                x_dot, y_dot = x_dot + dx, y_dot + dy
            if saturated:
                u_dot = clip(u_dot, -u_dot_max, u_dot_max)
                omega_dot = clip(omega_dot, -omega_dot_max, omega_dot_max)
            return x_dot, y_dot, u_dot, omega_dot

        def integrate(state: Sequence[Any], command: Sequence[Any], h: float, n: int,
                      heading: Sequence[Any] | None = None) -> tuple:
            # Classical RK4 on eq. 1 with the heading carried as the unit vector
            # (cos psi, sin psi), whose rates are (-omega sin psi, omega cos psi): the
            # stages need no sine. After each sub-step the vector is taken again from
            # the integrated psi. Eq. 1 does not depend on the position, so stage
            # positions are never formed.
            x, y, psi, u, omega = state
            b_u, b_w = inputs(*command)
            if step_constants[0] != h:
                step_constants[:] = h, (const(h), const(0.5 * h), const(h / 6.0),
                                        const(h / 3.0))
            h, hh, h6, h3 = step_constants[1]
            c1, s1 = (cos(psi), sin(psi)) if heading is None else heading
            for i in range(n):
                if i:
                    c1, s1 = cos(psi), sin(psi)
                vx1, vy1, du1, dw1 = rates(c1, s1, u, omega, b_u, b_w)
                turn, w2 = hh * omega, omega + hh * dw1
                c2, s2 = c1 - s1 * turn, s1 + c1 * turn
                vx2, vy2, du2, dw2 = rates(c2, s2, u + hh * du1, w2, b_u, b_w)
                turn, w3 = hh * w2, omega + hh * dw2
                c3, s3 = c1 - s2 * turn, s1 + c2 * turn
                vx3, vy3, du3, dw3 = rates(c3, s3, u + hh * du2, w3, b_u, b_w)
                turn, w4 = h * w3, omega + h * dw3
                c4, s4 = c1 - s3 * turn, s1 + c3 * turn
                vx4, vy4, du4, dw4 = rates(c4, s4, u + h * du3, w4, b_u, b_w)
                x = x + (h6 * (vx1 + vx4) + h3 * (vx2 + vx3))
                y = y + (h6 * (vy1 + vy4) + h3 * (vy2 + vy3))
                psi = psi + (h6 * (omega + w4) + h3 * (w2 + w3))
                u = u + (h6 * (du1 + du4) + h3 * (du2 + du3))
                omega = omega + (h6 * (dw1 + dw4) + h3 * (dw2 + dw3))
            return (x, y, psi, u, omega)

        cache[key] = (rates, integrate, inputs)
        return cache[key]

    def __getstate__(self) -> dict[str, Any]:
        # The compiled closures are rebuilt on demand; they do not pickle.
        return {k: v for k, v in self.__dict__.items() if k != "_compiled_cache"}

    def derivatives(self, state: Sequence[Any], command: Sequence[Any], ops: Any = NUMPY) -> tuple:
        """Right-hand side of eq. 1 (with delta of eq. 3 and the acceleration saturation)."""
        _, _, psi, u, omega = state
        rates, _, inputs = self._compiled(ops)
        x_dot, y_dot, u_dot, omega_dot = rates(ops.cos(psi), ops.sin(psi), u, omega,
                                               *inputs(*command))
        return (x_dot, y_dot, omega, u_dot, omega_dot)

    def step(
        self,
        state: Sequence[Any],
        command: Sequence[Any],
        dt: float,
        *,
        substeps: int | None = None,
        ops: Any = NUMPY,
    ) -> tuple:
        """Advance ``state`` by ``dt`` seconds under a constant ``command`` (RK4)."""
        n = self.substeps(dt) if substeps is None else int(substeps)
        return self._compiled(ops)[1](state, command, dt / n, n)

    def step_array(
        self, state: np.ndarray, command: np.ndarray, dt: float, *, substeps: int | None = None
    ) -> np.ndarray:
        """:meth:`step` on arrays: ``state`` of shape ``(5,)`` or ``(n, 5)``, ``command`` of
        shape ``(2,)`` or ``(n, 2)``; returns the same shape as ``state``."""
        state = np.asarray(state, dtype=np.float64)
        command = np.asarray(command, dtype=np.float64)
        if state.ndim == 1:
            out = self.step(tuple(float(v) for v in state), tuple(float(v) for v in command),
                            dt, substeps=substeps, ops=SCALAR)
            return np.array(out, dtype=np.float64)
        out = self.step(tuple(state.T), tuple(command.T), dt, substeps=substeps, ops=NUMPY)
        return np.stack(out, axis=-1)

    def derivatives_array(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """:meth:`derivatives` on arrays of shape ``(n, 5)`` and ``(n, 2)``."""
        state = np.atleast_2d(np.asarray(state, dtype=np.float64))
        command = np.atleast_2d(np.asarray(command, dtype=np.float64))
        return np.stack(self.derivatives(tuple(state.T), tuple(command.T), NUMPY), axis=-1)
