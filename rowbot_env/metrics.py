"""Metrics of one tracking run, from its time series (pure NumPy).

A run of T control periods of length ``dt`` gives, after each step k = 1..T:

* ``time``    t_k = k dt [s],
* ``error``   e_k = |h_d(t_k) - h(t_k)| [m], the distance tracking error
  (``info["tracking_error"]``),
* ``command`` c_k = [u_ref, omega_ref] [m/s, rad/s], the saturated command applied over
  (t_{k-1}, t_k] (``info["command"]``).

The error at t_0 = 0 is set by the start distribution, not by the controller, and is
left out. Integrals use the rectangle rule with the step ``dt``: the sample at t_k stands
for the period (t_{k-1}, t_k] that ends at it, so ``integral f dt ~ dt * sum_k f_k``.
This is exact for the commands (held constant over each period, zero-order hold) and
first-order accurate in ``dt`` for the error.

Every function takes plain sequences or arrays and returns a Python float (or bool);
an empty series raises ``ValueError``.
"""

from __future__ import annotations

import math

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # this module imports only NumPy at run time (not the package)
    from rowbot_env._typing import FloatArray

DEFAULT_TOLERANCE_M = 0.025
"""Half-width of the tolerance band [m]: the nozzle margin of the row-crop task (the
drop-on-demand nozzle array is only slightly wider than the crop row; a few centimetres
of lateral error leave weeds untreated, Utstumo et al. 2018)."""

METRIC_INFO: dict[str, tuple[str, str]] = {
    "rms_error": ("m", "RMS tracking error, sqrt(mean e_k^2)"),
    "max_error": ("m", "maximum tracking error, max e_k"),
    "iae": ("m s", "integral of absolute error, dt sum |e_k|"),
    "ise": ("m^2 s", "integral of squared error, dt sum e_k^2"),
    "itae": ("m s^2", "integral of time-weighted absolute error, dt sum t_k |e_k|"),
    "effort": ("(m/s)^2 s + (rad/s)^2 s",
               "control effort, dt sum (u_ref_k^2 + omega_ref_k^2)"),
    "smoothness": ("m/s + rad/s",
                   "total variation of the commands, sum_k |c_k - c_{k-1}|_1 (k >= 2)"),
    "within_tol": ("-", "fraction of samples with e_k <= tolerance"),
    "settled_rms": ("m", "RMS error over the second half of the run"),
    "failed": ("-", "1 if the run terminated early (error past max_error), else 0"),
}
"""Name -> (unit, formula) of every metric :func:`summarize` returns."""


def _series(values: ArrayLike, name: str, ndim: int = 1) -> FloatArray:
    arr = np.asarray(values, dtype=np.float64)
    if ndim == 1 and arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D series, got shape {arr.shape}")
    if ndim == 2 and (arr.ndim != 2 or arr.shape[1] != 2):
        raise ValueError(f"{name} must have shape (T, 2) ([u_ref, omega_ref] per step), "
                         f"got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name} is empty: a run needs at least one step")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr


def _dt(dt: float) -> float:
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt must be a positive control period [s], got {dt!r}")
    return dt


def rms(error: ArrayLike) -> float:
    """Root mean square ``sqrt((1/T) sum_k e_k^2)`` [m]. With a constant period this is
    the time-RMS ``sqrt((1/D) integral e^2 dt)`` over the run's duration D = T dt."""
    e = _series(error, "error")
    return float(np.sqrt(np.mean(e * e)))


def max_abs(error: ArrayLike) -> float:
    """Maximum ``max_k |e_k|`` [m]."""
    return float(np.max(np.abs(_series(error, "error"))))


def iae(error: ArrayLike, dt: float) -> float:
    """Integral of the absolute error ``integral |e| dt ~ dt sum_k |e_k|`` [m s]."""
    return float(_dt(dt) * np.sum(np.abs(_series(error, "error"))))


def ise(error: ArrayLike, dt: float) -> float:
    """Integral of the squared error ``integral e^2 dt ~ dt sum_k e_k^2`` [m^2 s]."""
    e = _series(error, "error")
    return float(_dt(dt) * np.sum(e * e))


def itae(time: ArrayLike, error: ArrayLike, dt: float) -> float:
    """Integral of the time-weighted absolute error ``integral t |e| dt ~ dt sum_k t_k
    |e_k|`` [m s^2]: late errors weigh more, so it rewards settling."""
    t, e = _series(time, "time"), _series(error, "error")
    if t.shape != e.shape:
        raise ValueError(f"time and error must have the same length, got {t.shape} and {e.shape}")
    return float(_dt(dt) * np.sum(t * np.abs(e)))


