"""Where the chunks of a Monte Carlo run: here, on a ``concurrent.futures`` executor or on Dask.

A lost Dask scheduler (its futures cancelled, its connection closed) is an
:class:`~suspension.errors.ExecutorLostError`, so the engine can keep the finished chunks and
say how to resume; a chunk's own error is raised as itself.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from concurrent.futures import CancelledError
from typing import Any

from ..errors import ExecutorLostError

__all__ = ["run_todo"]


def _is_dask_client(ex: Any) -> bool:
    return type(ex).__module__.split(".")[0] == "distributed" and hasattr(ex, "gather")


def _one_line(e: BaseException) -> str:
    text = str(e).strip()
    return text.splitlines()[0][:200] if text else type(e).__name__


def _scheduler_lost(e: BaseException) -> bool:
    """Whether an error of a Dask future means the scheduler is gone (cancelled futures, a closed comm)."""
    names = {c.__name__ for c in type(e).__mro__}
    return isinstance(e, (CancelledError, asyncio.CancelledError, OSError)) or bool(
        names & {"FutureCancelledError", "CancelledError", "CommClosedError"}
    )


def run_todo(
    todo: list[int],
    task: Callable[[int], dict[str, Any]],
    done: Callable[[int, dict[str, Any]], None],
    executor: Any,
    run_chunk: Callable[[dict[str, Any]], dict[str, Any]],
) -> None:
    """Run the chunks ``todo`` locally or on ``executor``, calling ``done(j, metrics)`` as each finishes.

    Parameters
    ----------
    todo : list of int
        The chunks to run.
    task : callable
        ``task(j)``: the task dict of chunk j.
    done : callable
        ``done(j, metrics)``, in the order the chunks finish.
    executor : concurrent.futures.Executor, dask.distributed.Client or None
        Where the chunks run (None: here, in order).
    run_chunk : callable
        What runs one task (``engine.run_chunk``).

    Raises
    ------
    ExecutorLostError
        If the Dask scheduler is lost (its futures cancelled, its connection closed); a
        chunk's own error is raised as itself.
    ValueError
        For an executor of another kind.
    """
    if executor is None:
        for j in todo:
            done(j, run_chunk(task(j)))
    elif _is_dask_client(executor):
        from distributed import as_completed as dask_as_completed

        futs = {executor.submit(run_chunk, task(j), pure=False): j for j in todo}
        it = iter(dask_as_completed(list(futs)))
        while True:
            try:
                fut = next(it)
                m = fut.result()
            except StopIteration:
                break
            except BaseException as e:
                if not _scheduler_lost(e):  # a chunk's own error, Ctrl-C
                    raise
                raise ExecutorLostError(f"{type(e).__name__}: {_one_line(e)}") from None
            done(futs[fut], m)
    elif hasattr(executor, "submit"):
        from concurrent.futures import as_completed

        cfuts = {executor.submit(run_chunk, task(j)): j for j in todo}
        try:
            for cf in as_completed(cfuts):
                done(cfuts[cf], cf.result())
        except BaseException:
            for f in cfuts:
                f.cancel()
            raise
    else:
        raise ValueError(
            f"executor must be a concurrent.futures.Executor or a dask.distributed.Client, "
            f"got {type(executor).__name__}"
        )
