"""Type stub of the compiled core (rust/python.rs), checked by ``python -m mypy.stubtest suspension._core``.

Parameter objects are read by attribute: any object with the attributes of
``QuarterCar``, ``HydraulicActuator`` and ``MasterSlave`` will do.
"""

from collections.abc import Callable
from typing import Any, Final, Protocol, TypedDict, final

import numpy as np
import numpy.typing as npt

__all__ = [
    "simulate",
    "simulate_batch",
    "iso8608_profile",
    "wk_filter",
    "_panic_probe",
    "fmu_description",
    "ControllerKind",
    "RoadKind",
    "RigController",
    "SensorNoise",
    "FaultMonitor",
    "MAX_STEPS",
    "MAX_RECORDED",
    "MAX_BATCH_STEPS",
    "MAX_DELAY_STEPS",
    "DIVERGENCE_BOUND",
    "__version__",
]

__version__: str

MAX_STEPS: Final[int]
MAX_RECORDED: Final[int]
MAX_BATCH_STEPS: Final[int]
MAX_DELAY_STEPS: Final[int]
DIVERGENCE_BOUND: Final[float]

class CarLike(Protocol):
    @property
    def ms(self) -> float: ...
    @property
    def mu(self) -> float: ...
    @property
    def ks(self) -> float: ...
    @property
    def kt(self) -> float: ...
    @property
    def cs(self) -> float: ...
    @property
    def ct(self) -> float: ...
    @property
    def g(self) -> float: ...

class ActuatorLike(Protocol):
    @property
    def ps(self) -> float: ...
    @property
    def area(self) -> float: ...
    @property
    def eta(self) -> float: ...
    @property
    def alpha(self) -> float: ...
    @property
    def beta(self) -> float: ...
    @property
    def sigma(self) -> float: ...
    @property
    def tau(self) -> float: ...
    @property
    def xv_max(self) -> float | None: ...
    @property
    def w0_floor(self) -> float: ...

class SlaveLike(Protocol):
    @property
    def K(self) -> Any: ...
    @property
    def h1(self) -> float: ...
    @property
    def gamma_tau(self) -> float: ...
    @property
    def tau_hat0(self) -> float: ...
    @property
    def tau_bounds(self) -> tuple[float, float]: ...
    @property
    def authority(self) -> bool | None: ...  # MasterSlave resolves None to a bool
    @property
    def xv_max(self) -> float: ...

@final
class ControllerKind:
    PASSIVE: ControllerKind
    CLOSED_VALVE: ControllerKind
    MASTER_SLAVE: ControllerKind
    VALVE_COMMAND: ControllerKind
    def __int__(self) -> int: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...
    __hash__: Any

@final
class RoadKind:
    FLAT: RoadKind
    BUMP: RoadKind
    SINE: RoadKind
    PROFILE: RoadKind
    ISO8608: RoadKind
    def __int__(self) -> int: ...
    def __eq__(self, value: object, /) -> bool: ...
    def __ne__(self, value: object, /) -> bool: ...
    __hash__: Any

class MetricsDict(TypedDict):
    peak_acc: float
    rms_acc: float
    wk_rms: float
    max_deflection: float
    max_deflection_ratio: float
    max_tire_ratio: float
    max_force: float
    max_force_ratio: float
    max_valve: float
    rms_tracking: float
    final_tau_hat: float
    w0_floor_steps: int
    diverged_at: float
    samples: int
    bypass_at: float

class SimulateDict(TypedDict, total=False):
    metrics: MetricsDict
    t: npt.NDArray[np.float64]
    states: npt.NDArray[np.float64]
    u: npt.NDArray[np.float64]
    u_desired: npt.NDArray[np.float64]
    force: npt.NDArray[np.float64]
    tau_hat: npt.NDArray[np.float64]
    body_acc: npt.NDArray[np.float64]
    error: npt.NDArray[np.float64]
    road: npt.NDArray[np.float64]
    y: npt.NDArray[np.float64]
    u_master: npt.NDArray[np.float64]
    flow_range: npt.NDArray[np.float64]
    delivered: npt.NDArray[np.float64]
    alarm: tuple[float, int, str] | None
    fault_onsets: list[float]

class SensingLike(Protocol):
    """What the compiled loop reads of ``RigController.core_sensing`` (rust/sensing.rs)."""

    signals: list[int]
    ad: list[float]
    bd: list[float]
    c: list[float]
    d: list[float]
    l: list[float]
    x_pred0: list[float]
    delay_samples: int
    steps_per_sample: int
    rms: list[float]
    bias: list[float]
    seed: int
    piston_velocity: bool
    valve_flow: bool
    faults: list[tuple[int, int, float, float, float]]
    monitor: Any

class BatchDict(TypedDict):
    peak_acc: npt.NDArray[np.float64]
    rms_acc: npt.NDArray[np.float64]
    wk_rms: npt.NDArray[np.float64]
    max_deflection: npt.NDArray[np.float64]
    max_deflection_ratio: npt.NDArray[np.float64]
    max_tire_ratio: npt.NDArray[np.float64]
    max_force: npt.NDArray[np.float64]
    max_force_ratio: npt.NDArray[np.float64]
    max_valve: npt.NDArray[np.float64]
    rms_tracking: npt.NDArray[np.float64]
    final_tau_hat: npt.NDArray[np.float64]
    w0_floor_steps: npt.NDArray[np.uint64]
    diverged_at: npt.NDArray[np.float64]
    samples: npt.NDArray[np.uint64]
    bypass_at: npt.NDArray[np.float64]

