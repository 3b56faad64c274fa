"""Design files: a :class:`MasterDesign` as JSON, written by ``MasterDesign.save`` and read by :func:`load_design`.

The file holds everything another command needs to use a design and to know
what it is worth: the gain, the method, the delay it was designed and verified
for, the spec (car, actuator, mass box, zmax, umax, fmax, eps), the certified
gamma, the verification figures and the package version. A SHA-256 of that
content is stored with it, so a file edited by hand is refused, and a file of
a newer format version is refused with a message to upgrade.

The LMI variables are not stored: a loaded design keeps its certificate as
recorded, and :func:`load_design` re-runs the independent verification
(``suspension.analysis.verify``) of the gain by default.
"""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from .. import analysis as an
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from ..serialize import open_envelope, read_json_file
from ..threads import blas_threads
from .result import FORMAT, FORMAT_VERSION, MasterDesign, design_to_dict, save_design

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "save_design",
    "load_design",
    "design_to_dict",
    "design_from_dict",
    "verify_loaded",
]

_SPEC_SCALARS = ("delay", "zmax", "umax", "eps", "fmax")


def _where(where: str, what: str, v: Any) -> ValueError:
    return ValueError(f"{where} must be {what}, got {v!r:.80}")


def _obj(v: Any, where: str) -> dict[str, Any]:
    if not isinstance(v, dict):
        raise _where(where, "an object", v)
    return v


