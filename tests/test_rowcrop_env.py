"""RowBot/RowCrop-v0 at the environment level (issue 10): theta through eq. 2 as the tank
empties, the clean task equal to tracking the route on the figure eight's env, noise on
the observation only, determinism, the vector env equal to single envs, errors,
treated/missed accounting on scripted drives, rendering and copies.

Gymnasium's and SB3's ``check_env`` on the default id run in ``tests/test_env.py``
(parametrised over ``ENV_SPECS``); here they also run on the clean and the rendering
configuration."""

from __future__ import annotations

import copy
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import rowbot_baselines
import rowbot_env
from rowbot_env import FIGURE_EIGHT_ID, ROW_CROP_ID, ROW_CROP_V1_ID
from rowbot_env.rendering.frames import (
    ROW_COLOR,
    SOIL_COLOR,
    WEED_AHEAD_COLOR,
    WEED_MISSED_COLOR,
    WEED_TREATED_COLOR,
)
from rowbot_env.tasks.row_crop.realities import PHYSICAL_FULL_TANK, box_inertia

PAPER_THETA = (1.0, 0.4, 0.2, 1.1, 0.2, 0.9)
"""The paper's simulated robot (sec. IV)."""
OFF = {"tank_kg": 0.0, "drift_u_std": 0.0, "drift_omega_std": 0.0, "slip_std": 0.0,
       "bump_rate_hz": 0.0, "gnss_position_std": 0.0, "gnss_heading_std": 0.0}
"""Every reality off (slope is off by default): the clean task."""
SMALL = {"n_rows": 2, "length": 3.0}
"""Two rows and one headland turn: a short episode (about 27 s, 536 steps)."""
TINY = {"n_rows": 1, "length": 1.0}
"""One short row (about 8.5 s)."""
DESIGNED_WARNINGS = ("is out of date. You should consider upgrading to version `v1`",  # -v0
                     "symmetric and normalized", "Box observation space minimum value",
                     "Box observation space maximum value")


