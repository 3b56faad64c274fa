"""The Bessel-Legendre certificate of a fixed gain (docs/synthesis.md sec. 13, issue 22).

References: the exact delay margin pi / 2 of x' = -x(t - h) (the characteristic equation
s + e^{-s h} = 0 has its roots on the imaginary axis at s = +-j, h = pi / 2); the swept
H-infinity norm of ``analysis.hinf_norm_dde`` on a grid of the mass box, code that shares nothing
with the LMIs; today's Wirtinger certificate (its descriptor slack is a special case of the full
Finsler slack here, so order 1 can only be tighter).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import suspension as s
from suspension import analysis as an
from suspension import defaults
from suspension.synthesis import certify
from suspension.synthesis.blocks import NumpyOps
from suspension.synthesis.legendre import (
    MAX_ORDER,
    LegendreSelectors,
    check_level,
    legendre_blocks,
    legendre_feasible,
)
from suspension.synthesis.scaling import Plant
from suspension.synthesis.shipped import comfort_design

DESIGN = comfort_design()
K, DELAY = DESIGN.K, DESIGN.delay


@pytest.fixture(scope="module")
def cert():
    return certify(K, DELAY, method="legendre", order=1)


def _margin(order: int, tol: float = 1e-5) -> float:
    """The largest h certified for x' = -x(t - h) at ``order`` (bisection on the stability check)."""
    plant = Plant.make([[0.0]], [[1.0]], [[0.0]], [[0.0]])  # A = 0, A_d = B K = -1, no w, no z
    lo, hi = 0.5, 1.6
    while hi - lo > tol:
        h = 0.5 * (lo + hi)
        lo, hi = (h, hi) if check_level([plant], np.array([[-1.0]]), h, order, 1.0)[0] else (lo, h)
    return lo


def test_the_hierarchy_approaches_the_exact_delay_margin_from_below():
    exact = math.pi / 2
    h = [_margin(n) for n in (1, 2, 3)]
    assert all(v < exact for v in h)  # sound: never beyond the true margin
    assert h[0] < h[1] <= h[2] + 1e-5  # nested
    # the stated accuracy (docs/synthesis.md sec. 13): 0.3 % at order 1, 1e-4 at 2, 1e-5 at 3
    assert h[0] >= (1 - 3e-3) * exact and h[1] >= (1 - 1e-4) * exact and h[2] >= (1 - 1e-5) * exact


def test_a_second_order_example_with_a_closed_form_margin():
    # x' = A x + A_d x(t - h), A = diag(-2, -0.9), A_d = [[-1, 0], [-1, -1]] (the example of
    # Seuret and Gouaisbaut's hierarchy paper): both matrices are lower triangular, so the
    # characteristic equation factors into s + a + e^{-s h} = 0 with a = 2 (no crossing: stable
    # for every h) and a = 0.9, which crosses at w = sqrt(1 - a^2) for
    # h = (pi - atan(w / a)) / w = 6.17258.
    a = 0.9
    w = math.sqrt(1 - a * a)
    exact = (math.pi - math.atan(w / a)) / w
    plant = Plant.make(np.diag([-2.0, -0.9]), np.eye(2), np.zeros((2, 1)), np.zeros((1, 2)), np.zeros((1, 2)))
    Ad = np.array([[-1.0, 0.0], [-1.0, -1.0]])

    def margin(order: int) -> float:
        lo, hi = 5.0, 6.5
        while hi - lo > 1e-4:
            h = 0.5 * (lo + hi)
            lo, hi = (h, hi) if check_level([plant], Ad, h, order, 1.0)[0] else (lo, h)
        return lo

    h = [margin(n) for n in (1, 2, 3)]
    assert all(v < exact for v in h) and h[0] < h[1] < h[2]
    # the paper's 6.059 at N = 1 and 6.169 at N = 2; here N = 3 is within 2e-5 of the exact value
    assert h[0] == pytest.approx(6.059, abs=1e-3) and h[1] == pytest.approx(6.169, abs=1e-3)
    assert h[2] >= (1 - 5e-5) * exact


