"""The lowest certified level of a convex LMI family: bisection steered by the dual's tangent.

docs/synthesis.md sec. 13. The feasibility problems of :mod:`.legendre` are "max t such that
every block <= -t I, t <= 1" at a fixed delta = gamma^2. Their optimal margin t(delta) is concave
and non-decreasing in delta (delta enters the right-hand side affinely, and a larger delta only
relaxes the H-infinity block), and the solver's dual of the row that fixes delta is its slope.
In exact arithmetic the tangent's root would bound the level from below; near the boundary,
though, the margins are about 1e-7, the solver's own tolerance, and the bound fails by that much
(the direct search's gain at order 3: a tangent root of 5.463 where 5.430 is certified). So the
tangent and the secant only **place** the probes: the stopping rule is the bisection's, an
accepted level within ``rtol`` of one the check refused (or of the given lower end), and only
the numpy rebuild of a probe's variables accepts a level. Two levels are probed at a time, on
either side of the estimated root (Clarabel releases the GIL and runs single-threaded here:
the pair costs about 1.25 times one solve on two cores), so a good estimate closes the bracket
in one step; a step that does not halve it is followed by a plain split in three.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from typing import Any

__all__ = ["MAX_PROBES", "Probe", "lowest_level"]

#: Stop after this many probes whatever the bracket (the bisection's budget, and a guard
#: against a solver whose duals mislead).
MAX_PROBES = 24


@dataclass(frozen=True, eq=False)
class Probe:
    """One solve at a level and what it says.

    Attributes
    ----------
    gamma : float
        The level [1/s].
    ok : bool
        The numpy rebuild of the solver's variables accepted it.
    t : float
        The solver's optimal margin (nan without a solution) [-].
    slope : float
        d t / d gamma^2 from the dual (nan without one) [s^2].
    payload : object
        What the caller keeps of an accepted level (the variables, the margin).
    status : str
        The solver's status.
    """

    gamma: float
    ok: bool
    t: float = math.nan
    slope: float = math.nan
    payload: Any = None
    status: str = ""

    def tangent_root(self) -> float | None:
        """The level where the tangent at this probe reaches t = 0: a lower bound [1/s] (None: no tangent)."""
        if not (math.isfinite(self.t) and math.isfinite(self.slope) and self.slope > 0):
            return None
        root = self.gamma**2 - self.t / self.slope
        return math.sqrt(root) if root > 0 else None


@dataclass
class _Bracket:
    lo: float
    hi: float
    best: Probe | None = None
    probes: list[Probe] = field(default_factory=list)
    refused: Probe | None = None

    def absorb(self, p: Probe) -> None:
        self.probes.append(p)
        if p.ok and p.gamma <= self.hi:
            if self.best is None or p.gamma < self.best.gamma:
                self.best = p
            self.hi = self.best.gamma
        elif not p.ok and p.gamma > self.lo:
            self.lo, self.refused = p.gamma, p  # as the bisection: a level the rebuild refused is not certified

    def done(self, rtol: float) -> bool:
        return self.best is not None and self.best.gamma <= self.lo * (1 + rtol)

    def estimate(self) -> float | None:
        """The root of t: the secant across the bracket, else the tangent of the nearest probe [1/s]."""
        a, b = self.refused, self.best
        if a is not None and b is not None and math.isfinite(a.t) and math.isfinite(b.t) and a.t < 0 < b.t:
            da, db = a.gamma**2, b.gamma**2
            return math.sqrt(da - a.t * (db - da) / (b.t - a.t))
        near = b if b is not None else a
        return None if near is None else near.tangent_root()


def lowest_level(
    probe: Callable[[float], Probe],
    lo: float,
    hi: float,
    rtol: float,
    starts: Sequence[float],
    ladder: Sequence[float] = (),
    workers: int = 2,
) -> tuple[Probe | None, list[Probe]]:
    """The lowest level in [lo, hi] that ``probe`` accepts, to a relative ``rtol``.

    Parameters
    ----------
    probe : callable
        ``probe(gamma) -> Probe``; must be safe to call from two threads at once.
    lo : float
        The lower end [1/s]: a level known not to be certified, or the lowest one asked for.
    hi : float
        The highest level tried [1/s].
    rtol : float
        Stop when the accepted level is within this fraction of a refused one (or of ``lo``) [-].
    starts : sequence of float
        The first levels probed (together) [1/s].
    ladder : sequence of float
        Further levels tried in turn while none is accepted, before ``hi`` itself [1/s].
    workers : int
        Probes run at a time [-].

    Returns
    -------
    best : Probe or None
        The lowest accepted probe (None: nothing up to ``hi`` was accepted).
    probes : list of Probe
        Every probe, in the order run.
    """
    br = _Bracket(lo, hi)
    rungs = sorted({min(g, hi) for g in ladder if g > lo} | {hi})
    todo = sorted({min(max(g, lo), hi) for g in starts})
    with ThreadPoolExecutor(max(1, workers)) as pool:
        while todo and len(br.probes) < MAX_PROBES:
            width = math.log(br.hi / br.lo) if br.best is not None else math.inf
            for p in pool.map(probe, todo):
                br.absorb(p)
            if br.done(rtol) or br.lo >= br.hi:
                break
            halved = br.best is not None and math.log(br.hi / br.lo) <= 0.5 * width
            todo = _next(br, rtol, rungs, workers, steer=halved or math.isinf(width))
    return br.best, br.probes


def _next(br: _Bracket, rtol: float, rungs: Sequence[float], workers: int, steer: bool) -> list[float]:
    """The next levels: either side of the estimated root, or the bracket split in three."""
    tried = {p.gamma for p in br.probes}
    est = br.estimate()
    if br.best is None:
        # nothing accepted yet: just above the estimate (or the lower end), and the next rung
        up = next((g for g in rungs if g > br.lo and g not in tried), None)
        first = est * (1 + 0.45 * rtol) if est is not None and br.lo < est < br.hi else br.lo * (1 + rtol)
        out = [min(first, br.hi)] + ([] if up is None else [up])
    elif steer and est is not None and br.lo < est < br.hi:
        out = [est * (1 - 0.45 * rtol), est * (1 + 0.45 * rtol)]
    else:
        r = br.hi / br.lo
        out = [br.lo * r ** (1 / 3), br.lo * r ** (2 / 3)]
    out = [g for g in out if br.lo < g <= br.hi and g not in tried and (br.best is None or g < br.hi)]
    return sorted(set(out))[: max(1, workers)]
