"""Exceptions of the suspension package.

They are plain Python classes with no dependency, at the bottom of the
package, so that every module can raise them. Bad input is a ``ValueError``
(``OutputPathError`` is one); a design without a certificate, a failed
verification or a failed solver is a ``SuspensionError``; a write that fails
on the way is a ``WriteError`` (an ``OSError`` too).
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "SuspensionError",
    "InfeasibleDesignError",
    "DesignVerificationError",
    "SolverError",
    "OutputPathError",
    "WriteError",
    "ResultsInUseError",
    "LoopCheckError",
    "LoopWarning",
    "ExecutorLostError",
]


class SuspensionError(Exception):
    """Base class of every error raised on purpose by this package."""


class InfeasibleDesignError(SuspensionError):
    """The design problem has no certificate (for example no LMI solution at the delay).

    Parameters
    ----------
    message : str
        What was tried and what failed.
    largest_delay : float, optional
        The largest delay [s] the method certified with the same spec, when it was searched.
    method : str, optional
        The design method ("seed", "brl", "wirtinger" or "direct").

    Attributes
    ----------
    largest_delay : float or None
        As given: the largest certified delay [s], or None when it was not searched.
    method : str or None
        As given.
    """

    def __init__(self, message: str, *, largest_delay: float | None = None, method: str | None = None) -> None:
        super().__init__(message)
        self.largest_delay = largest_delay
        self.method = method


class DesignVerificationError(SuspensionError):
    """A design did not pass the independent checks.

    Parameters
    ----------
    message : str
        The failed checks, one per line.
    report : VerificationReport, optional
        The numbers of the checks (``suspension.analysis.VerificationReport``).

    Attributes
    ----------
    report : VerificationReport or None
        As given.
    """

    def __init__(self, message: str, report: Any = None) -> None:
        super().__init__(message)
        self.report = report


class SolverError(SuspensionError):
    """The numerical solver failed (status other than a verified optimum), or is missing.

    Parameters
    ----------
    message : str
        What failed, with a hint (for example ``pip install clarabel``).
    status : str, optional
        The solver's last status (for example "solver_error").
    solver : str, optional
        The solver's name (for example "CLARABEL").

    Attributes
    ----------
    status : str or None
        As given.
    solver : str or None
        As given.
    """

    def __init__(self, message: str, *, status: str | None = None, solver: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.solver = solver


class OutputPathError(SuspensionError, ValueError):
    """An output path that cannot be used (a file where a directory is needed, no write permission).

    Raised before any work starts, so that no result is computed only to be lost.
    """


class WriteError(SuspensionError, OSError):
    """Writing an output file failed on the way (for example a full disk); no partial file is left.

    Parameters
    ----------
    message : str
        Names the file and the reason.
    path : str, optional
        The file.
    """

    def __init__(self, message: str, *, path: str | None = None) -> None:
        super().__init__(message)
        self.path = path


class ResultsInUseError(SuspensionError, ValueError):
    """A Monte-Carlo results directory is locked by another process (its PID is in the message).

    Parameters
    ----------
    message : str
        Names the directory and the process that holds it.
    pid : int, optional
        The holder's process id, when it could be read.
    """

    def __init__(self, message: str, *, pid: int | None = None) -> None:
        super().__init__(message)
        self.pid = pid


class LoopCheckError(SuspensionError, ValueError):
    """A sensor set and gain whose sampled observer loop fails its decay check (docs/sensors.md sec. 9).

    Bad input like any refused value: the loop would drift or diverge, so it is not run.
    """


class LoopWarning(UserWarning):
    """The same failed check, when the caller asked to run the loop anyway."""


class ExecutorLostError(SuspensionError):
    """The executor of a Monte-Carlo run (a Dask scheduler) was lost while chunks were running.

    The finished chunks are kept in the results directory (``--out``) and ``--resume`` on a
    new cluster computes only the missing ones; the message says how many were kept.
    """
