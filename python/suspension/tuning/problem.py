"""The smooth tuning problem in epigraph form: min t s.t. J_k(K) <= t and every constraint, with gradients.

Variables z = [K / KSCALE, t]. Every constraint is a row g_i(z) >= 0 normalised by its bound
(1 - value / bound), one row per mass point (per vertex for bump bounds), so that SLSQP sees
numbers of order one. Where the loop is unstable the frequency-domain figures mean nothing,
so every row there is forced to at least -10 (1 + Re root): the line search backs off.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .. import analysis as an
from ..analysis import OUTPUTS, LoopFigures, LoopModel, rightmost_root_grad
from ..params import HydraulicActuator
from .goals import BumpBound, Comfort, Constraint, HinfBound, RMSBound, StabilityMargin, bound_values

__all__ = ["KSCALE", "FEASIBLE", "BudgetExhausted", "EpigraphProblem"]

#: The optimisation variable is K / KSCALE (entries of order one for the designs seen) [gain units].
KSCALE = np.array([100.0, 100.0, 10.0, 10.0, 1.0])
#: A point counts as feasible when no normalised row is below -FEASIBLE [-] (a bound exceeded by 0.01 %).
FEASIBLE = 1e-4


class BudgetExhausted(Exception):
    """Raised inside the optimiser's callbacks when a start has used its evaluation budget."""


