"""The observer loop that holds over the mass box, for hours (docs/sensors.md sec. 9, issue 19).

References: the loop's decay rate against the eigenvalues of the discrete loop built
independently of the check; the box filter's choice against a brute-force grid over the
decay margin; the long nonlinear runs against the full-state loop and the passive car
of the same plant, road and seed.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
import warnings

import numpy as np
import pytest

import suspension as s
from suspension import defaults
from suspension.analysis import box_filter, kalman_estimator, loop_decay, verify_sampled
from suspension.errors import LoopCheckError, LoopWarning
from suspension.roads import Bump, Iso8608, flat

DELAY = 0.005
DESIGN = s.synthesis.comfort_design()  # its MasterSlave has the authority-aware slave
K = DESIGN.K
NOM = s.QuarterCar()
VERTICES = s.Uncertainty().vertices(NOM)
CMD = [sys.executable, "-m", "suspension"]


def _car(ms: float, mu: float) -> s.QuarterCar:
    return dataclasses.replace(NOM, ms=ms, mu=mu)


def test_the_plain_filter_is_stable_on_paper_and_fails_the_decay_check():
    # The mode: rho = 0.9999965 per 1 ms at the nominal masses, a decay of 0.0035 1/s
    # (a time constant of minutes), which the nonlinear loop turned into a drift to the stops.
    plain = kalman_estimator(s.Sensors(), decay=0.0)
    rep = verify_sampled(K, s.Sensors(), DELAY, estimator=plain, hinf=False, grid=0)
    assert rep.stable and not rep.passed
    assert 0.0 < rep.decay.min() < 0.01
    box = verify_sampled(K, s.Sensors(), DELAY, hinf=False, grid=0)
    assert box.stable and box.passed and box.decay.min() >= defaults.LOOP_MIN_DECAY
    # the check agrees with the loop's eigenvalues computed here
    est = box_filter(K, s.Sensors(), DELAY)[0]
    chk = loop_decay(K, est, s.Sensors(), DELAY, points=box.points)
    np.testing.assert_allclose(chk.rho, box.rho, rtol=1e-12)


@pytest.mark.parametrize("rate", [1000.0, 2000.0])
def test_the_box_filter_beats_every_decay_margin_of_a_grid(rate):
    sensors = s.Sensors(rate=rate)
    est, chk = box_filter(K, sensors, DELAY)
    grid = [loop_decay(K, kalman_estimator(sensors, decay=a), sensors, DELAY).worst for a in np.linspace(0.0, 3.0, 31)]
    assert chk.worst >= max(grid) - 0.02
    assert chk.worst >= defaults.LOOP_MIN_DECAY
    # its poles are inside the guaranteed circle e^{-alpha h} (M37)
    assert np.abs(est.poles).max() <= np.exp(-est.decay * sensors.period) * (1 + 1e-9)


def test_a_sensor_set_that_cannot_hold_the_box_is_refused_with_the_reason():
    # Without the pressure, the filter at the nominal masses is unstable at the vertices for
    # every decay margin and road weight the box filter tries.
    two = ("deflection", "body_acc", "wheel_acc")
    kw = dict(controller=s.MasterSlave(DESIGN), road=Bump(), t_end=0.2, delay=DELAY)
    with pytest.raises(LoopCheckError, match=r"unstable at ms = .* kg, mu = .* kg: rho = "):
        s.simulate(sensors=two, **kw)
    with pytest.warns(LoopWarning, match="sampled observer loop is unstable"):
        r = s.simulate(sensors=two, allow_unverified=True, **kw)
    assert r.sensors.sensors.signals == two
    with pytest.raises(LoopCheckError, match="unstable"):
        s.monte_carlo(
            K, s.montecarlo.mass_box(2, seed=1), road=Bump(), t_end=0.2, delay=DELAY, sensors=two, progress=False
        )
    with pytest.raises(ValueError, match="allow_unverified must be True or False"):
        s.simulate(sensors=s.Sensors(), allow_unverified=1, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        s.simulate(sensors=s.Sensors(), **kw)  # the default set passes, without a warning


def test_the_cli_refuses_an_unverified_loop_and_runs_it_on_request():
    base = [*CMD, "simulate", "--sensors", "deflection,body_acc,wheel_acc", "--t-end", "0.2"]
    p = subprocess.run(base, capture_output=True, text=True)
    assert p.returncode == 2, p.stderr
    last = p.stderr.strip().splitlines()[-1]
    assert "error: sensors ['deflection', 'body_acc', 'wheel_acc']: the sampled observer loop is" in last
    assert "allow_unverified" in last and "Traceback" not in p.stderr
    p = subprocess.run([*base, "--allow-unverified"], capture_output=True, text=True)
    assert p.returncode == 0 and "Traceback" not in p.stderr
    warned = [ln for ln in p.stderr.splitlines() if "warning" in ln]
    assert len(warned) == 1 and warned[0].startswith("suspension: warning: sensors ['deflection', 'body_acc'")


@pytest.mark.parametrize("plant", [(NOM.ms, NOM.mu), *VERTICES])
def test_an_hour_on_a_flat_road_stays_with_the_full_state_loop(plant):
    # The plain filter drifted from 0.4 mm at 60 s to 81 mm (beyond zmax) at 400 s. The filter
    # is designed at the nominal masses, off the plant's at the vertices.
    rig = s.RigController.from_design(K, s.Sensors(), DELAY)
    r = s.simulate(
        _car(*plant),
        controller=s.MasterSlave(DESIGN),
        road=flat(),
        t_end=3600.0,
        delay=DELAY,
        sensors=rig,
        decimate=1000,
    )
    assert not r.diverged
    assert np.abs(r.deflection).max() < 2e-3  # the full-state loop stays at 0 on a flat road
    assert abs(np.mean(r.deflection[-600:])) < 2e-3
    assert r.metrics.w0_floor_steps == 0


def _bump_ratio(plant, filt, sensors):
    car = _car(*plant)
    points = None if filt == (NOM.ms, NOM.mu) else [(NOM.ms, NOM.mu), *VERTICES]  # the car is in the seed's box
    rig = s.RigController.from_design(K, sensors, DELAY, car=_car(*filt), points=points)
    r = s.simulate(car, controller=s.MasterSlave(DESIGN), road=Bump(), t_end=3.0, delay=DELAY, sensors=rig)
    p = s.simulate(car, road=Bump(), t_end=3.0)
    return r.metrics.peak_acc / p.metrics.peak_acc, r.metrics.w0_floor_steps


def test_the_bump_at_every_vertex_with_every_filter_beats_the_passive_car():
    # Target of issue 19: peak <= 0.9x passive, no w0-floor step, for the 20 pairs of plant
    # vertex and filter model point. The lock-up it reported: plant and filter at (778, 89), 3.44x.
    for plant in VERTICES:
        for filt in [(NOM.ms, NOM.mu), *VERTICES]:
            ratio, floor = _bump_ratio(plant, filt, s.Sensors())
            assert ratio <= 0.9 and floor == 0, (plant, filt, ratio, floor)


@pytest.mark.parametrize("bias", [2e5, -2e5], ids=["+2 bar", "-2 bar"])
def test_the_bump_with_twice_the_noise_and_a_pressure_bias(bias):
    # The reproducers: 2x noise and +2 bar gave 3.41x passive at (1168, 89) and 3.48x at
    # (778, 89), the filter at the nominal masses. (A filter modelled at a vertex is not yet held
    # to this with a bias: the filter has no bias state, docs/sensors.md sec. 9.)
    base = s.Sensors()
    sensors = dataclasses.replace(base, noise=tuple(2 * n for n in base.noise), bias={"pressure": bias})
    for plant in VERTICES:
        ratio, floor = _bump_ratio(plant, (NOM.ms, NOM.mu), sensors)
        assert ratio <= 0.9 and floor == 0, (plant, ratio, floor)


def test_ten_minutes_of_iso_c_at_the_light_vertex():
    # With the plain filter ISO C at 20 m/s at the light vertex reached 186 mm in 600 s.
    car = _car(*VERTICES[0])
    road = Iso8608("C", 20.0, seed=1)
    kw = dict(road=road, t_end=600.0, decimate=1000)
    r = s.simulate(car, controller=s.MasterSlave(DESIGN), delay=DELAY, sensors=s.Sensors(), **kw)
    f = s.simulate(car, controller=s.MasterSlave(DESIGN), delay=DELAY, **kw)
    p = s.simulate(car, **kw)
    assert not r.diverged
    assert r.metrics.wk_rms < p.metrics.wk_rms
    assert r.metrics.max_deflection_ratio <= max(1.0, p.metrics.max_deflection_ratio)
    assert abs(np.mean(r.deflection) - np.mean(f.deflection)) < 2e-3


@pytest.mark.parametrize("plant", VERTICES)
def test_ten_minutes_of_iso_d_at_20_m_s_at_every_vertex_with_the_nominal_filter(plant):
    # A rougher road than the tuning's (C 20), for minutes, with the filter's masses 20 % off
    # the plant's: an earlier release diverged here at the light vertex (docs/sensors.md sec. 9)
    car = _car(*plant)
    kw = dict(road=Iso8608("D", 20.0, seed=1), t_end=600.0, decimate=1000)
    rig = s.RigController.from_design(DESIGN)  # the filter at the nominal masses
    r = s.simulate(car, controller=s.MasterSlave(DESIGN), delay=DELAY, sensors=rig, **kw)
    p = s.simulate(car, **kw)
    assert not r.diverged
    assert r.metrics.wk_rms < 0.7 * p.metrics.wk_rms  # 0.48-0.59 of the passive car's
    assert r.metrics.max_tire_ratio <= p.metrics.max_tire_ratio
    assert r.metrics.max_deflection_ratio <= p.metrics.max_deflection_ratio


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: kalman_estimator(s.Sensors(), decay=-1.0), "decay must be >= 0"),
        (lambda: kalman_estimator(s.Sensors(), decay=True), "decay"),
        (lambda: kalman_estimator(s.Sensors(), decay=float("nan")), "decay"),
        (lambda: kalman_estimator(s.Sensors()).with_decay(-0.5), "decay must be >= 0"),
        (lambda: box_filter(K, s.Sensors(), DELAY, max_decay=0.0), "max_decay"),
        (lambda: box_filter(K, s.Sensors(), 0.0045), "delay"),
        (lambda: verify_sampled(K, s.Sensors(), DELAY, min_decay=-1.0, hinf=False, grid=0), "min_decay"),
        (lambda: s.RigController.from_design(K, s.Sensors(), DELAY, decay="fast"), "decay"),
    ],
)
def test_bad_filter_options_name_the_parameter(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_the_two_sensor_set_is_refused_by_the_bump_screen_with_the_reason():
    # issue 19: "the two-sensor set either meets the bump and ISO C targets or is refused with
    # the reason". It passes the linear decay check and then, on the seed's bump, is worse than
    # the passive car at the heavy vertices where the same gain on the full state is better.
    two = ("deflection", "body_acc")
    with pytest.raises(LoopCheckError, match=r"bump at ms = 1168 kg, mu = 89 kg .* 1\.0\dx the passive car"):
        s.simulate(controller=s.MasterSlave(DESIGN), road=Bump(), t_end=0.5, delay=DELAY, sensors=two)
    with pytest.warns(LoopWarning, match="seed's bump"):
        s.simulate(
            controller=s.MasterSlave(DESIGN), road=Bump(), t_end=0.5, delay=DELAY, sensors=two, allow_unverified=True
        )
    # the default set passes it at every point of the box
    s.simulate(controller=s.MasterSlave(DESIGN), road=Bump(), t_end=0.5, delay=DELAY, sensors=s.Sensors())


def test_the_bump_screen_gives_the_figures_of_three_plain_simulations():
    # Reference: the public simulate() of the passive car, of the full state and of the given
    # RigController (run after its warning), at each point; the screen's own compiled runs must
    # give the same peaks to the bit.
    from suspension.observer import bump_screen

    rig = s.RigController.from_design(K, ("deflection", "body_acc"), DELAY)
    ctl = s.MasterSlave(DESIGN)
    points = [(NOM.ms, NOM.mu), VERTICES[2]]
    got = bump_screen(rig, ctl, NOM, s.HydraulicActuator(), 1e-4, points)
    for g, (ms, mu) in zip(got, points):
        car = _car(ms, mu)
        kw = dict(road=Bump(), t_end=3.0, decimate=1000)
        assert g.passive == s.simulate(car, controller=s.Passive(), **kw).metrics.peak_acc
        assert g.full_state == s.simulate(car, controller=ctl, delay=DELAY, **kw).metrics.peak_acc
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", LoopWarning)
            r = s.simulate(car, controller=ctl, delay=DELAY, sensors=rig, allow_unverified=True, **kw)
        assert g.sensors == r.metrics.peak_acc
    assert not got[0].refused and got[1].refused  # (1168, 89): 1.03x passive against 0.685x


def test_the_cli_refuses_the_two_sensor_comfort_loop_with_exit_2(tmp_path):
    # the CLI's sensor set is checked as the API's: over the box, not only at the run's car
    # (where the two-sensor loop is 0.92x passive and would have run)
    cmd = [*CMD, "simulate", "--design", "comfort", "--sensors", "deflection,body_acc", "--t-end", "0.3", "--quiet"]
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2 and "on the seed's bump at ms = 1168 kg, mu = 89 kg" in r.stderr
    assert "Traceback" not in r.stderr
    ok = subprocess.run([*cmd[:-1], "--allow-unverified", "--quiet"], capture_output=True, text=True, cwd=tmp_path)
    assert ok.returncode == 0 and "seed's bump" in ok.stderr
