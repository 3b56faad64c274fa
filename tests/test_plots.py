"""One convention for ``.plot()``: every result of the package returns its ``matplotlib.figure.Figure``,
on a new figure and on given axes alike (issue 23). Reproduction.plot is checked figure by figure in
tests/test_reproduce.py (it needs the module's reproduction run)."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pytest

matplotlib = pytest.importorskip("matplotlib")
matplotlib.use("Agg")

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

import suspension as s
from suspension import montecarlo as mc

#: Every class with a plot() method, and where its test is.
COVERED = {
    "suspension.simulation.SimResult": "test_simresult_plot_is_a_figure",
    "suspension.synthesis.result.MasterDesign": "test_master_design_plot_is_a_figure",
    "suspension.montecarlo.results.MonteCarloResult": "test_monte_carlo_plot_is_a_figure",
    "suspension.tuning.family.Tradeoff": "test_tradeoff_plot_is_a_figure",
    "suspension.reproduction.result.Reproduction": "tests/test_reproduce.py::test_every_figure_through_plot",
}


def _classes_with_plot() -> set[str]:
    found = set()
    for info in pkgutil.walk_packages(s.__path__, "suspension."):
        if info.name == "suspension._core" or info.name.endswith("__main__"):
            continue
        mod = importlib.import_module(info.name)
        for name, obj in vars(mod).items():
            if inspect.isclass(obj) and obj.__module__ == mod.__name__ and "plot" in vars(obj):
                found.add(f"{obj.__module__}.{name}")
    return found


def test_every_plot_method_is_covered():
    """A new result class with plot() must join the convention (and this list)."""
    assert _classes_with_plot() == set(COVERED)


def _check(fig, n_axes_min: int = 1) -> None:
    assert isinstance(fig, Figure), f"plot() returned {type(fig).__name__}, not a Figure"
    assert len(fig.axes) >= n_axes_min
    assert any(a.has_data() for a in fig.axes), "the figure is empty"
    plt.close(fig)


def test_simresult_plot_is_a_figure():
    r = s.simulate(controller=s.Passive(), road=s.roads.bump(), t_end=0.2)
    fig = r.plot()
    assert isinstance(fig, Figure) and len(fig.axes) == 6  # one panel per default quantity
    _check(fig, 6)
    _check(r.plot(quantities=("body_acc",)), 1)
    # on given axes: the figure of those axes, drawn on them
    fig2, axes = plt.subplots(2, 1)
    out = r.plot(ax=axes, quantities=("body_acc", "deflection"))
    assert out is fig2 and all(a.has_data() for a in axes)
    plt.close(fig2)
    fig3, ax = plt.subplots()
    assert r.plot(ax=ax, quantities=("body_acc", "deflection")) is fig3 and len(ax.get_lines()) == 2
    plt.close(fig3)


def test_master_design_plot_is_a_figure():
    d = s.synthesis.comfort_design()
    fig = d.plot()
    assert len(fig.axes[0].get_lines()) >= 4  # one curve per vertex and gamma
    _check(fig)
    fig2, ax = plt.subplots()
    assert d.plot(ax=ax) is fig2 and ax.has_data()
    plt.close(fig2)


def test_monte_carlo_plot_is_a_figure():
    r = mc.monte_carlo(s.Passive(), 8, t_end=0.3, progress=False)
    _check(r.plot(), 4)


def test_tradeoff_plot_is_a_figure():
    t = s.load_tradeoff(s.synthesis.TRADEOFF_FILE, verify=False)
    _check(t.plot(), 2)


def _boxes(fig, ax):
    """The renderer's boxes of the axes' texts, and its lines' data points in display coordinates."""
    import numpy as np

    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    pts = np.vstack([ax.transData.transform(ln.get_xydata()) for ln in ax.lines])
    return [(t.get_text(), t.get_window_extent(r)) for t in ax.texts], pts, ax.get_window_extent(r)


def test_the_tradeoff_damper_labels_clear_each_other_and_the_markers():
    # issue 23, fig12: the damper labels overlapped each other and the markers, with no units
    fam = s.load_tradeoff(s.synthesis.TRADEOFF_FILE)
    fig = fam.plot()
    for ax in fig.axes:
        texts, pts, frame = _boxes(fig, ax)
        assert len(texts) == len(fam.passive) and all(t.endswith(" N s/m") for t, _ in texts)
        for i, (a, ba) in enumerate(texts):
            assert frame.contains(ba.x0, ba.y0) and frame.contains(ba.x1, ba.y1), a
            assert not any(ba.overlaps(bb) for _, bb in texts[i + 1 :]), a
            inside = [(x, y) for x, y in pts if ba.x0 - 2 <= x <= ba.x1 + 2 and ba.y0 - 2 <= y <= ba.y1 + 2]
            assert not inside, (a, inside)
    plt.close(fig)
