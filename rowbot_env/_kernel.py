"""A compiled batch integrator generated from the one Python source of eq. 1.

NumPy pays about a microsecond per elementwise call whatever the batch size, and an RK4
step of eq. 1 is about 120 calls. For a batch of robots this module *traces* the
model's own integrator (``RobotModel._compiled``, the formulas written once, also run
on Python floats for one robot and on NumPy arrays) with a symbolic back-end, emits the
recorded operations as one C loop over the robots, compiles it with the system's C
compiler and loads it with :mod:`ctypes`. There is no hand-written C: change eq. 1 in
``rowbot_env.model`` and the kernel follows (its cache key is a hash of the generated
source).

The C code evaluates exactly the operations of the Python source, in the same order,
in IEEE double precision, compiled with ``-ffp-contract=off`` (no fused multiply-add)
and without ``-ffast-math``: a robot's new state is the same float64 numbers as the
Python-float path of the single environment gives, bit for bit (``sin``/``cos``, needed
only between RK4 sub-steps, are the C library's, as Python's ``math`` module uses).

Where no C compiler works, :func:`compile_integrator` returns ``None`` and the caller
keeps the NumPy path (``kernel="auto"``), or raises (``kernel="c"``).

Compiled libraries are cached in ``$ROWBOT_ENV_CACHE`` or ``~/.cache/rowbot_env``
(``$XDG_CACHE_HOME/rowbot_env``), one file per generated source; a compile takes about
0.2 s, once per machine and model.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np

KERNELS = ("auto", "c", "numpy")
"""Valid values of the ``kernel`` keyword: ``"auto"`` compiles if a C compiler works
(else NumPy), ``"c"`` compiles or raises, ``"numpy"`` never compiles."""
CFLAGS = ("-O3", "-ffp-contract=off", "-fno-fast-math", "-shared", "-fPIC")
"""Compiler flags: vectorised loops, but every operation rounded as written."""
COMPILE_TIMEOUT_S = 120.0


class KernelUnavailable(RuntimeError):
    """No working C compiler (or the compile failed): the reason is the message."""


# --------------------------------------------------------------------------- tracing
class _Trace:
    """The straight-line C statements recorded while the integrator runs on symbols
    (appended to :attr:`lines`, which the caller may swap between blocks)."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.count = 0

    def emit(self, expression: str) -> Sym:
        name = f"t{self.count}"
        self.count += 1
        self.lines.append(f"const double {name} = {expression};")
        return Sym(self, name)


def _literal(value: float) -> str:
    if not math.isfinite(value):
        raise KernelUnavailable(f"constant {value!r} in the model cannot be compiled")
    return f"({float(value).hex()})"  # exact: C99 hexadecimal floating literal


def _operand(trace: _Trace, value: Any) -> str:
    if isinstance(value, Sym):
        if value.trace is not trace:
            raise KernelUnavailable("symbols of two traces mixed")
        return value.name
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return _literal(float(value))
    raise KernelUnavailable(f"cannot trace an operand of type {type(value).__name__}")


class Sym:
    """A float64 value of the traced computation: arithmetic records one C statement."""

    __slots__ = ("name", "trace")

    def __init__(self, trace: _Trace, name: str) -> None:
        self.trace = trace
        self.name = name

    def _binary(self, other: Any, op: str, reflected: bool = False) -> Sym:
        a, b = _operand(self.trace, self), _operand(self.trace, other)
        return self.trace.emit(f"{b} {op} {a}" if reflected else f"{a} {op} {b}")

    def __add__(self, other: Any) -> Sym:
        return self._binary(other, "+")

    def __radd__(self, other: Any) -> Sym:
        return self._binary(other, "+", reflected=True)

    def __sub__(self, other: Any) -> Sym:
        return self._binary(other, "-")

    def __rsub__(self, other: Any) -> Sym:
        return self._binary(other, "-", reflected=True)

    def __mul__(self, other: Any) -> Sym:
        return self._binary(other, "*")

    def __rmul__(self, other: Any) -> Sym:
        return self._binary(other, "*", reflected=True)

    def __truediv__(self, other: Any) -> Sym:
        return self._binary(other, "/")

    def __rtruediv__(self, other: Any) -> Sym:
        return self._binary(other, "/", reflected=True)

    def __neg__(self) -> Sym:
        return self.trace.emit(f"-{self.name}")

    def __bool__(self) -> bool:
        raise KernelUnavailable("the traced computation branches on a value")


