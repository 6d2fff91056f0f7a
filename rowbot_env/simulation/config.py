"""Task configuration: one ``default_config()`` dict per task, overridable through
``gym.make(id, **overrides)``, resolved and checked once into :class:`TaskConfig`.

Unknown keys are an error, never silently ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from rowbot_env.simulation.model import RobotModel, resolve_theta
from rowbot_env.simulation.randomization import PlantDistribution, plant_distribution
from rowbot_env.simulation.trajectories import (
    Trajectory,
    describe,
    evaluate_checked,
    make_trajectory,
)
from rowbot_env.validation import choice, float_vector, in_range, integer, positive_float

OBSERVATION_FRAMES = ("world", "body")
"""Frames of the observation's vectors (``observation_frame``): ``"world"`` (the -v0
ids: world-frame position error, reference velocity and acceleration, absolute heading)
or ``"body"`` (the -v1 ids: every vector in the robot's body frame, the heading relative
to the reference's direction; invariant to the world's orientation and origin).
:mod:`rowbot_env.simulation.observation` gives both layouts."""
MAX_PREVIEW_STEPS = 1000
"""Most preview points the observation may carry."""
MAX_COMMAND_LIMIT = 1e3
"""Largest command limit [m/s or rad/s] (the action box must stay finite in float32)."""
MAX_EPISODE_STEPS = 10**9
"""Longest episode [control steps]."""
MIN_COMMAND_LIMIT = 1e-6
"""Smallest command limit [m/s or rad/s] (the reward divides the effort by its square)."""
MAX_START_POSITION_STD_M = 100.0
"""[m] widest spread of the start around the reference (issue 19: a huge
``start_position_std`` was accepted and diverged at step 0)."""
MAX_START_HEADING_STD_RAD = math.pi
"""[rad] widest spread of the start heading (pi already covers the circle nearly
uniformly; a larger one only loses the heading's precision)."""

DYNAMICS_PRESETS: dict[str, tuple[float, float] | None] = {
    # The paper's simulation (sec. IV): no acceleration saturation.
    "paper": None,
    # Slow motor controller: the saturations published with the Pioneer 3-DX model
    # (F. N. Martins' model library, MATLAB File Exchange 44850): |u_dot| <= 0.3 m/s^2,
    # |omega_dot| <= 1.745 rad/s^2. Steady tracking of the figure eight by h needs at most
    # about 0.24 m/s^2 and 1.31 rad/s^2 (measured with the true-theta dynamic controller),
    # so the caps bite in the start from rest (the reference starts at 0.36 m/s) and in
    # large corrections, as in the paper's Fig. 8 a-h.
    "slow": (0.3, 1.745),
    # Faster motor controller ("the motor acceleration saturation limit was increased",
    # sec. IV, Fig. 8 i-j): twice the slow limits.
    "fast": (0.6, 3.49),
    # Very slow: half the slow limits. The paper's controllers, with gains tuned on
    # "slow", can lose the reference here from some starts (a stress setting).
    "very_slow": (0.15, 0.8725),
}
"""Acceleration limits ``(u_dot_max [m/s^2], omega_dot_max [rad/s^2])`` by preset name."""


def figure_eight_config() -> dict[str, Any]:
    """Default configuration of ``RowBot/FigureEight-v0`` (every key is a ``gym.make``
    keyword)."""
    return {
        # --- robot (eq. 1) ---
        "theta": "paper",  # 6 floats or a preset name (rowbot_env.THETA_PRESETS)
        "a": 0.10,  # [m] wheel axle to the controlled point h (the paper, sec. IV)
        "dynamics": None,  # None, or a preset of DYNAMICS_PRESETS that sets accel_limit
        "accel_limit": None,  # (u_dot_max [m/s^2], omega_dot_max [rad/s^2]) or None
        "command_limit": (1.0, 3.0),  # (|u_ref| max [m/s], |omega_ref| max [rad/s])
        "disturbance": None,  # constant delta of eq. 3 (5 floats) or None (zero)
        "dt": 0.05,  # [s] control period
        # --- task ---
        "trajectory": "figure_eight",  # a name of rowbot_env.TRAJECTORIES or a Trajectory
        "trajectory_kwargs": {},  # e.g. {"r_e": 0.6, "omega_e": 0.3} (eq. 57)
        "max_error": 1.0,  # [m] tracking error past which the episode terminates
        "episode_steps": None,  # truncation [control steps]; None: two laps, or the route
        # --- domain randomisation, drawn at each reset from the seeded generator ---
        "theta_choices": None,  # None (use theta), or presets / 6-vectors drawn uniformly
        "theta_spread": 0.0,  # relative half-width: theta_i * (1 + U(-s, s)), s in [0, 0.9]
        "dynamics_choices": None,  # None (use dynamics), or DYNAMICS_PRESETS names drawn
        "disturbance_range": None,  # None, or (low, high): delta of eq. 3 ~ U(low, high)
        "start_position_std": 0.05,  # [m] spread of the start of h around h_d(0), per axis
        "start_heading_std": 0.1,  # [rad] spread of the start heading around the tangent
        # --- observation ---
        "preview_steps": 5,  # number of future reference points in the observation
        "preview_dt": 0.5,  # [s] spacing of the preview points
        "observation_frame": "world",  # "world" (the -v0 ids) or "body" (the -v1 ids)
        # --- reward ---
        "reward_error_scale": 0.05,  # [m] e at which the tracking term is 1/e
        "reward_effort_weight": 0.01,  # weight of the normalised command effort
    }


@dataclass(frozen=True)
class TaskConfig:
    """A checked configuration. ``as_dict()`` gives it back as plain values."""

    model: RobotModel
    trajectory: Trajectory
    dt: float
    command_limit: tuple[float, float]
    dynamics: str | None
    max_error: float
    episode_steps: int
    plants: PlantDistribution
    start_position_std: float
    start_heading_std: float
    preview_steps: int
    preview_dt: float
    reward_error_scale: float
    reward_effort_weight: float
    extra: dict[str, Any] = field(default_factory=dict)
    observation_frame: str = "world"

    @property
    def a(self) -> float:
        return self.model.a

    @property
    def substeps(self) -> int:
        """RK4 sub-steps per control period of the nominal robot."""
        return self.model.substeps(self.dt)

    def as_dict(self) -> dict[str, Any]:
        """The whole resolved configuration as one dict of plain values, accepted back by
        ``gym.make(id, **config)`` (the same task)."""
        return {
            "theta": self.model.theta,
            "a": self.model.a,
            "dynamics": self.dynamics,
            "accel_limit": self.model.accel_limit,
            "command_limit": self.command_limit,
            "disturbance": self.model.disturbance,
            "dt": self.dt,
            "trajectory": self.trajectory,
            "trajectory_kwargs": {},
            "max_error": self.max_error,
            "episode_steps": self.episode_steps,
            **self.plants.as_config(),
            "start_position_std": self.start_position_std,
            "start_heading_std": self.start_heading_std,
            "preview_steps": self.preview_steps,
            "preview_dt": self.preview_dt,
            "reward_error_scale": self.reward_error_scale,
            "reward_effort_weight": self.reward_effort_weight,
            "observation_frame": self.observation_frame,
            **self.extra,
        }


def resolve_config(defaults: dict[str, Any], overrides: dict[str, Any]) -> TaskConfig:
    """Merge ``overrides`` into ``defaults`` and check every value.

    Raises ``TypeError`` for an unknown key (listing the valid ones) and ``ValueError``
    for a bad value (naming the key, the value and what is valid).
    """
    if not isinstance(overrides, dict):
        raise TypeError(f"configuration overrides must be a dict, got {overrides!r}")
    unknown = sorted(set(overrides) - set(defaults))
    if unknown:
        raise TypeError(
            f"unknown configuration keyword(s) {unknown}; valid keywords: {sorted(defaults)}"
        )
    cfg = {**defaults, **overrides}

    dynamics = cfg["dynamics"]
    accel_limit = cfg["accel_limit"]
    if dynamics is not None:
        choice("dynamics", dynamics, list(DYNAMICS_PRESETS))
        preset = DYNAMICS_PRESETS[dynamics]
        if accel_limit is not None and (preset is None or tuple(
                float_vector("accel_limit", accel_limit, 2)) != tuple(preset)):
            raise ValueError(
                f"dynamics={dynamics!r} sets accel_limit={preset!r}; pass one of dynamics or "
                f"accel_limit, or both agreeing, got accel_limit={accel_limit!r}")
        accel_limit = DYNAMICS_PRESETS[dynamics]

    model = RobotModel(
        theta=resolve_theta(cfg["theta"]),
        a=cfg["a"],
        accel_limit=accel_limit,
        disturbance=cfg["disturbance"],
    )
    command_limit = float_vector("command_limit", cfg["command_limit"], 2)
    for i, v in enumerate(command_limit):
        if not MIN_COMMAND_LIMIT <= v <= MAX_COMMAND_LIMIT:
            raise ValueError(f"command_limit[{i}] must be in [{MIN_COMMAND_LIMIT:g}, "
                             f"{MAX_COMMAND_LIMIT:g}], got {v!r}")
    preview_steps = integer("preview_steps", cfg["preview_steps"], 0, MAX_PREVIEW_STEPS)
    max_error = positive_float("max_error", cfg["max_error"])
    dt = positive_float("dt", cfg["dt"])
    if not math.isfinite(dt) or dt > 1.0:
        raise ValueError(f"dt must be a control period in (0, 1] seconds, got {dt!r}")
    model.substeps(dt)  # refuses a plant whose RK4 would need unbounded work
    trajectory_kwargs = cfg["trajectory_kwargs"]
    if trajectory_kwargs is not None and not isinstance(trajectory_kwargs, dict):
        raise ValueError(f"trajectory_kwargs must be a dict of keyword arguments, got "
                         f"{trajectory_kwargs!r}")
    trajectory = make_trajectory(cfg["trajectory"], trajectory_kwargs)
    episode_steps = cfg["episode_steps"]
    if episode_steps is None:
        episode_steps = route_steps(trajectory, dt)
        if episode_steps > MAX_EPISODE_STEPS:  # name what the user passed
            raise ValueError(
                f"the episode length derived from trajectory={trajectory!r} and dt={dt!r} "
                f"is {float(episode_steps):.3g} steps, more than {MAX_EPISODE_STEPS}: pass "
                f"episode_steps=, a shorter trajectory or a longer dt")
    episode_steps = integer("episode_steps", episode_steps, 1, MAX_EPISODE_STEPS)
    preview_dt = positive_float("preview_dt", cfg["preview_dt"])
    check_reference(trajectory, episode_steps * dt, preview_steps * preview_dt)
    plants = plant_distribution(
        model, dynamics=dynamics, dt=dt, theta_choices=cfg["theta_choices"],
        theta_spread=cfg["theta_spread"], dynamics_choices=cfg["dynamics_choices"],
        disturbance_range=cfg["disturbance_range"], presets=DYNAMICS_PRESETS)
    known = set(figure_eight_config())
    return TaskConfig(
        model=model,
        trajectory=trajectory,
        dt=dt,
        command_limit=cast("tuple[float, float]", command_limit),  # checked: 2 floats
        dynamics=dynamics,
        max_error=max_error,
        episode_steps=episode_steps,
        plants=plants,
        start_position_std=in_range("start_position_std", cfg["start_position_std"], 0.0,
                                    MAX_START_POSITION_STD_M, " m"),
        start_heading_std=in_range("start_heading_std", cfg["start_heading_std"], 0.0,
                                   MAX_START_HEADING_STD_RAD, " rad"),
        preview_steps=preview_steps,
        preview_dt=preview_dt,
        reward_error_scale=positive_float("reward_error_scale", cfg["reward_error_scale"]),
        reward_effort_weight=positive_float("reward_effort_weight", cfg["reward_effort_weight"],
                                            allow_zero=True),
        extra={k: v for k, v in cfg.items() if k not in known},
        observation_frame=choice("observation_frame", cfg["observation_frame"],
                                 list(OBSERVATION_FRAMES)),
    )


LAPS = 2.0
"""Laps of a periodic trajectory in one episode."""
OPEN_PATH_S = 30.0
"""Episode length [s] of an open path without a duration (e.g. the straight line)."""


def route_steps(trajectory: Trajectory, dt: float, laps: float = LAPS) -> int | float:
    """Control steps of one episode on ``trajectory``: ``laps`` laps of a periodic one,
    the duration of one that ends (``duration_s``, e.g. :class:`rowbot_env.Waypoints`),
    else ``OPEN_PATH_S`` seconds; ``math.inf`` if that is not a finite number."""
    period = trajectory.period_s
    duration = getattr(trajectory, "duration_s", None)
    if period is not None:
        seconds = laps * period
    elif duration is not None:
        seconds = float(duration)
    else:
        seconds = OPEN_PATH_S
    steps = seconds / dt - 1e-9
    return max(1, math.ceil(steps)) if math.isfinite(steps) else math.inf


MAX_REFERENCE_M = 1e5
"""Largest |position| [m], |velocity| [m/s] or |acceleration| [m/s^2] a reference may
have: beyond it the float32 observation loses all precision (and overflows at 3e38)."""


def check_reference(trajectory: Trajectory, seconds: float, horizon: float = 0.0,
                    samples: int = 257) -> None:
    """``ValueError`` naming ``trajectory`` if its reference is non-finite or beyond
    :data:`MAX_REFERENCE_M` at any of ``samples`` times over the episode's ``seconds``, or
    over the episode and the preview ``horizon`` [s] beyond it that the observation's
    preview points reach (issue 19: ``preview_dt=1e40`` on the line gave infinite
    preview points); :class:`rowbot_env.simulation.trajectories.TrajectoryError` if the
    trajectory fails to evaluate or gives other than its 6 values."""
    windows = [np.linspace(0.0, seconds, samples)]
    if horizon > 0.0:
        windows.append(np.linspace(0.0, seconds + horizon, samples))
    for t in windows:
        values = evaluate_checked(trajectory, t)
        worst = np.max(np.abs(values)) if np.all(np.isfinite(values)) else math.inf
        if not worst <= MAX_REFERENCE_M:
            span = (f"the episode's {seconds:.4g} s" if t[-1] == seconds else
                    f"the episode's {seconds:.4g} s and the preview horizon (preview_steps x "
                    f"preview_dt = {horizon:.4g} s) beyond it")
            raise ValueError(f"trajectory {describe(trajectory)} reaches {worst:.3g} (position "
                             f"m, velocity m/s or acceleration m/s^2) within {span}: the "
                             f"reference must stay finite and within {MAX_REFERENCE_M:g}"
                             + ("" if t[-1] == seconds else
                                "; pass a smaller preview_dt or preview_steps"))
