"""Argument checks shared by the core, the environments and the baselines: every message
names the argument, what it got and what is valid."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import SupportsFloat, cast

import numpy as np

from rowbot_env._typing import FloatArray


def real_number(name: str, value: object) -> float:
    """Return ``value`` as a float (possibly non-finite), else raise ``ValueError``: a
    string or a bool is not a number here."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        return float(cast(SupportsFloat, value))  # anything else raises TypeError
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None


def positive_float(name: str, value: object, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a finite float > 0 (or >= 0), else raise ``ValueError``
    (a string or a bool is not a number here)."""
    out = real_number(name, value)
    bound_ok = out >= 0.0 if allow_zero else out > 0.0
    if not math.isfinite(out) or not bound_ok:
        valid = "a finite number >= 0" if allow_zero else "a finite number > 0"
        raise ValueError(f"{name} must be {valid}, got {value!r}")
    return out


def integer(name: str, value: object, low: int, high: int) -> int:
    """Return ``value`` as an int in ``[low, high]`` (NumPy integers too, not bools),
    else raise ``ValueError``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    if not low <= int(value) <= high:
        raise ValueError(f"{name} must be an integer in [{low}, {high}], got {value!r}")
    return int(value)


def real_array(name: str, value: object, what: str) -> FloatArray:
    """``value`` as a float64 array if it holds only real numbers (ints, floats; not
    strings, bytes, bools, dicts or objects), else ``ValueError`` saying ``what`` is
    valid."""
    if isinstance(value, (str, bytes, dict)):
        raise ValueError(f"{name} must be {what}, got {value!r}")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {what}, got {value!r}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be {what}, got {value!r}")
    return arr.astype(np.float64, copy=False)


def float_vector(name: str, value: object, length: int) -> tuple[float, ...]:
    """Return ``value`` as a tuple of ``length`` finite floats, else raise ``ValueError``."""
    arr = real_array(name, value, f"{length} finite numbers")
    if arr.shape != (length,):
        raise ValueError(f"{name} must be {length} finite numbers (shape ({length},)), "
                         f"got shape {arr.shape}: {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be {length} finite numbers, got {value!r}")
    return tuple(float(v) for v in arr)


def choice(name: str, value: object, valid: Sequence[str]) -> str:
    """Return ``value`` if it is one of ``valid``, else raise ``ValueError`` listing them."""
    if not isinstance(value, str) or value not in valid:
        raise ValueError(f"{name} must be one of {sorted(valid)}, got {value!r}")
    return value


def in_range(name: str, value: object, low: float, high: float, unit: str = "") -> float:
    """Return ``value`` as a finite float from ``low`` to ``high``, else raise
    ``ValueError`` naming the range (``unit``, e.g. ``" m"``, follows the bounds)."""
    out = real_number(name, value)
    if not low <= out <= high:  # False for NaN
        raise ValueError(f"{name} must be from {low:g} to {high:g}{unit}, got {value!r}")
    return out


def bounded_vector(name: str, value: object, bounds: Sequence[tuple[str, float, str]]
                   ) -> tuple[float, ...]:
    """Return ``value`` as ``len(bounds)`` finite floats, each within ``+- bound`` of its
    ``(component name, bound, unit)``, else raise ``ValueError`` naming the component,
    its value and its bound."""
    out = float_vector(name, value, len(bounds))
    for i, (v, (component, bound, unit)) in enumerate(zip(out, bounds)):
        if not abs(v) <= bound:
            raise ValueError(f"{name}[{i}] ({component}) must be within +-{bound:g}{unit}, "
                             f"got {v!r}")
    return out
