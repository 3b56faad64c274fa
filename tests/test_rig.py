"""The test rig's compiled controller (suspension.rig, rust/estimator.rs) and sensor noise
(rust/sensors.rs), against references that share no code with them: the plain-Python loop of
the discrete equations in tests/sampled_reference.py driven by the same measurement record, the
filter's error modes z0 lambda^k (lambda from numpy's eigenvalues of Ad (I - L C)), and sample
statistics of the noise (docs/sensors.md sec. 7)."""

from __future__ import annotations

import hashlib
import json
from types import SimpleNamespace

import numpy as np
import pytest

from sampled_reference import run
from suspension import _core
from suspension.analysis import box_filter, vertex_models
from suspension.analysis.estimator import kalman_estimator
from suspension.rig import FORMAT_VERSION, RigController, load_rig, sensor_noise
from suspension.sensors import SIGNALS, Sensors

#: The shipped comfort design's K written out (as in tests/test_sensors.py).
K_COMFORT = np.array([-6.12830952, 36.55792737, 5.74466019, -9.2557452, -1.12627833])


def _record(tr, Cp, Dp, noise):
    """y_k = Cp x_k + Dp v_{k-1} + n_k of a reference run (v_{-1} = 0)."""
    v_prev = np.concatenate([[0.0], tr.v[:-1]])
    return tr.x[:-1] @ Cp.T + np.outer(v_prev, Dp.ravel()) + noise


