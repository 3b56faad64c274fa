"""Sensor faults, their detection and the strut's bypass (docs/sensors.md sec. 10; docs/model.md M38-M40).

* :class:`SensorFault` is what goes wrong with one signal of a sensor set (stuck, dropout,
  spike, drift, M38), from an onset given or drawn per run from the run's seed;
* :class:`FaultMonitor` is the controller's detector (M39): a missing-sample count, a
  frozen-value test, a one-sample outlier test on the filter's innovation and a fast-mean
  test; the first failure opens the strut's bypass (M40: both chambers joined, P_L = 0, the
  passive car);
* :class:`FaultEvent` is what a run or a rig reports when the monitor trips;
* :class:`FaultGuard` runs a :class:`~suspension.rig.RigController` with the monitor on a
  test rig: its output is zero and :attr:`FaultGuard.bypass` is set from the first fault on.

``simulate(..., sensors=..., faults=..., monitor=...)`` runs both in the compiled loop
(rust/faults.rs, rust/monitor.rs).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

from .rig import RigController
from .sensors import SIGNALS, Sensors, check_sample
from .validation import check_finite, check_int, check_nonnegative, check_positive

__all__ = [
    "FAULT_KINDS",
    "DEFAULT_SPIKE",
    "DEFAULT_DRIFT",
    "SensorFault",
    "FaultMonitor",
    "FaultEvent",
    "FaultGuard",
    "core_faults",
]

#: What can go wrong with a sensor (docs/model.md M38), in the order of the core's codes.
FAULT_KINDS: tuple[str, ...] = ("stuck", "dropout", "spike", "drift")
#: Default spike [signal unit]: a tenth of each signal's travel or range in a car.
DEFAULT_SPIKE: dict[str, float] = {
    "deflection": 0.01,
    "body_acc": 20.0,
    "wheel_acc": 100.0,
    "pressure": 5e6,
    "spool": 1e-3,
}
#: Default drift rate [signal unit/s]: the spike's size in 1 s.
DEFAULT_DRIFT: dict[str, float] = {
    "deflection": 0.01,
    "body_acc": 20.0,
    "wheel_acc": 100.0,
    "pressure": 5e6,
    "spool": 1e-3,
}


@dataclass(frozen=True)
class SensorFault:
    """One fault of one signal (docs/model.md M38).

    Parameters
    ----------
    signal : str
        One of :data:`~suspension.sensors.SIGNALS`; it must be in the run's sensor set.
    kind : str
        One of :data:`FAULT_KINDS`: "stuck" (repeats its last sample before the onset),
        "dropout" (no sample arrives; the receiver keeps the last one), "spike" (one sample off
        by ``size``) or "drift" (an offset growing at ``size`` per second).
    at : float or (float, float)
        The onset [s], >= 0; a pair (lo, hi) draws it uniformly per run from the run's seed
        (the road's ``seed`` and ``run_index``; rust/faults.rs).
    size : float, optional
        The spike [signal unit] or the drift rate [signal unit/s]; default :data:`DEFAULT_SPIKE`
        or :data:`DEFAULT_DRIFT` of the signal. Not used by "stuck" and "dropout".

    Raises
    ------
    ValueError
        For an unknown signal or kind, an onset that is negative, not finite or a pair with
        lo > hi, or a size that is not finite.
    """

    signal: str
    kind: str
    at: Any = 0.0
    size: float | None = None

    def __post_init__(self) -> None:
        if self.signal not in SIGNALS:
            raise ValueError(f"SensorFault.signal {self.signal!r} is unknown: known are {', '.join(SIGNALS)}")
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"SensorFault.kind {self.kind!r} is unknown: known are {', '.join(FAULT_KINDS)}")
        at = self.at
        pair = (at, at) if not isinstance(at, Sequence) or isinstance(at, str) else tuple(at)
        if len(pair) != 2:
            raise ValueError(f"SensorFault.at must be a time or a (lo, hi) pair [s], got {at!r}")
        lo, hi = (check_nonnegative("SensorFault.at", v) for v in pair)
        if lo > hi:
            raise ValueError(f"SensorFault.at = {at!r}: lo must be <= hi")
        object.__setattr__(self, "at", lo if lo == hi else (lo, hi))
        default = DEFAULT_SPIKE if self.kind == "spike" else DEFAULT_DRIFT
        size = default[self.signal] if self.size is None else check_finite("SensorFault.size", self.size)
        object.__setattr__(self, "size", float(size))

    @property
    def window(self) -> tuple[float, float]:
        """The onset's range (lo, hi) [s]."""
        return (self.at, self.at) if isinstance(self.at, float) else self.at


@dataclass(frozen=True)
class FaultMonitor:
    """The controller's sensor-fault detector (docs/model.md M39; docs/sensors.md sec. 10).

    Parameters
    ----------
    spike : float
        A one-sample outlier: the innovation's second difference beyond this many of its
        running RMS (> 0).
    drift : float
        A fast offset: the innovation's mean over ``mean_time`` beyond this many of its running
        RMS (> 0). A constant bias, or a drift slower than ``scale_time``, is tolerated.
    mean_time : float
        Time constant of the drift test's mean [s], > 0.
    scale_time : float
        Time constant of the running RMS [s], > 0.
    frozen : int
        Repeats of a value bit for bit that make a sensor stuck, >= 1.
    missing : int
        Consecutive missing samples that make a dropout, >= 1.
    arm_time : float
        Time from the start from which the spike and drift tests act [s], >= 0 (their scales
        must first see the road).
    travel : float
        The deflection's change over ``travel_window`` against the piston's travel (the
        integral of the velocity the slave measures, ``Sensors.piston_velocity``) beyond this
        many of the two samples' noise, sqrt(2) sigma (> 0). Only with a deflection sensor and
        the slave's velocity; it finds a deflection drift the filter takes into its estimate.
    travel_window : float
        The travel test's window [s], > 0 and at most 60 (its ring holds one entry per sample).

    Raises
    ------
    ValueError
        For a value out of its range, naming it.
    """

    spike: float = 20.0
    drift: float = 4.0
    mean_time: float = 0.02
    scale_time: float = 30.0
    frozen: int = 3
    missing: int = 3
    arm_time: float = 0.2
    travel: float = 6.0
    travel_window: float = 0.5

    def __post_init__(self) -> None:
        for name in ("spike", "drift", "mean_time", "scale_time", "travel", "travel_window"):
            object.__setattr__(self, name, check_positive(f"FaultMonitor.{name}", getattr(self, name)))
        object.__setattr__(self, "arm_time", check_nonnegative("FaultMonitor.arm_time", self.arm_time))
        if self.travel_window > 60.0:
            raise ValueError(f"FaultMonitor.travel_window = {self.travel_window!r} s must be at most 60 s")
        for name in ("frozen", "missing"):
            n = check_int(f"FaultMonitor.{name}", getattr(self, name))
            if n < 1:
                raise ValueError(f"FaultMonitor.{name} must be >= 1, got {n}")
            object.__setattr__(self, name, n)

    def core_monitor(self, sensors: Sensors, travel: bool = True) -> SimpleNamespace:
        """What the compiled monitor reads (rust/monitor.rs): the settings and the noise floors.

        Parameters
        ----------
        sensors : Sensors
            The sensor set; its noise RMS are the scales' floors [each signal's unit].
        travel : bool
            Turn the travel test on (with a deflection sensor and ``sensors.piston_velocity``):
            the caller then gives the piston's travel at every sample.

        Returns
        -------
        types.SimpleNamespace
            The settings, ``floor`` and ``travel_channel`` (the deflection's index or None).

        Raises
        ------
        ValueError
            If a signal of ``sensors`` has no noise: the frozen-value test needs it.
        """
        quiet = [s for s, n in zip(sensors.signals, sensors.noise) if not n > 0]
        if quiet:
            raise ValueError(
                f"FaultMonitor needs a noise RMS > 0 on every signal (the frozen-value test and the scales' floor "
                f"come from it); {quiet} have none in Sensors.noise"
            )
        return SimpleNamespace(
            floor=list(sensors.noise),
            spike=self.spike,
            drift=self.drift,
            mean_time=self.mean_time,
            scale_time=self.scale_time,
            frozen=self.frozen,
            missing=self.missing,
            arm_time=self.arm_time,
            travel_channel=(
                sensors.signals.index("deflection")
                if travel and sensors.piston_velocity and "deflection" in sensors.signals
                else None
            ),
            travel=self.travel,
            travel_window=self.travel_window,
        )


@dataclass(frozen=True)
class FaultEvent:
    """A fault the monitor found.

    Attributes
    ----------
    time : float
        The sample at which the test failed [s]; the bypass opened within the next step.
    signal : str
        The signal whose test failed.
    test : str
        "missing", "frozen", "spike" or "drift" (docs/model.md M39).
    """

    time: float
    signal: str
    test: str


def core_faults(faults: Sequence[SensorFault], sensors: Sensors) -> list[tuple[int, int, float, float, float]]:
    """The faults as the compiled loop reads them: (channel, kind code, lo, hi, size) each.

    Parameters
    ----------
    faults : sequence of SensorFault
        The faults of a run.
    sensors : Sensors
        The run's sensor set (the channel is the signal's index in it).

    Returns
    -------
    list of tuple

    Raises
    ------
    ValueError
        If an entry is not a SensorFault or its signal is not in ``sensors``.
    """
    if isinstance(faults, SensorFault) or not isinstance(faults, Sequence):
        raise ValueError(f"faults must be a sequence of SensorFault, got {faults!r:.80}")
    out = []
    for i, f in enumerate(faults):
        if not isinstance(f, SensorFault):
            raise ValueError(f"faults[{i}] must be a SensorFault, got {f!r:.80}")
        if f.signal not in sensors.signals:
            raise ValueError(f"faults[{i}].signal {f.signal!r} is not in the sensor set {list(sensors.signals)}")
        lo, hi = f.window
        out.append((sensors.signals.index(f.signal), FAULT_KINDS.index(f.kind), lo, hi, float(f.size or 0.0)))
    return out


@dataclass
class FaultGuard:
    """A rig controller with the fault monitor: zero output and ``bypass`` set from the first fault.

    Parameters
    ----------
    rig : RigController
        The observer-based master.
    monitor : FaultMonitor
        The detector's settings (default :class:`FaultMonitor`).
    travel : bool
        The rig gives the piston's travel since the last sample to :meth:`step` (its velocity
        transducer integrated), which turns the monitor's travel test on (default False).

    Raises
    ------
    ValueError
        If ``rig`` is not a RigController, or a signal of its sensors has no noise.
    """

    rig: RigController
    monitor: FaultMonitor = FaultMonitor()
    travel: bool = False
    _mon: Any = field(init=False, repr=False)
    _last: list[float] = field(init=False, repr=False)
    fault: FaultEvent | None = field(init=False, default=None)

    def __post_init__(self) -> None:
        from . import _core

        if not isinstance(self.rig, RigController):
            raise ValueError(f"FaultGuard.rig must be a RigController, got {self.rig!r:.80}")
        sensors = self.rig.sensors
        if not isinstance(self.monitor, FaultMonitor):
            raise ValueError(f"FaultGuard.monitor must be a FaultMonitor, got {self.monitor!r:.80}")
        self._mon = _core.FaultMonitor(self.monitor.core_monitor(sensors, self.travel), sensors.period)
        self._last = [math.nan] * len(sensors.signals)

    @property
    def bypass(self) -> bool:
        """True once a fault was found: the strut's bypass must be open (docs/model.md M40)."""
        return self.fault is not None

    def step(
        self, y: Any, flow_range: tuple[float, float] | None = None, delivered: float | None = None, travel: float = 0.0
    ) -> float:
        """One sample, as :meth:`RigController.step`; a NaN in ``y`` is a missing sample.

        A missing signal takes its last value (a receiver's hold) and counts towards the
        dropout test.

        Parameters
        ----------
        y : array_like or mapping
            The measurements [each signal's SI unit], as :meth:`RigController.step`; NaN for a
            sample that did not arrive.
        flow_range : (float, float), optional
            The valve's deliverable flow range [m*sqrt(Pa)]; one that excludes 0 (no authority one
            way) pauses the innovation tests (docs/model.md M39).
        delivered : float, optional
            The flow the valve delivered over the last period [m*sqrt(Pa)] (M36).
        travel : float
            The piston's travel since the last sample [m] (with ``FaultGuard.travel``).

        Returns
        -------
        float
            u_k [m*sqrt(Pa)]; 0 from the sample that found a fault on.

        Raises
        ------
        ValueError
            As :meth:`RigController.step`, for a missing sample before any arrived, or for a
            non-NaN value that is not a real number within the signal's range.
        """
        signals = self.rig.sensors.signals
        if isinstance(y, Mapping):
            if set(y) != set(signals):
                check_sample(signals, y)  # names the unknown or missing signal
            raw = [y[s] for s in signals]
        elif isinstance(y, (str, bytes)) or not hasattr(y, "__len__"):
            raise ValueError(f"y must be a sequence of {len(signals)} numbers {list(signals)}, got {y!r:.80}")
        else:
            raw = y.tolist() if hasattr(y, "tolist") else list(y)
        missing = [type(v) is float and math.isnan(v) for v in raw]
        first = [signals[i] for i, m in enumerate(missing[: len(signals)]) if m and math.isnan(self._last[i])]
        if first:
            raise ValueError(f"y: {first} missing (NaN) before any sample of them arrived; nothing to hold")
        vals = check_sample(signals, [self._last[i] if m else v for i, (v, m) in enumerate(zip(raw, missing))])
        u = self.rig.step(vals, flow_range, delivered)
        self._last = vals
        if self.fault is not None:
            return 0.0
        t = (self.rig.samples - 1) * self.rig.sensors.period
        # M39: a valve without authority one way (0 outside its flow range) pauses the innovation tests.
        saturated = flow_range is not None and (flow_range[0] >= 0.0 or flow_range[1] <= 0.0)
        hit = self._mon.check(t, vals, self.rig.innovation.tolist(), missing, saturated, check_finite("travel", travel))
        if hit is not None:
            self.fault = FaultEvent(hit[0], signals[hit[1]], hit[2])
            return 0.0
        return float(u)
