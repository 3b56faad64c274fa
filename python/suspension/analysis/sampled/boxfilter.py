"""The observer loop judged, and its filter chosen, over the mass box (docs/sensors.md sec. 9).

* :func:`loop_decay` -- the slowest decay rate of the sampled observer loop (M25, M28) with a
  filter already built, on the plant at the nominal masses and the box's vertices (or given
  points): the decay check that :func:`~.verify.verify_sampled` makes of a design, alone
  and in a few milliseconds, so that a run can check its loop before it starts;
* :func:`box_filter` -- the Kalman filter whose decay margin alpha (M37) maximises that rate
  over the box. A filter tuned at one point is not robust: at 1 kHz alpha = 0 leaves the
  actuator's leakage mode at 0.004 1/s (the drift), and alpha = 5 1/s makes the light vertices
  unstable; the best alpha depends on the rate and the gain, so it is searched.

As :func:`~.verify.verify_sampled`, this is the loop of the linear model (M7): the slave is
taken to track v = u_{k-d}.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
from scipy.optimize import minimize_scalar

from ... import defaults
from ...params import HydraulicActuator, QuarterCar, Uncertainty
from ...sensors import Sensors
from ...validation import check_positive
from ..estimator import Estimator, discretize, kalman_estimator
from ..iso_spectra import RoadSpectrum
from ..model import linear_model
from .loop import loop_matrices, spectral_radius

__all__ = ["LoopDecay", "loop_decay", "box_filter"]


@dataclass(frozen=True, eq=False)
class LoopDecay:
    """The slowest decay rate of a sampled observer loop at some plant masses.

    Attributes
    ----------
    points : numpy.ndarray
        (P, 2) plant masses (ms, mu) [kg]; by default the nominal car first, then the four vertices.
    rho : numpy.ndarray
        (P,) spectral radius of the discrete loop [-].
    period : float
        Sampling period h [s].
    min_decay : float
        The decay rate [1/s] every point must reach.
    """

    points: np.ndarray
    rho: np.ndarray
    period: float
    min_decay: float

    @property
    def decay(self) -> np.ndarray:
        """(P,) -ln(rho) / h [1/s]; <= 0 for an unstable point."""
        with np.errstate(divide="ignore"):
            return -np.log(self.rho) / self.period

    @property
    def worst(self) -> float:
        """The slowest decay rate over the points [1/s]."""
        return float(np.min(self.decay))

    @property
    def passed(self) -> bool:
        """True if every point decays at least at ``min_decay``."""
        return self.worst >= self.min_decay

    def reason(self) -> str:
        """One line: the worst point, its rho and decay rate against the required one."""
        i = int(np.argmin(self.decay))
        ms, mu = self.points[i]
        what = "unstable" if self.rho[i] >= 1.0 else "too slow"
        return (
            f"the sampled observer loop is {what} at ms = {ms:g} kg, mu = {mu:g} kg: rho = {self.rho[i]:.7f} "
            f"per {self.period * 1e3:g} ms, decay {self.decay[i]:.3g} 1/s < the required {self.min_decay:g} 1/s"
        )


def _points(car: QuarterCar, uncertainty: Uncertainty, points: Any) -> list[tuple[float, float]]:
    if points is None:
        return [(car.ms, car.mu)] + [p for p in uncertainty.vertices(car) if p != (car.ms, car.mu)]
    return [(float(ms), float(mu)) for ms, mu in points]


class _Plants:
    """The sampled plant at each point, computed once for many filters."""

    def __init__(self, sensors: Sensors, car: QuarterCar, actuator: HydraulicActuator, pts: list[Any]) -> None:
        self.pts, self.h, self.rows = pts, sensors.period, []
        for ms, mu in pts:
            m = linear_model(car, actuator, ms, mu)
            Cp, Dp = sensors.matrices(m, actuator)
            zoh = discretize(m.A, m.B, self.h)[:2]
            self.rows.append((m.A, m.B.ravel(), Cp, Dp, zoh))

    def rho(self, K: np.ndarray, d: int, filt: Any) -> np.ndarray:
        # A rig holds Bd, D as (5,), (p,) and an Estimator as (5, 1), (p, 1): one shape for loop_matrices.
        f = SimpleNamespace(
            Ad=np.asarray(filt.Ad, float), Bd=np.asarray(filt.Bd, float).ravel(), C=np.asarray(filt.C, float),
            D=np.asarray(filt.D, float).reshape(-1, 1), L=np.asarray(filt.L, float),
        )  # fmt: skip
        return np.array(
            [spectral_radius(loop_matrices(K, A, B, self.h, d, f, Cp, Dp, zoh)) for A, B, Cp, Dp, zoh in self.rows]
        )


def loop_decay(
    K: Any,
    filt: Any,
    sensors: Sensors,
    delay: float,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    min_decay: float = defaults.LOOP_MIN_DECAY,
    points: Any = None,
) -> LoopDecay:
    """The decay check of :func:`~.verify.verify_sampled` alone, for a filter already built.

    The filter keeps its own model; the plant takes the masses of ``car`` and of the four
    vertices of ``uncertainty`` about it (or the given ``points``), so a filter designed at
    one point is judged where the car may really be (docs/sensors.md sec. 9).

    Parameters
    ----------
    K : array_like
        (5,) master gain [m*sqrt(Pa) per state unit].
    filt : Estimator or RigController
        Anything with the filter's ``Ad`` (5, 5), ``Bd``, ``C`` (p, 5), ``D`` and ``L`` (5, p).
    sensors : Sensors
        The sensor set of the filter (its rate, and the plant's measurement rows).
    delay : float
        The input delay [s], a whole number of periods.
    car, actuator : QuarterCar, HydraulicActuator
        The plant's centre and actuator.
    uncertainty : Uncertainty
        The mass box (default the seed's).
    min_decay : float
        The required decay rate [1/s], >= 0.
    points : sequence of (float, float), optional
        The plant masses (ms, mu) [kg] to check instead of ``car`` and the box's vertices.

    Returns
    -------
    LoopDecay
    """
    K = np.asarray(K, float).ravel()
    plants = _Plants(sensors, car, actuator, _points(car, uncertainty, points))
    rho = plants.rho(K, sensors.delay_samples(delay), filt)
    return LoopDecay(points=np.array(plants.pts, float), rho=rho, period=plants.h, min_decay=float(min_decay))


def box_filter(
    K: Any,
    sensors: Sensors,
    delay: float,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    road: RoadSpectrum = RoadSpectrum(),
    *,
    uncertainty: Uncertainty = Uncertainty(),
    q_scale: float = 1.0,
    r_scale: float = 1.0,
    input_noise: float = 0.0,
    max_decay: float = defaults.FILTER_MAX_DECAY,
    points: Any = None,
) -> tuple[Estimator, LoopDecay]:
    """The Kalman filter at ``car`` whose loop holds the mass box: its decay margin and road weight chosen.

    For each road weight of ``defaults.FILTER_Q_RATIOS`` in turn (times ``q_scale``; a larger
    one trusts the sensors more than the model), alpha (M37) is chosen on [0, ``max_decay``]
    to maximise the worst decay rate of :func:`loop_decay` at the nominal masses and the four
    vertices (a grid, then a bounded scalar search): the rate rises with alpha until the
    mismatched vertices turn (docs/sensors.md sec. 9). The first weight whose loop reaches
    ``defaults.FILTER_TARGET_DECAY`` is kept (the least change to the road's Kalman filter);
    if none does, the fastest found.

    Parameters
    ----------
    K : array_like
        (5,) master gain [m*sqrt(Pa) per state unit].
    sensors : Sensors
        The sensor set and rate.
    delay : float
        Input delay [s], a whole number of periods.
    car, actuator : QuarterCar, HydraulicActuator
        The filter's model, and the centre of the box.
    road : RoadSpectrum
        The road whose level is the filter's process noise.
    uncertainty : Uncertainty
        The mass box.
    q_scale, r_scale, input_noise : float
        The filter's weights (``kalman_estimator``).
    max_decay : float
        The largest alpha searched [1/s], > 0.
    points : sequence of (float, float), optional
        The plant masses (ms, mu) [kg] the loop must hold instead of ``car`` and the vertices
        of ``uncertainty`` about it (for a filter whose model is not the box's centre).

    Returns
    -------
    Estimator
        The filter, its ``decay`` the alpha chosen.
    LoopDecay
        Its loop over the box.

    Raises
    ------
    ValueError
        For a bad input (``kalman_estimator``), or a ``max_decay`` that is not finite and > 0.
    """
    max_decay = check_positive("max_decay", max_decay)
    K = np.asarray(K, float).ravel()
    plants = _Plants(sensors, car, actuator, _points(car, uncertainty, points))
    d = sensors.delay_samples(delay)
    best: tuple[float, Estimator] | None = None
    for ratio in defaults.FILTER_Q_RATIOS:
        base = kalman_estimator(
            sensors, car, actuator, road, q_scale=q_scale * ratio, r_scale=r_scale, input_noise=input_noise
        )
        est = _best_decay(K, d, plants, base, float(max_decay))
        w = float(np.min(-np.log(plants.rho(K, d, est)))) / plants.h
        if best is None or w > best[0]:
            best = (w, est)
        if w >= defaults.FILTER_TARGET_DECAY:  # the least change to the road's Kalman filter that holds the box
            break
    assert best is not None
    est = best[1]
    return est, LoopDecay(
        points=np.array(plants.pts, float),
        rho=plants.rho(K, d, est),
        period=plants.h,
        min_decay=defaults.LOOP_MIN_DECAY,
    )


def _best_decay(K: np.ndarray, d: int, plants: _Plants, base: Estimator, max_decay: float) -> Estimator:
    """The filter of ``base``'s weights at the alpha in [0, max_decay] whose loop decays fastest at the points."""

    def worst(alpha: float) -> float:
        try:
            return float(np.min(-np.log(plants.rho(K, d, base.with_decay(alpha))))) / plants.h
        except ValueError:  # no Riccati solution at this alpha
            return -np.inf

    # a grid first: the worst rate over the points is a minimum of smooth curves, with kinks
    grid = np.linspace(0.0, max_decay, 13)
    vals = [worst(a) for a in grid]
    j = int(np.argmax(vals))
    step = grid[1] - grid[0]
    lo, hi = max(0.0, grid[j] - step), min(max_decay, grid[j] + step)
    res = minimize_scalar(lambda a: -worst(a), bounds=(lo, hi), method="bounded", options={"xatol": 0.005})
    alpha = float(res.x) if -float(res.fun) >= vals[j] else float(grid[j])
    return base.with_decay(alpha)
