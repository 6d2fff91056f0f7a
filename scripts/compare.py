"""rowbot-compare: the paper's comparison study (Fig. 8) in one command.

Runs every paper baseline (kinematic, dynamic with θ̂0, dynamic with the true θ,
adaptive dynamic, MRAC) and every shipped learned agent on each task, under the slow
and the fast dynamics, over several seeds, all through one evaluation harness
(:mod:`agents.evaluation`). Writes to ``--out`` (default ``results/``):

* ``table.md``, ``table.csv``: one row per task, dynamics and controller, every metric of
  :mod:`rowbot_env.metrics` as mean ± std over the seeds; ``runs.csv``: one row per run;
* ``results.json``: the settings, the rows, the runs and the findings;
* ``fig8_<task>.png`` (paths and tracking error of each controller), ``fig6_<task>.png``
  (θ̂ of the adaptive dynamic controller, true θ dashed), ``fig5_<task>.png`` (MRAC
  gains), ``fig7_<task>.png`` (commands of MRAC and adaptive dynamic).

``--plants held_out`` (or ``validation``) runs every controller on a fixed set of
randomised plants instead (:mod:`agents.plants`; one table per plant set, no θ̂ table or
findings), and ``--agent PATH.zip`` (repeatable) adds a user's own SB3 model, loaded
because the user named it. With shipped agents in the run, ``learning_<name>.png`` is
each one's learning curve (:mod:`scripts.agent_study`).

It prints the table and a "Findings" section: each of the paper's findings checked
against the table. Everything but the wall time is deterministic: the same command gives
the same table.

Usage: ``rowbot-compare``, ``python -m scripts.compare`` or ``python scripts/compare.py``
(``--help`` for the options).
"""

from __future__ import annotations

import argparse
import csv
import importlib
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a file: python scripts/compare.py
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np

from agents.evaluation import (
    EpisodeRecord,
    PolicySpec,
    aggregate,
    available_tasks,
    check_dynamics,
    evaluate,
    resolve_task,
)
from rowbot_env import metrics as M
from scripts.agent_study import PLANT_CHOICES, learning_curves, plant_records, plant_table, \
    user_agents

# ------------------------------------------------------------------- controllers
MRAC_GAINS = ("k_u", "l_u", "k_omega", "l_omega")


def _baseline(name: str, **gains: Any) -> Callable[[Any], Any]:
    def factory(env: Any) -> Any:
        import baselines

        return baselines.make(name, env, **gains)

    factory.__name__ = name
    return factory


def _known_model(env: Any) -> Any:
    """The dynamic controller given the true θ of the environment (the reference case)."""
    import baselines

    return baselines.make("dynamic", env, theta_hat=env.unwrapped.config["theta"])


@dataclass(frozen=True)
class Controller:
    """One entry of the study: a policy factory with a label and recorders."""

    name: str
    label: str
    factory: Callable[[Any], Any]
    recorders: Mapping[str, Callable[[Any], Any]] = field(default_factory=dict)
    description: str = ""

    def spec(self) -> PolicySpec:
        return PolicySpec(self.name, self.factory, self.recorders)


def _attribute(name: str) -> Callable[[Any], Any]:
    return lambda policy: getattr(policy, name)


BASELINES: dict[str, Controller] = {c.name: c for c in (
    Controller("kinematic", "kinematic", _baseline("kinematic"),
               description="inverse-kinematics tracking controller, eq. 8"),
    Controller("dynamic", "dynamic (θ̂0)", _baseline("dynamic"),
               description="dynamic controller, eq. 14, with the paper's θ̂0"),
    Controller("dynamic_true_theta", "dynamic (true θ)", _known_model,
               description="dynamic controller given the true θ (known-model reference)"),
    Controller("adaptive_dynamic", "adaptive dynamic", _baseline("adaptive_dynamic"),
               {"theta_hat": _attribute("theta_hat")},
               description="dynamic controller with on-line estimation of θ, eq. 36"),
    Controller("mrac", "MRAC", _baseline("mrac"),
               {g: _attribute(g) for g in MRAC_GAINS},
               description="direct model reference adaptive controller, Table I"),
)}
ROLES = {"kinematic": "kinematic", "dynamic": "dynamic", "dynamic_true": "dynamic_true_theta",
         "adaptive": "adaptive_dynamic", "mrac": "mrac"}
