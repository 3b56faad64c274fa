"""A Monte-Carlo results directory: manifest.json, inputs.npz and one file per finished chunk.

Every file is written atomically (a temporary file in the directory, then
``os.replace``), so a killed process never leaves a half-written result; a
directory of another configuration, or a corrupt one, is an error and is
never overwritten.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from .. import defaults
from .results import METRICS, MonteCarloResult

__all__ = ["FORMAT", "FORMAT_VERSION", "Store", "load"]

FORMAT = "suspension-montecarlo"
FORMAT_VERSION = 1


def _savez(f: Any, arrays: Mapping[str, np.ndarray]) -> None:
    """``np.savez`` of named arrays (numpy's stub types ``**kwds`` as its keyword options)."""
    save: Any = np.savez
    save(f, **arrays)


class Store:
    """A results directory: manifest.json, inputs.npz and chunk_NNNNNN.npz files.

    A new (or empty) directory gets the manifest and the inputs; an existing one is
    resumed only if its manifest matches this run's.

    Parameters
    ----------
    path : str or os.PathLike
        The directory (created if missing).
    manifest : dict
        This run's manifest (format, version, config_hash, n, chunk_size, ...).
    inputs : mapping of str to numpy.ndarray
        The full input columns, written to inputs.npz.
    resume : bool
        Continue the run of an existing directory (else a non-empty directory is refused).

    Raises
    ------
    ValueError
        If the directory is not empty and has no valid manifest, holds a run and ``resume``
        is False, or belongs to another run (format version, config hash, n or chunk size).
    """

    def __init__(
        self, path: str | os.PathLike[str], manifest: dict[str, Any], inputs: Mapping[str, np.ndarray], resume: bool
    ) -> None:
        self.path = os.fspath(path)
        self.manifest = manifest
        mpath = os.path.join(self.path, "manifest.json")
        if os.path.isdir(self.path) and [f for f in os.listdir(self.path) if not f.startswith(".tmp-")]:
            if not os.path.exists(mpath):
                raise ValueError(
                    f"results directory {self.path!r} is not empty and has no manifest.json: refusing to write into it"
                )
            try:
                with open(mpath) as f:
                    old = json.load(f)
            except (OSError, ValueError) as e:
                raise ValueError(f"results directory {self.path!r}: manifest.json is corrupt ({e})") from None
            if not isinstance(old, dict) or old.get("format") != FORMAT:
                raise ValueError(f"results directory {self.path!r}: manifest.json is not a {FORMAT} manifest")
            if not resume:
                raise ValueError(
                    f"results directory {self.path!r} already holds a Monte-Carlo run: pass "
                    f"resume=True to continue it, or choose another directory"
                )
            for k in ("format_version", "config_hash", "n", "chunk_size"):
                if old.get(k) != manifest[k]:
                    raise ValueError(
                        f"results directory {self.path!r} belongs to another run: its {k} is "
                        f"{old.get(k)!r}, this run's is {manifest[k]!r}"
                    )
            # A write cut short by a killed process leaves a temporary file that was never
            # renamed into place: it holds nothing valid, so a resume clears it.
            for name in os.listdir(self.path):
                if name.startswith(".tmp-") and name.endswith(".part"):
                    try:
                        os.unlink(os.path.join(self.path, name))
                    except OSError:
                        pass
            if not os.path.exists(os.path.join(self.path, "inputs.npz")):  # killed right after the manifest
                self._atomic(os.path.join(self.path, "inputs.npz"), lambda f: _savez(f, inputs))
        else:
            os.makedirs(self.path, exist_ok=True)
            self._atomic(mpath, lambda f: f.write(json.dumps(manifest, indent=2, sort_keys=True).encode()))
            self._atomic(os.path.join(self.path, "inputs.npz"), lambda f: _savez(f, inputs))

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

    def _atomic(self, final: str, write: Callable) -> None:
        fd, tmp = tempfile.mkstemp(prefix=".tmp-", suffix=".part", dir=self.path)
        try:
            with os.fdopen(fd, "wb") as f:
                write(f)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, final)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise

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
        self._atomic(
            self.chunk_path(j),
            lambda f: _savez(f, {"config_hash": np.asarray(self.manifest["config_hash"]), **metrics}),
        )


def load(path: str | os.PathLike, valve_limit: float = defaults.VALVE_LIMIT) -> MonteCarloResult:
    """Read a complete results directory written with ``out=``.

    Parameters
    ----------
    path : str or os.PathLike
        The directory.
    valve_limit : float
        Valve travel [m] of the result's violation check (the manifest does not store it).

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
        with open(os.path.join(path, "manifest.json")) as f:
            man = json.load(f)
        with np.load(os.path.join(path, "inputs.npz"), allow_pickle=False) as z:
            inputs = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path!r} is not a readable Monte-Carlo results directory ({e})") from None
    if man.get("format") != FORMAT:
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
    return MonteCarloResult(
        inputs=inputs, metrics=metrics, config=man["config"], valve_limit=valve_limit, config_hash=man["config_hash"]
    )
