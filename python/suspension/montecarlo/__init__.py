"""Monte-Carlo robustness runs through the compiled core (docs/montecarlo.md).

``monte_carlo(design_or_K, samples, ...)`` runs one closed-loop simulation per
row of ``samples`` in the compiled core (``_core.simulate_batch``: rayon, GIL
released, per-run metrics only) and returns a :class:`MonteCarloResult`.

* :mod:`.sampling` -- sample tables: :func:`mass_box`, :func:`sample`
  (uniform / normal / choice, Latin hypercube or Sobol), :func:`table`;
* :mod:`.config` -- a run's configuration: defaults filled in, validated, hashed;
* :mod:`.engine` -- :func:`monte_carlo`, :func:`run_chunk` (one task per chunk);
* :mod:`.store` -- the results directory (atomic chunk files, resume), :func:`load`;
* :mod:`.results` -- :class:`MonteCarloResult`, violation probabilities with
  confidence intervals, percentiles, plots.
"""

from __future__ import annotations

from ..roads import Iso8608, iso8608
from .engine import MAX_BATCH_STEPS, monte_carlo, run_chunk
from .results import METRICS, MonteCarloResult, Summary, clopper_pearson_interval, wilson_interval
from .sampling import PARAMETERS, Choice, Normal, Uniform, mass_box, sample, table
from .store import load

#: The ISO 8608 road type (an alias of :class:`suspension.roads.Iso8608`).
ISO8608 = Iso8608

__all__ = [
    "monte_carlo",
    "MonteCarloResult",
    "Summary",
    "ISO8608",
    "iso8608",
    "Uniform",
    "Normal",
    "Choice",
    "mass_box",
    "sample",
    "table",
    "load",
    "run_chunk",
    "PARAMETERS",
    "METRICS",
    "MAX_BATCH_STEPS",
    "wilson_interval",
    "clopper_pearson_interval",
]
