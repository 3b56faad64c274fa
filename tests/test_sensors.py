"""Sensors, the Kalman filter and the sampled observer loop (docs/sensors.md), against references
that share no code with them: a doubling iteration of the Riccati equation, numerical quadrature of
the noise covariance, the plant advanced by expm in a plain loop over samples
(tests/sampled_reference.py), an ISO road from the compiled core with FFT Wk weighting, and the
continuous-delay figures of ``analysis.comfort`` / ``analysis.frequency`` as the rate grows."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm

from sampled_reference import run, run_fast
from suspension.analysis import (
    RoadSpectrum,
    closed_loop_response,
    linear_model,
    loop_model,
    rms,
    vertex_models,
    wk_magnitude,
)
from suspension.analysis.estimator import check_detectable, discretize, kalman_estimator
from suspension.analysis.sampled import (
    loop_matrices,
    sampled_gain,
    sampled_rms,
    spectral_radius,
    verify_sampled,
    wk_state_space,
)
from suspension.params import HydraulicActuator, QuarterCar
from suspension.roads import Iso8608
from suspension.sensors import DEFAULT_NOISE, SIGNALS, Sensors

#: A gain that is stable under 5 ms (the shipped comfort design's K, written out so that the tests
#: do not depend on the design files).
K_COMFORT = np.array([-6.12830952, 36.55792737, 5.74466019, -9.2557452, -1.12627833])
TWO = ("deflection", "body_acc")


@pytest.fixture(scope="module")
def est4():
    return kalman_estimator(Sensors())


# ---------------------------------------------------------------- sensors


def test_measurement_rows_are_the_hand_formulas():
    car, act = QuarterCar(), HydraulicActuator()
    m = linear_model(car, act, 800.0, 130.0)
    C, D = Sensors(tuple(SIGNALS)).matrices(m, act)
    Seta = act.area / act.eta
    body = np.array([-car.ks, 0, -car.cs, car.cs, Seta]) / 800.0
    wheel = np.array([car.ks, -car.kt, car.cs, -(car.cs + car.ct), -Seta]) / 130.0
    np.testing.assert_allclose(C[0], [1, 0, 0, 0, 0])
    np.testing.assert_allclose(C[1], body, rtol=1e-14)
    np.testing.assert_allclose(C[2], wheel, rtol=1e-14)
    np.testing.assert_allclose(C[3], [0, 0, 0, 0, 1 / act.eta])
    np.testing.assert_allclose(C[4], 0.0)
    # the virtual flow enters only the pressure row: no feedthrough into the accelerations
    np.testing.assert_allclose(D.ravel(), [0, 0, 0, 0, 1 / math.sqrt(act.ps)])


def test_defaults_and_seeded_noise():
    s = Sensors()
    assert s.signals == ("deflection", "body_acc", "wheel_acc", "pressure") and s.rate == 1000.0
    assert s.noise_of("pressure") == pytest.approx(0.0005 * HydraulicActuator().ps)
    assert s.noise == tuple(DEFAULT_NOISE[k] for k in s.signals)
    b = Sensors(TWO, noise=[1e-3, 0.5], bias={"body_acc": 0.1})
    a1, a2, a3 = b.noise_samples(20000, 7, 0), b.noise_samples(20000, 7, 0), b.noise_samples(20000, 7, 1)
    np.testing.assert_array_equal(a1, a2)
    assert not np.allclose(a1, a3)
    np.testing.assert_allclose(a1.mean(axis=0), [0.0, 0.1], atol=4 * 0.5 / math.sqrt(20000))
    np.testing.assert_allclose(a1.std(axis=0), [1e-3, 0.5], rtol=0.03)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"signals": ("deflection", "gps")}, r"unknown sensor\(s\) \['gps'\].*known are deflection, body_acc"),
        ({"signals": ()}, "empty"),
        ({"signals": ("deflection", "deflection")}, "more than once"),
        ({"noise": {"body_acc": -0.1}}, r"Sensors.noise\['body_acc'\] must be >= 0.*-0.1"),
        ({"noise": {"spool": 1e-6}}, "not in the set"),
        ({"noise": [1.0]}, "1 entries for 4 signals"),
        ({"bias": {"deflection": float("nan")}}, "bias.*finite"),
        ({"rate": 0.0}, "Sensors.rate"),
    ],
)
def test_bad_sensors(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Sensors(**kwargs)


def test_rate_and_delay_must_be_whole():
    assert Sensors(rate=1000.0).steps_per_sample(1e-4) == 10
    with pytest.raises(ValueError, match=r"Sensors.rate = 3000.0 Hz: its period .* is not a whole number of"):
        Sensors(rate=3000.0).steps_per_sample(1e-4)
    assert Sensors().delay_samples(0.005) == 5
    with pytest.raises(ValueError, match=r"delay = 0.0055 s is 5.5 sampling periods"):
        Sensors().delay_samples(0.0055)
    with pytest.raises(ValueError, match="delay"):
        verify_sampled(K_COMFORT, Sensors(), delay=0.0045)


def test_undetectable_set_names_the_mode():
    with pytest.raises(ValueError, match=r"not detectable from the sensors \['spool'\].*1.52 Hz.*x5 \(eta P_L\)"):
        kalman_estimator(Sensors(("spool",)))
    # the wheel accelerometer alone misses the slow oil-leak mode (x5 against x1)
    with pytest.raises(ValueError, match=r"\['wheel_acc'\].*decay 0.00836 1/s.*x5 \(eta P_L\): 0.99.*x1"):
        kalman_estimator(Sensors(("wheel_acc",)))
    # a mode that decays fast enough passes: with no margin every set of this Hurwitz plant is detectable
    check_detectable(linear_model().A, np.zeros((1, 5)), ("spool",), min_decay=0.0)
    with pytest.raises(ValueError, match="needs every noise > 0"):
        kalman_estimator(Sensors(TWO, noise=[0.0, 0.02]))


# ---------------------------------------------------------------- the filter


def test_noise_covariance_against_quadrature():
    m = linear_model()
    h, q = 1e-3, 0.37
    Ad, Bd, Qd = discretize(m.A, m.B, h, m.B1, q)
    np.testing.assert_allclose(Ad, expm(m.A * h), rtol=1e-12)
    ref_B = quad_vec(lambda s: expm(m.A * s) @ m.B, 0, h, epsabs=0, epsrel=1e-12)[0]
    ref_Q = quad_vec(lambda s: expm(m.A * s) @ m.B1 @ m.B1.T @ expm(m.A.T * s) * q, 0, h, epsabs=0, epsrel=1e-12)[0]
    np.testing.assert_allclose(Bd, ref_B, rtol=1e-9, atol=1e-12 * np.abs(ref_B).max())
    np.testing.assert_allclose(Qd, ref_Q, rtol=1e-8, atol=1e-10 * np.abs(ref_Q).max())


def _riccati_doubling(A, C, Q, R, iters=80):
    """The filter Riccati equation by the structure-preserving doubling algorithm (no scipy solver)."""
    Ak, Gk, Hk = A.T.copy(), C.T @ np.linalg.solve(R, C), Q.copy()
    I = np.eye(A.shape[0])
    for _ in range(iters):
        W = np.linalg.inv(I + Gk @ Hk)
        Ak, Gk, Hk = Ak @ W @ Ak, Gk + Ak @ W @ Gk @ Ak.T, Hk + Ak.T @ Hk @ W @ Ak
    return Hk


@pytest.mark.parametrize("signals", [Sensors().signals, TWO, ("pressure",), ("deflection", "spool")])
def test_kalman_gain_against_doubling(signals):
    est = kalman_estimator(Sensors(signals))
    # states in their typical units, so that the doubling iteration is well conditioned
    T = np.diag([1e-2, 1e-3, 0.1, 0.3, 1e-2])
    Ti = np.linalg.inv(T)
    A, C, Q = Ti @ est.Ad @ T, est.C @ T, Ti @ est.Qd @ Ti.T
    P = T @ _riccati_doubling(A, C, Q, est.R) @ T.T
    np.testing.assert_allclose(est.P, P, rtol=1e-6, atol=1e-9 * np.abs(P).max())
    L = P @ est.C.T @ np.linalg.inv(est.C @ P @ est.C.T + est.R)
    np.testing.assert_allclose(est.L, L, rtol=1e-5, atol=1e-8 * np.abs(L).max())
    assert np.all(np.abs(est.poles) < 1)


def test_noise_free_error_decays_at_the_filter_eigenvalues(est4):
    m = est4.model
    rng = np.random.default_rng(1)
    x0 = np.array([0.01, 0.002, 0.1, -0.2, 0.005])
    # open loop (K = 0) with a known random input would need the input; K = comfort closes the loop
    tr = run(m.A, m.B.ravel(), m.B1.ravel(), m.C1.ravel(), K_COMFORT, 5, 1e-3, 400, est=est4, Cp=est4.C, Dp=est4.D,
             x0=x0, xpred0=rng.normal(size=5) * 1e-3, sub=3)  # fmt: skip
    e = tr.x - tr.xpred
    F = est4.Ad @ (np.eye(5) - est4.L @ est4.C)
    lam, V = np.linalg.eig(F)
    z = np.linalg.solve(V, e.T).T  # modal coordinates of the error
    k = np.arange(e.shape[0])[:, None]
    np.testing.assert_allclose(z, z[0] * lam[None, :] ** k, rtol=1e-7, atol=1e-9 * np.abs(z[0]).max())
    np.testing.assert_allclose(np.sort(np.abs(lam)), np.sort(np.abs(est4.poles)), rtol=1e-12)


# ---------------------------------------------------------------- the sampled loop


@pytest.mark.parametrize("signals, d", [(Sensors().signals, 5), (("deflection", "body_acc", "spool"), 0)])
def test_loop_matrices_reproduce_the_reference_loop(signals, d):
    s = Sensors(signals)
    est = kalman_estimator(s)
    m = vertex_models()[1]
    Cp, Dp = est.rows(m)
    loop = loop_matrices(K_COMFORT, m.A, m.B.ravel(), 1e-3, d, est, Cp, Dp)
    rng = np.random.default_rng(2)
    n = 60
    noise = rng.normal(size=(n, len(signals))) * np.array(s.noise)
    tr = run(m.A, m.B.ravel(), m.B1.ravel(), m.C1.ravel(), K_COMFORT, d, 1e-3, n, est=est, Cp=Cp, Dp=Dp,
             noise=noise, x0=[0.01, 0.001, 0.1, 0.2, 0.003])  # fmt: skip
    S = np.zeros(loop.M.shape[0])
    S[:5] = [0.01, 0.001, 0.1, 0.2, 0.003]
    for k in range(n):
        np.testing.assert_allclose(S[:5], tr.x[k], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(S[5:10], tr.xpred[k], rtol=1e-9, atol=1e-12)
        assert loop.Mv @ S + loop.mv_n @ noise[k] == pytest.approx(tr.v[k], rel=1e-9, abs=1e-12)
        S = loop.M @ S + loop.En @ noise[k]


def _growth(tr_x, n0, n1):
    """Mean growth per sample of the state norm between samples n0 and n1."""
    return math.exp((math.log(np.linalg.norm(tr_x[n1])) - math.log(np.linalg.norm(tr_x[n0]))) / (n1 - n0))


@pytest.mark.parametrize("case", ["unstable-2", "full-state"])
def test_spectral_radius_against_simulated_growth(case):
    m = vertex_models()[0]  # light body, light wheel
    x0 = [0.01, 0.001, 0.1, 0.2, 0.003]
    if case == "unstable-2":
        est = kalman_estimator(Sensors(TWO))
        Cp, Dp = est.rows(m)
        rho = spectral_radius(loop_matrices(K_COMFORT, m.A, m.B.ravel(), 1e-3, 5, est, Cp, Dp))
        tr = run(m.A, m.B.ravel(), m.B1.ravel(), m.C1.ravel(), K_COMFORT, 5, 1e-3, 3000, est=est, Cp=Cp, Dp=Dp, x0=x0)
        n0, n1 = 1000, 3000
    else:
        rho = spectral_radius(loop_matrices(K_COMFORT, m.A, m.B.ravel(), 1e-3, 5, None))
        # the next modes are at 0.9955: 10 000 samples leave 1e-7 of them
        tr = run(m.A, m.B.ravel(), m.B1.ravel(), m.C1.ravel(), K_COMFORT, 5, 1e-3, 20000, x0=x0)
        n0, n1 = 10000, 20000
    assert (rho > 1.05) == (case == "unstable-2")
    assert _growth(tr.x, n0, n1) == pytest.approx(rho, abs=2e-4)


def test_wk_realisation_is_the_iso_weighting():
    Aw, Bw, Cw, Dw = wk_state_space()
    f = np.geomspace(0.05, 1000, 40)
    H = np.array([(Cw @ np.linalg.solve(2j * math.pi * fi * np.eye(8) - Aw, Bw) + Dw)[0, 0] for fi in f])
    np.testing.assert_allclose(np.abs(H), wk_magnitude(f), rtol=1e-12)


def test_fast_sampling_tends_to_the_continuous_delayed_loop():
    """At 20 kHz, the sampled full-state master is within O(h) of analysis.comfort's exact-delay figures."""
    m, road = linear_model(), RoadSpectrum("C", 20.0)
    sig, err = sampled_rms(K_COMFORT, m, None, 100, 5e-5, road)
    cont = rms(K_COMFORT, [loop_model()], road, 0.005)
    for j, name in enumerate(("wk_acc", "acc", "deflection", "tire_load", "force")):
        assert sig[j] == pytest.approx(cont.get(name)[0], rel=4e-3), name
    assert err.max() < 1e-10
    # the gain converges at first order in h (the hold's mean delay h/2) to the exact-delay response
    f = np.array([0.9, 1.4, 5.0, 12.0])
    exact = np.abs(closed_loop_response(m, K_COMFORT, 0.005, 2 * math.pi * f))
    e20 = sampled_gain(K_COMFORT, m, None, 100, 5e-5, f) / exact - 1
    e40 = sampled_gain(K_COMFORT, m, None, 200, 2.5e-5, f) / exact - 1
    assert np.all(np.abs(e40) < 0.015)
    np.testing.assert_allclose(e40, e20 / 2, rtol=0.05, atol=2e-5)


