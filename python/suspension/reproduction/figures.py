"""The reproduction's figures (PNG, matplotlib Agg): the seed's Fig. 2-8 and three more.

Each ``figN(rep, ax=None)`` draws from a :class:`suspension.reproduction.result.Reproduction`
on ``ax`` (an axes, or an array of axes of the right shape) or on a new figure,
and returns the figure (a ``matplotlib.figure.Figure``).  The shapes: 2 x 1 for
fig2, fig3, fig10 and fig11, 2 x 2 for fig4-fig6 and fig9, 1 x 2 for fig8, one axes
for fig7; fewer axes than that put every panel on the first.  :func:`write_all`
saves them all; :data:`FIGURES` maps a short name to (file name, function).
"""

from __future__ import annotations

import io
import math
import os

import numpy as np

from .. import analysis as an
from ..files import write_atomic
from ..plotting import pyplot

__all__ = ["FIGURES", "write_all"]

_T_MAX = 1.5  # [s] the bump is over in 0.125 s; the tails are flat after that
_COL = {"passive": "tab:gray", "closed valve": "tab:orange", "published K": "tab:red"}
_DESIGN_COLS = ["tab:blue", "tab:green", "tab:purple", "tab:brown"]
_VCOLS = ["tab:blue", "tab:orange", "tab:green", "tab:red"]


def _vlabel(rep, i: int) -> str:
    ms, mu = rep.vertices[i]
    return f"ms={ms:g}, mu={mu:g} kg ({ms - rep.car.ms:+g}/{mu - rep.car.mu:+g})"


def _axes(ax, nrows: int, ncols: int, figsize):
    plt = pyplot()
    if ax is None:
        fig, axs = plt.subplots(nrows, ncols, figsize=figsize, squeeze=False, sharex=True)
        return fig, axs.ravel()
    axs = np.atleast_1d(ax).ravel()
    if len(axs) < nrows * ncols:
        axs = np.array([axs[0]] * (nrows * ncols))
    return axs[0].figure, axs


def _window(r):
    k = r.t <= _T_MAX
    return r.t[k], k


def _design_color(rep, label: str) -> str:
    for j, de in enumerate(rep.designs):
        if de.label == label:
            return _DESIGN_COLS[j % len(_DESIGN_COLS)]
    return _COL.get(label, "k")


def _primary_label(rep) -> str | None:
    return rep.primary.label if rep.primary is not None else None


def _title(fig, text: str) -> None:
    fig.suptitle(text, fontsize=10)


def _nodesign(fig, axs):
    for a in axs:
        a.text(0.5, 0.5, "no certified design", ha="center", va="center", transform=a.transAxes)
    return fig


# ------------------------------------------------------------------ Fig. 2
def fig2(rep, ax=None):
    """Master output u_hat = K x (virtual flow, m*sqrt(Pa)) and the actual force S x5/eta at the 4 vertices."""
    fig, axs = _axes(ax, 2, 1, (8, 6))
    lab = _primary_label(rep)
    if lab is None:
        return _nodesign(fig, axs)
    for i in range(len(rep.vertices)):
        r = rep.runs[(lab, i)]
        t, k = _window(r)
        axs[0].plot(t, r.u_desired[k], color=_VCOLS[i], lw=1, label=_vlabel(rep, i))
        axs[1].plot(t, r.force[k], color=_VCOLS[i], lw=1, label=_vlabel(rep, i))
    um = rep.config["umax"]
    peak = max(float(np.nanmax(np.abs(rep.runs[(lab, i)].u_desired))) for i in range(len(rep.vertices)))
    if peak > um / 5:
        for s in (1, -1):
            axs[0].axhline(s * um, color="k", ls="--", lw=0.8, label="±umax (seed eq. 10)" if s > 0 else None)
    else:
        axs[0].text(
            0.02,
            0.05,
            f"max |û_d| = {peak:.3g} m·√Pa, far inside umax = {um:g} m·√Pa (line off scale)",
            transform=axs[0].transAxes,
            fontsize=8,
        )
    for s in (1, -1):
        axs[1].axhline(
            s * 1500.0, color="k", ls=":", lw=0.8, label="±1500 N (umax read as a force, erratum 13)" if s > 0 else None
        )
    axs[0].set_ylabel("master output û_d = K·x(t−τ)\n[m·√Pa] (virtual flow, not a force)", fontsize=8)
    axs[1].set_ylabel("actuator force S·x5/η [N]", fontsize=8)
    axs[1].set_xlabel("time [s]")
    for a in axs:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    _title(fig, f"Fig. 2 — 'desired force' at the four vertices: {lab}")
    return fig


