"""Output folders of the command-line tools: checked before the work, complete or absent.

* :func:`writable_dir` creates the folder and proves it writable *before* a long run, so
  an unwritable ``--out`` fails in a second with a one-line error instead of losing the
  run at its end.
* :func:`replaceable_dir` checks, before the run, that a folder the run will replace is
  one a command may replace: absent, empty, or an earlier run's folder holding the
  command's marker file (:func:`staged_dir` writes it), and neither the current folder
  nor one containing it. Anything else (a file, a folder of the user's) is refused with
  a :class:`ValueError` naming the path, never deleted.
* :func:`staged_dir` gives a fresh sibling folder to write into; :func:`publish` swaps
  it onto the final name when everything is written (an atomic exchange where the
  system has one, so that ``final`` is always one whole run, the old or the new). An
  interrupted run leaves only the hidden staging folder (``.<name>.partial-*``), never a
  final folder that mixes a new table with an old run's figures; :func:`staged_dir`'s
  caller says where it is (:func:`partial_note`).
"""

from __future__ import annotations

import ctypes
import errno
import os
import shutil
import tempfile
from pathlib import Path


class OutputError(SystemExit):
    """A one-line error about an output path: Python prints it and exits with status 1."""

    def __init__(self, message: str) -> None:
        super().__init__(f"error: {message}")


def writable_dir(path: str | os.PathLike[str], option: str = "--out",
                 given: str | os.PathLike[str] | None = None) -> Path:
    """Create ``path`` (and parents) and check that a file can be written there, else
    :class:`OutputError` naming ``option`` and the value ``given`` (default ``path``)."""
    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as why:
        raise OutputError(f"{option} {str(given or path)!r}: cannot write in {str(folder)!r}: "
                          f"{why.strerror or why}") from None
    return folder


def contains_cwd(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is the current folder or a folder that contains it (``.``, ``..``,
    ``/``, an absolute path to either): replacing it would pull the folder from under
    the running command."""
    here = Path.cwd().resolve()
    target = Path(path).resolve()
    return here == target or target in here.parents


def replaceable_dir(path: str | os.PathLike[str], marker: str, option: str = "--out",
                    command: str = "this command") -> Path:
    """Check that the folder ``path`` may be replaced whole by a new run of ``command``:
    it does not exist, is empty, or holds the file ``marker`` that ``command`` writes into
    every results folder it creates. Raise :class:`ValueError` naming ``option`` and the
    path otherwise: an existing file, a symbolic link, a folder without the marker (a
    user's folder), or the current folder or one containing it."""
    folder = Path(path)
    shown = f"{option} {str(path)!r}"
    if contains_cwd(folder):
        raise ValueError(f"{shown} is the current folder or contains it "
                         f"({str(Path.cwd())!r}); {command} replaces its output folder "
                         f"whole: name a new folder, e.g. {option} results")
    if folder.is_symlink():
        raise ValueError(f"{shown} is a symbolic link (to {os.readlink(folder)!r}); name "
                         f"the folder itself or a new one")
    if folder.exists() and not folder.is_dir():
        raise ValueError(f"{shown} is an existing file, not a results folder of {command}; "
                         f"it is left as it is: name a new folder")
    if folder.is_dir():
        try:
            entries = sorted(p.name for p in folder.iterdir())
        except OSError as why:
            raise ValueError(f"{shown}: cannot read the folder: {why.strerror or why}") \
                from None
        if entries and marker not in entries:
            shown_entries = ", ".join(entries[:3]) + (", ..." if len(entries) > 3 else "")
            raise ValueError(f"{shown} is an existing folder that is not a results folder "
                             f"of {command} (it has no {marker} file; it holds "
                             f"{shown_entries}); it is left as it is: name a new folder, "
                             f"or an earlier results folder of {command} to replace")
    return folder


def staged_dir(final: str | os.PathLike[str], option: str = "--out",
               marker: str | None = None) -> Path:
    """A new empty folder beside ``final`` to write a run into (checked writable); with
    ``marker``, that file is written into it first (the sign that it is the command's
    results folder, which :func:`replaceable_dir` looks for)."""
    final = Path(final)
    writable_dir(final.parent, option, given=final)
    try:
        staged = Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-", dir=final.parent))
    except OSError as why:
        raise OutputError(f"{option} {str(final)!r}: cannot create a folder beside it: "
                          f"{why.strerror or why}") from None
    if marker is not None:
        (staged / marker).write_text(
            "This folder was written by one run of the command named here; its next run "
            "with the same output folder replaces the whole folder.\n"
            f"{marker.lstrip('.')}\n")
    return staged


def partial_note(staged: Path, final: str | os.PathLike[str]) -> str:
    """The sentence telling where an interrupted run's staging folder is and that
    ``final`` was left as it was."""
    return (f"the partial output of this run is in {str(staged)!r} (delete it when not "
            f"needed); {str(final)!r} is as it was before the run")


def stale_partials(final: str | os.PathLike[str], marker: str) -> list[Path]:
    """The staging folders beside ``final`` that earlier runs left when they were killed
    (``.<name>.partial-*`` holding ``marker``), sorted."""
    final = Path(final)
    try:
        return sorted(p for p in final.parent.glob(f".{final.name}.partial-*")
                      if (p / marker).is_file())
    except OSError:
        return []


_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def _exchange(a: Path, b: Path) -> bool:
    """Swap the folders ``a`` and ``b`` in one atomic step (Linux ``renameat2`` with
    ``RENAME_EXCHANGE``); ``False`` where the system or the file system has no such call."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                          ctypes.c_uint]
    if renameat2(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.EINVAL, errno.ENOSYS, errno.EOPNOTSUPP):
        return False
    raise OSError(code, os.strerror(code), str(b))


def publish(staged: Path, final: str | os.PathLike[str], marker: str | None = None,
            option: str = "--out", command: str = "this command") -> Path:
    """Move the finished ``staged`` folder onto ``final``: an existing ``final`` is
    exchanged with ``staged`` in one step (or, without that call, renamed away first) and
    removed after, so ``final`` is always one whole run. With ``marker``, ``final`` is
    checked again with :func:`replaceable_dir` first (it may have changed during the
    run): if it may not be replaced, :class:`OutputError` says where the run's output is."""
    final = Path(final)
    if marker is not None:
        try:
            replaceable_dir(final, marker, option, command)
        except ValueError as why:
            raise OutputError(f"{why} (it changed during the run; the output of this run "
                              f"is in {str(staged)!r})") from None
    if not final.exists():
        os.rename(staged, final)
        return final
    if _exchange(staged, final):  # staged now holds the previous run
        shutil.rmtree(staged, ignore_errors=True)
        return final
    old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=final.parent))
    os.rename(final, old / final.name)
    try:
        os.rename(staged, final)
    except BaseException:
        os.rename(old / final.name, final)
        old.rmdir()
        raise
    shutil.rmtree(old, ignore_errors=True)
    return final
