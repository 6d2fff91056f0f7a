"""A logged run of a robot, read and checked for identification (:func:`read_log`).

Log format
----------
A CSV file with a header row naming the columns (any order; other columns are ignored),
one row per sample, SI units:

============= ======= ======================================================
column        unit    what
============= ======= ======================================================
``t``         s       time stamp of the sample (strictly increasing)
``u``         m/s     measured forward speed (body frame, e.g. wheel odometry)
``omega``     rad/s   measured yaw rate
``u_ref``     m/s     forward-speed command sent at ``t``, held until the next row
``omega_ref`` rad/s   yaw-rate command sent at ``t``, held until the next row
``x``         m       (optional) position of the point h, world frame
``y``         m       (optional)
``psi``       rad     (optional) heading
============= ======= ======================================================

The same columns may be given as a mapping of column name to a 1-D array (e.g. a dict
or a pandas DataFrame).

Uneven time stamps: the period is the median step ``h`` of the time stamps. When some
step differs from ``h`` by more than 1 % (:data:`JITTER`), the log is resampled onto
the grid ``t_0 + k h``: the measured columns (``u``, ``omega``, pose) by linear
interpolation, the commands by zero-order hold (the last command sent at or before each
grid time, as the motor controller holds it). A step longer than :data:`MAX_GAP`
periods is a gap (dropped samples) that resampling would paper over: such a log is
refused; split it at the gap.

Refused logs raise :class:`LogError` (a ``ValueError``) whose message names the problem:
a missing column, a value that is not a number, non-finite values, time stamps that do
not increase, a gap, or a log that is too short.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Union

import numpy as np

REQUIRED_COLUMNS: dict[str, str] = {
    "t": "s", "u": "m/s", "omega": "rad/s", "u_ref": "m/s", "omega_ref": "rad/s",
}
"""The columns a log must have: name -> unit."""
POSE_COLUMNS: dict[str, str] = {"x": "m", "y": "m", "psi": "rad"}
"""The optional pose columns: name -> unit (all three or none are used)."""
JITTER = 0.01
"""Largest relative deviation of a time step from the median step without resampling."""
MAX_GAP = 5.0
"""Longest time step, in median periods, that resampling bridges."""
MIN_ROWS = 50
"""Fewest rows of a log."""

LogSource = Union[str, Path, Mapping[str, Any], "RobotLog"]
"""What :func:`read_log` (and :func:`rowbot_env.identify`) accept."""


class LogError(ValueError):
    """A log that cannot be identified from; the message names the problem."""


@dataclass(frozen=True)
class RobotLog:
    """A checked log on a uniform time grid (see the module docstring).

    ``t, u, omega, u_ref, omega_ref`` are 1-D float arrays of one length, ``pose`` is
    ``(n, 3)`` ``[x, y, psi]`` or ``None``; ``period`` [s] is the grid step; ``resampled``
    tells whether the time stamps were uneven; ``source`` names where the log came from.
    """

    t: np.ndarray
    u: np.ndarray
    omega: np.ndarray
    u_ref: np.ndarray
    omega_ref: np.ndarray
    pose: np.ndarray | None
    period: float
    resampled: bool
    source: str

    def __len__(self) -> int:
        return len(self.t)

    @property
    def duration(self) -> float:
        """``t[-1] - t[0]`` [s]."""
        return float(self.t[-1] - self.t[0])


def _csv_columns(path: Path) -> dict[str, np.ndarray]:
    try:
        handle = path.open(newline="")
    except OSError as exc:
        raise LogError(f"cannot read the log {str(path)!r}: {exc.strerror}") from None
    with handle:
        reader = csv.reader(handle)
        header = next(reader, None)
        if header is None:
            raise LogError(f"the log {str(path)!r} is empty: it needs a header row naming "
                           f"the columns {list(REQUIRED_COLUMNS)}")
        names = [h.strip() for h in header]
        wanted = {n: i for i, n in enumerate(names) if n in REQUIRED_COLUMNS or n in POSE_COLUMNS}
        rows: dict[str, list[float]] = {n: [] for n in wanted}
        for line, row in enumerate(reader, start=2):
            if not row or all(not cell.strip() for cell in row):
                continue
            if len(row) < len(names):
                raise LogError(f"{path.name} line {line}: {len(row)} fields, the header has "
                               f"{len(names)}")
            for name, i in wanted.items():
                cell = row[i].strip()
                try:
                    rows[name].append(float(cell))
                except ValueError:
                    raise LogError(f"{path.name} line {line}, column {name!r}: {cell!r} is "
                                   f"not a number") from None
    return {n: np.array(v, dtype=np.float64) for n, v in rows.items()}


def _mapping_columns(log: Mapping[str, Any]) -> dict[str, np.ndarray]:
    out = {}
    for name in (*REQUIRED_COLUMNS, *POSE_COLUMNS):
        if name in log:
            try:
                arr = np.asarray(log[name], dtype=np.float64)
            except (TypeError, ValueError):
                raise LogError(f"column {name!r} must hold numbers") from None
            if arr.ndim != 1:
                raise LogError(f"column {name!r} must be 1-D, got shape {arr.shape}")
            out[name] = arr
    return out


def _regular(t: np.ndarray, columns: dict[str, np.ndarray],
             source: str) -> tuple[np.ndarray, dict[str, np.ndarray], float, bool]:
    steps = np.diff(t)
    if np.any(steps <= 0.0):
        k = int(np.argmax(steps <= 0.0)) + 1
        raise LogError(f"{source}: time stamps must increase; row {k} has t = {t[k]!r} s "
                       f"after t = {t[k - 1]!r} s")
    h = float(np.median(steps))
    if np.max(steps) > MAX_GAP * h:
        k = int(np.argmax(steps)) + 1
        raise LogError(f"{source}: a gap of {steps[k - 1]:.3g} s ({steps[k - 1] / h:.1f} "
                       f"periods of {h:.3g} s) before row {k} (t = {t[k]:.6g} s); "
                       f"resampling bridges at most {MAX_GAP:g} periods: split the log there")
    if np.max(np.abs(steps - h)) <= JITTER * h:
        return t, columns, h, False
    n = int(math.floor((t[-1] - t[0]) / h + 1e-9)) + 1
    grid = t[0] + h * np.arange(n)
    held = np.searchsorted(t, grid + 1e-9 * h, side="right") - 1
    out = {}
    for name, values in columns.items():
        if name in ("u_ref", "omega_ref"):
            out[name] = values[held]
        elif name == "psi":
            out[name] = np.interp(grid, t, np.unwrap(values))
        else:
            out[name] = np.interp(grid, t, values)
    return grid, out, h, True


def read_log(log: LogSource) -> RobotLog:
    """Read and check a log: the path of a CSV file, a mapping of columns, or a
    :class:`RobotLog` (returned as is). Raises :class:`LogError` naming the problem."""
    if isinstance(log, RobotLog):
        return log
    if isinstance(log, (str, Path)):
        source = Path(log).name
        columns = _csv_columns(Path(log))
    elif isinstance(log, Mapping) or hasattr(log, "columns"):
        source = "log"
        columns = _mapping_columns(log)
    else:
        raise LogError(f"a log is the path of a CSV file or a mapping of columns, got "
                       f"{type(log).__name__}")
    missing = [n for n in REQUIRED_COLUMNS if n not in columns]
    if missing:
        need = ", ".join(f"{n} [{u}]" for n, u in REQUIRED_COLUMNS.items())
        raise LogError(f"{source}: missing column(s) {missing}; a log needs the columns "
                       f"{need}")
    lengths = {len(v) for v in columns.values()}
    if len(lengths) != 1:
        raise LogError(f"{source}: the columns have different lengths "
                       f"{ {n: len(v) for n, v in columns.items()} }")
    rows = lengths.pop()
    if rows < MIN_ROWS:
        raise LogError(f"{source}: too short: {rows} rows; a log needs at least {MIN_ROWS}")
    for name, values in columns.items():
        bad = ~np.isfinite(values)
        if bad.any():
            k = int(np.argmax(bad))
            raise LogError(f"{source}: column {name!r} has {int(bad.sum())} non-finite "
                           f"value(s) (NaN or inf), the first in data row {k + 1}: drop or "
                           f"repair those rows")
    pose_names = [n for n in POSE_COLUMNS if n in columns]
    t, columns, h, resampled = _regular(columns.pop("t"), columns, source)
    pose = (np.stack([columns[n] for n in POSE_COLUMNS], axis=-1)
            if len(pose_names) == len(POSE_COLUMNS) else None)
    return RobotLog(t=t, u=columns["u"], omega=columns["omega"], u_ref=columns["u_ref"],
                    omega_ref=columns["omega_ref"], pose=pose, period=h,
                    resampled=resampled, source=source)


def write_log(path: str | Path, t: np.ndarray, u: np.ndarray, omega: np.ndarray,
              u_ref: np.ndarray, omega_ref: np.ndarray, pose: np.ndarray | None = None,
              digits: int = 6) -> None:
    """Write a log in the format of :func:`read_log`, each value with ``digits``
    digits after the decimal point."""
    columns = {"t": t, "u": u, "omega": omega, "u_ref": u_ref, "omega_ref": omega_ref}
    if pose is not None:
        columns.update(x=pose[:, 0], y=pose[:, 1], psi=pose[:, 2])
    data = np.stack([np.asarray(v, dtype=np.float64) for v in columns.values()], axis=-1)
    with Path(path).open("w", newline="") as handle:
        handle.write(",".join(columns) + "\n")
        for row in data:
            handle.write(",".join(f"{v:.{digits}f}" for v in np.round(row, digits) + 0.0) + "\n")
