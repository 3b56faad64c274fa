"""The LQ preview bound (suspension.analysis.preview) against independent references.

* the preview gains of Tomizuka's closed form against the Riccati equation of the whole
  augmented system (plant, delay ring and preview register; scipy.linalg.solve_discrete_are);
* the closed-loop cost of the Lyapunov equation against the Riccati optimum
  sigma^2 (G^T P G - S sum_j F_j^2), the value of the LQ problem with white preview;
* the passive car's Wk RMS of the sampled model against the continuous one (analysis.rms).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from suspension.analysis.preview import closed_loop_rms, preview_bound, preview_lq, preview_model

W = np.array([1.0, 3e2, 2e-5, 1e-6])


def _augmented(m, N):
    """The plant with the preview register p = (xi_k .. xi_{k+N-1}) as states."""
    n = m.A.shape[0]
    A = np.zeros((n + N, n + N))
    A[:n, :n] = m.A
    A[:n, n] = m.G.ravel()
    for j in range(N - 1):
        A[n + j, n + j + 1] = 1.0
    B = np.vstack([m.B, np.zeros((N, 1))])
    C = np.hstack([m.C, np.zeros((4, N))])
    return A, B, C


@pytest.mark.parametrize("delay", [0.0, 0.003])
def test_preview_gains_are_the_riccati_solution_of_the_augmented_system(delay):
    m = preview_model(delay=delay)
    N, rho = 6, 1e-8
    lq = preview_lq(m, W, N, rho)
    A, B, C = _augmented(m, N)
    P = sla.solve_discrete_are(A, B, C.T @ np.diag(W) @ C, np.array([[rho]]))
    Kfull = np.linalg.solve(rho + B.T @ P @ B, B.T @ P @ A).ravel()
    n = m.A.shape[0]
    np.testing.assert_allclose(lq.K, Kfull[:n], rtol=1e-7, atol=1e-9 * np.abs(Kfull).max())
    np.testing.assert_allclose(lq.F, Kfull[n:], rtol=1e-7, atol=1e-9 * np.abs(Kfull).max())


@pytest.mark.parametrize("N", [0, 1, 20])
def test_closed_loop_cost_is_the_riccati_optimum(N):
    m = preview_model()
    rho = 1e-8
    lq = preview_lq(m, W, N, rho)
    P = sla.solve_discrete_are(m.A, m.B, m.C.T @ np.diag(W) @ m.C, np.array([[rho]]))
    S = rho + (m.B.T @ P @ m.B).item()
    optimum = m.sigma2 * ((m.G.T @ P @ m.G).item() - S * float(lq.F @ lq.F))
    assert lq.cost == pytest.approx(optimum, rel=1e-7)


def test_passive_car_of_the_sampled_model_is_the_continuous_one():
    from suspension.analysis import RoadSpectrum, linear_model
    from suspension.analysis.sampled.rms import augmented_plant

    m = preview_model(passive=True)
    rms, _ = closed_loop_rms(m, np.zeros(m.A.shape[0]), [])
    Ac, Bc, Gc, Co, q = augmented_plant(linear_model(), RoadSpectrum("C", 20.0))
    keep = [i for i in range(Ac.shape[0]) if i != 4]  # the passive car has no actuator state x5
    Ac, Gc, Co = Ac[np.ix_(keep, keep)], Gc[keep], Co[:, keep]
    Sig = sla.solve_continuous_lyapunov(Ac, -q * np.outer(Gc, Gc))
    continuous = np.sqrt(Co[0] @ Sig @ Co[0])
    # the discrete model holds the white sample over 1 ms: within 1 % of the continuous RMS
    assert rms[0] == pytest.approx(continuous, rel=1e-2)


def test_the_bound_meets_its_constraints_and_falls_with_the_preview():
    b0, b1 = preview_bound(0.0), preview_bound(0.05)
    for b in (b0, b1):
        assert np.all(b.constraint_ratios <= 1.0 + 1e-3), b.constraint_ratios
        assert abs(b.dual_gap) < 1e-4
        assert 0.0 < b.ratio < 1.0
    assert b1.ratio < b0.ratio - 0.01


@pytest.mark.parametrize("kw", [{"tp": -0.1}, {"tp": 0.0015}, {"tp": float("nan")}, {"tp": 0.0, "zmax": 0.0}])
def test_bad_arguments_name_the_parameter(kw):
    name = next(k for k in kw if k != "tp") if len(kw) > 1 else "tp"
    with pytest.raises(ValueError, match=name):
        preview_bound(**kw)


def test_feedforward_rows_give_the_lyapunov_figures_and_tomizukas_gains():
    """For the LQ's own K, the F that minimises the same weighted cost through feedforward_rows
    (a least-squares problem) is Tomizuka's F, and sigma^2 |a + H F|^2 is the Lyapunov figure."""
    from suspension.analysis.feedforward import feedforward_rows

    m = preview_model(delay=0.002)
    N, rho = 8, 1e-8
    lq = preview_lq(m, W, N, rho)
    a, H = feedforward_rows(m, lq.K, N)
    wts = np.concatenate([W, [rho]])
    A = np.vstack([np.sqrt(w) * Hi for w, Hi in zip(wts, H)])
    b = -np.concatenate([np.sqrt(w) * ai for w, ai in zip(wts, a)])
    F = np.linalg.lstsq(A, b, rcond=None)[0]
    np.testing.assert_allclose(F, lq.F, rtol=1e-6, atol=1e-9 * np.abs(lq.F).max())
    rms, v_rms = closed_loop_rms(m, lq.K, F)
    got = np.sqrt(m.sigma2 * np.array([np.sum((ai + Hi @ F) ** 2) for ai, Hi in zip(a, H)]))
    np.testing.assert_allclose(got, np.concatenate([rms, [v_rms]]), rtol=1e-8)


