"""The trade-off family: tuned designs from comfort-first to road-holding-first, each checked in the nonlinear loop.

:func:`tradeoff` sweeps one bound of the comfort problem (by default the 3 sigma tire load on
the comfort road, as a fraction of the static load) and tunes one design per value, each
warm-started from the previous one. Every member is certified and verified by :func:`tune`,
run through the nonlinear checks, and placed on the axes comfort (median Wk RMS of a Monte
Carlo over the mass box) against deflection and against tire load (their p99), beside the
passive family (cs from 500 to 4000 N s/m) and the LMI designs on the same runs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import defaults
from ..errors import InfeasibleDesignError, SuspensionError
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from ..synthesis import METHODS, MasterDesign, design_master
from ..synthesis.result import design_records
from ..threads import blas_threads
from .checks import CheckResult, CheckRunner, road_numbers
from .goals import Check, Comfort, Constraint, RoadCheck
from .presets import default_checks, default_goals
from .tuner import check_goals, check_starts, check_tune_args, lmi_starts, tune

__all__ = ["SWEEPS", "PASSIVE_CS", "TIRE_RATIOS", "FamilyMember", "Tradeoff", "tradeoff", "sweep_goals"]

#: The bounds :func:`tradeoff` can sweep: the 3 sigma tire load on the comfort road over the static
#: load [-], or the 3 sigma deflection there [m].
SWEEPS = ("tire_load", "deflection")
#: The passive dampers of the comparison [N s/m].
PASSIVE_CS = (500.0, 750.0, 1095.0, 1500.0, 2000.0, 2500.0, 3000.0, 4000.0)
#: The default swept values (tire load over static load) [-], from comfort-first to road-holding-first.
TIRE_RATIOS = (0.24, 0.23, 0.22, 0.215, 0.21, 0.205, 0.2, 0.19)


def sweep_goals(sweep: str, value: float, **kwargs: Any) -> tuple[Comfort, list[Constraint]]:
    """The goals of one family member: :func:`~.presets.default_goals` with one bound set, the bump-comfort bound off.

    The bump's safety bounds (peak pressure, deflection, tire load) stay: every member is safe on
    the bump; only its comfort there is traded.

    Parameters
    ----------
    sweep : {"tire_load", "deflection"}
        The swept bound.
    value : float
        3 sigma tire load over the static load [-], or 3 sigma deflection [m].
    **kwargs
        To :func:`~.presets.default_goals`.

    Returns
    -------
    objective : Comfort
    constraints : list

    Raises
    ------
    ValueError
        For an unknown sweep.
    """
    if sweep == "tire_load":
        return default_goals(tire_ratio=value, bump_ratio=None, **kwargs)
    if sweep == "deflection":
        return default_goals(deflection=value, bump_ratio=None, **kwargs)
    raise ValueError(f"sweep must be one of {SWEEPS}, got {sweep!r}")


@dataclass(frozen=True, eq=False)
class FamilyMember:
    """One point of the trade-off: a design (or why there is none) and its nonlinear figures.

    Attributes
    ----------
    value : float
        The swept bound's value (tire load over static load [-], or deflection [m]).
    design : MasterDesign or None
        The tuned design (None when the goals could not be met).
    error : str
        Why there is no design ("" when there is one).
    checks : tuple of CheckResult
        The nonlinear checks of the design.
    point : dict
        On the evaluation road: "wk_median" [m/s^2], "deflection_p99" [-] (over zmax),
        "tire_p99" [-], "diverged" (runs) and the rest of ``checks.road_numbers``.
    """

    value: float
    design: MasterDesign | None
    error: str = ""
    checks: tuple[CheckResult, ...] = ()
    point: dict[str, Any] = field(default_factory=dict)

    @property
    def failures(self) -> tuple[str, ...]:
        """Why the member failed, one line per failed check ("C 20 m/s: 6 runs worse than passive"); () if it passed.

        A member with no design fails with its ``error``.
        """
        if self.design is None:
            return (f"no design: {self.error or 'the goals could not be met'}",)
        return tuple(f"{_short(c.name)}: {'; '.join(c.failures) or 'failed'}" for c in self.checks if not c.passed)

    @property
    def passed(self) -> bool:
        """True if the member has a design and every nonlinear check of it passed."""
        return not self.failures

    def as_dict(self) -> dict[str, Any]:
        """The member as plain data (JSON)."""
        d = self.design
        out: dict[str, Any] = {
            "value": self.value,
            "error": self.error,
            "point": dict(self.point),
            "passed": self.passed,
            "failures": list(self.failures),
        }
        if d is not None:
            rec = design_records(d.spec)
            out.update(
                K=[float(v) for v in d.K],
                gamma=d.gamma,
                certificate=d.certificate,
                notes=d.notes,
                status=d.status,
                objective=rec.get("tuning", {}).get("objective"),
                seconds=rec.get("tuning", {}).get("seconds"),
                certify=rec.get("certify"),
                peak_certify=rec.get("peak_certify"),
                verification=None if d.verification is None else d.verification.as_dict(),
                checks=[c.as_dict() for c in self.checks],
            )
        return out


def _short(check_name: str) -> str:
    """ "ISO 8608 C at 20 m/s, 200 runs of 10 s (nonlinear)" -> "ISO 8608 C at 20 m/s"; "bump: ..." -> "bump"."""
    return check_name.split(",")[0].split(":")[0].strip()


@dataclass(frozen=True, eq=False)
class Tradeoff:
    """The result of :func:`tradeoff`.

    Attributes
    ----------
    sweep : str
        The swept bound (:data:`SWEEPS`).
    members : tuple of FamilyMember
        From comfort-first to road-holding-first.
    passive : tuple of dict
        Per damper: "cs" [N s/m] and its point (as ``FamilyMember.point``).
    lmi : tuple of dict
        Per LMI design: "method", "K", "gamma" [1/s] and its point.
    road : RoadCheck
        The evaluation road of the points.
    comfort : FamilyMember or None
        The comfort design (:func:`~.presets.default_goals`, with the bump-comfort bound) that
        warm-starts the family, with its point.
    seconds : float
        Wall time of the whole call [s].
    design_seconds : float
        The tuner's share (search, checks, certificates and verifications of the members) [s].
    """

    sweep: str
    members: tuple[FamilyMember, ...]
    passive: tuple[dict[str, Any], ...]
    lmi: tuple[dict[str, Any], ...]
    road: RoadCheck
    comfort: FamilyMember | None
    seconds: float
    design_seconds: float

    def as_dict(self) -> dict[str, Any]:
        """Everything as plain data (JSON)."""
        return {
            "sweep": self.sweep,
            "road": {
                "road_class": self.road.road_class,
                "speed": self.road.speed,
                "runs": self.road.runs,
                "t_end": self.road.t_end,
                "seed": self.road.seed,
            },
            "comfort": None if self.comfort is None else self.comfort.as_dict(),
            "members": [m.as_dict() for m in self.members],
            "passive": [dict(p) for p in self.passive],
            "lmi": [dict(p) for p in self.lmi],
            "seconds": self.seconds,
            "design_seconds": self.design_seconds,
        }

    def plot(self) -> Any:
        """Comfort against deflection and against tire load: the family, the passive cars, the LMI designs.

        Returns
        -------
        matplotlib.figure.Figure
            Two panels: median Wk RMS [m/s^2] against the p99 of the per-run maximum
            deflection over zmax, and against the p99 of the maximum tire-load ratio.
        """
        from ..plotting import label_points, pyplot

        plt = pyplot()
        fig, axes = plt.subplots(1, 2, figsize=(11, 4.3), sharey=True)
        fam = [m.point for m in self.members if m.point]
        for ax, key, lab in zip(axes, ("deflection_p99", "tire_p99"), ("deflection / zmax", "tire-load ratio")):
            if fam:
                ax.plot(
                    [p[key] for p in fam], [p["wk_median"] for p in fam], "o-", label=f"tuned family ({self.sweep})"
                )
            ax.plot(
                [p[key] for p in self.passive],
                [p["wk_median"] for p in self.passive],
                "s--",
                color="gray",
                label="passive, cs 500-4000 N s/m",
            )
            if self.comfort is not None and self.comfort.point:
                q = self.comfort.point
                ax.plot(q[key], q["wk_median"], "*", ms=12, color="C2", label="comfort design (bump <= 0.9 x passive)")
            for j, p in enumerate(self.lmi):
                ax.plot(p[key], p["wk_median"], "^", color=f"C{3 + j}", label=f"{p['method']} LMI (γ {p['gamma']:.4g})")
            ax.set_xlabel(f"p99 of the per-run max {lab} [-]")
            ax.grid(True, alpha=0.3)
        axes[0].set_ylabel(f"median Wk RMS [m/s²], ISO {self.road.road_class} {self.road.speed:g} m/s")
        axes[0].legend(fontsize=7)
        fig.suptitle(f"nonlinear Monte Carlo, {self.road.runs} runs of {self.road.t_end:g} s over the mass box")
        fig.tight_layout()
        for ax, key in zip(axes, ("deflection_p99", "tire_p99")):
            # each passive damper's cs [N s/m] beside its marker, clear of the other labels and markers
            pts = [(p[key], p["wk_median"]) for p in self.passive]
            label_points(ax, pts, [f"{p['cs']:g} N s/m" for p in self.passive], fontsize=7, color="gray")
        return fig


def _point(res: CheckResult | None) -> dict[str, Any]:
    return {} if res is None else dict(res.numbers)


def _members(values, sweep, make, base_starts, checks, road, runner, warm, verbose, kw, first, out) -> None:
    prev: np.ndarray | None = first
    for v in values:
        obj, cons = make(float(v)) if make is not None else sweep_goals(sweep, float(v))
        starts = dict(base_starts) if (prev is None or not warm) else {"previous": prev, **base_starts}
        try:
            d = tune(obj, cons, starts=starts, checks=checks, require_checks=False, **kw)
        except (ValueError, SuspensionError) as e:
            out.append(FamilyMember(float(v), None, str(e).splitlines()[0]))
            if verbose:
                print(f"{sweep} {v:g}: {out[-1].error}")
            continue
        prev = d.K
        res = runner.road(d.K, road)
        out.append(FamilyMember(float(v), d, "", d.spec["tuning"].checks, _point(res)))
        if verbose:
            print(f"{sweep} {v:g}: objective {d.spec['tuning'].objective:.4f}, {res.numbers}")


def tradeoff(
    values: Sequence[float] = TIRE_RATIOS,
    *,
    sweep: str = "tire_load",
    make: Callable[[float], tuple[Comfort, list[Constraint]]] | None = None,
    starts: Any = None,
    comfort: MasterDesign | bool = True,
    checks: Sequence[Check] | None = None,
    road: RoadCheck | None = None,
    passive_cs: Sequence[float] = PASSIVE_CS,
    lmi_methods: Sequence[str] = ("wirtinger",),
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    delay: float = defaults.DELAY,
    warm: bool = True,
    threads: int = 1,
    verbose: bool = False,
    **tune_kwargs: Any,
) -> Tradeoff:
    """A family of tuned designs, one per value of a swept bound, each checked in the nonlinear Monte Carlo.

    Parameters
    ----------
    values : sequence of float
        The swept bound's values, comfort-first first: 3 sigma tire load over static load [-]
        (default 0.24 ... 0.19) or 3 sigma deflection [m].
    sweep : {"tire_load", "deflection"}
        Which bound (:func:`sweep_goals`).
    make : callable, optional
        value -> (Comfort, constraints), instead of ``sweep``'s goals.
    starts : optional
        Starts of every member (default: the LMI design); with ``warm`` each member also starts
        from the previous member's K (the first: the comfort design's).
    comfort : MasterDesign or bool
        The comfort design that warm-starts the family; True (default): tune it here with
        :func:`~.presets.default_goals` and :func:`~.presets.default_checks`; False: none.
    checks : sequence of BumpCheck, RoadCheck, optional
        The members' nonlinear checks (default :func:`~.presets.default_checks` without the bump's
        comfort criterion, which road-holding designs trade away); a member that fails them is
        kept, with its failures.
    road : RoadCheck, optional
        The Monte Carlo of the plotted points (default: the comfort road, ISO C at 20 m/s, 200 runs of 10 s).
    passive_cs : sequence of float
        Passive dampers on the same axes [N s/m].
    lmi_methods : sequence of str
        LMI designs on the same axes (``design_master`` methods).
    car, actuator, uncertainty, delay
        The model, the mass box [kg] and the delay [s].
    warm : bool
        Warm starts from the previous member.
    threads : int
        Core threads of the Monte Carlo runs [-].
    verbose : bool
        One line per member on stdout.
    **tune_kwargs
        To :func:`~.tuner.tune` (``perturb`` defaults to 0 here).

    Returns
    -------
    Tradeoff

    Raises
    ------
    ValueError
        For an unknown sweep, no values, or any other bad argument (naming it and the allowed
        range, as :func:`~.tuner.check_tune_args`), before any work.
    KeyboardInterrupt
        On Ctrl-C, saying how many members were tuned (none is kept).
    """
    t0 = time.perf_counter()
    values = _check_args(values, sweep, make, comfort, road, passive_cs, lmi_methods, warm, checks)
    kw = dict(car=car, actuator=actuator, uncertainty=uncertainty, delay=delay, threads=threads, **tune_kwargs)
    try:
        check_tune_args(**kw, verbose=verbose)
    except TypeError as e:  # an argument tune does not have
        raise ValueError(f"tradeoff: {e}".replace("check_tune_args()", "tune")) from None
    check_starts(starts)
    road = road or RoadCheck("C", 20.0)
    checks = default_checks(bump_ratio=None) if checks is None else list(checks)
    check_goals(Comfort(), [], checks)
    runner = CheckRunner(car, actuator, uncertainty, delay, threads)
    members: list[FamilyMember] = []
    try:
        with blas_threads(1):  # tiny matrices: threaded BLAS only contends (the LMI designs and their verification)
            base = lmi_starts(car, actuator, uncertainty, delay) if starts is None else starts
            c_member = _comfort_member(comfort, base, runner, road, kw)
            kw.setdefault("perturb", 0)
            first = None if c_member is None or c_member.design is None else c_member.design.K
            _members(values, sweep, make, base, checks, road, runner, warm, verbose, kw, first, members)
            t_design = time.perf_counter() - t0
            passive = tuple(_passive_point(runner, cs, road) for cs in passive_cs)
            lmi = tuple(p for p in (_lmi_point(runner, m, road) for m in lmi_methods) if p)
    except KeyboardInterrupt:  # not the Monte Carlo's "0 of 1 chunks finished"
        raise KeyboardInterrupt(
            f"tradeoff stopped after {len(members)} of its {len(values)} members were tuned (nothing is kept)"
        ) from None
    return Tradeoff(sweep, tuple(members), passive, lmi, road, c_member, time.perf_counter() - t0, t_design)


def _positives(name: str, v: Any, unit: str) -> list[float]:
    if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or not len(v):
        raise ValueError(f"{name} must be a non-empty sequence of numbers > 0 [{unit}], got {v!r:.80}")
    out = []
    for i, x in enumerate(v):
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.integer, np.floating)):
            raise ValueError(f"{name}[{i}] must be a number > 0 [{unit}], got {x!r}")
        if not (math.isfinite(x) and x > 0):
            raise ValueError(f"{name}[{i}] must be finite and > 0 [{unit}], got {x!r}")
        out.append(float(x))
    return out


def _check_args(values, sweep, make, comfort, road, passive_cs, lmi_methods, warm, checks) -> list[float]:
    """:func:`tradeoff`'s own arguments checked before any work; the values as floats."""
    if make is None and sweep not in SWEEPS:
        raise ValueError(f"sweep must be one of {SWEEPS}, got {sweep!r}")
    if make is not None and not callable(make):
        raise ValueError(f"make must be None or a function value -> (Comfort, constraints), got {make!r:.80}")
    if isinstance(values, (str, bytes)) or not hasattr(values, "__len__") or not len(values):
        raise ValueError(f"tradeoff needs at least one value: values must be a non-empty sequence, got {values!r:.80}")
    vals = _positives("values", values, "-" if sweep == "tire_load" else "m") if make is None else list(values)
    if not isinstance(comfort, (bool, MasterDesign)):
        raise ValueError(f"comfort must be True, False or a MasterDesign, got {comfort!r:.80}")
    if road is not None and not isinstance(road, RoadCheck):
        raise ValueError(f"road must be None or a RoadCheck, got {road!r:.80}")
    if len(passive_cs):
        _positives("passive_cs", passive_cs, "N s/m")
    if isinstance(lmi_methods, str) or any(m not in METHODS for m in lmi_methods):
        raise ValueError(f"lmi_methods must be a sequence of design methods among {METHODS}, got {lmi_methods!r}")
    if not isinstance(warm, (bool, np.bool_)):
        raise ValueError(f"warm must be True or False, got {warm!r}")
    if checks is not None and (isinstance(checks, (str, bytes)) or not hasattr(checks, "__iter__")):
        raise ValueError(f"checks must be None or a sequence of BumpCheck, RoadCheck, got {checks!r:.80}")
    return vals


