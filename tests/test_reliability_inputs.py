"""Reliability, second pass (issue 24): a lost scheduler, hostile files, unchecked arguments, a rig that
accepts what it should refuse (docs/reliability.md).

Each case failed before: it raised the wrong exception, converted what it should refuse, or did
its work before refusing.
"""

from __future__ import annotations

import json
import sys
import time
import types
from concurrent.futures import CancelledError
from pathlib import Path

import numpy as np
import pytest

import suspension as s
from suspension import montecarlo as mc
from suspension import roads
from suspension.analysis import RoadSpectrum
from suspension.errors import ExecutorLostError
from suspension.rig import RigController, load_rig
from suspension.sensors import SIGNAL_RANGE, Sensors
from suspension.serialize import MAX_FILE_BYTES, checksum
from suspension.tuning import BumpCheck, RoadCheck, tradeoff, tune
from test_reliability import CMD, error_line, run

K_SEED = np.asarray(s.SEED_K, float)  # not stable sampled at 5 ms (tests/test_rig.py uses 2 ms)
K_COMFORT = np.array([-6.12830952, 36.55792737, 5.74466019, -9.2557452, -1.12627833])  # tests/test_rig.py


@pytest.fixture(scope="module")
def design_file(tmp_path_factory):
    d = s.design_master(delay=0.002, method="wirtinger")
    path = tmp_path_factory.mktemp("design") / "d.json"
    d.save(path)
    return path


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("rig") / "rig.json"
    RigController.from_design(K_COMFORT, Sensors(), 0.005).save(path)
    return path


def _resealed(path: Path, key: str, edit, out: Path) -> Path:
    """The file with its content edited by ``edit`` and its checksum recomputed (a deliberate edit)."""
    env = json.loads(path.read_text())
    edit(env[key])
    env["sha256"] = checksum(env[key])
    out.write_text(json.dumps(env))
    return out


# ---------------------------------------------------------------- files
def test_dev_zero_is_refused_by_its_size_before_it_is_read(tmp_path):
    t0 = time.perf_counter()
    for load in (s.load_design, load_rig):
        with pytest.raises(ValueError, match=r"'/dev/zero' is larger than the 16777216 byte cap"):
            load("/dev/zero")
    assert time.perf_counter() - t0 < 5
    big = tmp_path / "big.json"
    with open(big, "wb") as f:
        f.truncate(MAX_FILE_BYTES + 1)  # sparse: refused by its size, not read
    with pytest.raises(ValueError, match=r"has 16777217 bytes"):
        s.load_design(big)
    for args in (["simulate", "--design", "/dev/zero"], ["simulate", "--config", "/dev/zero"]):
        rc, _, err = run(args, tmp_path, timeout=60)
        assert rc == 2 and "/dev/zero" in error_line(err) and "cap" in err, err


