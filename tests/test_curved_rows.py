"""Curved rows (issue 17): a field whose row 0 is a smooth curve and every row its
parallel curve; the route along them, the compiled step on them, a baseline on them."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import rowbot_baselines
import rowbot_env  # noqa: F401  (registers the ids)
from rowbot_env.tasks.row_crop import row_crop_kernels as kernels
from rowbot_env.tasks.row_crop.field import CropField
from rowbot_env.tasks.row_crop.route import RowRoute
from rowbot_env.tasks.row_crop.spray import field_geometry, row_edges

CURVED_ID = "RowBot/RowCropCurved-v1"
SINE = CropField.sinusoidal(0.3, 10.0)


def fields():
    """A sine of the level, a drawn curve turned and moved, and a user's polylines."""
    drawn = CropField.generate_curved(np.random.default_rng(3), n_rows=5)
    turned = CropField(drawn.offsets, drawn.length, drawn.headland, (3.0, -2.0), 2.0,
                       drawn.curve)
    lines = CropField.from_lines(SINE.row_polylines(0.25).tolist())
    return [SINE, turned, lines]


@pytest.mark.parametrize("field", fields(), ids=["sine", "drawn", "polylines"])
def test_the_reference_stays_on_the_row_curves_at_the_working_speed(field):
    route = RowRoute(field)
    t = np.linspace(0.0, route.duration_s, 30001)
    x, y, vx, vy, ax, ay = route.evaluate(t)
    rows = route.row_of(t) >= 0
    assert rows.mean() > 0.5
    error = route.lateral_error(t, np.stack([x, y], -1))
    assert np.nanmax(np.abs(error)) < 1e-6  # on the centre line: well within a mm
    np.testing.assert_allclose(np.hypot(vx, vy)[rows], route.working_speed, rtol=1e-9)
    # the velocity and acceleration are the derivatives of the position (exact formulas
    # against central differences; a curved row's acceleration is kappa v^2 across it)
    dt = t[1] - t[0]
    for value, derivative, tol in ((x, vx, 1e-5), (y, vy, 1e-5), (vx, ax, 2e-3),
                                   (vy, ay, 2e-3)):
        assert np.max(np.abs(np.gradient(value, dt) - derivative)[2:-2]) < tol
    lateral = np.abs(vx * ay - vy * ax)[rows] / route.working_speed ** 3
    assert lateral.max() > 0.05  # the rows really are curved
    # the single environment's reference (evaluate_scalar) is the vector one's, bit for bit
    some = t[::997]
    np.testing.assert_array_equal(np.array([route.evaluate_scalar(v) for v in some]).T,
                                  np.array(route.evaluate(some)))


def test_the_lateral_error_is_the_normal_distance_from_the_row_curve():
    field = SINE
    curve = field.row_polylines(0.001)  # dense polylines of the rows
    rng = np.random.default_rng(0)
    row = rng.integers(0, field.n_rows, 200)
    along = rng.uniform(0.5, field.length - 0.5, 200)
    off = rng.uniform(-0.3, 0.3, 200)
    xy = field.to_world(np.stack([along, np.asarray(field.offsets)[row] + off], -1))
    for k in range(200):  # distance to the row's polyline segments
        a, b = curve[row[k], :-1], curve[row[k], 1:]
        w = np.clip(np.sum((xy[k] - a) * (b - a), -1) / np.sum((b - a) ** 2, -1), 0, 1)
        gap = np.min(np.hypot(*(a + w[:, None] * (b - a) - xy[k]).T))
        assert gap == pytest.approx(abs(off[k]), abs=1e-7)
    np.testing.assert_allclose(field.lateral_offset(row, xy), off, atol=1e-12)
    np.testing.assert_allclose(field.to_field(xy)[:, 0], along, atol=1e-12)
    # the compiled projection gives the same frame
    geo = field_geometry(field)
    compiled = np.array([kernels.to_field(px, py, geo) for px, py in xy])
    np.testing.assert_allclose(compiled, field.to_field(xy), atol=1e-12)
    back = np.array([kernels.to_world(a, lat, geo) for a, lat in compiled])
    np.testing.assert_allclose(back, xy, atol=1e-12)
    # left of the driving direction is positive: row 1 is driven back (end to start)
    route = RowRoute(field)
    t_mid = route.row_times[1].mean()
    h = np.array(route.evaluate(np.array(t_mid))[:2])
    _, _, vx, vy, _, _ = route.evaluate(np.array(t_mid))
    left = np.array([-vy, vx]) / math.hypot(vx, vy)
    assert route.lateral_error(np.array(t_mid), h + 0.1 * left) == pytest.approx(0.1, abs=1e-6)


