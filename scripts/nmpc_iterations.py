"""How many SQP iterations the known-model NMPC needs per period, and what fewer cost
in tracking (docs/comparison.md, "The NMPC's iterations").

For each variant (the NMPC's gains, :data:`VARIANTS`) and each task: the known-θ NMPC
(``rowbot_baselines.make("nmpc", env, **gains)``) through
:func:`rowbot_agents.evaluation.run_episode` on the row crop's default field
(``RowBot/RowCrop-v1``, slow dynamics, every reality on) and on the figure eight (slow and fast, two laps), over
``--seeds``. Per variant and task: the mean iterations per period, the share of periods
at the variant's ``max_iter``, the share the solver called converged, the solver's own
CPU per period (``solver.stats()``'s ``t_proc_*``, which a shared machine's load
inflates little), and the tracking: the row crop's lateral RMS, weeds missed and runs
finished, the figure eight's settled RMS [μm] (issue 18's bar) and whole-run RMS.

Usage::

    python -m rowbot_scripts.nmpc_iterations                      # seeds 0-9, every variant
    python -m rowbot_scripts.nmpc_iterations --seeds 0 --variants default rti --duration 20
    python -m rowbot_scripts.nmpc_iterations --qp-check --controller adaptive_nmpc \
        --tasks figure_eight --seeds 8 --duration 0.5 --variants default

``--qp-check`` runs issue 18's experiment instead (:func:`qp_check`: is each QP
feasible, what ``qrqp`` and qpOASES make of it; docs/comparison.md, "The QP's iteration
cap").
"""

from __future__ import annotations

import argparse
import os
import time
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

if __package__ in (None, ""):  # run as a file: the installed module
    import runpy

    runpy.run_module("rowbot_scripts.nmpc_iterations", run_name="__main__", alter_sys=True)
    raise SystemExit(0)

import numpy as np

VARIANTS: dict[str, dict[str, Any]] = {
    "default": {},
    "tol_1e-8": {"tolerance": 1e-8},
    "tol_1e-6": {"tolerance": 1e-6},
    "tol_1e-5": {"tolerance": 1e-5},
    "max_iter_2": {"max_iter": 2},
    "rti": {"max_iter": 1},
    "up_to_30": {"max_iter": 30},
    "qp_cap_50": {"qp_max_iter": 50},
    "qp_cap_2000": {"qp_max_iter": 2000},
    "fallback": {"qp_fallback": "qpoases"},
    "fallback_cap_100": {"qp_fallback": "qpoases", "qp_max_iter": 100},
    "fallback_osqp": {"qp_fallback": "osqp"},
    "qpoases": {"qpsol": "qpoases"},
    "osqp": {"qpsol": "osqp"},
}
"""The variants, by name: the NMPC's gains (``default``: none, the current defaults;
``tol_1e-8``: the Gauss-Newton SQP's tolerance before it became 1e-5; ``qp_cap_50``:
at most 50 active-set iterations per ``qrqp`` QP instead of
:data:`rowbot_baselines.nmpc.QRQP_MAX_ITER`; ``qp_cap_2000``: twice the default, which
doubles the time of a QP that runs to its cap; ``fallback``: a period whose ``qrqp`` QP
fails solved again on qpOASES, ``fallback_cap_100`` the same with ``qrqp`` capped at 100,
``fallback_osqp`` on OSQP; ``qpoases``, ``osqp``: every QP on that solver)."""
CASES = (("row_crop", "slow"), ("figure_eight", "slow"), ("figure_eight", "fast"))
"""(task, dynamics) of the runs; the row crop runs on ``RowBot/RowCrop-v1``, as in the
default study (:data:`rowbot_scripts.compare.STUDY_ROW_CROP`)."""
TASK_IDS = {"row_crop": "row_crop_v1", "figure_eight": "figure_eight"}


@dataclass(frozen=True)
class Case:
    variant: str
    task: str
    dynamics: str
    seed: int
    duration: float | None = None
    controller: str = "nmpc"


def _stat(name: str) -> Any:
    return lambda policy: float(policy.last_stats.get(name, np.nan))


def _solver_cpu(policy: Any) -> float:
    stats = policy.last_stats
    return float(sum(v for k, v in stats.items() if k.startswith("t_proc_")))


