"""The paper's controllers as baseline policies (``baselines/``): the claims of sec. IV
that reproduce in simulation, the SB3 policy protocol, and input checking.

Every run starts on the reference (no start spread), so every number is deterministic.
Measured values are quoted next to each threshold.
"""

from __future__ import annotations

import math
import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import rowbot_baselines
import rowbot_env
from rowbot_agents.evaluation import EpisodeRecord, run_episode
from rowbot_baselines import ControllerContext, ParameterEstimator, controller_context
from rowbot_env.metrics import rms

THETA = np.array(rowbot_env.THETA_PRESETS["paper"])  # [1.0, 0.4, 0.2, 1.1, 0.2, 0.9]
THETA_HAT0 = np.array(rowbot_env.THETA_PRESETS["paper_initial_estimate"])  # [1,1,0,1,0,1]
DT = 0.05
LAP = round(2 * math.pi / 0.3 / DT)  # 419 steps = one lap of eq. 57 (20.9 s)
NAMES = ("kinematic", "dynamic", "adaptive_dynamic", "mrac")


def make_env(dynamics: str | None = None, laps: float = 2, **config) -> gym.Env:
    """The figure eight for ``laps`` laps (of ``LAP * DT`` seconds), started on the
    reference unless the spreads are given."""
    config = {"start_position_std": 0.0, "start_heading_std": 0.0, **config}
    steps = math.ceil(laps * LAP * DT / config.get("dt", DT) - 1e-9)
    return gym.make(rowbot_env.FIGURE_EIGHT_ID, dynamics=dynamics, episode_steps=steps,
                    **config)


def run(name: str, dynamics: str | None = None, laps: float = 2, record=None,
        env_config: dict | None = None, built: list | None = None,
        **gains) -> EpisodeRecord:
    """One episode of baseline ``name`` through the evaluation harness, on the figure eight
    of :func:`make_env` (``laps`` laps, started on the reference unless ``env_config``
    gives spreads), keeping the observations and, if ``record`` is given, the internal
    ``internals["recorded"]`` (``record(controller)`` after each ``predict``). The
    controller built is appended to ``built`` if given."""
    def factory(env: gym.Env) -> rowbot_baselines.BaselineController:
        controller = rowbot_baselines.make(name, env, **gains)
        if built is not None:
            built.append(controller)
        return controller

    env_kwargs = {"start_position_std": 0.0, "start_heading_std": 0.0, **(env_config or {})}
    return run_episode(factory, seed=0, dynamics=dynamics, duration=laps * LAP * DT,
                       env_kwargs=env_kwargs, observations=True,
                       recorders=None if record is None else {"recorded": record})


def last_lap_rms(out: EpisodeRecord) -> float:
    return rms(out.error[-LAP:])


@pytest.fixture(scope="module")
def paper_runs() -> dict:
    """Two laps on the paper's simulated robot (dynamics None)."""
    built: list = []
    return {
        "known": run("dynamic", theta_hat="paper", built=built),
        "known_controller": built[0],
        "fixed": run("dynamic"),  # theta_hat_0
        "adaptive": run("adaptive_dynamic"),
    }


@pytest.fixture(scope="module")
def slow_runs() -> dict:
    return {name: run(name, "slow") for name in NAMES}


# ------------------------------------------------------------------ packaging
def test_import_pulls_in_neither_torch_nor_stable_baselines3():
    code = ("import sys, rowbot_baselines; "
            "bad = [m for m in ('torch', 'stable_baselines3', 'matplotlib') if m in sys.modules]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_make_builds_every_name_from_every_kind_of_env():
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    single = Monitor(make_env(dt=0.04, command_limit=(0.8, 2.0)))
    vec = DummyVecEnv([lambda: make_env(dt=0.04, command_limit=(0.8, 2.0))] * 2)
    gym_vec = gym.make_vec(rowbot_env.FIGURE_EIGHT_ID, num_envs=2, vectorization_mode="sync",
                           dt=0.04, command_limit=(0.8, 2.0))
    contexts = [controller_context(e) for e in (single, vec, gym_vec)]
    contexts.append(controller_context(contexts[0]))
    for ctx in contexts:
        assert (ctx.dt, ctx.a, ctx.command_limit) == (0.04, 0.1, (0.8, 2.0))
        assert ctx.layout.slices == single.unwrapped.observation_layout.slices
    for name in NAMES:
        for env in (single, vec, gym_vec):
            assert isinstance(rowbot_baselines.make(name, env), rowbot_baselines.CONTROLLERS[name])


def test_context_from_a_vector_env_exposing_the_attributes_itself():
    class Exposing(gym.vector.VectorEnv):  # what a native vector env may look like
        dt, a, command_limit = 0.02, 0.2, (0.5, 1.0)
        observation_layout = rowbot_env.ObservationLayout(0)

    ctx = controller_context(Exposing())
    assert (ctx.dt, ctx.a, ctx.command_limit, ctx.layout.size) == (0.02, 0.2, (0.5, 1.0), 12)


def test_context_rejects_foreign_or_inconsistent_envs():
    from stable_baselines3.common.vec_env import DummyVecEnv

    with pytest.raises(TypeError, match="rowbot_env environment"):
        controller_context(gym.make("CartPole-v1"))
    with pytest.raises(TypeError, match="VecEnv"):
        controller_context(object())
    mixed = DummyVecEnv([lambda: make_env(dt=0.05), lambda: make_env(dt=0.02)])
    with pytest.raises(ValueError, match="differ in 'dt'"):
        controller_context(mixed)


# ---------------------------------------------------------------- bad input
def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match="valid names.*kinematic.*mrac"):
        rowbot_baselines.make("pid", make_env())


