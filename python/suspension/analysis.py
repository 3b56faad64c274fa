"""Independent analysis of a master state feedback u = K x under input delay.

Everything here uses numpy/scipy only and takes a gain K, never the output of
an SDP solver, so it can check any design (``suspension.synthesis`` uses it to
verify its results; this module never imports ``synthesis``).

The model is the 5-state main linear structure of the seed, eq. (7)/(9)/(11),
with states x1 = xs - xw, x2 = xw - xr, x3 = dxs/dt, x4 = dxw/dt, x5 = eta*P_L,
virtual input v = x6*w0 [m*sqrt(Pa)] and disturbance w = dxr/dt.  The delayed
closed loop is  dx/dt = A x + B K x(t - tau) + B1 w  (seed eq. 11).

Tools:

* :func:`linear_model` -- A, B, B1, C1, C2 at given masses.
* :func:`rightmost_root_dde` / :func:`rightmost_root` -- the rightmost
  characteristic root of dx/dt = A0 x + A1 x(t - tau), by Chebyshev spectral
  collocation of the infinitesimal generator (Breda, Maset & Vermiglio, SIAM
  J. Sci. Comput. 27 (2005) 482-495) with a convergence check on the number of
  nodes, refined by Newton's method on det(lambda I - A0 - A1 exp(-lambda tau)).
* :func:`hinf_norm` -- swept H-infinity norm from dxr/dt to z1 of the delayed loop.
* :func:`delay_margin` -- largest delay keeping every vertex stable.
* :func:`gamma_vs_delay` -- certified gamma of a design method over delays.
* :func:`verify` -- stability / H-infinity / delay-margin checks of a gain.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Iterable, Optional, Sequence

import numpy as np
import scipy.linalg as sla
from scipy.optimize import brentq, minimize_scalar

from .errors import DesignVerificationError, InfeasibleDesignError
from . import params as _params
from .params import HydraulicActuator, QuarterCar, Uncertainty

__all__ = [
    "LinearModel",
    "linear_model",
    "vertex_models",
    "characteristic_roots_dde",
    "rightmost_root_dde",
    "rightmost_root",
    "hinf_norm_dde",
    "hinf_norm",
    "delay_margin_dde",
    "delay_margin",
    "gamma_vs_delay",
    "GammaDelayCurve",
    "VerificationReport",
    "verify",
    "SEED_K",
]

#: The seed's published master gain (section IV), in the units of eq. (7): v = K x.
SEED_K = np.array(_params.SEED_K)
SEED_K.setflags(write=False)


# --------------------------------------------------------------------------- model
@dataclass(frozen=True, eq=False)
class LinearModel:
    """The seed's main linear structure (eq. 9) at one pair of masses.

    dx/dt = A x + B v + B1 w,  z1 = C1 x (+ D1 v, D1 = 0 here),  z2 = C2 x.
    C2 rows: x1/zmax, kt x2/((ms+mu) g) and, when ``fmax`` was given,
    S x5/(eta fmax) (the actuator force over its bound).
    """

    A: np.ndarray
    B: np.ndarray
    B1: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D1: np.ndarray
    ms: float
    mu: float

    @property
    def n(self) -> int:
        return self.A.shape[0]

    def to_control(self):
        """A ``control.StateSpace`` with inputs [v, w] and outputs [z1; z2]."""
        try:
            import control  # type: ignore
        except ImportError as exc:  # pragma: no cover - depends on the machine
            raise ImportError(
                "LinearModel.to_control() needs the python-control package: pip install control"
            ) from exc
        Bc = np.hstack([self.B, self.B1])
        Cc = np.vstack([self.C1, self.C2])
        Dc = np.zeros((Cc.shape[0], 2))
        Dc[: self.C1.shape[0], :1] = self.D1
        return control.ss(self.A, Bc, Cc, Dc)


def linear_model(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    ms: Optional[float] = None,
    mu: Optional[float] = None,
    *,
    zmax: float = 0.08,
    fmax: Optional[float] = None,
) -> LinearModel:
    """Matrices of the seed's eq. (7)-(9) at masses ``ms``, ``mu`` (default: the car's).

    z1 is the body acceleration, i.e. row 3 of A (so D1 = 0, unlike the seed's
    printed D1 = 1/ms which belongs to a force input; see docs/synthesis.md).
    """
    ms = car.ms if ms is None else float(ms)
    mu = car.mu if mu is None else float(mu)
    for name, v in (("ms", ms), ("mu", mu), ("zmax", zmax)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    if fmax is not None and not (math.isfinite(fmax) and fmax > 0):
        raise ValueError(f"fmax must be finite and > 0, got {fmax!r}")
    ks, kt, cs, ct = car.ks, car.kt, car.cs, car.ct
    S, eta, alpha, beta, sigma = actuator.area, actuator.eta, actuator.alpha, actuator.beta, actuator.sigma
    A = np.array(
        [
            [0.0, 0.0, 1.0, -1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0],
            [-ks / ms, 0.0, -cs / ms, cs / ms, S / (ms * eta)],
            [ks / mu, -kt / mu, cs / mu, -(cs + ct) / mu, -S / (mu * eta)],
            [0.0, 0.0, -eta * alpha * S, eta * alpha * S, -beta],
        ]
    )
    B = np.array([[0.0], [0.0], [0.0], [0.0], [eta * sigma]])
    B1 = np.array([[0.0], [-1.0], [0.0], [ct / mu], [0.0]])
    C1 = A[2:3, :].copy()
    rows = [
        [1.0 / zmax, 0.0, 0.0, 0.0, 0.0],
        [0.0, kt / ((ms + mu) * car.g), 0.0, 0.0, 0.0],
    ]
    if fmax is not None:
        rows.append([0.0, 0.0, 0.0, 0.0, S / (eta * fmax)])
    C2 = np.array(rows)
    return LinearModel(A=A, B=B, B1=B1, C1=C1, C2=C2, D1=np.zeros((1, 1)), ms=ms, mu=mu)


def vertex_models(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    *,
    grid: int = 0,
    zmax: float = 0.08,
    fmax: Optional[float] = None,
) -> list[LinearModel]:
    """Models at the four polytope vertices, or on a ``grid`` x ``grid`` mesh of the box (grid >= 2)."""
    if grid and grid >= 2:
        uncertainty.vertices(car)  # validates the box
        ms_v = np.linspace(car.ms - uncertainty.ms, car.ms + uncertainty.ms, grid)
        mu_v = np.linspace(car.mu - uncertainty.mu, car.mu + uncertainty.mu, grid)
        return [linear_model(car, actuator, a, b, zmax=zmax, fmax=fmax) for a in ms_v for b in mu_v]
    return [linear_model(car, actuator, a, b, zmax=zmax, fmax=fmax) for a, b in uncertainty.vertices(car)]


# --------------------------------------------------------------- delay equations
def _cheb(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev extremal nodes on [-1, 1] and the differentiation matrix (Trefethen, Spectral Methods in MATLAB, cheb.m)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.hstack([2.0, np.ones(N - 1), 2.0]) * (-1.0) ** np.arange(N + 1)
    X = np.tile(x, (N + 1, 1)).T
    dX = X - X.T
    D = np.outer(c, 1.0 / c) / (dX + np.eye(N + 1))
    D = D - np.diag(D.sum(axis=1))
    return x, D


def _balance(A0: np.ndarray, A1: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal similarity D^-1 (.) D that balances A0 + A1; it leaves the DDE's roots unchanged.

    The suspension's A spans 1e-3..1e5 (condition ~3e6, docs/synthesis.md), so
    balancing keeps the collocation eigenproblem well conditioned.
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


def _newton_root(A0: np.ndarray, A1: np.ndarray, tau: float, lam: complex, maxit: int = 40) -> tuple[complex, bool]:
    """Newton on f(l) = det(l I - A0 - A1 e^{-l tau}); f'/f = tr(Delta^-1 (I + tau A1 e^{-l tau}))."""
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
    """
    A0 = np.atleast_2d(np.asarray(A0, dtype=float))
    A1 = np.atleast_2d(np.asarray(A1, dtype=float))
    if tau < 0 or not math.isfinite(tau):
        raise ValueError(f"delay must be finite and >= 0, got {tau!r}")
    A0b, A1b = _balance(A0, A1)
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
    eigenvalues) moves by less than ``tol`` (1 + |lambda|) between two N;
    raises RuntimeError if that does not happen by ``max_nodes``.
    """
    A0 = np.atleast_2d(np.asarray(A0, dtype=float))
    A1 = np.atleast_2d(np.asarray(A1, dtype=float))
    if tau < 0 or not math.isfinite(tau):
        raise ValueError(f"delay must be finite and >= 0, got {tau!r}")
    if tau == 0.0 or not np.any(A1):
        ev = np.linalg.eigvals(A0 + A1)
        return complex(ev[np.argmax(ev.real)])
    A0b, A1b = _balance(A0, A1)
    prev: Optional[complex] = None
    N = int(n_nodes)
    while N <= max_nodes:
        ev = characteristic_roots_dde(A0b, A1b, tau, N)
        best: Optional[complex] = None
        for lam in ev[:candidates]:
            r, _ok = _newton_root(A0b, A1b, tau, complex(lam))
            if best is None or r.real > best.real + 1e-12:
                best = r
        assert best is not None
        # the conjugate pair: report the one with Im >= 0
        best = complex(best.real, abs(best.imag))
        if prev is not None and abs(best - prev) <= tol * (1.0 + abs(best)):
            return best
        prev = best
        N = int(math.ceil(N * 1.5))
    raise RuntimeError(f"rightmost root did not converge up to {max_nodes} nodes (last {prev})")


