"""The row-crop task's per-step work for N robots, compiled by Numba: the field's
geometry, the nozzle array's sweep over the weeds, the wheels' crop damage, the
realities of the next period (tank, drift, slip, bumps) and the RTK-GNSS measurement.

How it is written (one mechanism, no back-end switching): the geometry is plain scalar
Python functions (:func:`to_field`, :func:`row_at`, :func:`sweep_row`, ...), usable as
they are from Python, and registered with :func:`numba.extending.register_jitable` so
that the batch loops (``numba.njit``, one call per vector step) inline them. Every
robot's numbers are computed in the same order as the NumPy task code they replaced.

The weeds of a robot are stored sorted by row and by position along the row
(:func:`pack_weeds`): a step tests only the weeds whose along-row position the array's
line can have crossed, found by binary search, never a scan of all weeds. Only when the
robot's heading is within :data:`ALIGNED_MIN` (about 87 degrees) of across the row, at
either end of the step, is every weed of that one row tested.

This module imports Numba; :mod:`rowbot_env.tasks.row_crop.realities` imports it when a row-crop task is
built, so ``import rowbot_env`` stays free of it. The core's formulas it calls
(:func:`tracking_outputs`) are registered by :mod:`rowbot_env.simulation.compiled_batch`,
the one place of registration, which this module imports.
"""

from __future__ import annotations

import inspect
import math
from typing import Any

import numpy as np
from numba.core import types
from numba.experimental import structref
from numba.extending import register_jitable

# Importing the compiled batch loops registers the core's scalar formulas (rk4,
# tracking_outputs and the rest) with register_jitable, once, in one place.
from rowbot_env.simulation.compiled_batch import step_robots
from rowbot_env.simulation.dynamics import bounded, plant_coefficients
from rowbot_env.simulation.numba_cache import njit as cached_njit
from rowbot_env.simulation.tracking_outputs import tracking_outputs
from rowbot_env.tasks.row_crop.centre_line import NEWTON_STEPS, NEWTON_TOL

NOISE_WIDTH = 8
"""Random numbers per robot and step, in the order they are drawn from the robot's
generator: 4 normals (drift of delta_u, of delta_omega, lateral slip, bump size), 1
uniform (whether a bump happens), 3 normals (GNSS error x, y, psi)."""
ALIGNED_MIN = 0.05
"""|cos| of the angle between heading and row above which the array's sweep over a row
is bounded by its along-row window (:func:`sweep_row`); below it (nearly across the row)
every weed of that row is tested."""
WINDOW_MARGIN_M = 1e-6
"""[m] the along-row window of candidate weeds is widened by this (round-off between a
weed's stored along-row position and its world position)."""

# geometry rows of the ``geo`` array: origin x, y; direction x, y; normal x, y
GEO_SIZE = 6
CURVED_ALIGNED_MIN = 0.6
"""|cos| of the angle between heading and a curved field's straight axis above which
(at both ends of the step, one sign) the sweep over a curved row is bounded by an
along-row window: then (``|tan| <= 4/3``, the centre line's slope at most 0.5) the line
across the heading crosses each row once; below it every weed of the row is tested."""
CURVED_WINDOW_M = 0.05
"""[m] the along-row window of a curved row is widened by this beyond its bound."""

@register_jitable(inline="always")
def draw_noise(rng: Any, row: np.ndarray) -> None:  # pragma: no cover (compiled)
    """One step's :data:`NOISE_WIDTH` numbers from the robot's generator ``rng`` into
    ``row``, in the order a NumPy step-by-step draw takes them (``standard_normal(4)``,
    ``random()``, ``standard_normal(3)``): Numba's generator methods give NumPy's numbers
    and advance the same bit generator, so the generator is left where that draw leaves
    it."""
    for k in range(4):
        row[k] = rng.standard_normal()
    row[4] = rng.random()
    for k in range(5, 8):
        row[k] = rng.standard_normal()


# --------------------------------------------------------------------- geometry
@register_jitable
def curve_at(u: float, geo: np.ndarray) -> tuple[float, float, float]:
    """A curved field's centre line at station ``u`` [m] (``geo``: the layout of
    :data:`rowbot_env.tasks.row_crop.centre_line.CURVE_HEADER`): ``f, f', f''`` of its
    spline, the end tangents beyond the ends (the numbers of ``centre_line.evaluate``)."""
    count = int(geo[GEO_SIZE])
    first = GEO_SIZE + 1
    end = geo[first + count]
    uc = min(max(u, 0.0), end)
    lo, hi = 0, count - 1  # the last interval whose start is <= uc
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if geo[first + mid] <= uc:
            lo = mid
        else:
            hi = mid - 1
    t = uc - geo[first + lo]
    base = first + count + 1 + 4 * lo
    a, b, c, d = geo[base], geo[base + 1], geo[base + 2], geo[base + 3]
    f = a + t * (b + t * (c + t * d))
    f1 = b + t * (2.0 * c + 3.0 * d * t)
    beyond = max(u - end, 0.0) + min(u, 0.0)
    if beyond != 0.0:
        return f + f1 * beyond, f1, 0.0
    return f, f1, 2.0 * c + 6.0 * d * t


@register_jitable
def curved_to_field(x: float, y: float, geo: np.ndarray) -> tuple[float, float]:
    """World point to a curved field's frame: the station of its foot on the centre
    line (Newton's method from the straight station) and its signed normal distance."""
    rx = x - geo[0]
    ry = y - geo[1]
    sx = rx * geo[2] + ry * geo[3]
    sy = rx * geo[4] + ry * geo[5]
    u = sx
    for _ in range(NEWTON_STEPS):
        f, f1, f2 = curve_at(u, geo)
        step = ((u - sx) + (f - sy) * f1) / (1.0 + f1 * f1 + (f - sy) * f2)
        u -= step
        if not abs(step) > NEWTON_TOL:
            break
    f, f1, _ = curve_at(u, geo)
    return u, ((sy - f) - (sx - u) * f1) / math.sqrt(1.0 + f1 * f1)


@register_jitable
def to_field(x: float, y: float, geo: np.ndarray) -> tuple[float, float]:
    """World point to field frame ``(along, lateral)`` [m] (of a curved field, whose
    ``geo`` is longer than :data:`GEO_SIZE`: :func:`curved_to_field`)."""
    if geo.shape[0] > GEO_SIZE:
        return curved_to_field(x, y, geo)
    rx = x - geo[0]
    ry = y - geo[1]
    return rx * geo[2] + ry * geo[3], rx * geo[4] + ry * geo[5]


@register_jitable
def to_world(along: float, lateral: float, geo: np.ndarray) -> tuple[float, float]:
    """Field frame ``(along, lateral)`` [m] to a world point (of a curved field: the
    centre line's point at station ``along`` plus ``lateral`` along its normal)."""
    if geo.shape[0] > GEO_SIZE:
        f, f1, _ = curve_at(along, geo)
        r = math.sqrt(1.0 + f1 * f1)
        along, lateral = along - lateral * f1 / r, f + lateral / r
    return (geo[0] + along * geo[2] + lateral * geo[4],
            geo[1] + along * geo[3] + lateral * geo[5])


@register_jitable
def row_at(along: float, lateral: float, length: float, edges: np.ndarray) -> int:
    """The row whose strip holds the field point, -1 in the headland (or outside):
    ``along`` in [0, length] and ``edges[r] <= lateral < edges[r + 1]``."""
    if not (along >= 0.0 and along <= length):
        return -1
    lo, hi = 0, edges.shape[0]
    while lo < hi:  # number of edges <= lateral
        mid = (lo + hi) // 2
        if edges[mid] <= lateral:
            lo = mid + 1
        else:
            hi = mid
    row = lo - 1
    return row if 0 <= row < edges.shape[0] - 1 else -1


@register_jitable
def row_lateral(lateral: float, row: int, offsets: np.ndarray) -> float:
    """Signed offset [m] from the centre line of ``row``, left of the driving direction
    positive (rows are driven alternately start to end and back); 0 for ``row < 0``."""
    if row < 0:
        return 0.0
    sign = 1.0 if row % 2 == 0 else -1.0
    return (lateral - offsets[row]) * sign


@register_jitable
def first_at_least(values: np.ndarray, start: int, stop: int, bound: float) -> int:
    """The first index in ``[start, stop)`` of the sorted ``values`` with a value >=
    ``bound`` (``stop`` if none)."""
    lo, hi = start, stop
    while lo < hi:
        mid = (lo + hi) // 2
        if values[mid] < bound:
            lo = mid + 1
        else:
            hi = mid
    return lo


NEAR_SCAN = 8
"""Entries :func:`first_at_least_near` looks at one by one before its binary search."""


@register_jitable
def first_at_least_near(values: np.ndarray, start: int, stop: int, bound: float) -> int:
    """:func:`first_at_least` (the same index) for a ``bound`` expected a few entries
    past ``start``: the first :data:`NEAR_SCAN` entries one by one, then a binary search
    of the rest. Why: the end of a step's window of candidate weeds is most often within
    one or two weeds of its start (the array moves a few centimetres a step), where a
    binary search over the row takes about six mispredicted branches."""
    j = start
    end = min(stop, start + NEAR_SCAN)
    while j < end and values[j] < bound:
        j += 1
    if j < end or j == stop:
        return j
    return first_at_least(values, j, stop, bound)


