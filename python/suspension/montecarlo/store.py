"""A Monte-Carlo results directory: manifest.json, inputs.npz and one file per finished chunk.

Every file is written atomically (a temporary file in the directory, then
``os.replace``), so a killed process never leaves a half-written result; a
directory of another configuration, or a corrupt one, is an error and is
never overwritten.
"""

from __future__ import annotations

import json
import os
import zipfile
from collections.abc import Mapping
from typing import Any

import numpy as np

from .. import defaults
from ..errors import ResultsInUseError
from ..files import check_output_dir, write_atomic
from ..serialize import read_json_file
from .results import ADDED_METRICS, METRICS, MonteCarloResult

__all__ = ["FORMAT", "FORMAT_VERSION", "Store", "load"]

FORMAT = "suspension-montecarlo"
FORMAT_VERSION = 1


def _savez(f: Any, arrays: Mapping[str, np.ndarray]) -> None:
    """``np.savez`` of named arrays (numpy's stub types ``**kwds`` as its keyword options)."""
    save: Any = np.savez
    save(f, **arrays)


def _lock(path: str) -> Any:
    """Hold an exclusive lock on ``path``/.lock; ResultsInUseError naming the holder's PID if taken."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no locking
        return None
    lp = os.path.join(path, ".lock")
    f = open(lp, "a+")
    try:
        fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        f.seek(0)
        text = f.read().strip()
        f.close()
        pid = int(text) if text.isdigit() else None
        who = f"process {pid}" if pid is not None else "another process"
        raise ResultsInUseError(
            f"results directory {path!r} is in use by {who} (lock file {lp}); wait for it to finish, or use "
            "another directory",
            pid=pid,
        ) from None
    f.seek(0)
    f.truncate()
    f.write(str(os.getpid()))
    f.flush()
    return f


def _read_manifest(path: str) -> dict[str, Any]:
    mpath = os.path.join(path, "manifest.json")
    if not os.path.exists(mpath):
        raise ValueError(f"results directory {path!r} is not empty and has no manifest.json: refusing to write into it")
    try:
        old = read_json_file(mpath, "manifest", finite=False)  # size capped, finite numbers, bounded nesting
    except (OSError, ValueError) as e:
        raise ValueError(f"results directory {path!r}: manifest.json is corrupt ({e})") from None
    if not isinstance(old, dict) or old.get("format") != FORMAT:
        raise ValueError(f"results directory {path!r}: manifest.json is not a {FORMAT} manifest")
    return old


def _differences(old: dict[str, Any], new: dict[str, Any]) -> str:
    """The settings in which a directory's run and this run differ, in words ("" if none)."""
    if old.get("format_version") != new["format_version"]:
        return f"its format version is {old.get('format_version')!r}, this package writes {new['format_version']!r}"
    parts = [f"{k} {old.get(k)!r} there, {new[k]!r} here" for k in ("n", "chunk_size") if old.get(k) != new[k]]
    oc, nc = old.get("config") or {}, new["config"]
    parts += [f"{k} {oc.get(k)!r} there, {nc[k]!r} here" for k in sorted(nc) if oc.get(k) != nc[k]]
    if not parts and old.get("config_hash") != new["config_hash"]:
        parts.append("the sample table (the per-run parameters) differs")
    return "; ".join(parts)


def _check_inputs(path: str, ipath: str, inputs: Mapping[str, np.ndarray]) -> None:
    """A resumed directory's inputs.npz must read back and hold this run's columns."""
    try:
        with np.load(ipath, allow_pickle=False) as z:
            got = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
        raise ValueError(
            f"results directory {path!r}: inputs.npz cannot be read back ({e}); it cannot be resumed"
        ) from None

    def same(a: np.ndarray, b: np.ndarray) -> bool:
        return np.array_equal(a, b, equal_nan=a.dtype.kind == "f" and b.dtype.kind == "f")

    if set(got) != set(inputs) or any(not same(got[k], np.asarray(inputs[k])) for k in inputs):
        raise ValueError(
            f"results directory {path!r}: inputs.npz does not hold this run's inputs; it cannot be resumed"
        )


