"""The observation, tracking error and reward of a robot, written once.

:func:`tracking_outputs` is plain Python on numbers, like eq. 1 in
:mod:`rowbot_env.simulation.dynamics`, and runs on three back-ends that differ only in what the
names ``hypot`` and ``exp`` mean:

* one robot on Python floats (the single environment): ``ref`` is a row of the
  reference table, ``out`` a list;
* a batch on NumPy arrays (one entry per robot): ``ref`` is a ``(6 + 2K, n)`` block,
  ``out`` a ``(12 + 2K, n)`` float32 block;
* a batch compiled by Numba, one robot at a time inside the integrator's loop
  (:func:`rowbot_env.simulation.dynamics.fused_kernel`): ``ref`` a table row, ``out`` the robot's
  row of the ``(N, 12 + 2K)`` observation; :func:`reward` then runs on NumPy.

The batch back-ends use ``sqrt(x^2 + y^2)`` for the tracking error (half the time of
NumPy's ``hypot``; within an ulp of it for any physical error) and agree with each
other bit for bit; the single robot uses :func:`math.hypot`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from rowbot_env.simulation.backends import bind

hypot, exp = math.hypot, math.exp  # the single robot's meaning of the names below


def tracking_outputs(x: Any, y: Any, c: Any, s: Any, u: Any, w: Any, u_ref: Any,
                     w_ref: Any, ref: Any, out: Any, neg_error_scale: Any) -> tuple[Any, Any]:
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
    error = hypot(ex, ey)
    return error, error / neg_error_scale


def reward(exponent: Any, u_ref: Any, w_ref: Any, effort_u: Any, effort_w: Any) -> Any:
    """The tracking reward ``exp(-e / e_s) - effort_u u_ref^2 - effort_w w_ref^2`` from
    the exponent of :func:`tracking_outputs` (on floats, or on arrays with ``np.exp``:
    the compiled vector step leaves the exponential to NumPy, so a batch gets NumPy's
    numbers whichever back-end integrates it)."""
    return exp(exponent) - effort_u * u_ref * u_ref - effort_w * w_ref * w_ref


def sqrt_hypot(x: Any, y: Any) -> Any:
    """``sqrt(x^2 + y^2)``: the batch back-ends' tracking error (NumPy and Numba)."""
    return sqrt(x * x + y * y)


sqrt = math.sqrt


_sqrt_hypot_numpy = bind(sqrt_hypot, "_sqrt_hypot_numpy", globals(), sqrt=np.sqrt)
tracking_outputs_numpy = bind(tracking_outputs, "tracking_outputs_numpy", globals(),
                              hypot=_sqrt_hypot_numpy)
""":func:`tracking_outputs` on NumPy arrays (one entry per robot)."""
reward_numpy = bind(reward, "reward_numpy", globals(), exp=np.exp)
""":func:`reward` on NumPy arrays."""