@register_jitable
def candidate_range(x0: float, y0: float, c0: float, s0: float, x1: float, y1: float,
                    c1: float, s1: float, row: int, geo: np.ndarray, offsets: np.ndarray,
                    along: np.ndarray, start: int, stop: int,
                    max_lateral: float) -> tuple[int, int]:
    """The weeds ``[lo, hi)`` of ``start:stop`` of ``row`` (sorted by ``along``) that a
    line through ``(x, y)`` across the heading ``(c, s)`` can cross from pose 0 to pose
    1 (every weed of the row when the heading is nearly across the row).

    A weed ``O + s d + (offset + l) n`` (``|l| <= max_lateral``) is ahead of pose k
    where ``A_k + B_k s + C_k l > 0`` (``B_k = d . f_k``); with both ``B_k`` of one sign
    and at least :data:`ALIGNED_MIN`, the sign can only change for ``s`` between the two
    poses' roots, widened by the lateral spread."""
    if geo.shape[0] > GEO_SIZE:
        return curved_candidates(x0, y0, c0, s0, x1, y1, c1, s1, row, geo, offsets, along,
                                 start, stop, max_lateral)
    lo_j, hi_j = start, stop
    b0 = geo[2] * c0 + geo[3] * s0
    b1 = geo[2] * c1 + geo[3] * s1
    if (b0 >= ALIGNED_MIN and b1 >= ALIGNED_MIN) or (b0 <= -ALIGNED_MIN
                                                     and b1 <= -ALIGNED_MIN):
        offset = offsets[row]
        n0 = geo[4] * c0 + geo[5] * s0
        n1 = geo[4] * c1 + geo[5] * s1
        a0 = (geo[0] - x0) * c0 + (geo[1] - y0) * s0 + offset * n0
        a1 = (geo[0] - x1) * c1 + (geo[1] - y1) * s1 + offset * n1
        e0 = abs(n0) * max_lateral
        e1 = abs(n1) * max_lateral
        r0a, r0b = (-a0 - e0) / b0, (-a0 + e0) / b0
        r1a, r1b = (-a1 - e1) / b1, (-a1 + e1) / b1
        low = min(min(r0a, r0b), min(r1a, r1b))
        high = max(max(r0a, r0b), max(r1a, r1b))
        margin = WINDOW_MARGIN_M + 1e-9 * (abs(low) + abs(high))
        lo_j = first_at_least(along, start, stop, low - margin)
        hi_j = first_at_least_near(along, lo_j, stop, high + margin)
    return lo_j, hi_j


@register_jitable
def curved_reach(x: float, y: float, c: float, s: float, offset: float,
                 max_lateral: float, geo: np.ndarray) -> tuple[float, float]:
    """A pose's station ``a`` on a curved field and the half-width [m] of stations
    around it where its line across the heading can meet the weeds of the row at
    ``offset`` (``|lateral - offset| <= max_lateral``): the lateral distance ``D`` to
    cover over the rate at which the line gains lateral distance (the cosine between
    heading and the local tangent, at least 0.1), times 3 for the station's stretch
    across a curve (at most 1 / (1 - 0.8) on the field, a few tenths on its rows) and
    the row's bend, plus :data:`CURVED_WINDOW_M`."""
    a, lat = curved_to_field(x, y, geo)
    _, f1, _ = curve_at(a, geo)
    r = math.sqrt(1.0 + f1 * f1)
    rate = abs(((geo[2] + f1 * geo[4]) * c + (geo[3] + f1 * geo[5]) * s) / r)
    reach = (abs(lat - offset) + max_lateral) / max(rate, 0.1)
    return a, 3.0 * reach + CURVED_WINDOW_M


@register_jitable
def curved_candidates(x0: float, y0: float, c0: float, s0: float, x1: float, y1: float,
                      c1: float, s1: float, row: int, geo: np.ndarray, offsets: np.ndarray,
                      along: np.ndarray, start: int, stop: int,
                      max_lateral: float) -> tuple[int, int]:
    """:func:`candidate_range` of a curved row: with both headings within
    :data:`CURVED_ALIGNED_MIN` of the field's axis (one sign), the weeds whose station
    lies between the poses' stations widened by their reach (:func:`curved_reach`);
    else every weed of the row."""
    b0 = geo[2] * c0 + geo[3] * s0
    b1 = geo[2] * c1 + geo[3] * s1
    if not ((b0 >= CURVED_ALIGNED_MIN and b1 >= CURVED_ALIGNED_MIN)
            or (b0 <= -CURVED_ALIGNED_MIN and b1 <= -CURVED_ALIGNED_MIN)):
        return start, stop
    a0, w0 = curved_reach(x0, y0, c0, s0, offsets[row], max_lateral, geo)
    a1, w1 = curved_reach(x1, y1, c1, s1, offsets[row], max_lateral, geo)
    low = min(a0 - w0, a1 - w1)
    high = max(a0 + w0, a1 + w1)
    if not (low <= high):  # NaN (a diverged robot): every weed of the row
        return start, stop
    lo_j = first_at_least(along, start, stop, low)
    return lo_j, first_at_least_near(along, lo_j, stop, high)


@register_jitable
def line_crossing(px: float, py: float, x0: float, y0: float, c0: float, s0: float,
                  x1: float, y1: float, c1: float, s1: float) -> tuple[bool, float, float]:
    """Whether the line through ``(x, y)`` across the heading ``(c, s)`` crosses the point
    ``(px, py)`` from pose 0 to pose 1 (its ahead-coordinate changes sign), the fraction
    of the step at the crossing and the point's lateral position along the line there
    (left positive; linear interpolation between the poses)."""
    dx0, dy0 = px - x0, py - y0
    dx1, dy1 = px - x1, py - y1
    ahead0 = dx0 * c0 + dy0 * s0
    ahead1 = dx1 * c1 + dy1 * s1
    if (ahead0 > 0.0) == (ahead1 > 0.0):
        return False, 0.0, 0.0
    left0 = -dx0 * s0 + dy0 * c0
    left1 = -dx1 * s1 + dy1 * c1
    fraction = ahead0 / (ahead0 - ahead1)
    return True, fraction, left0 + fraction * (left1 - left0)


@register_jitable(inline="always")
def sweep_row(x0: float, y0: float, c0: float, s0: float, x1: float, y1: float, c1: float,
              s1: float, row: int, geo: np.ndarray, offsets: np.ndarray, xy: np.ndarray,
              along: np.ndarray, start: int, stop: int, max_lateral: float,
              half_width: float, count: bool, passed: np.ndarray, treated: np.ndarray,
              hits: bool, hit: np.ndarray, pending: np.ndarray, n_pending: int,
              params: np.ndarray, t0: float, tally: np.ndarray) -> tuple[int, int]:
    """The nozzle array's line (through h, across the heading ``(c, s)``) moving from
    pose 0 to pose 1 over the weeds ``start:stop`` of ``row`` (sorted by ``along``;
    the candidates of :func:`candidate_range`): a weed is passed where the line crosses
    it (:func:`line_crossing`), treated if its lateral position at that crossing is
    within ``half_width``. With ``count``, updates the sticky flags ``passed``,
    ``treated``; returns the numbers newly passed and newly treated. With ``hits``, in
    the same sweep, the drop-on-demand hits of the crossings (:func:`hit_test`; skipped
    while no nozzle window is pending, as none can be open): one pass over the weeds
    for both."""
    lo_j, hi_j = candidate_range(x0, y0, c0, s0, x1, y1, c1, s1, row, geo, offsets, along,
                                 start, stop, max_lateral)
    new_passed, new_treated = 0, 0
    hits = hits and n_pending > 0
    for j in range(lo_j, hi_j):
        crossed, fraction, lateral = line_crossing(xy[j, 0], xy[j, 1], x0, y0, c0, s0, x1,
                                                   y1, c1, s1)
        if crossed:
            if count:
                if not passed[j]:
                    passed[j] = True
                    new_passed += 1
                if abs(lateral) <= half_width and not treated[j]:
                    treated[j] = True
                    new_treated += 1
            if hits:
                hit_test(j, fraction, lateral, hit, pending, n_pending, params, t0, tally)
    return new_passed, new_treated


@register_jitable
def wheel_lateral(x: float, y: float, c: float, s: float, a: float, half_track: float,
                  side: float, geo: np.ndarray) -> tuple[float, float]:
    """Field frame ``(along, lateral)`` of a drive wheel: on the axle, ``a`` behind h,
    ``side * half_track`` to the left (side +1: left wheel, -1: right)."""
    ax = x - a * c
    ay = y - a * s
    lx = half_track * -s  # half_track times the left unit vector (-s, c)
    ly = half_track * c
    if side > 0.0:
        return to_field(ax + lx, ay + ly, geo)
    return to_field(ax - lx, ay - ly, geo)


