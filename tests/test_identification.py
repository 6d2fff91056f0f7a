"""Identification of theta from a log (rowbot_env.identify, issue 22's bars): the synthetic
logs of rowbot_scripts.synthetic_log (hidden theta, encoder quantisation, 1 % velocity
noise, 20 ms command delay), the example log kept with the package, the refusal of bad
logs, and the identified theta used by the environment and the dynamic controller."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import rowbot_baselines
import rowbot_env
from rowbot_agents.evaluation import run_episode
from rowbot_env.identification import LogError, example_log_path, read_log
from rowbot_scripts import synthetic_log as S

HIDDEN = np.array(S.HIDDEN_THETA)
EXAMPLE_TOLERANCE = 2e-6
"""The kept example is written with 6 decimals: a regenerated value, rounded the same
way, must match it within one unit of the last digit (plus float noise)."""


@pytest.fixture(scope="module")
def excitation():
    return S.excitation_log(duration=120.0, seed=0)


@pytest.fixture(scope="module")
def excitation_fit(excitation):
    return rowbot_env.identify(excitation)


@pytest.fixture(scope="module")
def figure_eight_fit():
    return rowbot_env.identify(S.figure_eight_log(duration=120.0, seed=0))


def test_the_kept_example_log_is_what_the_script_makes():
    kept = read_log(example_log_path())
    fresh = S.example_log()
    assert len(kept) == S.EXAMPLE_ROWS == len(fresh["t"])
    for name in ("t", "u", "omega", "u_ref", "omega_ref"):
        np.testing.assert_allclose(getattr(kept, name), np.round(fresh[name], 6),
                                   rtol=0, atol=EXAMPLE_TOLERANCE, err_msg=name)
    assert kept.pose is not None
    np.testing.assert_allclose(kept.pose[:, :2], np.round(np.stack(
        [fresh["x"], fresh["y"]], axis=-1), 6), rtol=0, atol=EXAMPLE_TOLERANCE)


def test_excitation_log_gives_theta_within_the_bars(excitation_fit):
    fit = excitation_fit
    assert all(fit.identifiable)
    theta = np.array(fit.theta)
    for i in (0, 1, 3, 5):  # theta1, theta2, theta4, theta6 within 5 %
        assert abs(theta[i] - HIDDEN[i]) <= 0.05 * HIDDEN[i], (i, theta[i], HIDDEN[i])
    for i in (2, 4):  # theta3, theta5 within their 95 % intervals
        lo, hi = fit.interval[i]
        assert lo <= HIDDEN[i] <= hi, (i, fit.interval[i], HIDDEN[i])
    # the delay found: the 20 ms of the commands and half a 20 ms period of the encoders
    assert fit.delay == pytest.approx(S.COMMAND_DELAY + S.LOG_PERIOD / 2, abs=0.004)


def test_figure_eight_does_not_identify_theta5(figure_eight_fit):
    fit = figure_eight_fit
    assert not fit.identifiable[4]
    assert np.isnan(fit.std_error[4]) and np.isnan(fit.interval[4][0])
    assert fit.theta[4] == rowbot_env.THETA_PRESETS["paper_initial_estimate"][4]
    assert fit.vif[4] > 10.0
    line = next(r for r in fit.report().splitlines() if r.startswith("theta5"))
    assert "not identifiable" in line
    assert fit.eigenvalue_ratio[1] < 1e-2  # the omega row of eq. 35 is ill-conditioned
    assert all(fit.identifiable[i] for i in (0, 1, 2, 3, 5))


def test_identified_theta_drives_env_and_dynamic_controller(excitation_fit):
    """The dynamic controller with the identified theta_hat on the hidden plant settles
    within 1.5 x of the one with the true theta (settled RMS, rowbot_env.metrics)."""
    theta = excitation_fit.theta
    settled = {}
    for name, theta_hat in (("identified", theta), ("true", S.HIDDEN_THETA)):
        record = run_episode(
            lambda env, th=theta_hat: rowbot_baselines.make("dynamic", env, theta_hat=th),
            "figure_eight", seed=0, dynamics="slow", env_kwargs={"theta": S.HIDDEN_THETA},
            name=name)
        assert not record.terminated
        settled[name] = record.metrics["settled_rms"]
    assert settled["identified"] <= 1.5 * settled["true"], settled
    # and the identified theta builds an environment of that robot
    import gymnasium as gym

    env = gym.make("RowBot/FigureEight-v0", theta=theta)
    assert env.unwrapped.config["theta"] == pytest.approx(theta)
    env.close()


def test_uneven_time_stamps_are_resampled(excitation):
    rng = np.random.default_rng(3)
    t = excitation["t"] + rng.uniform(-0.004, 0.004, len(excitation["t"]))
    t[0] = 0.0
    log = read_log({**excitation, "t": t})
    assert log.resampled and log.period == pytest.approx(S.LOG_PERIOD, rel=0.02)
    fit = rowbot_env.identify(log)
    assert fit.resampled
    for i in (0, 1, 3, 5):
        assert abs(fit.theta[i] - HIDDEN[i]) <= 0.05 * HIDDEN[i]


def _columns(n=2000, **change):
    t = 0.02 * np.arange(n)
    cols = {"t": t, "u": 0.3 * np.sin(t), "omega": 0.2 * np.cos(0.7 * t),
            "u_ref": 0.3 * np.sin(t), "omega_ref": 0.2 * np.cos(0.7 * t)}
    cols.update(change)
    return cols


@pytest.mark.parametrize("columns,message", [
    ({k: v for k, v in _columns().items() if k != "omega_ref"}, "missing column"),
    (_columns(n=30), "too short"),
    (_columns(n=200), "too short"),
    (_columns(u=np.where(np.arange(2000) == 17, np.nan, 0.3)), "non-finite"),
    (_columns(u_ref=np.full(2000, 1.0)), "saturated throughout"),
    (_columns(t=np.r_[0.02 * np.arange(1000), 30.0 + 0.02 * np.arange(1000)]), "gap"),
    (_columns(t=np.r_[0.02 * np.arange(1000), 0.02 * np.arange(1000)]), "must increase"),
])
def test_bad_logs_are_refused_naming_the_problem(columns, message):
    with pytest.raises(LogError, match=message):
        rowbot_env.identify(columns)


def test_command_limit_saturation_is_refused():
    cols = _columns(u_ref=np.full(2000, 3.0))
    with pytest.raises(LogError, match="u_ref is at its limit"):
        rowbot_env.identify(cols, command_limit=(1.0, 3.0))


def test_csv_errors_name_line_and_column(tmp_path):
    path = tmp_path / "log.csv"
    path.write_text("t,u,omega,u_ref,omega_ref\n0,0,0,0,0\n0.02,abc,0,0,0\n")
    with pytest.raises(LogError, match=r"line 3, column 'u': 'abc' is not a number"):
        read_log(path)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "rowbot_scripts.identify_log", *args],
                          capture_output=True, text=True, timeout=120)


def test_command_prints_theta_and_exits_2_on_bad_input(tmp_path):
    done = _cli(str(example_log_path()))
    assert done.returncode == 0, done.stderr
    assert "theta6" in done.stdout and "95 % interval" in done.stdout
    bad = tmp_path / "bad.csv"
    bad.write_text("t,u,omega,u_ref\n" + "".join(f"{0.02 * k},0,0,0\n" for k in range(100)))
    done = _cli(str(bad))
    assert done.returncode == 2
    assert "missing column(s) ['omega_ref']" in done.stderr
