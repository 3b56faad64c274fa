"""The 16-point certified-gamma curve (seed and wirtinger at 1..8 ms) against the cvxpy path's values.

    python benches/gamma_curve.py            # ~10 s; --verify also runs each design's verification

Each point is ``design_master(delay, method, verify=False, search_delay=False)`` on the default
path (Clarabel's data built directly, one min-gamma solve); the reference values are those of the
cvxpy path (``backend="cvxpy"``, the package before the conic path; also in tests/test_conic.py).
Prints the relative difference per point and the worst one (the target is 1e-4).
"""

from __future__ import annotations

import sys
import time

import scipy.linalg  # noqa: F401  (scipy's OpenBLAS loaded before the limit)
from threadpoolctl import threadpool_limits

from suspension.errors import InfeasibleDesignError
from suspension.synthesis import design_master

threadpool_limits(1, "blas")

REFERENCE = {
    "seed": [6.0577874979234965, 7.734427862246857, None, None, None, None, None, None],
    "wirtinger": [5.741546497265083, 5.712564065771957, 5.714570714588594, 5.7379302361252496,
                  5.807396407569769, 6.052523262281716, 6.719388630211994, 7.913232690853835],
}  # fmt: skip


def main(verify: bool) -> int:
    worst, bad = 0.0, 0
    for method, ref in REFERENCE.items():
        for ms, g_ref in enumerate(ref, start=1):
            t = time.perf_counter()
            try:
                d = design_master(delay=ms * 1e-3, method=method, verify=verify, search_delay=False)
                g: float | None = d.gamma
            except InfeasibleDesignError:
                g = None
            dt = time.perf_counter() - t
            if (g is None) != (g_ref is None):
                bad += 1
                print(f"{method:9s} {ms} ms: {g} against {g_ref}  MISMATCH")
                continue
            rel = 0.0 if g is None or g_ref is None else g / g_ref - 1
            worst = max(worst, abs(rel))
            print(f"{method:9s} {ms} ms: gamma {g!s:20s} reference {g_ref!s:20s} relative {rel:+.2e}  ({dt:.2f} s)")
    print(f"worst relative difference {worst:.2e}; certificate mismatches {bad}")
    return 0 if worst <= 1e-4 and bad == 0 else 1


if __name__ == "__main__":
    sys.exit(main("--verify" in sys.argv[1:]))
