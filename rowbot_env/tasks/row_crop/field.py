"""A row-crop field: parallel crop rows with a headland at each end.

Two frames are used:

* the **world frame** (x, y) of the environments [m];
* the **field frame** (along, lateral) [m]: origin at the start of row 0, ``along`` in the
  driving direction of the rows (start to end), ``lateral`` to the left of it. Row ``i``
  is the segment ``along in [0, length]`` at ``lateral = offsets[i]``.

A **curved field** (``curve``, issue 17) has row 0's centre line a smooth curve and every
row the parallel curve at its offset; its field frame is curvilinear: ``along`` the
station of a point's foot on the centre line, ``lateral`` the signed normal distance
from it (:mod:`rowbot_env.tasks.row_crop.centre_line`). Everything computed in the field
frame (rows, lateral errors, weeds by ``along``) is then the same for both kinds.

Defaults follow the virtual_maize_field benchmark (Gazebo, the Field Robot Event's
simulator): 0.75 m between rows and a 2 m headland. Its rows are 12 m long; the default
here is 10 m (issue 10: "4 rows of 10-12 m", so that a study run stays short).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from rowbot_env.tasks.row_crop import centre_line
from rowbot_env.validation import float_vector, positive_float

DEFAULT_ROWS = 4
"""Number of rows of the default field (issue 10: a small field, a short study run)."""
DEFAULT_ROW_LENGTH = 10.0
"""[m] row length; virtual_maize_field uses 12 m, shortened here for short runs."""
DEFAULT_ROW_SPACING = 0.75
"""[m] distance between row centre lines: virtual_maize_field's default row width."""
DEFAULT_HEADLAND = 2.0
"""[m] headland depth at each row end: virtual_maize_field's default."""

# Variations of :meth:`CropField.generate` (project choices, not published figures).
GENERATE_LENGTH_RANGE = (10.0, 12.0)
"""[m] row length drawn uniformly (issue 10's 10-12 m; 12 m is virtual_maize_field's)."""
GENERATE_SPACING_SD = 0.01
"""[m] standard deviation of each gap between rows around the nominal spacing."""
GENERATE_SPACING_CLIP = 0.03
"""[m] the gap jitter is clipped to +- this."""
_TOL = 1e-6  # [m] / [rad] geometric tolerance for a user's row lines
POLYLINE_TOL = 0.02
"""[m] how far a user's curved row (:meth:`CropField.from_lines`) may stray from the
parallel curve of row 0's spline, and its ends from row 0's ends' normals."""
CURVE_KNOT_STEP = 0.25
"""[m] station between the knots of a generated curve (:meth:`CropField.sinusoidal`): a
sine of wavelength >= 5 m is interpolated within about 1e-4 m."""
GENERATE_HALF_WAVES = (1, 2, 3)
"""Half waves of :meth:`CropField.generate_curved`'s sine per row, drawn uniformly
(project choice: one bend to three; a whole number of half waves puts the sine's
inflections, curvature 0, at the row ends, as the natural spline has them)."""
GENERATE_AMPLITUDE_RANGE = (0.1, 0.4)
"""[m] amplitude of :meth:`CropField.generate_curved`'s sine (project choice)."""