def _loop(K: np.ndarray, model: LinearModel) -> np.ndarray:
    K = np.asarray(K, dtype=float).reshape(1, -1)
    if K.shape[1] != model.n:
        raise ValueError(f"K must have {model.n} entries, got shape {np.shape(K)}")
    return model.B @ K


def rightmost_root(
    car: QuarterCar,
    actuator: HydraulicActuator,
    K: Sequence[float],
    delay: float,
    ms: Optional[float] = None,
    mu: Optional[float] = None,
    **kwargs,
) -> complex:
    """Rightmost root of the delayed closed loop dx/dt = A x + B K x(t - delay) at masses ms, mu."""
    m = linear_model(car, actuator, ms, mu)
    return rightmost_root_dde(m.A, _loop(K, m), delay, **kwargs)


# ------------------------------------------------------------------ H-infinity
def _freq_response(A0, A1, Bw, Cz, Dk, tau, w):
    """G(jw) = (Cz + Dk e^{-jw tau}) (jw I - A0 - A1 e^{-jw tau})^{-1} Bw for an array w."""
    n = A0.shape[0]
    e = np.exp(-1j * w * tau)[:, None, None]
    M = 1j * w[:, None, None] * np.eye(n)[None] - A0[None] - A1[None] * e
    X = np.linalg.solve(M, np.broadcast_to(Bw, (len(w),) + Bw.shape))
    C = Cz[None] + Dk[None] * e
    return C @ X


