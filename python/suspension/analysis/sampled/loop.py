"""The sampled-data master loop: plant, Kalman filter and delayed held master (docs/sensors.md sec. 3).

Per sample k (period h = 1/rate, delay tau = d h):

    y_k      = C_p x_k + D_p v_{k-1} + n_k                       (sampled just before v changes)
    x_hat_k  = x_pred_k + L (y_k - C x_pred_k - D v_{k-1})         (M25)
    u_k      = K x_hat_k,     v(t) = u_{k-d} on [t_k, t_{k+1})     (M28)
    x_{k+1}  = e^{A_p h} x_k + Gamma_p v_k + zeta_k,   x_pred_{k+1} = Ad x_hat_k + Bd v_k

with the plant (subscript p) at any mass pair and the filter (Ad, Bd, C, D, L) designed at the
nominal masses. :func:`loop_matrices` assembles the discrete loop on the state
[plant, x_pred, u_{k-1} ... u_{k-d-1}]; its spectral radius decides stability of the sampled
system exactly. ``estimator=None`` is the sampled full-state master u_k = K x_k.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..estimator import discretize

__all__ = [
    "DiscreteLoop",
    "FilterMatrices",
    "MAX_LOOP_RADIUS",
    "loop_matrices",
    "spectral_radius",
    "nominal_loop_radius",
    "check_nominal_loop",
]

#: The largest spectral radius of a loaded rig's nominal sampled loop (stable: < 1) [-].
MAX_LOOP_RADIUS = 1.0 - 1e-9


class FilterMatrices(Protocol):
    """What :func:`loop_matrices` reads of a filter: an ``Estimator`` or a rig controller's matrices."""

    @property
    def Ad(self) -> np.ndarray: ...

    @property
    def Bd(self) -> np.ndarray: ...

    @property
    def C(self) -> np.ndarray: ...

    @property
    def D(self) -> np.ndarray: ...

    @property
    def L(self) -> np.ndarray: ...


@dataclass(frozen=True, eq=False)
class DiscreteLoop:
    """The discrete loop S_{k+1} = M S_k + En n_k + Ew zeta_k of one plant (:func:`loop_matrices`).

    Attributes
    ----------
    M : numpy.ndarray
        (N, N) loop matrix on S = [X (nc), x_pred (5, if an estimator), u_{k-1} .. u_{k-d-1}].
    En : numpy.ndarray
        (N, p) how the sensor noise n_k enters (zero columns without an estimator).
    Ew : numpy.ndarray
        (N, nc) how the plant's process noise over the period enters (the X block: identity).
    Mv : numpy.ndarray
        (N,) v_k = Mv S_k + mv_n n_k, the held master output over the period [m*sqrt(Pa)].
    mv_n : numpy.ndarray
        (p,) the noise part of v_k (non-zero only for d = 0).
    nc : int
        Number of continuous plant states X.
    d : int
        Delay in samples.
    """

    M: np.ndarray
    En: np.ndarray
    Ew: np.ndarray
    Mv: np.ndarray
    mv_n: np.ndarray
    nc: int
    d: int


