"""Independent verification of a master gain under input delay.

Everything here uses numpy/scipy only and takes a gain K, never the output
of an SDP solver, so it can check any design (docs/synthesis.md,
"Verification"); this package never imports ``suspension.synthesis``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import defaults
from ..errors import DesignVerificationError
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from .frequency import hinf_norm_dde, hinf_norm_rank1
from .margins import delay_margin
from .model import linear_model
from .roots import rightmost_root_and_modes

__all__ = ["VerificationReport", "verify"]


@dataclass(frozen=True)
class VerificationReport:
    """Numbers of the independent checks of one gain (docs/synthesis.md, 'Verification').

    ``passed`` is the conjunction of the checks.

    Attributes
    ----------
    delay : float
        The delay checked [s].
    gamma : float or None
        The level the swept norm was checked against [1/s]; None: not checked.
    points : tuple of (float, float)
        The checked (ms, mu) pairs [kg]: the vertices, then the grid points.
    roots : tuple of complex
        Rightmost root [1/s] per point.
    hinf : tuple of float
        Swept H-infinity norm from dxr/dt to z1 [1/s] per point (inf where unstable).
    peak_freq : tuple of float
        Frequency of each norm's peak [rad/s] (nan where unstable).
    delay_margin : float
        Smallest delay margin over the vertices [s].
    worst_root : float
        Largest real part of ``roots`` [1/s].
    max_hinf : float
        Largest of ``hinf`` [1/s].
    lmi_margin : float or None
        Worst (largest) eigenvalue of the LMI blocks rebuilt in numpy, in the scaled
        coordinates of the synthesis [-] (filled in by the synthesis; None here).
    failures : tuple of str
        One readable line per failed check.
    checks : dict of str to bool
        "stability", "hinf", "delay_margin", "lmi" (and "gain" from the synthesis): passed or not.
    """

    delay: float
    gamma: float | None
    points: tuple[tuple[float, float], ...]
    roots: tuple[complex, ...]
    hinf: tuple[float, ...]
    peak_freq: tuple[float, ...]
    delay_margin: float
    worst_root: float
    max_hinf: float
    lmi_margin: float | None = None
    failures: tuple[str, ...] = ()
    checks: dict[str, bool] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """True when every check passed."""
        return not self.failures

    @property
    def marginal(self) -> tuple[str, ...]:
        """Why a design passes only by little: its slowest mode decays slower than
        ``defaults.MARGINAL_DECAY`` [1/s], or its LMI certificate holds by less than
        ``defaults.MARGINAL_LMI``; empty when neither."""
        out = []
        if math.isfinite(self.worst_root) and self.worst_root > -defaults.MARGINAL_DECAY:
            out.append(
                f"rightmost root {self.worst_root:.3g} 1/s, slower than -{defaults.MARGINAL_DECAY:g} 1/s "
                f"(a time constant of {-1 / self.worst_root if self.worst_root < 0 else math.inf:.3g} s)"
            )
        if self.lmi_margin is not None and self.lmi_margin > -defaults.MARGINAL_LMI:
            out.append(f"LMI margin {self.lmi_margin:.3g}, within {defaults.MARGINAL_LMI:g} of infeasible")
        return tuple(out)

    def as_dict(self) -> dict[str, Any]:
        """The numbers as plain data (for JSON reports and design files)."""
        return {
            "passed": self.passed,
            "delay": self.delay,
            "gamma": self.gamma,
            "worst_root": self.worst_root,
            "max_hinf": self.max_hinf,
            "delay_margin": self.delay_margin,
            "lmi_margin": self.lmi_margin,
            "checks": dict(self.checks),
            "failures": list(self.failures),
            "marginal": list(self.marginal),
            "points": [list(p) for p in self.points],
            "roots": [[r.real, r.imag] for r in self.roots],
            "hinf": list(self.hinf),
        }

    def summary(self) -> str:
        """A readable report: one line of figures, then one line per failed check."""
        lines = [
            f"delay {self.delay * 1e3:.4g} ms: worst rightmost root {self.worst_root:.4g} 1/s, "
            f"max swept Hinf {self.max_hinf:.5g}"
            + (f" (gamma {self.gamma:.5g})" if self.gamma is not None else "")
            + f", delay margin {self.delay_margin * 1e3:.4g} ms"
            + (f", worst LMI margin {self.lmi_margin:.3g}" if self.lmi_margin is not None else "")
        ]
        lines += [f"FAIL: {f}" for f in self.failures]
        lines += [f"MARGINAL: {m}" for m in self.marginal]
        return "\n".join(lines)


def verify(
    K: npt.ArrayLike,
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    delay: float = defaults.DELAY,
    gamma: float | None = None,
    *,
    grid: int = 3,
    hinf_rtol: float = 1e-3,
    lmi_margin: float | None = None,
    raise_on_fail: bool = True,
) -> VerificationReport:
    """Check a gain: stability, swept H-infinity norm <= gamma and delay margin >= delay.

    Stability and the norm are checked at the four vertices and on a
    ``grid`` x ``grid`` mesh of the mass box (grid < 2: vertices only); the
    delay margin at the vertices.

    Parameters
    ----------
    K : array_like
        Master gain on x1..x5 [m*sqrt(Pa) per state unit].
    car : QuarterCar
        The nominal car.
    actuator : HydraulicActuator
        The actuator.
    uncertainty : Uncertainty
        The mass box [kg].
    delay : float
        Input delay tau [s].
    gamma : float, optional
        The claimed H-infinity level [1/s]; None: the norm is reported, not checked.
    grid : int
        Mesh size n (n x n) of the stability and norm checks [-].
    hinf_rtol : float
        Relative slack of the norm check: it passes if max norm <= gamma (1 + hinf_rtol) [-].
    lmi_margin : float, optional
        Worst eigenvalue of the caller's rebuilt LMI blocks [-]; the report fails if it is >= 0.
    raise_on_fail : bool
        Raise when a check fails (else return the failed report).

    Returns
    -------
    VerificationReport

    Raises
    ------
    DesignVerificationError
        If K is not finite (whatever ``raise_on_fail``), or if a check fails and
        ``raise_on_fail`` (the error's ``report`` is then the report).
    """
    K = np.asarray(K, float).ravel()
    if not np.all(np.isfinite(K)):
        raise DesignVerificationError(f"K has non-finite entries: {K}")
    pts = uncertainty.points(car, grid)
    roots, norms, freqs = [], [], []
    for ms, mu in pts:
        m = linear_model(car, actuator, ms, mu)
        A1 = m.loop(K)
        # the mode frequencies come from the rightmost root's converged collocation
        r, modes = rightmost_root_and_modes(m.A, A1, delay)
        roots.append(r)
        if r.real >= 0:
            h, wpk = math.inf, math.nan
        elif np.any(m.D1):
            h, wpk = hinf_norm_dde(
                m.A, A1, m.B1, m.C1, delay, m.D1 @ K.reshape(1, -1), check_stability=False, extra_freqs=[r.imag, *modes]
            )
        else:  # one input: Sherman-Morrison over the modal form (hinf_norm_dde's sweep, fewer operations)
            h, wpk = hinf_norm_rank1(m.A, m.B, K, m.B1, m.C1, delay, extra_freqs=[r.imag, *modes])
        norms.append(h)
        freqs.append(wpk)
    dm = delay_margin(car, actuator, K, uncertainty)
    worst = max(r.real for r in roots)
    hmax = max(norms)
    failures = []
    if worst >= 0:
        bad = [(p, r) for p, r in zip(pts, roots) if r.real >= 0]
        failures.append(
            "unstable at delay %.4g ms: " % (delay * 1e3)
            + ", ".join(f"(ms={p[0]:.6g}, mu={p[1]:.6g}) root {r.real:.5g}{r.imag:+.5g}j" for p, r in bad)
        )
    if gamma is not None and not (hmax <= gamma * (1 + hinf_rtol)):
        failures.append(f"swept Hinf norm {hmax:.6g} exceeds gamma {gamma:.6g}")
    if not (dm >= delay):
        failures.append(f"delay margin {dm * 1e3:.5g} ms < delay {delay * 1e3:.5g} ms")
    if lmi_margin is not None and not (lmi_margin < 0):
        failures.append(f"LMI blocks not negative definite: worst eigenvalue {lmi_margin:.3g} >= 0")
    rep = VerificationReport(
        delay=float(delay),
        gamma=None if gamma is None else float(gamma),
        points=tuple(pts),
        roots=tuple(roots),
        hinf=tuple(norms),
        peak_freq=tuple(freqs),
        delay_margin=float(dm),
        worst_root=float(worst),
        max_hinf=float(hmax),
        lmi_margin=lmi_margin,
        failures=tuple(failures),
        checks={
            "stability": worst < 0,
            "hinf": gamma is None or hmax <= gamma * (1 + hinf_rtol),
            "delay_margin": dm >= delay,
            "lmi": lmi_margin is None or lmi_margin < 0,
        },
    )
    if failures and raise_on_fail:
        raise DesignVerificationError("design failed verification:\n" + rep.summary(), rep)
    return rep
