"""``suspension simulate``: one bump run of the hydraulic quarter car (suspension.simulation)."""

from __future__ import annotations

import argparse
from typing import Any

from .. import defaults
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
        help="instead of --bump-length: the bump crossed in 1/f s at --speed-kmh [Hz]",
    )
    p.add_argument(
        "--speed-kmh",
        dest="speed_kmh",
        type=pos_float,
        default=45.0,
        metavar="KMH",
        help="vehicle speed [km/h] (seed: 45)",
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
    p.add_argument("--t-end", dest="t_end", type=pos_float, default=3.0, metavar="S", help="run length [s] (default 3)")
    p.add_argument("--dt", type=pos_float, default=1e-4, metavar="S", help="integration step [s] (default 1e-4)")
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


def _sensors(args: argparse.Namespace, ctl: Any, delay: float) -> Any:
    """The RigController of --sensors/--rate (its filter on the nominal car), or None."""
    sensors = sensors_of(args, hasattr(ctl, "K"))
    if sensors is None:
        return None
    from ..rig import RigController

    return RigController.from_design(ctl.K, sensors, delay)


def _simulate_run(args: argparse.Namespace) -> int:
    for f in (args.out, args.plot):
        if f:
            writable_file(f)
    if args.out and not args.out.endswith((".csv", ".npz")):
        raise UsageError(f"{PROG} simulate: error: --out must end in .csv or .npz, got {args.out!r}")
    import io

    import numpy as np

    from .. import roads
    from ..controllers import MasterSlave, Passive, ValveCommand
    from ..files import write_atomic
    from ..params import HydraulicActuator, QuarterCar
    from ..simulation import simulate

    car = QuarterCar()
    ctl: Passive | ValveCommand | MasterSlave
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
            ctl = MasterSlave(master_for(args, delay, say), h1=args.h1, gamma_tau=args.gamma_tau)
        road = roads.bump(args.bump_height, args.bump_frequency, args.speed_kmh * defaults.KMH, length=args.bump_length)
        sensors = _sensors(args, ctl, delay)
        say(f"simulating {args.controller} for {args.t_end:g} s at dt {args.dt:g} s, delay {delay * 1e3:g} ms")
        r = simulate(
            car,
            act,
            ctl,
            road,
            t_end=args.t_end,
            dt=args.dt,
            delay=delay,
            decimate=args.decimate,
            progress=show_progress(args),
            sensors=sensors,
            allow_unverified=args.allow_unverified,
        )
    except ValueError as e:
        raise UsageError(f"{PROG} simulate: error: {e}") from None
    if r.diverged:
        print(
            f"diverged at t = {r.diverged_at:.4g} s: the closed loop is unstable, its state left every bound "
            "(no metrics are printed; --out and --plot keep the trajectory up to then)"
        )
    else:
        for k, v in r.metrics.as_dict().items():
            print(f"{k} = {v}")
    if args.out:
        _write_trajectory(args.out, r)
        say(f"wrote {args.out}")
    if args.plot:
        buf = io.BytesIO()
        ax = r.plot()
        np.atleast_1d(ax).ravel()[0].figure.savefig(buf, format="png", dpi=110, bbox_inches="tight")
        write_atomic(args.plot, lambda f: f.write(buf.getvalue()), "plot")
        say(f"wrote {args.plot}")
    return 0


COMMAND = Command(
    "simulate",
    "one bump run of the hydraulic quarter car",
    _simulate_args,
    _simulate_run,
    "One closed-loop run over the seed's isolated bump (suspension.simulation).",
)
