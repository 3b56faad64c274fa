"""The one rule for progress bars, shared by the API and the command line.

A bar goes to stderr only when stderr is a terminal, unless the caller asks:
``progress=None`` (the API's default) follows the terminal, ``True`` always draws
a bar (the CLI's ``--progress``), ``False`` never does (the CLI's ``--quiet``).
A bar in a captured stderr, a log file or a CI transcript is noise.
"""

from __future__ import annotations

import sys

__all__ = ["show_bar", "stderr_is_terminal"]


def stderr_is_terminal() -> bool:
    """Whether ``sys.stderr`` (as it is now) is a terminal; False when there is none or it is closed."""
    err = sys.stderr
    try:
        return bool(err is not None and err.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def show_bar(progress: bool | None) -> bool:
    """Whether to draw a progress bar.

    Parameters
    ----------
    progress : bool or None
        None: only when stderr is a terminal; True or False: as asked.

    Returns
    -------
    bool

    Raises
    ------
    ValueError
        If ``progress`` is not True, False or None.
    """
    if progress is None:
        return stderr_is_terminal()
    if isinstance(progress, bool):
        return progress
    raise ValueError(f"progress must be True, False or None, got {progress!r}")
