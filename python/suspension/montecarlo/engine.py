"""The Monte-Carlo engine: chunks of runs through the compiled core, locally or on an executor.

Run ``i`` (the global row index) draws its ISO 8608 road from
``run_seed(seed, i)`` (rust/iso8608.rs), so a result does not depend on the
chunk size, the thread count, the executor or on resuming.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import _core, defaults
from ..controllers import MasterSlave, Passive, ValveCommand
from ..errors import ExecutorLostError
from ..faults import FaultMonitor, SensorFault
from ..params import HydraulicActuator, QuarterCar
from ..progress import show_bar
from ..roads import ISO8608_CLASSES, Bump, Iso8608, Profile, Road, from_string
from ..stepping import check_step, steps_of
from ..validation import check_int, check_nonnegative, check_positive
from .config import actuator_list, car_list, config_hash, controller_of, full_inputs, resolve_limits
from .executors import run_todo
from .loops import preview_args, sensing
from .results import METRICS, MonteCarloResult
from .sampling import check_n, mass_box, table
from .store import FORMAT, FORMAT_VERSION, Store

__all__ = ["monte_carlo", "run_chunk", "MAX_BATCH_STEPS"]

#: Most steps one Monte-Carlo run may take (rust/limits.rs).
MAX_BATCH_STEPS: int = _core.MAX_BATCH_STEPS

_CONTROLLER = {
    "passive": _core.ControllerKind.PASSIVE,
    "closed_valve": _core.ControllerKind.CLOSED_VALVE,
    "master_slave": _core.ControllerKind.MASTER_SLAVE,
}
_ROAD = {
    "flat": _core.RoadKind.FLAT,
    "bump": _core.RoadKind.BUMP,
    "sine": _core.RoadKind.SINE,
    "profile": _core.RoadKind.PROFILE,
    "iso8608": _core.RoadKind.ISO8608,
}


def _road_params(task: dict[str, Any], n: int) -> tuple[np.ndarray, list[np.ndarray] | None]:
    """The (n, 3) road parameters of the rows, as documented on ``_core.RoadKind``, and the shared profiles."""
    spec = task["road"]
    kind = spec["kind"]
    rp = np.zeros((n, 3))
    profiles = None
    if kind == "bump":
        # the row's speed crosses the bump of the road's length in 1/f = L / v (docs/model.md M15)
        speed = np.asarray(task["speed"], float)
        freq = np.where(speed == spec["speed"], spec["frequency"], speed / spec["length"])
        rp[:, 0], rp[:, 1], rp[:, 2] = task["height"], freq, spec["start"]
    elif kind == "sine":
        rp[:] = (spec["amplitude"], spec["frequency"], spec["phase"])
    elif kind == "profile":
        profiles = [task["profile"]]
    elif kind == "iso8608":
        rp[:, 0] = [ISO8608_CLASSES.index(c) for c in task["road_class"]]
        rp[:, 1], rp[:, 2] = task["speed"], spec["cutoff"]
    return rp, profiles


def run_chunk(task: dict[str, Any]) -> dict[str, np.ndarray]:
    """One chunk of runs in the compiled core; what an executor or a Dask worker runs.

    Parameters
    ----------
    task : dict
        Plain, picklable data: the chunk's input columns, its first global run
        index ``start``, the car, actuator and controller objects, the road spec
        and the run settings (built by ``monte_carlo``).

    Returns
    -------
    dict of numpy.ndarray
        One array per name of :data:`~suspension.montecarlo.results.METRICS`.
    """
    n = task["ms"].size
    rp, profiles = _road_params(task, n)
    slave: MasterSlave | None = task["controller"]
    if slave is not None:
        h1, gt, th0 = task["h1"], task["gamma_tau"], task["tau_hat0"]
    else:
        h1, gt, th0 = np.ones(n), np.zeros(n), np.ones(n)
    col = np.ascontiguousarray
    raw = _core.simulate_batch(
        task["car"],
        task["actuator"],
        slave,
        ms=col(task["ms"], float),
        mu=col(task["mu"], float),
        tau=col(task["tau"], float),
        delay=col(task["delay"], float),
        controller=np.full(n, int(_CONTROLLER[task["kind"]]), dtype=np.int64),
        h1=col(h1, float),
        gamma_tau=col(gt, float),
        tau_hat0=col(th0, float),
        road=np.full(n, int(_ROAD[task["road"]["kind"]]), dtype=np.int64),
        road_params=rp,
        road_seed=np.full(n, task["seed"], dtype=np.uint64),
        run_index=np.arange(task["start"], task["start"] + n, dtype=np.uint64),
        profiles=profiles,
        dt=task["dt"],
        n_steps=task["n_steps"],
        zmax=task["zmax"],
        force_limit=task["force_limit"],
        threads=task.get("threads"),
        lanes=task.get("lanes"),
        sensing=task.get("sensing"),
        **(task.get("preview") or {}),
    )
    got: dict[str, Any] = dict(raw)
    return {k: np.asarray(got[k]) for k in METRICS}


def _table(samples: Any, car: QuarterCar, seed: int, delay: float | None) -> tuple[dict[str, Any], int]:
    """The sample table (an int n: the seed's mass box) with the default delay column, and its rows."""
    if isinstance(samples, (int, np.integer)) and not isinstance(samples, bool):
        cols = mass_box(check_n(samples), car=car, seed=seed)
    else:
        cols = table(samples)
    n = next(iter(cols.values())).size
    if delay is not None and "delay" not in cols:
        cols = dict(cols, delay=np.full(n, check_nonnegative("delay", delay)))
    return cols, n


def _check_step(
    dt: float,
    inputs: dict[str, np.ndarray],
    car: QuarterCar,
    act: HydraulicActuator,
    road: Road,
    kind: str,
    ctrl: MasterSlave | None,
) -> None:
    """dt must resolve the fastest run of the table: the lightest masses, the fastest valve, the fastest bump."""
    fast_car = car.replace(ms=float(inputs["ms"].min()), mu=float(inputs["mu"].min()))
    fast_act = act.replace(tau=float(inputs["tau"].min()))
    controller: Any = {"passive": Passive(), "closed_valve": ValveCommand(0.0)}.get(kind, ctrl)
    if isinstance(road, Bump):
        road = road.at_speed(float(inputs["speed"].max()))
    check_step(dt, fast_car, fast_act, controller, road)


#: Most core threads per chunk: more than a few per core only adds switching.
MAX_THREADS = 4 * (os.cpu_count() or 1)
#: The group widths of the lane kernel (rust/lanes.rs); 1 runs one trajectory at a time.
LANES = (1, 4, 8, 16, 32)


def _check_settings(
    lanes: Any,
    t_end: float,
    dt: float,
    zmax: float,
    force_limit: float,
    valve_limit: float,
    chunk_size: Any,
    threads: Any,
    seed: Any,
) -> tuple[int, int]:
    n_steps = steps_of(t_end, dt)
    if n_steps > MAX_BATCH_STEPS:
        raise ValueError(
            f"t_end={t_end!r} at dt={dt!r} is {n_steps} steps per run, more than the batch limit {MAX_BATCH_STEPS:.0e}"
        )
    check_positive("zmax", zmax)
    check_positive("force_limit", force_limit)
    check_positive("valve_limit", valve_limit)
    chunk = check_n(chunk_size)
    if threads is not None and not (isinstance(threads, (int, np.integer)) and 1 <= threads <= MAX_THREADS):
        raise ValueError(
            f"threads must be an integer in [1, {MAX_THREADS}] (at most 4 per core of this machine), got {threads!r}"
        )
    check_int("seed", seed, 0, 2**64 - 1)
    if lanes is not None and lanes not in LANES:
        raise ValueError(f"lanes must be None or one of {LANES}, got {lanes!r}")
    return n_steps, chunk


def _progress_bar(show: bool, total: int, initial: int) -> Any:
    if not show or initial == total:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        return None
    return tqdm(total=total, initial=initial, unit="chunk", desc="monte carlo")


def _config(
    kind: str,
    ctrl: MasterSlave | None,
    car: QuarterCar,
    act: HydraulicActuator,
    road: Road,
    t_end: float,
    dt: float,
    n_steps: int,
    seed: int,
    zmax: float,
    force_limit: float,
) -> dict[str, Any]:
    """What the results depend on besides the input columns (hashed into the manifest)."""
    out: dict[str, Any] = {
        "controller": kind,
        "K": None if ctrl is None else [float(v) for v in ctrl.K],
        "tau_bounds": None if ctrl is None else list(ctrl.tau_bounds),
        "car": car_list(car),
        "actuator": actuator_list(act),
        "road": road.spec(),
        "t_end": float(t_end),
        "dt": float(dt),
        "n_steps": n_steps,
        "seed": int(seed),
        "zmax": float(zmax),
        "force_limit": float(force_limit),
    }
    if ctrl is not None and ctrl.authority:  # absent for the seed's law: earlier manifests keep their hash
        out["authority"] = {"xv_max": ctrl.xv_max}
    return out


def _manifest(config: dict[str, Any], chash: str, n: int, chunk_size: int, n_chunks: int) -> dict[str, Any]:
    from .._version import __version__

    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "version": __version__,
        "config_hash": chash,
        "n": n,
        "chunk_size": chunk_size,
        "n_chunks": n_chunks,
        "config": config,
        "metrics": list(METRICS),
    }


