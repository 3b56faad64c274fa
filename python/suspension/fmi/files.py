"""The files an FMU carries in ``resources/`` and the C library reads (docs/fmi.md sec. 2).

* the **plant file** (format ``suspension-plant``): the car, the actuator, what drives the
  valve (``passive``, ``valve`` or ``slave`` with its parameters and the master's period) and
  the internal step, in the checksummed envelope of every file of the package
  (``serialize.checksum``), which rust/envelope.rs checks the same way;
* the **rig controller file** (``RigController.to_json``), unchanged;
* ``fmu.json``: which model the FMU holds and its FMU-level settings. The GUID of the FMU is
  the SHA-256 of the model file's checksum and of these bytes (rust/fmu.rs ``guid``).
"""

from __future__ import annotations

import json
import math
from typing import Any

from ..controllers import MasterSlave
from ..params import HydraulicActuator, QuarterCar
from ..serialize import checksum

__all__ = ["PLANT_FORMAT", "PLANT_FORMAT_VERSION", "DRIVES", "plant_json", "fmu_json"]

#: The ``format`` entry of a plant file, and the version written.
PLANT_FORMAT = "suspension-plant"
PLANT_FORMAT_VERSION = 1
#: What can drive the plant's valve.
DRIVES = ("slave", "valve", "passive")

_CAR = ("ms", "mu", "ks", "kt", "cs", "ct", "g")
_ACT = ("ps", "area", "eta", "alpha", "beta", "sigma", "tau", "w0_floor")


def plant_json(
    car: QuarterCar,
    actuator: HydraulicActuator,
    drive: str,
    slave: MasterSlave | None,
    dt: float,
    period: float | None,
) -> str:
    """The text of a plant file.

    Parameters
    ----------
    car, actuator : QuarterCar, HydraulicActuator
        The plant.
    drive : str
        One of :data:`DRIVES`.
    slave : MasterSlave or None
        With ``drive="slave"``: the slave's h1, gamma_tau, tau_hat0, tau bounds, authority and
        xv_max (its gain K is the master's and is not used).
    dt : float
        Internal RK4 step [s].
    period : float or None
        With ``drive="slave"``: the master's sample period h [s], a whole number of dt.

    Returns
    -------
    str
    """
    from .._version import __version__

    act = {k: getattr(actuator, k) for k in _ACT}
    act["xv_max"] = None if actuator.xv_max is None or math.isinf(actuator.xv_max) else actuator.xv_max
    content: dict[str, Any] = {"car": {k: getattr(car, k) for k in _CAR}, "actuator": act, "drive": drive, "dt": dt}
    if drive == "slave":
        assert slave is not None and period is not None
        lo, hi = slave.tau_bounds
        content["slave"] = {
            "h1": slave.h1,
            "gamma_tau": slave.gamma_tau,
            "tau_hat0": slave.tau_hat0,
            "tau_min": lo,
            "tau_max": hi,
            "authority": bool(slave.authority),
            "xv_max": slave.xv_max,
        }
        content["period"] = period
    content = json.loads(json.dumps(content, allow_nan=False))  # plain floats, as read back
    env = {"format": PLANT_FORMAT, "format_version": PLANT_FORMAT_VERSION, "package_version": __version__}
    env.update(sha256=checksum(content), plant=content)
    return json.dumps(env, indent=1, allow_nan=False) + "\n"


def fmu_json(kind: str, model: str, clip_to_flow_range: bool | None = None, slave: str | None = None) -> str:
    """The text of ``resources/fmu.json``.

    Parameters
    ----------
    kind : str
        "controller" or "plant".
    model : str
        The model file's name in ``resources/``.
    clip_to_flow_range : bool, optional
        Controller only: the start value of its parameter of that name (M35).
    slave : str, optional
        Controller only: the plant file (drive ``slave``) of the slave inside the controller.

    Returns
    -------
    str
    """
    d: dict[str, Any] = {"kind": kind, "model": model}
    if clip_to_flow_range is not None:
        d["clip_to_flow_range"] = bool(clip_to_flow_range)
    if slave is not None:
        d["slave"] = slave
    return json.dumps(d, indent=1, sort_keys=True) + "\n"
