"""Weeds along the crop rows, the nozzle array that treats them, and crop damage by the
wheels; pure NumPy, for a batch of N robots, world frame unless said otherwise.

The paper's robot sprays individual weeds with a drop-on-demand nozzle array only
slightly wider than the crop row (the paper, sec. I; Utstumo et al. 2018, "Robotic
in-row weed control in vegetables", Computers and Electronics in Agriculture, whose
nozzles sit on a 6 mm x 6 mm grid), so a few centimetres of lateral error leave weeds
untreated. A weed on the row line is hit under a Gaussian lateral error of standard
deviation sigma with probability ``erf(w / (2 sigma sqrt 2))`` for an array of width w
(derived, see :func:`hit_probability`).

Spraying is on only inside a row and off in the headland, as the Asterix robot does
(it stops spraying at the row end, turns, and resumes once aligned on the next row).

:class:`DropOnDemand` models how such an array is driven (docs/herbicide.md): a
detector ahead of the array finds each weed, and the nozzle over it opens for a short
window at the time the weed should arrive under the array, dead-reckoned from the
robot's speed at detection; a weed is hit if it is under an open nozzle when the array
passes it, so the tracking between detection and arrival decides the hit rate, and the
herbicide used is the open nozzles' width times the distance they were open.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from rowbot_env.tasks.row_crop.centre_line import geometry_array
from rowbot_env.tasks.row_crop.field import CropField
from rowbot_env.tasks.row_crop.route import DEFAULT_A
from rowbot_env.validation import positive_float

DEFAULT_WEED_DENSITY = 50.0
"""[weeds/m^2] in the weed band; published in-row densities in vegetables are about 30
to 100 weeds/m^2 (Swedish organic carrots; a Danish estimate of 100 weeds/m^2)."""
DEFAULT_BAND_WIDTH = 0.10
"""[m] width of the band around each row line where weeds grow (project choice)."""
DEFAULT_ARRAY_WIDTH = 0.15
"""[m] nozzle array width: the band plus 2.5 cm each side, "only slightly wider than the
crop row" (the paper, sec. I); with the 1.4 cm lateral standard deviation of RTK-guided
field machines (Carballido et al. 2014) a 2.5 cm margin hits about 92 % (issue 10)."""
DEFAULT_TRACK_WIDTH = 1.0
"""[m] distance between the drive wheels: the robot's width d = 1.0 m (the paper, sec. IV)."""
DEFAULT_NOZZLE_COUNT = 6
"""Nozzles across the array: 2.5 cm each on the 15 cm array, the spacing of the 24-nozzle
research array of Deng, Lu and Brainard (Journal of the ASABE 69(1), 2026)."""
DEFAULT_LOOK_AHEAD = 0.5
"""[m] the detector's line ahead of the array (project choice)."""
DEFAULT_DETECTION_RATE = 1.0
"""Fraction of the weeds under the detector it detects (1: every weed, so the hit rate
measures the tracking; the detection draws are then skipped)."""
DEFAULT_LATENCY_S = 0.1
"""[s] from a weed crossing the detector line to its detection being reported (project
choice, compensated by default)."""
DEFAULT_SPRAY_MARGIN = 0.025
"""[m] a nozzle opens this distance (at the speed at detection) before and after the
weed's predicted arrival: a 5 cm spray window per weed (project choice)."""
MAX_NOZZLES = 1000
"""Most nozzles across the array (a 6 mm grid on a 15 cm array is 25)."""
DEFAULT_ROW_HALF_WIDTH = 0.05
"""[m] half-width of the crop strip a wheel must not touch (project choice: half the weed
band)."""


def hit_probability(width: float, sigma: float) -> float:
    """Probability that an array of width ``width`` [m] centred with a Gaussian lateral
    error of standard deviation ``sigma`` [m] covers a weed on the row line:
    ``erf(width / (2 sigma sqrt 2))`` (erf(R / (sigma sqrt 2)) for a half-width R)."""
    return math.erf(positive_float("width", width) / (2.0 * positive_float("sigma", sigma)
                                                      * math.sqrt(2.0)))


