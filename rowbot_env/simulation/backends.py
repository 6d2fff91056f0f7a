"""Elementwise math back-ends for the one simulation core.

The references and the observation are written once, against a small
namespace of elementwise functions. :data:`NUMPY` evaluates them on arrays (a batch of
robots, the vector environment); :data:`SCALAR` evaluates the *same source* on Python
floats, which is several times faster than NumPy for a single robot (NumPy pays about
a microsecond of overhead per call on tiny arrays). There is one copy of every formula:
only the back-end differs. (The integrator of eq. 1 binds its back-ends in
:mod:`rowbot_env.simulation.dynamics`.)
"""

from __future__ import annotations

import math
import types
from collections.abc import Callable
from types import SimpleNamespace
from typing import Any

import numpy as np


def bind(function: Callable, name: str, home: dict[str, Any], **names: Any) -> Callable:
    """A copy of ``function`` whose global ``names`` mean other functions (a back-end:
    ``cos`` as ``np.cos``, say), published as ``name`` in the module namespace ``home``
    (its ``globals()``), so that it pickles by reference. This is how a formula written
    once runs on floats, on arrays and compiled by Numba."""
    bound = types.FunctionType(function.__code__, {**function.__globals__, **names},
                               name, function.__defaults__, function.__closure__)
    bound.__qualname__ = name
    bound.__doc__ = function.__doc__
    home[name] = bound
    return bound


def _clip_scalar(value: float, low: float, high: float) -> float:
    return low if value < low else high if value > high else value


def _cos_sin_scalar(angle: float) -> tuple[float, float]:
    return math.cos(angle), math.sin(angle)


def _cos_sin_array(angle: np.ndarray) -> np.ndarray:
    out = np.empty((2, *np.shape(angle)))
    np.cos(angle, out=out[0])
    np.sin(angle, out=out[1])
    return out


def _constant_array(value: float) -> np.ndarray:
    # A 0-d array: array * 0-d array skips converting a Python float on every operation
    # (about 0.15 us a call); the products are the same float64 numbers.
    return np.asarray(value, dtype=np.float64)


def _clip_array(value: np.ndarray, low: float, high: float) -> np.ndarray:
    # np.clip costs about 1 us more per call than the two ufuncs; same values.
    return np.minimum(np.maximum(value, low), high)


SCALAR = SimpleNamespace(
    name="scalar",
    sin=math.sin,
    cos=math.cos,
    cos_sin=_cos_sin_scalar,
    tanh=math.tanh,
    exp=math.exp,
    sqrt=math.sqrt,
    atan2=math.atan2,
    clip=_clip_scalar,
    constant=float,
)
"""Back-end for one robot held as Python floats."""

NUMPY = SimpleNamespace(
    name="numpy",
    sin=np.sin,
    cos=np.cos,
    cos_sin=_cos_sin_array,  # one (2, n) block: (cos, sin) rows
    tanh=np.tanh,
    exp=np.exp,
    sqrt=np.sqrt,
    atan2=np.arctan2,
    clip=_clip_array,
    constant=_constant_array,
)
"""Back-end for a batch of robots held as 1-D NumPy arrays (one entry per robot)."""
