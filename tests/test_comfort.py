"""The comfort objectives (suspension.analysis.comfort, spectra, response, transient) against references
that do not share their code: the ISO 2631-1 table, batched solves, finite differences, the stationary
covariance of scipy.linalg.solve_continuous_lyapunov, a time-domain simulation of the linear delayed loop
(scipy.signal, the delay as a shift of input samples) on the road generator's profiles, and the compiled
nonlinear loop's own Wk RMS and bump peaks."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sla
import scipy.signal as ss

from suspension import analysis as an
from suspension import montecarlo as mc
from suspension.controllers import Passive
from suspension.params import HydraulicActuator, QuarterCar, Uncertainty
from suspension.roads import Iso8608, bump
from suspension.threads import blas_threads

CAR, ACT, UNC = QuarterCar(), HydraulicActuator(), Uncertainty()


@pytest.fixture(scope="module", autouse=True)
def one_blas_thread():
    """Tiny matrices: threaded BLAS on a shared 2-core machine is 10-50x slower (scipy is imported above)."""
    with blas_threads(1):
        yield


#: The prototype's tuned gain (docs/tuning.md) and a Wirtinger design at 5 ms: both stable delay-free too.
K_TUNED = np.array([-6.128309359372449, 36.55792781197869, 5.74466017864406, -9.25574521425865, -1.1262783295630456])
K_WIRT = np.array([-77.99584814, 73.81188734, -15.5066084, -7.58455348, -0.80790971])
C20 = an.RoadSpectrum("C", 20.0)

# ISO 2631-1:1997 Table 3, Wk x 1000 at the one-third-octave band centres [Hz]
ISO_TABLE = {0.5: 418, 1.0: 482, 2.0: 531, 4.0: 967, 5.0: 1039, 6.3: 1054, 8.0: 1036, 12.5: 902, 20.0: 636, 40.0: 314}


def wk_sections():
    """The four Wk sections of ISO 2631-1 Annex A as analog (num, den) in s, written out here."""
    w = {k: 2 * math.pi * f for k, f in dict(f1=0.4, f2=100.0, f3=12.5, f4=12.5, f5=2.37, f6=3.35).items()}
    q1 = q2 = 1 / math.sqrt(2)
    return [
        ([1.0, 0.0, 0.0], [1.0, w["f1"] / q1, w["f1"] ** 2]),
        ([w["f2"] ** 2], [1.0, w["f2"] / q2, w["f2"] ** 2]),
        ([1 / w["f3"], 1.0], [1 / w["f4"] ** 2, 1 / (0.63 * w["f4"]), 1.0]),
        (
            np.array([1 / w["f5"] ** 2, 1 / (0.91 * w["f5"]), 1.0]) * (w["f5"] / w["f6"]) ** 2,
            [1 / w["f6"] ** 2, 1 / (0.91 * w["f6"]), 1.0],
        ),
    ]


def test_wk_matches_iso_table_and_the_sections():
    f = np.array(list(ISO_TABLE))
    ours = an.wk_magnitude(f)
    assert np.allclose(ours * 1000, list(ISO_TABLE.values()), rtol=0.01)
    num, den = np.array([1.0]), np.array([1.0])
    for n, d in wk_sections():
        num, den = np.polymul(num, n), np.polymul(den, d)
    _, h = ss.freqs(num, den, 2 * np.pi * f)
    assert np.allclose(np.abs(h), ours, rtol=1e-12)


def test_road_velocity_psd_level_and_cutoff():
    lev = 4 * math.pi**2 * 256e-6 * 0.1**2 * 20.0
    assert math.isclose(C20.level, lev, rel_tol=1e-14)
    assert math.isclose(float(C20.velocity_psd(100.0)), lev, rel_tol=1e-5)  # f >> n_c v = 0.2 Hz
    assert math.isclose(float(C20.velocity_psd(0.2)), lev / 2, rel_tol=1e-12)  # f = n_c v: half the level
    assert float(an.RoadSpectrum("C", 20.0, cutoff=0.0).velocity_psd(0.0)) == lev


def test_output_response_matches_batched_solves():
    for p, m in zip(an.loop_models(grid=3), an.vertex_models(grid=3)):
        f = np.geomspace(0.01, 200, 300)
        Y = an.output_response(K_TUNED, p, 0.005, f)
        G = an.frequency_response(m.A, m.loop(K_TUNED), m.B1, m.C1, np.zeros((1, 5)), 0.005, 2 * np.pi * f)
        assert np.allclose(Y[:, 1], G[:, 0, 0], rtol=1e-9, atol=0)
        assert np.allclose(Y[:, 0], Y[:, 1])  # Wk is applied in the integral, not here


def test_gradients_match_finite_differences():
    pts = an.loop_models()[:2]
    F = an.evaluate(K_TUNED, pts, [C20], 0.005, grad=True)
    for i in range(5):
        h = 1e-6 * max(1.0, abs(K_TUNED[i]))
        Kp, Km = K_TUNED.copy(), K_TUNED.copy()
        Kp[i] += h
        Km[i] -= h
        rules = an.plant_rules(K_TUNED, pts, 0.005, panels=12, order=4)  # the same rule at both points
        Fp = an.evaluate(Kp, pts, [C20], 0.005, grad=False, rules=rules)
        Fm = an.evaluate(Km, pts, [C20], 0.005, grad=False, rules=rules)
        F0 = an.evaluate(K_TUNED, pts, [C20], 0.005, grad=True, rules=rules)
        fd = (Fp.sigma - Fm.sigma) / (2 * h)
        assert np.allclose(F0.dsigma[..., i], fd, rtol=1e-5, atol=1e-9 * np.abs(F0.sigma).max())
        fdr = (Fp.root.real - Fm.root.real) / (2 * h)
        assert np.allclose(F.droot[:, i], fdr, rtol=1e-5, atol=1e-8)
    for p, m in zip(pts, an.vertex_models()[:2]):
        assert (
            abs(
                an.rightmost_root_grad(K_TUNED, p, 0.005, grad=False)
                - an.rightmost_root_dde(m.A, m.loop(K_TUNED), 0.005)
            )
            < 1e-9
        )


def test_quadrature_error_is_estimated_and_small():
    for K, passive in ((K_TUNED, False), (np.zeros(5), True)):
        pts = an.loop_models(passive=passive)
        F = an.rms(K, pts, C20, 0.005)
        fine = an.evaluate(K, pts, [C20], 0.005, grad=False, panels=96, order=10)
        nz = fine.sigma > 0
        actual = np.abs(F.sigma[nz] ** 2 / fine.sigma[nz] ** 2 - 1)
        assert np.nanmax(F.rel_error[nz]) < 1e-6
        assert actual.max() < 1e-6


def lyapunov_rms(A, B1, C, intensity):
    """Stationary RMS of y = C x for x' = A x + B1 w, w white of two-sided intensity (solve_continuous_lyapunov)."""
    S = sla.solve_continuous_lyapunov(A, -intensity * np.outer(B1, B1))
    return np.sqrt(np.einsum("ij,jk,ik->i", C, S, C))


