"""The layout shows the architecture: dependencies point one way (scripts -> agents ->
baselines -> rowbot_env; inside rowbot_env, tasks and environments on a simulation core
that imports none of them), every module name and public class name is unique in the
project. Read from the source with ``ast`` (imports inside functions count too)."""

from __future__ import annotations

import ast
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = {"rowbot_env": "rowbot_env", "rowbot_baselines": "baselines",
            "rowbot_agents": "agents", "rowbot_scripts": "scripts"}
"""Installed package name: its folder."""
LAYERS = ["rowbot_env", "rowbot_baselines", "rowbot_agents", "rowbot_scripts"]
"""Each may import only those before it (and itself)."""


def modules() -> dict[str, Path]:
    """Dotted module name (installed names) of every project module: its file."""
    found = {}
    for package, folder in PACKAGES.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = path.relative_to(ROOT / folder).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            found[".".join((package, *parts))] = path
    return found


def imported(module: str, path: Path) -> set[str]:
    """Absolute names of the modules ``module`` imports (relative imports resolved)."""
    tree = ast.parse(path.read_text())
    package = module if path.name == "__init__.py" else module.rsplit(".", 1)[0]
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")
                anchor = anchor[:len(anchor) - (node.level - 1)]
                base = ".".join([*anchor, base] if base else anchor)
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


def project_imports(module: str, path: Path) -> set[str]:
    return {n for n in imported(module, path) if n.split(".")[0] in PACKAGES}


def test_the_packages_depend_one_way():
    for module, path in modules().items():
        layer = LAYERS.index(module.split(".")[0])
        for name in project_imports(module, path):
            assert LAYERS.index(name.split(".")[0]) <= layer, (
                f"{module} imports {name}: dependencies point scripts -> agents -> "
                f"baselines -> rowbot_env")


@pytest.mark.parametrize("inner,outer", [
    ("rowbot_env.simulation", ("rowbot_env.envs", "rowbot_env.tasks", "rowbot_env.rendering",
                               "rowbot_env.registration")),
    ("rowbot_env.envs", ("rowbot_env.tasks", "rowbot_env.registration")),
    ("rowbot_env.tasks.figure_eight", ("rowbot_env.tasks.row_crop",)),
    ("rowbot_env.tasks.row_crop", ("rowbot_env.tasks.figure_eight",)),
])
def test_the_simulation_core_imports_no_task(inner, outer):
    for module, path in modules().items():
        if module == inner or module.startswith(inner + "."):
            bad = sorted(n for n in project_imports(module, path)
                         if any(n == o or n.startswith(o + ".") for o in outer))
            assert not bad, f"{module} imports {bad}, which must not be below {inner}"


def test_module_names_are_unique_in_the_project():
    names = Counter(path.name for path in modules().values() if path.name != "__init__.py")
    assert not [n for n, c in names.items() if c > 1]


def test_public_class_names_are_unique_in_the_project():
    seen: dict[str, str] = {}
    for module, path in modules().items():
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
                assert node.name not in seen, (
                    f"class {node.name} in {module} and in {seen[node.name]}")
                seen[node.name] = module


def test_no_flat_module_is_left_in_rowbot_env():
    """The top of rowbot_env holds only the package's entry points and shared helpers;
    everything else sits in a sub-package whose name says what it is."""
    top = sorted(p.name for p in (ROOT / "rowbot_env").glob("*.py"))
    assert top == ["__init__.py", "_typing.py", "metrics.py", "registration.py",
                   "validation.py"]


def test_import_and_the_single_env_stay_free_of_numba_torch_and_matplotlib():
    """``import rowbot_env`` and the figure eight's single env on floats import none of the
    heavy modules; the compiled loops are imported on the first batched (or row-crop) use."""
    import subprocess
    import sys

    probe = ("import sys, gymnasium as gym, rowbot_env\n"
             "env = gym.make('RowBot/FigureEight-v0'); env.reset(seed=0); env.step([0.1, 0.0])\n"
             "print(sorted(m for m in ('numba', 'torch', 'matplotlib', 'casadi',"
             " 'stable_baselines3') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stdout


def test_no_merge_or_editor_leftovers_are_tracked():
    """A ``.orig``/``.rej`` file from a merge or a ``~`` backup in git would install a stale copy
    of a module beside the real one."""
    import subprocess

    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                             check=False).stdout.split()
    leftovers = [name for name in tracked if name.endswith((".orig", ".rej", "~"))]
    assert not leftovers, f"tracked leftovers: {leftovers}"