def _mode_freqs(A0: np.ndarray, A1: np.ndarray, tau: float, k: int = 12, N: int = 24) -> list:
    """|Im| of the k rightmost characteristic roots: the frequencies of the lightly damped peaks,
    added to every sweep so that a narrow resonance cannot fall between grid points."""
    ev = characteristic_roots_dde(A0, A1, tau, N)[: 2 * k]
    return sorted({round(abs(float(z.imag)), 9) for z in ev if abs(z.imag) > 0})


def _sigma_max(G: np.ndarray) -> np.ndarray:
    if G.shape[1] == 1 or G.shape[2] == 1:
        return np.sqrt(np.sum(np.abs(G) ** 2, axis=(1, 2)))
    return np.linalg.svd(G, compute_uv=False)[:, 0]


def hinf_norm_dde(
    A0: np.ndarray,
    A1: np.ndarray,
    Bw: np.ndarray,
    Cz: np.ndarray,
    tau: float,
    Dk: Optional[np.ndarray] = None,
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
    refinement in log(w) around the peak.  Returns (norm, peak frequency
    [rad/s]); (inf, nan) if unstable.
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
        extra_freqs = tuple(extra_freqs) + (abs(r.imag),) + tuple(_mode_freqs(A0, A1, tau))
    ex = [abs(float(f)) for f in extra_freqs if math.isfinite(f) and abs(f) > wmin]
    w = np.unique(np.concatenate([[0.0], np.logspace(math.log10(wmin), math.log10(wmax), points), ex]))
    s = _sigma_max(_freq_response(A0, A1, Bw, Cz, Dk, tau, w))
    i = int(np.argmax(s))
    best, wbest = float(s[i]), float(w[i])
    if 0 < i < len(w) - 1:
        lo, hi = math.log(max(w[i - 1], wmin / 10)), math.log(w[i + 1])

        def f(lw: float) -> float:
            return -float(_sigma_max(_freq_response(A0, A1, Bw, Cz, Dk, tau, np.array([math.exp(lw)])))[0])

        r = minimize_scalar(f, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10})
        if -r.fun > best:
            best, wbest = float(-r.fun), float(math.exp(r.x))
    return best, wbest


