"""The LMI problem of a method, compiled once and re-solved (the gamma bisection, the delay search)."""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence

import numpy as np

from ..errors import InfeasibleDesignError, SolverError
from .blocks import BUILDERS, CvxpyOps, delay_scalars, gain_from_variables, lmi_margin, make_variables
from .scaling import Plant

__all__ = [
    "import_cvxpy",
    "check_solver",
    "LMIProblem",
    "bisect_gamma",
    "lmi_design",
    "search_eps_d",
    "largest_certified_delay",
]


def import_cvxpy():
    """cvxpy, imported on first use (so that the package imports, and simulates, without it).

    Returns
    -------
    module
        The ``cvxpy`` module.

    Raises
    ------
    SolverError
        If cvxpy is not installed (the message names ``pip install cvxpy clarabel``).
    """
    try:
        import cvxpy as cp
    except ImportError as exc:  # pragma: no cover - depends on the machine
        raise SolverError("the LMI methods need cvxpy and the clarabel SDP solver: pip install cvxpy clarabel") from exc
    return cp


def check_solver(cp, solver: str) -> None:
    """Check that cvxpy has the SDP solver, before a problem is built for it.

    Parameters
    ----------
    cp : module
        The imported ``cvxpy`` module.
    solver : str
        The solver's name (case-insensitive), e.g. "CLARABEL" or "SCS".

    Raises
    ------
    SolverError
        If the solver is not installed, with the command that installs it.
    """
    if solver.upper() not in cp.installed_solvers():
        hint = (
            "pip install clarabel"
            if solver.upper() == "CLARABEL"
            else f"install the {solver} solver or use solver='CLARABEL' (pip install clarabel)"
        )
        raise SolverError(f"SDP solver {solver!r} is not installed: {hint}", solver=solver)


