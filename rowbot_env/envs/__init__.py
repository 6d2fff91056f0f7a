"""The environment layer shared by every task: the task object's base
(:class:`TrackingTask`), the single tracking environment and the native vector
environment, both on the one simulation core (:mod:`rowbot_env.simulation`). Each task
(:mod:`rowbot_env.tasks`) is a task object and names it in its registered environments."""

from rowbot_env.envs.tracking_env import TrackingEnv, episode_steps
from rowbot_env.envs.tracking_task import TrackingTask
from rowbot_env.envs.vector_env import TrackingVectorEnv

__all__ = ["TrackingEnv", "TrackingTask", "TrackingVectorEnv", "episode_steps"]
