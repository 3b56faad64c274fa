"""The reproduction's report: the seed's claims beside ours, with a verdict and a reason each
(report.json), and the same as markdown (report.md); docs/reproduce.md explains it."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Any, Callable, Optional

import numpy as np

from ..controllers import SEED_K
from ..serialize import to_jsonable
from .config import SEED_CLAIMS
from .run import CLOSED, PASSIVE, Reproduction, settle_time, verification_dict

__all__ = ["build_report", "markdown", "write_report"]

_E_BUMP = "the seed does not print its bump formula (docs/model.md sec. 4, M15 assumed)"


def _max_over(runs: list, attr: str) -> float:
    return float(max(getattr(r.metrics, attr) for r in runs))


@dataclass
class _Ctx:
    """What every claim needs: the reproduction, the primary design's runs and the text on the check design."""

    rep: Reproduction
    spec: dict[str, Any]
    ms_runs: list
    ok_runs: list
    chk_txt: str

    @property
    def cfg(self) -> dict[str, Any]:
        return self.rep.config

    def per_design(self, attr: str) -> str:
        parts = []
        for de in self.rep.designs:
            rs = [self.rep.runs[(de.label, i)] for i in range(len(self.rep.vertices))]
            if any(r.diverged for r in rs):
                parts.append(f"{de.name}: diverged")
            else:
                parts.append(f"{de.name}: {_max_over(rs, attr):.4g}")
        return "max over the vertices, " + "; ".join(parts)

    def meas(self, attr: str) -> float:
        ok = self.ok_runs and len(self.ok_runs) == len(self.ms_runs)
        return _max_over(self.ok_runs, attr) if ok else math.nan


def _context(rep: Reproduction, spec: dict[str, Any]) -> _Ctx:
    tau = rep.config["delay"]
    P = rep.primary
    chk = next((de for de in rep.designs if de.role.startswith("seed method at the check")), None)
    chk_txt = ""
    if chk is not None:
        rel = float(np.max(np.abs(chk.K - SEED_K) / np.abs(SEED_K)))
        chk_txt = (f"; at tau = {chk.run_delay * 1e3:.4g} ms the seed's method gives gamma {chk.design.gamma:.5g} and "
                   f"K = [{', '.join(f'{v:.4g}' for v in chk.K)}], within {rel:.1%} of the published K "
                   f"(entry-wise), so the published design matches the method at {chk.run_delay * 1e3:.4g} ms, "
                   f"not at {tau * 1e3:.4g} ms")
    ms_runs = [rep.runs[(P.label, i)] for i in range(len(rep.vertices))] if P is not None else []
    return _Ctx(rep, spec, ms_runs, [r for r in ms_runs if not r.diverged], chk_txt)


def _claims_gamma_and_k(c: _Ctx) -> list[dict[str, Any]]:
    """The certified gamma at the spec delay and the gain, against the published ones."""
    rep, cfg, spec, chk_txt = c.rep, c.cfg, c.spec, c.chk_txt
    tau, verts, P, pub, seedv = cfg["delay"], rep.vertices, rep.primary, rep.published, SEED_CLAIMS
    e_bump, ms_runs, ok_runs, per_design, meas = _E_BUMP, c.ms_runs, c.ok_runs, c.per_design, c.meas
    claims: list[dict[str, Any]] = []
    # gamma_min
    best_gamma = P.design.gamma if P is not None else math.nan
    seed_txt = ("certified at %.4g ms, gamma %.5g" % (tau * 1e3, spec["gamma"])) if spec.get("certified") else (
        "seed method infeasible at %.4g ms; largest certified delay %s" % (
            tau * 1e3, "%.4g ms" % (spec["largest_certified_delay"] * 1e3) if spec.get("largest_certified_delay") else "none"))
    g_ok = spec.get("certified") and abs(spec["gamma"] - seedv["gamma_min"]) <= 0.01 * seedv["gamma_min"]
    claims.append({
        "id": "gamma_min", "claim": "minimum guaranteed Hinf level gamma_min at tau = 5 ms", "unit": "-",
        "seed": seedv["gamma_min"], "ours": best_gamma,
        "ours_text": seed_txt + ("; used design: %s at %.4g ms, gamma %.5g (swept norm %.4g)" % (
            P.method, P.design.delay * 1e3, P.design.gamma, P.design.verification.max_hinf) if P is not None else ""),
        "agrees": bool(g_ok),
        "why": "" if g_ok else (
            "the seed's Theorem 2, correctly transcribed, has no solution at the spec delay and the published K "
            "is not even stable there (docs/model.md errata 5, 11); gamma_min = 7.6986 cannot be certified at that delay. "
            "Our gamma is a certified upper bound of another method or delay" + chk_txt),
    })
    # K
    k_ok = P is not None and np.allclose(P.K, SEED_K, rtol=0.02)
    claims.append({
        "id": "K", "claim": "state-feedback gain K", "unit": "m*sqrt(Pa) per state unit",
        "seed": seedv["K"], "ours": None if P is None else P.K,
        "ours_text": "none certified" if P is None else f"{P.method} at {P.run_delay * 1e3:.4g} ms",
        "agrees": bool(k_ok),
        "why": "" if k_ok else (
            "the published K is unstable at %.4g ms (rightmost root Re %.4g 1/s, delay margin %.4g ms; "
            "docs/model.md erratum 11), so ours is a different, verified gain" % (
                tau * 1e3, pub["verification"]["worst_root"], pub["delay_margin"] * 1e3)) + chk_txt,
    })
    return claims


