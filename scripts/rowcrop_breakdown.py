"""Where a vector step of the row crop goes: the time of each part of
``TrackingVectorEnv.step`` on ``RowBot/RowCrop-v1`` (what docs/throughput.md, section
"The row crop's vector step, part by part", quotes).

The native vector env of ``--envs`` robots (default 1024) is stepped ``--steps`` times a
round with random actions (drawn once from the action space and cycled, episodes reset
as they end; the script prints how many a step) and driven by the adaptive dynamic
controller (no resets), as ``rowbot-bench`` steps it. Each part is a
function or method of ``rowbot_env`` wrapped for the measurement with a
``time.thread_time`` timer (the thread's CPU time, which a loaded machine inflates
less than the wall time; inclusive: a part called inside another is in both):
the compiled step, the resets' parts, the action check, the step's inputs, the info's
numbers and the masked info. The row "Python around the compiled call" is the step's time
less the compiled step and the resets' compiled calls. Per part: the mean time per
vector step [us] of the round with the smallest step time (best of ``--rounds``). The
wrappers add about a microsecond per wrapped call.

Usage::

    python -m rowbot_scripts.rowcrop_breakdown                # N = 1024, 200 steps, 5 rounds
    python -m rowbot_scripts.rowcrop_breakdown --envs 64 --steps 50 --rounds 2
"""

from __future__ import annotations

import argparse
import collections
import time
from collections.abc import Callable, Sequence
from typing import Any

if __package__ in (None, ""):  # run as a file: the installed module
    import runpy

    runpy.run_module("rowbot_scripts.rowcrop_breakdown", run_name="__main__", alter_sys=True)
    raise SystemExit(0)

import gymnasium as gym
import numpy as np

ENV_ID = "RowBot/RowCrop-v1"
CONTROLLER = "adaptive_dynamic"
COMPILED = ("compiled step", "reset_robots (compiled)", "draw_weed_counts (compiled)",
            "reset_spray (compiled)", "draw_starts (compiled)")
"""The parts that are compiled calls (the rest of the step is Python)."""
RESETS = "episodes ended per step"
"""The key of :func:`measure`'s count of ended episodes (not a time)."""


def _parts() -> list[tuple[Any, str, str]]:
    """``(owner, attribute, label)`` of every part timed: the ones this version of
    ``rowbot_env`` has (an attribute it lacks is left out)."""
    from rowbot_env.envs import tracking_task, vector_env
    from rowbot_env.simulation import core
    from rowbot_env.tasks.row_crop import realities, row_crop_kernels, row_crop_task, spray

    task = row_crop_task.RowCropTask
    parts = [
        (vector_env, "check_batch_action", "action check"),
        (vector_env, "check_action", "action check"),
        (vector_env, "masked_info", "masked info (the _key masks)"),
        (task, "batch_info", "batch_info (the info's dict)"),
        (core.BatchCore, "info_columns", "info_columns (the core's info numbers)"),
        (core.BatchCore, "step_inputs", "step_inputs"),
        (core.BatchCore, "store", "store (the core keeps the outputs)"),
        (task, "draw_starts", "resets: draw_starts"),
        (tracking_task.TrackingTask, "draw_plants", "resets: draw_plants"),
        (task, "_start_episodes", "resets: _start_episodes (tank, weeds, GNSS)"),
        (realities.RowCropState, "reset", "resets: RowCropState.reset"),
        (spray.DropOnDemand, "reset_rows", "resets: DropOnDemand.reset_rows"),
        (row_crop_kernels, "reset_robots", "reset_robots (compiled)"),
        (row_crop_kernels, "draw_weed_counts", "draw_weed_counts (compiled)"),
        (row_crop_kernels, "reset_spray", "reset_spray (compiled)"),
        (row_crop_kernels, "draw_starts", "draw_starts (compiled)"),
    ]
    return [(owner, name, label) for owner, name, label in parts if hasattr(owner, name)]