@pytest.mark.parametrize("name", NAMES)
def test_unknown_gain_lists_the_valid_ones(name):
    with pytest.raises(TypeError, match=r"unknown gain\(s\) \['k_z'\].*valid gains.*'k_x'"):
        rowbot_baselines.make(name, make_env(), k_z=1.0)


@pytest.mark.parametrize("name, gains", [
    ("kinematic", {"k_x": 0.0}), ("kinematic", {"k_y": -1.0}), ("kinematic", {"l_x": math.nan}),
    ("kinematic", {"l_y": "big"}), ("kinematic", {"k_x": True}), ("dynamic", {"k_1": 0.0}),
    ("dynamic", {"k_2": math.inf}), ("dynamic", {"theta_hat": [1.0, 1.0, 0.0]}),
    ("dynamic", {"theta_hat": [0.0, 1.0, 0.0, 1.0, 0.0, 1.0]}), ("dynamic", {"theta_hat": "nope"}),
    ("adaptive_dynamic", {"gamma": -1.0}), ("adaptive_dynamic", {"gamma": [1.0, 2.0]}),
    ("adaptive_dynamic", {"lam": 0.0}), ("adaptive_dynamic", {"theta_min": 2.0}),
    ("adaptive_dynamic", {"k_x": -2.0}), ("mrac", {"a_m": 0.0}), ("mrac", {"gamma_3": -1.0}),
    ("mrac", {"alpha": math.nan}), ("mrac", {"initial_gains": (0.5, 0.5)}),
    ("mrac", {"l_x": 0.0}),
])
def test_bad_gain_values_are_value_errors_naming_the_gain(name, gains):
    key = next(iter(gains))
    with pytest.raises(ValueError, match=key if key != "theta_min" else "theta_min"):
        rowbot_baselines.make(name, make_env(), **gains)


def test_kinematic_controller_needs_a_positive():
    with pytest.raises(ValueError, match="a > 0"):
        rowbot_baselines.make("kinematic", make_env(a=0.0))


@pytest.mark.parametrize("name", NAMES)
def test_wrong_observations_are_clear_errors(name):
    controller = rowbot_baselines.make(name, make_env())
    obs, _ = make_env().reset(seed=0)
    for bad in (obs[:-1], obs[None, None], np.zeros((0, obs.size)), np.r_[obs, 0.0]):
        shape = f"shape \\({obs.size},\\) or \\(n_envs, {obs.size}\\)"
        with pytest.raises(ValueError, match=shape):
            controller.predict(bad)
    with pytest.raises(ValueError, match="finite"):
        controller.predict(np.full_like(obs, np.nan))
    with pytest.raises(ValueError, match="episode_start"):
        controller.predict(np.stack([obs] * 3), episode_start=[True, False])


# ------------------------------------------------------------- the formulas
def test_kinematic_controller_is_eq_8_and_saturates_to_the_command_limits():
    env = make_env()
    layout = env.unwrapped.observation_layout
    controller = rowbot_baselines.make("kinematic", env, k_x=2.0, k_y=3.0, l_x=0.5, l_y=0.4)
    obs = np.zeros(layout.size, dtype=np.float32)
    obs[layout["heading_cos_sin"]] = (1.0, 0.0)  # psi = 0: A^-1 = diag(1, 1/a)
    obs[layout["position_error_world"]] = (0.1, 0.02)
    obs[layout["reference_velocity_world"]] = (0.3, 0.0)
    action, state = controller.predict(obs)
    assert action.shape == (2,) and action.dtype == np.float32 and state is None
    expected = (0.3 + 0.5 * np.tanh(2.0 / 0.5 * 0.1), 0.4 * np.tanh(3.0 / 0.4 * 0.02) / 0.1)
    np.testing.assert_allclose(action, expected, rtol=1e-6)
    obs[layout["position_error_world"]] = (0.0, 0.9)  # omega_c = 0.4 tanh(6.75) / 0.1 > 3
    assert controller.predict(obs)[0][1] == pytest.approx(3.0)  # command_limit[1]


def test_analytic_derivative_of_nu_ref_c_matches_finite_differences():
    """d(nu_ref^c)/dt (eq. 13) from the observation only, against central differences of
    nu_ref^c along a run at dt = 0.01 s with an arbitrary command."""
    dt = 0.01
    env = make_env(dt=dt, start_position_std=0.05, start_heading_std=0.3)
    layout = env.unwrapped.observation_layout
    kinematic = rowbot_baselines.make("kinematic", env, k_x=1.0, k_y=2.0, l_x=0.3, l_y=0.2)
    obs, _ = env.reset(seed=4)
    rows = []
    for k in range(400):
        rows.append(obs.astype(np.float64))
        t = k * dt
        obs, *_ = env.step(np.array([0.3 + 0.2 * np.sin(2 * t), np.sin(3 * t)], np.float32))
    nu_c, nu_c_dot = kinematic.reference(layout.split(np.array(rows)), derivative=True)
    central = (nu_c[2:] - nu_c[:-2]) / (2 * dt)
    scale = np.abs(nu_c_dot).max(axis=0)  # about 0.3 m/s^2 and 3 rad/s^2
    assert np.all(np.abs(central - nu_c_dot[1:-1]).max(axis=0) < 0.01 * scale)


