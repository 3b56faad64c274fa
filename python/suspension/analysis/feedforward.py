"""The road-preview feedforward of a fixed feedback gain: the best F for a given K (docs/preview.md sec. 2, 4).

With the feedback fixed (for instance the comfort design's u = K x, certified on its own: a
feedforward does not change the loop's stability), the master v_k = -K_z z_k - sum_j F_j xi_{k+j}
on the sampled model of :func:`.preview.preview_model` has outputs that are linear in the road's
white noise with coefficients affine in F. A sample entering the preview register at time 0
reaches slot 0 at N - 1 and the plant then; in between it acts only through F. With
Phi_m = A_cl^m B,

    x_t = -sum_{j = N-t}^{N-1} Phi_{t-N+j} F_j   (t <= N - 1),   x_N = (same sum) + G,

and after N the response decays through A_cl: its energy is x_N^T W x_N with W the
observability Gramian of A_cl and the output row. So every E[c^2] is sigma^2 |a_c + H_c F|^2,
and the least E[a_w^2] at the 3 sigma bounds is a convex quadratically constrained problem in F
(cvxpy with Clarabel). Its figures are checked against the Lyapunov equation of the whole
closed loop (:func:`.preview.closed_loop_rms`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import defaults
from ..params import HydraulicActuator, QuarterCar
from .iso_spectra import RoadSpectrum
from .preview import PreviewModel, closed_loop_rms, preview_model, sigma_bounds, steady_covariance, whole_samples

__all__ = ["KNOTS", "PreviewFeedforward", "feedforward_rows", "hat_basis", "preview_feedforward"]

#: Default knot spacing of the preview gains [s] (docs/preview.md sec. 4): within 2.5 % of the
#: free gains' linear Wk at tp = 0.2 s, and the best of 5, 10 and 20 ms with preview noise.
KNOTS = 0.02


def hat_basis(n: int, step: int) -> np.ndarray:
    """(n, m) piecewise-linear hat functions on 0..n-1 with knots every ``step`` samples (and at n - 1).

    Parameters
    ----------
    n : int
        Taps [-].
    step : int
        Knot spacing [samples], >= 1.

    Returns
    -------
    numpy.ndarray
        Column i is 1 at knot i, falling linearly to 0 at its neighbours.
    """
    knots = np.unique(np.r_[np.arange(0, n, step), n - 1])
    j = np.arange(n)
    return np.column_stack([np.interp(j, knots, np.eye(knots.size)[i]) for i in range(knots.size)])


def _gain_on_model(model: PreviewModel, K: Any) -> np.ndarray:
    """The model's feedback K_z (v = -K_z z) of a master u = K x on the five plant states."""
    K = np.asarray(K, float).ravel()
    if K.shape != (5,) or not np.all(np.isfinite(K)):
        raise ValueError(f"K must be 5 finite numbers, got {K!r}")
    Kz = np.zeros(model.A.shape[0])
    Kz[:5] = -K
    return Kz


