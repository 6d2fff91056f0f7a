"""Time the NMPC's solver variants on one figure-eight run (what docs/comparison.md,
section "The limit", quotes).

Each variant is ``rowbot_baselines.make("nmpc", env, **gains)`` on ``RowBot/FigureEight-v0``
with the slow preset from ``reset(seed=SEED)``, for the whole episode (838 steps) or
``--steps``; per variant: the build time (the solver is cached per problem, so this is
the first build in the process), the median and 95th percentile of the wall time of
``predict`` and the median of the thread's CPU time [ms], the mean solver iterations,
the settled error (RMS of the second half) and the whole-run RMS [cm]. The CPU time is
what a shared machine's load does not inflate; the wall times are what ``rowbot-bench``
reports.

Usage::

    python -m rowbot_scripts.nmpc_solvers                  # every variant but jit
    python -m rowbot_scripts.nmpc_solvers --jit            # also IPOPT with jit=True (gcc, ~40 s)
    python -m rowbot_scripts.nmpc_solvers --steps 200 --dynamics fast
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Mapping, Sequence
from typing import Any

if __package__ in (None, ""):  # run as a file: the installed module
    import runpy

    runpy.run_module("rowbot_scripts.nmpc_solvers", run_name="__main__", alter_sys=True)
    raise SystemExit(0)

import gymnasium as gym
import numpy as np

VARIANTS: dict[str, dict[str, Any]] = {
    "gauss_newton, qrqp, 3 iterations (default)": {},
    "gauss_newton, qrqp, 1 iteration (RTI)": {"max_iter": 1},
    "gauss_newton, qrqp, 2 iterations": {"max_iter": 2},
    "gauss_newton, qrqp, up to 30 iterations": {"max_iter": 30},
    "gauss_newton, qpoases, 3 iterations": {"qpsol": "qpoases"},
    "gauss_newton, osqp, 3 iterations": {"qpsol": "osqp"},
    "sqp (exact Hessian, regularised), qrqp, 3 iterations": {"solver": "sqp"},
    "ipopt (exact Hessian), up to 30 iterations": {"solver": "ipopt"},
}
"""The variants timed, by label: the NMPC's gains."""
JIT_VARIANT = {"ipopt, jit=True (gcc -O2)": {"solver": "ipopt", "jit": True}}


def time_variant(gains: Mapping[str, Any], steps: int, seed: int, dynamics: str
                 ) -> dict[str, float]:
    """The measurements of the module docstring for one variant."""
    import rowbot_baselines
    from rowbot_env import metrics

    env = gym.make("RowBot/FigureEight-v0", dynamics=dynamics)
    start = time.perf_counter()
    controller = rowbot_baselines.make("nmpc", env, **gains)
    build = time.perf_counter() - start
    obs, _ = env.reset(seed=seed)
    wall, cpu, iters, errors = [], [], [], []
    for k in range(steps):
        start, start_cpu = time.perf_counter(), time.thread_time()
        action, _ = controller.predict(obs, episode_start=k == 0)
        wall.append(time.perf_counter() - start)
        cpu.append(time.thread_time() - start_cpu)
        iters.append(controller.last_stats.get("iter_count", np.nan))
        obs, _, terminated, truncated, _ = env.step(action)
        errors.append(float(np.hypot(*obs[:2])))
        if terminated or truncated:
            break
    env.close()
    return {"build_s": build, "median_ms": 1e3 * float(np.median(wall)),
            "p95_ms": 1e3 * float(np.percentile(wall, 95.0)),
            "cpu_median_ms": 1e3 * float(np.median(cpu)), "iterations": float(np.mean(iters)),
            "settled_cm": 100 * metrics.settled_rms(errors),
            "rms_cm": 100 * float(np.sqrt(np.mean(np.square(errors))))}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rowbot_scripts.nmpc_solvers",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=838, help="steps per run (default 838)")
    parser.add_argument("--seed", type=int, default=0, help="reset seed (default 0)")
    parser.add_argument("--dynamics", default="slow", help="dynamics preset (default slow)")
    parser.add_argument("--jit", action="store_true", help="also IPOPT with jit=True")
    args = parser.parse_args(argv)
    if args.steps < 1:
        parser.error(f"--steps must be an integer >= 1, got {args.steps}")
    from rowbot_agents.evaluation import check_dynamics

    try:
        check_dynamics(args.dynamics)
    except ValueError as err:
        parser.error(str(err))
    variants = {**VARIANTS, **(JIT_VARIANT if args.jit else {})}
    print(f"Figure eight, {args.dynamics}, seed {args.seed}, {args.steps} steps; load average "
          f"at start {', '.join(f'{v:.2f}' for v in os.getloadavg())}.\n")
    print("| solver | build [s] | median [ms] | p95 [ms] | CPU median [ms] | iterations | "
          "settled [cm] | RMS [cm] |\n|---|---|---|---|---|---|---|---|")
    for label, gains in variants.items():
        m = time_variant(gains, args.steps, args.seed, args.dynamics)
        print(f"| {label} | {m['build_s']:.2f} | {m['median_ms']:.2f} | {m['p95_ms']:.2f} | "
              f"{m['cpu_median_ms']:.2f} | {m['iterations']:.2f} | {m['settled_cm']:.5f} | "
              f"{m['rms_cm']:.3f} |", flush=True)
    print(f"\nLoad average at end {', '.join(f'{v:.2f}' for v in os.getloadavg())}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
