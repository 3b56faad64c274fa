"""What every subcommand shares: the exit-status contract, option value types, output-path probes,
the stage lines on stderr and the common options."""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NoReturn

from ..progress import show_bar

__all__ = [
    "PROG",
    "UsageError",
    "Parser",
    "Command",
    "nonneg_float",
    "pos_float",
    "pos_int",
    "nonneg_int",
    "gain",
    "writable_dir",
    "writable_file",
    "need_module",
    "show_progress",
    "stage",
    "add_common",
    "add_master_options",
    "master_for",
]

PROG = "suspension"


class UsageError(Exception):
    """A bad option or config value: exit status 2 with this one-line message."""


#: A negative number, with an exponent too: argparse's own pattern misses "-1e-4", which it then
#: takes for an option, so that "--dt -1e-4" read as "expected one argument".
_NEGATIVE = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")


class Parser(argparse.ArgumentParser):
    """argparse with a one-line error (no usage dump), exit status 2, and negative numbers as values."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = _NEGATIVE

    def error(self, message: str) -> NoReturn:
        """Stop parsing with a one-line error (``main`` prints it and exits with status 2).

        Parameters
        ----------
        message : str
            What argparse found wrong.

        Raises
        ------
        UsageError
            Always, with "<prog>: error: <message>".
        """
        raise UsageError(f"{self.prog}: error: {message}")


@dataclass(frozen=True)
class Command:
    """One subcommand: ``add_arguments(parser)`` declares its options, ``run(args) -> exit status``.

    Parameters
    ----------
    name : str
        The subcommand's name on the command line.
    help : str
        One line for the top-level ``--help``.
    add_arguments : callable
        ``add_arguments(parser)`` declares the subcommand's options on its subparser.
    run : callable
        ``run(args)`` does the work and returns the exit status (:mod:`suspension.cli.exits`: 0 passed, 3 failed its
        own checks; bad input raises :class:`UsageError`, 2).
    description : str
        Longer text of the subcommand's ``--help`` (default: ``help``).
    """

    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: str = ""


def _number(text: str, what: str) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"expected a number ({what}), got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def nonneg_float(text: str) -> float:
    """An option value that must be a finite number >= 0 (argparse ``type=``).

    Parameters
    ----------
    text : str
        The option's text.

    Returns
    -------
    float

    Raises
    ------
    argparse.ArgumentTypeError
        Unless it is a finite number >= 0; argparse reports it as a usage error.
    """
    v = _number(text, ">= 0")
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text}")
    return v


def pos_float(text: str) -> float:
    """An option value that must be a finite number > 0 (argparse ``type=``).

    Parameters
    ----------
    text : str
        The option's text.

    Returns
    -------
    float

    Raises
    ------
    argparse.ArgumentTypeError
        Unless it is a finite number > 0; argparse reports it as a usage error.
    """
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
    """An option value that must be an integer >= 1 (argparse ``type=``).

    Parameters
    ----------
    text : str
        The option's text.

    Returns
    -------
    int

    Raises
    ------
    argparse.ArgumentTypeError
        Unless it is an integer >= 1.
    """
    return _int_at_least(text, 1)


def nonneg_int(text: str) -> int:
    """An option value that must be an integer >= 0 (argparse ``type=``).

    Parameters
    ----------
    text : str
        The option's text.

    Returns
    -------
    int

    Raises
    ------
    argparse.ArgumentTypeError
        Unless it is an integer >= 0.
    """
    return _int_at_least(text, 0)


def gain(text: str) -> list[float] | str:
    """A master gain from "K1,K2,K3,K4,K5" (argparse ``type=``), on x1..x5 [m*sqrt(Pa) per state unit].

    Parameters
    ----------
    text : str
        Five comma-separated finite numbers (spaces are ignored), or "seed" for the
        seed's published K.

    Returns
    -------
    list of float or str
        The five gains, or "seed".

    Raises
    ------
    argparse.ArgumentTypeError
        Unless there are exactly five finite numbers.
    """
    if str(text).strip().lower() == "seed":
        return "seed"
    parts = [p for p in str(text).replace(" ", "").split(",") if p]
    if len(parts) != 5:
        raise argparse.ArgumentTypeError(f"expected 5 comma-separated gains on x1..x5, got {text!r}")
    return [_number(p, "gain") for p in parts]


def writable_dir(path: str) -> str:
    """An output directory, created if needed and checked writable before any work starts.

    A long run that can only fail at the end, when it writes, is refused at the start instead.

    Parameters
    ----------
    path : str
        The directory.

    Returns
    -------
    str
        ``path``.

    Raises
    ------
    UsageError
        If it is a file, or cannot be created or written to.
    """
    from ..errors import OutputPathError
    from ..files import check_output_dir

    try:
        return check_output_dir(path)
    except OutputPathError as e:
        raise UsageError(f"{PROG}: error: {e}") from None


def writable_file(path: str) -> str:
    """An output file whose folder is created if needed and checked writable before any work starts.

    Parameters
    ----------
    path : str
        The file.

    Returns
    -------
    str
        ``path``.

    Raises
    ------
    UsageError
        If the path is a directory, or its folder cannot be created or written to.
    """
    from ..errors import OutputPathError
    from ..files import check_output_file

    try:
        return check_output_file(path)
    except OutputPathError as e:
        raise UsageError(f"{PROG}: error: {e}") from None


def add_master_options(p: argparse.ArgumentParser) -> None:
    """--gain and --design: which master the runs use (default: the package's certified design).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    """
    p.add_argument(
        "--gain",
        type=gain,
        default=None,
        metavar="K1,..,K5",
        help="master gain on x1..x5 [m*sqrt(Pa) per state unit], or 'seed' for the seed's published K "
        "(unstable beyond 3.5 ms); default: the package's certified design for --delay",
    )
    p.add_argument(
        "--design",
        default=None,
        metavar="FILE.json",
        help="a design file written by 'suspension design --out' (its gain, checked on loading), or 'comfort' "
        "for the shipped comfort-tuned design at 5 ms (docs/tuning.md)",
    )


def master_for(args: argparse.Namespace, delay: float, say: Callable[[str], None]) -> Any:
    """The master gain (or design) of a run at ``delay`` [s], from --gain / --design or the default.

    Without either, the package's certified design for the delay is used, never the seed's
    published K silently. A gain given by hand is checked at the delay and a warning names an
    unstable loop; a design used away from its delay warns with its delay margin.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``gain`` and ``design`` are read).
    delay : float
        The delay [s] the runs use.
    say : callable
        The stage-line printer.

    Returns
    -------
    numpy.ndarray or MasterDesign
        What ``MasterSlave`` or ``monte_carlo`` take.
    """
    import warnings

    from ..stepping import check_delay

    check_delay(delay, args.dt)  # a bad delay is bad input, found before any design
    if args.gain is not None and args.design is not None:
        raise UsageError(f"{PROG} {args.command}: error: give --gain or --design, not both")
    if args.design is not None:
        from ..synthesis import COMFORT_FILE, load_design

        d = load_design(COMFORT_FILE if args.design == "comfort" else args.design)
        d.warn_if_delay_differs(delay)
        say(f"master: {d.method} design from {args.design} (gamma {d.gamma:.4g}, verified at {d.delay * 1e3:g} ms)")
        return d
    if args.gain is None:
        from ..synthesis.shipped import default_design

        d = default_design(delay)
        say(
            f"master: the package's certified {d.method} design for {delay * 1e3:g} ms (gamma {d.gamma:.4g}); "
            "--gain or --design to choose another"
        )
        return d
    import numpy as np

    from ..analysis import verify
    from ..controllers import SEED_K

    K = SEED_K if args.gain == "seed" else np.asarray(args.gain, float)
    rep = verify(K, delay=delay, raise_on_fail=False)
    if rep.worst_root >= 0:
        who = "the seed's published K" if args.gain == "seed" else "this gain"
        warnings.warn(
            f"{who} is unstable at {delay * 1e3:g} ms (rightmost root {rep.worst_root:+.3g} 1/s; its "
            f"delay margin is {rep.delay_margin * 1e3:.3g} ms): expect the run to diverge",
            stacklevel=2,
        )
    return K


def need_module(module: str, option: str, extra: str) -> None:
    """Refuse an option whose optional dependency is missing, before any work starts.

    Parameters
    ----------
    module : str
        The module the option needs (e.g. "pandas").
    option : str
        The option, for the message (e.g. "--csv").
    extra : str
        The package extra that installs it (e.g. "pandas").

    Raises
    ------
    UsageError
        Naming the option, the module and the install command.
    """
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise UsageError(
            f"{PROG}: error: {option} needs {module}, which is not installed: pip install 'suspension[{extra}]'"
        )


def show_progress(args: argparse.Namespace) -> bool:
    """Whether to draw progress bars: the API's rule (suspension.progress), --progress True, --quiet False.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``quiet`` and ``progress`` are read).

    Returns
    -------
    bool
    """
    if getattr(args, "quiet", False):
        return False
    return show_bar(True if getattr(args, "progress", False) else None)


def stage(args: argparse.Namespace) -> Callable[[str], None]:
    """A function printing one stage line on stderr (nothing with --quiet).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``command`` and ``quiet`` are read).

    Returns
    -------
    callable
        ``say(line)``: prints "suspension <command>: <line>" on stderr.
    """
    if getattr(args, "quiet", False):
        return lambda s: None
    return lambda s: print(f"{PROG} {args.command}: {s}", file=sys.stderr, flush=True)


def add_common(p: argparse.ArgumentParser) -> None:
    """--config and --quiet, on every subcommand.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    """
    p.add_argument(
        "--config",
        metavar="FILE",
        help="TOML file with the same keys as the long options (underscores; top level or a "
        "[<subcommand>] table); the command line wins",
    )
    p.add_argument("--quiet", action="store_true", help="no stage lines or progress bars on stderr")
    p.add_argument(
        "--progress",
        action="store_true",
        help="progress bars even when stderr is not a terminal (default: only on a terminal)",
    )
    p.add_argument("--debug", action="store_true", help="show the Python traceback of an error")


def add_sensor_options(p: argparse.ArgumentParser) -> None:
    """--sensors and --rate: run the master on sensors (docs/sensors.md sec. 8)."""
    p.add_argument(
        "--sensors",
        default=None,
        metavar="LIST",
        help="run the master on these sensors, comma-separated from deflection, body_acc, wheel_acc, pressure, "
        "spool, with a Kalman filter on the nominal car (docs/sensors.md; default: the full state)",
    )
    p.add_argument(
        "--rate",
        type=pos_float,
        default=None,
        metavar="HZ",
        help="controller rate of --sensors [Hz], a whole divisor of 1/dt (default 1000)",
    )
    p.add_argument(
        "--allow-unverified",
        action="store_true",
        help="run a --sensors loop that fails its decay check over the mass box (docs/sensors.md sec. 9) "
        "with a warning, instead of refusing it",
    )


def sensors_of(args: argparse.Namespace, master: bool) -> Any:
    """The Sensors of --sensors/--rate (None without --sensors).

    Raises
    ------
    ValueError
        For --rate without --sensors, --sensors without the master-slave controller, an
        unknown sensor or a rate whose period is not a whole number of --dt.
    """
    if args.sensors is None:
        if args.rate is not None:
            raise ValueError(f"--rate {args.rate:g} needs --sensors")
        return None
    if not master:
        raise ValueError(f"--sensors needs the master-slave controller, not --controller {args.controller}")
    from ..sensors import Sensors

    names = tuple(n.strip() for n in args.sensors.split(",") if n.strip())
    sensors = Sensors(names) if args.rate is None else Sensors(names, rate=args.rate)
    sensors.steps_per_sample(args.dt)
    return sensors
