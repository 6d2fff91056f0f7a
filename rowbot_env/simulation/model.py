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

The formulas and the integrator live in :mod:`rowbot_env.simulation.dynamics`, written once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rowbot_env.simulation.dynamics import (
    STEP_ROWS,
    Plant,
    substeps_for,
    theta_checked,
)
from rowbot_env.validation import float_vector, in_range, positive_float

STATE_NAMES: tuple[str, ...] = ("x", "y", "psi", "u", "omega")
"""Names of the five state components, in order (SI units: m, m, rad, m/s, rad/s)."""
COMMAND_NAMES: tuple[str, ...] = ("u_ref", "omega_ref")
"""Names of the two command components, in order (m/s, rad/s)."""
MAX_A_M = 10.0
"""[m] the largest distance ``a`` from the wheel axle to h (the paper's robot: 0.1 m; a
large field robot: a metre or two). Issue 19: ``a = 1e30`` was accepted and diverged at
step 0."""

# Published parameter sets (each line names its publication). Units: theta1 [s], theta2 [s],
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


def resolve_theta(theta: str | Sequence[float] | np.ndarray,
                  name: str = "theta") -> tuple[float, ...]:
    """Return the 6 parameters theta1..theta6 of eq. 1 from a preset name or 6 numbers.

    Raises ``ValueError`` for an unknown preset, a wrong length, a non-finite entry,
    ``theta1 <= 0`` / ``theta2 <= 0`` (they divide the accelerations in eq. 1), or
    ``theta4 <= 0`` / ``theta6 <= 0`` (a robot that accelerates by itself).
    """
    if isinstance(theta, str):
        if theta not in THETA_PRESETS:
            raise ValueError(
                f"{name} preset {theta!r} is unknown; valid presets: {sorted(THETA_PRESETS)}"
            )
        return THETA_PRESETS[theta]
    values = float_vector(name, theta, 6)
    theta_checked(values, name)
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
    """Eq. 1 with one robot's parameters, for direct use (tests, studies): the
    environments hold the same parameters as run-time arrays
    (:class:`rowbot_env.simulation.dynamics.Plant`) and integrate with the same
    :func:`rowbot_env.simulation.dynamics.rk4`.

    Arguments:
        theta: theta1..theta6 of eq. 1 (use :func:`resolve_theta` for presets).
        a: distance from the wheel axle to the controlled point h [m], from 0 to
            :data:`MAX_A_M`.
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
        object.__setattr__(self, "a", in_range("a", self.a, 0.0, MAX_A_M, " m"))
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
        return t1 / t4, t2 / t6

    def substeps(self, dt: float) -> int:
        """Number of RK4 sub-steps for a control period ``dt`` [s]
        (:func:`rowbot_env.simulation.dynamics.substeps_for`)."""
        return int(substeps_for(np.array([self.theta]), dt)[0])

    def plant(self, num_robots: int, dt: float) -> Plant:
        """This robot's parameters for ``num_robots`` robots and control period ``dt``."""
        plant = Plant(num_robots, dt, self.a)
        plant.set(theta=self.theta,
                  accel_limit=(math.inf, math.inf) if self.accel_limit is None
                  else self.accel_limit,
                  disturbance=self.disturbance or (0.0,) * 5)
        return plant

    def step_array(
        self, state: np.ndarray, command: np.ndarray, dt: float, *, substeps: int | None = None
    ) -> np.ndarray:
        """Advance ``state`` by ``dt`` seconds under a constant ``command`` (RK4 of eq. 1):
        ``state`` of shape ``(5,)`` or ``(n, 5)``, ``command`` of shape ``(2,)`` or
        ``(n, 2)``; returns the same shape as ``state``. ``substeps`` overrides the
        sub-step count."""
        state = np.asarray(state, dtype=np.float64)
        command = np.broadcast_to(np.asarray(command, dtype=np.float64),
                                  (*state.shape[:-1], 2))
        block = np.ascontiguousarray(np.atleast_2d(state).T)
        plant = self.plant(block.shape[1], dt)
        n = plant.substeps if substeps is None else np.full(block.shape[1], int(substeps))
        from rowbot_env.simulation.compiled_batch import integrate  # the batch's RK4

        out = np.empty((STEP_ROWS, block.shape[1]))
        integrate(block, np.ascontiguousarray([np.cos(block[2]), np.sin(block[2])]),
                  np.ascontiguousarray(np.atleast_2d(command).T), plant.coefficients,
                  plant.a, dt / n, n.astype(np.int64), out)
        return out[:5].T.reshape(state.shape)

    def derivatives_array(self, state: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Right-hand side of eq. 1 (with delta of eq. 3 and the acceleration saturation)
        on arrays of shape ``(n, 5)`` and ``(n, 2)``: rows ``(x_dot, y_dot, psi_dot,
        u_dot, omega_dot)``."""
        state = np.atleast_2d(np.asarray(state, dtype=np.float64))
        command = np.broadcast_to(np.atleast_2d(np.asarray(command, dtype=np.float64)),
                                  (len(state), 2))
        from rowbot_env.simulation.compiled_batch import derivatives  # rates per robot

        out = np.empty((5, len(state)))
        derivatives(np.ascontiguousarray(state.T), np.ascontiguousarray(command.T),
                    self.plant(1, 1e-3).coefficients, self.a, out)  # dt: unused
        return out.T