def run_case(case: Case) -> dict[str, Any]:
    """The measurements of one run (module docstring)."""
    import rowbot_baselines
    from rowbot_agents.evaluation import run_episode

    gains = VARIANTS[case.variant]
    recorders = {"iterations": _stat("iter_count"), "cpu": _solver_cpu,
                 "fallback": _stat("qp_fallback"),
                 "success": lambda p: 1.0 if p.last_stats.get("success") else 0.0}
    start = time.process_time()
    record = run_episode(lambda env: rowbot_baselines.make(case.controller, env, **gains),
                         TASK_IDS[case.task],
                         seed=case.seed, dynamics=case.dynamics, duration=case.duration,
                         recorders=recorders, name=case.controller)
    cap = int(gains.get("max_iter", 0)) or rowbot_baselines.nmpc.DEFAULT_MAX_ITER["gauss_newton"]
    cpu = time.process_time() - start
    iterations = record.internals["iterations"]
    return {"iterations": float(iterations.mean()),
            "at_cap": float(np.mean(iterations >= cap)),
            "converged": float(record.internals["success"].mean()),
            "fallback": float(record.internals["fallback"].mean()),
            "solver_ms": 1e3 * float(record.internals["cpu"].mean()), "run_cpu": cpu,
            **{k: float(record.metrics[k]) for k in
               ("lateral_rms", "weeds_missed", "finished", "settled_rms", "rms_error")
               if k in record.metrics}}


