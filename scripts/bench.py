"""rowbot-bench: how fast rowbot-env runs, against Gymnasium's own environments, in one run.

Measures, in one process:

(a) steps/s of the single environment through ``gym.make`` against ``CartPole-v1``
    through ``gym.make`` (both with Gymnasium's default wrappers), and the import time
    and first step of ``rowbot_env`` in a fresh interpreter;
(b) env-steps/s of the native vector environment (``gym.make_vec(...,
    vectorization_mode="vector_entry_point")``) at N = 1, 64, 1024, 4096 against
    CartPole-v1's native vector environment and against ``SyncVectorEnv`` of our single
    environment at the same N, all three in Gymnasium's default ``NEXT_STEP`` autoreset
    (CartPole's only mode); and ours in ``SAME_STEP`` mode (the one SB3 needs) against
    the same CartPole run; the headline rows draw a different random theta per robot at every
    reset (``theta_spread=0.3``), beside a fixed-theta row;
(b') the row crop against CartPole-v1's native vector env at N = 1024: random actions
    (episodes reset as they end) and driven by ``adaptive_dynamic`` (no resets). The
    driven rows time ``step`` alone: the controller's ``predict`` runs between the timed
    calls (:class:`DrivenRunner`), as the reference's balancing policy does, so the ratio
    is the environments' throughput, not the controller's; then the single row-crop env
    and one whole default-field and curved-field run (those with the controller);
(c) each paper baseline's (and pure pursuit's) ``predict`` on a batch of 1024
    observations and on one observation (if the ``rowbot_baselines`` package is
    importable);
(d) Stable-Baselines3 PPO training steps/s on our task (native vector env through
    :class:`rowbot_agents.sb3_vec.SB3VecEnv` and ``VecMonitor``, without and with the per-env
    info dicts PPO does not read) against the same PPO settings on ``Pendulum-v1``
    (SB3's ``make_vec_env``), CPU, fixed torch threads.

Every rate is the best of ``--repeats`` timed rounds, the rounds of a pair (ours, the
reference) interleaved so that both see the same machine load. Actions are random (drawn
once from the action space and cycled; not in the driven rows); episodes reset as they
end. Prints a Markdown table of absolute rates and ratios and writes it to ``--out`` (default
``results/bench.md``) with the numbers as JSON beside it (``.json``).

Usage: ``rowbot-bench``, ``python -m rowbot_scripts.bench`` or ``python scripts/bench.py``
(``--quick`` for a setting that runs in seconds; ``--help`` for the options).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a file (python scripts/bench.py): the installed module
    import runpy

    runpy.run_module("rowbot_scripts.bench", run_name="__main__", alter_sys=True)
    raise SystemExit(0)

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

import rowbot_env
from rowbot_env import metrics
from .outputs import writable_dir

ENV_ID = rowbot_env.FIGURE_EIGHT_ID
REFERENCE_ID = "CartPole-v1"
PPO_REFERENCE_ID = "Pendulum-v1"
BASELINE_NAMES = ("kinematic", "dynamic", "adaptive_dynamic", "mrac", "pure_pursuit")
TARGETS = {
    "single": ("<= 2x CartPole's step time", lambda r: r <= 2.0),
    "vector_cartpole": (">= 0.3x CartPole vector", lambda r: r >= 0.3),
    "vector_sync": (">= 50x Sync", lambda r: r >= 50.0),
    "ppo": (">= 0.8x Pendulum PPO", lambda r: r >= 0.8),
    "import": ("< 1 s", lambda r: r < 1.0),
    "rowcrop_vector": (">= 0.15x CartPole vector", lambda r: r >= 0.15),
    "rowcrop_single": ("<= 3x CartPole's step time", lambda r: r <= 3.0),
    "rowcrop_field": ("<= 0.3 s CPU", lambda r: r <= 0.3),
    "nmpc_step": ("<= 5 ms median", lambda r: r <= 5.0),
}
ROW_CROP_ID = rowbot_env.ROW_CROP_ID
FIELD_CONTROLLER = "adaptive_dynamic"
"""The baseline that drives the row-crop rows "driven by a baseline" (no resets)."""


@dataclass(frozen=True)
class BenchSettings:
    """What to measure and for how long."""

    quick: bool
    repeats: int
    single_steps: int
    vector_sizes: tuple[int, ...]
    vector_env_steps: int  # env-steps per timed round of a vector env (N * steps)
    sync_env_steps: int  # the same for SyncVectorEnv (slow: fewer)
    predict_batch: int
    predict_calls: int
    ppo_timesteps: int
    ppo_n_envs: int
    ppo_n_steps: int
    ppo_batch_size: int
    ppo_n_epochs: int
    torch_threads: int
    seed: int
    out: str
    skip: tuple[str, ...] = ()


@dataclass
class Row:
    """One measurement: ours against a reference."""

    section: str
    name: str
    n_envs: int | None
    ours: float  # rate [per s]
    reference_name: str | None = None
    reference: float | None = None
    unit: str = "env-steps/s"
    target: str | None = None
    notes: dict[str, Any] = field(default_factory=dict)

    @property
    def ratio(self) -> float | None:
        """Our rate over the reference's (for the single env: our step time over
        CartPole's, as the target is worded)."""
        if self.reference is None or self.reference == 0.0 or self.ours == 0.0:
            return None
        if self.target in ("single", "rowcrop_single"):
            return self.reference / self.ours
        return self.ours / self.reference

    @property
    def met(self) -> bool | None:
        """The target met? (On the ratio, or on the value itself without a reference.)"""
        value = self.ratio if self.reference is not None else self.ours
        if self.target is None or value is None:
            return None
        return bool(TARGETS[self.target][1](value))


