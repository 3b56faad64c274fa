"""The LQ preview bound against the preview time (docs/preview.md, issue 21).

For each tp: the least Wk RMS over the passive car's that any full-state controller with a road
preview of tp can reach on ISO C at 20 m/s at the comfort design's 3 sigma bounds (deflection
<= zmax, tire load <= 0.24 static, force <= 2400 N), at the nominal car, without and with the
5 ms input delay (``analysis.preview_bound``); and the comfort design's K (5 ms delay) with the
best preview feedforward at the same bounds (``analysis.preview_feedforward``), a linear figure of
the sampled loop.

Usage: ``python benches/preview_bound.py [--plot results/preview_bound.png]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from suspension.analysis import preview_bound, preview_feedforward
from suspension.synthesis import comfort_design

TPS = (0.0, 0.005, 0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--plot", default=None, metavar="PNG", help="write the curve as a figure")
    args = ap.parse_args()
    rows = []
    design = comfort_design()
    head = f"{'tp [s]':>7} {'bound, no delay':>16} {'bound, 5 ms':>12} {'comfort K + F':>14}"
    print(head + f" {'3 sigma x1, tire, F / bounds (bound)':>38} {'s':>6}")
    for tp in TPS:
        t0 = time.perf_counter()
        b0, b5 = preview_bound(tp), preview_bound(tp, delay=0.005)
        ff = (
            preview_feedforward(design, tp, knots=None).ratio
            if tp > 0
            else preview_feedforward(design, 0.001).feedback_ratio
        )
        c = " ".join(f"{r:.3f}" for r in b0.constraint_ratios)
        print(f"{tp:7.3f} {b0.ratio:16.4f} {b5.ratio:12.4f} {ff:14.4f} {c:>38} {time.perf_counter() - t0:6.2f}")
        rows.append((tp, b0.ratio, b5.ratio, ff))
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        r = np.array(rows)
        fig, ax = plt.subplots(figsize=(6, 4))
        ax.plot(r[:, 0], r[:, 1], "o-", label="LQ preview bound, no delay")
        ax.plot(r[:, 0], r[:, 2], "s--", label="LQ preview bound, 5 ms delay")
        ax.plot(r[:, 0], r[:, 3], "^-", label="comfort design's K + best preview gains (5 ms)")
        ax.set_xlabel("preview time tp [s]")
        ax.set_ylabel("Wk RMS / passive car [-]")
        ax.set_title("ISO C at 20 m/s, nominal car, comfort design's 3 sigma bounds")
        ax.grid(alpha=0.3)
        ax.legend()
        fig.tight_layout()
        fig.savefig(args.plot, dpi=120)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
