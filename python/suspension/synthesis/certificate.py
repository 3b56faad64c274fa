"""A certificate for a given master gain: the delay-dependent LMIs with K fixed (docs/tuning.md sec. 5).

With K fixed, the synthesis LMIs of :mod:`.blocks` are linear in the Lyapunov-Krasovskii
variables alone once K_bar, the synthesis' K X (Wirtinger) or K P_bar (seed), is tied to
the fixed gain: K_bar = K_s X (or K_s P_bar), a linear equality. So the problem is convex
and :func:`certify` finds the smallest certified gamma over the whole mass box by the same
bisection as the synthesis (:func:`~.problem.bisect_gamma`), with the same LMI builders, so
the gamma ``design_master`` certified for its own K is certifiable here by construction.
Every accepted point (an inaccurate solve's too) is rebuilt in numpy with K_bar := K_s X
exactly, so the certificate is for the given K, not for a nearby gain.

A gain that is unstable at a vertex of the box at the delay is refused before any solve
(``analysis.rightmost_root_dde``): no Lyapunov-Krasovskii certificate can exist for it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import analysis as an
from .. import defaults
from ..errors import InfeasibleDesignError
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from .blocks import NumpyOps
from .design import check_spec
from .fixedgain import ConicFixedGainProblem, FixedGainProblem
from .legendre import MAX_ORDER, check_order, positivity, solve_legendre
from .problem import bisect_gamma
from .scaling import Plant, Scaling

__all__ = [
    "AUTO_GAIN",
    "AUTO_RATIO",
    "CERTIFY_METHODS",
    "Certificate",
    "FixedGainProblem",
    "ConicFixedGainProblem",
    "certify",
]

#: The Lyapunov-Krasovskii conditions :func:`certify` can use with K fixed.
CERTIFY_METHODS = ("wirtinger", "seed", "legendre")

#: ``order="auto"`` stops at the first order within this factor of the vertices' swept norm [-]...
AUTO_RATIO = 1.02

#: ... or at the first order that lowers the level by less than this fraction [-].
AUTO_GAIN = 5e-3


@dataclass(frozen=True, eq=False)
class Certificate:
    """The result of :func:`certify`: a certified gamma for a fixed K, or why there is none.

    Attributes
    ----------
    K : numpy.ndarray
        The gain (5,) [m*sqrt(Pa) per state unit].
    delay : float
        The constant input delay [s].
    method : str
        "wirtinger", "seed" or "legendre": the condition used.
    gamma : float or None
        The certified H-infinity level from road velocity dxr/dt to body acceleration over
        the whole mass box [1/s] (within ``rtol`` above the smallest certifiable); None: no
        certificate.
    reason : str
        What was certified, or why nothing was (an unstable vertex, an infeasible LMI).
    peak_holds : bool
        True when the energy-to-peak bounds (28)-(29) were certified together with gamma.
    peak_bounds : dict or None
        With ``peak_holds``, for road velocities of energy ||dxr/dt||_2^2 <= eps / gamma^2 from
        rest: "deflection" [m], "tire_load_ratio" [-], "force" [N] (only with fmax), "u" (|K x|
        [m*sqrt(Pa)]) and "energy" (eps / gamma^2 [m^2/s]).
    lmi_margin : float
        Worst eigenvalue of the blocks rebuilt in numpy with the fixed K [-] (scaled; < 0);
        nan without a certificate.
    solve_time : float
        Wall time of the call [s].
    solves : int
        SDP solves [-].
    statuses : tuple of str
        The solver's status of each solve.
    variables : dict
        The LMI variables of the certificate, scaled coordinates (K is K_s X or K_s P_bar).
    scaling : Scaling or None
        The coordinates of ``variables``.
    order : int
        The Bessel-Legendre order N of ``method="legendre"`` (0 for the others).
    """

    K: np.ndarray
    delay: float
    method: str
    gamma: float | None
    reason: str
    peak_holds: bool = False
    peak_bounds: dict[str, float] | None = None
    lmi_margin: float = math.nan
    solve_time: float = 0.0
    solves: int = 0
    statuses: tuple[str, ...] = ()
    variables: dict[str, Any] = field(default_factory=dict, repr=False)
    scaling: Scaling | None = field(default=None, repr=False)
    order: int = 0

    @property
    def certified(self) -> bool:
        """True when a gamma was certified."""
        return self.gamma is not None

    def summary(self) -> str:
        """One line: gamma (or "no certificate") and the reason, then the peak bounds."""
        head = f"certified gamma {self.gamma:.6g}" if self.gamma is not None else "no certificate"
        s = f"{head}: {self.reason} ({self.solves} solves, {self.solve_time:.3g} s)"
        if self.peak_bounds:
            s += "\npeak bounds: " + ", ".join(f"{k} {v:.4g}" for k, v in self.peak_bounds.items())
        return s

    def as_dict(self) -> dict[str, Any]:
        """The numbers as plain data (JSON): K, delay, method, gamma, reason, peak bounds, margin, time."""
        return {
            "K": [float(v) for v in self.K],
            "delay": self.delay,
            "method": self.method,
            "gamma": self.gamma,
            "certified": self.certified,
            "reason": self.reason,
            "peak_holds": self.peak_holds,
            "peak_bounds": None if self.peak_bounds is None else dict(self.peak_bounds),
            "lmi_margin": self.lmi_margin,
            "solve_time": self.solve_time,
            "solves": self.solves,
            "order": self.order,
        }


def _unstable(K: np.ndarray, car, actuator, uncertainty, delay: float) -> list[str]:
    out = []
    for ms, mu in uncertainty.vertices(car):
        m = an.linear_model(car, actuator, ms, mu)
        r = an.rightmost_root_dde(m.A, m.loop(K), delay)
        if r.real >= 0:
            out.append(f"rightmost root {r.real:+.4g}{r.imag:+.4g}j at (ms={ms:g} kg, mu={mu:g} kg)")
    return out


def _peak_bounds(V: dict, method: str, plants: Sequence[Plant], Ks, sc: Scaling, eps, gamma, zmax, fmax) -> dict:
    """The peak bounds of the certificate's W: |z2_j| <= sqrt(eps C2j W^-1 C2j'), |v| <= sqrt(eps K W^-1 K')."""
    if method == "wirtinger":
        X = V["X"]
        Wi = X @ np.linalg.inv(0.5 * (V["W"] + V["W"].T)) @ X.T
    else:
        Wi = 0.5 * (V["P"] + V["P"].T)
    rows: dict[int, float] = {}
    for p in plants:
        for j in range(p.C2.shape[0]):
            c = p.C2[j]
            rows[j] = max(rows.get(j, 0.0), math.sqrt(max(eps * float(c @ Wi @ c), 0.0)))
    out = {"deflection": rows[0] * zmax, "tire_load_ratio": rows[1]}
    if fmax is not None and 2 in rows:
        out["force"] = rows[2] * fmax
    out["u"] = sc.su * math.sqrt(max(eps * float((Ks @ Wi @ Ks.T)[0, 0]), 0.0))
    out["energy"] = eps / gamma**2
    return out


def _solve(prob: FixedGainProblem, tau_s: float, gamma: float | None, gamma_hi: float, rtol: float, eps_d):
    """(gamma, V, margin) or None: the bisection, or one check at a given gamma."""
    if gamma is not None:
        ok, _st, V, marg = prob.check(float(gamma) ** 2, tau_s, eps_d)
        return (float(gamma), V, marg) if ok else None
    d0 = prob.guess(tau_s, eps_d)
    g, _st, V, marg = bisect_gamma(prob, tau_s, gamma_hi, rtol, None if d0 is None else math.sqrt(d0), eps_d)
    return None if g is None else (float(g), V, marg)


def _conic_backend(solver: str, backend: str | None) -> bool:
    """True for the direct Clarabel path; the same rule as :func:`~.problem.make_problem`."""
    clarabel = str(solver).upper() == "CLARABEL"
    backend = ("conic" if clarabel else "cvxpy") if backend is None else backend
    if backend not in ("conic", "cvxpy"):
        raise ValueError(f"certify backend must be 'conic' or 'cvxpy', got {backend!r}")
    if backend == "conic" and not clarabel:
        raise ValueError(f"backend 'conic' builds Clarabel's data: it needs solver='CLARABEL', got {solver!r}")
    return backend == "conic"


def _legendre(K, delay, models, plants, Ks, sc: Scaling, order, lim: dict, rtol: float, t0: float):
    """certify(method="legendre"): the bracket from the vertices' swept norms, the hierarchy, the implied bounds."""
    auto = isinstance(order, str) and order == "auto"
    if not auto:
        try:
            order = check_order(order)
        except ValueError:
            raise ValueError(f"order must be an integer from 1 to {MAX_ORDER} or 'auto', got {order!r}") from None
    # A sweep samples the frequency axis, so its peak is below every vertex's norm and so below
    # any certificate: a level below it is uncertifiable and only brackets the bisection.
    swept = max(an.hinf_norm_dde(m.A, m.loop(K), m.B1, m.C1, delay, m.D1 @ K.reshape(1, -1))[0] for m in models)
    if not auto:
        return _legendre_order(K, delay, plants, Ks, sc, order, lim, rtol, t0, swept)
    # order="auto": raise N while the level is loose against the sweep and the last order paid
    best, levels = None, list[str]()
    for n in range(1, MAX_ORDER + 1):
        c = _legendre_order(K, delay, plants, Ks, sc, n, lim, rtol, t0, swept)
        levels.append(f"N = {n}: " + ("none" if c.gamma is None else f"{c.gamma:.5g}"))
        prev = None if best is None else best.gamma
        if c.gamma is not None and (prev is None or c.gamma < prev):
            best = c
        if best is not None and best.gamma <= AUTO_RATIO * swept:
            break
        if prev is not None and c.gamma is not None and c.gamma > (1 - AUTO_GAIN) * prev:
            break
    chosen = best if best is not None else c
    why = f"{chosen.reason}; order {chosen.order} chosen automatically ({', '.join(levels)}; swept norm {swept:.5g})"
    return dataclasses.replace(chosen, reason=why, solve_time=time.perf_counter() - t0)


def _legendre_order(K, delay, plants, Ks, sc: Scaling, order: int, lim: dict, rtol: float, t0: float, swept: float):
    """One order of certify(method="legendre")."""
    lo = (1 - 1e-4) * swept if lim["gamma"] is None else 0.999 * float(lim["gamma"])
    hi = lim["gamma_hi"] if lim["gamma"] is None else float(lim["gamma"])
    sol = solve_legendre(plants, Ks, delay / sc.t0, order, lo, hi, rtol)
    what = f"Bessel-Legendre order {order} with K fixed, over the mass box at delay {delay * 1e3:.4g} ms"
    if sol.gamma is None:
        why = f"the {what} are infeasible up to gamma = {hi:g} (the LMI is only sufficient)"
        return Certificate(K, delay, "legendre", None, why, solve_time=time.perf_counter() - t0, solves=sol.solves,
                           statuses=sol.statuses, order=order)  # fmt: skip
    n, energy = len(K), lim["eps"] / sol.gamma**2
    Wi = [_implied_gram(sol.variables, k, delay / sc.t0, order, n) for k in range(len(plants))]
    rows = [max(math.sqrt(max(lim["eps"] * float(p.C2[j] @ W @ p.C2[j]), 0.0)) for p, W in zip(plants, Wi))
            for j in range(plants[0].C2.shape[0])]  # fmt: skip
    u = sc.su * max(math.sqrt(max(lim["eps"] * float((Ks @ W @ Ks.T)[0, 0]), 0.0)) for W in Wi)
    bounds = {"deflection": rows[0] * lim["zmax"], "tire_load_ratio": rows[1], "u": u, "energy": energy}
    if lim["fmax"] is not None and len(rows) > 2:
        bounds["force"] = rows[2] * lim["fmax"]
    holds = max(rows) <= 1 and (lim["umax"] is None or u <= lim["umax"])  # the rows are normalised by their bounds
    why = f"{what}; the peak bounds are implied by its functional, not imposed" + ("" if holds else " (not all met)")
    return Certificate(K, delay, "legendre", sol.gamma, why, holds, bounds, sol.margin, time.perf_counter() - t0,
                       sol.solves, sol.statuses, sol.variables, sc, order)  # fmt: skip


def _implied_gram(vals: dict, k: int, h: float, order: int, n: int) -> np.ndarray:
    """W_k^-1 of the bound V >= x' W_k x that the functional of vertex k gives (scaled).

    V_N >= xi' Q xi with Q = P + (1/h) diag(0, S, 3 S, ..., (2N - 1) S) (Bessel's inequality on
    the S integral), and xi' Q xi >= x' W x with W the Schur complement of Q on x. From rest,
    V(t) <= gamma^2 ||w||^2, so |c' x(t)|^2 <= gamma^2 ||w||^2 c' W^-1 c; over the box the worst
    vertex bounds it (W is concave in the vertex weights, its inverse convex).

    Parameters
    ----------
    vals : dict
        The numpy variables of a solution (P_k, S_k).
    k : int
        The vertex.
    h : float
        The scaled delay [-].
    order, n : int
        N and the number of states [-].

    Returns
    -------
    numpy.ndarray
        (n, n) W_k^-1, scaled coordinates.
    """
    Q = positivity(vals[f"P_{k}"], vals[f"S_{k}"], h, order, n, NumpyOps)
    Q = 0.5 * (Q + Q.T)
    W = Q[:n, :n] - Q[:n, n:] @ np.linalg.solve(Q[n:, n:], Q[n:, :n])
    return np.linalg.inv(0.5 * (W + W.T))


def _check_args(K: np.ndarray, method: str, delay: float, gamma: float | None) -> None:
    if K.shape != (5,) or not np.all(np.isfinite(K)):
        raise ValueError(f"K must be 5 finite gains [m*sqrt(Pa) per state unit], got {K!r}")
    if method not in CERTIFY_METHODS:
        raise ValueError(f"certify method must be one of {CERTIFY_METHODS}, got {method!r}")
    if not delay > 0:
        raise ValueError(f"a delay-dependent certificate needs delay > 0 s, got {delay!r}")
    if gamma is not None and not (math.isfinite(gamma) and gamma > 0):
        raise ValueError(f"gamma must be finite and > 0 [1/s], got {gamma!r}")


def certify(
    K: npt.ArrayLike,
    delay: float = defaults.DELAY,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    *,
    method: str = "wirtinger",
    zmax: float = defaults.ZMAX,
    umax: float | None = defaults.UMAX,
    eps: float = defaults.EPS,
    fmax: float | None = None,
    peak: bool = True,
    gamma: float | None = None,
    gamma_hi: float = 1e3,
    rtol: float | None = None,
    eps_d: float | None = None,
    solver: str = "CLARABEL",
    backend: str | None = None,
    order: int | str = 1,
) -> Certificate:
    """The smallest certified H-infinity level of the fixed gain v = K x over the whole mass box.

    Parameters
    ----------
    K : array_like
        Master gain (5,) [m*sqrt(Pa) per state unit] (v = K x, seed eq. 30).
    delay : float
        Constant input delay tau [s], > 0.
    car, actuator : QuarterCar, HydraulicActuator
        The model.
    uncertainty : Uncertainty
        The mass box [kg]; its four vertices enter the LMIs, which then hold on the whole box.
    method : {"wirtinger", "seed", "legendre"}
        The condition: the Wirtinger-based functional or the seed's corrected Theorem 2
        (docs/synthesis.md sec. 3, 5), with K fixed; or the Bessel-Legendre hierarchy of
        order ``order`` with a full Finsler slack (sec. 13: the H-infinity level alone, the
        peak bounds implied by its functional; ``peak``, ``eps_d``, ``solver`` and ``backend``
        do not apply).
    zmax : float
        Deflection bound of the first peak row [m].
    umax : float or None
        Bound on |K x| of (29) [m*sqrt(Pa)]; None drops it.
    eps : float
        Energy level epsilon of (28)-(29) [-].
    fmax : float, optional
        Force bound of an extra peak row [N].
    peak : bool
        Impose (28)-(29) with the H-infinity LMI, as the synthesis does; when that is
        infeasible, gamma is certified without them (``peak_holds`` False).
    gamma : float, optional
        Check this level only [1/s] (one solve) instead of searching the smallest.
    gamma_hi : float
        Largest gamma tried [1/s].
    rtol : float, optional
        Relative tolerance of the gamma bisection [-] (default 1e-3; 2.5e-3 for "legendre",
        whose every solve costs more and whose level is then within 0.25 % of its order's best).
    eps_d : float, optional
        Wirtinger's descriptor slack [s] (default 3 delay, as the synthesis).
    solver : str
        SDP solver: "CLARABEL" (default), or any cvxpy SDP solver with ``backend="cvxpy"``.
    backend : {"conic", "cvxpy"}, optional
        "conic" builds Clarabel's data directly (one solve per bisection step, no cvxpy
        canonicalisation); "cvxpy" builds a cvxpy problem. Default: "conic" for Clarabel,
        "cvxpy" otherwise.
    order : int or "auto"
        The Bessel-Legendre order N of ``method="legendre"``, 1 to ``legendre.MAX_ORDER``; "auto"
        raises N from 1 until the level is within ``AUTO_RATIO`` of the vertices' swept norm or
        an order lowers it by less than ``AUTO_GAIN`` (each order's level is a valid certificate;
        the lowest is returned, its ``order`` the chosen N, its ``reason`` the levels seen).

    Returns
    -------
    Certificate
        ``gamma`` None with the reason when the gain is unstable at a vertex or the LMI is
        infeasible (the LMI is only sufficient).

    Raises
    ------
    ValueError
        Bad arguments (naming them).
    SolverError
        If cvxpy or the solver is missing.
    """
    t0 = time.perf_counter()
    conic = _conic_backend(solver, backend)
    K = np.asarray(K, float).ravel()
    _check_args(K, method, float(delay), gamma)
    check_spec(uncertainty, car, delay, zmax, umax, eps, fmax, "wirtinger" if method == "legendre" else method)
    delay = float(delay)
    bad = _unstable(K, car, actuator, uncertainty, delay)
    if bad:
        why = f"unstable at delay {delay * 1e3:.4g} ms: " + ", ".join(bad) + "; no certificate can exist"
        return Certificate(K, delay, method, None, why, solve_time=time.perf_counter() - t0)
    models = [an.linear_model(car, actuator, ms, mu, zmax=zmax, fmax=fmax) for ms, mu in uncertainty.vertices(car)]
    sc = Scaling.for_plants(models, umax, t0=delay)
    plants = [sc.plant(m) for m in models]
    Ks = sc.scale_gain(K).reshape(1, -1)
    tau_s, eps_ds = delay / sc.t0, None if eps_d is None else float(eps_d) / sc.t0
    if method == "legendre":
        lim = {"zmax": zmax, "umax": umax, "fmax": fmax, "eps": eps, "gamma": gamma, "gamma_hi": gamma_hi}
        return _legendre(K, delay, models, plants, Ks, sc, order, lim, 2.5e-3 if rtol is None else rtol, t0)
    solves, statuses = 0, list[str]()
    for with_peak in (True, False) if peak else (False,):
        used = plants if with_peak else [Plant.make(p.A, p.B, p.B1, p.C1, p.D1) for p in plants]
        umax_s = None if (umax is None or not with_peak) else float(umax) / sc.su
        prob: Any = (
            ConicFixedGainProblem(method, used, Ks, umax_s, eps, 1e-8)
            if conic
            else FixedGainProblem(method, used, Ks, umax_s, eps, solver, 1e-8)
        )
        try:
            res = _solve(prob, tau_s, gamma, gamma_hi, 1e-3 if rtol is None else rtol, eps_ds)
        except InfeasibleDesignError:  # pragma: no cover - bisect_gamma returns None instead
            res = None
        solves, statuses = solves + prob.solves, statuses + list(prob.statuses)
        if res is not None:
            g, V, marg = res
            bounds = _peak_bounds(V, method, plants, Ks, sc, eps, g, zmax, fmax) if with_peak else None
            why = f"{method} LMIs with K fixed, over the mass box at delay {delay * 1e3:.4g} ms" + (
                "; (28)-(29) hold" if with_peak else ("; (28)-(29) not certified" if peak else "")
            )
            return Certificate(
                K,
                delay,
                method,
                g,
                why,
                with_peak,
                bounds,
                float(marg),
                time.perf_counter() - t0,
                solves,
                tuple(statuses),
                V,
                sc,
            )
    what = f"gamma = {gamma:g}" if gamma is not None else f"any gamma <= {gamma_hi:g}"
    why = (
        f"the {method} LMIs with K fixed are infeasible for {what} at delay {delay * 1e3:.4g} ms "
        "(the loop is stable at the vertices; the LMI is only sufficient)"
    )
    return Certificate(
        K, delay, method, None, why, solve_time=time.perf_counter() - t0, solves=solves, statuses=tuple(statuses)
    )
