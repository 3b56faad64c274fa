"""Verification of a master gain run on sensors: the sampled observer loop over the mass box (docs/sensors.md).

:func:`verify_sampled` checks, at the four vertices and on a grid of the box, with the Kalman
filter at the nominal masses:

* the spectral radius of the discrete loop at the controller rate (exact for the sampled system);
* the swept peak of the road-velocity -> body-acceleration gain of the sampled loop (M31);
* the time-averaged Wk RMS (and the other outputs) with the ISO road and the sensor noise (M30).

As :func:`~suspension.analysis.verify.verify`, it is a check of the master loop on the linear model (M7): the slave
is taken to track v = u_{k-d} exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize_scalar

from ... import defaults
from ...params import HydraulicActuator, QuarterCar, Uncertainty
from ...sensors import Sensors
from ...validation import check_nonnegative
from ..estimator import Estimator
from ..iso_spectra import RoadSpectrum
from ..model import LinearModel, linear_model
from .boxfilter import box_filter
from .loop import loop_matrices, spectral_radius
from .rms import SAMPLED_OUTPUTS, SampledGain, sampled_rms

__all__ = ["SampledReport", "verify_sampled", "sampled_hinf"]


def sampled_hinf(
    K: np.ndarray,
    model: LinearModel,
    estimator: Estimator | None,
    d: int,
    h: float,
    *,
    fmin: float = 0.05,
    points: int = 160,
) -> tuple[float, float]:
    """Swept peak of :func:`~.rms.sampled_gain` from ``fmin`` to the Nyquist frequency.

    A log grid, then a bounded scalar search in log f between the neighbours of the largest node.

    Parameters
    ----------
    K : numpy.ndarray
        (5,) master gain.
    model : LinearModel
        The plant at one mass pair.
    estimator : Estimator or None
        The filter, or None for the sampled full-state master.
    d : int
        Delay in samples.
    h : float
        Period [s].
    fmin : float
        Lowest frequency [Hz].
    points : int
        Grid points [-].

    Returns
    -------
    peak : float
        [1/s] (inf for an unstable loop).
    freq : float
        Its frequency [Hz].
    """
    gain = SampledGain(K, model, estimator, d, h)
    f = np.geomspace(fmin, 0.5 / h * (1 - 1e-6), points)
    g = gain(f)
    k = int(np.argmax(g))
    if not np.isfinite(g[k]):
        return math.inf, math.nan
    lo, hi = math.log(f[max(k - 1, 0)]), math.log(f[min(k + 1, f.size - 1)])
    res = minimize_scalar(
        lambda lf: -float(gain(math.exp(lf))[0]),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-6},
    )
    if -res.fun > g[k]:
        return float(-res.fun), float(math.exp(res.x))
    return float(g[k]), float(f[k])


@dataclass(frozen=True, eq=False)
class SampledReport:
    """The checks of a gain on the sampled observer loop at each mass point (:func:`verify_sampled`).

    Attributes
    ----------
    K : numpy.ndarray
        (5,) the gain [m*sqrt(Pa) per state unit].
    delay : float
        Input delay [s] (a whole number ``d`` of periods).
    d : int
        Delay in samples.
    sensors : Sensors or None
        The sensors (None: the sampled full-state master).
    estimator : Estimator or None
        The filter at the nominal masses.
    road : RoadSpectrum
        The road of the RMS figures.
    points : numpy.ndarray
        (P, 2) the mass points (ms, mu) [kg]: the four vertices first, then the grid.
    rho : numpy.ndarray
        (P,) spectral radius of the discrete loop [-].
    hinf : numpy.ndarray
        (P,) swept peak of |body acceleration / road velocity| [1/s].
    hinf_freq : numpy.ndarray
        (P,) its frequency [Hz].
    sigma : numpy.ndarray
        (P, 5) RMS of :data:`~.rms.SAMPLED_OUTPUTS` [SI units] with road and noise.
    rel_error : numpy.ndarray
        (P, 5) estimated relative quadrature error of sigma^2 over the period [-].
    period : float
        The sampling period h [s].
    min_decay : float
        The slowest decay rate [1/s] the check asks of the loop at every point.
    """

    K: np.ndarray
    delay: float
    d: int
    sensors: Sensors | None
    estimator: Estimator | None
    road: RoadSpectrum
    points: np.ndarray
    rho: np.ndarray
    hinf: np.ndarray
    hinf_freq: np.ndarray
    sigma: np.ndarray
    rel_error: np.ndarray
    period: float = 1e-3
    min_decay: float = defaults.LOOP_MIN_DECAY

    @property
    def stable(self) -> bool:
        """True if the spectral radius is < 1 at every point."""
        return bool(np.all(self.rho < 1.0))

    @property
    def decay(self) -> np.ndarray:
        """(P,) the slowest decay rate of the loop, -ln(rho) / h [1/s] (<= 0 if unstable)."""
        with np.errstate(divide="ignore"):
            return -np.log(self.rho) / self.period

    @property
    def passed(self) -> bool:
        """True if every point is stable with a decay rate of at least :attr:`min_decay`.

        ``stable`` alone accepts a mode that takes minutes to decay, which the nonlinear loop
        can turn into a drift (the plain filter's 0.0035 1/s, docs/sensors.md sec. 9).
        """
        return self.stable and bool(np.all(self.decay >= self.min_decay))

    def get(self, output: str) -> np.ndarray:
        """RMS of one output of :data:`~.rms.SAMPLED_OUTPUTS` per point [SI unit].

        Parameters
        ----------
        output : str
            An output name.

        Returns
        -------
        numpy.ndarray
            (P,).
        """
        return self.sigma[:, SAMPLED_OUTPUTS.index(output)]

    def as_dict(self) -> dict[str, Any]:
        """The figures as plain Python data (JSON-safe apart from inf for an unstable point).

        Returns
        -------
        dict
        """
        return {
            "K": self.K.tolist(),
            "delay": self.delay,
            "signals": None if self.sensors is None else list(self.sensors.signals),
            "rate": None if self.sensors is None else self.sensors.rate,
            "road": self.road.label(),
            "points": self.points.tolist(),
            "rho": self.rho.tolist(),
            "hinf": self.hinf.tolist(),
            "wk_acc": self.get("wk_acc").tolist(),
            "stable": self.stable,
            "decay": self.decay.tolist(),
            "min_decay": self.min_decay,
            "passed": self.passed,
        }


def verify_sampled(  # long: the checks of every point, one after another, read best in one place
    K: npt.ArrayLike,
    sensors: Sensors | None = Sensors(),
    delay: float = 0.005,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    road: RoadSpectrum = RoadSpectrum(),
    *,
    grid: int = 3,
    estimator: Estimator | None = None,
    rate: float | None = None,
    hinf: bool = True,
    nodes: int = 6,
    min_decay: float = defaults.LOOP_MIN_DECAY,
) -> SampledReport:
    """Spectral radius, swept H-infinity peak and Wk RMS of the sampled observer loop over the box.

    Parameters
    ----------
    K : array_like
        Master gain (5,) [m*sqrt(Pa) per state unit].
    sensors : Sensors or None
        The sensor set; None checks the sampled full-state master u_k = K x_k at ``rate``.
    delay : float
        Input delay tau [s]; tau * rate must be a whole number.
    car, actuator, uncertainty : QuarterCar, HydraulicActuator, Uncertainty
        The nominal plant and the mass box.
    road : RoadSpectrum
        The road of the RMS figures (and, by default, of the filter's process noise).
    grid : int
        Also an n x n grid of the box (n >= 2; 0 or 1: the vertices only).
    estimator : Estimator, optional
        The filter (default: :func:`~.boxfilter.box_filter` of ``K`` and ``sensors`` on ``road``,
        the one ``RigController.from_design`` builds).
    rate : float, optional
        The rate [Hz] for ``sensors=None`` (default 1 kHz); ignored otherwise.
    hinf : bool
        Also sweep the H-infinity peak (the slowest part).
    nodes : int
        Gauss-Legendre nodes over the period for the RMS [-].
    min_decay : float
        The slowest decay rate [1/s] :attr:`SampledReport.passed` asks at every point, >= 0.

    Returns
    -------
    SampledReport

    Raises
    ------
    ValueError
        If K does not have 5 entries, tau * rate is not whole, or the filter cannot be built
        (undetectable sensor set, a zero noise).
    """
    min_decay = check_nonnegative("min_decay", min_decay)
    K = np.asarray(K, float).ravel()
    if K.shape != (5,) or not np.all(np.isfinite(K)):
        raise ValueError(f"K must be 5 finite numbers, got {K!r}")
    if sensors is None:
        timing = Sensors(rate=1000.0 if rate is None else rate)
        est = None
    else:
        timing = sensors
        est = (
            box_filter(K, sensors, delay, car, actuator, road, uncertainty=uncertainty)[0]
            if estimator is None
            else estimator
        )
        if est.sensors != sensors:
            raise ValueError("estimator was designed for other sensors than the ones given")
    d = timing.delay_samples(delay)
    h = timing.period
    pts = list(uncertainty.vertices(car))
    if grid and grid >= 2:
        pts += [p for p in uncertainty.grid(car, grid) if p not in pts]
    rho, hi, hf, sig, err = [], [], [], [], []
    for ms, mu in pts:
        m = linear_model(car, actuator, ms, mu)
        Cp = Dp = None
        if est is not None:
            Cp, Dp = est.rows(m)
        rho.append(spectral_radius(loop_matrices(K, m.A, m.B.ravel(), h, d, est, Cp, Dp)))
        s, e = sampled_rms(K, m, est, d, h, road, nodes=nodes)
        sig.append(s)
        err.append(e)
        pk, pf = sampled_hinf(K, m, est, d, h) if hinf else (math.nan, math.nan)
        hi.append(pk)
        hf.append(pf)
    return SampledReport(
        K=K,
        delay=float(delay),
        d=d,
        sensors=sensors,
        estimator=est,
        road=road,
        points=np.array(pts, float),
        rho=np.array(rho),
        hinf=np.array(hi),
        hinf_freq=np.array(hf),
        sigma=np.array(sig),
        rel_error=np.array(err),
        period=h,
        min_decay=min_decay,
    )
