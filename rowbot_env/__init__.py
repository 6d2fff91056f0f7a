"""rowbot-env: Gymnasium environments for trajectory tracking by differential-drive field
robots, on the dynamic model (eq. 1) of the paper "Experimental Comparison of Adaptive
Controllers for Trajectory Tracking in Agricultural Robotics".

Importing this package registers the environment ids (idempotently) and imports neither
torch nor matplotlib.
"""

from rowbot_env.simulation.config import DYNAMICS_PRESETS, TaskConfig, figure_eight_config, resolve_config
from rowbot_env.simulation.core import TrackingCore
from rowbot_env.simulation.dynamics import Integrator, Plant, make_integrator
from rowbot_env.envs.tracking_env import TrackingEnv, episode_steps
from rowbot_env.envs.vector_env import TrackingVectorEnv
from rowbot_env.tasks.figure_eight.figure_eight_env import FigureEightEnv, FigureEightVectorEnv
from rowbot_env.simulation.model import (
    COMMAND_NAMES,
    STATE_NAMES,
    THETA_PRESETS,
    RobotModel,
    resolve_theta,
    theta_from_physical,
)
from rowbot_env.simulation.observation import ObservationLayout
from rowbot_env.tasks.row_crop.row_crop_env import RowCropEnv, RowCropVectorEnv
from rowbot_env.tasks.row_crop.field import CropField
from rowbot_env.identification import LogError, RobotLog, ThetaEstimate, identify, read_log
from rowbot_env.registration import (
    ENV_SPECS,
    FIGURE_EIGHT_ID,
    FIGURE_EIGHT_V1_ID,
    ROW_CROP_ID,
    ROW_CROP_V1_ID,
    register_envs,
)
from rowbot_env.envs.wrapper_pickling import register as register_wrapper_pickling
from rowbot_env.tasks.row_crop.route import RowRoute
from rowbot_env.simulation.trajectories import (
    TRAJECTORIES,
    Circle,
    FigureEight,
    StraightLine,
    Trajectory,
    Waypoints,
    make_trajectory,
)

__version__ = "0.1.0"

register_envs()
register_wrapper_pickling()  # Gymnasium's RescaleAction & co. pickle (envs.wrapper_pickling)

__all__ = [
    "COMMAND_NAMES",
    "DYNAMICS_PRESETS",
    "ENV_SPECS",
    "FIGURE_EIGHT_ID",
    "FIGURE_EIGHT_V1_ID",
    "STATE_NAMES",
    "THETA_PRESETS",
    "TRAJECTORIES",
    "Circle",
    "FigureEight",
    "FigureEightEnv",
    "FigureEightVectorEnv",
    "Integrator",
    "LogError",
    "ObservationLayout",
    "ROW_CROP_ID",
    "ROW_CROP_V1_ID",
    "RowCropEnv",
    "RowCropVectorEnv",
    "RowRoute",
    "CropField",
    "Plant",
    "RobotLog",
    "RobotModel",
    "StraightLine",
    "TaskConfig",
    "ThetaEstimate",
    "TrackingCore",
    "TrackingEnv",
    "TrackingVectorEnv",
    "Trajectory",
    "Waypoints",
    "episode_steps",
    "figure_eight_config",
    "identify",
    "make_integrator",
    "make_trajectory",
    "read_log",
    "register_envs",
    "resolve_config",
    "resolve_theta",
    "theta_from_physical",
]
