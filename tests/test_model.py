"""The dynamics of eq. 1 against facts derived from it by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rowbot_env.simulation.model import THETA_PRESETS, RobotModel, resolve_theta, theta_from_physical

PAPER = THETA_PRESETS["paper"]


def simulate(model: RobotModel, state, command, dt: float, steps: int, substeps=None):
    s = np.asarray(state, dtype=np.float64)
    out = [s]
    for _ in range(steps):
        s = model.step_array(s, command, dt, substeps=substeps)
        out.append(s)
    return np.array(out)


def test_speed_settles_at_u_ref_over_theta4_with_time_constant_theta1_over_theta4():
    # omega = 0 and omega_ref = 0: u_dot = (u_ref - theta4 u) / theta1, a first-order lag.
    model = RobotModel(PAPER)
    u_ref, dt = 0.5, 0.01
    tau = PAPER[0] / PAPER[3]
    traj = simulate(model, [0, 0, 0, 0, 0], [u_ref, 0.0], dt, 600)
    t = np.arange(len(traj)) * dt
    expected = u_ref / PAPER[3] * (1.0 - np.exp(-t / tau))
    np.testing.assert_allclose(traj[:, 3], expected, atol=1e-9)
    assert np.all(traj[:, 4] == 0.0)
    # After one time constant, 1 - 1/e of the final value.
    k = int(round(tau / dt))
    assert traj[k, 3] == pytest.approx(u_ref / PAPER[3] * (1 - math.exp(-k * dt / tau)), rel=1e-9)


def test_pure_rotation_settles_at_omega_ref_over_theta6():
    # With theta3 = 0, u_ref = 0 keeps u = 0, so omega_dot = (omega_ref - theta6 omega)/theta2.
    theta = (1.0, 0.4, 0.0, 1.1, 0.2, 0.9)
    model = RobotModel(theta)
    omega_ref, dt = 0.8, 0.01
    traj = simulate(model, [0, 0, 0, 0, 0], [0.0, omega_ref], dt, 400)
    t = np.arange(len(traj)) * dt
    tau = theta[1] / theta[5]
    np.testing.assert_allclose(traj[:, 4], omega_ref / theta[5] * (1 - np.exp(-t / tau)), atol=1e-9)
    np.testing.assert_allclose(traj[:, 3], 0.0, atol=0.0)
    # The point h, a ahead of the axle, circles the axle centre at radius a.
    np.testing.assert_allclose(np.hypot(traj[:, 0] - traj[0, 0] + model.a, traj[:, 1]), model.a,
                               atol=1e-12)


def test_pure_rotation_with_coupling_settles_at_the_fixed_point_of_eq1():
    # The paper's theta3 = 0.2 couples: u = theta3 w^2 / theta4 and w (theta6 + theta5 u) = w_ref.
    model = RobotModel(PAPER)
    omega_ref = 0.8
    traj = simulate(model, [0, 0, 0, 0, 0], [0.0, omega_ref], 0.02, 2000)
    u, w = traj[-1, 3], traj[-1, 4]
    assert u == pytest.approx(PAPER[2] * w * w / PAPER[3], rel=1e-9)
    assert w * (PAPER[5] + PAPER[4] * u) == pytest.approx(omega_ref, rel=1e-9)


def test_point_h_moves_on_a_circle_of_radius_sqrt_R2_plus_a2():
    model = RobotModel(PAPER, a=0.25)
    u_ref, omega_ref = 0.4, 0.5
    settle = simulate(model, [0, 0, 0, 0, 0], [u_ref, omega_ref], 0.02, 3000)
    u, w = settle[-1, 3], settle[-1, 4]
    # Start at the steady speeds, then one full turn.
    period = 2 * math.pi / w
    n = 400
    traj = simulate(model, [0, 0, 0, u, w], [u_ref, omega_ref], period / n, n)
    radius_axle = u / w
    expected = math.hypot(radius_axle, model.a)
    center = traj[:-1, :2].mean(axis=0)
    dist = np.hypot(*(traj[:, :2] - center).T)
    np.testing.assert_allclose(dist, expected, rtol=1e-6)
    np.testing.assert_allclose(traj[-1, :3] - [0, 0, 2 * math.pi], [0, 0, 0], atol=1e-6)


def test_halving_the_substep_divides_the_error_by_about_2_to_the_4():
    model = RobotModel(PAPER)
    state = np.array([0.1, -0.2, 0.3, 0.2, -0.4])
    command = np.array([0.6, 1.2])
    dt = 1.0  # a long step so that truncation error dominates round-off
    exact = model.step_array(state, command, dt, substeps=4096)
    errors = [np.abs(model.step_array(state, command, dt, substeps=n) - exact).max()
              for n in (8, 16, 32)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    for ratio in ratios:
        assert 14.0 < ratio < 18.5, (errors, ratios)


def textbook_rk4(model: RobotModel, state: np.ndarray, command: np.ndarray, dt: float,
                 n: int) -> np.ndarray:
    """Classical RK4 on eq. 1 as written (psi a state, sines in every stage): the oracle
    for the model's heading-vector stages."""
    h = dt / n
    for _ in range(n):
        k1 = model.derivatives_array(state, command)
        k2 = model.derivatives_array(state + 0.5 * h * k1, command)
        k3 = model.derivatives_array(state + 0.5 * h * k2, command)
        k4 = model.derivatives_array(state + h * k3, command)
        state = state + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return state


