"""``tune``: the comfort-weighted master gain under the exact delay, checked, certified and verified.

It minimises the objective (:class:`~.goals.Comfort`) subject to the smooth constraints over
the five entries of K on a mass grid (:mod:`.search`), from several starts (the LMI design by
default, and stable perturbations of the best point). The best feasible points are then run
through the nonlinear checks in the compiled loop, best first; the first that passes is
certified by :func:`~suspension.synthesis.certify` (the LMIs with K fixed) and verified by
:func:`~suspension.analysis.verify`. The result is a ``MasterDesign`` with ``method="tuned"``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import analysis as an
from .. import defaults
from ..errors import InfeasibleDesignError, SolverError
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from ..synthesis import Certificate, MasterDesign, certify, design_master
from ..threads import blas_threads
from ..validation import real_array
from .checks import CheckResult, CheckRunner
from .goals import BumpBound, BumpCheck, Check, Comfort, Constraint, HinfBound, RMSBound, RoadCheck, StabilityMargin
from .presets import default_checks, default_goals
from .problem import KSCALE, EpigraphProblem
from .search import StartLog, run_starts

__all__ = [
    "TuningReport",
    "tune",
    "lmi_starts",
    "check_goals",
    "check_tune_args",
    "memory_estimate",
    "MEMORY_BUDGET",
    "NoStartError",
]

#: The most memory the tuner's problem may take [bytes] (2 GiB): a ``grid``, ``panels`` or
#: ``order`` whose :func:`memory_estimate` exceeds it is refused before any work.
MEMORY_BUDGET = 2 * 2**30
#: Bytes the problem holds per point of the mass grid, besides its quadrature nodes [bytes]
#: (the loop models of the active and the passive car, the figures and their gradients).
_BYTES_PER_POINT = 64_000
#: Bytes per quadrature node per point (the rules' frequencies, weights and responses) [bytes].
_BYTES_PER_NODE = 2_000


@dataclass(frozen=True, eq=False)
class TuningReport:
    """What :func:`tune` did (in ``design.spec["tuning"]``).

    Attributes
    ----------
    objective : float
        The linear objective at K (worst Wk RMS over the grid, relative to passive if the
        objective says so) with the reported quadrature rule [-] or [m/s^2].
    feasible : bool
        Every smooth constraint holds at K with the reported rule (to ``feasibility_tol``).
    slack : dict of str to numpy.ndarray
        Constraint description -> its normalised rows (>= 0 when met) [-].
    figures : LoopFigures
        The linear figures at K on the goals' roads.
    passive_wk : numpy.ndarray
        The passive car's stationary Wk RMS at the grid points on the objective's road [m/s^2].
    quadrature_error : float
        Largest estimated relative error of the reported sigma^2 [-].
    starts : tuple of StartLog
        One log per start.
    checks : tuple of CheckResult
        The nonlinear checks of K.
    candidates : int
        Feasible points checked before one passed [-].
    tune_seconds, check_seconds, certify_seconds, seconds : float
        Wall times: the search, the nonlinear checks, the certificate and the whole call [s].
    """

    objective: float
    feasible: bool
    slack: dict[str, np.ndarray]
    figures: Any = field(repr=False)
    passive_wk: np.ndarray = field(repr=False)
    quadrature_error: float
    starts: tuple[StartLog, ...]
    checks: tuple[CheckResult, ...]
    candidates: int
    tune_seconds: float
    check_seconds: float
    certify_seconds: float = 0.0
    seconds: float = 0.0

    @property
    def checks_passed(self) -> bool:
        """True when every nonlinear check passed."""
        return all(c.passed for c in self.checks)

    def summary(self) -> str:
        """A readable report: objective, starts, constraints' slack, checks."""
        lines = [f"objective {self.objective:.4f}, feasible {self.feasible}, search {self.tune_seconds:.1f} s"]
        lines += [f"  start {s.name}: {s.objective:.4f} ({s.message}, {s.evals} evaluations)" for s in self.starts]
        lines += [f"  {name}: min normalised slack {np.min(g):.4f}" for name, g in self.slack.items()]
        for c in self.checks:
            lines.append(f"  check {c.name}: {'pass' if c.passed else 'FAIL: ' + '; '.join(c.failures)}")
        return "\n".join(lines)

    def as_dict(self) -> dict[str, Any]:
        """The report as plain data (JSON)."""
        return {
            "objective": self.objective,
            "feasible": self.feasible,
            "slack": {k: [float(x) for x in v] for k, v in self.slack.items()},
            "passive_wk": [float(x) for x in self.passive_wk],
            "quadrature_error": self.quadrature_error,
            "starts": [s.as_dict() for s in self.starts],
            "checks": [c.as_dict() for c in self.checks],
            "candidates": self.candidates,
            "tune_seconds": self.tune_seconds,
            "check_seconds": self.check_seconds,
            "certify_seconds": self.certify_seconds,
            "seconds": self.seconds,
        }


