"""The sampled observer-based master in the compiled loop (docs/sensors.md sec. 8).

References: the compiled rig controller driven from Python with the run's own
measurement record (bit for bit), single runs against Monte-Carlo rows, and Monte
Carlos against themselves over lanes, threads and chunkings. The plain-Python loop
of the same equations is tests/test_sensing_reference.py.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import suspension as s
from suspension.montecarlo import mass_box
from suspension.roads import Bump, Iso8608

DELAY = 0.005
K = s.synthesis.comfort_design().K
CMD = [sys.executable, "-m", "suspension"]


@pytest.mark.parametrize("authority, xv_max", [(False, 0.01), (True, 0.01), (True, 0.0015)])
def test_the_rig_controller_replays_simulate_bit_for_bit(authority, xv_max):
    ms = s.MasterSlave(K, authority=authority, xv_max=xv_max)
    r = s.simulate(controller=ms, road=Bump(), t_end=1.0, delay=DELAY, sensors=s.Sensors())
    assert not r.diverged
    assert r.y.shape == (1001, 4) and r.u_master.shape == (1001,)
    np.testing.assert_array_equal(r.t_samples, np.arange(1001) * 1e-3)
    assert (r.flow_range is not None) == authority
    ctrl = r.sensors
    ctrl.reset()
    got, held = [], []
    for k, y in enumerate(r.y):
        fr = None if r.flow_range is None else tuple(r.flow_range[k])
        got.append(ctrl.step(y, fr, None if r.delivered is None else float(r.delivered[k])))
        held.append(ctrl.held)
    assert np.array_equal(np.array(got), r.u_master)
    if xv_max < 0.01:
        # the anti-windup clip (M35) acted: some held demand sits on the flow range
        u_kd = np.concatenate([np.zeros(5), r.u_master[:-5]])
        assert np.any(np.array(held) != u_kd)
        lo, hi = r.flow_range.T
        assert np.all((np.array(held) >= lo) & (np.array(held) <= hi))


def test_the_slave_reference_is_the_ramp_between_held_demands():
    # M33: u_desired at step j of period k is v_k + j dt (v_{k+1} - v_k) / h, v_k = u_{k-d}
    r = s.simulate(controller=s.MasterSlave(K), road=Bump(), t_end=0.2, delay=DELAY, decimate=1, sensors=s.Sensors())
    v = np.concatenate([np.zeros(5), r.u_master])[: r.u_master.size + 1]
    j = np.arange(r.t.size) % 10
    k = np.arange(r.t.size) // 10
    want = v[k] + (j * 1e-4) * ((v[k + 1] - v[k]) / 1e-3)
    np.testing.assert_allclose(r.u_desired, want, rtol=1e-12, atol=1e-15)


def test_sensors_track_the_full_state_loop_on_an_iso_road():
    road = Iso8608("C", 20.0)
    ms = s.MasterSlave(K, authority=True)
    full = s.simulate(controller=ms, road=road, t_end=5.0, delay=DELAY).metrics
    four = s.simulate(controller=ms, road=road, t_end=5.0, delay=DELAY, sensors=s.Sensors()).metrics
    passive = s.simulate(road=road, t_end=5.0).metrics
    assert not four.diverged
    assert abs(four.wk_rms / full.wk_rms - 1) < 0.15 and four.wk_rms < 0.6 * passive.wk_rms


def test_monte_carlo_with_sensors_is_bit_identical_across_lanes_threads_and_chunks():
    samples = mass_box(13, seed=2)
    kw = dict(road=Iso8608("C", 20.0), t_end=0.4, delay=DELAY, seed=5, sensors=s.Sensors(), progress=False)
    a = s.monte_carlo(K, samples, lanes=1, threads=1, chunk_size=13, **kw)
    b = s.monte_carlo(K, samples, lanes=None, threads=2, chunk_size=4, **kw)
    c = s.monte_carlo(K, samples, lanes=8, threads=2, chunk_size=5, **kw)
    for k in s.montecarlo.METRICS:
        np.testing.assert_array_equal(a.metrics[k], b.metrics[k])
        np.testing.assert_array_equal(a.metrics[k], c.metrics[k])
    full = s.monte_carlo(K, samples, **{**kw, "sensors": None})
    assert a.config_hash != full.config_hash and "sensors" in a.config and "sensors" not in full.config
    # row 3 is the single run with that row's masses, road and noise (run index 3), the filter on the base car
    car = s.QuarterCar(ms=float(samples["ms"][3]), mu=float(samples["mu"][3]))
    rig = s.observer.loop_controller(s.Sensors(), K, DELAY, s.QuarterCar(), road=Iso8608("C", 20.0))
    one = s.simulate(
        car,
        controller=s.MasterSlave(K),
        road=Iso8608("C", 20.0, seed=5, run_index=3),
        t_end=0.4,
        delay=DELAY,
        sensors=rig,
    ).metrics
    assert one.wk_rms == a.metrics["wk_rms"][3] and one.peak_acc == a.metrics["peak_acc"][3]


def test_design_controller_and_its_rate():
    d = s.synthesis.comfort_design()
    ctrl = d.controller(rate=2000.0)
    assert ctrl.sensors.rate == 2000.0 and ctrl.delay_samples == 10 and np.array_equal(ctrl.K, d.K)
    two = d.controller(("deflection", "body_acc"), q_scale=1e-4)
    assert two.sensors.signals == ("deflection", "body_acc")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(controller=s.Passive(), sensors=s.Sensors()), "MasterSlave"),
        (dict(sensors=s.Sensors(rate=3000.0)), "rate"),
        (dict(sensors=s.Sensors(rate=300.0)), "delay"),
        (dict(sensors=("deflection", "tire")), "tire"),
        (dict(sensors="deflection"), "sensors must be"),
        (dict(sensors=s.RigController.from_design(K * 1.01, s.Sensors(), DELAY)), "K"),
        (dict(sensors=s.RigController.from_design(K, s.Sensors(), 0.004)), "delay"),
    ],
)
def test_bad_sensor_inputs_name_what_is_wrong(kwargs, match):
    kw = dict(controller=s.MasterSlave(K), road=Bump(), t_end=0.05, delay=DELAY) | kwargs
    with pytest.raises(ValueError, match=match):
        s.simulate(**kw)


def test_monte_carlo_refuses_sensors_it_cannot_run():
    samples = mass_box(3, seed=1)
    with pytest.raises(ValueError, match="master-slave"):
        s.monte_carlo(s.Passive(), samples, t_end=0.05, sensors=s.Sensors(), progress=False)
    mixed = dict(samples, delay=np.array([0.005, 0.004, 0.005]))
    with pytest.raises(ValueError, match="one delay"):
        s.monte_carlo(K, mixed, t_end=0.05, sensors=s.Sensors(), progress=False)


def test_cli_simulate_on_sensors(tmp_path):
    args = ["simulate", "--t-end", "0.3", "--sensors", "deflection,body_acc,wheel_acc,pressure", "--rate", "1000"]
    out = tmp_path / "run.npz"
    p = subprocess.run(CMD + args + ["--out", str(out)], capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "peak_acc = " in p.stdout
    with np.load(out) as z:
        assert z["y"].shape == (301, 4) and z["u_master"].shape == (301,)
    for bad, word in [
        (["--sensors", "deflection,tire"], "tire"),
        (["--rate", "500"], "--rate 500 needs --sensors"),
        (["--sensors", "deflection", "--controller", "passive"], "--sensors needs"),
        (["--sensors", "deflection", "--rate", "3000"], "rate"),
    ]:
        p = subprocess.run(CMD + ["simulate", "--t-end", "0.05", *bad], capture_output=True, text=True, cwd=tmp_path)
        assert p.returncode == 2 and word in p.stderr and "Traceback" not in p.stderr, p.stderr
        assert sum("error" in line for line in p.stderr.splitlines()) == 1, p.stderr


def test_cli_montecarlo_on_sensors(tmp_path):
    # at the CLI's default delay 0 the slave's ramp runs from u_{k-1} to u_k (M33); the comfort
    # design stays bounded there (the default 5 ms Wirtinger master diverges at 0 ms with or
    # without sensors)
    base = ["montecarlo", "--n", "4", "--t-end", "0.5", "--road", "iso8608:C", "--quiet"]
    for extra in (["--design", "comfort"], ["--delay", "0.005"]):
        args = base + extra + ["--sensors", "deflection,body_acc,wheel_acc,pressure"]
        p = subprocess.run(CMD + args, capture_output=True, text=True, cwd=tmp_path)
        assert p.returncode == 0, p.stderr
        assert any(ln.split()[:2] == ["diverged", "0/4"] for ln in p.stdout.splitlines()), p.stdout
    p = subprocess.run(CMD + base + ["--sensors", "deflection", "--delay-max", "0.008"], capture_output=True, text=True)
    assert p.returncode == 2 and "one delay" in p.stderr and "Traceback" not in p.stderr
