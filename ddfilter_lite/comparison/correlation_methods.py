"""Section 4.2.4's claim measured: does the one-step DCM (ALS) estimate Q and R with less variance than the ICM?

The thesis argues (after Odelson et al. 2006) that solving one least-squares problem, as the
direct correlation method (ALS, :func:`~ddfilter_lite.standard.covariance.autocovariance_least_squares`)
does, gives estimates of smaller variance than the two steps of the indirect method
(:func:`~ddfilter_lite.standard.icm.indirect_correlation_method`). :func:`correlation_methods_study`
runs both on the same simulated records, with the same predictor gain and lags and the true
``A`` and ``C`` (so only the covariance step is compared), for several record lengths.
Both estimates are compared unconstrained (ALS's (5.42)), so that neither is helped by a
positivity projection; the constrained ALS estimate (5.44) is stored beside them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ddfilter_lite.comparison.montecarlo import run_replicas
from ddfilter_lite.foundations.models import LinearStateSpace, check_model, simulate, stationary_initial
from ddfilter_lite.standard.covariance import (
    DEFAULT_LAGS,
    autocovariance_least_squares,
    default_predictor_gain,
    structure_basis,
)
from ddfilter_lite.standard.icm import indirect_correlation_method

__all__ = ["CORRELATION_METHODS", "CorrelationStudy", "correlation_methods_study", "two_state_example"]

#: The estimates stored per replica: ICM, ALS unconstrained (5.42), ALS constrained (5.44).
CORRELATION_METHODS = ("ICM", "DCM (ALS, 5.42)", "DCM (ALS, 5.44)")


def two_state_example():
    """The book's two-state test system: one output, diagonal Q (an identifiable structure for both methods).

    ``A = [[0.9, 0.2], [0, 0.7]]``, ``C = [1, 0]``, ``Q = diag(0.5, 0.3)``, ``R = 1``; started
    in its stationary distribution. The thesis gives no multivariate example for Section 4.2.4.

    Returns
    -------
    LinearStateSpace

    Examples
    --------
    >>> model = two_state_example()
    >>> model.nx, model.ny, model.P0.shape
    (2, 1, (2, 2))
    """
    return stationary_initial(LinearStateSpace([[0.9, 0.2], [0.0, 0.7]], [[1.0, 0.0]], np.diag([0.5, 0.3]), [[1.0]]))


@dataclass
class CorrelationStudy:
    """Estimates of the free elements of Q and R, per method and record length.

    ``estimates[method][N]`` has shape ``(n_mc, p)`` (``NaN`` rows where that method failed),
    in the order of ``names``; ``truth`` holds the true values in the same order.

    Attributes
    ----------
    names : list of str
        The free elements, ``Q[i,j]`` then ``R[i,j]``.
    truth : ndarray, shape (p,)
    sizes : tuple of int
        The record lengths ``N``.
    estimates : dict
        Method (one of :data:`CORRELATION_METHODS`) -> ``N`` -> ndarray, shape (n_mc, p).
    failures : dict
        Method -> list of ``(N, replica, message)``.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> st = correlation_methods_study(model, [500], 4, 0, m=5)
    >>> st.names, st.truth, st.estimates["ICM"][500].shape
    (['Q[0,0]', 'R[0,0]'], array([1., 1.]), (4, 2))
    >>> st.variance("ICM", 500).shape, st.bias("DCM (ALS, 5.42)", 500).shape
    ((2,), (2,))
    """

    names: list
    truth: np.ndarray
    sizes: tuple
    estimates: dict
    failures: dict = field(default_factory=dict)   # method -> list of (N, replica, message)

    def variance(self, method, n):
        """Sample variance (``ddof = 1``) of each element over the replicas where ``method`` succeeded, shape ``(p,)``."""
        return np.nanvar(self.estimates[method][n], axis=0, ddof=1)

    def bias(self, method, n):
        """Mean minus truth of each element over the replicas where ``method`` succeeded, shape ``(p,)``."""
        return np.nanmean(self.estimates[method][n], axis=0) - self.truth

    def variance_ratio(self, n, numerator="ICM", denominator="DCM (ALS, 5.42)"):
        """Per element, variance of ``numerator`` over that of ``denominator`` (> 1: the denominator varies less), shape ``(p,)``."""
        return self.variance(numerator, n) / self.variance(denominator, n)

    def variance_ratio_interval(self, n, numerator="ICM", denominator="DCM (ALS, 5.42)", level=0.95, n_boot=2000,
                                seed=0):
        """Percentile bootstrap interval of :meth:`variance_ratio`, resampling replicas (paired: both methods together).

        The two estimates of one replica come from the same record and are strongly
        correlated, so the replicas are resampled as pairs. Returns ``(low, high)``, each of
        shape ``(p,)``; replicas where either method failed are left out.

        Raises
        ------
        ValueError
            With fewer than 10 replicas where both methods succeeded.
        """
        a, b = self.estimates[numerator][n], self.estimates[denominator][n]
        ok = np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
        a, b = a[ok], b[ok]
        if len(a) < 10:
            raise ValueError(f"only {len(a)} replicas where both methods succeeded at N = {n}; need at least 10")
        rng = np.random.default_rng(seed)
        idx = rng.integers(0, len(a), size=(n_boot, len(a)))
        ratios = a[idx].var(axis=1, ddof=1) / b[idx].var(axis=1, ddof=1)
        tail = 100 * (1 - level) / 2
        return np.percentile(ratios, tail, axis=0), np.percentile(ratios, 100 - tail, axis=0)


def _free(Q, R, q_pairs, r_pairs):
    return np.array([Q[i, j] for i, j in q_pairs] + [R[i, j] for i, j in r_pairs])


def _one_record(model, n, rng, L, m, q_structure, r_structure, q_pairs, r_pairs):
    """One record of :func:`correlation_methods_study`: ``{method: free elements}`` and ``{method: failure}``."""
    A, C = model.A, model.C
    y = simulate(model, n, rng).y
    rows, failed = {}, {}
    try:
        icm = indirect_correlation_method(A, C, y, L=L, m=m, q_structure=q_structure)
        rows["ICM"] = _free(icm.Q, icm.R, q_pairs, r_pairs)
    except (ValueError, np.linalg.LinAlgError) as exc:
        failed["ICM"] = f"{type(exc).__name__}: {exc}"
    try:
        als = autocovariance_least_squares(A, C, y, L=L, m=m, q_structure=q_structure, r_structure=r_structure)
        rows["DCM (ALS, 5.42)"] = _free(als.Q_ls, als.R_ls, q_pairs, r_pairs)
        rows["DCM (ALS, 5.44)"] = _free(als.Q, als.R, q_pairs, r_pairs)
    except Exception as exc:   # a solver failure of the constrained path, counted with its message
        for meth in CORRELATION_METHODS[1:]:
            failed[meth] = f"{type(exc).__name__}: {exc}"
    return rows, failed


def correlation_methods_study(model, sizes, n_mc, seed, *, m=DEFAULT_LAGS, q_structure="full", r_structure="full",
                              progress=None, n_workers=1):
    """ICM against DCM on ``n_mc`` seeded records of each length in ``sizes``.

    Parameters
    ----------
    model : LinearStateSpace
        The true system, with its initial distribution; ``A`` and ``C`` are given to both methods.
    sizes : sequence of int
        Record lengths ``N``.
    n_mc : int
        Records per length; record ``i`` of length ``N`` uses child ``i`` of ``SeedSequence([*seed, N])``.
    seed : int or sequence of int
    m : int, default 15
        Lags, the same for both methods.
    q_structure, r_structure : "full", "diagonal" or boolean mask, default "full"
        Structures of Q and R (the ICM estimates R in full; its free elements are read off).
    progress : callable, optional
        Called with a line of text after each record length.
    n_workers : int, default 1
        Processes for the records (:func:`~ddfilter_lite.comparison.montecarlo.run_replicas`);
        the results are the same for any number.

    Returns
    -------
    CorrelationStudy
        A method's failures (ICM: ``ValueError`` or ``LinAlgError``; ALS: any exception, for
        both of its estimates) are NaN rows, listed in ``failures``.

    Raises
    ------
    TypeError
        When ``model`` is not a LinearStateSpace.
    ValueError
        When ``sizes`` is empty or has a length below ``4 m``.

    Examples
    --------
    The variance of the ICM estimates over that of the unconstrained ALS ones, per element (for this
    scalar system both methods solve the same, exactly determined, equations: ratio 1):

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> st = correlation_methods_study(model, [2000], 20, 0, m=10)
    >>> list(st.estimates), np.round(st.variance_ratio(2000), 2)
    (['ICM', 'DCM (ALS, 5.42)', 'DCM (ALS, 5.44)'], array([1., 1.]))
    """
    check_model(model)
    sizes = tuple(int(n) for n in sizes)
    if not sizes or min(sizes) < 4 * m:
        raise ValueError(f"sizes must be record lengths of at least 4 m = {4 * m}; got {sizes}")
    seed = list(np.atleast_1d(seed).astype(int))
    _, q_names, q_pairs = structure_basis(q_structure, model.nx, "Q")
    _, r_names, r_pairs = structure_basis(r_structure, model.ny, "R")
    L = default_predictor_gain(model.A, model.C)
    p = len(q_pairs) + len(r_pairs)
    estimates = {meth: {} for meth in CORRELATION_METHODS}
    failures = {meth: [] for meth in CORRELATION_METHODS}
    for n in sizes:
        arrays = {meth: np.full((n_mc, p), np.nan) for meth in CORRELATION_METHODS}
        run = run_replicas(lambda rng, i, n=n: _one_record(model, n, rng, L, m, q_structure, r_structure, q_pairs,
                                                           r_pairs), n_mc, seed + [n], progress=False,
                           n_workers=n_workers)
        lost = dict(run.failures)  # the record itself failed (its simulation): every method fails on it
        for i, result in enumerate(run.results):
            rows, failed = result if result is not None else ({}, dict.fromkeys(CORRELATION_METHODS, lost.get(i)))
            for meth, row in rows.items():
                arrays[meth][i] = row
            for meth, msg in failed.items():
                failures[meth].append((n, i, msg))
        for meth in CORRELATION_METHODS:
            estimates[meth][n] = arrays[meth]
        if progress:
            progress(f"N = {n}: {n_mc} records; failures " + ", ".join(
                f"{meth} {sum(1 for f in failures[meth] if f[0] == n)}" for meth in CORRELATION_METHODS))
    truth = _free(model.Q, model.R, q_pairs, r_pairs)
    return CorrelationStudy(q_names + r_names, truth, sizes, estimates, failures)
