"""Frequency responses and swept H-infinity norms of the delayed loop (exact delay, no Pade)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import minimize_scalar

from ..params import HydraulicActuator, QuarterCar
from .model import LinearModel, linear_model
from .roots import mode_frequencies, rightmost_root_dde

__all__ = [
    "frequency_response",
    "closed_loop_response",
    "passive_response",
    "sigma_max",
    "hinf_norm_dde",
    "hinf_norm",
    "ModalForm",
    "hinf_norm_rank1",
]

#: Largest condition number of the eigenvector matrix for which the modal form is used [-].
MODAL_COND_MAX = 1e8


def frequency_response(
    A0: np.ndarray, A1: np.ndarray, Bw: np.ndarray, Cz: np.ndarray, Dk: np.ndarray, tau: float, w: np.ndarray
) -> np.ndarray:
    """G(jw) = (Cz + Dk e^{-jw tau}) (jw I - A0 - A1 e^{-jw tau})^{-1} Bw for an array w.

    The delay enters as the exact factor e^{-jw tau} (no Pade approximation), so the
    response is right at every frequency, however large w tau is.

    Parameters
    ----------
    A0 : numpy.ndarray
        (n, n) matrix of the current state.
    A1 : numpy.ndarray
        (n, n) matrix of the delayed state x(t - tau) (B K for the master loop).
    Bw : numpy.ndarray
        (n, m) disturbance input matrix.
    Cz : numpy.ndarray
        (p, n) output matrix of the current state.
    Dk : numpy.ndarray
        (p, n) output matrix of the delayed state.
    tau : float
        Delay [s].
    w : numpy.ndarray
        Frequencies [rad/s], 1-D.

    Returns
    -------
    numpy.ndarray
        (len(w), p, m) complex responses, in the unit of z per unit of the disturbance.
    """
    n = A0.shape[0]
    e = np.exp(-1j * w * tau)[:, None, None]
    M = 1j * w[:, None, None] * np.eye(n)[None] - A0[None] - A1[None] * e
    X = np.linalg.solve(M, np.broadcast_to(Bw, (len(w),) + Bw.shape))
    C = Cz[None] + Dk[None] * e
    return C @ X


def closed_loop_response(model: LinearModel, K: npt.ArrayLike, delay: float, w: np.ndarray) -> np.ndarray:
    """|z1 / dxr/dt| (j w) of the delayed loop with gain K at one mass point.

    Parameters
    ----------
    model : LinearModel
        The linear model at the masses.
    K : array_like
        Gain on x1..x5 [m*sqrt(Pa) per state unit].
    delay : float
        Input delay [s].
    w : numpy.ndarray
        Frequencies [rad/s].

    Returns
    -------
    numpy.ndarray
        Magnitudes [1/s], one per frequency.
    """
    G = frequency_response(model.A, model.loop(K), model.B1, model.C1, np.zeros((1, model.n)), delay, w)
    return np.abs(G[:, 0, 0])


def passive_response(model: LinearModel, w: np.ndarray) -> np.ndarray:
    """|z1 / dxr/dt| (j w) of the passive car (no actuator: x5 = 0) at one mass point [1/s].

    Parameters
    ----------
    model : LinearModel
        The linear model at the masses; only its x1..x4 rows are used.
    w : numpy.ndarray
        Frequencies [rad/s].

    Returns
    -------
    numpy.ndarray
        Magnitudes [1/s], one per frequency.
    """
    A = model.A[:4, :4]
    G = frequency_response(A, np.zeros_like(A), model.B1[:4], model.C1[:, :4], np.zeros((1, 4)), 0.0, w)
    return np.abs(G[:, 0, 0])


def sigma_max(G: np.ndarray) -> np.ndarray:
    """Largest singular value of each matrix of a stack of frequency responses.

    A single row or column needs no SVD: its largest singular value is its 2-norm.

    Parameters
    ----------
    G : numpy.ndarray
        (k, p, m) responses, as from :func:`frequency_response`.

    Returns
    -------
    numpy.ndarray
        (k,) gains, in the unit of G.
    """
    if G.shape[1] == 1 or G.shape[2] == 1:
        return np.sqrt(np.sum(np.abs(G) ** 2, axis=(1, 2)))
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def hinf_norm_dde(
    A0: np.ndarray,
    A1: np.ndarray,
    Bw: np.ndarray,
    Cz: np.ndarray,
    tau: float,
    Dk: np.ndarray | None = None,
    *,
    wmin: float = 1e-3,
    wmax: float = 1e5,
    points: int = 3000,
    check_stability: bool = True,
    extra_freqs: Sequence[float] = (),
) -> tuple[float, float]:
    """Swept H-infinity norm of x' = A0 x + A1 x(t-tau) + Bw w, z = Cz x + Dk x(t-tau).

    Dense log-spaced sweep (plus ``extra_freqs``, e.g. the imaginary parts of
    the rightmost roots, where lightly damped peaks sit), then bounded scalar
    refinement in log(w) around the peak. A sweep is a lower bound of the norm;
    the extra frequencies keep a narrow resonance from falling between points.

    Parameters
    ----------
    A0, A1 : numpy.ndarray
        (n, n) matrices of the current and the delayed state.
    Bw : numpy.ndarray
        (n, m) disturbance input matrix.
    Cz : numpy.ndarray
        (p, n) output matrix.
    tau : float
        Delay [s].
    Dk : numpy.ndarray, optional
        (p, n) output matrix of the delayed state (default zero).
    wmin, wmax : float
        Sweep range [rad/s] (w = 0 is always added).
    points : int
        Log-spaced sweep points [-].
    check_stability : bool
        Compute the rightmost root first: an unstable loop has no H-infinity norm, and
        the root's frequency and the lightly damped mode frequencies join the sweep.
        Pass False when the caller has checked stability (and give ``extra_freqs``).
    extra_freqs : sequence of float
        More frequencies [rad/s] to evaluate (signs ignored; those <= wmin dropped).

    Returns
    -------
    norm : float
        The swept norm, in the unit of z per unit of w ([1/s] from dxr/dt to body
        acceleration); inf if the loop is unstable.
    peak : float
        Frequency of the peak [rad/s]; nan if unstable.
    """
    A0 = np.atleast_2d(np.asarray(A0, float))
    A1 = np.atleast_2d(np.asarray(A1, float))
    Bw = np.asarray(Bw, float).reshape(A0.shape[0], -1)
    Cz = np.atleast_2d(np.asarray(Cz, float))
    Dk = np.zeros_like(Cz) if Dk is None else np.atleast_2d(np.asarray(Dk, float))
    if check_stability:
        r = rightmost_root_dde(A0, A1, tau)
        if r.real >= 0:
            return math.inf, math.nan
        extra_freqs = tuple(extra_freqs) + (abs(r.imag),) + tuple(mode_frequencies(A0, A1, tau))

    def gain(w: np.ndarray) -> np.ndarray:
        return sigma_max(frequency_response(A0, A1, Bw, Cz, Dk, tau, w))

    return _sweep_peak(gain, wmin, wmax, points, extra_freqs)


def _sweep_peak(gain: Any, wmin: float, wmax: float, points: int, extra_freqs: Sequence[float]) -> tuple[float, float]:
    """Peak of gain(w) over a log sweep plus ``extra_freqs`` and w = 0, refined in log w around it."""
    ex = [abs(float(f)) for f in extra_freqs if math.isfinite(f) and abs(f) > wmin]
    w = np.unique(np.concatenate([[0.0], np.logspace(math.log10(wmin), math.log10(wmax), points), ex]))
    s = gain(w)
    i = int(np.argmax(s))
    best, wbest = float(s[i]), float(w[i])
    if 0 < i < len(w) - 1:
        lo, hi = math.log(max(w[i - 1], wmin / 10)), math.log(w[i + 1])

        def f(lw: float) -> float:
            return -float(gain(np.array([math.exp(lw)]))[0])

        r = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
        if -r.fun > best:
            best, wbest = float(-r.fun), float(math.exp(r.x))
    return best, wbest


class ModalForm:
    """Transfer functions u (sI - A)^-1 v of a diagonalisable A in its modal form.

    u (sI - A)^-1 v = sum_i (u V)_i (V^-1 v)_i / (s - lambda_i), A = V diag(lambda) V^-1:
    a few complex operations per frequency instead of a linear solve.

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) state matrix (time in s).

    Attributes
    ----------
    ok : bool
        True if the eigenvalues are finite and cond(V) < ``MODAL_COND_MAX`` (else do not use it).
    lam : numpy.ndarray
        The eigenvalues of A [1/s].
    """

    def __init__(self, A: np.ndarray):
        lam, V = np.linalg.eig(np.asarray(A, float))
        self.lam = lam
        self.ok = bool(np.all(np.isfinite(lam))) and bool(np.linalg.cond(V) < MODAL_COND_MAX)
        self.V = V
        self.Vi = np.linalg.inv(V) if self.ok else V

    def residues(self, u: npt.ArrayLike, v: npt.ArrayLike) -> np.ndarray:
        """The residues (u V)_i (V^-1 v)_i of u (sI - A)^-1 v.

        Parameters
        ----------
        u, v : array_like
            A row (n entries) and a column (n entries).

        Returns
        -------
        numpy.ndarray
            (n,) complex residues, in the unit of u times that of v.
        """
        uV = (np.asarray(u, float).reshape(1, -1) @ self.V).ravel()
        return uV * (self.Vi @ np.asarray(v, float).reshape(-1, 1)).ravel()

    def tf(self, r: np.ndarray, s: np.ndarray) -> np.ndarray:
        """sum_i r_i / (s - lambda_i) at each s.

        Parameters
        ----------
        r : numpy.ndarray
            Residues (:meth:`residues`).
        s : numpy.ndarray
            Complex frequencies [1/s], 1-D.

        Returns
        -------
        numpy.ndarray
            The transfer function at each s.
        """
        return (r[None, :] / (s[:, None] - self.lam[None, :])).sum(axis=1)


def hinf_norm_rank1(
    A: np.ndarray,
    b: np.ndarray,
    k: np.ndarray,
    B1: np.ndarray,
    C1: np.ndarray,
    tau: float,
    *,
    wmin: float = 1e-3,
    wmax: float = 1e5,
    points: int = 3000,
    extra_freqs: Sequence[float] = (),
) -> tuple[float, float]:
    """:func:`hinf_norm_dde` of x' = A x + b k x(t - tau) + B1 w, z = C1 x (one input, one w, one z).

    The delayed term is rank one, so by Sherman-Morrison, with e = exp(-j w tau),

        C1 (jw I - A - e b k)^-1 B1 = g_cB1 + e g_cb g_kB1 / (1 - e g_kb),

    where g_uv = u (jw I - A)^-1 v are delay-free transfer functions, evaluated in the
    modal form of A (:class:`ModalForm`). Same sweep, extra frequencies and refinement as
    :func:`hinf_norm_dde`, to which it falls back when A's eigenvectors are ill conditioned.
    The caller checks stability first (an unstable loop has no norm).

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) state matrix.
    b, k : numpy.ndarray
        (n, 1) input column and (1, n) gain of the delayed term b k.
    B1, C1 : numpy.ndarray
        (n, 1) disturbance column and (1, n) output row.
    tau : float
        Delay [s].
    wmin, wmax, points, extra_freqs
        As in :func:`hinf_norm_dde` [rad/s], [-].

    Returns
    -------
    norm : float
        The swept norm, in the unit of z per unit of w ([1/s] for the suspension).
    peak : float
        Frequency of the peak [rad/s].
    """
    A = np.atleast_2d(np.asarray(A, float))
    b, k = np.asarray(b, float).reshape(-1, 1), np.asarray(k, float).reshape(1, -1)
    md = ModalForm(A)
    if not md.ok:
        return hinf_norm_dde(
            A, b @ k, B1, C1, tau, wmin=wmin, wmax=wmax, points=points, check_stability=False, extra_freqs=extra_freqs
        )
    r_cB1, r_cb, r_kB1, r_kb = (md.residues(u, v) for u, v in ((C1, B1), (C1, b), (k, B1), (k, b)))

    def gain(w: np.ndarray) -> np.ndarray:
        s = 1j * w
        e = np.exp(-1j * w * tau)
        return np.abs(md.tf(r_cB1, s) + e * md.tf(r_cb, s) * md.tf(r_kB1, s) / (1.0 - e * md.tf(r_kb, s)))

    return _sweep_peak(gain, wmin, wmax, points, extra_freqs)


def hinf_norm(
    car: QuarterCar,
    actuator: HydraulicActuator,
    K: npt.ArrayLike,
    delay: float,
    ms: float | None = None,
    mu: float | None = None,
    **kwargs: Any,
) -> tuple[float, float]:
    """Swept H-infinity norm from dxr/dt to z1 (body acceleration) of the delayed loop.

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
        To :func:`hinf_norm_dde` (``points``, ``wmin``, ``wmax``, ...).

    Returns
    -------
    norm : float
        |z1 / dxr/dt| peak [1/s]; inf if the loop is unstable.
    peak : float
        Frequency of the peak [rad/s]; nan if unstable.
    """
    m = linear_model(car, actuator, ms, mu)
    return hinf_norm_dde(m.A, m.loop(K), m.B1, m.C1, delay, m.D1 @ np.asarray(K, float).reshape(1, -1), **kwargs)
