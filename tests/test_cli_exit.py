"""One exit-status scheme for every subcommand (docs/reliability.md "Exit codes", suspension.cli.exits).

0 a result that passed its own checks, 2 bad input, 3 a result that failed its own checks
(a diverged run, a failed trade-off member, no certificate), 1 only an internal error.
Each subcommand is driven into each status it can reach, with cheap arguments: through a
subprocess where the run is cheap, in-process with the expensive stage replaced by a known
result (the shipped trade-off family, whose 0.19 member failed its nonlinear checks when it
was tuned) where it is not.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import suspension as s
from suspension.cli import exits
from suspension.cli.main import main

CMD = [sys.executable, "-m", "suspension"]
DOCS = Path(__file__).resolve().parents[1] / "docs" / "reliability.md"
SUBCOMMANDS = ("reproduce", "design", "simulate", "montecarlo", "tradeoff")


def run(args, cwd, timeout=300):
    p = subprocess.run(CMD + list(args), cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert "Traceback" not in p.stderr, p.stderr
    return p.returncode, p.stdout, p.stderr


# ------------------------------------------------------------------ the scheme, documented once
def test_the_documented_table_is_the_scheme():
    # the independent reference is the table of docs/reliability.md, read as text
    text = DOCS.read_text()
    table = dict(re.findall(r"^\| (\d+) \| (.+?) \|$", text.split("## Exit codes")[1], flags=re.M))
    assert set(table) == {"0", "1", "2", "3", "130"}
    assert "passed" in table["0"] and "bad input" in table["2"] and "failed its own checks" in table["3"]
    assert "internal" in table["1"] and "Ctrl-C" in table["130"]
    assert (exits.OK, exits.INTERNAL, exits.USAGE, exits.FAILED, exits.INTERRUPTED) == (0, 1, 2, 3, 130)


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_every_help_ends_with_the_exit_statuses(sub, tmp_path):
    rc, out, _ = run([sub, "--help"], tmp_path)
    flat = " ".join(out.split())
    assert rc == 0
    for words in ("0 the result passed", "2 bad input", "3 the result failed its own checks", "1 an internal error"):
        assert words in flat, (sub, words)


@pytest.mark.parametrize(
    "args",
    [
        ["reproduce", "--t-end", "-1"],
        ["design", "--delay", "-0.001"],
        ["simulate", "--speed", "20", "--speed-kmh", "72"],
        ["montecarlo", "--n", "0"],
        ["tradeoff", "--sweep", "deflection"],
    ],
    ids=lambda a: a[0],
)
def test_bad_input_is_2_on_every_subcommand(args, tmp_path):
    rc, out, err = run(args, tmp_path)
    assert rc == 2, (rc, out, err)
    assert not out.strip()


@pytest.mark.parametrize("sub", SUBCOMMANDS)
def test_an_internal_error_is_1_on_every_subcommand(sub, monkeypatch, capsys):
    cli_main = importlib.import_module("suspension.cli.main")  # the module; suspension.cli.main is the function

    def boom(args):
        raise RuntimeError("a bug")

    cmds = [dataclasses.replace(c, run=boom) if c.name == sub else c for c in cli_main.COMMANDS]
    monkeypatch.setattr(cli_main, "COMMANDS", cmds)
    extra = {"tradeoff": ["--out", "t"], "reproduce": ["--out", "r"]}.get(sub, [])
    assert main([sub, *extra]) == 1
    assert "internal error" in capsys.readouterr().err


def test_a_failed_solver_is_internal_not_a_failed_result(monkeypatch, capsys):
    import suspension.synthesis as sy

    def fail(*a, **k):
        raise s.SolverError("clarabel stopped")

    monkeypatch.setattr(sy, "design_master", fail)
    assert main(["design", "--quiet"]) == exits.INTERNAL
    assert "SolverError" in capsys.readouterr().err


# ------------------------------------------------------------------ simulate
def test_simulate_0_when_bounded_3_when_it_diverges(tmp_path):
    rc, out, err = run(["simulate", "--controller", "passive", "--t-end", "0.2", "--quiet"], tmp_path)
    assert rc == 0, err
    # the seed's published K is unstable at 5 ms (its rightmost root, from analysis.verify, is > 0)
    assert s.analysis.verify(s.SEED_K, delay=0.005, raise_on_fail=False).worst_root > 0
    rc, out, err = run(["simulate", "--gain", "seed", "--t-end", "3", "--quiet"], tmp_path)
    assert rc == 3, (out, err)
    assert "diverged at t = " in out
    # a sensor set whose sampled loop fails its decay check over the box is refused as bad input
    # (docs/sensors.md sec. 9); the issue's two-sensor case now passes the check with the box filter
    rc, out, err = run(
        ["simulate", "--sensors", "deflection,body_acc,wheel_acc", "--t-end", "0.3", "--quiet"], tmp_path
    )
    assert rc == 2 and "sampled observer loop is" in err, (out, err)
    rc, out, err = run(["simulate", "--sensors", "deflection,body_acc", "--t-end", "0.3", "--quiet"], tmp_path)
    assert rc == 0 and "did not diverge" in out, (out, err)


# ------------------------------------------------------------------ design
def test_design_with_no_arguments_is_certified_at_the_seeds_delay(tmp_path):
    rc, out, err = run(["design", "--out", "d.json", "--quiet"], tmp_path)
    assert rc == 0, err
    d = json.loads((tmp_path / "d.json").read_text())["design"]
    assert d["delay"] == 0.005 and d["certificate"] is True and d["method"] == "wirtinger"
    # checked again here, independently of the design's own verification: stable over the mass box
    rep = s.analysis.verify(np.array(d["K"]), delay=0.005, raise_on_fail=False)
    assert rep.passed and rep.worst_root < 0


def test_an_infeasible_design_is_3_and_suggests_wirtinger(tmp_path):
    # the seed's method certifies about 2.6 ms at most (docs/synthesis.md), not 5 ms
    rc, out, err = run(["design", "--method", "seed", "--verify-grid", "0"], tmp_path)
    assert rc == 3, (out, err)
    assert "InfeasibleDesignError" in err and "--method wirtinger" in err


# ------------------------------------------------------------------ montecarlo
def test_montecarlo_0_when_no_run_diverges_3_when_some_do(tmp_path):
    rc, out, err = run(["montecarlo", "--controller", "passive", "--n", "4", "--t-end", "0.1", "--quiet"], tmp_path)
    assert rc == 0, err
    rc, out, err = run(["montecarlo", "--gain", "seed", "--n", "4", "--t-end", "2", "--quiet"], tmp_path)
    assert rc == 3, (out, err)
    k = int(re.search(r"^(\d+) of 4 runs diverged", out, flags=re.M).group(1))
    assert k >= 1


def test_montecarlo_3_when_runs_exceed_a_limit(tmp_path):
    # the passive car on a rough ISO F road bottoms out: its deflection exceeds zmax on every run
    args = ["montecarlo", "--controller", "passive", "--road", "iso8608:F", "--n", "4", "--t-end", "1"]
    rc, out, err = run(args + ["--csv", "m.csv", "--quiet"], tmp_path)
    assert rc == 3, (out, err)
    import pandas as pd

    df = pd.read_csv(tmp_path / "m.csv")
    over = int((df["max_deflection_ratio"] > 1).sum())
    assert over >= 1 and not df["diverged_at"].notna().any()
    assert f"{over} of 4 runs exceeded a limit: deflection ratio > 1" in out.splitlines()
    assert "runs diverged" not in out


# ------------------------------------------------------------------ tradeoff
@pytest.fixture(scope="module")
def shipped_family():
    return s.load_tradeoff(s.synthesis.TRADEOFF_FILE)


def _failed_in_file() -> dict[float, list[str]]:
    """The members whose checks failed, read from the shipped file's JSON (not through the package)."""
    content = json.loads(Path(s.synthesis.TRADEOFF_FILE).read_text())["tradeoff"]
    return {
        m["value"]: [f for c in m["checks"] if not c["passed"] for f in c["failures"]]
        for m in content["members"]
        if any(not c["passed"] for c in m["checks"])
    }