def test_deeply_nested_json_is_a_value_error_not_a_recursion_error(tmp_path):
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100000)
    for load in (s.load_design, load_rig):
        with pytest.raises(ValueError, match=r"deep.json.* is nested too deeply"):
            load(deep)
    nested = tmp_path / "nested.json"
    nested.write_text("[" * 200 + "]" * 200)  # valid JSON, deeper than MAX_JSON_DEPTH
    with pytest.raises(ValueError, match="nested too deeply"):
        s.load_design(nested)
    rc, _, err = run(["simulate", "--design", "deep.json"], tmp_path, timeout=60)
    assert rc == 2 and "nested too deeply" in error_line(err), err


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity", "1e999"])
def test_non_finite_numbers_are_refused_naming_the_file(design_file, rig_file, tmp_path, literal):
    for src, key, load in ((design_file, "design", s.load_design), (rig_file, "rig", load_rig)):
        text = Path(src).read_text()
        env = json.loads(text)
        first = env[key]["K"][0]
        bad = tmp_path / f"bad_{key}.json"
        bad.write_text(text.replace(repr(first), literal, 1))
        assert literal in bad.read_text()
        with pytest.raises(ValueError, match=rf"bad_{key}.json.*{literal.lstrip('-')}"):
            load(bad)


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda c: c.update(spec=None), r"spec must be an object, got None"),
        (lambda c: c["verification"].update(roots=[[1.0]]), r"verification.roots\[0\] must be a list of 2 numbers"),
        (lambda c: c["verification"].update(roots=[]), r"points, roots and hinf must have one entry per point"),
        (lambda c: c.update(K=[str(k) for k in c["K"]]), r"K\[0\] must be a number, got '"),
        (lambda c: c.update(K=[True] * 5), r"K\[0\] must be a number, got True"),
        (lambda c: c.update(K=[[k] for k in c["K"]]), r"K\[0\] must be a number, got \["),
        (lambda c: c.update(K=c["K"][:4]), r"K must be a list of 5 numbers"),
        (lambda c: c.update(gamma="1"), r"gamma must be a number, got '1'"),
        (lambda c: c.update(certificate=1), r"certificate must be true or false, got 1"),
        (lambda c: c.pop("method"), r"lacks the field 'method'"),
    ],
)
def test_the_design_files_schema_is_checked(design_file, tmp_path, edit, match):
    bad = _resealed(Path(design_file), "design", edit, tmp_path / "edited.json")
    with pytest.raises(ValueError, match=r"design file '.*edited.json'.*" + match):
        s.load_design(bad, verify=False)


@pytest.mark.parametrize(
    "edit",
    [
        lambda c: c["estimator"].update(L=(np.asarray(c["estimator"]["L"]) * 1e6).tolist()),
        lambda c: c["estimator"].update(Ad=(10 * np.eye(5)).tolist()),
    ],
    ids=["L_1e6", "Ad_10I"],
)
def test_a_loaded_rig_is_verified_again(rig_file, tmp_path, edit):
    assert load_rig(rig_file).delay_samples == 5  # the file as written passes
    bad = _resealed(Path(rig_file), "rig", edit, tmp_path / "edited.json")
    with pytest.raises(ValueError, match=r"edited.json.*sampled loop at the nominal masses is not stable"):
        load_rig(bad)


def test_a_rig_files_matrices_must_be_real_numbers(rig_file, tmp_path):
    bad = _resealed(Path(rig_file), "rig", lambda c: c.update(K=[True] * 5), tmp_path / "bools.json")
    with pytest.raises(ValueError, match=r"bools.json.*RigController.K must be an array of real numbers"):
        load_rig(bad)


def test_a_rig_whose_loop_is_unstable_is_not_written(tmp_path):
    c = RigController.from_design(K_SEED, Sensors(), 0.005)  # the seed's gain is not stable sampled at 5 ms
    with pytest.raises(ValueError, match=r"RigController.to_json: its sampled loop .* not stable .*1.059"):
        c.save(tmp_path / "rig.json")
    assert not (tmp_path / "rig.json").exists()


# ---------------------------------------------------------------- the rig controller
@pytest.mark.parametrize(
    "y, match",
    [
        (b"abcd", r"y must be a sequence of 4 numbers"),
        ("abcd", r"y must be a sequence of 4 numbers"),
        ([True, False, True, False], r"y\[0\] must be a real number, got True"),
        (np.array([True] * 4), r"y\[0\] must be a real number, got True"),
        ({"deflection": "1", "body_acc": 0.0, "wheel_acc": 0.0, "pressure": 0.0}, r"y\['deflection'\].*'1'"),
        ([1.7e308] * 4, r"y\[0\] = 1.7e\+308 m is outside the physical range of 'deflection'"),
        ([0.0, 0.0, 0.0, 2e9], r"y\[3\] = 2000000000.0 Pa is outside the physical range of 'pressure'"),
    ],
)
def test_the_rig_refuses_what_is_not_a_measurement_and_keeps_its_state(y, match):
    c = RigController.from_design(K_COMFORT)
    ref = RigController.from_design(K_COMFORT)
    ys = [[1e-3, 0.1, -0.2, 1e5], [2e-3, 0.0, 0.3, -1e5]]
    assert c.step(ys[0]) == ref.step(ys[0])
    with pytest.raises(ValueError, match=match):
        c.step(y)
    assert c.step(ys[1]) == ref.step(ys[1])  # unchanged: no reset() needed
    assert c.step([SIGNAL_RANGE[k] for k in c.sensors.signals]) == ref.step(
        np.array([SIGNAL_RANGE[k] for k in c.sensors.signals])
    )  # the range's ends are in it


