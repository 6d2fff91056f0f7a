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

import math

import numba
import numpy as np
from numba.extending import register_jitable

# Importing the compiled batch loops registers the core's scalar formulas (rk4,
# tracking_outputs and the rest) with register_jitable, once, in one place.
from rowbot_env.simulation.compiled_batch import robot_coefficients, step_robots
from rowbot_env.simulation.dynamics import bounded
from rowbot_env.simulation.tracking_outputs import tracking_outputs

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

@numba.njit(cache=False)
def fill_noise(rngs: list, index: np.ndarray, steps: np.ndarray,
               out: np.ndarray) -> None:  # pragma: no cover
    """For each robot ``index[j]``, draw ``steps[j]`` steps of :data:`NOISE_WIDTH`
    numbers from its generator ``rngs[index[j]]`` (a ``numba.typed.List``) into
    ``out[index[j], :steps[j]]`` (``out`` ``(N, block, NOISE_WIDTH)``; ``steps[j]`` may
    exceed the block: the numbers past it are drawn and dropped), in the order a
    step-by-step draw takes them (``standard_normal(4)``, ``random()``,
    ``standard_normal(3)``). Numba's generator methods give NumPy's numbers and advance
    the same bit generator."""
    block = out.shape[1]
    for j in range(index.shape[0]):
        i = index[j]
        rng = rngs[i]
        for t in range(steps[j]):
            row = out[i, t if t < block else block - 1]
            for k in range(4):
                row[k] = rng.standard_normal()
            row[4] = rng.random()
            for k in range(5, 8):
                row[k] = rng.standard_normal()


# --------------------------------------------------------------------- geometry
@register_jitable
def to_field(x: float, y: float, geo: np.ndarray) -> tuple[float, float]:
    """World point to field frame ``(along, lateral)`` [m]."""
    rx = x - geo[0]
    ry = y - geo[1]
    return rx * geo[2] + ry * geo[3], rx * geo[4] + ry * geo[5]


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


@register_jitable
def sweep_row(x0: float, y0: float, c0: float, s0: float, x1: float, y1: float, c1: float,
              s1: float, row: int, geo: np.ndarray, offsets: np.ndarray, xy: np.ndarray,
              along: np.ndarray, start: int, stop: int, max_lateral: float,
              half_width: float, passed: np.ndarray, treated: np.ndarray) -> tuple[int, int]:
    """The nozzle array's line (through h, across the heading ``(c, s)``) moving from
    pose 0 to pose 1 over the weeds ``start:stop`` of ``row`` (sorted by ``along``): a
    weed is passed where its ahead-coordinate changes sign, treated if its lateral
    position at that crossing (linear interpolation) is within ``half_width``. Updates
    the sticky flags; returns the numbers newly passed and newly treated.

    The candidates: a weed ``O + s d + (offset + l) n`` (``|l| <= max_lateral``) is
    ahead of pose k where ``A_k + B_k s + C_k l > 0`` (``B_k = d . f_k``); with both
    ``B_k`` of one sign and at least :data:`ALIGNED_MIN`, the sign can only change for
    ``s`` between the two poses' roots, widened by the lateral spread."""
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
        hi_j = first_at_least(along, lo_j, stop, high + margin)
    new_passed, new_treated = 0, 0
    for j in range(lo_j, hi_j):
        dx0, dy0 = xy[j, 0] - x0, xy[j, 1] - y0
        dx1, dy1 = xy[j, 0] - x1, xy[j, 1] - y1
        ahead0 = dx0 * c0 + dy0 * s0
        ahead1 = dx1 * c1 + dy1 * s1
        if (ahead0 > 0.0) != (ahead1 > 0.0):
            left0 = -dx0 * s0 + dy0 * c0
            left1 = -dx1 * s1 + dy1 * c1
            lateral = left0 + ahead0 / (ahead0 - ahead1) * (left1 - left0)
            if not passed[j]:
                passed[j] = True
                new_passed += 1
            if abs(lateral) <= half_width and not treated[j]:
                treated[j] = True
                new_treated += 1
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


