"""Ship a trained agent: export it from its run folder and write its model card.

``python -m rowbot_agents.ship NAME RUN_DIR [--into DIR]`` exports the run's best model
(chosen on the validation plants) to ``DIR/NAME.{zip,npz,json}`` (default ``shipped/`` in
the current folder: a user's agent does not join the installed package's
``rowbot_agents/pretrained``, which only ``--into`` names; ``rowbot-compare --agent
DIR/NAME.zip`` runs it), evaluates it with
:mod:`rowbot_agents.evaluation` and writes the model card. A figure-eight agent is evaluated on
the nominal plant (slow and fast dynamics, seeds 0-4) and on the held-out plant set
(:func:`rowbot_agents.plants.plant_set`); a row-crop agent on the default field (the task's
slow dynamics, seeds 0-4; each seed draws its own realities: tank, drift, slip, bumps,
RTK-GNSS errors, weeds), with the row-crop metrics, and on the held-out fields and plants
(:func:`rowbot_agents.field_sets.field_set`, per case group; an agent of -v0 on -v0,
else on -v1). The card (``NAME.json`` and
``NAME.md``) holds the config, timesteps, seed, wall time and machine,
the evaluation, and the commands that reproduce it.

``python -m rowbot_agents.ship NAME --evaluate-only [--quick]`` re-evaluates a shipped agent
and prints the card's evaluation (``--quick``: the short check stored in the card, the
one the tests rerun). ``python -m rowbot_agents.ship NAME --update-card`` rewrites a shipped
agent's card with a new evaluation (the model unchanged).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .evaluation import aggregate, evaluate
from .field_sets import evaluate_fields, field_set, field_summary, field_tables
from .plants import evaluate_plants, plant_set, plant_summary
from .pretrained import DIRECTORY

NOMINAL_SEEDS = tuple(range(5))
QUICK = {"plants": 2, "duration": 10.0, "seeds": (0,)}
"""The short check of a card: the first 2 held-out plants and seed 0 nominal, 10 s."""
ROW_CROP_TASK = "row_crop"
ROW_CROP_KEEP = ("dynamics", "n", "weeds_treated", "weeds_treated_std", "lateral_rms_median",
                 "lateral_p95_median", "crop_damage", "finished", "failed",
                 "smoothness_median")
"""The row-crop card's columns (of :func:`rowbot_agents.evaluation.aggregate`)."""


def is_row_crop(task: str) -> bool:
    """Whether the task name is the row crop's, of any version (``row_crop``,
    ``row_crop_v1``)."""
    return task == ROW_CROP_TASK or task.startswith(f"{ROW_CROP_TASK}_v")


def task_of(name: str, directory: Path = DIRECTORY) -> str:
    """The task name (``figure_eight``, ``row_crop``) of the shipped agent ``name``, from
    the environment id in its card's pipeline."""
    from .evaluation import resolve_task

    from .policy import read_card

    card = read_card(directory / f"{name}.json")  # an error naming a damaged card
    return resolve_task(card["pipeline"]["env_id"])[0]


def evaluation(name: str, quick: bool = False, directory: Path = DIRECTORY) -> dict[str, Any]:
    """The card's evaluation of the agent ``name`` of ``directory``; ``quick`` for the
    short check. A figure-eight agent: ``nominal`` rows of
    :func:`rowbot_agents.evaluation.aggregate` (slow, fast) and ``held_out`` rows of
    :func:`rowbot_agents.plants.plant_summary`. A row-crop agent: ``task`` and ``row_crop`` rows
    (:data:`ROW_CROP_KEEP`) on the default field, and ``held_out`` rows of
    :func:`rowbot_agents.field_sets.field_summary` on :func:`held_out_fields`."""
    from .policy import load_shipped

    def factory(env: Any) -> Any:
        return load_shipped(directory, name, env)

    seeds = QUICK["seeds"] if quick else NOMINAL_SEEDS
    duration = QUICK["duration"] if quick else None
    task = task_of(name, directory)
    if is_row_crop(task):
        rows = aggregate(evaluate({name: factory}, tasks=(task,), dynamics=("slow",),
                                  seeds=seeds, duration=duration))
        cases = held_out_fields(quick)
        held = field_summary(evaluate_fields({name: factory}, cases, {name: task},
                                             duration=duration), cases)
        return {"task": task,
                "row_crop": [{k: r[k] for k in ROW_CROP_KEEP} for r in rows],
                "setting": {"seeds": list(seeds), "duration_s": duration,
                            "field": "the default field (rowbot_env.rowcrop_config())"},
                "held_out": held,
                "held_out_setting": {"cases": [c.seed for c in cases], "duration_s": duration,
                                     "set": "rowbot_agents.field_sets.field_set('held_out')"}}
    plants = plant_set("held_out")[: QUICK["plants"]] if quick else "held_out"
    # on the agent's own id (-v0 or -v1: the observation it was trained on)
    nominal = aggregate(evaluate({name: factory}, tasks=(task,), dynamics=("slow", "fast"),
                                 seeds=seeds, duration=duration))
    keep = ("dynamics", "n", "settled_rms_median", "within_tol", "smoothness_median",
            "rms_error_median", "failed")
    return {
        "nominal": [{k: r[k] for k in keep} for r in nominal],
        "held_out": plant_summary(evaluate_plants({name: factory}, plants, task,
                                                  duration=duration)),
        "setting": {"nominal_seeds": list(seeds), "duration_s": duration,
                    "held_out_plants": QUICK["plants"] if quick else len(plant_set("held_out"))},
    }


