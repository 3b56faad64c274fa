"""The ``suspension`` console script: ``reproduce``, ``design``, ``simulate``, ``montecarlo``, ``tradeoff``, ``export``.

Every subcommand takes ``--config FILE``: a TOML file whose keys are the
subcommand's long option names with underscores (``t_end = 0.5``), either at
the top level or in a table named after the subcommand (``[reproduce]``).
The command line wins over the file, the file over the defaults (the seed's).

Exit statuses, one scheme for every subcommand (:mod:`suspension.cli.exits`,
docs/reliability.md "Exit codes"): 0 a result that passed its checks; 2 bad
input (an unknown config key, a negative delay, an output path that cannot be
written, ...), with one line on stderr; 3 a result that failed its own checks
(a diverged run, a failed trade-off member, a design with no certificate or a
failed verification); 1 only an internal error (a bug, a failed solver, a full
disk); 130 Ctrl-C.

Adding a subcommand: a module in this package that defines ``COMMAND`` (a
:class:`~suspension.cli.common.Command`), listed in :data:`COMMANDS`. Library
code never imports this package.
"""

from __future__ import annotations

import argparse
import os
import sys
import traceback
import warnings
from collections.abc import Sequence
from typing import Any

from ..errors import DesignVerificationError, InfeasibleDesignError, SuspensionError
from ..serialize import read_capped
from . import design, exits, export, montecarlo, reproduce, simulate, tradeoff
from .common import PROG, Command, Parser, UsageError

__all__ = ["main", "COMMANDS", "build_parser"]

#: The subcommands, in the order of ``--help``.
COMMANDS: list[Command] = [
    reproduce.COMMAND,
    design.COMMAND,
    simulate.COMMAND,
    montecarlo.COMMAND,
    tradeoff.COMMAND,
    export.COMMAND,
]


def build_parser(commands: list[Command] | None = None) -> tuple[argparse.ArgumentParser, dict[str, Any]]:
    """The top-level parser and, per subcommand name, (Command, its subparser).

    Parameters
    ----------
    commands : list of Command, optional
        The subcommands (default :data:`COMMANDS`).

    Returns
    -------
    parser : argparse.ArgumentParser
        The top-level parser.
    subparsers : dict of str to (Command, argparse.ArgumentParser)
        Per subcommand name, the command and its subparser.
    """
    from .._version import __version__

    parser = Parser(
        prog=PROG,
        description="Design, verify and simulate master-slave control of a hydraulic "
        "active suspension (after the seed paper, section IV).",
        epilog=exits.EPILOG,
    )
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    parser.add_argument("--debug", action="store_true", help="show the Python traceback of an error")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    subs = {}
    for c in commands if commands is not None else COMMANDS:
        sp = sub.add_parser(
            c.name, help=c.help, description=getattr(c, "description", "") or c.help, epilog=exits.EPILOG
        )
        c.add_arguments(sp)
        subs[c.name] = (c, sp)
    return parser, subs


