"""Reference trajectories h_d(t) for the point h, with analytic velocity and acceleration.

Every trajectory gives, at time ``t`` [s], the world-frame position [m], velocity [m/s]
and acceleration [m/s^2] of the reference point: the tracking controller of eq. 8 needs
h_d and its velocity, the dynamic controller of eq. 14 also its acceleration.

To use your own trajectory, subclass :class:`Trajectory` and implement
:meth:`Trajectory.evaluate` on NumPy arrays; pass the object as ``trajectory=`` to
``gym.make``. The built-in trajectories write their formulas once against an elementwise
back-end (``rowbot_env.simulation.backends``) so that one robot is evaluated on Python floats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np

from rowbot_env.simulation.backends import NUMPY, SCALAR
from rowbot_env._typing import Backend, FloatArray, R, Real
from rowbot_env.validation import float_vector, positive_float, real_array

Components = tuple[Real, Real, Real, Real, Real, Real]
"""``(x, y, vx, vy, ax, ay)``, each a float or a float64 array shaped like ``t``."""
ScalarComponents = tuple[float, float, float, float, float, float]
"""``(x, y, vx, vy, ax, ay)`` at one time, as Python floats."""
ComponentsOf = tuple[R, R, R, R, R, R]
"""``(x, y, vx, vy, ax, ay)`` of the kind of ``t``: ``ComponentsOf[float]`` for a float,
``ComponentsOf[FloatArray]`` for an array."""

_SCALAR = cast(Backend[float], SCALAR)
_NUMPY = cast(Backend[FloatArray], NUMPY)


class Trajectory:
    """A reference h_d(t) in the world frame.

    Subclasses implement :meth:`evaluate`. ``period_s`` is the time of one lap [s], or
    ``None`` for an open path; the environments use it for their default episode length.
    """

    period_s: float | None = None

    def evaluate(self, t: np.ndarray) -> Components:
        """Return ``(x, y, vx, vy, ax, ay)`` at times ``t`` [s] (a NumPy array)."""
        raise NotImplementedError

    def evaluate_scalar(self, t: float) -> ScalarComponents:
        """:meth:`evaluate` at one time, as Python floats."""
        x, y, vx, vy, ax, ay = (float(v) for v in self.evaluate(np.asarray(t, dtype=np.float64)))
        return x, y, vx, vy, ax, ay

    def sample(self, t: float | np.ndarray) -> FloatArray:
        """Position, velocity and acceleration as an array of shape ``t.shape + (3, 2)``."""
        t = np.asarray(t, dtype=np.float64)
        x, y, vx, vy, ax, ay = (np.broadcast_to(v, t.shape) for v in self.evaluate(t))
        return np.stack(
            [np.stack([x, y], -1), np.stack([vx, vy], -1), np.stack([ax, ay], -1)], axis=-2
        )

    def start_heading(self) -> float:
        """Heading [rad] of the reference velocity at t = 0 (0 if it starts at rest)."""
        _, _, vx, vy, _, _ = self.evaluate_scalar(0.0)
        return math.atan2(vy, vx) if (vx or vy) else 0.0

    def __repr__(self) -> str:
        fields = ", ".join(f"{k}={v!r}" for k, v in vars(self).items() if not k.startswith("_"))
        return f"{type(self).__name__}({fields})"


class _AnalyticTrajectory(Trajectory):
    """A trajectory whose formulas are written once against an elementwise back-end."""

    def _evaluate(self, t: R, ops: Backend[R]) -> ComponentsOf[R]:
        raise NotImplementedError

    def evaluate(self, t: np.ndarray) -> ComponentsOf[FloatArray]:
        return self._evaluate(np.asarray(t, dtype=np.float64), _NUMPY)

    def evaluate_scalar(self, t: float) -> ScalarComponents:
        return self._evaluate(float(t), _SCALAR)


class FigureEight(_AnalyticTrajectory):
    """The paper's figure eight, eq. 57::

        x_d(t) = r_e sin(2 omega_e t),   y_d(t) = r_e (cos(omega_e t) - 1)

    Arguments:
        r_e: size [m], default 0.6 (the paper).
        omega_e: angular frequency [rad/s], default 0.3 (the paper); one lap takes
            2 pi / omega_e (about 20.9 s).
    """

    def __init__(self, r_e: float = 0.6, omega_e: float = 0.3) -> None:
        self.r_e = positive_float("r_e", r_e)
        self.omega_e = positive_float("omega_e", omega_e)
        self.period_s = 2.0 * math.pi / self.omega_e

    def _evaluate(self, t: R, ops: Backend[R]) -> ComponentsOf[R]:
        r, w = self.r_e, self.omega_e
        s2, c2 = ops.sin(2.0 * w * t), ops.cos(2.0 * w * t)
        s1, c1 = ops.sin(w * t), ops.cos(w * t)
        return (
            r * s2,
            r * (c1 - 1.0),
            2.0 * r * w * c2,
            -r * w * s1,
            -4.0 * r * w * w * s2,
            -r * w * w * c1,
        )


class Circle(_AnalyticTrajectory):
    """A circle through the origin, starting along +x, counter-clockwise for
    ``angular_speed > 0``::

        x_d = R sin(w t),   y_d = R (1 - cos(w t))

    Arguments:
        radius: R [m], default 0.5.
        angular_speed: w [rad/s] (non-zero), default 0.3; negative turns clockwise.
    """

    def __init__(self, radius: float = 0.5, angular_speed: float = 0.3) -> None:
        self.radius = positive_float("radius", radius)
        w = float(angular_speed)
        if not math.isfinite(w) or w == 0.0:
            raise ValueError(f"angular_speed must be a finite non-zero number, got {angular_speed!r}")
        self.angular_speed = w
        self.period_s = 2.0 * math.pi / abs(w)

    def _evaluate(self, t: R, ops: Backend[R]) -> ComponentsOf[R]:
        r, w = self.radius, self.angular_speed
        s, c = ops.sin(w * t), ops.cos(w * t)
        return (r * s, r * (1.0 - c), r * w * c, r * w * s, -r * w * w * s, r * w * w * c)


class StraightLine(_AnalyticTrajectory):
    """A straight line at constant speed from ``start``.

    Arguments:
        speed: [m/s] > 0, default 0.3.
        heading: direction [rad] in the world frame, default 0 (along +x).
        start: ``(x, y)`` [m] at t = 0, default the origin.
    """

    def __init__(
        self, speed: float = 0.3, heading: float = 0.0, start: Sequence[float] = (0.0, 0.0)
    ) -> None:
        self.speed = positive_float("speed", speed)
        self.heading = float_vector("heading", [heading], 1)[0]
        self.start = float_vector("start", start, 2)

    def _evaluate(self, t: R, ops: Backend[R]) -> ComponentsOf[R]:
        vx = self.speed * math.cos(self.heading)
        vy = self.speed * math.sin(self.heading)
        zero = 0.0 * t
        return (self.start[0] + vx * t, self.start[1] + vy * t, vx + zero, vy + zero, zero, zero)


class Waypoints(Trajectory):
    """A smooth path through user waypoints: a clamped cubic spline in each coordinate,
    starting and ending at rest, then holding the last waypoint.

    The spline is C2 inside, so velocity and acceleration are analytic and continuous.

    Arguments:
        points: ``(n, 2)`` waypoints [m] in the world frame, n >= 2, consecutive points
            distinct.
        speed: mean speed [m/s] used to time the waypoints by chord length, default 0.3.
        times: optional strictly increasing times [s] of the waypoints (overrides speed;
            the first must be 0).
    """

    def __init__(
        self,
        points: Sequence[Sequence[float]],
        speed: float = 0.3,
        times: Sequence[float] | None = None,
    ) -> None:
        pts = np.asarray(points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2 or not np.all(np.isfinite(pts)):
            raise ValueError(f"points must be an (n, 2) array of finite numbers with n >= 2, "
                             f"got shape {pts.shape}")
        chords = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(chords <= 0.0):
            raise ValueError("points must not repeat consecutively (a zero-length segment)")
        if times is None:
            self.speed = positive_float("speed", speed)
            knots = np.concatenate([[0.0], np.cumsum(chords) / self.speed])
        else:
            knots = real_array("times", times, f"{pts.shape[0]} finite numbers").copy()
            if (knots.shape != (pts.shape[0],) or not np.all(np.isfinite(knots))
                    or knots[0] != 0.0 or np.any(np.diff(knots) <= 0)):
                raise ValueError(f"times must be {pts.shape[0]} strictly increasing finite "
                                 f"numbers starting at 0, got {times!r}")
            self.speed = float(np.sum(chords) / knots[-1])
        self.points = pts
        self.knots = knots
        self.duration_s = float(knots[-1])
        self._coef = np.stack([self._clamped_spline(knots, pts[:, k]) for k in (0, 1)], axis=-1)

    @staticmethod
    def _clamped_spline(t: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Coefficients ``(n-1, 4)`` of ``y_i + b tau + c tau^2 + d tau^3`` with zero end slopes."""
        n = len(t)
        h = np.diff(t)
        slope = np.diff(y) / h
        A = np.zeros((n, n))
        rhs = np.zeros(n)
        A[0, 0], A[0, 1], rhs[0] = 2 * h[0], h[0], 6 * slope[0]
        A[-1, -2], A[-1, -1], rhs[-1] = h[-1], 2 * h[-1], -6 * slope[-1]
        for i in range(1, n - 1):
            A[i, i - 1], A[i, i], A[i, i + 1] = h[i - 1], 2 * (h[i - 1] + h[i]), h[i]
            rhs[i] = 6 * (slope[i] - slope[i - 1])
        M = np.linalg.solve(A, rhs)
        b = slope - h * (2 * M[:-1] + M[1:]) / 6
        return np.stack([y[:-1], b, M[:-1] / 2, (M[1:] - M[:-1]) / (6 * h)], axis=-1)

    def evaluate(self, t: np.ndarray) -> ComponentsOf[FloatArray]:
        t = np.asarray(t, dtype=np.float64)
        tc = np.clip(t, 0.0, self.duration_s)
        i = np.clip(np.searchsorted(self.knots, tc, side="right") - 1, 0, len(self.knots) - 2)
        tau = (tc - self.knots[i])[..., None]
        y0, b, c, d = np.moveaxis(self._coef[i], -2, 0)
        pos = y0 + tau * (b + tau * (c + tau * d))
        vel = b + tau * (2 * c + 3 * tau * d)
        acc = 2 * c + 6 * tau * d
        moving = ((t >= 0.0) & (t <= self.duration_s))[..., None]
        vel, acc = np.where(moving, vel, 0.0), np.where(moving, acc, 0.0)
        return (pos[..., 0], pos[..., 1], vel[..., 0], vel[..., 1], acc[..., 0], acc[..., 1])

    def start_heading(self) -> float:
        d = self.points[1] - self.points[0]
        return math.atan2(d[1], d[0])

    def __repr__(self) -> str:
        return f"Waypoints(points={self.points.tolist()!r}, times={self.knots.tolist()!r})"


