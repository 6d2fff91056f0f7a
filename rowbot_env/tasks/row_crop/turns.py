"""Continuous-curvature headland turns: pieces of path whose curvature is linear in arc
length (lines, clothoids, arcs), their positions by Gauss-Legendre quadrature, and the
U- and Omega-turns of :mod:`rowbot_env.tasks.row_crop.route` built from them (clothoids ramping from 0
to 1/R inside Dubins-like U- and Omega-turns: Sabelhaus et al. 2013; Backman et al.
2015, Biosystems Engineering). Local frame: start at the origin heading along +x, the
next row to the left (+y).
"""

from __future__ import annotations

import math

import numpy as np

from rowbot_env._typing import Real

_GL_X, _GL_W = np.polynomial.legendre.leggauss(24)
_NODES, _WEIGHTS = (_GL_X + 1.0) / 2.0, _GL_W / 2.0
GL_NODES = tuple(zip(_NODES.tolist(), _WEIGHTS.tolist()))
"""24-point Gauss-Legendre nodes and weights on [0, 1]."""

Piece = tuple[float, float, float]
"""``(length [m], kappa_0 [1/m], kappa_1 [1/m])``: curvature linear in arc length."""


def integrate(x0: Real, y0: Real, th0: Real, k0: Real, dk: Real,
              sigma: Real) -> tuple[Real, Real]:
    """Position after arc length ``sigma`` from ``(x0, y0)`` with heading ``th0`` and
    curvature ``k0 + dk s`` (arrays broadcast), by Gauss-Legendre quadrature: float64
    arrays of the broadcast shape (NumPy floats for float arguments)."""
    tau = np.asarray(sigma)[..., None] * _NODES
    th = np.asarray(th0)[..., None] + tau * (np.asarray(k0)[..., None]
                                             + np.asarray(dk)[..., None] * tau / 2.0)
    w = np.asarray(sigma)[..., None] * _WEIGHTS
    return x0 + np.sum(w * np.cos(th), -1), y0 + np.sum(w * np.sin(th), -1)


def advance(state: tuple[float, float, float], pieces: list[Piece]) -> tuple[float, float, float]:
    """State ``(x, y, heading)`` after driving ``pieces`` from ``state`` (a piece of zero
    length moves nothing)."""
    x, y, th = state
    for length, k0, k1 in pieces:
        if length == 0.0:
            continue
        dk = (k1 - k0) / length
        x, y = (float(v) for v in integrate(x, y, th, k0, dk, length))
        th += length * (k0 + k1) / 2.0
    return x, y, th


def cc_turn(deflection: float, radius: float, clothoid: float) -> list[Piece]:
    """A continuous-curvature turn by ``deflection`` [rad] (> 0 left): clothoid 0 -> 1/R,
    arc, clothoid 1/R -> 0; below ``clothoid / R`` rad, two clothoids of lower peak."""
    if deflection == 0.0:
        return []
    sign, mag = math.copysign(1.0, deflection), abs(deflection)
    if mag < clothoid / radius:
        kp = sign * mag / clothoid
        return [(clothoid, 0.0, kp), (clothoid, kp, 0.0)]
    arc = (mag - clothoid / radius) * radius
    k = sign / radius
    return [(clothoid, 0.0, k)] + ([(arc, k, k)] if arc > 0.0 else []) + [(clothoid, k, 0.0)]


def quarter_tangent(radius: float, clothoid: float) -> float:
    """Tangent length [m] of a CC quarter turn: from its start to the crossing of its
    entry and exit lines (the flat U-turn needs a row gap >= twice this)."""
    return advance((0.0, 0.0, 0.0), cc_turn(math.pi / 2, radius, clothoid))[0]


def turn_pieces(gap: float, radius: float, clothoid: float, pattern: str) -> tuple[str, list[Piece]]:
    """The pieces of a headland turn landing ``gap`` [m] > 0 to the left, heading back.

    ``pattern`` ``"u"`` (flat U-turn; ``ValueError`` if the gap is narrower than two
    quarter-turn tangents) or ``"omega"`` (three CC turns, alpha by bisection). Returns
    the name of the turn made (``"u"`` or ``"omega"``; a three-part turn with alpha < 0
    is reported as ``"u"``) and its pieces.
    """
    tangent = quarter_tangent(radius, clothoid)
    if pattern == "u":
        if gap < 2.0 * tangent - 1e-12:
            raise ValueError(f"a U-turn of radius {radius:.4g} m needs a row gap >= "
                             f"{2 * tangent:.4g} m, got {gap:.4g} m; use a smaller "
                             f"turn_radius or turn='omega'")
        quarter = cc_turn(math.pi / 2, radius, clothoid)
        straight = gap - 2.0 * tangent
        return "u", quarter + ([(straight, 0.0, 0.0)] if straight > 1e-12 else []) + quarter

    def pieces(alpha: float) -> list[Piece]:
        side = cc_turn(-alpha, radius, clothoid)
        return side + cc_turn(math.pi + 2.0 * alpha, radius, clothoid) + side

    lo, hi = -math.pi / 2, math.pi / 2  # lateral offset 2 * tangent at lo, < 0 at hi
    if gap > 2.0 * tangent:
        raise ValueError(f"an Omega turn of radius {radius:.4g} m lands at most "
                         f"{2 * tangent:.4g} m aside, the row gap is {gap:.4g} m; use turn='u'")
    for _ in range(80):
        mid = (lo + hi) / 2.0
        lo, hi = (mid, hi) if advance((0.0, 0.0, 0.0), pieces(mid))[1] > gap else (lo, mid)
    alpha = (lo + hi) / 2.0
    return ("omega" if alpha > 0.0 else "u"), pieces(alpha)
