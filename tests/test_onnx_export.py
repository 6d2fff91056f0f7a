"""rowbot_agents.export: every shipped agent as an ONNX file that onnxruntime runs to the
loader's numbers (1000 observations of the agent's own rollouts of its task, within
1e-5); a residual agent's file is its correction only, the baseline outside; bad input
is refused with a clear error."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("onnx")
ort = pytest.importorskip("onnxruntime")

import gymnasium as gym  # noqa: E402

import rowbot_agents  # noqa: E402
import rowbot_env  # noqa: E402, F401  (registers the ids)
from rowbot_agents import pretrained  # noqa: E402

STEPS = 1000
TOLERANCE = 1e-5


def rollout(agent, env, steps=STEPS, seed=0):
    """The agent's own rollout: observations, episode starts, its commands and, for a
    residual agent, the baseline's commands and the model's actions of every step."""
    record = {"obs": [], "start": [], "command": [], "base": [], "action": []}
    if agent.residual is not None:
        base_of, act_of = agent.residual.base, agent._act

        def base(obs, starts):
            out = base_of(obs, starts)
            record["base"].append(out[0].copy())
            return out

        def act(x, deterministic):
            out = act_of(x, deterministic)
            record["action"].append(out[0].copy())
            return out

        agent.residual.base, agent._act = base, act
    obs, _ = env.reset(seed=seed)
    start = True
    for _ in range(steps):
        command, _ = agent.predict(obs, episode_start=np.array([start]), deterministic=True)
        record["obs"].append(obs)
        record["start"].append(start)
        record["command"].append(command)
        obs, _, terminated, truncated, _ = env.step(command)
        start = terminated or truncated
        if start:
            obs, _ = env.reset()
    return {k: np.asarray(v) for k, v in record.items()}


@pytest.mark.parametrize("name", pretrained.available())
def test_every_shipped_agent_runs_in_onnxruntime_as_the_loader_does(name, tmp_path):
    card = pretrained.card(name)["pipeline"]
    env = gym.make(card["env_id"])
    agent = rowbot_agents.load(name, env)
    info = rowbot_agents.export(name, tmp_path / f"{name}.onnx", env=env)
    assert info.path.is_file() and info.name == name
    data = rollout(agent, env)
    assert data["obs"].shape == (STEPS, card["obs_dim"])
    session = ort.InferenceSession(str(info.path), providers=["CPUExecutionProvider"])
    feed = {"observation": data["obs"].astype(np.float32)}
    if card["residual"] is None:
        assert info.residual is None and list(info.outputs) == ["command"]
        (command,) = session.run(["command"], feed)
        gap = np.abs(command - data["command"]).max()
    else:
        assert list(info.inputs) == ["observation", "baseline_command"]
        assert list(info.outputs) == ["correction"]
        assert "correction network only" in str(info) and card["residual"]["baseline"] in str(info)
        feed["baseline_command"] = data["base"].astype(np.float32)
        (correction,) = session.run(["correction"], feed)
        scale = np.asarray(card["residual"]["scale"])
        expected = scale * np.clip(data["action"], -1.0, 1.0)  # the loader's correction
        gap = np.abs(correction - expected).max()
        limit = np.asarray(info.residual["limit"])  # the documented loop: add, then clip
        command = np.clip(data["base"] + correction, -limit, limit)
        assert np.abs(command - data["command"]).max() < TOLERANCE
    print(f"{name}: max |onnx - loader| = {gap:.2e}")
    assert gap < TOLERANCE


def test_the_file_says_what_it_holds(tmp_path):
    import onnx

    info = rowbot_agents.export("residual_ppo_kinematic", tmp_path / "r.onnx")
    meta = {p.key: p.value for p in onnx.load(str(info.path)).metadata_props}
    assert meta["rowbot.agent"] == "residual_ppo_kinematic"
    assert "NOT the baseline controller 'kinematic'" in meta["rowbot.description"]


def test_a_trusted_user_zip_exports_and_an_untrusted_one_is_refused(tmp_path):
    user = tmp_path / "mine.zip"
    shutil.copy(pretrained.DIRECTORY / "sac.zip", user)  # a bare zip: a direct agent
    with pytest.raises(PermissionError, match="trust=True"):
        rowbot_agents.export(user, tmp_path / "mine.onnx")
    assert not (tmp_path / "mine.onnx").exists()
    info = rowbot_agents.export(user, tmp_path / "mine.onnx", trust=True)
    agent = rowbot_agents.load(str(user), trust=True)
    obs = np.random.default_rng(0).normal(size=(50, agent.obs_dim)).astype(np.float32)
    (command,) = ort.InferenceSession(str(info.path)).run(None, {"observation": obs})
    assert np.abs(command - agent.predict(obs)[0]).max() < TOLERANCE


def test_bad_input_is_refused_clearly(tmp_path):
    with pytest.raises(ValueError, match="unknown agent 'nope'"):
        rowbot_agents.export("nope", tmp_path / "a.onnx")
    with pytest.raises(FileNotFoundError, match="does not exist"):
        rowbot_agents.export("sac", tmp_path / "missing" / "a.onnx")
    with pytest.raises(IsADirectoryError):
        rowbot_agents.export("sac", tmp_path)
    with pytest.raises(TypeError, match="shipped agent's name"):
        rowbot_agents.export(42, tmp_path / "a.onnx")
    agent = rowbot_agents.load("sac")
    stacked = type(agent)(agent.model, {**agent.pipeline, "frame_stack": 2}, None, None, "s")
    with pytest.raises(ValueError, match="stacks 2 frames"):
        rowbot_agents.export(stacked, tmp_path / "a.onnx")


def test_a_bare_sb3_model_exports_as_a_direct_agent_on_its_input(tmp_path):
    model = rowbot_agents.load("ppo_rowcrop").model  # no normalisation: the raw input
    info = rowbot_agents.export(model, tmp_path / "m.onnx")
    obs = np.random.default_rng(1).normal(size=(50, 24)).astype(np.float32)
    (command,) = ort.InferenceSession(str(info.path)).run(None, {"observation": obs})
    expected, _ = model.predict(obs, deterministic=True)
    assert np.abs(command - expected).max() < TOLERANCE
