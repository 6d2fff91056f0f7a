"""The evaluation harness (rowbot_agents.evaluation), the findings and the rowbot-compare command."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from rowbot_agents import evaluation as E
from rowbot_scripts import compare, findings

ROOT = Path(__file__).resolve().parents[1]
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class Proportional:
    """A stand-in policy: eq. 8 with unit gain, on SB3's predict protocol."""

    def __init__(self, a: float = 0.1, gain: float = 1.0) -> None:
        self.a, self.gain, self.calls = a, gain, 0

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        self.calls += 1
        obs = np.asarray(obs, dtype=np.float64)
        ex, ey, c, s = obs[:, 0], obs[:, 1], obs[:, 2], obs[:, 3]
        vx, vy = obs[:, 6] + self.gain * ex, obs[:, 7] + self.gain * ey
        return np.stack([c * vx + s * vy, (-s * vx + c * vy) / self.a], -1), state


class Zero:
    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        return np.zeros((len(obs), 2), dtype=np.float32), state


def proportional_factory(env):
    return Proportional(a=env.unwrapped.a)


def adaptive_factory(env):
    import rowbot_baselines

    return rowbot_baselines.make("adaptive_dynamic", env)


# ------------------------------------------------------------------------- harness
def test_record_comes_from_info_and_metrics_match():
    rec = E.run_episode(Proportional(), seed=3, dynamics="fast", duration=2.0, name="p")
    assert rec.steps == 40 and rec.truncated and not rec.terminated
    assert rec.time[0] == 0.0 and rec.time[-1] == pytest.approx(2.0)
    assert rec.state.shape == (41, 5) and rec.reference.shape == (41, 3, 2)
    assert np.all(rec.command[0] == 0.0) and np.any(rec.command[1:] != 0.0)
    # the error is |h_d - h| of the recorded state and reference
    np.testing.assert_allclose(rec.error, np.hypot(*(rec.reference[:, 0] - rec.state[:, :2]).T))
    assert rec.metrics["rms_error"] == pytest.approx(np.sqrt(np.mean(rec.error[1:] ** 2)))
    assert rec.dynamics == "fast" and rec.theta == (1.0, 0.4, 0.2, 1.1, 0.2, 0.9)


def test_recorded_observations_are_those_of_a_manual_rollout():
    import gymnasium as gym

    rec = E.run_episode(Proportional(), seed=5, dynamics="slow", duration=1.0, observations=True)
    assert E.run_episode(Proportional(), seed=5, duration=1.0).observation is None
    env = gym.make("RowBot/FigureEight-v0", dynamics="slow", episode_steps=20)
    obs, _ = env.reset(seed=5)
    manual, policy = [obs], Proportional()
    for _ in range(20):
        action, _ = policy.predict(obs[None])
        obs, *_ = env.step(action[0])
        manual.append(obs)
    assert rec.observation.shape == (21, 22)
    np.testing.assert_array_equal(rec.observation, np.array(manual, dtype=np.float64))


def test_same_seed_same_start_for_every_policy():
    a = E.run_episode(Proportional(), seed=7, duration=0.5)
    b = E.run_episode(Zero(), seed=7, duration=0.5)
    c = E.run_episode(Zero(), seed=8, duration=0.5)
    np.testing.assert_array_equal(a.state[0], b.state[0])
    assert not np.array_equal(a.state[0], c.state[0])


def test_failure_is_early_termination():
    rec = E.run_episode(Zero(), seed=0, dynamics="slow", name="zero")
    assert rec.terminated and rec.metrics["failed"] == 1.0
    assert rec.error[-1] > 1.0 and rec.steps < 838


def test_alone_and_inside_study_give_identical_records():
    policies = {
        "prop": proportional_factory,
        "adaptive": E.PolicySpec("adaptive", adaptive_factory,
                                 {"theta_hat": lambda p: p.theta_hat}),
    }
    study = E.evaluate(policies, ["figure_eight"], ["slow", "fast"], [0, 1], duration=4.0)
    assert [r.key for r in study][:2] == [("figure_eight", "slow", "prop")] * 2
    assert len(study) == 8
    for name, policy, recorders in (("prop", proportional_factory, None),
                                    ("adaptive", adaptive_factory,
                                     {"theta_hat": lambda p: p.theta_hat})):
        alone = E.run_episode(policy, "RowBot/FigureEight-v0", seed=1, dynamics="fast",
                              duration=4.0, recorders=recorders, name=name)
        inside = next(r for r in study if r.key == ("figure_eight", "fast", name)
                      and r.seed == 1)
        assert alone.metrics == inside.metrics
        np.testing.assert_array_equal(alone.state, inside.state)
    # the estimate was recorded at every step and moved away from theta_hat_0
    hat = inside.internals["theta_hat"]
    assert hat.shape == (inside.steps, 6)
    assert not np.allclose(hat[-1], hat[0])


