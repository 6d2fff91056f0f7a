"""rowbot-compare: the paper's comparison study (Fig. 8) in one command.

Runs every paper baseline (kinematic, dynamic with θ̂0, dynamic with the true θ,
adaptive dynamic, MRAC), pure pursuit and every shipped learned agent on each task, over
several seeds, all through one evaluation harness (:mod:`rowbot_agents.evaluation`): the figure
eight under the slow and the fast dynamics for two laps, the row crop over its whole
default field to the route's end (:data:`STUDY_PLANS`) on ``RowBot/RowCrop-v1``, the
agents trained on -v0 on -v0 from the same seeds (:data:`STUDY_ROW_CROP`, issue 17).
The runs go to as many local processes as this one may use (``--workers``; the tables
are the same byte for byte for any number), and ``--profile`` adds ``profile.md``, the
CPU of each controller on each task. Writes to ``--out`` (default ``results/``):

* ``table.md``, ``table.csv``: one row per task, dynamics and controller, every metric of
  :mod:`rowbot_env.metrics` as mean ± std over the seeds; ``runs.csv``: one row per run;
* ``results.json``: the settings, the rows, the runs and the findings;
* ``fig8_<task>.png`` (paths and tracking error of each controller), ``fig6_<task>.png``
  (θ̂ of the adaptive dynamic controller, true θ dashed), ``fig5_<task>.png`` (MRAC
  gains), ``fig7_<task>.png`` (commands of MRAC and adaptive dynamic) for the figure
  eight; ``field_row_crop.png`` (paths and missed weeds) and ``lateral_row_crop.png``
  (lateral error along each row) for the row crop (:mod:`rowbot_scripts.figures_rowcrop`).

``--plants held_out`` (or ``validation``) runs every controller on a fixed set of
randomised plants instead (:mod:`rowbot_agents.plants`; one table per plant set, no θ̂ table or
findings); on the row crop it runs every controller and agent on a fixed set of fields
and plants on ``RowBot/RowCrop-v1`` (:mod:`rowbot_agents.field_sets`; the agents trained
on -v0 on -v0, with the same field, plant and start; one table per case group), and
``--agent PATH.zip`` (repeatable) adds a user's own SB3 model, loaded
because the user named it. With shipped agents in the run, ``learning_<name>.png`` is
each one's learning curve (:mod:`rowbot_scripts.agent_study`).

It prints the tables and a "Findings" section: each of the paper's findings checked
against the figure eight's table, and the row-crop task's bars (findings 7-9) against
its table. Everything but the wall time is deterministic: the same command gives
the same table.

Usage: ``rowbot-compare``, ``python -m rowbot_scripts.compare`` or ``python scripts/compare.py``
(``--help`` for the options).
"""

from __future__ import annotations

import argparse
import csv
import importlib
import importlib.util
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, replace
from functools import partial
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a file (python scripts/compare.py): the installed module
    import runpy

    runpy.run_module("rowbot_scripts.compare", run_name="__main__", alter_sys=True)
    raise SystemExit(0)

import numpy as np

from rowbot_agents.evaluation import (
    EpisodeRecord,
    PolicySpec,
    aggregate,
    available_tasks,
    check_dynamics,
    resolve_task,
    run_episode,
)
from rowbot_agents.ship import is_row_crop
from rowbot_env import metrics as M
from .outputs import partial_note, publish, replaceable_dir, stale_partials, staged_dir
from .agent_study import PLANT_CHOICES, learning_curves, plant_table, user_agents
from .parallel import RunsFailed, map_runs

# ------------------------------------------------------------------- controllers
MRAC_GAINS = ("k_u", "l_u", "k_omega", "l_omega")


def _baseline(name: str, **gains: Any) -> Callable[[Any], Any]:
    def factory(env: Any) -> Any:
        import rowbot_baselines

        return rowbot_baselines.make(name, env, **gains)

    factory.__name__ = name
    return factory


def _known_model(env: Any) -> Any:
    """The dynamic controller given the true θ of the environment (the reference case)."""
    import rowbot_baselines

    return rowbot_baselines.make("dynamic", env, theta_hat=env.unwrapped.config["theta"])


@dataclass(frozen=True)
class Controller:
    """One entry of the study: a policy factory with a label and recorders."""

    name: str
    label: str
    factory: Callable[[Any], Any]
    recorders: Mapping[str, Callable[[Any], Any]] = field(default_factory=dict)
    description: str = ""
    tasks: tuple[str, ...] | None = None  # the tasks it runs on (None: every task)
    replaced_by: str | None = None  # its -v1 twin, run in its place by default

    def spec(self) -> PolicySpec:
        return PolicySpec(self.name, self.factory, self.recorders)


def _attribute(name: str) -> Callable[[Any], Any]:
    return lambda policy: getattr(policy, name)


REFERENCE = "nmpc"
"""The reference row of every table: the nonlinear MPC on the known model (the plant's
own θ, command box and acceleration limits), the limit the others are measured against
(columns :data:`RATIO_COLUMNS`)."""
MPC_CONTROLLERS: tuple[Controller, ...] = (
    Controller(REFERENCE, "NMPC (true θ)", _baseline("nmpc"),
               description="nonlinear MPC on eq. 1 with the plant's θ (the reference, the "
                           "limit)"),
    Controller("adaptive_nmpc", "adaptive NMPC", _baseline("adaptive_nmpc"),
               {"theta_hat": _attribute("theta_hat")},
               description="the same MPC on the estimator's θ̂, eqs. 25-34"),
)
MPC_NOTE = ("" if importlib.util.find_spec("casadi") is not None else
            "NMPC and adaptive NMPC not run: CasADi is missing (pip install "
            "'rowbot-env[mpc]'), so the tables have no reference row.")
"""Why the NMPC rows are absent, if they are."""
BASELINES: dict[str, Controller] = {c.name: c for c in (
    Controller("kinematic", "kinematic", _baseline("kinematic"),
               description="inverse-kinematics tracking controller, eq. 8"),
    Controller("dynamic", "dynamic (θ̂0)", _baseline("dynamic"),
               description="dynamic controller, eq. 14, with the paper's θ̂0"),
    Controller("dynamic_true_theta", "dynamic (true θ)", _known_model,
               description="dynamic controller given the true θ (known-model reference)"),
    Controller("adaptive_dynamic", "adaptive dynamic", _baseline("adaptive_dynamic"),
               {"theta_hat": _attribute("theta_hat")},
               description="dynamic controller with on-line estimation of θ, eq. 36"),
    Controller("mrac", "MRAC", _baseline("mrac"),
               {g: _attribute(g) for g in MRAC_GAINS},
               description="direct model reference adaptive controller, Table I"),
    Controller("pure_pursuit", "pure pursuit", _baseline("pure_pursuit"),
               description="pure-pursuit path follower on the preview points (a "
                           "practitioner's baseline, not in the paper)"),
    Controller("stanley", "Stanley", _baseline("stanley"),
               description="Stanley's path tracker (Hoffmann et al. 2007)"),
    Controller("lqr", "LQR tracker", _baseline("lqr"),
               description="LQR path tracker linearised about the reference"),
    *(MPC_CONTROLLERS if not MPC_NOTE else ()),  # its rows go first (reference_first)
)}
ROLES = {"kinematic": "kinematic", "dynamic": "dynamic", "dynamic_true": "dynamic_true_theta",
         "adaptive": "adaptive_dynamic", "mrac": "mrac", "pure_pursuit": "pure_pursuit"}
