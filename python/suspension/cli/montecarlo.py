"""``suspension montecarlo``: Monte-Carlo robustness runs (suspension.montecarlo, docs/montecarlo.md)."""

from __future__ import annotations

import argparse
import logging
import math
import re
from typing import Any

from .. import defaults
from . import exits
from .common import (
    PROG,
    Command,
    UsageError,
    add_common,
    add_master_options,
    add_sensor_options,
    master_for,
    need_module,
    nonneg_float,
    nonneg_int,
    pos_float,
    pos_int,
    sensors_of,
    show_progress,
    stage,
    writable_dir,
    writable_file,
)
from .conventions import (
    add_mass_box,
    add_preview_options,
    add_run_length,
    add_speed_options,
    master_source,
    preview_of,
    speed_of,
)

__all__ = ["COMMAND", "DASK_TIMEOUT", "dask_address"]

#: How long ``--dask`` waits for the scheduler to answer, unless ``--dask-timeout`` [s].
DASK_TIMEOUT = 10.0
#: A scheduler address: an optional protocol, a host (name, IPv4 or [IPv6]) and a port.
_ADDRESS = re.compile(r"(?:(?:tcp|tls|ws|wss|ucx)://)?(?:[A-Za-z0-9_.-]+|\[[0-9A-Fa-f:.]+\]):(?P<port>[0-9]{1,5})")


def _run_options(p: argparse.ArgumentParser) -> None:
    """What every run is: its controller, road and delay."""
    p.add_argument("--n", type=pos_int, default=1000, metavar="N", help="number of runs (default 1000)")
    p.add_argument(
        "--controller",
        default="master-slave",
        choices=["master-slave", "passive", "closed-valve"],
        help="controller of every run (default: master-slave with --gain)",
    )
    add_master_options(p)
    p.add_argument(
        "--road",
        default="bump",
        metavar="ROAD",
        help="bump (the seed's 60 mm, 8 Hz bump), flat, or iso8608:<A..H> (default bump)",
    )
    add_speed_options(p, "default 20 on an ISO 8608 road, the seed's 12.5 = 45 km/h over the bump")
    p.add_argument(
        "--delay",
        type=nonneg_float,
        default=defaults.DELAY,
        metavar="S",
        help="input delay of every run [s], a multiple of --dt (seed: 0.005, as simulate and design)",
    )
    p.add_argument(
        "--delay-max",
        dest="delay_max",
        type=nonneg_float,
        default=None,
        metavar="S",
        help="instead of --delay: delays uniform on the multiples of --delay-step in [0, S]",
    )
    p.add_argument(
        "--delay-step",
        dest="delay_step",
        type=pos_float,
        default=1e-3,
        metavar="S",
        help="grid of sampled delays [s] (default 0.001)",
    )


def _sample_options(p: argparse.ArgumentParser) -> None:
    """What varies between runs, and how it is sampled."""
    add_mass_box(p)
    p.add_argument(
        "--tau-spread",
        dest="tau_spread",
        type=nonneg_float,
        default=0.0,
        metavar="FRAC",
        help="true valve time constant uniform in (1 +- FRAC)/30 s (default 0: nominal)",
    )
    p.add_argument("--method", default="random", choices=["random", "lhs", "sobol"], help="sampler (default random)")
    p.add_argument("--seed", type=nonneg_int, default=0, help="seed of the sampler and of the random roads (default 0)")


def _execution_options(p: argparse.ArgumentParser) -> None:
    """Run length, chunks, threads, executors and outputs."""
    add_run_length(p)
    p.add_argument(
        "--chunk-size",
        dest="chunk_size",
        type=pos_int,
        default=1000,
        metavar="N",
        help="runs per chunk (one file, one task) (default 1000)",
    )
    p.add_argument("--threads", type=pos_int, default=None, metavar="N", help="core threads (default: all cores)")
    p.add_argument(
        "--out",
        default=None,
        metavar="DIR",
        help="results directory: manifest.json, inputs.npz, one file per finished chunk",
    )
    p.add_argument("--resume", action="store_true", help="continue the run in --out, computing only missing chunks")
    p.add_argument(
        "--dask",
        default=None,
        metavar="ADDRESS",
        help="run the chunks on a dask.distributed scheduler: tcp://HOST:PORT, tls://HOST:PORT or HOST:PORT",
    )
    p.add_argument(
        "--dask-timeout",
        type=pos_float,
        default=DASK_TIMEOUT,
        metavar="S",
        help=f"seconds to wait for the --dask scheduler to answer [s] (default {DASK_TIMEOUT:g})",
    )
    p.add_argument("--csv", default=None, metavar="FILE", help="also write one row per run to a CSV file")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="write histograms and scatter plots")
    add_sensor_options(p)
    p.add_argument(
        "--monitor",
        action="store_true",
        help="with --sensors: the sensor-fault monitor in every run; a fault opens the strut's bypass "
        "(docs/sensors.md sec. 10; the runs then take the scalar loop)",
    )


