"""Synthetic robot logs for identification (:func:`rowbot_env.identify`): a simulated
robot with a hidden theta, logged as a real one would be.

The plant is ``gym.make("RowBot/FigureEight-v0", theta=HIDDEN_THETA, dt=SIM_PERIOD)``:
eq. 1 with :data:`HIDDEN_THETA` and no acceleration saturation (identification needs the
part of a run where eq. 1 holds), stepped every :data:`SIM_PERIOD` seconds. What the log
sees:

* commands are sent every :data:`LOG_PERIOD` (50 Hz) and reach the motors
  :data:`COMMAND_DELAY` = 20 ms later (held in between);
* ``u`` and ``omega`` come from wheel encoders: each wheel's travel (``u +- omega d/2``,
  track ``d`` = :data:`TRACK_M`) is counted in whole ticks of a :data:`TICKS_PER_REV`
  encoder on a wheel of radius :data:`WHEEL_RADIUS_M`, and the speed over a log period is
  the count difference (quantisation 0.031 m/s and 0.031 rad/s at 50 Hz; a mean over
  the period, so also half a period late); then Gaussian noise of 1 % of each
  velocity's RMS over the run (:data:`VELOCITY_NOISE`) is added;
* the pose ``x, y, psi`` (of the point h) is logged as simulated.

Two routes:

* ``excitation`` (:func:`excitation_commands`): an open-loop schedule designed to excite
  every column of eq. 25: segments of 1-2.5 s, each a straight run, a turn or a spin in
  place, with speeds drawn in [-0.3, 0.8] m/s (reversing too) and yaw rates up to
  2 rad/s, so that ``u_dot, omega_dot`` (steps), ``omega^2`` (spins and turns at any
  speed) and ``u omega`` (the same turn rate at different speeds) vary independently;
* ``figure_eight``: the paper's figure eight (eq. 57) tracked in closed loop on
  ``gym.make("RowBot/FigureEight-v0", theta=HIDDEN_THETA)`` by the dynamic controller
  with the paper's theta_hat_0. The speed stays near the reference's, so ``u omega``
  follows ``omega``: theta5 is not excited (the issue's eigenvalue ratio of eq. 35).

Usage: ``rowbot-synthetic-log {excitation,figure_eight} OUT.csv [--duration S]
[--seed N]``. The repository's example log
(:func:`rowbot_env.identification.example_log_path`) is :func:`example_log`.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

import rowbot_env
from rowbot_env.identification import write_log

HIDDEN_THETA: tuple[float, ...] = (0.85, 0.33, 0.12, 1.05, 0.16, 0.95)
"""The plant's theta1..theta6 (units of ``rowbot_env.THETA_PRESETS``); near the paper's
simulated robot, none of its values."""
SIM_PERIOD = 0.01
"""[s] simulation step (the command delay is two of them)."""
LOG_PERIOD = 0.02
"""[s] period of the commands and of the log rows (50 Hz)."""
COMMAND_DELAY = 0.02
"""[s] from sending a command to the motors applying it."""
WHEEL_RADIUS_M = 0.2
TRACK_M = 1.0
"""[m] distance between the wheels (the paper's robot, sec. IV: d = 1.0 m)."""
TICKS_PER_REV = 2048
VELOCITY_NOISE = 0.01
"""Standard deviation of the velocity noise, relative to each velocity's RMS."""
EXAMPLE_ROWS = 600
"""Rows of the example log kept with the package (12 s)."""
EXAMPLE_SEED = 7


def excitation_commands(duration: float, rng: np.random.Generator) -> np.ndarray:
    """The excitation schedule ``(n, 2)`` ``[u_ref, omega_ref]`` at :data:`LOG_PERIOD`."""
    n = int(round(duration / LOG_PERIOD))
    out = np.zeros((n, 2))
    k = int(round(0.5 / LOG_PERIOD))  # half a second at rest first
    while k < n:
        length = int(round(rng.uniform(1.0, 2.5) / LOG_PERIOD))
        kind = rng.choice(3, p=[0.25, 0.5, 0.25])
        if kind == 0:  # straight
            cmd = (rng.uniform(-0.3, 0.8), 0.0)
        elif kind == 1:  # turn
            cmd = (rng.uniform(-0.3, 0.8), rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 1.5))
        else:  # spin in place
            cmd = (0.0, rng.choice([-1.0, 1.0]) * rng.uniform(0.8, 2.0))
        out[k:k + length] = cmd
        k += length
    return out


class _Encoders:
    """Wheel encoders: counts of the wheels' travel, read every log period."""

    def __init__(self) -> None:
        self.travel = np.zeros(2)  # right, left [m]
        self.tick = 2.0 * math.pi * WHEEL_RADIUS_M / TICKS_PER_REV
        self.last_counts = np.zeros(2)

    def advance(self, u0: float, w0: float, u1: float, w1: float, dt: float) -> None:
        """Wheel travel over one simulation step (trapezoid of the wheel speeds)."""
        half = 0.5 * TRACK_M
        self.travel += 0.5 * dt * np.array([u0 + u1 + half * (w0 + w1),
                                            u0 + u1 - half * (w0 + w1)])

    def read(self, period: float) -> tuple[float, float]:
        counts = np.floor(self.travel / self.tick)
        right, left = (counts - self.last_counts) * self.tick / period
        self.last_counts = counts
        return 0.5 * (right + left), (right - left) / TRACK_M


