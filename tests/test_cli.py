"""The `suspension` console script through a subprocess: bad options exit 2 with one line; happy paths."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

CMD = [sys.executable, "-m", "suspension.cli"]


def run(args, cwd, timeout=120):
    p = subprocess.run(CMD + list(args), cwd=cwd, capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout, p.stderr


def one_line_error(err: str) -> str:
    lines = [l for l in err.splitlines() if l.strip() and "warning" not in l.lower()]
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture()
def blocked(tmp_path):
    """A path that cannot be a directory: its parent is a regular file."""
    f = tmp_path / "a_file"
    f.write_text("x")
    return str(f / "out")


BAD = [
    (["reproduce", "--delay", "-0.001"], "argument --delay: must be >= 0"),
    (["reproduce", "--delay=-1"], "must be >= 0"),
    (["reproduce", "--t-end", "abc"], "argument --t-end"),
    (["reproduce", "--no-such-option"], "unrecognized arguments"),
    (["reproduce", "--workers", "-2"], "argument --workers: must be an integer >= 0, got -2"),
    (["reproduce", "--methods", "magic"], "unknown method 'magic'"),
    (["reproduce", "--delay", "4"], "shorter than t_end"),
    (["design", "--method", "lqr"], "argument --method"),
    (["design", "--ms-uncertainty", "2000"], "must be smaller"),
    (["simulate", "--gain", "1,2,3"], "expected 5 comma-separated gains"),
    (["simulate", "--dt", "0"], "must be > 0"),
    (["simulate", "--out", "run.txt"], "must end in .csv or .npz"),
    (["nosuchcommand"], "invalid choice"),
]


@pytest.mark.parametrize("args,msg", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_options_exit_2_with_one_line(args, msg, tmp_path):
    rc, out, err = run(args, tmp_path)
    assert rc == 2, (rc, out, err)
    assert msg in one_line_error(err)
    assert "Traceback" not in err


def test_unwritable_output_paths(blocked, tmp_path):
    rc, _, err = run(["reproduce", "--out", blocked], tmp_path)
    assert rc == 2 and "cannot write to output directory" in one_line_error(err)
    rc, _, err = run(["design", "--json", os.path.join(blocked, "d.json")], tmp_path)
    assert rc == 2 and "cannot write output file" in one_line_error(err)
    rc, _, err = run(["simulate", "--out", os.path.join(blocked, "r.csv")], tmp_path)
    assert rc == 2 and "cannot write output file" in one_line_error(err)


def test_config_errors(tmp_path):
    bad_key = tmp_path / "k.toml"
    bad_key.write_text("delay = 0.005\nbogus_key = 1\n")
    rc, _, err = run(["reproduce", "--config", str(bad_key)], tmp_path)
    assert rc == 2 and "unknown key 'bogus_key'" in one_line_error(err)
    neg = tmp_path / "n.toml"
    neg.write_text("[reproduce]\ndelay = -0.005\n")
    rc, _, err = run(["reproduce", "--config", str(neg)], tmp_path)
    assert rc == 2 and "delay: must be >= 0" in one_line_error(err)
    broken = tmp_path / "b.toml"
    broken.write_text("delay = = 1\n")
    rc, _, err = run(["reproduce", "--config", str(broken)], tmp_path)
    assert rc == 2 and "not valid TOML" in one_line_error(err)
    rc, _, err = run(["reproduce", "--config", str(tmp_path / "missing.toml")], tmp_path)
    assert rc == 2 and "not found" in one_line_error(err)
    wrong_type = tmp_path / "t.toml"
    wrong_type.write_text("figures = 3\n")
    rc, _, err = run(["reproduce", "--config", str(wrong_type)], tmp_path)
    assert rc == 2 and "true or false" in one_line_error(err)


def test_help_explains_every_option_with_a_unit(tmp_path):
    rc, out, _ = run(["--help"], tmp_path)
    assert rc == 0 and all(c in out for c in ("reproduce", "design", "simulate"))
    from suspension.reproduction import DEFAULTS

    rc, out, _ = run(["reproduce", "--help"], tmp_path)
    assert rc == 0
    flat = " ".join(out.split())
    for key in DEFAULTS:
        assert "--" + key.replace("_", "-") in flat, key
    for unit in ("[s]", "[kg]", "[m]", "[Hz]", "[km/h]", "[m*sqrt(Pa)]", "[1/s]"):
        assert unit in flat, unit
    for sub in ("design", "simulate"):
        rc, out, _ = run([sub, "--help"], tmp_path)
        assert rc == 0 and "[s]" in out


def test_simulate_and_design_happy_paths(tmp_path):
    rc, out, err = run(["simulate", "--controller", "passive", "--t-end", "0.2", "--out", "r.csv"], tmp_path)
    assert rc == 0, err
    assert "max_deflection" in out and (tmp_path / "r.csv").exists()
    rc, out, err = run(["design", "--delay", "0.002", "--verify-grid", "0", "--json", "d.json"], tmp_path)
    assert rc == 0, err
    d = json.loads((tmp_path / "d.json").read_text())["design"]
    assert len(d["K"]) == 5 and d["verification"]["passed"]
    rc, out, err = run(["design", "--method", "seed", "--delay", "0.005", "--verify-grid", "0"], tmp_path)
    assert rc == 3 and "InfeasibleDesignError" in err


def test_reproduce_with_config_prints_stages(tmp_path):
    cfg = tmp_path / "small.toml"
    cfg.write_text(
        "[reproduce]\n"
        "delay = 0.002\nmethods = []\nseed_check_delay = 0.0\nt_end = 0.2\n"
        "delay_sweep_points = 2\nverify_grid = 0\nfigures = false\n"
    )
    args = ["reproduce", "--config", str(cfg), "--out", "res", "--t-end", "0.25", "--workers", "1"]
    rc, out, err = run(args, tmp_path)
    assert rc == 0, err
    assert "[1/5] synthesis at the seed spec" in err and "[3/5] bump runs" in err
    r = json.loads((tmp_path / "res" / "report.json").read_text())
    assert r["config"]["t_end"] == 0.25  # the command line wins over the file
    assert r["config"]["delay"] == 0.002 and r["spec_synthesis"]["certified"] is True
    assert "tuned for the seed's spec" in r["ride"]["skipped"] and "delay = 2 ms" in r["ride"]["skipped"]
    assert "agrees" in out or "differs" in out
