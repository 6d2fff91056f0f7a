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


def nav_pages(entries: object) -> list[str]:
    """Every page named in a MkDocs ``nav`` (nested lists and ``{title: page}`` maps)."""
    if isinstance(entries, str):
        return [entries]
    if isinstance(entries, dict):
        return [p for value in entries.values() for p in nav_pages(value)]
    if isinstance(entries, list):
        return [p for entry in entries for p in nav_pages(entry)]
    return []


def test_the_site_nav_lists_every_page_and_only_pages_that_exist():
    # mkdocs build --strict (.ci/run) fails on an omitted page too; this says so in the
    # test command already, with the line to add
    yaml = pytest.importorskip("yaml")
    config = yaml.safe_load((ROOT / "mkdocs.yml").read_text())
    listed = nav_pages(config["nav"])
    pages = sorted(str(p.relative_to(ROOT / "docs")) for p in (ROOT / "docs").rglob("*.md"))
    missing = [p for p in pages if p not in listed]
    assert not missing, f"add {missing} to nav: in mkdocs.yml (e.g. '  - Title: {missing[0]}')"
    absent = [p for p in listed if p not in pages]
    assert not absent, f"mkdocs.yml's nav names {absent}, which docs/ does not hold"
    assert len(listed) == len(set(listed)), "mkdocs.yml's nav names a page twice"
