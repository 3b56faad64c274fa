"""``simulate()``: one closed-loop run in the compiled core, and its result.

The physics is in the core (rust/sim.rs) and docs/model.md; this module
validates and converts the inputs, releases nothing itself (the core drops
the GIL), and wraps the arrays in a frozen result object.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Optional

import numpy as np

from . import _core
from .controllers import Controller, MasterSlave, Passive, ValveCommand
from .params import HydraulicActuator, QuarterCar, check_nonnegative, check_positive, real_array
from .roads import Bump, Road

__all__ = ["simulate", "SimResult", "Metrics", "steps_of"]


@dataclass(frozen=True)
class Metrics:
    """Figures of one run (docs/model.md sec. 8). NaN = not applicable."""

    peak_acc: float
    rms_acc: float
    wk_rms: float
    max_deflection: float
    max_deflection_ratio: float
    max_tire_ratio: float
    max_force: float
    max_force_ratio: float
    max_valve: float
    rms_tracking: float
    final_tau_hat: float
    w0_floor_steps: int
    diverged_at: float
    samples: int

    @property
    def diverged(self) -> bool:
        return not math.isnan(self.diverged_at)

    def as_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True, eq=False)
class SimResult:
    """Trajectory (every ``decimate``-th sample) and metrics of one run.

    states: (M, 6) = [x1 deflection m, x2 tire deflection m, x3 body velocity m/s,
    x4 wheel velocity m/s, x5 = eta P_L, x6 valve m]; u: valve input [m];
    u_desired: delayed master output K x(t - tau) [m sqrt(Pa)];
    force: S x5 / eta [N]; tau_hat [s]; body_acc [m/s^2]; error: x6 w0 - u_desired;
    road: x_r [m]; deflection_ratio: x1/zmax; tire_load_ratio: kt x2 / ((ms+mu) g).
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

    @property
    def diverged(self) -> bool:
        """True if the state stopped being finite (or bounded); see ``diverged_at``."""
        return self.metrics.diverged

    @property
    def diverged_at(self) -> float:
        return self.metrics.diverged_at

    @property
    def w0_floor_steps(self) -> int:
        """Steps that started in the no-flow region, where w0 was floored (docs/model.md sec. 3)."""
        return self.metrics.w0_floor_steps

    @property
    def deflection(self) -> np.ndarray:
        return self.states[:, 0]

    @property
    def valve(self) -> np.ndarray:
        return self.states[:, 5]

    @property
    def pressure(self) -> np.ndarray:
        """Load pressure P_L = x5 / eta [Pa]."""
        return self.states[:, 4] / self.actuator.eta

    def plot(self, ax=None, quantities=("body_acc", "deflection", "tire_load_ratio", "force", "valve", "tau_hat"),
             label: Optional[str] = None):
        """Plot the run; returns the axes. See :func:`suspension.plots.plot_result`."""
        from .plots import plot_result

        return plot_result(self, ax=ax, quantities=quantities, label=label)


#: Most steps one run may take (a guard against absurd t_end/dt, not a practical limit).
MAX_STEPS = 10**10
#: Most samples a recorded trajectory may keep (about 5 GB); use ``decimate`` for longer runs.
MAX_RECORDED = 5 * 10**7


def steps_of(t_end: float, dt: float) -> int:
    """Number of steps of a run of length t_end (t_end must be a whole number of dt)."""
    check_positive("t_end", t_end)
    check_positive("dt", dt)
    ratio = t_end / dt
    if not ratio < MAX_STEPS + 0.5:
        raise ValueError(f"t_end={t_end!r} / dt={dt!r} is {ratio:.3g} steps, more than the limit {MAX_STEPS:.0e}")
    n = round(ratio)
    if n < 1 or abs(t_end / dt - n) > 1e-9 * max(n, 1):
        raise ValueError(f"t_end={t_end!r} must be a whole (>= 1) multiple of dt={dt!r}")
    return int(n)


def _check_delay(delay: float, dt: float) -> float:
    d = check_nonnegative("delay", delay)
    ratio = d / dt
    if not ratio <= MAX_STEPS:
        raise ValueError(f"delay={delay!r} is {ratio:.3g} steps of dt={dt!r}, more than the limit {MAX_STEPS:.0e}")
    n = round(ratio)
    if abs(ratio - n) > 1e-9 * max(n, 1):
        raise ValueError(f"delay={delay!r} must be a whole multiple of dt={dt!r}")
    return d


def car_tuple(car: QuarterCar) -> list[float]:
    return [car.ms, car.mu, car.ks, car.kt, car.cs, car.ct, car.g]