"""Which controllers the findings compare."""


def learned_agents() -> tuple[dict[str, Controller], str]:
    """The shipped learned agents, from ``agents.pretrained.available()`` if that exists
    (a mapping name -> policy or factory, or names loaded with
    ``agents.pretrained.load(name, env=env)``), and a sentence saying what was found."""
    try:
        pretrained = importlib.import_module("agents.pretrained")
    except ModuleNotFoundError as err:
        if err.name not in ("agents.pretrained",):
            raise
        return {}, "Learned agents: none shipped (there is no agents.pretrained registry yet)."
    available = getattr(pretrained, "available", None)
    if available is None:
        return {}, "Learned agents: none (agents.pretrained has no available() function)."
    found = available()
    if isinstance(found, Mapping):
        entries = dict(found)
    else:
        entries = {n: (lambda env, n=n: pretrained.load(n, env=env)) for n in found}
    agents = {name: Controller(name, name, policy, description="learned agent")
              for name, policy in entries.items()}
    if not agents:
        return {}, "Learned agents: none shipped (agents.pretrained.available() is empty)."
    return agents, f"Learned agents: {', '.join(agents)} (from agents.pretrained.available())."


# ---------------------------------------------------------------------- settings
DEFAULT_SEEDS = tuple(range(10))
QUICK_SEEDS = (0, 1)
QUICK_DURATION_S = 10.0
DEFAULT_DYNAMICS = ("slow", "fast")


