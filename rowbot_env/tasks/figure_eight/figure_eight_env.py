"""``RowBot/FigureEight-v0`` and ``-v1``: the paper's figure-eight tracking task (eq. 57),
as a single environment on the core's one-robot path and as a native vector
environment, both running the task object
(:class:`rowbot_env.tasks.figure_eight.figure_eight_task.FigureEightTask`)."""

from __future__ import annotations

from rowbot_env.envs.tracking_env import TrackingEnv
from rowbot_env.envs.vector_env import TrackingVectorEnv
from rowbot_env.tasks.figure_eight.figure_eight_task import FigureEightTask


class FigureEightEnv(TrackingEnv):
    """
    ## Description

    A differential-drive field robot (the dynamic model of eq. 1 in the paper, with
    parameters theta1..theta6 of eq. 2) tracks the figure eight of eq. 57,
    ``x_d = r_e sin(2 omega_e t)``, ``y_d = r_e (cos(omega_e t) - 1)`` with r_e = 0.6 m,
    omega_e = 0.3 rad/s, with its point h a distance ``a`` = 0.10 m ahead of the wheel axle.
    The command goes to a motor controller that may saturate the accelerations ("slow" /
    "fast" dynamics, sec. IV of the paper).

    ## Action Space

    ``Box([-u_max, -omega_max], [u_max, omega_max], (2,), float32)``: the velocity commands
    ``[u_ref (m/s), omega_ref (rad/s)]`` of eq. 1, defaults u_max = 1.0 m/s and
    omega_max = 3.0 rad/s (``command_limit``). An out-of-range action is saturated to
    the box, as the motor controller would; ``info["command"]`` holds what was applied.
    A NaN or wrong-shaped action raises ``ValueError``.

    ## Observation Space

    ``Box(-inf, inf, (12 + 2 K,), float32)``, K = ``preview_steps`` (default 5):

    | index | name | unit | meaning |
    |---|---|---|---|
    | 0:2 | `position_error_world` | m | h_d - h, world frame |
    | 2:4 | `heading_cos_sin` | - | cos(psi), sin(psi) |
    | 4:6 | `velocity` | m/s, rad/s | u, omega |
    | 6:8 | `reference_velocity_world` | m/s | dh_d/dt |
    | 8:10 | `reference_acceleration_world` | m/s^2 | d2h_d/dt2 |
    | 10:12 | `last_command` | m/s, rad/s | applied [u_ref, omega_ref] of the last period |
    | 12:12+2K | `preview_body` | m | h_d(t + k preview_dt) - h, k = 1..K, body frame |

    The slices are in ``env.unwrapped.observation_layout``. That is ``-v0``
    (``observation_frame="world"``). ``-v1`` (``observation_frame="body"``) has the same
    size and slices with every vector in the body frame (x forward, y to the left) and
    the heading relative to the reference, so that nothing in it depends on where the
    trajectory lies or how it is turned:

    | index | name | unit | meaning |
    |---|---|---|---|
    | 0:2 | `position_error_body` | m | h_d - h, body frame |
    | 2:4 | `heading_relative_cos_sin` | - | cos, sin of psi - psi_d, psi_d the direction of dh_d/dt ((1, 0) below 1e-6 m/s) |
    | 4:6 | `velocity` | m/s, rad/s | u, omega |
    | 6:8 | `reference_velocity_body` | m/s | dh_d/dt, body frame |
    | 8:10 | `reference_acceleration_body` | m/s^2 | d2h_d/dt2, body frame |
    | 10:12 | `last_command` | m/s, rad/s | as -v0 |
    | 12:12+2K | `preview_body` | m | as -v0 |

    ## Rewards

    ``r = exp(-e / e_s) - w (u_ref^2 / u_max^2 + omega_ref^2 / omega_max^2) / 2`` with
    ``e = |h_d - h|`` [m] after the step, e_s = ``reward_error_scale`` (0.05 m) and
    w = ``reward_effort_weight`` (0.01). It lies in [-w, 1] and is finite everywhere.

    ## Starting State

    h is drawn around h_d(0) with standard deviation ``start_position_std`` (0.05 m) per
    axis, the heading around the reference tangent with ``start_heading_std`` (0.1 rad),
    at rest (u = omega = 0), from the generator seeded by ``reset(seed=...)``.
    ``reset(options={"state": [x, y, psi, u, omega]})`` starts from that exact state.

    ## Episode End

    Terminated when the tracking error exceeds ``max_error`` (1.0 m), or when the state
    diverges (non-finite, or past ``rowbot_env.simulation.core.RUNAWAY_LIMITS``; then
    ``info["diverged"]`` is True and the observation and reward stay finite). Truncated
    after ``episode_steps`` steps (a keyword), by default derived from the trajectory:
    two laps of a periodic one (838 steps at the default dt and omega_e), the duration
    of one that ends (``Waypoints``), 30 s of an open path. Set the length with
    ``episode_steps=``: Gymnasium's ``max_episode_steps=`` adds a ``TimeLimit`` outside
    the environment, which can shorten an episode but not lengthen it.

    ## Arguments

    Every key of :meth:`default_config` is a ``gym.make`` keyword: ``theta`` (6 floats or
    a preset of ``rowbot_env.THETA_PRESETS``), ``a`` [m], ``dt`` [s], ``dynamics``
    (``"paper"``, ``"slow"``, ``"fast"``), ``accel_limit`` ``(u_dot_max, omega_dot_max)``,
    ``command_limit``, ``disturbance`` (delta of eq. 3), ``trajectory`` (name or a
    :class:`rowbot_env.Trajectory`), ``trajectory_kwargs``, ``max_error``,
    ``start_position_std``, ``start_heading_std``, ``preview_steps``, ``preview_dt``,
    ``reward_error_scale``, ``reward_effort_weight``, ``episode_steps``,
    ``observation_frame`` (``"world"``, the -v0 default, or ``"body"``, the -v1
    default); and ``render_mode`` (``"rgb_array"`` or ``"human"``).

    Domain randomisation, drawn at every reset from the generator seeded by
    ``reset(seed=...)`` (after the start): ``theta_choices`` (presets or 6-vectors, one
    drawn uniformly; default the configured ``theta``), ``theta_spread`` (each theta_i
    times ``1 + U(-s, s)``), ``dynamics_choices`` (names of ``DYNAMICS_PRESETS``, one
    drawn), ``disturbance_range`` (``(low, high)`` 5-vectors, delta of eq. 3 uniform in
    between). When any of them is on, ``info["plant"]`` says which ``theta``,
    ``accel_limit`` (``inf``: none) and ``disturbance`` the episode got (a fixed plant
    is ``env.unwrapped.config``'s). Between episodes,
    ``env.unwrapped.configure_plant(theta=..., dynamics=..., start_position_std=...)``
    makes the environment the one ``gym.make`` builds with those keywords, without
    building it.

    ## Version History

    * v1: the observation is invariant to the world's orientation and origin
      (``observation_frame="body"``, issue 17): the position error, reference velocity
      and acceleration in the body frame, the heading relative to the reference's
      direction instead of the absolute cos psi, sin psi; dynamics, reward, episode end
      and info unchanged. A policy learnt on -v0 saw the world frame of the headings it
      was trained at and fails at others. The baselines read both
      (:meth:`rowbot_env.ObservationLayout.frame_fields`); those equivariant to
      rotations give the same episodes on both, eq. 8 (and the controllers built on it)
      is evaluated in the body frame on -v1, where its per-axis saturation acts on the
      forward and lateral errors instead of the world's x and y.
    * v0: initial version; robot parameters are run-time inputs of the core (domain
      randomisation keywords, ``info["plant"]``, ``info["diverged"]``), the episode
      length follows the trajectory (``episode_steps``). Kept registered and unchanged
      (issue 17's decision, docs/learned_agents.md "The -v0 ids and their agents"): the
      -v0 agents were trained on its observation and see only it, and the paper's
      tables were made on it; their -v1 twins (``<name>_v1``) train on -v1.
    """

    task_class = FigureEightTask


class FigureEightVectorEnv(TrackingVectorEnv):
    """``RowBot/FigureEight-v0`` for N robots at once; see :class:`FigureEightEnv` for
    the task, the spaces, the reward and the keywords, and :class:`TrackingVectorEnv` for
    the vector API."""

    task_class = FigureEightTask
