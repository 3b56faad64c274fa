"""Physical parameters: frozen dataclasses in SI units with the seed's defaults.

Every number here is cited in ``docs/model.md`` (Table 1).  The seed is
X. Su, "Master-Slave Control for Active Suspension Systems With Hydraulic
Actuator Dynamics" (shared/seed), section IV.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Optional

__all__ = ["QuarterCar", "HydraulicActuator", "Uncertainty", "GRAVITY", "check_positive", "check_finite",
           "check_nonnegative", "real_array", "SEED_K"]

#: The seed's published master gain (section IV), on x1..x5, in m*sqrt(Pa) per state
#: unit (v = K x, seed eq. 30). Unstable under the seed's own 5 ms delay (docs/model.md erratum 11).
SEED_K = (19.2347, 66.7809, 2.2915, -4.8484, -2.3538)

#: Standard gravity [m/s^2]; used in the tire-load ratio kt*x2/((ms+mu) g) (seed eq. 8).
GRAVITY = 9.81


def check_finite(name: str, value: float) -> float:
    if isinstance(value, bool):  # True would pass as 1.0: almost always a mistake
        raise ValueError(f"{name} must be a real number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a real number, got {value!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


def check_positive(name: str, value: float) -> float:
    v = check_finite(name, value)
    if v <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return v


def check_nonnegative(name: str, value: float) -> float:
    v = check_finite(name, value)
    if v < 0.0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    return v


def real_array(name: str, value, ndim: int = 1):
    """``value`` as a float array of at most ``ndim`` dimensions; a ValueError naming
    ``name`` for anything that is not real numbers (strings, None, complex, ragged)."""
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


class _Validated:
    """Mixin: every field is a finite positive float unless listed in ``_nonneg`` / ``_optional``."""

    _nonneg: tuple = ()
    _optional: tuple = ()

    def __post_init__(self) -> None:
        for f in fields(self):  # type: ignore[arg-type]
            v = getattr(self, f.name)
            label = f"{type(self).__name__}.{f.name}"
            if f.name in self._optional and v is None:
                continue
            if f.name in self._nonneg:
                v = check_nonnegative(label, v)
            else:
                v = check_positive(label, v)
            object.__setattr__(self, f.name, v)

    def replace(self, **changes):
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class QuarterCar(_Validated):
    """Quarter-car mechanics (seed section IV; docs/model.md Table 1).

    ms: sprung (1/4 body) mass [kg]; mu: unsprung mass [kg];
    ks: suspension stiffness [N/m]; kt: tire stiffness [N/m];
    cs: suspension damping [N s/m]; ct: tire damping [N s/m];
    g: gravity [m/s^2], used only in the tire-load ratio.
    """

    ms: float = 973.0
    mu: float = 114.0
    ks: float = 42720.0
    kt: float = 101115.0
    cs: float = 1095.0
    ct: float = 14.6
    g: float = GRAVITY

    _nonneg = ("cs", "ct")

    @property
    def static_tire_load(self) -> float:
        """(ms + mu) g [N], the denominator of the tire-load ratio (seed eq. 8)."""
        return (self.ms + self.mu) * self.g


@dataclass(frozen=True)
class HydraulicActuator(_Validated):
    """Electro-hydraulic actuator (seed eqs. 2-4; docs/model.md Table 1).

    ps: supply pressure [Pa] (seed IV); area: piston area S [m^2] (seed IV);
    eta: the seed's pressure scaling, x5 = eta*P_L (seed after eq. 6);
    alpha: 4 beta_e / V_t [N/m^5] (4.515e13, which the seed rounds to 4.5e13);
    beta: alpha*C_tp, leakage [1/s]; sigma: valve gain alpha*Cd*w*sqrt(1/rho),
    the seed's varsigma; tau: valve time constant tau-bar [s] (seed Fig. 8: 0.0333 s);
    xv_max: optional valve travel limit [m] (None = off);
    w0_floor: floor of w0 = sqrt(Ps - sgn(x6) P_L) [sqrt(Pa)] where the
    square root's argument is <= 0 (no flow, docs/model.md sec. 3).
    """

    ps: float = 10342500.0
    area: float = 3.35e-4
    eta: float = 1e-7
    alpha: float = 4.515e13
    beta: float = 1.0
    sigma: float = 1.545e9
    tau: float = 1.0 / 30.0
    xv_max: Optional[float] = None
    w0_floor: float = 1.0

    _nonneg = ("beta",)
    _optional = ("xv_max",)


@dataclass(frozen=True)
class Uncertainty(_Validated):
    """Box of mass deviations |dms| <= ms, |dmu| <= mu [kg] (seed sec. IV: 195 and 25).

    Its four corners are the vertices of the polytope of seed eq. (12).
    """

    ms: float = 195.0
    mu: float = 25.0

    _nonneg = ("ms", "mu")

    def vertices(self, car: QuarterCar) -> list[tuple[float, float]]:
        """The four (ms, mu) corners, in the order (-,-), (-,+), (+,-), (+,+)."""
        if self.ms >= car.ms:
            raise ValueError(f"Uncertainty.ms={self.ms!r} must be smaller than QuarterCar.ms={car.ms!r}")
        if self.mu >= car.mu:
            raise ValueError(f"Uncertainty.mu={self.mu!r} must be smaller than QuarterCar.mu={car.mu!r}")
        return [
            (car.ms + sm * self.ms, car.mu + su * self.mu)
            for sm in (-1.0, 1.0)
            for su in (-1.0, 1.0)
        ]
