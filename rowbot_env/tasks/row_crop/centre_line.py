"""The centre line of a curved field (issue 17, "curved rows"): row 0's centre line as a
smooth curve, every other row the parallel curve at its lateral offset.

The curve is a graph over the field's straight axis: in the frame of the field's
``origin`` and ``heading`` (station ``u`` along the heading, deviation ``v`` to its left)
it is ``v = f(u)``, ``f`` the natural cubic spline through the user's knots
``(u_k, v_k)`` (``u_0 = 0``, ``v_0 = 0``: the curve starts at the origin; ``u_K`` = the
field's length), continued beyond both ends by its end tangents. The natural end
conditions (``f'' = 0`` at both ends) make that continuation C2: the rows run straight
into the headlands along their end tangents, with no jump of curvature.

The curvilinear field frame of a curved field: a world point's foot on the centre line
(the point whose normal passes through it, found by Newton's method on
``g(u) = (u - X) + (f(u) - Y) f'(u)``) gives ``along = u``, the foot's station, and
``lateral`` = the signed normal distance from the centre line (left positive). ``along``
is the station on the straight axis, not the arc length: a row's arc length is longer
than ``length`` by the factor ``sqrt(1 + f'^2)`` (at most :data:`MAX_CURVE_SLOPE`'s
``sqrt(1.25)``, 12 %, and a few percent for the curves of the tests), in exchange for
a projection and an inverse (field to world) in closed form up to the Newton steps.

Bounds (``ValueError`` naming ``curve``): the slope ``|f'|`` at most
:data:`MAX_CURVE_SLOPE` (the curve stays a graph over the axis, and a line across the
heading of a robot driving along a row crosses each row once), and the curvature times
the field's lateral extent (from the centre line to the farthest row plus the headland
beside the outer rows) at most :data:`MAX_CURVATURE_EXTENT`, so that the normals of the
centre line do not cross on the field and the projection is unique there.

The natural spline is written here (a tridiagonal solve) rather than taken from SciPy's
``CubicSpline(bc_type="natural")``: SciPy is no dependency of ``rowbot_env`` (NumPy and
Numba are), and the compiled step needs the raw coefficients in one flat array anyway
(:func:`geometry_array`).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

MAX_CURVE_SLOPE = 0.5
"""Largest |f'| of a centre line (27 degrees off the field's straight axis)."""
MAX_CURVATURE_EXTENT = 0.8
"""Largest curvature [1/m] times the field's lateral extent [m] (< 1: the normals do
not cross on the field; 0.8 leaves Newton's projection a margin)."""
NEWTON_STEPS = 12
"""Most Newton steps of the projection (it converges in 2-4 on a field)."""
NEWTON_TOL = 1e-12
"""[m] a Newton step below this ends the projection."""
CURVE_HEADER = 7
"""The geometry array of a curved field: the straight field's 6 numbers (origin,
direction, normal), the number K of spline intervals, the K + 1 knots' stations, and the
K x 4 coefficients (a, b, c, d of ``a + b t + c t^2 + d t^3``, ``t = u - u_k``)."""


@lru_cache(maxsize=64)
def natural_spline(knots: tuple[tuple[float, float], ...]) -> tuple[np.ndarray, np.ndarray]:
    """Stations ``(K + 1,)`` and coefficients ``(K, 4)`` of the natural cubic spline
    through the knots ``((u_0, v_0), ...)`` (stations strictly increasing)."""
    pts = np.asarray(knots, dtype=np.float64)
    u, v = pts[:, 0], pts[:, 1]
    h = np.diff(u)
    k = len(h)
    m = np.zeros(k + 1)  # second derivatives at the knots; 0 at both ends (natural)
    if k > 1:
        a = np.zeros((k - 1, k - 1))
        idx = np.arange(k - 1)
        a[idx, idx] = 2.0 * (h[:-1] + h[1:])
        a[idx[1:], idx[:-1]] = h[1:-1]
        a[idx[:-1], idx[1:]] = h[1:-1]
        rhs = 6.0 * (np.diff(v[1:]) / h[1:] - np.diff(v[:-1]) / h[:-1])
        m[1:-1] = np.linalg.solve(a, rhs)
    coef = np.empty((k, 4))
    coef[:, 0] = v[:-1]
    coef[:, 1] = np.diff(v) / h - h * (2.0 * m[:-1] + m[1:]) / 6.0
    coef[:, 2] = m[:-1] / 2.0
    coef[:, 3] = np.diff(m) / (6.0 * h)
    return u.copy(), coef


