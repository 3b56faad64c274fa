"""The sampled-data loop of plant, Kalman filter and delayed held master (docs/sensors.md sec. 3, 9).

* :mod:`.loop` -- :func:`loop_matrices`, :func:`spectral_radius`: the discrete loop at the
  controller rate and the test that decides its stability exactly (M25, M28);
* :mod:`.rms` -- :func:`sampled_rms`, :func:`sampled_gain`, :func:`wk_state_space`: RMS of the
  outputs with the ISO road and the sensor noise, and the swept road-to-acceleration gain (M29-M31);
* :mod:`.verify` -- :func:`verify_sampled`: those checks at the vertices and on a grid of the mass box;
* :mod:`.boxfilter` -- :func:`loop_decay` (the decay check of a built filter's loop over the box)
  and :func:`box_filter` (the filter decay margin that maximises it, M37).
"""

from __future__ import annotations

from .boxfilter import LoopDecay, box_filter, loop_decay
from .loop import DiscreteLoop, check_nominal_loop, loop_matrices, nominal_loop_radius, spectral_radius
from .rms import SAMPLED_OUTPUTS, SampledGain, SampledPlant, augmented_plant, sampled_gain, sampled_rms, wk_state_space
from .verify import SampledReport, sampled_hinf, verify_sampled

__all__ = [
    "DiscreteLoop",
    "loop_matrices",
    "spectral_radius",
    "nominal_loop_radius",
    "check_nominal_loop",
    "SAMPLED_OUTPUTS",
    "SampledGain",
    "SampledPlant",
    "augmented_plant",
    "sampled_gain",
    "sampled_rms",
    "wk_state_space",
    "SampledReport",
    "sampled_hinf",
    "verify_sampled",
    "LoopDecay",
    "loop_decay",
    "box_filter",
]
