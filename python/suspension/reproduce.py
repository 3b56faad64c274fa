"""The seed's section IV, end to end: design, bump runs, figures and a report.

``reproduce(out_dir, **overrides)`` runs the steps of issue 4 and writes
``report.md``, ``report.json`` and the figures (``docs/reproduce.md`` explains
what they mean):

1. synthesis at the seed's spec with the seed's method (Theorem 2, corrected);
   if it cannot certify the spec delay, the largest certified delay;
2. the certified design(s): the seed's method at its largest certified delay
   (when the spec delay is not certified) and each less conservative method of
   ``methods`` at the spec delay, each verified by ``suspension.analysis``;
   the seed's isolated bump at the four polytope vertices with the
   master-slave loop, the passive car and the closed valve;
3. the seed's published K under the same conditions (spec delay);
4. adaptation with a true valve time constant different from the nominal 1/30 s.

Every option has the seed's value by default (:data:`DEFAULTS`); the CLI
(``suspension reproduce``) and its ``--config`` TOML use the same keys.
"""
from __future__ import annotations

import json
import math
import os
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

import numpy as np

from .controllers import SEED_K, MasterSlave, Passive, ValveCommand
from .errors import DesignVerificationError, InfeasibleDesignError, SolverError
from .params import HydraulicActuator, QuarterCar, Uncertainty, check_finite, check_nonnegative, check_positive
from .roads import KMH, bump
from .simulate import SimResult, simulate

__all__ = ["reproduce", "run_reproduction", "Reproduction", "DEFAULTS", "OPTION_HELP", "SEED_CLAIMS", "check_config"]

#: The seed's numbers (section IV) that the report sets beside ours.
SEED_CLAIMS = {
    "gamma_min": 7.6986,
    "K": [float(v) for v in SEED_K],
    "max_deflection": 0.028,
    "zmax": 0.08,
    "max_tire_ratio": 0.205,
    "valve_limit": 0.01,
    "tau_hat_final": 0.0333,
}

#: Options of reproduce() with the seed's values; the CLI and --config use the same keys.
DEFAULTS: dict[str, Any] = {
    "delay": 0.005,
    "ms_uncertainty": 195.0,
    "mu_uncertainty": 25.0,
    "zmax": 0.08,
    "umax": 1500.0,
    "eps": 1.0,
    "methods": ["wirtinger"],
    "seed_check_delay": 0.002,
    "bump_height": 0.06,
    "bump_frequency": 8.0,
    "speed_kmh": 45.0,
    "t_end": 3.0,
    "dt": 1e-4,
    "decimate": 10,
    "h1": 200.0,
    "gamma_tau": 0.05,
    "true_valve_tau": 0.05,
    "delay_sweep_max": 0.008,
    "delay_sweep_points": 17,
    "gamma_curve_points": 8,
    "freq_points": 400,
    "verify_grid": 3,
    "figures": True,
}

#: One line per option, with its unit (used by ``--help`` and docs/reproduce.md).
OPTION_HELP: dict[str, str] = {
    "delay": "input delay tau of the master [s] (seed: 0.005)",
    "ms_uncertainty": "half-width of the sprung-mass box |d ms| [kg] (seed: 195)",
    "mu_uncertainty": "half-width of the unsprung-mass box |d mu| [kg] (seed: 25)",
    "zmax": "suspension deflection bound [m] (seed: 0.08)",
    "umax": "bound on the master output |K x| [m*sqrt(Pa)] (seed: 1500, printed as N; docs/model.md erratum 13)",
    "eps": "disturbance-energy level epsilon of Theorem 2 [-] (seed: 1)",
    "methods": "less conservative synthesis methods tried at the spec delay, comma separated, from "
               "wirtinger, direct, brl; empty for none (default: wirtinger)",
    "seed_check_delay": "extra delay at which the seed's method is also run, to compare its gamma and K with the "
                        "published ones [s] (default 0.002; 0 = off)",
    "bump_height": "bump height h [m] (seed: 0.06)",
    "bump_frequency": "bump frequency f [Hz] (seed: 8)",
    "speed_kmh": "vehicle speed [km/h]; sets the bump length v/f (seed: 45)",
    "t_end": "length of each bump run [s] (default 3)",
    "dt": "integration step [s] (default 1e-4); delays are rounded down to a multiple of it",
    "decimate": "keep every n-th sample of the trajectories [-] (default 10)",
    "h1": "slave error decay rate h1 [1/s] (default 200, docs/model.md sec. 6.3)",
    "gamma_tau": "adaptation gain gamma_tau of the slave [-] (default 0.05, docs/model.md sec. 6.3)",
    "true_valve_tau": "true valve time constant of the adaptation run [s] (default 0.05; nominal 1/30)",
    "delay_sweep_max": "largest delay of the gamma / rightmost-root sweep [s] (default 0.008)",
    "delay_sweep_points": "number of delays in that sweep [-] (default 17)",
    "gamma_curve_points": "delays (evenly spaced in (0, delay_sweep_max]) at which the seed's method and the "
                          "wirtinger method are re-solved for the certified gamma-against-delay curve [-] "
                          "(default 8; 0 = off)",
    "freq_points": "frequencies in the frequency-response figure [-] (default 400)",
    "verify_grid": "mass-grid size n (n x n) of each design's verification [-] (default 3)",
    "figures": "write the PNG figures (true/false; default true)",
}

