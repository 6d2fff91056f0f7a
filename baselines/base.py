"""What every baseline shares: the environment's declared configuration, the
Stable-Baselines3 ``predict`` protocol on batches, per-environment memory reset at
episode starts, saturation to the command limits, and gain handling.

A baseline acts on the observation only (read by name through
:class:`rowbot_env.simulation.observation.ObservationLayout`) plus the configuration the
environment declares (``dt``, ``a``, ``command_limit``, ``observation_layout``), never
on the true state or the true theta in ``info``.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, TypeVar, Union, cast

import gymnasium as gym
import numpy as np
from numpy.typing import ArrayLike

from rowbot_env.simulation.observation import FRAME_VECTORS, ObservationLayout
from rowbot_env.validation import float_vector, positive_float

Fields = Mapping[str, np.ndarray]
"""The observation of a batch by field name, each of shape ``(n_envs, size)``, float64,
with the frame-neutral entries of
:meth:`rowbot_env.simulation.observation.ObservationLayout.frame_fields`:
``position_error``, ``reference_velocity``, ``reference_acceleration`` and ``heading`` in
the frame the observation gives (the world frame on the -v0 ids, the robot's body frame
on the -v1 ids, where the heading is (1, 0)). A controller computes with these, so it
runs on both; one that is equivariant to rotations gives the same commands on both (to
float32 round-off of the observation), one that is not (eq. 8 saturates each axis
separately) is evaluated in the observation's frame."""

CONTEXT_ATTRIBUTES = ("dt", "a", "command_limit", "observation_layout")
_T = TypeVar("_T")
Num = TypeVar("Num", float, np.ndarray)
"""One component of a formula written once for both paths of :meth:`BaselineController.predict`:
a Python float (one env) or a column ``(n_envs,)`` of a batch."""


class AttributeSource(Protocol):
    """A vector environment read through ``get_attr``: one value per sub-environment
    (Gymnasium's ``SyncVectorEnv``/``AsyncVectorEnv``, a Stable-Baselines3 ``VecEnv``)."""

    def get_attr(self, name: str, /) -> Sequence[Any]: ...


class VecEnvLike(AttributeSource, Protocol):
    """A Stable-Baselines3 ``VecEnv`` as :func:`controller_context` duck-types it (SB3 is
    not imported): ``get_attr``, ``env_method`` and ``num_envs``."""

    num_envs: int
    env_method: Callable[..., Any]


@dataclass(frozen=True)
class ControllerContext:
    """The configuration an environment declares and a baseline may use.

    Attributes:
        dt: control period [s]; filters and reference models are discretised for it.
        a: distance from the wheel axle to the controlled point h [m] (Fig. 2, eq. 5).
        command_limit: ``(|u_ref| max [m/s], |omega_ref| max [rad/s])``; every command is
            saturated to it, as the motor controller does.
        layout: the observation layout (named slices).
    """

    dt: float
    a: float
    command_limit: tuple[float, float]
    layout: ObservationLayout

    def __post_init__(self) -> None:
        object.__setattr__(self, "dt", positive_float("dt", self.dt))
        object.__setattr__(self, "a", positive_float("a", self.a, allow_zero=True))
        limits = float_vector("command_limit", self.command_limit, 2)
        for i, v in enumerate(limits):
            positive_float(f"command_limit[{i}]", v)
        object.__setattr__(self, "command_limit", limits)
        if not isinstance(self.layout, ObservationLayout):
            raise TypeError(f"layout must be an rowbot_env ObservationLayout, got {self.layout!r}")
        missing = [f.name for f in self.layout.tracking_fields
                   if f.name not in self.layout.slices]
        if missing:
            raise ValueError(f"the observation layout lacks the fields {missing}")


def _same_everywhere(name: str, values: Iterable[_T]) -> _T:
    """The one value of a per-environment attribute list, or ``ValueError``."""
    values = list(values)
    if not values:
        raise ValueError(f"the vector environment returned no value for {name!r}")
    key: Callable[[Any], object] = (  # an ObservationLayout compares by its slices
        (lambda v: (v.size, tuple(v.slices.items()))) if name == "observation_layout"
        else (lambda v: v))
    if any(key(v) != key(values[0]) for v in values[1:]):
        raise ValueError(f"the sub-environments differ in {name!r} ({values!r}); a baseline "
                         f"needs one configuration for the whole batch")
    return values[0]


