"""Output folders of the command-line tools: checked before the work, complete or absent.

* :func:`writable_dir` creates the folder and proves it writable *before* a long run, so
  an unwritable ``--out`` fails in a second with a one-line error instead of losing the
  run at its end.
* :func:`staged_dir` gives a fresh sibling folder to write into; :func:`publish` renames
  it onto the final name when everything is written. An interrupted run leaves only the
  hidden staging folder (``.<name>.partial-*``), never a final folder that mixes a new
  table with an old run's figures.
"""

from __future__ import annotations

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


def staged_dir(final: str | os.PathLike[str], option: str = "--out") -> Path:
    """A new empty folder beside ``final`` to write a run into (checked writable)."""
    final = Path(final)
    writable_dir(final.parent, option, given=final)
    try:
        return Path(tempfile.mkdtemp(prefix=f".{final.name}.partial-", dir=final.parent))
    except OSError as why:
        raise OutputError(f"{option} {str(final)!r}: cannot create a folder beside it: "
                          f"{why.strerror or why}") from None


def publish(staged: Path, final: str | os.PathLike[str]) -> Path:
    """Move the finished ``staged`` folder onto ``final``: the previous ``final`` (if
    any) is renamed away first and removed after, so ``final`` is always one whole run."""
    final = Path(final)
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=final.parent))
        os.rename(final, old / final.name)
    os.rename(staged, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return final
