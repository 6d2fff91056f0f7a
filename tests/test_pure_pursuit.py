"""Pure pursuit (``rowbot_baselines.make("pure_pursuit", env)``) on the figure eight and on the
row-crop route, through the observation only. Measured values next to each threshold."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import rowbot_baselines
import rowbot_env
from rowbot_agents.evaluation import run_episode
from rowbot_baselines.pure_pursuit import PurePursuitController
from rowbot_env.metrics import rms
from rowbot_env.tasks.row_crop.route import RowRoute

LAP = round(2 * math.pi / 0.3 / 0.05)  # 419 steps of 0.05 s: one lap of eq. 57


def figure_eight(dynamics, seed=0, on_reference=True, laps=2):
    spread = {"start_position_std": 0.0, "start_heading_std": 0.0} if on_reference else {}
    return run_episode(lambda env: rowbot_baselines.make("pure_pursuit", env), seed=seed,
                       dynamics=dynamics, duration=laps * LAP * 0.05, env_kwargs=spread)


@pytest.mark.parametrize("dynamics", [None, "slow"])
def test_pure_pursuit_finishes_the_figure_eight_with_a_small_error(dynamics):
    out = figure_eight(dynamics)
    assert len(out.error) == 2 * LAP + 1  # not terminated
    assert rms(out.error[1:LAP + 1]) < 0.1  # measured 0.041 m (None), 0.060 m (slow)
    assert rms(out.error[-LAP:]) < 0.06  # measured 0.039 m on both


def test_pure_pursuit_from_the_default_start_spread():
    out = figure_eight(None, seed=3, on_reference=False, laps=1)
    assert len(out.error) == LAP + 1 and rms(out.error[1:]) < 0.1  # measured 0.044 m


def test_pure_pursuit_follows_the_row_route_inside_the_rows():
    route = RowRoute()
    steps = math.ceil(route.duration_s / 0.05)
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID, trajectory=route, dynamics="slow",
                   max_episode_steps=steps, start_position_std=0.0, start_heading_std=0.0)
    controller = rowbot_baselines.make("pure_pursuit", env)
    obs, _ = env.reset(seed=0)
    lateral, done, first = [], False, True
    while not done:
        action, _ = controller.predict(obs, episode_start=first)
        obs, _, terminated, truncated, info = env.step(action)
        first, done = False, terminated or truncated
        x, y, psi = info["state"][:3]
        lateral.append(route.lateral_error(info["time"], [x + 0.1 * math.cos(psi),
                                                          y + 0.1 * math.sin(psi)]))
    assert not terminated and len(lateral) == steps
    inside = np.array(lateral)[~np.isnan(lateral)]
    assert np.max(np.abs(inside)) < 0.005  # measured 0.7 mm


def test_pure_pursuit_needs_the_preview_and_checks_its_gains():
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID, preview_steps=0)
    with pytest.raises(ValueError, match="preview"):
        rowbot_baselines.make("pure_pursuit", env)
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID)
    for gains in ({"lookahead": 0.0}, {"lookahead_time": -1.0}, {"k_velocity": math.nan}):
        with pytest.raises(ValueError, match=next(iter(gains))):
            rowbot_baselines.make("pure_pursuit", env, **gains)
    assert isinstance(rowbot_baselines.make("pure_pursuit", env), PurePursuitController)


def test_goal_is_the_lookahead_crossing_and_the_arc_passes_h_through_it():
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID)
    c = rowbot_baselines.make("pure_pursuit", env)
    pts = np.array([[[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]])
    np.testing.assert_allclose(c.goal(pts, np.array([1.2])), [[1.0, math.sqrt(1.2**2 - 1)]])
    np.testing.assert_allclose(c.goal(pts, np.array([5.0])), [[1.0, 1.0]])  # all inside
    np.testing.assert_allclose(c.goal(pts + 3.0, np.array([1.0])), [[3.0, 3.0]])  # far off
    # The circle of h about the turning centre (axle frame (0, 1/kappa)) passes through g.
    a, g = c.context.a, np.array([0.4, 0.15])
    kappa = 2 * g[1] / (g @ g + 2 * a * g[0])
    centre = np.array([0.0, 1.0 / kappa])
    assert math.isclose(np.hypot(*(g + [a, 0.0] - centre)), np.hypot(*([a, 0.0] - centre)))