@register_jitable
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
@numba.njit(cache=False)
def account(state: np.ndarray, prev_pose: np.ndarray, geo: np.ndarray, offsets: np.ndarray,
            edges: np.ndarray, length: float, weeds_xy: np.ndarray, weeds_along: np.ndarray,
            row_start: np.ndarray, max_lateral: np.ndarray, passed: np.ndarray,
            treated: np.ndarray, half_width: float, a: float, half_track: float,
            crop_half_width: float, damage_prev: np.ndarray, damage_inside: np.ndarray,
            counts: np.ndarray, step_treated: np.ndarray, step_damage: np.ndarray,
            headland: float, side_margin: float,
            outside: np.ndarray) -> None:  # pragma: no cover
    """Account for the step every robot just made (true states ``(5, N)``): the nozzles
    spray the row h is in at the step's start, else at its end (neither row end is lost
    to a step straddling it), off in the headland; the wheels' crop damage. ``counts``
    ``(N, 3)``: passed, treated, damage events so far (updated); ``step_treated``,
    ``step_damage`` ``(N,)``: this step's; ``prev_pose`` ``(N, 3)`` becomes the pose;
    ``outside`` ``(N,)``: whether h has left the field (beyond ``headland`` of the row
    ends, ``side_margin`` of the outer rows)."""
    for i in range(state.shape[1]):
        x1, y1, psi1 = state[0, i], state[1, i], state[2, i]
        x0, y0, psi0 = prev_pose[i, 0], prev_pose[i, 1], prev_pose[i, 2]
        along0, lat0 = to_field(x0, y0, geo)
        row = row_at(along0, lat0, length, edges)
        if row < 0:
            along1, lat1 = to_field(x1, y1, geo)
            row = row_at(along1, lat1, length, edges)
        c1, s1 = math.cos(psi1), math.sin(psi1)
        new_treated = 0
        if row >= 0:
            new_passed, new_treated = sweep_row(
                x0, y0, math.cos(psi0), math.sin(psi0), x1, y1, c1, s1, row, geo, offsets,
                weeds_xy[i], weeds_along[i], row_start[i, row], row_start[i, row + 1],
                max_lateral[i, row], half_width, passed[i], treated[i])
            counts[i, 0] += new_passed
            counts[i, 1] += new_treated
        events = damage_step(x1, y1, c1, s1, a, half_track, crop_half_width, geo, offsets,
                             length, damage_prev[i], damage_inside[i], True)
        counts[i, 2] += events
        step_treated[i] = new_treated
        step_damage[i] = events
        along1, lat1 = to_field(x1, y1, geo)
        outside[i] = not (along1 >= -headland and along1 <= length + headland
                          and lat1 >= -side_margin and lat1 <= offsets[-1] + side_margin)
        prev_pose[i, 0], prev_pose[i, 1], prev_pose[i, 2] = x1, y1, psi1


@numba.njit(cache=False)
def sweep(h0: np.ndarray, psi0: np.ndarray, h1: np.ndarray, psi1: np.ndarray, row: np.ndarray,
          geo: np.ndarray, offsets: np.ndarray, weeds_xy: np.ndarray, weeds_along: np.ndarray,
          row_start: np.ndarray, max_lateral: np.ndarray, half_width: float,
          passed: np.ndarray, treated: np.ndarray, counts: np.ndarray,
          step_treated: np.ndarray) -> None:  # pragma: no cover
    """:func:`sweep_row` of every robot from pose 0 (``h0`` ``(N, 2)``, ``psi0``) to pose
    1 over the row ``row[i]`` it sprays (-1: spraying off); ``counts`` ``(N, 2)`` passed,
    treated so far (updated), ``step_treated`` this step's."""
    for i in range(h0.shape[0]):
        r = row[i]
        step_treated[i] = 0
        if r < 0 or r >= row_start.shape[1] - 1:
            continue
        new_passed, new_treated = sweep_row(
            h0[i, 0], h0[i, 1], math.cos(psi0[i]), math.sin(psi0[i]), h1[i, 0], h1[i, 1],
            math.cos(psi1[i]), math.sin(psi1[i]), r, geo, offsets, weeds_xy[i],
            weeds_along[i], row_start[i, r], row_start[i, r + 1], max_lateral[i, r],
            half_width, passed[i], treated[i])
        counts[i, 0] += new_passed
        counts[i, 1] += new_treated
        step_treated[i] = new_treated


@numba.njit(cache=False)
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