def _load_toml(path: str) -> dict:
    try:
        import tomllib  # type: ignore[import-not-found]
    except ModuleNotFoundError:  # Python < 3.11
        import tomli as tomllib  # type: ignore[no-redef, import-not-found, unused-ignore]
    try:
        data = read_capped(path, "config file")  # /dev/zero or a runaway file: refused before reading it all
    except ValueError as e:
        raise UsageError(f"{PROG}: error: {e}") from None
    try:
        return tomllib.loads(data.decode("utf-8"))
    except RecursionError:
        raise UsageError(f"{PROG}: error: config file {path!r} is nested too deeply to be read") from None
    except UnicodeDecodeError as e:
        raise UsageError(
            f"{PROG}: error: config file {path!r} is not UTF-8 text (TOML): {e.reason} at byte {e.start}"
        ) from None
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
    out: dict[str, Any] = {}
    for key, val in flat.items():
        dest = key.replace("-", "_")
        a = actions.get(dest)
        if a is None:
            raise UsageError(
                f"{PROG} {name}: error: config {path!r}: unknown key {key!r} (known: {', '.join(sorted(actions))})"
            )
        if isinstance(a, (argparse._StoreTrueAction, argparse._StoreFalseAction, argparse.BooleanOptionalAction)):
            if not isinstance(val, bool):
                raise UsageError(f"{PROG} {name}: error: config {path!r}: {key} must be true or false, got {val!r}")
            out[dest] = val
            continue
        if isinstance(val, list):
            val = ",".join(str(v) for v in val)
        if isinstance(val, (dict, bool)):
            raise UsageError(f"{PROG} {name}: error: config {path!r}: bad value for {key}: {val!r}")
        conv: Any = a.type
        try:
            v = conv(str(val)) if conv is not None else str(val)
        except argparse.ArgumentTypeError as e:
            raise UsageError(f"{PROG} {name}: error: config {path!r}: {key}: {e}") from None
        if a.choices is not None and v not in a.choices:
            raise UsageError(
                f"{PROG} {name}: error: config {path!r}: {key} must be one of {list(a.choices)}, got {v!r}"
            )
        out[dest] = v
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script.

    Every exception becomes one line on stderr and an exit status, never a traceback:
    bad input (a usage error, a ValueError of a library check) exits 2, a design with no
    certificate or a failed verification 3 (like a subcommand's result that failed its
    checks), an internal error (a failed solver, an OSError such as a full disk, a bug) 1,
    Ctrl-C 130 (:mod:`suspension.cli.exits`).

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0 a result that passed, 2 bad input, 3 a result that failed its own
        checks, 1 an internal error, 130 interrupted.
        ``--debug`` anywhere on the line also prints the traceback.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    try:
        return _run(argv)
    except BaseException as e:
        if isinstance(e, SystemExit):  # --help, --version
            return int(e.code or 0) if isinstance(e.code, int) else 0
        if debug and not isinstance(e, BrokenPipeError):
            traceback.print_exc()
        return _exit_status(e)


def _one_line_warning(
    message: Any, category: Any, filename: str, lineno: int, file: Any = None, line: Any = None
) -> None:
    print(f"{PROG}: warning: {message}", file=sys.stderr)


def _run(argv: list[str]) -> int:
    warnings.showwarning = _one_line_warning  # a warning is one line on stderr, not a source listing
    parser, subs = build_parser()
    args = parser.parse_args(argv)
    if not args.command:
        parser.print_help(sys.stderr)
        return exits.USAGE
    cmd, sp = subs[args.command]
    if getattr(args, "config", None):
        sp.set_defaults(**_config_defaults(args.config, args.command, sp))
        args = parser.parse_args(argv)
    return int(cmd.run(args) or 0)


def _one_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0] if text else type(e).__name__


def _exit_status(e: BaseException) -> int:
    """One line on stderr and the exit status: 2 bad input, 3 failed checks, 1 internal, 130 Ctrl-C, 0 a closed pipe."""
    if isinstance(e, BrokenPipeError):  # e.g. piped into `head`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    if isinstance(e, KeyboardInterrupt):
        print(f"{PROG}: interrupted{': ' + _one_line(e) if str(e) else ''}", file=sys.stderr)
        return exits.INTERRUPTED
    if isinstance(e, UsageError):
        print(_one_line(e), file=sys.stderr)
        return exits.USAGE
    if isinstance(e, ValueError):  # a library check on an option combination
        print(f"{PROG}: error: {_one_line(e)}", file=sys.stderr)
        return exits.USAGE
    if isinstance(e, (InfeasibleDesignError, DesignVerificationError)):  # the result failed its own checks
        print(f"{PROG}: {type(e).__name__}: {_one_line(e)}", file=sys.stderr)
        return exits.FAILED
    if isinstance(e, (SuspensionError, OSError, MemoryError)):
        print(f"{PROG}: {type(e).__name__}: {_one_line(e)}", file=sys.stderr)
        return exits.INTERNAL
    print(
        f"{PROG}: internal error ({type(e).__name__}: {_one_line(e)}); run again with --debug for the "
        "traceback and please report it",
        file=sys.stderr,
    )
    return exits.INTERNAL