def test_a_rig_step_stays_fast():
    c = RigController.from_design(K_COMFORT)
    y = [0.0, 0.0, 0.0, 0.0]  # about 1 us a step with the checks, 0.2 us without (numbers do not matter)
    n = 20000
    best = min(_timed(c, y, n) for _ in range(3))
    assert best < 20e-6, f"{best * 1e6:.1f} us per step"


def _timed(c, y, n):
    t0 = time.perf_counter()
    for _ in range(n):
        c.step(y)
    return (time.perf_counter() - t0) / n


# ---------------------------------------------------------------- tune and tradeoff arguments
@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(delay=True), r"delay must be a real number \[s\], got True"),
        (dict(grid=-3), r"grid must be 0 \(the vertices of the mass box only\) or an integer >= 2 .*got -3"),
        (dict(grid=1), r"grid must be 0 .* or an integer >= 2 .*got 1"),
        (dict(grid=2.5), r"grid must be 0 .* or an integer >= 2 .*got 2.5"),
        (dict(panels=0), r"panels must be an integer >= 1 .*got 0"),
        (dict(rounds=0), r"rounds must be an integer >= 1 .*got 0"),
        (dict(maxiter=0), r"maxiter must be an integer >= 1 .*got 0"),
        (dict(perturb=-1), r"perturb must be an integer >= 0 .*got -1"),
        (dict(verify_grid=-1), r"verify_grid must be 0 .* or an integer >= 2 .*got -1"),
        (dict(candidates=0), r"candidates must be an integer >= 1 .*got 0"),
        (dict(max_evals=0), r"max_evals must be an integer >= 1 .*got 0"),
        (dict(starts="garbage"), r"starts must be None, a dict .*got str 'garbage'"),
        (dict(starts=5), r"starts must be None, a dict .*got int 5"),
        (dict(starts=[[1.0, 2.0]]), r"starts: start 'start 0' must be 5 finite gains"),
        (dict(car="car"), r"car must be a QuarterCar, got 'car'"),
        (dict(restore=1), r"restore must be True or False, got 1"),
        (dict(grid=10**6), r"grid=1000000 .* needs about .* GiB, more than the tuner's memory budget of 2 GiB"),
    ],
)
def test_tune_and_tradeoff_refuse_bad_arguments_before_any_work(kw, match):
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=match):
        tune(**kw)
    with pytest.raises(ValueError, match=match):
        tradeoff([1.0], **kw)
    assert time.perf_counter() - t0 < 2  # no design, no LMI solve


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(values=[]), r"at least one value"),
        (dict(values=[0.0]), r"values\[0\] must be finite and > 0"),
        (dict(values=[True]), r"values\[0\] must be a number > 0"),
        (dict(sweep="nope"), r"sweep must be one of"),
        (dict(passive_cs=[-1.0]), r"passive_cs\[0\] must be finite and > 0"),
        (dict(lmi_methods="wirtinger"), r"lmi_methods must be a sequence of design methods"),
        (dict(comfort="yes"), r"comfort must be True, False or a MasterDesign"),
        (dict(nonsense=1), r"tradeoff: tune got an unexpected keyword argument 'nonsense'"),
    ],
)
def test_tradeoff_checks_its_own_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        tradeoff(**{"values": [1.0], **kw})


