"""Robust H-infinity master synthesis over the mass polytope with input delay (seed sec. III.A).

The master gain v = K x (virtual flow v = x6*w0 [m*sqrt(Pa)], seed eq. 7) is
designed for  dx/dt = A_k x + B K x(t - tau) + B1_k w,  z1 = C1_k x,
z2 = C2_k x  at the four vertices k of the mass box (seed eqs. 11-12).

Methods (``method=``), derived in docs/synthesis.md:

* ``"seed"``      -- the seed's Theorem 2, corrected (free-weighting matrices,
  functional (16), Jensen-type bound via M, -P Q^-1 P <= Q - 2P).
* ``"brl"``       -- delay-free bounded-real-lemma state-feedback LMI (tau = 0).
* ``"wirtinger"`` -- Wirtinger-based integral inequality (Seuret & Gouaisbaut,
  Automatica 49 (2013) 2860-2866) with a descriptor slack and
  vertex-dependent Lyapunov-Krasovskii matrices; less conservative.
* ``"direct"``    -- structured direct search over K (in the spirit of
  hinfstruct/systune): minimise the swept max-over-vertices H-infinity norm
  of the delayed loop subject to a spectral-abscissa margin.  Not a Lyapunov
  certificate (``MasterDesign.certificate`` is False).

gamma is minimised by bisection over feasibility problems (Clarabel), the
states and the input are scaled first (``_Scaling``), and every result is
verified by ``suspension.analysis.verify`` plus the eigenvalues of the LMI
blocks rebuilt in numpy from the returned variables.
"""
from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass, field, replace as _replace
from typing import Any, Optional, Sequence

import numpy as np
import scipy.linalg as sla

from . import analysis as _an
from .errors import DesignVerificationError, InfeasibleDesignError, SolverError
from .params import HydraulicActuator, QuarterCar, Uncertainty, check_nonnegative, check_positive

__all__ = [
    "MasterDesign",
    "verify_design",
    "Plant",
    "design_master",
    "lmi_design",
    "METHODS",
]

METHODS = ("seed", "brl", "wirtinger", "direct")


# ---------------------------------------------------------------- plant data
@dataclass(frozen=True, eq=False)
class Plant:
    """One vertex: x' = A x + B u(t - tau) + B1 w, z1 = C1 x + D1 u(t - tau), z2 = C2 x (peak rows)."""

    A: np.ndarray
    B: np.ndarray
    B1: np.ndarray
    C1: np.ndarray
    D1: np.ndarray
    C2: np.ndarray

    @staticmethod
    def make(A, B, B1, C1, D1=None, C2=None) -> "Plant":
        A = np.atleast_2d(np.asarray(A, float))
        n = A.shape[0]
        B = np.asarray(B, float).reshape(n, -1)
        B1 = np.asarray(B1, float).reshape(n, -1)
        C1 = np.atleast_2d(np.asarray(C1, float))
        D1 = np.zeros((C1.shape[0], B.shape[1])) if D1 is None else np.asarray(D1, float).reshape(C1.shape[0], B.shape[1])
        C2 = np.zeros((0, n)) if C2 is None else np.atleast_2d(np.asarray(C2, float)).reshape(-1, n)
        return Plant(A, B, B1, C1, D1, C2)


def _lazy_cvxpy():
    try:
        import cvxpy as cp  # type: ignore
    except ImportError as exc:  # pragma: no cover - depends on the machine
        raise SolverError("the LMI methods need cvxpy and the clarabel SDP solver: pip install cvxpy clarabel") from exc
    return cp


def _check_solver(cp, solver: str) -> None:
    if solver.upper() not in cp.installed_solvers():
        hint = "pip install clarabel" if solver.upper() == "CLARABEL" else f"install the {solver} solver or use solver='CLARABEL' (pip install clarabel)"
        raise SolverError(f"SDP solver {solver!r} is not installed: {hint}", solver=solver)


# ----------------------------------------------------------------- LMI blocks
# Each builder returns (variables, blocks(V, lib) -> list[(name, matrix)]): every
# matrix must be negative definite.  ``lib`` is numpy (rebuild for the
# verification) or a small cvxpy adapter, so the solved and the checked LMIs
# are the same code.
class _NP:
    bmat = staticmethod(np.block)

    @staticmethod
    def zeros(r, c):
        return np.zeros((r, c))

    @staticmethod
    def eye(r):
        return np.eye(r)


class _CP(_NP):
    """The same block builders over cvxpy expressions (constants stay numpy)."""

    def __init__(self, cp):
        self.cp = cp

    def bmat(self, rows):
        return self.cp.bmat(rows)


def _peak_blocks(P_like, K_bar, plants: Sequence[Plant], umax: Optional[float], eps: float, lib, tag: str, X_like=None):
    """Seed (28) corrected with C2j P_bar and (29) with K_bar (docs/synthesis.md, sec. 3).

    [-1, sqrt(eps) C2j P_bar; *, -P_bar] < 0  <=>  eps C2j' C2j < P
    [-1, sqrt(eps) K_bar;     *, -umax^2 P_bar] < 0  <=>  eps K' K < umax^2 P
    """
    out = []
    X_like = P_like if X_like is None else X_like  # the congruence factor (P_bar, or Wirtinger's X)
    se = math.sqrt(eps)
    seen = set()
    for k, p in enumerate(plants):
        for j in range(p.C2.shape[0]):
            row = p.C2[j : j + 1, :]
            key = tuple(np.round(row.ravel(), 14))
            if key in seen:
                continue  # rows that do not depend on the vertex are imposed once
            seen.add(key)
            out.append((f"peak z2[{j}] vertex {k}{tag}", lib.bmat([[-np.eye(1), se * (row @ X_like)], [se * (row @ X_like).T, -P_like]])))
    if umax is not None:
        out.append((f"input bound{tag}", lib.bmat([[-np.eye(1), se * K_bar], [se * K_bar.T, -(umax**2) * P_like]])))
    return out


