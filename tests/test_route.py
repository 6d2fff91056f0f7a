"""The row-crop route: analytic derivatives, continuous curvature, drivable turns, rows."""

import math

import numpy as np
import pytest

from rowbot_env.simulation.config import DYNAMICS_PRESETS
from rowbot_env.tasks.row_crop.field import CropField
from rowbot_env.tasks.row_crop.route import DriveLimits, RowRoute


@pytest.fixture(scope="module")
def route():
    return RowRoute()


@pytest.fixture(scope="module")
def samples(route):
    t = np.linspace(-1.0, route.duration_s + 1.0, 120_001)
    return t, route.evaluate(t)


def test_default_limits_are_the_slow_preset():
    lim = DriveLimits()
    assert (lim.accel, lim.yaw_accel) == DYNAMICS_PRESETS["slow"]


def test_velocity_and_acceleration_match_finite_differences(samples):
    t, (x, y, vx, vy, ax, ay) = samples
    dt = t[1] - t[0]
    for pos, vel in ((x, vx), (y, vy)):
        assert np.max(np.abs(np.gradient(pos, dt) - vel)[1:-1]) < 1e-6
    for vel, acc in ((vx, ax), (vy, ay)):
        assert np.max(np.abs(np.gradient(vel, dt) - acc)[1:-1]) < 1e-3


def test_route_is_continuous_and_starts_and_ends_at_rest(route, samples):
    t, (x, y, vx, vy, ax, ay) = samples
    step = np.hypot(np.diff(x), np.diff(y))
    assert step.max() < 0.6 * (t[1] - t[0]) * 1.0001  # never faster than the working speed
    for v in (vx, vy, ax, ay):
        assert abs(v[0]) < 1e-12 and abs(v[-1]) < 1e-12
    every = slice(None, None, 97)  # about 1200 times, every kind of segment
    scalar = np.array([route.evaluate_scalar(float(x)) for x in t[every]]).T
    np.testing.assert_allclose(scalar, np.array(route.evaluate(t[every])), rtol=0, atol=1e-12)
    assert all(isinstance(v, float) for v in route.evaluate_scalar(3.0))


def test_curvature_is_continuous_and_bounded(route):
    s = np.linspace(0.0, route.length_m, 200_001)
    kappa = route.geometry(s)[3]
    assert np.max(np.abs(np.diff(kappa))) < 0.02  # 0.25 mm apart: no jump at row ends
    assert np.max(np.abs(kappa)) <= 1.0 / min(route.turn_radii) + 1e-9
    assert min(route.turn_radii) >= route.min_turn_radius


def test_route_commands_stay_within_the_limits(route):
    t = np.linspace(0.0, route.duration_s, 50_001)
    d, lim = route.drive(t), route.limits
    m = lim.margin + 1e-9
    assert np.max(np.abs(d["u"])) <= m * lim.speed
    assert np.max(np.abs(d["omega"])) <= m * lim.yaw_rate
    assert np.max(np.abs(d["u_dot"])) <= m * lim.accel
    assert np.max(np.abs(d["omega_dot"])) <= m * lim.yaw_accel


def test_a_robot_moving_h_exactly_along_the_route_stays_within_the_limits(route):
    """Integrate the heading of a robot whose point h follows the route exactly (eq. 6:
    psi_dot = (-sin psi hd_x + cos psi hd_y) / a, u = cos psi hd_x + sin psi hd_y)."""
    dt, a, lim = 0.002, route.limits.a, route.limits
    t = np.arange(0.0, route.duration_s, dt)
    _, _, vx, vy, _, _ = route.evaluate(t)
    psi, u, w = route.start_heading(), np.empty(len(t)), np.empty(len(t))
    for i in range(len(t)):
        c, s = math.cos(psi), math.sin(psi)
        u[i], w[i] = c * vx[i] + s * vy[i], (-s * vx[i] + c * vy[i]) / a
        psi += dt * w[i]
    assert np.max(np.abs(u)) <= lim.speed and np.max(np.abs(w)) <= lim.yaw_rate
    assert np.max(np.abs(np.diff(u))) / dt <= lim.accel
    assert np.max(np.abs(np.diff(w))) / dt <= lim.yaw_accel


def test_rows_are_driven_on_their_centre_lines_in_order(route):
    t = np.linspace(0.0, route.duration_s, 20_001)
    rows = route.row_of(t)
    order = [r for i, r in enumerate(rows) if r >= 0 and (i == 0 or rows[i - 1] != r)]
    assert order == [0, 1, 2, 3]
    x, y, vx, vy, _, _ = route.evaluate(t)
    xy = np.stack([x, y], -1)
    inside = route.in_row(t)
    np.testing.assert_allclose(route.lateral_error(t, xy)[inside], 0.0, atol=1e-9)
    assert np.all(np.isnan(route.lateral_error(t, xy)[~inside]))
    left = xy + 0.02 * np.stack([-vy, vx], -1) / np.maximum(np.hypot(vx, vy), 1e-9)[:, None]
    np.testing.assert_allclose(route.lateral_error(t, left)[inside], 0.02, atol=1e-9)
    t_in, t_out = route.row_times[2]
    assert np.all(route.row_of(np.array([t_in + 1e-6, t_out - 1e-6])) == 2)
    assert route.spray_row(t_in - 0.01, t_in + 0.01) == 2
    assert route.spray_row(t_out - 0.01, t_out + 0.01) == 2
    assert route.spray_row(t_out + 0.01, t_out + 0.02) == -1


