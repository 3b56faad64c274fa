"""``simulate()``: one closed-loop run in the compiled core, and its result.

The physics is in the core (rust/sim.rs) and docs/model.md; this module
validates the inputs, hands the parameter objects to the core (which drops
the GIL) and wraps the arrays in a frozen result object.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import _core, defaults
from .controllers import Controller, Passive
from .faults import FaultEvent, FaultMonitor, SensorFault, core_faults
from .metrics import Metrics
from .observer import loop_controller
from .params import HydraulicActuator, QuarterCar
from .preview import Preview, core_preview
from .progress import show_bar
from .rig import RigController
from .roads import Bump, Road
from .stepping import check_decimate, check_delay, check_step, steps_of
from .validation import check_positive, real_array

__all__ = ["simulate", "SimResult", "Metrics"]


@dataclass(frozen=True, eq=False)
class SimResult:
    """Trajectory (every ``decimate``-th sample) and metrics of one run.

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s].
    states : numpy.ndarray
        (M, 6) = [x1 deflection m, x2 tire deflection m, x3 body velocity m/s,
        x4 wheel velocity m/s, x5 = eta P_L (eta * Pa), x6 valve m].
    u : numpy.ndarray
        Valve input [m].
    u_desired : numpy.ndarray
        Delayed master output K x(t - tau) [m*sqrt(Pa)].
    force : numpy.ndarray
        S x5 / eta [N].
    tau_hat : numpy.ndarray
        Valve time-constant estimate [s].
    body_acc : numpy.ndarray
        Body acceleration [m/s^2].
    error : numpy.ndarray
        x6 w0 - u_desired [m*sqrt(Pa)].
    road_height : numpy.ndarray
        x_r [m].
    deflection_ratio, tire_load_ratio : numpy.ndarray
        x1 / zmax and kt x2 / ((ms + mu) g) [-].
    metrics : Metrics
        Figures of the whole run (every step, not only the kept samples).
    car : QuarterCar
        The car of the run.
    actuator : HydraulicActuator
        The actuator of the run.
    controller : Passive, ValveCommand or MasterSlave
        The controller of the run.
    road : Road
        The road of the run.
    dt : float
        Integration step [s] (the sample spacing is ``decimate`` * dt).
    delay : float
        The master's input delay tau [s].
    zmax : float
        Deflection bound [m] of ``deflection_ratio``.
    sensors : RigController or None
        The sampled observer-based master of a run with sensors (None: full state).
    y : numpy.ndarray or None
        With sensors: (N, p) the measurements y_k of every controller sample, bias and
        noise included, in the order of ``sensors.sensors.signals`` [SI units].
    u_master : numpy.ndarray or None
        With sensors: (N,) the master's output u_k = K x_hat_k of every sample
        [m*sqrt(Pa)]; ``u_desired`` is then the slave's reference (docs/model.md M33).
    flow_range : numpy.ndarray or None
        With sensors and the authority-aware slave: (N, 2) the valve's flow range
        (lo, hi) at every sample [m*sqrt(Pa)] (M14a), which the filter clips its held
        demand to (M35): ``sensors.step(y[k], flow_range[k])`` replays the run.
    delivered : numpy.ndarray or None
        With sensors and ``Sensors.valve_flow``: (N,) the mean flow x6 w0 the valve
        delivered over the period before each sample [m*sqrt(Pa)], which the filter
        predicts with (docs/model.md M36): ``sensors.step(y[k], flow_range[k],
        delivered[k])`` replays the run.
    fault : FaultEvent or None
        With a fault monitor: the fault it found (time, signal, test); the strut's bypass
        opened at the end of that step (docs/model.md M40). None: none found.
    fault_onsets : numpy.ndarray or None
        With sensors: the onset of each of the run's faults [s], in their order.
    """

    t: np.ndarray
    states: np.ndarray
    u: np.ndarray
    u_desired: np.ndarray
    force: np.ndarray
    tau_hat: np.ndarray
    body_acc: np.ndarray
    error: np.ndarray
    road_height: np.ndarray
    deflection_ratio: np.ndarray
    tire_load_ratio: np.ndarray
    metrics: Metrics
    car: QuarterCar
    actuator: HydraulicActuator
    controller: Any
    road: Road
    dt: float
    delay: float
    zmax: float
    sensors: RigController | None = None
    y: np.ndarray | None = None
    u_master: np.ndarray | None = None
    flow_range: np.ndarray | None = None
    delivered: np.ndarray | None = None
    fault: FaultEvent | None = None
    fault_onsets: np.ndarray | None = None

    @property
    def t_samples(self) -> np.ndarray | None:
        """With sensors: the controller sample times k h [s] of ``y`` and ``u_master``."""
        if self.sensors is None or self.u_master is None:
            return None
        return np.arange(self.u_master.size) * self.sensors.sensors.period

    @property
    def diverged(self) -> bool:
        """True if the state stopped being finite (or bounded); see ``diverged_at``."""
        return self.metrics.diverged

    @property
    def diverged_at(self) -> float:
        """Time of divergence [s]; NaN if the run stayed bounded."""
        return self.metrics.diverged_at

    @property
    def w0_floor_steps(self) -> int:
        """Steps that started in the no-flow region, where w0 was floored (docs/model.md sec. 3)."""
        return self.metrics.w0_floor_steps

    @property
    def deflection(self) -> np.ndarray:
        """Suspension deflection x1 [m]."""
        return self.states[:, 0]

    @property
    def valve(self) -> np.ndarray:
        """Valve displacement x6 [m]."""
        return self.states[:, 5]

    @property
    def pressure(self) -> np.ndarray:
        """Load pressure P_L = x5 / eta [Pa]."""
        return self.states[:, 4] / self.actuator.eta

    def plot(
        self,
        ax: Any = None,
        quantities: tuple[str, ...] = ("body_acc", "deflection", "tire_load_ratio", "force", "valve", "tau_hat"),
        label: str | None = None,
    ) -> Any:
        """Plot quantities against time; see :func:`suspension.plotting.plot_result`.

        Parameters
        ----------
        ax : matplotlib axes or array of axes, optional
            One axes (all quantities on it) or one per quantity; None makes a figure.
        quantities : tuple of str
            Attributes of the result to draw, one panel each.
        label : str, optional
            Legend label (default: the controller's class name).

        Returns
        -------
        matplotlib.figure.Figure
            The figure drawn on (``fig.axes`` holds one panel per quantity), a new
            one when ``ax`` is None: every result's ``plot()`` returns its figure.
        """
        from .plotting import plot_result

        drawn = plot_result(self, ax=ax, quantities=quantities, label=label)
        return np.atleast_1d(drawn).ravel()[0].figure


#: Runs shorter than this many steps get no progress bar: the core runs them
#: on the calling thread, with nothing to poll (rust/python.rs, INTERRUPTIBLE_STEPS).
PROGRESS_STEPS = 1_000_000


class _StepBar:
    """A tqdm bar over a run's steps, fed by the core's poll (every 50 ms) with the steps done."""

    def __init__(self, bar: Any) -> None:
        self._bar = bar

    @classmethod
    def for_run(cls, n_steps: int, progress: bool | None) -> _StepBar | None:
        if not show_bar(progress) or n_steps < PROGRESS_STEPS:
            return None
        try:
            from tqdm.auto import tqdm
        except ImportError:  # pragma: no cover - tqdm is a dependency
            return None
        # delay: a run that ends within half a second draws nothing.
        return cls(tqdm(total=n_steps, unit="step", unit_scale=True, desc="simulate", delay=0.5))

    def update_to(self, done: int) -> None:
        self._bar.update(done - self._bar.n)

    def close(self) -> None:
        self._bar.close()


def _check_x0(x0: Any) -> list[float] | None:
    if x0 is None:
        return None
    x0a = real_array("x0", x0).ravel()
    if x0a.shape != (6,) or not np.all(np.isfinite(x0a)):
        raise ValueError(f"x0 must be 6 finite numbers, got {x0!r}")
    return [float(v) for v in x0a]


def _check_objects(car: Any, actuator: Any, road: Any, controller: Any) -> None:
    if not isinstance(car, QuarterCar):
        raise ValueError(f"car must be a QuarterCar, got {type(car).__name__}")
    if not isinstance(actuator, HydraulicActuator):
        raise ValueError(f"actuator must be a HydraulicActuator, got {type(actuator).__name__}")
    if not isinstance(road, Road):
        raise ValueError(f"road must be a suspension.roads road, got {type(road).__name__}")
    if not hasattr(controller, "core_controller"):
        raise ValueError(f"controller must be Passive, ValveCommand or MasterSlave, got {type(controller).__name__}")


def simulate(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    controller: Controller = Passive(),
    road: Road = Bump(),
    t_end: float = defaults.T_END,
    dt: float = defaults.DT,
    delay: float = 0.0,
    *,
    decimate: int = 1,
    zmax: float = defaults.ZMAX,
    force_limit: float | None = None,
    x0: np.ndarray | None = None,
    progress: bool | None = None,
    sensors: Any = None,
    allow_unverified: bool = False,
    faults: Sequence[SensorFault] = (),
    monitor: FaultMonitor | None = None,
    preview: Preview | None = None,
) -> SimResult:
    """Integrate the hydraulic quarter car (docs/model.md eqs. M1-M6) in closed loop.

    RK4 at fixed step ``dt``; the controller is evaluated at each step start
    and held. A run whose state blows up is returned with ``diverged`` set,
    not raised.

    Parameters
    ----------
    car : QuarterCar
        Car parameters.
    actuator : HydraulicActuator
        Actuator parameters.
    controller : Passive, ValveCommand or MasterSlave
        What drives the valve.
    road : Road
        The road (``suspension.roads``).
    t_end : float
        Run length [s], a whole multiple of dt.
    dt : float
        Integration step [s].
    delay : float
        The master's input delay tau [s], a whole multiple of dt (used by MasterSlave).
    decimate : int
        Keep every n-th sample of the trajectory (the metrics use every step).
    zmax : float
        Deflection bound [m] of the reported deflection ratio.
    force_limit : float, optional
        Force scale [N] of the reported force ratio (default: the actuator's authority Ps*S).
    x0 : array_like, optional
        Initial state, 6 numbers [x1 m, x2 m, x3 m/s, x4 m/s, x5 = eta P_L (eta * Pa), x6 m];
        default rest. With Passive, x5 and x6 are taken as 0.
    progress : bool, optional
        A tqdm bar over the steps of a long run (from 10**6 steps; it appears
        once the run has taken half a second). Default: on when stderr is a
        terminal. Drawing it does not change the result.
    sensors : Sensors, RigController or sequence of str, optional
        Run the master on sensors (docs/sensors.md sec. 8): sampled at the sensors'
        rate with their noise (seeded like the road: its ``seed`` and ``run_index``),
        a steady-state Kalman filter and u = K x_hat(t - tau) held per period. A sensor
        set gets the filter of ``RigController.from_design`` on ``car`` (a perfect
        model; pass a RigController designed on another car to study a mismatch); a
        RigController is run as it is (its K and delay must be the controller's and
        ``delay``). MasterSlave only. None: the full-state master.
    allow_unverified : bool
        The sensor loop must pass the decay check of ``observer.loop_controller`` over the mass
        box about ``car`` (docs/sensors.md sec. 9); True runs one that fails it after a
        one-line ``LoopWarning`` instead of raising ``LoopCheckError``.
    faults : sequence of SensorFault
        With sensors: faults of the sensors (docs/model.md M38), onsets drawn per run like the
        noise; their onsets in this run are ``SimResult.fault_onsets``.
    monitor : FaultMonitor, optional
        With sensors: the controller's fault monitor (M39); the first fault it finds opens the
        strut's bypass (M40: the passive car from the end of that step on), reported in
        ``SimResult.fault``. None: no monitor.
    preview : Preview, optional
        Road preview (docs/preview.md sec. 6): the full-state master adds the feedforward of the
        road read ``preview.time`` ahead (M41), its gains designed for the controller's K and
        ``car`` unless given. MasterSlave without sensors only.

    Returns
    -------
    SimResult

    Raises
    ------
    ValueError
        For any bad input, naming it; ``LoopCheckError`` (a ValueError) for a sensor loop
        that fails its decay check.
    """
    _check_objects(car, actuator, road, controller)
    n = steps_of(t_end, dt)
    check_step(dt, car, actuator, controller, road)
    delay = check_delay(delay, dt)
    decimate = check_decimate(decimate, n, t_end, dt)
    check_positive("zmax", zmax)
    force_limit = actuator.max_force if force_limit is None else check_positive("force_limit", force_limit)
    x0l = _check_x0(x0)
    kind, params, prof = road.core_road(n, dt)
    code, kw = controller.core_controller(n, dt)
    rig = None
    if sensors is not None:
        if kw.get("slave") is None:
            raise ValueError(f"sensors need a MasterSlave controller, got {type(controller).__name__}")
        rig = loop_controller(
            sensors,
            kw["slave"].K,
            delay,
            car,
            actuator,
            road,
            allow_unverified=allow_unverified,
            dt=dt,
            slave=controller,
        )
        kw["sensing"] = rig.core_sensing(dt, getattr(road, "seed", 0))
        kw["sensing"].faults = core_faults(faults, rig.sensors)
        kw["sensing"].monitor = None if monitor is None else _monitor(monitor).core_monitor(rig.sensors)
    elif faults or monitor is not None:
        raise ValueError("faults and monitor act on the sensors: give sensors= as well")
    if preview is not None:
        kw.update(core_preview(preview, controller, sensors, car, actuator, delay, dt))
    bar = _StepBar.for_run(n, progress)
    try:
        raw = _core.simulate(
            car,
            actuator,
            code,
            road=kind,
            road_params=params,
            profile=prof,
            seed=getattr(road, "seed", 0),
            run_index=getattr(road, "run_index", 0),
            dt=dt,
            n_steps=n,
            delay=delay,
            decimate=decimate,
            zmax=zmax,
            force_limit=force_limit,
            x0=x0l,
            progress=None if bar is None else bar.update_to,
            **kw,
        )
        if bar is not None:
            bar.update_to(n)
    finally:
        if bar is not None:
            bar.close()
    return _result(raw, car, actuator, controller, road, dt, delay, zmax, rig)


def _event(alarm: Any, rig: RigController | None) -> FaultEvent | None:
    """The core's alarm (time, channel, test) as a FaultEvent."""
    if alarm is None or rig is None:
        return None
    return FaultEvent(float(alarm[0]), rig.sensors.signals[alarm[1]], str(alarm[2]))


def _monitor(monitor: Any) -> FaultMonitor:
    if not isinstance(monitor, FaultMonitor):
        raise ValueError(f"monitor must be a FaultMonitor or None, got {monitor!r:.80}")
    return monitor


def _result(
    raw: Any,
    car: QuarterCar,
    actuator: HydraulicActuator,
    controller: Any,
    road: Road,
    dt: float,
    delay: float,
    zmax: float,
    rig: RigController | None = None,
) -> SimResult:
    m = Metrics(**raw["metrics"])
    states = raw["states"]
    arrays = ("t", "states", "u", "u_desired", "force", "tau_hat", "body_acc", "error", "road")
    for a in (*arrays, "y", "u_master", "flow_range", "delivered"):
        if a in raw:
            raw[a].setflags(write=False)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # a diverged run may hold huge values
        defl = states[:, 0] / zmax
        tire = car.kt * states[:, 1] / car.static_tire_load
    return SimResult(
        t=raw["t"],
        states=states,
        u=raw["u"],
        u_desired=raw["u_desired"],
        force=raw["force"],
        tau_hat=raw["tau_hat"],
        body_acc=raw["body_acc"],
        error=raw["error"],
        road_height=raw["road"],
        deflection_ratio=defl,
        tire_load_ratio=tire,
        metrics=m,
        car=car,
        actuator=actuator,
        controller=controller,
        road=road,
        dt=dt,
        delay=delay,
        zmax=zmax,
        sensors=rig,
        y=raw.get("y"),
        u_master=raw.get("u_master"),
        flow_range=raw.get("flow_range"),
        delivered=raw.get("delivered"),
        fault=_event(raw.get("alarm"), rig),
        fault_onsets=None if rig is None else np.asarray(raw.get("fault_onsets", []), dtype=float),
    )
