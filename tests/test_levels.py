"""Issue 17 part 2: levels where the dynamics and the adaptation matter on
``RowBot/RowCrop-v1``: a large payload change (``payload_change``, ``tank_kg``), a speed
profile along the rows up to the command limit (``row_speed_profile``), GNSS outages with
dead-reckoning drift (``gnss_outage_rate_hz``, ...) and the named levels combining them
(docs/levels.md)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rowbot_env
from rowbot_env import ROW_CROP_V1_ID
from rowbot_env.tasks.row_crop.realities import PHYSICAL_FULL_TANK, box_inertia

TINY = {"n_rows": 1, "length": 1.0}


def theta_eq2(mass):
    return np.array(rowbot_env.theta_from_physical(
        **{**PHYSICAL_FULL_TANK, "m": mass, "I_z": box_inertia(mass)}))


def run_zero(env, seed=1):
    _, info = env.reset(seed=seed)
    infos, done = [info], False
    while not done:
        *_, terminated, truncated, info = env.step(np.zeros(2))
        infos.append(info)
        done = terminated or truncated
    return infos


# ------------------------------------------------------------------ (1) payload
@pytest.mark.parametrize("change", ["empties", "fills"])
def test_a_payload_of_most_of_the_robot_moves_theta_through_eq2(change):
    full, tank = 150.0, 120.0  # 80 % of the loaded robot
    env = gym.make(ROW_CROP_V1_ID, field=TINY, mass_full_kg=full, tank_kg=tank,
                   payload_change=change, max_error=100.0)
    duration = env.unwrapped.route.duration_s
    paper = np.array(rowbot_env.THETA_PRESETS["paper"])
    for info in run_zero(env):
        f = min(info["time"] / duration, 1.0)
        mass = full - tank * (f if change == "empties" else 1.0 - f)
        assert info["mass_kg"] == pytest.approx(mass, abs=1e-9)
        np.testing.assert_allclose(info["plant"]["theta"],
                                   paper * theta_eq2(mass) / theta_eq2(full), rtol=1e-12)
    light = paper * theta_eq2(full - tank) / theta_eq2(full)
    assert light[2] == pytest.approx(0.2 * 0.2)  # theta3 proportional to the mass
    assert light[0] < 0.4  # theta1 at 36 % of the full robot's


def test_payload_change_default_is_the_emptying_tank_and_bad_values_are_refused():
    assert gym.make(ROW_CROP_V1_ID).unwrapped.config["payload_change"] == "empties"
    with pytest.raises(ValueError, match=r"payload_change must be one of \['empties', "
                                         r"'fills'\], got 'drain'"):
        gym.make(ROW_CROP_V1_ID, payload_change="drain")


# ------------------------------------------------------------ (2) speed profile
PROFILE = {"working_speed": 0.8, "row_speed_profile": (0.75, 1.25, 1.25, 0.75)}
"""0.6 m/s at each row end, 1.0 m/s (the command limit) over its middle third."""


def test_a_speed_profile_reaches_the_command_limit_along_each_row_within_the_limits():
    from rowbot_env.tasks.row_crop.field import CropField
    from rowbot_env.tasks.row_crop.route import RowRoute

    field = CropField.regular(n_rows=3, length=10.0)
    route = RowRoute(field, **PROFILE)
    t = np.linspace(0.0, route.duration_s, 40001)
    drive = route.drive(t)
    lim = route.limits
    assert drive["u"].max() == pytest.approx(lim.speed, abs=1e-6)  # the command limit
    assert np.abs(drive["u_dot"]).max() <= lim.margin * lim.accel + 1e-9
    assert np.abs(drive["omega"]).max() <= lim.margin * lim.yaw_rate + 1e-9
    x, y, *_ = route.evaluate(t)
    inside = route.row_of(t) >= 0
    # on each row's centre line, at 0.6 m/s at the row ends and 1.0 m/s in the middle
    np.testing.assert_allclose(route.lateral_error(t, np.stack([x, y], -1))[inside], 0.0,
                               atol=1e-9)
    times = route.row_times
    for r, (t0, t1) in enumerate(times):
        s = route.progress(np.array([t0 + 1e-9, (t0 + t1) / 2, t1 - 1e-9]))[1]
        np.testing.assert_allclose(s, [0.6, 1.0, 0.6], atol=1e-6, err_msg=f"row {r}")
    plain = RowRoute(field, working_speed=0.6)  # the profile's row ends throughout
    assert route.duration_s < plain.duration_s - 5.0  # the middle thirds at 1.0 m/s


@pytest.mark.parametrize("profile, match", [
    ((0.75, 1.3), r"reaches 1.04 m/s, above the command limit 1 m/s: factors must be in "
                  r"\(0, 1.25\]"),
    ((1.0,), r"needs at least 2 factors"),
    ("fast", r"row_speed_profile must be None or a sequence"),
    ((1.0, -0.5), r"row_speed_profile must be a finite number > 0"),
    ((0.1, 1.25, 0.1, 1.25, 0.1, 1.25, 0.1),
     r"from point 0 to 1 the speed goes from 0.08 to 1 m/s over 1.667 m of row, a peak "
     r"acceleration of 0.4682 m/s\^2 above margin \* accel = 0.24"),
])
def test_bad_speed_profiles_are_refused_with_the_valid_range(profile, match):
    with pytest.raises(ValueError, match=match):
        gym.make(ROW_CROP_V1_ID, working_speed=0.8, row_speed_profile=profile)


def test_the_env_drives_the_profile_and_keeps_the_default_route():
    env = gym.make(ROW_CROP_V1_ID, field={"n_rows": 2, "length": 9.0}, **PROFILE)
    assert max(env.unwrapped.route.drive(np.linspace(0, 40, 4001))["u"]) == pytest.approx(1.0)
    assert env.unwrapped.config["row_speed_profile"] == PROFILE["row_speed_profile"]
    default = gym.make(ROW_CROP_V1_ID).unwrapped.route
    assert default.row_speeds == (0.5, 0.5)


# ---------------------------------------------------------------- (3) GNSS outages
PUBLISHED_DRIFT_CM = ((1.0, 5.0, 1.0, 5.0), (6.0, 10.0, 5.0, 9.0), (11.0, 20.0, 10.0, 15.0))
"""Published horizontal drift in an RTK correction outage: (from, to [min], from, to
[cm])."""


def simulated_drift(robots: int, minutes: float, seed: int = 0) -> np.ndarray:
    """Horizontal drift [m] of ``robots`` independent outages every minute up to
    ``minutes``, from the kernels' own :func:`outage_step` at the env's dt (compiled in
    a loop here: 20 min of 400 robots is ten million periods)."""
    import numba

    from rowbot_env.tasks.row_crop.realities import OUTAGE_DRIFT_STD, OUTAGE_DRIFT_TIME_S
    from rowbot_env.tasks.row_crop.row_crop_kernels import OUTAGE_WIDTH, outage_step

    dt = 0.05
    decay = np.exp(-dt / OUTAGE_DRIFT_TIME_S)
    params = np.array([1.0, 1.0, 1e9, decay, np.sqrt(1 - decay**2), OUTAGE_DRIFT_STD, dt])
    per_minute = round(60.0 / dt)

    @numba.njit
    def run(rng, out):  # pragma: no cover (compiled)
        row = np.zeros(OUTAGE_WIDTH)
        for r in range(out.shape[0]):
            row[:] = 0.0
            outage_step(rng, row, params)  # the outage starts (probability 1)
            for m in range(out.shape[1]):
                for _ in range(per_minute):
                    outage_step(rng, row, params)
                out[r, m] = np.hypot(row[1], row[2])

    out = np.empty((robots, int(minutes)))
    run(np.random.default_rng(seed), out)
    return out


def test_outage_drift_matches_the_published_figures_for_a_correction_outage():
    from rowbot_env.tasks.row_crop.realities import outage_drift_median

    drift = simulated_drift(400, 20)
    median = np.median(drift, axis=0)  # [m] after 1, 2, ..., 20 min
    minutes = np.arange(1, 21)
    # the simulation is the model: within the median's sampling error (400 draws: ~5 %)
    np.testing.assert_allclose(median, outage_drift_median(60.0 * minutes), rtol=0.12)
    for lo_min, hi_min, lo_cm, hi_cm in PUBLISHED_DRIFT_CM:
        middle = np.median(drift[:, int(lo_min) - 1:int(hi_min)], axis=0)
        centre = 100 * middle[len(middle) // 2]
        assert lo_cm <= centre <= hi_cm, (lo_min, hi_min, centre)
        # the whole interval within its band widened by 1 cm (the bands are coarse:
        # 9 cm at 10 min and 10 cm at 11 min cannot both be met by a smooth drift)
        assert np.all(100 * middle >= lo_cm - 1.0) and np.all(100 * middle <= hi_cm + 1.0), \
            (lo_min, hi_min, 100 * middle)
    assert np.all(np.diff(median) > 0)  # it grows the whole time


def test_an_outage_shifts_the_measured_pose_by_its_drift_and_is_seeded():
    clean = {"tank_kg": 0.0, "drift_u_std": 0.0, "drift_omega_std": 0.0, "slip_std": 0.0,
             "bump_rate_hz": 0.0, "gnss_position_std": 0.0, "gnss_heading_std": 0.0,
             "start_position_std": 0.0, "start_heading_std": 0.0,
             "field": {"n_rows": 1, "length": 6.0}}
    outage = {"gnss_outage_rate_hz": 1.0, "gnss_outage_s": 4.0,
              "gnss_outage_drift_std": 0.02, "gnss_outage_drift_time_s": 10.0}
    runs = []
    for kwargs in ({}, outage, outage):
        env = gym.make(ROW_CROP_V1_ID, **clean, **kwargs)
        obs, info = env.reset(seed=5)
        rows, state = [], env.unwrapped.rowcrop.outage
        for _ in range(150):  # in row 0, driven along +x (the field's normal is +y)
            obs, _, terminated, _, info = env.step(np.array([0.5, 0.0]))
            rows.append((obs[-2], info["lateral_error"], info["row"], state[0].copy()))
            assert not terminated
        runs.append(rows)
    plain, first, second = runs
    shifts = []
    for (o0, t0, _, s0), (o1, t1, row, s1), (o2, _, _, s2) in zip(plain, first, second):
        assert o0 == pytest.approx(t0, abs=1e-6) and not s0.any()  # no outage, no noise
        assert t1 == pytest.approx(t0, abs=1e-12)  # the true drive is the same
        np.testing.assert_array_equal(s1, s2)  # seeded
        if row == 0:
            assert o1 - t1 == pytest.approx(s1[2], abs=1e-6)  # drift across the row
            shifts.append(abs(s1[2]))
    assert max(shifts) > 0.005  # an outage happened and drifted (0.02 m/s, seconds)
    lengths = np.array([r[3][0] for r in first])
    assert lengths.max() == pytest.approx(4.0, abs=0.06) and (lengths == 0).any()  # ended


@pytest.mark.parametrize("kwargs, match", [
    ({"gnss_outage_rate_hz": 2.0}, r"gnss_outage_rate_hz must be from 0 to 1, got 2.0"),
    ({"gnss_outage_rate_hz": -0.1}, r"gnss_outage_rate_hz must be a finite number >= 0"),
    ({"gnss_outage_s": 0.0}, r"gnss_outage_s must be a finite number > 0"),
    ({"gnss_outage_s": 1e6}, r"gnss_outage_s must be from 0.05 to 7200"),
    ({"gnss_outage_drift_std": 1.0}, r"gnss_outage_drift_std must be from 0 to 0.1"),
    ({"gnss_outage_drift_time_s": 0.5},
     r"gnss_outage_drift_time_s must be from 1 to 100000, got 0.5"),
])
def test_bad_outage_keywords_are_refused_with_the_valid_range(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make(ROW_CROP_V1_ID, **kwargs)


# ---------------------------------------------------------------- (4) named levels
@pytest.mark.parametrize("level", sorted(rowbot_env.registration.LEVELS))
def test_each_level_is_registered_checked_and_picklable(level):
    import pickle

    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(level)
    config = env.unwrapped.config
    for key, value in rowbot_env.registration.LEVELS[level].items():
        assert config[key] == value, key
    assert config["observation_frame"] == "body" and config["wheel_row_clearance"] == 0.05
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    obs, _ = env.reset(seed=3)
    copy = pickle.loads(pickle.dumps(env))
    step = np.array([0.4, 0.1])
    np.testing.assert_array_equal(env.step(step)[0], copy.step(step)[0])


def test_the_filling_level_starts_as_the_paper_robot_and_ends_three_times_as_heavy():
    from rowbot_env.registration import FILL_THETA
    from rowbot_env.tasks.row_crop.realities import theta_at_mass

    paper = np.array(rowbot_env.THETA_PRESETS["paper"])
    np.testing.assert_allclose(FILL_THETA, paper * theta_at_mass(450.0) / theta_at_mass(150.0),
                               atol=1e-6)
    env = gym.make("RowBot/RowCropFill-v1")
    _, info = env.reset(seed=0)
    assert info["mass_kg"] == 150.0
    np.testing.assert_allclose(info["plant"]["theta"], paper, atol=1e-6)


# ------------------------------------------------- (5) finding 9 on the level, smoke
def test_finding_9_smoke_the_realities_drown_what_adaptation_wins_on_the_rows():
    """docs/levels.md's claim on the smoke setting (``rowbot_scripts.level_study
    --smoke``, with and without ``--clean``): on the filling level with the field's
    realities the adaptive controller's row-entry and lateral errors differ from the
    fixed-θ̂ controller's by far less than the seed-to-seed spread (not measurably
    better); with the other realities off it is measurably better, but both errors are
    micrometres."""
    from rowbot_scripts.level_study import SMOKE, main, study

    seeds = tuple(range(SMOKE["seeds"]))
    real = study("RowBot/RowCropFill-v1", seeds, SMOKE["overrides"])
    clean = study("RowBot/RowCropFill-v1", seeds, SMOKE["overrides"], clean=True)
    for result in (real, clean):
        assert all(e["finished"] for e in result["episodes"])
        assert len(result["episodes"]) == 2 * len(seeds)
    rows = {c["metric"]: c for c in real["comparisons"]}
    for metric in ("entry_rms", "lateral_rms"):
        c = rows[metric]
        assert not c["better"], c
        assert abs(c["difference_mean"]) < 0.05 * c["fixed_std"], c
        assert c["fixed_mean"] > 1e-3  # millimetres: the drift, slip and GNSS errors
    rows = {c["metric"]: c for c in clean["comparisons"]}
    for metric in ("entry_rms", "lateral_rms"):
        c = rows[metric]
        assert c["better"], c
        assert c["adaptive_mean"] < 0.6 * c["fixed_mean"] < 1e-4, c  # micrometres
    with pytest.raises(SystemExit):
        main(["--seeds", "1"])
    with pytest.raises(SystemExit):
        main(["--level", "RowBot/FigureEight-v1"])
