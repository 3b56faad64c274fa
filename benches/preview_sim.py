"""Road preview through ``simulate(preview=)``: issue 21's targets with the comfort design's K (docs/preview.md sec. 6).

    PYTHONPATH=python python benches/preview_sim.py [--runs 200] [--t-end 60] [--held 20] [--seed 1]

The comfort design (5 ms delay, the full-state master of the compiled loop) with the preview
gains of ``Preview(tp).designed(K, delay)`` (``analysis.preview_feedforward`` at the nominal car
on ISO C at 20 m/s, 20 ms knots), against the same K without preview and the passive car, on
the same roads:

* ISO C at 20 m/s, ``--runs`` runs of ``--t-end`` s at masses drawn uniformly over the seed's box
  (run i: road run index i), tp = 0.2 s, clean and with 2 mm of height noise and a +5 % speed
  error: Wk over the passive car's (median, worst), the worst run over its feedback-only twin,
  diverged runs, the worst deflection / zmax and tire load;
* the seed's bump (started at 0.5 s) at the nominal car and the four vertices;
* held-out roads, ISO B at 30 and D at 10 m/s, ``--held`` runs each at tp = 0.05, 0.1, 0.2 and
  0.4 s: diverged runs and the worst run over its feedback-only twin;
* the cost: the wall time of the clean C 20 runs with and without the preview.

Prints markdown tables.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import suspension as s
from suspension.roads import Bump, Iso8608

DESIGN = s.synthesis.comfort_design()
DELAY = DESIGN.delay
NOM = s.QuarterCar()
BOX = s.Uncertainty()


def cars(n: int, seed: int) -> list[s.QuarterCar]:
    rng = np.random.default_rng(seed)
    ms = rng.uniform(NOM.ms - BOX.ms, NOM.ms + BOX.ms, n)
    mu = rng.uniform(NOM.mu - BOX.mu, NOM.mu + BOX.mu, n)
    return [dataclasses.replace(NOM, ms=float(a), mu=float(b)) for a, b in zip(ms, mu)]


def run(car, road, t_end, preview=None):
    t0 = time.perf_counter()
    r = s.simulate(car, controller=s.MasterSlave(DESIGN), road=road, t_end=t_end, delay=DELAY, decimate=1000,
                   preview=preview)  # fmt: skip
    return r.metrics, time.perf_counter() - t0


def iso_table(runs: int, t_end: float, seed: int) -> None:
    pv = s.Preview(0.2).designed(DESIGN.K, DELAY)
    noisy = dataclasses.replace(pv, noise=0.002, speed_error=0.05)
    rows: dict[str, list] = {"feedback only": [], "preview 0.2 s": [], "preview, 2 mm, +5 % speed": []}
    times = {"feedback only": 0.0, "preview 0.2 s": 0.0}
    for i, car in enumerate(cars(runs, seed)):
        road = Iso8608("C", 20.0, seed=seed, run_index=i)
        p = s.simulate(car, road=road, t_end=t_end, decimate=1000).metrics
        fb, tf = run(car, road, t_end)
        for name, prev in (("preview 0.2 s", pv), ("preview, 2 mm, +5 % speed", noisy)):
            m, tt = run(car, road, t_end, prev)
            rows[name].append((m, p, fb))
            if name in times:
                times[name] += tt
        rows["feedback only"].append((fb, p, fb))
        times["feedback only"] += tf
    print(f"ISO C at 20 m/s, {runs} runs of {t_end:g} s over the box:\n")
    print("| loop | diverged | Wk / passive, median | worst | worst / feedback-only twin | deflection / zmax, worst "
          "| tire load, worst (passive) |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for name, rs in rows.items():
        ok = [(m, p, fb) for m, p, fb in rs if not m.diverged]
        wk = np.array([m.wk_rms / p.wk_rms for m, p, _ in ok])
        tw = np.array([m.wk_rms / fb.wk_rms for m, _, fb in ok])
        print(f"| {name} | {len(rs) - len(ok)} | {np.median(wk):.3f} | {wk.max():.3f} | {tw.max():.3f} "
              f"| {max(m.max_deflection_ratio for m, _, _ in ok):.2f} | {max(m.max_tire_ratio for m, _, _ in ok):.3f} "
              f"({max(p.max_tire_ratio for _, p, _ in ok):.3f}) |")  # fmt: skip
    print(
        f"\nWall time of the {runs} runs: {times['feedback only']:.1f} s without preview, "
        f"{times['preview 0.2 s']:.1f} s with it ({times['preview 0.2 s'] / times['feedback only']:.2f}x)."
    )


def bump_table() -> None:
    pv = s.Preview(0.2).designed(DESIGN.K, DELAY)
    noisy = dataclasses.replace(pv, noise=0.002, speed_error=0.05)
    bump = Bump(start=0.5)
    print("\n| plant (ms, mu) | bump peak / passive: feedback only | preview 0.2 s | preview, 2 mm, +5 % | "
          "deflection / zmax | tire load |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    for ms, mu in [(NOM.ms, NOM.mu), *BOX.vertices(NOM)]:
        car = dataclasses.replace(NOM, ms=ms, mu=mu)
        pk = s.simulate(car, road=bump, t_end=3.0).metrics.peak_acc
        fb, pr, nz = (run(car, bump, 3.0, p)[0] for p in (None, pv, noisy))
        print(f"| ({ms:g}, {mu:g}) | {fb.peak_acc / pk:.3f} | {pr.peak_acc / pk:.3f} | {nz.peak_acc / pk:.3f} "
              f"| {pr.max_deflection_ratio:.2f} | {pr.max_tire_ratio:.3f} |")  # fmt: skip


def held_out_table(held: int, t_end: float, seed: int) -> None:
    print("\n| road | tp [s] | diverged | Wk / passive, median | worst / feedback-only twin |")
    print("|---|---|---|---|---|")
    for road_class, v in (("B", 30.0), ("D", 10.0)):
        base = []
        for i, car in enumerate(cars(held, seed + 7)):
            road = Iso8608(road_class, v, seed=seed + 7, run_index=i)
            base.append((car, road, s.simulate(car, road=road, t_end=t_end, decimate=1000).metrics,
                         run(car, road, t_end)[0]))  # fmt: skip
        for tp in (0.05, 0.1, 0.2, 0.4):
            pv = s.Preview(tp).designed(DESIGN.K, DELAY)
            ms = [(run(car, road, t_end, pv)[0], p, fb) for car, road, p, fb in base]
            ok = [(m, p, fb) for m, p, fb in ms if not m.diverged]
            wk = np.median([m.wk_rms / p.wk_rms for m, p, _ in ok])
            tw = max(m.wk_rms / fb.wk_rms for m, _, fb in ok)
            print(f"| {road_class} {v:g} | {tp:g} | {len(ms) - len(ok)} | {wk:.3f} | {tw:.3f} |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200)
    ap.add_argument("--t-end", type=float, default=60.0)
    ap.add_argument("--held", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    t0 = time.perf_counter()
    iso_table(a.runs, a.t_end, a.seed)
    bump_table()
    held_out_table(a.held, a.t_end, a.seed)
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
