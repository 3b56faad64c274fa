"""report.md: the report dict as markdown."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["markdown"]


def _fmt(v: Any, unit: str = "") -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def _cell(s: Any) -> str:
    return str(s).replace("|", "\\|").replace("\n", " ")


def _synthesis(r: dict[str, Any]) -> list[str]:
    """Section 1. the seed's method at the spec."""
    cfg = r["config"]
    L: list[str] = []
    s = r["spec_synthesis"]
    L += ["## 1. Synthesis at the seed's spec", ""]
    if s.get("certified"):
        L.append(f"The seed's method certifies {cfg['delay'] * 1e3:g} ms with γ = {s['gamma']:.5g}.")
    else:
        lc = s.get("largest_certified_delay")
        L.append(
            f"**The seed's method (Theorem 2, corrected) cannot certify {cfg['delay'] * 1e3:g} ms** "
            f"({s.get('status')}: {s.get('message')}). "
            + (f"The largest certified delay is **{lc * 1e3:.4g} ms**" if lc else "No delay was certified")
            + (
                f"; the largest delay at which the full design (γ bisection and verification) succeeded, on the "
                f"dt grid, is **{s['largest_designed_delay'] * 1e3:.4g} ms**."
                if s.get("largest_designed_delay")
                else "."
            )
        )
    return L


def _claims(r: dict[str, Any]) -> list[str]:
    """Section 2. the claims table."""
    L: list[str] = []
    L += [
        "",
        "## 2. Claims of the seed beside this run",
        "",
        "| claim | seed | ours | agrees | why not / note |",
        "|---|---|---|---|---|",
    ]
    for c in r["claims"]:
        ours = _fmt(c["ours"]) + (f" ({c['ours_text']})" if c.get("ours_text") else "")
        L.append(
            f"| {_cell(c['claim'])} | {_cell(_fmt(c['seed']))} | {_cell(ours)} | {'yes' if c['agrees'] else 'no'} | "
            f"{_cell(c['why'] or '–')} |"
        )
    return L


def _designs(r: dict[str, Any]) -> list[str]:
    """Section 3. the designs and the certified gamma curve."""
    L: list[str] = []
    L += [
        "",
        "## 3. Designs and their verification",
        "",
        "| design | method | delay [ms] | γ | K | certificate | verification |",
        "|---|---|---|---|---|---|---|",
    ]
    for d in r["designs"]:
        v = d["verification"] or {}
        marginal = v.get("marginal") or []
        vt = (
            ("passed" if v.get("passed") else "FAILED")
            + (" (MARGINAL: " + "; ".join(marginal) + ")" if marginal else "")
            + (
                f": worst root {_fmt(v.get('worst_root'))} 1/s, swept H∞ {_fmt(v.get('max_hinf'))}, "
                f"delay margin {_fmt((v.get('delay_margin') or 0) * 1e3)} ms, LMI margin {_fmt(v.get('lmi_margin'))}"
            )
        )
        L.append(
            f"| {d['name']} ({d['role']}) | {d['method']} | {d['design_delay'] * 1e3:.4g} | {_fmt(d['gamma'])} | "
            f"{_fmt(d['K'])} | {'LMI' if d['certificate'] else 'none (direct search)'} | {vt} |"
        )
    for o in r["other_syntheses"]:
        if not o.get("verified"):
            L.append(
                f"| – | {o['method']} | {o['delay'] * 1e3:.4g} | – | – | – | {o.get('status')}: {o.get('message')} |"
            )
    cg = (r.get("delay_sweep") or {}).get("certified_gamma") or {}
    if cg:
        ms_list = next(iter(cg.values()))["delays"]
        L += [
            "",
            "Certified γ against delay (each method re-solved at each delay; – = no certificate):",
            "",
            "| method | " + " | ".join(f"{d * 1e3:.3g} ms" for d in ms_list) + " |",
            "|---|" + "---|" * len(ms_list),
        ]
        for m, c in cg.items():
            L.append(f"| {m} | " + " | ".join("–" if g is None else f"{g:.4g}" for g in c["gamma"]) + " |")
    return L


