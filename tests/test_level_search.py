"""The lowest certified level by tangent-sharpened search (synthesis/level_search.py, issue 22).

References: a concave margin with a known root (t = 1 - exp(-c (delta - delta*))), where the
answer is exact; for the Bessel-Legendre problem of the comfort design, a plain geometric
bisection over the same feasibility checks (the search of earlier releases), and finite
differences of the solver's margin, which a supergradient must bound from above.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import suspension as s
from suspension import analysis as an
from suspension.synthesis.legendre import LegendreProblem, LegendreSelectors
from suspension.synthesis.level_search import MAX_PROBES, Probe, lowest_level
from suspension.synthesis.problem import bisect_level
from suspension.synthesis.scaling import Scaling
from suspension.synthesis.shipped import comfort_design


def _concave(root: float, c: float, lie: float = 1.0, calls: list | None = None):
    """t(g^2) = 1 - exp(-c (g^2 - root^2)): concave, increasing, zero at ``root``; ``lie`` scales the slope."""

    def probe(g: float) -> Probe:
        if calls is not None:
            calls.append(g)
        d = g * g - root * root
        t = 1 - math.exp(-c * d)
        return Probe(g, t > 0, t, lie * c * math.exp(-c * d), payload=g)

    return probe


# strongly bent margins (c >= 1: t falls like an exponential below the root and saturates above)
# defeat the secant, and the search falls back to splitting the bracket; it still ends within
# rtol above the root, inside its probe budget
@pytest.mark.parametrize(
    "root, c, most", [(5.0, 0.05, 10), (5.0, 1.0, MAX_PROBES), (5.0, 2.0, MAX_PROBES), (1.3, 40.0, MAX_PROBES)]
)
def test_the_search_brackets_a_known_root_within_rtol(root, c, most):
    calls: list[float] = []
    best, probes = lowest_level(_concave(root, c, calls=calls), 0.8 * root, 10 * root, 2.5e-3, [0.9 * root])
    assert best is not None and best.ok
    assert root < best.gamma <= root * (1 + 2.5e-3)  # above the root (accepted), within rtol of it
    assert len(probes) == len(calls) <= most
    for p in probes:  # every tangent root is a lower bound of the true root
        r = p.tangent_root()
        assert r is None or r <= root * (1 + 1e-12)


def test_a_misleading_slope_costs_tightness_never_soundness():
    # a slope 3x too small puts the tangent's root beyond the true one (as the solver's
    # tolerance can, docs/synthesis.md sec. 13): the level returned is still accepted and
    # within rtol of a refused one
    best, probes = lowest_level(_concave(5.0, 1.0, lie=1 / 3), 4.0, 50.0, 2.5e-3, [4.5])
    assert best is not None and best.ok and 5.0 < best.gamma <= 5.0 * (1 + 2.5e-3)
    assert len(probes) <= MAX_PROBES


def test_nothing_accepted_up_to_hi_returns_none():
    best, probes = lowest_level(_concave(5.0, 1.0), 1.0, 4.0, 1e-3, [2.0], ladder=[3.0])
    assert best is None and all(not p.ok for p in probes) and max(p.gamma for p in probes) == 4.0
    assert [p.gamma for p in probes][-1] == 4.0  # hi itself is tried, nothing above it


@pytest.fixture(scope="module")
def comfort_problem():
    d = comfort_design()
    car, act = s.QuarterCar(), s.HydraulicActuator()
    models = [an.linear_model(car, act, ms, mu) for ms, mu in s.Uncertainty().vertices(car)]
    sc = Scaling.for_plants(models, None, t0=d.delay)
    plants = [sc.plant(m) for m in models]
    Ks = sc.scale_gain(d.K).reshape(1, -1)
    swept = max(an.hinf_norm_dde(m.A, m.loop(d.K), m.B1, m.C1, d.delay, m.D1 @ d.K.reshape(1, -1))[0] for m in models)
    return LegendreProblem(plants, d.delay / sc.t0, LegendreSelectors.make(1, 5, 1), Ks=Ks), swept


def test_the_dual_slope_is_a_supergradient_of_the_margin(comfort_problem):
    prob, swept = comfort_problem
    g0 = 1.01 * swept
    p0 = prob.probe(g0)
    assert p0.ok and p0.slope > 0
    for f in (0.995, 1.005, 1.02):
        p = prob.probe(f * g0)
        # concavity: the tangent at g0 lies above the margin everywhere (to the solver's accuracy)
        assert p.t <= p0.t + p0.slope * ((f * g0) ** 2 - g0**2) + 1e-7


def test_the_search_agrees_with_a_plain_bisection_on_the_same_checks(comfort_problem):
    prob, swept = comfort_problem
    lo, rtol = (1 - 1e-4) * swept, 2.5e-3
    best, probes = lowest_level(prob.probe, lo, 2 * swept, rtol, (lo * (1 + 0.8 * rtol), 1.01 * lo))
    ref = bisect_level(lambda g: g if prob.probe(g).ok else None, lo, 1.05 * lo, rtol / 4)
    assert best is not None and ref is not None
    assert ref * (1 - rtol) <= best.gamma <= ref * (1 + rtol)  # the same level, to the tolerance
    assert len(probes) <= 6  # three pairs at most; the bisection took 3 solves in sequence after its bracket
    assert np.isfinite(best.payload[1]) and best.payload[1] < 0  # the rebuild's margin