@pytest.mark.parametrize("passive", [True, False])
def test_delay_free_rms_matches_lyapunov_under_white_road_velocity(passive):
    road = an.RoadSpectrum("C", 20.0, cutoff=0.0)  # flat velocity PSD S0 (one-sided): intensity S0 / 2
    K = np.zeros(5) if passive else K_WIRT
    for p in an.loop_models(passive=passive):
        Acl = p.A + np.outer(p.B, K)
        assert np.linalg.eigvals(Acl).real.max() < 0
        ref = lyapunov_rms(Acl, p.B1, p.C[1:5], road.level / 2)  # acc, deflection, tire load, force
        F = an.rms(K, [p], road, 0.0, fmin=1e-5, fmax=1e4, panels=40, order=8)
        ours = F.sigma[0, 0, 1:5]
        assert ours[0] == pytest.approx(ref[0], rel=1e-6)  # unweighted body acceleration
        assert ours[1] == pytest.approx(ref[1], rel=1e-5)
        assert ours[2] == pytest.approx(ref[2], rel=1e-3)  # the tire load's tail beyond 10 kHz
        if not passive:
            assert ours[3] == pytest.approx(ref[3], rel=1e-5)


def wk_filter(acc: np.ndarray, dt: float) -> np.ndarray:
    """Wk-weight a sampled signal: each section by scipy.signal.bilinear, in cascade (lfilter)."""
    y = acc
    for num, den in wk_sections():
        b, a = ss.bilinear(num, den, fs=1 / dt)
        y = ss.lfilter(b, a, y, axis=-1)
    return y


