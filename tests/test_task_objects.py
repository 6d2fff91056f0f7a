"""Issue 16, item 2: tasks are objects composed into the environments. Every registered
id's single and vector environment name the same task class and define no method of
their own (no hooks overridden per task); the single env is made by one rule for every
task; a new task needs nothing but a task class and two environment classes."""

from __future__ import annotations

import importlib
import inspect

import gymnasium as gym
import numpy as np
import pytest

from rowbot_env.envs.tracking_env import TrackingEnv
from rowbot_env.envs.tracking_task import TrackingTask
from rowbot_env.envs.vector_env import TrackingVectorEnv
from rowbot_env.registration import ENV_SPECS
from rowbot_env.simulation.core import BatchCore, OneRobotCore
from rowbot_env.tasks.figure_eight.figure_eight_task import FigureEightTask


def entry(path: str) -> type:
    module, name = path.split(":")
    return getattr(importlib.import_module(module), name)


def own_methods(cls: type, generic: type) -> list[str]:
    """The functions defined by ``cls`` and its bases that are not ``generic``'s (nor
    above it): behaviour a task added to an environment class."""
    found = []
    for klass in cls.__mro__:
        if klass is generic or issubclass(generic, klass):
            continue
        found += [f"{klass.__name__}.{name}" for name, value in vars(klass).items()
                  if inspect.isfunction(value) or isinstance(value, (staticmethod, classmethod))]
    return found


@pytest.mark.parametrize("env_id", sorted(ENV_SPECS))
def test_both_environments_of_every_id_run_one_task_class_and_add_no_method(env_id):
    single = entry(ENV_SPECS[env_id]["entry_point"])
    vector = entry(ENV_SPECS[env_id]["vector_entry_point"])
    assert issubclass(single, TrackingEnv) and issubclass(vector, TrackingVectorEnv)
    assert single.task_class is vector.task_class
    assert issubclass(single.task_class, TrackingTask) and single.task_class is not TrackingTask
    assert own_methods(single, TrackingEnv) == []
    assert own_methods(vector, TrackingVectorEnv) == []
    env = gym.make(env_id).unwrapped
    venv = gym.make_vec(env_id, num_envs=2, vectorization_mode="vector_entry_point").unwrapped
    assert type(env.tracking_task) is type(venv.tracking_task) is single.task_class
    assert env.core is env.tracking_task.core and venv.core is venv.tracking_task.core
    assert env.task is env.tracking_task.task
    # the task's one-robot path: the figure eight on floats, the row crop a batch of one
    want = OneRobotCore if single.task_class.SCALAR_SINGLE else BatchCore
    assert type(env.core) is want and type(venv.core) is BatchCore
    assert env.core.num_envs == 1 and venv.core.num_envs == 2


def test_the_vector_env_has_no_task_hooks():
    old_hooks = ("_advance", "_task_release", "_task_reset", "_step_robots", "_task_account",
                 "_task_observation", "_task_info", "_draw_plants", "_resolve")
    assert [h for h in old_hooks if hasattr(TrackingVectorEnv, h)] == []


class _Circle(FigureEightTask):
    """A task of this test only: the circle, smaller error bound."""

    @staticmethod
    def default_config():
        return {**FigureEightTask.default_config(), "trajectory": "circle", "max_error": 0.3}


class _CircleEnv(TrackingEnv):
    task_class = _Circle


class _CircleVectorEnv(TrackingVectorEnv):
    task_class = _Circle


def test_a_new_task_is_a_task_class_and_two_environment_classes():
    """The one rule: the new task's vector env equals its single envs, bit for bit."""
    n, seed = 3, 5
    venv = _CircleVectorEnv(num_envs=n, autoreset_mode="Disabled", theta_spread=0.2)
    envs = [_CircleEnv(theta_spread=0.2) for _ in range(n)]
    assert repr(venv.config["trajectory"]) == repr(envs[0].config["trajectory"])
    assert repr(venv.config["trajectory"]).startswith("Circle(")  # the task's default
    obs, info = venv.reset(seed=seed)
    for i, env in enumerate(envs):
        o, inf = env.reset(seed=seed + i)
        np.testing.assert_array_equal(obs[i], o)
        np.testing.assert_array_equal(info["plant"]["theta"][i], inf["plant"]["theta"])
    rng = np.random.default_rng(0)
    ended = np.zeros(n, dtype=bool)
    for _ in range(80):
        actions = rng.uniform(-1.0, 1.0, (n, 2)).astype(np.float32)
        obs, rewards, terminated, truncated, info = venv.step(actions)
        for i, env in enumerate(envs):
            if ended[i]:
                continue
            o, r, te, tr, inf = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], o)
            assert (rewards[i], terminated[i], truncated[i]) == (r, te, tr)
            np.testing.assert_array_equal(info["state"][i], inf["state"])
        ended |= terminated | truncated
    assert ended.any()  # the error bound of the new task's defaults ended episodes
