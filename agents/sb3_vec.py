"""Stable-Baselines3 on a Gymnasium vector environment: :class:`SB3VecEnv`.

SB3 has its own ``VecEnv`` API (``step_async``/``step_wait``, a list of info dicts, the
last observation of an episode in ``infos[i]["terminal_observation"]``) and does not
accept a ``gymnasium.vector.VectorEnv``. The adapter wraps one that resets finished
envs in the same step (``AutoresetMode.SAME_STEP``; rowbot-env's native vector
environments do so when made with ``autoreset_mode=AutoresetMode.SAME_STEP``) without
copying any simulation: one ``venv.step`` per SB3 step. :func:`make_sb3_vec_env` builds
both at once::

    import rowbot_env
    from stable_baselines3 import PPO
    from rowbot_agents.sb3_vec import make_sb3_vec_env

    env = make_sb3_vec_env("RowBot/FigureEight-v0", num_envs=8)
    PPO("MlpPolicy", env).learn(10_000)

Attributes: ``get_attr(name)`` reads ``name`` on the vector environment and gives it for
every env (``dt``, ``a``, ``command_limit``, ``observation_layout``, ``task``, ...), except
the per-env ``np_random`` / ``np_random_seed``, of which env i gets its own.
``set_attr`` sets it on the vector environment (so for all envs at once) and
``env_method`` calls the vector environment's method once (``render`` gives each env its
frame). A baseline controller reads its configuration through ``get_attr``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import (
    VecEnv,
    VecEnvIndices,
    VecEnvObs,
    VecEnvStepReturn,
)

PER_ENV_ATTRIBUTES = ("np_random", "np_random_seed")
"""Attributes the vector environment holds as one value per env."""
PER_ENV_RESULTS = ("render",)
"""Methods of the vector environment that return one value per env."""
FINAL_KEYS = ("final_obs", "_final_obs", "final_info", "_final_info")


def unbatch_infos(infos: dict[str, Any], num_envs: int,
                  indices: Sequence[int] | None = None) -> list[dict[str, Any]]:
    """Gymnasium's batched info (arrays with ``_key`` masks) as one dict per env (of the
    envs ``indices``, default all), holding the keys whose mask is set for that env;
    numbers as Python scalars, arrays as rows."""
    rows = np.arange(num_envs) if indices is None else np.asarray(indices, dtype=np.intp)
    everyone = indices is None
    out: list[dict[str, Any]] = [{} for _ in range(len(rows))]
    for key, value in infos.items():
        if key.startswith("_") or key in FINAL_KEYS:
            continue
        if isinstance(value, dict):
            values: Sequence[Any] = unbatch_infos(value, num_envs, None if everyone else rows)
        else:
            picked = value if everyone else value[rows]
            if isinstance(picked, np.ndarray) and picked.ndim == 1 and picked.dtype != object:
                values = picked.tolist()
            else:
                values = list(picked)
        mask = infos.get(f"_{key}")
        mask = None if mask is None else np.asarray(mask)[rows]
        if mask is None or mask.all():
            for env_info, item in zip(out, values):
                env_info[key] = item
        else:
            for j in np.flatnonzero(mask):
                out[j][key] = values[j]
    return out


def make_sb3_vec_env(env_id: str, num_envs: int, keep_info: bool = True,
                     **kwargs: Any) -> SB3VecEnv:
    """The native vector environment of ``env_id`` with ``num_envs`` robots and
    ``SAME_STEP`` autoreset, as an SB3 ``VecEnv`` (``kwargs`` go to ``gym.make_vec``:
    the task keywords, ``max_episode_steps``, ``render_mode``)."""
    if "autoreset_mode" in kwargs:
        raise TypeError("make_sb3_vec_env sets autoreset_mode=SAME_STEP itself (SB3 needs "
                        f"it), got autoreset_mode={kwargs['autoreset_mode']!r}")
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        autoreset_mode=AutoresetMode.SAME_STEP, **kwargs)
    return SB3VecEnv(venv, keep_info=keep_info)


class SB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over a Gymnasium ``VectorEnv`` with ``SAME_STEP`` autoreset.

    Arguments:
        venv: the vector environment, e.g. from ``gym.make_vec(id, num_envs=N,
            vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.SAME_STEP)``.
        keep_info: give every env its full info each step (default). ``False`` keeps only
            what SB3 needs (``terminal_observation`` and ``TimeLimit.truncated`` and the
            final info of finished envs): converting thousands of infos to dicts every
            step costs more than the simulation.

    Seeding: ``seed(s)`` seeds env i with ``s + i`` at the next ``reset()``, as for
    SB3's own vector environments. Options from ``set_options``: ``{"state": ...}`` per
    env are stacked into the ``(N, 5)`` array of the vector environment; other options
    must be the same for all envs.
    """

    def __init__(self, venv: gym.vector.VectorEnv, keep_info: bool = True) -> None:
        if not isinstance(venv, gym.vector.VectorEnv):
            raise TypeError(f"venv must be a gymnasium.vector.VectorEnv (from gym.make_vec), "
                            f"got {type(venv).__name__}")
        mode = venv.metadata.get("autoreset_mode")
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"venv must reset finished envs in the same step "
                             f"(metadata['autoreset_mode'] = AutoresetMode.SAME_STEP), got "
                             f"{mode!r}; pass autoreset_mode=AutoresetMode.SAME_STEP to "
                             f"gym.make_vec for a native rowbot-env vector env (or use "
                             f"make_sb3_vec_env), vector_kwargs={{'autoreset_mode': "
                             f"AutoresetMode.SAME_STEP}} for a SyncVectorEnv")
        self.venv = venv
        self.keep_info = bool(keep_info)
        self._actions: np.ndarray | None = None
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)

    # ----------------------------------------------------------------- reset, step
    def reset(self) -> VecEnvObs:
        seed = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, infos = self.venv.reset(seed=seed, options=self._vector_options())
        self.reset_infos = unbatch_infos(infos, self.num_envs)
        self._reset_seeds()
        self._reset_options()
        return np.ascontiguousarray(obs)

    def _vector_options(self) -> dict[str, Any] | None:
        options = self._options
        if not any(options):
            return None
        keys = set(options[0])
        if any(set(o) != keys for o in options):
            raise ValueError(f"set_options: every env needs the same option keys, got "
                             f"{[sorted(o) for o in options]}")
        merged = {k: v for k, v in options[0].items() if k != "state"}
        if any({k: v for k, v in o.items() if k != "state"} != merged for o in options):
            raise ValueError("set_options: options other than 'state' must be the same for "
                             "every env (one vector environment resets them all)")
        if "state" in keys:
            merged["state"] = np.stack([np.asarray(o["state"], dtype=np.float64)
                                        for o in options])
        return merged

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async(actions)")
        obs, rewards, terminated, truncated, infos = self.venv.step(self._actions)
        self._actions = None
        n = self.num_envs
        dones = np.logical_or(terminated, truncated)
        env_infos = unbatch_infos(infos, n) if self.keep_info else [{} for _ in range(n)]
        if dones.any():
            finished = np.flatnonzero(dones)
            final_infos = unbatch_infos(infos["final_info"], n, finished)
            for i, final_info in zip(finished.tolist(), final_infos):
                # SB3's convention: the step's info is the episode's last one; the info
                # of the reset goes to reset_infos.
                self.reset_infos[i] = env_infos[i]
                env_infos[i] = {**final_info, "terminal_observation": infos["final_obs"][i]}
        time_limit = np.logical_and(truncated, np.logical_not(terminated)).tolist()
        for env_info, limit in zip(env_infos, time_limit):
            env_info["TimeLimit.truncated"] = limit
        return (np.ascontiguousarray(obs), np.asarray(rewards, dtype=np.float32), dones,
                env_infos)

    def close(self) -> None:
        self.venv.close()

    # ------------------------------------------------------------ attributes, methods
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.venv, attr_name)
        if attr_name in PER_ENV_ATTRIBUTES:
            return [value[i] for i in self._get_indices(indices)]
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        targets = list(self._get_indices(indices))
        if sorted(targets) != list(range(self.num_envs)):
            raise ValueError(f"set_attr({attr_name!r}) sets the attribute of the one vector "
                             f"environment that holds all {self.num_envs} envs; it cannot "
                             f"set it for envs {targets} only (use indices=None)")
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        result = getattr(self.venv, method_name)(*method_args, **method_kwargs)
        targets = self._get_indices(indices)
        if method_name in PER_ENV_RESULTS and result is not None:
            return [result[i] for i in targets]
        return [result for _ in targets]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper],
                       indices: VecEnvIndices = None) -> list[bool]:
        # The envs of a native vector environment are not gym.Env objects: no per-env
        # wrapper (a Monitor, say) can be around them. Use VecMonitor on this adapter.
        env: Any = self.venv
        wrapped = False
        while env is not None:
            wrapped = wrapped or isinstance(env, wrapper_class)
            env = getattr(env, "env", None)
        return [wrapped for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(f"The render mode is {self.render_mode}, but get_images() needs "
                          f"'rgb_array' (pass render_mode='rgb_array' to gym.make_vec)")
            return [None for _ in range(self.num_envs)]
        return list(self.venv.render())
