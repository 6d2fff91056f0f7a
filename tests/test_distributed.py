"""Beyond one process (issue 21): Optuna studies shared by rowbot-train workers, RL Zoo's
-optimize on our configs, rowbot-compare's runs as a map over local processes or Ray, and
the RLlib env creator. Budgets are tiny: seconds of training per trial."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
optuna = pytest.importorskip("optuna")

import rowbot_env  # noqa: E402
from rowbot_agents import optimize as O  # noqa: E402
from rowbot_scripts import compare  # noqa: E402
from rowbot_scripts.parallel import RunsFailed, map_runs  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TINY = ["-n", "256", "-params", "env_kwargs:{max_episode_steps: 40}",
        "--fixed-params", "n_steps_pow:5", "batch_size_pow:5", "n_epochs:1", "net_arch:tiny",
        "--sampler", "random", "-v", "0"]
"""A trial of 256 steps (8 envs x 32), 40-step episodes (quick validations), a tiny net."""


def _worker(storage: Path, log_folder: Path, n_trials: int, extra: list[str] | None = None,
            algo: str = "ppo") -> subprocess.Popen:
    tiny = TINY if algo == "ppo" else TINY[:4]
    cmd = [sys.executable, "-m", "rowbot_agents.train", "--algo", algo, "--optimize",
           "--storage", str(storage), "--study-name", "shared",
           *(["--n-trials", str(n_trials)] if n_trials else []), "-f", str(log_folder),
           *tiny, *(extra or [])]
    return subprocess.Popen(cmd, cwd=log_folder, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def test_two_workers_share_one_study_and_its_best_trial_reloads(tmp_path):
    from stable_baselines3 import PPO

    storage = tmp_path / "study.log"
    workers = [_worker(storage, tmp_path, 2) for _ in range(2)]  # two processes at once
    logs = [w.communicate(timeout=600)[0] for w in workers]
    for w, log in zip(workers, logs):
        assert w.returncode == 0, log[-3000:]
    study = optuna.load_study(storage=O.storage_of(str(storage)), study_name="shared")
    trials = study.get_trials(states=(optuna.trial.TrialState.COMPLETE,))
    assert len(study.trials) == 4 and len(trials) == 4
    assert sorted(t.number for t in trials) == [0, 1, 2, 3]
    # each worker ran two of them, none ran one twice
    ran = [sorted(int(n) for n in re.findall(r"Trial (\d+) finished", log))
           for log in logs]
    assert sorted(ran[0] + ran[1]) == [0, 1, 2, 3] and len(ran[0]) == len(ran[1]) == 2
    assert len({t.user_attrs["run_dir"] for t in trials}) == 4
    assert len({t.user_attrs["seed"] for t in trials}) == 4
    assert study.best_value == min(t.value for t in trials)
    probe = ("import json, sys; from rowbot_agents.optimize import best_run; "
             "d, h = best_run(sys.argv[1], 'shared'); print(json.dumps([str(d), h], default=str))")
    done = subprocess.run([sys.executable, "-c", probe, str(storage)], capture_output=True,
                          text=True, check=True)  # RL Zoo's converter: in a subprocess
    run_dir, hyperparams = json.loads(done.stdout.strip().splitlines()[-1])
    run_dir = Path(run_dir)
    assert run_dir == Path(study.best_trial.user_attrs["run_dir"])
    model = PPO.load(run_dir / "best_model.zip", device="cpu")
    assert model.n_steps == 32 and model.batch_size == 32 and model.n_epochs == 1
    assert hyperparams["learning_rate"] == pytest.approx(model.learning_rate)
    action, _ = model.predict(np.zeros(model.observation_space.shape, np.float32))
    assert action.shape == (2,)


def test_max_total_trials_caps_the_study_over_workers(tmp_path):
    # subprocesses: RL Zoo (its samplers) patches gymnasium's TimeLimit when imported
    storage = tmp_path / "cap.log"
    for _ in range(2):  # the second finds the study full and runs none
        w = _worker(storage, tmp_path, 0, ["--max-total-trials", "2"])
        log = w.communicate(timeout=600)[0]
        assert w.returncode == 0, log[-3000:]
    study = optuna.load_study(storage=O.storage_of(str(storage)), study_name="shared")
    assert len(study.trials) == 2
    w = _worker(storage, tmp_path, 1, ["--fixed-params", "batch_size:64"])
    assert "fixed_params ['batch_size'] are not" in w.communicate(timeout=600)[0]
    w = _worker(storage, tmp_path, 1, [], algo="sac")
    assert w.communicate(timeout=600)[0].count("is of ppo on RowBot/FigureEight-v0, not sac")


def test_validation_score_orders_like_the_checkpoint_selection():
    keys = [(0, 0.01), (0, 0.5), (0, 30.0), (1, 0.0), (1, 0.02), (3, 0.001)]
    scores = [O.validation_score(*k) for k in keys]
    assert scores == sorted(scores) and len(set(scores)) == len(scores)
    assert O.validation_score(2, math.inf) == 3.0


def test_optimize_options_are_honoured_or_refused(tmp_path, capsys):
    from rowbot_agents.train import main

    for argv, message in [
        (["--storage", "x.log"], "apply only with --optimize"),
        (["--optimize", "--storage", str(tmp_path / "s.log")], "--study-name"),
        (["--optimize", "--storage", str(tmp_path / "s.log"), "--study-name", "a",
          "--run-name", "r"], "do not apply with --optimize"),
        (["--optimize", "--storage", "study.db", "--study-name", "a"], "database URL"),
    ]:
        with pytest.raises(SystemExit):
            main(["--algo", "ppo", *argv])
        assert re.search(message, " ".join(capsys.readouterr().err.split())), message


def test_rl_zoo_optimize_runs_on_our_config(tmp_path):
    # RL Zoo's own -optimize (its sampler, its objective: the mean reward of its eval env),
    # on the journal storage; one trial of its smallest budget. A subprocess: RL Zoo
    # patches gymnasium's TimeLimit when imported.
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env",
           rowbot_env.FIGURE_EIGHT_ID, "--gym-packages", "rowbot_env", "--conf-file",
           str(ROOT / "agents/configs/ppo.yml"), "-optimize", "--storage",
           str(tmp_path / "zoo.log"), "--study-name", "zoo", "--n-trials", "1", "-n", "64",
           "--n-evaluations", "1", "--eval-episodes", "1", "--sampler", "random", "--pruner",
           "none", "--seed", "0", "--num-threads", "1", "-f", str(tmp_path),
           "-params", "n_envs:1", "env_kwargs:dict(max_episode_steps=40)"]
    done = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert done.returncode == 0, done.stderr[-3000:]
    study = optuna.load_study(storage=O.storage_of(str(tmp_path / "zoo.log")), study_name="zoo")
    assert [t.state for t in study.trials] == [optuna.trial.TrialState.COMPLETE]


# --------------------------------------------------------------- rowbot-compare map
def _compare(out: Path, *extra: str) -> bytes:
    assert compare.main(["--quick", "--no-figures", "--no-progress", "--out", str(out),
                         *extra]) == 0
    return (out / "table.csv").read_bytes() + (out / "runs.csv").read_bytes()


def test_compare_workers_and_ray_give_the_serial_tables_byte_for_byte(tmp_path):
    serial = _compare(tmp_path / "serial", "--workers", "1")  # the default: the usable CPUs
    assert _compare(tmp_path / "workers", "--workers", "2") == serial
    pytest.importorskip("ray")
    assert _compare(tmp_path / "ray", "--ray", "--workers", "2") == serial


def test_compare_plant_sets_map_alike(tmp_path):
    args = ["--plants", "validation", "--duration", "2", "--tasks", "figure_eight",
            "--controllers", "kinematic", "mrac"]
    assert (_compare(tmp_path / "a", *args, "--workers", "1")
            == _compare(tmp_path / "b", *args, "--workers", "2"))


def test_a_failed_item_is_reported_and_the_others_run():
    seen, failed = [], []
    with pytest.raises(RunsFailed, match=r"-1\.0: ValueError: math domain error") as err:
        map_runs(math.sqrt, [4.0, -1.0, 9.0], workers=2, on_result=lambda i, r: seen.append(r),
                 on_failure=lambda i, m: failed.append(i))
    assert sorted(seen) == [2.0, 3.0] and failed == [-1.0]
    assert err.value.failures == [(-1.0, "ValueError: math domain error")]
    assert map_runs(math.sqrt, [9.0, 4.0], workers=2) == [3.0, 2.0]  # the items' order


def test_a_failed_run_names_its_seed_and_plant(tmp_path, monkeypatch, capsys):
    real = compare.run_episode

    def broken(policy, task, *, seed, **kw):
        if seed == 1:
            raise FloatingPointError("boom")
        return real(policy, task, seed=seed, **kw)

    monkeypatch.setattr(compare, "run_episode", broken)
    assert compare.main(["--quick", "--tasks", "figure_eight", "--controllers", "kinematic",
                         "--no-figures", "--no-progress", "--out", str(tmp_path / "x")]) == 1
    err = capsys.readouterr().err
    assert "run figure_eight/kinematic seed 1 (slow dynamics) failed: FloatingPointError: boom" \
        in err and "2 run(s) failed" in err  # slow and fast
    assert not (tmp_path / "x" / "table.csv").exists()
    plants = compare.Run("figure_eight", "mrac", 5_000_003, None, 2.0, {}, 2)
    assert plants.describe() == "figure_eight/mrac seed 5000003 (plant 2)"


def test_compare_refuses_bad_worker_options(tmp_path, capsys):
    for argv, message in [(["--workers", "0"], "--workers must be an integer >= 1, got 0"),
                          (["--ray", "auto", "--workers", "2"], "drop --workers")]:
        with pytest.raises(SystemExit):
            compare.main(["--quick", "--out", str(tmp_path / "o"), *argv])
        assert message in capsys.readouterr().err


# ------------------------------------------------------------------------- RLlib
def test_import_rowbot_agents_does_not_import_ray_or_optuna():
    probe = "import sys, rowbot_agents; print(sorted({'ray', 'optuna'} & set(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          check=True)
    assert done.stdout.strip() == "[]"


def test_rllib_creator_passes_env_config_and_seeds_each_runner_and_index():
    import gymnasium as gym

    from rowbot_agents import rllib_env as R

    class Context(dict):  # what RLlib's EnvContext adds to the dict
        def __init__(self, config, worker_index, vector_index):
            super().__init__(config)
            self.worker_index, self.vector_index = worker_index, vector_index

    env = R.make_rllib_env(Context({"seed": 7, "dynamics": "fast", "max_episode_steps": 5},
                                   worker_index=2, vector_index=3))
    assert env.unwrapped.config["dynamics"] == "fast"
    assert R.env_seed(7, 2, 3) == 7 + 2 * R.SEED_STRIDE + 3
    obs, _ = env.reset()
    alike = gym.make(R.ENV_ID, dynamics="fast")
    assert np.array_equal(obs, alike.reset(seed=R.env_seed(7, 2, 3))[0])
    other = R.make_rllib_env(Context({"seed": 7, "dynamics": "fast"}, 2, 4)).reset()[0]
    assert not np.array_equal(obs, other)
    for _ in range(5):
        *_, truncated, _ = env.step(env.action_space.sample())
    assert truncated  # max_episode_steps reached gym.make
    with pytest.raises(ValueError, match=r"env_config\['env_id'\] must be one of"):
        R.make_rllib_env({"env_id": "CartPole-v1"})
    with pytest.raises(ValueError, match=r"env_config\['seed'\] must be an integer >= 0"):
        R.make_rllib_env({"seed": -1})


def test_rllib_ppo_trains_three_iterations_on_a_local_ray():
    ray = pytest.importorskip("ray")
    from ray.rllib.algorithms.ppo import PPOConfig

    from rowbot_agents.rllib_env import ENV_ID, register

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             configure_logging=False)
    try:
        name = register(ENV_ID)
        algo = (PPOConfig().environment(name, env_config={"seed": 0, "max_episode_steps": 100})
                .env_runners(num_env_runners=1, num_envs_per_env_runner=2)
                .training(train_batch_size_per_learner=400, minibatch_size=100, num_epochs=2)
                .debugging(seed=0)).build_algo()
        results = [algo.train() for _ in range(3)]
        algo.stop()
    finally:
        ray.shutdown()
    assert [r["training_iteration"] for r in results] == [1, 2, 3]
    returns = [r["env_runners"]["episode_return_mean"] for r in results]
    assert all(np.isfinite(returns)) and returns[-1] > returns[0], returns