def hinf_norm(
    car: QuarterCar,
    actuator: HydraulicActuator,
    K: Sequence[float],
    delay: float,
    ms: Optional[float] = None,
    mu: Optional[float] = None,
    **kwargs,
) -> tuple[float, float]:
    """Swept H-infinity norm from dxr/dt to z1 (body acceleration) of the delayed loop; (norm, peak w)."""
    m = linear_model(car, actuator, ms, mu)
    return hinf_norm_dde(m.A, _loop(K, m), m.B1, m.C1, delay, m.D1 @ np.asarray(K, float).reshape(1, -1), **kwargs)


# ------------------------------------------------------------------ delay margin
def _crossing_margin(A: np.ndarray, b: np.ndarray, k: np.ndarray, points: int, wmin: float, wmax: float) -> float:
    """First delay at which x' = A x + b k x(t-tau) loses stability, for a stable delay-free loop.

    det(sI - A - b k e^{-s tau}) = det(sI - A) (1 - e^{-s tau} L(s)), L(s) = k (sI - A)^-1 b,
    so an imaginary root jw needs |L(jw)| = 1 and w tau = arg L(jw) (mod 2 pi).
    """
    n = A.shape[0]

    def L(w: np.ndarray) -> np.ndarray:
        M = 1j * np.asarray(w)[:, None, None] * np.eye(n)[None] - A[None]
        X = np.linalg.solve(M, np.broadcast_to(b, (len(w), n, 1)))
        return (k[None] @ X)[:, 0, 0]

    w = np.logspace(math.log10(wmin), math.log10(wmax), points)
    g = np.abs(L(w)) - 1.0
    taus = []
    idx = np.nonzero(np.sign(g[:-1]) * np.sign(g[1:]) <= 0)[0]
    for i in idx:
        if g[i] == 0:
            wc = w[i]
        else:
            wc = math.exp(brentq(lambda lw: abs(L(np.array([math.exp(lw)]))[0]) - 1.0, math.log(w[i]), math.log(w[i + 1]), xtol=1e-14))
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
) -> float:
    """Largest delay tau_m such that x' = A0 x + A1 x(t-tau) is stable for every tau in [0, tau_m).

    For rank-one A1 = b k (single input) the exact frequency-crossing method is
    used, with the sweep density doubled until the margin changes by < 1e-9
    relative (convergence check).  Otherwise: a scan of the rightmost root on
    [0, tau_max] with bisection at the first sign change.  0 if unstable at tau = 0.
    """
    A0 = np.atleast_2d(np.asarray(A0, float))
    A1 = np.atleast_2d(np.asarray(A1, float))
    if np.max(np.linalg.eigvals(A0 + A1).real) >= 0:
        return 0.0
    U, s, Vt = np.linalg.svd(A1)
    if s[0] == 0:
        return math.inf
    if s.size < 2 or s[1] <= 1e-13 * s[0]:
        A0b, _ = _balance(A0, A1)
        b = U[:, :1] * s[0]
        k = Vt[:1, :]
        prev = None
        p = points
        for _ in range(5):
            tm = _crossing_margin(A0, b, k, p, wmin, wmax)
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
    K: Sequence[float],
    uncertainty: Optional[Uncertainty] = Uncertainty(),
    vertices: Optional[Iterable[tuple[float, float]]] = None,
    **kwargs,
) -> float:
    """Largest delay [s] keeping the loop stable at every vertex (min over the vertex margins).

    ``vertices`` overrides the (ms, mu) list; with both None the nominal masses are used.
    """
    if vertices is None:
        vertices = uncertainty.vertices(car) if uncertainty is not None else [(car.ms, car.mu)]
    out = math.inf
    for ms, mu in vertices:
        m = linear_model(car, actuator, ms, mu)
        out = min(out, delay_margin_dde(m.A, _loop(K, m), **kwargs))
    return out


