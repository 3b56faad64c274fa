"""Deterministic roads: flat, the seed's isolated bump, a sine and a sampled profile (docs/model.md M15-M16)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any, ClassVar

from .. import _core, defaults
from ..validation import check_finite, check_nonnegative, check_positive, real_array
from .base import CoreRoad, Road

__all__ = ["Flat", "Bump", "Sine", "Profile"]


@dataclass(frozen=True)
class Flat(Road):
    """A flat road: x_r = 0.

    Attributes
    ----------
    kind : str
        "flat" (class constant).
    """

    kind: ClassVar[str] = "flat"

    def core_road(self, n_steps: int, dt: float) -> CoreRoad:
        return _core.RoadKind.FLAT, [], None

    def spec(self) -> dict[str, Any]:
        return {"kind": "flat"}


@dataclass(frozen=True)
class Bump(Road):
    """Isolated bump of a given length, driven over at a given speed, docs/model.md eq. M15 (seed sec. IV).

    x_r = (h/2)(1 - cos 2 pi f (t - t0)) for t0 <= t <= t0 + 1/f, 0 elsewhere, with
    f = speed / length: the faster the car, the shorter and sharper the bump it feels.
    The seed's bump is 60 mm high and takes 1/8 s at 45 km/h, so it is 1.5625 m long.

    Parameters
    ----------
    height : float
        Bump height h [m] (seed: 60 mm).
    length : float
        Bump length L [m] (seed: 1.5625 m, from 45 km/h and 8 Hz).
    speed : float
        Vehicle speed v [m/s] (seed: 45 km/h = 12.5 m/s).
    start : float
        Start time t0 [s] (>= 0).

    Raises
    ------
    ValueError
        If the height is not finite, the length or speed not > 0, or the start not >= 0.
    """

    height: float = defaults.BUMP_HEIGHT
    length: float = defaults.BUMP_LENGTH
    speed: float = defaults.BUMP_SPEED
    start: float = 0.0

    kind: ClassVar[str] = "bump"

    def __post_init__(self) -> None:
        object.__setattr__(self, "height", check_finite("bump height", self.height))
        object.__setattr__(self, "length", check_positive("bump length", self.length))
        object.__setattr__(self, "speed", check_positive("bump speed", self.speed))
        object.__setattr__(self, "start", check_nonnegative("bump start", self.start))

    @property
    def frequency(self) -> float:
        """f = v / L [Hz] (8 Hz for the seed's bump): 1/f is the time the wheel spends on it."""
        return self.speed / self.length

    def at_speed(self, speed: float) -> Bump:
        """The same bump driven at another speed.

        Parameters
        ----------
        speed : float
            Vehicle speed [m/s].

        Returns
        -------
        Bump
        """
        return Bump(self.height, self.length, speed, self.start)

    def core_road(self, n_steps: int, dt: float) -> CoreRoad:
        return _core.RoadKind.BUMP, [self.height, self.frequency, self.start], None

    def spec(self) -> dict[str, Any]:
        return {
            "kind": "bump",
            "height": self.height,
            "length": self.length,
            "frequency": self.frequency,
            "speed": self.speed,
            "start": self.start,
        }


@dataclass(frozen=True)
class Sine(Road):
    """x_r = a sin(2 pi f t + phase).

    Parameters
    ----------
    amplitude, frequency, phase : float
        a [m], f [Hz] and the phase [rad].

    Raises
    ------
    ValueError
        If the amplitude or phase is not finite, or the frequency not > 0.
    """

    amplitude: float = 0.01
    frequency: float = 1.0
    phase: float = 0.0

    kind: ClassVar[str] = "sine"

    def __post_init__(self) -> None:
        object.__setattr__(self, "amplitude", check_finite("sine amplitude", self.amplitude))
        object.__setattr__(self, "frequency", check_positive("sine frequency", self.frequency))
        object.__setattr__(self, "phase", check_finite("sine phase", self.phase))

    def core_road(self, n_steps: int, dt: float) -> CoreRoad:
        return _core.RoadKind.SINE, [self.amplitude, self.frequency, self.phase], None

    def spec(self) -> dict[str, Any]:
        return {"kind": "sine", "amplitude": self.amplitude, "frequency": self.frequency, "phase": self.phase}


@dataclass(frozen=True, eq=False)
class Profile(Road):
    """Heights [m] sampled at the run's dt, t_k = k dt (docs/model.md eq. M16).

    Linear between samples, so x_r' on step k is (h[k+1] - h[k]) / dt.

    Parameters
    ----------
    heights : array_like
        At least n_steps + 1 finite heights [m].
    dt : float
        Sample step [s]; must equal the simulation's dt.

    Raises
    ------
    ValueError
        If the heights are not real, fewer than 2, or not finite, or dt is not > 0.
    """

    heights: Any = None
    dt: float = defaults.DT

    kind: ClassVar[str] = "profile"

    def __post_init__(self) -> None:
        import numpy as np

        h = np.ascontiguousarray(real_array("profile heights", self.heights).ravel())
        if h.size < 2:
            raise ValueError(f"profile heights must have >= 2 samples, got {h.size}")
        bad = ~np.isfinite(h)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"profile heights[{i}] must be finite, got {h[i]!r}")
        h.setflags(write=False)
        object.__setattr__(self, "heights", h)
        object.__setattr__(self, "dt", check_positive("profile dt", self.dt))

    def check_run(self, n_steps: int, dt: float) -> None:
        """Check that the profile fits a run: the same dt, and n_steps + 1 samples or more.

        Parameters
        ----------
        n_steps, dt
            Steps [-] and integration step [s] of the run.

        Raises
        ------
        ValueError
            If dt differs from the profile's (to 1e-12 relative) or the profile is too short.
        """
        if abs(self.dt - dt) > 1e-12 * dt:
            raise ValueError(f"profile dt={self.dt!r} must equal the simulation dt={dt!r}")
        if self.heights.size < n_steps + 1:
            raise ValueError(
                f"profile length {self.heights.size} is shorter than the run, which needs "
                f"n_steps + 1 = {n_steps + 1} samples"
            )

    def core_road(self, n_steps: int, dt: float) -> CoreRoad:
        self.check_run(n_steps, dt)
        return _core.RoadKind.PROFILE, [], self.heights

    def spec(self) -> dict[str, Any]:
        import numpy as np

        return {
            "kind": "profile",
            "dt": self.dt,
            "sha256": hashlib.sha256(np.ascontiguousarray(self.heights).tobytes()).hexdigest(),
        }
