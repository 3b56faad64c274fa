"""A plain time-domain reference of the sampled observer loop (docs/sensors.md sec. 3), for the tests.

It shares no code with ``suspension.analysis.sampled``: the continuous plant is advanced with
scipy.linalg.expm over sub-steps of the sampling period (the road velocity held on each sub-step,
as docs/model.md M16), and the sensors, the filter and the delay line are a loop over samples
written out as the equations read:

    y_k     = Cp x_k + Dp v_{k-1} + n_k
    xhat_k  = xpred_k + L (y_k - C xpred_k - D v_{k-1})
    u_k     = K xhat_k,    v_k = u_{k-d}  (held over [t_k, t_{k+1}))
    xpred_{k+1} = Ad xhat_k + Bd v_k
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm


@dataclass
class Trace:
    """What a reference run records."""

    x: np.ndarray  # (n + 1, 5) plant states at the samples
    xpred: np.ndarray  # (n + 1, 5) predicted estimates at the samples
    v: np.ndarray  # (n,) held input of each period
    acc_fine: np.ndarray  # (n * sub,) body acceleration at every sub-step start


def zoh(A, B, dt):
    """e^{A dt} and int_0^dt e^{A s} ds B by one block exponential."""
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    E = expm(M * dt)
    return E[:n, :n], E[:n, n:]


def run(A, B, B1, C1, K, d, h, n, *, est=None, Cp=None, Dp=None, noise=None, road=None, sub=1, x0=None, xpred0=None):
    """Run the loop for n samples.

    est: None (full state u_k = K x_k) or an object with Ad, Bd, C, D, L.
    noise: (n, p) sensor noise (and bias) per sample; road: (n * sub,) road velocity per sub-step.
    """
    dt = h / sub
    Bw = np.hstack([B.reshape(5, 1), B1.reshape(5, 1)])
    Pf, Gf = zoh(A, Bw, dt)
    x = np.zeros(5) if x0 is None else np.array(x0, float)
    xp = np.zeros(5) if xpred0 is None else np.array(xpred0, float)
    u_hist = [0.0] * (d + 1)  # u_{k-1}, ..., u_{k-d-1}; zero before the start
    X, XP, V = [x.copy()], [xp.copy()], []
    acc = np.empty(n * sub)
    road = np.zeros(n * sub) if road is None else road
    for k in range(n):
        v_prev = u_hist[d]
        if est is None:
            u = float(K @ x)
        else:
            y = Cp @ x + Dp.ravel() * v_prev + (0.0 if noise is None else noise[k])
            xhat = xp + est.L @ (y - est.C @ xp - est.D.ravel() * v_prev)
            u = float(K @ xhat)
        v = u if d == 0 else u_hist[d - 1]
        u_hist = [u] + u_hist[:-1]
        for j in range(sub):
            acc[k * sub + j] = C1 @ x
            x = Pf @ x + Gf @ np.array([v, road[k * sub + j]])
        if est is not None:
            xp = est.Ad @ xhat + est.Bd.ravel() * v
        X.append(x.copy())
        XP.append(xp.copy())
        V.append(v)
    return Trace(np.array(X), np.array(XP), np.array(V), acc)


def run_fast(A, B, B1, C1, K, d, h, n, *, est, Cp, Dp, noise, road, sub):
    """The same loop with the road's effect over each period precomputed (for long runs).

    Returns the body acceleration at every sub-step start, as ``run(...).acc_fine``.
    """
    dt = h / sub
    Bw = np.hstack([B.reshape(5, 1), B1.reshape(5, 1)])
    Pf, Gf = zoh(A, Bw, dt)
    gv, gw = Gf[:, 0], Gf[:, 1]
    # x at sub-step j of period k: P^j x_k + Gv_j v_k + sum_{i<j} P^{j-1-i} gw w_{k,i}
    Pj = [np.linalg.matrix_power(Pf, j) for j in range(sub + 1)]
    Gv = [sum((Pj[i] @ gv for i in range(j)), np.zeros(5)) for j in range(sub + 1)]
    W = road.reshape(n, sub)
    Wmap = np.stack([Pj[sub - 1 - i] @ gw for i in range(sub)], axis=1)  # (5, sub)
    road_step = W @ Wmap.T  # (n, 5)
    x = np.zeros(5)
    xp = np.zeros(5)
    u_hist = [0.0] * (d + 1)
    Xs = np.empty((n, 5))
    Vs = np.empty(n)
    Ph, Gh = Pj[sub], Gv[sub]
    L, C, D, Ad, Bd = est.L, est.C, est.D.ravel(), est.Ad, est.Bd.ravel()
    for k in range(n):
        v_prev = u_hist[d]
        y = Cp @ x + Dp.ravel() * v_prev + noise[k]
        xhat = xp + L @ (y - C @ xp - D * v_prev)
        u = float(K @ xhat)
        v = u if d == 0 else u_hist[d - 1]
        u_hist = [u] + u_hist[:-1]
        Xs[k], Vs[k] = x, v
        x = Ph @ x + Gh * v + road_step[k]
        xp = Ad @ xhat + Bd * v
    acc = np.empty((n, sub))
    for j in range(sub):
        wj = np.zeros((n, 5))
        for i in range(j):
            wj += np.outer(W[:, i], Pj[j - 1 - i] @ gw)
        xj = Xs @ Pj[j].T + np.outer(Vs, Gv[j]) + wj
        acc[:, j] = xj @ C1
    return acc.ravel()
