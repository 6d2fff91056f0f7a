"""Native vector environments: N robots stepped by one batched call of the shared core.

``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")`` builds them,
with ``autoreset_mode=`` any of Gymnasium's three modes (``NEXT_STEP`` by default, as
Gymnasium's own vector environments). They give the same observations, rewards,
terminations, truncations and infos as ``SyncVectorEnv`` of N single environments seeded
``s, s + 1, ...`` with the same ``autoreset_mode`` (to floating-point round-off: NumPy's
and ``math``'s sines may differ in the last bit), at a fraction of the cost: the
dynamics, the reference and the observation run once on arrays of N robots
(:class:`rowbot_env.simulation.core.BatchCore`, one compiled call per step), not N times on floats.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from rowbot_env.envs.tracking_env import (
    RESET_OPTIONS,
    TaskAttributes,
    check_render_mode,
    check_reset_options,
)
from rowbot_env.envs.tracking_task import TrackingTask, command_space
from rowbot_env.simulation.core import check_batch_action
from rowbot_env.validation import integer

VECTOR_RESET_OPTIONS = (*RESET_OPTIONS, "reset_mask")
"""Keys accepted in the vector ``reset(options=...)``: ``state`` (an ``(N, 5)`` array of
exact starts) and ``reset_mask`` (a boolean ``(N,)`` array: reset only those robots)."""


def masked_info(info: dict[str, Any], mask: np.ndarray, filled: bool = False) -> dict[str, Any]:
    """A batched info in Gymnasium's convention: every key ``k`` with its boolean mask
    ``_k``; entries outside ``mask`` are zero (as ``SyncVectorEnv`` leaves them), which
    ``filled`` says they are already."""
    index = None if filled or mask.all() else np.flatnonzero(mask)
    # Every mask "_k" is its own row of one block (a copy of mask each, as before, but one
    # allocation for all: the row crop's info has 31 keys, and one copy per key made this
    # function about 45 us of a vector step of 1024 robots). One walk over the dicts: it
    # leaves a placeholder at each "_k" (so the keys keep their order) and notes where.
    slots: list[tuple[dict[str, Any], str]] = []
    out = _masked(info, index, slots)
    for (target, key), row in zip(slots, np.repeat(mask[None], len(slots), axis=0)):
        target[key] = row
    return out


def _masked(info: dict[str, Any], index: np.ndarray | None,
            slots: list[tuple[dict[str, Any], str]]) -> dict[str, Any]:
    """:func:`masked_info` of ``info``: values zero outside ``index`` (None: as they are),
    each mask's place ``(dict, "_k")`` appended to ``slots``."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if isinstance(value, dict):
            out[key] = _masked(value, index, slots)
        elif index is None:
            out[key] = value
        else:
            array = np.zeros_like(value)
            array[index] = value[index]
            out[key] = array
        mask_key = "_" + key
        out[mask_key] = None
        slots.append((out, mask_key))
    return out


AUTORESET_MODES = (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP, AutoresetMode.DISABLED)


def check_autoreset_mode(value: Any) -> AutoresetMode:
    """``value`` as an :class:`AutoresetMode` (a member or its value, e.g. ``"SameStep"``),
    else ``ValueError`` naming the valid modes."""
    for mode in AUTORESET_MODES:
        if value is mode or value == mode.value:
            return mode
    raise ValueError(f"autoreset_mode must be one of {[str(m) for m in AUTORESET_MODES]} "
                     f"(or their values {[m.value for m in AUTORESET_MODES]}), got {value!r}")


