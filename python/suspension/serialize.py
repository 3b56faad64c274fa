"""Plain-data conversion for JSON files (reports, design files, manifests)."""

from __future__ import annotations

import math
from typing import Any

__all__ = ["to_jsonable", "finite_or_none"]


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