@register_jitable(inline="always")
def damage_step(x: float, y: float, c: float, s: float, a: float, half_track: float,
                crop_half_width: float, geo: np.ndarray, offsets: np.ndarray,
                length: float, prev: np.ndarray, inside: np.ndarray, count: bool) -> int:
    """Crop-damage events of one step of one robot: a wheel entering the strip of
    half-width ``crop_half_width`` around a row line (within the rows' extent) or
    jumping across it since the last pose (``prev``: each wheel's offset from each row
    line, ``inside``: whether it was on the strip, ``(2, R)``, updated). With ``count``
    False only the state is set (the start of an episode)."""
    events = 0
    for w in range(2):
        along, lateral = wheel_lateral(x, y, c, s, a, half_track, 1.0 - 2.0 * w, geo)
        within = along >= 0.0 and along <= length
        for r in range(offsets.shape[0]):
            lat = lateral - offsets[r]
            if count:
                lo = min(lat, prev[w, r])
                hi = max(lat, prev[w, r])
                if within and lo <= crop_half_width and hi >= -crop_half_width \
                        and not inside[w, r]:
                    events += 1
            prev[w, r] = lat
            inside[w, r] = within and abs(lat) <= crop_half_width
    return events


# ------------------------------------------------------------------ batch loops
@cached_njit()
def account(state: np.ndarray, prev_pose: np.ndarray, geo: np.ndarray, offsets: np.ndarray,
            edges: np.ndarray, length: float, weeds_xy: np.ndarray, weeds_along: np.ndarray,
            row_start: np.ndarray, max_lateral: np.ndarray, passed: np.ndarray,
            treated: np.ndarray, half_width: float, a: float, half_track: float,
            crop_half_width: float, damage_prev: np.ndarray, damage_inside: np.ndarray,
            counts: np.ndarray, events_so_far: np.ndarray, step_treated: np.ndarray,
            step_damage: np.ndarray, headland: float, side_margin: float,
            outside: np.ndarray, moving: np.ndarray, steps: np.ndarray,
            detectable: np.ndarray, seen: np.ndarray, hit: np.ndarray, pending: np.ndarray,
            n_pending: np.ndarray, spray_params: np.ndarray,
            spray_tally: np.ndarray) -> None:  # pragma: no cover
    """Account for the step every robot just made (true states: rows 0-3 of ``state``
    ``(k, N)``): the nozzles spray the row h is in at the step's start, else at its end
    (neither row end is lost to a step straddling it), off in the headland; the wheels'
    crop damage. ``counts`` ``(N, 2+)``: passed, treated weeds so far, and
    ``events_so_far`` ``(N,)`` the damage events (updated); ``step_treated``,
    ``step_damage`` ``(N,)``: this step's; ``prev_pose`` ``(N, 3)`` becomes the pose;
    ``outside`` ``(N,)``: whether h has left the field (beyond ``headland`` of the row
    ends, ``side_margin`` of the outer rows).

    With it, the drop-on-demand spraying of each ``moving`` robot for the step that
    ends at step ``steps[i]`` (the numbers of :func:`spray`, the arguments from
    ``detectable`` on): its detection and herbicide (:func:`detect_and_dose`), and its
    hits in the same sweep of the array's line over the weeds (:func:`sweep_row`), so
    the weeds under the array are visited once for both."""
    account_robots(state, prev_pose, geo, offsets, edges, length, weeds_xy, weeds_along,
                   row_start, max_lateral, passed, treated, half_width, a, half_track,
                   crop_half_width, damage_prev, damage_inside, counts, events_so_far,
                   step_treated, step_damage, headland, side_margin, outside, moving, steps,
                   detectable, seen, hit, pending, n_pending, spray_params, spray_tally,
                   np.empty(int(spray_params[5])))


@cached_njit(_nrt=False)
def account_robots(state: np.ndarray, prev_pose: np.ndarray, geo: np.ndarray,
                   offsets: np.ndarray, edges: np.ndarray, length: float,
                   weeds_xy: np.ndarray, weeds_along: np.ndarray, row_start: np.ndarray,
                   max_lateral: np.ndarray, passed: np.ndarray, treated: np.ndarray,
                   half_width: float, a: float, half_track: float, crop_half_width: float,
                   damage_prev: np.ndarray, damage_inside: np.ndarray, counts: np.ndarray,
                   events_so_far: np.ndarray, step_treated: np.ndarray,
                   step_damage: np.ndarray, headland: float, side_margin: float,
                   outside: np.ndarray, moving: np.ndarray, steps: np.ndarray,
                   detectable: np.ndarray, seen: np.ndarray, hit: np.ndarray,
                   pending: np.ndarray, n_pending: np.ndarray, spray_params: np.ndarray,
                   spray_tally: np.ndarray, covered: np.ndarray) -> None:  # pragma: no cover
    """:func:`account`'s loop over the robots (``covered``: :func:`open_time`'s scratch,
    one entry per nozzle), compiled without Numba's reference counting (``_nrt=False``).
    Why: with it, every per-robot view (``weeds_xy[i]``, ...) and every array argument
    of a helper is an atomic increment and decrement of its owner's count, which
    Numba's pruning pass leaves in this loop's branches: ``perf`` put them at about a
    third of the driven step's accounting (``docs/throughput.md``). This loop allocates
    nothing and keeps no array beyond the call (the caller owns every one), so it needs
    no counts; the numbers are the same."""
    dt = spray_params[7]
    # a step's state (rows 5-7: cos, sin of psi and diverged; compiled_batch.step_robots)
    # holds the end pose's cos and sin of psi, unless it diverged (then of a bounded psi)
    with_heading = state.shape[0] > 7
    for i in range(state.shape[1]):
        x1, y1, psi1 = state[0, i], state[1, i], state[2, i]
        x0, y0, psi0 = prev_pose[i, 0], prev_pose[i, 1], prev_pose[i, 2]
        row = spray_row_of(x0, y0, x1, y1, geo, length, edges)
        c0, s0 = math.cos(psi0), math.sin(psi0)
        if with_heading and state[7, i] == 0.0:
            c1, s1 = state[5, i], state[6, i]  # math.cos(psi1), math.sin(psi1)
        else:
            c1, s1 = math.cos(psi1), math.sin(psi1)
        sprays = moving[i]
        t0 = (steps[i] - 1) * dt
        waiting = n_pending[i]
        if sprays:
            waiting = detect_and_dose(
                t0, x0, y0, c0, s0, x1, y1, c1, s1, state[3, i], row, geo, offsets, edges,
                length, weeds_xy[i], weeds_along[i], row_start[i], max_lateral[i],
                detectable[i], seen[i], pending[i], waiting, spray_params, spray_tally[i],
                covered)
        new_treated = 0
        if row >= 0:
            new_passed, new_treated = sweep_row(
                x0, y0, c0, s0, x1, y1, c1, s1, row, geo, offsets, weeds_xy[i],
                weeds_along[i], row_start[i, row], row_start[i, row + 1],
                max_lateral[i, row], half_width, True, passed[i], treated[i], sprays, hit[i],
                pending[i], waiting, spray_params, t0, spray_tally[i])
            counts[i, 0] += new_passed
            counts[i, 1] += new_treated
        if sprays:
            n_pending[i] = expire(pending[i], waiting, t0 + dt) if waiting > 0 else 0
        events = damage_step(x1, y1, c1, s1, a, half_track, crop_half_width, geo, offsets,
                             length, damage_prev[i], damage_inside[i], True)
        events_so_far[i] += events
        step_treated[i] = new_treated
        step_damage[i] = events
        along1, lat1 = to_field(x1, y1, geo)
        outside[i] = not (along1 >= -headland and along1 <= length + headland
                          and lat1 >= -side_margin and lat1 <= offsets[-1] + side_margin)
        prev_pose[i, 0], prev_pose[i, 1], prev_pose[i, 2] = x1, y1, psi1


@cached_njit()
def sweep(h0: np.ndarray, psi0: np.ndarray, h1: np.ndarray, psi1: np.ndarray, row: np.ndarray,
          geo: np.ndarray, offsets: np.ndarray, weeds_xy: np.ndarray, weeds_along: np.ndarray,
          row_start: np.ndarray, max_lateral: np.ndarray, half_width: float,
          passed: np.ndarray, treated: np.ndarray, counts: np.ndarray,
          step_treated: np.ndarray) -> None:  # pragma: no cover
    """:func:`sweep_row` of every robot from pose 0 (``h0`` ``(N, 2)``, ``psi0``) to pose
    1 over the row ``row[i]`` it sprays (-1: spraying off); ``counts`` ``(N, 2)`` passed,
    treated so far (updated), ``step_treated`` this step's."""
    no_pending = np.empty((0, 3))  # (no drop-on-demand hits here)
    no_params = np.empty(0)
    for i in range(h0.shape[0]):
        r = row[i]
        step_treated[i] = 0
        if r < 0 or r >= row_start.shape[1] - 1:
            continue
        new_passed, new_treated = sweep_row(
            h0[i, 0], h0[i, 1], math.cos(psi0[i]), math.sin(psi0[i]), h1[i, 0], h1[i, 1],
            math.cos(psi1[i]), math.sin(psi1[i]), r, geo, offsets, weeds_xy[i],
            weeds_along[i], row_start[i, r], row_start[i, r + 1], max_lateral[i, r],
            half_width, True, passed[i], treated[i], False, passed[i], no_pending, 0,
            no_params, 0.0, no_params)
        counts[i, 0] += new_passed
        counts[i, 1] += new_treated
        step_treated[i] = new_treated


