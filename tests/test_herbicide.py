"""Drop-on-demand spraying (issue 17): the detector ahead of the array, the nozzles'
windows, hits, herbicide used and the broadcast reference, on scripted drives and in
the row-crop environment; the row-entry error and the herbicide metrics."""

import itertools
import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rowbot_baselines

from rowbot_env import ROW_CROP_ID, ROW_CROP_V1_ID
from rowbot_env import metrics as M
from rowbot_env.tasks.row_crop.field import CropField
from rowbot_env.tasks.row_crop.spray import DropOnDemand, NozzleArray, Weeds

FIELD = CropField()  # 4 rows of 10 m, 0.75 m apart
W = 0.15  # array width [m]
DT = 0.05  # [s]
SPEED = 0.5  # [m/s]
NOZZLE = W / 6  # the default nozzle count: 2.5 cm nozzles
CENTRES = -W / 2 + NOZZLE * (np.arange(6) + 0.5)  # lateral centre of each nozzle [m]
TINY = {"n_rows": 1, "length": 1.0}


def weeds(k=18, row=1):
    """``k`` weeds 0.4 m apart from 1 m along ``row``, each at a nozzle's centre."""
    along = 1.0 + 0.4 * np.arange(k)
    lateral = np.resize(CENTRES, k)
    return Weeds.at(FIELD, [row] * k, along, lateral)


def drive(spraying, row=1, offset=lambda along: 0.0):
    """Drive h along ``row`` at ``SPEED`` from 0.5 m before it to 1 m past its end, at
    the lateral ``offset(along)`` [m] from its line, heading along the row."""
    step = SPEED * DT
    along = np.arange(-0.5, FIELD.length + 1.0, step)
    lateral = np.array([FIELD.offsets[row] + offset(a) for a in along])
    pts = FIELD.to_world(np.stack([along, lateral], -1))
    psi = np.array([FIELD.heading])
    for p0, p1 in itertools.pairwise(pts):
        spraying.update(p0[None], psi, p1[None], psi, [SPEED])
    return {k: float(v[0]) for k, v in spraying.counts().items()}


def make(w=None, **kwargs):
    nozzles = NozzleArray(weeds() if w is None else w, W, FIELD)
    return nozzles, DropOnDemand(nozzles, DT, **kwargs)


def test_a_straight_run_with_perfect_tracking_hits_every_detected_weed():
    _, spraying = make()
    c = drive(spraying)
    assert c["weeds_detected"] == c["weeds_hit"] == 18
    # every window is 2 margins long at the speed at detection, none overlaps another
    assert c["sprayed_area"] == pytest.approx(18 * NOZZLE * 2 * 0.025, rel=1e-9)
    assert c["broadcast_area"] == pytest.approx(W * FIELD.length, rel=1e-2)
    assert c["saving"] == pytest.approx(1 - c["sprayed_area"] / c["broadcast_area"])
    assert spraying.hit[0, :18].all() and spraying.seen[0, :18].all()


def test_overlapping_windows_of_one_nozzle_spray_their_union_once():
    # two weeds 1 cm apart on one nozzle: the windows (5 cm each) overlap by 4 cm
    w = Weeds.at(FIELD, [1, 1], [2.0, 2.01], [CENTRES[2], CENTRES[2]])
    _, spraying = make(w)
    c = drive(spraying)
    assert c["weeds_hit"] == 2
    assert c["sprayed_area"] == pytest.approx(NOZZLE * (2 * 0.025 + 0.01), rel=1e-9)


def test_a_detection_rate_of_0_uses_no_herbicide_and_hits_nothing():
    _, spraying = make(detection_rate=0.0)
    c = drive(spraying)
    assert c["weeds_detected"] == c["weeds_hit"] == c["sprayed_area"] == 0.0
    assert c["broadcast_area"] > 1.0 and c["saving"] == 1.0


