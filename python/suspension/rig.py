"""The controller of a test rig: the sampled observer-based master, compiled (docs/sensors.md sec. 7).

:class:`RigController` runs, one call per controller sample, the steady-state Kalman filter of
``analysis.kalman_estimator`` and the master u = K x_hat with its input delay, in the compiled
core (rust/estimator.rs), exactly as the sampled loop of ``analysis.sampled`` (M25, M28):

    v_{k-1} = u_{k-d-1},  x_hat_k = x_pred_k + L (y_k - C x_pred_k - D v_{k-1}),
    u_k = K x_hat_k  (returned; acts over [t_{k+d}, t_{k+d+1})),
    v_k = u_{k-d},   x_pred_{k+1} = Ad x_hat_k + Bd v_k.

Given the flow the valve delivered over the last period (``step(y, delivered=v_bar)``, M36),
the prediction is first corrected to it: x_pred_k += Bd (v_bar - v_{k-1}), and v_bar replaces
v_{k-1} in the innovation. :meth:`RigController.from_design` chooses the filter over the mass
box (``analysis.box_filter``, docs/sensors.md sec. 9).

Its JSON form (:meth:`RigController.to_json`, :func:`load_rig`) holds the gain, the sensors,
the filter's matrices, the delay, the rate and the package version, with a SHA-256 of that
content: a file changed by hand or of a newer format version is refused.
"""

from __future__ import annotations

import functools
import json
import os
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

from . import _core, defaults
from .files import write_text
from .params import HydraulicActuator, QuarterCar
from .sensors import SIGNALS, Sensors, check_sample
from .serialize import checksum, open_envelope, parse_json, read_capped
from .validation import real_array

__all__ = ["RigController", "load_rig", "sensor_noise", "FORMAT", "FORMAT_VERSION"]

#: The ``format`` entry of a rig controller file.
FORMAT = "suspension-rig"
#: The newest format version this package reads and the one it writes.
FORMAT_VERSION = 1

_MATRICES = ("Ad", "Bd", "C", "D", "L")


