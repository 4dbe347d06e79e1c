"""Evidence for the claims of Section 7.1 and of the N_ID sweep: the numbers the rules of the ledger judge.

Each function reduces stored Monte-Carlo results
(:class:`~ddfilter_lite.comparison.montecarlo.ExperimentResults`) or one residual analysis
(:class:`~ddfilter_lite.direct.residuals.ResidualAnalysis`) to the mappings that the rules of
:mod:`ddfilter_lite.claims` take (``part -> value``), so a chapter page passes them on
unchanged and a rerun with another seed, replica count or estimator recomputes every verdict.

Fits are the NRMSE fits of Eq. (7.20), in points; a failed replica (NaN) is left out of the
quantiles and, pairwise, of the paired comparisons (:func:`~ddfilter_lite.comparison.paired.paired_difference`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from ddfilter_lite import _checks
from ddfilter_lite.claims.stability import Replicas
from ddfilter_lite.comparison.paired import paired_difference

__all__ = ["iqr", "estimate_spreads", "fit_quantiles", "fit_spreads", "paired_by_setting", "paired_intervals",
           "median_losses", "better_solution", "replicas_for_halfwidth", "residual_violation_lags", "theta_parts",
           "paired_ci", "results_replicas", "residual_outside", "replica_share"]


def iqr(x):
    """Interquartile range ``q75 - q25`` of the finite values of ``x`` (NaN, a failed replica, left out).

    Examples
    --------
    >>> import numpy as np
    >>> iqr([1.0, 2.0, 3.0, 4.0, 5.0, np.nan])
    2.0
    """
    q1, q3 = np.percentile(_checks.finite_values(x, "x"), [25, 75])
    return float(q3 - q1)


def estimate_spreads(results, names, keys=("A", "C", "Q", "R")):
    """Interquartile range of each identified scalar ``arrays[key][:, 0, 0]``, experiment by experiment.

    Parameters
    ----------
    results : mapping name -> ExperimentResults
    names : sequence of str
        The experiments, in the order the series should follow (e.g. falling SNR: E1, E3, E5).
    keys : sequence of str
        The stored estimates (Section 7.1.4: A, C, Q, R of the standard solution).

    Returns
    -------
    dict
        ``key -> [iqr of names[0], iqr of names[1], ...]``: the series that the rule ``increasing`` takes.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import ExperimentResults
    >>> def stored(spread):
    ...     a = np.linspace(-spread, spread, 5).reshape(5, 1, 1)
    ...     return ExperimentResults("demo", (), {"A": a, "C": 2 * a}, np.zeros((5, 0), bool), np.zeros((5, 0), str))
    >>> estimate_spreads({"E1": stored(1.0), "E3": stored(2.0)}, ["E1", "E3"], keys=("A", "C"))
    {'A': [1.0, 2.0], 'C': [2.0, 4.0]}
    """
    missing = [n for n in names if n not in results]
    if missing:
        raise ValueError(f"names {missing} are not among the results {sorted(results)}")
    return {key: [iqr(results[n].arrays[key][:, 0, 0]) for n in names] for key in keys}


def fit_quantiles(result, solutions, q, component=0):
    """``solution -> q``-th percentile (0..100) of its fit over the replicas where it did not fail.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import ExperimentResults
    >>> rng = np.random.default_rng(0)
    >>> base = 80 + rng.normal(size=(40, 1))
    >>> arrays = {"fit_Baseline": base, "fit_Direct": base - 2 + 0.5 * rng.normal(size=(40, 1))}
    >>> res = ExperimentResults("demo", ("Baseline", "Direct"), arrays, np.zeros((40, 2), bool), np.full((40, 2), ""))
    >>> {s: round(v, 1) for s, v in fit_quantiles(res, ["Baseline", "Direct"], 50).items()}
    {'Baseline': 79.9, 'Direct': 78.1}
    """
    if not 0 <= q <= 100:
        raise ValueError(f"q must be a percentile in [0, 100]; got {q}")
    return {s: float(np.percentile(_checks.finite_values(result.fit(s)[:, component], f"fit of {s}"), q)) for s in solutions}


def fit_spreads(result, solutions, component=0):
    """``solution -> interquartile range of its fit`` (the spread of a box of Fig. 7.7).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import ExperimentResults
    >>> rng = np.random.default_rng(0)
    >>> base = 80 + rng.normal(size=(40, 1))
    >>> arrays = {"fit_Baseline": base, "fit_Direct": base - 2 + 0.5 * rng.normal(size=(40, 1))}
    >>> res = ExperimentResults("demo", ("Baseline", "Direct"), arrays, np.zeros((40, 2), bool), np.full((40, 2), ""))
    >>> {s: round(v, 2) for s, v in fit_spreads(res, ["Baseline", "Direct"]).items()}
    {'Baseline': 1.01, 'Direct': 0.94}
    """
    return {s: iqr(result.fit(s)[:, component]) for s in solutions}


def paired_by_setting(results, a, b, component=0, level=0.95):
    """Paired comparison of fit ``a - b`` in each setting: ``key -> paired_difference(...)``.

    ``results`` maps a setting (an experiment name, an identification size N_ID) to its
    ExperimentResults; every replica scores both solutions on the same data, so the per-replica
    difference of their fits is compared (median and its distribution-free interval).

    Examples
    --------
    The Direct fits sit about 2 points below the Baseline's in every replica of this synthetic run:

    >>> import numpy as np
    >>> from ddfilter_lite.comparison import ExperimentResults
    >>> rng = np.random.default_rng(0)
    >>> base = 80 + rng.normal(size=(40, 1))
    >>> arrays = {"fit_Baseline": base, "fit_Direct": base - 2 + 0.5 * rng.normal(size=(40, 1))}
    >>> res = ExperimentResults("demo", ("Baseline", "Direct"), arrays, np.zeros((40, 2), bool), np.full((40, 2), ""))
    >>> d = paired_by_setting({"demo": res}, "Baseline", "Direct")["demo"]
    >>> round(d["median"], 1), d["frac_a_better"], d["n"]
    (1.8, 1.0, 40)
    """
    _check_settings(results)
    return {key: paired_difference(r.fit(a)[:, component], r.fit(b)[:, component], level=level)
            for key, r in results.items()}


def paired_intervals(results, a, b, component=0, level=0.95):
    """``key -> (low, high)``: the 95 % intervals of :func:`paired_by_setting`, as the rule ``beats`` takes them.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import ExperimentResults
    >>> rng = np.random.default_rng(0)
    >>> base = 80 + rng.normal(size=(40, 1))
    >>> arrays = {"fit_Baseline": base, "fit_Direct": base - 2 + 0.5 * rng.normal(size=(40, 1))}
    >>> res = ExperimentResults("demo", ("Baseline", "Direct"), arrays, np.zeros((40, 2), bool), np.full((40, 2), ""))
    >>> lo, hi = paired_intervals({"demo": res}, "Baseline", "Direct")["demo"]
    >>> bool(1.0 < lo < 2.0 < hi < 3.0)
    True
    """
    # the intervals of paired_by_setting, without its Wilcoxon test (the stability resamples recompute them)
    return {key: d["ci"] for key, d in _paired_cis(results, a, b, component, level).items()}


def median_losses(results, solution, reference="Baseline", component=0):
    """``key -> median over replicas of (reference - solution)`` fit: what a solution loses to the reference.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import ExperimentResults
    >>> rng = np.random.default_rng(0)
    >>> base = 80 + rng.normal(size=(40, 1))
    >>> arrays = {"fit_Baseline": base, "fit_Direct": base - 2 + 0.5 * rng.normal(size=(40, 1))}
    >>> res = ExperimentResults("demo", ("Baseline", "Direct"), arrays, np.zeros((40, 2), bool), np.full((40, 2), ""))
    >>> {k: round(v, 1) for k, v in median_losses({"demo": res}, "Direct").items()}
    {'demo': 1.8}
    """
    # the median of paired_by_setting, without its Wilcoxon test (the stability resamples recompute it)
    return {key: d["median"] for key, d in _paired_cis(results, reference, solution, component).items()}


def _paired_cis(results, a, b, component, level=0.95):
    """``key -> paired_ci(...)`` of fit ``a - b`` in each setting: :func:`paired_by_setting` without the Wilcoxon test."""
    _check_settings(results)
    return {key: paired_ci(r.fit(a)[:, component], r.fit(b)[:, component], level=level) for key, r in results.items()}


def _check_settings(results):
    if not isinstance(results, Mapping) or not results:
        raise ValueError("results must be a non-empty mapping setting -> ExperimentResults")


def better_solution(result, candidates, component=0):
    """The candidate with the highest median fit (the better standard solution of a setting).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import ExperimentResults
    >>> rng = np.random.default_rng(0)
    >>> base = 80 + rng.normal(size=(40, 1))
    >>> arrays = {"fit_Baseline": base, "fit_Direct": base - 2 + 0.5 * rng.normal(size=(40, 1))}
    >>> res = ExperimentResults("demo", ("Baseline", "Direct"), arrays, np.zeros((40, 2), bool), np.full((40, 2), ""))
    >>> better_solution(res, ["Baseline", "Direct"])
    'Baseline'
    """
    if len(candidates) < 1:
        raise ValueError("candidates must name at least one solution")
    med = {s: float(np.median(_checks.finite_values(result.fit(s)[:, component], f"fit of {s}"))) for s in candidates}
    return max(med, key=med.get)


def replicas_for_halfwidth(halfwidth, n, target):
    """Replicas needed for a confidence interval of half-width ``target``, from one of ``halfwidth`` at ``n``.

    The interval of a median shrinks like :math:`1/\\sqrt{n}`, so ``n (halfwidth / target)^2`` replicas
    bring its half-width to ``target``. Two solutions whose fits differ by ``d`` are told apart (the interval
    of their paired difference excludes zero) once the half-width is below ``d``.

    Returns
    -------
    int
        Rounded up.

    Examples
    --------
    Halving the half-width takes four times the replicas:

    >>> replicas_for_halfwidth(2.0, 100, 1.0)
    400
    """
    hw, t = float(halfwidth), float(target)
    n = int(n)
    if not (math.isfinite(hw) and hw >= 0):
        raise ValueError(f"halfwidth must be a finite non-negative number; got {halfwidth!r}")
    if not (math.isfinite(t) and t > 0):
        raise ValueError(f"target must be a positive number; got {target!r}")
    if n < 1:
        raise ValueError(f"n must be a positive replica count; got {n}")
    return int(math.ceil(n * (hw / t) ** 2))


def residual_violation_lags(analysis, component=0, input_index=0):
    """The lags at which one residual's correlations leave the bounds of a residual analysis.

    Returns
    -------
    dict
        ``auto``: lags ``>= 1`` of the autocorrelation outside; ``cross``: lags ``tau != 0`` of the
        cross-correlation with input ``input_index`` outside (negative and positive; a positive lag means
        the residual comes after the input); ``causal``: those of ``cross`` with ``tau > 0``;
        ``n_auto_lags`` and ``n_cross_lags``: how many lags were tested for each.

    Examples
    --------
    A residual that repeats the input one step later violates the cross-correlation bound at lag +1:

    >>> import numpy as np
    >>> from ddfilter_lite.direct import residual_analysis
    >>> rng = np.random.default_rng(0)
    >>> u = rng.normal(size=2000)
    >>> e = rng.normal(size=2000) + 0.5 * np.r_[0.0, u[:-1]]
    >>> lags = residual_violation_lags(residual_analysis(e, u, max_lag=10))
    >>> lags["causal"], lags["n_auto_lags"], lags["n_cross_lags"]
    ([1], 10, 20)
    """
    n_in = analysis.ccf.shape[2]
    if not 0 <= component < analysis.acf.shape[1] or not 0 <= input_index < n_in:
        raise ValueError(f"component must be in 0..{analysis.acf.shape[1] - 1} and input_index in 0..{n_in - 1}; "
                         f"got {component}, {input_index}")
    auto = sorted(lag for c, lag in analysis.auto_violations if c == component)
    cross = sorted(lag for c, j, lag in analysis.cross_violations if c == component and j == input_index and lag)
    max_lag = analysis.acf.shape[0] - 1
    return {"auto": auto, "cross": cross, "causal": [lag for lag in cross if lag > 0],
            "n_auto_lags": max_lag, "n_cross_lags": 2 * max_lag}


def theta_parts(results, theta0, names, solutions):
    """The identified filter parameters (7.18) against the Kalman filter's, part by part.

    Parameters
    ----------
    results : mapping name -> ExperimentResults
    theta0 : mapping name -> sequence
        The Baseline parameters of each experiment, ``[theta_1, theta_2]`` (the steady-state Kalman
        filter of the true system, filter form).
    names, solutions : sequence of str

    Returns
    -------
    estimates, truths : dict
        Keyed ``"<experiment> <solution> theta_<j>"``: the replicas' estimates and the true value, as the
        rules ``centred`` and ``biased`` take them.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import ExperimentResults
    >>> theta = np.array([[0.35, 0.61], [0.37, 0.59]])
    >>> res = ExperimentResults("E1", ("Direct",), {"theta_Direct": theta}, np.zeros((2, 1), bool), np.zeros((2, 1), str))
    >>> est, truth = theta_parts({"E1": res}, {"E1": [0.36, 0.6]}, ["E1"], ["Direct"])
    >>> sorted(est), truth["E1 Direct theta_1"], est["E1 Direct theta_2"]
    (['E1 Direct theta_1', 'E1 Direct theta_2'], 0.36, array([0.61, 0.59]))
    """
    est, truth = {}, {}
    for n in names:
        th = np.asarray(theta0[n], dtype=float).ravel()
        for s in solutions:
            values = np.asarray(results[n].theta(s), dtype=float).reshape(results[n].n, -1)
            if values.shape[1] != th.size:
                raise ValueError(f"{n}: theta of {s} has {values.shape[1]} entries, theta0 has {th.size}")
            for j in range(th.size):
                est[f"{n} {s} theta_{j + 1}"] = values[:, j]
                truth[f"{n} {s} theta_{j + 1}"] = float(th[j])
    return est, truth


def paired_ci(a, b, level=0.95):
    """The median of ``a - b`` over the replicas where both are finite, with the distribution-free ``level``
    interval of :func:`~ddfilter_lite.comparison.paired.paired_difference` (the same numbers, without its
    Wilcoxon test): the cheap form the stability resamples recompute.

    Returns
    -------
    dict
        ``median``, ``ci`` (low, high) and ``n``, the pairs used.

    Examples
    --------
    >>> import numpy as np
    >>> a, b = np.random.default_rng(0).normal(1.0, 1.0, 200), np.zeros(200)
    >>> d, full = paired_ci(a, b), paired_difference(a, b)
    >>> d["median"] == full["median"], d["ci"] == full["ci"], d["n"]
    (True, True, 200)
    """
    from scipy import stats

    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    if a.shape != b.shape:
        raise ValueError(f"a and b must be paired (same shape); got {a.shape} and {b.shape}")
    ok = np.isfinite(a) & np.isfinite(b)
    d = np.sort(a[ok] - b[ok])
    n = d.size
    if n < 6:
        raise ValueError(f"too few paired replicas for a comparison: {n}")
    k = int(stats.binom.ppf((1 - level) / 2, n, 0.5))
    return {"median": float(np.median(d)), "ci": (float(d[max(k - 1, 0)]), float(d[min(n - k, n - 1)])), "n": n}


_FAILED, _MESSAGES = "failed solutions", "failure messages"


class _ArraysOf(Mapping):
    """A run's arrays inside one group of :func:`results_replicas`: the group without its failure flags and
    messages, read through (a resample's arrays are indexed when first read)."""

    def __init__(self, group):
        self._group = group

    def __getitem__(self, key):
        if key in (_FAILED, _MESSAGES):
            raise KeyError(key)
        return self._group[key]

    def __iter__(self):
        return (k for k in self._group if k not in (_FAILED, _MESSAGES))

    def __len__(self):
        return len(self._group) - 2


def results_replicas(results, evidence, seed=None):
    """The replicas of stored Monte-Carlo results as :class:`~ddfilter_lite.claims.stability.Replicas`.

    Each experiment of ``results`` is a group (its arrays, failure flags and messages resampled together, so
    every comparison stays paired); ``evidence(results)`` is called with results of the same form
    (a mapping name -> :class:`~ddfilter_lite.comparison.montecarlo.ExperimentResults`), once on the stored
    replicas and once per bootstrap resample.

    Parameters
    ----------
    results : mapping str -> ExperimentResults
    evidence : callable
        Mapping of results -> the rule's evidence (a dict).
    seed : int or sequence of int, optional
        The run's seed, recorded with the verdict.

    Examples
    --------
    >>> import numpy as np
    >>> from dataclasses import replace
    >>> from ddfilter_lite.comparison import ExperimentResults
    >>> res = ExperimentResults("E1", ("Baseline", "Direct"), {"fit_Baseline": np.arange(8.0)[:, None],
    ...                         "fit_Direct": np.arange(8.0)[:, None] - 1}, np.zeros((8, 2), bool),
    ...                         np.full((8, 2), ""))
    >>> r = results_replicas({"E1": res}, lambda rs: {"value": float(np.median(rs["E1"].fit("Direct")))}, seed=1)
    >>> r.counts(), r.evidence(r.arrays())
    ({'E1': 8}, {'value': 2.5})
    """
    from dataclasses import replace

    if not isinstance(results, Mapping) or not results:
        raise ValueError("results must be a non-empty mapping name -> ExperimentResults")
    templates = dict(results)
    # the messages as Python strings (an object array): a resample copies references, not 300
    # characters a cell
    samples = {str(name): {**r.arrays, _FAILED: r.failed, _MESSAGES: np.asarray(r.messages, dtype=object)}
               for name, r in templates.items()}

    def rebuilt(groups):
        out = {}
        for name, r in templates.items():
            g = groups[str(name)]
            # read through: a resample's arrays stay lazy (each indexed when the evidence first reads it)
            out[name] = replace(r, arrays=_ArraysOf(g), failed=g[_FAILED], messages=g[_MESSAGES])
        return evidence(out)

    return Replicas(samples, rebuilt, seed=seed)


def residual_outside(experiment, seed, n, max_lag=25, level=0.99, results_dir=None, n_workers=1, client=None):
    """Which lags leave the bounds of the residual analysis, for the OE and the ARX direct filter, on the
    identification sets of the first ``n`` replicas of ``experiment`` (Section 7.1.6, Figs. 7.5-7.6 over replicas).

    Replica ``i`` uses the ``i``-th generator of ``replica_rngs(seed, n)``, the stream the page's one-record
    figures use for replica 0 (:func:`~ddfilter_lite.comparison.residual_replicas.oe_arx_residual_replica`). With
    ``results_dir`` the replicas are stored and reused
    (:func:`~ddfilter_lite.comparison.residual_replicas.stacked_replica_rows`); with a Dask ``client`` they run on
    its cluster, else on ``n_workers`` local processes; the arrays are the same either way.

    Returns
    -------
    dict
        ``"OE auto"``, ``"ARX auto"``: boolean arrays (n, max_lag), lags 1..max_lag of the autocorrelation
        outside; ``"OE cross"``, ``"ARX cross"``: boolean arrays (n, 2 max_lag + 1), lags -max_lag..max_lag of
        the cross-correlation with the input outside (lag 0 never counted: always False).

    Examples
    --------
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> out = residual_outside(univariate_experiment("E6"), [2022, 6], 3, max_lag=5)
    >>> sorted(out), out["OE auto"].shape, out["OE cross"].shape, bool(out["OE cross"][:, 5].any())
    (['ARX auto', 'ARX cross', 'OE auto', 'OE cross'], (3, 5), (3, 11), False)
    """
    n = int(n)
    if n < 1 or int(max_lag) < 1:
        raise ValueError(f"n and max_lag must be positive; got {n} and {max_lag}")
    from ddfilter_lite.comparison.residual_replicas import oe_arx_residual_replica, stacked_replica_rows

    rows = stacked_replica_rows(f"residuals-{experiment.name}", oe_arx_residual_replica,
                        (experiment, int(max_lag), float(level)), seed, n, results_dir, n_workers, client)
    return {key: np.asarray(value, bool) for key, value in rows.items()}


def replica_share(outside, at=None, max_lag=None):
    """How many replicas (rows of a boolean array of :func:`residual_outside`) show a feature: ``(shows, n)``.

    With ``at`` None the feature is *no lag outside*; with a lag ``at`` (1.. for an autocorrelation array,
    -max_lag..max_lag for a cross-correlation array, which needs ``max_lag``) it is *that lag outside*.

    Examples
    --------
    >>> import numpy as np
    >>> auto = np.array([[False, False], [True, False], [False, False]])
    >>> replica_share(auto), replica_share(auto, at=1)
    ((2, 3), (1, 3))
    >>> cross = np.array([[True, False, False], [False, False, True]])
    >>> replica_share(cross, at=-1, max_lag=1)
    (1, 2)
    """
    x = np.asarray(outside, dtype=bool)
    if x.ndim != 2 or x.shape[0] < 1:
        raise ValueError(f"outside must be a boolean array (replicas, lags); got shape {x.shape}")
    if at is None:
        return int((~x.any(axis=1)).sum()), int(x.shape[0])
    col = int(at) + int(max_lag) if max_lag is not None else int(at) - 1
    if not 0 <= col < x.shape[1]:
        raise ValueError(f"lag {at} is not among the {x.shape[1]} lags of outside")
    return int(x[:, col].sum()), int(x.shape[0])
