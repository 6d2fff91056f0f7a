"""rowbot_env.metrics on hand-made series with known closed forms."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rowbot_env import metrics as M

DT = 0.05
T = 400  # 20 s
TIME = DT * np.arange(1, T + 1)


def test_constant_error_closed_forms():
    c = 0.03
    e = np.full(T, c)
    D = T * DT
    assert M.rms(e) == pytest.approx(c)
    assert M.max_abs(e) == pytest.approx(c)
    assert M.iae(e, DT) == pytest.approx(c * D)
    assert M.ise(e, DT) == pytest.approx(c * c * D)
    # dt sum k dt c = c dt^2 T (T + 1) / 2; continuous c D^2 / 2 within O(dt)
    assert M.itae(TIME, e, DT) == pytest.approx(c * DT**2 * T * (T + 1) / 2)
    assert M.itae(TIME, e, DT) == pytest.approx(c * D**2 / 2, rel=2.0 / T)
    assert M.settled_rms(e) == pytest.approx(c)
    assert M.fraction_within(e) == 0.0  # 3 cm is outside the 2.5 cm band
    assert M.fraction_within(e, tolerance=0.03) == 1.0  # the band is closed


def test_ramp_error_closed_forms():
    slope = 0.01  # e(t) = slope t
    e = slope * TIME
    D = T * DT
    # continuous: rms = slope D / sqrt(3), iae = slope D^2/2, ise = slope^2 D^3/3,
    # itae = slope D^3 / 3; the right rectangle rule overestimates by O(dt)
    assert M.rms(e) == pytest.approx(slope * D / math.sqrt(3), rel=2.0 / T)
    assert M.iae(e, DT) == pytest.approx(slope * D**2 / 2, rel=2.0 / T)
    assert M.ise(e, DT) == pytest.approx(slope**2 * D**3 / 3, rel=3.0 / T)
    assert M.itae(TIME, e, DT) == pytest.approx(slope * D**3 / 3, rel=3.0 / T)
    # exact discrete sums
    assert M.iae(e, DT) == pytest.approx(slope * DT**2 * T * (T + 1) / 2)
    assert M.ise(e, DT) == pytest.approx(slope**2 * DT**3 * T * (T + 1) * (2 * T + 1) / 6)
    assert M.max_abs(e) == pytest.approx(slope * D)
    # second half of a ramp from D/2 to D: rms^2 = slope^2 (D^3 - D^3/8) / (3 D/2)
    assert M.settled_rms(e) == pytest.approx(slope * D * math.sqrt(7 / 12), rel=2.0 / T)
    # e <= 0.025 while t <= 2.5 s: 50 of 400 samples
    assert M.fraction_within(e) == pytest.approx(50 / T)


def test_step_error_and_settling():
    # 0.1 m for the first quarter, 0.01 m afterwards
    e = np.where(TIME <= T * DT / 4, 0.1, 0.01)
    assert M.max_abs(e) == pytest.approx(0.1)
    assert M.settled_rms(e) == pytest.approx(0.01)
    assert M.rms(e) == pytest.approx(math.sqrt(0.25 * 0.1**2 + 0.75 * 0.01**2))
    assert M.fraction_within(e) == pytest.approx(0.75)
    assert M.iae(e, DT) == pytest.approx(DT * (100 * 0.1 + 300 * 0.01))
    # the step enters the ITAE with its weights t_k
    expected_itae = DT * (0.1 * TIME[:100].sum() + 0.01 * TIME[100:].sum())
    assert M.itae(TIME, e, DT) == pytest.approx(expected_itae)


def test_negative_errors_count_by_magnitude():
    e = np.array([-0.02, 0.02, -0.04])
    assert M.iae(e, 1.0) == pytest.approx(0.08)
    assert M.max_abs(e) == pytest.approx(0.04)
    assert M.fraction_within(e) == pytest.approx(2 / 3)


def test_command_effort_and_smoothness():
    # constant command: effort (u^2 + w^2) D, no variation
    cmd = np.tile([0.3, -0.5], (T, 1))
    assert M.control_effort(cmd, DT) == pytest.approx((0.09 + 0.25) * T * DT)
    assert M.total_variation(cmd) == 0.0
    # bang-bang in omega: each of the T - 1 switches moves omega by 2
    chatter = np.zeros((T, 2))
    chatter[:, 1] = np.where(np.arange(T) % 2 == 0, 1.0, -1.0)
    assert M.total_variation(chatter) == pytest.approx(2.0 * (T - 1))
    assert M.control_effort(chatter, DT) == pytest.approx(T * DT)
    # a ramp in u from 0 to 1: variation 1 (monotone), whatever the sampling
    ramp = np.zeros((T, 2))
    ramp[:, 0] = np.linspace(0.0, 1.0, T)
    assert M.total_variation(ramp) == pytest.approx(1.0)
    assert M.total_variation(cmd[:1]) == 0.0


def test_summarize_has_every_metric_and_flags_failure():
    e = np.full(T, 0.01)
    cmd = np.zeros((T, 2))
    out = M.summarize(TIME, e, cmd, DT)
    assert set(out) == set(M.METRIC_INFO)
    assert out["failed"] == 0.0 and out["within_tol"] == 1.0
    assert M.summarize(TIME, e, cmd, DT, terminated=True)["failed"] == 1.0


def test_mean_std():
    assert M.mean_std([1.0, 3.0]) == pytest.approx((2.0, 1.0))
    assert M.mean_std([5.0]) == (5.0, 0.0)


@pytest.mark.parametrize("call, match", [
    (lambda: M.rms([]), "empty"),
    (lambda: M.iae([0.1], 0.0), "dt"),
    (lambda: M.iae([0.1], float("nan")), "dt"),
    (lambda: M.rms([[0.1, 0.2]]), "1-D"),
    (lambda: M.rms([0.1, float("inf")]), "finite"),
    (lambda: M.control_effort([0.1, 0.2], 0.1), r"\(T, 2\)"),
    (lambda: M.itae([0.1, 0.2], [0.1], 0.1), "same length"),
    (lambda: M.fraction_within([0.1], -1.0), "tolerance"),
    (lambda: M.summarize([0.1], [0.1], [[0, 0], [0, 0]], 0.1), "same length"),
])
def test_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_metrics_module_imports_only_numpy():
    # import the file alone, without the package's __init__ (which registers gym envs)
    code = ("import importlib.util, sys; "
            "spec = importlib.util.spec_from_file_location('m', 'rowbot_env/metrics.py'); "
            "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m); "
            "print(sorted(k for k in ('gymnasium', 'torch', 'matplotlib', "
            "'stable_baselines3') if k in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=_repo_root())
    assert out.stdout.strip() == "[]"


def _repo_root() -> str:
    return str(Path(__file__).resolve().parents[1])


# ----------------------------------------------------------------------- row crop
ROW = np.array([-1, -1, 0, 0, 0, -1, 1, 1])
LAT = np.array([0.0, 0.0, 0.01, -0.02, 0.02, 0.0, 0.03, -0.03])


def test_rowcrop_summary_on_a_hand_made_run():
    out = M.rowcrop_summary(ROW, LAT, weeds_total=40, weeds_treated=37, weeds_passed=39,
                            crop_damage=1, end_time=12.5, finished=True, n_rows=2)
    inside = np.array([0.01, 0.02, 0.02, 0.03, 0.03])  # the headland samples are left out
    assert out["lateral_rms"] == pytest.approx(np.sqrt(np.mean(inside**2)))
    # 95th percentile of |e| (linear interpolation): 0.03 m
    assert out["lateral_p95"] == pytest.approx(np.percentile(inside, 95)) == pytest.approx(0.03)
    assert out["lateral_rms_row0"] == pytest.approx(np.sqrt((1 + 4 + 4) / 3) * 0.01)
    assert out["lateral_rms_row1"] == pytest.approx(0.03)
    assert out["weeds_treated"] == pytest.approx(37 / 40)
    assert out["weeds_missed"] == 3.0 and out["weeds_unreached"] == 1.0
    assert out["crop_damage"] == 1.0 and out["finished"] == 1.0
    assert out["completion_time"] == 12.5
    documented = {k for k in M.ROWCROP_METRIC_INFO if "{" not in k}
    assert documented <= set(out) and set(out) - documented == {"lateral_rms_row0",
                                                                "lateral_rms_row1"}


def test_rowcrop_summary_unfinished_run_and_unreached_rows():
    out = M.rowcrop_summary(ROW[:5], LAT[:5], 40, 10, 12, 0, end_time=4.0, finished=False,
                            n_rows=3)
    assert math.isnan(out["completion_time"]) and out["finished"] == 0.0
    assert math.isnan(out["lateral_rms_row1"]) and math.isnan(out["lateral_rms_row2"])
    assert out["weeds_treated"] == pytest.approx(0.25) and out["weeds_unreached"] == 28
    headland_only = M.rowcrop_summary([-1, -1], [0.0, 0.0], 0, 0, 0, 0, 1.0, False, 1)
    assert math.isnan(headland_only["lateral_rms"]) and math.isnan(headland_only["lateral_p95"])
    assert headland_only["weeds_treated"] == 1.0  # no weeds: nothing was left untreated


def test_lateral_per_row_and_nan_mean_std():
    np.testing.assert_allclose(M.lateral_per_row(ROW, LAT, 2),
                               [np.sqrt(9e-4 / 3), 0.03])
    assert M.nan_mean_std([1.0, math.nan, 3.0]) == (2.0, 1.0)
    assert all(map(math.isnan, M.nan_mean_std([math.nan])))


@pytest.mark.parametrize("call, match", [
    (lambda: M.rowcrop_summary(ROW, LAT[:3], 1, 1, 1, 0, 1.0, True, 2), "same length"),
    (lambda: M.rowcrop_summary([-2, 0], [0, 0], 1, 1, 1, 0, 1.0, True, 2), "row must hold"),
    (lambda: M.rowcrop_summary([0.5, 0], [0, 0], 1, 1, 1, 0, 1.0, True, 2), "row must hold"),
    (lambda: M.rowcrop_summary(ROW, LAT, 10, 11, 11, 0, 1.0, True, 2), "weeds_passed <= wee"),
    (lambda: M.rowcrop_summary(ROW, LAT, 10, 5, 4, 0, 1.0, True, 2), "weeds_treated <= wee"),
    (lambda: M.rowcrop_summary(ROW, LAT, -1, 0, 0, 0, 1.0, True, 2), "weeds_total must be"),
    (lambda: M.rowcrop_summary(ROW, LAT, 1, 1, 1, 0, -1.0, True, 2), "end_time"),
    (lambda: M.rowcrop_summary(ROW, LAT, 1, 1, 1, 0, 1.0, True, 0), "n_rows"),
    (lambda: M.rowcrop_summary([], [], 1, 1, 1, 0, 1.0, True, 1), "empty"),
    (lambda: M.lateral_per_row(ROW, [np.nan] * 8, 2), "finite"),
])
def test_rowcrop_bad_input_raises(call, match):
    with pytest.raises(ValueError, match=match):
        call()
