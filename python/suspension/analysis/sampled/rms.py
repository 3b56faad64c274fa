"""RMS figures and the swept road-to-acceleration gain of the sampled-data loop (docs/sensors.md sec. 3).

* :func:`wk_state_space` -- a state-space realisation of ISO 2631-1 Wk (the four analog sections
  of :func:`..iso_spectra.wk_magnitude` in series);
* :func:`augmented_plant` -- the plant with the road velocity as shaped white noise
  (w = xi s/(s + 2 pi n_c v): exactly the road PSD of :class:`..iso_spectra.RoadSpectrum`) and the
  Wk states driven by the body acceleration (M29);
* :func:`sampled_rms` -- the time-averaged (cyclostationary) RMS of the outputs of
  :data:`SAMPLED_OUTPUTS` with the road and the sensor noise: the discrete Lyapunov equation of
  the loop at the samples, then the exact intersample covariance averaged over the period by
  Gauss-Legendre (its error estimated against twice the nodes) (M30);
* :func:`sampled_gain` -- for a road velocity e^{j w t}, the RMS of the steady-state body
  acceleration over time (the fundamental and all its aliases; M31).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
import scipy.linalg as sla

from ..estimator import Estimator, discretize
from ..iso_spectra import WK_CONSTANTS, RoadSpectrum
from ..model import LinearModel
from .loop import DiscreteLoop, loop_matrices

__all__ = [
    "SAMPLED_OUTPUTS",
    "wk_state_space",
    "augmented_plant",
    "SampledPlant",
    "sampled_rms",
    "sampled_gain",
    "SampledGain",
]

#: The outputs of :func:`sampled_rms`: Wk-weighted and plain body acceleration [m/s^2],
#: deflection x1 [m], dynamic tire load kt x2 [N], actuator force S x5 / eta [N].
SAMPLED_OUTPUTS = ("wk_acc", "acc", "deflection", "tire_load", "force")


def _section(num: list[float], den: list[float]) -> tuple[np.ndarray, ...]:
    """A second-order section num(s)/den(s) (den monic of degree 2) in controllable form."""
    num = [0.0] * (3 - len(num)) + list(num)
    a1, a0 = den[1] / den[0], den[2] / den[0]
    b2, b1, b0 = (c / den[0] for c in num)
    A = np.array([[0.0, 1.0], [-a0, -a1]])
    B = np.array([[0.0], [1.0]])
    C = np.array([[b0 - b2 * a0, b1 - b2 * a1]])
    return A, B, C, np.array([[b2]])


def wk_state_space() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """ISO 2631-1 Wk as dw/dt = Aw w + Bw a, a_w = Cw w + Dw a (8 states, Dw = 0).

    Returns
    -------
    Aw, Bw, Cw, Dw : numpy.ndarray
        (8, 8), (8, 1), (1, 8), (1, 1); |Cw (j w - Aw)^-1 Bw + Dw| = :func:`..iso_spectra.wk_magnitude`.
    """
    c = WK_CONSTANTS
    w1, w2, w3, w4, w5, w6 = (2 * math.pi * c[k] for k in ("f1", "f2", "f3", "f4", "f5", "f6"))
    sections = [
        _section([1.0, 0.0, 0.0], [1.0, w1 / c["q1"], w1**2]),  # high-pass
        _section([w2**2], [1.0, w2 / c["q2"], w2**2]),  # low-pass
        _section([w4**2 / w3, w4**2], [1.0, w4 / c["q4"], w4**2]),  # acceleration-velocity transition
        _section([1.0, w5 / c["q5"], w5**2], [1.0, w6 / c["q6"], w6**2]),  # upward step (gain (w5/w6)^2 w6^2/w5^2)
    ]
    A, B, C, D = sections[0]
    for As, Bs, Cs, Ds in sections[1:]:  # series: the next section's input is this output
        n, m = A.shape[0], As.shape[0]
        A = np.block([[A, np.zeros((n, m))], [Bs @ C, As]])
        B = np.vstack([B, Bs @ D])
        C = np.hstack([Ds @ C, Cs])
        D = Ds @ D
    return A, B, C, D


def augmented_plant(
    model: LinearModel, road: RoadSpectrum
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """The plant, the road-shaping state and the Wk states, driven by v and white xi (M29).

    Parameters
    ----------
    model : LinearModel
        The plant at one mass pair.
    road : RoadSpectrum
        The road: xi of intensity q = level/2, w = xi - wc r, dr/dt = -wc r + xi, wc = 2 pi n_c v.

    Returns
    -------
    Ac, Bc, Gc, Co : numpy.ndarray
        (nc, nc), (nc,), (nc,), (5, nc): dynamics, the v and xi columns and the rows of
        :data:`SAMPLED_OUTPUTS`; states [x1..x5, r (if n_c > 0), w_1..w_8].
    q : float
        The intensity of xi [(m/s)^2 s].
    """
    A, B, B1, C1 = model.A, model.B.ravel(), model.B1.ravel(), model.C1.ravel()
    Aw, Bw, Cw, _ = wk_state_space()
    wc = 2 * math.pi * road.cutoff * road.speed
    nr = 1 if wc > 0 else 0
    nc = 5 + nr + 8
    Ac = np.zeros((nc, nc))
    Ac[:5, :5] = A
    iw = 5 + nr
    if nr:
        Ac[:5, 5] = -wc * B1
        Ac[5, 5] = -wc
    Ac[iw:, iw:] = Aw
    Ac[iw:, :5] = Bw @ C1[None, :]
    Bc = np.zeros(nc)
    Bc[:5] = B
    Gc = np.zeros(nc)
    Gc[:5] = B1
    if nr:
        Gc[5] = 1.0
    kt = -A[3, 1] * model.mu
    s_eta = A[2, 4] * model.ms  # S / eta
    Co = np.zeros((len(SAMPLED_OUTPUTS), nc))
    Co[0, iw:] = Cw.ravel()
    Co[1, :5] = C1
    Co[2, 0] = 1.0
    Co[3, 1] = kt
    Co[4, 4] = s_eta
    return Ac, Bc, Gc, Co, road.level / 2.0


class SampledPlant:
    """The augmented plant of one mass point and road, discretised once for many gains and filters (M29-M30).

    Parameters
    ----------
    model : LinearModel
        The plant at one mass pair.
    road : RoadSpectrum
        The road.
    h : float
        Period [s].
    nodes : int
        Gauss-Legendre nodes over the period [-] (the error estimate uses twice as many).
    """

    def __init__(self, model: LinearModel, road: RoadSpectrum, h: float, nodes: int = 6) -> None:
        self.model, self.h = model, h
        self.Ac, self.Bc, self.Gc, self.Co, self.q = augmented_plant(model, road)
        Ph, Gm, self.Qd = discretize(self.Ac, self.Bc.reshape(-1, 1), h, self.Gc.reshape(-1, 1), self.q)
        self.zoh = (Ph, Gm)
        self.rules = [self._rule(nodes), self._rule(2 * nodes)]

    def _rule(self, nodes: int) -> list[tuple[float, np.ndarray, np.ndarray]]:
        """Per node: weight, Co [Phi(s) Gamma(s)] and the diagonal of Co Qd(s) Co^T."""
        xg, wg = np.polynomial.legendre.leggauss(nodes)
        out = []
        for x, w in zip(xg, wg):
            s = 0.5 * self.h * (x + 1.0)
            Ph, Gm, Qs = discretize(self.Ac, self.Bc.reshape(-1, 1), s, self.Gc.reshape(-1, 1), self.q)
            out.append((float(0.5 * w), self.Co @ np.hstack([Ph, Gm]), np.einsum("ij,jk,ik->i", self.Co, Qs, self.Co)))
        return out

    def rms(
        self, K: np.ndarray, estimator: Estimator | None, d: int, noise: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The figures of :func:`sampled_rms` for one gain and filter.

        Parameters
        ----------
        K : numpy.ndarray
            (5,) master gain.
        estimator : Estimator or None
            The filter, or None for the sampled full-state master.
        d : int
            Delay in samples.
        noise : numpy.ndarray, optional
            (p,) the sensors' true noise RMS (default: the estimator's sensors').

        Returns
        -------
        sigma, rel_error : numpy.ndarray
            As :func:`sampled_rms`.
        """
        Cp = Dp = None
        if estimator is not None:
            Cp, Dp = estimator.rows(self.model)
        loop = loop_matrices(K, self.Ac, self.Bc, self.h, d, estimator, Cp, Dp, zoh=self.zoh)
        if np.max(np.abs(np.linalg.eigvals(loop.M))) >= 1.0:
            inf = np.full(self.Co.shape[0], np.inf)
            return inf, np.zeros_like(inf)
        p = loop.En.shape[1]
        if noise is None:
            noise = np.asarray(estimator.sensors.noise, float) if estimator is not None else np.zeros(0)
        noise = np.asarray(noise, float).ravel()
        if noise.shape != (p,) or np.any(noise < 0) or not np.all(np.isfinite(noise)):
            raise ValueError(f"noise must be {p} finite RMS values >= 0 (one per sensor), got {noise!r}")
        R = np.diag(noise**2) if p else np.zeros((0, 0))
        W = loop.Ew @ self.Qd @ loop.Ew.T + loop.En @ R @ loop.En.T
        Sig = sla.solve_discrete_lyapunov(loop.M, 0.5 * (W + W.T))
        CT = _xv_covariance(loop, Sig, R)
        v1, v2 = (sum(w * (np.einsum("ij,jk,ik->i", T, CT, T) + q) for w, T, q in rule) for rule in self.rules)
        return np.sqrt(np.maximum(v2, 0.0)), np.abs(v1 - v2) / np.maximum(np.abs(v2), 1e-300)


