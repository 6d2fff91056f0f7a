"""One evaluation harness for every policy: paper baselines and learned agents alike.

A *policy* is anything with Stable-Baselines3's ``predict(obs, state=None,
episode_start=None, deterministic=True) -> (actions, state)`` on batched observations
(shape ``(1, D)`` here). A *policy factory* is a callable ``env -> policy``; it is called
once per run with the freshly made environment, so each run starts a new controller that
reads the environment's declared configuration (``a``, ``dt``, ``command_limit``, and the
true θ when a known-model reference is wanted). A policy object, by contrast, is reused
as it is; it should reset itself on ``episode_start``.

:func:`run_episode` runs one policy on one task from one seed and records, from
``info`` only, the time, state, reference, tracking error and applied command of every
step, plus any per-step policy internals asked for by ``recorders`` (name -> callable
taking the policy, e.g. ``lambda p: p.theta_hat``) and, with ``observations=True``, the
observation of every step. :func:`evaluate` runs many policies
on the same tasks, dynamics and seeds through :func:`run_episode`, so a policy evaluated
alone and inside a study gets identical records; every policy sees the same starts
(drawn from the seed by ``reset(seed=...)``) and the same environment keywords
(disturbance included). :func:`aggregate` gives mean and standard deviation over seeds.

Tasks come from the registry of environment ids, :data:`rowbot_env.ENV_SPECS`: a task
registered there (say a row-crop one) is available here by its snake-case name.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from rowbot_env import DYNAMICS_PRESETS, ENV_SPECS
from rowbot_env import metrics as M

Recorder = Callable[[Any], Any]
"""Reads one per-step internal of a policy, e.g. ``lambda p: p.theta_hat``."""


# ------------------------------------------------------------------------------ tasks
def _task_name(env_id: str) -> str:
    """``"RowBot/FigureEight-v0"`` -> ``"figure_eight"``, ``"RowBot/RowCrop-v1"`` ->
    ``"row_crop_v1"`` (a later version keeps its number)."""
    version = re.search(r"-v(\d+)$", env_id)
    base = re.sub(r"-v\d+$", "", env_id.split("/")[-1])
    name = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", base).lower()
    return name if version is None or version.group(1) == "0" else f"{name}_v{version.group(1)}"


def available_tasks() -> dict[str, str]:
    """Task name -> environment id of the study's tasks: every id of
    :data:`rowbot_env.ENV_SPECS` at version 0 (the ids the shipped agents and the
    study's tables are on; the -v1 ids are :func:`all_tasks`)."""
    return {_task_name(env_id): env_id for env_id in ENV_SPECS if env_id.endswith("-v0")}


def all_tasks() -> dict[str, str]:
    """Task name -> environment id for every id of :data:`rowbot_env.ENV_SPECS`, every
    version (``row_crop_v1`` for ``RowBot/RowCrop-v1``)."""
    return {_task_name(env_id): env_id for env_id in ENV_SPECS}


def resolve_task(task: str) -> tuple[str, str]:
    """``(name, env_id)`` of a task given by name or by environment id, of any version
    (:func:`all_tasks`); ``ValueError`` listing the valid names for anything else."""
    tasks = all_tasks()
    if task in tasks:
        return task, tasks[task]
    for name, env_id in tasks.items():
        if task == env_id:
            return name, env_id
    study = available_tasks()
    later = sorted(set(tasks) - set(study))
    raise ValueError(f"unknown task {task!r}; valid tasks: {sorted(study)}, of later "
                     f"versions {later} (or their environment ids "
                     f"{sorted(tasks.values())})")


def check_dynamics(dynamics: str | None) -> str | None:
    """``dynamics`` if it is ``None`` or a preset of :data:`rowbot_env.DYNAMICS_PRESETS`,
    else ``ValueError`` listing the presets."""
    if dynamics is not None and dynamics not in DYNAMICS_PRESETS:
        raise ValueError(f"unknown dynamics {dynamics!r}; valid dynamics: "
                         f"{sorted(DYNAMICS_PRESETS)}")
    return dynamics


def make_env(
    task: str = "figure_eight",
    dynamics: str | None = None,
    duration: float | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    wrappers: Sequence[Callable[[gym.Env], gym.Env]] = (),
) -> gym.Env:
    """The environment of a run: ``gym.make`` of the task with ``dynamics`` (a preset
    name or ``None`` for the task's default) and ``env_kwargs``, limited to
    ``ceil(duration / dt)`` steps when ``duration`` [s] is given (else the registered
    episode length: two laps of the figure eight), then wrapped by each of ``wrappers``
    in turn (e.g. :class:`rowbot_agents.wrappers.ActionDelay`)."""
    _, env_id = resolve_task(task)
    kwargs = dict(env_kwargs or {})
    if dynamics is not None:
        kwargs["dynamics"] = check_dynamics(dynamics)
    env = gym.make(env_id, **kwargs)
    if duration is not None:
        duration = float(duration)
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"duration must be a positive number of seconds, got {duration!r}")
        steps = max(1, math.ceil(duration / env.unwrapped.dt - 1e-9))
        env.close()
        env = gym.make(env_id, episode_steps=steps, **kwargs)
    for wrap in wrappers:
        if not callable(wrap):
            raise TypeError(f"wrappers must be callables env -> env, got {wrap!r}")
        env = wrap(env)
    return env