class Timers:
    """The wrapped parts' times, by label, while :meth:`install` is in effect."""

    def __init__(self) -> None:
        self.spent: collections.Counter[str] = collections.Counter()
        self._undo: list[tuple[Any, str, Any]] = []

    def wrap(self, owner: Any, name: str, label: str) -> None:
        """Time ``owner.name`` (the kernels' functions are imported by their callers at
        each call, so the module's attribute is what they call)."""
        function = vars(owner).get(name)  # None: inherited, removed again afterwards
        inner = getattr(owner, name)
        spent = self.spent

        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.thread_time()
            try:
                return inner(*args, **kwargs)
            finally:
                spent[label] += time.thread_time() - start

        self._undo.append((owner, name, function))
        setattr(owner, name, timed)

    def install(self) -> None:
        """Wrap every part (:func:`_parts`) and the compiled step."""
        from rowbot_env.tasks.row_crop import realities

        for owner, name, label in _parts():
            self.wrap(owner, name, label)
        step = realities._compiled_step()  # the compiled step, as the state calls it
        spent = self.spent

        def timed_step(*args: Any) -> Any:
            start = time.thread_time()
            try:
                return step(*args)
            finally:
                spent["compiled step"] += time.thread_time() - start

        realities._STEP[0] = timed_step
        self._undo.append((realities._STEP, 0, step))

    def remove(self) -> None:
        for owner, name, function in reversed(self._undo):
            if isinstance(owner, list):
                owner[name] = function
            elif function is None:
                delattr(owner, name)
            else:
                setattr(owner, name, function)
        self._undo.clear()


def measure(envs: int, steps: int, rounds: int, seed: int = 0
            ) -> dict[str, dict[str, float]]:
    """Per mode (``"random"``, ``"driven"``): the step's CPU time and each part's [us per
    vector step], from the round with the smallest step time."""
    from rowbot_baselines import make

    venv = gym.make_vec(ENV_ID, num_envs=envs, vectorization_mode="vector_entry_point")
    venv.action_space.seed(seed)
    actions = [venv.action_space.sample() for _ in range(8)]
    controller = make(CONTROLLER, venv)
    policies: dict[str, Callable[[int, np.ndarray], np.ndarray]] = {
        "random": lambda k, obs: actions[k % len(actions)],
        "driven": lambda k, obs: controller.predict(obs)[0],
    }
    timers = Timers()
    timers.install()
    results: dict[str, dict[str, float]] = {}
    try:
        for mode, policy in policies.items():
            obs, _ = venv.reset(seed=seed)
            for k in range(20):  # warm up (compilation, the first resets)
                obs, *_ = venv.step(policy(k, obs))
            best: dict[str, float] | None = None
            for _ in range(rounds):
                timers.spent.clear()
                total, ended = 0.0, 0
                for k in range(steps):
                    action = policy(k, obs)
                    start = time.thread_time()
                    obs, _, terminated, truncated, _ = venv.step(action)
                    total += time.thread_time() - start
                    ended += int(np.count_nonzero(terminated | truncated))
                row = {label: 1e6 * t / steps for label, t in timers.spent.items()}
                row["vector step"] = 1e6 * total / steps
                row[RESETS] = ended / steps  # they start again at the next step
                if best is None or row["vector step"] < best["vector step"]:
                    best = row
            assert best is not None
            best["Python around the compiled call"] = best["vector step"] - sum(
                best.get(label, 0.0) for label in COMPILED)
            results[mode] = best
    finally:
        timers.remove()
        venv.close()
    return results


def markdown(results: dict[str, dict[str, float]]) -> str:
    """The table of :func:`measure`'s parts by mode, largest first, and the episodes
    ended per step."""
    labels = sorted({label for row in results.values() for label in row} - {RESETS},
                    key=lambda label: -max(row.get(label, 0.0) for row in results.values()))
    modes = list(results)
    lines = ["| part | " + " | ".join(f"{m} [us/step]" for m in modes) + " |",
             "|---|" + "---|" * len(modes)]
    for label in labels:
        cells = [f"{results[m][label]:.1f}" if label in results[m] else "-" for m in modes]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("")
    lines.append("Episodes ended per step (those robots start again at the next step): "
                 + ", ".join(f"{m} {results[m][RESETS]:.1f}" for m in modes) + ".")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="rowcrop_breakdown", description=__doc__.split("\n\n")[0])
    p.add_argument("--envs", type=int, default=1024, help="robots N (default 1024)")
    p.add_argument("--steps", type=int, default=200, help="vector steps a round")
    p.add_argument("--rounds", type=int, default=5, help="rounds; the fastest is kept")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)
    for name in ("envs", "steps", "rounds"):
        value = getattr(a, name)
        if not 1 <= value <= 1 << 20:
            p.error(f"--{name} must be an integer from 1 to {1 << 20}, got {value}")
    if not 0 <= a.seed < 2**32:
        p.error(f"--seed must be an integer from 0 to 2**32 - 1, got {a.seed}")
    print(markdown(measure(a.envs, a.steps, a.rounds, a.seed)), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