def sampled_rms(
    K: np.ndarray,
    model: LinearModel,
    estimator: Estimator | None,
    d: int,
    h: float,
    road: RoadSpectrum,
    noise: np.ndarray | None = None,
    *,
    nodes: int = 6,
) -> tuple[np.ndarray, np.ndarray]:
    """Time-averaged stationary RMS of :data:`SAMPLED_OUTPUTS` of the sampled loop (M30).

    Parameters
    ----------
    K : numpy.ndarray
        (5,) master gain.
    model : LinearModel
        The plant at one mass pair.
    estimator : Estimator or None
        The (nominal) filter, or None for the sampled full-state master.
    d : int
        Delay in samples.
    h : float
        Period [s].
    road : RoadSpectrum
        The road (its exact PSD, low cut-off included).
    noise : numpy.ndarray, optional
        (p,) the sensors' true noise RMS (default: the estimator's sensors'); bias is not
        included (a constant offset, not a variance).
    nodes : int
        Gauss-Legendre nodes over the period [-].

    Returns
    -------
    sigma : numpy.ndarray
        (5,) RMS in SI units (the rule with 2 x nodes); inf when the loop is unstable.
    rel_error : numpy.ndarray
        (5,) |sigma^2(nodes) - sigma^2(2 nodes)| / sigma^2(2 nodes).

    Raises
    ------
    ValueError
        If ``noise`` does not have one RMS >= 0 per sensor.
    """
    return SampledPlant(model, road, h, nodes).rms(K, estimator, d, noise)


