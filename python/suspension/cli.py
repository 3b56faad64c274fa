"""The ``suspension`` console script: ``reproduce``, ``design``, ``simulate`` (and plug-ins).

Every subcommand takes ``--config FILE``: a TOML file whose keys are the
subcommand's long option names with underscores (``t_end = 0.5``), either at
the top level or in a table named after the subcommand (``[reproduce]``).
The command line wins over the file, the file over the defaults (the seed's).

Bad options (an unknown config key, a negative delay, an output path that
cannot be written, ...) exit with status 2 and one line on stderr; a design
that cannot be certified exits with status 1.

Adding a subcommand: append a :class:`Command` to :data:`COMMANDS`, or name a
module in :data:`PLUGIN_MODULES` that defines ``CLI_COMMAND`` - any object
with ``name``, ``help``, ``add_arguments(parser)``, ``run(args) -> int`` and
optionally ``description`` (so the module need not import this one) - for
example ``suspension.montecarlo`` for the later ``montecarlo`` subcommand.
A plug-in module that is absent is skipped; one that fails to import is
skipped with a warning line.  ``--config`` works for plug-ins unchanged: the
keys are the dests of their long options.
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import os
import sys
import tempfile
from dataclasses import dataclass
from typing import Any, Callable, Optional, Sequence

__all__ = ["main", "Command", "COMMANDS", "PLUGIN_MODULES", "UsageError", "build_parser"]

PROG = "suspension"


class UsageError(Exception):
    """A bad option or config value: exit status 2 with this one-line message."""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump) and exit status 2."""

    def error(self, message: str):  # type: ignore[override]
        raise UsageError(f"{self.prog}: error: {message}")


@dataclass(frozen=True)
class Command:
    """One subcommand: ``add_arguments(parser)`` declares its options, ``run(args) -> exit status``."""

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str = ""


# ---------------------------------------------------------------- value types
def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"expected a number ({what}), got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def nonneg_float(text: str) -> float:
    v = _number(text, ">= 0")
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return v


