"""Identification of theta1..theta6 of eq. 1 from a logged run (NumPy only).

``rowbot_env.identify(log)`` fits theta by least squares on the regressor form of eq. 1
(eqs. 25-27) and reports standard errors, intervals and which parameters the log does
not excite; :mod:`rowbot_env.identification.robot_log` documents the log format. The
folder ``data/`` holds a small example log (``example_log_path()``).
"""

from __future__ import annotations

from pathlib import Path

from rowbot_env.identification.robot_log import (
    POSE_COLUMNS,
    REQUIRED_COLUMNS,
    LogError,
    RobotLog,
    read_log,
    write_log,
)
from rowbot_env.identification.theta_from_log import ThetaEstimate, identify


def example_log_path() -> Path:
    """The example log kept with the package: a synthetic excitation run of a robot
    with a hidden theta (made by ``rowbot_scripts.synthetic_log``)."""
    return Path(__file__).resolve().parent / "data" / "excitation_example.csv"


__all__ = ["POSE_COLUMNS", "REQUIRED_COLUMNS", "LogError", "RobotLog", "ThetaEstimate",
           "example_log_path", "identify", "read_log", "write_log"]
