"""Tests of suspension.analysis against independent references (Lambert W, scipy.signal, brute force)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal as ss
from scipy.special import lambertw

from suspension import analysis as an
from suspension.controllers import SEED_K
from suspension.errors import DesignVerificationError
from suspension.params import HydraulicActuator, QuarterCar, Uncertainty

CAR, ACT, UNC = QuarterCar(), HydraulicActuator(), Uncertainty()


def lambert_roots(a: float, b: float, tau: float, branches=range(-6, 7)) -> np.ndarray:
    """Exact roots of x' = a x + b x(t - tau): lambda = a + W_k(b tau e^{-a tau}) / tau."""
    r = np.array([a + lambertw(b * tau * math.exp(-a * tau), k) / tau for k in branches])
    return r[np.argsort(-r.real)]


@pytest.mark.parametrize("a,b,tau", [(-1.0, -2.0, 1.0), (0.5, -1.0, 0.3), (-2.0, 1.5, 0.7), (0.0, -300.0, 0.005)])
def test_rightmost_root_dde_matches_lambert_w(a, b, tau):
    exact = lambert_roots(a, b, tau)
    r = an.rightmost_root_dde([[a]], [[b]], tau)
    # the principal branch k=0 gives the rightmost root for real a, b
    assert abs(r - complex(exact[0].real, abs(exact[0].imag))) < 1e-8 * (1 + abs(r))
    # several branches: the leading collocation eigenvalues are the Lambert-W roots
    ev = an.characteristic_roots_dde([[a]], [[b]], tau, N=60)
    for lam in exact[:6]:
        assert np.min(np.abs(ev - lam)) < 1e-6 * (1 + abs(lam))


def test_rightmost_root_zero_delay_is_eigenvalue():
    A0 = np.array([[0.0, 1.0], [-2.0, -0.3]])
    A1 = np.array([[0.0, 0.0], [-1.0, -0.5]])
    r = an.rightmost_root_dde(A0, A1, 0.0)
    ev = np.linalg.eigvals(A0 + A1)
    assert abs(r.real - ev.real.max()) < 1e-12


def test_open_loop_poles():
    m = an.linear_model(CAR, ACT)
    ev = np.sort_complex(np.linalg.eigvals(m.A))
    assert np.allclose(sorted(ev.real), sorted([-5.91075, -5.91075, -0.0083588, -0.014426, -0.014426]), atol=1e-4)
    assert np.isclose(np.abs(ev.imag).max(), 225.4867, atol=1e-3)
    assert m.C1.shape == (1, 5) and m.C2.shape == (2, 5)
    assert an.linear_model(CAR, ACT, fmax=2000.0).C2.shape == (3, 5)
    with pytest.raises(ValueError, match="zmax"):
        an.linear_model(CAR, ACT, zmax=0.0)


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")
def test_hinf_norm_zero_delay_matches_scipy_freqresp():
    K = SEED_K
    m = an.linear_model(CAR, ACT)
    Acl = m.A + m.B @ K.reshape(1, -1)
    w = np.logspace(-3, 5, 200000)
    _, H = ss.freqresp(ss.StateSpace(Acl, m.B1, m.C1, np.zeros((1, 1))), w)
    ref = np.abs(H).max()
    val, wpk = an.hinf_norm(CAR, ACT, K, 0.0)
    assert val >= ref * (1 - 1e-9)
    assert abs(val - ref) <= 1e-5 * ref


def test_hinf_norm_unstable_is_inf():
    val, wpk = an.hinf_norm(CAR, ACT, SEED_K, 0.005)
    assert math.isinf(val) and math.isnan(wpk)


def test_delay_margin_scalar_exact():
    # x' = -b x(t - tau): margin pi / (2 b)
    b = 300.0
    assert abs(an.delay_margin_dde([[0.0]], [[-b]]) - math.pi / (2 * b)) < 1e-9
    # x' = a x + b x(t-tau), a=-1, b=-2: |L|=|b/(jw-a)|=1 at w=sqrt(3), tau = (pi - atan(sqrt 3))/sqrt 3
    tm = an.delay_margin_dde([[-1.0]], [[-2.0]])
    assert abs(tm - (math.pi - math.atan(math.sqrt(3))) / math.sqrt(3)) < 1e-9


def test_delay_margin_consistent_with_rightmost_root():
    K = SEED_K
    tm = an.delay_margin(CAR, ACT, K, UNC)
    roots_before = [an.rightmost_root(CAR, ACT, K, tm * 0.99, ms, mu).real for ms, mu in UNC.vertices(CAR)]
    roots_after = [an.rightmost_root(CAR, ACT, K, tm * 1.01, ms, mu).real for ms, mu in UNC.vertices(CAR)]
    assert max(roots_before) < 0 < max(roots_after)
    # the general (bisection) path of delay_margin_dde agrees with the crossing method
    m = an.linear_model(CAR, ACT, *UNC.vertices(CAR)[0])
    A1 = m.B @ K.reshape(1, -1)
    A1_rank2 = A1 + 1e-9 * np.eye(5)  # rank 5: forces the scan + bisection
    t_gen = an.delay_margin_dde(m.A, A1_rank2, tau_max=0.01)
    assert abs(t_gen - an.delay_margin_dde(m.A, A1)) < 1e-6


def test_published_K_unstable_at_5ms():
    roots = [an.rightmost_root(CAR, ACT, SEED_K, 0.005, ms, mu) for ms, mu in UNC.vertices(CAR)]
    assert all(r.real > 0 for r in roots)
    with pytest.raises(DesignVerificationError, match="unstable"):
        an.verify(SEED_K, CAR, ACT, UNC, delay=0.005, gamma=7.6986, grid=0)


def test_verify_rejects_unstable_K_and_accepts_stable():
    with pytest.raises(DesignVerificationError):
        an.verify(-SEED_K, CAR, ACT, UNC, delay=0.0, grid=0)
    rep = an.verify(SEED_K, CAR, ACT, UNC, delay=0.002, gamma=10.0, grid=2)
    assert rep.passed and rep.worst_root < 0 and rep.max_hinf < 10 and rep.delay_margin > 0.002
    rep = an.verify(SEED_K, CAR, ACT, UNC, delay=0.002, gamma=1.0, grid=0, raise_on_fail=False)
    assert not rep.passed and not rep.checks["hinf"]


def test_gamma_vs_delay_bisects_largest_delay():
    from suspension.errors import InfeasibleDesignError

    def design(t):
        if t > 0.0033:
            raise InfeasibleDesignError("no")
        return 1.0 + t

    c = an.gamma_vs_delay(design, [0.0, 0.002, 0.004, 0.006], refine=12)
    assert np.isnan(c.gammas[2]) and np.isfinite(c.gammas[1])
    assert abs(c.largest_delay - 0.0033) < 1e-6