_METHODS_OK = ("wirtinger", "direct", "brl", "seed")


# ---------------------------------------------------------------- configuration
def _as_bool(name: str, v: Any) -> bool:
    if isinstance(v, bool):
        return v
    if isinstance(v, str) and v.strip().lower() in ("true", "yes", "1", "on", "false", "no", "0", "off"):
        return v.strip().lower() in ("true", "yes", "1", "on")
    raise ValueError(f"{name} must be true or false, got {v!r}")


def _as_float(name: str, v: Any, *, positive: bool = True, nonneg: bool = False) -> float:
    if nonneg:
        return check_nonnegative(name, v)
    return check_positive(name, v) if positive else check_finite(name, v)


def _as_int(name: str, v: Any, lo: int) -> int:
    if isinstance(v, bool):
        raise ValueError(f"{name} must be an integer, got {v!r}")
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an integer, got {v!r}") from None
    if not f.is_integer() or f < lo:
        raise ValueError(f"{name} must be an integer >= {lo}, got {v!r}")
    return int(f)


def _as_methods(v: Any) -> list[str]:
    if isinstance(v, str):
        items = [s.strip() for s in v.split(",") if s.strip()]
    elif isinstance(v, (list, tuple)):
        items = [str(s).strip() for s in v]
    else:
        raise ValueError(f"methods must be a list of method names, got {v!r}")
    for m in items:
        if m not in _METHODS_OK:
            raise ValueError(f"methods: unknown method {m!r} (choose from wirtinger, direct, brl)")
    return [m for m in items if m != "seed"]


def check_config(overrides: Optional[dict] = None) -> dict:
    """DEFAULTS updated with ``overrides``, validated; ValueError names the bad key."""
    cfg = dict(DEFAULTS)
    for k, v in (overrides or {}).items():
        if k not in DEFAULTS:
            raise ValueError(f"unknown option {k!r} (known: {', '.join(DEFAULTS)})")
        cfg[k] = v
    for k in ("ms_uncertainty", "mu_uncertainty"):
        cfg[k] = _as_float(k, cfg[k], nonneg=True)
    cfg["delay"] = _as_float("delay", cfg["delay"], nonneg=True)
    cfg["true_valve_tau"] = _as_float("true_valve_tau", cfg["true_valve_tau"])
    cfg["seed_check_delay"] = _as_float("seed_check_delay", cfg["seed_check_delay"], nonneg=True)
    for k in ("zmax", "umax", "eps", "bump_height", "bump_frequency", "speed_kmh", "t_end", "dt", "h1",
              "delay_sweep_max"):
        cfg[k] = _as_float(k, cfg[k])
    cfg["gamma_tau"] = _as_float("gamma_tau", cfg["gamma_tau"], nonneg=True)
    cfg["decimate"] = _as_int("decimate", cfg["decimate"], 1)
    cfg["delay_sweep_points"] = _as_int("delay_sweep_points", cfg["delay_sweep_points"], 2)
    cfg["freq_points"] = _as_int("freq_points", cfg["freq_points"], 10)
    cfg["gamma_curve_points"] = _as_int("gamma_curve_points", cfg["gamma_curve_points"], 0)
    cfg["verify_grid"] = _as_int("verify_grid", cfg["verify_grid"], 0)
    cfg["methods"] = _as_methods(cfg["methods"])
    cfg["figures"] = _as_bool("figures", cfg["figures"])
    if cfg["dt"] > cfg["t_end"]:
        raise ValueError(f"dt={cfg['dt']!r} must not exceed t_end={cfg['t_end']!r}")
    if cfg["delay"] >= cfg["t_end"]:
        raise ValueError(f"delay={cfg['delay']!r} must be shorter than t_end={cfg['t_end']!r}")
    car = QuarterCar()
    if cfg["ms_uncertainty"] >= car.ms or cfg["mu_uncertainty"] >= car.mu:
        raise ValueError(f"the mass box must stay inside the masses (ms < {car.ms}, mu < {car.mu} kg)")
    return cfg


# --------------------------------------------------------------------- helpers
def blas_threads(n: int = 1):
    """Limit the BLAS threads of numpy and scipy inside the block (threadpoolctl).

    The analysis solves many tiny eigenproblems; with threaded OpenBLAS on a
    loaded 2-core machine each one is 10-50x slower.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=int(n), user_api="blas")


def _finite(x: Any) -> Optional[float]:
    """A JSON-safe float: None for NaN / inf."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _jsonable(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return [_jsonable(v) for v in o.tolist()]
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, complex):
        return [_finite(o.real), _finite(o.imag)]
    if isinstance(o, (float, np.floating)):
        return _finite(o)
    return o


def _floor_delay(d: float, dt: float) -> float:
    """The largest whole multiple of dt that is <= d (to 1e-9 relative)."""
    n = math.floor(d / dt + 1e-9)
    return n * dt


def vertex_label(ms: float, mu: float, car: QuarterCar = QuarterCar()) -> str:
    dms, dmu = ms - car.ms, mu - car.mu
    return f"ms={ms:g} kg ({dms:+g}), mu={mu:g} kg ({dmu:+g})"