def check_goals(objective: Any, constraints: Sequence[Any], checks: Sequence[Any]) -> None:
    """Refuse anything that is not a goal of this package (the goals check their own numbers).

    Parameters
    ----------
    objective : Comfort
        The objective.
    constraints : sequence
        RMSBound, HinfBound, StabilityMargin or BumpBound objects.
    checks : sequence
        BumpCheck or RoadCheck objects.

    Raises
    ------
    ValueError
        Naming the object that is not a goal.
    """
    if not isinstance(objective, Comfort):
        raise ValueError(f"objective must be a Comfort goal, got {objective!r}")
    for c in constraints:
        if not isinstance(c, (RMSBound, HinfBound, StabilityMargin, BumpBound)):
            raise ValueError(f"not a constraint (RMSBound, HinfBound, StabilityMargin, BumpBound): {c!r}")
    for c in checks:
        if not isinstance(c, (BumpCheck, RoadCheck)):
            raise ValueError(f"not a nonlinear check (BumpCheck, RoadCheck): {c!r}")


class NoStartError(ValueError):
    """No LMI method certifies a design at the delay, so the tuner has no default start.

    Attributes
    ----------
    delay : float
        The delay [s].
    """

    def __init__(self, message: str, delay: float) -> None:
        super().__init__(message)
        self.delay = delay


