"""Memory proportional to the work (issue 11 sec. 3): a long ISO 8608 run holds
O(delay + lanes) memory, not O(steps), at any thread count.

Each case runs in a fresh subprocess, which reports its own peak RSS: VmHWM
of /proc/self/status, the high-water mark of its own address space (the
interpreter and numpy included). Not ``getrusage(...).ru_maxrss``: Linux
carries that over fork and exec, so a child of a large pytest process would
report the parent's size.
Before the roads were streamed, a 600 s batch of 8 runs held 8 x 6e6 road
samples (384 MB) per lane group and thread, and a single 600 s ``simulate``
its 48 MB profile. The compiled core is called directly (``suspension._core``,
parameter objects read by attribute), independent of the Python layer.

Run from outside the source tree:  cd /tmp && python -m pytest /work/main/tests/test_core_memory.py
"""
from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

LIMIT_MB = 200

_CHILD = textwrap.dedent("""
    import json, sys
    from types import SimpleNamespace as NS
    import numpy as np
    from suspension import _core

    case = json.loads(sys.argv[1])
    car = NS(ms=973.0, mu=114.0, ks=42720.0, kt=101115.0, cs=1095.0, ct=14.6, g=9.81)
    act = NS(ps=10342500.0, area=3.35e-4, eta=1e-7, alpha=4.515e13, beta=1.0, sigma=1.545e9, tau=1 / 30,
             xv_max=None, w0_floor=1.0)
    K5 = [-77.996, 73.812, -15.5066, -7.5846, -0.8079]
    slave = NS(K=np.array(K5), h1=200.0, gamma_tau=0.05, tau_hat0=1 / 30, tau_bounds=(0.01, 0.1))
    dt, n_steps = 1e-4, int(round(case["t_end"] / 1e-4))
    iso_c = [2.0, 20.0, 0.01]  # class C at 20 m/s, cut-off 0.01 cycles/m
    if case["kind"] == "batch":
        n = case["runs"]
        out = _core.simulate_batch(
            car, act, slave,
            ms=np.linspace(778.0, 1168.0, n), mu=np.linspace(89.0, 139.0, n), tau=np.full(n, 1 / 30),
            delay=np.full(n, 0.005), controller=np.full(n, int(_core.ControllerKind.MASTER_SLAVE)),
            h1=np.full(n, 200.0), gamma_tau=np.full(n, 0.05), tau_hat0=np.full(n, 1 / 30),
            road=np.full(n, int(_core.RoadKind.ISO8608)), road_params=np.tile(iso_c, (n, 1)),
            road_seed=np.full(n, 7, np.uint64), run_index=np.arange(n, dtype=np.uint64),
            dt=dt, n_steps=n_steps, threads=case["threads"], lanes=case.get("lanes"))
        samples = [int(v) for v in out["samples"]]
        diverged = int(np.sum(~np.isnan(out["diverged_at"])))
    else:
        out = _core.simulate(car, act, _core.ControllerKind.MASTER_SLAVE, road=_core.RoadKind.ISO8608,
                             road_params=iso_c, seed=7, run_index=0, slave=slave, dt=dt, n_steps=n_steps,
                             delay=0.005, decimate=case["decimate"], record=case["decimate"] > 0)
        samples = [int(out["metrics"]["samples"])]
        diverged = int(out["metrics"]["diverged_at"] == out["metrics"]["diverged_at"])
    with open("/proc/self/status") as f:
        peak_mb = next(int(line.split()[1]) for line in f if line.startswith("VmHWM:")) / 1024  # kB
    print(json.dumps(dict(peak_mb=peak_mb, samples=samples, diverged=diverged, n_steps=n_steps)))
""")


def _run(case: dict) -> dict:
    p = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(case)], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


CASES = [
    dict(kind="batch", runs=8, threads=1, t_end=600.0),
    dict(kind="batch", runs=8, threads=2, t_end=600.0),
    # Two tasks in flight on two threads (tasks of 2 x 4 lanes), one group each.
    dict(kind="batch", runs=16, threads=2, t_end=600.0, lanes=4),
    dict(kind="simulate", decimate=1000, t_end=600.0),
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(f"{k}{v}" for k, v in c.items() if k != "kind")
                         .replace(".0", "") + f"-{c['kind']}")
def test_long_iso_run_peak_rss_is_bounded(case):
    r = _run(case)
    print(f"{case}: peak RSS {r['peak_mb']:.1f} MB")
    # The runs really happened, to the end.
    assert r["samples"] == [r["n_steps"] + 1] * len(r["samples"]) and r["diverged"] == 0, r
    assert r["peak_mb"] <= LIMIT_MB, f"peak RSS {r['peak_mb']:.1f} MB > {LIMIT_MB} MB for {case}"
