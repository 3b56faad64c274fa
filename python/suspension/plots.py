"""Figures from results (matplotlib; the Agg backend is used when no display is set)."""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

_LABELS = {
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


def pyplot():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "module://matplotlib_inline.backend_inline"):
        try:
            import os

            if not os.environ.get("DISPLAY"):
                matplotlib.use("Agg")
        except Exception:  # pragma: no cover - backend already fixed
            pass
    import matplotlib.pyplot as plt

    return plt


def plot_result(res, ax=None, quantities: Sequence[str] = ("body_acc",), label: Optional[str] = None):
    """Plot quantities of a SimResult against time. ``ax``: one axes (all
    quantities on it) or an array of axes (one each); None makes a figure."""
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
        name, unit = _LABELS.get(q, (q, ""))
        a.plot(res.t, y, label=label or type(res.controller).__name__)
        a.set_ylabel(f"{name}\n[{unit}]", fontsize=8)
        a.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    return ax
