"""Learned agents: training (rowbot-train, RL Zoo), resume, residual wrapper, plant sets,
loading and the shipped agents' model cards. Kept short: a few hundred steps per run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import rowbot_agents  # noqa: E402
import rowbot_baselines  # noqa: E402
import rowbot_env  # noqa: E402
from rowbot_agents import plants, pretrained  # noqa: E402
from rowbot_agents.train import load_hyperparams, parse_override, train  # noqa: E402
from rowbot_agents.wrappers import ResidualWrapper  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHORT = {"env_kwargs": {"max_episode_steps": 40}, "policy_kwargs": {"net_arch": [16]},
         "batch_size": 32}
"""Short episodes, so that a few hundred steps hold several (and validations are quick),
and a tiny network."""


def small(**extra):
    return {**SHORT, **extra}


# ------------------------------------------------------------------------- plants
def test_plant_sets_are_fixed_disjoint_and_balanced():
    held, val = plants.plant_set("held_out"), plants.plant_set("validation")
    assert len(held) >= 50 and held == plants.plant_set("held_out")
    seeds = [p.seed for p in held] + [p.seed for p in val]
    assert len(set(seeds)) == len(seeds) and min(seeds) >= plants.MAX_TRAINING_SEED
    assert {p.dynamics for p in held} == {"slow", "fast"}
    assert sum(p.dynamics == "slow" for p in held) == len(held) // 2
    with pytest.raises(ValueError, match="unknown plant set 'nope'.*held_out"):
        plants.plant_set("nope")


def test_random_plant_is_seeded_and_trains_below_the_held_out_seeds():
    def draws(seed):
        env = plants.RandomPlant(gym.make(rowbot_env.FIGURE_EIGHT_ID))
        first = env.reset(seed=seed)[1]["plant"]
        return first, env.reset()[1]["plant"], env.unwrapped.config["theta"]

    a, b = draws(3), draws(3)
    assert a == b and a[0] != a[1] and tuple(a[2]) == tuple(a[1]["theta"])
    env = plants.RandomPlant(gym.make(rowbot_env.FIGURE_EIGHT_ID))
    env.reset(seed=2**32 - 1)  # RL Zoo's random seeds are this large
    assert all(env.reset()[1]["plant"]["seed"] < plants.MAX_TRAINING_SEED for _ in range(20))
    with pytest.raises(ValueError, match="spread"):
        plants.RandomPlant(gym.make(rowbot_env.FIGURE_EIGHT_ID), spread=-1)


# ----------------------------------------------------------------------- residual
def test_residual_zero_action_is_the_baseline():
    env = ResidualWrapper(gym.make(rowbot_env.FIGURE_EIGHT_ID, dynamics="slow"),
                          baseline="adaptive_dynamic")
    ref_env = gym.make(rowbot_env.FIGURE_EIGHT_ID, dynamics="slow")
    controller = rowbot_baselines.make("adaptive_dynamic", ref_env)
    obs, _ = env.reset(seed=1)
    ref_obs, _ = ref_env.reset(seed=1)
    assert obs.shape == (ref_obs.size + 2,) and env.observation_space.contains(obs) is not None
    for k in range(30):
        command, _ = controller.predict(ref_obs, episode_start=k == 0)
        obs, *_, info = env.step(np.zeros(2))
        ref_obs, *_ = ref_env.step(command)
        np.testing.assert_allclose(info["command"], command, atol=1e-6)
    np.testing.assert_allclose(obs[:-2], ref_obs)
    with pytest.raises(ValueError, match="baseline must be one of"):
        ResidualWrapper(gym.make(rowbot_env.FIGURE_EIGHT_ID), baseline="pid")
    with pytest.raises(ValueError, match="scale"):
        ResidualWrapper(gym.make(rowbot_env.FIGURE_EIGHT_ID), scale=(0.1, -1))


# ------------------------------------------------------------------------- config
def test_config_errors_name_the_key():
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['learning_starts'\]"):
        load_hyperparams(ROOT / "agents/configs/ppo.yml", rowbot_env.FIGURE_EIGHT_ID, "ppo",
                         {"learning_starts": 10})
    with pytest.raises(ValueError, match="has no entry for 'RowBot/Nope-v0'"):
        load_hyperparams(ROOT / "agents/configs/ppo.yml", "RowBot/Nope-v0", "ppo")
    assert parse_override("learning_rate:3e-4") == ("learning_rate", 3e-4)
    assert parse_override("net:[64, 64]") == ("net", [64, 64])
    with pytest.raises(ValueError, match="key:value"):
        parse_override("n_envs=4")


# ----------------------------------------------------------------------- training
@pytest.mark.parametrize("algo,conf", [("ppo", "ppo"), ("sac", "sac"), ("td3", "td3"),
                                       ("sac", "residual_sac")])
def test_smoke_training(tmp_path, algo, conf):
    extra = {"n_steps": 64, "n_envs": 2, "n_epochs": 1} if algo == "ppo" \
        else {"learning_starts": 64, "n_envs": 2}
    result = train(algo, conf_file=ROOT / f"agents/configs/{conf}.yml",
                   overrides=small(**extra), n_timesteps=256, log_folder=tmp_path,
                   eval_freq=128, save_freq=128)
    run = result.run_dir
    assert result.model.num_timesteps >= 256
    assert (run / "best_model.zip").exists() and (run / "tracking.npz").exists()
    assert (run / "best_vecnormalize.pkl").exists()
    assert not list(run.rglob("*.tmp.*"))
    if algo != "ppo":
        assert len(list((run / "checkpoints").glob("*replay_buffer*"))) == 1


def test_native_vector_env_without_wrappers(tmp_path):
    result = train("ppo", overrides=small(env_wrapper=None, n_steps=32, n_envs=4, n_epochs=1),
                   n_timesteps=128, log_folder=tmp_path, eval_freq=64, save_freq=64)
    assert type(result.model.get_env().unwrapped).__name__ == "SB3VecEnv"
    # the validation env's wrappers mirror the training env's (SB3 syncs VecNormalize)
    assert (result.run_dir / "best_model.zip").exists()


class Interrupt(Exception):
    pass


def test_interrupted_run_resumes_from_its_last_checkpoint(tmp_path):
    from stable_baselines3.common.callbacks import BaseCallback

    class Stop(BaseCallback):
        def _on_step(self):
            if self.num_timesteps >= 700:
                raise Interrupt
            return True

    kw = dict(overrides=small(n_envs=1, n_steps=100, n_epochs=1), log_folder=tmp_path,
              eval_freq=300, save_freq=250)
    with pytest.raises(Interrupt):
        train("ppo", n_timesteps=1000, callbacks=[Stop()], **kw)
    result = train("ppo", n_timesteps=1000, **kw)
    assert result.resumed_from == 500
    assert result.model.num_timesteps == 1000
    walls = json.loads((result.run_dir / "wall.json").read_text())
    assert [w["from_steps"] for w in walls] == [0, 500]
    curve = np.load(result.run_dir / "tracking.npz")["timesteps"]
    assert curve.tolist() == sorted(set(curve.tolist())) and curve[0] == 300
    with pytest.raises(FileExistsError, match="holds checkpoints"):
        train("ppo", n_timesteps=1000, resume=False, **kw)
    with pytest.raises(ValueError, match="other settings"):
        train("ppo", n_timesteps=1000, **{**kw, "overrides": small(n_envs=1, n_steps=50)})


def test_a_run_initialised_from_a_model_starts_from_its_weights_and_statistics(tmp_path):
    """``init_from``: the weights and VecNormalize statistics of the model given, the
    config's hyperparameters (here another learning rate), steps from 0, and the sessions
    that made the model recorded in config.json; bad input named."""
    from stable_baselines3.common.callbacks import BaseCallback

    kw = dict(n_timesteps=128, eval_freq=0, save_freq=0)
    first = train("ppo", overrides=small(n_steps=64, n_envs=2, n_epochs=1),
                  log_folder=tmp_path / "a", **kw)
    before = [p.detach().numpy().copy() for p in first.model.policy.parameters()]
    stats = first.model.get_vec_normalize_env().obs_rms.mean.copy()
    seen = {}

    class AtStart(BaseCallback):
        def _on_training_start(self):
            seen["params"] = [p.detach().numpy().copy() for p in self.model.policy.parameters()]
            seen["mean"] = self.model.get_vec_normalize_env().obs_rms.mean.copy()

        def _on_step(self):
            return True

    init = dict(init_from=first.run_dir / "final_model.zip",
                init_normalization=first.run_dir / "final_vecnormalize.pkl")
    second = train("ppo", overrides=small(n_steps=64, n_envs=2, n_epochs=1,
                                          learning_rate=1e-5),
                   log_folder=tmp_path / "b", callbacks=[AtStart()], **init, **kw)
    for a, b in zip(before, seen["params"], strict=True):
        np.testing.assert_array_equal(a, b)
    # the first reset moves the started statistics a little (count 1e6), not afresh
    np.testing.assert_allclose(seen["mean"], stats, rtol=1e-4, atol=1e-5)
    assert second.model.learning_rate == 1e-5 and second.model.num_timesteps == 128
    assert not np.array_equal(second.model.get_vec_normalize_env().obs_rms.mean, stats)
    config = json.loads((second.run_dir / "config.json").read_text())
    assert config["init_runs"] == json.loads((first.run_dir / "wall.json").read_text())
    assert config["init_from"] == str(init["init_from"])
    bad = dict(overrides=small(n_steps=64, n_envs=2, n_epochs=1), **kw)
    with pytest.raises(ValueError, match="init_from .*no such file"):
        train("ppo", log_folder=tmp_path / "c", init_from=tmp_path / "none.zip",
              init_normalization=init["init_normalization"], **bad)
    with pytest.raises(ValueError, match="init_normalization is needed"):
        train("ppo", log_folder=tmp_path / "d", init_from=init["init_from"], **bad)
    with pytest.raises(ValueError, match="only with init_from"):
        train("ppo", log_folder=tmp_path / "e",
              init_normalization=init["init_normalization"], **bad)
    with pytest.raises(ValueError, match="init_from .*policy kwargs"):
        train("ppo", log_folder=tmp_path / "f", **init,
              **{**bad, "overrides": small(n_steps=64, n_envs=2, n_epochs=1,
                                           policy_kwargs={"net_arch": [8]})})


def test_rl_zoo_trains_with_our_config(tmp_path):
    # a subprocess: RL Zoo patches gymnasium's TimeLimit when imported
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "sac", "--env",
           rowbot_env.FIGURE_EIGHT_ID, "--gym-packages", "rowbot_env", "--conf-file",
           str(ROOT / "agents/configs/sac.yml"), "-n", "300", "--eval-freq", "-1",
           "-f", str(tmp_path), "--seed", "0", "--num-threads", "1"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert list(tmp_path.rglob("RowBot*FigureEight-v0.zip"))


# -------------------------------------------------------------------- load, ship
def test_a_direct_agent_trained_in_rescale_action_commands_like_the_wrapper(tmp_path):
    from rowbot_agents.policy import export, pipeline_of

    conf = {"RowBot/FigureEight-v0": {**load_hyperparams(
        ROOT / "agents/configs/ppo.yml", "RowBot/FigureEight-v0", "ppo"),
        "n_steps": 32, "n_envs": 2, "n_epochs": 1}}
    path = tmp_path / "rescale.yml"
    import yaml

    path.write_text(yaml.safe_dump(conf))
    result = train("ppo", conf_file=path, n_timesteps=64, log_folder=tmp_path, eval_freq=0,
                   save_freq=0)
    agent = export(result.run_dir, tmp_path / "ship", "direct", which="final")
    rescale = agent.pipeline["action_rescale"]
    assert rescale["min_action"] == -1.0 and rescale["high"] == [1.0, 3.0]
    env = gym.wrappers.RescaleAction(gym.make(rowbot_env.FIGURE_EIGHT_ID), -1.0, 1.0)
    x = np.random.default_rng(0).normal(size=(8, 22)).astype(np.float32)
    model_actions = np.clip(result.model.predict(agent.features(x)[0], deterministic=True)[0],
                            -1.0, 1.0)
    commands, _ = agent.predict(x)
    np.testing.assert_allclose(commands, [env.action(a) for a in model_actions], atol=1e-6)
    np.testing.assert_allclose(agent._unscale(np.array([[1.0, 1.0], [-1.0, 0.5]])),
                               [[1.0, 3.0], [-1.0, 1.5]])  # [-1, 1] onto the command box
    bad = json.loads((result.run_dir / "config.json").read_text())
    bad["hyperparams"]["env_wrapper"] = [{"gymnasium.wrappers.RescaleAction":
                                          {"min_action": -1, "max_action": 1}},
                                         {"rowbot_agents.plants.RandomPlant": {}}]
    with pytest.raises(ValueError, match="outermost"):
        pipeline_of(bad, 22)


def test_save_load_round_trip_and_agent_policy(tmp_path):
    from rowbot_agents.policy import export, load_model

    result = train("sac", conf_file=ROOT / "agents/configs/residual_sac.yml",
                   overrides=small(learning_starts=50, n_envs=1, frame_stack=2),
                   n_timesteps=150, log_folder=tmp_path, eval_freq=0, save_freq=0)
    model = result.model
    model.save(tmp_path / "copy.zip")
    again = load_model(tmp_path / "copy.zip")
    x = np.random.default_rng(0).normal(size=(16, model.observation_space.shape[0]))
    np.testing.assert_array_equal(model.predict(x.astype(np.float32), deterministic=True)[0],
                                  again.predict(x.astype(np.float32), deterministic=True)[0])
    agent = export(result.run_dir, tmp_path / "ship", "mine", which="final")
    assert agent.residual is not None and agent.stack == 2
    with pytest.raises(PermissionError, match="trust=True"):
        rowbot_agents.load(str(tmp_path / "ship" / "mine.zip"))
    mine = rowbot_agents.load(str(tmp_path / "ship" / "mine.zip"), trust=True)
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID)
    obs, _ = env.reset(seed=0)
    for k in range(20):
        a, _ = agent.predict(obs[None], episode_start=np.array([k == 0]))
        b, _ = mine.predict(obs, episode_start=k == 0)
        np.testing.assert_array_equal(a[0], b)
        obs, *_ = env.step(b)
    with pytest.raises(ValueError, match="unknown agent 'nope'"):
        rowbot_agents.load("nope")


@pytest.mark.parametrize("name", pretrained.available())
def test_shipped_agent_matches_its_sb3_model(name):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack, VecNormalize

    agent = pretrained.load(name)
    card = pretrained.card(name)
    assert {"pipeline", "training", "evaluation", "commands", "check"} <= set(card)
    assert (pretrained.DIRECTORY / f"{name}.md").exists()
    assert (pretrained.DIRECTORY / f"{name}.zip").stat().st_size < 2_000_000
    # record the raw observations of a run of the agent, then compare with SB3's pipeline
    env = gym.make(card["pipeline"]["env_id"], dynamics="slow")
    obs, _ = env.reset(seed=5)
    recorded = [obs]
    for k in range(60):
        action, _ = agent.predict(obs, episode_start=k == 0)
        obs, *_ = env.step(action)
        recorded.append(obs)
    pipe = card["pipeline"]

    rescale = pipe.get("action_rescale")

    def make():
        e = gym.make(pipe["env_id"], dynamics="slow")
        if rescale:  # the direct agent acts in [-1, 1] (Gymnasium's RescaleAction)
            e = gym.wrappers.RescaleAction(e, np.float32(rescale["min_action"]),
                                           np.float32(rescale["max_action"]))
        return ResidualWrapper(e, **pipe["residual"]) if pipe["residual"] else e

    venv = DummyVecEnv([make])
    if pipe["frame_stack"] and pipe["frame_stack"] > 1:
        venv = VecFrameStack(venv, pipe["frame_stack"])
    if agent.norm is not None:
        venv = VecNormalize(venv, training=False, norm_reward=False,
                            clip_obs=float(agent.norm["clip_obs"]),
                            epsilon=float(agent.norm["epsilon"]))
        venv.obs_rms.mean, venv.obs_rms.var = agent.norm["mean"], agent.norm["var"]
    venv.seed(5)
    x = venv.reset()
    fresh = pretrained.load(name)
    for k in range(60):
        sb3_action, _ = agent.model.predict(x, deterministic=True)
        command, _ = fresh.predict(recorded[k], episode_start=k == 0)
        if pipe["residual"]:
            inner = venv
            while not isinstance(inner, DummyVecEnv):
                inner = inner.venv
            sb3_command = inner.envs[0].residual.command(inner.envs[0]._base, sb3_action)[0]
        elif rescale:
            inner = venv
            while not isinstance(inner, DummyVecEnv):
                inner = inner.venv
            wrapper = inner.envs[0]
            sb3_command = wrapper.action(np.clip(sb3_action[0], wrapper.action_space.low,
                                                 wrapper.action_space.high))
        else:
            sb3_command = np.clip(sb3_action[0], env.action_space.low, env.action_space.high)
        np.testing.assert_allclose(command, sb3_command, atol=1e-5)
        x, *_ = venv.step(sb3_action)


@pytest.mark.parametrize("name", pretrained.available())
def test_the_deterministic_shortcut_is_sb3s_deterministic_action_bit_for_bit(name):
    """AgentPolicy acts by rowbot_agents.policy.deterministic_action (no distribution
    object); it must give SB3's ``_predict(obs, deterministic=True)`` exactly, for a batch
    and for one observation, or decline (None) for a policy it does not know."""
    import torch

    from rowbot_agents.policy import deterministic_action

    policy = pretrained.load(name).model.policy
    policy.set_training_mode(False)
    x = np.random.default_rng(7).normal(size=(64, policy.observation_space.shape[0]))
    with torch.no_grad():
        for batch in (torch.as_tensor(x, dtype=torch.float32),
                      torch.as_tensor(x[:1], dtype=torch.float32)):
            mode = deterministic_action(policy, batch)
            assert mode is not None, f"{name}: its policy {type(policy).__name__} took the slow path"
            np.testing.assert_array_equal(mode.numpy(),
                                          policy._predict(batch, deterministic=True).numpy())


def test_the_deterministic_shortcut_declines_a_policy_it_does_not_know(tmp_path):
    from stable_baselines3 import TD3

    from rowbot_agents.policy import deterministic_action

    model = TD3("MlpPolicy", gym.make(rowbot_env.FIGURE_EIGHT_ID), seed=0)
    assert deterministic_action(model.policy, model.policy.obs_to_tensor(
        np.zeros(model.observation_space.shape, np.float32))[0]) is None


CARD_RTOL = 1e-5
"""Relative tolerance of a model card's check against its regenerated evaluation. The
cards are made on one CPU (an Intel Xeon); on an AMD EPYC the closed-loop numbers differ
by up to a few 1e-7 relative (the figure eight's settled median 0.0017709148940
against 0.0017709144885 on the card: 2.3e-7), because NumPy's and the C library's elementary
functions round differently in the last bit between CPUs and builds, and the episode
integrates those differences. Counts and strings must be equal."""


def differing_numbers(got, want, rtol, path="evaluation"):
    """The places where ``got`` and ``want`` (JSON values) differ: numbers beyond ``rtol``
    relative (as ``math.isclose``), anything else when unequal; each as a message naming
    the place, both values and the relative difference."""
    import math

    if isinstance(want, dict) and isinstance(got, dict):
        if set(got) != set(want):
            return [f"{path}: keys {sorted(got)} != {sorted(want)}"]
        return [d for k in want for d in differing_numbers(got[k], want[k], rtol, f"{path}.{k}")]
    if isinstance(want, list) and isinstance(got, list):
        if len(got) != len(want):
            return [f"{path}: {len(got)} entries != {len(want)}"]
        return [d for i, (g, w) in enumerate(zip(got, want))
                for d in differing_numbers(g, w, rtol, f"{path}[{i}]")]
    floats = (isinstance(got, float) or isinstance(want, float)) and not any(
        isinstance(v, bool) for v in (got, want))
    if floats and isinstance(got, (int, float)) and isinstance(want, (int, float)):
        if math.isclose(got, want, rel_tol=rtol, abs_tol=0.0):
            return []
        rel = abs(got - want) / max(abs(want), abs(got))
        return [f"{path}: {got!r} != {want!r} (relative {rel:.3g})"]
    return [] if got == want else [f"{path}: {got!r} != {want!r}"]


def test_differing_numbers_names_the_place_and_the_relative_difference():
    card = {"a": [{"x": 1.0, "n": 3, "name": "slow"}]}
    assert differing_numbers({"a": [{"x": 1.0 + 1e-9, "n": 3, "name": "slow"}]}, card,
                             1e-6) == []
    (message,) = differing_numbers({"a": [{"x": 1.1, "n": 3, "name": "slow"}]}, card, 1e-6)
    assert message.startswith("evaluation.a[0].x: 1.1 != 1.0 (relative 0.0909")
    assert differing_numbers({"a": [{"x": 1.0, "n": 4, "name": "slow"}]}, card, 1e-6) == [
        "evaluation.a[0].n: 4 != 3"]


@pytest.mark.parametrize("task", ["figure_eight", "row_crop"])
def test_model_card_check_is_regenerated_by_its_command(task):
    from rowbot_agents.ship import evaluation, task_of

    names = [n for n in pretrained.available() if task_of(n) == task]
    if not names:
        pytest.skip(f"no shipped agent on {task}")
    card = pretrained.card(names[0])
    assert card["check"]["command"].endswith("--evaluate-only --quick")
    again = json.loads(json.dumps(evaluation(names[0], quick=True)))
    differences = differing_numbers(again, card["check"]["evaluation"], CARD_RTOL)
    assert not differences, (
        f"{names[0]}'s card check differs from its regenerated evaluation beyond a relative "
        f"{CARD_RTOL:g} (the card was made on another CPU; floating-point results differ "
        f"in the last digits between CPUs): " + "; ".join(differences))
    if task == "row_crop":  # the row-crop card: weeds, lateral error, finished runs
        assert again["task"] == "row_crop" and again["row_crop"][0]["n"] == 1


def test_compare_runs_shipped_and_user_agents_on_a_plant_set(tmp_path, capsys):
    from rowbot_scripts import compare

    names = pretrained.available()
    if not names:
        pytest.skip("no shipped agent")
    mine = tmp_path / "mine.zip"
    mine.write_bytes((pretrained.DIRECTORY / "ppo.zip").read_bytes())
    assert compare.main(["--plants", "validation", "--duration", "2", "--no-figures",
                         "--no-progress", "--out", str(tmp_path / "out"), "--agent", str(mine),
                         "--controllers", "adaptive_dynamic", names[0], "user:mine"]) == 0
    table = (tmp_path / "out" / "table.md").read_text()
    assert "Per plant set (validation)" in table and "| all | user:mine | 12 |" in table
    assert f"| all | {names[0]} | 12 |" in table
    with pytest.raises(SystemExit):
        compare.main(["--agent", str(tmp_path / "missing.zip"), "--out", str(tmp_path)])
    assert "--agent must name an existing SB3 .zip" in capsys.readouterr().err


def test_training_is_determined_by_its_seed(tmp_path):
    def params(run):
        result = train("ppo", overrides=small(n_steps=64, n_envs=2, n_epochs=1),
                       n_timesteps=128, seed=3, log_folder=tmp_path / run, eval_freq=0,
                       save_freq=0)
        return [p.detach().numpy().copy() for p in result.model.policy.parameters()]

    for a, b in zip(params("a"), params("b")):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("name", ["ppo_rowcrop", "sac_rowcrop"])
def test_direct_rowcrop_agents_fail_in_the_first_turn(name):
    # What docs/learned_agents.md says of the direct row-crop agents: they track the
    # first row (lateral RMS under 2 cm, every weed of it treated) and end in the first
    # headland turn, beyond row 0's exit, long before the route's end, by the tracking
    # error passing max_error while h is still on the field (they do not leave it).
    if name not in pretrained.available():
        pytest.skip(f"{name} is not shipped")
    from rowbot_agents.evaluation import run_episode

    record = run_episode(lambda env: pretrained.load(name, env), "row_crop", seed=0,
                         dynamics="slow", name=name)
    data = record.task_data
    assert record.terminated and record.metrics["failed"] == 1.0
    assert record.time[-1] < 0.5 * data["route_end_s"]
    row0_exit_x = data["row_lines"][0][1][0]
    assert record.state[-1, 0] > row0_exit_x  # past the end of the first row
    assert set(np.unique(data["row"][1:])) <= {-1, 0}  # never inside another row
    assert record.metrics["lateral_rms_row0"] < 0.02
    assert record.error[-1] > record.config["max_error"]
    x, y, psi = record.state[-1, :3]
    h = np.array([x + record.config["a"] * np.cos(psi), y + record.config["a"] * np.sin(psi)])
    field = gym.make(rowbot_env.ROW_CROP_ID).unwrapped.route.field
    assert field.contains(h), f"h = {h} has left the field"
    first_row = np.abs(data["weeds_xy"][:, 1] - data["row_lines"][0][0][1]) < 0.375
    assert data["weeds_treated"][first_row].all() and not data["weeds_treated"][~first_row].any()


def test_time_out_of_the_band_is_the_start_transient_for_residual_and_adaptive():
    # docs/learned_agents.md explains the held-out time-in-band miss (95.796 vs 95.798 %): the time
    # out of the +-2.5 cm band is the start from rest, the same for the adaptive dynamic
    # controller and its residual agent. Refuted if any sample leaves the band later,
    # or if the two differ by more than one sample.
    if "residual_ppo_adaptive" not in pretrained.available():
        pytest.skip("residual_ppo_adaptive is not shipped")
    import rowbot_baselines
    from rowbot_agents.plants import evaluate_plants, plant_set

    policies = {"adaptive": lambda env: rowbot_baselines.make("adaptive_dynamic", env),
                "residual": lambda env: rowbot_agents.load("residual_ppo_adaptive", env)}
    if "ppo" in pretrained.available():  # the direct agent: its start is slower at times
        policies["ppo"] = lambda env: rowbot_agents.load("ppo", env)
    records = evaluate_plants(policies, plant_set("held_out")[:4])
    counts: dict[str, list[int]] = {name: [] for name in policies}
    for r in records:
        out = np.abs(r.error[1:]) > 0.025
        assert out.any()  # the start from rest is outside the band
        limit = 5.0 if r.policy == "ppo" else 3.0  # [s] after the start
        assert r.time[1:][out].max() <= limit, (r.policy, r.dynamics)
        counts[r.policy].append(int(out.sum()))
    assert all(abs(a - b) <= 1 for a, b in zip(counts["adaptive"], counts["residual"]))


def test_stored_learning_curve_levels_are_the_baselines_on_the_validation_plants():
    # rowbot_agents.ship stores the baselines' levels in each curve file (the row crop's take a
    # minute to compute); recomputing them on the figure eight must give the same numbers.
    from rowbot_agents.ship import baseline_levels, task_of

    names = [n for n in pretrained.available() if task_of(n) == "figure_eight"
             and (pretrained.DIRECTORY / f"{n}_curve.npz").exists()]
    if not names:
        pytest.skip("no shipped figure-eight curve")
    data = np.load(pretrained.DIRECTORY / f"{names[0]}_curve.npz")
    stored = dict(zip(data["baseline_names"].tolist(), data["baseline_levels"].tolist()))
    assert stored == baseline_levels("figure_eight")
    for name in pretrained.available():  # every shipped curve carries its levels
        curve = pretrained.DIRECTORY / f"{name}_curve.npz"
        if curve.exists():
            assert "baseline_levels" in np.load(curve)


def test_compare_agent_is_run_with_quick_or_refused_with_a_message(tmp_path, capsys):
    """``--agent`` is honoured by ``--quick`` (which otherwise runs the baselines only),
    and refused when ``--controllers`` leaves it out or no task fits it."""
    from rowbot_scripts import compare

    mine = tmp_path / "mine.zip"
    mine.write_bytes((pretrained.DIRECTORY / "ppo.zip").read_bytes())
    assert compare.main(["--quick", "--tasks", "figure_eight", "--seeds", "0", "--duration",
                         "1", "--no-figures", "--no-progress", "--out", str(tmp_path / "out"),
                         "--agent", str(mine)]) == 0
    assert "| user:mine |" in (tmp_path / "out" / "table.md").read_text()
    for extra, message in ((["--controllers", "kinematic"], "is not in --controllers; add "
                             "user:mine"),
                           (["--tasks", "row_crop"], "fits none of the tasks")):
        with pytest.raises(SystemExit):
            compare.main(["--quick", "--no-figures", "--no-progress", "--out",
                          str(tmp_path / "x"), "--agent", str(mine), *extra])
        assert message in capsys.readouterr().err
    assert "user:NAME" in compare.build_parser([], []).format_help()


def test_ship_writes_where_the_user_says_not_into_the_installed_package(capsys):
    """``python -m rowbot_agents.ship NAME RUN`` defaults to ``shipped/`` in the current
    folder; the installed package's pretrained folder only when ``--into`` names it."""
    import inspect

    from rowbot_agents import ship as S

    with pytest.raises(SystemExit):
        S.main(["--help"])
    assert "--into DIR" in capsys.readouterr().out
    assert S.USER_DIRECTORY == Path("shipped") and not S.USER_DIRECTORY.is_absolute()
    assert inspect.signature(S.ship).parameters["directory"].default == pretrained.DIRECTORY
    source = inspect.getsource(S.ship)
    assert "DIRECTORY" not in source.split('"""')[-1]  # every file goes to `directory`