def test_default_pattern_is_u_turns_and_omega_for_narrow_rows():
    assert RowRoute().turn_patterns == ("u", "u", "u")
    narrow = RowRoute(CropField.regular(spacing=0.3))
    assert narrow.turn_patterns == ("omega",) * 3
    assert min(narrow.turn_radii) == narrow.min_turn_radius


def test_generated_and_rotated_fields_give_valid_routes():
    f = CropField.generate(np.random.default_rng(7))
    r = RowRoute(f)
    t = np.linspace(0.0, r.duration_s, 20_001)
    x, y, *_ = r.evaluate(t)
    xy = np.stack([x, y], -1)
    assert np.all(f.contains(xy))
    np.testing.assert_allclose(r.lateral_error(t, xy)[r.in_row(t)], 0.0, atol=1e-9)


@pytest.mark.parametrize("kwargs, word", [
    ({"turn_radius": 0.15}, "tighter than the robot can make"),
    ({"min_turn_radius": 0.05}, "min_turn_radius"),
    ({"working_speed": 0.9}, "working_speed"),
    ({"turn": "loop"}, "turn"),
    ({"field": CropField.regular(spacing=0.3), "turn": "u"}, "tighter than the robot"),
    ({"field": CropField.regular(headland=1.0)}, "headland"),
])
def test_bad_routes_are_clear_errors(kwargs, word):
    with pytest.raises(ValueError, match=word):
        RowRoute(**kwargs)


def test_the_true_theta_dynamic_controller_follows_the_route_inside_the_limits(route):
    """On the figure eight's core with the route as its trajectory, dynamics "slow": the
    command never saturates (max |u_ref| 0.69 m/s, |omega_ref| 0.84 rad/s) and the
    accelerations stay below the motor's caps (measured 0.24 m/s^2, 1.09 rad/s^2)."""
    import gymnasium as gym

    import rowbot_baselines
    import rowbot_env

    steps = math.ceil(route.duration_s / 0.05)
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID, trajectory=route, dynamics="slow",
                   max_episode_steps=steps, start_position_std=0.0, start_heading_std=0.0)
    controller = rowbot_baselines.make("dynamic", env, theta_hat=env.unwrapped.config["theta"])
    obs, _ = env.reset(seed=0)
    errors, velocity, first, done = [], [], True, False
    while not done:
        raw = controller.act(env.unwrapped.observation_layout.split(obs[None].astype(float)),
                             np.array([first]))[0]
        assert np.all(np.abs(raw) < np.array(env.unwrapped.command_limit))  # no saturation
        action, _ = controller.predict(obs, episode_start=first)
        obs, _, terminated, truncated, info = env.step(action)
        first, done = False, terminated or truncated
        errors.append(info["tracking_error"])
        velocity.append(info["state"][3:5])
    assert not terminated and len(errors) == steps
    assert max(errors) < 0.005  # measured 0.43 mm
    rates = np.abs(np.diff(np.array(velocity), axis=0)) / 0.05
    assert rates[:, 0].max() < DriveLimits().accel and rates[:, 1].max() < DriveLimits().yaw_accel


@pytest.mark.parametrize("gap, pattern", [(0.75, "u"), (0.3, "omega"), (0.55, "omega")])
def test_turns_land_on_the_next_row_heading_back(gap, pattern):
    from rowbot_env.tasks.row_crop.turns import advance, quarter_tangent, turn_pieces

    r, c = 0.25, 0.125
    pieces = turn_pieces(gap, r, c, pattern)[1]
    x, y, th = advance((0.0, 0.0, 0.0), pieces)
    assert abs(y - gap) < 1e-9 and abs(x) < 1e-9 and abs(th - math.pi) < 1e-12
    assert all(abs(k) <= 1 / r + 1e-12 for _, k0, k1 in pieces for k in (k0, k1))
    # The quarter turn is symmetric about its bisector: equal tangents on both lines.
    qx, qy, qth = advance((0.0, 0.0, 0.0), turn_pieces(2 * quarter_tangent(r, c), r, c,
                                                        "u")[1][:3])
    assert math.isclose(qx, qy) and math.isclose(qth, math.pi / 2)


def test_default_route_figures():
    r = RowRoute()
    assert r.duration_s == pytest.approx(111.3, abs=0.05)
    assert r.length_m == pytest.approx(49.03, abs=0.01)
    assert r.turn_radii[0] == pytest.approx(0.2976, abs=1e-4)
    assert r.turn_speeds[0] == pytest.approx(0.2487, abs=1e-4)