def _xv_covariance(loop: DiscreteLoop, Sig: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Covariance of (X_k, v_k) from that of S_k and the noise part of v_k."""
    nc, N = loop.nc, loop.M.shape[0]
    T = np.zeros((nc + 1, N))
    T[:nc, :nc] = np.eye(nc)
    T[nc] = loop.Mv
    CT = T @ Sig @ T.T
    if R.size:
        CT[nc, nc] += float(loop.mv_n @ R @ loop.mv_n)
    return CT


class SampledGain:
    """The gain of :func:`sampled_gain` of one loop, built once and evaluated at any frequencies.

    Parameters
    ----------
    K : numpy.ndarray
        (5,) master gain.
    model : LinearModel
        The plant at one mass pair.
    estimator : Estimator or None
        The filter, or None for the sampled full-state master.
    d : int
        Delay in samples.
    h : float
        Period [s].
    nodes : int
        Gauss-Legendre nodes over the period [-].
    """

    def __init__(
        self, K: np.ndarray, model: LinearModel, estimator: Estimator | None, d: int, h: float, nodes: int = 8
    ) -> None:
        A, B = model.A, model.B.ravel()
        self.A, self.B1, self.C1, self.h = A, model.B1.ravel(), model.C1.ravel(), h
        Cp = Dp = None
        if estimator is not None:
            Cp, Dp = estimator.rows(model)
        self.loop = loop_matrices(K, A, B, h, d, estimator, Cp, Dp)
        self.stable = bool(np.max(np.abs(np.linalg.eigvals(self.loop.M))) < 1.0)
        xg, wg = np.polynomial.legendre.leggauss(nodes)
        self.s, self.w = 0.5 * h * (xg + 1.0), 0.5 * wg
        pg = [discretize(A, B.reshape(-1, 1), s)[:2] for s in self.s]
        self.cPh = np.array([self.C1 @ P for P, _ in pg])  # (nodes, 5): C1 e^{A s}
        self.cGm = np.array([float(self.C1 @ G.ravel()) for _, G in pg])  # C1 Gamma(s)
        self.EB = np.array([sla.expm(A * s) @ self.B1 for s in self.s])  # e^{A s} B1
        self.eAhB = sla.expm(A * h) @ self.B1

    def __call__(self, f: npt.ArrayLike) -> np.ndarray:
        """The gain [1/s] at frequencies ``f`` [Hz] (inf for an unstable loop)."""
        f = np.atleast_1d(np.asarray(f, float))
        if not self.stable:
            return np.full(f.shape, np.inf)
        N = self.loop.M.shape[0]
        out = np.empty(f.shape)
        for i, fi in enumerate(f):
            w = 2 * math.pi * fi
            Ri = np.linalg.inv(1j * w * np.eye(5) - self.A)
            rhs = np.zeros(N, complex)
            rhs[:5] = Ri @ (np.exp(1j * w * self.h) * self.B1 - self.eAhB)
            S = np.linalg.solve(np.exp(1j * w * self.h) * np.eye(N) - self.loop.M, rhs)
            cR = self.C1 @ Ri
            zs = self.cPh @ S[:5] + self.cGm * (self.loop.Mv @ S) + np.exp(1j * w * self.s) * (cR @ self.B1)
            zs = zs - self.EB @ cR
            out[i] = math.sqrt(float(self.w @ np.abs(zs) ** 2))  # the weights sum to 1: the mean over the period
        return out


def sampled_gain(
    K: np.ndarray,
    model: LinearModel,
    estimator: Estimator | None,
    d: int,
    h: float,
    f: npt.ArrayLike,
    *,
    nodes: int = 8,
) -> np.ndarray:
    """RMS over time of the steady-state body acceleration for a road velocity e^{j 2 pi f t} (M31).

    The sampled loop answers a sinusoid with x(t_k + s) = e^{j w t_k} xi(s), xi h-periodic in s;
    the gain is sqrt((1/h) int_0^h |C1 xi(s)|^2 ds), the fundamental and every alias together.

    Parameters
    ----------
    K : numpy.ndarray
        (5,) master gain.
    model : LinearModel
        The plant at one mass pair.
    estimator : Estimator or None
        The filter, or None for the sampled full-state master.
    d : int
        Delay in samples.
    h : float
        Period [s].
    f : array_like
        Frequencies [Hz], > 0 and not at a pole of A.
    nodes : int
        Gauss-Legendre nodes over the period [-].

    Returns
    -------
    numpy.ndarray
        |body acceleration| / |road velocity| [1/s] per frequency (inf if the loop is unstable).
    """
    return SampledGain(K, model, estimator, d, h, nodes)(f)