def drive(env, seed=0):
    """One episode under adaptive_dynamic; the true poses of h (x, y, psi) and infos."""
    controller = rowbot_baselines.make("adaptive_dynamic", env)
    obs, info = env.reset(seed=seed)
    poses, infos, k = [np.asarray(info["state"][:3])], [info], 0
    while True:
        action, _ = controller.predict(obs, episode_start=np.array([k == 0]))
        obs, _, terminated, truncated, info = env.step(action)
        poses.append(np.asarray(info["state"][:3]))
        infos.append(info)
        k += 1
        if terminated or truncated:
            return np.array(poses), infos


def test_adaptive_dynamic_treats_the_weeds_of_curved_rows_and_keeps_off_the_crop():
    env = gym.make(CURVED_ID)
    field = env.unwrapped.route.field
    assert field.curved and env.unwrapped.config["field"] == {"amplitude": 0.3,
                                                              "wavelength": 10.0}
    poses, infos = drive(env)
    last = infos[-1]
    assert last["is_success"] and last["crop_damage"] == 0
    assert last["weeds_passed"] == last["weeds_total"] > 100
    assert last["weeds_treated"] >= 0.95 * last["weeds_total"]
    # the info's lateral error is the true h's normal distance from its row's curve
    for pose, info in zip(poses[1:], infos[1:]):
        if info["row"] >= 0:
            row = int(info["row"])
            sign = 1.0 if row % 2 == 0 else -1.0
            want = sign * float(field.lateral_offset(np.array(row), pose[:2]))
            assert info["lateral_error"] == pytest.approx(want, abs=1e-9)
    errors = [abs(i["lateral_error"]) for i in infos if i["row"] >= 0]
    assert max(errors) < 0.05  # the controller follows the curves


def test_the_sweeps_window_on_curved_rows_misses_no_weed():
    """The nozzles' passed and treated weeds of a curved episode equal those found by
    testing every weed of the sprayed row at every step (no along-row window)."""
    env = gym.make(CURVED_ID)
    poses, _ = drive(env, seed=1)
    field = env.unwrapped.route.field
    nozzles = env.unwrapped.rowcrop.nozzles
    total = int(nozzles.valid[0].sum())
    xy, row = nozzles.xy[0, :total], nozzles.row[0, :total]
    geo, edges = field_geometry(field), row_edges(field)
    half = env.unwrapped.config["nozzle_width"] / 2.0
    passed = np.zeros(total, dtype=bool)
    treated = np.zeros(total, dtype=bool)
    for (x0, y0, p0), (x1, y1, p1) in zip(poses[:-1], poses[1:]):
        r = kernels.spray_row_of(x0, y0, x1, y1, geo, field.length, edges)
        if r < 0:
            continue
        c0, s0, c1, s1 = math.cos(p0), math.sin(p0), math.cos(p1), math.sin(p1)
        for j in np.flatnonzero(row == r):
            crossed, _, lateral = kernels.line_crossing(xy[j, 0], xy[j, 1], x0, y0, c0, s0,
                                                        x1, y1, c1, s1)
            if crossed:
                passed[j] = True
                treated[j] |= abs(lateral) <= half
    np.testing.assert_array_equal(nozzles.passed[0, :total], passed)
    np.testing.assert_array_equal(nozzles.treated[0, :total], treated)
    assert passed.all()


def test_vector_env_equals_single_envs_bit_for_bit_on_a_curved_field():
    """Two single envs driven by their own adaptive_dynamic controllers, their actions
    given to a vector env of two: the same numbers, every step to the route's end."""
    n, seed = 2, 4
    venv = gym.make_vec(CURVED_ID, num_envs=n, vectorization_mode="vector_entry_point")
    envs = [gym.make(CURVED_ID) for _ in range(n)]
    controllers = [rowbot_baselines.make("adaptive_dynamic", env) for env in envs]
    obs, _ = venv.reset(seed=seed)
    single = [env.reset(seed=seed + i)[0] for i, env in enumerate(envs)]
    np.testing.assert_array_equal(obs, np.array(single))
    ended, k = False, 0
    while not ended:
        actions = np.array([c.predict(o, episode_start=np.array([k == 0]))[0]
                            for c, o in zip(controllers, single)])
        obs, reward, terminated, truncated, info = venv.step(actions)
        single = []
        for i, env in enumerate(envs):
            o, r, te, tr, inf = env.step(actions[i])
            single.append(o)
            np.testing.assert_array_equal(obs[i], o)
            assert r == reward[i] and (te, tr) == (terminated[i], truncated[i])
            for key in ("state", "lateral_error", "weeds_treated", "crop_damage", "row"):
                np.testing.assert_array_equal(info[key][i], inf[key])
            ended |= te or tr
        k += 1
    assert k > 1000 and info["is_success"].all()


