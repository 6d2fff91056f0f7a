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
