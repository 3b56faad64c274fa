"""The seed's main linear structure (eq. 7/9/11) at given masses.

dx/dt = A x + B v(t - tau) + B1 w, z1 = C1 x, z2 = C2 x, with states
x1 = xs - xw, x2 = xw - xr, x3 = dxs/dt, x4 = dxw/dt, x5 = eta*P_L, virtual
input v = x6*w0 [m*sqrt(Pa)] and disturbance w = dxr/dt (docs/model.md M7-M9).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from .. import defaults
from ..params import HydraulicActuator, QuarterCar, Uncertainty

__all__ = ["CONTROL_INPUTS", "CONTROL_OUTPUTS", "LinearModel", "linear_model", "vertex_models"]

#: Input names of :meth:`LinearModel.to_control`: v = x6 w0 [m*sqrt(Pa)] and w = dxr/dt [m/s].
CONTROL_INPUTS = ("valve", "road_velocity")
#: Output names of :meth:`LinearModel.to_control`: z1 [m/s^2], then the z2 rows [-] (the last only with fmax).
CONTROL_OUTPUTS = ("body_acc", "deflection_ratio", "tire_load_ratio", "force_ratio")


@dataclass(frozen=True, eq=False)
class LinearModel:
    """The seed's main linear structure (eq. 9) at one pair of masses.

    dx/dt = A x + B v + B1 w,  z1 = C1 x (+ D1 v, D1 = 0 here),  z2 = C2 x, with
    x = [x1 m, x2 m, x3 m/s, x4 m/s, x5 = eta P_L (eta * Pa)], the virtual input
    v = x6 w0 [m*sqrt(Pa)] and w = dxr/dt [m/s] (docs/model.md M7-M9).

    Attributes
    ----------
    A : numpy.ndarray
        (5, 5) state matrix (M7); entry (i, j) in [unit of dx_i/dt per unit of x_j].
    B : numpy.ndarray
        (5, 1) input column [0, 0, 0, 0, eta sigma]: dx5/dt per unit of v.
    B1 : numpy.ndarray
        (5, 1) disturbance column [0, -1, 0, ct/mu, 0]: dx/dt per unit of w [m/s].
    C1 : numpy.ndarray
        (1, 5) row 3 of A: z1 = body acceleration [m/s^2] (M8).
    C2 : numpy.ndarray
        (2, 5) or (3, 5) peak rows, each z2 entry dimensionless [-] (M9): x1/zmax,
        kt x2/((ms+mu) g) and, when ``fmax`` was given, S x5/(eta fmax) (the actuator
        force over its bound).
    D1 : numpy.ndarray
        (1, 1) zero: v does not enter z1 directly (docs/model.md erratum 2).
    ms, mu : float
        The sprung and unsprung masses [kg] of this model.
    """

    A: np.ndarray
    B: np.ndarray
    B1: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D1: np.ndarray
    ms: float
    mu: float

    @property
    def n(self) -> int:
        """Number of states (5)."""
        return self.A.shape[0]

    def loop(self, K: npt.ArrayLike) -> np.ndarray:
        """The delayed term A1 = B K of the closed loop dx/dt = A x + A1 x(t - tau).

        Parameters
        ----------
        K : array_like
            Gain on x1..x5 [m*sqrt(Pa) per state unit], n entries.

        Returns
        -------
        numpy.ndarray
            (n, n) = B K; only its last row (dx5/dt) is non-zero.

        Raises
        ------
        ValueError
            If K does not have n entries.
        """
        k = np.asarray(K, dtype=float).reshape(1, -1)
        if k.shape[1] != self.n:
            raise ValueError(f"K must have {self.n} entries, got shape {np.shape(K)}")
        return self.B @ k

    def to_control(self) -> Any:
        """The model as a python-control state space with named signals, for that package's tools.

        The signals carry names, so ``control.interconnect`` can connect the model
        by name (docs/model.md sec. 2). In order:

        ========================  ====  ===========================================  =========
        signal                    kind  what                                         unit
        ========================  ====  ===========================================  =========
        ``valve``                 in    v = x6 w0, the virtual valve demand (B)      m*sqrt(Pa)
        ``road_velocity``         in    w = dxr/dt, the road's vertical velocity     m/s
        ``body_acc``              out   z1 = d2xs/dt2, the body acceleration (C1)    m/s^2
        ``deflection_ratio``      out   x1 / zmax, the suspension deflection         -
        ``tire_load_ratio``       out   kt x2 / ((ms + mu) g), the dynamic tire load -
        ``force_ratio``           out   S x5 / (eta fmax), only when ``fmax`` given  -
        ========================  ====  ===========================================  =========

        The states are ``x1`` .. ``x5`` of the class docstring. The system is
        delay-free: the loop's input delay is not part of it.

        Returns
        -------
        control.StateSpace
            Inputs ``["valve", "road_velocity"]``, outputs ``["body_acc",
            "deflection_ratio", "tire_load_ratio"]`` (+ ``"force_ratio"``),
            named ``"suspension"``.

        Raises
        ------
        ImportError
            If the ``control`` package is not installed.
        """
        try:
            import control
        except ImportError as exc:  # pragma: no cover - depends on the machine
            raise ImportError("LinearModel.to_control() needs the python-control package: pip install control") from exc
        Bc = np.hstack([self.B, self.B1])
        Cc = np.vstack([self.C1, self.C2])
        Dc = np.zeros((Cc.shape[0], 2))
        Dc[: self.C1.shape[0], :1] = self.D1
        outputs = list(CONTROL_OUTPUTS[: Cc.shape[0]])
        return control.ss(
            self.A,
            Bc,
            Cc,
            Dc,
            inputs=list(CONTROL_INPUTS),
            outputs=outputs,
            states=[f"x{i + 1}" for i in range(self.n)],
            name="suspension",
        )


def linear_model(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    ms: float | None = None,
    mu: float | None = None,
    *,
    zmax: float = defaults.ZMAX,
    fmax: float | None = None,
) -> LinearModel:
    """Matrices of the seed's eq. (7)-(9) at masses ``ms``, ``mu`` (default: the car's).

    z1 is the body acceleration, i.e. row 3 of A (so D1 = 0, unlike the seed's
    printed D1 = 1/ms which belongs to a force input; docs/model.md M8 and erratum 2).

    Parameters
    ----------
    car : QuarterCar
        Stiffnesses, dampings and gravity; its masses unless ``ms``/``mu`` are given.
    actuator : HydraulicActuator
        S, eta, alpha, beta and sigma (A's x5 row, B and the force row).
    ms : float, optional
        Sprung mass [kg] (default ``car.ms``).
    mu : float, optional
        Unsprung mass [kg] (default ``car.mu``).
    zmax : float
        Deflection bound [m] of the first z2 row.
    fmax : float, optional
        Force bound [N]; adds the z2 row S x5/(eta fmax).

    Returns
    -------
    LinearModel

    Raises
    ------
    ValueError
        If ms, mu, zmax or fmax (when given) is not finite and > 0.
    """
    ms = car.ms if ms is None else float(ms)
    mu = car.mu if mu is None else float(mu)
    for name, v in (("ms", ms), ("mu", mu), ("zmax", zmax)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be finite and > 0, got {v!r}")
    if fmax is not None and not (math.isfinite(fmax) and fmax > 0):
        raise ValueError(f"fmax must be finite and > 0, got {fmax!r}")
    ks, kt, cs, ct = car.ks, car.kt, car.cs, car.ct
    S, eta, alpha, beta, sigma = actuator.area, actuator.eta, actuator.alpha, actuator.beta, actuator.sigma
    A = np.array(
        [
            [0.0, 0.0, 1.0, -1.0, 0.0],
            [0.0, 0.0, 0.0, 1.0, 0.0],
            [-ks / ms, 0.0, -cs / ms, cs / ms, S / (ms * eta)],
            [ks / mu, -kt / mu, cs / mu, -(cs + ct) / mu, -S / (mu * eta)],
            [0.0, 0.0, -eta * alpha * S, eta * alpha * S, -beta],
        ]
    )
    B = np.array([[0.0], [0.0], [0.0], [0.0], [eta * sigma]])
    B1 = np.array([[0.0], [-1.0], [0.0], [ct / mu], [0.0]])
    C1 = A[2:3, :].copy()
    rows = [
        [1.0 / zmax, 0.0, 0.0, 0.0, 0.0],
        [0.0, kt / ((ms + mu) * car.g), 0.0, 0.0, 0.0],
    ]
    if fmax is not None:
        rows.append([0.0, 0.0, 0.0, 0.0, S / (eta * fmax)])
    C2 = np.array(rows)
    return LinearModel(A=A, B=B, B1=B1, C1=C1, C2=C2, D1=np.zeros((1, 1)), ms=ms, mu=mu)


def vertex_models(
    car: QuarterCar = QuarterCar(),
    actuator: HydraulicActuator = HydraulicActuator(),
    uncertainty: Uncertainty = Uncertainty(),
    *,
    grid: int = 0,
    zmax: float = defaults.ZMAX,
    fmax: float | None = None,
) -> list[LinearModel]:
    """Models at the four polytope vertices, or on a ``grid`` x ``grid`` mesh of the box (grid >= 2).

    Parameters
    ----------
    car, actuator : QuarterCar, HydraulicActuator
        The nominal parameters.
    uncertainty : Uncertainty
        The mass box [kg].
    grid : int
        0 or 1: the vertices; n >= 2: the n x n mesh (row-major in ms).
    zmax : float
        Deflection bound [m] of the z2 row.
    fmax : float, optional
        Force bound [N] of an extra z2 row.

    Returns
    -------
    list of LinearModel
        The vertex models in the order (-,-), (-,+), (+,-), (+,+) of ``Uncertainty.vertices``,
        or the mesh models row-major in ms.

    Raises
    ------
    ValueError
        If the box reaches a zero or negative mass, or a bound is not > 0.
    """
    pts = uncertainty.grid(car, grid) if grid and grid >= 2 else uncertainty.vertices(car)
    return [linear_model(car, actuator, a, b, zmax=zmax, fmax=fmax) for a, b in pts]
