"""The reproduction's report: the seed's claims beside ours, with a verdict and a reason each
(report.json), and the same as markdown (report.md); docs/reproduce.md explains it."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import defaults
from ..controllers import SEED_K
from ..files import write_text
from ..serialize import to_jsonable
from .config import SEED_CLAIMS
from .markdown import markdown
from .result import CLOSED, PASSIVE, DesignEntry, Reproduction, settle_time, verification_dict
from .ride import ride_json

__all__ = ["build_report", "write_report"]

_E_BUMP = "the seed does not print its bump formula (docs/model.md sec. 4, M15 assumed)"


def _max_hinf(de: DesignEntry) -> float:
    v = de.design.verification
    return math.nan if v is None else v.max_hinf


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
        chk_txt = (
            f"; at tau = {chk.run_delay * 1e3:.4g} ms the seed's method gives gamma {chk.design.gamma:.5g} and "
            f"K = [{', '.join(f'{v:.4g}' for v in chk.K)}], within {rel:.1%} of the published K "
            f"(entry-wise), so the published design matches the method at {chk.run_delay * 1e3:.4g} ms, "
            f"not at {tau * 1e3:.4g} ms"
        )
    ms_runs = [rep.runs[(P.label, i)] for i in range(len(rep.vertices))] if P is not None else []
    return _Ctx(rep, spec, ms_runs, [r for r in ms_runs if not r.diverged], chk_txt)


def _claims_gamma_and_k(c: _Ctx) -> list[dict[str, Any]]:
    """The certified gamma at the spec delay and the gain, against the published ones."""
    spec = c.spec
    chk_txt = c.chk_txt
    tau = c.cfg["delay"]
    P = c.rep.primary
    pub = c.rep.published
    seedv = SEED_CLAIMS
    claims: list[dict[str, Any]] = []
    # gamma_min
    best_gamma = P.design.gamma if P is not None else math.nan
    seed_txt = (
        ("certified at %.4g ms, gamma %.5g" % (tau * 1e3, spec["gamma"]))
        if spec.get("certified")
        else (
            "seed method infeasible at %.4g ms; largest certified delay %s"
            % (
                tau * 1e3,
                "%.4g ms" % (spec["largest_certified_delay"] * 1e3) if spec.get("largest_certified_delay") else "none",
            )
        )
    )
    g_ok = spec.get("certified") and abs(spec["gamma"] - seedv["gamma_min"]) <= 0.01 * seedv["gamma_min"]
    claims.append(
        {
            "id": "gamma_min",
            "claim": "minimum guaranteed Hinf level gamma_min at tau = 5 ms",
            "unit": "-",
            "seed": seedv["gamma_min"],
            "ours": best_gamma,
            "ours_text": seed_txt
            + (
                "; used design: %s at %.4g ms, gamma %.5g (swept norm %.4g)"
                % (P.method, P.design.delay * 1e3, P.design.gamma, _max_hinf(P))
                if P is not None
                else ""
            ),
            "agrees": bool(g_ok),
            "why": ""
            if g_ok
            else (
                "the seed's Theorem 2, correctly transcribed, has no solution at the spec delay and the published K "
                "is not even stable there (docs/model.md errata 5, 11); gamma_min = 7.6986 cannot be certified at "
                "that delay. "
                "Our gamma is a certified upper bound of another method or delay" + chk_txt
            ),
        }
    )
    # K
    k_ok = P is not None and np.allclose(P.K, SEED_K, rtol=0.02)
    claims.append(
        {
            "id": "K",
            "claim": "state-feedback gain K",
            "unit": "m*sqrt(Pa) per state unit",
            "seed": seedv["K"],
            "ours": None if P is None else P.K,
            "ours_text": "none certified" if P is None else f"{P.method} at {P.run_delay * 1e3:.4g} ms",
            "agrees": bool(k_ok),
            "why": ""
            if k_ok
            else (
                "the published K is unstable at %.4g ms (rightmost root Re %.4g 1/s, delay margin %.4g ms; "
                "docs/model.md erratum 11), so ours is a different, verified gain"
                % (tau * 1e3, pub["verification"]["worst_root"], pub["delay_margin"] * 1e3)
            )
            + chk_txt,
        }
    )
    return claims


def _claims_bounds(c: _Ctx) -> list[dict[str, Any]]:
    """Deflection, tire load and valve travel on the bump, against the seed's values and bounds."""
    rep = c.rep
    cfg = c.cfg
    verts = c.rep.vertices
    seedv = SEED_CLAIMS
    e_bump = _E_BUMP
    per_design = c.per_design
    meas = c.meas
    claims: list[dict[str, Any]] = []
    # deflection
    dmax = meas("max_deflection")
    d_bound = math.isfinite(dmax) and dmax < cfg["zmax"]
    d_ok = d_bound and abs(dmax - seedv["max_deflection"]) <= 0.15 * seedv["max_deflection"]
    claims.append(
        {
            "id": "max_deflection",
            "claim": "max suspension deflection 0.028 m < zmax 0.08 m",
            "unit": "m",
            "seed": seedv["max_deflection"],
            "bound": cfg["zmax"],
            "ours": dmax,
            "bound_holds": bool(d_bound),
            "ours_text": per_design("max_deflection"),
            "agrees": bool(d_ok),
            "why": ""
            if d_ok
            else (
                ("the bound holds, the value differs: " if d_bound else "the bound is violated: ")
                + f"our K is not the published one (which is unstable at this delay); {e_bump}; "
                "the bound is measured, not certified, for this bump (docs/model.md erratum 10)"
            ),
        }
    )
    # tire load
    tmax = meas("max_tire_ratio")
    t_bound = math.isfinite(tmax) and tmax < 1.0
    t_ok = t_bound and abs(tmax - seedv["max_tire_ratio"]) <= 0.15 * seedv["max_tire_ratio"]
    pas = [rep.runs[(PASSIVE, i)].metrics.max_tire_ratio for i in range(len(verts))]
    claims.append(
        {
            "id": "max_tire_ratio",
            "claim": "max dynamic/static tire load ratio 0.205 < 1",
            "unit": "-",
            "seed": seedv["max_tire_ratio"],
            "bound": 1.0,
            "ours": tmax,
            "bound_holds": bool(t_bound),
            "ours_text": per_design("max_tire_ratio"),
            "agrees": bool(t_ok),
            "why": ""
            if t_ok
            else (
                ("the bound holds, the value differs: " if t_bound else "the bound is violated: ")
                + f"with this bump even the passive car reaches {max(pas):.3g}, so 0.205 needs a gentler bump "
                f"than the one we read from the seed ({e_bump}); our K also differs from the published one"
            ),
        }
    )
    # valve
    vmax = meas("max_valve")
    v_ok = math.isfinite(vmax) and vmax <= seedv["valve_limit"]
    claims.append(
        {
            "id": "valve",
            "claim": "servo-valve displacement within +-0.01 m",
            "unit": "m",
            "seed": seedv["valve_limit"],
            "bound": seedv["valve_limit"],
            "ours": vmax,
            "bound_holds": bool(v_ok),
            "ours_text": per_design("max_valve"),
            "agrees": bool(v_ok),
            "why": "" if v_ok else "the valve leaves +-0.01 m in our runs",
        }
    )
    return claims


