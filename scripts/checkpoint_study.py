"""Compare training runs at the same step count on a plant set (e.g. with and without
frame stacking): ``python -m rowbot_scripts.checkpoint_study RUN_DIR [RUN_DIR ...] --steps N``.

Each run folder of ``rowbot-train`` gives its checkpoint ``rl_model_<N>_steps.zip`` (with
its ``VecNormalize`` statistics), exported to a temporary folder and evaluated with
:func:`rowbot_agents.plants.evaluate_plants` beside the baselines it names (``--baselines``).
Prints a Markdown table (:func:`rowbot_scripts.agent_study.plant_table`).
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python scripts/checkpoint_study.py): the installed module
    import runpy

    runpy.run_module("rowbot_scripts.checkpoint_study", run_name="__main__", alter_sys=True)
    raise SystemExit(0)

from rowbot_agents.plants import PLANT_SETS, evaluate_plants
from .agent_study import plant_table


def export_checkpoint(run_dir: Path, steps: int, out: Path, name: str) -> None:
    """Copy the checkpoint at ``steps`` as the run's ``best`` files in a scratch copy of
    the run folder and export it as ``name`` into ``out``."""
    from rowbot_agents.policy import export

    ckpt = run_dir / "checkpoints"
    scratch = out / f"run_{name}"
    scratch.mkdir(parents=True)
    shutil.copy(run_dir / "config.json", scratch / "config.json")
    zip_path = ckpt / f"rl_model_{steps}_steps.zip"
    if not zip_path.exists():
        have = sorted(p.name for p in ckpt.glob("rl_model_*_steps.zip"))
        raise ValueError(f"{run_dir} has no checkpoint at {steps} steps; it has {have}")
    shutil.copy(zip_path, scratch / "best_model.zip")
    stats = ckpt / f"rl_model_vecnormalize_{steps}_steps.pkl"
    if stats.exists():
        shutil.copy(stats, scratch / "best_vecnormalize.pkl")
    export(scratch, out, name)


def main(argv: Sequence[str] | None = None) -> int:
    import torch

    torch.set_num_threads(1)
    p = argparse.ArgumentParser(prog="python -m rowbot_scripts.checkpoint_study",
                                description=__doc__.split("\n\n")[0])
    p.add_argument("runs", nargs="+", help="run folders of rowbot-train")
    p.add_argument("--steps", type=int, required=True, help="checkpoint step count")
    p.add_argument("--plants", default="held_out", choices=sorted(PLANT_SETS))
    p.add_argument("--baselines", nargs="*", default=["adaptive_dynamic"])
    args = p.parse_args(argv)
    import rowbot_baselines

    from rowbot_agents.policy import load_shipped

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp)
        policies = {}
        for run in args.runs:
            name = Path(run).name
            try:
                export_checkpoint(Path(run), args.steps, out, name)
            except ValueError as err:
                p.error(str(err))
            policies[name] = lambda env, name=name: load_shipped(out, name, env)
        for b in args.baselines:
            policies[b] = lambda env, b=b: rowbot_baselines.make(b, env)
        records = evaluate_plants(policies, args.plants)
    print(f"Checkpoints at {args.steps} steps on the {args.plants!r} plants:\n")
    print(plant_table(records, {}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
