"""The package's promises around the numbers (docs/reliability.md), each tried as a user would.

CLI cases run the console script in a subprocess and check the exit status and
that stderr is one line with no traceback; API cases check the exception type
and that the message names the parameter and its value.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import suspension as s
from suspension import montecarlo as mc

CMD = [sys.executable, "-m", "suspension"]


def run(args, cwd, timeout=180, env=None):
    p = subprocess.run(CMD + list(args), cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    return p.returncode, p.stdout, p.stderr


def no_traceback(err: str) -> None:
    assert "Traceback" not in err and 'File "' not in err, err


def error_line(err: str) -> str:
    """The one line of an error (stage lines and warnings aside)."""
    no_traceback(err)
    lines = [ln for ln in err.splitlines() if "error" in ln.lower() or "Error" in ln]
    assert len(lines) == 1, err
    return lines[0]


# ---------------------------------------------------------------- 1. no traceback, exit codes
@pytest.mark.parametrize("out", ["afile", "afile/sub", "/proc/foo"])
def test_unusable_results_directory_is_bad_input(tmp_path, out):
    (tmp_path / "afile").write_text("")
    rc, _, err = run(["montecarlo", "--n", "4", "--t-end", "0.1", "--out", out], tmp_path)
    assert rc == 2
    assert out in error_line(err)
    with pytest.raises(ValueError, match="directory"):
        mc.monte_carlo(s.SEED_K, 2, t_end=0.05, out=str(tmp_path / out), progress=False)


def test_outputs_and_optional_dependencies_are_checked_before_any_run(tmp_path):
    (tmp_path / "afile").write_text("")
    t0 = time.perf_counter()
    rc, _, err = run(["montecarlo", "--n", "4", "--t-end", "0.1", "--plot", "afile/x.png"], tmp_path)
    assert rc == 2 and "afile/x.png" in error_line(err) and "runs of" not in err
    # pandas made unimportable: --csv is refused up front, naming pandas and the extra
    code = textwrap.dedent("""
        import sys, importlib.abc
        class Block(importlib.abc.MetaPathFinder):
            def find_spec(self, name, path, target=None):
                if name == "pandas" or name.startswith("pandas."):
                    raise ImportError("blocked")
        sys.meta_path.insert(0, Block())
        import importlib.util
        importlib.util.find_spec = lambda name, *a: None if name == "pandas" else _orig(name, *a)
        from suspension.cli import main
        sys.exit(main(["montecarlo", "--n", "4", "--t-end", "0.1", "--csv", "x.csv"]))
    """).replace("_orig", "importlib.machinery.PathFinder.find_spec")
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "pandas" in error_line(p.stderr) and "suspension[pandas]" in p.stderr
    assert "runs of" not in p.stderr and not (tmp_path / "x.csv").exists()
    assert time.perf_counter() - t0 < 120  # a bound against a hang, not a timing


@pytest.mark.parametrize(
    "args,name",
    [
        (["simulate", "--t-end", "0.1", "--out", "full.csv"], "full.csv"),
        (["design", "--delay", "0.002", "--verify-grid", "0", "--out", "full.json"], "full.json"),
        (["montecarlo", "--n", "2", "--t-end", "0.05", "--csv", "full.csv"], "full.csv"),
    ],
)
def test_a_full_disk_is_one_line_naming_the_file_and_leaves_no_partial_file(tmp_path, args, name):
    os.symlink("/dev/full", tmp_path / name)
    rc, _, err = run(args, tmp_path)
    assert rc == 1
    line = error_line(err)
    assert name in line and "No space left" in line
    assert not [f for f in os.listdir(tmp_path) if f.startswith(".tmp-")]


def test_exit_codes_and_debug(tmp_path):
    rc, _, err = run(
        ["design", "--method", "seed", "--delay", "0.005", "--verify-grid", "0"], tmp_path
    )  # seed method: infeasible
    assert rc == 3 and "InfeasibleDesignError" in err
    no_traceback(err)
    rc, _, err = run(["simulate", "--controller", "passive", "--dt", "1.0", "--debug"], tmp_path)
    assert rc == 2 and "Traceback" in err and "too coarse" in err


def test_ctrl_c_exits_130_and_keeps_finished_chunks(tmp_path):
    out = tmp_path / "mc"
    args = ["montecarlo", "--n", "10000", "--t-end", "5", "--chunk-size", "50", "--threads", "1", "--out", str(out)]
    p = subprocess.Popen(
        CMD + args + ["--quiet"], cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("chunk_*.npz"))) < 2:
        time.sleep(0.05)
    assert p.poll() is None, "the run ended before it could be interrupted"
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130, err
    no_traceback(err)
    assert "interrupted" in err and "--resume" in err
    kept = len(list(out.glob("chunk_*.npz")))
    assert kept >= 2 and f"{kept} of 200 chunks" in err


def test_a_ctrl_c_during_a_chunk_write_keeps_that_chunk(tmp_path, monkeypatch):
    # The race a signal can hit: the chunk is computed, its write is undone by the
    # interrupt. The run must still keep it on disk and report what is on disk.
    real, calls = mc.store.Store.save, []

    def save(self, j, m):
        calls.append(j)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(self, j, m)

    monkeypatch.setattr(mc.store.Store, "save", save)
    kw = dict(t_end=0.05, chunk_size=2, threads=1, lanes=1)
    with pytest.raises(KeyboardInterrupt, match="2 of 4 chunks finished"):
        mc.monte_carlo(s.SEED_K, 8, out=tmp_path / "mc", **kw)
    assert sorted(p.name for p in (tmp_path / "mc").glob("chunk_*.npz")) == ["chunk_000000.npz", "chunk_000001.npz"]
    monkeypatch.setattr(mc.store.Store, "save", real)
    resumed = mc.monte_carlo(s.SEED_K, 8, out=tmp_path / "mc", resume=True, **kw)
    whole = mc.monte_carlo(s.SEED_K, 8, **kw)
    for k in mc.METRICS:
        np.testing.assert_array_equal(resumed.metrics[k], whole.metrics[k])


# ---------------------------------------------------------------- 2. no input silently changed
@pytest.mark.parametrize("road", ["iso8608xyz", "iso8608:", "iso8608:Highway", "iso8608:excellent"])
def test_road_names_are_read_exactly(tmp_path, road):
    rc, _, err = run(["montecarlo", "--n", "2", "--t-end", "0.05", "--road", road], tmp_path)
    assert rc == 2 and road in error_line(err)


@pytest.mark.parametrize("cls", ["Highway", "excellent", "CC", "", 3])
def test_road_class_must_be_one_letter(cls):
    with pytest.raises(ValueError, match="road class"):
        s.roads.iso8608(cls)
    with pytest.raises(ValueError, match="road_class"):
        mc.monte_carlo(
            s.SEED_K, {"road_class": np.array([str(cls), "C"])}, road=s.roads.iso8608(), t_end=0.05, progress=False
        )


def test_the_bump_is_driven_at_its_speed(tmp_path):
    peaks = []
    for v in ("10", "45", "200"):
        rc, out, err = run(
            ["simulate", "--controller", "passive", "--speed-kmh", v, "--t-end", "1", "--quiet"], tmp_path
        )
        assert rc == 0, err
        peaks.append(float(out.split("peak_acc = ")[1].split()[0]))
    assert len(set(peaks)) == 3
    # the bump is 1.5625 m long (the seed's 8 Hz at 45 km/h): at 200 km/h it takes 28 ms
    assert s.roads.bump(speed=200 / 3.6).frequency == pytest.approx(200 / 3.6 / 1.5625)


def test_too_coarse_a_step_names_the_largest_usable_one():
    with pytest.raises(ValueError, match=r"dt=1.0 is too coarse.*dt <="):
        s.simulate(t_end=3, dt=1.0)
    # the hydraulic lock (226 rad/s) sets it for an active car
    with pytest.raises(ValueError, match=r"hydraulic lock.*dt <= 0.0022"):
        s.simulate(controller=s.ValveCommand(0.0), t_end=3, dt=0.003)
    # the Wk filter needs dt < 5 ms: a coarser run is refused, so wk_rms is never silently NaN
    with pytest.raises(ValueError, match="Wk filter"):
        s.simulate(road=s.roads.flat(), t_end=3, dt=0.006)


@pytest.mark.parametrize(
    "make",
    [
        lambda: s.MasterSlave([1 + 5j] * 5),
        lambda: s.MasterSlave([True] * 5),
        lambda: s.QuarterCar(ms="973"),
        lambda: s.QuarterCar(ms=True),
        lambda: s.HydraulicActuator(tau=1j),
        lambda: s.roads.bump(height="0.06"),
    ],
)
def test_numbers_are_real_numbers_only(make):
    with pytest.raises(ValueError, match="real number"):
        make()


def test_ranges_and_options_are_checked(tmp_path):
    for args, msg in [
        (
            ["montecarlo", "--n", "2", "--t-end", "0.1", "--delay-max", "0.01", "--delay-step", "0.00015"],
            "whole multiple of --dt",
        ),
        (["montecarlo", "--n", "2", "--t-end", "0.1", "--resume"], "--resume needs --out"),
        (["montecarlo", "--n", "2", "--t-end", "0.1", "--seed", "-1"], "--seed"),
        (["simulate", "--dt", "-1e-4"], "--dt: must be > 0, got -1e-4"),
    ]:
        rc, _, err = run(args, tmp_path)
        assert rc == 2 and msg in error_line(err), (args, err)
    r = mc.monte_carlo(s.SEED_K, 2, t_end=0.05, delay=0.002, progress=False)
    with pytest.raises(ValueError, match="worst"):
        r.summary(worst=-1)
    with pytest.raises(ValueError, match="lanes"):
        mc.monte_carlo(s.SEED_K, 2, t_end=0.05, lanes=-1, progress=False)
    with pytest.raises(ValueError, match="no rows"):
        mc.monte_carlo(s.SEED_K, {"ms": []}, t_end=0.05, progress=False)


# ---------------------------------------------------------------- 3. memory and time bounded
def test_a_huge_delay_range_is_refused_at_once(tmp_path):
    t0 = time.perf_counter()
    rc, _, err = run(["montecarlo", "--n", "4", "--delay-max", "1e9"], tmp_path, timeout=60)
    assert rc == 2 and "--delay-max" in error_line(err)
    assert time.perf_counter() - t0 < 60  # bound against a hang, not a timing


def test_threads_are_capped(tmp_path):
    rc, _, err = run(["montecarlo", "--n", "4", "--t-end", "0.05", "--threads", "5000"], tmp_path)
    assert rc == 2 and "threads" in error_line(err) and "5000" in err


# ---------------------------------------------------------------- 5. the results directory
WRITER = [
    "montecarlo",
    "--n",
    "3000",
    "--t-end",
    "5",
    "--delay",
    "0",
    "--chunk-size",
    "50",
    "--threads",
    "1",
    "--quiet",
]


def _writer(out, extra=()):
    return subprocess.Popen(
        CMD + WRITER + ["--out", str(out), *extra], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def test_two_writers_one_is_refused_and_the_results_are_intact(tmp_path):
    out = tmp_path / "mc"
    first = _writer(out)
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("chunk_*.npz")):
        time.sleep(0.05)
    assert first.poll() is None, "the first writer ended before the second could start"
    second = _writer(out, extra=["--resume"])
    _, err2 = second.communicate(timeout=120)
    assert second.returncode == 2, err2
    assert f"in use by process {first.pid}" in error_line(err2)
    out1, err1 = first.communicate(timeout=600)
    # the delay-free design asks more than the actuator's force on most bump runs: a failed limit
    assert first.returncode == 3, err1
    assert "of 3000 runs exceeded a limit: force ratio > 1" in out1
    got = mc.load(out)
    # intact: every chunk reads back and equals the same runs done in one process, in memory
    ref = mc.monte_carlo(
        s.load_design(os.path.join(os.path.dirname(s.__file__), "data", "designs", "seed-spec-0ms.json")),
        {k: got.inputs[k] for k in ("ms", "mu", "tau", "delay")},
        t_end=5,
        progress=False,
    )
    for k in mc.METRICS:
        np.testing.assert_array_equal(got.metrics[k], ref.metrics[k], err_msg=k)
    over = int((ref.metrics["max_force_ratio"] > 1).sum())
    assert f"\n{over} of 3000 runs exceeded a limit: force ratio > 1\n" in out1


def test_resume_refuses_a_directory_it_cannot_read_back(tmp_path):
    out = tmp_path / "mc"
    kw = dict(t_end=0.05, chunk_size=2, out=out, progress=False)
    mc.monte_carlo(s.SEED_K, 6, **kw)
    (out / "inputs.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="inputs.npz cannot be read back"):
        mc.monte_carlo(s.SEED_K, 6, resume=True, **kw)


def test_result_files_get_the_umask_permissions(tmp_path):
    code = (
        "import os; os.umask(0o022); import suspension as s; "
        f"s.monte_carlo(s.SEED_K, 4, t_end=0.05, chunk_size=2, out={str(tmp_path / 'mc')!r}, progress=False)"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)
    for f in (tmp_path / "mc").glob("*.npz"):
        assert f.stat().st_mode & 0o777 == 0o644, (f, oct(f.stat().st_mode))


def test_another_run_names_the_settings_that_differ(tmp_path):
    out = tmp_path / "mc"
    mc.monte_carlo(s.SEED_K, 4, t_end=0.05, out=out, progress=False)
    with pytest.raises(ValueError, match=r"t_end 0.05 there, 0.1 here"):
        mc.monte_carlo(s.SEED_K, 4, t_end=0.1, out=out, resume=True, progress=False)
    with pytest.raises(ValueError, match=r"resume=True, or --resume"):
        mc.monte_carlo(s.SEED_K, 4, t_end=0.05, out=out, progress=False)


# ---------------------------------------------------------------- 6. messages
def test_messages_name_what_to_do(tmp_path):
    (tmp_path / "bin.toml").write_bytes(b"\xff\xfe\x00binary")
    rc, _, err = run(["simulate", "--config", "bin.toml"], tmp_path)
    assert rc == 2 and "bin.toml" in error_line(err)
    (tmp_path / "shared.toml").write_text("[montecarlo]\nn = 5\n[simulate]\nt_end = 0.1\n")
    rc, _, err = run(["simulate", "--config", "shared.toml", "--quiet"], tmp_path)
    assert rc == 0, err
    p = subprocess.run(
        CMD + ["design", "--zmax", "1e-300"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env=dict(os.environ, PYTHONWARNINGS="error"),
    )
    assert p.returncode == 2 and "zmax=1e-300" in error_line(p.stderr) and "RuntimeWarning" not in p.stderr


def test_progress_bars_only_on_a_terminal_or_when_asked(tmp_path):
    args = ["montecarlo", "--n", "4", "--t-end", "0.05", "--chunk-size", "2"]
    _, _, err = run(args, tmp_path)
    assert "chunk/s" not in err and "%|" not in err
    _, _, err = run(args + ["--progress"], tmp_path)
    assert "%|" in err


def test_simulate_shows_a_progress_bar_on_a_long_run(tmp_path):
    # 2*10^7 steps (about a second): long enough for the bar's half-second delay.
    args = ["simulate", "--t-end", "2000", "--decimate", "10000"]
    code, _, err = run(args + ["--progress"], tmp_path)
    assert code == 0, err
    assert "simulate" in err and "100%|" in err and "step" in err, err
    code, _, err = run(args, tmp_path)  # stderr is a pipe, not a terminal: no bar
    assert code == 0 and "%|" not in err, err


def test_the_core_reports_a_long_runs_progress_and_a_failing_callback_stops_it():
    from suspension import _core
    from suspension.controllers import MasterSlave

    n = 20_000_000
    code, kw = MasterSlave(s.SEED_K).core_controller(n, 1e-4)
    args = (s.QuarterCar(), s.HydraulicActuator(), code)
    base = dict(road=_core.RoadKind.FLAT, road_params=[], dt=1e-4, delay=0.0, record=False, **kw)
    seen: list[int] = []
    _core.simulate(*args, n_steps=n, progress=seen.append, **base)
    assert seen, "a run of 2*10^7 steps lasts several polls"
    assert all(a <= b for a, b in zip(seen, seen[1:])) and all(0 <= d <= n for d in seen), seen
    assert any(0 < d < n for d in seen), seen

    def fail(done: int) -> None:
        raise RuntimeError(f"stop at {done}")

    # MAX_STEPS (hours of work): only a callback that stops the run lets this return.
    with pytest.raises(RuntimeError, match="stop at"):
        _core.simulate(*args, n_steps=_core.MAX_STEPS, progress=fail, **base)


def test_simulate_progress_must_be_a_bool_or_none():
    with pytest.raises(ValueError, match="progress must be True, False or None, got 'yes'"):
        s.simulate(t_end=0.01, progress="yes")  # type: ignore[arg-type]


# ---------------------------------------------------------------- the CLI never prints a traceback
_opt = st.sampled_from(
    [
        "--t-end",
        "--dt",
        "--delay",
        "--speed-kmh",
        "--bump-height",
        "--ms",
        "--mu",
        "--h1",
        "--gamma-tau",
        "--decimate",
        "--valve-tau",
        "--gain",
    ]
)
_val = st.one_of(
    st.sampled_from(
        ["0", "-1", "1e-300", "1e300", "nan", "inf", "abc", "", "1,2,3,4,5", "seed", "0.0001", "3", "-1e-4", "0.00015"]
    ),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
)


@settings(max_examples=25, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(_opt, _val), min_size=1, max_size=3))
def test_random_cli_options_exit_0_2_or_3_without_traceback(tmp_path_factory, pairs):
    from suspension.cli import main

    argv = ["simulate", "--quiet", "--t-end", "0.05"]
    for k, v in pairs:
        argv += [k, v]
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        rc = main(argv)
    assert rc in (0, 2, 3), (argv, err.getvalue())  # 3: a run that diverged (e.g. --gain seed)
    assert "Traceback" not in err.getvalue()


def test_json_reports_hold_no_nan(tmp_path):
    rc, _, err = run(["design", "--delay", "0.002", "--verify-grid", "0", "--out", "d.json"], tmp_path)
    assert rc == 0, err
    json.loads((tmp_path / "d.json").read_text(), parse_constant=lambda c: pytest.fail(f"{c} in a JSON file"))
