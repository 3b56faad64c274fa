"""Road preview in the compiled loop: the sensor ahead of the wheel, the master's feedforward (docs/preview.md sec. 6).

``simulate(..., preview=Preview(0.2))`` runs the full-state master with u = K x + u_ff, where
u_ff,k = -sum_j F_j xi_{k+j} is computed in the core from the road read tp ahead of the wheel
(rust/preview.rs, docs/model.md M41). The gains F are those of
``analysis.preview_feedforward`` for the controller's K (its linear optimum at the 3 sigma
bounds, piecewise linear with 20 ms knots), designed at the run's car on the preview's
``design_road``, unless given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import defaults
from .analysis import RoadSpectrum, preview_feedforward
from .analysis.feedforward import KNOTS
from .controllers import MasterSlave
from .params import HydraulicActuator, QuarterCar
from .validation import check_finite, check_nonnegative, check_positive

__all__ = ["Preview", "core_preview"]


@dataclass(frozen=True, eq=False)
class Preview:
    """A road-preview sensor and the feedforward gains of the master.

    Parameters
    ----------
    time : float
        Preview time tp = L / v [s], a whole number (>= 1) of ``period``.
    period : float
        The preview master's sample period h [s] (default the sensors' 1 kHz); the feedforward
        is held over it.
    noise : float
        RMS of the height noise of each previewed point [m] (>= 0).
    offset : float
        Constant offset of the previewed heights [m].
    speed_error : float
        Relative error of the speed estimate (> -1, < 1): every point is read tp * speed_error
        late (> 0) or early, rounded to the run's step.
    design_road : RoadSpectrum
        The road model of the gains (docs/model.md M29; ISO C at 20 m/s by default); its
        cut-off turns the previewed heights into the model's white samples.
    knots : float or None
        The knot spacing of the designed gains [s] (``preview_feedforward``; None: every tap free).
    gains : numpy.ndarray, optional
        F_j, j = 0..tp/h - 1 [m*sqrt(Pa) per m/s]; None: designed for the run's K and car.
    lost_at : float, optional
        The time the sensor stops delivering (occlusion, a fault) [s]; the points it would have
        read from then on are the road model's mean, so the register drains and the feedforward
        runs out over tp, without a jump (docs/model.md M41a). None: never.

    Raises
    ------
    ValueError
        For a bad value, naming it.
    """

    time: float = 0.2
    period: float = 1.0 / defaults.SENSOR_RATE
    noise: float = 0.0
    offset: float = 0.0
    speed_error: float = 0.0
    design_road: RoadSpectrum = field(default_factory=RoadSpectrum)
    knots: float | None = KNOTS
    gains: np.ndarray | None = None
    lost_at: float | None = None

    def __post_init__(self) -> None:
        check_positive("preview time", self.time)
        check_positive("preview period", self.period)
        check_nonnegative("preview noise", self.noise)
        check_finite("preview offset", self.offset)
        e = check_finite("preview speed_error", self.speed_error)
        if not -1.0 < e < 1.0:
            raise ValueError(f"preview speed_error must be in (-1, 1), got {self.speed_error!r}")
        if self.lost_at is not None:
            check_nonnegative("preview lost_at", self.lost_at)
        if not isinstance(self.design_road, RoadSpectrum):
            raise ValueError(f"preview design_road must be a RoadSpectrum, got {self.design_road!r:.80}")
        n = round(self.time / self.period)
        if n < 1 or abs(self.time / self.period - n) > 1e-9 * n:
            raise ValueError(f"preview time={self.time!r} must be a whole (>= 1) multiple of period={self.period!r}")
        if self.gains is not None:
            g = np.array(self.gains, float).ravel()
            if g.size != n or not np.all(np.isfinite(g)):
                raise ValueError(f"preview gains must be {n} finite numbers (time / period), got {self.gains!r:.80}")
            g.setflags(write=False)
            object.__setattr__(self, "gains", g)

    @property
    def taps(self) -> int:
        """N = time / period."""
        return round(self.time / self.period)

    @property
    def cutoff_rate(self) -> float:
        """omega_c = 2 pi n_c v of the design road [1/s]."""
        return 2 * math.pi * self.design_road.cutoff * self.design_road.speed

    def designed(
        self, K: Any, delay: float, car: QuarterCar = QuarterCar(), actuator: HydraulicActuator = HydraulicActuator()
    ) -> Preview:
        """This preview with the gains of ``preview_feedforward`` for the gain K (kept if already set).

        Parameters
        ----------
        K : array_like
            The master gain on x1..x5 [m*sqrt(Pa) per state unit].
        delay : float
            The master's input delay [s], a whole number of ``period``.
        car, actuator : QuarterCar, HydraulicActuator
            The model the gains are designed on.

        Returns
        -------
        Preview
        """
        if self.gains is not None:
            return self
        ff = preview_feedforward(
            K, self.time, car, actuator, self.design_road, h=self.period, delay=delay, knots=self.knots
        )
        return replace(self, gains=ff.F)

    def core_args(self, dt: float) -> dict[str, Any]:
        """The core's preview arguments at the run's step dt (gains must be set).

        Parameters
        ----------
        dt : float
            The run's step [s]; ``period`` must be a whole number of it.

        Returns
        -------
        dict
            ``preview_gains`` and ``preview`` = (period in steps, omega_c, noise, offset, shift in steps,
        the first point not delivered).
        """
        if self.gains is None:
            raise ValueError("the preview's gains are not set: call Preview.designed(K, delay) first")
        m = round(self.period / dt)
        if m < 1 or abs(self.period / dt - m) > 1e-9 * m:
            raise ValueError(f"preview period={self.period!r} must be a whole (>= 1) multiple of dt={dt!r}")
        shift = round(self.time * self.speed_error / dt)
        # point i enters the window (is read) at sample i - N: lost from the first sample at or after lost_at
        lost = 2**64 - 1 if self.lost_at is None else self.taps + math.ceil(self.lost_at / self.period - 1e-9)
        return {
            "preview_gains": np.ascontiguousarray(self.gains, float),
            "preview": (m, self.cutoff_rate, float(self.noise), float(self.offset), int(shift), int(lost)),
        }


def core_preview(
    preview: Any,
    controller: Any,
    sensors: Any,
    car: QuarterCar,
    actuator: HydraulicActuator,
    delay: float,
    dt: float,
) -> dict[str, Any]:
    """``simulate``'s core arguments for ``preview`` on ``controller``, its gains designed if unset.

    Parameters
    ----------
    preview : Preview
        The preview.
    controller : MasterSlave
        The run's controller (its K).
    sensors : object
        The run's sensors: must be None (the preview acts on the full-state master).
    car, actuator : QuarterCar, HydraulicActuator
        The run's model (the gains are designed on it).
    delay, dt : float
        The master's delay and the run's step [s].

    Returns
    -------
    dict
        ``Preview.core_args``.

    Raises
    ------
    ValueError
        For a preview that is not a Preview, a controller that is not MasterSlave, or sensors.
    """
    if not isinstance(preview, Preview):
        raise ValueError(f"preview must be a Preview or None, got {preview!r:.80}")
    if not isinstance(controller, MasterSlave) or sensors is not None:
        raise ValueError(
            "preview acts on the full-state master: it needs a MasterSlave controller and sensors=None "
            f"(got {type(controller).__name__}{', sensors' if sensors is not None else ''})"
        )
    return preview.designed(controller.K, delay, car, actuator).core_args(dt)