@pytest.mark.parametrize("kwargs, match", [
    ({"curve": ((0.0, 0.0), (5.0, 3.0), (10.0, 0.0))}, "slope .* at most 0.5"),
    ({"curve": ((0.0, 0.0), (2.0, 0.6), (4.0, -0.6), (6.0, 0.6), (8.0, -0.6),
                (10.0, 0.0))}, "slope|curvature x the field's lateral extent"),
    ({"curve": tuple((u, 0.1 * math.sin(math.pi * u)) for u in np.linspace(0, 10, 41))},
     "curvature x the field's lateral extent must be at most 0.8 .* unique"),
    ({"curve": ((0.0, 0.0), (5.0, 0.1), (5.0, 0.2), (10.0, 0.0))}, "increase strictly"),
    ({"curve": ((0.0, 0.0), (5.0, 0.1), (9.0, 0.0))}, "last station must be the row length"),
    ({"curve": ((0.0, 0.1), (5.0, 0.1), (10.0, 0.0))}, "start at the field's origin"),
    ({"curve": ((0.0, 0.0),)}, "at least 2 knots"),
    ({"curve": "curvy"}, "at least 2 knots"),
    ({"curve": ((0.0, 0.0), (5.0, math.nan), (10.0, 0.0))}, "finite"),
])
def test_bad_curves_are_refused_naming_the_curve_and_the_bound(kwargs, match):
    with pytest.raises(ValueError, match=match) as why:
        CropField(**kwargs)
    assert "curve" in str(why.value)


def test_from_lines_takes_polylines_of_parallel_curves_and_refuses_others():
    lines = SINE.row_polylines(0.2)
    field = CropField.from_lines(lines.tolist())
    assert field.curved and field.n_rows == SINE.n_rows
    np.testing.assert_allclose(field.offsets, SINE.offsets, atol=2e-3)
    np.testing.assert_allclose(field.to_field(lines[2])[:, 1], SINE.offsets[2], atol=2e-3)
    straight = CropField.from_lines([((0, 0), (10, 0)), ((0, 0.75), (10, 0.75))])
    assert not straight.curved  # two points a row: the straight field, as before
    bent = lines.copy()
    bent[2, len(bent[2]) // 2:, :] += SINE.normal * 0.1  # row 2 jumps aside halfway
    with pytest.raises(ValueError, match="row 2 is not parallel"):
        CropField.from_lines(bent.tolist())
    with pytest.raises(ValueError, match="right to left"):
        CropField.from_lines(lines[[0, 2, 1, 3]].tolist())
    back = lines.copy()
    back[0] = back[0][::-1].copy()
    back[0][[3, 4]] = back[0][[4, 3]]  # row 0 doubles back along its chord
    with pytest.raises(ValueError, match="advance along its chord"):
        CropField.from_lines(back.tolist())
    with pytest.raises(ValueError, match="row 1 must be a polyline"):
        CropField.from_lines([lines[0].tolist(), [(0.0, 1.0)]])


def test_drawn_curved_fields_are_seeded_and_keep_the_generate_draws():
    a = CropField.generate_curved(np.random.default_rng(11))
    b = CropField.generate_curved(np.random.default_rng(11))
    c = CropField.generate_curved(np.random.default_rng(12))
    straight = CropField.generate(np.random.default_rng(11))
    assert a == b and a != c and a.curved
    assert (a.offsets, a.length, a.heading) == (straight.offsets, straight.length,
                                                straight.heading)


def test_a_curved_frame_draws_the_curved_rows():
    env = gym.make(CURVED_ID, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    field = env.unwrapped.route.field
    straight = gym.make("RowBot/RowCrop-v1", render_mode="rgb_array")
    straight.reset(seed=0)
    assert frame.shape[1] == straight.render().shape[1]
    assert field.row_polylines().shape[1] > 2  # the rows are drawn as their curves
    assert not np.array_equal(frame, straight.render())