def test_a_run_longer_than_the_step_limit_is_refused_at_once():
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match=r"RoadCheck: .*t_end"):
        RoadCheck("C", 20.0, 2, 1e9)
    with pytest.raises(ValueError, match=r"BumpCheck: .*t_end"):
        BumpCheck(0.9, t_end=1e9)
    assert time.perf_counter() - t0 < 1


def test_ctrl_c_in_tune_and_tradeoff_says_what_it_means(monkeypatch):
    from suspension.tuning import family, tuner

    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(tuner, "_tune", interrupted)
    with pytest.raises(KeyboardInterrupt, match=r"^tune stopped before it had a design") as e:
        tune()
    assert "chunks" not in str(e.value)
    monkeypatch.setattr(family, "lmi_starts", interrupted)
    with pytest.raises(KeyboardInterrupt, match=r"^tradeoff stopped after 0 of its 2 members were tuned") as e:
        tradeoff([1.0, 2.0])
    assert "chunks" not in str(e.value)


def test_tradeoff_cli_checks_its_options_before_any_work(tmp_path):
    t0 = time.perf_counter()
    rc, _, err = run(["tradeoff", "--t-end", "1e9", "--out", "o"], tmp_path, timeout=60)
    assert rc == 2 and "--t-end 1e+09 s" in error_line(err), err
    rc, _, err = run(["tradeoff", "--grid", "100000", "--out", "o"], tmp_path, timeout=60)
    assert rc == 2 and "--grid 100000 needs about" in error_line(err) and "GiB" in err, err
    for g in ("-3", "1", "x"):
        rc, _, err = run(["tradeoff", "--grid", g, "--out", "o"], tmp_path, timeout=60)
        assert rc == 2 and "--grid" in err and "0 (the vertices only) or an integer >= 2" in err, err
    assert time.perf_counter() - t0 < 30


def test_tradeoff_cli_messages_name_cli_options(tmp_path):
    rc, _, err = run(["tradeoff", "--delay", "1", "--out", "o"], tmp_path, timeout=300)
    line = error_line(err)
    assert rc == 2 and "--delay 1 s" in line and "starts=" not in err, err


# ---------------------------------------------------------------- the sensing API
def test_from_design_takes_an_iso_road_or_its_spectrum():
    a = RigController.from_design(K_COMFORT, Sensors(), 0.005, road=roads.Iso8608("D", 20.0))
    b = RigController.from_design(K_COMFORT, Sensors(), 0.005, road=RoadSpectrum("D", 20.0))
    np.testing.assert_array_equal(a.L, b.L)
    assert not np.array_equal(a.L, RigController.from_design(K_COMFORT, Sensors(), 0.005).L)  # ISO C by default
    with pytest.raises(ValueError, match=r"road must be an analysis.RoadSpectrum or a roads.Iso8608.*got str"):
        RigController.from_design(K_COMFORT, Sensors(), 0.005, road="iso8608:D")


# ---------------------------------------------------------------- small
def test_a_rate_whose_period_is_not_whole_steps_says_so(tmp_path):
    with pytest.raises(ValueError, match=r"rate = 1000000000.0 Hz: its period 1e-09 s is not a whole number of dt"):
        Sensors(rate=1e9).steps_per_sample(1e-4)
    rc, _, err = run(["simulate", "--sensors", "deflection,body_acc", "--rate", "1e9", "--t-end", "0.1"], tmp_path)
    assert rc == 2 and "is not a whole number of" in error_line(err), err


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(noise=[1e300] * 4), r"Sensors.noise\['deflection'\] = 1e\+300 m is beyond the signal's range"),
        (dict(noise=1e300), r"Sensors.noise must be None, a mapping by signal or a sequence, got 1e\+300"),
        (dict(noise={"pressure": 1e10}), r"Sensors.noise\['pressure'\] = 10000000000.0 Pa is beyond"),
        (dict(bias={"body_acc": -1e4}), r"Sensors.bias\['body_acc'\] = -10000.0 m/s"),
    ],
)
def test_sensors_out_of_range_are_refused_at_construction(kw, match):
    with pytest.raises(ValueError, match=match):
        Sensors(**kw)


