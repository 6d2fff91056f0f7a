"""Unmodelled effects (rowbot_agents.wrappers.ActionDelay, the disturbance δ of eq. 3) and what
they do to the paper's conclusion (finding 6 of scripts/findings.py)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rowbot_baselines
import rowbot_env
from rowbot_agents.evaluation import evaluate, run_episode
from rowbot_agents.wrappers import ActionDelay


def test_action_delay_applies_each_action_one_period_late():
    env = ActionDelay(gym.make(rowbot_env.FIGURE_EIGHT_ID), steps=1)
    assert env.delay_s == pytest.approx(0.05)
    env.reset(seed=0)
    actions = [np.array([0.1 * k, -0.2 * k], np.float32) for k in range(1, 5)]
    applied = [env.step(a)[4]["command"] for a in actions]
    np.testing.assert_allclose(applied[0], [0.0, 0.0])  # nothing queued yet: at rest
    for k in range(1, 4):
        np.testing.assert_allclose(applied[k], actions[k - 1], rtol=1e-6)
    env.reset(seed=0)  # the queue restarts at a reset
    np.testing.assert_allclose(env.step(actions[3])[4]["command"], [0.0, 0.0])


def test_action_delay_of_zero_is_the_bare_env():
    bare, delayed = gym.make(rowbot_env.FIGURE_EIGHT_ID), ActionDelay(
        gym.make(rowbot_env.FIGURE_EIGHT_ID), steps=0)
    a, _ = bare.reset(seed=3)
    b, _ = delayed.reset(seed=3)
    for _ in range(5):
        a = bare.step([0.3, 0.2])[0]
        b = delayed.step([0.3, 0.2])[0]
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("steps", [-1, 1.5, True, "1"])
def test_action_delay_bad_steps(steps):
    with pytest.raises(ValueError, match=r"steps must be an integer >= 0.*got"):
        ActionDelay(gym.make(rowbot_env.FIGURE_EIGHT_ID), steps=steps)


def test_harness_passes_wrappers_and_rejects_non_callables():
    rec = run_episode(lambda env: rowbot_baselines.make("kinematic", env), seed=0, duration=0.5,
                      wrappers=[lambda env: ActionDelay(env, 2)])
    assert np.all(rec.command[1:3] == 0.0) and np.any(rec.command[3:] != 0.0)
    with pytest.raises(TypeError, match="wrappers must be callables"):
        run_episode(lambda env: rowbot_baselines.make("kinematic", env), duration=0.5, wrappers=[3])


DISTURBANCE = (0.01, 0.01, 0.0, -0.05, 0.1)
"""The δ of the sensitivity runs: 1 cm/s of drift in x and y (slip on a slope), a caster
drag of 0.05 m/s² on u and a caster torque of 0.1 rad/s² on ω."""


def test_the_ranking_of_finding_6_survives_a_disturbance_and_a_delay():
    """Finding 6: MRAC is not the best controller on slow in simulation, and adding the
    unmodelled effects the simulation can add (δ of eq. 3, a one-period actuator delay)
    does not make it so: the adaptive dynamic and dynamic controllers stay ahead. Measured
    settled medians (rowbot-compare, seeds 0-9): δ: adaptive 0.66, dynamic 0.87, MRAC
    1.83 cm; delay: 0.14, 0.50, 1.24 cm (MRAC fails from 1 of 10 starts); both: 0.66,
    0.84, 1.86 cm. Here seeds 0-1."""
    policies = {n: (lambda env, n=n: rowbot_baselines.make(n, env))
                for n in ("dynamic", "adaptive_dynamic", "mrac")}
    for env_kwargs, wrappers in (({"disturbance": DISTURBANCE}, []),
                                 ({}, [lambda env: ActionDelay(env, 1)])):
        records = evaluate(policies, dynamics=["slow"], seeds=[0, 1], env_kwargs=env_kwargs,
                           wrappers=wrappers)
        settled = {n: np.median([r.metrics["settled_rms"] for r in records if r.policy == n])
                   for n in policies}
        assert settled["adaptive_dynamic"] < settled["mrac"]
        assert settled["dynamic"] < settled["mrac"]


def test_mrac_error_is_its_reference_model_lag():
    """Finding 6's explanation: MRAC (Table I) has no feed-forward of d nu_ref^c / dt, so
    even with its gains at eq. 42's values (the plant then *is* the reference model) the
    robot lags the kinematic reference by the model's time constant 1/a_m, and the
    tracking error falls as the reference model gets faster: measured settled RMS on the
    plant with theta_3 = theta_5 = 0 (where eq. 42 is exact), slow, 60 s, adaptation
    off: 3.6 cm at a_m = c_m = 4, 1.5 cm at 8, 0.7 cm at 16 1/s."""
    from rowbot_baselines.mrac import ideal_gains

    linear = (1.0, 0.4, 0.0, 1.1, 0.0, 0.9)
    settled = []
    for pole in (4.0, 8.0, 16.0):
        gains = {"a_m": pole, "b_m": pole, "c_m": pole, "d_m": pole,
                 "initial_gains": tuple(ideal_gains(linear, pole, pole, pole, pole)),
                 **{f"gamma_{i}": 1e-9 for i in range(1, 5)}}
        out = run_episode(lambda env, g=gains: rowbot_baselines.make("mrac", env, **g), seed=0,
                          dynamics="slow", duration=60.0, env_kwargs={"theta": linear})
        settled.append(out.metrics["settled_rms"])
    assert settled[0] > 1.8 * settled[1] > 1.8 * 1.8 * settled[2]