@cached_njit()
def damage(h: np.ndarray, psi: np.ndarray, geo: np.ndarray, offsets: np.ndarray,
           length: float, a: float, half_track: float, crop_half_width: float,
           damage_prev: np.ndarray, damage_inside: np.ndarray, count: bool,
           events: np.ndarray) -> None:  # pragma: no cover
    """:func:`damage_step` of every robot at its pose (``h`` ``(N, 2)``, ``psi``):
    ``events`` ``(N,)`` gets this step's events (0 without ``count``: a start)."""
    for i in range(h.shape[0]):
        events[i] = damage_step(h[i, 0], h[i, 1], math.cos(psi[i]), math.sin(psi[i]), a,
                                half_track, crop_half_width, geo, offsets, length,
                                damage_prev[i], damage_inside[i], count)


# ------------------------------------------------------- drop-on-demand spraying
SPRAY_PARAMS = ("look_ahead", "latency_s", "compensated", "margin", "nozzle_width",
                "nozzle_count", "half_width", "dt", "detection_rate")
"""The entries of the ``params`` array of :func:`spray`, in order."""
SPRAY_TALLY = ("weeds_detected", "weeds_hit", "sprayed_area", "broadcast_area")
"""The columns of the per-robot ``tally`` of :func:`spray`: weeds detected, weeds hit,
area sprayed by the open nozzles and by the whole array over the same rows [m^2]."""
MIN_SPRAY_SPEED = 1e-3
"""[m/s] below this forward speed at detection no window is scheduled (the arrival
time would be unbounded)."""


@register_jitable
def nozzle_of(lateral: float, half_width: float, nozzle_width: float, count: int) -> int:
    """The nozzle over the lateral position [m] (0: the rightmost), clipped to the array."""
    k = int(math.floor((lateral + half_width) / nozzle_width))
    return 0 if k < 0 else (count - 1 if k >= count else k)


@register_jitable
def schedule(t_seen: float, lateral: float, speed: float, params: np.ndarray,
             pending: np.ndarray, n_pending: int) -> int:
    """Schedule the window of a weed seen by the detector at time ``t_seen`` [s] at
    ``lateral`` [m], the robot moving at ``speed`` [m/s]: dead-reckoned, it arrives
    under the array ``look_ahead / speed`` later (plus the latency if it is not
    compensated); its nozzle opens ``margin / speed`` either side of that, never before
    the detection is reported (``t_seen + latency``). ``pending`` ``(P, 3)`` holds
    nozzle, opening and closing time, sorted by opening time; returns the new count."""
    if not speed > MIN_SPRAY_SPEED:
        return n_pending
    latency = params[1]
    arrival = t_seen + params[0] / speed + (0.0 if params[2] != 0.0 else latency)
    half = params[3] / speed
    t_open = max(arrival - half, t_seen + latency)
    t_close = arrival + half
    if not t_close > t_open or n_pending >= pending.shape[0]:
        return n_pending
    k = n_pending
    while k > 0 and pending[k - 1, 1] > t_open:  # insertion, keeping the opening order
        pending[k, 0], pending[k, 1], pending[k, 2] = (pending[k - 1, 0], pending[k - 1, 1],
                                                       pending[k - 1, 2])
        k -= 1
    pending[k, 0] = nozzle_of(lateral, params[6], params[4], int(params[5]))
    pending[k, 1], pending[k, 2] = t_open, t_close
    return n_pending + 1


@register_jitable
def open_time(pending: np.ndarray, n_pending: int, t0: float, t1: float,
              covered: np.ndarray) -> float:
    """The nozzle-seconds open within ``[t0, t1]``: per nozzle the length of the union
    of its windows there (the windows in opening order; ``covered`` per nozzle, scratch).
    0 at once when the first window opens at ``t1`` or later (so do all: the loop would
    add nothing), the common case: a window is scheduled about a second ahead."""
    if n_pending == 0 or pending[0, 1] >= t1:
        return 0.0
    for k in range(covered.shape[0]):
        covered[k] = t0
    total = 0.0
    for p in range(n_pending):
        k = int(pending[p, 0])
        a = max(pending[p, 1], covered[k])
        b = min(pending[p, 2], t1)
        if b > a:
            total += b - a
            covered[k] = b
    return total


@register_jitable
def is_open(pending: np.ndarray, n_pending: int, nozzle: int, t: float) -> bool:
    """Whether ``nozzle`` is open at time ``t`` [s]."""
    for p in range(n_pending):
        if pending[p, 1] > t:
            return False
        if int(pending[p, 0]) == nozzle and t <= pending[p, 2]:
            return True
    return False


@register_jitable
def expire(pending: np.ndarray, n_pending: int, t: float) -> int:
    """Drop the windows closed before ``t`` (the order kept); returns the new count."""
    kept = 0
    for p in range(n_pending):
        if pending[p, 2] >= t:
            if kept != p:
                pending[kept, 0], pending[kept, 1], pending[kept, 2] = (
                    pending[p, 0], pending[p, 1], pending[p, 2])
            kept += 1
    return kept


@register_jitable(inline="always")
def hit_test(j: int, fraction: float, lateral: float, hit: np.ndarray, pending: np.ndarray,
             n_pending: int, params: np.ndarray, t0: float,
             tally: np.ndarray) -> None:  # pragma: no cover (compiled)
    """The array's line crossed weed ``j`` at ``fraction`` of the step that starts at
    ``t0``, ``lateral`` along the line: hit (sticky, counted in ``tally[1]``) if within
    the array's half width and under a nozzle open at that moment (:func:`is_open`)."""
    half_width = params[6]
    if not hit[j] and abs(lateral) <= half_width and is_open(
            pending, n_pending, nozzle_of(lateral, half_width, params[4], int(params[5])),
            t0 + fraction * params[7]):
        hit[j] = True
        tally[1] += 1.0


@register_jitable
def spray_row_of(x0: float, y0: float, x1: float, y1: float, geo: np.ndarray,
                 length: float, edges: np.ndarray) -> int:
    """The row sprayed over a step of h from ``(x0, y0)`` to ``(x1, y1)``: the row h is
    in at the start, else at the end, -1 (off) in the headland."""
    along0, lat0 = to_field(x0, y0, geo)
    row = row_at(along0, lat0, length, edges)
    if row < 0:
        along1, lat1 = to_field(x1, y1, geo)
        row = row_at(along1, lat1, length, edges)
    return row


@register_jitable(inline="always")
def detect_and_dose(t0: float, x0: float, y0: float, c0: float, s0: float, x1: float,
                    y1: float, c1: float, s1: float, speed: float, row: int,
                    geo: np.ndarray, offsets: np.ndarray, edges: np.ndarray, length: float,
                    xy: np.ndarray, along: np.ndarray, row_start: np.ndarray,
                    max_lateral: np.ndarray, detectable: np.ndarray, seen: np.ndarray,
                    pending: np.ndarray, n_pending: int, params: np.ndarray,
                    tally: np.ndarray, covered: np.ndarray) -> int:  # pragma: no cover
    """Steps 1 and 2 of :func:`spray_robot` (detection, herbicide) of one robot's step;
    ``row``: the row h sprays (:func:`spray_row_of`). Returns the new number of pending
    windows."""
    dt = params[7]
    look, half_width = params[0], params[6]
    dx0, dy0, dx1, dy1 = x0 + look * c0, y0 + look * s0, x1 + look * c1, y1 + look * s1
    row_d = spray_row_of(dx0, dy0, dx1, dy1, geo, length, edges)
    if row_d >= 0:
        lo, hi = candidate_range(dx0, dy0, c0, s0, dx1, dy1, c1, s1, row_d, geo, offsets,
                                 along, row_start[row_d], row_start[row_d + 1],
                                 max_lateral[row_d])
        for j in range(lo, hi):
            if seen[j]:  # (a weed is seen once: its crossing need not be computed again)
                continue
            crossed, fraction, lateral = line_crossing(xy[j, 0], xy[j, 1], dx0, dy0, c0, s0,
                                                       dx1, dy1, c1, s1)
            if crossed:
                seen[j] = True
                if detectable[j] and abs(lateral) <= half_width:
                    tally[0] += 1.0
                    n_pending = schedule(t0 + fraction * dt, lateral, speed, params, pending,
                                         n_pending)
    distance = math.hypot(x1 - x0, y1 - y0)
    if not math.isfinite(distance):  # a diverged robot sprays nothing more
        distance = 0.0
    if n_pending > 0:  # (no window pending: no nozzle open, nothing to add)
        tally[2] += params[4] * open_time(pending, n_pending, t0, t0 + dt,
                                          covered) * distance / dt
    if row >= 0:
        tally[3] += 2.0 * half_width * distance
    return n_pending


