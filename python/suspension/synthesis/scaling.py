"""Vertex data of the LMI problems and the scaling that makes them well conditioned."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

__all__ = ["Plant", "Scaling"]


@dataclass(frozen=True, eq=False)
class Plant:
    """One vertex: x' = A x + B u(t - tau) + B1 w, z1 = C1 x + D1 u(t - tau), z2 = C2 x (peak rows).

    The LMI builders read only these six matrices, so a plant may be physical (a
    :class:`~suspension.analysis.LinearModel`'s) or scaled (:meth:`Scaling.plant`).

    Attributes
    ----------
    A : numpy.ndarray
        (n, n) state matrix.
    B : numpy.ndarray
        (n, m) input matrix of the delayed input.
    B1 : numpy.ndarray
        (n, nw) disturbance matrix.
    C1 : numpy.ndarray
        (nz, n) performance output matrix.
    D1 : numpy.ndarray
        (nz, m) feedthrough of the delayed input to z1.
    C2 : numpy.ndarray
        (r, n) peak-bounded output rows (r may be 0).
    """

    A: np.ndarray
    B: np.ndarray
    B1: np.ndarray
    C1: np.ndarray
    D1: np.ndarray
    C2: np.ndarray

    @staticmethod
    def make(A, B, B1, C1, D1=None, C2=None) -> Plant:
        """A Plant from array-likes, reshaped to the shapes of the attributes.

        Parameters
        ----------
        A : array_like
            (n, n) state matrix.
        B, B1 : array_like
            Input and disturbance matrices; a flat vector becomes one column.
        C1 : array_like
            Performance output matrix; a flat vector becomes one row.
        D1 : array_like, optional
            Feedthrough to z1 (default zero).
        C2 : array_like, optional
            Peak rows (default none: shape (0, n)).

        Returns
        -------
        Plant
        """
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
    """x = T x_s, v = su v_s, t = t0 t_s; K = su K_s T^-1 and gamma is unchanged (see ``plant``).

    The physical problem is badly conditioned (docs/synthesis.md, sec. 6); the LMIs are
    solved in these scaled coordinates and only K and gamma are mapped back.

    Attributes
    ----------
    T : numpy.ndarray
        (n,) diagonal of the state scaling, x_i = T_i x_s,i, in the unit of x_i.
    su : float
        Input scaling v = su v_s [m*sqrt(Pa)].
    t0 : float
        Time unit [s]: t = t0 t_s, so the scaled delay is delay / t0.
    """

    T: np.ndarray  # diagonal entries
    su: float
    t0: float = 1.0  # time unit [s]: t = t0 t_s (delay_s = delay / t0)

    @staticmethod
    def for_plants(models, umax: float | None = None, t0: float = 1.0) -> Scaling:
        """T from scipy.linalg.matrix_balance of sum_k |A_k| (power-of-2 diagonal); su = umax.

        With su = umax the input bound (29) reads |v_s| <= 1; su = 1/|T^-1 B|
        (unit input column) made Clarabel stop at optimal_inaccurate or fail
        much earlier in the gamma bisection (docs/synthesis.md, sec. 6).

        Parameters
        ----------
        models : sequence of LinearModel or Plant
            The physical vertex models (their ``A``).
        umax : float, optional
            Bound on |v| [m*sqrt(Pa)]; None gives su = 100.
        t0 : float
            Time unit [s] (``design_master`` uses the delay, or 5 ms for a zero delay).

        Returns
        -------
        Scaling
        """
        Aabs = sum(np.abs(m.A) for m in models)
        _, (s, _p) = sla.matrix_balance(Aabs, permute=False, separate=True)
        T = s.astype(float)
        su = float(umax) if umax is not None else 100.0
        return Scaling(T, su, float(t0))

    def plant(self, m) -> Plant:
        """Scaled vertex.

        Time t = t0 t_s with w_s = sqrt(t0) w and z1_s = sqrt(t0) z1 keeps
        ||z1||/||w|| (so gamma), the energy bound of (28)-(29) and K unchanged:
        A_s = t0 T^-1 A T, B_s = t0 T^-1 B su, B1_s = sqrt(t0) T^-1 B1, C1_s = sqrt(t0) C1 T,
        D1_s = sqrt(t0) D1 su and C2_s = C2 T.

        Parameters
        ----------
        m : LinearModel or Plant
            The physical vertex (A, B, B1, C1, D1, C2).

        Returns
        -------
        Plant
            The vertex in the scaled coordinates.
        """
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
        """The physical gain K = su K_s T^-1 of a scaled gain (time scaling leaves K unchanged).

        Parameters
        ----------
        Ks : numpy.ndarray
            Gain in the scaled coordinates, n entries [-].

        Returns
        -------
        numpy.ndarray
            (n,) gain on x1..x5 [m*sqrt(Pa) per state unit].
        """
        return self.su * np.asarray(Ks, float).reshape(-1) / self.T

    def scale_gain(self, K: np.ndarray) -> np.ndarray:
        """The scaled gain K_s = K T / su of a physical gain (the inverse of :meth:`unscale_gain`).

        Parameters
        ----------
        K : numpy.ndarray
            Gain on x1..x5 [m*sqrt(Pa) per state unit], n entries.

        Returns
        -------
        numpy.ndarray
            (n,) gain in the scaled coordinates [-].
        """
        return np.asarray(K, float).reshape(-1) * self.T / self.su
