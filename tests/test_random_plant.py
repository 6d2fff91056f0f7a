"""RandomPlant sets each plant on the environment it wraps (``configure_plant``) and an
agent sees exactly what it sees in the environment ``gym.make`` builds with the plant's
keywords: observations, rewards, episode ends and infos, over several resets."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rowbot_env
from rowbot_agents import plants

STEPS = 60


def assert_same(a, b, where):
    if isinstance(a, dict):
        assert isinstance(b, dict) and sorted(a) == sorted(b), (where, sorted(a), sorted(b))
        for key in a:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif np.asarray(a).dtype == object:  # e.g. the trajectory of a config
        assert repr(a) == repr(b), where
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=where)


def compare(env_id, wrapper_kwargs, make_kwargs=None, resets=4, seed=3):
    """Run RandomPlant and, for each of its plants, the env ``gym.make`` builds with the
    plant's keywords, under the same actions; return the plants."""
    make_kwargs = dict(make_kwargs or {})
    env = plants.RandomPlant(gym.make(env_id, **make_kwargs), **wrapper_kwargs)
    rng = np.random.default_rng(11)
    seen = []
    for k in range(resets):
        obs, info = env.reset(seed=seed if k == 0 else None)
        plant = env.plant
        seen.append(plant)
        assert info["plant"] == plant.as_dict()
        ref = gym.make(env_id, **make_kwargs, **plant.env_kwargs())
        ref_obs, ref_info = ref.reset(seed=plant.seed)
        assert_same(obs, ref_obs, f"reset {k} obs")
        ref_info = {**ref_info, "plant": plant.as_dict()}  # RandomPlant's, at reset
        assert_same(info, ref_info, f"reset {k} info")
        for t in range(STEPS):
            action = rng.uniform(-0.6, 0.6, 2).astype(np.float32)
            got, want = env.step(action), ref.step(action)
            for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"),
                                  got, want):
                assert_same(x, y, f"reset {k} step {t} {name}")
            if got[2] or got[3]:
                break
        assert_same(env.unwrapped.config, ref.unwrapped.config, f"reset {k} config")
        ref.close()
    return env, seen


def test_random_plants_on_the_figure_eight_are_the_gym_make_plants():
    env, seen = compare(rowbot_env.FIGURE_EIGHT_ID, {})
    assert len({p.theta for p in seen}) == len(seen)  # a new plant at every reset
    assert {p.dynamics for p in seen} == {"slow", "fast"}


def test_a_fixed_plant_set_on_the_figure_eight():
    compare(rowbot_env.FIGURE_EIGHT_ID, {"plants": "validation", "index": 1, "stride": 5})


def test_random_plants_keep_the_env_keywords_and_its_randomisation():
    # other keywords stay; the core's own theta randomisation then draws around the
    # plant's theta, and info carries the plant at every step, as in gym.make's env
    compare(rowbot_env.FIGURE_EIGHT_ID, {}, {"dt": 0.04, "theta_spread": 0.2,
                                            "start_heading_std": 0.2}, resets=3)


def test_the_figure_eight_is_not_rebuilt():
    env = plants.RandomPlant(gym.make(rowbot_env.FIGURE_EIGHT_ID))
    base = env.unwrapped
    for seed in (0, None, None):
        env.reset(seed=seed)
        assert env.unwrapped is base
        assert base.config["start_position_std"] == env.plant.start_position_std
        assert base.config["dynamics"] == env.plant.dynamics
    _, info = env.reset()
    assert "plant" not in env.step(np.zeros(2, np.float32))[-1]  # as in gym.make's env
    assert "plant" in info


@pytest.mark.parametrize("wrapper_kwargs", [{"plants": "validation"}, {}])
def test_random_plants_on_the_row_crop_are_the_gym_make_plants(wrapper_kwargs):
    # the validation envs of rowbot-train put RandomPlant on the row crop too
    compare(rowbot_env.ROW_CROP_ID, wrapper_kwargs, resets=3)