def _montecarlo_args(p: argparse.ArgumentParser) -> None:
    _run_options(p)
    add_preview_options(p)
    _sample_options(p)
    _execution_options(p)
    add_common(p)


def _check_outputs(args: argparse.Namespace) -> None:
    """Every output path and optional dependency, before any run starts."""
    if args.resume and not args.out:
        raise UsageError(f"{PROG} montecarlo: error: --resume needs --out DIR (the results directory to continue)")
    if args.out:
        writable_dir(args.out)
    if args.csv:
        need_module("pandas", "--csv", "pandas")
        writable_file(args.csv)
    if args.plot:
        writable_file(args.plot)
    if args.dask is not None:
        dask_address(args.dask)
        need_module("distributed", "--dask", "dask")


def dask_address(text: str) -> str:
    """A --dask scheduler address, PROTOCOL://HOST:PORT or HOST:PORT with a port 1-65535, checked.

    Parameters
    ----------
    text : str
        The option's text.

    Returns
    -------
    str
        The address, stripped.

    Raises
    ------
    UsageError
        If it is not such an address (an empty text, no port, a port out of range, another
        protocol): refused before anything connects.
    """
    m = _ADDRESS.fullmatch(text.strip())
    port = int(m.group("port")) if m else 0
    if not m or not 1 <= port <= 65535:
        raise UsageError(
            f"{PROG} montecarlo: error: --dask {text!r} is not a scheduler address: expected tcp://HOST:PORT, "
            "tls://HOST:PORT or HOST:PORT with a port from 1 to 65535 (e.g. tcp://127.0.0.1:8786)"
        )
    return text.strip()


def _delays(args: argparse.Namespace) -> Any:
    """The delay of every run, or the grid they are drawn from (--delay-max, --delay-step), checked."""
    from ..montecarlo import Choice

    if args.delay_max is None:
        return float(args.delay)
    n_step = args.delay_step / args.dt
    if abs(n_step - round(n_step)) > 1e-9 * max(round(n_step), 1):
        raise UsageError(
            f"{PROG} montecarlo: error: --delay-step {args.delay_step:g} must be a whole multiple of --dt {args.dt:g}"
        )
    if args.delay_max >= args.t_end:
        raise UsageError(
            f"{PROG} montecarlo: error: --delay-max {args.delay_max:g} s must be shorter than the run, "
            f"--t-end {args.t_end:g} s"
        )
    k = int(math.floor(args.delay_max / args.delay_step + 1e-9))
    return Choice([i * round(n_step) * args.dt for i in range(k + 1)])


def _preview(args: argparse.Namespace, ctl: Any) -> Any:
    try:
        return preview_of(args, ctl)
    except ValueError as e:
        raise UsageError(f"{PROG} montecarlo: error: {e}") from None