def _verification_dict(rep) -> Optional[dict]:
    if rep is None:
        return None
    return {
        "passed": rep.passed,
        "delay": rep.delay,
        "gamma": rep.gamma,
        "worst_root": rep.worst_root,
        "max_hinf": rep.max_hinf,
        "delay_margin": rep.delay_margin,
        "lmi_margin": rep.lmi_margin,
        "checks": dict(rep.checks),
        "failures": list(rep.failures),
        "points": [list(p) for p in rep.points],
        "roots": [[r.real, r.imag] for r in rep.roots],
        "hinf": list(rep.hinf),
    }


# ---------------------------------------------------------------------- result
@dataclass
class DesignEntry:
    """One design used by the reproduction: the MasterDesign and the delay it is run at."""

    name: str
    method: str
    design: Any  # suspension.synthesis.MasterDesign
    run_delay: float
    role: str

    @property
    def K(self) -> np.ndarray:
        return self.design.K

    @property
    def label(self) -> str:
        return f"master-slave, {self.method} K ({self.run_delay * 1e3:.3g} ms)"


@dataclass
class Reproduction:
    """Everything a reproduction computed: config, designs, runs and the report dict.

    ``runs[(label, i)]`` is the SimResult of controller ``label`` at vertex i of
    ``vertices``; ``plot(name, ax=None)`` redraws one figure of
    :mod:`suspension.figures` (e.g. ``"fig4"``) in a notebook.
    """

    config: dict
    car: QuarterCar
    actuator: HydraulicActuator
    uncertainty: Uncertainty
    vertices: list
    designs: list
    primary: Optional[DesignEntry]
    runs: dict
    published: dict
    adaptation: Optional[SimResult]
    delay_sweep: dict
    report: dict = field(default_factory=dict)

    def plot(self, name: str, ax=None):
        from . import figures

        return figures.FIGURES[name][1](self, ax=ax)

    def run(self, label: str, vertex: int) -> SimResult:
        return self.runs[(label, vertex)]

    @property
    def labels(self) -> list:
        seen = []
        for lab, _ in self.runs:
            if lab not in seen:
                seen.append(lab)
        return seen


PASSIVE = "passive"
CLOSED = "closed valve"
PUBLISHED = "published K"


# ------------------------------------------------------------------- the steps
def _design(design_master, car, act, unc, cfg, method, delay, search_delay=True):
    return design_master(car, act, unc, delay=delay, zmax=cfg["zmax"], umax=cfg["umax"], eps=cfg["eps"],
                         method=method, grid=cfg["verify_grid"], search_delay=search_delay)


def _certified_gamma_curves(design_master, car, act, unc, cfg, bar) -> dict:
    """Certified gamma against delay: each method re-solved at each delay of the
    grid (analysis.gamma_vs_delay). The LMI certificate is kept only where its
    blocks, rebuilt in numpy, are negative definite (synthesis does that check);
    the full verification of the designs actually used is done elsewhere."""
    from .analysis import gamma_vs_delay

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
                    return design_master(car, act, unc, delay=float(t), zmax=cfg["zmax"], umax=cfg["umax"],
                                         eps=cfg["eps"], method=m, verify=False, search_delay=False).gamma
                except SolverError:
                    return None
                finally:
                    b.update(1)

            c = gamma_vs_delay(g, delays, refine=0)
            out[m] = {"delays": [float(v) for v in c.delays], "gamma": [_finite(v) for v in c.gammas],
                      "largest_certified_delay_on_grid": float(c.largest_delay)}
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
        out.update(certified=False, status="verification failed", message=str(e).splitlines()[0],
                   verification=_verification_dict(e.report))
        d = None
    except SolverError as e:
        out.update(certified=False, status="solver error", message=str(e))
        d = None
    else:
        out.update(certified=bool(d.certificate and d.verification is not None and d.verification.passed),
                   verified=bool(d.verification is not None and d.verification.passed),
                   status=d.status, gamma=d.gamma, K=d.K, certificate=d.certificate,
                   verification=_verification_dict(d.verification), solve_time=d.solve_time, notes=d.notes)
    out["seconds"] = time.perf_counter() - t0
    return d, out


def _sweep(car, act, verts, Ks: dict, delays: np.ndarray, points: int, bar) -> dict:
    """Max over the vertices of the rightmost root and the swept Hinf norm of each gain, per delay."""
    from . import analysis as an

    models = [an.linear_model(car, act, ms, mu) for ms, mu in verts]
    out = {"delays": delays}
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


def _settle_time(t: np.ndarray, y: np.ndarray, target: float, rel: float = 0.02) -> Optional[float]:
    """First time after which |y - target| <= rel*|target| for good; None if never."""
    bad = np.abs(y - target) > rel * abs(target)
    if not bad.any():
        return float(t[0])
    i = int(np.nonzero(bad)[0][-1])
    return float(t[i + 1]) if i + 1 < len(t) else None


