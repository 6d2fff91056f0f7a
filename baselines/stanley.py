"""The Stanley path tracker (Thrun et al. 2006, "Stanley: the robot that won the DARPA
Grand Challenge", J. Field Robotics 23(9), sec. 9.2; Hoffmann, Tomlin, Montemerlo and
Thrun 2007, "Autonomous automobile trajectory tracking for off-road driving: controller
design, experimental validation and racing", ACC, eq. 5), through the observation.

Stanley steers the front axle, the point ahead of the rear axle that the path is
tracked by; here that point is h, ``a`` ahead of the wheel axle (Fig. 2 of the paper).
The path point is the reference ``h_d(t)`` (a time-parametrised path: the nearest point
is replaced by the current one), its tangent ``t = hd_dot / |hd_dot|`` (the robot's
heading if the reference stands still), the heading error ``psi_e = angle(t) - psi``
and the cross-track error ``e`` the component of ``h_d - h`` to the left of t. Stanley's
steering law ``delta = psi_e + atan(k e / (k_soft + v))`` becomes a yaw-rate command on
a unicycle, with the path's own yaw rate as feedforward::

    omega = kappa |hd_dot| + k_heading (psi_e + atan(k_e e / (k_soft + |hd_dot|)))
    u     = |hd_dot| + speed_lead d|hd_dot|/dt + k_along e_along
    nu    = [u, omega] + k_velocity ([u, omega] - [u, omega]_measured)

with ``kappa = (hd_dot x hd_ddot) / |hd_dot|^3`` the path's curvature, ``e_along`` the
component of ``h_d - h`` along t (a time-parametrised reference also needs the speed
kept up, as in :mod:`rowbot_baselines.pure_pursuit`), and the same proportional
velocity loop on the measured ``velocity`` as pure pursuit.
"""

from __future__ import annotations

import numpy as np

from .base import BaselineController, ControllerContext, Fields, non_negative_gain, positive_gain


class StanleyController(BaselineController):
    """Stanley's law on the current reference point (no preview needed).

    Defaults: the best of a hand grid over k_e {1, 2, 4}, k_heading {2, 3, 4},
    k_velocity {0, 1, 2} on the figure eight (seed 0, dynamics "slow" and "fast"), the
    worst settled RMS error of the two: 0.061 m (k_e = 2 or 4 loses the reference on
    "slow"). tests/test_stanley_lqr.py measures and bounds the error.

    Arguments:
        context: the environment's declared configuration.
        k_e: gain [1/s] of the cross-track term (Stanley's k), > 0.
        k_soft: softening speed [m/s] in the cross-track term, > 0.
        k_heading: gain [1/s] from the steering angle to the yaw rate, > 0.
        k_along: gain [1/s] on the along-track position error, > 0.
        speed_lead: lead [s] on the reference speed's rate of change, >= 0.
        k_velocity: gain [-] of the velocity loop on the measured (u, omega), >= 0.
    """

    name = "stanley"

    def __init__(
        self,
        context: ControllerContext,
        *,
        k_e: float = 1.0,
        k_soft: float = 0.05,
        k_heading: float = 3.0,
        k_along: float = 3.0,
        speed_lead: float = 0.5,
        k_velocity: float = 2.0,
    ) -> None:
        super().__init__(context)
        self.k_e = positive_gain("k_e", k_e)
        self.k_soft = positive_gain("k_soft", k_soft)
        self.k_heading = positive_gain("k_heading", k_heading)
        self.k_along = positive_gain("k_along", k_along)
        self.speed_lead = non_negative_gain("speed_lead", speed_lead)
        self.k_velocity = non_negative_gain("k_velocity", k_velocity)

    def act(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        vel, acc = fields["reference_velocity"], fields["reference_acceleration"]
        cos, sin = fields["heading"].T
        ex, ey = fields["position_error"].T
        speed = np.hypot(*vel.T)
        moving = speed > 1e-6
        safe = np.maximum(speed, 1e-6)
        tx = np.where(moving, vel[:, 0] / safe, cos)
        ty = np.where(moving, vel[:, 1] / safe, sin)
        along, cross = tx * ex + ty * ey, tx * ey - ty * ex
        psi_e = np.arctan2(cos * ty - sin * tx, cos * tx + sin * ty)  # angle(t) - psi
        kappa = np.where(moving, (vel[:, 0] * acc[:, 1] - vel[:, 1] * acc[:, 0]) / safe**3, 0.0)
        steer = psi_e + np.arctan(self.k_e * cross / (self.k_soft + speed))
        omega = kappa * speed + self.k_heading * steer
        speed_dot = np.sum(vel * acc, -1) / safe
        u = speed + self.speed_lead * speed_dot + self.k_along * along
        nu = np.stack([u, omega], axis=-1)
        return nu + self.k_velocity * (nu - fields["velocity"])