class EpigraphProblem:
    """Values and gradients of the epigraph problem in z = [K / KSCALE, t]; caches the last point.

    Parameters
    ----------
    objective : Comfort
        The objective.
    constraints : sequence of RMSBound, HinfBound, StabilityMargin, BumpBound
        The smooth constraints.
    points, passive_points : list of LoopModel
        The mass grid, and the passive cars at the same masses.
    vertices, passive_vertices : list of LoopModel
        The four vertices (bump bounds), active and passive.
    actuator : HydraulicActuator
        Its Ps for the "supply" bounds.
    delay : float
        Input delay [s].
    panels, order : int
        The tuning quadrature rule [-] (adapted to the roots by :meth:`freeze_rules`).

    Attributes
    ----------
    roads : tuple of RoadSpectrum
        Every road the goals use (the objective's first).
    scale : numpy.ndarray
        (points,) passive Wk RMS [m/s^2] (relative objective) or ones.
    evals : int
        Figure evaluations so far [-].
    best : tuple or None
        (objective, K, figures) of the best feasible point seen.
    local_best : tuple or None
        The same since the caller last reset it to None (one start's best).
    least : tuple or None
        (largest violation [-], K) of the least-violating point seen (for the error message when
        nothing is feasible).
    budget : int or None
        Evaluation count at which the current start is stopped.
    """

    def __init__(
        self,
        objective: Comfort,
        constraints: Sequence[Constraint],
        points: list[LoopModel],
        passive_points: list[LoopModel],
        vertices: list[LoopModel],
        passive_vertices: list[LoopModel],
        actuator: HydraulicActuator,
        delay: float,
        panels: int = 24,
        order: int = 4,
    ) -> None:
        self.obj, self.cons, self.points, self.vertices = objective, list(constraints), points, vertices
        self.actuator, self.delay, self.panels, self.order = actuator, float(delay), panels, order
        roads = [objective.road] + [c.road for c in self.cons if isinstance(c, RMSBound)]
        self.roads = tuple(dict.fromkeys(roads))
        self.scale = np.ones(len(points))
        if objective.relative:
            pas = an.evaluate(np.zeros(5), passive_points, [objective.road], delay, grad=False, panels=16, order=6)
            self.scale = pas.get("wk_acc")
        self.bumps = list(dict.fromkeys(c.bump for c in self.cons if isinstance(c, BumpBound)))
        self.bump_ref = {
            b: an.bump_response(np.zeros(5), passive_vertices, delay, b, grad=False).peak for b in self.bumps
        }
        self.other_delays = sorted(
            {c.delay for c in self.cons if isinstance(c, StabilityMargin) and c.delay is not None}
        )
        self.budget: int | None = None
        self.rules: list | None = None
        self.evals = 0
        self.best: tuple[float, np.ndarray, LoopFigures] | None = None
        self.local_best: tuple[float, np.ndarray, LoopFigures] | None = None
        self.least: tuple[float, np.ndarray] | None = None
        self._key: bytes | None = None
        self._F: Any = None
        self._extra: dict = {}

    def freeze_rules(self, K: np.ndarray) -> None:
        """Adapt the quadrature rules to the roots at K and keep them until the next call (smooth figures).

        Parameters
        ----------
        K : numpy.ndarray
            The gain (5,) [m*sqrt(Pa) per state unit].
        """
        self.rules = an.plant_rules(K, self.points, self.delay, panels=self.panels, order=self.order)
        self._key = None

    def extras(self, K: np.ndarray, *, tuning: bool = True) -> dict:
        """The figures besides the RMS ones: the bump peaks per bump, the roots at the other delays.

        Parameters
        ----------
        K : numpy.ndarray
            The gain (5,) [m*sqrt(Pa) per state unit].
        tuning : bool
            The coarse bump record of the optimiser (2 ms, 1e-3 decay) instead of the fine one.

        Returns
        -------
        dict
            BumpInput -> BumpFigures; delay [s] -> (roots, d Re(root) / dK).
        """
        extra: dict[Any, Any] = {}
        kw: dict[str, Any] = dict(dt=2e-3, n_max=2**13, decay=1e-3) if tuning else {}
        for b in self.bumps:
            extra[b] = an.bump_response(K, self.vertices, self.delay, b, grad=True, **kw)
        for d in self.other_delays:
            r = [rightmost_root_grad(K, p, d) for p in self.points]
            extra[d] = (np.array([a for a, _ in r]), np.array([g for _, g in r]))
        return extra

    def objective_value(self, F: LoopFigures) -> float:
        """The worst (relative) Wk RMS over the points: [-] relative, else [m/s^2].

        Parameters
        ----------
        F : LoopFigures
            Figures on the problem's roads.

        Returns
        -------
        float
        """
        return float(np.max(F.get("wk_acc", self.obj.road) / self.scale))

    def figures(self, z: np.ndarray) -> tuple[LoopFigures, dict]:
        """The figures at z (cached); counts an evaluation and records the best feasible point.

        Parameters
        ----------
        z : numpy.ndarray
            [K / KSCALE, t].

        Returns
        -------
        figures : LoopFigures
        extras : dict
            As :meth:`extras`.

        Raises
        ------
        BudgetExhausted
            When the current start has used its budget.
        """
        key = z[:5].tobytes()
        if key != self._key:
            if self.budget is not None and self.evals >= self.budget:
                raise BudgetExhausted()
            K = z[:5] * KSCALE
            F = an.evaluate(K, self.points, self.roads, self.delay, grad=True, rules=self.rules)
            self._key, self._F, self._extra = key, F, self.extras(K)
            self.evals += 1
            g, _ = self.rows(z, with_t=False)
            J = self.objective_value(F)
            if self.least is None or -g.min() < self.least[0]:
                self.least = (float(-g.min()), K.copy())
            if g.min() >= -FEASIBLE:
                if self.best is None or J < self.best[0]:
                    self.best = (J, K.copy(), F)
                if self.local_best is None or J < self.local_best[0]:
                    self.local_best = (J, K.copy(), F)
        return self._F, self._extra

    def _bump_bound(self, c: BumpBound) -> np.ndarray:
        ref = self.bump_ref[c.bump][:, OUTPUTS.index(c.output)] if c.bound == "passive" else None
        return bound_values(c.bound, c.ratio, self.vertices, self.actuator, ref)

    def rows(self, z: np.ndarray, with_t: bool = True, F=None, extra=None) -> tuple[np.ndarray, np.ndarray]:
        """The normalised rows g(z) >= 0 and their Jacobian in z.

        Parameters
        ----------
        z : numpy.ndarray
            [K / KSCALE, t].
        with_t : bool
            Include the epigraph rows t - J_k >= 0 first.
        F, extra : optional
            Figures to use (default: those of the last :meth:`figures` call).

        Returns
        -------
        g : numpy.ndarray
            The rows [-].
        J : numpy.ndarray
            (rows, 6) their derivatives in z.
        """
        F, extra = (self._F, self._extra) if F is None else (F, extra)
        unstable = float(max(0.0, np.max(F.root.real)))
        pen = 10.0 * (1.0 + unstable) if unstable > 0 else 0.0
        vals, jacs = [], []

        def add(v: Any, dK: Any, dt: float = 0.0) -> None:
            v = np.atleast_1d(np.asarray(v, float))
            vals.append(np.minimum(v, -pen) if pen else v)
            Jm = np.zeros((v.size, 6))
            Jm[:, :5] = np.atleast_2d(dK) * KSCALE
            Jm[:, 5] = dt
            jacs.append(Jm)

        if with_t:
            o = self.obj
            add(z[5] - F.get("wk_acc", o.road) / self.scale, -F.grad("wk_acc", o.road) / self.scale[:, None], 1.0)
        for c in self.cons:
            add(*self.row(c, F, extra))
        return np.concatenate(vals), np.vstack(jacs)

    def row(self, c: Constraint, F: LoopFigures, extra: dict) -> tuple[np.ndarray, np.ndarray]:
        """One constraint's normalised rows (>= 0 when met) and their gradients in K.

        Parameters
        ----------
        c : RMSBound, HinfBound, StabilityMargin or BumpBound
            The constraint.
        F, extra
            The figures (:meth:`figures`).

        Returns
        -------
        g : numpy.ndarray
            (points,) or (vertices,) rows [-].
        dg : numpy.ndarray
            Their gradients in K.
        """
        if isinstance(c, RMSBound):
            b = c.bounds(self.points, self.actuator)
            return 1.0 - c.n_sigma * F.get(c.output, c.road) / b, -c.n_sigma * F.grad(c.output, c.road) / b[:, None]
        if isinstance(c, HinfBound):
            assert F.dhinf is not None
            return 1.0 - F.hinf / c.gamma, -F.dhinf / c.gamma
        if isinstance(c, BumpBound):
            B, j = extra[c.bump], OUTPUTS.index(c.output)
            b = self._bump_bound(c)
            return 1.0 - B.peak[:, j] / b, -B.dpeak[:, j] / b[:, None]
        if c.delay is None:
            assert F.droot is not None
            return -c.sigma - F.root.real, -F.droot
        r, dr = extra[c.delay]
        return -c.sigma - r.real, -dr

    def fun(self, z: np.ndarray) -> np.ndarray:
        """The rows at z (the optimiser's constraint function).

        Parameters
        ----------
        z : numpy.ndarray
            [K / KSCALE, t].

        Returns
        -------
        numpy.ndarray
        """
        self.figures(z)
        return self.rows(z)[0]

    def jac(self, z: np.ndarray) -> np.ndarray:
        """The rows' Jacobian at z.

        Parameters
        ----------
        z : numpy.ndarray
            [K / KSCALE, t].

        Returns
        -------
        numpy.ndarray
        """
        self.figures(z)
        return self.rows(z)[1]

    def slack(self, K: np.ndarray, fine: bool = True) -> tuple[LoopFigures, dict[str, np.ndarray], float]:
        """Each constraint's rows at K (with the fine, fully adaptive rule by default), and the objective.

        Parameters
        ----------
        K : numpy.ndarray
            The gain (5,) [m*sqrt(Pa) per state unit].
        fine : bool
            The reported rule (16 x 6, adaptive, with its error estimate) and the fine bump record.

        Returns
        -------
        figures : LoopFigures
        slack : dict of str to numpy.ndarray
            Constraint description -> its normalised rows (>= 0 when met) [-].
        objective : float
            The objective value.
        """
        kw: dict[str, Any] = dict(panels=16, order=6, error=True) if fine else dict(rules=self.rules)
        F = an.evaluate(K, self.points, self.roads, self.delay, grad=True, **kw)
        extra = self.extras(K, tuning=not fine)
        return F, {c.describe(): self.row(c, F, extra)[0] for c in self.cons}, self.objective_value(F)

    def violated(self, K: np.ndarray) -> list[str]:
        """The constraints not met at K, each with its worst normalised slack: for error messages.

        Parameters
        ----------
        K : numpy.ndarray
            The gain (5,) [m*sqrt(Pa) per state unit].

        Returns
        -------
        list of str
        """
        _F, slack, _J = self.slack(K, fine=False)
        return [f"{name} (worst normalised slack {g.min():.3g})" for name, g in slack.items() if g.min() < -FEASIBLE]