# ------------------------------------------------------------------ Fig. 3
def fig3(rep, ax=None):
    """Desired (delayed u_hat) and tracked (x6 w0) master output at the (+195, +25) vertex."""
    fig, axs = _axes(ax, 2, 1, (8, 6))
    lab = _primary_label(rep)
    if lab is None:
        return _nodesign(fig, axs)
    i = len(rep.vertices) - 1  # (+, +)
    r = rep.runs[(lab, i)]
    t, k = _window(r)
    tracked = r.u_desired + r.error
    axs[0].plot(t, r.u_desired[k], color="tab:blue", lw=1.5, label="desired û_d = K·x(t−τ)")
    axs[0].plot(t, tracked[k], color="tab:orange", lw=1, ls="--", label="tracked x6·w0 (slave)")
    axs[0].set_ylabel("master output [m·√Pa]", fontsize=8)
    axs[1].plot(t, r.error[k], color="tab:red", lw=1, label="tracking error e = x6·w0 − û_d")
    axs[1].set_ylabel("error [m·√Pa]", fontsize=8)
    axs[1].set_xlabel("time [s]")
    for a in axs:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="upper right")
    _title(fig, f"Fig. 3 — desired and tracked output at {_vlabel(rep, i)}; {lab}")
    return fig


# ------------------------------------------------------------- Fig. 4-6
def _per_vertex(rep, ax, attr: str, ylabel: str, title: str, bounds=None, bound_label=None):
    fig, axs = _axes(ax, 2, 2, (11, 7))
    labels = [de.label for de in rep.designs] + ["passive", "closed valve"]
    for i in range(len(rep.vertices)):
        a = axs[i]
        for lab in labels:
            r = rep.runs.get((lab, i))
            if r is None:
                continue
            t, k = _window(r)
            y = getattr(r, attr)[k]
            a.plot(
                t,
                y,
                lw=1,
                color=_design_color(rep, lab),
                label=lab + (" (diverged)" if r.diverged else ""),
                ls="-" if lab not in _COL else "--",
            )
        if bounds is not None:
            for j, b in enumerate(bounds):
                a.axhline(b, color="k", ls=":", lw=0.9, label=bound_label if j == 0 else None)
        a.set_title(_vlabel(rep, i), fontsize=8)
        a.grid(True, alpha=0.3)
        a.set_ylabel(ylabel, fontsize=8)
        if i >= 2:
            a.set_xlabel("time [s]")
    axs[0].legend(fontsize=7, loc="upper right")
    _title(fig, title)
    return fig


def fig4(rep, ax=None):
    """Body acceleration at the four vertices: master-slave, passive, closed valve."""
    return _per_vertex(
        rep, ax, "body_acc", "body acceleration [m/s²]", "Fig. 4 — body acceleration, seed bump, four vertices"
    )


def fig5(rep, ax=None):
    """Suspension deflection x1 against +-zmax."""
    z = rep.config["zmax"]
    return _per_vertex(
        rep,
        ax,
        "deflection",
        "suspension deflection x1 [m]",
        "Fig. 5 — suspension deflection against ±zmax",
        bounds=(z, -z),
        bound_label=f"±zmax = {z:g} m",
    )