# --------------------------------------------------------------- gamma vs delay
@dataclass(frozen=True)
class GammaDelayCurve:
    """Certified gamma per delay of one method; nan where the method found no certificate."""

    delays: np.ndarray
    gammas: np.ndarray
    largest_delay: float


def gamma_vs_delay(
    design: Callable[[float], Optional[float]],
    delays: Sequence[float],
    *,
    refine: int = 6,
) -> GammaDelayCurve:
    """Run ``design(delay) -> gamma`` over ``delays`` and bisect the largest certifiable delay.

    ``design`` returns the certified gamma, or None / inf / nan, or raises
    InfeasibleDesignError, when it finds no certificate.  The largest delay is
    bisected (``refine`` steps) between the last feasible and the first
    infeasible delay of the (sorted) list; it is the largest feasible delay
    of the list if no infeasible delay follows it.  Feasibility is assumed
    monotone in the delay (true of the Lyapunov-Krasovskii conditions here,
    whose feasible set shrinks as tau grows; docs/synthesis.md).
    """

    def g(t: float) -> float:
        try:
            v = design(float(t))
        except InfeasibleDesignError:
            return math.nan
        return math.nan if v is None or not math.isfinite(v) else float(v)

    ds = np.sort(np.asarray(delays, float))
    gs = np.array([g(t) for t in ds])
    ok = np.isfinite(gs)
    if not ok.any():
        return GammaDelayCurve(ds, gs, 0.0)
    # first infeasible delay after the first feasible stretch
    i_last = 0
    while i_last + 1 < len(ds) and ok[i_last + 1]:
        i_last += 1
    if not ok[0]:
        i_first = int(np.argmax(ok))
        i_last = i_first
        while i_last + 1 < len(ds) and ok[i_last + 1]:
            i_last += 1
    lo = ds[i_last]
    if i_last + 1 >= len(ds):
        return GammaDelayCurve(ds, gs, float(lo))
    hi = ds[i_last + 1]
    for _ in range(refine):
        mid = 0.5 * (lo + hi)
        if math.isfinite(g(mid)):
            lo = mid
        else:
            hi = mid
    return GammaDelayCurve(ds, gs, float(lo))


# ------------------------------------------------------------------ verification
@dataclass(frozen=True)
class VerificationReport:
    """Numbers of the independent checks of one gain (docs/synthesis.md, 'Verification').

    ``roots``: rightmost root per checked (ms, mu); ``hinf``: swept norm per
    point; ``lmi_margin``: worst eigenvalue margin of the rebuilt LMI blocks
    (filled in by the synthesis; None here); ``passed`` is the conjunction.
    """

    delay: float
    gamma: Optional[float]
    points: tuple
    roots: tuple
    hinf: tuple
    peak_freq: tuple
    delay_margin: float
    worst_root: float
    max_hinf: float
    lmi_margin: Optional[float] = None
    failures: tuple = ()
    checks: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return not self.failures

    def summary(self) -> str:
        lines = [
            f"delay {self.delay * 1e3:.4g} ms: worst rightmost root {self.worst_root:.4g} 1/s, "
            f"max swept Hinf {self.max_hinf:.5g}"
            + (f" (gamma {self.gamma:.5g})" if self.gamma is not None else "")
            + f", delay margin {self.delay_margin * 1e3:.4g} ms"
            + (f", worst LMI margin {self.lmi_margin:.3g}" if self.lmi_margin is not None else "")
        ]
        lines += [f"FAIL: {f}" for f in self.failures]
        return "\n".join(lines)