def _array(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    """A read-only float copy of ``value`` of the given shape (a vector may come as a column)."""
    try:
        a = np.array(real_array(f"RigController.{name}", value, ndim=2), dtype=float)  # no bool, str, complex
    except ValueError:
        raise ValueError(f"RigController.{name} must be an array of real numbers, got {value!r:.120}") from None
    if a.shape != shape and a.size == int(np.prod(shape)) and len(shape) == 1:
        a = a.reshape(shape)
    if a.shape != shape:
        raise ValueError(f"RigController.{name} must have shape {shape}, got {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        idx = np.unravel_index(int(bad[0]), shape)
        raise ValueError(f"RigController.{name}[{', '.join(map(str, idx))}] must be finite, got {a[idx]!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class RigController:
    """The observer-based master of a test rig, one compiled step per controller sample.

    Build it with :meth:`from_design` (designs the filter) or from the matrices directly.
    The fields are the controller's definition (read-only arrays, SI units); the state of
    the filter and of the delay ring lives in the compiled object and changes with
    :meth:`step` and :meth:`reset`.

    Parameters
    ----------
    K : array_like
        (5,) master gain [m*sqrt(Pa) per state unit].
    sensors : Sensors
        The measured signals (the order of y) and the controller rate.
    delay : float
        Input delay tau [s], a whole number d of sampling periods (``Sensors.delay_samples``).
    Ad, Bd : array_like
        (5, 5) and (5,) the nominal model sampled with v held (M23).
    C, D : array_like
        (p, 5) and (p,) the measurement rows of the sensors (M18-M22).
    L : array_like
        (5, p) filter gain (M26).
    x_pred0 : array_like, optional
        (5,) the a-priori estimate at the first sample and after every reset (default 0).

    Raises
    ------
    ValueError
        Naming the field whose shape or value is wrong, or a delay that is not a whole
        number of periods.
    """

    K: Any
    sensors: Sensors
    delay: float
    Ad: Any
    Bd: Any
    C: Any
    D: Any
    L: Any
    x_pred0: Any = None
    _ctrl: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not isinstance(self.sensors, Sensors):
            raise ValueError(f"RigController.sensors must be a Sensors, got {self.sensors!r}")
        p = len(self.sensors.signals)
        shapes = {"K": (5,), "Ad": (5, 5), "Bd": (5,), "C": (p, 5), "D": (p,), "L": (5, p)}
        for name, shape in shapes.items():
            object.__setattr__(self, name, _array(name, getattr(self, name), shape))
        x0 = np.zeros(5) if self.x_pred0 is None else self.x_pred0
        object.__setattr__(self, "x_pred0", _array("x_pred0", x0, (5,)))
        d = self.sensors.delay_samples(self.delay)
        object.__setattr__(self, "delay", float(self.delay))
        ctrl = _core.RigController(
            ad=self.Ad, bd=self.Bd, c=self.C, d=self.D, l=self.L, k=self.K, delay_samples=d, x_pred0=self.x_pred0
        )
        object.__setattr__(self, "_ctrl", ctrl)

    @classmethod
    def from_design(
        cls,
        design_or_K: Any,
        sensors: Sensors | tuple[str, ...] = Sensors(),
        delay: float | None = None,
        *,
        car: QuarterCar = QuarterCar(),
        actuator: HydraulicActuator = HydraulicActuator(),
        road: Any = None,
        q_scale: float = 1.0,
        r_scale: float = 1.0,
        input_noise: float = 0.0,
        decay: float | None = None,
        points: Any = None,
    ) -> RigController:
        """The controller of a gain on a sensor set, with the filter of ``analysis.kalman_estimator``.

        Parameters
        ----------
        design_or_K : MasterDesign or array_like
            A design (its ``K`` and ``delay`` are read) or a (5,) gain [m*sqrt(Pa) per state unit].
        sensors : Sensors or tuple of str
            The sensor set (names: ``Sensors(names)`` with the default noise and rate).
        delay : float, optional
            Input delay [s]; default the design's, else ``defaults.DELAY`` (5 ms).
        car, actuator : QuarterCar, HydraulicActuator
            The nominal plant of the filter.
        road : analysis.RoadSpectrum or roads.Iso8608, optional
            The road whose level is the filter's process noise (default ISO C at 20 m/s); an
            ``Iso8608`` road is taken as its spectrum (class, speed, cut-off).
        q_scale, r_scale, input_noise : float
            The filter's weights (``analysis.kalman_estimator``).
        decay : float, optional
            The filter's guaranteed decay rate alpha [1/s] (``analysis.kalman_estimator``, M37),
            >= 0. Default: the alpha that makes the loop decay fastest at ``car`` and the four
            vertices of the seed's mass box about it (``analysis.box_filter``, docs/sensors.md
            sec. 9); the loop of that filter can still fail ``analysis.loop_decay`` (a sensor
            set that cannot hold the box), which ``simulate`` and ``monte_carlo`` then refuse.
        points : sequence of (float, float), optional
            With the default ``decay``: the plant masses (ms, mu) [kg] the filter must hold
            instead of the box about ``car`` (a filter modelled at a vertex for a car that can
            be anywhere in the seed's box: ``[(ms, mu), *Uncertainty().vertices(QuarterCar())]``).

        Returns
        -------
        RigController

        Raises
        ------
        ValueError
            For an unknown sensor, a gain that is not 5 finite numbers, a delay that is not a
            whole number of periods, a road that is neither a RoadSpectrum nor an Iso8608, or a
            filter that cannot be designed (zero noise, undetectable state).
        """
        from .analysis import RoadSpectrum, kalman_estimator

        if not isinstance(sensors, Sensors):
            sensors = Sensors(tuple(sensors))
        K = getattr(design_or_K, "K", design_or_K)
        if delay is None:
            delay = float(getattr(design_or_K, "delay", defaults.DELAY))
        if road is None:
            spectrum = RoadSpectrum()
        elif not isinstance(road, RoadSpectrum):
            spectrum = _spectrum_of(road)
        else:
            spectrum = road
        if decay is None:
            args = (
                tuple(_array("K", K, (5,)).tolist()),
                sensors,
                delay,
                car,
                actuator,
                spectrum,
                q_scale,
                r_scale,
                input_noise,
                None if points is None else tuple((float(a), float(b)) for a, b in points),
            )
            try:
                hash(args)
            except TypeError:  # an unhashable argument (a user's road object): no cache
                est = _box_filter.__wrapped__(*args)
            else:
                est = _box_filter(*args)
        else:
            est = kalman_estimator(
                sensors, car, actuator, spectrum, q_scale=q_scale, r_scale=r_scale, input_noise=input_noise, decay=decay
            )
        return cls(K=K, sensors=sensors, delay=delay, Ad=est.Ad, Bd=est.Bd, C=est.C, D=est.D, L=est.L)

    @property
    def delay_samples(self) -> int:
        """The delay d = tau * rate in controller samples."""
        return int(self._ctrl.delay_samples)

    @property
    def x_hat(self) -> np.ndarray:
        """(5,) the filtered estimate x_hat_k of the last sample (zero before the first) [SI]."""
        return self._ctrl.x_hat

    @property
    def x_pred(self) -> np.ndarray:
        """(5,) the a-priori estimate of the next sample, Ad x_hat_k + Bd v_k [SI]."""
        return self._ctrl.x_pred

    @property
    def innovation(self) -> np.ndarray:
        """The last sample's innovation y_k - C x_pred_k - D v (docs/model.md M25) [signal units]."""
        return self._ctrl.innovation

    @property
    def held(self) -> float:
        """v_k = u_{k-d}: the demand the filter takes the plant to hold now [m*sqrt(Pa)]."""
        return float(self._ctrl.held)

    @property
    def samples(self) -> int:
        """Samples stepped since the start or the last reset."""
        return int(self._ctrl.samples)

    def step(self, y: Any, flow_range: tuple[float, float] | None = None, delivered: float | None = None) -> float:
        """One controller sample: the measurements in, the master's demand u_k = K x_hat_k out.

        Parameters
        ----------
        y : array_like or mapping
            The p measurements at t_k [each signal's SI unit], in the order of
            ``sensors.signals``, or a mapping by signal name (every signal once).
        flow_range : (float, float), optional
            (lo, hi) the flow the valve can deliver now [m*sqrt(Pa)] (docs/model.md M14a):
            the held demand the filter predicts with is clipped to it (M35), so that a
            saturated valve does not wind the estimate up. The compiled loop passes it
            with the authority-aware slave (``SimResult.flow_range``). None: no clip.
        delivered : float, optional
            The mean flow x6 w0 the valve delivered over the last period [m*sqrt(Pa)]
            (docs/model.md M36): the filter predicts with it instead of the held demand,
            so that its input is the plant's also while the valve saturates or rests on
            the w0 floor. A rig reads it from the spool position it already measures
            (``SimResult.delivered`` replays a run with ``Sensors.valve_flow``). None:
            the held demand (clipped to ``flow_range``).

        Returns
        -------
        float
            u_k [m*sqrt(Pa)]: it acts on the plant tau later, over [t_{k+d}, t_{k+d+1})
            (M28); the value for the current period is :attr:`held`.

        Raises
        ------
        ValueError
            If y has the wrong length, a value that is not a real number (a bool, a string,
            bytes), not finite or outside the signal's physical range
            (``sensors.SIGNAL_RANGE``, docs/sensors.md sec. 7), or (a mapping) names an
            unknown or missing signal, flow_range is not finite with lo <= hi, or delivered
            is not finite; the state is then unchanged. An overflow inside the filter (only
            reachable with extreme matrices) leaves the state non-finite: :meth:`reset`
            recovers the controller.
        """
        return self._ctrl.step(check_sample(self.sensors.signals, y), flow_range, delivered)

    def core_sensing(self, dt: float, seed: int = 0) -> SimpleNamespace:
        """What the compiled closed loop reads of this controller (rust/sensing.rs).

        Parameters
        ----------
        dt : float
            The run's integration step [s]; the controller period must be a whole number of it.
        seed : int
            Seed of the sensor noise; run i of a batch draws from (seed, i).

        Returns
        -------
        types.SimpleNamespace
            signals (codes in the order of :data:`~suspension.sensors.SIGNALS`), the filter's
            matrices row-major, x_pred0, delay_samples, steps_per_sample, rms, bias, seed.

        Raises
        ------
        ValueError
            If the controller period is not a whole number of dt.
        """
        s, codes = self.sensors, list(SIGNALS)
        return SimpleNamespace(
            signals=[codes.index(n) for n in s.signals],
            **{m.lower(): getattr(self, m).ravel().tolist() for m in _MATRICES},
            x_pred0=self.x_pred0.tolist(),
            delay_samples=self.delay_samples,
            steps_per_sample=s.steps_per_sample(dt),
            rms=list(s.noise),
            bias=list(s.bias),
            seed=int(seed),
            piston_velocity=s.piston_velocity,
            valve_flow=s.valve_flow,
        )

    def reset(self) -> None:
        """Back to the initial state: x_pred = x_pred0, the ring of past demands zero."""
        self._ctrl.reset()

    def to_dict(self) -> dict[str, Any]:
        """The content of the JSON form (plain data).

        Returns
        -------
        dict
            K, sensors (signals, noise, bias, rate), delay [s], delay_samples, rate [Hz],
            x_pred0 and the filter's Ad, Bd, C, D, L.
        """
        s = self.sensors
        sensors = {"signals": list(s.signals), "noise": list(s.noise), "bias": list(s.bias), "rate": s.rate}
        sensors["piston_velocity"] = s.piston_velocity
        sensors["valve_flow"] = s.valve_flow
        out: dict[str, Any] = {"K": self.K.tolist(), "sensors": sensors, "delay": self.delay}
        out.update(delay_samples=self.delay_samples, rate=s.rate, x_pred0=self.x_pred0.tolist())
        out["estimator"] = {m: getattr(self, m).tolist() for m in _MATRICES}
        return out

    def to_json(self) -> str:
        """The controller as JSON: format, version, package version, checksum and content.

        Returns
        -------
        str

        Raises
        ------
        ValueError
            If the sampled loop at the nominal masses is not stable (``analysis.sampled.check_nominal_loop``):
            :func:`load_rig` would refuse the file.
        """
        from ._version import __version__

        _check_loop(self, "RigController.to_json", _WRITE_HINT)
        content = self.to_dict()
        env = {"format": FORMAT, "format_version": FORMAT_VERSION, "package_version": __version__}
        env.update(sha256=checksum(content), rig=content)
        return json.dumps(env, indent=1, allow_nan=False)

    @classmethod
    def from_json(cls, text: str, *, source: str = "rig controller JSON") -> RigController:
        """A controller from :meth:`to_json`'s text (at its initial state).

        Parameters
        ----------
        text : str
            The JSON.
        source : str
            What to call it in an error (e.g. the file).

        Returns
        -------
        RigController

        Raises
        ------
        ValueError
            If it is not a rig controller, of a newer format version, changed after it was
            written, or holds a field of a wrong type, shape or value.
        """
        env = parse_json(text, source)
        hint = ": write it again from the controller, or restore the original"
        c = open_envelope(env, FORMAT, FORMAT_VERSION, "rig", source=source, kind="rig controller", hint=hint)
        try:
            s = c["sensors"]
            # a file of a version without valve_flow ran its filter on the held demand (M35)
            flags = {"piston_velocity": s.get("piston_velocity", True), "valve_flow": s.get("valve_flow", False)}
            sensors = Sensors(tuple(s["signals"]), s["noise"], s["bias"], s["rate"], **flags)
            ctrl = cls(K=c["K"], sensors=sensors, delay=c["delay"], x_pred0=c["x_pred0"], **c["estimator"])
            agree = ctrl.delay_samples == c["delay_samples"] and ctrl.sensors.rate == c["rate"]
        except (KeyError, TypeError) as e:
            raise ValueError(f"{source} lacks a field or holds a wrong type ({e})") from None
        except ValueError as e:  # a field of a wrong type, shape or value
            raise ValueError(f"{source}: {e}") from None
        if not agree:
            raise ValueError(f"{source}: its delay_samples or rate disagree with its delay and sensors")
        _check_loop(ctrl, source)
        return ctrl

    def save(self, path: Any) -> None:
        """Write :meth:`to_json` to a file (atomically).

        Parameters
        ----------
        path : str or os.PathLike
            The file.
        """
        write_text(path, self.to_json() + "\n", "rig controller file")


def load_rig(path: Any) -> RigController:
    """Read a rig controller file written by :meth:`RigController.save`.

    Parameters
    ----------
    path : str or os.PathLike
        The file.

    Returns
    -------
    RigController
        At its initial state.

    Raises
    ------
    ValueError
        If the file is missing or unreadable, or as :meth:`RigController.from_json`.
    """
    p = os.fspath(path)
    source = f"rig controller file {p!r}"
    try:
        text = read_capped(p, "rig controller file").decode("utf-8")
    except UnicodeDecodeError as e:
        raise ValueError(f"{source} is not readable ({e})") from None
    return RigController.from_json(text, source=source)


_LOAD_HINT = "its gain, filter or model were changed; write it again from the controller"
_WRITE_HINT = "its gain does not stabilise the filter's nominal plant at this delay and rate; it is not written"


def _check_loop(ctrl: RigController, source: str, hint: str = _LOAD_HINT) -> None:
    from .analysis.sampled import check_nominal_loop

    check_nominal_loop(ctrl.K, ctrl, ctrl.delay_samples, source, hint)


def _spectrum_of(road: Any) -> Any:
    """The ``analysis.RoadSpectrum`` of an ``roads.Iso8608`` road, else a ValueError naming the types wanted."""
    from .analysis import RoadSpectrum
    from .roads import Iso8608

    if not isinstance(road, Iso8608):
        raise ValueError(
            f"road must be an analysis.RoadSpectrum or a roads.Iso8608 (the filter's process noise), "
            f"got {type(road).__name__} {road!r:.80}"
        )
    return RoadSpectrum(road.road_class, road.speed, road.cutoff)


def sensor_noise(sensors: Sensors, seed: int = 0, run_index: int = 0) -> _core.SensorNoise:
    """The compiled generator of a sensor set's bias and white noise, one vector per sample.

    Run ``run_index`` of a batch seeded ``seed`` draws from its own stream (rust/sensors.rs:
    the ISO roads' per-run seed, jumped 2^192 draws ahead), so it is the same on any thread.
    ``Sensors.noise_samples`` draws from the same stream.

    Parameters
    ----------
    sensors : Sensors
        The signals' noise RMS and bias [each signal's SI unit].
    seed, run_index : int
        The batch seed and the run's index, >= 0.

    Returns
    -------
    suspension._core.SensorNoise
        ``next()`` gives one (p,) sample, ``samples(n)`` an (n, p) array, ``reset()`` restarts.
    """
    return _core.SensorNoise(list(sensors.noise), list(sensors.bias), seed, run_index)


@functools.lru_cache(maxsize=64)
def _box_filter(K: tuple[float, ...], sensors: Sensors, delay: float, car: QuarterCar, actuator: HydraulicActuator,
                road: Any, q_scale: float, r_scale: float, input_noise: float, points: Any) -> Any:  # fmt: skip
    # Some twenty Riccati solutions (0.1-0.2 s): a study that builds the same loop again gets it at once.
    from .analysis import box_filter

    est, _ = box_filter(
        K, sensors, delay, car, actuator, road, q_scale=q_scale, r_scale=r_scale, input_noise=input_noise, points=points
    )
    return est
