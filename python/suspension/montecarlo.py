"""Monte-Carlo robustness runs through the compiled core (issue 5; docs/montecarlo.md).

``monte_carlo(design_or_K, samples, ...)`` runs one closed-loop simulation per
row of ``samples`` in the compiled core (``_core.simulate_batch``: rayon, GIL
released, per-run metrics only) and returns a :class:`MonteCarloResult`.

* Samples are a table of parameter columns (:data:`PARAMETERS`), built by
  :func:`mass_box`, :func:`sample` (independent uniform / normal / choice, or
  Latin hypercube / Sobol through ``scipy.stats.qmc``), :func:`table`, or an
  int ``n`` (uniform in the seed's mass box).
* Runs are done chunk by chunk. Run ``i`` (the global row index) draws its
  ISO 8608 road from ``run_seed(seed, i)``, so the result does not depend on
  the chunk size, the thread count, the executor or on resuming.
* ``out=DIR`` writes each finished chunk atomically (temp file, then
  ``os.replace``) next to a JSON manifest; ``resume=True`` computes only the
  missing chunks. A directory of another configuration, or a corrupt one, is
  an error and is never overwritten.
* ``executor=`` takes a ``concurrent.futures.Executor`` or a
  ``dask.distributed.Client``: one task per chunk, identical results.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Optional, Sequence, Union

import numpy as np

from . import _core
from .controllers import (DEFAULT_GAMMA_TAU, DEFAULT_H1, DEFAULT_TAU_BOUNDS, MasterSlave, Passive,
                          ValveCommand, _as_gain)
from .params import HydraulicActuator, QuarterCar, Uncertainty, check_nonnegative, check_positive
from .roads import ISO8608_CLASSES as _CLASSES
from .roads import Bump, Flat, Iso8608 as _SingleIso, Profile, Road, Sine
from .simulate import actuator_tuple, car_tuple, steps_of

#: Most steps one Monte-Carlo run may take (rust/batch.rs MAX_BATCH_STEPS).
MAX_BATCH_STEPS = 20_000_000

__all__ = [
    "monte_carlo", "MonteCarloResult", "Summary", "ISO8608", "iso8608",
    "Uniform", "Normal", "Choice", "mass_box", "sample", "table", "load", "run_chunk",
    "PARAMETERS", "METRICS", "wilson_interval", "clopper_pearson_interval",
]

FORMAT = "suspension-montecarlo"
FORMAT_VERSION = 1

#: Columns a sample table may hold (missing ones take the defaults of ``monte_carlo``).
PARAMETERS = ("ms", "mu", "tau", "delay", "speed", "height", "road_class", "h1", "gamma_tau", "tau_hat0")
_FLOAT_PARAMS = tuple(p for p in PARAMETERS if p != "road_class")

#: Per-run metrics, as in ``suspension.Metrics``.
METRICS = ("peak_acc", "rms_acc", "wk_rms", "max_deflection", "max_deflection_ratio", "max_tire_ratio",
           "max_force", "max_force_ratio", "max_valve", "rms_tracking", "final_tau_hat", "w0_floor_steps",
           "diverged_at", "samples")
_INT_METRICS = ("w0_floor_steps", "samples")

_CTRL_CODE = {"passive": 0, "closed_valve": 1, "master_slave": 2}
_ROAD_CODE = {"flat": 0, "bump": 1, "sine": 2, "profile": 3, "iso8608": 4}


# --------------------------------------------------------------------------- roads


@dataclass(frozen=True)
class ISO8608(Road):
    """ISO 8608 random road of class A..H at ``speed`` [m/s], generated in the core
    (rust/iso8608.rs: filtered white noise, low cut-off ``cutoff`` [cycles/m]).
    Run i of a Monte-Carlo batch with seed s uses ``run_seed(s, i)``."""

    road_class: str = "C"
    speed: float = 20.0
    cutoff: float = 0.01

    kind = "iso8608"

    def __post_init__(self):
        one = self.at(0, 0)  # roads.Iso8608 validates class, speed and cut-off
        for name in ("road_class", "speed", "cutoff"):
            object.__setattr__(self, name, getattr(one, name))

    def at(self, seed: int, run_index: int) -> _SingleIso:
        """The single-run road that run ``run_index`` of a batch seeded ``seed`` drives on."""
        return _SingleIso(self.road_class, self.speed, int(seed), int(run_index), self.cutoff)

    def profile(self, n_steps: int, dt: float, seed: int, run_index: int) -> Profile:
        """The sampled profile run ``run_index`` of a batch seeded ``seed`` drives on."""
        return Profile(self.at(seed, run_index).heights(n_steps + 1, dt), dt)

    def core_args(self, n_steps, dt):  # single runs need a concrete profile
        raise ValueError("an ISO8608 road needs a seed and a run index: use ISO8608.profile(n_steps, dt, seed, i)")


def iso8608(road_class: str = "C", speed: float = 20.0, cutoff: float = 0.01) -> ISO8608:
    return ISO8608(road_class, speed, cutoff)


def _parse_road(road: Union[str, Road]) -> Road:
    if isinstance(road, _SingleIso):  # a single-run road: its class, speed and cut-off; every run its own seed
        return ISO8608(road.road_class, road.speed, road.cutoff)
    if isinstance(road, Road):
        return road
    if isinstance(road, str):
        s = road.strip().lower()
        if s == "bump":
            return Bump()
        if s == "flat":
            return Flat()
        if s.startswith("iso8608"):
            _, _, cls = s.partition(":")
            return ISO8608(cls.upper() or "C")
    raise ValueError(f"road must be a suspension.roads road, ISO8608(...), 'bump', 'flat' or 'iso8608:<A..H>', got {road!r}")


# --------------------------------------------------------------------------- samplers


@dataclass(frozen=True)
class Uniform:
    """Uniform on [low, high]."""

    low: float
    high: float

    def __post_init__(self):
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low <= self.high):
            raise ValueError(f"Uniform needs finite low <= high, got ({self.low!r}, {self.high!r})")

    def ppf(self, u: np.ndarray) -> np.ndarray:
        return self.low + (self.high - self.low) * u


@dataclass(frozen=True)
class Normal:
    """Normal(mean, std), optionally truncated to [low, high] (by inverse CDF)."""

    mean: float
    std: float
    low: float = -math.inf
    high: float = math.inf

    def __post_init__(self):
        if not (math.isfinite(self.mean) and math.isfinite(self.std) and self.std > 0 and self.low < self.high):
            raise ValueError(f"Normal needs a finite mean, std > 0 and low < high, got {self!r}")

    def ppf(self, u: np.ndarray) -> np.ndarray:
        from scipy.stats import norm

        a, b = norm.cdf((self.low - self.mean) / self.std), norm.cdf((self.high - self.mean) / self.std)
        return self.mean + self.std * norm.ppf(a + (b - a) * u)


@dataclass(frozen=True)
class Choice:
    """Equally likely values (e.g. delays that are multiples of dt, or road classes)."""

    values: tuple

    def __init__(self, values: Sequence[Any]):
        v = tuple(values)
        if not v:
            raise ValueError("Choice needs at least one value")
        object.__setattr__(self, "values", v)

    def ppf(self, u: np.ndarray) -> np.ndarray:
        idx = np.minimum((u * len(self.values)).astype(np.int64), len(self.values) - 1)
        return np.asarray(self.values, dtype=object if isinstance(self.values[0], str) else float)[idx]


Distribution = Union[Uniform, Normal, Choice]


def sample(n: int, dists: Mapping[str, Union[Distribution, float, str]], *, method: str = "random",
           seed: int = 0, scramble: bool = True) -> dict[str, np.ndarray]:
    """A table of ``n`` rows, one column per entry of ``dists``.

    Each entry is a :class:`Uniform`, :class:`Normal`, :class:`Choice` or a
    constant. ``method``: ``"random"`` (independent draws, numpy PCG64 seeded
    ``seed``), ``"lhs"`` (``scipy.stats.qmc.LatinHypercube``) or ``"sobol"``
    (``scipy.stats.qmc.Sobol``; n a power of 2 keeps its balance). Points of the
    unit cube are mapped through each distribution's inverse CDF.
    """
    n = _check_n(n)
    _check_columns(dists)
    random = {k: v for k, v in dists.items() if isinstance(v, (Uniform, Normal, Choice))}
    d = len(random)
    if method == "random":
        u = np.random.default_rng(seed).random((n, d))
    elif method in ("lhs", "latin", "latin_hypercube"):
        from scipy.stats import qmc

        u = qmc.LatinHypercube(d=max(d, 1), seed=seed).random(n)[:, :d]
    elif method == "sobol":
        from scipy.stats import qmc

        u = qmc.Sobol(d=max(d, 1), scramble=scramble, seed=seed).random(n)[:, :d]
    else:
        raise ValueError(f"method must be 'random', 'lhs' or 'sobol', got {method!r}")
    out: dict[str, np.ndarray] = {}
    j = 0
    for k, v in dists.items():
        if k in random:
            out[k] = v.ppf(u[:, j])
            j += 1
        else:
            out[k] = np.full(n, v, dtype=object if isinstance(v, str) else float)
    return out


def mass_box(n: int, uncertainty: Optional[Uncertainty] = None, car: Optional[QuarterCar] = None, *,
             method: str = "random", seed: int = 0) -> dict[str, np.ndarray]:
    """``n`` (ms, mu) pairs uniform in the box car.ms +- dms, car.mu +- dmu (seed sec. IV)."""
    u = uncertainty or Uncertainty()
    c = car or QuarterCar()
    u.vertices(c)  # checks the box stays positive
    return sample(n, {"ms": Uniform(c.ms - u.ms, c.ms + u.ms), "mu": Uniform(c.mu - u.mu, c.mu + u.mu)},
                  method=method, seed=seed)


def table(data: Any) -> dict[str, np.ndarray]:
    """A user table: a mapping of columns, a pandas DataFrame or a numpy structured array."""
    if hasattr(data, "to_dict") and hasattr(data, "columns"):  # pandas
        cols = {str(k): np.asarray(data[k]) for k in data.columns}
    elif isinstance(data, np.ndarray) and data.dtype.names:
        cols = {k: np.asarray(data[k]) for k in data.dtype.names}
    elif isinstance(data, Mapping):
        cols = {str(k): np.asarray(v) for k, v in data.items()}
    else:
        raise ValueError(f"samples must be an int, a mapping of columns, a DataFrame or a structured array, "
                         f"got {type(data).__name__}")
    _check_columns(cols)
    lens = {k: v.shape for k, v in cols.items()}
    if not cols or len({v.size for v in cols.values()}) != 1 or any(v.ndim != 1 for v in cols.values()):
        raise ValueError(f"sample columns must be 1-D and of one length, got shapes {lens}")
    return cols


def _check_n(n: Any) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"the number of samples must be an integer >= 1, got {n!r}")
    return int(n)


def _check_columns(cols: Mapping[str, Any]) -> None:
    bad = [k for k in cols if k not in PARAMETERS]
    if bad:
        raise ValueError(f"unknown sample parameter(s) {bad}: known are {list(PARAMETERS)}")


# --------------------------------------------------------------------------- configuration


def _controller_of(design_or_K: Any, h1, gamma_tau, tau_hat0, tau_bounds) -> tuple[str, Optional[MasterSlave]]:
    if isinstance(design_or_K, Passive) or (isinstance(design_or_K, str) and design_or_K == "passive"):
        return "passive", None
    if isinstance(design_or_K, str) and design_or_K in ("closed_valve", "closed"):
        return "closed_valve", None
    if isinstance(design_or_K, ValveCommand):
        if callable(design_or_K.u) or np.ndim(design_or_K.u) != 0 or float(design_or_K.u) != 0.0:
            raise ValueError("monte_carlo supports ValveCommand(0.0) (closed valve) only")
        return "closed_valve", None
    if isinstance(design_or_K, MasterSlave):
        return "master_slave", design_or_K
    K = _as_gain(design_or_K)
    ms = MasterSlave(K, h1=DEFAULT_H1 if h1 is None else h1,
                     gamma_tau=DEFAULT_GAMMA_TAU if gamma_tau is None else gamma_tau,
                     tau_hat0=1.0 / 30.0 if tau_hat0 is None else tau_hat0,
                     tau_bounds=DEFAULT_TAU_BOUNDS if tau_bounds is None else tau_bounds)
    return "master_slave", ms


def _road_spec(road: Road) -> dict:
    if isinstance(road, ISO8608):
        return {"kind": "iso8608", "road_class": road.road_class, "speed": road.speed, "cutoff": road.cutoff}
    if isinstance(road, Bump):
        return {"kind": "bump", "height": road.height, "frequency": road.frequency, "speed": road.speed,
                "start": road.start}
    if isinstance(road, Sine):
        return {"kind": "sine", "amplitude": road.amplitude, "frequency": road.frequency, "phase": road.phase}
    if isinstance(road, Flat):
        return {"kind": "flat"}
    if isinstance(road, Profile):
        return {"kind": "profile", "dt": road.dt,
                "sha256": hashlib.sha256(np.ascontiguousarray(road.heights).tobytes()).hexdigest()}
    raise ValueError(f"unsupported road {road!r}")


def _full_inputs(cols: Mapping[str, np.ndarray], n: int, car: QuarterCar, act: HydraulicActuator,
                 road: Road, ctrl: Optional[MasterSlave], dt: float) -> dict[str, np.ndarray]:
    """Every parameter column, defaults filled in, validated (ValueError naming row and column)."""
    spec = _road_spec(road)
    defaults = {
        "ms": car.ms, "mu": car.mu, "tau": act.tau, "delay": 0.0,
        "speed": spec.get("speed", math.nan), "height": spec.get("height", math.nan),
        "h1": ctrl.h1 if ctrl else math.nan, "gamma_tau": ctrl.gamma_tau if ctrl else math.nan,
        "tau_hat0": ctrl.tau_hat0 if ctrl else math.nan,
    }
    out: dict[str, np.ndarray] = {}
    for k in _FLOAT_PARAMS:
        if k in cols:
            try:
                v = np.asarray(cols[k], dtype=float).ravel()
            except (TypeError, ValueError):
                raise ValueError(f"sample column {k!r} must be numeric") from None
            if v.size != n:
                raise ValueError(f"sample column {k!r} has {v.size} rows, expected {n}")
        else:
            v = np.full(n, defaults[k], dtype=float)
        out[k] = v
    if "road_class" in cols:
        rc = np.asarray([str(c).strip().upper() for c in np.asarray(cols["road_class"]).ravel()], dtype="<U1")
        if rc.size != n:
            raise ValueError(f"sample column 'road_class' has {rc.size} rows, expected {n}")
    else:
        rc = np.full(n, spec.get("road_class", ""), dtype="<U1")
    out["road_class"] = rc

    def bad(k, mask, why):
        i = int(np.argmax(mask))
        raise ValueError(f"sample row {i}: {k}={out[k][i].item()!r} {why}")

    for k in ("ms", "mu", "tau"):
        m = ~np.isfinite(out[k]) | (out[k] <= 0)
        if m.any():
            bad(k, m, "must be finite and > 0")
    d = out["delay"]
    q = np.round(d / dt)
    m = ~np.isfinite(d) | (d < 0) | (np.abs(d / dt - q) > 1e-9 * np.maximum(q, 1))
    if m.any():
        bad("delay", m, f"must be >= 0 and a whole multiple of dt={dt!r}")
    if spec["kind"] == "iso8608":
        m = np.array([c not in _CLASSES or c == "" for c in rc])
        if m.any():
            bad("road_class", m, "is not an ISO 8608 road class A..H")
        m = ~np.isfinite(out["speed"]) | (out["speed"] <= 0)
        if m.any():
            bad("speed", m, "must be finite and > 0")
    else:
        for k in ("road_class", "speed"):
            if k in cols and not (k == "speed" and spec["kind"] == "bump"):
                raise ValueError(f"sample column {k!r} needs an ISO 8608 road (road=ISO8608(...)), "
                                 f"got a {spec['kind']} road")
    if spec["kind"] == "bump":
        m = ~np.isfinite(out["height"])
        if m.any():
            bad("height", m, "must be finite")
    elif "height" in cols:
        raise ValueError(f"sample column 'height' needs a bump road, got a {spec['kind']} road")
    if ctrl is not None:
        lo, hi = ctrl.tau_bounds
        for k in ("h1", "tau_hat0"):
            m = ~np.isfinite(out[k]) | (out[k] <= 0)
            if m.any():
                bad(k, m, "must be finite and > 0")
        m = ~np.isfinite(out["gamma_tau"]) | (out["gamma_tau"] < 0)
        if m.any():
            bad("gamma_tau", m, "must be finite and >= 0")
        m = (out["tau_hat0"] < lo) | (out["tau_hat0"] > hi)
        if m.any():
            bad("tau_hat0", m, f"must lie in tau_bounds {ctrl.tau_bounds}")
    else:
        for k in ("h1", "gamma_tau", "tau_hat0"):
            if k in cols:
                raise ValueError(f"sample column {k!r} needs a master-slave controller")
    return out


def _hash(config: dict, inputs: Mapping[str, np.ndarray]) -> str:
    h = hashlib.sha256(json.dumps(config, sort_keys=True).encode())
    for k in sorted(inputs):
        a = np.ascontiguousarray(inputs[k])
        h.update(k.encode() + str(a.dtype).encode() + a.tobytes())
    return h.hexdigest()


# --------------------------------------------------------------------------- one chunk


def run_chunk(task: dict) -> dict[str, np.ndarray]:
    """One chunk in the compiled core. ``task`` is plain data (picklable); this is
    the function an executor or a Dask worker runs."""
    n = task["ms"].size
    spec = task["road"]
    kind = spec["kind"]
    rp = np.zeros((n, 3))
    profiles = None
    if kind == "bump":
        rp[:, 0], rp[:, 1], rp[:, 2] = task["height"], spec["frequency"], spec["start"]
    elif kind == "sine":
        rp[:] = (spec["amplitude"], spec["frequency"], spec["phase"])
    elif kind == "profile":
        profiles = [task["profile"]]
    elif kind == "iso8608":
        rp[:, 0] = [_CLASSES.index(c) for c in task["road_class"]]
        rp[:, 1], rp[:, 2] = task["speed"], spec["cutoff"]
    ctrl = task["controller"]
    slave = None
    if ctrl is not None:
        slave = MasterSlave(np.asarray(ctrl["K"], float), tau_hat0=ctrl["tau_bounds"][0], tau_bounds=tuple(ctrl["tau_bounds"]))
        h1, gt, th0 = task["h1"], task["gamma_tau"], task["tau_hat0"]
    else:
        h1, gt, th0 = np.ones(n), np.zeros(n), np.ones(n)
    car = QuarterCar(*task["car"])
    act_t = list(task["actuator"])
    act = HydraulicActuator(*act_t[:7], xv_max=None if math.isinf(act_t[7]) else act_t[7], w0_floor=act_t[8])
    raw = _core.simulate_batch(
        car, act, slave,
        ms=np.ascontiguousarray(task["ms"], float), mu=np.ascontiguousarray(task["mu"], float),
        tau=np.ascontiguousarray(task["tau"], float), delay=np.ascontiguousarray(task["delay"], float),
        controller=np.full(n, _CTRL_CODE[task["kind"]], dtype=np.int64),
        h1=np.ascontiguousarray(h1, float), gamma_tau=np.ascontiguousarray(gt, float),
        tau_hat0=np.ascontiguousarray(th0, float),
        road=np.full(n, _ROAD_CODE[kind], dtype=np.int64), road_params=rp,
        road_seed=np.full(n, task["seed"], dtype=np.uint64),
        run_index=np.arange(task["start"], task["start"] + n, dtype=np.uint64),
        profiles=profiles, dt=task["dt"], n_steps=task["n_steps"], zmax=task["zmax"],
        force_limit=task["force_limit"], threads=task.get("threads"), lanes=task.get("lanes"),
    )
    return {k: np.asarray(raw[k]) for k in METRICS}


# --------------------------------------------------------------------------- storage


class _Store:
    """A results directory: manifest.json, inputs.npz and chunk_NNNNNN.npz files."""

    def __init__(self, path: str, manifest: dict, inputs: Mapping[str, np.ndarray], resume: bool):
        self.path = os.fspath(path)
        self.manifest = manifest
        mpath = os.path.join(self.path, "manifest.json")
        if os.path.isdir(self.path) and [f for f in os.listdir(self.path) if not f.startswith(".tmp-")]:
            if not os.path.exists(mpath):
                raise ValueError(f"results directory {self.path!r} is not empty and has no manifest.json: "
                                 f"refusing to write into it")
            try:
                with open(mpath) as f:
                    old = json.load(f)
            except (OSError, ValueError) as e:
                raise ValueError(f"results directory {self.path!r}: manifest.json is corrupt ({e})") from None
            if not isinstance(old, dict) or old.get("format") != FORMAT:
                raise ValueError(f"results directory {self.path!r}: manifest.json is not a {FORMAT} manifest")
            if not resume:
                raise ValueError(f"results directory {self.path!r} already holds a Monte-Carlo run: pass "
                                 f"resume=True to continue it, or choose another directory")
            for k in ("format_version", "config_hash", "n", "chunk_size"):
                if old.get(k) != manifest[k]:
                    raise ValueError(f"results directory {self.path!r} belongs to another run: its {k} is "
                                     f"{old.get(k)!r}, this run's is {manifest[k]!r}")
            # A write cut short by a killed process leaves a temporary file that was never
            # renamed into place: it holds nothing valid, so a resume clears it.
            for f in os.listdir(self.path):
                if f.startswith(".tmp-") and f.endswith(".part"):
                    try:
                        os.unlink(os.path.join(self.path, f))
                    except OSError:
                        pass
            if not os.path.exists(os.path.join(self.path, "inputs.npz")):  # killed right after the manifest
                self._atomic(os.path.join(self.path, "inputs.npz"), lambda f: np.savez(f, **inputs))
        else:
            os.makedirs(self.path, exist_ok=True)
            self._atomic(mpath, lambda f: f.write(json.dumps(manifest, indent=2, sort_keys=True).encode()))
            self._atomic(os.path.join(self.path, "inputs.npz"), lambda f: np.savez(f, **inputs))

    def chunk_path(self, j: int) -> str:
        return os.path.join(self.path, f"chunk_{j:06d}.npz")

    def _atomic(self, final: str, write: Callable) -> None:
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".part", dir=self.path)
        try:
            with os.fdopen(fd, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, final)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise

    def load(self, j: int, size: int) -> Optional[dict]:
        p = self.chunk_path(j)
        if not os.path.exists(p):
            return None
        try:
            with np.load(p, allow_pickle=False) as z:
                got = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
            raise ValueError(f"results directory {self.path!r}: chunk file {os.path.basename(p)} is corrupt "
                             f"({e}); delete it to recompute that chunk") from None
        h = str(got.pop("config_hash", ""))
        if h != self.manifest["config_hash"] or any(k not in got or got[k].shape != (size,) for k in METRICS):
            raise ValueError(f"results directory {self.path!r}: chunk file {os.path.basename(p)} does not match "
                             f"the manifest (another configuration or a truncated chunk); delete it to recompute")
        return {k: got[k] for k in METRICS}

    def save(self, j: int, metrics: Mapping[str, np.ndarray]) -> None:
        self._atomic(self.chunk_path(j),
                     lambda f: np.savez(f, config_hash=np.asarray(self.manifest["config_hash"]), **metrics))


# --------------------------------------------------------------------------- the engine


def monte_carlo(
    design_or_K: Any,
    samples: Any,
    *,
    road: Union[str, Road] = "bump",
    car: Optional[QuarterCar] = None,
    actuator: Optional[HydraulicActuator] = None,
    t_end: float = 3.0,
    dt: float = 1e-4,
    delay: Optional[float] = None,
    seed: Optional[int] = None,
    h1: Optional[float] = None,
    gamma_tau: Optional[float] = None,
    tau_hat0: Optional[float] = None,
    tau_bounds: Optional[tuple] = None,
    zmax: float = 0.08,
    force_limit: float = 1500.0,
    valve_limit: float = 0.01,
    chunk_size: int = 1000,
    out: Optional[Union[str, os.PathLike]] = None,
    resume: bool = False,
    executor: Any = None,
    threads: Optional[int] = None,
    lanes: Optional[int] = None,
    progress: bool = True,
) -> "MonteCarloResult":
    """Run one closed-loop simulation per sample row; see the module docs.

    design_or_K: a ``MasterDesign`` (its ``.K``), a gain (5,), a ``MasterSlave``
    (its h1, gamma_tau, tau_hat0, tau_bounds), ``Passive()`` / ``"passive"``, or
    ``ValveCommand(0.0)`` / ``"closed_valve"``.
    samples: an int n (uniform in the seed's mass box), or a table of
    :data:`PARAMETERS` columns (:func:`sample`, :func:`mass_box`, :func:`table`,
    a dict, a DataFrame). Missing columns take the car, actuator, road and
    controller defaults; ``delay`` [s] (a multiple of dt) is the default delay.
    road: a roads object, :class:`ISO8608`, ``"bump"`` or ``"iso8608:C"``.
    seed: the batch seed of the ISO 8608 roads (run i uses run_seed(seed, i)) and of
    the default mass-box sampler; None: the seed of a ``roads.Iso8608`` road, else 0.
    (A ``roads.Iso8608`` road's ``run_index`` is ignored: run i is always run i.)
    zmax, force_limit, valve_limit: the constraint scales (valve_limit [m]
    only enters :meth:`MonteCarloResult.summary`).
    threads: rayon threads per chunk (None: all cores).
    lanes: None steps runs in groups through the SIMD lane kernel (rust/lanes.rs),
    1 one at a time, 4/8/16/32 a given group width; results are bit-identical.
    """
    car = car or QuarterCar()
    act = actuator or HydraulicActuator()
    if not isinstance(car, QuarterCar) or not isinstance(act, HydraulicActuator):
        raise ValueError("car must be a QuarterCar and actuator a HydraulicActuator")
    if seed is None:
        seed = int(getattr(road, "seed", 0)) if type(road).__name__ == "Iso8608" else 0
    road = _parse_road(road)
    n_steps = steps_of(t_end, dt)
    if n_steps > MAX_BATCH_STEPS:
        raise ValueError(f"t_end={t_end!r} at dt={dt!r} is {n_steps} steps per run, more than the batch limit "
                         f"{MAX_BATCH_STEPS:.0e} (each run in flight holds O(steps) road tables)")
    check_positive("zmax", zmax)
    check_positive("force_limit", force_limit)
    check_positive("valve_limit", valve_limit)
    chunk_size = _check_n(chunk_size)
    if threads is not None and (not isinstance(threads, (int, np.integer)) or threads < 1):
        raise ValueError(f"threads must be None or an integer >= 1, got {threads!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2 ** 64:
        raise ValueError(f"seed must be an integer in [0, 2**64), got {seed!r}")
    kind, ctrl = _controller_of(design_or_K, h1, gamma_tau, tau_hat0, tau_bounds)
    if isinstance(samples, (int, np.integer)) and not isinstance(samples, bool):
        cols = mass_box(_check_n(samples), car=car, seed=seed)
    else:
        cols = table(samples)
    n = next(iter(cols.values())).size
    if delay is not None and "delay" not in cols:
        cols = dict(cols, delay=np.full(n, check_nonnegative("delay", delay)))
    inputs = _full_inputs(cols, n, car, act, road, ctrl, dt)
    if isinstance(road, Profile):
        road.core_args(n_steps, dt)  # checks dt and length

    config = {
        "controller": kind,
        "K": None if ctrl is None else [float(v) for v in ctrl.K],
        "tau_bounds": None if ctrl is None else list(ctrl.tau_bounds),
        "car": car_tuple(car), "actuator": actuator_tuple(act), "road": _road_spec(road),
        "t_end": float(t_end), "dt": float(dt), "n_steps": n_steps, "seed": int(seed),
        "zmax": float(zmax), "force_limit": float(force_limit),
    }
    chash = _hash(config, inputs)
    n_chunks = -(-n // chunk_size)
    from . import __version__

    manifest = {"format": FORMAT, "format_version": FORMAT_VERSION, "version": __version__,
                "config_hash": chash, "n": n, "chunk_size": chunk_size, "n_chunks": n_chunks,
                "config": config, "metrics": list(METRICS)}
    store = _Store(out, manifest, inputs, resume) if out is not None else None

    def task(j: int) -> dict:
        a, b = j * chunk_size, min(n, (j + 1) * chunk_size)
        t = {k: inputs[k][a:b] for k in inputs}
        t.update(start=a, car=config["car"], actuator=config["actuator"], road=config["road"],
                 controller=None if ctrl is None else {"K": config["K"], "tau_bounds": config["tau_bounds"]},
                 kind=kind, seed=int(seed), dt=float(dt), n_steps=n_steps, zmax=float(zmax),
                 force_limit=float(force_limit), threads=threads, lanes=lanes)
        if isinstance(road, Profile):
            t["profile"] = road.heights
        return t

    chunks: list[Optional[dict]] = [None] * n_chunks
    if store is not None:
        for j in range(n_chunks):
            chunks[j] = store.load(j, min(n, (j + 1) * chunk_size) - j * chunk_size)
    todo = [j for j in range(n_chunks) if chunks[j] is None]

    bar = None
    if progress and todo:
        try:
            from tqdm.auto import tqdm

            bar = tqdm(total=n_chunks, initial=n_chunks - len(todo), unit="chunk", desc="monte carlo")
        except ImportError:  # pragma: no cover
            bar = None

    def done(j: int, m: dict) -> None:
        chunks[j] = m
        if store is not None:
            store.save(j, m)
        if bar is not None:
            bar.update(1)

    try:
        if executor is None:
            for j in todo:
                done(j, run_chunk(task(j)))
        elif _is_dask_client(executor):
            from distributed import as_completed as dask_as_completed

            futs = {executor.submit(run_chunk, task(j), pure=False): j for j in todo}
            for fut in dask_as_completed(list(futs)):
                done(futs[fut], fut.result())
        elif hasattr(executor, "submit"):
            from concurrent.futures import as_completed

            futs = {executor.submit(run_chunk, task(j)): j for j in todo}
            try:
                for fut in as_completed(futs):
                    done(futs[fut], fut.result())
            except BaseException:
                for f in futs:
                    f.cancel()
                raise
        else:
            raise ValueError(f"executor must be a concurrent.futures.Executor or a dask.distributed.Client, "
                             f"got {type(executor).__name__}")
    finally:
        if bar is not None:
            bar.close()

    metrics = {k: np.concatenate([c[k] for c in chunks]) for k in METRICS}
    return MonteCarloResult(inputs=inputs, metrics=metrics, config=config, valve_limit=float(valve_limit),
                            config_hash=chash)


def _is_dask_client(ex: Any) -> bool:
    return type(ex).__module__.split(".")[0] == "distributed" and hasattr(ex, "gather")


def load(path: Union[str, os.PathLike], valve_limit: float = 0.01) -> "MonteCarloResult":
    """Read a complete results directory written with ``out=``."""
    path = os.fspath(path)
    try:
        with open(os.path.join(path, "manifest.json")) as f:
            man = json.load(f)
        with np.load(os.path.join(path, "inputs.npz"), allow_pickle=False) as z:
            inputs = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path!r} is not a readable Monte-Carlo results directory ({e})") from None
    if man.get("format") != FORMAT:
        raise ValueError(f"{path!r}: manifest.json is not a {FORMAT} manifest")
    st = _Store.__new__(_Store)
    st.path, st.manifest = path, man
    n, cs = man["n"], man["chunk_size"]
    chunks = []
    for j in range(man["n_chunks"]):
        c = st.load(j, min(n, (j + 1) * cs) - j * cs)
        if c is None:
            raise ValueError(f"{path!r}: chunk {j} is missing (an interrupted run): resume it with resume=True")
        chunks.append(c)
    metrics = {k: np.concatenate([c[k] for c in chunks]) for k in METRICS}
    return MonteCarloResult(inputs=inputs, metrics=metrics, config=man["config"], valve_limit=valve_limit,
                            config_hash=man["config_hash"])


# --------------------------------------------------------------------------- results


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n."""
    from scipy.stats import norm

    if n <= 0:
        return (math.nan, math.nan)
    z = float(norm.ppf(0.5 + level / 2))
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, c - h), min(1.0, c + h))


