"""rowbot-train: PPO, SAC or TD3 on a rowbot-env task from an RL Baselines3 Zoo config.

The hyperparameters come from ``agents/configs/<algo>.yml`` (or ``--conf-file``) in RL
Baselines3 Zoo's format: one entry per environment id with ``n_envs``, ``n_timesteps``,
``policy``, ``policy_kwargs``, ``normalize``, ``env_wrapper``, ``env_kwargs``,
``frame_stack`` and the algorithm's own keywords (plus Zoo's ``noise_type`` /
``noise_std`` for the action noise of SAC and TD3); the same file runs under
``python -m rl_zoo3.train --algo ppo --env RowBot/FigureEight-v0 --gym-packages
rowbot_env --conf-file agents/configs/ppo.yml``. Unknown keys are errors.

What RL Zoo does not do, and why this command exists beside it:

* **the native vector environment**: a config without ``env_wrapper`` trains on the
  batched core (:func:`rowbot_agents.sb3_vec.make_sb3_vec_env`), not N separate envs;
* **resume**: a run folder (``<log-folder>/<algo>/<task>_<run-name>``) with checkpoints
  resumes from the last one (``num_timesteps`` continues; the evaluation history is
  kept), and checkpoints are written atomically (:mod:`rowbot_agents.callbacks`);
* **checkpoint selection on a randomised validation set**: the evaluation env runs the
  fixed plant set ``validation`` of :mod:`rowbot_agents.plants` (never the nominal plant, never
  the held-out set), one env per plant, and the best model is kept by (runaways, median
  settled error) with its ``VecNormalize`` statistics.

SB3 does the rest: ``EvalCallback`` (subclassed), ``CheckpointCallback`` (subclassed, with
``VecNormalize`` statistics and the replay buffer), a progress bar
(``--progress``, ``callbacks.StepsProgressBar``) and TensorBoard (``--tensorboard``).

``--optimize`` runs Optuna trials instead of one run (:mod:`rowbot_agents.optimize`: RL
Zoo's samplers, each trial scored on the validation plants, a study in ``--storage`` that
workers on several machines share; ``docs/distributed.md``).

Usage::

    rowbot-train --algo sac --seed 0 -n 100000 --run-name ship
    rowbot-train --algo ppo -params n_envs:4 learning_rate:0.001 --log-folder /tmp/logs
    rowbot-train --algo ppo --optimize --storage logs/study.log --study-name ppo8 --n-trials 10
"""

from __future__ import annotations

import argparse
import ast
import copy
import importlib
import inspect
import json
import math
import platform
import re
import signal
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml

import rowbot_env
from .field_sets import field_set
from .plants import MAX_TRAINING_SEED, PLANT_SETS

CONFIG_DIR = Path(__file__).resolve().parent / "configs"
ALGOS = ("ppo", "sac", "td3")
ZOO_KEYS = ("n_envs", "n_timesteps", "policy", "policy_kwargs", "normalize", "env_wrapper",
            "env_kwargs", "frame_stack", "noise_type", "noise_std")
"""Keys of a config entry that are not keywords of the algorithm."""
RANDOM_PLANT = "rowbot_agents.plants.RandomPlant"
RANDOM_FIELD = "rowbot_agents.field_sets.RandomField"
CHECKPOINT_PREFIX = "rl_model"
_CHECKPOINT = re.compile(rf"^{CHECKPOINT_PREFIX}_(\d+)_steps\.zip$")


def algo_class(algo: str) -> type:
    """The SB3 class of ``algo`` (``ppo``, ``sac``, ``td3``)."""
    if algo not in ALGOS:
        raise ValueError(f"algo must be one of {list(ALGOS)}, got {algo!r}")
    import stable_baselines3

    return getattr(stable_baselines3, algo.upper())


# --------------------------------------------------------------------------- config
ACTIVATIONS = ("ReLU", "ReLU6", "LeakyReLU", "PReLU", "ELU", "SELU", "CELU", "GELU",
               "SiLU", "Mish", "Tanh", "Tanhshrink", "Sigmoid", "Hardtanh", "Hardswish",
               "Hardsigmoid", "Softplus", "Softsign", "Identity")
"""The ``torch.nn`` activation classes a config string may name (``nn.ReLU``,
``th.nn.ReLU``, ``torch.nn.ReLU``), e.g. as ``activation_fn``."""
OPTIMIZERS = ("Adam", "AdamW", "RMSprop", "SGD", "Adagrad", "Adamax", "NAdam", "RAdam")
"""The ``torch.optim`` classes a config string may name (``th.optim.Adam``, ...), e.g. as
``optimizer_class``."""
_MODULES = {("nn",): ("nn", ACTIVATIONS), ("th", "nn"): ("nn", ACTIVATIONS),
            ("torch", "nn"): ("nn", ACTIVATIONS), ("optim",): ("optim", OPTIMIZERS),
            ("th", "optim"): ("optim", OPTIMIZERS), ("torch", "optim"): ("optim", OPTIMIZERS)}


def _dotted(node: ast.expr) -> tuple[str, ...] | None:
    """``("th", "nn", "ReLU")`` for the expression ``th.nn.ReLU``; ``None`` if ``node``
    is not a chain of names."""
    parts: list[str] = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    return (node.id, *reversed(parts))