@dataclass(frozen=True)
class Weeds:
    """Weeds of one field: world positions ``xy`` ``(M, 2)`` [m], the ``row`` ``(M,)`` each
    grows along, and field-frame ``along`` (from the row start) and ``lateral`` (from the
    row line, left positive) ``(M,)`` [m]."""

    xy: np.ndarray
    row: np.ndarray
    along: np.ndarray
    lateral: np.ndarray

    @classmethod
    def at(cls, field: CropField, row: ArrayLike, along: ArrayLike,
           lateral: ArrayLike) -> Weeds:
        """Hand-placed weeds: ``row`` index, ``along`` and ``lateral`` [m] in the field frame."""
        row_a = np.asarray(row, dtype=int).reshape(-1)
        along_a = np.asarray(along, dtype=np.float64).reshape(-1)
        lat_a = np.asarray(lateral, dtype=np.float64).reshape(-1)
        if not row_a.shape == along_a.shape == lat_a.shape:
            raise ValueError(f"row, along and lateral must have equal lengths, got "
                             f"{row_a.shape}, {along_a.shape}, {lat_a.shape}")
        if np.any((row_a < 0) | (row_a >= field.n_rows)):
            raise ValueError(f"row indices must be in [0, {field.n_rows - 1}], got {row_a}")
        offsets = np.asarray(field.offsets)[row_a]
        xy = field.to_world(np.stack([along_a, offsets + lat_a], -1)).reshape(-1, 2)
        return cls(xy, row_a, along_a, lat_a)

    def __len__(self) -> int:
        return len(self.row)