def same(a, b, atol=0.0, path=""):
    """Same structure and types; numbers equal (bit for bit when ``atol`` is 0)."""
    assert type(a) is type(b), f"{path}: {type(a)} != {type(b)}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"{path}: {sorted(a)} != {sorted(b)}"
        for key in a:
            same(a[key], b[key], atol, f"{path}/{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b)):
            same(x, y, atol, f"{path}[{k}]")
    elif isinstance(a, np.ndarray):
        assert a.shape == b.shape and a.dtype == b.dtype, path
        if a.dtype == object:
            for k, (x, y) in enumerate(zip(a, b)):
                assert (x is None) == (y is None), f"{path}[{k}]"
                if x is not None:
                    same(x, y, atol, f"{path}[{k}]")
        elif atol == 0.0 or a.dtype == bool:
            np.testing.assert_array_equal(a, b, err_msg=path)
        else:
            np.testing.assert_allclose(a, b, rtol=0.0, atol=atol, err_msg=path)
    elif isinstance(a, float) and atol:
        assert abs(a - b) <= atol, f"{path}: {a!r} != {b!r}"
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"


def route_start(env, lateral=0.0, heading=0.0):
    """The route's start (at rest), shifted ``lateral`` [m] left of the rows and turned
    ``heading`` [rad]."""
    u = env.unwrapped
    h = u.route.sample(0.0)[0] + lateral * u.route.field.normal
    return np.array([h[0], h[1], u.route.start_heading() + heading, 0.0, 0.0])


def drive(env, controller, start=None, seed=0, actions=None):
    """One episode from ``start`` (or the seeded start) under ``controller`` (or the
    recorded ``actions``, open loop); returns the actions, observations, infos and the
    last (terminated, truncated)."""
    obs, info = env.reset(seed=seed, options=None if start is None else {"state": start})
    task = getattr(env.unwrapped, "rowcrop", None)
    out = {"actions": [], "obs": [obs], "infos": [info], "rewards": [], "gnss": []}

    def record_gnss():
        if task is not None:
            out["gnss"].append(task.gnss[0].copy())

    record_gnss()
    k = 0
    while True:
        if actions is None:
            action, _ = controller.predict(obs, episode_start=np.array([k == 0]))
        else:
            action = actions[k]
        obs, reward, terminated, truncated, info = env.step(action)
        out["actions"].append(action)
        out["rewards"].append(reward)
        out["obs"].append(obs)
        out["infos"].append(info)
        record_gnss()
        k += 1
        if terminated or truncated or (actions is not None and k == len(actions)):
            out["end"] = (terminated, truncated)
            return out


@pytest.fixture(scope="module")
def clean():
    """The clean task on the small field, the true-theta dynamic controller from the
    route's start, with rendering."""
    env = gym.make(ROW_CROP_ID, field=SMALL, render_mode="rgb_array", **OFF)
    controller = rowbot_baselines.make("dynamic", env, theta_hat=PAPER_THETA)
    start = route_start(env)
    return env, start, drive(env, controller, start)


@pytest.fixture(scope="module")
def real():
    """The default realities on the small field, the true-theta dynamic controller on
    the noisy observation."""
    env = gym.make(ROW_CROP_ID, field=SMALL)
    controller = rowbot_baselines.make("dynamic", env, theta_hat=PAPER_THETA)
    return env, drive(env, controller, seed=7)


# ------------------------------------------------------------------------ checkers
@pytest.mark.parametrize("kwargs", [pytest.param(OFF, id="clean"),
                                    pytest.param({"render_mode": "rgb_array"}, id="rgb_array")])
def test_checkers_pass_on_other_configurations(kwargs):
    with warnings.catch_warnings(record=True) as records:
        warnings.simplefilter("always")
        env = gym.make(ROW_CROP_ID, field=TINY, **kwargs)
        gym_check_env(env.unwrapped, skip_render_check=False)
        sb3_check_env(env.unwrapped, warn=True)
    assert [str(w.message) for w in records
            if not any(text in str(w.message) for text in DESIGNED_WARNINGS)] == []


# ------------------------------------------------------------------ tank and eq. 2
def theta_eq2(mass):
    """Eq. 2 straight from the physical parameters at ``mass`` (I_z of the box)."""
    return np.array(rowbot_env.theta_from_physical(
        **{**PHYSICAL_FULL_TANK, "m": mass, "I_z": box_inertia(mass)}))


def test_mass_falls_linearly_and_theta_follows_eq2(real):
    env, run = real
    u = env.unwrapped
    cfg, duration = u.config, u.route.duration_s
    full, tank = cfg["mass_full_kg"], cfg["tank_kg"]
    assert (full, tank) == (150.0, 30.0)
    first = run["infos"][0]
    np.testing.assert_array_equal(first["plant"]["theta"], PAPER_THETA)
    assert first["mass_kg"] == full
    np.testing.assert_allclose(theta_eq2(full)[:5], PAPER_THETA[:5], rtol=1e-12)
    assert run["end"] == (True, False)
    for info in run["infos"]:
        t, mass = info["time"], info["mass_kg"]
        assert mass == pytest.approx(full - tank * min(t / duration, 1.0), abs=1e-9)
        expected = np.array(PAPER_THETA) * theta_eq2(mass) / theta_eq2(full)
        np.testing.assert_allclose(info["plant"]["theta"], expected, rtol=0, atol=1e-12,
                                   err_msg=f"t = {t}")
    last = run["infos"][-1]
    assert last["time"] >= duration - 1e-9 and last["mass_kg"] == pytest.approx(full - tank)
    # theta1, theta2, theta3, theta5 fall with the mass; theta4, theta6 do not depend on it
    theta = last["plant"]["theta"]
    assert np.all(theta[[0, 1, 2, 4]] < np.array(PAPER_THETA)[[0, 1, 2, 4]])
    assert theta[0] == pytest.approx(0.84, abs=0.005)
    assert (theta[3], theta[5]) == (PAPER_THETA[3], PAPER_THETA[5])


def test_a_heavier_robot_and_tank_scale_theta_from_the_configured_plant():
    env = gym.make(ROW_CROP_ID, field=TINY, mass_full_kg=300.0, tank_kg=100.0,
                   theta="pioneer3dx", max_error=100.0)
    u = env.unwrapped
    base = np.array(rowbot_env.THETA_PRESETS["pioneer3dx"])
    _, info = env.reset(seed=1)
    np.testing.assert_array_equal(info["plant"]["theta"], base)
    terminated = False
    while not terminated:
        *_, terminated, truncated, info = env.step(np.zeros(2))
        assert not truncated
        mass = 300.0 - 100.0 * min(info["time"] / u.route.duration_s, 1.0)
        assert info["mass_kg"] == pytest.approx(mass, abs=1e-9)
        np.testing.assert_allclose(info["plant"]["theta"],
                                   base * theta_eq2(mass) / theta_eq2(300.0), rtol=1e-12)
    assert info["mass_kg"] == pytest.approx(200.0)


# ----------------------------------------------------------- clean = route tracking
def test_clean_task_is_tracking_the_route_on_the_figure_eight_env(clean):
    env, start, run = clean
    u = env.unwrapped
    fig = gym.make(FIGURE_EIGHT_ID, trajectory=u.route, dynamics="slow",
                   max_error=u.config["max_error"], episode_steps=u.task.episode_steps)
    controller = rowbot_baselines.make("dynamic", fig, theta_hat=PAPER_THETA)
    other = drive(fig, controller, start, actions=None)
    steps = len(run["infos"])
    assert len(other["infos"]) >= steps
    size = fig.observation_space.shape[0]
    for k, (a, b) in enumerate(zip(run["infos"], other["infos"][:steps])):
        assert a["tracking_error"] == pytest.approx(b["tracking_error"], abs=1e-9), k
        np.testing.assert_allclose(a["state"], b["state"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(run["obs"][k][:size], other["obs"][k], rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.array(run["actions"]), np.array(other["actions"][:steps - 1]),
                               rtol=0, atol=1e-9)
    assert max(i["tracking_error"] for i in run["infos"][1:]) < 0.01
    # the reward: the figure eight's plus reward_weed_weight (1) per weed treated
    treated = np.diff([i["weeds_treated"] for i in run["infos"]])
    np.testing.assert_allclose(np.array(run["rewards"]) - other["rewards"][:steps - 1], treated,
                               rtol=0, atol=1e-9)
    # the appended fields: the row's lateral error (0 in the headland) and spraying
    layout = u.observation_layout
    for obs, info in zip(run["obs"], run["infos"]):
        assert obs[layout["spraying"]][0] == info["spraying"] == float(info["row"] >= 0)
        assert obs[layout["row_lateral_error"]][0] == np.float32(info["lateral_error"])
        if not info["spraying"]:
            assert info["lateral_error"] == 0.0


@pytest.mark.parametrize("kwargs", [
    pytest.param({"disturbance": (0.02, -0.05, 0.0, 0.1, -0.2)}, id="disturbance"),
    pytest.param({"disturbance_range": ((0.0, -0.1, 0.0, 0.0, -0.3), (0.05, 0.0, 0.0, 0.2, 0.0))},
                 id="disturbance_range"),
])
def test_the_tracking_disturbance_keywords_act_as_on_the_figure_eight(kwargs):
    env = gym.make(ROW_CROP_ID, field=TINY, **OFF, **kwargs)
    fig = gym.make(FIGURE_EIGHT_ID, trajectory=env.unwrapped.route, dynamics="slow", **kwargs)
    start = route_start(env)
    actions = [np.array([0.3, 0.2 * np.sin(0.1 * k)]) for k in range(40)]
    a = drive(env, None, start, seed=4, actions=actions)
    b = drive(fig, None, start, seed=4, actions=actions)
    for x, y in zip(a["infos"], b["infos"]):
        # the figure eight reports its plant only when randomised
        delta = y["plant"]["disturbance"] if "plant" in y else kwargs["disturbance"]
        np.testing.assert_allclose(x["plant"]["disturbance"], delta, rtol=0, atol=1e-15)
        np.testing.assert_allclose(x["state"], y["state"], rtol=0, atol=1e-9)
    assert np.any(a["infos"][-1]["plant"]["disturbance"] != 0.0)


def test_a_slope_moves_h_downhill_at_the_configured_slip(clean):
    _, start, run = clean
    env = gym.make(ROW_CROP_ID, field=SMALL, slope_rad=0.1, **OFF)
    sloped = drive(env, None, start, actions=run["actions"][:200])
    # eq. 1 does not depend on the position: the same commands give the same path, moved
    # by the slip velocity 0.2 m/s/rad * 0.1 rad to the right of the rows (-normal)
    down = -env.unwrapped.route.field.normal * 0.2 * 0.1
    for a, b in zip(sloped["infos"], run["infos"]):
        np.testing.assert_allclose(a["state"][:2] - b["state"][:2], down * a["time"], atol=1e-9)
        np.testing.assert_array_equal(a["state"][2:], b["state"][2:])
        if a["time"] > 0.0:  # the slip of the step (the reset info: the configured plant)
            np.testing.assert_allclose(a["plant"]["disturbance"][:2], down, rtol=0, atol=1e-15)


# ------------------------------------------------------------- noise: obs only
def test_gnss_noise_reaches_the_observation_only(real):
    env, run = real
    quiet = gym.make(ROW_CROP_ID, field=SMALL, gnss_position_std=0.0, gnss_heading_std=0.0)
    replay = drive(quiet, None, seed=7, actions=run["actions"])
    layout = env.unwrapped.observation_layout
    pos, head = layout["position_error_world"], layout["heading_cos_sin"]
    for k, (a, b) in enumerate(zip(run["infos"], replay["infos"])):
        np.testing.assert_array_equal(a["state"], b["state"], err_msg=f"step {k}")
        assert a["lateral_error"] == b["lateral_error"] and a["weeds_treated"] == b["weeds_treated"]
        # the measured position is the true one plus the GNSS error of that step
        np.testing.assert_allclose(run["obs"][k][pos], replay["obs"][k][pos] - run["gnss"][k][:2],
                                   atol=2e-6)
        # the row's lateral error: measured (noisy) in the observation, true in info
        lateral = run["obs"][k][layout["row_lateral_error"]][0]
        route = env.unwrapped.route
        measured = np.asarray(a["state"][:2]) + run["gnss"][k][:2]
        if a["row"] >= 0 and route.field.row_at(measured) == a["row"]:
            left = route.row_direction(int(a["row"])) * route.field.normal  # of the driver
            assert lateral == pytest.approx(a["lateral_error"] + run["gnss"][k][:2] @ left,
                                            abs=1e-6)
        elif route.field.row_at(measured) < 0:  # the measured h is in the headland
            assert lateral == 0.0
    # the preview: the route ahead in the body frame of the measured pose
    u, preview = env.unwrapped, layout["preview_body"]
    steps, pdt = u.config["preview_steps"], u.config["preview_dt"]
    for k in (0, 100, 300):
        info, n = run["infos"][k], run["gnss"][k]
        x, y = info["state"][:2] + n[:2]
        psi = info["state"][2] + n[2]
        ahead = np.array([u.route.sample(info["time"] + pdt * (j + 1))[0] for j in range(steps)])
        c, s = np.cos(psi), np.sin(psi)
        body = np.stack([c * (ahead[:, 0] - x) + s * (ahead[:, 1] - y),
                         -s * (ahead[:, 0] - x) + c * (ahead[:, 1] - y)], -1)
        np.testing.assert_allclose(run["obs"][k][preview].reshape(-1, 2), body, atol=1e-5)
    assert not np.array_equal(np.array(run["obs"]), np.array(replay["obs"]))
    assert np.all(np.array(replay["gnss"]) == 0.0)
    # spread: 16 robots for 6 s against the same robots without GNSS errors
    n = 16
    noisy, plain = (gym.make_vec(ROW_CROP_ID, num_envs=n, vectorization_mode="vector_entry_point",
                                 field=TINY, **kw)
                    for kw in ({}, {"gnss_position_std": 0.0, "gnss_heading_std": 0.0}))
    diffs, angles = [], []
    obs_a, info_a = noisy.reset(seed=3)
    obs_b, info_b = plain.reset(seed=3)
    for _ in range(120):
        np.testing.assert_array_equal(info_a["state"], info_b["state"])
        diffs.append(obs_a[:, pos] - obs_b[:, pos])
        ca, sa = obs_a[:, head].T.astype(np.float64)
        cb, sb = obs_b[:, head].T.astype(np.float64)
        angles.append(np.arctan2(sa * cb - ca * sb, ca * cb + sa * sb))
        action = np.tile([0.3, 0.0], (n, 1))
        obs_a, _, _, _, info_a = noisy.step(action)
        obs_b, _, _, _, info_b = plain.step(action)
    assert np.std(diffs) == pytest.approx(0.01, rel=0.25)
    assert abs(np.mean(diffs)) < 0.004
    assert np.std(angles) == pytest.approx(0.005, rel=0.25)


# -------------------------------------------------------------------- determinism
def test_same_seed_same_field_weeds_noise_and_episode_bit_for_bit():
    def episode(seed, field_seed=4):
        env = gym.make(ROW_CROP_ID, field_seed=field_seed, field={"n_rows": 2})
        obs, info = env.reset(seed=seed)
        u = env.unwrapped
        rng = np.random.default_rng(0)
        steps = [env.step(np.array([0.45, 0.0]) + rng.normal(0.0, [0.05, 0.2]))
                 for _ in range(60)]
        return (u.route.field, u.route.polyline(), u.rowcrop.nozzles.xy.copy(),
                u.rowcrop.gnss.copy(), obs, info, steps)

    a, b, c = episode(5), episode(5), episode(6)
    same(a[1:], b[1:])
    assert a[0] == b[0] == c[0]  # the field comes from field_seed, not from the episode
    assert a[0] != episode(5, field_seed=9)[0]
    assert a[2].shape != c[2].shape or not np.array_equal(a[2], c[2])  # other weeds
    assert not np.array_equal(a[4], c[4]) and not np.array_equal(a[3], c[3])


def test_configuration_round_trips_through_make_and_make_vec():
    u = gym.make(ROW_CROP_ID, field=SMALL, slope_rad=0.05, field_seed=None).unwrapped
    cfg = u.config
    assert cfg["field"] == SMALL and cfg["slope_rad"] == 0.05 and "trajectory" not in cfg
    assert gym.make(ROW_CROP_ID, **cfg).unwrapped.config == cfg
    venv = gym.make_vec(ROW_CROP_ID, num_envs=2, vectorization_mode="vector_entry_point", **cfg)
    assert venv.unwrapped.config == cfg
    assert venv.unwrapped.route.duration_s == u.route.duration_s


@pytest.mark.parametrize("env_id", [ROW_CROP_ID, ROW_CROP_V1_ID])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP],
                         ids=lambda m: m.value)
def test_vector_env_equals_single_envs_across_terminations(mode, env_id):
    n = 3
    kwargs = {"field": TINY, "max_error": 0.3}
    ours = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode=mode, **kwargs)
    theirs = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync",
                          vector_kwargs={"autoreset_mode": mode}, **kwargs)
    assert ours.unwrapped.autoreset_mode is mode
    obs, info = ours.reset(seed=20)
    same((obs, info), theirs.reset(seed=20), atol=1e-9)
    controller = rowbot_baselines.make("dynamic", ours, theta_hat=PAPER_THETA)
    rng = np.random.default_rng(2)
    # robot 0 follows the route to its end, robot 1 with noisy commands, robot 2 lags
    # (commands at 40 %) past max_error, again and again
    gain = np.array([[1.0], [1.0], [0.4]])
    spread = np.array([[0.0, 0.0], [0.05, 0.2], [0.05, 0.2]])
    start, pending = np.ones(n, dtype=bool), np.zeros(n, dtype=bool)
    ends = {"route": 0, "error": 0, "truncated": 0}
    for _ in range(230):
        action, _ = controller.predict(obs, episode_start=start)
        action = gain * action + spread * rng.standard_normal((n, 2))
        mine, other = ours.step(action), theirs.step(action)
        same(mine, other, atol=1e-9)
        obs, _, terminated, truncated, info = mine
        final = info.get("final_info", info) if mode is AutoresetMode.SAME_STEP else info
        for i in np.flatnonzero(terminated):
            ends["route" if final["time"][i] >= ours.unwrapped.route.duration_s else "error"] += 1
        ends["truncated"] += int(truncated.sum())
        done = terminated | truncated
        # the reset observation comes with this step (SAME_STEP) or the next (NEXT_STEP)
        start, pending = (done, start) if mode is AutoresetMode.SAME_STEP else (pending, done)
    assert ends["route"] >= 1 and ends["error"] >= 1, ends


