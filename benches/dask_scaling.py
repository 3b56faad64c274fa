"""Dask scaling of a Monte Carlo: 20,000 bump runs on a LocalCluster of 1 and of 2 single-thread workers.

    python benches/dask_scaling.py [--n 20000] [--chunk 1000] [--repeat 3]

Prints, for 1 and 2 worker processes (one thread each, core threads 1), the
wall time of the whole batch, the speed-up, the per-task overhead (the wall
time of one chunk through the cluster minus the same chunk run locally), and
checks that the metrics are bit-identical to a local run. The figures go to
benches/README.md ("Dask").
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

import suspension as s
from suspension import montecarlo as mc


def samples(n: int) -> dict:
    return mc.sample(
        n,
        {
            "ms": mc.Uniform(778, 1168),
            "mu": mc.Uniform(89, 139),
            "tau": mc.Uniform(0.8 / 30, 1.2 / 30),
            "delay": mc.Choice([0.0, 0.001, 0.002]),
        },
        seed=0,
    )


def batch(K, smp, chunk: int, executor=None, threads: int = 1):
    return mc.monte_carlo(
        K, smp, road="bump", t_end=3.0, dt=1e-4, chunk_size=chunk, threads=threads, executor=executor, progress=False
    )


def main() -> int:
    from distributed import Client, LocalCluster

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--chunk", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    K = s.load_design(os.path.join(os.path.dirname(s.__file__), "data", "designs", "seed-spec-2ms.json"))
    smp = samples(a.n)
    print(f"load average before: {os.getloadavg()}")
    t0 = time.perf_counter()
    ref = batch(K, smp, a.chunk)
    print(f"local, 1 core thread: {time.perf_counter() - t0:.2f} s")
    one = {k: v[: a.chunk] for k, v in smp.items()}
    best = {}
    for workers in (1, 2):
        with (
            LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None) as cl,
            Client(cl) as client,
        ):
            batch(K, one, a.chunk, client)  # warm the workers (import, first call)
            times = []
            for _ in range(a.repeat):
                t0 = time.perf_counter()
                r = batch(K, smp, a.chunk, client)
                times.append(time.perf_counter() - t0)
            for k in mc.METRICS:
                np.testing.assert_array_equal(r.metrics[k], ref.metrics[k], err_msg=k)
            t0 = time.perf_counter()
            batch(K, one, a.chunk, client)
            through = time.perf_counter() - t0
            t0 = time.perf_counter()
            batch(K, one, a.chunk)
            local = time.perf_counter() - t0
            best[workers] = min(times)
            print(
                f"{workers} worker(s): {', '.join(f'{t:.2f}' for t in times)} s (best {min(times):.2f}); "
                f"one chunk of {a.chunk}: {through * 1e3:.0f} ms through the cluster, {local * 1e3:.0f} ms "
                f"locally, overhead {(through - local) * 1e3:.0f} ms; bit-identical to the local run"
            )
    print(f"speed-up 1 -> 2 workers: {best[1] / best[2]:.2f}x; load average after: {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
