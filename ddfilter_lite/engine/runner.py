"""The one Monte-Carlo loop: replicas by index, blocks, verified storage, resume, workers, progress.

A run is a *kernel* called once per replica, ``kernel(rng, i) -> (values, failures)``:
``values`` a dict of numbers and arrays, ``failures`` a dict ``{solution: "ErrorType: message"}``
for the named solutions that failed in this replica (``kernel.solutions``; a study has none,
and returns ``{}``). A kernel that raises fails the whole replica, with its exception's type
and message; it never stops the others.

:func:`run_stored` runs the replicas of ``0 .. n_mc - 1`` that are not stored yet, in blocks
of ``block_size`` consecutive indices, stores each block (:mod:`~ddfilter_lite.engine.blocks`)
and loads every replica from verified storage (:mod:`~ddfilter_lite.engine.store`);
:func:`map_replicas` runs a function over replicas without storing anything (the in-memory
studies of Chapters 5 and 6, and the re-scoring of stored filters). Both draw replica ``i`` from
:func:`~ddfilter_lite.engine.seeds.replica_seed` and run on one of the
:mod:`~ddfilter_lite.engine.backends`, so the results are the same for any workers, blocks and
order, bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

from ddfilter_lite import _checks
from ddfilter_lite.engine.backends import one_blas_thread, run_tasks
from ddfilter_lite.engine.blocks import block_name, run_sizes, write_block
from ddfilter_lite.engine.compiling import compile_notice
from ddfilter_lite.engine.environment import environment_digest, hash_science_sources, numeric_environment
from ddfilter_lite.engine.results import Results
from ddfilter_lite.engine.seeds import replica_seed, seed_entropy
from ddfilter_lite.engine.store import RunStore

__all__ = ["run_stored", "map_replicas", "load_run", "run_fingerprint", "MESSAGE_LENGTH"]

#: Stored failure messages keep at most this many characters.
MESSAGE_LENGTH = 300
_VALUE = "v_"   # prefix of a replica value's array in a block (beside "failed" and "messages")


def _replicas(fn, entropy, start, stop, catch=True):
    """``[(value, error)]`` of replicas ``start .. stop - 1``: ``fn(rng, i)`` or the exception's text."""
    rows = []
    # the same bits in any process, and no oversubscription; a cold numba cache is announced
    with one_blas_thread(), compile_notice():
        for i in range(start, stop):
            rng = np.random.default_rng(replica_seed(entropy, i))
            if not catch:
                rows.append((fn(rng, i), None))
                continue
            try:
                rows.append((fn(rng, i), None))
            except Exception as exc:  # counted and kept with its type and message, never silent
                rows.append((None, f"{type(exc).__name__}: {exc}"))
    return rows


def _stack(rows, solutions, layout):
    """The arrays of a block: ``v_<key>`` (NaN where a replica has no value), ``failed`` and ``messages``."""
    n = len(rows)
    if layout is None:
        layout = {}
        for out, _ in rows:
            for key, value in (out[0] if out is not None else {}).items():
                layout.setdefault(key, np.shape(value))
    arrays = {_VALUE + k: np.full((n,) + tuple(shape), np.nan) for k, shape in sorted(layout.items())}
    shape = (n, len(solutions)) if solutions else (n,)
    failed = np.zeros(shape, dtype=bool)
    messages = np.full(shape, "", dtype=f"<U{MESSAGE_LENGTH}")
    for i, (out, error) in enumerate(rows):
        values, failures = out if out is not None else ({}, {})
        for key, value in values.items():
            arrays[_VALUE + key][i] = value
        if error is not None:
            failed[i], messages[i] = True, error[:MESSAGE_LENGTH]
        for j, sol in enumerate(solutions):
            if sol in failures:
                failed[i, j], messages[i, j] = True, failures[sol][:MESSAGE_LENGTH]
    return {**arrays, "failed": failed, "messages": messages}