def held_out_fields(quick: bool = False) -> list[Any]:
    """The held-out row-crop cases of a card: all of
    :func:`rowbot_agents.field_sets.field_set` ``("held_out")``, or its first case of each
    group for the short check."""
    cases = field_set("held_out")
    return [c for k, c in enumerate(cases) if k == 0 or c.group != cases[k - 1].group] \
        if quick else cases


def _cm(value: float) -> str:
    return f"{100 * value:.3f}"


def card_markdown(name: str, card: Mapping[str, Any]) -> str:
    t, e = card["training"], card["evaluation"]
    lines = [f"# Model card: {name}", "", card.get("description", ""), "",
             f"* algorithm: {t['algo'].upper()}, policy {t['hyperparams']['policy']}, "
             f"task {t['env_id']}", f"* pipeline: {json.dumps(card['pipeline'])}",
             f"* seed {t['seed']}; trained {t['timesteps']} steps; shipped checkpoint at "
             f"{t['selected_timesteps']} steps (best on the validation plants)",
             f"* wall time {t['wall_seconds']:.0f} s on {t['machine']} "
             f"(torch threads {t['torch_threads']}; the machine was shared)",
             "", "Reproduce:", "", "```bash", *card["commands"], "```", "",
             "Config (RL Baselines3 Zoo format):", "", "```json",
             json.dumps(t["hyperparams"], indent=1), "```", "",
             "## Evaluation", ""]
    if is_row_crop(e.get("task", "")):
        return "\n".join(lines + _rowcrop_lines(e))
    lines += ["Nominal plant (paper θ), seeds "
             f"{e['setting']['nominal_seeds']}:", "",
             "| dynamics | settled median [cm] | in ±2.5 cm [%] | TV median | runaways |",
             "|---|---|---|---|---|"]
    for r in e["nominal"]:
        lines.append(f"| {r['dynamics']} | {_cm(r['settled_rms_median'])} | "
                     f"{100 * r['within_tol']:.1f} | {r['smoothness_median']:.1f} | "
                     f"{round(r['failed'] * r['n'])}/{r['n']} |")
    lines += ["", f"Held-out plants ({e['setting']['held_out_plants']}, rowbot_agents.plants."
              "plant_set('held_out')):", "",
              "| dynamics | settled median [cm] | in ±2.5 cm [%] | TV median | runaways |",
              "|---|---|---|---|---|"]
    for r in e["held_out"]:
        lines.append(f"| {r['dynamics']} | {_cm(r['settled_median'])} | "
                     f"{100 * r['within_tol']:.1f} | {r['tv_median']:.1f} | "
                     f"{r['runaways']}/{r['n']} |")
    lines += ["", "Load only files you trust: an SB3 zip is unpickled when loaded.", ""]
    return "\n".join(lines)