def _claims_bounds(c: _Ctx) -> list[dict[str, Any]]:
    """Deflection, tire load and valve travel on the bump, against the seed's values and bounds."""
    rep, cfg, spec, chk_txt = c.rep, c.cfg, c.spec, c.chk_txt
    tau, verts, P, pub, seedv = cfg["delay"], rep.vertices, rep.primary, rep.published, SEED_CLAIMS
    e_bump, ms_runs, ok_runs, per_design, meas = _E_BUMP, c.ms_runs, c.ok_runs, c.per_design, c.meas
    claims: list[dict[str, Any]] = []
    # deflection
    dmax = meas("max_deflection")
    d_bound = math.isfinite(dmax) and dmax < cfg["zmax"]
    d_ok = d_bound and abs(dmax - seedv["max_deflection"]) <= 0.15 * seedv["max_deflection"]
    claims.append({
        "id": "max_deflection", "claim": "max suspension deflection 0.028 m < zmax 0.08 m", "unit": "m",
        "seed": seedv["max_deflection"], "bound": cfg["zmax"], "ours": dmax, "bound_holds": bool(d_bound),
        "ours_text": per_design("max_deflection"),
        "agrees": bool(d_ok),
        "why": "" if d_ok else (
            ("the bound holds, the value differs: " if d_bound else "the bound is violated: ")
            + f"our K is not the published one (which is unstable at this delay); {e_bump}; "
              "the bound is measured, not certified, for this bump (docs/model.md erratum 10)"),
    })
    # tire load
    tmax = meas("max_tire_ratio")
    t_bound = math.isfinite(tmax) and tmax < 1.0
    t_ok = t_bound and abs(tmax - seedv["max_tire_ratio"]) <= 0.15 * seedv["max_tire_ratio"]
    pas = [rep.runs[(PASSIVE, i)].metrics.max_tire_ratio for i in range(len(verts))]
    claims.append({
        "id": "max_tire_ratio", "claim": "max dynamic/static tire load ratio 0.205 < 1", "unit": "-",
        "seed": seedv["max_tire_ratio"], "bound": 1.0, "ours": tmax, "bound_holds": bool(t_bound),
        "ours_text": per_design("max_tire_ratio"),
        "agrees": bool(t_ok),
        "why": "" if t_ok else (
            ("the bound holds, the value differs: " if t_bound else "the bound is violated: ")
            + f"with this bump even the passive car reaches {max(pas):.3g}, so 0.205 needs a gentler bump "
              f"than the one we read from the seed ({e_bump}); our K also differs from the published one"),
    })
    # valve
    vmax = meas("max_valve")
    v_ok = math.isfinite(vmax) and vmax <= seedv["valve_limit"]
    claims.append({
        "id": "valve", "claim": "servo-valve displacement within +-0.01 m", "unit": "m",
        "seed": seedv["valve_limit"], "bound": seedv["valve_limit"], "ours": vmax, "bound_holds": bool(v_ok),
        "ours_text": per_design("max_valve"),
        "agrees": bool(v_ok),
        "why": "" if v_ok else "the valve leaves +-0.01 m in our runs",
    })
    return claims


