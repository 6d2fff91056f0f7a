"""The rowbot-env tasks under Ray RLlib: an environment creator for ``register_env``.

RLlib builds its environments inside its env-runner processes from a name registered with
``ray.tune.registry.register_env`` and a creator ``creator(env_config) -> gym.Env``; it
does not look the name up in Gymnasium's registry there. :func:`make_rllib_env` is that
creator: ``env_config`` holds the Gymnasium id (``"env_id"``, default :data:`ENV_ID`),
the base seed (``"seed"``, default 0) and every other key goes to ``gym.make`` as a task
keyword (``dynamics``, ``theta``, ``max_episode_steps``, ...).

Seeds: every sub-environment gets its own, :func:`env_seed` of the base seed, its env
runner (``EnvContext.worker_index``) and its vector index, for its **first** reset (later
resets continue its generator, as Gymnasium's do, or take the seed they are given). The
vector index is ``EnvContext.vector_index`` where RLlib sets one (its old API stack); the
new API stack builds all sub-environments of a runner from one context, so there it is
the order in which the runner's process creates them. The seed RLlib itself passes to
the first reset (``config.debugging(seed=s)``: ``s + worker_index``, then ``+ i`` for
sub-environment ``i``, which overlaps between runners) is replaced by this one;
``debugging(seed=...)`` still seeds RLlib's own generators (torch, numpy).

Usage (``ray[rllib]``: ``pip install 'rowbot-env[distributed]'``)::

    from ray.rllib.algorithms.ppo import PPOConfig
    from rowbot_agents.rllib_env import register

    name = register()  # "rowbot-rllib/RowBot/FigureEight-v1"
    config = PPOConfig().environment(name, env_config={"seed": 0, "dynamics": "slow"})
    algo = config.build_algo()
    print(algo.train()["env_runners"]["episode_return_mean"])

This module imports Ray only in :func:`register`; ``import rowbot_agents`` never imports it.
"""

from __future__ import annotations

from collections.abc import Mapping
from functools import partial
from typing import Any

import gymnasium as gym

import rowbot_env

ENV_ID = rowbot_env.FIGURE_EIGHT_V1_ID
"""The task trained by default (and by the test)."""
SEED_STRIDE = 10_000
"""Seeds of env runner ``w``: ``seed + w * SEED_STRIDE + vector_index`` (room for 10 000
sub-environments per runner)."""


def env_seed(seed: int, worker_index: int, vector_index: int) -> int:
    """The seed of sub-environment ``vector_index`` of env runner ``worker_index``: distinct
    for every runner and index up to :data:`SEED_STRIDE` sub-environments per runner."""
    if not 0 <= vector_index < SEED_STRIDE:
        raise ValueError(f"vector_index must be in [0, {SEED_STRIDE}), got {vector_index!r}")
    return int(seed) + int(worker_index) * SEED_STRIDE + int(vector_index)


class _SeedFirstReset(gym.Wrapper):
    """Seeds the first ``reset`` with ``seed`` (whatever seed it is given); later resets
    are passed through."""

    def __init__(self, env: gym.Env, seed: int):
        super().__init__(env)
        self._first_seed: int | None = seed

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        if self._first_seed is not None:
            seed, self._first_seed = self._first_seed, None
        return self.env.reset(seed=seed, options=options)


_CREATED: dict[int, int] = {}
"""Sub-environments created in this process, by env runner (the new API stack's index)."""


def make_rllib_env(env_config: Mapping[str, Any] | None = None, env_id: str = ENV_ID) -> gym.Env:
    """The environment of ``env_config`` (RLlib's ``EnvContext``, a dict subclass with
    ``worker_index`` and ``vector_index``; a plain dict is runner 0, index 0): ``gym.make``
    of ``env_config["env_id"]`` (default ``env_id``) with the other keys but ``"seed"``,
    its first reset seeded with :func:`env_seed`. Raises ``ValueError`` for an unknown id
    or a bad seed."""
    config = dict(env_config or {})
    env_id = config.pop("env_id", env_id)
    seed = config.pop("seed", 0)
    if env_id not in rowbot_env.ENV_SPECS:
        raise ValueError(f"env_config['env_id'] must be one of {sorted(rowbot_env.ENV_SPECS)}, "
                         f"got {env_id!r}")
    if "num_envs" in config:  # RLlib's gym_env_vectorize_mode="vector_entry_point"
        raise ValueError("make_rllib_env builds one environment; use RLlib's "
                         "gym_env_vectorize_mode 'SYNC' or 'ASYNC' (the default is SYNC), got "
                         f"num_envs={config['num_envs']!r} for the vector entry point")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"env_config['seed'] must be an integer >= 0, got {seed!r}")
    worker = int(getattr(env_config, "worker_index", 0))
    index = int(getattr(env_config, "vector_index", 0))
    count = _CREATED.get(worker, 0)
    _CREATED[worker] = count + 1
    if index == 0:  # the new API stack gives every sub-environment the context of index 0
        index = count
    return _SeedFirstReset(gym.make(env_id, **config), env_seed(seed, worker, index))


def register(env_id: str = ENV_ID) -> str:
    """Register :func:`make_rllib_env` with RLlib (``ray.tune.registry.register_env``) as
    ``"rowbot-rllib/<env_id>"``, whose ``env_config`` defaults to ``{"env_id": env_id}``;
    returns the name for ``AlgorithmConfig.environment``."""
    from ray.tune.registry import register_env

    if env_id not in rowbot_env.ENV_SPECS:
        raise ValueError(f"env_id must be one of {sorted(rowbot_env.ENV_SPECS)}, got {env_id!r}")
    name = f"rowbot-rllib/{env_id}"
    register_env(name, partial(make_rllib_env, env_id=env_id))
    return name
