"""suspension: design, verify and stress-test master-slave controllers of
hydraulic active suspensions (a Rust core with a Python API).

Equations and the seed paper's errata: docs/model.md; the module map:
docs/architecture.md. Every name below loads its module when first used, so
``import suspension`` is fast and imports neither numpy nor the solvers.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ._version import __version__ as __version__

#: Public name -> the module that defines it.
_NAMES = {
    "QuarterCar": ".params",
    "HydraulicActuator": ".params",
    "Uncertainty": ".params",
    "Passive": ".controllers",
    "ValveCommand": ".controllers",
    "MasterSlave": ".controllers",
    "SEED_K": ".controllers",
    "simulate": ".simulation",
    "SimResult": ".simulation",
    "Metrics": ".simulation",
    "monte_carlo": ".montecarlo",
    "MonteCarloResult": ".montecarlo",
    "ISO8608": ".montecarlo",
    "design_master": ".synthesis",
    "MasterDesign": ".synthesis",
    "load_design": ".synthesis",
    "InfeasibleDesignError": ".errors",
    "DesignVerificationError": ".errors",
    "SolverError": ".errors",
    "reproduce": ".reproduction",
    "certify": ".synthesis",
    "tune": ".tuning",
    "tradeoff": ".tuning",
    "load_tradeoff": ".tuning",
    "Sensors": ".sensors",
    "kalman_estimator": ".analysis",
    "verify_sampled": ".analysis",
    "tune_observer": ".tuning",
    "RigController": ".rig",
    "load_rig": ".rig",
    "SensorFault": ".faults",
    "FaultMonitor": ".faults",
    "Preview": ".preview",
}
#: Subpackages and modules reachable as attributes (``suspension.analysis``).
_MODULES = (
    "roads",
    "analysis",
    "synthesis",
    "montecarlo",
    "reproduction",
    "tuning",
    "params",
    "controllers",
    "simulation",
    "errors",
    "defaults",
    "sensors",
    "rig",
    "faults",
    "fmi",
    "preview",
)

__all__ = [
    "QuarterCar",
    "HydraulicActuator",
    "Uncertainty",
    "Passive",
    "ValveCommand",
    "MasterSlave",
    "SEED_K",
    "simulate",
    "SimResult",
    "Metrics",
    "roads",
    "monte_carlo",
    "MonteCarloResult",
    "ISO8608",
    "design_master",
    "MasterDesign",
    "load_design",
    "InfeasibleDesignError",
    "DesignVerificationError",
    "SolverError",
    "reproduce",
    "analysis",
    "certify",
    "tune",
    "tradeoff",
    "load_tradeoff",
    "tuning",
    "Sensors",
    "kalman_estimator",
    "verify_sampled",
    "tune_observer",
    "sensors",
    "RigController",
    "load_rig",
    "rig",
    "SensorFault",
    "FaultMonitor",
    "faults",
    "Preview",
    "preview",
]


def __getattr__(name: str) -> Any:
    if name in _NAMES:
        value = getattr(importlib.import_module(_NAMES[name], __name__), name)
        globals()[name] = value  # later look-ups are plain attribute reads
        return value
    if name in _MODULES:
        return importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__) | set(_MODULES))


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from . import analysis, preview, rig, roads, sensors, tuning
    from .analysis import kalman_estimator, verify_sampled
    from .controllers import SEED_K, MasterSlave, Passive, ValveCommand
    from .errors import DesignVerificationError, InfeasibleDesignError, SolverError
    from .montecarlo import ISO8608, MonteCarloResult, monte_carlo
    from .params import HydraulicActuator, QuarterCar, Uncertainty
    from .preview import Preview
    from .reproduction import reproduce
    from .rig import RigController, load_rig
    from .sensors import Sensors
    from .simulation import Metrics, SimResult, simulate
    from .synthesis import MasterDesign, certify, design_master, load_design
    from .tuning import load_tradeoff, tradeoff, tune, tune_observer
