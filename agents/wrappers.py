"""Unmodelled effects of a real robot, as Gymnasium wrappers of any RowBot environment.

The paper's real robot had a rear caster, wheel slip and delays (sec. IV, Fig. 4) that
its simulation (and eq. 1) leave out. The constant disturbance δ of eq. 3 is an
environment keyword (``gym.make(id, disturbance=(dx, dy, 0, du, dw))``); a delay between
the controller and the motors is this wrapper.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np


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