def memory_estimate(grid: int, panels: int, order: int) -> int:
    """The memory the tuner's problem takes on a ``grid`` x ``grid`` mass grid [bytes] (an upper estimate).

    Parameters
    ----------
    grid : int
        Points per axis of the mass grid [-].
    panels, order : int
        The tuning quadrature rule [-] (reported figures use 16 x 6).

    Returns
    -------
    int
        grid^2 (_BYTES_PER_POINT + _BYTES_PER_NODE * max(panels * order, 96)) [bytes].
    """
    return int(grid) ** 2 * (_BYTES_PER_POINT + _BYTES_PER_NODE * max(int(panels) * int(order), 96))


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def check_tune_args(
    *,
    car: Any = None,
    actuator: Any = None,
    uncertainty: Any = None,
    delay: Any = defaults.DELAY,
    zmax: Any = defaults.ZMAX,
    umax: Any = defaults.UMAX,
    eps: Any = defaults.EPS,
    grid: Any = 3,
    perturb: Any = 2,
    rounds: Any = 3,
    maxiter: Any = 150,
    max_evals: Any = 120,
    panels: Any = 24,
    order: Any = 4,
    restore: Any = True,
    candidates: Any = 3,
    feasibility_tol: Any = 1e-3,
    require_checks: Any = True,
    certify_method: Any = "wirtinger",
    verify_grid: Any = 3,
    threads: Any = 1,
    seed: Any = 0,
    verbose: Any = False,
) -> None:
    """Refuse a bad argument of :func:`tune` (and :func:`~.family.tradeoff`) before any work.

    Parameters
    ----------
    car, actuator, uncertainty, delay, zmax, umax, eps, grid, perturb, rounds, maxiter, max_evals, panels, order,
    restore, candidates, feasibility_tol, require_checks, certify_method, verify_grid, threads, seed, verbose
        As :func:`tune` (None for car, actuator, uncertainty: not checked).

    Raises
    ------
    ValueError
        Naming the argument, its value and the allowed range: a number where a bool is wanted
        or the reverse (``delay=True`` is not 1 s), an integer out of its range, or a mass grid
        and quadrature rule whose :func:`memory_estimate` exceeds :data:`MEMORY_BUDGET`.
    """
    for name, v, cls in (("car", car, QuarterCar), ("actuator", actuator, HydraulicActuator)):
        if v is not None and not isinstance(v, cls):
            raise ValueError(f"{name} must be a {cls.__name__}, got {v!r:.80}")
    if uncertainty is not None and not isinstance(uncertainty, Uncertainty):
        raise ValueError(f"uncertainty must be an Uncertainty, got {uncertainty!r:.80}")
    for name, v in (("delay", delay), ("zmax", zmax), ("eps", eps)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ValueError(
                f"{name} must be a real number [{'s' if name == 'delay' else 'm' if name == 'zmax' else '-'}]"
                f", got {v!r}"
            )
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    if umax is not None and (
        isinstance(umax, (bool, np.bool_))
        or not isinstance(umax, (int, float, np.integer, np.floating))
        or not (math.isfinite(umax) and umax > 0)
    ):
        raise ValueError(f"umax must be None or a finite number > 0 [m*sqrt(Pa)], got {umax!r}")
    if not (isinstance(feasibility_tol, (int, float)) and not isinstance(feasibility_tol, bool)) or not (
        math.isfinite(feasibility_tol) and feasibility_tol >= 0
    ):
        raise ValueError(f"feasibility_tol must be a finite number >= 0 [-], got {feasibility_tol!r}")
    ranges = {
        "grid": (grid, 2, "points per axis of the mass grid, which holds the vertices"),
        "verify_grid": (verify_grid, 2, "points per axis of the verification's mass grid"),
        "perturb": (perturb, 0, "perturbed starts"),
        "rounds": (rounds, 1, "SLSQP runs per start"),
        "maxiter": (maxiter, 1, "SLSQP iterations per run"),
        "max_evals": (max_evals, 1, "figure evaluations per start"),
        "panels": (panels, 1, "quadrature panels"),
        "order": (order, 1, "quadrature nodes per panel"),
        "candidates": (candidates, 1, "feasible points tried in the nonlinear checks"),
        "threads": (threads, 1, "core threads of the checks"),
        "seed": (seed, 0, "seed of the perturbations"),
    }
    for name, (v, lo, what) in ranges.items():
        if not _is_int(v) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo} ({what}), got {v!r}")
    for name, v in (("restore", restore), ("require_checks", require_checks), ("verbose", verbose)):
        if not isinstance(v, (bool, np.bool_)):
            raise ValueError(f"{name} must be True or False, got {v!r}")
    if certify_method not in ("wirtinger", "seed"):
        raise ValueError(f"certify_method must be 'wirtinger' or 'seed', got {certify_method!r}")
    need = memory_estimate(grid, panels, order)
    if need > MEMORY_BUDGET:
        raise ValueError(
            f"grid={grid!r} with panels={panels!r}, order={order!r} needs about {need / 2**30:.3g} GiB, more than "
            f"the tuner's memory budget of {MEMORY_BUDGET / 2**30:g} GiB (tuning.MEMORY_BUDGET): use a smaller grid"
        )


def lmi_starts(car: QuarterCar, actuator: HydraulicActuator, uncertainty: Uncertainty, delay: float) -> dict:
    """The default start: the Wirtinger LMI design at the delay (else the seed's method's).

    Parameters
    ----------
    car, actuator, uncertainty, delay
        The model, the mass box [kg] and the delay [s].

    Returns
    -------
    dict of str to numpy.ndarray
        {"wirtinger": K} (or {"seed": K}) [m*sqrt(Pa) per state unit].

    Raises
    ------
    NoStartError
        When no LMI method certifies a design at this delay (pass ``starts=``); a ValueError.
    """
    for method in ("wirtinger", "seed"):
        try:
            d = design_master(car, actuator, uncertainty, delay=delay, method=method, verify=False)
            return {method: d.K}
        except (InfeasibleDesignError, SolverError):
            continue
    raise NoStartError(f"no LMI design at delay {delay * 1e3:g} ms to start from: pass starts=", delay)


def _starts(starts: Any, car, actuator, uncertainty, delay) -> list[tuple[str, np.ndarray]]:
    if starts is None:
        starts = lmi_starts(car, actuator, uncertainty, delay)
    out = []
    for name, s in _start_items(starts):
        try:
            K = real_array(f"start {name!r}", getattr(s, "K", s)).ravel()  # no bool, str or None
        except ValueError:
            K = None
        if K is None or K.shape != (5,) or not np.all(np.isfinite(K)):
            raise ValueError(
                f"starts: start {name!r} must be 5 finite gains [m*sqrt(Pa) per state unit] or a design, got {s!r:.80}"
            )
        out.append((str(name), K))
    if not out:
        raise ValueError("tune needs at least one start")
    return out


