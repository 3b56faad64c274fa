"""Sample tables: one row of run parameters per Monte-Carlo run.

A table is a dict of equal-length numpy columns named after :data:`PARAMETERS`
(missing columns take the defaults of ``monte_carlo``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Union

import numpy as np

from ..params import QuarterCar, Uncertainty
from ..validation import check_int

__all__ = [
    "PARAMETERS",
    "Uniform",
    "Normal",
    "Choice",
    "Distribution",
    "sample",
    "mass_box",
    "table",
    "check_n",
    "check_columns",
]

#: Columns a sample table may hold (missing ones take the defaults of ``monte_carlo``).
PARAMETERS = ("ms", "mu", "tau", "delay", "speed", "height", "road_class", "h1", "gamma_tau", "tau_hat0")


@dataclass(frozen=True)
class Uniform:
    """Uniform on [low, high].

    Parameters
    ----------
    low, high : float
        The bounds, in the unit of the column it samples (e.g. kg for ms).

    Raises
    ------
    ValueError
        Unless both are finite and low <= high.
    """

    low: float
    high: float

    def __post_init__(self):
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.low <= self.high):
            raise ValueError(f"Uniform needs finite low <= high, got ({self.low!r}, {self.high!r})")

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """The inverse CDF: maps points of [0, 1] to values of the distribution.

        Parameters
        ----------
        u : numpy.ndarray
            Points of the unit interval (random or quasi-random).

        Returns
        -------
        numpy.ndarray
            low + (high - low) u, in the unit of the bounds.
        """
        return self.low + (self.high - self.low) * u


@dataclass(frozen=True)
class Normal:
    """Normal(mean, std), optionally truncated to [low, high] (by inverse CDF).

    Truncating through the inverse CDF keeps one draw per point of the unit cube, so
    Latin-hypercube and Sobol designs keep their balance (no rejection).

    Parameters
    ----------
    mean : float
        Mean, in the unit of the column it samples.
    std : float
        Standard deviation (> 0), same unit.
    low, high : float
        Truncation bounds, same unit (default: none).

    Raises
    ------
    ValueError
        Unless mean and std are finite, std > 0 and low < high.
    """

    mean: float
    std: float
    low: float = -math.inf
    high: float = math.inf

    def __post_init__(self):
        if not (math.isfinite(self.mean) and math.isfinite(self.std) and self.std > 0 and self.low < self.high):
            raise ValueError(f"Normal needs a finite mean, std > 0 and low < high, got {self!r}")

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """The inverse CDF: maps points of [0, 1] to values of the distribution.

        Parameters
        ----------
        u : numpy.ndarray
            Points of the unit interval (random or quasi-random).

        Returns
        -------
        numpy.ndarray
            Values in [low, high], in the unit of the mean.
        """
        from scipy.stats import norm

        a, b = norm.cdf((self.low - self.mean) / self.std), norm.cdf((self.high - self.mean) / self.std)
        return self.mean + self.std * norm.ppf(a + (b - a) * u)


@dataclass(frozen=True)
class Choice:
    """Equally likely values (e.g. delays that are multiples of dt, or road classes).

    Parameters
    ----------
    values : sequence
        The values, numbers (in the unit of the column) or strings (road classes).

    Raises
    ------
    ValueError
        If ``values`` is empty.
    """

    values: tuple

    def __init__(self, values: Sequence[Any]):
        v = tuple(values)
        if not v:
            raise ValueError("Choice needs at least one value")
        object.__setattr__(self, "values", v)

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """The inverse CDF: maps points of [0, 1] to values of the distribution.

        Parameters
        ----------
        u : numpy.ndarray
            Points of the unit interval (random or quasi-random).

        Returns
        -------
        numpy.ndarray
            values[floor(u n)] of the n values: float, or object for strings.
        """
        idx = np.minimum((u * len(self.values)).astype(np.int64), len(self.values) - 1)
        return np.asarray(self.values, dtype=object if isinstance(self.values[0], str) else float)[idx]


Distribution = Union[Uniform, Normal, Choice]  # noqa: UP007 - a runtime alias (Python 3.10)


def sample(
    n: int,
    dists: Mapping[str, Distribution | float | str],
    *,
    method: str = "random",
    seed: int = 0,
    scramble: bool = True,
) -> dict[str, np.ndarray]:
    """A table of ``n`` rows, one column per entry of ``dists``.

    Points of the unit cube are mapped through each distribution's inverse CDF.

    Parameters
    ----------
    n : int
        Rows (>= 1).
    dists : mapping of str to Uniform, Normal, Choice, float or str
        Column name (one of :data:`PARAMETERS`) to its distribution or a constant, in
        the column's unit: ms, mu [kg], tau, delay, tau_hat0 [s], speed [m/s], height [m],
        h1 [1/s], gamma_tau [s/(m^2 Pa)], road_class (str).
    method : str
        ``"random"`` (independent draws, numpy PCG64 seeded ``seed``), ``"lhs"``
        (``scipy.stats.qmc.LatinHypercube``; also "latin", "latin_hypercube") or
        ``"sobol"`` (``scipy.stats.qmc.Sobol``; n a power of 2 keeps its balance).
    seed : int
        Seed of the generator.
    scramble : bool
        Scramble the Sobol points (``method="sobol"`` only).

    Returns
    -------
    dict of str to numpy.ndarray
        The columns, in the order of ``dists``.

    Raises
    ------
    ValueError
        For a bad n, an unknown column or an unknown method.
    """
    n = check_n(n)
    seed = check_int("seed", seed, 0, 2**64 - 1)
    check_columns(dists)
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
            out[k] = random[k].ppf(u[:, j])
            j += 1
        else:
            out[k] = np.full(n, v, dtype=object if isinstance(v, str) else float)
    return out


def mass_box(
    n: int,
    uncertainty: Uncertainty | None = None,
    car: QuarterCar | None = None,
    *,
    method: str = "random",
    seed: int = 0,
) -> dict[str, np.ndarray]:
    """``n`` (ms, mu) pairs uniform in the box car.ms +- dms, car.mu +- dmu (seed sec. IV).

    Parameters
    ----------
    n : int
        Rows (>= 1).
    uncertainty : Uncertainty, optional
        The half-widths dms, dmu [kg] (default: the seed's 195 and 25 kg).
    car : QuarterCar, optional
        The nominal masses [kg] (default: the seed's car).
    method : str
        As in :func:`sample`.
    seed : int
        Seed of the generator.

    Returns
    -------
    dict of str to numpy.ndarray
        Columns "ms" and "mu" [kg].

    Raises
    ------
    ValueError
        If the box reaches a zero or negative mass, or n or method is bad.
    """
    u = uncertainty or Uncertainty()
    c = car or QuarterCar()
    u.vertices(c)  # checks the box stays positive
    return sample(
        n, {"ms": Uniform(c.ms - u.ms, c.ms + u.ms), "mu": Uniform(c.mu - u.mu, c.mu + u.mu)}, method=method, seed=seed
    )


def table(data: Any) -> dict[str, np.ndarray]:
    """A user table: a mapping of columns, a pandas DataFrame or a numpy structured array.

    Parameters
    ----------
    data : mapping, pandas.DataFrame or numpy structured array
        Columns named after :data:`PARAMETERS`, in their units (see :func:`sample`).

    Returns
    -------
    dict of str to numpy.ndarray
        The columns.

    Raises
    ------
    ValueError
        For another type, an unknown column, or columns that are not 1-D of one length.
    """
    if hasattr(data, "to_dict") and hasattr(data, "columns"):  # pandas
        cols = {str(k): np.asarray(data[k]) for k in data.columns}
    elif isinstance(data, np.ndarray) and data.dtype.names:
        cols = {k: np.asarray(data[k]) for k in data.dtype.names}
    elif isinstance(data, Mapping):
        cols = {str(k): np.asarray(v) for k, v in data.items()}
    else:
        raise ValueError(
            f"samples must be an int, a mapping of columns, a DataFrame or a structured array, "
            f"got {type(data).__name__}"
        )
    check_columns(cols)
    lens = {k: v.shape for k, v in cols.items()}
    if not cols or len({v.size for v in cols.values()}) != 1 or any(v.ndim != 1 for v in cols.values()):
        raise ValueError(f"sample columns must be 1-D and of one length, got shapes {lens}")
    if next(iter(cols.values())).size == 0:
        raise ValueError(f"the sample table has no rows (columns {list(cols)}): give at least one run")
    return cols


def check_n(n: Any) -> int:
    """A number of samples, checked.

    Parameters
    ----------
    n : int
        The number (a bool is refused).

    Returns
    -------
    int
        ``n`` as a Python int.

    Raises
    ------
    ValueError
        Unless n is an integer >= 1.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"the number of samples must be an integer >= 1, got {n!r}")
    return int(n)


def check_columns(cols: Mapping[str, Any]) -> None:
    """Check that every column name is one of :data:`PARAMETERS`.

    A misspelt column would otherwise be ignored and its default used in silence.

    Parameters
    ----------
    cols : mapping
        The columns (only the names are read).

    Raises
    ------
    ValueError
        Naming the unknown columns and the known ones.
    """
    bad = [k for k in cols if k not in PARAMETERS]
    if bad:
        raise ValueError(f"unknown sample parameter(s) {bad}: known are {list(PARAMETERS)}")
