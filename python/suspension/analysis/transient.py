"""The linear loop's response to the seed's bump, by FFT of the exact-delay transfer function.

y(t) = IFFT[Y(j w_k) Wb(w_k)] with Wb the analytic spectrum of the bump's road-velocity
pulse (docs/model.md M15) and Y the exact-delay response (:func:`~.response.output_response`).
It is a linear surrogate of the compiled nonlinear loop on the bump: the two agree while
|P_L| stays below Ps (docs/tuning.md sec. 4); it serves the tuner's bump bounds, with gradients.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from .. import defaults
from .response import OUTPUTS, LoopModel, output_response, rightmost_root_grad

__all__ = ["BumpInput", "BumpFigures", "bump_response"]


@dataclass(frozen=True)
class BumpInput:
    """The isolated bump xr = (h/2)(1 - cos 2 pi f (t - t0)) on [t0, t0 + 1/f] (docs/model.md M15).

    Parameters
    ----------
    height : float
        h [m] (the seed's 0.06).
    frequency : float
        f [Hz] at the speed driven (the seed's 8 Hz: 1.5625 m at 12.5 m/s).
    start : float
        t0 [s].

    Raises
    ------
    ValueError
        If height or frequency is not finite and > 0, or start is negative.
    """

    height: float = defaults.BUMP_HEIGHT
    frequency: float = defaults.BUMP_FREQUENCY
    start: float = 0.0

    def __post_init__(self) -> None:
        for name in ("height", "frequency"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"bump {name} must be finite and > 0, got {v!r}")
        if not (isinstance(self.start, (int, float)) and math.isfinite(self.start) and self.start >= 0):
            raise ValueError(f"bump start must be finite and >= 0 s, got {self.start!r}")

    def spectrum(self, w: npt.ArrayLike) -> np.ndarray:
        """Fourier transform of the road-velocity pulse, int dxr/dt e^{-j w t} dt (analytic).

        Parameters
        ----------
        w : array_like
            Angular frequencies [rad/s].

        Returns
        -------
        numpy.ndarray
            Complex spectrum [m] (velocity [m/s] times time [s]).
        """
        a = 2 * math.pi * self.frequency
        T = 1.0 / self.frequency
        w = np.asarray(w, float)
        den = a * a - w * w
        near = np.abs(den) < 1e-9 * a * a
        # int_0^T sin(a t) e^{-j w t} dt = a (1 - e^{-j w T}) / (a^2 - w^2), and T / (2j) at w = a
        val = np.where(near, T / 2j, a * (1 - np.exp(-1j * w * T)) / np.where(near, 1.0, den))
        return 0.5 * self.height * a * val * np.exp(-1j * w * self.start)


@dataclass(frozen=True, eq=False)
class BumpFigures:
    """Peaks of |output| of the linear delayed loop on a bump, per mass point (:func:`bump_response`).

    Attributes
    ----------
    peak : numpy.ndarray
        (points, 6) max_t |y_o(t)| for each output of :data:`~.response.OUTPUTS`, SI units
        (Wk is not used for peaks: the ``wk_acc`` column holds the unweighted acceleration).
    dpeak : numpy.ndarray or None
        (points, 6, 5) gradient of each peak value at its time (Danskin).
    t : numpy.ndarray
        Time grid [s] of ``y``.
    y : numpy.ndarray
        (points, len(t), 6) the responses, SI units.
    """

    peak: np.ndarray
    dpeak: np.ndarray | None
    t: np.ndarray
    y: np.ndarray


def _record(K: np.ndarray, points: Sequence[LoopModel], delay: float, bump: BumpInput, dt, window, decay, n_max):
    """Samples n (a power of 2) so that the slowest mode decays to ``decay`` within the record."""
    slow = max(-max(rightmost_root_grad(K, p, delay, grad=False).real for p in points), 1e-3)
    t_need = max(math.log(1 / decay) / slow, 2 * (bump.start + window))
    return min(int(2 ** math.ceil(math.log2(t_need / dt))), int(n_max))


def bump_response(
    K: npt.ArrayLike,
    points: Sequence[LoopModel],
    delay: float = 0.005,
    bump: BumpInput = BumpInput(),
    *,
    dt: float = 2.5e-4,
    n: int | None = None,
    grad: bool = True,
    window: float = 1.0,
    decay: float = 1e-4,
    n_max: int = 2**18,
) -> BumpFigures:
    """Response of the linear delayed loop to a bump, by FFT of the exact-delay transfer function.

    y(t) = IFFT[Y(j w_k) Wb(w_k)], w_k = 2 pi k / (n dt). The record n dt is chosen so
    that the slowest mode has decayed to ``decay`` of its size, which bounds the FFT's
    circular wrap-around.

    Parameters
    ----------
    K : array_like
        Master gain (5,) [m*sqrt(Pa) per state unit] (zeros with passive points).
    points : sequence of LoopModel
        The mass points.
    delay : float
        Input delay [s].
    bump : BumpInput
        The bump.
    dt : float
        Output sample step [s].
    n : int, optional
        Number of samples (default: from ``decay`` and the rightmost root).
    grad : bool
        Also the gradients of the peaks.
    window : float
        Peaks are taken over t in [0, bump.start + window] [s].
    decay : float
        Residual of the slowest mode at the end of the record [-].
    n_max : int
        Cap on n [-] (a slow or unstable loop would ask for a huge record).

    Returns
    -------
    BumpFigures
    """
    K = np.asarray(K, float).ravel()
    if n is None:
        n = _record(K, points, delay, bump, dt, window, decay, n_max)
    w = 2 * math.pi * np.arange(n // 2 + 1) / (n * dt)
    Wb = bump.spectrum(w)
    t = np.arange(n) * dt
    m = t <= bump.start + window
    no = len(OUTPUTS)
    peak = np.zeros((len(points), no))
    dpeak = np.zeros((len(points), no, 5)) if grad else None
    ys = np.zeros((len(points), int(m.sum()), no))
    c = np.full(w.size, 2.0)  # the one-sided sum of irfft: DC (and Nyquist) once
    c[0] = 1.0
    if n % 2 == 0:
        c[-1] = 1.0
    for i, p in enumerate(points):
        out = output_response(K, p, delay, w / (2 * math.pi), grad=grad)
        Y, dY = out if grad else (out, None)
        y = (np.fft.irfft(Y * Wb[:, None], n=n, axis=0) / dt)[m]
        ys[i] = y
        j = np.argmax(np.abs(y), axis=0)
        peak[i] = np.abs(y[j, np.arange(no)])
        if dpeak is not None and dY is not None:
            ph = np.exp(1j * np.outer(w, t[m][j]))  # d y(t_j) / dK only at the peak times
            for o in range(no):
                val = np.real((c * Wb * ph[:, o]) @ dY[:, o, :]) / (n * dt)
                dpeak[i, o] = np.sign(y[j[o], o]) * val
    return BumpFigures(peak=peak, dpeak=dpeak, t=t[m], y=ys)
