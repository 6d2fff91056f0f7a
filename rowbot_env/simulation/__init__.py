"""The one simulation core every task and the vector environment share: the robot's model
(eq. 1, eq. 2), its integration, the reference, the tracking observation and reward.
It imports no task, environment or rendering module."""