def test_tradeoff_with_a_failed_member_says_why_and_exits_3(shipped_family, monkeypatch, tmp_path, capsys):
    import suspension.tuning as tu

    failed = _failed_in_file()
    assert list(failed) == [0.19]  # the shipped family's road-holding end
    monkeypatch.setattr(tu, "tradeoff", lambda *a, **k: shipped_family)
    rc = main(["tradeoff", "--out", str(tmp_path / "t"), "--quiet"])
    out = capsys.readouterr().out
    assert rc == 3
    line = next(ln for ln in out.splitlines() if ln.startswith("tire_load <= 0.19:"))
    assert "checks FAILED" in line
    for reason in failed[0.19]:  # "6 runs worse than passive", ...
        assert reason in line
    assert all("checks passed" in ln for ln in out.splitlines() if re.match(r"tire_load <= 0\.2[0-9]*:", ln))
    written = json.loads((tmp_path / "t" / "tradeoff.json").read_text())["tradeoff"]
    assert [m["value"] for m in written["members"] if any(not c["passed"] for c in m["checks"])] == [0.19]


def test_tradeoff_whose_members_all_pass_exits_0(shipped_family, monkeypatch, tmp_path, capsys):
    import suspension.tuning as tu

    good = dataclasses.replace(shipped_family, members=tuple(m for m in shipped_family.members if m.value != 0.19))
    monkeypatch.setattr(tu, "tradeoff", lambda *a, **k: good)
    assert main(["tradeoff", "--out", str(tmp_path / "t"), "--quiet"]) == 0
    assert "FAILED" not in capsys.readouterr().out