# --------------------------------------------------------------------------- policies
@dataclass(frozen=True)
class PolicySpec:
    """A named policy (or policy factory) with the internals to record at each step."""

    name: str
    policy: Any
    recorders: Mapping[str, Recorder] = field(default_factory=dict)


def build_policy(policy: Any, env: gym.Env) -> Any:
    """The policy object of a run: ``policy`` itself if it is an object with ``predict``,
    else ``policy(env)`` for a factory (a function, or a class taking the env), whose
    result must have ``predict``."""
    if hasattr(policy, "predict") and not isinstance(policy, type):
        return policy
    if callable(policy):
        built = policy(env)
        if not hasattr(built, "predict"):
            raise TypeError(f"the policy factory {policy!r} returned {built!r}, which has no "
                            f"predict(obs, state, episode_start, deterministic) method")
        return built
    raise TypeError(f"a policy must have SB3's predict(obs, state, episode_start, "
                    f"deterministic) or be a factory env -> policy, got {policy!r}")


def _as_spec(name: str, policy: Any) -> PolicySpec:
    return policy if isinstance(policy, PolicySpec) else PolicySpec(name, policy)


# ---------------------------------------------------------------------------- records
@dataclass
class EpisodeRecord:
    """The time series of one run, sample 0 at reset and sample k after step k.

    Arrays (T = number of steps): ``time`` (T+1,) [s]; ``state`` (T+1, 5)
    ``[x, y, psi, u, omega]``; ``reference`` (T+1, 3, 2) position, velocity and
    acceleration of h_d; ``error`` (T+1,) [m]; ``command`` (T+1, 2) the saturated
    ``[u_ref, omega_ref]`` applied over the period ending at each sample (zero at
    reset); ``internals`` name -> (T, ...) read by the recorders after each ``predict``
    (a leading batch axis of size 1 is dropped); ``observation`` (T+1, D) the observation
    the policy saw at each sample (float64), only when asked for (``observations=True``),
    else ``None``. ``metrics`` are those of :func:`rowbot_env.metrics.summarize` over
    samples 1..T (and on the row-crop task those of
    :func:`rowbot_env.metrics.rowcrop_summary`). ``task_data`` holds what a task's
    figures need beyond the tracking series: on the row-crop task (see
    :func:`rowcrop_data`) ``row`` (T+1,) int8 and ``lateral_error`` (T+1,) [m] per
    sample, the weeds at the end (``weeds_xy`` (n, 2) [m], ``weeds_treated``,
    ``weeds_passed`` (n,) bool), ``row_lines`` (R, 2, 2) [m] each row's entry and exit
    in driving order, ``route_xy`` (m, 2) [m] the route every 0.1 m, ``route_end_s``, and ``theta_end``
    the true θ at the last sample (the tank has emptied; ``theta`` is that at reset).
    """

    policy: str
    task: str
    env_id: str
    dynamics: str | None
    seed: int
    dt: float
    theta: tuple[float, ...]
    config: dict[str, Any]
    time: np.ndarray
    state: np.ndarray
    reference: np.ndarray
    error: np.ndarray
    command: np.ndarray
    terminated: bool
    truncated: bool
    internals: dict[str, np.ndarray]
    metrics: dict[str, float]
    observation: np.ndarray | None = None
    task_data: dict[str, Any] = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return len(self.time) - 1

    @property
    def key(self) -> tuple[str, str | None, str]:
        """``(task, dynamics, policy)``: the group this run is averaged in."""
        return (self.task, self.dynamics, self.policy)


