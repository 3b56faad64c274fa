"""The LMI problem of a method as Clarabel's conic data, built directly from the block builders.

The builders of :mod:`.blocks` are evaluated over :class:`~.affine.Aff` variables,
which gives every block's coefficients; they are stacked into Clarabel's form

    min q'x  s.t.  A x + s = b,  s in R+ x PSD(n_1) x ... x PSD(n_p)

(row 0: delta - delta_lb >= 0; then one PSD cone per block) and solved by
``clarabel.DefaultSolver``. cvxpy is not imported; building the data takes tens of
milliseconds, so nothing is cached between designs (docs/synthesis.md, sec. 6).

One solve instead of two. The min-delta solve is made with a larger strictness
margin t_g (``guess_margin``, every block <= -t_g I). The guess returned is the
value extrapolated back to the feasibility margin t by the duals Z_i of the blocks,
delta(t_g) - (t_g - t) sum_i tr Z_i (d delta*/d t = sum_i tr Z_i), and the point
x(t_g) is kept: delta enters the blocks only as -delta I in the (w, w) entry, so it
stays feasible at every delta >= delta(t_g). If that solve ended ``optimal``, the first
:meth:`check` rebuilds every block in numpy at the tested delta from that point; only if
the rebuild fails (or the solve ended ``optimal_inaccurate``) is the feasibility problem
solved. The rule is the cvxpy path's: a point counts only if every rebuilt block is
negative definite and its delta <= the tested delta (1 + 1e-7).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import SolverError
from .affine import AffOps, VarLayout, svec_index, svec_rows
from .blocks import BUILDERS, delay_scalars, lmi_margin
from .scaling import Plant

__all__ = ["GUESS_MARGIN", "SETTINGS", "ConicLMIProblem"]

#: Strictness margin of the min-delta solve [-] (scaled LMI units; docs/synthesis.md, sec. 6).
GUESS_MARGIN = 3e-5

#: Clarabel settings of every solve: one thread (the package limits BLAS to one, and a second
#: faer thread was slower on a shared 2-core machine); otherwise Clarabel's defaults, chordal
#: decomposition on (with it off the seed method's min-delta solve stops early, docs/synthesis.md).
SETTINGS: dict[str, Any] = {"max_threads": 1}

#: A solve that ends without an answer ("solver_error", "user_limit") is tried once more with these
#: settings over the problem's own: four times the iterations and ten times the static
#: regularisation. Such a status is no evidence either way (docs/synthesis.md sec. 6); the second
#: try's status is the one recorded.
RETRY_SETTINGS: dict[str, Any] = {"max_iter": 800, "static_regularization_constant": 1e-7}
#: Statuses that say nothing about feasibility.
INCONCLUSIVE = ("solver_error", "user_limit")

# Clarabel's statuses in cvxpy's words, so that both paths report the same
_STATUS = {
    "Solved": "optimal",
    "AlmostSolved": "optimal_inaccurate",
    "PrimalInfeasible": "infeasible",
    "AlmostPrimalInfeasible": "infeasible_inaccurate",
    "DualInfeasible": "unbounded",
    "AlmostDualInfeasible": "unbounded_inaccurate",
    "MaxIterations": "user_limit",
    "MaxTime": "user_limit",
}


def _clarabel() -> Any:
    try:
        import clarabel
    except ImportError as exc:  # pragma: no cover - depends on the machine
        msg = "the LMI methods need the clarabel SDP solver: pip install clarabel"
        raise SolverError(msg, solver="CLARABEL") from exc
    return clarabel


class ConicLMIProblem:
    """min delta s.t. the LMIs(delta) <= -margin I and delta >= delta_lb, as Clarabel data.

    The interface of :class:`~.problem.LMIProblem` (``guess``, ``check``, ``solves``,
    ``statuses``, ``solve_time``), so that the gamma bisection, the delay search and the
    eps_d search drive either.

    Parameters
    ----------
    method : {"seed", "brl", "wirtinger"}
        The LMI method (:data:`~.blocks.BUILDERS`).
    plants : sequence of Plant
        The scaled vertex plants.
    umax : float or None
        Bound on the scaled input |v_s| [-]; None: no input bound.
    eps : float
        Energy level epsilon of the peak bounds [-].
    margin : float
        Strictness of the feasibility solves, blocks <= -margin I [-] (scaled units).
    guess_margin : float or None
        Strictness t_g of the min-delta solve [-]; None (or <= ``margin``): the
        two-solve scheme of the cvxpy path (the guess is a value only, every check a solve).
    settings : dict, optional
        Clarabel settings (default :data:`SETTINGS`).
    **opts
        To the block builder (``rho``, ``qbar`` of "seed").

    Attributes
    ----------
    layout : VarLayout
        Where each variable sits in the solver vector.
    solves : int
        Clarabel solves so far.
    solve_time : float
        Wall time of those solves and of building their data [s].
    statuses : list of str
        The status of each solve (cvxpy's words; "solver_error" when Clarabel failed).

    Raises
    ------
    ValueError
        For an unknown method.
    SolverError
        If clarabel is not installed.
    """

    #: Keep an ``optimal_inaccurate`` min-delta point for :meth:`check` (its blocks are
    #: rebuilt in numpy and must be negative definite, so the status does not enter the
    #: proof). Off for designs: their K comes from the point, and today's designs stay as
    #: they are; on for the fixed-K certificate (``certificate.ConicFixedGainProblem``).
    TRUST_INACCURATE_POINT = False

    def __init__(
        self,
        method: str,
        plants: Sequence[Plant],
        umax: float | None,
        eps: float,
        margin: float = 1e-8,
        *,
        guess_margin: float | None = GUESS_MARGIN,
        settings: dict[str, Any] | None = None,
        **opts: Any,
    ):
        if method not in BUILDERS:
            raise ValueError(f"method must be one of {tuple(BUILDERS)}, got {method!r}")
        _clarabel()
        self.method, self.plants, self.umax, self.eps, self.opts = method, list(plants), umax, float(eps), opts
        self.margin = float(margin)
        self.guess_margin = None if guess_margin is None or guess_margin <= margin else float(guess_margin)
        self.settings = dict(SETTINGS if settings is None else settings)
        p0 = self.plants[0]
        self.layout = VarLayout(method, p0.A.shape[0], p0.B.shape[1], p0.B1.shape[1], len(self.plants))
        self.i_delta = self.layout.spec["delta"][0]
        self._data: dict[tuple, dict[str, Any]] = {}
        self._points: dict[tuple, tuple[np.ndarray, str]] = {}  # (tau, eps_d) -> kept min-delta point, its status
        self.solves = 0
        self.solve_time = 0.0
        self.statuses: list[str] = []
        self.retries = 0

    def data(self, tau: float, eps_d: float | None = None) -> dict[str, Any]:
        """Clarabel's data at a delay and slack (kept for this problem's later solves at the same pair).

        Parameters
        ----------
        tau, eps_d : float
            Delay and Wirtinger's descriptor slack (None: the default rule) in scaled time [-].

        Returns
        -------
        dict
            "P", "q", "A" (scipy CSC), "b0" (margin 0 and delta_lb 0), "diag" (1 on the rows of
            PSD diagonal entries: b = b0 - margin diag), "cones" and "names" (one per PSD cone).
        """
        key = (float(tau), eps_d)
        if key in self._data:
            return self._data[key]
        clarabel = _clarabel()
        L = self.layout
        V = {name: L.aff(name) for name in L.spec if name != "delta"}
        sc = delay_scalars(self.method, tau, eps_d)
        lib = AffOps(L.N)
        blocks = BUILDERS[self.method](V, self.plants, sc, L.aff("delta"), self.umax, self.eps, lib, **self.opts)
        A0 = np.zeros((1, L.m))
        A0[0, self.i_delta] = -1.0  # -delta + s = -delta_lb  <=>  s = delta - delta_lb >= 0
        rows_A, rows_b, rows_d = [A0], [np.zeros(1)], [np.zeros(1)]
        cones, names = [clarabel.NonnegativeConeT(1)], []
        for name, M in blocks:
            Ab, bb = svec_rows(M)
            ii, jj, _ = svec_index(M.shape[0])
            rows_A.append(Ab)
            rows_b.append(bb)
            rows_d.append((ii == jj).astype(float))
            cones.append(clarabel.PSDTriangleConeT(M.shape[0]))
            names.append(name)
        A = sp.csc_matrix(np.vstack(rows_A))
        A.eliminate_zeros()
        q = np.zeros(L.m)
        q[self.i_delta] = 1.0
        out = dict(
            P=sp.csc_matrix((L.m, L.m)),
            q=q,
            A=A,
            b0=np.concatenate(rows_b),
            diag=np.concatenate(rows_d),
            cones=cones,
            names=names,
        )
        self._data[key] = out
        return out

    def solve_data(
        self, delta_lb: float, margin: float, tau: float, eps_d: float | None
    ) -> tuple[str, np.ndarray | None, np.ndarray | None]:
        """One Clarabel solve of min delta s.t. blocks <= -margin I, delta >= delta_lb.

        Parameters
        ----------
        delta_lb : float
            Lower bound of delta = gamma^2 [1/s^2].
        margin : float
            Strictness of every block [-].
        tau, eps_d : float
            As in :meth:`data`.

        Returns
        -------
        status : str
            cvxpy's word for Clarabel's status ("solver_error" if it raised or stopped on a numerical error).
        x, z : numpy.ndarray or None
            The primal vector and the duals of the rows (None on a solver error).
        """
        clarabel = _clarabel()
        t0 = time.perf_counter()
        D = self.data(tau, eps_d)
        b = D["b0"] - margin * D["diag"]
        b[0] = -float(delta_lb)
        status, x, z = self._clarabel_solve(clarabel, D, b, self.settings)
        if status in INCONCLUSIVE:
            self.retries += 1
            status, x, z = self._clarabel_solve(clarabel, D, b, {**self.settings, **RETRY_SETTINGS})
        self.solve_time += time.perf_counter() - t0
        self.solves += 1
        self.statuses.append(status)
        return status, x, z

    @staticmethod
    def _clarabel_solve(clarabel: Any, D: dict[str, Any], b: np.ndarray, settings: dict[str, Any]) -> tuple:
        """One Clarabel call: (status, x, z); a raise or a numerical stop is "solver_error" with no vectors."""
        st = clarabel.DefaultSettings()
        st.verbose = False
        for k, v in settings.items():
            setattr(st, k, v)
        try:
            sol = clarabel.DefaultSolver(D["P"], D["q"], D["A"], b, D["cones"], st).solve()
        except Exception:  # a solver failure counts as infeasible (conservative), as on the cvxpy path
            return "solver_error", None, None
        status = _STATUS.get(str(sol.status), "solver_error")
        return status, np.asarray(sol.x, float), np.asarray(sol.z, float)

    def values(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """The variables (keyed as :func:`~.blocks.make_variables`) at a solver vector.

        Parameters
        ----------
        x : numpy.ndarray
            The solver vector [-].

        Returns
        -------
        dict of str to numpy.ndarray
            Scaled coordinates, delta left out.
        """
        V = self.layout.values(x)
        V.pop("delta")
        return V

    def guess(self, tau: float, eps_d: float | None = None) -> float | None:
        """min delta: a starting guess, extrapolated to the feasibility margin; its point is kept.

        Parameters
        ----------
        tau : float
            Delay in scaled time [-].
        eps_d : float, optional
            Wirtinger's descriptor slack in scaled time [-] (default rule when None).

        Returns
        -------
        float or None
            delta(t_g) - (t_g - margin) sum_i tr Z_i [1/s^2] (delta itself in the two-solve
            scheme), or None if the solve gave no usable value.
        """
        t_g = self.guess_margin or self.margin
        status, x, z = self.solve_data(0.0, t_g, tau, eps_d)
        if status not in ("optimal", "optimal_inaccurate") or x is None or z is None or not np.all(np.isfinite(x)):
            return None
        d = float(x[self.i_delta])
        if self.guess_margin is not None:
            # An optimal_inaccurate point is a guess only (the check solves) unless the problem
            # trusts its numpy rebuild alone (TRUST_INACCURATE_POINT): the rebuild is the proof.
            if status == "optimal" or self.TRUST_INACCURATE_POINT:
                self._points[(float(tau), eps_d)] = (x, status)
            d -= (t_g - self.margin) * float(z[self.data(tau, eps_d)["diag"] > 0].sum())
        return d if math.isfinite(d) and d > 0 else None

    def _rebuilt(self, x: np.ndarray, delta: float, tau: float, eps_d: float | None) -> tuple[dict, float]:
        V = self.values(x)
        marg, _ = lmi_margin(self.method, V, self.plants, tau, float(delta), self.umax, self.eps, eps_d, **self.opts)
        return V, marg

    def check(self, delta: float, tau: float, eps_d: float | None = None) -> tuple[bool, str, dict | None, float]:
        """Is gamma^2 = delta certified at delay tau?  Feasible only if the rebuilt blocks are negative definite.

        The kept min-delta point (if any) is rebuilt first; otherwise, or if it fails, the
        feasibility problem (delta >= delta_lb, blocks <= -margin I) is solved and its point rebuilt.

        Parameters
        ----------
        delta : float
            gamma^2 to test [1/s^2].
        tau : float
            Delay in scaled time [-].
        eps_d : float, optional
            Wirtinger's descriptor slack in scaled time [-] (default rule when None).

        Returns
        -------
        feasible : bool
            True if a point with delta <= delta (1 + 1e-7) has every rebuilt block negative definite.
        status : str
            The status of the solve that gave the point.
        V : dict or None
            The variables' values (None when unusable).
        margin : float
            The worst eigenvalue of the rebuilt blocks [-] (nan without values).
        """
        kept = self._points.get((float(tau), eps_d))
        if kept is not None and kept[0][self.i_delta] <= delta * (1 + 1e-7):
            V, marg = self._rebuilt(kept[0], delta, tau, eps_d)
            if marg < 0:
                return True, kept[1], V, marg
        status, x, _z = self.solve_data(delta, self.margin, tau, eps_d)
        if status not in ("optimal", "optimal_inaccurate") or x is None or not np.all(np.isfinite(x)):
            return False, status, None, math.nan
        if x[self.i_delta] > delta * (1 + 1e-7):
            return False, status, None, math.nan
        V, marg = self._rebuilt(x, delta, tau, eps_d)
        return marg < 0, status, V, marg