def clopper_pearson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval of a binomial proportion k/n."""
    from scipy.stats import beta

    if n <= 0:
        return (math.nan, math.nan)
    a = 1 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return (lo, hi)


@dataclass
class Summary:
    """What ``MonteCarloResult.summary()`` returns; ``str()`` is a readable report."""

    n: int
    level: float
    method: str
    constraints: dict  # name -> {"violations", "probability", "ci", "worst": [{"index", "value", params...}]}
    percentiles: dict  # metric -> {p: value}

    def __str__(self) -> str:
        lines = [f"Monte Carlo: {self.n} runs; violation probabilities with {self.level:.0%} "
                 f"{self.method} intervals"]
        for name, c in self.constraints.items():
            lo, hi = c["ci"]
            lines.append(f"  {name:<28} {c['violations']:>7d}/{self.n:<7d} p = {c['probability']:.4g}  "
                         f"[{lo:.4g}, {hi:.4g}]")
            if c["worst"]:
                w = c["worst"][0]
                par = ", ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                                for k, v in w.items() if k not in ("index", "value"))
                lines.append(f"      worst: run {w['index']} value {w['value']:.4g} ({par})")
        lines.append("  percentiles:")
        for m, ps in self.percentiles.items():
            lines.append(f"    {m:<22} " + "  ".join(f"p{p:g}={v:.4g}" for p, v in ps.items()))
        return "\n".join(lines)


@dataclass(eq=False)
class MonteCarloResult:
    """Inputs (full parameter columns) and per-run metrics as numpy arrays."""

    inputs: dict
    metrics: dict
    config: dict
    valve_limit: float = 0.01
    config_hash: str = ""

    @property
    def n(self) -> int:
        return int(self.metrics["peak_acc"].size)

    @property
    def diverged(self) -> np.ndarray:
        return ~np.isnan(self.metrics["diverged_at"])

    def __len__(self) -> int:
        return self.n

    def to_pandas(self):
        """One row per run: the parameter columns, then the metrics (needs pandas)."""
        import pandas as pd

        d = {k: v for k, v in self.inputs.items() if not (v.dtype.kind == "f" and np.all(np.isnan(v)))}
        if "road_class" in d and not any(d["road_class"]):
            del d["road_class"]
        d.update(self.metrics)
        d["diverged"] = self.diverged
        return pd.DataFrame(d)

    def violations(self) -> dict:
        """name -> (boolean violation mask, metric behind it). A diverged run violates every constraint."""
        m, dv = self.metrics, self.diverged
        return {
            "deflection ratio > 1": (dv | (m["max_deflection_ratio"] > 1), m["max_deflection_ratio"]),
            "tire-load ratio > 1": (dv | (m["max_tire_ratio"] > 1), m["max_tire_ratio"]),
            "force ratio > 1": (dv | (m["max_force_ratio"] > 1), m["max_force_ratio"]),
            f"valve > {self.valve_limit:g} m": (dv | (m["max_valve"] > self.valve_limit), m["max_valve"]),
            "diverged": (dv, np.where(dv, 1.0, 0.0)),
        }

    def _params_of(self, i: int) -> dict:
        out = {}
        for k, v in self.inputs.items():
            x = v[i]
            if isinstance(x, (np.floating, float)):
                if not math.isnan(x):
                    out[k] = float(x)
            elif str(x):
                out[k] = str(x)
        return out

    def summary(self, level: float = 0.95, method: str = "clopper-pearson", worst: int = 3,
                percentiles: Sequence[float] = (5, 50, 95, 99)) -> Summary:
        """Violation probability of each constraint with a confidence interval
        (``method``: "clopper-pearson" or "wilson"), metric percentiles over the
        non-diverged runs, and the ``worst`` runs of each constraint with their parameters."""
        if method not in ("clopper-pearson", "wilson"):
            raise ValueError(f"method must be 'clopper-pearson' or 'wilson', got {method!r}")
        if not 0 < level < 1:
            raise ValueError(f"level must lie in (0, 1), got {level!r}")
        ci = clopper_pearson_interval if method == "clopper-pearson" else wilson_interval
        n = self.n
        cons = {}
        for name, (mask, val) in self.violations().items():
            k = int(mask.sum())
            key = np.where(self.diverged, np.inf, np.nan_to_num(val, nan=-np.inf))
            if name == "diverged":
                key = np.where(self.diverged, -self.metrics["diverged_at"], -np.inf)  # earliest first
            order = np.argsort(-key, kind="stable")[:worst]
            w = [dict(index=int(i), value=float(val[i]), **self._params_of(int(i))) for i in order
                 if name != "diverged" or self.diverged[i]]
            cons[name] = {"violations": k, "probability": k / n if n else math.nan, "ci": ci(k, n, level),
                          "worst": w}
        ok = ~self.diverged
        pct = {}
        for mname in ("peak_acc", "rms_acc", "wk_rms", "max_deflection_ratio", "max_tire_ratio",
                      "max_force_ratio", "max_valve", "rms_tracking", "final_tau_hat"):
            v = self.metrics[mname][ok]
            v = v[~np.isnan(v)]
            if v.size:
                pct[mname] = {float(p): float(x) for p, x in zip(percentiles, np.percentile(v, percentiles))}
        return Summary(n=n, level=level, method=method, constraints=cons, percentiles=pct)

    def plot(self, metrics: Sequence[str] = ("wk_rms", "max_deflection_ratio", "max_tire_ratio", "max_force_ratio"),
             against: Optional[Sequence[str]] = None, bins: int = 40):
        """Histograms of ``metrics`` (top row) and each metric against each varying
        parameter (scatter, lower rows). Returns the matplotlib figure."""
        import matplotlib.pyplot as plt

        if against is None:
            against = [k for k, v in self.inputs.items()
                       if v.dtype.kind == "f" and np.nanmax(v) > np.nanmin(v)] if self.n else []
        metrics = [m for m in metrics if m in self.metrics]
        ncol = max(len(metrics), 1)
        fig, axes = plt.subplots(1 + len(against), ncol, figsize=(3.2 * ncol, 2.6 * (1 + len(against))),
                                 squeeze=False)
        ok = ~self.diverged
        for c, m in enumerate(metrics):
            v = self.metrics[m][ok]
            axes[0, c].hist(v[np.isfinite(v)], bins=bins)
            axes[0, c].set_xlabel(m)
            for r, p in enumerate(against, start=1):
                ax = axes[r, c]
                ax.scatter(self.inputs[p][ok], self.metrics[m][ok], s=4, alpha=0.5)
                if (~ok).any():
                    ax.scatter(self.inputs[p][~ok], np.zeros((~ok).sum()), s=8, c="r", marker="x", label="diverged")
                ax.set_xlabel(p)
                ax.set_ylabel(m)
        axes[0, 0].set_ylabel("runs")
        fig.tight_layout()
        return fig


# --------------------------------------------------------------------------- CLI


def _cli_args(p) -> None:
    from .cli import _add_common, gain, nonneg_float, pos_float, pos_int

    p.add_argument("--n", type=pos_int, default=1000, metavar="N", help="number of runs (default 1000)")
    p.add_argument("--controller", default="master-slave", choices=["master-slave", "passive", "closed-valve"],
                   help="controller of every run (default: master-slave with --gain)")
    p.add_argument("--gain", type=gain, default=None, metavar="K1,..,K5",
                   help="master gain on x1..x5 (default: the seed's published K)")
    p.add_argument("--road", default="bump", metavar="ROAD",
                   help="bump (the seed's 60 mm, 8 Hz bump), flat, or iso8608:<A..H> (default bump)")
    p.add_argument("--speed", type=pos_float, default=20.0, metavar="M/S", help="speed on an ISO 8608 road [m/s]")
    p.add_argument("--delay", type=nonneg_float, default=0.0, metavar="S",
                   help="input delay of every run [s], a multiple of --dt (default 0)")
    p.add_argument("--delay-max", dest="delay_max", type=nonneg_float, default=None, metavar="S",
                   help="instead of --delay: delays uniform on the multiples of --delay-step in [0, S]")
    p.add_argument("--delay-step", dest="delay_step", type=pos_float, default=1e-3, metavar="S",
                   help="grid of sampled delays [s] (default 0.001)")
    p.add_argument("--ms-uncertainty", dest="ms_uncertainty", type=nonneg_float, default=195.0, metavar="KG",
                   help="sprung mass box half-width [kg] (seed: 195)")
    p.add_argument("--mu-uncertainty", dest="mu_uncertainty", type=nonneg_float, default=25.0, metavar="KG",
                   help="unsprung mass box half-width [kg] (seed: 25)")
    p.add_argument("--tau-spread", dest="tau_spread", type=nonneg_float, default=0.0, metavar="FRAC",
                   help="true valve time constant uniform in (1 +- FRAC)/30 s (default 0: nominal)")
    p.add_argument("--method", default="random", choices=["random", "lhs", "sobol"], help="sampler (default random)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampler and of the random roads (default 0)")
    p.add_argument("--t-end", dest="t_end", type=pos_float, default=3.0, metavar="S", help="run length [s] (default 3)")
    p.add_argument("--dt", type=pos_float, default=1e-4, metavar="S", help="integration step [s] (default 1e-4)")
    p.add_argument("--chunk-size", dest="chunk_size", type=pos_int, default=1000, metavar="N",
                   help="runs per chunk (one file, one task) (default 1000)")
    p.add_argument("--threads", type=pos_int, default=None, metavar="N", help="core threads (default: all cores)")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="results directory: manifest.json, inputs.npz, one file per finished chunk")
    p.add_argument("--resume", action="store_true", help="continue the run in --out, computing only missing chunks")
    p.add_argument("--dask", default=None, metavar="ADDRESS",
                   help="run the chunks on a dask.distributed scheduler (e.g. tcp://host:8786)")
    p.add_argument("--csv", default=None, metavar="FILE", help="also write one row per run to a CSV file")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="write histograms and scatter plots")
    _add_common(p)


def _cli_run(args) -> int:
    from .cli import _stage
    from .controllers import SEED_K

    say = _stage(args)
    try:
        car = QuarterCar()
        unc = Uncertainty(args.ms_uncertainty, args.mu_uncertainty)
        unc.vertices(car)
        dists: dict = {"ms": Uniform(car.ms - unc.ms, car.ms + unc.ms), "mu": Uniform(car.mu - unc.mu, car.mu + unc.mu)}
        if args.tau_spread:
            dists["tau"] = Uniform((1 - args.tau_spread) / 30.0, (1 + args.tau_spread) / 30.0)
        if args.delay_max is not None:
            k = int(math.floor(args.delay_max / args.delay_step + 1e-9))
            dists["delay"] = Choice([round(i * args.delay_step / args.dt) * args.dt for i in range(k + 1)])
        else:
            dists["delay"] = float(args.delay)
        road = _parse_road(args.road)
        if isinstance(road, ISO8608):
            road = ISO8608(road.road_class, args.speed, road.cutoff)
        ctl = {"master-slave": SEED_K if args.gain is None else np.asarray(args.gain), "passive": "passive",
               "closed-valve": "closed_valve"}[args.controller]
        if args.controller != "master-slave":
            dists.pop("delay")
        samples = sample(args.n, dists, method=args.method, seed=args.seed)
        executor = None
        if args.dask:
            try:
                from distributed import Client
            except ImportError:
                raise ValueError("--dask needs the optional extra: pip install 'suspension[dask]'") from None
            executor = Client(args.dask)
        say(f"{args.n} runs of {args.t_end:g} s at dt {args.dt:g} s on {args.road}, chunks of {args.chunk_size}")
        r = monte_carlo(ctl, samples, road=road, car=car, t_end=args.t_end, dt=args.dt, seed=args.seed,
                        chunk_size=args.chunk_size, out=args.out, resume=args.resume, executor=executor,
                        threads=args.threads, progress=not args.quiet)
    finally:
        pass
    print(r.summary())
    if args.csv:
        r.to_pandas().to_csv(args.csv, index=False)
        say(f"wrote {args.csv}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        r.plot().savefig(args.plot, dpi=100)
        say(f"wrote {args.plot}")
    return 0


def _cli_command():
    from .cli import Command

    return Command("montecarlo", "Monte-Carlo robustness runs over masses, valve constants, delays and roads",
                   _cli_args, _cli_run,
                   "Runs --n closed-loop simulations in the compiled core (parallel, chunked, resumable with "
                   "--out/--resume, optionally on Dask) and prints violation probabilities with confidence "
                   "intervals (docs/montecarlo.md).")


def __getattr__(name):  # lazily, so importing this module does not import the CLI
    if name == "CLI_COMMAND":
        return _cli_command()
    raise AttributeError(name)
