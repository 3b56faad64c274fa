"""Road preview in the compiled loop (simulate(preview=...), rust/preview.rs, docs/model.md M41, issue 21).

References: the feedforward recomputed here in numpy from the road's heights (the register of
M41 written as a correlation), checked against what the run's master issued (its delayed
output minus K x of the same sample); a run with zero gains, which must be the run without a
preview bit for bit; the passive car and the feedback-only run of the same road.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

import suspension as s
from suspension.roads import Bump, Iso8608, profile

DESIGN = s.synthesis.comfort_design()
DT, DELAY = 1e-4, DESIGN.delay
D = round(DELAY / DT)


def _run(road, t_end, preview=None, car=s.QuarterCar(), **kw):
    return s.simulate(car, controller=s.MasterSlave(DESIGN), road=road, t_end=t_end, delay=DELAY,
                      preview=preview, **kw)  # fmt: skip


def test_the_master_adds_the_feedforward_of_the_road_ahead():
    # a smooth random profile, long enough for the window: u_ff,k = -sum_j F_j xi_{k+j},
    # xi_i = w_c (z_{i+1} - a z_i) / (1 - a) on the heights at the controller samples
    rng = np.random.default_rng(3)
    n, t_end = 6000, 0.6
    z = np.cumsum(rng.standard_normal(n + 4000)) * 1e-4
    pv = s.Preview(0.05, noise=0.0).designed(DESIGN.K, DELAY)
    r = _run(profile(z, DT), t_end, pv)
    m, N = round(pv.period / DT), pv.taps
    zi = z[::m][: n // m + N + 2]
    a = math.exp(-pv.cutoff_rate * pv.period)
    xi = pv.cutoff_rate * (zi[1:] - a * zi[:-1]) / (1 - a)
    uff = -np.correlate(xi, pv.gains, mode="valid")  # uff[i] at sample i
    k = np.arange(D, n + 1)
    issued = r.u_desired[k] - r.states[k - D, :5] @ DESIGN.K  # the master's output at k - D, less K x
    want = uff[(k - D) // m]
    np.testing.assert_allclose(issued, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
    assert np.abs(want).max() > 0.01  # the feedforward is not trivially zero


def test_zero_gains_are_the_run_without_preview_bit_for_bit():
    road = Iso8608("C", 20.0, seed=4)
    zero = s.Preview(0.02, gains=np.zeros(20))
    a, b = _run(road, 2.0, zero), _run(road, 2.0)
    np.testing.assert_array_equal(list(a.metrics.as_dict().values()), list(b.metrics.as_dict().values()))
    np.testing.assert_array_equal(a.states, b.states)


def test_the_preview_noise_is_seeded_by_the_run():
    pv = s.Preview(0.05, noise=0.002).designed(DESIGN.K, DELAY)
    r1, r2 = (_run(Iso8608("C", 20.0, seed=1), 1.0, pv) for _ in range(2))
    np.testing.assert_array_equal(r1.u_desired, r2.u_desired)
    r3 = _run(Iso8608("C", 20.0, seed=1, run_index=1), 1.0, pv)
    assert not np.array_equal(r1.u_desired, r3.u_desired)


@pytest.mark.parametrize("plant", [(s.QuarterCar().ms, s.QuarterCar().mu), *s.Uncertainty().vertices(s.QuarterCar())])
def test_preview_lowers_the_bump_at_every_vertex(plant):
    car = dataclasses.replace(s.QuarterCar(), ms=plant[0], mu=plant[1])
    bump = Bump(start=0.5)
    pv = s.Preview(0.2).designed(DESIGN.K, DELAY)  # designed at the nominal car
    passive = s.simulate(car, road=bump, t_end=3.0).metrics.peak_acc
    fb = _run(bump, 3.0, car=car).metrics
    pr = _run(bump, 3.0, pv, car=car).metrics
    assert pr.peak_acc < 0.85 * fb.peak_acc and pr.peak_acc < 0.7 * passive  # 0.51-0.65 of passive
    assert pr.max_deflection_ratio < 1 and pr.max_tire_ratio < 1


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: s.Preview(0.0), "preview time"),
        (lambda: s.Preview(0.0105), "whole"),
        (lambda: s.Preview(0.2, noise=-1.0), "preview noise"),
        (lambda: s.Preview(0.2, speed_error=1.5), "speed_error"),
        (lambda: s.Preview(0.01, gains=np.ones(3)), "preview gains must be 10"),
        (lambda: s.Preview(0.01, gains=[np.nan] * 10), "preview gains"),
        (lambda: s.Preview(0.2, design_road="C"), "design_road"),
    ],
)
def test_bad_previews_name_the_parameter(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_bad_uses_of_a_preview_are_refused():
    pv = s.Preview(0.01, gains=np.ones(10))
    with pytest.raises(ValueError, match="full-state master"):
        s.simulate(road=Bump(), t_end=0.1, preview=pv)  # Passive
    with pytest.raises(ValueError, match="full-state master"):
        s.simulate(controller=s.MasterSlave(DESIGN), road=Bump(), t_end=0.1, delay=DELAY, sensors=s.Sensors(),
                   preview=pv)  # fmt: skip
    with pytest.raises(ValueError, match="preview must be a Preview"):
        _run(Bump(), 0.1, "0.2 s")
    with pytest.raises(ValueError, match="profile length"):
        _run(profile(np.zeros(1001), DT), 0.1, pv)  # the window runs past the profile's end
    with pytest.raises(ValueError, match="period"):
        s.simulate(controller=s.MasterSlave(DESIGN), road=Bump(), t_end=0.3, dt=3e-4, delay=0.0003, preview=pv)


def test_the_cli_runs_a_preview_and_refuses_bad_preview_options():
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "suspension", "simulate", "--design", "comfort", "--t-end", "3"]
    ok = subprocess.run([*cmd, "--preview-time", "0.2", "--bump-start", "0.5"], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr
    assert "preview: 0.2 s ahead at 1000 Hz, 200 gains" in ok.stdout
    for bad, match in (
        (["--preview-time", "0.0105"], "--preview-time=0.0105 must be a whole"),
        (["--preview-noise", "0.002"], "need --preview-time"),
        (["--preview-time", "0.2", "--preview-speed-error", "2"], "--preview-speed-error must be in (-1, 1)"),
        (["--preview-time", "0.2", "--sensors", "deflection,body_acc,wheel_acc,pressure"], "full-state master"),
    ):
        r = subprocess.run([*cmd, *bad], capture_output=True, text=True)
        assert r.returncode == 2 and match in r.stderr and "Traceback" not in r.stderr, (bad, r.stderr)


def test_a_lost_preview_drains_without_a_jump():
    # the sensor stops delivering at 1 s: the run is the clean one until then, the feedforward
    # runs out over tp and is exactly zero from t_lost + tp on, and it never steps by more than
    # the clean run's largest step between samples (M41a)
    road = Iso8608("C", 20.0, seed=2)
    pv = s.Preview(0.2).designed(DESIGN.K, DELAY)
    lost = dataclasses.replace(pv, lost_at=1.0)
    a, b = _run(road, 2.0, pv), _run(road, 2.0, lost)
    k_lost = round(1.0 / DT)
    np.testing.assert_array_equal(a.u_desired[: k_lost + D], b.u_desired[: k_lost + D])
    k = np.arange(D, a.t.size)

    def ff(r):
        return r.u_desired[k] - r.states[k - D, :5] @ DESIGN.K

    fa, fb = ff(a), ff(b)
    after = (k - D) * DT >= 1.0 + 0.2
    assert np.abs(fb[after]).max() < 1e-12 * np.abs(fa).max()
    assert np.abs(np.diff(fb)).max() <= np.abs(np.diff(fa)).max()
    assert not b.diverged and b.metrics.wk_rms < s.simulate(road=road, t_end=2.0).metrics.wk_rms


def test_a_bad_lost_at_is_refused():
    with pytest.raises(ValueError, match="preview lost_at"):
        s.Preview(0.2, lost_at=-1.0)


def test_the_monte_carlo_runs_the_preview_of_simulate_bit_for_bit(tmp_path):
    # run i of the batch is simulate on road run i with the same preview, its noise from (seed, i)
    from suspension.montecarlo import table

    pv = s.Preview(0.05, noise=0.001).designed(DESIGN.K, DELAY)
    road = Iso8608("C", 20.0, seed=5)
    cols = table({"ms": [900.0, 1100.0, 973.0], "mu": [100.0, 130.0, 114.0]})
    mc = s.monte_carlo(DESIGN, cols, road=road, t_end=1.0, delay=DELAY, seed=5, preview=pv, out=tmp_path / "mc")
    for i in range(3):
        car = dataclasses.replace(s.QuarterCar(), ms=float(cols["ms"][i]), mu=float(cols["mu"][i]))
        r = _run(Iso8608("C", 20.0, seed=5, run_index=i), 1.0, pv, car=car, decimate=100)
        assert mc.metrics["wk_rms"][i] == r.metrics.wk_rms and mc.metrics["peak_acc"][i] == r.metrics.peak_acc
    without = s.monte_carlo(DESIGN, cols, road=road, t_end=1.0, delay=DELAY, seed=5)
    assert not np.array_equal(without.metrics["wk_rms"], mc.metrics["wk_rms"])
    other = dataclasses.replace(pv, noise=0.002)
    with pytest.raises(ValueError):  # the results directory belongs to another preview
        s.monte_carlo(DESIGN, cols, road=road, t_end=1.0, delay=DELAY, seed=5, preview=other, out=tmp_path / "mc",
                      resume=True)  # fmt: skip
    with pytest.raises(ValueError, match="full-state master"):
        s.monte_carlo(s.Passive(), cols, road=road, t_end=1.0, preview=pv)


def test_the_montecarlo_cli_runs_a_preview():
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "suspension", "montecarlo", "--n", "4", "--road", "iso8608:C", "--t-end", "1",
           "--design", "comfort", "--delay", "0.005", "--preview-time", "0.05"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "preview: 0.05 s ahead at 1000 Hz, 50 gains" in r.stdout
    bad = subprocess.run([*cmd[:-2], "--delay-max", "0.008", "--preview-time", "0.05"], capture_output=True, text=True)
    assert bad.returncode == 2 and "not --delay-max" in bad.stderr and "Traceback" not in bad.stderr