def test_factory_builds_a_fresh_policy_per_run_and_objects_are_reused():
    built = []

    def factory(env):
        built.append(Proportional(a=env.unwrapped.a))
        return built[-1]

    class FromEnv(Proportional):  # a class taking the env is a factory too
        def __init__(self, env):
            super().__init__(a=env.unwrapped.a)

    shared = Proportional()
    recs = E.evaluate({"f": factory, "obj": shared, "cls": FromEnv}, dynamics=["fast"],
                      seeds=[0, 1], duration=0.5)
    assert len(built) == 2 and all(p.calls == 10 for p in built)
    assert shared.calls == 20
    assert recs[0].metrics == recs[2].metrics == recs[4].metrics  # same policy, seed 0


def test_aggregate_mean_and_std_over_seeds():
    recs = E.evaluate({"p": proportional_factory}, dynamics=["fast"], seeds=[0, 1, 2], duration=1.0)
    (row,) = E.aggregate(recs)
    values = [r.metrics["iae"] for r in recs]
    assert row["n"] == 3 and row["seeds"] == [0, 1, 2]
    assert row["iae"] == pytest.approx(np.mean(values))
    assert row["iae_std"] == pytest.approx(np.std(values)) and row["iae_std"] > 0


def test_tasks_come_from_the_registry():
    tasks = E.available_tasks()
    assert tasks["figure_eight"] == "RowBot/FigureEight-v0"
    assert E.resolve_task("RowBot/FigureEight-v0") == ("figure_eight", "RowBot/FigureEight-v0")


@pytest.mark.parametrize("call, error, match", [
    (lambda: E.run_episode(object()), TypeError, "predict"),
    (lambda: E.run_episode(lambda env: 42), TypeError, "no predict"),
    (lambda: E.run_episode(Zero(), "orchard"), ValueError, "row_crop"),
    (lambda: E.run_episode(Zero(), dynamics="medium"), ValueError, "fast"),
    (lambda: E.run_episode(Zero(), duration=-1.0), ValueError, "duration"),
    (lambda: E.run_episode(Zero(), seed=1.5), TypeError, "seed"),
    (lambda: E.evaluate({}), ValueError, "at least one policy"),
    (lambda: E.evaluate({"z": Zero()}, seeds=[]), ValueError, "one seed"),
])
def test_harness_bad_input(call, error, match):
    with pytest.raises(error, match=match):
        call()


# ------------------------------------------------------------------------ findings
def _row(dynamics, policy, settled, **extra):
    return {"dynamics": dynamics, "policy": policy, "n": 2, "settled_rms": settled,
            "rms_error": settled, "within_tol": 0.9 if settled < 0.025 else 0.1,
            "failed": 0.0, **extra}


def _rows(mrac_fast=0.005, ada_fast=0.011, theta_final=0.05, mrac_slow=0.01,
          very_slow=(0.03, 0.04), very_slow_failed=0.0):
    """A table like the paper's: MRAC best on slow, better on fast; on very_slow the
    adaptive dynamic controller ``very_slow[0]`` and MRAC ``very_slow[1]``."""
    theta = {"theta_err_start": 0.4, "theta_err_final": theta_final}
    rows = [_row("slow", "kinematic", 0.2), _row("slow", "dynamic", 0.02),
            _row("slow", "dynamic_true_theta", 0.001),
            _row("slow", "adaptive_dynamic", 0.012, **theta),
            _row("slow", "mrac", mrac_slow), _row("fast", "mrac", mrac_fast),
            _row("fast", "adaptive_dynamic", ada_fast, **theta)]
    if very_slow is not None:
        rows += [{**_row("very_slow", "adaptive_dynamic", very_slow[0], **theta),
                  "failed": very_slow_failed},
                 {**_row("very_slow", "mrac", very_slow[1]), "failed": very_slow_failed}]
    return rows


def test_findings_all_reproduced_on_a_paper_like_table():
    found = findings.check_findings(_rows(), compare.ROLES)
    assert [f.number for f in found] == [1, 2, 3, 4, 5, 6]
    assert [f.status for f in found] == [findings.REPRODUCED] * 6
    assert "(b) very_slow" in found[5].evidence


def test_findings_not_reproduced_and_not_checked():
    found = findings.check_findings(_rows(mrac_fast=0.029, mrac_slow=0.03, theta_final=0.3),
                                    compare.ROLES)
    assert found[3].status == findings.PARTLY and "x0.97" in found[3].evidence
    both_off = findings.check_findings(_rows(mrac_fast=0.029, mrac_slow=0.03, ada_fast=0.002),
                                       compare.ROLES)
    assert both_off[3].status == findings.NOT_REPRODUCED
    assert found[4].status == findings.NOT_REPRODUCED
    one_failure = _rows()
    one_failure[1] = {**one_failure[1], "failed": 0.5, "settled_rms_median": 0.01}
    assert findings.check_findings(one_failure, compare.ROLES)[1].status == findings.PARTLY
    partial = findings.check_findings([r for r in _rows() if r["policy"] != "mrac"],
                                      compare.ROLES)
    assert partial[3].status == findings.NOT_CHECKED and "mrac" in partial[3].evidence
    assert partial[5].status == findings.NOT_CHECKED
    assert partial[0].status == findings.REPRODUCED


