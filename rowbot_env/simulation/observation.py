"""The observation: one flat float32 vector with a documented, named layout.

It holds what a tracking controller needs (eqs. 8, 14 and 25-34 read only this) and a
preview of the reference for learning agents. Use :class:`ObservationLayout` to read it
by name instead of by index::

    layout = env.unwrapped.observation_layout
    err_world = obs[..., layout["position_error_world"]]

Two frames (``observation_frame``, selected by the id): ``"world"`` (the -v0 ids,
:data:`BASE_FIELDS`) gives the position error, the reference velocity and acceleration
in the world frame beside the absolute heading; ``"body"`` (the -v1 ids,
:data:`BODY_FIELDS`) gives them in the robot's body frame and the heading relative to
the reference's direction of travel, so that the observation is the same wherever the
field or the trajectory lies and however it is turned (what a policy learnt at one
heading needs to drive at another; issue 17). Both have the same size and slices.
:meth:`ObservationLayout.frame_fields` gives a controller the vectors in the frame the
observation gives (with the heading in that frame), so one controller reads both.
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


BODY_FIELDS: tuple[Field, ...] = (
    Field("position_error_body", 2, "m",
          "h_d - h, reference minus robot point h, body frame (x forward, y left)"),
    Field("heading_relative_cos_sin", 2, "-",
          "cos, sin of psi - psi_d, psi_d the direction of dh_d/dt ((1, 0) below 1e-6 m/s)"),
    Field("velocity", 2, "m/s, rad/s", "u (forward speed), omega (yaw rate), body frame"),
    Field("reference_velocity_body", 2, "m/s", "dh_d/dt, body frame"),
    Field("reference_acceleration_body", 2, "m/s^2", "d2h_d/dt2, body frame"),
    Field("last_command", 2, "m/s, rad/s",
          "[u_ref, omega_ref] applied over the previous period, after saturation (0 at reset)"),
)
"""The tracking fields of ``observation_frame="body"`` (the -v1 ids), at the indices of
:data:`BASE_FIELDS`."""
FRAME_FIELDS: dict[str, tuple[Field, ...]] = {"world": BASE_FIELDS, "body": BODY_FIELDS}
"""The tracking fields of each observation frame."""
FRAME_VECTORS: dict[str, dict[str, str]] = {
    "world": {"position_error": "position_error_world",
              "reference_velocity": "reference_velocity_world",
              "reference_acceleration": "reference_acceleration_world"},
    "body": {"position_error": "position_error_body",
             "reference_velocity": "reference_velocity_body",
             "reference_acceleration": "reference_acceleration_body"},
}
"""The field of each frame-neutral vector of :meth:`ObservationLayout.frame_fields`."""


class ObservationLayout:
    """Named slices of the flat observation.

    Arguments:
        preview_steps: number K of preview points ``h_d(t + k preview_dt) - h``,
            k = 1..K, in the body frame (x forward, y to the left), in metres.
        extra: a task's own fields after these (the row-crop task adds two), so that a
            controller reading the tracking fields runs on every task unchanged.
        frame: ``"world"`` (:data:`BASE_FIELDS`, the -v0 ids) or ``"body"``
            (:data:`BODY_FIELDS`, the -v1 ids).
    """

    def __init__(self, preview_steps: int, extra: tuple[Field, ...] = (),
                 frame: str = "world") -> None:
        if frame not in FRAME_FIELDS:
            raise ValueError(f"frame must be one of {list(FRAME_FIELDS)}, got {frame!r}")
        self.frame = frame
        self.preview_steps = int(preview_steps)
        fields = list(FRAME_FIELDS[frame])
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

    @property
    def tracking_fields(self) -> tuple[Field, ...]:
        """The tracking fields of this layout's frame (every task has them)."""
        return FRAME_FIELDS[self.frame]

    def frame_fields(self, fields: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """``fields`` (:meth:`split`) with the frame-neutral entries a controller computes
        with: ``position_error``, ``reference_velocity``, ``reference_acceleration`` in
        the frame the observation gives them and ``heading`` (cos, sin of the robot's
        heading in that frame). World frame: the world vectors and ``heading_cos_sin``.
        Body frame: the body vectors and heading (1, 0), i.e. a controller is evaluated
        in the frame attached to the robot at that instant; one that is equivariant to
        rotations gives the same commands in both (:mod:`rowbot_baselines.base`).
        Fields that have them already are returned as they are."""
        if "heading" in fields:
            return fields
        out = dict(fields)
        for name, field_name in FRAME_VECTORS[self.frame].items():
            out[name] = fields[field_name]
        if self.frame == "world":
            out["heading"] = fields["heading_cos_sin"]
        else:
            shape = fields["velocity"].shape
            heading = np.zeros(shape, dtype=fields["velocity"].dtype)
            heading[..., 0] = 1.0
            out["heading"] = heading
        return out

    def space(self) -> spaces.Box:
        """The observation space: unbounded except cos/sin in [-1, 1]."""
        low = np.full(self.size, -np.inf, dtype=np.float32)
        high = np.full(self.size, np.inf, dtype=np.float32)
        heading = self["heading_cos_sin" if self.frame == "world" else "heading_relative_cos_sin"]
        low[heading], high[heading] = -1.0, 1.0
        return spaces.Box(low, high, dtype=np.float32)

    def markdown_table(self) -> str:
        """The layout as a Markdown table (used in the README)."""
        rows = ["| index | name | unit | meaning |", "|---|---|---|---|"]
        for f in self.fields:
            s = self.slices[f.name]
            rows.append(f"| {s.start}:{s.stop} | `{f.name}` | {f.unit} | {f.description} |")
        return "\n".join(rows)
