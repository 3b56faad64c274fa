"""Exact-delay responses of the linear loop to road velocity, with their gradients in K.

The loop is the seed's main linear structure (docs/model.md M7),
x' = A x + B K x(t - tau) + B1 w with w = dxr/dt, and the outputs of :data:`OUTPUTS`:

    Y(f) = C (j w I - A - B K e^{-j w tau})^{-1} B1,     w = 2 pi f    (no Pade)

* :class:`LoopModel`, :func:`loop_model`, :func:`loop_models` -- the matrices and output rows
  at one mass pair or over the mass box (also the passive car, no actuator);
* :func:`output_response` -- Y(f) and dY/dK by the modal form of A and Sherman-Morrison
  (no linear solve per frequency);
* :func:`rightmost_root_grad` -- the rightmost characteristic root and d Re(root) / dK;
* :func:`quadrature_rule` -- composite Gauss-Legendre panels in log f, with breakpoints at
  the lightly damped roots (the RMS integrals of :mod:`.comfort`).

Units: SI; K in m*sqrt(Pa) per state unit (v = K x), f in Hz, w in rad/s.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
import scipy.linalg as sla

from ..params import HydraulicActuator, QuarterCar, Uncertainty
from .model import linear_model
from .roots import characteristic_roots_dde, refine_root

__all__ = [
    "OUTPUTS",
    "UNITS",
    "LoopModel",
    "loop_model",
    "loop_models",
    "output_response",
    "rightmost_root_grad",
    "lightly_damped",
    "quadrature_rule",
]

#: The outputs, in the order of the rows of ``LoopModel.C``: Wk-weighted and unweighted body
#: acceleration [m/s^2], suspension deflection x1 [m], dynamic tire load kt x2 [N], actuator
#: force S x5 / eta [N] and load pressure x5 / eta [Pa].
OUTPUTS = ("wk_acc", "acc", "deflection", "tire_load", "force", "pressure")
#: The SI unit of each output of :data:`OUTPUTS`.
UNITS = {"wk_acc": "m/s^2", "acc": "m/s^2", "deflection": "m", "tire_load": "N", "force": "N", "pressure": "Pa"}


@dataclass(frozen=True, eq=False)
class LoopModel:
    """The 5-state linear quarter car at one mass pair, with the output rows of :data:`OUTPUTS`.

    Attributes
    ----------
    A : numpy.ndarray
        (5, 5) state matrix (docs/model.md M7) [1/s and mixed units].
    B : numpy.ndarray
        (5,) virtual-flow input column [0, 0, 0, 0, eta sigma] (zero for the passive car).
    B1 : numpy.ndarray
        (5,) road-velocity column [0, -1, 0, ct/mu, 0].
    C : numpy.ndarray
        (6, 5) output rows in the order of :data:`OUTPUTS` (SI units per state unit).
    ms, mu : float
        Sprung and unsprung mass [kg].
    static_load : float
        (ms + mu) g [N], the tire's static load.
    passive : bool
        True for the passive car (the actuator absent: x5 decoupled, no force).
    modal : tuple or None
        (eigenvalues, V, V^-1 B1, V^-1 B) of A, or None when V is too badly conditioned
        (then :func:`output_response` solves per frequency).
    """

    A: np.ndarray
    B: np.ndarray
    B1: np.ndarray
    C: np.ndarray
    ms: float
    mu: float
    static_load: float
    passive: bool = False
    modal: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        lam, V = np.linalg.eig(self.A)
        if np.linalg.cond(V) < 1e8:
            Vi = np.linalg.inv(V)
            object.__setattr__(self, "modal", (lam, V, Vi @ self.B1, Vi @ self.B))


def loop_model(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    ms: float | None = None,
    mu: float | None = None,
    *,
    passive: bool = False,
) -> LoopModel:
    """The loop matrices and output rows at masses ``ms``, ``mu`` (default: the car's).

    Parameters
    ----------
    car : QuarterCar
        The car (its ks, kt, cs, ct, g; its masses unless given).
    actuator : HydraulicActuator
        S, eta, alpha, beta, sigma.
    ms, mu : float, optional
        Sprung and unsprung mass [kg].
    passive : bool
        The passive car: the actuator is absent (no force on the masses, x5 decoupled with
        dx5/dt = -x5, B = 0, zero force and pressure rows).

    Returns
    -------
    LoopModel
        The same A, B, B1 as :func:`suspension.analysis.linear_model` (for the active car).
    """
    m = linear_model(car, actuator, ms, mu)
    A, B = m.A.copy(), m.B.ravel().copy()
    if passive:
        A[2, 4] = A[3, 4] = 0.0
        A[4, :] = [0.0, 0.0, 0.0, 0.0, -1.0]
        B[:] = 0.0
    C = np.zeros((len(OUTPUTS), 5))
    C[0] = C[1] = A[2]
    C[2, 0] = 1.0
    C[3, 1] = car.kt
    if not passive:
        C[4, 4] = actuator.area / actuator.eta
        C[5, 4] = 1.0 / actuator.eta
    return LoopModel(A, B, m.B1.ravel().copy(), C, m.ms, m.mu, (m.ms + m.mu) * car.g, passive)


def loop_models(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    *,
    grid: int = 0,
    passive: bool = False,
) -> list[LoopModel]:
    """Loop models at the four vertices of the mass box, or on a ``grid`` x ``grid`` mesh (grid >= 2).

    Parameters
    ----------
    car, actuator : QuarterCar, HydraulicActuator
        The nominal car and the actuator.
    uncertainty : Uncertainty
        The mass box [kg].
    grid : int
        0 or 1: the 4 vertices in the order of ``Uncertainty.vertices``; n >= 2: the n x n mesh
        (which contains the vertices), row-major in ms [-].
    passive : bool
        Passive cars (see :func:`loop_model`).

    Returns
    -------
    list of LoopModel
    """
    pts = uncertainty.grid(car, grid) if grid and grid >= 2 else uncertainty.vertices(car)
    return [loop_model(car, actuator, a, b, passive=passive) for a, b in pts]


def output_response(K: npt.ArrayLike, p: LoopModel, delay: float, f: npt.ArrayLike, *, grad: bool = False) -> Any:
    """Responses of the outputs to road velocity, Y(f) = C (j w I - A - B K e^{-j w tau})^{-1} B1.

    With R = (j w I - A)^{-1} (the modal form of A), the rank-one B K gives by
    Sherman-Morrison G = M^{-1} B = R B / (1 - e K R B) and H = M^{-1} B1 = R B1 + e G (K R B1),
    e = e^{-j w tau}: no linear solve per frequency. Batched solves when A has no usable modal form.

    Parameters
    ----------
    K : array_like
        Master gain (5,) [m*sqrt(Pa) per state unit].
    p : LoopModel
        The mass point.
    delay : float
        Input delay tau [s].
    f : array_like
        Frequencies [Hz], 1-D.
    grad : bool
        Also return dY/dK_i = e^{-j w tau} (C M^-1 B) (M^-1 B1)_i.

    Returns
    -------
    Y : numpy.ndarray
        (len(f), 6) complex responses, output unit per (m/s) of road velocity (Wk not applied).
    dY : numpy.ndarray
        (len(f), 6, 5) complex derivatives; only with ``grad`` (then a tuple (Y, dY) is returned).
    """
    K = np.asarray(K, float).ravel()
    w = 2 * math.pi * np.asarray(f, float)
    e = np.exp(-1j * w * delay)
    if p.modal is not None:
        lam, V, a, b = p.modal
        d = 1.0 / (1j * w[:, None] - lam[None, :])
        RB1 = (d * a[None]) @ V.T
        RB = (d * b[None]) @ V.T
        G = RB / (1.0 - e * (RB @ K))[:, None]
        H = RB1 + (e * (RB1 @ K))[:, None] * G
    else:  # pragma: no cover - the quarter car always has a modal form
        M = 1j * w[:, None, None] * np.eye(5)[None] - p.A[None] - np.outer(p.B, K)[None] * e[:, None, None]
        X = np.linalg.solve(M, np.broadcast_to(np.stack([p.B1, p.B], axis=1), (len(w), 5, 2)))
        H, G = X[:, :, 0], X[:, :, 1]
    Y = H @ p.C.T
    if not grad:
        return Y
    CG = G @ p.C.T
    return Y, (e[:, None, None] * CG[:, :, None]) * H[:, None, :]


def rightmost_root_grad(
    K: npt.ArrayLike,
    p: LoopModel,
    delay: float,
    *,
    N: int = 12,
    candidates: int = 4,
    grad: bool = True,
    collocation: Sequence[complex] | None = None,
) -> Any:
    """Rightmost characteristic root of the delayed loop (one collocation + Newton), and d Re / dK.

    The gradient is the first-order perturbation of the nonlinear eigenproblem
    Delta(l) v = 0, Delta(l) = l I - A - B K e^{-l tau}:
    dl/dK_i = e^{-l tau} (w^H B) v_i / (w^H (I + tau B K e^{-l tau}) v), with v, w its
    right and left null vectors. One collocation degree, no convergence loop (a search's
    figure; ``analysis.verify`` checks the final gain with one).

    Parameters
    ----------
    K : array_like
        Master gain (5,) [m*sqrt(Pa) per state unit].
    p : LoopModel
        The mass point.
    delay : float
        Input delay tau [s].
    N : int
        Collocation degree [-].
    candidates : int
        Rightmost collocation eigenvalues refined by Newton [-].
    grad : bool
        Also return the gradient.
    collocation : sequence of complex, optional
        The collocation eigenvalues [1/s] by decreasing real part, if the caller has them
        (``characteristic_roots_dde(A, B K, delay, N)``).

    Returns
    -------
    root : complex
        The root [1/s], Im >= 0.
    droot : numpy.ndarray
        (5,) d Re(root) / dK [1/s per gain unit]; only with ``grad`` (then a tuple is returned).
    """
    K = np.asarray(K, float).ravel()
    A1 = np.outer(p.B, K)
    ev = characteristic_roots_dde(p.A, A1, delay, N) if collocation is None else collocation
    best: complex | None = None
    for lam in ev[:candidates]:
        r, _ = refine_root(p.A, A1, delay, complex(lam))
        if best is None or r.real > best.real + 1e-12:
            best = r
    assert best is not None
    root = complex(best.real, abs(best.imag))
    if not grad:
        return root
    return root, _root_gradient(K, p, delay, root)


def _root_gradient(K: np.ndarray, p: LoopModel, delay: float, lam: complex) -> np.ndarray:
    e = np.exp(-lam * delay)
    A1 = np.outer(p.B, K)
    Dl = lam * np.eye(5) - p.A - A1 * e
    _, (d, _perm) = sla.matrix_balance(np.abs(p.A) + np.abs(A1), permute=False, separate=True)
    Db = Dl * d[None, :] / d[:, None]  # the null vectors of the balanced matrix are better conditioned
    U, _s, Vh = np.linalg.svd(Db)
    v = Vh[-1].conj() * d
    wl = U[:, -1] / d
    den = wl.conj() @ (v + delay * p.B * (K @ v) * e)
    return np.real(e * (wl.conj() @ p.B) * v / den)


def lightly_damped(roots: Sequence[complex], fmax: float) -> list[complex]:
    """The roots with |Re| < Im (damping ratio below 0.71) and Im below 2 pi fmax: the sharp resonances.

    Parameters
    ----------
    roots : sequence of complex
        Characteristic roots [1/s].
    fmax : float
        Upper end of the band [Hz].

    Returns
    -------
    list of complex
        Those roots (Im > 0).
    """
    return [r for r in roots if abs(r.real) < abs(r.imag) and 0 < r.imag < 2 * math.pi * fmax]


def quadrature_rule(
    roots: Sequence[complex] = (),
    *,
    fmin: float = 1e-3,
    fmax: float = 2e3,
    panels: int = 16,
    order: int = 6,
    split: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of a composite Gauss-Legendre rule for int_fmin^fmax g(f) df, in log f.

    ``panels`` log-uniform panels, plus breakpoints at w_d + k |Re lambda| (k = 0, +-1/2, +-1,
    +-2, +-4, +-8, in Hz) of every lightly damped root, so that each resonance is spread
    over several panels; ``split`` cuts every panel into that many (the finer rule of the
    error estimate).

    Parameters
    ----------
    roots : sequence of complex
        Lightly damped roots [1/s] (:func:`lightly_damped`).
    fmin, fmax : float
        The band [Hz], 0 < fmin < fmax.
    panels, order, split : int
        Base panels, nodes per panel and the subdivision of every panel [-].

    Returns
    -------
    f : numpy.ndarray
        Nodes [Hz].
    weights : numpy.ndarray
        Weights [Hz] (df = f d(log f) included).
    """
    lo, hi = math.log(fmin), math.log(fmax)
    bp = list(np.linspace(lo, hi, panels + 1))
    for lam in roots:
        wd, a = abs(lam.imag), abs(lam.real)
        if wd <= 0 or a >= wd:
            continue
        for k in (-8, -4, -2, -1, -0.5, 0.0, 0.5, 1, 2, 4, 8):
            fk = (wd + k * a) / (2 * math.pi)
            if fmin < fk < fmax:
                bp.append(math.log(fk))
    b = np.unique(np.round(np.array(bp), 12))
    if split > 1:
        steps = np.arange(split)[None] / split
        b = np.unique(np.concatenate([(b[:-1, None] + np.diff(b)[:, None] * steps).ravel(), b[-1:]]))
    x, wq = np.polynomial.legendre.leggauss(order)
    a0, b0 = b[:-1, None], b[1:, None]
    u = 0.5 * (a0 + b0) + 0.5 * (b0 - a0) * x[None]
    wu = 0.5 * (b0 - a0) * wq[None]
    f = np.exp(u).ravel()
    return f, wu.ravel() * f
