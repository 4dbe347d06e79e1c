"""Compile the package's kernels once, before a run that needs them: :func:`warm_up`.

numba compiles each kernel on first use and caches it on disk
(:mod:`~ddfilter_lite.engine.compiling`). On a cold cache, two processes that start together
both compile the same kernels; :func:`warm_up` compiles them once, in groups that share no
kernel, one process per group, by calling the package's functions as the book's pages do.
"""

from __future__ import annotations

import time

__all__ = ["WARM_UP", "warm_up"]


def _warm_direct():
    """The direct fits' kernels: the OE recursion and its second-order term, the stability barrier with its
    Hessian, and the Levenberg-Marquardt steps, called as the Chapter 7 replicas call them."""
    import numpy as np

    from ddfilter_lite.comparison.experiments import aerospace_experiment, univariate_experiment
    from ddfilter_lite.direct.barrier import BARRIER_WIDTH, RHO_MAX, lyapunov_radius
    from ddfilter_lite.direct.oe import OEProblem, fit_oe, oe_evaluate, oe_start

    for experiment in (univariate_experiment("E6"), aerospace_experiment()):
        data = experiment.identification(np.random.default_rng(0)).data
        fit_oe(data)
        start = oe_start(data)
        problem = OEProblem(data, start)
        edge = start.copy()
        edge[:, : data.nx] = (RHO_MAX - BARRIER_WIDTH / 2) * np.eye(data.nx)   # inside the barrier's band
        problem.residuals(edge.ravel(), jac=True)
        oe_evaluate(start, data, jacobian=True, hessian=True)
        lyapunov_radius(start[:, : data.nx])


def _warm_filters():
    """The filters' kernels: the Riccati doubling and the filter's fit (a replica's Baseline and Standard QR),
    the time-varying Kalman filter and the RTS smoother, the state recursion, the g-h grid and the Lorenz
    network's Jacobian."""
    import numpy as np

    from ddfilter_lite.comparison.experiments import aerospace_experiment, run_replica, univariate_experiment
    from ddfilter_lite.direct.lorenz import fit_network
    from ddfilter_lite.foundations.gh import gh_rmse_grid
    from ddfilter_lite.foundations.kalman import kalman_filter, kalman_filter_many
    from ddfilter_lite.foundations.models import simulate
    from ddfilter_lite.foundations.recursion import state_recursion
    from ddfilter_lite.foundations.smoother import rts_smoother

    rng = np.random.default_rng(0)
    for experiment in (univariate_experiment("E6"), aerospace_experiment()):
        run_replica(experiment, rng, solutions=("Baseline", "Standard QR"))
        model = experiment.model
        u = np.zeros((50, model.nu)) if model.nu else None
        y = simulate(model, 50, rng, u).y
        kalman_filter(model, y, u)
        kalman_filter_many(model, y[None], None if u is None else u[None])
        rts_smoother(model, y, u)
        state_recursion(model.A, rng.normal(size=(50, model.nx)))
    gh_rmse_grid(np.arange(20.0), np.arange(20.0), [0.2, 0.4], [0.01, 0.02], 0.0, 1.0)
    X = rng.normal(size=(60, 2))
    fit_network(X, X[:, 0] - X[:, 1], r=2, rng=rng, restarts=1, max_nfev=5, holdout=0.0)


WARM_UP = {"direct fits": _warm_direct, "filters": _warm_filters}
"""The groups of kernels :func:`warm_up` compiles, each in its own process (they share no kernel)."""


def _warm_one(name):
    from ddfilter_lite.engine.backends import one_blas_thread

    started = time.perf_counter()
    with one_blas_thread():
        WARM_UP[name]()
    return name, time.perf_counter() - started


def warm_up(workers=2):
    """Compile every kernel of the package into numba's cache before a run that needs them.

    The groups of :data:`WARM_UP` run in up to ``workers`` processes at once, each calling the
    package's functions as the book's pages do, so each kernel is compiled once, by one
    process, for the argument types the pages pass. Without it, two pages that start together
    on a cold cache both compile the same kernels (a minute each on a slow core). With a warm
    cache each group only loads its kernels (about a second).

    Parameters
    ----------
    workers : int, default 2
        Processes at once (at least 1).

    Returns
    -------
    dict
        Group name -> seconds it took (compiling, or loading from the cache).

    Raises
    ------
    ValueError
        When ``workers`` is not a positive integer.

    Examples
    --------
    The groups (the book's build runs ``warm_up(jobs)`` before its first notebook and logs the times):

    >>> sorted(WARM_UP)
    ['direct fits', 'filters']
    >>> warm_up(0)
    Traceback (most recent call last):
    ...
    ValueError: workers must be a positive integer; got 0
    """
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    if isinstance(workers, bool) or int(workers) != workers or workers < 1:
        raise ValueError(f"workers must be a positive integer; got {workers!r}")
    context = multiprocessing.get_context("spawn")   # a clean interpreter: no thread or lock of the caller
    with ProcessPoolExecutor(max_workers=min(int(workers), len(WARM_UP)), mp_context=context) as pool:
        return dict(pool.map(_warm_one, WARM_UP))
