"""The seed's section IV, end to end: design, bump runs, analysis (docs/reproduce.md).

:func:`run_reproduction` does the steps and :mod:`.report` turns them into
``report.md`` / ``report.json``; :mod:`.figures` draws the PNG figures:

1. synthesis at the seed's spec with the seed's method (Theorem 2, corrected);
   if it cannot certify the spec delay, the largest certified delay;
2. the certified design(s): the seed's method at its largest certified delay
   (when the spec delay is not certified) and each less conservative method of
   ``methods`` at the spec delay, each verified by ``suspension.analysis``;
3. the seed's isolated bump at the four polytope vertices with the
   master-slave loop, the passive car, the closed valve and the published K;
4. the analysis: the published K's stability, gamma and the rightmost root
   against delay, the certified gamma of each method re-solved per delay;
5. adaptation with a true valve time constant different from the nominal 1/30 s;
6. the ride (:mod:`.ride`): the shipped comfort design and its trade-off family against the
   passive car on ISO 8608 roads, in the nonlinear Monte Carlo (the comfort design also joins
   the bump runs of step 3 and the sweep of step 4).
"""

from __future__ import annotations

import math
import os
import pickle
import time
import uuid
from collections.abc import Callable
from typing import Any

import numpy as np

from .. import analysis as an
from .. import defaults
from ..controllers import SEED_K, MasterSlave, Passive, ValveCommand
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from ..roads import KMH, bump
from ..serialize import finite_or_none
from ..simulation import SimResult, simulate
from ..threads import blas_threads
from .config import SEED_CLAIMS, check_config
from .parallel import TaskPool, curve_gamma, default_workers, design_outcome, draw_figure, sweep_gain
from .report import build_report, write_report
from .result import CLOSED, PASSIVE, PUBLISHED, DesignEntry, Reproduction, floor_delay, verification_dict
from .ride import COMFORT, collect_ride, comfort_entry, queue_lmi, queue_ride

__all__ = ["reproduce", "run_reproduction"]


#: Task priorities (lower first): the chain seed at the spec -> seed at its largest delay sets the
#: wall time, so it goes first; the curve points and the delay sweep fill the cores around it; the
#: figures of the runs follow; the gamma-against-delay figure, which needs all of it, jumps the queue.
_CRITICAL, _DESIGNS, _ANALYSIS, _FIGURES = 0, 1, 2, 3

