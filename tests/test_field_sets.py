"""The fixed row-crop field sets (rowbot_agents.field_sets): disjoint from training and from
each other, valid on RowBot/RowCrop-v1, drawn by RandomField in training, run by
rowbot-compare --plants held_out --tasks row_crop and written on the row-crop model cards."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

import rowbot_env  # noqa: E402
from rowbot_agents import field_sets as F  # noqa: E402
from rowbot_agents.plants import MAX_TRAINING_SEED, PLANT_SETS, plant_set  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _field_key(case_or_env):
    """The field, slope and plant (not the seed) of a case or of a row-crop env."""
    if isinstance(case_or_env, F.FieldCase):
        field, slope = case_or_env.field(), case_or_env.slope_rad
        theta, dynamics = case_or_env.theta, case_or_env.dynamics
    else:
        base = case_or_env.unwrapped
        field, slope = base.route.field, base.config["slope_rad"]
        theta, dynamics = base.config["theta"], base.config["dynamics"]
    return (field.offsets, field.length, field.heading, field.origin, float(slope),
            tuple(float(v) for v in theta), dynamics)


def test_field_sets_are_fixed_grouped_and_disjoint():
    held, val = F.field_set("held_out"), F.field_set("validation")
    assert held == F.field_set("held_out") and val == F.field_set("validation")
    for cases, name in ((held, "held_out"), (val, "validation")):
        per_group = F.FIELD_SETS[name]["per_group"]
        assert [c.group for c in cases] == [g for g in F.FIELD_GROUPS for _ in range(per_group)]
        assert [c.dynamics for c in cases] == [("slow", "fast")[k % 2] for k in range(len(cases))]
    seeds = [c.seed for c in held + val]
    figure_eight = {p.seed for s in PLANT_SETS for p in plant_set(s)}
    assert len(set(seeds)) == len(seeds) and min(seeds) >= MAX_TRAINING_SEED
    assert not set(seeds) & figure_eight
    assert not {c.key() for c in held} & {c.key() for c in val}
    assert not {_field_key(c) for c in held} & {_field_key(c) for c in val}
    # each group varies what it says
    default = rowbot_env.CropField.regular()
    for c in held:
        field = c.field()
        assert (c.group == "plant") == (field.heading == 0.0)
        assert (c.group == "slope") == (c.slope_rad > 0)
        assert (c.group in ("plant", "slope", "turned")) <= (field.offsets == default.offsets)
        assert (c.group == "turned") == (field.origin != (0.0, 0.0))
        assert (c.group == "curved") == field.curved
    assert any(c.field().offsets != default.offsets for c in held if c.group == "layout")
    assert len({c.base for c in held}) > 3  # θ drawn around several presets


def test_adding_the_curved_group_kept_the_straight_cases():
    """``curved`` is drawn last, so the straight cases are those the shipped cards list
    (ppo_rowcrop_v1's card was written before the group existed)."""
    card = (ROOT / "agents" / "pretrained" / "ppo_rowcrop_v1.md").read_text()
    straight = [c for c in F.field_set("held_out") if c.group in F.STRAIGHT_GROUPS]
    assert len(straight) == 3 * len(F.STRAIGHT_GROUPS)
    for c in straight:
        assert f"* {c.describe()}, seed {c.seed}" in card


def test_every_case_is_a_valid_v1_field_and_the_check_refuses_others():
    for case in F.field_set("held_out") + F.field_set("validation"):
        env = gym.make(rowbot_env.ROW_CROP_V1_ID, **case.env_kwargs())
        obs, _ = env.reset(seed=case.seed)
        assert np.all(np.isfinite(obs)) and env.unwrapped.route.field == case.field()
    # the check sample_field_case redraws on is -v1's own (rows 0.5 m apart are refused)
    assert not F._valid_on_v1(4, 10.0, 0.5)
    with pytest.raises(ValueError, match="track_width"):
        gym.make(rowbot_env.ROW_CROP_V1_ID, field={"n_rows": 4, "length": 10.0, "spacing": 0.5})


def test_bad_arguments_are_refused_with_a_message():
    with pytest.raises(ValueError, match="unknown row-crop field set 'test'"):
        F.field_set("test")
    with pytest.raises(ValueError, match="group must be one of"):
        F.sample_field_case(np.random.default_rng(0), "hills")
    with pytest.raises(ValueError, match="amplitude and wavelength must both be non-zero"):
        F.FieldCase("plant", 4, 10.0, 0.75, 0.0, (0.0, 0.0), 0.0, (1.0,) * 6, "slow", 0,
                    amplitude=0.1, wavelength=10.0)
    with pytest.raises(ValueError, match="amplitude and wavelength must both be non-zero"):
        F.FieldCase("curved", 4, 10.0, 0.75, 0.0, (0.0, 0.0), 0.0, (1.0,) * 6, "slow", 0)
    with pytest.raises(TypeError, match="RandomField needs an environment of"):
        F.RandomField(gym.make(rowbot_env.FIGURE_EIGHT_ID))
    with pytest.raises(ValueError, match="groups must be a non-empty list"):
        F.RandomField(gym.make(rowbot_env.ROW_CROP_V1_ID), groups=("hills",))


def _row_crop_configs():
    import yaml

    for conf in sorted((ROOT / "agents" / "configs").glob("*.yml")):
        for env_id in yaml.safe_load(conf.read_text()):
            if env_id in F.ROW_CROP_IDS:
                yield conf, env_id


@pytest.mark.parametrize("conf,env_id", list(_row_crop_configs()),
                         ids=lambda v: getattr(v, "stem", v))
def test_no_training_draw_is_a_validation_or_held_out_case(conf, env_id):
    """Each row-crop config's training env (its field, wrappers and seeds in
    [0, MAX_TRAINING_SEED)) over many episodes: no field, slope and plant of a fixed case,
    no start seed of one."""
    from rowbot_agents.train import RANDOM_FIELD, EnvRecipe, load_hyperparams, wrap

    algo = next(a for a in ("td3", "sac", "ppo") if a in conf.stem)  # ppo.yml, residual_sac.yml
    recipe = EnvRecipe.from_params(env_id, load_hyperparams(conf, env_id, algo))
    fixed = F.field_set("held_out") + F.field_set("validation")
    keys, seeds = {_field_key(c) for c in fixed}, {c.seed for c in fixed}
    env = wrap(gym.make(env_id, **recipe.env_kwargs), recipe.wrappers)
    drawn = 40 if RANDOM_FIELD in dict(recipe.wrappers) else 1
    groups = set()
    for k in range(drawn):
        _, info = env.reset(seed=MAX_TRAINING_SEED - 1 - k if k < 2 else None)
        assert _field_key(env) not in keys
        if "field_case" in info:
            assert info["field_case"]["seed"] < MAX_TRAINING_SEED
            assert info["field_case"]["seed"] not in seeds
            groups.add(info["field_case"]["group"])
    asked = (dict(recipe.wrappers)[RANDOM_FIELD] or {}).get("groups", F.STRAIGHT_GROUPS) \
        if drawn > 1 else ()
    assert drawn == 1 or groups == set(asked)  # the draws do vary the field


def test_random_field_draws_by_its_seed_and_runs_a_fixed_set_in_turn():
    def draws(seed, n=6):
        env = F.RandomField(gym.make(rowbot_env.ROW_CROP_V1_ID))
        out = [env.reset(seed=seed)[1]["field_case"]]
        return out + [env.reset()[1]["field_case"] for _ in range(n - 1)]

    first = draws(3)
    assert first == draws(3) and first != draws(4)
    assert all(c["seed"] < MAX_TRAINING_SEED for c in first)
    assert len({c["group"] for c in draws(5, 12)}) > 2
    val = F.field_set("validation")
    env = F.RandomField(gym.make(rowbot_env.ROW_CROP_V1_ID), cases="validation", index=1,
                        stride=2)
    for k in [(1 + 2 * j) % len(val) for j in range(len(val) + 1)]:  # in turn, wrapping
        _, info = env.reset(seed=123)
        assert info["field_case"] == val[k].as_dict()
        assert env.unwrapped.route.field == val[k].field()
        assert env.unwrapped.config["slope_rad"] == val[k].slope_rad


def test_training_with_random_fields_validates_on_the_validation_fields(tmp_path):
    from rowbot_agents.train import (RANDOM_FIELD, EnvRecipe, load_hyperparams, train,
                                     validation_specs)

    conf = ROOT / "agents/configs/ppo_rowcrop_fields.yml"
    params = load_hyperparams(conf, rowbot_env.ROW_CROP_V1_ID, "ppo")
    recipe = EnvRecipe.from_params(rowbot_env.ROW_CROP_V1_ID, params)
    specs = validation_specs(recipe.wrappers, 1, 4)
    assert specs[0] == (RANDOM_FIELD, {"cases": "validation", "index": 1, "stride": 4})
    assert not any("RandomPlant" in name for name, _ in specs)
    venv, n = recipe.validation_env()
    assert n == len(F.field_set("validation"))
    venv.close()
    result = train("ppo", rowbot_env.ROW_CROP_V1_ID, conf_file=conf,
                   overrides={"env_kwargs": {"max_episode_steps": 30},
                              "policy_kwargs": {"net_arch": [16]}, "batch_size": 32,
                              "n_steps": 32, "n_envs": 2, "n_epochs": 1},
                   n_timesteps=64, log_folder=tmp_path, eval_freq=64, save_freq=0)
    assert result.model.num_timesteps >= 64
    assert (result.run_dir / "best_model.zip").exists()


def test_compare_runs_the_row_crop_on_the_held_out_fields(tmp_path):
    """Smoke setting: 1 s per run. Baselines on -v1, an agent of -v0 on -v0, one table per
    group; the figure eight's --plants keeps its plant table."""
    from rowbot_scripts import compare

    out = tmp_path / "out"
    assert compare.main(["--plants", "held_out", "--tasks", "row_crop", "figure_eight",
                         "--duration", "1", "--no-figures", "--no-progress", "--out", str(out),
                         "--controllers", "kinematic", "ppo_rowcrop", "ppo_rowcrop_v1"]) == 0
    table = (out / "table.md").read_text()
    n = len(F.field_set("held_out"))
    for group in F.FIELD_GROUPS:
        assert f"### {group} ({F.FIELD_SETS['held_out']['per_group']} cases)" in table
    assert f"### all {n} cases" in table
    assert f"| kinematic | {rowbot_env.ROW_CROP_V1_ID} | {n} |" in table
    assert f"| ppo_rowcrop | {rowbot_env.ROW_CROP_ID} | {n} |" in table
    assert f"| ppo_rowcrop_v1 | {rowbot_env.ROW_CROP_V1_ID} | {n} |" in table
    assert "Per plant set (held_out)" in table  # the figure eight, unchanged
    import csv

    runs = list(csv.DictReader((out / "runs.csv").open()))
    crop = [r for r in runs if r["task"].startswith("row_crop")]
    assert len(crop) == 3 * n and {r["task"] for r in crop} == {"row_crop", "row_crop_v1"}
    assert sorted({int(r["seed"]) for r in crop}) == [c.seed for c in F.field_set("held_out")]