class Store:
    """A results directory: manifest.json, inputs.npz and chunk_NNNNNN.npz files.

    A new (or empty) directory gets the manifest and the inputs; an existing one is
    resumed only if its manifest and its inputs match this run's, and every file it
    holds can be read back. The directory is locked (``fcntl.flock`` on ``.lock``,
    released by the operating system if the process dies) for as long as the store is
    open, so that a second writer is refused instead of corrupting it.

    Parameters
    ----------
    path : str or os.PathLike
        The directory (created if missing).
    manifest : dict
        This run's manifest (format, version, config_hash, n, chunk_size, config, ...).
    inputs : mapping of str to numpy.ndarray
        The full input columns, written to inputs.npz.
    resume : bool
        Continue the run of an existing directory (else a non-empty directory is refused).

    Raises
    ------
    OutputPathError
        If the path is a file or cannot be written.
    ResultsInUseError
        If another process holds the directory (its PID is named).
    ValueError
        If the directory is not empty and has no valid manifest, holds a run and ``resume``
        is False, belongs to another run (the settings that differ are named), or holds a
        file that cannot be read back.
    """

    def __init__(
        self, path: str | os.PathLike[str], manifest: dict[str, Any], inputs: Mapping[str, np.ndarray], resume: bool
    ) -> None:
        self.path = check_output_dir(path, "results directory")
        self.manifest = manifest
        self._lock = _lock(self.path)
        try:
            self._open(inputs, resume)
        except BaseException:
            self.close()
            raise

    def _open(self, inputs: Mapping[str, np.ndarray], resume: bool) -> None:
        mpath = os.path.join(self.path, "manifest.json")
        if not [f for f in os.listdir(self.path) if not f.startswith(".")]:
            write_atomic(
                mpath, lambda f: f.write(json.dumps(self.manifest, indent=2, sort_keys=True).encode()), "manifest"
            )
            write_atomic(os.path.join(self.path, "inputs.npz"), lambda f: _savez(f, inputs), "inputs file")
            return
        old = _read_manifest(self.path)
        diff = _differences(old, self.manifest)
        if diff:
            # resuming cannot help: say so, and what differs, whether or not resume was asked for
            raise ValueError(
                f"results directory {self.path!r} already holds another run ({diff}): choose another directory "
                "or delete it; resume continues only the same run"
            )
        if not resume:
            raise ValueError(
                f"results directory {self.path!r} already holds this Monte-Carlo run: resume it (resume=True, or "
                f"--resume on the command line) or choose another directory"
            )
        # A write cut short by a killed process leaves a temporary file that was never renamed
        # into place: it holds nothing valid, and no other writer runs (we hold the lock).
        for name in os.listdir(self.path):
            if name.startswith(".tmp-") and name.endswith(".part"):
                try:
                    os.unlink(os.path.join(self.path, name))
                except OSError:
                    pass
        ipath = os.path.join(self.path, "inputs.npz")
        if not os.path.exists(ipath):  # killed right after the manifest
            write_atomic(ipath, lambda f: _savez(f, inputs), "inputs file")
        else:
            _check_inputs(self.path, ipath, inputs)

    def close(self) -> None:
        """Release the directory's lock (also released when the process ends)."""
        lock, self._lock = getattr(self, "_lock", None), None
        if lock is not None:
            lock.close()

    def chunk_path(self, j: int) -> str:
        """The file of chunk ``j``.

        Parameters
        ----------
        j : int
            Chunk index (from 0).

        Returns
        -------
        str
            ``<path>/chunk_<j, six digits>.npz``.
        """
        return os.path.join(self.path, f"chunk_{j:06d}.npz")

    def load(self, j: int, size: int) -> dict | None:
        """The metrics of chunk ``j`` if its file exists.

        Parameters
        ----------
        j : int
            Chunk index (from 0).
        size : int
            Runs the chunk must hold.

        Returns
        -------
        dict of str to numpy.ndarray or None
            One array per name of :data:`~suspension.montecarlo.results.METRICS`; None if the
            chunk has not been written.

        Raises
        ------
        ValueError
            If the file is corrupt, of another configuration, or truncated (the message
            says to delete it so that the chunk is recomputed).
        """
        p = self.chunk_path(j)
        if not os.path.exists(p):
            return None
        try:
            with np.load(p, allow_pickle=False) as z:
                got = {k: z[k] for k in z.files}
        except (OSError, ValueError, zipfile.BadZipFile, EOFError) as e:
            raise ValueError(
                f"results directory {self.path!r}: chunk file {os.path.basename(p)} is corrupt "
                f"({e}); delete it to recompute that chunk"
            ) from None
        h = str(got.pop("config_hash", ""))
        for k, fill in ADDED_METRICS.items():  # a chunk of an earlier version: its runs had none
            got.setdefault(k, np.full(size, fill))
        if h != self.manifest["config_hash"] or any(k not in got or got[k].shape != (size,) for k in METRICS):
            raise ValueError(
                f"results directory {self.path!r}: chunk file {os.path.basename(p)} does not match "
                f"the manifest (another configuration or a truncated chunk); delete it to recompute"
            )
        return {k: got[k] for k in METRICS}

    def save(self, j: int, metrics: Mapping[str, np.ndarray]) -> None:
        """Write chunk ``j`` atomically, tagged with the configuration hash.

        Parameters
        ----------
        j : int
            Chunk index (from 0).
        metrics : mapping of str to numpy.ndarray
            The chunk's metrics (:func:`~suspension.montecarlo.engine.run_chunk`).
        """
        arrays = {"config_hash": np.asarray(self.manifest["config_hash"]), **metrics}
        write_atomic(self.chunk_path(j), lambda f: _savez(f, arrays), "chunk file")