def evaluate(stations: np.ndarray, coef: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, ...]:
    """``f, f', f'', f'''`` at stations ``u`` (any shape); beyond the ends the end
    tangents (their f'' and f''' are 0)."""
    u = np.asarray(u, dtype=np.float64)
    k = np.clip(np.searchsorted(stations, u, side="right") - 1, 0, len(coef) - 1)
    end = stations[-1]
    t = np.clip(u, 0.0, end) - stations[k]
    a, b, c, d = coef[k, 0], coef[k, 1], coef[k, 2], coef[k, 3]
    f = a + t * (b + t * (c + t * d))
    f1 = b + t * (2.0 * c + 3.0 * d * t)
    f2 = 2.0 * c + 6.0 * d * t
    f3 = 6.0 * d
    beyond = np.maximum(u - end, 0.0) + np.minimum(u, 0.0)  # 0 within [0, end]
    outside = beyond != 0.0
    return (f + f1 * beyond, f1, np.where(outside, 0.0, f2), np.where(outside, 0.0, f3))


def project(stations: np.ndarray, coef: np.ndarray, x: np.ndarray,
            y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Straight-frame points ``(x, y)`` to ``(along, lateral)``: the foot's station by
    Newton's method from ``u = x``, the signed normal distance."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    u = x.copy()
    for _ in range(NEWTON_STEPS):
        f, f1, f2, _ = evaluate(stations, coef, u)
        step = ((u - x) + (f - y) * f1) / (1.0 + f1 * f1 + (f - y) * f2)
        u = u - step
        if not np.any(np.abs(step) > NEWTON_TOL):
            break
    f, f1, _, _ = evaluate(stations, coef, u)
    return u, ((y - f) - (x - u) * f1) / np.sqrt(1.0 + f1 * f1)


def unproject(stations: np.ndarray, coef: np.ndarray, along: np.ndarray,
              lateral: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Field-frame ``(along, lateral)`` to straight-frame ``(x, y)``: the centre line's
    point at station ``along`` plus ``lateral`` times its unit normal."""
    f, f1, _, _ = evaluate(stations, coef, along)
    r = np.sqrt(1.0 + f1 * f1)
    return along - lateral * f1 / r, f + lateral / r


def curvature(stations: np.ndarray, coef: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Signed curvature [1/m] of the centre line at stations ``u`` (left turn positive)."""
    _, f1, f2, _ = evaluate(stations, coef, u)
    return f2 / (1.0 + f1 * f1) ** 1.5


def dense_stations(stations: np.ndarray, per_interval: int = 64) -> np.ndarray:
    """Stations of every interval sampled ``per_interval`` times (for the bounds)."""
    fractions = np.linspace(0.0, 1.0, per_interval + 1)[:-1]
    inner = (stations[:-1, None] + np.diff(stations)[:, None] * fractions).reshape(-1)
    return np.concatenate([inner, stations[-1:]])


def check_bounds(stations: np.ndarray, coef: np.ndarray, extent: float) -> None:
    """``ValueError`` naming ``curve`` if the slope exceeds :data:`MAX_CURVE_SLOPE` or the
    curvature times ``extent`` [m] (the field's lateral extent) exceeds
    :data:`MAX_CURVATURE_EXTENT`."""
    u = dense_stations(stations)
    _, f1, _, _ = evaluate(stations, coef, u)
    i = int(np.argmax(np.abs(f1)))
    if abs(f1[i]) > MAX_CURVE_SLOPE:
        raise ValueError(
            f"curve: the centre line's slope against the field's heading must be at most "
            f"{MAX_CURVE_SLOPE:g} ({math.degrees(math.atan(MAX_CURVE_SLOPE)):.3g} deg; the "
            f"curve must stay a graph over the straight axis), got {abs(f1[i]):.4g} at "
            f"station {u[i]:.4g} m; choose a heading closer to the rows' mean direction "
            f"or a gentler curve")
    kappa = np.abs(curvature(stations, coef, u))
    j = int(np.argmax(kappa))
    if kappa[j] * extent > MAX_CURVATURE_EXTENT:
        raise ValueError(
            f"curve: curvature x the field's lateral extent must be at most "
            f"{MAX_CURVATURE_EXTENT:g} (so that the projection onto the centre line is "
            f"unique over the field); the extent (farthest row + headland) is "
            f"{extent:.4g} m, so the curvature must be at most "
            f"{MAX_CURVATURE_EXTENT / extent:.4g} 1/m (radius >= "
            f"{extent / MAX_CURVATURE_EXTENT:.4g} m), got {kappa[j]:.4g} 1/m at station "
            f"{u[j]:.4g} m")


def geometry_array(straight: np.ndarray, stations: np.ndarray,
                   coef: np.ndarray) -> np.ndarray:
    """The compiled kernels' geometry of a curved field (:data:`CURVE_HEADER`)."""
    return np.concatenate([straight, [float(len(coef))], stations,
                           coef.reshape(-1)]).astype(np.float64)
