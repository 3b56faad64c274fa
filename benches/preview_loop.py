"""Road preview in the nonlinear loop: the comfort design with the best preview gains of its K (docs/preview.md sec. 4).

    PYTHONPATH=python python benches/preview_loop.py [--tp 0.2] [--runs 2] [--t-end 60] [--knots 0.02]

What runs. The plant is the C library's stepped plant (``suspension.fmi.library_path()``: the
model of ``plant.fmu``, RK4 at dt = 1e-4 s with the comfort design's authority-aware slave
inside, driven by the demand and the next demand, M33), stepped from Python through ctypes.
The master is sampled at h = 1 ms on the full state: v_k = K x_k + u_ff,k, issued into a ring of
d = 5 samples (the 5 ms delay), so the plant's slave gets v_{k-d} and v_{k-d+1}. The preview
feedforward is u_ff,k = -sum_j F_j xi_{k+j}, j = 0..N-1, N = tp / h, with F from
``analysis.preview_feedforward(K, tp, knots=)`` (the QCQP at the 3 sigma bounds on the nominal
car, ISO C at 20 m/s, F piecewise linear with knots ``--knots`` apart; docs/preview.md sec. 2
and 4) and xi the road model's held white sample (M29) recovered from the previewed heights
z_i = z(i h): the model's road state is the height, so xi_i = w_c (z_{i+1} - a z_i) / (1 - a),
a = exp(-w_c h), w_c = 2 pi n_c v (exact for the sampled model). The preview sensor's height
noise is drawn once per road point (the register holds what it measured) and its speed error
eps reads every point at the time t + tp eps (linear between the 1e-4 s heights). F = 0 is the
same sampled loop without preview, the comparison that isolates what preview buys.

Rows, per plant (the nominal car and the four vertices of the seed's box): the seed's bump
(started at 0.5 s so that the preview sees it coming), ``--runs`` ISO C 20 runs of ``--t-end``
s, and one run each of ISO B at 30 and D at 10 m/s (held out: F is designed on C 20); the peak
(bump) or Wk RMS (ISO) over the passive car's (``simulate``, the same road), the largest
deflection over zmax and tire load over static, the largest force. The linear prediction of
``preview_feedforward`` is printed first.

An evaluation from outside the package's simulator (a sampled master, the plant of the FMU);
``simulate(preview=)`` runs the core's preview on the full-state master (benches/preview_sim.py,
docs/preview.md sec. 6).
"""

from __future__ import annotations

import argparse
import ctypes
import dataclasses
import math
import time

import numpy as np

import suspension as s
from suspension import _core
from suspension.analysis import preview_feedforward
from suspension.fmi import library_path
from suspension.fmi.files import plant_json
from suspension.roads import Bump, Iso8608, profile

DT, H, DELAY = 1e-4, 1e-3, 0.005
M, D = round(H / DT), round(DELAY / H)
NOM = s.QuarterCar()
POINTS = [(NOM.ms, NOM.mu), *s.Uncertainty().vertices(NOM)]


class Inputs(ctypes.Structure):
    _fields_ = [
        (n, ctypes.c_double) for n in ("road_height", "road_velocity", "valve_command", "demand", "demand_next")
    ]


class Outputs(ctypes.Structure):
    _fields_ = [("x", ctypes.c_double * 6)] + [
        (n, ctypes.c_double)
        for n in (
            "body_acc",
            "wheel_acc",
            "tire_load_ratio",
            "load_pressure",
            "force",
            "valve_input",
            "tau_hat",
            "flow_lo",
            "flow_hi",
            "delivered_flow",
        )  # fmt: skip
    ]


LIB = ctypes.CDLL(str(library_path()))
LIB.susp_last_error.restype = ctypes.c_char_p


def _ok(rc: int) -> None:
    if rc != 0:
        raise RuntimeError(LIB.susp_last_error().decode())


def xi_of(z: np.ndarray, wc: float) -> np.ndarray:
    """The held white samples of the road model (M29) from heights z_i at the period H."""
    if wc <= 0:
        return np.diff(z) / H
    a = math.exp(-wc * H)
    return wc * (z[1:] - a * z[:-1]) / (1 - a)


