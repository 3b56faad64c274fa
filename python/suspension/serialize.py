"""Plain-data conversion for JSON files (reports, design files, manifests)."""

from __future__ import annotations

import hashlib
import json
import math
import os
from typing import Any

__all__ = [
    "MAX_FILE_BYTES",
    "MAX_JSON_DEPTH",
    "to_jsonable",
    "finite_or_none",
    "checksum",
    "read_capped",
    "parse_json",
    "read_json_file",
    "open_envelope",
]

#: The largest input file read (design, rig controller, trade-off, --config TOML) [bytes]: 16 MiB.
#: The package's own files are a few kB (a trade-off file under 1 MB); the cap is checked before
#: the file is read, so ``/dev/zero`` or a runaway file is refused at once.
MAX_FILE_BYTES = 16 * 2**20
#: The deepest nesting of arrays and objects accepted in a JSON input file [-] (the package's own
#: files nest 5 deep).
MAX_JSON_DEPTH = 64


def finite_or_none(x: Any) -> float | None:
    """A JSON-safe float: None for NaN, inf or anything that is not a number.

    JSON has no NaN or infinity (``json.dump(..., allow_nan=False)`` refuses them), so a
    missing or unbounded figure is written as null.

    Parameters
    ----------
    x : Any
        A number (any unit; it is kept) or anything else.

    Returns
    -------
    float or None
        ``float(x)`` if that is finite, else None.
    """
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def to_jsonable(o: Any) -> Any:
    """``o`` with numpy arrays and scalars, tuples and complex numbers turned into JSON types.

    Parameters
    ----------
    o : Any
        Plain data: dicts, lists, tuples, numpy arrays and scalars, numbers, strings
        (nested to any depth). Numbers keep their units.

    Returns
    -------
    Any
        The same data with dict keys as str, tuples and arrays as lists, numpy scalars as
        Python numbers, non-finite floats as None and a complex number as [re, im].
        Anything else (a str, None, another object) is returned unchanged.
    """
    import numpy as np

    if isinstance(o, dict):
        return {str(k): to_jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [to_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return [to_jsonable(v) for v in o.tolist()]
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, complex):
        return [finite_or_none(o.real), finite_or_none(o.imag)]
    if isinstance(o, (float, np.floating)):
        return finite_or_none(o)
    return o


def checksum(content: dict[str, Any]) -> str:
    """SHA-256 of a file's content (canonical JSON, sorted keys): the ``sha256`` of an envelope.

    Parameters
    ----------
    content : dict
        The content entry of a design, trade-off or rig controller file.

    Returns
    -------
    str
    """
    return hashlib.sha256(json.dumps(content, sort_keys=True, allow_nan=False).encode()).hexdigest()


def read_capped(path: str, what: str, cap: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of an input file, refused if it is larger than ``cap`` (checked before reading it whole).

    Parameters
    ----------
    path : str
        The file.
    what : str
        What to call it in an error (e.g. "design file").
    cap : int
        The most bytes accepted [bytes] (default :data:`MAX_FILE_BYTES`).

    Returns
    -------
    bytes

    Raises
    ------
    ValueError
        If the file is missing, unreadable, or larger than ``cap`` (the message names the file
        and the cap).
    """
    too_big = f"{what} {path!r} is larger than the {cap} byte cap on input files ({cap / 2**20:g} MiB)"
    try:
        with open(path, "rb") as f:
            size = os.fstat(f.fileno()).st_size  # 0 for a device or a pipe: the read below is capped too
            if size > cap:
                raise ValueError(f"{too_big}: it has {size} bytes")
            data = f.read(cap + 1)
    except FileNotFoundError:
        raise ValueError(f"{what} {path!r} not found") from None
    except IsADirectoryError:
        raise ValueError(f"{what} {path!r} is a directory, not a file") from None
    except OSError as e:
        raise ValueError(f"{what} {path!r} is not readable ({e.strerror or e})") from None
    if len(data) > cap:
        raise ValueError(too_big)
    return data


def _refuse_constant(name: str) -> Any:
    raise ValueError(f"it holds the non-JSON number {name} (JSON numbers are finite)")


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise ValueError(f"it holds the number {text}, out of the range of a float")
    return v


def _depth(o: Any) -> int:
    """The nesting depth of parsed JSON [-] (iteratively: no recursion on a deep file)."""
    deepest, stack = 0, [(o, 1)]
    while stack:
        v, d = stack.pop()
        if isinstance(v, (list, dict)):
            deepest = max(deepest, d)
            if d <= MAX_JSON_DEPTH:
                stack.extend((x, d + 1) for x in (v.values() if isinstance(v, dict) else v))
    return deepest


def parse_json(text: str | bytes, source: str, *, finite: bool = True) -> Any:
    """Parsed JSON of an input file: finite numbers only, nested at most :data:`MAX_JSON_DEPTH` deep.

    Parameters
    ----------
    text : str or bytes
        The JSON (bytes: UTF-8).
    source : str
        What to call it in an error (e.g. "design file 'd.json'").
    finite : bool
        Refuse NaN, Infinity and out-of-range numbers (default); False for a file of the
        package's own that records an infinite limit (a Monte-Carlo manifest).

    Returns
    -------
    Any

    Raises
    ------
    ValueError
        Naming ``source``: not UTF-8, not JSON, a NaN, Infinity or out-of-range number
        (1e999) when ``finite``, or nested too deeply.
    """
    try:
        s = text.decode("utf-8") if isinstance(text, bytes) else text
        if finite:
            out = json.loads(s, parse_constant=_refuse_constant, parse_float=_finite_float)
        else:
            out = json.loads(s)
    except RecursionError:
        raise ValueError(f"{source} is nested too deeply (more than {MAX_JSON_DEPTH} levels)") from None
    except (UnicodeDecodeError, ValueError) as e:
        raise ValueError(f"{source} is not readable JSON ({e})") from None
    if _depth(out) > MAX_JSON_DEPTH:
        raise ValueError(f"{source} is nested too deeply (more than {MAX_JSON_DEPTH} levels)")
    return out


def read_json_file(path: str, what: str, *, finite: bool = True) -> Any:
    """The parsed JSON of a file, or a ValueError naming it (``what``, e.g. "design file").

    The size is capped (:func:`read_capped`) and the JSON checked (:func:`parse_json`).

    Parameters
    ----------
    path : str
        The file.
    what : str
        What to call it in an error.
    finite : bool
        As :func:`parse_json`.

    Returns
    -------
    Any

    Raises
    ------
    ValueError
        As :func:`read_capped` and :func:`parse_json`.
    """
    return parse_json(read_capped(path, what), f"{what} {path!r}", finite=finite)


def open_envelope(env: Any, fmt: str, version: int, key: str, *, source: str, kind: str, hint: str = "") -> dict:
    """The content of a checksummed envelope {format, format_version, package_version, sha256, key}.

    Parameters
    ----------
    env : Any
        The parsed JSON.
    fmt : str
        The expected ``format``.
    version : int
        The newest ``format_version`` this package reads.
    key : str
        The entry holding the content.
    source : str
        What to call the file in an error (e.g. "design file 'd.json'").
    kind : str
        What the file should be (e.g. "design file").
    hint : str
        Appended to the message of a file changed after it was written (what to do).

    Returns
    -------
    dict
        ``env[key]``, its checksum verified.

    Raises
    ------
    ValueError
        For another format, a missing, invalid or newer format version, or a checksum that
        does not match the content.
    """
    if not isinstance(env, dict) or env.get("format") != fmt:
        raise ValueError(f'{source} is not a suspension {kind} (no "format": {fmt!r})')
    ver = env.get("format_version")
    if not isinstance(ver, int) or isinstance(ver, bool) or ver < 1:
        raise ValueError(f"{source} has no valid format version ({ver!r})")
    if ver > version:
        raise ValueError(
            f"{source} has format version {ver}, newer than this package's {version} "
            f"(written by suspension {env.get('package_version')}): upgrade suspension"
        )
    content = env.get(key)
    if not isinstance(content, dict) or env.get("sha256") != checksum(content):
        raise ValueError(f"{source} was changed after it was written (its checksum does not match its content){hint}")
    return content
