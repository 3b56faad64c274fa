"""The Bessel-Legendre certificate against the truth (issue 22; docs/synthesis.md sec. 9).

For the comfort design, the eight members of the shipped trade-off family and the shipped
synthesis designs at 1-8 ms: the swept H-infinity norm over a 3 x 3 grid of the mass box
(``analysis.hinf_norm_dde``, code independent of the LMIs), the certificate each file records
(the descriptor Wirtinger LMIs, with the peak bounds for the synthesis designs), today's
Wirtinger certificate of the gain alone (``certify(..., peak=False)``), and the Bessel-Legendre
certificate at orders 1-3 (``certify(..., method="legendre", order=N)``) with its time. The
wheel-hop floor sqrt(kt mu) / ms at the light vertex is printed once.

Run from the root of the checkout (about 2 minutes on 2 cores):
    PYTHONPATH=python python benches/certificate_hierarchy.py [--orders 1,2,3] [--quick] [--plot FILE.png]
    PYTHONPATH=python python benches/certificate_hierarchy.py --synthesis [--repeat 3] [--rounds N]   # about 1 minute

``--plot`` draws the certified gamma over the swept norm against the order (the descriptor
Wirtinger certificate of the gain alone at N = 0), one line per design.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

import suspension as s
from suspension import analysis as an
from suspension.synthesis import TRADEOFF_FILE, certify, comfort_design, default_design
from suspension.synthesis.shipped import shipped_delays
from suspension.tuning.familyfile import load_tradeoff


def swept(K: np.ndarray, delay: float) -> float:
    car, act, box = s.QuarterCar(), s.HydraulicActuator(), s.Uncertainty()
    out = 0.0
    for ms in np.linspace(car.ms - box.ms, car.ms + box.ms, 3):
        for mu in np.linspace(car.mu - box.mu, car.mu + box.mu, 3):
            m = an.linear_model(car, act, ms, mu)
            out = max(out, an.hinf_norm_dde(m.A, m.loop(K), m.B1, m.C1, delay, m.D1 @ K.reshape(1, -1), points=4000)[0])
    return out


CURVES: list[tuple[str, list[float]]] = []


def row(name: str, K: np.ndarray, delay: float, recorded: float | None, orders: list[int]) -> None:
    sw = swept(K, delay)
    w = certify(K, delay, peak=False)
    cells = [
        name,
        f"{delay * 1e3:g}",
        f"{sw:.4f}",
        "—" if recorded is None else f"{recorded:.4f} ({recorded / sw:.3f})",
    ]
    cells.append(f"{w.gamma:.4f} ({w.gamma / sw:.3f})" if w.certified else "none")
    ratios = [w.gamma / sw if w.certified else math.nan]
    for n in orders:
        t0 = time.perf_counter()
        c = certify(K, delay, method="legendre", order=n)
        dt = time.perf_counter() - t0
        cells.append(f"{c.gamma:.4f} ({c.gamma / sw:.3f}), {dt:.2f} s" if c.certified else f"none, {dt:.2f} s")
        ratios.append(c.gamma / sw if c.certified else math.nan)
    CURVES.append((f"{name} {delay * 1e3:g} ms", ratios))
    print("| " + " | ".join(cells) + " |", flush=True)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--orders", default="1,2,3")
    ap.add_argument("--quick", action="store_true", help="the comfort design and one synthesis delay only")
    ap.add_argument("--plot", default=None, metavar="FILE.png")
    ap.add_argument("--synthesis", action="store_true", help="design_master(method='legendre') at 1-8 ms instead")
    ap.add_argument(
        "--rounds", type=int, default=None, help="with --synthesis: K steps at most (default the package's)"
    )
    ap.add_argument(
        "--repeat", type=int, default=1, help="with --synthesis: runs per delay; the median time is printed"
    )
    a = ap.parse_args()
    orders = [int(v) for v in a.orders.split(",")]
    if a.synthesis:
        synthesis(a.rounds, a.repeat)
        return
    car = s.QuarterCar()
    light_ms, light_mu = car.ms - s.Uncertainty().ms, car.mu - s.Uncertainty().mu
    print(
        f"wheel-hop floor sqrt(kt mu)/ms at ({light_ms:g}, {light_mu:g}): {math.sqrt(car.kt * light_mu) / light_ms:.3f}"
    )
    head = ["design", "delay [ms]", "swept norm", "recorded (ratio)", "Wirtinger, gain alone"]
    head += [f"Legendre N = {n} (ratio), time" for n in orders]
    print("| " + " | ".join(head) + " |")
    print("|" + "---|" * len(head))
    d = comfort_design()
    row("comfort", d.K, d.delay, d.gamma, orders)
    if not a.quick:
        fam = load_tradeoff(TRADEOFF_FILE, verify=False)
        for m in fam.members:
            row(f"trade-off {m.value:g}", m.design.K, m.design.delay, m.design.gamma, orders)
    for delay in [v for v in shipped_delays() if v > 0][: 1 if a.quick else None]:
        dd = default_design(delay)
        row("wirtinger synthesis", dd.K, dd.delay, dd.gamma, orders)
    if a.plot:
        plot(a.plot, orders)


def synthesis(rounds: int | None, repeat: int) -> None:
    """design_master(method="legendre") at the shipped delays: its level, the swept norm, the time."""
    from suspension.synthesis import design_master

    kw = {} if rounds is None else {"rounds": rounds}
    print(
        "| delay [ms] | certified gamma | swept norm (ratio) | Wirtinger synthesis recorded | K steps "
        f"| time, median of {repeat} |"
    )
    print("|---|---|---|---|---|---|")
    for delay in [v for v in shipped_delays() if v > 0]:
        times = []
        for _ in range(max(1, repeat)):
            t0 = time.perf_counter()
            d = design_master(method="legendre", delay=delay, **kw)
            times.append(time.perf_counter() - t0)
        sw = swept(d.K, delay)
        steps = d.status.split("(")[1].rstrip(")")
        rec = default_design(delay).gamma
        print(
            f"| {delay * 1e3:g} | {d.gamma:.4f} | {sw:.4f} ({d.gamma / sw:.3f}) | {rec:.4f} | {steps} "
            f"| {float(np.median(times)):.2f} s |",
            flush=True,
        )


def plot(path: str, orders: list[int]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, r in CURVES:
        ax.plot([0, *orders], r, marker="o", lw=1, label=label)
    ax.axhline(1.05, color="k", ls="--", lw=0.8, label="target 1.05")
    ax.set_xticks([0, *orders], ["descriptor\nWirtinger", *(f"N = {n}" for n in orders)])
    ax.set_ylabel("certified gamma / swept norm over the box [-]")
    ax.set_title("Bessel-Legendre certificate of a fixed gain")
    ax.legend(fontsize=6, ncol=2, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