def _claims_adaptation_and_stability(c: _Ctx) -> list[dict[str, Any]]:
    """tau_hat, the published K's stability, the body acceleration."""
    rep, cfg, spec, chk_txt = c.rep, c.cfg, c.spec, c.chk_txt
    tau, verts, P, pub, seedv = cfg["delay"], rep.vertices, rep.primary, rep.published, SEED_CLAIMS
    e_bump, ms_runs, ok_runs, per_design, meas = _E_BUMP, c.ms_runs, c.ok_runs, c.per_design, c.meas
    claims: list[dict[str, Any]] = []
    # tau_hat
    finals = [r.metrics.final_tau_hat for r in ms_runs]
    worst_f = max(finals, key=lambda v: abs(v - seedv["tau_hat_final"])) if finals else math.nan
    th_ok = math.isfinite(worst_f) and abs(worst_f - seedv["tau_hat_final"]) <= 0.03 * seedv["tau_hat_final"]
    ad = rep.adaptation
    ad_txt = "" if ad is None else (
        f"; with a true valve time constant {cfg['true_valve_tau']:g} s it converges to "
        f"{ad.metrics.final_tau_hat:.4g} s instead (docs/model.md erratum 12)")
    claims.append({
        "id": "tau_hat", "claim": "tau_hat settles back at the set value 0.0333 s", "unit": "s",
        "seed": seedv["tau_hat_final"], "ours": worst_f,
        "ours_text": "final tau_hat at the four vertices (true tau = 1/30 s): "
                     + ", ".join(f"{v:.4g}" for v in finals) + ad_txt,
        "agrees": bool(th_ok),
        "why": ("agrees because the true time constant equals the nominal one; the seed's Fig. 8 excursion is "
                "not reproduced: the corrected law barely moves tau_hat then" if th_ok else
                "tau_hat does not return to 0.0333 s") + ad_txt,
    })
    # published K stable at 5 ms
    claims.append({
        "id": "published_K_stable", "claim": "the published K meets the requirements with the 5 ms input delay",
        "unit": "-", "seed": "stable", "ours": pub["verdict"],
        "ours_text": "rightmost root Re %.4g 1/s; delay margin %.4g ms; bump runs %s" % (
            pub["verification"]["worst_root"], pub["delay_margin"] * 1e3,
            ", ".join("diverged at %.3g s" % t if math.isfinite(t) else "bounded" for t in pub["diverged_at"])),
        "agrees": bool(pub["stable"]),
        "why": "" if pub["stable"] else "the delayed loop with the published K has a root in the right half-plane "
                                        "at %.4g ms (docs/model.md erratum 11)" % (tau * 1e3),
    })
    # smaller body acceleration than the open loop
    if ms_runs and len(ok_runs) == len(ms_runs):
        ratios = [rep.runs[(P.label, i)].metrics.peak_acc / rep.runs[(CLOSED, i)].metrics.peak_acc
                  for i in range(len(verts))]
        ratios_p = [rep.runs[(P.label, i)].metrics.peak_acc / rep.runs[(PASSIVE, i)].metrics.peak_acc
                    for i in range(len(verts))]
        a_ok = max(ratios) < 1.0
        claims.append({
            "id": "body_acc_vs_open_loop", "claim": "smaller peak body acceleration than the open loop at every vertex",
            "unit": "-", "seed": "< 1", "ours": max(ratios),
            "ours_text": "peak |acc| master-slave / closed valve per vertex: " + ", ".join(f"{v:.3g}" for v in ratios)
                         + "; / passive: " + ", ".join(f"{v:.3g}" for v in ratios_p),
            "agrees": bool(a_ok),
            "why": ("agrees against the closed valve (the seed's open loop)" if a_ok else
                    "the master-slave peak is not smaller than the closed valve's at every vertex")
                   + ("; against the passive car the ratio is " + ("< 1" if max(ratios_p) < 1 else ">= 1 at some vertex")),
        })

    return claims


def _runs_json(rep: Reproduction) -> list[dict[str, Any]]:
    out = []
    for (lab, i), r in rep.runs.items():
        m = r.metrics
        out.append({"controller": lab, "vertex": list(rep.vertices[i]), "delay": r.delay,
                    "diverged": r.diverged, "diverged_at": m.diverged_at, "metrics": m.as_dict()})
    return out


def _designs_json(rep: Reproduction) -> list[dict[str, Any]]:
    designs = []
    for de in rep.designs:
        d = de.design
        designs.append({
            "name": de.name, "label": de.label, "role": de.role, "method": d.method, "design_delay": d.delay,
            "run_delay": de.run_delay, "gamma": d.gamma, "K": d.K, "certificate": d.certificate,
            "status": d.status, "solver": d.solver, "solve_time": d.solve_time, "notes": d.notes,
            "verification": verification_dict(d.verification),
        })
    return designs


