"""Domain randomisation: the plant of each episode drawn from the seeded generator.

A :class:`PlantDistribution` says which robot parameters an episode may get: theta
(one of ``theta_choices``, or the configuration's, scaled per component by ``1 + U(-s,
s)``), the motor controller's acceleration limits (one of ``dynamics_choices``) and
delta of eq. 3 (uniform in ``disturbance_range``). With every option off (the default)
no number is drawn, so the episodes of a seed are those of a fixed plant.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, cast

import numpy as np

from rowbot_env._typing import FloatArray

from rowbot_env.simulation.dynamics import substeps_for, theta_checked
from rowbot_env.simulation.model import RobotModel, resolve_theta
from rowbot_env.validation import choice, positive_float

MAX_THETA_SPREAD = 0.9
"""Largest relative spread of theta (keeps theta1, theta2, theta4, theta6 > 0)."""
NO_LIMIT = (math.inf, math.inf)


@dataclass(frozen=True)
class PlantDistribution:
    """Where each episode's plant comes from (see the module docstring).

    ``theta_choices`` ``(k, 6)``, ``accel_choices`` ``(m, 2)`` (``inf``: no limit) and
    ``disturbance_low``/``high`` ``(5,)`` are the resolved options; ``config`` the
    keywords they came from (for ``as_dict``)."""

    theta_choices: np.ndarray
    theta_spread: float
    accel_choices: np.ndarray
    disturbance_low: np.ndarray | None
    disturbance_high: np.ndarray | None
    config: dict[str, Any]

    @property
    def enabled(self) -> bool:
        """True if an option is on: the plant is set at each reset (a single choice
        replaces the configured theta or dynamics, drawing no number)."""
        return (self.config["theta_choices"] is not None or self.theta_spread > 0.0
                or self.config["dynamics_choices"] is not None
                or self.disturbance_low is not None)

    def as_config(self) -> dict[str, Any]:
        return dict(self.config)

    def sample(self, rng: np.random.Generator) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(theta (6,), accel_limit (2,), disturbance (5,))`` of one episode
        (:meth:`sample_block` of one generator)."""
        block = self.sample_block([rng])[:, 0]
        return block[0:6], block[6:8], block[8:13]

    def sample_block(self, rngs: Sequence[np.random.Generator]) -> FloatArray:
        """The plants of one episode per generator, as the ``(13, n)`` block of
        :meth:`rowbot_env.simulation.dynamics.Plant.write` (theta, accel_limit, disturbance rows).

        Each generator draws, in this order and only for the options that are on: the
        theta choice (``integers``), the spread (``random(6)``: theta_i times ``1 + s (2
        r_i - 1)``), the dynamics choice (``integers``), the disturbance (``random(5)``:
        ``low + (high - low) r``). The arithmetic runs once on the whole batch."""
        n = len(rngs)
        thetas, accels = self.theta_choices, self.accel_choices
        spread, low = self.theta_spread, self.disturbance_low
        theta_pick = np.zeros(n, dtype=np.intp)
        accel_pick = np.zeros(n, dtype=np.intp)
        r_theta = np.empty((n, 6)) if spread > 0.0 else None
        r_delta = np.empty((n, 5)) if low is not None else None
        pick_theta, pick_accel = len(thetas) > 1, len(accels) > 1
        for i, rng in enumerate(rngs):
            if pick_theta:
                theta_pick[i] = rng.integers(len(thetas))
            if r_theta is not None:
                rng.random(out=r_theta[i])  # the numbers of random(6)
            if pick_accel:
                accel_pick[i] = rng.integers(len(accels))
            if r_delta is not None:
                rng.random(out=r_delta[i])
        block = np.empty((13, n))
        theta = thetas[theta_pick] if pick_theta else thetas[0]
        if r_theta is not None:
            theta = theta * (1.0 + spread * (2.0 * r_theta - 1.0))
        block[0:6] = theta.T if theta.ndim == 2 else theta[:, None]
        block[6:8] = accels[accel_pick].T if pick_accel else accels[0][:, None]
        if r_delta is None:
            block[8:13] = 0.0
        else:
            high = self.disturbance_high
            assert low is not None and high is not None  # set together, with r_delta
            block[8:13] = (low + (high - low) * r_delta).T
        return block


