"""The compiled sampled observer loop (``simulate(..., sensors=...)``) against plain references.

References used here, sharing no code with the core (rust/sim.rs, sensing.rs, estimator.rs,
slave.rs, step.rs):
* a plain Python loop written from the equations: classical RK4 of the model M1-M6 (the
  right-hand side below, a copy of tests/test_simulate.py's ``make_rhs`` with the w0 floor
  of docs/model.md sec. 3) with the valve input held over each step; the seed's slave law
  M10-M13 with x3 - x4 measured or replaced by the filter's ramp (M34) and the explicit adaptation step M14 with
  projection; every N steps the sensor signals M32 plus the run's noise, the filter M25, the
  master M28 with its ring of past outputs and the slave's reference ramp M33, the filter
  predicting with the mean delivered flow x6 w0 of the period (M36) or the held demand. Only the
  noise record is taken from the package, from ``suspension.rig.sensor_noise`` (the
  generator of rust/sensors.rs), never from the run itself;
* statistics for the noise in the loop: y minus the signals recomputed here from the
  recorded states has the sensors' RMS and bias and is white.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import suspension as s
from plant_reference import bump_velocity, make_rhs, sgn
from suspension import roads
from suspension.rig import sensor_noise

CAR = s.QuarterCar()
ACT = s.HydraulicActuator()


def slave_law(act, p, x, rel_hat, ud, ud_dot, tau_hat):
    """The seed's slave M10-M14 at the step start: (u, d tau_hat/dt)."""
    x5, x6 = x[4], x[5]
    w0 = math.sqrt(max(act.ps - sgn(x6) * x5 / act.eta, act.w0_floor**2))
    e = x6 * w0 - ud
    phi = -act.beta * x5 / act.eta - act.alpha * act.area * rel_hat + act.sigma * x6 * w0
    nu = -p.h1 * e + abs(x6) * phi / (2.0 * w0) + ud_dot
    return x6 + tau_hat / w0 * nu, -p.gamma_tau * e * nu


def reference_loop(ctrl, rig, road, n_steps, dt, noise):
    """The sampled loop, step by step: states (n + 1, 6), u (n + 1,), y (samples, p), u_master (samples,)."""
    xr_dot = bump_velocity(road.height, road.frequency, road.start)
    rhs = make_rhs(CAR, ACT, xr_dot, w0_floor=True)
    sen, d = rig.sensors, rig.delay_samples
    N = sen.steps_per_sample(dt)
    h = N * dt
    lo, hi = (-ACT.xv_max, ACT.xv_max) if ACT.xv_max is not None else (-math.inf, math.inf)
    x, tau_hat, xpred = np.zeros(6), ctrl.tau_hat0, rig.x_pred0.copy()
    vsum, v_held = 0.0, 0.0  # M36: sum of x6 w0 over the period; the v x_pred was predicted with
    us: list[float] = []  # u_0, u_1, ...; u_j = 0 for j < 0

    def past(j):
        return us[j] if j >= 0 else 0.0

    X, U, Y = [], [], []
    for k in range(n_steps + 1):
        t = k * dt
        k1 = np.array(rhs(t, x, 0.0))  # x1'..x5' do not depend on u
        if k % N == 0:
            i = k // N
            sig = {"deflection": x[0], "body_acc": k1[2], "wheel_acc": k1[3], "pressure": x[4] / ACT.eta}
            y = np.array([sig.get(nm, x[5]) for nm in sen.signals]) + noise[i]
            Y.append(y)
            v_prev = past(i - d - 1)
            if sen.valve_flow:  # M36: predicted again with the period's mean delivered flow
                vbar = vsum / N
                xpred, v_prev, vsum = xpred + rig.Bd * (vbar - v_held), vbar, 0.0
            xhat = xpred + rig.L @ (y - rig.C @ xpred - rig.D * v_prev)
            us.append(float(rig.K @ xhat))
            v = past(i - d)
            # M33: from v_k towards v_{k+1} = u_{k-d+1}; with d = 0 from v_{k-1} towards v_k
            base, slope = (v, (past(i - d + 1) - v) / h) if d > 0 else (past(i - 1), (v - past(i - 1)) / h)
            xpred, v_held = rig.Ad @ xhat + rig.Bd * v, v
            # M34: x_hat3 - x_hat4, ramped to the filter's prediction of the next sample
            rel0, j = xhat[2] - xhat[3], 0
            rel_slope = (xpred[2] - xpred[3] - rel0) / h
        rel_hat = x[2] - x[3] if sen.piston_velocity else rel0 + rel_slope * (j * dt)
        u, tau_dot = slave_law(ACT, ctrl, x, rel_hat, base + j * dt * slope, slope, tau_hat)
        vsum += x[5] * math.sqrt(max(ACT.ps - sgn(x[5]) * x[4] / ACT.eta, ACT.w0_floor**2))
        j += 1
        X.append(x.copy())
        U.append(u)
        if k == n_steps:
            break
        # classical RK4 with u held; the road at the stage times
        a = k1.copy()
        a[5] = (u - x[5]) / ACT.tau
        b = np.array(rhs(t + 0.5 * dt, x + 0.5 * dt * a, u))
        c = np.array(rhs(t + 0.5 * dt, x + 0.5 * dt * b, u))
        e = np.array(rhs(t + dt, x + dt * c, u))
        x = x + dt / 6.0 * (a + 2.0 * b + 2.0 * c + e)
        x[5] = min(max(x[5], lo), hi)
        tau_hat = min(max(tau_hat + dt * tau_dot, ctrl.tau_bounds[0]), ctrl.tau_bounds[1])
        if not np.all(np.abs(x) < 1e6):
            break
    return np.array(X), np.array(U), np.array(Y), np.array(us)


