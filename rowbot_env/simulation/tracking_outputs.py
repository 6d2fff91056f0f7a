"""The observation, tracking error and reward of a robot, written once.

:func:`tracking_outputs` and :func:`reward` are plain Python on floats, like eq. 1 in
:mod:`rowbot_env.simulation.dynamics`: the single environment calls them as they are
(``ref`` a row of the reference table, ``out`` a list), and the compiled batch loops
(:mod:`rowbot_env.simulation.compiled_batch`, also the row-crop kernels) inline the same
functions, registered with :func:`numba.extending.register_jitable` (``ref`` a table row,
``out`` the robot's row of the ``(N, 12 + 2K)`` float32 observation). One source, one
set of math functions (:func:`math.sqrt`, :func:`math.exp`) on both.
"""

from __future__ import annotations

import math
from typing import Any

AT_REST_M_S = 1e-6
"""[m/s] below this reference speed the reference's direction is not defined (a path
starting from rest has a velocity of round-off size, pointing anywhere): the relative
heading of the body-frame observation is then (1, 0)."""


def tracking_outputs(x: float, y: float, c: float, s: float, u: float, w: float,
                     u_ref: float, w_ref: float, ref: Any, out: Any,
                     neg_error_scale: float, body: bool) -> tuple[float, float]:
    """Write the observation of a robot at ``(x, y)`` [m, world frame] with heading
    ``(cos psi, sin psi) = (c, s)``, body-frame velocity ``(u, w)`` [m/s, rad/s] and last
    command ``(u_ref, w_ref)`` into ``out[0 : 12 + 2K]`` (the layout of
    :class:`rowbot_env.simulation.observation.ObservationLayout`) and return ``(tracking_error e
    [m], -e / e_s)``, the second the exponent of :func:`reward` (``neg_error_scale =
    -e_s``).

    ``ref`` holds ``[x, y, vx, vy, ax, ay]`` of h_d(t) (world frame) and the K preview
    points ``x_k, y_k`` (world frame); the preview goes to the body frame (x forward, y
    to the left). With ``body`` False (``observation_frame="world"``, the -v0 ids) the
    position error, reference velocity and acceleration stay in the world frame beside
    ``(c, s)``; with ``body`` True (``"body"``, the -v1 ids) they are rotated by -psi into
    the body frame, and entries 2:4 hold ``(cos, sin)`` of ``psi - psi_d``, psi_d the
    direction of dh_d/dt (``(1, 0)`` where the reference is at rest, below
    :data:`AT_REST_M_S`): nothing then depends on the world's orientation or origin.
    The tracking error is the world frame's (the same number in both)."""
    ex = ref[0] - x
    ey = ref[1] - y
    error = math.sqrt(ex * ex + ey * ey)  # |h_d - h|; no overflow below 1e154 m
    vx, vy, ax, ay = ref[2], ref[3], ref[4], ref[5]
    if body:  # every vector turned by -psi; the heading relative to dh_d/dt
        speed = math.sqrt(vx * vx + vy * vy)
        hc, hs = ((c * vx + s * vy) / speed, (s * vx - c * vy) / speed) \
            if speed > AT_REST_M_S else (1.0, 0.0)
        ex, ey = c * ex + s * ey, c * ey - s * ex
        vx, vy = c * vx + s * vy, c * vy - s * vx
        ax, ay = c * ax + s * ay, c * ay - s * ax
    else:
        hc, hs = c, s
    out[0] = ex
    out[1] = ey
    out[2] = hc
    out[3] = hs
    out[6] = vx
    out[7] = vy
    out[8] = ax
    out[9] = ay
    out[4] = u
    out[5] = w
    out[10] = u_ref
    out[11] = w_ref
    for k in range(6, len(ref), 2):
        dx = ref[k] - x
        dy = ref[k + 1] - y
        out[k + 6] = c * dx + s * dy
        out[k + 7] = c * dy - s * dx
    return error, error / neg_error_scale


def reward(exponent: float, u_ref: float, w_ref: float, effort_u: float,
           effort_w: float) -> float:
    """The tracking reward ``exp(-e / e_s) - effort_u u_ref^2 - effort_w w_ref^2`` from
    the exponent of :func:`tracking_outputs`."""
    return math.exp(exponent) - effort_u * u_ref * u_ref - effort_w * w_ref * w_ref


OUTPUT_FORMULAS = (tracking_outputs, reward)
"""The functions above, which the compiled batch loops inline
(:mod:`rowbot_env.simulation.compiled_batch` registers them)."""