def _start_items(starts: Any) -> list[tuple[Any, Any]]:
    """(name, K or design) of a ``starts`` argument: a dict by name, or a list or tuple."""
    if isinstance(starts, dict):
        return list(starts.items())
    if isinstance(starts, (list, tuple)) or (isinstance(starts, np.ndarray) and starts.ndim == 2):
        return [(f"start {i}", s) for i, s in enumerate(starts)]
    raise ValueError(
        "starts must be None, a dict of name to K, or a list of gains K (5,) [m*sqrt(Pa) per state unit] or "
        f"designs, got {type(starts).__name__} {starts!r:.80}"
    )


def _candidates(logs: list[StartLog], prob: EpigraphProblem, n: int) -> list[np.ndarray]:
    """The distinct feasible points of the starts, best first (at most n)."""
    pts = sorted(((s.objective, s.K) for s in logs if s.K is not None), key=lambda t: t[0])
    if prob.best is not None:
        pts.insert(0, (prob.best[0], prob.best[1]))
    out: list[np.ndarray] = []
    for _J, K in pts:
        if all(np.max(np.abs(K - k) / (np.abs(k) + 1e-9)) > 1e-3 for k in out):
            out.append(K)
    return out[:n]


def _choose(prob, logs, runner: CheckRunner, checks: list[Check], require: bool, n: int, tol: float):
    """The first candidate (best first) that is feasible with the fine rule (to tol) and passes the checks."""
    t0 = time.perf_counter()
    first = None
    for i, K in enumerate(_candidates(logs, prob, n)):
        F, slack, J = prob.slack(K)
        feasible = min(float(np.min(g)) for g in slack.values()) >= -tol
        res = runner.run(K, checks)
        entry = (K, F, slack, J, feasible, res, i + 1)
        first = first or entry
        if feasible and all(c.passed for c in res):
            return entry, time.perf_counter() - t0
    if require and first is not None:
        K, _F, _s, _J, feasible, res, _i = first
        what = "; ".join(f"{c.name}: {', '.join(c.failures)}" for c in res if not c.passed)
        raise InfeasibleDesignError(
            f"tuned: no feasible point of the search passed the nonlinear checks (best: {what or 'infeasible'})",
            method="tuned",
        )
    return first, time.perf_counter() - t0


def _design(K, cert: Certificate, rep, report: TuningReport, spec: dict, verts, delay: float) -> MasterDesign:
    certified = cert.gamma is not None
    notes = "" if certified else f"tuned, not certified: {cert.reason}"
    if report.checks and not report.checks_passed:
        notes = (
            (notes + "; " if notes else "")
            + "nonlinear checks failed: "
            + "; ".join(c.name for c in report.checks if not c.passed)
        )
    status = "feasible, nonlinear checks passed" if report.checks_passed else "feasible, nonlinear checks FAILED"
    return MasterDesign(
        K=np.asarray(K, float),
        gamma=float(cert.gamma) if cert.gamma is not None else float(rep.max_hinf),
        variables={},
        vertices=verts,
        method="tuned",
        solver="scipy SLSQP",
        status=status if report.feasible else "infeasible with the reported rule",
        solve_time=report.seconds,
        verification=rep,
        certificate=certified,
        delay=delay,
        spec=spec,
        scaling=None,
        lmi_margin=cert.lmi_margin if certified else None,
        notes=notes,
    )


