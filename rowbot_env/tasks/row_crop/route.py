"""The row-crop route: along each row centre, a headland turn into the next row, back.

The route is a :class:`~rowbot_env.simulation.trajectories.Trajectory` for the point h (Fig. 2 of
the paper, a = 0.10 m ahead of the wheel axle), so every baseline follows it unchanged.
It is a path of segments parametrised by arc length s [m] (straight lines, clothoids and
circular arcs, all written as "curvature linear in s") plus a speed profile s(t):

* geometry, world frame: heading ``theta(s) = theta_0 + kappa_0 sigma + kappa' sigma^2/2``
  and curvature ``kappa(s) = kappa_0 + kappa' sigma`` in closed form; the position
  ``p(s) = p_0 + int_0^sigma (cos theta, sin theta)`` by 24-point Gauss-Legendre
  quadrature (exact to rounding for the short clothoids and arcs used here);
* timing: on each segment the speed goes from v0 to v1 by a cosine ramp in time,
  ``s_dot = v0 + (v1 - v0)(1 - cos(pi t'/tau))/2`` (C1 speed, continuous acceleration),
  with ``s`` and ``s_ddot`` in closed form;
* velocity ``T(s) s_dot`` and acceleration ``T(s) s_ddot + kappa N(s) s_dot^2``
  (T the unit tangent, N the unit normal to its left), analytic.

Headland turns are continuous-curvature turns as planned for field machines (clothoids
ramping from 0 to 1/R inside Dubins-like U- and Omega-turns: Sabelhaus et al. 2013;
Backman et al. 2015, Biosystems Engineering). Each turn is three continuous-curvature
(CC) turns of deflections ``(-alpha, pi + 2 alpha, -alpha)`` (toward the next row
positive), or, when the row gap allows it, the flat U-turn: a CC quarter turn, a
straight across the headland and a CC quarter turn.

* ``"u"``: the flat U-turn; with the default ``turn_radius=None`` its radius is fitted
  to the gap (the gentlest turn that lands on the next row).
* ``"omega"``: the three-part turn, alpha found by bisection so that it lands on the
  next row; alpha > 0 is the Omega (bulb) turn, turning away from the next row first,
  which field machines use when the gap is narrower than their turning circle (alpha < 0
  is a U-turn whose curvature dips between its parts, and is reported as ``"u"``).

The turn geometry is in :mod:`rowbot_env.tasks.row_crop.turns`.

**Default pattern**: U-turns into the neighbouring row. The default gap of 0.75 m fits a
flat U-turn of radius 0.30 m (clothoid length 0.5 R), above the default minimum radius
of 0.2 m, and such a turn fits in the 2 m headland with the body clearance, so neither
the longer Omega turn nor skipping rows (which would need the headland longer and the
row order more complex) is needed. ``turn="auto"`` switches to the Omega turn at
``min_turn_radius`` when the fitted U-turn would be tighter than that.

Speed: rows at ``working_speed``; each turn at a lower constant speed so that
``|omega| = kappa v`` and ``|omega_dot| = kappa' v^2`` stay within ``margin`` times the
limits; speed changes happen on straights in the headland (before and after each turn,
from rest at the start, to rest at the end), with ``|u_dot| <= margin u_dot_max``. The
route starts and ends at rest in the headland and holds its last point afterwards.
With ``row_speed_profile`` (issue 17 part 2) each row is K - 1 straight pieces whose
speeds follow the profile by the same cosine ramps, up to the command limit itself.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass
from collections.abc import Sequence
from typing import cast

import numpy as np

from rowbot_env._typing import FloatArray

from rowbot_env.tasks.row_crop import centre_line
from rowbot_env.tasks.row_crop.field import CropField
from rowbot_env.simulation.trajectories import ComponentsOf, ScalarComponents, Trajectory
from rowbot_env.tasks.row_crop.turns import GL_NODES, Piece, advance, integrate, quarter_tangent, turn_pieces
from rowbot_env.validation import choice, positive_float

# Command limits: the environments' default command_limit (|u_ref|, |omega_ref|).
DEFAULT_SPEED_LIMIT = 1.0  # [m/s]
DEFAULT_YAW_RATE_LIMIT = 3.0  # [rad/s]
# Acceleration limits of the "slow" dynamics preset: the saturations published with the
# Pioneer 3-DX model in Martins' model library (MATLAB File Exchange 44850).
DEFAULT_ACCEL_LIMIT = 0.3  # [m/s^2]
DEFAULT_YAW_ACCEL_LIMIT = 1.745  # [rad/s^2]
DEFAULT_MARGIN = 0.8
"""Fraction of every limit the route may use (project choice: room for the feedback)."""
DEFAULT_A = 0.10
"""[m] wheel axle to the point h (the paper, sec. IV)."""
DEFAULT_MIN_TURN_RADIUS = 0.2
"""[m] project choice, 2 a: on a circle of radius R the axle lags h's path by
asin(a / R) <= 30 deg, and the point h cannot be steered on radii <= a at all."""
DEFAULT_BODY_CLEARANCE = 0.55
"""[m] room kept between the route and the headland's outer edge: half the robot's
length c = 1.1 m (the paper, sec. IV)."""
DEFAULT_WORKING_SPEED = 0.5
"""[m/s] speed along the rows (project choice: 4 rows of 10 m in under 2 minutes)."""
DEFAULT_CLOTHOID_RATIO = 0.5
"""Clothoid length / turn radius (project choice: each clothoid turns 0.25 rad)."""
TURN_PATTERNS = ("auto", "u", "omega")
CURVE_TABLE_STEP = 0.25
"""[m] station between the entries of a curved row's arc-length table (the start of
:meth:`RowRoute._station`'s Newton steps)."""



