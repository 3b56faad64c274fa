"""Mass-and-delay robustness sweep of a master gain over the mass box.

How often does a design break a constraint when the car's sprung and
unsprung masses vary over the seed's box (973 +- 195 kg, 114 +- 25 kg), the
valve time constant is off by +-20 %, and the input delay is anywhere from 0
to --delay-max? Runs a Sobol design over those parameters on the seed's bump
and prints the violation probabilities (95 % Clopper-Pearson intervals) and
the violation rate per delay. The master is the package's certified design
for --delay-max (or --design FILE, or --gain seed for the published K); the
limits are the design's own bounds or the actuator's physical limits.

    python examples/robustness_sweep.py --n 4096                 # the certified design for 5 ms
    python examples/robustness_sweep.py --n 4096 --gain seed     # the seed's published K
    python examples/robustness_sweep.py --n 4096 --out sweep/    # resumable: rerun with --resume
"""

import argparse

import numpy as np

import suspension as sp
from suspension import montecarlo as mc


def master(a):
    """The master gain or design, and a label."""
    if a.gain == "seed":
        return sp.SEED_K, "the seed's published K"
    if a.design:
        d = sp.load_design(a.design)
        return d, f"{d.method} design from {a.design} (verified at {d.delay * 1e3:g} ms)"
    from suspension.synthesis.shipped import default_design

    d = default_design(a.delay_max)
    return d, f"the package's certified {d.method} design for {a.delay_max * 1e3:g} ms"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1024, help="runs (a power of 2 keeps the Sobol balance)")
    ap.add_argument("--t-end", type=float, default=3.0, help="run length [s]")
    ap.add_argument("--delay-max", type=float, default=0.005, help="largest delay [s] (grid of 1 ms)")
    ap.add_argument("--gain", choices=["seed"], default=None, help="'seed': the seed's published K")
    ap.add_argument("--design", default=None, help="a design file (suspension design --out)")
    ap.add_argument("--out", default=None, help="results directory (chunked, resumable)")
    ap.add_argument("--resume", action="store_true")
    ap.add_argument("--plot", default="robustness_sweep.png", help="PNG of histograms and scatter plots")
    a = ap.parse_args()

    K, label = master(a)
    car, box = sp.QuarterCar(), sp.Uncertainty()
    delays = [round(d, 6) for d in np.arange(0.0, a.delay_max + 1e-12, 0.001)]
    samples = mc.sample(
        a.n,
        {
            "ms": mc.Uniform(car.ms - box.ms, car.ms + box.ms),
            "mu": mc.Uniform(car.mu - box.mu, car.mu + box.mu),
            "tau": mc.Uniform(0.8 / 30, 1.2 / 30),
            "delay": mc.Choice(delays),
        },
        method="sobol",
        seed=1,
    )
    r = mc.monte_carlo(
        K, samples, road=sp.roads.bump(), t_end=a.t_end, chunk_size=256, out=a.out, resume=a.resume, progress=False
    )
    print(f"master: {label}, K = {np.array2string(np.asarray(getattr(K, 'K', K)), precision=4)}")
    print(r.summary())
    viol = r.violations()
    any_v = np.any([m for m, _ in viol.values()], axis=0)
    print("\ndelay [ms]   runs   any violation   diverged")
    for d in delays:
        sel = r.inputs["delay"] == d
        if not sel.any():
            continue
        print(f"{d * 1e3:8.1f} {sel.sum():8d} {any_v[sel].mean():12.1%} {r.diverged[sel].mean():12.1%}")
    if r.diverged.all():
        print("every run diverged: the master is unstable over this range of delays (no figure of the metrics)")
    elif a.plot:
        r.plot(against=["ms", "mu", "delay"]).savefig(a.plot, dpi=90)
        print(f"wrote {a.plot}")


if __name__ == "__main__":
    main()
