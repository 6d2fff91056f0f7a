"""RowBot/FigureEight-v0 (and every registered id): API, determinism, configuration, errors."""

from __future__ import annotations

import math
import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import rowbot_env
from rowbot_env import ENV_SPECS, FIGURE_EIGHT_ID, THETA_PRESETS, Circle

# Warnings that follow from documented design choices, not from mistakes:
# - the action is the *physical* command [u_ref m/s, omega_ref rad/s] (issue 2), not [-1, 1];
# - position errors and speeds are physically unbounded, so the observation Box is too.
DESIGNED_WARNINGS = (
    "symmetric and normalized",
    "Box observation space minimum value is -infinity",
    "Box observation space maximum value is infinity",
    # gym.make of a -v0 id: Gymnasium says a -v1 exists (kept on purpose: the shipped
    # agents' observation; docs/invariant_observation.md)
    "is out of date. You should consider upgrading to version `v1`",
)


def unexpected(records) -> list[str]:
    return [str(w.message) for w in records
            if not any(text in str(w.message) for text in DESIGNED_WARNINGS)]


@pytest.mark.parametrize("env_id", sorted(ENV_SPECS))
def test_gymnasium_and_sb3_checkers_pass_without_avoidable_warnings(env_id):
    with warnings.catch_warnings(record=True) as records:
        warnings.simplefilter("always")
        env = gym.make(env_id)
        gym_check_env(env.unwrapped, skip_render_check=False)
        sb3_check_env(env.unwrapped, warn=True)
        env.close()
    assert unexpected(records) == []


def test_step_returns_python_types_and_consistent_info():
    env = gym.make(FIGURE_EIGHT_ID)
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
    obs, reward, terminated, truncated, info = env.step(np.array([0.2, 0.1], dtype=np.float32))
    assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
    assert set(info) >= {"state", "reference", "tracking_error", "time"}
    assert set(info["reference"]) == {"position", "velocity", "acceleration"}
    assert info["time"] == pytest.approx(env.unwrapped.dt)
    err = info["reference"]["position"] - info["state"][:2]
    assert info["tracking_error"] == pytest.approx(float(np.hypot(*err)))
    layout = env.unwrapped.observation_layout
    np.testing.assert_allclose(obs[layout["position_error_world"]], err, rtol=1e-6)
    np.testing.assert_allclose(obs[layout["heading_cos_sin"]],
                               [math.cos(info["state"][2]), math.sin(info["state"][2])], rtol=1e-6)
    np.testing.assert_allclose(obs[layout["velocity"]], info["state"][3:], rtol=1e-6)
    np.testing.assert_allclose(obs[layout["reference_velocity_world"]],
                               info["reference"]["velocity"], rtol=1e-6)
    np.testing.assert_allclose(obs[layout["reference_acceleration_world"]],
                               info["reference"]["acceleration"], rtol=1e-6)
    np.testing.assert_allclose(obs[layout["last_command"]], [0.2, 0.1], rtol=1e-6)


def test_preview_is_the_future_reference_in_the_body_frame():
    env = gym.make(FIGURE_EIGHT_ID, preview_steps=3, preview_dt=0.4)
    obs, info = env.reset(options={"state": [0.1, -0.2, 0.5, 0.0, 0.0]})
    traj = env.unwrapped.trajectory
    x, y, psi = info["state"][:3]
    c, s = math.cos(psi), math.sin(psi)
    preview = obs[env.unwrapped.observation_layout["preview_body"]].reshape(3, 2)
    for k in range(3):
        px, py = traj.sample(0.4 * (k + 1))[0]
        expected = [c * (px - x) + s * (py - y), -s * (px - x) + c * (py - y)]
        np.testing.assert_allclose(preview[k], expected, rtol=1e-5, atol=1e-6)
    assert obs.shape == (12 + 6,)
    assert gym.make(FIGURE_EIGHT_ID, preview_steps=0).observation_space.shape == (12,)


def rollout(env, seed, steps=60):
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(0)
    out = [obs]
    for _ in range(steps):
        obs, reward, *_ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        out.append(np.append(obs, reward))
    return out


def test_same_seed_same_episode_bit_for_bit():
    a = rollout(gym.make(FIGURE_EIGHT_ID), seed=11)
    b = rollout(gym.make(FIGURE_EIGHT_ID), seed=11)
    c = rollout(gym.make(FIGURE_EIGHT_ID), seed=12)
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not np.array_equal(a[0], c[0])


def test_reset_state_option_is_honoured_exactly():
    env = gym.make(FIGURE_EIGHT_ID)
    start = [0.123456789, -0.987654321, 2.5, 0.3, -0.7]
    _, info = env.reset(seed=5, options={"state": start})
    assert info["state"].tolist() == start
    assert info["time"] == 0.0
    with pytest.raises(ValueError, match=r"options\['state'\] must be 5 finite numbers"):
        env.reset(options={"state": [0, 0, 0]})
    with pytest.raises(ValueError, match=r"reset options \['stat'\] are unknown; valid"):
        env.reset(options={"stat": start})


