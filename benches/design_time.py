"""Wall time of ``design_master`` at the seed's spec, warm, interleaved repetitions (benches/README.md).

    python benches/design_time.py [REPEATS]          # default 9 repetitions after one warm-up

Cases: the default path (Clarabel's data built directly, one min-gamma solve and a numpy
re-check) with and without the verification, the cvxpy path it replaced (``backend="cvxpy"``),
``analysis.verify`` alone, and ``certify`` (the fixed-K certificate) of the Wirtinger gain, of
the shipped comfort gain and of the seed method's gain at 2 ms, on the direct Clarabel path;
``design_master(method="legendre")`` and the Bessel-Legendre ``certify`` of the comfort gain
(issue 22's 3 s and 1.5 s targets).
BLAS is limited to one thread (after scipy is imported: scipy carries its own OpenBLAS).
Prints best and median per case, the load average before and after, and a fixed calibration
workload (a 125 x 125 eigenproblem) so that runs on a shared machine can be compared.
"""

from __future__ import annotations

import os
import statistics
import sys
import time

import clarabel  # noqa: F401
import numpy as np
import scipy.linalg
import scipy.optimize
from threadpoolctl import threadpool_limits

from suspension import analysis as an
from suspension.params import HydraulicActuator, QuarterCar, Uncertainty
from suspension.synthesis import certify, comfort_design, design_master

threadpool_limits(1, "blas")

CASES = {
    "wirtinger 5 ms, verified": dict(delay=0.005, method="wirtinger"),
    "wirtinger 5 ms, no verification": dict(delay=0.005, method="wirtinger", verify=False),
    "wirtinger 5 ms, cvxpy path, verified": dict(delay=0.005, method="wirtinger", backend="cvxpy"),
    "seed 2 ms, verified": dict(delay=0.002, method="seed"),
    "seed 2 ms, no verification": dict(delay=0.002, method="seed", verify=False),
    "seed 2 ms, cvxpy path, verified": dict(delay=0.002, method="seed", backend="cvxpy"),
    "legendre 5 ms (3 K steps), verified": dict(delay=0.005, method="legendre"),
}


def calibration() -> float:
    a = np.random.default_rng(0).standard_normal((125, 125))
    t = time.perf_counter()
    scipy.linalg.eigvals(a)
    return time.perf_counter() - t


def main(reps: int) -> int:
    print(f"load before {os.getloadavg()}, calibration {1e3 * calibration():.2f} ms")
    K = design_master(**CASES["wirtinger 5 ms, no verification"]).K  # warm-up of every path
    for kw in CASES.values():
        design_master(**kw)
    certs = {
        "certify wirtinger K, 5 ms": (K, 0.005, {}),
        "certify comfort K, 5 ms": (comfort_design().K, 0.005, {}),
        "certify seed-method K, 2 ms": (design_master(delay=0.002, method="seed", verify=False).K, 0.002, {}),
        "certify comfort K, 5 ms, legendre N = 1": (comfort_design().K, 0.005, {"method": "legendre"}),
    }
    for k, (Kc, tau, ckw) in certs.items():
        c = certify(Kc, tau, **ckw)
        print(f"{k}: gamma {c.gamma:.5g}, {c.solves} solve(s), peak bounds hold {c.peak_holds}")
    names = [*CASES, "analysis.verify (wirtinger K, 5 ms)", *certs]
    times: dict[str, list[float]] = {k: [] for k in names}
    car, act, unc = QuarterCar(), HydraulicActuator(), Uncertainty()
    for _ in range(reps):
        for name, kw in CASES.items():
            t = time.perf_counter()
            design_master(**kw)
            times[name].append(time.perf_counter() - t)
        t = time.perf_counter()
        an.verify(K, car, act, unc, 0.005)
        times["analysis.verify (wirtinger K, 5 ms)"].append(time.perf_counter() - t)
        for k, (Kc, tau, ckw) in certs.items():
            t = time.perf_counter()
            certify(Kc, tau, **ckw)
            times[k].append(time.perf_counter() - t)
    print(f"load after {os.getloadavg()}, calibration {1e3 * calibration():.2f} ms")
    print(f"{'case':42s} {'best [s]':>9s} {'median [s]':>11s}")
    for name, ts in times.items():
        print(f"{name:42s} {min(ts):9.3f} {statistics.median(ts):11.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(int(sys.argv[1]) if len(sys.argv) > 1 else 9))
