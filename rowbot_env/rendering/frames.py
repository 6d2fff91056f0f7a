"""A small NumPy rasteriser for ``render_mode="rgb_array"``: no plotting library needed.

Draws, on a white canvas in the world frame (x right, y up): the reference path, the
travelled path of h, the robot body with its wheel axle and heading, the point h and the
current reference point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rowbot_env.tasks.row_crop.field import CropField

REFERENCE_COLOR = (170, 170, 170)
PATH_COLOR = (31, 119, 180)
BODY_COLOR = (60, 60, 60)
HEADING_COLOR = (214, 39, 40)
TARGET_COLOR = (44, 160, 44)


class Canvas:
    """An RGB image mapped onto a world-frame rectangle [m]."""

    def __init__(self, bounds: Sequence[float], size: int = 500) -> None:
        xmin, xmax, ymin, ymax = bounds
        span = max(xmax - xmin, ymax - ymin)
        self.scale = (size - 1) / span  # pixels per metre
        self.origin = ((xmin + xmax) / 2 - span / 2, (ymin + ymax) / 2 - span / 2)
        self.size = size
        self.image = np.full((size, size, 3), 255, dtype=np.uint8)

    def to_pixels(self, points: np.ndarray) -> np.ndarray:
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        col = (p[:, 0] - self.origin[0]) * self.scale
        row = (self.size - 1) - (p[:, 1] - self.origin[1]) * self.scale
        return np.stack([row, col], axis=-1)

    def _stamp(self, rc: np.ndarray, color: Sequence[int], radius: int) -> None:
        r = np.rint(rc[:, 0]).astype(np.int64)
        c = np.rint(rc[:, 1]).astype(np.int64)
        for dr in range(-radius, radius + 1):
            for dc in range(-radius, radius + 1):
                if dr * dr + dc * dc > radius * radius + radius:
                    continue
                rr, cc = r + dr, c + dc
                ok = (rr >= 0) & (rr < self.size) & (cc >= 0) & (cc < self.size)
                self.image[rr[ok], cc[ok]] = color

    def polyline(self, points: np.ndarray, color: Sequence[int], width: int = 1) -> None:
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

    def disc(self, center: Sequence[float], radius_m: float, color: Sequence[int]) -> None:
        """Fill a disc of ``radius_m`` metres around a world point."""
        rc = self.to_pixels(np.asarray(center))[0]
        radius = max(1, int(round(radius_m * self.scale)))
        self._stamp(rc[None], color, radius)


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
    """Render one frame; returns an ``(size, size, 3)`` uint8 image.

    ``state`` is ``[x, y, psi, u, omega]`` of the point h (``None``: no robot is drawn);
    the wheel axle centre lies a distance ``a`` behind h along the heading.
    """
    canvas = Canvas(bounds, size)
    canvas.polyline(reference_path, REFERENCE_COLOR, 1)
    if len(travelled_path):
        canvas.polyline(travelled_path, PATH_COLOR, 1)
    canvas.disc(target, 0.02, TARGET_COLOR)
    if state is None:
        return canvas.image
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
    canvas.disc((x, y), 0.015, HEADING_COLOR)
    return canvas.image


ROW_COLOR = (120, 170, 90)
SOIL_COLOR = (245, 238, 225)
WEED_AHEAD_COLOR = (150, 150, 150)
WEED_TREATED_COLOR = (44, 160, 44)
WEED_MISSED_COLOR = (214, 39, 40)
NOZZLE_COLOR = (148, 103, 189)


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
    size: int = 600,
) -> np.ndarray:
    """One row-crop frame ``(size, size, 3)`` uint8: the field (soil, headlands), the
    crop rows, the weeds (grey ahead, green treated, red missed), the route, the
    travelled path of h, the robot (axle, wheels ``track_width`` apart, heading) with its
    nozzle array (``nozzle_width`` across at h), and a 1 m scale bar."""
    lines = field.row_lines()  # (R, 2, 2)
    corners = np.concatenate([lines.reshape(-1, 2), np.asarray(route).reshape(-1, 2)])
    margin = 0.5
    bounds = (corners[:, 0].min() - margin, corners[:, 0].max() + margin,
              corners[:, 1].min() - margin, corners[:, 1].max() + margin)
    canvas = Canvas(bounds, size)
    canvas.image[:] = SOIL_COLOR
    for start, end in lines:
        canvas.polyline(np.stack([start, end]), ROW_COLOR, 2)
    canvas.polyline(np.asarray(route), REFERENCE_COLOR, 1)
    weeds = np.asarray(weeds).reshape(-1, 2)
    for mask, color in ((~passed, WEED_AHEAD_COLOR), (passed & ~treated, WEED_MISSED_COLOR),
                        (treated, WEED_TREATED_COLOR)):
        if mask.any():
            canvas._stamp(canvas.to_pixels(weeds[mask]), color, 1)
    if len(travelled_path):
        canvas.polyline(np.asarray(travelled_path), PATH_COLOR, 1)
    x, y, psi = state[0], state[1], state[2]
    fwd = np.array([math.cos(psi), math.sin(psi)])
    left = np.array([-fwd[1], fwd[0]])
    axle = np.array([x, y]) - a * fwd
    half = track_width / 2
    canvas.polyline(np.stack([axle - half * left, axle + half * left]), BODY_COLOR, 2)
    for wheel in (axle - half * left, axle + half * left):
        canvas.polyline(np.stack([wheel - 0.15 * fwd, wheel + 0.15 * fwd]), BODY_COLOR, 3)
    canvas.polyline(np.stack([axle, axle + (a + 0.3) * fwd]), HEADING_COLOR, 2)
    h = np.array([x, y])
    canvas.polyline(np.stack([h - nozzle_width / 2 * left, h + nozzle_width / 2 * left]),
                    NOZZLE_COLOR, 2)
    x0, y0 = bounds[0] + 0.2, bounds[2] + 0.2  # scale bar: 1 m, bottom left
    canvas.polyline(np.array([[x0, y0], [x0 + 1.0, y0]]), BODY_COLOR, 2)
    for tick in (x0, x0 + 1.0):
        canvas.polyline(np.array([[tick, y0 - 0.08], [tick, y0 + 0.08]]), BODY_COLOR, 1)
    return canvas.image
