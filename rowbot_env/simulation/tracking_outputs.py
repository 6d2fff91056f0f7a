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


def tracking_outputs(x: float, y: float, c: float, s: float, u: float, w: float,
                     u_ref: float, w_ref: float, ref: Any, out: Any,
                     neg_error_scale: float) -> tuple[float, float]:
    """Write the observation of a robot at ``(x, y)`` [m, world frame] with heading
    ``(cos psi, sin psi) = (c, s)``, body-frame velocity ``(u, w)`` [m/s, rad/s] and last
    command ``(u_ref, w_ref)`` into ``out[0 : 12 + 2K]`` (the layout of
    :class:`rowbot_env.simulation.observation.ObservationLayout`) and return ``(tracking_error e
    [m], -e / e_s)``, the second the exponent of :func:`reward` (``neg_error_scale =
    -e_s``).

    ``ref`` holds ``[x, y, vx, vy, ax, ay]`` of h_d(t) (world frame) and the K preview
    points ``x_k, y_k`` (world frame); the preview goes to the body frame (x forward, y
    to the left)."""
    ex = ref[0] - x
    ey = ref[1] - y
    out[0] = ex
    out[1] = ey
    out[2] = c
    out[3] = s
    out[4] = u
    out[5] = w
    out[6] = ref[2]
    out[7] = ref[3]
    out[8] = ref[4]
    out[9] = ref[5]
    out[10] = u_ref
    out[11] = w_ref
    for k in range(6, len(ref), 2):
        dx = ref[k] - x
        dy = ref[k + 1] - y
        out[k + 6] = c * dx + s * dy
        out[k + 7] = c * dy - s * dx
    error = math.sqrt(ex * ex + ey * ey)  # |h_d - h|; no overflow below 1e154 m
    return error, error / neg_error_scale


def reward(exponent: float, u_ref: float, w_ref: float, effort_u: float,
           effort_w: float) -> float:
    """The tracking reward ``exp(-e / e_s) - effort_u u_ref^2 - effort_w w_ref^2`` from
    the exponent of :func:`tracking_outputs`."""
    return math.exp(exponent) - effort_u * u_ref * u_ref - effort_w * w_ref * w_ref


OUTPUT_FORMULAS = (tracking_outputs, reward)
"""The functions above, which the compiled batch loops inline
(:mod:`rowbot_env.simulation.compiled_batch` registers them)."""