"""Which controllers the findings compare."""


def learned_agents() -> tuple[dict[str, Controller], str]:
    """The shipped learned agents, from ``rowbot_agents.pretrained.available()`` if that exists
    (a mapping name -> policy or factory, or names loaded with
    ``rowbot_agents.pretrained.load(name, env=env)``), and a sentence saying what was found."""
    try:
        pretrained = importlib.import_module("rowbot_agents.pretrained")
    except ModuleNotFoundError as err:
        if err.name not in ("rowbot_agents.pretrained",):
            raise
        return {}, "Learned agents: none shipped (there is no rowbot_agents.pretrained registry yet)."
    available = getattr(pretrained, "available", None)
    if available is None:
        return {}, "Learned agents: none (rowbot_agents.pretrained has no available() function)."
    found = available()
    if isinstance(found, Mapping):
        entries = dict(found)
    else:
        entries = {n: (lambda env, n=n: pretrained.load(n, env=env)) for n in found}
    tasks = {name: _agent_tasks(pretrained, name) for name in entries}
    agents = {name: Controller(name, name, policy, description="learned agent",
                               tasks=tasks[name], replaced_by=_twin(name, tasks))
              for name, policy in entries.items()}
    if not agents:
        return {}, "Learned agents: none shipped (rowbot_agents.pretrained.available() is empty)."
    return agents, f"Learned agents: {', '.join(agents)} (from rowbot_agents.pretrained.available())."


def _twin(name: str, tasks: Mapping[str, tuple[str, ...] | None]) -> str | None:
    """The -v1 twin of the shipped agent ``name``: ``<name>_v1`` if that is shipped and
    (when both cards say) trained on the -v1 id of ``name``'s task. The default study runs
    the twin in its place (docs/learned_agents.md, "The -v0 ids and their agents")."""
    twin = f"{name}_v1"
    if twin not in tasks:
        return None
    mine, its = tasks[name], tasks[twin]
    if mine is not None and its is not None and its != tuple(f"{t}_v1" for t in mine):
        return None
    return twin


def _agent_tasks(pretrained: Any, name: str) -> tuple[str, ...] | None:
    """The task a shipped agent was trained on (its card's ``env_id``): an agent sees
    only the observation of that task."""
    card = getattr(pretrained, "card", None)
    if card is None:
        return None
    return (resolve_task(card(name)["pipeline"]["env_id"])[0],)


def _tasks_of_size(obs_dim: int) -> tuple[str, ...]:
    """The tasks whose (default) observation has ``obs_dim`` entries."""
    import gymnasium as gym

    return tuple(name for name, env_id in available_tasks().items()
                 if gym.make(env_id).observation_space.shape == (obs_dim,))


def runs_on(controller: Controller, task: str) -> bool:
    """Whether ``controller`` is run on ``task``."""
    return controller.tasks is None or task in controller.tasks


# ---------------------------------------------------------------------- settings
DEFAULT_SEEDS = tuple(range(10))
QUICK_SEEDS = (0, 1)
QUICK_DURATION_S = 10.0
DEFAULT_DYNAMICS = ("slow", "fast")
MARKER = ".rowbot-compare"
"""The file written into every results folder of the command: ``--out`` replaces only an
absent or empty folder or one holding it (:func:`rowbot_scripts.outputs.replaceable_dir`)."""
DURATION_RANGE_S = (1.0, 3600.0)
"""The accepted ``--duration`` [s]: at least 20 control periods of 0.05 s (the settled
metrics need a run), at most one simulated hour per run."""
MAX_DELAY_PERIODS = 40
"""The longest ``--delay``: 40 control periods, 2 s at the 0.05 s period."""


@dataclass(frozen=True)
class TaskPlan:
    """How the study runs one task unless the command line says otherwise: dynamics
    presets, seeds, run length (``duration`` [s]; ``None``: the task's own episode, two
    laps of the figure eight or the row-crop field to the route's end) and environment
    keywords."""

    dynamics: tuple[str, ...] = DEFAULT_DYNAMICS
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    duration: float | None = None
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)


ROWCROP_SEEDS = DEFAULT_SEEDS
"""Seeds of the row-crop task in the default study: the figure eight's ten. One run
drives the whole default field (4 rows of 10 m, a 111.3 s route, 2226 steps); the
baselines' one-env path on plain floats (``rowbot_baselines.base.BaselineController.act_one``)
took the adaptive dynamic controller's share of it from about half to about a tenth
(``rowbot-bench``, "one default-field run"), which let the study go from 2 seeds to 10
(README, "The comparison study", gives its time). The field stays the default one,
since the bars are about it."""
QUICK_FIELD = {"n_rows": 2, "length": 2.0}
"""The row-crop field of ``--quick``: 2 rows of 2 m (a 22.8 s route), driven to its end."""
STUDY_PLANS: dict[str, TaskPlan] = {
    # the task's own dynamics (the paper's robot with its motor controller, "slow")
    "row_crop": TaskPlan(dynamics=("slow",), seeds=ROWCROP_SEEDS),
}
QUICK_PLANS: dict[str, TaskPlan] = {
    "figure_eight": TaskPlan(seeds=QUICK_SEEDS, duration=QUICK_DURATION_S),
    "row_crop": TaskPlan(dynamics=("slow",), seeds=QUICK_SEEDS[:1],
                         env_kwargs={"field": QUICK_FIELD}),
}


