"""The package's default masters: certified designs at the seed's spec, shipped as design files.

``suspension simulate`` and ``suspension montecarlo`` use :func:`default_design`
when no gain or design is given, so that their first run is a stable one and
never the seed's published K (unstable at the seed's own 5 ms delay,
docs/model.md erratum 11). The files (``data/designs/``) are written by
``benches/ship_designs.py`` and re-verified by tests/test_designs.py; a delay
with no shipped file is designed on the fly (method "wirtinger", or "brl" at
zero delay) and kept for the rest of the process.
"""

from __future__ import annotations

import os
from typing import Any

from .result import MasterDesign

__all__ = [
    "DESIGN_DIR",
    "COMFORT_FILE",
    "TRADEOFF_FILE",
    "COMFORT_DELAY",
    "shipped_name",
    "shipped_delays",
    "default_design",
]

#: Where the shipped design files are.
DESIGN_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "designs")

#: The comfort-tuned design at the seed's spec and 5 ms (``suspension.tune`` with the default goals,
#: certified and verified), and the trade-off family around it (``suspension.tradeoff``); both are
#: written by ``benches/ship_designs.py --comfort`` and drawn by ``suspension reproduce``.
COMFORT_FILE = os.path.join(DESIGN_DIR, "comfort-5ms.json")
TRADEOFF_FILE = os.path.join(DESIGN_DIR, "tradeoff-5ms.json")
#: The delay the comfort design and the family were tuned, certified and verified at [s].
COMFORT_DELAY = 0.005

_CACHE: dict[float, MasterDesign] = {}


def shipped_name(delay: float) -> str:
    """The file name of the shipped design for a delay.

    Parameters
    ----------
    delay : float
        The delay [s].

    Returns
    -------
    str
        E.g. ``seed-spec-5ms.json``.
    """
    return f"seed-spec-{round(delay * 1e6) / 1e3:g}ms.json"


def shipped_delays() -> list[float]:
    """The delays [s] that have a shipped design, in increasing order."""
    out = []
    for name in os.listdir(DESIGN_DIR) if os.path.isdir(DESIGN_DIR) else []:
        if name.startswith("seed-spec-") and name.endswith("ms.json"):
            out.append(float(name[len("seed-spec-") : -len("ms.json")]) * 1e-3)
    return sorted(out)


def default_design(delay: float, **design_kw: Any) -> MasterDesign:
    """The package's certified master for the seed's spec at ``delay``.

    Parameters
    ----------
    delay : float
        The input delay [s] the design must be certified and verified for.
    **design_kw
        Passed to :func:`~suspension.synthesis.design.design_master` when no design is
        shipped for this delay.

    Returns
    -------
    MasterDesign
        The shipped design (verified on loading), or one designed now.
    """
    from .designfile import load_design

    key = round(float(delay), 12)
    if key in _CACHE:
        return _CACHE[key]
    path = os.path.join(DESIGN_DIR, shipped_name(key))
    if os.path.exists(path) and abs(round(key * 1e6) / 1e6 - key) < 1e-15:
        d = load_design(path)
    else:
        d = _design_now(key, design_kw)
    _CACHE[key] = d
    return d


def _design_now(delay: float, design_kw: dict[str, Any]) -> MasterDesign:
    """A design for a delay with no shipped file; else the shipped design of the next longer delay that
    the independent verification passes at ``delay`` (the Wirtinger LMIs are badly conditioned for a
    delay far below a millisecond, where a design for 1 ms is stable anyway)."""
    from ..errors import InfeasibleDesignError, SolverError
    from ..threads import blas_threads
    from .design import design_master
    from .designfile import load_design

    try:
        with blas_threads(1):
            return design_master(delay=delay, method="brl" if delay == 0 else "wirtinger", **design_kw)
    except (InfeasibleDesignError, SolverError) as e:
        first = e
    from .. import analysis as an

    for d_ship in shipped_delays():
        if d_ship < delay:
            continue
        d = load_design(os.path.join(DESIGN_DIR, shipped_name(d_ship)))
        with blas_threads(1):
            if an.verify(d.K, delay=delay, raise_on_fail=False).passed:
                d.warn_if_delay_differs(delay)
                return d
    raise first


def comfort_design() -> MasterDesign:
    """The shipped comfort-tuned design at the seed's spec and 5 ms, verified on loading (then kept).

    It is ``suspension.tune`` with the default goals (Wk RMS on ISO C at 20 m/s, the bounds of
    docs/tuning.md), certified by ``certify`` over the mass box and verified; about half the
    passive car's Wk RMS there and below the passive car's peak on the seed's bump at every
    vertex (``suspension reproduce``, report.md section 7).

    Returns
    -------
    MasterDesign
        ``method == "tuned"``, ``delay == COMFORT_DELAY``.
    """
    from .designfile import load_design

    key = -1.0  # not a delay: the comfort design's place in the cache
    if key not in _CACHE:
        _CACHE[key] = load_design(COMFORT_FILE)
    return _CACHE[key]