def pos_float(text: str) -> float:
    v = _number(text, "> 0")
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def _int_at_least(text: str, lo: int) -> int:
    try:
        v = int(str(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= {lo}, got {text!r}") from None
    if v < lo:
        raise argparse.ArgumentTypeError(f"must be an integer >= {lo}, got {text}")
    return v


def pos_int(text: str) -> int:
    return _int_at_least(text, 1)


def nonneg_int(text: str) -> int:
    return _int_at_least(text, 0)


def gain(text: str) -> list:
    parts = [p for p in str(text).replace(" ", "").split(",") if p]
    if len(parts) != 5:
        raise argparse.ArgumentTypeError(f"expected 5 comma-separated gains on x1..x5, got {text!r}")
    return [_number(p, "gain") for p in parts]


def _probe_write(d: str, what: str) -> None:
    """Create folder ``d`` if needed and check a file can be written in it (else UsageError)."""
    try:
        os.makedirs(d, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=d, prefix=".write-test-"):
            pass
    except OSError as e:
        raise UsageError(f"{PROG}: error: cannot write {what}: {e.strerror or e}") from None


def _writable_dir(path: str) -> str:
    _probe_write(path, f"to output directory {path!r}")
    return path


def _writable_file(path: str) -> str:
    if os.path.isdir(path):
        raise UsageError(f"{PROG}: error: output file {path!r} is a directory")
    _probe_write(os.path.dirname(os.path.abspath(path)), f"output file {path!r}")
    return path


def _stage(args) -> Callable[[str], None]:
    if getattr(args, "quiet", False):
        return lambda s: None
    return lambda s: print(f"{PROG} {args.command}: {s}", file=sys.stderr, flush=True)


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--config", metavar="FILE",
                   help="TOML file with the same keys as the long options (underscores; top level or a "
                        "[<subcommand>] table); the command line wins")
    p.add_argument("--quiet", action="store_true", help="no stage lines or progress bars on stderr")


# ------------------------------------------------------------------ reproduce
_REPRO_TYPES: dict[str, Callable] = {
    "delay": nonneg_float, "ms_uncertainty": nonneg_float, "mu_uncertainty": nonneg_float,
    "zmax": pos_float, "umax": pos_float, "eps": pos_float, "methods": str, "seed_check_delay": nonneg_float,
    "bump_height": pos_float, "bump_frequency": pos_float, "speed_kmh": pos_float,
    "t_end": pos_float, "dt": pos_float, "decimate": pos_int, "h1": pos_float, "gamma_tau": nonneg_float,
    "true_valve_tau": pos_float, "delay_sweep_max": pos_float, "delay_sweep_points": pos_int,
    "freq_points": pos_int, "verify_grid": nonneg_int, "gamma_curve_points": nonneg_int,
}


def _reproduce_args(p: argparse.ArgumentParser) -> None:
    from .reproduce import DEFAULTS, OPTION_HELP

    p.add_argument("--out", default="results", metavar="DIR",
                   help="output directory for report.md, report.json and the PNG figures (default: results)")
    for key, typ in _REPRO_TYPES.items():
        d = DEFAULTS[key]
        if key == "methods":
            d = ",".join(d)
        p.add_argument("--" + key.replace("_", "-"), dest=key, type=typ, default=d, metavar=_metavar(key),
                       help=OPTION_HELP[key] + "")
    p.add_argument("--figures", dest="figures", action=argparse.BooleanOptionalAction, default=DEFAULTS["figures"],
                   help="write the PNG figures (default: yes; --no-figures for the report only)")
    _add_common(p)


def _metavar(key: str) -> str:
    units = {"delay": "S", "ms_uncertainty": "KG", "mu_uncertainty": "KG", "zmax": "M", "umax": "M_SQRT_PA",
             "eps": "EPS", "methods": "LIST", "seed_check_delay": "S", "bump_height": "M", "bump_frequency": "HZ", "speed_kmh": "KMH",
             "t_end": "S", "dt": "S", "decimate": "N", "h1": "PER_S", "gamma_tau": "GAIN", "true_valve_tau": "S",
             "delay_sweep_max": "S", "delay_sweep_points": "N", "freq_points": "N", "verify_grid": "N", "gamma_curve_points": "N"}
    return units.get(key, key.upper())


def _reproduce_run(args: argparse.Namespace) -> int:
    from .reproduce import DEFAULTS, check_config, run_reproduction

    overrides = {k: getattr(args, k) for k in DEFAULTS}
    try:
        check_config(overrides)
    except ValueError as e:
        raise UsageError(f"{PROG} reproduce: error: {e}") from None
    out = _writable_dir(args.out)
    say = _stage(args)
    say(f"output directory {os.path.abspath(out)}")
    rep = run_reproduction(out, log=say, progress=not args.quiet, **overrides).report
    print(f"report: {os.path.join(out, 'report.md')} and report.json; {len(rep.get('figures', []))} figures")
    for c in rep["claims"]:
        ours = c["ours"]
        if isinstance(ours, list):
            ours = "[" + ", ".join(f"{v:.4g}" for v in ours) + "]"
        elif isinstance(ours, float):
            ours = f"{ours:.4g}"
        print(f"  {'agrees' if c['agrees'] else 'differs'}: {c['claim']}: seed {c['seed']}, ours {ours}")
    print(f"total {rep['timing']['total']:.1f} s")
    return 0


# --------------------------------------------------------------------- design
def _design_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--method", default="seed", choices=["seed", "wirtinger", "direct", "brl"],
                   help="synthesis method: seed (Theorem 2, corrected), wirtinger (less conservative LMI), "
                        "direct (structured search, no certificate), brl (delay-free) (default: seed)")
    p.add_argument("--delay", type=nonneg_float, default=0.005, metavar="S", help="input delay tau [s] (seed: 0.005)")
    p.add_argument("--ms-uncertainty", dest="ms_uncertainty", type=nonneg_float, default=195.0, metavar="KG",
                   help="half-width of the sprung-mass box [kg] (seed: 195)")
    p.add_argument("--mu-uncertainty", dest="mu_uncertainty", type=nonneg_float, default=25.0, metavar="KG",
                   help="half-width of the unsprung-mass box [kg] (seed: 25)")
    p.add_argument("--zmax", type=pos_float, default=0.08, metavar="M", help="deflection bound [m] (seed: 0.08)")
    p.add_argument("--umax", type=pos_float, default=1500.0, metavar="M_SQRT_PA",
                   help="bound on |K x| [m*sqrt(Pa)] (seed: 1500, printed as N; docs/model.md erratum 13)")
    p.add_argument("--eps", type=pos_float, default=1.0, metavar="EPS", help="energy level epsilon [-] (seed: 1)")
    p.add_argument("--fmax", type=pos_float, default=None, metavar="N",
                   help="optional bound on the actuator force S*x5/eta [N] (default: none)")
    p.add_argument("--verify-grid", dest="verify_grid", type=nonneg_int, default=3, metavar="N",
                   help="mass grid n x n of the verification [-] (default 3)")
    p.add_argument("--json", dest="json_out", default=None, metavar="FILE",
                   help="also write K, gamma and the verification to this JSON file")
    _add_common(p)


