"""rowbot_agents.sb3_vec.SB3VecEnv: Stable-Baselines3's VecEnv API over the native vector env,
checked against SB3's own DummyVecEnv of single envs and by SB3 itself (PPO.learn,
evaluate_policy)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from stable_baselines3 import PPO
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor

from rowbot_agents.sb3_vec import SB3VecEnv, make_sb3_vec_env, unbatch_infos
from rowbot_env import FIGURE_EIGHT_ID

SHORT = {"max_episode_steps": 30, "max_error": 0.4}
ROOT = Path(__file__).resolve().parents[1]


def adapter(n=3, keep_info=True, **kwargs):
    return make_sb3_vec_env(FIGURE_EIGHT_ID, n, keep_info=keep_info, **{**SHORT, **kwargs})


def dummy(n=3, **kwargs):
    return DummyVecEnv([lambda: gym.make(FIGURE_EIGHT_ID, **{**SHORT, **kwargs})
                        for _ in range(n)])


def actions(n, steps, seed=0):
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-1, 1, (n, 2)) * [1.0, 3.0]).astype(np.float32) for _ in range(steps)]


def test_same_as_sb3_dummy_vec_env_of_single_envs():
    ours, theirs = adapter(), dummy()
    assert isinstance(ours, VecEnv)
    assert ours.observation_space == theirs.observation_space
    assert ours.action_space == theirs.action_space
    assert ours.seed(4) == theirs.seed(4) == [4, 5, 6]
    np.testing.assert_allclose(ours.reset(), theirs.reset(), atol=1e-6)
    dones, time_limits = 0, 0
    for a in actions(3, 120):
        obs, rew, done, infos = ours.step(a)
        obs2, rew2, done2, infos2 = theirs.step(a)
        np.testing.assert_allclose(obs, obs2, atol=1e-6)
        np.testing.assert_allclose(rew, rew2, atol=1e-6)
        assert rew.dtype == rew2.dtype and obs.dtype == obs2.dtype
        np.testing.assert_array_equal(done, done2)
        for i in range(3):
            assert infos[i].keys() == infos2[i].keys()
            assert infos[i]["TimeLimit.truncated"] == infos2[i]["TimeLimit.truncated"]
            np.testing.assert_allclose(infos[i]["state"], infos2[i]["state"], atol=1e-9)
            assert ours.reset_infos[i].keys() == theirs.reset_infos[i].keys()
            assert ours.reset_infos[i]["tracking_error"] == pytest.approx(
                theirs.reset_infos[i]["tracking_error"], abs=1e-9)
            if done[i]:
                np.testing.assert_allclose(infos[i]["terminal_observation"],
                                           infos2[i]["terminal_observation"], atol=1e-6)
        dones += int(done.sum())
        time_limits += sum(info["TimeLimit.truncated"] for info in infos)
    assert dones > time_limits > 0  # episodes ended by the time limit and by the error


def test_keep_info_false_keeps_only_what_sb3_needs():
    env = adapter(keep_info=False, max_episode_steps=2)
    env.reset()
    _, _, done, infos = env.step(np.zeros((3, 2), np.float32))
    assert not done.any() and all(info == {"TimeLimit.truncated": False} for info in infos)
    _, _, done, infos = env.step(np.zeros((3, 2), np.float32))
    assert done.all() and all(info["TimeLimit.truncated"] for info in infos)
    assert all(info["terminal_observation"].shape == env.observation_space.shape
               for info in infos)


def test_ppo_learns_on_it_and_evaluate_policy_runs():
    env = VecMonitor(adapter(2))
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    assert model.num_timesteps >= 128
    assert len(model.ep_info_buffer) > 0  # VecMonitor saw whole episodes through the adapter
    rewards, lengths = evaluate_policy(model, env, n_eval_episodes=4,
                                       return_episode_rewards=True)
    assert len(rewards) == 4 and all(np.isfinite(rewards)) and all(0 < n <= 30 for n in lengths)


class Still:
    """A policy object with SB3's predict: stand still."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(obs), 2), dtype=np.float32), state


class Follow:
    """Drive towards the first preview point (x forward, y left in the body frame)."""

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        ahead = obs[:, 12:14]
        return np.stack([0.3 + 1.0 * ahead[:, 0], 3.0 * ahead[:, 1]], -1).astype(np.float32), state


def test_evaluate_policy_of_policy_objects_tells_them_apart():
    env = VecMonitor(adapter(4, max_episode_steps=60, max_error=1.0))
    env.seed(0)
    still, _ = evaluate_policy(Still(), env, n_eval_episodes=4)
    env.seed(0)
    follow, _ = evaluate_policy(Follow(), env, n_eval_episodes=4)
    assert follow > still  # following the reference earns more than standing still


def test_evaluate_policy_of_a_baseline():
    rowbot_baselines = pytest.importorskip("rowbot_baselines")
    env = VecMonitor(adapter(2, max_episode_steps=100, max_error=1.0))
    controller = rowbot_baselines.make("kinematic", env)
    env.seed(1)
    mean, _ = evaluate_policy(controller, env, n_eval_episodes=2)
    env.seed(1)
    still, _ = evaluate_policy(Still(), env, n_eval_episodes=2)
    assert mean > still and np.isfinite(mean)


