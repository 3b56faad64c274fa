"""``tune``: the comfort-weighted master gain under the exact delay, checked, certified and verified.

It minimises the objective (:class:`~.goals.Comfort`) subject to the smooth constraints over
the five entries of K on a mass grid (:mod:`.search`), from several starts (the LMI design by
default, and stable perturbations of the best point). The best feasible points are then run
through the nonlinear checks in the compiled loop, best first; the first that passes is
certified by :func:`~suspension.synthesis.certify` (the LMIs with K fixed) and verified by
:func:`~suspension.analysis.verify`. The result is a ``MasterDesign`` with ``method="tuned"``.
"""

from __future__ import annotations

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
from .arguments import (
    MEMORY_BUDGET,
    NoStartError,
    check_starts,
    check_tune_args,
    memory_estimate,
    sequence_arg,
    start_items,
)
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
    "check_starts",
    "memory_estimate",
    "MEMORY_BUDGET",
    "NoStartError",
]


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
    for name, s in start_items(starts):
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
    certify_method: str = "legendre",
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
    certify_method : {"legendre", "wirtinger", "seed"}
        The certificate's condition. "legendre" (default): the Bessel-Legendre order 1 with a
        full slack, about 1.3 s, within 1 % of the swept norm for the comfort design and the
        trade-off family; it is the H-infinity level alone, so the peak bounds (28)-(29) are
        certified apart by the Wirtinger LMIs with them imposed and recorded as
        ``records["peak_certify"]`` (docs/synthesis.md sec. 13). "wirtinger" and "seed":
        one certificate of gamma and the peak bounds together (the loose gamma of earlier
        releases: 8.357 for the comfort design).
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
    checks = default_checks() if checks is None else sequence_arg("checks", checks)
    check_goals(objective, sequence_arg("constraints", constraints), checks)
    check_starts(starts)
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
        # the Bessel-Legendre level is the H-infinity level alone: the peak bounds (28)-(29) get
        # their own certificate, the descriptor LMIs with them imposed (docs/synthesis.md sec. 13)
        peak_cert = (
            certify(K, delay, car, actuator, uncertainty, method="wirtinger", zmax=zmax, umax=umax, eps=eps)
            if certify_method == "legendre"
            else None
        )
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
        peak_certify=peak_cert,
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
