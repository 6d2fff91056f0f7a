"""A trained SB3 model as a policy with the baselines' ``predict``: :class:`AgentPolicy`.

A trained agent acts through a pipeline that training built from wrappers: the residual
baseline (:mod:`rowbot_agents.wrappers`), ``VecNormalize`` and ``VecFrameStack``. A loaded
agent must run the same pipeline on the raw observation of the environment, with one
memory per env that resets at ``episode_start``, as the baselines do. ``AgentPolicy``
holds it, so ``rowbot_agents.evaluation`` and ``evaluate_policy`` run a learned agent exactly like
a paper controller.

A shipped agent is four files in ``agents/pretrained/``: ``<name>.zip`` (the SB3 model, no
replay buffer), ``<name>.npz`` (the observation normalisation, plain arrays: no pickle),
``<name>.json`` and ``<name>.md`` (the model card). :func:`export` writes them from a run
folder of ``rowbot-train``.

Loading an SB3 zip unpickles Python objects, which can run arbitrary code: load only files
you trust. :func:`load_zip` therefore needs ``trust=True``.
"""

from __future__ import annotations

import json
import warnings
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from rowbot_baselines.base import episode_starts

PIPELINE_KEYS = ("algo", "env_id", "residual", "frame_stack", "obs_dim")


