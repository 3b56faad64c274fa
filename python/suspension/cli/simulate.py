"""``suspension simulate``: one bump run of the hydraulic quarter car (suspension.simulation)."""

from __future__ import annotations

import argparse
import warnings
from typing import Any

from .. import defaults
from ..errors import LoopWarning
from . import exits
from .common import (
    PROG,
    Command,
    UsageError,
    add_common,
    add_master_options,
    add_sensor_options,
    master_for,
    nonneg_float,
    pos_float,
    pos_int,
    sensors_of,
    show_progress,
    stage,
    writable_file,
)
from .conventions import add_preview_options, add_run_length, add_speed_options, master_source, preview_of, speed_of

__all__ = ["COMMAND"]


def _road_options(p: argparse.ArgumentParser) -> None:
    """The seed's bump and the speed it is driven at."""
    p.add_argument(
        "--bump-height",
        dest="bump_height",
        type=pos_float,
        default=0.06,
        metavar="M",
        help="bump height [m] (seed: 0.06)",
    )
    p.add_argument(
        "--bump-length",
        dest="bump_length",
        type=pos_float,
        default=None,
        metavar="M",
        help="bump length [m] (seed: 1.5625 m, 8 Hz at 45 km/h); the speed sets how fast it is crossed",
    )
    p.add_argument(
        "--bump-frequency",
        dest="bump_frequency",
        type=pos_float,
        default=None,
        metavar="HZ",
        help="instead of --bump-length: the bump crossed in 1/f s at --speed [Hz]",
    )
    add_speed_options(p, "seed: 12.5 m/s = 45 km/h")
    p.add_argument(
        "--bump-start",
        dest="bump_start",
        type=nonneg_float,
        default=0.0,
        metavar="S",
        help="bump start [s] (default 0)",
    )


def _simulate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--controller",
        default="master-slave",
        choices=["master-slave", "passive", "closed-valve"],
        help="master-slave (gain --gain, delay --delay), passive (no actuator) or closed-valve "
        "(u = 0, the seed's open loop) (default: master-slave)",
    )
    add_master_options(p)
    p.add_argument(
        "--delay",
        type=nonneg_float,
        default=defaults.DELAY,
        metavar="S",
        help="input delay of the master [s], a multiple of --dt (seed: 0.005)",
    )
    p.add_argument("--ms", type=pos_float, default=None, metavar="KG", help="sprung mass [kg] (default 973)")
    p.add_argument("--mu", type=pos_float, default=None, metavar="KG", help="unsprung mass [kg] (default 114)")
    p.add_argument(
        "--valve-tau",
        dest="valve_tau",
        type=pos_float,
        default=defaults.VALVE_TAU,
        metavar="S",
        help="true valve time constant [s] (default 1/30)",
    )
    _road_options(p)
    add_run_length(p)
    p.add_argument(
        "--h1",
        type=pos_float,
        default=defaults.SLAVE_H1,
        metavar="PER_S",
        help="slave error decay rate [1/s] (default 200)",
    )
    p.add_argument(
        "--gamma-tau",
        dest="gamma_tau",
        type=nonneg_float,
        default=defaults.SLAVE_GAMMA_TAU,
        metavar="GAIN",
        help="slave adaptation gain [-] (default 0.05)",
    )
    p.add_argument("--decimate", type=pos_int, default=10, metavar="N", help="keep every n-th sample [-] (default 10)")
    p.add_argument(
        "--out",
        default=None,
        metavar="FILE",
        help="write the trajectory: .csv (t, states, u, force, tau_hat, body_acc) or .npz",
    )
    p.add_argument("--plot", default=None, metavar="FILE.png", help="write a PNG of the run")
    p.add_argument(
        "--monitor",
        action="store_true",
        help="with --sensors: the sensor-fault monitor; a fault opens the strut's bypass (docs/sensors.md sec. 10)",
    )
    add_preview_options(p)
    p.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="SIGNAL:KIND@T",
        help="with --sensors: a sensor fault (KIND stuck, dropout, spike or drift) from T s on; repeatable",
    )
    add_sensor_options(p)
    add_common(p)


def _write_trajectory(path: str, r: Any) -> None:
    """The trajectory as .csv (t, states, u, force, tau_hat, body_acc) or .npz, written whole or not at all."""
    import io

    import numpy as np

    from ..files import write_atomic

    buf = io.BytesIO()
    if path.endswith(".csv"):
        cols = np.column_stack([r.t, r.states, r.u, r.force, r.tau_hat, r.body_acc])
        np.savetxt(buf, cols, delimiter=",", header="t,x1,x2,x3,x4,x5,x6,u,force,tau_hat,body_acc", comments="")
    else:
        extra = {} if r.sensors is None else {"y": r.y, "u_master": r.u_master, "t_samples": r.t_samples}
        np.savez(
            buf,
            t=r.t,
            states=r.states,
            u=r.u,
            u_desired=r.u_desired,
            force=r.force,
            tau_hat=r.tau_hat,
            body_acc=r.body_acc,
            **extra,
        )
    write_atomic(path, lambda f: f.write(buf.getvalue()), "trajectory file")


