"""Three minimal subclasses of Stable-Baselines3's callbacks, for what SB3 does not do.

* :class:`AtomicCheckpointCallback`: SB3's ``CheckpointCallback`` writes each file in
  place, so a kill in the middle leaves a truncated ``rl_model_N_steps.zip`` that looks
  like a checkpoint. This subclass lets SB3 write every file (model, replay buffer,
  ``VecNormalize`` statistics) under a temporary name and renames them with
  ``os.replace`` (atomic on one file system), the companions first and the model last:
  a model file present means its companions are complete. Only the newest replay buffer
  is kept (a resume needs no other, and each is tens of MB).
* :class:`TrackingEvalCallback`: SB3's ``EvalCallback`` keeps the model of the best mean
  reward and saves no ``VecNormalize`` statistics with it. This subclass also records each
  evaluation episode's tracking error (``info["tracking_error"]``), keeps the best model by
  (runaways, median settled error) with its normalisation statistics, and writes
  ``tracking.npz`` (timesteps, settled RMS per episode, runaways; on the row crop also
  each episode's lateral RMS inside the rows and fraction of the weeds treated, what the
  study's table ranks by) beside SB3's ``evaluations.npz``; both can be restored on
  resume.
* :class:`StepsProgressBar` (``rowbot-train --progress``): SB3's ``ProgressBarCallback``
  draws a ``tqdm.rich`` bar, which rich renders live only on a terminal (into a pipe or a
  log file it appears once, at the end) and which SB3's log tables, printed with
  ``tqdm.write``, do not move out of the way; its total is the steps asked for, so an
  on-policy run that ends on a whole rollout reads 20,480/20,000. This subclass draws a
  plain ``tqdm`` bar on stderr (the log tables go above it), counts from the steps a
  resumed run already has, ends at the step count the run will actually reach, and
  redraws at every rollout's end, so the bar shows during training wherever it goes.
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import (CheckpointCallback, EvalCallback,
                                                ProgressBarCallback)

TMP_TAG = ".tmp"


def settled_rms(errors: list[float]) -> float:
    """RMS of the second half of an episode's errors (as :func:`rowbot_env.metrics.settled_rms`)."""
    e = np.asarray(errors, dtype=np.float64)
    return float(np.sqrt(np.mean(e[len(e) // 2:] ** 2))) if e.size else float("nan")


def _savez_atomic(path: Path, **arrays: Any) -> None:
    tmp = path.with_name(path.stem + TMP_TAG + ".npz")
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


class AtomicCheckpointCallback(CheckpointCallback):
    """``CheckpointCallback`` whose files appear only once complete (see the module
    docstring); same arguments and file names as SB3's."""

    def _checkpoint_path(self, checkpoint_type: str = "", extension: str = "") -> str:
        final = super()._checkpoint_path(checkpoint_type, extension)
        tmp = final[: -len(extension) - 1] + TMP_TAG + "." + extension
        self._pending.append((tmp, final))
        return tmp

    def _on_step(self) -> bool:
        self._pending: list[tuple[str, str]] = []
        result = super()._on_step()
        for tmp, final in sorted(self._pending, key=lambda p: p[1].endswith(".zip")):
            os.replace(tmp, final)
            if "_replay_buffer_" in final:
                for old in Path(final).parent.glob(f"{self.name_prefix}_replay_buffer_*.pkl"):
                    if str(old) != final:
                        old.unlink()
        return result


class TrackingEvalCallback(EvalCallback):
    """``EvalCallback`` that selects and logs on tracking error (see the module docstring).

    Arguments: those of ``EvalCallback`` (``best_model_save_path`` is handled here: the
    best model goes to ``best_model.zip`` with ``best_vecnormalize.pkl``), and ``log_path``
    also receives ``tracking.npz``. TensorBoard gets ``eval/settled_median_cm`` and
    ``eval/runaways``.
    """

    def __init__(self, *args: Any, best_model_save_path: str | None = None,
                 **kwargs: Any) -> None:
        super().__init__(*args, best_model_save_path=None, **kwargs)
        self.best_path = None if best_model_save_path is None else Path(best_model_save_path)
        self.tracking_path = None if self.log_path is None else \
            Path(self.log_path).with_name("tracking.npz")
        self.tracking_timesteps: list[int] = []
        self.tracking_settled: list[list[float]] = []
        self.tracking_runaways: list[int] = []
        self.tracking_lateral: list[list[float]] = []
        self.tracking_weeds: list[list[float]] = []
        self.best_key: tuple[float, float] = (np.inf, np.inf)
        self._errors: dict[int, list[float]] = {}
        self._lateral: dict[int, list[float]] = {}
        self._episodes: list[tuple[float, bool, float, float]] = []

    def restore(self, up_to: int) -> None:
        """Reload the evaluations at or before ``up_to`` timesteps (a resumed run)."""
        if self.log_path is not None and Path(self.log_path + ".npz").exists():
            old = np.load(self.log_path + ".npz")
            keep = old["timesteps"] <= up_to
            self.evaluations_timesteps = old["timesteps"][keep].tolist()
            self.evaluations_results = old["results"][keep].tolist()
            self.evaluations_length = old["ep_lengths"][keep].tolist()
        if self.tracking_path is not None and self.tracking_path.exists():
            old = np.load(self.tracking_path)
            keep = old["timesteps"] <= up_to
            self.tracking_timesteps = old["timesteps"][keep].tolist()
            self.tracking_settled = old["settled_rms"][keep].tolist()
            self.tracking_runaways = old["runaways"][keep].tolist()
            if "lateral_rms" in old:
                self.tracking_lateral = old["lateral_rms"][keep].tolist()
                self.tracking_weeds = old["weeds_treated"][keep].tolist()
            for settled, runaways in zip(self.tracking_settled, self.tracking_runaways):
                self.best_key = min(self.best_key, (runaways, float(np.median(settled))))

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        i, info = locals_["i"], locals_["info"]
        if "tracking_error" in info:
            self._errors.setdefault(i, []).append(float(info["tracking_error"]))
        if info.get("row", -1) >= 0 and "lateral_error" in info:  # the row crop, in a row
            self._lateral.setdefault(i, []).append(float(info["lateral_error"]))
        if locals_["done"]:
            # a run that ended early; a task that ends by success (the row crop's
            # route done: info["is_success"]) is no runaway
            runaway = not (info.get("TimeLimit.truncated", False) or info.get("is_success", False))
            lateral = np.asarray(self._lateral.pop(i, []), dtype=np.float64)
            total = float(info.get("weeds_total", 0.0))
            self._episodes.append((
                settled_rms(self._errors.pop(i, [])), runaway,
                float(np.sqrt(np.mean(lateral ** 2))) if lateral.size else float("nan"),
                float(info["weeds_treated"]) / total if total > 0 else float("nan")))

    def _on_step(self) -> bool:
        self._errors, self._lateral, self._episodes = {}, {}, []
        result = super()._on_step()
        if not self._episodes:
            return result
        settled = [e[0] for e in self._episodes]
        runaways = sum(e[1] for e in self._episodes)
        median = float(np.median(settled))
        self.tracking_timesteps.append(self.num_timesteps)
        self.tracking_settled.append(settled)
        self.tracking_runaways.append(runaways)
        self.tracking_lateral.append([e[2] for e in self._episodes])
        self.tracking_weeds.append([e[3] for e in self._episodes])
        if self.tracking_path is not None:
            rowcrop = {} if not np.isfinite(self.tracking_weeds).any() else {
                "lateral_rms": self.tracking_lateral, "weeds_treated": self.tracking_weeds}
            _savez_atomic(self.tracking_path, timesteps=self.tracking_timesteps,
                          settled_rms=self.tracking_settled, runaways=self.tracking_runaways,
                          **rowcrop)
        self.logger.record("eval/settled_median_cm", 100 * median)
        self.logger.record("eval/runaways", runaways)
        key = (runaways, median)
        if key < self.best_key:
            self.best_key = key
            if self.verbose >= 1:
                print(f"New best: {runaways} runaways, median settled {100 * median:.3f} cm")
            if self.best_path is not None:
                self._save_best()
        return result

    def _save_best(self) -> None:
        assert self.best_path is not None
        self.best_path.mkdir(parents=True, exist_ok=True)
        normalize = self.model.get_vec_normalize_env()
        if normalize is not None:
            tmp = self.best_path / f"best_vecnormalize{TMP_TAG}.pkl"
            normalize.save(str(tmp))
            os.replace(tmp, self.best_path / "best_vecnormalize.pkl")
        tmp = self.best_path / f"best_model{TMP_TAG}.zip"
        self.model.save(tmp)
        os.replace(tmp, self.best_path / "best_model.zip")
        np.save(self.best_path / "best_timesteps.npy", np.array(self.num_timesteps))


def planned_end(model: Any, start: int, total: int) -> tuple[int, int] | None:
    """``(end, chunk)``: the step count ``model.learn`` reaches going from ``start`` to
    ``total`` steps, and the steps it collects at a time. On-policy algorithms collect
    whole rollouts of ``n_steps * n_envs`` steps, off-policy ones ``train_freq`` steps per
    env; ``None`` when ``train_freq`` counts episodes (the end is not known in advance)."""
    if hasattr(model, "n_steps"):  # OnPolicyAlgorithm (PPO, A2C)
        chunk = int(model.n_steps) * int(model.n_envs)
    else:
        freq = getattr(model, "train_freq", None)
        if freq is None or getattr(freq.unit, "value", None) != "step":
            return None
        chunk = int(freq.frequency) * int(model.n_envs)
    return start + max(0, math.ceil((total - start) / chunk)) * chunk, chunk


class StepsProgressBar(ProgressBarCallback):
    """``ProgressBarCallback`` with a plain ``tqdm`` bar on stderr that shows during
    training (see the module docstring). It counts from the steps the model already has
    and ends at the step count the run reaches; when that is not the count asked (whole
    rollouts), one line above the bar says so."""

    def _on_training_start(self) -> None:
        from tqdm import tqdm

        start, asked = int(self.model.num_timesteps), int(self.locals["total_timesteps"])
        plan = planned_end(self.model, start, asked)
        end = asked if plan is None else plan[0]
        if plan is not None and end != asked:
            tqdm.write(f"{asked:,} steps asked, {end:,} run: {type(self.model).__name__} "
                       f"collects {plan[1]:,} steps at a time", file=sys.stderr)
        self.pbar = tqdm(total=end, initial=start, unit="step", dynamic_ncols=True,
                         file=sys.stderr, desc=type(self.model).__name__, mininterval=0.5)

    def _on_step(self) -> bool:
        steps = int(self.model.num_timesteps)
        if steps > self.pbar.total:  # an end counted in episodes: not known in advance
            self.pbar.total = steps
        self.pbar.update(steps - self.pbar.n)
        return True

    def _on_rollout_end(self) -> None:
        if hasattr(self.model, "n_steps"):  # once per on-policy rollout: drawn mid-training
            self.pbar.refresh()