def _read_attributes(source: object, getter: Callable[[str], Any]) -> dict[str, Any]:
    try:
        return {name: getter(name) for name in CONTEXT_ATTRIBUTES}
    except AttributeError as err:
        raise TypeError(f"{source!r} does not declare {list(CONTEXT_ATTRIBUTES)} ({err}); "
                        f"is it a rowbot_env environment?") from None


EnvLike = Union[ControllerContext, gym.Env, gym.vector.VectorEnv, VecEnvLike]
"""What :func:`controller_context` reads a configuration from."""


def controller_context(env: EnvLike) -> ControllerContext:
    """Extract the :class:`ControllerContext` from any of

    * a ``ControllerContext`` (returned as is);
    * a Gymnasium ``Env``, possibly wrapped (read from ``env.unwrapped``);
    * a Gymnasium ``VectorEnv`` (from ``gym.make_vec``): the attributes exposed on the
      vector environment itself if it has them, else ``env.get_attr(name)``;
    * a Stable-Baselines3 ``VecEnv`` (duck-typed on ``get_attr``/``env_method``, SB3 is
      not imported): ``env.get_attr(name)``.

    Per-environment values must agree. Raises ``TypeError`` for anything else.
    """
    if isinstance(env, ControllerContext):
        return env
    if isinstance(env, gym.vector.VectorEnv):
        base = env.unwrapped
        if all(hasattr(base, name) for name in CONTEXT_ATTRIBUTES):
            values = _read_attributes(env, lambda name: getattr(base, name))
        else:
            # a VectorEnv whose sub-environments hold the attributes has get_attr (the
            # base class declares none)
            source = cast(AttributeSource, env)
            values = _read_attributes(
                env, lambda name: _same_everywhere(name, source.get_attr(name)))
    elif isinstance(env, gym.Env):
        values = _read_attributes(env, lambda name: getattr(env.unwrapped, name))
    elif hasattr(env, "get_attr") and hasattr(env, "env_method") and hasattr(env, "num_envs"):
        values = _read_attributes(env, lambda name: _same_everywhere(name, env.get_attr(name)))
    else:
        raise TypeError(f"env must be a ControllerContext, a gymnasium Env or VectorEnv, or a "
                        f"Stable-Baselines3 VecEnv; got {type(env).__name__}")
    return ControllerContext(dt=values["dt"], a=values["a"],
                             command_limit=values["command_limit"],
                             layout=values["observation_layout"])


# --------------------------------------------------------------------- batches
def as_batch(observation: ArrayLike, layout: ObservationLayout) -> tuple[np.ndarray, bool]:
    """``observation`` as a float64 array ``(n_envs, obs_dim)`` and whether it was a single
    ``(obs_dim,)`` observation; ``ValueError`` for a wrong shape or a non-finite entry."""
    obs = np.asarray(observation, dtype=np.float64)
    single = obs.ndim == 1
    if single:
        obs = obs[None, :]
    if obs.ndim != 2 or obs.shape[1] != layout.size or obs.shape[0] == 0:
        raise ValueError(f"observation must have shape ({layout.size},) or (n_envs, "
                         f"{layout.size}) with n_envs >= 1, got shape "
                         f"{np.shape(observation)}")
    if not np.all(np.isfinite(obs)):
        raise ValueError("observation must be finite; got NaN or inf entries")
    return obs, single


def episode_starts(episode_start: ArrayLike | None, n_envs: int) -> np.ndarray:
    """``episode_start`` (``None``, a bool, or one bool per env) as a bool array
    ``(n_envs,)``; ``None`` means no env starts (a memory is still sized on first use)."""
    if episode_start is None:
        return np.zeros(n_envs, dtype=bool)
    starts = np.asarray(episode_start, dtype=bool).reshape(-1)
    if starts.size == 1:
        return np.full(n_envs, bool(starts[0]))
    if starts.shape != (n_envs,):
        raise ValueError(f"episode_start must be None, a bool or {n_envs} bools (one per "
                         f"observation), got shape {np.shape(episode_start)}")
    return starts