def feedforward_rows(model: PreviewModel, Kz: np.ndarray, n_preview: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Each output's response to one register sample as a_c + H_c F (outputs of the model, then v).

    Parameters
    ----------
    model : PreviewModel
        The sampled model.
    Kz : numpy.ndarray
        (n,) feedback on the model's state, v = -Kz z - F p.
    n_preview : int
        N >= 1.

    Returns
    -------
    a, H : list of numpy.ndarray
        Per output (a_w, x1, kt x2, S x5/eta, then v): the vector a_c and the matrix H_c with
        E[c^2] = sigma^2 |a_c + H_c F|^2.

    Raises
    ------
    ArithmeticError
        If A - B Kz is not stable.
    """
    A, B, G, C = model.A, model.B.ravel(), model.G.ravel(), model.C
    n, N = A.shape[0], n_preview
    Acl = A - np.outer(B, Kz)
    Phi = np.empty((N, n))
    Phi[0] = B
    for m in range(1, N):
        Phi[m] = Acl @ Phi[m - 1]
    X = np.zeros((N + 1, n, N))  # x_t = X[t] F (+ G at t = N)
    for t in range(1, N + 1):
        j = np.arange(N - t, N)
        X[t][:, j] = -Phi[t - N + j].T
    rows = np.vstack([C, -Kz[None, :]])  # v_t = -Kz x_t - F_{N-1-t}, t < N
    a, H = [], []
    for i, r in enumerate(rows):
        W = steady_covariance(Acl.T, np.outer(r, r))  # sum_t (r x_t)^2 from x_N on
        w, V = np.linalg.eigh((W + W.T) / 2)
        L = (V * np.sqrt(np.clip(w, 0.0, None))).T
        Hi = np.vstack([r @ X[:N], L @ X[N]])  # (N + n, N)
        ai = np.concatenate([np.zeros(N), L @ G])
        if i == len(rows) - 1:  # v also carries the feedforward itself
            Hi[np.arange(N), N - 1 - np.arange(N)] -= 1.0
        a.append(ai)
        H.append(Hi)
    return a, H


@dataclass(frozen=True, eq=False)
class PreviewFeedforward:
    """The preview gains of a fixed feedback at the 3 sigma bounds, and its linear figures.

    Attributes
    ----------
    tp : float
        Preview time [s].
    F : numpy.ndarray
        (N,) gains on the previewed white samples xi_k .. xi_{k+N-1} [m*sqrt(Pa) per m/s].
    rms : numpy.ndarray
        (4,) RMS of a_w [m/s^2], x1 [m], kt x2 [N], S x5/eta [N] (Lyapunov of the whole loop).
    feedback_rms : numpy.ndarray
        The same without the feedforward (F = 0).
    ratio, feedback_ratio : float
        Wk RMS over the passive car's, with and without the feedforward [-].
    constraint_ratios : numpy.ndarray
        (3,) 3 sigma of x1, kt x2, S x5/eta over their bounds [-].
    status : str
        The solver's status.
    """

    tp: float
    F: np.ndarray
    rms: np.ndarray
    feedback_rms: np.ndarray
    ratio: float
    feedback_ratio: float
    constraint_ratios: np.ndarray
    status: str


def preview_feedforward(
    K: Any,
    tp: float,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    road: RoadSpectrum = RoadSpectrum("C", 20.0),
    *,
    h: float = 1.0 / defaults.SENSOR_RATE,
    delay: float = defaults.DELAY,
    zmax: float = defaults.ZMAX,
    tire_ratio: float = 0.24,
    fmax: float = 2400.0,
    knots: float | None = KNOTS,
) -> PreviewFeedforward:
    """The preview gains that minimise the Wk RMS of the loop of a fixed K at the 3 sigma bounds.

    Parameters
    ----------
    K : array_like or MasterDesign
        The master gain on x1..x5 [m*sqrt(Pa) per state unit] (a design's ``K``).
    tp : float
        Preview time [s], a whole number >= 1 of h.
    car, actuator, road : QuarterCar, HydraulicActuator, RoadSpectrum
        The plant and the road (default the nominal car on ISO C at 20 m/s).
    h : float
        Controller period [s].
    delay : float
        Input delay [s] (default 5 ms).
    zmax, tire_ratio, fmax : float
        Bounds of 3 sigma deflection [m], tire load over the static load [-], force [N].
    knots : float, optional
        F piecewise linear in j with knots this far apart [s] (a whole number of h; the last knot
        at the window's end): a smooth F is a low-pass filter of the previewed road, which the
        slave can follow and which does not amplify the preview's height noise (docs/preview.md
        sec. 4; default :data:`KNOTS`). None: every tap free, the linear optimum, which leans
        on the slave tracking a demand at the controller's Nyquist frequency and so fails in
        the nonlinear loop.

    Returns
    -------
    PreviewFeedforward

    Raises
    ------
    ValueError
        For a bad K, tp or bound; ``ArithmeticError`` if the loop of K is not stable on the
        sampled model; ``RuntimeError`` if the solver fails.
    """
    import cvxpy as cp

    K = getattr(K, "K", K)
    n = whole_samples("tp", tp, h, 1)
    bounds = sigma_bounds(car, zmax, tire_ratio, fmax)
    model = preview_model(car, actuator, road, h, delay)
    Kz = _gain_on_model(model, K)
    base, _ = closed_loop_rms(model, Kz, np.zeros(0))
    a, H = feedforward_rows(model, Kz, n)
    # each row scaled so that the objective and the constraints are O(1) for Clarabel
    sig = math.sqrt(model.sigma2)
    basis = np.eye(n) if knots is None else hat_basis(n, whole_samples("knots", knots, h, 1))
    c = cp.Variable(basis.shape[1])
    F = basis @ c
    cons = [cp.sum_squares((sig / bounds[i]) * (a[i + 1] + H[i + 1] @ F)) <= 1.0 for i in range(3)]
    prob = cp.Problem(cp.Minimize(cp.sum_squares((sig / base[0]) * (a[0] + H[0] @ F))), cons)
    prob.solve(solver=cp.CLARABEL)
    if c.value is None or prob.status not in ("optimal", "optimal_inaccurate"):
        raise RuntimeError(f"the preview feedforward's problem was not solved (status {prob.status})")
    Fv = basis @ np.asarray(c.value, float)
    rms, _ = closed_loop_rms(model, Kz, Fv)
    passive = preview_model(car, actuator, road, h, 0.0, passive=True)
    p_rms, _ = closed_loop_rms(passive, np.zeros(passive.A.shape[0]), np.zeros(0))
    return PreviewFeedforward(
        tp=n * h,
        F=Fv,
        rms=rms,
        feedback_rms=base,
        ratio=float(rms[0] / p_rms[0]),
        feedback_ratio=float(base[0] / p_rms[0]),
        constraint_ratios=rms[1:] / bounds,
        status=str(prob.status),
    )