def test_sb3_adapter_equals_sb3_dummy_vec_env_of_single_envs():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rowbot_agents.sb3_vec import make_sb3_vec_env

    kwargs = {"field": TINY, "max_error": 0.3}
    ours = make_sb3_vec_env(ROW_CROP_ID, 2, **kwargs)
    theirs = DummyVecEnv([lambda: gym.make(ROW_CROP_ID, **kwargs) for _ in range(2)])
    assert ours.seed(3) == theirs.seed(3)
    np.testing.assert_array_equal(ours.reset(), theirs.reset())
    rng = np.random.default_rng(0)
    dones = 0
    for _ in range(200):
        action = (np.array([0.45, 0.0]) + rng.normal(0.0, [0.1, 0.5], (2, 2))).astype(np.float32)
        obs, rew, done, infos = ours.step(action)
        obs2, rew2, done2, infos2 = theirs.step(action)
        np.testing.assert_allclose(obs, obs2, rtol=0, atol=1e-6)
        np.testing.assert_allclose(rew, rew2, rtol=0, atol=1e-6)
        np.testing.assert_array_equal(done, done2)
        for i in np.flatnonzero(done):
            np.testing.assert_allclose(infos[i]["terminal_observation"],
                                       infos2[i]["terminal_observation"], rtol=0, atol=1e-6)
            assert infos[i]["weeds_treated"] == infos2[i]["weeds_treated"]
        dones += int(done.sum())
    assert dones >= 1