def test_sampled_gain_against_a_simulated_sinusoid(est4):
    m = vertex_models()[3]
    Cp, Dp = est4.rows(m)
    h, sub, f = 1e-3, 100, 37.3
    n = 3000
    t = (np.arange(n * sub) + 0.5) * h / sub  # the road velocity at each sub-step's midpoint
    tr = run(m.A, m.B.ravel(), m.B1.ravel(), m.C1.ravel(), K_COMFORT, 5, h, n, est=est4, Cp=Cp, Dp=Dp,
             road=np.cos(2 * math.pi * f * t), sub=sub)  # fmt: skip
    tail = tr.acc_fine[-1000 * sub :]
    g = sampled_gain(K_COMFORT, m, est4, 5, h, np.array([f]))[0]
    # a real cosine of amplitude 1 carries half the power of e^{j w t}
    assert math.sqrt(2 * np.mean(tail**2)) == pytest.approx(g, rel=1e-2)


def test_comfort_against_a_long_iso_road_with_noise():
    """Wk RMS with road and sensor noise at a vertex, against 120 s on the core's ISO C road.

    The filter is designed for the default noise; the sensors are 100 times noisier, so that the
    noise is a large part of the figures (at the default noise it is not: docs/sensors.md)."""
    est = kalman_estimator(Sensors())
    s = Sensors(noise=[100 * v for v in Sensors().noise])
    m = vertex_models()[1]
    Cp, Dp = est.rows(m)
    h, sub = 1e-3, 5
    n = 120_000
    dt = h / sub
    w = np.diff(Iso8608("C", 20.0, seed=5, run_index=0).heights(n * sub + 1, dt)) / dt
    noise = s.noise_samples(n, seed=5, run_index=0)
    acc = run_fast(m.A, m.B.ravel(), m.B1.ravel(), m.C1.ravel(), K_COMFORT, 5, h, n, est=est, Cp=Cp, Dp=Dp,
                   noise=noise, road=w, sub=sub)[int(10 / dt):]  # fmt: skip
    F = np.fft.rfft(acc)
    fr = np.fft.rfftfreq(acc.size, dt)
    wk_rms = math.sqrt(2 * np.sum(np.abs(F * wk_magnitude(fr)) ** 2) / acc.size**2)
    sig, _ = sampled_rms(K_COMFORT, m, est, 5, h, RoadSpectrum("C", 20.0), noise=np.array(s.noise))
    assert wk_rms == pytest.approx(sig[0], rel=0.04)
    assert math.sqrt(np.mean(acc**2)) == pytest.approx(sig[1], rel=0.04)
    # the noise matters here: without it the figures are clearly lower
    quiet, _ = sampled_rms(K_COMFORT, m, est, 5, h, RoadSpectrum("C", 20.0), noise=np.zeros(4))
    assert quiet[0] < 0.92 * sig[0] and quiet[1] < 0.6 * sig[1]


