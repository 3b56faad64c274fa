"""Export the controller and the plant as FMI 2.0 co-simulation FMUs, and the C library (docs/fmi.md).

An FMU is a zip: ``modelDescription.xml``, ``binaries/linux64/<id>.so`` (the core built without
Python, shipped in the wheel: no Rust toolchain is needed to export) and ``resources/`` with the
model file and ``fmu.json``. The binary checks the model file's checksum and the GUID when it is
instantiated (rust/fmi2.rs).
"""

from __future__ import annotations

import os
import shutil
import zipfile
from importlib import resources as _res
from pathlib import Path
from typing import Any

from .. import _core, defaults
from ..controllers import SEED_K, MasterSlave
from ..files import check_output_dir, check_output_file, write_atomic
from ..params import HydraulicActuator, QuarterCar
from ..rig import RigController
from ..sensors import Sensors
from ..validation import check_positive
from .description import model_description
from .files import DRIVES, fmu_json, plant_json

__all__ = ["export_controller", "export_plant", "export_library", "library_path", "header_path", "BINARY"]

#: The C library and FMU binary in the package (built by build.rs into the wheel).
BINARY = "libsuspension-linux64.bin"
#: The C header in the package.
HEADER = "suspension.h"
#: The model identifiers: the binaries' names inside the FMUs.
CONTROLLER_ID = "suspension_controller"
PLANT_ID = "suspension_plant"


def library_path() -> Path:
    """The C library and FMU binary shipped with the package (linux x86-64).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    FileNotFoundError
        If this installation has no binary (a build with ``SUSPENSION_NO_CLIB`` set, or a
        source checkout without ``pip install .``).
    """
    p = Path(str(_res.files(__package__).joinpath(BINARY)))
    if not p.is_file():
        raise FileNotFoundError(
            f"the C library {BINARY} is not in this installation ({p.parent}): install the package with "
            "`pip install .` from a checkout (its build makes it), not with SUSPENSION_NO_CLIB set"
        )
    return p


def header_path() -> Path:
    """The C header of the library (``suspension.h``).

    Returns
    -------
    pathlib.Path
    """
    return Path(str(_res.files(__package__).joinpath(HEADER)))


def _write_fmu(
    out: Any,
    model_id: str,
    model_name: str,
    fmu_text: str,
    files: dict[str, str],
    description: str,
    step: float,
    stop: float,
    annotations: dict[str, str],
) -> Path:
    path = check_output_file(out, "FMU")
    if not str(path).endswith(".fmu"):
        raise ValueError(f"out must name a .fmu file, got {out!r}")
    binary = library_path()
    guid, variables = _core.fmu_description(fmu_text, files)
    xml = model_description(
        model_name=model_name,
        model_identifier=model_id,
        guid=guid,
        description=description,
        variables=variables,
        step_size=step,
        stop_time=stop,
        annotations={"sha256": guid, **annotations},
    )

    def write(f: Any) -> None:
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", xml)
            z.write(binary, f"binaries/linux64/{model_id}.so")
            z.writestr("resources/fmu.json", fmu_text)
            for name, text in files.items():
                z.writestr(f"resources/{name}", text)

    write_atomic(path, write, "FMU")
    return Path(path)


def _certificate(design: Any, rig: RigController) -> tuple[str, dict[str, str]]:
    """What the description says of the certificate, and the annotations' facts."""
    notes = {
        "signals": ",".join(rig.sensors.signals),
        "rate_hz": repr(rig.sensors.rate),
        "delay_s": repr(rig.delay),
        "gain_K": ",".join(repr(float(k)) for k in rig.K),
    }
    if design is None:
        return "no certificate recorded (a RigController built from a gain)", notes
    notes.update(
        gamma=repr(float(design.gamma)),
        certificate=str(bool(design.certificate)),
        mass_box=repr(tuple(design.vertices)),
        method=str(design.method),
    )
    if design.verification is not None:
        notes["verification"] = design.verification.summary()
    if not design.certificate:
        return "design NOT certified (tuned or unverified)", notes
    return (
        f"H-inf level gamma = {float(design.gamma):.6g} certified for delays up to {design.delay * 1e3:g} ms "
        f"over the mass box {tuple(design.vertices)}",
        notes,
    )


