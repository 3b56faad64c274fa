"""Physical parameters: frozen dataclasses in SI units with the seed's defaults.

Every number here is cited in ``docs/model.md`` (Table 1). The seed is
X. Su, "Master-Slave Control for Active Suspension Systems With Hydraulic
Actuator Dynamics" (shared/seed), section IV.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, ClassVar

from . import defaults
from .validation import check_nonnegative, check_positive

__all__ = ["QuarterCar", "HydraulicActuator", "Uncertainty"]


class _Validated:
    """Mixin: every field is a finite positive float unless listed in ``_nonneg`` / ``_optional``."""

    _nonneg: ClassVar[tuple[str, ...]] = ()
    _optional: ClassVar[tuple[str, ...]] = ()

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

    def replace(self, **changes: Any) -> Any:
        """A copy with some fields changed (validated again).

        Parameters
        ----------
        **changes
            Field names and their new values, in the field's unit.

        Returns
        -------
        QuarterCar, HydraulicActuator or Uncertainty
            A new object of the same type as ``self``.

        Raises
        ------
        ValueError
            If a new value fails the field's check.
        TypeError
            If a name is not a field.
        """
        return replace(self, **changes)  # type: ignore[type-var]


@dataclass(frozen=True)
class QuarterCar(_Validated):
    """Quarter-car mechanics (seed section IV; docs/model.md Table 1).

    Parameters
    ----------
    ms : float
        Sprung (1/4 body) mass [kg].
    mu : float
        Unsprung mass [kg].
    ks : float
        Suspension stiffness [N/m].
    kt : float
        Tire stiffness [N/m].
    cs : float
        Suspension damping [N s/m] (>= 0).
    ct : float
        Tire damping [N s/m] (>= 0).
    g : float
        Gravity [m/s^2], used only in the tire-load ratio.

    Raises
    ------
    ValueError
        If a field is not a finite number, or is <= 0 (< 0 for ``cs`` and ``ct``).
    """

    ms: float = 973.0
    mu: float = 114.0
    ks: float = 42720.0
    kt: float = 101115.0
    cs: float = 1095.0
    ct: float = 14.6
    g: float = defaults.GRAVITY

    _nonneg = ("cs", "ct")

    @property
    def static_tire_load(self) -> float:
        """(ms + mu) g [N], the denominator of the tire-load ratio (seed eq. 8)."""
        return (self.ms + self.mu) * self.g


@dataclass(frozen=True)
class HydraulicActuator(_Validated):
    """Electro-hydraulic actuator (seed eqs. 2-4; docs/model.md Table 1).

    Parameters
    ----------
    ps : float
        Supply pressure Ps [Pa] (seed IV).
    area : float
        Piston area S [m^2] (seed IV).
    eta : float
        The seed's pressure scaling, x5 = eta * P_L [-] (seed, after eq. 6).
    alpha : float
        4 beta_e / V_t [N/m^5] (4.515e13, which the seed rounds to 4.5e13).
    beta : float
        alpha * C_tp, leakage [1/s] (>= 0).
    sigma : float
        Valve gain alpha * Cd * w * sqrt(1/rho), the seed's varsigma [sqrt(Pa)/(m s)]:
        the load pressure rises at sigma * x6 * w0 [Pa/s] (docs/model.md M5).
    tau : float
        Valve time constant tau-bar [s] (seed Fig. 8: 0.0333 s).
    xv_max : float or None
        Valve travel limit [m] (> 0); None = off.
    w0_floor : float
        Floor of w0 = sqrt(Ps - sgn(x6) P_L) [sqrt(Pa)] where the square
        root's argument is <= 0 (no flow, docs/model.md sec. 3).

    Raises
    ------
    ValueError
        If a field is not a finite number, or is <= 0 (< 0 for ``beta``; ``xv_max`` may be None).
    """

    ps: float = 10342500.0
    area: float = 3.35e-4
    eta: float = 1e-7
    alpha: float = 4.515e13
    beta: float = 1.0
    sigma: float = 1.545e9
    tau: float = defaults.VALVE_TAU
    xv_max: float | None = None
    w0_floor: float = 1.0

    _nonneg = ("beta",)
    _optional = ("xv_max",)

    @property
    def max_force(self) -> float:
        """Ps * S [N], the largest force the actuator can hold against the supply."""
        return self.ps * self.area


@dataclass(frozen=True)
class Uncertainty(_Validated):
    """Box of mass deviations |d ms| <= ms, |d mu| <= mu (seed sec. IV: 195 and 25 kg).

    Its four corners are the vertices of the polytope of seed eq. (12).

    Parameters
    ----------
    ms : float
        Half-width of the sprung-mass box [kg] (>= 0).
    mu : float
        Half-width of the unsprung-mass box [kg] (>= 0).

    Raises
    ------
    ValueError
        If a half-width is not a finite number >= 0.
    """

    ms: float = defaults.MS_UNCERTAINTY
    mu: float = defaults.MU_UNCERTAINTY

    _nonneg = ("ms", "mu")

    def vertices(self, car: QuarterCar) -> list[tuple[float, float]]:
        """The four (ms, mu) corners [kg], in the order (-,-), (-,+), (+,-), (+,+).

        Parameters
        ----------
        car : QuarterCar
            The nominal car (the centre of the box).

        Returns
        -------
        list of (float, float)
            The four (ms, mu) pairs [kg].

        Raises
        ------
        ValueError
            If the box reaches a zero or negative mass.
        """
        if self.ms >= car.ms:
            raise ValueError(f"Uncertainty.ms={self.ms!r} must be smaller than QuarterCar.ms={car.ms!r}")
        if self.mu >= car.mu:
            raise ValueError(f"Uncertainty.mu={self.mu!r} must be smaller than QuarterCar.mu={car.mu!r}")
        return [(car.ms + sm * self.ms, car.mu + su * self.mu) for sm in (-1.0, 1.0) for su in (-1.0, 1.0)]

    def grid(self, car: QuarterCar, n: int) -> list[tuple[float, float]]:
        """An n x n mesh of (ms, mu) [kg] over the box, row-major in ms (n >= 2).

        Parameters
        ----------
        car : QuarterCar
            The nominal car (the centre of the box).
        n : int
            Points per axis [-].

        Returns
        -------
        list of (float, float)
            The n * n (ms, mu) pairs [kg].

        Raises
        ------
        ValueError
            If the box reaches a zero or negative mass.
        """
        import numpy as np

        self.vertices(car)  # validates the box
        ms_v = np.linspace(car.ms - self.ms, car.ms + self.ms, n)
        mu_v = np.linspace(car.mu - self.mu, car.mu + self.mu, n)
        return [(float(a), float(b)) for a in ms_v for b in mu_v]

    def points(self, car: QuarterCar, grid: int = 0) -> list[tuple[float, float]]:
        """The four vertices, then the points of a ``grid`` x ``grid`` mesh that are not vertices.

        Parameters
        ----------
        car : QuarterCar
            The nominal car (the centre of the box).
        grid : int
            Mesh size [-]; below 2 the vertices alone.

        Returns
        -------
        list of (float, float)
            (ms, mu) pairs [kg].

        Raises
        ------
        ValueError
            If the box reaches a zero or negative mass.
        """
        pts = list(self.vertices(car))
        if grid and grid >= 2:
            for a, b in self.grid(car, grid):
                if not any(abs(a - p[0]) < 1e-9 and abs(b - p[1]) < 1e-9 for p in pts):
                    pts.append((a, b))
        return pts
