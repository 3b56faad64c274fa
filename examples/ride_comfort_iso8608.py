"""Ride comfort on ISO 8608 random roads: passive vs closed valve vs master-slave on a design.

For each road class, --n cars (masses uniform in the seed's box) drive at
--speed on an independently generated ISO 8608 road (run i of the batch uses
run_seed(seed, i), so the three controllers see the same roads). Prints the
median and 95th percentile of the ISO 2631-1 Wk-weighted RMS body
acceleration and the share of runs that break a constraint. The master is the
package's certified design for --delay (or --design FILE, or --gain seed for
the published K, which diverges beyond 3.5 ms); diverged runs are counted and
reported, never averaged.

    python examples/ride_comfort_iso8608.py --n 500 --classes A,B,C,D --speed 20
"""

import argparse

import numpy as np

import suspension as sp
from suspension import montecarlo as mc

# ISO 2631-1 annex C: indicative comfort reactions to the weighted RMS [m/s^2].
COMFORT = [
    (0.315, "not uncomfortable"),
    (0.63, "a little uncomfortable"),
    (1.0, "fairly uncomfortable"),
    (1.6, "uncomfortable"),
    (2.5, "very uncomfortable"),
    (np.inf, "extremely uncomfortable"),
]


def comfort(a):
    """The ISO 2631-1 comfort label of a weighted RMS [m/s^2]; "-" when every run diverged."""
    if not np.isfinite(a):
        return "- (every run diverged)"
    return next(label for lim, label in COMFORT if a < lim)


def master(a):
    if a.gain == "seed":
        return sp.MasterSlave(sp.SEED_K)
    if a.design:
        return sp.MasterSlave(sp.load_design(a.design))
    from suspension.synthesis.shipped import default_design

    return sp.MasterSlave(default_design(a.delay))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200, help="runs per controller and class")
    ap.add_argument("--t-end", type=float, default=5.0, help="run length [s]")
    ap.add_argument("--classes", default="A,B,C,D", help="ISO 8608 classes")
    ap.add_argument("--speed", type=float, default=20.0, help="speed [m/s]")
    ap.add_argument("--delay", type=float, default=0.005, help="master input delay [s]")
    ap.add_argument("--gain", choices=["seed"], default=None, help="'seed': the seed's published K")
    ap.add_argument("--design", default=None, help="a design file (suspension design --out)")
    ap.add_argument("--plot", default="ride_comfort_iso8608.png", help="PNG of the Wk RMS distributions")
    a = ap.parse_args()

    samples = mc.mass_box(a.n, seed=2)
    controllers = {"passive": sp.Passive(), "closed valve": sp.ValveCommand(0.0), "master-slave": master(a)}
    rows, dists = [], {}
    for cls in a.classes.split(","):
        road = sp.roads.iso8608(cls.strip(), a.speed)
        for name, ctl in controllers.items():
            s = dict(samples, delay=np.full(a.n, a.delay)) if name == "master-slave" else samples
            r = mc.monte_carlo(ctl, s, road=road, t_end=a.t_end, seed=7, progress=False)
            ok = ~r.diverged
            wk = r.metrics["wk_rms"][ok]
            viol = np.any([m for m, _ in r.violations().values()], axis=0).mean()
            med = float(np.median(wk)) if wk.size else np.nan
            p95 = float(np.percentile(wk, 95)) if wk.size else np.nan
            rows.append((cls, name, med, p95, viol, int(r.diverged.sum()), comfort(med)))
            dists[(cls, name)] = wk
    print(f"{'class':5} {'controller':13} {'Wk RMS p50':>11} {'p95':>8} {'violating':>10} {'diverged':>9}  ISO 2631")
    for cls, name, med, p95, viol, ndiv, label in rows:
        print(f"{cls:5} {name:13} {med:11.3f} {p95:8.3f} {viol:10.1%} {ndiv:9d}  {label}")
    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 3.5))
        labels = [f"{c}\n{n}" for c, n in dists]
        ax.boxplot([v if v.size else [np.nan] for v in dists.values()])
        ax.set_xticks(range(1, len(labels) + 1), labels)
        ax.set_ylabel("Wk-weighted RMS [m/s$^2$]")
        ax.set_title(
            f"ISO 8608 roads at {a.speed:g} m/s, delay {a.delay * 1e3:g} ms (diverged runs left out)", fontsize=8
        )
        ax.tick_params(axis="x", labelsize=6)
        fig.tight_layout()
        fig.savefig(a.plot, dpi=90)
        print(f"wrote {a.plot}")


if __name__ == "__main__":
    main()
