"""The certified gamma of a design method against the delay."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from ..errors import InfeasibleDesignError

__all__ = ["GammaDelayCurve", "gamma_vs_delay"]


@dataclass(frozen=True)
class GammaDelayCurve:
    """Certified gamma per delay of one method; nan where the method found no certificate.

    Attributes
    ----------
    delays : numpy.ndarray
        The delays tried [s], sorted.
    gammas : numpy.ndarray
        Certified H-infinity level from dxr/dt to z1 [1/s] at each delay; nan where none.
    largest_delay : float
        The largest certifiable delay found [s] (bisected; 0 if no delay was feasible).
    """

    delays: np.ndarray
    gammas: np.ndarray
    largest_delay: float


def gamma_vs_delay(
    design: Callable[[float], float | None],
    delays: npt.ArrayLike,
    *,
    refine: int = 6,
) -> GammaDelayCurve:
    """Run ``design(delay) -> gamma`` over ``delays`` and bisect the largest certifiable delay.

    The largest delay is bisected (``refine`` steps) between the last feasible
    and the first infeasible delay of the (sorted) list; it is the largest
    feasible delay of the list if no infeasible delay follows it. Feasibility
    is assumed monotone in the delay (true of the Lyapunov-Krasovskii
    conditions here, whose feasible set shrinks as tau grows;
    docs/synthesis.md), which is what makes one bisection enough.

    Parameters
    ----------
    design : callable
        ``design(delay)`` with the delay in [s]: the certified gamma [1/s], or None / inf /
        nan, or it raises InfeasibleDesignError, when it finds no certificate.
    delays : array_like
        Delays to try [s] (any order).
    refine : int
        Bisection steps on the delay [-] (each one calls ``design``); 0: the grid only.

    Returns
    -------
    GammaDelayCurve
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