@register_jitable
def spray_robot(t0: float, x0: float, y0: float, psi0: float, x1: float, y1: float,
                psi1: float, speed: float, geo: np.ndarray, offsets: np.ndarray,
                edges: np.ndarray, length: float, xy: np.ndarray, along: np.ndarray,
                row_start: np.ndarray, max_lateral: np.ndarray, detectable: np.ndarray,
                seen: np.ndarray, hit: np.ndarray, pending: np.ndarray, n_pending: int,
                params: np.ndarray, tally: np.ndarray,
                covered: np.ndarray) -> int:  # pragma: no cover (compiled)
    """One robot's step from pose 0 (time ``t0``) to pose 1 under drop-on-demand
    spraying; returns the new number of pending windows.

    1. The detector, a line ``look_ahead`` ahead of h across the heading as wide as the
       array, sees the weeds it crosses in the row its centre is in (at the step's start,
       else its end); a ``detectable`` weed seen within the array's half width is
       detected and its window scheduled (:func:`schedule`, ``speed``: the forward speed).
    2. The herbicide: the open nozzle-seconds of the step (:func:`open_time`) times the
       nozzle width and the step's mean speed (distance travelled while open, linear in
       the step); the broadcast reference is the whole array's width times the distance
       travelled while h is in a row (the rule of :func:`account`).
    3. The hits: a weed the array's line crosses (:func:`sweep_row`'s crossing, the
       row of :func:`account`) within the half width is hit if the nozzle over its
       position at the crossing is open at the crossing's time (:func:`hit_test`).
    4. Windows closed before the step's end are dropped (:func:`expire`).

    :func:`account` does the same inside its own sweep of the array's line (one pass
    over the weeds for the nozzles' accounting and the hits); this is for poses given
    by hand (:func:`spray`)."""
    c0, s0, c1, s1 = math.cos(psi0), math.sin(psi0), math.cos(psi1), math.sin(psi1)
    row = spray_row_of(x0, y0, x1, y1, geo, length, edges)
    n_pending = detect_and_dose(t0, x0, y0, c0, s0, x1, y1, c1, s1, speed, row, geo,
                                offsets, edges, length, xy, along, row_start, max_lateral,
                                detectable, seen, pending, n_pending, params, tally, covered)
    if row >= 0:
        sweep_row(x0, y0, c0, s0, x1, y1, c1, s1, row, geo, offsets, xy, along,
                  row_start[row], row_start[row + 1], max_lateral[row], params[6], False,
                  hit, hit, True, hit, pending, n_pending, params, t0, tally)
    return expire(pending, n_pending, t0 + params[7]) if n_pending > 0 else 0


@cached_njit()
def spray(active: np.ndarray, steps: np.ndarray, state: np.ndarray, prev_pose: np.ndarray,
          geo: np.ndarray, offsets: np.ndarray, edges: np.ndarray, length: float,
          weeds_xy: np.ndarray, weeds_along: np.ndarray, row_start: np.ndarray,
          max_lateral: np.ndarray, detectable: np.ndarray, seen: np.ndarray, hit: np.ndarray,
          pending: np.ndarray, n_pending: np.ndarray, params: np.ndarray,
          tally: np.ndarray) -> None:  # pragma: no cover (compiled)
    """:func:`spray_robot` of every ``active`` robot for the step that ends at step
    ``steps[i]`` (time ``steps[i] * dt``), from ``prev_pose[i]`` (x, y, psi) to the
    state ``state[:, i]`` (x, y, psi, u: rows 0-3); ``prev_pose`` is not changed."""
    covered = np.empty(int(params[5]))
    dt = params[7]
    for i in range(state.shape[1]):
        if not active[i]:
            continue
        n_pending[i] = spray_robot(
            (steps[i] - 1) * dt, prev_pose[i, 0], prev_pose[i, 1], prev_pose[i, 2],
            state[0, i], state[1, i], state[2, i], state[3, i], geo, offsets, edges, length,
            weeds_xy[i], weeds_along[i], row_start[i], max_lateral[i], detectable[i],
            seen[i], hit[i], pending[i], n_pending[i], params, tally[i], covered)


@cached_njit()
def reset_spray(rngs: Any, index: np.ndarray, total: np.ndarray, rate: float,
                detectable: np.ndarray, seen: np.ndarray, hit: np.ndarray,
                n_pending: np.ndarray, tally: np.ndarray) -> None:  # pragma: no cover
    """Robots ``index`` start an episode: nothing seen, hit or pending, the tally at 0,
    and which of their ``total[i]`` weeds (in stored order) the detector will detect:
    all at ``rate`` 1, none at 0, else each with probability ``rate`` from one uniform
    per weed of ``rngs[i]`` (drawn after the weeds and the GNSS error, only then)."""
    for j in range(index.shape[0]):
        i = index[j]
        seen[i] = False
        hit[i] = False
        detectable[i] = False
        n_pending[i] = 0
        tally[i] = 0.0
        if rate >= 1.0:
            detectable[i, :total[i]] = True
        elif rate > 0.0:
            rng = rngs[i]
            for k in range(total[i]):
                detectable[i, k] = rng.random() < rate


@register_jitable
def fill_spray_info(i: int, tally: np.ndarray, task_info: np.ndarray,
                    first: int) -> None:  # pragma: no cover (compiled)
    """Robot ``i``'s :data:`SPRAY_TALLY` into rows ``first:`` of ``task_info``."""
    for k in range(tally.shape[1]):
        task_info[first + k, i] = tally[i, k]


@cached_njit(_nrt=False)  # no allocation, no array kept: as account_robots
def observe(index: np.ndarray, state: np.ndarray, command: np.ndarray, diverged: np.ndarray,
            gnss: np.ndarray, table: np.ndarray, steps: np.ndarray, safe: float,
            geo: np.ndarray, offsets: np.ndarray, edges: np.ndarray, length: float, dt: float,
            mass_params: np.ndarray, with_obs: bool, obs: np.ndarray,
            info: np.ndarray, body: bool = False) -> None:  # pragma: no cover
    """For robots ``index``: if ``with_obs``, the observation ``obs[i]`` (``14 + 2K``)
    from the measured pose (the true h and psi plus the GNSS error): the tracking fields
    (:func:`tracking_outputs` on the measured pose, the reference row ``table[steps[i]]``),
    then the lateral error from the row the measured h is in and whether it sprays; and
    ``info[:, i]``: row, lateral error and spraying of the true pose, and the mass [kg]
    at the robot's time (``mass_params``: mass at the route's start, its drop over the
    route, route duration; :func:`rowbot_env.tasks.row_crop.realities.payload_line`). A
    diverged robot is measured at its state with NaN as 0, clipped to ``[-safe, safe]``.
    ``body``: the observation's frame (``observation_frame="body"``, the -v1 ids;
    :func:`tracking_outputs`); the row-crop fields are the same in both frames."""
    width = obs.shape[1]
    for j in range(index.shape[0]):
        i = index[j]
        x, y, psi, u, w = state[0, i], state[1, i], state[2, i], state[3, i], state[4, i]
        if diverged[i]:
            x, y, psi = bounded(x, safe), bounded(y, safe), bounded(psi, safe)
            u, w = bounded(u, safe), bounded(w, safe)
        if with_obs:
            mx, my, mpsi = x + gnss[i, 0], y + gnss[i, 1], psi + gnss[i, 2]
            tracking_outputs(mx, my, math.cos(mpsi), math.sin(mpsi), u, w, command[0, i],
                             command[1, i], table[steps[i]], obs[i], -1.0, body)
            along, lateral = to_field(mx, my, geo)
            row = row_at(along, lateral, length, edges)
            obs[i, width - 2] = row_lateral(lateral, row, offsets)
            obs[i, width - 1] = 1.0 if row >= 0 else 0.0
        along, lateral = to_field(x, y, geo)
        row = row_at(along, lateral, length, edges)
        info[0, i] = row
        info[1, i] = row_lateral(lateral, row, offsets)
        info[2, i] = 1.0 if row >= 0 else 0.0
        used = (steps[i] * dt) / mass_params[2]
        used = 0.0 if used < 0.0 else (1.0 if used > 1.0 else used)
        info[3, i] = mass_params[0] - mass_params[1] * used


OUTAGE_WIDTH = 5
"""A robot's GNSS-outage state: time left [s] (<= 0: no outage), the dead-reckoning
position error x, y [m] and its drift velocity x, y [m/s]."""
OUTAGE_PARAMS = ("enabled", "start_probability", "duration_s", "decay", "spread",
                 "drift_std", "dt")
"""The entries of :func:`gnss_outages`' ``params``, in order."""


