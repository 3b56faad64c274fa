"""The LMI problem of a method as a cvxpy problem, compiled once and re-solved (any cvxpy SDP solver).

The reference path: :mod:`.conic` builds the same problem for Clarabel directly and is the
default of ``design_master``; this one is used for other solvers and with ``backend="cvxpy"``.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Sequence

import numpy as np

from ..errors import SolverError
from .blocks import BUILDERS, CvxpyOps, delay_scalars, lmi_margin, make_variables
from .scaling import Plant

__all__ = ["import_cvxpy", "check_solver", "LMIProblem"]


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
        self.retries = 0

    def values(self) -> dict:
        """The variables' values of the last solve, as float numpy arrays keyed like ``V``."""
        return {k: np.array(v.value, float) for k, v in self.V.items()}

    def _solve(self, delta_lb: float, tau: float, eps_d: float | None) -> str:
        self.delta_lb.value = float(delta_lb)
        for k, v in delay_scalars(self.method, tau, eps_d).items():
            self.par[k].value = v
        t0 = time.perf_counter()
        status = self._try()
        if status in ("solver_error", "user_limit"):  # no evidence either way: once more (conic.RETRY_SETTINGS)
            self.retries += 1
            status = self._try()
        self.solve_time += time.perf_counter() - t0
        self.solves += 1
        self.statuses.append(status)
        return status

    def _try(self) -> str:
        try:
            with warnings.catch_warnings():
                # cvxpy warns on optimal_inaccurate; the status is recorded and the point checked in numpy
                warnings.simplefilter("ignore", UserWarning)
                self.problem.solve(solver=self.solver)
            return str(self.problem.status)
        except self.cp.error.SolverError:
            return "solver_error"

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
