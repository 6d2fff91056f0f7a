"""Eq. 1 and the environment's discrete RK4 step as CasADi SX expressions.

The parameters are symbols, not numbers baked into the graph: theta1..theta6 (eq. 1),
``a`` (the distance from the axle to h, Fig. 2), the acceleration limits
``(u_dot_max, omega_dot_max)`` of the motor controller (``inf`` for none) and delta of
eq. 3 (``(delta_x, delta_y, delta_u, delta_omega)``; delta_psi is 0 by eq. 3). One
graph serves every robot and every preset.

:func:`step_function` is the very arithmetic of
:func:`rowbot_env.simulation.dynamics.rk4`, written again on symbols: eq. 1 divided through
by theta1 and theta2 (:func:`rowbot_env.simulation.dynamics.plant_coefficients`),
``n`` classical RK4 sub-steps of ``dt / n`` under the held command, the heading carried
as the unit vector ``(cos psi, sin psi)`` inside the stages, and the saturation of the
accelerations as ``fmin(fmax(., -limit), limit)``. The number of sub-steps is structural
(a graph has a fixed length): the environment takes
``n = rowbot_env.simulation.dynamics.substeps_for(theta, dt)`` (1 for the paper's robot at
dt = 0.05 s); :func:`for_env` reads it, and the parameter values, from an environment.

State ``[x, y, psi, u, omega]``, command ``[u_ref, omega_ref]`` (as everywhere in the
project). CasADi is imported when a function here is first called::

    from rowbot_env.symbolic.casadi_model import step_function
    F = step_function(dt=0.05, substeps=1)
    x_next = F(x, nu, theta, a, accel_limit, delta)   # numbers or symbols
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

INPUTS: tuple[str, ...] = ("x", "nu", "theta", "a", "accel_limit", "delta")
"""Names and order of the inputs of :func:`dynamics_function` and :func:`step_function`:
state (5), command (2), theta (6), a (1), accel_limit (2), delta (4)."""


def casadi_module() -> Any:
    """The ``casadi`` module, or ``ImportError`` saying how to install it."""
    try:
        import casadi
    except ImportError as err:  # pragma: no cover (the test environment has it)
        raise ImportError("the symbolic model needs CasADi: pip install 'rowbot-env[mpc]' "
                          "(or pip install casadi)") from err
    return casadi


@dataclass(frozen=True)
class Symbols:
    """The SX symbols of :data:`INPUTS` (``x`` (5), ``nu`` (2), ``theta`` (6), ``a`` (1),
    ``accel_limit`` (2), ``delta`` (4))."""

    x: Any
    nu: Any
    theta: Any
    a: Any
    accel_limit: Any
    delta: Any

    @classmethod
    def create(cls) -> Symbols:
        ca = casadi_module()
        return cls(*(ca.SX.sym(name, size) for name, size in
                     zip(INPUTS, (5, 2, 6, 1, 2, 4))))

    def inputs(self) -> list[Any]:
        return [self.x, self.nu, self.theta, self.a, self.accel_limit, self.delta]


def _coefficients(s: Symbols) -> tuple[Any, ...]:
    """``(k_uw, k_uu, k_wu, k_ww, b_u, b_w)``: eq. 1 divided through by theta1 and theta2,
    the command terms ``b_u = u_ref/theta1 + delta_u``, ``b_w = omega_ref/theta2 +
    delta_omega`` (as :func:`rowbot_env.simulation.dynamics.plant_coefficients` and
    :func:`rowbot_env.simulation.dynamics.rk4`)."""
    t1, t2, t3, t4, t5, t6 = (s.theta[i] for i in range(6))
    b_u = s.nu[0] * (1.0 / t1) + s.delta[2]
    b_w = s.nu[1] * (1.0 / t2) + s.delta[3]
    return t3 / t1, t4 / t1, -t5 / t2, t6 / t2, b_u, b_w


def _rates(ca: Any, c: Any, sn: Any, u: Any, w: Any, k: tuple[Any, ...],
           s: Symbols) -> tuple[Any, Any, Any, Any]:
    """Eq. 1 at heading ``(c, sn)``: ``(x_dot, y_dot, u_dot, omega_dot)``, the
    accelerations saturated (:func:`rowbot_env.simulation.dynamics.rates`)."""
    k_uw, k_uu, k_wu, k_ww, b_u, b_w = k
    a_w = s.a * w
    u_max, w_max = s.accel_limit[0], s.accel_limit[1]
    x_dot = u * c - a_w * sn + s.delta[0]
    y_dot = u * sn + a_w * c + s.delta[1]
    u_dot = ca.fmin(ca.fmax(k_uw * w * w - k_uu * u + b_u, -u_max), u_max)
    w_dot = ca.fmin(ca.fmax(w * (k_wu * u - k_ww) + b_w, -w_max), w_max)
    return x_dot, y_dot, u_dot, w_dot


def dynamics_function(name: str = "eq1") -> Any:
    """Eq. 1 (with delta of eq. 3 and the acceleration saturation) as a CasADi
    ``Function(x, nu, theta, a, accel_limit, delta) -> x_dot`` (5 rows: x_dot, y_dot,
    psi_dot, u_dot, omega_dot) on SX."""
    ca = casadi_module()
    s = Symbols.create()
    psi, u, w = s.x[2], s.x[3], s.x[4]
    x_dot, y_dot, u_dot, w_dot = _rates(ca, ca.cos(psi), ca.sin(psi), u, w,
                                        _coefficients(s), s)
    return ca.Function(name, s.inputs(), [ca.vertcat(x_dot, y_dot, w, u_dot, w_dot)],
                       list(INPUTS), ["x_dot"])


def step_expression(s: Symbols, dt: float, substeps: int) -> Any:
    """The state after one control period ``dt`` of ``substeps`` RK4 sub-steps from
    ``s.x`` under ``s.nu`` (SX, 5 rows), the arithmetic of
    :func:`rowbot_env.simulation.dynamics.rk4` in its order."""
    ca = casadi_module()
    n = int(substeps)
    if n < 1 or not math.isfinite(dt) or dt <= 0.0:
        raise ValueError(f"need dt > 0 and substeps >= 1, got dt={dt!r}, substeps={substeps!r}")
    k = _coefficients(s)
    x, y, psi, u, w = (s.x[i] for i in range(5))
    h = dt / n
    hh, h6, h3 = 0.5 * h, h / 6.0, h / 3.0
    for _ in range(n):
        c1, s1 = ca.cos(psi), ca.sin(psi)
        vx1, vy1, du1, dw1 = _rates(ca, c1, s1, u, w, k, s)
        turn = hh * w
        w2 = w + hh * dw1
        c2, s2 = c1 - s1 * turn, s1 + c1 * turn
        vx2, vy2, du2, dw2 = _rates(ca, c2, s2, u + hh * du1, w2, k, s)
        turn = hh * w2
        w3 = w + hh * dw2
        c3, s3 = c1 - s2 * turn, s1 + c2 * turn
        vx3, vy3, du3, dw3 = _rates(ca, c3, s3, u + hh * du2, w3, k, s)
        turn = h * w3
        w4 = w + h * dw3
        c4, s4 = c1 - s3 * turn, s1 + c3 * turn
        vx4, vy4, du4, dw4 = _rates(ca, c4, s4, u + h * du3, w4, k, s)
        x = x + (h6 * (vx1 + vx4) + h3 * (vx2 + vx3))
        y = y + (h6 * (vy1 + vy4) + h3 * (vy2 + vy3))
        psi = psi + (h6 * (w + w4) + h3 * (w2 + w3))
        u = u + (h6 * (du1 + du4) + h3 * (du2 + du3))
        w = w + (h6 * (dw1 + dw4) + h3 * (dw2 + dw3))
    return ca.vertcat(x, y, psi, u, w)


def step_function(dt: float, substeps: int = 1, name: str = "rk4_step") -> Any:
    """The environment's discrete step as a CasADi ``Function(x, nu, theta, a,
    accel_limit, delta) -> x_next`` on SX (see the module docstring)."""
    ca = casadi_module()
    s = Symbols.create()
    return ca.Function(name, s.inputs(), [step_expression(s, dt, substeps)], list(INPUTS),
                       ["x_next"])


def for_env(env: Any) -> tuple[Any, dict[str, Any]]:
    """``(step, parameters)`` of a figure-eight or row-crop environment (possibly
    wrapped): :func:`step_function` with the env's ``dt`` and sub-step count, and the
    values of its nominal robot for the inputs after ``x`` and ``nu`` (``theta``, ``a``,
    ``accel_limit`` (inf for none), ``delta``), e.g. ``step(x=x, nu=nu, **parameters)``.
    The robot is the configuration's (not a per-episode randomised plant)."""
    import numpy as np

    from rowbot_env.simulation.dynamics import substeps_for

    task = env.unwrapped.task
    model, dt = task.model, task.dt
    limit = model.accel_limit or (math.inf, math.inf)
    delta = model.disturbance or (0.0,) * 5
    n = int(substeps_for(np.array([model.theta]), dt)[0])
    parameters = {"theta": list(model.theta), "a": model.a, "accel_limit": list(limit),
                  "delta": [delta[0], delta[1], delta[3], delta[4]]}
    return step_function(dt, n), parameters