def _rowcrop_lines(e: Mapping[str, Any]) -> list[str]:
    lines = [f"Row crop, {e['setting']['field']}, seeds {e['setting']['seeds']} (each seed "
             "draws its own realities and weeds):", "",
             "| dynamics | weeds treated [%] | lateral RMS median [cm] | lateral p95 median "
             "[cm] | wheels in a row | finished | runaways | TV median |",
             "|---|---|---|---|---|---|---|---|"]
    for r in e["row_crop"]:
        lines.append(f"| {r['dynamics']} | {100 * r['weeds_treated']:.1f} | "
                     f"{_cm(r['lateral_rms_median'])} | {_cm(r['lateral_p95_median'])} | "
                     f"{r['crop_damage']:.1f} | {round(r['finished'] * r['n'])}/{r['n']} | "
                     f"{round(r['failed'] * r['n'])}/{r['n']} | {r['smoothness_median']:.1f} |")
    if "held_out" in e:
        seeds = set(e["held_out_setting"]["cases"])
        cases = [c for c in field_set("held_out") if c.seed in seeds]
        length = e["held_out_setting"]["duration_s"]
        lines += ["", f"Held-out fields and plants ({len(cases)} cases of "
                  f"{e['held_out_setting']['set']}, used by no training or validation run; "
                  + (f"{length:g} s per run" if length else "each field to the route's end")
                  + "; docs/learned_agents.md, 'The row-crop protocol'):", "",
                  field_tables(e["held_out"], cases, level="###").rstrip()]
    return lines + ["", "A runaway is a run ended early (off the field or the error past "
                    "max_error); a finished run drove the whole route.", "",
                    "Load only files you trust: an SB3 zip is unpickled when loaded.", ""]


BASELINE_LEVEL_NAMES = ("kinematic", "dynamic", "adaptive_dynamic", "mrac", "pure_pursuit")


def baseline_levels(task: str = "figure_eight",
                    names: Sequence[str] = BASELINE_LEVEL_NAMES) -> dict[str, float]:
    """Median settled error [m] of each baseline on the validation plants of ``task``:
    the horizontal lines of a learning curve (the set the curve's checkpoints were
    evaluated on). About 4 s on the figure eight and 1 min on the row crop."""
    import rowbot_baselines

    policies = {n: (lambda env, n=n: rowbot_baselines.make(n, env)) for n in names}
    rows = plant_summary(evaluate_plants(policies, "validation", task))
    return {r["policy"]: r["settled_median"] for r in rows if r["dynamics"] == "all"}


def write_curve_levels(names: Sequence[str], directory: Path = DIRECTORY) -> None:
    """Store :func:`baseline_levels` of each agent's task in its ``<name>_curve.npz``
    (``baseline_names``, ``baseline_levels``), computed once per task, so a study draws
    the curves without rerunning the baselines."""
    cache: dict[str, dict[str, float]] = {}
    for name in names:
        path = directory / f"{name}_curve.npz"
        if not path.exists():
            continue
        task = task_of(name, directory)
        if task not in cache:
            cache[task] = baseline_levels(task)
        data = dict(np.load(path))
        data["baseline_names"] = np.array(list(cache[task]))
        data["baseline_levels"] = np.array(list(cache[task].values()))
        np.savez(path, **data)


USER_DIRECTORY = Path("shipped")
"""Where ``python -m rowbot_agents.ship`` writes without ``--into`` (relative to the
current folder)."""


def ship(name: str, run_dir: str | Path, description: str = "",
         train_command: str = "", which: str = "best",
         directory: str | Path = DIRECTORY) -> dict[str, Any]:
    """Export ``run_dir``'s model as ``name`` into ``directory`` and write its model
    card there; returns the card."""
    from .policy import export

    run_dir = Path(run_dir)
    folder = Path(directory)
    export(run_dir, folder, name, which)
    config = json.loads((run_dir / "config.json").read_text())
    walls = json.loads((run_dir / "wall.json").read_text())
    selected = int(np.load(run_dir / "best_timesteps.npy")) if which == "best" else \
        walls[-1]["to_steps"]
    pipeline = json.loads((folder / f"{name}.json").read_text())["pipeline"]
    card = {
        "name": name, "description": description, "pipeline": pipeline,
        "training": {**config, "timesteps": walls[-1]["to_steps"],
                     "selected_timesteps": selected,
                     "wall_seconds": sum(w["wall_seconds"] for w in walls),
                     "machine": walls[-1]["machine"],
                     "torch_threads": walls[-1]["torch_threads"], "runs": walls},
        "commands": [train_command or "(training command not recorded)",
                     f"python -m rowbot_agents.ship {name} {run_dir.as_posix()} --into "
                     f"{folder.as_posix()}"],
        "evaluate_command": f"python -m rowbot_agents.ship {name} --evaluate-only",
    }
    (folder / f"{name}.json").write_text(json.dumps(card, indent=1) + "\n")
    card["evaluation"] = evaluation(name, directory=folder)
    card["check"] = {"command": f"python -m rowbot_agents.ship {name} --evaluate-only --quick",
                     "evaluation": evaluation(name, quick=True, directory=folder)}
    (folder / f"{name}.json").write_text(json.dumps(card, indent=1) + "\n")
    (folder / f"{name}.md").write_text(card_markdown(name, card))
    curve = run_dir / "tracking.npz"
    if curve.exists():  # the learning curve, for scripts/agent_study.py
        data = np.load(curve)
        np.savez(folder / f"{name}_curve.npz", timesteps=data["timesteps"],
                 settled_rms=data["settled_rms"], runaways=data["runaways"],
                 **{k: data[k] for k in ("lateral_rms", "weeds_treated") if k in data})
        write_curve_levels([name], folder)
    return card