@pytest.mark.parametrize("accel_limit", [None, (0.3, 1.745)])
def test_heading_vector_stages_are_as_accurate_as_textbook_rk4(accel_limit):
    # 200 control steps (10 s) of random commands, harsher than any
    # controller: both integrators' errors against 40 sub-steps agree within 10 %.
    model = RobotModel(PAPER, accel_limit=accel_limit)
    rng = np.random.default_rng(3)
    commands = np.stack([rng.uniform(-0.5, 0.5, (200, 32)), rng.uniform(-3, 3, (200, 32))], -1)
    ours = textbook = fine = np.zeros((32, 5))
    for command in commands:
        ours = model.step_array(ours, command, 0.05, substeps=1)
        textbook = textbook_rk4(model, textbook, command, 0.05, 1)
        fine = model.step_array(fine, command, 0.05, substeps=40)
    ours_error = np.abs(ours - fine)[:, :3].max()
    textbook_error = np.abs(textbook - fine)[:, :3].max()
    assert 0.9 < ours_error / textbook_error < 1.1, (ours_error, textbook_error)
    assert ours_error < (2e-4 if accel_limit is None else 5e-3)


@pytest.mark.parametrize("preset", sorted(THETA_PRESETS))
@pytest.mark.parametrize("accel_limit", [None, (0.3, 1.745)])
def test_every_preset_matches_a_much_finer_integration(preset, accel_limit):
    model = RobotModel(THETA_PRESETS[preset], accel_limit=accel_limit)
    dt = 0.05
    rng = np.random.default_rng(7)
    states = np.column_stack([rng.normal(0, 1, (64, 2)), rng.uniform(-3, 3, 64),
                              rng.uniform(-0.8, 0.8, 64), rng.uniform(-2, 2, 64)])
    commands = np.column_stack([rng.uniform(-1, 1, 64), rng.uniform(-3, 3, 64)])
    n = model.substeps(dt)
    coarse = model.step_array(states, commands, dt)
    fine = model.step_array(states, commands, dt, substeps=100 * n)
    # Velocities move by up to ~1 per step. Smooth dynamics: RK4 within 1e-4. A saturation
    # switching inside the step is a kink that RK4 crosses at first order: within 1e-3.
    tolerance = 1e-4 if accel_limit is None else 1e-3
    assert np.abs(coarse - fine).max() < tolerance, (preset, n, np.abs(coarse - fine).max())
    if n >= 5:  # the sub-step rule matters: a single RK4 step is far off for stiff sets
        single = model.step_array(states, commands, dt, substeps=1)
        assert np.abs(single - fine).max() > 30 * np.abs(coarse - fine).max()


def test_stiff_presets_get_more_substeps():
    dt = 0.05
    assert RobotModel(THETA_PRESETS["paper"]).substeps(dt) == 1
    assert RobotModel(THETA_PRESETS["wheelchair_55kg"]).substeps(dt) >= 10
    assert RobotModel(THETA_PRESETS["khepera3"]).substeps(dt) >= 8


def test_acceleration_saturation_limits_u_dot_and_omega_dot():
    model = RobotModel(PAPER, accel_limit=(0.1, 0.5))
    d = model.derivatives_array([0, 0, 0, 0, 0], [1.0, -3.0])[0]
    assert d[3] == pytest.approx(0.1) and d[4] == pytest.approx(-0.5)
    traj = simulate(model, [0, 0, 0, 0, 0], [1.0, -3.0], 0.05, 20)
    np.testing.assert_allclose(traj[-1, 3:], [0.1, -0.5], rtol=1e-9)


