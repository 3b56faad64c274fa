"""Thread limits for the numerical work done in Python."""

from __future__ import annotations

from typing import Any

__all__ = ["blas_threads"]


def blas_threads(n: int = 1) -> Any:
    """A context manager limiting the BLAS threads of numpy and scipy to ``n`` (threadpoolctl).

    The analysis solves many tiny eigenproblems; with threaded OpenBLAS on a
    loaded 2-core machine each one is 10-50x slower.

    Parameters
    ----------
    n : int
        Number of BLAS threads [-].

    Returns
    -------
    threadpoolctl.threadpool_limits
        The context manager; the limit holds inside its ``with`` block.
    """
    from threadpoolctl import threadpool_limits

    return threadpool_limits(limits=int(n), user_api="blas")