def run(car, design, z: np.ndarray, F: np.ndarray, wc: float, n_steps: int, noise=0.0, eps=0.0, seed=0) -> dict:
    """One run of the sampled preview master on the stepped plant; z: heights at DT, covering the preview."""
    text = plant_json(car, s.HydraulicActuator(), "slave", s.MasterSlave(design), DT, H).encode()
    plant = ctypes.c_void_p()
    _ok(LIB.susp_plant_from_json(text, len(text), ctypes.byref(plant)))
    try:
        n_samples = n_steps // M
        t_dt = np.arange(z.size) * DT
        # the previewed heights at the controller samples: a speed error reads each point tp*eps off
        n_prev = len(F)
        zi = np.interp(np.arange(n_samples + n_prev + 2) * H + n_prev * H * eps, t_dt, z)
        zi = zi + noise * np.random.default_rng(seed).standard_normal(zi.size)
        xi = xi_of(zi, wc)
        # u_ff,k = -sum_j F_j xi_{k+j}: a correlation of xi with F
        uff = -np.correlate(xi, F, mode="valid")[: n_samples + 1] if n_prev else np.zeros(n_samples + 1)
        ring = np.zeros(n_samples + 2)
        inp, out = Inputs(), Outputs()
        acc, x1, tire, force = np.empty(n_steps), 0.0, 0.0, 0.0
        K = np.asarray(design.K, float)
        vel = np.diff(z) / DT
        for k in range(n_samples):
            _ok(LIB.susp_plant_outputs(plant, ctypes.byref(out)))
            ring[k] = K @ np.array(out.x[:5]) + uff[k]
            inp.demand = ring[k - D] if k >= D else 0.0
            inp.demand_next = ring[k - D + 1] if k - D + 1 >= 0 else 0.0
            for i in range(k * M, (k + 1) * M):
                inp.road_height, inp.road_velocity = z[i], vel[i]
                _ok(LIB.susp_plant_set_inputs(plant, ctypes.byref(inp)))
                _ok(LIB.susp_plant_outputs(plant, ctypes.byref(out)))
                acc[i] = out.body_acc
                x1, tire, force = max(x1, abs(out.x[0])), max(tire, out.tire_load_ratio), max(force, abs(out.force))
                if LIB.susp_plant_advance(plant, ctypes.c_uint64(1)) != 0:
                    return {"diverged": True}
        wk = _core.wk_filter(np.ascontiguousarray(acc), DT)
        return {
            "diverged": False,
            "wk": float(np.sqrt(np.mean(wk**2))),
            "peak": float(np.max(np.abs(acc))),
            "defl": x1 / s.defaults.ZMAX,
            "tire": tire,
            "force": force,
        }
    finally:
        LIB.susp_plant_free(plant)


def passive(car, z: np.ndarray, n_steps: int) -> dict:
    r = s.simulate(car, road=profile(z[: n_steps + 1], DT), t_end=n_steps * DT, dt=DT)
    m = r.metrics
    return {"wk": m.wk_rms, "peak": m.peak_acc, "defl": m.max_deflection_ratio, "tire": m.max_tire_ratio}


def bump_heights(n: int) -> np.ndarray:
    b = Bump(start=0.5)
    t = np.arange(n) * DT - b.start
    on = (t >= 0) & (t <= 1 / b.frequency)
    return np.where(on, 0.5 * b.height * (1 - np.cos(2 * np.pi * b.frequency * t)), 0.0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tp", type=float, default=0.2)
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--t-end", type=float, default=60.0)
    ap.add_argument("--noise", type=float, default=0.002, help="preview height noise RMS of the noisy rows [m]")
    ap.add_argument("--speed-error", type=float, default=0.05)
    ap.add_argument("--knots", type=float, default=0.02, help="knot spacing of F [s]; 0: every tap free")
    a = ap.parse_args()
    design = s.synthesis.comfort_design()
    t0 = time.perf_counter()
    ff = preview_feedforward(design.K, a.tp, knots=a.knots or None)
    print(f"preview_feedforward(comfort K, tp = {a.tp:g} s): linear Wk {ff.ratio:.3f} x passive with preview, "
          f"{ff.feedback_ratio:.3f} without; 3 sigma / bounds {np.round(ff.constraint_ratios, 3)}\n")  # fmt: skip
    road_c = Iso8608("C", 20.0)
    wc = 2 * math.pi * road_c.cutoff * road_c.speed
    n_iso = round(a.t_end / DT)
    extra = (len(ff.F) + 3) * M
    print("| plant (ms, mu) | road | loop | Wk or peak / passive | deflection / zmax (passive) | tire load (passive) "
          "| force max [N] |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for p in POINTS:
        car = dataclasses.replace(NOM, ms=p[0], mu=p[1])
        # any road's xi under the model is z' + w_c z (its road state is the height), the bump's too
        cases = [("bump", bump_heights(30_000 + extra), 30_000, "peak", wc)]
        for i in range(a.runs):
            z = road_c.for_run(1, i).heights(n_iso + extra, DT)
            cases.append((f"ISO C 20 #{i}", z, n_iso, "wk", wc))
        for held in (Iso8608("B", 30.0), Iso8608("D", 10.0)):  # roads F was not designed on
            w = 2 * math.pi * held.cutoff * held.speed
            cases.append((f"ISO {held.road_class} {held.speed:g}", held.heights(n_iso + extra, DT), n_iso, "wk", w))
        for label, z, n, key, w in cases:
            ref = passive(car, z, n)
            noisy = f"preview, {a.noise * 1e3:g} mm, {a.speed_error:+.0%} speed"
            loops = (("feedback only", np.zeros(0), 0.0, 0.0), (f"preview {a.tp:g} s", ff.F, 0.0, 0.0),
                     (noisy, ff.F, a.noise, a.speed_error))  # fmt: skip
            for name, F, noise, eps in loops:
                r = run(car, design, z, F, w, n, noise, eps)
                if r["diverged"]:
                    print(f"| {p} | {label} | {name} | diverged | | | |", flush=True)
                    continue
                print(
                    f"| {p} | {label} | {name} | {r[key] / ref[key]:.3f} | {r['defl']:.2f} ({ref['defl']:.2f}) "
                    f"| {r['tire']:.3f} ({ref['tire']:.3f}) | {r['force']:.0f} |",
                    flush=True,
                )
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
