"""``design_master``: the robust H-infinity master over the mass polytope with input delay (seed sec. III.A).

The master gain v = K x (virtual flow v = x6*w0 [m*sqrt(Pa)], seed eq. 7) is designed for
dx/dt = A_k x + B K x(t - tau) + B1_k w, z1 = C1_k x, z2 = C2_k x at the four vertices k of
the mass box (seed eqs. 11-12), and every result is verified by :func:`verify_design`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import replace as _replace
from typing import Any

import numpy as np

from .. import analysis as an
from .. import defaults
from ..controllers import SEED_K
from ..errors import DesignVerificationError, InfeasibleDesignError, SolverError
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from ..validation import check_nonnegative, check_positive
from .blocks import NumpyOps, gain_from_variables, lmi_margin
from .direct import direct_search
from .legendre import LegendreSelectors, check_order, legendre_blocks, legendre_feasible
from .legendre_design import ROUNDS, legendre_branch
from .problem import largest_certified_delay, lmi_design, make_problem, search_eps_d
from .result import MasterDesign
from .scaling import Scaling

__all__ = ["METHODS", "MasterDesign", "design_master", "verify_design", "check_spec"]

METHODS = ("seed", "brl", "wirtinger", "direct", "legendre")


def check_spec(
    uncertainty: Uncertainty,
    car: QuarterCar,
    delay: float,
    zmax: float,
    umax: float | None,
    eps: float,
    fmax: float | None,
    method: str,
) -> None:
    """Check a design specification before any matrix is built.

    Parameters
    ----------
    uncertainty, car, delay, zmax, umax, eps, fmax, method
        As in :func:`design_master` (delay >= 0, the bounds > 0, the box inside the car's masses).

    Raises
    ------
    ValueError
        Naming the first bad entry and its value.
    """
    if check_nonnegative("delay", delay) > 1.0:
        raise ValueError(f"delay={delay!r} is outside the range a design can use, [0, 1] s")
    # the bounds enter the LMIs as 1/bound and bound^2: outside these ranges the problem only
    # overflows or becomes meaningless, so it is refused with the range instead of a solver failure
    for name, v, lo, hi, unit in (
        ("zmax", zmax, 1e-4, 10.0, "m"),
        ("umax", umax, 1e-3, 1e9, "m*sqrt(Pa)"),
        ("eps", eps, 1e-6, 1e6, "-"),
        ("fmax", fmax, 1.0, 1e7, "N"),
    ):
        if v is not None and not lo <= check_positive(name, v) <= hi:
            raise ValueError(f"{name}={v!r} is outside the range a design can use, [{lo:g}, {hi:g}] {unit}")
    for name in ("ms", "mu"):
        v = check_nonnegative(f"uncertainty.{name}", getattr(uncertainty, name))
        if v >= getattr(car, name):
            raise ValueError(f"uncertainty.{name}={v!r} must be smaller than car.{name}={getattr(car, name)!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")


def _lmi_branch(
    method: str,
    plants: list[Any],
    sc: Scaling,
    delay: float,
    umax_s: float | None,
    eps: float,
    solver: str,
    gamma_hi: float,
    rtol: float,
    search_delay: bool,
    opts: dict[str, Any],
) -> dict[str, Any]:
    """The LMI methods: gamma bisection, or InfeasibleDesignError naming the largest certified delay."""
    if method != "brl" and delay == 0:
        raise ValueError(f"method {method!r} needs delay > 0; use method='brl' for delay 0")
    eps_d = opts.pop("eps_d", None) if method == "wirtinger" else None
    delay_s = delay / sc.t0
    prob = make_problem(method, plants, umax_s, eps, solver, 1e-8, opts)  # takes opts['backend'] out
    if isinstance(eps_d, str):
        if eps_d != "search":
            raise ValueError(f"eps_d must be a time [s], None or 'search', got {eps_d!r}")
        eps_d = search_eps_d(prob, delay_s)
    else:
        eps_d = None if eps_d is None else float(eps_d) / sc.t0  # seconds -> scaled time
    try:
        res = lmi_design(
            plants,
            delay_s,
            method=method,
            umax=umax_s,
            eps=eps,
            solver=solver,
            gamma_hi=gamma_hi,
            rtol=rtol,
            eps_d=eps_d,
            problem=prob,
            **opts,
        )
    except InfeasibleDesignError:
        if prob.statuses and all(st == "solver_error" for st in prob.statuses):
            raise SolverError(
                f"method {method!r}: solver {solver} failed on every solve (status solver_error) at delay "
                f"{delay * 1e3:.4g} ms; hint: the problem may be badly scaled or at the edge of feasibility: "
                + (
                    "try another delay, or a spec closer to the seed's"
                    if solver.upper() == "CLARABEL"
                    else "try another delay or solver='CLARABEL'"
                ),
                status="solver_error",
                solver=solver,
            ) from None
        largest = (
            largest_certified_delay(prob, delay_s, gamma_hi) * sc.t0 if (search_delay and method != "brl") else None
        )
        msg = f"method {method!r}: no certificate at delay {delay * 1e3:.4g} ms"
        if largest is not None:
            msg += f"; largest certified delay {largest * 1e3:.3g} ms"
        msg += f" (searched gamma <= {gamma_hi:g}, solver {solver}; solves: {_status_words(prob.statuses)})"
        n_bad = sum(st in ("solver_error", "user_limit") for st in prob.statuses)
        if n_bad:
            msg += (
                f"; {n_bad} of {len(prob.statuses)} solves were inconclusive even when tried again, so this is "
                "the verdict of the other solves, not a proof of infeasibility"
            )
        raise InfeasibleDesignError(msg, largest_delay=largest, method=method) from None
    notes = (
        "brl certifies the delay-free loop only; verified at the requested delay"
        if method == "brl" and delay > 0
        else ""
    )
    return dict(
        K=sc.unscale_gain(res["K"]),
        gamma=res["gamma"],
        variables=res["variables"],
        status=res["status"],
        certificate=True,
        notes=notes,
        solver=solver,
        eps_d=eps_d,
    )


def _direct_branch(
    car: QuarterCar,
    actuator: HydraulicActuator,
    uncertainty: Uncertainty,
    plants: list[Any],
    sc: Scaling,
    delay: float,
    zmax: float,
    umax_s: float | None,
    eps: float,
    fmax: float | None,
    solver: str,
    gamma_hi: float,
    direct_start: Sequence[float] | None,
    direct_margin: float,
    direct_maxiter: int,
    grid: int,
) -> dict[str, Any]:
    """The direct search, started from an LMI design (or ``direct_start``); not a certificate."""
    if direct_start is None:
        K0 = None
        for mth in ("wirtinger", "seed"):
            try:
                # start from the two-solve scheme's central point, not a min-gamma point at the edge of the set
                kw: dict[str, Any] = dict(method=mth, umax=umax_s, eps=eps, solver=solver, gamma_hi=gamma_hi, rtol=1e-2)
                kw["backend"] = "conic-2" if solver.upper() == "CLARABEL" else "cvxpy"
                r0 = lmi_design(plants, max(delay, 1e-4) / sc.t0, **kw)
                K0 = sc.unscale_gain(r0["K"])
                break
            except (InfeasibleDesignError, SolverError):
                continue
        if K0 is None:
            K0 = SEED_K.copy()
    else:
        K0 = np.asarray(direct_start, float).ravel()
    # search on the same mass grid as the verification (the swept norm is not convex in the
    # masses, so the vertices alone are not enough: docs/synthesis.md, sec. 8)
    grid_models = an.vertex_models(car, actuator, uncertainty, grid=max(grid, 2), zmax=zmax, fmax=fmax)
    K, hmax, r = direct_search(grid_models, K0, delay, sc, direct_margin, direct_maxiter, 600)
    if not math.isfinite(hmax) or hmax >= 1e3:
        raise InfeasibleDesignError(
            f"direct search found no K with rightmost root <= -{direct_margin} at delay {delay * 1e3:.4g} ms",
            method="direct",
        )
    # gamma := the dense swept norm (3000 points + refinement) over the grid, i.e. what verify measures
    gamma = max(an.hinf_norm_dde(m.A, m.B @ K.reshape(1, -1), m.B1, m.C1, delay)[0] for m in grid_models) * (1 + 1e-6)
    if not math.isfinite(gamma):
        raise InfeasibleDesignError(
            f"direct search ended on a gain unstable at delay {delay * 1e3:.4g} ms", method="direct"
        )
    return dict(
        K=K,
        gamma=gamma,
        variables={},
        status=("converged" if r.success else f"stopped: {r.message}"),
        certificate=False,
        solver="scipy Nelder-Mead",
        notes="direct search: not a Lyapunov certificate; peak bounds (z2, umax) are not enforced",
    )


def design_master(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    delay: float = defaults.DELAY,
    zmax: float = defaults.ZMAX,
    umax: float | None = defaults.UMAX,
    eps: float = defaults.EPS,
    method: str = "seed",
    fmax: float | None = None,
    solver: str = "CLARABEL",
    verify: bool = True,
    *,
    gamma_hi: float = 1e3,
    rtol: float = 1e-3,
    search_delay: bool = True,
    direct_start: Sequence[float] | None = None,
    direct_margin: float = 0.5,
    direct_maxiter: int = 400,
    grid: int = 3,
    **opts: Any,
) -> MasterDesign:
    """Design the robust H-infinity master gain v = K x (seed sec. III.A, corrected).

    Parameters
    ----------
    car, actuator, uncertainty : QuarterCar, HydraulicActuator, Uncertainty
        The nominal parameters and the mass box [kg]; the LMIs hold at its four vertices.
    delay, zmax : float
        Input delay tau [s] (seed: 5 ms) and deflection bound [m] of z2 (seed eq. 8).
    umax : float or None
        Bound on |v| = |K x| [m*sqrt(Pa)], as printed in the seed's (10)/(29)
        (the seed calls it a force in N; docs/model.md erratum 13). None: no bound.
    eps : float
        Energy level epsilon of the peak bounds (28)-(29) [-].
    method : str
        "seed" (Theorem 2, corrected), "wirtinger" (less conservative), "brl"
        (delay-free bounded real lemma), "direct" (structured search, no certificate) or
        "legendre" (K and the Bessel-Legendre certificate of order ``order`` by alternating
        LMIs from the Wirtinger design, docs/synthesis.md sec. 13: the H-infinity level
        alone, the peak bounds not imposed).
    fmax : float, optional
        Bound on the actuator force |S x5 / eta| [N], an extra z2 row (docs/synthesis.md, sec. 1).
    solver, verify, search_delay
        The cvxpy SDP solver (default Clarabel); whether to run :func:`verify_design` and raise if
        it fails; when infeasible, whether to bisect the largest certified delay for the message.
    gamma_hi, rtol : float
        Largest gamma searched [1/s] and relative tolerance of the gamma bisection [-].
    direct_start, direct_margin, direct_maxiter
        The direct search's start gain (default: an LMI design), its rightmost-root margin
        [1/s] and its Nelder-Mead iterations [-].
    grid : int
        Mass grid n x n of the verification (and of the direct search) [-].
    **opts
        ``rho``, ``qbar`` ("seed"), ``eps_d`` [s] or "search" ("wirtinger"); ``backend`` (problem.make_problem);
        ``order`` ("legendre", default 1) and ``rounds`` (its K steps at most, default
        ``legendre_design.ROUNDS``).

    Returns
    -------
    MasterDesign

    Raises
    ------
    ValueError
        A bad specification.
    InfeasibleDesignError
        No certificate; the message gives the largest certified delay.
    SolverError
        The solver is missing or failed on every solve.
    DesignVerificationError
        The verification failed.
    """
    check_spec(uncertainty, car, delay, zmax, umax, eps, fmax, method)
    delay = float(delay)
    verts = tuple(uncertainty.vertices(car))
    models = [an.linear_model(car, actuator, ms, mu, zmax=zmax, fmax=fmax) for ms, mu in verts]
    # time unit = the delay (delay_s = 1): the seed's A has entries up to ~1.5e3 1/s, tau A ~ 1 is well scaled
    sc = Scaling.for_plants(models, umax, t0=delay if delay > 0 else 0.005)
    plants = [sc.plant(m) for m in models]
    umax_s = None if umax is None else float(umax) / sc.su  # |v| <= umax <=> |v_s| <= umax / su
    spec = dict(
        car=car, actuator=actuator, uncertainty=uncertainty, delay=delay, zmax=zmax, umax=umax, eps=eps, fmax=fmax
    )
    t0 = time.perf_counter()
    if method == "direct":
        out = _direct_branch(
            car,
            actuator,
            uncertainty,
            plants,
            sc,
            delay,
            zmax,
            umax_s,
            eps,
            fmax,
            solver,
            gamma_hi,
            direct_start,
            direct_margin,
            direct_maxiter,
            grid,
        )
    elif method == "legendre":
        rounds = check_nonnegative("rounds", opts.pop("rounds", ROUNDS))
        out = legendre_branch(
            plants, sc, delay, umax_s, eps, solver, gamma_hi, check_order(opts.pop("order", 1)), int(rounds)
        )
        spec["order"] = out.pop("order")
        if opts:
            raise ValueError(f"method 'legendre' takes the options order and rounds, got {sorted(opts)}")
    else:
        out = _lmi_branch(method, plants, sc, delay, umax_s, eps, solver, gamma_hi, rtol, search_delay, opts)
        spec["eps_d"], spec["opts"] = out["eps_d"], dict(opts)
    design = MasterDesign(
        K=np.asarray(out["K"], float).ravel(),
        gamma=float(out["gamma"]),
        variables=out["variables"],
        vertices=verts,
        method=method,
        solver=out["solver"],
        status=out["status"],
        solve_time=time.perf_counter() - t0,
        verification=None,
        certificate=out["certificate"],
        delay=delay,
        spec=spec,
        scaling=sc,
        lmi_margin=None,
        notes=out["notes"],
    )
    if verify:
        # check 1 (LMI blocks rebuilt in numpy from the returned variables) + checks 2-4
        rep = verify_design(design, grid=grid, raise_on_fail=True)
        design = _replace(design, verification=rep, lmi_margin=rep.lmi_margin)
    return design


def verify_design(design: MasterDesign, *, grid: int = 3, raise_on_fail: bool = True) -> an.VerificationReport:
    """Re-run the four checks of a design from its returned matrices only.

    1. LMI margins (LMI designs only): every block rebuilt in numpy from ``design.variables``
       (worst eigenvalue must be < 0), and K must equal the gain those variables define
       (K_bar P_bar^-1 or K_bar X^-1, mapped back through the scaling);
    2-4. stability on the vertices and a grid, swept H-infinity <= gamma, delay
       margin >= delay (``suspension.analysis.verify``).

    Parameters
    ----------
    design, grid, raise_on_fail
        The design to check; as in :func:`suspension.analysis.verify`, mesh size n (n x n) [-], raise on a failure.

    Returns
    -------
    VerificationReport
        With ``lmi_margin`` set for an LMI design, and a "gain" check when K differs from the variables' gain.

    Raises
    ------
    DesignVerificationError
        If a check fails and ``raise_on_fail``, or K is not finite.
    """
    lmi_m = None
    extra = []
    if design.certificate and design.variables:
        sc = design.scaling
        assert sc is not None  # an LMI design carries its scaling
        spec = design.spec
        models = [
            an.linear_model(spec["car"], spec["actuator"], ms, mu, zmax=spec["zmax"], fmax=spec["fmax"])
            for ms, mu in design.vertices
        ]
        plants = [sc.plant(m) for m in models]
        umax_s = None if spec["umax"] is None else spec["umax"] / sc.su
        tau_s = 0.0 if design.method == "brl" else design.delay / sc.t0
        eps_d = spec.get("eps_d")
        if design.method == "legendre":
            sel = LegendreSelectors.make(int(spec["order"]), plants[0].A.shape[0], plants[0].B1.shape[1])
            Ks = sc.scale_gain(design.K).reshape(1, -1)
            blocks = legendre_blocks(design.variables, plants, Ks, tau_s, design.gamma**2, sel, NumpyOps)
            _ok, lmi_m, _where = legendre_feasible(blocks)
            return _checked(design, grid, lmi_m, [], raise_on_fail)
        lmi_m, where = lmi_margin(
            design.method,
            design.variables,
            plants,
            tau_s,
            design.gamma**2,
            umax_s,
            spec["eps"],
            eps_d=eps_d,
            **spec.get("opts", {}),
        )
        K_impl = sc.unscale_gain(gain_from_variables(design.method, design.variables))
        if not np.allclose(K_impl, design.K, rtol=1e-6, atol=1e-9 * max(1.0, float(np.abs(K_impl).max()))):
            extra.append(f"K {design.K} differs from the gain of the LMI variables {K_impl}")
    return _checked(design, grid, lmi_m, extra, raise_on_fail)


def _checked(design: MasterDesign, grid: int, lmi_m: float | None, extra: list[str], raise_on_fail: bool):
    """Checks 2-4 of :func:`verify_design` (and check 1's result), raised on a failure if asked."""
    spec = design.spec
    rep = an.verify(
        design.K,
        spec["car"],
        spec["actuator"],
        spec["uncertainty"],
        design.delay,
        design.gamma,
        grid=grid,
        lmi_margin=lmi_m,
        raise_on_fail=False,
    )
    if extra:
        rep = _replace(rep, failures=rep.failures + tuple(extra), checks={**rep.checks, "gain": False})
    if raise_on_fail and not rep.passed:
        raise DesignVerificationError("design failed verification:\n" + rep.summary(), rep)
    return rep


#: What each solver status says about the LMIs at the gamma (and delay) of that solve.
STATUS_MEANING = {
    "optimal": "a point, a certificate only where its blocks check negative in numpy",
    "optimal_inaccurate": "a point to a loose tolerance, checked in numpy likewise",
    "infeasible": "no certificate",
    "infeasible_inaccurate": "no certificate, to a loose tolerance",
    "unbounded": "an unbounded problem (no certificate)",
    "unbounded_inaccurate": "an unbounded problem, to a loose tolerance",
    "solver_error": "the solver failed twice: no evidence either way",
    "user_limit": "the iteration limit, twice: no evidence either way",
}


def _status_words(statuses: list[str]) -> str:
    """The solves' statuses counted, each with what it means ("3 infeasible (no certificate), ...")."""
    counts = {st: statuses.count(st) for st in dict.fromkeys(statuses)}
    return ", ".join(f"{n} {st} ({STATUS_MEANING.get(st, 'unknown status')})" for st, n in counts.items())
