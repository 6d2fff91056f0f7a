"""Issue 9, item 4: divergence ends an episode and never leaks NaN. Regression tests of
its reproductions: a non-finite or runaway state terminates with ``info["diverged"]``
while the observation and the reward stay finite, in the single and the vector env."""

from __future__ import annotations

import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from rowbot_env import FIGURE_EIGHT_ID
from rowbot_env.simulation.core import RUNAWAY_LIMITS

# The repro of item 4: theta3, theta5 large make u and omega run away under this command.
RUNAWAY = {"theta": [1.0, 0.015, -0.4, 0.53, 0.38, 0.76], "dynamics": "paper", "dt": 0.47,
           "trajectory": "line"}
RUNAWAY_ACTION = [-1.0, 2.6]


@pytest.fixture(autouse=True)
def runaway_starts_allowed(monkeypatch):
    """These tests start robots past the runaway limits to drive the divergence handling.
    ``reset(options={"state": ...})`` refuses such a start (issue 19: a reset state of 1e200
    was accepted and diverged at step 0; tests/test_reliability.py), so the bounds of the
    given starts are lifted here; the handling itself is what a state that runs away
    during an episode goes through."""
    from rowbot_env.simulation import core

    monkeypatch.setattr(core, "START_BOUNDS", tuple(
        (name, float("inf"), unit) for name, _, unit in core.START_BOUNDS))


def assert_finite_outputs(obs, reward):
    assert np.all(np.isfinite(obs)), obs
    assert np.all(np.isfinite(reward)), reward


def run_until_terminated(step, limit=200):
    """Step until terminated; every step's observation and reward finite."""
    for k in range(limit):
        obs, reward, terminated, truncated, info = step()
        assert_finite_outputs(obs, reward)
        if np.any(terminated):
            return k, obs, reward, info
        assert not np.any(truncated)
    raise AssertionError(f"not terminated in {limit} steps")


