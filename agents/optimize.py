"""Hyperparameter search with Optuna, the RL Baselines3 Zoo way (``rowbot-train --optimize``).

RL Zoo's ``-optimize`` trains each trial and scores it by the mean reward of its own
evaluation env. Here the trial is scored on the fixed **validation plants** of
:mod:`rowbot_agents.plants` by :class:`TrialTrackingEvalCallback` (the
:class:`~rowbot_agents.callbacks.TrackingEvalCallback` of ``rowbot-train`` that also
reports to Optuna and prunes), with :func:`validation_score` as the value to minimise.

What is not written here, and comes from the libraries:

* the hyperparameter samplers: RL Zoo's ``HYPERPARAMS_SAMPLER`` (the same search space as
  ``python -m rl_zoo3.train -optimize``; :func:`trial_hyperparams` converts a stored trial
  with Zoo's ``HYPERPARAMS_CONVERTER``);
* the study, its storage (a journal file for the path ``*.log`` as in RL Zoo, else an RDB
  URL: ``sqlite:///study.db``, ``postgresql://...``, ``mysql+pymysql://...``), the samplers
  and pruners, and the cap on trials over all workers (``MaxTrialsCallback``, as RL Zoo's
  ``--max-total-trials``): Optuna. Workers started on any number of machines with the
  same ``--storage`` and ``--study-name`` join one study; Optuna's storage hands each
  worker its own trial numbers.

Each trial trains with :func:`rowbot_agents.train.train` into
``<log-folder>/<algo>/<task>_<study>_trial<N>`` (``best_model.zip`` is its best
validation), with the training seed ``seed + N * n_envs`` (modulo the training seeds'
range) so that a trial reruns
alike; its folder is stored in the trial's user attribute ``run_dir``.

Usage::

    rowbot-train --algo ppo --optimize --storage logs/study.log --study-name ppo8 \\
        --n-trials 20 -n 200000
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .callbacks import TrackingEvalCallback
from .plants import MAX_TRAINING_SEED

from .train import OPT_PRUNERS as PRUNERS, OPT_SAMPLERS as SAMPLERS


def validation_score(runaways: float, settled_median: float) -> float:
    """One number that orders evaluations as ``rowbot-train`` selects its best model:
    first by the validation plants that ran away, then by the median settled RMS
    tracking error [m] of all of them: ``runaways + m / (1 + m)`` with ``m`` the median
    (``m / (1 + m)`` lies in ``[0, 1)``, so one runaway more always scores worse).
    Lower is better."""
    m = float(settled_median)
    if not math.isfinite(m):
        return float(runaways) + 1.0
    return float(runaways) + m / (1.0 + m)


class TrialTrackingEvalCallback(TrackingEvalCallback):
    """:class:`~rowbot_agents.callbacks.TrackingEvalCallback` that reports each
    evaluation's :func:`validation_score` to an Optuna trial (step: the evaluation's
    number) and stops training when the pruner says so (``is_pruned``), like RL Zoo's
    ``TrialEvalCallback`` does with the mean reward."""

    def __init__(self, *args: Any, trial: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.trial = trial
        self.is_pruned = False

    def _on_step(self) -> bool:
        before = len(self.tracking_runaways)
        result = super()._on_step()
        if len(self.tracking_runaways) == before:
            return result
        score = validation_score(self.tracking_runaways[-1],
                                 float(np.median(self.tracking_settled[-1])))
        self.trial.report(score, len(self.tracking_runaways))
        if self.trial.should_prune():
            self.is_pruned = True
            return False
        return result

    @property
    def best_score(self) -> float:
        """:func:`validation_score` of the best evaluation (``inf`` before any)."""
        if not self.tracking_runaways:
            return math.inf
        return validation_score(*self.best_key)


def storage_of(url: str) -> Any:
    """The Optuna storage of ``url``: a journal file for a path ending in ``.log`` (RL
    Zoo's convention; its folder is created), else the URL itself (an RDB: SQLite,
    PostgreSQL, MySQL)."""
    import optuna

    if not isinstance(url, str) or not url:
        raise ValueError(f"storage must be a journal file path *.log or a database URL, "
                         f"got {url!r}")
    if url.endswith(".log"):
        from optuna.storages.journal import JournalFileBackend

        Path(url).parent.mkdir(parents=True, exist_ok=True)
        return optuna.storages.JournalStorage(JournalFileBackend(url))
    if "://" not in url:
        raise ValueError(f"storage must be a journal file path ending in .log or a database "
                         f"URL such as sqlite:///study.db or postgresql://user@host/db, got "
                         f"{url!r}")
    return url


def _sampler(name: str, seed: int | None, n_startup_trials: int,
             fixed: Mapping[str, Any]) -> Any:
    import optuna

    if name == "tpe":
        base: Any = optuna.samplers.TPESampler(n_startup_trials=n_startup_trials, seed=seed,
                                               multivariate=True)
    elif name == "random":
        base = optuna.samplers.RandomSampler(seed=seed)
    elif name == "cmaes":
        base = optuna.samplers.CmaEsSampler(seed=seed, n_startup_trials=n_startup_trials)
    else:
        raise ValueError(f"sampler must be one of {list(SAMPLERS)}, got {name!r}")
    if not fixed:
        return base
    with warnings.catch_warnings():  # experimental since Optuna 2.4, still so named
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        return optuna.samplers.PartialFixedSampler(dict(fixed), base)


def _pruner(name: str, n_startup_trials: int, n_evaluations: int) -> Any:
    import optuna

    if name == "median":
        return optuna.pruners.MedianPruner(n_startup_trials=n_startup_trials,
                                           n_warmup_steps=n_evaluations // 3)
    if name == "halving":
        return optuna.pruners.SuccessiveHalvingPruner(min_resource=1, reduction_factor=4)
    if name == "none":
        return optuna.pruners.NopPruner()
    raise ValueError(f"pruner must be one of {list(PRUNERS)}, got {name!r}")


def sample_hyperparams(trial: Any, algo: str, n_envs: int) -> dict[str, Any]:
    """RL Zoo's sample of ``algo``'s hyperparameters for ``trial`` (SB3 keywords)."""
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_SAMPLER

    return HYPERPARAMS_SAMPLER[algo](trial, 2, n_envs, {"using_her_replay_buffer": False,
                                                         "her_kwargs": {}})


def trial_hyperparams(trial: Any, algo: str) -> dict[str, Any]:
    """The SB3 keywords of a stored trial (RL Zoo's ``HYPERPARAMS_CONVERTER``, as
    ``rl_zoo3.train --trial-id`` reads them)."""
    from rl_zoo3.hyperparams_opt import HYPERPARAMS_CONVERTER

    return HYPERPARAMS_CONVERTER[algo](dict(trial.params))


def _merged(params: Mapping[str, Any], sampled: Mapping[str, Any]) -> dict[str, Any]:
    """The config's entry with the sampled keywords on top; ``policy_kwargs`` merged key by
    key (the sample's net and activation, the config's ``log_std_init``)."""
    from .train import config_value

    out = {**params, **sampled}
    if "policy_kwargs" in sampled and "policy_kwargs" in params:
        base = config_value("policy_kwargs", params["policy_kwargs"])
        out["policy_kwargs"] = {**dict(base or {}), **dict(sampled["policy_kwargs"])}
    return out


def optimize(algo: str, env_id: str, *, storage: str, study_name: str, n_trials: int | None,
             max_total_trials: int | None = None, conf_file: str | Path | None = None,
             overrides: Mapping[str, Any] | None = None, n_timesteps: int | None = None,
             seed: int = 0, log_folder: str | Path = "logs", n_evaluations: int | None = None,
             sampler: str = "tpe", sampler_seed: int | None = None, pruner: str = "median",
             n_startup_trials: int = 10, fixed_params: Mapping[str, Any] | None = None,
             progress: bool = False, tensorboard: bool = False, torch_threads: int = 1,
             verbose: int = 0) -> Any:
    """Run ``n_trials`` trials of the study ``study_name`` in ``storage`` (created if
    absent, joined if it exists) and return the ``optuna.Study``.

    Arguments:
        algo, env_id, conf_file, overrides, n_timesteps, seed, log_folder, progress,
            tensorboard, torch_threads, verbose: as for :func:`rowbot_agents.train.train`
            (``n_timesteps``: the budget of each trial, default the config's).
        storage: a journal file ``*.log`` or a database URL (:func:`storage_of`).
        study_name: the study's name; workers with the same storage and name share it.
        n_trials: trials this worker runs (RL Zoo's ``--n-trials``); ``None``: as many as
            ``max_total_trials`` lets it.
        max_total_trials: stop this worker once the study holds that many trials
            (complete, running or pruned) over all workers (RL Zoo's ``--max-total-trials``).
        n_evaluations: validations per trial, evenly spaced (default: one per 100 000
            steps, at least 1; RL Zoo's rule); the pruner sees each.
        sampler, sampler_seed, n_startup_trials: Optuna's sampler (``tpe``, ``random``,
            ``cmaes``); ``sampler_seed=None`` draws fresh entropy, so that workers started
            with one command sample different points (a seed makes one worker's sequence
            reproducible).
        pruner: ``median``, ``halving`` or ``none``.
        fixed_params: sampler parameters held fixed (Optuna's ``PartialFixedSampler``;
            the names of RL Zoo's samplers, e.g. ``{"n_steps_pow": 5}``).
    """
    import optuna

    from .train import (CONFIG_DIR, EnvRecipe, algo_class, load_hyperparams, task_slug,
                        train)

    algo_class(algo)  # a clear error for an unknown algorithm
    if n_trials is None and max_total_trials is None:
        raise ValueError("optimize() needs n_trials or max_total_trials (or both)")
    for name, value, low in (("n_trials", 1 if n_trials is None else n_trials, 1),
                             ("n_startup_trials", n_startup_trials, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    if max_total_trials is not None and (isinstance(max_total_trials, bool) or not isinstance(
            max_total_trials, int) or max_total_trials < 1):
        raise ValueError(f"max_total_trials must be an integer >= 1, got {max_total_trials!r}")
    if not isinstance(study_name, str) or not study_name:
        raise ValueError(f"study_name must be a non-empty name, got {study_name!r}")
    conf = Path(conf_file) if conf_file is not None else CONFIG_DIR / f"{algo}.yml"
    params = load_hyperparams(conf, env_id, algo, overrides)
    recipe = EnvRecipe.from_params(env_id, params)
    total = int(n_timesteps if n_timesteps is not None else float(params["n_timesteps"]))
    if total < 1:
        raise ValueError(f"n_timesteps must be >= 1, got {total}")
    n_evals = max(1, total // 100_000) if n_evaluations is None else n_evaluations
    if isinstance(n_evals, bool) or not isinstance(n_evals, int) or not 1 <= n_evals <= total:
        raise ValueError(f"n_evaluations must be an integer from 1 to n_timesteps ({total}), "
                         f"got {n_evaluations!r}")
    span = MAX_TRAINING_SEED - recipe.n_envs
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < span:
        raise ValueError(f"seed must be an integer in [0, {span}), got {seed!r}")
    if fixed_params:  # Optuna's PartialFixedSampler ignores a name no sampler asks for
        probe = optuna.create_study().ask()  # in memory: the names RL Zoo's sampler asks
        sample_hyperparams(probe, algo, recipe.n_envs)
        unknown = sorted(set(fixed_params) - set(probe.params))
        if unknown:
            raise ValueError(f"fixed_params {unknown} are not parameters of RL Zoo's {algo} "
                             f"sampler; its parameters: {sorted(probe.params)}")
    study = optuna.create_study(
        storage=storage_of(storage), study_name=study_name, load_if_exists=True,
        direction="minimize",
        sampler=_sampler(sampler, sampler_seed, n_startup_trials, fixed_params or {}),
        pruner=_pruner(pruner, n_startup_trials, n_evals))
    if study.direction != optuna.study.StudyDirection.MINIMIZE:
        raise ValueError(f"study {study_name!r} in {storage} maximises; rowbot-train "
                         f"--optimize minimises the validation score: choose another name")
    ours = {"algo": algo, "env_id": env_id, "conf_file": str(conf), "n_timesteps": total,
            "objective": "validation_score"}
    theirs = study.user_attrs.get("settings")  # one attribute: written at once by a worker
    if theirs is None:
        study.set_user_attr("settings", ours)
    elif (theirs["algo"], theirs["env_id"]) != (algo, env_id):
        raise ValueError(f"study {study_name!r} in {storage} is of {theirs['algo']} on "
                         f"{theirs['env_id']}, not {algo} on {env_id}: choose another name")

    def objective(trial: optuna.Trial) -> float:
        sampled = sample_hyperparams(trial, algo, recipe.n_envs)
        trial_params = _merged(params, sampled)
        trial_seed = (seed + trial.number * recipe.n_envs) % span
        run_name = f"{study_name}_trial{trial.number}"
        run_dir = Path(log_folder) / algo / f"{task_slug(env_id)}_{run_name}"
        trial.set_user_attr("run_dir", str(run_dir))
        trial.set_user_attr("seed", trial_seed)
        eval_env, n_plants = EnvRecipe.from_params(env_id, trial_params).validation_env()
        evaluation = TrialTrackingEvalCallback(
            eval_env, trial=trial, n_eval_episodes=n_plants,
            eval_freq=max(total // n_evals // recipe.n_envs, 1), log_path=str(run_dir),
            best_model_save_path=str(run_dir), deterministic=True, verbose=verbose, warn=False)
        try:
            train(algo, env_id, conf_file=conf, overrides={**dict(overrides or {}), **{
                k: v for k, v in trial_params.items() if k in sampled}},
                n_timesteps=total, seed=trial_seed, log_folder=log_folder, run_name=run_name,
                eval_freq=0, save_freq=0, resume=False, progress=progress,
                tensorboard=tensorboard, torch_threads=torch_threads, verbose=verbose,
                callbacks=[evaluation])
        except (AssertionError, ValueError) as why:  # as RL Zoo: NaNs of a wild sample
            print(f"rowbot-train: trial {trial.number} pruned ({type(why).__name__}: {why})")
            raise optuna.TrialPruned() from why
        finally:
            eval_env.close()
        if evaluation.is_pruned:
            raise optuna.TrialPruned()
        if not evaluation.tracking_runaways:
            raise RuntimeError(f"trial {trial.number} ran no validation (n_timesteps {total}, "
                               f"n_evaluations {n_evals})")
        trial.set_user_attr("runaways", int(evaluation.best_key[0]))
        trial.set_user_attr("settled_median_m", float(evaluation.best_key[1]))
        return evaluation.best_score

    callbacks = []
    if max_total_trials is not None:  # as RL Zoo: running trials count, so N workers stop at it
        from optuna.trial import TrialState

        states = (TrialState.COMPLETE, TrialState.RUNNING, TrialState.PRUNED)
        if len(study.get_trials(deepcopy=False, states=states)) >= max_total_trials:
            return study
        callbacks.append(optuna.study.MaxTrialsCallback(max_total_trials, states=states))
    study.optimize(objective, n_trials=n_trials, callbacks=callbacks, gc_after_trial=True)
    return study


def best_run(storage: str, study_name: str) -> tuple[Path, dict[str, Any]]:
    """The run folder of the study's best trial (its ``best_model.zip`` and, with
    ``normalize``, ``best_vecnormalize.pkl``) and that trial's SB3 keywords
    (:func:`trial_hyperparams`), to load the model or to train it again at full budget."""
    import optuna

    study = optuna.load_study(storage=storage_of(storage), study_name=study_name)
    trial = study.best_trial
    algo = study.user_attrs["settings"]["algo"]
    return Path(trial.user_attrs["run_dir"]), trial_hyperparams(trial, algo)


def summary(study: Any, top: int = 5) -> str:
    """A few lines about ``study``: its trials by state and the ``top`` best."""
    from optuna.trial import TrialState

    counts = {s.name.lower(): len(study.get_trials(deepcopy=False, states=(s,)))
              for s in TrialState}
    lines = [f"study {study.study_name}: " + ", ".join(f"{n} {k}" for k, n in counts.items() if n)]
    done = sorted((t for t in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))),
                  key=lambda t: t.value)
    for t in done[:top]:
        lines.append(f"  trial {t.number}: score {t.value:.4f} ({t.user_attrs.get('runaways')} "
                     f"runaways, settled median "
                     f"{100 * t.user_attrs.get('settled_median_m', math.nan):.2f} cm) "
                     f"{t.user_attrs.get('run_dir')}")
    return "\n".join(lines)


def fixed_params_of(values: Sequence[str]) -> dict[str, Any]:
    """``--fixed-params KEY:VALUE ...`` as a dict (values read as YAML)."""
    from .train import parse_override

    return dict(parse_override(v) for v in values)
