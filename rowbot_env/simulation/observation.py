"""The observation: one flat float32 vector with a documented, named layout.

It holds what a tracking controller needs (eqs. 8, 14 and 25-34 read only this) and a
preview of the reference for learning agents. Use :class:`ObservationLayout` to read it
by name instead of by index::

    layout = env.unwrapped.observation_layout
    err_world = obs[..., layout["position_error_world"]]
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from gymnasium import spaces


@dataclass(frozen=True)
class Field:
    """One named block of the observation."""

    name: str
    size: int
    unit: str
    description: str


BASE_FIELDS: tuple[Field, ...] = (
    Field("position_error_world", 2, "m",
          "h_d - h, reference minus robot point h, world frame (x, y)"),
    Field("heading_cos_sin", 2, "-", "cos(psi), sin(psi) of the robot heading"),
    Field("velocity", 2, "m/s, rad/s", "u (forward speed), omega (yaw rate), body frame"),
    Field("reference_velocity_world", 2, "m/s", "dh_d/dt, world frame"),
    Field("reference_acceleration_world", 2, "m/s^2", "d2h_d/dt2, world frame"),
    Field("last_command", 2, "m/s, rad/s",
          "[u_ref, omega_ref] applied over the previous period, after saturation (0 at reset)"),
)


class ObservationLayout:
    """Named slices of the flat observation.

    Arguments:
        preview_steps: number K of preview points ``h_d(t + k preview_dt) - h``,
            k = 1..K, in the body frame (x forward, y to the left), in metres.
        extra: a task's own fields after these (the row-crop task adds two), so that a
            controller reading the tracking fields runs on every task unchanged.
    """

    def __init__(self, preview_steps: int, extra: tuple[Field, ...] = ()) -> None:
        self.preview_steps = int(preview_steps)
        fields = list(BASE_FIELDS)
        if self.preview_steps:
            fields.append(Field("preview_body", 2 * self.preview_steps, "m",
                                "h_d(t + k preview_dt) - h for k = 1..K, body frame, "
                                "interleaved (x_1, y_1, x_2, y_2, ...)"))
        fields.extend(extra)
        self.fields: tuple[Field, ...] = tuple(fields)
        self.slices: dict[str, slice] = {}
        start = 0
        for f in self.fields:
            self.slices[f.name] = slice(start, start + f.size)
            start += f.size
        self.size = start

    def __getitem__(self, name: str) -> slice:
        try:
            return self.slices[name]
        except KeyError:
            raise KeyError(f"no observation field {name!r}; fields: {list(self.slices)}") from None

    def __iter__(self) -> Iterator[Field]:
        return iter(self.fields)

    def split(self, obs: np.ndarray) -> dict[str, np.ndarray]:
        """Views of ``obs`` (shape ``(..., size)``) by field name."""
        return {name: obs[..., s] for name, s in self.slices.items()}

    def space(self) -> spaces.Box:
        """The observation space: unbounded except cos/sin in [-1, 1]."""
        low = np.full(self.size, -np.inf, dtype=np.float32)
        high = np.full(self.size, np.inf, dtype=np.float32)
        low[self["heading_cos_sin"]], high[self["heading_cos_sin"]] = -1.0, 1.0
        return spaces.Box(low, high, dtype=np.float32)

    def markdown_table(self) -> str:
        """The layout as a Markdown table (used in the README)."""
        rows = ["| index | name | unit | meaning |", "|---|---|---|---|"]
        for f in self.fields:
            s = self.slices[f.name]
            rows.append(f"| {s.start}:{s.stop} | `{f.name}` | {f.unit} | {f.description} |")
        return "\n".join(rows)
