"""The -v1 ids (issue 17, section 1): an observation invariant to the world's orientation
and origin, the baselines on both frames, the finding that eq. 8 is not invariant on
-v0 (section 4), and the -v1 row crop refusing a field whose rows the wheels would drive
on (section 2)."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import rowbot_baselines
import rowbot_env
from rowbot_env import FIGURE_EIGHT_ID, FIGURE_EIGHT_V1_ID, ROW_CROP_ID, ROW_CROP_V1_ID

OBS_ATOL = 1e-5
"""[m, m/s, -] observations of the same episode on the turned and moved field agree to
this: the observation is float32 (an ulp of a value near 2 m is 2.4e-7), and the two
episodes' world coordinates (30 m from the origin, turned) round differently in float64
in the dynamics, which the closed loop carries on (measured below 1e-6 over the field);
1e-5 leaves a margin of ten while a frame error (a vector not rotated) is of the order
of the vector itself (0.1-1)."""
OFF_GNSS_POSITION = {"gnss_position_std": 0.0, "start_position_std": 0.0}
"""The two draws that are per world axis (a GNSS error in x and y, the start of h
around h_d(0) in x and y) do not turn with the field: off, so that the same seed gives
the same episode on both fields. Every other reality (tank, drift, slip, bumps, the
heading's GNSS error, the start heading) is drawn in the robot's or the field's frame."""
SHORT = {"n_rows": 2, "length": 3.0}
"""Two rows and one headland turn (about 27 s)."""


def make(env_id: str, **kwargs):
    with warnings.catch_warnings():  # -v0 is out of date (Gymnasium says so), on purpose
        warnings.simplefilter("ignore", DeprecationWarning)
        return gym.make(env_id, **kwargs)


def drive(env, controller, seed=0, steps=None):
    """One episode under ``controller``: the observations, the final info, the rewards."""
    obs, info = env.reset(seed=seed)
    observations, rewards, start = [obs], [], True
    while True:
        action, _ = controller.predict(obs, episode_start=start)
        start = False
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        rewards.append(reward)
        if terminated or truncated or (steps is not None and len(rewards) >= steps):
            return np.array(observations), info, np.array(rewards)


# ------------------------------------------------------------------ registration
def test_v1_ids_are_registered_beside_the_unchanged_v0_ids():
    for v0, v1 in ((FIGURE_EIGHT_ID, FIGURE_EIGHT_V1_ID), (ROW_CROP_ID, ROW_CROP_V1_ID)):
        old, new = make(v0).unwrapped, make(v1).unwrapped
        assert old.config["observation_frame"] == "world"
        assert new.config["observation_frame"] == "body"
        assert old.observation_space == new.observation_space  # same size, slices
        assert "position_error_world" in old.observation_layout.slices
        assert "position_error_body" in new.observation_layout.slices
        assert "heading_cos_sin" not in new.observation_layout.slices
        # the config is accepted back: the same environment
        assert make(v0, **{k: v for k, v in new.config.items() if k != "trajectory"}
                    ).unwrapped.observation_layout.frame == "body"
    assert make(ROW_CROP_ID).unwrapped.config["wheel_row_clearance"] is None
    assert make(ROW_CROP_V1_ID).unwrapped.config["wheel_row_clearance"] == 0.05


def test_observation_frame_is_checked():
    with pytest.raises(ValueError, match=r"observation_frame must be one of \['body', 'world'\]"):
        make(FIGURE_EIGHT_V1_ID, observation_frame="field")


@pytest.mark.parametrize("vector", [False, True], ids=["single", "vector"])
def test_v1_fields_are_the_v0_vectors_in_the_body_frame(vector):
    """The same state on both ids: every -v1 vector is the -v0 one turned by -psi, the
    relative heading is psi - psi_d, the rest is the same."""
    state = np.array([0.13, -0.21, 2.3, 0.2, -0.4])
    if vector:
        envs = [gym.make_vec(i, num_envs=2, vectorization_mode="vector_entry_point")
                for i in (FIGURE_EIGHT_ID, FIGURE_EIGHT_V1_ID)]
        old, new = (e.reset(options={"state": np.stack([state, state])})[0][1] for e in envs)
    else:
        old, new = (make(i).reset(options={"state": state})[0]
                    for i in (FIGURE_EIGHT_ID, FIGURE_EIGHT_V1_ID))
    lw = make(FIGURE_EIGHT_ID).unwrapped.observation_layout
    lb = make(FIGURE_EIGHT_V1_ID).unwrapped.observation_layout
    c, s = math.cos(state[2]), math.sin(state[2])
    turn = np.array([[c, s], [-s, c]])  # R(-psi): world to body
    for world, body in (("position_error_world", "position_error_body"),
                        ("reference_velocity_world", "reference_velocity_body"),
                        ("reference_acceleration_world", "reference_acceleration_body")):
        np.testing.assert_allclose(new[lb[body]], turn @ old[lw[world]], atol=1e-6)
    vx, vy = old[lw["reference_velocity_world"]]
    relative = state[2] - math.atan2(vy, vx)
    np.testing.assert_allclose(new[lb["heading_relative_cos_sin"]],
                               [math.cos(relative), math.sin(relative)], atol=1e-6)
    for name in ("velocity", "last_command", "preview_body"):
        np.testing.assert_array_equal(new[lb[name]], old[lw[name]])


# -------------------------------------------------------------------- invariance
@pytest.mark.parametrize("name", ["pure_pursuit", "kinematic"])
def test_same_episode_on_the_field_turned_and_moved_gives_the_same_observations(name):
    """Row crop -v1: the field at heading 0 from the origin, and turned to -2.04 rad and
    moved 30 m away; the same seed and a baseline reading the observation. The
    observations agree to :data:`OBS_ATOL` at every step, and so do the rewards, the
    weeds treated and the crop damage. On -v0 they do not (the frame is the world's)."""
    moved = {"heading": -2.04, "origin": (30.0, -12.0), **SHORT}
    runs = {}
    for env_id in (ROW_CROP_ID, ROW_CROP_V1_ID):
        for key, field in (("plain", SHORT), ("moved", moved)):
            env = make(env_id, field=field, **OFF_GNSS_POSITION)
            runs[env_id, key] = drive(env, rowbot_baselines.make(name, env))
    (a, info_a, r_a), (b, info_b, r_b) = runs[ROW_CROP_V1_ID, "plain"], runs[ROW_CROP_V1_ID, "moved"]
    assert info_a["is_success"] and len(a) == len(b) > 400
    np.testing.assert_allclose(b, a, rtol=0.0, atol=OBS_ATOL)
    np.testing.assert_allclose(r_b, r_a, rtol=0.0, atol=OBS_ATOL)
    for key in ("weeds_total", "weeds_treated", "crop_damage"):
        assert info_a[key] == info_b[key], key
    old_a, old_b = runs[ROW_CROP_ID, "plain"][0], runs[ROW_CROP_ID, "moved"][0]
    n = min(len(old_a), len(old_b))
    assert np.abs(old_a[:n] - old_b[:n]).max() > 0.1  # -v0: the world frame shows


def test_figure_eight_turned_and_moved_gives_the_same_observations():
    """The figure eight as waypoints (its own samples), then the same points turned by
    1 rad about the origin and moved: -v1 observations agree to :data:`OBS_ATOL`."""
    t = np.linspace(0.0, 2 * math.pi / 0.3, 200)
    xy = rowbot_env.FigureEight().sample(t)[:, 0, :]
    c, s = math.cos(1.0), math.sin(1.0)
    moved = xy @ np.array([[c, s], [-s, c]]) + np.array([25.0, -40.0])
    runs = []
    for points in (xy, moved):
        env = make(FIGURE_EIGHT_V1_ID, trajectory=rowbot_env.Waypoints(points, speed=0.3),
                   start_position_std=0.0)
        runs.append(drive(env, rowbot_baselines.make("dynamic", env), steps=400))
    np.testing.assert_allclose(runs[1][0], runs[0][0], rtol=0.0, atol=OBS_ATOL)


# ------------------------------------------------------- the baselines on both ids
EQUIVARIANT = ["pure_pursuit", "stanley", "lqr"]
"""Baselines whose commands do not depend on the frame the vectors are given in: they
drive the same episode on -v0 and -v1. Eq. 8 saturates each axis of its frame separately
(``kinematic`` and the controllers built on it: ``dynamic``, ``adaptive_dynamic``,
``mrac``), so on -v1 it is evaluated in the body frame and its episodes differ where the
saturation bites."""
SAME_EPISODE_M = 1e-6
"""[m] the true paths of one baseline on -v0 and -v1 agree to this: only the float32
rounding of the observation differs (the vectors rounded in another frame; measured a
few 1e-9 m over two laps)."""


@pytest.mark.parametrize("name", EQUIVARIANT)
def test_equivariant_baselines_drive_the_same_episode_on_v0_and_v1(name):
    paths = []
    for env_id in (FIGURE_EIGHT_ID, FIGURE_EIGHT_V1_ID):
        env = make(env_id)  # the paper's dynamics: each of them tracks both laps
        controller = rowbot_baselines.make(name, env)
        obs, info = env.reset(seed=3)
        path, start, done = [info["state"][:2]], True, False
        while not done:
            action, _ = controller.predict(obs, episode_start=start)
            start = False
            obs, _, terminated, truncated, info = env.step(action)
            path.append(info["state"][:2])
            done = terminated or truncated
        paths.append(np.array(path))
    assert len(paths[0]) == len(paths[1]) == env.unwrapped.task.episode_steps + 1
    np.testing.assert_allclose(paths[1], paths[0], rtol=0.0, atol=SAME_EPISODE_M)


def test_nmpc_recovers_the_world_pose_from_a_body_frame_observation():
    """The NMPC predicts the known world trajectory: on -v1 it gets psi from the
    observed body-frame reference velocity (or the preview where the route starts at
    rest) and drives the episode of -v0."""
    pytest.importorskip("casadi")
    paths = []
    for env_id in (ROW_CROP_ID, ROW_CROP_V1_ID):
        env = make(env_id, field={"n_rows": 1, "length": 1.0}, gnss_heading_std=0.0,
                   **OFF_GNSS_POSITION)  # psi measured = psi true
        controller = rowbot_baselines.make("nmpc", env, horizon=8)
        obs, info = env.reset(seed=1)
        psi = [info["state"][2]]
        estimate = []
        for step in range(60):
            fields = env.unwrapped.observation_layout.frame_fields(
                env.unwrapped.observation_layout.split(obs[None].astype(np.float64)))
            if env_id == ROW_CROP_V1_ID:
                estimate.append(controller.world_heading(fields, 0, step * env.unwrapped.dt))
            action, _ = controller.predict(obs, episode_start=step == 0)
            obs, _, terminated, truncated, info = env.step(action)
            psi.append(info["state"][2])
            if terminated or truncated:
                break
        paths.append(np.array(psi))
    np.testing.assert_allclose(np.array(estimate), paths[1][:len(estimate)], atol=1e-5)
    np.testing.assert_allclose(paths[1], paths[0], atol=1e-4)


# --------------------------------------------- section 4's finding, kept as written
def weeds_treated(env_id: str, heading: float) -> float:
    env = make(env_id, field={"heading": heading})
    _, info, _ = drive(env, rowbot_baselines.make("kinematic", env))
    return info["weeds_treated"] / info["weeds_total"]


def test_finding_eq8_saturates_world_axes_so_v0_depends_on_the_fields_heading():
    """Issue 17, section 4: eq. 8 saturates the world's x and y separately, so on -v0 the
    kinematic controller on the default field turned to -2.04 rad treats far fewer
    weeds than at 0 rad (measured: about 74 % against 100 %). It is the paper's
    controller, kept as written; on -v1 it is evaluated in the body frame and treats
    the same share at both headings."""
    level, turned = weeds_treated(ROW_CROP_ID, 0.0), weeds_treated(ROW_CROP_ID, -2.04)
    assert level >= 0.98
    assert turned <= level - 0.10, (level, turned)
    body_level, body_turned = (weeds_treated(ROW_CROP_V1_ID, h) for h in (0.0, -2.04))
    assert body_level >= 0.98
    assert abs(body_turned - body_level) <= 0.01, (body_level, body_turned)


# ------------------------------------------------- wheels on a neighbouring row
def test_wheels_on_the_neighbouring_rows_damage_the_crop_on_every_pass_on_v0():
    """The claim measured: a 1.0 m track on rows 0.5 m apart puts each wheel on the
    neighbouring row, one event per wheel and neighbour (2 (R - 1) on R rows), for the
    controllers that track well; with the default 0.75 m none."""
    for name in ("dynamic", "pure_pursuit"):
        counts = []
        for spacing in (0.5, 0.75):
            env = make(ROW_CROP_ID, field={"n_rows": 4, "length": 3.0, "spacing": spacing})
            _, info, _ = drive(env, rowbot_baselines.make(name, env))
            assert info["is_success"], (name, spacing)
            counts.append(info["crop_damage"])
        assert counts == [2 * (4 - 1), 0], (name, counts)


@pytest.mark.parametrize("kwargs, wheel", [
    ({"field": {"spacing": 0.5}}, "on row 1 while h follows row 0"),
    ({"track_width": 1.5}, "on row 1 while h follows row 0"),
    ({"track_width": 0.15}, "on the row it drives"),
])
def test_v1_refuses_a_field_whose_rows_the_wheels_drive_on(kwargs, wheel):
    with pytest.raises(ValueError) as err:
        make(ROW_CROP_V1_ID, **kwargs)
    message = str(err.value)
    assert wheel in message and "track_width=" in message and "row spacing" in message
    assert "Valid tracks avoid" in message
    make(ROW_CROP_ID, **kwargs)  # -v0 unchanged: accepted
    make(ROW_CROP_V1_ID, wheel_row_clearance=None, **kwargs)  # the -v0 rule, asked for


def test_v1_accepts_the_default_field_and_valid_tracks():
    for kwargs in ({}, {"track_width": 0.6}, {"field": {"spacing": 0.5}, "track_width": 0.6}):
        env = make(ROW_CROP_V1_ID, **kwargs)
        assert env.unwrapped.config["wheel_row_clearance"] == 0.05