def test_the_certificate_is_above_the_swept_norm_over_the_box_and_within_5_percent(cert):
    car, act = s.QuarterCar(), s.HydraulicActuator()
    box = s.Uncertainty()
    swept = 0.0
    for ms in np.linspace(car.ms - box.ms, car.ms + box.ms, 3):
        for mu in np.linspace(car.mu - box.mu, car.mu + box.mu, 3):
            swept = max(swept, _swept(car, act, ms, mu))
    assert cert.certified and cert.method == "legendre" and cert.order == 1
    assert swept < cert.gamma <= 1.05 * swept
    assert cert.lmi_margin < 0


def _swept(car, act, ms, mu):
    m = an.linear_model(car, act, ms, mu)
    return an.hinf_norm_dde(m.A, m.loop(K), m.B1, m.C1, DELAY, m.D1 @ K.reshape(1, -1), points=4000)[0]


def test_order_one_is_no_looser_than_the_descriptor_wirtinger_certificate(cert):
    w = certify(K, DELAY, peak=False)
    assert w.certified and cert.gamma <= w.gamma  # 5.29 against 8.36 for the comfort design


def _scaled(cert):
    """The certificate's own scaled vertices, gain and delay."""
    sc, car = cert.scaling, s.QuarterCar()
    models = [an.linear_model(car, s.HydraulicActuator(), ms, mu) for ms, mu in s.Uncertainty().vertices(car)]
    return [sc.plant(m) for m in models], sc.scale_gain(K).reshape(1, -1), DELAY / sc.t0


def test_a_level_of_order_n_is_certified_at_order_n_plus_1(cert):
    # nested conditions: an order-N solution extends to order N + 1, so its level stays certified
    # (the scaled problem of the certificate itself)
    plants, Ks, h = _scaled(cert)
    ok, margin = check_level(plants, Ks, h, 2, cert.gamma)
    assert ok and margin < 0
    two = certify(K, DELAY, method="legendre", order=2)
    assert two.gamma <= cert.gamma * (1 + 1e-9)


def test_the_rebuild_rejects_a_perturbed_solution(cert):
    plants, Ks, h = _scaled(cert)
    sel = LegendreSelectors.make(1, 5, 1)
    V = dict(cert.variables)
    assert legendre_feasible(legendre_blocks(V, plants, Ks, h, cert.gamma**2, sel, NumpyOps))[0]
    # below the true norm no variables can pass; the certificate's own fail there
    assert not legendre_feasible(legendre_blocks(V, plants, Ks, h, (0.95 * cert.gamma) ** 2, sel, NumpyOps))[0]
    for name, change in (("M", lambda M: 0 * M), ("R_0", lambda R: -R), ("P_2", lambda P: P - 10 * np.eye(len(P)))):
        bad = {**V, name: change(V[name])}
        ok, margin, worst = legendre_feasible(legendre_blocks(bad, plants, Ks, h, cert.gamma**2, sel, NumpyOps))
        assert not ok and margin > 0, (name, worst)
    # another gain with the same variables: the proof is for the given K only
    ok, _, _ = legendre_feasible(legendre_blocks(V, plants, 1.2 * Ks, h, cert.gamma**2, sel, NumpyOps))
    assert not ok


def test_the_implied_peak_bounds_are_reported_not_imposed(cert):
    assert "not imposed" in cert.reason
    b = cert.peak_bounds
    assert set(b) >= {"deflection", "tire_load_ratio", "u", "energy"}
    assert b["energy"] == pytest.approx(defaults.EPS / cert.gamma**2)
    assert cert.peak_holds == (b["deflection"] <= defaults.ZMAX and b["tire_load_ratio"] <= 1)