#: The figures, in the order of figures.FIGURES (read without importing matplotlib); those that
#: draw the delay sweep (the others need only the designs and the runs); and the order in which
#: they are queued, the slowest first (measured), so that the last one to start is a short one.
FIGURE_KEYS = ["fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "freq", "delay", "published", "tradeoff"]
_LATE_FIGURES = ("delay", "tradeoff")
_SLOWEST_FIRST = ["freq", "fig4", "fig5", "fig6", "delay", "tradeoff", "fig2", "published", "fig3", "fig8", "fig7"]


def _queue(pool: TaskPool, car: QuarterCar, act: HydraulicActuator, unc: Uncertainty, cfg: dict) -> dict[str, Any]:
    """Queue every computation whose inputs are the options alone, the critical path first: the seed's
    method at the spec delay (then, if it fails, at its largest certified delay), the other designs, the
    published K's verification and the certified-gamma curve (each method re-solved at each delay).

    A curve point that is also a design (same method and delay) is read from the design's outcome:
    the design's solve is the curve point's, followed by a verification."""
    tau = cfg["delay"]
    d_chk = floor_delay(cfg["seed_check_delay"], cfg["dt"])
    q: dict[str, Any] = {"spec": pool.submit(_CRITICAL, design_outcome, car, act, unc, cfg, "seed", tau, True)}
    q["check"] = (
        (d_chk, pool.submit(_DESIGNS, design_outcome, car, act, unc, cfg, "seed", d_chk, False)) if d_chk > 0 else None
    )
    q["methods"] = [
        (m, pool.submit(_DESIGNS, design_outcome, car, act, unc, cfg, m, tau, False)) for m in cfg["methods"]
    ]
    pub = (SEED_K, car, act, unc, tau, SEED_CLAIMS["gamma_min"])
    q["published"] = pool.submit(_DESIGNS, an.verify, *pub, grid=cfg["verify_grid"], raise_on_fail=False)
    same = {("seed", tau): q["spec"]} | {(m, tau): t for m, t in q["methods"]}
    if q["check"] is not None:
        same[("seed", d_chk)] = q["check"][1]
    q["ride"] = queue_ride(pool, car, act, unc, cfg, (_DESIGNS, _ANALYSIS))
    q["curves"] = {}
    n = cfg["gamma_curve_points"]
    if n > 0:
        delays = [float(t) for t in np.linspace(0.0, cfg["delay_sweep_max"], n + 1)[1:]]  # tau > 0
        for m in ["seed"] + [m for m in cfg["methods"] if m in ("wirtinger",)]:
            q["curves"][m] = [
                (t, same.get((m, t)) or pool.submit(_ANALYSIS, curve_gamma, car, act, unc, cfg, m, t)) for t in delays
            ]
    return q


def _curve_point(pool: TaskPool, task: Any, args: tuple) -> float:
    """A curve point's gamma [1/s] (nan: no certificate): from its own task, or from a design's outcome."""
    got = pool.result(task)
    if not isinstance(got, tuple):
        return float(got)
    _d, out = got
    if "gamma" in out:
        return float(out["gamma"])
    if out["status"] in ("infeasible", "solver error"):  # the same solve as the curve point's
        return math.nan
    return float(pool.result(pool.submit(_ANALYSIS, curve_gamma, *args)))  # it failed verification only


def _certified_gamma_curves(
    pool: TaskPool, car: QuarterCar, act: HydraulicActuator, unc: Uncertainty, cfg: dict, tasks: dict, bar: Callable
) -> dict[str, Any]:
    """Certified gamma against delay (analysis.gamma_vs_delay over the solved points). The LMI
    certificate is kept only where its blocks, rebuilt in numpy, are negative definite (synthesis
    does that check); the full verification of the designs actually used is done elsewhere."""
    out = {}
    with bar(sum(len(v) for v in tasks.values()), "certified gamma") as b:
        for m, pts in tasks.items():
            got: dict[float, float] = {}
            for t, task in pts:
                got[t] = _curve_point(pool, task, (car, act, unc, cfg, m, t))
                b.update(1)
            c = an.gamma_vs_delay(got.__getitem__, list(got), refine=0)
            out[m] = {
                "delays": [float(v) for v in c.delays],
                "gamma": [finite_or_none(v) for v in c.gammas],
                "largest_certified_delay_on_grid": float(c.largest_delay),
            }
    return out


def _seed_at_largest(
    pool: TaskPool,
    car: QuarterCar,
    act: HydraulicActuator,
    unc: Uncertainty,
    cfg: dict[str, Any],
    spec: dict[str, Any],
    say: Callable[[str], None],
    n_stages: int,
) -> tuple[list, list]:
    """The seed method at its largest certified delay; the delay search is a coarse bisection at a loose
    gamma, so when the full design there fails, step down (at most 4 times, 5 % each) and say so."""
    designs: list[DesignEntry] = []
    other: list[dict[str, Any]] = []
    largest = spec.get("largest_certified_delay")
    d_cert = floor_delay(largest, cfg["dt"]) if largest else 0.0
    for _attempt in range(5):
        if d_cert <= 0:
            break
        say(f"[2/{n_stages}] seed method at its largest certified delay {d_cert * 1e3:g} ms")
        d2, o2 = pool.result(pool.submit(_CRITICAL, design_outcome, car, act, unc, cfg, "seed", d_cert, False))
        other.append(o2)
        if d2 is not None and o2.get("verified"):
            designs.append(
                DesignEntry(
                    f"seed@{d_cert * 1e3:.4g}ms", "seed", d2, d_cert, "seed method at its largest certified delay"
                )
            )
            spec["largest_designed_delay"] = d_cert
            break
        d_cert = floor_delay(0.95 * d_cert, cfg["dt"])
    return designs, other


def _design_stage(
    pool: TaskPool,
    car: QuarterCar,
    act: HydraulicActuator,
    unc: Uncertainty,
    cfg: dict[str, Any],
    queued: dict[str, Any],
    say: Callable[[str], None],
    n_stages: int,
    timing: dict[str, float],
) -> tuple[dict, list, list, DesignEntry | None]:
    """Stages 1-2: the seed's method at the spec, then the certified designs and the primary one.

    The designs were queued at once (the check delay's even if it turns out not to be needed);
    their outcomes are taken in the serial order, so the report does not depend on the pool."""
    t0 = time.perf_counter()
    tau = cfg["delay"]
    tau_run = floor_delay(tau, cfg["dt"])
    say(
        f"[1/{n_stages}] synthesis at the seed spec: method seed, delay {tau * 1e3:g} ms, "
        f"mass box +-{unc.ms:g}/+-{unc.mu:g} kg"
    )
    seed_d, spec = pool.result(queued["spec"])
    timing["synthesis_spec"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    designs: list[DesignEntry] = []
    other: list[dict[str, Any]] = []
    if seed_d is not None:
        designs.append(DesignEntry("seed", "seed", seed_d, tau_run, "seed method at the spec delay"))
    else:
        designs, other = _seed_at_largest(pool, car, act, unc, cfg, spec, say, n_stages)
    if queued["check"] is not None and all(abs(de.run_delay - queued["check"][0]) > 1e-12 for de in designs):
        d_chk = queued["check"][0]
        say(f"[2/{n_stages}] seed method at the check delay {d_chk * 1e3:g} ms (to compare with the published K)")
        d4, o4 = pool.result(queued["check"][1])
        o4 = dict(o4, role="check")
        other.append(o4)
        if d4 is not None and o4.get("verified"):
            designs.append(
                DesignEntry(
                    f"seed@{d_chk * 1e3:.4g}ms",
                    "seed",
                    d4,
                    d_chk,
                    "seed method at the check delay (compare with the published K)",
                )
            )
    for m, task in queued["methods"]:
        say(f"[2/{n_stages}] method {m} at the spec delay {tau * 1e3:g} ms")
        d3, o3 = pool.result(task)
        other.append(o3)
        if d3 is not None and o3.get("verified"):
            designs.append(DesignEntry(m, m, d3, tau_run, f"{m} method at the spec delay"))
    # primary: certified at the spec delay first, else the seed method at its largest delay
    at_spec = [d for d in designs if abs(d.design.delay - tau) < 1e-12 and d.design.certificate]
    primary = at_spec[0] if at_spec else (designs[0] if designs else None)
    if primary is not None:
        queue_lmi(pool, queued["ride"], act, unc, primary.name, primary.K, primary.run_delay, _ANALYSIS)
    comfort, why = comfort_entry(pool, queued["ride"])
    if comfort is not None:
        say(f"[2/{n_stages}] comfort design (shipped, tuned at {comfort.delay * 1e3:g} ms), verified again")
        role = "comfort-tuned design (suspension.tune), certified by certify; shipped, verified again"
        designs.append(DesignEntry(COMFORT, "tuned", comfort, floor_delay(comfort.delay, cfg["dt"]), role))
    elif cfg["comfort"]:
        say(f"[2/{n_stages}] comfort design: skipped ({why})")
    timing["synthesis_designs"] = time.perf_counter() - t0
    return spec, other, designs, primary


def _bump_stage(
    car: QuarterCar,
    act: HydraulicActuator,
    verts: list,
    cfg: dict[str, Any],
    designs: list,
    primary: DesignEntry | None,
    bar: Callable[..., Any],
    say: Callable[[str], None],
    n_stages: int,
) -> tuple[dict, SimResult | None]:
    """Stage 3: the seed's bump at every vertex for every controller, and the adaptation run."""
    dt = cfg["dt"]
    road = bump(cfg["bump_height"], cfg["bump_frequency"], cfg["speed_kmh"] * KMH)
    jobs: list[tuple[str, int, Any, float]] = []
    for de in designs:
        # the authority-aware slave for a tuned design (docs/model.md sec. 6.4), the seed's law otherwise
        tuned = getattr(de, "method", None) == "tuned"
        ms_ctl = MasterSlave(de.K, h1=cfg["h1"], gamma_tau=cfg["gamma_tau"], authority=tuned)
        jobs += [(de.label, i, ms_ctl, de.run_delay) for i in range(len(verts))]
    jobs += [(PASSIVE, i, Passive(), 0.0) for i in range(len(verts))]
    jobs += [(CLOSED, i, ValveCommand(0.0), 0.0) for i in range(len(verts))]
    pub_ctl = MasterSlave(SEED_K, h1=cfg["h1"], gamma_tau=cfg["gamma_tau"])
    jobs += [(PUBLISHED, i, pub_ctl, floor_delay(cfg["delay"], dt)) for i in range(len(verts))]
    say(
        f"[3/{n_stages}] bump runs: {len(jobs)} runs of {cfg['t_end']:g} s at dt {dt:g} s "
        f"(4 vertices x {len(designs)} design(s) + passive + closed valve + published K)"
    )
    runs: dict[tuple[str, int], SimResult] = {}
    adaptation = None
    with bar(len(jobs) + 1, "bump runs") as b:
        for lab, i, ctl, d in jobs:
            ms, mu = verts[i]
            runs[(lab, i)] = simulate(
                car.replace(ms=ms, mu=mu),
                act,
                ctl,
                road,
                t_end=cfg["t_end"],
                dt=dt,
                delay=d,
                decimate=cfg["decimate"],
                zmax=cfg["zmax"],
            )
            b.update(1)
        if primary is not None:
            ctl = MasterSlave(primary.K, h1=cfg["h1"], gamma_tau=cfg["gamma_tau"], tau_hat0=defaults.SLAVE_TAU_HAT0)
            adaptation = simulate(
                car,
                act.replace(tau=cfg["true_valve_tau"]),
                ctl,
                road,
                t_end=cfg["t_end"],
                dt=dt,
                delay=primary.run_delay,
                decimate=cfg["decimate"],
                zmax=cfg["zmax"],
            )
        b.update(1)
    return runs, adaptation


def _published(pub_rep: an.VerificationReport, runs: dict, verts: list, tau: float) -> dict[str, Any]:
    """The published K's verdict at the spec delay, from its verification and its bump runs."""
    pub_runs = [runs[(PUBLISHED, i)] for i in range(len(verts))]
    return {
        "K": SEED_K,
        "delay": tau,
        "stable": bool(pub_rep.worst_root < 0),
        "verdict": "stable" if pub_rep.worst_root < 0 else "unstable",
        "delay_margin": pub_rep.delay_margin,
        "vertex_roots": [[r.real, r.imag] for r in pub_rep.roots[: len(verts)]],
        "verification": verification_dict(pub_rep),
        "runs_diverged": [r.diverged for r in pub_runs],
        "diverged_at": [r.diverged_at for r in pub_runs],
    }


def _analysis_stage(
    pool: TaskPool,
    car: QuarterCar,
    act: HydraulicActuator,
    unc: Uncertainty,
    verts: list,
    cfg: dict[str, Any],
    designs: list,
    runs: dict,
    queued: dict[str, Any],
    bar: Callable[..., Any],
) -> tuple[dict, dict]:
    """Stage 4: the published K's verdict, gamma and rightmost root against delay, certified gamma curves."""
    Ks = {de.name: de.K for de in designs}
    Ks[PUBLISHED] = SEED_K
    delays = np.linspace(0.0, cfg["delay_sweep_max"], cfg["delay_sweep_points"])
    tasks = {name: pool.submit(_ANALYSIS, sweep_gain, car, act, verts, K, delays, 300) for name, K in Ks.items()}
    published = _published(pool.result(queued["published"]), runs, verts, cfg["delay"])
    sweep: dict[str, Any] = {"delays": delays}
    with bar(len(Ks) * len(delays), "delay sweep") as b:
        for name, task in tasks.items():
            sweep[name] = pool.result(task)
            b.update(len(delays))
    sweep["certified_gamma"] = _certified_gamma_curves(pool, car, act, unc, cfg, queued["curves"], bar)
    return published, sweep


def _figure_tasks(pool: TaskPool, rep: Reproduction, out_dir: str, keys: list[str], priority: int) -> list:
    """Queue figures (the Reproduction pickled once, unpickled once per worker)."""
    from .figures import FIGURES

    token = uuid.uuid4().hex
    data = pickle.dumps(rep, protocol=pickle.HIGHEST_PROTOCOL)
    return [(k, pool.submit(priority, draw_figure, data, token, k, out_dir)) for k in keys if k in FIGURES]


def _stages(pool: TaskPool, cfg: dict, out_dir: str | None, say: Callable, bar: Callable, timing: dict) -> tuple:
    """Stages 1-4 (and the figures' tasks on a pool): every independent computation is queued as soon
    as its inputs are known; the results are taken in the serial order."""
    car, act = QuarterCar(), HydraulicActuator()
    unc = Uncertainty(cfg["ms_uncertainty"], cfg["mu_uncertainty"])
    verts = unc.vertices(car)
    n_stages = 6 if cfg["figures"] else 5
    queued = _queue(pool, car, act, unc, cfg)
    spec, other, designs, primary = _design_stage(pool, car, act, unc, cfg, queued, say, n_stages, timing)
    t0 = time.perf_counter()
    runs, adaptation = _bump_stage(car, act, verts, cfg, designs, primary, bar, say, n_stages)
    timing["bump_runs"] = time.perf_counter() - t0
    figs: list = []
    early = [k for k in _SLOWEST_FIRST if k not in _LATE_FIGURES]
    if pool.workers > 1 and cfg["figures"] and out_dir is not None:  # the figures of the runs, while stage 4 runs
        part = Reproduction(cfg, car, act, unc, verts, designs, primary, runs, {}, adaptation, {})
        figs = _figure_tasks(pool, part, out_dir, early, _FIGURES)
    t0 = time.perf_counter()
    say(f"[4/{n_stages}] analysis: published K at {cfg['delay'] * 1e3:g} ms, gamma and rightmost root against delay")
    published, sweep = _analysis_stage(pool, car, act, unc, verts, cfg, designs, runs, queued, bar)
    timing["analysis"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    if not queued["ride"].get("skipped"):
        say(f"[4/{n_stages}] ride: the comfort design and its family against the passive car on ISO 8608 roads")
    ride = collect_ride(pool, queued["ride"], None if primary is None else primary.design.gamma)
    timing["ride"] = time.perf_counter() - t0
    rep = Reproduction(cfg, car, act, unc, verts, designs, primary, runs, published, adaptation, sweep, ride=ride)
    if figs:
        figs += _figure_tasks(pool, rep, out_dir or "", [k for k in _SLOWEST_FIRST if k not in early], _DESIGNS)
    return rep, spec, other, figs


def _cpu_seconds() -> float:
    """CPU time [s] of this process and of its finished children (the pool's workers), user and system."""
    try:
        import resource
    except ImportError:  # not on Windows: this process only
        return time.process_time()
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def run_reproduction(
    out_dir: str | None = None,
    *,
    log: Callable[[str], None] | None = None,
    progress: bool = False,
    workers: int | None = None,
    **overrides: Any,
) -> Reproduction:
    """Run the steps of the reproduction and write its report and figures.

    Parameters
    ----------
    out_dir : str, optional
        Where report.md, report.json and the figures go (None: nothing is written).
    log : callable, optional
        Receives one line per stage.
    progress : bool
        Show tqdm bars.
    workers : int, optional
        Worker processes for the designs, the curve points, the delay sweep and the figures [-]
        (default :func:`~.parallel.default_workers`, the cores up to 2); 0 or 1: all in this
        process. The numbers of the report do not depend on it.
    **overrides
        Any key of :data:`~suspension.reproduction.config.DEFAULTS`.

    Returns
    -------
    Reproduction
    """
    from tqdm.auto import tqdm

    cfg = check_config(overrides)
    say = log or (lambda s: None)

    def bar(total: int, desc: str) -> Any:
        return tqdm(total=total, desc=desc, disable=not progress, leave=False, unit="step")

    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
    timing: dict[str, float] = {}
    n_stages = 6 if cfg["figures"] else 5
    wall0, cpu0 = time.perf_counter(), _cpu_seconds()
    with blas_threads(1), TaskPool(default_workers() if workers is None else workers) as pool:
        rep, spec, other, figs = _stages(pool, cfg, out_dir, say, bar, timing)
        say(f"[5/{n_stages}] report")
        rep.report = build_report(rep, spec, other, timing)
        if cfg["figures"] and out_dir is not None:
            t0 = time.perf_counter()
            say(f"[6/{n_stages}] figures")
            if figs:
                with bar(len(figs), "figures") as b:
                    got = [pool.result(task) for _k, task in sorted(figs, key=lambda f: FIGURE_KEYS.index(f[0]))]
                    paths = [p for p in got if p is not None]
                    b.update(len(figs))
            else:
                from .figures import write_all

                paths = write_all(rep, out_dir, progress=progress)
            rep.report["figures"] = [os.path.basename(p) for p in paths]
            timing["figures"] = time.perf_counter() - t0
    # the stages' figures are the main process's waits; the pool's workers (joined by now) count in cpu
    wall, cpu = time.perf_counter() - wall0, _cpu_seconds() - cpu0
    rep.report["timing"] = dict(timing, total=wall, cpu=cpu, workers=float(pool.workers))
    if out_dir is not None:
        write_report(rep.report, out_dir)
    return rep


def reproduce(out_dir: str | None = "results", **overrides: Any) -> dict[str, Any]:
    """Redo the seed's section IV and write report.md, report.json and figures to ``out_dir``.

    Parameters
    ----------
    out_dir : str, optional
        Output directory (None: nothing is written).
    **overrides
        Any key of :data:`~suspension.reproduction.config.DEFAULTS` (e.g. ``t_end=0.5``), plus
        ``log`` (a callable taking one line per stage) and ``progress`` (tqdm bars).

    Returns
    -------
    dict
        The report (the content of report.json).
    """
    return run_reproduction(out_dir, **overrides).report