def test_finding_6_the_conclusion():
    """MRAC behind the dynamic controllers on slow: half (a) fails (this is the study's
    case); the known-model reference does not count among the paper's controllers; a
    very_slow preset where the controllers fail from most starts is not used, nor a
    missing one: half (b) falls back to slow and says so."""
    behind = findings.check_findings(_rows(mrac_slow=0.03), compare.ROLES)[5]
    assert behind.status == findings.PARTLY and "best is adaptive_dynamic" in behind.evidence
    reference_best = findings.check_findings(_rows(mrac_slow=0.002), compare.ROLES)[5]
    assert reference_best.status == findings.REPRODUCED  # 0.001 m is the known model
    failing = findings.check_findings(_rows(very_slow_failed=1.0), compare.ROLES)[5]
    assert "not checked on very_slow: MRAC 2/2 failed" in failing.evidence
    assert "(b) slow: adaptive dynamic 1.20 cm" in failing.evidence
    missing = findings.check_findings(_rows(very_slow=None), compare.ROLES)[5]
    assert "very_slow not in the study" in missing.evidence
    worse = findings.check_findings(_rows(very_slow=(0.05, 0.04), mrac_slow=0.03),
                                    compare.ROLES)[5]
    assert worse.status == findings.NOT_REPRODUCED


# ------------------------------------------------------------------------- command
BASELINES_ONLY = ("--controllers", "kinematic", "dynamic", "dynamic_true_theta",
                  "adaptive_dynamic", "mrac", "pure_pursuit")
"""The paper's controllers only (the shipped agents are tested in test_agents.py)."""


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    assert compare.main(["--quick", "--out", str(out), "--no-progress", *BASELINES_ONLY]) == 0
    return out


FIGURES = ("fig5_figure_eight.png", "fig6_figure_eight.png", "fig7_figure_eight.png",
           "fig8_figure_eight.png", "field_row_crop.png", "lateral_row_crop.png")


def test_quick_writes_every_figure_as_a_valid_png(quick):
    import matplotlib.image

    for name in FIGURES:
        data = (quick / name).read_bytes()
        assert data[:8] == PNG_SIGNATURE, name
        assert len(data) > 20_000, name
        image = matplotlib.image.imread(quick / name)
        assert image.ndim == 3 and image.shape[0] > 300 and image.shape[1] > 500
        assert image[..., :3].std() > 0.05, f"{name} is blank"


def test_quick_writes_tables_and_findings(quick, capsys):
    table = (quick / "table.md").read_text()
    for label in ("kinematic", "dynamic (θ̂0)", "dynamic (true θ)", "adaptive dynamic", "MRAC",
                  "pure pursuit"):
        assert table.count(f"| {label} |") >= 3, label  # figure eight x 2 + row crop
    assert "## Findings" in table and table.count("**") >= 18
    assert "Learned agents: " in table
    assert ("| treated [%] | missed | of which not reached | lateral RMS [cm] | lateral p95 "
            "[cm] |") in table
    data = json.loads((quick / "results.json").read_text())
    n_ctrl = len(data["settings"]["controllers"])
    assert n_ctrl == len(BASELINES_ONLY) - 1 == 6 and set(BASELINES_ONLY[1:]) < set(compare.BASELINES)
    # figure eight: 2 dynamics x 2 seeds of 10 s; row crop: slow x seed 0, the whole
    # quick field
    plans = data["settings"]["plans"]
    assert plans["figure_eight"]["seeds"] == [0, 1] and plans["figure_eight"]["duration"] == 10
    assert plans["row_crop"] == {"dynamics": ["slow"], "seeds": [0], "duration": None,
                                 "env_kwargs": {"field": compare.QUICK_FIELD}}
    assert len(data["rows"]) == 3 * n_ctrl and len(data["runs"]) == 5 * n_ctrl
    assert len(data["findings"]["figure_eight"]) == 6
    assert [f["number"] for f in data["findings"]["row_crop"]] == [7, 8, 9]
    crop = [r for r in data["runs"] if r["task"] == "row_crop"]
    assert all(r["finished"] == 1.0 and r["failed"] == 0.0 and r["terminated"] for r in crop)
    assert all(r["completion_time"] == pytest.approx(r["duration_s"]) for r in crop)
    csv_lines = (quick / "table.csv").read_text().splitlines()
    assert len(csv_lines) == 1 + 3 * n_ctrl and "rms_error_std" in csv_lines[0]
    assert "lateral_p95_std" in csv_lines[0] and "lateral_rms_row1" in csv_lines[0]


def test_quick_is_deterministic(quick, tmp_path):
    assert compare.main(["--quick", "--out", str(tmp_path), "--no-progress",
                         *BASELINES_ONLY]) == 0
    for name in ("table.md", "table.csv", "runs.csv", "results.json", *FIGURES):
        assert (tmp_path / name).read_bytes() == (quick / name).read_bytes(), name


