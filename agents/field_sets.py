"""Fixed row-crop fields and plants: the cases a row-crop agent is validated and tested on.

A :class:`FieldCase` is one field, one robot and one start: a
:meth:`rowbot_env.CropField.regular` field (number of rows, row length, spacing, heading
and origin), a lateral slope (``slope_rad``), θ of eq. 1 drawn around a preset of
:data:`rowbot_env.THETA_PRESETS` with a dynamics preset (:func:`rowbot_agents.plants.sample_plant`),
and the seed of the start (which also draws the task's realities and weeds). Every case is
a field ``RowBot/RowCrop-v1`` accepts: its rows are never under a wheel of the default
1.0 m track (:func:`rowbot_env.tasks.row_crop.realities.check_wheel_rows` with -v1's
``wheel_row_clearance``).

The cases come in groups (:data:`FIELD_GROUPS`), each varying one thing beside the plant:

* ``plant``: the default field (4 rows of 10 m, 0.75 m apart, as the row-crop agents were
  trained on), θ and dynamics drawn;
* ``turned``: the default field turned to a drawn heading and moved to a drawn origin;
* ``layout``: a drawn number of rows, row length and spacing, at a drawn heading;
* ``slope``: the default field on a drawn lateral slope, at a drawn heading;
* ``curved``: the default field's rows following a sine
  (:meth:`rowbot_env.CropField.sinusoidal`, virtual_maize_field's curved rows), its
  number of half waves per row and amplitude drawn as
  :meth:`rowbot_env.CropField.generate_curved` draws them, at a drawn heading.

``curved`` is the last group, so the cases of the other groups (drawn first, from the
same generator) are the ones the sets held before it was added.

Three disjoint uses, with disjoint seeds (as :mod:`rowbot_agents.plants` for the figure eight):

* **training**: :class:`RandomField` draws a new case at every ``reset`` from a generator
  seeded by the first ``reset(seed=s)``; its start seeds are below
  :data:`rowbot_agents.plants.MAX_TRAINING_SEED` whatever ``s``, as every seed
  ``rowbot-train`` passes (``train`` refuses others); a config without it trains on its
  one field;
* **validation**: ``field_set("validation")`` (one case per group), start seeds from
  :data:`FIELD_SETS` ``["validation"]["first_start_seed"]``;
* **held-out test**: ``field_set("held_out")`` (three cases per group), start seeds from
  ``FIELD_SETS["held_out"]["first_start_seed"]``, used by no training or validation run
  (``rowbot-compare --plants held_out --tasks row_crop`` and the row-crop model cards).
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from rowbot_env import ROW_CROP_ID, ROW_CROP_V1_ID, CropField
from rowbot_env.validation import integer
from .plants import DEFAULT_DYNAMICS, MAX_TRAINING_SEED, next_case, sample_plant

FIELD_GROUPS: tuple[str, ...] = ("plant", "turned", "layout", "slope", "curved")
"""The case groups (see the module docstring)."""
STRAIGHT_GROUPS: tuple[str, ...] = FIELD_GROUPS[:4]
"""The groups before ``curved`` was added, and :class:`RandomField`'s default: the shipped
agents' configs (``RandomField: {}``) trained on them, and keep meaning that;
``groups=FIELD_GROUPS`` trains on curved rows too."""
ROWS_RANGE = (2, 6)
"""Number of rows of a ``layout`` case (uniform, both ends included)."""
LENGTH_RANGE = (5.0, 12.0)
"""[m] row length of a ``layout`` case (uniform); 12 m is virtual_maize_field's."""
SPACING_RANGE = (0.62, 0.9)
"""[m] row spacing of a ``layout`` case (uniform): maize and soybean rows (0.75-0.76 m)
and around; from 0.4 to 0.6 m a wheel of the 1.0 m track would drive on a neighbouring
row, which ``RowBot/RowCrop-v1`` refuses."""
SLOPE_RANGE = (0.05, 0.2)
"""[rad] lateral slope of a ``slope`` case (uniform; -v1 accepts up to 0.35)."""
ORIGIN_HALF_WIDTH = 20.0
"""[m] the origin of a turned case is uniform in this square around the world origin."""

FIELD_SETS: dict[str, dict[str, int]] = {
    # name: generator seed of the cases, first start seed, cases per group
    "validation": {"seed": 5_100_001, "first_start_seed": 4 * MAX_TRAINING_SEED, "per_group": 1},
    "held_out": {"seed": 7_100_001, "first_start_seed": 5 * MAX_TRAINING_SEED, "per_group": 3},
}
"""The fixed row-crop sets by name (see :func:`field_set`); their start seeds are apart
from the figure eight's plant sets and from training."""
_MAX_DRAWS = 100  # redraws of a layout -v1 would refuse (none with SPACING_RANGE)


