"""The environment layer shared by every task: the single tracking environment and the
native vector environment, both on the one simulation core (:mod:`rowbot_env.simulation`).
Each task (:mod:`rowbot_env.tasks`) builds its registered environments on them."""

from rowbot_env.envs.tracking_env import TrackingEnv, episode_steps
from rowbot_env.envs.vector_env import TrackingVectorEnv

__all__ = ["TrackingEnv", "TrackingVectorEnv", "episode_steps"]
