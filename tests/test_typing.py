"""The type checker on the packages, and how much of their signatures says ``Any``.

mypy is pinned in the ``dev`` extra and configured in ``[tool.mypy]`` of pyproject.toml.
"""

from __future__ import annotations

import ast
import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("rowbot_env", "baselines")

MAX_ANY_SHARE = 0.20
"""Largest share of ``Any`` parameters allowed (see :func:`test_any_parameters_are_rare`)."""


def test_mypy_reports_no_error():
    """``mypy`` with the project's configuration finds nothing in the packages. Skipped
    only where mypy is not installed (it is in the dev extra, which CI installs)."""
    api = pytest.importorskip("mypy.api")
    cwd = os.getcwd()
    try:
        os.chdir(ROOT)  # the configuration's paths are relative to the project root
        stdout, stderr, status = api.run(["--config-file", str(ROOT / "pyproject.toml")])
    finally:
        os.chdir(cwd)
    assert status == 0, f"mypy failed:\n{stdout}{stderr}"


def any_parameters(paths: list[Path]) -> tuple[int, int]:
    """``(parameters, parameters annotated with Any)`` of every function and method in
    ``paths``; ``self`` and ``cls`` are not counted, ``*args`` and ``**kwargs`` are. An
    annotation counts as ``Any`` if its text names ``Any`` anywhere (``dict[str, Any]``
    too)."""
    total = with_any = 0
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            args = node.args
            params = [*args.posonlyargs, *args.args, *args.kwonlyargs]
            params += [p for p in (args.vararg, args.kwarg) if p is not None]
            for param in params:
                if param.arg in ("self", "cls"):
                    continue
                total += 1
                if param.annotation is not None and "Any" in ast.unparse(param.annotation):
                    with_any += 1
    return total, with_any


def test_any_parameters_are_rare():
    """At most :data:`MAX_ANY_SHARE` of the parameters in ``rowbot_env`` and ``baselines``
    are annotated ``Any``.

    Measured when this test was written: 135 of 688 parameters (19.6 %), down from 179
    of 683 (26.2 %). Of the 135, 7 are outside the simulation core (keyword gains and
    configuration dicts whose values are of many kinds, and Gymnasium's own ``Any``);
    128 are in the core modules (core, dynamics, outputs, the environments), where the
    formulas written once for floats and arrays can take ``rowbot_env._typing.Real`` or
    the TypeVar ``R`` instead. Lower the bound as they do."""
    paths = sorted(p for package in PACKAGES for p in (ROOT / package).rglob("*.py"))
    total, with_any = any_parameters(paths)
    assert total > 0
    assert with_any / total < MAX_ANY_SHARE, (
        f"{with_any} of {total} parameters are annotated Any "
        f"({with_any / total:.1%}, bound {MAX_ANY_SHARE:.0%})")