@dataclass(frozen=True)
class FieldCase:
    """One field, one robot and one start.

    Attributes:
        group: the group of :data:`FIELD_GROUPS` it was drawn for.
        n_rows, length, spacing: the rows [-, m, m] (``CropField.regular``).
        heading: direction [rad] of the rows in the world frame.
        origin: world position [m] of the start of row 0.
        slope_rad: lateral slope [rad] (``slope_rad`` of the row-crop task).
        theta: θ1..θ6 of eq. 1 (with the tank full).
        dynamics: a preset of :data:`rowbot_env.DYNAMICS_PRESETS`.
        seed: the ``reset(seed=...)`` of the start, the realities and the weeds.
        base: the preset θ was drawn around.
        amplitude, wavelength: [m] the sine row 0's centre line follows
            (:meth:`rowbot_env.CropField.sinusoidal`); both 0: straight rows. Only a
            ``curved`` case has them.
    """

    group: str
    n_rows: int
    length: float
    spacing: float
    heading: float
    origin: tuple[float, float]
    slope_rad: float
    theta: tuple[float, ...]
    dynamics: str
    seed: int
    base: str = ""
    amplitude: float = 0.0
    wavelength: float = 0.0

    def __post_init__(self) -> None:
        if self.group not in FIELD_GROUPS:
            raise ValueError(f"group must be one of {list(FIELD_GROUPS)}, got {self.group!r}")
        curved = self.group == "curved"
        if curved != (self.amplitude != 0.0) or curved != (self.wavelength > 0.0):
            raise ValueError(
                f"amplitude and wavelength must both be non-zero (wavelength > 0) for a "
                f"'curved' case and both 0 otherwise, got amplitude={self.amplitude!r}, "
                f"wavelength={self.wavelength!r} for group {self.group!r}")

    def field_kwargs(self) -> dict[str, Any]:
        """The row-crop ``field`` keyword: ``CropField.regular``'s keywords, with
        ``amplitude`` and ``wavelength`` (``CropField.sinusoidal``'s) on a curved case."""
        kwargs = {"n_rows": self.n_rows, "length": self.length, "spacing": self.spacing,
                  "heading": self.heading, "origin": tuple(self.origin)}
        if self.group == "curved":
            kwargs.update(amplitude=self.amplitude, wavelength=self.wavelength)
        return kwargs

    def field(self) -> CropField:
        return CropField.from_keywords(self.field_kwargs())

    def env_kwargs(self) -> dict[str, Any]:
        """The ``gym.make`` keywords of this case (``field``, ``slope_rad``, ``theta``,
        ``dynamics``)."""
        return {"field": self.field_kwargs(), "slope_rad": self.slope_rad,
                "theta": tuple(self.theta), "dynamics": self.dynamics}

    def key(self) -> tuple[Any, ...]:
        """What makes the case: the field, slope, plant and start seed (not its name)."""
        return (self.n_rows, self.length, self.spacing, self.heading, tuple(self.origin),
                self.slope_rad, tuple(self.theta), self.dynamics, self.seed, self.amplitude,
                self.wavelength)

    def describe(self) -> str:
        """A short description for a table: rows, heading, slope and the plant."""
        sine = (f", rows on a sine of {self.amplitude:+.2f} m, wavelength "
                f"{self.wavelength:.2f} m" if self.group == "curved" else "")
        return (f"{self.n_rows} x {self.length:.1f} m, {self.spacing:.2f} m apart{sine}, "
                f"heading {math.degrees(self.heading):.0f}°, slope {self.slope_rad:.2f} rad, "
                f"θ around {self.base}, {self.dynamics}")

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


def _default_layout() -> tuple[int, float, float]:
    field = CropField.regular()
    return field.n_rows, field.length, field.min_spacing


def _valid_on_v1(n_rows: int, length: float, spacing: float) -> bool:
    """Whether ``RowBot/RowCrop-v1`` (its ``wheel_row_clearance``, the default track and
    crop strip) accepts the field."""
    from rowbot_env.registration import V1_KWARGS
    from rowbot_env.tasks.row_crop.realities import check_wheel_rows, rowcrop_config

    cfg = rowcrop_config()
    try:
        check_wheel_rows(CropField.regular(n_rows, length, spacing), cfg["track_width"],
                         cfg["crop_half_width"], V1_KWARGS[ROW_CROP_V1_ID]["wheel_row_clearance"])
    except ValueError:
        return False
    return True