def test_a_detection_rate_between_draws_from_the_given_generators():
    with pytest.raises(ValueError, match="rngs"):
        make(detection_rate=0.5)[1].reset()
    counts = []
    for seed in (0, 0, 1):
        _, spraying = make(w=weeds(k=24), detection_rate=0.5)
        spraying.reset([np.random.default_rng(seed)])
        counts.append(drive(spraying))
    assert counts[0] == counts[1] and counts[0] != counts[2]  # deterministic per seed
    assert 4 <= counts[0]["weeds_detected"] <= 20
    assert counts[0]["weeds_hit"] == counts[0]["weeds_detected"]


@pytest.mark.parametrize("shift,hit", [(0.4 * NOZZLE, True), (1.2 * NOZZLE, False)])
def test_a_lateral_offset_larger_than_the_nozzle_footprint_misses(shift, hit):
    """Each weed (0.8 m apart) sits at its nozzle's centre; from 0.25 m before each weed
    to 0.1 m past it, after it was seen 0.5 m ahead, h is ``shift`` to the left: within
    half a nozzle the same nozzle is over the weed, beyond a nozzle's width the
    neighbouring (closed) one is, or none."""
    w = Weeds.at(FIELD, [1] * 10, 1.0 + 0.8 * np.arange(10), np.resize(CENTRES, 10))
    _, spraying = make(w)
    c = drive(spraying, offset=lambda a: shift if (a - 0.75) % 0.8 < 0.35 else 0.0)
    assert c["weeds_detected"] == 10
    assert c["weeds_hit"] == (10 if hit else 0)
    assert spraying.seen[0, :10].all()


@pytest.mark.parametrize("compensated", [True, False])
def test_latency_without_compensation_shifts_the_window(compensated):
    """0.1 s at 0.5 m/s is 5 cm: without compensation every window opens 5 cm late,
    past the weed (a 2.5 cm margin) and hits again once the margin covers the shift."""
    _, spraying = make(latency_s=0.1, latency_compensation=compensated)
    c = drive(spraying)
    assert c["weeds_detected"] == 18
    assert c["weeds_hit"] == (18 if compensated else 0)
    assert c["sprayed_area"] == pytest.approx(18 * NOZZLE * 0.05, rel=1e-9)  # same windows
    _, wide = make(latency_s=0.1, latency_compensation=compensated, margin=0.06)
    assert drive(wide)["weeds_hit"] == 18


def test_a_late_report_opens_the_nozzle_only_once_reported():
    """A latency longer than the time from the detector to the array (0.5 m at 0.5 m/s
    is 1 s): the report comes after the weed passed, nothing is hit or sprayed."""
    _, spraying = make(latency_s=1.2)
    c = drive(spraying)
    assert c["weeds_detected"] == 18 and c["weeds_hit"] == 0 and c["sprayed_area"] == 0.0


def test_bad_arguments_are_refused_by_name():
    nozzles = NozzleArray(weeds(), W, FIELD)
    for kwargs, name in [({"nozzle_count": 0}, "nozzle_count"),
                         ({"nozzle_count": 2.5}, "nozzle_count"),
                         ({"detection_rate": 1.5}, "detection_rate"),
                         ({"latency_s": -0.1}, "latency_s"),
                         ({"latency_compensation": "yes"}, "latency_compensation"),
                         ({"margin": 0.0}, "margin"), ({"look_ahead": 0.0}, "look_ahead")]:
        with pytest.raises(ValueError, match=name):
            DropOnDemand(nozzles, DT, **kwargs)
    with pytest.raises(TypeError, match="field"):
        DropOnDemand(NozzleArray(weeds(), W), DT)


@pytest.mark.parametrize("kwargs,name", [
    ({"nozzle_count": 0}, "nozzle_count"), ({"detection_rate": -0.1}, "detection_rate"),
    ({"detection_rate": 2.0}, "detection_rate"), ({"spray_margin": 0.0}, "spray_margin"),
    ({"detector_latency_s": 9.0}, "detector_latency_s"),
    ({"latency_compensation": 1}, "latency_compensation"),
    ({"detector_look_ahead": -1.0}, "detector_look_ahead")])
