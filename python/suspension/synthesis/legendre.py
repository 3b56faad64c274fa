"""The Bessel-Legendre hierarchy of Lyapunov-Krasovskii conditions for a fixed gain (docs/synthesis.md sec. 13).

For the loop x' = A x + A_d x(t - h) + B1 w, z = C1 x + D1 K x(t - h), A_d = B K (seed eq. 9
with the delayed master), order N >= 1 (Seuret and Gouaisbaut, Systems & Control Letters 81, 2015) takes

    V_N = xi' P xi + int_{t-h}^t x' S x ds + h int_{-h}^0 int_{t+s}^t x'' R x' du ds,
    xi  = [x; h Omega_0; ...; h Omega_{N-1}],  Omega_k = (1/h) int_{t-h}^t L_k(s) x(s) ds

(L_k the Legendre polynomials on [t - h, t]) and bounds the last integral by the Bessel-Legendre
inequality of order N, with chi_k = d(h Omega_k)/dt = x - (-1)^k x(t-h) - sum_{j<k} (2j+1)
(1 - (-1)^(k+j)) Omega_j. N = 1 is the Wirtinger functional. The model enters only through the
Finsler term 2 zeta' M (A x - x' + A_d x(t-h) + B1 w), one slack M for the whole box, so every
block is affine in (A_k, P_k, S_k, R_k) and the vertex conditions hold on the whole box (a box
in 1/ms, 1/mu, where the model is affine). An order-N solution extends to order N + 1, so the
certified gamma can only fall as N grows. :func:`legendre_blocks` writes every block once, over
numpy (the rebuild that decides) or :class:`~.affine.Aff` (Clarabel's data, built once per
order); :func:`solve_legendre` accepts a level only if the numpy rebuild is negative definite.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .affine import AffOps, VarLayout, svec_index, svec_rows
from .blocks import NumpyOps
from .level_search import Probe, lowest_level
from .scaling import Plant

__all__ = [
    "MAX_ORDER",
    "LegendreSelectors",
    "legendre_blocks",
    "legendre_feasible",
    "check_level",
    "check_order",
    "positivity",
    "LegendreProblem",
    "LegendreSolution",
    "solve_legendre",
]

#: The upper ends tried first, times the lower bound (a tight certificate is within 1 %).
BRACKET = (1.01, 1.05, 1.25, 2.0, 5.0)

#: Clarabel's settings for a feasibility solve. The numpy rebuild decides, so 1e-8 gaps and the
#: iterative refinement of each step buy nothing (a third of the time); one thread, because two
#: probes run at once (:mod:`.level_search`); no chordal decomposition (four blocks, all dense).
SOLVER_OPTIONS = {"tol_gap_abs": 1e-6, "tol_gap_rel": 1e-6, "tol_feas": 1e-7, "max_iter": 100, "max_threads": 1,
                  "chordal_decomposition_enable": False, "iterative_refinement_enable": False}  # fmt: skip

#: The highest order accepted (the LMI grows as (N + 3) n; N = 6 is a 45 x 45 block per vertex).
MAX_ORDER = 8


@dataclass(frozen=True)
class LegendreSelectors:
    """Constant matrices of order N: zeta = [x, x', x(t-h), Omega_0, ..., Omega_{N-1}, w] -> its parts.

    Attributes
    ----------
    N, n, nw : int
        Order, states and disturbances [-].
    dim : int
        Length of zeta, (N + 3) n + nw.
    ex, edx, eh, ew : numpy.ndarray
        Rows picking x, x', x(t - h) and w out of zeta.
    eO : tuple of numpy.ndarray
        Rows picking Omega_0 ... Omega_{N-1}.
    E : tuple of numpy.ndarray
        chi_0 ... chi_N as rows on zeta (the Bessel-Legendre terms).
    """

    N: int
    n: int
    nw: int
    dim: int
    ex: np.ndarray
    edx: np.ndarray
    eh: np.ndarray
    ew: np.ndarray
    eO: tuple[np.ndarray, ...]
    E: tuple[np.ndarray, ...]

    @staticmethod
    def make(N: int, n: int, nw: int) -> LegendreSelectors:
        """The selectors of order N for n states and nw disturbances.

        Parameters
        ----------
        N : int
            Order, 1 <= N <= :data:`MAX_ORDER`.
        n, nw : int
            Numbers of states and disturbances [-].

        Returns
        -------
        LegendreSelectors
        """
        nb = N + 3
        dim = nb * n + nw

        def block(i: int) -> np.ndarray:
            e = np.zeros((n, dim))
            e[:, i * n : (i + 1) * n] = np.eye(n)
            return e

        ex, edx, eh = block(0), block(1), block(2)
        eO = tuple(block(3 + j) for j in range(N))
        ew = np.zeros((nw, dim))
        ew[:, nb * n :] = np.eye(nw)
        E = []
        for k in range(N + 1):
            e = ex - (-1) ** k * eh
            for j in range(k):
                e = e - (2 * j + 1) * (1 - (-1) ** (k + j)) * eO[j]
            E.append(e)
        return LegendreSelectors(N, n, nw, dim, ex, edx, eh, ew, eO, tuple(E))

    def xi(self, h: float) -> np.ndarray:
        """Rows of xi = [x; h Omega_0; ...; h Omega_{N-1}] on zeta.

        Parameters
        ----------
        h : float
            The delay in scaled time [-].

        Returns
        -------
        numpy.ndarray
            ((N + 1) n, dim).
        """
        return np.vstack([self.ex, *(h * o for o in self.eO)])

    def xi_dot(self) -> np.ndarray:
        """Rows of d xi / dt = [x'; chi_0; ...; chi_{N-1}] on zeta.

        Returns
        -------
        numpy.ndarray
            ((N + 1) n, dim).
        """
        return np.vstack([self.edx, *self.E[: self.N]])


def _sym(M: Any) -> Any:
    return 0.5 * (M + M.T)


def check_order(order: Any) -> int:
    """The order N as an int, or a ValueError that names it.

    Parameters
    ----------
    order : int
        1 <= N <= :data:`MAX_ORDER`.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        For anything else (a bool, a float, a string, out of range).
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= MAX_ORDER:
        raise ValueError(f"order must be an integer from 1 to {MAX_ORDER}, got {order!r}")
    return int(order)


def positivity(P: Any, S: Any, h: float, N: int, n: int, lib: Any) -> Any:
    """P + (1/h) diag(0, S, 3 S, ..., (2N - 1) S): V_N >= xi' (this) xi by Bessel on the S integral.

    Parameters
    ----------
    P, S : matrix
        ((N + 1) n)^2 and (n, n) (numpy or ``Aff``).
    h : float
        The scaled delay [-].
    N, n : int
        Order and states [-].
    lib : NumpyOps or AffOps
        The array operations.

    Returns
    -------
    matrix
        ((N + 1) n)^2, not symmetrised.
    """
    rows = [[lib.zeros(n, n) for _ in range(N + 1)] for _ in range(N + 1)]
    for i in range(1, N + 1):
        rows[i][i] = ((2 * i - 1) / h) * S
    return P + lib.bmat(rows)


def legendre_blocks(
    V: dict, plants: Sequence[Plant], Ks: Any, h: float, delta: Any, sel: LegendreSelectors, lib: Any
) -> list[tuple[str, Any]]:
    """The blocks of order ``sel.N`` at every vertex; each must be negative definite.

    Parameters
    ----------
    V : dict
        "M" ((dim, n) Finsler slack, one for the box) and, per vertex k, "P_k" (((N+1) n)^2),
        "S_k", "R_k" ((n, n)): numpy arrays (the rebuild) or ``Aff`` variables (the solve).
    plants : sequence of Plant
        The vertices, scaled (:class:`~.scaling.Scaling`).
    Ks : numpy.ndarray or Aff
        (1, n) the gain in the scaled coordinates [-] (an ``Aff`` variable in the K step).
    h : float
        The delay in scaled time [-].
    delta : float or Aff
        gamma^2, the level of ||z|| <= gamma ||w||.
    sel : LegendreSelectors
        The constant matrices of the order.
    lib : NumpyOps or AffOps
        The array operations.

    Returns
    -------
    list of (str, matrix)
        "H-inf vertex k" (the derivative condition with the z Schur column), "V > 0 vertex k"
        (P + (1/h) diag(0, S, 3 S, ..., (2N - 1) S) > 0), "S_k > 0", "R_k > 0", as negative blocks.
    """
    n, N = sel.n, sel.N
    Xi, Xid = sel.xi(h), sel.xi_dot()
    out = []
    for k, p in enumerate(plants):
        P, S, R = V[f"P_{k}"], V[f"S_{k}"], V[f"R_{k}"]
        F = p.A @ sel.ex - sel.edx + (p.B @ Ks) @ sel.eh + p.B1 @ sel.ew  # the model, = 0 on trajectories
        MF = V["M"] @ F
        PXd = Xi.T @ P @ Xid
        phi = PXd + PXd.T + MF + MF.T + sel.ex.T @ S @ sel.ex - sel.eh.T @ S @ sel.eh
        phi = phi + h**2 * (sel.edx.T @ R @ sel.edx) - delta * (sel.ew.T @ sel.ew)
        for j, e in enumerate(sel.E):
            phi = phi - (2 * j + 1) * (e.T @ R @ e)
        cz = p.C1 @ sel.ex + (p.D1 @ Ks) @ sel.eh
        nz = cz.shape[0]
        out.append((f"H-inf vertex {k}", _sym(lib.bmat([[phi, cz.T], [cz, -np.eye(nz)]]))))
        out.append((f"V > 0 vertex {k}", -_sym(positivity(P, S, h, N, n, lib))))
        out.append((f"S_{k} > 0", -_sym(S)))
        out.append((f"R_{k} > 0", -_sym(R)))
    return out


def legendre_feasible(blocks: list[tuple[str, Any]]) -> tuple[bool, float, str]:
    """Decide numpy-rebuilt blocks: are they all negative definite?

    Parameters
    ----------
    blocks : list of (str, numpy.ndarray)
        The output of :func:`legendre_blocks` over numpy.

    Returns
    -------
    ok : bool
        Every block's largest eigenvalue is below zero by more than 1e-12 of its norm.
    margin : float
        The worst (largest) eigenvalue relative to its block's norm [-].
    worst : str
        The name of that block.
    """
    margin, worst = -math.inf, ""
    for name, B in blocks:
        B = 0.5 * (B + B.T)
        top = float(np.linalg.eigvalsh(B)[-1]) / max(float(np.abs(B).max()), 1e-300)
        if top > margin:
            margin, worst = top, name
    return margin < -1e-12, margin, worst


@dataclass(frozen=True, eq=False)
class LegendreSolution:
    """A certified level of order N, with the variables that prove it.

    Attributes
    ----------
    gamma : float or None
        The smallest level accepted by the rebuild (within ``rtol``) [1/s]; None: none.
    order : int
        N.
    variables : dict
        The numpy values of M, P_k, S_k, R_k (scaled coordinates).
    margin : float
        The rebuild's worst relative eigenvalue at ``gamma`` [-] (< 0).
    solves : int
        SDP solves [-].
    statuses : tuple of str
        The solver's status of each.
    seconds : float
        Wall time [s].
    """

    gamma: float | None
    order: int
    variables: dict
    margin: float
    solves: int
    statuses: tuple[str, ...]
    seconds: float


class LegendreProblem:
    """The feasibility problem of one order, built for Clarabel once: max t s.t. every block <= -t I, t <= 1.

    Either the gain is fixed and the slack M is a variable (the certificate of a given K), or M
    is fixed and the gain is one (the K step of :mod:`.legendre_design`): with M fixed the
    blocks are affine in K too, since K enters only through M B K and D1 K. gamma^2 is a
    variable fixed by one equality row, so a new level changes one entry of b.

    Parameters
    ----------
    plants : sequence of Plant
        The vertices (scaled).
    h : float
        The scaled delay [-].
    sel : LegendreSelectors
        The order's constant matrices.
    Ks : numpy.ndarray, optional
        (1, n) the fixed scaled gain [-]; None: a variable, bounded by ``k_bound`` entrywise.
    M : numpy.ndarray, optional
        (dim, n) the fixed slack; None (the default when ``Ks`` is given): a variable.
    k_bound : float
        Bound on each scaled gain entry when the gain is a variable [-].
    """

    def __init__(
        self,
        plants: Sequence[Plant],
        h: float,
        sel: LegendreSelectors,
        Ks: np.ndarray | None = None,
        M: np.ndarray | None = None,
        k_bound: float = 1e3,
    ) -> None:
        import clarabel
        import scipy.sparse as sps

        if (Ks is None) == (M is None):
            raise ValueError("give the gain Ks or the slack M, not both and not neither")
        self.clarabel, self.plants, self.h, self.sel, self.fixed = clarabel, plants, h, sel, {"K": Ks, "M": M}
        n, m1 = sel.n, (sel.N + 1) * sel.n
        free = "M" if M is None else "K"
        specs: list[tuple[str, tuple[int, int], bool]] = [(free, (sel.dim, n) if free == "M" else (1, n), False)]
        for k in range(len(plants)):
            specs += [(f"P_{k}", (m1, m1), True), (f"S_{k}", (n, n), True), (f"R_{k}", (n, n), True)]
        self.layout = L = VarLayout.of([*specs, ("t", (1, 1), False)])
        V: dict[str, Any] = {name: L.aff(name) for name, _shape, _sym in specs}
        gain = V.pop("K") if free == "K" else Ks
        if free == "K":
            V["M"] = M
        it, idel = L.spec["t"][0], L.spec["delta"][0]
        unit = np.eye(L.m)
        rows, rhs = [unit[idel : idel + 1], unit[it : it + 1]], [np.zeros(1), np.ones(1)]
        cones = [clarabel.ZeroConeT(1), clarabel.NonnegativeConeT(1)]
        if free == "K":
            ik = L.spec["K"][0]
            rows.append(np.vstack([unit[ik : ik + n], -unit[ik : ik + n]]))
            rhs.append(np.full(2 * n, float(k_bound)))
            cones.append(clarabel.NonnegativeConeT(2 * n))
        for _name, B in legendre_blocks(V, plants, gain, h, L.aff("delta"), sel, AffOps(L.N)):
            A, b = svec_rows(B)
            ii, jj, _w = svec_index(B.shape[0])
            A[:, it] += (ii == jj).astype(float)  # svec(-B - t I): the margin on the diagonal
            rows.append(A)
            rhs.append(b)
            cones.append(clarabel.PSDTriangleConeT(B.shape[0]))
        self.A, self.b, self.cones = sps.csc_matrix(np.vstack(rows)), np.concatenate(rhs), cones
        self.q = -unit[it]
        self.P = sps.csc_matrix((L.m, L.m))

    def probe(self, gamma: float) -> Probe:
        """One solve at ``gamma``, its numpy rebuild, and the margin's slope for :func:`~.level_search.lowest_level`.

        Parameters
        ----------
        gamma : float
            The level [1/s].

        Returns
        -------
        Probe
            ``ok`` if the rebuilt blocks are negative definite; ``payload`` (values, margin): the
            variables (numpy; "K" the scaled gain when it is a variable) and the rebuild's worst
            relative eigenvalue; ``t`` the solver's margin and ``slope`` its dual on gamma^2.
        """
        b = self.b.copy()
        b[0] = gamma**2
        st = self.clarabel.DefaultSettings()
        st.verbose = False
        for k, v in SOLVER_OPTIONS.items():
            setattr(st, k, v)
        try:
            sol = self.clarabel.DefaultSolver(self.P, self.q, self.A, b, self.cones, st).solve()
        except Exception:  # a solver failure counts as not certified (conservative)
            return Probe(gamma, False, status="solver_error")
        x, status = np.asarray(sol.x, float), str(sol.status)
        t, slope = float(x[self.layout.spec["t"][0]]), float(np.asarray(sol.z, float)[0])
        if status not in ("Solved", "AlmostSolved"):
            return Probe(gamma, False, status=status)
        vals = {k: v for k, v in self.layout.values(x).items() if k not in ("t", "delta")}
        if not t > 0:
            return Probe(gamma, False, t, slope, status=status)
        gain = vals["K"] if self.fixed["K"] is None else self.fixed["K"]
        rebuilt = {**vals, "M": vals["M"] if self.fixed["M"] is None else self.fixed["M"]}
        ok, margin, _ = legendre_feasible(
            legendre_blocks(rebuilt, self.plants, gain, self.h, gamma**2, self.sel, NumpyOps)
        )
        return Probe(gamma, ok, t, slope, (vals, margin) if ok else None, status)


def check_level(plants: Sequence[Plant], Ks: np.ndarray, h: float, order: int, gamma: float) -> tuple[bool, float]:
    """Is the level ``gamma`` certified at ``order``? One solve and its numpy rebuild.

    Parameters
    ----------
    plants : sequence of Plant
        The vertices (scaled, or any consistent units).
    Ks : numpy.ndarray
        (1, n) the gain in the same coordinates [-].
    h : float
        The delay in the same time unit [-].
    order : int
        N, 1 <= N <= :data:`MAX_ORDER`.
    gamma : float
        The level [1/s]; with B1 = 0 and C1 = 0 any gamma > 0 asks for stability alone.

    Returns
    -------
    ok : bool
        True if the rebuilt blocks are negative definite.
    margin : float
        Their worst relative eigenvalue [-] (nan if the solver found no point).
    """
    n, nw = plants[0].A.shape[0], plants[0].B1.shape[1]
    p = LegendreProblem(plants, h, LegendreSelectors.make(order, n, nw), Ks=Ks).probe(float(gamma))
    return (True, p.payload[1]) if p.ok else (False, math.nan)


def solve_legendre(
    plants: Sequence[Plant],
    Ks: np.ndarray,
    h: float,
    order: int,
    lo: float,
    hi: float,
    rtol: float = 1e-3,
    starts: Sequence[float] | None = None,
) -> LegendreSolution:
    """The smallest gamma in [lo, hi] certified at ``order`` (lo known uncertifiable; :mod:`.level_search`).

    Parameters
    ----------
    plants : sequence of Plant
        The scaled vertices.
    Ks : numpy.ndarray
        (1, n) the scaled gain [-].
    h : float
        The scaled delay [-].
    order : int
        N, 1 <= N <= :data:`MAX_ORDER`.
    lo, hi : float
        The bracket [1/s]: ``lo`` a level no certificate can reach (below the true norm), ``hi``
        the largest tried. While none is accepted, 1.01, 1.05, 1.25, 2 and 5 times ``lo`` and
        ``hi`` follow the ``starts`` (with the tangents' lower bound), so a tight certificate
        costs one or two solves.
    rtol : float
        Relative distance of the level from the lower bound of the tangents at which to stop [-].
    starts : sequence of float, optional
        The first levels, probed together [1/s]; default just above ``lo`` and 1.01 times it.

    Returns
    -------
    LegendreSolution
        ``gamma`` None if ``hi`` itself is not certified.
    """
    t0 = time.perf_counter()
    n, nw = plants[0].A.shape[0], plants[0].B1.shape[1]
    prob = LegendreProblem(plants, h, LegendreSelectors.make(order, n, nw), Ks=Ks)
    starts = (lo * (1 + 0.8 * rtol), BRACKET[0] * lo) if starts is None else starts
    best, probes = lowest_level(prob.probe, lo, hi, rtol, starts, [f * lo for f in BRACKET])
    sec, statuses = time.perf_counter() - t0, tuple(p.status for p in probes)
    if best is None:
        return LegendreSolution(None, order, {}, math.nan, len(probes), statuses, sec)
    return LegendreSolution(best.gamma, order, best.payload[0], best.payload[1], len(probes), statuses, sec)
