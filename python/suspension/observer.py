"""The observer-based master a run drives: a sensor set's filter, checked over the mass box (docs/sensors.md sec. 9).

:func:`loop_controller` gives ``simulate`` and ``monte_carlo`` their :class:`~.rig.RigController`:
the filter of ``RigController.from_design`` (the box filter) for a sensor set, or the user's
own, and refuses a loop that fails the decay check ``analysis.loop_decay`` where the run's
plant may be: a loop that is only stable on paper drifts for minutes, one that is unstable at
a vertex diverges there.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np

from .errors import LoopCheckError, LoopWarning
from .params import HydraulicActuator, QuarterCar, Uncertainty
from .rig import RigController
from .roads import Iso8608
from .sensors import Sensors

__all__ = ["loop_controller"]


def loop_controller(
    sensors: Any,
    K: Any,
    delay: float,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    road: Any = None,
    *,
    allow_unverified: bool = False,
    points: Any = None,
    dt: float | None = None,
) -> RigController:
    """The observer-based master a simulation or a Monte Carlo runs on ``sensors``, checked first.

    Parameters
    ----------
    sensors : RigController, Sensors or sequence of str
        A :class:`RigController` is used as it is (its gain and delay must be the run's);
        a sensor set gets the filter of :meth:`RigController.from_design` on the nominal
        plant ``car``, ``actuator``.
    K : array_like
        (5,) the run's master gain [m*sqrt(Pa) per state unit].
    delay : float
        The run's input delay [s].
    car, actuator : QuarterCar, HydraulicActuator
        The filter's nominal plant (a Monte Carlo's base car: its rows vary the masses
        about it, the filter does not follow them).
    road : Road, optional
        An ISO 8608 road (``road_class``, ``speed``) sets the filter's process noise to
        its level; any other road leaves the default (ISO C at 20 m/s).
    allow_unverified : bool
        The sampled loop (``analysis.loop_decay``) must decay at least at
        ``defaults.LOOP_MIN_DECAY``: a sensor set's filter (designed at ``car``) on the
        plant at ``car`` and at the four vertices of the seed's mass box about it, as
        ``verify_sampled`` checks a design; a given RigController on the run's plants
        (``points``, default ``car``). A loop that fails is refused, or with True, run
        after a one-line ``LoopWarning``.
    points : sequence of (float, float), optional
        The plant masses (ms, mu) [kg] the run meets (default: ``car``'s).
    dt : float, optional
        The run's integration step [s]: a rate whose period is not a whole number of it is
        refused first.

    Returns
    -------
    RigController

    Raises
    ------
    ValueError
        For a ``sensors`` of another type, a RigController whose gain or delay is not the
        run's, or a filter that cannot be designed (``from_design``).
    LoopCheckError
        For a loop that fails the decay check (unless ``allow_unverified``).
    """
    if not isinstance(allow_unverified, bool):
        raise ValueError(f"allow_unverified must be True or False, got {allow_unverified!r}")
    K = np.asarray(K, dtype=float)
    if isinstance(sensors, RigController):
        if not np.array_equal(sensors.K, K):
            got, want = sensors.K.tolist(), K.tolist()
            raise ValueError(f"sensors: the RigController's K {got} is not the controller's {want}")
        if abs(sensors.delay - float(delay)) > 1e-12:
            raise ValueError(f"sensors: the RigController's delay {sensors.delay} s is not the run's {delay} s")
        if dt is not None:
            sensors.sensors.steps_per_sample(dt)
        run = [(car.ms, car.mu)] if points is None else list(points)
        return _checked(sensors, car, actuator, allow_unverified, run)
    if isinstance(sensors, (str, bytes)) or not isinstance(sensors, Sensors) and not hasattr(sensors, "__iter__"):
        raise ValueError(f"sensors must be a Sensors, a RigController or a sequence of signal names, got {sensors!r}")
    # from_design reads an ISO 8608 road's level itself; any other road keeps its default
    spectrum = road if isinstance(road, Iso8608) else None
    rig = RigController.from_design(K, sensors, delay, car=car, actuator=actuator, road=spectrum)
    if dt is not None:
        rig.sensors.steps_per_sample(dt)
    box = [(car.ms, car.mu), *Uncertainty().vertices(car)]
    run = [p for p in ([] if points is None else points) if tuple(p) not in box]
    return _checked(rig, car, actuator, allow_unverified, box + run)


def _checked(
    rig: RigController, car: QuarterCar, actuator: HydraulicActuator, allow: bool, points: list[Any]
) -> RigController:
    # A loop that is merely stable can drift for minutes (docs/sensors.md sec. 9): demand the
    # decay margin M37 where the run's plant may be, as verify_sampled does after a design.
    from .analysis import loop_decay

    check = loop_decay(rig.K, rig, rig.sensors, rig.delay, car, actuator, points=points)
    if not check.passed:
        msg = f"sensors {list(rig.sensors.signals)}: {check.reason()}"
        if not allow:
            raise LoopCheckError(f"{msg}; pick other sensors or gains, or pass allow_unverified=True to run it anyway")
        warnings.warn(msg, LoopWarning, stacklevel=3)
    return rig