def compare(name, got, want, rtol):
    """max |got - want| over the run, relative to max |want|, per column; asserted <= rtol."""
    got, want = np.atleast_2d(np.asarray(got).T).T, np.atleast_2d(np.asarray(want).T).T
    err = np.abs(got - want).max(axis=0) / np.abs(want).max(axis=0)
    assert np.all(err <= rtol), f"{name}: max error / scale {err} > {rtol}"
    return float(err.max())


EST = dict(piston_velocity=False)  # the slave's x3 - x4 from the filter (M34)
CASES = {
    "1 kHz, d = 5": (s.Sensors(**EST), 0.005),
    "2 kHz, d = 0": (s.Sensors(rate=2000.0, **EST), 0.0),
    # the spool sensor has D = 1/sqrt(Ps): the innovation's D v_{k-1}, v_{k-1} the ring's oldest entry
    "1 kHz + spool, d = 5": (s.Sensors(signals=(*s.Sensors().signals, "spool"), **EST), 0.005),
    "1 kHz, piston velocity measured": (s.Sensors(), 0.005),
    # the road's own weight (with the box filter's tenfold weight and no M36 the 10 mm bump diverges
    # at 0.19 s, docs/sensors.md sec. 9: the delivered flow is what keeps that filter with the plant)
    "1 kHz, filter on the held demand (M35)": (
        s.RigController.from_design(s.synthesis.comfort_design().K, s.Sensors(valve_flow=False), 0.005, decay=1.0),
        0.005,
    ),
}
# The seed's 60 mm bump up to 0.1 s: with the seed's slave (authority off) and the filter's piston
# velocity the load pressure passes the supply at ~0.19 s and the run diverges (the reference loop
# too), so the full 0.3 s are run on a 10 mm bump, which stays within the valve's authority.
ROADS = {"seed bump, 0.1 s": (roads.Bump(), 0.1), "10 mm bump, 0.3 s": (roads.Bump(height=0.01), 0.3)}