def control_effort(command: ArrayLike, dt: float) -> float:
    """Control effort ``integral (u_ref^2 + omega_ref^2) dt = dt sum_k (u_ref_k^2 +
    omega_ref_k^2)`` (exact for commands held over each period). Mixed units: m^2/s for
    the speed part plus rad^2/s for the yaw-rate part, as in the paper's plain sum."""
    c = _series(command, "command", ndim=2)
    return float(_dt(dt) * np.sum(c * c))


def total_variation(command: ArrayLike) -> float:
    """Command smoothness as total variation ``sum_{k=2}^{T} (|u_ref_k - u_ref_{k-1}| +
    |omega_ref_k - omega_ref_{k-1}|)`` [m/s + rad/s]: 0 for constant commands, larger for
    chattering ones. The jump from rest to the first command is not counted (it is the
    same start for every controller). A one-step run has total variation 0."""
    c = _series(command, "command", ndim=2)
    return float(np.sum(np.abs(np.diff(c, axis=0))))


def fraction_within(error: ArrayLike, tolerance: float = DEFAULT_TOLERANCE_M) -> float:
    """Fraction of the run's samples with ``|e_k| <= tolerance`` (default 2.5 cm), i.e. the
    fraction of time inside the band (each sample stands for one period dt)."""
    tol = float(tolerance)
    if not (math.isfinite(tol) and tol >= 0.0):
        raise ValueError(f"tolerance must be a finite distance >= 0 [m], got {tolerance!r}")
    return float(np.mean(np.abs(_series(error, "error")) <= tol))