def _claims_adaptation(c: _Ctx) -> list[dict[str, Any]]:
    """tau_hat on the bump and in the adaptation run."""
    rep = c.rep
    cfg = c.cfg
    c.cfg["delay"]
    seedv = SEED_CLAIMS
    ms_runs = c.ms_runs
    claims: list[dict[str, Any]] = []
    # tau_hat
    finals = [r.metrics.final_tau_hat for r in ms_runs]
    worst_f = max(finals, key=lambda v: abs(v - seedv["tau_hat_final"])) if finals else math.nan
    th_ok = math.isfinite(worst_f) and abs(worst_f - seedv["tau_hat_final"]) <= 0.03 * seedv["tau_hat_final"]
    ad = rep.adaptation
    ad_txt = (
        ""
        if ad is None
        else (
            f"; with a true valve time constant {cfg['true_valve_tau']:g} s it converges to "
            f"{ad.metrics.final_tau_hat:.4g} s instead (docs/model.md erratum 12)"
        )
    )
    claims.append(
        {
            "id": "tau_hat",
            "claim": "tau_hat settles back at the set value 0.0333 s",
            "unit": "s",
            "seed": seedv["tau_hat_final"],
            "ours": worst_f,
            "ours_text": "final tau_hat at the four vertices (true tau = 1/30 s): "
            + ", ".join(f"{v:.4g}" for v in finals)
            + ad_txt,
            "agrees": bool(th_ok),
            "why": (
                "agrees because the true time constant equals the nominal one; the seed's Fig. 8 excursion is "
                "not reproduced: the corrected law barely moves tau_hat then"
                if th_ok
                else "tau_hat does not return to 0.0333 s"
            )
            + ad_txt,
        }
    )
    return claims


