"""Stationary RMS figures of the delayed linear loop on ISO 8608 roads: the comfort objectives.

For each output o of :data:`~.response.OUTPUTS` and mass point,

    sigma_o^2 = int_fmin^fmax |W_o(f)|^2 |Y_o(f)|^2 S_w(f) df,

with Y_o the exact-delay response to road velocity (:func:`~.response.output_response`),
S_w the ISO 8608 road-velocity PSD (:class:`~.iso_spectra.RoadSpectrum`) and W_o = Wk
(ISO 2631-1) for ``wk_acc``, 1 otherwise. The integral is a composite Gauss-Legendre
rule in log f whose breakpoints follow the lightly damped roots of the delayed loop; its
error is estimated against the same rule with every panel halved (``error=True``).
:func:`evaluate` also returns the rightmost roots and the swept H-infinity peaks, and the
gradients in K of all of them (docs/tuning.md sec. 1-2).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .iso_spectra import RoadSpectrum, wk_magnitude
from .response import (
    OUTPUTS,
    LoopModel,
    lightly_damped,
    output_response,
    quadrature_rule,
    rightmost_root_grad,
)
from .roots import characteristic_roots_dde

__all__ = ["LoopFigures", "evaluate", "rms", "plant_rules"]


@dataclass(frozen=True, eq=False)
class LoopFigures:
    """The linear figures of one gain at several mass points and roads (:func:`evaluate`).

    Attributes
    ----------
    K : numpy.ndarray
        The gain (5,) [m*sqrt(Pa) per state unit].
    delay : float
        Input delay [s].
    roads : tuple of RoadSpectrum
        The roads, in the order of the first axis of ``sigma``.
    sigma : numpy.ndarray
        (roads, points, 6) stationary RMS of each output of :data:`OUTPUTS`, in its SI unit.
    dsigma : numpy.ndarray or None
        (roads, points, 6, 5) d sigma / dK (the exact derivative of the rule used).
    rel_error : numpy.ndarray
        (roads, points, 6) estimated relative error of sigma^2 [-] (the rule against the rule
        with every panel halved); nan unless requested.
    root : numpy.ndarray
        (points,) rightmost characteristic root per point [1/s].
    droot : numpy.ndarray or None
        (points, 5) d Re(root) / dK.
    hinf : numpy.ndarray
        (points,) swept peak of |body acceleration / road velocity| [1/s].
    hinf_freq : numpy.ndarray
        (points,) its frequency [Hz].
    dhinf : numpy.ndarray or None
        (points, 5) its gradient at the peak frequency (Danskin).
    nodes : int
        Largest number of quadrature nodes at one point [-].
    """

    K: np.ndarray
    delay: float
    roads: tuple[RoadSpectrum, ...]
    sigma: np.ndarray
    dsigma: np.ndarray | None
    rel_error: np.ndarray
    root: np.ndarray
    droot: np.ndarray | None
    hinf: np.ndarray
    hinf_freq: np.ndarray
    dhinf: np.ndarray | None
    nodes: int = 0

    def get(self, output: str, road: RoadSpectrum | None = None) -> np.ndarray:
        """RMS of one output per point.

        Parameters
        ----------
        output : str
            A name of :data:`OUTPUTS`.
        road : RoadSpectrum, optional
            One of ``roads`` (default: the first).

        Returns
        -------
        numpy.ndarray
            (points,) sigma in the output's SI unit.
        """
        j = 0 if road is None else self.roads.index(road)
        return self.sigma[j, :, OUTPUTS.index(output)]

    def grad(self, output: str, road: RoadSpectrum | None = None) -> np.ndarray:
        """d sigma / dK of one output per point.

        Parameters
        ----------
        output : str
            A name of :data:`OUTPUTS`.
        road : RoadSpectrum, optional
            One of ``roads`` (default: the first).

        Returns
        -------
        numpy.ndarray
            (points, 5), in the output's unit per gain unit.

        Raises
        ------
        ValueError
            If the figures were computed without gradients.
        """
        if self.dsigma is None:
            raise ValueError("these figures were computed with grad=False")
        j = 0 if road is None else self.roads.index(road)
        return self.dsigma[j, :, OUTPUTS.index(output)]


def _weights2(f: np.ndarray) -> np.ndarray:
    """|W_o(f)|^2 per output: Wk^2 for wk_acc, 1 otherwise."""
    W2 = np.ones((f.size, len(OUTPUTS)))
    W2[:, 0] = wk_magnitude(f) ** 2
    return W2


def _parabola_peak(ff: np.ndarray, a: np.ndarray, m: int) -> float | None:
    """The vertex (in log f) of the parabola through the 3 points around the maximum, or None."""
    if not 0 < m < ff.size - 1:
        return None
    x, y = np.log(ff[m - 1 : m + 2]), a[m - 1 : m + 2]
    den = (x[0] - x[1]) * (x[0] - x[2]) * (x[1] - x[2])
    ca = (x[2] * (y[1] - y[0]) + x[1] * (y[0] - y[2]) + x[0] * (y[2] - y[1])) / den
    cb = (x[2] ** 2 * (y[0] - y[1]) + x[1] ** 2 * (y[2] - y[0]) + x[0] ** 2 * (y[1] - y[2])) / den
    if ca >= 0:
        return None
    xv = -cb / (2 * ca)
    return math.exp(xv) if x[0] < xv < x[2] else None


def _hinf_peak(K: np.ndarray, p: LoopModel, delay: float, f: np.ndarray, a2: np.ndarray, grad: bool, points: int):
    """Peak of |acc / w| [1/s]: the largest node, a fine grid between its neighbours, then a parabola."""
    k = int(np.argmax(a2))
    fo = np.sort(f)
    kk = int(np.searchsorted(fo, f[k]))
    lo, hi = fo[max(kk - 1, 0)], fo[min(kk + 1, fo.size - 1)]
    ff = np.sort(np.concatenate([np.geomspace(lo, hi, points), [f[k]]]))
    out = output_response(K, p, delay, ff, grad=grad)
    Yf, dYf = out if grad else (out, None)
    a = np.abs(Yf[:, 1])
    m = int(np.argmax(a))
    fv = _parabola_peak(ff, a, m)
    if fv is not None:
        o3 = output_response(K, p, delay, np.array([fv]), grad=grad)
        Yv, dYv = o3 if grad else (o3, None)
        if abs(Yv[0, 1]) > a[m]:
            ff, Yf, dYf, a, m = np.array([fv]), Yv, dYv, np.abs(Yv[:, 1]), 0
    g = None if dYf is None else np.real(np.conj(Yf[m, 1]) * dYf[m, 1]) / max(a[m], 1e-300)
    return float(a[m]), float(ff[m]), g


def _rule(K: np.ndarray, p: LoopModel, delay: float, fmin: float, fmax: float, panels: int, order: int, N: int):
    """The root-adapted rule at one point, the lightly damped roots it follows, and the collocation."""
    ev = characteristic_roots_dde(p.A, np.outer(p.B, K), delay, N)
    light = lightly_damped(list(ev), fmax)
    return quadrature_rule(light, fmin=fmin, fmax=fmax, panels=panels, order=order), light, ev


def plant_rules(
    K: npt.ArrayLike,
    points: Sequence[LoopModel],
    delay: float = 0.005,
    *,
    fmin: float = 1e-3,
    fmax: float = 2e3,
    panels: int = 24,
    order: int = 4,
    N: int = 12,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """The root-adapted quadrature rule of each point at gain K (to freeze during an optimiser run).

    Parameters
    ----------
    K : array_like
        Master gain (5,) [m*sqrt(Pa) per state unit].
    points : sequence of LoopModel
        The mass points.
    delay : float
        Input delay [s].
    fmin, fmax : float
        Integration band [Hz].
    panels, order, N : int
        Base panels, nodes per panel, collocation degree of the roots [-].

    Returns
    -------
    list of (numpy.ndarray, numpy.ndarray)
        Per point, the nodes [Hz] and weights [Hz] (:func:`~.response.quadrature_rule`).
    """
    K = np.asarray(K, float).ravel()
    return [_rule(K, p, delay, fmin, fmax, panels, order, N)[0] for p in points]


def _point(K, p, delay, roads, grad, error, rule, opts):
    """sigma^2, its gradient and error, the root and the H-infinity peak at one mass point."""
    fmin, fmax, panels, order, N, hinf_points = opts
    (f, wq), light, ev = _rule(K, p, delay, fmin, fmax, panels, order, N)
    if rule is not None:
        f, wq = rule
    root_out = rightmost_root_grad(K, p, delay, N=N, grad=grad, collocation=ev)
    root, droot = root_out if grad else (root_out, None)
    out = output_response(K, p, delay, f, grad=grad)
    Y, dY = out if grad else (out, None)
    W2 = _weights2(f)
    A2 = np.abs(Y) ** 2 * W2
    psd = np.stack([rd.velocity_psd(f) for rd in roads])  # (R, nf)
    sig2 = (psd * wq[None]) @ A2  # (R, 6)
    dsig2 = None
    if dY is not None:
        dA2 = W2[:, :, None] * 2 * np.real(np.conj(Y)[:, :, None] * dY)
        dsig2 = np.einsum("rf,fok->rok", psd * wq[None], dA2)
    err = np.full(sig2.shape, np.nan)
    if error:
        f2, wq2 = quadrature_rule(light, fmin=fmin, fmax=fmax, panels=panels, order=order, split=2)
        A22 = np.abs(output_response(K, p, delay, f2)) ** 2 * _weights2(f2)
        fine = (np.stack([rd.velocity_psd(f2) for rd in roads]) * wq2[None]) @ A22
        err = np.abs(sig2 - fine) / np.maximum(fine, 1e-300)
    h, hf, dh = _hinf_peak(K, p, delay, f, np.abs(Y[:, 1]), grad, hinf_points)
    return sig2, dsig2, err, root, droot, h, hf, dh, f.size


def evaluate(
    K: npt.ArrayLike,
    points: Sequence[LoopModel],
    roads: Sequence[RoadSpectrum],
    delay: float = 0.005,
    *,
    grad: bool = True,
    error: bool = False,
    fmin: float = 1e-3,
    fmax: float = 2e3,
    panels: int = 12,
    order: int = 4,
    N: int = 12,
    hinf_points: int = 48,
    rules: Sequence[tuple[np.ndarray, np.ndarray]] | None = None,
) -> LoopFigures:
    """RMS figures on several roads, rightmost roots and swept H-infinity peaks of the delayed loop.

    The responses are computed once per point and reused for every road.

    Parameters
    ----------
    K : array_like
        Master gain (5,) [m*sqrt(Pa) per state unit].
    points : sequence of LoopModel
        The mass points (:func:`~.response.loop_models`).
    roads : sequence of RoadSpectrum
        At least one road.
    delay : float
        Input delay tau [s].
    grad : bool
        Also the gradients in K of sigma, of Re(rightmost root) and of the H-infinity peak.
    error : bool
        Also evaluate the rule with every panel halved and report the relative difference of sigma^2.
    fmin, fmax : float
        Integration band [Hz]. The integrand vanishes like f^2 below n_c v and decays at least
        like f^-2 above the wheel-hop mode (the tire load's tail, kt^2 S_w / (2 pi f)^2, is the slowest).
    panels, order : int
        Base log-uniform panels and Gauss-Legendre nodes per panel [-].
    N : int
        Chebyshev collocation degree of the characteristic roots [-].
    hinf_points : int
        Points of the fine grid around the largest node for the H-infinity peak [-].
    rules : sequence of (nodes, weights), optional
        A rule per point (:func:`plant_rules`, e.g. frozen during an optimiser run so that the
        figures are smooth in K); default: adapted to the roots at K.

    Returns
    -------
    LoopFigures

    Raises
    ------
    ValueError
        Without roads, or with a rule list of the wrong length.
    """
    K = np.asarray(K, float).ravel()
    roads = tuple(roads)
    if not roads:
        raise ValueError("evaluate needs at least one road")
    if rules is not None and len(rules) != len(points):
        raise ValueError(f"rules has {len(rules)} entries for {len(points)} points")
    opts = (fmin, fmax, panels, order, N, hinf_points)
    res = [
        _point(K, p, delay, roads, grad, error, None if rules is None else rules[i], opts) for i, p in enumerate(points)
    ]
    sig2 = np.stack([r[0] for r in res], axis=1)  # (R, P, 6)
    sig = np.sqrt(np.maximum(sig2, 0.0))
    dsig = None
    if grad:
        dsig2 = np.stack([r[1] for r in res], axis=1)
        dsig = dsig2 / (2 * np.maximum(sig, 1e-300)[..., None])
    return LoopFigures(
        K=K,
        delay=float(delay),
        roads=roads,
        sigma=sig,
        dsigma=dsig,
        rel_error=np.stack([r[2] for r in res], axis=1),
        root=np.array([r[3] for r in res], complex),
        droot=np.array([r[4] for r in res]) if grad else None,
        hinf=np.array([r[5] for r in res]),
        hinf_freq=np.array([r[6] for r in res]),
        dhinf=np.array([r[7] for r in res]) if grad else None,
        nodes=max(r[8] for r in res),
    )


def rms(
    K: npt.ArrayLike,
    points: Sequence[LoopModel],
    road: RoadSpectrum,
    delay: float = 0.005,
    *,
    error: bool = True,
    panels: int = 16,
    order: int = 6,
    **kwargs: Any,
) -> LoopFigures:
    """The reported figures on one road: the finer adaptive rule (16 x 6) with its error estimate.

    Parameters
    ----------
    K : array_like
        Master gain (5,) [m*sqrt(Pa) per state unit] (zeros for the passive car).
    points : sequence of LoopModel
        The mass points.
    road : RoadSpectrum
        The road.
    delay : float
        Input delay [s].
    error : bool
        Estimate the quadrature error.
    panels, order : int
        The rule [-].
    **kwargs
        To :func:`evaluate` (``grad`` defaults to False here).

    Returns
    -------
    LoopFigures
    """
    grad = bool(kwargs.pop("grad", False))
    return evaluate(K, points, [road], delay, grad=grad, error=error, panels=panels, order=order, **kwargs)