def test_learning_curve_figure_ranks_the_row_crop_by_weeds_and_lateral_error(tmp_path):
    """A curve file with the row crop's weeds and lateral RMS gets their panels; runs
    ended early are crossed with their count; the log axes are labelled at 1, 2, 5; the
    baselines include pure pursuit."""
    import matplotlib.pyplot as plt

    from rowbot_scripts import agent_study

    names = ["kinematic", "dynamic", "adaptive_dynamic", "mrac", "pure_pursuit"]
    np.savez(tmp_path / "mine_curve.npz", timesteps=np.array([100, 200, 300]),
             settled_rms=np.full((3, 4), 0.2), runaways=np.array([4, 4, 0]),
             lateral_rms=np.full((3, 4), 0.011), weeds_treated=np.full((3, 4), 0.9),
             baseline_names=np.array(names), baseline_levels=np.linspace(0.01, 0.2, 5))
    seen = {}
    close = plt.close
    plt.close = lambda fig=None: seen.setdefault("fig", fig)
    try:
        assert agent_study.learning_curve("mine", tmp_path / "out", task="row_crop",
                                          directory=tmp_path) is not None
    finally:
        plt.close = close
    fig = seen["fig"]
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert any("weeds" in t for t in labels) and any("lateral RMS" in t for t in labels)
    top = fig.axes[0]
    legend = [t.get_text() for t in top.get_legend().get_texts()]
    assert "pure pursuit" in legend and any("ended early (of 4)" in t for t in legend)
    assert [t.get_text() for t in top.texts] == ["4/4"]  # the count, where it changes
    fig.canvas.draw()
    ticks = [t.get_text() for t in top.get_yticklabels() if t.get_text()]
    assert len(ticks) >= 3 and all("10^" not in t and "$" not in t for t in ticks)
    close(fig)