def fig6(rep, ax=None):
    """Dynamic / static tire-load ratio against +-1."""
    return _per_vertex(
        rep,
        ax,
        "tire_load_ratio",
        "kt·x2 / ((ms+mu)·g) [–]",
        "Fig. 6 — dynamic/static tire load ratio against ±1",
        bounds=(1.0, -1.0),
        bound_label="±1",
    )


# ------------------------------------------------------------------ Fig. 7
def fig7(rep, ax=None):
    """Valve displacement x6 at the four vertices against +-0.01 m."""
    fig, axs = _axes(ax, 1, 1, (8, 4))
    lab = _primary_label(rep)
    if lab is None:
        return _nodesign(fig, axs)
    a = axs[0]
    for i in range(len(rep.vertices)):
        r = rep.runs[(lab, i)]
        t, k = _window(r)
        a.plot(t, r.valve[k], color=_VCOLS[i], lw=1, label=_vlabel(rep, i))
    for s in (1, -1):
        a.axhline(0.01 * s, color="k", ls=":", lw=0.9, label="±0.01 m (seed Fig. 7)" if s > 0 else None)
    a.set_ylabel("valve displacement x6 [m]")
    a.set_xlabel("time [s]")
    a.grid(True, alpha=0.3)
    a.legend(fontsize=7, loc="upper right")
    _title(fig, f"Fig. 7 — servo-valve displacement; {lab}")
    return fig


# ------------------------------------------------------------------ Fig. 8
def fig8(rep, ax=None):
    """tau_hat at the four vertices (true tau = 1/30 s) and in the adaptation run."""
    fig, axs = _axes(ax, 1, 2, (12, 4))
    lab = _primary_label(rep)
    if lab is None:
        return _nodesign(fig, axs)
    for i in range(len(rep.vertices)):
        r = rep.runs[(lab, i)]
        axs[0].plot(r.t, r.tau_hat, color=_VCOLS[i], lw=1, label=_vlabel(rep, i))
    axs[0].axhline(1 / 30, color="k", ls=":", lw=0.9, label="nominal 1/30 s = true")
    axs[0].set_title("true valve time constant 1/30 s", fontsize=8)
    ad = rep.adaptation
    if ad is not None:
        tt = rep.config["true_valve_tau"]
        axs[1].plot(ad.t, ad.tau_hat, color="tab:blue", lw=1.2, label="τ̂ (starts at 1/30 s)")
        axs[1].axhline(tt, color="tab:red", ls="--", lw=0.9, label=f"true {tt:g} s")
        axs[1].axhline(1 / 30, color="k", ls=":", lw=0.9, label="nominal 1/30 s")
        axs[1].set_title(f"adaptation run: true time constant {tt:g} s, nominal masses", fontsize=8)
    for a in axs:
        a.set_ylabel("valve time-constant estimate τ̂ [s]", fontsize=8)
        a.set_xlabel("time [s]")
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best")
    _title(fig, f"Fig. 8 — estimate of the actuator time constant; {lab}")
    return fig


# ---------------------------------------------------------- frequency response
def fig9(rep, ax=None):
    """Body acceleration per road velocity: passive, closed valve and closed loop, at each vertex."""
    fig, axs = _axes(ax, 2, 2, (11, 7))
    w = np.logspace(-1, 3.3, rep.config["freq_points"])  # rad/s
    f = w / (2 * math.pi)
    for i, (ms, mu) in enumerate(rep.vertices):
        m = an.linear_model(rep.car, rep.actuator, ms, mu)
        a = axs[i]
        a.loglog(f, an.passive_response(m, w), color=_COL["passive"], ls="--", label="passive (4 states)")
        a.loglog(
            f,
            an.closed_loop_response(m, np.zeros(5), 0.0, w),
            color=_COL["closed valve"],
            ls="--",
            label="closed valve (v = 0)",
        )
        for de in rep.designs:
            a.loglog(
                f,
                an.closed_loop_response(m, de.K, de.run_delay, w),
                color=_design_color(rep, de.label),
                lw=1.2,
                label=f"closed loop, {de.method} K, τ = {de.run_delay * 1e3:.3g} ms",
            )
        a.set_title(_vlabel(rep, i), fontsize=8)
        a.grid(True, which="both", alpha=0.3)
        a.set_ylabel("|body acc / road velocity| [1/s]", fontsize=8)
        if i >= 2:
            a.set_xlabel("frequency [Hz]")
    axs[0].legend(fontsize=7, loc="lower left")
    _title(
        fig,
        "Frequency response of body acceleration to road velocity (linear model, delayed loop "
        "C1(jωI − A − BK·exp(−jωτ))⁻¹B1)",
    )
    return fig