def loop_matrices(
    K: np.ndarray,
    Ac: np.ndarray,
    Bc: np.ndarray,
    h: float,
    d: int,
    estimator: FilterMatrices | None,
    Cp: np.ndarray | None = None,
    Dp: np.ndarray | None = None,
    zoh: tuple[np.ndarray, np.ndarray] | None = None,
) -> DiscreteLoop:
    """Assemble the discrete loop of a continuous plant dX/dt = Ac X + Bc v whose first 5 states are x.

    Parameters
    ----------
    K : numpy.ndarray
        (5,) master gain [m*sqrt(Pa) per state unit].
    Ac, Bc : numpy.ndarray
        (nc, nc), (nc,) the plant (possibly augmented with road and weighting states after x).
    h : float
        Sampling period [s].
    d : int
        Delay in samples, >= 0.
    estimator : Estimator or FilterMatrices or None
        The filter (nominal; anything with its Ad, Bd, C, D, L); None for the sampled full-state master u_k = K x_k.
    Cp, Dp : numpy.ndarray, optional
        (p, 5), (p, 1) the plant's measurement rows (default: the estimator's own).
    zoh : (numpy.ndarray, numpy.ndarray), optional
        The plant's e^{Ac h} and int_0^h e^{Ac s} ds Bc, if already known (M23).

    Returns
    -------
    DiscreteLoop
    """
    K = np.asarray(K, float).ravel()
    nc = Ac.shape[0]
    Phi, Gam = discretize(Ac, Bc.reshape(-1, 1), h)[:2] if zoh is None else zoh
    Gam = np.asarray(Gam).ravel()
    ne = 5 if estimator is not None else 0
    nb = d + 1
    N = nc + ne + nb
    p = estimator.C.shape[0] if estimator is not None else 0
    ib = nc + ne  # buffer: S[ib + j] = u_{k-1-j}
    # x_hat_k = Hx S + Hn n (M25), u_k = K x_hat_k
    Hx = np.zeros((5, N))
    Hn = np.zeros((5, p))
    if estimator is None:
        Hx[:, :5] = np.eye(5)
    else:
        L = estimator.L
        Cp = estimator.C if Cp is None else Cp
        Dp = estimator.D if Dp is None else Dp
        Hx[:, :5] = L @ Cp
        Hx[:, nc : nc + 5] = np.eye(5) - L @ estimator.C
        Hx[:, ib + d] = (L @ (Dp - estimator.D)).ravel()  # v_{k-1} = u_{k-d-1}
        Hn = L
    ux, un = K @ Hx, K @ Hn
    if d >= 1:
        Mv = np.zeros(N)
        Mv[ib + d - 1] = 1.0
        mv_n = np.zeros(p)
    else:
        Mv, mv_n = ux.copy(), un.copy()
    M = np.zeros((N, N))
    En = np.zeros((N, p))
    M[:nc, :nc] = Phi
    M[:nc] += np.outer(Gam, Mv)
    En[:nc] = np.outer(Gam, mv_n)
    if estimator is not None:
        M[nc : nc + 5] = estimator.Ad @ Hx + np.outer(estimator.Bd.ravel(), Mv)
        En[nc : nc + 5] = estimator.Ad @ Hn + np.outer(estimator.Bd.ravel(), mv_n)
    M[ib] = ux
    En[ib] = un
    for j in range(1, nb):
        M[ib + j, ib + j - 1] = 1.0
    Ew = np.zeros((N, nc))
    Ew[:nc] = np.eye(nc)
    return DiscreteLoop(M=M, En=En, Ew=Ew, Mv=Mv, mv_n=mv_n, nc=nc, d=d)


def spectral_radius(loop: DiscreteLoop) -> float:
    """The largest |eigenvalue| of the loop matrix: the sampled loop is stable iff it is < 1.

    Parameters
    ----------
    loop : DiscreteLoop

    Returns
    -------
    float
        max |lambda(M)| [-].
    """
    return float(np.max(np.abs(np.linalg.eigvals(loop.M))))


def nominal_loop_radius(K: np.ndarray, filt: FilterMatrices, d: int) -> float:
    """The spectral radius of the sampled loop whose plant is the filter's own nominal model.

    The plant is (Ad, Bd) sampled with v held and measured by (C, D): the model the filter
    was designed on, at the nominal masses. A rig controller file holds exactly these
    matrices, so this checks a loaded one with no other data (``suspension.load_rig``).

    Parameters
    ----------
    K : numpy.ndarray
        (5,) master gain [m*sqrt(Pa) per state unit].
    filt : FilterMatrices
        Ad (5, 5), Bd (5,) or (5, 1), C (p, 5), D (p,) or (p, 1), L (5, p).
    d : int
        Delay in samples, >= 0.

    Returns
    -------
    float
        max |lambda| of the loop [-]: < 1 iff the nominal sampled loop is stable.
    """
    Ad = np.asarray(filt.Ad, float)
    Bd = np.asarray(filt.Bd, float).reshape(-1)
    loop = loop_matrices(K, Ad, Bd, 1.0, d, filt, zoh=(Ad, Bd))
    if not np.all(np.isfinite(loop.M)):
        return float("inf")
    return spectral_radius(loop)


def check_nominal_loop(K: np.ndarray, filt: FilterMatrices, d: int, source: str, hint: str) -> None:
    """Refuse a gain and filter whose nominal sampled loop is not stable (a loaded rig's re-check).

    The loop of :func:`nominal_loop_radius`: a filter gain or a model changed by hand (L 10^6
    times too large, Ad = 10 I) makes it unstable (``suspension.load_rig``).

    Parameters
    ----------
    K : numpy.ndarray
        (5,) master gain [m*sqrt(Pa) per state unit].
    filt : FilterMatrices
        The filter's matrices.
    d : int
        Delay in samples, >= 0.
    source : str
        What to call it in the error (the file).
    hint : str
        What to do, at the end of the error.

    Raises
    ------
    ValueError
        If the loop's spectral radius is not below :data:`MAX_LOOP_RADIUS` (the message gives it).
    """
    rho = nominal_loop_radius(K, filt, d)
    if not rho < MAX_LOOP_RADIUS:
        raise ValueError(
            f"{source}: its sampled loop at the nominal masses is not stable (spectral radius {rho:.6g} >= 1): {hint}"
        )
