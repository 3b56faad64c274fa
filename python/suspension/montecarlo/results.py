"""Monte-Carlo results: per-run metrics as numpy arrays, violation probabilities with
confidence intervals, percentiles and plots."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import defaults
from ..units import unit_of
from ..validation import check_finite, check_int

__all__ = ["METRICS", "MonteCarloResult", "Summary", "wilson_interval", "clopper_pearson_interval"]

#: Per-run metrics, as in ``suspension.Metrics``.
METRICS = (
    "peak_acc",
    "rms_acc",
    "wk_rms",
    "max_deflection",
    "max_deflection_ratio",
    "max_tire_ratio",
    "max_force",
    "max_force_ratio",
    "max_valve",
    "rms_tracking",
    "final_tau_hat",
    "w0_floor_steps",
    "diverged_at",
    "samples",
    "bypass_at",
)
#: Metrics a results directory written by an earlier version may lack, and the value they take
#: when it is read back (the runs it holds had no monitor: no bypass).
ADDED_METRICS = {"bypass_at": float("nan")}


def _interval(k: int, n: int, level: float, method: str) -> tuple[float, float]:
    if n <= 0:
        return (math.nan, math.nan)
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method=method)
    return (float(ci.low), float(ci.high))


def wilson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n (``scipy.stats.binomtest``); (nan, nan) for n = 0.

    Parameters
    ----------
    k : int
        Successes (here: violating runs).
    n : int
        Trials (runs).
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    (float, float)
        The interval's (low, high) bounds on the proportion [-].
    """
    return _interval(k, n, level, "wilson")


