"""The NMPC on the known model (``rowbot_baselines.make("nmpc", env)``) and the adaptive
NMPC on theta_hat (``make("adaptive_nmpc", env)``): short figure-eight runs with the slow
acceleration limits, the constraints honoured, the vector protocol. Measured values
next to each threshold (whole runs: docs/controllers.md, section "The limit")."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("casadi")

import rowbot_baselines  # noqa: E402
import rowbot_env  # noqa: E402
from rowbot_agents.evaluation import run_episode  # noqa: E402


def test_the_known_model_nmpc_settles_far_below_the_dynamic_controller():
    out = run_episode(lambda env: rowbot_baselines.make("nmpc", env), seed=0, dynamics="slow",
                      duration=20.0)
    dyn = run_episode(lambda env: rowbot_baselines.make("dynamic", env, theta_hat="paper"),
                      seed=0, dynamics="slow", duration=20.0)
    assert not out.terminated
    tail, tail_dyn = np.abs(out.error[-100:]).max(), np.abs(dyn.error[-100:]).max()
    assert tail < 1e-4  # measured 12 um
    assert tail < 0.1 * tail_dyn  # the dynamic controller with the true theta: 0.54 mm
    # the acceleration constraints hold (measured max |u_dot| 0.3 m/s^2: at the limit)
    acc = np.diff(out.state[:, 3]) / 0.05
    assert np.max(np.abs(acc)) <= 0.3 + 1e-6


def test_the_gauss_newton_sqp_reaches_ipopts_solutions():
    """The default solver (SQP, Gauss-Newton Hessian, 3 iterations) against IPOPT (exact
    Hessian, to convergence): the same run to within 1 mm at every step (measured 0.2 mm
    at most, in the start transient) and the same settled error."""
    runs = [run_episode(lambda env, g=g: rowbot_baselines.make("nmpc", env, **g), seed=1,
                        dynamics="fast", duration=10.0)
            for g in ({}, {"solver": "ipopt"})]
    gn, ipopt = runs
    assert not gn.terminated and not ipopt.terminated
    assert np.max(np.abs(gn.error - ipopt.error)) < 1e-3
    assert abs(np.abs(gn.error[-50:]).max() - np.abs(ipopt.error[-50:]).max()) < 1e-6


def test_the_adaptive_nmpc_tracks_with_the_estimate():
    out = run_episode(lambda env: rowbot_baselines.make("adaptive_nmpc", env), seed=0,
                      dynamics="slow", duration=20.0)
    assert not out.terminated
    assert np.abs(out.error[-100:]).max() < 0.01  # measured 3.8 mm (theta_hat still moving)


def test_the_nmpc_acts_on_a_vector_env_per_robot_and_checks_its_gains():
    envs = gym.make_vec(rowbot_env.FIGURE_EIGHT_ID, num_envs=2, vectorization_mode="sync",
                        dynamics="slow")
    batch = rowbot_baselines.make("nmpc", envs, horizon=8)
    single = rowbot_baselines.make("nmpc", envs, horizon=8)
    obs, _ = envs.reset(seed=4)
    for k in range(4):
        actions, _ = batch.predict(obs, episode_start=np.full(2, k == 0))
        alone, _ = single.predict(obs[1], episode_start=k == 0)
        np.testing.assert_allclose(actions[1], alone, atol=1e-6)
        assert np.all(np.abs(actions) <= [1.0, 3.0])
        obs, *_ = envs.step(actions)
    envs.close()
    env = gym.make(rowbot_env.FIGURE_EIGHT_ID)
    for gains, match in (({"horizon": 0}, "horizon"), ({"solver": "x"}, "solver"),
                         ({"q": -1.0}, "q"), ({"qpsol": "hpipm"}, "qpsol"),
                         ({"max_iter": 0}, "max_iter")):
        with pytest.raises(ValueError, match=match):
            rowbot_baselines.make("nmpc", env, **gains)
    with pytest.raises(TypeError, match="trajectory"):
        rowbot_baselines.nmpc.NMPCController(rowbot_baselines.controller_context(env))


def test_the_bench_times_both_solvers_and_their_tracking():
    from rowbot_scripts import bench

    settings = bench.BenchSettings(quick=True, repeats=1, single_steps=1, vector_sizes=(1,),
                                   vector_env_steps=1, sync_env_steps=1, predict_batch=1,
                                   predict_calls=1, ppo_timesteps=1, ppo_n_envs=1,
                                   ppo_n_steps=1, ppo_batch_size=1, ppo_n_epochs=1,
                                   torch_threads=1, seed=0, out="unused")
    rows, missing = bench.bench_nmpc(settings)
    assert not missing
    assert [r.target for r in rows] == ["nmpc_step", None]
    assert "gauss_newton" in rows[0].name and "ipopt" in rows[1].name
    for r in rows:
        assert r.ours > 0 and 0 < r.notes["cpu_median_ms"] and r.notes["p95_ms"] >= r.ours
    # the same tracking from both solvers (the quick run is the start transient, saturated:
    # the 3 full Gauss-Newton steps per period stay 0.12 cm of 8.5 cm from IPOPT's
    # converged solutions there, 1.4 %)
    assert abs(rows[0].notes["rms_cm"] - rows[1].notes["rms_cm"]) < 0.15
    info = {k: "-" for k in ("cpu", "cores", "platform", "python", "numpy", "gymnasium",
                             "stable_baselines3", "torch", "load_average", "load_average_end")}
    report = bench.markdown(rows, missing, info, settings, "rowbot-bench")
    assert "NMPC gauss_newton, max_iter 3: median step" in report


# ------------------------------------------------------- the limit in rowbot-compare
def _row(policy, settled, rms, dynamics="slow", task="figure_eight"):
    return {"task": task, "dynamics": dynamics, "policy": policy, "n": 2, "failed": 0.0,
            "settled_rms": settled, "settled_rms_std": 0.0, "rms_error": rms,
            "rms_error_std": 0.0}


def test_compare_gives_every_row_its_ratio_to_the_nmpc_reference_row_first():
    from rowbot_scripts import compare

    rows = [_row("dynamic", 3e-4, 0.03), _row("nmpc", 5e-6, 0.03),
            _row("dynamic", 3e-4, 0.012, "fast"), _row("nmpc", 6e-6, 0.012, "fast"),
            _row("kinematic", 0.2, 0.16, "paper")]  # no reference on "paper"
    compare.add_reference_ratios(rows)
    assert rows[0]["settled_rms_vs_reference"] == pytest.approx(60.0)
    assert rows[0]["rms_error_vs_reference"] == pytest.approx(1.0)
    assert rows[2]["settled_rms_vs_reference"] == pytest.approx(50.0)
    assert rows[1]["settled_rms_vs_reference"] == 1.0
    assert "settled_rms_vs_reference" not in rows[4]
    table = compare.markdown_table(rows, {"nmpc": "NMPC (true θ)"}).splitlines()
    assert table[0].endswith("| settled ÷ NMPC | RMS ÷ NMPC | failed |")
    # the reference first within each task and dynamics, the groups in their order
    assert [line.split(" | ")[1:3] for line in table[2:]] == [
        ["slow", "NMPC (true θ)"], ["slow", "dynamic"], ["fast", "NMPC (true θ)"],
        ["fast", "dynamic"], ["paper", "kinematic"]]
    assert table[3].split(" | ")[-3:-1] == ["60", "1"]
    assert table[6].split(" | ")[-3:-1] == ["–", "–"]


def test_plant_table_gives_the_median_over_plants_of_the_ratio_on_the_same_plant():
    from types import SimpleNamespace

    from rowbot_scripts.agent_study import plant_table, reference_ratios

    def rec(policy, plant, settled, rms, dynamics="slow"):
        return SimpleNamespace(policy=policy, task="figure_eight", dynamics=dynamics,
                               config={"plant": plant}, terminated=False,
                               metrics={"settled_rms": settled, "rms_error": rms,
                                        "within_tol": 1.0, "smoothness": 1.0})

    records = [rec("nmpc", 0, 1e-5, 0.02), rec("nmpc", 1, 1e-3, 0.04),
               rec("nmpc", 2, 2e-5, 0.03, "fast"),
               rec("mrac", 0, 1e-3, 0.02), rec("mrac", 1, 2e-3, 0.08),
               rec("mrac", 2, 2e-5, 0.06, "fast")]
    ratios = reference_ratios(records, "nmpc")
    assert ratios[("mrac", "slow")] == pytest.approx((51.0, 1.5))  # medians of 100, 2 and 1, 2
    assert ratios[("mrac", "all")] == pytest.approx((2.0, 2.0))
    assert ratios[("nmpc", "all")] == (1.0, 1.0)
    table = plant_table(records, {"nmpc": "NMPC"}, "nmpc").splitlines()
    assert table[0].endswith("| settled ÷ NMPC | RMS ÷ NMPC |")
    assert [line.split(" | ")[:2] for line in table[2:]] == [
        ["| fast", "NMPC"], ["| fast", "mrac"], ["| slow", "NMPC"], ["| slow", "mrac"],
        ["| all", "NMPC"], ["| all", "mrac"]]
    assert table[5].endswith("| 51 | 1.5 |")
    assert "÷" not in plant_table(records, {})  # no reference: the table as before


def test_rowbot_compare_runs_the_reference_and_writes_the_ratios(tmp_path):
    import json

    from rowbot_scripts import compare

    assert compare.main(["--controllers", "nmpc", "dynamic_true_theta", "--tasks",
                         "figure_eight", "--dynamics", "fast", "--seeds", "0", "--duration",
                         "8", "--no-figures", "--no-progress", "--out", str(tmp_path)]) == 0
    rows = {r["policy"]: r for r in json.loads((tmp_path / "results.json").read_text())["rows"]}
    assert rows["nmpc"]["settled_rms_vs_reference"] == 1.0
    # the known-model NMPC settles below the dynamic controller with the same true θ
    assert rows["dynamic_true_theta"]["settled_rms_vs_reference"] > 10
    assert "| figure_eight | fast | NMPC (true θ) |" in (tmp_path / "table.md").read_text()


def test_the_solver_study_times_every_variant(capsys):
    from rowbot_scripts import nmpc_solvers

    assert nmpc_solvers.main(["--steps", "5", "--dynamics", "fast"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith("| ") and "[ms]" not in line]
    assert [r.split(" | ")[0][2:] for r in rows] == list(nmpc_solvers.VARIANTS)
    assert all(float(r.split(" | ")[2]) > 0 for r in rows)  # a median step time
    with pytest.raises(SystemExit):
        nmpc_solvers.main(["--steps", "0"])
    assert "--steps must be an integer >= 1, got 0" in capsys.readouterr().err


@pytest.mark.parametrize("plant", [10, 54])
def test_the_known_model_nmpc_keeps_the_stiff_held_out_wheelchairs(plant):
    """Issue 18: the known-theta NMPC ran away on 3 of the 30 slow held-out plants, all
    wheelchairs (theta2/theta6 about 0.02 s, under the 0.05 s period). Plant 10: the
    acceleration limits bounded at each period's start allowed about 40 % of the
    yaw-rate change the plant can make (before the fix: runaway at step 745); plant 54
    (before the fix: 46 cm settled; with the velocity-change bound alone: a runaway) the
    SQP's 3-trial line search left the iterate stuck, the command held while the robot
    drove off. With the velocity-change bound and full steps both settle below 0.01 mm
    (measured 0.017 and 0.015 mm)."""
    from rowbot_agents.plants import plant_set

    case = plant_set("held_out")[plant]
    assert case.dynamics == "slow" and case.base.startswith("wheelchair")
    out = run_episode(lambda env: rowbot_baselines.make("nmpc", env), seed=case.seed,
                      env_kwargs=case.env_kwargs())
    assert not out.terminated
    assert out.metrics["settled_rms"] < 1e-4