def _sweep_json(rep: Reproduction) -> dict[str, Any]:
    sw = rep.delay_sweep
    sweep = {"delays": sw["delays"]}
    for k, v in sw.items():
        if k == "certified_gamma":
            sweep[k] = v
        elif k != "delays":
            sweep[k] = {"rightmost_root": v["rightmost_root"], "hinf": v["hinf"]}
    return sweep


def _adaptation_json(rep: Reproduction) -> Optional[dict[str, Any]]:
    ad, cfg, P, car = rep.adaptation, rep.config, rep.primary, rep.car
    if ad is None or P is None:
        return None
    return {
        "true_valve_tau": cfg["true_valve_tau"], "tau_hat0": 1.0 / 30.0, "design": P.name,
        "vertex": [car.ms, car.mu], "final_tau_hat": ad.metrics.final_tau_hat,
        "settle_time_2pct": settle_time(ad.t, ad.tau_hat, cfg["true_valve_tau"]),
        "diverged": ad.diverged, "metrics": ad.metrics.as_dict(),
    }


def build_report(rep: Reproduction, spec: dict[str, Any], other: list[dict[str, Any]],
                 timing: dict[str, float]) -> dict[str, Any]:
    """The report as plain data (the content of report.json).

    Parameters
    ----------
    rep : Reproduction
        What the run computed.
    spec : dict
        The outcome of the seed's method at the spec delay.
    other : list of dict
        The outcomes of the other syntheses.
    timing : dict
        Seconds per stage.

    Returns
    -------
    dict
    """
    import importlib.metadata as md

    c = _context(rep, spec)
    claims = _claims_gamma_and_k(c) + _claims_bounds(c) + _claims_adaptation_and_stability(c)
    try:
        version = md.version("suspension")
    except md.PackageNotFoundError:  # pragma: no cover
        version = "unknown"
    P = rep.primary
    return to_jsonable({
        "version": version,
        "config": rep.config,
        "vertices": [list(v) for v in rep.vertices],
        "spec_synthesis": spec,
        "other_syntheses": other,
        "designs": _designs_json(rep),
        "primary_design": None if P is None else P.name,
        "published_k": rep.published,
        "runs": _runs_json(rep),
        "adaptation": _adaptation_json(rep),
        "delay_sweep": _sweep_json(rep),
        "claims": claims,
        "figures": [],
    })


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


