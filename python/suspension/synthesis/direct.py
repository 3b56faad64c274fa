"""The direct method: a structured search over K (in the spirit of hinfstruct/systune).

It minimises the swept max-over-vertices H-infinity norm of the delayed
loop subject to a spectral-abscissa margin. Not a Lyapunov certificate.
"""

from __future__ import annotations

import numpy as np

from .. import analysis as an
from .scaling import Scaling

__all__ = ["direct_search"]


def direct_search(models, K0: np.ndarray, delay: float, scaling: Scaling, margin: float, maxiter: int, points: int):
    """Nelder-Mead on the scaled gain: minimise max over ``models`` of the swept norm, with a penalty
    when the spectral abscissa exceeds -margin (a structured, hinfstruct-like search).

    The search runs on the scaled gain K_s (``scaling``) so that the simplex moves all
    five entries on comparable scales. The result is not a certificate.

    Parameters
    ----------
    models : sequence of LinearModel
        Physical models (not scaled) at the mass points searched over.
    K0 : numpy.ndarray
        Start gain on x1..x5 [m*sqrt(Pa) per state unit].
    delay : float
        Input delay tau [s].
    scaling : Scaling
        Maps the searched K_s to K.
    margin : float
        Required distance of the rightmost root from the imaginary axis [1/s].
    maxiter : int
        Nelder-Mead iterations [-].
    points : int
        Log-spaced points of each objective sweep [-].

    Returns
    -------
    K : numpy.ndarray
        (5,) the best gain [m*sqrt(Pa) per state unit].
    cost : float
        Its objective: the max swept norm [1/s], or the penalty 1e3 + 10 (abscissa + margin)
        (> 1e3) when the root margin is not met.
    result : scipy.optimize.OptimizeResult
        The optimiser's result (``success``, ``message``, ...).
    """
    from scipy.optimize import minimize

    pl = [(m.A, m.B, m.B1, m.C1) for m in models]

    def cost(ks: np.ndarray) -> float:
        K = scaling.unscale_gain(ks).reshape(1, -1)
        roots = [an.quick_abscissa(A, B @ K, delay) for A, B, B1, C1 in pl]
        worst = max(r[0] for r in roots)
        if worst > -margin:
            return 1e3 + 10.0 * (worst + margin)
        # the sweep includes the frequencies of the rightmost roots, so the search cannot hide a
        # lightly damped peak between grid points
        return max(
            an.hinf_norm_dde(A, B @ K, B1, C1, delay, points=points, check_stability=False, extra_freqs=r[1])[0]
            for (A, B, B1, C1), r in zip(pl, roots)
        )

    x0 = scaling.scale_gain(K0)
    res = minimize(
        cost, x0, method="Nelder-Mead", options={"maxiter": maxiter, "xatol": 1e-5, "fatol": 1e-5, "adaptive": True}
    )
    return scaling.unscale_gain(res.x), float(res.fun), res
