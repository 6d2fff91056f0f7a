"""The task object: what a task is, for N robots on the shared core, apart from the
Gymnasium API around it.

A task (:class:`TrackingTask`, subclassed by each task in :mod:`rowbot_env.tasks`) owns
its configuration (:meth:`~TrackingTask.default_config`, :meth:`~TrackingTask.resolve`),
the core its robots run on (:class:`rowbot_env.simulation.core.TrackingCore`), the start
of their episodes (starts, plants and whatever state of its own the task draws), their
step, the observation, reward, termination and info, the frames it renders, and the
run-time change of the robot (:meth:`~TrackingTask.configure_plant`). The environments
compose one and call it, by one rule for every task:

* the vector environment (:class:`rowbot_env.envs.vector_env.TrackingVectorEnv`) makes
  ``task_class(config, num_envs=N)`` and runs the batched methods (:meth:`reset`,
  :meth:`step`, :meth:`observation`, :meth:`batch_info`, :meth:`frame`);
* the single environment (:class:`rowbot_env.envs.tracking_env.TrackingEnv`) makes
  ``task_class(config, num_envs=1, single=True)`` and runs the one-robot methods
  (:meth:`reset_one`, :meth:`step_one`), which give the numbers of the batched ones for
  one robot, on whatever path is fastest for that task: the figure eight's on the core's
  Python floats (:class:`rowbot_env.simulation.core.OneRobotCore`), the row crop's as
  one call of its compiled step for one robot.

The environments keep what is the API's: seeding and the generators, the checks of
``reset``'s options and of the actions, autoreset, the masks of a batched info, the
travelled paths and the windows. No environment method is overridden per task.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np
from gymnasium import spaces

from rowbot_env.rendering.frames import draw_scene
from rowbot_env.simulation.config import TaskConfig, resolve_config, route_steps
from rowbot_env.simulation.core import (
    RUNAWAY_LIMITS,
    TrackingCore,
    check_scalar_action,
    info_dict,
)
from rowbot_env.simulation.observation import ObservationLayout


def episode_steps(task: TaskConfig, laps: float = 2.0) -> int | float:
    """Control steps for ``laps`` laps of the task's trajectory (its duration for a path
    that ends, 30 s for an open path): :func:`rowbot_env.simulation.config.route_steps`."""
    return route_steps(task.trajectory, task.dt, laps)


def command_space(task: TaskConfig) -> spaces.Box:
    """The action space of one robot: the command box ``[-limit, limit]``."""
    u_max, omega_max = task.command_limit
    return spaces.Box(
        low=np.array([-u_max, -omega_max], dtype=np.float32),
        high=np.array([u_max, omega_max], dtype=np.float32),
        dtype=np.float32,
    )


def render_frame(task: TaskConfig, path: Any, state: Any, target: Any) -> np.ndarray:
    """One ``rgb_array`` frame: the reference path, the travelled ``path`` of h, the robot
    at ``state`` and the current reference point ``target``."""
    period = task.trajectory.period_s
    horizon = period if period is not None else 30.0
    ref_path = task.trajectory.sample(np.linspace(0.0, horizon, 400))[:, 0, :]
    travelled = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    # A diverged robot (non-finite or runaway, rowbot_env.simulation.core.RUNAWAY_LIMITS) is not
    # drawn, nor the points of its path past the limits.
    limit = RUNAWAY_LIMITS["position_m"]
    travelled = travelled[np.all(np.abs(travelled) <= limit, axis=1)]
    if not (np.all(np.abs(np.asarray(state[:2], dtype=np.float64)) <= limit)
            and math.isfinite(state[2])):
        state = None
    everything = np.vstack([ref_path, travelled])
    margin = 0.3
    bounds = (everything[:, 0].min() - margin, everything[:, 0].max() + margin,
              everything[:, 1].min() - margin, everything[:, 1].max() + margin)
    return draw_scene(ref_path, travelled, state, target, task.a, bounds)


Generators = Sequence[np.random.Generator | None]
"""Every robot's generator, by robot (None: not made yet)."""