@dataclass(frozen=True)
class DriveLimits:
    """Limits the route respects for the point h, each scaled by ``margin``.

    Attributes:
        speed: |u| max [m/s]; yaw_rate: |omega| max [rad/s] (the command limits).
        accel: |u_dot| max [m/s^2]; yaw_accel: |omega_dot| max [rad/s^2] (the
            acceleration saturation of the dynamics preset, default "slow").
        margin: fraction in (0, 1] of each limit the route uses.
        a: distance [m] from the wheel axle to h.
    """

    speed: float = DEFAULT_SPEED_LIMIT
    yaw_rate: float = DEFAULT_YAW_RATE_LIMIT
    accel: float = DEFAULT_ACCEL_LIMIT
    yaw_accel: float = DEFAULT_YAW_ACCEL_LIMIT
    margin: float = DEFAULT_MARGIN
    a: float = DEFAULT_A

    def __post_init__(self) -> None:
        for name in ("speed", "yaw_rate", "accel", "yaw_accel", "margin"):
            object.__setattr__(self, name, positive_float(name, getattr(self, name)))
        if self.margin > 1.0:
            raise ValueError(f"margin must be in (0, 1], got {self.margin!r}")
        object.__setattr__(self, "a", positive_float("a", self.a, allow_zero=True))


def _ramp_length(v0: float, v1: float, accel: float) -> float:
    """Distance [m] of a cosine speed ramp v0 -> v1 with peak |s_ddot| = ``accel``:
    duration tau = pi |dv| / (2 accel), distance (v0 + v1) tau / 2."""
    return (v0 + v1) / 2.0 * math.pi * abs(v1 - v0) / (2.0 * accel)