def build_parser(controllers: Sequence[str], tasks: Sequence[str]) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="rowbot-compare",
        description=(
            "The paper's comparison study: run every controller on each task under the "
            "slow and fast dynamics over several seeds through one evaluation harness; "
            "write a Markdown/CSV/JSON table (mean ± std over seeds) and figures like the "
            "paper's Figs. 5-8 to --out, and check the paper's findings against the table."),
        epilog=("Controllers: " + ", ".join(controllers) + ". Tasks: " + ", ".join(tasks)
                + ". Dynamics presets: slow, fast, paper (no acceleration limit). "
                "Example: rowbot-compare --quick --out /tmp/cmp"),
    )
    parser.add_argument("--out", default="results", metavar="DIR",
                        help="folder for the table, JSON and figures (default: results/)")
    parser.add_argument("--quick", action="store_true",
                        help=f"small setting for smoke tests: figure eight seeds "
                             f"{list(QUICK_SEEDS)}, {QUICK_DURATION_S:g} s per run; row crop "
                             f"seed {QUICK_SEEDS[0]} on a {QUICK_FIELD['n_rows']}-row field of "
                             f"{QUICK_FIELD['length']:g} m, the baselines only (explicit "
                             f"--seeds/--duration/--dynamics/--controllers still win)")
    parser.add_argument("--tasks", nargs="+", metavar="TASK",
                        help="tasks to run (default: every registered task)")
    parser.add_argument("--controllers", nargs="+", metavar="NAME",
                        help="controllers to run (default: all baselines and learned agents; "
                             "--quick: the baselines and the --agent files). A file given "
                             "with --agent PATH/NAME.zip is the controller user:NAME")
    parser.add_argument("--dynamics", nargs="+", metavar="PRESET",
                        help=f"dynamics presets for every task (default: "
                             f"{' '.join(DEFAULT_DYNAMICS)}; row crop: "
                             f"{' '.join(STUDY_PLANS['row_crop'].dynamics)})")
    parser.add_argument("--seeds", nargs="+", type=int, metavar="SEED",
                        help=f"seeds of the starts for every task (default: "
                             f"{' '.join(map(str, DEFAULT_SEEDS))}; row crop: "
                             f"{' '.join(map(str, ROWCROP_SEEDS))})")
    parser.add_argument("--duration", type=float, metavar="SECONDS",
                        help="length of each run [s] (default: the task's episode, two laps "
                             "of the figure eight = 41.9 s, the row-crop field to the "
                             "route's end; a row-crop run cut short is not 'finished')")
    parser.add_argument("--tolerance", type=float, default=M.DEFAULT_TOLERANCE_M,
                        metavar="METRES",
                        help="half-width of the tolerance band (default: 0.025 m, the nozzle "
                             "margin of the row-crop task)")
    parser.add_argument("--disturbance", nargs=5, type=float, metavar=("DX", "DY", "0", "DU", "DW"),
                        help="constant disturbance δ of eq. 3 for every run: δx, δy [m/s], 0, "
                             "δu [m/s²], δω [rad/s²] (default: none, as the paper's simulation)")
    parser.add_argument("--delay", type=int, default=0, metavar="PERIODS",
                        help="actuator delay in control periods (rowbot_agents.wrappers.ActionDelay; "
                             "default 0)")
    parser.add_argument("--agent", action="append", default=[], metavar="PATH.zip",
                        help="add your own SB3 model to the study (repeatable), as the "
                             "controller user:NAME for PATH/NAME.zip, on every task whose "
                             "observation has its size; it runs with --quick too, and a "
                             "--controllers list must name it. Loading it unpickles it, "
                             "which can run code: name only files you trust")
    parser.add_argument("--plants", default="nominal", choices=PLANT_CHOICES,
                        help="nominal (the task's robot, over --seeds; default) or a fixed "
                             "set of randomised plants (held_out: 60, the test set); on the "
                             "row crop a fixed set of fields and plants "
                             "(rowbot_agents.field_sets), on RowBot/RowCrop-v1")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--workers", type=int, default=None, metavar="N",
                        help=f"run the study's runs in N local processes (default: the "
                             f"CPUs this process may use, {usable_cpus()} here; 1: "
                             f"in this process alone); with --ray and no address, the "
                             f"CPUs of the local Ray (default: all). The tables are the "
                             f"same byte for byte for any N")
    parser.add_argument("--profile", action="store_true",
                        help="also write profile.md: the CPU seconds of each controller on "
                             "each task (the runs' own process time, summed over their "
                             "seeds and dynamics; the first run of a process includes the "
                             "Numba compilation), printed after the table. Timings are not "
                             "deterministic, so they are in no other file")
    parser.add_argument("--ray", nargs="?", const="", default=None, metavar="ADDRESS",
                        help="run the study's runs as Ray tasks: on the cluster at ADDRESS "
                             "('auto', ray://HOST:10001), or on a local Ray when no address "
                             "is given (pip install 'rowbot-env[distributed]')")
    return parser


def _pick(parser: argparse.ArgumentParser, kind: str, asked: Sequence[str] | None,
          valid: Sequence[str], default: Sequence[str] | None = None) -> list[str]:
    if not asked:
        return list(valid if default is None else default)
    unknown = [a for a in asked if a not in valid]
    if unknown:
        parser.error(f"unknown {kind} {', '.join(map(repr, unknown))}; valid {kind}: "
                     f"{', '.join(valid)}")
    return list(dict.fromkeys(asked))


@dataclass(frozen=True)
class StudySettings:
    """The study's settings. ``dynamics``, ``seeds``, ``duration`` are the command line's
    (``None``/empty: each task's plan decides); ``plans`` the resolved per-task ones."""

    tasks: list[str]
    controllers: list[str]
    dynamics: list[str]
    seeds: list[int]
    duration: float | None
    tolerance: float
    out: str
    figures: bool
    quick: bool
    disturbance: tuple[float, ...] | None = None
    delay: int = 0
    plans: dict[str, TaskPlan] = field(default_factory=dict)

    def env_kwargs(self, task: str | None = None) -> dict[str, Any]:
        plan = self.plans.get(task) if task is not None else None
        kwargs = dict(plan.env_kwargs) if plan is not None else {}
        if self.disturbance is None:  # the row crop adds its realities on top of it
            return kwargs
        return {**kwargs, "disturbance": self.disturbance}

    def plan(self, task: str) -> TaskPlan:
        return self.plans.get(task, TaskPlan(tuple(self.dynamics or DEFAULT_DYNAMICS),
                                             tuple(self.seeds or DEFAULT_SEEDS),
                                             self.duration))

    def wrappers(self) -> list[Callable[[Any], Any]]:
        from rowbot_agents.wrappers import ActionDelay

        return [lambda env: ActionDelay(env, self.delay)] if self.delay else []


