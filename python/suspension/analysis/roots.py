"""Characteristic roots of the delay equation dx/dt = A0 x + A1 x(t - tau).

Chebyshev spectral collocation of the infinitesimal generator (Breda, Maset
& Vermiglio, SIAM J. Sci. Comput. 27 (2005) 482-495) with a convergence
check on the number of nodes, refined by Newton's method on
det(lambda I - A0 - A1 exp(-lambda tau)) (docs/synthesis.md, "Verification").
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.linalg as sla

from ..params import HydraulicActuator, QuarterCar
from .model import linear_model

__all__ = [
    "characteristic_roots_dde",
    "rightmost_root_dde",
    "rightmost_root_and_modes",
    "rightmost_root",
    "refine_root",
    "mode_frequencies",
    "quick_abscissa",
    "balance",
]


def _cheb(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev extremal nodes on [-1, 1] and the differentiation matrix.

    As cheb.m of Trefethen, Spectral Methods in MATLAB (SIAM, 2000).
    """
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.hstack([2.0, np.ones(N - 1), 2.0]) * (-1.0) ** np.arange(N + 1)
    X = np.tile(x, (N + 1, 1)).T
    dX = X - X.T
    D = np.outer(c, 1.0 / c) / (dX + np.eye(N + 1))
    D = D - np.diag(D.sum(axis=1))
    return x, D


