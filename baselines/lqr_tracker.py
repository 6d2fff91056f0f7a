"""An LQR tracker on the kinematic unicycle with the look-ahead point h, linearised
about the reference (the point-offset unicycle model of Siciliano, Sciavicco, Villani
and Oriolo 2009, "Robotics: Modelling, Planning and Control", sec. 11.6.3; the linear
tracker about the reference as in Klancar, Zdesar, Blazic and Skrjanc 2017, "Wheeled
Mobile Robotics", sec. 3.3.4; the discrete LQR of Anderson and Moore 1990, "Optimal
Control: Linear Quadratic Methods", ch. 2), through the observation.

h moves with ``h_dot = A(psi) [u, omega]`` (eq. 5 of the paper). In the body frame the
error ``e = R(-psi) (h_d - h)`` obeys::

    e_dot = -omega J e + R(-psi) hd_dot - [u, a omega],      J = [[0, -1], [1, 0]]

The reference command ``nu_d = [v_x, v_y / a]``, ``v = R(-psi) hd_dot``, holds ``e = 0``;
about it (``delta = nu - nu_d``, products of errors dropped)::

    e_dot = [[0, omega_d], [-omega_d, 0]] e - diag(1, a) delta

a linear system whose rotation coupling changes with the reference yaw rate
``omega_d``. It is discretised for the control period (``A_d`` the exact rotation,
``B_d = -dt diag(1, a)``) and the gain ``delta = -K e`` solves the discrete Riccati
equation of the costs ``Q = diag(q_along, q_lateral)``, ``R = diag(r_u, r_omega)`` at
each step, by Riccati iterations warm-started from the previous step's solution
(gain scheduling on omega_d). A lead on the reference (``speed_lead hd_ddot`` added
to hd_dot) and the proportional velocity loop of :mod:`rowbot_baselines.pure_pursuit`
compensate the lag of eq. 1's dynamics::

    nu = nu_d - K e,    nu <- nu + k_velocity (nu - [u, omega]_measured)
"""

from __future__ import annotations

import numpy as np

from .base import (
    BaselineController,
    BatchMemory,
    ControllerContext,
    Fields,
    non_negative_gain,
    positive_gain,
)

RICCATI_ITERATIONS = (100, 5)
"""Riccati iterations at an episode start (from Q) and per step after it (from the
previous step's solution: the reference yaw rate changes little in one period)."""


def riccati_gain(a_d: np.ndarray, b_d: np.ndarray, q: np.ndarray, r: np.ndarray,
                 p: np.ndarray, iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """``(K, P)`` of the discrete LQR after ``iterations`` Riccati iterations from ``p``
    (batches ``(n, 2, 2)``: ``a_d``, ``b_d``, ``p``; ``q``, ``r`` ``(2, 2)``)."""
    at, bt = a_d.transpose(0, 2, 1), b_d.transpose(0, 2, 1)
    for _ in range(iterations):
        pb = p @ b_d
        k = np.linalg.solve(r + bt @ pb, bt @ p @ a_d)
        p = q + at @ p @ a_d - at @ pb @ k
        p = 0.5 * (p + p.transpose(0, 2, 1))
    k = np.linalg.solve(r + bt @ p @ b_d, bt @ p @ a_d)
    return k, p


class LQRTrackerController(BaselineController):
    """The scheduled LQR of the module docstring (needs ``a > 0``).

    Defaults: the best of a hand grid over q_along = q_lateral {3, 10, 30}, r_omega
    {0.1, 1}, k_velocity {0, 1, 2} (r_u = 1) on the figure eight (seed 0, dynamics
    "slow" and "fast"), the worst settled RMS error of the two: 0.064 m. Stiffer
    points (q = 30, r_omega = 0.1) track better without saturation (0.032 m) but turn
    the robot round on "slow": the heading of h is not controlled (zero dynamics).
    tests/test_stanley_lqr.py measures and bounds the error.

    Arguments:
        context: the environment's declared configuration.
        q_along, q_lateral: weights [1/m^2] of the body-frame errors, > 0.
        r_u, r_omega: weights of the command corrections [s^2/m^2, s^2/rad^2], > 0.
        speed_lead: lead [s] on the reference velocity, >= 0.
        k_velocity: gain [-] of the velocity loop on the measured (u, omega), >= 0.
    """

    name = "lqr"

    def __init__(
        self,
        context: ControllerContext,
        *,
        q_along: float = 30.0,
        q_lateral: float = 30.0,
        r_u: float = 1.0,
        r_omega: float = 1.0,
        speed_lead: float = 0.5,
        k_velocity: float = 1.0,
    ) -> None:
        super().__init__(context)
        if context.a <= 0.0:
            raise ValueError("the LQR tracker needs a > 0 (h ahead of the axle): at a = 0 "
                             "the lateral error is not controllable by the linearisation")
        self.Q = np.diag([positive_gain("q_along", q_along),
                          positive_gain("q_lateral", q_lateral)])
        self.R = np.diag([positive_gain("r_u", r_u), positive_gain("r_omega", r_omega)])
        self.speed_lead = non_negative_gain("speed_lead", speed_lead)
        self.k_velocity = non_negative_gain("k_velocity", k_velocity)
        self.memory = BatchMemory(riccati=self.Q)

    def memories(self) -> tuple[BatchMemory, ...]:
        return (self.memory,)

    def act(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        dt, a = self.context.dt, self.context.a
        cos, sin = fields["heading"].T
        vel = fields["reference_velocity"] + (
            self.speed_lead * fields["reference_acceleration"])
        acc = fields["reference_acceleration"]
        ex, ey = fields["position_error"].T

        def body(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return cos * v[:, 0] + sin * v[:, 1], -sin * v[:, 0] + cos * v[:, 1]

        vx, vy = body(vel)
        speed2 = np.maximum(np.sum(vel * vel, -1), 1e-12)
        omega_d = (vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]) / speed2  # path yaw rate
        turn = omega_d * dt
        n = len(vx)
        a_d = np.empty((n, 2, 2))
        a_d[:, 0, 0] = a_d[:, 1, 1] = np.cos(turn)
        a_d[:, 0, 1], a_d[:, 1, 0] = np.sin(turn), -np.sin(turn)
        b_d = np.zeros((n, 2, 2))
        b_d[:, 0, 0], b_d[:, 1, 1] = -dt, -dt * a
        k, self.memory["riccati"] = riccati_gain(a_d, b_d, self.Q, self.R,
                                                 self.memory["riccati"],
                                                 RICCATI_ITERATIONS[0 if fresh.any() else 1])
        e = np.stack(body(np.stack([ex, ey], -1)), -1)
        nu = np.stack([vx, vy / a], -1) - np.einsum("nij,nj->ni", k, e)
        return nu + self.k_velocity * (nu - fields["velocity"])