# ------------------------------------------------------------------------- errors
@pytest.mark.parametrize("kwargs, error, match", [
    ({"field": {"n_rows": 0}}, ValueError, r"n_rows must be an integer from 1 to 2000, got 0"),
    ({"field": {"spacing": -0.75}}, ValueError, r"spacing must be a finite number > 0"),
    ({"field": {"length": 0.0}}, ValueError, r"length must be a finite number > 0"),
    ({"turn": "u", "field": {"spacing": 0.2}}, ValueError,
     r"U-turn over the 0.2 m row gap .* tighter than the robot can make"),
    ({"working_speed": 2.0}, ValueError, r"working_speed must be <="),
    ({"field": {"headland": 0.3}}, ValueError, r"the route needs a headland of"),
    ({"nozzle_width": 1.0}, ValueError, r"nozzle_width \(the nozzle array, 1.0 m\) must be below "
                                        r"the row spacing 0.75 m"),
    ({"weed_band_width": 0.8}, ValueError, r"weed_band_width must be below the row spacing"),
    ({"crop_half_width": 0.4}, ValueError, r"crop_half_width must be below half the row spacing"),
    ({"tank_kg": 150.0}, ValueError, r"tank_kg must be below mass_full_kg"),
    ({"slip_std": -0.01}, ValueError, r"slip_std must be a finite number >= 0"),
    ({"turn": "zigzag"}, ValueError, r"turn must be one of"),
    ({"field": {"rows": 3}}, ValueError, r"field keywords are invalid: .*'rows'"),
    ({"field": "big"}, ValueError, r"field must be None, a CropField or a dict"),
    ({"field_seed": -1}, ValueError, r"field_seed must be None or an integer >= 0"),
    ({"trajectory": "line"}, TypeError, r"unknown configuration keyword\(s\) \['trajectory'\] "
                                        r"\(the route is the task's own\)"),
    ({"nozles": 0.1}, TypeError, r"unknown configuration keyword\(s\) \['nozles'\]"),
])
def test_bad_configuration_is_a_clear_error_at_make(kwargs, error, match):
    with pytest.raises(error, match=match):
        gym.make(ROW_CROP_ID, **kwargs)
    with pytest.raises(error, match=match):
        gym.make_vec(ROW_CROP_ID, num_envs=2, vectorization_mode="vector_entry_point", **kwargs)


