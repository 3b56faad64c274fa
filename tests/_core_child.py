"""The start of the child scripts of the subprocess tests of the compiled core
(test_core_memory.py, test_core_interrupt.py): parameter objects read by
attribute (as the binding reads the dataclasses), the package's 5 ms
Wirtinger gain, and a batch of master-slave runs over the mass box. The
child's JSON argument is ``case``; ``n_steps`` is its ``t_end`` at dt = 1e-4.
"""

import textwrap

PRELUDE = textwrap.dedent("""
    import json, sys, time
    from types import SimpleNamespace as NS
    import numpy as np
    from suspension import _core

    case = json.loads(sys.argv[1])
    car = NS(ms=973.0, mu=114.0, ks=42720.0, kt=101115.0, cs=1095.0, ct=14.6, g=9.81)
    act = NS(ps=10342500.0, area=3.35e-4, eta=1e-7, alpha=4.515e13, beta=1.0, sigma=1.545e9, tau=1 / 30,
             xv_max=None, w0_floor=1.0)
    K5 = [-77.996, 73.812, -15.5066, -7.5846, -0.8079]
    slave = NS(K=np.array(K5), h1=200.0, gamma_tau=0.05, tau_hat0=1 / 30, tau_bounds=(0.01, 0.1))
    dt = 1e-4
    n_steps = int(round(case["t_end"] / dt))
    ISO_C = [2.0, 20.0, 0.01]  # class C at 20 m/s, cut-off 0.01 cycles/m

    def batch(n, road, road_params, threads, lanes=None):
        return _core.simulate_batch(
            car, act, slave,
            ms=np.linspace(778.0, 1168.0, n), mu=np.linspace(89.0, 139.0, n), tau=np.full(n, 1 / 30),
            delay=np.full(n, 0.005), controller=np.full(n, int(_core.ControllerKind.MASTER_SLAVE)),
            h1=np.full(n, 200.0), gamma_tau=np.full(n, 0.05), tau_hat0=np.full(n, 1 / 30),
            road=np.full(n, int(road)), road_params=np.tile(road_params, (n, 1)),
            road_seed=np.full(n, 7, np.uint64), run_index=np.arange(n, dtype=np.uint64),
            dt=dt, n_steps=n_steps, threads=threads, lanes=lanes)

    def iso_simulate(decimate, record=True):
        return _core.simulate(car, act, _core.ControllerKind.MASTER_SLAVE, road=_core.RoadKind.ISO8608,
                              road_params=ISO_C, seed=7, run_index=0, slave=slave, dt=dt, n_steps=n_steps,
                              delay=0.005, decimate=decimate, record=record)
""")