def verify(
    K: Sequence[float],
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    delay: float = 0.005,
    gamma: Optional[float] = None,
    *,
    grid: int = 3,
    hinf_rtol: float = 1e-3,
    lmi_margin: Optional[float] = None,
    raise_on_fail: bool = True,
) -> VerificationReport:
    """Check a gain: stability, swept H-infinity norm <= gamma and delay margin >= delay.

    Stability and the norm are checked at the four vertices and on a
    ``grid`` x ``grid`` mesh of the mass box (grid < 2: vertices only); the
    delay margin at the vertices.  ``lmi_margin`` (computed by the caller from
    rebuilt LMI blocks) fails the report if >= 0.  Raises
    DesignVerificationError with the numbers when a check fails and
    ``raise_on_fail``.
    """
    K = np.asarray(K, float).ravel()
    if not np.all(np.isfinite(K)):
        raise DesignVerificationError(f"K has non-finite entries: {K}")
    pts = list(uncertainty.vertices(car))
    if grid and grid >= 2:
        ms_v = np.linspace(car.ms - uncertainty.ms, car.ms + uncertainty.ms, grid)
        mu_v = np.linspace(car.mu - uncertainty.mu, car.mu + uncertainty.mu, grid)
        for a in ms_v:
            for b in mu_v:
                if not any(abs(a - p[0]) < 1e-9 and abs(b - p[1]) < 1e-9 for p in pts):
                    pts.append((float(a), float(b)))
    roots, norms, freqs = [], [], []
    for ms, mu in pts:
        m = linear_model(car, actuator, ms, mu)
        A1 = _loop(K, m)
        r = rightmost_root_dde(m.A, A1, delay)
        roots.append(r)
        if r.real < 0:
            h, wpk = hinf_norm_dde(m.A, A1, m.B1, m.C1, delay, check_stability=False, extra_freqs=[r.imag] + _mode_freqs(m.A, A1, delay))
        else:
            h, wpk = math.inf, math.nan
        norms.append(h)
        freqs.append(wpk)
    dm = delay_margin(car, actuator, K, uncertainty)
    worst = max(r.real for r in roots)
    hmax = max(norms)
    failures = []
    if worst >= 0:
        bad = [(p, r) for p, r in zip(pts, roots) if r.real >= 0]
        failures.append(
            "unstable at delay %.4g ms: " % (delay * 1e3)
            + ", ".join(f"(ms={p[0]:.6g}, mu={p[1]:.6g}) root {r.real:.5g}{r.imag:+.5g}j" for p, r in bad)
        )
    if gamma is not None and not (hmax <= gamma * (1 + hinf_rtol)):
        failures.append(f"swept Hinf norm {hmax:.6g} exceeds gamma {gamma:.6g}")
    if not (dm >= delay):
        failures.append(f"delay margin {dm * 1e3:.5g} ms < delay {delay * 1e3:.5g} ms")
    if lmi_margin is not None and not (lmi_margin < 0):
        failures.append(f"LMI blocks not negative definite: worst eigenvalue {lmi_margin:.3g} >= 0")
    rep = VerificationReport(
        delay=float(delay),
        gamma=None if gamma is None else float(gamma),
        points=tuple(pts),
        roots=tuple(roots),
        hinf=tuple(norms),
        peak_freq=tuple(freqs),
        delay_margin=float(dm),
        worst_root=float(worst),
        max_hinf=float(hmax),
        lmi_margin=lmi_margin,
        failures=tuple(failures),
        checks={
            "stability": worst < 0,
            "hinf": gamma is None or hmax <= gamma * (1 + hinf_rtol),
            "delay_margin": dm >= delay,
            "lmi": lmi_margin is None or lmi_margin < 0,
        },
    )
    if failures and raise_on_fail:
        raise DesignVerificationError("design failed verification:\n" + rep.summary(), rep)
    return rep
