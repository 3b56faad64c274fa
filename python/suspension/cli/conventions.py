"""What the subcommands share beyond the common options: one vehicle speed (``--speed`` in m/s,
or ``--speed-kmh``), the run length and step, the mass box, and the line that names the master a
run used (the shipped design or a design file, with its checksum), and the road preview of the
full-state master (``--preview-time``, ``--preview-noise``, ``--preview-speed-error``)."""

from __future__ import annotations

import argparse
from typing import Any

from .common import PROG, UsageError, nonneg_float, pos_float

__all__ = [
    "add_speed_options",
    "add_run_length",
    "add_mass_box",
    "add_preview_options",
    "speed_of",
    "master_source",
    "preview_of",
]


def add_speed_options(p: argparse.ArgumentParser, default_help: str) -> None:
    """--speed [m/s] and --speed-kmh [km/h]: one vehicle speed, in either unit (not both).

    Every subcommand takes the speed in m/s (SI, as the API); ``--speed-kmh`` is the same
    speed in km/h, kept for older scripts of ``suspension simulate``.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    default_help : str
        What the default is, for the help text.
    """
    g = p.add_mutually_exclusive_group()
    g.add_argument("--speed", type=pos_float, default=None, metavar="M/S", help=f"vehicle speed [m/s] ({default_help})")
    g.add_argument(
        "--speed-kmh",
        dest="speed_kmh",
        type=pos_float,
        default=None,
        metavar="KMH",
        help="instead of --speed: the vehicle speed in [km/h] (45 km/h = 12.5 m/s)",
    )


def add_run_length(p: argparse.ArgumentParser, t_end: float = 3.0) -> None:
    """--t-end [s] and --dt [s]: how long a run is and its integration step.

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    t_end : float, optional
        The default run length [s].
    """
    p.add_argument(
        "--t-end", dest="t_end", type=pos_float, default=t_end, metavar="S", help=f"run length [s] (default {t_end:g})"
    )
    p.add_argument("--dt", type=pos_float, default=1e-4, metavar="S", help="integration step [s] (default 1e-4)")


def add_mass_box(p: argparse.ArgumentParser) -> None:
    """--ms-uncertainty and --mu-uncertainty [kg]: the half-widths of the mass box (the seed's by default).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    """
    from .. import defaults

    for name, mass, seed in (("ms", "sprung", defaults.MS_UNCERTAINTY), ("mu", "unsprung", defaults.MU_UNCERTAINTY)):
        p.add_argument(
            f"--{name}-uncertainty",
            dest=f"{name}_uncertainty",
            type=nonneg_float,
            default=seed,
            metavar="KG",
            help=f"half-width of the {mass}-mass box [kg] (seed: {seed:g})",
        )


def speed_of(args: argparse.Namespace) -> float | None:
    """The vehicle speed [m/s] of --speed or --speed-kmh (None if neither is given).

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``speed`` and ``speed_kmh`` are read).

    Returns
    -------
    float or None

    Raises
    ------
    UsageError
        If both are given (a config file can set one and the command line the other).
    """
    from .. import defaults

    if args.speed is not None and args.speed_kmh is not None:
        raise UsageError(f"{PROG} {args.command}: error: give --speed [m/s] or --speed-kmh [km/h], not both")
    if args.speed_kmh is not None:
        return float(args.speed_kmh) * defaults.KMH
    return None if args.speed is None else float(args.speed)