def sample_field_case(rng: np.random.Generator, group: str | None = None,
                      dynamics: Sequence[str] = DEFAULT_DYNAMICS,
                      seed: int | None = None) -> FieldCase:
    """Draw one :class:`FieldCase` of ``group`` (else a group drawn uniformly from
    :data:`FIELD_GROUPS`) from ``rng``: the field of the group (see the module docstring),
    the plant of :func:`rowbot_agents.plants.sample_plant` under a preset of ``dynamics``, and
    the start seed ``seed`` (else drawn below :data:`rowbot_agents.plants.MAX_TRAINING_SEED`)."""
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {rng!r}")
    if group is None:
        group = FIELD_GROUPS[int(rng.integers(len(FIELD_GROUPS)))]
    elif group not in FIELD_GROUPS:
        raise ValueError(f"group must be one of {list(FIELD_GROUPS)}, got {group!r}")
    n_rows, length, spacing = _default_layout()
    heading, origin, slope = 0.0, (0.0, 0.0), 0.0
    if group != "plant":
        heading = round(float(rng.uniform(-math.pi, math.pi)), 6)
    if group == "turned":
        origin = tuple(round(float(v), 4) for v in
                       rng.uniform(-ORIGIN_HALF_WIDTH, ORIGIN_HALF_WIDTH, 2))  # type: ignore[assignment]
    elif group == "layout":
        for _ in range(_MAX_DRAWS):
            n_rows = int(rng.integers(ROWS_RANGE[0], ROWS_RANGE[1] + 1))
            length = round(float(rng.uniform(*LENGTH_RANGE)), 3)
            spacing = round(float(rng.uniform(*SPACING_RANGE)), 4)
            if _valid_on_v1(n_rows, length, spacing):
                break
        else:  # pragma: no cover - SPACING_RANGE is valid throughout
            raise RuntimeError("no layout RowBot/RowCrop-v1 accepts in SPACING_RANGE")
    elif group == "slope":
        slope = round(float(rng.uniform(*SLOPE_RANGE)), 4)
    amplitude = wavelength = 0.0
    if group == "curved":
        amplitude, wavelength = CropField.regular(n_rows, length, spacing).draw_sine(rng)
        amplitude, wavelength = round(amplitude, 4), round(wavelength, 4)
    plant = sample_plant(rng, dynamics=dynamics, seed=seed)
    return FieldCase(group, n_rows, length, spacing, heading, origin, slope, plant.theta,
                     plant.dynamics, plant.seed, plant.base, amplitude, wavelength)


def field_set(name: str) -> list[FieldCase]:
    """The fixed row-crop set ``name`` of :data:`FIELD_SETS`: the same fields, plants and
    starts on every machine and for every policy, ordered by group; within the set the
    dynamics alternate between slow (even index) and fast (odd index)."""
    if name not in FIELD_SETS:
        raise ValueError(f"unknown row-crop field set {name!r}; valid sets: {sorted(FIELD_SETS)}")
    spec = FIELD_SETS[name]
    rng = np.random.default_rng(spec["seed"])
    cases = []
    for group in FIELD_GROUPS:
        for _ in range(spec["per_group"]):
            k = len(cases)
            cases.append(sample_field_case(rng, group, dynamics=(DEFAULT_DYNAMICS[k % 2],),
                                           seed=spec["first_start_seed"] + k))
    return cases


# ------------------------------------------------------------------------ wrapper
ROW_CROP_IDS = (ROW_CROP_ID, ROW_CROP_V1_ID)
_CASE_KEYS = ("field", "field_seed", "slope_rad", "theta", "dynamics", "accel_limit")


def _replace_base_env(env: gym.Env, new_base: gym.Env) -> None:
    """Put ``new_base`` in place of the innermost environment of the chain ``env``: a new
    field is a new route, so :class:`RandomField` builds the field's environment (unlike
    :class:`rowbot_agents.plants.RandomPlant`, whose plants change at run time)."""
    link = env
    while isinstance(getattr(link, "env", None), gym.Wrapper):
        link = link.env
    if not isinstance(link, gym.Wrapper):
        raise TypeError(f"RandomField needs a wrapped environment (from gym.make), got {env!r}")
    link.env.close()
    link.env = new_base