class BatchMemory:
    """Named per-environment arrays, each of shape ``(n_envs, *row.shape)``.

    :meth:`sync` sizes them from the batch (a new batch size re-initialises every row)
    and puts the rows of the environments that start an episode back to their initial
    value. Read and write them as ``memory["name"]``.
    """

    def __init__(self, **initial: ArrayLike) -> None:
        self._initial = {k: np.asarray(v, dtype=np.float64) for k, v in initial.items()}
        self._arrays: dict[str, np.ndarray] = {}
        self.n_envs = 0

    def sync(self, starts: np.ndarray) -> np.ndarray:
        """Size the memory for ``len(starts)`` envs and reset the rows where ``starts``;
        returns the mask of rows that were (re)initialised."""
        n = len(starts)
        if n != self.n_envs:
            self._arrays = {k: np.repeat(v[None], n, axis=0) for k, v in self._initial.items()}
            self.n_envs = n
            return np.ones(n, dtype=bool)
        if starts.any():
            for k, v in self._initial.items():
                self._arrays[k][starts] = v
        return starts

    def sync_one(self, start: bool) -> bool:
        """:meth:`sync` for a batch of one env, without the arrays of a mask: whether
        its row was (re)initialised."""
        if self.n_envs != 1:
            self._arrays = {k: v[None].copy() for k, v in self._initial.items()}
            self.n_envs = 1
            return True
        if start:
            for k, v in self._initial.items():
                self._arrays[k][0] = v
        return start

    def clear(self) -> None:
        """Forget every env: the next :meth:`sync` initialises all rows."""
        self._arrays, self.n_envs = {}, 0

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in self._arrays:  # not sized yet: no env
            return np.empty((0,) + self._initial[name].shape)
        return self._arrays[name]

    def __setitem__(self, name: str, value: np.ndarray) -> None:
        self._arrays[name] = value


# ----------------------------------------------------------------------- gains
def positive_gain(name: str, value: object) -> float:
    """A gain that must be a finite float > 0 (``ValueError`` otherwise)."""
    if isinstance(value, bool):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")  # noqa: TRY004
    return positive_float(name, value)


def non_negative_gain(name: str, value: object) -> float:
    """A gain that must be a finite number >= 0; a string or a bool is refused, as by the
    other gains (``ValueError`` naming ``name``)."""
    return positive_float(name, value, allow_zero=True)


def positive_gains(name: str, value: ArrayLike, length: int) -> np.ndarray:
    """A scalar (used for all) or ``length`` gains, each finite and > 0, as an array."""
    if np.ndim(value) == 0:
        value = [positive_gain(name, value)] * length
    values = float_vector(name, value, length)
    for i, v in enumerate(values):
        positive_gain(f"{name}[{i}]", v)
    return np.array(values)


class Component:
    """Something configured by keyword gains, possibly built from ``parts`` whose gains
    it forwards (the adaptive dynamic controller is a dynamic controller plus an
    estimator, sec. III-D)."""

    parts: ClassVar[tuple[type[Component], ...]] = ()
    part_defaults: ClassVar[Mapping[str, Any]] = {}
    """Defaults of the parts' gains that this component overrides (its own tuning)."""

    @classmethod
    def with_part_defaults(cls, gains: Mapping[str, Any]) -> dict[str, Any]:
        """``gains`` completed by :attr:`part_defaults`."""
        return {**cls.part_defaults, **gains}

    @classmethod
    def gain_names(cls) -> tuple[str, ...]:
        """Every keyword gain this component accepts, its parts' included."""
        own = [p.name for p in inspect.signature(cls.__init__).parameters.values()
               if p.kind is inspect.Parameter.KEYWORD_ONLY]
        for part in cls.parts:
            own.extend(part.gain_names())
        return tuple(sorted(set(own)))

    @classmethod
    def check_gains(cls, gains: Mapping[str, object]) -> None:
        """``TypeError`` naming the unknown gains and listing the valid ones."""
        unknown = sorted(set(gains) - set(cls.gain_names()))
        if unknown:
            raise TypeError(f"unknown gain(s) {unknown} for {cls.__name__}; valid gains: "
                            f"{list(cls.gain_names())}")