@pytest.mark.parametrize("state, match", [
    ([0.0, 0.0, 0.0], r"options\['state'\] must be 5 finite numbers \(shape \(5,\)\), got shape \(3,\)"),
    ([[0.0, 0.0, 0.0, 0.0, 0.0]], r"options\['state'\] must be 5 finite numbers \(shape \(5,\)\)"),
    ([float("nan"), 0.0, 0.0, 0.0, 0.0], r"options\['state'\] must be 5 finite numbers"),
    ("start", r"options\['state'\] must be 5 finite numbers"),
])
def test_bad_start_state_is_named_as_on_the_figure_eight(state, match):
    env = gym.make(ROW_CROP_ID, field=TINY).unwrapped
    with pytest.raises(ValueError, match=match):
        env.reset(options={"state": state})


@pytest.mark.parametrize("action, match", [
    ([float("nan"), 0.0], r"action must be finite numbers"),
    ([0.1, 0.2, 0.3], r"action must have shape \(2,\) \(\[u_ref m/s, omega_ref rad/s\]\), "
                      r"got shape \(3,\)"),
    ([[0.1, 0.2]], r"action must have shape \(2,\)"),
    ("go", r"action must be numbers"),
])
def test_bad_action_is_named_as_on_the_figure_eight(action, match):
    env = gym.make(ROW_CROP_ID, field=TINY).unwrapped
    env.reset(seed=0)
    with pytest.raises(ValueError, match=match):
        env.step(action)


