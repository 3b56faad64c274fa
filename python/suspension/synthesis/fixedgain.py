"""The synthesis LMIs with K tied to a fixed gain, on the cvxpy and the direct Clarabel path (docs/tuning.md sec. 5).

With K fixed, the synthesis LMIs of :mod:`.blocks` are linear in the Lyapunov-Krasovskii
variables alone once K_bar, the synthesis' K X (Wirtinger) or K P_bar (seed), is tied to the
fixed gain: K_bar = K_s X (or K_s P_bar), a linear equality. Every accepted point is rebuilt
in numpy with K_bar := K_s X exactly, so the certificate is for the given K, not a nearby gain.
:func:`~.certificate.certify` drives them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from .blocks import lmi_margin
from .conic import ConicLMIProblem
from .problem import LMIProblem
from .scaling import Plant

__all__ = ["FixedGainProblem", "ConicFixedGainProblem"]


class FixedGainProblem(LMIProblem):
    """The synthesis problem of a method with K_bar tied to a fixed scaled gain: K_bar = K_s X (or K_s P_bar).

    The LMIs, variables and solve are those of :class:`~.problem.LMIProblem`; only the linear
    equality is added, and :meth:`check` accepts a point only if the blocks rebuilt with
    K_bar := K_s X (exactly) are negative definite.

    Parameters
    ----------
    method : {"wirtinger", "seed"}
        The LMI method.
    plants : sequence of Plant
        The scaled vertex plants.
    Ks : numpy.ndarray
        The fixed gain in the scaled coordinates, (1, n) [-].
    umax : float or None
        Bound on the scaled input |v_s| [-]; None: no input bound.
    eps : float
        Energy level of the peak bounds [-].
    solver : str
        cvxpy SDP solver.
    margin : float
        Strictness of the solved LMIs, blocks <= -margin I [-].

    Attributes
    ----------
    Ks : numpy.ndarray
        The fixed scaled gain.
    """

    def __init__(self, method: str, plants: Sequence[Plant], Ks: np.ndarray, umax, eps, solver, margin) -> None:
        super().__init__(method, plants, umax, eps, solver, margin)
        self.Ks = np.asarray(Ks, float).reshape(1, -1)
        link = self.V["K"] == self.Ks @ self.V[self.congruence]
        self.problem = self.cp.Problem(self.problem.objective, [*self.problem.constraints, link])

    @property
    def congruence(self) -> str:
        """The variable K_bar is K_s times: "X" (Wirtinger) or "P" (P_bar, seed)."""
        return "X" if self.method == "wirtinger" else "P"

    def check(self, delta: float, tau: float, eps_d: float | None = None) -> tuple[bool, str, dict | None, float]:
        """Is gamma^2 = delta certified for the fixed K? (as :meth:`LMIProblem.check`, K_bar := K_s X exactly)

        Parameters
        ----------
        delta : float
            gamma^2 [1/s^2].
        tau : float
            Delay in scaled time [-].
        eps_d : float, optional
            Wirtinger's descriptor slack in scaled time [-].

        Returns
        -------
        feasible : bool
            True if the rebuilt blocks with the exact fixed gain are negative definite.
        status : str
            The solver's status.
        V : dict or None
            The variables' values, with "K" replaced by K_s X (or K_s P_bar).
        margin : float
            The worst eigenvalue of those blocks [-] (nan without values).
        """
        _ok, status, V, _m = super().check(delta, tau, eps_d)
        if V is None:
            return False, status, None, math.nan
        Vx = dict(V, K=self.Ks @ V[self.congruence])
        marg, _ = lmi_margin(self.method, Vx, self.plants, tau, float(delta), self.umax, self.eps, eps_d=eps_d)
        return marg < 0, status, Vx, marg


class ConicFixedGainProblem(ConicLMIProblem):
    """:class:`FixedGainProblem` on the direct Clarabel path: K_bar = K_s X (or K_s P_bar) as equality rows.

    The data are those of :class:`~.conic.ConicLMIProblem` with n rows of a zero cone added, so a
    certificate costs one Clarabel solve and no cvxpy canonicalisation.

    Parameters
    ----------
    method : {"wirtinger", "seed"}
        The LMI method.
    plants : sequence of Plant
        The scaled vertex plants.
    Ks : numpy.ndarray
        The fixed gain in the scaled coordinates, (1, n) [-].
    umax : float or None
        Bound on the scaled input |v_s| [-]; None: no input bound.
    eps : float
        Energy level of the peak bounds [-].
    margin : float
        Strictness of the solved LMIs, blocks <= -margin I [-].
    """

    TRUST_INACCURATE_POINT = True  # the seed method's min-delta solve at 2 ms: one solve, not two

    def __init__(
        self, method: str, plants: Sequence[Plant], Ks: np.ndarray, umax: Any, eps: float, margin: float
    ) -> None:
        super().__init__(method, plants, umax, eps, margin)
        self.Ks = np.asarray(Ks, float).reshape(1, -1)

    @property
    def congruence(self) -> str:
        """The variable K_bar is K_s times: "X" (Wirtinger) or "P" (P_bar, seed)."""
        return "X" if self.method == "wirtinger" else "P"

    def data(self, tau: float, eps_d: float | None = None) -> dict[str, Any]:
        """The synthesis data with the rows K_bar - K_s X = 0 (a zero cone) appended.

        Parameters
        ----------
        tau, eps_d : float
            Delay and descriptor slack in scaled time [-].

        Returns
        -------
        dict
            As :meth:`~.conic.ConicLMIProblem.data`.
        """
        key = ("fixed", float(tau), eps_d)
        if key in self._data:
            return self._data[key]
        import clarabel
        import scipy.sparse as sps

        D = dict(super().data(tau, eps_d))
        L = self.layout
        link = L.aff("K") - self.Ks @ L.aff(self.congruence)  # (1, n): every entry must be 0
        rows = link.C[:, 0, :].T  # (n, N): constant, then the coefficient of each scalar
        D["A"] = sps.csc_matrix(sps.vstack([D["A"], sps.csc_matrix(rows[:, 1:])]))
        D["b0"] = np.concatenate([D["b0"], -rows[:, 0]])
        D["diag"] = np.concatenate([D["diag"], np.zeros(rows.shape[0])])
        D["cones"] = [*D["cones"], clarabel.ZeroConeT(rows.shape[0])]
        self._data[key] = D
        return D

    def check(self, delta: float, tau: float, eps_d: float | None = None) -> tuple[bool, str, dict | None, float]:
        """As :meth:`FixedGainProblem.check`, on the direct path.

        Parameters
        ----------
        delta : float
            gamma^2 [1/s^2].
        tau : float
            Delay in scaled time [-].
        eps_d : float, optional
            Wirtinger's descriptor slack in scaled time [-].

        Returns
        -------
        feasible : bool
            True if the rebuilt blocks with the exact fixed gain are negative definite.
        status : str
            The solver's status.
        V : dict or None
            The variables' values, with "K" replaced by K_s X (or K_s P_bar).
        margin : float
            The worst eigenvalue of those blocks [-] (nan without values).
        """
        # The kept point (taken: the parent would rebuild it with the solver's K_bar) with the
        # exact fixed gain first; else the parent's feasibility solve.
        kept = self._points.get((float(tau), eps_d))
        if kept is not None and kept[0][self.i_delta] <= delta * (1 + 1e-7):
            del self._points[(float(tau), eps_d)]
            ok, Vx, marg = self._exact(self.values(kept[0]), delta, tau, eps_d)
            if ok:
                return True, kept[1], Vx, marg
        _ok, status, V, _m = super().check(delta, tau, eps_d)
        if V is None:
            return False, status, None, math.nan
        ok, Vx, marg = self._exact(V, delta, tau, eps_d)
        return ok, status, Vx, marg

    def _exact(self, V: dict, delta: float, tau: float, eps_d: float | None) -> tuple[bool, dict, float]:
        """The blocks rebuilt at ``V`` with "K" replaced by K_s X (or K_s P_bar): (negative definite, V, margin)."""
        Vx = dict(V, K=self.Ks @ V[self.congruence])
        marg, _ = lmi_margin(self.method, Vx, self.plants, tau, float(delta), self.umax, self.eps, eps_d=eps_d)
        return marg < 0, Vx, marg
