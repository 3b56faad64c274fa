"""The arguments of ``tune`` and ``tradeoff``, checked before any work, and the tuner's memory budget.

Every argument is refused with a ValueError naming it, its value and its allowed range
(docs/reliability.md, "Limits"); a mass grid whose memory estimate exceeds
:data:`MEMORY_BUDGET` is refused with the estimate.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .. import defaults
from ..params import HydraulicActuator, QuarterCar, Uncertainty

__all__ = [
    "MEMORY_BUDGET",
    "NoStartError",
    "memory_estimate",
    "check_tune_args",
    "check_starts",
    "start_items",
    "sequence_arg",
]

#: The most memory the tuner's problem may take [bytes] (2 GiB): a ``grid``, ``panels`` or
#: ``order`` whose :func:`memory_estimate` exceeds it is refused before any work.
MEMORY_BUDGET = 2 * 2**30
#: Bytes the problem holds per point of the mass grid, besides its quadrature nodes [bytes]
#: (the loop models of the active and the passive car, the figures and their gradients).
_BYTES_PER_POINT = 64_000
#: Bytes per quadrature node per point (the rules' frequencies, weights and responses) [bytes].
_BYTES_PER_NODE = 2_000


class NoStartError(ValueError):
    """No LMI method certifies a design at the delay, so the tuner has no default start.

    Attributes
    ----------
    delay : float
        The delay [s].
    """

    def __init__(self, message: str, delay: float) -> None:
        super().__init__(message)
        self.delay = delay


def memory_estimate(grid: int, panels: int, order: int) -> int:
    """The memory the tuner's problem takes on a ``grid`` x ``grid`` mass grid [bytes] (an upper estimate).

    Parameters
    ----------
    grid : int
        Points per axis of the mass grid [-].
    panels, order : int
        The tuning quadrature rule [-] (reported figures use 16 x 6).

    Returns
    -------
    int
        grid^2 (_BYTES_PER_POINT + _BYTES_PER_NODE * max(panels * order, 96)) [bytes].
    """
    return int(grid) ** 2 * (_BYTES_PER_POINT + _BYTES_PER_NODE * max(int(panels) * int(order), 96))


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, (bool, np.bool_))


def check_tune_args(
    *,
    car: Any = None,
    actuator: Any = None,
    uncertainty: Any = None,
    delay: Any = defaults.DELAY,
    zmax: Any = defaults.ZMAX,
    umax: Any = defaults.UMAX,
    eps: Any = defaults.EPS,
    grid: Any = 3,
    perturb: Any = 2,
    rounds: Any = 3,
    maxiter: Any = 150,
    max_evals: Any = 120,
    panels: Any = 24,
    order: Any = 4,
    restore: Any = True,
    candidates: Any = 3,
    feasibility_tol: Any = 1e-3,
    require_checks: Any = True,
    certify_method: Any = "legendre",
    verify_grid: Any = 3,
    threads: Any = 1,
    seed: Any = 0,
    verbose: Any = False,
) -> None:
    """Refuse a bad argument of :func:`tune` (and :func:`~.family.tradeoff`) before any work.

    Parameters
    ----------
    car, actuator, uncertainty, delay, zmax, umax, eps, grid, perturb, rounds, maxiter, max_evals, panels, order,
    restore, candidates, feasibility_tol, require_checks, certify_method, verify_grid, threads, seed, verbose
        As :func:`tune` (None for car, actuator, uncertainty: not checked).

    Raises
    ------
    ValueError
        Naming the argument, its value and the allowed range: a number where a bool is wanted
        or the reverse (``delay=True`` is not 1 s), an integer out of its range, or a mass grid
        and quadrature rule whose :func:`memory_estimate` exceeds :data:`MEMORY_BUDGET`.
    """
    for name, v, cls in (("car", car, QuarterCar), ("actuator", actuator, HydraulicActuator)):
        if v is not None and not isinstance(v, cls):
            raise ValueError(f"{name} must be a {cls.__name__}, got {v!r:.80}")
    if uncertainty is not None and not isinstance(uncertainty, Uncertainty):
        raise ValueError(f"uncertainty must be an Uncertainty, got {uncertainty!r:.80}")
    for name, v in (("delay", delay), ("zmax", zmax), ("eps", eps)):
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ValueError(
                f"{name} must be a real number [{'s' if name == 'delay' else 'm' if name == 'zmax' else '-'}]"
                f", got {v!r}"
            )
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    if umax is not None and (
        isinstance(umax, (bool, np.bool_))
        or not isinstance(umax, (int, float, np.integer, np.floating))
        or not (math.isfinite(umax) and umax > 0)
    ):
        raise ValueError(f"umax must be None or a finite number > 0 [m*sqrt(Pa)], got {umax!r}")
    if not (isinstance(feasibility_tol, (int, float)) and not isinstance(feasibility_tol, bool)) or not (
        math.isfinite(feasibility_tol) and feasibility_tol >= 0
    ):
        raise ValueError(f"feasibility_tol must be a finite number >= 0 [-], got {feasibility_tol!r}")
    ranges = {
        "perturb": (perturb, 0, "perturbed starts"),
        "rounds": (rounds, 1, "SLSQP runs per start"),
        "maxiter": (maxiter, 1, "SLSQP iterations per run"),
        "max_evals": (max_evals, 1, "figure evaluations per start"),
        "panels": (panels, 1, "quadrature panels"),
        "order": (order, 1, "quadrature nodes per panel"),
        "candidates": (candidates, 1, "feasible points tried in the nonlinear checks"),
        "threads": (threads, 1, "core threads of the checks"),
        "seed": (seed, 0, "seed of the perturbations"),
    }
    for name, v in (("grid", grid), ("verify_grid", verify_grid)):
        if not _is_int(v) or v < 0 or v == 1:
            raise ValueError(
                f"{name} must be 0 (the vertices of the mass box only) or an integer >= 2 (points per axis of "
                f"the mass grid, which holds the vertices), got {v!r}"
            )
    for name, (v, lo, what) in ranges.items():
        if not _is_int(v) or v < lo:
            raise ValueError(f"{name} must be an integer >= {lo} ({what}), got {v!r}")
    for name, v in (("restore", restore), ("require_checks", require_checks), ("verbose", verbose)):
        if not isinstance(v, (bool, np.bool_)):
            raise ValueError(f"{name} must be True or False, got {v!r}")
    if certify_method not in ("wirtinger", "seed", "legendre"):
        raise ValueError(f"certify_method must be 'wirtinger', 'seed' or 'legendre', got {certify_method!r}")
    need = memory_estimate(grid, panels, order)
    if need > MEMORY_BUDGET:
        raise ValueError(
            f"grid={grid!r} with panels={panels!r}, order={order!r} needs about {need / 2**30:.3g} GiB, more than "
            f"the tuner's memory budget of {MEMORY_BUDGET / 2**30:g} GiB (tuning.MEMORY_BUDGET): use a smaller grid"
        )


def check_starts(starts: Any) -> None:
    """Refuse a ``starts`` argument of :func:`tune` or :func:`~.family.tradeoff` that is not of its type.

    Parameters
    ----------
    starts : Any
        None, a dict of name to K (5,) or design, or a list or tuple of them.

    Raises
    ------
    ValueError
        Naming ``starts`` and the types it may be (its gains are checked when it is used).
    """
    if starts is not None:
        start_items(starts)


def start_items(starts: Any) -> list[tuple[Any, Any]]:
    """(name, K or design) of a ``starts`` argument: a dict by name, or a list or tuple.

    Parameters
    ----------
    starts : Any
        A dict of name to K or design, a list or tuple of them, or a 2-d array of gains.

    Returns
    -------
    list of (name, K or design)

    Raises
    ------
    ValueError
        For anything else, naming ``starts`` and the types it may be.
    """
    if isinstance(starts, dict):
        return list(starts.items())
    if isinstance(starts, (list, tuple)) or (isinstance(starts, np.ndarray) and starts.ndim == 2):
        return [(f"start {i}", s) for i, s in enumerate(starts)]
    raise ValueError(
        "starts must be None, a dict of name to K, or a list of gains K (5,) [m*sqrt(Pa) per state unit] or "
        f"designs, got {type(starts).__name__} {starts!r:.80}"
    )


def sequence_arg(name: str, v: Any) -> list[Any]:
    """A sequence argument (``constraints``, ``checks``) as a list, else a ValueError naming it.

    Parameters
    ----------
    name : str
        The argument's name.
    v : Any
        Its value: any iterable but a string.

    Returns
    -------
    list
    """
    if isinstance(v, (str, bytes)) or not hasattr(v, "__iter__"):
        raise ValueError(f"{name} must be a sequence of goal objects, got {v!r:.80}")
    return list(v)
