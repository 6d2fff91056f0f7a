"""Docs that run: every Python block of README.md and docs/*.md is executed, the blocks of
one file in order in one namespace (a later block may use what an earlier one made), in
a temporary working folder. A block that fails names its file and line."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
BLOCK = re.compile(r"^```python\n(.*?)^```", re.S | re.M)


def python_blocks(path: Path) -> list[tuple[int, str]]:
    """``(line, source)`` of every fenced ``python`` block of ``path``."""
    text = path.read_text()
    return [(text.count("\n", 0, m.start()) + 1, m.group(1)) for m in BLOCK.finditer(text)]


def test_the_docs_have_python_blocks():
    assert python_blocks(ROOT / "README.md"), "README.md has no python block"


@pytest.mark.parametrize("path", [p for p in DOCS if python_blocks(p)],
                         ids=lambda p: p.name)
def test_every_python_block_runs(path, tmp_path, monkeypatch, capsys):
    pytest.importorskip("stable_baselines3")
    monkeypatch.chdir(tmp_path)
    namespace: dict[str, object] = {"__name__": "__docs__"}
    for line, source in python_blocks(path):
        code = compile(source, f"{path.name}:{line}", "exec")
        try:
            exec(code, namespace)  # noqa: S102 (the project's own documentation)
        except Exception as why:
            pytest.fail(f"the python block at {path.name}:{line} fails: {why!r}")
