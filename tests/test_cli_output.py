"""What ``suspension simulate`` and ``suspension montecarlo`` print: metrics with units and four
significant digits, "did not diverge", the samples kept under --decimate, the sensors of a --sensors
run, which design ran (shipped or a file, with its checksum), and one convention for the speed
(--speed m/s, --speed-kmh km/h) and the delay (5 ms by default) in both subcommands.

Each printed figure is checked against an independent reference: the API's own run, the design
file's recorded checksum read as JSON, the trajectory file's rows, the Monte-Carlo CSV.
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np

import suspension as s

CMD = [sys.executable, "-m", "suspension"]
DESIGNS = Path(s.synthesis.TRADEOFF_FILE).parent


def run(args, cwd, timeout=300):
    p = subprocess.run(CMD + list(args), cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert "Traceback" not in p.stderr, p.stderr
    return p.returncode, p.stdout, p.stderr


def lines_of(out: str) -> dict[str, str]:
    """``name = rest`` lines of the output, by name."""
    return dict(ln.split(" = ", 1) for ln in out.splitlines() if re.match(r"^[a-z_0-9]+ = ", ln))


def recorded_sha(path: Path) -> str:
    """The first 12 hex digits of a design file's sha256, checked here against its content."""
    env = json.loads(path.read_text())
    key = next(k for k in env if k not in ("format", "format_version", "package_version", "sha256"))
    assert hashlib.sha256(json.dumps(env[key], sort_keys=True).encode()).hexdigest() == env["sha256"]
    return env["sha256"][:12]


# ------------------------------------------------------------------ simulate: metrics
def test_simulate_prints_units_four_digits_and_did_not_diverge(tmp_path):
    rc, out, err = run(["simulate", "--t-end", "0.3", "--decimate", "10", "--out", "r.npz", "--quiet"], tmp_path)
    assert rc == 0, err
    got = lines_of(out)
    master = s.MasterSlave(s.synthesis.default_design(0.005))  # the shipped design, as the CLI's default
    ref = s.simulate(controller=master, t_end=0.3, delay=0.005, decimate=10, progress=False)
    units = {
        "peak_acc": "m/s^2",
        "rms_acc": "m/s^2",
        "wk_rms": "m/s^2",
        "max_deflection": "m",
        "max_force": "N",
        "max_valve": "m",
        "final_tau_hat": "s",
    }
    for name, unit in units.items():
        m = re.fullmatch(r"(\S+) (\S+)", got[name])
        assert m and m.group(2) == unit, (name, got[name])
        assert m.group(1) == f"{getattr(ref.metrics, name):.4g}", name  # the API's figure, 4 significant digits
        assert len(m.group(1).replace("-", "").replace(".", "").lstrip("0").split("e")[0]) <= 4
    assert got["max_deflection_ratio"] == f"{ref.metrics.max_deflection_ratio:.4g} (of zmax)"
    assert got["w0_floor_steps"].startswith(f"{ref.metrics.w0_floor_steps} (steps that started with the valve")
    assert got["diverged_at"] == "did not diverge"
    assert "nan" not in out
    with np.load(tmp_path / "r.npz") as z:
        kept = z["t"].size
    assert kept == 301  # 3000 steps, one in 10 and the first
    assert got["samples"].startswith(f"{kept} kept (one every 10 steps of {ref.metrics.samples};")


def test_simulate_counts_the_samples_it_kept(tmp_path):
    rc, out, err = run(["simulate", "--t-end", "0.2", "--decimate", "100", "--out", "r.csv", "--quiet"], tmp_path)
    assert rc == 0, err
    rows = len((tmp_path / "r.csv").read_text().strip().splitlines()) - 1  # minus the header
    assert rows == 21
    assert lines_of(out)["samples"].startswith("21 kept (one every 100 steps of 2001;")


def test_a_metric_that_does_not_apply_says_so(tmp_path):
    rc, out, err = run(["simulate", "--controller", "passive", "--t-end", "0.1", "--quiet"], tmp_path)
    assert rc == 0, err
    ref = s.simulate(controller=s.Passive(), t_end=0.1, delay=0.0, progress=False).metrics
    own = {"diverged_at", "bypass_at"}  # each says it in its own words
    na = [k for k, v in ref.as_dict().items() if isinstance(v, float) and math.isnan(v) and k not in own]
    assert na  # the passive car has no tracking error nor tau_hat
    for k in na:
        assert lines_of(out)[k] == "n/a (does not apply to this controller)", k
    assert lines_of(out)["bypass_at"] == "n/a (the strut's bypass never opened)"
    assert "controller: passive\n" in out and "master:" not in out


# ------------------------------------------------------------------ simulate: what ran
def test_simulate_names_the_shipped_design_with_its_checksum(tmp_path):
    rc, out, err = run(["simulate", "--t-end", "0.05", "--quiet"], tmp_path)
    assert rc == 0, err
    sha = recorded_sha(DESIGNS / "seed-spec-5ms.json")
    assert out.splitlines()[0] == (
        f"controller: master-slave, master: the shipped wirtinger design for 5 ms (seed-spec-5ms.json, sha256 {sha})"
    )
    assert "sensors:" not in out  # a full-state run has no sensor line