class LMIProblem:
    """min delta s.t. the LMIs(delta), delta >= delta_lb: compiled once (cvxpy Parameters for
    delta_lb and the delay scalars), re-solved by the gamma bisection and the delay search.

    With delta_lb = 0 it is the direct min of delta = gamma^2 (its status is often
    optimal_inaccurate: the LMIs are tight there), used only as a starting guess.
    With delta_lb = delta_c above the optimum the solver stops at delta = delta_c with
    strictly feasible LMIs: a feasibility test at gamma^2 = delta_c that Clarabel
    solves to status optimal (docs/synthesis.md, sec. 6).

    Parameters
    ----------
    method : {"seed", "brl", "wirtinger"}
        The LMI method (:data:`~suspension.synthesis.blocks.BUILDERS`).
    plants : sequence of Plant
        The scaled vertex plants.
    umax : float or None
        Bound on the scaled input |v_s| [-]; None: no input bound.
    eps : float
        Energy level epsilon of the peak bounds [-].
    solver : str
        cvxpy SDP solver.
    margin : float
        Every block is imposed <= -margin I [-] (scaled units), strictly negative definite.
    **opts
        To the block builder (``rho``, ``qbar`` of "seed").

    Attributes
    ----------
    problem : cvxpy.Problem
        The compiled problem.
    V : dict of str to cvxpy.Variable
        The decision variables (:func:`~suspension.synthesis.blocks.make_variables`).
    delta, delta_lb : cvxpy.Variable, cvxpy.Parameter
        gamma^2 [1/s^2] and its lower bound.
    par : dict of str to cvxpy.Parameter
        The delay scalars (:func:`~suspension.synthesis.blocks.delay_scalars`).
    solves : int
        Solves so far.
    solve_time : float
        Wall time of those solves [s].
    statuses : list of str
        The status of each solve ("solver_error" when the solver raised).

    Raises
    ------
    SolverError
        If cvxpy or the solver is missing.
    """

    def __init__(self, method: str, plants: Sequence[Plant], umax, eps: float, solver: str, margin: float, **opts):
        cp = import_cvxpy()
        check_solver(cp, solver)
        self.cp, self.method, self.plants, self.umax, self.eps, self.solver, self.opts = (
            cp,
            method,
            plants,
            umax,
            eps,
            solver,
            opts,
        )
        p0 = plants[0]
        n, m, nw = p0.A.shape[0], p0.B.shape[1], p0.B1.shape[1]
        self.V = make_variables(cp, method, n, m, nw, len(plants))
        self.delta = cp.Variable(nonneg=True, name="delta")
        self.delta_lb = cp.Parameter(nonneg=True, name="delta_lb")
        keys = ("h", "h2", "eps_d") if method == "wirtinger" else ("st",)
        self.par = {k: cp.Parameter(nonneg=True, name=k) for k in keys}
        cons = [self.delta >= self.delta_lb]
        for _name, M in BUILDERS[method](self.V, plants, self.par, self.delta, umax, eps, CvxpyOps(cp), **opts):
            cons.append(0.5 * (M + M.T) << -margin * np.eye(M.shape[0]))
        self.problem = cp.Problem(cp.Minimize(self.delta), cons)
        self.solves = 0
        self.solve_time = 0.0
        self.statuses: list = []

    def values(self) -> dict:
        """The variables' values of the last solve, as float numpy arrays keyed like ``V``."""
        return {k: np.array(v.value, float) for k, v in self.V.items()}

    def _solve(self, delta_lb: float, tau: float, eps_d: float | None) -> str:
        self.delta_lb.value = float(delta_lb)
        for k, v in delay_scalars(self.method, tau, eps_d).items():
            self.par[k].value = v
        t0 = time.perf_counter()
        try:
            with warnings.catch_warnings():
                # cvxpy warns on optimal_inaccurate; the status is recorded and the point checked in numpy
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=self.solver)
            status = self.problem.status
        except self.cp.error.SolverError:
            status = "solver_error"
        self.solve_time += time.perf_counter() - t0
        self.solves += 1
        self.statuses.append(status)
        return status

    def guess(self, tau: float, eps_d: float | None = None) -> float | None:
        """Direct min of delta (delta_lb = 0): a starting guess only.

        The LMIs are tight at the minimum, so the solver often stops there at
        optimal_inaccurate; the value is used to start the bisection, never as a result.

        Parameters
        ----------
        tau : float
            Delay in scaled time [-].
        eps_d : float, optional
            Wirtinger's descriptor slack in scaled time [-] (default rule when None).

        Returns
        -------
        float or None
            The minimum of delta = gamma^2 [1/s^2], or None if the solve gave no usable value.
        """
        status = self._solve(0.0, tau, eps_d)
        d = self.delta.value
        if status in ("optimal", "optimal_inaccurate") and d is not None and np.isfinite(d) and d > 0:
            return float(d)
        return None

    def check(self, delta: float, tau: float, eps_d: float | None = None) -> tuple[bool, str, dict | None, float]:
        """Is gamma^2 = delta certified at delay tau?  Feasible only if the rebuilt blocks are negative definite.

        A solver status is never trusted alone: 'optimal' points are checked in
        numpy, 'optimal_inaccurate' ones count only if that check passes, and a
        solver failure counts as infeasible (conservative).

        Parameters
        ----------
        delta : float
            gamma^2 to test [1/s^2] (the lower bound delta_lb of the solve).
        tau : float
            Delay in scaled time [-].
        eps_d : float, optional
            Wirtinger's descriptor slack in scaled time [-] (default rule when None).

        Returns
        -------
        feasible : bool
            True if the solver returned a point with delta <= delta (1 + 1e-7) whose
            rebuilt blocks are all negative definite.
        status : str
            The solver's status.
        V : dict or None
            The variables' values (None when the status or the values are unusable).
        margin : float
            The worst eigenvalue of the rebuilt blocks [-] (nan without values).
        """
        status = self._solve(delta, tau, eps_d)
        if status not in ("optimal", "optimal_inaccurate"):
            return False, status, None, math.nan
        d = self.delta.value
        V = self.values()
        if (
            d is None
            or not np.isfinite(d)
            or d > delta * (1 + 1e-7)
            or any(not np.all(np.isfinite(v)) for v in V.values())
        ):
            return False, status, None, math.nan
        marg, _ = lmi_margin(
            self.method, V, self.plants, tau, float(delta), self.umax, self.eps, eps_d=eps_d, **self.opts
        )
        return marg < 0, status, V, marg


