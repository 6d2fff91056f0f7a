"""Packaging: the folders baselines/, agents/ and scripts/ install as rowbot_baselines,
rowbot_agents and rowbot_scripts (PyPI has packages named baselines, agents and scripts:
installing ours under those names would overwrite or shadow them), the console commands
point at the installed modules, and no file edits ``sys.path``."""

from __future__ import annotations

import importlib
import importlib.metadata as md
import importlib.util
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DIST = "rowbot-env"
FOLDERS = {"rowbot_env": "rowbot_env", "rowbot_baselines": "baselines",
           "rowbot_agents": "agents", "rowbot_scripts": "scripts"}
"""Installed top-level name -> repository folder."""
TAKEN = ("baselines", "agents", "scripts")
"""Names other distributions own: nothing of ours may install under them."""
COMMANDS = {"rowbot-compare": "rowbot_scripts.compare:main",
            "rowbot-bench": "rowbot_scripts.bench:main",
            "rowbot-train": "rowbot_agents.train:main",
            "rowbot-identify": "rowbot_scripts.identify_log:main",
            "rowbot-synthetic-log": "rowbot_scripts.synthetic_log:main"}
SKIP_DIRS = {".git", ".venv", "build", "dist", "__pycache__", ".pytest_cache", ".ruff_cache",
             "results", "logs", ".mypy_cache", ".hypothesis"}


def project_files(*suffixes: str) -> list[Path]:
    out = []
    for path in REPO.rglob("*"):
        rel = path.relative_to(REPO)
        if any(part in SKIP_DIRS or part.endswith(".egg-info") for part in rel.parts):
            continue
        if path.is_file() and path.suffix in suffixes:
            out.append(path)
    return sorted(out)


def installed_distribution() -> md.Distribution:
    """The installed ``rowbot-env`` (its ``.dist-info`` in site-packages), not the
    ``rowbot_env.egg-info`` that an editable build leaves in the checkout: that one lists
    the source files and is found first when the checkout is on ``sys.path``
    (``python -m pytest`` from it)."""
    found = [d for d in md.distributions(name=DIST)
             if REPO != Path(d.locate_file("")).resolve()]
    assert found, f"{DIST} is not installed (pip install -e .)"
    return found[0]


def installed_top_level() -> set[str]:
    """Every top-level name the installed distribution makes importable: its
    ``top_level.txt``, the packages and modules in its ``RECORD`` (a wheel install),
    the mapping of an editable finder (``pip install -e``, setuptools' strict or lenient
    mode) and the packages in any folder a ``.pth`` file of it puts on ``sys.path``
    (setuptools' compat editable mode, which exposes the whole checkout)."""
    dist = installed_distribution()
    names = set((dist.read_text("top_level.txt") or "").split())
    for file in dist.files or []:
        parts = file.parts
        if parts[0] == ".." or parts[0].endswith(".dist-info") or parts[0] == "__pycache__":
            continue  # console scripts, metadata
        if len(parts) > 1:
            names.add(parts[0])
        elif file.name.startswith("__editable__") and file.name.endswith("_finder.py"):
            finder = importlib.import_module(file.stem)
            names |= set(finder.MAPPING) | set(getattr(finder, "NAMESPACES", {}))
        elif file.suffix == ".pth":
            for line in Path(file.locate()).read_text().splitlines():
                folder = Path(line.strip())
                if line.strip() and not line.startswith(("import", "#")) and folder.is_dir():
                    names |= {p.parent.name for p in folder.glob("*/__init__.py")}
                    names |= {p.stem for p in folder.glob("*.py")}
        elif file.suffix == ".py":
            names.add(file.stem)
    return names


def test_installed_top_level_names_are_the_four_rowbot_packages():
    names = installed_top_level()
    assert not names & set(TAKEN), f"installs {sorted(names & set(TAKEN))}"
    assert names == set(FOLDERS)


