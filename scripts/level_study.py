"""Finding 9 on the levels built for it (issue 17 part 2): the adaptive dynamic controller
(eq. 36, the estimator of eqs. 25-34) against the fixed-θ̂ dynamic controller (eq. 14
with the nominal θ: the configured plant at full tank) on a row-crop level, one episode
per seed, both controllers on the same seeds (paired).

Two errors of the true h (``info["lateral_error"]``, never the measured one):

* **row-entry error**: the RMS lateral error over the first metre of each row after a
  headland turn (rows 1, 2, ...; the metre measured along the row from its entry);
* **lateral RMS**: over every step in a row.

Each is reported as mean ± standard deviation over the seeds, and the paired
difference adaptive - fixed with its standard error. The adaptive controller is
**measurably better** on an error when the paired difference is below zero by more than
:data:`MEASURABLE_SE` standard errors *and* by more than the fixed controller's
seed-to-seed standard deviation (the bar of issue 17: "beyond seed-to-seed spread").

Run ``python -m rowbot_scripts.level_study`` (``--smoke``: 2 seeds on a short field, for
the test; ``--level``: any registered row-crop id; ``--seeds``; ``--json`` to write the
numbers). docs/levels.md has the measured table.
"""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

import rowbot_baselines
import rowbot_env

DEFAULT_LEVEL = "RowBot/RowCropHeavy-v1"
CONTROLLERS: dict[str, dict[str, Any]] = {
    # eq. 14 with the nominal theta: the configured plant (the paper's, at full tank)
    "dynamic_nominal": {"name": "dynamic", "theta_hat": "paper"},
    # eq. 36 started from the same nominal theta, the estimator adapting it
    "adaptive_nominal": {"name": "adaptive_dynamic", "theta_hat": "paper"},
}
"""The two controllers compared: names of :func:`rowbot_baselines.make` and gains."""
METRICS = {"entry_rms": "row-entry error (first metre after each turn)",
           "lateral_rms": "lateral RMS (every in-row step)",
           "tracking_rms": "tracking error RMS, from h_d(t) (whole episode)"}
"""The errors compared (the bar's two, then the paper's tracking error)."""
CLEAN = {"drift_u_std": 0.0, "drift_omega_std": 0.0, "slip_std": 0.0, "bump_rate_hz": 0.0,
         "gnss_position_std": 0.0, "gnss_heading_std": 0.0, "gnss_outage_rate_hz": 0.0}
"""``--clean``: the level's payload and speeds with every other reality off (what the
mass alone does)."""
ENTRY_M = 1.0
"""[m] the row-entry window: the first metre of a row after a headland turn."""
MEASURABLE_SE = 2.0
"""Standard errors of the paired difference beyond which a difference counts."""
SMOKE = {"seeds": 2, "overrides": {"field": {"n_rows": 2, "length": 6.0}}}
"""The smoke setting (tests/test_levels.py): two seeds, two rows of 6 m."""


@dataclass(frozen=True)
class Episode:
    """One controller's episode on one seed."""

    controller: str
    seed: int
    finished: bool
    entry_rms: float  # [m] row-entry error (NaN on a one-row field)
    lateral_rms: float  # [m] over every in-row step
    tracking_rms: float  # [m] of the tracking error e = |h - h_d(t)| over the episode
    rows: int


def run_episodes(level: str, controller: str, seeds: Sequence[int],
                 overrides: dict[str, Any] | None = None) -> list[Episode]:
    """One episode per seed of ``controller`` (a key of :data:`CONTROLLERS`) on
    ``level`` (a registered row-crop id, with keyword ``overrides``), all seeds in one
    vector env (each robot's generator seeded by its seed)."""
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {sorted(CONTROLLERS)}, got {controller!r}")
    env = gym.make_vec(level, num_envs=len(seeds), vectorization_mode="vector_entry_point",
                       autoreset_mode=AutoresetMode.SAME_STEP, **(overrides or {}))
    try:
        spec = dict(CONTROLLERS[controller])
        policy = rowbot_baselines.make(spec.pop("name"), env, **spec)
        field = env.unwrapped.route.field  # type: ignore[attr-defined]
        obs, info = env.reset(seed=[int(s) for s in seeds])
        n = len(seeds)
        done = np.zeros(n, dtype=bool)
        finished = np.zeros(n, dtype=bool)
        starts = np.ones(n, dtype=bool)
        records: list[list[tuple[int, float, float]]] = [[] for _ in range(n)]
        tracking: list[list[float]] = [[] for _ in range(n)]
        while not done.all():
            action, _ = policy.predict(obs, episode_start=starts)
            obs, _, terminated, truncated, info = env.step(action)
            starts = np.zeros(n, dtype=bool)
            ended = terminated | truncated
            along = field.to_field(np.asarray(info["state"])[:, :2])[:, 0]
            for i in np.flatnonzero(~done):
                tracking[i].append(float(info["tracking_error"][i]))
                if info["row"][i] >= 0:
                    records[i].append((int(info["row"][i]), float(along[i]),
                                       float(info["lateral_error"][i])))
                if ended[i]:  # SAME_STEP: the episode's last info is in final_info
                    done[i] = True
                    finished[i] = bool(info["final_info"]["is_success"][i])
        return [_episode(controller, int(s), bool(finished[i]), records[i], tracking[i],
                         field.length) for i, s in enumerate(seeds)]
    finally:
        env.close()