def test_estimator_filters_are_the_exact_zero_order_hold_of_1_over_s_plus_lambda():
    """A command held at c for N periods gives z = c (1 - e^{-lam N dt}) / lam exactly."""
    env = make_env()
    layout = env.unwrapped.observation_layout
    estimator = ParameterEstimator(env, lam=2.0)
    obs = np.zeros(layout.size)
    obs[layout["heading_cos_sin"]] = (1.0, 0.0)
    estimator.observe(obs, episode_start=True)
    obs[layout["last_command"]] = (0.7, -0.4)
    for _ in range(30):
        estimator.observe(obs)
    z, phi_t = estimator.regressor()
    np.testing.assert_allclose(z[0], np.array([0.7, -0.4]) * (1 - math.exp(-2.0 * 30 * DT)) / 2.0,
                               rtol=1e-12)
    assert np.all(phi_t == 0.0)  # the robot never moved: no regressor


# ----------------------------------------------------------- sec. IV claims
def test_known_model_dynamic_controller_drives_the_error_to_near_zero(paper_runs):
    """Eq. 22: with theta_hat = theta the velocity error decays as e^{-K t}, and with it
    the tracking error. What is left is the sample-and-hold of the command over dt: the
    last-lap RMS is 0.27 mm at dt = 0.05 s and scales with dt (0.06 mm at 0.01 s)."""
    known = paper_runs["known"]
    assert last_lap_rms(known) < 0.001  # measured 0.00027 m
    assert known.error[-100:].max() < 0.002  # measured 0.00054 m
    obs, controller = known.observation[1:], paper_runs["known_controller"]
    layout = controller.context.layout
    nu_c = controller.kinematic.reference(layout.split(obs))
    velocity_error = nu_c - obs[:, layout["velocity"]]
    assert rms(velocity_error[-LAP:, 0]) < 0.002  # measured 0.0008 m/s
    assert rms(velocity_error[-LAP:, 1]) < 0.01  # measured 0.0055 rad/s
    fine = run("dynamic", laps=2, env_config={"dt": 0.01}, theta_hat="paper")
    assert rms(fine.error[-5 * LAP:]) < 0.3 * last_lap_rms(known)  # 0.058 mm


def test_theta_hat0_leaves_a_larger_error_that_adaptation_removes(paper_runs):
    """Sec. IV, Fig. 8: the fixed theta_hat_0 leaves 5.5 mm RMS on the second lap; the
    adaptive dynamic controller (same gains, theta_hat(0) = theta_hat_0) ends at 0.22 mm."""
    known, fixed, adaptive = (last_lap_rms(paper_runs[k]) for k in ("known", "fixed", "adaptive"))
    assert fixed > 10 * known  # 0.0055 vs 0.00027 m
    assert adaptive < 0.3 * fixed  # 0.0002 vs 0.0055 m
    first_lap = rms(paper_runs["adaptive"].error[1:LAP + 1])
    assert adaptive < 0.3 * first_lap  # it improves as theta_hat adapts (0.012 m on lap 1)


def test_estimate_converges_toward_theta_on_the_figure_eight():
    """Sec. IV: tracking the figure eight from theta_hat_0 on the simulated robot, theta_hat
    converges toward theta = [1.0, 0.4, 0.2, 1.1, 0.2, 0.9], but not uniformly.

    With Gamma = 20 I (gamma dt = 1) after 5 laps (105 s) theta_1, theta_3 and theta_4 are
    within 0.005 and theta_2 within 0.01 (measured errors 0.000, 0.002, 0.002; 0.007).
    theta_5 is weakly excited (eq. 35): over a lap the time average of Phi Phi^T has
    eigenvalues from 2e-4 to 0.35 (ratio 6e-4), the weakest direction being theta_5 (with
    a little theta_6): on the figure eight u omega is nearly proportional to omega, so the
    u omega and omega columns of eq. 25 are almost collinear. theta_hat_5 therefore barely
    moves (error 0.21 after 5 laps, 0.20 after 10) and theta_hat_6 absorbs it (error
    0.04). What does converge is every direction but that one: the error orthogonal to
    the weakest eigenvector is below 0.01 after 10 laps. (Richer excitation identifies
    theta_5 quickly: next test.) With the default Gamma = 5 I, after 10 laps the errors
    are 0.001, 0.011, 0.000, 0.000, 0.18, 0.03, and with Gamma = I (the paper's real run)
    0.011, 0.010, 0.002, 0.003, 0.18, 0.03."""
    out = run("adaptive_dynamic", laps=10, gamma=20.0,
              record=lambda c: np.r_[c.theta_hat[0], c.estimator.regressor()[1].ravel()])
    recorded = out.internals["recorded"]
    theta_hat, phi_t = recorded[:, :6], recorded[:, 6:].reshape(-1, 2, 6)
    error5, error10 = np.abs(theta_hat[5 * LAP - 1] - THETA), theta_hat[-1] - THETA
    assert np.all(error5[[0, 2, 3]] < 0.005) and error5[1] < 0.01
    assert np.all(np.abs(error10[[0, 1, 2, 3]]) < 0.01) and abs(error10[5]) < 0.06
    excitation = np.einsum("nij,nik->jk", phi_t[-LAP:], phi_t[-LAP:]) / LAP
    eigenvalues, eigenvectors = np.linalg.eigh(excitation)
    weakest = eigenvectors[:, 0]
    assert eigenvalues[0] / eigenvalues[-1] < 2e-3  # measured 6e-4: weak excitation
    assert abs(weakest[4]) > 0.9  # measured 0.98: it is theta_5
    along = weakest @ error10
    assert np.linalg.norm(error10 - along * weakest) < 0.01  # every other direction converged
    assert 0.1 < abs(along) < abs(weakest @ (theta_hat[5 * LAP - 1] - THETA))  # slowly


