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
