"""The symbolic model (rowbot_env.symbolic.casadi_model) against the environment's own
arithmetic: eq. 1 and the RK4 step to 1e-9 on random states, commands and theta, with
and without acceleration limits."""

from __future__ import annotations

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import rowbot_env
from rowbot_env.simulation.dynamics import substeps_for
from rowbot_env.simulation.model import RobotModel

casadi = pytest.importorskip("casadi")
from rowbot_env.symbolic.casadi_model import dynamics_function, for_env, step_function  # noqa: E402


def random_case(rng, limited):
    theta = np.array([1.0, 0.4, 0.2, 1.1, 0.2, 0.9]) * rng.uniform(0.3, 2.0, 6)
    theta[2] *= rng.choice([-1.0, 1.0])
    theta[4] *= rng.choice([-1.0, 1.0])
    x = np.concatenate([rng.normal(0, 2, 2), rng.uniform(-4, 4, 1), rng.normal(0, 0.5, 1),
                        rng.normal(0, 1.5, 1)])
    nu = rng.uniform([-1.0, -3.0], [1.0, 3.0])
    limit = rng.uniform([0.1, 0.5], [1.0, 4.0]) if limited else np.array([math.inf] * 2)
    return theta, x, nu, limit, float(rng.uniform(0.0, 0.3))


@pytest.mark.parametrize("limited", [False, True])
def test_the_symbolic_step_is_the_environments_step(limited):
    rng = np.random.default_rng(7 + limited)
    dt = 0.05
    steps = {}
    for _ in range(200):
        theta, x, nu, limit, a = random_case(rng, limited)
        n = int(substeps_for(theta[None], dt)[0])
        if n not in steps:
            steps[n] = step_function(dt, n)
        model = RobotModel(tuple(theta), a=a, accel_limit=tuple(limit) if limited else None)
        expected = model.step_array(x, nu, dt)
        got = np.array(steps[n](x, nu, theta, a, limit, np.zeros(4))).ravel()
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    assert len(steps) >= 2  # several sub-step counts were exercised


def test_the_symbolic_step_reproduces_a_whole_env_run_with_the_slow_limits():
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID, dynamics="slow",
                   theta=(0.7, 0.3, 0.1, 1.2, -0.05, 0.8))
    step, parameters = for_env(env)
    obs, info = env.reset(seed=1)
    rng = np.random.default_rng(0)
    x = np.array(info["state"])
    for _ in range(60):
        nu = rng.uniform([-1.0, -3.0], [1.0, 3.0])  # inside the box: no command clip
        _, _, _, _, info = env.step(nu)
        x = np.array(step(x, nu, *parameters.values())).ravel()
        np.testing.assert_allclose(x, info["state"], rtol=0, atol=1e-9)
    # the saturation was active: the slow limits are far below these commands' demand
    assert parameters["accel_limit"] == [0.3, 1.745]


def test_eq1_as_symbols_is_the_models_right_hand_side():
    rng = np.random.default_rng(3)
    f = dynamics_function()
    for limited in (False, True):
        theta, x, nu, limit, a = random_case(rng, limited)
        model = RobotModel(tuple(theta), a=a, accel_limit=tuple(limit) if limited else None)
        got = np.array(f(x, nu, theta, a, limit, np.zeros(4))).ravel()
        np.testing.assert_allclose(got, model.derivatives_array(x, nu)[0], atol=1e-12)
    # the parameters are symbols: a Jacobian for a linearisation is one call away
    sx = [casadi.SX.sym(n, k) for n, k in (("x", 5), ("nu", 2), ("t", 6), ("a", 1),
                                           ("l", 2), ("d", 4))]
    jac = casadi.jacobian(f(*sx), sx[0])
    assert jac.shape == (5, 5)


def test_import_rowbot_env_does_not_import_casadi():
    code = "import sys, rowbot_env, rowbot_env.symbolic; assert 'casadi' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)
