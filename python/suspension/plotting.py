"""matplotlib, set up once: the Agg backend when there is no display, and the
time plots of a run. Every figure of the package draws through ``pyplot()``."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

__all__ = ["pyplot", "plot_result", "LABELS"]

#: Quantity name -> (label, unit) of the time plots.
LABELS = {
    "body_acc": ("body acceleration", "m/s²"),
    "deflection": ("suspension deflection x1", "m"),
    "deflection_ratio": ("deflection / zmax", "–"),
    "tire_load_ratio": ("dynamic / static tire load", "–"),
    "force": ("actuator force S·P_L", "N"),
    "valve": ("valve displacement x_v", "m"),
    "tau_hat": ("valve time-constant estimate τ̂", "s"),
    "u_desired": ("delayed master output û_d", "m·√Pa"),
    "error": ("tracking error e", "m·√Pa"),
    "u": ("valve input u", "m"),
    "road_height": ("road height x_r", "m"),
}


def pyplot() -> Any:
    """``matplotlib.pyplot``, with the Agg backend when no display is set (so a headless run can save figures)."""
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        if not os.environ.get("DISPLAY"):
            matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_result(res: Any, ax: Any = None, quantities: Sequence[str] = ("body_acc",), label: str | None = None) -> Any:
    """Plot quantities of a SimResult against time.

    Parameters
    ----------
    res : SimResult
        The run.
    ax : matplotlib axes or array of axes, optional
        One axes (all quantities on it) or one per quantity; None makes a figure.
    quantities : sequence of str
        Attributes of ``res`` (keys of :data:`LABELS` get a label and a unit).
    label : str, optional
        Legend label (default: the controller's class name).

    Returns
    -------
    matplotlib axes or array of axes
        ``ax`` as given, or the (len(quantities), 1) array of axes of the new figure.
    """
    import numpy as np

    plt = pyplot()
    if isinstance(quantities, str):
        quantities = (quantities,)
    if ax is None:
        _, ax = plt.subplots(len(quantities), 1, sharex=True, figsize=(8, 1.9 * len(quantities) + 0.6), squeeze=False)
        axes = ax.ravel()
    else:
        axes = np.atleast_1d(ax).ravel()
    if len(axes) == 1 and len(quantities) > 1:
        axes = [axes[0]] * len(quantities)
    for a, q in zip(axes, quantities):
        y = getattr(res, q)
        name, unit = LABELS.get(q, (q, ""))
        a.plot(res.t, y, label=label or type(res.controller).__name__)
        a.set_ylabel(f"{name}\n[{unit}]", fontsize=8)
        a.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return ax
