"""Exceptions of the suspension package (master synthesis and its verification).

They are plain Python classes with no dependency, so that ``suspension.analysis``
and ``suspension.synthesis`` can both import them without importing each other.
"""

from __future__ import annotations

from typing import Any

__all__ = ["SuspensionError", "InfeasibleDesignError", "DesignVerificationError", "SolverError"]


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
