"""The default study's run time (issues 16, 18) and its row crop on -v1 (issue 17):
rowbot-compare's --profile, its default --workers, the runs of the study's row crop,
the NMPC's shifted warm start and the iteration study (rowbot_scripts.nmpc_iterations)."""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np
import pytest

from rowbot_scripts import compare


def _policies(task: str) -> dict[str, object]:
    table = {"figure_eight": ["kinematic", "ppo"],
             "figure_eight_v1": ["kinematic", "ppo_v1"],
             "row_crop": ["kinematic", "ppo_rowcrop"],
             "row_crop_v1": ["kinematic", "ppo_rowcrop_v1"]}
    return dict.fromkeys(table[task])


def test_the_study_row_crop_runs_on_v1_but_the_v0_agents():
    assert compare.study_task_ids("row_crop", _policies) == {
        "kinematic": "row_crop_v1", "ppo_rowcrop": "row_crop", "ppo_rowcrop_v1": "row_crop_v1"}
    # the study's figure eight stays on -v0 but for the agents of -v1 only
    assert compare.study_task_ids("figure_eight", _policies) == {
        "kinematic": "figure_eight", "ppo": "figure_eight", "ppo_v1": "figure_eight_v1"}


def test_a_v1_record_is_filed_under_the_study_row_crop_and_keeps_its_env_id():
    from rowbot_agents.evaluation import run_episode

    run = compare.Run("row_crop_v1", "kinematic", 0, "slow", 1.0,
                      {"field": compare.QUICK_FIELD}, table="row_crop")
    record = compare.run_study_run(compare.RunContext(), run)
    filed = compare.as_study_task(run, record)
    assert (record.task, filed.task, filed.env_id) == ("row_crop_v1", "row_crop",
                                                       "RowBot/RowCrop-v1")
    v0 = run_episode(compare.BASELINES["kinematic"].factory, "row_crop", seed=0,
                     dynamics="slow", duration=1.0, env_kwargs={"field": compare.QUICK_FIELD})
    np.testing.assert_allclose(v0.state[0], record.state[0])  # the same start


def test_the_default_workers_are_the_usable_cpus(monkeypatch):
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert compare.usable_cpus() == usable
    monkeypatch.undo()  # conftest.py: in-process tests run in one process
    assert compare.default_workers() == usable
    assert compare.workers(SimpleNamespace(workers=None, ray=None)) == usable
    assert compare.workers(SimpleNamespace(workers=3, ray=None)) == 3
    assert compare.workers(SimpleNamespace(workers=None, ray="")) == 1  # a local Ray: all
    assert f"{usable} here" in " ".join(compare.build_parser([], []).format_help().split())


def test_the_profile_sums_each_controllers_cpu_per_task():
    runs = [compare.Run("figure_eight", "a", 0), compare.Run("figure_eight", "a", 1),
            compare.Run("row_crop", "b", 0)]
    table = compare.profile_table(runs, [1.0, 2.0, 7.0], [2.0, 3.0, 9.0], {"a": "A"})
    lines = table.splitlines()
    assert lines[2] == "| row_crop | b | 1 | 7.0 | 7.00 | 7.00 | 70.0 | 9.0 |"  # largest first
    assert lines[3] == "| figure_eight | A | 2 | 3.0 | 1.50 | 2.00 | 30.0 | 5.0 |"
    assert lines[4] == "| all | | 3 | 10.0 | 3.33 | 7.00 | 100 | 14.0 |"


def test_profile_writes_its_file_and_leaves_the_tables_alone(tmp_path):
    argv = ["--quick", "--no-figures", "--no-progress", "--tasks", "row_crop",
            "--controllers", "kinematic", "mrac", "--duration", "2"]
    assert compare.main([*argv, "--out", str(tmp_path / "plain"), "--workers", "1"]) == 0
    assert compare.main([*argv, "--out", str(tmp_path / "profiled"), "--profile",
                         "--workers", "2"]) == 0
    assert not (tmp_path / "plain" / "profile.md").exists()
    for name in ("table.md", "table.csv", "runs.csv", "results.json"):  # any --workers
        assert ((tmp_path / "plain" / name).read_bytes()
                == (tmp_path / "profiled" / name).read_bytes()), name
    profile = (tmp_path / "profiled" / "profile.md").read_text()
    # the task each ran on: the study's row crop is -v1 for the baselines
    assert "| row_crop_v1 | kinematic | 1 |" in profile and "| row_crop_v1 | MRAC | 1 |" in profile
    assert "| all | | 2 |" in profile
    assert "| RowCrop-v1 |" not in (tmp_path / "plain" / "table.md").read_text()  # one id
    assert "; on RowBot/RowCrop-v1;" in (tmp_path / "plain" / "table.md").read_text()


def test_the_nmpc_shifts_its_solution_and_its_multipliers(monkeypatch):
    import gymnasium as gym

    pytest.importorskip("casadi")
    import rowbot_baselines
    from rowbot_baselines.nmpc import STAGE_WIDTHS, shift_stages

    values = np.arange(7 * 3, dtype=float)  # 3 stages: states of 5, then commands of 2
    shifted = shift_stages(values, STAGE_WIDTHS, 3)
    np.testing.assert_array_equal(shifted[:15], [*range(5, 15), *range(10, 15)])
    np.testing.assert_array_equal(shifted[15:], [17, 18, 19, 20, 19, 20])

    env = gym.make("RowBot/FigureEight-v0")
    nmpc = rowbot_baselines.make("nmpc", env, horizon=4)
    calls = []  # (what the solver was given, what it returned), period by period
    solver = nmpc.solver

    class Spy:
        def __call__(self, **kwargs):
            given = {k: np.array(v, dtype=float) for k, v in kwargs.items()}  # views of its memory
            calls.append((given, solver(**kwargs)))
            return calls[-1][1]

        def stats(self):
            return solver.stats()

    monkeypatch.setattr(nmpc, "solver", Spy())
    obs, _ = env.reset(seed=0)
    action, _ = nmpc.predict(obs[None], episode_start=np.array([True]))
    obs, *_ = env.step(action[0])
    nmpc.predict(obs[None], episode_start=np.array([False]))
    (_, first), (given, _) = calls
    for key, start in (("x", "x0"), ("lam_x", "lam_x0"), ("lam_g", "lam_g0")):
        np.testing.assert_array_equal(np.asarray(given[start]).ravel(), shift_stages(
            np.asarray(first[key]).ravel(), STAGE_WIDTHS, 4), err_msg=key)


def test_the_iteration_study_runs_every_variant_asked(capsys):
    pytest.importorskip("casadi")
    from rowbot_scripts import nmpc_iterations

    assert nmpc_iterations.main(["--seeds", "0", "--variants", "default", "rti",
                                 "--tasks", "figure_eight", "--duration", "1",
                                 "--workers", "1"]) == 0
    rows = [line.split(" | ") for line in capsys.readouterr().out.splitlines()
            if line.startswith("| ") and "variant" not in line]
    assert [(r[0][2:], r[2]) for r in rows] == [("default", "slow"), ("default", "fast"),
                                                ("rti", "slow"), ("rti", "fast")]
    assert all(float(r[4]) == 1.0 for r in rows if r[0] == "| rti")  # one iteration each
    with pytest.raises(SystemExit):
        nmpc_iterations.main(["--variants", "fastest"])
    assert "--variants: unknown ['fastest']" in capsys.readouterr().err