def simulate_linear(K, p, delay, heights, dt):
    """The linear delayed loop in the time domain: exact ZOH of the undelayed plant, v = K x shifted by
    delay / dt samples, w = the profile's slope on each step."""
    d = int(round(delay / dt))
    Phi, G, *_ = ss.cont2discrete((p.A, np.stack([p.B, p.B1], axis=1), np.eye(5), np.zeros((5, 2))), dt, "zoh")
    w = np.diff(heights, axis=1) / dt
    R, n = w.shape
    X = np.zeros((R, n, 5))
    hist = np.zeros((d + 1, R))
    x = np.zeros((R, 5))
    for k in range(n):
        X[:, k] = x
        hist[k % (d + 1)] = x @ K
        v = hist[(k - d) % (d + 1)] if k >= d else 0.0
        x = x @ Phi.T + np.multiply.outer(v, G[:, 0]) + np.multiply.outer(w[:, k], G[:, 1])
    return X


def test_comfort_integral_matches_time_domain_simulation_on_iso_roads():
    dt, t_end, t_skip, runs = 2e-4, 30.0, 3.0, 8
    n, k0 = int(round(t_end / dt)), int(round(t_skip / dt))
    p = an.loop_models()[1]
    heights = np.stack([Iso8608("C", 20.0, seed=7, run_index=i).heights(n + 1, dt) for i in range(runs)])
    X = simulate_linear(K_TUNED, p, 0.005, heights, dt)
    y = X @ p.C.T  # (runs, n, 6)
    y[..., 0] = wk_filter(y[..., 0], dt)
    ms = np.mean(y[:, k0:] ** 2, axis=1)  # (runs, 6)
    td = np.sqrt(ms.mean(axis=0))
    fd = an.rms(K_TUNED, [p], C20, 0.005).sigma[0, 0]
    se = 0.5 * ms.std(axis=0, ddof=1) / math.sqrt(runs) / ms.mean(axis=0)  # rel. standard error of sigma
    for j, name in enumerate(an.OUTPUTS[:5]):
        assert abs(td[j] / fd[j] - 1) < 4 * se[j] + 0.01, (name, td[j], fd[j], se[j])


def test_comfort_integral_matches_the_nonlinear_monte_carlo_wk_rms():
    p = an.loop_models()[0]
    runs = 100
    tab = {"ms": np.full(runs, p.ms), "mu": np.full(runs, p.mu)}
    r = mc.monte_carlo(
        K_TUNED, tab, road=Iso8608("C", 20.0), t_end=10.0, delay=0.005, seed=11, progress=False, threads=1
    )
    assert not r.diverged.any()
    nl = math.sqrt(np.mean(r.metrics["wk_rms"] ** 2))
    lin = an.rms(K_TUNED, [p], C20, 0.005).sigma[0, 0, 0]
    # 10 s runs from rest: the start-up transient and the short record bias the run RMS low by 1-2 %
    assert nl / lin == pytest.approx(0.99, abs=0.03)


def test_linear_bump_response_matches_the_nonlinear_loop():
    verts = UNC.vertices(CAR)
    tab = {"ms": np.array([a for a, _ in verts]), "mu": np.array([b for _, b in verts])}
    for K, ctrl, tol in ((np.zeros(5), Passive(), 1e-4), (K_TUNED, K_TUNED, 0.02)):
        lin = an.bump_response(K, an.loop_models(passive=K is not K_TUNED), 0.005, an.BumpInput(), grad=False)
        r = mc.monte_carlo(
            ctrl, tab, road=bump(), t_end=3.0, delay=None if K is not K_TUNED else 0.005, progress=False, threads=1
        )
        assert np.allclose(lin.peak[:, 1], r.metrics["peak_acc"], rtol=tol)
        assert np.allclose(lin.peak[:, 2] / 0.08, r.metrics["max_deflection_ratio"], rtol=tol)


def test_bad_roads_are_refused():
    with pytest.raises(ValueError, match="road class 'Z'"):
        an.RoadSpectrum("Z", 20.0)
    with pytest.raises(ValueError, match="speed"):
        an.RoadSpectrum("C", -1.0)
    with pytest.raises(ValueError, match="cut-off"):
        an.RoadSpectrum("C", 20.0, cutoff=-0.1)
    with pytest.raises(ValueError, match="at least one road"):
        an.evaluate(K_TUNED, an.loop_models(), [], 0.005)