def _published_and_runs(r: dict[str, Any]) -> list[str]:
    """Section 4-5. the published K and the bump runs."""
    L: list[str] = []
    p = r["published_k"]
    L += [
        "",
        "## 4. The published K",
        "",
        f"K = {_fmt(p['K'])} at {p['delay'] * 1e3:g} ms: **{p['verdict']}** (rightmost root Re "
        f"{_fmt(p['verification']['worst_root'])} 1/s over the mass box; "
        f"delay margin {p['delay_margin'] * 1e3:.4g} ms). "
        "Bump runs: "
        + ", ".join(("diverged at %.3g s" % t) if t is not None else "bounded" for t in p["diverged_at"])
        + ".",
        "",
        "## 5. Bump runs",
        "",
        "| controller | vertex (ms, mu) [kg] | delay [ms] | peak acc [m/s²] | RMS acc [m/s²] | max defl [m] | "
        "max tire ratio | max force [N] | max valve [m] | final τ̂ [s] | diverged at [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for ru in r["runs"]:
        m = ru["metrics"]
        L.append(
            f"| {ru['controller']} | ({ru['vertex'][0]:g}, {ru['vertex'][1]:g}) | {ru['delay'] * 1e3:.3g} | "
            f"{_fmt(m['peak_acc'])} | {_fmt(m['rms_acc'])} | {_fmt(m['max_deflection'])} | "
            f"{_fmt(m['max_tire_ratio'])} | "
            f"{_fmt(m['max_force'])} | {_fmt(m['max_valve'])} | {_fmt(m['final_tau_hat'])} | {_fmt(m['diverged_at'])} |"
        )
    return L


def _adaptation(r: dict[str, Any]) -> list[str]:
    """Section 6. adaptation."""
    a = r["adaptation"]
    if not a:
        return []
    return [
        "",
        "## 6. Adaptation",
        "",
        f"True valve time constant {a['true_valve_tau']:g} s, τ̂(0) = {a['tau_hat0']:.4g} s, design {a['design']}, "
        f"nominal masses: final τ̂ = {_fmt(a['final_tau_hat'])} s, within 2 % of the true value from "
        f"t = {_fmt(a['settle_time_2pct'])} s{' (diverged)' if a['diverged'] else ''}.",
    ]


def _ratio(v: Any, p: Any) -> str:
    return f"{_fmt(v)} ({v / p:.3g}×)" if isinstance(v, (int, float)) and p else _fmt(v)


def _ride_roads(rd: dict[str, Any]) -> list[str]:
    L = [
        "",
        "| road | controller | median Wk RMS [m/s²] (× passive) | runs worse than passive | "
        "p99 max deflection / zmax | p99 max tire-load ratio | max force [N] | diverged | runs on the w0 floor |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, road in rd["roads"].items():
        name = f"ISO {road['class']}, {road['speed']:g} m/s" + (" (tuned on)" if key == "tuned" else " (rougher)")
        for ctl, n in road["rows"].items():
            L.append(
                f"| {name} | {ctl} | {_ratio(n['wk_median'], n['passive_wk_median'])} | "
                f"{n['runs_worse_than_passive'] if ctl != 'passive' else '–'} | {_fmt(n['deflection_p99'])} | "
                f"{_fmt(n['tire_p99'])} | {_fmt(n['max_force']) if ctl != 'passive' else '–'} | {n['diverged']} | "
                f"{n['floor_runs']} |"
            )
    L += [
        "",
        "A run *on the w0 floor* had at least one step with the valve in its no-flow region: the "
        "load pressure beyond the supply pressure on the side the valve opens to, where the orifice "
        "passes no oil and w0 is held at its floor (docs/model.md sec. 3). Such a run asked the "
        "actuator for more than it can give there.",
    ]
    return L


def _ride(r: dict[str, Any]) -> list[str]:
    """Section 7. the ride against the passive car (the comfort design and its trade-off family)."""
    rd = r.get("ride") or {}
    L = ["", "## 7. Ride against the passive car", ""]
    if rd.get("skipped") or not rd:
        return L + [f"Skipped: {rd.get('skipped', 'not run')}."]
    c = rd.get("comfort")
    if c:
        cert = c.get("certify") or {}
        peak = c.get("peak_certify") or cert
        v = c.get("verification") or {}
        how = f"`certify` ({cert.get('method', 'wirtinger')})"
        bounds = (
            f"peak bounds (28)-(29) hold, certified apart at γ {_fmt(peak.get('gamma'))} "
            f"by the {peak.get('method')} LMIs"
            if peak is not cert and peak.get("peak_holds")
            else ("peak bounds (28)-(29) hold" if peak.get("peak_holds") else "without the peak bounds")
        )
        L += [
            f"Comfort design (shipped, `suspension.tune` at {c['delay'] * 1e3:g} ms, verified again in this run): "
            f"K = {_fmt(c['K'])}; certified γ {_fmt(c['gamma'])} over the mass box by {how} "
            f"({bounds}); "
            f"swept H∞ {_fmt(v.get('max_hinf'))}, rightmost root {_fmt(v.get('worst_root'))} 1/s, "
            f"delay margin {_fmt((v.get('delay_margin') or 0) * 1e3)} ms.",
            "",
        ]
    bump = rd.get("bump_peak_ratio") or {}
    if bump:
        L += [
            "Peak body acceleration on the bump over the passive car's, per vertex (stage 3's runs):",
            "",
            "| design | " + " | ".join(f"({a:g}, {b:g})" for a, b in r["vertices"]) + " |",
            "|---|" + "---|" * len(r["vertices"]),
        ]
        L += [f"| {name} | " + " | ".join(_fmt(x) for x in ratios) + " |" for name, ratios in bump.items()]
    n = next(iter(rd["roads"].values()))
    L += [
        "",
        f"ISO 8608 roads, nonlinear Monte Carlo: {n['runs']} runs of {n['t_end']:g} s per controller and road, "
        "masses uniform over the box, each run paired with the passive car on the same masses and road:",
    ]
    L += _ride_roads(rd)
    t = rd["tradeoff"]
    if t["members"]:
        L += [
            "",
            f"Trade-off family (sweep: 3σ {t['sweep'].replace('_', ' ')} bound; figure 12), on the tuned road:",
            "",
            "| bound | γ [1/s] | median Wk RMS [m/s²] (× passive) | p99 deflection / zmax | p99 tire-load ratio "
            "| nonlinear checks |",
            "|---|---|---|---|---|---|",
        ]
        for m in t["members"]:
            p = m["point"]
            L.append(
                f"| {m['value']:g} | {_fmt(m['gamma'])} | {_ratio(p['wk_median'], p['passive_wk_median'])} | "
                f"{_fmt(p['deflection_p99'])} | {_fmt(p['tire_p99'])} | {_checks_cell(m)} |"
            )
        failed = [m for m in t["members"] if m.get("passed") is False]
        if failed:
            L += [
                "",
                f"FAILED: {len(failed)} of {len(t['members'])} members failed their nonlinear checks when the family "
                "was tuned (certified and verified, but worse than the passive car on some runs): "
                + "; ".join(f"{m['value']:g}: {'; '.join(m.get('failures') or ['failed'])}" for m in failed)
                + ".",
            ]
    bad = [k for k, v in rd["verified"].items() if not v["passed"]]
    if bad:
        L += ["", f"Left out: {', '.join(bad)} failed the verification in this run."]
    return L


def _checks_cell(m: dict[str, Any]) -> str:
    """The nonlinear-checks cell of a trade-off member: "passed", "**FAILED**: why", or "-" (not recorded)."""
    if m.get("passed") is None:
        return "-"
    return "passed" if m["passed"] else "**FAILED**: " + "; ".join(m.get("failures") or ["failed"])


def _figures(r: dict[str, Any]) -> list[str]:
    """Section 8. figures, timing."""
    L: list[str] = []
    if r.get("figures"):
        L += ["", "## 8. Figures", ""] + [f"![{f}]({f})" for f in r["figures"]]
    t = dict(r.get("timing", {}))
    if t:
        wall, cpu, workers = t.pop("total", math.nan), t.pop("cpu", math.nan), t.pop("workers", math.nan)
        L += [
            "",
            f"Wall time {wall:.1f} s; CPU time {cpu:.1f} s over the main process and its {workers:.0f} worker "
            "processes. The time the main process waited at each stage [s] (the stages overlap on the "
            "pool: one whose work was done while an earlier one was collected shows about 0): "
            + ", ".join(f"{k} {v:.1f}" for k, v in t.items())
            + ".",
        ]
    return L


def markdown(r: dict[str, Any]) -> str:
    """report.md from the report dict.

    Parameters
    ----------
    r : dict
        The report (:func:`~suspension.reproduction.report.build_report`, or report.json read back).

    Returns
    -------
    str
        The markdown text, ending in a newline.
    """
    cfg = r["config"]
    L = [
        "# Reproduction of the seed's section IV",
        "",
        f"suspension {r['version']}; what the numbers mean: docs/reproduce.md. "
        f"Spec: delay {cfg['delay'] * 1e3:g} ms, mass box ±{cfg['ms_uncertainty']:g} / ±{cfg['mu_uncertainty']:g} kg, "
        f"zmax {cfg['zmax']:g} m, umax {cfg['umax']:g} m·√Pa, ε {cfg['eps']:g}; bump {cfg['bump_height'] * 1e3:g} mm, "
        f"{cfg['bump_frequency']:g} Hz, {cfg['speed_kmh']:g} km/h; runs {cfg['t_end']:g} s at dt {cfg['dt']:g} s.",
        "",
    ]
    for section in (_synthesis, _claims, _designs, _published_and_runs, _adaptation, _ride, _figures):
        L += section(r)
    return "\n".join(L) + "\n"