def test_estimator_beside_any_policy_identifies_theta_5_under_rich_excitation():
    """Sec. III-D (modular design): the estimator runs on its own beside any policy, here
    a multi-sine that the motor controller saturates at |omega_ref| = 3 rad/s about 7% of
    the time. It reads the applied command (``last_command``), so saturation does not bias
    it, and with this excitation theta_2, theta_5, theta_6 are within 0.005 after 100 s
    (measured 0.002, 0.001, 0.000), where the figure eight leaves theta_5 off by 0.20."""
    steps = 2000
    env = make_env(laps=steps / LAP, max_error=1e6)
    estimator = ParameterEstimator(env, gamma=20.0)
    obs, _ = env.reset(seed=0)
    saturated = 0
    for k in range(steps):
        theta_hat = estimator.observe(obs, episode_start=(k == 0))
        t = k * DT
        action = np.array([0.4 * np.sin(0.7 * t) + 0.3 * np.sin(1.9 * t),
                           2.0 * np.sin(1.1 * t) + 1.2 * np.sin(3.1 * t) + 0.5], np.float32)
        obs, *_ = env.step(action)
        saturated += abs(action[1]) > 3.0
    assert theta_hat.shape == (6,) and saturated > 100
    assert np.all(np.abs(theta_hat[[1, 4, 5]] - THETA[[1, 4, 5]]) < 0.005)


def test_projection_keeps_theta_hat_1_and_2_above_theta_min():
    """Khepera III has theta_1 = 0.0228 s and theta_2 = 0.0568 s: with theta_min = 0.1 s
    both estimates run into the bound and stay on it instead of crossing it."""
    out = run("adaptive_dynamic", laps=1, env_config={"theta": "khepera3"}, gamma=20.0,
              theta_min=0.1, record=lambda c: c.theta_hat[0])
    theta_hat = out.internals["recorded"]
    assert theta_hat[:, :2].min() >= 0.1
    assert np.all(np.any(theta_hat[:, :2] == 0.1, axis=0))  # the projection was active


def test_mrac_plant_follows_the_reference_model_with_bounded_gains():
    """Table I, eqs. 54-56, on the paper's robot (dynamics None), reference models
    a_m = b_m = c_m = d_m = 3, gamma = 10 and gains from 0.5 (Fig. 5), over 6 laps.

    omega: e_omega falls from 0.033 rad/s RMS on lap 1 to 0.002 on lap 6 (0.3% of
    omega) and k_omega, l_omega settle near the matching gains of eq. 42 for the
    linearised plant (d = 1/theta_2, c = -(theta_6 + theta_5 u)/theta_2 at u ~ 0.29 m/s:
    k* ~ 0.24, l* = 1.2; measured 0.214, 1.17). u: e_u only falls from 0.11 to 0.07 m/s,
    because eq. 1 has the term theta_3 omega^2 / theta_1 that the linear model of eq. 37
    lacks; it also makes k_u, l_u swing by 0.4 within a lap. On a robot with theta_3 = 0
    (its u loop is then exactly eq. 37) e_u falls to 0.025 m/s on lap 6, and to 0.011
    m/s (3.6% of u) without leakage (alpha = beta = 1e-9): the rest is the leakage bias.
    The gains stay bounded (below 3; measured 2.6) and stop drifting: from the end of
    lap 5 to the end of lap 6 they move by less than 0.05 (0.02)."""
    gains = {"a_m": 3.0, "b_m": 3.0, "c_m": 3.0, "d_m": 3.0, "gamma_1": 10.0, "gamma_2": 10.0,
             "gamma_3": 10.0, "gamma_4": 10.0, "initial_gains": (0.5, 0.5, 0.5, 0.5)}

    def model_errors(theta, **leakage):
        out = run("mrac", laps=6, env_config={"theta": theta}, **gains, **leakage,
                  record=lambda c: np.r_[c.model_velocity[0], c.k_u, c.l_u, c.k_omega,
                                         c.l_omega])
        layout = rowbot_env.ObservationLayout(out.config["preview_steps"])
        velocity = out.observation[1:, layout["velocity"]]
        # recorded after predict: the reference model advanced to the next sample
        recorded = out.internals["recorded"]
        return velocity - recorded[:, :2], velocity, recorded[:, 2:]

    e, velocity, k_l = model_errors("paper")
    e_u_first, e_u_last = rms(e[:LAP, 0]), rms(e[-LAP:, 0])
    e_w_first, e_w_last = rms(e[:LAP, 1]), rms(e[-LAP:, 1])
    assert e_w_last < 0.01 * rms(velocity[-LAP:, 1]) and e_w_last < 0.1 * e_w_first
    assert e_u_last < 0.7 * e_u_first  # measured 0.068 vs 0.109 m/s
    np.testing.assert_allclose(k_l[-1, 2:], [0.24, 1.2], atol=0.04)
    assert np.abs(k_l).max() < 3.0  # bounded (eqs. 54-56)
    assert np.all(np.abs(k_l[-1] - k_l[-1 - LAP]) < 0.05)
    assert np.all(np.ptp(k_l[-LAP:, 2:], axis=0) < 0.05)  # omega gains steady (0.03)
    linear = [1.0, 0.4, 0.0, 1.1, 0.2, 0.9]
    e_linear, velocity_linear, _ = model_errors(linear)
    assert rms(e_linear[-LAP:, 0]) < 0.5 * e_u_last  # 0.025 vs 0.068 m/s
    e_linear, velocity_linear, _ = model_errors(linear, alpha=1e-9, beta=1e-9)
    assert rms(e_linear[-LAP:, 0]) < 0.04 * rms(velocity_linear[-LAP:, 0])  # 0.0108 m/s