def parse_settings(argv: Sequence[str] | None, controllers: Mapping[str, Controller]
                   ) -> tuple[StudySettings, argparse.Namespace]:
    tasks = list(available_tasks())
    parser = build_parser(list(controllers), tasks)
    args = parser.parse_args(argv)
    task_names = []
    for t in args.tasks or tasks:
        try:
            task_names.append(resolve_task(t)[0])
        except ValueError as err:
            parser.error(str(err))
    dynamics = args.dynamics or []
    for d in dynamics:
        try:
            check_dynamics(d)
        except ValueError as err:
            parser.error(str(err))
    duration = args.duration
    low, high = DURATION_RANGE_S
    if duration is not None and not (math.isfinite(duration) and low <= duration <= high):
        parser.error(f"--duration must be a number of seconds from {low:g} to {high:g}, "
                     f"got {duration!r}")
    if not (math.isfinite(args.tolerance) and args.tolerance >= 0):
        parser.error(f"--tolerance must be a distance >= 0 in metres, got {args.tolerance!r}")
    seeds = args.seeds or []
    for seed in seeds:
        if seed < 0:
            parser.error(f"--seeds must be integers >= 0, got {seed}")
    if args.plants != "nominal" and (args.seeds or args.dynamics):
        given = " and ".join(f"--{k}" for k in ("seeds", "dynamics") if getattr(args, k))
        parser.error(f"{given} choose the nominal runs; --plants {args.plants} fixes its own "
                     f"plants, dynamics and starts (rowbot_agents.plants.plant_set, "
                     f"rowbot_agents.field_sets.field_set): drop {given} or --plants")
    if not 0 <= args.delay <= MAX_DELAY_PERIODS:
        parser.error(f"--delay must be an integer from 0 to {MAX_DELAY_PERIODS} control "
                     f"periods (0 to 2 s at the 0.05 s period), got {args.delay!r}")
    if args.workers is not None and args.workers < 1:
        parser.error(f"--workers must be an integer >= 1, got {args.workers}")
    if args.workers is not None and args.ray:
        parser.error(f"--workers applies to local processes or a local Ray; the Ray cluster at "
                     f"--ray {args.ray} has its own CPUs: drop --workers")
    if args.ray is not None:
        import importlib.util

        if importlib.util.find_spec("ray") is None:
            parser.error("--ray needs Ray, which is not installed: pip install "
                         "'rowbot-env[distributed]'")
    try:  # before the run: never replace a file or a user's folder (issue 19)
        replaceable_dir(args.out, MARKER, "--out", "rowbot-compare")
    except ValueError as err:
        parser.error(str(err))
    disturbance = None
    if args.disturbance is not None:
        if not all(map(math.isfinite, args.disturbance)) or args.disturbance[2] != 0.0:
            parser.error(f"--disturbance must be 5 finite numbers DX DY 0 DU DW (the third, "
                         f"δ on ψ̇, is 0 in eq. 3), got {args.disturbance!r}")
        disturbance = tuple(args.disturbance)
    task_names = list(dict.fromkeys(task_names))
    plans = {}
    for task in task_names:
        base = (QUICK_PLANS if args.quick else STUDY_PLANS).get(task, TaskPlan(
            seeds=QUICK_SEEDS if args.quick else DEFAULT_SEEDS))
        plans[task] = TaskPlan(
            dynamics=tuple(dict.fromkeys(dynamics)) or base.dynamics,
            seeds=tuple(dict.fromkeys(seeds)) or base.seeds,
            duration=duration if duration is not None else base.duration,
            env_kwargs=dict(base.env_kwargs))
    settings = StudySettings(
        tasks=task_names,
        # --quick is a smoke run of the baselines: the learned agents (torch, more runs)
        # only when named with --controllers
        # and on the nominal robot an agent with a -v1 twin (Controller.replaced_by) only
        # when named (a plant set, the agents' test set, runs every shipped agent)
        controllers=_pick(parser, "controllers", args.controllers, list(controllers),
                          [n for n in controllers if not (args.quick and n not in BASELINES
                                                          and not n.startswith("user:"))
                           and not (args.plants == "nominal" and controllers[n].replaced_by)]),
        dynamics=list(dict.fromkeys(dynamics)),
        seeds=list(dict.fromkeys(seeds)),
        duration=duration,
        tolerance=float(args.tolerance),
        out=args.out,
        figures=not args.no_figures,
        quick=bool(args.quick),
        disturbance=disturbance,
        delay=int(args.delay),
        plans=plans,
    )
    return settings, args


# -------------------------------------------------------------------------- runs
@dataclass(frozen=True)
class Run:
    """One run of the study, in the order of the tables: task, dynamics, policy, seed for
    the nominal plant (:func:`rowbot_agents.evaluation.evaluate`'s order), task, policy,
    plant for a plant set (:func:`rowbot_agents.plants.evaluate_plants`'). Picklable: a
    worker process or a Ray task rebuilds the policy from its name."""

    task: str
    policy: str
    seed: int
    dynamics: str | None = None
    duration: float | None = None
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    plant: int | None = None  # its index in the plant set; None: the nominal plant
    table: str | None = None  # the task of its table, if not ``task`` (STUDY_ROW_CROP)

    def describe(self) -> str:
        where = f"plant {self.plant}" if self.plant is not None else f"{self.dynamics} dynamics"
        return f"{self.task}/{self.policy} seed {self.seed} ({where})"


@dataclass(frozen=True)
class RunContext:
    """What every run of a study shares: the ``--agent`` files (a worker loads them
    itself), the tolerance band and the actuator delay of the nominal runs."""

    agents: tuple[str, ...] = ()
    tolerance: float = M.DEFAULT_TOLERANCE_M
    delay: int = 0


def study_runs(settings: StudySettings, plants: str,
               task_policies: Callable[[str], Mapping[str, Any]]) -> list[Run]:
    """Every run of the study of ``settings`` (``plants``: ``nominal`` or a plant set)."""
    runs = []
    if plants == "nominal":
        for task in settings.tasks:
            plan = settings.plan(task)
            ran_on = study_task_ids(task, task_policies)
            for dynamics in plan.dynamics:
                for name, on in ran_on.items():
                    runs += [Run(on, name, int(seed), check_dynamics(dynamics), plan.duration,
                                 settings.env_kwargs(task), table=task)
                             for seed in plan.seeds]
    else:
        from rowbot_agents.plants import plant_set

        chosen = plant_set(plants)
        if any(is_row_crop(task) for task in settings.tasks):  # the row crop: its field set
            runs += field_set_runs(plants, task_policies, settings.duration)
        for task in settings.tasks:
            if is_row_crop(task):
                continue
            for name, on in study_task_ids(task, task_policies).items():
                runs += [Run(on, name, case.seed, None, settings.duration, case.env_kwargs(), k,
                             table=task) for k, case in enumerate(chosen)]
    return runs


STUDY_ROW_CROP = ("row_crop", "row_crop_v1")
"""The study's row crop (issue 17): its table ``row_crop`` holds every controller on
``RowBot/RowCrop-v1`` (the body-frame observation) but the agents that see only -v0's,
which run on ``RowBot/RowCrop-v0`` from the same seeds: the same field, plant and start,
since the two ids differ only in the observation (column "ran on")."""
STUDY_FIGURE_EIGHT = ("figure_eight", "figure_eight_v1")
"""The study's figure eight: its table ``figure_eight`` holds every controller on
``RowBot/FigureEight-v0``, as the paper's tables were made, but the agents that see only
-v1's observation (the -v1 twins, issue 17), which run on ``RowBot/FigureEight-v1`` from
the same seeds and plants: the same plant and start (column "ran on")."""


def study_task_ids(task: str, task_policies: Callable[[str], Mapping[str, Any]]
                   ) -> dict[str, str]:
    """Policy name -> the task it runs on for the study's task ``task``: ``task`` itself,
    but for the study's row crop (:data:`STUDY_ROW_CROP`) ``row_crop_v1`` for every
    policy that can see its observation and ``row_crop`` for an agent of -v0 only, and for
    the study's figure eight (:data:`STUDY_FIGURE_EIGHT`) ``figure_eight_v1`` for an agent
    of -v1 only."""
    if task == STUDY_ROW_CROP[0]:
        on_v1 = task_policies(STUDY_ROW_CROP[1])
        names = dict.fromkeys([*task_policies(task), *on_v1])
        return {name: STUDY_ROW_CROP[1] if name in on_v1 else task for name in names}
    if task == STUDY_FIGURE_EIGHT[0]:
        on_v0 = task_policies(task)
        names = dict.fromkeys([*on_v0, *task_policies(STUDY_FIGURE_EIGHT[1])])
        return {name: task if name in on_v0 else STUDY_FIGURE_EIGHT[1] for name in names}
    return {name: task for name in task_policies(task)}


def as_study_task(run: Run, record: EpisodeRecord) -> EpisodeRecord:
    """``record`` of ``run`` filed under the task of its table (``run.table``: the study's
    row crop on -v1 under ``row_crop``); its ``env_id`` keeps what it ran on."""
    if run.table is None or run.table == record.task:
        return record
    return replace(record, task=run.table)