# The second case has the spool's feedthrough D v_{k-1} with d = 0 (v_{k-1} = u_{k-1}). (With
# deflection, body_acc and spool alone the controller's own recursion grows ~10x per 10 samples
# and amplifies rounding past 1e-12 within 60 samples, in either implementation.)
@pytest.mark.parametrize("signals, d, n", [(Sensors().signals, 5, 300), (tuple(SIGNALS), 0, 300)])
def test_step_sequence_matches_the_reference_loop(signals, d, n):
    s = Sensors(signals)
    est = kalman_estimator(s)
    m = vertex_models()[1]  # the plant off the filter's nominal masses
    Cp, Dp = est.rows(m)
    rng = np.random.default_rng(5)
    noise = rng.normal(size=(n, len(signals))) * np.array(s.noise) * 10
    road = rng.normal(size=n) * 0.05
    x0 = [0.01, 0.001, 0.1, 0.2, 0.003]
    tr = run(m.A, m.B.ravel(), m.B1.ravel(), m.C1.ravel(), K_COMFORT, d, 1e-3, n, est=est, Cp=Cp, Dp=Dp,
             noise=noise, road=road, x0=x0)  # fmt: skip
    y = _record(tr, Cp, Dp, noise)
    ctrl = RigController(K=K_COMFORT, sensors=s, delay=d * 1e-3, Ad=est.Ad, Bd=est.Bd, C=est.C, D=est.D, L=est.L)
    u = np.empty(n)
    xp = np.empty((n, 5))
    held = np.empty(n)
    for k in range(n):
        u[k] = ctrl.step(y[k])
        xp[k], held[k] = ctrl.x_pred, ctrl.held
    scale = np.abs(tr.xpred).max(axis=0)
    np.testing.assert_allclose(xp / scale, tr.xpred[1:] / scale, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(held, tr.v, rtol=1e-12, atol=1e-12 * np.abs(tr.v).max())
    # u_k acts d samples later: v_{k+d} = u_k
    np.testing.assert_allclose(u[: n - d], tr.v[d:], rtol=1e-12, atol=1e-12 * np.abs(tr.v).max())
    assert np.abs(tr.v).max() > 0.0 and ctrl.samples == n
    # reset replays the same sequence bit for bit
    ctrl.reset()
    assert [ctrl.step(y[k]) for k in range(n)] == list(u)


def test_noise_free_estimate_error_decays_at_the_filter_eigenvalues():
    est = kalman_estimator(Sensors())
    m = est.model
    rng = np.random.default_rng(1)
    x0 = np.array([0.01, 0.002, 0.1, -0.2, 0.005])
    xp0 = rng.normal(size=5) * 1e-3
    n = 400
    tr = run(m.A, m.B.ravel(), m.B1.ravel(), m.C1.ravel(), K_COMFORT, 5, 1e-3, n, est=est, Cp=est.C, Dp=est.D,
             x0=x0, xpred0=xp0, sub=3)  # fmt: skip
    y = _record(tr, est.C, est.D, np.zeros((n, 4)))
    ctrl = RigController.from_design(SimpleNamespace(K=K_COMFORT, delay=0.005), Sensors(), decay=0.0)
    ctrl = RigController(K=ctrl.K, sensors=ctrl.sensors, delay=ctrl.delay, Ad=ctrl.Ad, Bd=ctrl.Bd, C=ctrl.C,
                         D=ctrl.D, L=ctrl.L, x_pred0=xp0)  # fmt: skip
    xp = [ctrl.x_pred]
    xh = []
    for k in range(n):
        ctrl.step(y[k])
        xp.append(ctrl.x_pred)
        xh.append(ctrl.x_hat)
    e = tr.x - np.array(xp)
    # the filtered error is (I - L C) times the a-priori one (M25)
    ef = (np.eye(5) - est.L @ est.C) @ e[:-1].T
    np.testing.assert_allclose((tr.x[:-1] - np.array(xh)).T, ef, rtol=1e-9, atol=1e-12 * np.abs(ef).max())
    core = _core.RigController(ad=est.Ad, bd=est.Bd.ravel(), c=est.C, d=est.D.ravel(), l=est.L, k=K_COMFORT,
                               delay_samples=5)  # fmt: skip
    for obj in (ctrl, core):
        with pytest.raises(AttributeError):
            obj.x_hat = np.zeros(5)  # type: ignore[misc]
    lam, V = np.linalg.eig(est.Ad @ (np.eye(5) - est.L @ est.C))
    z = np.linalg.solve(V, e.T).T
    k = np.arange(n + 1)[:, None]
    np.testing.assert_allclose(z, z[0] * lam[None, :] ** k, rtol=1e-7, atol=1e-9 * np.abs(z[0]).max())
    # the fast modes are gone, the slow pair is still there: the check is not vacuous
    assert np.abs(z[-1]).max() > 1e-3 * np.abs(z[0]).max()


def test_from_design_reads_the_design_and_designs_the_filter():
    s = Sensors(("deflection", "body_acc"))
    c = RigController.from_design(SimpleNamespace(K=K_COMFORT, delay=0.003), ("deflection", "body_acc"), decay=0.0)
    est = kalman_estimator(s)
    np.testing.assert_array_equal(c.L, est.L)
    # by default the filter's decay margin is the box filter's (docs/sensors.md sec. 9)
    box, _ = box_filter(K_COMFORT, s, 0.003)
    np.testing.assert_array_equal(RigController.from_design(K_COMFORT, s, 0.003).L, box.L)
    np.testing.assert_array_equal(c.K, K_COMFORT)
    assert c.delay_samples == 3 and c.sensors == s
    assert RigController.from_design(K_COMFORT, s).delay_samples == 5  # defaults.DELAY


def test_json_round_trip_and_refusals(tmp_path):
    c = RigController.from_design(K_COMFORT, Sensors(bias={"deflection": 1e-4}), delay=0.002)
    path = tmp_path / "rig.json"
    c.save(path)
    d = load_rig(path)
    ys = sensor_noise(c.sensors, seed=3).samples(50)
    assert [c.step(y) for y in ys] == [d.step(y) for y in ys]
    np.testing.assert_array_equal(d.L, c.L)
    assert d.sensors == c.sensors and d.delay == c.delay
    env = json.loads(path.read_text())
    env["rig"]["K"][0] *= 1.01
    with pytest.raises(ValueError, match="changed after it was written"):
        RigController.from_json(json.dumps(env))
    env = json.loads(path.read_text())
    env["format_version"] = FORMAT_VERSION + 1
    with pytest.raises(ValueError, match="newer than this package's"):
        RigController.from_json(json.dumps(env))
    env = json.loads(path.read_text())
    del env["rig"]["delay_samples"]
    env["sha256"] = hashlib.sha256(json.dumps(env["rig"], sort_keys=True).encode()).hexdigest()
    with pytest.raises(ValueError, match="lacks a field"):
        RigController.from_json(json.dumps(env))
    with pytest.raises(ValueError, match="not a suspension rig controller"):
        RigController.from_json('{"format": "suspension-design"}')
    with pytest.raises(ValueError, match="not found"):
        load_rig(tmp_path / "missing.json")


def test_bad_inputs_name_the_thing():
    c = RigController.from_design(K_COMFORT)
    with pytest.raises(ValueError, match=r"y .*must have 4"):
        c.step([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"y\[2\] must be finite"):
        c.step([0.0, 0.0, float("nan"), 0.0])
    assert c.samples == 0
    with pytest.raises(ValueError, match="gps"):
        c.step({"deflection": 0.0, "body_acc": 0.0, "wheel_acc": 0.0, "pressure": 0.0, "gps": 1.0})
    with pytest.raises(ValueError, match="lacks the signals"):
        c.step({"deflection": 0.0})
    u = c.step({"pressure": 0.0, "deflection": 1e-3, "body_acc": 0.0, "wheel_acc": 0.0})
    c.reset()
    assert u == c.step([1e-3, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="unknown sensor.*gps"):
        RigController.from_design(K_COMFORT, ("deflection", "gps"))
    with pytest.raises(ValueError, match=r"RigController.L must have shape \(5, 4\)"):
        RigController(K=c.K, sensors=c.sensors, delay=0.0, Ad=c.Ad, Bd=c.Bd, C=c.C, D=c.D, L=c.L[:, :3])
    with pytest.raises(ValueError, match=r"RigController.K\[3\] must be finite"):
        RigController(K=[0, 0, 0, np.inf, 0], sensors=c.sensors, delay=0.0, Ad=c.Ad, Bd=c.Bd, C=c.C, D=c.D, L=c.L)
    with pytest.raises(ValueError, match="whole number"):
        RigController.from_design(K_COMFORT, delay=0.0015)
    with pytest.raises(ValueError, match=r"^l "):
        _core.RigController(ad=c.Ad, bd=c.Bd, c=c.C, d=c.D, l=np.zeros((5, 4))[:, :3].copy(), k=c.K, delay_samples=0)
    with pytest.raises(ValueError, match=r"rms\[1\]"):
        _core.SensorNoise([1.0, -1.0], [0.0, 0.0])


def test_noise_rms_bias_and_whiteness():
    s = Sensors(noise={"pressure": 2000.0}, bias={"body_acc": 0.05, "pressure": -300.0})
    g = sensor_noise(s, seed=9, run_index=2)
    n = 200_000
    e = g.samples(n)
    assert e.shape == (n, 4) and g.index == n
    sd = np.asarray(s.noise)
    np.testing.assert_allclose((e.mean(axis=0) - s.bias) / sd, 0.0, atol=5 / np.sqrt(n))
    np.testing.assert_allclose(e.std(axis=0) / sd, 1.0, atol=0.02)
    z = (e - e.mean(axis=0)) / e.std(axis=0)
    for lag in range(1, 11):
        r = (z[:-lag] * z[lag:]).mean(axis=0)
        assert np.abs(r).max() < 0.02, (lag, r)
    cross = z.T @ z / n
    assert np.abs(cross - np.eye(4)).max() < 0.02
    # seeded per (seed, run index): replayed by reset and by a new generator, another run differs
    g.reset()
    first = g.samples(100)
    np.testing.assert_array_equal(first, e[:100])
    np.testing.assert_array_equal(sensor_noise(s, 9, 2).samples(100), first)
    assert not np.array_equal(sensor_noise(s, 9, 3).samples(100), first)