def test_preview_feedforward_of_the_comfort_design_meets_the_bounds_and_helps():
    from suspension.analysis.feedforward import preview_feedforward
    from suspension.synthesis import comfort_design

    r = preview_feedforward(comfort_design(), 0.1, knots=None)  # every tap free: the linear optimum
    assert np.all(r.constraint_ratios <= 1.0 + 1e-4), r.constraint_ratios
    assert r.ratio < r.feedback_ratio - 0.01
    assert r.ratio >= preview_bound(0.1, delay=0.005).ratio - 1e-6  # a fixed K cannot beat the bound
    with pytest.raises(ValueError, match="tp"):
        preview_feedforward(comfort_design(), 0.0)
    with pytest.raises(ValueError, match="K"):
        preview_feedforward([1.0, 2.0], 0.05)


def test_the_hat_basis_interpolates_linearly_between_its_knots():
    from suspension.analysis.feedforward import hat_basis

    B = hat_basis(11, 4)  # knots 0, 4, 8 and the end, 10
    assert B.shape == (11, 4)
    np.testing.assert_allclose(B.sum(axis=1), 1.0)  # a partition of unity
    c = np.array([1.0, -2.0, 0.5, 3.0])
    np.testing.assert_allclose(B @ c, np.interp(np.arange(11), [0, 4, 8, 10], c), rtol=0, atol=1e-15)


def test_smooth_preview_gains_are_piecewise_linear_and_close_to_the_free_optimum():
    # F restricted to hat functions can only do as well as the free taps on the linear model
    # (the same QCQP on a subspace), and with 20 ms knots it stays within 3 % at tp = 0.2 s;
    # its figures are the Lyapunov equation's of the whole loop (closed_loop_rms)
    from suspension.analysis.feedforward import preview_feedforward
    from suspension.synthesis import comfort_design

    free = preview_feedforward(comfort_design(), 0.2, knots=None)
    smooth = preview_feedforward(comfort_design(), 0.2, knots=0.02)
    assert smooth.F.shape == free.F.shape == (200,)
    d2 = np.abs(np.diff(smooth.F, 2))
    knots = set(range(0, 200, 20)) | {199}
    off = [i for i in range(d2.size) if i + 1 not in knots]
    assert d2[off].max() <= 1e-9 * np.abs(smooth.F).max()  # linear between the knots
    assert free.ratio <= smooth.ratio + 1e-6 <= 1.03 * free.ratio
    assert np.all(smooth.constraint_ratios <= 1.0 + 1e-4)
    with pytest.raises(ValueError, match="knots"):
        preview_feedforward(comfort_design(), 0.2, knots=0.0025)  # not a whole number of h = 1 ms
