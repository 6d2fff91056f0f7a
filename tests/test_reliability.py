"""Regression tests of issue 19 (reliability): no user file deleted, no code run from a
config, no valid field that crashes, no silent nonsense. Each test names the item of the
issue it reproduces."""

from __future__ import annotations

import math
import os
import re

import gymnasium as gym
import numpy as np
from pathlib import Path

import pytest

from rowbot_scripts import bench, compare, outputs

QUICK = ["--quick", "--no-progress", "--no-figures", "--controllers", "kinematic",
         "--tasks", "figure_eight", "--seeds", "0", "--duration", "1"]


@pytest.fixture
def no_run(monkeypatch):
    """Fail the test if the study starts a run."""
    ran: list[int] = []
    monkeypatch.setattr(compare, "run_episode", lambda *a, **k: ran.append(1))
    return ran


def _refused(argv, capsys, no_run) -> str:
    with pytest.raises(SystemExit) as exc:
        compare.main(argv)
    assert exc.value.code == 2 and not no_run
    return capsys.readouterr().err


# ---------------------------------------------------------------- 1. data loss
def test_compare_refuses_an_existing_file_and_leaves_it(tmp_path, capsys, no_run):
    target = tmp_path / "notes.txt"
    target.write_text("my notes")
    err = _refused([*QUICK, "--out", str(target)], capsys, no_run)
    assert str(target) in err and "existing file" in err
    assert target.read_text() == "my notes"
    assert [p.name for p in tmp_path.iterdir()] == ["notes.txt"]  # no staging folder


def test_compare_refuses_a_folder_that_is_not_a_previous_results_folder(tmp_path, capsys,
                                                                        no_run):
    mine = tmp_path / "mydir"
    mine.mkdir()
    (mine / "notes.txt").write_text("my notes")
    err = _refused([*QUICK, "--out", str(mine) + "/"], capsys, no_run)
    assert str(mine) in err and compare.MARKER in err and "notes.txt" in err
    assert (mine / "notes.txt").read_text() == "my notes"
    assert [p.name for p in tmp_path.iterdir()] == ["mydir"]


@pytest.mark.parametrize("out", [".", "..", "{cwd}", "/"])
def test_compare_refuses_the_current_folder_or_one_containing_it(out, tmp_path, capsys,
                                                                 no_run, monkeypatch):
    here = tmp_path / "work"
    here.mkdir()
    monkeypatch.chdir(here)
    err = _refused([*QUICK, "--out", out.format(cwd=here)], capsys, no_run)
    assert "--out" in err and "current folder" in err
    assert list(here.iterdir()) == [] and [p.name for p in tmp_path.iterdir()] == ["work"]


def test_compare_refuses_a_symbolic_link(tmp_path, capsys, no_run):
    real = tmp_path / "real"
    real.mkdir()
    link = tmp_path / "link"
    link.symlink_to(real)
    err = _refused([*QUICK, "--out", str(link)], capsys, no_run)
    assert "symbolic link" in err and str(link) in err


def test_compare_marks_its_folder_and_replaces_only_marked_ones(tmp_path):
    out = tmp_path / "results"
    out.mkdir()  # an empty folder holds nothing to lose: accepted
    assert compare.main([*QUICK, "--out", str(out)]) == 0
    assert (out / compare.MARKER).is_file() and (out / "table.md").is_file()
    (out / "stale.png").write_text("from the earlier run")
    assert compare.main([*QUICK, "--out", str(out)]) == 0  # an earlier run: replaced whole
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [compare.MARKER, "table.md", "table.csv", "runs.csv", "results.json"])
    assert [p.name for p in tmp_path.iterdir()] == ["results"]  # nothing hidden left


def test_publish_refuses_a_target_that_changed_during_the_run(tmp_path):
    final = tmp_path / "out"
    staged = outputs.staged_dir(final, marker=compare.MARKER)
    (staged / "table.md").write_text("new")
    final.mkdir()
    (final / "notes.txt").write_text("made during the run")
    with pytest.raises(SystemExit) as exc:
        outputs.publish(staged, final, marker=compare.MARKER, command="rowbot-compare")
    assert str(staged) in str(exc.value.code) and str(final) in str(exc.value.code)
    assert (final / "notes.txt").read_text() == "made during the run"
    assert (staged / "table.md").read_text() == "new"


@pytest.mark.parametrize("exchange", [True, False])
def test_publish_swaps_in_one_step_or_restores_the_old_folder(exchange, tmp_path,
                                                             monkeypatch):
    """With the atomic exchange the final folder is always one whole run; without it
    (another system), a failure of the second rename puts the old folder back."""
    final = tmp_path / "out"
    final.mkdir()
    (final / "table.md").write_text("old")
    if not exchange:
        monkeypatch.setattr(outputs, "_exchange", lambda a, b: False)
    staged = outputs.staged_dir(final)
    (staged / "table.md").write_text("new")
    outputs.publish(staged, final)
    assert (final / "table.md").read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    if exchange:
        return
    staged = outputs.staged_dir(final)
    real_rename = os.rename

    def killed_between(src, dst):
        if Path(src) == staged:
            raise KeyboardInterrupt
        real_rename(src, dst)

    monkeypatch.setattr(outputs.os, "rename", killed_between)
    with pytest.raises(KeyboardInterrupt):
        outputs.publish(staged, final)
    assert (final / "table.md").read_text() == "new"  # the previous run, whole, in place
    assert not [p for p in tmp_path.iterdir() if ".old-" in p.name]


