"""Tune the default gains of the paper's baselines (``baselines/``) by a small grid search.

Task: ``RowBot/FigureEight-v0`` (eq. 57) with ``dynamics="slow"`` (the Pioneer 3-DX
acceleration saturation of 0.3 m/s^2 and 1.745 rad/s^2, the paper's Fig. 8 a-h), started
on the reference (no start spread), one episode of two laps (838 steps). Objective: the
RMS tracking error over the whole episode. It is dominated by the start transient (the
robot starts at rest, the reference at 0.36 m/s, which the acceleration limit of
0.3 m/s^2 lets it reach only after 1.2 s: the error of the dynamic controllers grows to
~0.19 m), so the RMS over the second lap (the steady state, where adaptation shows) is
printed too; we do not tune on it alone because it rewards gains that make a large loop
at the start.

Gains are tied where the paper's structure is symmetric: ``k_x = k_y``, ``l_x = l_y``
(eq. 8), ``k_1 = k_2`` (eq. 19), unit-DC-gain reference models ``b_m = a_m``,
``d_m = c_m`` (eq. 38), ``gamma_2 = gamma_1``, ``gamma_4 = gamma_3`` (Table I) and
``beta = alpha`` (eq. 56). The adaptive dynamic controller starts from the paper's
theta_hat_0; the MRAC's gains start at eq. 42's values for that same prior (its default
``initial_gains=None``; the paper's start at 0.5 is ``rowbot_baselines.mrac.PAPER_START_GAINS``,
which the MRAC grid does not search: see ``baselines/mrac.py`` for why).

Usage::

    python scripts/tune_baselines.py            # the full grid (about 50 s)
    python scripts/tune_baselines.py --quick    # a coarse grid (a few seconds)
    python scripts/tune_baselines.py --controllers mrac --top 10 --dynamics fast

The column "TV lap 2" is the total variation of the command over the second lap
(``rowbot_env.metrics.total_variation``, m/s + rad/s): about 20 for a smooth tracker of
the figure eight, hundreds for a command that flips sign every period (a limit cycle
of the sampled loop, which the plant's lag hides from the tracking error).

The defaults in ``baselines/*.py`` carry the value this script measured for them. The
best grid point is not taken blindly. A default must also not chatter (TV lap 2 of a
smooth tracker), must not fail (lose the reference) from the starts of the default study
(``rowbot-compare``, seeds 0-9 with start spread) on the slow or the fast dynamics, and
the adaptive dynamic controller keeps the dynamic controller's gains (it is eq. 14 plus
the estimator), so only its ``gamma`` is its own. Each default's comment says where it
is not the best point and why.
"""

from __future__ import annotations

import argparse
import itertools
import math
import time
from collections.abc import Sequence
from typing import Any

if __package__ in (None, ""):  # run as a file (python scripts/tune_baselines.py): the installed module
    import runpy

    runpy.run_module("rowbot_scripts.tune_baselines", run_name="__main__", alter_sys=True)
    raise SystemExit(0)

import rowbot_baselines
from rowbot_agents.evaluation import run_episode
from rowbot_env.metrics import rms, total_variation

TIES: dict[str, tuple[str, ...]] = {
    "k": ("k_x", "k_y"),
    "l": ("l_x", "l_y"),
    "k_12": ("k_1", "k_2"),
    "ref_u": ("a_m", "b_m"),
    "ref_omega": ("c_m", "d_m"),
    "gamma_u": ("gamma_1", "gamma_2"),
    "gamma_omega": ("gamma_3", "gamma_4"),
    "leak": ("alpha", "beta"),
}
"""Grid axes that set several gains at once."""

