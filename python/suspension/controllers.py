"""Controllers of the valve (docs/model.md sec. 6).

* :class:`Passive` -- a conventional suspension, no actuator at all.
* :class:`ValveCommand` -- a prescribed valve input u(t), sampled at dt;
  ``ValveCommand(0.0)`` is a closed valve, the seed's "open-loop" case.
* :class:`MasterSlave` -- the seed's master-slave law, corrected: master
  u_hat = K x (seed eq. 30) delayed by tau, adaptive backstepping slave
  (seed eqs. 31-33, docs/model.md eqs. M10-M14).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Tuple, Union

import numpy as np

from . import params
from .params import check_nonnegative, check_positive, real_array

__all__ = ["Passive", "ValveCommand", "MasterSlave", "Controller", "SEED_K",
           "DEFAULT_H1", "DEFAULT_GAMMA_TAU", "DEFAULT_TAU_BOUNDS"]

#: The seed's published gain (section IV), on x1..x5, in m*sqrt(Pa) per state unit.
SEED_K = np.array(params.SEED_K)
SEED_K.setflags(write=False)

#: Slave error decay rate [1/s]; chosen in docs/model.md sec. 6.3.
DEFAULT_H1 = 200.0
#: Adaptation gain [s / (m^2 Pa s^-1)]; chosen in docs/model.md sec. 6.3.
DEFAULT_GAMMA_TAU = 0.05
#: Projection bounds of tau_hat [s]: a factor of ~3 around the nominal 1/30 s.
DEFAULT_TAU_BOUNDS = (0.01, 0.1)


@dataclass(frozen=True)
class Passive:
    """A conventional suspension: spring and damper only, no actuator force."""

    kind = "passive"


@dataclass(frozen=True, eq=False)
class ValveCommand:
    """A prescribed valve input u [m] (seed eq. 4), sampled at each step start.

    ``u`` is a constant, an array with one sample per step (at least
    ``n_steps`` long), or a callable ``u(t)`` evaluated at t_k = k dt.
    """

    u: Union[float, np.ndarray, Callable[[np.ndarray], Any]] = 0.0

    kind = "valve"

    def samples(self, n_steps: int, dt: float) -> np.ndarray:
        t = np.arange(n_steps + 1) * dt
        if callable(self.u):
            v = real_array("ValveCommand.u(t)", self.u(t))
            if v.ndim == 0:
                v = np.full(t.shape, float(v))
            if v.shape[0] < n_steps:
                raise ValueError(f"ValveCommand.u(t) returned shape {v.shape}, expected ({n_steps + 1},)")
        else:
            v = real_array("ValveCommand.u", self.u)
            if v.ndim == 0:
                v = np.full(t.shape, float(v))
            elif v.size < n_steps:
                raise ValueError(
                    f"ValveCommand.u has {v.size} samples, shorter than the run's n_steps = {n_steps}")
        bad = ~np.isfinite(v)
        if bad.any():
            i = int(np.argmax(bad))
            raise ValueError(f"ValveCommand.u[{i}] must be finite, got {v[i]!r}")
        return np.ascontiguousarray(v, dtype=float)


def _as_gain(K: Any) -> np.ndarray:
    K = getattr(K, "K", K)  # accept a MasterDesign
    try:
        k = np.asarray(K, dtype=float).ravel() if np.ndim(K) <= 2 else None
    except (TypeError, ValueError):
        raise ValueError(f"MasterSlave.K must be 5 real numbers, got {K!r}") from None
    if k is None or k.shape != (5,) or (np.ndim(K) == 2 and 1 not in np.shape(K)):
        raise ValueError(f"MasterSlave.K must have shape (5,) (gains on x1..x5), got shape {np.shape(K)}")
    if not np.all(np.isfinite(k)):
        raise ValueError(f"MasterSlave.K must be finite, got {k!r}")
    k.setflags(write=False)
    return k


@dataclass(frozen=True, eq=False)
class MasterSlave:
    """The seed's master-slave controller, corrected (docs/model.md sec. 6).

    K: master gain on x1..x5 (shape (5,), or a ``MasterDesign``), u_hat = K x
    in m*sqrt(Pa) (the virtual flow x6*w0).  The input delay of ``simulate``
    acts on u_hat: the slave tracks u_hat_d(t) = K x(t - tau).
    h1: error decay rate [1/s] (seed eq. 32).
    gamma_tau: adaptation gain of tau_hat (seed eq. 33).
    tau_hat0: initial estimate of the valve time constant [s].
    tau_bounds: (min, max) of the projection that keeps tau_hat [s].
    """

    K: Any
    h1: float = DEFAULT_H1
    gamma_tau: float = DEFAULT_GAMMA_TAU
    tau_hat0: float = 1.0 / 30.0
    tau_bounds: Tuple[float, float] = DEFAULT_TAU_BOUNDS

    kind = "master_slave"

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", _as_gain(self.K))
        object.__setattr__(self, "h1", check_positive("MasterSlave.h1", self.h1))
        object.__setattr__(self, "gamma_tau", check_nonnegative("MasterSlave.gamma_tau", self.gamma_tau))
        object.__setattr__(self, "tau_hat0", check_positive("MasterSlave.tau_hat0", self.tau_hat0))
        try:
            lo, hi = (float(v) for v in self.tau_bounds)
        except (TypeError, ValueError):
            raise ValueError(f"MasterSlave.tau_bounds must be (min, max), got {self.tau_bounds!r}") from None
        check_positive("MasterSlave.tau_bounds[0]", lo)
        check_positive("MasterSlave.tau_bounds[1]", hi)
        if lo > hi:
            raise ValueError(f"MasterSlave.tau_bounds must satisfy min <= max, got {self.tau_bounds!r}")
        if not lo <= self.tau_hat0 <= hi:
            raise ValueError(f"MasterSlave.tau_hat0={self.tau_hat0!r} must lie in tau_bounds {self.tau_bounds!r}")
        object.__setattr__(self, "tau_bounds", (lo, hi))

    def slave_params(self) -> list[float]:
        return [self.h1, self.gamma_tau, self.tau_hat0, self.tau_bounds[0], self.tau_bounds[1]]


Controller = Union[Passive, ValveCommand, MasterSlave]
