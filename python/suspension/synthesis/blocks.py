"""The LMI blocks of each method, written once over numpy and cvxpy (docs/synthesis.md).

Each builder returns a list of (name, matrix): every matrix must be negative
definite. ``lib`` is :class:`NumpyOps` (the rebuild of the verification) or
:class:`CvxpyOps` (the solve), so the solved and the checked LMIs are the same code.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from .scaling import Plant

__all__ = [
    "NumpyOps",
    "CvxpyOps",
    "peak_blocks",
    "seed_blocks",
    "brl_blocks",
    "wirtinger_blocks",
    "BUILDERS",
    "make_variables",
    "gain_from_variables",
    "delay_scalars",
    "default_eps_d",
    "lmi_margin",
]


class NumpyOps:
    """The array operations (``lib.bmat``, ``lib.zeros``) of the block builders over numpy: the verification's."""

    bmat = staticmethod(np.block)

    @staticmethod
    def zeros(r, c):
        """An (r, c) numpy zero matrix."""
        return np.zeros((r, c))

    @staticmethod
    def eye(r):
        """The (r, r) numpy identity."""
        return np.eye(r)


class CvxpyOps(NumpyOps):
    """The same block builders over cvxpy expressions (constants stay numpy).

    Parameters
    ----------
    cp : module
        The imported ``cvxpy`` module (imported by the caller, so this module does not need it).
    """

    def __init__(self, cp):
        self.cp = cp

    def bmat(self, rows):
        """``cvxpy.bmat(rows)``: a block matrix of cvxpy expressions and numpy constants.

        Parameters
        ----------
        rows : list of list
            The blocks, row by row, with matching shapes.

        Returns
        -------
        cvxpy.Expression
        """
        return self.cp.bmat(rows)


