"""``rowbot-train --progress`` and ``wall.json`` (issue 20, section 4): the bar is drawn
during training (not only at the end), its total is the step count the run reaches (PPO
ends on a whole rollout: no 20,480/20,000), a resumed run counts on from its steps, and a
rerun with nothing left to train records no training session in ``wall.json``."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.callbacks import BaseCallback  # noqa: E402

from rowbot_agents.callbacks import planned_end  # noqa: E402
from rowbot_agents.train import cpu_model, main, train  # noqa: E402

SMALL = {"env_kwargs": {"max_episode_steps": 40}, "policy_kwargs": {"net_arch": [16]},
         "batch_size": 32, "n_envs": 2, "n_steps": 64, "n_epochs": 1}
"""PPO with rollouts of 64 x 2 = 128 steps, short episodes and a tiny network."""


class ReadStderr(BaseCallback):
    """Reads what reached stderr by the time the run has ``at`` steps (mid-training)."""

    def __init__(self, capsys, at: int) -> None:
        super().__init__()
        self.capsys, self.at, self.seen = capsys, at, None

    def _on_step(self) -> bool:
        if self.seen is None and self.num_timesteps >= self.at:
            self.seen = self.capsys.readouterr().err
        return True


def test_the_bar_shows_during_training_and_ends_at_the_steps_run(tmp_path, capsys):
    probe = ReadStderr(capsys, at=300)
    result = train("ppo", overrides=SMALL, n_timesteps=300, log_folder=tmp_path,
                   eval_freq=0, save_freq=0, progress=True, verbose=1, callbacks=[probe])
    assert result.model.num_timesteps == 384  # 300 asked: three rollouts of 128
    mid = probe.seen
    assert mid is not None, "the run never reached 300 steps"
    # drawn before training ended (at the second rollout's end), against the real end
    assert "256/384" in mid, f"no bar at 256 of 384 steps on stderr mid-training: {mid!r}"
    assert "300 steps asked, 384 run: PPO collects 128 steps at a time" in mid
    end = capsys.readouterr()
    assert "384/384" in end.err and "/300" not in mid + end.err
    assert "rollout/" not in end.err, "SB3's log tables belong on stdout, above the bar"


def test_a_resumed_run_counts_on_and_a_rerun_records_no_empty_session(tmp_path, capsys):
    kw = dict(overrides=SMALL, log_folder=tmp_path, eval_freq=0, save_freq=128)
    first = train("ppo", n_timesteps=256, **kw)
    walls = json.loads((first.run_dir / "wall.json").read_text())
    assert [(w["from_steps"], w["to_steps"]) for w in walls] == [(0, 256)]
    capsys.readouterr()
    more = train("ppo", n_timesteps=512, progress=True, **kw)
    assert more.resumed_from == 256 and more.trained
    err = capsys.readouterr().err
    assert "256/512" in err and "512/512" in err and "0/256" not in err

    again = train("ppo", n_timesteps=512, **kw)  # the same -n: nothing left to train
    assert not again.trained and again.wall_seconds == 0.0
    walls = json.loads((first.run_dir / "wall.json").read_text())
    assert [(w["from_steps"], w["to_steps"]) for w in walls] == [(0, 256), (256, 512)]
    assert all(w["wall_seconds"] > 0 for w in walls)
    assert all(w["machine"].startswith(cpu_model() + ", ") for w in walls)  # names the CPU

    args = ["--algo", "ppo", "-n", "512", "-f", str(tmp_path), "--eval-freq", "0",
            "--save-freq", "128", "-v", "0", "-params",
            *[f"{k}:{v!r}" for k, v in SMALL.items()]]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "nothing to train, the run already holds 512 steps" in out, out
    assert len(json.loads((first.run_dir / "wall.json").read_text())) == 2


def test_planned_end_follows_each_algorithm_s_chunks():
    class OnPolicy:
        n_steps, n_envs = 2048, 1

    class Unit:
        def __init__(self, value):
            self.value = value

    class Freq:
        def __init__(self, frequency, unit):
            self.frequency, self.unit = frequency, Unit(unit)

    class OffPolicy:
        def __init__(self, frequency, unit, n_envs):
            self.train_freq, self.n_envs = Freq(frequency, unit), n_envs

    assert planned_end(OnPolicy(), 0, 20_000) == (20_480, 2048)
    assert planned_end(OnPolicy(), 20_480, 20_000) == (20_480, 2048)  # nothing to run
    assert planned_end(OffPolicy(1, "step", 4), 0, 1001) == (1004, 4)
    assert planned_end(OffPolicy(1, "episode", 1), 0, 1000) is None