@register_jitable
def outage_step(rng: Any, row: np.ndarray, params: np.ndarray) -> None:  # pragma: no cover
    """One period of a robot's GNSS outages (``row``: :data:`OUTAGE_WIDTH`, updated;
    ``params``: :data:`OUTAGE_PARAMS`). Three numbers from ``rng`` every period, in
    this order: a uniform (an outage starts with ``start_probability`` when none is
    on) and two normals (the drift velocity's innovation). An outage lasts
    ``duration_s``; while it lasts the position error integrates a drift velocity that
    is Gauss-Markov (standard deviation ``drift_std`` [m/s] per axis, ``decay`` and
    ``spread`` of its correlation time, drawn stationary at the outage's start), so the
    error grows like dead reckoning: as ``drift_std * t`` at first, as ``sqrt(t)`` after
    the correlation time. When it ends the error is 0 again (the fix is back)."""
    start = rng.random()
    n_x = rng.standard_normal()
    n_y = rng.standard_normal()
    std, dt = params[5], params[6]
    if row[0] <= 0.0:
        if start >= params[1]:
            return
        row[0], row[1], row[2] = params[2], 0.0, 0.0
        row[3], row[4] = std * n_x, std * n_y
        return
    row[1] += row[3] * dt
    row[2] += row[4] * dt
    row[3] = params[3] * row[3] + params[4] * std * n_x
    row[4] = params[3] * row[4] + params[4] * std * n_y
    row[0] -= dt
    if row[0] <= 0.0:
        row[0], row[1], row[2], row[3], row[4] = 0.0, 0.0, 0.0, 0.0, 0.0


@register_jitable
def gnss_outages(rngs: Any, moving: np.ndarray, gnss: np.ndarray, outage: np.ndarray,
                 params: np.ndarray) -> np.ndarray:  # pragma: no cover (compiled)
    """The measured pose's errors ``(N, 3)`` under GNSS outages: the RTK errors ``gnss``
    plus each robot's dead-reckoning error (``outage`` ``(N, OUTAGE_WIDTH)``, advanced
    one period for the ``moving`` robots by :func:`outage_step`, after the step's other
    draws from ``rngs[i]``); the heading error is the RTK one."""
    measured = gnss.copy()
    for i in range(gnss.shape[0]):
        if moving[i]:
            outage_step(rngs[i], outage[i], params)
        measured[i, 0] += outage[i, 1]
        measured[i, 1] += outage[i, 2]
    return measured


TASK_CONSTANTS = ("length", "half_width", "half_track", "crop_half_width", "headland",
                  "side_margin", "gnss_decay", "gnss_spread", "reward_weed_weight",
                  "reward_damage_weight", "max_error", "duration_s", "dt")
"""The entries of the ``constants`` array of :func:`step_task`, in order."""
TASK_INFO_ROWS = 13
"""Rows of :func:`step_task`'s ``task_info``: weeds total, passed, treated, missed, crop
damage events, row, lateral error, spraying, mass [kg], then the drop-on-demand
spraying's :data:`SPRAY_TALLY` (from row :data:`SPRAY_INFO_ROW`)
(:data:`rowbot_env.tasks.row_crop.realities.INFO_KEYS`)."""
SPRAY_INFO_ROW = 9
"""The first row of :data:`SPRAY_TALLY` in ``task_info``."""


@register_jitable
def fill_task_info(i: int, total: np.ndarray, counts: np.ndarray, events: np.ndarray,
                   info_rows: np.ndarray, task_info: np.ndarray) -> None:  # pragma: no cover
    """Robot ``i``'s column of ``task_info`` (:data:`TASK_INFO_ROWS`) from its weed
    counts, damage events and the true pose's ``info_rows`` of :func:`observe`."""
    task_info[0, i] = total[i]
    passed = float(counts[i, 0])
    treated = float(counts[i, 1])
    task_info[1, i] = passed
    task_info[2, i] = treated
    task_info[3, i] = passed - treated
    task_info[4, i] = events[i]
    for k in range(4):
        task_info[5 + k, i] = info_rows[k, i]


@cached_njit()
def step_task(state, heading, command, moving, old_steps, new_steps, row_of, table,
              episode_steps, out_state, out_command, core_obs, reference, error, rewards, obs,
              out_reward, out_terminated, out_truncated, out_success, task_info,
              rngs, noise, base_theta, base_delta, drift, params, scale_intercept,
              scale_slope, columns, substeps, limit, coef, a, h, neg_error_scale, effort_u,
              effort_w, worst_reward, safe, body, constants, prev_pose, geo, offsets, edges,
              weeds_xy, weeds_along, row_start, max_lateral, passed, treated, counts, events,
              total, damage_prev, damage_inside, gnss, gnss_std, mass_params,
              info_rows, outage, outage_params, detectable, seen, hit, pending, n_pending,
              spray_params, spray_tally):  # pragma: no cover (compiled)
    """The row crop's whole period of every robot, in one call:

    1. for each ``moving`` robot, its step's random numbers from its own generator
       ``rngs[i]`` (:func:`draw_noise` into ``noise[i]``), its plant of the period into
       its column of ``columns`` (``params``: dt, route duration, start mass, its drop
       over the route, drift decay and spread, the 3 drift standard deviations, bump probability, bump u and
       omega standard deviations, slope flag, downhill slip x, y; the tank's eq. 2
       scaling of theta is ``scale_intercept + scale_slope * mass``) and its
       coefficients (:func:`rowbot_env.simulation.dynamics.plant_coefficients`);
    2. every robot's step and tracking outputs as the core's loop computes them
       (:func:`rowbot_env.simulation.compiled_batch.step_robots`; its arguments are
       ``state`` to ``rewards``, a robot that is not moving stays at its start);
    3. the accounting of the step (:func:`account`: nozzles, crop damage, leaving the
       field) with, in the same sweep over the weeds, the drop-on-demand spraying of
       the moving robots (detection, nozzle windows, herbicide, hits: the numbers of
       :func:`spray`; the arguments from ``detectable`` on), the GNSS errors one period on (moving robots, Gauss-Markov with the
       noise's columns 5-7), with ``outage_params[0]`` set the GNSS outages' drift
       added to them (:func:`gnss_outages`, its draws after the step's others), the
       observation from the measured pose and the true pose's info rows
       (:func:`observe`);
    4. the task's reward (tracking reward plus ``reward_weed_weight`` per treated weed
       minus ``reward_damage_weight`` per damage event), ``terminated`` (tracking error
       past ``max_error``, diverged, left the field or the route's end reached),
       ``truncated`` (``new_steps >= episode_steps``), ``is_success`` (the route's end
       reached on the field, not ended by the tracking) and ``task_info``
       (:func:`fill_task_info`); a robot that is not moving (it starts an episode at
       this step) gets reward 0 and neither end.

    The arguments up to ``task_info`` change at every step (the step's inputs and new
    outputs), the others are the robots' persistent state and the task's constants
    (``constants``: :data:`TASK_CONSTANTS`). The numbers are those of the separate calls
    this replaced, in the same order per robot."""
    n = state.shape[1]
    # the plant of the period (plant_of_period), written out there (a registered function
    # of these arrays called per robot costs about four times the arithmetic): theta at
    # the mass at the period's end (eq. 2 through the tank), delta of eq. 3 (the episode's
    # own plus the drift, the lateral slip, the slope and a bump), then the coefficient
    # rows as rowbot_env.simulation.compiled_batch.robot_coefficients writes them
    for i in range(n):  # the step's random numbers (the typed list needs the counts)
        if moving[i]:
            draw_noise(rngs[i], noise[i])
    plant_of_period(moving, old_steps, noise, heading, base_theta, base_delta, drift, params,
                    scale_intercept, scale_slope, columns, coef, substeps, h)
    robots_step(state, heading, command, limit, coef, a, h, substeps, moving, row_of,
                table, neg_error_scale, effort_u, effort_w, worst_reward, safe, body,
                out_state, out_command, core_obs, reference, error, rewards)
    step_treated = np.empty(n, dtype=np.int64)
    step_damage = np.empty(n, dtype=np.int64)
    outside = np.empty(n, dtype=np.bool_)
    length = constants[0]
    account(out_state, prev_pose, geo, offsets, edges, length, weeds_xy, weeds_along,
            row_start, max_lateral, passed, treated, constants[1], a, constants[2],
            constants[3], damage_prev, damage_inside, counts, events, step_treated,
            step_damage, constants[4], constants[5], outside, moving, new_steps,
            detectable, seen, hit, pending, n_pending, spray_params, spray_tally)
    decay, spread = constants[6], constants[7]
    for i in range(n):
        if moving[i]:
            for k in range(3):
                gnss[i, k] = decay * gnss[i, k] + spread * (noise[i, 5 + k] * gnss_std[k])
    measured = gnss
    if outage_params[0] != 0.0:  # GNSS outages (off by default: no draws, no change)
        measured = gnss_outages(rngs, moving, gnss, outage, outage_params)
    observe(np.arange(n), out_state, out_command, out_state[7], measured, table, row_of, safe,
            geo, offsets, edges, length, constants[12], mass_params, True, obs, info_rows, body)
    finish_step(moving, new_steps, error, out_state, rewards, step_treated, step_damage,
                outside, episode_steps, constants, total, counts, events, info_rows,
                spray_tally, out_reward, out_terminated, out_truncated, out_success,
                task_info)