def build_parser(controllers: Sequence[str], tasks: Sequence[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rowbot-compare",
        description=(
            "The paper's comparison study: run every controller on each task under the "
            "slow and fast dynamics over several seeds through one evaluation harness; "
            "write a Markdown/CSV/JSON table (mean ± std over seeds) and figures like the "
            "paper's Figs. 5-8 to --out, and check the paper's findings against the table."),
        epilog=("Controllers: " + ", ".join(controllers) + ". Tasks: " + ", ".join(tasks)
                + ". Dynamics presets: slow, fast, paper (no acceleration limit). "
                "Example: rowbot-compare --quick --out /tmp/cmp"),
    )
    parser.add_argument("--out", default="results", metavar="DIR",
                        help="folder for the table, JSON and figures (default: results/)")
    parser.add_argument("--quick", action="store_true",
                        help=f"small setting for smoke tests: seeds {list(QUICK_SEEDS)}, "
                             f"{QUICK_DURATION_S:g} s per run (explicit --seeds/--duration "
                             f"still win)")
    parser.add_argument("--tasks", nargs="+", metavar="TASK",
                        help="tasks to run (default: every registered task)")
    parser.add_argument("--controllers", nargs="+", metavar="NAME",
                        help="controllers to run (default: all baselines and learned agents)")
    parser.add_argument("--dynamics", nargs="+", metavar="PRESET",
                        help=f"dynamics presets (default: {' '.join(DEFAULT_DYNAMICS)})")
    parser.add_argument("--seeds", nargs="+", type=int, metavar="SEED",
                        help=f"seeds of the starts (default: {' '.join(map(str, DEFAULT_SEEDS))})")
    parser.add_argument("--duration", type=float, metavar="SECONDS",
                        help="length of each run [s] (default: the task's episode length, "
                             "two laps of the figure eight = 41.9 s)")
    parser.add_argument("--tolerance", type=float, default=M.DEFAULT_TOLERANCE_M,
                        metavar="METRES",
                        help="half-width of the tolerance band (default: 0.025 m, the nozzle "
                             "margin of the row-crop task)")
    parser.add_argument("--agent", action="append", default=[], metavar="PATH.zip",
                        help="add your own SB3 model to the study (repeatable). Loading it "
                             "unpickles it, which can run code: name only files you trust")
    parser.add_argument("--plants", default="nominal", choices=PLANT_CHOICES,
                        help="nominal (the task's robot, over --seeds; default) or a fixed "
                             "set of randomised plants (held_out: 60, the test set)")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    return parser


def _pick(parser: argparse.ArgumentParser, kind: str, asked: Sequence[str] | None,
          valid: Sequence[str]) -> list[str]:
    if not asked:
        return list(valid)
    unknown = [a for a in asked if a not in valid]
    if unknown:
        parser.error(f"unknown {kind} {', '.join(map(repr, unknown))}; valid {kind}: "
                     f"{', '.join(valid)}")
    return list(dict.fromkeys(asked))


@dataclass(frozen=True)
class Settings:
    tasks: list[str]
    controllers: list[str]
    dynamics: list[str]
    seeds: list[int]
    duration: float | None
    tolerance: float
    out: str
    figures: bool
    quick: bool


def parse_settings(argv: Sequence[str] | None, controllers: Mapping[str, Controller]
                   ) -> tuple[Settings, argparse.Namespace]:
    tasks = list(available_tasks())
    parser = build_parser(list(controllers), tasks)
    args = parser.parse_args(argv)
    task_names = []
    for t in args.tasks or tasks:
        try:
            task_names.append(resolve_task(t)[0])
        except ValueError as err:
            parser.error(str(err))
    dynamics = args.dynamics or list(DEFAULT_DYNAMICS)
    for d in dynamics:
        try:
            check_dynamics(d)
        except ValueError as err:
            parser.error(str(err))
    duration = args.duration if args.duration is not None else (
        QUICK_DURATION_S if args.quick else None)
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        parser.error(f"--duration must be a positive number of seconds, got {duration!r}")
    if not (math.isfinite(args.tolerance) and args.tolerance >= 0):
        parser.error(f"--tolerance must be a distance >= 0 in metres, got {args.tolerance!r}")
    seeds = args.seeds if args.seeds else list(QUICK_SEEDS if args.quick else DEFAULT_SEEDS)
    settings = Settings(
        tasks=list(dict.fromkeys(task_names)),
        controllers=_pick(parser, "controllers", args.controllers, list(controllers)),
        dynamics=list(dict.fromkeys(dynamics)),
        seeds=list(dict.fromkeys(seeds)),
        duration=duration,
        tolerance=float(args.tolerance),
        out=args.out,
        figures=not args.no_figures,
        quick=bool(args.quick),
    )
    return settings, args


# ------------------------------------------------------------------------ tables
def add_theta_metrics(record: EpisodeRecord) -> None:
    """For a run that recorded ``theta_hat``: the relative parameter error
    ||θ̂ - θ|| / ||θ|| at the first and the last step (``theta_err_start``/``_final``) and
    each parameter's final relative error |θ̂_i - θ_i| / |θ_i| (``theta{i}_err``)."""
    if "theta_hat" not in record.internals:
        return
    theta = np.asarray(record.theta)
    hat = np.asarray(record.internals["theta_hat"], dtype=np.float64).reshape(-1, theta.size)
    rel = np.linalg.norm(hat - theta, axis=1) / np.linalg.norm(theta)
    record.metrics["theta_err_start"] = float(rel[0])
    record.metrics["theta_err_final"] = float(rel[-1])
    for i, (h, t) in enumerate(zip(hat[-1], theta), start=1):
        record.metrics[f"theta{i}_err"] = float(abs(h - t) / abs(t)) if t else float(abs(h))


# (metric, header, scale, digits) of the Markdown table; the CSV has every metric in SI.
TABLE_COLUMNS = (
    ("rms_error", "RMS [cm]", 100.0, 2),
    ("max_error", "max [cm]", 100.0, 1),
    ("settled_rms", "settled RMS [cm]", 100.0, 2),
    ("settled_rms_median", "settled median [cm]", 100.0, 2),
    ("within_tol", "in band [%]", 100.0, 0),
    ("iae", "IAE [m s]", 1.0, 3),
    ("itae", "ITAE [m s²]", 1.0, 2),
    ("effort", "effort", 1.0, 2),
    ("smoothness", "TV", 1.0, 2),
    ("theta_err_final", "θ̂ err", 1.0, 3),
)


def _pm(row: Mapping[str, Any], metric: str, scale: float, digits: int) -> str:
    if metric not in row:
        return "–"
    if f"{metric}_std" not in row:  # a median
        return f"{row[metric] * scale:.{digits}f}"
    return f"{row[metric] * scale:.{digits}f} ± {row[f'{metric}_std'] * scale:.{digits}f}"


def markdown_table(rows: Sequence[Mapping[str, Any]], labels: Mapping[str, str]) -> str:
    header = ["task", "dynamics", "controller"] + [h for _, h, _, _ in TABLE_COLUMNS] + ["failed"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in rows:
        cells = [r["task"], str(r["dynamics"]), labels.get(r["policy"], r["policy"])]
        cells += [_pm(r, m, s, d) for m, _, s, d in TABLE_COLUMNS]
        cells.append(f"{round(r['failed'] * r['n'])}/{r['n']}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def theta_table(records: Sequence[EpisodeRecord], labels: Mapping[str, str]) -> str:
    """Final θ̂ (mean ± std over seeds) of every controller that recorded it."""
    groups: dict[tuple, list[EpisodeRecord]] = {}
    for r in records:
        if "theta_hat" in r.internals:
            groups.setdefault(r.key, []).append(r)
    if not groups:
        return ""
    lines = ["| task | dynamics | controller | " + " | ".join(f"θ̂{i}" for i in range(1, 7))
             + " |", "|" + "---|" * 9]
    for (task, dyn, policy), group in groups.items():
        final = np.array([np.reshape(r.internals["theta_hat"][-1], -1) for r in group])
        cells = [f"{m:.3f} ± {s:.3f}" for m, s in zip(final.mean(0), final.std(0))]
        lines.append(f"| {task} | {dyn} | {labels.get(policy, policy)} | " + " | ".join(cells)
                     + " |")
    theta = group[0].theta
    lines.append("| | | **true θ** | " + " | ".join(f"{v:.3f}" for v in theta) + " |")
    return "\n".join(lines)


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    columns = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (" ".join(map(str, v)) if isinstance(v, list) else v)
                             for k, v in r.items()})


def run_rows(records: Sequence[EpisodeRecord]) -> list[dict[str, Any]]:
    return [{"task": r.task, "dynamics": r.dynamics, "policy": r.policy, "seed": r.seed,
             "steps": r.steps, "duration_s": r.steps * r.dt, "terminated": r.terminated,
             **r.metrics} for r in records]


# ----------------------------------------------------------------------- figures
def write_figures(records: Sequence[EpisodeRecord], settings: Settings,
                  labels: Mapping[str, str], out: Path) -> list[Path]:
    from scripts import figures  # matplotlib is imported here only

    written: list[Path] = []
    for task in settings.tasks:
        recs = [r for r in records if r.task == task]
        made = [
            figures.fig8_comparison(recs, labels, out / f"fig8_{task}.png"),
            figures.fig6_theta_hat(recs, ROLES["adaptive"], out / f"fig6_{task}.png",
                                   labels.get(ROLES["adaptive"])),
            figures.fig5_mrac_gains(recs, ROLES["mrac"], out / f"fig5_{task}.png",
                                    labels.get(ROLES["mrac"])),
            figures.fig7_commands(recs, [ROLES["mrac"], ROLES["adaptive"]], labels,
                                  out / f"fig7_{task}.png",
                                  dynamics="slow" if "slow" in settings.dynamics
                                  else settings.dynamics[0]),
        ]
        written += [p for p in made if p is not None]
    return written


def machine() -> str:
    return (f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()} "
            f"{platform.release()}, Python {platform.python_version()}, NumPy {np.__version__}")