class TrackingTask:
    """A tracking task of N robots on one core: the robots track the reference h_d(t) of
    the configuration's trajectory (eq. 1, the tracking reward and ends of
    :mod:`rowbot_env.simulation.tracking_outputs`). This class is the figure eight's task
    as it is; a task with more (the row crop) subclasses it. See the module docstring for
    who calls what.

    Arguments:
        config: the ``gym.make`` keywords (the task's :meth:`default_config` keys; another
            keyword raises ``TypeError``, a bad value ``ValueError``).
        num_envs: number of robots N.
        single: the single environment's task (N = 1): the core on the task's one-robot
            path.
        integrator: of the batched core (:class:`rowbot_env.simulation.core.BatchCore`).

    Attributes:
        task: the resolved configuration (:class:`rowbot_env.simulation.config.TaskConfig`).
        core: the robots (:class:`rowbot_env.simulation.core.TrackingCore`).
        layout: the observation's layout (:class:`rowbot_env.ObservationLayout`).
        rngs: the robots' generators given at the last :meth:`reset`, by robot.
    """

    SCALAR_SINGLE = True
    """Whether the single environment's core holds its robot as Python floats
    (:class:`rowbot_env.simulation.core.OneRobotCore`) rather than a batch of one."""

    CONFIGURED_PLANT_KEYWORDS = ("theta", "dynamics", "accel_limit", "disturbance",
                                 "start_position_std", "start_heading_std")
    """The ``gym.make`` keywords :meth:`configure_plant` takes."""

    @staticmethod
    def default_config() -> dict[str, Any]:
        """Every ``gym.make`` keyword of the task with its default."""
        raise NotImplementedError

    def __init__(self, config: dict[str, Any], num_envs: int = 1, single: bool = False,
                 integrator: str = "auto") -> None:
        self.task = self.resolve(config)
        self._integrator = integrator
        self.core: Any = TrackingCore(self.task, num_envs, scalar=single and self.SCALAR_SINGLE,
                                      integrator=integrator)
        self.num_envs: int = self.core.num_envs
        self.layout: ObservationLayout = self.core.layout
        self.rngs: Generators = [None] * self.num_envs

    def resolve(self, config: dict[str, Any]) -> TaskConfig:
        """The checked configuration of the keywords ``config``."""
        return resolve_config(self.default_config(), config)

    @property
    def config(self) -> dict[str, Any]:
        """The whole resolved configuration as one dict, accepted back by ``gym.make``."""
        return self.task.as_dict()

    # ------------------------------------------------------------------- episodes
    def draw_starts(self, index: np.ndarray, rngs: Generators) -> np.ndarray:
        """Starts ``(k, 5)`` of robots ``index`` from their generators (``rngs``, by
        robot): :meth:`rowbot_env.simulation.core.TrackingCore.initial_states`."""
        return self.core.initial_states([rngs[i] for i in index])

    def draw_plants(self, index: np.ndarray | None) -> None:
        """Draw the plants of robots ``index`` (None: all) starting an episode (after
        their starts, from their own generators), if the task randomises them."""
        plants = self.task.plants
        if not plants.enabled:
            return
        every = range(self.num_envs) if index is None else index
        if len(every):
            rngs = cast("list[np.random.Generator]", [self.rngs[i] for i in every])
            self.core.write_plant(plants.sample_block(rngs), index)

    def reset(self, index: np.ndarray | None, starts: Any, rngs: Generators,
              checked: bool = True) -> None:
        """Robots ``index`` (None: all) start an episode at ``starts`` (one 5-vector
        each; ``checked``: as ``options['state']``, ``ValueError`` naming it) outside a
        step: the core reset, then their plants and the task's own state drawn from
        ``rngs`` (every robot's generator, by robot, kept as :attr:`rngs`)."""
        self.rngs = rngs
        if checked:
            self.core.reset(starts, index)
        else:
            self.core.reset_unchecked(starts, index)
        self.draw_plants(index)

    def step(self, command: np.ndarray, resets: np.ndarray | None, episode_steps: int
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Every robot's period under ``command`` ``(2, N)``; robots ``resets`` (None:
        none) start an episode instead (starts and plants drawn now from :attr:`rngs`),
        with reward 0, not ended. ``(obs (N, D), rewards, terminated, truncated)``,
        truncated at ``episode_steps``."""
        core = self.core
        if resets is None:
            core.step(command)
        else:
            core.step(command, (resets, self.draw_starts(resets, self.rngs)))
            self.draw_plants(resets)
        rewards = core.reward
        terminated = core.terminated()
        obs = core.observation()
        truncated = core.steps >= episode_steps
        if resets is not None:  # a reset step: reward 0, not ended (as SyncVectorEnv)
            rewards[resets], terminated[resets], truncated[resets] = 0.0, False, False
        return obs, rewards, terminated, truncated

    def observation(self) -> np.ndarray:
        """The observations ``(N, D)`` of the last step or reset."""
        return self.core.observation()

    def batch_info(self, columns: tuple[Any, Any, np.ndarray, Any]) -> dict[str, Any]:
        """The batched info from the core's numbers ``columns``
        (:meth:`rowbot_env.simulation.core.TrackingCore.info_columns`, possibly edited by
        the vector environment's autoreset)."""
        return info_dict(*columns)

    # ------------------------------------------------------------------ one robot
    def reset_one(self, rng: np.random.Generator, start: Any = None
                  ) -> tuple[np.ndarray, dict[str, Any]]:
        """The single environment's reset: the robot at ``start`` (checked as
        ``options['state']``; None: drawn from ``rng``), ``(obs, info)``."""
        core = self.core
        if start is None:
            start = core.initial_state(rng)
        self.reset(None, [start], [rng])
        return core.observation(), core.info()

    def step_one(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """The single environment's step under ``action`` ``(2,)``: on the one-robot core
        (Python floats), the 5-tuple of ``gym.Env.step``."""
        core = self.core
        core.step(check_scalar_action(action))
        return (core.observation(), float(core.reward), bool(core.terminated()),
                core.steps >= self.task.episode_steps, core.info())

    # ------------------------------------------------------------------ rendering
    def positions(self) -> np.ndarray:
        """Every robot's position ``(x, y)`` (the state's, the points of the travelled
        paths), ``(N, 2)``."""
        return np.reshape(self.core.state_array(), (-1, 5))[:, :2]

    def frame(self, i: int, path: Any) -> np.ndarray:
        """The ``rgb_array`` frame of robot ``i`` with its travelled ``path``."""
        core = self.core
        state = np.reshape(core.state_array(), (-1, 5))[i]
        target = np.reshape(np.asarray(core.reference[:2], dtype=np.float64), (2, -1))[:, i]
        return render_frame(self.task, path, state, target)

    # ------------------------------------------------------------------ the robot
    def plant_keywords(self, **keywords: Any) -> dict[str, Any]:
        """The configuration's keywords with ``keywords`` (among
        :data:`CONFIGURED_PLANT_KEYWORDS`, else ``TypeError``) in place: ``dynamics``
        without ``accel_limit`` replaces the configured acceleration limit, and the other
        way round."""
        unknown = sorted(set(keywords) - set(self.CONFIGURED_PLANT_KEYWORDS))
        if unknown:
            raise TypeError(f"configure_plant() takes {list(self.CONFIGURED_PLANT_KEYWORDS)}, "
                            f"got {unknown}")
        config = {**self.config, **keywords}
        if "dynamics" in keywords and "accel_limit" not in keywords:
            config["accel_limit"] = None
        elif "accel_limit" in keywords and "dynamics" not in keywords:
            config["dynamics"] = None
        return config

    def configure_plant(self, **keywords: Any) -> None:
        """Make the task the one of ``gym.make(id, **config, **keywords)`` without
        building it (see :meth:`rowbot_env.envs.tracking_env.TrackingEnv.configure_plant`;
        ``ValueError`` for a bad value, and nothing changes then): the core takes the new
        robot and start spread
        (:meth:`rowbot_env.simulation.core.TrackingCore.configure_plant`)."""
        new = self.resolve(self.plant_keywords(**keywords))
        task = dataclasses.replace(self.task, **{
            name: getattr(new, name) for name in TrackingCore.CONFIGURED_PLANT_FIELDS})
        self.core.configure_plant(task)
        self.task = task