def field_set_runs(plants: str, task_policies: Callable[[str], Mapping[str, Any]],
                   duration: float | None) -> list[Run]:
    """The row crop's runs on the fixed field set ``plants``
    (:func:`rowbot_agents.field_sets.field_set`): every policy of ``row_crop`` or
    ``row_crop_v1`` on every case, on ``RowBot/RowCrop-v1`` but for an agent that sees only
    -v0's observation (on -v0, the same field, plant and start)."""
    from rowbot_agents.field_sets import field_set

    cases = field_set(plants)
    on_v1 = task_policies("row_crop_v1")
    names = dict.fromkeys([*task_policies("row_crop"), *on_v1])
    return [Run("row_crop_v1" if name in on_v1 else "row_crop", name, case.seed, None,
                duration, case.env_kwargs(), k)
            for name in names for k, case in enumerate(cases)]


def field_set_report(records: Sequence[EpisodeRecord], plants: str,
                     labels: Mapping[str, str], duration: float | None) -> list[str]:
    """The report's section of the row crop on the field set ``plants``: one table per
    case group (:func:`rowbot_agents.field_sets.field_tables`)."""
    from rowbot_agents.field_sets import field_set, field_summary, field_tables

    cases = field_set(plants)
    return ["", f"## row_crop: field set {plants!r}", "",
            f"{len(cases)} fields and plants of rowbot_agents.field_sets.field_set({plants!r}), "
            "each with its own start; every controller on RowBot/RowCrop-v1 but the agents "
            "trained on -v0, which run on -v0 with the same field, plant and start (column "
            "'ran on'); run length "
            + (f"{duration:g} s." if duration else "the whole field, to the route's end."),
            "", field_tables(field_summary(records, cases, index_key="plant"), cases,
                             labels).rstrip()]


_CONTROLLERS: dict[tuple[str, ...], dict[str, Controller]] = {}
"""The controllers of a process, by ``--agent`` files (built once per worker)."""


def study_controllers(agent_files: Sequence[str]) -> dict[str, Controller]:
    """The paper's baselines, the shipped agents and the ``--agent`` files, by name."""
    key = tuple(agent_files)
    if key not in _CONTROLLERS:
        users = {n: Controller(n, n, f) for n, f in user_agents(list(key)).items()}
        _CONTROLLERS[key] = {**BASELINES, **learned_agents()[0], **users}
    return _CONTROLLERS[key]


def run_study_run(context: RunContext, run: Run) -> EpisodeRecord:
    """The record of ``run`` (in this process, a worker process or a Ray task)."""
    spec = study_controllers(context.agents)[run.policy].spec()
    wrappers = []
    if context.delay and run.plant is None:  # as StudySettings.wrappers
        from rowbot_agents.wrappers import ActionDelay

        wrappers = [lambda env: ActionDelay(env, context.delay)]
    record = run_episode(spec.policy, run.task, seed=run.seed, dynamics=run.dynamics,
                         duration=run.duration, env_kwargs=run.env_kwargs,
                         recorders=spec.recorders, name=spec.name, tolerance=context.tolerance,
                         wrappers=wrappers)
    if run.plant is not None:
        record.config["plant"] = run.plant
    return record


def timed_study_run(context: RunContext, run: Run) -> tuple[EpisodeRecord, float, float]:
    """:func:`run_study_run` with the CPU seconds (``time.process_time`` of the process
    that ran it) and the wall seconds it took, for ``--profile``."""
    cpu, wall = time.process_time(), time.perf_counter()
    record = run_study_run(context, run)
    return record, time.process_time() - cpu, time.perf_counter() - wall


def profile_table(runs: Sequence[Run], cpu: Sequence[float], wall: Sequence[float],
                  labels: Mapping[str, str]) -> str:
    """The ``--profile`` breakdown: one row per task and controller (in the order of the
    runs) with its runs, their CPU seconds in total, per run (mean and the largest) and
    its share of the study's CPU and the runs' wall seconds (more than the CPU on a
    loaded machine), then the total."""
    groups: dict[tuple[str, str], list[int]] = {}
    for i, run in enumerate(runs):
        groups.setdefault((run.task, run.policy), []).append(i)
    total = float(sum(cpu))
    lines = ["| task | controller | runs | CPU [s] | CPU per run [s] | largest [s] | "
             "share [%] | wall [s] |", "|---|---|---|---|---|---|---|---|"]
    for (task, policy), idx in sorted(groups.items(), key=lambda g: -sum(cpu[i] for i in g[1])):
        seconds = [cpu[i] for i in idx]
        lines.append(f"| {task} | {labels.get(policy, policy)} | {len(idx)} | "
                     f"{sum(seconds):.1f} | {sum(seconds) / len(idx):.2f} | "
                     f"{max(seconds):.2f} | {100 * sum(seconds) / total if total else 0:.1f} | "
                     f"{sum(wall[i] for i in idx):.1f} |")
    lines.append(f"| all | | {len(runs)} | {total:.1f} | "
                 f"{total / max(len(runs), 1):.2f} | {max(cpu, default=0.0):.2f} | 100 | "
                 f"{sum(wall):.1f} |")
    return "\n".join(lines)


# ------------------------------------------------------------------------ tables
def add_theta_metrics(record: EpisodeRecord) -> None:
    """For a run that recorded ``theta_hat``: the relative parameter error
    ||θ̂ - θ|| / ||θ|| at the first and the last step (``theta_err_start``/``_final``) and
    each parameter's final relative error |θ̂_i - θ_i| / |θ_i| (``theta{i}_err``)."""
    if "theta_hat" not in record.internals:
        return
    theta = np.asarray(record.theta)
    # on the row-crop task θ changes as the tank empties: the final error is against the
    # true θ at the end
    end = np.asarray(record.task_data.get("theta_end", theta), dtype=np.float64)
    hat = np.asarray(record.internals["theta_hat"], dtype=np.float64).reshape(-1, theta.size)
    record.metrics["theta_err_start"] = float(np.linalg.norm(hat[0] - theta)
                                              / np.linalg.norm(theta))
    record.metrics["theta_err_final"] = float(np.linalg.norm(hat[-1] - end)
                                              / np.linalg.norm(end))
    for i, (h, t) in enumerate(zip(hat[-1], end), start=1):
        record.metrics[f"theta{i}_err"] = float(abs(h - t) / abs(t)) if t else float(abs(h))


# (metric, header, scale, digits) of the Markdown table; the CSV has every metric in SI.
TABLE_COLUMNS = (
    ("rms_error", "RMS [cm]", 100.0, 2),
    ("max_error", "max [cm]", 100.0, 1),
    ("settled_rms", "settled RMS [cm]", 100.0, 2),
    ("settled_rms_median", "settled median [cm]", 100.0, 2),
    ("within_tol", "in band [%]", 100.0, 0),
    ("iae", "IAE [m s]", 1.0, 3),
    ("itae", "ITAE [m s²]", 1.0, 2),
    ("effort", "effort", 1.0, 2),
    ("smoothness", "TV", 1.0, 2),
    ("theta_err_final", "θ̂ err", 1.0, 3),
)
ROWCROP_COLUMNS = (
    ("weeds_treated", "treated [%]", 100.0, 1),
    ("weeds_missed", "missed", 1.0, 1),
    ("weeds_unreached", "of which not reached", 1.0, 1),
    ("lateral_rms", "lateral RMS [cm]", 100.0, 2),
    ("lateral_p95", "lateral p95 [cm]", 100.0, 2),
    ("row_entry_error", "row entry [cm]", 100.0, 2),
    ("hit_rate", "hit rate [%]", 100.0, 1),
    ("herbicide_used", "herbicide [m²]", 1.0, 3),
    ("herbicide_saving", "saving [%]", 100.0, 1),
    ("crop_damage", "crop damage", 1.0, 1),
    ("completion_time", "completion [s]", 1.0, 1),
    ("rms_error", "tracking RMS [cm]", 100.0, 2),
    ("effort", "effort", 1.0, 1),
    ("theta_err_final", "θ̂ err", 1.0, 3),
)
"""The row-crop table (:data:`rowbot_env.metrics.ROWCROP_METRIC_INFO`; the herbicide
is the drop-on-demand spraying's, docs/herbicide.md); ``finished`` follows as a count. The tracking RMS is the distance to h_d(t), as the figure eight's."""
TASK_COLUMNS = {"row_crop": ROWCROP_COLUMNS}


