"""Behaviour fingerprint: one hash over the numbers of a fixed set of runs.

A refactor that must not change behaviour (a new layout, a new binding, a
faster kernel) is checked by running this before and after it:

    python benches/fingerprint.py            # prints one line per part and the total

The parts: 36 single runs (passive, closed valve, master-slave at 2 and 5 ms;
bump, sine and ISO 8608 roads; the default actuator, a valve travel limit
and a slower valve; recorded in full and decimated), hashed over every
metric and every trajectory array; two Monte-Carlo batches (lane kernel and
scalar path) hashed over every metric; the analysis of the published gain
(rightmost roots, swept norms, delay margin) and two LMI designs (K, gamma),
hashed over ``repr`` of the floats. Only the public API is used, so the
script runs unchanged on both sides of a refactor.
"""

from __future__ import annotations

import hashlib
import sys

import numpy as np

import suspension as s

SEED_K = (19.2347, 66.7809, 2.2915, -4.8484, -2.3538)
K5 = (-77.996, 73.812, -15.5066, -7.5846, -0.8079)  # the Wirtinger design at 5 ms, rounded (stable there)


def _h(parts) -> str:
    h = hashlib.sha256()
    for p in parts:
        if isinstance(p, np.ndarray):
            h.update(str(p.dtype).encode() + str(p.shape).encode() + np.ascontiguousarray(p).tobytes())
        else:
            h.update(repr(p).encode())
    return h.hexdigest()[:16]


def single_runs() -> str:
    roads = [s.roads.bump(), s.roads.sine(0.01, 3.0, 0.2), s.roads.iso8608("C", 20.0, seed=3)]
    acts = [s.HydraulicActuator(), s.HydraulicActuator(xv_max=0.002), s.HydraulicActuator(tau=0.05)]
    ctrls = [(s.Passive(), 0.0), (s.ValveCommand(0.0), 0.0), (s.MasterSlave(SEED_K), 0.002), (s.MasterSlave(K5), 0.005)]
    parts = []
    for road in roads:
        for a in acts[: 3 if road is roads[0] else 1]:
            for c, d in ctrls:
                for dec in (1, 7):
                    r = s.simulate(s.QuarterCar(ms=1050.0), a, c, road, t_end=0.6, dt=1e-4, delay=d, decimate=dec)
                    parts += [tuple(sorted(r.metrics.as_dict().items()))]
                    parts += [r.t, r.states, r.u, r.u_desired, r.force, r.tau_hat, r.body_acc, r.error, r.road_height]
    return _h(parts)


def batches() -> str:
    mc = s.montecarlo
    smp = mc.sample(
        40,
        {
            "ms": mc.Uniform(778.0, 1168.0),
            "mu": mc.Uniform(89.0, 139.0),
            "tau": mc.Uniform(0.025, 0.045),
            "delay": mc.Choice([0.0, 0.002, 0.005]),
        },
        method="lhs",
        seed=5,
    )
    parts = []
    for road in ("bump", s.roads.iso8608("D", 25.0)):
        for lanes in (None, 1):
            r = s.monte_carlo(
                K5, smp, road=road, t_end=0.5, seed=9, chunk_size=17, threads=2, lanes=lanes, progress=False
            )
            parts += [r.metrics[k] for k in sorted(r.metrics)]
    return _h(parts)


def analysis() -> str:
    an = s.analysis
    car, act, unc = s.QuarterCar(), s.HydraulicActuator(), s.Uncertainty()
    parts = []
    for d in (0.002, 0.005):
        for ms, mu in unc.vertices(car):
            parts.append(an.rightmost_root(car, act, K5, d, ms, mu))
            parts.append(an.hinf_norm(car, act, K5, d, ms, mu))
    parts.append(an.delay_margin(car, act, SEED_K, unc))
    rep = an.verify(SEED_K, car, act, unc, 0.005, raise_on_fail=False)
    parts += [rep.worst_root, rep.max_hinf, rep.delay_margin]
    return _h(parts)


def designs() -> str:
    parts = []
    for method, d in (("wirtinger", 0.005), ("seed", 0.002)):
        dz = s.design_master(delay=d, method=method)
        parts += [dz.K.tolist(), dz.gamma]
    return _h(parts)


def main() -> int:
    got = {}
    for name, fn in (("single runs", single_runs), ("batches", batches), ("analysis", analysis), ("designs", designs)):
        got[name] = fn()
        print(f"{name:12s} {got[name]}", flush=True)
    print(f"{'total':12s} {_h(list(got.values()))}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
