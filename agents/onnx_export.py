"""A learned agent as one ONNX file: :func:`export` (``rowbot_agents.export``).

The graph holds the agent's whole pipeline from the raw observation of the environment
(the robot's measurements, as the env builds its observation) to the physical command
``(u [m/s], omega [rad/s])``, exactly as :class:`rowbot_agents.policy.AgentPolicy` runs it:

1. the observation normalisation of ``VecNormalize`` (in float64, as the loader does it:
   ``clip((x - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)``, then float32);
2. the SB3 policy's deterministic action (Stable-Baselines3's documented export route:
   ``torch.onnx.export`` of a small ``torch.nn.Module`` that wraps ``model.policy`` in eval
   mode and calls it with ``deterministic=True``);
3. SB3's post-processing (a squashed policy's ``unscale_action``, else the clip to the
   action space) and the inverse of Gymnasium's ``RescaleAction`` if the agent was
   trained inside it.

**Residual agents: the correction network only.** A residual agent's command is
``clip(baseline_command + correction, -limit, limit)``; its baseline is a NumPy paper
controller with a memory (the adaptive estimator's θ̂ and filters) that cannot go inside
the graph. The file then takes the baseline's command as a second input (the network sees
it, divided by the command limits) and returns the ``correction``
``scale * clip(action, -1, 1)`` only: the caller runs the baseline
(``rowbot_baselines.make(baseline, env)``, reset at each episode's start), adds the
correction and clips to the command limits. The returned :class:`OnnxExport` says which.

Needs the ``export`` extra (``pip install "rowbot-env[export]"``: onnx, onnxruntime) and
torch (the ``train`` extra).
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

OPSET = 17
"""The ONNX opset of the exported files (onnxruntime >= 1.14 runs it)."""


@dataclass(frozen=True)
class OnnxExport:
    """What :func:`export` wrote: the file, its inputs and outputs, and for a residual
    agent what the caller must add. ``str()`` is :attr:`description`."""

    path: Path
    name: str
    inputs: dict[str, tuple[Any, ...]]
    """Input name: shape (``"n"``: any batch size), all float32."""
    outputs: dict[str, tuple[Any, ...]]
    """Output name: shape, float32."""
    residual: dict[str, Any] | None = None
    """``None`` (the output is the command), or the residual baseline's ``baseline``,
    ``scale``, ``gains`` and the command ``limit``: the output is the correction only."""
    description: str = field(default="", compare=False)

    def __str__(self) -> str:
        return self.description


def _agent_of(name_or_model: Any, env: Any, trust: bool) -> Any:
    """An :class:`AgentPolicy` for a shipped name, a user's zip path, an ``AgentPolicy``
    or an SB3 model (a direct agent on the raw observation)."""
    from .policy import AgentPolicy

    if isinstance(name_or_model, AgentPolicy):
        return name_or_model
    if isinstance(name_or_model, (str, Path)):
        from . import load

        return load(str(name_or_model), env, trust=trust)
    if hasattr(name_or_model, "policy") and hasattr(name_or_model, "observation_space"):
        obs_dim = int(np.prod(name_or_model.observation_space.shape))
        pipeline = {"algo": type(name_or_model).__name__.lower(), "env_id": "",
                    "residual": None, "frame_stack": None, "obs_dim": obs_dim}
        return AgentPolicy(name_or_model, pipeline, None, env, "model")
    raise TypeError(f"export needs a shipped agent's name, the path of an SB3 .zip, an "
                    f"AgentPolicy (rowbot_agents.load) or an SB3 model; got "
                    f"{type(name_or_model).__name__}")


def _unrescale(rescale: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """``(intercept, gradient)`` of Gymnasium's ``rescale_box`` (float32, finite bounds):
    the command is ``(action - intercept) / gradient``."""
    low = np.asarray(rescale["low"], np.float32)
    high = np.asarray(rescale["high"], np.float32)
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise ValueError("cannot export RescaleAction of an unbounded command box")
    new_min = np.full(low.shape, np.float32(rescale["min_action"]))
    new_max = np.full(low.shape, np.float32(rescale["max_action"]))
    gradient = ((new_max - new_min) / (high.astype(np.float64) - low)).astype(np.float32)
    intercept = (gradient * -low + new_min).astype(np.float32)
    return intercept, gradient


def _module(agent: Any) -> Any:
    """The torch module of the whole pipeline of ``agent`` (eval mode)."""
    import torch

    policy = agent.model.policy
    space = agent.model.action_space
    norm = agent.norm
    rescale = agent.pipeline.get("action_rescale")
    residual = agent.residual

    def const(value: Any, dtype: Any = torch.float32) -> Any:
        return torch.as_tensor(np.asarray(value), dtype=dtype)

    class Pipeline(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.policy = policy
            if norm is not None:
                self.register_buffer("mean", const(norm["mean"], torch.float64))
                self.register_buffer("std", const(np.sqrt(norm["var"] + norm["epsilon"]),
                                                  torch.float64))
                self.clip_obs = float(norm["clip_obs"])
            self.register_buffer("low", const(space.low))
            self.register_buffer("high", const(space.high))
            if rescale is not None:
                intercept, gradient = _unrescale(rescale)
                self.register_buffer("intercept", const(intercept))
                self.register_buffer("gradient", const(gradient))
            if residual is not None:
                self.register_buffer("limit", const(residual.limit, torch.float64))
                self.register_buffer("scale", const(residual.scale, torch.float64))

        def forward(self, observation: Any, baseline_command: Any = None) -> Any:
            x = observation
            if residual is not None:  # ResidualCommand.observe, in float64 then float32
                x = torch.cat([x.double(), baseline_command.double() / self.limit], dim=-1)
                x = x.float()
            if norm is not None:
                x = ((x.double() - self.mean) / self.std).clamp(-self.clip_obs, self.clip_obs)
                x = x.float()
            out = self.policy(x, deterministic=True)  # SB3's export route
            action = (out[0] if isinstance(out, tuple) else out).reshape(-1, 2)
            if policy.squash_output:
                action = self.low + 0.5 * (action + 1.0) * (self.high - self.low)
            else:
                action = torch.minimum(torch.maximum(action, self.low), self.high)
            if rescale is not None:
                action = (action - self.intercept) / self.gradient
            if residual is not None:
                action = (self.scale * action.double().clamp(-1.0, 1.0)).float()
            return action

    module = Pipeline()
    module.eval()
    return module


def _describe(agent: Any, path: Path, residual: dict[str, Any] | None) -> str:
    head = f"{path}: the agent {agent.name!r} ({agent.pipeline['algo']}"
    if agent.pipeline.get("env_id"):
        head += f", {agent.pipeline['env_id']}"
    head += f") as ONNX (opset {OPSET}); input 'observation' float32 (n, {agent.obs_dim})"
    if residual is None:
        return (head + " (the env's raw observation); output 'command' float32 (n, 2): "
                "(u [m/s], omega [rad/s]) with the normalisation, the deterministic policy "
                "and the rescaling/clipping to the command box inside.")
    return (head + " and 'baseline_command' float32 (n, 2); output 'correction' float32 "
            "(n, 2). RESIDUAL AGENT: the file holds the correction network only, NOT the "
            f"baseline controller {residual['baseline']!r} (NumPy, with a memory). Run "
            f"rowbot_baselines.make({residual['baseline']!r}, env"
            + (f", **{residual['gains']}" if residual["gains"] else "")
            + ") on the same observation (reset at each episode's start) and apply "
            f"command = clip(baseline_command + correction, -limit, limit), limit = "
            f"{residual['limit']}; correction = scale * clip(action, -1, 1), scale = "
            f"{residual['scale']}.")


def export(name_or_model: Any, path: str | Path, *, env: Any = None, trust: bool = False,
           verbose: bool = False) -> OnnxExport:
    """Write a learned agent as an ONNX file of its whole pipeline, raw observation to
    command (see the module's docstring), runnable with onnxruntime alone.

    A **residual** agent's baseline controller (NumPy, stateful) is not in the file: it
    takes the baseline's command as a second input ``baseline_command`` and returns the
    ``correction`` only; the caller computes
    ``clip(baseline_command + correction, -limit, limit)`` (limit and baseline are in the
    returned description and in the file's metadata).

    Arguments:
        name_or_model: a shipped agent's name (``rowbot_agents.pretrained.available()``),
            the path of a user's SB3 ``.zip`` (``trust=True`` required, as for
            ``rowbot_agents.load``), an agent of ``rowbot_agents.load`` or an SB3 model
            (then a direct agent on the raw observation).
        path: the ``.onnx`` file to write; its folder must exist.
        env: the environment a residual agent's baseline is built for (its command
            limits; default the task's nominal environment).
        trust: allow loading a user's zip (it is unpickled, which can run any code).
        verbose: also print the description.

    Returns:
        An :class:`OnnxExport` (``str()`` of it: what the file computes, what to add).
    """
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(f"cannot write {str(path)!r}: the folder "
                                f"{str(path.parent)!r} does not exist")
    if path.is_dir():
        raise IsADirectoryError(f"{str(path)!r} is a folder; give the .onnx file to write")
    try:
        import onnx
        import torch
    except ImportError as why:  # pragma: no cover (the extras are installed in CI)
        raise ImportError(f"rowbot_agents.export needs torch, onnx and onnxruntime: pip "
                          f"install 'rowbot-env[train,export]' ({why})") from why
    agent = _agent_of(name_or_model, env, trust)
    if agent.stack > 1:
        raise ValueError(f"cannot export {agent.name!r}: it stacks {agent.stack} frames, "
                         f"a memory outside the graph that export does not write")
    if tuple(agent.model.action_space.shape) != (2,):
        raise ValueError(f"cannot export {agent.name!r}: its action space "
                         f"{agent.model.action_space} is not a (u, omega) Box")

    residual = None
    observation = torch.zeros((1, agent.obs_dim), dtype=torch.float32)
    args: tuple[Any, ...] = (observation,)
    inputs: dict[str, tuple[Any, ...]] = {"observation": ("n", agent.obs_dim)}
    if agent.residual is not None:
        residual = {"baseline": agent.residual.baseline_name,
                    "scale": agent.residual.scale.tolist(), "gains": agent.residual.gains,
                    "limit": agent.residual.limit.tolist()}
        args = (observation, torch.zeros((1, 2), dtype=torch.float32))
        inputs["baseline_command"] = ("n", 2)
    output = "correction" if residual is not None else "command"
    policy = agent.model.policy
    was_training = policy.training
    policy.set_training_mode(False)
    try:
        with torch.no_grad(), warnings.catch_warnings():
            # torch.distributions' argument checks are Python branches on constant shapes:
            # the tracer warns about each; the test compares the file with the loader.
            warnings.simplefilter("ignore", torch.jit.TracerWarning)
            torch.onnx.export(_module(agent), args, str(path), dynamo=False,
                              input_names=list(inputs), output_names=[output],
                              dynamic_axes={k: {0: "n"} for k in [*inputs, output]},
                              opset_version=OPSET)
    finally:
        policy.set_training_mode(was_training)

    description = _describe(agent, path, residual)
    graph = onnx.load(str(path))
    meta = {"rowbot.agent": agent.name, "rowbot.pipeline": json.dumps(agent.pipeline),
            "rowbot.residual": json.dumps(residual), "rowbot.description": description}
    for key, value in meta.items():
        graph.metadata_props.add(key=key, value=value)
    graph.doc_string = description
    onnx.checker.check_model(graph)
    onnx.save(graph, str(path))
    if verbose:
        print(description)
    return OnnxExport(path, agent.name, inputs, {output: ("n", 2)}, residual, description)