def _literal(key: str, text: str, node: ast.expr) -> Any:
    """The value of the parsed config expression ``node``: literals (numbers, strings,
    ``True``/``False``/``None``, lists, tuples, dicts, a leading ``-``), ``dict(k=v, ...)``
    and the classes of :data:`ACTIVATIONS` and :data:`OPTIMIZERS`; anything else (a call
    of another name, an attribute of another object, an operator, a comprehension, a
    lambda) is a :class:`ValueError` naming ``key``."""
    def refuse(why: str) -> ValueError:
        return ValueError(f"{key}: {text!r} is not accepted ({why}); a config string may "
                          f"hold only literals, dict(name=value, ...) and the classes "
                          f"nn.<activation> ({', '.join(ACTIVATIONS)}) and th.optim.<optimizer> "
                          f"({', '.join(OPTIMIZERS)})")

    if isinstance(node, ast.Constant):
        if isinstance(node.value, (bool, int, float, str)) or node.value is None:
            return node.value
        raise refuse(f"the constant {node.value!r}")
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, (ast.USub, ast.UAdd)) \
            and isinstance(node.operand, ast.Constant) \
            and isinstance(node.operand.value, (int, float)) \
            and not isinstance(node.operand.value, bool):
        value = node.operand.value
        return -value if isinstance(node.op, ast.USub) else value
    if isinstance(node, ast.List):
        return [_literal(key, text, e) for e in node.elts]
    if isinstance(node, ast.Tuple):
        return tuple(_literal(key, text, e) for e in node.elts)
    if isinstance(node, ast.Dict):
        if any(k is None for k in node.keys):
            raise refuse("a ** in a dict")
        return {_literal(key, text, k): _literal(key, text, v)  # type: ignore[arg-type]
                for k, v in zip(node.keys, node.values)}
    if isinstance(node, ast.Call):
        if not (isinstance(node.func, ast.Name) and node.func.id == "dict"):
            raise refuse(f"a call of {ast.unparse(node.func)!r}; only dict(...) is called")
        if node.args or any(k.arg is None for k in node.keywords):
            raise refuse("dict(...) takes only name=value keywords here")
        return {k.arg: _literal(key, text, k.value) for k in node.keywords}
    dotted = _dotted(node)
    if dotted is not None and dotted[:-1] in _MODULES:
        module, names = _MODULES[dotted[:-1]]
        if dotted[-1] in names:
            return getattr(importlib.import_module(f"torch.{module}"), dotted[-1])
        raise refuse(f"{'.'.join(dotted)} is not in the list")
    raise refuse(f"the expression {ast.unparse(node)!r}")


def config_value(key: str, value: Any) -> Any:
    """A config value that Zoo writes as a Python expression (``"dict(net_arch=[64, 64])"``,
    ``"dict(activation_fn=nn.Tanh)"``), parsed without running it: :func:`_literal` says
    what is accepted. Values that are not strings are returned as they are. Nothing of
    the string is executed, so a config file cannot run code through it."""
    if not isinstance(value, str):
        return value
    try:
        tree = ast.parse(value.strip(), mode="eval")
    except SyntaxError as err:
        raise ValueError(f"{key}: cannot parse {value!r} ({err.msg})") from None
    return _literal(key, value, tree.body)


def parse_override(item: str) -> tuple[str, Any]:
    """``"key:value"`` with the value read as YAML (``lr:3e-4`` -> ``("lr", 0.0003)``)."""
    if ":" not in item:
        raise ValueError(f"-params entries must be key:value, got {item!r}")
    key, raw = item.split(":", 1)
    value = yaml.safe_load(raw)
    if isinstance(value, str) and re.fullmatch(r"[-+]?[0-9.]+e[-+]?[0-9]+", value):
        value = float(value)  # YAML 1.1 reads 3e-4 as a string
    return key.strip(), value