def _design_run(args: argparse.Namespace) -> int:
    if args.json_out:
        _writable_file(args.json_out)
    from .errors import DesignVerificationError, InfeasibleDesignError, SolverError
    from .params import HydraulicActuator, QuarterCar, Uncertainty
    from .reproduce import _verification_dict, _jsonable, blas_threads
    from .synthesis import design_master

    say = _stage(args)
    car = QuarterCar()
    try:
        unc = Uncertainty(args.ms_uncertainty, args.mu_uncertainty)
        unc.vertices(car)
    except ValueError as e:
        raise UsageError(f"{PROG} design: error: {e}") from None
    say(f"synthesis: method {args.method}, delay {args.delay * 1e3:g} ms")
    try:
        with blas_threads(1):
            d = design_master(car, HydraulicActuator(), unc, delay=args.delay, zmax=args.zmax, umax=args.umax,
                              eps=args.eps, method=args.method, fmax=args.fmax, grid=args.verify_grid)
    except (InfeasibleDesignError, DesignVerificationError, SolverError) as e:
        print(f"{PROG} design: {type(e).__name__}: {str(e).splitlines()[0]}", file=sys.stderr)
        return 1
    print(d.summary())
    print("K = [" + ", ".join(f"{v:.6g}" for v in d.K) + "]")
    if args.json_out:
        with open(args.json_out, "w", encoding="utf-8") as f:
            json.dump(_jsonable({"method": d.method, "delay": d.delay, "gamma": d.gamma, "K": d.K,
                                 "certificate": d.certificate, "status": d.status, "notes": d.notes,
                                 "verification": _verification_dict(d.verification)}), f, indent=1)
        say(f"wrote {args.json_out}")
    return 0


# ------------------------------------------------------------------- simulate
def _simulate_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--controller", default="master-slave", choices=["master-slave", "passive", "closed-valve"],
                   help="master-slave (gain --gain, delay --delay), passive (no actuator) or closed-valve "
                        "(u = 0, the seed's open loop) (default: master-slave)")
    p.add_argument("--gain", type=gain, default=None, metavar="K1,..,K5",
                   help="master gain on x1..x5 [m*sqrt(Pa) per state unit] (default: the seed's published K)")
    p.add_argument("--delay", type=nonneg_float, default=0.005, metavar="S",
                   help="input delay of the master [s], a multiple of --dt (seed: 0.005)")
    p.add_argument("--ms", type=pos_float, default=None, metavar="KG", help="sprung mass [kg] (default 973)")
    p.add_argument("--mu", type=pos_float, default=None, metavar="KG", help="unsprung mass [kg] (default 114)")
    p.add_argument("--valve-tau", dest="valve_tau", type=pos_float, default=1.0 / 30.0, metavar="S",
                   help="true valve time constant [s] (default 1/30)")
    p.add_argument("--bump-height", dest="bump_height", type=pos_float, default=0.06, metavar="M",
                   help="bump height [m] (seed: 0.06)")
    p.add_argument("--bump-frequency", dest="bump_frequency", type=pos_float, default=8.0, metavar="HZ",
                   help="bump frequency [Hz] (seed: 8)")
    p.add_argument("--speed-kmh", dest="speed_kmh", type=pos_float, default=45.0, metavar="KMH",
                   help="vehicle speed [km/h] (seed: 45)")
    p.add_argument("--t-end", dest="t_end", type=pos_float, default=3.0, metavar="S", help="run length [s] (default 3)")
    p.add_argument("--dt", type=pos_float, default=1e-4, metavar="S", help="integration step [s] (default 1e-4)")
    p.add_argument("--h1", type=pos_float, default=200.0, metavar="PER_S", help="slave error decay rate [1/s] (default 200)")
    p.add_argument("--gamma-tau", dest="gamma_tau", type=nonneg_float, default=0.05, metavar="GAIN",
                   help="slave adaptation gain [-] (default 0.05)")
    p.add_argument("--decimate", type=pos_int, default=10, metavar="N", help="keep every n-th sample [-] (default 10)")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="write the trajectory: .csv (t, states, u, force, tau_hat, body_acc) or .npz")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="write a PNG of the run")
    _add_common(p)


