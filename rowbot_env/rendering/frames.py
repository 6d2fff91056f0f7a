"""A small NumPy rasteriser for ``render_mode="rgb_array"``: no plotting library needed.

Draws, in the world frame (x right, y up), with a legend strip and a labelled 1 m scale
bar (:func:`draw_scene`, :func:`draw_field_scene`):

* the figure eight: the reference path, the travelled path of h, the robot body with its
  wheel axle and heading, the current reference point h_d(t) as a ring and the point h as
  a dot drawn last (never hidden);
* the row crop: the field (soil, crop rows, headlands) filling the frame, the weeds
  (still ahead, treated, missed), the route, the travelled path of h, the robot with its
  heading bar and nozzle array.

Text is drawn with a built-in 5×8 pixel font (:data:`FONT`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rowbot_env.tasks.row_crop.field import CropField

Color = Sequence[int]

REFERENCE_COLOR = (170, 170, 170)
PATH_COLOR = (31, 119, 180)
BODY_COLOR = (60, 60, 60)
HEADING_COLOR = (214, 39, 40)
TARGET_COLOR = (44, 160, 44)
POINT_COLOR = (0, 0, 0)
"""The point h (a dot with a white rim, drawn after everything else)."""
TEXT_COLOR = (30, 30, 30)
SCALE_COLOR = (30, 30, 30)
"""The legends' text and scale bar (apart from h's black, so a test can find h)."""

_GLYPHS = {
    "a": ".....|.....|.###.|....#|.####|#...#|.####",
    "b": "#....|#....|#.##.|##..#|#...#|#...#|####.",
    "c": ".....|.....|.###.|#....|#....|#...#|.###.",
    "d": "....#|....#|.##.#|#..##|#...#|#...#|.####",
    "e": ".....|.....|.###.|#...#|#####|#....|.###.",
    "f": "..##.|.#..#|.#...|###..|.#...|.#...|.#...",
    "g": ".....|.....|.####|#...#|#...#|.####|....#|.###.",
    "h": "#....|#....|#.##.|##..#|#...#|#...#|#...#",
    "i": "..#..|.....|.##..|..#..|..#..|..#..|.###.",
    "k": "#....|#....|#..#.|#.#..|##...|#.#..|#..#.",
    "l": ".##..|..#..|..#..|..#..|..#..|..#..|.###.",
    "m": ".....|.....|##.#.|#.#.#|#.#.#|#...#|#...#",
    "n": ".....|.....|#.##.|##..#|#...#|#...#|#...#",
    "o": ".....|.....|.###.|#...#|#...#|#...#|.###.",
    "p": ".....|.....|####.|#...#|#...#|####.|#....|#....",
    "r": ".....|.....|#.##.|##..#|#....|#....|#....",
    "s": ".....|.....|.####|#....|.###.|....#|####.",
    "t": ".#...|.#...|###..|.#...|.#...|.#..#|..##.",
    "u": ".....|.....|#...#|#...#|#...#|#..##|.##.#",
    "v": ".....|.....|#...#|#...#|#...#|.#.#.|..#..",
    "w": ".....|.....|#...#|#...#|#.#.#|#.#.#|.#.#.",
    "y": ".....|.....|#...#|#...#|#...#|.####|....#|.###.",
    "z": ".....|.....|#####|...#.|..#..|.#...|#####",
    "0": ".###.|#...#|#..##|#.#.#|##..#|#...#|.###.",
    "1": "..#..|.##..|..#..|..#..|..#..|..#..|.###.",
    "2": ".###.|#...#|....#|...#.|..#..|.#...|#####",
    "5": "#####|#....|####.|....#|....#|#...#|.###.",
    "(": "...#.|..#..|.#...|.#...|.#...|..#..|...#.",
    ")": ".#...|..#..|...#.|...#.|...#.|..#..|.#...",
    "_": ".....|.....|.....|.....|.....|.....|#####",
    ".": ".....|.....|.....|.....|.....|.##..|.##..",
    " ": ".....|.....|.....|.....|.....|.....|.....",
}
FONT = {ch: np.array([[c == "#" for c in row] for row in (rows.split("|") + ["....."])[:8]])
        for ch, rows in _GLYPHS.items()}
"""5×8 bitmaps of the characters the legends use (7 rows and one for the descenders of
g, p, y)."""


def text_width(text: str, scale: int = 1) -> int:
    """Width [px] of ``text`` drawn by :func:`draw_text`."""
    return 6 * scale * len(text) - scale if text else 0


def draw_text(image: np.ndarray, row: int, col: int, text: str, color: Color = TEXT_COLOR,
              scale: int = 1) -> None:
    """Write ``text`` (characters of :data:`FONT`) with its top-left corner at
    ``(row, col)`` pixels, each font pixel ``scale`` × ``scale``."""
    h, w = image.shape[:2]
    for k, ch in enumerate(text):
        glyph = np.kron(FONT[ch], np.ones((scale, scale), dtype=bool))
        r0, c0 = row, col + 6 * scale * k
        rr, cc = np.nonzero(glyph)
        rr, cc = rr + r0, cc + c0
        ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
        image[rr[ok], cc[ok]] = color


def _fill(image: np.ndarray, r0: int, r1: int, c0: int, c1: int, color: Color) -> None:
    h, w = image.shape[:2]
    image[max(r0, 0):min(r1, h), max(c0, 0):min(c1, w)] = color


class Canvas:
    """An RGB image mapped onto a world-frame rectangle [m]: square (``size`` × ``size``,
    the rectangle centred in it) or, with ``fit``, ``size`` pixels along its longer side
    and the other side in proportion."""

    def __init__(self, bounds: Sequence[float], size: int = 500, fit: bool = False) -> None:
        xmin, xmax, ymin, ymax = bounds
        span = max(xmax - xmin, ymax - ymin)
        self.scale = (size - 1) / span  # pixels per metre
        if fit:
            self.width = int(round((xmax - xmin) * self.scale)) + 1
            self.height = int(round((ymax - ymin) * self.scale)) + 1
            self.origin = (xmin, ymin)
        else:
            self.width = self.height = size
            self.origin = ((xmin + xmax) / 2 - span / 2, (ymin + ymax) / 2 - span / 2)
        self.size = size
        self.image = np.full((self.height, self.width, 3), 255, dtype=np.uint8)

    def to_pixels(self, points: np.ndarray) -> np.ndarray:
        """``(n, 2)`` world points [m] -> ``(n, 2)`` (row, column) pixels (floats)."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        col = (p[:, 0] - self.origin[0]) * self.scale
        row = (self.height - 1) - (p[:, 1] - self.origin[1]) * self.scale
        return np.stack([row, col], axis=-1)

    def _stamp(self, rc: np.ndarray, color: Color, radius: int, ring: int = -1) -> None:
        r = np.rint(rc[:, 0]).astype(np.int64)
        c = np.rint(rc[:, 1]).astype(np.int64)
        for dr in range(-radius, radius + 1):
            for dc in range(-radius, radius + 1):
                d2 = dr * dr + dc * dc
                if d2 > radius * radius + radius or (ring >= 0 and d2 < ring * ring - ring):
                    continue
                rr, cc = r + dr, c + dc
                ok = (rr >= 0) & (rr < self.height) & (cc >= 0) & (cc < self.width)
                self.image[rr[ok], cc[ok]] = color

    def polyline(self, points: np.ndarray, color: Color, width: int = 1) -> None:
        """Draw connected segments through world points ``(n, 2)``."""
        rc = self.to_pixels(points)
        if len(rc) == 1:
            self._stamp(rc, color, width)
            return
        seg = np.diff(rc, axis=0)
        n = np.maximum(np.ceil(np.abs(seg).max(axis=1) * 2), 1).astype(np.int64)
        starts = np.repeat(rc[:-1], n, axis=0)
        frac = np.concatenate([np.arange(k) / k for k in n])[:, None]
        pts = starts + frac * np.repeat(seg, n, axis=0)
        self._stamp(np.vstack([pts, rc[-1:]]), color, width)

    def disc(self, center: Sequence[float], radius_m: float, color: Color) -> None:
        """Fill a disc of ``radius_m`` metres around a world point."""
        rc = self.to_pixels(np.asarray(center))[0]
        radius = max(1, int(round(radius_m * self.scale)))
        self._stamp(rc[None], color, radius)

    def ring(self, center: Sequence[float], radius_px: int, color: Color,
             thickness: int = 2) -> None:
        """A circle ``thickness`` pixels wide around a world point (hollow: what lies
        inside stays visible)."""
        rc = self.to_pixels(np.asarray(center))[0]
        self._stamp(rc[None], color, radius_px, ring=radius_px - thickness + 1)

    def point(self, center: Sequence[float], radius_px: int, color: Color) -> None:
        """A dot of ``radius_px`` with a one-pixel white rim, so it shows on any line."""
        rc = self.to_pixels(np.asarray(center))[0][None]
        self._stamp(rc, (255, 255, 255), radius_px + 1)
        self._stamp(rc, color, radius_px)


