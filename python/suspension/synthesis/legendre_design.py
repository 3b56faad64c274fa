"""``design_master(method="legendre")``: a gain and its Bessel-Legendre certificate by alternating LMIs.

docs/synthesis.md sec. 13.

The certificate of :mod:`.legendre` is an LMI in (M, P_k, S_k, R_k) for a fixed K, and, because
K enters the blocks only through M B K and D1 K, an LMI in (K, P_k, S_k, R_k) for a fixed slack
M. Alternating the two never raises the certified level: the K step takes the gain of largest
margin at the current level, where the current K with the current variables is feasible, and
the M step certifies the new K from scratch, with its numpy rebuild (one or two solves: the
steered search of :mod:`.level_search`). A K step whose gain is stable at the delay but not at
every shorter one (the certificate is for the constant delay; the package's verification asks
the whole interval) is pulled back along the segment from the current gain (half, then a
quarter of the way: the K step's LMI is convex, so the segment keeps an interpolated level),
and ends the iteration if neither point holds the interval. The start is the descriptor
Wirtinger synthesis (sec. 5) to 10 % in its level, whose gain the M step already certifies
within 0.2 % of its swept norm. A tighter start is no better: to 1 % it costs 0.2 s more and
ends three rounds within 0.3 % of the same level, and the min-delta optimum itself (one
solve) ends at 4.898 instead of 4.844 at 5 ms and stalls after one round at 1-2 ms. The
iteration stops when a round gains less than ``tol`` or after ``rounds``. Each returned level
is that of an M step, so the design carries the certificate of its own K, not of a nearby gain.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import analysis as an
from ..controllers import SEED_K
from ..errors import InfeasibleDesignError, SolverError
from .legendre import LegendreProblem, LegendreSelectors, LegendreSolution, solve_legendre
from .problem import lmi_design
from .scaling import Plant, Scaling

__all__ = ["ROUNDS", "TOL", "alternate", "legendre_branch"]

#: At most this many K steps [-]: three reach 4.84 at 5 ms in about 3 s, eight 4.81 in about 6 s
#: (docs/synthesis.md sec. 13).
ROUNDS = 3

#: Clarabel's settings for the Wirtinger start: only its gain is kept, and the M step proves it
#: anew, so the start needs no iterative refinement and no chordal decomposition (a third faster).
START_SETTINGS = {"max_threads": 1, "iterative_refinement_enable": False, "chordal_decomposition_enable": False}

#: Stop when a round lowers the certified level by less than this fraction [-].
TOL = 2e-3


def _certified(plants: Sequence[Plant], Ks: np.ndarray, h: float, order: int, hi: float) -> LegendreSolution | None:
    """The M step: the smallest level of Ks, bracketed below by its vertices' swept norm (None: unstable)."""
    swept = max(an.hinf_norm_dde(p.A, p.B @ Ks, p.B1, p.C1, h, p.D1 @ Ks)[0] for p in plants)
    if not math.isfinite(swept):
        return None
    lo = (1 - 1e-4) * swept  # one probe first: its tangent's root is the second's level if it fails
    sol = solve_legendre(plants, Ks, h, order, lo, max(hi, 1.02 * swept), 2.5e-3, (lo * 1.002,))
    return sol if sol.gamma is not None else None


def _margin_covers(plants: Sequence[Plant], Ks: np.ndarray, h: float) -> bool:
    """Is the loop stable for every delay in [0, h] at every vertex? (scaled time)"""
    return all(an.delay_margin_dde(p.A, p.B @ Ks) > h * (1 + 1e-6) for p in plants)


def _k_step(
    plants: Sequence[Plant], M: np.ndarray, h: float, sel: LegendreSelectors, gamma: float
) -> np.ndarray | None:
    """The K step: the gain of largest margin at the level ``gamma`` with the slack M fixed.

    Not the lowest level this M allows: the M step that follows re-certifies the gain from
    scratch, and the level it reaches is the same either way (docs/synthesis.md sec. 13), while
    the lowest level costs three pairs of solves and the margin one solve. The current gain with
    its variables is feasible at ``gamma``, so this probe fails only numerically; then a level
    0.2 % higher is tried (the M step decides whether the round gained).
    """
    prob = LegendreProblem(plants, h, sel, M=M)
    for level in (gamma, 1.002 * gamma):
        p = prob.probe(level)
        if p.ok:
            return np.asarray(p.payload[0]["K"], float)
    return None


