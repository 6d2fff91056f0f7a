"""The crop field: defaults, construction from parameters, lines and a seed; clear errors."""

import math

import numpy as np
import pytest

from rowbot_env.tasks.row_crop.field import CropField


def test_defaults_are_virtual_maize_field_figures():
    f = CropField()
    assert f.n_rows == 4 and f.length == 10.0 and f.headland == 2.0
    assert f.offsets == (0.0, 0.75, 1.5, 2.25) and f.min_spacing == 0.75


def test_frames_round_trip_and_lateral_sign():
    f = CropField.regular(n_rows=3, spacing=0.5, origin=(1.0, 2.0), heading=0.7)
    pts = np.random.default_rng(0).normal(size=(10, 2))
    np.testing.assert_allclose(f.to_world(f.to_field(pts)), pts, atol=1e-12)
    start, end = f.row_line(1)
    assert math.isclose(np.hypot(*(end - start)), f.length)
    left = start + 0.1 * f.normal
    assert math.isclose(float(f.lateral_offset(1, left)), 0.1)
    assert f.contains(start) and not f.contains(start - 3.0 * f.direction)


def test_from_lines_matches_regular():
    f = CropField.regular(n_rows=3, spacing=0.8, origin=(2.0, -1.0), heading=-1.2)
    g = CropField.from_lines(f.row_lines().tolist(), headland=f.headland)
    np.testing.assert_allclose(g.offsets, f.offsets, atol=1e-12)
    assert math.isclose(g.length, f.length) and math.isclose(g.heading, f.heading)
    np.testing.assert_allclose(g.origin, f.origin)


@pytest.mark.parametrize("lines, word", [
    ([((0, 0), (10, 0)), ((0, 1), (10, 1.5))], "parallel"),
    ([((0, 0), (10, 0)), ((10, 1), (0, 1))], "parallel"),
    ([((0, 0), (10, 0)), ((0, 1), (9, 1))], "equal lengths"),
    ([((0, 0), (10, 0)), ((1, 1), (11, 1))], "perpendicular"),
    ([((0, 1), (10, 1)), ((0, 0), (10, 0))], "right to left"),
    ([], "at least one row"),
])
def test_from_lines_rejects_bad_rows(lines, word):
    with pytest.raises(ValueError, match=word):
        CropField.from_lines(lines)


@pytest.mark.parametrize("kwargs, word", [
    ({"n_rows": 0}, "n_rows"), ({"spacing": -0.75}, "spacing"), ({"spacing": 0.0}, "spacing"),
    ({"length": -1.0}, "length"), ({"headland": 0.0}, "headland"), ({"n_rows": 2.5}, "n_rows"),
])
def test_regular_rejects_bad_parameters(kwargs, word):
    with pytest.raises(ValueError, match=word):
        CropField.regular(**kwargs)


def test_unordered_offsets_are_rejected():
    with pytest.raises(ValueError, match="increase strictly"):
        CropField(offsets=(0.0, 0.75, 0.75))


def test_generate_is_seeded_and_small():
    a = CropField.generate(np.random.default_rng(3))
    b = CropField.generate(np.random.default_rng(3))
    assert a == b and a != CropField.generate(np.random.default_rng(4))
    assert 10.0 <= a.length <= 12.0
    assert np.all(np.abs(np.diff(a.offsets) - 0.75) <= 0.03)
    with pytest.raises(TypeError, match="Generator"):
        CropField.generate(3)


def test_row_at_finds_the_strip_of_each_row_and_the_headland():
    f = CropField.regular(n_rows=3, spacing=0.5, origin=(1.0, 2.0), heading=2.0)
    fl = np.array([[5.0, 0.0], [5.0, 0.24], [5.0, 0.26], [5.0, 1.2], [5.0, 1.26],
                   [-0.1, 0.5], [10.1, 0.5], [0.01, -0.2]])
    np.testing.assert_array_equal(f.row_at(f.to_world(fl)), [0, 0, 1, 2, -1, -1, -1, 0])


def test_core_modules_do_not_import_the_environments():
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "rowbot_env" / "tasks" / "row_crop"
    for name in ("field.py", "route.py", "spray.py"):
        tree = ast.parse((root / name).read_text())
        imported = [n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        imported += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        assert not [m for m in imported if m and m.startswith("rowbot_env.envs")], name