def master_source(args: argparse.Namespace, delay: float, master: Any) -> str:
    """Which master a run used, in one line: the shipped design, a design file, a gain.

    A design read from a file is named with the checksum its file records (the ``sha256``
    that loading checked); a design made in this process with the checksum of its content,
    computed as a design file would record it.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``gain`` and ``design`` are read).
    delay : float
        The delay [s] of the run.
    master : numpy.ndarray or MasterDesign
        What :func:`master_for` returned.

    Returns
    -------
    str
        E.g. "the shipped wirtinger design for 5 ms (seed-spec-5ms.json, sha256 1a2b3c4d5e6f)".
    """
    import os

    from ..serialize import checksum, read_json_file
    from ..synthesis import COMFORT_FILE
    from ..synthesis.result import design_to_dict
    from ..synthesis.shipped import DESIGN_DIR, shipped_name

    if not hasattr(master, "method"):
        K = ", ".join(f"{v:.6g}" for v in master)
        return ("the seed's published K" if args.gain == "seed" else "the gain of --gain") + f" K = [{K}]"

    def recorded(path: str) -> str:
        return str(read_json_file(path, "design file").get("sha256", ""))[:12]

    if args.design == "comfort":
        return f"the shipped comfort design ({os.path.basename(COMFORT_FILE)}, sha256 {recorded(COMFORT_FILE)})"
    if args.design is not None:
        return f"{master.method} design file {args.design} (sha256 {recorded(args.design)})"
    ours = checksum(design_to_dict(master))[:12]
    path = os.path.join(DESIGN_DIR, shipped_name(delay))
    if os.path.exists(path) and master.delay == delay:
        name = shipped_name(delay)
        return f"the shipped {master.method} design for {delay * 1e3:g} ms ({name}, sha256 {recorded(path)})"
    if master.delay != delay:
        return (
            f"the shipped {master.method} design for {master.delay * 1e3:g} ms "
            f"({shipped_name(master.delay)}, sha256 {recorded(os.path.join(DESIGN_DIR, shipped_name(master.delay)))}), "
            f"verified at {delay * 1e3:g} ms"
        )
    return f"a {master.method} design made now for {delay * 1e3:g} ms (none is shipped for it; sha256 {ours})"


def add_preview_options(p: argparse.ArgumentParser) -> None:
    """The road preview of the full-state master (docs/preview.md sec. 6).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The subcommand's parser.
    """
    p.add_argument(
        "--preview-time",
        dest="preview_time",
        type=pos_float,
        default=None,
        metavar="S",
        help="road preview tp [s] for the full-state master, best with --design comfort (the default H-infinity "
        "design diverges on the bump with it; docs/preview.md sec. 6)",
    )
    p.add_argument(
        "--preview-noise", dest="preview_noise", type=nonneg_float, default=0.0, metavar="M",
        help="with --preview-time: height noise RMS of the preview [m] (default 0)",
    )  # fmt: skip
    p.add_argument(
        "--preview-speed-error", dest="preview_speed_error", type=float, default=0.0, metavar="E",
        help="with --preview-time: relative error of the speed estimate [-] (default 0)",
    )  # fmt: skip


def preview_of(args: argparse.Namespace, ctl: Any) -> Any:
    """The --preview-* options as a Preview with its gains designed, or None.

    Parameters
    ----------
    args : argparse.Namespace
        The parsed options (``preview_time``, ``preview_noise``, ``preview_speed_error``,
        ``controller``, ``delay`` and, for montecarlo, ``delay_max``).
    ctl : MasterDesign, MasterSlave or array_like
        The master (its ``K``).

    Returns
    -------
    Preview or None

    Raises
    ------
    ValueError
        Naming the option, for a bad value or a run a preview cannot act on.
    """
    if args.preview_time is None:
        if args.preview_noise or args.preview_speed_error:
            raise ValueError("--preview-noise and --preview-speed-error need --preview-time")
        return None
    from ..preview import Preview

    if args.controller != "master-slave":
        raise ValueError(
            f"--preview-time acts on the master: it needs the master-slave controller, not {args.controller}"
        )
    if getattr(args, "delay_max", None) is not None:
        raise ValueError("--preview-time needs one delay (its gains are designed for it), not --delay-max")
    try:
        p = Preview(args.preview_time, noise=args.preview_noise, speed_error=args.preview_speed_error)
    except ValueError as e:
        raise ValueError(str(e).replace("preview time", "--preview-time").replace("preview speed_error",
                         "--preview-speed-error")) from None  # fmt: skip
    return p.designed(getattr(ctl, "K", ctl), args.delay)