def test_the_environment_refuses_bad_spraying_keywords(kwargs, name):
    with pytest.raises(ValueError, match=name):
        gym.make(ROW_CROP_V1_ID, field=TINY, **kwargs)


def run(env_id=ROW_CROP_V1_ID, seed=3, steps=400, **kwargs):
    """The kinematic controller's first ``steps`` steps: ``(unwrapped env, [(obs,
    reward, info)])``."""
    env = gym.make(env_id, **kwargs)
    controller = rowbot_baselines.make("kinematic", env)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info)]
    for _ in range(steps):
        action, _ = controller.predict(obs[None], deterministic=True)
        obs, reward, terminated, truncated, info = env.step(action[0])
        out.append((obs, reward, info))
        if terminated or truncated:
            break
    return env.unwrapped, out


@pytest.mark.parametrize("env_id", [ROW_CROP_ID, ROW_CROP_V1_ID])
def test_the_detector_changes_no_reward_observation_or_state(env_id):
    """Detection off (rate 0) and perfect (rate 1, the default) draw nothing: the same
    episode, only the spraying's info differs."""
    _, on = run(env_id)
    _, off = run(env_id, detection_rate=0.0)
    assert len(on) == len(off)
    for (o1, r1, i1), (o0, r0, i0) in zip(on, off):
        np.testing.assert_array_equal(o1, o0)
        assert r1 == r0
        np.testing.assert_array_equal(i1["state"], i0["state"])
        assert i1["weeds_treated"] == i0["weeds_treated"]
        assert i0["sprayed_area"] == i0["weeds_detected"] == i0["weeds_hit"] == 0.0
    last = on[-1][2]
    assert last["weeds_detected"] > 0 and 0 < last["weeds_hit"] <= last["weeds_treated"]
    assert all(i["weeds_hit"] <= i["weeds_treated"] <= i["weeds_passed"] for _, _, i in on)
    assert 0 < last["sprayed_area"] < last["broadcast_area"] == off[-1][2]["broadcast_area"]


def test_a_partial_detection_rate_keeps_the_weeds_and_is_deterministic():
    env, a = run(detection_rate=0.6)
    xy = env.rowcrop.nozzles.xy.copy()
    env1, b = run(detection_rate=0.6)
    env2, _ = run()
    np.testing.assert_array_equal(xy, env2.rowcrop.nozzles.xy)  # drawn before the detector
    for (o1, r1, i1), (o2, r2, i2) in zip(a, b):
        np.testing.assert_array_equal(o1, o2)
        assert r1 == r2
        assert {k: i1[k] for k in ("weeds_detected", "weeds_hit", "sprayed_area")} == \
            {k: i2[k] for k in ("weeds_detected", "weeds_hit", "sprayed_area")}
    spraying = env1.rowcrop.spraying
    total = int(env1.rowcrop.nozzles.total[0])
    assert 0.4 < spraying.detectable[0, :total].mean() < 0.8
    assert not spraying.detectable[0, total:].any()
    assert a[-1][2]["weeds_detected"] <= spraying.detectable[0, :total].sum()


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP],
                         ids=lambda m: m.value)
def test_vector_env_equals_single_envs_with_detection_draws(mode):
    n, keys = 3, ("weeds_detected", "weeds_hit", "sprayed_area", "broadcast_area")
    kwargs = {"field": TINY, "detection_rate": 0.7, "max_error": 0.3}
    ours = gym.make_vec(ROW_CROP_V1_ID, num_envs=n, vectorization_mode="vector_entry_point",
                        autoreset_mode=mode, **kwargs)
    theirs = gym.make_vec(ROW_CROP_V1_ID, num_envs=n, vectorization_mode="sync",
                          vector_kwargs={"autoreset_mode": mode}, **kwargs)
    obs, info = ours.reset(seed=11)
    obs2, info2 = theirs.reset(seed=11)
    np.testing.assert_array_equal(obs, obs2)
    rng = np.random.default_rng(0)
    hits = 0.0
    for _ in range(500):
        action = np.array([0.5, 0.0]) + rng.normal(0.0, [0.05, 0.3], (n, 2))
        (obs, reward, term, trunc, info) = ours.step(action)
        (obs2, reward2, term2, trunc2, info2) = theirs.step(action)
        np.testing.assert_array_equal(obs, obs2)
        np.testing.assert_array_equal(reward, reward2)
        for key in keys:
            np.testing.assert_array_equal(info[key], info2[key])
        hits += float(np.sum(info["weeds_hit"]))
    assert hits > 0


