"""The controller's loop of a batch: the sensors and their faults, or the road preview (docs/montecarlo.md)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..controllers import MasterSlave
from ..faults import FaultMonitor, SensorFault, core_faults
from ..observer import loop_controller
from ..params import HydraulicActuator, QuarterCar
from ..preview import Preview, core_preview
from ..roads import Road

__all__ = ["sensing", "preview_args"]


def sensing(
    sensors: Any,
    ctrl: MasterSlave | None,
    inputs: dict[str, np.ndarray],
    car: QuarterCar,
    act: HydraulicActuator,
    road: Road,
    dt: float,
    seed: int,
    config: dict[str, Any],
    allow_unverified: bool,
    faults: Sequence[SensorFault] = (),
    monitor: FaultMonitor | None = None,
) -> Any:
    """The compiled loop's sensing of a batch (None: full state); records it in ``config`` (the manifest).

    Parameters
    ----------
    sensors : Sensors, RigController, sequence of str or None
        The batch's sensors.
    ctrl : MasterSlave or None
        The batch's controller.
    inputs : dict of numpy.ndarray
        The runs' columns (their masses and delay).
    car, act : QuarterCar, HydraulicActuator
        The nominal model.
    road : Road
        The batch's road.
    dt : float
        Step [s].
    seed : int
        The batch seed (run i's noise from (seed, i)).
    config : dict
        The manifest's configuration.
    allow_unverified : bool
        Run a loop that fails its check after a warning.
    faults : sequence of SensorFault
        The sensors' faults.
    monitor : FaultMonitor or None
        The fault monitor.

    Returns
    -------
    object or None
        The core's sensing of the batch.
    """
    if sensors is None:
        if faults or monitor is not None:
            raise ValueError("faults and monitor act on the sensors: give sensors= as well")
        return None
    if ctrl is None:
        raise ValueError("sensors need a master-slave controller (a design or a gain), not the passive car")
    delays = np.unique(inputs["delay"])
    if delays.size != 1:
        raise ValueError(f"sensors: every run must have the filter's one delay, got delays {delays[:5].tolist()} s")
    ms, mu = inputs["ms"], inputs["mu"]
    corners = [(float(a), float(b)) for a in (ms.min(), ms.max()) for b in (mu.min(), mu.max())]
    checks: dict[str, Any] = dict(allow_unverified=allow_unverified, points=corners, dt=dt, slave=ctrl)
    rig = loop_controller(sensors, ctrl.K, float(delays[0]), car, act, road, **checks)
    config["sensors"] = rig.to_dict()  # absent without sensors: earlier manifests keep their hash
    ns = rig.core_sensing(dt, seed)
    ns.faults = core_faults(faults, rig.sensors)
    if faults:  # absent without them, likewise
        config["faults"] = [dataclasses.asdict(f) for f in faults]
    if monitor is not None:
        if not isinstance(monitor, FaultMonitor):
            raise ValueError(f"monitor must be a FaultMonitor or None, got {monitor!r:.80}")
        ns.monitor = monitor.core_monitor(rig.sensors)
        config["monitor"] = dataclasses.asdict(monitor)
    return ns


def preview_args(
    preview: Any,
    ctrl: MasterSlave | None,
    sensors: Any,
    inputs: dict[str, np.ndarray],
    car: QuarterCar,
    act: HydraulicActuator,
    dt: float,
    seed: int,
    config: dict[str, Any],
) -> dict[str, Any] | None:
    """The core's preview arguments of a batch (None: no preview); records the preview in ``config``.

    Parameters
    ----------
    preview : Preview or None
        The preview; its gains are designed at ``car`` for the runs' one delay if unset.
    ctrl : MasterSlave or None
        The batch's controller.
    sensors : object
        The batch's sensors (must be None).
    inputs : dict of numpy.ndarray
        The runs' columns (their ``delay``).
    car, act : QuarterCar, HydraulicActuator
        The nominal model.
    dt : float
        Step [s].
    seed : int
        The batch seed (run i's preview noise is drawn from (seed, i)).
    config : dict
        The manifest's configuration: gains in, so that a resumed run with another preview is refused.

    Returns
    -------
    dict or None
        ``preview_gains``, ``preview`` and ``preview_seed`` for ``_core.simulate_batch``.
    """
    if preview is None:
        return None
    delays = np.unique(inputs["delay"])
    if delays.size != 1:
        raise ValueError(f"preview: every run must have its gains' one delay, got delays {delays[:5].tolist()} s")
    args = core_preview(preview, ctrl, sensors, car, act, float(delays[0]), dt)
    p: Preview = preview
    config["preview"] = {  # absent without a preview: earlier manifests keep their hash
        "time": p.time, "period": p.period, "noise": p.noise, "offset": p.offset, "speed_error": p.speed_error,
        "lost_at": p.lost_at, "design_road": dataclasses.asdict(p.design_road),
        "gains": [float(g) for g in args["preview_gains"]],
    }  # fmt: skip
    return {**args, "preview_seed": int(seed)}
