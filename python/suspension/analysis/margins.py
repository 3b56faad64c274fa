"""Delay margins: the largest delay keeping the delayed loop stable."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import numpy.typing as npt
from scipy.optimize import brentq

from ..params import HydraulicActuator, QuarterCar, Uncertainty
from .frequency import ModalForm
from .model import linear_model
from .roots import rightmost_root_dde

__all__ = ["delay_margin_dde", "delay_margin"]


def _crossing_margin(
    A: np.ndarray, b: np.ndarray, k: np.ndarray, points: int, wmin: float, wmax: float, modal: bool = True
) -> float:
    """First delay at which x' = A x + b k x(t-tau) loses stability, for a stable delay-free loop.

    det(sI - A - b k e^{-s tau}) = det(sI - A) (1 - e^{-s tau} L(s)), L(s) = k (sI - A)^-1 b,
    so an imaginary root jw needs |L(jw)| = 1 and w tau = arg L(jw) (mod 2 pi). The sweep
    that brackets the crossings evaluates L in the modal form of A (``modal``, when A's
    eigenvectors are well conditioned); brentq and the phase use the linear solve.
    """
    n = A.shape[0]

    def L(w: np.ndarray) -> np.ndarray:
        M = 1j * np.asarray(w)[:, None, None] * np.eye(n)[None] - A[None]
        X = np.linalg.solve(M, np.broadcast_to(b, (len(w), n, 1)))
        return (k[None] @ X)[:, 0, 0]

    w = np.logspace(math.log10(wmin), math.log10(wmax), points)
    md = ModalForm(A) if modal else None
    g = (np.abs(md.tf(md.residues(k, b), 1j * w)) if md is not None and md.ok else np.abs(L(w))) - 1.0
    taus = []
    idx = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) <= 0)[0]
    for i in idx:
        if g[i] == 0:
            wc = w[i]
        else:
            wc = math.exp(
                brentq(
                    lambda lw: abs(L(np.array([math.exp(lw)]))[0]) - 1.0, math.log(w[i]), math.log(w[i + 1]), xtol=1e-14
                )
            )
        ph = float(np.angle(L(np.array([wc]))[0])) % (2 * math.pi)
        taus.append(ph / wc)
    if abs(np.linalg.det(A)) > 0 and abs(L(np.array([0.0]))[0] - 1.0) < 1e-12:
        return 0.0  # a root at s = 0 for every delay
    return min(taus) if taus else math.inf


def delay_margin_dde(
    A0: np.ndarray,
    A1: np.ndarray,
    *,
    points: int = 4000,
    wmin: float = 1e-4,
    wmax: float = 1e6,
    tau_max: float = 1.0,
    modal: bool = True,
) -> float:
    """Largest delay tau_m such that x' = A0 x + A1 x(t-tau) is stable for every tau in [0, tau_m).

    For rank-one A1 = b k (single input) the exact frequency-crossing method is
    used, with the sweep density doubled until the margin changes by < 1e-9
    relative (convergence check).  Otherwise: a scan of the rightmost root on
    [0, tau_max] with bisection at the first sign change.

    Parameters
    ----------
    A0, A1 : numpy.ndarray
        (n, n) matrices of the current and the delayed state (time in s).
    points : int
        First number of log-spaced sweep frequencies of the crossing method [-].
    wmin, wmax : float
        Sweep range of the crossing method [rad/s].
    tau_max : float
        End of the scan of the general (rank > 1) case [s].
    modal : bool
        Sweep |L(jw)| in the modal form of A0 (:class:`~.frequency.ModalForm`; the crossings
        are still refined on the linear solve); False: a linear solve at every frequency.

    Returns
    -------
    float
        The margin [s]: 0 if the loop is unstable at tau = 0, inf if no crossing was
        found (or A1 = 0, or no instability up to ``tau_max`` in the general case).
    """
    A0 = np.atleast_2d(np.asarray(A0, float))
    A1 = np.atleast_2d(np.asarray(A1, float))
    if np.max(np.linalg.eigvals(A0 + A1).real) >= 0:
        return 0.0
    U, s, Vt = np.linalg.svd(A1)
    if s[0] == 0:
        return math.inf
    if s.size < 2 or s[1] <= 1e-13 * s[0]:
        b = U[:, :1] * s[0]
        k = Vt[:1, :]
        prev = None
        p = points
        for _ in range(5):
            tm = _crossing_margin(A0, b, k, p, wmin, wmax, modal)
            if prev is not None and (tm == prev or abs(tm - prev) <= 1e-9 * abs(tm)):
                return tm
            prev, p = tm, 2 * p
        return tm  # pragma: no cover
    # general A1: scan and bisect on the rightmost root
    grid = np.linspace(0.0, tau_max, 101)[1:]
    lo = 0.0
    for t in grid:
        if rightmost_root_dde(A0, A1, t).real >= 0:
            hi = t
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                if rightmost_root_dde(A0, A1, mid).real < 0:
                    lo = mid
                else:
                    hi = mid
            return 0.5 * (lo + hi)
        lo = t
    return math.inf


def delay_margin(
    car: QuarterCar,
    actuator: HydraulicActuator,
    K: npt.ArrayLike,
    uncertainty: Uncertainty | None = Uncertainty(),
    vertices: Iterable[tuple[float, float]] | None = None,
    **kwargs: Any,
) -> float:
    """Largest delay [s] keeping the loop stable at every vertex (min over the vertex margins).

    Parameters
    ----------
    car : QuarterCar
        The nominal car.
    actuator : HydraulicActuator
        The actuator.
    K : array_like
        Master gain on x1..x5 [m*sqrt(Pa) per state unit].
    uncertainty : Uncertainty or None
        The mass box [kg] whose vertices are checked.
    vertices : iterable of (float, float), optional
        (ms, mu) pairs [kg] that override the box's vertices; with both None the
        nominal masses are used.
    **kwargs
        To :func:`delay_margin_dde`.

    Returns
    -------
    float
        The smallest margin over the points [s] (0: unstable without delay; inf: no crossing).
    """
    if vertices is None:
        vertices = uncertainty.vertices(car) if uncertainty is not None else [(car.ms, car.mu)]
    out = math.inf
    for ms, mu in vertices:
        m = linear_model(car, actuator, ms, mu)
        out = min(out, delay_margin_dde(m.A, m.loop(K), **kwargs))
    return out