# --------------------------------------------------------------------- accounting
def test_centred_clean_drive_treats_every_weed_without_crop_damage(clean):
    env, _, run = clean
    last = run["infos"][-1]
    assert run["end"] == (True, False)  # terminated at the route's end, not truncated
    assert last["time"] == pytest.approx(env.unwrapped.route.duration_s, abs=env.unwrapped.dt)
    assert last["weeds_total"] > 10
    assert last["weeds_passed"] == last["weeds_treated"] == last["weeds_total"]
    assert last["weeds_missed"] == 0 and last["crop_damage"] == 0
    rows = {i["row"] for i in run["infos"]}
    assert rows == {-1.0, 0.0, 1.0}
    lateral = np.array([i["lateral_error"] for i in run["infos"] if i["spraying"]])
    assert np.abs(lateral).max() < 0.01


def test_drive_offset_past_half_the_array_misses_the_first_row(clean):
    _, _, run = clean
    env = gym.make(ROW_CROP_ID, field=SMALL, **OFF)  # the same weeds (seed 0), own state
    # the clean drive's commands, open loop, from 0.15 m left, turned 0.03 rad left: the
    # plant is translation and rotation invariant, so the path is the centred one moved
    # (h drifts from 0.15 to about 0.26 m off row 0; its left wheel onto row 1)
    shifted = drive(env, None, route_start(env, lateral=0.15, heading=0.03),
                    actions=run["actions"])
    nozzles = env.unwrapped.rowcrop.nozzles
    in_first = int((nozzles.row[0] == 0).sum())
    assert in_first > 5
    leaving = next(i for i, (a, b) in enumerate(zip(shifted["infos"], shifted["infos"][1:]))
                   if a["row"] == 0 and b["row"] != 0)
    info = shifted["infos"][leaving]
    assert info["weeds_passed"] == in_first and info["weeds_treated"] == 0
    assert info["weeds_missed"] == in_first
    assert info["crop_damage"] >= 1  # a wheel entered row 1
    assert all(abs(i["lateral_error"]) > 0.125 for i in shifted["infos"][:leaving] if i["row"] == 0)