def _episode(controller: str, seed: int, finished: bool,
             record: list[tuple[int, float, float]], tracking: list[float],
             length: float) -> Episode:
    rows = np.array([r[0] for r in record], dtype=int)
    along = np.array([r[1] for r in record])
    error = np.array([r[2] for r in record])
    # distance from the row's entry: rows are driven alternately start to end and back
    from_entry = np.where(rows % 2 == 0, along, length - along)
    entry = (rows >= 1) & (from_entry <= ENTRY_M)
    rms = float(np.sqrt(np.mean(error**2))) if len(error) else math.nan
    entry_rms = float(np.sqrt(np.mean(error[entry] ** 2))) if entry.any() else math.nan
    track = float(np.sqrt(np.mean(np.square(tracking))))
    return Episode(controller, seed, finished, entry_rms, rms, track, len(set(rows.tolist())))


@dataclass(frozen=True)
class Comparison:
    """Adaptive against fixed on one error over the seeds (paired)."""

    metric: str
    fixed_mean: float
    fixed_std: float
    adaptive_mean: float
    adaptive_std: float
    difference_mean: float  # adaptive - fixed, per seed
    difference_std: float
    difference_se: float
    better: bool  # measurably better: see the module docstring


def compare(fixed: Sequence[Episode], adaptive: Sequence[Episode]) -> list[Comparison]:
    """The two errors' :class:`Comparison` over the paired seeds."""
    out = []
    for metric in METRICS:
        f = np.array([getattr(e, metric) for e in fixed])
        a = np.array([getattr(e, metric) for e in adaptive])
        d = a - f
        ddof = 1 if len(d) > 1 else 0
        se = float(np.std(d, ddof=ddof) / math.sqrt(len(d)))
        f_std = float(np.std(f, ddof=ddof))
        better = bool(d.mean() < -MEASURABLE_SE * se and -d.mean() > f_std)
        out.append(Comparison(metric, float(f.mean()), f_std, float(a.mean()),
                              float(np.std(a, ddof=ddof)), float(d.mean()),
                              float(np.std(d, ddof=ddof)), se, better))
    return out


def study(level: str = DEFAULT_LEVEL, seeds: Sequence[int] = tuple(range(10)),
          overrides: dict[str, Any] | None = None, clean: bool = False) -> dict[str, Any]:
    """Both controllers on ``level`` from ``seeds`` (``clean``: :data:`CLEAN` too): the
    episodes and the comparisons."""
    overrides = {**(overrides or {}), **(CLEAN if clean else {})}
    fixed = run_episodes(level, "dynamic_nominal", seeds, overrides)
    adaptive = run_episodes(level, "adaptive_nominal", seeds, overrides)
    return {"level": level, "seeds": list(seeds), "overrides": overrides, "clean": clean,
            "episodes": [asdict(e) for e in (*fixed, *adaptive)],
            "comparisons": [asdict(c) for c in compare(fixed, adaptive)]}


def _mm(metres: float, sign: str = "") -> str:
    """Millimetres to 3 significant digits (the clean level's errors are micrometres)."""
    return f"{1000 * metres:{sign}.3g}"


def markdown(result: dict[str, Any]) -> str:
    """The comparison as a Markdown table (mm)."""
    clean = " with the other realities off (--clean)" if result["clean"] else ""
    lines = [f"{result['level']}{clean}, seeds {result['seeds'][0]}-{result['seeds'][-1]} "
             f"({len(result['seeds'])}):", "",
             "| error [mm] | dynamic, nominal θ̂ | adaptive dynamic | adaptive - fixed "
             "(paired, ± s.e.) | measurably better |",
             "|---|---|---|---|---|"]
    for c in result["comparisons"]:
        lines.append(
            f"| {METRICS[c['metric']]} | {_mm(c['fixed_mean'])} ± {_mm(c['fixed_std'])} | "
            f"{_mm(c['adaptive_mean'])} ± {_mm(c['adaptive_std'])} | "
            f"{_mm(c['difference_mean'], '+')} ± {_mm(c['difference_se'])} | "
            f"{'yes' if c['better'] else 'no'} |")
    done = [e for e in result["episodes"] if e["finished"]]
    lines += ["", f"episodes that reached the route's end: {len(done)} of "
              f"{len(result['episodes'])}"]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--level", default=DEFAULT_LEVEL,
                        help=f"a registered row-crop id (default {DEFAULT_LEVEL})")
    parser.add_argument("--seeds", type=int, default=10, help="number of seeds (>= 2)")
    parser.add_argument("--smoke", action="store_true",
                        help="two seeds on two rows of 6 m (the test's setting)")
    parser.add_argument("--clean", action="store_true",
                        help="the level's payload and speeds, every other reality off")
    parser.add_argument("--json", default=None, help="write the numbers to this file")
    args = parser.parse_args(argv)
    if args.smoke and args.seeds != 10:
        parser.error("--smoke sets the seeds (2); drop --seeds")
    if args.seeds < 2:
        parser.error(f"--seeds must be at least 2 (a spread needs two), got {args.seeds}")
    if args.level not in gym.registry or "RowCrop" not in args.level:
        rows = sorted(i for i in gym.registry if i.startswith("RowBot/RowCrop"))
        parser.error(f"--level must be a registered row-crop id {rows}, got {args.level!r}")
    seeds = range(SMOKE["seeds"] if args.smoke else args.seeds)
    result = study(args.level, tuple(seeds), SMOKE["overrides"] if args.smoke else None,
                   clean=args.clean)
    print(markdown(result))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(result, fh, indent=1)
    return 0


assert rowbot_env  # registers the ids

if __name__ == "__main__":
    raise SystemExit(main())
