"""The shipped learned agents: ``available()`` names them, ``load(name)`` loads one.

Each agent is ``<name>.zip`` (the SB3 model, no replay buffer), ``<name>.npz``
(observation normalisation), ``<name>.json`` (pipeline, training settings and evaluation)
and ``<name>.md`` (the model card). They are the project's own files; a user's own zip
goes through ``rowbot_agents.load(path, trust=True)`` instead.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

DIRECTORY = Path(__file__).resolve().parent


def available() -> list[str]:
    """Names of the shipped agents (a ``.zip`` with its ``.json``), sorted."""
    return sorted(p.stem for p in DIRECTORY.glob("*.zip") if p.with_suffix(".json").exists())


def load(name: str, env: Any = None) -> Any:
    """The shipped agent ``name`` as an :class:`rowbot_agents.policy.AgentPolicy` (``env``: the
    environment a residual agent's baseline runs on; default the task's nominal one)."""
    names = available()
    if name not in names:
        raise ValueError(f"unknown agent {name!r}; shipped agents: {names}")
    from ..policy import load_shipped

    return load_shipped(DIRECTORY, name, env)


def card(name: str) -> dict[str, Any]:
    """The model card of ``name`` (its ``.json``)."""
    import json

    if name not in available():
        raise ValueError(f"unknown agent {name!r}; shipped agents: {available()}")
    return json.loads((DIRECTORY / f"{name}.json").read_text())
