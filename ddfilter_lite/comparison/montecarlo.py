"""Seeded Monte-Carlo replicas with failure accounting.

Every replica ``i`` draws from its own generator, spawned from one
:class:`numpy.random.SeedSequence`: replica ``i`` gets the same numbers however many
replicas run and in whatever order, so results do not depend on how the work is split.
A replica that raises is counted and reported with its error, never dropped silently, and
never stops the others.

:func:`run_experiment` runs the Chapter 7 replicas in parallel processes (joblib), stores
finished chunks as ``.npz`` arrays and resumes an interrupted run.
"""

from __future__ import annotations

import hashlib
import os
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ddfilter_lite import _checks, thesis_data
from ddfilter_lite.comparison.experiments import array_name

__all__ = ["replica_rngs", "ReplicaRun", "run_replicas", "ExperimentResults", "run_experiment", "run_sweep",
           "load_experiment", "science_sources", "hash_science_sources", "NOT_IN_REPLICAS"]


def replica_rngs(seed, n):
    """``n`` independent generators for replicas ``0..n-1`` of a run seeded by ``seed``.

    Examples
    --------
    The same seed gives the same generators; replicas are independent streams:

    >>> a, b = replica_rngs(7, 2), replica_rngs(7, 2)
    >>> a[0].random() == b[0].random(), a[1].random() == b[0].random()
    (True, False)
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"the number of replicas must be at least 1; got {n}")
    return [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]


@dataclass
class ReplicaRun:
    """Results of :func:`run_replicas`: ``results[i]`` is ``None`` where replica ``i`` failed.

    Examples
    --------
    >>> def draw(rng, i):
    ...     if i == 2:
    ...         raise ValueError("replica 2 fails")
    ...     return rng.normal()
    >>> run = run_replicas(draw, 4, seed=0, progress=False)
    >>> run.n_failed, len(run.ok), run.failures
    (1, 3, [(2, 'ValueError: replica 2 fails')])
    """

    results: list
    failures: list = field(default_factory=list)  # (index, "ExceptionType: message")
    seconds: float = 0.0

    @property
    def n_failed(self):
        return len(self.failures)

    @property
    def ok(self):
        """The results of the replicas that succeeded, in replica order."""
        return [r for r in self.results if r is not None]

    def summary(self):
        text = f"{len(self.results) - self.n_failed} of {len(self.results)} replicas succeeded in {self.seconds:.1f} s"
        if self.failures:
            kinds = {}
            for _, err in self.failures:
                kinds[err.split(":")[0]] = kinds.get(err.split(":")[0], 0) + 1
            text += f"; {self.n_failed} failed (" + ", ".join(f"{k}: {v}" for k, v in kinds.items()) + ")"
        return text


def _replica_block(fn, seeds, start):
    """Replicas ``start .. start + len(seeds) - 1`` of :func:`run_replicas`: (results, failures)."""
    results, failures = [], []
    for i, ss in enumerate(seeds, start):
        try:
            results.append(fn(np.random.default_rng(ss), i))
        except Exception as exc:  # counted and reported, never silent
            results.append(None)
            failures.append((i, f"{type(exc).__name__}: {exc}"))
    return start, results, failures


def run_replicas(fn, n, seed, label="replicas", progress=True, n_workers=1):
    """Run ``fn(rng, i)`` for replicas ``i = 0..n-1``, each with its own seeded generator.

    Replica ``i`` always draws from child ``i`` of ``SeedSequence(seed)`` (:func:`replica_rngs`),
    so the results are the same for any ``n_workers``.

    Parameters
    ----------
    fn : callable
        ``fn(rng, i) -> result``; an exception marks the replica as failed. With
        ``n_workers > 1`` it must be picklable by cloudpickle (functions and lambdas defined in
        a notebook are).
    n : int
    seed : int or sequence of int
    label : str
        Shown in the progress line.
    progress : bool, default True
        Print one progress line to stdout at about every 10 % (not stderr: the book treats
        stderr as a warning).
    n_workers : int, default 1
        Processes (joblib's loky backend); 1 runs in this process.

    Returns
    -------
    ReplicaRun

    Examples
    --------
    >>> import numpy as np
    >>> run = run_replicas(lambda rng, i: rng.normal(), 200, seed=0, progress=False)
    >>> run.n_failed, round(float(np.mean(run.ok)), 1)
    (0, 0.0)
    >>> run_replicas(lambda rng, i: rng.normal(), 3, seed=0, progress=False).results == run.results[:3]
    True
    """
    n = int(n)
    if n < 1:
        raise ValueError(f"the number of replicas must be at least 1; got {n}")
    n_workers = _checks.worker_count(n_workers)
    seeds = np.random.SeedSequence(seed).spawn(n)
    results, failures = [None] * n, []
    start = time.perf_counter()
    size = max(1, n // 10) if n_workers == 1 else max(1, -(-n // (4 * n_workers)))
    blocks = [(s, seeds[s:s + size]) for s in range(0, n, size)]
    if n_workers == 1:
        finished = (_replica_block(fn, ss, s) for s, ss in blocks)
    else:
        from joblib import Parallel, delayed

        finished = Parallel(n_jobs=n_workers, return_as="generator_unordered")(
            delayed(_replica_block)(fn, ss, s) for s, ss in blocks)
    done = 0
    for s, block, fails in finished:
        results[s:s + len(block)] = block
        failures += fails
        done += len(block)
        if progress:
            print(f"{label}: {done}/{n} done, {len(failures)} failed", file=sys.stdout, flush=True)
    return ReplicaRun(results, sorted(failures), time.perf_counter() - start)


# --- Chapter 7: parallel, resumable experiment runs ---------------------------------

def _chunk_path(folder, start, stop):
    return folder / f"replicas_{start:06d}_{stop:06d}.npz"


def _run_chunk(experiment, seeds, start, solutions, folder):
    """Run replicas ``start .. start + len(seeds) - 1`` and store them in one .npz file."""
    from ddfilter_lite.comparison.experiments import replica_layout, run_replica
    from ddfilter_lite.foundations.kalman import steady_state_kalman

    baseline = steady_state_kalman(experiment.model).filter
    layout = replica_layout(experiment)
    n = len(seeds)
    arrays = {k: np.full((n,) + shape, np.nan) for k, shape in layout.items()}
    failed = np.zeros((n, len(solutions)), dtype=bool)
    messages = np.full((n, len(solutions)), "", dtype="<U300")
    for i, ss in enumerate(seeds):
        rng = np.random.default_rng(ss)
        try:
            values, failures = run_replica(experiment, rng, baseline=baseline, solutions=solutions)
        except Exception as exc:  # the simulation itself failed: every solution fails for this replica
            values, failures = {}, {s: f"{type(exc).__name__}: {exc}" for s in solutions}
        for k, v in values.items():
            arrays[k][i] = v
        for j, sol in enumerate(solutions):
            if sol in failures:
                failed[i, j] = True
                messages[i, j] = failures[sol][:300]
    _write_atomic(_chunk_path(folder, start, start + n), index=np.arange(start, start + n), failed=failed,
                  messages=messages, solutions=np.array(solutions), **arrays)
    return start, n, int(failed.any(axis=1).sum())


def _write_atomic(path, **arrays):
    """Store ``arrays`` as ``path`` (.npz) so that the file is either absent or complete.

    The arrays go to a temporary name unique to this process (two runs on one folder never
    share it), are flushed to disk, and the file is then renamed with :func:`os.replace`,
    which is atomic: a run killed at any moment (SIGKILL included) leaves at most a stray
    temporary file, which is never read, and never a truncated chunk.
    """
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **arrays)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


@dataclass
class ExperimentResults:
    """All replicas of one experiment, loaded from storage.

    ``arrays[name]`` has the replicas on axis 0 (see
    :func:`ddfilter_lite.comparison.experiments.replica_layout`); ``failed[:, j]`` and ``messages[:, j]``
    say which replicas failed for ``solutions[j]`` and why. ``seconds`` is the time this run spent computing,
    and ``n_stored`` the replicas it found already stored and did not compute (all of them when a run is reused).

    Examples
    --------
    >>> import numpy as np
    >>> failed = np.array([[False, False], [False, True]])
    >>> messages = np.array([["", ""], ["", "UnstableFilterError: spectral radius 1.2"]])
    >>> res = ExperimentResults("demo", ("Baseline", "Direct"), {"fit_Baseline": np.ones((2, 1)),
    ...                         "fit_Direct": np.array([[0.5], [np.nan]])}, failed, messages)
    >>> res.n, res.fit("Direct").shape, res.failure_counts()
    (2, (2, 1), {'Baseline': {}, 'Direct': {'UnstableFilterError': 1}})
    """

    experiment: str
    solutions: tuple
    arrays: dict
    failed: np.ndarray
    messages: np.ndarray
    seconds: float = 0.0
    n_stored: int = 0

    @property
    def n(self):
        return self.failed.shape[0]

    def fit(self, solution):
        """NRMSE fits of one solution, shape (n_replicas, nz); NaN where it failed."""
        return self.arrays[array_name("fit", solution)]

    def theta(self, solution):
        return self.arrays[array_name("theta", solution)]

    def failure_counts(self):
        """Solution -> {reason (the exception type, e.g. ``UnstableFilterError``): count}."""
        out = {}
        for j, sol in enumerate(self.solutions):
            reasons = {}
            for msg in self.messages[self.failed[:, j], j]:
                key = msg.split(":")[0]  # the exception type: stored as "ErrorType: message"
                reasons[key] = reasons.get(key, 0) + 1
            out[sol] = reasons
        return out


#: Modules of the package that never run inside a replica: they judge or summarize stored
#: numbers (the claims ledger's rules, the evidence of the pages), so editing them keeps the results.
NOT_IN_REPLICAS = ("claims.py", "comparison/evidence_*.py")

# Data files (in thesis_data.data_dir()) that no replica reads: the claims' text and the figure registry's
# captions. Every other data file (the experiments' definitions, data/ch07_*.json) enters the fingerprint.
_DATA_NOT_IN_REPLICAS = ("claims.json", "thesis_figures.json")


def science_sources():
    """The files that produce the Monte-Carlo numbers: the modules of ``ddfilter_lite`` and its data files.

    The modules first, then the JSON files of the thesis data folder
    (:func:`~ddfilter_lite.thesis_data.data_dir`, e.g. ``data/ch07_univariate.json``, which defines
    the experiments). The book's tooling (``booktools``: build, figures, export, site check) lives
    outside the package; the modules of :data:`NOT_IN_REPLICAS` only read stored results, and the
    claims' and figures' registries (``data/claims.json``, ``data/thesis_figures.json``) hold text;
    editing any of these never invalidates stored results.

    Examples
    --------
    >>> names = [p.name for p in science_sources()]
    >>> "kalman.py" in names, "claims.py" in names
    (True, False)
    >>> "ch07_univariate.json" in names, "claims.json" in names
    (True, False)
    """
    root = Path(__file__).resolve().parents[1]
    skip = {p for pattern in NOT_IN_REPLICAS for p in root.glob(pattern)}
    modules = sorted((p for p in root.rglob("*.py") if p not in skip), key=lambda p: p.relative_to(root).as_posix())
    data = sorted(p for p in thesis_data.data_dir().glob("*.json") if p.name not in _DATA_NOT_IN_REPLICAS)
    return modules + data


def hash_science_sources(h):
    """Feed every file of :func:`science_sources` (its path in the package or the data folder, and its bytes)
    into hash ``h``.

    Examples
    --------
    >>> import hashlib
    >>> a = hash_science_sources(hashlib.sha256()).hexdigest()
    >>> a == hash_science_sources(hashlib.sha256()).hexdigest(), len(a)
    (True, 64)
    """
    root = Path(__file__).resolve().parents[1]
    for src in science_sources():
        key = src.relative_to(root).as_posix() if src.is_relative_to(root) else f"data/{src.name}"
        h.update(key.encode())
        h.update(src.read_bytes())
    return h


def _fingerprint(experiment, seed, solutions):
    """A key for stored results: the experiment (its arrays), the seed, the solutions and the science code and data."""
    h = hashlib.sha256()
    h.update(repr((experiment.name, experiment.n_id, experiment.n_vl, seed, tuple(solutions),
                   experiment.direct_barrier, experiment.filter_start)).encode())
    model = experiment.model
    for arr in (model.A, model.B, model.C, model.Q, model.R, experiment.Sigma_e):
        h.update(np.ascontiguousarray(arr).tobytes())
    if experiment.u is not None:
        h.update(np.ascontiguousarray(experiment.u).tobytes())
    return hash_science_sources(h).hexdigest()[:16]


def run_experiment(experiment, n_mc, seed, results_dir, n_workers=1, chunk_size=50, solutions=None,
                   progress=True, client=None):
    """Run (or resume) ``n_mc`` replicas of an experiment in parallel and load the results.

    Replica ``i`` always uses child ``i`` of ``SeedSequence(seed)``, so the results are the
    same for any ``n_workers`` and any chunking. Finished chunks are stored as ``.npz``
    files (no pickles) under ``results_dir/<experiment>-<fingerprint>/``; the fingerprint
    covers the experiment, the seed and the package's source and data files
    (:func:`science_sources`), so changed code or data never reuses old results, and an interrupted run resumes with the chunks it had finished.

    Parameters
    ----------
    experiment : Experiment
    n_mc : int
    seed : int
    results_dir : path
    n_workers : int, default 1
        Processes (joblib's loky backend); 1 runs in this process.
    chunk_size : int, default 50
    solutions : sequence of str, optional
        Default: all of :data:`ddfilter_lite.comparison.experiments.SOLUTIONS`.
    progress : bool
        Print a line per finished chunk (stdout).
    client : distributed.Client, optional
        Run the chunks on a Dask cluster instead (``n_workers`` is then ignored). The seeds
        travel with the chunks, so the results are the same as on local processes.

    Returns
    -------
    ExperimentResults

    Examples
    --------
    A second call reuses the stored chunks and returns the same numbers:

    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=300, n_vl=300)
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     res = run_experiment(experiment, 4, 1, folder, chunk_size=2, solutions=("Baseline", "Direct ARX"), progress=False)
    ...     again = run_experiment(experiment, 4, 1, folder, chunk_size=2, solutions=("Baseline", "Direct ARX"), progress=False)
    >>> res.n, res.solutions, bool(np.array_equal(res.fit("Direct ARX"), again.fit("Direct ARX")))
    (4, ('Baseline', 'Direct ARX'), True)
    """
    from joblib import Parallel, delayed

    from ddfilter_lite.comparison.experiments import SOLUTIONS

    solutions = tuple(solutions or SOLUTIONS)
    n_mc = int(n_mc)
    if n_mc < 1:
        raise ValueError(f"n_mc must be at least 1; got {n_mc}")
    folder = Path(results_dir) / f"{experiment.name}-{_fingerprint(experiment, seed, solutions)}"
    folder.mkdir(parents=True, exist_ok=True)
    seeds = np.random.SeedSequence(seed).spawn(n_mc)
    starts = list(range(0, n_mc, chunk_size))
    todo = [s for s in starts if not _chunk_path(folder, s, min(s + chunk_size, n_mc)).is_file()]
    done = n_mc - sum(min(s + chunk_size, n_mc) - s for s in todo)
    if progress and done:
        print(f"{experiment.name}: resuming, {done} of {n_mc} replicas already stored in {folder.name}", flush=True)
    start_time = time.perf_counter()
    if todo:
        stops = {s: min(s + chunk_size, n_mc) for s in todo}
        if client is not None:
            from distributed import as_completed

            futures = [client.submit(_run_chunk, experiment, seeds[s:stops[s]], s, solutions, folder, pure=False)
                       for s in todo]
            finished = (f.result() for f in as_completed(futures))
        elif n_workers != 1:
            jobs = (delayed(_run_chunk)(experiment, seeds[s:stops[s]], s, solutions, folder) for s in todo)
            finished = Parallel(n_jobs=n_workers, return_as="generator_unordered")(jobs)
        else:
            finished = (_run_chunk(experiment, seeds[s:stops[s]], s, solutions, folder) for s in todo)
        failed_total = 0
        for _, n, n_failed in finished:
            done += n
            failed_total += n_failed
            if progress:
                print(f"{experiment.name}: {done}/{n_mc} replicas, {failed_total} with a failed solution "
                      f"({time.perf_counter() - start_time:.0f} s)", flush=True)
    n_stored = n_mc - sum(min(s + chunk_size, n_mc) - s for s in todo)
    return load_experiment(folder, experiment.name, n_mc, chunk_size, seconds=time.perf_counter() - start_time,
                           n_stored=n_stored)


def load_experiment(folder, name, n_mc, chunk_size, seconds=0.0, n_stored=None):
    """Load the stored chunks of one run (see :func:`run_experiment`); ``n_stored`` defaults to all ``n_mc``.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=300, n_vl=300)
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     res = run_experiment(experiment, 2, 1, folder, solutions=("Baseline",), progress=False)
    ...     stored = next(Path(folder).iterdir())
    ...     loaded = load_experiment(stored, "demo", 2, 50)
    >>> bool(np.array_equal(loaded.fit("Baseline"), res.fit("Baseline")))
    True
    """

    folder = Path(folder)
    parts = []
    for s in range(0, n_mc, chunk_size):
        path = _chunk_path(folder, s, min(s + chunk_size, n_mc))
        if not path.is_file():
            raise FileNotFoundError(f"chunk {path.name} of {name} is missing: run run_experiment to complete it")
        with np.load(path, allow_pickle=False) as f:
            parts.append({k: f[k] for k in f.files})
    solutions = tuple(str(s) for s in parts[0]["solutions"])
    keys = [k for k in parts[0] if k not in ("index", "failed", "messages", "solutions")]
    arrays = {k: np.concatenate([p[k] for p in parts]) for k in keys}
    failed = np.concatenate([p["failed"] for p in parts])
    messages = np.concatenate([p["messages"] for p in parts])
    return ExperimentResults(name, solutions, arrays, failed, messages, seconds,
                             int(n_mc if n_stored is None else n_stored))


def run_sweep(make_experiment, sizes, n_mc, seed, results_dir, **options):
    """Run (or resume) one experiment per identification size: the N_ID sweep of the book's Chapter 7.3.

    Size ``n`` runs ``make_experiment(n)`` with :func:`run_experiment` and the seed
    ``[*seed, n]``, so each size has its own replica streams and adding a size leaves the others'
    results unchanged.

    Parameters
    ----------
    make_experiment : callable
        ``make_experiment(n) -> Experiment`` for an identification size ``n``.
    sizes : sequence of int
    n_mc : int
        Replicas per size.
    seed : int or sequence of int
    results_dir : str or Path
    **options
        Passed to :func:`run_experiment` (``n_workers``, ``chunk_size``, ``client``, ``progress``, ...).

    Returns
    -------
    dict
        ``{n: ExperimentResults}`` in the order of ``sizes``.

    Raises
    ------
    ValueError
        When ``sizes`` is empty or repeats a size.

    Examples
    --------
    >>> import tempfile
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     out = run_sweep(lambda n: univariate_experiment("E6", n_id=n), [100, 200], 2, seed=[1, 2],
    ...                     results_dir=tmp, solutions=("Baseline",), progress=False)
    >>> sorted(out), out[200].n
    ([100, 200], 2)
    """
    sizes = [int(n) for n in sizes]
    if not sizes or len(set(sizes)) != len(sizes):
        raise ValueError(f"sizes must be a non-empty sequence of distinct sizes; got {sizes}")
    base = [int(s) for s in np.atleast_1d(seed)]
    return {n: run_experiment(make_experiment(n), n_mc, seed=[*base, n], results_dir=results_dir, **options)
            for n in sizes}