@pytest.mark.parametrize("out, match", [
    (".", "is a folder"), ("", "is a folder"), ("{tmp}", "is a folder"),
    ("{tmp}/", "is a folder"), ("{tmp}/bench.json", "ends in .json"),
    ("{tmp}/taken.md", "is an existing folder"),
])
def test_bench_refuses_a_folder_as_out_before_the_run(out, match, tmp_path, capsys,
                                                      monkeypatch):
    (tmp_path / "taken.json").mkdir()
    ran: list[int] = []
    monkeypatch.setattr(bench, "machine", lambda: ran.append(1))
    with pytest.raises(SystemExit) as exc:
        bench.main(["--quick", "--out", out.format(tmp=tmp_path)])
    assert exc.value.code == 2 and not ran
    err = capsys.readouterr().err
    assert "--out" in err and match in err


@pytest.mark.parametrize("argv, match", [
    (["--seed", "-1"], "--seed must be an integer from 0 to 2**32 - 1, got -1"),
    (["--sizes", "1", "1000000000"], "--sizes must be integers from 1 to 1048576"),
])
def test_bench_refuses_bad_numbers_in_one_line(argv, match, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        bench.main(["--quick", *argv, "--out", str(tmp_path / "b.md")])
    assert exc.value.code == 2 and match in capsys.readouterr().err


# ------------------------------------------------- 4. nonsense that passed silently
@pytest.mark.parametrize("argv, match", [
    (["--duration", "1e-9"], "--duration must be a number of seconds from 1 to 3600, got 1e-09"),
    (["--duration", "1e9"], "--duration must be a number of seconds from 1 to 3600"),
    (["--delay", "100000000"], "--delay must be an integer from 0 to 40 control periods"),
])
def test_compare_refuses_meaningless_run_lengths_and_delays(argv, match, capsys, no_run,
                                                            tmp_path):
    err = _refused(["--no-progress", *argv, "--out", str(tmp_path / "o")], capsys, no_run)
    assert match in err


@pytest.mark.parametrize("argv, match", [
    (["--plants", "held_out", "--seeds", "3"], "--seeds choose the nominal runs; --plants "
     "held_out fixes its own plants, dynamics and starts"),
    (["--plants", "validation", "--dynamics", "fast"], "drop --dynamics or --plants"),
    (["--plants", "held_out", "--seeds", "1", "--dynamics", "slow"], "--seeds and --dynamics"),
])
def test_compare_refuses_seeds_and_dynamics_a_plant_set_would_ignore(argv, match, capsys, no_run,
                                                                     tmp_path):
    err = _refused(["--no-progress", *argv, "--out", str(tmp_path / "o")], capsys, no_run)
    assert match in err


# ------------------------------------------------ 2. code executed from a config file
EXPLOIT = ("[c for c in ().__class__.__base__.__subclasses__() if c.__name__ == "
           "'catch_warnings'][0]()._module.__builtins__['__import__']('os')"
           ".system('touch {flag}')")


@pytest.mark.parametrize("key", ["policy_kwargs", "normalize", "env_kwargs"])
def test_a_config_string_cannot_run_code(key, tmp_path):
    from rowbot_agents.train import config_value

    flag = tmp_path / "pwned"
    with pytest.raises(ValueError, match=rf"^{key}: .* is not accepted \(a call of"):
        config_value(key, EXPLOIT.format(flag=flag))
    assert not flag.exists()


def test_the_exploit_in_a_config_file_is_refused_before_training(tmp_path):
    from rowbot_agents.train import train

    flag = tmp_path / "pwned"
    conf = tmp_path / "evil.yml"
    conf.write_text("RowBot/FigureEight-v0:\n  n_timesteps: 64\n  policy: MlpPolicy\n"
                    f"  policy_kwargs: \"{EXPLOIT.format(flag=flag)}\"\n")
    with pytest.raises(ValueError, match="policy_kwargs: .* is not accepted"):
        train("ppo", conf_file=conf, n_timesteps=64, log_folder=tmp_path / "logs",
              eval_freq=0, save_freq=0)
    assert not flag.exists()


@pytest.mark.parametrize("text, match", [
    ("__import__('os')", "a call of '__import__'"),
    ("nn.Module", "nn.Module is not in the list"),
    ("torch.nn.modules.module.Module", "the expression"),
    ("nn.ReLU.__init__", "the expression"),
    ("dict(**{'a': 1})", "only name=value keywords"),
    ("{**{'a': 1}}", "a \\*\\* in a dict"),
    ("1 + 1", "the expression '1 \\+ 1'"),
    ("lambda: 0", "the expression"),
    ("dict(a=open('x'))", "a call of 'open'"),
    ("b'bytes'", "the constant"),
    ("dict(a=", "cannot parse"),
])
def test_config_strings_outside_the_accepted_forms_are_refused(text, match):
    from rowbot_agents.train import config_value

    with pytest.raises(ValueError, match=match):
        config_value("policy_kwargs", text)


def test_config_strings_in_the_accepted_forms_parse():
    import torch

    from rowbot_agents.train import config_value

    assert config_value("policy_kwargs", "dict(net_arch=[64, 64], log_std_init=-1.5)") == {
        "net_arch": [64, 64], "log_std_init": -1.5}
    assert config_value("policy_kwargs", "dict(net_arch=dict(pi=[8], vf=(8,)), "
                        "activation_fn=nn.Tanh, optimizer_class=th.optim.RMSprop, "
                        "ortho_init=False, x=None, y={'k': +2})") == {
        "net_arch": {"pi": [8], "vf": (8,)}, "activation_fn": torch.nn.Tanh,
        "optimizer_class": torch.optim.RMSprop, "ortho_init": False, "x": None,
        "y": {"k": 2}}
    assert config_value("activation_fn", "torch.nn.ReLU") is torch.nn.ReLU
    assert config_value("n", 3) == 3  # not a string: as it is


def test_every_shipped_config_string_parses():
    import yaml

    from rowbot_agents.train import CONFIG_DIR, config_value

    seen = 0
    for path in sorted(CONFIG_DIR.glob("*.yml")):
        for params in yaml.safe_load(path.read_text()).values():
            for key in ("policy_kwargs", "normalize", "env_kwargs"):
                if isinstance(params.get(key), str):
                    assert isinstance(config_value(key, params[key]), dict), (path, key)
                    seen += 1
    assert seen >= 10


# ------------------------------------- 3. valid fields and speeds that crashed
def _drive_to_the_end(env, controller="kinematic", max_steps=100_000):
    """Drive ``env`` with a baseline until the episode ends; the steps and the flags."""
    import rowbot_baselines

    obs, _ = env.reset(seed=0)
    policy = rowbot_baselines.make(controller, env)
    for step in range(1, max_steps + 1):
        obs, reward, terminated, truncated, info = env.step(policy.predict(obs)[0])
        assert np.all(np.isfinite(obs)) and np.isfinite(reward)
        if terminated or truncated:
            return step, terminated, truncated, info
    raise AssertionError(f"no end after {max_steps} steps")


@pytest.mark.parametrize("field", [
    {"spacing": 1.52}, {"spacing": 1.6}, {"spacing": 2.0, "headland": 4.0},
    {"spacing": 3.0, "headland": 4.0}])
@pytest.mark.parametrize("speed", [0.5, 0.2, 0.05])
def test_wide_rows_and_slow_speeds_build_a_route(field, speed):
    """Issue 19, 3: a turn driven at the working speed needs no speed ramp; the ramp of
    zero length divided by zero (spacings above about 1.51 m, speeds <= 0.2 m/s)."""
    from rowbot_env.tasks.row_crop.field import CropField
    from rowbot_env.tasks.row_crop.route import RowRoute

    route = RowRoute(CropField.regular(**field), working_speed=speed)
    assert max(route.turn_speeds) <= speed + 1e-12  # turns at the working speed: no ramp
    assert route.duration_s > 4 * 10.0 / speed
    t = np.linspace(-1.0, route.duration_s + 1.0, 5001)
    assert all(np.all(np.isfinite(c)) for c in route.evaluate(t))
    x, y, *_ = route.evaluate(t)
    assert np.max(np.hypot(np.diff(x), np.diff(y))) < 1.0 * (t[1] - t[0]) + 1e-9
    assert route.evaluate_scalar(route.duration_s / 2) == pytest.approx(
        tuple(c[0] for c in route.evaluate(np.array([route.duration_s / 2]))))


@pytest.mark.parametrize("kwargs", [
    {"field": {"spacing": 2.0, "headland": 4.0, "n_rows": 2, "length": 2.0}},
    {"field": {"spacing": 3.0, "headland": 4.0, "n_rows": 2, "length": 2.0},
     "working_speed": 0.05},
    {"working_speed": 0.2, "field": {"n_rows": 2, "length": 2.0}},
    {"field_seed": 3, "field": {"spacing": 2.0, "headland": 4.0, "n_rows": 2}},
])
def test_wide_rows_and_slow_speeds_run_to_the_routes_end(kwargs):
    import gymnasium as gym

    env = gym.make("RowBot/RowCrop-v0", **kwargs)
    steps, terminated, truncated, info = _drive_to_the_end(env)
    route = env.unwrapped.route
    assert terminated and not info["diverged"]
    assert steps * env.unwrapped.dt == pytest.approx(route.duration_s, abs=0.06)


@pytest.mark.parametrize("kwargs, match", [
    ({"length": 1e6}, "length \\(the row length\\) must be at most 2000 m, got 1e\\+06 m"),
    ({"length": 1e8}, "must be at most 2000 m"),
    ({"n_rows": 10**9}, "n_rows must be an integer from 1 to 2000, got 1000000000"),
    ({"n_rows": 100, "length": 1000.0}, "the total row length\\) must be at most 50000 m"),
    ({"n_rows": 2, "spacing": 1e5}, "the field width .* must be at most 10000 m"),
    ({"headland": 1e3}, "headland must be at most 100 m"),
    ({"origin": (2e6, 0.0)}, "origin .* must be at most 10000 m, got 2e\\+06 m"),
])
def test_an_unbounded_field_is_refused_at_once(kwargs, match):
    """Issue 19, 3 and 4: a row of 1e6 m took a minute and 3 GB, 1e8 m asked 15 GiB; a
    field origin 2e6 m away diverged at step 0."""
    import time

    import gymnasium as gym

    from rowbot_env.tasks.row_crop.field import CropField

    started = time.perf_counter()
    with pytest.raises(ValueError, match=match):
        CropField.regular(**kwargs)
    with pytest.raises(ValueError, match=match):
        gym.make("RowBot/RowCrop-v0", field=kwargs)
    assert time.perf_counter() - started < 5.0
    CropField.regular(n_rows=2000, length=25.0)  # the bounds themselves are valid
    CropField.regular(length=2000.0, origin=(7000.0, 7000.0), headland=100.0)


# ---------------------------------------------------- 4. the pure-pursuit gains
@pytest.mark.parametrize("gain", ["k_velocity", "speed_lead", "lookahead_time"])
@pytest.mark.parametrize("value, match", [
    ("1", "must be a real number, got '1'"), (True, "must be a real number, got True"),
    (-1.0, "must be a finite number >= 0, got -1.0"), (float("nan"), "must be a finite number >= 0, got nan")])
def test_pure_pursuit_refuses_a_string_or_bool_gain_like_the_others(gain, value, match):
    import gymnasium as gym
    import rowbot_baselines

    env = gym.make("RowBot/FigureEight-v0")
    with pytest.raises(ValueError, match=f"^{gain} {match}"):
        rowbot_baselines.make("pure_pursuit", env, **{gain: value})
    assert rowbot_baselines.make("pure_pursuit", env, **{gain: 0}) is not None


# ----------------------------------------------- 5. artefacts that gave a traceback
def _bad_zips(tmp_path):
    """The damaged files of issue 19, 5, each with what the error must say."""
    import json
    import shutil
    import zipfile

    from rowbot_agents.pretrained import DIRECTORY

    good = DIRECTORY / "ppo.zip"
    text = tmp_path / "text.zip"
    text.write_text("not a zip")
    empty = tmp_path / "empty.zip"
    empty.write_bytes(b"")
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    no_data = tmp_path / "no_data.zip"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(no_data, "w") as dst:
        for item in src.namelist():
            if item != "data":
                dst.writestr(item, src.read(item))
    bad_data = tmp_path / "bad_data.zip"
    with zipfile.ZipFile(bad_data, "w") as dst:
        dst.writestr("data", "{not json")
    damaged = tmp_path / "damaged.zip"  # a valid "data" but no weights
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(damaged, "w") as dst:
        dst.writestr("data", src.read("data"))
    cases = [(text, "not a readable zip"), (empty, "not a readable zip"),
             (truncated, "not a readable zip|has no 'data' entry"), (no_data, "has no 'data' entry"),
             (bad_data, "'data' entry is not JSON"), (damaged, "cannot load the PPO model")]
    cards = []
    for name, content, match in [("bad_json", "{", "is not valid JSON"),
                                 ("no_pipeline", json.dumps({"training": {}}),
                                  "has no 'pipeline' object"),
                                 ("short_pipeline", json.dumps({"pipeline": {"algo": "ppo"}}),
                                  "'pipeline' lacks")]:
        shutil.copy(good, tmp_path / f"{name}.zip")
        (tmp_path / f"{name}.json").write_text(content)
        cards.append((tmp_path / f"{name}.zip", match))
    return cases + cards


def test_a_damaged_agent_file_is_an_error_naming_it(tmp_path):
    import rowbot_agents
    from rowbot_agents.policy import AgentFileError

    for path, match in _bad_zips(tmp_path):
        with pytest.raises(AgentFileError, match=match) as exc:
            rowbot_agents.load(str(path), trust=True)
        shown = str(path.with_suffix(".json")) if "card" in str(exc.value) else str(path)
        assert shown in str(exc.value), (path, exc.value)
    from rowbot_agents.policy import load_model

    with pytest.raises(AgentFileError, match="not a readable zip"):  # the algorithm given
        load_model(tmp_path / "text.zip", "ppo")
    with pytest.raises(AgentFileError, match="cannot read .*missing.zip"):
        load_model(tmp_path / "missing.zip", "ppo")


def test_agent_policy_refuses_a_non_finite_observation_like_the_baselines():
    import gymnasium as gym
    import rowbot_agents

    agent = rowbot_agents.load("ppo")
    obs, _ = gym.make("RowBot/FigureEight-v0").reset(seed=0)
    obs[0] = np.nan
    with pytest.raises(ValueError, match="observation must be finite; got NaN or inf"):
        agent.predict(obs)


# ----------------------------------------------------- 5. rowbot-train's files
TRAIN_SMALL = {"env_kwargs": {"max_episode_steps": 40}, "policy_kwargs": {"net_arch": [16]},
               "batch_size": 32, "n_envs": 1, "n_steps": 100, "n_epochs": 1}


@pytest.fixture(scope="module")
def two_checkpoints(tmp_path_factory):
    """A stopped PPO run with checkpoints at 200 and 400 steps (normalised)."""
    from stable_baselines3.common.callbacks import BaseCallback

    from rowbot_agents.train import checkpoints, train

    class Stop(BaseCallback):
        def _on_step(self):
            if self.num_timesteps >= 500:
                raise KeyboardInterrupt
            return True

    folder = tmp_path_factory.mktemp("logs")
    kw = dict(overrides=TRAIN_SMALL, log_folder=folder, eval_freq=0, save_freq=200,
              verbose=0)
    with pytest.raises(KeyboardInterrupt):
        train("ppo", n_timesteps=600, callbacks=[Stop()], **kw)
    run_dir = next((folder / "ppo").iterdir())
    assert [s for s, _ in checkpoints(run_dir)] == [400, 200]
    return kw, run_dir


def _copy_run(two_checkpoints, tmp_path):
    import shutil

    kw, run_dir = two_checkpoints
    folder = tmp_path / "logs"
    shutil.copytree(run_dir.parents[1], folder)
    return {**kw, "log_folder": folder}, folder / "ppo" / run_dir.name / "checkpoints"


@pytest.mark.parametrize("damage", ["model", "vecnormalize"])
def test_resume_falls_back_to_the_previous_good_checkpoint(damage, two_checkpoints, tmp_path,
                                                           capsys):
    from rowbot_agents.train import train

    kw, folder = _copy_run(two_checkpoints, tmp_path)
    newest = (folder / "rl_model_400_steps.zip" if damage == "model"
              else folder / "rl_model_vecnormalize_400_steps.pkl")
    newest.write_bytes(newest.read_bytes()[:100])  # truncated (a copy cut short)
    result = train("ppo", n_timesteps=600, **kw)
    assert result.resumed_from == 200 and result.model.num_timesteps >= 600
    err = capsys.readouterr().err
    assert "cannot resume from" in err and "rl_model_400_steps.zip" in err
    assert "resuming from rl_model_200_steps.zip" in err


def test_resume_with_no_loadable_checkpoint_names_the_files(two_checkpoints, tmp_path):
    from rowbot_agents.train import train

    kw, folder = _copy_run(two_checkpoints, tmp_path)
    for path in folder.glob("rl_model_*_steps.zip"):
        path.write_bytes(b"")
    with pytest.raises(ValueError, match="no checkpoint of .* loads: rl_model_400_steps.zip"):
        train("ppo", n_timesteps=600, **kw)


@pytest.mark.parametrize("text, match", [
    ("RowBot/FigureEight-v0:\n  policy: [MlpPolicy\n", "is not valid YAML"),
    ("RowBot/FigureEight-v0: just a string\n",
     "\\[RowBot/FigureEight-v0\\] must be a mapping of keys to values, got 'just a string'"),
    ("- a list\n", "must map environment ids to entries, got a list"),
])
def test_a_malformed_config_is_one_line_naming_the_file(text, match, tmp_path, capsys):
    from rowbot_agents.train import main

    conf = tmp_path / "conf.yml"
    conf.write_text(text)
    with pytest.raises(SystemExit) as exc:
        main(["--algo", "ppo", "--conf-file", str(conf), "-f", str(tmp_path / "logs")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and str(conf) in err and len(
        [line for line in err.splitlines() if line.startswith("rowbot-train: error")]) == 1
    assert re.search(match, err)


def test_an_unusable_log_folder_is_one_line_naming_it(capsys):
    from rowbot_agents.train import main

    with pytest.raises(SystemExit) as exc:
        main(["--algo", "ppo", "-n", "64", "--log-folder", "/dev/null"])
    err = capsys.readouterr().err
    assert exc.value.code == 2
    assert "log_folder '/dev/null': cannot create the run folder" in err


def test_compare_names_the_partial_folders_of_killed_runs(tmp_path, capsys):
    """Issue 19, 1: a run killed (kill -9) leaves its hidden staging folder; the next run
    says where it is."""
    out = tmp_path / "results"
    killed = outputs.staged_dir(out, marker=compare.MARKER)
    assert compare.main([*QUICK, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "earlier interrupted runs left partial output in" in err and str(killed) in err


def test_compare_refuses_a_damaged_agent_file_in_one_line(tmp_path, capsys, no_run):
    bad = tmp_path / "mine.zip"
    bad.write_text("not a zip")
    err = _refused([*QUICK, "--agent", str(bad), "--out", str(tmp_path / "o")], capsys,
                   no_run)
    assert "--agent" in err and str(bad) in err and "not a readable zip" in err

def test_num_envs_is_bounded_before_anything_is_allocated():
    """Issue 19, 3: num_envs=10**9 asked 96.9 GiB."""
    with pytest.raises(ValueError, match="num_envs must be an integer from 1 to 1048576 "
                                         ".*, got 1000000000"):
        gym.make_vec("RowBot/FigureEight-v0", num_envs=10**9,
                     vectorization_mode="vector_entry_point")


@pytest.mark.parametrize("key, value, match", [
    ("weed_density", 1e9, "weed_density must be from 0 to 1000, got 1000000000.0"),
    ("slope_rad", 1.5, "slope_rad must be from 0 to 0.35, got 1.5"),
    ("track_width", 1e6, "track_width must be from 0.1 to 5, got 1000000.0"),
    ("gnss_position_std", 1e300, "gnss_position_std must be from 0 to 10"),
    ("slip_std", 1e30, "slip_std must be from 0 to 1, got 1e\\+30"),  # diverged at step 0
])
def test_row_crop_values_outside_a_physical_range_are_refused(key, value, match):
    """Issue 19, 3 and 4: a weed density that fills the memory, a huge slope, track width
    or GNSS error were accepted and diverged or gave -inf in the first observation."""
    with pytest.raises(ValueError, match=match):
        gym.make("RowBot/RowCrop-v0", **{key: value})
    gym.make("RowBot/RowCrop-v0", **{key: 0.1 if key != "track_width" else 1.0}).reset(seed=0)


@pytest.mark.parametrize("env_id", ["RowBot/FigureEight-v0", "RowBot/RowCrop-v0"])
@pytest.mark.parametrize("vector", [False, True])
def test_a_reset_state_of_none_is_refused_on_every_task(env_id, vector):
    """Issue 19, 4: options={"state": None} silently became a random start on the figure
    eight while the row crop refused it; a given option is honoured or refused."""
    env = (gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
           if vector else gym.make(env_id))
    with pytest.raises(ValueError, match=r"options\['state'\] must be"):
        env.reset(seed=0, options={"state": None})
    env.reset(seed=0)  # leaving the key out draws the start


# ----------------------- 4. non-finite observations and impossible setups, continued
def test_a_preview_past_a_finite_reference_is_refused():
    """Issue 19, 4: trajectory="line" with preview_dt=1e40 gave infinite preview points in
    the first observation (the check covered the episode, not the preview horizon)."""
    with pytest.raises(ValueError, match=r"StraightLine\(.*the preview horizon \(preview_steps"
                                         r" x preview_dt = 5e\+40 s\).*smaller preview_dt"):
        gym.make("RowBot/FigureEight-v0", trajectory="line", preview_dt=1e40)
    with pytest.raises(ValueError, match="preview horizon"):
        gym.make_vec("RowBot/FigureEight-v0", num_envs=2, vectorization_mode="vector_entry_point",
                     trajectory="line", preview_steps=1000, preview_dt=1e3)
    for kwargs in ({"trajectory": "line", "preview_dt": 10.0}, {"preview_dt": 1e40}):
        obs, _ = gym.make("RowBot/FigureEight-v0", **kwargs).reset(seed=0)  # finite: accepted
        assert np.all(np.isfinite(obs))


@pytest.mark.parametrize("env_id", ["RowBot/FigureEight-v0", "RowBot/RowCrop-v0"])
@pytest.mark.parametrize("key, value, match", [
    ("a", 1e30, "a must be from 0 to 10 m, got 1e\\+30"),
    ("a", -0.1, "a must be from 0 to 10 m, got -0.1"),
    ("a", "0.1", "a must be a real number, got '0.1'"),
    ("start_position_std", 1e30, "start_position_std must be from 0 to 100 m, got 1e\\+30"),
    ("start_heading_std", 1e300, "start_heading_std must be from 0 to 3.14159 rad"),
])
def test_tracking_values_outside_a_physical_range_are_refused(env_id, key, value, match):
    """Issue 19, 4: a huge a or start_position_std was accepted and diverged at step 0 (a
    huge start_heading_std gave a heading of 6e299 rad)."""
    with pytest.raises(ValueError, match=match):
        gym.make(env_id, **{key: value})


def test_the_tracking_ranges_bounds_themselves_are_valid():
    from rowbot_env import RobotModel

    for kwargs in ({"a": 10.0}, {"a": 0.0}, {"start_position_std": 100.0},
                   {"start_heading_std": math.pi}):
        obs, _ = gym.make("RowBot/FigureEight-v0", **kwargs).reset(seed=0)
        assert np.all(np.isfinite(obs))
    with pytest.raises(ValueError, match="a must be from 0 to 10 m"):
        RobotModel((1.0, 0.4, 0.2, 1.1, 0.2, 0.9), a=11.0)  # the model used directly too


@pytest.mark.parametrize("speed", [5e-324, 1e-300, 0.0099])
def test_a_working_speed_of_almost_nothing_is_refused_at_once(speed):
    """Issue 19, 3: a working speed of 5e-324 m/s raised OverflowError (an infinite
    route), 1e-300 m/s ran past a minute; 0.05 m/s works (the wide-rows tests above)."""
    import time

    started = time.perf_counter()
    with pytest.raises(ValueError, match=f"working_speed must be at least 0.01 m/s, got "
                                         f"{re.escape(repr(speed))}"):
        gym.make("RowBot/RowCrop-v0", working_speed=speed)
    assert time.perf_counter() - started < 5.0


def test_a_tank_of_almost_nothing_is_refused():
    """Issue 19, 4: a tank of 1e-300 kg was accepted and ran as no tank at all."""
    with pytest.raises(ValueError, match="tank_kg must be 0 \\(no tank\\) or from 0.001 kg to "
                                         "below mass_full_kg, got 1e-300"):
        gym.make("RowBot/RowCrop-v0", tank_kg=1e-300)
    for tank in (0.0, 0.001):
        env = gym.make("RowBot/RowCrop-v0", tank_kg=tank)
        env.reset(seed=0)
        assert env.step(np.zeros(2, np.float32))[4]["mass_kg"] == pytest.approx(150.0)


@pytest.mark.parametrize("env_id", ["RowBot/FigureEight-v0", "RowBot/RowCrop-v0"])
@pytest.mark.parametrize("state, match", [
    ([1e200, 0.0, 0.0, 0.0, 0.0], r"\[0\] \(x\) must be within \+-1e\+06 m, got 1e\+200"),
    ([0.0, -2e6, 0.0, 0.0, 0.0], r"\[1\] \(y\) must be within \+-1e\+06 m, got -2000000.0"),
    ([0.0, 0.0, 1e200, 0.0, 0.0], r"\[2\] \(psi\) must be within \+-1e\+06 rad"),
    ([0.0, 0.0, 0.0, 1e3, 0.0], r"\[3\] \(u\) must be within \+-100 m/s, got 1000.0"),
    ([0.0, 0.0, 0.0, 0.0, -1e4], r"\[4\] \(omega\) must be within \+-1000 rad/s"),
])
def test_a_reset_state_past_the_runaway_limits_is_refused(env_id, state, match):
    """Issue 19, 4: a reset state of 1e200 was accepted and diverged at step 0."""
    env = gym.make(env_id)
    with pytest.raises(ValueError, match=r"options\['state'\]" + match):
        env.reset(seed=0, options={"state": state})
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")
    with pytest.raises(ValueError, match=r"options\['state'\]\[1\]" + match):
        venv.reset(seed=0, options={"state": [[0.0] * 5, state]})
    # A fresh env: Gymnasium 1.4.0's PassiveEnvChecker keeps no data of a first reset that
    # raised, and its first step then fails unpacking None (its bug, any environment).
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0, options={"state": [1.0, -1.0, 1e3, 1.0, 2.0]})  # inside: runs
    assert np.all(np.isfinite(obs)) and not env.step(np.zeros(2, np.float32))[4]["diverged"]


def _user_trajectory(kind: str):
    from rowbot_env import Circle, Trajectory

    class Broken(Trajectory):
        period_s = 10.0

        def evaluate(self, t):
            if kind == "raises":
                return 1.0 / 0.0
            if kind == "short":
                return t, t, t
            if kind == "strings":
                return ("x",) * 6
            return Circle().evaluate(t)

    traj = Broken()
    if kind in ("negative period", "string period", "infinite period"):
        traj.period_s = {"negative period": -5.0, "string period": "10",
                         "infinite period": math.inf}[kind]
    return traj


@pytest.mark.parametrize("kind, match", [
    ("raises", "its evaluate\\(t\\) on 257 times raised ZeroDivisionError: float division by "
               "zero"),
    ("short", "its evaluate\\(t\\) on 257 times must return 6 values \\(x, y, vx, vy, ax, "
              "ay\\), got 3"),
    ("strings", "value 0 of evaluate\\(t\\) must be real numbers"),
    ("negative period", "its period_s must be None or a finite number of seconds > 0, got "
                        "-5.0"),
    ("string period", "its period_s must be None or a finite number of seconds > 0, got '10'"),
    ("infinite period", "its period_s must be None or a finite number of seconds > 0, got inf"),
])
@pytest.mark.parametrize("vector", [False, True])
def test_a_failing_user_trajectory_is_named_in_the_error(kind, match, vector):
    """Issue 19, 4 and 5: a negative period of a user's trajectory gave one-step episodes; a
    trajectory that raises, returns the wrong number of values or has a string period gave
    the inner error (division by zero, not enough values to unpack) without saying it came
    from the user's trajectory."""
    from rowbot_env.simulation.trajectories import TrajectoryError

    traj = _user_trajectory(kind)
    with pytest.raises(TrajectoryError, match="trajectory Broken\\(.*" + match):
        if vector:
            gym.make_vec("RowBot/FigureEight-v0", num_envs=2,
                         vectorization_mode="vector_entry_point", trajectory=traj)
        else:
            gym.make("RowBot/FigureEight-v0", trajectory=traj)
    good = gym.make("RowBot/FigureEight-v0", trajectory=_user_trajectory("fine"))
    assert good.unwrapped.task.episode_steps == 400  # two laps of its 10 s period


# ------------------------------------------- 5. copies of wrapped training environments
def _wrapped(name: str, env_id: str):
    import gymnasium.wrappers as W
    import gymnasium.wrappers.vector as VW

    from rowbot_agents.plants import RandomPlant

    def vec():
        return gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point")

    return {
        "RescaleAction": lambda: W.RescaleAction(gym.make(env_id), -1.0, 1.0),
        "ClipAction": lambda: W.ClipAction(gym.make(env_id)),
        "ClipReward": lambda: W.ClipReward(gym.make(env_id), -1.0, 1.0),
        "DtypeObservation": lambda: W.DtypeObservation(gym.make(env_id), np.float64),
        "FlattenObservation": lambda: W.FlattenObservation(gym.make(env_id)),
        "ReshapeObservation": lambda: W.ReshapeObservation(
            gym.make(env_id), (1, gym.make(env_id).observation_space.shape[0])),
        "RandomPlant": lambda: RandomPlant(gym.make(env_id)),
        "RescaleAction(RandomPlant)": lambda: W.RescaleAction(
            RandomPlant(gym.make(env_id, episode_steps=6)), -1.0, 1.0),
        "vector RescaleAction": lambda: VW.RescaleAction(vec(), -1.0, 1.0),
        "vector ClipAction": lambda: VW.ClipAction(vec()),
    }[name]()


WRAPPED = ["RescaleAction", "ClipAction", "ClipReward", "DtypeObservation",
           "FlattenObservation", "ReshapeObservation", "RandomPlant",
           "RescaleAction(RandomPlant)", "vector RescaleAction", "vector ClipAction"]


def _run(env, steps: int, seed: int) -> list:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        result = env.step(rng.uniform(-0.5, 0.5, env.action_space.shape).astype(np.float32))
        out.append(result[:2])
        if np.ndim(result[2]) == 0 and (result[2] or result[3]):
            out.append(env.reset()[0])  # unseeded: the copied generators (and plants) go on
    return out


@pytest.mark.parametrize("how", ["pickle", "cloudpickle"])
@pytest.mark.parametrize("env_id", ["RowBot/FigureEight-v0", "RowBot/RowCrop-v0"])
@pytest.mark.parametrize("name", WRAPPED)
def test_wrapped_training_envs_pickle_and_continue_bit_for_bit(name, env_id, how):
    """Issue 19, 5: environments in RescaleAction (the shipped PPO agents train in it) and
    rowbot_agents.plants.RandomPlant did not pickle: Can't pickle local object. The other
    Gymnasium wrappers of rowbot_env.envs.wrapper_pickling had the same closure."""
    import pickle

    import cloudpickle

    env = _wrapped(name, env_id)
    env.reset(seed=4)
    _run(env, 3, seed=0)
    twin = pickle.loads((pickle if how == "pickle" else cloudpickle).dumps(env))
    assert type(twin) is type(env) and twin.unwrapped is not env.unwrapped
    first, second = _run(env, 12, seed=1), _run(twin, 12, seed=1)
    for a, b in zip(first, second, strict=True):
        for x, y in zip(a if isinstance(a, tuple) else (a,), b if isinstance(b, tuple) else (b,)):
            assert np.array_equal(x, y)


def test_subproc_vec_env_with_spawn_takes_a_pickled_rescaled_random_plant_env():
    """Issue 19, 5: SubprocVecEnv with spawn, and any copy of a training env, needs the
    RescaleAction and RandomPlant wrappers to pickle: the env itself crosses the process
    boundary here (plain pickle) and steps as its local copy does."""
    import functools
    import pickle

    from stable_baselines3.common.vec_env import SubprocVecEnv

    env = _wrapped("RescaleAction(RandomPlant)", "RowBot/FigureEight-v0")
    blob = pickle.dumps(env)
    venv = SubprocVecEnv([functools.partial(pickle.loads, blob)] * 2, start_method="spawn")
    local = [pickle.loads(blob) for _ in range(2)]
    try:
        venv.seed(7)
        obs = venv.reset()
        expected = [e.reset(seed=7 + i)[0] for i, e in enumerate(local)]
        np.testing.assert_array_equal(obs, np.stack(expected))
        ended = 0
        for k in range(10):  # episodes of 6 steps: an autoreset draws the next plant
            action = np.full((2, 2), 0.1 * (-1) ** k, np.float32)
            obs, _, done, infos = venv.step(action)
            for i, e in enumerate(local):
                o, _, term, trunc, _ = e.step(action[i])
                want = e.reset()[0] if term or trunc else o
                np.testing.assert_array_equal(obs[i], want)
                assert bool(done[i]) == (term or trunc)
            ended += int(np.sum(done))
        assert ended == 2  # both went through a reset, and on as their local copies
    finally:
        venv.close()
