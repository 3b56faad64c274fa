"""suspension: design, verify and stress-test master-slave controllers of
hydraulic active suspensions (a Rust core with a Python API).

Equations and the seed paper's errata: docs/model.md.
"""
from . import roads
from .controllers import SEED_K, MasterSlave, Passive, ValveCommand
from .params import HydraulicActuator, QuarterCar, Uncertainty
from .simulate import Metrics, SimResult, simulate
from .montecarlo import ISO8608, MonteCarloResult, monte_carlo
from .errors import DesignVerificationError, InfeasibleDesignError, SolverError
from .synthesis import MasterDesign, design_master
from .reproduce import reproduce
from . import analysis

__all__ = [
    "QuarterCar", "HydraulicActuator", "Uncertainty",
    "Passive", "ValveCommand", "MasterSlave", "SEED_K",
    "simulate", "SimResult", "Metrics", "roads",
    "monte_carlo", "MonteCarloResult", "ISO8608",
    "design_master", "MasterDesign", "InfeasibleDesignError", "DesignVerificationError", "SolverError",
    "reproduce", "analysis",
]

__version__ = "0.1.0"