RATIO_COLUMNS = (("settled_rms", "settled ÷ NMPC"), ("rms_error", "RMS ÷ NMPC"))
"""Each policy's mean settled error and whole-run RMS over the reference's
(:data:`REFERENCE`) on the same task and dynamics (row key ``<metric>_vs_reference``)."""


def add_reference_ratios(rows: Sequence[dict[str, Any]], reference: str = REFERENCE) -> None:
    """Add ``<metric>_vs_reference`` for :data:`RATIO_COLUMNS` to every row whose task and
    dynamics have a row of ``reference`` (NaN where the reference's value is 0)."""
    refs = {(r["task"], r["dynamics"]): r for r in rows if r["policy"] == reference}
    for r in rows:
        ref = refs.get((r["task"], r["dynamics"]))
        for metric, _ in RATIO_COLUMNS if ref is not None else ():
            den = ref.get(metric, math.nan)
            r[f"{metric}_vs_reference"] = (r.get(metric, math.nan) / den if den
                                           else math.nan)


def reference_first(rows: Sequence[Mapping[str, Any]], reference: str = REFERENCE
                    ) -> list[Mapping[str, Any]]:
    """``rows`` with the reference's row first within its task and dynamics (the groups
    and the other rows keep their order)."""
    order = {key: i for i, key in enumerate(dict.fromkeys((r["task"], r["dynamics"])
                                                           for r in rows))}
    return sorted(rows, key=lambda r: (order[(r["task"], r["dynamics"])],
                                       r["policy"] != reference))


def _ratio(value: Any) -> str:
    """A ratio with 3 significant digits, never in exponent notation."""
    if not isinstance(value, float) or not math.isfinite(value):
        return "–"
    return f"{value:.3g}" if abs(value) < 1000 else f"{value:.0f}"


def _pm(row: Mapping[str, Any], metric: str, scale: float, digits: int) -> str:
    if metric not in row or not math.isfinite(row[metric]):
        return "–"
    if f"{metric}_std" not in row:  # a median
        return f"{row[metric] * scale:.{digits}f}"
    return f"{row[metric] * scale:.{digits}f} ± {row[f'{metric}_std'] * scale:.{digits}f}"


def markdown_table(rows: Sequence[Mapping[str, Any]], labels: Mapping[str, str],
                   columns: Sequence[tuple[str, str, float, int]] = TABLE_COLUMNS) -> str:
    finished = any("finished" in r for r in rows)
    ratios = [(m, h) for m, h in RATIO_COLUMNS if any(f"{m}_vs_reference" in r for r in rows)]
    ran_on = len({r.get("ran_on") for r in rows}) > 1  # the study's row crop: -v0 and -v1
    header = (["task", "dynamics", "controller"] + (["ran on"] if ran_on else [])
              + [h for _, h, _, _ in columns]
              + [h for _, h in ratios] + (["finished"] if finished else []) + ["failed"])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for r in reference_first(rows):
        cells = [r["task"], str(r["dynamics"]), labels.get(r["policy"], r["policy"])]
        cells += [str(r.get("ran_on", "")).split("/")[-1]] if ran_on else []
        cells += [_pm(r, m, s, d) for m, _, s, d in columns]
        cells += [_ratio(r.get(f"{m}_vs_reference")) for m, _ in ratios]
        if finished:
            cells.append(f"{round(r.get('finished', 0.0) * r['n'])}/{r['n']}")
        cells.append(f"{round(r['failed'] * r['n'])}/{r['n']}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def theta_table(records: Sequence[EpisodeRecord], labels: Mapping[str, str]) -> str:
    """Final θ̂ (mean ± std over seeds) of every controller that recorded it."""
    groups: dict[tuple, list[EpisodeRecord]] = {}
    for r in records:
        if "theta_hat" in r.internals:
            groups.setdefault(r.key, []).append(r)
    if not groups:
        return ""
    lines = ["| task | dynamics | controller | " + " | ".join(f"θ̂{i}" for i in range(1, 7))
             + " |", "|" + "---|" * 9]
    for (task, dyn, policy), group in groups.items():
        final = np.array([np.reshape(r.internals["theta_hat"][-1], -1) for r in group])
        cells = [f"{m:.3f} ± {s:.3f}" for m, s in zip(final.mean(0), final.std(0))]
        lines.append(f"| {task} | {dyn} | {labels.get(policy, policy)} | " + " | ".join(cells)
                     + " |")
    theta = group[0].theta
    ends = [r.task_data["theta_end"] for g in groups.values() for r in g
            if "theta_end" in r.task_data]
    lines.append(f"| | | **true θ{' at the start' if ends else ''}** | "
                 + " | ".join(f"{v:.3f}" for v in theta) + " |")
    if ends:  # the row crop: the tank has emptied
        lines.append("| | | **true θ at the end** | "
                     + " | ".join(f"{v:.3f}" for v in np.mean(ends, axis=0)) + " |")
    return "\n".join(lines)


def write_csv(path: Path, rows: Sequence[Mapping[str, Any]]) -> None:
    columns = list(dict.fromkeys(k for r in rows for k in r))
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns)
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (" ".join(map(str, v)) if isinstance(v, list) else v)
                             for k, v in r.items()})


def run_rows(records: Sequence[EpisodeRecord]) -> list[dict[str, Any]]:
    return [{"task": r.task, "dynamics": r.dynamics, "policy": r.policy, "seed": r.seed,
             "ran_on": r.env_id, "steps": r.steps, "duration_s": r.steps * r.dt, "terminated": r.terminated,
             **r.metrics} for r in records]


# ----------------------------------------------------------------------- figures
def write_figures(records: Sequence[EpisodeRecord], settings: StudySettings,
                  labels: Mapping[str, str], out: Path) -> list[Path]:
    from . import figures  # matplotlib is imported here only

    written: list[Path] = []
    for task in settings.tasks:
        recs = [r for r in records if r.task == task]
        dynamics = settings.plan(task).dynamics
        if task == "row_crop":
            from . import figures_rowcrop

            written += figures_rowcrop.write(recs, labels, out, task)
            continue
        made = [
            figures.fig8_comparison(recs, labels, out / f"fig8_{task}.png", PAPER_PANELS,
                                    tolerance_cm=100 * settings.tolerance),
            figures.fig6_theta_hat(recs, ROLES["adaptive"], out / f"fig6_{task}.png",
                                   labels.get(ROLES["adaptive"])),
            figures.fig5_mrac_gains(recs, ROLES["mrac"], out / f"fig5_{task}.png",
                                    labels.get(ROLES["mrac"]), mrac_ideal_gains(recs),
                                    mrac_ideal_label(recs)),
            figures.fig7_commands(recs, [ROLES["mrac"], ROLES["adaptive"]], labels,
                                  out / f"fig7_{task}.png",
                                  dynamics="slow" if "slow" in dynamics else dynamics[0],
                                  notes=FIG7_NOTES),
        ]
        written += [p for p in made if p is not None]
    return written


