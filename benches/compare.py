"""The project's core against what a user would write instead (numpy, numba and solve_ivp peers).

The same closed loop everywhere: the seed's quarter car and actuator
(suspension.QuarterCar(), HydraulicActuator()), the master-slave law
MasterSlave(SEED_K, h1=200, gamma_tau=0.05) with a 2 ms input delay, the seed's
60 mm / 8 Hz bump, 3 s at dt = 1e-4 (30,000 steps), controller evaluated at
each step start and held over the step (docs/model.md sec. 7).

Peers:
  * python  -- a plain Python fixed-step RK4 loop (the `loop` function below,
               uncompiled; floats and math, the fastest a user gets without a
               compiler). Timed on a shorter run and scaled linearly.
  * scipy   -- scipy.integrate.solve_ivp, one call per control step of dt with
               the input held (the way a user would drive a sampled controller),
               RK45 at rtol=1e-7 / atol scaled per state: accuracy matched to
               the fixed-step RK4 at dt=1e-4, whose own truncation error against
               the exact held-input solution is ~1e-6 relative here (tighter
               tolerances change the agreement by less than that and only make
               scipy slower). Timed on a shorter
               run and scaled.
  * numba   -- the same `loop` function under numba.njit (optional extra
               "bench": pip install suspension[bench]).

First every peer is checked against the core's trajectory (stated tolerance),
then all are timed in this one process, and the ratios are printed, per
trajectory and for a batch on both cores.

Run from the root of the checkout, with the package installed (``pip install .``):
    python benches/compare.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import suspension
from suspension import SEED_K, HydraulicActuator, MasterSlave, QuarterCar, simulate
from suspension.roads import Bump

try:
    import numba
except ImportError:  # optional extra "bench"
    numba = None

DT = 1e-4
T_END = 3.0
DELAY = 2e-3
CAR = QuarterCar()
ACT = HydraulicActuator()
CTRL = MasterSlave(SEED_K, h1=200.0, gamma_tau=0.05)
ROAD = Bump()  # 60 mm, 8 Hz, from t = 0


def params_array() -> np.ndarray:
    c, a = CAR, ACT
    h1, gam, tau0, (tmin, tmax) = CTRL.h1, CTRL.gamma_tau, CTRL.tau_hat0, CTRL.tau_bounds
    return np.array(
        [
            c.ms,
            c.mu,
            c.ks,
            c.kt,
            c.cs,
            c.ct,
            a.ps,
            a.area,
            a.eta,
            a.alpha,
            a.beta,
            a.sigma,
            a.tau,
            a.w0_floor,
            h1,
            gam,
            tau0,
            tmin,
            tmax,
            ROAD.height,
            ROAD.frequency,
            ROAD.start,
        ]
    )


def loop(p, K, n_steps, dt, n_delay, out):
    """The closed loop as a user would write it: RK4, controller held over the
    step, delay ring of (K x, K x'), projection of tau_hat. Writes the state at
    each step start into out[k, :6]. Plain Python; numba compiles it unchanged."""
    ms, mu, ks, kt, cs, ct = p[0], p[1], p[2], p[3], p[4], p[5]
    ps, area, eta, alpha, beta, sigma, tau, floor = p[6], p[7], p[8], p[9], p[10], p[11], p[12], p[13]
    h1, gam, tau_hat, tmin, tmax = p[14], p[15], p[16], p[17], p[18]
    bh, bf, bt0 = p[19], p[20], p[21]
    w = 2.0 * math.pi * bf
    x1 = x2 = x3 = x4 = x5 = x6 = 0.0
    ring_v = np.zeros(n_delay + 1)
    ring_d = np.zeros(n_delay + 1)
    head = 0

    def road_v(t):
        s = t - bt0
        if s < 0.0 or s * bf > 1.0:
            return 0.0
        return 0.5 * bh * w * math.sin(w * s)

    def f(y1, y2, y3, y4, y5, y6, u, rv):
        rel = y3 - y4
        fs = ks * y1 + cs * rel
        fa = area / eta * y5
        sg = 1.0 if y6 > 0.0 else (-1.0 if y6 < 0.0 else 0.0)
        w0 = math.sqrt(max(ps - sg * y5 / eta, floor * floor))
        return (
            rel,
            y4 - rv,
            (-fs + fa) / ms,
            (fs - kt * y2 - ct * (y4 - rv) - fa) / mu,
            -beta * y5 - eta * alpha * area * rel + eta * sigma * y6 * w0,
            (u - y6) / tau,
        )

    for k in range(n_steps + 1):
        out[k, 0] = x1
        out[k, 1] = x2
        out[k, 2] = x3
        out[k, 3] = x4
        out[k, 4] = x5
        out[k, 5] = x6
        if k == n_steps:
            break
        t = k * dt
        r0, rm, re = road_v(t), road_v(t + 0.5 * dt), road_v(t + dt)
        a1, a2, a3, a4, a5, _ = f(x1, x2, x3, x4, x5, x6, 0.0, r0)
        uh = K[0] * x1 + K[1] * x2 + K[2] * x3 + K[3] * x4 + K[4] * x5
        uhd = K[0] * a1 + K[1] * a2 + K[2] * a3 + K[3] * a4 + K[4] * a5
        ring_v[head] = uh
        ring_d[head] = uhd
        rd = (head + 1) % (n_delay + 1)  # the slot written n_delay steps ago
        ud, udd = ring_v[rd], ring_d[rd]
        head = rd
        sg = 1.0 if x6 > 0.0 else (-1.0 if x6 < 0.0 else 0.0)
        w0 = math.sqrt(max(ps - sg * x5 / eta, floor * floor))
        v = x6 * w0
        e = v - ud
        phi = -beta / eta * x5 - alpha * area * (x3 - x4) + sigma * v
        nu = -h1 * e + abs(x6) * phi / (2.0 * w0) + udd
        u = x6 + tau_hat / w0 * nu
        b = f(x1, x2, x3, x4, x5, x6, u, r0)
        h = 0.5 * dt
        c = f(x1 + h * b[0], x2 + h * b[1], x3 + h * b[2], x4 + h * b[3], x5 + h * b[4], x6 + h * b[5], u, rm)
        d = f(x1 + h * c[0], x2 + h * c[1], x3 + h * c[2], x4 + h * c[3], x5 + h * c[4], x6 + h * c[5], u, rm)
        g = f(x1 + dt * d[0], x2 + dt * d[1], x3 + dt * d[2], x4 + dt * d[3], x5 + dt * d[4], x6 + dt * d[5], u, re)
        s = dt / 6.0
        x1 += s * (b[0] + 2.0 * (c[0] + d[0]) + g[0])
        x2 += s * (b[1] + 2.0 * (c[1] + d[1]) + g[1])
        x3 += s * (b[2] + 2.0 * (c[2] + d[2]) + g[2])
        x4 += s * (b[3] + 2.0 * (c[3] + d[3]) + g[3])
        x5 += s * (b[4] + 2.0 * (c[4] + d[4]) + g[4])
        x6 += s * (b[5] + 2.0 * (c[5] + d[5]) + g[5])
        tau_hat = min(max(tau_hat - dt * gam * e * nu, tmin), tmax)
    return tau_hat


def run_python(n_steps: int) -> np.ndarray:
    out = np.zeros((n_steps + 1, 6))
    loop(params_array(), [float(v) for v in SEED_K], n_steps, DT, round(DELAY / DT), out)
    return out


if numba is not None:
    loop_nb = numba.njit(cache=False, nogil=True, fastmath=False)(loop)

    def run_numba(n_steps: int) -> np.ndarray:
        out = np.zeros((n_steps + 1, 6))
        loop_nb(params_array(), np.asarray(SEED_K, dtype=float), n_steps, DT, round(DELAY / DT), out)
        return out


def run_scipy(n_steps: int) -> np.ndarray:
    """One solve_ivp per control step: controller at t_k from the state, held."""
    from scipy.integrate import solve_ivp

    p = params_array()
    ms, mu, ks, kt, cs, ct = p[:6]
    ps, area, eta, alpha, beta, sigma, tau, floor = p[6:14]
    h1, gam, tau_hat, tmin, tmax = p[14:19]
    bh, bf, bt0 = p[19:22]
    w = 2.0 * math.pi * bf
    K = np.asarray(SEED_K, dtype=float)
    nd = round(DELAY / DT)
    hist_v = np.zeros(n_steps + 1)
    hist_d = np.zeros(n_steps + 1)

    def road_v(t):
        s = t - bt0
        return 0.0 if (s < 0.0 or s * bf > 1.0) else 0.5 * bh * w * math.sin(w * s)

    def rhs(t, y, u):
        rel = y[2] - y[3]
        fs = ks * y[0] + cs * rel
        fa = area / eta * y[4]
        w0 = math.sqrt(max(ps - np.sign(y[5]) * y[4] / eta, floor * floor))
        rv = road_v(t)
        return [
            rel,
            y[3] - rv,
            (-fs + fa) / ms,
            (fs - kt * y[1] - ct * (y[3] - rv) - fa) / mu,
            -beta * y[4] - eta * alpha * area * rel + eta * sigma * y[5] * w0,
            (u - y[5]) / tau,
        ]

    atol = np.array([1e-10, 1e-10, 1e-8, 1e-8, 1e-10, 1e-12])
    x = np.zeros(6)
    out = np.zeros((n_steps + 1, 6))
    for k in range(n_steps + 1):
        out[k] = x
        if k == n_steps:
            break
        t = k * DT
        d0 = rhs(t, x, 0.0)
        hist_v[k] = K @ x[:5]
        hist_d[k] = K @ np.asarray(d0[:5])
        ud, udd = (hist_v[k - nd], hist_d[k - nd]) if k >= nd else (0.0, 0.0)
        w0 = math.sqrt(max(ps - np.sign(x[5]) * x[4] / eta, floor * floor))
        v = x[5] * w0
        e = v - ud
        phi = -beta / eta * x[4] - alpha * area * (x[2] - x[3]) + sigma * v
        nu = -h1 * e + abs(x[5]) * phi / (2.0 * w0) + udd
        u = x[5] + tau_hat / w0 * nu
        sol = solve_ivp(rhs, (t, t + DT), x, method="RK45", rtol=1e-7, atol=atol, args=(u,))
        x = sol.y[:, -1]
        tau_hat = min(max(tau_hat - DT * gam * e * nu, tmin), tmax)
    return out


def batch_args(n_runs: int) -> dict:
    """Arguments of suspension._core.simulate_batch for n_runs copies of the closed loop."""
    from suspension import _core

    one = np.ones(n_runs)
    return dict(
        car=CAR,
        actuator=ACT,
        slave=CTRL,
        ms=CAR.ms * one,
        mu=CAR.mu * one,
        tau=ACT.tau * one,
        delay=DELAY * one,
        controller=np.full(n_runs, int(_core.ControllerKind.MASTER_SLAVE), dtype=np.int64),
        h1=CTRL.h1 * one,
        gamma_tau=CTRL.gamma_tau * one,
        tau_hat0=CTRL.tau_hat0 * one,
        road=np.full(n_runs, int(_core.RoadKind.BUMP), dtype=np.int64),
        road_params=np.tile([ROAD.height, ROAD.frequency, ROAD.start], (n_runs, 1)).astype(float),
        road_seed=np.zeros(n_runs, dtype=np.uint64),
        run_index=np.arange(n_runs, dtype=np.uint64),
        dt=DT,
        n_steps=round(T_END / DT),
    )


def run_core(t_end: float = T_END):
    return simulate(CAR, ACT, CTRL, ROAD, t_end=t_end, dt=DT, delay=DELAY)


def best_of(fn, repeat: int) -> float:
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    """max over states of max_k |a - b| / max_k |b| (each state on its own scale)."""
    scale = np.maximum(np.abs(b).max(axis=0), 1e-300)
    return float((np.abs(a - b).max(axis=0) / scale).max())


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="shorter peer runs (for a smoke test)")
    ap.add_argument("--batch", type=int, default=64, help="runs in the two-core batch")
    args = ap.parse_args()
    n = round(T_END / DT)
    n_py = 1000 if args.quick else 3000  # python loop: 0.1 / 0.3 s of the 3 s, scaled
    n_sp = 200 if args.quick else 1000  # solve_ivp: 0.02 / 0.1 s, scaled
    print(
        f"suspension {suspension.__version__}, numpy {np.__version__}, "
        f"numba {getattr(numba, '__version__', 'absent')}, "
        f"python {sys.version.split()[0]}, {os.cpu_count()} CPUs"
    )
    print(
        f"closed loop: seed car/actuator, MasterSlave(SEED_K, h1=200, gamma_tau=0.05), delay {DELAY * 1e3:g} ms, "
        f"bump {ROAD.height * 1e3:g} mm {ROAD.frequency:g} Hz, {T_END:g} s at dt={DT:g} ({n} steps)\n"
    )

    # ---- agreement ---------------------------------------------------------
    core = run_core().states
    checks = []
    py = run_python(n_py)
    checks.append(("python RK4 loop", rel_err(py, core[: n_py + 1]), 1e-9, f"first {n_py} steps"))
    sp = run_scipy(n_sp)
    checks.append(("scipy solve_ivp", rel_err(sp, core[: n_sp + 1]), 1e-5, f"first {n_sp} steps"))
    if numba is not None:
        nb = run_numba(n)
        checks.append(("numba njit loop", rel_err(nb, core), 1e-9, f"all {n} steps"))
    print("agreement with the core's trajectory (max_k |x_i - x_i,core| / max_k |x_i,core|, worst state):")
    ok = True
    for name, err, tol, span in checks:
        good = err <= tol
        ok &= good
        print(f"  {name:18s} {err:9.2e}  (tolerance {tol:g}, {span})  {'ok' if good else 'FAILED'}")
    if not ok:
        print("peers disagree with the core: not timing", file=sys.stderr)
        return 1

    # ---- timing, one trajectory ------------------------------------------
    rep = 3 if args.quick else 5
    t_core = best_of(run_core, rep)
    t_py = best_of(lambda: run_python(n_py), 1 if args.quick else 2) * n / n_py
    t_sp = best_of(lambda: run_scipy(n_sp), 1) * n / n_sp
    rows = [("suspension core", t_core, "suspension.simulate: trajectory recorded (9 arrays, 3.4 MB)")]
    core_batch = getattr(suspension._core, "simulate_batch", None)
    t_metrics = None
    if core_batch is not None:
        kw1 = batch_args(1)
        t_metrics = best_of(lambda: core_batch(**kw1, threads=None, lanes=1), 2 * rep)
        rows.append(("core, metrics only", t_metrics, "simulate_batch of 1 run, lanes=1: sim::run, no recording"))
    rows.append(("python RK4 loop", t_py, f"{n_py} steps, scaled x{n / n_py:g}"))
    rows.append(("scipy solve_ivp", t_sp, f"{n_sp} steps, scaled x{n / n_sp:g}"))
    if numba is not None:
        run_numba(100)  # compiled already; warm
        t_nb = best_of(lambda: run_numba(n), rep)
        rows.append(("numba njit loop", t_nb, "measured (compile excluded)"))
    print("\none 3 s trajectory (best of several, this process):")
    for i, (name, t, how) in enumerate(rows):
        ratio = f"core is {t / t_core:8.1f}x faster" if i >= (2 if t_metrics is not None else 1) else " " * 26
        print(f"  {name:18s} {t * 1e3:10.2f} ms  {t / n * 1e9:10.1f} ns/step   {ratio}   [{how}]")
    if t_metrics is not None and numba is not None:
        print(
            f"  (numba's loop keeps 6 arrays and no metrics; against the core's metrics-only run it is "
            f"{t_nb / t_metrics:.2f}x the core's time)"
        )

    # ---- timing, a batch on both cores -----------------------------------
    nb_runs = args.batch
    workers = 2
    print(f"\nbatch of {nb_runs} trajectories on {workers} threads:")
    tb_core = None
    if core_batch is not None:
        kw = batch_args(nb_runs)
        # Agreement first: the batch's metrics against suspension.simulate, bitwise.
        single = run_core().metrics
        for lanes in (None, 1):
            got = core_batch(**kw, threads=workers, lanes=lanes)
            same = all(float(got[f][0]) == getattr(single, f) for f in ("rms_acc", "peak_acc", "wk_rms", "max_force"))
            if not same:
                print(f"  simulate_batch(lanes={lanes}) disagrees with simulate: not timing it", file=sys.stderr)
                return 1
        for lanes, label in ((None, "SIMD lane kernel"), (1, "scalar loop per run")):
            t = best_of(lambda lanes=lanes: core_batch(**kw, threads=workers, lanes=lanes), 3)
            print(
                f"  suspension core    {t:8.3f} s  {t / (nb_runs * n) * 1e9:8.2f} ns/trajectory-step  "
                f"[suspension._core.simulate_batch(threads=2, lanes={lanes}): {label}; "
                "metrics bit-identical to simulate]"
            )
            if lanes is None:
                tb_core = t

    def core_pool():
        with ThreadPoolExecutor(workers) as ex:
            list(ex.map(lambda _: run_core(), range(nb_runs)))

    t_pool = best_of(core_pool, 2)
    print(
        f"  suspension core    {t_pool:8.3f} s  {t_pool / (nb_runs * n) * 1e9:8.2f} ns/trajectory-step  "
        f"[ThreadPoolExecutor(2) over suspension.simulate, trajectories recorded; the core releases the GIL]"
    )
    if tb_core is None:
        tb_core = t_pool
    if numba is not None:

        def numba_pool():
            with ThreadPoolExecutor(workers) as ex:
                list(ex.map(lambda _: run_numba(n), range(nb_runs)))

        tb_nb = best_of(numba_pool, 2)
        print(
            f"  numba njit loop    {tb_nb:8.3f} s  {tb_nb / (nb_runs * n) * 1e9:8.2f} ns/trajectory-step  "
            f"[ThreadPoolExecutor(2), njit(nogil=True)]   core is {tb_nb / tb_core:.1f}x faster"
        )
    # Python and solve_ivp hold the GIL: the best a user gets is one process per core,
    # i.e. at most the single-trajectory time / 2 per run (not run here: estimated).
    for name, t in (("python RK4 loop", t_py), ("scipy solve_ivp", t_sp)):
        tb = t * nb_runs / workers
        print(
            f"  {name:18s} {tb:8.1f} s  {tb / (nb_runs * n) * 1e9:8.1f} ns/trajectory-step  "
            f"[estimated: single-run time x {nb_runs} / 2 processes, ideal scaling]   "
            f"core is {tb / tb_core:.0f}x faster"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