def bisect_gamma(
    prob: LMIProblem,
    tau: float,
    gamma_hi: float = 1e3,
    rtol: float = 1e-3,
    guess: float | None = None,
    eps_d=None,
    max_iter: int = 40,
):
    """Smallest feasible gamma (relative tolerance rtol) by bisection on log(gamma) over feasibility problems.

    With a ``guess`` (from a direct min-delta solve) the bracket starts at
    [guess, guess (1 + rtol)] and widens geometrically only if needed.

    Parameters
    ----------
    prob : LMIProblem
        The compiled problem.
    tau : float
        Delay in scaled time [-].
    gamma_hi : float
        Largest gamma searched [1/s].
    rtol : float
        Relative width of the final bracket [-].
    guess : float, optional
        A starting gamma [1/s] (the square root of :meth:`LMIProblem.guess`).
    eps_d : float, optional
        Wirtinger's descriptor slack in scaled time [-].
    max_iter : int
        Most bisection steps [-].

    Returns
    -------
    gamma : float or None
        The smallest certified gamma found [1/s]; None if even ``gamma_hi`` is infeasible.
    status : str
        The solver's status at that gamma (or of the failed test at ``gamma_hi``).
    V : dict or None
        The variables' values there.
    margin : float
        The worst eigenvalue of its rebuilt blocks [-].
    """
    lo, best = 0.0, None
    if guess is not None and 0 < guess < gamma_hi:
        step = rtol
        g = guess * (1 + rtol)
        # the min-delta guess is the (numerical) infimum: use it as the lower end
        lo = guess
        while g < gamma_hi:
            r = prob.check(g * g, tau, eps_d)
            if r[0]:
                best = (g,) + r[1:]
                break
            lo = g
            step *= 4
            g = guess * (1 + step)
    if best is None:
        r = prob.check(gamma_hi**2, tau, eps_d)
        if not r[0]:
            return None, r[1], None, r[3]
        best = (gamma_hi,) + r[1:]
    hi = best[0]
    it = 0
    while (hi - lo) > rtol * hi and it < max_iter:
        mid = math.sqrt(lo * hi) if lo > 0 else hi / 4
        r = prob.check(mid * mid, tau, eps_d)
        if r[0]:
            hi, best = mid, (mid,) + r[1:]
        else:
            lo = mid
        it += 1
    return best


