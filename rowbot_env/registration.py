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


def register_envs() -> None:
    """Register every id of :data:`ENV_SPECS` that is not registered yet."""
    for env_id, spec in ENV_SPECS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, **spec)
