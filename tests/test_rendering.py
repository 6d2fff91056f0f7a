"""The ``rgb_array`` frames of both environments, rendered at a few moments of a drive:
the properties :mod:`rowbot_env.rendering.frames` promises (a labelled 1 m scale bar out
of the scene, h never hidden, the field filling the frame, weeds of distinct colours a
few pixels wide)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import rowbot_baselines
from rowbot_env import FIGURE_EIGHT_ID, ROW_CROP_ID
from rowbot_env.rendering import frames as F

SMALL = {"n_rows": 2, "length": 3.0}
MOMENTS = (0, 5, 60, 150)


def drive(env_id: str, moments=MOMENTS, **kwargs):
    """The frames of ``env_id`` driven by the adaptive dynamic controller at ``moments``
    (steps), with the env."""
    env = gym.make(env_id, render_mode="rgb_array", **kwargs)
    obs, _ = env.reset(seed=0)
    policy = rowbot_baselines.make("adaptive_dynamic", env)
    out, k = [], 0
    for target in moments:
        while k < target:
            obs, *_ = env.step(policy.predict(obs)[0])
            k += 1
        out.append(env.render())
    return out, env


def mask(frame, color):
    return np.all(frame == np.asarray(color, dtype=np.uint8), axis=2)


def longest_run(m):
    """(length, row) of the longest horizontal run of True in ``m``."""
    best = (0, -1)
    for r, line in enumerate(m):
        padded = np.concatenate([[0], line.astype(np.int8), [0]])
        edges = np.flatnonzero(np.diff(padded))
        if len(edges):
            best = max(best, (int(np.max(edges[1::2] - edges[::2])), r))
    return best


def test_legend_colours_are_distinct():
    field = [F.WEED_AHEAD_COLOR, F.WEED_TREATED_COLOR, F.WEED_MISSED_COLOR, F.ROUTE_COLOR,
             F.ROBOT_HEADING_COLOR, F.PATH_COLOR, F.ROW_COLOR, F.SOIL_COLOR, F.NOZZLE_COLOR]
    eight = [F.REFERENCE_COLOR, F.PATH_COLOR, F.TARGET_COLOR, F.POINT_COLOR,
             F.HEADING_COLOR, F.SCALE_COLOR]
    for colours in (field, eight):
        c = np.asarray(colours, dtype=float)
        d = np.linalg.norm(c[:, None] - c[None], axis=2) + 1e3 * np.eye(len(c))
        assert d.min() > 40, colours


def test_figure_eight_frames_show_h_a_legend_and_a_1_m_scale_bar():
    frames, env = drive(FIGURE_EIGHT_ID)
    task = env.unwrapped.task
    ref = task.trajectory.sample(np.linspace(0.0, task.trajectory.period_s, 400))[:, 0, :]
    for frame in frames:
        assert frame.shape == (500, 500, 3)
        # the scale bar: 1 m at the scene's scale, in the legend below the scene
        bar, bar_row = longest_run(mask(frame, F.SCALE_COLOR))
        scene = frame[:bar_row - 8]
        assert np.all(frame[bar_row - 12:bar_row - 5] == 255)  # a gap: no overlap
        grey = np.nonzero(mask(scene, F.REFERENCE_COLOR))
        px_per_m = (grey[1].max() - grey[1].min()) / np.ptp(ref[:, 0])
        assert bar == pytest.approx(px_per_m, rel=0.03)
        # h: a black dot drawn last, never under the reference point's ring
        assert mask(scene, F.POINT_COLOR).sum() >= 13
        assert mask(scene, F.TARGET_COLOR).sum() >= 10


def test_h_at_the_reference_point_stays_visible_inside_its_ring():
    ref = np.array([[0.0, 0.0], [1.0, 1.0]])
    frame = F.draw_scene(ref, ref[:1], [0.5, 0.5, 0.3, 0.0, 0.0], (0.5, 0.5), 0.2,
                         (-0.2, 1.2, -0.2, 1.2))
    scene = frame[:longest_run(mask(frame, F.SCALE_COLOR))[1] - 8]
    dot = np.argwhere(mask(scene, F.POINT_COLOR))
    ring = np.argwhere(mask(scene, F.TARGET_COLOR))
    assert len(dot) >= 13 and len(ring) >= 10
    assert np.allclose(dot.mean(axis=0), ring.mean(axis=0), atol=1.5)
    assert np.linalg.norm(ring - ring.mean(axis=0), axis=1).min() >= 3  # hollow


def field_part(frame):
    """The rows of the frame above its legend strip (the field's soil reaches column 0,
    the legend's white does not)."""
    soil = mask(frame[:, :1], F.SOIL_COLOR)[:, 0]
    return frame[: np.flatnonzero(soil).max() + 1], frame[np.flatnonzero(soil).max() + 1:]


@pytest.mark.parametrize("field", [None, SMALL], ids=["default_field", "small_field"])
def test_row_crop_frames_fill_the_frame_with_visible_weeds_and_a_clear_scale_bar(field):
    kwargs = {} if field is None else {"field": field}
    frames, env = drive(ROW_CROP_ID, (0, 150, 400), **kwargs)
    for k, frame in enumerate(frames):
        scene, legend = field_part(frame)
        h, w = frame.shape[:2]
        assert w == 900 and 0 < legend.shape[0] <= 40
        # the field (route and rows) spans most of the frame
        route = np.argwhere(mask(scene, F.ROUTE_COLOR) | mask(scene, F.ROW_COLOR)
                            | mask(scene, F.PATH_COLOR))
        box = np.ptp(route, axis=0) + 1
        assert box[0] * box[1] >= 0.3 * h * w  # was 0.17 (a square frame)
        assert box[1] >= 0.75 * w
        # weeds: dots of 5 px across at least, in their colours
        ahead = mask(scene, F.WEED_AHEAD_COLOR)
        assert ahead.sum() > 0
        rows = np.flatnonzero(ahead.any(axis=1))
        assert np.ptp(rows) >= 4 or len(rows) >= 5
        if k > 0:
            assert mask(scene, F.WEED_TREATED_COLOR).sum() > 0
        # the robot's body and heading bar are in the field, the scale bar below it
        body = np.argwhere(mask(scene, F.BODY_COLOR))
        assert len(body) and mask(scene, F.ROBOT_HEADING_COLOR).sum() > 0
        bar, _ = longest_run(mask(legend, F.SCALE_COLOR))
        row_cols = np.nonzero(mask(scene, F.ROW_COLOR))[1]
        length = 10.0 if field is None else SMALL["length"]
        row_px = row_cols.max() - row_cols.min() - 2 * 2  # the rows' lines: 2 px radius
        assert bar == pytest.approx(row_px / length, rel=0.03)
        assert longest_run(mask(scene, F.SCALE_COLOR))[0] < 0.5 * bar


def test_row_crop_frame_draws_missed_treated_and_ahead_weeds_apart():
    frames, env = drive(ROW_CROP_ID, (40,), field=SMALL)
    u = env.unwrapped
    spec = u.field_spec
    weeds = np.array([[0.5, 0.0], [1.0, 0.0], [1.5, 0.0]])
    frame = F.draw_field_scene(spec.field, spec.route.polyline(), [], [0.0, 0.0, 0.0],
                               u.task.a, spec.track_width, spec.nozzle_width, weeds,
                               np.array([True, False, False]), np.array([True, True, False]))
    scene, _ = field_part(frame)
    for color in (F.WEED_TREATED_COLOR, F.WEED_MISSED_COLOR, F.WEED_AHEAD_COLOR):
        assert mask(scene, color).sum() >= 13  # one 5-px dot each
