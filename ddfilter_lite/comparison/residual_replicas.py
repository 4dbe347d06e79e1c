"""The residual analysis of the direct filter over Monte-Carlo replicas (Sections 7.1.6 and 7.2.2), one replica at a time.

The rows of 7.1.6 and 7.2.2 are judged on how often the residual analysis of the direct filter
(:func:`~ddfilter_lite.direct.residuals.residual_analysis`) leaves its bounds over many
replicas, not on one record. Each function here computes one replica's row; :func:`stacked_replica_rows`
runs them for replicas ``0..n-1`` of a seed, through the results store when it is given one
(:func:`~ddfilter_lite.comparison.studies.run_study`), so a later build reuses them instead of
fitting a thousand filters again. This module is part of the science package's fingerprint
(:func:`~ddfilter_lite.engine.environment.science_sources`): editing it invalidates the stored rows.

Replica ``i`` draws from the ``i``-th generator of
:func:`~ddfilter_lite.comparison.montecarlo.replica_rngs`, the stream replica ``i`` of the
Chapter 7 run with the same seed draws its identification set from.
"""

from __future__ import annotations

from functools import partial

import numpy as np

__all__ = ["oe_arx_residual_replica", "oe_residual_replica", "stacked_replica_rows"]


def _outside(analysis, max_lag):
    """Boolean arrays of one residual analysis: ``auto`` (components, max_lag) for lags 1..max_lag, ``cross``
    (components, inputs, 2 max_lag + 1) for lags -max_lag..max_lag (lag 0 never set)."""
    nc, ni = analysis.acf.shape[1], analysis.ccf.shape[2]
    auto, cross = np.zeros((nc, max_lag), bool), np.zeros((nc, ni, 2 * max_lag + 1), bool)
    for comp, lag in analysis.auto_violations:
        auto[comp, lag - 1] = True
    for comp, j, lag in analysis.cross_violations:
        if lag:
            cross[comp, j, lag + max_lag] = True
    return auto, cross


def oe_arx_residual_replica(experiment, max_lag, level, rng):
    """One replica of a univariate experiment: where the OE and the ARX direct filter's residuals leave the bounds.

    The residual of each fit on the identification set ``experiment`` draws from ``rng`` is
    correlated with itself and with the filter's input ``y``.

    Returns
    -------
    dict
        ``"OE auto"``, ``"ARX auto"``: boolean (max_lag,), lags 1..max_lag of the autocorrelation outside;
        ``"OE cross"``, ``"ARX cross"``: boolean (2 max_lag + 1,), lags -max_lag..max_lag of the
        cross-correlation with the input outside (lag 0 never counted).

    Examples
    --------
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> from ddfilter_lite.comparison.montecarlo import replica_rngs
    >>> row = oe_arx_residual_replica(univariate_experiment("E6"), 5, 0.99, replica_rngs([2022, 6], 1)[0])
    >>> sorted(row), row["OE auto"].shape, row["OE cross"].shape, bool(row["OE cross"][5])
    (['ARX auto', 'ARX cross', 'OE auto', 'OE cross'], (5,), (11,), False)
    """
    from ddfilter_lite.direct.arx import fit_arx
    from ddfilter_lite.direct.oe import fit_oe
    from ddfilter_lite.direct.residuals import residual_analysis

    d = experiment.identification(rng).data
    row = {}
    for fit in (fit_oe(d), fit_arx(d)):
        auto, cross = _outside(residual_analysis(fit.residuals, d.y[1:], max_lag=max_lag, level=level), max_lag)
        row[f"{fit.structure} auto"], row[f"{fit.structure} cross"] = auto[0], cross[0, 0]
    return row


def oe_residual_replica(experiment, max_lag, level, rng):
    """One replica of a multivariate experiment: where the OE direct filter's residual leaves the bounds.

    The residual (one component per desired variable) is correlated with itself and with the
    filter's inputs, the output ``y_k`` and the exogenous input ``u_(k-1)``.

    Returns
    -------
    dict
        ``"auto"``: boolean (components, max_lag); ``"cross"``: boolean (components, inputs, 2 max_lag + 1),
        lag 0 never set, a positive lag meaning the residual comes after the input; ``"failed"``: whether
        the OE fit failed (then every other entry is False).

    Examples
    --------
    >>> from ddfilter_lite.comparison.experiments import aerospace_experiment
    >>> from ddfilter_lite.comparison.montecarlo import replica_rngs
    >>> row = oe_residual_replica(aerospace_experiment(), 4, 0.99, replica_rngs([2022, 7], 1)[0])
    >>> row["auto"].shape, row["cross"].shape, bool(row["failed"])
    ((3, 4), (3, 2, 9), False)
    """
    from ddfilter_lite.direct import fit_oe
    from ddfilter_lite.direct.residuals import residual_analysis

    d = experiment.identification(rng).data
    inputs = np.hstack([d.y[1:], d.u[:-1]])
    try:
        fit = fit_oe(d)
    except Exception:   # a failed fit (convergence, instability) shows nothing; it is counted apart
        nc = d.z.shape[1]
        return {"auto": np.zeros((nc, max_lag), bool), "cross": np.zeros((nc, inputs.shape[1], 2 * max_lag + 1), bool),
                "failed": np.True_}
    auto, cross = _outside(residual_analysis(fit.residuals, inputs, max_lag=max_lag, level=level), max_lag)
    return {"auto": auto, "cross": cross, "failed": np.False_}


def _one_row(replica, args, rng, i):
    return replica(*args, rng)


def stacked_replica_rows(name, replica, args, seed, n, results_dir=None, n_workers=1, client=None):
    """The rows ``replica(*args, rng)`` gives for replicas ``0..n-1`` of ``seed``, stacked per key as float64
    (the store's type: a flag is 0.0 or 1.0; no row is NaN, since a replica that raised raises here).

    With ``results_dir`` they go through the results store
    (:func:`~ddfilter_lite.comparison.studies.run_study`, study ``name``): computed once, verified, and
    reused by every later run with the same code, data and numeric environment. Without it they are
    computed and kept in memory. They run on ``n_workers`` local processes, or on the Dask cluster of
    ``client`` when one is given. Either way replica ``i`` draws from the ``i``-th generator of
    ``replica_rngs(seed, n)``, so the rows are the same, bit for bit.

    Raises
    ------
    RuntimeError
        When a replica raised (stored, it is counted; here it is named with its message).

    Examples
    --------
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> rows = stacked_replica_rows("residuals-E6", oe_arx_residual_replica, (univariate_experiment("E6"), 5, 0.99),
    ...                     [2022, 6], 3)
    >>> rows["OE auto"].shape, rows["ARX cross"].dtype, sorted(set(rows["OE cross"].ravel().tolist()))
    ((3, 5), dtype('float64'), [0.0, 1.0])
    """
    if results_dir is None:
        from ddfilter_lite.engine.runner import map_replicas

        rows, _, _ = map_replicas(partial(_one_row, replica, args), n, seed, n_workers=n_workers, client=client,
                                  catch=False)
        return {key: np.stack([np.asarray(row[key], float) for row in rows]) for key in rows[0]}
    from ddfilter_lite.comparison.studies import run_study

    res = run_study(name, replica, n, seed, results_dir, args=args, n_workers=n_workers, client=client,
                    progress=False)
    if res.n_failed:
        first = int(np.flatnonzero(res.failed)[0])
        raise RuntimeError(f"{res.n_failed} of {n} replicas of {name!r} raised; replica {first}: {res.messages[first]}")
    return {key: np.asarray(value, float) for key, value in res.arrays.items()}