def qp_check(case: Case) -> dict[str, Any]:
    """Issue 18's experiment: are the QPs ``qrqp`` gives up on infeasible, or does it
    cycle? The run of ``case`` (its variant's gains) records each period's NLP call;
    then, period by period, the Gauss-Newton SQP is replayed by hand (as many full steps as
    ``sqpmethod`` took, each QP built from :func:`rowbot_baselines.nmpc.build_nlp`'s
    functions at the iterate: the cost's Hessian, its gradient, the constraints
    linearised) and each QP is (a) tested for feasibility by HiGHS on its phase-1 LP
    (the least total violation of the linearised acceleration constraints under the hard
    command box: 0 iff feasible), (b) solved by ``qrqp`` with the controller's options
    (status, iterations, its point's constraint violation, objective) and (c) by qpOASES
    (status, objective). The replay's last iterate against ``sqpmethod``'s (on periods
    without a fallback) checks that these are the QPs the controller solved."""
    import casadi as ca

    import rowbot_baselines
    from rowbot_agents.evaluation import run_episode
    from rowbot_baselines.nmpc import QP_OPTIONS, QRQP_MAX_ITER, build_nlp

    gains = VARIANTS[case.variant]
    calls: list[tuple[dict[str, np.ndarray], dict[str, Any], np.ndarray]] = []
    built: list[Any] = []

    def factory(env: Any) -> Any:
        policy = rowbot_baselines.make(case.controller, env, **gains)
        solve = policy.solve

        def spy(inputs: dict[str, Any]) -> Any:
            given = {k: np.array(v, dtype=float).ravel() for k, v in inputs.items()}
            sol, stats = solve(inputs)
            calls.append((given, stats, np.array(sol["x"]).ravel()))
            return sol, stats

        policy.solve = spy
        built.append(policy)
        return policy

    run_episode(factory, TASK_IDS[case.task], seed=case.seed, dynamics=case.dynamics,
                duration=case.duration, name=case.controller)
    policy = built[-1]
    n = policy.horizon
    from rowbot_env.simulation.dynamics import substeps_for

    nlp = build_nlp(policy.context.dt, n, int(substeps_for(policy.theta[None],
                                                           policy.context.dt)[0]))
    w, p = nlp["x"], nlp["p"]
    jac, hess = ca.jacobian(nlp["g"], w), ca.hessian(nlp["f"], w)[0]
    parts = ca.Function("qp_parts", [w, p], [nlp["g"], jac, ca.gradient(nlp["f"], w), hess])
    n_w, n_g, n_acc = w.shape[0], nlp["g"].shape[0], 2 * n
    pattern = {"h": hess.sparsity(), "a": jac.sparsity()}
    cap = int(gains.get("qp_max_iter", QRQP_MAX_ITER))
    qrqp = ca.conic("qrqp", "qrqp", pattern, {**QP_OPTIONS["qrqp"], "max_iter": cap})
    qpoases = ca.conic("qpoases", "qpoases", pattern, QP_OPTIONS["qpoases"])
    slack = np.zeros((n_g, 2 * n_acc))  # phase 1: g + J dw + v+ - v- within the bounds
    slack[n_g - n_acc + np.arange(n_acc), np.arange(n_acc)] = 1.0
    slack[n_g - n_acc + np.arange(n_acc), n_acc + np.arange(n_acc)] = -1.0
    lp = ca.conic("phase1", "highs", {"a": ca.horzcat(ca.DM(jac.sparsity(), 1.0),
                                                      ca.DM(slack)).sparsity()},
                  {"error_on_fail": False, "highs": {"output_flag": False}})
    cost = np.concatenate([np.zeros(n_w), np.ones(2 * n_acc)])
    qps, replay_error = [], 0.0
    for given, stats, solution in calls:
        wk, lam_x, lam_g = given["x0"].copy(), given["lam_x0"].copy(), given["lam_g0"].copy()
        for _ in range(int(stats["iter_count"])):
            g0, J, grad, H = (np.asarray(v) for v in parts(wk, given["p"]))
            qp = {"h": H, "g": grad.ravel(), "a": J, "lba": given["lbg"] - g0.ravel(),
                  "uba": given["ubg"] - g0.ravel(), "lbx": given["lbx"] - wk,
                  "ubx": given["ubx"] - wk}
            phase1 = lp(g=cost, a=np.hstack([J, slack]), lba=qp["lba"], uba=qp["uba"],
                        lbx=np.concatenate([qp["lbx"], np.zeros(2 * n_acc)]),
                        ubx=np.concatenate([qp["ubx"], np.full(2 * n_acc, np.inf)]))
            out = qrqp(**qp, lam_x0=lam_x, lam_a0=lam_g)
            dw = np.asarray(out["x"]).ravel()
            ref = np.asarray(qpoases(**qp)["x"]).ravel()

            def objective(x: np.ndarray, qp: dict[str, Any] = qp) -> float:
                return float(0.5 * x @ qp["h"] @ x + qp["g"] @ x)

            row = J @ dw
            qps.append({
                "phase1": float(phase1["cost"]),
                "phase1_solved": lp.stats()["return_status"] == "Optimal",
                "qrqp_success": bool(qrqp.stats()["success"]),
                "qrqp_at_cap": int(qrqp.stats()["iter_count"]) >= cap,
                "qrqp_violation": float(max(np.max(qp["lba"] - row), np.max(row - qp["uba"]),
                                            np.max(qp["lbx"] - dw), np.max(dw - qp["ubx"]),
                                            0.0)),
                "qpoases_success": bool(qpoases.stats()["success"]),
                "objective_gap": objective(dw) - objective(ref)})
            wk = wk + dw
            lam_x, lam_g = (np.asarray(out[k]).ravel() for k in ("lam_x", "lam_a"))
        if not stats.get("qp_fallback"):
            replay_error = max(replay_error, float(np.max(np.abs(wk - solution))))
    return {"qps": qps, "periods": len(calls), "replay_error": replay_error,
            "fallbacks": int(sum(bool(c[1].get("qp_fallback")) for c in calls))}


def qp_check_summary(cases: Sequence[Case], results: Sequence[Mapping[str, Any]]) -> str:
    """The Markdown table of :func:`qp_check`, one row per run."""
    lines = ["| variant | task | dynamics | seed | periods | QPs | feasible | qrqp failed | "
             "of them feasible | qrqp at cap | qrqp 'success' violating > 1e-6 | "
             "qpOASES solved | qrqp - qpOASES objective (median, max) | replay error |",
             "|" + "---|" * 14]
    for case, r in zip(cases, results):
        qps = r["qps"]
        feasible = [q["phase1_solved"] and q["phase1"] < 1e-9 for q in qps]
        failed = [not q["qrqp_success"] for q in qps]
        gaps = np.array([q["objective_gap"] for q in qps]) if qps else np.zeros(1)
        lines.append(
            f"| {case.variant} | {case.task} | {case.dynamics} | {case.seed} | "
            f"{r['periods']} | {len(qps)} | {sum(feasible)} | {sum(failed)} | "
            f"{sum(f and ok for f, ok in zip(failed, feasible))} | "
            f"{sum(q['qrqp_at_cap'] for q in qps)} | "
            f"{sum(q['qrqp_success'] and q['qrqp_violation'] > 1e-6 for q in qps)} | "
            f"{sum(q['qpoases_success'] for q in qps)} | "
            f"{np.median(gaps):.2e}, {np.max(gaps):.2e} | {r['replay_error']:.1e} |")
    return "\n".join(lines)


