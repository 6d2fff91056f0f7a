"""Nonlinear MPC on the known model (eq. 1 with the true theta), and the adaptive NMPC
fed by the on-line estimator's theta_hat (eqs. 25-34): the limit of what a controller
can do with the model, and the strongest adaptive baseline. Needs CasADi
(``pip install "rowbot-env[mpc]"``).

At each control period, from the measured state ``x_0 = [h, psi, u, omega]`` (``h =
h_d(t) - position_error_world``, psi from ``heading_cos_sin``, ``velocity``), the
controller solves over ``N`` periods of ``dt``. On a body-frame observation (the -v1
ids) psi is the rotation from the observed body-frame reference velocity to the known
trajectory's world-frame one (the acceleration, then the first preview point where the
reference is at rest: :meth:`NMPCController.world_heading`), and h follows from the
position error rotated back: the NMPC predicts the known world trajectory, so it needs
the world pose, which it recovers from its own knowledge of h_d(t)::

    min   sum_k=1..N q |h_k - h_d(t + k dt)|^2 + r sum_k=0..N-1 |W (nu_k - nu_k-1)|^2
    s.t.  x_k+1 = F(x_k, nu_k; theta, a)            (the env's RK4 step, rowbot_env.symbolic)
          |nu_k| <= command_limit                    (the command box)
          |u_dot(x_k, nu_k)| <= s_u u_dot_max, |omega_dot(x_k, nu_k)| <= s_omega omega_dot_max

and applies ``nu_0``; ``nu_-1`` is the command applied over the last period
(``last_command``), ``W = diag(1, 1/3)``. The acceleration limits of the dynamics preset
are constraints on eq. 1's accelerations at the start of each period, where they are
largest under a held command; the prediction model is eq. 1 without the saturation, so
the graph stays smooth. Within a period those accelerations decay with eq. 1's time
constants ``tau_u = theta1/theta4``, ``tau_omega = theta2/theta6``; the scale ``s = x /
(1 - exp(-x))``, ``x = dt / tau`` (:meth:`NMPCController.period_scale`,
``accel_constraint="period"``, the default) makes the bound the one under which the
first-order part of eq. 1 changes the velocity by at most ``limit * dt`` over a period,
what the saturated plant can do. ``s`` is 1.03-1.06 for the paper's robot (``tau`` of
0.44-0.91 s against the 0.05 s period) and 2.1-2.8 for a wheelchair preset's yaw rate
(``tau_omega`` 0.019-0.029 s). ``accel_constraint="start"`` (``s = 1``) is the older choice: on a
wheelchair it allows about ``tau_omega / dt`` of the yaw-rate change the plant can
make, and the NMPC lost 3 of the 30 slow held-out plants that way (docs/comparison.md,
"Why the known-θ NMPC lost held-out plants"). Multiple shooting on SX graphs
(:mod:`rowbot_env.symbolic.casadi_model`), warm started from the previous solution and
its multipliers shifted by one period (:func:`shift_stages`), solved by one of:

* ``solver="gauss_newton"`` (the default): CasADi's SQP method (``sqpmethod``) with the
  Gauss-Newton Hessian, the Hessian of the (quadratic) cost alone, which is constant
  and positive semi-definite, so no convexification and no second derivatives of the
  dynamics; its QPs solved by ``qrqp`` (``qpsol``: also ``"qpoases"``, ``"osqp"``; the
  QPs ``qrqp`` gives up on are feasible, it cycles on them, and ``qp_fallback``
  solves such a period again on another QP solver: off by default, docs/comparison.md,
  "The QP's iteration cap"), at most ``max_iter = 3`` iterations per period to a
  tolerance of 1e-5
  (:data:`DEFAULT_TOLERANCE`; ``max_iter = 1``: real-time iterations),
  each a full step (no line search: ``sqpmethod``'s default of 3 backtracking trials
  left the iterate stuck, a command held while the robot ran away, on a held-out
  wheelchair; the shifted warm start is close, as in real-time iteration schemes);
* ``solver="ipopt"``: IPOPT with the exact Hessian (30 iterations at most);
* ``solver="sqp"``: the SQP method with the exact Hessian, regularised.

The Gauss-Newton SQP reaches IPOPT's solutions (same settled error, whole-run RMS
within 0.1 %) at a quarter of its step time: IPOPT spends most of a step in its own
interior-point machinery on this small problem, not in CasADi's functions (which
``jit=True`` compiles, at 30-40 s of gcc per problem). The measurements are in
docs/comparison.md, section "The limit".

The reference over the horizon comes from the task's trajectory (the figure eight or
the row-crop route), read by :meth:`NMPCController.from_env` from the environment with
the nominal robot's theta and acceleration limits (``rowbot_baselines.make("nmpc",
env)``); the time is the number of periods since the episode start times dt.
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import sys
from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from .base import (
    BaselineController,
    BatchMemory,
    Component,
    ControllerContext,
    Fields,
    positive_gain,
)
from .estimator import ParameterEstimator
from rowbot_env.simulation.dynamics import substeps_for
from rowbot_env.simulation.model import resolve_theta
from rowbot_env.simulation.trajectories import Trajectory

SOLVERS = ("gauss_newton", "ipopt", "sqp")
ACCEL_CONSTRAINTS = ("period", "start")
"""How the acceleration limits bound eq. 1's accelerations at each period's start
(module docstring): scaled to the velocity change a period allows (default) or as
they are."""
DEFAULT_MAX_ITER = {"gauss_newton": 3, "ipopt": 30, "sqp": 3}
"""Iterations per period of each solver unless ``max_iter`` says otherwise."""
DEFAULT_TOLERANCE = {"gauss_newton": 1e-5, "ipopt": 1e-8, "sqp": 1e-8}
"""The solver's tolerance unless ``tolerance`` says otherwise. The Gauss-Newton SQP's
1e-5 bounds the gaps of the shooting nodes (m, rad, m/s) and the dual infeasibility:
at 1e-8 the row crop's periods took 3 iterations (99.5 % of them at the cap, the
realities' noise moving each period's start off the predicted one), at 1e-5 about 2.1,
for the same tracking (docs/comparison.md, "The NMPC's iterations")."""
AT_REST = 1e-6
"""[m/s, m/s^2, m] below this a vector's direction is round-off (:meth:`NMPCController.world_heading`
looks at the next one)."""
UNLIMITED = 1e9
"""The saturation level handed to the prediction model (never reached: the acceleration
limits are constraints)."""


def task_of(env: Any) -> Any:
    """The resolved task configuration (``rowbot_env.TaskConfig``) of a rowbot_env
    environment, a Gymnasium vector env of them, or a Stable-Baselines3 VecEnv."""
    base = getattr(env, "unwrapped", env)
    task = getattr(base, "task", None)
    if task is None and hasattr(env, "get_attr"):
        task = env.get_attr("task")[0]
    if task is None:
        raise TypeError(f"{env!r} is not a rowbot_env environment (no task configuration)")
    return task


QRQP_MAX_ITER = 1000
"""Active-set iterations of one ``qrqp`` QP at most: CasADi's default, kept. In the start
transient of some figure-eight runs (the adaptive NMPC, fast seeds 3, 4, 5, 8, 9) its
QPs run to this cap, about 0.11 s each, and a run takes 10-24 s of CPU against 1-2 s
for the others. Those QPs are feasible and qpOASES solves them in milliseconds
(``python -m rowbot_scripts.nmpc_iterations --qp-check``): ``qrqp`` cycles. Neither a
lower cap (50: the unsolved QP's point taken sooner) nor solving them
(``qp_fallback``) kept the adaptive NMPC's 0 runaways on the 60 held-out plants, so the
cap and the cost stay (docs/comparison.md, "The QP's iteration cap")."""

QP_FALLBACK = "qpoases"
"""The QP solver for a second attempt at a period whose ``qrqp`` QP failed
(``qp_fallback=QP_FALLBACK``; off by default): the QPs ``qrqp`` gives up on are feasible
and qpOASES solves them (docs/comparison.md, "The QP's iteration cap")."""

QP_OPTIONS: dict[str, dict[str, Any]] = {
    "qrqp": {"print_iter": False, "print_header": False, "print_info": False,
             "error_on_fail": False},
    "qpoases": {"printLevel": "none", "error_on_fail": False, "sparse": True},
    "osqp": {"error_on_fail": False,
             "osqp": {"verbose": False, "eps_abs": 1e-8, "eps_rel": 1e-8}},
}
"""The QP solvers of the SQP methods (CasADi ``conic`` plug-ins) and their quiet options
(``qrqp`` also gets ``max_iter``, the controller's ``qp_max_iter``)."""


@functools.lru_cache(maxsize=16)
def build_nlp(dt: float, horizon: int, substeps: int) -> dict[str, Any]:
    """The NLP of the module docstring, ``{"x", "p", "f", "g"}`` of CasADi SX: the
    variables ``N`` states of 5 then ``N`` commands of 2, the constraints ``N`` gaps of
    5 then ``N`` acceleration pairs (:data:`STAGE_WIDTHS`), the parameters ``[x0 (5),
    reference (2 N), theta (6), a, accel_limit (2), nu_prev (2), weights q, r]``."""
    from rowbot_env.symbolic.casadi_model import Symbols, casadi_module, step_function

    ca = casadi_module()
    n = horizon
    step = step_function(dt, substeps)
    X = ca.SX.sym("X", 5, n)
    U = ca.SX.sym("U", 2, n)
    p = Symbols.create()
    x0, ref, nu_prev = ca.SX.sym("x0", 5), ca.SX.sym("ref", 2, n), ca.SX.sym("nu_prev", 2)
    q, r = ca.SX.sym("q"), ca.SX.sym("r")
    free = ca.DM([UNLIMITED, UNLIMITED])
    t1, t2, t3, t4, t5, t6 = (p.theta[i] for i in range(6))
    cost, gaps, accels = 0, [], []
    x, previous = x0, nu_prev
    weight = ca.DM([1.0, 1.0 / 3.0])
    for k in range(n):
        nu = U[:, k]
        u, w = x[3], x[4]
        accels.append(ca.vertcat((t3 * w * w - t4 * u + nu[0]) / t1,
                                 (-t5 * u * w - t6 * w + nu[1]) / t2))
        gaps.append(X[:, k] - step(x, nu, p.theta, p.a, free, ca.DM.zeros(4)))
        cost += q * ca.sumsqr(X[0:2, k] - ref[:, k]) + r * ca.sumsqr(weight * (nu - previous))
        x, previous = X[:, k], nu
    params = ca.vertcat(x0, ca.vec(ref), p.theta, p.a, p.accel_limit, nu_prev, q, r)
    return {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "p": params, "f": cost,
            "g": ca.vertcat(*gaps, *accels)}


@functools.lru_cache(maxsize=16)
def build_problem(dt: float, horizon: int, substeps: int, solver: str, max_iter: int,
                  tolerance: float, jit: bool = False, qpsol: str = "qrqp",
                  qp_max_iter: int = QRQP_MAX_ITER,
                  qp_strict: bool = False) -> tuple[Any, dict[str, Any]]:
    """The NLP solver of :func:`build_nlp`'s problem and its sizes. ``qp_strict``: a QP
    the QP solver does not solve (``qrqp`` at ``qp_max_iter``, or its search direction
    failing) raises ``RuntimeError`` out of the solver's call instead of the SQP going on
    with the unsolved QP's point (``qp_fallback``, :class:`NMPCController`). Cached: a
    CasADi solver keeps no state between calls (the warm start is passed in), so
    controllers of one problem share it (a study builds one per run)."""
    from rowbot_env.symbolic.casadi_model import casadi_module

    ca = casadi_module()
    n = horizon
    nlp = build_nlp(dt, horizon, substeps)
    params, cost = nlp["p"], nlp["f"]
    if solver == "ipopt":
        options: dict[str, Any] = {
            "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
            "ipopt.max_iter": max_iter, "ipopt.tol": tolerance,
            "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4,
            "ipopt.warm_start_bound_push": 1e-8, "ipopt.warm_start_mult_bound_push": 1e-8}
    else:
        options = {"qpsol": qpsol, "print_time": False, "print_header": False,
                   "print_iteration": False, "print_status": False, "max_iter": max_iter,
                   "tol_pr": tolerance, "tol_du": tolerance, "error_on_fail": False,
                   "max_iter_ls": 0,  # full steps (module docstring)
                   "qpsol_options": {**QP_OPTIONS[qpsol], **(
                       {"max_iter": qp_max_iter} if qpsol == "qrqp" else {}),
                       **({"error_on_fail": True} if qp_strict else {})}}
        if solver == "gauss_newton":  # the cost's Hessian only (constant: cost quadratic)
            w, lam_f, lam_g = nlp["x"], ca.SX.sym("lam_f"), ca.SX.sym("lam_g", nlp["g"].shape[0])
            hess = lam_f * ca.hessian(cost, w)[0]  # symmetric: sqpmethod wants it whole
            options["hess_lag"] = ca.Function("hess_gn", [w, params, lam_f, lam_g], [hess],
                                              ["x", "p", "lam:f", "lam:g"],
                                              ["hess:gamma:x:x"])
        else:  # the exact Hessian of the Lagrangian can be indefinite
            options["convexify_strategy"] = "regularize"
    if jit:  # the NLP's functions compiled by the system C compiler (seconds, once)
        options.update({"jit": True, "compiler": "shell",
                        "jit_options": {"flags": ["-O2"], "verbose": False}})
    nlp_solver = ca.nlpsol("nmpc", "ipopt" if solver == "ipopt" else "sqpmethod", nlp,
                           options)
    return nlp_solver, {"n_gaps": 5 * n, "n_x": 5 * n}


STAGE_WIDTHS = (5, 2)
"""The NLP's variables (and their bounds' multipliers ``lam_x``) are ``horizon`` states of
5 then ``horizon`` commands of 2; its constraints (``lam_g``) ``horizon`` gaps of 5 then
``horizon`` acceleration pairs of 2: blocks of stages, stage-major."""


def shift_stages(values: np.ndarray, widths: Sequence[int], horizon: int) -> np.ndarray:
    """``values``, blocks of ``horizon`` stages of ``widths[b]`` numbers each (stage-major,
    :data:`STAGE_WIDTHS`), every block shifted by one stage, its last stage repeated: the
    warm start of the next period from this one's solution, for the primal variables and
    for the multipliers alike (shifting only the former left the QP's multipliers one
    stage off: the real-time iteration, ``max_iter=1``, then missed 22 weeds of the row
    crop's seed 0 against 1 with them shifted too, docs/comparison.md)."""
    out, start = [], 0
    for width in widths:
        block = values[start:start + width * horizon].reshape(horizon, width)
        out.append(np.vstack([block[1:], block[-1:]]).ravel())
        start += width * horizon
    return np.concatenate(out)


class NMPCController(BaselineController):
    """The NMPC of the module docstring with a fixed model ``theta``.

    Arguments:
        context: the environment's declared configuration.
        trajectory: the task's reference h_d(t) (:meth:`from_env` reads it).
        theta: the model's theta1..theta6 (6 numbers or a preset name); the known-model
            NMPC gets the environment's (:meth:`from_env`).
        accel_limit: ``(u_dot_max, omega_dot_max)`` or None (no constraint).
        horizon: N periods, >= 1.
        q: weight [1/m^2] of the position error, > 0.
        r: weight of the command changes, > 0.
        solver: ``"gauss_newton"`` (default), ``"ipopt"`` or ``"sqp"`` (module docstring).
        max_iter: iterations per period, >= 1 (default :data:`DEFAULT_MAX_ITER`).
        tolerance: the solver's tolerance, > 0 (default :data:`DEFAULT_TOLERANCE`).
        jit: compile the NLP's functions with the system C compiler (CasADi's JIT).
        preview_dt: spacing [s] of the observation's preview points (:meth:`from_env`
            reads it); on a body-frame observation it recovers psi where the reference is
            at rest (:meth:`world_heading`).
        qpsol: the SQP methods' QP solver, one of :data:`QP_OPTIONS`.
        qp_max_iter: ``qrqp``'s active-set iterations per QP, >= 1 (default
            :data:`QRQP_MAX_ITER`; CasADi's own default is 1000).
        qp_fallback: None (default: the SQP goes on from a failed QP's point) or the QP
            solver (one of :data:`QP_OPTIONS` but ``qpsol``, e.g. :data:`QP_FALLBACK`) of
            a second attempt at a period whose QP failed (:meth:`solve`); the SQP
            methods only. Off by default: it makes the adaptive NMPC's fast runs 5 times
            cheaper at the same tracking, but on the slow preset it lost the start
            transient of 2 of seeds 0-19 and ran away on 1 of the 30 slow held-out
            plants (docs/comparison.md, "The QP's iteration cap").
        accel_constraint: where ``accel_limit`` applies, one of :data:`ACCEL_CONSTRAINTS`
            (module docstring).
    """

    name = "nmpc"

    def __init__(
        self,
        context: ControllerContext,
        *,
        trajectory: Trajectory | None = None,
        theta: str | Sequence[float] | np.ndarray = "paper",
        accel_limit: Sequence[float] | None = None,
        horizon: int = 20,
        q: float = 100.0,
        r: float = 0.01,
        solver: str = "gauss_newton",
        max_iter: int | None = None,
        tolerance: float | None = None,
        jit: bool = False,
        preview_dt: float | None = None,
        qpsol: str = "qrqp",
        accel_constraint: str = "period",
        qp_max_iter: int = QRQP_MAX_ITER,
        qp_fallback: str | None = None,
    ) -> None:
        super().__init__(context)
        self.preview_dt = None if preview_dt is None else positive_gain("preview_dt", preview_dt)
        if not isinstance(trajectory, Trajectory):
            raise TypeError("the NMPC needs the task's trajectory: build it with "
                            "rowbot_baselines.make('nmpc', env) or pass trajectory=")
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {list(SOLVERS)}, got {solver!r}")
        if isinstance(horizon, bool) or int(horizon) != horizon or horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        if accel_constraint not in ACCEL_CONSTRAINTS:
            raise ValueError(f"accel_constraint must be one of {list(ACCEL_CONSTRAINTS)}, "
                             f"got {accel_constraint!r}")
        if qpsol not in QP_OPTIONS:
            raise ValueError(f"qpsol must be one of {list(QP_OPTIONS)}, got {qpsol!r}")
        if qp_fallback is not None and (qp_fallback not in QP_OPTIONS
                                        or qp_fallback == qpsol or solver == "ipopt"):
            raise ValueError(f"qp_fallback must be None or one of "
                             f"{[k for k in QP_OPTIONS if k != qpsol]} with an SQP solver, got "
                             f"{qp_fallback!r} (solver={solver!r}, qpsol={qpsol!r})")
        if max_iter is None:
            max_iter = DEFAULT_MAX_ITER[solver]
        if tolerance is None:
            tolerance = DEFAULT_TOLERANCE[solver]
        for key, value in (("max_iter", max_iter), ("qp_max_iter", qp_max_iter)):
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"{key} must be an integer >= 1, got {value!r}")
        self.trajectory = trajectory
        self.theta = np.array(resolve_theta(theta, name="theta"))
        self.accel_limit = (np.array([math.inf, math.inf]) if accel_limit is None
                            else np.array([positive_gain("accel_limit[0]", accel_limit[0]),
                                           positive_gain("accel_limit[1]", accel_limit[1])]))
        self.horizon = int(horizon)
        self.weights = np.array([positive_gain("q", q), positive_gain("r", r)])
        self.solver_name, self.max_iter = solver, int(max_iter)
        n_sub = int(substeps_for(self.theta[None], context.dt)[0])
        problem = (context.dt, self.horizon, n_sub, solver, int(max_iter),
                   positive_gain("tolerance", tolerance), bool(jit))
        self.solver, sizes = build_problem(*problem, qpsol, int(qp_max_iter),
                                           qp_fallback is not None)
        self.qp_fallback = qp_fallback
        self._problem = problem
        self.fallbacks = 0
        """Periods the fallback solved since the controller was built."""
        n = self.horizon
        self._lbx = np.concatenate([np.full(5 * n, -np.inf),
                                    np.tile(-np.array(context.command_limit), n)])
        self._ubx = -self._lbx[5 * n:]
        self._ubx = np.concatenate([np.full(5 * n, np.inf), self._ubx])
        self.accel_constraint = accel_constraint
        self._n_gaps = sizes["n_gaps"]
        self._lbg, self._ubg = self.constraint_bounds(self.theta)
        self.memory = BatchMemory(steps=np.zeros(()), w=np.zeros(7 * n),
                                  lam_g=np.zeros(len(self._lbg)), lam_x=np.zeros(7 * n))
        self.last_stats: dict[str, Any] = {}

    @classmethod
    def from_env(cls, env: Any, context: ControllerContext, **gains: Any) -> NMPCController:
        """The known-model NMPC of ``env``: its trajectory, its nominal theta and the
        acceleration limits of its dynamics preset (``gains`` override)."""
        task = task_of(env)
        model = task.model
        known = {"trajectory": task.trajectory, "theta": model.theta,
                 "accel_limit": model.accel_limit, "preview_dt": task.preview_dt}
        return cls(context, **{**known, **gains})

    def memories(self) -> tuple[BatchMemory, ...]:
        return (self.memory,)

    def period_scale(self, theta: np.ndarray) -> np.ndarray:
        """The factor ``x / (1 - exp(-x))``, ``x = dt / tau``, per velocity (``tau =
        theta1/theta4, theta2/theta6``; 1 for ``accel_constraint="start"`` or a ``tau``
        that is not a positive number): the start-of-period acceleration bound times it
        lets eq. 1's first-order part change the velocity by ``accel_limit * dt`` over
        the period (module docstring)."""
        if self.accel_constraint == "start":
            return np.ones(2)
        scale = np.ones(2)
        for j, (m, d) in enumerate(((theta[0], theta[3]), (theta[1], theta[5]))):
            x = self.context.dt * d / m if m > 0 and d > 0 else 0.0
            if math.isfinite(x) and x > 1e-9:
                scale[j] = x / -math.expm1(-x)
        return scale

    def constraint_bounds(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``lbg, ubg`` of the NLP for the model ``theta``: the gaps 0, the accelerations
        within ``accel_limit`` times :meth:`period_scale`."""
        lim = np.tile(self.accel_limit * self.period_scale(theta), self.horizon)
        return (np.concatenate([np.zeros(self._n_gaps), -lim]),
                np.concatenate([np.zeros(self._n_gaps), lim]))

    def world_heading(self, fields: Fields, i: int, t: float) -> float:
        """psi [rad] of env ``i`` at time ``t`` from a body-frame observation: the angle
        from a body-frame vector of the observation to the same vector of the known
        trajectory in the world frame: dh_d/dt, else d2h_d/dt2, else the first preview
        point's displacement ``h_d(t + k preview_dt) - h_d(t)`` (the observation holds
        ``R(-psi) (h_d(t + k preview_dt) - h)``); 0 if the reference is at rest with no
        preview."""
        world = self.trajectory.evaluate_scalar(t)
        pairs = [(world[2:4], fields["reference_velocity"][i]),
                 (world[4:6], fields["reference_acceleration"][i])]
        if self.preview_dt is not None and "preview_body" in fields:
            preview = fields["preview_body"][i].reshape(-1, 2)
            for k in range(len(preview)):
                ahead = self.trajectory.evaluate_scalar(t + (k + 1) * self.preview_dt)
                pairs.append(((ahead[0] - world[0], ahead[1] - world[1]),
                              preview[k] - fields["position_error"][i]))
        for w, b in pairs:
            if math.hypot(w[0], w[1]) > AT_REST and math.hypot(b[0], b[1]) > AT_REST:
                return math.atan2(w[1], w[0]) - math.atan2(b[1], b[0])
        return 0.0

    @property
    def fallback_solver(self) -> Any:
        """The SQP on the ``qp_fallback`` QP solver (None without one), built when first
        asked for (qpOASES prints its banner then)."""
        if self.qp_fallback is None:
            return None
        return build_problem(*self._problem, self.qp_fallback)[0]

    def solve(self, inputs: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
        """One period's NLP: its solution and the solver's statistics. With a
        ``qp_fallback``, a period whose ``qrqp`` QP fails (raises: ``qp_strict``) is solved
        again from the same warm start by the SQP on the fallback QP solver; its
        statistics then add the failed attempt's times (``t_proc_*``, ``t_wall_*``) and
        ``qp_fallback = 1`` (docs/comparison.md, "The QP's iteration cap")."""
        if self.qp_fallback is None:
            return self.solver(**inputs), {**self.solver.stats(), "qp_fallback": 0.0}
        printed = io.StringIO()  # CasADi prints a failed QP's inputs (30 kB) to sys.stderr
        try:
            with contextlib.redirect_stderr(printed):
                sol = self.solver(**inputs)
            sys.stderr.write(printed.getvalue())  # nothing failed: whatever it said, passed on
            return sol, {**self.solver.stats(), "qp_fallback": 0.0}
        except RuntimeError as err:
            if "conic process failed" not in str(err):
                sys.stderr.write(printed.getvalue())
                raise
            try:
                failed = self.solver.stats()
            except RuntimeError:  # a call that failed in its first QP has none
                failed = {}
        fallback = self.fallback_solver
        sol = fallback(**inputs)
        self.fallbacks += 1
        stats = dict(fallback.stats())
        for key, value in failed.items():
            if key.startswith(("t_proc_", "t_wall_")):
                stats[key] = stats.get(key, 0.0) + value
        return sol, {**stats, "qp_fallback": 1.0}

    def model_theta(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        """theta of the prediction model per env ``(n_envs, 6)``."""
        return np.broadcast_to(self.theta, (len(fresh), 6))

    def act(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        dt, n = self.context.dt, self.horizon
        theta = self.model_theta(fields, fresh)
        mem = self.memory
        t = mem["steps"] * dt
        out = np.empty((len(fresh), 2))
        stats = self.last_stats
        for i in range(len(fresh)):
            times = t[i] + dt * np.arange(n + 1)
            px, py = (np.asarray(v, dtype=np.float64) for v in self.trajectory.evaluate(times)[:2])
            error = fields["position_error"][i]
            if self.context.layout.frame == "body":  # the world pose from h_d(t)
                psi = self.world_heading(fields, i, float(t[i]))
                c, s = math.cos(psi), math.sin(psi)
                error = np.array([c * error[0] - s * error[1], s * error[0] + c * error[1]])
            else:
                cos, sin = fields["heading"][i]
                psi = math.atan2(sin, cos)
            h = np.array([px[0], py[0]]) - error
            x0 = np.array([h[0], h[1], psi, *fields["velocity"][i]])
            ref = np.stack([px[1:], py[1:]], 0)
            if fresh[i]:  # the robot held where it is, the last command repeated
                mem["w"][i] = np.concatenate([np.tile(x0, n),
                                              np.tile(fields["last_command"][i], n)])
            else:  # the previous solution and its multipliers shifted by one period
                for key in ("w", "lam_x", "lam_g"):
                    mem[key][i] = shift_stages(mem[key][i], STAGE_WIDTHS, n)
            params = np.concatenate([x0, ref.T.ravel(), theta[i], [self.context.a],
                                     self.accel_limit, fields["last_command"][i],
                                     self.weights])
            lbg, ubg = (self._lbg, self._ubg) if theta[i] is self.theta or np.array_equal(
                theta[i], self.theta) else self.constraint_bounds(theta[i])
            inputs = {"x0": mem["w"][i], "p": params, "lbx": self._lbx, "ubx": self._ubx,
                      "lbg": lbg, "ubg": ubg, "lam_g0": mem["lam_g"][i],
                      "lam_x0": mem["lam_x"][i]}
            sol, stats = self.solve(inputs)
            mem["w"][i] = np.asarray(sol["x"]).ravel()
            mem["lam_g"][i] = np.asarray(sol["lam_g"]).ravel()
            mem["lam_x"][i] = np.asarray(sol["lam_x"]).ravel()
            out[i] = mem["w"][i][5 * n:5 * n + 2]
        self.last_stats = stats
        mem["steps"] = mem["steps"] + 1.0
        return out


class AdaptiveNMPCController(NMPCController):
    """The NMPC whose model theta is the on-line estimate theta_hat of eqs. 25-34
    (:class:`~rowbot_baselines.estimator.ParameterEstimator`), updated every period from
    the observation; ``theta`` is the initial estimate theta_hat(0) (default the paper's
    theta_hat_0 = [1, 1, 0, 1, 0, 1]). Takes the NMPC's gains and the estimator's
    (``gamma, lam, theta_min``)."""

    name = "adaptive_nmpc"
    parts: ClassVar[tuple[type[Component], ...]] = (NMPCController, ParameterEstimator)

    def __init__(self, context: ControllerContext, *,
                 theta: str | Sequence[float] | np.ndarray = "paper_initial_estimate",
                 **gains: Any) -> None:
        own = set(ParameterEstimator.gain_names()) - {"theta_hat"}
        estimator_gains = {k: gains.pop(k) for k in sorted(own) if k in gains}
        super().__init__(context, theta=theta, **gains)
        self.estimator = ParameterEstimator(context, theta_hat=self.theta, **estimator_gains)

    @classmethod
    def from_env(cls, env: Any, context: ControllerContext, **gains: Any) -> NMPCController:
        """The adaptive NMPC of ``env``: its trajectory and acceleration limits, not its
        theta (estimated)."""
        task = task_of(env)
        known = {"trajectory": task.trajectory, "accel_limit": task.model.accel_limit,
                 "preview_dt": task.preview_dt}
        return cls(context, **{**known, **gains})

    @property
    def theta_hat(self) -> np.ndarray:
        """The current estimates, shape ``(n_envs, 6)``."""
        return self.estimator.theta_hat

    def memories(self) -> tuple[BatchMemory, ...]:
        return (self.memory, self.estimator.memory)

    def model_theta(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        return self.estimator.update(fields, fresh)
