"""Type stub of the compiled core (rust/python.rs)."""
from typing import Any, Optional, Sequence

import numpy as np
import numpy.typing as npt

__version__: str

def simulate(
    car: Sequence[float],
    actuator: Sequence[float],
    controller: str,
    *,
    road_kind: str,
    road_params: Sequence[float],
    profile: Optional[npt.NDArray[np.float64]] = None,
    valve: Optional[npt.NDArray[np.float64]] = None,
    gain: Optional[npt.NDArray[np.float64]] = None,
    slave: Optional[Sequence[float]] = None,
    dt: float,
    n_steps: int,
    delay: float,
    decimate: int = 1,
    zmax: float = 0.08,
    force_limit: float = 1500.0,
    x0: Optional[Sequence[float]] = None,
    record: bool = True,
) -> dict[str, Any]: ...

def _panic_probe() -> None: ...

def iso8608_profile(
    road_class: str, speed: float, dt: float, n: int, seed: int, run_index: int = 0, cutoff: float = 0.01
) -> npt.NDArray[np.float64]: ...

def wk_filter(acc: npt.NDArray[np.float64], dt: float) -> npt.NDArray[np.float64]: ...

def simulate_batch(
    car: Sequence[float],
    actuator: Sequence[float],
    *,
    ms: npt.NDArray[np.float64],
    mu: npt.NDArray[np.float64],
    tau: npt.NDArray[np.float64],
    delay: npt.NDArray[np.float64],
    controller: npt.NDArray[np.int64],
    gain: npt.NDArray[np.float64],
    slave: npt.NDArray[np.float64],
    road_kind: npt.NDArray[np.int64],
    road_params: npt.NDArray[np.float64],
    road_seed: npt.NDArray[np.uint64],
    run_index: npt.NDArray[np.uint64],
    profiles: Optional[Sequence[npt.NDArray[np.float64]]] = None,
    dt: float,
    n_steps: int,
    zmax: float = 0.08,
    force_limit: float = 1500.0,
    x0: Optional[Sequence[float]] = None,
    threads: Optional[int] = None,
    lanes: Optional[int] = None,
) -> dict[str, npt.NDArray[Any]]: ...
