"""Learned agents and their tooling.

Kept light: importing ``agents`` imports neither torch nor Stable-Baselines3. The SB3
adapter loads on first use (``agents.SB3VecEnv``, ``agents.make_sb3_vec_env`` or ``from agents.sb3_vec import ...``).
"""

from __future__ import annotations

from typing import Any

__all__ = ["SB3VecEnv", "make_sb3_vec_env", "unbatch_infos"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from agents import sb3_vec

        return getattr(sb3_vec, name)
    raise AttributeError(f"module 'agents' has no attribute {name!r}")
