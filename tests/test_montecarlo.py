"""Monte-Carlo engine: determinism, equality with single runs,
resumable chunk stores, executors, summary statistics, bad input, examples."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

import suspension as sp
from suspension import montecarlo as mc
from suspension import roads
from suspension.controllers import SEED_K, MasterSlave, Passive, ValveCommand

ROOT = Path(__file__).resolve().parents[1]
T_END = 0.3  # 3000 steps at dt = 1e-4: short, but through the bump and the adaptation


def _samples(n=24, seed=3):
    return mc.sample(
        n,
        {
            "ms": mc.Uniform(778.0, 1168.0),
            "mu": mc.Uniform(89.0, 139.0),
            "tau": mc.Uniform(0.025, 0.045),
            "delay": mc.Choice([0.0, 0.001, 0.002, 0.005]),
            "road_class": mc.Choice(["A", "C", "E"]),
            "speed": mc.Uniform(10.0, 30.0),
        },
        method="lhs",
        seed=seed,
    )


def _assert_same(a: mc.MonteCarloResult, b: mc.MonteCarloResult):
    assert a.n == b.n
    for k in mc.METRICS:
        np.testing.assert_array_equal(a.metrics[k], b.metrics[k], err_msg=k)


@pytest.fixture(scope="module")
def iso_samples():
    return _samples()


@pytest.fixture(scope="module")
def reference(iso_samples):
    return mc.monte_carlo(
        SEED_K, iso_samples, road=mc.ISO8608("C"), t_end=T_END, seed=11, chunk_size=24, threads=1, progress=False
    )


# ------------------------------------------------------------------ determinism


def test_identical_across_threads_and_chunkings(iso_samples, reference):
    for threads, chunk, lanes in [
        (2, 24, None),
        (2, 5, None),
        (None, 7, None),
        (1, 1, None),
        (2, 24, 1),
        (1, 9, 4),
        (2, 24, 32),
    ]:
        r = mc.monte_carlo(
            SEED_K,
            iso_samples,
            road=mc.ISO8608("C"),
            t_end=T_END,
            seed=11,
            chunk_size=chunk,
            threads=threads,
            lanes=lanes,
            progress=False,
        )
        _assert_same(reference, r)
    # a different batch seed gives different roads
    other = mc.monte_carlo(
        SEED_K, iso_samples, road=mc.ISO8608("C"), t_end=T_END, seed=12, chunk_size=24, progress=False
    )
    assert not np.array_equal(other.metrics["wk_rms"], reference.metrics["wk_rms"])


def test_single_run_iso_road_is_accepted(iso_samples, reference):
    """roads.Iso8608 (a single-run road) gives its class, speed, cut-off and seed to the batch."""
    r = mc.monte_carlo(
        SEED_K,
        iso_samples,
        road=roads.iso8608("C", 20.0, seed=11, run_index=99),
        t_end=T_END,
        chunk_size=24,
        progress=False,
    )
    _assert_same(reference, r)


def test_run_index_is_global_not_chunk_local(iso_samples, reference):
    """Rows 10.. alone (as their own table) would use run indices 0..; inside the
    full table they use 10..: the full-table result must match the per-row seeds."""
    r = reference
    i = 13
    road = mc.ISO8608(str(r.inputs["road_class"][i]), float(r.inputs["speed"][i]))
    n = round(T_END / 1e-4)
    single = sp.simulate(
        sp.QuarterCar(ms=float(r.inputs["ms"][i]), mu=float(r.inputs["mu"][i])),
        sp.HydraulicActuator(tau=float(r.inputs["tau"][i])),
        MasterSlave(SEED_K),
        roads.iso8608(road.road_class, road.speed, seed=11, run_index=i),
        t_end=T_END,
        delay=float(r.inputs["delay"][i]),
    )
    assert single.metrics.wk_rms == r.metrics["wk_rms"][i]
    shifted = (
        single.metrics.wk_rms
        != sp.simulate(
            sp.QuarterCar(ms=float(r.inputs["ms"][i]), mu=float(r.inputs["mu"][i])),
            sp.HydraulicActuator(tau=float(r.inputs["tau"][i])),
            MasterSlave(SEED_K),
            road.profile(n, 1e-4, seed=11, run_index=0),
            t_end=T_END,
            delay=float(r.inputs["delay"][i]),
        ).metrics.wk_rms
    )
    assert shifted


# ------------------------------------------------------- batch row == simulate()


def _single(ctrl, road, row, t_end=T_END, dt=1e-4):
    car = sp.QuarterCar(ms=row["ms"], mu=row["mu"])
    act = sp.HydraulicActuator(tau=row["tau"])
    return sp.simulate(car, act, ctrl, road, t_end=t_end, dt=dt, delay=row.get("delay", 0.0)).metrics.as_dict()


@pytest.mark.parametrize(
    "which", ["iso_master_slave", "bump_master_slave", "bump_passive", "iso_closed_valve", "sine_master_slave"]
)
def test_batch_row_equals_single_simulate(which):
    dt, n = 1e-4, round(T_END / 1e-4)
    rows = [
        dict(ms=850.0, mu=100.0, tau=0.03, delay=0.002),
        dict(ms=1100.0, mu=130.0, tau=0.04, delay=0.0),
        dict(ms=973.0, mu=114.0, tau=1 / 30, delay=0.005),
    ]
    cols = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    ms_ctrl = MasterSlave(SEED_K, h1=150.0, gamma_tau=0.02)
    road_kind, ctrl_kind = which.split("_", 1)
    ctrl = {"master_slave": ms_ctrl, "passive": Passive(), "closed_valve": ValveCommand(0.0)}[ctrl_kind]
    if ctrl_kind != "master_slave":
        cols.pop("delay")
        for r in rows:
            r["delay"] = 0.0
    road = {"iso": mc.ISO8608("D", 25.0), "bump": roads.bump(0.05, 6.0), "sine": roads.sine(0.01, 2.0, 0.3)}[road_kind]
    res = mc.monte_carlo(ctrl, cols, road=road, t_end=T_END, dt=dt, seed=5, chunk_size=2, progress=False)
    for i, row in enumerate(rows):
        r = road.profile(n, dt, 5, i) if road_kind == "iso" else road
        expect = _single(ctrl, r, row)
        got = {k: res.metrics[k][i].item() for k in mc.METRICS}
        for k in mc.METRICS:
            e, g = expect[k], got[k]
            assert (e == g) or (math.isnan(e) and math.isnan(g)), (which, i, k, e, g)


def test_profile_road_equals_single_run():
    dt, n = 1e-4, 2000
    h = 0.02 * np.sin(np.arange(n + 1) * dt * 2 * np.pi * 3.0) ** 2
    prof = roads.profile(h, dt)
    cols = {"ms": np.array([900.0, 1000.0]), "delay": np.array([0.0, 0.003])}
    res = mc.monte_carlo(SEED_K, cols, road=prof, t_end=n * dt, dt=dt, progress=False)
    for i in range(2):
        m = sp.simulate(
            sp.QuarterCar(ms=cols["ms"][i]),
            sp.HydraulicActuator(),
            MasterSlave(SEED_K),
            prof,
            t_end=n * dt,
            dt=dt,
            delay=cols["delay"][i],
        ).metrics
        assert m.peak_acc == res.metrics["peak_acc"][i] and m.wk_rms == res.metrics["wk_rms"][i]


# ------------------------------------------------------------ chunk directories


def test_resume_after_interruption_equals_uninterrupted(tmp_path, iso_samples, reference, monkeypatch):
    out = tmp_path / "mc"
    kw = dict(road=mc.ISO8608("C"), t_end=T_END, seed=11, chunk_size=5, progress=False)
    real = mc.run_chunk
    calls = []

    def flaky(task):
        if len(calls) == 2:
            raise KeyboardInterrupt  # Ctrl-C while the third chunk runs
        calls.append(task["start"])
        return real(task)

    monkeypatch.setattr(mc.engine, "run_chunk", flaky)
    with pytest.raises(KeyboardInterrupt):
        mc.monte_carlo(SEED_K, iso_samples, out=out, **kw)
    kept = sorted(p.name for p in out.glob("chunk_*.npz"))
    assert kept == ["chunk_000000.npz", "chunk_000001.npz"]
    assert not list(out.glob(".tmp-*"))

    calls2 = []

    def counting(task):
        calls2.append(task["start"])
        return real(task)

    monkeypatch.setattr(mc.engine, "run_chunk", counting)
    r = mc.monte_carlo(SEED_K, iso_samples, out=out, resume=True, **kw)
    assert calls2 == [10, 15, 20]  # only the missing chunks
    _assert_same(reference, r)
    _assert_same(reference, mc.load(out))
    # resuming a complete directory computes nothing
    calls2.clear()
    _assert_same(reference, mc.monte_carlo(SEED_K, iso_samples, out=out, resume=True, **kw))
    assert calls2 == []
    man = json.loads((out / "manifest.json").read_text())
    assert (
        man["n"] == 24 and man["chunk_size"] == 5 and man["version"] == sp.__version__ and len(man["config_hash"]) == 64
    )


def test_corrupt_or_mismatched_directory_is_an_error(tmp_path):
    out = tmp_path / "mc"
    cols = {"ms": np.linspace(800, 1100, 6)}
    kw = dict(t_end=0.05, chunk_size=2, progress=False)
    mc.monte_carlo(SEED_K, cols, out=out, **kw)
    snapshot = {p.name: p.read_bytes() for p in out.iterdir()}

    with pytest.raises(ValueError, match="already holds this Monte-Carlo run: resume it"):
        mc.monte_carlo(SEED_K, cols, out=out, **kw)
    # another run in the directory: the advice is another directory, never --resume (issue 23)
    with pytest.raises(ValueError, match=r"another run \(n 6 there, 8 here\): choose another directory") as e:
        mc.monte_carlo(SEED_K, {"ms": np.linspace(800, 1100, 8)}, out=out, **kw)
    assert "resume it" not in str(e.value)
    with pytest.raises(ValueError, match="another run"):
        mc.monte_carlo(SEED_K, cols, out=out, resume=True, **dict(kw, t_end=0.06))
    with pytest.raises(ValueError, match="another run"):
        mc.monte_carlo(SEED_K, cols, out=out, resume=True, **dict(kw, chunk_size=3))
    with pytest.raises(ValueError, match="another run"):
        mc.monte_carlo(SEED_K * 1.01, cols, out=out, resume=True, **kw)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == snapshot  # never overwritten

    (out / "chunk_000001.npz").write_bytes(b"not a zip file")
    with pytest.raises(ValueError, match="corrupt"):
        mc.monte_carlo(SEED_K, cols, out=out, resume=True, **kw)
    with pytest.raises(ValueError, match="corrupt"):
        mc.load(out)
    assert (out / "chunk_000001.npz").read_bytes() == b"not a zip file"

    (out / "manifest.json").write_text("{ truncated")
    with pytest.raises(ValueError, match="manifest.json is corrupt"):
        mc.monte_carlo(SEED_K, cols, out=out, resume=True, **kw)

    other = tmp_path / "other"
    other.mkdir()
    (other / "data.txt").write_text("precious")
    with pytest.raises(ValueError, match="no manifest"):
        mc.monte_carlo(SEED_K, cols, out=other, **kw)
    assert (other / "data.txt").read_text() == "precious"


# ------------------------------------------------------------------- executors


def test_thread_pool_executor_equals_local(iso_samples, reference):
    with ThreadPoolExecutor(max_workers=2) as ex:
        r = mc.monte_carlo(
            SEED_K,
            iso_samples,
            road=mc.ISO8608("C"),
            t_end=T_END,
            seed=11,
            chunk_size=5,
            executor=ex,
            threads=1,
            progress=False,
        )
    _assert_same(reference, r)


def test_process_pool_executor_equals_local(capsys):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    s = mc.mass_box(12, seed=1)
    kw = dict(road="iso8608:C", t_end=0.05, chunk_size=5)
    local = mc.monte_carlo(SEED_K, s, progress=True, **kw)  # with the tqdm bar
    with ProcessPoolExecutor(2, mp_context=multiprocessing.get_context("spawn")) as ex:
        _assert_same(local, mc.monte_carlo(SEED_K, s, executor=ex, progress=False, **kw))


def test_dask_local_cluster_equals_local(iso_samples, reference, tmp_path):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cl,
        distributed.Client(cl) as client,
    ):
        r = mc.monte_carlo(
            SEED_K,
            iso_samples,
            road=mc.ISO8608("C"),
            t_end=T_END,
            seed=11,
            chunk_size=6,
            executor=client,
            out=tmp_path / "d",
            progress=False,
        )
    _assert_same(reference, r)
    _assert_same(reference, mc.load(tmp_path / "d"))


def test_bad_executor():
    with pytest.raises(ValueError, match="executor"):
        mc.monte_carlo(SEED_K, 2, t_end=0.01, executor=object(), progress=False)


# --------------------------------------------------------------------- summary


def _fake(values, diverged=()):
    n = len(values)
    m = {k: np.zeros(n) for k in mc.METRICS}
    m["max_deflection_ratio"] = np.asarray(values, float)
    m["diverged_at"] = np.full(n, np.nan)
    for i in diverged:
        m["diverged_at"][i] = 0.1 * (i + 1)
    inputs = {"ms": np.arange(n, dtype=float) + 900.0}
    return mc.MonteCarloResult(inputs=inputs, metrics=m, config={})


def test_summary_binomial_intervals():
    r = _fake([0.5] * 7 + [1.2, 1.5, 1.1])  # 3 of 10 violate the deflection constraint
    s = r.summary(level=0.95)
    c = s.constraints["deflection ratio > 1"]
    assert c["violations"] == 3 and c["probability"] == 0.3
    # Clopper-Pearson 3/10 at 95 %: Beta(0.025; 3, 8), Beta(0.975; 4, 7)
    assert c["ci"] == pytest.approx((0.066739, 0.652453), abs=1e-6)
    assert [w["index"] for w in c["worst"]] == [8, 7, 9]
    assert c["worst"][0]["ms"] == 908.0 and c["worst"][0]["value"] == 1.5
    w = r.summary(method="wilson").constraints["deflection ratio > 1"]["ci"]
    assert w == pytest.approx((0.107791, 0.603222), abs=1e-6)
    z = s.constraints["tire-load ratio > 1"]
    assert z["violations"] == 0 and z["ci"][0] == 0.0 and z["ci"][1] == pytest.approx(1 - 0.025**0.1, abs=1e-9)
    assert mc.clopper_pearson_interval(10, 10)[1] == 1.0
    assert "deflection ratio > 1" in str(s)


def test_divergence_counts_as_violation_everywhere():
    r = _fake([0.5, 0.5, 0.5, 0.5], diverged=[2])
    s = r.summary()
    assert s.constraints["diverged"]["violations"] == 1
    assert s.constraints["diverged"]["worst"][0]["index"] == 2
    assert all(c["violations"] == 1 for c in s.constraints.values())


def test_real_divergence_is_recorded():
    r = mc.monte_carlo(np.full(5, 1e9), {"ms": np.array([900.0, 1000.0])}, t_end=0.05, progress=False)
    assert r.diverged.all() and np.all(r.metrics["diverged_at"] <= 0.05)
    assert r.summary().constraints["diverged"]["probability"] == 1.0


def test_to_pandas_and_plot(reference):
    pd = pytest.importorskip("pandas")
    df = reference.to_pandas()
    assert isinstance(df, pd.DataFrame) and len(df) == reference.n
    assert {"ms", "delay", "road_class", "wk_rms", "diverged"} <= set(df.columns)
    import matplotlib

    matplotlib.use("Agg")
    fig = reference.plot(against=["ms", "delay"])
    assert len(fig.axes) == 12


# -------------------------------------------------------------------- samplers


def test_samplers():
    box = mc.mass_box(64, seed=1)
    assert np.all(np.abs(box["ms"] - 973) <= 195) and np.all(np.abs(box["mu"] - 114) <= 25)
    for method in ("random", "lhs", "sobol"):
        s = mc.sample(
            32,
            {
                "ms": mc.Uniform(800, 1000),
                "tau": mc.Normal(1 / 30, 0.003, 0.02, 0.05),
                "delay": mc.Choice([0.0, 0.002]),
                "mu": 120.0,
            },
            method=method,
            seed=2,
        )
        assert s["ms"].shape == (32,) and np.all((s["ms"] >= 800) & (s["ms"] <= 1000))
        assert np.all((s["tau"] >= 0.02) & (s["tau"] <= 0.05)) and set(s["delay"]) <= {0.0, 0.002}
        assert np.all(s["mu"] == 120.0)
    lhs = mc.sample(10, {"ms": mc.Uniform(0, 10)}, method="lhs", seed=0)["ms"]
    assert sorted(np.floor(lhs).astype(int)) == list(range(10))  # one point per stratum
    pd = pytest.importorskip("pandas")
    t = mc.table(pd.DataFrame({"ms": [900.0, 950.0], "delay": [0.0, 0.001]}))
    assert set(t) == {"ms", "delay"}
    r = mc.monte_carlo(SEED_K, 3, t_end=0.01, progress=False)  # an int: the seed's mass box
    assert r.n == 3 and np.all(np.abs(r.inputs["ms"] - 973) <= 195)


# ------------------------------------------------------------------- bad input


@pytest.mark.parametrize(
    "cols, road, match",
    [
        ({"ms": [900.0, -1.0]}, "bump", "row 1: ms"),
        ({"mu": [0.0]}, "bump", "row 0: mu"),
        ({"delay": [0.0, 0.00015]}, "bump", "row 1: delay"),
        ({"ms": [900.0]}, "iso8608:Z", "road class"),
        ({"road_class": ["C", "Q"]}, mc.ISO8608("C"), "row 1: road_class"),
        ({"road_class": ["C"]}, "bump", "needs an ISO 8608 road"),
        ({"bogus": [1.0]}, "bump", "unknown sample parameter"),
        ({"tau_hat0": [0.5]}, "bump", "row 0: tau_hat0"),
        ({"ms": [900.0, 950.0], "mu": [100.0]}, "bump", "one length"),
    ],
)
def test_bad_input_raises_before_anything_runs(cols, road, match, monkeypatch):
    def boom(task):
        raise AssertionError("ran")

    monkeypatch.setattr(mc, "run_chunk", boom)
    with pytest.raises(ValueError, match=match):
        mc.monte_carlo(SEED_K, {k: np.asarray(v) for k, v in cols.items()}, road=road, t_end=0.01, progress=False)


def test_bad_scalars():
    with pytest.raises(ValueError, match="t_end"):
        mc.monte_carlo(SEED_K, 2, t_end=0.00015, progress=False)
    with pytest.raises(ValueError, match="delay"):
        mc.monte_carlo(SEED_K, 2, t_end=0.01, delay=-1.0, progress=False)
    with pytest.raises(ValueError, match="closed valve"):
        mc.monte_carlo(ValveCommand(0.1), 2, t_end=0.01, progress=False)
    with pytest.raises(ValueError, match="smaller than"):
        mc.mass_box(4, sp.Uncertainty(ms=2000.0))


# ------------------------------------------------------------------------- CLI


def test_cli_montecarlo(tmp_path, capsys):
    from suspension.cli import main

    out = tmp_path / "cli"
    argv = [
        "montecarlo",
        "--n",
        "6",
        "--t-end",
        "0.05",
        "--road",
        "iso8608:C",
        "--speed",
        "20",
        "--delay",
        "0.002",
        "--chunk-size",
        "4",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(argv) == 0
    first = capsys.readouterr().out
    assert "deflection ratio > 1" in first and (out / "manifest.json").exists()
    assert main(argv) == 2  # an existing directory without --resume
    assert "already holds" in capsys.readouterr().err
    assert main(argv + ["--resume"]) == 0
    assert capsys.readouterr().out == first
    assert main(["montecarlo", "--n", "2", "--delay", "0.00015", "--quiet"]) == 2


# -------------------------------------------------------------------- examples


@pytest.mark.parametrize("script", ["robustness_sweep.py", "ride_comfort_iso8608.py"])
def test_examples_run_small(script, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / script),
            "--n",
            "8",
            "--t-end",
            "0.1",
            "--plot",
            str(tmp_path / "fig.png"),
        ],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    assert p.stdout.strip() and (tmp_path / "fig.png").exists()


def test_killed_process_keeps_chunks_and_resume_is_identical(tmp_path):
    """A real SIGKILL in the middle of a run (no Python handler can run): every
    chunk written before it survives intact, and resume=True gives the same
    numbers as an uninterrupted run (reference: the same call without ``out``)."""
    import signal
    import time

    out = tmp_path / "mc"
    n, chunk = 200, 2
    code = (
        "import suspension as sp\n"
        "from suspension import montecarlo as mc\n"
        f"mc.monte_carlo(sp.SEED_K, {n}, road=mc.ISO8608('C'), t_end=3.0, seed=5, chunk_size={chunk},\n"
        f"               threads=1, progress=False, out={str(out)!r})\n"
    )
    p = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.monotonic() + 60
        while len(list(out.glob("chunk_*.npz"))) < 2:
            assert p.poll() is None, "the run ended before it could be killed"
            assert time.monotonic() < deadline, "no chunk written within 60 s"
            time.sleep(0.02)
        p.send_signal(signal.SIGKILL)
        p.wait(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == -signal.SIGKILL
    (out / ".tmp-killed-midwrite.part").write_bytes(b"PK\x03")  # as a kill during a write leaves
    kept = sorted(out.glob("chunk_*.npz"))
    assert 2 <= len(kept) < n // chunk, len(kept)
    kw = dict(road=mc.ISO8608("C"), t_end=3.0, seed=5, chunk_size=chunk, threads=1, progress=False)
    resumed = mc.monte_carlo(SEED_K, n, out=out, resume=True, **kw)
    _assert_same(mc.monte_carlo(SEED_K, n, **kw), resumed)
    assert not list(out.glob(".tmp-*"))


def test_absurdly_long_runs_are_refused_before_anything_runs():
    # Roads are streamed (memory per run in flight O(delay + lanes)), so only the step guard remains:
    # 1e11 steps per run is refused at once, naming t_end.
    with pytest.raises(ValueError, match="t_end"):
        mc.monte_carlo(SEED_K, 2, road=roads.iso8608("C"), t_end=1e7, progress=False)
