"""The sampled master model and its steady-state Kalman filter at the controller rate (docs/sensors.md).

* :func:`discretize` -- exact zero-order-hold discretisation x_{k+1} = Ad x_k + Bd v_k + zeta_k of
  dx/dt = A x + B v + G xi, with the covariance Qd of zeta for a white xi of intensity q
  (Van Loan's block exponential, M23-M24);
* :func:`check_detectable` -- the PBH test of (A, C_y), with a decay margin; the error names the
  unobservable mode and its direction in state terms;
* :func:`kalman_estimator` -- the steady-state filter of the nominal model: the road velocity is
  its process noise (the ISO 8608 level as white noise), the sensor noises its measurement
  noise; the a-priori covariance from ``scipy.linalg.solve_discrete_are`` (M25-M27).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg as sla

from ..params import HydraulicActuator, QuarterCar
from ..sensors import Sensors
from ..validation import check_nonnegative
from .iso_spectra import RoadSpectrum
from .model import LinearModel, linear_model

__all__ = ["Estimator", "discretize", "check_detectable", "kalman_estimator", "STATE_NAMES", "STATE_SCALE"]

#: The states of the linear master model, for messages.
STATE_NAMES = ("x1 (deflection)", "x2 (tire deflection)", "x3 (body velocity)", "x4 (wheel velocity)", "x5 (eta P_L)")
#: Typical magnitudes of x1..x5 [m, m, m/s, m/s, eta Pa] on an ISO C road: the units in which
#: the detectability test and its message compare the states.
STATE_SCALE = np.array([1e-2, 1e-3, 0.1, 0.3, 1e-7 * 1e5])


def discretize(
    A: np.ndarray, B: np.ndarray, h: float, G: np.ndarray | None = None, q: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of dx/dt = A x + B v + G xi over one period h (M23-M24).

    Parameters
    ----------
    A : numpy.ndarray
        (n, n) state matrix.
    B : numpy.ndarray
        (n, m) input held over the period.
    h : float
        Period [s], > 0.
    G : numpy.ndarray, optional
        (n, r) columns of the white noise xi (default: none, Qd = 0).
    q : float
        Intensity of xi: E xi(t) xi(s)^T = q I delta(t - s) [unit^2 s]; one-sided PSD 2 q.

    Returns
    -------
    Ad, Bd, Qd : numpy.ndarray
        e^{A h}, int_0^h e^{A s} ds B, int_0^h e^{A s} G q G^T e^{A^T s} ds.
    """
    n = A.shape[0]
    B = np.asarray(B, float).reshape(n, -1)
    m = B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = sla.expm(M * h)
    Ad, Bd = E[:n, :n], E[:n, n:]
    Qd = np.zeros((n, n))
    if G is not None and q > 0:
        G = np.asarray(G, float).reshape(n, -1)
        V = np.zeros((2 * n, 2 * n))  # Van Loan (1978): [[-A, G q G^T], [0, A^T]]
        V[:n, :n], V[:n, n:], V[n:, n:] = -A, q * G @ G.T, A.T
        F = sla.expm(V * h)
        Qd = F[n:, n:].T @ F[:n, n:]
        Qd = 0.5 * (Qd + Qd.T)
    return Ad, Bd, Qd


def _describe_mode(lam: complex, v: np.ndarray) -> str:
    """The mode's frequency and damping and its direction in the scaled states, largest first."""
    w = abs(lam)
    vs = v / STATE_SCALE
    vs = vs / np.linalg.norm(vs)
    k = int(np.argmax(np.abs(vs)))
    vs = vs * np.exp(-1j * np.angle(vs[k]))  # real-leading phase
    parts = [f"{STATE_NAMES[i]}: {abs(vs[i]):.3f}" for i in np.argsort(-np.abs(vs)) if abs(vs[i]) > 1e-3]
    return (
        f"mode s = {lam.real:.4g}{lam.imag:+.4g}j 1/s ({w / (2 * math.pi):.3g} Hz, decay {-lam.real:.3g} 1/s), "
        f"direction (|v_i| / typical size of x_i) {', '.join(parts)}"
    )


