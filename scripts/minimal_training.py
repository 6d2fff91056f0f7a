"""Train a small PPO agent on a rowbot-env task, on the native vector environment.

The N robots run in one batched core (``gym.make_vec(..., vectorization_mode=
"vector_entry_point")``), handed to Stable-Baselines3 through
:func:`rowbot_agents.sb3_vec.make_sb3_vec_env` (SAME_STEP autoreset) and ``VecMonitor``
(episode returns in the log).
Saves the model as ``<out>/ppo_<task>.zip`` and the settings and the final evaluation
as ``<out>/ppo_<task>.json``. A minimal example: ``rowbot-train`` (:mod:`rowbot_agents.train`)
is the full training command (configs, checkpoints, resume, validation plants).

Usage: ``python scripts/minimal_training.py --quick`` (seconds), ``python scripts/minimal_training.py
--timesteps 200000 --n-envs 16 --seed 0 --out results/agents``.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Sequence
from pathlib import Path

if __package__ in (None, ""):  # run as a file (python scripts/minimal_training.py): the installed module
    import runpy

    runpy.run_module("rowbot_scripts.minimal_training", run_name="__main__", alter_sys=True)
    raise SystemExit(0)

import rowbot_env
from .outputs import writable_dir


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="train", description=__doc__.split("\n\n")[0])
    p.add_argument("--env-id", default=rowbot_env.FIGURE_EIGHT_ID,
                   choices=sorted(rowbot_env.ENV_SPECS), help="task id")
    p.add_argument("--quick", action="store_true", help="a tiny run (seconds), for tests")
    p.add_argument("--timesteps", type=int, default=None,
                   help="environment steps to train (default 100000; quick 512)")
    p.add_argument("--n-envs", type=int, default=None, help="robots in the vector env "
                   "(default 8; quick 2)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-episodes", type=int, default=None,
                   help="episodes of the final evaluation (default 8; quick 2)")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--out", default="results/agents", help="folder for the zip and the json")
    args = p.parse_args(argv)
    defaults = (512, 2, 2) if args.quick else (100_000, 8, 8)
    for name, default in zip(("timesteps", "n_envs", "eval_episodes"), defaults):
        if getattr(args, name) is None:
            setattr(args, name, default)
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be an integer >= 1, "
                    f"got {getattr(args, name)}")
    if args.torch_threads < 1:
        p.error("--torch-threads must be >= 1")
    writable_dir(args.out)  # fail now, not after training (and only for valid arguments)
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.vec_env import VecMonitor

    from rowbot_agents.sb3_vec import make_sb3_vec_env

    torch.set_num_threads(args.torch_threads)
    quick = args.quick
    n_steps = 64 if quick else 512
    max_steps = 100 if quick else None  # quick: short episodes, so some end

    def make_env(seed: int) -> VecMonitor:
        kwargs = {} if max_steps is None else {"episode_steps": max_steps}
        # PPO reads no info: skip the dicts
        env = make_sb3_vec_env(args.env_id, args.n_envs, keep_info=False, **kwargs)
        env.seed(seed)
        return VecMonitor(env)

    env = make_env(args.seed)
    model = PPO("MlpPolicy", env, n_steps=n_steps, batch_size=min(256, n_steps * args.n_envs),
                n_epochs=2 if quick else 10, gamma=0.99, learning_rate=3e-4, device="cpu",
                seed=args.seed, verbose=0 if quick else 1)
    started = time.perf_counter()
    model.learn(args.timesteps, progress_bar=False)
    elapsed = time.perf_counter() - started

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    stem = "ppo_" + args.env_id.split("/")[-1].lower().replace("-", "_")
    model.save(out / stem)
    eval_env = make_env(args.seed + 10_000)
    mean, std = evaluate_policy(model, eval_env, n_eval_episodes=args.eval_episodes,
                                deterministic=True)
    report = {"env_id": args.env_id, "timesteps": int(model.num_timesteps),
              "n_envs": args.n_envs, "seed": args.seed, "n_steps": n_steps,
              "train_seconds": elapsed, "timesteps_per_s": model.num_timesteps / elapsed,
              "eval_episodes": args.eval_episodes, "eval_return_mean": float(mean),
              "eval_return_std": float(std), "quick": quick,
              "model": str(out / f"{stem}.zip")}
    (out / f"{stem}.json").write_text(json.dumps(report, indent=2))
    print(json.dumps(report, indent=2))
    env.close()
    eval_env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