# -------------------------------------------------------------------------- main
def main(argv: Sequence[str] | None = None) -> int:
    started = time.perf_counter()
    agents, agents_note = learned_agents()
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--agent", action="append", default=[])
    try:
        users = user_agents(pre.parse_known_args(argv)[0].agent)
    except ValueError as err:
        build_parser([], []).error(str(err))
    agents.update({n: Controller(n, n, f, description="user's agent") for n, f in users.items()})
    controllers = {**BASELINES, **agents}
    settings, args = parse_settings(argv, controllers)
    labels = {name: c.label for name, c in controllers.items()}
    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)

    policies = {name: controllers[name].spec() for name in settings.controllers}
    n_runs = len(settings.tasks) * len(settings.dynamics) * len(policies) * len(settings.seeds)
    from tqdm import tqdm

    with tqdm(total=n_runs, desc="runs", unit="run", file=sys.stderr,
              disable=args.no_progress) as bar:
        def progress(record: EpisodeRecord) -> None:
            bar.set_postfix_str(f"{record.task}/{record.dynamics}/{record.policy}/{record.seed}",
                                refresh=False)
            bar.update(1)

        if args.plants == "nominal":
            records = evaluate(policies, settings.tasks, settings.dynamics, settings.seeds,
                               settings.duration, tolerance=settings.tolerance,
                               progress=progress)
        else:  # one run per plant of the set; --seeds and --dynamics do not apply
            from agents.plants import plant_set

            n_runs = len(settings.tasks) * len(policies) * len(plant_set(args.plants))
            bar.reset(total=n_runs)
            records = plant_records(policies, settings.tasks, args.plants, settings.duration,
                                    settings.tolerance, progress)
    for r in records:
        add_theta_metrics(r)
    rows = aggregate(records)

    from scripts.findings import check_findings, findings_markdown

    sections = [f"# Comparison study ({'quick' if settings.quick else 'default'} setting)", "",
                f"Seeds {settings.seeds}; dynamics {settings.dynamics}; run length "
                + (f"{settings.duration:g} s" if settings.duration else "two laps (41.9 s)")
                + f"; tolerance band ±{100 * settings.tolerance:g} cm. Mean ± std over seeds "
                "(settled median: the median over seeds; the findings compare it).",
                "", agents_note, "", markdown_table(rows, labels)]
    if args.plants != "nominal":
        sections[2] = (f"Plant set {args.plants!r} (agents.plants.plant_set): "
                       f"{len({r.config['plant'] for r in records})} randomised plants, each "
                       "with its own start; run length "
                       + (f"{settings.duration:g} s." if settings.duration else "two laps."))
        sections += ["", f"Per plant set ({args.plants}):", "", plant_table(records, labels)]
    nominal = args.plants == "nominal"  # θ̂ and the paper's findings are about one robot
    thetas = theta_table(records, labels) if nominal else ""
    if thetas:
        sections += ["", "Final θ̂ of the adaptive controllers:", "", thetas]
    findings: dict[str, list[dict[str, Any]]] = {}
    sections += ["", "## Findings", ""] if nominal else []
    for task in settings.tasks if nominal else []:
        task_rows = [r for r in rows if r["task"] == task]
        found = check_findings(task_rows, ROLES)
        findings[task] = [asdict(f) for f in found]
        sections += [findings_markdown(task, found), ""]
    report = "\n".join(sections).rstrip() + "\n"

    (out / "table.md").write_text(report)
    write_csv(out / "table.csv", rows)
    write_csv(out / "runs.csv", run_rows(records))
    (out / "results.json").write_text(json.dumps({
        # no output folder or wall time here: the same study gives the same file
        "settings": {k: v for k, v in asdict(settings).items() if k != "out"}, "rows": rows, "runs": run_rows(records),
        "findings": findings, "metrics": {k: {"unit": u, "formula": f}
                                          for k, (u, f) in M.METRIC_INFO.items()},
    }, indent=1, default=str) + "\n")
    figures = write_figures(records, settings, labels, out) \
        if settings.figures and args.plants == "nominal" else []
    if settings.figures and set(agents) & set(settings.controllers):
        figures += learning_curves(out, [n for n in settings.controllers if n in agents])

    print(report)
    print("Wrote " + ", ".join(str(p) for p in
                               [out / "table.md", out / "table.csv", out / "runs.csv",
                                out / "results.json", *figures]))
    print(f"{n_runs} runs in {time.perf_counter() - started:.1f} s wall time on {machine()}.")
    return 0


if __name__ == "__main__":
    sys.exit(main())