def _seed_blocks(V, plants, sc, delta, umax, eps, lib, rho=1.0, qbar="PQP"):
    """Corrected Theorem 2 (seed eq. 27-29), derived from Theorem 1 (eq. 13-15) in docs/synthesis.md.

    Congruence of (13) with diag(X, X, 1, I, X, I), X = P^-1 = P_bar, gives
    the Gamma column block -Q^-1 and the M column block -X Q X.  With
    Q_bar = X Q X (the seed's choice, its -Q_bar sits on the M block) the
    Gamma block -Q^-1 = -P_bar Q_bar^-1 P_bar <= rho^2 Q_bar - 2 rho P_bar.
    ``qbar="Qinv"`` is the other consistent choice, Q_bar = Q^-1: then the Gamma
    block is -Q_bar and the M block -P_bar Q_bar^-1 P_bar <= rho^2 Q_bar - 2 rho P_bar.
    """
    if qbar not in ("PQP", "Qinv"):
        raise ValueError(f"qbar must be 'PQP' or 'Qinv', got {qbar!r}")
    P, Q, Kb = V["P"], V["Q"], V["K"]
    n = P.shape[0]
    st = sc["st"]  # sqrt(tau) (a cvxpy Parameter when solving)
    out = []
    for k, p in enumerate(plants):
        M1, M2, M3 = V[f"M1_{k}"], V[f"M2_{k}"], V[f"M3_{k}"]
        A, B, B1, C1, D1 = p.A, p.B, p.B1, p.C1, p.D1
        nz, nw = C1.shape[0], B1.shape[1]
        Z = lib.zeros
        Pi11 = A @ P + P @ A.T + M1 + M1.T
        Pi12 = B @ Kb - M1 + M2.T
        Pi13 = B1 + M3.T
        Pi22 = -(M2 + M2.T)
        Pi23 = -M3.T
        Pi33 = -delta * np.eye(nw)
        G = [st * (P @ A.T), st * (Kb.T @ B.T), st * B1.T]  # sqrt(tau) Gamma_bar' (Gamma_bar = [A P_bar, B K_bar, B1])
        Mc = [st * M1, st * M2, st * M3]  # sqrt(tau) M_bar
        Nc = [P @ C1.T, Kb.T @ D1.T, Z(nw, nz)]  # N_bar' = [C1 P_bar, D1 K_bar, 0]'
        blk = lib.bmat(
            [
                [Pi11, Pi12, Pi13, G[0], Mc[0], Nc[0]],
                [Pi12.T, Pi22, Pi23, G[1], Mc[1], Nc[1]],
                [Pi13.T, Pi23.T, Pi33, G[2], Mc[2], Nc[2]],
                [G[0].T, G[1].T, G[2].T, (rho**2 * Q - 2 * rho * P) if qbar == "PQP" else -Q, Z(n, n), Z(n, nz)],
                [Mc[0].T, Mc[1].T, Mc[2].T, Z(n, n), -Q if qbar == "PQP" else (rho**2 * Q - 2 * rho * P), Z(n, nz)],
                [Nc[0].T, Nc[1].T, Nc[2].T, Z(nz, n), Z(nz, n), -np.eye(nz)],
            ]
        )
        out.append((f"(27) vertex {k}", blk))
    out.append(("P_bar > 0", -P))
    out.append(("Q_bar > 0", -Q))
    out += _peak_blocks(P, Kb, plants, umax, eps, lib, "")
    return out


def _brl_blocks(V, plants, sc, delta, umax, eps, lib):
    """Delay-free state-feedback bounded real lemma (X = P^-1, K_bar = K X), common X over vertices."""
    P, Kb = V["P"], V["K"]
    out = []
    for k, p in enumerate(plants):
        A, B, B1, C1, D1 = p.A, p.B, p.B1, p.C1, p.D1
        nz, nw = C1.shape[0], B1.shape[1]
        AX = A @ P + B @ Kb
        CX = C1 @ P + D1 @ Kb
        blk = lib.bmat(
            [
                [AX + AX.T, B1, CX.T],
                [B1.T, -delta * np.eye(nw), np.zeros((nw, nz))],
                [CX, np.zeros((nz, nw)), -np.eye(nz)],
            ]
        )
        out.append((f"BRL vertex {k}", blk))
    out.append(("P_bar > 0", -P))
    out += _peak_blocks(P, Kb, plants, umax, eps, lib, "")
    return out


