"""The tuner's benchmark and the issue's numbers (benches/README.md, section "Tuner"; docs/tuning.md).

    python benches/tuner.py [--skip-family] [--json FILE]

A. one tuned design, ``suspension.tune()`` with its defaults (the Wirtinger LMI start, 2 perturbations,
   the default goals and checks), timed;
B. the family of 8 designs, ``suspension.tradeoff()`` with its defaults, timed;
C. the tuned design in the nonlinear Monte Carlo (200 runs of 10 s, tau = 5 ms, seed 0): ISO 8608 C at
   20 m/s over the mass box and at each vertex, the seed's bump at the vertices, and every road of the
   robustness list (A-C at 10/20/30 m/s, D at 10, 20 and 30 m/s), each paired with the passive car;
D. linear predictions against the nonlinear runs (docs/tuning.md sec. 6).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import numpy as np
import scipy.linalg  # noqa: F401  (load scipy's BLAS before limiting the threads)

import suspension as s
from suspension import analysis as an
from suspension import tuning as tu
from suspension.montecarlo import mass_box, monte_carlo
from suspension.serialize import to_jsonable
from suspension.threads import blas_threads


def section_a() -> tuple[s.MasterDesign, dict]:
    t0 = time.perf_counter()
    d = s.tune(verbose=True)
    wall = time.perf_counter() - t0
    r = d.spec["tuning"]
    print(d.summary())
    print(r.summary())
    print(d.spec["certify"].summary())
    print(f"K = {list(map(float, d.K))}")
    print(
        f"A. one design: {wall:.1f} s (search {r.tune_seconds:.1f}, checks {r.check_seconds:.1f}, certify "
        f"{r.certify_seconds:.1f}; load {os.getloadavg()[0]:.2f})"
    )
    return d, {"seconds": wall, "K": d.K, "report": r.as_dict(), "certify": d.spec["certify"].as_dict()}


def section_b() -> dict:
    t0 = time.perf_counter()
    fam = s.tradeoff(verbose=True)
    wall = time.perf_counter() - t0
    print(
        f"B. family of {len(fam.members)} designs (+ the comfort design): {wall:.1f} s, of which design "
        f"{fam.design_seconds:.1f} s (load {os.getloadavg()[0]:.2f})"
    )
    return {"seconds": wall, "design_seconds": fam.design_seconds, "tradeoff": fam.as_dict()}


def vertex_runs(K: np.ndarray, runs: int = 200) -> list[dict]:
    runner = tu.CheckRunner()
    out = []
    for ms, mu in s.Uncertainty().vertices(s.QuarterCar()):
        tab = {"ms": np.full(runs, ms), "mu": np.full(runs, mu)}
        road = s.roads.iso8608("C", 20.0)
        a = monte_carlo(K, tab, road=road, t_end=10.0, delay=0.005, progress=False, threads=1)
        p = runner.run_mc(s.Passive(), tab, road, 10.0, 1e-4, 0)
        wk, wkp = a.metrics["wk_rms"], p.metrics["wk_rms"]
        out.append(
            {
                "ms": ms,
                "mu": mu,
                "median_ratio": float(np.median(wk) / np.median(wkp)),
                "rms_ratio": float(math.sqrt(np.mean(wk**2) / np.mean(wkp**2))),
                "runs_worse": int(np.sum(wk > wkp)),
                "diverged": int(a.diverged.sum()),
            }
        )
        print(f"   vertex ({ms:g}, {mu:g}): {out[-1]}")
    return out


def section_c(K: np.ndarray) -> dict:
    print("C. nonlinear Monte Carlo of the tuned design")
    runner = tu.CheckRunner()
    bump = runner.bump(K, tu.BumpCheck(0.9))
    print(f"   bump: {bump.numbers}")
    roads = {}
    for c, v in tu.ROADS_IN_SCOPE + tu.ROADS_BEYOND:
        res = runner.road(K, tu.RoadCheck(c, v))
        roads[f"{c}{v:g}"] = dict(res.numbers, passed=res.passed, failures=list(res.failures))
        print(f"   {c} {v:g} m/s: {'pass' if res.passed else 'FAIL ' + '; '.join(res.failures)}: {res.numbers}")
    return {"bump": bump.numbers, "roads": roads, "vertices": vertex_runs(K)}


def section_d(K: np.ndarray) -> dict:
    """Linear stationary sigma against the nonlinear 10 s runs: per vertex, and the median over the box."""
    print("D. linear predictions against the nonlinear runs (ISO C 20 m/s and D 10 m/s)")
    out: dict = {}
    for cls, v in (("C", 20.0), ("D", 10.0)):
        road, rs = s.roads.iso8608(cls, v), an.RoadSpectrum(cls, v)
        tab = mass_box(200, seed=0)
        for label, ctrl in (("passive", s.Passive()), ("tuned", K)):
            r = monte_carlo(
                ctrl, tab, road=road, t_end=10.0, delay=None if label == "passive" else 0.005, progress=False, threads=1
            )
            pts = [an.loop_model(ms=a, mu=b, passive=label == "passive") for a, b in zip(tab["ms"], tab["mu"])]
            lin = an.evaluate(
                np.zeros(5) if label == "passive" else K, pts, [rs], 0.005, grad=False, panels=16, order=6
            )
            ok = ~r.diverged
            key = f"{label} {cls}{v:g}"
            out[key] = {
                "wk_median_nonlinear": float(np.median(r.metrics["wk_rms"][ok])),
                "wk_median_linear": float(np.median(lin.get("wk_acc")[ok])),
                "per_run_ratio_mean": float(np.mean(r.metrics["wk_rms"][ok] / lin.get("wk_acc")[ok])),
                "max_deflection_p99_in_sigmas": float(
                    np.percentile(r.metrics["max_deflection"][ok] / lin.get("deflection")[ok], 99)
                ),
            }
            print(f"   {key}: {out[key]}")
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--skip-family", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    print(f"load average at start: {os.getloadavg()}")
    out: dict = {}
    with blas_threads(1):
        d, out["A"] = section_a()
        if not args.skip_family:
            out["B"] = section_b()
        out["C"] = section_c(d.K)
        out["D"] = section_d(d.K)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(to_jsonable(out), f, indent=1)


if __name__ == "__main__":
    main()
