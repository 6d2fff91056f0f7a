"""Single-robot tracking environments on the shared core (:mod:`rowbot_env.simulation.core`)."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rowbot_env.simulation.config import TaskConfig, resolve_config, route_steps
from rowbot_env.simulation.core import (
    RUNAWAY_LIMITS,
    OneRobotCore,
    TrackingCore,
    check_scalar_action,
)
from rowbot_env.rendering.frames import draw_scene

RESET_OPTIONS = ("state",)
"""Keys accepted in ``reset(options=...)``."""


def episode_steps(task: TaskConfig, laps: float = 2.0) -> int | float:
    """Control steps for ``laps`` laps of the task's trajectory (its duration for a path
    that ends, 30 s for an open path): :func:`rowbot_env.simulation.config.route_steps`."""
    return route_steps(task.trajectory, task.dt, laps)


def check_render_mode(render_mode: str | None, valid: list[str]) -> str | None:
    """``render_mode`` if it is ``None`` or one of ``valid``, else ``ValueError``."""
    if render_mode is not None and render_mode not in valid:
        raise ValueError(f"render_mode must be None or one of {valid}, got {render_mode!r}")
    return render_mode


def check_reset_options(options: dict[str, Any] | None, valid: tuple[str, ...]) -> dict[str, Any]:
    """``options`` as a dict, ``ValueError`` for one that is not a dict or has an unknown
    key."""
    if options is not None and not isinstance(options, dict):
        raise ValueError(f"reset options must be None or a dict with keys {list(valid)}, "
                         f"got {options!r}")
    options = dict(options or {})
    unknown = sorted(set(options) - set(valid))
    if unknown:
        raise ValueError(f"reset options {unknown} are unknown; valid options: {list(valid)}")
    if "state" in options and options["state"] is None:  # given, so honoured or refused
        raise ValueError("options['state'] must be the start state [x, y, psi, u, omega] "
                         "(one per env for a vector env); leave the key out for a start "
                         "drawn from the seeded generator, got None")
    return options


def command_space(task: TaskConfig) -> spaces.Box:
    """The action space of one robot: the command box ``[-limit, limit]``."""
    u_max, omega_max = task.command_limit
    return spaces.Box(
        low=np.array([-u_max, -omega_max], dtype=np.float32),
        high=np.array([u_max, omega_max], dtype=np.float32),
        dtype=np.float32,
    )


def render_frame(task: TaskConfig, path: Any, state: Any, target: Any) -> np.ndarray:
    """One ``rgb_array`` frame: the reference path, the travelled ``path`` of h, the robot
    at ``state`` and the current reference point ``target``."""
    period = task.trajectory.period_s
    horizon = period if period is not None else 30.0
    ref_path = task.trajectory.sample(np.linspace(0.0, horizon, 400))[:, 0, :]
    travelled = np.asarray(path, dtype=np.float64).reshape(-1, 2)
    # A diverged robot (non-finite or runaway, rowbot_env.simulation.core.RUNAWAY_LIMITS) is not
    # drawn, nor the points of its path past the limits.
    limit = RUNAWAY_LIMITS["position_m"]
    travelled = travelled[np.all(np.abs(travelled) <= limit, axis=1)]
    if not (np.all(np.abs(np.asarray(state[:2], dtype=np.float64)) <= limit)
            and math.isfinite(state[2])):
        state = None
    everything = np.vstack([ref_path, travelled])
    margin = 0.3
    bounds = (everything[:, 0].min() - margin, everything[:, 0].max() + margin,
              everything[:, 1].min() - margin, everything[:, 1].max() + margin)
    return draw_scene(ref_path, travelled, state, target, task.a, bounds)


class TaskAttributes:
    """The configuration a tracking environment declares (single or vector): baseline
    controllers read ``dt``, ``a``, ``command_limit`` and ``observation_layout``."""

    task: TaskConfig

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.task.dt

    @property
    def a(self) -> float:
        """Distance from the wheel axle to the controlled point h [m]."""
        return self.task.a

    @property
    def command_limit(self) -> tuple[float, float]:
        """Saturation of the commands ``(|u_ref| max [m/s], |omega_ref| max [rad/s])``."""
        return self.task.command_limit

    @property
    def config(self) -> dict[str, Any]:
        """The whole resolved configuration as one dict."""
        return self.task.as_dict()

    @property
    def trajectory(self) -> Any:
        return self.task.trajectory


class TrackingEnv(TaskAttributes, gym.Env[np.ndarray, np.ndarray]):
    """Base class: one differential-drive robot (eq. 1) tracking a reference h_d(t).

    Subclasses give their task's :meth:`default_config`. Every key of it is a keyword of
    ``gym.make``; an unknown keyword raises ``TypeError``.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012  (Gymnasium's convention; instances copy it)
        "render_modes": ["human", "rgb_array"], "render_fps": 20}

    @staticmethod
    def default_config() -> dict[str, Any]:
        raise NotImplementedError

    def __init__(self, render_mode: str | None = None, **config: Any) -> None:
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.task = resolve_config(self.default_config(), config)
        self.core = OneRobotCore(self.task)
        self.metadata = {**self.metadata, "render_fps": max(1, round(1.0 / self.task.dt))}
        self.action_space = command_space(self.task)
        self.observation_layout = self.core.layout
        self.observation_space = self.observation_layout.space()
        self._path: list[tuple[float, float]] = []
        self._window: Any = None

    CONFIGURED_PLANT_KEYWORDS = ("theta", "dynamics", "accel_limit", "disturbance",
                                 "start_position_std", "start_heading_std")
    """The ``gym.make`` keywords :meth:`configure_plant` takes."""

    def configure_plant(self, **keywords: Any) -> None:
        """Make this environment the one ``gym.make(id, **config, **keywords)`` would
        make, without building it: ``keywords`` among :data:`CONFIGURED_PLANT_KEYWORDS`
        (the robot, its motor controller and the start spread), checked as ``gym.make``
        checks them (``TypeError`` for another keyword, ``ValueError`` for a bad value;
        nothing changes then). ``dynamics`` without ``accel_limit`` replaces the
        configured acceleration limit, and the other way round. :attr:`config` and
        :attr:`task` then say the new robot, which runs from the next step (call it
        between episodes: the next ``reset`` draws its start with the new spread); the
        domain randomisation keywords keep their values, and ``info`` carries ``plant``
        exactly when it would in the environment ``gym.make`` builds.
        (:class:`rowbot_agents.plants.RandomPlant` sets its plants through this.)"""
        import dataclasses

        unknown = sorted(set(keywords) - set(self.CONFIGURED_PLANT_KEYWORDS))
        if unknown:
            raise TypeError(f"configure_plant() takes {list(self.CONFIGURED_PLANT_KEYWORDS)}, "
                            f"got {unknown}")
        config = {**self.config, **keywords}
        if "dynamics" in keywords and "accel_limit" not in keywords:
            config["accel_limit"] = None
        elif "accel_limit" in keywords and "dynamics" not in keywords:
            config["dynamics"] = None
        new = resolve_config(self.default_config(), config)
        task = dataclasses.replace(self.task, **{
            name: getattr(new, name) for name in TrackingCore.CONFIGURED_PLANT_FIELDS})
        self.core.configure_plant(task)
        self.task = task

    # --------------------------------------------------------------------- gym API
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        options = check_reset_options(options, RESET_OPTIONS)
        start = options.get("state")
        if start is None:
            start = self.core.initial_state(self.np_random)
        self.core.reset([start])
        if self.task.plants.enabled:
            self.core.write_plant(self.task.plants.sample_block([self.np_random]))
        self._path = [(self.core.state[0], self.core.state[1])]
        if self.render_mode == "human":
            self.render()
        return self.core.observation(), self.core.info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        core = self.core
        core.step(check_scalar_action(action))
        if self.render_mode is not None:
            self._path.append((core.state[0], core.state[1]))
            if self.render_mode == "human":
                self.render()
        return (core.observation(), float(core.reward), bool(core.terminated()),
                core.steps >= self.task.episode_steps, core.info())

    # ------------------------------------------------------------------- rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode= to "
                            "gym.make (valid: 'rgb_array', 'human')")
            return None
        frame = render_frame(self.task, self._path, self.core.state, self.core.reference[:2])
        if self.render_mode == "rgb_array":
            return frame
        import matplotlib.pyplot as plt  # only for human mode

        if self._window is None:
            plt.ion()
            fig, ax = plt.subplots(figsize=(5, 5))
            ax.set_axis_off()
            self._window = (fig, ax.imshow(frame))
        fig, image = self._window
        image.set_data(frame)
        fig.canvas.draw_idle()
        plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._window is not None:
            import matplotlib.pyplot as plt

            plt.close(self._window[0])
            self._window = None
