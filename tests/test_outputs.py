"""The command-line tools check --out before the work and never leave a folder that looks
complete after an interrupted run (issue 9, item 6)."""

from __future__ import annotations

import pytest

from rowbot_scripts import bench, compare, outputs


@pytest.fixture
def not_a_folder(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    return blocker / "out"  # cannot be created, even by root


def test_unwritable_out_fails_before_the_run_with_one_line(not_a_folder, monkeypatch):
    ran = []
    monkeypatch.setattr(compare, "run_episode", lambda *a, **k: ran.append(1))
    with pytest.raises(SystemExit) as err:
        compare.main(["--quick", "--out", str(not_a_folder), "--no-progress"])
    assert "--out" in str(err.value.code) and str(not_a_folder) in str(err.value.code)
    assert not ran  # no run was started (and lost)
    monkeypatch.setattr(bench, "machine", lambda: ran.append(1))
    with pytest.raises(SystemExit) as err:
        bench.main(["--quick", "--out", str(not_a_folder / "bench.md")])
    assert "--out" in str(err.value.code) and not ran


def test_negative_seed_is_a_one_line_error(capsys):
    with pytest.raises(SystemExit):
        compare.main(["--quick", "--seeds", "-1"])
    assert "--seeds must be integers >= 0, got -1" in capsys.readouterr().err


def test_an_interrupted_study_leaves_the_previous_folder_whole(tmp_path, monkeypatch, capsys):
    out = tmp_path / "results"
    out.mkdir()
    (out / "table.md").write_text("previous run")
    (out / "fig8_figure_eight.png").write_text("previous figure")
    (out / compare.MARKER).write_text("an earlier run of rowbot-compare")

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(compare, "write_figures", interrupted)
    with pytest.raises(KeyboardInterrupt):
        compare.main(["--quick", "--out", str(out), "--no-progress",
                      "--controllers", "kinematic"])
    assert (out / "table.md").read_text() == "previous run"  # not a new table beside
    assert sorted(p.name for p in out.iterdir()) == [compare.MARKER, "fig8_figure_eight.png",
                                                     "table.md"]
    partial = [p.name for p in tmp_path.iterdir() if p.name != "results"]
    assert partial and all(name.startswith(".results.partial-") for name in partial)
    # and the command said where it is (issue 19)
    assert all(name in capsys.readouterr().err for name in partial)


def test_publish_replaces_the_whole_folder(tmp_path):
    final = tmp_path / "out"
    final.mkdir()
    (final / "stale.png").write_text("old")
    staged = outputs.staged_dir(final)
    (staged / "table.md").write_text("new")
    outputs.publish(staged, final)
    assert [p.name for p in final.iterdir()] == ["table.md"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