class TrackingVectorEnv(TaskAttributes, VectorEnv):
    """N robots of one tracking task as a Gymnasium ``VectorEnv``.

    A subclass names its task's class (:attr:`task_class`, a
    :class:`rowbot_env.envs.tracking_task.TrackingTask`, the one its single environment
    runs); this class makes ``task_class(config, num_envs=N)`` (:attr:`tracking_task`)
    and calls it for the starts, the step, the observation, the info and the frames. The
    task's ``default_config`` gives its keywords (an unknown keyword raises
    ``TypeError``, as ``gym.make`` does).

    Arguments:
        num_envs: number of robots N.
        max_episode_steps: truncation after that many steps; ``None`` (default): the
            task's ``episode_steps``, derived from its trajectory.
        render_mode: ``None`` or ``"rgb_array"`` (``render()`` returns one frame per robot).
        autoreset_mode: what happens to a robot whose episode ended, as in Gymnasium's
            ``SyncVectorEnv`` (``metadata["autoreset_mode"]`` says which):

            * ``AutoresetMode.NEXT_STEP`` (default): the step that ends the episode returns
              its last observation; the next ``step`` resets the robot (its action is
              ignored) and returns the reset observation with reward 0,
              ``terminated = truncated = False`` and the reset info.
            * ``AutoresetMode.SAME_STEP``: the robot is reset in the step that ends the
              episode; that step returns the reset observation, and the last one of the
              episode is in ``infos["final_obs"]``, its info in ``infos["final_info"]``
              (masks ``_final_obs``, ``_final_info``). Stable-Baselines3 needs this one
              (:class:`rowbot_agents.sb3_vec.SB3VecEnv`).
            * ``AutoresetMode.DISABLED``: no reset; call ``reset(options={"reset_mask":
              ...})`` for the robots that finished.
        integrator: ``"auto"`` (default) or ``"numba"``, both the compiled batch loop
            (Numba is a required dependency; ``ImportError`` if it does not work, and
            ``ValueError`` for any other value, ``"numpy"`` included: the NumPy back-end
            was removed). :attr:`integrator` says ``"numba"``.
        **config: the task configuration, as for the single environment.
    """

    task_class: type[TrackingTask] = TrackingTask
    metadata: dict[str, Any] = {  # noqa: RUF012  (Gymnasium's convention; instances copy it)
        "render_modes": ["rgb_array"], "render_fps": 20,
        "autoreset_mode": AutoresetMode.SAME_STEP}

    def __init__(self, num_envs: int = 1, max_episode_steps: int | None = None,
                 render_mode: str | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                 integrator: str = "auto", **config: Any) -> None:
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.autoreset_mode = check_autoreset_mode(autoreset_mode)
        self.tracking_task = self.task_class(config, num_envs=num_envs, integrator=integrator)
        n = self.num_envs = self.tracking_task.num_envs
        if max_episode_steps is not None:  # NumPy integers too, as episode_steps
            max_episode_steps = integer("max_episode_steps", max_episode_steps, 1, 10**9)
        self.max_episode_steps = max_episode_steps
        self._episode_steps = (self.task.episode_steps if max_episode_steps is None
                               else max_episode_steps)
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.task.dt)),
                         "autoreset_mode": self.autoreset_mode}
        self.single_action_space = command_space(self.task)
        self.action_space = batch_space(self.single_action_space, n)
        self.observation_layout = self.tracking_task.layout
        self.single_observation_space = self.observation_layout.space()
        self.observation_space = batch_space(self.single_observation_space, n)
        self._rngs: list[np.random.Generator | None] = [None] * n
        self._seeds: list[int | None] = [None] * n
        self._paths: list[list[tuple[float, float]]] = [[] for _ in range(n)]
        self._needs_reset = True
        self._autoreset = np.zeros(n, dtype=bool)  # NEXT_STEP: reset at the next step

    @property
    def integrator(self) -> str:
        """Which batched RK4 runs: ``"numba"`` (the only one)."""
        return self.core.integrator.name

    # ------------------------------------------------------------------ randomness
    @property  # type: ignore[misc]
    def np_random(self) -> tuple[np.random.Generator, ...]:  # type: ignore[override]
        """The generator of every robot (as ``SyncVectorEnv`` gives its sub-envs')."""
        return tuple(self._rng(i) for i in range(self.num_envs))

    @property
    def np_random_seed(self) -> tuple[int | None, ...]:  # type: ignore[override]
        """The seed of every robot's generator."""
        self.np_random  # noqa: B018  (creates the missing generators)
        return tuple(self._seeds)

    def _rng(self, i: int) -> np.random.Generator:
        if self._rngs[i] is None:
            self._rngs[i], self._seeds[i] = seeding.np_random()
        return self._rngs[i]  # type: ignore[return-value]

    def _seed_list(self, seed: int | Sequence[int | None] | None) -> list[int | None]:
        n = self.num_envs
        if seed is None:
            return [None] * n
        if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
            return [int(seed) + i for i in range(n)]
        if isinstance(seed, (str, bytes)) or not hasattr(seed, "__len__"):
            raise ValueError(f"seed must be None, an int or {n} seeds (one per env), "
                             f"got {seed!r}")
        seeds = list(seed)  # type: ignore[arg-type]
        for s in seeds:
            if s is not None and (isinstance(s, bool) or not isinstance(s, (int, np.integer))):
                raise ValueError(f"seed must hold ints or None (one per env), got {seed!r}")
        if len(seeds) != n:
            raise ValueError(f"seed must be None, an int or {n} seeds (one per env), "
                             f"got {len(seeds)} seeds")
        return seeds

    # --------------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every robot (or those of ``options["reset_mask"]``): env i is seeded with
        ``seed + i`` (or ``seed[i]``); ``options["state"]`` gives exact ``(N, 5)`` starts."""
        n = self.num_envs
        seeds = self._seed_list(seed)
        options = check_reset_options(options, VECTOR_RESET_OPTIONS)
        mask = options.get("reset_mask")
        if mask is None:
            mask = np.ones(n, dtype=bool)
        else:
            mask = np.asarray(mask)
            if mask.shape != (n,) or mask.dtype != np.bool_ or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a boolean array of shape "
                                 f"({n},) with at least one True, got {options['reset_mask']!r}")
            if self._needs_reset and not mask.all():
                raise ValueError("the first reset must reset every env: "
                                 "options['reset_mask'] must be all True or left out")
        for i, s in enumerate(seeds):
            if s is not None and mask[i]:
                self._rngs[i], self._seeds[i] = seeding.np_random(s)
        index = np.flatnonzero(mask)
        self._make_rngs(index)
        task = self.tracking_task
        if options.get("state") is None:
            starts = task.draw_starts(index, self._rngs)
        else:
            starts = _check_starts(options["state"], n)[index]
        task.reset(None if mask.all() else index, list(starts), self._rngs)
        self._needs_reset = False
        self._autoreset[index] = False
        self._record_paths(index, reset=True)
        return (task.observation(),
                masked_info(task.batch_info(self.core.info_columns()), mask))

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                          dict[str, Any]]:
        """Step all N robots; finished ones are reset as ``autoreset_mode`` says (see the
        class)."""
        if self._needs_reset:
            raise RuntimeError("call reset() before step()")
        task = self.tracking_task
        core = task.core
        n = self.num_envs
        commands = check_batch_action(actions, n, name="actions")  # (2, N)
        # NEXT_STEP: the robots that finished last step start again instead of stepping
        resets = (np.flatnonzero(self._autoreset)
                  if self.autoreset_mode is AutoresetMode.NEXT_STEP and self._autoreset.any()
                  else None)
        obs, rewards, terminated, truncated = task.step(commands, resets,
                                                        self._episode_steps)
        done = terminated | truncated
        all_envs = np.ones(n, dtype=bool)
        time, error, columns, diverged = core.info_columns()
        if self.autoreset_mode is not AutoresetMode.SAME_STEP or not done.any():
            if self.autoreset_mode is AutoresetMode.NEXT_STEP:
                self._autoreset = done
            self._record_paths(None)
            if resets is not None:
                self._record_paths(resets, reset=True)
            return obs, rewards, terminated, truncated, masked_info(
                task.batch_info((time, error, columns, diverged)), all_envs)
        # SAME_STEP autoreset: keep the last observation and info of the finished robots,
        # reset them, and write their reset info over the step's.
        index = np.flatnonzero(done)
        final_obs = np.empty(n, dtype=object)  # None everywhere
        for i, row in zip(index, obs[index]):
            final_obs[i] = row
        final = (np.zeros(n), np.zeros(n), np.zeros_like(columns), np.zeros(n, dtype=bool))
        final[0][index], final[1][index], final[2][:, index], final[3][index] = (
            time[index], error[index], columns[:, index], diverged[index])
        final_task = task.batch_info(final)
        self._record_paths(None)
        task.reset(index, task.draw_starts(index, self._rngs), self._rngs, checked=False)
        time[index], error[index], columns[:, index], diverged[index] = core.info_columns(index)
        self._record_paths(index, reset=True)
        infos = masked_info(task.batch_info((time, error, columns, diverged)), all_envs)
        infos.update(final_obs=final_obs, _final_obs=done.copy(),
                     final_info=masked_info(_zero_outside(final_task, index), done,
                                            filled=True),
                     _final_info=done.copy())
        return task.observation(), rewards, terminated, truncated, infos

    def _make_rngs(self, index: np.ndarray) -> None:
        """Make the generators robots ``index`` lack (they start an episode now)."""
        for i in index:
            self._rng(i)

    # ------------------------------------------------------------------- rendering
    def _record_paths(self, index: np.ndarray | None, reset: bool = False) -> None:
        if self.render_mode is None:
            return
        positions = self.tracking_task.positions().tolist()
        for i in range(self.num_envs) if index is None else index:
            if reset:
                self._paths[i] = []
            self._paths[i].append(tuple(positions[i]))

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One ``rgb_array`` frame per robot (``None`` without a render mode), drawn by
        the task (:meth:`rowbot_env.envs.tracking_task.TrackingTask.frame`)."""
        if self.render_mode is None:
            return None
        return tuple(self.tracking_task.frame(i, self._paths[i]) for i in range(self.num_envs))

    def __repr__(self) -> str:
        name = self.spec.id if self.spec is not None else type(self).__name__
        return f"{type(self).__name__}({name}, num_envs={self.num_envs})"


def _zero_outside(info: dict[str, Any], index: np.ndarray) -> dict[str, Any]:
    """``info`` with every array zero outside the robots ``index`` (a final info)."""
    out: dict[str, Any] = {}
    for key, value in info.items():
        if isinstance(value, dict):
            out[key] = _zero_outside(value, index)
        else:
            array = np.zeros_like(value)
            array[index] = value[index]
            out[key] = array
    return out


def _check_starts(value: Any, n: int) -> np.ndarray:
    """``options["state"]`` as an ``(n, 5)`` float64 array (finiteness is checked by the
    core, per row), else ``ValueError``."""
    try:
        starts = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        starts = None
    if starts is None or starts.shape != (n, 5):
        raise ValueError(f"options['state'] must be an array of shape ({n}, 5), one start "
                         f"[x, y, psi, u, omega] per env, got {value!r}")
    return starts