def plant_distribution(model: RobotModel, *, dynamics: str | None, dt: float,
                       theta_choices: object, theta_spread: object, dynamics_choices: object,
                       disturbance_range: object,
                       presets: dict[str, tuple[float, float] | None]) -> PlantDistribution:
    """Check the randomisation keywords of a task and resolve them (``ValueError``
    naming the keyword for a bad one). Every plant the options can draw is checked
    against :func:`rowbot_env.simulation.dynamics.substeps_for` at its worst corner, so a draw at
    reset never fails."""
    config = {"theta_choices": theta_choices, "theta_spread": theta_spread,
              "dynamics_choices": dynamics_choices, "disturbance_range": disturbance_range}
    if theta_choices is None:
        thetas = np.array([model.theta])
    else:
        if isinstance(theta_choices, (str, bytes)) or not isinstance(theta_choices, Sequence) \
                or len(theta_choices) == 0:
            raise ValueError(f"theta_choices must be None or a non-empty list of presets "
                             f"or 6-vectors, got {theta_choices!r}")
        thetas = np.array([resolve_theta(t, f"theta_choices[{i}]")
                           for i, t in enumerate(theta_choices)])
    spread = positive_float("theta_spread", theta_spread, allow_zero=True)
    if spread > MAX_THETA_SPREAD:
        raise ValueError(f"theta_spread must be in [0, {MAX_THETA_SPREAD}], got {theta_spread!r}")
    # The worst corner: smallest inertias, largest dampings (the shortest time constant).
    worst = thetas * np.array([1 - spread, 1 - spread, 1, 1 + spread, 1, 1 + spread])
    theta_checked(worst, "theta (at the theta_spread corner)")
    try:
        substeps_for(worst, dt)
    except ValueError as why:  # name the keywords that can draw the plant
        given = [f"{k}={config[k]!r}" for k in ("theta_choices", "theta_spread")
                 if config[k] is not None and not (k == "theta_spread" and spread == 0.0)]
        raise ValueError(f"{' with '.join(given)} can draw a plant too stiff for dt: "
                         f"{why}") from None
    if dynamics_choices is None:
        nominal = model.accel_limit if model.accel_limit is not None else NO_LIMIT
        accels = np.array([nominal])
    else:
        if isinstance(dynamics_choices, (str, bytes)) or not isinstance(dynamics_choices,
                                                                        Sequence) \
                or len(dynamics_choices) == 0:
            raise ValueError(f"dynamics_choices must be None or a non-empty list of "
                             f"{sorted(presets)}, got {dynamics_choices!r}")
        accels = np.array([presets[choice(f"dynamics_choices[{i}]", d, list(presets))]
                           or NO_LIMIT for i, d in enumerate(dynamics_choices)])
    low: FloatArray | None = None
    high: FloatArray | None = None
    if disturbance_range is not None:
        try:  # a TypeError for a value that is not iterable
            low, high = (np.asarray(v, dtype=np.float64)
                         for v in cast(Iterable[object], disturbance_range))
        except (TypeError, ValueError):
            low = None
        if (low is None or high is None or low.shape != (5,) or high.shape != (5,)
                or not np.all(np.isfinite(low)) or not np.all(np.isfinite(high))
                or np.any(low > high) or low[2] != 0.0 or high[2] != 0.0):
            raise ValueError(
                f"disturbance_range must be None or (low, high), two 5-vectors of delta of "
                f"eq. 3 with low <= high and 0 in component 2, got {disturbance_range!r}")
    del dynamics  # the nominal limits are the model's
    return PlantDistribution(thetas, spread, accels, low, high, config)
