"""The learned agents in the study: user agents, plant sets and learning curves.

Used by ``rowbot-compare`` (:mod:`rowbot_scripts.compare`):

* :func:`user_agents`: ``--agent PATH.zip`` (repeatable) as controllers, loaded with
  ``rowbot_agents.load(path, trust=True)``: naming the file on the command line is the user's
  explicit choice to trust it;
* :func:`plant_table`: ``--plants held_out`` (or ``validation``) runs every controller on a
  fixed set of randomised plants (:mod:`rowbot_agents.plants`; the runs:
  :func:`rowbot_scripts.compare.study_runs`) instead of the nominal robot, and tabulates per policy and
  dynamics the median settled error, the time in the band, the runaways and the command
  total variation;
* :func:`learning_curve`: one figure per shipped agent, the median settled error on the
  validation plants of its task against training steps (from ``agents/pretrained/<name>_curve.npz``,
  written from the run's ``tracking.npz``), the baselines on the same plants as
  horizontal lines (their levels stored in the same file by ``rowbot_agents.ship``; ``python -m
  rowbot_agents.ship all --curve-levels`` recomputes them). Also ``python -m rowbot_scripts.agent_study --out DIR``.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a file (python scripts/agent_study.py): the installed module
    import runpy

    runpy.run_module("rowbot_scripts.agent_study", run_name="__main__", alter_sys=True)
    raise SystemExit(0)

import numpy as np

from rowbot_agents.plants import PLANT_SETS, plant_summary
from rowbot_agents.ship import baseline_levels

PLANT_CHOICES = ("nominal", *PLANT_SETS)


def user_agents(paths: Sequence[str]) -> dict[str, Callable[[Any], Any]]:
    """Policy factories for the user's own SB3 zips, by file stem (``ValueError`` for a
    missing file or a clash of names)."""
    import rowbot_agents

    found: dict[str, Callable[[Any], Any]] = {}
    for path in paths:
        p = Path(path)
        if not p.is_file() or p.suffix != ".zip":
            raise ValueError(f"--agent must name an existing SB3 .zip file, got {path!r}")
        name = f"user:{p.stem}"
        if name in found:
            raise ValueError(f"two --agent files are named {p.stem!r}; rename one")
        found[name] = lambda env, p=p: rowbot_agents.load(str(p), env, trust=True)
    return found


def plant_table(records: Sequence[Any], labels: Mapping[str, str],
                reference: str | None = None) -> str:
    """Markdown: per policy and dynamics, the plant-set metrics of
    :func:`rowbot_agents.plants.plant_summary`; with the runs of a ``reference`` policy
    among ``records``, also the median over the plants of each run's settled error and
    whole-run RMS over the reference's on the same plant (:func:`reference_ratios`), the
    reference's row first."""
    ratios = reference_ratios(records, reference) if reference is not None else {}
    name = labels.get(reference, reference) if reference is not None else ""
    extra = [f"settled ÷ {name}", f"RMS ÷ {name}"] if ratios else []
    lines = ["| dynamics | controller | plants | settled median [cm] | in ±2.5 cm [%] | "
             "runaways | TV median | RMS median [cm] |" + "".join(f" {h} |" for h in extra),
             "|" + "---|" * (8 + len(extra))]
    rows = sorted(plant_summary(records), key=lambda r: (r["dynamics"] == "all", r["dynamics"],
                                                         r["policy"] != reference))
    for r in rows:
        cells = ""
        if ratios:
            settled, rms = ratios.get((r["policy"], r["dynamics"]), (np.nan, np.nan))
            cells = f" {settled:.3g} | {rms:.3g} |"
        lines.append(f"| {r['dynamics']} | {labels.get(r['policy'], r['policy'])} | {r['n']} | "
                     f"{100 * r['settled_median']:.3f} | {100 * r['within_tol']:.1f} | "
                     f"{r['runaways']} | {r['tv_median']:.1f} | {100 * r['rms_median']:.2f} |"
                     + cells)
    return "\n".join(lines)


def reference_ratios(records: Sequence[Any], reference: str
                     ) -> dict[tuple[str, str], tuple[float, float]]:
    """Per ``(policy, dynamics)`` (and ``"all"``): the medians over the plants of
    ``settled_rms / settled_rms of reference`` and ``rms_error / rms_error of reference``
    on the same plant (``config["plant"]``) and task; empty without reference runs."""
    refs = {(r.task, r.config["plant"]): r.metrics for r in records if r.policy == reference}
    per: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for r in records:
        ref = refs.get((r.task, r.config["plant"]))
        if ref is None:
            continue
        pair = tuple(r.metrics[m] / ref[m] if ref[m] else np.nan
                     for m in ("settled_rms", "rms_error"))
        for dyn in (r.dynamics, "all"):
            per.setdefault((r.policy, dyn), []).append(pair)
    return {key: (float(np.median([p[0] for p in v])), float(np.median([p[1] for p in v])))
            for key, v in per.items()}


LEVEL_LABELS = {"kinematic": "kinematic", "dynamic": "dynamic (θ̂0)",
                "adaptive_dynamic": "adaptive dynamic", "mrac": "MRAC",
                "pure_pursuit": "pure pursuit"}