class TrajectoryError(ValueError):
    """A trajectory (usually a user's :class:`Trajectory` subclass) that cannot serve as a
    reference: the message names the trajectory and what of it failed."""


def describe(trajectory: object, width: int = 160) -> str:
    """``repr(trajectory)`` cut to ``width`` characters (a user's repr that raises gives
    its class name)."""
    try:
        text = repr(trajectory)
    except Exception:  # a user's __repr__: the message must still name the object
        text = f"<{type(trajectory).__name__} object>"
    return text if len(text) <= width else text[:width - 3] + "..."


def check_timing(trajectory: Trajectory) -> None:
    """:class:`TrajectoryError` unless ``period_s`` (and ``duration_s``, if set) is
    ``None`` or a finite number of seconds > 0 (issue 19: a negative period of a user's
    trajectory gave one-step episodes, a string one a ``TypeError`` from inside)."""
    for attr in ("period_s", "duration_s"):
        value = getattr(trajectory, attr, None)
        if value is None:
            continue
        number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
            value, (bool, np.bool_))
        if not (number and math.isfinite(value) and value > 0):
            raise TrajectoryError(f"trajectory {describe(trajectory)}: its {attr} must be None "
                                  f"or a finite number of seconds > 0, got {value!r}")


def _six_values(name: str, call: str, evaluate: Any) -> tuple[Any, ...]:
    """The 6 values ``evaluate()`` returns, or :class:`TrajectoryError` naming the
    trajectory ``name`` and its ``call`` if it raises or returns another number of values."""
    try:
        values = tuple(evaluate())
    except Exception as why:
        raise TrajectoryError(f"trajectory {name}: its {call} raised {type(why).__name__}: "
                              f"{why}") from why
    if len(values) != 6:
        raise TrajectoryError(f"trajectory {name}: its {call} must return 6 values (x, y, vx, "
                              f"vy, ax, ay), got {len(values)} values")
    return values