# --------------------------------------------------------------------- route
class RowRoute(Trajectory):
    """The route over a :class:`~rowbot_env.tasks.row_crop.field.CropField`: rows 0, 1, ... in order,
    row 0 from start to end, then alternating, with a headland turn between rows.

    Arguments:
        field: the field (default: :class:`CropField`'s defaults, 4 rows of 10 m).
        working_speed: speed [m/s] along the rows, <= margin * limits.speed.
        limits: :class:`DriveLimits` (default: command limits (1.0 m/s, 3.0 rad/s) and the
            "slow" preset's accelerations, margin 0.8, a = 0.10 m).
        turn: ``"auto"`` (U-turn, or Omega turn when the U-turn would be tighter than
            ``min_turn_radius``), ``"u"`` or ``"omega"``.
        turn_radius: arc radius [m] of the turns; ``None`` fits the U-turn to each gap
            (capped at ``max_turn_radius``) and uses ``min_turn_radius`` for Omega turns.
        min_turn_radius: tightest radius [m] the robot may be asked to turn, > a.
        max_turn_radius: cap [m] of the fitted radius.
        clothoid_ratio: clothoid length / radius, > 0.
        body_clearance: room [m] kept between the route and the headland's outer edge.
        row_speed_profile: ``None`` (every row at ``working_speed``) or K >= 2 factors of
            ``working_speed`` at K equally spaced points from each row's entry to its
            exit, the speed going between them by the cosine ramp (so a row may speed
            up and slow down along its length); each factor times ``working_speed`` in
            (0, ``limits.speed``], the command limit itself (the margin applies to the
            turns and the accelerations, not to the profile's top speed), and every
            ramp within ``margin * limits.accel``. The turns run at most at the slower
            of the row's entry and exit speeds.

    Raises ``ValueError`` (naming the argument) for a speed above the limits, a turn
    tighter than ``min_turn_radius``, or a turn that does not fit the headland.
    """

    period_s = None

    def __init__(
        self,
        field: CropField | None = None,
        *,
        working_speed: float = DEFAULT_WORKING_SPEED,
        limits: DriveLimits | None = None,
        turn: str = "auto",
        turn_radius: float | None = None,
        min_turn_radius: float = DEFAULT_MIN_TURN_RADIUS,
        max_turn_radius: float = 1.0,
        clothoid_ratio: float = DEFAULT_CLOTHOID_RATIO,
        body_clearance: float = DEFAULT_BODY_CLEARANCE,
        row_speed_profile: Sequence[float] | None = None,
    ) -> None:
        self.field = CropField() if field is None else field
        if not isinstance(self.field, CropField):
            raise TypeError(f"field must be a CropField, got {field!r}")
        self.limits = DriveLimits() if limits is None else limits
        lim, m = self.limits, self.limits.margin
        self.working_speed = positive_float("working_speed", working_speed)
        if self.working_speed > m * lim.speed:
            raise ValueError(f"working_speed must be <= margin * limits.speed = "
                             f"{m * lim.speed:.4g} m/s, got {working_speed!r}")
        self.turn = choice("turn", turn, TURN_PATTERNS)
        self.min_turn_radius = positive_float("min_turn_radius", min_turn_radius)
        if self.min_turn_radius <= lim.a:
            raise ValueError(f"min_turn_radius must be > a = {lim.a} m (h cannot be steered "
                             f"on tighter circles), got {min_turn_radius!r}")
        self.max_turn_radius = positive_float("max_turn_radius", max_turn_radius)
        if turn_radius is not None:
            turn_radius = positive_float("turn_radius", turn_radius)
            if turn_radius < self.min_turn_radius:
                raise ValueError(f"turn_radius {turn_radius!r} m is tighter than the robot can "
                                 f"make (min_turn_radius = {self.min_turn_radius} m)")
        self.turn_radius = turn_radius
        self.clothoid_ratio = positive_float("clothoid_ratio", clothoid_ratio)
        self.body_clearance = positive_float("body_clearance", body_clearance, allow_zero=True)
        self.row_speeds = self._row_speeds(row_speed_profile)
        self.turn_patterns: tuple[str, ...] = ()
        self.turn_radii: tuple[float, ...] = ()
        self.turn_speeds: tuple[float, ...] = ()
        self._build()

    # ----------------------------------------------------------- planning
    def _row_speeds(self, profile: Sequence[float] | None) -> tuple[float, ...]:
        """The speeds [m/s] at the K equally spaced points along each row (K = 2 at
        ``working_speed`` without a profile), checked against the command limit and the
        acceleration limit (``ValueError`` naming ``row_speed_profile``)."""
        v_w = self.working_speed
        if profile is None:
            return (v_w, v_w)
        if isinstance(profile, (str, bytes)) or not hasattr(profile, "__len__"):
            raise ValueError(f"row_speed_profile must be None or a sequence of at least 2 "
                             f"factors of working_speed, got {profile!r}")
        factors = [positive_float("row_speed_profile", f) for f in profile]
        if len(factors) < 2:
            raise ValueError(f"row_speed_profile needs at least 2 factors (the row's entry "
                             f"and exit), got {profile!r}")
        lim = self.limits
        speeds = tuple(f * v_w for f in factors)
        top = max(speeds)
        if top > lim.speed * (1.0 + 1e-12):
            raise ValueError(f"row_speed_profile times working_speed = {v_w:g} m/s reaches "
                             f"{top:.4g} m/s, above the command limit {lim.speed:g} m/s: "
                             f"factors must be in (0, {lim.speed / v_w:.4g}], got {profile!r}")
        piece = self.field.length / (len(speeds) - 1)
        acc = lim.margin * lim.accel
        for k, (v0, v1) in enumerate(zip(speeds[:-1], speeds[1:])):
            need = math.pi * abs(v1 - v0) * (v0 + v1) / (4.0 * piece)  # the ramp's peak
            if need > acc * (1.0 + 1e-12):
                raise ValueError(
                    f"row_speed_profile: from point {k} to {k + 1} the speed goes from "
                    f"{v0:.4g} to {v1:.4g} m/s over {piece:.4g} m of row, a peak "
                    f"acceleration of {need:.4g} m/s^2 above margin * accel = {acc:.4g} "
                    f"m/s^2; use fewer points, a gentler profile or longer rows "
                    f"(got {profile!r})")
        return speeds

    def _turn_plan(self, gap: float) -> tuple[str, float, list[Piece]]:
        """Pattern, radius and pieces of the turn over a gap [m] > 0 (to the left)."""
        c = self.clothoid_ratio
        if self.turn_radius is not None:
            r = self.turn_radius
            pattern = self.turn
            if pattern == "auto":
                pattern = "u" if gap >= 2.0 * quarter_tangent(r, c * r) else "omega"
        else:
            fitted = min(gap / (2.0 * quarter_tangent(1.0, c)), self.max_turn_radius)
            if self.turn == "u" and fitted < self.min_turn_radius:
                raise ValueError(f"a U-turn over the {gap:.4g} m row gap needs radius "
                                 f"{fitted:.4g} m, tighter than the robot can make "
                                 f"(min_turn_radius = {self.min_turn_radius} m); use "
                                 f"turn='omega' or 'auto'")
            use_u = self.turn == "u" or (self.turn == "auto" and fitted >= self.min_turn_radius)
            r = fitted if use_u else self.min_turn_radius
            pattern = "u" if use_u else "omega"
        name, pieces = turn_pieces(gap, r, c * r, pattern)
        return name, r, pieces

    def _turn_speed(self, radius: float) -> float:
        """Highest constant speed [m/s] with kappa v and kappa' v^2 within the margins."""
        lim, m = self.limits, self.limits.margin
        cap = min(self.row_speeds[0], self.row_speeds[-1])
        return min(cap, m * lim.yaw_rate * radius,
                   radius * math.sqrt(m * lim.yaw_accel * self.clothoid_ratio))

    def _build(self) -> None:
        f, lim = self.field, self.limits
        acc = lim.margin * lim.accel
        v_in, v_out = self.row_speeds[0], self.row_speeds[-1]
        # Pieces in the field frame: (length, k0, k1, v0, v1, row, direction).
        plan: list[tuple[float, float, float, float, float, int, int]] = []
        ramp = _ramp_length(0.0, v_in, acc)
        plan.append((ramp, 0.0, 0.0, 0.0, v_in, -1, 1))
        depth = [ramp]
        patterns, radii, speeds = [], [], []
        piece = f.length / (len(self.row_speeds) - 1)
        for i in range(f.n_rows):
            direction = 1 if i % 2 == 0 else -1
            plan.extend((piece, 0.0, 0.0, v0, v1, i, direction)
                        for v0, v1 in zip(self.row_speeds[:-1], self.row_speeds[1:]))
            if i == f.n_rows - 1:
                break
            gap = f.offsets[i + 1] - f.offsets[i]
            side = direction  # next row is to the left when driving +along
            name, r, pieces = self._turn_plan(gap)
            v_t = self._turn_speed(r)
            # no speed ramp when the turn is driven at the working speed (slow working
            # speeds, wide gaps): a piece of zero length would have no duration (issue 19)
            run_out, run_in = _ramp_length(v_out, v_t, acc), _ramp_length(v_t, v_in, acc)
            if run_out > 0.0:
                plan.append((run_out, 0.0, 0.0, v_out, v_t, -1, 0))
            plan.extend((ln, side * k0, side * k1, v_t, v_t, -1, 0) for ln, k0, k1 in pieces)
            if run_in > 0.0:
                plan.append((run_in, 0.0, 0.0, v_t, v_in, -1, 0))
            depth.append(max(run_out, run_in) + self._max_along(pieces))
            patterns.append(name)
            radii.append(r)
            speeds.append(v_t)
        plan.append((_ramp_length(v_out, 0.0, acc), 0.0, 0.0, v_out, 0.0, -1, 0))
        need = max(depth) + self.body_clearance
        if need > f.headland + 1e-9:
            raise ValueError(f"the route needs a headland of {need:.4g} m (speed ramps and "
                             f"turns {max(depth):.4g} m + body_clearance "
                             f"{self.body_clearance} m), the field's headland is "
                             f"{f.headland} m; lower working_speed or enlarge headland")
        self.turn_patterns, self.turn_radii = tuple(patterns), tuple(radii)
        self.turn_speeds = tuple(speeds)
        self._store(plan)

    @staticmethod
    def _max_along(pieces: list[Piece]) -> float:
        """Farthest excursion [m] along the entry direction over the pieces."""
        state, far = (0.0, 0.0, 0.0), 0.0
        for p in pieces:
            for frac in np.linspace(0.1, 1.0, 10):
                x = advance(state, [(p[0] * frac, p[1], p[1] + (p[2] - p[1]) * frac)])[0]
                far = max(far, x)
            state = advance(state, [p])
        return far

    def _store(self, plan: list[tuple[float, float, float, float, float, int, int]]) -> None:
        """Segment tables (world frame) and timing from the field-frame plan."""
        f = self.field
        arr = np.array(plan, dtype=np.float64)
        length, k0, k1, v0, v1 = arr[:, :5].T
        self._row = arr[:, 5].astype(int)
        self._dir = arr[:, 6].astype(int)
        n = len(plan)
        self._curved: np.ndarray | None = None
        if f.curve is not None:
            self._store_times(*self._curved_tables(plan), k0, k1, v0, v1)
            return
        x0, y0, th0 = np.empty(n), np.empty(n), np.empty(n)
        state = (-plan[0][0], 0.0, 0.0)  # field frame: the start ramp ends at row 0's start
        for j, p in enumerate(plan):
            x0[j], y0[j], th0[j] = state
            state = advance(state, [p[:3]])
            if self._row[j] >= 0 and j and self._row[j - 1] == self._row[j]:
                # a later piece of the row's speed profile: on along the snapped line
                state = (x0[j] + self._dir[j] * p[0], y0[j], th0[j])
            elif self._row[j] >= 0:  # snap the row onto its centre line (turn error ~1e-12 m)
                start = 0.0 if self._dir[j] > 0 else f.length
                err = math.hypot(x0[j] - start, y0[j] - f.offsets[self._row[j]])
                assert err < 1e-6, f"route misses row {self._row[j]} by {err} m"
                x0[j], y0[j] = start, f.offsets[self._row[j]]
                th0[j] = 0.0 if self._dir[j] > 0 else math.pi
                state = (start + self._dir[j] * p[0], y0[j], th0[j])
        world = f.to_world(np.stack([x0, y0], -1))
        self._store_times(length, world[:, 0], world[:, 1], th0 + f.heading, k0, k1, v0, v1)

    def _store_times(self, length: np.ndarray, x0: np.ndarray, y0: np.ndarray,
                     th0: np.ndarray, k0: np.ndarray, k1: np.ndarray, v0: np.ndarray,
                     v1: np.ndarray) -> None:
        """The segment tables (world frame: start point, heading) and the timing."""
        self._x0, self._y0 = x0, y0
        self._th0 = th0
        self._k0, self._dk, self._len = k0, (k1 - k0) / length, length
        self._s0 = np.concatenate([[0.0], np.cumsum(length)[:-1]])
        self._v0, self._dv = v0, v1 - v0
        self._tau = 2.0 * length / (v0 + v1)
        self._t0 = np.concatenate([[0.0], np.cumsum(self._tau)[:-1]])
        self.length_m = float(np.sum(length))
        self.duration_s = float(np.sum(self._tau))
        self._lists = {k: getattr(self, k).tolist() for k in (
            "_t0", "_tau", "_v0", "_dv", "_s0", "_x0", "_y0", "_th0", "_k0", "_dk")}

    # ----------------------------------------------------------- curved rows
    def _curved_tables(self, plan: list[tuple[float, float, float, float, float, int, int]]
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Segment lengths and world start poses of a curved field's route: each row
        piece follows its row's parallel curve by arc length (:meth:`_row_curve`), the
        headland pieces start from the pose where the previous piece ends (the turns in
        the frame of the rows' end tangents)."""
        f = self.field
        n = len(plan)
        length = np.array([p[0] for p in plan], dtype=np.float64)
        x0, y0, th0 = np.zeros(n), np.zeros(n), np.zeros(n)
        self._curved = self._row >= 0
        self._off = np.zeros(n)
        self._stations: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        u = 0.0
        x, y, th = self._row_pose(0, 0.0, 1)
        state = (x - plan[0][0] * math.cos(th), y - plan[0][0] * math.sin(th), th)
        for j, p in enumerate(plan):
            row, direction = int(self._row[j]), int(self._dir[j])
            if row < 0:
                x0[j], y0[j], th0[j] = state
                state = advance(state, [p[:3]])
                continue
            if not (j and self._row[j - 1] == row):
                u = 0.0 if direction > 0 else f.length
                want = self._row_pose(row, u, direction)
                err = math.hypot(state[0] - want[0], state[1] - want[1])
                assert err < 1e-6, f"route misses row {row} by {err} m"
            u_end = u + direction * p[0]
            self._off[j] = f.offsets[row]
            grid = np.linspace(u, u_end, max(2, math.ceil(p[0] / CURVE_TABLE_STEP) + 1))
            sigma = np.concatenate([[0.0], np.cumsum(self._arc(j, grid[:-1], grid[1:]))])
            dx, dy = self._row_curve(self._off[j], grid)[2:4]
            self._stations[j] = (grid, sigma, direction / np.hypot(dx, dy))  # du/dsigma
            length[j] = float(sigma[-1])
            x0[j], y0[j], th0[j] = self._row_pose(row, u, direction)
            state = self._row_pose(row, u_end, direction)
            u = u_end
        self._check_curved_rows(length)
        return length, x0, y0, th0

    def _row_pose(self, row: int, u: float, direction: int) -> tuple[float, float, float]:
        """World position and driving heading on ``row`` at station ``u``."""
        x, y, dx, dy, _, _ = self._row_curve(float(self.field.offsets[row]), np.array(u))
        return float(x), float(y), math.atan2(direction * dy, direction * dx)

    def _row_curve(self, off: np.ndarray | float, u: np.ndarray) -> tuple[np.ndarray, ...]:
        """World position and its first and second derivatives with respect to the
        station ``u`` of the parallel curve ``P(u) = c(u) + off N(u)`` at offset ``off``
        from the centre line, in closed form from the spline: ``P' = (1, f') m``,
        ``P'' = (0, f'') m + (1, f') m'``, ``m = 1 - off kappa`` (the centre line's
        curvature ``kappa = f'' / r^3``, ``r = sqrt(1 + f'^2)``), rotated into the world
        frame. Returns ``x, y, dx, dy, ddx, ddy``."""
        f = self.field
        v, f1, f2, f3 = centre_line.evaluate(*f.spline(), u)
        r = np.sqrt(1.0 + f1 * f1)
        q = f2 / r ** 3
        dq = f3 / r ** 3 - 3.0 * f2 * f2 * f1 / r ** 5
        m, dm = 1.0 - off * q, -off * dq
        sx, sy = u - off * f1 / r, v + off / r
        dx, dy = m, f1 * m
        ddx, ddy = dm, f2 * m + f1 * dm
        d, nrm = f.direction, f.normal
        return (f.origin[0] + sx * d[0] + sy * nrm[0], f.origin[1] + sx * d[1] + sy * nrm[1],
                dx * d[0] + dy * nrm[0], dx * d[1] + dy * nrm[1],
                ddx * d[0] + ddy * nrm[0], ddx * d[1] + ddy * nrm[1])

    def _arc(self, j: int, u0: np.ndarray, u1: np.ndarray) -> np.ndarray:
        """Arc lengths [m] of row piece ``j``'s curve from stations ``u0`` to ``u1``
        (24-point Gauss-Legendre quadrature of ``|P'(u)|``)."""
        nodes = np.asarray([g for g, _ in GL_NODES])
        weights = np.asarray([w for _, w in GL_NODES])
        u0, u1 = np.asarray(u0)[..., None], np.asarray(u1)[..., None]
        dx, dy = self._row_curve(self._off[j], u0 + (u1 - u0) * nodes)[2:4]
        return np.sum(np.abs(u1 - u0) * weights * np.hypot(dx, dy), axis=-1)

    def _station(self, j: int, sigma: np.ndarray) -> np.ndarray:
        """Station of row piece ``j`` at arc length ``sigma`` [m] from its start: the
        table's cubic Hermite interpolation (stations and ``du/dsigma`` at its nodes,
        about 1e-9 m) refined by one Newton step on the exact arc length."""
        grid, table, slope = self._stations[j]
        sigma = np.clip(sigma, 0.0, table[-1])
        k = np.clip(np.searchsorted(table, sigma, side="right") - 1, 0, len(grid) - 2)
        h = table[k + 1] - table[k]
        w = (sigma - table[k]) / h
        w2, w3 = w * w, w * w * w
        u = ((2 * w3 - 3 * w2 + 1) * grid[k] + (w3 - 2 * w2 + w) * h * slope[k]
             + (3 * w2 - 2 * w3) * grid[k + 1] + (w3 - w2) * h * slope[k + 1])
        dx, dy = self._row_curve(self._off[j], u)[2:4]
        sign = 1.0 if grid[-1] > grid[0] else -1.0
        return u - sign * (table[k] + self._arc(j, grid[k], u) - sigma) / np.hypot(dx, dy)

    def _check_curved_rows(self, length: np.ndarray) -> None:
        """``ValueError`` naming ``field.curve`` if a curved row's yaw rate ``kappa v``
        at the rows' top speed exceeds ``margin * limits.yaw_rate``."""
        lim = self.limits
        top = max(self.row_speeds)
        kappa = 0.0
        for j in self._stations:
            grid = np.linspace(self._stations[j][0][0], self._stations[j][0][-1], 257)
            _, _, dx, dy, ddx, ddy = self._row_curve(self._off[j], grid)
            kappa = max(kappa, float(np.max(np.abs(dx * ddy - dy * ddx)
                                            / np.hypot(dx, dy) ** 3)))
        if kappa * top > lim.margin * lim.yaw_rate:
            raise ValueError(f"field.curve: the curved rows need a yaw rate of "
                             f"{kappa * top:.4g} rad/s at {top:.4g} m/s, above margin * "
                             f"limits.yaw_rate = {lim.margin * lim.yaw_rate:.4g} rad/s; "
                             f"lower working_speed or use a gentler curve")

    def _curved_at(self, s: np.ndarray, j: np.ndarray) -> tuple[np.ndarray, ...] | None:
        """On a curved field, the mask of the curved row pieces among segments ``j`` and
        at arc lengths ``s`` there the world position, unit tangent ``dP/dsigma`` and
        ``d2P/dsigma2 = (P'' - T (T . P'')) / |P'|^2`` (by arc length; zeros off the
        rows); None on a straight field."""
        if self._curved is None:
            return None
        shape = np.shape(s)
        s, j = np.atleast_1d(s), np.atleast_1d(j)
        mask = self._curved[j]
        out = np.zeros((6,) + s.shape)
        for jj in np.unique(j[mask]):
            at = j == jj
            u = self._station(int(jj), s[at] - self._s0[jj])
            x, y, dx, dy, ddx, ddy = self._row_curve(self._off[jj], u)
            speed = np.hypot(dx, dy)
            grid = self._stations[int(jj)][0]
            sign = 1.0 if grid[-1] > grid[0] else -1.0  # the driving direction
            tx, ty = sign * dx / speed, sign * dy / speed
            along = tx * ddx + ty * ddy
            values = (x, y, tx, ty, (ddx - tx * along) / speed ** 2,
                      (ddy - ty * along) / speed ** 2)
            for row, value in zip(out, values):
                row[at] = value
        mask, out = mask.reshape(shape), out.reshape((6,) + shape)
        return (mask, *out)

    # ----------------------------------------------------------- evaluation
    def progress(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Arc length s [m], s_dot [m/s] and s_ddot [m/s^2] at times ``t`` [s]; at rest
        at the start before t = 0 and at the end after :attr:`duration_s`."""
        t = np.asarray(t, dtype=np.float64)
        tc = np.clip(t, 0.0, self.duration_s)
        j = np.clip(np.searchsorted(self._t0, tc, side="right") - 1, 0, len(self._t0) - 1)
        tp, tau, v0, dv = tc - self._t0[j], self._tau[j], self._v0[j], self._dv[j]
        ph = math.pi * tp / tau
        s = self._s0[j] + v0 * tp + dv / 2.0 * (tp - tau / math.pi * np.sin(ph))
        sd = v0 + dv / 2.0 * (1.0 - np.cos(ph))
        sdd = dv * math.pi / (2.0 * tau) * np.sin(ph)
        moving = (t > 0.0) & (t < self.duration_s)
        return s, np.where(moving, sd, 0.0), np.where(moving, sdd, 0.0)

    def segment_at(self, s: np.ndarray) -> np.ndarray:
        """Index of the segment holding arc length ``s`` [m]."""
        j = np.searchsorted(self._s0, np.asarray(s, dtype=np.float64), side="right") - 1
        return np.clip(j, 0, len(self._s0) - 1)

    def geometry(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """World position ``x, y`` [m], heading [rad] and curvature [1/m] at arc length
        ``s`` [m] (clipped to the route)."""
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length_m)
        j = self.segment_at(s)
        return self._geometry(s, j, self._curved_at(s, j))

    def _geometry(self, s: np.ndarray, j: np.ndarray, curved: tuple[np.ndarray, ...] | None
                  ) -> tuple[np.ndarray, ...]:
        """:meth:`geometry` at the clipped ``s`` of segments ``j``, ``curved`` the
        :meth:`_curved_at` there."""
        sig = s - self._s0[j]
        k0, dk = self._k0[j], self._dk[j]
        x, y = integrate(self._x0[j], self._y0[j], self._th0[j], k0, dk, sig)
        th, k = self._th0[j] + sig * (k0 + dk * sig / 2.0), k0 + dk * sig
        if curved is not None:  # the curved rows' pieces
            mask, cx, cy, dx, dy, ddx, ddy = curved
            x, y = np.where(mask, cx, x), np.where(mask, cy, y)
            th = np.where(mask, np.arctan2(dy, dx), th)
            k = np.where(mask, dx * ddy - dy * ddx, k)  # (|T| = 1: the curvature)
        return cast(FloatArray, x), cast(FloatArray, y), th, k

    def evaluate(self, t: np.ndarray) -> ComponentsOf[FloatArray]:
        s, sd, sdd = self.progress(t)
        if self._curved is None:
            x, y, th, k = self.geometry(s)
        else:
            s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length_m)
            j = self.segment_at(s)
            curved = self._curved_at(s, j)
            x, y, th, k = self._geometry(s, j, curved)
        c, sn = np.cos(th), np.sin(th)
        out = (x, y, c * sd, sn * sd, c * sdd - sn * k * sd * sd, sn * sdd + c * k * sd * sd)
        if self._curved is None or curved is None:
            return out
        # on a curved row: velocity P' s_dot, acceleration P'' s_dot^2 + P' s_ddot
        mask, _, _, dx, dy, ddx, ddy = curved
        exact = (dx * sd, dy * sd, ddx * sd * sd + dx * sdd, ddy * sd * sd + dy * sdd)
        return (x, y, *(np.where(mask, e, o) for e, o in zip(exact, out[2:])))

    def evaluate_scalar(self, t: float) -> ScalarComponents:
        """:meth:`evaluate` at one time, as Python floats (the same formulas in ``math``;
        on a curved field :meth:`evaluate` itself, so that the single and the vector
        environments' references agree bit for bit)."""
        if self._curved is not None:
            return super().evaluate_scalar(t)
        L, t = self._lists, float(t)
        tc = min(max(t, 0.0), self.duration_s)
        j = max(bisect_right(L["_t0"], tc) - 1, 0)
        tp, tau, v0, dv = tc - L["_t0"][j], L["_tau"][j], L["_v0"][j], L["_dv"][j]
        ph = math.pi * tp / tau
        s = L["_s0"][j] + v0 * tp + dv / 2.0 * (tp - tau / math.pi * math.sin(ph))
        moving = 0.0 < t < self.duration_s
        sd = v0 + dv / 2.0 * (1.0 - math.cos(ph)) if moving else 0.0
        sdd = dv * math.pi / (2.0 * tau) * math.sin(ph) if moving else 0.0
        s = min(max(s, 0.0), self.length_m)
        i = max(bisect_right(L["_s0"], s) - 1, 0)
        sig, th0, k0, dk = s - L["_s0"][i], L["_th0"][i], L["_k0"][i], L["_dk"][i]
        x, y = L["_x0"][i], L["_y0"][i]
        if k0 == 0.0 and dk == 0.0:
            x, y = x + sig * math.cos(th0), y + sig * math.sin(th0)
        else:
            for node, weight in GL_NODES:
                tau_n = sig * node
                th_n = th0 + tau_n * (k0 + dk * tau_n / 2.0)
                x += sig * weight * math.cos(th_n)
                y += sig * weight * math.sin(th_n)
        th, k = th0 + sig * (k0 + dk * sig / 2.0), k0 + dk * sig
        c, sn = math.cos(th), math.sin(th)
        return (x, y, c * sd, sn * sd, c * sdd - sn * k * sd * sd, sn * sdd + c * k * sd * sd)

    def start_heading(self) -> float:
        """Heading [rad] of the route at its start (it starts at rest), world frame."""
        return float(self._th0[0])

    def drive(self, t: np.ndarray) -> dict[str, np.ndarray]:
        """The route's own speed, yaw rate and their derivatives at ``t`` for h moving
        along it: ``u ~ s_dot``, ``omega ~ kappa s_dot``, ``u_dot ~ s_ddot``,
        ``omega_dot ~ kappa' s_dot^2 + kappa s_ddot`` (exact for a = 0; the axle's lag
        behind h changes them slightly, which the limits' margin absorbs)."""
        s, sd, sdd = self.progress(t)
        j = self.segment_at(s)
        k = self.geometry(s)[3]
        dk = self._dk[j]
        if self._curved is not None:  # kappa' of the curved rows by a central difference
            step = 1e-4
            dk = np.where(self._curved[j], (self.geometry(s + step)[3]
                                            - self.geometry(s - step)[3]) / (2 * step), dk)
        return {"u": sd, "omega": k * sd, "u_dot": sdd,
                "omega_dot": dk * sd * sd + k * sdd, "kappa": k}

    # ----------------------------------------------------------- rows
    def row_at(self, s: np.ndarray) -> np.ndarray:
        """Row index at arc length ``s`` [m], -1 in the headland."""
        return self._row[self.segment_at(np.clip(s, 0.0, self.length_m))]

    def row_of(self, t: np.ndarray) -> np.ndarray:
        """Row index driven at time ``t`` [s], -1 in the headland."""
        return self.row_at(self.progress(t)[0])

    def in_row(self, t: np.ndarray) -> np.ndarray:
        """Whether the route is inside a row (spraying) at ``t`` [s]."""
        return self.row_of(t) >= 0

    def spray_row(self, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
        """Row sprayed over the step ``[t0, t1]``: the row at ``t0``, else at ``t1`` (so
        that neither row end is lost to a step straddling it), -1 if neither."""
        r0 = self.row_of(t0)
        return np.where(r0 >= 0, r0, self.row_of(t1))

    @property
    def row_times(self) -> np.ndarray:
        """Entry and exit times [s] of each row, shape ``(n_rows, 2)``, in row order."""
        rows = self._row >= 0
        index, end = self._row[rows], self._t0[rows] + self._tau[rows]
        times = np.empty((self.field.n_rows, 2))
        for r in range(self.field.n_rows):  # a row of a speed profile has several pieces
            times[r] = self._t0[rows][index == r].min(), end[index == r].max()
        return times

    def row_direction(self, row: np.ndarray) -> np.ndarray:
        """+1 if ``row`` is driven from its start to its end, -1 if back."""
        return np.where(np.asarray(row) % 2 == 0, 1, -1)

    def row_line(self, row: int) -> tuple[np.ndarray, np.ndarray]:
        """World entry and exit points [m] of ``row``'s centre line, in driving order."""
        start, end = self.field.row_line(row)
        return (start, end) if int(row) % 2 == 0 else (end, start)

    def lateral_error(self, t: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Signed distance [m] of world points ``xy`` ``(..., 2)`` to the centre line of
        the row driven at ``t`` (broadcast to ``xy.shape[:-1]``), positive to the left of
        the driving direction; NaN in the headland."""
        xy = np.asarray(xy, dtype=np.float64)
        row = np.broadcast_to(self.row_of(t), xy.shape[:-1])
        safe = np.maximum(row, 0)
        err = self.field.lateral_offset(safe, xy) * self.row_direction(safe)
        return np.where(row >= 0, err, np.nan)

    def polyline(self, step: float = 0.05) -> np.ndarray:
        """World points ``(n, 2)`` [m] along the route every ``step`` m (for drawing)."""
        step = positive_float("step", step)
        s = np.linspace(0.0, self.length_m, max(2, math.ceil(self.length_m / step) + 1))
        x, y, _, _ = self.geometry(s)
        return np.stack([x, y], -1)

    def __repr__(self) -> str:
        return (f"RowRoute(field={self.field!r}, working_speed={self.working_speed}, "
                f"turn={self.turn!r}, turn_patterns={self.turn_patterns}, "
                f"duration_s={self.duration_s:.4g})")