@pytest.mark.parametrize("order", [0, MAX_ORDER + 1, 1.5, True, "2"])
def test_a_bad_order_is_refused_with_its_value(order):
    with pytest.raises(ValueError, match=r"order must be an integer from 1 to"):
        certify(K, DELAY, method="legendre", order=order)


def test_the_alternating_synthesis_certifies_a_lower_level_than_its_start():
    # design_master(method="legendre"): the Wirtinger start is certified first (its level), then
    # each K step with the slack fixed and the M step that re-certifies the new gain can only
    # lower it; the result passes the package's verification and stays above the swept norm of
    # independent code over the box
    from suspension.synthesis import design_master

    d = design_master(method="legendre", delay=DELAY, rounds=1)
    steps = [float(v) for v in d.status.split("(")[1].rstrip(")").split(" -> ")]
    assert len(steps) == 2 and steps[1] < steps[0] and d.gamma == pytest.approx(steps[1], rel=1e-3)
    assert d.certificate and d.verification.passed and d.lmi_margin < 0
    assert d.gamma < 5.25  # the start: 5.33; five rounds reach 4.81 (docs/synthesis.md sec. 13)
    car, act = s.QuarterCar(), s.HydraulicActuator()
    swept = 0.0
    for ms, mu in [(car.ms, car.mu), *s.Uncertainty().vertices(car)]:
        m = an.linear_model(car, act, ms, mu)
        swept = max(swept, an.hinf_norm_dde(m.A, m.loop(d.K), m.B1, m.C1, DELAY, m.D1 @ d.K.reshape(1, -1))[0])
    assert swept < d.gamma
    # certify() finds a certificate of this K at its level on its own
    assert certify(d.K, DELAY, method="legendre", gamma=d.gamma * 1.003).certified


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(order=0), "order must be an integer"),
        (dict(delay=0.0), "needs a delay > 0"),
        (dict(rounds=-1), "rounds"),
        (dict(eps_d=0.01), "takes the options order and rounds"),
    ],
)
def test_the_alternating_synthesis_refuses_bad_options(kw, match):
    from suspension.synthesis import design_master

    with pytest.raises(ValueError, match=match):
        design_master(method="legendre", **{"delay": DELAY, **kw})


@pytest.mark.parametrize(
    "args, match",
    [
        (["--method", "legendre", "--order", "9"], "order must be an integer from 1 to 8, got 9"),
        (["--order", "2"], "--order 2 applies to --method legendre only"),
    ],
)
def test_the_cli_refuses_a_bad_order_with_exit_2(args, match):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "suspension", "design", *args], capture_output=True, text=True)
    assert r.returncode == 2 and match in r.stderr and "Traceback" not in r.stderr


def test_order_auto_stops_at_order_one_when_it_is_within_two_percent_of_the_sweep(cert):
    auto = certify(K, DELAY, method="legendre", order="auto")
    assert auto.order == 1 and "order 1 chosen automatically (N = 1:" in auto.reason
    assert auto.gamma == pytest.approx(cert.gamma, rel=1e-12)  # the same search, the same level


def test_order_auto_raises_the_order_while_it_pays(monkeypatch, cert):
    # with the stopping rule forced to ask for more than the sweep allows, auto goes to N = 2 and
    # stops there because N = 2 gains less than the (enlarged) AUTO_GAIN; the lower level is kept
    import suspension.synthesis.certificate as certificate

    monkeypatch.setattr(certificate, "AUTO_RATIO", 1.0)
    monkeypatch.setattr(certificate, "AUTO_GAIN", 0.5)
    auto = certify(K, DELAY, method="legendre", order="auto")
    levels = auto.reason.split("automatically (")[1]
    assert "N = 1:" in levels and "N = 2:" in levels and "N = 3" not in levels
    assert auto.order in (1, 2) and auto.gamma <= cert.gamma * (1 + 2.5e-3)


def test_a_bad_order_names_auto_as_the_alternative():
    with pytest.raises(ValueError, match=r"from 1 to 8 or 'auto', got 'two'"):
        certify(K, DELAY, method="legendre", order="two")