def fig10(rep, ax=None):
    """Max-over-vertices swept Hinf norm and rightmost root against delay, our designs and the published K."""
    fig, axs = _axes(ax, 2, 1, (11, 7))
    sw = rep.delay_sweep
    d = np.asarray(sw["delays"]) * 1e3
    names = [de.name for de in rep.designs] + ["published K"]
    cols = {de.name: _DESIGN_COLS[j % len(_DESIGN_COLS)] for j, de in enumerate(rep.designs)}
    cols["published K"] = _COL["published K"]
    for nm in names:
        if nm not in sw:
            continue
        h = np.where(np.isfinite(sw[nm]["hinf"]), sw[nm]["hinf"], np.nan)
        pub = nm == "published K"
        lab = nm if pub else f"our K ({nm})"
        # the published K dashed, wide and underneath: a design with nearly its curve stays visible on top
        style = dict(ls="--", lw=3.0, alpha=0.55, zorder=1) if pub else dict(ls="-", lw=1.2, zorder=3)
        axs[0].semilogy(d, h, marker="o", ms=3, color=cols[nm], label=lab, **style)
        axs[1].plot(d, sw[nm]["rightmost_root"], marker="o", ms=3, color=cols[nm], label=lab, **style)
    for de in rep.designs:
        axs[0].semilogy(
            [de.design.delay * 1e3],
            [de.design.gamma],
            "*",
            ms=11,
            color=cols[de.name],
            label=f"certified γ of {de.name} at {de.design.delay * 1e3:.3g} ms",
        )
    # Certified gamma of each method re-solved at each delay (no curve where it finds no certificate).
    for j, (m, c) in enumerate(sorted(sw.get("certified_gamma", {}).items())):
        g = np.array([np.nan if v is None else v for v in c["gamma"]], float)
        axs[0].semilogy(
            np.asarray(c["delays"]) * 1e3,
            g,
            "s--",
            ms=4,
            lw=1.2,
            color=("k", "0.45")[j % 2],
            mfc="none",
            label=f"certified γ, method {m} re-solved per delay",
        )
    axs[0].axhline(7.6986, color="k", ls=":", lw=0.9, label="seed's γ_min = 7.6986")
    axs[1].axhline(0.0, color="k", lw=0.8)
    for a in axs:
        a.axvline(rep.config["delay"] * 1e3, color="k", ls="--", lw=0.8)
        a.grid(True, which="both", alpha=0.3)
        # beside the panel, not on it: the top panel's curves fill its whole height
        a.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    axs[0].set_ylabel("max over vertices of swept ‖z1/ẋr‖∞ [1/s]\n(gaps: unstable)", fontsize=8)
    axs[1].set_ylabel("max over vertices of Re(rightmost root) [1/s]", fontsize=8)
    axs[1].set_xlabel("input delay τ [ms] (dashed: spec delay)")
    _title(fig, "γ and rightmost root against the input delay")
    return fig