@numba.njit(cache=False)
def advance_gnss(gnss: np.ndarray, noise: np.ndarray, index: np.ndarray, decay: float,
                 spread: float, std: np.ndarray) -> None:  # pragma: no cover
    """The Gauss-Markov GNSS errors ``(N, 3)`` of robots ``index`` one period on, with
    their noise rows ``(k, NOISE_WIDTH)`` (columns 5-7)."""
    for j in range(index.shape[0]):
        i = index[j]
        for k in range(3):
            gnss[i, k] = decay * gnss[i, k] + spread * (noise[j, 5 + k] * std[k])


@numba.njit(cache=False)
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
    at the robot's time (``mass_params``: full mass, tank, route duration). A diverged
    robot is measured at its state with NaN as 0, clipped to ``[-safe, safe]``.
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


@register_jitable
def next_plant(i: int, noise: np.ndarray, old_steps: np.ndarray, heading: np.ndarray,
               columns: np.ndarray, base_theta: np.ndarray, base_delta: np.ndarray,
               drift: np.ndarray, params: np.ndarray, scale_intercept: np.ndarray,
               scale_slope: np.ndarray) -> None:
    """Robot ``i``'s plant of the period into its column ``columns[:, i]``: theta at the
    mass at the period's end (eq. 2 through the tank), delta of eq. 3 (the episode's own
    plus the drift, the lateral slip, the slope and a bump, from the robot's noise row
    ``noise[i]``; the drift ``(N, 3)`` advances). ``params``: dt, route duration, full
    mass, tank, drift decay, drift spread, the 3 drift standard deviations, bump
    probability, bump u and omega standard deviations, slope flag, downhill slip x, y."""
    dt, duration, mass_full, tank = params[0], params[1], params[2], params[3]
    decay, spread = params[4], params[5]
    bump_p, bump_u, bump_w = params[9], params[10], params[11]
    used = (old_steps[i] * dt + dt) / duration
    used = 0.0 if used < 0.0 else (1.0 if used > 1.0 else used)
    mass = mass_full - tank * used
    for k in range(6):
        columns[k, i] = base_theta[i, k] * (scale_intercept[k] + scale_slope[k] * mass)
    for k in range(3):
        drift[i, k] = decay * drift[i, k] + spread * noise[i, k] * params[6 + k]
    c, s = heading[0, i], heading[1, i]
    slip = drift[i, 2]
    d_x = base_delta[i, 0] + -s * slip
    d_y = base_delta[i, 1] + c * slip
    if params[12] != 0.0:
        d_x += params[13]
        d_y += params[14]
    bumped = noise[i, 4] < bump_p
    columns[8, i] = d_x
    columns[9, i] = d_y
    columns[10, i] = base_delta[i, 2]
    columns[11, i] = base_delta[i, 3] + (drift[i, 0] + (bump_u * noise[i, 3] if bumped
                                                        else 0.0))
    columns[12, i] = base_delta[i, 4] + (drift[i, 1] + (bump_w * noise[i, 3] if bumped
                                                        else 0.0))


@numba.njit(cache=False)
def step(noise, old_steps, base_theta, base_delta, drift, params, scale_intercept,
         scale_slope, columns, substeps, state, heading, command, limit, coef, a, h,
         moving, steps, table, neg_error_scale, effort_u, effort_w, worst_reward, safe,
         body, out_state, out_command, obs, reference, error, rewards):  # pragma: no cover
    """The row crop's period of every robot: for each moving robot, its plant of the
    period (:func:`next_plant`, then its coefficients,
    :func:`rowbot_env.simulation.compiled_batch.robot_coefficients`); then every robot's
    step and tracking outputs as the core's loop computes them
    (:func:`rowbot_env.simulation.compiled_batch.step_robots`: the arguments from
    ``state`` on are that loop's; a robot's step reads only its own plant column)."""
    dt = params[0]
    for i in range(state.shape[1]):
        if moving[i]:
            next_plant(i, noise, old_steps, heading, columns, base_theta, base_delta,
                       drift, params, scale_intercept, scale_slope)
            robot_coefficients(columns, coef, substeps, h, i, dt)
    step_robots(state, heading, command, limit, coef, a, h, substeps, moving, steps, table,
                neg_error_scale, effort_u, effort_w, worst_reward, safe, body, out_state,
                out_command, obs, reference, error, rewards)


# ----------------------------------------------------------------------- weeds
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