def test_simulate_names_a_design_file_with_its_checksum(tmp_path):
    d = s.design_master(delay=0.002, method="wirtinger")
    d.save(tmp_path / "d2.json")
    rc, out, err = run(["simulate", "--design", "d2.json", "--delay", "0.002", "--t-end", "0.05", "--quiet"], tmp_path)
    assert rc == 0, err
    sha = recorded_sha(tmp_path / "d2.json")
    assert out.splitlines()[0] == f"controller: master-slave, master: wirtinger design file d2.json (sha256 {sha})"
    rc, out, err = run(["simulate", "--design", "comfort", "--t-end", "0.05", "--quiet"], tmp_path)
    assert rc == 0, err
    sha = recorded_sha(DESIGNS / "comfort-5ms.json")
    assert f"master: the shipped comfort design (comfort-5ms.json, sha256 {sha})" in out.splitlines()[0]


def test_simulate_on_sensors_says_what_it_measured(tmp_path):
    args = ["simulate", "--sensors", "deflection,body_acc,wheel_acc,pressure", "--rate", "1000", "--t-end", "0.1"]
    rc, out, err = run(args + ["--quiet"], tmp_path)
    assert rc == 0, err
    ref = s.Sensors(("deflection", "body_acc", "wheel_acc", "pressure"), rate=1000.0)
    line = next(ln for ln in out.splitlines() if ln.startswith("sensors: "))
    for name, noise, unit in zip(ref.signals, ref.noise, ("m", "m/s^2", "m/s^2", "Pa")):
        assert f"{name} (noise RMS {noise:.3g} {unit})" in line
    assert "sampled and held at 1000 Hz (every 10 steps of 0.0001 s)" in line
    assert "filter: the steady-state Kalman filter on the nominal car" in line
    assert "u = K x_hat, delay 5 samples" in line and "the slave measures the piston velocity" in line


# ------------------------------------------------------------------ one speed, one delay
def test_simulate_takes_the_speed_in_m_per_s_or_km_per_h(tmp_path):
    outs = {}
    for key, args in {
        "default": [],
        "m/s": ["--speed", "12.5"],
        "km/h": ["--speed-kmh", "45"],
        "fast": ["--speed", "20"],
    }.items():
        rc, out, err = run(["simulate", "--controller", "passive", "--t-end", "0.3", "--quiet", *args], tmp_path)
        assert rc == 0, (key, err)
        outs[key] = out
    assert outs["default"] == outs["m/s"] == outs["km/h"]
    assert "at 12.5 m/s (45 km/h)" in outs["default"]
    assert "at 20 m/s (72 km/h)" in outs["fast"] and outs["fast"] != outs["default"]
    rc, out, err = run(["simulate", "--speed", "20", "--speed-kmh", "72"], tmp_path)
    assert rc == 2 and "not allowed with argument" in err and not out


def test_montecarlo_takes_the_same_speed_and_the_same_default_delay(tmp_path):
    base = ["montecarlo", "--n", "3", "--t-end", "0.05", "--road", "iso8608:C", "--quiet"]
    rc, a, err = run(base + ["--speed", "20", "--csv", "a.csv"], tmp_path)
    assert rc == 0, err
    rc, b, err = run(base + ["--speed-kmh", "72", "--csv", "b.csv"], tmp_path)
    assert rc == 0, err
    assert a == b and (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    import pandas as pd

    df = pd.read_csv(tmp_path / "a.csv")
    assert (df["speed"] == 20.0).all()
    assert (df["delay"] == 0.005).all()  # the default delay, as simulate's and design's
    rc, out, err = run(base + ["--speed", "20", "--speed-kmh", "72"], tmp_path)
    assert rc == 2 and not out
    for sub in ("simulate", "montecarlo", "design"):
        rc, out, _ = run([sub, "--help"], tmp_path)
        flat = " ".join(out.split())
        assert re.search(r"--delay S .*0\.005", flat), sub
        if sub != "design":
            assert "--speed M/S" in flat and "--speed-kmh KMH" in flat, sub


def test_montecarlo_percentiles_have_units(tmp_path):
    rc, out, err = run(["montecarlo", "--n", "3", "--t-end", "0.05", "--quiet"], tmp_path)
    assert rc == 0, err
    assert re.search(r"^    peak_acc +\[m/s\^2\] +p5=", out, flags=re.M)
    assert re.search(r"^    max_valve +\[m\] +p5=", out, flags=re.M)
    assert re.search(r"^    max_tire_ratio +\[-\] +p5=", out, flags=re.M)
    sha = recorded_sha(DESIGNS / "seed-spec-5ms.json")
    assert out.splitlines()[0] == (
        f"controller: master-slave, master: the shipped wirtinger design for 5 ms (seed-spec-5ms.json, sha256 {sha})"
    )