def _num(v: Any, where: str) -> float:
    """A JSON number (never a bool or a string)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _where(where, "a number", v)
    return float(v)


def _opt(v: Any, where: str) -> float | None:
    """A JSON number or null (a figure the file writes as null when it is not finite)."""
    if v is None:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _where(where, "a number or null", v)
    return float(v)


def _text(v: Any, where: str) -> str:
    if not isinstance(v, str):
        raise _where(where, "a string", v)
    return v


def _flag(v: Any, where: str) -> bool:
    if not isinstance(v, bool):
        raise _where(where, "true or false", v)
    return v


def _numbers(v: Any, where: str, n: int | None = None) -> list[float]:
    """A flat JSON list of numbers (of length n if given)."""
    if not isinstance(v, list) or (n is not None and len(v) != n):
        raise _where(where, "a list of numbers" if n is None else f"a list of {n} numbers", v)
    return [_num(x, f"{where}[{i}]") for i, x in enumerate(v)]


def _pairs(v: Any, where: str) -> list[tuple[float, float]]:
    if not isinstance(v, list):
        raise _where(where, "a list of [number, number] pairs", v)
    out = []
    for i, p in enumerate(v):
        a, b = _numbers(p, f"{where}[{i}]", 2)
        out.append((a, b))
    return out


def _or_inf(x: float | None) -> float:
    return math.inf if x is None else x  # the file writes a non-finite figure as null


def _verification(v: Any, where: str) -> an.VerificationReport | None:
    if v is None:
        return None
    v = _obj(v, where)
    points = _pairs(v["points"], f"{where}.points")
    roots = _pairs(v["roots"], f"{where}.roots")
    if not isinstance(v["hinf"], list):
        raise _where(f"{where}.hinf", "a list of numbers", v["hinf"])
    hinf = [_or_inf(_opt(h, f"{where}.hinf[{i}]")) for i, h in enumerate(v["hinf"])]
    if not len(points) == len(roots) == len(hinf):
        raise ValueError(
            f"{where}: points, roots and hinf must have one entry per point, got {len(points)}, {len(roots)} "
            f"and {len(hinf)}"
        )
    failures = v["failures"]
    if not isinstance(failures, list):
        raise _where(f"{where}.failures", "a list of strings", failures)
    checks = _obj(v["checks"], f"{where}.checks")
    return an.VerificationReport(
        delay=_num(v["delay"], f"{where}.delay"),
        gamma=_opt(v["gamma"], f"{where}.gamma"),
        points=tuple(points),
        roots=tuple(complex(re, im) for re, im in roots),
        hinf=tuple(hinf),
        peak_freq=tuple(math.nan for _ in hinf),
        delay_margin=_or_inf(_opt(v["delay_margin"], f"{where}.delay_margin")),
        worst_root=_or_inf(_opt(v["worst_root"], f"{where}.worst_root")),
        max_hinf=_or_inf(_opt(v["max_hinf"], f"{where}.max_hinf")),
        lmi_margin=_opt(v["lmi_margin"], f"{where}.lmi_margin"),
        failures=tuple(_text(f, f"{where}.failures[{i}]") for i, f in enumerate(failures)),
        checks={str(k): _flag(b, f"{where}.checks[{k!r}]") for k, b in checks.items()},
    )


def _spec(sp: Any, where: str) -> dict[str, Any]:
    sp = _obj(sp, where)
    spec: dict[str, Any] = {k: _opt(sp.get(k), f"{where}.{k}") for k in _SPEC_SCALARS}
    for k, cls in (("car", QuarterCar), ("actuator", HydraulicActuator), ("uncertainty", Uncertainty)):
        spec[k] = None if sp.get(k) is None else cls(**_obj(sp[k], f"{where}.{k}"))
    if sp.get("goals") is not None:
        spec["goals"] = sp["goals"]
    records = sp.get("records")
    spec["records"] = {} if records is None else dict(_obj(records, f"{where}.records"))  # reports, as data
    return spec


def design_from_dict(c: dict[str, Any], source: str = "design") -> MasterDesign:
    """A :class:`MasterDesign` from the content of a design file, every field checked against its type.

    Parameters
    ----------
    c : dict
        What :func:`design_to_dict` wrote.
    source : str
        What to call the content in an error (e.g. "design file 'd.json'").

    Returns
    -------
    MasterDesign
        Without LMI variables; its parameters are validated again.

    Raises
    ------
    ValueError
        Naming the field (``K[2]``, ``spec.car``, ``verification.roots[0]``) that is missing
        or not of its documented type: K a list of 5 numbers [m*sqrt(Pa) per state unit],
        gamma and delay numbers [1/s], [s], certificate true or false, the texts strings, the
        spec and the verification objects (a bool or a string is never read as a number).
    """
    try:
        c = _obj(c, "the content")
        spec = _spec(c["spec"], "spec")
        K = np.array(_numbers(c["K"], "K", 5), dtype=float)
        K.setflags(write=False)
        verification = _verification(c.get("verification"), "verification")
        return MasterDesign(
            K=K,
            gamma=_num(c["gamma"], "gamma"),
            variables={},
            vertices=tuple(_pairs(c["vertices"], "vertices")),
            method=_text(c["method"], "method"),
            solver=_text(c["solver"], "solver"),
            status=_text(c["status"], "status"),
            solve_time=0.0,
            verification=verification,
            certificate=_flag(c["certificate"], "certificate"),
            delay=_num(c["delay"], "delay"),
            spec=spec,
            scaling=None,
            lmi_margin=None if verification is None else verification.lmi_margin,
            notes=_text(c.get("notes", ""), "notes"),
        )
    except KeyError as e:
        raise ValueError(f"{source} lacks the field {e}") from None
    except (TypeError, ValueError) as e:
        raise ValueError(f"{source}: {e}") from None


def _read(path: str) -> dict[str, Any]:
    env = read_json_file(path, "design file")
    hint = ": design again, or restore the original file"
    return open_envelope(
        env, FORMAT, FORMAT_VERSION, "design", source=f"design file {path!r}", kind="design file", hint=hint
    )


def load_design(path: Any, *, verify: bool = True) -> MasterDesign:
    """Read a design file written by ``MasterDesign.save`` (or ``suspension design --out``).

    Parameters
    ----------
    path : str or os.PathLike
        The file.
    verify : bool
        Re-run ``suspension.analysis.verify`` on the gain at the design's delay and
        refuse the design if it fails (about 0.2 s).

    Returns
    -------
    MasterDesign

    Raises
    ------
    ValueError
        If the file is missing, not a design file, of a newer format version, changed
        after it was written, or holds a design that does not pass the verification.
    """
    p = os.fspath(path)
    d = design_from_dict(_read(p), f"design file {p!r}")
    if verify:
        verify_loaded(d, p)
    return d


def verify_loaded(d: MasterDesign, path: str) -> None:
    """Re-run ``suspension.analysis.verify`` on a design read from ``path``; refuse it if it fails.

    Parameters
    ----------
    d : MasterDesign
        The design read.
    path : str
        Its file (named in the error).

    Raises
    ------
    ValueError
        If the gain fails the verification at the design's delay.
    """
    spec = d.spec
    import scipy.linalg  # noqa: F401 - load scipy's BLAS before limiting its threads

    with blas_threads(1):  # many tiny eigenproblems: threaded BLAS only slows them down
        rep = an.verify(d.K, spec["car"], spec["actuator"], spec["uncertainty"], d.delay, d.gamma, raise_on_fail=False)
    if not rep.passed:
        raise ValueError(f"{path!r}: the gain fails the verification at {d.delay * 1e3:g} ms: {rep.failures[0]}")
