"""The LQ preview optimum: how far road preview can take the ride at given RMS bounds (docs/preview.md).

A preview sensor measures the road a time tp ahead of the wheel. With the road velocity of an
ISO 8608 road as shaped white noise (``sampled.rms.augmented_plant``, M29), the previewed
quantity is that white noise xi, sampled and held at the controller period h: the register
p_k = (xi_k, ..., xi_{k+N-1}), N = tp / h, holds the known future, and the sample xi_{k+N}
that enters it is the unknown. The plant, its road-shaping state and the Wk filter states
(all fed back) are sampled with v held (M23); an input delay of d samples adds a ring of the
last d demands. The problem

    minimise E[a_w^2]  subject to  3 sigma of x1, kt x2 and S x5/eta <= their bounds

is convex in the closed loop's covariance, and its optimum is the LQ controller of the
Lagrangian weights lambda: E[a_w^2 + sum lambda_i (c_i / b_i)^2] + rho E[v^2] (rho a small
regularisation). :func:`preview_bound` maximises the concave dual over lambda >= 0 (its
gradient is the constraints' slack at the LQ optimum, Danskin) and reports the primal figures.

The LQ with white preview has Tomizuka's structure (Tomizuka 1975; Hac 1992): the feedback K of
the plant's Riccati equation, unchanged by the preview, and the preview gains
F_j = (R + B^T P B)^-1 B^T (A_c^T)^j P G, j = 0..N-1, with A_c = A - B K. The tests check it
against the Riccati equation of the whole augmented system (scipy) for short previews.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so

from .. import defaults
from ..params import HydraulicActuator, QuarterCar
from ..validation import check_positive
from .estimator import discretize
from .iso_spectra import RoadSpectrum
from .model import linear_model
from .sampled.rms import augmented_plant

__all__ = [
    "PreviewModel",
    "PreviewLQ",
    "PreviewBound",
    "preview_model",
    "preview_lq",
    "closed_loop_rms",
    "steady_covariance",
    "whole_samples",
    "sigma_bounds",
    "preview_bound",
]

# Rows of the costed outputs in augmented_plant's output matrix: Wk acceleration, deflection,
# tire load, force.
_ROWS = (0, 2, 3, 4)


@dataclass(frozen=True, eq=False)
class PreviewModel:
    """The sampled plant with the road, the Wk states and the delay ring (no preview register).

    Attributes
    ----------
    A, B, G : numpy.ndarray
        (n, n), (n, 1), (n, 1): z_{k+1} = A z_k + B v_k + G xi_k, with v_k the demand issued
        at sample k (it reaches the plant d samples later through the ring).
    C : numpy.ndarray
        (4, n) rows of a_w [m/s^2], x1 [m], kt x2 [N], S x5/eta [N].
    sigma2 : float
        Variance of the held white sample xi_k [(m/s)^2]: the road's intensity over h.
    h : float
        Sample period [s].
    delay_samples : int
        d.
    """

    A: np.ndarray
    B: np.ndarray
    G: np.ndarray
    C: np.ndarray
    sigma2: float
    h: float
    delay_samples: int


def preview_model(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    road: RoadSpectrum = RoadSpectrum("C", 20.0),
    h: float = 1.0 / defaults.SENSOR_RATE,
    delay: float = 0.0,
    passive: bool = False,
) -> PreviewModel:
    """The sampled model of the preview problem at one car.

    Parameters
    ----------
    car, actuator : QuarterCar, HydraulicActuator
        The plant (the seed's linear structure, docs/model.md M7).
    road : RoadSpectrum
        The road whose velocity is the shaped white noise (M29).
    h : float
        Sample period [s], > 0.
    delay : float
        Input delay [s], a whole number of h (>= 0).
    passive : bool
        The passive car: the actuator's force row removed (x5 held at 0), the input unused.

    Returns
    -------
    PreviewModel

    Raises
    ------
    ValueError
        For h not > 0 or a delay that is not a whole number of h.
    """
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"h must be finite and > 0 s, got {h!r}")
    d = whole_samples("delay", delay, h, 0)
    Ac, Bc, Gc, Co, q = augmented_plant(linear_model(car, actuator), road)
    if passive:
        Ac = Ac.copy()
        Ac[:, 4] = 0.0
        Ac[4, :] = 0.0
        Bc = np.zeros_like(Bc)
    Ad, Bd, _ = discretize(Ac, np.column_stack([Bc, Gc]), h)
    n = Ac.shape[0]
    N = n + d
    A = np.zeros((N, N))
    A[:n, :n] = Ad
    B = np.zeros((N, 1))
    G = np.zeros((N, 1))
    G[:n, 0] = Bd[:, 1]
    if d == 0:
        B[:n, 0] = Bd[:, 0]
    else:
        # ring r_1..r_d: r_1 the newest demand, r_d the one the plant holds now (v_{k-d})
        A[:n, n + d - 1] = Bd[:, 0]
        for i in range(1, d):
            A[n + i, n + i - 1] = 1.0
        B[n, 0] = 1.0
    C = np.zeros((4, N))
    C[:, :n] = Co[list(_ROWS)]
    return PreviewModel(A, B, G, C, q / h, h, d)


@dataclass(frozen=True, eq=False)
class PreviewLQ:
    """The LQ preview controller v_k = -K z_k - sum_j F_j xi_{k+j} and its closed-loop figures.

    Attributes
    ----------
    K : numpy.ndarray
        (n,) feedback on the model's state.
    F : numpy.ndarray
        (N,) preview gains on xi_k .. xi_{k+N-1}.
    rms : numpy.ndarray
        (4,) RMS of a_w [m/s^2], x1 [m], kt x2 [N], S x5/eta [N] at the samples.
    v_rms : float
        RMS of the demand [m*sqrt(Pa)].
    cost : float
        The LQ cost per sample E[z^T Q z + rho v^2].
    """

    K: np.ndarray
    F: np.ndarray
    rms: np.ndarray
    v_rms: float
    cost: float


def preview_lq(model: PreviewModel, weights: np.ndarray, n_preview: int, rho: float = 1e-8) -> PreviewLQ:
    """The LQ preview controller of one set of weights (Tomizuka's structure).

    Parameters
    ----------
    model : PreviewModel
        From :func:`preview_model`.
    weights : array_like
        (4,) weights on the squares of a_w, x1, kt x2 and S x5/eta [per unit^2].
    n_preview : int
        N, the previewed samples (0: feedback only).
    rho : float
        Weight on v^2 [per (m*sqrt(Pa))^2], > 0.

    Returns
    -------
    PreviewLQ
    """
    A, B, G, C = model.A, model.B, model.G, model.C
    w = np.asarray(weights, float)
    Q = C.T @ np.diag(w) @ C
    with warnings.catch_warnings():
        # scipy perturbs a near-symmetric eigenvalue pair and says so; the residual below decides
        warnings.simplefilter("ignore", RuntimeWarning)
        P = sla.solve_discrete_are(A, B, Q, np.array([[rho]]))
    S = rho + (B.T @ P @ B).item()
    residual = A.T @ P @ A - P - (A.T @ P @ B) @ (B.T @ P @ A) / S + Q
    if not np.linalg.norm(residual) <= 1e-8 * max(np.linalg.norm(P), np.linalg.norm(Q)):
        raise ArithmeticError(
            f"the Riccati equation of the preview LQ was not solved (residual {np.linalg.norm(residual):.3g})"
        )
    K = (B.T @ P @ A).ravel() / S
    Acl = A - np.outer(B.ravel(), K)
    F = np.zeros(n_preview)
    v = P @ G
    for j in range(n_preview):
        F[j] = (B.T @ v).item() / S
        v = Acl.T @ v
    rms, v_rms = closed_loop_rms(model, K, F)
    cost = float(w @ rms**2 + rho * v_rms**2)
    return PreviewLQ(K, F, rms, v_rms, cost)


def steady_covariance(M: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """The steady covariance sum_k M^k Q M^kT of a stable M, by doubling (Smith's method).

    Parameters
    ----------
    M : numpy.ndarray
        (n, n) a stable (Schur) matrix.
    Q : numpy.ndarray
        (n, n) symmetric positive semidefinite.

    Returns
    -------
    numpy.ndarray
        (n, n) the solution S of S = M S M^T + Q.

    Raises
    ------
    ArithmeticError
        If the series does not converge (M not stable) or the residual is not small.

    scipy's solver goes through the bilinear map to continuous time, which loses accuracy on
    the slow modes near z = 1 (the road's shaping state); doubling squares M instead, about
    log2(1 / (1 - rho(M))) times. The residual is checked.
    """
    S, Mk = Q.copy(), M.copy()
    for _ in range(200):
        dS = Mk @ S @ Mk.T
        S = S + dS
        Mk = Mk @ Mk
        if np.abs(dS).max() <= 1e-16 * np.abs(S).max():
            break
    else:
        raise ArithmeticError("the closed loop of the preview LQ is not stable (its covariance diverges)")
    res = S - M @ S @ M.T - Q
    if np.abs(res).max() > 1e-9 * np.abs(S).max():
        raise ArithmeticError(f"the closed loop's covariance was not found (residual {np.abs(res).max():.3g})")
    return S


def closed_loop_rms(model: PreviewModel, K: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, float]:
    """RMS of the costed outputs and of v at the samples under v_k = -K z_k - sum_j F_j xi_{k+j}.

    Parameters
    ----------
    model : PreviewModel
        From :func:`preview_model`.
    K : array_like
        (n,) feedback on the model's state (zeros: the open loop, e.g. the passive car).
    F : array_like
        (N,) preview gains (empty: no preview).

    Returns
    -------
    rms : numpy.ndarray
        (4,) RMS of a_w [m/s^2], x1 [m], kt x2 [N], S x5/eta [N].
    v_rms : float
        RMS of v [m*sqrt(Pa)].

    Raises
    ------
    ArithmeticError
        If the closed loop is not stable.
    """
    K, F = np.asarray(K, float).ravel(), np.asarray(F, float).ravel()
    A, B, G, C = model.A, model.B.ravel(), model.G.ravel(), model.C
    n, N = A.shape[0], F.size
    M = np.zeros((n + N, n + N))
    M[:n, :n] = A - np.outer(B, K)
    Ex = np.zeros(n + N)
    if N:
        M[:n, n:] = -np.outer(B, F)
        M[:n, n] += G
        for j in range(N - 1):
            M[n + j, n + j + 1] = 1.0
        Ex[n + N - 1] = 1.0  # the new sample enters the end of the register
    else:
        Ex[:n] = G
    Sig = steady_covariance(M, model.sigma2 * np.outer(Ex, Ex))
    Cz = np.hstack([C, np.zeros((C.shape[0], N))])
    Kv = np.concatenate([K, F])
    rms = np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Cz, Sig, Cz), 0.0))
    return rms, math.sqrt(max(float(Kv @ Sig @ Kv), 0.0))


def whole_samples(name: str, t: float, h: float, least: int) -> int:
    """The samples of h in a time t (a preview time, a delay).

    Parameters
    ----------
    name : str
        What to call t in the error.
    t, h : float
        The time and the sample period [s].
    least : int
        The smallest number allowed.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        If t is not a whole number >= ``least`` of h.
    """
    n = round(t / h) if math.isfinite(t) and t >= 0 else -1
    if n < least or abs(n * h - t) > 1e-9 * max(h, t):
        raise ValueError(f"{name} must be a whole number >= {least} of h = {h:g} s, got {t!r}")
    return n


def sigma_bounds(car: QuarterCar, zmax: float, tire_ratio: float, fmax: float) -> np.ndarray:
    """The 1 sigma bounds of x1 [m], kt x2 [N] and S x5/eta [N] of the 3 sigma bounds given.

    Parameters
    ----------
    car : QuarterCar
        For the static tire load.
    zmax, tire_ratio, fmax : float
        3 sigma bounds of the deflection [m], the tire load over the static load [-], the force [N].

    Returns
    -------
    numpy.ndarray
        (3,).

    Raises
    ------
    ValueError
        Naming a bound that is not finite and > 0.
    """
    b = [check_positive(name, v) for name, v in (("zmax", zmax), ("tire_ratio", tire_ratio), ("fmax", fmax))]
    return np.array([b[0], b[1] * car.static_tire_load, b[2]]) / 3.0


@dataclass(frozen=True, eq=False)
class PreviewBound:
    """The LQ preview optimum at given 3 sigma bounds, against the passive car.

    Attributes
    ----------
    tp : float
        Preview time [s] (N h).
    wk_rms, passive_wk_rms : float
        Wk-weighted body acceleration RMS of the optimum and of the passive car [m/s^2].
    ratio : float
        wk_rms / passive_wk_rms [-].
    constraint_ratios : numpy.ndarray
        (3,) 3 sigma of x1, kt x2, S x5/eta over their bounds [-] (<= 1 within the solver's
        tolerance).
    weights : numpy.ndarray
        (3,) the Lagrange multipliers of the three bounds [-].
    dual_gap : float
        The primal cost E[a_w^2] minus the dual value, over E[a_w^2] [-].
    lq : PreviewLQ
        The controller.
    """

    tp: float
    wk_rms: float
    passive_wk_rms: float
    ratio: float
    constraint_ratios: np.ndarray
    weights: np.ndarray
    dual_gap: float
    lq: PreviewLQ


def preview_bound(
    tp: float,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    road: RoadSpectrum = RoadSpectrum("C", 20.0),
    *,
    h: float = 1.0 / defaults.SENSOR_RATE,
    delay: float = 0.0,
    zmax: float = defaults.ZMAX,
    tire_ratio: float = 0.24,
    fmax: float = 2400.0,
    rho: float = 1e-8,
) -> PreviewBound:
    """The least Wk RMS any controller with a preview of tp can reach at these 3 sigma bounds.

    The full state (plant, road-shaping state, Wk filter) is fed back: a bound, not a design
    (docs/preview.md).

    Parameters
    ----------
    tp : float
        Preview time [s], a whole number >= 0 of h.
    car, actuator : QuarterCar, HydraulicActuator
        The plant (default the nominal car).
    road : RoadSpectrum
        The road (default ISO C at 20 m/s).
    h : float
        Controller period [s].
    delay : float
        Input delay [s] (the issue's bound has none: 0).
    zmax : float
        Bound of 3 sigma deflection [m].
    tire_ratio : float
        Bound of 3 sigma dynamic tire load over the static load [-].
    fmax : float
        Bound of 3 sigma actuator force [N].
    rho : float
        The regularising weight on v^2 [per (m*sqrt(Pa))^2].

    Returns
    -------
    PreviewBound

    Raises
    ------
    ValueError
        For a tp that is not a whole number >= 0 of h, or bounds that are not > 0.
    """
    n = whole_samples("tp", tp, h, 0)
    bounds = sigma_bounds(car, zmax, tire_ratio, fmax)
    model = preview_model(car, actuator, road, h, delay)

    def dual(s: np.ndarray) -> tuple[float, np.ndarray]:
        lam = np.exp(s)
        lq = preview_lq(model, np.concatenate([[1.0], lam / bounds**2]), n, rho)
        slack = (lq.rms[1:] / bounds) ** 2 - 1.0
        return -(lq.cost - float(lam.sum())), -(lam * slack)  # d/ds of -g

    best = so.minimize(
        dual,
        np.log(np.full(3, 0.1)),
        jac=True,
        method="L-BFGS-B",
        bounds=[(-30.0, 12.0)] * 3,
        options={"ftol": 1e-15, "gtol": 1e-12, "maxiter": 500},
    )
    lam = np.exp(best.x)
    lq = preview_lq(model, np.concatenate([[1.0], lam / bounds**2]), n, rho)
    passive = preview_model(car, actuator, road, h, 0.0, passive=True)
    p_rms, _ = closed_loop_rms(passive, np.zeros(passive.A.shape[0]), np.zeros(0))
    primal = float(lq.rms[0] ** 2)
    gap = (primal - (-best.fun)) / primal
    return PreviewBound(
        tp=n * h,
        wk_rms=float(lq.rms[0]),
        passive_wk_rms=float(p_rms[0]),
        ratio=float(lq.rms[0] / p_rms[0]),
        constraint_ratios=3.0 * lq.rms[1:] / (3.0 * bounds),
        weights=lam,
        dual_gap=gap,
        lq=lq,
    )
