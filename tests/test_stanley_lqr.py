"""Stanley (``rowbot_baselines.make("stanley", env)``) and the LQR tracker
(``make("lqr", env)``) on the figure eight and the default row-crop field, through the
observation only. Measured values next to each threshold."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import rowbot_baselines
import rowbot_env
from rowbot_agents.evaluation import run_episode
from rowbot_baselines.lqr_tracker import LQRTrackerController, riccati_gain
from rowbot_baselines.stanley import StanleyController
from rowbot_env.metrics import rms

LAP = round(2 * math.pi / 0.3 / 0.05)  # 419 steps of 0.05 s: one lap of eq. 57


@pytest.mark.parametrize("name,dynamics,bound", [
    ("stanley", None, 0.08),  # measured lap 2: 0.060 m
    ("stanley", "slow", 0.08),  # 0.061 m
    ("lqr", None, 0.08),  # 0.063 m
    ("lqr", "slow", 0.08),  # 0.064 m
])
def test_the_tracker_follows_the_figure_eight(name, dynamics, bound):
    out = run_episode(lambda env: rowbot_baselines.make(name, env), seed=0, dynamics=dynamics,
                      duration=2 * LAP * 0.05)
    assert len(out.error) == 2 * LAP + 1  # not terminated
    assert rms(out.error[-LAP:]) < bound


@pytest.mark.parametrize("name", ["stanley", "lqr"])
def test_the_tracker_finishes_the_default_row_crop_field(name):
    out = run_episode(lambda env: rowbot_baselines.make(name, env), task="row_crop", seed=0)
    m = out.metrics
    assert m["finished"] == 1.0 and m["failed"] == 0.0 and m["crop_damage"] == 0.0
    assert m["lateral_rms"] < 0.02  # measured 9.0 mm (stanley), 11.4 mm (lqr)
    assert m["weeds_treated"] > 0.95  # measured 1.0 (stanley), 0.991 (lqr)


@pytest.mark.parametrize("name", ["stanley", "lqr"])
def test_the_tracker_acts_on_a_vector_env_as_on_single_envs(name):
    envs = gym.make_vec(rowbot_env.FIGURE_EIGHT_ID, num_envs=3, vectorization_mode="sync")
    batch = rowbot_baselines.make(name, envs)
    obs, _ = envs.reset(seed=2)
    singles = [rowbot_baselines.make(name, envs) for _ in range(3)]
    for k in range(5):
        actions, _ = batch.predict(obs, episode_start=np.full(3, k == 0))
        for i, single in enumerate(singles):
            alone, _ = single.predict(obs[i], episode_start=k == 0)
            np.testing.assert_allclose(actions[i], alone, rtol=1e-6, atol=1e-6)
        obs, *_ = envs.step(actions)
    envs.close()


def test_the_gains_are_checked_and_the_lqr_needs_a_positive_a():
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID)
    assert isinstance(rowbot_baselines.make("stanley", env), StanleyController)
    assert isinstance(rowbot_baselines.make("lqr", env), LQRTrackerController)
    for name, gains in (("stanley", {"k_e": 0.0}), ("stanley", {"k_velocity": -1.0}),
                        ("lqr", {"q_lateral": math.nan}), ("lqr", {"speed_lead": -0.1})):
        with pytest.raises(ValueError, match=next(iter(gains))):
            rowbot_baselines.make(name, env, **gains)
    with pytest.raises(ValueError, match="a > 0"):
        rowbot_baselines.make("lqr", gym.make(rowbot_env.FIGURE_EIGHT_ID, a=0.0))


def test_the_riccati_iterations_reach_the_discrete_lqr():
    a_d = np.array([[[math.cos(0.01), math.sin(0.01)], [-math.sin(0.01), math.cos(0.01)]]])
    b_d = -0.05 * np.diag([1.0, 0.1])[None]
    q, r = np.diag([30.0, 30.0]), np.diag([1.0, 1.0])
    k, p = riccati_gain(a_d, b_d, q, r, q[None], 400)
    # P solves the discrete algebraic Riccati equation and A - B K is stable
    residual = q + a_d[0].T @ p[0] @ a_d[0] - a_d[0].T @ p[0] @ b_d[0] @ k[0] - p[0]
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(p))
    assert np.max(np.abs(np.linalg.eigvals(a_d[0] - b_d[0] @ k[0]))) < 1.0