def _montecarlo_run(args: argparse.Namespace) -> int:
    import io

    from .. import roads
    from ..files import write_atomic
    from ..montecarlo import Uniform, monte_carlo, sample
    from ..params import QuarterCar, Uncertainty

    _check_outputs(args)
    say = stage(args)
    car = QuarterCar()
    unc = Uncertainty(args.ms_uncertainty, args.mu_uncertainty)
    unc.vertices(car)
    dists: dict[str, Any] = {
        "ms": Uniform(car.ms - unc.ms, car.ms + unc.ms),
        "mu": Uniform(car.mu - unc.mu, car.mu + unc.mu),
    }
    if args.tau_spread:
        dists["tau"] = Uniform((1 - args.tau_spread) * defaults.VALVE_TAU, (1 + args.tau_spread) * defaults.VALVE_TAU)
    if args.controller == "master-slave":
        dists["delay"] = _delays(args)
    road = roads.from_string(args.road)
    speed = speed_of(args)
    if isinstance(road, roads.Iso8608):
        road = roads.Iso8608(road.road_class, 20.0 if speed is None else speed, cutoff=road.cutoff)
    elif isinstance(road, roads.Bump) and speed is not None:
        road = road.at_speed(speed)
    elif speed is not None:
        raise UsageError(
            f"{PROG} montecarlo: error: --speed is used by a bump or an ISO 8608 road, not by {args.road!r}"
        )
    ctl: Any = {"passive": "passive", "closed-valve": "closed_valve"}.get(args.controller)
    master_line = f"controller: {args.controller}"
    if args.controller == "master-slave":
        d_master = args.delay if args.delay_max is None else args.delay_max
        ctl = master_for(args, d_master, say)
        master_line += f", master: {master_source(args, d_master, ctl)}"
    samples = sample(args.n, dists, method=args.method, seed=args.seed)
    sensors = sensors_of(args, args.controller == "master-slave")
    preview = _preview(args, ctl)
    monitor = _monitor(args, sensors)
    executor = _dask_client(args) if args.dask else None
    say(f"{args.n} runs of {args.t_end:g} s at dt {args.dt:g} s on {args.road}, chunks of {args.chunk_size}")
    r = monte_carlo(
        ctl,
        samples,
        road=road,
        car=car,
        t_end=args.t_end,
        dt=args.dt,
        seed=args.seed,
        chunk_size=args.chunk_size,
        out=args.out,
        resume=args.resume,
        executor=executor,
        threads=args.threads,
        progress=show_progress(args),
        sensors=sensors,
        allow_unverified=args.allow_unverified,
        monitor=monitor,
        preview=preview,
    )
    print(master_line)
    if preview is not None:
        print(f"preview: {preview.time:g} s ahead at {1 / preview.period:g} Hz, {preview.taps} gains")
    summary = r.summary()
    print(summary)
    if args.monitor:
        print(_monitor_line(r))
    if args.csv:
        text = r.to_pandas().to_csv(index=False).encode()
        write_atomic(args.csv, lambda f: f.write(text), "CSV file")
        say(f"wrote {args.csv}")
    if args.plot:
        buf = io.BytesIO()
        r.plot().savefig(buf, format="png", dpi=100)
        write_atomic(args.plot, lambda f: f.write(buf.getvalue()), "plot")
        say(f"wrote {args.plot}")
    return _status(r, summary)


def _monitor(args: argparse.Namespace, sensors: Any) -> Any:
    """The FaultMonitor of --monitor (None without it); it needs --sensors."""
    if not args.monitor:
        return None
    if sensors is None:
        raise ValueError("--monitor acts on the sensors: give --sensors as well")
    from ..faults import FaultMonitor

    return FaultMonitor()


def _monitor_line(r: Any) -> str:
    """How many runs opened the bypass, and the first time one did."""
    k = int(r.bypassed.sum())
    first = min((t for t in r.metrics["bypass_at"].tolist() if not math.isnan(t)), default=math.nan)
    return f"monitor: {k} of {r.n} runs opened the strut's bypass (a sensor fault found)" + (
        f", the first at t = {first:.4g} s" if k else ""
    )


def _dask_client(args: argparse.Namespace) -> Any:
    """The Dask client of --dask, or a UsageError naming the address and the timeout."""
    from distributed import Client

    _quiet_distributed()
    try:
        client = Client(args.dask, timeout=args.dask_timeout)
    except (OSError, TimeoutError) as e:
        raise UsageError(
            f"{PROG} montecarlo: error: no Dask scheduler answered at --dask {args.dask} within "
            f"--dask-timeout {args.dask_timeout:g} s ({type(e).__name__})"
        ) from None
    _quiet_distributed()  # the client's own loggers exist now
    return client


def _quiet_distributed() -> None:
    # Our one line, not its tracebacks: distributed's config gives its child loggers
    # (distributed.client, ...) their own levels, so each one is set, not only the parent.
    for name in ["distributed", *logging.root.manager.loggerDict]:
        if name == "distributed" or name.startswith("distributed."):
            logging.getLogger(name).setLevel(logging.CRITICAL + 1)


def _status(r: Any, summary: Any) -> int:
    """Exit status 3 if some runs diverged or exceeded a limit of the summary (a line says which), else 0.

    A diverged run counts once, as diverged, not again under every limit it then exceeds.
    """
    k = int(r.diverged.sum())
    lines = [f"{k} of {r.n} runs diverged"] if k else []
    for name, c in summary.constraints.items():
        if name != "diverged" and c["violations"] > k:
            lines.append(f"{c['violations'] - k} of {r.n} runs exceeded a limit: {name}")
    if not lines:
        return exits.OK
    for line in lines:
        print(line)
    print(f"the Monte Carlo failed its limits: exit status {exits.FAILED}")
    return exits.FAILED


COMMAND = Command(
    "montecarlo",
    "Monte-Carlo robustness runs over masses, valve constants, delays and roads",
    _montecarlo_args,
    _montecarlo_run,
    "Runs --n closed-loop simulations in the compiled core (parallel, chunked, resumable with --out/--resume, "
    "optionally on Dask) and prints violation probabilities with confidence intervals (docs/montecarlo.md).",
)