def peak_blocks(P_like, K_bar, plants: Sequence[Plant], umax: float | None, eps: float, lib, tag: str, X_like=None):
    """Seed (28) corrected with C2j P_bar and (29) with K_bar (docs/synthesis.md, sec. 3).

    [-1, sqrt(eps) C2j P_bar; *, -P_bar] < 0  <=>  eps C2j' C2j < P
    [-1, sqrt(eps) K_bar;     *, -umax^2 P_bar] < 0  <=>  eps K' K < umax^2 P

    They give |z2_j| <= 1 and |K x| <= umax (seed (14)-(15)) from rest while gamma^2 ||w||^2 <= eps.

    Parameters
    ----------
    P_like, K_bar : matrix
        (n, n) P_bar (seed, brl) or W_bar (Wirtinger), the Lyapunov matrix of the bounds; (m, n) K P_bar (or K X).
    plants : sequence of Plant
        The scaled vertex plants; their C2 rows are bounded (a row shared by every vertex once).
    umax, eps : float
        Bound on the scaled input |v_s| [-] (None: no input bound), and the energy level epsilon [-].
    lib, tag
        The array operations (:class:`NumpyOps` or :class:`CvxpyOps`) and a suffix of the block names.
    X_like : matrix, optional
        The congruence factor of the C2 rows (Wirtinger's X; default ``P_like``).

    Returns
    -------
    list of (str, matrix)
        Named blocks, each of which must be negative definite (symmetrised before use).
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
            out.append(
                (
                    f"peak z2[{j}] vertex {k}{tag}",
                    lib.bmat([[-np.eye(1), se * (row @ X_like)], [se * (row @ X_like).T, -P_like]]),
                )
            )
    if umax is not None:
        out.append((f"input bound{tag}", lib.bmat([[-np.eye(1), se * K_bar], [se * K_bar.T, -(umax**2) * P_like]])))
    return out


def seed_blocks(V, plants, sc, delta, umax, eps, lib, rho=1.0, qbar="PQP"):
    """Corrected Theorem 2 (seed eq. 27-29), derived from Theorem 1 (eq. 13-15) in docs/synthesis.md.

    Congruence of (13) with diag(X, X, 1, I, X, I), X = P^-1 = P_bar, gives
    the Gamma column block -Q^-1 and the M column block -X Q X.  With
    Q_bar = X Q X (the seed's choice, its -Q_bar sits on the M block) the
    Gamma block -Q^-1 = -P_bar Q_bar^-1 P_bar <= rho^2 Q_bar - 2 rho P_bar.
    ``qbar="Qinv"`` is the other consistent choice, Q_bar = Q^-1: then the Gamma
    block is -Q_bar and the M block -P_bar Q_bar^-1 P_bar <= rho^2 Q_bar - 2 rho P_bar.

    Parameters
    ----------
    V : dict
        The decision variables of :func:`make_variables` (cvxpy Variables when solving,
        numpy arrays of their values when checking).
    plants : sequence of Plant
        The scaled vertex plants (:meth:`Scaling.plant`).
    sc : dict
        The delay scalars of :func:`delay_scalars`, in scaled time (cvxpy Parameters when solving).
    delta : float or cvxpy.Variable
        gamma^2, the squared H-infinity level from dxr/dt to z1 [1/s^2] (the scaling leaves it unchanged).
    umax, eps : float
        Bound on the scaled input |v_s| = |v| / su [-] (None: no input bound), and the
        energy level epsilon of the peak bounds [-].
    lib : NumpyOps or CvxpyOps
        The array operations.
    rho : float
        Scalar of the relaxation -P_bar Q_bar^-1 P_bar <= rho^2 Q_bar - 2 rho P_bar [-] (the seed: 1).
    qbar : {"PQP", "Qinv"}
        Which Q_bar (see above).

    Returns
    -------
    list of (str, matrix)
        Named blocks, each of which must be negative definite (symmetrised before use).

    Raises
    ------
    ValueError
        If ``qbar`` is neither "PQP" nor "Qinv".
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
    out += peak_blocks(P, Kb, plants, umax, eps, lib, "")
    return out


def brl_blocks(V, plants, sc, delta, umax, eps, lib):
    """Delay-free state-feedback bounded real lemma (X = P^-1, K_bar = K X), common X over vertices.

    The tau -> 0 limit of the seed's (27) (docs/synthesis.md, sec. 4); the verification measures its delay margin.

    Parameters
    ----------
    V, plants, sc, delta, umax, eps, lib
        As in :func:`seed_blocks`.

    Returns
    -------
    list of (str, matrix)
        Named blocks, each of which must be negative definite (symmetrised before use).
    """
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
    out += peak_blocks(P, Kb, plants, umax, eps, lib, "")
    return out


def _wirtinger_linear_terms(P: Any, X: Any, Kb: Any, p: Plant, h: Any, eps_d: Any, n: int) -> dict:
    """The blocks (i, j) of sym(Pi1' P Pi2) and of the descriptor term, before symmetrisation.

    Pi1 = [e1; h e4], Pi2 = [e2; e1 - e3] (V1 = eta' P eta, eta' = [x, x - x_h]), so over
    (e1, e2, e3, e4): Pi1' P Pi2 = e1' (P11 e2 + P12 (e1 - e3)) + h e4' (P12' e2 + P22 (e1 - e3));
    the descriptor adds (e1 + eps_d e2)' (-X e2 + A X e1 + B Kb e3 + B1 e5).
    """
    P11, P12, P22 = P[:n, :n], P[:n, n:], P[n:, n:]
    T: dict = {}

    def add(i: int, j: int, Mx: Any) -> None:
        T[(i, j)] = T.get((i, j), 0) + Mx

    add(0, 1, P11)
    add(0, 0, P12)
    add(0, 2, -P12)
    add(3, 1, h * P12.T)
    add(3, 0, h * P22)
    add(3, 2, -h * P22)
    rhs = {1: -X, 0: p.A @ X, 2: p.B @ Kb, 4: p.B1}
    for j, Mx in rhs.items():
        add(0, j, Mx)
        add(1, j, eps_d * Mx)
    return T


def _wirtinger_quadratic_terms(S: Any, R: Any, h2: Any, delta: Any, nw: int) -> dict:
    """The symmetric blocks: int x' S x, h^2 x'' R x'' and the Wirtinger bound
    -(e1 - e3)' R (e1 - e3) - 3 (e1 + e3 - 2 e4)' R (e1 + e3 - 2 e4), and -delta w' w."""
    Q: dict = {}

    def addq(i: int, j: int, Mx: Any) -> None:
        Q[(i, j)] = Q.get((i, j), 0) + Mx

    addq(0, 0, S)
    addq(2, 2, -S)
    addq(1, 1, h2 * R)
    for i, si in ((0, 1.0), (2, -1.0)):
        for j, sj in ((0, 1.0), (2, -1.0)):
            addq(i, j, -si * sj * R)
    coef = ((0, 1.0), (2, 1.0), (3, -2.0))
    for i, si in coef:
        for j, sj in coef:
            addq(i, j, -3.0 * si * sj * R)
    addq(4, 4, -delta * np.eye(nw))
    return Q


def _wirtinger_vertex(V: dict, p: Plant, k: int, sc: dict, delta: Any, lib: Any) -> Any:
    """The Wirtinger LMI of vertex k (zeta = [x, x', x(t-h), (1/h) int x, w], then the z1 Schur column)."""
    X, Kb = V["X"], V["K"]
    n = X.shape[0]
    nz, nw = p.C1.shape[0], p.B1.shape[1]
    T = _wirtinger_linear_terms(V[f"P_{k}"], X, Kb, p, sc["h"], sc["eps_d"], n)
    Q = _wirtinger_quadratic_terms(V[f"S_{k}"], V[f"R_{k}"], sc["h2"], delta, nw)
    dims = [n, n, n, n, nw]
    rows = []
    for i in range(5):
        row = []
        for j in range(5):
            a, b = T.get((i, j), None), T.get((j, i), None)
            v: Any = 0
            if a is not None:
                v = v + a
            if b is not None:
                v = v + b.T
            v = v + Q[(i, j)] if (i, j) in Q else v
            if isinstance(v, int) and v == 0:
                v = np.zeros((dims[i], dims[j]))
            row.append(v)
        rows.append(row)
    # z1 = C1 x + D1 K x_h -> Schur column [ (C1 X)'; 0; (D1 Kb)'; 0; 0 ]
    zc = [(p.C1 @ X).T, np.zeros((n, nz)), (p.D1 @ Kb).T, np.zeros((n, nz)), np.zeros((nw, nz))]
    for i in range(5):
        rows[i].append(zc[i])
    rows.append([zc[i].T for i in range(5)] + [-np.eye(nz)])
    return lib.bmat(rows)


def wirtinger_blocks(V, plants, sc, delta, umax, eps, lib):
    """Wirtinger-based LKF with a descriptor slack (docs/synthesis.md, sec. 5).

    zeta = [x, x', x(t-h), (1/h) int x, w] in coordinates x = X zeta_x (X common,
    non-symmetric), V_k = eta' P_k eta + int x' S_k x + h int int x'' R_k x',
    eta = [x; int x].  The descriptor term 2 (x + eps_d x')' X^-T (-x' + A x + B K x_h + B1 w) = 0
    makes everything affine in X and K_bar = K X, so P_k, S_k, R_k can depend on the vertex.
    ``sc`` holds h = tau, h2 = tau^2 and the descriptor slack eps_d (cvxpy Parameters when solving).

    Parameters
    ----------
    V, plants, sc, delta, umax, eps, lib
        As in :func:`seed_blocks`.

    Returns
    -------
    list of (str, matrix)
        Named blocks, each of which must be negative definite (symmetrised before use).
    """
    X, Kb, W = V["X"], V["K"], V["W"]
    n = X.shape[0]
    out = []
    for k, p in enumerate(plants):
        P, S, R = V[f"P_{k}"], V[f"S_{k}"], V[f"R_{k}"]
        P11, P12, P22 = P[:n, :n], P[:n, n:], P[n:, n:]
        out.append((f"Wirtinger vertex {k}", _wirtinger_vertex(V, p, k, sc, delta, lib)))
        out.append((f"P_{k} > 0", -P))
        out.append((f"S_{k} > 0", -S))
        out.append((f"R_{k} > 0", -R))
        # V >= x' W x at this vertex: P_k - diag(W_bar, 0) >= 0 (then (28)-(29) on W_bar)
        out.append((f"P_{k} >= diag(W, 0)", lib.bmat([[W - P11, -P12], [-P12.T, -P22]])))
    out.append(("W > 0", -W))
    out += peak_blocks(W, Kb, plants, umax, eps, lib, "", X_like=X)
    return out


def make_variables(cp, method: str, n: int, m: int, nw: int, r: int) -> dict:
    """The cvxpy decision variables of a method, named as the block builders read them.

    Parameters
    ----------
    cp : module
        The imported ``cvxpy`` module.
    method : {"seed", "brl", "wirtinger"}
        The LMI method.
    n, m, nw, r : int
        Numbers of states, inputs, disturbances and vertices [-] (seed: one M1, M2, M3 per
        vertex; Wirtinger: one P, S, R per vertex).

    Returns
    -------
    dict of str to cvxpy.Variable
        "K" (K_bar, m x n) and, per method: "P", "Q", "M1_k", "M2_k", "M3_k" (seed);
        "P" (brl); "X", "W", "P_k" (2n x 2n), "S_k", "R_k" (wirtinger).

    Raises
    ------
    ValueError
        For another method.
    """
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


BUILDERS: dict[str, Callable[..., list[tuple[str, Any]]]] = {
    "seed": seed_blocks,
    "brl": brl_blocks,
    "wirtinger": wirtinger_blocks,
}


def gain_from_variables(method: str, V: dict) -> np.ndarray:
    """K = K_bar P_bar^-1 (seed eq. 30) or K_bar X^-1 (Wirtinger's descriptor slack).

    Parameters
    ----------
    method, V
        The LMI method ("wirtinger" uses X, the others P) and the variables' values (``LMIProblem.values``).

    Returns
    -------
    numpy.ndarray
        (m, n) gain in the scaled coordinates (:meth:`Scaling.unscale_gain` maps it back).
    """
    M = V["X"] if method == "wirtinger" else V["P"]
    return np.linalg.solve(M.T, V["K"].T).T


def delay_scalars(method: str, tau: float, eps_d: float | None = None) -> dict:
    """The delay-dependent scalars of the blocks (seed: sqrt(tau); Wirtinger: tau, tau^2, eps_d).

    They are the only delay-dependent numbers: a compiled problem is re-solved at another delay by setting them.

    Parameters
    ----------
    method : str
        The LMI method.
    tau : float
        Delay in scaled time [-] (delay / t0); negative values count as 0 for sqrt(tau).
    eps_d : float, optional
        Wirtinger's descriptor slack in scaled time [-] (default :func:`default_eps_d`).

    Returns
    -------
    dict of str to float
        {"h", "h2", "eps_d"} (wirtinger) or {"st"} (the others).
    """
    if method == "wirtinger":
        return {"h": float(tau), "h2": float(tau) ** 2, "eps_d": float(default_eps_d(tau) if eps_d is None else eps_d)}
    return {"st": math.sqrt(max(float(tau), 0.0))}


def default_eps_d(delay: float) -> float:
    """Descriptor slack of "wirtinger": 3 tau.

    A scan at the seed's spec (docs/synthesis.md) found gamma flat for 2..4 tau.

    Parameters
    ----------
    delay : float
        The delay, in the time unit of the problem (scaled time in the synthesis).

    Returns
    -------
    float
        3 * delay in the same unit, or 1e-3 for a delay <= 0.
    """
    return 3.0 * delay if delay > 0 else 1e-3


def lmi_margin(
    method: str, V: dict, plants: Sequence[Plant], tau: float, delta: float, umax, eps, eps_d=None, **opts
) -> tuple[float, str]:
    """Worst (largest) eigenvalue over the LMI blocks rebuilt in numpy from V (all must be < 0), and its block.

    The solve's own builders on the returned values: a solver status alone proves nothing (docs/synthesis.md, sec. 6).

    Parameters
    ----------
    method, V
        The LMI method ("seed", "brl" or "wirtinger") and the numeric values of its variables.
    plants, delta, umax, eps
        As in :func:`seed_blocks` (delta = gamma^2 [1/s^2]).
    tau, eps_d : float
        Delay and Wirtinger's descriptor slack (None: the default) in scaled time [-].
    **opts
        To the builder (``rho``, ``qbar`` of "seed").

    Returns
    -------
    worst : float
        The largest eigenvalue of the symmetrised blocks [-] (scaled units); < 0 is feasible.
    where : str
        The name of the block it belongs to.
    """
    worst, where = -math.inf, ""
    for name, M in BUILDERS[method](V, plants, delay_scalars(method, tau, eps_d), delta, umax, eps, NumpyOps, **opts):
        M = np.asarray(M, float)
        M = 0.5 * (M + M.T)
        e = float(np.linalg.eigvalsh(M)[-1])
        if e > worst:
            worst, where = e, name
    return worst, where
