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