def test_a_family_member_fails_by_its_checks(shipped_family):
    m = next(m for m in shipped_family.members if m.value == 0.19)
    assert not m.passed and len(m.failures) == 3
    assert m.failures[0] == "ISO 8608 C at 20 m/s: 6 runs worse than passive"
    assert m.as_dict()["passed"] is False and m.as_dict()["failures"] == list(m.failures)
    none = dataclasses.replace(m, design=None, error="the goals could not be met")
    assert not none.passed and none.failures == ("no design: the goals could not be met",)


# ------------------------------------------------------------------ reproduce
def _report(members: list[dict]) -> dict:
    return {
        "figures": [],
        "claims": [],
        "timing": {"total": 1.0},
        "designs": [{"name": "wirtinger@5ms", "verification": {"passed": True}}],
        "ride": {"verified": {"comfort": {"passed": True}}, "tradeoff": {"sweep": "tire_load", "members": members}},
    }


@pytest.mark.parametrize("failed", [False, True])
def test_reproduce_exits_3_when_a_member_failed(failed, monkeypatch, tmp_path, capsys):
    import types

    import suspension.reproduction.run as rr

    member = {"value": 0.19, "passed": not failed, "failures": ["ISO 8608 C at 20 m/s: 6 runs worse than passive"]}
    rep = _report([member])
    monkeypatch.setattr(rr, "run_reproduction", lambda *a, **k: types.SimpleNamespace(report=rep))
    rc = main(["reproduce", "--out", str(tmp_path / "r"), "--quiet"])
    out = capsys.readouterr().out
    assert rc == (3 if failed else 0)
    assert ("FAILED: trade-off member tire load <= 0.19: ISO 8608 C at 20 m/s: 6 runs worse" in out) == failed
    assert ("\n1 result failed its own checks: exit status 3\n" in out) == failed


def test_a_design_that_passes_by_little_is_flagged_marginal():
    # The issue's case: the seed design at 2.6 ms passed with a worst root of -0.10 1/s (a 10 s
    # time constant) and an LMI margin of -1.3e-6, unflagged.
    from suspension import defaults
    from suspension.analysis import VerificationReport

    def rep(root, lmi):
        return VerificationReport(
            0.0026, 5.0, ((973.0, 114.0),), (complex(root, 1.0),), (3.0,), (1.0,), 0.003, root, 3.0, lmi
        )

    m = rep(-0.10, -1.3e-6)
    assert m.passed and len(m.marginal) == 2
    assert "rightmost root -0.1 1/s" in m.marginal[0] and "time constant of 10 s" in m.marginal[0]
    assert "LMI margin -1.3e-06" in m.marginal[1]
    assert m.as_dict()["marginal"] == list(m.marginal) and "MARGINAL: " in m.summary()
    # the thresholds are the stated ones, exclusive
    assert rep(-defaults.MARGINAL_DECAY * 1.01, -defaults.MARGINAL_LMI * 1.01).marginal == ()
    assert len(rep(-defaults.MARGINAL_DECAY * 0.99, None).marginal) == 1
