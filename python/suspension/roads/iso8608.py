"""ISO 8608 random roads, generated in the compiled core (docs/roads_and_comfort.md)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar

from .. import _core, defaults
from ..validation import ISO8608_CLASSES, check_positive, parse_class
from .base import CoreRoad, Road
from .shapes import Profile

__all__ = ["Iso8608", "ISO8608_CLASSES", "parse_class"]


@dataclass(frozen=True)
class Iso8608(Road):
    """ISO 8608 random road of class A-H at ``speed``, generated in the compiled core.

    One-sided spatial PSD Gd(n0) (n0/n)^2, n0 = 0.1 cycles/m, with a low
    cut-off that keeps the profile stationary (docs/roads_and_comfort.md). A
    single run drives on the profile of (``seed``, ``run_index``); run i of a
    Monte-Carlo batch seeded s drives on the profile of (s, i).

    Parameters
    ----------
    road_class : str
        One of "A" ... "H".
    speed : float
        Vehicle speed [m/s].
    seed, run_index : int
        Seed and run index of the generator, in [0, 2**64).
    cutoff : float
        Low spatial cut-off n_c [cycles/m].

    Raises
    ------
    ValueError
        If the class is not one of A-H, speed or cutoff is not > 0, or seed or
        run_index is not an integer in [0, 2**64).
    """

    road_class: str = "C"
    speed: float = 20.0
    seed: int = 0
    run_index: int = 0
    cutoff: float = defaults.ISO8608_CUTOFF

    kind: ClassVar[str] = "iso8608"

    def __post_init__(self) -> None:
        object.__setattr__(self, "road_class", parse_class(self.road_class))
        object.__setattr__(self, "speed", check_positive("road speed", self.speed))
        object.__setattr__(self, "cutoff", check_positive("road cutoff", self.cutoff))
        for name in ("seed", "run_index"):
            v = getattr(self, name)
            if isinstance(v, bool) or not hasattr(v, "__index__") or not 0 <= int(v) < 2**64:
                raise ValueError(f"road {name} must be an integer in [0, 2**64), got {v!r}")
            object.__setattr__(self, name, int(v))

    @property
    def class_index(self) -> int:
        """0 for class A ... 7 for class H."""
        return ISO8608_CLASSES.index(self.road_class)

    @property
    def gd_n0(self) -> float:
        """Gd(n0) [m^3] of the class."""
        return 16e-6 * 4.0**self.class_index

    def for_run(self, seed: int, run_index: int) -> Iso8608:
        """The same road with the generator of run ``run_index`` of a batch seeded ``seed``.

        Parameters
        ----------
        seed, run_index : int
            Batch seed and run index, in [0, 2**64).

        Returns
        -------
        Iso8608
            Same class, speed and cutoff.
        """
        return Iso8608(self.road_class, self.speed, seed, run_index, self.cutoff)

    def heights(self, n_samples: int, dt: float) -> Any:
        """``n_samples`` heights at t_k = k dt, from this road's (seed, run_index).

        Parameters
        ----------
        n_samples, dt
            Number of heights [-] and sample step [s].

        Returns
        -------
        numpy.ndarray
            Heights [m], generated in the compiled core (the same as a run on this road sees).
        """
        return _core.iso8608_profile(
            self.road_class, self.speed, dt, int(n_samples), int(self.seed), int(self.run_index), self.cutoff
        )

    def profile(self, n_steps: int, dt: float, seed: int | None = None, run_index: int | None = None) -> Profile:
        """The sampled profile (n_steps + 1 heights) of (seed, run_index), by default this road's own.

        Parameters
        ----------
        n_steps, dt
            Steps [-] and integration step [s] of the run.
        seed, run_index : int, optional
            Batch seed and run index (default: this road's).

        Returns
        -------
        Profile
            The heights [m] at t_k = k dt, k = 0..n_steps.
        """
        r = self.for_run(self.seed if seed is None else seed, self.run_index if run_index is None else run_index)
        return Profile(r.heights(n_steps + 1, dt), dt)

    def core_road(self, n_steps: int, dt: float) -> CoreRoad:
        return _core.RoadKind.ISO8608, [float(self.class_index), self.speed, self.cutoff], None

    def spec(self) -> dict[str, Any]:
        return {"kind": "iso8608", "road_class": self.road_class, "speed": self.speed, "cutoff": self.cutoff}
