"""The two elementwise back-ends of the reference trajectories.

A trajectory (:mod:`rowbot_env.simulation.trajectories`) writes h_d(t) once against a
namespace ``ops`` passed to it as an argument: :data:`SCALAR` evaluates it on Python
floats (one robot, the single environment's reference rows), :data:`NUMPY` on arrays of
times (the batch's reference table, filled in blocks). Only ``sin`` and ``cos`` differ.
(The model's formulas, eq. 1, the observation and the reward, are scalar functions
compiled for the batch instead: :mod:`rowbot_env.simulation.compiled_batch`.)
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

SCALAR = SimpleNamespace(name="scalar", sin=math.sin, cos=math.cos)
"""Back-end for one robot's reference, on Python floats."""

NUMPY = SimpleNamespace(name="numpy", sin=np.sin, cos=np.cos)
"""Back-end for the references of many steps at once, on 1-D NumPy arrays."""