def markdown(r: dict[str, Any]) -> str:
    """report.md from the report dict."""
    cfg = r["config"]
    L = ["# Reproduction of the seed's section IV", "",
         f"suspension {r['version']}; what the numbers mean: docs/reproduce.md. "
         f"Spec: delay {cfg['delay'] * 1e3:g} ms, mass box ±{cfg['ms_uncertainty']:g} / ±{cfg['mu_uncertainty']:g} kg, "
         f"zmax {cfg['zmax']:g} m, umax {cfg['umax']:g} m·√Pa, ε {cfg['eps']:g}; bump {cfg['bump_height'] * 1e3:g} mm, "
         f"{cfg['bump_frequency']:g} Hz, {cfg['speed_kmh']:g} km/h; runs {cfg['t_end']:g} s at dt {cfg['dt']:g} s.", ""]
    s = r["spec_synthesis"]
    L += ["## 1. Synthesis at the seed's spec", ""]
    if s.get("certified"):
        L.append(f"The seed's method certifies {cfg['delay'] * 1e3:g} ms with γ = {s['gamma']:.5g}.")
    else:
        lc = s.get("largest_certified_delay")
        L.append(f"**The seed's method (Theorem 2, corrected) cannot certify {cfg['delay'] * 1e3:g} ms** "
                 f"({s.get('status')}: {s.get('message')}). "
                 + (f"The largest certified delay is **{lc * 1e3:.4g} ms**" if lc else "No delay was certified")
                 + (f"; the largest delay at which the full design (γ bisection and verification) succeeded, on the "
                    f"dt grid, is **{s['largest_designed_delay'] * 1e3:.4g} ms**." if s.get("largest_designed_delay") else "."))
    L += ["", "## 2. Claims of the seed beside this run", "",
          "| claim | seed | ours | agrees | why not / note |", "|---|---|---|---|---|"]
    for c in r["claims"]:
        ours = _fmt(c["ours"]) + (f" ({c['ours_text']})" if c.get("ours_text") else "")
        L.append(f"| {_cell(c['claim'])} | {_cell(_fmt(c['seed']))} | {_cell(ours)} | {'yes' if c['agrees'] else 'no'} | "
                 f"{_cell(c['why'] or '–')} |")
    L += ["", "## 3. Designs and their verification", "",
          "| design | method | delay [ms] | γ | K | certificate | verification |", "|---|---|---|---|---|---|---|"]
    for d in r["designs"]:
        v = d["verification"] or {}
        vt = ("passed" if v.get("passed") else "FAILED") + (
            f": worst root {_fmt(v.get('worst_root'))} 1/s, swept H∞ {_fmt(v.get('max_hinf'))}, "
            f"delay margin {_fmt((v.get('delay_margin') or 0) * 1e3)} ms, LMI margin {_fmt(v.get('lmi_margin'))}")
        L.append(f"| {d['name']} ({d['role']}) | {d['method']} | {d['design_delay'] * 1e3:.4g} | {_fmt(d['gamma'])} | "
                 f"{_fmt(d['K'])} | {'LMI' if d['certificate'] else 'none (direct search)'} | {vt} |")
    for o in r["other_syntheses"]:
        if not o.get("verified"):
            L.append(f"| – | {o['method']} | {o['delay'] * 1e3:.4g} | – | – | – | {o.get('status')}: {o.get('message')} |")
    cg = (r.get("delay_sweep") or {}).get("certified_gamma") or {}
    if cg:
        ms_list = next(iter(cg.values()))["delays"]
        L += ["", "Certified γ against delay (each method re-solved at each delay; – = no certificate):", "",
              "| method | " + " | ".join(f"{d * 1e3:.3g} ms" for d in ms_list) + " |",
              "|---|" + "---|" * len(ms_list)]
        for m, c in cg.items():
            L.append(f"| {m} | " + " | ".join("–" if g is None else f"{g:.4g}" for g in c["gamma"]) + " |")
    p = r["published_k"]
    L += ["", "## 4. The published K", "",
          f"K = {_fmt(p['K'])} at {p['delay'] * 1e3:g} ms: **{p['verdict']}** (rightmost root Re "
          f"{_fmt(p['verification']['worst_root'])} 1/s over the mass box; delay margin {p['delay_margin'] * 1e3:.4g} ms). "
          "Bump runs: " + ", ".join(("diverged at %.3g s" % t) if t is not None else "bounded" for t in p["diverged_at"]) + ".",
          "", "## 5. Bump runs", "",
          "| controller | vertex (ms, mu) [kg] | delay [ms] | peak acc [m/s²] | RMS acc [m/s²] | max defl [m] | "
          "max tire ratio | max force [N] | max valve [m] | final τ̂ [s] | diverged at [s] |",
          "|---|---|---|---|---|---|---|---|---|---|---|"]
    for ru in r["runs"]:
        m = ru["metrics"]
        L.append(f"| {ru['controller']} | ({ru['vertex'][0]:g}, {ru['vertex'][1]:g}) | {ru['delay'] * 1e3:.3g} | "
                 f"{_fmt(m['peak_acc'])} | {_fmt(m['rms_acc'])} | {_fmt(m['max_deflection'])} | {_fmt(m['max_tire_ratio'])} | "
                 f"{_fmt(m['max_force'])} | {_fmt(m['max_valve'])} | {_fmt(m['final_tau_hat'])} | {_fmt(m['diverged_at'])} |")
    a = r["adaptation"]
    if a:
        L += ["", "## 6. Adaptation", "",
              f"True valve time constant {a['true_valve_tau']:g} s, τ̂(0) = {a['tau_hat0']:.4g} s, design {a['design']}, "
              f"nominal masses: final τ̂ = {_fmt(a['final_tau_hat'])} s, within 2 % of the true value from "
              f"t = {_fmt(a['settle_time_2pct'])} s{' (diverged)' if a['diverged'] else ''}."]
    if r.get("figures"):
        L += ["", "## 7. Figures", ""] + [f"![{f}]({f})" for f in r["figures"]]
    t = r.get("timing", {})
    if t:
        L += ["", "Timing [s]: " + ", ".join(f"{k} {v:.1f}" for k, v in t.items())]
    return "\n".join(L) + "\n"


def write_report(report: dict[str, Any], out_dir: str) -> None:
    """Write report.json and report.md into ``out_dir``."""
    with open(os.path.join(out_dir, "report.json"), "w", encoding="utf-8") as f:
        json.dump(report, f, indent=1, allow_nan=False)
    with open(os.path.join(out_dir, "report.md"), "w", encoding="utf-8") as f:
        f.write(markdown(report))