def _plain_log_axis(ax: Any) -> None:
    """Label a logarithmic y axis at 1, 2, 5 × 10^k with plain numbers."""
    from matplotlib.ticker import FuncFormatter, LogLocator

    plain = FuncFormatter(lambda v, _: f"{v:g}")
    ax.yaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(plain)
    ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: ""))


def learning_curve(name: str, out: Path, levels: Mapping[str, float] | None = None,
                   task: str = "figure_eight", directory: Path | None = None) -> Path | None:
    """The learning-curve figure of the shipped agent ``name`` (``None`` without a curve),
    trained on ``task``, with the baselines' ``levels`` on the same validation plants
    (default: those stored in the curve file by ``rowbot_agents.ship``, else computed).

    The median over the validation plants of the settled tracking RMS to h_d(t) against
    training steps, log axis labelled at 1, 2, 5; evaluations where runs ended early
    (a runaway: off the field or past ``max_error``; a finished field is none) are
    crossed, with their count where it changes. A row-crop curve that recorded them
    (``lateral_rms``, ``weeds_treated``: what the study's table ranks by) gets two more
    panels: the weeds treated and the lateral RMS inside the rows."""
    from rowbot_agents.pretrained import DIRECTORY

    path = (directory or DIRECTORY) / f"{name}_curve.npz"
    if not path.exists():
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = np.load(path)
    if levels is None:
        levels = (dict(zip(data["baseline_names"].tolist(), data["baseline_levels"].tolist()))
                  if "baseline_levels" in data else baseline_levels(task))
    steps = data["timesteps"]
    n_plants = len(data["settled_rms"][0])
    rowcrop = "weeds_treated" in data
    fig, axes = plt.subplots(3 if rowcrop else 1, 1, figsize=(8.4, 8.4 if rowcrop else 4.2),
                             sharex=True, squeeze=False, layout="constrained")
    ax = axes[0, 0]
    median = np.median(data["settled_rms"], axis=1)
    ax.semilogy(steps, 100 * median, "o-", color="k", label=f"{name} (median)")
    runaway = data["runaways"] > 0
    if runaway.any():
        ax.semilogy(steps[runaway], 100 * median[runaway], "x", color="r", ms=9,
                    label=f"evaluation with runs ended early (of {n_plants})")
        previous = None
        for x, y, count in zip(steps[runaway], median[runaway], data["runaways"][runaway]):
            if count != previous:
                ax.annotate(f"{count}/{n_plants}", (x, 100 * y), xytext=(0, 7),
                            textcoords="offset points", ha="center", fontsize=7, color="r")
            previous = count
    for (baseline, level), color in zip(levels.items(), plt.cm.tab10.colors):
        ax.axhline(100 * level, ls="--", color=color, label=LEVEL_LABELS.get(baseline, baseline))
    low, high = ax.get_ylim()
    ax.set_ylim(low, high * 1.5)  # room for the counts above the top points
    ax.set_ylabel("median settled tracking\nRMS to h_d(t) [cm]")
    _plain_log_axis(ax)
    ax.grid(True, which="major", alpha=0.3)
    ax.legend(fontsize=7, loc="upper right", ncol=2)
    title = f"{name}: learning curve on {n_plants} validation plants, {task}"
    if task == "row_crop" and not rowcrop:
        title += ("\n(this curve recorded the tracking RMS only; the study's table ranks by "
                  "weeds treated and lateral error)")
    if rowcrop:
        weeds = 100 * np.median(data["weeds_treated"], axis=1)
        lateral = 100 * np.median(data["lateral_rms"], axis=1)
        axes[1, 0].plot(steps, weeds, "o-", color="forestgreen")
        axes[1, 0].set_ylabel("median weeds\ntreated [%]")
        axes[1, 0].set_ylim(0, 105)
        axes[2, 0].semilogy(steps, lateral, "o-", color="tab:blue")
        axes[2, 0].set_ylabel("median lateral RMS\nin the rows [cm]")
        _plain_log_axis(axes[2, 0])
        for a in axes[1:, 0]:
            a.grid(True, alpha=0.3)
    axes[-1, 0].set_xlabel("training steps")
    fig.suptitle(title, fontsize=10)
    out.mkdir(parents=True, exist_ok=True)
    target = out / f"learning_{name}.png"
    fig.savefig(target, dpi=110, metadata={"Software": None})
    plt.close(fig)
    return target


def learning_curves(out: Path, names: Sequence[str] | None = None) -> list[Path]:
    """One learning-curve figure per shipped agent (of ``names``, default all) in ``out``."""
    from rowbot_agents.pretrained import available

    names = [n for n in (available() if names is None else names) if n in available()]
    if not names:
        return []
    from rowbot_agents.ship import task_of

    return [p for p in (learning_curve(n, out, None, task_of(n)) for n in names)
            if p is not None]


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m rowbot_scripts.agent_study",
                                description="learning-curve figures of the shipped agents")
    p.add_argument("--out", default="results", help="output folder (default results/)")
    args = p.parse_args(argv)
    for path in learning_curves(Path(args.out)):
        print(f"Wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
