"""Issue 17's agent bar on the held-out row-crop fields: the direct agents trained on drawn
fields (``agents/configs/*_rowcrop_fields.yml``), their cards and what
docs/learned_agents.md says of them."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")

from rowbot_agents import pretrained  # noqa: E402
from rowbot_agents.field_sets import field_set, field_table  # noqa: E402
from rowbot_agents.policy import PIPELINE_KEYS  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "learned_agents.md"
BAR_AGENTS = ("ppo_rowcrop_fields", "sac_rowcrop_fields")
CPU_LIMIT_S = 30 * 60  # "each trained in <= 30 min on this machine"
ROW = re.compile(r"^\| ([^|`]+?) \| (RowBot/RowCrop-v[01]) \| (\d+) \| ([\d.]+) \| ([\d.]+) \| "
                 r"(\d+)/\d+ \| (\d+)/\d+ \| ([\d.]+) \|", re.M)


def _cpu_seconds(training: dict) -> float:
    """The CPU time that made the agent: its run's sessions and, for a run started from
    another model's weights (``rowbot-train --init-from``), that model's whole run too
    (``init_runs``, every session of it, also those past the checkpoint used)."""
    return sum(r["cpu_seconds"] for r in training["runs"] + training.get("init_runs", []))


def _held_out_all(name: str) -> dict:
    (row,) = [r for r in pretrained.card(name)["evaluation"]["held_out"] if r["group"] == "all"]
    return row


def _over_all_cases_table() -> str:
    """The held-out table over all cases of "The row-crop protocol"."""
    protocol = DOC.read_text().split("## The row-crop protocol", 1)[1].split("\n## ", 1)[0]
    return protocol.split("Over all cases:", 1)[1].split("\n\n", 2)[1]


def test_the_bar_agents_are_shipped_from_their_field_configs_on_all_held_out_fields():
    held_out = field_set("held_out")
    for name in BAR_AGENTS:
        assert name in pretrained.available(), f"{name} is not shipped"
        card = pretrained.card(name)
        training = card["training"]
        assert training["env_id"] == "RowBot/RowCrop-v1"
        # its own config, or a fine-tuning of it (``<name>_fine.yml``, from ``<name>.yml``'s run)
        assert Path(training["conf_file"]).name in (f"{name}.yml", f"{name}_fine.yml")
        if Path(training["conf_file"]).stem.endswith("_fine"):
            assert training["init_from"] and training["init_runs"], (
                f"{name} is a fine-tuning: its card must name the model it started from "
                f"and that model's training sessions")
        assert training["algo"] == name.split("_")[0]
        assert any("RandomField" in next(iter(w)) for w in training["hyperparams"]["env_wrapper"])
        setting = card["evaluation"]["held_out_setting"]
        assert setting["cases"] == [c.seed for c in held_out] and setting["duration_s"] is None
        assert _held_out_all(name)["n"] == len(held_out)


def test_the_held_out_table_holds_every_row_crop_card_s_numbers():
    table = _over_all_cases_table()
    cards = [n for n in pretrained.available()
             if "held_out_setting" in pretrained.card(n)["evaluation"]]
    assert set(BAR_AGENTS) <= set(cards)
    for name in cards:
        line = field_table([_held_out_all(name)], "all").splitlines()[-1]
        assert line in table, f"docs/learned_agents.md's held-out table lacks {line}"


def _verdict(ok: bool, value: str) -> str:
    return f"{'met' if ok else 'missed'} ({value})"


def test_the_bar_table_says_met_or_missed_as_the_cards_and_the_baselines_give():
    """Each bar agent's row of the bar table, recomputed from its card (CPU time and
    held-out numbers) and the baselines' rows of the held-out table: the best baseline's
    lateral RMS is the least among the baselines that finish every field."""
    shipped = set(pretrained.available())
    rows = ROW.findall(_over_all_cases_table())
    baselines = [float(r[7]) for r in rows if r[0] not in shipped and r[5] == r[2]]
    assert len(baselines) >= 5  # the dynamic, adaptive, MRAC, pure-pursuit, ... rows
    best = min(baselines)
    text = DOC.read_text()
    for name in BAR_AGENTS:
        card, row = pretrained.card(name), _held_out_all(name)
        cpu = _cpu_seconds(card["training"])
        lateral = round(100 * row["lateral_rms_median"], 2)
        cells = [_verdict(cpu <= CPU_LIMIT_S, f"{cpu:.0f} s CPU"),
                 _verdict(row["finished"] == row["n"], f"{row['finished']}/{row['n']}"),
                 _verdict(row["weeds_treated"] >= 0.99, f"{100 * row['weeds_treated']:.1f} %"),
                 _verdict(row["crop_damage"] == 0, f"{row['crop_damage']:.2f} per run"),
                 _verdict(lateral <= best, f"{lateral:.2f} vs {best:.2f} cm")]
        expected = f"| `{name}` | " + " | ".join(cells) + " |"
        assert expected in text, f"docs/learned_agents.md's bar table lacks {expected}"


def test_the_field_configs_hold_what_their_cards_trained():
    """The shipped card's hyperparameters are its config file's (nothing but the steps,
    which a run stopped early records as the steps it reached)."""
    from rowbot_agents.train import load_hyperparams

    for name in BAR_AGENTS:
        training = pretrained.card(name)["training"]
        conf = ROOT / "agents" / "configs" / Path(training["conf_file"]).name
        params = json.loads(json.dumps(load_hyperparams(conf, training["env_id"],
                                                        training["algo"])))
        assert params == training["hyperparams"]
        assert training["timesteps"] <= params["n_timesteps"] + params.get("n_steps", 0) * \
            params["n_envs"]
        # training-only keywords may reshape the reward, never the task the agent is
        # evaluated on: the dynamics, observation and fields are the id's defaults, and the
        # shipped pipeline (what evaluation rebuilds) holds no environment keywords
        shaped = set(params.get("env_kwargs") or {})
        assert all(key.startswith("reward_") for key in shaped), shaped
        assert set(pretrained.card(name)["pipeline"]) == set(PIPELINE_KEYS) | {"action_rescale"}