# The parts of step_task's period without Numba's reference counting (_nrt=False, as
# account_robots: no allocation, no array kept; every per-robot view and helper argument
# would otherwise be an atomic increment and decrement in the loop). Same numbers, same order.
@cached_njit(_nrt=False)
def plant_of_period(moving, old_steps, noise, heading, base_theta, base_delta, drift, params,
                    scale_intercept, scale_slope, columns, coef, substeps,
                    h):  # pragma: no cover (compiled)
    """Step 1 of :func:`step_task` after the draws (``noise``): each moving robot's plant
    of the period into ``columns`` and its coefficients into ``coef``, ``substeps``,
    ``h``."""
    n = moving.shape[0]
    dt, duration, mass_full, tank = params[0], params[1], params[2], params[3]
    decay, spread = params[4], params[5]
    bump_p, bump_u, bump_w = params[9], params[10], params[11]
    sloped = params[12] != 0.0
    for i in range(n):
        if not moving[i]:
            continue
        used = (old_steps[i] * dt + dt) / duration
        used = 0.0 if used < 0.0 else (1.0 if used > 1.0 else used)
        mass = mass_full - tank * used
        t1 = base_theta[i, 0] * (scale_intercept[0] + scale_slope[0] * mass)
        t2 = base_theta[i, 1] * (scale_intercept[1] + scale_slope[1] * mass)
        t3 = base_theta[i, 2] * (scale_intercept[2] + scale_slope[2] * mass)
        t4 = base_theta[i, 3] * (scale_intercept[3] + scale_slope[3] * mass)
        t5 = base_theta[i, 4] * (scale_intercept[4] + scale_slope[4] * mass)
        t6 = base_theta[i, 5] * (scale_intercept[5] + scale_slope[5] * mass)
        drift_u = decay * drift[i, 0] + spread * noise[i, 0] * params[6]
        drift_w = decay * drift[i, 1] + spread * noise[i, 1] * params[7]
        slip = decay * drift[i, 2] + spread * noise[i, 2] * params[8]
        drift[i, 0], drift[i, 1], drift[i, 2] = drift_u, drift_w, slip
        c, s = heading[0, i], heading[1, i]
        d_x = base_delta[i, 0] + -s * slip
        d_y = base_delta[i, 1] + c * slip
        if sloped:
            d_x += params[13]
            d_y += params[14]
        bumped = noise[i, 4] < bump_p
        d_u = base_delta[i, 3] + (drift_u + (bump_u * noise[i, 3] if bumped else 0.0))
        d_w = base_delta[i, 4] + (drift_w + (bump_w * noise[i, 3] if bumped else 0.0))
        columns[0, i], columns[1, i], columns[2, i] = t1, t2, t3
        columns[3, i], columns[4, i], columns[5, i] = t4, t5, t6
        columns[8, i], columns[9, i], columns[10, i] = d_x, d_y, base_delta[i, 2]
        columns[11, i], columns[12, i] = d_u, d_w
        k_uw, k_uu, k_wu, k_ww, i1, i2, count, step = plant_coefficients(t1, t2, t3, t4, t5,
                                                                         t6, dt)
        coef[0, i], coef[1, i], coef[2, i], coef[3, i] = k_uw, k_uu, k_wu, k_ww
        coef[4, i], coef[5, i] = i1, i2
        coef[6, i], coef[7, i] = columns[6, i], columns[7, i]  # the acceleration limits
        coef[8, i], coef[9, i], coef[10, i], coef[11, i] = d_x, d_y, d_u, d_w
        substeps[i] = int(count)
        h[i] = step


@cached_njit(_nrt=False)
def robots_step(state, heading, command, limit, coef, a, h, substeps, moving, row_of, table,
                neg_error_scale, effort_u, effort_w, worst_reward, safe, body, out_state,
                out_command, core_obs, reference, error,
                rewards):  # pragma: no cover (compiled)
    """Step 2 of :func:`step_task`:
    :func:`rowbot_env.simulation.compiled_batch.step_robots`."""
    step_robots(state, heading, command, limit, coef, a, h, substeps, moving, row_of, table,
                neg_error_scale, effort_u, effort_w, worst_reward, safe, body, out_state,
                out_command, core_obs, reference, error, rewards)


@cached_njit(_nrt=False)
def finish_step(moving, new_steps, error, out_state, rewards, step_treated, step_damage,
                outside, episode_steps, constants, total, counts, events, info_rows,
                spray_tally, out_reward, out_terminated, out_truncated, out_success,
                task_info):  # pragma: no cover (compiled)
    """Step 4 of :func:`step_task`: reward, ends and ``task_info`` of every robot."""
    n = moving.shape[0]
    weed_weight, damage_weight = constants[8], constants[9]
    max_error, duration, step_s = constants[10], constants[11], constants[12]
    for i in range(n):
        if moving[i]:
            time = new_steps[i] * step_s
            tracking_end = not (error[i] <= max_error) or out_state[7, i] > 0.0
            route_end = time >= duration
            out_reward[i] = rewards[i] + (weed_weight * step_treated[i]
                                          - damage_weight * step_damage[i])
            out_terminated[i] = tracking_end or route_end or outside[i]
            out_truncated[i] = new_steps[i] >= episode_steps
            out_success[i] = route_end and not outside[i] and not tracking_end
        else:
            out_reward[i] = 0.0
            out_terminated[i] = False
            out_truncated[i] = False
            out_success[i] = False
        fill_task_info(i, total, counts, events, info_rows, task_info)
        fill_spray_info(i, spray_tally, task_info, SPRAY_INFO_ROW)


# ------------------------------------------------------------ packed arguments
STEP_ARGUMENTS = tuple(inspect.signature(step_task.py_func).parameters)
"""The parameters of :func:`step_task`, in order."""
PER_STEP_ARGUMENTS = STEP_ARGUMENTS[:STEP_ARGUMENTS.index("task_info") + 1]
"""Those that change at every step: the step's inputs and its fresh outputs."""
PERSISTENT_ARGUMENTS = STEP_ARGUMENTS[len(PER_STEP_ARGUMENTS):]
"""The others (the robots' persistent state, the task's constants): the fields of one
:class:`StepPersistent`, passed as one argument of :func:`step_packed`."""


@structref.register
class StepPersistentType(types.StructRef):
    """The Numba type of :class:`StepPersistent` (one per set of field types)."""

    def preprocess_fields(self, fields: Any) -> tuple[tuple[str, Any], ...]:
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class StepPersistent(structref.StructRefProxy):
    """The arguments :data:`PERSISTENT_ARGUMENTS` of :func:`step_task` held by one
    object, built by ``StepPersistent(*values)`` in that order. Why: a call of a
    compiled function from Python pays for every argument it is given (its type is read
    and it is unboxed); the 40 persistent ones, the typed list of generators among them,
    cost about 10 us of a one-robot step, as much as CartPole's whole step. This object
    is one argument; the arrays in it are the callers' (shared, not copied), so it
    stays valid until one of them is replaced (e.g. the weeds' arrays widened). Building
    it costs about a millisecond: build it once and keep it."""


structref.define_proxy(StepPersistent, StepPersistentType, list(PERSISTENT_ARGUMENTS))


@register_jitable(inline="always")
def fill_info_columns(out_state: np.ndarray, reference: np.ndarray, out_command: np.ndarray,
                      plant: np.ndarray, info_columns: np.ndarray) -> None:  # pragma: no cover
    """The core's info numbers of every robot after a step into ``info_columns`` ``(26,
    N)``: state (5), reference (6), command (2), plant (13)
    (:meth:`rowbot_env.simulation.core.BatchCore.info_columns`'s rows)."""
    for i in range(info_columns.shape[1]):
        for k in range(5):
            info_columns[k, i] = out_state[k, i]
        for k in range(6):
            info_columns[5 + k, i] = reference[k, i]
        for k in range(2):
            info_columns[11 + k, i] = out_command[k, i]
        for k in range(13):
            info_columns[13 + k, i] = plant[k, i]


ENDS = ("out_terminated", "out_truncated", "out_success")
"""The per-step outputs :func:`step_packed` takes as the rows of one ``ends`` ``(3, N)``."""
_PACKED_SOURCE = """
def step_packed({parameters}, persistent, info_columns):
    out_terminated, out_truncated, out_success = ends[0], ends[1], ends[2]
    step_task({per_step}, {persistent})
    if info_columns.shape[0] != 0:
        fill_info_columns(out_state, reference, out_command, persistent.columns,
                          info_columns)
"""


def _packed_step() -> Any:
    """:func:`step_packed`, written from :func:`step_task`'s parameters (so an argument
    added to it is carried without a second list of names)."""
    parameters = [name for name in PER_STEP_ARGUMENTS if name not in ENDS[1:]]
    parameters[parameters.index(ENDS[0])] = "ends"
    source = _PACKED_SOURCE.format(
        parameters=", ".join(parameters), per_step=", ".join(PER_STEP_ARGUMENTS),
        persistent=", ".join(f"persistent.{name}" for name in PERSISTENT_ARGUMENTS))
    namespace = {"step_task": step_task, "fill_info_columns": fill_info_columns,
                 "__name__": __name__}  # its __module__: where numba_cache keeps it
    exec(compile(source, f"<step_packed of {__name__}>", "exec"), namespace)
    function = namespace["step_packed"]
    function.__doc__ = (
        ":func:`step_task` with its per-step arguments (:data:`PER_STEP_ARGUMENTS`, the "
        "three of :data:`ENDS` as the rows of one ``ends``) and the others in one "
        ":class:`StepPersistent` (the numbers of a direct call); then, "
        "if ``info_columns`` has rows (``(26, N)``; ``(0, N)``: none), the core's info "
        "numbers of every robot (:func:`fill_info_columns`).")
    return cached_njit()(function)  # exec'd: cached next to this module (numba_cache)


