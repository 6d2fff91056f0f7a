"""The NMPC on the known model (``rowbot_baselines.make("nmpc", env)``) and the adaptive
NMPC on theta_hat (``make("adaptive_nmpc", env)``): short figure-eight runs with the slow
acceleration limits, the constraints honoured, the vector protocol. Measured values
next to each threshold (whole runs: docs/controllers.md, section "The limit")."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import rowbot_baselines  # noqa: E402
import rowbot_env  # noqa: E402
from rowbot_agents.evaluation import run_episode  # noqa: E402


def test_the_known_model_nmpc_settles_far_below_the_dynamic_controller():
    out = run_episode(lambda env: rowbot_baselines.make("nmpc", env), seed=0, dynamics="slow",
                      duration=20.0)
    dyn = run_episode(lambda env: rowbot_baselines.make("dynamic", env, theta_hat="paper"),
                      seed=0, dynamics="slow", duration=20.0)
    assert not out.terminated
    tail, tail_dyn = np.abs(out.error[-100:]).max(), np.abs(dyn.error[-100:]).max()
    assert tail < 1e-4  # measured 12 um
    assert tail < 0.1 * tail_dyn  # the dynamic controller with the true theta: 0.54 mm
    # the acceleration constraints hold (measured max |u_dot| 0.3 m/s^2: at the limit)
    acc = np.diff(out.state[:, 3]) / 0.05
    assert np.max(np.abs(acc)) <= 0.3 + 1e-6


def test_the_adaptive_nmpc_tracks_with_the_estimate():
    out = run_episode(lambda env: rowbot_baselines.make("adaptive_nmpc", env), seed=0,
                      dynamics="slow", duration=20.0)
    assert not out.terminated
    assert np.abs(out.error[-100:]).max() < 0.01  # measured 3.8 mm (theta_hat still moving)


def test_the_nmpc_acts_on_a_vector_env_per_robot_and_checks_its_gains():
    envs = gym.make_vec(rowbot_env.FIGURE_EIGHT_ID, num_envs=2, vectorization_mode="sync",
                        dynamics="slow")
    batch = rowbot_baselines.make("nmpc", envs, horizon=8)
    single = rowbot_baselines.make("nmpc", envs, horizon=8)
    obs, _ = envs.reset(seed=4)
    for k in range(4):
        actions, _ = batch.predict(obs, episode_start=np.full(2, k == 0))
        alone, _ = single.predict(obs[1], episode_start=k == 0)
        np.testing.assert_allclose(actions[1], alone, atol=1e-6)
        assert np.all(np.abs(actions) <= [1.0, 3.0])
        obs, *_ = envs.step(actions)
    envs.close()
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID)
    for gains, match in (({"horizon": 0}, "horizon"), ({"solver": "x"}, "solver"),
                         ({"q": -1.0}, "q")):
        with pytest.raises(ValueError, match=match):
            rowbot_baselines.make("nmpc", env, **gains)
    with pytest.raises(TypeError, match="trajectory"):
        rowbot_baselines.nmpc.NMPCController(rowbot_baselines.controller_context(env))