@pytest.mark.parametrize("road_case", list(ROADS))
@pytest.mark.parametrize("case", list(CASES))
def test_compiled_sampled_loop_equals_a_plain_python_loop(case, road_case):
    """The compiled run is the plain loop above, driven by the same noise record.

    Tolerance 1e-9 of each quantity's largest magnitude over the run: the two evaluate the same
    equations in a different order (the core's fused RK4 stages, fmas, 1/w0^2 by its own
    division), so one step differs by ~1e-16 relative, which the stable loop carries over the
    run as ~1e-13. A wrong index (a sample, a ring entry, a step of the ramp) or a wrong term
    gives >= 1e-4.
    """
    sen, delay = CASES[case]
    road, t_end = ROADS[road_case]
    ctrl = s.MasterSlave(s.synthesis.comfort_design().K, authority=False)
    dt = 1e-4
    r = s.simulate(CAR, ACT, ctrl, road, t_end, dt, delay, sensors=sen)
    assert not r.diverged
    n = round(t_end / dt)
    rig = r.sensors
    sen = rig.sensors
    assert rig.delay_samples == round(delay * sen.rate)
    # the noise of the run: simulate seeds it with the road's seed and run index (0 for a bump)
    noise = sensor_noise(sen, seed=getattr(road, "seed", 0), run_index=getattr(road, "run_index", 0))
    X, U, Y, UM = reference_loop(ctrl, rig, road, n, dt, noise.samples(n // sen.steps_per_sample(dt) + 1))
    assert X.shape == r.states.shape and UM.shape == r.u_master.shape
    rtol = 1e-9
    errs = [compare("states", r.states, X, rtol), compare("u", r.u, U, rtol)]
    errs += [compare("y", r.y, Y, rtol), compare("u_master", r.u_master, UM, rtol)]
    print(case, road_case, "max error / scale:", errs)


def test_the_loops_noise_has_its_rms_and_is_white():
    """y - (the signals recomputed from the recorded states) is the sensors' bias plus white noise of their RMS.

    200 s on a flat road at 1 kHz (200 001 samples, the states kept at every sample, decimate = 10):
    the RMS estimate's relative standard error is 1/sqrt(2 n) = 0.16 % (2 % is 13 of them), an
    autocorrelation's is 1/sqrt(n) = 0.0022 (0.02 is 9), and the mean is checked to 5 standard errors.
    """
    sen = s.Sensors(bias={"wheel_acc": 0.01})
    # authority on keeps the run bounded whatever the state wanders to (docs/model.md sec. 6.4)
    ctrl = s.MasterSlave(s.synthesis.comfort_design().K, authority=True)
    dt, t_end = 1e-4, 200.0
    r = s.simulate(CAR, ACT, ctrl, roads.Flat(), t_end, dt, 0.005, decimate=10, sensors=sen)
    assert not r.diverged, f"the flat-road run diverged at {r.diverged_at} s"
    X = r.states
    assert X.shape[0] == r.y.shape[0] == round(t_end * sen.rate) + 1
    rhs = make_rhs(CAR, ACT, lambda t: 0.0, w0_floor=True)
    acc = np.array([rhs(0.0, x, 0.0)[2:4] for x in X])
    clean = {"deflection": X[:, 0], "body_acc": acc[:, 0], "wheel_acc": acc[:, 1], "pressure": X[:, 4] / ACT.eta}
    n = X.shape[0]
    for j, name in enumerate(sen.signals):
        z = r.y[:, j] - clean[name]
        rms, bias = sen.noise[j], sen.bias[j]
        assert abs(z.mean() - bias) < 5.0 * rms / math.sqrt(n), (name, z.mean(), bias)
        w = z - z.mean()
        assert abs(math.sqrt(np.mean(w**2)) / rms - 1.0) < 0.02, (name, math.sqrt(np.mean(w**2)), rms)
        r_lag = [np.dot(w[:-lag], w[lag:]) / np.dot(w, w) for lag in range(1, 11)]
        assert np.max(np.abs(r_lag)) < 0.02, (name, r_lag)
