"""The trade-off file: a :class:`~.family.Tradeoff` written as JSON and read back, its designs re-verified.

The file is an envelope like the design file's (a format name and version, the package
version, a SHA-256 of the content) around ``Tradeoff.as_dict()``, with each design (the
comfort design and every member) as the content of a design file. Reading it re-verifies
every design at its delay with ``suspension.analysis.verify``: a file is data, not a proof.
The package ships one (``data/designs/tradeoff-5ms.json``, written by
``benches/ship_designs.py``), which ``suspension reproduce`` draws and re-runs.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

from ..files import write_text
from ..serialize import checksum, open_envelope, read_json_file, to_jsonable
from ..synthesis import MasterDesign
from ..synthesis.designfile import design_from_dict, verify_loaded
from ..synthesis.result import design_to_dict
from .checks import CheckResult
from .family import FamilyMember, Tradeoff
from .goals import RoadCheck

__all__ = ["TRADEOFF_FORMAT", "TRADEOFF_FORMAT_VERSION", "save_tradeoff", "load_tradeoff"]

TRADEOFF_FORMAT = "suspension-tradeoff"
TRADEOFF_FORMAT_VERSION = 1


def _member_dict(m: FamilyMember | None) -> dict[str, Any] | None:
    if m is None:
        return None
    return {
        "value": m.value,
        "error": m.error,
        "point": dict(m.point),
        "checks": [c.as_dict() for c in m.checks],
        "design": None if m.design is None else design_to_dict(m.design),
    }


def save_tradeoff(t: Tradeoff, path: Any) -> None:
    """Write a trade-off family to ``path`` (atomically).

    Parameters
    ----------
    t : Tradeoff
        What :func:`~.family.tradeoff` returned.
    path : str or os.PathLike
        The file.
    """
    from .._version import __version__

    d = t.as_dict()
    content = to_jsonable(
        {
            "sweep": d["sweep"],
            "road": d["road"],
            "comfort": _member_dict(t.comfort),
            "members": [_member_dict(m) for m in t.members],
            "passive": d["passive"],
            "lmi": d["lmi"],
            "seconds": t.seconds,
            "design_seconds": t.design_seconds,
        }
    )
    envelope = {
        "format": TRADEOFF_FORMAT,
        "format_version": TRADEOFF_FORMAT_VERSION,
        "package_version": __version__,
        "tradeoff": content,
        "sha256": checksum(content),
    }
    write_text(path, json.dumps(envelope, indent=1, allow_nan=False) + "\n", "trade-off file")


def _read(path: str) -> dict[str, Any]:
    env = read_json_file(path, "trade-off file")
    kw = dict(source=f"trade-off file {path!r}", kind="trade-off file")
    return open_envelope(env, TRADEOFF_FORMAT, TRADEOFF_FORMAT_VERSION, "tradeoff", **kw)


def _member(d: dict[str, Any] | None, path: str, verify: bool) -> FamilyMember | None:
    if d is None:
        return None
    design: MasterDesign | None = None
    if d.get("design") is not None:
        design = design_from_dict(d["design"], f"trade-off file {path!r}, a design")
        if verify:
            verify_loaded(design, path)
    checks = tuple(
        CheckResult(c["name"], bool(c["passed"]), dict(c["numbers"]), float(c["seconds"]), tuple(c["failures"]))
        for c in d.get("checks", ())
    )
    value = math.nan if d.get("value") is None else float(d["value"])
    return FamilyMember(value, design, str(d.get("error", "")), checks, dict(d.get("point") or {}))


def load_tradeoff(path: Any, *, verify: bool = True) -> Tradeoff:
    """Read a trade-off file written by :func:`save_tradeoff` (or ``suspension tradeoff --out``).

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    verify : bool
        Re-verify every design at its delay (``suspension.analysis.verify``, about 0.1 s each)
        and refuse the file if one fails.

    Returns
    -------
    Tradeoff
        The designs without LMI variables; the points as they were measured when the file
        was written (run them again to reproduce them).

    Raises
    ------
    ValueError
        If the file is missing, not a trade-off file, of another format version, changed after
        it was written, or holds a design that does not pass the verification.
    """
    p = os.fspath(path)
    c = _read(p)
    try:
        return _tradeoff(c, p, verify)
    except (KeyError, TypeError, AttributeError, IndexError) as e:  # a field missing or of another type
        raise ValueError(
            f"trade-off file {p!r} lacks a field or holds a wrong type ({type(e).__name__}: {e})"
        ) from None


def _tradeoff(c: dict[str, Any], p: str, verify: bool) -> Tradeoff:
    members = tuple(m for m in (_member(d, p, verify) for d in c["members"]) if m is not None)
    r = c["road"]
    road = RoadCheck(r["road_class"], float(r["speed"]), int(r["runs"]), float(r["t_end"]), seed=int(r["seed"]))
    return Tradeoff(
        str(c["sweep"]),
        members,
        tuple(dict(x) for x in c["passive"]),
        tuple(dict(x) for x in c["lmi"]),
        road,
        _member(c.get("comfort"), p, verify),
        float(c.get("seconds", 0.0)),
        float(c.get("design_seconds", 0.0)),
    )
