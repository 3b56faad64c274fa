"""``tune_observer``: the master gain and the filter's weight for the sampled observer loop (docs/sensors.md sec. 6).

The comfort tuner (:func:`~.tuner.tune`) designs K for full-state feedback under the exact delay.
On sensors the loop is the sampled observer loop of :mod:`suspension.analysis.sampled`; this
tuner minimises the same objective there, the worst Wk RMS over the mass grid relative to the
passive car on one road (M30), subject to a spectral radius below 1 at every point and to the
other figures (RMS deflection, tire load and force, each at its worst over the grid) staying
at most those of the starting gain as a sampled full-state master (so that comfort is not
bought with travel, grip or force the full-state design did not use); the bounds enter as an
exact penalty:

1. the filter's road-noise weight ``q_scale`` (the ratio of assumed process to measurement noise)
   is scanned on a log grid with K fixed;
2. then K (relative steps on each entry) and log10(q_scale) together by Nelder-Mead, derivative
   free, from the best scanned point.

The plants are discretised once per mass point (:class:`~suspension.analysis.SampledPlant`), so
one evaluation is a filter design and a discrete Lyapunov equation per point.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize

from .. import analysis as an
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from ..sensors import Sensors

__all__ = ["ObserverDesign", "tune_observer"]

#: The objective of an unstable point: larger than any ratio to the passive car.
UNSTABLE = 1e3
#: The filter weights scanned by default: 1e-6 ... 10.
Q_SCALES = (1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 0.1, 1.0, 10.0)
#: Weight of the bound violations (relative excess of deflection, tire load, force) in the objective.
PENALTY = 10.0
#: The bounded outputs (indices into SAMPLED_OUTPUTS: deflection, tire_load, force).
BOUNDED = (2, 3, 4)


@dataclass(frozen=True, eq=False)
class ObserverDesign:
    """What :func:`tune_observer` found.

    Attributes
    ----------
    K : numpy.ndarray
        (5,) the master gain [m*sqrt(Pa) per state unit].
    q_scale : float
        The filter's road-noise weight (``kalman_estimator(q_scale=...)``) [-].
    estimator : Estimator
        The filter at K's q_scale, nominal masses.
    report : SampledReport
        :func:`~suspension.analysis.verify_sampled` of K with that filter over the vertices and the grid.
        The tuner works with the plain Kalman filter (decay margin 0), whose leakage mode decays at
        about 0.004 1/s, so ``report.passed`` (the decay check) is False: run the gain with
        ``RigController.from_design(K, sensors, q_scale=...)``, whose box filter adds the margin and
        scales the weight (``defaults.FILTER_Q_RATIOS``, docs/sensors.md sec. 9), and check it with
        ``analysis.loop_decay``.
    objective : float
        Worst Wk RMS / passive over the grid at (K, q_scale), plus PENALTY times the relative
        excess of the worst deflection, tire load and force over the start's full-state worst [-].
    start_objective : float
        The same at the start (K0, best scanned q_scale) [-].
    scan : tuple of (float, float)
        (q_scale, objective) of the scan with K0.
    evaluations : int
        Objective evaluations [-].
    """

    K: np.ndarray
    q_scale: float
    estimator: an.Estimator
    report: an.SampledReport
    objective: float
    start_objective: float
    scan: tuple[tuple[float, float], ...]
    evaluations: int


class _Objective:
    """Worst Wk RMS / passive over the points of (K, log10 q_scale); UNSTABLE + rho if a point is unstable."""

    def __init__(self, sensors, car, actuator, road, pts, d, passive, K0):
        self.sensors, self.car, self.actuator, self.road, self.d = sensors, car, actuator, road, d
        self.plants = [an.SampledPlant(an.linear_model(car, actuator, a, b), road, sensors.period, 3) for a, b in pts]
        self.passive = passive
        self.bound = np.max([p.rms(K0, None, d)[0][list(BOUNDED)] for p in self.plants], axis=0)
        self.cache: dict[float, an.Estimator] = {}
        self.count = 0

    def estimator(self, lq: float) -> an.Estimator:
        key = round(lq, 12)
        if key not in self.cache:
            self.cache[key] = an.kalman_estimator(self.sensors, self.car, self.actuator, self.road, q_scale=10.0**key)
        return self.cache[key]

    def __call__(self, K: np.ndarray, lq: float) -> float:
        self.count += 1
        est = self.estimator(lq)
        worst, peak = 0.0, np.zeros(len(BOUNDED))
        for p, ref in zip(self.plants, self.passive):
            sig, _ = p.rms(K, est, self.d)
            if not np.isfinite(sig[0]):
                loop = an.loop_matrices(K, p.model.A, p.model.B.ravel(), p.h, self.d, est, *est.rows(p.model))
                return UNSTABLE + an.spectral_radius(loop)
            worst = max(worst, float(sig[0]) / ref)
            peak = np.maximum(peak, sig[list(BOUNDED)])
        return worst + PENALTY * float(np.sum(np.maximum(peak / self.bound - 1.0, 0.0)))


def tune_observer(  # long: the scan, the search and the report in one readable sequence
    K0: npt.ArrayLike,
    sensors: Sensors = Sensors(),
    delay: float = 0.005,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    road: an.RoadSpectrum = an.RoadSpectrum(),
    *,
    grid: int = 3,
    q_scales: Sequence[float] = Q_SCALES,
    tune_gain: bool = True,
    max_evals: int = 400,
    step: float = 0.1,
) -> ObserverDesign:
    """Tune the filter's weight, then K and the weight together, for the sampled observer loop.

    Parameters
    ----------
    K0 : array_like
        (5,) the starting gain, e.g. the full-state comfort design's K.
    sensors : Sensors
        The sensor set and rate.
    delay : float
        Input delay [s] (a whole number of periods).
    car, actuator, uncertainty : QuarterCar, HydraulicActuator, Uncertainty
        The nominal plant and the mass box.
    road : RoadSpectrum
        The objective's road (and the filter's process noise).
    grid : int
        The n x n mass grid of the objective (n >= 2; it contains the vertices).
    q_scales : sequence of float
        The scanned filter weights, > 0.
    tune_gain : bool
        Also search K (else only the scan).
    max_evals : int
        Objective evaluations of the Nelder-Mead search [-].
    step : float
        Initial relative step of each K entry and of log10(q_scale) [-].

    Returns
    -------
    ObserverDesign

    Raises
    ------
    ValueError
        If K0 does not have 5 finite entries, a weight is not > 0, grid < 2, or the filter
        cannot be built (undetectable sensor set, zero noise, delay not whole).
    """
    K0 = np.asarray(K0, float).ravel()
    if K0.shape != (5,) or not np.all(np.isfinite(K0)):
        raise ValueError(f"K0 must be 5 finite numbers, got {K0!r}")
    if not q_scales or any(not (math.isfinite(q) and q > 0) for q in q_scales):
        raise ValueError(f"q_scales must be finite and > 0, got {q_scales!r}")
    if grid < 2:
        raise ValueError(f"grid must be >= 2, got {grid!r}")
    d = sensors.delay_samples(delay)
    pts = uncertainty.grid(car, grid)
    passive = an.rms(np.zeros(5), [an.loop_model(car, actuator, a, b, passive=True) for a, b in pts], road, delay)
    obj = _Objective(sensors, car, actuator, road, pts, d, passive.get("wk_acc"), K0)
    scan = tuple((float(q), obj(K0, math.log10(q))) for q in q_scales)
    q_best, start = min(scan, key=lambda t: t[1])
    K, lq, best = K0.copy(), math.log10(q_best), start
    if tune_gain:
        z0 = np.zeros(6)
        z0[5] = lq
        simplex = np.vstack([z0] + [z0 + step * np.eye(6)[i] * (1.0 if i < 5 else 10.0) for i in range(6)])
        res = minimize(
            lambda z: obj(K0 * (1.0 + z[:5]), z[5]),
            z0,
            method="Nelder-Mead",
            options={"initial_simplex": simplex, "maxfev": max_evals, "xatol": 1e-4, "fatol": 1e-5},
        )
        if res.fun < best:
            K, lq, best = K0 * (1.0 + res.x[:5]), float(res.x[5]), float(res.fun)
    est = obj.estimator(lq)
    report = an.verify_sampled(K, sensors, delay, car, actuator, uncertainty, road, grid=grid, estimator=est)
    return ObserverDesign(
        K=K,
        q_scale=10.0 ** round(lq, 12),
        estimator=est,
        report=report,
        objective=best,
        start_objective=start,
        scan=scan,
        evaluations=obj.count,
    )