def test_a_robot_behind_the_route_still_sprays_the_row_ends(clean):
    _, start, run = clean
    env = gym.make(ROW_CROP_ID, field=SMALL, **OFF)
    # the clean drive's commands one second late, open loop: the same path, 0.5 m behind.
    # The nozzles spray where the robot is (its h in a row's strip), not on the route's
    # schedule, so the first row's end is still treated after the route has turned.
    late = 20
    behind = drive(env, None, start, actions=[np.zeros(2)] * late + run["actions"])
    nozzles = env.unwrapped.rowcrop.nozzles
    last = behind["infos"][-1]
    assert behind["end"] == (True, False) and len(behind["actions"]) == len(run["actions"])
    assert max(i["tracking_error"] for i in behind["infos"]) == pytest.approx(0.5, abs=0.02)
    valid = nozzles.valid[0]
    along = env.unwrapped.route.field.to_field(nozzles.xy[0][valid])[:, 0]
    row, passed, treated = nozzles.row[0][valid], nozzles.passed[0][valid], nozzles.treated[0][valid]
    length = SMALL["length"]
    late_first = (row == 0) & (along > length - 0.45)  # the route had left row 0 by then
    assert late_first.sum() >= 1 and treated[late_first].all()
    assert np.array_equal(passed, treated)  # on the clean path every passed weed is hit
    assert last["weeds_passed"] == passed.sum() and last["weeds_missed"] == 0
    for a, b in zip(behind["infos"], behind["infos"][1:]):
        assert b["weeds_passed"] >= a["weeds_passed"] and b["weeds_treated"] >= a["weeds_treated"]


def test_episode_length_follows_the_route_and_leaving_the_field_terminates():
    from rowbot_env.tasks.row_crop.row_crop_env import END_MARGIN_STEPS

    for field in (None, SMALL, TINY, {"n_rows": 3, "length": 5.0, "spacing": 0.9}):
        u = gym.make(ROW_CROP_ID, field=field).unwrapped
        expected = int(np.ceil(u.route.duration_s / u.dt - 1e-9)) + END_MARGIN_STEPS
        assert u.task.episode_steps == expected, field
    env = gym.make(ROW_CROP_ID, field=TINY, max_error=50.0, **OFF)
    u = env.unwrapped
    normal = u.route.field.normal
    inside = route_start(env, lateral=0.9)  # within field_margin (1 m) of row 0
    env.reset(options={"state": inside})
    assert env.step(np.zeros(2))[2] is False
    outside = route_start(env, lateral=-1.1)
    env.reset(options={"state": outside})
    _, _, terminated, truncated, info = env.step(np.zeros(2))
    assert terminated and not truncated and info["tracking_error"] < 50.0
    assert (info["state"][:2] - u.route.sample(0.0)[0]) @ normal == pytest.approx(-1.1)


# ---------------------------------------------------------------------- rendering
def colours(frame):
    """The colours of the field (the rows above the legend strip, whose swatches hold
    every colour: the field's soil reaches column 0, the legend's white does not)."""
    soil = np.flatnonzero(np.all(frame[:, 0] == SOIL_COLOR, axis=1))
    return {tuple(c) for c in frame[: soil.max() + 1].reshape(-1, 3)}


def test_rgb_array_frame_shows_the_field_and_treated_weeds_green(clean):
    env, _, _ = clean
    frame = env.render()  # after the clean drive: every weed treated
    assert frame.shape[1:] == (900, 3) and frame.shape[0] < 900 and frame.dtype == np.uint8
    seen = colours(frame)
    assert {SOIL_COLOR, ROW_COLOR, WEED_TREATED_COLOR} <= seen
    assert WEED_AHEAD_COLOR not in seen
    fresh = gym.make(ROW_CROP_ID, field=SMALL, render_mode="rgb_array")
    fresh.reset(seed=0)
    seen = colours(fresh.render())
    assert WEED_AHEAD_COLOR in seen and WEED_TREATED_COLOR not in seen
    venv = gym.make_vec(ROW_CROP_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        field=SMALL, render_mode="rgb_array")
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2 and all(f.shape == frame.shape for f in frames)
    assert WEED_MISSED_COLOR != WEED_TREATED_COLOR


# ------------------------------------------------------------------------- copies
@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
@pytest.mark.parametrize("vector", [False, True], ids=["single", "vector"])
def test_copies_mid_episode_continue_bit_for_bit(how, vector):
    if vector:
        env = gym.make_vec(ROW_CROP_ID, num_envs=2, vectorization_mode="vector_entry_point",
                           field=TINY)
    else:
        env = gym.make(ROW_CROP_ID, field=TINY)
    env.reset(seed=8)
    rng = np.random.default_rng(1)
    shape = (2, 2) if vector else (2,)
    actions = [np.array([0.4, 0.0]) + rng.normal(0.0, 0.1, shape) for _ in range(90)]
    for action in actions[:30]:
        env.step(action)
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    same([env.step(a) for a in actions[30:]], [twin.step(a) for a in actions[30:]])


