"""Seeded Monte-Carlo replicas with failure accounting: the Chapter 7 runs and the in-memory studies.

Thin adapters over the engine (:mod:`ddfilter_lite.engine`): every replica ``i`` draws from
its own generator, child ``i`` of ``numpy.random.SeedSequence(seed)``, so it gets the same
numbers however many replicas run, in whatever blocks and order. A replica that raises is
counted and reported with its error, never dropped silently, and never stops the others.

:func:`run_experiment` runs the Chapter 7 replicas (in parallel processes or on a Dask
cluster), stores them by replica index in verified blocks and resumes an interrupted run;
:func:`run_replicas` runs any replica function in memory (Chapters 5 and 6).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ddfilter_lite import _checks
from ddfilter_lite.comparison.experiments import Experiment, ExperimentReplica, check_solutions
from ddfilter_lite.engine.blocks import run_sizes
from ddfilter_lite.engine.results import Results
from ddfilter_lite.engine.runner import load_run, map_replicas, run_fingerprint, run_stored
from ddfilter_lite.engine.seeds import replica_seed, seed_entropy

__all__ = ["replica_rngs", "ReplicaRun", "run_replicas", "ExperimentResults", "run_experiment", "run_sweep",
           "load_experiment", "experiment_run_folder"]

def replica_rngs(seed, n):
    """``n`` independent generators for replicas ``0..n-1`` of a run seeded by ``seed``.

    Generator ``i`` is the one replica ``i`` of every run draws from
    (:func:`~ddfilter_lite.engine.seeds.replica_seed`).

    Examples
    --------
    The same seed gives the same generators; replicas are independent streams:

    >>> a, b = replica_rngs(7, 2), replica_rngs(7, 2)
    >>> a[0].random() == b[0].random(), a[1].random() == b[0].random()
    (True, False)
    """
    n = _checks.count(n, "the number of replicas")
    entropy = seed_entropy(seed)
    return [np.random.default_rng(replica_seed(entropy, i)) for i in range(n)]


#: The results of a Chapter 7 run: the engine's one results type
#: (:class:`~ddfilter_lite.engine.results.Results`), with a failure per replica and solution.
ExperimentResults = Results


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


def run_replicas(fn, n, seed, label="replicas", progress=True, n_workers=1):
    """Run ``fn(rng, i)`` for replicas ``i = 0..n-1``, each with its own seeded generator, in memory.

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
        Worker processes (:mod:`ddfilter_lite.engine.backends`); 1 runs in this process.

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
    if not callable(fn):
        raise TypeError(f"fn must be a function fn(rng, i); got {type(fn).__name__}")
    results, failures, seconds = map_replicas(fn, n, seed, n_workers=n_workers, progress=progress, label=label)
    return ReplicaRun(results, failures, seconds)


