"""Sensor faults on the observer loop: detection delay, the ride after the bypass, false alarms (docs/sensors.md 10).

    PYTHONPATH=python python benches/sensor_faults.py [--runs 10] [--t-end 30] [--clean 300] [--seed 1]
    PYTHONPATH=python python benches/sensor_faults.py --filter-at 778,89    # the filter modelled at a vertex

The shipped comfort design (5 ms delay, dt = 1e-4 s) on the default four sensors at 1 kHz with
the default ``FaultMonitor``, its filter at the nominal masses:

* each fault kind (stuck, dropout, spike, drift at its default rate and at a tenth of it) on
  each sensor, ``--runs`` runs on ISO 8608 C at 20 m/s, the plant cycling through the nominal
  car and the four vertices of the seed's mass box, onset drawn in [3, 8] s: runs detected,
  the delay from onset to the alarm (median, max), the tests that fired (with the signal when
  another signal's test fired), and the Wk RMS from the alarm to the end against the passive
  car over the same time (worst run; the bypassed car is the passive car from another state,
  which the seed's lightly damped body mode carries for seconds);
* false alarms: ``--clean`` s of ISO B at 30, C at 20, D at 20 and D at 30 m/s at each of the
  five plants, with 2 road seeds each, and the seed's bump;
* the cost of the monitor: the same clean runs without it.

Prints markdown tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import suspension as s
from suspension import _core
from suspension.faults import DEFAULT_DRIFT, FaultMonitor, SensorFault
from suspension.roads import Bump, Iso8608

DELAY = 0.005
NOM = s.QuarterCar()
POINTS = [(NOM.ms, NOM.mu), *s.Uncertainty().vertices(NOM)]
SIGNALS = s.Sensors().signals


def car(i: int) -> s.QuarterCar:
    ms, mu = POINTS[i % len(POINTS)]
    return dataclasses.replace(NOM, ms=ms, mu=mu)


MONITOR = FaultMonitor()


def run(design, rig, plant, road, t_end, faults=(), monitor: FaultMonitor | None | str = "default", decimate=1000):
    monitor = MONITOR if monitor == "default" else monitor
    return s.simulate(
        plant,
        controller=s.MasterSlave(design),
        road=road,
        t_end=t_end,
        delay=DELAY,
        sensors=rig,
        faults=faults,
        monitor=monitor,
        decimate=decimate,
    )


def after_ratio(r, passive) -> float:
    """Wk RMS from the step after the alarm to the end, over the passive car's on the same span."""
    k = int(round(r.fault.time / r.dt)) + 1
    wk, wp = (_core.wk_filter(np.ascontiguousarray(x.body_acc), r.dt) for x in (r, passive))
    return float(np.sqrt(np.mean(wk[k:] ** 2) / np.mean(wp[k:] ** 2)))


def detection_table(design, rig, runs: int, t_end: float, seed: int) -> None:
    print("| fault | signal | detected | delay median [ms] | delay max [ms] | tests | Wk after / passive, worst |")
    print("|---|---|---|---|---|---|---|")
    cases = [(k, None) for k in ("stuck", "dropout", "spike")] + [("drift", 1.0), ("drift", 0.1)]
    for kind, rate in cases:
        for sig in SIGNALS:
            size = None if rate is None else rate * DEFAULT_DRIFT[sig]
            delays, tests, worst = [], set(), 0.0
            for i in range(runs):
                road = Iso8608("C", 20.0, seed=seed, run_index=i)
                fault = SensorFault(sig, kind, at=(3.0, 8.0), size=size)
                r = run(design, rig, car(i), road, t_end, faults=[fault], decimate=1)
                if r.fault is None:
                    continue
                delays.append(r.fault.time - r.fault_onsets[0])
                tests.add(f"{r.fault.test}({r.fault.signal})" if r.fault.signal != sig else r.fault.test)
                passive = s.simulate(car(i), controller=s.Passive(), road=road, t_end=t_end)
                worst = max(worst, after_ratio(r, passive))
            label = kind if rate is None else f"drift {size:g}/s"
            d = np.array(delays) * 1e3
            med = f"{np.median(d):.1f}" if d.size else "-"
            mx = f"{d.max():.1f}" if d.size else "-"
            fired = ", ".join(sorted(tests))
            print(f"| {label} | {sig} | {len(delays)}/{runs} | {med} | {mx} | {fired} | {worst:.3f} |")


def clean_table(design, rig, t_clean: float, seed: int) -> None:
    print("| road | runs | hours | false alarms | wall with monitor [s] | wall without [s] |")
    print("|---|---|---|---|---|---|")
    total_h, total_fa = 0.0, 0
    for cls, v in (("B", 30.0), ("C", 20.0), ("D", 20.0), ("D", 30.0)):
        fa, w_on, w_off, n = 0, 0.0, 0.0, 0
        for i in range(len(POINTS)):
            for j in range(2):
                road = Iso8608(cls, v, seed=seed + 100 + j, run_index=i)
                t0 = time.perf_counter()
                r = run(design, rig, car(i), road, t_clean)
                w_on += time.perf_counter() - t0
                t0 = time.perf_counter()
                run(design, rig, car(i), road, t_clean, monitor=None)
                w_off += time.perf_counter() - t0
                fa += r.fault is not None
                n += 1
        hours = n * t_clean / 3600
        total_h, total_fa = total_h + hours, total_fa + fa
        print(f"| {cls} {v:g} m/s | {n} | {hours:.2f} | {fa} | {w_on:.1f} | {w_off:.1f} |")
    bump = sum(run(design, rig, car(i), Bump(), 3.0).fault is not None for i in range(len(POINTS)))
    print(f"\nTotal: {total_fa} false alarms in {total_h:.2f} h of clean driving; the bump at 5 plants: "
          f"{bump} alarms.")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--t-end", type=float, default=30.0)
    ap.add_argument("--clean", type=float, default=300.0)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--monitor", default="", help="FaultMonitor fields, e.g. 'drift=4,scale_time=10'")
    ap.add_argument("--filter-at", default="", metavar="MS,MU", help="model the filter at this car [kg] (the box kept)")
    a = ap.parse_args()
    global MONITOR
    MONITOR = FaultMonitor(**{k: float(v) for k, v in (kv.split("=") for kv in a.monitor.split(",") if kv)})
    design = s.synthesis.comfort_design()
    if a.filter_at:
        ms, mu = (float(v) for v in a.filter_at.split(","))
        model = dataclasses.replace(NOM, ms=ms, mu=mu)
        rig = s.RigController.from_design(design, s.Sensors(), DELAY, car=model, points=POINTS)
        print(f"the filter modelled at ms = {ms:g} kg, mu = {mu:g} kg (the box filter over the seed's box)\n")
    else:
        rig = s.RigController.from_design(design, s.Sensors(), DELAY, car=NOM)
    t0 = time.perf_counter()
    detection_table(design, rig, a.runs, a.t_end, a.seed)
    print()
    clean_table(design, rig, a.clean, a.seed)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