def tune(  # long: one argument list, the steps are helpers
    objective: Comfort | None = None,
    constraints: Sequence[Constraint] | None = None,
    *,
    checks: Sequence[Check] | None = None,
    starts: Any = None,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    delay: float = defaults.DELAY,
    zmax: float = defaults.ZMAX,
    umax: float | None = defaults.UMAX,
    eps: float = defaults.EPS,
    grid: int = 3,
    perturb: int = 2,
    rounds: int = 3,
    maxiter: int = 150,
    max_evals: int = 120,
    panels: int = 24,
    order: int = 4,
    restore: bool = True,
    candidates: int = 3,
    feasibility_tol: float = 1e-3,
    require_checks: bool = True,
    certify_method: str = "wirtinger",
    verify_grid: int = 3,
    threads: int = 1,
    seed: int = 0,
    verbose: bool = False,
) -> MasterDesign:
    """Minimise the worst comfort over the mass grid subject to the constraints, over the 5 entries of K.

    Parameters
    ----------
    objective : Comfort, optional
        Default: :func:`~.presets.default_goals`'s (Wk RMS / passive on ISO C at 20 m/s).
    constraints : sequence of RMSBound, HinfBound, StabilityMargin, BumpBound, optional
        Default: :func:`~.presets.default_goals`'s.
    checks : sequence of BumpCheck, RoadCheck, optional
        Nonlinear checks (default :func:`~.presets.default_checks`; () for none).
    starts : dict of str to K, sequence of K, or designs (with ``.K``), optional
        Default: the Wirtinger LMI design at ``delay`` (:func:`lmi_starts`).
    car, actuator : QuarterCar, HydraulicActuator
        The model.
    uncertainty : Uncertainty
        The mass box [kg].
    delay : float
        Input delay tau [s].
    zmax, umax, eps : float
        The certificate's peak bounds: deflection [m], |K x| [m*sqrt(Pa)] (None: none), energy level [-].
    grid : int
        Mass grid n x n of the objective and constraints (it contains the vertices) [-].
    perturb : int
        Stable +-30 % perturbations of the best point tried as further starts [-].
    rounds, maxiter, max_evals : int
        SLSQP runs per start (the rule re-adapted between them), iterations per run, and
        the evaluation budget of a start [-].
    panels, order : int
        The tuning quadrature rule (adapted to the roots, frozen during each SLSQP run) [-];
        reported figures use the finer 16 x 6 rule with its error estimate.
    restore : bool
        Restoration phase for a start that finds nothing feasible.
    candidates : int
        Feasible points (best first) tried in the nonlinear checks [-].
    feasibility_tol : float
        Largest violation of a normalised constraint row accepted when the point is re-checked
        with the reported (finer) rule [-]: the search's rule differs from it by about 1e-4.
    require_checks : bool
        Raise when no candidate passes the checks (else return the best, with its failures).
    certify_method : {"wirtinger", "seed"}
        The certificate's condition.
    verify_grid : int
        Mass grid of ``analysis.verify`` [-].
    threads : int
        Core threads of the Monte Carlo checks [-].
    seed : int
        Seed of the perturbations [-].
    verbose : bool
        One line per start on stdout.

    Returns
    -------
    MasterDesign
        ``method="tuned"``; ``gamma`` and ``certificate`` from ``certify`` (else the swept norm,
        ``certificate=False`` and "tuned, not certified" in ``notes``); ``verification`` passed;
        ``spec`` holds the goals ("objective", "constraints", "checks"), the ``Certificate``
        ("certify") and the :class:`TuningReport` ("tuning").

    Raises
    ------
    ValueError
        A bad goal or argument, or no start met every constraint (the message names the
        constraints still violated and by how much).
    InfeasibleDesignError
        No feasible point passed the nonlinear checks (with ``require_checks``).
    DesignVerificationError
        ``analysis.verify`` failed.
    """
    t0 = time.perf_counter()
    check_tune_args(
        car=car, actuator=actuator, uncertainty=uncertainty, delay=delay, zmax=zmax, umax=umax, eps=eps,
        grid=grid, perturb=perturb, rounds=rounds, maxiter=maxiter, max_evals=max_evals, panels=panels,
        order=order, restore=restore, candidates=candidates, feasibility_tol=feasibility_tol,
        require_checks=require_checks, certify_method=certify_method, verify_grid=verify_grid,
        threads=threads, seed=seed, verbose=verbose,
    )  # fmt: skip
    if objective is None or constraints is None:
        o, c = default_goals(zmax=zmax)
        objective = o if objective is None else objective
        constraints = c if constraints is None else constraints
    checks = default_checks() if checks is None else _sequence("checks", checks)
    check_goals(objective, _sequence("constraints", constraints), checks)
    if starts is not None:
        _start_items(starts)
    model = dict(car=car, actuator=actuator, uncertainty=uncertainty, delay=float(delay))
    opts = dict(rounds=rounds, maxiter=maxiter, max_evals=max_evals, restore=restore)
    try:
        kw = dict(
            grid=grid, panels=panels, order=order, perturb=perturb, seed=seed, verbose=verbose, threads=threads,
            candidates=candidates, zmax=zmax, umax=umax, eps=eps, require_checks=require_checks,
            feasibility_tol=feasibility_tol, certify_method=certify_method, verify_grid=verify_grid,
        )  # fmt: skip
        return _tune(t0, objective, list(constraints), checks, starts, model, opts, kw)
    except KeyboardInterrupt:  # not the Monte Carlo's "0 of 1 chunks finished": nothing of a tune is kept
        raise KeyboardInterrupt("tune stopped before it had a design (nothing is kept)") from None


