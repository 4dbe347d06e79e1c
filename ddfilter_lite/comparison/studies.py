"""Seeded, resumable Monte-Carlo studies of any replica function (the studies beyond the thesis).

:func:`~ddfilter_lite.comparison.montecarlo.run_experiment` runs Chapter 7's fixed set of
solutions; :func:`run_study` runs any module-level replica function
``replica(*args, rng) -> dict`` of numbers and arrays with the same guarantees:

* replica ``i`` draws from child ``i`` of ``SeedSequence(seed)``, so the results are the same
  for any number of workers, any chunk size and any order (bit-identical);
* a replica that raises is counted and kept with its message (its row is NaN), never dropped;
* replicas are stored by index in verified blocks under ``results_dir/<name>-<fingerprint>/``
  (the engine, :mod:`ddfilter_lite.engine`) and an interrupted run resumes with them; the
  fingerprint covers the study's name, the replica function, its arguments, the seed, the
  source and data of the science package
  (:func:`~ddfilter_lite.engine.environment.science_sources`) and the numeric environment, so
  changed code, experiment data or BLAS kernels never reuse stale results;
* a progress line per finished block.
"""

from __future__ import annotations

import pickle

from ddfilter_lite.engine.blocks import run_sizes
from ddfilter_lite.engine.results import Results
from ddfilter_lite.engine.runner import run_stored
from ddfilter_lite.engine.seeds import seed_entropy

__all__ = ["StudyResults", "StudyReplica", "run_study", "cluster_client"]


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


#: The results of a study: the engine's one results type (:class:`~ddfilter_lite.engine.results.Results`),
#: without named solutions, so with one failure flag and message per replica.
StudyResults = Results


class StudyReplica:
    """The replica kernel of :func:`run_study` for the engine: ``replica(*args, rng)``, no named solutions.

    Examples
    --------
    >>> import numpy as np
    >>> def mean_of_draws(n, rng):
    ...     return {"mean": rng.normal(size=n).mean()}
    >>> values, failures = StudyReplica(mean_of_draws, (10,))(np.random.default_rng(0), 0)
    >>> sorted(values), failures
    (['mean'], {})
    """

    solutions = ()

    def __init__(self, replica, args):
        self.replica, self.args = replica, tuple(args)

    def layout(self):
        """``None``: the keys and shapes are those the replicas return."""
        return None

    def __call__(self, rng, i):
        return self.replica(*self.args, rng), {}


def run_study(name, replica, n_mc, seed, results_dir, *, args=(), n_workers=1, chunk_size=None, progress=True,
              client=None, mix_environments=False):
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
        Worker processes (:mod:`~ddfilter_lite.engine.backends`); 1 runs in this process.
    chunk_size : int, optional
        Replicas per stored block (any size reuses the stored replicas). Default: it scales with
        ``n_mc`` and the workers (:func:`~ddfilter_lite.engine.blocks.default_block_size`).
    progress : bool
        A line per finished chunk on stdout.
    client : distributed.Client, optional
        Run the blocks on a Dask cluster instead (``n_workers`` is then ignored; see
        :func:`cluster_client`). The seeds travel with the blocks, so the results are the
        local ones, bit for bit; ``results_dir`` must be a folder every worker can write to.
    mix_environments : bool, default False
        Accept stored blocks computed in another numeric environment.

    Returns
    -------
    StudyResults

    Raises
    ------
    ValueError
        When ``n_mc``, ``chunk_size`` or ``n_workers`` is not a whole number of at least 1, or ``seed`` is None.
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
    n_mc, chunk_size, n_workers = run_sizes(n_mc, chunk_size, n_workers, client, "chunk_size")
    if not callable(replica) or "<locals>" in replica.__qualname__ or replica.__name__ == "<lambda>":
        raise TypeError("replica must be a module-level function (workers import it by name)")
    if not isinstance(name, str) or not name:
        raise TypeError(f"name must be a non-empty string; got {name!r}")
    definition = {"replica": f"{replica.__module__}.{replica.__qualname__}", "args": repr(args)[:500]}
    return run_stored(StudyReplica(replica, args), n_mc, seed_entropy(seed), results_dir, name=name,
                      definition=definition, extra=pickle.dumps(args, protocol=4), block_size=chunk_size,
                      n_workers=n_workers, client=client, progress=progress, mix_environments=mix_environments)