def test_slow_dynamics_kinematic_alone_tracks_worst(slow_runs):
    """Sec. IV, Fig. 8 a and e: under slow dynamics (acceleration saturation) the
    kinematic controller alone is far worse than the dynamic controllers. Episode RMS
    with the tuned defaults: kinematic 0.146 m, dynamic 0.031, adaptive dynamic 0.031,
    MRAC 0.034 (designer-tuned defaults; 0.078 with the first study's setting).

    The paper finds the MRAC best on its (real) slow system; in simulation the dynamic
    controllers are better (finding 6 of ``scripts/findings.py``): MRAC has no feed-forward
    of the reference's derivative, so its reference model's lag stays in the tracking
    error. We assert the order that holds."""
    episode = {name: rms(out.error[1:]) for name, out in slow_runs.items()}
    assert not any(out.terminated for out in slow_runs.values())
    assert episode["kinematic"] > 2.5 * max(episode["dynamic"], episode["adaptive_dynamic"])
    assert max(episode["dynamic"], episode["adaptive_dynamic"]) < episode["mrac"]
    assert episode["mrac"] < 0.5 * episode["kinematic"]


# ------------------------------------------- the MRAC's error: gains, not plant or caps
LINEAR = (1.0, 0.4, 0.0, 1.1, 0.0, 0.9)
"""A plant with theta_3 = theta_5 = 0: eq. 1 is then exactly the linear eq. 37 with
a = -theta_4/theta_1, b = 1/theta_1, c = -theta_6/theta_2, d = 1/theta_2."""
MRAC_GAINS = ("k_u", "l_u", "k_omega", "l_omega")


def mrac_run(dynamics, theta=LINEAR, seconds=120.0, **gains) -> EpisodeRecord:
    """MRAC through the harness from the study's start of seed 0, gains recorded."""
    return run_episode(lambda env: rowbot_baselines.make("mrac", env, **gains), seed=0,
                       dynamics=dynamics, duration=seconds, env_kwargs={"theta": theta},
                       recorders={g: (lambda c, g=g: getattr(c, g)) for g in MRAC_GAINS})


def gain_track(out: EpisodeRecord) -> np.ndarray:
    return np.stack([np.ravel(out.internals[g]) for g in MRAC_GAINS], axis=1)


@pytest.fixture(scope="module")
def paper_start_runs() -> dict:
    """The first study's MRAC setting (gains from 0.5, reference models 20 and 12 1/s),
    120 s, on the linear plant and the paper's."""
    from rowbot_baselines.mrac import PAPER_START_GAINS

    runs = {(d, "linear"): mrac_run(d, **PAPER_START_GAINS) for d in ("paper", "slow", "fast")}
    runs["slow", "paper_theta"] = mrac_run("slow", theta="paper", **PAPER_START_GAINS)
    return runs


