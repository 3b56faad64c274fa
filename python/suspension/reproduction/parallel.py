"""The reproduction's independent computations, and the process pool that runs them on every core.

:class:`TaskPool` runs tasks on worker processes (``spawn``, BLAS limited to one thread in
each, highest priority first), or in this process, one at a time when asked for a result,
with ``workers <= 1``. The tasks are pure functions of their arguments (a design, a
point of the certified-gamma curve, the delay sweep of one gain, a figure): every solver
and BLAS call runs single-threaded in either mode, so the report's numbers do not depend
on the pool. Nothing outlives a run: the workers are started for it and stopped after it.
"""

from __future__ import annotations

import heapq
import math
import multiprocessing
import os
import pickle
import signal
import time
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from typing import Any

import numpy as np

from .. import analysis as an
from ..errors import DesignVerificationError, InfeasibleDesignError, SolverError
from ..params import HydraulicActuator, QuarterCar, Uncertainty
from ..synthesis import MasterDesign, design_master
from .result import verification_dict

__all__ = [
    "TaskPool",
    "START_METHOD",
    "default_workers",
    "init_worker",
    "design",
    "design_outcome",
    "curve_gamma",
    "sweep_gain",
    "draw_figure",
]

#: How the workers start: ``fork`` where there is one (they inherit the imported modules, and a
#: script that calls ``reproduce`` needs no ``if __name__ == "__main__"`` guard), else ``spawn``.
START_METHOD = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"

_BLAS_LIMIT: Any = None  # the worker's threadpoolctl limit, kept for the worker's lifetime
_REP: dict[str, Any] = {}  # the Reproduction of the figure tasks, unpickled once per worker and run


def default_workers() -> int:
    """The number of worker processes of a reproduction: the usable cores, at most 2 (this machine's).

    Returns
    -------
    int
        ``len(os.sched_getaffinity(0))`` (or ``os.cpu_count()``) capped at 2.
    """
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        n = os.cpu_count() or 1
    return max(1, min(2, n))


