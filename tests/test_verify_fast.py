"""The fast parts of ``analysis.verify`` (mode frequencies from the converged collocation, the rank-one
Sherman-Morrison sweeps in modal form) against the plain direct-solve computations, to 1e-10."""

from __future__ import annotations

import math

import numpy as np
import pytest

from suspension import SEED_K
from suspension import analysis as an
from suspension.params import HydraulicActuator, QuarterCar, Uncertainty

CAR, ACT, UNC = QuarterCar(), HydraulicActuator(), Uncertainty()
K_WIRT = (-77.996, 73.812, -15.5066, -7.5846, -0.8079)  # the cvxpy path's Wirtinger K at 5 ms, rounded
K_ONE = (-81.150, 74.076, -16.305, -7.5991, -0.79364)  # the one-solve Wirtinger K at 5 ms, rounded
K_FAST = (-1822.4, 0.667, -453.3, -30.05, -4.946)  # a Wirtinger K at 1 ms: fast modes, delay margin 1.5 ms


def reference_verify(K, delay: float, grid: int = 3):
    """verify's numbers computed the plain way: a 5 x 5 solve per frequency, the mode frequencies of a
    separate N = 24 collocation, and the delay-margin sweep without the modal form."""
    K = np.asarray(K, float)
    roots, norms = [], []
    for ms, mu in UNC.points(CAR, grid):
        m = an.linear_model(CAR, ACT, ms, mu)
        A1 = m.loop(K)
        r = an.rightmost_root_dde(m.A, A1, delay)
        roots.append(r)
        modes = an.roots.mode_frequencies(m.A, A1, delay)
        norms.append(
            an.hinf_norm_dde(m.A, A1, m.B1, m.C1, delay, check_stability=False, extra_freqs=[r.imag, *modes])[0]
            if r.real < 0
            else math.inf
        )
    dm = min(
        an.delay_margin_dde(an.linear_model(CAR, ACT, ms, mu).A, an.linear_model(CAR, ACT, ms, mu).loop(K), modal=False)
        for ms, mu in UNC.vertices(CAR)
    )
    return np.array(roots), np.array(norms), dm


@pytest.mark.parametrize(
    "K,delay,grid", [(K_WIRT, 0.005, 3), (K_ONE, 0.005, 0), (K_FAST, 0.001, 0), (SEED_K, 0.002, 0), (SEED_K, 0.005, 0)]
)
def test_verify_agrees_with_the_direct_solve_reference(K, delay, grid):
    rep = an.verify(K, CAR, ACT, UNC, delay, 7.0, grid=grid, raise_on_fail=False)
    roots, norms, dm = reference_verify(K, delay, grid)
    assert np.array_equal(np.array(rep.roots), roots)  # the same collocation loop
    fin = np.isfinite(norms)
    assert np.array_equal(fin, np.isfinite(np.array(rep.hinf)))
    assert np.allclose(np.array(rep.hinf)[fin], norms[fin], rtol=1e-10, atol=0)
    assert rep.delay_margin == pytest.approx(dm, rel=1e-10)


def test_rank_one_sweep_equals_the_solve_sweep_on_the_same_grid():
    m = an.linear_model(CAR, ACT, 1168.0, 89.0)
    k = np.asarray(K_WIRT).reshape(1, -1)
    for tau in (0.0, 0.002, 0.005):
        extra = [33.0, 398.4, 1234.5]
        a = an.hinf_norm_rank1(m.A, m.B, k, m.B1, m.C1, tau, extra_freqs=extra)
        b = an.hinf_norm_dde(m.A, m.B @ k, m.B1, m.C1, tau, check_stability=False, extra_freqs=extra)
        assert a[0] == pytest.approx(b[0], rel=1e-10) and a[1] == pytest.approx(b[1], rel=1e-6)


def test_modal_form_falls_back_when_the_eigenvectors_are_ill_conditioned():
    """A defective A (a Jordan block): no modal form; the sweeps fall back to the linear solves."""
    A = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0], [0.0, 0.0, -1.0]])
    b, k = np.array([[0.0], [0.0], [1.0]]), np.array([[-0.2, -0.1, -0.3]])
    B1, C1 = np.array([[1.0], [0.0], [0.5]]), np.array([[1.0, 0.0, 0.0]])
    assert not an.ModalForm(A).ok
    a = an.hinf_norm_rank1(A, b, k, B1, C1, 0.1)
    ref = an.hinf_norm_dde(A, b @ k, B1, C1, 0.1, check_stability=False)
    assert a == ref
    assert an.delay_margin_dde(A, b @ k) == an.delay_margin_dde(A, b @ k, modal=False)


def test_mode_frequencies_come_from_the_converged_collocation():
    m = an.linear_model(CAR, ACT)
    A1 = m.loop(K_WIRT)
    r, modes = an.rightmost_root_and_modes(m.A, A1, 0.005)
    assert r == an.rightmost_root_dde(m.A, A1, 0.005)
    ref = an.roots.mode_frequencies(m.A, A1, 0.005)
    # the slow, lightly damped modes are resolved by both collocations (N = 24 and the converged N)
    slow = [f for f in ref if f < 1000.0]
    assert slow and all(min(abs(f - g) for g in modes) <= 1e-6 * f for f in slow)
