"""matplotlib, set up once: the Agg backend when there is no display, and the
time plots of a run. Every figure of the package draws through ``pyplot()``."""

from __future__ import annotations

import os
from collections.abc import Sequence
from typing import Any

__all__ = ["pyplot", "plot_result", "label_points", "LABELS"]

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


#: Where :func:`label_points` tries a label, in points from its marker, in order.
_OFFSETS = (
    (6, 6),
    (6, -13),
    (-8, 8),
    (-8, -15),
    (8, 16),
    (8, -24),
    (-8, 20),
    (-8, -28),
    (14, -2),
    (-14, -2),
    (0, 30),
    (0, -36),
)


def label_points(ax: Any, xy: Sequence[tuple[float, float]], labels: Sequence[str], **text: Any) -> list[Any]:
    """Label markers so that no label covers another label or any line's marker of the axes.

    Each label takes the first place of a fixed list of offsets around its point where its box
    stays inside the axes and meets no label placed before it and no data point of the axes'
    lines (a 4-point margin); if none is free, the first place.

    Parameters
    ----------
    ax : matplotlib axes
        The axes, with its lines already drawn and its limits final.
    xy : sequence of (float, float)
        The points, in data coordinates.
    labels : sequence of str
        One text per point.
    **text
        To ``ax.annotate`` (``fontsize``, ``color``...).

    Returns
    -------
    list of matplotlib.text.Annotation
    """
    import numpy as np

    fig = ax.figure
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    pts = np.vstack([ax.transData.transform(ln.get_xydata()) for ln in ax.lines] or [np.zeros((0, 2))])
    pad = 4 * fig.dpi / 72
    frame = ax.get_window_extent(r)
    placed: list[Any] = []
    out = []
    for (x, y), lab in zip(xy, labels):
        ann = None
        for i, (dx, dy) in enumerate(_OFFSETS):
            a = ax.annotate(lab, (x, y), xytext=(dx, dy), textcoords="offset points", **text)
            b = a.get_window_extent(r)
            if dx < 0:  # left of the point: the text ends at the offset
                a.set_horizontalalignment("right")
                b = a.get_window_extent(r)
            inside = frame.x0 <= b.x0 and b.x1 <= frame.x1 and frame.y0 <= b.y0 and b.y1 <= frame.y1
            free = (
                inside
                and not any(b.overlaps(q) for q in placed)
                and not np.any(
                    (pts[:, 0] >= b.x0 - pad)
                    & (pts[:, 0] <= b.x1 + pad)
                    & (pts[:, 1] >= b.y0 - pad)
                    & (pts[:, 1] <= b.y1 + pad)
                )
            )
            if free or i == len(_OFFSETS) - 1:
                if not free:
                    a.remove()
                    a = ax.annotate(lab, (x, y), xytext=_OFFSETS[0], textcoords="offset points", **text)
                    b = a.get_window_extent(r)
                ann = a
                placed.append(b)
                break
            a.remove()
        out.append(ann)
    return out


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