def test_attributes_methods_and_rendering():
    env = adapter(3, render_mode="rgb_array")
    assert env.get_attr("dt") == [0.05] * 3 and env.get_attr("a", [0, 2]) == [0.1, 0.1]
    assert env.get_attr("command_limit")[0] == (1.0, 3.0)
    assert env.get_attr("observation_layout")[1].size == env.observation_space.shape[0]
    assert env.get_attr("task")[0].max_error == 0.4
    env.seed(10)
    env.reset()
    assert env.get_attr("np_random_seed") == [10, 11, 12]
    assert env.has_attr("dt") and not env.has_attr("no_such_attribute")
    env.set_attr("max_episode_steps", 5)
    assert env.get_attr("max_episode_steps") == [5, 5, 5]
    with pytest.raises(ValueError, match="all 3 envs"):
        env.set_attr("max_episode_steps", 7, indices=[0])
    frames = env.env_method("render", indices=[1])
    assert len(frames) == 1 and frames[0].ndim == 3
    assert env.env_is_wrapped(Monitor) == [False] * 3
    frames = env.get_images()
    assert len(frames) == 3 and frames[0].shape[-1] == 3
    tiled = env.render(mode="rgb_array")
    assert tiled.ndim == 3 and tiled.shape[0] >= frames[0].shape[0]


def test_set_options_state_is_stacked():
    env = adapter(2)
    starts = [[0.0, 0.0, 0.2, 0.0, 0.0], [0.1, -0.2, 1.0, 0.0, 0.0]]
    env.set_options([{"state": starts[0]}, {"state": starts[1]}])
    env.reset()
    np.testing.assert_allclose([info["state"] for info in env.reset_infos], starts)
    env.set_options([{"state": starts[0]}, {}])
    with pytest.raises(ValueError, match="same option keys"):
        env.reset()


def test_bad_input():
    with pytest.raises(TypeError, match="VectorEnv"):
        SB3VecEnv(gym.make(FIGURE_EIGHT_ID))
    cartpole = gym.make_vec("CartPole-v1", num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(cartpole)
    with pytest.raises(ValueError, match="autoreset_mode=AutoresetMode.SAME_STEP"):
        SB3VecEnv(gym.make_vec(FIGURE_EIGHT_ID, num_envs=2))  # NEXT_STEP by default
    with pytest.raises(TypeError, match="autoreset_mode"):
        make_sb3_vec_env(FIGURE_EIGHT_ID, 2, autoreset_mode=AutoresetMode.NEXT_STEP)
    env = adapter(2)
    with pytest.raises(RuntimeError, match="step_async"):
        env.step_wait()
    env.reset()
    with pytest.raises(ValueError, match="actions"):
        env.step(np.zeros((3, 2), np.float32))


def test_sync_vector_env_with_same_step_works_too():
    venv = gym.make_vec(FIGURE_EIGHT_ID, num_envs=2, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP}, **SHORT)
    env = SB3VecEnv(venv)
    env.reset()
    obs, _, _, infos = env.step(np.zeros((2, 2), np.float32))
    assert obs.shape == (2, 22) and "tracking_error" in infos[0]


def test_unbatch_infos_respects_masks():
    infos = {"a": np.array([1.0, 2.0]), "_a": np.array([True, False]),
             "b": {"c": np.array([[1, 2], [3, 4]]), "_c": np.array([False, True])},
             "_b": np.array([False, True])}
    out = unbatch_infos(infos, 2)
    assert out[0] == {"a": 1.0} and out[1]["b"]["c"].tolist() == [3, 4]
    assert "a" not in out[1]
    only = unbatch_infos(infos, 2, indices=[1])  # the dicts of some envs only
    assert len(only) == 1 and only[0]["b"]["c"].tolist() == [3, 4] and "a" not in only[0]


def test_train_script_quick_saves_a_model(tmp_path):
    result = subprocess.run([sys.executable, "scripts/minimal_training.py", "--quick", "--out",
                             str(tmp_path)], check=False, capture_output=True, text=True,
                            timeout=300, cwd=ROOT)
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "ppo_figureeight_v0.json").read_text())
    assert report["timesteps"] >= 512 and (tmp_path / "ppo_figureeight_v0.zip").exists()
    model = PPO.load(tmp_path / "ppo_figureeight_v0.zip", device="cpu")
    assert model.observation_space.shape == (22,)
    elsewhere = tmp_path / "cwd"
    elsewhere.mkdir()
    bad = subprocess.run([sys.executable, str(ROOT / "scripts/minimal_training.py"),
                          "--timesteps", "0"],
                         check=False, capture_output=True, text=True, timeout=120, cwd=elsewhere)
    assert bad.returncode == 2 and "--timesteps" in bad.stderr
    assert not any(elsewhere.iterdir())  # refused arguments leave no (empty) results/agents/