def run_experiment(experiment, n_mc, seed, results_dir, n_workers=1, chunk_size=None, solutions=None,
                   progress=True, client=None, mix_environments=False):
    """Run (or resume) ``n_mc`` replicas of an experiment in parallel and load the results, verified.

    Replica ``i`` always uses child ``i`` of ``SeedSequence(seed)``, so the results are the
    same for any ``n_workers`` and any block size. Replicas are stored by index in blocks
    (:mod:`ddfilter_lite.engine.blocks`, ``.npz``, no pickles) under
    ``results_dir/<experiment>-<fingerprint>/``; the fingerprint covers the experiment, the seed
    (an int and its one-element list are one seed), the solutions, the package's source and data
    files (:func:`~ddfilter_lite.engine.environment.science_sources`) and the numeric environment (numpy, scipy, the BLAS and its
    kernels: :func:`~ddfilter_lite.engine.environment.numeric_environment`), so changed code,
    data or kernels never reuse old results. An interrupted run resumes with the blocks it had
    finished; a later call with another ``chunk_size`` or a larger ``n_mc`` reuses every stored
    replica. Every block is verified before it is believed: a damaged one, or one from another
    seed, experiment, position or environment, is named in a warning, moved aside and computed again.

    Parameters
    ----------
    experiment : Experiment
    n_mc : int
        Replicas, a whole number of at least 1.
    seed : int or sequence of int
        Not ``None`` (a stored run must be reproducible).
    results_dir : str or path
        The folder the run is stored in (not ``None``), in ``<experiment>-<fingerprint>/``.
    n_workers : int, default 1
        Worker processes; 1 runs in this process.
    chunk_size : int, optional
        Replicas per stored block (any size reuses the stored replicas). Default: it scales with
        ``n_mc`` and the workers (:func:`~ddfilter_lite.engine.blocks.default_block_size`).
    solutions : str or sequence of str, optional
        Names from :data:`ddfilter_lite.comparison.experiments.SOLUTIONS` (a string is one name).
        Default: all of them.
    progress : bool
        Print a line per finished block (stdout).
    client : distributed.Client, optional
        Run the blocks on a Dask cluster instead (``n_workers`` is then ignored). The seeds
        travel with the blocks, so the results are the same as on local processes.
    mix_environments : bool, default False
        Accept stored blocks computed in another numeric environment instead of computing them again.

    Returns
    -------
    ExperimentResults

    Raises
    ------
    TypeError, ValueError
        Before any work: for an ``experiment`` that is not an :class:`Experiment`, an unknown
        solution, an ``n_mc``, ``chunk_size`` or ``n_workers`` that is not a whole number of at
        least 1, ``seed=None``, or a ``results_dir`` that is not a str or path.

    Examples
    --------
    A second call reuses the stored blocks and returns the same numbers:

    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=300, n_vl=300)
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     res = run_experiment(experiment, 4, 1, folder, chunk_size=2, solutions=("Baseline", "Direct ARX"), progress=False)
    ...     again = run_experiment(experiment, 4, 1, folder, chunk_size=3, solutions=("Baseline", "Direct ARX"), progress=False)
    >>> res.n, res.solutions, again.n_stored, bool(np.array_equal(res.fit("Direct ARX"), again.fit("Direct ARX")))
    (4, ('Baseline', 'Direct ARX'), 4, True)
    """
    if not isinstance(experiment, Experiment):
        raise TypeError(f"experiment must be an Experiment (e.g. univariate_experiment('E1')); "
                        f"got {type(experiment).__name__} {experiment!r}")
    solutions = check_solutions(solutions)
    n_mc, chunk_size, n_workers = run_sizes(n_mc, chunk_size, n_workers, client, "chunk_size")
    seed = seed_entropy(seed)
    kernel = ExperimentReplica(experiment, solutions)
    return run_stored(kernel, n_mc, seed, results_dir, name=experiment.name, definition=kernel.definition(),
                      extra=kernel.definition_bytes(), block_size=chunk_size, n_workers=n_workers, client=client,
                      progress=progress, mix_environments=mix_environments)


def experiment_run_folder(experiment, seed, results_dir, solutions=None):
    """The folder :func:`run_experiment` stores this run in: ``results_dir/<experiment>-<fingerprint>``.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> e = univariate_experiment("E2")
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = run_experiment(e, 2, 1, d, solutions=("Baseline",), progress=False)
    ...     same = next(Path(d).iterdir()) == experiment_run_folder(e, 1, d, ("Baseline",))
    >>> same
    True
    """
    kernel = ExperimentReplica(experiment, check_solutions(solutions))
    _, fingerprint = run_fingerprint(experiment.name, seed_entropy(seed), kernel.solutions, kernel.definition(),
                                     kernel.definition_bytes())
    return Path(results_dir) / f"{experiment.name}-{fingerprint}"


def load_experiment(folder, name=None, n_mc=None, chunk_size=None, seconds=0.0, n_stored=None):
    """Load the stored replicas of one run (see :func:`run_experiment`), every block verified.

    ``folder`` is the run's own folder (``results_dir/<experiment>-<fingerprint>``); its
    ``manifest.json`` names the run. ``n_mc`` defaults to the replicas the last run asked for;
    ``name``, when given, must be the run's; ``chunk_size`` is not needed (storage is by replica
    index) and ignored.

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
    ...     loaded = load_experiment(stored, "demo", 2)
    >>> bool(np.array_equal(loaded.fit("Baseline"), res.fit("Baseline")))
    True
    """
    res = load_run(Path(folder), n_mc)
    if name is not None and res.name != name:
        raise ValueError(f"{folder} holds the run {res.name!r}, not {name!r}")
    res.seconds = float(seconds)
    res.n_stored = res.n if n_stored is None else int(n_stored)
    return res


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
    sizes = [_checks.count(n, "every size") for n in sizes]
    if not sizes or len(set(sizes)) != len(sizes):
        raise ValueError(f"sizes must be a non-empty sequence of distinct sizes; got {sizes}")
    base = seed_entropy(seed)
    base = list(base) if isinstance(base, tuple) else [base]
    return {n: run_experiment(make_experiment(n), n_mc, seed=[*base, n], results_dir=results_dir, **options)
            for n in sizes}
