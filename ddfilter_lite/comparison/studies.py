"""Seeded, resumable Monte-Carlo studies of any replica function (the studies beyond the thesis).

:func:`~ddfilter_lite.comparison.montecarlo.run_experiment` runs Chapter 7's fixed set of
solutions; :func:`run_study` runs any module-level replica function
``replica(*args, rng) -> dict`` of numbers and arrays with the same guarantees:

* replica ``i`` draws from child ``i`` of ``SeedSequence(seed)``, so the results are the same
  for any number of workers, any chunk size and any order (bit-identical);
* a replica that raises is counted and kept with its message (its row is NaN), never dropped;
* finished chunks are stored as ``.npz`` under ``results_dir/<name>-<fingerprint>/`` and an
  interrupted run resumes with them; the fingerprint covers the study's name, the replica
  function, its arguments, the seed and the source and data of the science package
  (:func:`~ddfilter_lite.comparison.montecarlo.science_sources`), so changed code or experiment
  data never reuses stale results;
* a progress line per finished chunk.
"""

from __future__ import annotations

import hashlib
import pickle
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ddfilter_lite.comparison.montecarlo import hash_science_sources

__all__ = ["StudyResults", "run_study", "cluster_client"]


def cluster_client(scheduler):
    """A Dask client connected to the existing cluster at ``scheduler`` (``"tcp://host:port"``); None for none.

    The notebooks' ``scheduler`` parameter goes through here: ``None`` (the default) runs the
    replicas in local processes, an address runs them on that cluster's workers.

    Returns
    -------
    distributed.Client or None
        ``None`` when ``scheduler`` is ``None`` or ``""``.

    Raises
    ------
    ValueError
        When ``scheduler`` is not a string with ``"://"``.

    Examples
    --------
    >>> print(cluster_client(None))
    None
    >>> cluster_client("localhost")
    Traceback (most recent call last):
        ...
    ValueError: scheduler must be a Dask scheduler address such as 'tcp://127.0.0.1:8786'; got 'localhost'
    """
    if scheduler in (None, ""):
        return None
    if not isinstance(scheduler, str) or "://" not in scheduler:
        raise ValueError(f"scheduler must be a Dask scheduler address such as 'tcp://127.0.0.1:8786'; got {scheduler!r}")
    from distributed import Client

    return Client(scheduler, timeout=30)


@dataclass
class StudyResults:
    """All replicas of one study: ``arrays[key]`` has the replicas on axis 0 (NaN where a replica failed).

    Attributes
    ----------
    name : str
    arrays : dict of str to ndarray
        One array per key the replica returned, replicas on axis 0; also ``results[key]``.
    failed : ndarray of bool, shape (n_mc,)
    messages : ndarray of str, shape (n_mc,)
        ``"ExceptionType: message"`` (at most 300 characters) where a replica failed, else ``""``.
    seconds : float
        Wall time of this call (stored chunks cost nothing).

    Examples
    --------
    >>> import numpy as np
    >>> sr = StudyResults("demo", {"x": np.array([1.0, np.nan])}, np.array([False, True]),
    ...                   np.array(["", "ValueError: no"]))
    >>> sr.n, sr.n_failed, sr.failure_counts(), float(sr["x"][0])
    (2, 1, {'ValueError': 1}, 1.0)
    """

    name: str
    arrays: dict
    failed: np.ndarray
    messages: np.ndarray
    seconds: float = 0.0

    @property
    def n(self):
        """Number of replicas."""
        return self.failed.size

    @property
    def n_failed(self):
        """Number of replicas that raised."""
        return int(self.failed.sum())

    def failure_counts(self):
        """Exception type -> count, as a dict of str to int."""
        out = {}
        for msg in self.messages[self.failed]:
            key = msg.split(":")[0]
            out[key] = out.get(key, 0) + 1
        return out

    def __getitem__(self, key):
        return self.arrays[key]


def _fingerprint(name, replica, args, seed):
    h = hashlib.sha256()
    h.update(repr((name, replica.__module__, replica.__qualname__, seed)).encode())
    h.update(pickle.dumps(args, protocol=4))
    return hash_science_sources(h).hexdigest()[:16]


def _chunk_path(folder, start, stop):
    return folder / f"replicas_{start:06d}_{stop:06d}.npz"


def _run_chunk(replica, args, seeds, start, folder):
    from threadpoolctl import threadpool_limits

    n = len(seeds)
    rows, failed, messages = [None] * n, np.zeros(n, bool), np.full(n, "", dtype="<U300")
    with threadpool_limits(1):     # one BLAS thread: the same bits in any process, and no oversubscription
        for i, ss in enumerate(seeds):
            try:
                rows[i] = replica(*args, np.random.default_rng(ss))
            except Exception as exc:   # counted and stored with its message, never silent
                failed[i], messages[i] = True, f"{type(exc).__name__}: {exc}"[:300]
    keys = sorted({k for r in rows if r is not None for k in r})
    arrays = {}
    for k in keys:
        shape = next(np.shape(r[k]) for r in rows if r is not None and k in r)
        arrays[f"v_{k}"] = np.stack([np.asarray(r[k], float) if r is not None and k in r else np.full(shape, np.nan)
                                     for r in rows])
    path = _chunk_path(folder, start, start + n)
    tmp = path.with_suffix(".tmp.npz")
    np.savez(tmp, failed=failed, messages=messages, **arrays)
    tmp.replace(path)   # atomic: a killed run never leaves a half-written chunk
    return n, int(failed.sum())


