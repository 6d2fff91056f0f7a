"""Reference trajectories: analytic derivatives against finite differences."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rowbot_env.simulation.trajectories import (
    Circle,
    FigureEight,
    StraightLine,
    Trajectory,
    Waypoints,
    make_trajectory,
)

TRAJECTORIES = [
    FigureEight(),
    FigureEight(r_e=1.5, omega_e=0.1),
    Circle(radius=0.7, angular_speed=-0.4),
    StraightLine(speed=0.5, heading=0.7, start=(1.0, -2.0)),
    Waypoints([[0, 0], [1, 0.5], [2, 0], [2.5, -1.0], [1.0, -1.5]], speed=0.4),
]


def central_difference(f, t, h=1e-4):
    return (f(t + h) - f(t - h)) / (2 * h)


@pytest.mark.parametrize("traj", TRAJECTORIES, ids=repr)
def test_velocity_and_acceleration_match_finite_differences(traj: Trajectory):
    horizon = traj.period_s or getattr(traj, "duration_s", 20.0)
    t = np.linspace(0.01, horizon - 0.01, 997)
    if isinstance(traj, Waypoints):  # finite differences straddling a knot are not smooth
        t = t[np.min(np.abs(t[:, None] - traj.knots[None, :]), axis=1) > 1e-3]
    sample = traj.sample(t)
    vel_fd = central_difference(lambda s: traj.sample(s)[:, 0], t)
    acc_fd = central_difference(lambda s: traj.sample(s)[:, 1], t)
    np.testing.assert_allclose(sample[:, 1], vel_fd, atol=1e-6)
    np.testing.assert_allclose(sample[:, 2], acc_fd, atol=1e-6)


@pytest.mark.parametrize("traj", TRAJECTORIES, ids=repr)
def test_scalar_and_array_evaluation_agree(traj: Trajectory):
    t = np.array([0.0, 0.37, 5.2, 13.9])
    arrays = np.array(traj.evaluate(t)).T
    scalars = np.array([traj.evaluate_scalar(float(s)) for s in t])
    np.testing.assert_allclose(arrays, scalars, rtol=1e-14, atol=1e-15)


def test_figure_eight_is_eq57():
    f = FigureEight(r_e=0.6, omega_e=0.3)
    t = np.linspace(0, 30, 50)
    x, y = f.sample(t)[:, 0].T
    np.testing.assert_allclose(x, 0.6 * np.sin(0.6 * t))
    np.testing.assert_allclose(y, 0.6 * (np.cos(0.3 * t) - 1))
    assert f.period_s == pytest.approx(2 * math.pi / 0.3)
    np.testing.assert_allclose(f.sample(f.period_s)[0], [0.0, 0.0], atol=1e-12)


def test_circle_has_its_radius_and_period():
    c = Circle(radius=0.7, angular_speed=0.5)
    p = c.sample(np.linspace(0, c.period_s, 100))[:, 0]
    np.testing.assert_allclose(np.hypot(p[:, 0], p[:, 1] - 0.7), 0.7)


def test_waypoints_pass_through_points_and_start_and_end_at_rest():
    pts = np.array([[0, 0], [1, 0.5], [2, 0], [3, 1]])
    w = Waypoints(pts, speed=0.5)
    np.testing.assert_allclose(w.sample(w.knots)[:, 0], pts, atol=1e-12)
    np.testing.assert_allclose(w.sample(np.array([0.0, w.duration_s]))[:, 1], 0.0, atol=1e-12)
    after = w.sample(np.array([w.duration_s + 5.0]))[0]
    np.testing.assert_allclose(after[0], pts[-1])
    np.testing.assert_allclose(after[1:], 0.0)
    assert w.start_heading() == pytest.approx(math.atan2(0.5, 1.0))


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: FigureEight(r_e=-1), r"r_e must be a finite number > 0"),
        (lambda: Circle(angular_speed=0.0), r"angular_speed must be a finite non-zero"),
        (lambda: Waypoints([[0, 0]]), r"points must be an \(n, 2\)"),
        (lambda: Waypoints([[0, 0], [0, 0]]), r"zero-length"),
        (lambda: Waypoints([[0, 0], [1, 0]], times=[1, 2]), r"times must be 2 strictly"),
        (lambda: make_trajectory("spiral"), r"trajectory must be .* \['circle', 'figure_eight'"),
        (lambda: make_trajectory("circle", {"radious": 1}), r"trajectory_kwargs for 'circle'"),
    ],
)
def test_bad_trajectory_arguments_raise(make, match):
    with pytest.raises(ValueError, match=match):
        make()