def _comfort_member(comfort: Any, base: Any, runner: CheckRunner, road: RoadCheck, kw: dict) -> FamilyMember | None:
    """The comfort design (tuned here when ``comfort`` is True) with its point on the evaluation road."""
    if comfort is False or comfort is None:
        return None
    checks = default_checks(runs=road.runs, t_end=road.t_end)
    d = tune(starts=base, checks=checks, require_checks=False, **kw) if comfort is True else comfort
    done = d.spec["tuning"].checks if "tuning" in d.spec else ()
    return FamilyMember(math.nan, d, "", done, dict(runner.road(d.K, road).numbers))


def _passive_point(runner: CheckRunner, cs: float, road: RoadCheck) -> dict[str, Any]:
    """A passive car with damper cs on the evaluation road, paired with the base car: its point."""
    own = CheckRunner(runner.car.replace(cs=float(cs)), runner.actuator, runner.uncertainty, 0.0, runner.threads)
    return {"cs": float(cs), **road_numbers(own.passive_road(road), runner.passive_road(road))}


def _lmi_point(runner: CheckRunner, method: str, road: RoadCheck) -> dict[str, Any] | None:
    """An LMI design at the delay on the evaluation road (None when the method has no certificate there)."""
    try:
        d = design_master(runner.car, runner.actuator, runner.uncertainty, delay=runner.delay, method=method)
    except InfeasibleDesignError:
        return None
    res = runner.road(d.K, road)
    return {"method": method, "K": [float(v) for v in d.K], "gamma": d.gamma, **res.numbers}
