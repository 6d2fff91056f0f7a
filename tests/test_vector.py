"""The native vector environment: the same numbers as N single environments, Gymnasium's
vector API (the three autoreset modes, per-env seeding, masked infos) and its errors."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv

import rowbot_env
from rowbot_env import ENV_SPECS, FIGURE_EIGHT_ID, FIGURE_EIGHT_V1_ID
from rowbot_env.envs.vector_env import TrackingVectorEnv
from rowbot_env.tasks.figure_eight.figure_eight_env import FigureEightEnv, FigureEightVectorEnv

SAME_STEP = {"autoreset_mode": AutoresetMode.SAME_STEP}
MODES = [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED]


def native(n, env_id=FIGURE_EIGHT_ID, **kwargs):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        **kwargs)


def sync(n, mode=AutoresetMode.SAME_STEP, env_id=FIGURE_EIGHT_ID, **kwargs):
    return gym.make_vec(env_id, num_envs=n, vectorization_mode="sync",
                        vector_kwargs={"autoreset_mode": mode}, **kwargs)


def assert_close(a, b, path="", atol=1e-9):
    """Same structure and types, masks and booleans equal, numbers equal to round-off."""
    assert type(a) is type(b), f"{path}: {type(a)} != {type(b)}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"{path}: keys {sorted(a)} != {sorted(b)}"
        for key in a:
            assert_close(a[key], b[key], f"{path}/{key}", atol)
    elif isinstance(a, tuple):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b)):
            assert_close(x, y, f"{path}[{k}]", atol)
    elif isinstance(a, np.ndarray):
        assert a.shape == b.shape and a.dtype == b.dtype, f"{path}: {a.shape} {a.dtype} != {b.shape} {b.dtype}"
        if a.dtype == object:
            for i, (x, y) in enumerate(zip(a, b)):
                assert (x is None) == (y is None), f"{path}[{i}]"
                if x is not None:
                    assert_close(x, y, f"{path}[{i}]", atol)
        elif a.dtype == bool:
            np.testing.assert_array_equal(a, b, err_msg=path)
        else:
            np.testing.assert_allclose(a, b, rtol=0, atol=atol, err_msg=path)
    else:
        assert a == pytest.approx(b, abs=atol), path


def random_actions(n, steps, seed=0):
    rng = np.random.default_rng(seed)
    scale = np.array([1.2, 3.5], dtype=np.float32)  # a little past the limits: saturation
    return [(rng.uniform(-1, 1, (n, 2)) * scale).astype(np.float32) for _ in range(steps)]


# -------------------------------------------------------------------- registration
@pytest.mark.parametrize("env_id", sorted(ENV_SPECS))
def test_every_task_has_a_native_vector_env(env_id):
    assert ENV_SPECS[env_id]["vector_entry_point"]
    venv = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point")
    single = gym.make(env_id)
    assert isinstance(venv, VectorEnv) and isinstance(venv.unwrapped, TrackingVectorEnv)
    assert venv.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP  # Gymnasium's default
    assert venv.num_envs == 3
    assert venv.single_observation_space == single.observation_space
    assert venv.single_action_space == single.action_space
    assert venv.action_space.shape == (3, 2)
    assert venv.observation_space.shape == (3, *single.observation_space.shape)
    assert venv.unwrapped.max_episode_steps is None  # the task's episode_steps apply
    base = single.unwrapped
    for name in ("dt", "a", "command_limit"):
        assert getattr(venv.unwrapped, name) == getattr(base, name)
    config, single_config = venv.unwrapped.config, base.config
    assert repr(config.pop("trajectory", None)) == repr(single_config.pop("trajectory", None))
    assert config == single_config
    assert venv.unwrapped.observation_layout.slices == base.observation_layout.slices


def test_default_vectorization_mode_is_the_native_one():
    venv = gym.make_vec(FIGURE_EIGHT_ID, num_envs=2)
    assert isinstance(venv.unwrapped, FigureEightVectorEnv)


# ------------------------------------------------------------ equality with N envs
CONFIGS = [
    pytest.param({"max_error": 0.35}, id="default-small-max-error"),
    pytest.param({"max_error": 0.5, "dynamics": "slow", "theta": "wheelchair_55kg",
                  "disturbance": (0.02, -0.01, 0.0, 0.05, -0.2), "preview_steps": 2},
                 id="slow-wheelchair-disturbed"),
    pytest.param({"trajectory": "circle", "preview_steps": 0, "dt": 0.1}, id="circle-no-preview"),
]


@pytest.mark.parametrize("env_id", [FIGURE_EIGHT_ID, FIGURE_EIGHT_V1_ID])
@pytest.mark.parametrize("mode", MODES, ids=[m.value for m in MODES])
@pytest.mark.parametrize("config", CONFIGS)
def test_same_results_as_sync_vector_env_of_single_envs_across_autoresets(config, mode, env_id):
    n, steps = 5, 150
    ours = native(n, env_id, max_episode_steps=40, autoreset_mode=mode, **config)
    theirs = sync(n, mode, env_id, max_episode_steps=40, **config)
    assert ours.metadata["autoreset_mode"] is mode
    assert_close(ours.reset(seed=11), theirs.reset(seed=11))
    ends = {"terminated": 0, "truncated": 0}
    for actions in random_actions(n, steps):
        a, b = ours.step(actions), theirs.step(actions)
        assert_close(a[0], b[0], "obs", atol=1e-6)  # float32
        assert_close(a[1], b[1], "reward")
        np.testing.assert_array_equal(a[2], b[2])
        np.testing.assert_array_equal(a[3], b[3])
        assert_close(a[4], b[4], "info", atol=1e-6)
        ends["terminated"] += int(a[2].sum())
        ends["truncated"] += int(a[3].sum())
        done = a[2] | a[3]
        if mode is AutoresetMode.DISABLED and done.any():  # the caller resets them
            assert_close(ours.reset(options={"reset_mask": done}),
                         theirs.reset(options={"reset_mask": done}))
    # both kinds of episode end (and so both autoreset paths) happened
    assert ends["terminated"] > 0 and ends["truncated"] > 0, ends


def test_same_results_as_single_envs_driven_by_hand():
    """N plain single envs, env i seeded s + i, reset by hand when they end."""
    n, seed = 4, 7
    venv = native(n, max_episode_steps=30, max_error=0.4, **SAME_STEP)
    envs = [gym.make(FIGURE_EIGHT_ID, episode_steps=30, max_error=0.4) for _ in range(n)]
    obs, _ = venv.reset(seed=seed)
    for i, env in enumerate(envs):
        np.testing.assert_allclose(obs[i], env.reset(seed=seed + i)[0], atol=1e-6)
    resets = 0
    for actions in random_actions(n, 100, seed=1):
        obs, reward, terminated, truncated, info = venv.step(actions)
        for i, env in enumerate(envs):
            o, r, te, tr, inf = env.step(actions[i])
            assert (te, tr) == (terminated[i], truncated[i])
            assert r == pytest.approx(reward[i], abs=1e-9)
            if te or tr:
                resets += 1
                assert info["_final_obs"][i] and info["_final_info"][i]
                np.testing.assert_allclose(info["final_obs"][i], o, atol=1e-6)
                assert info["final_info"]["tracking_error"][i] == pytest.approx(
                    inf["tracking_error"], abs=1e-9)
                o, inf = env.reset()
            np.testing.assert_allclose(obs[i], o, atol=1e-6)
            np.testing.assert_allclose(info["state"][i], inf["state"], atol=1e-9)
            assert info["time"][i] == pytest.approx(inf["time"])
    assert resets > 0


def test_long_episode_stays_equal_past_the_reference_table_block():
    """Past the first block of the tabulated reference (1024 steps) the numbers go on."""
    config = {"max_error": 1e6, "episode_steps": 2000}  # never ends in the test
    ours = native(2, **config)
    theirs = gym.vector.SyncVectorEnv([lambda: FigureEightEnv(**config) for _ in range(2)])
    ours.reset(seed=0)
    theirs.reset(seed=0)
    for actions in random_actions(2, 1300, seed=2):
        a, b = ours.step(actions * 0.3), theirs.step(actions * 0.3)
        np.testing.assert_allclose(a[0], b[0], rtol=1e-6, atol=1e-5)
        np.testing.assert_allclose(a[1], b[1], atol=1e-9)
    np.testing.assert_array_equal(ours.unwrapped.core.steps, [1300, 1300])
    assert a[4]["time"][0] == pytest.approx(1300 * 0.05)


# ------------------------------------------------------------------- seeding
def test_reset_seed_int_list_and_none():
    venv = native(3)
    obs_a, _ = venv.reset(seed=5)
    obs_b, _ = venv.reset(seed=5)
    np.testing.assert_array_equal(obs_a, obs_b)
    assert not np.allclose(obs_a[0], obs_a[1])  # env i gets seed 5 + i
    assert venv.unwrapped.np_random_seed == (5, 6, 7)
    obs_c, _ = venv.reset(seed=[6, 7, 8])
    np.testing.assert_array_equal(obs_c[:2], obs_a[1:])
    obs_d, _ = venv.reset()  # continues the generators: new starts
    assert not np.allclose(obs_d, obs_c)
    assert len(venv.unwrapped.np_random) == 3
    with pytest.raises(ValueError, match="3 seeds"):
        venv.reset(seed=[1, 2])


def test_reset_state_option_and_reset_mask():
    venv = native(3)
    venv.reset(seed=0)
    starts = np.array([[0.0, 0.0, 0.3, 0.1, 0.0], [0.1, -0.1, 1.0, 0.0, 0.2],
                       [-0.2, 0.1, -1.0, 0.0, 0.0]])
    obs, info = venv.reset(options={"state": starts})
    np.testing.assert_allclose(info["state"], starts)
    single = gym.make(FIGURE_EIGHT_ID)
    np.testing.assert_allclose(obs[1], single.reset(options={"state": starts[1]})[0], atol=1e-7)
    stepped, *_ = venv.step(np.full((3, 2), 0.2, dtype=np.float32))
    kept = stepped.copy()
    mask = np.array([False, True, False])
    obs2, info2 = venv.reset(seed=1, options={"reset_mask": mask})
    np.testing.assert_array_equal(stepped, kept)  # the returned array is not reused
    np.testing.assert_array_equal(obs2[[0, 2]], kept[[0, 2]])
    assert not np.allclose(obs2[1], kept[1])
    np.testing.assert_array_equal(info2["_time"], mask)
    assert info2["time"][1] == 0.0
    np.testing.assert_array_equal(venv.unwrapped.core.steps, [1, 0, 1])


def test_reset_errors_name_the_option():
    venv = native(2)
    with pytest.raises(ValueError, match=r"options\['state'\].*\(2, 5\)"):
        venv.reset(options={"state": np.zeros((3, 5))})
    with pytest.raises(ValueError, match=r"options\['state'\]"):
        venv.reset(options={"state": [[0, 0, 0, 0, np.nan]] * 2})
    with pytest.raises(ValueError, match="unknown"):
        venv.reset(options={"start": np.zeros((2, 5))})
    with pytest.raises(ValueError, match="first reset"):
        venv.reset(options={"reset_mask": np.array([True, False])})
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="reset_mask"):
        venv.reset(options={"reset_mask": np.array([1, 0])})


# ------------------------------------------------------------- step and errors
def test_step_errors_name_actions():
    venv = native(3)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros((3, 2)))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions.*shape \(3, 2\)"):
        venv.step(np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"actions.*shape \(3, 2\)"):
        venv.step(np.zeros(6))
    bad = np.zeros((3, 2))
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="actions must be finite"):
        venv.step(bad)
    with pytest.raises(ValueError, match="actions"):
        venv.step("fast")


def test_config_keywords_are_the_single_envs():
    with pytest.raises(TypeError, match="unknown configuration keyword"):
        native(2, max_eror=1.0)
    with pytest.raises(ValueError, match="dt"):
        native(2, dt=-1.0)
    with pytest.raises(ValueError, match="num_envs"):
        FigureEightVectorEnv(num_envs=0)
    with pytest.raises(ValueError, match="max_episode_steps"):
        FigureEightVectorEnv(num_envs=2, max_episode_steps=0)
    with pytest.raises(ValueError, match="render_mode"):
        FigureEightVectorEnv(num_envs=2, render_mode="human")
    venv = native(2, dynamics="fast", command_limit=(0.5, 2.0))
    assert venv.unwrapped.config["accel_limit"] == rowbot_env.DYNAMICS_PRESETS["fast"]
    assert venv.action_space.high.tolist() == [[0.5, 2.0], [0.5, 2.0]]


def test_same_step_truncation_returns_reset_obs_and_final_obs():
    venv = native(2, max_episode_steps=3, **SAME_STEP)
    obs0, _ = venv.reset(seed=0)
    for _ in range(3):
        obs, _, terminated, truncated, info = venv.step(np.zeros((2, 2), np.float32))
    assert truncated.all() and not terminated.any()
    assert info["_final_obs"].all() and info["final_info"]["time"] == pytest.approx([0.15, 0.15])
    np.testing.assert_array_equal(info["time"], [0.0, 0.0])  # already reset (SAME_STEP)
    assert not np.allclose(obs, obs0)  # new starts from the generators
    assert not np.allclose(info["final_obs"][0], obs[0])


def test_next_step_truncation_returns_last_obs_then_reset_obs():
    venv = native(2, max_episode_steps=3)
    venv.reset(seed=0)
    for _ in range(3):
        obs, _, terminated, truncated, info = venv.step(np.zeros((2, 2), np.float32))
    assert truncated.all() and not terminated.any() and "final_obs" not in info
    assert info["time"] == pytest.approx([0.15, 0.15])  # the episode's last step
    single = gym.make(FIGURE_EIGHT_ID)
    single.reset(seed=0)
    single_obs, _ = single.reset()  # env 0's second start
    obs, reward, terminated, truncated, info = venv.step(np.ones((2, 2), np.float32))
    np.testing.assert_array_equal(reward, [0.0, 0.0])  # the action is ignored
    assert not terminated.any() and not truncated.any()
    np.testing.assert_array_equal(info["time"], [0.0, 0.0])
    np.testing.assert_allclose(obs[0], single_obs, atol=1e-7)
    np.testing.assert_array_equal(info["command"], np.zeros((2, 2)))
    obs, reward, *_ = venv.step(np.zeros((2, 2), np.float32))
    assert (reward != 0.0).all() and info["time"] == pytest.approx([0.0, 0.0])


def test_autoreset_mode_is_checked():
    assert native(2, autoreset_mode="SameStep").metadata["autoreset_mode"] is \
        AutoresetMode.SAME_STEP
    with pytest.raises(ValueError, match="autoreset_mode must be one of"):
        native(2, autoreset_mode="sometimes")


@pytest.mark.parametrize("mode", MODES[:2], ids=[m.value for m in MODES[:2]])
def test_gymnasium_vector_conventions(mode):
    """Spaces contain what is returned, arrays are fresh, a Gymnasium vector wrapper
    that reads the autoreset mode records the right episodes."""
    venv = gym.wrappers.vector.RecordEpisodeStatistics(
        native(3, max_episode_steps=10, autoreset_mode=mode))
    obs, info = venv.reset(seed=0)
    assert venv.observation_space.contains(obs)
    returns, lengths, recorded = np.zeros(3), np.zeros(3, int), []
    previous, resetting = obs, np.zeros(3, dtype=bool)
    for actions in random_actions(3, 25, seed=3):
        actions = np.clip(actions, venv.action_space.low, venv.action_space.high)
        assert venv.action_space.contains(actions)
        obs, reward, terminated, truncated, info = venv.step(actions)
        assert obs is not previous and not np.shares_memory(obs, previous)
        assert venv.observation_space.contains(obs)
        assert reward.dtype == np.float64 and terminated.dtype == truncated.dtype == np.bool_
        counted = ~resetting  # NEXT_STEP: a reset step belongs to no episode
        returns[counted] += reward[counted]
        lengths[counted] += 1
        for i in np.flatnonzero(terminated | truncated):
            recorded.append((i, returns[i], lengths[i]))
            assert info["episode"]["r"][i] == pytest.approx(returns[i], rel=1e-5)
            assert info["episode"]["l"][i] == lengths[i]
            returns[i], lengths[i] = 0.0, 0
        if mode is AutoresetMode.NEXT_STEP:
            resetting = terminated | truncated
        previous = obs
    assert len(recorded) >= 6


def test_render_rgb_array_one_frame_per_env():
    venv = native(2, render_mode="rgb_array")
    venv.reset(seed=0)
    venv.step(np.full((2, 2), 0.3, np.float32))
    frames = venv.render()
    assert len(frames) == 2 and frames[0].shape[2] == 3 and frames[0].dtype == np.uint8
    assert not np.array_equal(frames[0], frames[1])  # two robots, two starts
    assert native(2).render() is None


def test_info_layout_is_the_single_envs():
    venv = native(2)
    _, info = venv.reset(seed=0)
    single = gym.make(FIGURE_EIGHT_ID)
    _, single_info = single.reset(seed=0)
    assert set(info) == {*single_info, *(f"_{k}" for k in single_info)}
    assert set(info["reference"]) == {*single_info["reference"],
                                      *(f"_{k}" for k in single_info["reference"])}
    assert info["state"].shape == (2, 5) and info["time"].shape == (2,)
    assert math.isclose(info["tracking_error"][0], single_info["tracking_error"], abs_tol=1e-12)


def test_stateful_baseline_in_next_step_mode_sees_the_same_episodes_as_in_same_step():
    """The documented loop: in NEXT_STEP mode an observation is an episode's first where
    the *previous* step ended an episode; the adaptive controller's memory then resets
    at the same observations as in SAME_STEP mode, and the episodes are the same."""
    import rowbot_baselines

    n, kwargs = 3, {"max_episode_steps": 25, "max_error": 0.3, "dynamics": "slow"}
    rewards = {}
    for mode in (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP):
        venv = native(n, autoreset_mode=mode, **kwargs)
        controller = rowbot_baselines.make("adaptive_dynamic", venv)
        obs, _ = venv.reset(seed=4)
        starts, ended = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
        per_env = [[] for _ in range(n)]
        for _ in range(90):
            action, _ = controller.predict(obs, episode_start=starts)
            obs, reward, terminated, truncated, _ = venv.step(action)
            for i in np.flatnonzero(~ended):  # NEXT_STEP: skip the reset steps (reward 0)
                per_env[i].append(reward[i])
            if mode is AutoresetMode.NEXT_STEP:
                starts, ended = ended, terminated | truncated  # reset next step
            else:
                starts = terminated | truncated  # already reset
        rewards[mode] = per_env
    for same, nxt in zip(rewards[AutoresetMode.SAME_STEP], rewards[AutoresetMode.NEXT_STEP]):
        k = min(len(same), len(nxt))
        assert k > 60
        np.testing.assert_allclose(nxt[:k], same[:k], rtol=0, atol=1e-12)
