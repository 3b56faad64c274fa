"""The gamma bisection, the delay search and the eps_d search over an LMI problem of a method.

The problem is built once per design and re-solved (:func:`make_problem`): by default as
Clarabel's conic data built directly (:mod:`.conic`), with one min-gamma solve and a numpy
re-check; ``backend="cvxpy"`` or another solver gives the cvxpy problem (:mod:`.cvxlmi`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

from ..errors import InfeasibleDesignError
from .blocks import BUILDERS, gain_from_variables
from .conic import GUESS_MARGIN, ConicLMIProblem
from .cvxlmi import LMIProblem, check_solver, import_cvxpy
from .scaling import Plant

__all__ = [
    "bisect_level",
    "import_cvxpy",
    "check_solver",
    "LMIProblem",
    "ConicLMIProblem",
    "BACKENDS",
    "make_problem",
    "bisect_gamma",
    "lmi_design",
    "search_eps_d",
    "largest_certified_delay",
]

#: How a problem is built: "conic" (Clarabel's data built directly; one min-gamma solve and a
#: numpy re-check, two solves for "brl"), "conic-2" (the same data, the two-solve scheme of the
#: cvxpy path) or "cvxpy" (a cvxpy problem; any cvxpy SDP solver).
BACKENDS = ("conic", "conic-2", "cvxpy")

Problem = LMIProblem | ConicLMIProblem


def make_problem(
    method: str, plants: Sequence[Plant], umax: float | None, eps: float, solver: str, margin: float, opts: dict
) -> Problem:
    """The LMI problem of a design; takes ``opts["backend"]`` out of ``opts`` (the rest go to the builder).

    Parameters
    ----------
    method : {"seed", "brl", "wirtinger"}
        The LMI method.
    plants : sequence of Plant
        The scaled vertex plants.
    umax : float or None
        Bound on the scaled input |v_s| [-]; None: no input bound.
    eps : float
        Energy level epsilon of the peak bounds [-].
    solver : str
        SDP solver: "CLARABEL" for the conic backends; any cvxpy solver for "cvxpy".
    margin : float
        Strictness of the LMIs, blocks <= -margin I [-].
    opts : dict
        Builder options (``rho``, ``qbar``) and ``backend`` (one of :data:`BACKENDS`; default
        "conic", or "cvxpy" for a solver other than Clarabel). ``backend`` is removed from it.

    Returns
    -------
    ConicLMIProblem or LMIProblem

    Raises
    ------
    ValueError
        For an unknown backend, or a conic backend with another solver.
    SolverError
        If the solver (or cvxpy) is missing.
    """
    clarabel = solver.upper() == "CLARABEL"
    backend = opts.pop("backend", "conic" if clarabel else "cvxpy")
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "cvxpy":
        return LMIProblem(method, plants, umax, eps, solver, margin, **opts)
    if not clarabel:
        raise ValueError(f"backend {backend!r} builds Clarabel's data: it needs solver='CLARABEL', got {solver!r}")
    # brl's min-gamma face runs out to high gains (no delay limits K, and z1 = C1 x does not weigh
    # the input): its one-solve K is ~65 times today's, so brl keeps the two solves (docs/synthesis.md)
    guess_margin = None if backend == "conic-2" or method == "brl" else GUESS_MARGIN
    return ConicLMIProblem(method, plants, umax, eps, margin, guess_margin=guess_margin, **opts)


def bisect_gamma(
    prob: Problem,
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
    prob : LMIProblem or ConicLMIProblem
        The compiled problem.
    tau : float
        Delay in scaled time [-].
    gamma_hi : float
        Largest gamma searched [1/s].
    rtol : float
        Relative width of the final bracket [-].
    guess : float, optional
        A starting gamma [1/s] (the square root of the problem's ``guess``).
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
    problem: Problem | None = None,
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
        SDP solver: "CLARABEL" (Clarabel's data built directly by default), or any cvxpy SDP solver.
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
    problem : LMIProblem or ConicLMIProblem, optional
        A compiled problem to re-use (its method and plants must be these).
    **opts
        To the block builder (``rho``, ``qbar`` of "seed"), and ``backend`` (:func:`make_problem`).

    Returns
    -------
    dict
        "K" (m x n, scaled), "gamma" [1/s], "variables", "status", "lmi_margin" [-],
        "solves", "solve_time" [s], "problem" (the problem solved) and "eps_d".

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
    prob = problem or make_problem(method, plants, umax, eps, solver, margin, opts)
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


def search_eps_d(prob: Problem, tau_s: float, lo: float = 0.5, hi: float = 10.0, iters: int = 8) -> float | None:
    """Golden-section search of the Wirtinger slack eps_d in [lo, hi] * tau on log scale, by the min-delta value.

    gamma is flat in eps_d over a wide range but rises steeply at its ends
    (docs/synthesis.md, sec. 5), so a short 1-D search is enough; it assumes one minimum.

    Parameters
    ----------
    prob : LMIProblem or ConicLMIProblem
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


def largest_certified_delay(prob: Problem, delay: float, gamma_hi: float, steps: int = 7) -> float:
    """Bisection on the delay of feasibility at gamma_hi.

    The effort is capped at ``steps`` solves; eps_d follows the default rule.
    Feasibility is assumed monotone in the delay.

    Parameters
    ----------
    prob : LMIProblem or ConicLMIProblem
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


def bisect_level(check: Any, lo: float, hi: float, rtol: float, best: Any = None) -> Any:
    """Geometric bisection of a level between ``lo`` (not accepted) and ``hi`` (accepted).

    Parameters
    ----------
    check : callable
        ``check(g)``: what level g gives when accepted, None when not.
    lo, hi : float
        The bracket [1/s].
    rtol : float
        Relative width at which to stop [-].
    best : object, optional
        What ``hi`` gave (returned if no level inside the bracket is accepted).

    Returns
    -------
    object
        What the lowest accepted level gave.
    """
    while hi / lo > 1 + rtol:
        g = math.sqrt(lo * hi)
        got = check(g)
        if got is not None:
            hi, best = g, got
        else:
            lo = g
    return best