@pytest.mark.parametrize("integrator", ["auto", "numba"])
def test_the_vector_repro_terminates_with_diverged_and_finite_outputs(integrator):
    venv = gym.make_vec(FIGURE_EIGHT_ID, num_envs=1, vectorization_mode="vector_entry_point",
                        integrator=integrator, **RUNAWAY)
    obs, _ = venv.reset(options={"state": np.zeros((1, 5))})
    assert_finite_outputs(obs, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no overflow warnings either
        _, obs, reward, info = run_until_terminated(lambda: venv.step([RUNAWAY_ACTION]))
    assert info["diverged"].tolist() == [True]
    assert reward.tolist() == [-0.01]  # the worst a step can give: full effort, no tracking
    assert np.all(np.abs(obs) <= 1e7)
    # NEXT_STEP autoreset: the next step starts a new, finite episode.
    obs, reward, terminated, truncated, info = venv.step([RUNAWAY_ACTION])
    assert_finite_outputs(obs, reward)
    assert info["diverged"].tolist() == [False] and not terminated.any()
    assert np.all(np.isfinite(info["state"]))


def test_the_single_env_with_the_repro_plant_terminates_without_raising():
    env = gym.make(FIGURE_EIGHT_ID, **RUNAWAY)
    env.reset(options={"state": [0.0] * 5})
    _, _, _, info = run_until_terminated(lambda: env.step(RUNAWAY_ACTION))
    assert info["diverged"] is True


def test_the_single_env_from_a_huge_speed_terminates_never_a_math_domain_error():
    env = gym.make(FIGURE_EIGHT_ID)
    obs, info = env.reset(options={"state": [0.0, 0.0, 0.0, 1e200, 1e200]})
    assert_finite_outputs(obs, 0.0)
    assert info["diverged"] is True  # already past the limits at the start
    k, obs, reward, info = run_until_terminated(lambda: env.step([0.0, 0.0]))
    assert k == 0 and info["diverged"] is True
    assert reward == -0.01  # the worst a step can give (-reward_effort_weight)
    # Stepping on past the end (no reset) still gives finite numbers, no exception.
    for _ in range(3):
        obs, reward, terminated, _, info = env.step([1.0, 3.0])
        assert_finite_outputs(obs, reward)
        assert terminated and info["diverged"] is True


@pytest.mark.parametrize("start", [[0, 0, 0, 1e200, 1e200], [1e7, 0, 0, 0, 0],
                                   [0, 0, 0, 0, -2e3], [0, 0, 0, -150.0, 0]],
                         ids=["speeds 1e200", "x 1e7", "omega -2e3", "u -150"])
def test_every_runaway_start_gives_finite_outputs_in_the_vector_env(start):
    venv = gym.make_vec(FIGURE_EIGHT_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP)
    starts = np.array([start, [0.0, 0.0, 0.0, 0.0, 0.0]], dtype=np.float64)
    obs, info = venv.reset(seed=0, options={"state": starts})
    assert_finite_outputs(obs, 0.0)
    assert info["diverged"].tolist() == [True, False]
    obs, reward, terminated, _, info = venv.step(np.zeros((2, 2)))
    assert_finite_outputs(obs, reward)
    assert_finite_outputs(info["final_obs"][0], 0.0)
    assert terminated.tolist() == [True, False]
    assert info["final_info"]["diverged"].tolist() == [True, False]
    # SAME_STEP: the diverged robot starts again at once, at a finite state.
    assert np.all(np.isfinite(info["state"])) and not info["diverged"].any()


def test_a_huge_but_finite_heading_is_no_runaway():
    venv = gym.make_vec(FIGURE_EIGHT_ID, num_envs=1, vectorization_mode="vector_entry_point")
    env = gym.make(FIGURE_EIGHT_ID)
    start = [0.0, 0.0, 1e300, 0.0, 0.0]
    obs, info = venv.reset(options={"state": [start]})
    obs1, info1 = env.reset(options={"state": start})
    for _ in range(3):
        obs, reward, terminated, _, info = venv.step([[0.3, 0.0]])
        obs1, reward1, terminated1, _, info1 = env.step([0.3, 0.0])
        assert_finite_outputs(obs, reward)
        assert_finite_outputs(obs1, reward1)
        assert not info["diverged"][0] and not info1["diverged"]
        np.testing.assert_allclose(obs[0], obs1, rtol=0, atol=1e-6)


def test_a_runaway_robot_does_not_disturb_the_others():
    kwargs = {"vectorization_mode": "vector_entry_point", "num_envs": 3, **RUNAWAY}
    venv = gym.make_vec(FIGURE_EIGHT_ID, **kwargs)
    calm = gym.make_vec(FIGURE_EIGHT_ID, **kwargs)
    starts = np.zeros((3, 5))
    venv.reset(seed=0, options={"state": starts})
    calm.reset(seed=0, options={"state": starts})
    actions = np.array([RUNAWAY_ACTION, [0.1, 0.0], [0.2, 0.1]])
    calm_actions = actions.copy()
    calm_actions[0] = [0.0, 0.0]
    obs, _, terminated, _, info = venv.step(actions)
    obs2, _, _, _, info2 = calm.step(calm_actions)
    assert terminated[0] and info["diverged"][0]
    np.testing.assert_array_equal(obs[1:], obs2[1:])
    np.testing.assert_array_equal(info["state"][1:], info2["state"][1:])


def test_the_runaway_limits_are_documented_numbers():
    assert RUNAWAY_LIMITS == {"position_m": 1e6, "speed_m_s": 100.0, "yaw_rate_rad_s": 1000.0}
    env = gym.make(FIGURE_EIGHT_ID)
    _, info = env.reset(options={"state": [0.0, 0.0, 0.0, 99.0, 0.0]})
    assert info["diverged"] is False
    _, info = env.reset(options={"state": [0.0, 0.0, 0.0, 101.0, 0.0]})
    assert info["diverged"] is True


def test_rendering_a_diverged_robot_draws_the_scene_without_it():
    env = gym.make(FIGURE_EIGHT_ID, render_mode="rgb_array", **RUNAWAY)
    env.reset(options={"state": [0.0] * 5})
    clean = env.render()
    info = env.step(RUNAWAY_ACTION)[4]
    assert info["diverged"] and not np.all(np.isfinite(info["state"]))
    frame = env.render()  # was: ValueError (NaN in the travelled path)
    assert frame.shape == clean.shape == (500, 500, 3) and frame.dtype == np.uint8
    venv = gym.make_vec(FIGURE_EIGHT_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        render_mode="rgb_array", **RUNAWAY)
    venv.reset(options={"state": np.zeros((2, 5))})
    info = venv.step([RUNAWAY_ACTION, [0.0, 0.0]])[4]
    assert info["diverged"].tolist() == [True, False]
    frames = venv.render()
    assert [f.shape for f in frames] == [(500, 500, 3)] * 2


def test_the_compiled_batch_agrees_with_single_envs_on_diverging_robots():
    # The compiled step bounds a diverged robot's outputs itself (NaN as 0, clipped, the
    # one scalar function bounded): the same numbers as single envs on floats, step for
    # step, until each robot's episode ends.
    venv = gym.make_vec(FIGURE_EIGHT_ID, num_envs=3, vectorization_mode="vector_entry_point",
                        **RUNAWAY)
    singles = [gym.make(FIGURE_EIGHT_ID, **RUNAWAY) for _ in range(3)]
    starts = np.array([[0, 0, 0, 0, 0], [0, 0, 0, 1e200, 1e200], [1e7, 0, 0, 0, 0]], float)
    obs, _ = venv.reset(seed=0, options={"state": starts})
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(options={"state": starts[i]})[0])
    running = [True] * 3
    diverged = 0
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        for _ in range(30):
            o, r, t, _, info = venv.step([RUNAWAY_ACTION] * 3)
            assert_finite_outputs(o, r)
            for i, env in enumerate(singles):
                if not running[i]:
                    continue
                o1, r1, t1, _, i1 = env.step(np.array(RUNAWAY_ACTION))
                np.testing.assert_allclose(o[i], o1, rtol=1e-6, atol=1e-6)
                np.testing.assert_allclose(r[i], r1, rtol=1e-9, atol=1e-12)
                assert t[i] == t1 and info["diverged"][i] == i1["diverged"]
                diverged += int(i1["diverged"])
                running[i] = not t1
            if not any(running):
                break
    assert not any(running) and diverged >= 3
