"""``suspension reproduce``: the seed's section IV redone (docs/reproduce.md)."""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from typing import Any

from . import exits
from .common import (
    PROG,
    Command,
    UsageError,
    add_common,
    nonneg_float,
    nonneg_int,
    pos_float,
    pos_int,
    show_progress,
    stage,
    writable_dir,
)

__all__ = ["COMMAND"]


_REPRO_TYPES: dict[str, Callable[[str], Any]] = {
    "delay": nonneg_float,
    "ms_uncertainty": nonneg_float,
    "mu_uncertainty": nonneg_float,
    "zmax": pos_float,
    "umax": pos_float,
    "eps": pos_float,
    "methods": str,
    "seed_check_delay": nonneg_float,
    "bump_height": pos_float,
    "bump_frequency": pos_float,
    "speed_kmh": pos_float,
    "t_end": pos_float,
    "dt": pos_float,
    "decimate": pos_int,
    "h1": pos_float,
    "gamma_tau": nonneg_float,
    "true_valve_tau": pos_float,
    "delay_sweep_max": pos_float,
    "delay_sweep_points": pos_int,
    "freq_points": pos_int,
    "verify_grid": nonneg_int,
    "gamma_curve_points": nonneg_int,
    "ride_runs": pos_int,
    "ride_t_end": pos_float,
    "ride_class": str,
    "ride_speed": pos_float,
    "rough_class": str,
    "rough_speed": pos_float,
}


def _reproduce_args(p: argparse.ArgumentParser) -> None:
    from ..reproduction.config import DEFAULTS, METAVARS, OPTION_HELP

    p.add_argument(
        "--out",
        default="results",
        metavar="DIR",
        help="output directory for report.md, report.json and the PNG figures (default: results)",
    )
    for key, typ in _REPRO_TYPES.items():
        d = DEFAULTS[key]
        if key == "methods":
            d = ",".join(d)
        p.add_argument(
            "--" + key.replace("_", "-"),
            dest=key,
            type=typ,
            default=d,
            metavar=METAVARS.get(key, key.upper()),
            help=OPTION_HELP[key] + "",
        )
    p.add_argument(
        "--figures",
        dest="figures",
        action=argparse.BooleanOptionalAction,
        default=DEFAULTS["figures"],
        help="write the PNG figures (default: yes; --no-figures for the report only)",
    )
    p.add_argument(
        "--comfort",
        dest="comfort",
        action=argparse.BooleanOptionalAction,
        default=DEFAULTS["comfort"],
        help="the ride section: the comfort design and its trade-off family against the passive car (default: yes)",
    )
    p.add_argument(
        "--workers",
        type=nonneg_int,
        default=None,
        metavar="N",
        help="processes for the designs, curves and figures (default: the cores, up to 2; 0 or 1: this process only)",
    )
    add_common(p)


def _reproduce_run(args: argparse.Namespace) -> int:
    from ..reproduction.config import DEFAULTS, check_config
    from ..reproduction.run import run_reproduction

    overrides = {k: getattr(args, k) for k in DEFAULTS}
    try:
        check_config(overrides)
    except ValueError as e:
        raise UsageError(f"{PROG} reproduce: error: {e}") from None
    out = writable_dir(args.out)
    say = stage(args)
    say(f"output directory {os.path.abspath(out)}")
    rep = run_reproduction(out, log=say, progress=show_progress(args), workers=args.workers, **overrides).report
    print(f"report: {os.path.join(out, 'report.md')} and report.json; {len(rep.get('figures', []))} figures")
    for c in rep["claims"]:
        ours = c["ours"]
        if isinstance(ours, list):
            ours = "[" + ", ".join(f"{v:.4g}" for v in ours) + "]"
        elif isinstance(ours, float):
            ours = f"{ours:.4g}"
        print(f"  {'agrees' if c['agrees'] else 'differs'}: {c['claim']}: seed {c['seed']}, ours {ours}")
    t = rep["timing"]
    print(f"total {t['total']:.1f} s wall, {t.get('cpu', float('nan')):.1f} s CPU over every process")
    failed = failures(rep)
    for f in failed:
        print(f"  FAILED: {f}")
    if failed:
        n = len(failed)
        print(
            f"{n} result{'s' if n > 1 else ''} failed {'their' if n > 1 else 'its'} own checks: "
            f"exit status {exits.FAILED}"
        )
    return exits.FAILED if failed else exits.OK


def failures(rep: dict[str, Any]) -> list[str]:
    """What in a reproduction report failed its own checks (exit status 3), one line each.

    A design whose verification failed, and a trade-off member of the ride section whose
    nonlinear checks failed. That the seed's method cannot certify the spec delay is a finding
    of the reproduction, not a failure.

    Parameters
    ----------
    rep : dict
        The report (report.json).

    Returns
    -------
    list of str
    """
    out = [
        f"design {d['name']} failed its verification"
        for d in rep.get("designs", [])
        if d.get("verification") is not None and not d["verification"].get("passed")
    ]
    ride = rep.get("ride") or {}
    out += [f"{k} failed the verification" for k, v in (ride.get("verified") or {}).items() if not v.get("passed")]
    sweep = ((ride.get("tradeoff") or {}).get("sweep") or "").replace("_", " ")
    out += [
        f"trade-off member {sweep} <= {m['value']:g}: {'; '.join(m.get('failures') or ['failed'])}"
        for m in (ride.get("tradeoff") or {}).get("members", [])
        if m.get("passed") is False
    ]
    return out


COMMAND = Command(
    "reproduce",
    "redo the seed's section IV: design, bump runs, figures, report",
    _reproduce_args,
    _reproduce_run,
    "Synthesis at the seed's spec, the certified designs, bump runs at the four vertices (master-slave, passive, "
    "closed valve, published K), adaptation; writes report.md, report.json and PNG figures (docs/reproduce.md).",
)
