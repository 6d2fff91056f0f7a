"""The compiled batch loops: one ``numba.njit`` loop over the robots per purpose.

The formulas are the plain scalar Python functions of
:mod:`rowbot_env.simulation.dynamics` (eq. 1, RK4, the plant's coefficients, the
divergence test and clamp) and :mod:`rowbot_env.simulation.tracking_outputs` (the
observation and the reward), the ones the single environment calls on floats. They are
registered here with :func:`numba.extending.register_jitable`, which returns each
function unchanged and lets the loops below inline it: one source, on floats in Python
and compiled for a batch, with no copy of a formula and no back-end switch.

This module imports Numba (about 0.3 s) and its loops compile on first call (in memory,
nothing written to disk, about a second for all of them): it is imported on first use by
the batched core (:mod:`rowbot_env.simulation.core`), :class:`Plant
<rowbot_env.simulation.dynamics.Plant>` and the row-crop kernels, so ``import
rowbot_env`` and the single environment stay free of it. The registration happens once,
here, when the module is first imported.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable

from rowbot_env.simulation.dynamics import (
    PASSED_ROWS,
    SCALAR_FORMULAS,
    bounded,
    clip,
    healthy,
    plant_coefficients,
    rates,
    rk4,
)
from rowbot_env.simulation.numba_cache import njit as cached_njit
from rowbot_env.simulation.tracking_outputs import OUTPUT_FORMULAS, reward, tracking_outputs

for _formula in SCALAR_FORMULAS:
    register_jitable(_formula)
for _output in OUTPUT_FORMULAS:  # they take arrays: inlined, no call per robot
    register_jitable(inline="always")(_output)

_jit = cached_njit(fastmath=False, error_model="numpy")  # keyed by all sources (numba_cache)

@_jit
def integrate(state, heading, command, coef, a, h, n, out):  # pragma: no cover (compiled)
    """:func:`rk4` of every robot i from ``state[:, i]`` (heading ``heading[:, i]``) under
    ``command[:, i]`` with its coefficients ``coef[:, i]``, sub-step ``h[i]`` and count
    ``n[i]``; ``out`` ``(STEP_ROWS, N)`` gets the new state, its cos psi, sin psi and 1.0
    where it is not :func:`healthy`."""
    for i in range(state.shape[1]):
        x, y, psi, u, w = rk4(
            state[0, i], state[1, i], state[2, i], state[3, i], state[4, i],
            heading[0, i], heading[1, i], command[0, i], command[1, i],
            coef[0, i], coef[1, i], coef[2, i], coef[3, i], coef[4, i], coef[5, i],
            coef[6, i], coef[7, i], coef[8, i], coef[9, i], coef[10, i], coef[11, i],
            a, h[i], n[i])
        out[0, i], out[1, i], out[2, i], out[3, i], out[4, i] = x, y, psi, u, w
        out[5, i] = math.cos(psi)
        out[6, i] = math.sin(psi)
        out[7, i] = 0.0 if healthy(x, y, psi, u, w) else 1.0


@_jit
def derivatives(state, command, coef, a, out):  # pragma: no cover (compiled)
    """:func:`rates` (eq. 1 with delta of eq. 3 and the saturation) of robot i at
    ``state[:, i]`` under ``command[:, i]`` with the coefficients ``coef[:, 0]``: ``out[:,
    i]`` = ``(x_dot, y_dot, psi_dot, u_dot, omega_dot)``."""
    for i in range(state.shape[1]):
        psi, u, w = state[2, i], state[3, i], state[4, i]
        x_dot, y_dot, u_dot, w_dot = rates(
            math.cos(psi), math.sin(psi), u, w, command[0, i] * coef[4, 0] + coef[10, 0],
            command[1, i] * coef[5, 0] + coef[11, 0], coef[0, 0], coef[1, 0], coef[2, 0],
            coef[3, 0], a, coef[6, 0], coef[7, 0], coef[8, 0], coef[9, 0])
        out[0, i], out[1, i], out[2, i], out[3, i], out[4, i] = x_dot, y_dot, w, u_dot, w_dot


@register_jitable
def step_robots(state, heading, command, limit, coef, a, h, n, moving, steps, table,
                neg_error_scale, effort_u, effort_w, worst_reward, safe, body, out_state,
                out_command, obs, reference, error, rewards):  # pragma: no cover (compiled)
    """Every robot's step and its outputs (see :func:`step_outputs`), written once for
    every compiled loop that steps robots (the core's, the row crop's).

    The loop over the robots is in here, not in the callers: a call per robot with these
    sixteen arrays is not inlined and costs an NRT incref and decref of each array per
    robot, more than the step itself (about 300 us against 150 us for 1024 robots)."""
    for i in range(state.shape[1]):
        x, y, psi, u, w = state[0, i], state[1, i], state[2, i], state[3, i], state[4, i]
        cu, cw = 0.0, 0.0
        if moving[i]:
            cu = clip(command[0, i], -limit[0], limit[0])
            cw = clip(command[1, i], -limit[1], limit[1])
            x, y, psi, u, w = rk4(
                x, y, psi, u, w, heading[0, i], heading[1, i], cu, cw,
                coef[0, i], coef[1, i], coef[2, i], coef[3, i], coef[4, i], coef[5, i],
                coef[6, i], coef[7, i], coef[8, i], coef[9, i], coef[10, i],
                coef[11, i], a, h[i], n[i])
        out_command[0, i], out_command[1, i] = cu, cw
        out_state[0, i], out_state[1, i], out_state[2, i] = x, y, psi
        out_state[3, i], out_state[4, i] = u, w
        ok = healthy(x, y, psi, u, w)
        if not ok:
            x, y, psi = bounded(x, safe), bounded(y, safe), bounded(psi, safe)
            u, w = bounded(u, safe), bounded(w, safe)
        c = math.cos(psi)
        s = math.sin(psi)
        out_state[5, i] = c
        out_state[6, i] = s
        out_state[7, i] = 0.0 if ok else 1.0
        row = table[steps[i]]
        for k in range(6):
            reference[k, i] = row[k]
        e, exponent = tracking_outputs(x, y, c, s, u, w, cu, cw, row, obs[i], neg_error_scale,
                                       body)
        error[i] = e
        rewards[i] = reward(exponent, cu, cw, effort_u, effort_w) if ok else worst_reward


@register_jitable
def robot_coefficients(columns, coefficients, substeps, substep_s, r,
                       dt):  # pragma: no cover (compiled)
    """Robot ``r``'s coefficient rows, sub-step count and length from its plant column
    ``columns[:, r]`` (:func:`plant_coefficients`)."""
    k_uw, k_uu, k_wu, k_ww, i1, i2, count, step = plant_coefficients(
        columns[0, r], columns[1, r], columns[2, r], columns[3, r], columns[4, r],
        columns[5, r], dt)
    coefficients[0, r], coefficients[1, r], coefficients[2, r] = k_uw, k_uu, k_wu
    coefficients[3, r], coefficients[4, r], coefficients[5, r] = k_ww, i1, i2
    for k in range(6):
        coefficients[6 + k, r] = columns[PASSED_ROWS[k], r]
    substeps[r] = int(count)
    substep_s[r] = step


@_jit
def step_outputs(state, heading, command, limit, coef, a, h, n, moving, steps, table,
                 neg_error_scale, effort_u, effort_w, worst_reward, safe, body, out_state,
                 out_command, obs, reference, error, rewards):  # pragma: no cover (compiled)
    """The batched step and its outputs, one robot at a time while its numbers are in
    registers: the only batched path of :class:`rowbot_env.simulation.core.TrackingCore`.

    Robot i with ``moving[i]``: its command ``command[:, i]`` is clipped to ``[-limit,
    limit]`` (:func:`clip`) and it is integrated (:func:`rk4`) from ``state[:, i]``
    (heading ``heading[:, i]``). Otherwise (a robot reset at this step) it stays at
    ``state[:, i]`` with a zero command. ``out_state`` gets the :data:`STEP_ROWS
    <rowbot_env.simulation.dynamics.STEP_ROWS>` rows, ``out_command`` the applied command.
    Its outputs read row ``steps[i]`` of ``table`` ``(L, 6 + 2K)``: ``obs[i]`` (float32,
    :func:`tracking_outputs`), ``reference[:, i]`` (the 6 reference values), ``error[i]``
    and ``rewards[i]`` (:func:`reward`, ``worst_reward`` for a diverged robot, whose
    outputs are those of its state :func:`bounded` by ``safe``). ``body``: the
    observation's frame (:func:`tracking_outputs`)."""
    step_robots(state, heading, command, limit, coef, a, h, n, moving, steps, table,
                neg_error_scale, effort_u, effort_w, worst_reward, safe, body, out_state,
                out_command, obs, reference, error, rewards)


@_jit
def write_plant(columns, coefficients, substeps, substep_s, rows, block,
                dt):  # pragma: no cover (compiled)
    """:meth:`rowbot_env.simulation.dynamics.Plant.write` of the robots ``rows`` from
    ``block`` ``(13, len(rows))`` (:func:`robot_coefficients` per robot)."""
    for j in range(rows.shape[0]):
        r = rows[j]
        for k in range(13):
            columns[k, r] = block[k, j]
        robot_coefficients(columns, coefficients, substeps, substep_s, r, dt)