def test_mrac_6cm_error_is_not_the_plant_nonlinearity_nor_the_caps(paper_start_runs):
    """Finding 4's MRAC number (about 6 cm settled with the first study's setting) is not
    caused by eq. 37 missing eq. 1's theta_3 omega^2 and theta_5 u omega terms: on the
    linear plant, where eq. 37 is exact, the error is the same or larger (measured 6.33,
    6.36, 6.33 cm on no cap, slow, fast; 5.36 cm on the paper's plant). Nor by the
    acceleration caps: it is the same with and without them, although on slow the yaw
    cap binds 8% of the second half (measured) and not at all on fast."""
    settled = {k: r.metrics["settled_rms"] for k, r in paper_start_runs.items()}
    linear = [settled[d, "linear"] for d in ("paper", "slow", "fast")]
    assert min(linear) > 0.05 and np.ptp(linear) < 0.002  # 6.33-6.36 cm
    assert settled["slow", "linear"] >= settled["slow", "paper_theta"]  # 6.36 vs 5.36 cm
    slow = paper_start_runs["slow", "linear"]
    half = len(slow.state) // 2
    yaw_acc = np.abs(np.diff(slow.state[half:, 4])) / DT
    assert 0.02 < np.mean(yaw_acc > 0.99 * 1.745) < 0.2  # the cap binds: 8%


def test_mrac_error_is_the_gains_far_below_eq_42(paper_start_runs):
    """The mechanism: eq. 42 asks, for these reference models and the linear plant, for
    k_u* = a_m theta_1 - theta_4 = 18.9, l_u* = b_m theta_1 = 20, k_omega* = c_m theta_2 -
    theta_6 = 3.9, l_omega* = d_m theta_2 = 4.8, but from 0.5 the gains reach only 1.2,
    2.6, 1.6-2.4, 2.0-2.6 in 120 s: the closed-loop u pole b k_u - a is 2.3 1/s instead of
    a_m = 20 1/s, a lag of 0.43 s that the kinematic controller (eq. 8) does not expect.
    Adaptation is slow because on the figure eight the error depends almost only on the
    closed-loop DC gain, which is nearly right early, and the leakage of eq. 56 pulls the
    gains back toward 0.5: with it negligible (1e-6) they climb further (k_u 2.05) and the
    error falls (5.1 cm); with the gains started at eq. 42's values the error is 1.1 cm on
    slow and on fast, and the gains stay there."""
    from rowbot_baselines.mrac import PAPER_START_GAINS, ideal_gains

    ideal = ideal_gains(LINEAR, 20.0, 20.0, 12.0, 12.0)
    np.testing.assert_allclose(ideal, [18.9, 20.0, 3.9, 4.8])
    slow = paper_start_runs["slow", "linear"]
    final = gain_track(slow)[-1]
    assert np.all(final < 0.7 * ideal)  # measured 1.2, 2.6, 2.4, 2.6
    assert final[0] < 0.1 * ideal[0] and final[1] < 0.15 * ideal[1]  # u gains: 6%, 13%
    no_leak = mrac_run("slow", **{**PAPER_START_GAINS, "alpha": 1e-6, "beta": 1e-6})
    assert np.all(gain_track(no_leak)[-1] > final)  # leakage held them back
    assert no_leak.metrics["settled_rms"] < slow.metrics["settled_rms"] - 0.005  # 5.1 vs 6.4
    for dynamics in ("slow", "fast"):
        started = mrac_run(dynamics, **{**PAPER_START_GAINS, "initial_gains": tuple(ideal)})
        assert started.metrics["settled_rms"] < 0.25 * slow.metrics["settled_rms"]  # 1.1 cm
        np.testing.assert_allclose(gain_track(started)[-1], ideal, rtol=0.1)


def _linear_plant_square_wave(seconds: float = 120.0, **gains) -> tuple[np.ndarray, np.ndarray]:
    """The MRAC law (:meth:`MRACController.adapt`) on the linear plant of eq. 37 (exact
    zero-order-hold discretisation, LINEAR's a, b, c, d) driven by square waves of period
    4 s in u and omega (content near the model bandwidth); the gain track and eq. 42."""
    from rowbot_baselines.mrac import ideal_gains

    controller = rowbot_baselines.make("mrac", make_env(), **gains)
    th = np.array(LINEAR)
    pole = np.array([-th[3] / th[0], -th[5] / th[1]])
    gain = np.array([1.0 / th[0], 1.0 / th[1]])
    decay = np.exp(pole * DT)
    held = gain * (decay - 1.0) / pole
    nu = np.zeros((1, 2))
    controller.memory.sync(np.array([True]))
    track = []
    for k in range(round(seconds / DT)):
        square = np.sign(np.sin(2.0 * np.pi * k * DT / 4.0))
        command = controller.adapt(nu, np.array([[0.3 + 0.2 * square, square]]),
                                   np.array([k == 0]))
        nu = decay * nu + held * command
        track.append([controller.k_u[0], controller.l_u[0], controller.k_omega[0],
                      controller.l_omega[0]])
    m = controller.model_pole, controller.model_gain
    return np.array(track), ideal_gains(LINEAR, m[1][0], m[0][0], m[0][1], m[1][1])