def _claims_stability(c: _Ctx) -> list[dict[str, Any]]:
    """The published K's stability and the body acceleration against the open loop."""
    rep = c.rep
    tau = c.cfg["delay"]
    verts = c.rep.vertices
    P = c.rep.primary
    pub = c.rep.published
    ms_runs = c.ms_runs
    ok_runs = c.ok_runs
    claims: list[dict[str, Any]] = []
    # published K stable at 5 ms
    claims.append(
        {
            "id": "published_K_stable",
            "claim": "the published K meets the requirements with the 5 ms input delay",
            "unit": "-",
            "seed": "stable",
            "ours": pub["verdict"],
            "ours_text": "rightmost root Re %.4g 1/s; delay margin %.4g ms; bump runs %s"
            % (
                pub["verification"]["worst_root"],
                pub["delay_margin"] * 1e3,
                ", ".join("diverged at %.3g s" % t if math.isfinite(t) else "bounded" for t in pub["diverged_at"]),
            ),
            "agrees": bool(pub["stable"]),
            "why": ""
            if pub["stable"]
            else "the delayed loop with the published K has a root in the right half-plane "
            "at %.4g ms (docs/model.md erratum 11)" % (tau * 1e3),
        }
    )
    # smaller body acceleration than the open loop
    if P is not None and ms_runs and len(ok_runs) == len(ms_runs):
        ratios = [
            rep.runs[(P.label, i)].metrics.peak_acc / rep.runs[(CLOSED, i)].metrics.peak_acc for i in range(len(verts))
        ]
        ratios_p = [
            rep.runs[(P.label, i)].metrics.peak_acc / rep.runs[(PASSIVE, i)].metrics.peak_acc for i in range(len(verts))
        ]
        a_ok = max(ratios) < 1.0
        claims.append(
            {
                "id": "body_acc_vs_open_loop",
                "claim": "smaller peak body acceleration than the open loop at every vertex",
                "unit": "-",
                "seed": "< 1",
                "ours": max(ratios),
                "ours_text": "peak |acc| master-slave / closed valve per vertex: "
                + ", ".join(f"{v:.3g}" for v in ratios)
                + "; / passive: "
                + ", ".join(f"{v:.3g}" for v in ratios_p),
                "agrees": bool(a_ok),
                "why": (
                    "agrees against the closed valve (the seed's open loop)"
                    if a_ok
                    else "the master-slave peak is not smaller than the closed valve's at every vertex"
                )
                + "; against the passive car "
                + _vertex_count(ratios_p),
            }
        )

    return claims


def _vertex_count(ratios: list[float]) -> str:
    """How many vertices have a ratio >= 1, with their values: never "some"."""
    above = [f"{v:.3g}" for v in ratios if v >= 1.0]
    if not above:
        return f"the ratio is < 1 at all {len(ratios)} vertices"
    return f"the ratio is >= 1 at {len(above)} of {len(ratios)} vertices ({', '.join(above)})"


def _runs_json(rep: Reproduction) -> list[dict[str, Any]]:
    out = []
    for (lab, i), r in rep.runs.items():
        m = r.metrics
        out.append(
            {
                "controller": lab,
                "vertex": list(rep.vertices[i]),
                "delay": r.delay,
                "diverged": r.diverged,
                "diverged_at": m.diverged_at,
                "metrics": m.as_dict(),
            }
        )
    return out


def _designs_json(rep: Reproduction) -> list[dict[str, Any]]:
    designs = []
    for de in rep.designs:
        d = de.design
        designs.append(
            {
                "name": de.name,
                "label": de.label,
                "role": de.role,
                "method": d.method,
                "design_delay": d.delay,
                "run_delay": de.run_delay,
                "gamma": d.gamma,
                "K": d.K,
                "certificate": d.certificate,
                "status": d.status,
                "solver": d.solver,
                "solve_time": d.solve_time,
                "notes": d.notes,
                "verification": verification_dict(d.verification),
            }
        )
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


def _adaptation_json(rep: Reproduction) -> dict[str, Any] | None:
    ad, cfg, P, car = rep.adaptation, rep.config, rep.primary, rep.car
    if ad is None or P is None:
        return None
    return {
        "true_valve_tau": cfg["true_valve_tau"],
        "tau_hat0": defaults.SLAVE_TAU_HAT0,
        "design": P.name,
        "vertex": [car.ms, car.mu],
        "final_tau_hat": ad.metrics.final_tau_hat,
        "settle_time_2pct": settle_time(ad.t, ad.tau_hat, cfg["true_valve_tau"]),
        "diverged": ad.diverged,
        "metrics": ad.metrics.as_dict(),
    }


def build_report(
    rep: Reproduction, spec: dict[str, Any], other: list[dict[str, Any]], timing: dict[str, float]
) -> dict[str, Any]:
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
    claims = _claims_gamma_and_k(c) + _claims_bounds(c) + _claims_adaptation(c) + _claims_stability(c)
    try:
        version = md.version("suspension")
    except md.PackageNotFoundError:  # pragma: no cover
        version = "unknown"
    P = rep.primary
    return to_jsonable(
        {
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
            "ride": ride_json(rep.ride, rep.designs, rep.runs, PASSIVE, len(rep.vertices)),
            "figures": [],
        }
    )


def write_report(report: dict[str, Any], out_dir: str) -> None:
    """Write report.json and report.md into ``out_dir``.

    Parameters
    ----------
    report : dict
        The report, plain JSON data (:func:`build_report`); NaN or inf are refused.
    out_dir : str
        An existing directory.

    Raises
    ------
    ValueError
        If the report holds a non-finite float (``json.dump(..., allow_nan=False)``).
    """
    text = json.dumps(report, indent=1, allow_nan=False)
    write_text(os.path.join(out_dir, "report.json"), text, "report")
    write_text(os.path.join(out_dir, "report.md"), markdown(report), "report")