def run_reproduction(out_dir: Optional[str] = None, *, log: Optional[Callable[[str], None]] = None,
                     progress: bool = False, **overrides) -> Reproduction:
    """Run the steps of the reproduction; write report.md / report.json / figures to ``out_dir``
    (None: nothing is written).  ``log`` receives one line per stage; ``progress`` shows tqdm bars."""
    cfg = check_config(overrides)
    say = log or (lambda s: None)
    from tqdm.auto import tqdm

    from .synthesis import design_master

    def bar(total, desc):
        return tqdm(total=total, desc=desc, disable=not progress, leave=False, unit="step")

    if out_dir is not None:
        os.makedirs(out_dir, exist_ok=True)
    timing: dict[str, float] = {}
    car, act = QuarterCar(), HydraulicActuator()
    unc = Uncertainty(cfg["ms_uncertainty"], cfg["mu_uncertainty"])
    verts = unc.vertices(car)
    dt, tau = cfg["dt"], cfg["delay"]
    tau_run = _floor_delay(tau, dt)
    road = bump(cfg["bump_height"], cfg["bump_frequency"], cfg["speed_kmh"] * KMH)
    n_stages = 6 if cfg["figures"] else 5

    with blas_threads(1):
        # 1. synthesis at the seed spec
        t0 = time.perf_counter()
        say(f"[1/{n_stages}] synthesis at the seed spec: method seed, delay {tau * 1e3:g} ms, "
            f"mass box +-{unc.ms:g}/+-{unc.mu:g} kg")
        seed_d, spec = _outcome("seed", tau, lambda: _design(design_master, car, act, unc, cfg, "seed", tau))
        timing["synthesis_spec"] = time.perf_counter() - t0

        # 2. the certified designs
        t0 = time.perf_counter()
        designs: list[DesignEntry] = []
        other: list[dict] = []
        if seed_d is not None:
            designs.append(DesignEntry("seed", "seed", seed_d, tau_run, "seed method at the spec delay"))
        else:
            largest = spec.get("largest_certified_delay")
            d_cert = _floor_delay(largest, dt) if largest else 0.0
            # the delay search is a coarse bisection at a loose gamma; if the full design at that
            # delay fails, step down (at most 4 times, 5 % each) and say so in the report
            for _attempt in range(5):
                if d_cert <= 0:
                    break
                say(f"[2/{n_stages}] seed method at its largest certified delay {d_cert * 1e3:g} ms")
                d2, o2 = _outcome("seed", d_cert, lambda: _design(design_master, car, act, unc, cfg, "seed", d_cert,
                                                                  search_delay=False))
                other.append(o2)
                if d2 is not None and o2.get("verified"):
                    designs.append(DesignEntry(f"seed@{d_cert * 1e3:.4g}ms", "seed", d2, d_cert,
                                               "seed method at its largest certified delay"))
                    spec["largest_designed_delay"] = d_cert
                    break
                d_cert = _floor_delay(0.95 * d_cert, dt)
        d_chk = _floor_delay(cfg["seed_check_delay"], dt)
        if d_chk > 0 and all(abs(de.run_delay - d_chk) > 1e-12 for de in designs):
            say(f"[2/{n_stages}] seed method at the check delay {d_chk * 1e3:g} ms (to compare with the published K)")
            d4, o4 = _outcome("seed", d_chk, lambda: _design(design_master, car, act, unc, cfg, "seed", d_chk,
                                                             search_delay=False))
            o4["role"] = "check"
            other.append(o4)
            if d4 is not None and o4.get("verified"):
                designs.append(DesignEntry(f"seed@{d_chk * 1e3:.4g}ms", "seed", d4, d_chk,
                                           "seed method at the check delay (compare with the published K)"))
        for m in cfg["methods"]:
            say(f"[2/{n_stages}] method {m} at the spec delay {tau * 1e3:g} ms")
            d3, o3 = _outcome(m, tau, lambda: _design(design_master, car, act, unc, cfg, m, tau, search_delay=False))
            other.append(o3)
            if d3 is not None and o3.get("verified"):
                designs.append(DesignEntry(m, m, d3, tau_run, f"{m} method at the spec delay"))
        timing["synthesis_designs"] = time.perf_counter() - t0
        # primary: certified at the spec delay first, else the seed method at its largest delay
        at_spec = [d for d in designs if abs(d.design.delay - tau) < 1e-12 and d.design.certificate]
        primary = at_spec[0] if at_spec else (designs[0] if designs else None)

        # 2-4. bump runs
        t0 = time.perf_counter()
        jobs = []
        for de in designs:
            ms_ctl = MasterSlave(de.K, h1=cfg["h1"], gamma_tau=cfg["gamma_tau"])
            jobs += [(de.label, i, ms_ctl, de.run_delay, act) for i in range(len(verts))]
        jobs += [(PASSIVE, i, Passive(), 0.0, act) for i in range(len(verts))]
        jobs += [(CLOSED, i, ValveCommand(0.0), 0.0, act) for i in range(len(verts))]
        pub_ctl = MasterSlave(SEED_K, h1=cfg["h1"], gamma_tau=cfg["gamma_tau"])
        jobs += [(PUBLISHED, i, pub_ctl, tau_run, act) for i in range(len(verts))]
        say(f"[3/{n_stages}] bump runs: {len(jobs)} runs of {cfg['t_end']:g} s at dt {dt:g} s "
            f"(4 vertices x {len(designs)} design(s) + passive + closed valve + published K)")
        runs: dict = {}
        with bar(len(jobs) + 1, "bump runs") as b:
            for lab, i, ctl, d, a in jobs:
                ms, mu = verts[i]
                runs[(lab, i)] = simulate(car.replace(ms=ms, mu=mu), a, ctl, road, t_end=cfg["t_end"], dt=dt,
                                          delay=d, decimate=cfg["decimate"], zmax=cfg["zmax"])
                b.update(1)
            adaptation = None
            if primary is not None:
                ctl = MasterSlave(primary.K, h1=cfg["h1"], gamma_tau=cfg["gamma_tau"], tau_hat0=1.0 / 30.0)
                adaptation = simulate(car, act.replace(tau=cfg["true_valve_tau"]), ctl, road, t_end=cfg["t_end"],
                                      dt=dt, delay=primary.run_delay, decimate=cfg["decimate"], zmax=cfg["zmax"])
            b.update(1)
        timing["bump_runs"] = time.perf_counter() - t0

        # published K: stability verdict
        t0 = time.perf_counter()
        say(f"[4/{n_stages}] analysis: published K at {tau * 1e3:g} ms, gamma and rightmost root against delay")
        from . import analysis as an

        pub_rep = an.verify(SEED_K, car, act, unc, tau, SEED_CLAIMS["gamma_min"], grid=cfg["verify_grid"],
                            raise_on_fail=False)
        pub_runs = [runs[(PUBLISHED, i)] for i in range(len(verts))]
        published = {
            "K": SEED_K,
            "delay": tau,
            "stable": bool(pub_rep.worst_root < 0),
            "verdict": "stable" if pub_rep.worst_root < 0 else "unstable",
            "delay_margin": pub_rep.delay_margin,
            "vertex_roots": [[r.real, r.imag] for r in pub_rep.roots[: len(verts)]],
            "verification": _verification_dict(pub_rep),
            "runs_diverged": [r.diverged for r in pub_runs],
            "diverged_at": [r.diverged_at for r in pub_runs],
        }
        Ks = {de.name: de.K for de in designs}
        Ks[PUBLISHED] = SEED_K
        delays = np.linspace(0.0, cfg["delay_sweep_max"], cfg["delay_sweep_points"])
        with bar(len(Ks) * len(delays), "delay sweep") as b:
            sweep = _sweep(car, act, verts, Ks, delays, 300, b)
        sweep["certified_gamma"] = _certified_gamma_curves(design_master, car, act, unc, cfg, bar)
        timing["analysis"] = time.perf_counter() - t0

    rep = Reproduction(cfg, car, act, unc, verts, designs, primary, runs, published, adaptation, sweep)
    say(f"[5/{n_stages}] report")
    rep.report = _build_report(rep, spec, other, timing)
    if cfg["figures"] and out_dir is not None:
        t0 = time.perf_counter()
        say(f"[6/{n_stages}] figures")
        from . import figures

        paths = figures.write_all(rep, out_dir, progress=progress)
        rep.report["figures"] = [os.path.basename(p) for p in paths]
        timing["figures"] = time.perf_counter() - t0
    rep.report["timing"] = dict(timing, total=sum(timing.values()))
    if out_dir is not None:
        _write(rep.report, out_dir)
    return rep


