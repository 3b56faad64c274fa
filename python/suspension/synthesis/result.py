"""``MasterDesign``: a designed master gain with its certificate, its verification and its spec."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import analysis as an
from ..files import check_output_file, write_text
from ..serialize import checksum, to_jsonable
from .scaling import Scaling

__all__ = ["MasterDesign", "FORMAT", "FORMAT_VERSION", "design_to_dict", "design_records", "save_design", "checksum"]

#: The design file's format name and version (``synthesis.designfile`` reads it).
FORMAT = "suspension-design"
FORMAT_VERSION = 1

_SPEC_SCALARS = ("delay", "zmax", "umax", "eps", "fmax")


@dataclass(frozen=True, eq=False)
class MasterDesign:
    """Result of :func:`design_master`.

    Attributes
    ----------
    K : numpy.ndarray
        Gain (5,), v = K x in m*sqrt(Pa) per state unit (seed eq. 30).
    gamma : float
        Certified (LMI methods) or verified swept (direct) H-infinity level from dxr/dt to z1 [1/s].
    variables, scaling : dict, Scaling or None
        LMI variables in the *scaled* coordinates of ``scaling`` (x = T x_s, v = su v_s, t = t0 t_s).
    vertices, delay : tuple, float
        The (ms, mu) pairs [kg] and the delay [s] designed for.
    method, solver, status : str
        How it was obtained.
    solve_time : float
        Wall time of the design [s].
    verification : VerificationReport or None
        The independent checks (``verify_design``).
    certificate : bool
        True for a Lyapunov-Krasovskii/LMI certificate, False for ``method="direct"``.
    spec : dict
        The specification (car, actuator, uncertainty, zmax, umax, eps, fmax, ...).
    lmi_margin, notes : float or None, str
        Worst eigenvalue of the rebuilt LMI blocks [-] (scaled; < 0 certifies; None before verification or
        for "direct"), and what the result does not prove.
    """

    K: np.ndarray
    gamma: float
    variables: dict[str, Any]
    vertices: tuple[tuple[float, float], ...]
    method: str
    solver: str
    status: str
    solve_time: float
    verification: an.VerificationReport | None
    certificate: bool
    delay: float
    spec: dict[str, Any] = field(default_factory=dict)
    scaling: Scaling | None = None
    lmi_margin: float | None = None
    notes: str = ""

    def summary(self) -> str:
        """One readable paragraph: method, gamma, K, solver, then the verification."""
        cert = (
            "LMI certificate"
            if self.certificate
            else "no Lyapunov certificate: direct search, verified by analysis only"
        )
        s = (
            f"method {self.method} ({cert}), "
            f"delay {self.delay * 1e3:.4g} ms, gamma {self.gamma:.5g}, K = {np.array2string(self.K, precision=5)}, "
            f"solver {self.solver} status {self.status}, {self.solve_time:.3g} s"
        )
        if self.verification is not None:
            s += "\n" + self.verification.summary()
        return s

    def plot(self, ax: Any = None, delay: float | None = None) -> Any:
        """Swept |G(jw)| [1/s] from dxr/dt to z1 of the delayed loop at each vertex, against gamma.

        Parameters
        ----------
        ax, delay : optional
            Where to draw (default: a new figure) and the delay [s] of the loop drawn (default: the design's).

        Returns
        -------
        matplotlib.figure.Figure
            The figure drawn on (a new one when ``ax`` is None); its first axes holds the curves.
        """
        from ..plotting import pyplot

        plt = pyplot()
        ax = ax or plt.subplots(figsize=(7, 4.5))[1]
        tau = self.delay if delay is None else delay
        w = np.logspace(-1, 4, 800)
        car, act = self.spec["car"], self.spec["actuator"]
        for ms, mu in self.vertices:
            m = an.linear_model(car, act, ms, mu)
            ax.loglog(w, an.closed_loop_response(m, self.K, tau, w), label=f"ms={ms:g}, mu={mu:g}")
        kind = "certificate" if self.certificate else "not a certificate"
        ax.axhline(self.gamma, ls="--", color="k", label=f"γ = {self.gamma:.4g} ({kind})")
        ax.set_xlabel("ω [rad/s]")
        ax.set_ylabel("|z1 / ẋr| [1/s]")
        ax.set_title(f"method {self.method}, delay {tau * 1e3:g} ms: body acceleration per road velocity", fontsize=9)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        return ax.figure

    def save(self, path: Any) -> None:
        """Write the design to a JSON design file (read back by :func:`suspension.load_design`).

        The file holds the gain, the method, the delay, the spec, the certified gamma,
        the verification figures, the package version and a checksum of all of it.

        Parameters
        ----------
        path : str or os.PathLike
            The file (written whole or not at all).
        """
        save_design(self, path)

    def controller(self, sensors: Any = None, rate: float | None = None, **filter_options: Any) -> Any:
        """The compiled observer-based controller of this gain for a test rig or a simulation.

        Parameters
        ----------
        sensors : Sensors or sequence of str, optional
            The sensor set (default ``Sensors()``: deflection, body and wheel acceleration,
            load pressure with the default noise).
        rate : float, optional
            Controller rate [Hz]; replaces the sensors' own (default 1 kHz).
        **filter_options
            ``car``, ``actuator``, ``road``, ``q_scale``, ``r_scale``, ``input_noise`` of
            :meth:`suspension.RigController.from_design` (the filter's nominal plant and weights).

        Returns
        -------
        suspension.RigController
            ``step(y) -> u``, ``reset()``, ``save(path)``; at this design's delay.

        Raises
        ------
        ValueError
            For an unknown sensor, a rate whose period is not a whole divisor of the delay,
            or a filter that cannot be designed (zero noise, undetectable state).
        """
        from dataclasses import replace

        from ..rig import RigController
        from ..sensors import Sensors

        s = Sensors() if sensors is None else sensors if isinstance(sensors, Sensors) else Sensors(tuple(sensors))
        if rate is not None:
            s = replace(s, rate=rate)
        return RigController.from_design(self, s, self.delay, **filter_options)

    def warn_if_delay_differs(self, delay: float) -> None:
        """Warn in one line when the design is used at a delay other than the one it was verified for.

        Parameters
        ----------
        delay : float
            The delay it is about to run at [s].
        """
        if abs(float(delay) - self.delay) <= 1e-12:
            return
        margin = None if self.verification is None else self.verification.delay_margin
        tail = "" if margin is None else f"; its delay margin is {margin * 1e3:.3g} ms"
        if margin is not None and delay >= margin:
            tail += ", so the loop is unstable at this delay"
        warnings.warn(
            f"design verified for {self.delay * 1e3:g} ms is used at {float(delay) * 1e3:g} ms{tail}", stacklevel=2
        )


def design_to_dict(d: MasterDesign) -> dict[str, Any]:
    """The content of a design file (plain JSON data, without the envelope).

    Parameters
    ----------
    d : MasterDesign
        The design.

    Returns
    -------
    dict
    """
    spec = d.spec or {}
    sp: dict[str, Any] = {k: spec.get(k) for k in _SPEC_SCALARS}
    for k in ("car", "actuator", "uncertainty"):
        obj = spec.get(k)
        sp[k] = None if obj is None else {f: getattr(obj, f) for f in obj.__dataclass_fields__}
    sp["goals"] = spec.get("goals")
    sp["records"] = design_records(spec)
    return to_jsonable(
        {
            "method": d.method,
            "delay": d.delay,
            "K": d.K,
            "gamma": d.gamma,
            "certificate": d.certificate,
            "status": d.status,
            "solver": d.solver,
            "notes": d.notes,
            "vertices": [list(v) for v in d.vertices],
            "spec": sp,
            "verification": None if d.verification is None else d.verification.as_dict(),
        }
    )


def design_records(spec: dict[str, Any]) -> dict[str, Any]:
    """What a design file keeps of the certificate and the tuning: their reports as plain data.

    Parameters
    ----------
    spec : dict
        A design's spec: ``"certify"`` (a ``Certificate``) and ``"tuning"`` (a ``TuningReport``)
        of a tuned design, or ``"records"`` of a loaded one.

    Returns
    -------
    dict
        ``"certify"``, ``"peak_certify"`` (the peak bounds' own certificate, when the first is
        the H-infinity level alone) and ``"tuning"`` as dicts, where the design has them.
    """
    out = dict(spec.get("records") or {})
    for key in ("certify", "peak_certify", "tuning"):
        obj = spec.get(key)
        if obj is not None and hasattr(obj, "as_dict"):
            out[key] = obj.as_dict()
    return out


def save_design(d: MasterDesign, path: Any) -> None:
    """Write design ``d`` to ``path`` as a design file (atomically).

    Parameters
    ----------
    d : MasterDesign
        The design.
    path : str or os.PathLike
        The file; its directory is created if needed (as ``suspension design --out`` does).

    Raises
    ------
    OutputPathError
        If the file cannot be written there (a directory, an unwritable parent).
    """
    from .._version import __version__

    check_output_file(path, "design file")

    content = design_to_dict(d)
    envelope = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "package_version": __version__,
        "design": content,
        "sha256": checksum(content),
    }
    write_text(path, json.dumps(envelope, indent=1, allow_nan=False) + "\n", "design file")
