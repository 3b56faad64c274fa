"""Vertex data of the LMI problems and the scaling that makes them well conditioned."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

__all__ = ["Plant", "Scaling"]


@dataclass(frozen=True, eq=False)
class Plant:
    """One vertex: x' = A x + B u(t - tau) + B1 w, z1 = C1 x + D1 u(t - tau), z2 = C2 x (peak rows)."""

    A: np.ndarray
    B: np.ndarray
    B1: np.ndarray
    C1: np.ndarray
    D1: np.ndarray
    C2: np.ndarray

    @staticmethod
    def make(A, B, B1, C1, D1=None, C2=None) -> Plant:
        A = np.atleast_2d(np.asarray(A, float))
        n = A.shape[0]
        B = np.asarray(B, float).reshape(n, -1)
        B1 = np.asarray(B1, float).reshape(n, -1)
        C1 = np.atleast_2d(np.asarray(C1, float))
        D1 = (
            np.zeros((C1.shape[0], B.shape[1]))
            if D1 is None
            else np.asarray(D1, float).reshape(C1.shape[0], B.shape[1])
        )
        C2 = np.zeros((0, n)) if C2 is None else np.atleast_2d(np.asarray(C2, float)).reshape(-1, n)
        return Plant(A, B, B1, C1, D1, C2)


@dataclass(frozen=True, eq=False)
class Scaling:
    """x = T x_s, v = su v_s, t = t0 t_s; K = su K_s T^-1 and gamma is unchanged (see ``plant``)."""

    T: np.ndarray  # diagonal entries
    su: float
    t0: float = 1.0  # time unit [s]: t = t0 t_s (delay_s = delay / t0)

    @staticmethod
    def for_plants(models, umax: float | None = None, t0: float = 1.0) -> Scaling:
        """T from scipy.linalg.matrix_balance of sum_k |A_k| (power-of-2 diagonal); su = umax.

        With su = umax the input bound (29) reads |v_s| <= 1; su = 1/|T^-1 B|
        (unit input column) made Clarabel stop at optimal_inaccurate or fail
        much earlier in the gamma bisection (docs/synthesis.md, sec. 6).
        """
        Aabs = sum(np.abs(m.A) for m in models)
        _, (s, _p) = sla.matrix_balance(Aabs, permute=False, separate=True)
        T = s.astype(float)
        su = float(umax) if umax is not None else 100.0
        return Scaling(T, su, float(t0))

    def plant(self, m) -> Plant:
        """Scaled vertex.  Time t = t0 t_s with w_s = sqrt(t0) w and z1_s = sqrt(t0) z1 keeps
        ||z1||/||w|| (so gamma), the energy bound of (28)-(29) and K unchanged:
        A_s = t0 T^-1 A T, B_s = t0 T^-1 B su, B1_s = sqrt(t0) T^-1 B1, C1_s = sqrt(t0) C1 T."""
        T, t0, r = self.T, self.t0, math.sqrt(self.t0)
        return Plant.make(
            t0 * m.A * T[None, :] / T[:, None],
            t0 * m.B / T[:, None] * self.su,
            r * m.B1 / T[:, None],
            r * m.C1 * T[None, :],
            r * m.D1 * self.su,
            m.C2 * T[None, :],
        )

    def unscale_gain(self, Ks: np.ndarray) -> np.ndarray:
        return self.su * np.asarray(Ks, float).reshape(-1) / self.T

    def scale_gain(self, K: np.ndarray) -> np.ndarray:
        return np.asarray(K, float).reshape(-1) * self.T / self.su
