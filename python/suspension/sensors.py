"""The sensors a car has: which signals, their noise and bias, the controller rate (docs/sensors.md).

A :class:`Sensors` object says which of :data:`SIGNALS` the controller measures, the RMS of
each signal's white noise and its constant bias (SI units), and the rate at which they are
sampled and held. Its :meth:`Sensors.matrices` give the measurement rows C_y, D_y of each
signal on the linear master model (docs/model.md M18-M22). Defaults and their sources:
docs/model.md Table 2.

No numpy at import time; the model is read by attribute (``A``, ``B``), so this module stays
below ``analysis``.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol

from . import defaults
from .params import HydraulicActuator
from .validation import check_finite, check_int, check_positive

__all__ = ["SIGNALS", "SIGNAL_RANGE", "DEFAULT_NOISE", "DEFAULT_SIGNALS", "Sensors", "check_sample"]

#: The signals a sensor set may contain, with what each measures and its SI unit.
SIGNALS: dict[str, tuple[str, str]] = {
    "deflection": ("suspension deflection x1 = xs - xw", "m"),
    "body_acc": ("body acceleration d2xs/dt2", "m/s^2"),
    "wheel_acc": ("wheel acceleration d2xw/dt2", "m/s^2"),
    "pressure": ("load pressure P_L = x5 / eta", "Pa"),
    "spool": ("valve spool position x6", "m"),
}
#: The physical range of each signal [its SI unit]: a sample y with |y| above it is refused by
#: ``RigController.step`` before it enters the filter (docs/sensors.md sec. 7), and a noise RMS or a
#: bias above it by :class:`Sensors`. Each is orders of magnitude beyond the seed's car (deflection
#: limit zmax = 0.1 m, accelerations of a few g, supply pressure 10.3 MPa, spool travel 1 mm) and
#: far below where the filter's arithmetic would overflow.
SIGNAL_RANGE: dict[str, float] = {
    "deflection": 1.0,
    "body_acc": 1000.0,
    "wheel_acc": 1000.0,
    "pressure": 1e9,
    "spool": 1.0,
}
#: Default noise RMS per signal [SI unit of the signal] (docs/model.md Table 2).
DEFAULT_NOISE: dict[str, float] = dict(defaults.SENSOR_NOISE)
#: The default sensor set: everything but the spool (which the slave reads, not the master).
DEFAULT_SIGNALS: tuple[str, ...] = ("deflection", "body_acc", "wheel_acc", "pressure")


class _StateModel(Protocol):
    """What :meth:`Sensors.matrices` reads of a linear model (``analysis.LinearModel``)."""

    @property
    def A(self) -> Any: ...

    @property
    def B(self) -> Any: ...


def _per_signal(field: str, value: Any, signals: tuple[str, ...], default: Mapping[str, float]) -> tuple[float, ...]:
    """A value per signal from None (the defaults), a mapping by name or a sequence in signal order."""
    if value is None:
        raw = [default[s] for s in signals]
    elif isinstance(value, Mapping):
        extra = sorted(set(value) - set(signals))
        if extra:
            raise ValueError(f"Sensors.{field} names signals not in the set {list(signals)}: {extra}")
        raw = [value.get(s, default[s]) for s in signals]
    elif isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise ValueError(f"Sensors.{field} must be None, a mapping by signal or a sequence, got {value!r}")
    else:
        if len(value) != len(signals):
            raise ValueError(f"Sensors.{field} has {len(value)} entries for {len(signals)} signals {list(signals)}")
        raw = list(value)
    out = tuple(check_finite(f"Sensors.{field}[{s!r}]", v) for s, v in zip(signals, raw))
    for s, v in zip(signals, out):
        if abs(v) > SIGNAL_RANGE[s]:
            unit = SIGNALS[s][1]
            raise ValueError(
                f"Sensors.{field}[{s!r}] = {v!r} {unit} is beyond the signal's range +-{SIGNAL_RANGE[s]:g} {unit} "
                "(SIGNAL_RANGE)"
            )
    return out


def _sample_value(name: str, v: Any, signal: str, lim: float) -> float:
    """One measurement as a float: a real number (never a bool or a string) within +-lim, else a ValueError."""
    try:
        x = check_finite(name, v)
    except ValueError as e:
        raise ValueError(f"{e} (signal {signal!r})") from None
    if not -lim <= x <= lim:
        unit = SIGNALS[signal][1]
        raise ValueError(
            f"{name} = {v!r} {unit} is outside the physical range of {signal!r}, |y| <= {lim:g} {unit} "
            "(sensors.SIGNAL_RANGE): a faulty sensor or a unit error"
        )
    return x


def _ordered(signals: tuple[str, ...], y: Mapping[str, Any]) -> list[float]:
    """A sample given by signal name, in the order of ``signals`` (every signal once), checked."""
    unknown = sorted(set(y) - set(signals), key=str)
    if unknown:
        raise ValueError(f"y names signals not in the controller's sensors {list(signals)}: {unknown}")
    missing = [s for s in signals if s not in y]
    if missing:
        raise ValueError(f"y lacks the signals {missing} of the controller's sensors {list(signals)}")
    return [_sample_value(f"y[{s!r}]", y[s], s, SIGNAL_RANGE[s]) for s in signals]


def check_sample(signals: tuple[str, ...], y: Any) -> list[float]:
    """One sample of the signals as floats: real numbers within each signal's range, else a ValueError.

    Parameters
    ----------
    signals : tuple of str
        The signals, in the order of ``y``.
    y : sequence, numpy.ndarray or mapping
        One value per signal [each signal's SI unit], in order or by signal name (every
        signal once); a bool, a string or bytes (as a whole or as an element) is refused,
        never converted.

    Returns
    -------
    list of float

    Raises
    ------
    ValueError
        Naming the element (``y[i]`` or ``y['name']``), its signal and the range, for a value
        that is not a real number, not finite or beyond the range (:data:`SIGNAL_RANGE`); for
        a y of the wrong length; for a mapping with an unknown or a missing signal.
    """
    t = type(y)
    if t is list or t is tuple:  # the common cases first: one type test, no ABC check
        items = list(y)
    elif getattr(y, "ndim", None) == 1 and hasattr(y, "tolist"):  # a numpy vector: its elements as Python numbers
        items = y.tolist()
    elif isinstance(y, Mapping):
        return _ordered(signals, y)
    elif isinstance(y, (str, bytes, bytearray, memoryview)) or not hasattr(y, "__len__"):
        raise ValueError(f"y must be a sequence of {len(signals)} numbers {list(signals)}, got {y!r:.80}")
    elif hasattr(y, "ndim"):
        raise ValueError(f"y must be one sample of {len(signals)} numbers {list(signals)}, got shape {y.shape}")
    else:
        items = list(y)
    lims = _limits(signals)
    if len(items) != len(lims):
        raise ValueError(f"y must have {len(signals)} values (one per sensor {list(signals)}), got {len(items)}")
    for i, (v, lim) in enumerate(zip(items, lims)):
        if type(v) is not float or not -lim <= v <= lim:  # a float in range (the common case) passes as it is
            items[i] = _sample_value(f"y[{i}]", v, signals[i], lim)
    return items


@functools.lru_cache(maxsize=64)
def _limits(signals: tuple[str, ...]) -> tuple[float, ...]:
    """The physical range of each signal of a set, in its order [each signal's SI unit]."""
    return tuple(SIGNAL_RANGE[s] for s in signals)


@dataclass(frozen=True)
class Sensors:
    """A sensor set sampled and held at the controller rate (docs/sensors.md).

    Parameters
    ----------
    signals : tuple of str
        Names of :data:`SIGNALS`, each at most once (default :data:`DEFAULT_SIGNALS`).
    noise : mapping or sequence of float, optional
        White-noise RMS of each signal [its SI unit], >= 0: a mapping by name (missing names
        take the default) or one value per signal in order; default :data:`DEFAULT_NOISE`.
    bias : mapping or sequence of float, optional
        Constant bias of each signal [its SI unit]; default 0.
    rate : float
        Controller (sampling) rate [Hz], > 0 (default 1 kHz).
    piston_velocity : bool
        In the compiled loop (docs/sensors.md sec. 8): the slave measures the piston
        velocity x3 - x4 itself (a velocity transducer on the actuator, read noise-free at
        every step, like its spool and pressure signals; default). False: it takes
        x_hat3 - x_hat4 from the master's filter (docs/model.md M34), which on the seed's
        bump makes the loop worse than the passive car. The master's filter does not use it.
    valve_flow : bool
        In the compiled loop: the master's filter predicts with the flow the valve delivered
        over the last period, the mean of x6 w0 the slave measures (docs/model.md M36;
        default), instead of the demand it held. False: the held demand, clipped to the
        deliverable range (M35), which lets the estimate leave the plant while the valve
        saturates or rests on the w0 floor (docs/sensors.md sec. 9).

    Raises
    ------
    ValueError
        For an unknown or repeated signal (the message lists the known ones), an empty set,
        a negative or non-finite noise, a non-finite bias, a noise RMS or a bias beyond the
        signal's range (:data:`SIGNAL_RANGE`, e.g. 1 m for the deflection), or a rate that is not
        finite and > 0.
    """

    signals: tuple[str, ...] = DEFAULT_SIGNALS
    noise: Any = None
    bias: Any = None
    rate: float = defaults.SENSOR_RATE
    piston_velocity: bool = True
    valve_flow: bool = True

    def __post_init__(self) -> None:
        for flag in ("piston_velocity", "valve_flow"):
            if not isinstance(getattr(self, flag), bool):
                raise ValueError(f"Sensors.{flag} must be True or False, got {getattr(self, flag)!r}")
        sig = self.signals
        if isinstance(sig, str) or not hasattr(sig, "__iter__"):
            raise ValueError(f"Sensors.signals must be a sequence of signal names, got {sig!r}")
        sig = tuple(sig)
        if not sig:
            raise ValueError("Sensors.signals is empty: give at least one of " + ", ".join(SIGNALS))
        unknown = [s for s in sig if s not in SIGNALS]
        if unknown:
            raise ValueError(f"unknown sensor(s) {unknown} in Sensors.signals: known are {', '.join(SIGNALS)}")
        repeated = sorted({s for s in sig if sig.count(s) > 1})
        if repeated:
            raise ValueError(f"Sensors.signals lists {repeated} more than once")
        object.__setattr__(self, "signals", sig)
        noise = _per_signal("noise", self.noise, sig, DEFAULT_NOISE)
        for s, v in zip(sig, noise):
            if v < 0:
                raise ValueError(f"Sensors.noise[{s!r}] must be >= 0 (an RMS), got {v!r}")
        object.__setattr__(self, "noise", noise)
        object.__setattr__(self, "bias", _per_signal("bias", self.bias, sig, dict.fromkeys(sig, 0.0)))
        object.__setattr__(self, "rate", check_positive("Sensors.rate", self.rate))

    @property
    def period(self) -> float:
        """The sampling period h = 1 / rate [s]."""
        return 1.0 / self.rate

    def noise_of(self, signal: str) -> float:
        """The noise RMS of one signal of the set [its SI unit].

        Parameters
        ----------
        signal : str
            A name in ``signals``.

        Returns
        -------
        float

        Raises
        ------
        ValueError
            If the signal is not in the set.
        """
        if signal not in self.signals:
            raise ValueError(f"signal {signal!r} is not in the set {list(self.signals)}")
        return float(self.noise[self.signals.index(signal)])

    def steps_per_sample(self, dt: float) -> int:
        """The number of integration steps of ``dt`` in one sampling period.

        Parameters
        ----------
        dt : float
            Integration step [s], > 0.

        Returns
        -------
        int
            round(1 / (rate dt)) >= 1.

        Raises
        ------
        ValueError
            If the period 1/rate is not a whole number of steps dt (relative tolerance 1e-9).
        """
        dt = check_positive("dt", dt)
        m = self.period / dt
        n = round(m)
        if n < 1 or abs(m - n) > 1e-9 * max(m, 1.0):
            raise ValueError(
                f"Sensors.rate = {self.rate!r} Hz: its period {self.period!r} s is not a whole number of "
                f"dt = {dt!r} s steps ({m!r} steps; use a rate of 1/(n dt) Hz for a whole n >= 1)"
            )
        return n

    def delay_samples(self, delay: float) -> int:
        """The input delay as a whole number of sampling periods.

        Parameters
        ----------
        delay : float
            Input delay tau [s], >= 0.

        Returns
        -------
        int
            round(tau rate).

        Raises
        ------
        ValueError
            If tau rate is not a whole number (relative tolerance 1e-9).
        """
        tau = check_finite("delay", delay)
        if tau < 0:
            raise ValueError(f"delay must be >= 0 s, got {delay!r}")
        m = tau * self.rate
        n = round(m)
        if abs(m - n) > 1e-9 * max(m, 1.0):
            raise ValueError(
                f"delay = {delay!r} s is {m!r} sampling periods at Sensors.rate = {self.rate!r} Hz: "
                "the sampled loop needs a whole number (delay * rate an integer)"
            )
        return int(n)

    def matrices(self, model: _StateModel, actuator: HydraulicActuator = HydraulicActuator()) -> tuple[Any, Any]:
        """Measurement rows y = C_y x + D_y v of the signals on the linear master model (M18-M22).

        Accelerations are rows of dx/dt = A x + B v + B1 w: C_y = A[i], D_y = B[i]. Their road
        feedthrough B1[i] w (ct/mu for the wheel) is left out: a sampled white road velocity has
        no finite variance (docs/sensors.md sec. 2).

        Parameters
        ----------
        model : analysis.LinearModel
            Anything with the (5, 5) ``A`` and (5, 1) ``B`` of docs/model.md M7.
        actuator : HydraulicActuator
            eta (the pressure row) and Ps (the spool row, linearised at P_L = 0: v = x6 sqrt(Ps)).

        Returns
        -------
        C_y : numpy.ndarray
            (p, 5), signal units per state unit.
        D_y : numpy.ndarray
            (p, 1), signal units per m*sqrt(Pa) of v.
        """
        import numpy as np

        A = np.asarray(model.A, float)
        B = np.asarray(model.B, float).reshape(-1)
        n = A.shape[0]
        C = np.zeros((len(self.signals), n))
        D = np.zeros((len(self.signals), 1))
        for i, s in enumerate(self.signals):
            if s == "deflection":
                C[i, 0] = 1.0  # (M18)
            elif s == "body_acc":
                C[i], D[i, 0] = A[2], B[2]  # (M19)
            elif s == "wheel_acc":
                C[i], D[i, 0] = A[3], B[3]  # (M20)
            elif s == "pressure":
                C[i, 4] = 1.0 / actuator.eta  # (M21)
            else:
                D[i, 0] = 1.0 / math.sqrt(actuator.ps)  # (M22): x6 = v / w0, w0 = sqrt(Ps) at P_L = 0
        return C, D

    def noise_samples(self, n: int, seed: int = 0, run_index: int = 0) -> Any:
        """Bias plus white noise of every signal at ``n`` sampling instants, seeded by (seed, run index).

        Parameters
        ----------
        n : int
            Number of samples [-], >= 0.
        seed, run_index : int
            The run's seed and index, >= 0: the compiled generator's stream
            (``_core.SensorNoise``, rust/sensors.rs), the one the rig controller uses.

        Returns
        -------
        numpy.ndarray
            (n, p) in the signals' units.
        """
        from . import _core

        n = check_int("n", n)
        gen = _core.SensorNoise(
            list(self.noise), list(self.bias), check_int("seed", seed), check_int("run_index", run_index)
        )
        return gen.samples(n)