def test_disturbance_enters_as_in_eq3():
    delta = (0.01, -0.02, 0.0, 0.03, -0.04)
    d0 = RobotModel(PAPER).derivatives_array([0, 0, 0.3, 0.2, 0.1], [0.1, 0.2])[0]
    d1 = RobotModel(PAPER, disturbance=delta).derivatives_array([0, 0, 0.3, 0.2, 0.1],
                                                                 [0.1, 0.2])[0]
    np.testing.assert_allclose(d1 - d0, delta, atol=1e-15)
    with pytest.raises(ValueError, match=r"disturbance\[2\]"):
        RobotModel(PAPER, disturbance=(0, 0, 0.1, 0, 0))


finite = st.floats(-3, 3, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(
    theta=st.tuples(st.floats(0.01, 3), st.floats(0.01, 3), finite, st.floats(0.1, 3), finite,
                    st.floats(0.1, 3)),
    psi=finite, u=finite, w=finite, u_ref=finite, w_ref=finite,
)
def test_martins_2017_form_gives_the_same_derivatives(theta, psi, u, w, u_ref, w_ref):
    """H v_dot + C(v) v + F(v) v = v_ref (robots.md), with C skew-symmetric."""
    t1, t2, t3, t4, t5, t6 = theta
    H = np.diag([t1, t2])
    C = np.array([[0.0, -t3 * w], [t3 * w, 0.0]])
    F = np.diag([t4, t6 + (t5 - t3) * u])
    v = np.array([u, w])
    v_dot = np.linalg.solve(H, np.array([u_ref, w_ref]) - C @ v - F @ v)
    np.testing.assert_array_equal(C, -C.T)
    d = RobotModel(theta).derivatives_array([0, 0, psi, u, w], [u_ref, w_ref])[0]
    np.testing.assert_allclose(d[3:], v_dot, rtol=1e-9, atol=1e-9)


def test_batched_and_scalar_steps_agree():
    model = RobotModel(THETA_PRESETS["pioneer3dx"], accel_limit=(0.3, 1.745))
    rng = np.random.default_rng(3)
    states = rng.normal(size=(16, 5))
    commands = rng.normal(size=(16, 2))
    batch = model.step_array(states, commands, 0.05)
    single = np.array([model.step_array(s, c, 0.05) for s, c in zip(states, commands)])
    np.testing.assert_allclose(batch, single, rtol=1e-13, atol=1e-14)


def test_theta_from_physical_follows_eq2():
    p = dict(R_a=0.71, k_a=0.0297 * 38, k_b=0.0297 * 38, r=0.095, R_t=0.095, I_e=2.8e-5,
             B_e=1e-4, m=30.0, I_z=1.5, b=0.05, d=0.38, k_PT=25.0, k_DT=0.0, k_PR=25.0,
             k_DR=0.0)
    theta = theta_from_physical(**p)
    g = p["R_a"] / p["k_a"]
    assert theta[0] == pytest.approx((g * (p["m"] * p["R_t"] * p["r"] + 2 * p["I_e"]))
                                     / (2 * p["r"] * p["k_PT"]))
    assert theta[2] == pytest.approx(g * p["m"] * p["b"] * p["R_t"] / (2 * p["k_PT"]))
    assert theta[3] > 1.0 and theta[5] > 1.0
    # No offset of the centre of mass (b = 0): no Coriolis-like terms theta3, theta5.
    zero_b = theta_from_physical(**{**p, "b": 0.0})
    assert zero_b[2] == 0.0 and zero_b[4] == 0.0
    # theta1 grows with mass, as the sprayer's tank shows (robots.md, wheelchair rows).
    assert theta_from_physical(**{**p, "m": 60.0})[0] > theta[0]
    with pytest.raises(ValueError, match="k_PT"):
        theta_from_physical(**{**p, "k_PT": 0.0})


@pytest.mark.parametrize(
    "theta, match",
    [
        ((0.0, 0.4, 0.2, 1.1, 0.2, 0.9), r"theta\[0\].*> 0"),
        ((1.0, -0.4, 0.2, 1.1, 0.2, 0.9), r"theta\[1\].*> 0"),
        ((1.0, 0.4, 0.2), r"theta must be 6"),
        ((1.0, 0.4, 0.2, 1.1, float("nan"), 0.9), r"theta must be 6 finite"),
        ("nope", r"preset 'nope' is unknown; valid presets: \[.*'paper'"),
    ],
)
def test_bad_theta_is_rejected_with_a_clear_message(theta, match):
    with pytest.raises(ValueError, match=match):
        resolve_theta(theta)


def test_bad_a_and_accel_limit_are_rejected():
    with pytest.raises(ValueError, match=r"a must be from 0 to 10 m, got -0.1"):
        RobotModel(PAPER, a=-0.1)
    with pytest.raises(ValueError, match=r"accel_limit\[1\]"):
        RobotModel(PAPER, accel_limit=(0.1, 0.0))
