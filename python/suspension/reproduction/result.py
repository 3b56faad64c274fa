"""What a reproduction computed (:class:`Reproduction`), shared by the run, the report and the figures."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import analysis as an
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from ..simulation import SimResult
from ..synthesis import MasterDesign

__all__ = [
    "Reproduction",
    "DesignEntry",
    "verification_dict",
    "settle_time",
    "floor_delay",
    "PASSIVE",
    "CLOSED",
    "PUBLISHED",
]

PASSIVE = "passive"
CLOSED = "closed valve"
PUBLISHED = "published K"


def verification_dict(rep: an.VerificationReport | None) -> dict[str, Any] | None:
    """``rep.as_dict()``, or None without a report."""
    return None if rep is None else rep.as_dict()


def floor_delay(d: float, dt: float) -> float:
    """The largest whole multiple of dt [s] that is <= d [s] (to 1e-9 relative)."""
    n = math.floor(d / dt + 1e-9)
    return n * dt


def settle_time(t: np.ndarray, y: np.ndarray, target: float, rel: float = 0.02) -> float | None:
    """First time after which |y - target| <= rel*|target| for good; None if never."""
    bad = np.abs(y - target) > rel * abs(target)
    if not bad.any():
        return float(t[0])
    i = int(np.nonzero(bad)[0][-1])
    return float(t[i + 1]) if i + 1 < len(t) else None


@dataclass
class DesignEntry:
    """One design used by the reproduction: the MasterDesign and the delay it is run at."""

    name: str
    method: str
    design: MasterDesign
    run_delay: float
    role: str

    @property
    def K(self) -> np.ndarray:
        """The design's gain."""
        return self.design.K

    @property
    def label(self) -> str:
        """The controller label of its runs."""
        return f"master-slave, {self.method} K ({self.run_delay * 1e3:.3g} ms)"


@dataclass
class Reproduction:
    """Everything a reproduction computed: config, designs, runs and the report dict.

    ``runs[(label, i)]`` is the SimResult of controller ``label`` at vertex i of
    ``vertices``; ``plot(name, ax=None)`` redraws one figure of
    :mod:`suspension.figures` (e.g. ``"fig4"``) in a notebook.
    """

    config: dict[str, Any]
    car: QuarterCar
    actuator: HydraulicActuator
    uncertainty: Uncertainty
    vertices: list[tuple[float, float]]
    designs: list[DesignEntry]
    primary: DesignEntry | None
    runs: dict[tuple[str, int], SimResult]
    published: dict[str, Any]
    adaptation: SimResult | None
    delay_sweep: dict[str, Any]
    report: dict[str, Any] = field(default_factory=dict)

    def plot(self, name: str, ax: Any = None) -> Any:
        """Redraw one figure of :data:`suspension.reproduction.figures.FIGURES` (e.g. ``"fig4"``); returns it."""
        from .figures import FIGURES

        return FIGURES[name][1](self, ax=ax)

    def run(self, label: str, vertex: int) -> SimResult:
        """The run of controller ``label`` at vertex ``vertex``."""
        return self.runs[(label, vertex)]

    @property
    def labels(self) -> list[str]:
        """The controller labels, in the order they ran."""
        seen = []
        for lab, _ in self.runs:
            if lab not in seen:
                seen.append(lab)
        return seen
