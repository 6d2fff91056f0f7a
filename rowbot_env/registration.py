"""Idempotent registration of the environment ids with Gymnasium.

Runs when ``rowbot_env`` is imported, so ``gym.make("rowbot_env:RowBot/FigureEight-v0")``
works in a fresh process (e.g. a ``SubprocVecEnv`` worker). Entry points are strings, so
registering imports no environment module.
"""

from __future__ import annotations

import gymnasium as gym

FIGURE_EIGHT_ID = "RowBot/FigureEight-v0"
ROW_CROP_ID = "RowBot/RowCrop-v0"
FIGURE_EIGHT_V1_ID = "RowBot/FigureEight-v1"
ROW_CROP_V1_ID = "RowBot/RowCrop-v1"
V1_KWARGS: dict[str, dict] = {
    # the observation invariant to the world's orientation and origin (issue 17)
    FIGURE_EIGHT_V1_ID: {"observation_frame": "body"},
    # ... and no field whose rows a wheel would drive on (realities.check_wheel_rows)
    ROW_CROP_V1_ID: {"observation_frame": "body", "wheel_row_clearance": 0.05},
}
"""What the -v1 ids change, as keyword defaults of the same environment classes. -v0
stays registered and unchanged: the shipped agents were trained on its observation."""

ENV_SPECS: dict[str, dict] = {
    FIGURE_EIGHT_ID: {
        "entry_point": "rowbot_env.tasks.figure_eight.figure_eight_env:FigureEightEnv",
        # gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point"): N robots
        # in one batched core (rowbot_env/envs/vector_env.py).
        "vector_entry_point": "rowbot_env.tasks.figure_eight.figure_eight_env:FigureEightVectorEnv",
        # No TimeLimit in the spec: the env truncates itself after its configuration's
        # ``episode_steps``, derived from the trajectory (two laps of eq. 57 at the
        # defaults: 2 * (2 pi / 0.3 s) / 0.05 s = 837.8 -> 838 steps). Gymnasium's
        # ``max_episode_steps=`` (a TimeLimit outside the env) can only shorten that.
    },
    ROW_CROP_ID: {
        "entry_point": "rowbot_env.tasks.row_crop.row_crop_env:RowCropEnv",
        "vector_entry_point": "rowbot_env.tasks.row_crop.row_crop_env:RowCropVectorEnv",
        # Truncation follows the route (its duration plus a margin), as above.
    },
    FIGURE_EIGHT_V1_ID: {
        "entry_point": "rowbot_env.tasks.figure_eight.figure_eight_env:FigureEightEnv",
        "vector_entry_point": "rowbot_env.tasks.figure_eight.figure_eight_env:FigureEightVectorEnv",
        "kwargs": V1_KWARGS[FIGURE_EIGHT_V1_ID],
    },
    ROW_CROP_V1_ID: {
        "entry_point": "rowbot_env.tasks.row_crop.row_crop_env:RowCropEnv",
        "vector_entry_point": "rowbot_env.tasks.row_crop.row_crop_env:RowCropVectorEnv",
        "kwargs": V1_KWARGS[ROW_CROP_V1_ID],
    },
}


# ------------------------------------------------------------------ levels (issue 17)
TOP_SPEED = {"working_speed": 0.8, "row_speed_profile": (0.75, 1.125, 1.125, 0.75)}
"""0.6 m/s at each row end, 0.9 m/s over the middle third of a row: 90 % of the command
limit, not all of it, because at the limit a robot that falls behind the route can never
catch up (on the filling level at 1.0 m/s the lag passed ``max_error`` = 1 m on one seed
of ten)."""
FILL_THETA = (2.6, 0.794667, 0.6, 1.1, 0.6, 0.9)
"""The paper's theta scaled by eq. 2 from 150 kg to 450 kg (realities.theta_at_mass;
tests/test_levels.py checks it): the robot of the paper's theta empty, three times as
heavy full."""
LEVELS: dict[str, dict] = {
    # a sprayer tank of 80 % of the loaded robot (theta1 1.0 -> 0.36, theta3, theta5 to a
    # fifth) and rows driven up to the command limit
    "RowBot/RowCropHeavy-v1": {"mass_full_kg": 150.0, "tank_kg": 120.0, **TOP_SPEED},
    # a bin filling from 150 to 450 kg: the robot starts as the paper's and ends three
    # times as heavy, so the nominal theta (the paper's) is ever more wrong
    "RowBot/RowCropFill-v1": {"theta": FILL_THETA, "mass_full_kg": 450.0, "tank_kg": 300.0,
                              "payload_change": "fills", **TOP_SPEED},
    # RTK correction outages: one every two minutes on average, each a minute long
    "RowBot/RowCropOutage-v1": {"gnss_outage_rate_hz": 1.0 / 120.0, "gnss_outage_s": 60.0},
    # curved rows (issue 17): the default field's 4 rows along one full sine wave of
    # 0.3 m amplitude over their 10 m (virtual_maize_field's sinusoidal rows)
    "RowBot/RowCropCurved-v1": {"field": {"amplitude": 0.3, "wavelength": 10.0}},
}
"""Named levels (docs/levels.md): keyword sets of ``RowBot/RowCrop-v1`` combining the
realities of issue 17 part 2, registered as ids of their own (and ``gym.make(level_id,
**kwargs)`` still overrides any keyword)."""
LEVEL_SPECS: dict[str, dict] = {
    level: {**ENV_SPECS[ROW_CROP_V1_ID], "kwargs": {**V1_KWARGS[ROW_CROP_V1_ID], **kwargs}}
    for level, kwargs in LEVELS.items()}
"""The levels' specs. Kept apart from :data:`ENV_SPECS`, whose every id the suite checks
in full: a level is ``RowBot/RowCrop-v1``'s class with keywords, so tests/test_levels.py
runs the env checkers and a pickle round trip on each level instead."""


def register_envs() -> None:
    """Register every id of :data:`ENV_SPECS` and :data:`LEVEL_SPECS` that is not
    registered yet."""
    for env_id, spec in {**ENV_SPECS, **LEVEL_SPECS}.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, **spec)