def init_worker() -> None:
    """Set up a worker process: import the numerical libraries, then limit BLAS to one thread.

    scipy carries its own OpenBLAS next to numpy's, and threadpoolctl limits only the
    libraries already loaded, so scipy (and clarabel) are imported before the limit. Ctrl-C
    is left to the main process, which stops the workers.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    import scipy.linalg
    import scipy.optimize
    import scipy.sparse  # noqa: F401  (every BLAS the computations load)

    try:
        import clarabel  # noqa: F401
    except ImportError:  # pragma: no cover - the LMI designs then report a SolverError
        pass
    from threadpoolctl import threadpool_limits

    global _BLAS_LIMIT
    _BLAS_LIMIT = threadpool_limits(limits=1, user_api="blas")


class _Task:
    """A task of :class:`TaskPool`: its function and arguments, then its future."""

    def __init__(self, fn: Callable[..., Any], args: tuple, kwargs: dict[str, Any]):
        self.fn, self.args, self.kwargs = fn, args, kwargs
        self.future: Future | None = None


class TaskPool:
    """Tasks on ``workers`` processes, highest priority (lowest number) first; in-process with ``workers <= 1``.

    Tasks are handed to the processes one per free worker, from the main thread, so that a
    task submitted later with a higher priority (the next step of the critical path) does not
    wait behind the queue. In-process, a task runs when its result is first asked for.

    Parameters
    ----------
    workers : int
        Worker processes [-]; 0 or 1: no process is started.
    """

    def __init__(self, workers: int):
        self.workers = int(workers)
        self._heap: list[tuple[int, int, _Task]] = []
        self._running: list[_Task] = []
        self._seq = 0
        self._ex: ProcessPoolExecutor | None = None
        if self.workers > 1:
            ctx = multiprocessing.get_context(START_METHOD)
            self._ex = ProcessPoolExecutor(self.workers, mp_context=ctx, initializer=init_worker)

    def __enter__(self) -> TaskPool:
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        self.close(abort=exc_type is not None)

    def close(self, abort: bool = False) -> None:
        """Stop the worker processes; tasks not yet started are dropped.

        Parameters
        ----------
        abort : bool
            Also stop the tasks that are running (after an error or Ctrl-C in this process).
        """
        self._heap.clear()
        if self._ex is None:
            return
        procs = list(getattr(self._ex, "_processes", {}).values()) if abort else []
        self._ex.shutdown(wait=not abort, cancel_futures=True)
        for p in procs:
            p.terminate()
            p.join()
        self._ex = None

    def submit(self, priority: int, fn: Callable[..., Any], *args: Any, **kwargs: Any) -> _Task:
        """Queue ``fn(*args, **kwargs)``; ``fn`` must be a module-level function and the arguments picklable.

        Parameters
        ----------
        priority : int
            Lower runs first [-]; ties in submission order.
        fn : callable
            The task.
        *args, **kwargs
            Its arguments.

        Returns
        -------
        task
            A handle for :meth:`result`.
        """
        t = _Task(fn, args, kwargs)
        if self._ex is not None:
            heapq.heappush(self._heap, (priority, self._seq, t))
            self._seq += 1
            self._feed()
        return t

    def _feed(self) -> None:
        self._running = [t for t in self._running if t.future is not None and not t.future.done()]
        while self._ex is not None and self._heap and len(self._running) < self.workers:
            _, _, t = heapq.heappop(self._heap)
            t.future = self._ex.submit(t.fn, *t.args, **t.kwargs)
            self._running.append(t)

    def result(self, task: _Task) -> Any:
        """The task's result, once it has run (its exception is raised here).

        Parameters
        ----------
        task
            A handle from :meth:`submit`.

        Returns
        -------
        Any
            What the task returned.
        """
        if self._ex is None:
            if task.future is None:
                task.future = Future()
                try:
                    task.future.set_result(task.fn(*task.args, **task.kwargs))
                except BaseException as e:  # kept, raised below as from a process
                    task.future.set_exception(e)
            return task.future.result()
        while task.future is None or not task.future.done():
            self._feed()
            busy = [t.future for t in self._running if t.future is not None]
            wait(busy, return_when=FIRST_COMPLETED)
        # no feeding here: the caller may now queue the next step of a chain ahead of the queue
        return task.future.result()


# ---------------------------------------------------------------- the tasks
def design(
    car: QuarterCar,
    act: HydraulicActuator,
    unc: Uncertainty,
    cfg: dict[str, Any],
    method: str,
    delay: float,
    search_delay: bool = True,
) -> MasterDesign:
    """``design_master`` at the reproduction's spec, verified on its mass grid.

    Parameters
    ----------
    car, act, unc : QuarterCar, HydraulicActuator, Uncertainty
        The model and the mass box [kg].
    cfg : dict
        The options (zmax [m], umax [m sqrt(Pa)], eps, verify_grid).
    method : str
        The design method.
    delay : float
        The design delay [s].
    search_delay : bool
        When infeasible, bisect the largest certified delay.

    Returns
    -------
    MasterDesign
    """
    return design_master(
        car,
        act,
        unc,
        delay=delay,
        zmax=cfg["zmax"],
        umax=cfg["umax"],
        eps=cfg["eps"],
        method=method,
        grid=cfg["verify_grid"],
        search_delay=search_delay,
    )


def design_outcome(
    car: QuarterCar,
    act: HydraulicActuator,
    unc: Uncertainty,
    cfg: dict[str, Any],
    method: str,
    delay: float,
    search_delay: bool = True,
) -> tuple[MasterDesign | None, dict[str, Any]]:
    """:func:`design`, and what the report says of it (a failure is an outcome, not an exception).

    Parameters
    ----------
    car, act, unc, cfg, method, delay, search_delay
        As in :func:`design`.

    Returns
    -------
    design : MasterDesign or None
        None when it is infeasible, failed verification or the solver failed.
    outcome : dict
        "method", "delay" [s], "certified", "status", "message" or the design's numbers
        (gamma [1/s], K, verification, solve_time [s]), and "seconds" [s].
    """
    t0 = time.perf_counter()
    out: dict[str, Any] = {"method": method, "delay": delay}
    d: MasterDesign | None = None
    try:
        d = design(car, act, unc, cfg, method, delay, search_delay)
    except InfeasibleDesignError as e:
        out.update(certified=False, status="infeasible", message=str(e), largest_certified_delay=e.largest_delay)
    except DesignVerificationError as e:
        out.update(
            certified=False,
            status="verification failed",
            message=str(e).splitlines()[0],
            verification=verification_dict(e.report),
        )
    except SolverError as e:
        out.update(certified=False, status="solver error", message=str(e))
    else:
        out.update(
            certified=bool(d.certificate and d.verification is not None and d.verification.passed),
            verified=bool(d.verification is not None and d.verification.passed),
            status=d.status,
            gamma=d.gamma,
            K=d.K,
            certificate=d.certificate,
            verification=verification_dict(d.verification),
            solve_time=d.solve_time,
            notes=d.notes,
        )
    out["seconds"] = time.perf_counter() - t0
    return d, out


def curve_gamma(
    car: QuarterCar, act: HydraulicActuator, unc: Uncertainty, cfg: dict[str, Any], method: str, delay: float
) -> float:
    """The certified gamma of a method at one delay (no verification, no delay search).

    The LMI certificate is kept only where its blocks, rebuilt in numpy, are negative
    definite (the synthesis does that check).

    Parameters
    ----------
    car, act, unc, cfg, method, delay
        As in :func:`design`.

    Returns
    -------
    float
        gamma [1/s]; nan where the method finds no certificate or the solver fails.
    """
    try:
        return design_master(
            car,
            act,
            unc,
            delay=float(delay),
            zmax=cfg["zmax"],
            umax=cfg["umax"],
            eps=cfg["eps"],
            method=method,
            verify=False,
            search_delay=False,
        ).gamma
    except (InfeasibleDesignError, SolverError):
        return math.nan


def sweep_gain(
    car: QuarterCar, act: HydraulicActuator, verts: list, K: Any, delays: np.ndarray, points: int
) -> dict[str, np.ndarray]:
    """Max over the vertices of the rightmost root and of the swept H-infinity norm of one gain, per delay.

    Parameters
    ----------
    car, act : QuarterCar, HydraulicActuator
        The model.
    verts : list of (float, float)
        The (ms, mu) vertices [kg].
    K : array_like
        The gain [m sqrt(Pa) per state unit].
    delays : numpy.ndarray
        The delays [s].
    points : int
        Sweep frequencies of each norm [-].

    Returns
    -------
    dict
        "rightmost_root" [1/s] and "hinf" [1/s] (inf where unstable), one entry per delay.
    """
    models = [an.linear_model(car, act, ms, mu) for ms, mu in verts]
    k = np.asarray(K, float).reshape(1, -1)
    roots, norms = [], []
    for d in delays:
        worst, hmax = -math.inf, 0.0
        for m in models:
            A1 = m.B @ k
            if d == 0:
                r = complex(np.max(np.linalg.eigvals(m.A + A1).real))
            else:
                r = an.characteristic_roots_dde(m.A, A1, float(d), N=20)[0]
            worst = max(worst, r.real)
            if worst < 0:
                h, _ = an.hinf_norm_rank1(m.A, m.B, k, m.B1, m.C1, float(d), points=points)
                hmax = max(hmax, h)
        roots.append(worst)
        norms.append(hmax if worst < 0 else math.inf)
    return {"rightmost_root": np.array(roots), "hinf": np.array(norms)}


def draw_figure(rep: Any, token: str, key: str, out_dir: str, dpi: int = 110) -> str | None:
    """Draw one figure of ``figures.FIGURES`` in a worker: ``figures.save_figure`` of the unpickled ``rep``.

    Parameters
    ----------
    rep : Reproduction or bytes
        What the reproduction computed, or its pickle (unpickled once per worker and ``token``).
    token : str
        Names the run of a pickled ``rep``.
    key : str
        A key of ``FIGURES``.
    out_dir : str
        An existing directory.
    dpi : int
        Resolution [dots per inch].

    Returns
    -------
    str or None
        The path written (None: nothing to draw).
    """
    if isinstance(rep, bytes):
        if token not in _REP:
            _REP.clear()  # one run at a time
            _REP[token] = pickle.loads(rep)
        rep = _REP[token]
    from .figures import save_figure

    return save_figure(rep, key, out_dir, dpi)