def _wirtinger_blocks(V, plants, sc, delta, umax, eps, lib):
    """Wirtinger-based LKF with a descriptor slack (docs/synthesis.md, sec. 5).

    zeta = [x, x', x(t-h), (1/h) int x, w] in coordinates x = X zeta_x (X common,
    non-symmetric), V_k = eta' P_k eta + int x' S_k x + h int int x'' R_k x',
    eta = [x; int x].  The descriptor term 2 (x + eps_d x')' X^-T (-x' + A x + B K x_h + B1 w) = 0
    makes everything affine in X and K_bar = K X, so P_k, S_k, R_k can depend on the vertex.
    """
    X, Kb, W = V["X"], V["K"], V["W"]
    n = X.shape[0]
    h, h2, eps_d = sc["h"], sc["h2"], sc["eps_d"]  # tau, tau^2, descriptor slack (Parameters when solving)
    out = []
    I = np.eye(n)
    Zn = np.zeros((n, n))
    for k, p in enumerate(plants):
        A, B, B1, C1, D1 = p.A, p.B, p.B1, p.C1, p.D1
        nz, nw = C1.shape[0], B1.shape[1]
        P, S, R = V[f"P_{k}"], V[f"S_{k}"], V[f"R_{k}"]
        P11, P12, P22 = P[:n, :n], P[:n, n:], P[n:, n:]
        # sym(Pi1' P Pi2), Pi1 = [e1; h e4], Pi2 = [e2; e1 - e3]  (V1 = eta' P eta, eta' = [x, x - x_h])
        # blocks over (e1, e2, e3, e4): Pi1' P Pi2 =
        #   e1' (P11 e2 + P12 (e1 - e3)) + h e4' (P12' e2 + P22 (e1 - e3))
        T = {}

        def add(i, j, Mx):
            T[(i, j)] = T.get((i, j), 0) + Mx

        add(0, 1, P11)
        add(0, 0, P12)
        add(0, 2, -P12)
        add(3, 1, h * P12.T)
        add(3, 0, h * P22)
        add(3, 2, -h * P22)
        # descriptor: (e1 + eps_d e2)' (-X e2 + A X e1 + B Kb e3 + B1 e5)
        rhs = {1: -X, 0: A @ X, 2: B @ Kb, 4: B1}
        for j, Mx in rhs.items():
            add(0, j, Mx)
            add(1, j, eps_d * Mx)
        dims = [n, n, n, n, nw]

        def blockval(i, j):
            a = T.get((i, j), None)
            b = T.get((j, i), None)
            val = 0
            if a is not None:
                val = val + a
            if b is not None:
                val = val + b.T
            return val

        # quadratic terms (already symmetric)
        Q = {}

        def addq(i, j, Mx):
            Q[(i, j)] = Q.get((i, j), 0) + Mx

        addq(0, 0, S)
        addq(2, 2, -S)
        addq(1, 1, h2 * R)
        # -(e1 - e3)' R (e1 - e3)
        for (i, si) in ((0, 1.0), (2, -1.0)):
            for (j, sj) in ((0, 1.0), (2, -1.0)):
                addq(i, j, -si * sj * R)
        # -3 (e1 + e3 - 2 e4)' R (e1 + e3 - 2 e4)
        coef = ((0, 1.0), (2, 1.0), (3, -2.0))
        for (i, si) in coef:
            for (j, sj) in coef:
                addq(i, j, -3.0 * si * sj * R)
        addq(4, 4, -delta * np.eye(nw))
        rows = []
        for i in range(5):
            row = []
            for j in range(5):
                v = blockval(i, j)
                v = v + Q[(i, j)] if (i, j) in Q else v
                if isinstance(v, int) and v == 0:
                    v = np.zeros((dims[i], dims[j]))
                row.append(v)
            rows.append(row)
        # z1 = C1 x + D1 K x_h -> Schur column [ (C1 X)'; 0; (D1 Kb)'; 0; 0 ]
        zc = [(C1 @ X).T, np.zeros((n, nz)), (D1 @ Kb).T, np.zeros((n, nz)), np.zeros((nw, nz))]
        for i in range(5):
            rows[i].append(zc[i])
        rows.append([zc[i].T for i in range(5)] + [-np.eye(nz)])
        out.append((f"Wirtinger vertex {k}", lib.bmat(rows)))
        out.append((f"P_{k} > 0", -P))
        out.append((f"S_{k} > 0", -S))
        out.append((f"R_{k} > 0", -R))
        # V >= x' W x at this vertex: P_k - diag(W_bar, 0) >= 0 (then (28)-(29) on W_bar)
        out.append((f"P_{k} >= diag(W, 0)", lib.bmat([[W - P11, -P12], [-P12.T, -P22]])))
    out.append(("W > 0", -W))
    out += _peak_blocks(W, Kb, plants, umax, eps, lib, "", X_like=X)
    return out


def _make_vars(cp, method: str, n: int, m: int, nw: int, r: int) -> dict:
    V: dict = {"K": cp.Variable((m, n), name="K_bar")}
    if method == "seed":
        V["P"] = cp.Variable((n, n), symmetric=True, name="P_bar")
        V["Q"] = cp.Variable((n, n), symmetric=True, name="Q_bar")
        for k in range(r):
            V[f"M1_{k}"] = cp.Variable((n, n), name=f"M1_{k}")
            V[f"M2_{k}"] = cp.Variable((n, n), name=f"M2_{k}")
            V[f"M3_{k}"] = cp.Variable((nw, n), name=f"M3_{k}")
    elif method == "brl":
        V["P"] = cp.Variable((n, n), symmetric=True, name="P_bar")
    elif method == "wirtinger":
        V["X"] = cp.Variable((n, n), name="X")
        V["W"] = cp.Variable((n, n), symmetric=True, name="W_bar")
        for k in range(r):
            V[f"P_{k}"] = cp.Variable((2 * n, 2 * n), symmetric=True, name=f"P_{k}")
            V[f"S_{k}"] = cp.Variable((n, n), symmetric=True, name=f"S_{k}")
            V[f"R_{k}"] = cp.Variable((n, n), symmetric=True, name=f"R_{k}")
    else:  # pragma: no cover
        raise ValueError(method)
    return V


