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
    """``rep.as_dict()``, or None without a report.

    Parameters
    ----------
    rep : VerificationReport or None
        The report.

    Returns
    -------
    dict or None
    """
    return None if rep is None else rep.as_dict()


def floor_delay(d: float, dt: float) -> float:
    """The largest whole multiple of dt that is <= d (to 1e-9 relative).

    ``simulate`` needs the delay to be a whole multiple of dt; rounding down never
    runs a design at a delay longer than the one it was certified for.

    Parameters
    ----------
    d : float
        A delay [s].
    dt : float
        The integration step [s].

    Returns
    -------
    float
        The delay [s].
    """
    n = math.floor(d / dt + 1e-9)
    return n * dt


def settle_time(t: np.ndarray, y: np.ndarray, target: float, rel: float = 0.02) -> float | None:
    """First time after which |y - target| <= rel*|target| for good; None if never.

    Parameters
    ----------
    t : numpy.ndarray
        Sample times [s].
    y : numpy.ndarray
        The signal, one value per time.
    target : float
        The value it settles to, in the unit of y.
    rel : float
        Relative band [-] (0.02: within 2 %).

    Returns
    -------
    float or None
        The settling time [s]; ``t[0]`` if y is inside the band throughout, None if it
        leaves the band at the last sample.
    """
    bad = np.abs(y - target) > rel * abs(target)
    if not bad.any():
        return float(t[0])
    i = int(np.nonzero(bad)[0][-1])
    return float(t[i + 1]) if i + 1 < len(t) else None


@dataclass
class DesignEntry:
    """One design used by the reproduction: the MasterDesign and the delay it is run at.

    Attributes
    ----------
    name : str
        Short name (e.g. "wirtinger", "seed@2ms").
    method : str
        The synthesis method.
    design : MasterDesign
        The design.
    run_delay : float
        Delay of its bump runs [s]: the design delay rounded down to a multiple of dt.
    role : str
        Why the reproduction made it (one line for the report).
    """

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
    :mod:`suspension.reproduction.figures` (e.g. ``"fig4"``) in a notebook.

    Attributes
    ----------
    config : dict
        The options (:func:`~suspension.reproduction.config.check_config`).
    car : QuarterCar
        The nominal car.
    actuator : HydraulicActuator
        The actuator.
    uncertainty : Uncertainty
        The mass box [kg].
    vertices : list of (float, float)
        Its four (ms, mu) corners [kg].
    designs : list of DesignEntry
        The verified designs that were run.
    primary : DesignEntry or None
        The design of the single-design figures and of the adaptation run.
    runs : dict of (str, int) to SimResult
        The bump runs, keyed by (controller label, vertex index).
    published : dict
        The published K's verdict at the spec delay (stability, delay margin, roots, runs).
    adaptation : SimResult or None
        The run with a true valve time constant other than the nominal one.
    delay_sweep : dict
        Rightmost root [1/s] and swept H-infinity norm [1/s] of each gain per delay [s],
        and the certified gamma curves.
    report : dict
        The content of report.json.
    ride : dict
        The ride section (:func:`~suspension.reproduction.ride.collect_ride`): "skipped" (the
        reason, "" when it ran), the figures per road and controller, and the trade-off.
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
    ride: dict[str, Any] = field(default_factory=dict)

    def plot(self, name: str, ax: Any = None) -> Any:
        """Redraw one figure of :data:`suspension.reproduction.figures.FIGURES` (e.g. ``"fig4"``).

        Parameters
        ----------
        name : str
            A key of ``FIGURES`` (e.g. "fig4").
        ax : matplotlib axes or array of axes, optional
            Where to draw (default: a new figure).

        Returns
        -------
        matplotlib.figure.Figure

        Raises
        ------
        ValueError
            If ``name`` is not a key of ``FIGURES``, or names a figure this run has
            nothing for (fig12 when the ride trade-off was skipped).
        """
        from .figures import FIGURES

        if name not in FIGURES:
            raise ValueError(f"name must be one of {sorted(FIGURES)}, got {name!r}")
        fig = FIGURES[name][1](self, ax=ax)
        if fig is None:
            raise ValueError(f"figure {name!r} has nothing to draw in this reproduction (its stage was skipped)")
        return fig

    def run(self, label: str, vertex: int) -> SimResult:
        """The run of controller ``label`` at vertex ``vertex``.

        Parameters
        ----------
        label : str
            A controller label (see :attr:`labels`).
        vertex : int
            Index into ``vertices``.

        Returns
        -------
        SimResult

        Raises
        ------
        KeyError
            If there is no such run.
        """
        return self.runs[(label, vertex)]

    @property
    def labels(self) -> list[str]:
        """The controller labels, in the order they ran."""
        seen = []
        for lab, _ in self.runs:
            if lab not in seen:
                seen.append(lab)
        return seen