def test_zero_spread_starts_on_the_reference_along_its_tangent():
    env = gym.make(FIGURE_EIGHT_ID, start_position_std=0.0, start_heading_std=0.0)
    _, info = env.reset(seed=1)
    np.testing.assert_array_equal(info["state"], [0.0, 0.0, 0.0, 0.0, 0.0])
    _, info2 = gym.make(FIGURE_EIGHT_ID).reset(seed=1)
    assert 0.0 < info2["tracking_error"] < 0.3


def test_actions_are_saturated_to_the_command_limits():
    env = gym.make(FIGURE_EIGHT_ID, command_limit=(0.5, 1.0))
    assert env.action_space.low.tolist() == [-0.5, -1.0]
    env.reset(seed=0)
    _, _, _, _, info = env.step([3.0, -9.0])
    assert info["command"].tolist() == [0.5, -1.0]
    env2 = gym.make(FIGURE_EIGHT_ID, command_limit=(0.5, 1.0))
    env2.reset(seed=0)
    _, _, _, _, info2 = env2.step([0.5, -1.0])
    np.testing.assert_array_equal(info["state"], info2["state"])


def test_reward_is_finite_bounded_and_decreasing_in_error():
    env = gym.make(FIGURE_EIGHT_ID)
    w = env.unwrapped.config["reward_effort_weight"]
    env.reset(options={"state": [0.0, 0.0, 0.0, 0.36, 0.0]})
    _, r_close, *_ = env.step([0.4, 0.0])
    env.reset(options={"state": [0.5, 0.5, 0.0, 0.36, 0.0]})
    _, r_far, *_ = env.step([0.4, 0.0])
    assert -w <= r_far < r_close <= 1.0
    env.reset(options={"state": [1e6, -1e6, 0.0, 0.0, 0.0]})
    _, r_huge, terminated, *_ = env.step([1.0, 3.0])
    assert math.isfinite(r_huge) and -w <= r_huge <= 0.0 and terminated


def test_terminates_past_max_error_and_truncates_after_two_laps():
    env = gym.make(FIGURE_EIGHT_ID, max_error=0.2)
    env.reset(seed=0)
    for k in range(200):
        *_, terminated, truncated, info = env.step([0.0, 0.0])
        if terminated:
            break
    assert terminated and not truncated and info["tracking_error"] > 0.2
    assert k < 50
    env = gym.make(FIGURE_EIGHT_ID, max_error=100.0)
    assert env.unwrapped.task.episode_steps == rowbot_env.episode_steps(env.unwrapped.task, laps=2)
    env.reset(seed=0)
    for k in range(env.unwrapped.task.episode_steps):
        *_, terminated, truncated, _ = env.step([0.0, 0.0])
    assert truncated and not terminated
    assert (k + 1) * env.unwrapped.dt == pytest.approx(2 * 2 * math.pi / 0.3, abs=0.05)


def test_configuration_is_readable_after_make():
    env = gym.make(FIGURE_EIGHT_ID, theta="pioneer3dx", a=0.2, dt=0.02, dynamics="slow",
                   trajectory_kwargs={"r_e": 1.0, "omega_e": 0.2})
    u = env.unwrapped
    assert u.dt == 0.02 and u.a == 0.2 and u.command_limit == (1.0, 3.0)
    cfg = u.config
    assert cfg["theta"] == THETA_PRESETS["pioneer3dx"]
    assert cfg["accel_limit"] == rowbot_env.DYNAMICS_PRESETS["slow"]
    assert cfg["trajectory"].r_e == 1.0 and u.task.substeps >= 1
    again = gym.make(FIGURE_EIGHT_ID, **cfg).unwrapped  # the readable config round-trips
    assert again.config == cfg
    assert gym.make(FIGURE_EIGHT_ID, accel_limit=(0.2, 0.4)).unwrapped.config["accel_limit"] == (
        0.2, 0.4)
    assert gym.make(FIGURE_EIGHT_ID, dynamics="paper").unwrapped.config["accel_limit"] is None


def test_a_trajectory_object_can_be_passed():
    circle = Circle(radius=0.8, angular_speed=0.25)
    env = gym.make(FIGURE_EIGHT_ID, trajectory=circle)
    assert env.unwrapped.trajectory is circle
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step([0.2, 0.2])
    np.testing.assert_allclose(info["reference"]["position"], circle.sample(env.unwrapped.dt)[0])