@pytest.mark.parametrize("argv, match", [
    (["--controllers", "kinematic", "pid"], ("unknown controllers 'pid'; valid controllers: "
                                            "kinematic, dynamic, dynamic_true_theta")),
    (["--tasks", "orchard"], "unknown task 'orchard'; valid tasks: ['figure_eight', 'row_crop']"),
    (["--dynamics", "medium"], "unknown dynamics 'medium'"),
    (["--duration", "0"], "--duration must be a number of seconds from 1 to 3600, got 0.0"),
    (["--seeds", "x"], "invalid int value"),
])
def test_bad_arguments_exit_with_a_clear_message(argv, match, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        compare.main(argv + ["--out", str(tmp_path)])
    assert exc.value.code == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "table.md").exists()


def test_learned_agents_are_discovered_from_the_registry(monkeypatch, tmp_path, capsys):
    fake = types.ModuleType("rowbot_agents.pretrained")
    fake.available = lambda: {"zero_agent": lambda env: Zero()}
    monkeypatch.setitem(sys.modules, "rowbot_agents.pretrained", fake)
    assert compare.main(["--controllers", "zero_agent", "kinematic", "--dynamics", "fast",
                         "--seeds", "0", "--duration", "1", "--out", str(tmp_path),
                         "--no-progress", "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "Learned agents: zero_agent" in out and "| zero_agent |" in out
    assert "not checked" in out.lower()  # the findings need controllers not run


@pytest.mark.parametrize("launcher", [["-m", "rowbot_scripts.compare"], ["scripts/compare.py"]])
def test_help_from_both_launchers(launcher):
    out = subprocess.run([sys.executable, *launcher, "--help"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    for option in ("--quick", "--out", "--controllers", "--tasks", "--dynamics", "--seeds",
                   "--duration"):
        assert option in out
    assert "dynamic_true_theta" in out and "figure_eight" in out


def test_very_slow_is_left_out_of_the_findings_because_the_defaults_fail_there():
    """scripts/findings.py VERY_SLOW: the figure eight needs up to 1.31 rad/s² of yaw
    acceleration (true-θ dynamic controller, no cap, second half of seed 0), above
    very_slow's 0.8725 rad/s², and with the default gains (tuned on slow) MRAC and the
    adaptive dynamic controller lose the reference from every start there (10/10 of seeds
    0-9, measured; here seeds 0-1)."""
    import rowbot_baselines

    known = E.run_episode(lambda env: rowbot_baselines.make("dynamic", env,
                                                     theta_hat=env.unwrapped.config["theta"]),
                          seed=0, dynamics="paper")
    half = len(known.state) // 2
    yaw_acc = np.abs(np.diff(known.state[half:, 4])) / known.dt
    assert yaw_acc.max() > 1.2 > 0.8725  # measured 1.31 rad/s²
    records = E.evaluate({n: (lambda env, n=n: rowbot_baselines.make(n, env))
                          for n in ("mrac", "adaptive_dynamic")}, dynamics=["very_slow"],
                         seeds=[0, 1])
    assert all(r.terminated for r in records)
    found = findings.check_findings(E.aggregate(records), compare.ROLES)[5]
    assert found.status == findings.NOT_CHECKED  # no slow rows: nothing to fall back on


def _settled(name, dynamics, theta="paper", duration=None, **gains):
    """Settled RMS [m] of baseline ``name`` from the study's start of seed 0."""
    import rowbot_baselines

    return E.run_episode(lambda env: rowbot_baselines.make(name, env, **gains), seed=0,
                         dynamics=dynamics, duration=duration,
                         env_kwargs={"theta": theta}).metrics["settled_rms"]


def test_finding_1_explanation_the_robots_own_lag_not_the_cap():
    """Finding 1: the kinematic controller's 13.9 cm is not the cap's doing (13.2 cm with
    no cap) but the robot's lag θ1/θ4, θ2/θ6, which eq. 8 ignores: a robot with ten times
    smaller θ1, θ2, θ3, θ5 (same damping) settles at 2.9 cm (measured)."""
    slow, free = _settled("kinematic", "slow"), _settled("kinematic", "paper")
    assert abs(slow / free - 1.0) < 0.1  # 13.94 vs 13.19 cm
    quick_robot = _settled("kinematic", "paper", theta=(0.1, 0.04, 0.02, 1.1, 0.02, 0.9))
    assert quick_robot < 0.3 * free  # 2.93 cm


def test_finding_2_explanation_the_wrong_theta_3_not_the_cap():
    """Finding 2: the dynamic controller's 0.55 cm with θ̂0 is the same with no cap, and
    it comes from θ̂3 = 0 against θ3 = 0.2 (the θ3 ω² term of eq. 1): with only θ̂3 wrong
    it is 0.56 cm, with only θ̂2 wrong (1 against 0.4, the largest relative error of θ̂0)
    0.12 cm (measured, slow)."""
    theta = [1.0, 0.4, 0.2, 1.1, 0.2, 0.9]
    slow, free = _settled("dynamic", "slow"), _settled("dynamic", "paper")
    assert abs(slow / free - 1.0) < 0.05  # 0.55 vs 0.55 cm
    only_3 = _settled("dynamic", "slow", theta_hat=[*theta[:2], 0.0, *theta[3:]])
    only_2 = _settled("dynamic", "slow", theta_hat=[theta[0], 1.0, *theta[2:]])
    assert abs(only_3 / slow - 1.0) < 0.1 and only_2 < 0.3 * slow  # 0.56, 0.12 cm


def test_finding_3_explanation_the_saturated_start_biases_theta_hat_on_slow():
    """Finding 3: the adaptive dynamic controller settles at 0.12 cm on slow but 0.03 cm
    on fast after two laps because the saturated start biases θ̂ on slow (θ̂1 overshoots
    to 1.38 against 1.09 on fast); after ten laps it is 0.03 cm on slow too (measured)."""
    import rowbot_baselines

    runs = {d: E.run_episode(lambda env: rowbot_baselines.make("adaptive_dynamic", env), seed=0,
                             dynamics=d, recorders={"theta_hat": lambda p: p.theta_hat})
            for d in ("slow", "fast")}
    slow, fast = (runs[d].metrics["settled_rms"] for d in ("slow", "fast"))
    assert slow > 2.5 * fast  # 0.119 vs 0.031 cm
    peak = {d: r.internals["theta_hat"][:, 0].max() for d, r in runs.items()}
    assert peak["slow"] > 1.3 > 1.1 > peak["fast"]  # 1.38 vs 1.09
    assert _settled("adaptive_dynamic", "slow", duration=209.4) < 0.5 * slow  # 0.034 cm


@pytest.mark.parametrize("argv, match", [
    (["--delay", "-1"], "--delay must be an integer from 0 to 40 control periods"),
    (["--disturbance", "0", "0", "1", "0", "0"], "the third, δ on ψ̇, is 0 in eq. 3"),
    (["--disturbance", "0", "0"], "expected 5 arguments"),
])
def test_bad_realism_arguments(argv, match, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        compare.main(argv + ["--out", str(tmp_path)])
    assert exc.value.code == 2 and match in capsys.readouterr().err


def test_disturbance_and_delay_reach_every_run(tmp_path):
    assert compare.main(["--controllers", "kinematic", "--dynamics", "fast", "--seeds", "0",
                         "--duration", "1", "--delay", "2", "--disturbance", "0.01", "0", "0",
                         "0", "0", "--out", str(tmp_path), "--no-progress",
                         "--no-figures"]) == 0
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["settings"]["delay"] == 2 and data["settings"]["disturbance"][0] == 0.01
    report = (tmp_path / "table.md").read_text()
    assert "actuator delay 2 period(s)" in report
    # RowCrop-v0 takes the disturbance too (its realities add to it)
    crop = [r for r in data["runs"] if r["task"] == "row_crop"]
    assert crop and compare.StudySettings(
        tasks=["row_crop"], controllers=[], dynamics=[], seeds=[], duration=None,
        tolerance=0.025, out="", figures=False, quick=False,
        disturbance=(0.01, 0, 0, 0, 0)).env_kwargs("row_crop")["disturbance"][0] == 0.01


def test_figures_show_what_the_findings_rest_on(monkeypatch, tmp_path):
    """Fig. 8: log error axes, panels lettered as the paper's; Fig. 6: units on every θ
    axis; Fig. 5: eq. 42 lines; Fig. 7: the start transient's note."""
    import matplotlib.pyplot as plt

    from rowbot_scripts import figures

    seen = {}

    def keep(fig, path):
        seen[Path(path).name] = fig
        return path

    monkeypatch.setattr(figures, "_save", keep)
    monkeypatch.setattr(plt, "close", lambda *a, **k: None)
    specs = {n: compare.BASELINES[n].spec() for n in compare.BASELINES}
    records = E.evaluate(specs, dynamics=["slow", "fast"], seeds=[0], duration=2.0)
    settings = compare.StudySettings(tasks=["figure_eight"], controllers=list(specs),
                                dynamics=["slow", "fast"], seeds=[0], duration=2.0,
                                tolerance=0.025, out=str(tmp_path), figures=True, quick=True)
    labels = {n: c.label for n, c in compare.BASELINES.items()}
    compare.write_figures(records, settings, labels, tmp_path)
    fig8 = seen["fig8_figure_eight.png"]
    titles = [ax.get_title() for ax in fig8.axes]
    for letter, who in zip("abcdefgh", ["kinematic", "dynamic (θ̂0)", "adaptive dynamic",
                                          "MRAC"] * 2):
        assert any(t.startswith(f"({letter}) {who}") for t in titles), letter
    errors = [ax for ax in fig8.axes if "error" in ax.get_title()]
    assert len(errors) == len(compare.BASELINES) and all(ax.get_yscale() == "log" for ax in errors)
    # laid out for a page: at most 4 panels a row, shared axes, the floor below every error
    assert fig8.get_figwidth() * fig8.dpi <= 1000
    assert len({round(ax.get_position().x0, 3) for ax in errors}) <= figures.FIG8_COLUMNS
    assert len({ax.get_ylim() for ax in errors}) == 1
    smallest = min(100 * float(np.min(r.error)) for r in records)
    assert errors[0].get_ylim()[0] <= smallest
    paths = [ax for ax in fig8.axes if ax not in errors and ax.get_visible()]
    assert len({(ax.get_xlim(), ax.get_ylim()) for ax in paths}) == 1
    assert not any("–" in t for t in titles)
    labels6 = [ax.get_ylabel() for ax in seen["fig6_figure_eight.png"].axes]
    assert labels6 == ["θ1 [s]", "θ2 [s]", "θ3 [s·m/rad²]", "θ4 [-]", "θ5 [s/m]", "θ6 [-]"]
    fig5 = seen["fig5_figure_eight.png"]
    assert all(any(line.get_label().startswith("eq. 42: true θ") for line in ax.lines)
               for ax in fig5.axes)
    for ax in fig5.axes:  # the axes fit the gains; eq. 42 outside them is an arrow
        gains = np.concatenate([line.get_ydata() for line in ax.lines
                                if not line.get_label().startswith("eq. 42")])
        low, high = ax.get_ylim()
        assert high - low < 3 * np.ptp(gains) + 0.5
        assert all(t.get_text().startswith("eq. 42: ") for t in ax.texts)
    assert all("[-]" not in ax.get_ylabel() for ax in fig5.axes)
    texts = " ".join(t.get_text() for t in seen["fig7_figure_eight.png"].texts)
    assert "θ̂2 = 1 against θ2 = 0.4" in texts and "saturated" in texts
    plt.close("all")


# ------------------------------------------------------------------------ row crop
QUICK_FIELD = {"field": compare.QUICK_FIELD}


def _baseline_factory(name):
    import rowbot_baselines

    return lambda env: rowbot_baselines.make(name, env)


def test_row_crop_run_goes_to_the_routes_end_and_records_what_the_figures_need():
    rec = E.run_episode(_baseline_factory("dynamic"), "row_crop", seed=0, env_kwargs=QUICK_FIELD)
    data = rec.task_data
    assert rec.terminated and not rec.truncated
    assert rec.time[-1] >= data["route_end_s"] > rec.time[-2]  # terminated at the route's end
    assert rec.metrics["finished"] == 1.0 and rec.metrics["failed"] == 0.0
    assert rec.metrics["completion_time"] == pytest.approx(rec.time[-1])
    assert data["row"].shape == data["lateral_error"].shape == (rec.steps + 1,)
    assert data["row"].dtype == np.int8 and set(np.unique(data["row"])) == {-1, 0, 1}
    n = len(data["weeds_xy"])
    assert n > 0 and data["weeds_treated"].shape == data["weeds_passed"].shape == (n,)
    assert rec.metrics["weeds_treated"] == pytest.approx(data["weeds_treated"].mean())
    assert rec.metrics["weeds_missed"] == np.sum(~data["weeds_treated"])
    assert rec.metrics["weeds_unreached"] == np.sum(~data["weeds_passed"])
    assert data["row_lines"].shape == (2, 2, 2)
    inside = data["row"][1:] >= 0
    assert rec.metrics["lateral_rms"] == pytest.approx(
        np.sqrt(np.mean(data["lateral_error"][1:][inside] ** 2)))
    # the true θ at the end: the tank has emptied (θ1 falls with the mass, eq. 2)
    assert data["theta_end"][0] < rec.theta[0]
    figure_eight = E.run_episode(_baseline_factory("dynamic"), seed=0, duration=1.0)
    assert figure_eight.task_data == {} and "finished" not in figure_eight.metrics


def test_row_crop_run_cut_short_is_not_finished_nor_failed_and_aggregates():
    recs = E.evaluate({"d": _baseline_factory("dynamic")}, ["row_crop"], ["slow"], [0, 1],
                      duration=2.0, env_kwargs=QUICK_FIELD)
    assert all(r.truncated and r.metrics["finished"] == 0.0 and r.metrics["failed"] == 0.0
               for r in recs)
    assert all(math.isnan(r.metrics["completion_time"]) for r in recs)
    (row,) = E.aggregate(recs)
    assert math.isnan(row["completion_time"]) and row["finished"] == 0.0
    assert compare._json_safe({"a": [math.nan, 1.0]}) == {"a": [None, 1.0]}
    assert E.finished_at_route_end(30.0, 0.01, 30.0, 1.0)
    assert not E.finished_at_route_end(29.9, 0.01, 30.0, 1.0)
    assert not E.finished_at_route_end(30.0, 1.5, 30.0, 1.0)  # the error limit, not the end


def test_default_plans_run_every_baseline_on_both_tasks():
    settings, _ = compare.parse_settings(["--out", "x"], compare.BASELINES)
    assert settings.tasks == ["figure_eight", "row_crop"]
    assert "pure_pursuit" in settings.controllers
    assert settings.plan("figure_eight") == compare.TaskPlan(("slow", "fast"), tuple(range(10)))
    assert settings.plan("row_crop") == compare.TaskPlan(("slow",), compare.ROWCROP_SEEDS)
    assert settings.env_kwargs("row_crop") == {}  # the default field and realities
    explicit, _ = compare.parse_settings(["--seeds", "3", "--dynamics", "fast", "--duration",
                                          "5", "--out", "x"], compare.BASELINES)
    assert all(explicit.plan(t) == compare.TaskPlan(("fast",), (3,), 5.0) for t in
               explicit.tasks)
    quick, _ = compare.parse_settings(["--quick", "--out", "x"], compare.BASELINES)
    assert quick.env_kwargs("row_crop") == {"field": compare.QUICK_FIELD}


def _crop_row(policy, treated=1.0, finished=1.0, rows=(0.010, 0.010, 0.010, 0.010), n=2):
    out = {"task": "row_crop", "dynamics": "slow", "policy": policy, "n": n,
           "weeds_treated": treated, "weeds_treated_std": 0.0, "weeds_missed": 0.0,
           "lateral_rms": float(np.sqrt(np.mean(np.square(rows)))), "finished": finished,
           "failed": 0.0}
    out.update({f"lateral_rms_row{i}": v for i, v in enumerate(rows)})
    return out


def _crop_rows(**changes):
    names = ("kinematic", "dynamic", "dynamic_true_theta", "adaptive_dynamic", "mrac",
             "pure_pursuit")
    return [_crop_row(n, **changes.get(n, {})) for n in names]


def test_rowcrop_findings_met_and_not_met():
    found = findings.check_task_findings("row_crop", _crop_rows(), compare.ROLES)
    assert [f.number for f in found] == [7, 8, 9]
    assert found[0].status == found[1].status == findings.MET
    one_short = _crop_rows(mrac={"finished": 0.5})
    f7 = findings.check_rowcrop_findings(one_short, compare.ROLES)[0]
    assert f7.status == findings.NOT_MET and "mrac (slow) 1/2" in f7.evidence
    low = _crop_rows(**{n: {"treated": 0.98} for n in ("kinematic", "dynamic",
                                                          "dynamic_true_theta",
                                                          "adaptive_dynamic", "mrac",
                                                          "pure_pursuit")})
    f8 = findings.check_rowcrop_findings(low, compare.ROLES)[1]
    assert f8.status == findings.NOT_MET and "switch the realities off" in f8.evidence
    # an unfinished run's weeds do not make it the best
    unfinished_best = _crop_rows(kinematic={"treated": 1.0, "finished": 0.5},
                                 dynamic={"treated": 0.995})
    f8 = findings.check_rowcrop_findings(unfinished_best, compare.ROLES)[1]
    assert "best dynamic" in f8.evidence
    missing = findings.check_rowcrop_findings(_crop_rows()[:3], compare.ROLES)
    assert missing[0].status == findings.NOT_CHECKED and "mrac" in missing[0].evidence
    assert missing[2].status == findings.NOT_CHECKED
    # the figure eight keeps the paper's six
    assert len(findings.check_task_findings("figure_eight", _rows(), compare.ROLES)) == 6


@pytest.mark.parametrize("dyn_rows, ada_rows, status", [
    ((0.010, 0.011, 0.012, 0.015), (0.010, 0.010, 0.010, 0.010), findings.REPRODUCED),
    ((0.010, 0.011, 0.012, 0.015), (0.010, 0.011, 0.012, 0.014), findings.PARTLY),
    ((0.010, 0.010, 0.010, 0.011), (0.010, 0.010, 0.010, 0.010), findings.NOT_REPRODUCED),
    ((0.010, 0.010, 0.010, 0.010), (0.010, 0.010, 0.010, 0.020), findings.NOT_REPRODUCED),
])
def test_finding_9_verdicts(dyn_rows, ada_rows, status):
    rows = _crop_rows(dynamic={"rows": dyn_rows}, adaptive_dynamic={"rows": ada_rows})
    f9 = findings.check_rowcrop_findings(rows, compare.ROLES)[2]
    assert f9.status == status
    assert ("does not grow" in f9.evidence) == (status == findings.NOT_REPRODUCED)
    one_row = _crop_rows(dynamic={"rows": (0.01,)}, adaptive_dynamic={"rows": (0.01,)})
    assert findings.check_rowcrop_findings(one_row, compare.ROLES)[2].status == \
        findings.NOT_CHECKED


REALITIES_OFF = {"drift_u_std": 0.0, "drift_omega_std": 0.0, "slip_std": 0.0,
                 "bump_rate_hz": 0.0, "gnss_position_std": 0.0, "gnss_heading_std": 0.0}


def _row_rms(name, **env):
    """Per-row lateral RMS [m] of baseline ``name`` over the default field, seed 0."""
    rec = E.run_episode(_baseline_factory(name), "row_crop", seed=0, env_kwargs=env)
    assert rec.metrics["finished"] == 1.0
    return np.array([rec.metrics[f"lateral_rms_row{i}"] for i in range(4)])


def test_finding_9_explanation_the_tank_hardly_reaches_the_lateral_error():
    """Finding 9: with every reality off but the tank (30 kg of 150 kg used over the
    field), the dynamic controller with the fixed θ̂0 stays within 0.1 mm of the row
    centre in every row (measured 0.001-0.025 mm): on straight rows at the working speed
    the mass-dependent terms of eq. 1 are about zero. With all the default realities the
    tank changes its last row's lateral RMS by under 5 % (measured 0.90 vs 0.91 cm), far
    below the 1 cm the drift, slip and GNSS errors give."""
    tank_only = _row_rms("dynamic", **REALITIES_OFF)
    assert np.all(tank_only < 1e-4)
    with_tank, without = _row_rms("dynamic"), _row_rms("dynamic", tank_kg=0.0)
    assert np.all(with_tank > 30 * tank_only.max())  # the realities dominate
    assert abs(with_tank[-1] / without[-1] - 1.0) < 0.05


def test_finding_9_explanation_both_controllers_see_the_same_noise():
    """Finding 9: under the default realities the adaptive and the fixed-θ̂ dynamic
    controllers' lateral errors coincide row by row (measured within 1 %): the error is the
    drift's, the slip's and the GNSS errors', which adaptation of θ cannot remove."""
    fixed, adaptive = _row_rms("dynamic"), _row_rms("adaptive_dynamic")
    np.testing.assert_allclose(adaptive, fixed, rtol=0.03)


def test_row_crop_figures_label_every_panel_and_name_hidden_curves(monkeypatch, tmp_path):
    """The field figure: one lettered panel per controller with its missed weeds, axes in
    metres; the lateral-error figure: one panel per row, units on both axes, and a note
    naming the curves that coincide (hide each other)."""
    import matplotlib.pyplot as plt

    from rowbot_scripts import figures_rowcrop

    seen = {}
    monkeypatch.setattr(figures_rowcrop, "_save", lambda fig, path: seen.setdefault(
        Path(path).name, fig) and path)
    names = ("kinematic", "dynamic", "adaptive_dynamic")
    specs = {n: compare.BASELINES[n].spec() for n in names}
    records = E.evaluate(specs, ["row_crop"], ["slow"], [0], env_kwargs=QUICK_FIELD)
    labels = {n: compare.BASELINES[n].label for n in names}
    figures_rowcrop.write(records, labels, tmp_path)
    field = seen["field_row_crop.png"]
    titles = [ax.get_title(loc="left") for ax in field.axes]
    for letter, rec in zip("abc", records):
        missed = int(np.sum(~rec.task_data["weeds_treated"]))
        assert titles["abc".index(letter)].startswith(
            f"({letter}) {labels[rec.policy]}: {missed} of ")
    assert all(ax.get_ylabel() == "y [m]" for ax in field.axes)
    assert field.axes[-1].get_xlabel() == "x [m]"
    # every panel's path in the legend's colour (one controller per panel)
    legend_path = next(h for h, t in zip(*field.axes[0].get_legend_handles_labels())
                       if t == "path of h")
    assert all(line.get_color() == legend_path.get_color() for ax in field.axes
               for line in ax.lines if line.get_label() == "path of h")
    assert "tab:olive" not in figures_rowcrop.COLORS
    lateral = seen["lateral_row_crop.png"]
    visible = [ax for ax in lateral.axes if ax.get_visible()]
    assert [ax.get_title(loc="left")[:10] for ax in visible] == ["(a) row 0 ", "(b) row 1 "]
    assert all(ax.get_ylabel() == "lateral error [cm]" and "[m]" in ax.get_xlabel()
               for ax in visible)
    assert len(lateral.legends) == 1 and not any(ax.get_legend() for ax in lateral.axes)
    note = lateral._suptitle.get_text().replace("\n", " ")
    same = figures_rowcrop.coinciding(figures_rowcrop.chosen_runs(records), labels)
    assert ("dynamic (θ̂0) and adaptive dynamic" in note) == any(
        {a, b} == {"dynamic (θ̂0)", "adaptive dynamic"} for a, b, _ in same)
    assert same and all(d < figures_rowcrop.COINCIDE_CM for *_, d in same)
    plt.close("all")


def test_kinematic_misses_explanation_its_lateral_error_passes_the_margin():
    """docs/study.md (finding 8), row crop: the kinematic controller's untreated weeds are
    weeds its array passed (none is left unreached: the nozzles spray where the robot is, so its
    lag behind the route costs nothing at the row ends) but off by more than the margin:
    its lateral error's 95th percentile passes the ±2.5 cm margin (array half-width 7.5
    cm less the weed band's 5 cm). A wider array treats them all: the misses are lateral."""
    rec = E.run_episode(_baseline_factory("kinematic"), "row_crop", seed=1)
    data = rec.task_data
    untreated = ~data["weeds_treated"]
    assert untreated.sum() > 0 and np.all(data["weeds_passed"])  # missed, none unreached
    assert rec.metrics["lateral_p95"] > 0.025
    wide = E.run_episode(_baseline_factory("kinematic"), "row_crop", seed=1,
                         env_kwargs={"nozzle_width": 0.25})
    assert np.all(wide.task_data["weeds_treated"])

