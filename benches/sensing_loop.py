"""The comfort design on sensors in the compiled nonlinear loop (docs/sensors.md sec. 8).

    PYTHONPATH=python python benches/sensing_loop.py [--runs 200] [--t-end 10] [--seed 1]

For the shipped comfort design (``suspension.synthesis.comfort_design()``, authority-aware
slave, delay 5 ms, dt = 1e-4 s) in the compiled nonlinear loop:

* full state (the master on x), four sensors (deflection, body and wheel acceleration,
  load pressure at 1 kHz, default noise, ``Sensors()``) and two (deflection and body
  acceleration) with the default filter and with the slower one (q_scale = 1e-4), and the
  passive car: ``--runs`` Monte-Carlo runs over the seed's mass box (``mass_box``, paired
  masses and roads) on ISO 8608 C at 20 m/s (the road the filter is designed for) and on
  the rougher D at 20 m/s, ``--t-end`` s each. Per loop and road: runs diverged, mean and
  worst Wk RMS and their ratio to the full-state figure and to the paired passive run, worst
  deflection / zmax, tire load / static load and force / force limit, and the wall time.
* the seed's bump (``Bump()``, 3 s) at the four vertices of the mass box: peak body
  acceleration against the passive car's.

Prints markdown tables.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import suspension as s
from suspension.montecarlo import mass_box
from suspension.roads import Bump, Iso8608

DELAY = 0.005
VERTICES = [(973 + a * 195, 114 + b * 25) for a in (-1, 1) for b in (-1, 1)]


def loops(design):
    """The sensor options of each loop (None: full state)."""
    two = s.Sensors(("deflection", "body_acc"))
    slow = s.RigController.from_design(design, two, DELAY, q_scale=1e-4)
    return {"full state": None, "4 sensors": s.Sensors(), "2 sensors, default filter": two, "2 sensors, q 1e-4": slow}


HEADER = (
    "| road | loop | diverged | Wk mean | Wk worst | mean / full state | worst / passive "
    "| deflection | tire load | force | time [s] |"
)


def worst(m, ok, key):
    """The largest of a metric over the runs that did not diverge."""
    return float(np.max(m[key][ok])) if ok.any() else float("nan")


def monte_carlo_table(design, samples, t_end, seed):
    print(HEADER)
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for cls in ("C", "D"):
        road = Iso8608(cls, 20.0)
        passive = s.monte_carlo(s.Passive(), samples, road=road, t_end=t_end, seed=seed, progress=False)
        pm, full = passive.metrics, None
        for name, sensors in loops(design).items():
            t0 = time.perf_counter()
            r = s.monte_carlo(
                design,
                samples,
                road=road,
                t_end=t_end,
                delay=DELAY,
                seed=seed,
                sensors=sensors,
                progress=False,
                allow_unverified=True,
            )
            el = time.perf_counter() - t0
            m, ok = r.metrics, ~r.diverged
            wk = m["wk_rms"][ok]
            full = wk if full is None else full
            ratio_p = wk / pm["wk_rms"][ok]
            print(
                f"| {cls} 20 | {name} | {int(r.diverged.sum())} | {wk.mean():.4f} | {wk.max():.4f} | "
                f"{wk.mean() / full.mean():.3f} | {ratio_p.max():.3f} | {worst(m, ok, 'max_deflection_ratio'):.3f} | "
                f"{worst(m, ok, 'max_tire_ratio'):.3f} | {worst(m, ok, 'max_force_ratio'):.3f} | {el:.2f} |"
            )
        every = np.ones(pm["wk_rms"].size, bool)
        print(
            f"| {cls} 20 | passive | 0 | {pm['wk_rms'].mean():.4f} | {pm['wk_rms'].max():.4f} | – | 1 | "
            f"{worst(pm, every, 'max_deflection_ratio'):.3f} | {worst(pm, every, 'max_tire_ratio'):.3f} | – | – |"
        )


def bump_table(design):
    print("\n| vertex (ms, mu) [kg] | loop | peak body acc. [m/s^2] | / passive | diverged |")
    print("|---|---|---|---|---|")
    for ms, mu in VERTICES:
        car = s.QuarterCar(ms=ms, mu=mu)
        passive = s.simulate(car, road=Bump(), t_end=3.0).metrics.peak_acc
        for name, sensors in loops(design).items():
            ctrl = s.MasterSlave(design)
            # the filter at the nominal masses, the plant at the vertex
            rig = (
                None
                if sensors is None
                else s.observer.loop_controller(sensors, ctrl.K, DELAY, s.QuarterCar(), allow_unverified=True)
            )
            r = s.simulate(
                car, controller=ctrl, road=Bump(), t_end=3.0, delay=DELAY, sensors=rig, allow_unverified=True
            )
            m = r.metrics
            print(f"| ({ms}, {mu}) | {name} | {m.peak_acc:.3f} | {m.peak_acc / passive:.3f} | {m.diverged} |")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--t-end", type=float, default=10.0)
    p.add_argument("--seed", type=int, default=1)
    a = p.parse_args()
    design = s.synthesis.comfort_design()
    samples = mass_box(a.runs, seed=a.seed)
    monte_carlo_table(design, samples, a.t_end, a.seed)
    bump_table(design)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