step_packed = _packed_step()


# ----------------------------------------------------------------------- weeds
@register_jitable
def stable_order(values: np.ndarray, start: int, count: int, keys: np.ndarray,
                 order: np.ndarray) -> None:  # pragma: no cover (compiled)
    """The stable ascending order of ``values[start:start + count]`` (no NaN) into
    ``order[:count]`` (indices from 0; equal values keep their order): the permutation
    of ``np.argsort(..., kind="mergesort")``, as every stable sort gives the same one
    (``keys[:count]`` ends as the sorted values).

    A bucket sort, then insertion: each value goes, in draw order, to one of ``count``
    buckets of equal width between the smallest and the largest value (so equal values
    share a bucket and keep their order, and a bucket holds no value above a later
    bucket's: ``(v - low) * scale`` never decreases as ``v`` grows), then an insertion
    pass orders each bucket's few values. Why: the weeds' along-row positions are
    uniform, so a bucket holds about one; an insertion sort of the whole row (the default
    field's 50 weeds, about 625 moves) took about 1.5 us, most of a reset's sort, and
    this takes about 0.5 us (``docs/throughput.md``). Any order of values gives the
    stable permutation, only slower when they bunch."""
    if count <= 1:
        if count == 1:
            keys[0], order[0] = values[start], 0
        return
    low = high = values[start]
    for q in range(1, count):
        v = values[start + q]
        low, high = min(low, v), max(high, v)
    scale = (count - 1) / (high - low) if high > low else 0.0
    bucket = np.empty(count, dtype=np.int64)  # each value's bucket
    fill = np.zeros(count + 1, dtype=np.int64)  # the buckets' sizes, then their starts
    for q in range(count):
        b = min(int((values[start + q] - low) * scale), count - 1)
        bucket[q] = b
        fill[b + 1] += 1
    for b in range(count):
        fill[b + 1] += fill[b]
    for q in range(count):  # in draw order: stable within a bucket
        b = bucket[q]
        keys[fill[b]], order[fill[b]] = values[start + q], q
        fill[b] += 1
    for q in range(1, count):  # insertion: moves only within a bucket
        key, index = keys[q], order[q]
        j = q - 1
        while j >= 0 and keys[j] > key:
            keys[j + 1] = keys[j]
            order[j + 1] = order[j]
            j -= 1
        keys[j + 1] = key
        order[j + 1] = index


@cached_njit()
def draw_weed_counts(rngs: Any, index: np.ndarray, mean: float,
                     counts: np.ndarray) -> None:  # pragma: no cover (compiled)
    """The first draws of robots ``index`` starting an episode: their weeds' Poisson
    count per row (mean ``mean``) into ``counts[j]`` ``(k, n_rows)``, from
    ``rngs[index[j]]`` (the numbers of NumPy's ``rng.poisson(mean, n_rows)``)."""
    for j in range(index.shape[0]):
        rng = rngs[index[j]]
        for r in range(counts.shape[1]):
            counts[j, r] = rng.poisson(mean)


@cached_njit()
def reset_robots(rngs, index, counts, starts, columns, length, half_band, geo, offsets,
                 weeds_xy, weeds_row, weeds_along, valid, passed, treated, row_start,
                 max_lateral, tally, total, gnss, gnss_std, base_theta, base_delta, drift,
                 prev_pose, damage_prev, damage_inside, events, a, half_track,
                 crop_half_width):  # pragma: no cover (compiled)
    """Start robots ``index`` (their start states ``starts`` ``(k, 5)``, their weeds'
    counts per row ``counts`` ``(k, n_rows)`` from :func:`draw_weed_counts`, their
    episode's plant in ``columns``): from each robot's generator, after the counts, the
    weeds' along-row positions (uniform over the row) and lateral offsets (uniform
    across the band of half-width ``half_band``), then the stationary GNSS error (three
    normals times ``gnss_std``), the draws of NumPy's ``scatter_weeds`` and
    ``standard_normal(3)``. Each robot's weeds are stored sorted by row and, within a
    row, by along-row position (a stable sort: equal positions keep the draw order),
    with their world positions, each row's first weed and largest |lateral|; nothing
    passed, treated or damaged; the drift at rest; the episode's theta and delta the
    plant's; the crop-damage state at the start (:func:`damage_step` without counting).
    The padded weed arrays must hold the robots' weeds."""
    n_rows = counts.shape[1]
    most = 0
    for j in range(index.shape[0]):
        for r in range(n_rows):
            most = max(most, counts[j, r])
    keys = np.empty(most)  # the sort's buffers (stable_order)
    order = np.empty(most, dtype=np.int64)
    for j in range(index.shape[0]):
        i = index[j]
        rng = rngs[i]
        m = 0
        for r in range(n_rows):
            m += counts[j, r]
        along = np.empty(m)
        lateral = np.empty(m)
        for k in range(m):
            along[k] = rng.uniform(0.0, length)
        for k in range(m):
            lateral[k] = rng.uniform(-half_band, half_band)
        for k in range(3):
            gnss[i, k] = rng.standard_normal() * gnss_std[k]
        weeds_xy[i] = 0.0
        weeds_row[i] = -1
        weeds_along[i] = np.inf
        valid[i] = False
        passed[i] = False
        treated[i] = False
        first = 0
        for r in range(n_rows):
            c = counts[j, r]
            stable_order(along, first, c, keys, order)
            largest = 0.0
            for q in range(c):
                src = first + order[q]
                s_along, s_lateral = along[src], lateral[src]
                offset = offsets[r] + s_lateral
                dst = first + q
                weeds_xy[i, dst, 0], weeds_xy[i, dst, 1] = to_world(s_along, offset, geo)
                weeds_row[i, dst] = r
                weeds_along[i, dst] = s_along
                valid[i, dst] = True
                largest = max(largest, abs(s_lateral))
            row_start[i, r] = first
            max_lateral[i, r] = largest
            first += c
        row_start[i, n_rows] = first
        for k in range(tally.shape[1]):
            tally[i, k] = 0
        total[i] = m
        for k in range(6):
            base_theta[i, k] = columns[k, i]
        for k in range(5):
            base_delta[i, k] = columns[8 + k, i]
        for k in range(3):
            drift[i, k] = 0.0
            prev_pose[i, k] = starts[j, k]
        events[i] = 0
        psi = starts[j, 2]
        damage_step(starts[j, 0], starts[j, 1], math.cos(psi), math.sin(psi), a, half_track,
                    crop_half_width, geo, offsets, length, damage_prev[i], damage_inside[i],
                    False)


@cached_njit()
def reset_outputs(index, state, command, diverged, gnss, table, steps, safe, geo, offsets,
                  edges, length, dt, mass_params, obs, info_rows, total, counts, events,
                  task_info, success, body):  # pragma: no cover (compiled)
    """After :func:`reset_robots` outside a step: the observation, the info rows and the
    ``task_info`` column of robots ``index`` (:func:`observe`, :func:`fill_task_info`),
    ``is_success`` False; ``body``: the observation's frame (the -v1 ids)."""
    observe(index, state, command, diverged, gnss, table, steps, safe, geo, offsets, edges,
            length, dt, mass_params, True, obs, info_rows, body)
    for j in range(index.shape[0]):
        i = index[j]
        fill_task_info(i, total, counts, events, info_rows, task_info)
        success[i] = False


@cached_njit()
def draw_starts(rngs: Any, index: np.ndarray, mean: np.ndarray, std: np.ndarray,
                starts: np.ndarray) -> None:  # pragma: no cover (compiled)
    """The starts ``starts[j]`` ``(k, 5)`` of robots ``index[j]``: ``mean + std * z`` for
    ``(x, y, psi)``, ``z`` three normals from ``rngs[index[j]]`` (the numbers of NumPy's
    ``standard_normal(3)``), at rest
    (:meth:`rowbot_env.simulation.core.TrackingCore.initial_states` in one call, not a
    Python loop over the robots)."""
    for j in range(index.shape[0]):
        rng = rngs[index[j]]
        for k in range(3):
            starts[j, k] = mean[k] + std[k] * rng.standard_normal()
        starts[j, 3] = 0.0
        starts[j, 4] = 0.0


def pack_weeds(row: np.ndarray, along: np.ndarray, lateral: np.ndarray, xy: np.ndarray,
               n_rows: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                     np.ndarray, np.ndarray]:
    """One robot's weeds sorted by row, then along the row: ``(order, row, along, xy,
    row_start (n_rows + 1,), max_lateral (n_rows,))``, ``row_start[r]:row_start[r + 1]``
    the weeds of row r, ``max_lateral[r]`` their largest |lateral| [m]."""
    order = np.lexsort((along, row))
    row, along, lateral, xy = row[order], along[order], lateral[order], xy[order]
    row_start = np.searchsorted(row, np.arange(n_rows + 1), side="left")
    max_lateral = np.zeros(n_rows)
    if len(row):
        np.maximum.at(max_lateral, row, np.abs(lateral))
    return order, row, along, xy, row_start, max_lateral