def summary(cases: Sequence[Case], results: Sequence[Mapping[str, Any]]) -> str:
    """The Markdown table: one row per variant, task and dynamics, means over the seeds."""
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for case, result in zip(cases, results):
        groups.setdefault((case.variant, case.task, case.dynamics), []).append(result)
    lines = ["| variant | task | dynamics | seeds | iterations | at cap [%] | converged [%] | "
             "fallback [%] | "
             "solver CPU [ms] | run CPU [s] (max) | lateral RMS [cm] | missed | finished | "
             "settled [μm] | RMS [cm] |", "|" + "---|" * 15]
    for (variant, task, dynamics), rows in groups.items():
        def mean(key: str) -> float:
            return float(np.mean([r[key] for r in rows]))
        crop = task == "row_crop"
        lines.append(
            f"| {variant} | {task} | {dynamics} | {len(rows)} | {mean('iterations'):.2f} | "
            f"{100 * mean('at_cap'):.1f} | {100 * mean('converged'):.1f} | "
            f"{100 * mean('fallback'):.1f} | "
            f"{mean('solver_ms'):.3f} | {mean('run_cpu'):.2f} "
            f"({max(r['run_cpu'] for r in rows):.2f}) | "
            + (f"{100 * mean('lateral_rms'):.3f} | {mean('weeds_missed'):.1f} | "
               f"{round(sum(r['finished'] for r in rows))}/{len(rows)} | " if crop
               else "– | – | – | ")
            + f"{1e6 * mean('settled_rms'):.2f} | {100 * mean('rms_error'):.3f} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from .parallel import map_runs

    parser = argparse.ArgumentParser(prog="python -m rowbot_scripts.nmpc_iterations",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", nargs="+", type=int, default=list(range(10)),
                        metavar="SEED", help="seeds of the starts (default 0-9)")
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), metavar="NAME",
                        help=f"variants to run (default all: {', '.join(VARIANTS)})")
    parser.add_argument("--tasks", nargs="+", default=["row_crop", "figure_eight"],
                        choices=["row_crop", "figure_eight"], help="tasks (default both)")
    parser.add_argument("--controller", default="nmpc", choices=["nmpc", "adaptive_nmpc"],
                        help="the known-model NMPC (default) or the adaptive one")
    parser.add_argument("--duration", type=float, default=None, metavar="SECONDS",
                        help="cut each run to this many seconds (default: the whole "
                             "episode; a row crop cut short is not finished)")
    parser.add_argument("--qp-check", action="store_true",
                        help="issue 18's experiment instead (qp_check: each QP of the runs "
                             "tested for feasibility and solved by qrqp and qpOASES); "
                             "--duration defaults to 3 s with it")
    parser.add_argument("--workers", type=int, default=len(os.sched_getaffinity(0))
                        if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1),
                        metavar="N", help="local processes (default: the usable CPUs)")
    args = parser.parse_args(argv)
    unknown = [v for v in args.variants if v not in VARIANTS]
    if unknown:
        parser.error(f"--variants: unknown {unknown}; valid: {', '.join(VARIANTS)}")
    if any(s < 0 for s in args.seeds):
        parser.error(f"--seeds must be integers >= 0, got {args.seeds}")
    if args.duration is not None and not args.duration > 0:
        parser.error(f"--duration must be a positive number of seconds, got {args.duration}")
    if args.workers < 1:
        parser.error(f"--workers must be an integer >= 1, got {args.workers}")
    cases = [Case(v, t, d, s, args.duration, args.controller) for v in args.variants for t, d in CASES if t in args.tasks
             for s in args.seeds]
    if args.qp_check:
        cases = [Case(c.variant, c.task, c.dynamics, c.seed,
                      3.0 if c.duration is None else c.duration, c.controller) for c in cases]
        print(qp_check_summary(cases, map_runs(qp_check, cases, workers=args.workers)))
        return 0
    results = map_runs(run_case, cases, workers=args.workers)
    print(summary(cases, results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
