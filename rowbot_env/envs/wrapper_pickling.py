"""Gymnasium's stateless transform wrappers made picklable with the standard ``pickle``.

Gymnasium 1.x (checked on 1.4.0) builds the function of ``RescaleAction`` (through
``rescale_box``), ``ClipAction``, ``ClipReward``, ``DtypeObservation``,
``FlattenObservation`` and ``ReshapeObservation`` as a closure inside ``__init__``. The
standard ``pickle`` refuses a closure (``Can't pickle local object
'rescale_box.<locals>.backward'``), so an environment wrapped in one (the shipped PPO
agents train in ``RescaleAction``) could not be pickled, sent through a
``multiprocessing`` queue or saved with its wrappers (issue 19, item 5); cloudpickle and
``copy.deepcopy`` coped.

These wrappers hold nothing but their environment and what their constructor derives from
it and from its arguments, which they record (``gymnasium.utils.RecordConstructorArgs``).
So :func:`register` gives each of these exact classes (not their subclasses) a reduction in
:data:`copyreg.dispatch_table` that rebuilds the wrapper from its pickled environment and
its recorded arguments: ``pickle``, ``copy`` and cloudpickle all use it; nothing else of
the classes changes. Gymnasium has no such reduction of its own (none upstream as of
1.4.0), hence this module. Gymnasium's vector versions hold one of these single wrappers
(``VectorizeTransformAction``), so they pickle too.

``import rowbot_env`` registers them.
"""

from __future__ import annotations

import copyreg
from typing import Any

import gymnasium as gym
import gymnasium.wrappers as W

PICKLED_BY_ARGUMENTS: tuple[type[gym.Wrapper[Any, Any, Any, Any]], ...] = (
    W.RescaleAction, W.ClipAction, W.ClipReward, W.DtypeObservation, W.FlattenObservation,
    W.ReshapeObservation)
"""The Gymnasium wrappers :func:`register` makes picklable."""


def rebuild(cls: type[Any], env: gym.Env[Any, Any], kwargs: dict[str, Any]) -> Any:
    """``cls(env, **kwargs)``: a wrapper unpickled from its environment and arguments."""
    return cls(env, **kwargs)


def reduce_wrapper(wrapper: Any) -> Any:
    """The reduction of a wrapper of :data:`PICKLED_BY_ARGUMENTS`: rebuilt by
    :func:`rebuild` from its environment and its recorded constructor arguments."""
    kwargs = getattr(wrapper, "_saved_kwargs", None)
    if not isinstance(kwargs, dict):  # not built by its own constructor: as before
        return object.__reduce_ex__(wrapper, 2)
    return rebuild, (type(wrapper), wrapper.env, dict(kwargs))


def register() -> None:
    """Put :func:`reduce_wrapper` in :data:`copyreg.dispatch_table` for each class of
    :data:`PICKLED_BY_ARGUMENTS` (idempotent)."""
    for cls in PICKLED_BY_ARGUMENTS:
        copyreg.pickle(cls, reduce_wrapper)