def export_controller(
    controller: Any,
    out: Any,
    *,
    sensors: Sensors | None = None,
    clip_to_flow_range: bool = True,
    slave: MasterSlave | None = None,
    dt: float = defaults.DT,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
) -> Path:
    """Write the observer-based master (and, optionally, the slave) as ``controller.fmu`` (FMI 2.0).

    Parameters
    ----------
    controller : RigController or MasterDesign
        The controller, or a design whose controller ``RigController.from_design(design, sensors,
        car=car, actuator=actuator)`` makes (the filter chosen over the mass box).
    out : str or os.PathLike
        The ``.fmu`` file (written atomically).
    sensors : Sensors, optional
        With a design: the sensor set (default ``Sensors()``). Its ``piston_velocity`` must be
        True: the slave measures the piston velocity (docs/fmi.md sec. 2).
    clip_to_flow_range : bool
        Start value of the FMU's parameter of that name: the held demand is clipped to the
        valve's flow range (M35), as the loop with the authority-aware slave does.
    slave : MasterSlave, optional
        The adaptive slave inside the controller (rust/valve_loop.rs): the FMU then steps at dt,
        takes the slave's spool, pressure and piston velocity and gives the valve command, for a
        host whose plant takes the valve input. None: the master alone, whose demand the plant's
        slave tracks (``export_plant(drive="slave")``).
    dt : float
        With the slave: its step [s]; the controller period must be a whole number of it.
    car, actuator : QuarterCar, HydraulicActuator
        With a design: the nominal plant of the filter; with the slave: its actuator.

    Returns
    -------
    pathlib.Path
        The FMU.

    Raises
    ------
    ValueError
        For a controller that is neither, sensors given with a RigController, sensors without
        the piston velocity, a period that is not a whole number of dt, or an output path that
        cannot be written.
    FileNotFoundError
        If the installation has no binary (:func:`library_path`).
    """
    if isinstance(controller, RigController):
        if sensors is not None:
            raise ValueError("sensors: a RigController has its own; give sensors only with a design")
        rig = controller
    elif hasattr(controller, "K") and hasattr(controller, "gamma"):
        rig = RigController.from_design(
            controller, Sensors() if sensors is None else sensors, car=car, actuator=actuator
        )
    else:
        raise ValueError(f"controller must be a RigController or a MasterDesign, got {type(controller).__name__}")
    if not rig.sensors.piston_velocity:
        raise ValueError(
            "sensors.piston_velocity must be True for an FMU: the slave measures the piston velocity "
            "(docs/fmi.md sec. 2)"
        )
    if not isinstance(clip_to_flow_range, bool):
        raise ValueError(f"clip_to_flow_range must be True or False, got {clip_to_flow_range!r}")
    if slave is not None and not isinstance(slave, MasterSlave):
        raise ValueError(f"slave must be a MasterSlave, got {type(slave).__name__}")
    files = {"rig.json": rig.to_json() + "\n"}
    if slave is not None:
        check_positive("dt", dt)
        files["slave.json"] = plant_json(car, actuator, "slave", slave, dt, rig.sensors.period)
    fmu_text = fmu_json("controller", "rig.json", clip_to_flow_range, "slave.json" if slave is not None else None)
    design = controller if not isinstance(controller, RigController) else None
    cert, notes = _certificate(design, rig)
    inside = "; with the adaptive slave (M10-M14) inside at dt = %g s" % dt if slave is not None else ""
    desc = (
        f"suspension observer-based master (Kalman filter M25, u = K x_hat M28, delay {rig.delay * 1e3:g} ms) "
        f"on {', '.join(rig.sensors.signals)} at {rig.sensors.rate:g} Hz{inside}; {cert}."
    )
    step = dt if slave is not None else rig.sensors.period
    return _write_fmu(out, CONTROLLER_ID, "suspension controller", fmu_text, files, desc, step, 10.0, notes)


def export_plant(
    out: Any,
    *,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    drive: str = "slave",
    slave: MasterSlave | None = None,
    dt: float = defaults.DT,
    period: float = 1.0 / defaults.SENSOR_RATE,
) -> Path:
    """Write the quarter car with the hydraulic actuator as ``plant.fmu`` (FMI 2.0 co-simulation).

    Parameters
    ----------
    out : str or os.PathLike
        The ``.fmu`` file (written atomically).
    car, actuator : QuarterCar, HydraulicActuator
        The plant; their values are the FMU's parameters' start values.
    drive : {"slave", "valve", "passive"}
        What drives the valve: the adaptive slave tracking the inputs ``demand``,
        ``demand_next`` (M33), the input ``valve_command``, or nothing (the passive car).
    slave : MasterSlave, optional
        With ``drive="slave"``: the slave's parameters (its K is not used). Default
        ``MasterSlave(SEED_K, authority=True)``: the seed's slave, authority-aware as in the tuned designs.
    dt : float
        Internal RK4 step [s] (a parameter of the FMU).
    period : float
        With ``drive="slave"``: the master's sample period h [s], a whole number of dt.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        Naming the bad argument.
    FileNotFoundError
        If the installation has no binary (:func:`library_path`).
    """
    if drive not in DRIVES:
        raise ValueError(f"drive must be one of {DRIVES}, got {drive!r}")
    if not isinstance(car, QuarterCar) or not isinstance(actuator, HydraulicActuator):
        raise ValueError("car and actuator must be a QuarterCar and a HydraulicActuator")
    check_positive("dt", dt)
    check_positive("period", period)
    if drive == "slave" and slave is None:
        slave = MasterSlave(SEED_K, authority=True)
    if slave is not None and not isinstance(slave, MasterSlave):
        raise ValueError(f"slave must be a MasterSlave, got {type(slave).__name__}")
    text = plant_json(
        car, actuator, drive, slave if drive == "slave" else None, dt, period if drive == "slave" else None
    )
    fmu_text = fmu_json("plant", "plant.json")
    desc = (
        f"suspension quarter car with the electro-hydraulic actuator (docs/model.md M1-M6), RK4 at dt = {dt:g} s; "
        f"valve driven by {'the adaptive slave (M10-M14)' if drive == 'slave' else drive}."
    )
    step = period if drive == "slave" else dt
    return _write_fmu(
        out, PLANT_ID, "suspension plant", fmu_text, {"plant.json": text}, desc, step, 10.0, {"drive": drive}
    )


def export_library(out_dir: Any) -> tuple[Path, Path]:
    """Copy the C library and its header into a directory (``libsuspension.so``, ``suspension.h``).

    Parameters
    ----------
    out_dir : str or os.PathLike
        The directory (made if missing).

    Returns
    -------
    (pathlib.Path, pathlib.Path)
        The library and the header.
    """
    d = Path(check_output_dir(out_dir, "library directory"))
    lib, hdr = d / "libsuspension.so", d / HEADER
    shutil.copyfile(library_path(), lib)
    os.chmod(lib, 0o755)
    shutil.copyfile(header_path(), hdr)
    return lib, hdr
