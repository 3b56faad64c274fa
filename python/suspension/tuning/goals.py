"""Tuning goals as small frozen objects, in the style of MATLAB's ``systune`` (docs/tuning.md sec. 3).

The objective and the smooth constraints are evaluated on the linear loop with the exact delay
(``suspension.analysis``) at every point of a mass grid:

* :class:`Comfort` -- the objective: the worst Wk-weighted RMS body acceleration on a road
  (by default relative to the passive car at the same masses);
* :class:`RMSBound` -- n_sigma * RMS(output) <= bound on a road (deflection <= zmax, tire load
  <= static load, force <= fmax, load pressure <= a fraction of Ps on the roughest road, ...);
* :class:`HinfBound` -- swept H-infinity norm from road velocity to body acceleration <= gamma;
* :class:`StabilityMargin` -- rightmost root <= -sigma (at the design delay, or at a longer
  delay: a delay-margin proxy);
* :class:`BumpBound` -- the linear loop's peak on a bump at the vertices (a surrogate of
  :class:`BumpCheck` that keeps the nonlinear loop off the w0 floor).

The nonlinear checks are run on the result in the compiled loop, not optimised:

* :class:`BumpCheck` -- peak body acceleration on the bump <= ratio x passive at every vertex,
  deflection <= zmax, tire-load ratio < 1, no divergence;
* :class:`RoadCheck` -- Monte Carlo over the mass box on an ISO 8608 road.

Every goal checks its numbers when built: a bad one raises a ValueError naming it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import defaults
from ..analysis import OUTPUTS, BumpInput, LoopModel, RoadSpectrum
from ..params import HydraulicActuator
from ..roads import Bump, parse_class
from ..stepping import steps_of

__all__ = [
    "Comfort",
    "RMSBound",
    "HinfBound",
    "StabilityMargin",
    "BumpBound",
    "BumpCheck",
    "RoadCheck",
    "Constraint",
    "Check",
    "NAMED_BOUNDS",
    "bound_values",
]

#: The bounds that may be given by name: "static" the static tire load (ms + mu) g of each point
#: [N] (tire load only), "supply" the supply pressure Ps [Pa] (pressure only), "passive" the
#: passive car's peak at the same vertex (bumps only).
NAMED_BOUNDS = ("static", "supply", "passive")


def _run_steps(check: str, t_end: float, dt: float) -> None:
    """Refuse a run length the compiled loop would refuse (not a whole number of steps, beyond the step limit)."""
    try:
        steps_of(t_end, dt)
    except ValueError as e:
        raise ValueError(f"{check}: {e}") from None


def _positive(goal: str, name: str, v: Any, allow_zero: bool = False) -> float:
    ok = (
        isinstance(v, (int, float))
        and not isinstance(v, bool)
        and math.isfinite(v)
        and (v >= 0 if allow_zero else v > 0)
    )
    if not ok:
        raise ValueError(f"{goal} {name} must be finite and {'>= 0' if allow_zero else '> 0'}, got {v!r}")
    return float(v)


def _named(goal: str, output: str, bound: Any, allowed: dict[str, tuple[str, ...]]) -> None:
    if isinstance(bound, str):
        if output not in allowed.get(bound, ()):
            raise ValueError(
                f"{goal} bound {bound!r} is not valid for output {output!r} (named bounds: "
                + ", ".join(f"{k!r} for {'/'.join(v)}" for k, v in allowed.items())
                + ")"
            )
    else:
        _positive(goal, f"bound for {output}", bound)


def bound_values(
    bound: Any, ratio: float, points: list[LoopModel], actuator: HydraulicActuator, passive: Any = None
) -> np.ndarray:
    """A bound at each point, in the output's SI unit.

    Parameters
    ----------
    bound : float or str
        A number (SI) or a name of :data:`NAMED_BOUNDS`.
    ratio : float
        Its multiplier [-].
    points : list of LoopModel
        The mass points (their static loads for "static").
    actuator : HydraulicActuator
        Its Ps for "supply".
    passive : array_like, optional
        The passive car's value per point, for "passive".

    Returns
    -------
    numpy.ndarray
        (points,) the bound values.
    """
    if bound == "static":
        return ratio * np.array([p.static_load for p in points])
    if bound == "supply":
        return np.full(len(points), ratio * actuator.ps)
    if bound == "passive":
        return ratio * np.asarray(passive, float)
    return np.full(len(points), ratio * float(bound))


def _describe_bound(bound: Any, ratio: float) -> str:
    b = {"static": "static load", "supply": "Ps", "passive": "passive"}.get(bound, None)
    b = b or f"{bound:g}"
    return b if ratio == 1.0 else f"{ratio:g} x {b}"


@dataclass(frozen=True)
class Comfort:
    """The objective: minimise the worst Wk-weighted RMS body acceleration over the mass points.

    Parameters
    ----------
    road : RoadSpectrum
        The road (default ISO 8608 class C at 20 m/s).
    relative : bool
        Divide each point's RMS by the passive car's at the same masses: the objective is then
        the worst ratio to passive [-]; otherwise the worst RMS [m/s^2].
    """

    road: RoadSpectrum = RoadSpectrum("C", 20.0)
    relative: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.road, RoadSpectrum):
            raise ValueError(f"Comfort road must be a RoadSpectrum, got {self.road!r}")

    def describe(self) -> str:
        """One line, e.g. "min worst Wk RMS / passive on ISO 8608 class C at 20 m/s"."""
        return f"min worst Wk RMS{' / passive' if self.relative else ' [m/s^2]'} on {self.road}"


@dataclass(frozen=True)
class RMSBound:
    """Constraint n_sigma * RMS(output) <= ratio * bound at every mass point, on ``road``.

    Parameters
    ----------
    output : str
        One of :data:`~suspension.analysis.OUTPUTS`: "deflection" [m], "tire_load" [N],
        "force" [N], "pressure" [Pa], "acc" or "wk_acc" [m/s^2].
    bound : float or str
        The bound in the output's SI unit, or "static" (tire load: (ms + mu) g of each point)
        or "supply" (pressure: Ps).
    road : RoadSpectrum
        The road it applies to.
    n_sigma : float
        Multiple of the RMS that must stay below the bound [-] (3: a 3-sigma bound).
    ratio : float
        Multiplier of the bound [-] (e.g. 0.7 with "supply": 70 % of Ps).

    Raises
    ------
    ValueError
        For an unknown output, a bound that is not > 0 or not valid for the output, or n_sigma
        or ratio not > 0.
    """

    output: str
    bound: float | str
    road: RoadSpectrum = RoadSpectrum("C", 20.0)
    n_sigma: float = 3.0
    ratio: float = 1.0

    def __post_init__(self) -> None:
        if self.output not in OUTPUTS:
            raise ValueError(f"RMSBound output {self.output!r} is not one of {OUTPUTS}")
        _named("RMSBound", self.output, self.bound, {"static": ("tire_load",), "supply": ("pressure",)})
        _positive("RMSBound", "n_sigma", self.n_sigma)
        _positive("RMSBound", "ratio", self.ratio)
        if not isinstance(self.road, RoadSpectrum):
            raise ValueError(f"RMSBound road must be a RoadSpectrum, got {self.road!r}")

    def bounds(self, points: list[LoopModel], actuator: HydraulicActuator) -> np.ndarray:
        """The bound at each point.

        Parameters
        ----------
        points : list of LoopModel
            The mass points.
        actuator : HydraulicActuator
            Its Ps for "supply".

        Returns
        -------
        numpy.ndarray
            (points,) in the output's SI unit.
        """
        return bound_values(self.bound, self.ratio, points, actuator)

    def describe(self) -> str:
        """One line, e.g. "3 sigma deflection <= 0.08 on ISO 8608 class C at 20 m/s"."""
        return f"{self.n_sigma:g} sigma {self.output} <= {_describe_bound(self.bound, self.ratio)} on {self.road}"


@dataclass(frozen=True)
class HinfBound:
    """Constraint: swept H-infinity norm from road velocity to body acceleration <= gamma at every point.

    Parameters
    ----------
    gamma : float
        The level [1/s], > 0.

    Raises
    ------
    ValueError
        If gamma is not finite and > 0.
    """

    gamma: float = 5.3

    def __post_init__(self) -> None:
        _positive("HinfBound", "gamma", self.gamma)

    def describe(self) -> str:
        """One line, e.g. "swept Hinf <= 5.3 1/s"."""
        return f"swept Hinf <= {self.gamma:g} 1/s"


@dataclass(frozen=True)
class StabilityMargin:
    """Constraint: rightmost root of the delayed loop <= -sigma at every mass point.

    A second instance at a longer delay (sigma 0) is a delay-margin proxy; the exact margin is
    checked afterwards by ``analysis.verify``.

    Parameters
    ----------
    sigma : float
        Decay rate [1/s], >= 0.
    delay : float, optional
        The delay it is evaluated at [s] (None: the design delay).

    Raises
    ------
    ValueError
        If sigma is negative or the delay is negative.
    """

    sigma: float = 2.0
    delay: float | None = None

    def __post_init__(self) -> None:
        _positive("StabilityMargin", "sigma", self.sigma, allow_zero=True)
        if self.delay is not None:
            _positive("StabilityMargin", "delay", self.delay, allow_zero=True)

    def describe(self) -> str:
        """One line, e.g. "rightmost root <= -2 1/s"."""
        d = "" if self.delay is None else f" at delay {self.delay * 1e3:g} ms"
        return f"rightmost root <= -{self.sigma:g} 1/s{d}"


@dataclass(frozen=True)
class BumpBound:
    """Constraint on the linear loop's peak on a bump at the four vertices: max_t |y(t)| <= ratio * bound.

    A linear surrogate of :class:`BumpCheck` (they agree while |P_L| stays below Ps); the
    pressure bound keeps the nonlinear loop away from the w0 floor, where the seed's slave
    divides by a vanishing w0 and diverges.

    Parameters
    ----------
    output : str
        "acc" (body acceleration [m/s^2]), "deflection" [m], "tire_load" [N], "force" [N] or
        "pressure" [Pa].
    bound : float or str
        SI bound, or "passive" (the passive car's peak at the same vertex), "static" (tire
        load) or "supply" (pressure: Ps).
    ratio : float
        Multiplier of the bound [-].
    bump : BumpInput
        The bump (default: the seed's 60 mm at 8 Hz).

    Raises
    ------
    ValueError
        For an output or named bound that does not apply, or a bound or ratio not > 0.
    """

    output: str
    bound: float | str
    ratio: float = 1.0
    bump: BumpInput = BumpInput()

    def __post_init__(self) -> None:
        if self.output not in OUTPUTS[1:]:
            raise ValueError(f"BumpBound output {self.output!r} must be one of {OUTPUTS[1:]}")
        named = {"passive": OUTPUTS[1:], "static": ("tire_load",), "supply": ("pressure",)}
        _named("BumpBound", self.output, self.bound, named)
        _positive("BumpBound", "ratio", self.ratio)

    def describe(self) -> str:
        """One line, e.g. "bump peak pressure <= 0.85 x Ps (linear, vertices)"."""
        return f"bump peak {self.output} <= {_describe_bound(self.bound, self.ratio)} (linear, vertices)"


@dataclass(frozen=True)
class BumpCheck:
    """Nonlinear check on a bump at every vertex: peak body acceleration <= ratio x passive,
    max deflection <= zmax, max tire-load ratio < 1, no divergence (the compiled loop).

    Parameters
    ----------
    ratio : float or None
        Largest peak body acceleration relative to the passive car [-]; None: no comfort
        criterion, only the safety ones (a road-holding design of the trade-off family).
    bump : Bump
        The road (default: the seed's bump, 60 mm, 1.5625 m at 12.5 m/s).
    t_end, dt : float
        Run length and step [s].

    Raises
    ------
    ValueError
        If ratio, t_end or dt is not > 0, or t_end is not a whole number of steps dt within
        the step limit of one run (``stepping.MAX_STEPS``).
    """

    ratio: float | None = 0.9
    bump: Bump = field(default_factory=Bump)
    t_end: float = defaults.T_END
    dt: float = defaults.DT

    def __post_init__(self) -> None:
        for name in ("ratio", "t_end", "dt"):
            if name != "ratio" or self.ratio is not None:
                _positive("BumpCheck", name, getattr(self, name))
        _run_steps("BumpCheck", self.t_end, self.dt)

    def describe(self) -> str:
        """One line, e.g. "bump peak <= 0.9 x passive at every vertex (nonlinear)"."""
        if self.ratio is None:
            return "bump: no divergence, deflection <= zmax, tire-load ratio < 1 at every vertex (nonlinear)"
        return f"bump peak <= {self.ratio:g} x passive at every vertex (nonlinear)"


@dataclass(frozen=True)
class RoadCheck:
    """Nonlinear Monte Carlo on an ISO 8608 road over the mass box (the compiled loop).

    It passes with no divergence, no step on the w0 floor, the p99 of the per-run maximum
    deflection within zmax, the median Wk RMS at most ``median_ratio`` x the passive car's
    (same masses and roads), and at most ``worse_runs`` runs above their paired passive run.

    Parameters
    ----------
    road_class : str
        ISO 8608 class "A" ... "H".
    speed : float
        Vehicle speed [m/s].
    runs : int
        Runs (uniform over the mass box) [-].
    t_end : float
        Run length [s].
    median_ratio : float
        Largest median Wk RMS relative to passive [-].
    worse_runs : int
        Most runs allowed above their paired passive run [-].
    seed : int
        Batch seed (masses and roads) [-].
    dt : float
        Step [s].

    Raises
    ------
    ValueError
        For an unknown road class, a number out of its domain, or a t_end that is not a
        whole number of steps dt within the step limit of one run (``stepping.MAX_STEPS``).
    """

    road_class: str = "C"
    speed: float = 20.0
    runs: int = 200
    t_end: float = 10.0
    median_ratio: float = 1.0
    worse_runs: int = 0
    seed: int = 0
    dt: float = defaults.DT

    def __post_init__(self) -> None:
        object.__setattr__(self, "road_class", parse_class(self.road_class, "RoadCheck road class"))
        for name in ("speed", "t_end", "median_ratio", "dt"):
            _positive("RoadCheck", name, getattr(self, name))
        for name in ("runs", "worse_runs", "seed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (1 if name == "runs" else 0):
                raise ValueError(f"RoadCheck {name} must be an integer >= {1 if name == 'runs' else 0}, got {v!r}")
        _run_steps("RoadCheck", self.t_end, self.dt)

    @property
    def label(self) -> str:
        """A short name, e.g. "C20"."""
        return f"{self.road_class}{self.speed:g}"

    def describe(self) -> str:
        """One line, e.g. "ISO 8608 C at 20 m/s, 200 runs (nonlinear)"."""
        return f"ISO 8608 {self.road_class} at {self.speed:g} m/s, {self.runs} runs of {self.t_end:g} s (nonlinear)"


#: The smooth constraints of :func:`~suspension.tuning.tune`.
Constraint = RMSBound | HinfBound | StabilityMargin | BumpBound
#: The nonlinear checks.
Check = BumpCheck | RoadCheck