# ------------------------------------------------------------------ controllers
_ROW_DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def single_row(observation: object, size: int) -> list[float] | None:
    """The observation of one env as a list of Python floats, when ``observation`` is a
    float32/float64 array of shape ``(size,)`` or ``(1, size)`` whose entries are all
    finite; ``None`` for anything else (:func:`as_batch` then converts it or refuses it).

    A float32 entry becomes the float64 that ``np.asarray(obs, dtype=np.float64)`` gives
    (the conversion is exact), so both paths see the same numbers."""
    if (type(observation) is not np.ndarray or observation.size != size
            or observation.dtype not in _ROW_DTYPES
            or not (observation.ndim == 1 or observation.shape == (1, size))):
        return None
    row: list[float] = observation.reshape(-1).tolist()
    # a finite sum means every entry is finite (a NaN or an inf propagates); a sum that
    # overflows leaves the exact check to as_batch
    return row if math.isfinite(sum(row)) else None


def episode_start_one(episode_start: ArrayLike | None) -> bool:
    """:func:`episode_starts` for one env, as a bool."""
    if episode_start is None:
        return False
    if isinstance(episode_start, (bool, np.bool_)):
        return bool(episode_start)
    if (type(episode_start) is np.ndarray and episode_start.dtype == np.bool_
            and episode_start.size == 1):
        return bool(episode_start.reshape(-1)[0])
    return bool(episode_starts(episode_start, 1)[0])


def non_finite_command(controller: object, action: np.ndarray, obs: np.ndarray,
                       env: int) -> ValueError:
    """The error of a non-finite command ``action`` computed for env ``env`` from
    ``obs``."""
    return ValueError(
        f"{type(controller).__name__}.predict computed a non-finite command {action} "
        f"for env {env} from the observation {obs}: the observation is outside "
        f"what the controller's arithmetic can take (or its internal state "
        f"diverged); check the observation or reset the episode")


