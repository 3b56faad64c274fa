"""Independent analysis of a master state feedback u = K x under input delay.

Everything here uses numpy/scipy only and takes a gain K, never the output
of an SDP solver, so it can check any design; it never imports
``suspension.synthesis`` (which uses it to verify its results).

The model is the 5-state main linear structure of the seed, eq. (7)/(9)/(11):
the delayed closed loop is dx/dt = A x + B K x(t - tau) + B1 w, w = dxr/dt.

* :mod:`.model` -- :func:`linear_model`, :func:`vertex_models`: A, B, B1, C1, C2 at given masses;
* :mod:`.roots` -- :func:`rightmost_root_dde`, :func:`rightmost_root`: characteristic roots
  of the delayed loop (spectral collocation + Newton);
* :mod:`.frequency` -- :func:`hinf_norm_dde`, :func:`hinf_norm`: swept H-infinity norms, exact delay;
* :mod:`.margins` -- :func:`delay_margin_dde`, :func:`delay_margin`;
* :mod:`.curves` -- :func:`gamma_vs_delay`: certified gamma of a design method over delays;
* :mod:`.verify` -- :func:`verify`: the stability / H-infinity / delay-margin checks of a gain;
* :mod:`.iso_spectra` -- :class:`RoadSpectrum` (ISO 8608 road-velocity PSD), :func:`wk_magnitude` (ISO 2631-1 Wk);
* :mod:`.response` -- :func:`loop_models`, :func:`output_response`: exact-delay responses of the
  outputs (body acceleration, deflection, tire load, force, pressure) and their gradients in K;
* :mod:`.comfort` -- :func:`evaluate`, :func:`rms`: stationary RMS of the outputs on ISO 8608 roads
  (checked quadrature), rightmost roots and H-infinity peaks, with gradients;
* :mod:`.transient` -- :func:`bump_response`: the linear loop's peaks on a bump (FFT);
* :mod:`.estimator` -- :func:`kalman_estimator`: the ZOH model at the controller rate and its
  steady-state Kalman filter on a :class:`~suspension.sensors.Sensors` set (PBH detectability);
* :mod:`.sampled` (a subpackage: ``loop``, ``rms``, ``verify``, ``boxfilter``) -- the sampled-data
  loop of plant, filter and delayed held master: :func:`verify_sampled` (spectral radius, swept
  gain, Wk RMS with sensor noise over the mass box), :func:`loop_decay`, :func:`box_filter`;
* :mod:`.preview` -- :func:`preview_bound`: the LQ optimum with a road preview of tp at given 3 sigma
  bounds (Tomizuka's preview gains; docs/preview.md);
* :mod:`.feedforward` -- :func:`preview_feedforward`: the best preview gains for a fixed feedback K at
  those bounds (a convex problem in the gains).
"""

from __future__ import annotations

from .comfort import LoopFigures, evaluate, plant_rules, rms
from .curves import GammaDelayCurve, gamma_vs_delay
from .estimator import Estimator, check_detectable, discretize, kalman_estimator
from .feedforward import PreviewFeedforward, preview_feedforward
from .frequency import (
    ModalForm,
    closed_loop_response,
    frequency_response,
    hinf_norm,
    hinf_norm_dde,
    hinf_norm_rank1,
    passive_response,
)
from .iso_spectra import RoadSpectrum, gd_n0, road_velocity_psd, wk_magnitude
from .margins import delay_margin, delay_margin_dde
from .model import LinearModel, linear_model, vertex_models
from .preview import PreviewBound, preview_bound
from .response import (
    OUTPUTS,
    UNITS,
    LoopModel,
    loop_model,
    loop_models,
    output_response,
    quadrature_rule,
    rightmost_root_grad,
)
from .roots import (
    characteristic_roots_dde,
    quick_abscissa,
    refine_root,
    rightmost_root,
    rightmost_root_and_modes,
    rightmost_root_dde,
)
from .sampled import (
    SAMPLED_OUTPUTS,
    DiscreteLoop,
    LoopDecay,
    SampledGain,
    SampledPlant,
    SampledReport,
    box_filter,
    loop_decay,
    loop_matrices,
    sampled_gain,
    sampled_hinf,
    sampled_rms,
    spectral_radius,
    verify_sampled,
    wk_state_space,
)
from .transient import BumpFigures, BumpInput, bump_response
from .verify import VerificationReport, verify

__all__ = [
    "PreviewBound",
    "preview_bound",
    "PreviewFeedforward",
    "preview_feedforward",
    "LinearModel",
    "linear_model",
    "vertex_models",
    "characteristic_roots_dde",
    "rightmost_root_dde",
    "rightmost_root_and_modes",
    "rightmost_root",
    "refine_root",
    "quick_abscissa",
    "frequency_response",
    "closed_loop_response",
    "passive_response",
    "hinf_norm_dde",
    "hinf_norm_rank1",
    "ModalForm",
    "hinf_norm",
    "delay_margin_dde",
    "delay_margin",
    "gamma_vs_delay",
    "GammaDelayCurve",
    "VerificationReport",
    "verify",
    "RoadSpectrum",
    "gd_n0",
    "road_velocity_psd",
    "wk_magnitude",
    "OUTPUTS",
    "UNITS",
    "LoopModel",
    "loop_model",
    "loop_models",
    "output_response",
    "quadrature_rule",
    "rightmost_root_grad",
    "LoopFigures",
    "evaluate",
    "rms",
    "plant_rules",
    "BumpInput",
    "BumpFigures",
    "bump_response",
    "Estimator",
    "check_detectable",
    "discretize",
    "kalman_estimator",
    "DiscreteLoop",
    "loop_matrices",
    "spectral_radius",
    "SAMPLED_OUTPUTS",
    "SampledGain",
    "SampledPlant",
    "sampled_gain",
    "sampled_rms",
    "wk_state_space",
    "SampledReport",
    "LoopDecay",
    "loop_decay",
    "box_filter",
    "sampled_hinf",
    "verify_sampled",
]