def test_mrac_designer_gains_converge_toward_eq_42_where_excitation_allows():
    """The designer defaults (reference models 8 1/s, gains from eq. 42 for theta_hat_0 =
    (7, 8, 7, 8), gamma = 5, leakage 0.01) on the linear plant, where eq. 42 gives
    (6.9, 8, 2.3, 3.2). Under square waves the gains move toward eq. 42's values all the
    way: the u gains end within 0.05 (measured 0.006, 0.035) and the omega gains, which
    the prior has 2.5 times too high (theta_hat_2 = 1 against 0.4), close the distance
    steadily but slowly (4.7, 4.8 -> 4.6, 4.4 at 40 s, 4.2, 4.0 at 80 s, 3.8, 3.6 at
    120 s). On the figure eight (excitation at 0.3-0.6 rad/s) the same gains barely move
    (k_omega 7 -> 6.4 in 120 s): the error there depends on the closed-loop DC gain,
    which the prior already has right, and the tracking error is set by the reference
    model's lag, 1.2-1.3 cm settled on both plants (next test and the study)."""
    track, ideal = _linear_plant_square_wave()
    np.testing.assert_allclose(ideal, [6.9, 8.0, 2.3, 3.2])
    distance = np.abs(track - ideal)
    assert np.all(distance[-1, :2] < 0.05)
    omega = distance[:, 2:].sum(axis=1)
    checkpoints = omega[[0, 800, 1600, -1]]
    assert np.all(np.diff(checkpoints) < 0)  # steadily closer
    assert checkpoints[-1] < 0.85 * checkpoints[0]
    figure_eight = gain_track(mrac_run("slow"))
    assert np.all(np.abs(figure_eight[-1] - figure_eight[0]) < 1.0)  # barely moves


def test_mrac_designer_defaults_track_within_the_nozzle_margin():
    """The designer defaults settle at 1.3 cm on the linear plant and 1.2 cm on the
    paper's (seed 0, slow and fast alike, no acceleration cap reached in the second half),
    against 6.4 and 5.4 cm for the first study's setting."""
    for theta in (LINEAR, "paper"):
        for dynamics in ("slow", "fast"):
            out = mrac_run(dynamics, theta=theta)
            assert not out.terminated and out.metrics["settled_rms"] < 0.015


