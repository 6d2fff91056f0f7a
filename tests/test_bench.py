"""scripts/bench.py: the quick setting runs end to end and writes its table and JSON.
Numbers are printed, never asserted (timings depend on the machine and its load)."""

from __future__ import annotations

import json

import pytest

from rowbot_scripts import bench


def test_quick_bench_writes_table_and_json(tmp_path, capsys):
    out = tmp_path / "bench.md"
    assert bench.main(["--quick", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    table = out.read_text()
    assert "| section |" in printed and table in printed
    payload = json.loads(out.with_suffix(".json").read_text())
    sections = {row["section"] for row in payload["rows"]}
    assert {"import", "single", "vector", "rowcrop", "ppo"} <= sections
    crop = {r["name"]: r for r in payload["rows"] if r["section"] == "rowcrop"}
    assert any(name.startswith("native vector env, driven by") for name in crop)
    assert crop["single env, gym.make step"]["notes"]["us_per_step"] > 0
    assert payload["settings"]["quick"] and payload["machine"]["cores"] >= 1
    for row in payload["rows"]:
        assert row["ours"] > 0, row
        if row["reference"] is not None:
            assert row["reference"] > 0 and row["ratio"] > 0, row
    vector_sizes = {row["n_envs"] for row in payload["rows"] if row["section"] == "vector"}
    assert vector_sizes == {1, 64}
    imp = next(r for r in payload["rows"] if r["section"] == "import")
    assert imp["notes"]["heavy_modules"] == []  # import rowbot_env stays light
    # the baselines are measured when they exist, and said missing otherwise
    names = {r["name"] for r in payload["rows"] if r["section"] == "baselines"}
    assert len(names) + len(payload["missing"]) >= 1
    for name in ("kinematic", "dynamic", "adaptive_dynamic", "mrac", "pure_pursuit"):
        one = f"{name}.predict, one observation"  # the float path, beside the batch
        assert one in names and f"{name}.predict" in names, sorted(names)
    print(table)  # the numbers, for the log


def test_skip_and_sizes(tmp_path):
    out = tmp_path / "b.md"
    bench.main(["--quick", "--skip", "ppo", "baselines", "import", "rowcrop", "nmpc", "--sizes", "2",
                "--repeats", "1", "--out", str(out)])
    rows = json.loads(out.with_suffix(".json").read_text())["rows"]
    assert {r["section"] for r in rows} == {"single", "vector"}
    assert {r["n_envs"] for r in rows if r["section"] == "vector"} == {2}


@pytest.mark.parametrize("argv", [["--repeats", "0"], ["--sizes", "0"], ["--skip", "nothing"],
                                  ["--torch-threads", "0"], ["--ppo-timesteps", "-5"]])
def test_bad_arguments_exit_with_a_usage_error(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        bench.main(argv)
    assert exc.value.code == 2
    assert "error" in capsys.readouterr().err


def test_rowcrop_breakdown_times_the_parts_and_unwraps_them():
    # scripts/rowcrop_breakdown.py (docs/throughput.md's breakdown): every part's time is
    # within the step's, the compiled step is timed, and the wrappers are gone afterwards
    from rowbot_env.envs import vector_env
    from rowbot_env.tasks.row_crop import realities, row_crop_kernels, row_crop_task
    from rowbot_scripts import rowcrop_breakdown

    before = (vector_env.masked_info, row_crop_kernels.reset_robots,
              row_crop_task.RowCropTask.draw_starts, realities._compiled_step())
    results = rowcrop_breakdown.measure(envs=64, steps=60, rounds=1)
    assert set(results) == {"random", "driven"}
    for row in results.values():
        step = row["vector step"]
        assert 0.0 < row["compiled step"] < step
        assert 0.0 < row["masked info (the _key masks)"] < step
        assert all(t <= step for label, t in row.items() if label != rowcrop_breakdown.RESETS)
    assert results["random"][rowcrop_breakdown.RESETS] > 0.0  # random actions end episodes
    assert "resets: RowCropState.reset" in results["random"]
    assert "resets: RowCropState.reset" not in results["driven"]
    after = (vector_env.masked_info, row_crop_kernels.reset_robots,
             row_crop_task.RowCropTask.draw_starts, realities._compiled_step())
    assert all(a is b for a, b in zip(before, after))
    table = rowcrop_breakdown.markdown(results)
    assert table.splitlines()[0] == "| part | random [us/step] | driven [us/step] |"
    assert "| compiled step |" in table
    assert "Episodes ended per step" in table


@pytest.mark.parametrize("argv", [["--envs", "0"], ["--steps", "-1"], ["--seed", "-2"]])
def test_rowcrop_breakdown_refuses_bad_arguments(argv, capsys):
    from rowbot_scripts import rowcrop_breakdown

    with pytest.raises(SystemExit) as err:
        rowcrop_breakdown.main(argv)
    assert err.value.code == 2
    assert argv[0] in capsys.readouterr().err
