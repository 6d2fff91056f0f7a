"""Gymnasium wrappers of any RowBot environment: residual learning over a baseline, and
the unmodelled effects of a real robot.

**Residual learning.** Residual learning: the agent's action is a correction added to a baseline's command.

:class:`ResidualWrapper` runs a paper controller (``rowbot_baselines.make(baseline, env)``) on
every observation and applies ``baseline command + scale * action`` (saturated to the
command limits), with ``action`` in ``[-1, 1]^2``. The agent thus learns only a
correction, and an agent whose action is zero is the baseline itself. The observation
gets the baseline's command (divided by the command limits) appended, so that the policy
sees what it corrects; the baseline's memory (the adaptive controller's θ̂ and filters)
resets with the episode.

:class:`ResidualCommand` is the arithmetic shared by the wrapper (training) and by
:class:`rowbot_agents.policy.AgentPolicy` (a loaded agent), so both compute the same command.
In a config (RL Baselines3 Zoo format)::

    env_wrapper:
      - rowbot_agents.plants.RandomPlant: {}
      - rowbot_agents.wrappers.ResidualWrapper: {baseline: adaptive_dynamic, scale: [0.1, 0.3]}

**Unmodelled effects.**

The paper's real robot had a rear caster, wheel slip and delays (sec. IV, Fig. 4) that
its simulation (and eq. 1) leave out. The constant disturbance δ of eq. 3 is an
environment keyword (``gym.make(id, disturbance=(dx, dy, 0, du, dw))``); a delay between
the controller and the motors is this wrapper.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

RESIDUAL_BASELINES = ("kinematic", "dynamic", "adaptive_dynamic", "mrac")
"""Baselines a residual agent may correct (names of :data:`rowbot_baselines.CONTROLLERS`)."""


class ResidualCommand:
    """The baseline and the sum ``baseline + scale * action`` of a residual agent.

    Arguments:
        env: the environment (or a ``ControllerContext``) the baseline is built for.
        baseline: a name of :data:`RESIDUAL_BASELINES`.
        scale: the correction at ``action = ±1``, ``(u [m/s], omega [rad/s])`` or one
            number for both; each > 0.
        gains: gains of the baseline (``rowbot_baselines.make`` keywords).
    """

    def __init__(self, env: Any, baseline: str = "adaptive_dynamic",
                 scale: float | Sequence[float] = (0.1, 0.3),
                 gains: Mapping[str, Any] | None = None) -> None:
        import rowbot_baselines

        if baseline not in RESIDUAL_BASELINES:
            raise ValueError(f"baseline must be one of {list(RESIDUAL_BASELINES)}, got "
                             f"{baseline!r}")
        values = np.broadcast_to(np.asarray(scale, dtype=np.float64), (2,)).copy() \
            if np.ndim(scale) == 0 else np.asarray(scale, dtype=np.float64)
        if values.shape != (2,) or not np.all(np.isfinite(values)) or np.any(values <= 0):
            raise ValueError(f"scale must be one number or (u, omega), each finite and > 0, "
                             f"got {scale!r}")
        self.baseline_name = baseline
        self.scale = values
        self.gains = dict(gains or {})
        self.controller = rowbot_baselines.make(baseline, env, **self.gains)
        self.limit = np.asarray(self.controller.context.command_limit, dtype=np.float64)

    def base(self, obs: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        """The baseline's commands ``(n, 2)`` for observations ``(n, D)``."""
        command, _ = self.controller.predict(obs, episode_start=episode_start)
        return np.asarray(command, dtype=np.float64).reshape(-1, 2)

    def observe(self, obs: np.ndarray, base: np.ndarray) -> np.ndarray:
        """The agent's observation: ``obs`` with ``base / limit`` appended (float32)."""
        return np.concatenate([obs, base / self.limit], axis=-1).astype(np.float32)

    def command(self, base: np.ndarray, action: np.ndarray) -> np.ndarray:
        """``clip(base + scale * clip(action, -1, 1), -limit, limit)`` (float32)."""
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return np.clip(base + self.scale * action, -self.limit, self.limit).astype(np.float32)

    def spec(self) -> dict[str, Any]:
        """The keywords that rebuild this object."""
        return {"baseline": self.baseline_name, "scale": self.scale.tolist(),
                "gains": self.gains}


class ResidualWrapper(gym.Wrapper):
    """The action is a correction in ``[-1, 1]^2`` of a baseline's command.

    Arguments:
        env: a rowbot-env environment (any wrapper chain).
        baseline, scale, gains: see :class:`ResidualCommand`.

    Observation: the env's observation with the baseline's command divided by the
    command limits appended (2 more entries). ``info["baseline_command"]`` holds the
    baseline's command of the step.
    """

    def __init__(self, env: gym.Env, baseline: str = "adaptive_dynamic",
                 scale: float | Sequence[float] = (0.1, 0.3),
                 gains: Mapping[str, Any] | None = None) -> None:
        super().__init__(env)
        self.residual = ResidualCommand(env, baseline, scale, gains)
        box = env.observation_space
        if not isinstance(box, spaces.Box) or len(box.shape) != 1:
            raise TypeError(f"ResidualWrapper needs a flat Box observation, got {box!r}")
        self.observation_space = spaces.Box(
            np.concatenate([box.low, np.full(2, -1.0, np.float32)]),
            np.concatenate([box.high, np.full(2, 1.0, np.float32)]), dtype=np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._base = np.zeros((1, 2))

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._base = self.residual.base(obs[None], np.array([True]))
        return self.residual.observe(obs[None], self._base)[0], info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        command = self.residual.command(self._base, np.asarray(action).reshape(1, 2))[0]
        obs, reward, terminated, truncated, info = self.env.step(command)
        info["baseline_command"] = self._base[0].copy()
        self._base = self.residual.base(obs[None], np.array([False]))
        return self.residual.observe(obs[None], self._base)[0], reward, terminated, truncated, \
            info


class ActionDelay(gym.Wrapper):
    """Apply each action ``steps`` control periods late (an actuator / communication delay
    of ``steps * dt`` seconds). Until ``steps`` actions have been queued after a reset,
    the robot gets a zero command (it starts at rest). The observation's
    ``last_command`` and ``info["command"]`` are what was applied, i.e. the delayed command
    (what the motor controller reports).

    Arguments:
        env: a RowBot environment (single, not vector).
        steps: the delay in control periods, an integer >= 0 (0: no delay).
    """

    def __init__(self, env: gym.Env, steps: int = 1) -> None:
        if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 0:
            raise ValueError(f"steps must be an integer >= 0 (control periods of delay), "
                             f"got {steps!r}")
        super().__init__(env)
        self.steps = int(steps)
        self._queue: deque[np.ndarray] = deque()

    @property
    def delay_s(self) -> float:
        """The delay in seconds, ``steps * dt``."""
        return self.steps * float(self.env.unwrapped.dt)

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        zero = np.zeros(self.action_space.shape, dtype=self.action_space.dtype)
        self._queue = deque([zero] * self.steps)
        return self.env.reset(**kwargs)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        self._queue.append(np.array(action, dtype=self.action_space.dtype, copy=True))
        return self.env.step(self._queue.popleft())