class AgentPolicy:
    """An SB3 model behind the pipeline it was trained with.

    Arguments:
        model: the SB3 model (``PPO``, ``SAC``, ``TD3``).
        pipeline: ``algo``, ``env_id``, ``residual`` (``None`` or the keywords of
            :class:`rowbot_agents.wrappers.ResidualCommand`), ``frame_stack`` (``None`` or
            n >= 1), ``obs_dim`` (the environment's observation size) and, optionally,
            ``action_rescale`` (``None`` or ``min_action``, ``max_action`` of Gymnasium's
            ``RescaleAction`` and the command box ``low``, ``high`` it maps to).
        normalization: ``None`` or ``{"mean", "var", "clip_obs", "epsilon"}`` of
            ``VecNormalize``'s observation statistics.
        env: the environment the residual baseline is built for (its ``dt``, ``a``,
            ``command_limit``); needed for a residual agent, else ignored.
        name: a label.
    """

    def __init__(self, model: Any, pipeline: Mapping[str, Any],
                 normalization: Mapping[str, Any] | None = None, env: Any = None,
                 name: str = "agent") -> None:
        missing = sorted(set(PIPELINE_KEYS) - set(pipeline))
        if missing:
            raise ValueError(f"pipeline lacks {missing}; it needs {list(PIPELINE_KEYS)}")
        self.model = model
        self.pipeline = dict(pipeline)
        self.name = name
        self.obs_dim = int(pipeline["obs_dim"])
        self.residual = None
        if pipeline["residual"] is not None:
            if env is None:
                raise ValueError(f"the residual agent {name!r} needs env= (the environment its "
                                 f"baseline runs on)")
            from .wrappers import ResidualCommand

            self.residual = ResidualCommand(env, **pipeline["residual"])
        self.norm = None if normalization is None else {
            k: np.asarray(normalization[k], dtype=np.float64)
            for k in ("mean", "var", "clip_obs", "epsilon")}
        self.stack = int(pipeline["frame_stack"] or 1)
        self._frames: np.ndarray | None = None
        self._torch: tuple[Any, Any] | None = None  # (device, deterministic forward): _fast
        self._unscale = None  # the model acts in [min, max]: Gymnasium's RescaleAction
        rescale = pipeline.get("action_rescale")
        if rescale is not None:
            from gymnasium.spaces import Box
            from gymnasium.wrappers.utils import rescale_box

            box = Box(np.array(rescale["low"], np.float32), np.array(rescale["high"], np.float32))
            self._unscale = rescale_box(box, np.float32(rescale["min_action"]),
                                        np.float32(rescale["max_action"]))[2]

    def reset(self) -> None:
        """Forget every env's memory."""
        self._frames = None
        if self.residual is not None:
            self.residual.controller.reset()

    def features(self, observation: np.ndarray,
                 episode_start: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
        """The model's input for raw observations ``(n, obs_dim)`` and the residual
        baseline's commands (``None`` for a direct agent); updates the memories."""
        obs = np.asarray(observation, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] != self.obs_dim:
            raise ValueError(f"observation must have shape ({self.obs_dim},) or (n_envs, "
                             f"{self.obs_dim}), got {np.shape(observation)}")
        if not np.all(np.isfinite(obs)):  # as the baselines (rowbot_baselines.base.as_batch)
            raise ValueError("observation must be finite; got NaN or inf entries")
        starts = episode_starts(episode_start, len(obs))
        base = None
        x = obs
        if self.residual is not None:
            base = self.residual.base(obs, starts)
            x = self.residual.observe(obs, base).astype(np.float64)
        x = x.astype(np.float32)
        if self.stack > 1:  # stacked first, then normalised, as in rowbot_agents.train
            d = x.shape[1]
            if self._frames is None or self._frames.shape[0] != len(x):
                self._frames = np.zeros((len(x), d * self.stack), np.float32)
                starts = np.ones(len(x), dtype=bool)
            self._frames[starts] = 0.0
            self._frames = np.roll(self._frames, -d, axis=1)
            self._frames[:, -d:] = x
            x = self._frames.copy()
        if self.norm is not None:
            x = np.clip((x - self.norm["mean"]) / np.sqrt(self.norm["var"] + self.norm["epsilon"]),
                        -self.norm["clip_obs"], self.norm["clip_obs"]).astype(np.float32)
        return x, base

    def predict(self, observation: np.ndarray, state: Any = None,
                episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, Any]:
        """Stable-Baselines3's policy protocol on raw observations of the environment.

        Arguments:
            observation: ``(n_envs, obs_dim)`` or one ``(obs_dim,)`` observation.
            state: passed through unchanged (the memory is inside).
            episode_start: one bool per env; those envs' memories reset first.
            deterministic: the model's deterministic action (default).

        Returns:
            ``(commands, state)``: float32 ``(n_envs, 2)`` (``(2,)`` for one observation).
        """
        obs = np.asarray(observation)
        single = obs.ndim == 1
        x, base = self.features(obs[None] if single else obs, episode_start)
        action = self._act(x, deterministic)
        if self._unscale is not None:  # RescaleAction's inverse, as in training
            action = np.asarray(self._unscale(action), dtype=np.float32)
        if self.residual is not None:
            action = self.residual.command(base, action)
        return (action[0] if single else action), state

    def _act(self, x: np.ndarray, deterministic: bool) -> np.ndarray:
        """``model.predict(x, deterministic)`` for a flat Box, without its per-call
        ``set_training_mode`` and checks (a third of the time of a step): the same
        ``_predict``, then the same unscaling (squashed policies) or clipping."""
        import torch

        policy = self.model.policy
        if policy.training:
            policy.set_training_mode(False)
        device, forward = self._fast(policy)
        with torch.no_grad():
            obs = torch.as_tensor(x, device=device)
            if deterministic and forward is not None:
                mode = forward(obs)
            else:
                mode = policy._predict(obs, deterministic=deterministic)
            action = mode.cpu().numpy()
        action = action.reshape(-1, *self.model.action_space.shape)
        if policy.squash_output:
            action = policy.unscale_action(action)
        else:
            action = np.clip(action, self.model.action_space.low, self.model.action_space.high)
        return np.asarray(action, dtype=np.float32).reshape(-1, 2)

    def _fast(self, policy: Any) -> tuple[Any, Any]:
        """The policy's device (SB3's ``policy.device`` walks the parameters on every
        call) and its :func:`deterministic_forward`, looked up once."""
        if self._torch is None:
            self._torch = (policy.device, deterministic_forward(policy))
        return self._torch

    def __repr__(self) -> str:
        return f"AgentPolicy({self.name!r}, {self.pipeline['algo']}, residual=" \
               f"{None if self.residual is None else self.residual.baseline_name})"


def deterministic_forward(policy: Any) -> Callable[[Any], Any] | None:
    """The deterministic action of an SB3 Gaussian policy as a function of an observation
    tensor, by the same modules and operations as ``policy._predict(obs,
    deterministic=True)`` (so the same bits), without building the action distribution on
    the way (its argument validation was about 40 % of an agent's step in the study,
    2026-12-18): PPO/A2C's ``action_net(mlp_extractor.forward_actor(features))`` (the mode
    of ``DiagGaussianDistribution``) and SAC's ``tanh(mu(latent_pi(features)))`` (the mode
    of ``SquashedDiagGaussianDistribution``). ``None`` for any other policy (TD3's actor
    is deterministic already, gSDE, discrete actions): the caller uses ``_predict``."""
    import torch
    from stable_baselines3.common.distributions import (
        DiagGaussianDistribution, SquashedDiagGaussianDistribution)
    from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
    from stable_baselines3.sac.policies import SACPolicy

    if isinstance(policy, ActorCriticPolicy) and type(policy.action_dist) is DiagGaussianDistribution:
        def actor_critic(obs: Any) -> Any:
            features = BasePolicy.extract_features(policy, obs, policy.pi_features_extractor)
            return policy.action_net(policy.mlp_extractor.forward_actor(features))

        return actor_critic
    if isinstance(policy, SACPolicy) and not policy.actor.use_sde and \
            type(policy.actor.action_dist) is SquashedDiagGaussianDistribution:
        actor = policy.actor

        def squashed(obs: Any) -> Any:
            features = actor.extract_features(obs, actor.features_extractor)
            return torch.tanh(actor.mu(actor.latent_pi(features)))

        return squashed
    return None


def deterministic_action(policy: Any, obs: Any) -> Any:
    """:func:`deterministic_forward` of ``policy`` applied to ``obs``, or ``None`` for a
    policy it does not know."""
    forward = deterministic_forward(policy)
    return None if forward is None else forward(obs)


# ----------------------------------------------------------------------- files
class AgentFileError(ValueError):
    """An agent's file (zip or card) that cannot be read: the message names the file."""


def _zip_data(path: Path) -> dict[str, Any]:
    """The JSON ``data`` entry of the SB3 zip ``path``; :class:`AgentFileError` naming
    the file if it is not a zip, lacks ``data`` or holds no JSON object there."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except zipfile.BadZipFile as why:
        raise AgentFileError(f"{str(path)!r} is not a Stable-Baselines3 model: not a "
                             f"readable zip file ({why})") from None
    except KeyError:
        raise AgentFileError(f"{str(path)!r} is not a Stable-Baselines3 model: the zip "
                             f"has no 'data' entry") from None
    except (ValueError, UnicodeDecodeError) as why:  # JSONDecodeError is a ValueError
        raise AgentFileError(f"{str(path)!r} is not a Stable-Baselines3 model: its 'data' "
                             f"entry is not JSON ({why})") from None
    except OSError as why:
        raise AgentFileError(f"cannot read {str(path)!r}: {why.strerror or why}") from None
    if not isinstance(data, dict):
        raise AgentFileError(f"{str(path)!r} is not a Stable-Baselines3 model: its 'data' "
                             f"entry is not a JSON object")
    return data


def read_card(path: Path) -> dict[str, Any]:
    """The model card ``path`` (JSON with a ``pipeline`` object holding
    :data:`PIPELINE_KEYS`); :class:`AgentFileError` naming the file otherwise."""
    try:
        card = json.loads(path.read_text())
    except OSError as why:
        raise AgentFileError(f"cannot read the model card {str(path)!r}: "
                             f"{why.strerror or why}") from None
    except (ValueError, UnicodeDecodeError) as why:
        raise AgentFileError(f"the model card {str(path)!r} is not valid JSON ({why})") \
            from None
    pipeline = card.get("pipeline") if isinstance(card, dict) else None
    if not isinstance(pipeline, dict):
        raise AgentFileError(f"the model card {str(path)!r} has no 'pipeline' object (it "
                             f"needs one with {list(PIPELINE_KEYS)})")
    missing = [k for k in PIPELINE_KEYS if k not in pipeline]
    if missing:
        raise AgentFileError(f"the model card {str(path)!r}: 'pipeline' lacks {missing}")
    return card


def _algo_of(path: Path, algo: str | None) -> str:
    """``algo``, or the algorithm of the SB3 zip ``path`` read from its policy class."""
    if algo is not None:
        return algo
    data = _zip_data(path)
    # the policy class is pickled by reference: its module and name are plain bytes
    import base64

    policy = data.get("policy_class", {}).get(":serialized:", "")
    raw = base64.b64decode(policy) if policy else b""
    for name in ("sac", "td3"):
        if f"stable_baselines3.{name}".encode() in raw:
            return name
    if b"ActorCriticPolicy" in raw:
        return "ppo"
    raise ValueError(f"cannot tell the algorithm of {path}; pass algo='ppo'|'sac'|'td3'")


_MODELS: dict[tuple[str, float, str], Any] = {}


def load_model(path: str | Path, algo: str | None = None, cache: bool = False) -> Any:
    """The SB3 model in ``path`` (CPU). Unpickles: only for trusted files. ``cache``:
    reuse the model loaded from the same unchanged file (policies only read it)."""
    from .train import algo_class

    path = Path(path).resolve()
    try:
        key = (str(path), path.stat().st_mtime, algo or "")
    except OSError as why:
        raise AgentFileError(f"cannot read {str(path)!r}: {why.strerror or why}") from None
    if cache and key in _MODELS:
        return _MODELS[key]
    name = _algo_of(path, algo)
    _zip_data(path)  # a clear error for a file that is not an SB3 zip
    try:
        model = algo_class(name).load(path, device="cpu")
    except Exception as why:  # noqa: BLE001  (a damaged file fails in many ways inside SB3)
        raise AgentFileError(f"cannot load the {name.upper()} model {str(path)!r}: "
                             f"{type(why).__name__}: {why}") from why
    if cache:
        _MODELS[key] = model
    return model


def load_shipped(directory: str | Path, name: str, env: Any = None) -> AgentPolicy:
    """The agent ``name`` of ``directory`` (``name.zip``, ``name.json``, ``name.npz``)."""
    directory = Path(directory)
    card = read_card(directory / f"{name}.json")
    pipeline = card["pipeline"]
    npz = directory / f"{name}.npz"
    import zipfile

    try:
        normalization = dict(np.load(npz)) if npz.exists() else None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as why:
        raise AgentFileError(f"cannot read the normalisation {str(npz)!r}: {why}") from None
    model = load_model(directory / f"{name}.zip", pipeline["algo"], cache=True)
    if env is None and pipeline["residual"] is not None:
        import gymnasium as gym

        import rowbot_env  # noqa: F401  (registers the ids)

        env = gym.make(pipeline["env_id"])
    return AgentPolicy(model, pipeline, normalization, env, name)


def load_zip(path: str | Path, env: Any = None, *, trust: bool = False,
             algo: str | None = None) -> AgentPolicy:
    """A user's own SB3 zip as a policy: a direct agent on the raw observation, or the
    pipeline of a shipped-style ``.json`` beside it (``path`` with ``.json``).

    ``trust=True`` is required: loading unpickles the file, which can run any code.
    """
    path = Path(path)
    if not trust:
        raise PermissionError(f"loading {path} unpickles it, which can run arbitrary code; "
                              f"pass trust=True only for a file you trust")
    if not path.is_file():
        raise ValueError(f"path {str(path)!r} is not a file")
    if path.with_suffix(".json").exists():
        return load_shipped(path.parent, path.stem, env)
    warnings.warn(
        f"{str(path)!r} has no model card ({path.with_suffix('.json').name}) beside it: it "
        f"runs as a direct agent on the raw observation, with no observation normalisation, "
        f"action rescaling or residual baseline; an agent trained with those (rowbot-train "
        f"records them) acts wrongly without its card (rowbot_agents.ship writes it)",
        UserWarning, stacklevel=2)
    model = load_model(path, algo)
    obs_dim = int(np.prod(model.observation_space.shape))
    pipeline = {"algo": _algo_of(path, algo), "env_id": "", "residual": None,
                "frame_stack": None, "obs_dim": obs_dim}
    return AgentPolicy(model, pipeline, None, env, path.stem)


# ---------------------------------------------------------------------- export
def pipeline_of(run_config: Mapping[str, Any], obs_dim: int) -> dict[str, Any]:
    """The pipeline of a ``rowbot-train`` run from its ``config.json``. The training
    distributions (``RandomPlant``, ``RandomField``: which plant or field an episode runs)
    are no part of it: the agent acts on whatever environment it is given."""
    from .train import RANDOM_FIELD, RANDOM_PLANT, EnvRecipe

    recipe = EnvRecipe.from_params(run_config["env_id"], run_config["hyperparams"])
    residual = rescale = None
    for k, (name, kwargs) in enumerate(recipe.wrappers):
        if name == RESCALE_ACTION:
            if k != len(recipe.wrappers) - 1:
                raise ValueError(f"cannot export {name!r} unless it is the outermost wrapper")
            import gymnasium as gym

            space = gym.make(run_config["env_id"], **recipe.env_kwargs).action_space
            rescale = {"min_action": float(kwargs["min_action"]),
                       "max_action": float(kwargs["max_action"]),
                       "low": space.low.tolist(), "high": space.high.tolist()}
        elif name == "rowbot_agents.wrappers.ResidualWrapper":
            from .wrappers import ResidualCommand

            residual = {k: v for k, v in kwargs.items()
                        if k in ("baseline", "scale", "gains")}
            residual.setdefault("baseline", "adaptive_dynamic")
            residual.setdefault("scale", ResidualCommand.__init__.__defaults__[1])
        elif name not in (RANDOM_PLANT, RANDOM_FIELD):
            raise ValueError(f"cannot export the wrapper {name!r}: AgentPolicy knows "
                             f"RandomPlant, RandomField, ResidualWrapper and {RESCALE_ACTION} "
                             f"only")
    if rescale is not None and residual is not None:
        raise ValueError("cannot export a residual agent with RescaleAction (the residual "
                         "action is already in [-1, 1])")
    return {"algo": run_config["algo"], "env_id": run_config["env_id"], "residual": residual,
            "frame_stack": recipe.frame_stack, "obs_dim": int(obs_dim),
            "action_rescale": rescale}


RESCALE_ACTION = "gymnasium.wrappers.RescaleAction"
"""The action wrapper a shipped direct agent may be trained in: its policy acts in
``[min_action, max_action]`` and :class:`AgentPolicy` maps that back to the command."""


def export(run_dir: str | Path, out_dir: str | Path, name: str,
           which: str = "best") -> AgentPolicy:
    """Write ``name.zip`` (no replay buffer) and ``name.npz`` from a run folder's best
    (``which="best"``, chosen on the validation plants) or final model, and return the
    loaded agent; the model card is written by :mod:`rowbot_agents.ship`."""
    import pickle

    run_dir, out_dir = Path(run_dir), Path(out_dir)
    if which not in ("best", "final"):
        raise ValueError(f"which must be 'best' or 'final', got {which!r}")
    config = json.loads((run_dir / "config.json").read_text())
    model = load_model(run_dir / f"{which}_model.zip", config["algo"])
    out_dir.mkdir(parents=True, exist_ok=True)
    model.save(out_dir / f"{name}.zip", exclude=["replay_buffer", "_last_obs",
                                                  "_last_original_obs", "_last_episode_starts"])
    stats = run_dir / f"{which}_vecnormalize.pkl"
    if stats.exists():
        with stats.open("rb") as fh:  # our own run's file
            vecnorm = pickle.load(fh)  # noqa: S301
        np.savez(out_dir / f"{name}.npz", mean=vecnorm.obs_rms.mean, var=vecnorm.obs_rms.var,
                 clip_obs=np.float64(vecnorm.clip_obs), epsilon=np.float64(vecnorm.epsilon))
    env_dim = int(np.prod(model.observation_space.shape))
    probe = pipeline_of(config, 0)
    stack = probe["frame_stack"] or 1
    obs_dim = env_dim // stack - (2 if probe["residual"] is not None else 0)
    pipeline = pipeline_of(config, obs_dim)
    (out_dir / f"{name}.json").write_text(json.dumps({"pipeline": pipeline}, indent=1) + "\n")
    return load_shipped(out_dir, name)