def _keep_finished(chunks: list[dict[str, Any] | None], store: Store | None) -> int:
    """The chunks kept by an interrupted run: those in ``out`` if there is one.

    A Ctrl-C can land while a finished chunk is being written (the write is then
    undone); write it again here, so a finished chunk is never lost and the count
    reported is the count on disk.
    """
    if store is None:
        return sum(c is not None for c in chunks)
    for j, c in enumerate(chunks):
        if c is not None and not os.path.exists(store.chunk_path(j)):
            store.save(j, c)
    return sum(os.path.exists(store.chunk_path(j)) for j in range(len(chunks)))


def _lost(e: ExecutorLostError, chunks: list[dict[str, Any] | None], store: Store | None, n: int) -> ExecutorLostError:
    """The error of a lost scheduler: the finished chunks kept, how many, and how to resume."""
    kept = _keep_finished(chunks, store)
    where = (
        f"; they are in {store.path!r}: resume with resume=True (--resume) on a running scheduler"
        if store is not None
        else " (none is kept without out=, --out)"
    )
    return ExecutorLostError(f"the Dask scheduler was lost ({e}): {kept} of {n} chunks finished{where}")


def monte_carlo(
    design_or_K: Any,
    samples: Any,
    *,
    road: str | Road = "bump",
    car: QuarterCar | None = None,
    actuator: HydraulicActuator | None = None,
    t_end: float = defaults.T_END,
    dt: float = defaults.DT,
    delay: float | None = None,
    seed: int | None = None,
    h1: float | None = None,
    gamma_tau: float | None = None,
    tau_hat0: float | None = None,
    tau_bounds: tuple[float, float] | None = None,
    zmax: float | None = None,
    force_limit: float | None = None,
    valve_limit: float | None = None,
    chunk_size: int = 1000,
    out: str | os.PathLike[str] | None = None,
    resume: bool = False,
    executor: Any = None,
    threads: int | None = None,
    lanes: int | None = None,
    progress: bool | None = None,
    sensors: Any = None,
    allow_unverified: bool = False,
    faults: Sequence[SensorFault] = (),
    monitor: FaultMonitor | None = None,
    preview: Any = None,
) -> MonteCarloResult:
    """Run one closed-loop simulation per sample row in the compiled core (docs/montecarlo.md).

    Parameters
    ----------
    design_or_K : MasterDesign, array_like, MasterSlave, Passive, ValveCommand(0.0) or str
        A design (its ``.K``; a tuned design runs the authority-aware slave, docs/model.md
        sec. 6.4), a gain (5,) [m*sqrt(Pa) per state unit] (the seed's law), a
        MasterSlave (its h1, gamma_tau, tau_hat0, tau_bounds, authority), ``Passive()`` /
        ``"passive"``, or ``ValveCommand(0.0)`` / ``"closed_valve"``.
    samples : int or table
        An int n (uniform in the seed's mass box), or a table of
        :data:`~suspension.montecarlo.sampling.PARAMETERS` columns (``sample``,
        ``mass_box``, ``table``, a dict, a DataFrame). Missing columns take the
        car, actuator, road and controller values.
    road : Road or str
        A ``suspension.roads`` road, ``"bump"``, ``"flat"`` or ``"iso8608:C"``.
    car, actuator : QuarterCar, HydraulicActuator, optional
        The base parameters (default: the seed's).
    t_end, dt : float
        Run length and step [s].
    delay : float, optional
        The input delay [s] of every row without a ``delay`` column (a multiple of dt).
    seed : int, optional
        The batch seed of the ISO 8608 roads (run i uses run_seed(seed, i)) and of the
        default mass-box sampler; None: the ``seed`` of an Iso8608 road, else 0. (An Iso8608
        road's ``run_index`` is ignored: run i is always run i.)
    h1, gamma_tau, tau_hat0, tau_bounds : optional
        The slave's constants when a bare gain is given: h1 [1/s], gamma_tau [s/(m^2 Pa)],
        tau_hat0 [s], tau_bounds (min, max) [s] (default: the package's, docs/model.md sec. 6.3).
    zmax, force_limit, valve_limit : float, optional
        The limits checked: deflection [m], force [N], valve travel [m] (the valve only in
        ``summary``). None takes the design's own bound where it has one, else the
        actuator's physical limit (``config.resolve_limits``): the summary says which.
    chunk_size : int
        Runs per chunk (one task, one file).
    out : path, optional
        Results directory; each finished chunk is written atomically.
    resume : bool
        Compute only the chunks missing from ``out``.
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        One task per chunk; identical results.
    threads : int, optional
        Rayon threads per chunk (None: all cores).
    lanes : int, optional
        None: groups of runs through the SIMD lane kernel (rust/lanes.rs); 1: one
        at a time; 4/8/16/32: a given group width. Results are bit-identical.
    progress : bool, optional
        A tqdm bar over the chunks on stderr: None (default) only when stderr is a
        terminal, True or False as asked; the CLI's rule (suspension.progress).
    sensors : Sensors, RigController or sequence of str, optional
        Run the master on sensors (docs/sensors.md sec. 8): one filter for every run,
        designed on ``car`` (the nominal plant; the rows' masses differ from it), run i's
        noise drawn from (seed, i) like its road. Every run must have the filter's delay.
        None: the full-state master.
    allow_unverified : bool
        Run a sensor loop that fails the decay check of ``observer.loop_controller`` (over the
        box about ``car``) after a ``LoopWarning``, instead of refusing it.
    faults : sequence of SensorFault
        With sensors: faults of every run's sensors (docs/model.md M38), each run drawing its
        onsets from (seed, run index). Such runs take the scalar loop (no SIMD lanes).
    monitor : FaultMonitor, optional
        With sensors: the fault monitor (M39) in every run; the first fault it finds opens the
        strut's bypass (M40). ``metrics["bypass_at"]`` and ``MonteCarloResult.bypassed`` say
        which runs and when. Such runs take the scalar loop.
    preview : Preview, optional
        Road preview of the full-state master (docs/preview.md sec. 6): one set of gains, designed
        at ``car`` for the runs' one delay unless given; run i's preview noise drawn from (seed, i).
        Such runs take the scalar loop.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ValueError
        For any bad input (naming the row and column of a bad sample), or a
        results directory that belongs to another run.
    LoopCheckError
        For a sensor loop that fails its decay check (a ValueError too).
    """
    bar_wanted = show_bar(progress)
    car = car or QuarterCar()
    act = actuator or HydraulicActuator()
    if not isinstance(car, QuarterCar) or not isinstance(act, HydraulicActuator):
        raise ValueError("car must be a QuarterCar and actuator a HydraulicActuator")
    if seed is None:
        seed = int(road.seed) if isinstance(road, Iso8608) else 0
    road = from_string(road)
    limits = resolve_limits(design_or_K, act, zmax, force_limit, valve_limit)
    zmax, force_limit = limits["zmax"]["value"], limits["force_limit"]["value"]
    valve_limit = limits["valve_limit"]["value"]
    n_steps, chunk_size = _check_settings(lanes, t_end, dt, zmax, force_limit, valve_limit, chunk_size, threads, seed)
    kind, ctrl = controller_of(design_or_K, h1, gamma_tau, tau_hat0, tau_bounds)
    inputs = full_inputs(*_table(samples, car, seed, delay), car, act, road, ctrl, dt)
    n = inputs["ms"].size
    _check_step(dt, inputs, car, act, road, kind, ctrl)
    if isinstance(road, Profile):
        road.check_run(n_steps, dt)
    config = _config(kind, ctrl, car, act, road, t_end, dt, n_steps, seed, zmax, force_limit)
    config["limits"] = limits
    sensed = sensing(sensors, ctrl, inputs, car, act, road, dt, seed, config, allow_unverified, faults, monitor)
    pv = preview_args(preview, ctrl, sensors, inputs, car, act, dt, seed, config)
    chash = config_hash(config, inputs)
    n_chunks = -(-n // chunk_size)
    manifest = _manifest(config, chash, n, chunk_size, n_chunks)
    store = Store(out, manifest, inputs, resume) if out is not None else None

    def task(j: int) -> dict[str, Any]:
        a, b = j * chunk_size, min(n, (j + 1) * chunk_size)
        t: dict[str, Any] = {k: inputs[k][a:b] for k in inputs}
        t.update(
            start=a, car=car, actuator=act, road=config["road"], controller=ctrl, kind=kind, seed=int(seed),
            dt=float(dt), n_steps=n_steps, zmax=float(zmax), force_limit=float(force_limit), threads=threads,
            lanes=lanes, sensing=sensed, preview=pv,
        )  # fmt: skip
        if isinstance(road, Profile):
            t["profile"] = road.heights
        return t

    chunks: list[dict[str, Any] | None] = [None] * n_chunks
    if store is not None:
        for j in range(n_chunks):
            chunks[j] = store.load(j, min(n, (j + 1) * chunk_size) - j * chunk_size)
    todo = [j for j in range(n_chunks) if chunks[j] is None]
    bar = _progress_bar(bar_wanted, n_chunks, n_chunks - len(todo))

    def done(j: int, m: dict[str, Any]) -> None:
        chunks[j] = m
        if store is not None:
            store.save(j, m)
        if bar is not None:
            bar.update(1)

    try:
        run_todo(todo, task, done, executor, run_chunk)
    except KeyboardInterrupt:
        kept = _keep_finished(chunks, store)
        where = f"; they are in {store.path!r}: resume with resume=True (--resume)" if store is not None else ""
        raise KeyboardInterrupt(f"{kept} of {n_chunks} chunks finished{where}") from None
    except ExecutorLostError as e:
        raise _lost(e, chunks, store, n_chunks) from None
    finally:
        if bar is not None:
            bar.close()
        if store is not None:
            store.close()
    metrics = {k: np.concatenate([c[k] for c in chunks if c is not None]) for k in METRICS}
    return MonteCarloResult(
        inputs=inputs,
        metrics=metrics,
        config=config,
        valve_limit=float(valve_limit),
        config_hash=chash,
        limits=limits,
    )
