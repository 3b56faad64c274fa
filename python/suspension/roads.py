"""Road inputs (docs/model.md sec. 4).

All roads are functions of time as the wheel sees them; speeds only set the
length of a bump (L = v / f) or the spatial-to-temporal map of a random road.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from .params import check_finite, check_nonnegative, check_positive

__all__ = ["Road", "Flat", "Bump", "Sine", "Profile", "flat", "bump", "sine", "profile"]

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
        h = np.ascontiguousarray(np.asarray(self.heights, dtype=float).ravel())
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