#: What a metric is, when its name does not say it (printed after the value).
_NOTES = {
    "max_deflection_ratio": "of zmax",
    "max_tire_ratio": "of the static tire load, (ms + mu) g",
    "max_force_ratio": "of the force limit",
    "w0_floor_steps": "steps that started with the valve in its no-flow region, where w0 is floored; "
    "docs/model.md sec. 3",
}


def _metric_lines(m: Any, kept: int, decimate: int) -> list[str]:
    """The metrics of a run that stayed bounded, one "name = value unit" line each, 4 significant digits.

    A metric that does not apply to the controller (NaN) says so; ``samples`` counts the samples
    kept in the trajectory (``--out``, ``--plot``) beside the steps the metrics are taken over.
    """
    import math

    from ..units import unit_of

    out = []
    for k, v in m.as_dict().items():
        if k == "diverged_at":
            out.append(f"{k} = did not diverge")
            continue
        if k == "bypass_at" and math.isnan(v):
            out.append(f"{k} = n/a (the strut's bypass never opened)")
            continue
        if k == "samples":
            out.append(f"{k} = {kept} kept (one every {decimate} steps of {v}; the metrics are over every step)")
            continue
        if isinstance(v, float) and math.isnan(v):
            out.append(f"{k} = n/a (does not apply to this controller)")
            continue
        unit = unit_of(k)
        text = f"{v:d}" if isinstance(v, int) else f"{v:.4g}"
        note = _NOTES.get(k)
        out.append(f"{k} = {text}" + ("" if unit == "-" else f" {unit}") + (f" ({note})" if note else ""))
    return out


def _sensors_line(rig: Any, dt: float) -> str:
    """What a --sensors run measured: the signals, their noise and bias, the rate, the filter."""
    s = rig.sensors
    from ..sensors import SIGNALS

    sig = ", ".join(
        f"{n} (noise RMS {v:.3g} {SIGNALS[n][1]}" + (f", bias {b:.3g} {SIGNALS[n][1]})" if b else ")")
        for n, v, b in zip(s.signals, s.noise, s.bias)
    )
    steps = round(s.period / dt)
    return (
        f"sensors: {sig}; sampled and held at {s.rate:g} Hz (every {steps} steps of {dt:g} s); filter: the "
        f"steady-state Kalman filter on the nominal car, u = K x_hat, delay {rig.delay_samples} samples; "
        "the slave " + ("measures the piston velocity" if s.piston_velocity else "takes x_hat3 - x_hat4")
    )


def _sensors(args: argparse.Namespace, ctl: Any, delay: float) -> tuple[Any, bool]:
    """The RigController of --sensors/--rate (its filter on the nominal car), or None; and whether it warned.

    The sensor set is checked as the API checks one (``observer.loop_controller``): its loop
    over the nominal car and the seed's mass box, the decay check and the bump screen, before
    the run checks its own plant.
    """
    sensors = sensors_of(args, hasattr(ctl, "K"))
    if sensors is None:
        return None, False
    from ..observer import loop_controller
    from ..params import HydraulicActuator, QuarterCar, Uncertainty
    from ..rig import RigController

    rig = RigController.from_design(ctl.K, sensors, delay)
    car = QuarterCar()
    box = [(car.ms, car.mu), *Uncertainty().vertices(car)]
    checks: dict[str, Any] = dict(allow_unverified=args.allow_unverified, points=box, dt=args.dt, slave=ctl)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always", LoopWarning)
        rig = loop_controller(rig, ctl.K, delay, car, HydraulicActuator(), **checks)
    for w in seen:  # one line for the box; the run's own check of its plant then stays quiet
        warnings.warn(str(w.message), LoopWarning, stacklevel=2)
    return rig, bool(seen)


def _faults(args: argparse.Namespace) -> tuple[list[Any], Any]:
    """The SensorFaults of --fault and the FaultMonitor of --monitor (None without it)."""
    from ..faults import FaultMonitor, SensorFault

    if (args.fault or args.monitor) and args.sensors is None:
        raise ValueError("--fault and --monitor act on the sensors: give --sensors as well")
    faults = []
    for text in args.fault:
        head, at, t = text.partition("@")
        signal, colon, kind = head.partition(":")
        if not (colon and at):
            raise ValueError(f"--fault {text!r} must be SIGNAL:KIND@T, e.g. pressure:stuck@1.5")
        try:
            onset = float(t)
        except ValueError:
            raise ValueError(f"--fault {text!r}: the time {t!r} is not a number of seconds") from None
        faults.append(SensorFault(signal.strip(), kind.strip(), at=onset))
    return faults, FaultMonitor() if args.monitor else None


