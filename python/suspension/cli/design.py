"""``suspension design``: design and verify a master gain (suspension.synthesis)."""

from __future__ import annotations

import argparse
import sys

from .. import defaults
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
    stage,
    writable_file,
)
from .conventions import add_mass_box

__all__ = ["COMMAND"]


def _design_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--method",
        default="wirtinger",
        choices=["seed", "wirtinger", "direct", "brl", "legendre"],
        help="synthesis method: wirtinger (less conservative LMI, certifies the seed's 5 ms), seed (Theorem 2, "
        "corrected; certifies up to about 2.6 ms), direct (structured search, no certificate), brl (delay-free), "
        "legendre (K and its Bessel-Legendre certificate by alternating LMIs, about 25 s; the peak bounds not "
        "imposed) (default: wirtinger)",
    )
    p.add_argument(
        "--order",
        type=pos_int,
        default=1,
        metavar="N",
        help="with --method legendre: the Bessel-Legendre order, 1 to 8 (default 1)",
    )
    p.add_argument(
        "--delay", type=nonneg_float, default=defaults.DELAY, metavar="S", help="input delay tau [s] (seed: 0.005)"
    )
    add_mass_box(p)
    p.add_argument(
        "--zmax", type=pos_float, default=defaults.ZMAX, metavar="M", help="deflection bound [m] (seed: 0.08)"
    )
    p.add_argument(
        "--umax",
        type=pos_float,
        default=defaults.UMAX,
        metavar="M_SQRT_PA",
        help="bound on |K x| [m*sqrt(Pa)] (seed: 1500, printed as N; docs/model.md erratum 13)",
    )
    p.add_argument("--eps", type=pos_float, default=1.0, metavar="EPS", help="energy level epsilon [-] (seed: 1)")
    p.add_argument(
        "--fmax",
        type=pos_float,
        default=None,
        metavar="N",
        help="optional bound on the actuator force S*x5/eta [N] (default: none)",
    )
    p.add_argument(
        "--verify-grid",
        dest="verify_grid",
        type=nonneg_int,
        default=3,
        metavar="N",
        help="mass grid n x n of the verification [-] (default 3)",
    )
    p.add_argument(
        "--out",
        "--json",
        dest="json_out",
        default=None,
        metavar="FILE.json",
        help="write the design file (gain, method, delay, spec, gamma, verification, version) that "
        "'suspension simulate --design' and 'suspension montecarlo --design' read",
    )
    add_common(p)


def _design_run(args: argparse.Namespace) -> int:
    if args.json_out:
        writable_file(args.json_out)
    from ..errors import DesignVerificationError, InfeasibleDesignError, SolverError
    from ..params import HydraulicActuator, QuarterCar, Uncertainty
    from ..synthesis import design_master
    from ..threads import blas_threads

    if args.order != 1 and args.method != "legendre":
        raise UsageError(f"{PROG} design: error: --order {args.order} applies to --method legendre only")
    say = stage(args)
    car = QuarterCar()
    try:
        unc = Uncertainty(args.ms_uncertainty, args.mu_uncertainty)
        unc.vertices(car)
    except ValueError as e:
        raise UsageError(f"{PROG} design: error: {e}") from None
    say(f"synthesis: method {args.method}, delay {args.delay * 1e3:g} ms")
    try:
        with blas_threads(1):
            d = design_master(
                car,
                HydraulicActuator(),
                unc,
                delay=args.delay,
                zmax=args.zmax,
                umax=args.umax,
                eps=args.eps,
                method=args.method,
                fmax=args.fmax,
                grid=args.verify_grid,
                **({"order": args.order} if args.method == "legendre" else {}),
            )
    except (InfeasibleDesignError, DesignVerificationError, SolverError) as e:
        print(f"{PROG} design: {type(e).__name__}: {str(e).splitlines()[0]}", file=sys.stderr)
        if isinstance(e, InfeasibleDesignError) and args.method != "wirtinger":
            print(
                f"{PROG} design: hint: --method wirtinger is less conservative than {args.method} and certifies "
                "longer delays (the seed's 5 ms among them)",
                file=sys.stderr,
            )
        return exits.INTERNAL if isinstance(e, SolverError) else exits.FAILED
    print(d.summary())
    print("K = [" + ", ".join(f"{v:.6g}" for v in d.K) + "]")
    if args.json_out:
        d.save(args.json_out)
        say(f"wrote {args.json_out}")
    return exits.OK


COMMAND = Command(
    "design",
    "design and verify a master gain K",
    _design_args,
    _design_run,
    "Robust H-infinity master synthesis over the mass box with input delay (suspension.synthesis).",
)
