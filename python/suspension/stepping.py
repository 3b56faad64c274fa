"""The time grid of a run: its number of steps, its delay and decimation in steps, and the largest usable step."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from . import _core
from .params import HydraulicActuator, QuarterCar
from .roads import Road
from .validation import check_nonnegative, check_positive

__all__ = ["steps_of", "check_delay", "check_decimate", "max_step", "check_step", "MAX_STEPS", "MAX_RECORDED"]

#: Most steps one run may take (rust/limits.rs).
MAX_STEPS: int = _core.MAX_STEPS
#: Most samples a recorded trajectory may keep (rust/limits.rs); use ``decimate`` for longer runs.
MAX_RECORDED: int = _core.MAX_RECORDED


def steps_of(t_end: float, dt: float) -> int:
    """Number of steps of a run of length ``t_end`` at step ``dt``.

    Parameters
    ----------
    t_end : float
        Run length [s].
    dt : float
        Integration step [s].

    Returns
    -------
    int
        t_end / dt, rounded (it must be whole to 1e-9 relative).

    Raises
    ------
    ValueError
        Unless t_end is a whole (>= 1) multiple of dt within the step limit :data:`MAX_STEPS`.
    """
    check_positive("t_end", t_end)
    check_positive("dt", dt)
    ratio = t_end / dt
    if not ratio < MAX_STEPS + 0.5:
        raise ValueError(f"t_end={t_end!r} / dt={dt!r} is {ratio:.3g} steps, more than the limit {MAX_STEPS:.0e}")
    n = round(ratio)
    if n < 1 or abs(t_end / dt - n) > 1e-9 * max(n, 1):
        raise ValueError(f"t_end={t_end!r} must be a whole (>= 1) multiple of dt={dt!r}")
    return int(n)


def check_delay(delay: float, dt: float) -> float:
    """``delay`` checked to be >= 0 and a whole multiple of ``dt``.

    The delay line holds whole steps (docs/model.md sec. 5), so a delay between two
    multiples of dt is refused rather than rounded.

    Parameters
    ----------
    delay : float
        The master's input delay tau [s].
    dt : float
        Integration step [s].

    Returns
    -------
    float
        The delay [s].

    Raises
    ------
    ValueError
        If the delay is not a finite number >= 0, not a whole multiple of dt (to 1e-9
        relative), or more than :data:`MAX_STEPS` steps.
    """
    d = check_nonnegative("delay", delay)
    ratio = d / dt
    if not ratio <= MAX_STEPS:
        raise ValueError(f"delay={delay!r} is {ratio:.3g} steps of dt={dt!r}, more than the limit {MAX_STEPS:.0e}")
    n = round(ratio)
    if abs(ratio - n) > 1e-9 * max(n, 1):
        raise ValueError(f"delay={delay!r} must be a whole multiple of dt={dt!r}")
    return d


def check_decimate(decimate: Any, n_steps: int, t_end: float, dt: float) -> int:
    """``decimate`` checked to be an integer in [1, MAX_STEPS] that keeps the record within MAX_RECORDED.

    Parameters
    ----------
    decimate : int
        Keep every n-th sample of the trajectory [-].
    n_steps : int
        Steps of the run [-].
    t_end : float
        Run length [s], only for the error message.
    dt : float
        Integration step [s], only for the error message.

    Returns
    -------
    int
        ``decimate`` as a Python int.

    Raises
    ------
    ValueError
        If decimate is not an integer (a bool is refused) in [1, MAX_STEPS], or the run
        would record more than :data:`MAX_RECORDED` samples.
    """
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or not 1 <= decimate <= MAX_STEPS:
        raise ValueError(f"decimate must be an integer in [1, {MAX_STEPS:.0e}], got {decimate!r}")
    if n_steps // int(decimate) + 1 > MAX_RECORDED:
        raise ValueError(
            f"t_end={t_end!r} at dt={dt!r} with decimate={decimate!r} would record "
            f"{n_steps // int(decimate) + 1:.3g} samples, more than {MAX_RECORDED:.0e}; raise decimate"
        )
    return int(decimate)


def max_step(car: QuarterCar, actuator: HydraulicActuator, controller: Any, road: Road) -> tuple[float, str]:
    """The largest integration step that resolves the fastest dynamics of a run (docs/model.md sec. 7).

    Fixed-step RK4 is accurate when every rate r of the loop has r dt <= 1/2: the
    stiffest mode, the hydraulic lock (oil spring alpha S^2 between body and wheel,
    225 rad/s for the seed's car), is bounded by
    omega^2 <= (ks + kt + alpha S^2)/mu + (ks + alpha S^2)/ms (the trace of M^-1 K);
    the valve 1/tau and the slave's h1 are rates too. A bump must span at least 20
    steps, a sine period 20 steps, and the ISO 2631 Wk filter needs dt < 5 ms
    (its 100 Hz band edge below Nyquist).

    Parameters
    ----------
    car, actuator : QuarterCar, HydraulicActuator
        The run's parameters (the lightest masses give the fastest modes).
    controller : Passive, ValveCommand or MasterSlave
        The controller (a passive car has no oil spring and no valve).
    road : Road
        The road.

    Returns
    -------
    (float, str)
        The largest usable dt [s] and what sets it.
    """
    passive = getattr(controller, "kind", "") == "passive"
    oil = 0.0 if passive else actuator.alpha * actuator.area * actuator.area
    w2 = (car.ks + car.kt + oil) / car.mu + (car.ks + oil) / car.ms  # inf for absurd inputs, never nan
    w = math.sqrt(w2) if math.isfinite(w2) else math.inf
    limits = [
        (
            0.5 / w if w > 0 else math.inf,
            f"the fastest mode of the car ({w:.0f} rad/s{'' if passive else ', the hydraulic lock'})",
        )
    ]
    if not passive:
        limits.append((0.5 * actuator.tau, f"the valve time constant {actuator.tau:.4g} s"))
    h1 = getattr(controller, "h1", None)
    if h1 is not None:
        limits.append((0.5 / h1, f"the slave's error decay rate h1 = {h1:g} 1/s"))
    f = getattr(road, "frequency", None)
    if f is not None and f > 0:
        limits.append((1.0 / (20.0 * f), f"the road's {f:g} Hz ({'bump' if road.kind == 'bump' else 'period'})"))
    limits.append((0.005 * (1.0 - 1e-9), "the ISO 2631 Wk filter (dt < 5 ms)"))
    return min(limits)


def check_step(dt: float, car: QuarterCar, actuator: HydraulicActuator, controller: Any, road: Road) -> None:
    """Refuse a step too coarse for the run (:func:`max_step`).

    Parameters
    ----------
    dt : float
        The integration step [s].
    car, actuator, controller, road
        The run, as for :func:`max_step`.

    Raises
    ------
    ValueError
        Naming the largest usable dt and what sets it.
    """
    dt_max, why = max_step(car, actuator, controller, road)
    if dt > dt_max:
        raise ValueError(f"dt={dt!r} is too coarse for this run: {why} needs dt <= {dt_max:.3g} s")
