"""Pure pursuit, the classic path follower of agricultural guidance (Coulter 1992,
"Implementation of the pure pursuit path tracking algorithm", CMU-RI-TR-92-01), acting on
the observation's preview of the reference.

The path is the polyline through the current reference ``h_d(t) - h`` and the preview
points ``h_d(t + k preview_dt) - h``, k = 1..K, in the body frame (x forward, y left).
The goal point g is where the polyline leaves the circle of radius
``L = lookahead + lookahead_time |hd_dot|`` around h, interpolated on the segment that
crosses it (if the whole preview lies inside, the last preview point; if even
``h_d(t)`` lies outside, ``h_d(t)``).

Classic pure pursuit puts the axle on the arc through g, ``kappa = 2 y_L / L^2``. Here
the controlled point h is ``a`` ahead of the axle (Fig. 2 of the paper), so the arc is
chosen for h: turning with curvature kappa about the centre (0, 1/kappa) of the axle
frame, h (at (a, 0) there) moves on a circle of the same centre, which passes through g
(``(g_x + a, g_y)`` in the axle frame) for::

    kappa = 2 g_y / (g_x^2 + g_y^2 + 2 a g_x)        (= 2 y_L / L^2 for a = 0)

and h then moves ``sqrt(1 + (a kappa)^2)`` times faster than the axle. The commands::

    v_h   = |hd_dot| + speed_lead d|hd_dot|/dt + k_along x_err
    u     = max(v_h, 0) / sqrt(1 + (a kappa)^2),   omega = kappa max(u, |hd_dot| / sqrt(..))
    nu    = [u, omega] + k_velocity ([u, omega] - [u, omega]_measured)

``x_err`` is the forward component of ``h_d - h``: pure pursuit only steers, and a
time-parametrised reference also needs the speed kept up; ``d|hd_dot|/dt =
hd_dot . hd_ddot / |hd_dot|`` from the observation. The last line is a proportional
velocity loop on the measured ``velocity``, as a practitioner's speed and yaw-rate
controller would add; it compensates the model's lag and the ``theta_3 omega^2`` speed-up
in turns (eq. 1). The yaw floor keeps a robot that waits for the reference (u = 0)
turning toward it.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from .base import (
    BaselineController,
    ControllerContext,
    Fields,
    Num,
    non_negative_gain as _non_negative,
    positive_gain,
)


class PurePursuitController(BaselineController):
    """Pure pursuit on the preview points (needs ``preview_steps >= 1``).

    Defaults: the best of a hand grid over lookahead_time {0.3, 0.4, 0.6}, k_along
    {2, 3}, k_velocity {1, 2} (speed_lead 0.5, lookahead 0.1 m) on the figure eight
    started on the reference, dynamics None and "slow": lap-2 RMS error 0.039 m on both
    (tests/test_pure_pursuit.py measures and bounds it). On "very_slow" it loses the
    reference from the start, as the paper's controllers can.

    Arguments:
        context: the environment's declared configuration.
        lookahead: constant part [m] of the lookahead distance, > 0.
        lookahead_time: speed-proportional part [s] of the lookahead, >= 0.
        k_along: gain [1/s] on the forward position error, > 0.
        speed_lead: lead [s] on the reference speed's rate of change, >= 0.
        k_velocity: gain [-] of the velocity loop on the measured (u, omega), >= 0.
    """

    name = "pure_pursuit"

    def __init__(
        self,
        context: ControllerContext,
        *,
        lookahead: float = 0.1,
        lookahead_time: float = 0.3,
        k_along: float = 3.0,
        speed_lead: float = 0.5,
        k_velocity: float = 2.0,
    ) -> None:
        super().__init__(context)
        if "preview_body" not in context.layout.slices:
            raise ValueError("pure pursuit needs the preview points: make the env with "
                             "preview_steps >= 1")
        self.lookahead = positive_gain("lookahead", lookahead)
        self.lookahead_time = _non_negative("lookahead_time", lookahead_time)
        self.k_along = positive_gain("k_along", k_along)
        self.speed_lead = _non_negative("speed_lead", speed_lead)
        self.k_velocity = _non_negative("k_velocity", k_velocity)
        self.preview = context.layout.preview_steps

    def path(self, fields: Fields) -> np.ndarray:
        """Reference polyline ``(n_envs, K + 1, 2)`` relative to h, body frame."""
        cos, sin = fields["heading"].T
        ex, ey = fields["position_error"].T
        now = np.stack([cos * ex + sin * ey, -sin * ex + cos * ey], -1)
        preview = fields["preview_body"].reshape(len(now), -1, 2)
        return np.concatenate([now[:, None], preview], axis=1)

    def goal(self, points: np.ndarray, radius: np.ndarray) -> np.ndarray:
        """Where the polyline ``points`` ``(n, K + 1, 2)`` (about the origin) first leaves
        the circle of ``radius`` ``(n,)``; see the module docstring for the fallbacks."""
        r = radius[:, None]
        dist = np.hypot(points[..., 0], points[..., 1])
        p0, p1 = points[:, :-1], points[:, 1:]
        leaves = (dist[:, :-1] < r) & (dist[:, 1:] >= r)
        d = p1 - p0
        # |p0 + f d| = r: a f^2 + 2 b f + c = 0, root in [0, 1] for a leaving segment.
        a = np.maximum(np.sum(d * d, -1), 1e-12)
        b = np.sum(p0 * d, -1)
        c = np.sum(p0 * p0, -1) - r * r
        f = np.clip((-b + np.sqrt(np.maximum(b * b - a * c, 0.0))) / a, 0.0, 1.0)
        crossing = p0 + f[..., None] * d
        first = np.argmax(leaves, axis=1)
        rows = np.arange(len(points))
        goal = np.where(leaves.any(axis=1)[:, None], crossing[rows, first], points[:, -1])
        return np.where((dist[:, 0] >= radius)[:, None], points[:, 0], goal)

    def act(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        vel, acc = fields["reference_velocity"], fields["reference_acceleration"]
        speed = np.hypot(*vel.T)
        speed_dot = np.sum(vel * acc, -1) / np.maximum(speed, 1e-9)
        pts = self.path(fields)
        goal = self.goal(pts, self.lookahead + self.lookahead_time * speed)
        u, omega = fields["velocity"].T
        return np.stack(self._command(speed, speed_dot, pts[:, 0, 0], goal[:, 0], goal[:, 1],
                                      u, omega, np.maximum, np.sqrt), axis=-1)

    def _command(self, speed: Num, speed_dot: Num, ahead: Num, gx: Num, gy: Num, u: Num,
                 omega: Num, maximum: Callable[[Num, float], Num],
                 sqrt: Callable[[Num], Num]) -> tuple[Num, Num]:
        """The commands from the goal point ``(gx, gy)`` (body frame) on components: a
        batch's columns with ``np.maximum`` and ``np.sqrt``, or one env's floats with
        :func:`maximum` and ``math.sqrt`` (both correctly rounded)."""
        a = self.context.a
        kappa = 2.0 * gy / maximum(gx * gx + gy * gy + 2.0 * a * gx, 1e-9)
        v_h = speed + self.speed_lead * speed_dot + self.k_along * ahead
        a_kappa = a * kappa
        # h's speed / the axle's on the arc; a * a, not a ** 2: pow(a, 2) of the C library
        # can round differently from the product NumPy's ** 2 computes
        scale = sqrt(1.0 + a_kappa * a_kappa)
        u_cmd = maximum(v_h, 0.0) / scale
        # Turn at least as if moving at the reference speed (a robot that waits for the
        # reference, u = 0, still turns toward it).
        omega_cmd = maximum(u_cmd, speed / scale) * kappa
        return (u_cmd + self.k_velocity * (u_cmd - u),
                omega_cmd + self.k_velocity * (omega_cmd - omega))

    def act_one(self, row: list[float], fresh: bool) -> tuple[float, float]:
        at = self.at
        i, j = at["reference_velocity"], at["reference_acceleration"]
        vx, vy, ax, ay = row[i], row[i + 1], row[j], row[j + 1]
        cos, sin = self.heading_one(row)
        speed = float(np.hypot(vx, vy))  # np.hypot: math.hypot rounds differently
        speed_dot = (vx * ax + vy * ay) / maximum(speed, 1e-9)
        e = at["position_error"]
        ex, ey = row[e], row[e + 1]
        p = at["preview_body"]
        xs = [cos * ex + sin * ey, *row[p:p + 2 * self.preview:2]]
        ys = [-sin * ex + cos * ey, *row[p + 1:p + 2 * self.preview:2]]
        radius = self.lookahead + self.lookahead_time * speed
        # goal(): the first segment that leaves the circle, else the last point; h_d(t)
        # itself when it lies outside
        dist = [float(np.hypot(xs[0], ys[0]))]
        gx, gy = xs[-1], ys[-1]
        if dist[0] >= radius:
            gx, gy = xs[0], ys[0]
        else:
            for k in range(1, len(xs)):
                dist.append(float(np.hypot(xs[k], ys[k])))
                if dist[k - 1] < radius and dist[k] >= radius:
                    x0, y0, dx, dy = xs[k - 1], ys[k - 1], xs[k] - xs[k - 1], ys[k] - ys[k - 1]
                    qa = maximum(dx * dx + dy * dy, 1e-12)
                    qb = x0 * dx + y0 * dy
                    qc = x0 * x0 + y0 * y0 - radius * radius
                    f = (-qb + math.sqrt(maximum(qb * qb - qa * qc, 0.0))) / qa
                    f = min(maximum(f, 0.0), 1.0)
                    gx, gy = x0 + f * dx, y0 + f * dy
                    break
        v = at["velocity"]
        return self._command(speed, speed_dot, xs[0], gx, gy, row[v], row[v + 1], maximum,
                             math.sqrt)


def maximum(x: float, y: float) -> float:
    """``np.maximum`` on two floats: NaN propagates, and of two equal numbers (+0 and -0)
    the second is returned, as NumPy does."""
    return x if x > y or x != x else y