def _points(name: str, value: object, valid: str) -> np.ndarray:
    """``value`` as finite points ``(n >= 2, 2)``, else ``ValueError`` naming ``name``,
    the value and what is ``valid``."""
    try:
        pts = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        pts = np.empty(0)
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
        raise ValueError(f"{name} must be {valid}, got {value!r}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"{name} must hold finite numbers, got {value!r}")
    return pts


def _has_polyline(lines: object) -> bool:
    """Whether any row of ``lines`` has more than two points (a curved field)."""
    try:
        return any(len(line) > 2 for line in lines)  # type: ignore[attr-defined]
    except TypeError:
        return False

# Bounds of a field (issue 19: a row of 1e6 m took a minute and 3 GB, every weed of the
# field being held): long field rows are 1-2 km; the total bounds the weeds held (about
# 0.7 MB per km of row at the default weed density); the world frame is a local one, in
# which float64 positions keep sub-millimetre steps.
MAX_ROWS = 2000
"""Most rows of a field."""
MAX_ROW_LENGTH = 2000.0
"""[m] longest row."""
MAX_TOTAL_ROW_LENGTH = 50_000.0
"""[m] longest sum of the rows' lengths (rows x length)."""
MAX_FIELD_WIDTH = 10_000.0
"""[m] widest field, row 0 to the last row."""
MAX_HEADLAND = 100.0
"""[m] deepest headland."""
MAX_ORIGIN_DISTANCE = 10_000.0
"""[m] farthest start of row 0 from the world origin (the frame is local)."""


def _rows_count(n_rows: object) -> int:
    """``n_rows`` as an int from 1 to :data:`MAX_ROWS`, else ``ValueError`` (checked
    before the rows are built)."""
    if isinstance(n_rows, bool) or not isinstance(n_rows, (int, np.integer)) \
            or not 1 <= n_rows <= MAX_ROWS:
        raise ValueError(f"n_rows must be an integer from 1 to {MAX_ROWS}, got {n_rows!r}")
    return int(n_rows)


@dataclass(frozen=True)
class CropField:
    """Parallel crop rows of equal length with a headland at each end (see the module
    docstring for the frames).

    Attributes:
        offsets: lateral positions [m] of the row centre lines in the field frame,
            ``offsets[0] == 0``, strictly increasing (each row left of the previous).
        length: row length [m] > 0.
        headland: depth [m] > 0 of the headland beyond each row end.
        origin: world position [m] of the start of row 0.
        heading: world direction [rad] of the rows (start to end); of a curved field,
            its straight axis (the stations' direction).
        curve: ``None`` (straight rows) or the knots ``((u_0, v_0), ..., (u_K, v_K))``
            [m] of row 0's centre line in the frame of ``origin`` and ``heading``
            (station ``u`` along the heading, deviation ``v`` to its left), K >= 1:
            stations strictly increasing from ``u_0 = 0`` to ``u_K = length``,
            ``v_0 = 0``; the centre line is the natural cubic spline through them
            (:mod:`~rowbot_env.tasks.row_crop.centre_line`, its bounds on slope and
            curvature). Build one with :meth:`sinusoidal` or :meth:`from_lines`.
    """

    offsets: tuple[float, ...] = tuple(i * DEFAULT_ROW_SPACING for i in range(DEFAULT_ROWS))
    length: float = DEFAULT_ROW_LENGTH
    headland: float = DEFAULT_HEADLAND
    origin: tuple[float, float] = (0.0, 0.0)
    heading: float = 0.0
    curve: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1)
        if offsets.size < 1:
            raise ValueError(f"offsets must hold at least one row, got {self.offsets!r}")
        if not np.all(np.isfinite(offsets)) or offsets[0] != 0.0:
            raise ValueError(f"offsets must be finite with offsets[0] == 0, got {self.offsets!r}")
        gaps = np.diff(offsets)
        if np.any(gaps <= 0.0):
            i = int(np.argmax(gaps <= 0.0))
            raise ValueError(f"offsets must increase strictly (each row left of the previous), "
                             f"got gap {gaps[i]!r} m between rows {i} and {i + 1}")
        object.__setattr__(self, "offsets", tuple(float(v) for v in offsets))
        object.__setattr__(self, "length", positive_float("length", self.length))
        object.__setattr__(self, "headland", positive_float("headland", self.headland))
        object.__setattr__(self, "origin", float_vector("origin", self.origin, 2))
        object.__setattr__(self, "heading", float_vector("heading", [self.heading], 1)[0])
        self._check_size()
        if self.curve is not None:
            object.__setattr__(self, "curve", self._checked_curve(self.curve))

    def _checked_curve(self, curve: object) -> tuple[tuple[float, float], ...]:
        """The knots of ``curve`` as floats, else ``ValueError`` naming ``curve``, the
        value and what is valid."""
        pts = _points("curve", curve, "None or at least 2 knots ((u, v), ...) [m]")
        if pts[0, 0] != 0.0 or pts[0, 1] != 0.0:
            raise ValueError(f"curve must start at the field's origin, knot (0, 0), got "
                             f"{tuple(pts[0].tolist())!r}")
        steps = np.diff(pts[:, 0])
        if np.any(steps <= 0.0):
            i = int(np.argmax(steps <= 0.0))
            raise ValueError(f"curve's stations must increase strictly (the centre line is "
                             f"a graph over the heading), got {float(pts[i, 0])!r} then "
                             f"{float(pts[i + 1, 0])!r} m at knots {i} and {i + 1}")
        if abs(pts[-1, 0] - self.length) > _TOL:
            raise ValueError(f"curve's last station must be the row length {self.length:g} "
                             f"m, got {float(pts[-1, 0])!r}")
        pts[-1, 0] = self.length
        knots = tuple((float(u), float(v)) for u, v in pts)
        stations, coef = centre_line.natural_spline(knots)
        centre_line.check_bounds(stations, coef, self.lateral_extent)
        return knots

    @property
    def lateral_extent(self) -> float:
        """[m] farthest lateral distance of the field from row 0's centre line: the last
        row's offset plus the headland beside it (the side margin of :meth:`contains`)."""
        return max(self.offsets[-1], 0.0) + self.headland

    @property
    def curved(self) -> bool:
        """Whether the rows are curves (``curve`` given)."""
        return self.curve is not None

    def spline(self) -> tuple[np.ndarray, np.ndarray]:
        """Stations and coefficients of the centre line's spline (curved fields)."""
        if self.curve is None:
            raise ValueError("spline: this field's rows are straight (curve is None)")
        return centre_line.natural_spline(self.curve)

    def _check_size(self) -> None:
        """``ValueError`` naming the quantity, its value and the bound for a field larger
        than the bounds of this module (:data:`MAX_ROW_LENGTH`, ...)."""
        _rows_count(self.n_rows)
        checks = (
            ("length (the row length)", self.length, MAX_ROW_LENGTH),
            ("n_rows x length (the total row length)", self.n_rows * self.length,
             MAX_TOTAL_ROW_LENGTH),
            ("the field width (offsets[-1], row 0 to the last row)", self.offsets[-1],
             MAX_FIELD_WIDTH),
            ("headland", self.headland, MAX_HEADLAND),
            ("origin (its distance from the world origin)", math.hypot(*self.origin),
             MAX_ORIGIN_DISTANCE),
        )
        for what, value, bound in checks:
            if value > bound:
                raise ValueError(f"{what} must be at most {bound:g} m, got {value:.6g} m")

    # ------------------------------------------------------------ construction
    @classmethod
    def regular(
        cls,
        n_rows: int = DEFAULT_ROWS,
        length: float = DEFAULT_ROW_LENGTH,
        spacing: float = DEFAULT_ROW_SPACING,
        headland: float = DEFAULT_HEADLAND,
        origin: Sequence[float] = (0.0, 0.0),
        heading: float = 0.0,
    ) -> CropField:
        """``n_rows`` rows ``spacing`` [m] apart (defaults: virtual_maize_field's 0.75 m
        rows and 2 m headland, 4 rows of 10 m)."""
        n = _rows_count(n_rows)
        spacing = positive_float("spacing", spacing)
        return cls(tuple(i * spacing for i in range(n)), length, headland,
                   tuple(origin), heading)  # type: ignore[arg-type]

    @classmethod
    def from_lines(
        cls, lines: Sequence[Sequence[Sequence[float]]], headland: float = DEFAULT_HEADLAND
    ) -> CropField:
        """A field from a user's row centre lines ``[((x0, y0), (x1, y1)), ...]`` [m],
        world frame, each from its start to its end.

        The rows must be parallel and point the same way, start on one line
        perpendicular to them, have the same length (within 1e-6 m / rad), and be listed
        from right to left (each row to the left of the previous, looking from start to
        end); reverse the list, or swap every start and end, if yours run the other way.

        Curved rows: polylines ``[((x0, y0), (x1, y1), (x2, y2), ...), ...]`` (any row
        with more than two points makes the field curved). Row 0's polyline is the
        centre line: the field's heading is its chord (first to last point), its
        vertices the knots of the spline (:attr:`curve`; stations increasing along the
        chord). Every other row must be a parallel curve: its vertices within
        :data:`POLYLINE_TOL` of one normal distance from the spline, its ends within
        that of row 0's ends' normals; what it cannot do (rows that are not parallel,
        curves beyond the slope and curvature bounds) is refused, naming the row.
        """
        if _has_polyline(lines):
            return cls._from_polylines(lines, headland)
        pts = np.asarray(lines, dtype=np.float64)
        if pts.ndim != 3 or pts.shape[1:] != (2, 2) or pts.shape[0] < 1:
            raise ValueError(f"lines must be a list of ((x0, y0), (x1, y1)) with at least one "
                             f"row, got shape {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("lines must be finite numbers")
        d = pts[:, 1] - pts[:, 0]
        lengths = np.hypot(d[:, 0], d[:, 1])
        if np.any(lengths <= 0.0):
            raise ValueError(f"row {int(np.argmin(lengths))} has zero length")
        heading = math.atan2(d[0, 1], d[0, 0])
        angles = np.angle(np.exp(1j * (np.arctan2(d[:, 1], d[:, 0]) - heading)))
        if np.any(np.abs(angles) > _TOL):
            i = int(np.argmax(np.abs(angles)))
            raise ValueError(f"rows must be parallel and point the same way: row {i} is "
                             f"{math.degrees(angles[i]):.4g} deg off row 0")
        if np.any(np.abs(lengths - lengths[0]) > _TOL):
            raise ValueError(f"rows must have equal lengths, got {lengths.tolist()}")
        t = np.array([math.cos(heading), math.sin(heading)])
        n = np.array([-t[1], t[0]])
        rel = pts[:, 0] - pts[0, 0]
        along0, lateral = rel @ t, rel @ n
        if np.any(np.abs(along0) > _TOL):
            raise ValueError(f"rows must start on one line perpendicular to them; row starts "
                             f"are at along-row positions {along0.tolist()} m")
        if np.any(np.diff(lateral) <= 0.0):
            raise ValueError(f"rows must be listed right to left (each left of the previous, "
                             f"looking from start to end); their lateral positions are "
                             f"{lateral.tolist()} m")
        lateral[0] = 0.0
        return cls(tuple(lateral.tolist()), float(lengths[0]), headland,
                   (float(pts[0, 0, 0]), float(pts[0, 0, 1])), heading)

    @classmethod
    def _from_polylines(cls, lines: Sequence[Sequence[Sequence[float]]],
                        headland: float) -> CropField:
        """:meth:`from_lines` of curved rows (see there)."""
        rows = []
        for i, line in enumerate(lines):
            rows.append(_points(f"lines: row {i}", line,
                                "a polyline ((x0, y0), (x1, y1), ...) of at least 2 points"))
        first = rows[0]
        chord = first[-1] - first[0]
        if math.hypot(*chord) <= 0.0:
            raise ValueError("lines: row 0 starts and ends at the same point")
        heading = math.atan2(chord[1], chord[0])
        t = np.array([math.cos(heading), math.sin(heading)])
        n = np.array([-t[1], t[0]])
        rel = first - first[0]
        knots = np.stack([rel @ t, rel @ n], axis=-1)
        knots[0] = 0.0
        steps = np.diff(knots[:, 0])
        if np.any(steps <= 0.0):
            k = int(np.argmax(steps <= 0.0))
            raise ValueError(f"lines: row 0's points must advance along its chord (first "
                             f"to last point; the centre line must be a graph over it), "
                             f"points {k} and {k + 1} are at chord positions "
                             f"{knots[k, 0]:.6g} and {knots[k + 1, 0]:.6g} m")
        length = float(knots[-1, 0])
        origin = (float(first[0, 0]), float(first[0, 1]))
        curve = tuple((float(u), float(v)) for u, v in knots)
        probe = cls((0.0,), length, headland, origin, heading, curve)
        offsets = [0.0]
        for i, pts in enumerate(rows[1:], start=1):
            fl = probe.to_field(pts)
            offset = float(np.mean(fl[:, 1]))
            worst = float(np.max(np.abs(fl[:, 1] - offset)))
            if worst > POLYLINE_TOL:
                raise ValueError(f"lines: row {i} is not parallel to row 0's curve: its "
                                 f"points' normal distances from it spread by {worst:.4g} m "
                                 f"around {offset:.4g} m (at most {POLYLINE_TOL:g} m)")
            ends = (fl[0, 0], fl[-1, 0] - length)
            if max(abs(ends[0]), abs(ends[1])) > POLYLINE_TOL:
                raise ValueError(f"lines: row {i} must start and end on the normals of row "
                                 f"0's ends (within {POLYLINE_TOL:g} m), its ends are "
                                 f"{ends[0]:.4g} and {ends[1]:.4g} m off them")
            if offset <= offsets[-1]:
                raise ValueError(f"lines: rows must be listed right to left (each left of "
                                 f"the previous, looking from start to end); row {i} is at "
                                 f"{offset:.4g} m from row 0, row {i - 1} at "
                                 f"{offsets[-1]:.4g} m")
            offsets.append(offset)
        return cls(tuple(offsets), length, headland, origin, heading, curve)

    @classmethod
    def from_keywords(cls, keywords: Mapping[str, Any]) -> CropField:
        """The field of the row-crop ``field`` keyword given as a dict:
        :meth:`sinusoidal` when it has ``amplitude`` (curved rows), else :meth:`regular`."""
        return cls.sinusoidal(**keywords) if "amplitude" in keywords else cls.regular(**keywords)

    @classmethod
    def sinusoidal(
        cls,
        amplitude: float,
        wavelength: float,
        n_rows: int = DEFAULT_ROWS,
        length: float = DEFAULT_ROW_LENGTH,
        spacing: float = DEFAULT_ROW_SPACING,
        headland: float = DEFAULT_HEADLAND,
        origin: Sequence[float] = (0.0, 0.0),
        heading: float = 0.0,
    ) -> CropField:
        """:meth:`regular` rows following a sine (virtual_maize_field's sinusoidal row
        segments): row 0's centre line ``v = amplitude sin(2 pi u / wavelength)`` [m],
        sampled every :data:`CURVE_KNOT_STEP` m of station and interpolated by the
        natural spline (:attr:`curve`; its curvature 0 at both row ends, so a whole
        number of half waves per row fits it best). ``ValueError``
        (naming ``curve``) beyond the slope and curvature bounds."""
        amplitude = float_vector("amplitude", [amplitude], 1)[0]
        wavelength = positive_float("wavelength", wavelength)
        return cls.regular(n_rows, length, spacing, headland, origin,
                           heading)._with_sine(amplitude, wavelength)

    def _with_sine(self, amplitude: float, wavelength: float) -> CropField:
        """This field with row 0's centre line ``amplitude sin(2 pi u / wavelength)``."""
        u = np.linspace(0.0, self.length, math.ceil(self.length / CURVE_KNOT_STEP) + 1)
        v = amplitude * np.sin(2.0 * math.pi * u / wavelength)
        v[0] = 0.0
        return CropField(self.offsets, self.length, self.headland, self.origin, self.heading,
                         tuple(zip(u.tolist(), v.tolist())))

    @classmethod
    def generate_curved(
        cls,
        rng: np.random.Generator,
        n_rows: int = DEFAULT_ROWS,
        spacing: float = DEFAULT_ROW_SPACING,
        headland: float = DEFAULT_HEADLAND,
    ) -> CropField:
        """A curved field drawn from ``rng``: :meth:`generate`'s draws (the same
        numbers first), then a sine of a number of half waves per row drawn from
        :data:`GENERATE_HALF_WAVES`, its amplitude uniform in
        :data:`GENERATE_AMPLITUDE_RANGE` with a random sign, capped at 90 % of what the
        curvature bound allows for this field (:meth:`sinusoidal`)."""
        field = cls.generate(rng, n_rows, spacing, headland)
        return field._with_sine(*field.draw_sine(rng))

    def draw_sine(self, rng: np.random.Generator) -> tuple[float, float]:
        """``(amplitude, wavelength)`` [m] of a sine for this field's rows drawn from
        ``rng`` (:meth:`generate_curved`'s draw): a number of half waves per row from
        :data:`GENERATE_HALF_WAVES`, the amplitude uniform in
        :data:`GENERATE_AMPLITUDE_RANGE` with a random sign, capped at 90 % of what the
        curvature bound allows for this field."""
        wavelength = 2.0 * self.length / GENERATE_HALF_WAVES[
            int(rng.integers(len(GENERATE_HALF_WAVES)))]
        amplitude = rng.uniform(*GENERATE_AMPLITUDE_RANGE) * (1.0 if rng.random() < 0.5
                                                                else -1.0)
        bound = 0.9 * centre_line.MAX_CURVATURE_EXTENT / (
            self.lateral_extent * (2.0 * math.pi / wavelength) ** 2)
        return math.copysign(min(abs(amplitude), bound), amplitude), wavelength

    @classmethod
    def generate(
        cls,
        rng: np.random.Generator,
        n_rows: int = DEFAULT_ROWS,
        spacing: float = DEFAULT_ROW_SPACING,
        headland: float = DEFAULT_HEADLAND,
    ) -> CropField:
        """A field drawn from ``rng``: row length uniform in :data:`GENERATE_LENGTH_RANGE`,
        each gap ``spacing`` plus N(0, :data:`GENERATE_SPACING_SD`) clipped to
        +- :data:`GENERATE_SPACING_CLIP`, heading uniform in [-pi, pi), origin (0, 0)."""
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {rng!r}")
        n = _rows_count(n_rows)
        spacing = positive_float("spacing", spacing)
        if spacing <= GENERATE_SPACING_CLIP:
            raise ValueError(f"spacing must be > {GENERATE_SPACING_CLIP} m to be jittered, "
                             f"got {spacing!r}")
        length = rng.uniform(*GENERATE_LENGTH_RANGE)
        jitter = np.clip(rng.normal(0.0, GENERATE_SPACING_SD, n - 1),
                         -GENERATE_SPACING_CLIP, GENERATE_SPACING_CLIP)
        offsets = np.concatenate([[0.0], np.cumsum(spacing + jitter)])
        heading = rng.uniform(-math.pi, math.pi)
        return cls(tuple(offsets.tolist()), float(length), headland, (0.0, 0.0), float(heading))

    # ------------------------------------------------------------ geometry
    @property
    def n_rows(self) -> int:
        return len(self.offsets)

    @property
    def min_spacing(self) -> float:
        """Smallest distance [m] between neighbouring rows (inf for one row)."""
        return float(np.min(np.diff(self.offsets))) if self.n_rows > 1 else math.inf

    @property
    def direction(self) -> np.ndarray:
        """Unit vector of the rows (start to end), world frame."""
        return np.array([math.cos(self.heading), math.sin(self.heading)])

    @property
    def normal(self) -> np.ndarray:
        """Unit vector to the left of the rows, world frame."""
        return np.array([-math.sin(self.heading), math.cos(self.heading)])

    def to_field(self, xy: np.ndarray) -> np.ndarray:
        """World points ``(..., 2)`` [m] to field-frame (along, lateral) ``(..., 2)``."""
        rel = np.asarray(xy, dtype=np.float64) - np.asarray(self.origin)
        along, lateral = rel @ self.direction, rel @ self.normal
        if self.curve is not None:
            along, lateral = centre_line.project(*self.spline(), along, lateral)
        return np.stack([along, lateral], axis=-1)

    def to_world(self, fl: np.ndarray) -> np.ndarray:
        """Field-frame points (along, lateral) ``(..., 2)`` [m] to the world frame."""
        fl = np.asarray(fl, dtype=np.float64)
        if self.curve is not None:
            x, y = centre_line.unproject(*self.spline(), fl[..., 0], fl[..., 1])
            fl = np.stack([x, y], axis=-1)
        return (np.asarray(self.origin) + fl[..., :1] * self.direction
                + fl[..., 1:2] * self.normal)

    def row_line(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """World start and end points [m] of row ``i``'s centre line."""
        if not 0 <= int(i) < self.n_rows:
            raise ValueError(f"row index must be in [0, {self.n_rows - 1}], got {i!r}")
        off = self.offsets[int(i)]
        return self.to_world(np.array([0.0, off])), self.to_world(np.array([self.length, off]))

    def row_lines(self) -> np.ndarray:
        """All row centre lines, world frame, shape ``(n_rows, 2, 2)`` (start, end; of
        a curved field its rows' ends, :meth:`row_polylines` their shape)."""
        return np.stack([np.stack(self.row_line(i)) for i in range(self.n_rows)])

    def row_polylines(self, step: float = 0.1) -> np.ndarray:
        """All row centre lines as world polylines ``(n_rows, n, 2)`` [m], points about
        ``step`` [m] of station apart (two points, the ends, for straight rows)."""
        step = positive_float("step", step)
        n = 2 if self.curve is None else max(2, math.ceil(self.length / step) + 1)
        along = np.linspace(0.0, self.length, n)
        fl = np.stack(np.broadcast_arrays(along[None, :], np.asarray(self.offsets)[:, None]),
                      axis=-1)
        return self.to_world(fl)

    def lateral_offset(self, row: np.ndarray, xy: np.ndarray) -> np.ndarray:
        """Signed distance [m] of world points ``xy`` ``(..., 2)`` to the centre line of
        ``row`` (int array broadcastable to ``xy.shape[:-1]``), positive to the left of
        the row direction (start to end)."""
        row = np.asarray(row)
        if np.any((row < 0) | (row >= self.n_rows)):
            raise ValueError(f"row indices must be in [0, {self.n_rows - 1}], got {row!r}")
        return self.to_field(xy)[..., 1] - np.asarray(self.offsets)[row]

    def row_at(self, xy: np.ndarray) -> np.ndarray:
        """Row whose strip holds world points ``xy`` ``(..., 2)`` [m]: along-row position in
        ``[0, length]`` and nearest row line, within half the gap to each neighbour (the
        outer rows: half the smallest gap outward); -1 elsewhere (the headland)."""
        fl = self.to_field(xy)
        off = np.asarray(self.offsets)
        half = self.min_spacing / 2.0 if self.n_rows > 1 else self.headland
        edges = np.concatenate([[off[0] - half], (off[:-1] + off[1:]) / 2.0, [off[-1] + half]])
        row = np.searchsorted(edges, fl[..., 1], side="right") - 1
        inside = ((fl[..., 0] >= 0.0) & (fl[..., 0] <= self.length)
                  & (row >= 0) & (row < self.n_rows))
        return np.where(inside, row, -1)

    def contains(self, xy: np.ndarray, side_margin: float | None = None) -> np.ndarray:
        """Whether world points ``(..., 2)`` lie on the field: the rows' rectangle grown
        by the headland at both ends and by ``side_margin`` [m] (default: the headland)
        on both sides."""
        side = self.headland if side_margin is None else positive_float(
            "side_margin", side_margin, allow_zero=True)
        fl = self.to_field(xy)
        return ((fl[..., 0] >= -self.headland) & (fl[..., 0] <= self.length + self.headland)
                & (fl[..., 1] >= -side) & (fl[..., 1] <= self.offsets[-1] + side))
