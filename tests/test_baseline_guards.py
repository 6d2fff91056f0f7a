"""Baselines refuse gains outside the range where their discretised laws are stable, and
predict checks its own output (issue 9, item 5)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rowbot_baselines
from rowbot_env import FIGURE_EIGHT_ID


@pytest.fixture
def env():
    return gym.make(FIGURE_EIGHT_ID)


def test_estimator_gain_past_the_euler_bound_is_refused(env):
    with pytest.raises(ValueError, match=r"dt \* max\(gamma\) < 2.*valid gamma < 40"):
        rowbot_baselines.make("adaptive_dynamic", env, gamma=200)
    rowbot_baselines.make("adaptive_dynamic", env, gamma=39.0)  # inside the bound


def test_the_largest_accepted_gain_keeps_the_estimate_finite(env):
    policy = rowbot_baselines.make("adaptive_dynamic", env, gamma=39.0)
    obs, _ = env.reset(seed=0)
    start = True
    for _ in range(600):
        action, _ = policy.predict(obs, episode_start=np.array([start]))
        start = False
        obs, _, terminated, truncated, _ = env.step(action)
        assert np.all(np.isfinite(policy.theta_hat))
        if terminated or truncated:
            break


@pytest.mark.parametrize("name", ["kinematic", "dynamic", "adaptive_dynamic", "mrac"])
def test_predict_refuses_to_return_a_non_finite_command(env, name):
    policy = rowbot_baselines.make(name, env)
    obs, _ = env.reset(seed=0)
    huge = np.full(obs.shape, 1e200)
    with pytest.raises(ValueError, match="non-finite command .* for env 0"):
        policy.predict(huge)
    action, _ = policy.predict(obs, episode_start=np.array([True]))  # still usable
    assert np.all(np.isfinite(action))


def test_mrac_leakage_past_the_euler_bound_is_refused(env):
    with pytest.raises(ValueError, match=r"alpha must satisfy dt \* alpha < 2.*valid alpha < 40"):
        rowbot_baselines.make("mrac", env, alpha=41)
    with pytest.raises(ValueError, match=r"beta must satisfy"):
        rowbot_baselines.make("mrac", env, beta=100)