def _plain(value: Any) -> Any:
    """A JSON-friendly copy of a configuration value."""
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, (tuple, list, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    return repr(value)


def _read_internal(recorder: Recorder, policy: Any) -> np.ndarray:
    value = np.array(recorder(policy), dtype=np.float64)
    return value[0] if value.ndim >= 1 and value.shape[0] == 1 else value


def run_episode(
    policy: Any,
    task: str = "figure_eight",
    *,
    seed: int = 0,
    dynamics: str | None = None,
    duration: float | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    recorders: Mapping[str, Recorder] | None = None,
    name: str | None = None,
    tolerance: float = M.DEFAULT_TOLERANCE_M,
    observations: bool = False,
    wrappers: Sequence[Callable[[gym.Env], gym.Env]] = (),
) -> EpisodeRecord:
    """Run ``policy`` (a policy or a factory ``env -> policy``, see the module docstring)
    for one episode of ``task`` from ``reset(seed=seed)`` and return its record.

    The episode ends when the environment terminates it (error past ``max_error``: a
    failure; on the row-crop task also the route's end: *finished*, not a failure, see
    :func:`finished_at_route_end`) or truncates it (after ``duration`` seconds, default
    the registered length; the row-crop task's runs to its route's end and a margin).
    Actions are always ``predict(obs[None], state, episode_start, deterministic=True)``.
    ``observations=True`` also keeps every observation (``EpisodeRecord.observation``).
    ``wrappers`` wrap the environment (see :func:`make_env`).
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed must be an integer, got {seed!r}")
    recorders = dict(recorders or {})
    task_name, env_id = resolve_task(task)
    env = make_env(task_name, dynamics, duration, env_kwargs, wrappers)
    try:
        pol = build_policy(policy, env)
        obs, info = env.reset(seed=int(seed))
        infos, seen = [info], [obs]
        internals: dict[str, list[np.ndarray]] = {key: [] for key in recorders}
        state, first = None, True
        terminated = truncated = False
        while not (terminated or truncated):
            actions, state = pol.predict(obs[None], state=state,
                                         episode_start=np.array([first]), deterministic=True)
            first = False
            for key, recorder in recorders.items():
                internals[key].append(_read_internal(recorder, pol))
            action = np.asarray(actions, dtype=np.float64).reshape(-1, 2)[0]
            obs, _, terminated, truncated, info = env.step(action)
            infos.append(info)
            seen.append(obs)
        config = env.unwrapped.config
        task_data = rowcrop_data(env.unwrapped, infos)
    finally:
        env.close()

    time = np.array([i["time"] for i in infos], dtype=np.float64)
    error = np.array([i["tracking_error"] for i in infos], dtype=np.float64)
    command = np.array([i["command"] for i in infos], dtype=np.float64)
    failed = bool(terminated)
    metrics: dict[str, float] = {}
    if task_data:  # the row-crop task: the route's end is a success, not a failure
        finished = bool(terminated) and finished_at_route_end(
            time[-1], error[-1], task_data["route_end_s"], float(config["max_error"]))
        failed = bool(terminated) and not finished
        last = infos[-1]
        metrics = M.rowcrop_summary(
            task_data["row"][1:], task_data["lateral_error"][1:], last["weeds_total"],
            last["weeds_treated"], last["weeds_passed"], last["crop_damage"],
            end_time=float(time[-1]), finished=finished, n_rows=len(task_data["row_lines"]),
            position=np.array([i["state"][:2] for i in infos[1:]], dtype=np.float64),
            weeds_hit=last.get("weeds_hit"), sprayed_area=last.get("sprayed_area"),
            broadcast_area=last.get("broadcast_area"))
    record = EpisodeRecord(
        policy=name if name is not None else getattr(policy, "__name__", type(policy).__name__),
        task=task_name,
        env_id=env_id,
        dynamics=config.get("dynamics", dynamics),
        seed=int(seed),
        dt=float(config["dt"]),
        theta=tuple(float(v) for v in config["theta"]),
        config={k: _plain(v) for k, v in config.items()},
        time=time,
        state=np.array([i["state"] for i in infos], dtype=np.float64),
        reference=np.array([[i["reference"][k] for k in ("position", "velocity", "acceleration")]
                            for i in infos], dtype=np.float64),
        error=error,
        command=command,
        terminated=bool(terminated),
        truncated=bool(truncated),
        internals={k: np.array(v) for k, v in internals.items()},
        metrics={**M.summarize(time[1:], error[1:], command[1:], float(config["dt"]),
                               terminated=failed, tolerance=tolerance), **metrics},
        observation=np.array(seen, dtype=np.float64) if observations else None,
        task_data=task_data,
    )
    return record


def rowcrop_data(env: Any, infos: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """What the row-crop figures and metrics need of a finished run of ``env`` (the
    unwrapped row-crop environment, with ``route`` and ``rowcrop``), see
    :class:`EpisodeRecord`; ``{}`` for any other task. Small: two per-step series and the
    weeds at the end."""
    route, task = getattr(env, "route", None), getattr(env, "rowcrop", None)
    if route is None or task is None or "row" not in infos[0]:
        return {}
    nozzles = task.nozzles
    valid = np.asarray(nozzles.valid[0], dtype=bool)
    n_rows = route.field.n_rows
    return {
        "row": np.array([i["row"] for i in infos], dtype=np.int8),
        "lateral_error": np.array([i["lateral_error"] for i in infos], dtype=np.float64),
        "weeds_xy": np.array(nozzles.xy[0][valid], dtype=np.float64),
        "weeds_treated": np.array(nozzles.treated[0][valid], dtype=bool),
        "weeds_passed": np.array(nozzles.passed[0][valid], dtype=bool),
        "row_lines": np.array([route.row_line(i) for i in range(n_rows)], dtype=np.float64),
        "route_xy": np.asarray(route.polyline(0.1), dtype=np.float64),
        "route_end_s": float(route.duration_s),
        "theta_end": np.array(infos[-1]["plant"]["theta"], dtype=np.float64),
    }


def finished_at_route_end(end_time: float, end_error: float, route_end_s: float,
                          max_error: float) -> bool:
    """Whether a terminated row-crop run ended at the route's end (the field done) rather
    than early (h off the field or the error past ``max_error``): the environment
    terminates once the time reaches the route's duration."""
    return bool(end_time >= route_end_s - 1e-9 and end_error <= max_error)


def evaluate(
    policies: Mapping[str, Any],
    tasks: Sequence[str] = ("figure_eight",),
    dynamics: Sequence[str | None] = ("slow", "fast"),
    seeds: Iterable[int] = (0, 1, 2),
    duration: float | None = None,
    *,
    env_kwargs: Mapping[str, Any] | None = None,
    tolerance: float = M.DEFAULT_TOLERANCE_M,
    progress: Callable[[EpisodeRecord], None] | None = None,
    wrappers: Sequence[Callable[[gym.Env], gym.Env]] = (),
) -> list[EpisodeRecord]:
    """Run every policy on every task, dynamics preset and seed with :func:`run_episode`.

    ``policies`` maps a name to a policy, a policy factory or a :class:`PolicySpec` (for
    recorders). Every policy gets the same environments (``env_kwargs``) and the same
    seeds, hence the same starts (and the same ``wrappers``). Names are checked before
    anything runs. ``progress``
    is called with each record as it finishes. Records come back ordered by task,
    dynamics, policy, seed.
    """
    specs = [_as_spec(n, p) for n, p in policies.items()]
    if not specs:
        raise ValueError("evaluate() needs at least one policy")
    task_names = [resolve_task(t)[0] for t in tasks]
    dyn = [check_dynamics(d) for d in dynamics]
    seed_list = [int(s) for s in seeds]
    if not (task_names and dyn and seed_list):
        raise ValueError("evaluate() needs at least one task, one dynamics and one seed")
    records = []
    for task in task_names:
        for d in dyn:
            for spec in specs:
                for seed in seed_list:
                    record = run_episode(spec.policy, task, seed=seed, dynamics=d,
                                         duration=duration, env_kwargs=env_kwargs,
                                         recorders=spec.recorders, name=spec.name,
                                         tolerance=tolerance, wrappers=wrappers)
                    records.append(record)
                    if progress is not None:
                        progress(record)
    return records


def aggregate(records: Sequence[EpisodeRecord]) -> list[dict[str, Any]]:
    """One row per ``(task, dynamics, policy)`` group, in first-seen order: ``task``,
    ``dynamics``, ``policy``, ``n`` (runs), ``seeds``, and for every metric ``m`` of the
    records ``m`` (mean over the runs), ``m_std`` (population standard deviation) and
    ``m_median`` (robust to the odd failed run); a metric that is NaN in some runs (the
    completion time of a run that did not finish) is averaged over the others (NaN if
    none), and the ``finished`` fraction says how many."""
    groups: dict[tuple, list[EpisodeRecord]] = {}
    for record in records:
        groups.setdefault(record.key, []).append(record)
    rows = []
    for (task, dynamics, policy), group in groups.items():
        row: dict[str, Any] = {"task": task, "dynamics": dynamics, "policy": policy,
                               "n": len(group), "seeds": [r.seed for r in group]}
        for metric in group[0].metrics:
            values = [r.metrics.get(metric, math.nan) for r in group]
            if all(map(math.isfinite, values)):
                row[metric], row[f"{metric}_std"] = M.mean_std(values)
                row[f"{metric}_median"] = float(np.median(values))
            else:  # e.g. the completion time of a run that did not finish: finite ones
                row[metric], row[f"{metric}_std"] = M.nan_mean_std(values)
                finite = [v for v in values if math.isfinite(v)]
                row[f"{metric}_median"] = float(np.median(finite)) if finite else math.nan
        rows.append(row)
    return rows
