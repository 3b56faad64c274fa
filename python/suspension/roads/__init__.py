"""Road inputs (docs/model.md sec. 4, docs/roads_and_comfort.md).

All roads are functions of time as the wheel sees them; the vehicle speed
sets how fast the wheel crosses a bump (f = v / L) and the spatial-to-temporal
map of a random road.
One ISO 8608 type, :class:`Iso8608`, serves single runs and Monte-Carlo batches.
"""

from __future__ import annotations

from typing import Any

from .. import defaults
from ..validation import check_positive
from .base import CoreRoad, Road
from .iso8608 import ISO8608_CLASSES, Iso8608, parse_class
from .shapes import Bump, Flat, Profile, Sine

__all__ = [
    "Road",
    "CoreRoad",
    "Flat",
    "Bump",
    "Sine",
    "Profile",
    "Iso8608",
    "flat",
    "bump",
    "sine",
    "profile",
    "iso8608",
    "from_string",
    "parse_class",
    "ISO8608_CLASSES",
    "KMH",
]

KMH = defaults.KMH


def flat() -> Flat:
    """A flat road."""
    return Flat()


def bump(
    height: float = defaults.BUMP_HEIGHT,
    frequency: float | None = None,
    speed: float = defaults.BUMP_SPEED,
    start: float = 0.0,
    *,
    length: float | None = None,
) -> Bump:
    """The seed's isolated bump (sec. IV): 60 mm, 1.5625 m long, at 45 km/h (8 Hz) by default.

    Parameters
    ----------
    height : float
        Height h [m].
    frequency : float, optional
        f [Hz] at ``speed``: the bump the wheel crosses in 1/f seconds, so L = speed / f.
        Give either ``frequency`` or ``length``.
    speed : float
        Vehicle speed [m/s].
    start : float
        Start time t0 [s].
    length : float, optional
        Length L [m] (default: the seed's 1.5625 m, unless ``frequency`` is given).

    Returns
    -------
    Bump

    Raises
    ------
    ValueError
        If both ``frequency`` and ``length`` are given, or a value is out of its domain.
    """
    if frequency is not None and length is not None:
        raise ValueError(
            f"give the bump's frequency or its length, not both (got frequency={frequency!r}, length={length!r})"
        )
    if frequency is not None:
        length = check_positive("bump speed", speed) / check_positive("bump frequency", frequency)
    return Bump(height, defaults.BUMP_LENGTH if length is None else length, speed, start)


def sine(amplitude: float = 0.01, frequency: float = 1.0, phase: float = 0.0) -> Sine:
    """A sine road x_r = a sin(2 pi f t + phase); see :class:`Sine`.

    Parameters
    ----------
    amplitude, frequency, phase : float
        a [m], f [Hz] and the phase [rad].

    Returns
    -------
    Sine
    """
    return Sine(amplitude, frequency, phase)


def profile(heights: Any, dt: float = defaults.DT) -> Profile:
    """A sampled height profile at the simulation step dt; see :class:`Profile`.

    Parameters
    ----------
    heights, dt
        Heights [m] at t_k = k dt, and the sample step dt [s] (the simulation's).

    Returns
    -------
    Profile
    """
    return Profile(heights, dt)


def iso8608(
    road_class: str = "C",
    speed: float = 20.0,
    seed: int = 0,
    run_index: int = 0,
    cutoff: float = defaults.ISO8608_CUTOFF,
) -> Iso8608:
    """An ISO 8608 random road (class A-H) at ``speed``; see :class:`Iso8608`.

    Parameters
    ----------
    road_class : str
        One of "A" ... "H".
    speed, seed, run_index, cutoff
        Vehicle speed [m/s], generator seed and run index (integers in [0, 2**64)), low
        spatial cut-off n_c [cycles/m].

    Returns
    -------
    Iso8608
    """
    return Iso8608(road_class, speed, seed, run_index, cutoff)


def from_string(road: Any) -> Road:
    """A road object from a road or its name: "bump" (the seed's), "flat", "iso8608" (class C) or "iso8608:<A..H>".

    Parameters
    ----------
    road : Road or str
        A road object is returned as it is; a name is read case-insensitively.

    Returns
    -------
    Road

    Raises
    ------
    ValueError
        For anything else.
    """
    if isinstance(road, Road):
        return road
    if isinstance(road, str):
        s = road.strip().lower()
        if s == "bump":
            return Bump()
        if s == "flat":
            return Flat()
        if s == "iso8608":
            return Iso8608("C")
        if s.startswith("iso8608:"):
            return Iso8608(parse_class(s.partition(":")[2], f"road class of {road!r}"))
    raise ValueError(f"road must be a suspension.roads road, 'bump', 'flat' or 'iso8608:<A..H>', got {road!r}")