def test_verify_sampled_report(est4):
    r = verify_sampled(K_COMFORT, Sensors(), grid=0, estimator=est4, hinf=False)
    assert r.points.shape == (4, 2) and r.d == 5 and r.stable
    assert r.as_dict()["signals"] == list(Sensors().signals)
    with pytest.raises(ValueError, match="other sensors"):
        verify_sampled(K_COMFORT, Sensors(TWO), estimator=est4)
    with pytest.raises(ValueError, match="K must be 5"):
        verify_sampled([1.0, 2.0], Sensors())


# ---------------------------------------------------------------- output-feedback tuning


def test_tune_observer_reports_what_it_optimised():
    from suspension.analysis import loop_models
    from suspension.tuning import tune_observer

    s = Sensors()
    r = tune_observer(K_COMFORT, s, grid=2, q_scales=(1e-3, 1.0), max_evals=40)
    assert r.objective <= r.start_objective and r.report.stable and r.evaluations >= 42
    assert not r.report.passed  # the plain filter: stable, not the decay margin (docs/sensors.md sec. 9)
    # the objective again from the report (6-node rule) and analysis.comfort's passive car
    passive = rms(np.zeros(5), loop_models(grid=2, passive=True), RoadSpectrum(), 0.005).get("wk_acc")
    pts = [tuple(p) for p in r.report.points]
    order = [pts.index(p) for p in [(778.0, 89.0), (778.0, 139.0), (1168.0, 89.0), (1168.0, 139.0)]]
    full = verify_sampled(K_COMFORT, None, grid=2, hinf=False).sigma[:, 2:].max(axis=0)
    peak = r.report.sigma[:, 2:].max(axis=0)
    expected = np.max(r.report.get("wk_acc")[order] / passive) + 10.0 * np.sum(np.maximum(peak / full - 1, 0))
    assert r.objective == pytest.approx(expected, rel=1e-9)
    with pytest.raises(ValueError, match="q_scales"):
        tune_observer(K_COMFORT, s, q_scales=(-1.0,))
    with pytest.raises(ValueError, match="K0 must be 5"):
        tune_observer([1.0], s)
