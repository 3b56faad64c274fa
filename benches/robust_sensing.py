"""The targets of the sensor-based loop over the mass box, for minutes to an hour (docs/sensors.md sec. 9).

    PYTHONPATH=python python benches/robust_sensing.py [--runs 200] [--t-end 60] [--hour 3600] [--seed 1]
    PYTHONPATH=python python benches/robust_sensing.py --hour-only      # the long runs, about 4 minutes

The shipped comfort design (``comfort_design()``, 5 ms delay, dt = 1e-4 s) on the default four
sensors at 1 kHz (``Sensors()``: the box filter of ``RigController.from_design`` and the
delivered-flow prediction M36), against the full-state loop and the passive car:

* Monte Carlo, ``--runs`` runs of ``--t-end`` s over the seed's mass box (``mass_box``, paired
  masses, roads and noise), the filter at the nominal masses: ISO 8608 B at 30 m/s, C at 20,
  D at 10, D at 20 and D at 30; at the default noise and with twice the noise and a +2 bar
  pressure bias. Per road and loop: runs diverged, mean Wk RMS over the full-state mean,
  worst run over its passive twin, worst tire-load ratio against the passive car's, worst
  deflection / zmax, wall time;
* the seed's bump (3 s) at each vertex with the filter modelled at the nominal masses and
  at each vertex (20 pairs), at the default noise and at 2x noise with a +-2 bar bias: the
  worst peak over the passive car's and the w0-floor steps;
* a flat road, ISO C at 20 m/s and ISO D at 20 m/s for ``--hour`` s at the nominal car and
  each vertex, the filter at the nominal masses (``--hour-only``: these alone): diverged, max
  |deflection|, and the mean deflection over the last 10 min against the full-state loop's;
* the two-sensor set (deflection, body acceleration): its bump and C 20 figures, or the reason
  it is refused.

Prints markdown tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import suspension as s
from suspension.errors import LoopCheckError
from suspension.montecarlo import mass_box
from suspension.roads import Bump, Iso8608, flat

DELAY = 0.005
NOM = s.QuarterCar()
VERTICES = s.Uncertainty().vertices(NOM)
POINTS = [(NOM.ms, NOM.mu), *VERTICES]


def noisy(bias: float) -> s.Sensors:
    """Twice the default noise and a pressure bias [Pa]."""
    base = s.Sensors()
    return dataclasses.replace(base, noise=tuple(2 * n for n in base.noise), bias={"pressure": bias})


def car(ms: float, mu: float) -> s.QuarterCar:
    return dataclasses.replace(NOM, ms=ms, mu=mu)


def monte_carlo_table(design, samples, t_end: float, seed: int) -> None:
    print("| road | loop | diverged | Wk mean / full state | worst Wk / passive twin | tire load worst (passive) "
          "| deflection / zmax worst (passive) | time [s] |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for cls, v in (("B", 30.0), ("C", 20.0), ("D", 10.0), ("D", 20.0), ("D", 30.0)):
        road = Iso8608(cls, v)
        kw = dict(road=road, t_end=t_end, seed=seed, progress=False)
        pm = s.monte_carlo(s.Passive(), samples, **kw).metrics
        t0 = time.perf_counter()
        full = s.monte_carlo(design, samples, delay=DELAY, **kw)
        t_full = time.perf_counter() - t0
        fm = full.metrics
        for name, sensors in (("full state", None), ("4 sensors", s.Sensors()), ("2x noise, +2 bar", noisy(2e5))):
            t0 = time.perf_counter()
            r = full if sensors is None else s.monte_carlo(design, samples, delay=DELAY, sensors=sensors, **kw)
            el = t_full if sensors is None else time.perf_counter() - t0
            m, ok = r.metrics, ~r.diverged
            wk = m["wk_rms"]
            mean_full = np.mean(fm["wk_rms"][ok & ~full.diverged]) if (ok & ~full.diverged).any() else np.nan
            mean_ratio = np.mean(wk[ok & ~full.diverged]) / mean_full
            print(
                f"| {cls} {v:g} | {name} | {int(r.diverged.sum())} | {mean_ratio:.3f} | "
                f"{np.max(wk[ok] / pm['wk_rms'][ok]) if ok.any() else np.nan:.3f} | "
                f"{np.max(m['max_tire_ratio'][ok]):.3f} ({np.max(pm['max_tire_ratio']):.3f}) | "
                f"{np.max(m['max_deflection_ratio'][ok]):.2f} ({np.max(pm['max_deflection_ratio']):.2f}) | {el:.1f} |"
            )


def bump_table() -> None:
    design = s.synthesis.comfort_design()
    print("\n| sensors | worst peak / passive (plant, filter) | w0-floor steps | pairs refused |")
    print("|---|---|---|---|")
    for name, sensors in (("default", s.Sensors()), ("2x noise, +2 bar", noisy(2e5)), ("2x noise, -2 bar", noisy(-2e5)),
                          ("2 sensors", s.Sensors(("deflection", "body_acc")))):  # fmt: skip
        worst, where, floor, refused = 0.0, None, 0, 0
        for plant in VERTICES:
            pk = s.simulate(car(*plant), road=Bump(), t_end=3.0).metrics.peak_acc
            for filt in POINTS:
                pts = None if filt == POINTS[0] else POINTS
                rig = s.RigController.from_design(design, sensors, DELAY, car=car(*filt), points=pts)
                try:
                    r = s.simulate(car(*plant), controller=s.MasterSlave(design), road=Bump(), t_end=3.0,
                                   delay=DELAY, sensors=rig)  # fmt: skip
                except LoopCheckError:
                    refused += 1
                    continue
                ratio = r.metrics.peak_acc / pk if not r.diverged else np.inf
                floor += r.metrics.w0_floor_steps
                if ratio > worst:
                    worst, where = ratio, (plant, filt)
        print(f"| {name} | {worst:.3f} {where} | {floor} | {refused} of 20 |")


def hour_table(design, t_end: float) -> None:
    print(f"\n| road, {t_end:g} s | plant (ms, mu) | diverged | max deflection [mm] "
          "| mean last 10 min, sensors - full [mm] | Wk sensors / full / passive |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    roads = (("flat", flat()), ("ISO C 20", Iso8608("C", 20.0, seed=1)), ("ISO D 20", Iso8608("D", 20.0, seed=1)))
    for label, road in roads:
        for p in POINTS:
            c = car(*p)
            kw = dict(road=road, t_end=t_end, decimate=1000)
            rs = s.simulate(
                c, controller=s.MasterSlave(design), delay=DELAY, sensors=s.RigController.from_design(design), **kw
            )
            rf = s.simulate(c, controller=s.MasterSlave(design), delay=DELAY, **kw)
            rp = s.simulate(c, **kw)
            last = rs.t >= t_end - 600.0
            dm = (np.mean(rs.deflection[last]) - np.mean(rf.deflection[last])) * 1e3
            print(
                f"| {label} | {p} | {rs.diverged} | {np.max(np.abs(rs.deflection)) * 1e3:.2f} | {dm:+.3f} | "
                f"{rs.metrics.wk_rms:.4f} / {rf.metrics.wk_rms:.4f} / {rp.metrics.wk_rms:.4f} |"
            )


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--t-end", type=float, default=60.0)
    p.add_argument("--hour", type=float, default=3600.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--bump-only", action="store_true", help="the bump table alone (about a minute)")
    p.add_argument("--hour-only", action="store_true", help="the long runs alone (flat, ISO C 20, ISO D 20)")
    a = p.parse_args()
    if a.bump_only:
        bump_table()
        return 0
    design = s.synthesis.comfort_design()
    if a.hour_only:
        hour_table(design, a.hour)
        return 0
    monte_carlo_table(design, mass_box(a.runs, seed=a.seed), a.t_end, a.seed)
    bump_table()
    hour_table(design, a.hour)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
