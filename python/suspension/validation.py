"""Checks of user input: a ValueError that names the parameter and its value.

At the bottom of the package (no numpy at import time), so that every module
can use the same rules.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

__all__ = [
    "check_finite",
    "check_positive",
    "check_nonnegative",
    "check_int",
    "real_array",
    "ISO8608_CLASSES",
    "parse_class",
]


def _is_real_scalar(value: Any) -> bool:
    """A real number: int, float or a numpy real scalar or 0-d array; never bool, str or complex."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return False
    if isinstance(value, numbers.Real):
        return True
    kind = getattr(getattr(value, "dtype", None), "kind", None)
    return kind in ("i", "u", "f") and getattr(value, "ndim", 1) == 0


def check_finite(name: str, value: Any) -> float:
    """``value`` as a finite float.

    One rule for every numeric input of the package: real numbers only, never
    a bool (True would pass as 1.0), a string ("973") or a complex number.

    Parameters
    ----------
    name : str
        The parameter's name, used in the error message.
    value : Any
        The value to check.

    Returns
    -------
    float
        The value.

    Raises
    ------
    ValueError
        If ``value`` is not a real number, or not finite.
    """
    if not _is_real_scalar(value):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def check_int(name: str, value: Any, lo: int = 0, hi: int | None = None) -> int:
    """``value`` as an int in [lo, hi].

    Parameters
    ----------
    name : str
        The parameter's name, used in the error message.
    value : Any
        An integer (a bool, a float or a string is refused).
    lo : int
        Smallest value accepted.
    hi : int, optional
        Largest value accepted.

    Returns
    -------
    int

    Raises
    ------
    ValueError
        Naming the parameter, its value and the range.
    """
    if isinstance(value, bool) or type(value).__name__ == "bool_" or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    v = int(value)
    if v < lo or (hi is not None and v > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise ValueError(f"{name} must be an integer {rng}, got {value!r}")
    return v


def check_positive(name: str, value: Any) -> float:
    """``value`` as a finite float > 0.

    Parameters
    ----------
    name : str
        The parameter's name, used in the error message.
    value : Any
        The value to check, in the unit of the parameter it stands for.

    Returns
    -------
    float
        The value.

    Raises
    ------
    ValueError
        If ``value`` is a bool, not a real number, not finite, or <= 0 (see :func:`check_finite`).
    """
    v = check_finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def check_nonnegative(name: str, value: Any) -> float:
    """``value`` as a finite float >= 0.

    Parameters
    ----------
    name : str
        The parameter's name, used in the error message.
    value : Any
        The value to check, in the unit of the parameter it stands for.

    Returns
    -------
    float
        The value.

    Raises
    ------
    ValueError
        If ``value`` is a bool, not a real number, not finite, or < 0 (see :func:`check_finite`).
    """
    v = check_finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def real_array(name: str, value: Any, ndim: int = 1) -> Any:
    """``value`` as a float numpy array of at most ``ndim`` dimensions.

    Parameters
    ----------
    name : str
        The parameter's name, used in the error message.
    value : array_like
        Real numbers (integer arrays are converted; bool, complex and strings are refused).
    ndim : int
        Largest number of dimensions accepted.

    Returns
    -------
    numpy.ndarray
        A float array.

    Raises
    ------
    ValueError
        For bools, strings, None, complex numbers, ragged sequences or too many dimensions.
    """
    import numpy as np

    try:
        a = np.asarray(value)
        if a.dtype.kind not in "iuf":  # no bool, complex, string or object arrays
            raise TypeError
        a = a.astype(float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be real numbers, got {value!r:.80}") from None
    if a.ndim > ndim:
        raise ValueError(f"{name} must have at most {ndim} dimension(s), got shape {a.shape}")
    return a


#: ISO 8608 road classes; Gd(n0) = 16e-6 * 4**k m^3 for k = 0 (A) ... 7 (H).
ISO8608_CLASSES = "ABCDEFGH"


def parse_class(value: Any, name: str = "road class") -> str:
    """An ISO 8608 class letter "A" ... "H" (case and surrounding spaces ignored); nothing else.

    Parameters
    ----------
    value : Any
        The class as given.
    name : str
        How the error message names it.

    Returns
    -------
    str
        The upper-case letter.

    Raises
    ------
    ValueError
        Unless ``value`` is one of the eight letters ("Highway" is not class H).
    """
    c = value.strip().upper() if isinstance(value, str) else None
    if c is None or len(c) != 1 or c not in ISO8608_CLASSES:
        raise ValueError(f"{name} must be one of the ISO 8608 classes A-H, got {value!r}")
    return c