def load_hyperparams(conf_file: str | Path, env_id: str, algo: str,
                     overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """The entry ``env_id`` of the Zoo config ``conf_file`` with ``overrides`` applied.

    Raises ``ValueError`` if the file lacks the environment id (listing those it has) and
    for a key that is neither a Zoo key (:data:`ZOO_KEYS`) nor a keyword of the algorithm
    (listing the valid ones).
    """
    path = Path(conf_file)
    if not path.is_file():
        raise ValueError(f"conf_file {str(path)!r} does not exist")
    try:
        entries = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as why:
        raise ValueError(f"conf_file {str(path)!r} is not valid YAML: "
                         f"{' '.join(str(why).split())}") from None
    except (OSError, UnicodeDecodeError) as why:
        raise ValueError(f"conf_file {str(path)!r} cannot be read: {why}") from None
    if not isinstance(entries, dict):
        raise ValueError(f"conf_file {str(path)!r} must map environment ids to entries, "
                         f"got a {type(entries).__name__}")
    if env_id not in entries:
        raise ValueError(f"{path} has no entry for {env_id!r}; it has {sorted(map(str, entries))}")
    if not isinstance(entries[env_id], dict):
        raise ValueError(f"{path} [{env_id}] must be a mapping of keys to values, got "
                         f"{entries[env_id]!r}")
    params = {**entries[env_id], **dict(overrides or {})}
    valid = set(ZOO_KEYS) | set(inspect.signature(algo_class(algo).__init__).parameters) - {
        "self", "env", "seed", "device", "tensorboard_log", "_init_setup_model"}
    unknown = sorted(set(params) - valid)
    if unknown:
        raise ValueError(f"unknown key(s) {unknown} in {path} [{env_id}]; valid keys: "
                         f"{sorted(valid)}")
    for key in ("n_timesteps", "policy"):
        if key not in params:
            raise ValueError(f"{path} [{env_id}] needs {key!r}")
    return params


def wrapper_specs(value: Any) -> list[tuple[str, dict[str, Any]]]:
    """Zoo's ``env_wrapper`` (a name, a ``{name: kwargs}`` or a list of those) as
    ``[(dotted name, kwargs), ...]``, innermost first."""
    if value is None:
        return []
    items = value if isinstance(value, list) else [value]
    specs = []
    for item in items:
        if isinstance(item, str):
            specs.append((item, {}))
        elif isinstance(item, Mapping) and len(item) == 1:
            name, kwargs = next(iter(item.items()))
            specs.append((str(name), dict(kwargs or {})))
        else:
            raise ValueError(f"env_wrapper entries must be a class name or {{name: kwargs}}, "
                             f"got {item!r}")
    return specs


RENAMED_PACKAGES = ("agents", "baselines", "scripts")
"""The folders installed as ``rowbot_<name>`` (an old config may still name them)."""


def import_name(dotted: str) -> Any:
    module, _, name = dotted.rpartition(".")
    try:
        return getattr(importlib.import_module(module), name)
    except (ImportError, AttributeError, ValueError):
        top = dotted.split(".")[0]
        hint = f"; the package {top!r} is installed as 'rowbot_{top}'" \
            if top in RENAMED_PACKAGES else ""
        raise ValueError(f"cannot import {dotted!r} (env_wrapper){hint}") from None


def wrap(env: gym.Env, specs: Sequence[tuple[str, Mapping[str, Any]]]) -> gym.Env:
    """``env`` inside the wrappers ``specs`` (innermost first)."""
    for name, kwargs in specs:
        env = import_name(name)(env, **kwargs)
    return env


def validation_specs(specs: Sequence[tuple[str, Mapping[str, Any]]], index: int,
                     n: int) -> list[tuple[str, dict[str, Any]]]:
    """The wrappers of validation env ``index`` of ``n``: the training ones with the plant
    distribution replaced by (or preceded by) the fixed plant set ``validation``; a
    row-crop config drawing fields (:data:`RANDOM_FIELD`) has that distribution replaced
    by the fixed field set ``validation`` of :mod:`rowbot_agents.field_sets` instead."""
    if any(name == RANDOM_FIELD for name, _ in specs):
        return [(RANDOM_FIELD, {"cases": "validation", "index": index, "stride": n})
                if name == RANDOM_FIELD else (name, dict(kw)) for name, kw in specs]
    fixed = (RANDOM_PLANT, {"plants": "validation", "index": index, "stride": n})
    out = [fixed if name == RANDOM_PLANT else (name, dict(kw)) for name, kw in specs]
    return out if any(name == RANDOM_PLANT for name, _ in specs) else [fixed, *out]


# ---------------------------------------------------------------------- environments
@dataclass
class EnvRecipe:
    """How to build the training and the validation envs of a config."""

    env_id: str
    n_envs: int
    env_kwargs: dict[str, Any]
    wrappers: list[tuple[str, dict[str, Any]]]
    normalize: dict[str, Any] | None
    frame_stack: int | None

    @classmethod
    def from_params(cls, env_id: str, params: Mapping[str, Any]) -> EnvRecipe:
        n_envs = params.get("n_envs", 1)
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or n_envs < 1:
            raise ValueError(f"n_envs must be an integer >= 1, got {n_envs!r}")
        normalize = config_value("normalize", params.get("normalize", False))
        if normalize is True:
            normalize = {}
        elif normalize is False or normalize is None:
            normalize = None
        elif not isinstance(normalize, Mapping):
            raise ValueError(f"normalize must be a bool or a dict of VecNormalize keywords, "
                             f"got {normalize!r}")
        else:
            normalize = dict(normalize)
        if normalize is not None and "gamma" in params:
            normalize.setdefault("gamma", params["gamma"])
        frame_stack = params.get("frame_stack")
        if frame_stack is not None and (isinstance(frame_stack, bool) or
                                        not isinstance(frame_stack, int) or frame_stack < 1):
            raise ValueError(f"frame_stack must be an integer >= 1, got {frame_stack!r}")
        env_kwargs = config_value("env_kwargs", params.get("env_kwargs") or {})
        return cls(env_id, n_envs, dict(env_kwargs), wrapper_specs(params.get("env_wrapper")),
                   normalize, frame_stack)

    def _vec_wrappers(self, venv: Any, training: bool, stats: str | Path | None) -> Any:
        """``VecFrameStack`` inside ``VecNormalize`` (RL Zoo stacks outside, which breaks
        off-policy algorithms: their buffer stores ``VecNormalize``'s original, unstacked
        observation); the statistics are then over the stacked observation."""
        from stable_baselines3.common.vec_env import VecFrameStack, VecNormalize

        if self.frame_stack and self.frame_stack > 1:
            venv = VecFrameStack(venv, self.frame_stack)
        if self.normalize is not None:
            if stats is not None:
                venv = VecNormalize.load(str(stats), venv)
                venv.training = training
            else:
                venv = VecNormalize(venv, training=training, **self.normalize)
            if not training:
                venv.norm_reward = False
        return venv

    def train_env(self, seed: int, stats: str | Path | None = None) -> Any:
        """The training ``VecEnv``: the native vector env when there are no wrappers,
        else ``n_envs`` wrapped envs in a ``DummyVecEnv``; seeded ``seed + i``."""
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import VecMonitor

        if not self.wrappers:
            from .sb3_vec import make_sb3_vec_env

            venv = VecMonitor(make_sb3_vec_env(self.env_id, self.n_envs, keep_info=False,
                                               **self.env_kwargs))
            venv.seed(seed)
        else:
            venv = make_vec_env(self.env_id, self.n_envs, seed=seed, env_kwargs=self.env_kwargs,
                                wrapper_class=lambda env: wrap(env, self.wrappers))
        return self._vec_wrappers(venv, True, stats)

    def validation_env(self) -> tuple[Any, int]:
        """The validation ``VecEnv`` (one env per plant of the ``validation`` set) and the
        number of plants."""
        from stable_baselines3.common.monitor import Monitor
        from stable_baselines3.common.vec_env import DummyVecEnv

        from stable_baselines3.common.vec_env import VecMonitor

        n = len(field_set("validation")) if any(name == RANDOM_FIELD for name, _ in
                                                self.wrappers) else PLANT_SETS["validation"]["n"]
        # the wrapper chain mirrors the training env's, which SB3's
        # sync_envs_normalization walks in step: VecMonitor over the native vector env,
        # or a Monitor in each env of make_vec_env's DummyVecEnv
        native = not self.wrappers

        def maker(i: int) -> Callable[[], gym.Env]:
            def make() -> gym.Env:
                env = gym.make(self.env_id, **self.env_kwargs)
                return wrap(env if native else Monitor(env), validation_specs(self.wrappers, i, n))
            return make

        venv = DummyVecEnv([maker(i) for i in range(n)])
        return self._vec_wrappers(VecMonitor(venv) if native else venv, False, None), n


def action_noise(params: Mapping[str, Any], n_actions: int) -> Any:
    """Zoo's ``noise_type`` (``normal`` or ``ornstein-uhlenbeck``) and ``noise_std``."""
    kind = params.get("noise_type")
    if kind is None:
        return None
    from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise

    std = float(params.get("noise_std", 0.1)) * np.ones(n_actions)
    classes = {"normal": NormalActionNoise, "ornstein-uhlenbeck": OrnsteinUhlenbeckActionNoise}
    if kind not in classes:
        raise ValueError(f"noise_type must be one of {list(classes)}, got {kind!r}")
    return classes[kind](mean=np.zeros(n_actions), sigma=std)


def algo_kwargs(params: Mapping[str, Any]) -> dict[str, Any]:
    """The algorithm's keywords of a config: Zoo's schedules (``lin_3e-4``) as callables,
    ``policy_kwargs`` parsed (:func:`config_value`), ``train_freq`` lists as tuples."""
    kwargs = {k: copy.deepcopy(v) for k, v in params.items() if k not in ZOO_KEYS}
    for key in ("learning_rate", "clip_range", "clip_range_vf"):
        value = kwargs.get(key)
        if isinstance(value, str):
            kind, _, start = value.partition("_")
            if kind != "lin":
                raise ValueError(f"{key} must be a number or 'lin_<start>', got {value!r}")
            kwargs[key] = (lambda s: lambda progress: progress * s)(float(start))
    if "policy_kwargs" in params:
        kwargs["policy_kwargs"] = copy.deepcopy(config_value("policy_kwargs",
                                                             params["policy_kwargs"]))
    if isinstance(kwargs.get("train_freq"), list):
        kwargs["train_freq"] = tuple(kwargs["train_freq"])
    return kwargs


# ------------------------------------------------------------------------- training
def task_slug(env_id: str) -> str:
    """``"RowBot/FigureEight-v0"`` -> ``"FigureEight-v0"``."""
    return env_id.split("/")[-1]


def checkpoints(run_dir: Path) -> list[tuple[int, Path]]:
    """``(steps, path)`` of every checkpoint in ``run_dir``, newest first."""
    return sorted(((int(m.group(1)), p) for p in (run_dir / "checkpoints").glob("*.zip")
                   if (m := _CHECKPOINT.match(p.name))), reverse=True)


def last_checkpoint(run_dir: Path) -> tuple[int, Path] | None:
    """``(steps, path)`` of the newest checkpoint in ``run_dir``, if any."""
    found = checkpoints(run_dir)
    return found[0] if found else None


def _resume(run_dir: Path, recipe: EnvRecipe, cls: type, seed: int,
            tb: str | None) -> tuple[Any, Any, int, Path]:
    """Load the newest checkpoint of ``run_dir`` that loads whole (the model, its
    ``VecNormalize`` statistics and replay buffer): ``(model, env, steps, path)``. A damaged one
    (a run killed while writing it, a truncated copy) is reported on stderr and the one
    before it is tried; ``ValueError`` naming the files if none loads."""
    failed: list[str] = []
    for steps, path in checkpoints(run_dir):
        folder = run_dir / "checkpoints"
        stats = folder / f"{CHECKPOINT_PREFIX}_vecnormalize_{steps}_steps.pkl"
        buffer = folder / f"{CHECKPOINT_PREFIX}_replay_buffer_{steps}_steps.pkl"
        env = None
        try:
            env = recipe.train_env(seed, stats if recipe.normalize is not None else None)
            model = cls.load(path, env=env, device="cpu", tensorboard_log=tb)
            if buffer.exists():
                model.load_replay_buffer(buffer)
        except Exception as why:  # noqa: BLE001  (damaged files fail in many ways in SB3)
            if env is not None:
                env.close()
            failed.append(f"{path.name}: {type(why).__name__}: {why}")
            print(f"rowbot-train: cannot resume from {path} ({type(why).__name__}: {why}); "
                  f"trying the checkpoint before it", file=sys.stderr)
            continue
        if failed:
            print(f"rowbot-train: resuming from {path.name}, the newest checkpoint that "
                  f"loads ({len(failed)} newer one(s) skipped)", file=sys.stderr)
        return model, env, steps, path
    raise ValueError(f"no checkpoint of {run_dir / 'checkpoints'} loads: "
                     + "; ".join(failed) + " (delete them to start afresh, or choose "
                     "another run name)")


def init_runs(path: Path) -> list[dict[str, Any]]:
    """The training sessions (``wall.json``'s entries) that made the model ``path`` a run
    starts from (``init_from``), so that its card counts their time too: a shipped
    agent's card ``NAME.json`` beside ``NAME.zip`` (``training.runs``), else the
    ``wall.json`` of the run folder holding it (``best_model.zip``, ``final_model.zip``
    or ``checkpoints/*.zip``; the whole run's sessions, also those past the model's
    steps); ``[]`` if neither is there."""
    card = path.with_suffix(".json")
    if card.is_file():
        runs = json.loads(card.read_text()).get("training", {}).get("runs")
        if isinstance(runs, list):
            return runs
    for folder in (path.parent, path.parent.parent):
        if (folder / "wall.json").is_file() and (folder / "config.json").is_file():
            return list(json.loads((folder / "wall.json").read_text()))
    return []


def _initialise(cls: type, path: Path, stats: str | Path | None, env: Any, recipe: EnvRecipe,
                seed: int, tb: str | None, verbose: int, kwargs: dict[str, Any]) -> Any:
    """A fresh run's model with the weights of the SB3 zip ``path`` (SB3's ``load`` with
    the config's keywords, which replace the saved hyperparameters and rebuild the
    schedules and buffers) on ``env``, its ``VecNormalize`` statistics set from ``stats``
    (a ``VecNormalize.save`` pickle or a shipped agent's ``.npz``). ``ValueError`` naming
    the file for a missing or unloadable one, or for statistics given without
    normalisation or missing with it."""
    import pickle

    if not path.is_file():
        raise ValueError(f"init_from must be an SB3 zip file, got {str(path)!r} (no such file)")
    vecnorm = env if recipe.normalize is not None else None
    if (stats is None) != (vecnorm is None):
        raise ValueError(
            f"init_normalization is needed when the config normalises (normalize: "
            f"{recipe.normalize}) and refused when it does not, got {stats!r}")
    if stats is not None and vecnorm is not None:
        stats = Path(stats)
        try:
            if stats.suffix == ".npz":
                arrays = np.load(stats)
                mean, var = arrays["mean"], arrays["var"]
            else:
                with stats.open("rb") as f:
                    rms = pickle.load(f).obs_rms
                mean, var = rms.mean, rms.var
        except (OSError, KeyError, AttributeError, ValueError, pickle.UnpicklingError) as why:
            raise ValueError(f"init_normalization {str(stats)!r}: cannot read observation "
                             f"statistics ({type(why).__name__}: {why}); give a "
                             f"VecNormalize.save pickle or a shipped agent's .npz") from None
        if np.shape(mean) != vecnorm.obs_rms.mean.shape:
            raise ValueError(f"init_normalization {str(stats)!r}: statistics of shape "
                             f"{np.shape(mean)}, the env's observation is "
                             f"{vecnorm.obs_rms.mean.shape}")
        vecnorm.obs_rms.mean, vecnorm.obs_rms.var = np.array(mean), np.array(var)
        # the same weight for a pickle (whose count it replaces) and an .npz (which has
        # none): the started statistics move slowly, they do not restart
        vecnorm.obs_rms.count = 1e6
    try:
        model = cls.load(path, env=env, device="cpu", tensorboard_log=tb, verbose=verbose,
                         **kwargs)
    except ValueError as why:
        raise ValueError(f"init_from {str(path)!r}: {why}") from None
    except Exception as why:  # noqa: BLE001  (a damaged zip fails in many ways in SB3)
        raise ValueError(f"init_from {str(path)!r}: cannot load it as a {cls.__name__} "
                         f"model ({type(why).__name__}: {why})") from None
    model.set_random_seed(seed)
    model.num_timesteps = 0  # this run's steps (learn() resets them as for a fresh model)
    return model


@dataclass
class TrainResult:
    """What :func:`train` returns."""

    model: Any
    run_dir: Path
    resumed_from: int | None
    wall_seconds: float
    trained: bool = True
    """False when the run folder already held the steps asked for: nothing was trained,
    ``wall_seconds`` is 0 and ``wall.json`` got no entry."""


def cpu_model() -> str:
    """The CPU's model name (``lscpu``'s "Model name", from ``/proc/cpuinfo`` on Linux),
    else ``platform.processor()``, else ``"unknown CPU"``."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and ":" in line:
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine() -> str:
    """What ``wall.json`` and the model cards record of the machine a run trained on."""
    import os

    import torch

    return (f"{cpu_model()}, {platform.machine()}, {os.cpu_count()} cores, "
            f"{platform.system()} {platform.release()}, Python {platform.python_version()}, "
            f"torch {torch.__version__}")


def train(algo: str, env_id: str = rowbot_env.FIGURE_EIGHT_ID, *,
          conf_file: str | Path | None = None, overrides: Mapping[str, Any] | None = None,
          n_timesteps: int | None = None, seed: int = 0, log_folder: str | Path = "logs",
          run_name: str | None = None, eval_freq: int = 10_000, save_freq: int = 10_000,
          resume: bool = True, progress: bool = False, tensorboard: bool = False,
          torch_threads: int = 1, verbose: int = 0,
          callbacks: Sequence[Any] = (), init_from: str | Path | None = None,
          init_normalization: str | Path | None = None) -> TrainResult:
    """Train ``algo`` on ``env_id`` and return the model and its run folder.

    Arguments:
        algo: ``ppo``, ``sac`` or ``td3``.
        env_id: a registered environment id.
        conf_file: Zoo config (default ``agents/configs/<algo>.yml``).
        overrides: config keys replaced (``-params``).
        n_timesteps: total environment steps (default: the config's).
        seed: seed of the model and of the training envs (``seed + i``), in
            ``[0, MAX_TRAINING_SEED - n_envs)``.
        log_folder, run_name: the run folder is ``log_folder/algo/<task>_<run_name>``
            (default run name ``seed<seed>``).
        eval_freq, save_freq: environment steps between evaluations / checkpoints
            (0 disables).
        resume: resume from the run folder's last checkpoint if there is one; ``False``
            raises ``FileExistsError`` if the folder holds checkpoints.
        progress, tensorboard: SB3's progress bar; TensorBoard logs in the run folder.
        torch_threads: ``torch.set_num_threads`` (1 on a shared 2-core machine).
        callbacks: more SB3 callbacks (tests use one to interrupt a run).
        init_from: an SB3 zip of ``algo`` (a checkpoint, ``best_model.zip``, a shipped
            agent) whose weights a fresh run starts from; the config's hyperparameters
            replace the saved ones (e.g. a lower learning rate), its ``policy_kwargs``
            must equal them, and the steps count from 0 (:func:`_initialise`). Recorded
            in ``config.json``; ignored when the run folder resumes from its checkpoints.
        init_normalization: with ``init_from`` and a config that normalises: the
            ``VecNormalize`` statistics to start from, a ``VecNormalize.save`` pickle or
            a shipped agent's ``.npz``.
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList

    from .callbacks import AtomicCheckpointCallback, StepsProgressBar, TrackingEvalCallback

    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < MAX_TRAINING_SEED:
        raise ValueError(f"seed must be an integer in [0, {MAX_TRAINING_SEED}), got {seed!r}")
    if env_id not in rowbot_env.ENV_SPECS:
        raise ValueError(f"unknown env_id {env_id!r}; valid ids: {sorted(rowbot_env.ENV_SPECS)}")
    for name, value in (("eval_freq", eval_freq), ("save_freq", save_freq)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise ValueError(f"{name} must be an integer >= 0 (steps), got {value!r}")
    if isinstance(torch_threads, bool) or not isinstance(torch_threads, int) or torch_threads < 1:
        raise ValueError(f"torch_threads must be an integer >= 1, got {torch_threads!r}")
    torch.set_num_threads(torch_threads)
    conf = Path(conf_file) if conf_file is not None else CONFIG_DIR / f"{algo}.yml"
    params = load_hyperparams(conf, env_id, algo, overrides)
    total = int(n_timesteps if n_timesteps is not None else float(params["n_timesteps"]))
    if total < 1:
        raise ValueError(f"n_timesteps must be >= 1, got {total}")
    recipe = EnvRecipe.from_params(env_id, params)
    run_dir = Path(log_folder) / algo / f"{task_slug(env_id)}_{run_name or f'seed{seed}'}"
    settings = {"algo": algo, "env_id": env_id, "conf_file": str(conf), "seed": seed,
                "hyperparams": params}
    if init_from is not None:
        settings["init_from"] = str(init_from)
        settings["init_normalization"] = None if init_normalization is None else str(
            init_normalization)
        settings["init_runs"] = init_runs(Path(init_from))
    elif init_normalization is not None:
        raise ValueError(f"init_normalization applies only with init_from, got "
                         f"{str(init_normalization)!r} without it")
    checkpoint = last_checkpoint(run_dir)
    if checkpoint is not None and not resume:
        raise FileExistsError(f"{run_dir} holds checkpoints (last: {checkpoint[1].name}); "
                              f"resume it or choose another run name")
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as why:
        raise ValueError(f"log_folder {str(log_folder)!r}: cannot create the run folder "
                         f"{str(run_dir)!r}: {why.strerror or why}") from None
    saved = run_dir / "config.json"
    if checkpoint is not None and saved.exists():
        before = json.loads(saved.read_text())
        if before != json.loads(json.dumps(settings, default=str)):
            raise ValueError(f"{run_dir} was started with other settings ({before}); resume "
                             f"it with those or choose another run name")
    saved.write_text(json.dumps(settings, indent=1, default=str) + "\n")

    cls = algo_class(algo)
    tb = str(run_dir / "tb") if tensorboard else None
    resumed: int | None = None
    if checkpoint is not None:
        model, env, resumed, path = _resume(run_dir, recipe, cls, seed, tb)
        if verbose:
            print(f"Resuming {run_dir} from {path.name} ({model.num_timesteps} steps)")
    else:
        env = recipe.train_env(seed)
        kwargs = algo_kwargs(params)
        noise = action_noise(params, env.action_space.shape[0])
        if noise is not None:
            kwargs["action_noise"] = noise
        if init_from is not None:
            model = _initialise(cls, Path(init_from), init_normalization, env, recipe, seed,
                                tb, verbose, kwargs)
        else:
            model = cls(params["policy"], env, seed=seed, device="cpu", tensorboard_log=tb,
                        verbose=verbose, **kwargs)
    start_steps = model.num_timesteps

    cbs: list[Any] = []
    if save_freq:
        cbs.append(AtomicCheckpointCallback(max(save_freq // recipe.n_envs, 1),
                                            str(run_dir / "checkpoints"), CHECKPOINT_PREFIX,
                                            save_replay_buffer=True, save_vecnormalize=True))
    if eval_freq:
        eval_env, n_plants = recipe.validation_env()
        evaluation = TrackingEvalCallback(eval_env, n_eval_episodes=n_plants,
                                          eval_freq=max(eval_freq // recipe.n_envs, 1),
                                          log_path=str(run_dir), best_model_save_path=str(run_dir),
                                          deterministic=True, verbose=verbose, warn=False)
        if checkpoint is not None:
            evaluation.restore(start_steps)
        cbs.append(evaluation)
    if progress:
        cbs.append(StepsProgressBar())
    cbs.extend(callbacks)
    trained = total > start_steps
    started, cpu_started = time.perf_counter(), time.process_time()
    try:
        if trained:
            model.learn(total - start_steps, callback=CallbackList(cbs),
                        reset_num_timesteps=checkpoint is None, tb_log_name=algo)
    finally:
        wall = time.perf_counter() - started if trained else 0.0
        log = run_dir / "wall.json"
        history = json.loads(log.read_text()) if log.exists() else []
        # one entry per training session; a rerun that has nothing to train adds none
        if trained:
            history.append({"from_steps": start_steps, "to_steps": int(model.num_timesteps),
                            "wall_seconds": round(wall, 1),
                            "cpu_seconds": round(time.process_time() - cpu_started, 1),
                            "machine": machine(),
                            "torch_threads": torch_threads})
            log.write_text(json.dumps(history, indent=1) + "\n")
    model.save(run_dir / "final_model.zip")
    if model.get_vec_normalize_env() is not None:
        model.get_vec_normalize_env().save(str(run_dir / "final_vecnormalize.pkl"))
    env.close()
    return TrainResult(model, run_dir, resumed, wall, trained)


# ------------------------------------------------------------------------------ CLI
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rowbot-train", description=__doc__.split("\n\n")[0])
    p.add_argument("--algo", required=True, choices=ALGOS)
    p.add_argument("--env", default=rowbot_env.FIGURE_EIGHT_ID, choices=sorted(rowbot_env.ENV_SPECS))
    p.add_argument("--conf-file", "-conf", default=None,
                   help="Zoo config (default agents/configs/<algo>.yml)")
    p.add_argument("-n", "--n-timesteps", type=int, default=None,
                   help="environment steps (default: the config's n_timesteps)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("-params", "--hyperparams", nargs="+", default=[], metavar="KEY:VALUE",
                   help="override config keys, e.g. -params n_envs:4 learning_rate:0.001")
    p.add_argument("-f", "--log-folder", default="logs")
    p.add_argument("--run-name", default=None, help="run folder suffix (default seed<seed>)")
    p.add_argument("--eval-freq", type=int, default=None,
                   help="steps between validations (default 10000)")
    p.add_argument("--save-freq", type=int, default=None,
                   help="steps between checkpoints (default 10000)")
    p.add_argument("--no-resume", action="store_true",
                   help="fail instead of resuming a run folder that holds checkpoints")
    p.add_argument("--init-from", default=None, metavar="MODEL.zip",
                   help="start a fresh run from this SB3 zip's weights (the config's "
                        "hyperparameters apply; steps count from 0). The zip is unpickled: "
                        "name only files you trust")
    p.add_argument("--init-normalization", default=None, metavar="STATS",
                   help="with --init-from: its VecNormalize statistics (a .pkl of "
                        "VecNormalize.save, unpickled: only one you trust; or a shipped "
                        "agent's .npz)")
    opt = p.add_argument_group(
        "hyperparameter search (rowbot_agents.optimize: Optuna with RL Zoo's samplers, "
        "scored on the validation plants)")
    opt.add_argument("--optimize", "-optimize", action="store_true",
                     help="run Optuna trials of --study-name in --storage instead of one run")
    opt.add_argument("--storage", default=None, metavar="URL",
                     help="a journal file PATH.log (one machine, or a shared file system) or a "
                          "database URL (sqlite:///study.db, postgresql://..., mysql://...)")
    opt.add_argument("--study-name", default=None, help="workers with the same name share a study")
    opt.add_argument("--n-trials", type=int, default=None,
                     help="trials of this worker (default 10; with --max-total-trials: "
                          "until the study holds that many)")
    opt.add_argument("--max-total-trials", type=int, default=None,
                     help="stop once the study holds that many trials over all workers")
    opt.add_argument("--n-evaluations", type=int, default=None,
                     help="validations per trial (default: one per 100000 steps)")
    opt.add_argument("--sampler", default=None, choices=OPT_SAMPLERS, help="default tpe")
    opt.add_argument("--sampler-seed", type=int, default=None,
                     help="seed of the sampler (default: fresh entropy, so that workers differ)")
    opt.add_argument("--pruner", default=None, choices=OPT_PRUNERS, help="default median")
    opt.add_argument("--n-startup-trials", type=int, default=None,
                     help="random trials before TPE and the pruner act (default 10)")
    opt.add_argument("--fixed-params", nargs="+", default=None, metavar="KEY:VALUE",
                     help="sampler parameters held fixed, by RL Zoo's names "
                          "(e.g. n_steps_pow:5 n_epochs:1)")
    p.add_argument("--progress", action="store_true",
                   help="a bar of the environment steps on stderr, drawn during training")
    p.add_argument("--tensorboard", action="store_true", help="TensorBoard logs in <run>/tb")
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("-v", "--verbose", type=int, default=1)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    # a kill (SIGTERM) unwinds like Ctrl-C, so the run's wall time is still recorded
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(128 + signal.SIGTERM))
    if args.optimize:
        return _optimize(parser, args)
    given = [f"--{k.replace('_', '-')}" for k in OPTIMIZE_ONLY if getattr(args, k) is not None]
    if given:
        parser.error(f"{', '.join(given)} apply only with --optimize")
    args.eval_freq = 10_000 if args.eval_freq is None else args.eval_freq
    args.save_freq = 10_000 if args.save_freq is None else args.save_freq
    try:
        overrides = dict(parse_override(item) for item in args.hyperparams)
        result = train(args.algo, args.env, conf_file=args.conf_file, overrides=overrides,
                       n_timesteps=args.n_timesteps, seed=args.seed, log_folder=args.log_folder,
                       run_name=args.run_name, eval_freq=args.eval_freq,
                       save_freq=args.save_freq, resume=not args.no_resume,
                       progress=args.progress, tensorboard=args.tensorboard,
                       torch_threads=args.torch_threads, verbose=args.verbose,
                       init_from=args.init_from, init_normalization=args.init_normalization)
    except (ValueError, FileExistsError) as err:
        parser.error(str(err))
    steps = result.model.num_timesteps
    if not result.trained:
        print(f"{args.algo} on {args.env}: nothing to train, the run already holds {steps} "
              f"steps (raise -n to train on); run folder {result.run_dir}")
        return 0
    print(f"{args.algo} on {args.env}: {steps} steps in {result.wall_seconds:.0f} s "
          f"({'resumed from ' + str(result.resumed_from) if result.resumed_from else 'fresh'}); "
          f"run folder {result.run_dir}")
    return 0 if math.isfinite(result.wall_seconds) else 1


OPT_SAMPLERS = ("tpe", "random", "cmaes")
OPT_PRUNERS = ("median", "halving", "none")
OPTIMIZE_ONLY = ("storage", "study_name", "n_trials", "max_total_trials", "n_evaluations",
                 "sampler", "sampler_seed", "pruner", "n_startup_trials", "fixed_params")
"""Options that mean something only with ``--optimize`` (refused without it)."""


def _optimize(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    """``rowbot-train --optimize``: this process is one worker of the study."""
    from . import optimize as O

    refused = [name for name, given in (("--run-name", args.run_name is not None),
                                        ("--eval-freq", args.eval_freq is not None),
                                        ("--save-freq", args.save_freq is not None),
                                        ("--no-resume", args.no_resume),
                                        ("--init-from", args.init_from is not None),
                                        ("--init-normalization",
                                         args.init_normalization is not None)) if given]
    if refused:
        parser.error(f"{', '.join(refused)} do not apply with --optimize (each trial trains "
                     f"afresh into <log-folder>/<algo>/<task>_<study>_trial<N> without "
                     f"checkpoints and is validated --n-evaluations times)")
    if args.storage is None or args.study_name is None:
        parser.error("--optimize needs --storage (PATH.log or a database URL) and "
                     "--study-name, so that workers can join the study")
    try:
        study = O.optimize(
            args.algo, args.env, storage=args.storage, study_name=args.study_name,
            n_trials=args.n_trials if args.n_trials is not None else
            None if args.max_total_trials is not None else 10,
            max_total_trials=args.max_total_trials, conf_file=args.conf_file,
            overrides=dict(parse_override(item) for item in args.hyperparams),
            n_timesteps=args.n_timesteps, seed=args.seed, log_folder=args.log_folder,
            n_evaluations=args.n_evaluations, sampler=args.sampler or "tpe",
            sampler_seed=args.sampler_seed, pruner=args.pruner or "median",
            n_startup_trials=10 if args.n_startup_trials is None else args.n_startup_trials,
            fixed_params=O.fixed_params_of(args.fixed_params or []),
            progress=args.progress, tensorboard=args.tensorboard,
            torch_threads=args.torch_threads, verbose=args.verbose)
    except ValueError as err:
        parser.error(str(err))
    print(O.summary(study))
    return 0


if __name__ == "__main__":
    sys.exit(main())
