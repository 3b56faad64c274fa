"""Checks of user input: a ValueError that names the parameter and its value.

At the bottom of the package (no numpy at import time), so that every module
can use the same rules.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = ["check_finite", "check_positive", "check_nonnegative", "real_array"]


def check_finite(name: str, value: Any) -> float:
    """``value`` as a finite float.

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
        If ``value`` is a bool, not a real number, or not finite.
    """
    if isinstance(value, bool):  # True would pass as 1.0: almost always a mistake
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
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
        Real numbers (bool and integer arrays are converted).
    ndim : int
        Largest number of dimensions accepted.

    Returns
    -------
    numpy.ndarray
        A float array.

    Raises
    ------
    ValueError
        For strings, None, complex numbers, ragged sequences or too many dimensions.
    """
    import numpy as np

    try:
        a = np.asarray(value)
        if a.dtype.kind not in "biuf":
            raise TypeError
        a = a.astype(float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be real numbers, got {value!r:.80}") from None
    if a.ndim > ndim:
        raise ValueError(f"{name} must have at most {ndim} dimension(s), got shape {a.shape}")
    return a