# ----------------------------------------------------------------------- timing
def best_rates(runners: Sequence[Callable[[], float]], repeats: int) -> list[float]:
    """Run each runner ``repeats`` times, interleaved; a runner returns its amount of work
    (steps), the rate is work / wall time; returns the best rate of each."""
    best = [0.0] * len(runners)
    for _ in range(repeats):
        for k, run in enumerate(runners):
            start = time.perf_counter()
            work = run()
            elapsed = time.perf_counter() - start
            best[k] = max(best[k], work / elapsed)
    return best


def single_runner(env: gym.Env, steps: int, seed: int) -> Callable[[], float]:
    """Steps ``env`` with random actions, resetting when an episode ends."""
    env.action_space.seed(seed)
    actions = itertools.cycle([env.action_space.sample() for _ in range(64)])
    env.reset(seed=seed)

    def run() -> float:
        step, reset = env.step, env.reset
        for _ in range(steps):
            _, _, terminated, truncated, _ = step(next(actions))
            if terminated or truncated:
                reset()
        return float(steps)

    run()  # warm up (first step checks, reference table)
    return run


def vector_runner(venv: gym.vector.VectorEnv, env_steps: int, seed: int) -> Callable[[], float]:
    """Steps a vector env with random actions (it resets finished envs itself): about
    ``env_steps`` env-steps a round, between 10 and 2000 vector steps."""
    steps = min(2000, max(10, env_steps // venv.num_envs))
    venv.action_space.seed(seed)
    actions = itertools.cycle([venv.action_space.sample() for _ in range(16)])
    venv.reset(seed=seed)

    def run() -> float:
        step = venv.step
        for _ in range(steps):
            step(next(actions))
        return float(steps * venv.num_envs)

    run()
    return run


# ------------------------------------------------------------------ (a) single env
def bench_single(s: BenchSettings) -> list[Row]:
    ours = gym.make(ENV_ID)
    reference = gym.make(REFERENCE_ID)
    rates = best_rates([single_runner(ours, s.single_steps, s.seed),
                        single_runner(reference, s.single_steps, s.seed)], s.repeats)
    ours.close()
    reference.close()
    return [Row("single", "gym.make step", 1, rates[0], f"{REFERENCE_ID} gym.make", rates[1],
                unit="steps/s", target="single",
                notes={"us_per_step": 1e6 / rates[0], "reference_us_per_step": 1e6 / rates[1]})]


IMPORT_PROBE = """
import sys, time, json
t0 = time.perf_counter()
import rowbot_env
t1 = time.perf_counter()
import gymnasium as gym
env = gym.make(rowbot_env.FIGURE_EIGHT_ID)
env.reset(seed=0)
t2 = time.perf_counter()
env.step(env.action_space.sample())
t3 = time.perf_counter()
heavy = [m for m in ("torch", "matplotlib", "stable_baselines3") if m in sys.modules]
venv = gym.make_vec(rowbot_env.FIGURE_EIGHT_ID, num_envs=1024)  # compiles (Numba, in memory)
venv.reset(seed=0)
t4 = time.perf_counter()
venv.step(venv.action_space.sample())
t5 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "make_reset_s": t2 - t1, "first_step_s": t3 - t2,
                  "heavy_modules": heavy, "make_vec_reset_s": t4 - t3,
                  "first_vector_step_s": t5 - t4, "integrator": venv.unwrapped.integrator}))
"""


def bench_import() -> list[Row]:
    """Import time, make + reset and first step of rowbot_env in a fresh interpreter; the
    same for the native vector env at N = 1024 (its first make includes compiling the
    batched RK4 with Numba, in memory: nothing is cached on disk)."""
    out = subprocess.run([sys.executable, "-c", IMPORT_PROBE], capture_output=True,
                         text=True, check=True, cwd=Path(__file__).resolve().parents[1])
    probe = json.loads(out.stdout.strip().splitlines()[-1])
    return [Row("import", "import rowbot_env (fresh process)", None, probe["import_s"],
                unit="s", target="import", notes=probe)]


# -------------------------------------------------------------------- (b) vector
def bench_vector(s: BenchSettings) -> list[Row]:
    rows = []
    for n in s.vector_sizes:
        # A different random theta per robot (the paper's robot +-30 % per component),
        # redrawn at every reset: the parameters are run-time inputs of the core.
        ours = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                            theta_spread=0.3)
        fixed = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point")
        same_step = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point",
                                 autoreset_mode=AutoresetMode.SAME_STEP)
        cartpole = gym.make_vec(REFERENCE_ID, num_envs=n, vectorization_mode="vector_entry_point")
        sync = gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="sync")
        env_steps, sync_steps = s.vector_env_steps, min(s.sync_env_steps, s.vector_env_steps)
        rates = best_rates([vector_runner(ours, env_steps, s.seed),
                            vector_runner(cartpole, env_steps, s.seed),
                            vector_runner(sync, sync_steps, s.seed),
                            vector_runner(same_step, env_steps, s.seed),
                            vector_runner(fixed, env_steps, s.seed)], s.repeats)
        integrator = ours.unwrapped.integrator
        for v in (ours, same_step, cartpole, sync, fixed):
            v.close()
        rows.append(Row("vector", f"native vector env, random theta per robot and reset "
                        f"(integrator {integrator!r})", n, rates[0],
                        f"{REFERENCE_ID} native vector env", rates[1],
                        target="vector_cartpole" if n == 1024 else None,
                        notes={"integrator": integrator}))
        rows.append(Row("vector", "native vector env, fixed theta", n, rates[4],
                        f"{REFERENCE_ID} native vector env", rates[1]))
        rows.append(Row("vector", "native vector env", n, rates[0],
                        "SyncVectorEnv of our single env", rates[2],
                        target="vector_sync" if n == 1024 else None,
                        notes={"sync_vector_steps_per_round":
                               min(2000, max(10, sync_steps // n))}))
        rows.append(Row("vector", "native vector env, SAME_STEP autoreset", n, rates[3],
                        f"{REFERENCE_ID} native vector env", rates[1]))
    return rows


# ------------------------------------------------------------------ (b') row crop
def cartpole_balance(obs: np.ndarray) -> np.ndarray:
    """A CartPole policy that rarely fails (push toward the pole's lean, ahead of its
    rate): the "driven by a baseline" reference, batched ``(N, 4)`` -> ``(N,)``."""
    return (obs[:, 2] + 0.5 * obs[:, 3] > 0.0).astype(np.int64)


class DrivenRunner:
    """Steps a vector env with ``policy``'s actions, ``steps`` a round; a round returns
    its work (env-steps) and leaves in :attr:`spent` the time spent in ``step`` alone
    (the policy's own time is left out)."""

    def __init__(self, venv: gym.vector.VectorEnv, policy: Callable[[np.ndarray], np.ndarray],
                 steps: int, seed: int) -> None:
        self.venv, self.policy, self.steps = venv, policy, steps
        self.obs, _ = venv.reset(seed=seed)
        self.spent = 0.0
        self()  # warm up

    def __call__(self) -> float:
        step, obs, spent = self.venv.step, self.obs, 0.0
        for _ in range(self.steps):
            action = self.policy(obs)
            start = time.perf_counter()
            obs, *_ = step(action)
            spent += time.perf_counter() - start
        self.obs, self.spent = obs, spent
        return float(self.steps * self.venv.num_envs)


def best_step_rates(runners: Sequence[DrivenRunner], repeats: int) -> list[float]:
    """:func:`best_rates` on the time each runner spent in ``step``."""
    best = [0.0] * len(runners)
    for _ in range(repeats):
        for k, run in enumerate(runners):
            work = run()
            best[k] = max(best[k], work / run.spent)
    return best


CURVED_FIELD = {"amplitude": 0.3, "wavelength": 10.0}
"""The curved field of the "curved-field run" row: the default field's rows along one
sine wave (the ``field`` of ``RowBot/RowCropCurved-v1``)."""


def field_run_cpu_s(seed: int, field: dict[str, float] | None = None
                    ) -> tuple[float, int, float]:
    """CPU seconds of one whole run of the single row-crop env on the default field (or
    ``field``, the env's ``field`` keyword) driven by :data:`FIELD_CONTROLLER` (the
    controller included), after a warm-up run; its steps; and the CPU seconds of that
    run spent in the controller's ``predict``."""
    from rowbot_baselines import make

    env = gym.make(ROW_CROP_ID, field=field)
    controller = make(FIELD_CONTROLLER, env)

    def run() -> tuple[int, float]:
        obs, _ = env.reset(seed=seed)
        controller.reset()
        steps, done, in_controller = 0, False, 0.0
        while not done:
            before = time.process_time()
            action, _ = controller.predict(obs, episode_start=np.array([steps == 0]))
            in_controller += time.process_time() - before
            obs, _, terminated, truncated, _ = env.step(action)
            steps += 1
            done = terminated or truncated
        return steps, in_controller

    run()
    start = time.process_time()
    steps, in_controller = run()
    spent = time.process_time() - start
    env.close()
    return spent, steps, in_controller


def bench_row_crop(s: BenchSettings) -> list[Row]:
    """The row crop against CartPole-v1: native vector env at N = 1024 (random actions,
    resets included; and driven by a baseline, no resets), the single env, one whole
    default-field run."""
    from rowbot_baselines import make

    n = 64 if s.quick else 1024
    steps = 10 if s.quick else max(10, s.vector_env_steps // n)
    rows = []
    crop = gym.make_vec(ROW_CROP_ID, num_envs=n, vectorization_mode="vector_entry_point")
    cartpole = gym.make_vec(REFERENCE_ID, num_envs=n, vectorization_mode="vector_entry_point")
    rates = best_rates([vector_runner(crop, n * steps, s.seed),
                        vector_runner(cartpole, n * steps, s.seed)], s.repeats)
    rows.append(Row("rowcrop", "native vector env, random actions (resets)", n, rates[0],
                    f"{REFERENCE_ID} native vector env", rates[1],
                    target="rowcrop_vector" if n == 1024 else None))
    controller = make(FIELD_CONTROLLER, crop)
    rates = best_step_rates([DrivenRunner(crop, lambda o: controller.predict(o)[0], steps, s.seed),
                             DrivenRunner(cartpole, cartpole_balance, steps, s.seed)], s.repeats)
    rows.append(Row("rowcrop", f"native vector env, driven by {FIELD_CONTROLLER} "
                    "(step time only)", n, rates[0],
                    f"{REFERENCE_ID} native vector env, balanced", rates[1],
                    target="rowcrop_vector" if n == 1024 else None))
    crop.close()
    cartpole.close()
    single = gym.make(ROW_CROP_ID)
    reference = gym.make(REFERENCE_ID)
    rates = best_rates([single_runner(single, s.single_steps, s.seed),
                        single_runner(reference, s.single_steps, s.seed)], s.repeats)
    rows.append(Row("rowcrop", "single env, gym.make step", 1, rates[0],
                    f"{REFERENCE_ID} gym.make", rates[1], unit="steps/s",
                    target="rowcrop_single",
                    notes={"us_per_step": 1e6 / rates[0],
                           "reference_us_per_step": 1e6 / rates[1]}))
    if not s.quick:
        cpu, field_steps, in_controller = field_run_cpu_s(s.seed)
        rows.append(Row("rowcrop", f"one default-field run, single env + {FIELD_CONTROLLER}"
                        f" ({field_steps} steps)", 1, cpu, unit="s CPU",
                        target="rowcrop_field",
                        notes={"controller_s_cpu": in_controller,
                               "controller_share": in_controller / cpu}))
        curved, curved_steps, curved_controller = field_run_cpu_s(s.seed, CURVED_FIELD)
        rows.append(Row("rowcrop", f"one curved-field run (field={CURVED_FIELD}), single "
                        f"env + {FIELD_CONTROLLER} ({curved_steps} steps)", 1, curved,
                        unit="s CPU",
                        notes={"controller_s_cpu": curved_controller,
                               "per_step_vs_straight": (curved / curved_steps)
                               / (cpu / field_steps)}))
    return rows


# ------------------------------------------------------------------ (c) baselines
def bench_baselines(s: BenchSettings) -> tuple[list[Row], list[str]]:
    """``predict`` of every baseline on a batch of observations of the vector env."""
    try:
        import rowbot_baselines
    except ImportError as err:
        return [], [f"baselines not importable ({err}): all of {list(BASELINE_NAMES)} missing"]
    venv = gym.make_vec(ENV_ID, num_envs=s.predict_batch, vectorization_mode="vector_entry_point")
    obs, _ = venv.reset(seed=s.seed)
    venv.action_space.seed(s.seed)
    for _ in range(5):
        obs, *_ = venv.step(venv.action_space.sample())
    rows, missing = [], []
    not_start = np.zeros(len(obs), dtype=bool)
    for name in BASELINE_NAMES:
        try:
            controller = rowbot_baselines.make(name, venv)
            controller.predict(obs, episode_start=np.ones(len(obs), dtype=bool))
        except Exception as err:  # noqa: BLE001  (any failure: report it, measure the rest)
            missing.append(f"baseline {name!r} missing or failing: {type(err).__name__}: {err}")
            continue
        def run(controller: Any = controller) -> float:
            for _ in range(s.predict_calls):
                controller.predict(obs, episode_start=not_start, deterministic=True)
            return float(s.predict_calls * len(obs))

        alone = rowbot_baselines.make(name, venv)  # one observation: the float path
        alone.predict(obs[0], episode_start=True)
        calls = 20 * s.predict_calls

        def run_one(controller: Any = alone) -> float:
            for _ in range(calls):
                controller.predict(obs[0], episode_start=False, deterministic=True)
            return float(calls)

        rate, rate_one = best_rates([run, run_one], s.repeats)
        rows.append(Row("baselines", f"{name}.predict", s.predict_batch, rate,
                        unit="observations/s",
                        notes={"us_per_call": 1e6 * len(obs) / rate}))
        rows.append(Row("baselines", f"{name}.predict, one observation", 1, rate_one,
                        unit="calls/s", notes={"us_per_call": 1e6 / rate_one}))
    venv.close()
    return rows, missing


def bench_nmpc(s: BenchSettings) -> tuple[list[Row], list[str]]:
    """The known-model NMPC's step: ``predict`` timed over one figure-eight run with the
    slow preset (838 steps; quick: 100), median and 95th percentile of the wall time and
    median of the thread's CPU time [ms], for the default solver (the Gauss-Newton SQP:
    the target) and for IPOPT (the solver it replaced); with each run's settled and
    whole-run RMS error [cm], which show that the faster solver tracks as well."""
    try:
        import casadi  # noqa: F401
        import rowbot_baselines
    except ImportError as err:
        return [], [f"nmpc not measured ({err}): pip install 'rowbot-env[mpc]'"]
    steps = 100 if s.quick else 838
    rows = []
    for gains in ({}, {"solver": "ipopt"}):
        env = gym.make(ENV_ID, dynamics="slow")
        controller = rowbot_baselines.make("nmpc", env, **gains)
        obs, _ = env.reset(seed=s.seed)
        times, cpu, errors = [], [], []
        for k in range(steps):
            start, start_cpu = time.perf_counter(), time.thread_time()
            action, _ = controller.predict(obs, episode_start=k == 0)
            times.append(time.perf_counter() - start)
            cpu.append(time.thread_time() - start_cpu)
            obs, *_ = env.step(action)
            errors.append(float(np.hypot(*obs[:2])))
        env.close()
        solver = f"{controller.solver_name}, max_iter {controller.max_iter}"
        rows.append(Row("nmpc", f"nmpc.predict ({solver}), figure eight slow, {steps} steps",
                        1, 1e3 * float(np.median(times)), unit="ms/step (median)",
                        target=None if gains else "nmpc_step",
                        notes={"p95_ms": 1e3 * float(np.percentile(times, 95.0)),
                               # the CPU time of the step: what the load does not inflate
                               "cpu_median_ms": 1e3 * float(np.median(cpu)),
                               "solver": solver,
                               "settled_cm": 100 * metrics.settled_rms(errors),
                               "rms_cm": 100 * float(np.sqrt(np.mean(np.square(errors))))}))
    return rows, []


# ---------------------------------------------------------------------- (d) PPO
def ppo_rate(make_env: Callable[[], Any], s: BenchSettings) -> float:
    """Timesteps/s of ``PPO.learn`` (rollouts and updates) on the VecEnv ``make_env()``."""
    from stable_baselines3 import PPO

    env = make_env()
    model = PPO("MlpPolicy", env, n_steps=s.ppo_n_steps, batch_size=s.ppo_batch_size,
                n_epochs=s.ppo_n_epochs, device="cpu", seed=s.seed, verbose=0)
    model.learn(s.ppo_n_envs * s.ppo_n_steps)  # warm up (first rollout, torch init)
    start = time.perf_counter()
    model.learn(s.ppo_timesteps, reset_num_timesteps=False)
    elapsed = time.perf_counter() - start
    steps = model.num_timesteps - s.ppo_n_envs * s.ppo_n_steps
    env.close()
    return steps / elapsed


def bench_ppo(s: BenchSettings) -> list[Row]:
    import torch
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecMonitor

    from rowbot_agents.sb3_vec import make_sb3_vec_env

    torch.set_num_threads(s.torch_threads)

    def ours(keep_info: bool) -> Callable[[], Any]:
        def make() -> Any:
            return VecMonitor(make_sb3_vec_env(ENV_ID, s.ppo_n_envs, keep_info=keep_info))
        return make

    def pendulum() -> Any:
        return make_vec_env(PPO_REFERENCE_ID, n_envs=s.ppo_n_envs, seed=s.seed)

    makers = [ours(False), pendulum, ours(True)]
    best = [0.0] * len(makers)
    for _ in range(max(1, s.repeats // 2)):
        best = [max(b, ppo_rate(make, s)) for b, make in zip(best, makers)]
    settings = {"n_envs": s.ppo_n_envs, "n_steps": s.ppo_n_steps, "batch_size": s.ppo_batch_size,
                "n_epochs": s.ppo_n_epochs, "timesteps": s.ppo_timesteps,
                "torch_threads": s.torch_threads, "policy": "MlpPolicy", "device": "cpu"}
    reference = f"{PPO_REFERENCE_ID} (make_vec_env)"
    return [Row("ppo", "SB3 PPO learn, SB3VecEnv(keep_info=False)", s.ppo_n_envs, best[0],
                reference, best[1], unit="timesteps/s", target="ppo", notes=settings),
            Row("ppo", "SB3 PPO learn, SB3VecEnv(keep_info=True)", s.ppo_n_envs, best[2],
                reference, best[1], unit="timesteps/s", notes=settings)]


# ---------------------------------------------------------------------- report
def machine() -> dict[str, Any]:
    import stable_baselines3

    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f
                        if line.startswith("model name")), cpu)
    except OSError:
        pass
    try:
        import torch

        torch_version = torch.__version__
    except ImportError:
        torch_version = None
    return {"cpu": cpu, "cores": os.cpu_count(), "platform": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__,
            "gymnasium": gym.__version__, "stable_baselines3": stable_baselines3.__version__,
            "torch": torch_version, "rowbot_env": rowbot_env.__version__,
            "load_average": os.getloadavg() if hasattr(os, "getloadavg") else None}


def _fmt(value: float | None) -> str:
    if value is None:
        return "-"
    if value >= 100:
        return f"{value:,.0f}"
    return f"{value:.3g}"


def markdown(rows: Sequence[Row], missing: Sequence[str], info: dict[str, Any],
             s: BenchSettings, command: str) -> str:
    lines = [f"# rowbot-bench ({'quick' if s.quick else 'default'} setting)", "",
             (f"Machine: {info['cpu']}, {info['cores']} cores, {info['platform']}; Python "
              f"{info['python']}, NumPy {info['numpy']}, Gymnasium {info['gymnasium']}, "
              f"SB3 {info['stable_baselines3']}, torch {info['torch']}. Load average at start "
              f"{info['load_average']}, at end {info['load_average_end']}."), "",
             f"Command: `{command}`. Best of {s.repeats} interleaved rounds; random actions.",
             "", ("| section | rowbot-env | N | rate | reference | reference rate | ratio "
                  "| target | met |"), "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        target = TARGETS[r.target][0] if r.target else ""
        met = "" if r.met is None else ("yes" if r.met else "**no**")
        lines.append(f"| {r.section} | {r.name} | {r.n_envs or ''} | {_fmt(r.ours)} {r.unit} | "
                     f"{r.reference_name or ''} | {_fmt(r.reference)} | {_fmt(r.ratio)} | "
                     f"{target} | {met} |")
    lines.append("")
    lines.append("Ratios: ours / reference rate, except the single env: our step time / "
                 "CartPole's (the target is at most 2).")
    single = next((r for r in rows if r.section == "single"), None)
    if single:
        lines.append(f"Single env: {single.notes['us_per_step']:.1f} us per step, CartPole "
                     f"{single.notes['reference_us_per_step']:.1f} us.")
    field_run = next((r for r in rows if r.target == "rowcrop_field"), None)
    if field_run:
        lines.append(f"Default-field run: {field_run.ours:.3f} s CPU, of which "
                     f"{field_run.notes['controller_s_cpu']:.3f} s "
                     f"({100 * field_run.notes['controller_share']:.0f} %) in the "
                     f"controller's predict.")
    curved_run = next((r for r in rows if "per_step_vs_straight" in r.notes), None)
    if curved_run:
        lines.append(f"Curved-field run: {curved_run.ours:.3f} s CPU, "
                     f"{curved_run.notes['per_step_vs_straight']:.2f} x the default "
                     f"field's CPU per step.")
    imp = next((r for r in rows if r.section == "import"), None)
    if imp:
        n = imp.notes
        lines.append(f"Fresh process: import rowbot_env {n['import_s']:.3f} s, make + reset "
                     f"{n['make_reset_s'] * 1e3:.1f} ms, first step {n['first_step_s'] * 1e3:.2f} "
                     f"ms; heavy modules imported: {n['heavy_modules'] or 'none'}. Native vector "
                     f"env, N = 1024: make_vec + reset "
                     f"{n['make_vec_reset_s']:.3f} s (integrator {n['integrator']!r}, "
                     f"compiled in that process), first step "
                     f"{n['first_vector_step_s'] * 1e3:.2f} ms.")
    for r in (r for r in rows if r.section == "nmpc"):
        n = r.notes
        lines.append(f"NMPC {n['solver']}: median step {r.ours:.2f} ms wall, "
                     f"{n['cpu_median_ms']:.2f} ms CPU, p95 {n['p95_ms']:.2f} ms wall; "
                     f"settled error {n['settled_cm']:.5f} cm, whole-run RMS "
                     f"{n['rms_cm']:.3f} cm.")
    for note in missing:
        lines.append(f"Missing: {note}.")
    return "\n".join(lines) + "\n"


MAX_VECTOR_SIZE = 1 << 20
"""The largest vector size ``--sizes`` accepts (1048576 envs)."""


def check_table_path(out: str) -> Path:
    """Check ``--out`` before the run: a Markdown file path (the JSON goes beside it with
    the suffix ``.json``) that is not an existing folder, nor the current folder, nor a
    ``.json`` path (the JSON would overwrite the table); :class:`ValueError` naming it
    otherwise."""
    path = Path(out)
    if out in ("", ".", "..") or path.is_dir() or out.endswith(("/", os.sep)):
        raise ValueError(f"--out {out!r} is a folder; rowbot-bench writes a Markdown file "
                         f"(and a .json file beside it): name a file, e.g. --out "
                         f"{str(path / 'bench.md')!r}")
    if path.suffix == ".json":
        raise ValueError(f"--out {out!r} ends in .json, the name of the JSON file written "
                         f"beside the table: name the Markdown file, e.g. --out "
                         f"{str(path.with_suffix('.md'))!r}")
    for target in (path, path.with_suffix(".json")):
        if target.is_dir():
            raise ValueError(f"--out {out!r}: {str(target)!r} is an existing folder, where "
                             f"rowbot-bench would write a file: name another file")
    return path


def parse_settings(argv: Sequence[str] | None) -> BenchSettings:
    p = argparse.ArgumentParser(prog="rowbot-bench", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="a small setting (seconds)")
    p.add_argument("--repeats", type=int, default=None, help="timed rounds per rate")
    p.add_argument("--sizes", type=int, nargs="+", default=None,
                   help="vector sizes N (default 1 64 1024 4096; quick 1 64)")
    p.add_argument("--ppo-timesteps", type=int, default=None)
    p.add_argument("--torch-threads", type=int, default=1)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--skip", nargs="*", default=[],
                   choices=["single", "import", "vector", "rowcrop", "baselines", "nmpc", "ppo"],
                   help="sections to leave out")
    p.add_argument("--out", default="results/bench.md",
                   help="Markdown table (the JSON goes beside it)")
    a = p.parse_args(argv)
    if a.quick:
        base: dict[str, Any] = {
            "repeats": 2, "single_steps": 500, "vector_sizes": (1, 64), "vector_env_steps": 2000,
            "sync_env_steps": 500, "predict_batch": 1024, "predict_calls": 3,
            "ppo_timesteps": 128, "ppo_n_envs": 2, "ppo_n_steps": 32, "ppo_batch_size": 32,
            "ppo_n_epochs": 1}
    else:
        base = {
            "repeats": 5, "single_steps": 20000, "vector_sizes": (1, 64, 1024, 4096),
            "vector_env_steps": 400_000, "sync_env_steps": 40_000, "predict_batch": 1024,
            "predict_calls": 50, "ppo_timesteps": 8192, "ppo_n_envs": 8, "ppo_n_steps": 256,
            "ppo_batch_size": 256, "ppo_n_epochs": 4}
    if a.repeats is not None:
        if a.repeats < 1:
            p.error("--repeats must be >= 1")
        base["repeats"] = a.repeats
    if a.sizes is not None:
        if not all(1 <= n <= MAX_VECTOR_SIZE for n in a.sizes):
            p.error(f"--sizes must be integers from 1 to {MAX_VECTOR_SIZE} (about 100 bytes "
                    f"of state per env and a batch of every env per step), got "
                    f"{' '.join(map(str, a.sizes))}")
        base["vector_sizes"] = tuple(a.sizes)
    if a.ppo_timesteps is not None:
        if a.ppo_timesteps < 1:
            p.error("--ppo-timesteps must be >= 1")
        base["ppo_timesteps"] = a.ppo_timesteps
    if a.torch_threads < 1:
        p.error("--torch-threads must be >= 1")
    if not 0 <= a.seed < 2**32:
        p.error(f"--seed must be an integer from 0 to 2**32 - 1, got {a.seed}")
    try:  # before the run, not after it (issue 19)
        check_table_path(a.out)
    except ValueError as err:
        p.error(str(err))
    return BenchSettings(quick=a.quick, torch_threads=a.torch_threads, seed=a.seed, out=a.out,
                    skip=tuple(a.skip), **base)


def main(argv: Sequence[str] | None = None) -> int:
    s = parse_settings(argv)
    writable_dir(Path(s.out).parent, given=s.out)  # fail now, not after the whole run
    info = machine()
    rows: list[Row] = []
    missing: list[str] = []
    sections: dict[str, Callable[[], tuple[list[Row], list[str]]]] = {
        "import": lambda: (bench_import(), []),
        "single": lambda: (bench_single(s), []),
        "vector": lambda: (bench_vector(s), []),
        "rowcrop": lambda: (bench_row_crop(s), []),
        "baselines": lambda: bench_baselines(s),
        "nmpc": lambda: bench_nmpc(s),
        "ppo": lambda: (bench_ppo(s), []),
    }
    for name, section in sections.items():
        if name in s.skip:
            continue
        print(f"[rowbot-bench] {name} ...", file=sys.stderr, flush=True)
        found, gone = section()
        rows += found
        missing += gone
    info["load_average_end"] = os.getloadavg() if hasattr(os, "getloadavg") else None
    command = "rowbot-bench " + " ".join(argv if argv is not None else sys.argv[1:])
    table = markdown(rows, missing, info, s, command.strip())
    print(table)
    out = Path(s.out)
    out.write_text(table)
    payload = {"settings": asdict(s), "machine": info, "missing": missing,
               "rows": [{**asdict(r), "ratio": r.ratio, "met": r.met} for r in rows]}
    out.with_suffix(".json").write_text(json.dumps(payload, indent=2, default=str))
    print(f"[rowbot-bench] wrote {out} and {out.with_suffix('.json')}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