def update_card(name: str, directory: Path = DIRECTORY) -> dict[str, Any]:
    """Re-evaluate the shipped agent ``name`` of ``directory`` (its model unchanged) and
    rewrite its card's evaluation and check (``NAME.json``, ``NAME.md``): how a card
    gets a new part of the evaluation (the held-out row-crop fields) without its run
    folder. The card records the command."""
    from .policy import read_card

    path = directory / f"{name}.json"
    card = read_card(path)
    card["evaluation"] = evaluation(name, directory=directory)
    card["check"] = {"command": f"python -m rowbot_agents.ship {name} --evaluate-only --quick",
                     "evaluation": evaluation(name, quick=True, directory=directory)}
    command = f"python -m rowbot_agents.ship {name} --update-card"
    card["commands"] = [c for c in card["commands"] if c != command] + [command]
    path.write_text(json.dumps(card, indent=1) + "\n")
    (directory / f"{name}.md").write_text(card_markdown(name, card))
    return card


def main(argv: Sequence[str] | None = None) -> int:
    import torch

    torch.set_num_threads(1)
    p = argparse.ArgumentParser(prog="python -m rowbot_agents.ship", description=__doc__.split("\n\n")[0])
    p.add_argument("name")
    p.add_argument("run_dir", nargs="?")
    p.add_argument("--which", default="best", choices=("best", "final"))
    p.add_argument("--description", default="")
    p.add_argument("--train-command", default="")
    p.add_argument("--evaluate-only", action="store_true")
    p.add_argument("--curve-levels", action="store_true",
                   help="only (re)compute the baselines' levels stored in NAME's learning curve "
                        "(NAME may be 'all')")
    p.add_argument("--quick", action="store_true", help="with --evaluate-only: the short check")
    p.add_argument("--update-card", action="store_true",
                   help=f"re-evaluate the shipped agent NAME of {DIRECTORY} and rewrite its "
                        "card's evaluation and check (the model unchanged)")
    p.add_argument("--into", default=str(USER_DIRECTORY), metavar="DIR",
                   help="folder to write NAME.{zip,npz,json,md} into (default: shipped/ in "
                        "the current folder; the shipped agents' folder, which rowbot-compare "
                        f"runs by default, is {DIRECTORY})")
    args = p.parse_args(argv)
    if args.curve_levels:
        from .pretrained import available

        write_curve_levels(available() if args.name == "all" else [args.name])
        return 0
    if args.update_card:
        if args.run_dir is not None or args.evaluate_only or args.quick:
            p.error("--update-card takes only NAME (not run_dir, --evaluate-only or --quick)")
        print(card_markdown(args.name, update_card(args.name)))
        return 0
    if args.evaluate_only:
        print(json.dumps(evaluation(args.name, quick=args.quick), indent=1))
        return 0
    if args.run_dir is None:
        p.error("run_dir is required unless --evaluate-only")
    into = Path(args.into)
    into.mkdir(parents=True, exist_ok=True)
    card = ship(args.name, args.run_dir, args.description, args.train_command, args.which,
                into)
    print(f"Wrote {into / args.name}.zip and its card (rowbot-compare --agent "
          f"{into / args.name}.zip runs it)", file=sys.stderr)
    print(card_markdown(args.name, card))
    return 0


if __name__ == "__main__":
    sys.exit(main())
