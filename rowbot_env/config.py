"""Task configuration: one ``default_config()`` dict per task, overridable through
``gym.make(id, **overrides)``, resolved and checked once into :class:`TaskConfig`.

Unknown keys are an error, never silently ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from rowbot_env.model import RobotModel, resolve_theta
from rowbot_env.trajectories import Trajectory, make_trajectory
from rowbot_env.validation import choice, float_vector, positive_float

DYNAMICS_PRESETS: dict[str, tuple[float, float] | None] = {
    # The paper's simulation (sec. IV): no acceleration saturation.
    "paper": None,
    # Slow motor controller: the saturations published with the Pioneer 3-DX model
    # (Martins' model library, MATLAB File Exchange 44850): |u_dot| <= 0.3 m/s^2,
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
        "start_position_std": 0.05,  # [m] spread of the start of h around h_d(0), per axis
        "start_heading_std": 0.1,  # [rad] spread of the start heading around the tangent
        # --- observation ---
        "preview_steps": 5,  # number of future reference points in the observation
        "preview_dt": 0.5,  # [s] spacing of the preview points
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
    start_position_std: float
    start_heading_std: float
    preview_steps: int
    preview_dt: float
    reward_error_scale: float
    reward_effort_weight: float
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def a(self) -> float:
        return self.model.a

    def as_dict(self) -> dict[str, Any]:
        """The whole resolved configuration as one dict of plain values."""
        return {
            "theta": self.model.theta,
            "a": self.model.a,
            "dynamics": self.dynamics,
            "accel_limit": self.model.accel_limit,
            "command_limit": self.command_limit,
            "disturbance": self.model.disturbance,
            "dt": self.dt,
            "substeps": self.model.substeps(self.dt),
            "trajectory": self.trajectory,
            "max_error": self.max_error,
            "start_position_std": self.start_position_std,
            "start_heading_std": self.start_heading_std,
            "preview_steps": self.preview_steps,
            "preview_dt": self.preview_dt,
            "reward_error_scale": self.reward_error_scale,
            "reward_effort_weight": self.reward_effort_weight,
            **self.extra,
        }


def resolve_config(defaults: dict[str, Any], overrides: dict[str, Any]) -> TaskConfig:
    """Merge ``overrides`` into ``defaults`` and check every value.

    Raises ``TypeError`` for an unknown key (listing the valid ones) and ``ValueError``
    for a bad value (naming the key, the value and what is valid).
    """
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
        if accel_limit is not None:
            raise ValueError(
                f"dynamics={dynamics!r} sets accel_limit; pass one of dynamics or accel_limit, "
                f"got both (accel_limit={accel_limit!r})"
            )
        accel_limit = DYNAMICS_PRESETS[dynamics]

    model = RobotModel(
        theta=resolve_theta(cfg["theta"]),
        a=cfg["a"],
        accel_limit=accel_limit,
        disturbance=cfg["disturbance"],
    )
    command_limit = float_vector("command_limit", cfg["command_limit"], 2)
    for i, v in enumerate(command_limit):
        positive_float(f"command_limit[{i}]", v)
    preview_steps = cfg["preview_steps"]
    if isinstance(preview_steps, bool) or not isinstance(preview_steps, int) or preview_steps < 0:
        raise ValueError(f"preview_steps must be an integer >= 0, got {preview_steps!r}")
    max_error = positive_float("max_error", cfg["max_error"])
    dt = positive_float("dt", cfg["dt"])
    if not math.isfinite(dt) or dt > 1.0:
        raise ValueError(f"dt must be a control period in (0, 1] seconds, got {dt!r}")
    known = set(figure_eight_config())
    return TaskConfig(
        model=model,
        trajectory=make_trajectory(cfg["trajectory"], cfg["trajectory_kwargs"]),
        dt=dt,
        command_limit=command_limit,  # type: ignore[arg-type]
        dynamics=dynamics,
        max_error=max_error,
        start_position_std=positive_float("start_position_std", cfg["start_position_std"],
                                          allow_zero=True),
        start_heading_std=positive_float("start_heading_std", cfg["start_heading_std"],
                                         allow_zero=True),
        preview_steps=preview_steps,
        preview_dt=positive_float("preview_dt", cfg["preview_dt"]),
        reward_error_scale=positive_float("reward_error_scale", cfg["reward_error_scale"]),
        reward_effort_weight=positive_float("reward_effort_weight", cfg["reward_effort_weight"],
                                            allow_zero=True),
        extra={k: v for k, v in cfg.items() if k not in known},
    )