def scatter_weeds(
    field: CropField,
    rng: np.random.Generator,
    density: float = DEFAULT_WEED_DENSITY,
    band_width: float = DEFAULT_BAND_WIDTH,
    lateral_sd: float | None = None,
) -> Weeds:
    """Weeds along every row of ``field``, drawn from ``rng``.

    Per row, a Poisson number with mean ``density`` [weeds/m^2] times the band area
    (row length x ``band_width`` [m]); ``along`` uniform over the row; ``lateral``
    uniform across the band, or N(0, ``lateral_sd``) if given (the band then sets only the
    count). ``band_width`` must be below the row spacing.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {rng!r}")
    density = positive_float("density", density, allow_zero=True)
    band_width = positive_float("band_width", band_width)
    if band_width >= field.min_spacing:
        raise ValueError(f"band_width must be below the row spacing {field.min_spacing:.4g} "
                         f"m, got {band_width!r}")
    counts = rng.poisson(density * field.length * band_width, field.n_rows)
    row = np.repeat(np.arange(field.n_rows), counts)
    along = rng.uniform(0.0, field.length, row.size)
    if lateral_sd is None:
        lateral = rng.uniform(-band_width / 2.0, band_width / 2.0, row.size)
    else:
        lateral = rng.normal(0.0, positive_float("lateral_sd", lateral_sd), row.size)
    return Weeds.at(field, row, along, lateral)


def _kernels():  # the compiled row-crop kernels (imports Numba on first use)
    from rowbot_env.tasks.row_crop import row_crop_kernels as rowcrop_kernels

    return rowcrop_kernels


def row_edges(field: CropField) -> np.ndarray:
    """The lateral edges [m] of the rows' strips ``(n_rows + 1,)`` for
    :func:`rowbot_env.tasks.row_crop.row_crop_kernels.row_at`: halfway between rows, half a
    spacing (or, for one row, the headland) beyond the outer rows."""
    off = np.asarray(field.offsets, dtype=np.float64)
    half = field.min_spacing / 2.0 if field.n_rows > 1 else field.headland
    return np.concatenate([[off[0] - half], (off[:-1] + off[1:]) / 2.0, [off[-1] + half]])


def field_geometry(field: CropField | None) -> np.ndarray:
    """``(origin x, y, direction x, y, normal x, y)`` of ``field`` for the compiled
    kernels, followed for a curved field by its centre line's spline
    (:func:`rowbot_env.tasks.row_crop.centre_line.geometry_array`); zeros without a
    field (every weed of a sprayed row is then tested)."""
    if field is None:
        return np.zeros(6)
    straight = np.array([*field.origin, *field.direction, *field.normal], dtype=np.float64)
    return straight if field.curve is None else geometry_array(straight, *field.spline())


class NozzleArray:
    """Treated/missed accounting for a nozzle array of ``width`` [m] across the robot at
    h, perpendicular to the heading, for N robots each with its own weeds.

    Call :meth:`update` once per control step with h and the heading psi before and after
    the step and the row sprayed over the step (-1: spraying off): the row the robot is
    in, ``CropField.row_at(h)``, or the route's, ``RowRoute.spray_row(t0, t1)``. A weed of row r is
    *passed* when the array's line (through h, across the heading) crosses it while the
    robot sprays row r; it is *treated* if at that crossing (linear interpolation between
    the two steps) it lies within ``width / 2`` of h along the array. Missed = passed -
    treated. Flags are sticky: a weed is treated at most once.

    Each robot's weeds are held sorted by row and along the row (``xy``, ``row``,
    ``passed``, ``treated`` ``(N, M)``, padded, ``valid`` marks the weeds), so a step tests
    only the weeds the array's line can have crossed
    (:func:`rowbot_env.tasks.row_crop.row_crop_kernels.sweep_row`, compiled).

    Arguments:
        weeds: one :class:`Weeds` (N = 1) or one per robot.
        width: array width [m], below the field's row spacing if ``field`` is given.
        field: optional, to check the width against the row spacing; without it, every
            weed of a sprayed row is tested at each step.
    """

    def __init__(self, weeds: Weeds | Sequence[Weeds], width: float = DEFAULT_ARRAY_WIDTH,
                 field: CropField | None = None) -> None:
        self.width = positive_float("width", width)
        if field is not None and self.width >= field.min_spacing:
            raise ValueError(f"width (the nozzle array, {self.width!r} m) must be below the row "
                             f"spacing {field.min_spacing:.4g} m")
        sets = [weeds] if isinstance(weeds, Weeds) else list(weeds)
        if not sets or not all(isinstance(w, Weeds) for w in sets):
            raise TypeError("weeds must be a Weeds or a non-empty sequence of Weeds (one per "
                            "robot)")
        self.field = field
        self.geometry = field_geometry(field)
        self.n_rows = field.n_rows if field is not None else max(
            [int(w.row.max()) + 1 for w in sets if len(w)] or [1])
        n = len(sets)
        self.xy = np.zeros((n, 0, 2))
        self.row = np.full((n, 0), -1)
        self.along = np.zeros((n, 0))
        self.valid = np.zeros((n, 0), dtype=bool)
        self.passed = np.zeros((n, 0), dtype=bool)
        self.treated = np.zeros((n, 0), dtype=bool)
        self.row_start = np.zeros((n, self.n_rows + 1), dtype=np.int64)
        self.max_lateral = np.zeros((n, self.n_rows))
        self.tally = np.zeros((n, 3), dtype=np.int64)  # passed, treated, (damage: unused)
        self.total = np.zeros(n, dtype=np.int64)
        self.set_weeds(np.arange(n), sets)

    @property
    def n_robots(self) -> int:
        return self.row.shape[0]

    def reset(self) -> None:
        """Forget what was passed and treated."""
        self.passed[:] = False
        self.treated[:] = False
        self.tally[:, :2] = 0

    def set_weeds(self, index: ArrayLike, weeds: Sequence[Weeds]) -> None:
        """Give robots ``index`` new ``weeds`` (one :class:`Weeds` each), nothing passed
        or treated; the other robots keep theirs and their counts."""
        rows = np.asarray(index, dtype=np.intp).reshape(-1)
        self._widen(max([0, *(len(w) for w in weeds)]))
        pack = _kernels().pack_weeds
        for i, w in zip(rows, weeds):
            if len(w) and (w.row.min() < 0 or w.row.max() >= self.n_rows):
                raise ValueError(f"weed rows must be in [0, {self.n_rows - 1}], got "
                                 f"{w.row.min()}..{w.row.max()}")
            m = len(w)
            _, row, along, xy, start, max_lateral = pack(w.row, w.along, w.lateral, w.xy,
                                                         self.n_rows)
            self.xy[i] = 0.0
            self.row[i] = -1
            self.along[i] = np.inf
            self.xy[i, :m], self.row[i, :m], self.along[i, :m] = xy, row, along
            self.valid[i] = self.row[i] >= 0
            self.passed[i] = False
            self.treated[i] = False
            self.row_start[i] = start
            self.max_lateral[i] = max_lateral
            self.tally[i] = 0
            self.total[i] = m

    def reserve(self, size: int) -> None:
        """Room for ``size`` weeds per robot (the padded arrays grow by themselves too)."""
        self._widen(size)

    def _widen(self, size: int) -> None:
        """Make room for ``size`` weeds per robot in the padded ``(N, M)`` arrays."""
        if size > self.row.shape[1]:
            pad = size - self.row.shape[1]
            self.xy = np.pad(self.xy, ((0, 0), (0, pad), (0, 0)))
            self.row = np.pad(self.row, ((0, 0), (0, pad)), constant_values=-1)
            self.along = np.pad(self.along, ((0, 0), (0, pad)), constant_values=np.inf)
            self.valid = np.pad(self.valid, ((0, 0), (0, pad)))
            self.passed = np.pad(self.passed, ((0, 0), (0, pad)))
            self.treated = np.pad(self.treated, ((0, 0), (0, pad)))

    def update(self, h_prev: np.ndarray, psi_prev: np.ndarray, h: np.ndarray,
               psi: np.ndarray, row: np.ndarray) -> np.ndarray:
        """Account for one step; ``h_*`` ``(N, 2)`` [m], ``psi_*`` ``(N,)`` [rad], ``row``
        ``(N,)`` int. Returns the number of weeds treated in this step ``(N,)``."""
        n = self.n_robots
        treated = np.zeros(n, dtype=np.int64)
        offsets = (np.asarray(self.field.offsets) if self.field is not None
                   else np.zeros(self.n_rows))
        _kernels().sweep(
            np.asarray(h_prev, dtype=np.float64).reshape(n, 2),
            np.asarray(psi_prev, dtype=np.float64).reshape(n),
            np.asarray(h, dtype=np.float64).reshape(n, 2),
            np.asarray(psi, dtype=np.float64).reshape(n),
            np.asarray(row, dtype=np.int64).reshape(n), self.geometry, offsets, self.xy,
            self.along, self.row_start, self.max_lateral, self.width / 2.0, self.passed,
            self.treated, self.tally, treated)
        return treated

    def counts(self) -> dict[str, np.ndarray]:
        """``total``, ``passed``, ``treated`` and ``missed`` weeds per robot ``(N,)``."""
        passed, treated = self.tally[:, 0].copy(), self.tally[:, 1].copy()
        return {"total": self.total.copy(), "passed": passed, "treated": treated,
                "missed": passed - treated}


class CropDamage:
    """Counts wheels running onto crop rows, for N robots.

    The drive wheels sit on the axle, ``a`` [m] behind h, at +- ``track_width / 2`` [m]
    across the heading. An event is a wheel entering the strip of half-width
    ``row_half_width`` [m] around a row line (with the row's along-row extent), or jumping
    across it within one step.
    """

    def __init__(self, field: CropField, n_robots: int = 1, track_width: float = DEFAULT_TRACK_WIDTH,
                 a: float = DEFAULT_A, row_half_width: float = DEFAULT_ROW_HALF_WIDTH) -> None:
        self.field = field
        self.n_robots = int(n_robots)
        if self.n_robots < 1:
            raise ValueError(f"n_robots must be >= 1, got {n_robots!r}")
        self.track_width = positive_float("track_width", track_width)
        self.a = positive_float("a", a, allow_zero=True)
        self.row_half_width = positive_float("row_half_width", row_half_width)
        if 2.0 * self.row_half_width >= field.min_spacing:
            raise ValueError(f"row_half_width must be below half the row spacing "
                             f"{field.min_spacing / 2:.4g} m, got {row_half_width!r}")
        self.events = np.zeros(self.n_robots, dtype=int)
        self.geometry = field_geometry(field)
        self._prev: np.ndarray | None = None
        self._inside: np.ndarray | None = None

    def wheels(self, h: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """World positions ``(n, 2, 2)`` [m] of the (left, right) wheels of the poses
        ``h`` ``(n, 2)``, ``psi`` ``(n,)``."""
        h = np.asarray(h, dtype=np.float64).reshape(-1, 2)
        psi = np.asarray(psi, dtype=np.float64).reshape(-1)
        fwd = np.stack([np.cos(psi), np.sin(psi)], -1)
        left = np.stack([-fwd[:, 1], fwd[:, 0]], -1)
        axle = h - self.a * fwd
        half = self.track_width / 2.0
        return np.stack([axle + half * left, axle - half * left], axis=1)

    def _run(self, h: np.ndarray, psi: np.ndarray, index: np.ndarray | None,
             count: bool) -> np.ndarray:
        if self._prev is None or self._inside is None:
            self._prev = np.zeros((self.n_robots, 2, self.field.n_rows))
            self._inside = np.zeros(self._prev.shape, dtype=bool)
        h = np.asarray(h, dtype=np.float64).reshape(-1, 2)
        psi = np.asarray(psi, dtype=np.float64).reshape(-1)
        prev, inside = ((self._prev, self._inside) if index is None
                        else (self._prev[index], self._inside[index]))
        events = np.zeros(len(h), dtype=np.int64)
        _kernels().damage(h, psi, self.geometry, np.asarray(self.field.offsets),
                          self.field.length, self.a, self.track_width / 2.0,
                          self.row_half_width, prev, inside, count, events)
        if index is not None:
            self._prev[index], self._inside[index] = prev, inside
        return events

    def reset(self, h: np.ndarray, psi: np.ndarray) -> None:
        """Start counting from pose (h, psi): no event for a wheel already on a row."""
        self.events[:] = 0
        self._run(h, psi, None, False)

    def reset_rows(self, index: ArrayLike, h: np.ndarray, psi: np.ndarray) -> None:
        """:meth:`reset` of robots ``index`` only (poses ``(k, 2)``, ``(k,)``)."""
        rows = np.asarray(index, dtype=np.intp).reshape(-1)
        self.events[rows] = 0
        self._run(h, psi, rows, False)

    def update(self, h: np.ndarray, psi: np.ndarray) -> np.ndarray:
        """Account for the step to pose (h, psi); returns the events of this step ``(N,)``
        (:func:`rowbot_env.tasks.row_crop.row_crop_kernels.damage_step`, compiled)."""
        if self._prev is None:
            self.reset(h, psi)
            return np.zeros(self.n_robots, dtype=int)
        new = self._run(h, psi, None, True)
        self.events += new
        return new


def check_nozzle_count(value: Any) -> int:
    """``value`` as a nozzle count, an integer from 1 to :data:`MAX_NOZZLES`;
    ``ValueError`` naming ``nozzle_count`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not (
            1 <= value <= MAX_NOZZLES):
        raise ValueError(f"nozzle_count must be an integer from 1 to {MAX_NOZZLES}, got "
                         f"{value!r}")
    return int(value)


def check_flag(name: str, value: Any) -> bool:
    """``value`` if it is a bool; ``ValueError`` naming ``name`` otherwise."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


class DropOnDemand:
    """Drop-on-demand spraying by a :class:`NozzleArray`'s weeds, for N robots.

    The array of ``nozzles.width`` [m] is ``nozzle_count`` nozzles side by side, each
    ``width / nozzle_count`` wide. A detector, a line ``look_ahead`` [m] ahead of h across
    the heading and as wide as the array, sees each weed it crosses in a row; it detects
    it with probability ``detection_rate`` (one uniform per weed drawn from the robot's
    generator at :meth:`reset`, none at rate 0 or 1) and reports it ``latency_s`` [s]
    later. The nozzle over the weed's detected lateral position then opens for the time
    it should arrive under the array, dead-reckoned from the forward speed u at
    detection: from ``t_a - margin / u`` to ``t_a + margin / u`` with ``t_a = t_seen +
    look_ahead / u`` (plus the latency when ``latency_compensation`` is False), never
    before the report. A weed is *hit* when the array's line crosses it, while h is in
    its row, within the array's half width and under a nozzle open at that moment;
    *detected* counts the weeds the detector found. The herbicide is accounted as area
    [m^2]: each open nozzle's width times the distance travelled while it is open
    (``sprayed_area``), against the whole array open while h is in a row
    (``broadcast_area``, the broadcast pass over the same band).

    The work is :func:`rowbot_env.tasks.row_crop.row_crop_kernels.spray` (compiled); the
    row-crop task's compiled step does the same inside its accounting of the step
    (:func:`rowbot_env.tasks.row_crop.row_crop_kernels.account`, one sweep over the
    weeds for the nozzles' accounting and the hits). Here, :meth:`update` runs it for
    poses given by hand (tests, other simulators).

    Arguments:
        nozzles: the array and its weeds (with its ``field``).
        dt: the period between :meth:`update` calls [s].
        nozzle_count, look_ahead, detection_rate, latency_s, latency_compensation,
        margin: as above.
    """

    def __init__(self, nozzles: NozzleArray, dt: float, nozzle_count: int = DEFAULT_NOZZLE_COUNT,
                 look_ahead: float = DEFAULT_LOOK_AHEAD,
                 detection_rate: float = DEFAULT_DETECTION_RATE,
                 latency_s: float = DEFAULT_LATENCY_S, latency_compensation: bool = True,
                 margin: float = DEFAULT_SPRAY_MARGIN) -> None:
        if not isinstance(nozzles, NozzleArray) or nozzles.field is None:
            raise TypeError(f"nozzles must be a NozzleArray with its field, got {nozzles!r}")
        rate = positive_float("detection_rate", detection_rate, allow_zero=True)
        if rate > 1.0:
            raise ValueError(f"detection_rate must be from 0 to 1, got {detection_rate!r}")
        self.nozzles = nozzles
        self.field: CropField = nozzles.field
        self.nozzle_count = check_nozzle_count(nozzle_count)
        latency_compensation = check_flag("latency_compensation", latency_compensation)
        self.detection_rate = rate
        from rowbot_env.tasks.row_crop.row_crop_kernels import SPRAY_PARAMS

        values = {"look_ahead": positive_float("look_ahead", look_ahead),
                  "latency_s": positive_float("latency_s", latency_s, allow_zero=True),
                  "compensated": float(bool(latency_compensation)),
                  "margin": positive_float("margin", margin),
                  "nozzle_width": nozzles.width / self.nozzle_count,
                  "nozzle_count": float(self.nozzle_count), "half_width": nozzles.width / 2.0,
                  "dt": positive_float("dt", dt), "detection_rate": rate}
        self.params = np.array([values[k] for k in SPRAY_PARAMS])
        self.edges = row_edges(self.field)
        n = nozzles.n_robots
        self.tally = np.zeros((n, 4))
        self.n_pending = np.zeros(n, dtype=np.int64)
        self.steps = np.zeros(n, dtype=np.int64)  # of :meth:`update`
        self.detectable = np.zeros((n, 0), dtype=bool)
        self.seen = np.zeros((n, 0), dtype=bool)
        self.hit = np.zeros((n, 0), dtype=bool)
        self.pending = np.zeros((n, 0, 3))
        self.fit()
        if rate in (0.0, 1.0):  # no draws: ready to run
            self.reset()

    @property
    def nozzle_width(self) -> float:
        """[m] the width of one nozzle."""
        return float(self.params[4])

    def fit(self) -> bool:
        """Grow the per-weed arrays to the :class:`NozzleArray`'s (call after it widened);
        returns whether they grew."""
        pad = self.nozzles.row.shape[1] - self.seen.shape[1]
        if pad <= 0:
            return False
        self.detectable = np.pad(self.detectable, ((0, 0), (0, pad)))
        self.seen = np.pad(self.seen, ((0, 0), (0, pad)))
        self.hit = np.pad(self.hit, ((0, 0), (0, pad)))
        self.pending = np.pad(self.pending, ((0, 0), (0, pad), (0, 0)))
        return True

    def reset_rows(self, index: ArrayLike, rngs: Any = None) -> None:
        """Robots ``index`` start over: nothing seen, hit, pending or sprayed; which weeds
        will be detected drawn from ``rngs[i]`` (a sequence by robot, or a
        ``numba.typed.List``; needed only for a detection rate strictly between 0 and 1)."""
        from rowbot_env.tasks.row_crop.row_crop_kernels import reset_spray

        self.fit()
        rows = np.asarray(index, dtype=np.intp).reshape(-1)
        if 0.0 < self.detection_rate < 1.0 and rngs is None:
            raise ValueError("rngs (the robots' generators) are needed for a detection_rate "
                             f"of {self.detection_rate!r}")
        if rngs is None or not hasattr(rngs, "_numba_type_"):  # not yet a typed list
            from numba.typed import List

            typed = List()
            for rng in [np.random.default_rng(0)] if rngs is None else rngs:
                typed.append(rng)  # (the placeholder for no rngs is never drawn from)
            rngs = typed
        reset_spray(rngs, rows, self.nozzles.total, self.detection_rate, self.detectable,
                    self.seen, self.hit, self.n_pending, self.tally)
        self.steps[rows] = 0

    def reset(self, rngs: Any = None) -> None:
        """:meth:`reset_rows` of every robot."""
        self.reset_rows(np.arange(self.nozzles.n_robots), rngs)

    def update(self, h_prev: np.ndarray, psi_prev: np.ndarray, h: np.ndarray,
               psi: np.ndarray, speed: ArrayLike) -> None:
        """One period from pose (``h_prev`` ``(N, 2)``, ``psi_prev``) to (``h``, ``psi``),
        ``speed`` ``(N,)`` [m/s] the forward speed at its end (the dead reckoning's)."""
        n = self.nozzles.n_robots
        self.fit()
        prev = np.column_stack([np.asarray(h_prev, dtype=np.float64).reshape(n, 2),
                                np.asarray(psi_prev, dtype=np.float64).reshape(n)])
        state = np.vstack([np.asarray(h, dtype=np.float64).reshape(n, 2).T,
                           np.asarray(psi, dtype=np.float64).reshape(1, n),
                           np.broadcast_to(np.asarray(speed, dtype=np.float64), (n,))[None]])
        self.steps += 1
        nz = self.nozzles
        _kernels().spray(np.ones(n, dtype=np.bool_), self.steps, state, prev, nz.geometry,
                         np.asarray(self.field.offsets, dtype=np.float64), self.edges,
                         self.field.length, nz.xy, nz.along, nz.row_start, nz.max_lateral,
                         self.detectable, self.seen, self.hit, self.pending, self.n_pending,
                         self.params, self.tally)

    def counts(self) -> dict[str, np.ndarray]:
        """Per robot ``(N,)``: ``weeds_detected``, ``weeds_hit``, ``sprayed_area`` and
        ``broadcast_area`` [m^2], ``saving`` (1 - sprayed / broadcast, NaN before any
        broadcast)."""
        from rowbot_env.tasks.row_crop.row_crop_kernels import SPRAY_TALLY

        out = {k: self.tally[:, j].copy() for j, k in enumerate(SPRAY_TALLY)}
        with np.errstate(invalid="ignore", divide="ignore"):
            out["saving"] = np.where(out["broadcast_area"] > 0.0,
                                     1.0 - out["sprayed_area"] / out["broadcast_area"], np.nan)
        return out