# ---------------------------------------------------------------- Dask
@pytest.mark.parametrize("address", ["", " ", "tcp://127.0.0.1:99999", "tcp://host", "garbage", "http://h:80"])
def test_a_malformed_dask_address_is_refused_at_once(tmp_path, address):
    t0 = time.perf_counter()
    rc, _, err = run(["montecarlo", "--n", "4", "--t-end", "0.1", "--dask", address], tmp_path, timeout=60)
    assert rc == 2 and "is not a scheduler address" in error_line(err), err
    assert time.perf_counter() - t0 < 20


def test_the_dask_timeout_is_an_option(tmp_path):
    rc, _, err = run(["montecarlo", "--help"], tmp_path)
    assert rc == 0
    rc, _, err = run(["montecarlo", "--n", "4", "--dask", "tcp://127.0.0.1:8786", "--dask-timeout", "0"], tmp_path)
    assert rc == 2 and "--dask-timeout" in err, err
    from suspension.cli.montecarlo import DASK_TIMEOUT

    assert DASK_TIMEOUT == 10.0


class _Future:
    def __init__(self, fn, arg, lost):
        self.fn, self.arg, self.lost = fn, arg, lost

    def result(self):
        if self.lost:
            raise FutureCancelledError("scheduler-connection-lost.")
        return self.fn(self.arg)


class FutureCancelledError(CancelledError):
    """What distributed raises for the futures of a lost scheduler."""


def _fake_distributed(monkeypatch, lose_after):
    """A ``distributed`` module whose Client loses its scheduler after ``lose_after`` chunks."""
    mod = types.ModuleType("distributed")

    class Client:
        def __init__(self):
            self.n = 0

        def submit(self, fn, arg, pure=True):
            self.n += 1
            return _Future(fn, arg, self.n > lose_after)

        def gather(self, futs):
            return [f.result() for f in futs]

    Client.__module__ = "distributed.client"
    mod.Client = Client
    mod.as_completed = lambda futs: iter(futs)
    monkeypatch.setitem(sys.modules, "distributed", mod)
    return Client()


def test_a_lost_scheduler_keeps_the_finished_chunks_and_says_how_to_resume(tmp_path, monkeypatch):
    client = _fake_distributed(monkeypatch, lose_after=2)
    out = tmp_path / "mc"
    kw = dict(t_end=0.1, chunk_size=2, progress=False, seed=3)
    with pytest.raises(ExecutorLostError, match=r"Dask scheduler was lost .*: 2 of 5 chunks finished; .*--resume") as e:
        mc.monte_carlo(K_COMFORT, 10, out=str(out), executor=client, **kw)
    assert "FutureCancelledError" in str(e.value)
    got = mc.monte_carlo(K_COMFORT, 10, out=str(out), resume=True, **kw)
    ref = mc.monte_carlo(K_COMFORT, 10, **kw)
    for k in mc.METRICS:
        np.testing.assert_array_equal(got.metrics[k], ref.metrics[k], err_msg=k)


def test_a_chunks_own_error_is_not_a_lost_scheduler(tmp_path, monkeypatch):
    client = _fake_distributed(monkeypatch, lose_after=99)
    from suspension.montecarlo import engine

    def boom(task):
        raise ZeroDivisionError("a bug in a chunk")

    monkeypatch.setattr(engine, "run_chunk", boom)
    with pytest.raises(ZeroDivisionError):
        mc.monte_carlo(K_COMFORT, 4, t_end=0.1, chunk_size=2, progress=False, executor=client)