@pytest.mark.parametrize(
    "kwargs, error, match",
    [
        ({"thetta": "paper"}, TypeError, r"unknown configuration keyword\(s\) \['thetta'\]; valid"),
        ({"theta": (0.0, 0.4, 0.2, 1.1, 0.2, 0.9)}, ValueError, r"theta\[0\] \(theta1"),
        ({"theta": (1.0, 0.0, 0.2, 1.1, 0.2, 0.9)}, ValueError, r"theta\[1\] \(theta2"),
        ({"theta": "robot9000"}, ValueError, r"preset 'robot9000' is unknown; valid presets"),
        ({"a": -0.1}, ValueError, r"a must be from 0 to 10 m, got -0.1"),
        ({"dt": -0.05}, ValueError, r"dt must be a finite number > 0, got -0.05"),
        ({"dt": 0.0}, ValueError, r"dt must be"),
        ({"dynamics": "medium"}, ValueError, r"dynamics must be one of \['fast', 'paper', 'slow', 'very_slow'\]"),
        ({"dynamics": "slow", "accel_limit": (1, 1)}, ValueError, r"pass one of dynamics or"),
        ({"command_limit": (1.0, -1.0)}, ValueError, r"command_limit\[1\]"),
        ({"max_error": 0}, ValueError, r"max_error must be a finite number > 0"),
        ({"preview_steps": -1}, ValueError, r"preview_steps must be an integer in \[0, 1000\]"),
        ({"trajectory": "spiral"}, ValueError, r"trajectory must be"),
        ({"render_mode": "ascii"}, ValueError, r"render_mode must be None or one of"),
    ],
)
@pytest.mark.filterwarnings("ignore:.*render_mode=.ascii.")
def test_bad_configuration_raises_a_clear_error(kwargs, error, match):
    with pytest.raises(error, match=match):
        gym.make(FIGURE_EIGHT_ID, **kwargs)


@pytest.mark.parametrize(
    "action, match",
    [
        ([float("nan"), 0.0], r"action must be finite"),
        ([0.1, 0.2, 0.3], r"action must have shape \(2,\)"),
        ([[0.1, 0.2]], r"action must have shape \(2,\)"),
        ("go", r"action"),
    ],
)
def test_bad_actions_raise_a_clear_error(action, match):
    env = gym.make(FIGURE_EIGHT_ID).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


def test_rgb_array_rendering_draws_reference_path_and_robot():
    env = gym.make(FIGURE_EIGHT_ID, render_mode="rgb_array")
    env.reset(seed=0)
    for _ in range(40):
        env.step([0.3, 0.4])
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    colors = {tuple(c) for c in frame.reshape(-1, 3)[::7]}
    assert (170, 170, 170) in colors  # reference path
    assert (31, 119, 180) in colors  # travelled path
    assert (214, 39, 40) in colors  # heading
    assert (frame != 255).any(axis=2).mean() > 0.005


def test_registration_is_idempotent_and_works_in_a_fresh_process():
    rowbot_env.register_envs()
    rowbot_env.register_envs()
    code = (
        "import sys, gymnasium as gym\n"
        "env = gym.make('rowbot_env:RowBot/FigureEight-v0')\n"
        "obs, _ = env.reset(seed=0)\n"
        "print(obs.shape[0], 'torch' in sys.modules, 'matplotlib' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["22", "False", "False"], out.stderr


class Parabola(rowbot_env.Trajectory):
    """A user trajectory that implements only ``evaluate`` on arrays (the documented way)."""

    period_s = None

    def evaluate(self, t):
        t = np.asarray(t, dtype=np.float64)
        return (0.3 * t, 0.02 * t * t, 0.3 + 0.0 * t, 0.04 * t, 0.0 * t, 0.04 + 0.0 * t)


def test_a_user_trajectory_subclass_works_in_the_single_and_the_vector_env():
    env = gym.make(FIGURE_EIGHT_ID, trajectory=Parabola(), episode_steps=50)
    venv = gym.make_vec(FIGURE_EIGHT_ID, num_envs=3, vectorization_mode="vector_entry_point",
                        trajectory=Parabola())
    obs, info = env.reset(seed=4)
    vobs, vinfo = venv.reset(seed=4)
    np.testing.assert_allclose(vobs[0], obs, rtol=1e-6)
    for k in range(20):
        obs, _, _, _, info = env.step([0.3, 0.1])
        vobs, _, _, _, vinfo = venv.step(np.tile([0.3, 0.1], (3, 1)))
    t = 20 * env.unwrapped.dt
    np.testing.assert_allclose(info["reference"]["position"], [0.3 * t, 0.02 * t * t])
    np.testing.assert_allclose(info["reference"]["acceleration"], [0.0, 0.04])
    np.testing.assert_allclose(vobs[0], obs, rtol=1e-6, atol=1e-7)
    assert env.unwrapped.trajectory.start_heading() == 0.0


def test_human_rendering_draws_into_a_matplotlib_figure_and_closes_it():
    code = (
        "import matplotlib; matplotlib.use('Agg')\n"
        "import gymnasium as gym, rowbot_env, numpy as np\n"
        "import matplotlib.pyplot as plt\n"
        "env = gym.make('RowBot/FigureEight-v0', render_mode='human')\n"
        "env.reset(seed=0)\n"
        "for _ in range(3): env.step([0.3, 0.1])\n"
        "image = plt.gcf().axes[0].images[0].get_array()\n"
        "print(len(plt.get_fignums()), image.shape[2], int((np.asarray(image) != 255).any()))\n"
        "env.close()\n"
        "print(len(plt.get_fignums()))\n"
    )
    out = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True,
                         text=True, check=True)
    assert out.stdout.split() == ["1", "3", "1", "0"], out.stderr
