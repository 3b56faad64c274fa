"""Output files that are whole or absent: atomic writes, checked paths, the usual permissions.

Every file the package writes (reports, figures, trajectories, design files,
Monte-Carlo chunks) goes through :func:`write_atomic`: the bytes go to a
temporary file in the target's directory, are flushed to disk, and the file
is renamed into place, so a full disk or a killed process never leaves a
partial file. A path that cannot be used is a :class:`~suspension.errors.OutputPathError`
(a ValueError, found before any work starts); a write that fails on the way
(a full disk) is a :class:`~suspension.errors.WriteError` naming the file.
"""

from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Callable
from typing import IO, Any

from .errors import OutputPathError, WriteError

__all__ = ["write_atomic", "write_text", "check_output_dir", "check_output_file", "umask_mode"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: The permission bits of a new file under this process's umask (0o666 & ~umask).
_MODE = 0o666 & ~_umask()


def umask_mode() -> int:
    """The mode bits a new file gets under the process umask (0o666 & ~umask), as ``open()`` would give it."""
    return _MODE


def _reason(e: OSError) -> str:
    return e.strerror or str(e)


def check_output_dir(path: Any, what: str = "output directory") -> str:
    """Create directory ``path`` if needed and check that a file can be written in it.

    Parameters
    ----------
    path : str or os.PathLike
        The directory.
    what : str
        How the error message names it.

    Returns
    -------
    str
        The path.

    Raises
    ------
    OutputPathError
        If it is a file, cannot be created, or cannot be written into.
    """
    p = os.fspath(path)
    if os.path.exists(p) and not os.path.isdir(p):
        raise OutputPathError(f"{what} {p!r} is a file, not a directory")
    why = _probe(p)
    if why:
        raise OutputPathError(f"cannot write to {what} {p!r}: {why}")
    return p


def _probe(d: str) -> str:
    """Create directory ``d`` if needed and write a file in it; the reason it failed, "" if it did not."""
    try:
        os.makedirs(d, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, prefix=".write-test-"):
            pass
    except OSError as e:
        return _reason(e)
    return ""


def check_output_file(path: Any, what: str = "output file") -> str:
    """Check that file ``path`` can be written (its directory exists or can be made, and is writable).

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    what : str
        How the error message names it.

    Returns
    -------
    str
        The path.

    Raises
    ------
    OutputPathError
        If it is a directory or its directory cannot be written.
    """
    p = os.fspath(path)
    if os.path.isdir(p):
        raise OutputPathError(f"{what} {p!r} is a directory")
    real = os.path.realpath(p)
    if os.path.exists(real) and not stat.S_ISREG(os.stat(real).st_mode):
        if not os.access(real, os.W_OK):
            raise OutputPathError(f"cannot write {what} {p!r}: permission denied")
        return p
    parent = os.path.dirname(real) or "."
    if os.path.exists(parent) and not os.path.isdir(parent):
        raise OutputPathError(f"cannot write {what} {p!r}: {parent!r} is not a directory")
    why = _probe(parent)
    if why:
        raise OutputPathError(f"cannot write {what} {p!r}: {why}")
    return p


def write_atomic(path: Any, write: Callable[[IO[bytes]], object], what: str = "file") -> None:
    """Write ``path`` whole or not at all.

    The bytes go to a temporary file next to the target (symbolic links are
    followed), are fsync'ed, get the umask's permissions, and replace the
    target in one rename. A target that is not a regular file (a device, a
    pipe) is written directly.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    write : callable
        ``write(f)`` writes the content to the binary file object ``f``.
    what : str
        How an error message names the file.

    Raises
    ------
    WriteError
        If writing fails (for example a full disk); no partial file is left.
    """
    p = os.fspath(path)
    real = os.path.realpath(p)
    if os.path.exists(real) and not stat.S_ISREG(os.stat(real).st_mode):
        try:
            with open(real, "wb") as f:
                write(f)
        except OSError as e:
            raise WriteError(f"cannot write {what} {p!r}: {_reason(e)}", path=p) from None
        return
    fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".part", dir=os.path.dirname(real) or ".")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, _MODE)
        os.replace(tmp, real)
    except BaseException as e:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(e, OSError):
            raise WriteError(f"cannot write {what} {p!r}: {_reason(e)}", path=p) from None
        raise


def write_text(path: Any, text: str, what: str = "file") -> None:
    """:func:`write_atomic` of a UTF-8 text.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write.
    text : str
        Its content.
    what : str
        How an error message names the file.
    """
    data = text.encode("utf-8")
    write_atomic(path, lambda f: f.write(data), what)
