"""suspension.tuning: the goal objects refuse bad numbers by name, tune returns a certified and verified
MasterDesign (or says why it is not certified), an infeasible set of goals names what cannot be met, the
nonlinear checks are enforced, and the trade-off family and its CLI write their outputs. Small sizes
(the vertices, short Monte Carlos, a start near the optimum); the issue's numbers are benchmarks."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import suspension
from suspension import analysis as an
from suspension import tuning as tu
from suspension.cli import main
from suspension.errors import InfeasibleDesignError
from suspension.serialize import to_jsonable
from suspension.synthesis import MasterDesign
from suspension.threads import blas_threads
from suspension.tuning.familyfile import load_tradeoff, save_tradeoff

#: The prototype's comfort design (docs/tuning.md): a start at the optimum keeps the searches short.
K_TUNED = np.array([-6.128309359372449, 36.55792781197869, 5.74466017864406, -9.25574521425865, -1.1262783295630456])
QUICK = dict(starts={"near": K_TUNED}, grid=0, perturb=0, max_evals=40, verify_grid=0)
FEW_RUNS = [tu.BumpCheck(), tu.RoadCheck("C", 20.0, runs=16, t_end=2.0)]


@pytest.fixture(scope="module", autouse=True)
def one_blas_thread():
    """Tiny matrices: threaded BLAS on a shared 2-core machine is 10-50x slower."""
    with blas_threads(1):
        yield


@pytest.fixture(scope="module")
def design():
    return tu.tune(checks=FEW_RUNS, **QUICK)


def test_tune_returns_a_certified_verified_master_design(design):
    assert isinstance(design, MasterDesign) and design.method == "tuned"
    cert, report = design.spec["certify"], design.spec["tuning"]
    assert design.certificate and cert.certified and design.gamma == cert.gamma
    assert design.lmi_margin is not None and design.lmi_margin < 0
    assert design.verification is not None and design.verification.passed
    assert design.verification.max_hinf <= design.gamma
    # the default certificate is the Bessel-Legendre H-inf level, within 5 % of the swept norm;
    # the peak bounds are certified apart (docs/synthesis.md sec. 13)
    assert cert.method == "legendre" and design.gamma <= 1.05 * design.verification.max_hinf
    peak = design.spec["peak_certify"]
    assert peak.method == "wirtinger" and peak.certified and peak.gamma >= design.gamma
    assert design.notes == "" and report.checks_passed and len(report.checks) == 2
    assert isinstance(design.spec["objective"], tu.Comfort) and any(
        isinstance(c, tu.RMSBound) for c in design.spec["constraints"]
    )
    assert report.feasible and report.objective < 0.56  # worst linear Wk RMS over passive at the vertices
    assert report.quadrature_error < 1e-5
    json.dumps(to_jsonable(report.as_dict()))


def test_the_design_runs_in_the_nonlinear_monte_carlo(design):
    r = suspension.monte_carlo(
        design, 8, road=suspension.roads.iso8608("C", 20.0), t_end=1.0, progress=False, threads=1
    )
    assert not r.diverged.any()


def test_an_uncertified_design_says_so():
    # the seed's corrected Theorem 2 certifies nothing at 5 ms (its largest certified delay is 2.6 ms)
    d = tu.tune(checks=(), certify_method="seed", **QUICK)
    assert not d.certificate and d.notes.startswith("tuned, not certified")
    assert d.gamma == d.verification.max_hinf and d.lmi_margin is None


def test_a_failed_nonlinear_check_is_enforced_or_reported():
    strict = [tu.BumpCheck(ratio=0.2)]
    with pytest.raises(InfeasibleDesignError, match="bump peak <= 0.2 x passive"):
        tu.tune(checks=strict, candidates=1, **QUICK)
    d = tu.tune(checks=strict, candidates=1, require_checks=False, **QUICK)
    assert "nonlinear checks failed" in d.notes and "FAILED" in d.status


def test_an_infeasible_set_names_what_cannot_be_met():
    obj, cons = tu.default_goals(zmax=0.005)
    with pytest.raises(ValueError, match=r"no start met every constraint.*3 sigma deflection <= 0.005"):
        tu.tune(obj, cons, checks=(), restore=False, **dict(QUICK, max_evals=15))


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: tu.RMSBound("deflection", -0.08), "bound for deflection must be finite and > 0"),
        (lambda: tu.RMSBound("travel", 0.08), "output 'travel'"),
        (lambda: tu.RMSBound("deflection", "static"), "'static' is not valid for output 'deflection'"),
        (lambda: tu.RMSBound("force", 2400.0, n_sigma=0.0), "n_sigma"),
        (lambda: tu.HinfBound(0.0), "gamma must be finite and > 0"),
        (lambda: tu.StabilityMargin(-1.0), "sigma must be finite and >= 0"),
        (lambda: tu.BumpBound("wk_acc", "passive"), "BumpBound output"),
        (lambda: tu.BumpBound("pressure", "static"), "not valid for output 'pressure'"),
        (lambda: tu.Comfort(an.RoadSpectrum("Z", 20.0)), "unknown ISO 8608 road class 'Z'"),
        (lambda: tu.RoadCheck("Z", 20.0), "road class"),
        (lambda: tu.RoadCheck("C", 20.0, runs=0), "runs"),
        (lambda: tu.BumpCheck(ratio=-1.0), "ratio"),
        (lambda: tu.tune(tu.HinfBound(5.0), []), "objective must be a Comfort"),
        (lambda: tu.tune(constraints=["deflection"], checks=()), "not a constraint"),
        (lambda: tu.tune(checks=[tu.HinfBound(5.0)]), "not a nonlinear check"),
        (lambda: tu.tune(delay=-0.005, checks=()), "delay must be finite and > 0"),
        (lambda: tu.tune(starts={"bad": [1.0, 2.0]}, checks=()), "start 'bad' must be 5 finite gains"),
    ],
)
def test_bad_goals_name_what_is_wrong(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_lazy_top_level_names():
    assert suspension.tune is tu.tune and suspension.tradeoff is tu.tradeoff
    assert suspension.certify is suspension.synthesis.certify


def test_tradeoff_family_is_checked_and_plotted(tmp_path):
    road = tu.RoadCheck("C", 20.0, runs=16, t_end=2.0)
    res = tu.tradeoff(
        [0.24, 0.21], comfort=False, checks=[tu.BumpCheck(None)], road=road, passive_cs=(1095.0, 2500.0),
        lmi_methods=(), **QUICK,
    )  # fmt: skip
    assert [m.value for m in res.members] == [0.24, 0.21]
    ok = [m for m in res.members if m.design is not None]
    assert len(ok) == 2 and all(m.design.certificate and m.point["diverged"] == 0 for m in ok)
    # road-holding-first: a tighter tire-load bound costs comfort
    assert (
        ok[1].point["tire_p99"] < ok[0].point["tire_p99"]
        and ok[1].design.spec["tuning"].objective > ok[0].design.spec["tuning"].objective
    )
    assert [p["cs"] for p in res.passive] == [1095.0, 2500.0] and res.passive[0]["median_ratio"] == 1.0
    res.plot().savefig(tmp_path / "t.png")
    d = json.loads(json.dumps(to_jsonable(res.as_dict())))
    assert len(d["members"]) == 2 and d["members"][0]["certify"]["certified"]
    with pytest.raises(ValueError, match="sweep must be one of"):
        tu.tradeoff([0.2], sweep="comfort")


def test_cli_tradeoff_writes_json_and_png(tmp_path, capsys):
    out = tmp_path / "tr"
    args = ["tradeoff", "--out", str(out), "--values", "0.22", "--runs", "16", "--t-end", "2", "--passive-cs", "1095"]
    rc = main(args + ["--grid", "0", "--no-comfort-design", "--lmi", "none", "--max-evals", "40", "--quiet"])
    assert rc == 0
    data = json.loads((out / "tradeoff.json").read_text())["tradeoff"]
    assert (out / "tradeoff.png").stat().st_size > 10_000
    m = data["members"][0]
    assert m["value"] == 0.22 and len(m["design"]["K"]) == 5 and m["design"]["certificate"]
    assert m["point"]["runs"] == 16 and m["design"]["spec"]["records"]["certify"]["certified"]
    assert math.isfinite(m["point"]["wk_median"]) and "tire_load <= 0.22" in capsys.readouterr().out
    # the file reads back (each design re-verified), with the same gains and points
    back = load_tradeoff(out / "tradeoff.json")
    assert back.members[0].design.K.tolist() == m["design"]["K"] and back.members[0].point == m["point"]
    assert back.road.runs == 16 and back.comfort is None and back.members[0].checks[0].name == m["checks"][0]["name"]
    back.plot()
    save_tradeoff(back, tmp_path / "again.json")  # a loaded family writes the same content
    again = json.loads((tmp_path / "again.json").read_text())["tradeoff"]
    assert again["members"] == data["members"]


def test_a_changed_or_foreign_tradeoff_file_is_refused(tmp_path):
    p = tmp_path / "t.json"
    p.write_text('{"format": "suspension-design"}')
    with pytest.raises(ValueError, match="not a suspension trade-off file"):
        load_tradeoff(p)
    env = {"format": "suspension-tradeoff", "format_version": 1, "tradeoff": {"sweep": "x"}, "sha256": "0"}
    p.write_text(json.dumps(env))
    with pytest.raises(ValueError, match="changed after it was written"):
        load_tradeoff(p)
    p.write_text(json.dumps(dict(env, format_version=99)))
    with pytest.raises(ValueError, match="format version 99"):
        load_tradeoff(p)


@pytest.mark.parametrize(
    "extra, match",
    [
        (["--values", "-1"], "--values"),
        (["--values", "0.2", "--runs", "0"], "--runs"),
        (["--sweep", "deflection"], "needs --values"),
        (["--lmi", "lqr"], "--lmi"),
    ],
)
def test_cli_tradeoff_bad_options_exit_2(tmp_path, capsys, extra, match):
    assert main(["tradeoff", "--out", str(tmp_path / "x"), *extra]) == 2
    assert match in capsys.readouterr().err


def test_cli_tradeoff_refuses_an_unwritable_output_before_work(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("")
    assert main(["tradeoff", "--out", str(f)]) == 2
    assert "not a directory" in capsys.readouterr().err