def _store_block(kernel, entropy, start, stop, folder, meta):
    """Compute replicas ``start .. stop - 1`` of ``kernel`` and store them as one block (in a worker)."""
    arrays = _stack(_replicas(kernel, entropy, start, stop), tuple(kernel.solutions), kernel.layout())
    # the environment the block was computed in: this worker's (a Dask worker may run elsewhere)
    write_block(folder, start, stop, arrays, {**meta, "environment": numeric_environment()})
    return start, stop, int(arrays["failed"].reshape(stop - start, -1).any(axis=1).sum())


def _map_block(fn, entropy, start, stop, catch):
    return start, _replicas(fn, entropy, start, stop, catch)


def _pieces(missing, size):
    """The blocks that cover the ``missing`` ranges: at most ``size`` replicas, on the grid of ``size``."""
    for r in missing:
        s = r.start
        while s < r.stop:
            e = min((s // size + 1) * size, r.stop)
            yield s, e
            s = e


def run_fingerprint(name, entropy, solutions, definition, extra=b""):
    """``(science, fingerprint)`` of a stored run: 16 hex digits each.

    ``science`` covers the run's name, seed (normal form), solutions and definition (JSON), the
    ``extra`` bytes (arrays, pickled arguments) and the science package's sources and data;
    ``fingerprint`` adds the numeric environment
    (:func:`~ddfilter_lite.engine.environment.environment_digest`): the folder of a run is
    ``<name>-<fingerprint>``.

    Examples
    --------
    >>> a = run_fingerprint("demo", 1, (), {"n": 3})
    >>> a == run_fingerprint("demo", 1, (), {"n": 3}), a == run_fingerprint("demo", (1, 2), (), {"n": 3})
    (True, False)
    """
    h = hashlib.sha256()
    h.update(json.dumps({"name": name, "seed": entropy, "solutions": list(solutions), "definition": definition},
                        sort_keys=True, default=str).encode())
    h.update(extra)
    science = hash_science_sources(h).hexdigest()[:16]
    return science, hashlib.sha256(f"{science}|{environment_digest()}".encode()).hexdigest()[:16]


def run_stored(kernel, n_mc, seed, results_dir, *, name, definition, extra=b"", block_size=50, n_workers=1,
               client=None, progress=True, mix_environments=False):
    """Run (or resume) replicas ``0 .. n_mc - 1`` of ``kernel``, stored by index, and load them verified.

    Parameters
    ----------
    kernel : callable
        ``kernel(rng, i) -> (values, failures)``, picklable, with ``kernel.solutions`` (a tuple of
        names, empty for a study) and ``kernel.layout()`` (``{key: shape}`` of the values, or ``None``
        to take them from the replicas).
    n_mc : int
        Replicas (at least 1).
    seed : int or sequence of int
        Not ``None``: a stored run must be reproducible.
    results_dir : str or path
        Not ``None``. The run is stored in ``results_dir/<name>-<fingerprint>/`` (:func:`run_fingerprint`).
    name : str
    definition : dict
        JSON-ready description of what the kernel computes (it enters the fingerprint and the manifest).
    extra : bytes
        More of the definition, for the fingerprint only (arrays, pickled arguments).
    block_size : int, default 50
        Replicas per stored block; any size reuses every replica already stored.
    n_workers : int, default 1
    client : distributed.Client, optional
    progress : bool
        A line per finished block on stdout.
    mix_environments : bool, default False
        Accept stored blocks computed in another numeric environment.

    Returns
    -------
    Results

    Examples
    --------
    >>> import tempfile
    >>> class Draw:
    ...     solutions = ()
    ...     def layout(self):
    ...         return None
    ...     def __call__(self, rng, i):
    ...         return {"x": rng.normal()}, {}
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     a = run_stored(Draw(), 5, 3, folder, name="demo", definition={}, block_size=2, progress=False)
    ...     b = run_stored(Draw(), 5, 3, folder, name="demo", definition={}, block_size=4, progress=False)
    >>> a.n, b.n_stored, bool((a["x"] == b["x"]).all())
    (5, 5, True)
    """
    n_mc, block_size, n_workers = run_sizes(n_mc, block_size, n_workers, client)
    entropy = seed_entropy(seed)
    if not isinstance(results_dir, (str, os.PathLike)) or not str(results_dir):
        raise TypeError(f"results_dir must be the folder to store the run in (a str or path, e.g. "
                        f"'montecarlo_results'); got {results_dir!r}")
    solutions = tuple(kernel.solutions)
    science, fingerprint = run_fingerprint(name, entropy, solutions, definition, extra)
    folder = Path(results_dir) / f"{name}-{fingerprint}"
    folder.mkdir(parents=True, exist_ok=True)
    env = numeric_environment()
    # the seed as JSON holds it (a list for several entries), so a block's record compares equal
    identity = {"name": name, "seed": list(entropy) if isinstance(entropy, tuple) else entropy, "science": science,
                "environment": env}
    store = RunStore(folder, identity, mix_environments=mix_environments)
    meta = {**identity, "fingerprint": fingerprint, "solutions": list(solutions)}
    start_time = time.perf_counter()
    blocks, missing = store.scan(n_mc)
    n_stored = n_mc - sum(len(r) for r in missing)
    if progress and n_stored:
        print(f"{name}: resuming, {n_stored} of {n_mc} replicas already stored in {folder.name}", flush=True)
    done, failed_total, claimed = n_stored, 0, set()
    try:
        while missing:
            deferred = []

            def tasks(missing=missing, deferred=deferred):
                for s, e in _pieces(missing, block_size):
                    if not store.claim(s, e):
                        deferred.append((s, e))   # another run computes it now
                        continue
                    claimed.add((s, e))
                    path = folder / block_name(s, e)
                    if path.exists() and store.verified(path) is not None:   # finished by another run meanwhile
                        store.release(s, e)
                        claimed.discard((s, e))
                        continue
                    yield kernel, entropy, s, e, folder, meta

            for s, e, n_failed in run_tasks(_store_block, tasks(), n_workers, client):
                store.release(s, e)
                claimed.discard((s, e))
                done += e - s
                failed_total += n_failed
                if progress:
                    print(f"{name}: {done}/{n_mc} replicas, {failed_total} with a failure "
                          f"({time.perf_counter() - start_time:.0f} s)", file=sys.stdout, flush=True)
            while any(store.held(s, e) for s, e in deferred):   # wait for the other run's blocks
                time.sleep(0.2)
            computed = len(store.rejected)
            blocks, missing = store.scan(n_mc)
            if len(store.rejected) > computed:   # blocks computed just now fail: computing again cannot help
                name_, reason = store.rejected[-1]
                raise RuntimeError(f"{name}: the block {name_} computed by this run's workers is rejected: {reason}; "
                                   "run the workers in this process's numeric environment, or pass "
                                   "mix_environments=True")
    finally:
        for s, e in list(claimed):
            store.release(s, e)
    store.write_manifest(blocks, {"solutions": list(solutions), **definition}, n_mc)
    return _assemble(blocks, n_mc, name, solutions, time.perf_counter() - start_time, n_stored)


def _assemble(blocks, n, name, solutions, seconds, n_stored):
    keys = sorted({k for b in blocks for k in b.arrays if k.startswith(_VALUE)})
    shapes = {k: next(b.arrays[k].shape[1:] for b in blocks if k in b.arrays) for k in keys}
    parts, pos = [], 0
    for b in sorted(blocks, key=lambda b: b.start):
        lo, hi = max(b.start, pos), min(b.stop, n)
        if hi <= lo:
            continue
        rows = slice(lo - b.start, hi - b.start)
        parts.append({k: (b.arrays[k][rows] if k in b.arrays else np.full((hi - lo,) + shapes[k], np.nan))
                      for k in (*keys, "failed", "messages")})
        pos = hi
    if pos != n:
        raise RuntimeError(f"{name}: replicas {pos}..{n - 1} are not stored")  # never: the loop above fills them
    arrays = {k[len(_VALUE):]: np.concatenate([p[k] for p in parts]) for k in keys}
    return Results(name, solutions, arrays, np.concatenate([p["failed"] for p in parts]),
                   np.concatenate([p["messages"] for p in parts]), seconds, int(n_stored))


def load_run(folder, n=None, mix_environments=False):
    """The stored replicas ``0 .. n - 1`` of the run in ``folder`` (default: as many as its manifest says), verified.

    The run's identity (name, seed, fingerprint of its science) is read from ``manifest.json``;
    every block must match it and this process's numeric environment (unless ``mix_environments``).

    Raises
    ------
    FileNotFoundError
        When the folder has no manifest, or some of the replicas are not stored (named).

    Examples
    --------
    >>> import tempfile
    >>> class Draw:
    ...     solutions = ()
    ...     def layout(self):
    ...         return None
    ...     def __call__(self, rng, i):
    ...         return {"x": rng.normal()}, {}
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     a = run_stored(Draw(), 4, 3, folder, name="demo", definition={}, progress=False)
    ...     b = load_run(next(Path(folder).iterdir()))
    >>> b.name, bool((a["x"] == b["x"]).all())
    ('demo', True)
    """
    folder = Path(folder)
    path = folder / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"{folder} has no manifest.json: not the folder of a stored run")
    manifest = json.loads(path.read_text(encoding="utf-8"))
    identity = {"name": manifest["run"], "seed": manifest["seed"], "science": manifest["science"], "environment": numeric_environment()}
    n = int(manifest["replicas_requested_last"] if n is None else _checks.count(n, "n"))
    store = RunStore(folder, identity, mix_environments=mix_environments)
    blocks, missing = store.scan(n)
    if missing:
        raise FileNotFoundError(f"replicas {', '.join(f'{r.start}..{r.stop - 1}' for r in missing)} of "
                                f"{identity['name']} are not stored in {folder}: run it again to complete them")
    solutions = tuple(manifest["definition"].get("solutions", ()))
    return _assemble(blocks, n, identity["name"], solutions, 0.0, n)


def map_replicas(fn, n, seed, *, n_workers=1, client=None, block_size=None, catch=True, progress=False,
                 label="replicas"):
    """``fn(rng, i)`` for replicas ``i = 0 .. n - 1``, nothing stored: ``(results, failures, seconds)``.

    ``results[i]`` is ``fn``'s value (``None`` where it raised, when ``catch``), ``failures`` the sorted
    ``(i, "ErrorType: message")`` of the replicas that raised; with ``catch=False`` the first exception is
    raised here. ``block_size`` defaults to a tenth of the replicas in one process and a quarter of a
    worker's share with several.

    Examples
    --------
    >>> results, failures, _ = map_replicas(lambda rng, i: i * 10, 3, seed=0)
    >>> results, failures
    ([0, 10, 20], [])
    """
    n = _checks.count(n, "the number of replicas")
    n_workers = _checks.worker_count(n_workers)
    entropy = seed_entropy(seed)
    if block_size is None:
        block_size = max(1, n // 10) if n_workers == 1 and client is None else max(1, -(-n // (4 * n_workers)))
    block_size = _checks.count(block_size, "block_size")
    start_time = time.perf_counter()
    results, failures, done = [None] * n, [], 0
    tasks = ((fn, entropy, s, min(s + block_size, n), catch) for s in range(0, n, block_size))
    for s, rows in run_tasks(_map_block, tasks, n_workers, client):
        for i, (value, error) in enumerate(rows, s):
            results[i] = value
            if error is not None:
                failures.append((i, error))
        done += len(rows)
        if progress:
            print(f"{label}: {done}/{n} done, {len(failures)} failed", file=sys.stdout, flush=True)
    return results, sorted(failures), time.perf_counter() - start_time
