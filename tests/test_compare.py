"""The evaluation harness (agents.evaluation), the findings and the rowbot-compare command."""

from __future__ import annotations

import json
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from agents import evaluation as E
from scripts import compare, findings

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
    import baselines

    return baselines.make("adaptive_dynamic", env)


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
    env = gym.make("RowBot/FigureEight-v0", dynamics="slow", max_episode_steps=20)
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
    (lambda: E.run_episode(Zero(), "row_crop"), ValueError, "figure_eight"),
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


def _rows(mrac_fast=0.01, ada_fast=0.011, theta_final=0.05):
    theta = {"theta_err_start": 0.4, "theta_err_final": theta_final}
    return [_row("slow", "kinematic", 0.2), _row("slow", "dynamic", 0.02),
            _row("slow", "dynamic_true_theta", 0.01), _row("slow", "adaptive_dynamic", 0.012,
                                                           **theta),
            _row("slow", "mrac", 0.03), _row("fast", "mrac", mrac_fast),
            _row("fast", "adaptive_dynamic", ada_fast, **theta)]


def test_findings_all_reproduced_on_a_paper_like_table():
    found = findings.check_findings(_rows(), compare.ROLES)
    assert [f.status for f in found] == [findings.REPRODUCED] * 5


def test_findings_not_reproduced_and_not_checked():
    found = findings.check_findings(_rows(mrac_fast=0.029, theta_final=0.3), compare.ROLES)
    assert found[3].status == findings.PARTLY and "x0.97" in found[3].evidence
    both_off = findings.check_findings(_rows(mrac_fast=0.029, ada_fast=0.002), compare.ROLES)
    assert both_off[3].status == findings.NOT_REPRODUCED
    assert found[4].status == findings.NOT_REPRODUCED
    one_failure = _rows()
    one_failure[1] = {**one_failure[1], "failed": 0.5, "settled_rms_median": 0.01}
    assert findings.check_findings(one_failure, compare.ROLES)[1].status == findings.PARTLY
    partial = findings.check_findings([r for r in _rows() if r["policy"] != "mrac"],
                                      compare.ROLES)
    assert partial[3].status == findings.NOT_CHECKED and "mrac" in partial[3].evidence
    assert partial[0].status == findings.REPRODUCED


# ------------------------------------------------------------------------- command
BASELINES_ONLY = ("--controllers", "kinematic", "dynamic", "dynamic_true_theta",
                  "adaptive_dynamic", "mrac")
"""The paper's controllers only (the shipped agents are tested in test_agents.py)."""


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    assert compare.main(["--quick", "--out", str(out), "--no-progress", *BASELINES_ONLY]) == 0
    return out


FIGURES = ("fig5_figure_eight.png", "fig6_figure_eight.png", "fig7_figure_eight.png",
           "fig8_figure_eight.png")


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
    for label in ("kinematic", "dynamic (θ̂0)", "dynamic (true θ)", "adaptive dynamic", "MRAC"):
        assert f"| {label} |" in table
    assert "## Findings" in table and table.count("**") >= 10
    assert "Learned agents: " in table
    data = json.loads((quick / "results.json").read_text())
    assert len(data["rows"]) == 10 and len(data["runs"]) == 20
    assert data["settings"]["seeds"] == [0, 1] and data["settings"]["duration"] == 10.0
    assert len(data["findings"]["figure_eight"]) == 5
    csv_lines = (quick / "table.csv").read_text().splitlines()
    assert len(csv_lines) == 11 and "rms_error_std" in csv_lines[0]


def test_quick_is_deterministic(quick, tmp_path):
    assert compare.main(["--quick", "--out", str(tmp_path), "--no-progress",
                         *BASELINES_ONLY]) == 0
    for name in ("table.md", "table.csv", "runs.csv", "results.json", *FIGURES):
        assert (tmp_path / name).read_bytes() == (quick / name).read_bytes(), name


@pytest.mark.parametrize("argv, match", [
    (["--controllers", "kinematic", "pid"], ("unknown controllers 'pid'; valid controllers: "
                                            "kinematic, dynamic, dynamic_true_theta")),
    (["--tasks", "row_crop"], "unknown task 'row_crop'; valid tasks: ['figure_eight']"),
    (["--dynamics", "medium"], "unknown dynamics 'medium'"),
    (["--duration", "0"], "--duration must be a positive"),
    (["--seeds", "x"], "invalid int value"),
])
def test_bad_arguments_exit_with_a_clear_message(argv, match, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        compare.main(argv + ["--out", str(tmp_path)])
    assert exc.value.code == 2
    assert match in capsys.readouterr().err
    assert not (tmp_path / "table.md").exists()


def test_learned_agents_are_discovered_from_the_registry(monkeypatch, tmp_path, capsys):
    fake = types.ModuleType("agents.pretrained")
    fake.available = lambda: {"zero_agent": lambda env: Zero()}
    monkeypatch.setitem(sys.modules, "agents.pretrained", fake)
    assert compare.main(["--controllers", "zero_agent", "kinematic", "--dynamics", "fast",
                         "--seeds", "0", "--duration", "1", "--out", str(tmp_path),
                         "--no-progress", "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "Learned agents: zero_agent" in out and "| zero_agent |" in out
    assert "not checked" in out.lower()  # the findings need controllers not run


@pytest.mark.parametrize("launcher", [["-m", "scripts.compare"], ["scripts/compare.py"]])
def test_help_from_both_launchers(launcher):
    out = subprocess.run([sys.executable, *launcher, "--help"], cwd=ROOT, capture_output=True,
                         text=True, check=True).stdout
    for option in ("--quick", "--out", "--controllers", "--tasks", "--dynamics", "--seeds",
                   "--duration"):
        assert option in out
    assert "dynamic_true_theta" in out and "figure_eight" in out
