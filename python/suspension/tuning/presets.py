"""The issue's problem as goal objects: the comfort design's goals and checks, and the trade-off family's.

The guards against the nonlinear loop's failure modes (a bound on the 3 sigma load pressure on
the roughest road in scope, a 4 sigma deflection bound there, and the bump's peak pressure)
are defaults, not options: without them the linear optimum drives the load pressure to the
supply pressure and diverges in the nonlinear loop (docs/tuning.md sec. 3).
"""

from __future__ import annotations

from .. import defaults
from ..analysis import RoadSpectrum
from .goals import BumpBound, BumpCheck, Check, Comfort, Constraint, HinfBound, RMSBound, RoadCheck, StabilityMargin

__all__ = ["ROADS_IN_SCOPE", "ROADS_BEYOND", "default_goals", "default_checks", "robustness_checks"]

#: The roads the issue asks a design to be robust on: ISO 8608 A-C at 10, 20 and 30 m/s and D at 10 m/s.
ROADS_IN_SCOPE = tuple((c, v) for c in "ABC" for v in (10.0, 20.0, 30.0)) + (("D", 10.0),)
#: The roads beyond the actuator's authority: D at 20 and 30 m/s.
ROADS_BEYOND = (("D", 20.0), ("D", 30.0))


def default_goals(
    *,
    road: RoadSpectrum = RoadSpectrum("C", 20.0),
    rough: RoadSpectrum = RoadSpectrum("D", 10.0),
    zmax: float = defaults.ZMAX,
    fmax: float = 2400.0,
    gamma: float = 5.3,
    sigma: float = 2.0,
    delay_margin: float | None = 0.006,
    tire_ratio: float = 1.0,
    deflection: float | None = None,
    pressure_fraction: float = 0.7,
    rough_deflection_sigmas: float = 4.0,
    bump_ratio: float | None = 0.88,
    bump_pressure: float | None = 0.85,
    bump_safety: bool = True,
) -> tuple[Comfort, list[Constraint]]:
    """Comfort on ``road`` subject to the issue's constraints and the nonlinear-safety guards.

    On ``road``: 3 sigma deflection <= ``deflection`` (default zmax), 3 sigma tire load <=
    ``tire_ratio`` x static load, 3 sigma force <= fmax; swept H-infinity <= gamma; rightmost
    root <= -sigma (and stable at ``delay_margin``); on the roughest road in scope (``rough``):
    3 sigma load pressure <= pressure_fraction x Ps and ``rough_deflection_sigmas`` sigma
    deflection <= zmax (4 sigma: the p99 of a 10 s run's maximum was 3.9 sigma for the designs
    seen); on the seed's bump (linear, vertices): peak acceleration <= bump_ratio x passive,
    deflection and tire load <= 0.95 of their limits (``bump_safety``), peak load pressure <=
    bump_pressure x Ps. None drops a bound.

    Parameters
    ----------
    road, rough : RoadSpectrum
        The road of the objective and the roughest road in scope.
    zmax : float
        Deflection limit [m].
    fmax : float
        Force bound of 3 sigma [N].
    gamma : float
        H-infinity bound [1/s].
    sigma : float
        Decay rate of the rightmost root [1/s].
    delay_margin : float or None
        A delay [s] at which the loop must still be stable (a delay-margin proxy).
    tire_ratio : float
        3 sigma tire load over the static load [-].
    deflection : float, optional
        3 sigma deflection bound on ``road`` [m] (default zmax).
    pressure_fraction : float
        3 sigma load pressure on ``rough`` over Ps [-].
    rough_deflection_sigmas : float
        Sigmas of the deflection bound on ``rough`` [-].
    bump_ratio, bump_pressure : float or None
        Bump peak acceleration over passive, bump peak pressure over Ps [-].
    bump_safety : bool
        Bump peak deflection and tire load <= 0.95 of zmax and of the static load.

    Returns
    -------
    objective : Comfort
    constraints : list
        The constraint objects.
    """
    cons: list[Constraint] = [
        RMSBound("deflection", zmax if deflection is None else deflection, road),
        RMSBound("tire_load", "static", road, ratio=tire_ratio),
        RMSBound("force", fmax, road),
        RMSBound("pressure", "supply", rough, ratio=pressure_fraction),
        RMSBound("deflection", zmax, rough, n_sigma=rough_deflection_sigmas),
        HinfBound(gamma),
        StabilityMargin(sigma),
    ]
    if delay_margin is not None:
        cons.append(StabilityMargin(0.0, delay_margin))
    if bump_ratio is not None:
        cons.append(BumpBound("acc", "passive", bump_ratio))
    if bump_safety:
        cons += [BumpBound("deflection", zmax, 0.95), BumpBound("tire_load", "static", 0.95)]
    if bump_pressure is not None:
        cons.append(BumpBound("pressure", "supply", bump_pressure))
    return Comfort(road), cons


def default_checks(*, runs: int = 200, t_end: float = 10.0, bump_ratio: float | None = 0.9) -> list[Check]:
    """The nonlinear checks a tuned design must pass: the seed's bump, and C at 20 and 30 m/s and D at 10 m/s.

    C 20 is the road tuned on; C 30 and D 10 are the roughest in scope for the deflection and the
    pressure (:func:`robustness_checks` has all ten).

    Parameters
    ----------
    runs : int
        Monte-Carlo runs per road [-].
    t_end : float
        Run length [s].
    bump_ratio : float or None
        Largest bump peak acceleration relative to passive [-] (None: the bump's safety criteria only).

    Returns
    -------
    list of BumpCheck and RoadCheck
    """
    return [BumpCheck(bump_ratio)] + [RoadCheck(c, v, runs, t_end) for c, v in (("C", 20.0), ("D", 10.0), ("C", 30.0))]


def robustness_checks(*, runs: int = 200, t_end: float = 10.0, beyond: bool = False) -> list[Check]:
    """A RoadCheck on every road in scope (ISO 8608 A-C at 10/20/30 m/s, D at 10 m/s), optionally D 20 and D 30.

    Parameters
    ----------
    runs : int
        Monte-Carlo runs per road [-].
    t_end : float
        Run length [s].
    beyond : bool
        Also D at 20 and 30 m/s (beyond the actuator's authority: they fail with today's slave).

    Returns
    -------
    list of RoadCheck
    """
    roads = ROADS_IN_SCOPE + (ROADS_BEYOND if beyond else ())
    return [RoadCheck(c, v, runs, t_end) for c, v in roads]