class RandomField(gym.Wrapper):
    """A new row-crop field and plant at every episode, or a fixed field set in turn.

    Arguments:
        env: an environment from ``gym.make`` of ``RowBot/RowCrop-v0`` or ``-v1``.
        groups: the groups :func:`sample_field_case` draws from (used when ``cases`` is
            ``None``; default :data:`STRAIGHT_GROUPS`, every group but ``curved``, so that
            the shipped configs draw what they trained on; the held-out set has curved
            fields all the same).
        cases: the name of a set of :data:`FIELD_SETS` or a list of :class:`FieldCase`:
            the k-th reset runs case ``k mod len(cases)`` from its own start seed
            (evaluation), ignoring the seed passed to ``reset``.
        index, stride: with ``cases``, the case of the first reset and the step between
            resets (validation env i of n takes ``index=i, stride=n``).

    The case generator is seeded by the first ``reset(seed=s)`` (``[s, 0xF1E1D]``, a
    stream apart from :class:`rowbot_agents.plants.RandomPlant`'s); each case's start seed
    is drawn from it below :data:`rowbot_agents.plants.MAX_TRAINING_SEED`. The environment is
    rebuilt under the wrapper chain with the case's ``gym.make`` keywords (the field
    defines the route) and reset from the case's seed; ``info["field_case"]`` holds the
    case at reset.
    """

    def __init__(self, env: gym.Env, groups: Sequence[str] = STRAIGHT_GROUPS,
                 cases: str | Sequence[FieldCase] | None = None, index: int = 0,
                 stride: int = 1) -> None:
        super().__init__(env)
        if env.spec is None or env.spec.id not in ROW_CROP_IDS:
            raise TypeError(f"RandomField needs an environment of {list(ROW_CROP_IDS)} made by "
                            f"gym.make, got {env.spec.id if env.spec else env!r}")
        self._env_id = env.spec.id
        self._kwargs = {k: v for k, v in (env.spec.kwargs or {}).items() if k not in _CASE_KEYS}
        groups = (groups,) if isinstance(groups, str) else tuple(groups)
        bad = [g for g in groups if g not in FIELD_GROUPS]
        if not groups or bad:
            raise ValueError(f"groups must be a non-empty list of {list(FIELD_GROUPS)}, got "
                             f"{list(groups)}")
        self._groups = groups
        if isinstance(cases, str):
            cases = field_set(cases)
        self.cases = None if cases is None else list(cases)
        if self.cases == []:
            raise ValueError("cases must hold at least one FieldCase")
        self._next = integer("index", index, 0, sys.maxsize)
        self._stride = integer("stride", stride, 1, sys.maxsize)
        self._rng: np.random.Generator | None = None
        self.case: FieldCase | None = None

    def _draw(self, rng: np.random.Generator) -> FieldCase:
        """A case of a group drawn uniformly (:func:`sample_field_case`)."""
        return sample_field_case(rng, self._groups[int(rng.integers(len(self._groups)))])

    def reset(self, *, seed: int | None = None,
              options: Mapping[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        case = next_case(self, self.cases, seed, 0xF1E1D, self._draw)
        _replace_base_env(self.env, gym.make(self._env_id, **self._kwargs,
                                             **case.env_kwargs()).unwrapped)
        self.case = case
        obs, info = self.env.reset(seed=case.seed, options=options)
        info["field_case"] = case.as_dict()
        return obs, info


# --------------------------------------------------------------------- evaluation
def case_task(task: str) -> str:
    """The task a case runs on for a policy of ``task``: ``row_crop_v1`` for everything
    but a policy that sees only -v0's observation (``row_crop``)."""
    return "row_crop" if task == "row_crop" else "row_crop_v1"


def evaluate_fields(policies: Mapping[str, Any], cases: str | Sequence[FieldCase] = "held_out",
                    tasks: Mapping[str, str] | None = None, duration: float | None = None,
                    progress: Callable[[Any], None] | None = None) -> list[Any]:
    """Run every policy (a policy, a factory ``env -> policy`` or a ``PolicySpec``) on every
    case of ``cases`` (a set name or a list) through
    :func:`rowbot_agents.evaluation.run_episode`, on ``RowBot/RowCrop-v1`` unless ``tasks``
    maps the policy's name to ``"row_crop"`` (an agent trained on -v0: the same field,
    plant and start on -v0). Records come back ordered by policy, then case; each
    record's ``config["field_case"]`` is the case's index in the set."""
    from .evaluation import PolicySpec, run_episode

    chosen = field_set(cases) if isinstance(cases, str) else list(cases)
    if not policies or not chosen:
        raise ValueError("evaluate_fields() needs at least one policy and one case")
    records = []
    for name, policy in policies.items():
        spec = policy if isinstance(policy, PolicySpec) else PolicySpec(name, policy)
        task = case_task((tasks or {}).get(name, "row_crop_v1"))
        for k, case in enumerate(chosen):
            record = run_episode(spec.policy, task, seed=case.seed, duration=duration,
                                 env_kwargs=case.env_kwargs(), recorders=spec.recorders,
                                 name=spec.name)
            record.config["field_case"] = k
            records.append(record)
            if progress is not None:
                progress(record)
    return records


def field_summary(records: Sequence[Any], cases: Sequence[FieldCase],
                  index_key: str = "field_case") -> list[dict[str, Any]]:
    """Per policy and case group (in :data:`FIELD_GROUPS`' order, then ``"all"``), from
    records whose ``config[index_key]`` indexes ``cases``: ``policy``, ``group``, ``env_id``, ``n``,
    ``weeds_treated`` (mean fraction), ``crop_damage`` (mean wheel entries per run),
    ``finished``, ``failed`` (counts), ``lateral_rms_median``, ``lateral_p95_median`` [m]
    (medians over the runs that drove a row; ``None`` if none did) and ``rms_median`` [m]
    (tracking)."""
    groups: dict[tuple[str, str], list[Any]] = {}
    for r in records:
        group = cases[r.config[index_key]].group
        for g in (group, "all"):
            groups.setdefault((r.policy, g), []).append(r)
    policies = list(dict.fromkeys(r.policy for r in records))
    order = {g: i for i, g in enumerate((*FIELD_GROUPS, "all"))}
    rows = []
    for policy, group in sorted(groups, key=lambda k: (policies.index(k[0]), order[k[1]])):
        runs = groups[(policy, group)]

        def values(key: str, runs: list[Any] = runs) -> np.ndarray:
            return np.array([r.metrics[key] for r in runs], dtype=np.float64)

        def median(key: str) -> float | None:  # None (JSON null): no run drove a row
            finite = values(key)[np.isfinite(values(key))]
            return float(np.median(finite)) if finite.size else None

        rows.append({"policy": policy, "group": group,
                     "env_id": ", ".join(sorted({r.env_id for r in runs})), "n": len(runs),
                     "weeds_treated": float(np.mean(values("weeds_treated"))),
                     "crop_damage": float(np.mean(values("crop_damage"))),
                     "finished": int(np.sum(values("finished"))),
                     "failed": int(sum(r.terminated and not r.metrics["finished"]
                                       for r in runs)),
                     "lateral_rms_median": median("lateral_rms"),
                     "lateral_p95_median": median("lateral_p95"),
                     "rms_median": median("rms_error")})
    return rows


def _cm(value: float | None) -> str:
    return f"{100 * value:.2f}" if value is not None and math.isfinite(value) else "–"


def field_table(rows: Sequence[Mapping[str, Any]], group: str,
                labels: Mapping[str, str] | None = None) -> str:
    """The Markdown table of :func:`field_summary`'s rows of ``group``: one line per
    policy, with the environment id it ran on."""
    lines = ["| controller | ran on | runs | weeds treated [%] | wheels in a row (per run) | "
             "finished | runaways | lateral RMS median [cm] | lateral p95 median [cm] | "
             "tracking RMS median [cm] |", "|" + "---|" * 10]
    for r in rows:
        if r["group"] != group:
            continue
        name = (labels or {}).get(r["policy"], r["policy"])
        lines.append(f"| {name} | {r['env_id']} | {r['n']} | {100 * r['weeds_treated']:.1f} | "
                     f"{r['crop_damage']:.2f} | {r['finished']}/{r['n']} | "
                     f"{r['failed']}/{r['n']} | {_cm(r['lateral_rms_median'])} | "
                     f"{_cm(r['lateral_p95_median'])} | {_cm(r['rms_median'])} |")
    return "\n".join(lines)


def field_tables(rows: Sequence[Mapping[str, Any]], cases: Sequence[FieldCase],
                 labels: Mapping[str, str] | None = None, level: str = "###") -> str:
    """One :func:`field_table` per group present (each headed by its cases), then
    ``all``."""
    parts = []
    for group in [*dict.fromkeys(c.group for c in cases), "all"]:
        if not any(r["group"] == group for r in rows):
            continue
        if group == "all":
            parts += [f"{level} all {len(cases)} cases", ""]
        else:
            members = [c for c in cases if c.group == group]
            parts += [f"{level} {group} ({len(members)} cases)", "",
                      *(f"* {c.describe()}, seed {c.seed}" for c in members), ""]
        parts += [field_table(rows, group, labels), ""]
    return "\n".join(parts).rstrip() + "\n"