PAPER_PANELS = {ROLES["kinematic"]: ("a", "e"), ROLES["dynamic"]: ("b", "f"),
                ROLES["adaptive"]: ("c", "g"), ROLES["mrac"]: ("d", "h")}
"""Our reading of the paper's Fig. 8: paths (a-d) and errors (e-h) of the kinematic,
dynamic, adaptive dynamic and MRAC controllers on the slow system (its text: 'Fig. 8 (a)
and (e)' for the kinematic controller); (i), (j) are the faster system."""
FIG7_NOTES = ("Start: ω_ref alternates for about 1 s because θ̂0 has θ̂2 = 1 against θ2 = 0.4 "
              "(the sampled yaw loop of eq. 14 is 2.5 times too stiff; the dynamic controller "
              "with θ̂0 does the same, with the true θ it does not);\nu_ref swings to about "
              "-0.9 m/s at 2.5 s because the start is saturated (the robot gains speed at "
              "0.3 m/s² only; with no cap the swing is absent, with the true θ it is there too).")
"""What causes the adaptive dynamic controller's start transient in Fig. 7
(``tests/test_baselines.py`` checks both causes)."""


def mrac_ideal_gains(records: Sequence[EpisodeRecord]) -> dict[str, float] | None:
    """Eq. 42's gains for the MRAC's default reference models and the true θ of the
    records, eq. 1 linearised at the mean forward speed of the MRAC's slow run (or of its
    first run), for Fig. 5."""
    import inspect

    from rowbot_baselines.mrac import MRACController, ideal_gains

    runs = [r for r in records if r.policy == ROLES["mrac"]]
    if not runs:
        return None
    run = next((r for r in runs if r.dynamics == "slow"), runs[0])
    defaults = inspect.signature(MRACController.__init__).parameters
    models = [defaults[k].default for k in ("a_m", "b_m", "c_m", "d_m")]
    values = ideal_gains(run.theta, *models, u0=float(np.mean(run.state[:, 3])))
    return dict(zip(MRAC_GAINS, map(float, values)))


def mrac_ideal_label(records: Sequence[EpisodeRecord]) -> str:
    """What :func:`mrac_ideal_gains` evaluates eq. 42 at, for Fig. 5's legend."""
    runs = [r for r in records if r.policy == ROLES["mrac"]]
    if not runs:
        return "eq. 42"
    run = next((r for r in runs if r.dynamics == "slow"), runs[0])
    return (f"eq. 42: true θ, default reference models, linearised at "
            f"u0 = {float(np.mean(run.state[:, 3])):.3f} m/s ({run.dynamics} run's mean)")


def run_length(records: Sequence[EpisodeRecord], plan: TaskPlan) -> str:
    """The run length of a task's runs, in words, for the report."""
    if plan.duration is not None:
        return f"{plan.duration:g} s"
    ends = sorted({round(r.task_data["route_end_s"], 1) for r in records
                   if "route_end_s" in r.task_data})
    if ends:
        return (f"the whole field, to the route's end ({', '.join(f'{e:g}' for e in ends)} s; "
                f"the run terminates there)")
    return "two laps (41.9 s)"