def load(path: str | os.PathLike, valve_limit: float | None = None) -> MonteCarloResult:
    """Read a complete results directory written with ``out=``.

    Parameters
    ----------
    path : str or os.PathLike
        The directory.
    valve_limit : float, optional
        Valve travel [m] checked by ``violations``; None: the one the run used (its manifest).

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ValueError
        If the directory is not a readable results directory, a chunk is missing (an
        interrupted run: resume it) or a chunk file does not match the manifest.
    """
    path = os.fspath(path)
    try:
        man = read_json_file(os.path.join(path, "manifest.json"), "manifest", finite=False)
        with np.load(os.path.join(path, "inputs.npz"), allow_pickle=False) as z:
            inputs = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path!r} is not a readable Monte-Carlo results directory ({e})") from None
    if not isinstance(man, dict) or man.get("format") != FORMAT:
        raise ValueError(f"{path!r}: manifest.json is not a {FORMAT} manifest")
    st = Store.__new__(Store)
    st.path, st.manifest = path, man
    n, cs = man["n"], man["chunk_size"]
    chunks = []
    for j in range(man["n_chunks"]):
        c = st.load(j, min(n, (j + 1) * cs) - j * cs)
        if c is None:
            raise ValueError(f"{path!r}: chunk {j} is missing (an interrupted run): resume it with resume=True")
        chunks.append(c)
    metrics = {k: np.concatenate([c[k] for c in chunks]) for k in METRICS}
    limits = man["config"].get("limits")
    if limits is not None and valve_limit is None:
        valve_limit = float(limits["valve_limit"]["value"])
    return MonteCarloResult(
        inputs=inputs,
        metrics=metrics,
        config=man["config"],
        valve_limit=defaults.VALVE_LIMIT if valve_limit is None else valve_limit,
        config_hash=man["config_hash"],
        limits=limits,
    )
