"""Issue 9, item 5: bounded work and validated inputs. One regression test per
reproduction: each bad input is refused with a ValueError naming the argument; the
valid neighbours of a bad input are accepted; the episode length follows the
trajectory and the readable configuration goes back into ``gym.make``."""

from __future__ import annotations

import math
import time

import gymnasium as gym
import numpy as np
import pytest

import rowbot_env
from rowbot_env import FIGURE_EIGHT_ID, Waypoints
from rowbot_env.simulation.config import OPEN_PATH_S
from rowbot_env.simulation.dynamics import MAX_SUBSTEPS, Plant

VECTOR = {"vectorization_mode": "vector_entry_point"}


def vector(n=2, **kwargs):
    return gym.make_vec(FIGURE_EIGHT_ID, num_envs=n, **VECTOR, **kwargs)


# ------------------------------------------------------------- bounded RK4 work
@pytest.mark.parametrize("theta", [(1.0, 1e-6, 0.2, 1.1, 0.2, 0.9),
                                   (1e-300, 0.4, 0.2, 1.1, 0.2, 0.9)],
                         ids=["theta2=1e-6", "theta1=1e-300"])
@pytest.mark.parametrize("make", [gym.make, vector], ids=["single", "vector"])
def test_a_plant_needing_unbounded_substeps_is_refused_naming_theta_and_dt(theta, make):
    started = time.perf_counter()
    with pytest.raises(ValueError, match="MAX_SUBSTEPS") as error:
        make(FIGURE_EIGHT_ID, theta=theta, dt=0.05)
    assert time.perf_counter() - started < 5.0  # refused at once, no hang
    message = str(error.value)
    assert "theta=" in message and "dt=0.05" in message and str(MAX_SUBSTEPS) in message
    assert "shorten dt" in message  # what to change


def test_the_substep_cap_also_guards_set_plant_and_randomisation():
    env = gym.make(FIGURE_EIGHT_ID)
    env.reset(seed=0)
    nominal = env.unwrapped.core.plant.theta.copy()
    with pytest.raises(ValueError, match="MAX_SUBSTEPS"):
        env.unwrapped.core.set_plant(theta=(1.0, 1e-6, 0.2, 1.1, 0.2, 0.9))
    np.testing.assert_array_equal(env.unwrapped.core.plant.theta, nominal)  # unchanged
    with pytest.raises(ValueError, match="MAX_SUBSTEPS"):
        gym.make(FIGURE_EIGHT_ID, theta_choices=["paper", (1e-300, 0.4, 0.2, 1.1, 0.2, 0.9)])
    with pytest.raises(ValueError, match="MAX_SUBSTEPS"):
        Plant(3, 0.05, 0.1).set(theta=(1.0, 1e-6, 0.2, 1.1, 0.2, 0.9), index=[1])


@pytest.mark.parametrize("index, value", [(3, 0.0), (3, -1.1), (5, 0.0), (5, -0.9)])
def test_a_robot_that_accelerates_by_itself_is_refused(index, value):
    theta = [1.0, 0.4, 0.2, 1.1, 0.2, 0.9]
    theta[index] = value
    match = rf"theta\[{index}\] \(theta{index + 1}, a damping\) must be > 0"
    with pytest.raises(ValueError, match=match):
        gym.make(FIGURE_EIGHT_ID, theta=theta)
    with pytest.raises(ValueError, match=match):
        vector(theta=theta)
    with pytest.raises(ValueError, match=rf"theta_choices\[1\]\[{index}\]"):
        gym.make(FIGURE_EIGHT_ID, theta_choices=["paper", theta])


# ------------------------------------------------------------- configuration
@pytest.mark.parametrize("kwargs, match", [
    ({"preview_steps": 10**9}, "preview_steps"),
    ({"preview_steps": 2.0}, "preview_steps"),
    ({"command_limit": (1e300, 3.0)}, r"command_limit\[0\]"),
    ({"command_limit": (1.0, math.inf)}, "command_limit"),
    ({"command_limit": (1e-300, 3.0)}, r"command_limit\[0\]"),  # was a ZeroDivisionError
    ({"dt": "0.05"}, "dt must be a real number"),
    ({"a": "0.1"}, "a must be a real number"),
    ({"dt": True}, "dt must be a real number"),
    ({"trajectory_kwargs": [1, 2]}, "trajectory_kwargs"),
    ({"episode_steps": 0}, "episode_steps"),
    ({"episode_steps": 10.0}, "episode_steps"),
])
def test_bad_configuration_values_are_refused_naming_the_keyword(kwargs, match):
    started = time.perf_counter()
    with pytest.raises(ValueError, match=match):
        gym.make(FIGURE_EIGHT_ID, **kwargs)
    with pytest.raises(ValueError, match=match):
        vector(**kwargs)
    assert time.perf_counter() - started < 5.0  # refused, never a hang


