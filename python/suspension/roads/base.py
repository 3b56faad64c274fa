"""The road base class: what the compiled core needs of a road and how the Monte-Carlo manifest names it."""

from __future__ import annotations

from typing import Any, ClassVar

__all__ = ["Road", "CoreRoad"]

#: What the compiled core needs of a road: its kind, three parameters and, for a profile, the heights.
CoreRoad = tuple[Any, list[float], Any]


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