def settled_rms(error: ArrayLike) -> float:
    """RMS error over the second half of the run, samples ``k > floor(T/2)`` (the last
    ``ceil(T/2)``): what remains once start transients and adaptation have settled."""
    e = _series(error, "error")
    return rms(e[len(e) // 2:])


def summarize(
    time: ArrayLike,
    error: ArrayLike,
    command: ArrayLike,
    dt: float,
    terminated: bool = False,
    tolerance: float = DEFAULT_TOLERANCE_M,
) -> dict[str, float]:
    """Every metric of :data:`METRIC_INFO` for one run, as a dict of floats.

    ``time``, ``error`` and ``command`` are the T samples after each step (see the module
    docstring); ``terminated`` tells whether the run ended early (``failed`` is then 1).
    The metrics of a failed run cover only the time it ran.
    """
    e = _series(error, "error")
    c = _series(command, "command", ndim=2)
    if c.shape[0] != e.shape[0]:
        raise ValueError(f"command and error must have the same length, got {c.shape[0]} "
                         f"and {e.shape[0]}")
    return {
        "rms_error": rms(e),
        "max_error": max_abs(e),
        "iae": iae(e, dt),
        "ise": ise(e, dt),
        "itae": itae(time, e, dt),
        "effort": control_effort(c, dt),
        "smoothness": total_variation(c),
        "within_tol": fraction_within(e, tolerance),
        "settled_rms": settled_rms(e),
        "failed": float(bool(terminated)),
    }


def mean_std(values: ArrayLike) -> tuple[float, float]:
    """Mean and population standard deviation (ddof = 0) of a sample, e.g. one metric over
    seeds; the standard deviation of a single value is 0."""
    v = _series(values, "values")
    return float(np.mean(v)), float(np.std(v))


# --------------------------------------------------------------------- row-crop task
ROWCROP_METRIC_INFO: dict[str, tuple[str, str]] = {
    "weeds_treated": ("-", "fraction of the field's weeds treated at the end, "
                           "weeds_treated / weeds_total (the table shows %)"),
    "weeds_missed": ("weeds", "weeds left untreated at the end, weeds_total - weeds_treated "
                              "(passed without treatment, or never passed)"),
    "weeds_unreached": ("weeds", "weeds the nozzle array never passed while spraying, "
                                 "weeds_total - weeds_passed (a run cut short, or h lagging "
                                 "behind the route when spraying stops at a row's end)"),
    "lateral_rms": ("m", "RMS of the true lateral error to the row centre line over the "
                         "samples inside rows (info row >= 0)"),
    "lateral_p95": ("m", "95th percentile of |lateral error| over the samples inside rows"),
    "crop_damage": ("events", "wheel entries into a crop strip over the run"),
    "completion_time": ("s", "time of the termination at the route's end (field done); NaN "
                             "if the run did not finish"),
    "finished": ("-", "1 if the run ended at the route's end, else 0"),
    "lateral_rms_row{i}": ("m", "RMS lateral error inside row i (NaN if the run never "
                                "drove it)"),
    "row_entry_error": ("m", "mean |lateral error| over the samples of the first metre of "
                             "path (ROW_ENTRY_M) in each row entered from the headland after "
                             "a row (after each headland turn); NaN without such an entry"),
    "hit_rate": ("-", "drop-on-demand spraying: weeds_hit / weeds_passed, the weeds under an "
                      "open nozzle when the array passed them, of those it passed (the table "
                      "shows %); NaN if none was passed"),
    "herbicide_used": ("m^2", "area sprayed by the open nozzles, each nozzle's width times "
                              "the distance travelled while open (info sprayed_area)"),
    "herbicide_saving": ("-", "1 - herbicide_used / the broadcast pass's area (the whole "
                              "array open while h is in a row; the table shows %); NaN "
                              "without a broadcast area"),
}
"""Name -> (unit, formula) of every metric :func:`rowcrop_summary` returns (per-row
entries ``lateral_rms_row0``, ``lateral_rms_row1``, ... for each row of the field)."""


def _rows_series(row: ArrayLike, lateral_error: ArrayLike) -> tuple[NDArray[np.int64], FloatArray]:
    r = _series(row, "row")
    e = _series(lateral_error, "lateral_error")
    if r.shape != e.shape:
        raise ValueError(f"row and lateral_error must have the same length, got {r.shape} "
                         f"and {e.shape}")
    if np.any(r != np.round(r)) or np.any(r < -1):
        raise ValueError("row must hold row indices >= 0 or -1 (headland)")
    return r.astype(np.int64), e


ROW_ENTRY_M = 1.0
"""[m] of path after a row entry over which :func:`row_entry_error` averages."""


def row_entry_error(row: ArrayLike, lateral_error: ArrayLike, position: ArrayLike,
                    distance: float = ROW_ENTRY_M) -> float:
    """Mean |lateral error| [m] over the first ``distance`` [m] after each headland turn:
    the samples from each entry into a row from the headland (a sample in a row after
    one with ``row_k = -1``), once a row has been driven before (the start is not a
    turn), while the sample stays in that row and the path length from the entry
    sample (``position`` ``(T, 2)`` [m], e.g. h of the true state) is at most
    ``distance``. NaN if the run made no such entry."""
    r, e = _rows_series(row, lateral_error)
    p = np.asarray(position, dtype=np.float64)
    if p.shape != (r.size, 2) or not np.all(np.isfinite(p)):
        raise ValueError(f"position must be finite with shape ({r.size}, 2) (x, y per "
                         f"sample), got shape {p.shape}")
    reach = float(distance)
    if not (math.isfinite(reach) and reach > 0.0):
        raise ValueError(f"distance must be a positive length [m], got {distance!r}")
    path = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
    picked: list[float] = []
    driven, entry, start = False, -1, 0.0
    for k in range(r.size):
        if r[k] >= 0 and k > 0 and r[k - 1] < 0 and driven:
            entry, start = int(r[k]), path[k]
        if entry >= 0 and (r[k] != entry or path[k] - start > reach):
            entry = -1
        if entry >= 0:
            picked.append(abs(e[k]))
        driven = driven or r[k] >= 0
    return float(np.mean(picked)) if picked else math.nan


def lateral_per_row(row: ArrayLike, lateral_error: ArrayLike, n_rows: int) -> FloatArray:
    """RMS lateral error [m] inside each of rows ``0..n_rows-1`` ``(n_rows,)``: over the
    samples with ``row_k == i``; NaN for a row without samples (not reached)."""
    r, e = _rows_series(row, lateral_error)
    if isinstance(n_rows, bool) or not isinstance(n_rows, (int, np.integer)) or n_rows < 1:
        raise ValueError(f"n_rows must be an integer >= 1, got {n_rows!r}")
    out = np.full(int(n_rows), np.nan)
    for i in range(int(n_rows)):
        inside = e[r == i]
        if inside.size:
            out[i] = float(np.sqrt(np.mean(inside * inside)))
    return out


def rowcrop_summary(
    row: ArrayLike,
    lateral_error: ArrayLike,
    weeds_total: float,
    weeds_treated: float,
    weeds_passed: float,
    crop_damage: float,
    end_time: float,
    finished: bool,
    n_rows: int,
    *,
    position: ArrayLike | None = None,
    weeds_hit: float | None = None,
    sprayed_area: float | None = None,
    broadcast_area: float | None = None,
) -> dict[str, float]:
    """The row-crop metrics of :data:`ROWCROP_METRIC_INFO` for one run.

    ``row`` and ``lateral_error`` are the T samples after each step (``info["row"]``, -1
    in the headland, and ``info["lateral_error"]`` [m], the true offset from the row
    centre); the counts are those of the last ``info``; ``end_time`` [s] is the time of
    the last sample and ``finished`` whether the run ended at the route's end. The
    lateral statistics cover the samples inside rows only (NaN if there is none); a
    field without weeds has ``weeds_treated`` = 1 (nothing was left). ``position``
    ``(T, 2)`` [m] (h per sample) gives ``row_entry_error`` (:func:`row_entry_error`),
    ``weeds_hit``, ``sprayed_area`` and ``broadcast_area`` (the last ``info``'s) the
    drop-on-demand metrics; each is NaN without its inputs."""
    r, e = _rows_series(row, lateral_error)
    counts = {"weeds_total": weeds_total, "weeds_treated": weeds_treated,
              "weeds_passed": weeds_passed, "crop_damage": crop_damage}
    for name, value in counts.items():
        v = float(value)
        if not (math.isfinite(v) and v >= 0.0):
            raise ValueError(f"{name} must be a count >= 0, got {value!r}")
    if not float(weeds_treated) <= float(weeds_passed) <= float(weeds_total):
        raise ValueError(f"the counts must satisfy weeds_treated <= weeds_passed <= "
                         f"weeds_total, got {weeds_treated!r}, {weeds_passed!r}, "
                         f"{weeds_total!r}")
    end = float(end_time)
    if not (math.isfinite(end) and end >= 0.0):
        raise ValueError(f"end_time must be a time >= 0 [s], got {end_time!r}")
    inside = np.abs(e[r >= 0])
    total = float(weeds_total)
    out = {
        "weeds_treated": float(weeds_treated) / total if total else 1.0,
        "weeds_missed": total - float(weeds_treated),
        "weeds_unreached": total - float(weeds_passed),
        "lateral_rms": float(np.sqrt(np.mean(inside * inside))) if inside.size else math.nan,
        "lateral_p95": float(np.percentile(inside, 95.0)) if inside.size else math.nan,
        "crop_damage": float(crop_damage),
        "completion_time": end if finished else math.nan,
        "finished": float(bool(finished)),
    }
    out.update(spray_summary(weeds_passed, weeds_hit, sprayed_area, broadcast_area))
    out["row_entry_error"] = (row_entry_error(r, e, position) if position is not None
                              else math.nan)
    for i, value in enumerate(lateral_per_row(r, e, n_rows)):
        out[f"lateral_rms_row{i}"] = float(value)
    return out


def spray_summary(weeds_passed: float, weeds_hit: float | None, sprayed_area: float | None,
                  broadcast_area: float | None) -> dict[str, float]:
    """``hit_rate``, ``herbicide_used`` and ``herbicide_saving`` of
    :data:`ROWCROP_METRIC_INFO` from the last ``info``'s counts (NaN for those whose
    inputs are None)."""
    values = {"weeds_hit": weeds_hit, "sprayed_area": sprayed_area,
              "broadcast_area": broadcast_area}
    for name, value in values.items():
        if value is not None and not (math.isfinite(float(value)) and float(value) >= 0.0):
            raise ValueError(f"{name} must be a number >= 0, got {value!r}")
    if weeds_hit is not None and float(weeds_hit) > float(weeds_passed):
        raise ValueError(f"weeds_hit must be at most weeds_passed = {weeds_passed!r}, got "
                         f"{weeds_hit!r}")
    passed = float(weeds_passed)
    used = math.nan if sprayed_area is None else float(sprayed_area)
    broadcast = math.nan if broadcast_area is None else float(broadcast_area)
    return {
        "hit_rate": (float(weeds_hit) / passed if weeds_hit is not None and passed
                     else math.nan),
        "herbicide_used": used,
        "herbicide_saving": 1.0 - used / broadcast if broadcast > 0.0 else math.nan,
    }


def nan_mean_std(values: ArrayLike) -> tuple[float, float]:
    """Mean and population standard deviation over the finite values (e.g. the completion
    time of the runs that finished); ``(nan, nan)`` if there is none."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size == 0:
        raise ValueError("values is empty: a run needs at least one step")
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan
    return float(np.mean(v)), float(np.std(v))