_BUILDERS = {"seed": _seed_blocks, "brl": _brl_blocks, "wirtinger": _wirtinger_blocks}


def _gain_from_vars(method: str, V: dict) -> np.ndarray:
    """K = K_bar P_bar^-1 (seed eq. 30) or K_bar X^-1 (Wirtinger's descriptor slack)."""
    M = V["X"] if method == "wirtinger" else V["P"]
    return np.linalg.solve(M.T, V["K"].T).T


def _scalars(method: str, tau: float, eps_d: Optional[float] = None) -> dict:
    """The delay-dependent scalars of the blocks (seed: sqrt(tau); Wirtinger: tau, tau^2, eps_d)."""
    if method == "wirtinger":
        return {"h": float(tau), "h2": float(tau) ** 2, "eps_d": float(_default_eps_d(tau) if eps_d is None else eps_d)}
    return {"st": math.sqrt(max(float(tau), 0.0))}


def lmi_margin(method: str, V: dict, plants: Sequence[Plant], tau: float, delta: float, umax, eps, eps_d=None, **opts) -> tuple[float, str]:
    """Worst (largest) eigenvalue over the LMI blocks rebuilt in numpy from V (all must be < 0), and its block."""
    worst, where = -math.inf, ""
    for name, M in _BUILDERS[method](V, plants, _scalars(method, tau, eps_d), delta, umax, eps, _NP, **opts):
        M = np.asarray(M, float)
        M = 0.5 * (M + M.T)
        e = float(np.linalg.eigvalsh(M)[-1])
        if e > worst:
            worst, where = e, name
    return worst, where


class _LMIProblem:
    """min delta s.t. the LMIs(delta), delta >= delta_lb: compiled once (cvxpy Parameters for
    delta_lb and the delay scalars), re-solved by the gamma bisection and the delay search.

    With delta_lb = 0 it is the direct min of delta = gamma^2 (its status is often
    optimal_inaccurate: the LMIs are tight there), used only as a starting guess.
    With delta_lb = delta_c above the optimum the solver stops at delta = delta_c with
    strictly feasible LMIs: a feasibility test at gamma^2 = delta_c that Clarabel
    solves to status optimal (docs/synthesis.md, sec. 6).
    """

    def __init__(self, method: str, plants: Sequence[Plant], umax, eps: float, solver: str, margin: float, **opts):
        cp = _lazy_cvxpy()
        _check_solver(cp, solver)
        self.cp, self.method, self.plants, self.umax, self.eps, self.solver, self.opts = cp, method, plants, umax, eps, solver, opts
        p0 = plants[0]
        n, m, nw = p0.A.shape[0], p0.B.shape[1], p0.B1.shape[1]
        self.V = _make_vars(cp, method, n, m, nw, len(plants))
        self.delta = cp.Variable(nonneg=True, name="delta")
        self.delta_lb = cp.Parameter(nonneg=True, name="delta_lb")
        keys = ("h", "h2", "eps_d") if method == "wirtinger" else ("st",)
        self.par = {k: cp.Parameter(nonneg=True, name=k) for k in keys}
        cons = [self.delta >= self.delta_lb]
        for name, M in _BUILDERS[method](self.V, plants, self.par, self.delta, umax, eps, _CP(cp), **opts):
            cons.append(0.5 * (M + M.T) << -margin * np.eye(M.shape[0]))
        self.problem = cp.Problem(cp.Minimize(self.delta), cons)
        self.solves = 0
        self.solve_time = 0.0
        self.statuses: list = []

    def values(self) -> dict:
        return {k: np.array(v.value, float) for k, v in self.V.items()}

    def _solve(self, delta_lb: float, tau: float, eps_d: Optional[float]) -> str:
        self.delta_lb.value = float(delta_lb)
        for k, v in _scalars(self.method, tau, eps_d).items():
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

    def guess(self, tau: float, eps_d: Optional[float] = None) -> Optional[float]:
        """Direct min of delta (delta_lb = 0): a starting guess only."""
        status = self._solve(0.0, tau, eps_d)
        d = self.delta.value
        if status in ("optimal", "optimal_inaccurate") and d is not None and np.isfinite(d) and d > 0:
            return float(d)
        return None

    def check(self, delta: float, tau: float, eps_d: Optional[float] = None) -> tuple[bool, str, Optional[dict], float]:
        """Is gamma^2 = delta certified at delay tau?  Feasible only if the rebuilt blocks are negative definite.

        A solver status is never trusted alone: 'optimal' points are checked in
        numpy, 'optimal_inaccurate' ones count only if that check passes, and a
        solver failure counts as infeasible (conservative).
        """
        status = self._solve(delta, tau, eps_d)
        if status not in ("optimal", "optimal_inaccurate"):
            return False, status, None, math.nan
        d = self.delta.value
        V = self.values()
        if d is None or not np.isfinite(d) or d > delta * (1 + 1e-7) or any(not np.all(np.isfinite(v)) for v in V.values()):
            return False, status, None, math.nan
        marg, _ = lmi_margin(self.method, V, self.plants, tau, float(delta), self.umax, self.eps, eps_d=eps_d, **self.opts)
        return marg < 0, status, V, marg