def test_numpy_integers_are_integers():
    env = gym.make(FIGURE_EIGHT_ID, preview_steps=np.int64(5), episode_steps=np.int32(40))
    assert env.observation_space.shape == (22,)
    assert env.unwrapped.task.episode_steps == 40
    venv = vector(preview_steps=np.int64(5), max_episode_steps=np.int64(7))
    assert venv.single_observation_space.shape == (22,)
    venv.reset(seed=0)
    for _ in range(7):
        truncated = venv.step(np.zeros((2, 2)))[3]
    assert truncated.all()


def test_the_command_limit_gives_a_finite_action_box():
    env = gym.make(FIGURE_EIGHT_ID, command_limit=(1e3, 3.0))
    assert np.all(np.isfinite(env.action_space.high)) and env.action_space.high[0] == 1e3


# ------------------------------------------------------------------- actions
BAD_ACTIONS = ["12", b"12", ["0.3", "0"], {"u_ref": 0.3, "omega_ref": 0.0},
               [True, False], [0.3, math.nan], [0.3], None, object()]


@pytest.mark.parametrize("action", BAD_ACTIONS, ids=repr)
def test_a_bad_action_is_refused_naming_the_action(action):
    env = gym.make(FIGURE_EIGHT_ID)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(action)
    venv = vector(n=1)
    venv.reset(seed=0)
    batched = [action] if isinstance(action, list) else action
    with pytest.raises(ValueError, match="actions"):
        venv.step(batched)


def test_bytes_are_never_applied_as_a_command():
    env = gym.make(FIGURE_EIGHT_ID).unwrapped
    env.reset(seed=0)
    before = env.core.state
    with pytest.raises(ValueError):
        env.step(b"12")
    assert env.core.state == before and env.core.steps == 0  # nothing was stepped


# -------------------------------------------------------- reset and seeding
def test_reset_options_that_are_not_a_dict_name_the_argument():
    env = gym.make(FIGURE_EIGHT_ID)
    with pytest.raises(ValueError, match="reset options must be None or a dict"):
        env.reset(options="state")
    with pytest.raises(ValueError, match="reset options must be None or a dict"):
        vector().reset(options="state")
    with pytest.raises(ValueError, match=r"reset options \['sate'\] are unknown"):
        env.reset(options={"sate": [0, 0, 0, 0, 0]})


@pytest.mark.parametrize("seed", [1.5, "3", [1.5, 2], [1, 2, 3], True])
def test_a_bad_vector_seed_is_a_clear_error(seed):
    venv = vector()
    with pytest.raises(ValueError, match="seed must"):
        venv.reset(seed=seed)


# ---------------------------------------------------------------- Waypoints
@pytest.mark.parametrize("times", [[0.0, math.nan, 4.0], [0.0, 2.0, math.inf],
                                   [0.0, math.inf, math.inf], [math.nan, 1.0, 2.0],
                                   [0.0, 1.0, "2"]], ids=repr)
def test_waypoints_with_a_non_finite_time_are_refused_at_construction(times):
    with pytest.raises(ValueError, match="times"):
        Waypoints([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], times=times)


def test_waypoints_with_finite_times_reset_and_step():
    route = Waypoints([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], times=[0.0, 3.0, 6.0])
    env = gym.make(FIGURE_EIGHT_ID, trajectory=route)
    obs, info = env.reset(seed=0)
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(info["reference"]["position"]))


