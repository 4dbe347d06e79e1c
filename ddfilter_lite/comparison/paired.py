"""Summaries and paired comparisons of Monte-Carlo results (Chapter 7's claims, as numbers).

Every replica scores all solutions on the same data, so solutions are compared *paired*:
the distribution of the per-replica difference of their fits, with the median difference,
a distribution-free 95 % confidence interval for it (order statistics of the sign test),
and the Wilcoxon signed-rank p-value.
"""

from __future__ import annotations

import numpy as np

__all__ = ["summary_rows", "paired_difference", "mean_with_error", "columns"]


def _clean(x):
    x = np.asarray(x, dtype=float).ravel()
    return x[np.isfinite(x)]


def summary_rows(results, solutions, component=0):
    """Per solution: median, quartiles, 5 % quantile of the fit, and failed replicas.

    Parameters
    ----------
    results : ExperimentResults
        (:class:`~ddfilter_lite.comparison.montecarlo.ExperimentResults`) or anything with ``solutions``, ``fit(solution)`` (replicas x components) and a boolean
        ``failed`` (replicas x solutions).
    solutions : collection of str
        The solutions to summarize.
    component : int, default 0
        The component of the fit.

    Returns
    -------
    list of tuple
        ``(solution, median, q1, q3, q05, n_failed)``, in the order of ``results.solutions``
        (not of ``solutions``); the statistics are over the finite fits (NaN when there are none).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison import ExperimentResults
    >>> rng = np.random.default_rng(0)
    >>> base = 80 + rng.normal(size=(40, 1))
    >>> arrays = {"fit_Baseline": base, "fit_Direct": base - 2 + 0.5 * rng.normal(size=(40, 1))}
    >>> res = ExperimentResults("demo", ("Baseline", "Direct"), arrays, np.zeros((40, 2), bool), np.full((40, 2), ""))
    >>> for sol, med, q1, q3, q05, n_failed in summary_rows(res, ["Baseline", "Direct"]):
    ...     print(sol, round(med, 1), n_failed)
    Baseline 79.9 0
    Direct 78.1 0
    """
    rows = []
    for j, sol in enumerate(results.solutions):
        if sol not in solutions:
            continue
        fit = _clean(results.fit(sol)[:, component])
        q05, q1, med, q3 = np.percentile(fit, [5, 25, 50, 75]) if fit.size else (np.nan,) * 4
        rows.append((sol, med, q1, q3, q05, int(results.failed[:, j].sum())))
    return rows


def paired_difference(a, b, level=0.95):
    """Median of ``a - b`` over the replicas where both are finite, with a confidence interval.

    Parameters
    ----------
    a, b : array_like
        Paired values (flattened), same shape.
    level : float, default 0.95
        Confidence level of the sign-test interval.

    Returns
    -------
    dict
        ``median``; ``ci`` (low, high), the distribution-free interval from order
        statistics; ``p_wilcoxon``, the Wilcoxon signed-rank p-value of the nonzero
        differences (1.0 with fewer than 6 of them); ``frac_a_better``, the fraction of
        replicas with ``a > b``; ``n``, the number of pairs used.

    Raises
    ------
    ValueError
        When the shapes differ or fewer than 6 pairs are finite.

    Examples
    --------
    Differences of +1 in 30 pairs and -1 in 10: the median is 1, and the interval excludes zero:

    >>> import numpy as np
    >>> a, b = np.r_[np.full(30, 1.0), np.full(10, -1.0)], np.zeros(40)
    >>> d = paired_difference(a, b)
    >>> d["median"], d["ci"], d["frac_a_better"], d["n"]
    (1.0, (1.0, 1.0), 0.75, 40)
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
    # sign-test interval: order statistics k and n - k + 1 around the median
    k = int(stats.binom.ppf((1 - level) / 2, n, 0.5))
    lo, hi = d[max(k - 1, 0)], d[min(n - k, n - 1)]
    nonzero = d[d != 0]
    p = float(stats.wilcoxon(nonzero).pvalue) if nonzero.size >= 6 else 1.0
    return {"median": float(np.median(d)), "ci": (float(lo), float(hi)), "p_wilcoxon": p,
            "frac_a_better": float(np.mean(d > 0)), "n": n}


def mean_with_error(x, truth=None):
    """Mean, standard error and (when ``truth`` is given) the standardized bias of finite values.

    Returns
    -------
    dict
        ``mean``, ``se`` (the standard deviation over the square root of ``n``), ``n``,
        ``sd`` (``ddof = 1``) and, with ``truth``, ``z = (mean - truth) / se`` (``inf`` when
        ``se = 0``).

    Raises
    ------
    ValueError
        With fewer than two finite values.

    Examples
    --------
    >>> import numpy as np
    >>> out = mean_with_error([1.0, 2.0, 3.0, np.nan], truth=2.0)
    >>> out["mean"], round(out["se"], 6), out["n"], out["z"], round(float(1 / np.sqrt(3)), 6)
    (2.0, 0.57735, 3, 0.0, 0.57735)
    """
    x = _clean(x)
    if x.size < 2:
        raise ValueError("at least two finite values are needed")
    m, se = float(x.mean()), float(x.std(ddof=1) / np.sqrt(x.size))
    out = {"mean": m, "se": se, "n": x.size, "sd": float(x.std(ddof=1))}
    if truth is not None:
        out["z"] = (m - truth) / se if se > 0 else np.inf
    return out


def columns(records):
    """Replica results by name: a list of dicts (one per replica) -> dict of arrays (replicas first).

    ``columns([{"A": 1.0, "C": 2.0}, {"A": 1.5, "C": 2.5}])["A"]`` is ``array([1.0, 1.5])``; every
    record must have the same names. Lets a study name its results instead of picking columns
    by position.

    Raises
    ------
    ValueError
        When ``records`` is empty or the records' names (or their order) differ.

    Examples
    --------
    >>> cols = columns([{"A": 1.0, "C": 2.0}, {"A": 1.5, "C": 2.5}])
    >>> cols["A"], cols["C"]
    (array([1. , 1.5]), array([2. , 2.5]))
    """
    records = list(records)
    if not records:
        raise ValueError("records is empty: no replica succeeded")
    names = list(records[0])
    for i, r in enumerate(records):
        if list(r) != names:
            raise ValueError(f"record {i} has names {list(r)}; expected {names}")
    return {name: np.array([r[name] for r in records]) for name in names}