def _sequence(name: str, v: Any) -> list[Any]:
    if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
        raise ValueError(f"{name} must be a sequence of goal objects, got {v!r:.80}")
    return list(v)


def _tune(t0, objective, constraints, checks, starts, model, opts, kw) -> MasterDesign:
    """The steps of :func:`tune`, its arguments checked (``kw``: its other arguments by name)."""
    car, actuator, uncertainty, delay = model["car"], model["actuator"], model["uncertainty"], model["delay"]
    grid, panels, order, perturb, seed, verbose = (
        kw[k] for k in ("grid", "panels", "order", "perturb", "seed", "verbose")
    )
    threads, candidates, zmax, umax, eps = kw["threads"], kw["candidates"], kw["zmax"], kw["umax"], kw["eps"]
    require_checks, feasibility_tol = kw["require_checks"], kw["feasibility_tol"]
    certify_method, verify_grid = kw["certify_method"], kw["verify_grid"]
    with blas_threads(1):
        st = _starts(starts, car, actuator, uncertainty, delay)
        prob, logs, z = _search(
            objective, list(constraints), st, model, grid, panels, order, perturb, seed, verbose, opts
        )
        t_search = time.perf_counter() - t0
        if prob.best is None:
            K_least = z[:5] * KSCALE if prob.least is None else prob.least[1]
            violated = prob.violated(K_least)
            raise ValueError(
                "no start met every constraint; "
                + (
                    "violated at the least-violating point seen: " + "; ".join(violated)
                    if violated
                    else f"none reached a feasible point within max_evals={opts['max_evals']} evaluations each"
                )
            )
        runner = CheckRunner(car, actuator, uncertainty, float(delay), threads)
        chosen, t_checks = _choose(prob, logs, runner, list(checks), require_checks, candidates, feasibility_tol)
        K, F, slack, J, feasible, res, n_tried = chosen
        t1 = time.perf_counter()
        cert = certify(K, delay, car, actuator, uncertainty, method=certify_method, zmax=zmax, umax=umax, eps=eps)
        t_cert = time.perf_counter() - t1
        rep = an.verify(
            K,
            car,
            actuator,
            uncertainty,
            delay,
            cert.gamma,
            grid=verify_grid,
            lmi_margin=cert.lmi_margin if cert.gamma is not None else None,
        )
    report = TuningReport(
        J,
        feasible,
        slack,
        F,
        prob.scale,
        float(np.nanmax(F.rel_error)),
        tuple(logs),
        tuple(res),
        n_tried,
        t_search,
        t_checks,
        t_cert,
        time.perf_counter() - t0,
    )
    spec = dict(
        model,
        zmax=zmax,
        umax=umax,
        eps=eps,
        fmax=None,
        objective=objective,
        constraints=tuple(constraints),
        checks=tuple(checks),
        grid=grid,
        certify=cert,
        tuning=report,
    )
    return _design(K, cert, rep, report, spec, tuple(uncertainty.vertices(car)), float(delay))


def _search(objective, constraints, starts, model, grid, panels, order, perturb, seed, verbose, opts):
    """Build the problem on the grid and run every start: (problem, logs, last point)."""
    car, act, unc, delay = model["car"], model["actuator"], model["uncertainty"], model["delay"]
    pts = an.loop_models(car, act, unc, grid=grid)
    vts = an.loop_models(car, act, unc)
    prob = EpigraphProblem(
        objective,
        constraints,
        pts,
        an.loop_models(car, act, unc, grid=grid, passive=True),
        vts,
        an.loop_models(car, act, unc, passive=True),
        act,
        delay,
        panels,
        order,
    )
    logs, z = run_starts(prob, starts, vts, perturb=perturb, seed=seed, verbose=verbose, **opts)
    return prob, logs, z
