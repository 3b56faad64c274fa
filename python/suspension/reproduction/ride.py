"""The ride section of the reproduction: the comfort design and its trade-off family against the passive car.

The seed judges its master by the H-infinity peak; a suspension engineer judges it by the
ride. This stage takes the comfort-tuned design shipped with the package
(``data/designs/comfort-5ms.json``, ``suspension.tune`` at the seed's spec and 5 ms,
certified and verified) and the trade-off family around it (``tradeoff-5ms.json``), verifies
each design again, and runs every one of them, the LMI design and a family of passive
dampers in the nonlinear Monte Carlo on the road the design was tuned on and on a rougher
one, over the mass box, paired with the passive car on the same masses and roads. Nothing
measured is read from the files: the figures are this run's. The comfort design also joins
the bump runs at the four vertices (stage 3) and the delay sweep (stage 4).

The section is for the seed's spec only (the delay, the mass box and the bounds the files
were tuned for); at another spec it is skipped with the reason, and ``suspension tradeoff``
tunes a family for it.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from .. import analysis as an
from ..controllers import Passive
from ..montecarlo import MonteCarloResult
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from ..roads import Iso8608
from ..sensors import Sensors
from ..synthesis import MasterDesign
from ..synthesis.shipped import COMFORT_DELAY, TRADEOFF_FILE
from ..tuning import CheckRunner, FamilyMember, RoadCheck, Tradeoff
from ..tuning.checks import road_numbers
from ..tuning.familyfile import load_tradeoff
from .config import DEFAULTS

__all__ = [
    "COMFORT",
    "SENSED",
    "queue_ride",
    "queue_lmi",
    "comfort_entry",
    "collect_ride",
    "ride_run",
    "bump_ratios",
    "ride_json",
]

#: The name of the comfort design among the reproduction's designs.
COMFORT = "comfort"
#: The row of the comfort design on the four default sensors.
SENSED = "comfort, 4 sensors"
#: The options the shipped files were tuned for (they must equal the defaults).
_SPEC_KEYS = ("ms_uncertainty", "mu_uncertainty", "zmax", "umax", "eps")


def _skip_reason(cfg: dict[str, Any]) -> str:
    """Why the section cannot run with these options ("" when it can)."""
    if not cfg["comfort"]:
        return "off (comfort = false)"
    differs = [f"{k} = {cfg[k]:g}" for k in _SPEC_KEYS if cfg[k] != DEFAULTS[k]]
    if abs(cfg["delay"] - COMFORT_DELAY) > 1e-12:
        differs.insert(0, f"delay = {cfg['delay'] * 1e3:g} ms")
    if differs:
        return (
            "the shipped comfort design is tuned for the seed's spec (5 ms, +-195/+-25 kg, zmax 0.08 m, "
            f"umax 1500, eps 1); this run has {', '.join(differs)}: tune one with `suspension tradeoff`"
        )
    if not os.path.exists(TRADEOFF_FILE):
        return f"no shipped trade-off file ({os.path.basename(TRADEOFF_FILE)}): run benches/ship_designs.py --comfort"
    return ""


def ride_run(
    car: QuarterCar,
    act: HydraulicActuator,
    unc: Uncertainty,
    delay: float,
    ctrl: Any,
    road: RoadCheck,
    authority: bool = True,
    sensors: Sensors | None = None,
) -> MonteCarloResult:
    """One Monte Carlo of the section (a pool task): a gain, or a passive damper, on an ISO road.

    Parameters
    ----------
    car, act, unc
        The model and the mass box [kg].
    delay : float
        The master's delay [s] (unused for a passive car).
    ctrl : float or numpy.ndarray
        A passive damper cs [N s/m], or a gain (5,) [m*sqrt(Pa) per state unit].
    road : RoadCheck
        The road, the runs, their length and the seed.
    authority : bool
        The authority-aware slave for a gain (docs/model.md sec. 6.4): on for the tuned
        designs (the comfort design and the family), off for the LMI design.
    sensors : Sensors, optional
        Run the gain on these sensors (docs/sensors.md sec. 8) instead of the full state.

    Returns
    -------
    MonteCarloResult
    """
    if np.ndim(ctrl) == 0:
        car, delay, ctrl = car.replace(cs=float(ctrl)), 0.0, Passive()
    runner = CheckRunner(car, act, unc, delay, threads=1)
    samples = runner.samples(road.runs, road.seed)  # the masses of the base car's box, for every damper
    road_ = Iso8608(road.road_class, road.speed)
    return runner.run_mc(ctrl, samples, road_, road.t_end, road.dt, road.seed, authority=authority, sensors=sensors)


def _roads(cfg: dict[str, Any]) -> dict[str, RoadCheck]:
    n, t = cfg["ride_runs"], cfg["ride_t_end"]
    return {
        "tuned": RoadCheck(cfg["ride_class"], cfg["ride_speed"], n, t, dt=cfg["dt"]),
        "rough": RoadCheck(cfg["rough_class"], cfg["rough_speed"], n, t, dt=cfg["dt"]),
    }


def queue_ride(pool: Any, car, act, unc, cfg: dict[str, Any], prio: tuple[int, int]) -> dict[str, Any]:
    """Queue the section's verifications and Monte Carlos (everything that needs only the options).

    Parameters
    ----------
    pool : TaskPool
        The reproduction's pool.
    car, act, unc
        The model and the mass box [kg].
    cfg : dict
        The options.
    prio : (int, int)
        Priorities of the verifications and of the Monte Carlos.

    Returns
    -------
    dict
        "skipped" (the reason, "" when queued), and the family and the tasks.
    """
    why = _skip_reason(cfg)
    if why:
        return {"skipped": why}
    fam = load_tradeoff(TRADEOFF_FILE, verify=False)  # verified below, on the pool
    roads, tau = _roads(cfg), cfg["delay"]
    designs = [("comfort", fam.comfort.design)] if fam.comfort and fam.comfort.design else []
    designs += [(f"member {j}", m.design) for j, m in enumerate(fam.members) if m.design is not None]
    grid = cfg["verify_grid"]
    ver = {
        name: pool.submit(prio[0], an.verify, d.K, car, act, unc, d.delay, d.gamma, grid=grid, raise_on_fail=False)
        for name, d in designs
    }
    mc: dict[tuple[str, str], Any] = {}
    for rk, road in roads.items():
        mc[("passive", rk)] = pool.submit(prio[1], ride_run, car, act, unc, 0.0, car.cs, road)
        if fam.comfort and fam.comfort.design:
            K = fam.comfort.design.K
            mc[("comfort", rk)] = pool.submit(prio[1], ride_run, car, act, unc, tau, K, road)
            # the same gain on the four default sensors (docs/sensors.md sec. 8)
            mc[(SENSED, rk)] = pool.submit(prio[1], ride_run, car, act, unc, tau, K, road, True, Sensors())
    for cs in sorted({float(p["cs"]) for p in fam.passive} - {float(car.cs)}):
        mc[(f"cs {cs:g}", "tuned")] = pool.submit(prio[1], ride_run, car, act, unc, 0.0, cs, roads["tuned"])
    for j, m in enumerate(fam.members):
        if m.design is not None:
            mc[(f"member {j}", "tuned")] = pool.submit(
                prio[1], ride_run, car, act, unc, tau, m.design.K, roads["tuned"]
            )
    return {"skipped": "", "family": fam, "roads": roads, "verify": ver, "mc": mc, "car": car}


def queue_lmi(pool: Any, q: dict[str, Any], act, unc, name: str, K: np.ndarray, delay: float, prio: int) -> None:
    """Queue the LMI design's Monte Carlos once it is known (stage 2).

    Parameters
    ----------
    pool : TaskPool
        The pool.
    q : dict
        What :func:`queue_ride` returned.
    act, unc
        The actuator and the mass box [kg].
    name : str
        The design's name.
    K : numpy.ndarray
        Its gain (5,).
    delay : float
        Its run delay [s].
    prio : int
        Priority.
    """
    if q.get("skipped"):
        return
    q["lmi"] = name
    for rk, road in q["roads"].items():
        q["mc"][(name, rk)] = pool.submit(prio, ride_run, q["car"], act, unc, delay, K, road, False)


def comfort_entry(pool: Any, q: dict[str, Any]) -> tuple[MasterDesign | None, str]:
    """The comfort design once its verification is back (None, with the reason, if it failed).

    Parameters
    ----------
    pool : TaskPool
        The pool.
    q : dict
        What :func:`queue_ride` returned.

    Returns
    -------
    design : MasterDesign or None
    reason : str
    """
    if q.get("skipped"):
        return None, q["skipped"]
    fam: Tradeoff = q["family"]
    if "comfort" not in q["verify"]:
        return None, "the shipped trade-off file has no comfort design"
    rep = pool.result(q["verify"]["comfort"])
    if not rep.passed:
        return None, f"the shipped comfort design fails the verification: {rep.failures[0]}"
    assert fam.comfort is not None and fam.comfort.design is not None
    return fam.comfort.design, ""


def bump_ratios(runs: dict, label: str, passive: str, n: int) -> list[float]:
    """Peak body acceleration of a controller's bump runs over the passive car's, per vertex [-].

    Parameters
    ----------
    runs : dict
        The reproduction's bump runs, keyed by (label, vertex).
    label, passive : str
        The controller's and the passive car's labels.
    n : int
        Number of vertices.

    Returns
    -------
    list of float
    """
    out = []
    for i in range(n):
        a, p = runs[(label, i)], runs[(passive, i)]
        out.append(math.nan if a.diverged else float(a.metrics.peak_acc / p.metrics.peak_acc))
    return out


def _member(m: FamilyMember, point: dict[str, Any]) -> FamilyMember:
    return FamilyMember(m.value, m.design, m.error, m.checks, point)


def collect_ride(pool: Any, q: dict[str, Any], lmi_gamma: float | None) -> dict[str, Any]:
    """The section's numbers and the trade-off with this run's points.

    Parameters
    ----------
    pool : TaskPool
        The pool.
    q : dict
        What :func:`queue_ride` (and :func:`queue_lmi`) queued.
    lmi_gamma : float or None
        The LMI design's certified gamma [1/s].

    Returns
    -------
    dict
        "skipped" (the reason or ""), "roads" (per road: "class", "speed", "runs", "t_end" and
        per controller its figures against the paired passive runs), "verified" (per design:
        passed, failures) and "tradeoff" (a :class:`~suspension.tuning.Tradeoff` with this run's
        points, for the figure).
    """
    if q.get("skipped"):
        return {"skipped": q["skipped"]}
    fam: Tradeoff = q["family"]
    got = {k: pool.result(t) for k, t in q["mc"].items()}
    ver = {k: pool.result(t) for k, t in q["verify"].items()}
    out: dict[str, Any] = {"skipped": "", "roads": {}, "verified": {}}
    for name, rep in ver.items():
        out["verified"][name] = {"passed": bool(rep.passed), "failures": list(rep.failures)}
    for rk, road in q["roads"].items():
        P = got[("passive", rk)]
        rows = {"passive": road_numbers(P, P)}
        for name in ("comfort", SENSED, q.get("lmi")):
            if name is not None and (name, rk) in got:
                rows[name] = road_numbers(got[(name, rk)], P)
        out["roads"][rk] = {
            "class": road.road_class,
            "speed": road.speed,
            "runs": road.runs,
            "t_end": road.t_end,
            "rows": rows,
        }
    P = got[("passive", "tuned")]
    members = tuple(
        _member(m, road_numbers(got[(f"member {j}", "tuned")], P))
        for j, m in enumerate(fam.members)
        if m.design is not None and out["verified"].get(f"member {j}", {}).get("passed")
    )
    passive = tuple(
        {"cs": float(p["cs"]), **road_numbers(got.get((f"cs {float(p['cs']):g}", "tuned"), P), P)} for p in fam.passive
    )
    lmi = q.get("lmi")
    lmi_pts = () if lmi is None else ({"method": lmi, "gamma": lmi_gamma, **out["roads"]["tuned"]["rows"][lmi]},)
    comfort = None
    if fam.comfort is not None and "comfort" in out["roads"]["tuned"]["rows"]:
        comfort = _member(fam.comfort, out["roads"]["tuned"]["rows"]["comfort"])
    out["tradeoff"] = Tradeoff(
        fam.sweep, members, passive, lmi_pts, q["roads"]["tuned"], comfort, fam.seconds, fam.design_seconds
    )
    return out


def ride_json(ride: dict[str, Any], designs: list, runs: dict, passive: str, n_vertices: int) -> dict[str, Any]:
    """The section as plain data (report.json's "ride").

    Parameters
    ----------
    ride : dict
        What :func:`collect_ride` returned.
    designs : list of DesignEntry
        The reproduction's designs (the comfort design among them when it was verified).
    runs : dict
        The bump runs, keyed by (label, vertex).
    passive : str
        The passive car's label.
    n_vertices : int
        Number of vertices.

    Returns
    -------
    dict
    """
    if not ride or ride.get("skipped"):
        return {"skipped": (ride or {}).get("skipped", "not run")}
    t: Tradeoff = ride["tradeoff"]
    out: dict[str, Any] = {"skipped": "", "roads": ride["roads"], "verified": ride["verified"]}
    out["bump_peak_ratio"] = {
        de.name: bump_ratios(runs, de.label, passive, n_vertices) for de in designs if (de.label, 0) in runs
    }
    comfort = next((de for de in designs if de.name == COMFORT), None)
    if comfort is not None:
        d = comfort.design
        out["comfort"] = {
            "K": d.K,
            "gamma": d.gamma,
            "certificate": d.certificate,
            "delay": d.delay,
            "notes": d.notes,
            "certify": (d.spec.get("records") or {}).get("certify"),
            "peak_certify": (d.spec.get("records") or {}).get("peak_certify"),
            "verification": None if d.verification is None else d.verification.as_dict(),
        }
    out["tradeoff"] = {
        "sweep": t.sweep,
        "members": [
            {
                "value": m.value,
                "K": m.design.K,
                "gamma": m.design.gamma,
                "point": m.point,
                "passed": m.passed,
                "failures": list(m.failures),
            }
            for m in t.members
            if m.design is not None
        ],
        "passive": list(t.passive),
        "lmi": list(t.lmi),
    }
    return out
