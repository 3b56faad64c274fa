"""The unit of every per-run metric (``suspension.Metrics``, ``MonteCarloResult.metrics``), for printing.

One table, below everything that prints a metric, so that ``suspension simulate`` and the
Monte-Carlo summary say the same unit for the same figure. ``-`` marks a ratio or a count.
"""

from __future__ import annotations

__all__ = ["METRIC_UNITS", "unit_of"]

#: Metric name -> its SI unit as printed ("-" for a ratio or a count).
METRIC_UNITS: dict[str, str] = {
    "peak_acc": "m/s^2",
    "rms_acc": "m/s^2",
    "wk_rms": "m/s^2",
    "max_deflection": "m",
    "max_deflection_ratio": "-",
    "max_tire_ratio": "-",
    "max_force": "N",
    "max_force_ratio": "-",
    "max_valve": "m",
    "rms_tracking": "m*sqrt(Pa)",
    "final_tau_hat": "s",
    "w0_floor_steps": "-",
    "diverged_at": "s",
    "samples": "-",
    "bypass_at": "s",
}


def unit_of(metric: str) -> str:
    """The unit of a metric as printed ("-" for a ratio, a count or an unknown name).

    Parameters
    ----------
    metric : str
        A name of :data:`METRIC_UNITS`.

    Returns
    -------
    str
    """
    return METRIC_UNITS.get(metric, "-")