def run_study(name, replica, n_mc, seed, results_dir, *, args=(), n_workers=1, chunk_size=50, progress=True,
              client=None):
    """Run (or resume) ``n_mc`` replicas of ``replica(*args, rng)`` and load them.

    Parameters
    ----------
    name : str
        The study's name (its storage folder starts with it).
    replica : callable
        A module-level function (picklable, for worker processes) returning a dict of numbers or
        arrays with the same keys and shapes in every replica.
    n_mc : int
    seed : int or sequence of int
    results_dir : path
    args : tuple
        Leading arguments of ``replica``; they enter the fingerprint.
    n_workers : int, default 1
        Processes (joblib's loky backend); 1 runs in this process.
    chunk_size : int, default 50
    progress : bool
        A line per finished chunk on stdout.
    client : distributed.Client, optional
        Run the chunks on a Dask cluster instead (``n_workers`` is then ignored; see
        :func:`cluster_client`). The seeds travel with the chunks, so the results are the
        local ones, bit for bit; ``results_dir`` must be a folder every worker can write to.

    Returns
    -------
    StudyResults

    Raises
    ------
    ValueError
        When ``n_mc`` or ``chunk_size`` is below 1.
    TypeError
        When ``replica`` is not a module-level function.

    Examples
    --------
    >>> import tempfile
    >>> import numpy as np
    >>> def mean_of_draws(n, rng):
    ...     return {"mean": rng.normal(size=n).mean()}
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     res = run_study("demo", mean_of_draws, 100, 0, folder, args=(400,), progress=False)
    >>> res.n, res.n_failed, res["mean"].shape, round(float(np.std(res["mean"])), 2), round(float(1 / np.sqrt(400)), 2)
    (100, 0, (100,), 0.05, 0.05)
    """
    from joblib import Parallel, delayed

    n_mc, chunk_size = int(n_mc), int(chunk_size)
    if n_mc < 1 or chunk_size < 1:
        raise ValueError(f"n_mc and chunk_size must be at least 1; got {n_mc} and {chunk_size}")
    if not callable(replica) or "<locals>" in replica.__qualname__ or replica.__name__ == "<lambda>":
        raise TypeError("replica must be a module-level function (workers import it by name)")
    folder = Path(results_dir) / f"{name}-{_fingerprint(name, replica, args, seed)}"
    folder.mkdir(parents=True, exist_ok=True)
    seeds = np.random.SeedSequence(seed).spawn(n_mc)
    starts = list(range(0, n_mc, chunk_size))
    stops = {s: min(s + chunk_size, n_mc) for s in starts}
    todo = [s for s in starts if not _chunk_path(folder, s, stops[s]).is_file()]
    done = n_mc - sum(stops[s] - s for s in todo)
    if progress and done:
        print(f"{name}: resuming, {done} of {n_mc} replicas already stored in {folder.name}", flush=True)
    t0 = time.perf_counter()
    if todo:
        if client is not None:
            from distributed import as_completed

            futures = [client.submit(_run_chunk, replica, args, seeds[s:stops[s]], s, folder, pure=False)
                       for s in todo]
            finished = (f.result() for f in as_completed(futures))
        elif n_workers != 1:
            jobs = (delayed(_run_chunk)(replica, args, seeds[s:stops[s]], s, folder) for s in todo)
            finished = Parallel(n_jobs=n_workers, return_as="generator_unordered")(jobs)
        else:
            finished = (_run_chunk(replica, args, seeds[s:stops[s]], s, folder) for s in todo)
        n_failed = 0
        for n, f in finished:
            done += n
            n_failed += f
            if progress:
                print(f"{name}: {done}/{n_mc} replicas, {n_failed} failed ({time.perf_counter() - t0:.0f} s)",
                      flush=True)
    parts = []
    for s in starts:
        with np.load(_chunk_path(folder, s, stops[s]), allow_pickle=False) as f:
            parts.append({k: f[k] for k in f.files})
    keys = sorted({k for p in parts for k in p if k.startswith("v_")})
    shapes = {k: next(p[k].shape[1:] for p in parts if k in p) for k in keys}
    arrays = {k[2:]: np.concatenate([p[k] if k in p else np.full((p["failed"].size,) + shapes[k], np.nan)
                                     for p in parts]) for k in keys}
    return StudyResults(name, arrays, np.concatenate([p["failed"] for p in parts]),
                        np.concatenate([p["messages"] for p in parts]), time.perf_counter() - t0)