def lmi_design(
    plants: Sequence[Plant],
    delay: float = 0.0,
    *,
    method: str = "seed",
    umax: float | None = None,
    eps: float = 1.0,
    solver: str = "CLARABEL",
    gamma_hi: float = 1e3,
    rtol: float = 1e-3,
    margin: float = 1e-8,
    eps_d: float | None = None,
    guess: bool = True,
    problem: LMIProblem | None = None,
    **opts,
) -> dict:
    """Minimum-gamma LMI design for generic vertex plants (already scaled by the caller).

    Parameters
    ----------
    plants : sequence of Plant
        The scaled vertex plants.
    delay : float
        Delay in scaled time [-] (ignored by "brl").
    method : {"seed", "brl", "wirtinger"}
        The LMI method.
    umax : float, optional
        Bound on the scaled input |v_s| [-]; None: no input bound.
    eps : float
        Energy level epsilon of the peak bounds [-].
    solver : str
        cvxpy SDP solver.
    gamma_hi : float
        Largest gamma searched [1/s].
    rtol : float
        Relative tolerance of the gamma bisection [-].
    margin : float
        Strictness of the LMIs, blocks <= -margin I [-].
    eps_d : float, optional
        Wirtinger's descriptor slack in scaled time [-] (default 3 tau).
    guess : bool
        Start the bisection from a direct min-delta solve.
    problem : LMIProblem, optional
        A compiled problem to re-use (its method and plants must be these).
    **opts
        To the block builder (``rho``, ``qbar`` of "seed").

    Returns
    -------
    dict
        "K" (m x n, scaled), "gamma" [1/s], "variables", "status", "lmi_margin" [-],
        "solves", "solve_time" [s], "problem" (the LMIProblem) and "eps_d".

    Raises
    ------
    ValueError
        For an unknown method, or a delay <= 0 with a delay method.
    InfeasibleDesignError
        If even ``gamma_hi`` is infeasible.
    SolverError
        If cvxpy or the solver is missing.
    """
    if method not in BUILDERS:
        raise ValueError(f"method must be one of {tuple(BUILDERS)}, got {method!r}")
    tau = 0.0 if method == "brl" else float(delay)
    if method != "brl" and tau <= 0:
        raise ValueError(f"method {method!r} needs delay > 0 (use method='brl' for delay 0), got {delay!r}")
    t0 = time.perf_counter()
    prob = problem or LMIProblem(method, plants, umax, eps, solver, margin, **opts)
    g0 = None
    if guess:
        d0 = prob.guess(tau, eps_d)
        g0 = None if d0 is None else math.sqrt(d0)
    gamma, status, V, marg = bisect_gamma(prob, tau, gamma_hi, rtol, g0, eps_d)
    if gamma is None:
        raise InfeasibleDesignError(
            f"method {method!r}: no certificate at delay {tau * 1e3:.4g} ms even for gamma = {gamma_hi:g} "
            f"(last status {status})",
            method=method,
        )
    return {
        "K": gain_from_variables(method, V),
        "gamma": float(gamma),
        "variables": V,
        "status": status,
        "lmi_margin": float(marg),
        "solves": prob.solves,
        "solve_time": time.perf_counter() - t0,
        "problem": prob,
        "eps_d": eps_d,
    }


def search_eps_d(prob: LMIProblem, tau_s: float, lo: float = 0.5, hi: float = 10.0, iters: int = 8) -> float | None:
    """Golden-section search of the Wirtinger slack eps_d in [lo, hi] * tau on log scale, by the min-delta value.

    gamma is flat in eps_d over a wide range but rises steeply at its ends
    (docs/synthesis.md, sec. 5), so a short 1-D search is enough; it assumes one minimum.

    Parameters
    ----------
    prob : LMIProblem
        A compiled "wirtinger" problem.
    tau_s : float
        Delay in scaled time [-].
    lo, hi : float
        The search range, as multiples of tau [-].
    iters : int
        Golden-section steps [-] (one min-delta solve each, cached).

    Returns
    -------
    float or None
        eps_d in scaled time [-] (None: the default rule, if no trial was feasible).
    """
    g = (math.sqrt(5) - 1) / 2
    cache: dict = {}

    def f(le: float) -> float:
        if le not in cache:
            d = prob.guess(tau_s, math.exp(le) * tau_s)
            cache[le] = math.inf if d is None else d
        return cache[le]

    a, b = math.log(lo), math.log(hi)
    c, d = b - g * (b - a), a + g * (b - a)
    for _ in range(iters):
        if f(c) <= f(d):
            b, d = d, c
            c = b - g * (b - a)
        else:
            a, c = c, d
            d = a + g * (b - a)
    best = min(cache, key=lambda le: cache[le])
    return math.exp(best) * tau_s if math.isfinite(cache[best]) else None


def largest_certified_delay(prob: LMIProblem, delay: float, gamma_hi: float, steps: int = 7) -> float:
    """Bisection on the delay of feasibility at gamma_hi.

    The effort is capped at ``steps`` solves; eps_d follows the default rule.
    Feasibility is assumed monotone in the delay.

    Parameters
    ----------
    prob : LMIProblem
        The compiled problem.
    delay : float
        The upper end of the search, in scaled time [-].
    gamma_hi : float
        The gamma at which feasibility is tested [1/s].
    steps : int
        Bisection steps [-].

    Returns
    -------
    float
        The largest delay found feasible, in scaled time [-] (0 if none).
    """
    lo, hi = 0.0, float(delay)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        ok = prob.check(gamma_hi**2, mid, None)[0]
        if ok:
            lo = mid
        else:
            hi = mid
    return lo
