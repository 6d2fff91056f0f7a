"""Type aliases for annotations (nothing here runs at simulation time).

``FloatArray`` is a float64 NumPy array of any shape. ``Real`` is the type of the values
that the trajectories, written once for both back-ends of :mod:`rowbot_env.simulation.backends`, take and give:
a Python float for one robot (``SCALAR``), a float64 array for a batch (``NUMPY``).
Where one call keeps the kind it is given, use the constrained ``TypeVar`` ``R``
(a float in, a float out; an array in, an array out).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, TypeAlias, TypeVar, Union

import numpy as np
from numpy.typing import NDArray

FloatArray: TypeAlias = NDArray[np.float64]
"""A float64 array of any shape."""

Real: TypeAlias = Union[float, FloatArray]
"""A Python float or a float64 array (elementwise formulas written once for both)."""

R = TypeVar("R", float, FloatArray)
"""A float or a float64 array, the same kind in and out."""


class Backend(Protocol[R]):
    """What a back-end of :mod:`rowbot_env.simulation.backends` gives a trajectory written
    once: elementwise functions on one kind of value (``SCALAR``: ``Backend[float]``,
    ``NUMPY``: ``Backend[FloatArray]``)."""

    name: str
    sin: Callable[[R], R]
    cos: Callable[[R], R]