def _json_safe(value: Any) -> Any:
    """``value`` with every non-finite float (a run that did not finish has no completion
    time) as ``None``, so that results.json is strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    return value


def usable_cpus() -> int:
    """The CPUs this process may run on (``os.sched_getaffinity``, else ``os.cpu_count()``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def default_workers() -> int:
    """The local worker processes of a study unless ``--workers`` says otherwise:
    :func:`usable_cpus` (a study of 410 runs spends about 1 s per worker starting it)."""
    return usable_cpus()


def workers(args: argparse.Namespace) -> int:
    """The ``workers`` of :func:`rowbot_scripts.parallel.map_runs` for the command line
    ``args``: ``--workers``, else :func:`default_workers` for local processes and 1 with
    ``--ray`` (a local Ray then takes all its CPUs)."""
    if args.workers is not None:
        return int(args.workers)
    return 1 if args.ray is not None else default_workers()


def machine() -> str:
    return (f"{platform.machine()}, {os.cpu_count()} cores, {platform.system()} "
            f"{platform.release()}, Python {platform.python_version()}, NumPy {np.__version__}")


# -------------------------------------------------------------------------- main
def main(argv: Sequence[str] | None = None) -> int:
    started = time.perf_counter()
    agents, agents_note = learned_agents()
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--agent", action="append", default=[])
    try:
        users = user_agents(pre.parse_known_args(argv)[0].agent)
    except ValueError as err:
        build_parser([], []).error(str(err))
    for n, f in users.items():  # a user's agent runs on the tasks of its observation size
        try:
            obs_dim = f(None).obs_dim
        except ValueError as err:  # a damaged file (rowbot_agents.policy.AgentFileError)
            build_parser([], []).error(f"--agent: {err}")
        agents[n] = Controller(n, n, f, description="user's agent",
                               tasks=_tasks_of_size(obs_dim))
    controllers = {**BASELINES, **agents}
    settings, args = parse_settings(argv, controllers)
    for n in users:  # an --agent is run or refused, never dropped
        if n not in settings.controllers:
            build_parser([], []).error(f"--agent {n[5:]}.zip is not in --controllers; add {n}")
        if not any(runs_on(controllers[n], t) for t in settings.tasks):
            build_parser([], []).error(
                f"--agent {n[5:]}.zip fits none of the tasks {settings.tasks} (its observation "
                f"has the size of {', '.join(controllers[n].tasks or ()) or 'no task'})")
    if agents and not set(agents) & set(settings.controllers):
        agents_note += " Not in this run (--quick runs the baselines; name agents with --controllers)."
    elif not args.controllers and args.plants == "nominal":  # the -v0 agents left out
        replaced = [n for n in agents if agents[n].replaced_by]
        agents_note += (" Left out for their -v1 twins (name them with --controllers): "
                        + ", ".join(f"{n} ({agents[n].replaced_by})" for n in replaced)
                        + ".") if replaced else ""
    labels = {name: c.label for name, c in controllers.items()}
    final = Path(settings.out)
    stale = stale_partials(final, MARKER)
    if stale:  # runs killed before they could say it (kill -9, a power cut)
        print(f"rowbot-compare: note: earlier interrupted runs left partial output in "
              f"{', '.join(map(str, stale))} (delete it when not needed)", file=sys.stderr)
    # written whole, then swapped onto --out (rowbot_scripts.outputs)
    out = staged_dir(final, marker=MARKER)
    try:
        report, written, n_runs = _run_and_write(settings, args, controllers, agents,
                                                 agents_note, labels, out)
    except RunsFailed as err:  # each was reported as it failed; no table of a partial study
        print(f"rowbot-compare: {err}\nrowbot-compare: {partial_note(out, final)}",
              file=sys.stderr)
        return 1
    except BaseException:  # interrupted or failed: say where the partial output is
        print(f"rowbot-compare: {partial_note(out, final)}", file=sys.stderr)
        raise
    publish(out, final, marker=MARKER, command="rowbot-compare")

    print(report)
    if args.profile:
        print((final / "profile.md").read_text())
    print("Wrote " + ", ".join(str(final / name) for name in written))
    print(f"{n_runs} runs in {time.perf_counter() - started:.1f} s wall time on {machine()}.")
    return 0


def _run_and_write(settings: StudySettings, args: argparse.Namespace,
                   controllers: Mapping[str, Controller], agents: Mapping[str, Controller],
                   agents_note: str, labels: Mapping[str, str], out: Path
                   ) -> tuple[str, list[str], int]:
    """Run the study of ``settings`` and write its tables, JSON and figures into ``out``;
    return the report (table.md), the names of the files written and the number of runs."""
    policies = {name: controllers[name].spec() for name in settings.controllers}

    def task_policies(task: str) -> dict[str, Any]:
        return {n: p for n, p in policies.items() if runs_on(controllers[n], task)}

    n_runs = sum(len(settings.plan(t).dynamics) * len(task_policies(t))
                 * len(settings.plan(t).seeds) for t in settings.tasks)
    from tqdm import tqdm

    with tqdm(total=n_runs, desc="runs", unit="run", file=sys.stderr,
              disable=args.no_progress) as bar:
        def progress(record: EpisodeRecord) -> None:
            bar.set_postfix_str(f"{record.task}/{record.dynamics}/{record.policy}/{record.seed}",
                                refresh=False)
            bar.update(1)

        # this process runs with the controllers it has; a worker process builds its own
        _CONTROLLERS[tuple(args.agent)] = dict(controllers)
        runs = study_runs(settings, args.plants, task_policies)
        if len(runs) != n_runs:  # a plant set: one run per plant; --seeds/--dynamics do not apply
            n_runs = len(runs)
            bar.reset(total=n_runs)

        def failure(run: Run, message: str) -> None:
            bar.write(f"rowbot-compare: run {run.describe()} failed: {message}", file=sys.stderr)

        timed = map_runs(partial(timed_study_run, RunContext(
            tuple(args.agent), settings.tolerance, settings.delay)), runs,
            workers=workers(args), ray=args.ray, on_result=lambda _, r: progress(r[0]),
            on_failure=failure, describe=Run.describe)
    records = [as_study_task(run, r) for run, (r, _, _) in zip(runs, timed)]
    if args.profile:
        (out / "profile.md").write_text(
            f"# CPU per controller and task\n\n{len(runs)} runs in "
            f"{workers(args) if args.ray is None else 'Ray'} worker(s) on {machine()}; "
            f"CPU: each run's process time [s].\n\n"
            + profile_table(runs, [c for _, c, _ in timed], [w for _, _, w in timed], labels)
            + "\n")
    for r in records:
        add_theta_metrics(r)
    rows = aggregate(records)
    ran_on = {r.key: r.env_id for r in records}
    for row in rows:  # the study's row crop: -v1 but for the -v0 agents
        row["ran_on"] = ran_on[(row["task"], row["dynamics"], row["policy"])]
    add_reference_ratios(rows)

    from .findings import check_task_findings, findings_markdown

    sections = [f"# Comparison study ({'quick' if settings.quick else 'default'} setting)", "",
                f"Tolerance band ±{100 * settings.tolerance:g} cm"
                + (f"; disturbance δ = {list(settings.disturbance)}" if settings.disturbance
                   else "")
                + (f"; actuator delay {settings.delay} period(s)" if settings.delay else "")
                + ". Mean ± std over seeds "
                "(settled median: the median over seeds; the findings compare it).",
                "", agents_note + (f" {MPC_NOTE}" if MPC_NOTE else "")]
    nominal = args.plants == "nominal"  # θ̂ and the paper's findings are about one robot
    if nominal:
        for task in settings.tasks:
            recs = [r for r in records if r.task == task]
            plan = settings.plan(task)
            ids = list(dict.fromkeys(r.env_id for r in recs))
            sections += ["", f"## {task}", "", f"Seeds {list(plan.seeds)}; dynamics "
                         f"{list(plan.dynamics)}; run length {run_length(recs, plan)}"
                         + (f"; on {' and '.join(ids)} (column 'ran on': the agents that "
                            f"see only the other id's observation run there, with the same "
                            f"plant, field and start)"
                            if len(ids) > 1 else f"; on {ids[0]}" if ids else "")
                         + (f"; environment {plan.env_kwargs}" if plan.env_kwargs else "")
                         + ".",
                         "", markdown_table([r for r in rows if r["task"] == task], labels,
                                            TASK_COLUMNS.get(task, TABLE_COLUMNS))]
            thetas = theta_table(recs, labels)
            if thetas:
                sections += ["", "Final θ̂ of the adaptive controllers:", "", thetas]
    else:
        eight = [r for r in records if not is_row_crop(r.task)]
        if eight:
            sections[2] = (f"Plant set {args.plants!r} (rowbot_agents.plants.plant_set): "
                           f"{len({r.config['plant'] for r in eight})} randomised plants, "
                           "each with its own start; run length "
                           + (f"{settings.duration:g} s. " if settings.duration
                              else "two laps. ") + sections[2])
            sections += ["", markdown_table([r for r in rows if not is_row_crop(r["task"])],
                                            labels), "",
                         f"Per plant set ({args.plants}):", "",
                         plant_table(eight, labels, REFERENCE)]
        if len(eight) < len(records):
            sections += field_set_report([r for r in records if is_row_crop(r.task)],
                                         args.plants, labels, settings.duration)
    findings: dict[str, list[dict[str, Any]]] = {}
    sections += ["", "## Findings", ""] if nominal else []
    for task in settings.tasks if nominal else []:
        task_rows = [r for r in rows if r["task"] == task]
        found = check_task_findings(task, task_rows, ROLES)
        findings[task] = [asdict(f) for f in found]
        sections += [findings_markdown(task, found), ""]
    report = "\n".join(sections).rstrip() + "\n"

    (out / "table.md").write_text(report)
    write_csv(out / "table.csv", rows)
    write_csv(out / "runs.csv", run_rows(records))
    (out / "results.json").write_text(json.dumps(_json_safe({
        # no output folder or wall time here: the same study gives the same file
        "settings": {k: v for k, v in asdict(settings).items() if k != "out"}, "rows": rows, "runs": run_rows(records),
        "findings": findings, "metrics": {k: {"unit": u, "formula": f} for k, (u, f) in
                                          {**M.METRIC_INFO, **M.ROWCROP_METRIC_INFO}.items()},
    }), indent=1, default=str, allow_nan=False) + "\n")
    figures = write_figures(records, settings, labels, out) \
        if settings.figures and nominal else []
    if settings.figures and set(agents) & set(settings.controllers):
        figures += learning_curves(out, [n for n in settings.controllers if n in agents])
    return report, [p.name for p in [out / "table.md", out / "table.csv", out / "runs.csv",
                                      out / "results.json", *map(Path, figures)]
                     + ([out / "profile.md"] if args.profile else [])], n_runs

if __name__ == "__main__":
    sys.exit(main())
