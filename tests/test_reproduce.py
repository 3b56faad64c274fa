"""reproduce() on a reduced configuration: figures, report rows, agreement with direct library calls."""

from __future__ import annotations

import json
import math
import os
import re

import numpy as np
import pytest

pytest.importorskip("cvxpy")
PIL = pytest.importorskip("PIL.Image")

from suspension import (
    SEED_K,
    HydraulicActuator,
    MasterSlave,
    Passive,
    QuarterCar,
    Uncertainty,
    analysis,
    roads,
    simulate,
)
from suspension.reproduction import DEFAULTS, SEED_CLAIMS, check_config, run_reproduction
from suspension.reproduction.figures import FIGURES

# spec delay 5 ms (so the seed method fails and the published K diverges), short runs, coarse grids
SMALL = dict(
    t_end=0.3,
    delay_sweep_points=3,
    gamma_curve_points=2,
    freq_points=30,
    verify_grid=0,
    seed_check_delay=0.0,
    methods=["wirtinger"],
    ride_runs=6,
    ride_t_end=1.0,
)
CLAIM_IDS = [
    "gamma_min",
    "K",
    "max_deflection",
    "max_tire_ratio",
    "valve",
    "tau_hat",
    "published_K_stable",
    "body_acc_vs_open_loop",
]