# ------------------------------------------------------------------------ metrics
def test_row_entry_error_averages_the_first_metre_after_each_turn():
    # 0.25 m per sample: row 0 (the start, not a turn), headland, row 1 entered (6
    # samples, 1.25 m), headland, row 2 entered
    row = np.array([0, 0, 0, -1, -1, 1, 1, 1, 1, 1, 1, -1, 2, 2])
    lateral = np.array([0.9, 0.9, 0.9, 0.0, 0.0, 0.04, 0.03, 0.02, 0.01, 0.01, 0.5, 0.0,
                        0.02, -0.06])
    position = np.stack([0.25 * np.arange(row.size), np.zeros(row.size)], -1)
    # row 1: the samples within 1 m of its entry sample (5), row 2: both
    expected = np.mean([0.04, 0.03, 0.02, 0.01, 0.01, 0.02, 0.06])
    assert M.row_entry_error(row, lateral, position) == pytest.approx(expected)
    assert math.isnan(M.row_entry_error(row[:5], lateral[:5], position[:5]))
    with pytest.raises(ValueError, match="position"):
        M.row_entry_error(row, lateral, position[:3])
    with pytest.raises(ValueError, match="distance"):
        M.row_entry_error(row, lateral, position, distance=0.0)


def test_spray_metrics_of_the_summary():
    row, lat = np.array([0, 0, -1, 1]), np.array([0.01, 0.02, 0.0, 0.03])
    position = np.stack([np.arange(4.0), np.zeros(4)], -1)
    out = M.rowcrop_summary(row, lat, 40, 30, 36, 0, 10.0, True, 2, position=position,
                            weeds_hit=27, sprayed_area=0.3, broadcast_area=6.0)
    assert out["hit_rate"] == pytest.approx(27 / 36)
    assert out["herbicide_used"] == 0.3 and out["herbicide_saving"] == pytest.approx(0.95)
    assert out["row_entry_error"] == pytest.approx(0.03)
    bare = M.rowcrop_summary(row, lat, 40, 30, 36, 0, 10.0, True, 2)
    assert all(math.isnan(bare[k]) for k in ("hit_rate", "herbicide_used",
                                             "herbicide_saving", "row_entry_error"))
    with pytest.raises(ValueError, match="weeds_hit"):
        M.rowcrop_summary(row, lat, 40, 30, 36, 0, 10.0, True, 2, weeds_hit=37)
    with pytest.raises(ValueError, match="sprayed_area"):
        M.rowcrop_summary(row, lat, 40, 30, 36, 0, 10.0, True, 2, sprayed_area=-1.0)


def test_the_study_table_has_the_herbicide_columns():
    from rowbot_scripts import compare

    names = [c[0] for c in compare.ROWCROP_COLUMNS]
    for metric in ("hit_rate", "herbicide_used", "herbicide_saving", "row_entry_error",
                   "lateral_p95"):
        assert metric in names and metric in M.ROWCROP_METRIC_INFO


def test_an_evaluated_run_reports_the_herbicide_metrics():
    from rowbot_agents.evaluation import run_episode

    record = run_episode(lambda env: rowbot_baselines.make("kinematic", env), "row_crop_v1", seed=1,
                         env_kwargs={"field": {"n_rows": 2, "length": 3.0}})
    m = record.metrics
    assert 0.0 < m["hit_rate"] <= 1.0 and 0.0 < m["herbicide_saving"] < 1.0
    assert m["herbicide_used"] > 0.0 and 0.0 <= m["row_entry_error"] < 0.1
