"""``suspension export``: the controller and the plant as FMI 2.0 FMUs, or the C library (docs/fmi.md)."""

from __future__ import annotations

import argparse
from typing import Any

from .. import defaults
from . import exits
from .common import PROG, Command, UsageError, add_common, pos_float, stage

__all__ = ["COMMAND"]


def _export_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "what",
        choices=("controller", "plant", "library"),
        help="controller: controller.fmu (the observer-based master); plant: plant.fmu (the quarter car with "
        "the actuator); library: libsuspension.so and suspension.h into the --out directory",
    )
    p.add_argument("--out", required=True, metavar="PATH", help="the .fmu file, or the directory of the library")
    p.add_argument(
        "--design",
        default="comfort",
        metavar="FILE.json",
        help="controller: a design file ('suspension design --out'), or 'comfort' for the shipped comfort design "
        "(default)",
    )
    p.add_argument(
        "--rig",
        default=None,
        metavar="FILE.json",
        help="controller: a rig controller file (RigController.save) instead of --design and --sensors",
    )
    p.add_argument(
        "--sensors",
        default=None,
        metavar="LIST",
        help="controller: the sensors, comma-separated from deflection, body_acc, wheel_acc, pressure, spool "
        "(default deflection,body_acc,wheel_acc,pressure)",
    )
    p.add_argument("--rate", type=pos_float, default=None, metavar="HZ", help="controller: sample rate [Hz] (1000)")
    p.add_argument(
        "--no-clip",
        dest="clip",
        action="store_false",
        help="controller: start with clip_to_flow_range off (the held demand is not clipped to the valve's range)",
    )
    p.add_argument(
        "--slave",
        action="store_true",
        help="controller: the adaptive slave inside (steps at --dt, reads the valve's spool, pressure and piston "
        "velocity, gives the valve command; for a plant driven by the valve input)",
    )
    p.add_argument(
        "--drive",
        choices=("slave", "valve", "passive"),
        default="slave",
        help="plant: what drives the valve (default slave: the adaptive slave tracks the demand)",
    )
    p.add_argument(
        "--dt", type=pos_float, default=defaults.DT, metavar="S", help="plant: internal RK4 step; --slave: its step [s]"
    )
    p.add_argument(
        "--period",
        type=pos_float,
        default=1.0 / defaults.SENSOR_RATE,
        metavar="S",
        help="plant with the slave: the master's sample period [s] (default 0.001)",
    )
    add_common(p)


def _export_run(args: argparse.Namespace) -> int:
    from ..fmi import export_controller, export_library, export_plant

    say = stage(args)
    if args.what != "controller" and (args.rig or args.sensors or args.rate or args.slave):
        raise UsageError(
            f"{PROG} export {args.what}: error: --rig, --sensors, --rate and --slave apply to the controller"
        )
    if args.what == "library":
        lib, hdr = export_library(args.out)
        print(f"wrote {lib} and {hdr}")
        return exits.OK
    if args.what == "plant":
        path = export_plant(args.out, drive=args.drive, dt=args.dt, period=args.period)
        print(f"wrote {path}")
        return exits.OK
    controller: Any
    if args.rig is not None:
        from ..rig import load_rig

        if args.sensors or args.rate:
            raise UsageError(f"{PROG} export controller: error: --rig has its own sensors; drop --sensors/--rate")
        controller = load_rig(args.rig)
        sensors = None
    else:
        from ..sensors import DEFAULT_SIGNALS, Sensors
        from ..synthesis import COMFORT_FILE, load_design

        controller = load_design(COMFORT_FILE if args.design == "comfort" else args.design)
        names = DEFAULT_SIGNALS if args.sensors is None else tuple(s for s in args.sensors.split(",") if s)
        sensors = Sensors(names, rate=args.rate or defaults.SENSOR_RATE)
        say(f"designing the filter of {', '.join(names)} over the mass box")
    slave = None
    if args.slave:
        from ..controllers import MasterSlave

        # a design's own slave law (authority-aware for a tuned one); a rig file's: the authority-aware law
        slave = MasterSlave(controller) if sensors is not None else MasterSlave(controller.K, authority=True)
    path = export_controller(
        controller, args.out, sensors=sensors, clip_to_flow_range=args.clip, slave=slave, dt=args.dt
    )
    print(f"wrote {path}")
    return exits.OK


COMMAND = Command(
    "export",
    "export the controller or the plant as an FMI 2.0 FMU, or the C library",
    _export_args,
    _export_run,
    "FMI 2.0 co-simulation FMUs (controller.fmu, plant.fmu) and the C library for vehicle simulators and test "
    "rigs (docs/fmi.md).",
)
