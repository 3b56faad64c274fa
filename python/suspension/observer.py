"""The observer-based master a run drives: a sensor set's filter, checked over the mass box (docs/sensors.md sec. 9).

:func:`loop_controller` gives ``simulate`` and ``monte_carlo`` their :class:`~.rig.RigController`:
the filter of ``RigController.from_design`` (the box filter) for a sensor set, or the user's
own, and refuses a loop that fails the decay check ``analysis.loop_decay`` where the run's
plant may be: a loop that is only stable on paper drifts for minutes, one that is unstable at
a vertex diverges there. A loop that passes it is then run on the seed's bump at the same
points (:func:`bump_screen`) and refused where its sensors make the car worse than the passive
car although the same gain on the full state is better: a linear check cannot see saturation.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import Any

import numpy as np

from . import _core
from .controllers import Passive
from .errors import LoopCheckError, LoopWarning
from .params import HydraulicActuator, QuarterCar, Uncertainty
from .rig import RigController
from .roads import Bump, Iso8608
from .sensors import Sensors

__all__ = ["loop_controller", "bump_screen"]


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
    slave: Any = None,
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
    slave : MasterSlave, optional
        The run's controller: with it (and ``dt``) the loop is also screened on the seed's bump
        at the same points (:func:`bump_screen`), refused (or, with ``allow_unverified``, run
        after a ``LoopWarning``) where it fails.

    Returns
    -------
    RigController

    Raises
    ------
    ValueError
        For a ``sensors`` of another type, a RigController whose gain or delay is not the
        run's, or a filter that cannot be designed (``from_design``).
    LoopCheckError
        For a loop that fails the decay check or the bump screen (unless ``allow_unverified``).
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
        return _checked(sensors, car, actuator, allow_unverified, run, slave, dt)
    if isinstance(sensors, (str, bytes)) or not isinstance(sensors, Sensors) and not hasattr(sensors, "__iter__"):
        raise ValueError(f"sensors must be a Sensors, a RigController or a sequence of signal names, got {sensors!r}")
    # from_design reads an ISO 8608 road's level itself; any other road keeps its default
    spectrum = road if isinstance(road, Iso8608) else None
    rig = RigController.from_design(K, sensors, delay, car=car, actuator=actuator, road=spectrum)
    if dt is not None:
        rig.sensors.steps_per_sample(dt)
    box = [(car.ms, car.mu), *Uncertainty().vertices(car)]
    run = [p for p in ([] if points is None else points) if tuple(p) not in box]
    return _checked(rig, car, actuator, allow_unverified, box + run, slave, dt)


def _checked(
    rig: RigController,
    car: QuarterCar,
    actuator: HydraulicActuator,
    allow: bool,
    points: list[Any],
    slave: Any = None,
    dt: float | None = None,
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
    if slave is None or dt is None:
        return rig
    worse = [r for r in _screened(rig, slave, car, actuator, dt, points) if r.refused]
    if worse:
        msg = f"sensors {list(rig.sensors.signals)}: on the seed's bump " + "; ".join(map(str, worse))
        if not allow:
            raise LoopCheckError(f"{msg}; pick other sensors or gains, or pass allow_unverified=True to run it anyway")
        warnings.warn(msg, LoopWarning, stacklevel=3)
    return rig


#: The bump screen's verdicts by the loop's content, the oldest dropped beyond 128.
_SCREENS: dict[tuple, tuple[Any, ...]] = {}


def _screened(rig: RigController, slave: Any, car: QuarterCar, actuator: HydraulicActuator, dt: float, points: Any):
    # The screen is some thirty milliseconds of compiled runs, a run of a few seconds on
    # sensors is a few: a study that runs the same loop again reuses its verdict (the key is
    # the loop's content, not the objects, which the callers build anew).
    gains = (tuple(np.asarray(slave.K, float).tolist()), slave.h1, slave.gamma_tau, slave.tau_hat0)
    mats = tuple(np.asarray(getattr(rig, a), float).tobytes() for a in ("K", "Ad", "Bd", "C", "D", "L"))
    pts = tuple((float(a), float(b)) for a, b in points)
    key = (mats, rig.sensors, rig.delay, gains, slave.tau_bounds, slave.authority, slave.xv_max, car, actuator, dt, pts)
    try:
        hit = _SCREENS.get(key)
    except TypeError:  # an unhashable field somewhere: no cache
        return bump_screen(rig, slave, car, actuator, dt, list(pts))
    if hit is None:
        hit = _SCREENS[key] = tuple(bump_screen(rig, slave, car, actuator, dt, list(pts)))
        while len(_SCREENS) > 128:
            _SCREENS.pop(next(iter(_SCREENS)))
    return hit


@dataclasses.dataclass(frozen=True)
class BumpScreen:
    """The seed's bump at one mass pair: peak body acceleration of three loops [m/s^2].

    Attributes
    ----------
    ms, mu : float
        The plant's masses [kg].
    passive, full_state, sensors : float
        Peak |body acceleration| of the passive car, of the gain on the full state and of the
        gain on the sensors [m/s^2] (inf for a run that diverged).
    """

    ms: float
    mu: float
    passive: float
    full_state: float
    sensors: float

    @property
    def refused(self) -> bool:
        """The sensors make the car worse than the passive car where the gain itself is better."""
        return self.full_state < self.passive < self.sensors

    def __str__(self) -> str:
        p = self.passive
        return (
            f"at ms = {self.ms:g} kg, mu = {self.mu:g} kg the sensor loop peaks at {self.sensors / p:.3g}x the "
            f"passive car, the same gain on the full state at {self.full_state / p:.3g}x"
        )


def bump_screen(
    rig: RigController, slave: Any, car: QuarterCar, actuator: HydraulicActuator, dt: float, points: list[Any]
) -> list[BumpScreen]:
    """The seed's bump (3 s) at each mass pair: passive car, full state and sensors, one compiled run each.

    The sampled loop's checks are linear: a filter whose estimate leaves the plant while the
    valve saturates (docs/sensors.md sec. 9) passes them and locks the actuator after a bump.
    Thirty milliseconds of compiled runs show it where the run's plant may be.

    Parameters
    ----------
    rig : RigController
        The observer-based master (its filter as built).
    slave : MasterSlave
        The run's controller (the gain, the slave's gains) [SI units].
    car, actuator : QuarterCar, HydraulicActuator
        The plant; its masses are replaced by each point's.
    dt : float
        The run's integration step [s].
    points : sequence of (float, float)
        Mass pairs (ms, mu) [kg].

    Returns
    -------
    list of BumpScreen
        One per point, in order.
    """
    bump = Bump()
    n = int(round(3.0 / dt))
    road, params, _ = bump.core_road(n, dt)
    code, kw = slave.core_controller(n, dt)
    passive_code, _ = Passive().core_controller(n, dt)
    run = dict(road=road, road_params=params, dt=dt, n_steps=n, record=False)

    def peak(out: Any) -> float:
        m = out["metrics"]
        return math.inf if math.isfinite(m["diverged_at"]) else float(m["peak_acc"])

    sensing = rig.core_sensing(dt, 0)  # read, not consumed, by each run
    out = []
    for ms, mu in points:
        c = dataclasses.replace(car, ms=float(ms), mu=float(mu))
        out.append(
            BumpScreen(
                float(ms),
                float(mu),
                peak(_core.simulate(c, actuator, passive_code, delay=0.0, **run)),
                peak(_core.simulate(c, actuator, code, delay=rig.delay, **run, **kw)),
                peak(_core.simulate(c, actuator, code, delay=rig.delay, sensing=sensing, **run, **kw)),
            )
        )
    return out