def clopper_pearson_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval of a binomial proportion k/n (``scipy.stats.binomtest``).

    (nan, nan) for n = 0. Exact means its coverage is at least ``level`` for every true
    proportion, which matters for the rare violations a robustness study looks for.

    Parameters
    ----------
    k : int
        Successes (here: violating runs).
    n : int
        Trials (runs).
    level : float
        Confidence level in (0, 1).

    Returns
    -------
    (float, float)
        The interval's (low, high) bounds on the proportion [-].
    """
    return _interval(k, n, level, "exact")


@dataclass
class Summary:
    """What ``MonteCarloResult.summary()`` returns; ``str()`` is a readable report.

    Attributes
    ----------
    n : int
        Runs.
    level : float
        Confidence level of the intervals.
    method : str
        "clopper-pearson" or "wilson".
    constraints : dict
        Constraint name -> {"violations": int, "probability": float, "ci": (low, high),
        "worst": list of {"index", "value", and the run's parameters}}.
    percentiles : dict
        Metric name -> {p: value} over the runs that did not diverge, in the metric's unit
        (as in :class:`suspension.Metrics`).
    limits : dict, optional
        The limits checked with their sources ({"value", "unit", "source"} per limit).
    """

    n: int
    level: float
    method: str
    constraints: dict[str, Any]  # name -> {"violations", "probability", "ci", "worst": [{"index", "value", params...}]}
    percentiles: dict[str, dict[float, float]]  # metric -> {p: value}
    limits: dict[str, dict[str, Any]] | None = None

    def __str__(self) -> str:
        lines = [f"Monte Carlo: {self.n} runs; violation probabilities with {self.level:.0%} {self.method} intervals"]
        if self.limits:
            names = {"zmax": "deflection", "force_limit": "force", "valve_limit": "valve travel"}
            lines.append(
                "  limits: "
                + "; ".join(
                    f"{names.get(k, k)} {v['value']:.4g} {v['unit']} ({v['source']})" for k, v in self.limits.items()
                )
            )
        for name, c in self.constraints.items():
            lo, hi = c["ci"]
            lines.append(
                f"  {name:<28} {c['violations']:>7d}/{self.n:<7d} p = {c['probability']:.4g}  [{lo:.4g}, {hi:.4g}]"
            )
            if c.get("unmet_by_every_run"):
                # a failure rate all the same: a controller that cannot keep a limit the passive car
                # keeps (the deflection of a drifting observer loop) must not read as a limit problem
                lines.append(
                    f"      every bounded run exceeds it (the least is {c['least']:.4g}): either the controller "
                    "fails it everywhere or the limit is below what any car needs; run the passive car to tell"
                )
            if c["worst"]:
                w = c["worst"][0]
                par = ", ".join(
                    f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}"
                    for k, v in w.items()
                    if k not in ("index", "value")
                )
                lines.append(f"      worst: run {w['index']} value {w['value']:.4g} ({par})")
        lines.append("  percentiles over the runs that did not diverge:")
        for m, ps in self.percentiles.items():
            unit = f"[{unit_of(m)}]"
            lines.append(f"    {m:<22} {unit:<12} " + "  ".join(f"p{p:g}={v:.4g}" for p, v in ps.items()))
        return "\n".join(lines)


@dataclass(eq=False)
class MonteCarloResult:
    """Inputs (full parameter columns) and per-run metrics as numpy arrays.

    Attributes
    ----------
    inputs : dict of str to numpy.ndarray
        The full input columns of :data:`~suspension.montecarlo.sampling.PARAMETERS`, one row
        per run, in their units (ms, mu [kg], tau, delay [s], ...); nan where not used.
    metrics : dict of str to numpy.ndarray
        One column per name of :data:`METRICS`, in the units of :class:`suspension.Metrics`.
    config : dict
        The run's settings (controller, K, car, actuator, road, t_end, dt, ...), as hashed.
    valve_limit : float
        Valve travel [m] checked by :meth:`violations` (seed Fig. 7: 0.01 m).
    config_hash : str
        SHA-256 of the configuration and the inputs (see ``config.config_hash``).
    limits : dict, optional
        The limits checked, each {"value", "unit", "source"} (``config.resolve_limits``).
    """

    inputs: dict
    metrics: dict
    config: dict
    valve_limit: float = defaults.VALVE_LIMIT
    config_hash: str = ""
    limits: dict[str, dict[str, Any]] | None = None

    @property
    def n(self) -> int:
        """Number of runs."""
        return int(self.metrics["peak_acc"].size)

    @property
    def diverged(self) -> np.ndarray:
        """Boolean mask of the runs whose state blew up (``diverged_at`` is not nan)."""
        return ~np.isnan(self.metrics["diverged_at"])

    @property
    def bypassed(self) -> np.ndarray:
        """Boolean mask of the runs whose fault monitor opened the strut's bypass (``bypass_at`` is not nan)."""
        return ~np.isnan(self.metrics["bypass_at"])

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
        d["bypassed"] = self.bypassed
        return pd.DataFrame(d)

    def violations(self) -> dict:
        """name -> (boolean violation mask, metric behind it). A diverged run violates every constraint.

        Returns
        -------
        dict of str to (numpy.ndarray, numpy.ndarray)
            For the deflection, tire-load and force ratios (> 1), the valve travel
            (> ``valve_limit``) and divergence: the mask and the metric per run.
        """
        m, dv = self.metrics, self.diverged
        return {
            "deflection ratio > 1": (dv | (m["max_deflection_ratio"] > 1), m["max_deflection_ratio"]),
            "tire-load ratio > 1": (dv | (m["max_tire_ratio"] > 1), m["max_tire_ratio"]),
            "force ratio > 1": (dv | (m["max_force_ratio"] > 1), m["max_force_ratio"]),
            f"valve > {self.valve_limit:g} m": (dv | (m["max_valve"] > self.valve_limit), m["max_valve"]),
            "diverged": (dv, np.where(dv, 1.0, 0.0)),
        }

    def _params_of(self, i: int) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for k, v in self.inputs.items():
            x = v[i]
            if isinstance(x, (np.floating, float)):
                if not math.isnan(x):
                    out[k] = float(x)
            elif str(x):
                out[k] = str(x)
        return out

    def summary(
        self,
        level: float = 0.95,
        method: str = "clopper-pearson",
        worst: int = 3,
        percentiles: Sequence[float] = (5, 50, 95, 99),
    ) -> Summary:
        """Violation probability of each constraint with a confidence interval, percentiles and worst runs.

        The percentiles are over the runs that did not diverge (a diverged run has no
        meaningful peak); a diverged run still counts as a violation of every constraint.

        Parameters
        ----------
        level : float
            Confidence level of the intervals, in (0, 1).
        method : str
            "clopper-pearson" (exact) or "wilson".
        worst : int
            Worst runs listed per constraint, with their parameters.
        percentiles : sequence of float
            Percentiles of each metric, in [0, 100].

        Returns
        -------
        Summary

        Raises
        ------
        ValueError
            For another method, or a level outside (0, 1).
        """
        if method not in ("clopper-pearson", "wilson"):
            raise ValueError(f"method must be 'clopper-pearson' or 'wilson', got {method!r}")
        if not 0 < check_finite("level", level) < 1:
            raise ValueError(f"level must lie in (0, 1), got {level!r}")
        worst = check_int("worst", worst, 0)
        ps = [check_finite("percentiles", p) for p in percentiles]
        if any(not 0 <= p <= 100 for p in ps):
            raise ValueError(f"percentiles must lie in [0, 100], got {list(percentiles)!r}")
        ci = clopper_pearson_interval if method == "clopper-pearson" else wilson_interval
        n = self.n
        cons = {}
        for name, (mask, val) in self.violations().items():
            k = int(mask.sum())
            key = np.where(self.diverged, np.inf, np.nan_to_num(val, nan=-np.inf))
            if name == "diverged":
                key = np.where(self.diverged, -self.metrics["diverged_at"], -np.inf)  # earliest first
            order = np.argsort(-key, kind="stable")[:worst]
            w = [
                dict(index=int(i), value=float(val[i]), **self._params_of(int(i)))
                for i in order
                if name != "diverged" or self.diverged[i]
            ]
            ok_runs = ~self.diverged
            # every run that stayed bounded violates it: the limit is below what any run needs, which
            # is a statement about the limit, not a failure probability of the controller
            unmet = name != "diverged" and bool(ok_runs.any()) and bool(mask[ok_runs].all())
            cons[name] = {
                "violations": k,
                "probability": k / n if n else math.nan,
                "ci": ci(k, n, level),
                "worst": w,
                "unmet_by_every_run": unmet,
                "least": float(np.nanmin(val[ok_runs])) if unmet else None,
            }
        ok = ~self.diverged
        pct = {}
        for mname in (
            "peak_acc",
            "rms_acc",
            "wk_rms",
            "max_deflection_ratio",
            "max_tire_ratio",
            "max_force_ratio",
            "max_valve",
            "rms_tracking",
            "final_tau_hat",
        ):
            v = self.metrics[mname][ok]
            v = v[~np.isnan(v)]
            if v.size:
                pct[mname] = {float(p): float(x) for p, x in zip(percentiles, np.percentile(v, percentiles))}
        return Summary(n=n, level=level, method=method, constraints=cons, percentiles=pct, limits=self.limits)

    def plot(
        self,
        metrics: Sequence[str] = ("wk_rms", "max_deflection_ratio", "max_tire_ratio", "max_force_ratio"),
        against: Sequence[str] | None = None,
        bins: int = 40,
    ):
        """Histograms of ``metrics`` (top row) and each metric against each varying parameter (lower rows).

        Diverged runs are left out of the histograms and drawn as red crosses at 0 in the scatters.

        Parameters
        ----------
        metrics : sequence of str
            Names of :data:`METRICS` (unknown names are skipped).
        against : sequence of str, optional
            Input columns for the scatter rows (default: every float column that varies).
        bins : int
            Histogram bins.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import pyplot

        plt = pyplot()

        if against is None:
            against = (
                [
                    k
                    for k, v in self.inputs.items()
                    if v.dtype.kind == "f" and np.isfinite(v).any() and np.nanmax(v) > np.nanmin(v)
                ]
                if self.n
                else []
            )
        metrics = [m for m in metrics if m in self.metrics]
        ncol = max(len(metrics), 1)
        fig, axes = plt.subplots(1 + len(against), ncol, figsize=(3.2 * ncol, 2.6 * (1 + len(against))), squeeze=False)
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