def scale_bar_metres(scale: float, width_px: int) -> float:
    """The longest of 0.1, 0.2, 0.5, 1, 2, 5 m whose bar fits in ``width_px`` pixels at
    ``scale`` pixels per metre (1 m where it fits)."""
    for metres in (1.0, 0.5, 0.2, 0.1):
        if metres * scale <= width_px:
            return metres
    return 0.1


def _legend(width: int, entries: Sequence[tuple[str, Color, str]], scale_px: float,
            scale_label: str, background: Color = (255, 255, 255)) -> np.ndarray:
    """A legend strip ``width`` pixels wide: the scale bar (``scale_px`` long, labelled)
    then one swatch and label per entry ``(kind, colour, label)``, kind ``"line"``,
    ``"dot"`` or ``"ring"``, wrapped onto as many lines as needed."""
    items = [("scale", SCALE_COLOR, scale_label), *entries]
    widths = [(int(round(scale_px)) if kind == "scale" else 14) + 4 + text_width(label)
              for kind, _, label in items]
    lines: list[list[tuple[tuple[str, Color, str], int]]] = [[]]
    row, used = 0, 6
    for item, w in zip(items, widths):
        if used + w > width - 4 and lines[-1]:
            lines.append([])
            used = 6
        lines[-1].append((item, used))
        used += w + 12
    height = 14 * len(lines) + 4
    strip = np.zeros((height, width, 3), dtype=np.uint8)
    strip[:] = background
    for line in lines:
        mid = row + 8
        for (kind, color, label), col in line:
            if kind == "scale":
                length = int(round(scale_px))
                _fill(strip, mid - 1, mid + 1, col, col + length, color)
                _fill(strip, mid - 4, mid + 3, col, col + 2, color)
                _fill(strip, mid - 4, mid + 3, col + length - 2, col + length, color)
                swatch = length
            else:
                swatch = 14
                if kind == "line":
                    _fill(strip, mid - 1, mid + 1, col, col + swatch, color)
                elif kind == "ring":
                    _fill(strip, mid - 4, mid + 4, col + 3, col + 11, color)
                    _fill(strip, mid - 2, mid + 2, col + 5, col + 9, background)
                else:
                    _fill(strip, mid - 3, mid + 3, col + 4, col + 10, color)
            draw_text(strip, mid - 4, col + swatch + 4, label)
        row += 14
    return strip