def make_plant(theta: Sequence[float], duration: float, **config: Any) -> Any:
    """``RowBot/FigureEight-v0`` with ``theta``, stepped every :data:`SIM_PERIOD`."""
    import gymnasium as gym

    return gym.make(rowbot_env.FIGURE_EIGHT_ID, theta=tuple(theta), dt=SIM_PERIOD,
                    episode_steps=int(round(duration / SIM_PERIOD)) + 10, **config)


def simulate(env: Any, duration: float, seed: int,
             command: Callable[[int, np.ndarray], np.ndarray]) -> dict[str, np.ndarray]:
    """Run ``env`` (from :func:`make_plant`) for ``duration`` seconds, sending
    ``command(k, obs)`` at each log row ``k``, and log it as the module docstring says.
    Returns the log's columns."""
    rng = np.random.default_rng(seed)
    n = int(round(duration / LOG_PERIOD))
    per_log = int(round(LOG_PERIOD / SIM_PERIOD))
    delay = int(round(COMMAND_DELAY / SIM_PERIOD))
    obs, _ = env.reset(seed=seed)
    core = env.unwrapped.core
    state = np.array(core.state, dtype=np.float64)
    encoders = _Encoders()
    sent = np.zeros((n, 2))
    meas = np.zeros((n, 2))
    truth = np.zeros((n, 5))
    pending = [np.zeros(2, dtype=np.float32)] * delay  # commands on their way to the motors
    for k in range(n):
        if k:
            meas[k] = encoders.read(LOG_PERIOD)
        truth[k] = state
        sent[k] = command(k, obs)
        for _ in range(per_log):
            pending.append(sent[k].astype(np.float32))
            before = state
            obs, _, terminated, truncated, _ = env.step(pending.pop(0))
            if terminated or truncated:
                raise RuntimeError(f"the run ended at t = {k * LOG_PERIOD:g} s")
            state = np.array(core.state, dtype=np.float64)
            encoders.advance(before[3], before[4], state[3], state[4], SIM_PERIOD)
    scale = np.sqrt(np.mean(truth[:, 3:] ** 2, axis=0))
    meas += VELOCITY_NOISE * scale * rng.standard_normal(meas.shape)
    return {"t": LOG_PERIOD * np.arange(n), "u": meas[:, 0], "omega": meas[:, 1],
            "u_ref": sent[:, 0], "omega_ref": sent[:, 1], "x": truth[:, 0],
            "y": truth[:, 1], "psi": truth[:, 2]}


def excitation_log(duration: float = 120.0, seed: int = 0,
                   theta: Sequence[float] = HIDDEN_THETA) -> dict[str, np.ndarray]:
    """The excitation route's log (columns of the log format). The env's reference is
    not tracked (open loop): its tracking error never ends the run."""
    schedule = excitation_commands(duration, np.random.default_rng([seed, 1]))
    env = make_plant(theta, duration, max_error=1e5, start_position_std=0.0,
                     start_heading_std=0.0)
    try:
        return simulate(env, duration, seed, lambda k, obs: schedule[k])
    finally:
        env.close()


def figure_eight_log(duration: float = 120.0, seed: int = 0,
                     theta: Sequence[float] = HIDDEN_THETA) -> dict[str, np.ndarray]:
    """The figure eight's log, tracked by the dynamic controller with theta_hat_0."""
    import rowbot_baselines

    env = make_plant(theta, duration)
    controller = rowbot_baselines.make("dynamic", env)

    def act(k: int, obs: np.ndarray) -> np.ndarray:
        action, _ = controller.predict(obs, episode_start=k == 0)
        return np.asarray(action, dtype=np.float64)

    try:
        return simulate(env, duration, seed, act)
    finally:
        env.close()


def example_log() -> dict[str, np.ndarray]:
    """The example log kept with the package (:data:`EXAMPLE_ROWS` rows)."""
    return excitation_log(duration=EXAMPLE_ROWS * LOG_PERIOD, seed=EXAMPLE_SEED)


def save(columns: dict[str, np.ndarray], path: str | Path) -> None:
    pose = np.stack([columns["x"], columns["y"], columns["psi"]], axis=-1)
    write_log(path, columns["t"], columns["u"], columns["omega"], columns["u_ref"],
              columns["omega_ref"], pose)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="rowbot-synthetic-log", description=__doc__.split(
        "\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("route", choices=["excitation", "figure_eight", "example"])
    parser.add_argument("out", help="the CSV file to write")
    parser.add_argument("--duration", type=float, default=120.0, help="[s] (default 120)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.route == "example":
        columns = example_log()
    elif args.route == "excitation":
        columns = excitation_log(args.duration, args.seed)
    else:
        columns = figure_eight_log(args.duration, args.seed)
    save(columns, args.out)
    print(f"wrote {len(columns['t'])} rows to {args.out} (hidden theta {HIDDEN_THETA})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
