"""The figures of one run (docs/model.md sec. 8), as the compiled core accumulates them over every step."""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any

__all__ = ["Metrics"]


@dataclass(frozen=True)
class Metrics:
    """Figures of one run (docs/model.md sec. 8). NaN = not applicable.

    Attributes
    ----------
    peak_acc, rms_acc, wk_rms : float
        Peak, RMS and ISO 2631-1 Wk-weighted RMS body acceleration [m/s^2].
    max_deflection : float
        max |x1| [m].
    max_deflection_ratio, max_tire_ratio, max_force_ratio : float
        max |x1| / zmax, max |kt x2| / ((ms + mu) g), max |F| / force_limit [-].
    max_force : float
        max |S x5 / eta| [N].
    max_valve : float
        max |x6| [m].
    rms_tracking : float
        RMS of the slave's tracking error e [m*sqrt(Pa)].
    final_tau_hat : float
        tau_hat at the end [s].
    w0_floor_steps : int
        Steps that started on the w0 floor (docs/model.md sec. 3).
    diverged_at : float
        Time the state stopped being finite or bounded [s]; NaN if never.
    samples : int
        Samples accumulated.
    bypass_at : float
        With a fault monitor: the time of the sample whose fault it found, after which the
        strut's bypass opened (docs/model.md M39-M40) [s]; NaN if never or without a monitor.
    """

    peak_acc: float
    rms_acc: float
    wk_rms: float
    max_deflection: float
    max_deflection_ratio: float
    max_tire_ratio: float
    max_force: float
    max_force_ratio: float
    max_valve: float
    rms_tracking: float
    final_tau_hat: float
    w0_floor_steps: int
    diverged_at: float
    samples: int
    bypass_at: float = math.nan

    @property
    def diverged(self) -> bool:
        """True if the run's state blew up (``diverged_at`` is set)."""
        return not math.isnan(self.diverged_at)

    def as_dict(self) -> dict[str, Any]:
        """The metrics as a plain dict, in field order."""
        return {f.name: getattr(self, f.name) for f in fields(self)}