def actuator_tuple(a: HydraulicActuator) -> list[float]:
    return [a.ps, a.area, a.eta, a.alpha, a.beta, a.sigma, a.tau,
            math.inf if a.xv_max is None else a.xv_max, a.w0_floor]


def simulate(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    controller: Controller = Passive(),
    road: Road = Bump(),
    t_end: float = 3.0,
    dt: float = 1e-4,
    delay: float = 0.0,
    *,
    decimate: int = 1,
    zmax: float = 0.08,
    force_limit: float = 1500.0,
    x0: Optional[np.ndarray] = None,
) -> SimResult:
    """Integrate the hydraulic quarter car (docs/model.md eqs. M1-M6) in closed loop.

    RK4 at fixed step ``dt`` [s] over ``t_end`` [s]; the controller is evaluated at
    each step start and held. ``delay`` [s] is the master's input delay tau (a whole
    multiple of dt; used by :class:`MasterSlave`). ``zmax`` [m] and ``force_limit``
    [N] only scale the reported ratios. ``x0`` is the initial state (default rest;
    with :class:`Passive` there is no actuator, so x0's x5 and x6 are taken as 0).
    A run whose state blows up is returned with ``diverged`` set, not raised.
    """
    if not isinstance(car, QuarterCar):
        raise ValueError(f"car must be a QuarterCar, got {type(car).__name__}")
    if not isinstance(actuator, HydraulicActuator):
        raise ValueError(f"actuator must be a HydraulicActuator, got {type(actuator).__name__}")
    if not isinstance(road, Road):
        raise ValueError(f"road must be a suspension.roads road, got {type(road).__name__}")
    n = steps_of(t_end, dt)
    delay = _check_delay(delay, dt)
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or not 1 <= decimate <= MAX_STEPS:
        raise ValueError(f"decimate must be an integer in [1, {MAX_STEPS:.0e}], got {decimate!r}")
    if n // int(decimate) + 1 > MAX_RECORDED:
        raise ValueError(
            f"t_end={t_end!r} at dt={dt!r} with decimate={decimate!r} would record {n // int(decimate) + 1:.3g} samples, "
            f"more than {MAX_RECORDED:.0e}; raise decimate")
    check_positive("zmax", zmax)
    check_positive("force_limit", force_limit)
    if x0 is not None:
        x0a = real_array("x0", x0).ravel()
        if x0a.shape != (6,) or not np.all(np.isfinite(x0a)):
            raise ValueError(f"x0 must be 6 finite numbers, got {x0!r}")
        x0 = [float(v) for v in x0a]
    kind, params, prof = road.core_args(n, dt)
    kw: dict[str, Any] = {}
    if isinstance(controller, Passive):
        code = _core.ControllerKind.PASSIVE
    elif isinstance(controller, ValveCommand):
        code = _core.ControllerKind.VALVE_COMMAND
        kw["valve"] = controller.samples(n, dt)
    elif isinstance(controller, MasterSlave):
        code = _core.ControllerKind.MASTER_SLAVE
        kw["slave"] = controller
    else:
        raise ValueError(f"controller must be Passive, ValveCommand or MasterSlave, got {type(controller).__name__}")
    road_kind = {"flat": _core.RoadKind.FLAT, "bump": _core.RoadKind.BUMP, "sine": _core.RoadKind.SINE,
                 "profile": _core.RoadKind.PROFILE}[kind]
    raw = _core.simulate(
        car, actuator, code,
        road=road_kind, road_params=params, profile=prof, dt=dt, n_steps=n, delay=delay,
        decimate=int(decimate), zmax=zmax, force_limit=force_limit, x0=x0, **kw,
    )
    m = Metrics(**raw["metrics"])
    states = raw["states"]
    for a in ("t", "states", "u", "u_desired", "force", "tau_hat", "body_acc", "error", "road"):
        raw[a].setflags(write=False)
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):  # a diverged run may hold huge values
        defl = states[:, 0] / zmax
        tire = car.kt * states[:, 1] / car.static_tire_load
    return SimResult(
        t=raw["t"], states=states, u=raw["u"], u_desired=raw["u_desired"], force=raw["force"],
        tau_hat=raw["tau_hat"], body_acc=raw["body_acc"], error=raw["error"], road_height=raw["road"],
        deflection_ratio=defl, tire_load_ratio=tire,
        metrics=m, car=car, actuator=actuator, controller=controller, road=road,
        dt=dt, delay=delay, zmax=zmax,
    )