def _function(name: str) -> Callable[[Any], Sym]:
    def call(value: Any) -> Sym:
        if not isinstance(value, Sym):
            raise KernelUnavailable(f"{name} of a constant")
        return value.trace.emit(f"{name}({value.name})")
    return call


def _clip(value: Any, low: float, high: float) -> Any:
    # The comparisons of rowbot_env._ops._clip_scalar, so NaN passes through as there.
    if not isinstance(value, Sym):
        raise KernelUnavailable("clip of a constant")
    v, lo, hi = value.name, _literal(low), _literal(high)
    return value.trace.emit(f"({v} < {lo} ? {lo} : ({v} > {hi} ? {hi} : {v}))")


TRACE = SimpleNamespace(name="trace", sin=_function("sin"), cos=_function("cos"),
                        clip=_clip, constant=float)
"""The symbolic back-end: the model's formulas run on :class:`Sym` values and floats."""


def integrator_source(model: Any, h: float, substeps: int) -> str:
    """C source of ``model``'s RK4 (``substeps`` sub-steps of ``h`` seconds) over ``n``
    robots: ``void rowbot_integrate(long n, const double *state, const double
    *command, const double *heading, double *out)`` with ``(5, n)``, ``(2, n)``,
    ``(2, n)`` and ``(5, n)`` C-ordered blocks (state rows x, y, psi, u, omega; command
    rows u_ref, omega_ref; heading rows cos psi, sin psi).

    Two sub-steps are traced: the first, from the given heading, and a later one, whose
    heading is taken from psi, as the Python loop of the integrator does; the later one
    runs in a C loop, so the source does not grow with ``substeps``."""
    trace = _Trace()
    integrate = model._compiled(TRACE)[1]
    state = [trace.emit(f"state[{k} * n + i]") for k in range(5)]
    command = [trace.emit(f"command[{k} * n + i]") for k in range(2)]
    heading = [trace.emit(f"heading[{k} * n + i]") for k in range(2)]
    first = integrate(state, command, h, 1, heading)
    lines = [*trace.lines, *(f"double s{k} = {_operand(trace, v)};" for k, v in enumerate(first))]
    if substeps > 1:
        trace.lines = []
        later = integrate([Sym(trace, f"s{k}") for k in range(5)], command, h, 1, None)
        lines += [f"for (long k = 1; k < {int(substeps)}; ++k) {{",
                  *(f"  {line}" for line in trace.lines),
                  *(f"  s{k} = {_operand(trace, v)};" for k, v in enumerate(later)), "}"]
    lines += [f"out[{k} * n + i] = s{k};" for k in range(5)]
    body = "\n".join(f"    {line}" for line in lines)
    return (
        "/* Generated by rowbot_env._kernel from rowbot_env.model: do not edit. */\n"
        "#include <math.h>\n"
        "void rowbot_integrate(long n, const double *restrict state,\n"
        "                      const double *restrict command,\n"
        "                      const double *restrict heading, double *restrict out)\n"
        "{\n"
        "  for (long i = 0; i < n; ++i) {\n"
        f"{body}\n"
        "  }\n"
        "}\n"
    )


