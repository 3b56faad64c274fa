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
5. adaptation with a true valve time constant different from the nominal 1/30 s.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from .. import analysis as an
from .. import defaults
from ..controllers import SEED_K, MasterSlave, Passive, ValveCommand
from ..errors import DesignVerificationError, InfeasibleDesignError, SolverError
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from ..roads import KMH, bump
from ..serialize import finite_or_none
from ..simulation import SimResult, simulate
from ..synthesis import MasterDesign, design_master
from ..threads import blas_threads
from .config import SEED_CLAIMS, check_config
from .report import build_report, write_report
from .result import CLOSED, PASSIVE, PUBLISHED, DesignEntry, Reproduction, floor_delay, verification_dict

__all__ = ["reproduce", "run_reproduction"]


def _design(
    car: QuarterCar,
    act: HydraulicActuator,
    unc: Uncertainty,
    cfg: dict[str, Any],
    method: str,
    delay: float,
    search_delay: bool = True,
) -> MasterDesign:
    return design_master(
        car,
        act,
        unc,
        delay=delay,
        zmax=cfg["zmax"],
        umax=cfg["umax"],
        eps=cfg["eps"],
        method=method,
        grid=cfg["verify_grid"],
        search_delay=search_delay,
    )


def _certified_gamma_curves(
    car: QuarterCar, act: HydraulicActuator, unc: Uncertainty, cfg: dict[str, Any], bar: Callable[..., Any]
) -> dict[str, Any]:
    """Certified gamma against delay: each method re-solved at each delay of the
    grid (analysis.gamma_vs_delay). The LMI certificate is kept only where its
    blocks, rebuilt in numpy, are negative definite (synthesis does that check);
    the full verification of the designs actually used is done elsewhere."""
    n = cfg["gamma_curve_points"]
    if n == 0:
        return {}
    delays = np.linspace(0.0, cfg["delay_sweep_max"], n + 1)[1:]  # the delay methods need tau > 0
    methods = ["seed"] + [m for m in cfg["methods"] if m in ("wirtinger",)]
    out = {}
    with bar(len(methods) * n, "certified gamma") as b:
        for m in methods:

            def g(t, m=m):
                try:
                    return design_master(
                        car,
                        act,
                        unc,
                        delay=float(t),
                        zmax=cfg["zmax"],
                        umax=cfg["umax"],
                        eps=cfg["eps"],
                        method=m,
                        verify=False,
                        search_delay=False,
                    ).gamma
                except SolverError:
                    return None
                finally:
                    b.update(1)

            c = an.gamma_vs_delay(g, delays, refine=0)
            out[m] = {
                "delays": [float(v) for v in c.delays],
                "gamma": [finite_or_none(v) for v in c.gammas],
                "largest_certified_delay_on_grid": float(c.largest_delay),
            }
    return out


def _outcome(method: str, delay: float, fn: Callable) -> tuple[Any, dict]:
    t0 = time.perf_counter()
    out: dict[str, Any] = {"method": method, "delay": delay}
    try:
        d = fn()
    except InfeasibleDesignError as e:
        out.update(certified=False, status="infeasible", message=str(e), largest_certified_delay=e.largest_delay)
        d = None
    except DesignVerificationError as e:
        out.update(
            certified=False,
            status="verification failed",
            message=str(e).splitlines()[0],
            verification=verification_dict(e.report),
        )
        d = None
    except SolverError as e:
        out.update(certified=False, status="solver error", message=str(e))
        d = None
    else:
        out.update(
            certified=bool(d.certificate and d.verification is not None and d.verification.passed),
            verified=bool(d.verification is not None and d.verification.passed),
            status=d.status,
            gamma=d.gamma,
            K=d.K,
            certificate=d.certificate,
            verification=verification_dict(d.verification),
            solve_time=d.solve_time,
            notes=d.notes,
        )
    out["seconds"] = time.perf_counter() - t0
    return d, out


def _sweep(
    car: QuarterCar, act: HydraulicActuator, verts: list, Ks: dict[str, Any], delays: np.ndarray, points: int, bar: Any
) -> dict[str, Any]:
    """Max over the vertices of the rightmost root and the swept Hinf norm of each gain, per delay."""
    models = [an.linear_model(car, act, ms, mu) for ms, mu in verts]
    out: dict[str, Any] = {"delays": delays}
    for name, K in Ks.items():
        k = np.asarray(K, float).reshape(1, -1)
        roots, norms = [], []
        for d in delays:
            worst, hmax = -math.inf, 0.0
            for m in models:
                A1 = m.B @ k
                if d == 0:
                    r = complex(np.max(np.linalg.eigvals(m.A + A1).real))
                else:
                    r = an.characteristic_roots_dde(m.A, A1, float(d), N=20)[0]
                worst = max(worst, r.real)
                if worst < 0:
                    h, _ = an.hinf_norm_dde(m.A, A1, m.B1, m.C1, float(d), points=points, check_stability=False)
                    hmax = max(hmax, h)
            roots.append(worst)
            norms.append(hmax if worst < 0 else math.inf)
            bar.update(1)
        out[name] = {"rightmost_root": np.array(roots), "hinf": np.array(norms)}
    return out