def test_validation_callback_records_the_row_crops_lateral_error_and_weeds():
    from rowbot_agents.callbacks import TrackingEvalCallback

    cb = TrackingEvalCallback(gym.make("RowBot/RowCrop-v0"))
    steps = [{"tracking_error": 0.1, "row": -1, "lateral_error": 0.5},
             {"tracking_error": 0.1, "row": 0, "lateral_error": 0.03},
             {"tracking_error": 0.1, "row": 0, "lateral_error": -0.04}]
    for k, info in enumerate(steps):
        done = k == len(steps) - 1
        if done:
            info = {**info, "is_success": True, "weeds_total": 10.0, "weeds_treated": 7.0}
        cb._log_success_callback({"i": 0, "info": info, "done": done}, {})
    (settled, runaway, lateral, weeds), = cb._episodes
    assert not runaway and weeds == pytest.approx(0.7)
    assert lateral == pytest.approx(np.sqrt((0.03 ** 2 + 0.04 ** 2) / 2))  # in the rows only


def test_a_zip_without_its_card_loads_with_a_warning_naming_what_is_missing(tmp_path):
    """Issue 20: a copied zip without its .json ran on the raw observation (settling at
    54 cm for the shipped PPO) with no word; it now warns that the pipeline is unknown."""
    copy = tmp_path / "ppo_copy.zip"
    copy.write_bytes((pretrained.DIRECTORY / "ppo.zip").read_bytes())
    with pytest.warns(UserWarning, match="has no model card .*ppo_copy.json.* raw observation"):
        agent = rowbot_agents.load(str(copy), gym.make(rowbot_env.FIGURE_EIGHT_ID), trust=True)
    assert agent.pipeline["residual"] is None