def check_detectable(A: np.ndarray, C: np.ndarray, signals: tuple[str, ...] = (), min_decay: float = 1.0) -> None:
    """PBH test: every mode of A that the rows C do not see must decay faster than ``min_decay``.

    A of this plant is Hurwitz (its slowest mode, the tire-and-oil-lock pair at 1.52 Hz, decays at
    0.014 1/s), so strict detectability always holds; a filter that leaves a mode unobserved
    would still take ~1/decay seconds to forget its initial error. The test therefore asks for a
    margin: a mode s with C v = 0 (v its eigenvector, in the states' typical units
    :data:`STATE_SCALE`, relative tolerance 1e-8) must have Re(s) < -min_decay.

    Parameters
    ----------
    A : numpy.ndarray
        (5, 5) continuous state matrix.
    C : numpy.ndarray
        (p, 5) measurement rows.
    signals : tuple of str
        The signal names of the rows (for the message).
    min_decay : float
        Smallest decay rate [1/s] accepted for an unobserved mode, >= 0.

    Raises
    ------
    ValueError
        Naming the sensor set, the unobservable mode and its direction in x1..x5.
    """
    lam, V = np.linalg.eig(A)
    Cs = C * STATE_SCALE  # the rows acting on scaled states
    norms = np.linalg.norm(Cs, axis=1)
    Cs = Cs[norms > 0] / norms[norms > 0, None]
    bad = []
    for i in np.argsort(-lam.real):
        if lam[i].imag < 0 or lam[i].real < -min_decay:
            continue
        vs = V[:, i] / STATE_SCALE
        vs = vs / np.linalg.norm(vs)
        if Cs.shape[0] == 0 or np.linalg.norm(Cs @ vs) < 1e-8:
            bad.append(_describe_mode(complex(lam[i]), V[:, i]))
    if bad:
        raise ValueError(
            f"the state is not detectable from the sensors {list(signals)} (decay margin {min_decay:g} 1/s): "
            "unobservable " + "; ".join(bad)
        )


@dataclass(frozen=True, eq=False)
class Estimator:
    """A steady-state Kalman filter of the linear master model at the controller rate (M25-M27).

    Each sample k: x_pred = Ad x_hat_{k-1} + Bd v_{k-1};
    x_hat_k = x_pred + L (y_k - C x_pred - D v_{k-1}).

    Attributes
    ----------
    sensors : Sensors
        The sensor set (its rate is the filter's).
    model : LinearModel
        The (nominal) model the filter was designed on.
    actuator : HydraulicActuator
        The actuator of the model (eta, Ps of the measurement rows).
    Ad, Bd, Qd : numpy.ndarray
        (5, 5), (5, 1), (5, 5): the ZOH model at the period and the road's process-noise covariance.
    C, D : numpy.ndarray
        (p, 5), (p, 1) measurement rows (``Sensors.matrices``).
    R : numpy.ndarray
        (p, p) measurement-noise covariance the filter assumes [signal units^2].
    L : numpy.ndarray
        (5, p) filter (measurement-update) gain.
    P : numpy.ndarray
        (5, 5) steady-state a-priori error covariance.
    q : float
        Road-velocity intensity the filter assumes [(m/s)^2 s].
    input_noise : float
        Intensity of the white noise the filter assumes on v [(m*sqrt(Pa))^2 s].
    decay : float
        The decay rate alpha [1/s] the filter guarantees its error (M37): every pole of
        :attr:`poles` has modulus <= exp(-alpha h). With alpha > 0, P is the Riccati
        solution of the scaled model, not the error covariance of the filter.
    """

    sensors: Sensors
    model: LinearModel
    actuator: HydraulicActuator
    Ad: np.ndarray
    Bd: np.ndarray
    Qd: np.ndarray
    C: np.ndarray
    D: np.ndarray
    R: np.ndarray
    L: np.ndarray
    P: np.ndarray
    q: float
    input_noise: float = 0.0
    decay: float = 0.0

    @property
    def period(self) -> float:
        """The sampling period [s]."""
        return self.sensors.period

    def with_decay(self, decay: float) -> Estimator:
        """The same filter at another decay margin alpha [1/s] (M37): only the Riccati equation is solved again.

        Parameters
        ----------
        decay : float
            Finite and >= 0.

        Returns
        -------
        Estimator

        Raises
        ------
        ValueError
            For a bad ``decay``, or one the sensors cannot give (the scaled model is not detectable).
        """
        decay = check_nonnegative("decay", decay)
        try:
            L, P = _gain(self.Ad, self.Qd, self.C, self.R, decay, self.period)
        except (np.linalg.LinAlgError, ValueError) as e:
            raise ValueError(f"decay = {decay!r} 1/s: the filter's Riccati equation has no solution ({e})") from None
        return replace(self, L=L, P=P, decay=float(decay))

    def rows(self, model: LinearModel) -> tuple[np.ndarray, np.ndarray]:
        """The measurement rows C_y, D_y of the sensors on another plant (e.g. a vertex).

        Parameters
        ----------
        model : LinearModel
            The plant at some masses (same car and actuator).

        Returns
        -------
        C_y, D_y : numpy.ndarray
            (p, 5), (p, 1).
        """
        return self.sensors.matrices(model, self.actuator)

    @property
    def poles(self) -> np.ndarray:
        """Eigenvalues of the error recursion e_{k+1} = Ad (I - L C) e_k (a-priori error) [-]."""
        return np.linalg.eigvals(self.Ad @ (np.eye(self.Ad.shape[0]) - self.L @ self.C))

    @property
    def Pf(self) -> np.ndarray:
        """(5, 5) steady-state filtered (a-posteriori) error covariance (I - L C) P."""
        return (np.eye(self.P.shape[0]) - self.L @ self.C) @ self.P