# ------------------------------------------------------ episode length, config
def test_episode_length_is_derived_from_the_trajectory():
    dt = 0.05
    line = gym.make(FIGURE_EIGHT_ID, trajectory="line").unwrapped
    assert line.task.episode_steps == round(OPEN_PATH_S / dt) == 600
    route = Waypoints([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0]], speed=0.5)
    assert route.duration_s == pytest.approx(6.0)
    waypoints = gym.make(FIGURE_EIGHT_ID, trajectory=route).unwrapped
    assert waypoints.task.episode_steps == 120
    eight = gym.make(FIGURE_EIGHT_ID, dt=0.1).unwrapped
    assert eight.task.episode_steps == math.ceil(2 * (2 * math.pi / 0.3) / 0.1)
    assert gym.make(FIGURE_EIGHT_ID, trajectory="line", episode_steps=50).unwrapped \
        .task.episode_steps == 50
    venv = vector(trajectory=route, max_error=100.0)
    assert venv.unwrapped.max_episode_steps is None
    venv.reset(seed=0)
    for step in range(1, 121):
        truncated = venv.step(np.zeros((2, 2)))[3]
        assert truncated.all() == (step == 120)


@pytest.mark.parametrize("kwargs", [
    {"trajectory": Waypoints([[0.0, 0.0], [1.0, 0.0]], times=[0.0, 1e12])},
    {"dt": 1e-12},
    {"trajectory": "circle", "trajectory_kwargs": {"angular_speed": 5e-324}},
], ids=["long waypoints", "tiny dt", "endless circle"])
def test_a_derived_episode_length_too_long_names_what_the_user_passed(kwargs):
    with pytest.raises(ValueError, match="episode length derived from trajectory=.* and "
                                         "dt=.*pass episode_steps="):
        gym.make(FIGURE_EIGHT_ID, **kwargs)
    if "dt" not in kwargs:  # an explicit length is accepted
        assert gym.make(FIGURE_EIGHT_ID, episode_steps=50, **kwargs).unwrapped \
            .task.episode_steps == 50


def test_a_waypoints_episode_ends_with_its_route():
    route = Waypoints([[0.0, 0.0], [0.6, 0.0]], times=[0.0, 2.0])
    env = gym.make(FIGURE_EIGHT_ID, trajectory=route, max_error=10.0)
    env.reset(seed=0)
    steps, truncated = 0, False
    while not truncated:
        truncated = env.step([0.3, 0.0])[3]
        steps += 1
    assert steps == 40  # 2 s at dt = 0.05


@pytest.mark.parametrize("overrides", [
    {},
    {"theta": "khepera3", "dynamics": "slow", "trajectory": "line", "dt": 0.02},
    {"trajectory": Waypoints([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]), "preview_steps": 2},
    {"theta_choices": ["paper", "pioneer3dx"], "theta_spread": 0.1,
     "dynamics_choices": ["slow", "paper"],
     "disturbance_range": ([-0.01, 0.0, 0.0, -0.1, 0.0], [0.01, 0.0, 0.0, 0.1, 0.0])},
    {"trajectory": "circle", "trajectory_kwargs": {"radius": 0.8}, "episode_steps": 99},
], ids=["defaults", "robot", "waypoints", "randomised", "circle"])
def test_the_readable_configuration_round_trips_through_make(overrides):
    env = gym.make(FIGURE_EIGHT_ID, **overrides)
    config = env.unwrapped.config
    again = gym.make(FIGURE_EIGHT_ID, **config)
    assert repr(again.unwrapped.config) == repr(config)
    venv = vector(**config)
    assert repr(venv.unwrapped.config) == repr(config)
    obs, info = env.reset(seed=5)
    obs2, info2 = again.reset(seed=5)
    np.testing.assert_array_equal(obs, obs2)
    np.testing.assert_array_equal(env.unwrapped.core.plant.theta, again.unwrapped.core.plant.theta)
    assert ("plant" in info) == ("plant" in info2)
    assert rowbot_env.resolve_config(rowbot_env.figure_eight_config(), config).as_dict().keys() \
        == config.keys()


@pytest.mark.parametrize("kwargs", [{"trajectory_kwargs": {"r_e": 1e300}},
                                    {"trajectory": "line", "trajectory_kwargs": {"speed": 1e300}},
                                    {"trajectory": "circle",
                                     "trajectory_kwargs": {"radius": 1e200}}])
def test_an_absurd_reference_is_refused_naming_the_trajectory(kwargs):
    with pytest.raises(ValueError, match=r"trajectory .* reaches .* within the episode"):
        gym.make(FIGURE_EIGHT_ID, **kwargs)
    gym.make(FIGURE_EIGHT_ID, trajectory="line", trajectory_kwargs={"speed": 30.0})  # 900 m