def reproduce(out_dir: Optional[str] = "results", **overrides) -> dict:
    """Redo the seed's section IV and write report.md, report.json and figures to ``out_dir``.

    ``overrides``: any key of :data:`DEFAULTS` (e.g. ``t_end=0.5``), plus
    ``log`` (a callable taking one line per stage) and ``progress`` (tqdm bars).
    Returns the report as a dict (the content of report.json).
    """
    return run_reproduction(out_dir, **overrides).report


# ---------------------------------------------------------------------- report
def _max_over(runs: list, attr: str) -> float:
    return float(max(getattr(r.metrics, attr) for r in runs))


def _build_report(rep: Reproduction, spec: dict, other: list, timing: dict) -> dict:
    cfg, verts, car = rep.config, rep.vertices, rep.car
    tau = cfg["delay"]
    runs_out = []
    for (lab, i), r in rep.runs.items():
        m = r.metrics
        runs_out.append({
            "controller": lab, "vertex": list(verts[i]), "delay": r.delay,
            "diverged": r.diverged, "diverged_at": m.diverged_at,
            "metrics": m.as_dict(),
        })
    P = rep.primary
    claims = []
    seedv = SEED_CLAIMS
    pub = rep.published
    e_bump = "the seed does not print its bump formula (docs/model.md sec. 4, M15 assumed)"

    chk = next((de for de in rep.designs if de.role.startswith("seed method at the check")), None)
    chk_txt = ""
    if chk is not None:
        rel = float(np.max(np.abs(chk.K - SEED_K) / np.abs(SEED_K)))
        chk_txt = (f"; at tau = {chk.run_delay * 1e3:.4g} ms the seed's method gives gamma {chk.design.gamma:.5g} and "
                   f"K = [{', '.join(f'{v:.4g}' for v in chk.K)}], within {rel:.1%} of the published K "
                   f"(entry-wise), so the published design matches the method at {chk.run_delay * 1e3:.4g} ms, "
                   f"not at {tau * 1e3:.4g} ms")
    # gamma_min
    best_gamma = P.design.gamma if P is not None else math.nan
    seed_txt = ("certified at %.4g ms, gamma %.5g" % (tau * 1e3, spec["gamma"])) if spec.get("certified") else (
        "seed method infeasible at %.4g ms; largest certified delay %s" % (
            tau * 1e3, "%.4g ms" % (spec["largest_certified_delay"] * 1e3) if spec.get("largest_certified_delay") else "none"))
    g_ok = spec.get("certified") and abs(spec["gamma"] - seedv["gamma_min"]) <= 0.01 * seedv["gamma_min"]
    claims.append({
        "id": "gamma_min", "claim": "minimum guaranteed Hinf level gamma_min at tau = 5 ms", "unit": "-",
        "seed": seedv["gamma_min"], "ours": best_gamma,
        "ours_text": seed_txt + ("; used design: %s at %.4g ms, gamma %.5g (swept norm %.4g)" % (
            P.method, P.design.delay * 1e3, P.design.gamma, P.design.verification.max_hinf) if P is not None else ""),
        "agrees": bool(g_ok),
        "why": "" if g_ok else (
            "the seed's Theorem 2, correctly transcribed, has no solution at the spec delay and the published K "
            "is not even stable there (docs/model.md errata 5, 11); gamma_min = 7.6986 cannot be certified at that delay. "
            "Our gamma is a certified upper bound of another method or delay" + chk_txt),
    })
    # K
    k_ok = P is not None and np.allclose(P.K, SEED_K, rtol=0.02)
    claims.append({
        "id": "K", "claim": "state-feedback gain K", "unit": "m*sqrt(Pa) per state unit",
        "seed": seedv["K"], "ours": None if P is None else P.K,
        "ours_text": "none certified" if P is None else f"{P.method} at {P.run_delay * 1e3:.4g} ms",
        "agrees": bool(k_ok),
        "why": "" if k_ok else (
            "the published K is unstable at %.4g ms (rightmost root Re %.4g 1/s, delay margin %.4g ms; "
            "docs/model.md erratum 11), so ours is a different, verified gain" % (
                tau * 1e3, pub["verification"]["worst_root"], pub["delay_margin"] * 1e3)) + chk_txt,
    })
    ms_runs = [rep.runs[(P.label, i)] for i in range(len(verts))] if P is not None else []
    ok_runs = [r for r in ms_runs if not r.diverged]

    def per_design(attr):
        parts = []
        for de in rep.designs:
            rs = [rep.runs[(de.label, i)] for i in range(len(verts))]
            if any(r.diverged for r in rs):
                parts.append(f"{de.name}: diverged")
            else:
                parts.append(f"{de.name}: {_max_over(rs, attr):.4g}")
        return "max over the vertices, " + "; ".join(parts)

    def meas(attr):
        return _max_over(ok_runs, attr) if ok_runs and len(ok_runs) == len(ms_runs) else math.nan

    # deflection
    dmax = meas("max_deflection")
    d_bound = math.isfinite(dmax) and dmax < cfg["zmax"]
    d_ok = d_bound and abs(dmax - seedv["max_deflection"]) <= 0.15 * seedv["max_deflection"]
    claims.append({
        "id": "max_deflection", "claim": "max suspension deflection 0.028 m < zmax 0.08 m", "unit": "m",
        "seed": seedv["max_deflection"], "bound": cfg["zmax"], "ours": dmax, "bound_holds": bool(d_bound),
        "ours_text": per_design("max_deflection"),
        "agrees": bool(d_ok),
        "why": "" if d_ok else (
            ("the bound holds, the value differs: " if d_bound else "the bound is violated: ")
            + f"our K is not the published one (which is unstable at this delay); {e_bump}; "
              "the bound is measured, not certified, for this bump (docs/model.md erratum 10)"),
    })
    # tire load
    tmax = meas("max_tire_ratio")
    t_bound = math.isfinite(tmax) and tmax < 1.0
    t_ok = t_bound and abs(tmax - seedv["max_tire_ratio"]) <= 0.15 * seedv["max_tire_ratio"]
    pas = [rep.runs[(PASSIVE, i)].metrics.max_tire_ratio for i in range(len(verts))]
    claims.append({
        "id": "max_tire_ratio", "claim": "max dynamic/static tire load ratio 0.205 < 1", "unit": "-",
        "seed": seedv["max_tire_ratio"], "bound": 1.0, "ours": tmax, "bound_holds": bool(t_bound),
        "ours_text": per_design("max_tire_ratio"),
        "agrees": bool(t_ok),
        "why": "" if t_ok else (
            ("the bound holds, the value differs: " if t_bound else "the bound is violated: ")
            + f"with this bump even the passive car reaches {max(pas):.3g}, so 0.205 needs a gentler bump "
              f"than the one we read from the seed ({e_bump}); our K also differs from the published one"),
    })
    # valve
    vmax = meas("max_valve")
    v_ok = math.isfinite(vmax) and vmax <= seedv["valve_limit"]
    claims.append({
        "id": "valve", "claim": "servo-valve displacement within +-0.01 m", "unit": "m",
        "seed": seedv["valve_limit"], "bound": seedv["valve_limit"], "ours": vmax, "bound_holds": bool(v_ok),
        "ours_text": per_design("max_valve"),
        "agrees": bool(v_ok),
        "why": "" if v_ok else "the valve leaves +-0.01 m in our runs",
    })
    # tau_hat
    finals = [r.metrics.final_tau_hat for r in ms_runs]
    worst_f = max(finals, key=lambda v: abs(v - seedv["tau_hat_final"])) if finals else math.nan
    th_ok = math.isfinite(worst_f) and abs(worst_f - seedv["tau_hat_final"]) <= 0.03 * seedv["tau_hat_final"]
    ad = rep.adaptation
    ad_txt = "" if ad is None else (
        f"; with a true valve time constant {cfg['true_valve_tau']:g} s it converges to "
        f"{ad.metrics.final_tau_hat:.4g} s instead (docs/model.md erratum 12)")
    claims.append({
        "id": "tau_hat", "claim": "tau_hat settles back at the set value 0.0333 s", "unit": "s",
        "seed": seedv["tau_hat_final"], "ours": worst_f,
        "ours_text": "final tau_hat at the four vertices (true tau = 1/30 s): "
                     + ", ".join(f"{v:.4g}" for v in finals) + ad_txt,
        "agrees": bool(th_ok),
        "why": ("agrees because the true time constant equals the nominal one; the seed's Fig. 8 excursion is "
                "not reproduced: the corrected law barely moves tau_hat then" if th_ok else
                "tau_hat does not return to 0.0333 s") + ad_txt,
    })
    # published K stable at 5 ms
    claims.append({
        "id": "published_K_stable", "claim": "the published K meets the requirements with the 5 ms input delay",
        "unit": "-", "seed": "stable", "ours": pub["verdict"],
        "ours_text": "rightmost root Re %.4g 1/s; delay margin %.4g ms; bump runs %s" % (
            pub["verification"]["worst_root"], pub["delay_margin"] * 1e3,
            ", ".join("diverged at %.3g s" % t if math.isfinite(t) else "bounded" for t in pub["diverged_at"])),
        "agrees": bool(pub["stable"]),
        "why": "" if pub["stable"] else "the delayed loop with the published K has a root in the right half-plane "
                                        "at %.4g ms (docs/model.md erratum 11)" % (tau * 1e3),
    })
    # smaller body acceleration than the open loop
    if ms_runs and len(ok_runs) == len(ms_runs):
        ratios = [rep.runs[(P.label, i)].metrics.peak_acc / rep.runs[(CLOSED, i)].metrics.peak_acc
                  for i in range(len(verts))]
        ratios_p = [rep.runs[(P.label, i)].metrics.peak_acc / rep.runs[(PASSIVE, i)].metrics.peak_acc
                    for i in range(len(verts))]
        a_ok = max(ratios) < 1.0
        claims.append({
            "id": "body_acc_vs_open_loop", "claim": "smaller peak body acceleration than the open loop at every vertex",
            "unit": "-", "seed": "< 1", "ours": max(ratios),
            "ours_text": "peak |acc| master-slave / closed valve per vertex: " + ", ".join(f"{v:.3g}" for v in ratios)
                         + "; / passive: " + ", ".join(f"{v:.3g}" for v in ratios_p),
            "agrees": bool(a_ok),
            "why": ("agrees against the closed valve (the seed's open loop)" if a_ok else
                    "the master-slave peak is not smaller than the closed valve's at every vertex")
                   + ("; against the passive car the ratio is " + ("< 1" if max(ratios_p) < 1 else ">= 1 at some vertex")),
        })

    designs = []
    for de in rep.designs:
        d = de.design
        designs.append({
            "name": de.name, "label": de.label, "role": de.role, "method": d.method, "design_delay": d.delay,
            "run_delay": de.run_delay, "gamma": d.gamma, "K": d.K, "certificate": d.certificate,
            "status": d.status, "solver": d.solver, "solve_time": d.solve_time, "notes": d.notes,
            "verification": _verification_dict(d.verification),
        })
    sw = rep.delay_sweep
    sweep = {"delays": sw["delays"]}
    for k, v in sw.items():
        if k == "certified_gamma":
            sweep[k] = v
        elif k != "delays":
            sweep[k] = {"rightmost_root": v["rightmost_root"], "hinf": v["hinf"]}
    ad = rep.adaptation
    adaptation = None
    if ad is not None:
        adaptation = {
            "true_valve_tau": cfg["true_valve_tau"], "tau_hat0": 1.0 / 30.0, "design": P.name,
            "vertex": [car.ms, car.mu], "final_tau_hat": ad.metrics.final_tau_hat,
            "settle_time_2pct": _settle_time(ad.t, ad.tau_hat, cfg["true_valve_tau"]),
            "diverged": ad.diverged, "metrics": ad.metrics.as_dict(),
        }
    import importlib.metadata as md

    try:
        version = md.version("suspension")
    except md.PackageNotFoundError:  # pragma: no cover
        version = "unknown"
    return _jsonable({
        "version": version,
        "config": cfg,
        "vertices": [list(v) for v in verts],
        "spec_synthesis": spec,
        "other_syntheses": other,
        "designs": designs,
        "primary_design": None if P is None else P.name,
        "published_k": pub,
        "runs": runs_out,
        "adaptation": adaptation,
        "delay_sweep": sweep,
        "claims": claims,
        "figures": [],
    })