def alternate(
    plants: Sequence[Plant],
    Ks: np.ndarray,
    h: float,
    order: int,
    gamma_hi: float,
    rounds: int = ROUNDS,
    tol: float = TOL,
) -> tuple[np.ndarray, LegendreSolution, list[float]]:
    """Alternate the M and K steps from the scaled gain ``Ks``.

    Parameters
    ----------
    plants : sequence of Plant
        The scaled vertices.
    Ks : numpy.ndarray
        (1, n) the start gain, scaled [-].
    h : float
        The scaled delay [-].
    order : int
        The Bessel-Legendre order N.
    gamma_hi : float
        The largest level tried for the start [1/s].
    rounds : int
        At most this many K steps [-].
    tol : float
        Stop when a round lowers the level by less than this fraction [-].

    Returns
    -------
    Ks : numpy.ndarray
        (1, n) the final scaled gain [-].
    solution : LegendreSolution
        Its certificate (the last accepted M step).
    history : list of float
        The certified level after each accepted step [1/s].

    Raises
    ------
    InfeasibleDesignError
        If the start gain is not certified up to ``gamma_hi``.
    """
    sol = _certified(plants, Ks, h, order, gamma_hi)
    if sol is None or sol.gamma is None:
        raise InfeasibleDesignError(
            f"the start gain is not certified by Bessel-Legendre order {order} up to gamma {gamma_hi:g}",
            method="legendre",
        )
    history = [sol.gamma]
    sel = LegendreSelectors.make(order, plants[0].A.shape[0], plants[0].B1.shape[1])
    for _ in range(rounds):
        K_new = _k_step(plants, sol.variables["M"], h, sel, sol.gamma)
        if K_new is not None and not _margin_covers(plants, K_new, h):
            # stable at h only (the certificate is for the constant delay h, the package asks [0, h]):
            # back along the segment, which the K step's LMI holds at the interpolated level
            K_new = next(
                (k for k in (Ks + f * (K_new - Ks) for f in (0.5, 0.25)) if _margin_covers(plants, k, h)), None
            )
            if K_new is None:
                break
        new = None if K_new is None else _certified(plants, K_new, h, order, sol.gamma * (1 + 1e-9))
        if K_new is None or new is None or new.gamma is None or not new.gamma < sol.gamma:
            break
        before = sol.gamma
        Ks, sol = K_new, new
        history.append(new.gamma)
        if new.gamma > before * (1 - tol):
            break
    return np.asarray(Ks, float), sol, history


def legendre_branch(
    plants: list[Plant],
    sc: Scaling,
    delay: float,
    umax_s: Any,
    eps: float,
    solver: str,
    gamma_hi: float,
    order: int,
    rounds: int = ROUNDS,
) -> dict[str, Any]:
    """``design_master``'s branch for ``method="legendre"``: the Wirtinger start, then :func:`alternate`.

    Parameters
    ----------
    plants : list of Plant
        The scaled vertices.
    sc : Scaling
        Their coordinates.
    delay : float
        The delay [s], > 0.
    umax_s, eps, solver, gamma_hi
        As ``design_master``'s (the start's LMI design uses them).
    order : int
        The Bessel-Legendre order N.
    rounds : int
        At most this many K steps [-].

    Returns
    -------
    dict
        K, gamma, variables, status, certificate, solver, notes (as the other branches), order.
    """
    if not delay > 0:
        raise ValueError(f"method 'legendre' needs a delay > 0 s, got {delay!r}")
    t0 = time.perf_counter()
    K0 = None
    try:
        kw: dict[str, Any] = dict(method="wirtinger", umax=umax_s, eps=eps, solver=solver, gamma_hi=gamma_hi, rtol=1e-1)
        kw["backend"] = "conic-2" if solver.upper() == "CLARABEL" else "cvxpy"
        if kw["backend"] == "conic-2":
            kw["settings"] = START_SETTINGS
        K0 = lmi_design(plants, delay / sc.t0, **kw)["K"]
    except (InfeasibleDesignError, SolverError):
        K0 = sc.scale_gain(SEED_K)
    Ks, sol, history = alternate(plants, np.asarray(K0, float).reshape(1, -1), delay / sc.t0, order, gamma_hi, rounds)
    steps = " -> ".join(f"{g:.4g}" for g in history)
    return dict(
        K=sc.unscale_gain(Ks),
        gamma=float(sol.gamma),  # type: ignore[arg-type]
        variables=dict(sol.variables),
        status=f"certified by Bessel-Legendre order {order} after {len(history) - 1} K steps ({steps})",
        certificate=True,
        solver="Clarabel (alternating LMIs)",
        notes=(
            f"Bessel-Legendre order {order} with one Finsler slack, K and slack alternated from the Wirtinger "
            f"design ({time.perf_counter() - t0:.1f} s); the H-infinity level alone: the peak bounds (28)-(29) "
            "are not imposed"
        ),
        order=order,
    )