def _bisect_gamma(prob: _LMIProblem, tau: float, gamma_hi: float = 1e3, rtol: float = 1e-3, guess: Optional[float] = None, eps_d=None, max_iter: int = 40):
    """Smallest feasible gamma (relative tolerance rtol) by bisection on log(gamma) over feasibility problems.

    With a ``guess`` (from a direct min-delta solve) the bracket starts at
    [guess, guess (1 + rtol)] and widens geometrically only if needed.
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
    umax: Optional[float] = None,
    eps: float = 1.0,
    solver: str = "CLARABEL",
    gamma_hi: float = 1e3,
    rtol: float = 1e-3,
    margin: float = 1e-8,
    eps_d: Optional[float] = None,
    guess: bool = True,
    problem: Optional[_LMIProblem] = None,
    **opts,
) -> dict:
    """Minimum-gamma LMI design for generic vertex plants (already scaled by the caller).

    Returns a dict with K (m x n), gamma, variables, status, lmi_margin,
    solves, solve_time, problem; raises InfeasibleDesignError if even
    gamma_hi is infeasible.
    """
    if method not in _BUILDERS:
        raise ValueError(f"method must be one of {tuple(_BUILDERS)}, got {method!r}")
    tau = 0.0 if method == "brl" else float(delay)
    if method != "brl" and tau <= 0:
        raise ValueError(f"method {method!r} needs delay > 0 (use method='brl' for delay 0), got {delay!r}")
    t0 = time.perf_counter()
    prob = problem or _LMIProblem(method, plants, umax, eps, solver, margin, **opts)
    g0 = None
    if guess:
        d0 = prob.guess(tau, eps_d)
        g0 = None if d0 is None else math.sqrt(d0)
    gamma, status, V, marg = _bisect_gamma(prob, tau, gamma_hi, rtol, g0, eps_d)
    if gamma is None:
        raise InfeasibleDesignError(
            f"method {method!r}: no certificate at delay {tau * 1e3:.4g} ms even for gamma = {gamma_hi:g} (last status {status})",
            method=method,
        )
    return {
        "K": _gain_from_vars(method, V),
        "gamma": float(gamma),
        "variables": V,
        "status": status,
        "lmi_margin": float(marg),
        "solves": prob.solves,
        "solve_time": time.perf_counter() - t0,
        "problem": prob,
        "eps_d": eps_d,
    }


# -------------------------------------------------------------------- scaling
@dataclass(frozen=True, eq=False)
class _Scaling:
    """x = T x_s, v = su v_s, t = t0 t_s; K = su K_s T^-1 and gamma is unchanged (see ``plant``)."""

    T: np.ndarray  # diagonal entries
    su: float
    t0: float = 1.0  # time unit [s]: t = t0 t_s (delay_s = delay / t0)

    @staticmethod
    def for_plants(models, umax: Optional[float] = None, t0: float = 1.0) -> "_Scaling":
        """T from scipy.linalg.matrix_balance of sum_k |A_k| (power-of-2 diagonal); su = umax.

        With su = umax the input bound (29) reads |v_s| <= 1; su = 1/|T^-1 B|
        (unit input column) made Clarabel stop at optimal_inaccurate or fail
        much earlier in the gamma bisection (docs/synthesis.md, sec. 6).
        """
        Aabs = sum(np.abs(m.A) for m in models)
        _, (s, _p) = sla.matrix_balance(Aabs, permute=False, separate=True)
        T = s.astype(float)
        su = float(umax) if umax is not None else 100.0
        return _Scaling(T, su, float(t0))

    def plant(self, m) -> Plant:
        """Scaled vertex.  Time t = t0 t_s with w_s = sqrt(t0) w and z1_s = sqrt(t0) z1 keeps
        ||z1||/||w|| (so gamma), the energy bound of (28)-(29) and K unchanged:
        A_s = t0 T^-1 A T, B_s = t0 T^-1 B su, B1_s = sqrt(t0) T^-1 B1, C1_s = sqrt(t0) C1 T."""
        T, t0, r = self.T, self.t0, math.sqrt(self.t0)
        return Plant.make(
            t0 * m.A * T[None, :] / T[:, None],
            t0 * m.B / T[:, None] * self.su,
            r * m.B1 / T[:, None],
            r * m.C1 * T[None, :],
            r * m.D1 * self.su,
            m.C2 * T[None, :],
        )

    def unscale_gain(self, Ks: np.ndarray) -> np.ndarray:
        return (self.su * np.asarray(Ks, float).reshape(-1) / self.T)

    def scale_gain(self, K: np.ndarray) -> np.ndarray:
        return np.asarray(K, float).reshape(-1) * self.T / self.su


# --------------------------------------------------------------------- result
@dataclass(frozen=True, eq=False)
class MasterDesign:
    """Result of :func:`design_master`.

    K: gain (5,), v = K x in m*sqrt(Pa) (seed eq. 30); gamma: certified (LMI
    methods) or verified swept (direct) H-infinity level from dxr/dt to z1;
    variables: LMI variables in the *scaled* coordinates ``scaling`` (x = T x_s,
    v = su v_s); vertices: (ms, mu) pairs; certificate: True for a
    Lyapunov-Krasovskii/LMI certificate, False for ``method="direct"``.
    """

    K: np.ndarray
    gamma: float
    variables: dict
    vertices: tuple
    method: str
    solver: str
    status: str
    solve_time: float
    verification: Optional[_an.VerificationReport]
    certificate: bool
    delay: float
    spec: dict = field(default_factory=dict)
    scaling: Optional[_Scaling] = None
    lmi_margin: Optional[float] = None
    notes: str = ""

    def summary(self) -> str:
        s = (
            f"method {self.method} ({'LMI certificate' if self.certificate else 'no Lyapunov certificate: direct search, verified by analysis only'}), "
            f"delay {self.delay * 1e3:.4g} ms, gamma {self.gamma:.5g}, K = {np.array2string(self.K, precision=5)}, "
            f"solver {self.solver} status {self.status}, {self.solve_time:.3g} s"
        )
        if self.verification is not None:
            s += "\n" + self.verification.summary()
        return s

    def plot(self, ax=None, delay: Optional[float] = None):
        """Swept |G(jw)| from dxr/dt to z1 of the delayed loop at each vertex, against gamma (needs matplotlib)."""
        from .plots import pyplot

        plt = pyplot()
        ax = ax or plt.subplots(figsize=(7, 4.5))[1]
        tau = self.delay if delay is None else delay
        w = np.logspace(-1, 4, 800)
        car, act = self.spec["car"], self.spec["actuator"]
        for ms, mu in self.vertices:
            m = _an.linear_model(car, act, ms, mu)
            G = _an._freq_response(m.A, m.B @ self.K.reshape(1, -1), m.B1, m.C1, np.zeros((1, 5)), tau, w)
            ax.loglog(w, np.abs(G[:, 0, 0]), label=f"ms={ms:g}, mu={mu:g}")
        ax.axhline(self.gamma, ls="--", color="k", label=f"γ = {self.gamma:.4g} ({'certificate' if self.certificate else 'not a certificate'})")
        ax.set_xlabel("ω [rad/s]")
        ax.set_ylabel("|z1 / ẋr| [1/s]")
        ax.set_title(f"method {self.method}, delay {tau * 1e3:g} ms: body acceleration per road velocity", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        return ax


# ---------------------------------------------------------------- validation
def _check_spec(uncertainty: Uncertainty, car: QuarterCar, delay, zmax, umax, eps, fmax, method) -> None:
    check_nonnegative("delay", delay)
    check_positive("zmax", zmax)
    if umax is not None:
        check_positive("umax", umax)
    check_positive("eps", eps)
    if fmax is not None:
        check_positive("fmax", fmax)
    for name in ("ms", "mu"):
        v = check_nonnegative(f"uncertainty.{name}", getattr(uncertainty, name))
        if v >= getattr(car, name):
            raise ValueError(f"uncertainty.{name}={v!r} must be smaller than car.{name}={getattr(car, name)!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")


# ------------------------------------------------------------------- design
def _largest_certified_delay(prob: _LMIProblem, delay: float, gamma_hi: float, eps_d=None, steps: int = 7) -> float:
    """Bisection on the delay of feasibility at gamma_hi (effort capped at ``steps`` solves; eps_d follows the default rule)."""
    lo, hi = 0.0, float(delay)
    for _ in range(steps):
        mid = 0.5 * (lo + hi)
        ok = prob.check(gamma_hi**2, mid, None)[0]
        if ok:
            lo = mid
        else:
            hi = mid
    return lo


def _fast_abscissa(A0: np.ndarray, A1: np.ndarray, tau: float, N: int = 12) -> tuple[float, list]:
    """Rightmost root for the search loop: one collocation (N nodes) + Newton on the 3 rightmost.

    No convergence loop (speed); the final gain is checked by analysis.verify,
    which has one.
    """
    if tau == 0:
        ev = np.linalg.eigvals(A0 + A1)
        return float(ev.real.max()), list(np.abs(ev.imag))
    ev = _an.characteristic_roots_dde(A0, A1, tau, N)
    best = -math.inf
    for lam in ev[:3]:
        r, _ = _an._newton_root(A0, A1, tau, complex(lam))
        best = max(best, r.real)
    # frequencies of the 12 rightmost roots (the lightly damped peaks)
    freqs = sorted({abs(float(z.imag)) for z in ev[:24] if abs(z.imag) > 0})
    return best, freqs


def _direct_search(models, K0: np.ndarray, delay: float, scaling: _Scaling, margin: float, maxiter: int, points: int):
    """Nelder-Mead on the scaled gain: minimise max over ``models`` of the swept norm, with a penalty
    when the spectral abscissa exceeds -margin (a structured, hinfstruct-like search)."""
    from scipy.optimize import minimize

    pl = [(m.A, m.B, m.B1, m.C1) for m in models]

    def cost(ks: np.ndarray) -> float:
        K = scaling.unscale_gain(ks).reshape(1, -1)
        roots = [_fast_abscissa(A, B @ K, delay) for A, B, B1, C1 in pl]
        worst = max(r[0] for r in roots)
        if worst > -margin:
            return 1e3 + 10.0 * (worst + margin)
        # the sweep includes the frequencies of the rightmost roots, so the search cannot hide a
        # lightly damped peak between grid points
        return max(
            _an.hinf_norm_dde(A, B @ K, B1, C1, delay, points=points, check_stability=False, extra_freqs=r[1])[0]
            for (A, B, B1, C1), r in zip(pl, roots)
        )

    x0 = scaling.scale_gain(K0)
    res = minimize(cost, x0, method="Nelder-Mead", options={"maxiter": maxiter, "xatol": 1e-5, "fatol": 1e-5, "adaptive": True})
    return scaling.unscale_gain(res.x), float(res.fun), res


def design_master(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    delay: float = 0.005,
    zmax: float = 0.08,
    umax: Optional[float] = 1500.0,
    eps: float = 1.0,
    method: str = "seed",
    fmax: Optional[float] = None,
    solver: str = "CLARABEL",
    verify: bool = True,
    *,
    gamma_hi: float = 1e3,
    rtol: float = 1e-3,
    search_delay: bool = True,
    direct_start: Optional[Sequence[float]] = None,
    direct_margin: float = 0.5,
    direct_maxiter: int = 400,
    grid: int = 3,
    **opts: Any,
) -> MasterDesign:
    """Design the robust H-infinity master gain v = K x (seed sec. III.A, corrected).

    umax bounds |v| = |K x| in m*sqrt(Pa), as printed in the seed's (10)/(29)
    (the seed calls it a force in N, but v is the virtual flow x6*w0); the
    physical actuator force bound |S x5/eta| <= fmax [N] is the separate extra
    z2 row ``fmax`` (docs/synthesis.md, sec. 4).  ``opts`` go to the LMI
    builder (``rho``, ``qbar`` for "seed"; ``eps_d`` [s] or "search" for "wirtinger").

    Raises ValueError (bad spec), InfeasibleDesignError (no certificate; the
    message gives the largest certified delay), SolverError (solver missing or
    failed), DesignVerificationError (verification failed).
    """
    _check_spec(uncertainty, car, delay, zmax, umax, eps, fmax, method)
    delay = float(delay)
    verts = tuple(uncertainty.vertices(car))
    models = [_an.linear_model(car, actuator, ms, mu, zmax=zmax, fmax=fmax) for ms, mu in verts]
    # time unit = the delay (delay_s = 1): the seed's A has entries up to ~1.5e3 1/s, tau A ~ 1 is well scaled
    sc = _Scaling.for_plants(models, umax, t0=delay if delay > 0 else 0.005)
    plants = [sc.plant(m) for m in models]
    umax_s = None if umax is None else float(umax) / sc.su  # |v| <= umax <=> |v_s| <= umax / su
    spec = dict(car=car, actuator=actuator, uncertainty=uncertainty, delay=delay, zmax=zmax, umax=umax, eps=eps, fmax=fmax)
    t0 = time.perf_counter()
    notes = ""
    if method in ("seed", "wirtinger", "brl"):
        if method != "brl" and delay == 0:
            raise ValueError(f"method {method!r} needs delay > 0; use method='brl' for delay 0")
        eps_d = opts.pop("eps_d", None) if method == "wirtinger" else None
        delay_s = delay / sc.t0
        prob = _LMIProblem(method, plants, umax_s, eps, solver, 1e-8, **opts)
        if isinstance(eps_d, str):
            if eps_d != "search":
                raise ValueError(f"eps_d must be a time [s], None or 'search', got {eps_d!r}")
            eps_d = _search_eps_d(prob, delay_s)
        else:
            eps_d = None if eps_d is None else float(eps_d) / sc.t0  # seconds -> scaled time
        try:
            res = lmi_design(plants, delay_s, method=method, umax=umax_s, eps=eps, solver=solver, gamma_hi=gamma_hi, rtol=rtol, eps_d=eps_d, problem=prob, **opts)
        except InfeasibleDesignError:
            if prob.statuses and all(st == "solver_error" for st in prob.statuses):
                raise SolverError(
                    f"method {method!r}: solver {solver} failed on every solve (status solver_error) at delay {delay * 1e3:.4g} ms; "
                    "hint: the problem may be badly scaled or at the edge of feasibility, try another delay or solver='CLARABEL'",
                    status="solver_error",
                    solver=solver,
                ) from None
            counts = {st: prob.statuses.count(st) for st in dict.fromkeys(prob.statuses)}
            largest = _largest_certified_delay(prob, delay_s, gamma_hi) * sc.t0 if (search_delay and method != "brl") else None
            msg = f"method {method!r}: no certificate at delay {delay * 1e3:.4g} ms"
            if largest is not None:
                msg += f"; largest certified delay {largest * 1e3:.3g} ms"
            msg += f" (searched gamma <= {gamma_hi:g}, solver {solver}, statuses {counts})"
            raise InfeasibleDesignError(msg, largest_delay=largest, method=method) from None
        # check 1 of the verification: rebuild every LMI block in numpy from the returned variables
        spec["eps_d"], spec["opts"] = eps_d, dict(opts)
        K = sc.unscale_gain(res["K"])
        gamma, V, status = res["gamma"], res["variables"], res["status"]
        certificate = True
        if method == "brl" and delay > 0:
            notes = "brl certifies the delay-free loop only; verified at the requested delay"
    else:  # direct
        if direct_start is None:
            K0 = None
            for mth in ("wirtinger", "seed"):
                try:
                    r0 = lmi_design(plants, max(delay, 1e-4) / sc.t0, method=mth, umax=umax_s, eps=eps, solver=solver, gamma_hi=gamma_hi, rtol=1e-2)
                    K0 = sc.unscale_gain(r0["K"])
                    break
                except (InfeasibleDesignError, SolverError):
                    continue
            if K0 is None:
                K0 = _an.SEED_K.copy()
        else:
            K0 = np.asarray(direct_start, float).ravel()
        # search on the same mass grid as the verification (the swept norm is not convex in the
        # masses, so the vertices alone are not enough: docs/synthesis.md, sec. 8)
        grid_models = _an.vertex_models(car, actuator, uncertainty, grid=max(grid, 2), zmax=zmax, fmax=fmax)
        K, hmax, r = _direct_search(grid_models, K0, delay, sc, direct_margin, direct_maxiter, 600)
        if not math.isfinite(hmax) or hmax >= 1e3:
            raise InfeasibleDesignError(f"direct search found no K with rightmost root <= -{direct_margin} at delay {delay * 1e3:.4g} ms", method=method)
        # gamma := the dense swept norm (3000 points + refinement) over the grid, i.e. what verify measures
        gamma = max(_an.hinf_norm_dde(m.A, m.B @ K.reshape(1, -1), m.B1, m.C1, delay)[0] for m in grid_models) * (1 + 1e-6)
        if not math.isfinite(gamma):
            raise InfeasibleDesignError(f"direct search ended on a gain unstable at delay {delay * 1e3:.4g} ms", method=method)
        V, status, certificate = {}, ("converged" if r.success else f"stopped: {r.message}"), False
        notes = "direct search: not a Lyapunov certificate; peak bounds (z2, umax) are not enforced"
        solver = "scipy Nelder-Mead"
    elapsed = time.perf_counter() - t0
    design = MasterDesign(
        K=np.asarray(K, float).ravel(),
        gamma=float(gamma),
        variables=V,
        vertices=verts,
        method=method,
        solver=solver,
        status=status,
        solve_time=elapsed,
        verification=None,
        certificate=certificate,
        delay=delay,
        spec=spec,
        scaling=sc,
        lmi_margin=None,
        notes=notes,
    )
    if verify:
        # check 1 (LMI blocks rebuilt in numpy from the returned variables) + checks 2-4
        rep = verify_design(design, grid=grid, raise_on_fail=True)
        design = _replace(design, verification=rep, lmi_margin=rep.lmi_margin)
    return design


def verify_design(design: MasterDesign, *, grid: int = 3, raise_on_fail: bool = True) -> _an.VerificationReport:
    """Re-run the four checks of a design from its returned matrices only.

    1. LMI margins: every block rebuilt in numpy from ``design.variables``
       (worst eigenvalue must be < 0), and K must equal the gain those variables
       define (K_bar P_bar^-1 or K_bar X^-1, mapped back through the scaling);
    2-4. stability on the vertices and a grid, swept H-infinity <= gamma, delay
       margin >= delay (``suspension.analysis.verify``).
    """
    lmi_m = None
    extra = []
    if design.certificate and design.variables:
        sc = design.scaling
        spec = design.spec
        models = [_an.linear_model(spec["car"], spec["actuator"], ms, mu, zmax=spec["zmax"], fmax=spec["fmax"]) for ms, mu in design.vertices]
        plants = [sc.plant(m) for m in models]
        umax_s = None if spec["umax"] is None else spec["umax"] / sc.su
        tau_s = 0.0 if design.method == "brl" else design.delay / sc.t0
        eps_d = spec.get("eps_d")
        lmi_m, where = lmi_margin(design.method, design.variables, plants, tau_s, design.gamma**2, umax_s, spec["eps"], eps_d=eps_d, **spec.get("opts", {}))
        K_impl = sc.unscale_gain(_gain_from_vars(design.method, design.variables))
        if not np.allclose(K_impl, design.K, rtol=1e-6, atol=1e-9 * max(1.0, float(np.abs(K_impl).max()))):
            extra.append(f"K {design.K} differs from the gain of the LMI variables {K_impl}")
    spec = design.spec
    rep = _an.verify(design.K, spec["car"], spec["actuator"], spec["uncertainty"], design.delay, design.gamma, grid=grid, lmi_margin=lmi_m, raise_on_fail=False)
    if extra:
        rep = _replace(rep, failures=rep.failures + tuple(extra), checks={**rep.checks, "gain": False})
    if raise_on_fail and not rep.passed:
        raise DesignVerificationError("design failed verification:\n" + rep.summary(), rep)
    return rep


def _search_eps_d(prob: _LMIProblem, tau_s: float, lo: float = 0.5, hi: float = 10.0, iters: int = 8) -> Optional[float]:
    """Golden-section search of the Wirtinger slack eps_d in [lo, hi] * tau on log scale, by the min-delta value.

    Returns eps_d in scaled time (None: the default rule, if no trial was feasible).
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
    best = min(cache, key=cache.get)
    return math.exp(best) * tau_s if math.isfinite(cache[best]) else None


def _default_eps_d(delay: float) -> float:
    """Descriptor slack of "wirtinger": 3 tau (a scan at the seed's spec, docs/synthesis.md: gamma is flat for 2..4 tau)."""
    return 3.0 * delay if delay > 0 else 1e-3