def _simulate_run(args: argparse.Namespace) -> int:
    for f in (args.out, args.plot):
        if f:
            _writable_file(f)
    if args.out and not args.out.endswith((".csv", ".npz")):
        raise UsageError(f"{PROG} simulate: error: --out must end in .csv or .npz, got {args.out!r}")
    import numpy as np

    from . import roads
    from .controllers import SEED_K, MasterSlave, Passive, ValveCommand
    from .params import HydraulicActuator, QuarterCar
    from .simulate import simulate

    car = QuarterCar()
    try:
        car = car.replace(ms=args.ms or car.ms, mu=args.mu or car.mu)
        act = HydraulicActuator(tau=args.valve_tau)
        if args.controller == "passive":
            ctl, delay = Passive(), 0.0
        elif args.controller == "closed-valve":
            ctl, delay = ValveCommand(0.0), 0.0
        else:
            ctl = MasterSlave(SEED_K if args.gain is None else args.gain, h1=args.h1, gamma_tau=args.gamma_tau)
            delay = args.delay
        road = roads.bump(args.bump_height, args.bump_frequency, args.speed_kmh / 3.6)
        say = _stage(args)
        say(f"simulating {args.controller} for {args.t_end:g} s at dt {args.dt:g} s, delay {delay * 1e3:g} ms")
        r = simulate(car, act, ctl, road, t_end=args.t_end, dt=args.dt, delay=delay, decimate=args.decimate)
    except ValueError as e:
        raise UsageError(f"{PROG} simulate: error: {e}") from None
    for k, v in r.metrics.as_dict().items():
        print(f"{k} = {v}")
    if r.diverged:
        print(f"diverged at t = {r.diverged_at:.4g} s")
    if args.out:
        cols = np.column_stack([r.t, r.states, r.u, r.force, r.tau_hat, r.body_acc])
        if args.out.endswith(".csv"):
            np.savetxt(args.out, cols, delimiter=",", header="t,x1,x2,x3,x4,x5,x6,u,force,tau_hat,body_acc", comments="")
        else:
            np.savez(args.out, t=r.t, states=r.states, u=r.u, u_desired=r.u_desired, force=r.force,
                     tau_hat=r.tau_hat, body_acc=r.body_acc)
        say(f"wrote {args.out}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        ax = r.plot()
        np.atleast_1d(ax).ravel()[0].figure.savefig(args.plot, dpi=110, bbox_inches="tight")
        say(f"wrote {args.plot}")
    return 0


# ------------------------------------------------------------------- registry
COMMANDS: list = [
    Command("reproduce", "redo the seed's section IV: design, bump runs, figures, report",
            _reproduce_args, _reproduce_run,
            "Synthesis at the seed's spec, the certified designs, bump runs at the four vertices (master-slave, "
            "passive, closed valve, published K), adaptation; writes report.md, report.json and PNG figures "
            "(docs/reproduce.md)."),
    Command("design", "design and verify a master gain K", _design_args, _design_run,
            "Robust H-infinity master synthesis over the mass box with input delay (suspension.synthesis)."),
    Command("simulate", "one bump run of the hydraulic quarter car", _simulate_args, _simulate_run,
            "One closed-loop run over the seed's isolated bump (suspension.simulate)."),
]

#: Modules that may define ``CLI_COMMAND`` (a Command); absent ones are skipped.
PLUGIN_MODULES: list = ["suspension.montecarlo"]


def _commands() -> list:
    cmds = list(COMMANDS)
    names = {c.name for c in cmds}
    for mod in PLUGIN_MODULES:
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError as e:
            if e.name and (e.name == mod or mod.startswith(e.name + ".")):
                continue
            print(f"{PROG}: warning: plug-in {mod} not loaded: {e}", file=sys.stderr)
            continue
        except Exception as e:  # a broken plug-in must not take the other subcommands down
            print(f"{PROG}: warning: plug-in {mod} not loaded: {type(e).__name__}: {e}", file=sys.stderr)
            continue
        c = getattr(m, "CLI_COMMAND", None)
        if c is not None and c.name not in names:
            cmds.append(c)
            names.add(c.name)
    return cmds


def build_parser(commands: Optional[list] = None) -> tuple[argparse.ArgumentParser, dict]:
    from . import __version__

    parser = _Parser(prog=PROG, description="Design, verify and simulate master-slave control of a hydraulic "
                                            "active suspension (after the seed paper, section IV).")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    subs = {}
    for c in commands if commands is not None else _commands():
        sp = sub.add_parser(c.name, help=c.help, description=getattr(c, "description", "") or c.help)
        c.add_arguments(sp)
        subs[c.name] = (c, sp)
    return parser, subs


# --------------------------------------------------------------------- config
def _load_toml(path: str) -> dict:
    try:
        import tomllib  # type: ignore[import-not-found]
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib  # type: ignore[no-redef]
    try:
        with open(path, "rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise UsageError(f"{PROG}: error: config file {path!r} not found") from None
    except OSError as e:
        raise UsageError(f"{PROG}: error: cannot read config file {path!r}: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise UsageError(f"{PROG}: error: config file {path!r} is not valid TOML: {e}") from None


def _config_defaults(path: str, name: str, sp: argparse.ArgumentParser) -> dict:
    data = _load_toml(path)
    names = {c.name for c in COMMANDS} | {name}
    flat = {k: v for k, v in data.items() if not (isinstance(v, dict) and k in names)}
    table = data.get(name, {})
    if not isinstance(table, dict):
        raise UsageError(f"{PROG}: error: config {path!r}: [{name}] must be a table")
    flat.update(table)
    actions = {a.dest: a for a in sp._actions if a.option_strings and a.dest not in ("help", "config")}
    out = {}
    for key, val in flat.items():
        dest = key.replace("-", "_")
        a = actions.get(dest)
        if a is None:
            raise UsageError(f"{PROG} {name}: error: config {path!r}: unknown key {key!r} "
                             f"(known: {', '.join(sorted(actions))})")
        if isinstance(a, (argparse._StoreTrueAction, argparse._StoreFalseAction, argparse.BooleanOptionalAction)):
            if not isinstance(val, bool):
                raise UsageError(f"{PROG} {name}: error: config {path!r}: {key} must be true or false, got {val!r}")
            out[dest] = val
            continue
        if isinstance(val, list):
            val = ",".join(str(v) for v in val)
        if isinstance(val, (dict, bool)):
            raise UsageError(f"{PROG} {name}: error: config {path!r}: bad value for {key}: {val!r}")
        try:
            v = a.type(str(val)) if a.type is not None else str(val)
        except argparse.ArgumentTypeError as e:
            raise UsageError(f"{PROG} {name}: error: config {path!r}: {key}: {e}") from None
        if a.choices is not None and v not in a.choices:
            raise UsageError(f"{PROG} {name}: error: config {path!r}: {key} must be one of {list(a.choices)}, got {v!r}")
        out[dest] = v
    return out


# ----------------------------------------------------------------------- main
def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the console script; returns the exit status (0 ok, 1 failed design/run, 2 bad usage)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        parser, subs = build_parser()
        args = parser.parse_args(argv)
        if not args.command:
            parser.print_help(sys.stderr)
            return 2
        cmd, sp = subs[args.command]
        if getattr(args, "config", None):
            sp.set_defaults(**_config_defaults(args.config, args.command, sp))
            args = parser.parse_args(argv)
        return int(cmd.run(args) or 0)
    except UsageError as e:
        print(str(e).splitlines()[0], file=sys.stderr)
        return 2
    except ValueError as e:  # a library check on an option combination
        print(f"{PROG}: error: {str(e).splitlines()[0] if str(e) else type(e).__name__}", file=sys.stderr)
        return 2
    except BrokenPipeError:  # e.g. piped into `head`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except KeyboardInterrupt:
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # python -m suspension.cli
    sys.exit(main())
