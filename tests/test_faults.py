"""Sensor faults, their detection and the bypass (docs/sensors.md sec. 10, docs/model.md M38-M40; issue 19).

References: the bypassed car against the passive car run from the state the bypass left,
bit for bit; each fault's detection against its drawn onset (the fault model of M38, whose
own arithmetic rust/faults.rs tests exactly); the rig's guard against the compiled loop on
the same samples; clean runs over the mass box and the roads for false alarms.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import suspension as s
from suspension import _core
from suspension.faults import DEFAULT_SPIKE, FaultGuard, FaultMonitor, SensorFault
from suspension.roads import Bump, Iso8608, flat

DELAY = 0.005
DESIGN = s.synthesis.comfort_design()
NOM = s.QuarterCar()
POINTS = [(NOM.ms, NOM.mu), *s.Uncertainty().vertices(NOM)]
RIG = s.RigController.from_design(DESIGN, s.Sensors(), DELAY, car=NOM)
MON = FaultMonitor()


def _car(ms: float, mu: float) -> s.QuarterCar:
    return dataclasses.replace(NOM, ms=ms, mu=mu)


def _run(car=NOM, road=None, t_end=8.0, faults=(), monitor=MON, sensors=RIG, decimate=1000, **kw):
    road = Iso8608("C", 20.0, seed=3) if road is None else road
    return s.simulate(
        car,
        controller=s.MasterSlave(DESIGN),
        road=road,
        t_end=t_end,
        delay=DELAY,
        sensors=sensors,
        faults=faults,
        monitor=monitor,
        decimate=decimate,
        **kw,
    )


def test_the_bypass_is_the_passive_car_from_the_state_it_leaves():
    # A stuck deflection sensor on a flat road from a displaced start: after the alarm the
    # loop must be the passive car (M40), which simulate(Passive) from that state gives.
    x0 = np.array([0.03, 0.0, 0.0, 0.0, 0.0, 0.0])
    r = _run(road=flat(), t_end=4.0, faults=[SensorFault("deflection", "stuck", at=2.5)], x0=x0, decimate=1)
    assert r.fault is not None and (r.fault.signal, r.fault.test) == ("deflection", "frozen")
    k = int(round(r.fault.time / r.dt)) + 1  # the bypass opens at the end of the alarm's step
    after = r.states[k:]
    assert np.all(after[:, 4] == 0.0) and np.all(after[:, 5] == 0.0) and np.all(r.force[k:] == 0.0)
    assert r.force[k - 1] != 0.0
    rest = s.simulate(NOM, controller=s.Passive(), road=flat(), t_end=(len(after) - 1) * r.dt, x0=after[0])
    np.testing.assert_array_equal(rest.states, after)


@pytest.mark.parametrize("kind", ["stuck", "dropout", "spike"])
@pytest.mark.parametrize("signal", ["deflection", "body_acc", "wheel_acc", "pressure"])
def test_stuck_dropout_and_spike_are_found_within_5_ms(kind, signal):
    # at a random time on ISO C at 20 m/s, at each vertex and the nominal car
    for i, (ms, mu) in enumerate(POINTS):
        r = _run(_car(ms, mu), road=Iso8608("C", 20.0, seed=i), faults=[SensorFault(signal, kind, at=(3.0, 6.0))])
        onset = r.fault_onsets[0]
        assert 3.0 <= onset <= 6.0
        assert r.fault is not None, (ms, mu)
        # stuck/dropout: three repeats or missing samples (3 ms) after the first sample at onset
        delay = r.fault.time - onset
        assert 0.0 <= delay <= 0.005, (ms, mu, delay)
        assert r.fault.signal == signal
        assert r.fault.test == {"stuck": "frozen", "dropout": "missing", "spike": "spike"}[kind]


def test_a_drift_is_found_and_the_car_then_rides_as_the_passive_car():
    # Default rates (DEFAULT_DRIFT: the default spike per second) on ISO C at 20 m/s, 30 s.
    # After the alarm the car is the passive car from another state: the seed's passive car
    # rings (body-mode damping ratio 0.085, amplitude time constant 1.8 s), so the ride from
    # the alarm to the end is within 5 % of the passive car's, not equal to it.
    for i, signal in enumerate(("deflection", "body_acc", "wheel_acc", "pressure")):
        road = Iso8608("C", 20.0, seed=10 + i)
        r = _run(road=road, t_end=30.0, faults=[SensorFault(signal, "drift", at=(3.0, 5.0))], decimate=1)
        assert r.fault is not None and r.fault.time > r.fault_onsets[0], signal
        assert r.fault.time - r.fault_onsets[0] <= 0.5, (signal, r.fault)
        passive = s.simulate(NOM, controller=s.Passive(), road=road, t_end=30.0)
        k = int(round(r.fault.time / r.dt)) + 1
        wk, wk_p = (_core.wk_filter(np.ascontiguousarray(x.body_acc), r.dt) for x in (r, passive))
        after = np.sqrt(np.mean(wk[k:] ** 2)) / np.sqrt(np.mean(wk_p[k:] ** 2))
        assert after <= 1.05, (signal, after)


def test_no_false_alarm_on_clean_roads_over_the_box():
    # 25 runs of 60 s (25 min): ISO B at 30, C at 20, D at 20 m/s at the nominal car and the
    # vertices, with the filter at the nominal masses; the seed's bump (at 0.5 s, the tests armed).
    for i, (ms, mu) in enumerate(POINTS):
        for cls, v in (("B", 30.0), ("C", 20.0), ("D", 20.0), ("D", 30.0)):
            r = _run(_car(ms, mu), road=Iso8608(cls, v, seed=50 + i), t_end=60.0)
            assert r.fault is None, (ms, mu, cls, v, r.fault)
        r = _run(_car(ms, mu), road=Bump(), t_end=3.0)
        assert r.fault is None, (ms, mu, "bump", r.fault)
    # twice the noise and a +2 bar pressure bias from the start: an offset the loop holds
    noisy = dataclasses.replace(s.Sensors(), noise=tuple(2 * n for n in s.Sensors().noise), bias={"pressure": 2e5})
    rig = s.RigController.from_design(DESIGN, noisy, DELAY, car=NOM)
    for ms, mu in POINTS:
        assert _run(_car(ms, mu), road=Iso8608("C", 20.0, seed=7), t_end=30.0, sensors=rig).fault is None


def test_an_hour_of_clean_driving_raises_no_alarm():
    # The false-alarm target is at most one per hour: an hour of ISO C at 20 m/s at the
    # nominal car (benches/sensor_faults.py and docs/sensors.md sec. 10 give the box).
    r = _run(road=Iso8608("C", 20.0, seed=5), t_end=3600.0, decimate=100_000, progress=False)
    assert r.fault is None and not r.diverged


def test_the_rig_guard_finds_what_the_compiled_loop_finds():
    r = _run(t_end=5.0, faults=[SensorFault("wheel_acc", "spike", at=3.2)], decimate=1)
    assert r.fault is not None
    guard = FaultGuard(RIG)
    RIG.reset()
    outs = []
    for k in range(r.y.shape[0]):
        outs.append(guard.step(r.y[k], tuple(r.flow_range[k]), r.delivered[k]))
        if guard.bypass:
            break
    RIG.reset()
    assert guard.fault == r.fault
    assert outs[-1] == 0.0 and np.array_equal(outs[:-1], r.u_master[: len(outs) - 1])
    # a NaN is a missing sample: three in a row trip the dropout test
    RIG.reset()
    guard = FaultGuard(RIG)
    y = r.y[0].copy()
    for k in range(5):
        y[1] = np.nan if k >= 1 else r.y[k, 1]
        y[0] = r.y[k, 0]
        guard.step(y, tuple(r.flow_range[k]), r.delivered[k])
    RIG.reset()
    assert guard.fault is not None and (guard.fault.signal, guard.fault.test) == ("body_acc", "missing")
    assert guard.fault.time == pytest.approx(3e-3)
    fresh = FaultGuard(RIG)
    with pytest.raises(ValueError, match=r"\['pressure'\] missing \(NaN\) before any sample"):
        fresh.step([0.0, 0.0, 0.0, np.nan])
    with pytest.raises(ValueError, match="y must be a sequence of 4 numbers"):
        fresh.step("abcd")
    RIG.reset()


def test_a_clean_run_with_the_monitor_is_the_run_without_it():
    a = _run(t_end=5.0)
    b = _run(t_end=5.0, monitor=None)
    assert a.fault is None
    np.testing.assert_equal(a.metrics.as_dict(), b.metrics.as_dict())
    assert b.fault is None and b.fault_onsets.size == 0


def test_bad_fault_and_monitor_inputs_are_named():
    with pytest.raises(ValueError, match="SensorFault.signal 'speed'"):
        SensorFault("speed", "stuck")
    with pytest.raises(ValueError, match="SensorFault.kind 'noise'"):
        SensorFault("deflection", "noise")
    with pytest.raises(ValueError, match="SensorFault.at"):
        SensorFault("deflection", "stuck", at=-1.0)
    with pytest.raises(ValueError, match="lo must be <= hi"):
        SensorFault("deflection", "stuck", at=(3.0, 2.0))
    with pytest.raises(ValueError, match="SensorFault.size"):
        SensorFault("deflection", "spike", size=float("nan"))
    assert SensorFault("pressure", "spike").size == DEFAULT_SPIKE["pressure"]
    with pytest.raises(ValueError, match="FaultMonitor.spike"):
        FaultMonitor(spike=0.0)
    with pytest.raises(ValueError, match="FaultMonitor.frozen must be >= 1"):
        FaultMonitor(frozen=0)
    with pytest.raises(ValueError, match="FaultMonitor.travel_window = 1000000.0 s must be at most 60"):
        FaultMonitor(travel_window=1e6)  # its ring would hold 10^9 samples
    with pytest.raises(ValueError, match="FaultMonitor.frozen"):
        FaultMonitor(frozen=True)
    with pytest.raises(ValueError, match="give sensors="):
        s.simulate(controller=s.MasterSlave(DESIGN), delay=DELAY, monitor=MON)
    with pytest.raises(ValueError, match=r"faults\[0\].signal 'spool' is not in the sensor set"):
        _run(faults=[SensorFault("spool", "stuck")])
    with pytest.raises(ValueError, match="faults must be a sequence"):
        _run(faults=SensorFault("deflection", "stuck"))
    with pytest.raises(ValueError, match="monitor must be a FaultMonitor"):
        _run(monitor="on")
    quiet = dataclasses.replace(s.Sensors(), noise={"deflection": 0.0})
    with pytest.raises(ValueError, match=r"noise RMS > 0 on every signal.*'deflection'"):
        MON.core_monitor(quiet)
    with pytest.raises(ValueError, match="FaultGuard.rig must be a RigController"):
        FaultGuard("rig")


def test_the_cli_runs_the_monitor_and_names_bad_faults():
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "suspension", "simulate", "--t-end", "2", "--sensors"]
    cmd.append("deflection,body_acc,wheel_acc,pressure")
    r = subprocess.run([*cmd, "--monitor", "--fault", "pressure:spike@1.2"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "faults: pressure spike from 1.2 s" in r.stdout
    assert "monitor: pressure failed the spike test at t = 1.2" in r.stdout and "bypass opened" in r.stdout
    for bad, said in (("pressure:spike", "must be SIGNAL:KIND@T"), ("pressure:spik@1", "SensorFault.kind 'spik'")):
        r = subprocess.run([*cmd, "--fault", bad], capture_output=True, text=True)
        assert r.returncode == 2 and said in r.stderr and "Traceback" not in r.stderr, r.stderr
    r = subprocess.run([sys.executable, "-m", "suspension", "simulate", "--monitor"], capture_output=True, text=True)
    assert r.returncode == 2 and "give --sensors as well" in r.stderr


def test_monte_carlo_runs_the_faults_and_the_monitor_as_simulate_does():
    from suspension import montecarlo as mc

    ms, mu = np.array([973.0, 800.0, 1150.0, 900.0]), np.array([114.0, 95.0, 130.0, 120.0])
    road = Iso8608("C", 20.0, seed=5)
    fault = SensorFault("pressure", "stuck", at=(1.0, 2.0))
    kw = dict(road=road, t_end=3.0, delay=DELAY, sensors=RIG, progress=False)
    res = mc.monte_carlo(DESIGN, {"ms": ms, "mu": mu}, faults=[fault], monitor=MON, **kw)
    assert res.bypassed.all() and np.isfinite(res.metrics["bypass_at"]).all()
    for i in range(ms.size):
        r = _run(_car(ms[i], mu[i]), road=dataclasses.replace(road, run_index=i), t_end=3.0, faults=[fault])
        assert r.fault is not None and 0 <= r.fault.time - r.fault_onsets[0] <= 0.005
        # the run of the batch (scalar loop) is the single run, bit for bit, bypass time included
        got = {k: v[i].item() for k, v in res.metrics.items()}
        np.testing.assert_equal(got, r.metrics.as_dict())
    # a clean batch with the monitor: no bypass; without the monitor: bypass_at is NaN throughout
    clean = mc.monte_carlo(DESIGN, {"ms": ms, "mu": mu}, monitor=MON, **dict(kw, t_end=10.0))
    assert not clean.bypassed.any()
    with pytest.raises(ValueError, match="give sensors= as well"):
        mc.monte_carlo(DESIGN, 2, road=road, t_end=0.1, delay=DELAY, monitor=MON, progress=False)


def test_a_results_directory_of_an_earlier_version_still_reads_back(tmp_path):
    # its chunks have no bypass_at column: the runs had no monitor, so it reads back as NaN
    from suspension import montecarlo as mc

    out = tmp_path / "mc"
    kw = dict(road=Iso8608("C", 20.0, seed=1), t_end=0.2, delay=DELAY, chunk_size=2, progress=False)
    first = mc.monte_carlo(DESIGN, 4, out=out, **kw)
    chunks = sorted(out.glob("chunk_*.npz"))
    assert len(chunks) == 2
    for p in chunks:
        with np.load(p) as z:
            old = {k: z[k] for k in z.files if k != "bypass_at"}
        np.savez(p, **old)
    again = mc.monte_carlo(DESIGN, 4, out=out, resume=True, **kw)
    assert np.isnan(again.metrics["bypass_at"]).all() and not again.bypassed.any()
    np.testing.assert_equal(again.metrics, first.metrics)


def test_the_montecarlo_cli_runs_the_monitor():
    import subprocess
    import sys

    cmd = [sys.executable, "-m", "suspension", "montecarlo", "--n", "3", "--t-end", "3", "--road", "iso8608:C"]
    cmd += ["--delay", "0.005", "--sensors", "deflection,body_acc,wheel_acc,pressure", "--quiet"]
    r = subprocess.run([*cmd, "--monitor"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "monitor: 0 of 3 runs opened the strut's bypass (a sensor fault found)" in r.stdout
    r = subprocess.run([*cmd[:10], "--monitor"], capture_output=True, text=True)
    assert r.returncode == 2 and "give --sensors as well" in r.stderr and "Traceback" not in r.stderr
