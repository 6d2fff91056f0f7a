"""Learned agents and their tooling.

Kept light: importing ``rowbot_agents`` (the folder ``agents/``) imports neither torch nor Stable-Baselines3. The SB3
adapter loads on first use (``rowbot_agents.SB3VecEnv``, ``rowbot_agents.make_sb3_vec_env`` or ``from rowbot_agents.sb3_vec import ...``).

``rowbot_agents.load(name)`` gives a shipped learned agent (``rowbot_agents.pretrained.available()``)
with the baselines' ``predict``; ``rowbot_agents.load(path, trust=True)`` a user's own SB3 zip.
Loading an SB3 zip unpickles it, which can run arbitrary code: load only files you trust.

``rowbot_agents.export(name_or_model, path)`` writes an agent as one ONNX file (observation
to command; a residual agent's correction only: its baseline stays outside), see
:mod:`rowbot_agents.onnx_export`; it needs the ``export`` extra.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SB3VecEnv", "export", "load", "make_sb3_vec_env", "unbatch_infos"]


def load(name: str, env: Any = None, *, trust: bool = False) -> Any:
    """A learned agent with the baselines' ``predict(obs, state, episode_start,
    deterministic)`` (normalisation, frame stacking and a residual baseline inside).

    Arguments:
        name: a shipped agent (``rowbot_agents.pretrained.available()``), or the path of a
            user's own SB3 ``.zip`` (then ``trust=True`` is required).
        env: the environment a residual agent's baseline is built for (default: the
            task's nominal environment).
        trust: allow loading a file that is not shipped. Loading unpickles it, which can
            run arbitrary code: only for files you trust.
    """
    from . import pretrained

    if name in pretrained.available():
        return pretrained.load(name, env=env)
    if str(name).endswith(".zip"):
        from .policy import load_zip

        return load_zip(name, env, trust=trust)
    raise ValueError(f"unknown agent {name!r}; shipped agents: {pretrained.available()}, "
                     f"or the path of an SB3 .zip with trust=True")


def export(name_or_model: Any, path: Any, *, env: Any = None, trust: bool = False,
           verbose: bool = False) -> Any:
    """Write an agent as an ONNX file (see :func:`rowbot_agents.onnx_export.export`)."""
    from .onnx_export import export as export_onnx

    return export_onnx(name_or_model, path, env=env, trust=trust, verbose=verbose)


def __getattr__(name: str) -> Any:
    if name in ("SB3VecEnv", "make_sb3_vec_env", "unbatch_infos"):
        from . import sb3_vec

        return getattr(sb3_vec, name)
    raise AttributeError(f"module 'rowbot_agents' has no attribute {name!r}")