FULL_GRIDS: dict[str, dict[str, Sequence[float]]] = {
    "kinematic": {"k": [0.05, 0.1, 0.2, 0.5, 1.0], "l": [0.05, 0.1, 0.2, 0.5]},
    "dynamic": {"k": [0.5, 1.0, 2.0, 3.0], "l": [0.1, 0.2, 0.5], "k_12": [2.0, 4.0, 8.0, 16.0]},
    "adaptive_dynamic": {"k": [0.5, 1.0, 2.0, 3.0], "l": [0.2, 0.5],
                         "k_12": [4.0, 8.0, 16.0], "gamma": [1.0, 2.0, 5.0, 10.0, 20.0]},
    # the designer's MRAC: gains start at eq. 42 for theta_hat_0 (the default
    # initial_gains=None), so each reference model comes with its own initial gains
    "mrac": {"k": [0.5, 1.0], "l": [0.1, 0.2], "ref_u": [4.0, 8.0, 10.0],
             "ref_omega": [4.0, 8.0], "gamma_u": [1.0, 5.0], "gamma_omega": [5.0],
             "leak": [0.001, 0.01]},
}
QUICK_GRIDS: dict[str, dict[str, Sequence[float]]] = {
    "kinematic": {"k": [0.1, 0.2, 0.5], "l": [0.05, 0.1]},
    "dynamic": {"k": [0.5, 1.0, 2.0], "l": [0.5], "k_12": [4.0, 8.0]},
    "adaptive_dynamic": {"k": [1.0], "l": [0.5], "k_12": [4.0, 8.0], "gamma": [1.0, 5.0, 20.0]},
    "mrac": {"k": [0.5, 1.0], "l": [0.2], "ref_u": [4.0, 8.0], "ref_omega": [8.0],
             "gamma_u": [5.0], "gamma_omega": [5.0], "leak": [0.01]},
}


def expand(point: dict[str, float]) -> dict[str, float]:
    """Grid point -> gains of ``rowbot_baselines.make`` (tied axes set all their gains)."""
    gains: dict[str, float] = {}
    for axis, value in point.items():
        for name in TIES.get(axis, (axis,)):
            gains[name] = value
    return gains


def evaluate(
    name: str, gains: dict[str, Any], dynamics: str | None = "slow"
) -> tuple[float, float, float]:
    """``(whole-episode RMS [m], second-lap RMS [m], second-lap command total variation)``
    of baseline ``name`` on the figure eight (two laps, started on the reference), run
    through the evaluation harness (``rowbot_agents.evaluation.run_episode``); ``inf`` if the
    episode terminated."""
    record = run_episode(lambda env: rowbot_baselines.make(name, env, **gains), "figure_eight",
                         dynamics=dynamics, name=name,
                         env_kwargs={"start_position_std": 0.0, "start_heading_std": 0.0})
    if record.terminated:
        return math.inf, math.inf, math.inf
    errors, commands = record.error[1:], record.command[1:]  # the samples after each step
    half = len(errors) // 2
    return rms(errors), rms(errors[half:]), total_variation(commands[half:])


def search(
    name: str, grid: dict[str, Sequence[float]], dynamics: str | None = "slow"
) -> list[tuple[float, float, float, dict]]:
    """Every point of ``grid`` with its scores (those of :func:`evaluate`), best (lowest
    episode RMS) first."""
    rows = []
    for values in itertools.product(*grid.values()):
        point = dict(zip(grid, values))
        rows.append((*evaluate(name, expand(point), dynamics), point))
    rows.sort(key=lambda row: (row[0], row[1]))
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="coarse grid (seconds)")
    parser.add_argument("--controllers", nargs="+", default=list(FULL_GRIDS),
                        choices=list(FULL_GRIDS), help="which baselines to tune")
    parser.add_argument("--top", type=int, default=5, help="rows shown per controller")
    parser.add_argument("--dynamics", default="slow", choices=["slow", "fast", "none"],
                        help="dynamics preset tuned on (default 'slow', as the defaults)")
    args = parser.parse_args(argv)
    dynamics = None if args.dynamics == "none" else args.dynamics
    grids = QUICK_GRIDS if args.quick else FULL_GRIDS
    for name in args.controllers:
        start = time.perf_counter()
        rows = search(name, grids[name], dynamics)
        axes = list(grids[name])
        print(f"\n## {name}: {len(rows)} points, {time.perf_counter() - start:.1f} s "
              f"(dynamics={dynamics!r}, RMS tracking error [m])\n")
        print("| " + " | ".join(axes) + " | RMS episode (objective) | RMS lap 2 | TV lap 2 |")
        print("|" + "---|" * (len(axes) + 3))
        for whole, lap2, tv2, point in rows[: args.top]:
            print("| " + " | ".join(f"{point[a]:g}" for a in axes)
                  + f" | {whole:.4f} | {lap2:.4f} | {tv2:.1f} |")
        best = expand(rows[0][-1])
        others = {dyn: evaluate(name, best, dyn) for dyn in (None, "slow", "fast")
                  if dyn != dynamics}
        print(f"\nbest: {best}; with these gains, RMS episode / lap 2 / TV lap 2: "
              + ", ".join(f"dynamics={dyn!r} {a:.4f} / {b:.4f} / {c:.1f}"
                          for dyn, (a, b, c) in others.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
