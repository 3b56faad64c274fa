"""The two spectra of the comfort objectives: the ISO 8608 road-velocity PSD and the ISO 2631-1 Wk weighting.

* :class:`RoadSpectrum`, :func:`road_velocity_psd` -- the one-sided temporal PSD of the
  road velocity dxr/dt of an ISO 8608 road of a class driven at a speed, with the low
  spatial cut-off of the package's road generator (docs/roads_and_comfort.md sec. 1.2);
* :func:`wk_magnitude` -- |Wk(j 2 pi f)| of ISO 2631-1:1997 Annex A (vertical, seated), the
  analog product of its four sections, with the constants of ``rust/iso2631.rs``.

numpy only; the formulas are in docs/tuning.md sec. 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .. import defaults

__all__ = ["N0", "CLASSES", "WK_CONSTANTS", "RoadSpectrum", "gd_n0", "road_velocity_psd", "wk_magnitude"]

#: ISO 8608 reference spatial frequency n0 [cycles/m].
N0 = 0.1
#: The ISO 8608 classes (as ``suspension.roads.ISO8608_CLASSES``; not imported, so that the
#: analysis does not load the compiled core).
CLASSES = "ABCDEFGH"

#: ISO 2631-1:1997 Annex A constants of Wk: corner frequencies f1..f6 [Hz] and quality factors [-]
#: (the same numbers as ``rust/iso2631.rs``).
WK_CONSTANTS = {
    "f1": 0.4,
    "f2": 100.0,
    "q1": 1.0 / math.sqrt(2.0),
    "q2": 1.0 / math.sqrt(2.0),
    "f3": 12.5,
    "f4": 12.5,
    "q4": 0.63,
    "f5": 2.37,
    "q5": 0.91,
    "f6": 3.35,
    "q6": 0.91,
}


def gd_n0(road_class: str) -> float:
    """ISO 8608 displacement PSD Gd(n0) [m^3] of a class: 16e-6 * 4**k for k = 0 (A) ... 7 (H).

    Parameters
    ----------
    road_class : str
        One of "A" ... "H" (case-insensitive).

    Returns
    -------
    float
        Gd(n0) [m^3].

    Raises
    ------
    ValueError
        If the class is not one of the eight letters (the message names the classes).
    """
    return 16e-6 * 4.0 ** CLASSES.index(_parse_class(road_class))


def _parse_class(value: object) -> str:
    c = value.strip().upper() if isinstance(value, str) else None
    if c is None or len(c) != 1 or c not in CLASSES:
        raise ValueError(f"unknown ISO 8608 road class {value!r}: expected one of {', '.join(CLASSES)}")
    return c


def road_velocity_psd(
    f: npt.ArrayLike, road_class: str = "C", speed: float = 20.0, cutoff: float = defaults.ISO8608_CUTOFF
) -> np.ndarray:
    """One-sided temporal PSD of the road velocity dxr/dt of an ISO 8608 road [(m/s)^2/Hz].

    The road generator's displacement PSD is G(n) = Gd(n0) n0^2 / (n^2 + n_c^2) (spatial,
    one-sided), i.e. in time G_z(f) = Gd(n0) n0^2 v / (f^2 + (n_c v)^2); the velocity PSD is
    (2 pi f)^2 G_z(f) = 4 pi^2 Gd(n0) n0^2 v f^2 / (f^2 + (n_c v)^2), which tends to the
    flat ISO level 4 pi^2 Gd(n0) n0^2 v for f >> n_c v.

    Parameters
    ----------
    f : array_like
        Temporal frequencies [Hz], >= 0.
    road_class : str
        ISO 8608 class "A" ... "H".
    speed : float
        Vehicle speed v [m/s], > 0.
    cutoff : float
        Low spatial cut-off n_c [cycles/m], >= 0 (0: the pure n^-2 law, a flat velocity PSD).

    Returns
    -------
    numpy.ndarray
        S_w(f) [(m/s)^2/Hz], the shape of ``f``.
    """
    f = np.asarray(f, dtype=float)
    level = 4.0 * math.pi**2 * gd_n0(road_class) * N0**2 * float(speed)
    fc = float(cutoff) * float(speed)
    if fc == 0.0:
        return np.full_like(f, level)
    f2 = f * f
    return level * f2 / (f2 + fc * fc)


@dataclass(frozen=True)
class RoadSpectrum:
    """An ISO 8608 random road driven at constant speed, as a road-velocity spectrum.

    Parameters
    ----------
    road_class : str
        ISO 8608 class letter "A" ... "H" (case-insensitive; stored upper-case).
    speed : float
        Vehicle speed v [m/s], > 0.
    cutoff : float
        Low spatial cut-off n_c [cycles/m] of the road generator (docs/roads_and_comfort.md,
        default 0.01), >= 0; 0 gives the pure ISO n^-2 law (white road velocity).

    Raises
    ------
    ValueError
        For an unknown class, a speed that is not finite and > 0, or a negative cut-off.
    """

    road_class: str = "C"
    speed: float = 20.0
    cutoff: float = defaults.ISO8608_CUTOFF

    def __post_init__(self) -> None:
        object.__setattr__(self, "road_class", _parse_class(self.road_class))
        if not (isinstance(self.speed, (int, float)) and math.isfinite(self.speed) and self.speed > 0):
            raise ValueError(f"road speed must be finite and > 0 m/s, got {self.speed!r}")
        if not (isinstance(self.cutoff, (int, float)) and math.isfinite(self.cutoff) and self.cutoff >= 0):
            raise ValueError(f"road cut-off must be finite and >= 0 cycles/m, got {self.cutoff!r}")
        object.__setattr__(self, "speed", float(self.speed))
        object.__setattr__(self, "cutoff", float(self.cutoff))

    @property
    def level(self) -> float:
        """The flat level 4 pi^2 Gd(n0) n0^2 v [(m/s)^2/Hz] of the road-velocity PSD."""
        return 4.0 * math.pi**2 * gd_n0(self.road_class) * N0**2 * self.speed

    def velocity_psd(self, f: npt.ArrayLike) -> np.ndarray:
        """One-sided road-velocity PSD at temporal frequencies ``f``.

        Parameters
        ----------
        f : array_like
            Frequencies [Hz].

        Returns
        -------
        numpy.ndarray
            S_w(f) [(m/s)^2/Hz] (:func:`road_velocity_psd`).
        """
        return road_velocity_psd(f, self.road_class, self.speed, self.cutoff)

    def label(self) -> str:
        """A short name, e.g. "C20" (class and speed in m/s)."""
        return f"{self.road_class}{self.speed:g}"

    def __str__(self) -> str:
        return f"ISO 8608 class {self.road_class} at {self.speed:g} m/s"


def wk_magnitude(f: npt.ArrayLike) -> np.ndarray:
    """|Wk(j 2 pi f)| of ISO 2631-1 (vertical, seated): the product of its four analog sections.

    Band-limiting high-pass and low-pass (f1, f2), the acceleration-velocity transition
    (f3, f4, q4) and the upward step (f5, q5, f6, q6), gain 1 (:data:`WK_CONSTANTS`).

    Parameters
    ----------
    f : array_like
        Frequencies [Hz].

    Returns
    -------
    numpy.ndarray
        The weighting magnitude [-]; 0 at f = 0.
    """
    c = WK_CONSTANTS
    s = 2j * math.pi * np.asarray(f, dtype=float)
    w1, w2, w3, w4, w5, w6 = (2 * math.pi * c[k] for k in ("f1", "f2", "f3", "f4", "f5", "f6"))
    hh = s**2 / (s**2 + w1 / c["q1"] * s + w1**2)
    hl = w2**2 / (s**2 + w2 / c["q2"] * s + w2**2)
    ht = (1 + s / w3) / (1 + s / (c["q4"] * w4) + s**2 / w4**2)
    hs = (w5 / w6) ** 2 * (1 + s / (c["q5"] * w5) + s**2 / w5**2) / (1 + s / (c["q6"] * w6) + s**2 / w6**2)
    return np.abs(hh * hl * ht * hs)