# ---------------------------------------------------------- the compiled task's numbers
NUMPY_TASK_RECORD = {
    "steps": 251, "reward_sum": 1.5502623080153608, "weeds_treated": 3.0,
    "weeds_passed": 15.0, "crop_damage": 2.0, "row": 1.0,
    "lateral_error": 0.07404703613866148, "mass_kg": 146.61683141218757,
    "last_obs": [0.7318602, -0.667149, 0.94419724, 0.32938057, 0.41349334, 0.011777407, 0.5,
                 0.0, 0.0, 0.0, 0.5146446, 0.09073425, 0.7073238, -0.9533259, 0.94337314,
                 -1.035671, 1.1794224, -1.1180161, 1.4154718, -1.2003614, 1.6515211,
                 -1.2827065, 0.08285101, 1.0],
}
"""An episode of the default task (seed 3, a noisy open-loop drive) recorded with the
NumPy implementation of the task that the compiled kernels replaced (commit 06355ab, on
an AMD EPYC)."""


def test_the_compiled_task_gives_the_numbers_of_the_numpy_task_it_replaced():
    """The same weeds, drift, bumps and GNSS errors (the per-step noise drawn in blocks
    is the step-by-step stream), the same accounting: the counts equal, the rewards and
    the true lateral error to 1e-9 relative. The observation differs by at most about
    one float32 ulp (1.2e-7 seen), because the GNSS error now enters the measured pose
    before the observation is rounded to float32, not the float32 observation after."""
    env = gym.make(ROW_CROP_ID)
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    rewards, steps = [], 0
    while True:
        obs, reward, terminated, truncated, info = env.step(
            np.array([0.45, 0.0]) + rng.normal(0.0, [0.05, 0.2]))
        rewards.append(reward)
        steps += 1
        if terminated or truncated or steps >= 2000:
            break
    want = NUMPY_TASK_RECORD
    assert steps == want["steps"]
    for key in ("weeds_treated", "weeds_passed", "crop_damage", "row"):
        assert info[key] == want[key], key
    for key in ("lateral_error", "mass_kg"):
        assert info[key] == pytest.approx(want[key], rel=1e-9), key
    assert sum(rewards) == pytest.approx(want["reward_sum"], rel=1e-9)
    np.testing.assert_allclose(obs, want["last_obs"], rtol=0.0, atol=1e-6)


@pytest.mark.parametrize("used", [0, 1, 17, 63, 64, 65, 130])
def test_step_noise_is_the_step_by_step_stream_and_leaves_the_generator_there(used):
    """The per-step random numbers are drawn, when the step runs, from the robot's own
    generator in the order of a step-by-step draw (standard_normal(4), random(),
    standard_normal(3)), after the episode's start, weeds and GNSS error; after ``used``
    steps the generator is where those draws leave it."""
    from rowbot_env.tasks.row_crop.row_crop_kernels import draw_noise

    venv = gym.make_vec(ROW_CROP_ID, num_envs=2, vectorization_mode="vector_entry_point",
                        field=TINY, autoreset_mode=AutoresetMode.DISABLED, max_error=50.0)
    u = venv.unwrapped
    venv.reset(seed=[11, 12])
    reference = np.random.default_rng(12)
    reference.standard_normal(3)  # the start
    field = u.route.field
    counts = reference.poisson(u.rowcrop._weed_mean, field.n_rows)  # the weeds
    reference.uniform(0.0, field.length, counts.sum())
    reference.uniform(-0.05, 0.05, counts.sum())
    reference.standard_normal(3)  # the stationary GNSS error
    assert u.rowcrop.nozzles.total[1] == counts.sum()
    for _ in range(used):
        venv.step(np.zeros((2, 2)))
        want = [*reference.standard_normal(4), reference.random(),
                *reference.standard_normal(3)]
        np.testing.assert_array_equal(u.rowcrop.noise[1], want)
    assert u.np_random[1].random() == reference.random()
    # the compiled draw itself, on a generator of its own
    import numba
    from numba.typed import List

    @numba.njit
    def one_step(rngs, row):
        draw_noise(rngs[0], row)

    rng, again = np.random.default_rng(used), np.random.default_rng(used)
    natives = List()
    natives.append(rng)
    row = np.empty(8)
    one_step(natives, row)
    np.testing.assert_array_equal(row, [*again.standard_normal(4), again.random(),
                                        *again.standard_normal(3)])
    assert rng.random() == again.random()
