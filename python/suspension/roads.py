"""Road inputs (docs/model.md sec. 4).

All roads are functions of time as the wheel sees them; speeds only set the
length of a bump (L = v / f) or the spatial-to-temporal map of a random road.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .params import check_finite, check_nonnegative, check_positive, real_array

__all__ = ["Road", "Flat", "Bump", "Sine", "Profile", "Iso8608", "flat", "bump", "sine", "profile", "iso8608",
           "ISO8608_CLASSES"]

#: ISO 8608 road classes; Gd(n0) = 16e-6 * 4**k m^3 for k = 0 (A) ... 7 (H).
ISO8608_CLASSES = "ABCDEFGH"

KMH = 1.0 / 3.6


class Road:
    """Base class: ``core_args(n_steps, dt)`` gives the compiled core's road spec."""

    kind = "flat"

    def core_args(self, n_steps: int, dt: float) -> tuple[str, list[float], Optional[np.ndarray]]:
        raise NotImplementedError


@dataclass(frozen=True)
class Flat(Road):
    """A flat road: x_r = 0."""

    def core_args(self, n_steps, dt):
        return "flat", [], None


@dataclass(frozen=True)
class Bump(Road):
    """Isolated bump, docs/model.md eq. M15 (seed sec. IV):
    x_r = (h/2)(1 - cos 2 pi f (t - t0)) for t0 <= t <= t0 + 1/f, 0 elsewhere.

    height h [m] (seed: 60 mm), frequency f [Hz] (seed: 8 Hz), speed [m/s]
    (seed: 45 km/h; sets the bump length L = speed / f), start t0 [s].
    """

    height: float = 0.06
    frequency: float = 8.0
    speed: float = 45.0 * KMH
    start: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "height", check_finite("bump height", self.height))
        object.__setattr__(self, "frequency", check_positive("bump frequency", self.frequency))
        object.__setattr__(self, "speed", check_positive("bump speed", self.speed))
        object.__setattr__(self, "start", check_nonnegative("bump start", self.start))

    @property
    def length(self) -> float:
        """Bump length L = v / f [m] (1.5625 m for the seed's bump)."""
        return self.speed / self.frequency

    def core_args(self, n_steps, dt):
        return "bump", [self.height, self.frequency, self.start], None


@dataclass(frozen=True)
class Sine(Road):
    """x_r = a sin(2 pi f t + phase); amplitude a [m], frequency f [Hz], phase [rad]."""

    amplitude: float = 0.01
    frequency: float = 1.0
    phase: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "amplitude", check_finite("sine amplitude", self.amplitude))
        object.__setattr__(self, "frequency", check_positive("sine frequency", self.frequency))
        object.__setattr__(self, "phase", check_finite("sine phase", self.phase))

    def core_args(self, n_steps, dt):
        return "sine", [self.amplitude, self.frequency, self.phase], None


@dataclass(frozen=True, eq=False)
class Profile(Road):
    """Heights [m] sampled at the run's dt, t_k = k dt (docs/model.md eq. M16):
    linear between samples, so x_r' on step k is (h[k+1] - h[k]) / dt.
    ``dt`` must equal the simulation's dt; the profile needs n_steps + 1 samples.
    """

    heights: np.ndarray = None  # type: ignore[assignment]
    dt: float = 1e-4

    def __post_init__(self):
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

    def core_args(self, n_steps, dt):
        if abs(self.dt - dt) > 1e-12 * dt:
            raise ValueError(f"profile dt={self.dt!r} must equal the simulation dt={dt!r}")
        if self.heights.size < n_steps + 1:
            raise ValueError(
                f"profile length {self.heights.size} is shorter than the run, which needs n_steps + 1 = {n_steps + 1} samples")
        return "profile", [], self.heights


def flat() -> Flat:
    return Flat()


def bump(height: float = 0.06, frequency: float = 8.0, speed: float = 45.0 * KMH, start: float = 0.0) -> Bump:
    """The seed's isolated bump (sec. IV): 60 mm, 8 Hz, 45 km/h by default."""
    return Bump(height, frequency, speed, start)


def sine(amplitude: float = 0.01, frequency: float = 1.0, phase: float = 0.0) -> Sine:
    return Sine(amplitude, frequency, phase)


def profile(heights, dt: float = 1e-4) -> Profile:
    """A sampled height profile at the simulation step dt."""
    return Profile(heights, dt)


@dataclass(frozen=True)
class Iso8608(Road):
    """ISO 8608 random road of class A-H at ``speed`` [m/s], generated in the core
    from ``seed`` (and ``run_index``) at the run's dt (docs/roads_and_comfort.md):
    one-sided spatial PSD Gd(n0) (n0/n)^2, n0 = 0.1 cycles/m, with a low cut-off
    ``cutoff`` [cycles/m] that keeps the profile stationary.
    """

    road_class: str = "C"
    speed: float = 20.0
    seed: int = 0
    run_index: int = 0
    cutoff: float = 0.01

    def __post_init__(self):
        c = str(self.road_class).strip().upper()
        if len(c) != 1 or c not in ISO8608_CLASSES:
            raise ValueError(f"road class must be one of A-H, got {self.road_class!r}")
        object.__setattr__(self, "road_class", c)
        object.__setattr__(self, "speed", check_positive("road speed", self.speed))
        object.__setattr__(self, "cutoff", check_positive("road cutoff", self.cutoff))
        for name in ("seed", "run_index"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 0 or v >= 2**64:
                raise ValueError(f"road {name} must be an integer in [0, 2**64), got {v!r}")

    @property
    def gd_n0(self) -> float:
        """Gd(n0) [m^3] of the class."""
        return 16e-6 * 4.0 ** ISO8608_CLASSES.index(self.road_class)

    def heights(self, n_samples: int, dt: float) -> np.ndarray:
        from . import _core

        return _core.iso8608_profile(self.road_class, self.speed, dt, int(n_samples), int(self.seed),
                                     int(self.run_index), self.cutoff)

    def core_args(self, n_steps, dt):
        return "profile", [], self.heights(n_steps + 1, dt)


def iso8608(road_class: str = "C", speed: float = 20.0, seed: int = 0, run_index: int = 0,
            cutoff: float = 0.01) -> Iso8608:
    """An ISO 8608 random road (class A-H) at ``speed`` [m/s]."""
    return Iso8608(road_class, speed, seed, run_index, cutoff)
