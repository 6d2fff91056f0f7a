"""Issue 17's -v1 twins of the -v0 agents: their configs, the default study running them
in place of the -v0 agents (rowbot-compare), and the figure eight's -v1 runs in the
study's figure-eight table."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rowbot_agents.train import load_hyperparams
from rowbot_scripts import compare

ROOT = Path(__file__).resolve().parents[1]

V1_CONFIGS = [("ppo.yml", "RowBot/FigureEight", "ppo"), ("sac.yml", "RowBot/FigureEight", "sac"),
              ("residual_ppo.yml", "RowBot/FigureEight", "ppo"),
              ("residual_ppo_kinematic.yml", "RowBot/FigureEight", "ppo"),
              ("residual_ppo_rowcrop.yml", "RowBot/RowCrop", "ppo")]


@pytest.mark.parametrize("conf, task, algo", V1_CONFIGS)
def test_a_v1_config_entry_has_the_hyperparameters_of_its_v0_entry(conf, task, algo):
    path = ROOT / "agents" / "configs" / conf
    assert load_hyperparams(path, f"{task}-v1", algo) == load_hyperparams(path, f"{task}-v0", algo)


def test_a_figure_eight_v1_run_is_filed_under_the_study_figure_eight_from_the_same_start():
    from rowbot_agents.evaluation import run_episode

    run = compare.Run("figure_eight_v1", "kinematic", 3, "fast", 1.0, table="figure_eight")
    record = compare.run_study_run(compare.RunContext(), run)
    filed = compare.as_study_task(run, record)
    assert (filed.task, filed.env_id) == ("figure_eight", "RowBot/FigureEight-v1")
    v0 = run_episode(compare.BASELINES["kinematic"].factory, "figure_eight", seed=3,
                     dynamics="fast", duration=1.0)
    assert v0.env_id == "RowBot/FigureEight-v0"
    np.testing.assert_array_equal(v0.state[0], record.state[0])  # the same start
    assert v0.config["theta"] == record.config["theta"]


V1_TWINS = {"ppo": "ppo_v1", "ppo_rowcrop": "ppo_rowcrop_v1", "sac": "sac_v1",
            "residual_ppo_adaptive": "residual_ppo_adaptive_v1",
            "residual_ppo_kinematic": "residual_ppo_kinematic_v1",
            "residual_ppo_rowcrop": "residual_ppo_rowcrop_v1"}
"""The shipped -v0 agents and their -v1 twins (docs/learned_agents.md, "The -v0 ids and
their agents")."""


def test_the_default_study_runs_the_v1_twins_in_place_of_the_v0_agents(tmp_path):
    shipped, _ = compare.learned_agents()
    assert {n: shipped[n].replaced_by for n in shipped if shipped[n].replaced_by} == V1_TWINS
    controllers = {**compare.BASELINES, **shipped}
    out = ["--out", str(tmp_path / "out")]
    settings, _ = compare.parse_settings(out, controllers)
    assert not set(V1_TWINS) & set(settings.controllers)
    assert set(V1_TWINS.values()) <= set(settings.controllers)
    assert {"sac_rowcrop", "ppo_rowcrop_fields", "kinematic"} <= set(settings.controllers)
    held_out, _ = compare.parse_settings([*out, "--plants", "held_out"], controllers)
    assert set(V1_TWINS) | set(V1_TWINS.values()) <= set(held_out.controllers)  # every card
    named, _ = compare.parse_settings([*out, "--controllers", "ppo", "ppo_v1"], controllers)
    assert named.controllers == ["ppo", "ppo_v1"]  # a -v0 agent still runs when named
    # each on its own id, in the one figure-eight table
    ids = compare.study_task_ids("figure_eight", lambda task: {
        n: None for n in named.controllers if compare.runs_on(controllers[n], task)})
    assert ids == {"ppo": "figure_eight", "ppo_v1": "figure_eight_v1"}


def test_a_twin_is_the_v1_agent_of_the_same_name_and_task():
    tasks = {"a": ("figure_eight",), "a_v1": ("figure_eight_v1",), "b": ("figure_eight",),
             "b_v1": ("row_crop_v1",), "c": None, "c_v1": None, "d_v1": ("figure_eight_v1",)}
    assert {n: compare._twin(n, tasks) for n in tasks} == {
        "a": "a_v1", "a_v1": None, "b": None, "b_v1": None, "c": "c_v1", "c_v1": None,
        "d_v1": None}


def _eight(card: dict) -> dict:
    e = card["evaluation"]
    slow, fast = (next(r for r in e["nominal"] if r["dynamics"] == d) for d in ("slow", "fast"))
    held = next(r for r in e["held_out"] if r["dynamics"] == "all")
    return {"nominal [cm]": f"{100 * slow['settled_rms_median']:.3f} / "
                            f"{100 * fast['settled_rms_median']:.3f}",
            "settled [cm]": f"{100 * held['settled_median']:.3f}",
            "in band [%]": f"{100 * held['within_tol']:.1f}",
            "runaways": f"{held['runaways']}/{held['n']}",
            "TV": f"{held['tv_median']:.1f}"}


def _rowcrop(card: dict) -> dict:
    e = card["evaluation"]
    (field,) = e["row_crop"]
    held = next(r for r in e["held_out"] if r["group"] == "all")
    return {"field weeds [%]": f"{100 * field['weeds_treated']:.1f}",
            "field lateral [cm]": f"{100 * field['lateral_rms_median']:.3f}",
            "held-out weeds [%]": f"{100 * held['weeds_treated']:.1f}",
            "finished": f"{held['finished']}/{held['n']}",
            "wheels in a row": f"{held['crop_damage']:.2f}",
            "held-out lateral [cm]": f"{100 * held['lateral_rms_median']:.2f}"}


def as_good(v0: dict, v1: dict) -> str:
    """Whether a twin is as good as its -v0 agent on its card's held-out numbers at the
    table's precision: no more runaways (fewer finished), wheels in a row, settled or
    lateral error, no less time in the band or weeds treated."""
    lower = ("settled [cm]", "held-out lateral [cm]", "wheels in a row")
    higher = ("in band [%]", "held-out weeds [%]")
    count = ("runaways",)
    worse = [k for k in v0 if (k in lower and float(v1[k]) > float(v0[k]))
             or (k in higher and float(v1[k]) < float(v0[k]))
             or (k in count and int(v1[k].split("/")[0]) > int(v0[k].split("/")[0]))
             or (k == "finished" and int(v1[k].split("/")[0]) < int(v0[k].split("/")[0]))]
    return "yes" if not worse else "no: " + ", ".join(worse)


def twin_lines() -> list[str]:
    """The rows of docs/learned_agents.md's tables of the twins, from the cards: ``v0 → v1``
    in each cell, then the verdict of :func:`as_good`."""
    from rowbot_agents import pretrained
    from rowbot_agents.ship import is_row_crop, task_of

    lines = []
    for v0, v1 in V1_TWINS.items():
        if v0 == "ppo_rowcrop":  # a new recipe, not a retraining (docs/invariant_observation.md)
            continue
        cells = _rowcrop if is_row_crop(task_of(v0)) else _eight
        a, b = cells(pretrained.card(v0)), cells(pretrained.card(v1))
        lines.append(f"| `{v0}` → `{v1}` | " + " | ".join(f"{a[k]} → {b[k]}" for k in a)
                     + f" | {as_good(a, b)} |")
    return lines


def test_the_docs_tables_of_the_twins_are_their_cards():
    text = (ROOT / "docs" / "learned_agents.md").read_text()
    for line in twin_lines():
        assert line in text, f"docs/learned_agents.md lacks {line}"


def test_a_v1_figure_eight_card_is_evaluated_on_its_own_id():
    """``python -m rowbot_agents.ship NAME --evaluate-only --quick`` regenerates the check of
    a -v1 twin's card: the card was made on -v1 (on -v0 the agent sees another
    observation, and the numbers differ)."""
    import json

    from rowbot_agents import pretrained
    from rowbot_agents.ship import evaluation
    from test_agents import CARD_RTOL, differing_numbers

    card = pretrained.card("ppo_v1")
    again = json.loads(json.dumps(evaluation("ppo_v1", quick=True)))
    assert not differing_numbers(again, card["check"]["evaluation"], CARD_RTOL)
    from rowbot_agents.evaluation import aggregate, evaluate

    (slow,) = aggregate(evaluate({"ppo_v1": lambda env: pretrained.load("ppo_v1", env)},
                                 tasks=("figure_eight",), dynamics=("slow",), seeds=(0,),
                                 duration=10.0))
    (checked,) = [r for r in card["check"]["evaluation"]["nominal"] if r["dynamics"] == "slow"]
    assert differing_numbers(slow["settled_rms_median"], checked["settled_rms_median"], 1e-3)


def test_the_default_study_says_which_v0_agents_it_leaves_out(tmp_path):
    assert compare.main(["--tasks", "figure_eight", "--dynamics", "fast", "--seeds", "0",
                         "--duration", "1", "--no-figures", "--no-progress",
                         "--out", str(tmp_path / "out")]) == 0
    table = (tmp_path / "out" / "table.md").read_text()
    note = "Left out for their -v1 twins (name them with --controllers): " + ", ".join(
        f"{v0} ({v1})" for v0, v1 in sorted(V1_TWINS.items())) + "."
    assert note in table
    rows = [line.split(" | ")[2:4] for line in table.splitlines()
            if line.startswith("| figure_eight | fast |")]
    for v0, v1 in V1_TWINS.items():
        if v0 != "ppo_rowcrop" and v0 != "residual_ppo_rowcrop":
            assert [v1, "FigureEight-v1"] in rows and not any(r[0] == v0 for r in rows)
    assert ["kinematic", "FigureEight-v0"] in rows
