"""``suspension tradeoff``: the family of tuned designs from comfort-first to road-holding-first (docs/tuning.md)."""

from __future__ import annotations

import argparse
import os

from .. import defaults
from . import exits
from .common import PROG, Command, UsageError, add_common, pos_float, pos_int, stage, writable_dir

__all__ = ["COMMAND"]


def _floats(text: str) -> list[float]:
    """A comma-separated list of positive numbers."""
    out = []
    for part in [p for p in str(text).replace(" ", "").split(",") if p]:
        try:
            out.append(pos_float(part))
        except argparse.ArgumentTypeError as e:
            raise argparse.ArgumentTypeError(f"in {text!r}: {e}") from None
    if not out:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of numbers, got {text!r}")
    return out


def _methods(text: str) -> list[str]:
    names = [p for p in str(text).replace(" ", "").split(",") if p]
    if names == ["none"]:
        return []
    bad = [n for n in names if n not in ("seed", "wirtinger", "brl", "direct")]
    if bad or not names:
        raise argparse.ArgumentTypeError(
            f"expected 'none' or design methods among seed, wirtinger, brl, direct, got {text!r}"
        )
    return names


def _grid(text: str) -> int:
    """A mass grid n (n x n points, holding the vertices): 0 (the vertices only) or an integer >= 2."""
    try:
        n = int(str(text).strip())
    except ValueError:
        n = -1
    if n < 0 or n == 1:
        raise argparse.ArgumentTypeError(
            f"expected 0 (the vertices only) or an integer >= 2 (points per axis, with the vertices), got {text!r}"
        )
    return n


def _tradeoff_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out",
        default="results/tradeoff",
        metavar="DIR",
        help="output directory for tradeoff.json and tradeoff.png (default: results/tradeoff, beside reproduce's)",
    )
    p.add_argument(
        "--sweep",
        default="tire_load",
        choices=["tire_load", "deflection"],
        help="the swept bound on ISO C at 20 m/s: tire_load (3 sigma tire load over the static load [-]) or "
        "deflection (3 sigma deflection [m]) (default: tire_load)",
    )
    p.add_argument(
        "--values",
        type=_floats,
        default=None,
        metavar="V1,V2,..",
        help="the swept bound's values, comfort-first first: fractions of the static load [-] for tire_load "
        "(default 0.24,0.23,0.22,0.215,0.21,0.205,0.2,0.19), metres [m] for deflection (no default)",
    )
    p.add_argument(
        "--delay", type=pos_float, default=defaults.DELAY, metavar="S", help="input delay tau [s] (seed: 0.005)"
    )
    p.add_argument(
        "--runs", type=pos_int, default=200, metavar="N", help="Monte-Carlo runs per road and design [-] (default 200)"
    )
    p.add_argument(
        "--t-end", dest="t_end", type=pos_float, default=10.0, metavar="S", help="run length [s] (default 10)"
    )
    p.add_argument(
        "--passive-cs",
        dest="passive_cs",
        type=_floats,
        default=None,
        metavar="CS1,..",
        help="passive dampers on the same axes [N s/m] (default 500,750,1095,1500,2000,2500,3000,4000)",
    )
    p.add_argument(
        "--lmi",
        type=_methods,
        default=["wirtinger"],
        metavar="METHODS",
        help="LMI designs on the same axes, comma-separated design methods, or none (default: wirtinger)",
    )
    p.add_argument(
        "--grid",
        type=_grid,
        default=3,
        metavar="N",
        help="mass grid n x n of the tuning, n >= 2 (it holds the vertices), or 0 for the vertices only [-] "
        "(default 3); its memory estimate "
        "must be within the tuner's budget (2 GiB)",
    )
    p.add_argument(
        "--max-evals",
        dest="max_evals",
        type=pos_int,
        default=120,
        metavar="N",
        help="evaluation budget of one start of the tuner [-] (default 120)",
    )
    p.add_argument(
        "--comfort-design",
        dest="comfort_design",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="tune the comfort design first (bump peak <= 0.9 x passive) and start the family from it (default: yes)",
    )
    add_common(p)