def fig11(rep, ax=None):
    """The published K under the spec delay: deflection and valve displacement until divergence."""
    fig, axs = _axes(ax, 2, 1, (8, 6))
    for i in range(len(rep.vertices)):
        r = rep.runs[("published K", i)]
        k = np.isfinite(r.valve) & (r.t <= _T_MAX)
        lab = _vlabel(rep, i) + (f" — diverged at {r.diverged_at:.3g} s" if r.diverged else "")
        axs[0].plot(r.t[k], r.deflection[k], color=_VCOLS[i], lw=1, label=lab)
        axs[1].plot(r.t[k], r.valve[k], color=_VCOLS[i], lw=1, label=lab)
    axs[0].set_ylabel("suspension deflection x1 [m]", fontsize=8)
    axs[1].set_yscale("symlog", linthresh=0.01)
    axs[1].axhline(0.01, color="k", ls=":", lw=0.9, label="±0.01 m")
    axs[1].axhline(-0.01, color="k", ls=":", lw=0.9)
    axs[1].set_ylabel("valve displacement x6 [m] (symlog)", fontsize=8)
    axs[1].set_xlabel("time [s]")
    for a in axs:
        a.grid(True, alpha=0.3)
        a.legend(fontsize=7, loc="best")
    _title(fig, f"Published K = [19.23 66.78 2.29 −4.85 −2.35], master-slave at τ = {rep.config['delay'] * 1e3:g} ms")
    return fig


def fig12(rep, ax=None):
    """The ride trade-off: the comfort design, its family, the passive dampers and the LMI design (None if skipped)."""
    t = (rep.ride or {}).get("tradeoff")
    if t is None:
        return None
    if ax is not None:
        raise ValueError("the trade-off figure draws its own two panels: call it without ax")
    fig = t.plot()
    fig.suptitle(
        f"This run: nonlinear Monte Carlo, {t.road.runs} runs of {t.road.t_end:g} s over the mass box, "
        f"ISO {t.road.road_class} at {t.road.speed:g} m/s (shipped designs, verified again)",
        fontsize=9,
    )
    return fig


FIGURES = {
    "fig2": ("fig2_desired_force.png", fig2),
    "fig3": ("fig3_tracking.png", fig3),
    "fig4": ("fig4_body_acceleration.png", fig4),
    "fig5": ("fig5_deflection.png", fig5),
    "fig6": ("fig6_tire_load.png", fig6),
    "fig7": ("fig7_valve.png", fig7),
    "fig8": ("fig8_tau_hat.png", fig8),
    "freq": ("fig9_frequency_response.png", fig9),
    "delay": ("fig10_gamma_vs_delay.png", fig10),
    "published": ("fig11_published_k.png", fig11),
    "tradeoff": ("fig12_ride_tradeoff.png", fig12),
}


def _use_agg() -> None:
    import matplotlib

    if "inline" not in matplotlib.get_backend().lower():
        matplotlib.use("Agg")


def save_figure(rep, key: str, out_dir: str, dpi: int = 110) -> str | None:
    """Draw one figure of :data:`FIGURES` and write it as PNG (atomically) to ``out_dir``.

    Parameters
    ----------
    rep : Reproduction
        What the reproduction computed.
    key : str
        A key of :data:`FIGURES`.
    out_dir : str
        An existing directory.
    dpi : int
        Resolution of the PNG file [dots per inch].

    Returns
    -------
    str or None
        The path written (None: the figure has nothing to draw in this run, e.g. a skipped section).
    """
    _use_agg()
    plt = pyplot()
    fname, fn = FIGURES[key]
    fig = fn(rep)
    if fig is None:
        return None
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    data = buf.getvalue()
    p = os.path.join(out_dir, fname)
    write_atomic(p, lambda f: f.write(data), "figure")
    return p


def write_all(rep, out_dir: str, progress: bool = False, dpi: int = 110) -> list[str]:
    """Draw and save every figure of :data:`FIGURES` to ``out_dir``.

    Parameters
    ----------
    rep : Reproduction
        What the reproduction computed.
    out_dir : str
        An existing directory.
    progress : bool
        Show a tqdm bar.
    dpi : int
        Resolution of the PNG files [dots per inch].

    Returns
    -------
    list of str
        The paths written, in the order of :data:`FIGURES`.
    """
    from tqdm.auto import tqdm

    keys = tqdm(list(FIGURES), desc="figures", disable=not progress, leave=False)
    return [p for p in (save_figure(rep, key, out_dir, dpi) for key in keys) if p is not None]