def _seed_at_largest(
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
        d2, o2 = _outcome("seed", d_cert, lambda d=d_cert: _design(car, act, unc, cfg, "seed", d, search_delay=False))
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
    car: QuarterCar,
    act: HydraulicActuator,
    unc: Uncertainty,
    cfg: dict[str, Any],
    say: Callable[[str], None],
    n_stages: int,
    timing: dict[str, float],
) -> tuple[dict, list, list, DesignEntry | None]:
    """Stages 1-2: the seed's method at the spec, then the certified designs and the primary one."""
    t0 = time.perf_counter()
    tau = cfg["delay"]
    tau_run = floor_delay(tau, cfg["dt"])
    say(
        f"[1/{n_stages}] synthesis at the seed spec: method seed, delay {tau * 1e3:g} ms, "
        f"mass box +-{unc.ms:g}/+-{unc.mu:g} kg"
    )
    seed_d, spec = _outcome("seed", tau, lambda: _design(car, act, unc, cfg, "seed", tau))
    timing["synthesis_spec"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    designs: list[DesignEntry] = []
    other: list[dict[str, Any]] = []
    if seed_d is not None:
        designs.append(DesignEntry("seed", "seed", seed_d, tau_run, "seed method at the spec delay"))
    else:
        designs, other = _seed_at_largest(car, act, unc, cfg, spec, say, n_stages)
    d_chk = floor_delay(cfg["seed_check_delay"], cfg["dt"])
    if d_chk > 0 and all(abs(de.run_delay - d_chk) > 1e-12 for de in designs):
        say(f"[2/{n_stages}] seed method at the check delay {d_chk * 1e3:g} ms (to compare with the published K)")
        d4, o4 = _outcome("seed", d_chk, lambda: _design(car, act, unc, cfg, "seed", d_chk, search_delay=False))
        o4["role"] = "check"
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
    for m in cfg["methods"]:
        say(f"[2/{n_stages}] method {m} at the spec delay {tau * 1e3:g} ms")
        d3, o3 = _outcome(m, tau, lambda m=m: _design(car, act, unc, cfg, m, tau, search_delay=False))
        other.append(o3)
        if d3 is not None and o3.get("verified"):
            designs.append(DesignEntry(m, m, d3, tau_run, f"{m} method at the spec delay"))
    # primary: certified at the spec delay first, else the seed method at its largest delay
    at_spec = [d for d in designs if abs(d.design.delay - tau) < 1e-12 and d.design.certificate]
    primary = at_spec[0] if at_spec else (designs[0] if designs else None)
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
        ms_ctl = MasterSlave(de.K, h1=cfg["h1"], gamma_tau=cfg["gamma_tau"])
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


def _analysis_stage(
    car: QuarterCar,
    act: HydraulicActuator,
    unc: Uncertainty,
    verts: list,
    cfg: dict[str, Any],
    designs: list,
    runs: dict,
    bar: Callable[..., Any],
) -> tuple[dict, dict]:
    """Stage 4: the published K's verdict, gamma and rightmost root against delay, certified gamma curves."""
    tau = cfg["delay"]
    pub_rep = an.verify(
        SEED_K, car, act, unc, tau, SEED_CLAIMS["gamma_min"], grid=cfg["verify_grid"], raise_on_fail=False
    )
    pub_runs = [runs[(PUBLISHED, i)] for i in range(len(verts))]
    published = {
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
    Ks = {de.name: de.K for de in designs}
    Ks[PUBLISHED] = SEED_K
    delays = np.linspace(0.0, cfg["delay_sweep_max"], cfg["delay_sweep_points"])
    with bar(len(Ks) * len(delays), "delay sweep") as b:
        sweep = _sweep(car, act, verts, Ks, delays, 300, b)
    sweep["certified_gamma"] = _certified_gamma_curves(car, act, unc, cfg, bar)
    return published, sweep


def run_reproduction(
    out_dir: str | None = None, *, log: Callable[[str], None] | None = None, progress: bool = False, **overrides: Any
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
    car, act = QuarterCar(), HydraulicActuator()
    unc = Uncertainty(cfg["ms_uncertainty"], cfg["mu_uncertainty"])
    verts = unc.vertices(car)
    n_stages = 6 if cfg["figures"] else 5
    with blas_threads(1):
        spec, other, designs, primary = _design_stage(car, act, unc, cfg, say, n_stages, timing)
        t0 = time.perf_counter()
        runs, adaptation = _bump_stage(car, act, verts, cfg, designs, primary, bar, say, n_stages)
        timing["bump_runs"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        say(
            f"[4/{n_stages}] analysis: published K at {cfg['delay'] * 1e3:g} ms, gamma and rightmost root against delay"
        )
        published, sweep = _analysis_stage(car, act, unc, verts, cfg, designs, runs, bar)
        timing["analysis"] = time.perf_counter() - t0
    rep = Reproduction(cfg, car, act, unc, verts, designs, primary, runs, published, adaptation, sweep)
    say(f"[5/{n_stages}] report")
    rep.report = build_report(rep, spec, other, timing)
    if cfg["figures"] and out_dir is not None:
        t0 = time.perf_counter()
        say(f"[6/{n_stages}] figures")
        from .figures import write_all

        paths = write_all(rep, out_dir, progress=progress)
        rep.report["figures"] = [os.path.basename(p) for p in paths]
        timing["figures"] = time.perf_counter() - t0
    rep.report["timing"] = dict(timing, total=sum(timing.values()))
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
