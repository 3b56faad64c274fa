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

    ``largest_delay`` is the largest delay [s] the method certified with the same
    spec, when it was searched (None otherwise).
    """

    def __init__(self, message: str, *, largest_delay: float | None = None, method: str | None = None) -> None:
        super().__init__(message)
        self.largest_delay = largest_delay
        self.method = method


class DesignVerificationError(SuspensionError):
    """A design did not pass the independent checks; ``report`` holds the numbers."""

    def __init__(self, message: str, report: Any = None) -> None:
        super().__init__(message)
        self.report = report


class SolverError(SuspensionError):
    """The numerical solver failed (status other than a verified optimum), or is missing."""

    def __init__(self, message: str, *, status: str | None = None, solver: str | None = None) -> None:
        super().__init__(message)
        self.status = status
        self.solver = solver