def kalman_estimator(
    sensors: Sensors = Sensors(),
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    road: RoadSpectrum = RoadSpectrum(),
    *,
    q_scale: float = 1.0,
    r_scale: float = 1.0,
    input_noise: float = 0.0,
    min_decay: float = 1.0,
    decay: float = 0.0,
) -> Estimator:
    """The steady-state Kalman filter of the nominal linear model at ``sensors.rate`` (M25-M27).

    The process noise is the road velocity w = dxr/dt through B1, modelled as white with the
    flat ISO 8608 level of ``road`` (intensity q = level / 2, the low cut-off ignored); the
    measurement noise is white at the samples with covariance diag(noise^2).

    Parameters
    ----------
    sensors : Sensors
        Signals, noise RMS and rate; every noise must be > 0.
    car, actuator : QuarterCar, HydraulicActuator
        The nominal plant (its masses).
    road : RoadSpectrum
        The road whose level sets the process noise.
    q_scale, r_scale : float
        Factors on the assumed road intensity and on R (tuning weights), > 0.
    input_noise : float
        Intensity [(m*sqrt(Pa))^2 s] of a white noise the filter assumes on the held v (the
        slave's tracking error and the model's error in the flow), >= 0: it excites the
        pressure state, which the road alone barely does (docs/sensors.md sec. 2).
    min_decay : float
        Decay margin of the detectability test [1/s] (:func:`check_detectable`).
    decay : float
        Guaranteed decay rate alpha of the estimation error [1/s], >= 0 (M37): the Riccati
        equation is solved for Ad e^{alpha h}, Qd e^{2 alpha h}, so that every pole of the
        error recursion lies inside |z| = e^{-alpha h}. 0 gives the plain Kalman filter, whose
        slowest error mode (the actuator's leakage, about 0.0035 1/s) the nonlinear loop
        turns into a drift to the stops on a flat road (docs/sensors.md sec. 9). A mode the
        sensors do not see cannot be made faster: the detectability test uses the larger of
        ``min_decay`` and ``decay``. ``RigController.from_design`` and ``verify_sampled``
        choose alpha over the mass box (``analysis.box_filter``).

    Returns
    -------
    Estimator

    Raises
    ------
    ValueError
        If a sensor's noise is 0, a scale is not > 0, or the state is not detectable from the
        sensors (the message names the unobservable mode and direction).
    """
    for name, v in (("q_scale", q_scale), ("r_scale", r_scale)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    if not (math.isfinite(input_noise) and input_noise >= 0):
        raise ValueError(f"input_noise must be finite and >= 0, got {input_noise!r}")
    decay = check_nonnegative("decay", decay)
    for s, v in zip(sensors.signals, sensors.noise):
        if v == 0:
            raise ValueError(f"Sensors.noise[{s!r}] is 0: the Kalman filter needs every noise > 0 (R > 0)")
    model = linear_model(car, actuator)
    C, D = sensors.matrices(model, actuator)
    check_detectable(model.A, C, sensors.signals, max(min_decay, float(decay)))
    q = q_scale * road.level / 2.0
    G = np.hstack([model.B1 * math.sqrt(q), model.B * math.sqrt(input_noise)])  # (M24)
    Ad, Bd, Qd = discretize(model.A, model.B, sensors.period, G, 1.0)
    R = r_scale * np.diag(np.asarray(sensors.noise, float) ** 2)
    # (M37) the filter of the model sampled with e^{alpha h} Ad: its closed error recursion,
    # scaled back, has every pole inside e^{-alpha h} (Anderson & Moore 1979, sec. 6.4)
    L, P = _gain(Ad, Qd, C, R, float(decay), sensors.period)
    return Estimator(
        sensors=sensors, model=model, actuator=actuator, Ad=Ad, Bd=Bd, Qd=Qd, C=C, D=D, R=R, L=L, P=P, q=q,
        input_noise=float(input_noise), decay=float(decay),
    )  # fmt: skip


def _gain(Ad: np.ndarray, Qd: np.ndarray, C: np.ndarray, R: np.ndarray, decay: float, h: float) -> tuple[Any, Any]:
    """The filter gain L and Riccati solution P at the decay margin ``decay`` (M26, M37)."""
    # (M37) the filter of the model sampled with e^{alpha h} Ad: its closed error recursion,
    # scaled back, has every pole inside e^{-alpha h} (Anderson & Moore 1979, sec. 6.4)
    g = math.exp(decay * h)
    P = sla.solve_discrete_are(g * Ad.T, C.T, g * g * Qd, R)
    P = 0.5 * (P + P.T)
    L = np.linalg.solve(C @ P @ C.T + R, C @ P).T  # P C^T (C P C^T + R)^-1 (M26)
    return L, P