# ------------------------------------------------------------------ compile and load
def cache_dir() -> Path:
    """Where compiled kernels are kept (see the module docstring)."""
    if os.environ.get("ROWBOT_ENV_CACHE"):
        return Path(os.environ["ROWBOT_ENV_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "rowbot_env"


def _compiler() -> str:
    cc = os.environ.get("CC", "cc")
    path = shutil.which(cc)
    if path is None:
        raise KernelUnavailable(f"no C compiler: {cc!r} is not on PATH (set CC)")
    return path


def library_path(source: str, cc: str | None = None) -> Path:
    """Where the library compiled from ``source`` by ``cc`` (default: the compiler
    found) is cached; the directory is made."""
    cc = _compiler() if cc is None else cc
    key = hashlib.sha256("\0".join((source, cc, *CFLAGS, sys.platform)).encode()).hexdigest()
    directory = cache_dir()
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:  # no writable cache: a private directory for this process only
        directory = Path(tempfile.mkdtemp(prefix="rowbot_env-"))
    return directory / f"integrate-{key[:20]}.so"


def _build(source: str) -> Path:
    cc = _compiler()
    library = library_path(source, cc)
    directory = library.parent
    if library.exists():
        return library
    with tempfile.TemporaryDirectory(dir=directory) as work:
        c_file = Path(work) / "integrate.c"
        c_file.write_text(source)
        built = Path(work) / "integrate.so"
        try:
            done = subprocess.run([cc, *CFLAGS, "-o", str(built), str(c_file), "-lm"], check=False,
                                  capture_output=True, text=True, timeout=COMPILE_TIMEOUT_S)
        except (OSError, subprocess.SubprocessError) as error:
            raise KernelUnavailable(f"the C compiler {cc!r} did not run: {error}") from None
        if done.returncode != 0 or not built.exists():
            raise KernelUnavailable(f"the C compiler {cc!r} failed: {done.stderr.strip()[:500]}")
        os.replace(built, library)  # atomic: concurrent processes see a whole file
    return library


class CompiledIntegrator:
    """The loaded kernel: ``__call__(state, command, heading) -> new state``, all
    C-contiguous float64 blocks of shape ``(5, n)``, ``(2, n)``, ``(2, n)``."""

    def __init__(self, library: Path) -> None:
        self.library = library
        self._function = ctypes.CDLL(str(library)).rowbot_integrate
        self._function.argtypes = [ctypes.c_long] + [ctypes.c_void_p] * 4
        self._function.restype = None

    def __call__(self, state: np.ndarray, command: np.ndarray,
                 heading: np.ndarray) -> np.ndarray:
        n = state.shape[1]
        for name, block, rows in (("state", state, 5), ("command", command, 2),
                                  ("heading", heading, 2)):
            if (block.shape != (rows, n) or block.dtype != np.float64
                    or not block.flags.c_contiguous):
                raise ValueError(f"{name} must be a C-contiguous float64 ({rows}, {n}) "
                                 f"array, got {block.dtype} {block.shape}")
        out = np.empty((5, n))
        self._function(n, state.ctypes.data, command.ctypes.data, heading.ctypes.data,
                       out.ctypes.data)
        return out


_LOADED: dict[str, CompiledIntegrator] = {}


def compile_integrator(model: Any, h: float, substeps: int) -> CompiledIntegrator:
    """The compiled RK4 of ``model`` for sub-steps ``h`` [s], ``substeps`` of them; raises
    :class:`KernelUnavailable` with the reason if it cannot be built."""
    source = integrator_source(model, h, substeps)
    if source not in _LOADED:
        library = _build(source)
        try:
            _LOADED[source] = CompiledIntegrator(library)
        except (OSError, AttributeError):  # a damaged cache file: build it again, once
            library.unlink(missing_ok=True)
            library = _build(source)
            try:
                _LOADED[source] = CompiledIntegrator(library)
            except (OSError, AttributeError) as error:
                raise KernelUnavailable(f"cannot load the compiled kernel {library}: "
                                        f"{error}") from None
    return _LOADED[source]


def check_kernel(kernel: Any) -> str:
    """``kernel`` if it is one of :data:`KERNELS`, else ``ValueError``."""
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {list(KERNELS)}, got {kernel!r}")
    return kernel
