"""Randomised plants: the robots an agent is trained, validated and tested on.

A :class:`PlantCase` is one robot and one start: θ of eq. 1, a dynamics preset, the spread of
the start around the reference and the seed of the start. :func:`sample_plant` draws one
around the paper's robot and the published sets of :data:`rowbot_env.THETA_PRESETS`
(each θ_i times ``exp(N(0, spread))``), under the slow or the fast dynamics.

Three disjoint uses, with disjoint seeds:

* **training**: :class:`RandomPlant` draws a new plant at every ``reset`` from a generator
  seeded by the first ``reset(seed=s)``; the start seeds it draws are below
  :data:`MAX_TRAINING_SEED` whatever ``s``;
* **validation** (checkpoint selection): the fixed set ``plant_set("validation")``;
* **held-out test**: the fixed set ``plant_set("held_out")`` (60 plants), whose start
  seeds are >= :data:`MAX_TRAINING_SEED` and never used in training or validation.

:class:`RandomPlant` gives each plant to the environment it wraps at run time:
``env.unwrapped.configure_plant(theta=..., dynamics=..., start_position_std=...)``
(:meth:`rowbot_env.envs.tracking_env.TrackingEnv.configure_plant`, on every task's single
environment) sets the core's plant and start spread and makes the environment the one
``gym.make`` builds with those keywords, so an agent sees the same numbers as in that
environment, and ``info`` carries ``plant`` only at reset (from :class:`RandomPlant`), as
there. No environment is built per reset: the row crop's task builds its route again
when the plant's acceleration limits change it (its tank refills to the configured robot
at every reset). The core's own randomisation keywords (``theta_spread``, ``theta_choices``, ...) draw from other
distributions; the plant sets here keep their fixed definitions, so every shipped
agent's validation and held-out numbers stay comparable.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from rowbot_env import THETA_PRESETS

DEFAULT_BASES: tuple[str, ...] = (
    "paper", "paper", "paper", "pioneer3dx", "pioneer3dx_laser", "pioneer2", "pioneer2_pc",
    "wheelchair_55kg", "wheelchair_125kg",
)
"""Presets θ is drawn around (the paper's robot three times as often as each other)."""
DEFAULT_DYNAMICS: tuple[str, ...] = ("slow", "fast")
DEFAULT_SPREAD = 0.2
"""Standard deviation of log(θ_i / θ_i,preset)."""
DEFAULT_START_STD = (0.02, 0.15)
"""Range [m] of the start spread ``start_position_std`` (uniform)."""
MAX_TRAINING_SEED = 1_000_000
"""Training seeds are below this; the fixed plant sets use seeds at or above it."""

PLANT_SETS: dict[str, dict[str, int]] = {
    # name: generator seed of the plants, first start seed, number of plants
    "validation": {"seed": 5_000_001, "first_start_seed": 2 * MAX_TRAINING_SEED, "n": 12},
    "held_out": {"seed": 7_000_001, "first_start_seed": 3 * MAX_TRAINING_SEED, "n": 60},
}
"""The fixed plant sets by name (see :func:`plant_set`)."""


@dataclass(frozen=True)
class PlantCase:
    """One robot and one start.

    Attributes:
        theta: θ1..θ6 of eq. 1.
        dynamics: a preset of :data:`rowbot_env.DYNAMICS_PRESETS`.
        start_position_std: spread [m] of the start of h around h_d(0).
        seed: the ``reset(seed=...)`` of the start.
        base: the preset θ was drawn around.
    """

    theta: tuple[float, ...]
    dynamics: str
    start_position_std: float
    seed: int
    base: str = ""

    def env_kwargs(self) -> dict[str, Any]:
        """The ``gym.make`` keywords of this plant (``dynamics`` included)."""
        return {"theta": tuple(self.theta), "dynamics": self.dynamics,
                "start_position_std": self.start_position_std}

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _check_spread(spread: Any) -> float:
    if isinstance(spread, bool) or not isinstance(spread, (int, float)) or \
            not (math.isfinite(spread) and spread >= 0):
        raise ValueError(f"spread must be a number >= 0 (std of log θ_i), got {spread!r}")
    return float(spread)


def _check_names(name: str, values: Sequence[str], valid: Sequence[str]) -> tuple[str, ...]:
    values = (values,) if isinstance(values, str) else tuple(values)
    bad = [v for v in values if v not in valid]
    if not values or bad:
        raise ValueError(f"{name} must be a non-empty list of {list(valid)}, got {list(values)}")
    return values


def sample_plant(rng: np.random.Generator, spread: float = DEFAULT_SPREAD,
                 bases: Sequence[str] = DEFAULT_BASES,
                 dynamics: Sequence[str] = DEFAULT_DYNAMICS,
                 start_position_std: Sequence[float] = DEFAULT_START_STD,
                 seed: int | None = None) -> PlantCase:
    """Draw one :class:`PlantCase` from ``rng``: a base preset of ``bases``, θ_i = θ_i,base ·
    exp(N(0, ``spread``)), a preset of ``dynamics``, a start spread uniform in
    ``start_position_std`` = (low, high) and a start seed (``seed``, else drawn below
    :data:`MAX_TRAINING_SEED`)."""
    from rowbot_env import DYNAMICS_PRESETS

    spread = _check_spread(spread)
    bases = _check_names("bases", bases, list(THETA_PRESETS))
    dynamics = _check_names("dynamics", dynamics, list(DYNAMICS_PRESETS))
    low, high = (float(v) for v in start_position_std)
    if not (0 <= low <= high):
        raise ValueError(f"start_position_std must be (low, high) with 0 <= low <= high, got "
                         f"{tuple(start_position_std)!r}")
    base = bases[int(rng.integers(len(bases)))]
    theta = np.asarray(THETA_PRESETS[base]) * np.exp(rng.normal(0.0, spread, 6))
    dyn = dynamics[int(rng.integers(len(dynamics)))]
    std = float(rng.uniform(low, high))
    start_seed = int(rng.integers(MAX_TRAINING_SEED)) if seed is None else int(seed)
    return PlantCase(tuple(float(round(v, 6)) for v in theta), dyn, round(std, 4), start_seed,
                 base)


def plant_set(name: str) -> list[PlantCase]:
    """The fixed plant set ``name`` of :data:`PLANT_SETS`: the same plants and starts on
    every machine and for every policy. Plants alternate between the slow (even index)
    and the fast (odd index) dynamics, so each set holds as many of both."""
    if name not in PLANT_SETS:
        raise ValueError(f"unknown plant set {name!r}; valid sets: {sorted(PLANT_SETS)}")
    spec = PLANT_SETS[name]
    rng = np.random.default_rng(spec["seed"])
    return [sample_plant(rng, dynamics=(DEFAULT_DYNAMICS[k % 2],),
                         seed=spec["first_start_seed"] + k) for k in range(spec["n"])]


# ------------------------------------------------------------------------ wrapper
def next_case(wrapper: Any, fixed: Sequence[Any] | None, seed: int | None, salt: int,
              draw: Callable[[np.random.Generator], Any]) -> Any:
    """The case the next episode of a randomising wrapper (:class:`RandomPlant`,
    :class:`rowbot_agents.field_sets.RandomField`) runs: with a ``fixed`` set, case
    ``wrapper._next`` modulo its length, then ``wrapper._next += wrapper._stride``; else
    ``draw(wrapper._rng)``, the generator seeded by ``reset(seed=s)`` as
    ``default_rng([s, salt])`` (unseeded if the first reset gives no seed)."""
    if fixed is not None:
        case = fixed[wrapper._next % len(fixed)]
        wrapper._next += wrapper._stride
        return case
    if seed is not None:
        wrapper._rng = np.random.default_rng([int(seed), salt])
    elif wrapper._rng is None:
        wrapper._rng = np.random.default_rng()
    return draw(wrapper._rng)


class RandomPlant(gym.Wrapper):
    """A new plant at every episode (domain randomisation), or a fixed plant set in turn.

    Arguments:
        env: an environment from ``gym.make`` of a rowbot-env task.
        spread, bases, dynamics, start_position_std: the distribution of
            :func:`sample_plant` (used when ``plants`` is ``None``).
        plants: the name of a fixed set of :data:`PLANT_SETS` or a list of :class:`PlantCase`:
            the k-th reset runs plant ``k mod len(plants)`` from its own start seed
            (evaluation), ignoring the seed passed to ``reset``.
        index, stride: with ``plants``, the plant of the first reset and the step between
            resets: env i of n validation envs takes ``index=i, stride=n`` and so runs
            plant i at every reset.

    The plant generator is seeded by the first ``reset(seed=s)``; each plant's start seed
    is drawn from it, so a run is determined by its seed. ``info["plant"]`` holds the
    plant at reset. The plant goes to the wrapped environment at run time
    (``env.unwrapped.configure_plant``, see the module docstring); ``TypeError`` for an
    environment without it.
    """

    def __init__(self, env: gym.Env, spread: float = DEFAULT_SPREAD,
                 bases: Sequence[str] = DEFAULT_BASES,
                 dynamics: Sequence[str] = DEFAULT_DYNAMICS,
                 start_position_std: Sequence[float] = DEFAULT_START_STD,
                 plants: str | Sequence[PlantCase] | None = None, index: int = 0,
                 stride: int = 1) -> None:
        super().__init__(env)
        if not callable(getattr(env.unwrapped, "configure_plant", None)):
            raise TypeError(f"RandomPlant needs an environment of a rowbot-env task, whose "
                            f"unwrapped env has configure_plant(), got {env!r}")
        # The distribution as plain values, not a closure: the wrapper pickles (issue 19).
        self._distribution = (spread, bases, dynamics, start_position_std)
        self._sampler(np.random.default_rng(0))  # check the arguments now
        self.plants = plant_set(plants) if isinstance(plants, str) else \
            (None if plants is None else list(plants))
        if self.plants is not None and not self.plants:
            raise ValueError("plants must hold at least one PlantCase")
        for name, value in (("index", index), ("stride", stride)):
            if isinstance(value, bool) or not isinstance(value, int) or value < (name == "stride"):
                raise ValueError(f"{name} must be an integer >= {int(name == 'stride')}, got "
                                 f"{value!r}")
        self._next, self._stride = index, stride
        self._rng: np.random.Generator | None = None
        self.plant: PlantCase | None = None

    def _sampler(self, rng: np.random.Generator) -> PlantCase:
        """A plant of the distribution given to the constructor (:func:`sample_plant`)."""
        return sample_plant(rng, *self._distribution)

    def reset(self, *, seed: int | None = None,
              options: Mapping[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        plant = next_case(self, self.plants, seed, 0x91A47, self._sampler)
        # the environment gym.make builds with these keywords, without building it
        self.env.unwrapped.configure_plant(**plant.env_kwargs())
        self.plant = plant
        obs, info = self.env.reset(seed=plant.seed, options=options)
        info["plant"] = plant.as_dict()
        return obs, info


# --------------------------------------------------------------------- evaluation
def evaluate_plants(policies: Mapping[str, Any], plants: str | Sequence[PlantCase] = "held_out",
                    task: str = "figure_eight", duration: float | None = None,
                    tolerance: float | None = None,
                    progress: Callable[[Any], None] | None = None) -> list[Any]:
    """Run every policy (a policy, a factory ``env -> policy`` or a ``PolicySpec``) on
    every plant of ``plants`` (a set name or a list) through
    :func:`rowbot_agents.evaluation.run_episode`: the same θ, dynamics and start for every
    policy. Records come back ordered by policy, then plant; each record's
    ``config["plant"]`` is the plant's index in the set."""
    from .evaluation import PolicySpec, run_episode
    from rowbot_env import metrics as M

    chosen = plant_set(plants) if isinstance(plants, str) else list(plants)
    if not policies or not chosen:
        raise ValueError("evaluate_plants() needs at least one policy and one plant")
    tol = M.DEFAULT_TOLERANCE_M if tolerance is None else tolerance
    records = []
    for name, policy in policies.items():
        spec = policy if isinstance(policy, PolicySpec) else PolicySpec(name, policy)
        for k, plant in enumerate(chosen):
            record = run_episode(spec.policy, task, seed=plant.seed, duration=duration,
                                 env_kwargs=plant.env_kwargs(), recorders=spec.recorders,
                                 name=spec.name, tolerance=tol)
            record.config["plant"] = k
            records.append(record)
            if progress is not None:
                progress(record)
    return records


def plant_summary(records: Sequence[Any]) -> list[dict[str, Any]]:
    """Per policy and dynamics (and ``"all"``): ``n``, ``runaways`` (terminated runs),
    ``settled_median`` [m] (median over plants of the second-half RMS error),
    ``within_tol`` (mean fraction of time in the band), ``tv_median`` (median command
    total variation), ``rms_median`` [m]."""
    groups: dict[tuple[str, str], list[Any]] = {}
    for r in records:
        for dyn in (r.dynamics, "all"):
            groups.setdefault((r.policy, dyn), []).append(r)
    rows = []
    for (policy, dyn), group in groups.items():
        metric = lambda key: np.array([r.metrics[key] for r in group])  # noqa: E731
        rows.append({"policy": policy, "dynamics": dyn, "n": len(group),
                     "runaways": int(sum(r.terminated for r in group)),
                     "settled_median": float(np.median(metric("settled_rms"))),
                     "within_tol": float(np.mean(metric("within_tol"))),
                     "tv_median": float(np.median(metric("smoothness"))),
                     "rms_median": float(np.median(metric("rms_error")))})
    return rows