def evaluate_checked(trajectory: Trajectory, t: FloatArray) -> FloatArray:
    """``trajectory.evaluate(t)`` as a ``(6,) + t.shape`` float64 array (and
    ``evaluate_scalar`` at ``t``'s first and last times), or :class:`TrajectoryError`
    naming the trajectory if either raises, returns other than 6 real values shaped like
    ``t`` (or broadcastable to it) or 6 floats."""
    name = describe(trajectory)
    rows = _six_values(name, f"evaluate(t) on {t.shape[0]} times",
                       lambda: trajectory.evaluate(t))
    out = np.empty((6, *t.shape))
    for i, row in enumerate(rows):
        try:
            out[i] = np.broadcast_to(real_array(f"value {i}", row, "real numbers"), t.shape)
        except ValueError as why:
            raise TrajectoryError(f"trajectory {name}: value {i} of evaluate(t) must be real "
                                  f"numbers shaped like t {t.shape}: {why}") from None
    for time in (float(t.flat[0]), float(t.flat[-1])):
        _six_values(name, f"evaluate_scalar({time!r})",
                    lambda: [float(v) for v in trajectory.evaluate_scalar(time)])
    return out


TRAJECTORIES: dict[str, type[Trajectory]] = {
    "figure_eight": FigureEight,
    "circle": Circle,
    "line": StraightLine,
}
"""Trajectories selectable by name in ``gym.make(..., trajectory=name)``."""


def make_trajectory(spec: str | Trajectory, kwargs: dict[str, Any] | None = None) -> Trajectory:
    """Return a :class:`Trajectory` from a name in :data:`TRAJECTORIES` (with keyword
    arguments) or an instance, which is returned as is."""
    kwargs = dict(kwargs or {})
    if isinstance(spec, Trajectory):
        if kwargs:
            raise ValueError(f"trajectory_kwargs {kwargs!r} given with a trajectory object; "
                             "pass the arguments to the object instead")
        check_timing(spec)
        return spec
    if not isinstance(spec, str) or spec not in TRAJECTORIES:
        raise ValueError(f"trajectory must be a Trajectory instance or one of "
                         f"{sorted(TRAJECTORIES)}, got {spec!r}")
    try:
        return TRAJECTORIES[spec](**kwargs)
    except TypeError as exc:
        raise ValueError(f"trajectory_kwargs for {spec!r} are invalid: {exc}") from None
