"""Writing output files safely: never over an input, never half-written.

:func:`check_output_path` refuses an output that resolves to one of the inputs (a study
file, a log) or that cannot be a file (a directory, a missing directory, a special file).
:func:`atomic_write` writes to a temporary file in the target's directory and renames it
into place, so a process killed mid-write leaves either the old file or the complete new
one, never a partial file where a complete one is expected.
"""
from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path
from typing import IO, Iterable, Iterator

from kinrel._core.validation import KinrelError

__all__ = ["check_output_path", "atomic_write"]


def check_output_path(path, *, inputs: Iterable = (), name: str = "output") -> Path:
    """Validate an output path before any work is done.

    Parameters
    ----------
    path : str or os.PathLike
        Where the output goes.
    inputs : iterable of paths
        Files the command reads; the output may not be one of them.
    name : str
        The option's name, for the error message (e.g. ``"--out"``).

    Returns
    -------
    Path
        The output path.

    Raises
    ------
    KinrelError
        The output is an input, a directory, a special file, or its directory is missing or
        not a directory.
    """
    if not isinstance(path, (str, os.PathLike)) or isinstance(path, bytes):
        raise KinrelError(f"{name}: expected a file path, got {type(path).__name__}")
    p = Path(path)
    if str(p) == "" or p.name in ("", ".", ".."):
        raise KinrelError(f"{name}: expected a file path, got {str(path)!r}")
    try:
        return _check_output_path(p, inputs, name)
    except OSError as exc:  # a name too long, a path through a file the user may not enter, ...
        raise KinrelError(f"{name}: cannot write {str(p)[:120]!r} ({exc.strerror or exc})") from None


def _check_output_path(p: Path, inputs: Iterable, name: str) -> Path:
    target = p.resolve()
    for src in inputs:
        if src is None or str(src) == "-":
            continue
        try:
            if target == Path(src).resolve() or (p.exists() and Path(src).exists() and os.path.samefile(p, src)):
                raise KinrelError(f"{name}: {str(p)!r} is an input of this command; choose another output file")
        except OSError:
            continue
    parent = target.parent
    if not parent.exists():
        raise KinrelError(f"{name}: the directory {str(parent)!r} does not exist; create it first")
    if not parent.is_dir():
        raise KinrelError(f"{name}: {str(parent)!r} is not a directory")
    if p.exists():
        mode = p.stat().st_mode
        if stat.S_ISDIR(mode):
            raise KinrelError(f"{name}: {str(p)!r} is a directory; give a file name")
        if not stat.S_ISREG(mode):
            raise KinrelError(f"{name}: {str(p)!r} is not a regular file")
    if not os.access(parent, os.W_OK):
        raise KinrelError(f"{name}: cannot write in {str(parent)!r} (permission denied)")
    return p


@contextlib.contextmanager
def atomic_write(path, mode: str = "w", *, encoding: str | None = "utf-8", newline: str | None = None) -> Iterator[IO]:
    """Open a temporary file beside ``path``; on success rename it to ``path``, on error remove it.

    Use as ``with atomic_write(out) as f: f.write(...)``. ``mode`` is ``"w"`` (text) or
    ``"wb"`` (binary). The file gets the permissions a plain ``open(path, "w")`` would give.
    """
    if mode not in ("w", "wb"):
        raise KinrelError(f"mode: expected 'w' or 'wb', got {mode!r}")
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".part", dir=p.parent if str(p.parent) else ".")
    try:
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        kwargs = {} if "b" in mode else {"encoding": encoding, "newline": newline}
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