def _tradeoff_run(args: argparse.Namespace) -> int:
    from ..tuning.family import PASSIVE_CS, TIRE_RATIOS

    if args.sweep == "deflection" and args.values is None:
        raise UsageError(f"{PROG} tradeoff: error: --sweep deflection needs --values (3 sigma deflections [m])")
    out = writable_dir(args.out)
    json_path, png_path = os.path.join(out, "tradeoff.json"), os.path.join(out, "tradeoff.png")
    say = stage(args)
    import io

    from ..files import write_atomic
    from ..tuning import RoadCheck, default_checks, tradeoff
    from ..tuning.familyfile import save_tradeoff
    from ..tuning.tuner import MEMORY_BUDGET, NoStartError, memory_estimate

    values = args.values or list(TIRE_RATIOS)
    need = memory_estimate(args.grid, 24, 4)  # the tuner's default rule
    if need > MEMORY_BUDGET:
        raise UsageError(
            f"{PROG} tradeoff: error: --grid {args.grid} needs about {need / 2**30:.3g} GiB, more than the tuner's "
            f"memory budget of {MEMORY_BUDGET / 2**30:g} GiB: use a smaller --grid"
        )
    try:
        checks = default_checks(runs=args.runs, t_end=args.t_end, bump_ratio=None)
        road = RoadCheck("C", 20.0, args.runs, args.t_end)
    except ValueError as e:
        raise UsageError(f"{PROG} tradeoff: error: --t-end {args.t_end:g} s: {e}") from None
    say(f"{len(values)} designs, sweep {args.sweep}, delay {args.delay * 1e3:g} ms")
    say(f"Monte Carlo: {args.runs} runs of {args.t_end:g} s per road and design")
    try:
        res = tradeoff(
            values,
            sweep=args.sweep,
            comfort=args.comfort_design,
            checks=checks,
            road=road,
            passive_cs=args.passive_cs or list(PASSIVE_CS),
            lmi_methods=args.lmi,
            delay=args.delay,
            grid=args.grid,
            max_evals=args.max_evals,
        )
    except NoStartError as e:  # the library's message names its starts= argument, which the CLI does not have
        raise UsageError(
            f"{PROG} tradeoff: error: --delay {args.delay:g} s: no LMI design is certified at {e.delay * 1e3:g} ms, "
            "and the tuner starts from one: choose a smaller --delay"
        ) from None
    save_tradeoff(res, json_path)
    buf = io.BytesIO()
    res.plot().savefig(buf, format="png", dpi=110)
    write_atomic(png_path, lambda f: f.write(buf.getvalue()), "trade-off figure")
    every = ([res.comfort] if res.comfort is not None else []) + list(res.members)
    for m in every:
        name = "comfort design" if m is res.comfort else f"{args.sweep} <= {m.value:g}"
        if m.design is None:
            print(f"{name}: no design: {m.error}")
            continue
        pt, failed = m.point, m.failures
        print(
            f"{name}: Wk median {pt['wk_median']:.4f} m/s^2 ({pt['median_ratio']:.3f} x passive), p99 deflection "
            f"{pt['deflection_p99']:.3f} zmax, p99 tire {pt['tire_p99']:.3f}, gamma {m.design.gamma:.4g}"
            f"{'' if m.design.certificate else ' (not certified)'}, "
            + (f"checks FAILED: {'; '.join(failed)}" if failed else "checks passed")
        )
    print(f"wrote {json_path} and {png_path} ({res.seconds:.1f} s)")
    bad = [m for m in every if not m.passed]
    if bad:
        print(f"{len(bad)} of {len(every)} designs failed: exit status {exits.FAILED}")
    return exits.FAILED if bad else exits.OK


COMMAND = Command(
    "tradeoff",
    "tune a family of certified designs from comfort-first to road-holding-first",
    _tradeoff_args,
    _tradeoff_run,
    "Comfort-weighted tuning under the exact delay (suspension.tuning): one design per value of a swept bound, "
    "each certified, verified and checked in the nonlinear Monte Carlo; writes tradeoff.json and tradeoff.png "
    "(comfort against deflection and tire load, with the passive family and the LMI designs).",
)