_FAKE_DISTRIBUTED = """
from concurrent.futures import CancelledError


class FutureCancelledError(CancelledError):
    pass


class _Future:
    def __init__(self, fn, arg, lost):
        self.fn, self.arg, self.lost = fn, arg, lost

    def result(self):
        if self.lost:
            raise FutureCancelledError("scheduler-connection-lost.")
        return self.fn(self.arg)


class Client:
    def __init__(self, address, timeout=None):
        if address.endswith(":1"):
            raise OSError(f"Timed out trying to connect to {address} after {timeout} s")
        self.n = 0

    def submit(self, fn, arg, pure=True):
        self.n += 1
        return _Future(fn, arg, self.n > 1)

    def gather(self, futs):
        return [f.result() for f in futs]


def as_completed(futs):
    return iter(futs)
"""


def test_the_cli_on_an_unreachable_or_lost_scheduler_is_one_line(tmp_path):
    import os

    fake = tmp_path / "fake"
    fake.mkdir()
    (fake / "distributed.py").write_text(_FAKE_DISTRIBUTED)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(fake), os.environ.get("PYTHONPATH", "")]))
    base = ["montecarlo", "--n", "6", "--chunk-size", "2", "--t-end", "0.1", "--quiet"]
    rc, _, err = run(base + ["--dask", "tcp://127.0.0.1:1", "--dask-timeout", "0.5"], tmp_path, env=env)
    assert rc == 2, err
    assert "no Dask scheduler answered at --dask tcp://127.0.0.1:1 within --dask-timeout 0.5 s" in error_line(err)
    rc, _, err = run(base + ["--dask", "tcp://127.0.0.1:8786", "--out", "mc"], tmp_path, env=env)
    line = error_line(err)
    assert rc == 1 and "ExecutorLostError: the Dask scheduler was lost" in line, err
    assert "1 of 3 chunks finished" in line and "--resume" in line and "internal error" not in err
    rc, _, err = run(base + ["--out", "mc", "--resume"], tmp_path)
    assert rc == 0, err


def _free_port() -> int:
    import socket

    with socket.socket() as sk:
        sk.bind(("127.0.0.1", 0))
        return int(sk.getsockname()[1])


def test_a_real_scheduler_killed_mid_run_keeps_the_chunks_and_resume_is_bit_identical(tmp_path):
    # A real Dask scheduler and worker (distributed, a test extra), the scheduler killed with
    # SIGKILL while chunks are running, as in the issue; then --resume without Dask.
    import os
    import signal
    import subprocess

    pytest.importorskip("distributed")
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    sched = subprocess.Popen([*dask, "--host", "127.0.0.1", "--port", str(port), "--dashboard-address", ":0"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)  # fmt: skip
    worker = None
    try:
        worker = subprocess.Popen(
            [sys.executable, "-m", "distributed.cli.dask_worker", addr, "--nworkers", "1", "--nthreads", "1",
             "--dashboard-address", ":0"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        )  # fmt: skip
        base = ["montecarlo", "--n", "40", "--chunk-size", "1", "--t-end", "100", "--quiet"]
        cmd = [*CMD, *base, "--dask", addr, "--dask-timeout", "30", "--out", "mc"]
        client = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 120
        while len(list((tmp_path / "mc").glob("chunk_*.npz"))) < 3:
            assert client.poll() is None, client.communicate()
            assert time.monotonic() < deadline, "no chunk finished on the Dask worker"
            time.sleep(0.05)
        os.kill(sched.pid, signal.SIGKILL)
        _, err = client.communicate(timeout=120)
    finally:
        for p in (worker, sched):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait()
    kept = len(list((tmp_path / "mc").glob("chunk_*.npz")))
    line = error_line(err)
    assert client.returncode == 1 and "ExecutorLostError" in line and "internal error" not in err, err
    assert f"{kept} of 40 chunks finished" in line and "--resume" in line, line
    assert 3 <= kept < 40
    rc, _, err = run([*base, "--out", "mc", "--resume", "--csv", "resumed.csv"], tmp_path)
    assert rc in (0, 3), err  # 3: some run over a limit, which the summary says
    rc, _, err = run([*base, "--csv", "local.csv"], tmp_path)
    assert rc in (0, 3), err
    assert (tmp_path / "resumed.csv").read_bytes() == (tmp_path / "local.csv").read_bytes()