@pytest.fixture(scope="module")
def repro(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro")
    rep = run_reproduction(str(out), **SMALL)
    return rep, str(out)


def test_figures_exist_decode_and_are_not_blank(repro):
    rep, out = repro
    assert sorted(rep.report["figures"]) == sorted(f for f, _ in FIGURES.values())
    for fname, _ in FIGURES.values():
        path = os.path.join(out, fname)
        assert os.path.getsize(path) > 0, fname
        with PIL.open(path) as im:
            im.load()
            a = np.asarray(im.convert("L"), dtype=float)
        assert a.shape[0] > 100 and a.shape[1] > 100, fname
        assert a.var() > 0, f"{fname} is blank"


def test_report_json_has_every_row_with_numbers_and_verdicts(repro):
    _, out = repro
    with open(os.path.join(out, "report.json"), encoding="utf-8") as f:
        r = json.load(f)
    rows = {c["id"]: c for c in r["claims"]}
    assert list(rows) == CLAIM_IDS
    for c in rows.values():
        assert isinstance(c["agrees"], bool)
        assert isinstance(c["why"], str)
        assert c["seed"] is not None and c["ours"] is not None, c["id"]
        if not c["agrees"]:
            assert c["why"], f"row {c['id']} disagrees without a reason"
    assert rows["gamma_min"]["seed"] == SEED_CLAIMS["gamma_min"]
    assert rows["K"]["seed"] == pytest.approx(list(SEED_K))
    for k in ("max_deflection", "max_tire_ratio", "valve", "tau_hat"):
        assert isinstance(rows[k]["ours"], float) and math.isfinite(rows[k]["ours"])
    # the seed's method cannot certify 5 ms: said so, with the largest certified delay
    s = r["spec_synthesis"]
    assert s["certified"] is False and s["largest_certified_delay"] > 0
    assert rows["gamma_min"]["agrees"] is False
    # the published K at 5 ms: unstable, and every vertex run diverged
    p = r["published_k"]
    assert p["verdict"] == "unstable" and all(p["runs_diverged"])
    assert rows["published_K_stable"]["agrees"] is False
    # every design carries its verification
    assert r["designs"]
    for d in r["designs"]:
        assert d["verification"]["passed"] is True
        assert d["verification"]["delay_margin"] >= d["run_delay"]
    # against the passive car: the count of vertices at or above 1 and their values, never "some"
    why = rows["body_acc_vs_open_loop"]["why"]
    above = [float(v) for v in re.findall(r"[\d.]+", rows["body_acc_vs_open_loop"]["ours_text"].split("/ passive:")[1])]
    k = sum(v >= 1 for v in above)
    assert "some vertex" not in why
    assert (f"at {k} of {len(above)} vertices" in why) if k else (f"< 1 at all {len(above)} vertices" in why), why
    with open(os.path.join(out, "report.md"), encoding="utf-8") as f:
        md = f.read()
    assert "| claim | seed | ours | agrees |" in md
    for c in rows.values():
        assert c["claim"] in md


def test_numbers_agree_with_direct_library_calls(repro):
    rep, _ = repro
    cfg = rep.config
    car, act = QuarterCar(), HydraulicActuator()
    verts = Uncertainty(cfg["ms_uncertainty"], cfg["mu_uncertainty"]).vertices(car)
    road = roads.bump(cfg["bump_height"], cfg["bump_frequency"], cfg["speed_kmh"] / 3.6)
    P = rep.primary
    assert P is not None
    defl, tire = [], []
    for ms, mu in verts:
        r = simulate(
            car.replace(ms=ms, mu=mu),
            act,
            MasterSlave(P.K, h1=cfg["h1"], gamma_tau=cfg["gamma_tau"]),
            road,
            t_end=cfg["t_end"],
            dt=cfg["dt"],
            delay=P.run_delay,
            decimate=cfg["decimate"],
        )
        defl.append(r.metrics.max_deflection)
        tire.append(r.metrics.max_tire_ratio)
    rows = {c["id"]: c for c in rep.report["claims"]}
    assert rows["max_deflection"]["ours"] == pytest.approx(max(defl), rel=1e-12)
    assert rows["max_tire_ratio"]["ours"] == pytest.approx(max(tire), rel=1e-12)
    # the design itself, redone directly
    from suspension.synthesis import design_master

    d = design_master(
        car,
        act,
        Uncertainty(cfg["ms_uncertainty"], cfg["mu_uncertainty"]),
        delay=P.design.delay,
        zmax=cfg["zmax"],
        umax=cfg["umax"],
        eps=cfg["eps"],
        method=P.method,
        grid=0,
        search_delay=False,
    )
    assert np.allclose(d.K, rows["K"]["ours"], rtol=1e-4, atol=1e-6)
    assert d.gamma == pytest.approx(rows["gamma_min"]["ours"], rel=1e-4)
    # the published K's verdict, from analysis directly
    root = analysis.rightmost_root(car, act, SEED_K, cfg["delay"], *verts[0])
    assert (root.real > 0) == (rep.report["published_k"]["verdict"] == "unstable")
    # the certified-gamma curve, point by point (grid (0, 8 ms] with 2 points: 4 and 8 ms)
    from suspension.errors import InfeasibleDesignError

    cg = rep.report["delay_sweep"]["certified_gamma"]
    assert set(cg) == {"seed", "wirtinger"}
    for m, c in cg.items():
        assert c["delays"] == pytest.approx([0.004, 0.008])
        for t, g in zip(c["delays"], c["gamma"]):
            try:
                ref = design_master(
                    car,
                    act,
                    Uncertainty(cfg["ms_uncertainty"], cfg["mu_uncertainty"]),
                    delay=t,
                    zmax=cfg["zmax"],
                    umax=cfg["umax"],
                    eps=cfg["eps"],
                    method=m,
                    verify=False,
                    search_delay=False,
                ).gamma
            except InfeasibleDesignError:
                ref = None
            assert (g is None) == (ref is None), (m, t, g, ref)
            if ref is not None:
                assert g == pytest.approx(ref, rel=1e-6)
    # the seed's method has no certificate at 4 ms (its limit is ~2.66 ms); Wirtinger has at both
    assert cg["seed"]["gamma"] == [None, None]
    assert all(g is not None for g in cg["wirtinger"]["gamma"])


def test_the_ride_section_agrees_with_direct_monte_carlo_calls(repro):
    """The comfort design joins the designs, and every figure of the ride section is the same as a
    direct ``monte_carlo`` of the same masses and roads (the pool's tasks change nothing)."""
    from suspension import monte_carlo
    from suspension.montecarlo import mass_box
    from suspension.roads import Iso8608
    from suspension.sensors import Sensors
    from suspension.synthesis.shipped import TRADEOFF_FILE
    from suspension.tuning import load_tradeoff

    rep, _ = repro
    cfg, ride = rep.config, rep.report["ride"]
    assert ride["skipped"] == ""
    names = [de.name for de in rep.designs]
    assert "comfort" in names and rep.primary.name == "wirtinger"  # the LMI design stays the primary
    comfort = next(de for de in rep.designs if de.name == "comfort")
    assert comfort.design.certificate and comfort.design.method == "tuned"
    assert comfort.K.tolist() == load_tradeoff(TRADEOFF_FILE, verify=False).comfort.design.K.tolist()
    samples = mass_box(cfg["ride_runs"], seed=0)
    for key, (cls, v) in {"tuned": ("C", 20.0), "rough": ("D", 10.0)}.items():
        rows = ride["roads"][key]["rows"]
        assert set(rows) == {"passive", "comfort", "comfort, 4 sensors", "wirtinger"}
        assert rows["passive"]["median_ratio"] == 1.0
        road = Iso8608(cls, v)
        kw = dict(road=road, t_end=cfg["ride_t_end"], seed=0, progress=False)
        P = monte_carlo(Passive(), samples, delay=None, **kw)
        for name in ("comfort", "wirtinger"):
            # the tuned design runs the authority-aware slave, the LMI design the seed's (docs/model.md 6.4)
            de = next(de for de in rep.designs if de.name == name)
            A = monte_carlo(de.design, samples, delay=0.005, **kw)
            wk = np.median(A.metrics["wk_rms"])
            assert rows[name]["wk_median"] == round(float(wk), 4), (key, name)
            assert rows[name]["median_ratio"] == round(float(wk / np.median(P.metrics["wk_rms"])), 4)
            assert rows[name]["diverged"] == int(A.diverged.sum()) == 0
        # the comfort design on the four default sensors (docs/sensors.md sec. 8)
        de = next(de for de in rep.designs if de.name == "comfort")
        A = monte_carlo(de.design, samples, delay=0.005, sensors=Sensors(), **kw)
        got = rows["comfort, 4 sensors"]
        assert got["wk_median"] == round(float(np.median(A.metrics["wk_rms"])), 4) and got["diverged"] == 0
    # the bump peaks over the passive car's, from stage 3's runs
    for name, ratios in ride["bump_peak_ratio"].items():
        de = next(d for d in rep.designs if d.name == name)
        for i, x in enumerate(ratios):
            ref = rep.run(de.label, i).metrics.peak_acc / rep.run("passive", i).metrics.peak_acc
            assert x == pytest.approx(ref, rel=1e-12)
    t = ride["tradeoff"]
    assert len(t["members"]) == 8 and [p["cs"] for p in t["passive"]][0] == 500.0
    assert (
        t["lmi"][0]["method"] == "wirtinger"
        and t["lmi"][0]["wk_median"] == ride["roads"]["tuned"]["rows"]["wirtinger"]["wk_median"]
    )
    from suspension.reproduction.markdown import markdown

    md = markdown(rep.report)
    assert "## 7. Ride against the passive car" in md and "| 0.24 |" in md and "fig12_ride_tradeoff.png" in md
    assert "runs on the w0 floor |" in md and "A run *on the w0 floor* had at least one step" in md
    # the member whose nonlinear checks failed when the family was tuned is marked, with the reason,
    # read here from the shipped file's JSON; the others say "passed"
    env = json.loads(open(TRADEOFF_FILE).read())
    failed = {
        m["value"]: [f for c in m["checks"] if not c["passed"] for f in c["failures"]]
        for m in env["tradeoff"]["members"]
        if not all(c["passed"] for c in m["checks"])
    }
    assert list(failed) == [0.19]
    rows = [ln for ln in md.splitlines() if re.match(r"^\| 0\.(19|2[0-9]*) \|", ln)]
    assert len(rows) == 8
    for row in rows:
        value = float(row.split("|")[1])
        if value in failed:
            assert "| **FAILED**: ISO 8608 C at 20 m/s: " + failed[value][0] in row
            assert all(reason in row for reason in failed[value])
        else:
            assert row.endswith("| passed |"), row
    assert "FAILED: 1 of 8 members failed their nonlinear checks" in md
    # and `suspension reproduce` exits 3 for it (cli/reproduce.failures)
    from suspension.cli.reproduce import failures

    assert failures(rep.report) == [
        "trade-off member tire load <= 0.19: ISO 8608 C at 20 m/s: 6 runs worse than passive; "
        "ISO 8608 D at 10 m/s: 5 runs worse than passive; ISO 8608 C at 30 m/s: 7 runs worse than passive"
    ]


def test_adaptation_and_plot_helper(repro):
    rep, _ = repro
    a = rep.report["adaptation"]
    assert a["true_valve_tau"] == DEFAULTS["true_valve_tau"]
    assert abs(a["final_tau_hat"] - a["true_valve_tau"]) < abs(a["final_tau_hat"] - 1 / 30)
    fig = rep.plot("fig4")
    assert len(fig.axes) == 4
    import matplotlib.pyplot as plt

    plt.close(fig)


def test_every_figure_through_plot(repro):
    """Reproduction.plot returns a Figure for every figure, like every result's plot() (tests/test_plots.py);
    an unknown name is a ValueError naming it."""
    import matplotlib.pyplot as plt
    from matplotlib.figure import Figure

    rep, _ = repro
    for name in FIGURES:
        fig = rep.plot(name)
        assert isinstance(fig, Figure), (name, type(fig))
        assert any(a.has_data() for a in fig.axes), name
        plt.close(fig)
    with pytest.raises(ValueError, match="'fig99'"):
        rep.plot("fig99")


def test_fig10_keeps_its_legend_off_the_curves_and_the_published_k_under_ours(repro):
    # issue 23: the legend covered the top panel, and a design's curve hid under the published K's
    import matplotlib.pyplot as plt

    rep, _ = repro
    fig = rep.plot("delay")
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    for ax in fig.axes:
        leg = ax.get_legend()
        assert leg is not None and not leg.get_window_extent(r).overlaps(ax.get_window_extent(r))
        lines = {ln.get_label(): ln for ln in ax.lines}
        pub = lines["published K"]
        ours = [ln for lab, ln in lines.items() if lab.startswith("our K")]
        assert ours and pub.get_linestyle() == "--"
        assert all(ln.get_zorder() > pub.get_zorder() and ln.get_linewidth() < pub.get_linewidth() for ln in ours)
    plt.close(fig)


def _numbers(r):
    """The report without its wall times."""
    if isinstance(r, dict):
        return {k: _numbers(v) for k, v in r.items() if k not in ("timing", "seconds", "solve_time")}
    if isinstance(r, list):
        return [_numbers(v) for v in r]
    return r


def test_numbers_and_figures_do_not_depend_on_the_pool(repro, tmp_path):
    """The same configuration run in this process alone (workers=1) and on the process pool: the same
    report.json (wall times aside) and byte-identical figures; nothing of the first run is reused."""
    from suspension.reproduction.markdown import markdown
    from suspension.reproduction.parallel import default_workers
    from suspension.reproduction.run import FIGURE_KEYS

    assert FIGURE_KEYS == list(FIGURES)
    pooled, out = repro
    if default_workers() < 2:  # the fixture ran in-process: run the pool explicitly
        out = str(tmp_path / "pool")
        pooled = run_reproduction(out, workers=2, **SMALL)
    serial = run_reproduction(str(tmp_path / "serial"), workers=1, **SMALL)
    assert serial.report["timing"] and pooled.report["timing"]
    # wall and CPU time, the CPU time over the pool's workers too (issue 23: "ride 0.0" for ~1000 runs)
    for rep_ in (serial, pooled):
        t = rep_.report["timing"]
        assert t["total"] > 0 and t["cpu"] > 0 and "CPU time" in markdown(rep_.report)
    reports = []
    for d in (out, tmp_path / "serial"):
        with open(os.path.join(d, "report.json"), encoding="utf-8") as f:
            reports.append(_numbers(json.load(f)))
    assert reports[0]["designs"] and reports[0]["delay_sweep"]["certified_gamma"]
    assert reports[0] == reports[1]
    for fname, _ in FIGURES.values():
        with open(os.path.join(out, fname), "rb") as f1, open(tmp_path / "serial" / fname, "rb") as f2:
            assert f1.read() == f2.read(), fname


def test_bad_overrides():
    with pytest.raises(ValueError, match="unknown option 'nope'"):
        check_config({"nope": 1})
    with pytest.raises(ValueError, match="delay must be >= 0"):
        check_config({"delay": -0.001})
    with pytest.raises(ValueError, match="unknown method"):
        check_config({"methods": ["magic"]})
    assert check_config({})["delay"] == 0.005


def test_the_design_table_marks_a_marginal_design(repro):
    import copy

    from suspension.reproduction.markdown import markdown

    rep, _ = repro
    r = copy.deepcopy(rep.report)
    flagged = [d["name"] for d in r["designs"] if d["verification"] and d["verification"]["marginal"]]
    assert ("(MARGINAL: " in markdown(r)) == bool(flagged), flagged
    r["designs"][0]["verification"]["marginal"] = ["rightmost root -0.1 1/s, slower than -0.5 1/s"]
    md = markdown(r)
    assert "passed (MARGINAL: rightmost root -0.1 1/s, slower than -0.5 1/s)" in md