def simulate(
    car: CarLike,
    actuator: ActuatorLike,
    controller: ControllerKind,
    *,
    road: RoadKind,
    road_params: list[float],
    profile: npt.NDArray[np.float64] | None = None,
    seed: int = 0,
    run_index: int = 0,
    slave: SlaveLike | None = None,
    valve: npt.NDArray[np.float64] | None = None,
    dt: float,
    n_steps: int,
    delay: float,
    decimate: int = 1,
    zmax: float = 0.08,
    force_limit: float = 1500.0,
    x0: list[float] | None = None,
    record: bool = True,
    progress: Callable[[int], object] | None = None,
    sensing: SensingLike | None = None,
    preview_gains: npt.NDArray[np.float64] | None = None,
    preview: tuple[int, float, float, float, int, int] | None = None,
) -> SimulateDict: ...
def simulate_batch(
    car: CarLike,
    actuator: ActuatorLike,
    slave: SlaveLike | None = None,
    *,
    ms: npt.NDArray[np.float64],
    mu: npt.NDArray[np.float64],
    tau: npt.NDArray[np.float64],
    delay: npt.NDArray[np.float64],
    controller: npt.NDArray[np.int64],
    h1: npt.NDArray[np.float64],
    gamma_tau: npt.NDArray[np.float64],
    tau_hat0: npt.NDArray[np.float64],
    road: npt.NDArray[np.int64],
    road_params: npt.NDArray[np.float64],
    road_seed: npt.NDArray[np.uint64],
    run_index: npt.NDArray[np.uint64],
    profiles: list[npt.NDArray[np.float64]] | None = None,
    dt: float,
    n_steps: int,
    zmax: float = 0.08,
    force_limit: float = 1500.0,
    x0: list[float] | None = None,
    threads: int | None = None,
    lanes: int | None = None,
    sensing: SensingLike | None = None,
    preview_gains: npt.NDArray[np.float64] | None = None,
    preview: tuple[int, float, float, float, int, int] | None = None,
    preview_seed: int = 0,
) -> BatchDict: ...
def iso8608_profile(
    road_class: str, speed: float, dt: float, n: int, seed: int, run_index: int = 0, cutoff: float = 0.01
) -> npt.NDArray[np.float64]: ...
def wk_filter(acc: npt.NDArray[np.float64], dt: float) -> npt.NDArray[np.float64]: ...
def _panic_probe() -> None: ...
def fmu_description(
    fmu_json: str, files: dict[str, str]
) -> tuple[str, list[tuple[str, int, str, str, str, float | None, str, str]]]: ...

@final
class FaultMonitor:
    """The sensor-fault monitor of a rig controller (rust/monitor.rs, M39)."""

    def __new__(cls, monitor: Any, period: float) -> FaultMonitor: ...
    def check(
        self,
        t: float,
        y: list[float],
        innovation: list[float],
        missing: list[bool],
        saturated: bool = False,
        travel: float = 0.0,
    ) -> tuple[float, int, str] | None: ...
    @property
    def alarm(self) -> tuple[float, int, str] | None: ...

@final
class RigController:
    """The observer-based master of a test rig (rust/estimator.rs): M25 filter, u = K x_hat, delay ring."""

    def __new__(
        cls,
        *,
        ad: npt.NDArray[np.float64],
        bd: npt.NDArray[np.float64],
        c: npt.NDArray[np.float64],
        d: npt.NDArray[np.float64],
        l: npt.NDArray[np.float64],
        k: npt.NDArray[np.float64],
        delay_samples: int,
        x_pred0: npt.NDArray[np.float64] | None = None,
    ) -> RigController: ...
    def step(self, y: Any, flow_range: tuple[float, float] | None = None, delivered: float | None = None) -> float: ...
    def reset(self) -> None: ...
    @property
    def x_hat(self) -> npt.NDArray[np.float64]: ...
    @property
    def x_pred(self) -> npt.NDArray[np.float64]: ...
    @property
    def held(self) -> float: ...
    @property
    def held_next(self) -> float: ...
    @property
    def innovation(self) -> npt.NDArray[np.float64]: ...
    @property
    def samples(self) -> int: ...
    @property
    def sensors(self) -> int: ...
    @property
    def delay_samples(self) -> int: ...

@final
class SensorNoise:
    """Bias plus white Gaussian sensor noise seeded per (seed, run index) (rust/sensors.rs)."""

    def __new__(cls, rms: Any, bias: Any, seed: int = 0, run_index: int = 0) -> SensorNoise: ...
    def next(self) -> npt.NDArray[np.float64]: ...
    def samples(self, n: int) -> npt.NDArray[np.float64]: ...
    def reset(self) -> None: ...
    @property
    def index(self) -> int: ...
    @property
    def signals(self) -> int: ...
