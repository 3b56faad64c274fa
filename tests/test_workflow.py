"""A newcomer's workflow: a design saved and reused, defaults that run a certified design, limits that
say where they come from, and examples that never crash."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import suspension as s
from suspension import montecarlo as mc
from suspension.synthesis.shipped import DESIGN_DIR, shipped_delays

ROOT = Path(__file__).resolve().parents[1]
CMD = [sys.executable, "-m", "suspension"]


def run(args, cwd, timeout=300):
    p = subprocess.run(CMD + list(args), cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert "Traceback" not in p.stderr, p.stderr
    return p.returncode, p.stdout, p.stderr


def metrics_of(out: str) -> dict[str, float]:
    """The metrics ``suspension simulate`` printed ("peak_acc = 3.691 m/s^2"), as numbers; NaN for
    "did not diverge" and "n/a"; ``samples`` is the count of steps the metrics are over."""
    got = {}
    for ln in out.splitlines():
        m = re.match(r"^([a-z_0-9]+) = (.*)$", ln)
        if not m:
            continue
        k, v = m.groups()
        if k == "samples":
            got[k] = float(re.search(r"steps of (\d+);", v).group(1))
        elif v.startswith(("did not diverge", "n/a")):
            got[k] = math.nan
        else:
            got[k] = float(v.split()[0])
    return got


@pytest.fixture(scope="module")
def design2(tmp_path_factory):
    d = s.design_master(delay=0.002, method="wirtinger")
    path = tmp_path_factory.mktemp("design") / "d2.json"
    d.save(path)
    return d, path


def test_design_file_round_trip_is_bit_identical(design2, tmp_path):
    d, path = design2
    e = s.load_design(path)
    assert np.array_equal(d.K, e.K) and e.gamma == d.gamma and e.delay == d.delay and e.method == "wirtinger"
    assert e.verification.passed and e.spec["car"] == d.spec["car"] and e.spec["uncertainty"] == d.spec["uncertainty"]
    # simulate: the CLI with --design prints the metrics of the in-memory design, to its 4 digits
    rc, out, err = run(["simulate", "--design", str(path), "--delay", "0.002", "--t-end", "0.5", "--quiet"], tmp_path)
    assert rc == 0, err
    mem = s.simulate(controller=s.MasterSlave(d), t_end=0.5, delay=0.002, decimate=10).metrics.as_dict()
    got = metrics_of(out)
    assert all((math.isnan(v) and math.isnan(got[k])) or got[k] == float(f"{v:.4g}") for k, v in mem.items()), (
        got,
        mem,
    )
    # montecarlo: --design gives the in-memory batch bit for bit
    rc, out, err = run(
        [
            "montecarlo",
            "--design",
            str(path),
            "--n",
            "6",
            "--t-end",
            "0.3",
            "--delay",
            "0.002",
            "--out",
            "mc",
            "--quiet",
        ],
        tmp_path,
    )
    # the 2 ms design asks more than the actuator's authority on some runs: a failed limit, status 3
    assert rc == 3 and re.search(r"^\d of 6 runs exceeded a limit: force ratio > 1$", out, flags=re.M), (out, err)
    got_mc = mc.load(tmp_path / "mc")
    smp = {k: got_mc.inputs[k] for k in ("ms", "mu", "tau", "delay")}
    ref = mc.monte_carlo(d, smp, t_end=0.3, progress=False)
    for k in mc.METRICS:
        np.testing.assert_array_equal(got_mc.metrics[k], ref.metrics[k], err_msg=k)


def test_a_changed_or_newer_design_file_is_refused(design2, tmp_path):
    _, path = design2
    env = json.loads(Path(path).read_text())
    env["design"]["K"][0] *= 1.01
    (tmp_path / "edited.json").write_text(json.dumps(env))
    with pytest.raises(ValueError, match="changed after it was written"):
        s.load_design(tmp_path / "edited.json")
    env = json.loads(Path(path).read_text())
    env["format_version"] = 99
    (tmp_path / "newer.json").write_text(json.dumps(env))
    with pytest.raises(ValueError, match="newer than this package"):
        s.load_design(tmp_path / "newer.json")
    rc, _, err = run(["simulate", "--design", "edited.json"], tmp_path)
    assert rc == 2 and "changed after it was written" in err


def test_a_design_used_at_another_delay_warns_with_its_margin(design2, tmp_path):
    _, path = design2
    rc, _, err = run(["simulate", "--design", str(path), "--delay", "0.003", "--t-end", "0.2", "--quiet"], tmp_path)
    assert rc == 0
    warn = [ln for ln in err.splitlines() if "warning" in ln]
    assert len(warn) == 1 and "verified for 2 ms is used at 3 ms" in warn[0] and "delay margin" in warn[0]


def test_the_defaults_run_a_certified_design_and_are_stable(tmp_path):
    rc, out, err = run(["simulate", "--t-end", "1"], tmp_path)
    assert rc == 0, err
    assert "certified wirtinger design for 5 ms" in err and "diverged at" not in out
    assert math.isnan(metrics_of(out)["diverged_at"])
    assert metrics_of(out)["max_deflection_ratio"] < 1
    rc, out, err = run(["montecarlo", "--n", "4", "--t-end", "0.5", "--delay", "0.005"], tmp_path)
    assert rc == 0 and "diverged                           0/4" in out, (out, err)


def test_the_published_gain_stays_available_with_a_warning(tmp_path):
    rc, out, err = run(["simulate", "--gain", "seed", "--delay", "0.005", "--t-end", "0.5", "--quiet"], tmp_path)
    assert rc == 3  # the run diverged: a result that failed its own checks
    assert "unstable at 5 ms" in err and "3.54 ms" in err
    # a diverged run says so and prints no blown-up metric as a result
    assert out.splitlines()[0].startswith("controller: master-slave, master: the seed's published K")
    assert "\ndiverged at t = " in out and "max_valve" not in out
    rc, out, err = run(["simulate", "--gain", "seed", "--delay", "0.002", "--t-end", "0.5", "--quiet"], tmp_path)
    assert rc == 0 and "warning" not in err and "max_valve" in out


def test_limits_say_where_they_come_from():
    r = mc.monte_carlo(s.SEED_K, 4, t_end=0.3, delay=0.002, progress=False)
    assert r.limits["force_limit"] == {
        "value": s.HydraulicActuator().max_force,
        "unit": "N",
        "source": "the actuator's authority Ps*S",
    }
    assert r.limits["valve_limit"]["value"] == 0.01 and "Fig. 7" in r.limits["valve_limit"]["source"]
    text = str(r.summary())
    assert "limits: deflection 0.08 m" in text and "force 3465 N (the actuator's authority Ps*S)" in text
    d = s.design_master(delay=0.002, method="seed", fmax=3000.0)
    r = mc.monte_carlo(d, 4, t_end=0.3, delay=0.002, progress=False)
    assert r.limits["force_limit"] == {"value": 3000.0, "unit": "N", "source": "the design's force bound fmax"}
    r = mc.monte_carlo(s.SEED_K, 4, t_end=0.3, delay=0.002, valve_limit=0.005, progress=False)
    assert r.limits["valve_limit"]["source"] == "given"


def test_a_limit_no_run_meets_is_counted_as_failures_and_flagged():
    r = mc.monte_carlo(s.SEED_K, 6, t_end=0.3, delay=0.002, force_limit=10.0, progress=False)
    c = r.summary().constraints["force ratio > 1"]
    assert c["unmet_by_every_run"] and c["least"] > 1
    lines = str(r.summary()).splitlines()
    i = next(i for i, ln in enumerate(lines) if ln.strip().startswith("force ratio > 1"))
    # counted (6 of 6, p = 1), not hidden behind a remark about the limit (issue 19)
    assert "6/6" in lines[i] and "p = 1 " in lines[i]
    assert "every bounded run exceeds it" in lines[i + 1] and "passive" in lines[i + 1]
    assert not r.summary().constraints["deflection ratio > 1"]["unmet_by_every_run"]


def test_every_shipped_design_passes_its_verification_again():
    delays = shipped_delays()
    assert [round(d * 1e3) for d in delays] == list(range(9))
    for delay in delays:
        d = s.load_design(os.path.join(DESIGN_DIR, f"seed-spec-{round(delay * 1e3)}ms.json"))  # re-verifies
        assert d.delay == pytest.approx(delay) and d.certificate and d.verification.passed
        fresh = s.analysis.verify(d.K, delay=delay, grid=3, raise_on_fail=False)
        assert fresh.passed and fresh.max_hinf <= d.gamma * (1 + 1e-3)
        assert fresh.delay_margin == pytest.approx(d.verification.delay_margin, rel=1e-6)


def test_the_shipped_comfort_design_and_family_are_certified_and_verified_again():
    """The comfort design's file and the family's: both re-verified on loading; the comfort gain
    certified again by ``certify`` (an independent LMI solve with K fixed) at no larger gamma than
    the file says, and its swept norm below that gamma."""
    from suspension.synthesis.shipped import COMFORT_DELAY, COMFORT_FILE, TRADEOFF_FILE

    d = s.load_design(COMFORT_FILE)
    fam = s.load_tradeoff(TRADEOFF_FILE)  # every member re-verified
    assert d.method == "tuned" and d.delay == COMFORT_DELAY and d.certificate
    assert fam.comfort.design.K.tolist() == d.K.tolist() and len(fam.members) == 8
    assert d.spec["records"]["certify"]["certified"] and d.spec["records"]["tuning"]["checks"]
    rec = d.spec["records"]
    c = s.certify(d.K, COMFORT_DELAY, method=rec["certify"]["method"])  # "legendre": the H-inf level
    assert c.certified and c.gamma <= d.gamma * (1 + 3e-3)
    assert d.verification.max_hinf <= c.gamma <= 1.05 * d.verification.max_hinf
    # the peak bounds' own certificate, recorded apart, holds again with them imposed
    p = s.certify(d.K, COMFORT_DELAY, method=rec["peak_certify"]["method"])
    assert p.peak_holds and p.gamma <= rec["peak_certify"]["gamma"] * (1 + 2e-3)
    # the family runs from comfort-first to road-holding-first: its tire-load bound only tightens
    values = [m.value for m in fam.members]
    assert values == sorted(values, reverse=True) and all(m.design.certificate for m in fam.members)


EXAMPLES = [
    ("robustness_sweep.py", ["--n", "8", "--t-end", "0.2"]),
    ("robustness_sweep.py", ["--n", "8", "--t-end", "0.2", "--gain", "seed", "--delay-max", "0.005"]),
    (
        "ride_comfort_iso8608.py",
        ["--n", "6", "--t-end", "0.3", "--classes", "B,C", "--speed", "20", "--delay", "0.005"],
    ),
    (
        "ride_comfort_iso8608.py",
        ["--n", "6", "--t-end", "0.3", "--classes", "B,C", "--speed", "20", "--delay", "0.005", "--gain", "seed"],
    ),
    ("ride_comfort_iso8608.py", ["--n", "4", "--t-end", "0.3", "--classes", "D", "--delay", "0.002"]),
]


@pytest.mark.parametrize("script,args", EXAMPLES, ids=[f"{s} {' '.join(a)}" for s, a in EXAMPLES])
def test_examples_never_crash_and_write_their_figure(script, args, tmp_path):
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    assert list(tmp_path.glob("*.png")) or "every run diverged" in p.stdout