def _fmt(v: Any, unit: str = "") -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _cell(s: Any) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def _markdown(r: dict) -> str:
    cfg = r["config"]
    L = ["# Reproduction of the seed's section IV", "",
         f"suspension {r['version']}; what the numbers mean: docs/reproduce.md. "
         f"Spec: delay {cfg['delay'] * 1e3:g} ms, mass box ±{cfg['ms_uncertainty']:g} / ±{cfg['mu_uncertainty']:g} kg, "
         f"zmax {cfg['zmax']:g} m, umax {cfg['umax']:g} m·√Pa, ε {cfg['eps']:g}; bump {cfg['bump_height'] * 1e3:g} mm, "
         f"{cfg['bump_frequency']:g} Hz, {cfg['speed_kmh']:g} km/h; runs {cfg['t_end']:g} s at dt {cfg['dt']:g} s.", ""]
    s = r["spec_synthesis"]
    L += ["## 1. Synthesis at the seed's spec", ""]
    if s.get("certified"):
        L.append(f"The seed's method certifies {cfg['delay'] * 1e3:g} ms with γ = {s['gamma']:.5g}.")
    else:
        lc = s.get("largest_certified_delay")
        L.append(f"**The seed's method (Theorem 2, corrected) cannot certify {cfg['delay'] * 1e3:g} ms** "
                 f"({s.get('status')}: {s.get('message')}). "
                 + (f"The largest certified delay is **{lc * 1e3:.4g} ms**" if lc else "No delay was certified")
                 + (f"; the largest delay at which the full design (γ bisection and verification) succeeded, on the "
                    f"dt grid, is **{s['largest_designed_delay'] * 1e3:.4g} ms**." if s.get("largest_designed_delay") else "."))
    L += ["", "## 2. Claims of the seed beside this run", "",
          "| claim | seed | ours | agrees | why not / note |", "|---|---|---|---|---|"]
    for c in r["claims"]:
        ours = _fmt(c["ours"]) + (f" ({c['ours_text']})" if c.get("ours_text") else "")
        L.append(f"| {_cell(c['claim'])} | {_cell(_fmt(c['seed']))} | {_cell(ours)} | {'yes' if c['agrees'] else 'no'} | "
                 f"{_cell(c['why'] or '–')} |")
    L += ["", "## 3. Designs and their verification", "",
          "| design | method | delay [ms] | γ | K | certificate | verification |", "|---|---|---|---|---|---|---|"]
    for d in r["designs"]:
        v = d["verification"] or {}
        vt = ("passed" if v.get("passed") else "FAILED") + (
            f": worst root {_fmt(v.get('worst_root'))} 1/s, swept H∞ {_fmt(v.get('max_hinf'))}, "
            f"delay margin {_fmt((v.get('delay_margin') or 0) * 1e3)} ms, LMI margin {_fmt(v.get('lmi_margin'))}")
        L.append(f"| {d['name']} ({d['role']}) | {d['method']} | {d['design_delay'] * 1e3:.4g} | {_fmt(d['gamma'])} | "
                 f"{_fmt(d['K'])} | {'LMI' if d['certificate'] else 'none (direct search)'} | {vt} |")
    for o in r["other_syntheses"]:
        if not o.get("verified"):
            L.append(f"| – | {o['method']} | {o['delay'] * 1e3:.4g} | – | – | – | {o.get('status')}: {o.get('message')} |")
    cg = (r.get("delay_sweep") or {}).get("certified_gamma") or {}
    if cg:
        ms_list = next(iter(cg.values()))["delays"]
        L += ["", "Certified γ against delay (each method re-solved at each delay; – = no certificate):", "",
              "| method | " + " | ".join(f"{d * 1e3:.3g} ms" for d in ms_list) + " |",
              "|---|" + "---|" * len(ms_list)]
        for m, c in cg.items():
            L.append(f"| {m} | " + " | ".join("–" if g is None else f"{g:.4g}" for g in c["gamma"]) + " |")
    p = r["published_k"]
    L += ["", "## 4. The published K", "",
          f"K = {_fmt(p['K'])} at {p['delay'] * 1e3:g} ms: **{p['verdict']}** (rightmost root Re "
          f"{_fmt(p['verification']['worst_root'])} 1/s over the mass box; delay margin {p['delay_margin'] * 1e3:.4g} ms). "
          "Bump runs: " + ", ".join(("diverged at %.3g s" % t) if t is not None else "bounded" for t in p["diverged_at"]) + ".",
          "", "## 5. Bump runs", "",
          "| controller | vertex (ms, mu) [kg] | delay [ms] | peak acc [m/s²] | RMS acc [m/s²] | max defl [m] | "
          "max tire ratio | max force [N] | max valve [m] | final τ̂ [s] | diverged at [s] |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for ru in r["runs"]:
        m = ru["metrics"]
        L.append(f"| {ru['controller']} | ({ru['vertex'][0]:g}, {ru['vertex'][1]:g}) | {ru['delay'] * 1e3:.3g} | "
                 f"{_fmt(m['peak_acc'])} | {_fmt(m['rms_acc'])} | {_fmt(m['max_deflection'])} | {_fmt(m['max_tire_ratio'])} | "
                 f"{_fmt(m['max_force'])} | {_fmt(m['max_valve'])} | {_fmt(m['final_tau_hat'])} | {_fmt(m['diverged_at'])} |")
    a = r["adaptation"]
    if a:
        L += ["", "## 6. Adaptation", "",
              f"True valve time constant {a['true_valve_tau']:g} s, τ̂(0) = {a['tau_hat0']:.4g} s, design {a['design']}, "
              f"nominal masses: final τ̂ = {_fmt(a['final_tau_hat'])} s, within 2 % of the true value from "
              f"t = {_fmt(a['settle_time_2pct'])} s{' (diverged)' if a['diverged'] else ''}."]
    if r.get("figures"):
        L += ["", "## 7. Figures", ""] + [f"![{f}]({f})" for f in r["figures"]]
    t = r.get("timing", {})
    if t:
        L += ["", "Timing [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in t.items())]
    return "\n".join(L) + "\n"


def _write(report: dict, out_dir: str) -> None:
    with open(os.path.join(out_dir, "report.json"), "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1, allow_nan=False)
    with open(os.path.join(out_dir, "report.md"), "w", encoding="utf-8") as f:
        f.write(_markdown(report))