def draw_scene(
    reference_path: np.ndarray,
    travelled_path: np.ndarray,
    state: Sequence[float] | None,
    target: Sequence[float],
    a: float,
    bounds: Sequence[float],
    size: int = 500,
    body_length_m: float = 0.3,
) -> np.ndarray:
    """Render one frame; returns an ``(size, size, 3)`` uint8 image: the scene above a
    legend strip that holds a labelled scale bar.

    ``state`` is ``[x, y, psi, u, omega]`` of the point h (``None``: no robot is drawn);
    the wheel axle centre lies a distance ``a`` behind h along the heading. ``target``,
    the reference point, is a ring; h is a black dot drawn last, inside it when the
    robot tracks well.
    """
    entries = [("line", REFERENCE_COLOR, "reference"), ("line", PATH_COLOR, "path of h"),
               ("ring", TARGET_COLOR, "reference point"), ("dot", POINT_COLOR, "h"),
               ("line", HEADING_COLOR, "heading")]
    probe = Canvas(bounds, size)
    metres = scale_bar_metres(probe.scale, 3 * size // 5)
    label = f"{metres:g} m"
    # the scene in the rows above the legend: the world rectangle in a square of
    # (size - legend) pixels, centred in a size-wide image; the bar at the scene's scale
    inner = size - _legend(size, entries, metres * probe.scale, label).shape[0]
    canvas = Canvas(bounds, inner)
    legend = _legend(size, entries, metres * canvas.scale, label)  # as high or less
    legend = np.vstack([np.full((size - inner - legend.shape[0], size, 3), 255, np.uint8),
                        legend])
    canvas.polyline(reference_path, REFERENCE_COLOR, 1)
    if len(travelled_path):
        canvas.polyline(travelled_path, PATH_COLOR, 1)
    canvas.ring(target, 5, TARGET_COLOR)
    if state is not None:
        x, y, psi = state[0], state[1], state[2]
        cos_psi, sin_psi = math.cos(psi), math.sin(psi)
        axle = np.array([x - a * cos_psi, y - a * sin_psi])
        half = body_length_m / 2
        side = np.array([-sin_psi, cos_psi]) * half
        canvas.polyline(np.stack([axle - side, axle + side]), BODY_COLOR, 2)  # wheel axle
        for wheel in (axle - side, axle + side):
            fwd = np.array([cos_psi, sin_psi]) * half * 0.35
            canvas.polyline(np.stack([wheel - fwd, wheel + fwd]), BODY_COLOR, 3)
        nose = axle + np.array([cos_psi, sin_psi]) * max(body_length_m, a + 0.05)
        canvas.polyline(np.stack([axle, nose]), HEADING_COLOR, 2)
        canvas.point((x, y), 2, POINT_COLOR)
    image = np.full((size, size, 3), 255, dtype=np.uint8)
    left = (size - inner) // 2
    image[:inner, left:left + inner] = canvas.image
    image[inner:] = legend
    return image


ROW_COLOR = (120, 170, 90)
SOIL_COLOR = (245, 238, 225)
ROUTE_COLOR = (120, 120, 120)
WEED_AHEAD_COLOR = (255, 140, 0)
WEED_TREATED_COLOR = (0, 100, 0)
WEED_MISSED_COLOR = (214, 39, 40)
NOZZLE_COLOR = (148, 103, 189)
ROBOT_HEADING_COLOR = (0, 0, 0)
"""The row crop's heading bar: black, apart from the missed weeds' red."""
WEED_RADIUS_PX = 2
"""Weeds are 5 px dots."""


def field_canvas(field: CropField, route: np.ndarray, size: int = 900,
                 margin: float = 0.25) -> Canvas:
    """The canvas of a row-crop frame: the field (row lines and route) with ``margin``
    metres around it (wide enough for the robot's wheels on the outer rows), ``size``
    pixels along its longer side (the frame's width for a field longer than wide)."""
    lines = field.row_polylines()  # (R, n, 2): n = 2 (the ends) for straight rows
    corners = np.concatenate([lines.reshape(-1, 2), np.asarray(route).reshape(-1, 2)])
    bounds = (corners[:, 0].min() - margin, corners[:, 0].max() + margin,
              corners[:, 1].min() - margin, corners[:, 1].max() + margin)
    return Canvas(bounds, size, fit=True)


def draw_field_scene(
    field: CropField,
    route: np.ndarray,
    travelled_path: Sequence[Sequence[float]],
    state: Sequence[float],
    a: float,
    track_width: float,
    nozzle_width: float,
    weeds: np.ndarray,
    treated: np.ndarray,
    passed: np.ndarray,
    size: int = 900,
) -> np.ndarray:
    """One row-crop frame (uint8, ``size`` pixels wide for a field longer than wide, the
    height in proportion plus a legend strip): the field (soil, headlands) filling the
    frame, the crop rows, the weeds (orange ahead, dark green treated, red missed; 5 px
    dots), the route (grey), the travelled path of h (blue), the robot (axle, wheels
    ``track_width`` apart, black heading bar) with its nozzle array (purple,
    ``nozzle_width`` across at h), and below the field a legend with a labelled scale
    bar."""
    canvas = field_canvas(field, route, size, max(0.25, track_width / 2 + 0.1))
    canvas.image[:] = SOIL_COLOR
    for row in field.row_polylines():
        canvas.polyline(row, ROW_COLOR, 2)
    canvas.polyline(np.asarray(route), ROUTE_COLOR, 1)
    if len(travelled_path):
        canvas.polyline(np.asarray(travelled_path), PATH_COLOR, 1)
    weeds = np.asarray(weeds).reshape(-1, 2)
    for mask, color in ((~passed, WEED_AHEAD_COLOR), (passed & ~treated, WEED_MISSED_COLOR),
                        (treated, WEED_TREATED_COLOR)):
        if mask.any():
            canvas._stamp(canvas.to_pixels(weeds[mask]), color, WEED_RADIUS_PX)
    x, y, psi = state[0], state[1], state[2]
    fwd = np.array([math.cos(psi), math.sin(psi)])
    left = np.array([-fwd[1], fwd[0]])
    axle = np.array([x, y]) - a * fwd
    half = track_width / 2
    canvas.polyline(np.stack([axle - half * left, axle + half * left]), BODY_COLOR, 2)
    for wheel in (axle - half * left, axle + half * left):
        canvas.polyline(np.stack([wheel - 0.15 * fwd, wheel + 0.15 * fwd]), BODY_COLOR, 3)
    canvas.polyline(np.stack([axle, axle + (a + 0.3) * fwd]), ROBOT_HEADING_COLOR, 2)
    h = np.array([x, y])
    canvas.polyline(np.stack([h - nozzle_width / 2 * left, h + nozzle_width / 2 * left]),
                    NOZZLE_COLOR, 2)
    entries = [("dot", WEED_AHEAD_COLOR, "weed ahead"),
               ("dot", WEED_TREATED_COLOR, "treated"), ("dot", WEED_MISSED_COLOR, "missed"),
               ("line", ROUTE_COLOR, "route"), ("line", PATH_COLOR, "path of h"),
               ("line", ROBOT_HEADING_COLOR, "heading"), ("line", NOZZLE_COLOR, "nozzles"),
               ("line", ROW_COLOR, "crop row")]
    legend = _legend(canvas.width, entries, 1.0 * canvas.scale, "1 m")
    return np.vstack([canvas.image, legend])