class BaselineController(Component):
    """Base of the paper's controllers as policies.

    Subclasses implement :meth:`act` on the fields of a batch; this class gives them
    Stable-Baselines3's ``predict`` protocol, so that
    ``stable_baselines3.common.evaluation.evaluate_policy(controller, env)`` runs them on
    a single env or a ``VecEnv``. Controllers with memory hold it in
    :class:`BatchMemory` objects listed by :meth:`memories`: one row per env, sized from
    the batch, reset where ``episode_start`` is true.

    A batch of one env (a single env, the study's runs) goes through :meth:`act_one`,
    which a subclass may write on plain Python floats: NumPy's per-call overhead (about
    a microsecond per operation) is most of the cost of a small formula on one robot.
    Python floats are IEEE doubles like float64, so the same operations in the same
    order give the same numbers bit for bit (``tests/test_controller_paths.py`` checks
    it against the batch path).
    """

    name: ClassVar[str] = ""

    def __init__(self, context: ControllerContext) -> None:
        self.context = context
        self._limit = np.array(context.command_limit)
        layout = context.layout
        self.at: dict[str, int] = {n: s.start for n, s in layout.slices.items()}
        """The index of each observation field's first entry, for :meth:`act_one`; also
        under the frame-neutral names of :meth:`ObservationLayout.frame_fields`
        (``position_error``, ``reference_velocity``, ``reference_acceleration``)."""
        for name, field_name in FRAME_VECTORS[layout.frame].items():
            self.at[name] = self.at[field_name]
        self._heading_at: int | None = (self.at["heading_cos_sin"] if layout.frame == "world"
                                        else None)

    def heading_one(self, row: list[float]) -> tuple[float, float]:
        """``(cos, sin)`` of the heading in the frame of one env's observation ``row``, as
        ``frame_fields(...)["heading"]`` gives it: the absolute heading in the world frame
        (-v0), ``(1.0, 0.0)`` in the body frame (-v1)."""
        at = self._heading_at
        return (1.0, 0.0) if at is None else (row[at], row[at + 1])

    def memories(self) -> tuple[BatchMemory, ...]:
        """The per-env memories of this controller and its parts (none by default)."""
        return ()

    def reset(self) -> None:
        """Forget every env's memory (the next call starts afresh)."""
        for memory in self.memories():
            memory.clear()

    def act(self, fields: Fields, fresh: np.ndarray) -> np.ndarray:
        """Commands ``(n_envs, 2)`` [u_ref, omega_ref] before saturation; ``fresh`` marks
        the envs whose memory was just initialised (episode start)."""
        raise NotImplementedError

    def act_one(self, row: list[float], fresh: bool) -> tuple[float, float]:
        """:meth:`act` for one env: ``row`` is its observation as Python floats (index a
        field with :attr:`at`), ``fresh`` whether its memory was just initialised;
        returns ``(u_ref, omega_ref)`` before saturation.

        An override must give :meth:`act`'s numbers on a batch of one bit for bit (the
        same float operations in the same order) and write its memory only once it has
        computed everything. This default runs :meth:`act` on the batch of one."""
        with np.errstate(all="ignore"):
            layout = self.context.layout
            action = self.act(layout.frame_fields(layout.split(np.array([row]))),
                              np.array([fresh]))
        return float(action[0, 0]), float(action[0, 1])

    def predict(
        self,
        observation: np.ndarray,
        state: tuple[np.ndarray, ...] | None = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, tuple[np.ndarray, ...] | None]:
        """Stable-Baselines3's policy protocol.

        Arguments:
            observation: ``(n_envs, obs_dim)`` or one ``(obs_dim,)`` observation.
            state: passed through unchanged (the memory is inside the controller).
            episode_start: one bool per env; the memory of those envs is reset before
                acting. ``None`` resets nothing (but sizes the memory on first use and
                re-initialises all of it when the batch size changes).
            deterministic: ignored (the controllers are deterministic).

        Returns:
            ``(actions, state)``: float32 commands ``(n_envs, 2)`` (``(2,)`` for a single
            observation), saturated to ``command_limit``.
        """
        row = single_row(observation, self.context.layout.size)
        if row is not None:
            return self._predict_one(row, observation.ndim == 1, episode_start), state
        obs, single = as_batch(observation, self.context.layout)
        if len(obs) == 1:
            return self._predict_one(obs[0].tolist(), single, episode_start), state
        starts = episode_starts(episode_start, len(obs))
        fresh = starts.copy()
        for memory in self.memories():
            fresh |= memory.sync(starts)
        with np.errstate(all="ignore"):
            layout = self.context.layout
            action = self.act(layout.frame_fields(layout.split(obs)), fresh)
        bad = ~np.all(np.isfinite(action), axis=-1)
        if np.any(bad):
            i = int(np.flatnonzero(bad)[0])
            raise non_finite_command(self, action[i], obs[i], i)
        action = np.clip(action, -self._limit, self._limit).astype(np.float32)
        return (action[0] if single else action), state

    def _predict_one(self, row: list[float], single: bool,
                     episode_start: ArrayLike | None) -> np.ndarray:
        """:meth:`predict` for one env (its observation ``row``, finite floats)."""
        start = episode_start_one(episode_start)
        fresh = start
        for memory in self.memories():
            fresh = memory.sync_one(start) or fresh  # every memory syncs
        try:
            u, omega = self.act_one(row, fresh)
        except (ZeroDivisionError, OverflowError):  # where NumPy gives inf or NaN
            u, omega = BaselineController.act_one(self, row, fresh)
        if not (math.isfinite(u) and math.isfinite(omega)):
            raise non_finite_command(self, np.array([u, omega]), np.array(row), 0)
        u_max, omega_max = self.context.command_limit
        # np.clip on finite numbers; the float32 cast rounds as astype does
        action = np.array([min(max(u, -u_max), u_max), min(max(omega, -omega_max), omega_max)],
                          dtype=np.float32)
        return action if single else action.reshape(1, 2)

    def __repr__(self) -> str:
        return f"{type(self).__name__}(dt={self.context.dt}, a={self.context.a})"
