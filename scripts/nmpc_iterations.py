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
"""

from __future__ import annotations

import argparse
import os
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
}
"""The variants, by name: the NMPC's gains (``default``: none, the current defaults;
``tol_1e-8``: the Gauss-Newton SQP's tolerance before it became 1e-5; ``qp_cap_50``:
at most 50 active-set iterations per ``qrqp`` QP instead of
:data:`rowbot_baselines.nmpc.QRQP_MAX_ITER`; ``qp_cap_2000``: twice the default, which
doubles the time of a QP that runs to its cap)."""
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
                 "success": lambda p: 1.0 if p.last_stats.get("success") else 0.0}
    record = run_episode(lambda env: rowbot_baselines.make(case.controller, env, **gains),
                         TASK_IDS[case.task],
                         seed=case.seed, dynamics=case.dynamics, duration=case.duration,
                         recorders=recorders, name=case.controller)
    cap = int(gains.get("max_iter", 0)) or rowbot_baselines.nmpc.DEFAULT_MAX_ITER["gauss_newton"]
    iterations = record.internals["iterations"]
    return {"iterations": float(iterations.mean()),
            "at_cap": float(np.mean(iterations >= cap)),
            "converged": float(record.internals["success"].mean()),
            "solver_ms": 1e3 * float(record.internals["cpu"].mean()),
            **{k: float(record.metrics[k]) for k in
               ("lateral_rms", "weeds_missed", "finished", "settled_rms", "rms_error")
               if k in record.metrics}}


def summary(cases: Sequence[Case], results: Sequence[Mapping[str, Any]]) -> str:
    """The Markdown table: one row per variant, task and dynamics, means over the seeds."""
    groups: dict[tuple[str, str, str], list[Mapping[str, Any]]] = {}
    for case, result in zip(cases, results):
        groups.setdefault((case.variant, case.task, case.dynamics), []).append(result)
    lines = ["| variant | task | dynamics | seeds | iterations | at cap [%] | converged [%] | "
             "solver CPU [ms] | lateral RMS [cm] | missed | finished | settled [μm] | "
             "RMS [cm] |", "|" + "---|" * 13]
    for (variant, task, dynamics), rows in groups.items():
        def mean(key: str) -> float:
            return float(np.mean([r[key] for r in rows]))
        crop = task == "row_crop"
        lines.append(
            f"| {variant} | {task} | {dynamics} | {len(rows)} | {mean('iterations'):.2f} | "
            f"{100 * mean('at_cap'):.1f} | {100 * mean('converged'):.1f} | "
            f"{mean('solver_ms'):.3f} | "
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
    results = map_runs(run_case, cases, workers=args.workers)
    print(summary(cases, results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