def test_every_package_folder_installs_under_its_rowbot_name():
    """Each folder with an ``__init__.py`` (sub-packages included) imports as the
    installed name and is that folder's file."""
    for installed, folder in FOLDERS.items():
        for init in sorted((REPO / folder).rglob("__init__.py")):
            rel = init.parent.relative_to(REPO / folder)
            name = ".".join((installed, *rel.parts))
            module = importlib.import_module(name)
            assert Path(module.__file__).resolve() == init.resolve(), name


def test_rowbot_packages_resolve_to_the_repository_away_from_it(tmp_path):
    """From another folder (no checkout on ``sys.path``): ``rowbot_*`` are this
    repository's folders, and ``baselines``, ``agents``, ``scripts`` are not ours."""
    code = (
        "import importlib.util, json, rowbot_baselines, rowbot_agents, rowbot_scripts\n"
        "mods = {m.__name__: m.__file__ for m in (rowbot_baselines, rowbot_agents, "
        "rowbot_scripts)}\n"
        f"taken = {{n: getattr(importlib.util.find_spec(n), 'origin', None) for n in {TAKEN!r}}}\n"
        "print(json.dumps([mods, taken]))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True,
                         capture_output=True, text=True).stdout
    import json

    mods, taken = json.loads(out)
    for name, path in mods.items():
        assert Path(path).resolve() == (REPO / FOLDERS[name] / "__init__.py").resolve()
    for name, origin in taken.items():
        assert origin is None or REPO not in Path(origin).resolve().parents, (name, origin)


def test_no_file_edits_sys_path():
    pattern = re.compile(r"\bsys\.path\s*(\.\s*(insert|append|extend)\b|\+=)")
    bad = [f"{p.relative_to(REPO)}:{i}" for p in project_files(".py")
           for i, line in enumerate(p.read_text().splitlines(), 1) if pattern.search(line)]
    assert not bad


def test_console_commands_resolve_to_callables():
    dist = installed_distribution()
    found = {ep.name: ep for ep in dist.entry_points.select(group="console_scripts")}
    assert {name: ep.value for name, ep in found.items()} == COMMANDS
    for ep in found.values():
        assert callable(ep.load()), ep


def test_no_text_names_the_old_module_paths():
    """Configs, docs, docstrings and messages name ``rowbot_agents.plants`` etc., never
    the folder names as modules (``agents.plants``), which are not installed."""
    old = re.compile(r"(?<![\w./-])(baselines|agents|scripts)\.[a-z_]")
    bad = [f"{p.relative_to(REPO)}:{i}: {line.strip()}"
           for p in project_files(".py", ".md", ".yml", ".json", ".toml", ".cff")
           if p.name != "test_packaging.py"
           for i, line in enumerate(p.read_text().splitlines(), 1) if old.search(line)]
    assert not bad


def test_config_wrappers_import():
    """Every ``env_wrapper`` of the shipped RL Zoo configs imports (the dotted names RL
    Zoo and ``rowbot-train`` resolve)."""
    yaml = pytest.importorskip("yaml")
    from rowbot_agents.train import import_name, wrapper_specs

    configs = sorted((REPO / "agents" / "configs").glob("*.yml"))
    assert configs
    for conf in configs:
        for env_id, entry in yaml.safe_load(conf.read_text()).items():
            for name, _ in wrapper_specs(entry.get("env_wrapper")):
                assert callable(import_name(name)), (conf.name, env_id, name)


def test_an_old_wrapper_name_says_where_it_went(tmp_path):
    """A config of before the rename (``agents.plants.RandomPlant``) fails with a message
    naming the installed package (run away from the checkout, whose folders would
    import as ``agents``)."""
    pytest.importorskip("yaml")
    code = ("import importlib.util\n"
            "from rowbot_agents.train import import_name\n"
            "assert importlib.util.find_spec('agents') is None, 'agents is importable'\n"
            "try:\n"
            "    import_name('agents.plants.RandomPlant')\n"
            "except ValueError as err:\n"
            "    print(err)\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, check=True,
                         capture_output=True, text=True).stdout
    assert "installed as 'rowbot_agents'" in out