def test_configure_plant_checks_as_gym_make_and_changes_nothing_on_an_error():
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID, dynamics="slow")
    base = env.unwrapped
    before = base.config
    with pytest.raises(TypeError, match="configure_plant.*dt"):
        base.configure_plant(dt=0.1)
    with pytest.raises(ValueError, match="start_position_std"):
        base.configure_plant(start_position_std=-1.0)
    with pytest.raises(ValueError, match="dynamics"):
        base.configure_plant(dynamics="warp")
    with pytest.raises(ValueError):
        base.configure_plant(theta=(1.0, 2.0))
    assert_same(base.config, before, "config")
    base.configure_plant(accel_limit=(0.5, 2.0))
    assert base.config["dynamics"] is None and tuple(base.config["accel_limit"]) == (0.5, 2.0)
    base.configure_plant(dynamics="paper")
    assert base.config["accel_limit"] is None


def test_core_configure_plant_refuses_other_fields():
    import dataclasses

    env = gym.make(rowbot_env.FIGURE_EIGHT_ID)
    core = env.unwrapped.core
    with pytest.raises(ValueError, match="differs in.*dt"):
        core.configure_plant(dataclasses.replace(core.config, dt=0.1))


def test_the_row_crop_is_not_rebuilt_and_its_route_follows_the_plant(monkeypatch):
    """Issue 16, item 7: RandomPlant sets each plant on the row crop it wraps (no
    ``gym.make`` per reset); a plant with other acceleration limits gets the route (and
    the episode length) gym.make builds for them."""
    env = plants.RandomPlant(gym.make(rowbot_env.ROW_CROP_ID))
    base = env.unwrapped
    made = []
    real_make = gym.make
    monkeypatch.setattr(gym, "make", lambda *a, **k: made.append(a) or real_make(*a, **k))
    routes = {}
    for seed in (0, None, None, None, None):
        env.reset(seed=seed)
        assert env.unwrapped is base
        routes[env.plant.dynamics] = (base.route.duration_s, base.task.episode_steps)
    assert made == []  # RandomPlant built no environment
    monkeypatch.setattr(gym, "make", real_make)
    assert set(routes) == {"slow", "fast"}  # the route changed between them ...
    assert routes["slow"][0] != routes["fast"][0]
    for dynamics, (duration, steps) in routes.items():  # ... to gym.make's
        ref = gym.make(rowbot_env.ROW_CROP_ID, dynamics=dynamics).unwrapped
        assert (ref.route.duration_s, ref.task.episode_steps) == (duration, steps)


def test_row_crop_configure_plant_checks_as_gym_make_and_changes_nothing_on_an_error():
    env = gym.make(rowbot_env.ROW_CROP_ID, episode_steps=300)
    base = env.unwrapped
    before, route = base.config, base.route
    with pytest.raises(TypeError, match="configure_plant.*field"):
        base.configure_plant(field={"n_rows": 2})
    with pytest.raises(ValueError, match="start_heading_std"):
        base.configure_plant(start_heading_std=-1.0)
    with pytest.raises(ValueError, match="dynamics"):
        base.configure_plant(dynamics="warp")
    assert_same(base.config, before, "config")
    assert base.route is route
    base.configure_plant(theta="pioneer3dx", start_position_std=0.05)  # same limits
    assert base.route is route and base.config["start_position_std"] == 0.05
    base.configure_plant(accel_limit=(0.3, 1.0))  # other limits: gym.make's route
    ref = gym.make(rowbot_env.ROW_CROP_ID, episode_steps=300, theta="pioneer3dx",
                   start_position_std=0.05, dynamics=None, accel_limit=(0.3, 1.0)).unwrapped
    assert base.route.duration_s == ref.route.duration_s != route.duration_s
    assert_same(base.config, ref.config, "config")  # episode_steps=300 kept
    obs, info = env.reset(seed=4)
    ref_obs, ref_info = ref.reset(seed=4)
    assert_same(obs, ref_obs, "reset obs")
    assert_same(info, ref_info, "reset info")
    for t in range(30):
        got, want = (e.step(np.array([0.3, 0.1], np.float32)) for e in (env, ref))
        for name, x, y in zip(("obs", "reward", "terminated", "truncated", "info"), got, want):
            assert_same(x, y, f"step {t} {name}")


def test_random_plant_refuses_an_env_without_configure_plant():
    with pytest.raises(TypeError, match="configure_plant"):
        plants.RandomPlant(gym.make("CartPole-v1"))
