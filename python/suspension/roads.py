"""Road inputs (docs/model.md sec. 4, docs/roads_and_comfort.md).

All roads are functions of time as the wheel sees them; speeds set the
length of a bump (L = v / f) or the spatial-to-temporal map of a random road.
One ISO 8608 type, :class:`Iso8608`, serves single runs and Monte-Carlo batches.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any, ClassVar

from . import _core, defaults
from .validation import check_finite, check_nonnegative, check_positive, real_array

__all__ = [
    "Road",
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
    "ISO8608_CLASSES",
    "KMH",
]

#: ISO 8608 road classes; Gd(n0) = 16e-6 * 4**k m^3 for k = 0 (A) ... 7 (H).
ISO8608_CLASSES = "ABCDEFGH"

KMH = defaults.KMH

#: What the compiled core needs of a road: its kind, three parameters and, for a profile, the heights.
CoreRoad = tuple[Any, list[float], Any | None]


class Road:
    """Base class of the roads: what the compiled core and the Monte-Carlo manifest need of each.

    Attributes
    ----------
    kind : str
        The road's name in :meth:`spec` (class constant of each road).
    """

    kind: ClassVar[str] = "flat"

    def core_road(self, n_steps: int, dt: float) -> CoreRoad:  # pragma: no cover - every road overrides it
        """What the compiled core needs of this road for a run of ``n_steps`` steps.

        Parameters
        ----------
        n_steps : int
            Steps of the run [-].
        dt : float
            Integration step [s].

        Returns
        -------
        kind : suspension._core.RoadKind
            FLAT, BUMP, SINE, PROFILE or ISO8608.
        params : list of float
            Flat and Profile: []; Bump: [height m, frequency Hz, start s] (the speed only sets
            the length); Sine: [amplitude m, frequency Hz, phase rad]; Iso8608: [class index
            0..7, speed m/s, cutoff cycles/m] (seed and run index are passed separately).
        profile : numpy.ndarray or None
            The heights [m] of a :class:`Profile`; None for the others (the core generates
            an ISO 8608 road itself).

        Raises
        ------
        ValueError
            For a :class:`Profile` that does not fit the run (see :meth:`Profile.check_run`).
        """
        raise NotImplementedError

    def spec(self) -> dict[str, Any]:  # pragma: no cover - every road overrides it
        """A JSON-safe description of the road (``kind`` and its fields, in their units).

        Returns
        -------
        dict
            The Monte-Carlo manifest hashes it, so two runs on the same road share a hash.
            Flat: kind only; Bump: height [m], frequency [Hz], speed [m/s], start [s]; Sine:
            amplitude [m], frequency [Hz], phase [rad]; Profile: dt [s] and the SHA-256 of the
            heights' bytes (the manifest stays small); Iso8608: road_class, speed [m/s], cutoff
            [cycles/m], not the seed and run index, which a batch sets per run.
        """
        raise NotImplementedError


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
    """Isolated bump, docs/model.md eq. M15 (seed sec. IV).

    x_r = (h/2)(1 - cos 2 pi f (t - t0)) for t0 <= t <= t0 + 1/f, 0 elsewhere.

    Parameters
    ----------
    height : float
        Bump height h [m] (seed: 60 mm).
    frequency : float
        f [Hz] (seed: 8 Hz).
    speed : float
        Vehicle speed [m/s] (seed: 45 km/h); sets the bump length L = speed / f.
    start : float
        Start time t0 [s] (>= 0).

    Raises
    ------
    ValueError
        If the height is not finite, the frequency or speed not > 0, or the start not >= 0.
    """

    height: float = defaults.BUMP_HEIGHT
    frequency: float = defaults.BUMP_FREQUENCY
    speed: float = defaults.BUMP_SPEED_KMH * KMH
    start: float = 0.0

    kind: ClassVar[str] = "bump"

    def __post_init__(self) -> None:
        object.__setattr__(self, "height", check_finite("bump height", self.height))
        object.__setattr__(self, "frequency", check_positive("bump frequency", self.frequency))
        object.__setattr__(self, "speed", check_positive("bump speed", self.speed))
        object.__setattr__(self, "start", check_nonnegative("bump start", self.start))

    @property
    def length(self) -> float:
        """Bump length L = v / f [m] (1.5625 m for the seed's bump)."""
        return self.speed / self.frequency

    def core_road(self, n_steps: int, dt: float) -> CoreRoad:
        return _core.RoadKind.BUMP, [self.height, self.frequency, self.start], None

    def spec(self) -> dict[str, Any]:
        return {
            "kind": "bump",
            "height": self.height,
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
        c = str(self.road_class).strip().upper()
        if len(c) != 1 or c not in ISO8608_CLASSES:
            raise ValueError(f"road class must be one of A-H, got {self.road_class!r}")
        object.__setattr__(self, "road_class", c)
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


def flat() -> Flat:
    """A flat road."""
    return Flat()


def bump(
    height: float = defaults.BUMP_HEIGHT,
    frequency: float = defaults.BUMP_FREQUENCY,
    speed: float = defaults.BUMP_SPEED_KMH * KMH,
    start: float = 0.0,
) -> Bump:
    """The seed's isolated bump (sec. IV): 60 mm, 8 Hz, 45 km/h by default; see :class:`Bump`.

    Parameters
    ----------
    height, frequency, speed, start : float
        Height h [m], frequency f [Hz], vehicle speed [m/s] (the length is speed / f), start time t0 [s].

    Returns
    -------
    Bump
    """
    return Bump(height, frequency, speed, start)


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
    """A road object from a road or its name: "bump" (the seed's), "flat" or "iso8608:<A..H>" (20 m/s).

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
        if s.startswith("iso8608"):
            _, _, cls = s.partition(":")
            return Iso8608(cls.upper() or "C")
    raise ValueError(f"road must be a suspension.roads road, 'bump', 'flat' or 'iso8608:<A..H>', got {road!r}")