# ------------------------------------------------------------ policy protocol
@pytest.mark.parametrize("name", NAMES)
def test_evaluate_policy_on_a_single_env_and_a_vec_env_resets_memories(name):
    """Two identical episodes in a row give identical returns: the memories (estimate,
    filters, MRAC gains and reference models) reset where ``episode_start`` is true."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    def short_env():
        return Monitor(make_env(laps=100 / LAP))

    env = short_env()
    controller = rowbot_baselines.make(name, env)
    returns, lengths = evaluate_policy(controller, env, n_eval_episodes=2,
                                       return_episode_rewards=True)
    assert lengths == [100, 100]
    np.testing.assert_allclose(returns[1], returns[0], rtol=1e-12)
    vec = DummyVecEnv([short_env] * 4)
    vec_controller = rowbot_baselines.make(name, vec)
    vec_returns, _ = evaluate_policy(vec_controller, vec, n_eval_episodes=8,
                                     return_episode_rewards=True)
    assert len(vec_returns) == 8
    np.testing.assert_allclose(vec_returns, returns[0], rtol=1e-6)
    for memory in vec_controller.memories():
        assert memory.n_envs == 4


@pytest.mark.parametrize("name", ["adaptive_dynamic", "mrac"])
def test_without_episode_starts_the_memory_carries_over(name):
    """The negative control of the test above: never resetting changes episode 2."""
    env = make_env(laps=100 / LAP)
    controller = rowbot_baselines.make(name, env)
    returns = []
    for _ in range(2):
        obs, _ = env.reset()
        total, done = 0.0, False
        while not done:
            action, _ = controller.predict(obs, episode_start=None)
            obs, reward, terminated, truncated, _ = env.step(action)
            total, done = total + reward, terminated or truncated
        returns.append(total)
    assert abs(returns[1] - returns[0]) > 1e-6


@pytest.mark.parametrize("name", NAMES)
def test_batched_predict_equals_one_at_a_time(name):
    envs = [make_env(start_position_std=0.05, start_heading_std=0.1) for _ in range(4)]
    batch = rowbot_baselines.make(name, envs[0])
    singles = [rowbot_baselines.make(name, e) for e in envs]
    obs = [e.reset(seed=s)[0] for s, e in enumerate(envs)]
    for k in range(60):
        batch_actions, _ = batch.predict(np.stack(obs), episode_start=np.full(4, k == 0))
        single_actions = [c.predict(o, episode_start=(k == 0))[0] for c, o in zip(singles, obs)]
        assert batch_actions.shape == (4, 2) and batch_actions.dtype == np.float32
        np.testing.assert_allclose(batch_actions, np.stack(single_actions), rtol=1e-6, atol=1e-7)
        obs = [e.step(a)[0] for e, a in zip(envs, batch_actions)]
    if name == "adaptive_dynamic":
        assert batch.theta_hat.shape == (4, 6)
        assert not np.allclose(batch.theta_hat, THETA_HAT0)  # it adapted
    if name == "mrac":
        assert all(getattr(batch, g).shape == (4,) for g in ("k_u", "l_u", "k_omega", "l_omega"))


def test_partial_episode_starts_reset_only_those_envs():
    env = make_env()
    controller = rowbot_baselines.make("adaptive_dynamic", env, gamma=20.0)
    obs, _ = env.reset(seed=0)
    controller.predict(np.stack([obs] * 3), episode_start=np.ones(3, bool))
    for _ in range(40):
        action, _ = controller.predict(np.stack([obs] * 3))
        obs, *_ = env.step(action[0])
    adapted = controller.theta_hat
    controller.predict(np.stack([obs] * 3), episode_start=[False, True, False])
    np.testing.assert_array_equal(controller.theta_hat[1], THETA_HAT0)
    assert not np.allclose(controller.theta_hat[[0, 2]], THETA_HAT0)  # kept adapting
    assert not np.allclose(adapted, THETA_HAT0)
    controller.predict(np.stack([obs] * 5))  # a new batch size starts every env afresh
    np.testing.assert_array_equal(controller.theta_hat, np.tile(THETA_HAT0, (5, 1)))


def test_a_batch_of_1024_observations_is_one_vectorised_call():
    env = make_env(start_position_std=0.2, start_heading_std=0.5)
    obs = np.stack([env.reset(seed=s)[0] for s in range(1024)])
    for name in NAMES:
        actions, _ = rowbot_baselines.make(name, env).predict(obs, episode_start=np.ones(1024, bool))
        assert actions.shape == (1024, 2) and np.all(np.isfinite(actions))
        assert np.all(np.abs(actions) <= np.array(env.unwrapped.command_limit, np.float32))


def test_context_is_checked():
    layout = rowbot_env.ObservationLayout(0)
    with pytest.raises(ValueError, match="dt"):
        ControllerContext(dt=0.0, a=0.1, command_limit=(1.0, 3.0), layout=layout)
    with pytest.raises(ValueError, match="command_limit"):
        ControllerContext(dt=0.05, a=0.1, command_limit=(1.0, -3.0), layout=layout)
    with pytest.raises(TypeError, match="ObservationLayout"):
        ControllerContext(dt=0.05, a=0.1, command_limit=(1.0, 3.0), layout=None)


def test_fig7_start_transient_comes_from_theta_hat_0_and_the_saturated_start():
    """Fig. 7 (``scripts/compare.py`` FIG7_NOTES), seed 0 of the study's starts: the
    adaptive dynamic controller's omega_ref alternates in sign for about the first
    second (total variation 5.8 rad/s over 1 s, measured) because theta_hat_0 has
    theta_hat_2 = 1 against theta_2 = 0.4, which makes the sampled yaw loop of eq. 14
    2.5 times too stiff: the dynamic controller with theta_hat_0 does the same (6.2),
    with the true theta it does not (0.5). u_ref swings to about -0.9 m/s at 2.5 s because
    the start is saturated: on slow the adaptive controller reaches -0.89 m/s and the
    true-theta one -0.83, with no cap both stay above -0.15 m/s."""
    def start(name, dynamics, **gains):
        out = run_episode(lambda env: rowbot_baselines.make(name, env, **gains), seed=0,
                          dynamics=dynamics, duration=4.0)
        omega = out.command[1:21, 1]
        return np.abs(np.diff(omega)).sum(), out.command[1:, 0].min()

    adaptive, fixed = start("adaptive_dynamic", "slow"), start("dynamic", "slow")
    known = start("dynamic", "slow", theta_hat="paper")
    assert adaptive[0] > 4.0 and fixed[0] > 4.0 and known[0] < 1.0  # 5.8, 6.2 vs 0.5
    assert adaptive[1] < -0.7 and known[1] < -0.7  # -0.89, -0.83 m/s
    for gains in ({}, {"theta_hat": "paper"}):
        name = "dynamic" if gains else "adaptive_dynamic"
        assert start(name, "paper", **gains)[1] > -0.15  # no cap: no swing


@pytest.mark.parametrize("call, match", [
    (lambda: __import__("rowbot_baselines.mrac").mrac.ideal_gains([0.0, 0.4, 0, 1, 0, 1], 8, 8, 8, 8),
     r"theta\[0\] .* must be > 0 for eq. 42, got 0.0"),
    (lambda: __import__("rowbot_baselines.mrac").mrac.ideal_gains([1, 0.4, 0, 1, 0, 1], 8, -1, 8, 8),
     "b_m"),
    (lambda: __import__("rowbot_baselines.mrac").mrac.ideal_gains([1, 0.4, 0], 8, 8, 8, 8), "theta"),
    (lambda: rowbot_baselines.make("mrac", make_env(), theta_prior="nope"), "theta_prior"),
])
def test_mrac_eq_42_bad_input(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_mrac_default_initial_gains_are_eq_42_for_the_prior_and_paper_start_is_reachable():
    from rowbot_baselines.mrac import PAPER_START_GAINS, ideal_gains

    controller = rowbot_baselines.make("mrac", make_env())
    np.testing.assert_allclose(np.r_[controller.k0[0], controller.l0[0], controller.k0[1],
                                     controller.l0[1]],
                               ideal_gains(THETA_HAT0, 8.0, 8.0, 8.0, 8.0))  # (7, 8, 7, 8)
    first = rowbot_baselines.make("mrac", make_env(), **PAPER_START_GAINS)
    assert np.all(first.k0 == 0.5) and np.all(first.l0 == 0.5)
    assert list(first.model_pole) == [20.0, 12.0] and first.kinematic.k[0] == 0.5