def balance(A0: np.ndarray, A1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal similarity D^-1 (.) D that balances A0 + A1; it leaves the DDE's roots unchanged.

    The suspension's A spans 1e-3..1e5 (condition ~3e6, docs/synthesis.md), so
    balancing keeps the collocation eigenproblem well conditioned.

    Parameters
    ----------
    A0, A1 : numpy.ndarray
        (n, n) matrices of the current and the delayed state (time in s).

    Returns
    -------
    A0b, A1b : numpy.ndarray
        D^-1 A0 D and D^-1 A1 D, with D the diagonal of ``scipy.linalg.matrix_balance``
        of |A0| + |A1| (no permutation).
    """
    _, (scale, _perm) = sla.matrix_balance(np.abs(A0) + np.abs(A1), permute=False, separate=True)
    d = scale.astype(float)
    return A0 * d[None, :] / d[:, None], A1 * d[None, :] / d[:, None]


def _igd_matrix(A0: np.ndarray, A1: np.ndarray, tau: float, N: int) -> np.ndarray:
    """Chebyshev collocation of the infinitesimal generator on [-tau, 0] with N+1 nodes.

    Nodes theta_j = tau/2 (cos(j pi/N) - 1): theta_0 = 0, theta_N = -tau.  Row
    block 0 is the splicing condition phi'(0) = A0 phi(0) + A1 phi(-tau); the
    others are the derivative of the interpolant (Breda-Maset-Vermiglio 2005).
    """
    n = A0.shape[0]
    _, D = _cheb(N)
    D = D * (2.0 / tau)
    M = np.kron(D, np.eye(n))
    M[:n, :] = 0.0
    M[:n, :n] = A0
    M[:n, N * n :] += A1
    return M


def refine_root(A0: np.ndarray, A1: np.ndarray, tau: float, lam: complex, maxit: int = 40) -> tuple[complex, bool]:
    """A root of det(l I - A0 - A1 e^{-l tau}) near ``lam`` and whether Newton converged.

    Newton on f(l) = det(l I - A0 - A1 e^{-l tau}); f'/f = tr(Delta^-1 (I + tau A1 e^{-l tau})),
    so each step is one linear solve and no determinant is ever formed.

    Parameters
    ----------
    A0, A1 : numpy.ndarray
        (n, n) matrices of the current and the delayed state (time in s).
    tau : float
        Delay [s].
    lam : complex
        Starting point [1/s], e.g. a collocation eigenvalue.
    maxit : int
        Most Newton steps [-].

    Returns
    -------
    root : complex
        The refined root [1/s]; ``lam`` itself when Newton did not converge (or wandered
        further than 0.5 (1 + |lam|) from it).
    converged : bool
        True if the step fell below 1e-13 (1 + |root|) or the smallest singular value of
        the characteristic matrix at the root is negligible.
    """
    n = A0.shape[0]
    I = np.eye(n)
    lam0 = complex(lam)
    for _ in range(maxit):
        e = np.exp(-lam * tau)
        Delta = lam * I - A0 - A1 * e
        dDelta = I + tau * A1 * e
        try:
            t = np.trace(np.linalg.solve(Delta, dDelta))
        except np.linalg.LinAlgError:
            return lam, True  # exactly singular: lam is a root
        if t == 0 or not np.isfinite(t):
            break
        step = 1.0 / t
        lam = lam - step
        if abs(step) <= 1e-13 * (1.0 + abs(lam)):
            return lam, True
        if abs(lam - lam0) > 0.5 * (1.0 + abs(lam0)):
            break  # wandered off: keep the collocation value
    # converged if the residual (smallest singular value) is tiny
    s = np.linalg.svd(lam * I - A0 - A1 * np.exp(-lam * tau), compute_uv=False)
    ok = s[-1] <= 1e-9 * (1.0 + abs(lam) + np.abs(A0).max() + np.abs(A1).max())
    return (lam if ok else lam0), bool(ok)


def characteristic_roots_dde(A0: np.ndarray, A1: np.ndarray, tau: float, N: int = 40) -> np.ndarray:
    """Approximate characteristic roots of dx/dt = A0 x + A1 x(t - tau) (collocation, N+1 nodes).

    Only roots with |lambda| tau well below N are accurate; they are returned
    sorted by decreasing real part, without Newton refinement.

    Parameters
    ----------
    A0, A1 : numpy.ndarray
        (n, n) matrices of the current and the delayed state (time in s).
    tau : float
        Delay [s]; 0 gives the eigenvalues of A0 + A1.
    N : int
        Collocation degree [-] (N + 1 Chebyshev nodes on [-tau, 0]).

    Returns
    -------
    numpy.ndarray
        Complex roots [1/s], by decreasing real part; eigenvalues with |lambda| tau > N^2 / 4
        (unresolved by the collocation) are dropped.

    Raises
    ------
    ValueError
        If tau is negative or not finite.
    """
    A0 = np.atleast_2d(np.asarray(A0, dtype=float))
    A1 = np.atleast_2d(np.asarray(A1, dtype=float))
    if tau < 0 or not math.isfinite(tau):
        raise ValueError(f"delay must be finite and >= 0, got {tau!r}")
    A0b, A1b = balance(A0, A1)
    if tau == 0.0:
        ev = np.linalg.eigvals(A0b + A1b)
    else:
        ev = np.linalg.eigvals(_igd_matrix(A0b, A1b, tau, N))
        ev = ev[np.abs(ev) * tau <= 0.25 * N * N]  # drop the largest, unresolved eigenvalues
    return ev[np.argsort(-ev.real)]


def rightmost_root_dde(
    A0: np.ndarray,
    A1: np.ndarray,
    tau: float,
    *,
    n_nodes: int = 10,
    max_nodes: int = 256,
    tol: float = 1e-7,
    candidates: int = 4,
) -> complex:
    """Rightmost characteristic root of dx/dt = A0 x + A1 x(t - tau).

    Collocation with N = n_nodes, 1.5 N, ... nodes until the rightmost root
    (after Newton refinement of the ``candidates`` rightmost collocation
    eigenvalues) moves by less than ``tol`` (1 + |lambda|) between two N: one
    collocation alone does not say whether it has resolved the root.

    Parameters
    ----------
    A0, A1 : numpy.ndarray
        (n, n) matrices of the current and the delayed state (time in s).
    tau : float
        Delay [s]; with tau = 0 (or A1 = 0) the rightmost eigenvalue of A0 + A1.
    n_nodes : int
        First collocation degree N [-].
    max_nodes : int
        Largest N tried [-].
    tol : float
        Relative convergence tolerance [-].
    candidates : int
        Rightmost collocation eigenvalues refined by Newton at each N [-].

    Returns
    -------
    complex
        The root [1/s]; of a conjugate pair, the one with Im >= 0.

    Raises
    ------
    ValueError
        If tau is negative or not finite.
    RuntimeError
        If the root has not converged by ``max_nodes``.
    """
    return rightmost_root_and_modes(A0, A1, tau, n_nodes=n_nodes, max_nodes=max_nodes, tol=tol, candidates=candidates)[
        0
    ]


def rightmost_root_and_modes(
    A0: np.ndarray,
    A1: np.ndarray,
    tau: float,
    *,
    n_nodes: int = 10,
    max_nodes: int = 256,
    tol: float = 1e-7,
    candidates: int = 4,
    k: int = 12,
) -> tuple[complex, list[float]]:
    """:func:`rightmost_root_dde`, and the |Im| of the 2 k rightmost eigenvalues of its last collocation.

    The frequencies are those :func:`mode_frequencies` gives (the lightly damped peaks that a
    sweep must not miss), taken from the converged collocation instead of a separate one.

    Parameters
    ----------
    A0, A1, tau, n_nodes, max_nodes, tol, candidates
        As in :func:`rightmost_root_dde`.
    k : int
        Root pairs whose frequencies are returned [-].

    Returns
    -------
    root : complex
        The rightmost root [1/s] (Im >= 0).
    freqs : list of float
        Distinct non-zero |Im| [rad/s] (rounded to 1e-9), sorted (all the eigenvalues of
        A0 + A1 when tau = 0 or A1 = 0).

    Raises
    ------
    ValueError
        If tau is negative or not finite.
    RuntimeError
        If the root has not converged by ``max_nodes``.
    """
    A0 = np.atleast_2d(np.asarray(A0, dtype=float))
    A1 = np.atleast_2d(np.asarray(A1, dtype=float))
    if tau < 0 or not math.isfinite(tau):
        raise ValueError(f"delay must be finite and >= 0, got {tau!r}")
    if tau == 0.0 or not np.any(A1):
        ev = np.linalg.eigvals(A0 + A1)
        return complex(ev[np.argmax(ev.real)]), _freqs(ev)
    A0b, A1b = balance(A0, A1)
    prev: complex | None = None
    N = int(n_nodes)
    while N <= max_nodes:
        ev = characteristic_roots_dde(A0b, A1b, tau, N)
        best: complex | None = None
        for lam in ev[:candidates]:
            r, _ok = refine_root(A0b, A1b, tau, complex(lam))
            if best is None or r.real > best.real + 1e-12:
                best = r
        assert best is not None
        # the conjugate pair: report the one with Im >= 0
        best = complex(best.real, abs(best.imag))
        if prev is not None and abs(best - prev) <= tol * (1.0 + abs(best)):
            return best, _freqs(ev[: 2 * k])
        prev = best
        N = int(math.ceil(N * 1.5))
    raise RuntimeError(f"rightmost root did not converge up to {max_nodes} nodes (last {prev})")


def _freqs(ev: np.ndarray) -> list[float]:
    return sorted({round(abs(float(z.imag)), 9) for z in ev if abs(z.imag) > 0})


def rightmost_root(
    car: QuarterCar,
    actuator: HydraulicActuator,
    K: npt.ArrayLike,
    delay: float,
    ms: float | None = None,
    mu: float | None = None,
    **kwargs: Any,
) -> complex:
    """Rightmost root of the delayed closed loop dx/dt = A x + B K x(t - delay) at masses ms, mu.

    Parameters
    ----------
    car : QuarterCar
        The car.
    actuator : HydraulicActuator
        The actuator.
    K : array_like
        Master gain on x1..x5 [m*sqrt(Pa) per state unit].
    delay : float
        Input delay tau [s].
    ms, mu : float, optional
        Masses [kg] (default: the car's).
    **kwargs
        To :func:`rightmost_root_dde`.

    Returns
    -------
    complex
        The root [1/s] (Im >= 0); the loop is stable if its real part is < 0.
    """
    m = linear_model(car, actuator, ms, mu)
    return rightmost_root_dde(m.A, m.loop(K), delay, **kwargs)


def mode_frequencies(A0: np.ndarray, A1: np.ndarray, tau: float, k: int = 12, N: int = 24) -> list[float]:
    """|Im| of the k rightmost characteristic roots: the frequencies of the lightly damped peaks,
    added to every sweep so that a narrow resonance cannot fall between grid points.

    Parameters
    ----------
    A0, A1 : numpy.ndarray
        (n, n) matrices of the current and the delayed state (time in s).
    tau : float
        Delay [s].
    k : int
        Root pairs kept [-] (the 2 k rightmost collocation roots).
    N : int
        Collocation degree [-] (one collocation, no refinement).

    Returns
    -------
    list of float
        Distinct non-zero |Im| [rad/s] (rounded to 1e-9), sorted.
    """
    return _freqs(characteristic_roots_dde(A0, A1, tau, N)[: 2 * k])


def quick_abscissa(A0: np.ndarray, A1: np.ndarray, tau: float, N: int = 12) -> tuple[float, list]:
    """Rightmost real part and the lightly damped frequencies, for a search loop.

    One collocation (N nodes) and Newton on the 3 rightmost eigenvalues.

    No convergence loop (speed); the final gain is checked by analysis.verify,
    which has one.

    Parameters
    ----------
    A0, A1 : numpy.ndarray
        (n, n) matrices of the current and the delayed state (time in s).
    tau : float
        Delay [s]; 0 uses the eigenvalues of A0 + A1.
    N : int
        Collocation degree [-].

    Returns
    -------
    abscissa : float
        Largest real part of the refined roots [1/s].
    freqs : list of float
        Distinct non-zero |Im| [rad/s] of the 24 rightmost collocation roots (all the
        eigenvalues when tau = 0).
    """
    if tau == 0:
        ev = np.linalg.eigvals(A0 + A1)
        return float(ev.real.max()), list(np.abs(ev.imag))
    ev = characteristic_roots_dde(A0, A1, tau, N)
    best = -math.inf
    for lam in ev[:3]:
        r, _ = refine_root(A0, A1, tau, complex(lam))
        best = max(best, r.real)
    # frequencies of the 12 rightmost roots (the lightly damped peaks)
    freqs = sorted({abs(float(z.imag)) for z in ev[:24] if abs(z.imag) > 0})
    return best, freqs
