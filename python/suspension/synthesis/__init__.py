"""Robust H-infinity master synthesis over the mass polytope with input delay (seed sec. III.A).

Methods (``method=`` of :func:`design_master`), derived in docs/synthesis.md:

* ``"seed"`` -- the seed's Theorem 2, corrected (free-weighting matrices,
  functional (16), Jensen-type bound via M, -P Q^-1 P <= Q - 2P);
* ``"brl"`` -- delay-free bounded-real-lemma state-feedback LMI (tau = 0);
* ``"wirtinger"`` -- Wirtinger-based integral inequality (Seuret & Gouaisbaut,
  Automatica 49 (2013) 2860-2866) with a descriptor slack and
  vertex-dependent Lyapunov-Krasovskii matrices; less conservative;
* ``"direct"`` -- structured direct search over K (hinfstruct-like); not a certificate.

:func:`certify` (:mod:`.certificate`) certifies a given K: the same LMIs with K fixed, convex in
the Lyapunov-Krasovskii variables (docs/tuning.md).

Modules: :mod:`.scaling` (vertex data and scaling), :mod:`.blocks` (the LMI
blocks of each method), :mod:`.problem` (the compiled problem, the gamma
bisection), :mod:`.direct` (the direct search), :mod:`.design`
(``design_master``, ``verify_design``), :mod:`.result` (``MasterDesign``), :mod:`.designfile`
(``load_design``), :mod:`.shipped` (``default_design``, ``comfort_design``). Every result is
verified by ``suspension.analysis`` plus the eigenvalues of the LMI blocks
rebuilt in numpy from the returned variables.
"""

from __future__ import annotations

from .blocks import lmi_margin
from .certificate import CERTIFY_METHODS, Certificate, FixedGainProblem, certify
from .design import METHODS, design_master, verify_design
from .designfile import load_design
from .problem import lmi_design
from .result import MasterDesign
from .scaling import Plant, Scaling
from .shipped import COMFORT_FILE, TRADEOFF_FILE, comfort_design, default_design

__all__ = [
    "certify",
    "Certificate",
    "FixedGainProblem",
    "CERTIFY_METHODS",
    "MasterDesign",
    "verify_design",
    "Plant",
    "Scaling",
    "design_master",
    "lmi_design",
    "lmi_margin",
    "METHODS",
    "load_design",
    "default_design",
    "comfort_design",
    "COMFORT_FILE",
    "TRADEOFF_FILE",
]
