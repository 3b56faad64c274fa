"""The local search of the tuner: SLSQP on the epigraph problem from several starts (docs/tuning.md sec. 3).

Per start: SLSQP with the quadrature rules frozen (so that the figures are smooth in K),
re-adapted to the roots between rounds; a start whose rounds visit no feasible point goes
through a restoration phase (BFGS on the quadratic penalty of the violated rows) and tries
again. Every start has an evaluation budget. The best feasible point that any start visited
is kept (:attr:`EpigraphProblem.best`), and each start's own best is returned as a candidate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import minimize

from ..analysis import LoopModel, rightmost_root_grad
from .problem import KSCALE, BudgetExhausted, EpigraphProblem

__all__ = ["StartLog", "run_start", "run_starts", "stable_perturbations"]


@dataclass(frozen=True)
class StartLog:
    """What one start did.

    Attributes
    ----------
    name : str
        The start's name.
    K0 : numpy.ndarray
        Its gain (5,) [m*sqrt(Pa) per state unit].
    objective : float
        The best feasible objective it reached (nan: none) [-].
    K : numpy.ndarray or None
        That point's gain (None: none).
    message : str
        The optimiser's messages.
    evals : int
        Figure evaluations it used [-].
    """

    name: str
    K0: np.ndarray
    objective: float
    K: np.ndarray | None
    message: str
    evals: int

    def as_dict(self) -> dict[str, Any]:
        """The log as plain data."""
        return {
            "name": self.name,
            "K0": [float(v) for v in self.K0],
            "objective": None if math.isnan(self.objective) else self.objective,
            "K": None if self.K is None else [float(v) for v in self.K],
            "message": self.message,
            "evals": self.evals,
        }


class _Feasible(Exception):
    def __init__(self, z: np.ndarray) -> None:
        self.z = z


def _restore(prob: EpigraphProblem, z0: np.ndarray, margin: float, maxiter: int) -> np.ndarray | None:
    """min sum(max(0, margin - g_i)^2) over K by BFGS, stopped at the first point with g >= margin."""
    t0 = z0[5]

    def f(x: np.ndarray) -> tuple[float, np.ndarray]:
        z = np.r_[x, t0]
        prob.figures(z)
        g, J = prob.rows(z, with_t=False)
        v = np.maximum(margin - g, 0.0)
        if not v.any():
            raise _Feasible(z)
        return float(v @ v), -2.0 * (v @ J[:, :5])

    try:
        minimize(f, z0[:5], jac=True, method="BFGS", options={"maxiter": maxiter, "gtol": 1e-10})
    except _Feasible as e:
        return e.z.copy()
    except BudgetExhausted:
        return None
    return None


def _slsqp_rounds(prob: EpigraphProblem, z: np.ndarray, rounds: int, maxiter: int) -> tuple[str, np.ndarray]:
    """SLSQP from z, the rules re-adapted to the roots between rounds; (message, last point)."""
    message = ""
    for _ in range(rounds):
        try:
            prob.freeze_rules(z[:5] * KSCALE)
            F, _ = prob.figures(z)
            z = z.copy()
            z[5] = max(z[5], prob.objective_value(F) * 1.001)
            r = minimize(
                lambda z: z[5],
                z,
                jac=lambda z: np.r_[np.zeros(5), 1.0],
                method="SLSQP",
                constraints=[{"type": "ineq", "fun": prob.fun, "jac": prob.jac}],
                options={"maxiter": maxiter, "ftol": 1e-7},
            )
        except BudgetExhausted:
            return message + "stopped at the evaluation budget", z
        message = str(r.message)
        moved = float(np.max(np.abs(r.x[:5] - z[:5])))
        z = r.x
        if moved < 1e-4:
            break
    return message, z


def run_start(
    prob: EpigraphProblem,
    name: str,
    K0: np.ndarray,
    *,
    rounds: int = 3,
    maxiter: int = 150,
    max_evals: int = 120,
    restore: bool = True,
    restore_margin: float = 0.02,
) -> tuple[StartLog, np.ndarray]:
    """One start: SLSQP rounds, and a restoration phase when they visit no feasible point.

    Parameters
    ----------
    prob : EpigraphProblem
        The problem (its ``best`` is updated).
    name : str
        The start's name.
    K0 : numpy.ndarray
        The start (5,) [m*sqrt(Pa) per state unit].
    rounds, maxiter, max_evals : int
        SLSQP runs (the rules re-adapted between them), iterations per run and the
        evaluation budget of the start [-].
    restore : bool
        Try the restoration phase.
    restore_margin : float
        The slack every row must reach to end the restoration [-].

    Returns
    -------
    log : StartLog
    z : numpy.ndarray
        The last point [K / KSCALE, t].
    """
    z0 = np.concatenate([K0 / KSCALE, [0.0]])
    n0 = prob.evals
    prob.local_best = None
    prob.budget = prob.evals + max_evals
    try:
        F, _ = prob.figures(z0)
        z0[5] = prob.objective_value(F) * 1.01
        message, z = _slsqp_rounds(prob, z0, rounds, maxiter)
        if restore and prob.local_best is None and prob.evals < prob.budget:
            prob.freeze_rules(K0)
            zr = _restore(prob, z0, restore_margin, maxiter)
            if zr is None:
                message += "; restoration failed"
            else:
                m2, z = _slsqp_rounds(prob, zr, rounds, maxiter)
                message += "; restored, then " + m2
    except BudgetExhausted:
        message, z = "stopped at the evaluation budget", z0
    prob.budget = None
    lb = prob.local_best
    log = StartLog(
        name, K0.copy(), lb[0] if lb else math.nan, None if lb is None else lb[1].copy(), message, prob.evals - n0
    )
    return log, z


def stable_perturbations(
    K: np.ndarray, vertices: Sequence[LoopModel], delay: float, n: int, rng: np.random.Generator, spread: float = 0.3
) -> list[np.ndarray]:
    """Up to ``n`` random perturbations K (1 + spread u), u uniform in [-1, 1]^5, stable at every vertex.

    Parameters
    ----------
    K : numpy.ndarray
        The centre (5,) [m*sqrt(Pa) per state unit].
    vertices : sequence of LoopModel
        The vertices checked for stability.
    delay : float
        Input delay [s].
    n : int
        How many [-] (at most 50 n draws).
    rng : numpy.random.Generator
        The random generator.
    spread : float
        Relative size of the perturbation [-].

    Returns
    -------
    list of numpy.ndarray
    """
    out: list[np.ndarray] = []
    for _ in range(50 * n):
        if len(out) >= n:
            break
        Kp = K * (1 + spread * rng.uniform(-1, 1, 5))
        if max(rightmost_root_grad(Kp, p, delay, grad=False).real for p in vertices) < 0:
            out.append(Kp)
    return out


def run_starts(
    prob: EpigraphProblem,
    starts: list[tuple[str, np.ndarray]],
    vertices: Sequence[LoopModel],
    *,
    perturb: int = 2,
    seed: int = 0,
    verbose: bool = False,
    **kw: Any,
) -> tuple[list[StartLog], np.ndarray]:
    """Every start, then ``perturb`` stable perturbations of the best point found.

    Parameters
    ----------
    prob : EpigraphProblem
        The problem.
    starts : list of (str, numpy.ndarray)
        Named starts (5,) [m*sqrt(Pa) per state unit].
    vertices : sequence of LoopModel
        The vertices (stability of the perturbations).
    perturb : int
        Perturbed starts [-].
    seed : int
        Seed of the perturbations [-].
    verbose : bool
        Print one line per start.
    **kw
        To :func:`run_start`.

    Returns
    -------
    logs : list of StartLog
    last : numpy.ndarray
        The last point of the last start [K / KSCALE, t] (for the error message when none is feasible).
    """
    logs: list[StartLog] = []
    queue = list(starts)
    rng = np.random.default_rng(seed)
    perturbed = False
    z = np.zeros(6)
    while queue:
        name, K0 = queue.pop(0)
        log, z = run_start(prob, name, K0, **kw)
        logs.append(log)
        if verbose:
            print(f"start {name}: objective {log.objective:.4f} ({log.message}, {log.evals} evaluations)")
        if not queue and perturb and not perturbed and prob.best is not None:
            perturbed = True
            Ks = stable_perturbations(prob.best[1], vertices, prob.delay, perturb, rng)
            queue = [(f"perturbation {i}", Kp) for i, Kp in enumerate(Ks)]
    return logs, z