def _fault_lines(faults: list[Any], monitor: Any, fault: Any) -> list[str]:
    """What --fault and --monitor did: the faults injected, the fault found (or none)."""
    lines = ["faults: " + "; ".join(f"{f.signal} {f.kind} from {f.at:g} s" for f in faults)] if faults else []
    if monitor is not None:
        lines.append(
            "monitor: no fault found"
            if fault is None
            else f"monitor: {fault.signal} failed the {fault.test} test at t = {fault.time:.4g} s; "
            "the strut's bypass opened (the passive car from then on)"
        )
    return lines


def _simulate_run(args: argparse.Namespace) -> int:
    for f in (args.out, args.plot):
        if f:
            writable_file(f)
    if args.out and not args.out.endswith((".csv", ".npz")):
        raise UsageError(f"{PROG} simulate: error: --out must end in .csv or .npz, got {args.out!r}")
    import io

    from .. import roads
    from ..controllers import MasterSlave, Passive, ValveCommand
    from ..files import write_atomic
    from ..params import HydraulicActuator, QuarterCar
    from ..simulation import simulate

    car = QuarterCar()
    ctl: Passive | ValveCommand | MasterSlave
    master: Any = None
    say = stage(args)
    try:
        car = car.replace(ms=args.ms or car.ms, mu=args.mu or car.mu)
        act = HydraulicActuator(tau=args.valve_tau)
        if args.controller == "passive":
            ctl, delay = Passive(), 0.0
        elif args.controller == "closed-valve":
            ctl, delay = ValveCommand(0.0), 0.0
        else:
            delay = args.delay
            master = master_for(args, delay, say)
            ctl = MasterSlave(master, h1=args.h1, gamma_tau=args.gamma_tau)
        speed = speed_of(args)
        speed = defaults.BUMP_SPEED_KMH * defaults.KMH if speed is None else speed
        road = roads.bump(args.bump_height, args.bump_frequency, speed, args.bump_start, length=args.bump_length)
        preview = preview_of(args, ctl)
        sensors, warned = _sensors(args, ctl, delay)
        faults, monitor = _faults(args)
        say(f"simulating {args.controller} for {args.t_end:g} s at dt {args.dt:g} s, delay {delay * 1e3:g} ms")
        with warnings.catch_warnings():
            if warned:  # said once for the box by _sensors
                warnings.simplefilter("ignore", LoopWarning)
            run: dict[str, Any] = dict(t_end=args.t_end, dt=args.dt, delay=delay, decimate=args.decimate)
            run.update(sensors=sensors, allow_unverified=args.allow_unverified, faults=faults, monitor=monitor)
            run.update(preview=preview)
            r = simulate(car, act, ctl, road, progress=show_progress(args), **run)
    except ValueError as e:
        raise UsageError(f"{PROG} simulate: error: {e}") from None
    print(
        f"controller: {args.controller}" + ("" if master is None else f", master: {master_source(args, delay, master)}")
    )
    if sensors is not None:
        print(_sensors_line(sensors, args.dt))
    if preview is not None:
        print(
            f"preview: {preview.time:g} s ahead at {1 / preview.period:g} Hz, {preview.taps} gains "
            f"(analysis.preview_feedforward, {preview.design_road.road_class} {preview.design_road.speed:g} m/s), "
            f"noise {preview.noise * 1e3:g} mm, speed error {preview.speed_error:+g}"
        )
    for line in _fault_lines(faults, monitor, r.fault):
        print(line)
    print(
        f"road: {road.height * 1e3:g} mm bump, {road.length:.4g} m long, at {road.speed:.4g} m/s "
        f"({road.speed / defaults.KMH:.4g} km/h); delay {delay * 1e3:g} ms; {args.t_end:g} s at dt {args.dt:g} s"
    )
    if r.diverged:
        print(
            f"diverged at t = {r.diverged_at:.4g} s: the closed loop is unstable, its state left every bound "
            "(no metrics are printed; --out and --plot keep the trajectory up to then)"
        )
    else:
        for line in _metric_lines(r.metrics, kept=int(r.t.size), decimate=args.decimate):
            print(line)
    if args.out:
        _write_trajectory(args.out, r)
        say(f"wrote {args.out}")
    if args.plot:
        buf = io.BytesIO()
        r.plot().savefig(buf, format="png", dpi=110, bbox_inches="tight")
        write_atomic(args.plot, lambda f: f.write(buf.getvalue()), "plot")
        say(f"wrote {args.plot}")
    return exits.FAILED if r.diverged else exits.OK


COMMAND = Command(
    "simulate",
    "one bump run of the hydraulic quarter car",
    _simulate_args,
    _simulate_run,
    "One closed-loop run over the seed's isolated bump (suspension.simulation).",
)
