"""Residual analysis: whiteness of a sequence and its confidence bounds (Section 7.1.6).

A filter is optimal for its model exactly when its innovations are white. The test here is
the classical one of system identification (Ljung 1999, Sec. 16.6): the sample
autocorrelation :math:`\\hat r(\\tau) = \\hat R(\\tau)/\\hat R(0)` of a white sequence of length
``N`` is approximately :math:`N(0, 1/N)` for each lag ``tau >= 1``, so about 95 % of lags
should lie within :math:`\\pm 1.96/\\sqrt{N}`; the portmanteau statistic
:math:`Q = N \\sum_{\\tau=1}^{m} \\hat r(\\tau)^2` is approximately :math:`\\chi^2_m`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["autocovariance", "autocorrelation", "WhitenessResult", "whiteness_test"]


def _series(e, name="e"):
    e = np.asarray(e, dtype=float)
    if e.ndim == 1:
        e = e[:, None]
    if e.ndim != 2 or e.shape[0] < 2:
        raise ValueError(f"{name} must have shape (N,) or (N, n) with N >= 2; got {np.shape(e)}")
    if not np.all(np.isfinite(e)):
        raise ValueError(f"{name} contains NaN or inf")
    return e


def autocovariance(e, max_lag):
    """Sample autocovariances :math:`\\hat R(\\tau) = \\frac1N \\sum_k e_{k+\\tau} e_k^\\top`, ``tau = 0..max_lag``.

    The mean is not removed (innovations have zero mean by construction).

    Returns
    -------
    ndarray, shape (max_lag + 1, n, n)
    """
    e = _series(e)
    n_samples = e.shape[0]
    max_lag = int(max_lag)
    if not 0 <= max_lag < n_samples:
        raise ValueError(f"max_lag must be in 0..N-1 = 0..{n_samples - 1}; got {max_lag}")
    return np.array([e[tau:].T @ e[: n_samples - tau] / n_samples for tau in range(max_lag + 1)])


def autocorrelation(e, max_lag):
    """Normalized autocorrelation of each column, :math:`\\hat r(\\tau) = \\hat R(\\tau)/\\hat R(0)`.

    Returns
    -------
    ndarray, shape (max_lag + 1, n)
    """
    R = autocovariance(e, max_lag)
    diag = np.einsum("tii->ti", R)
    if np.any(diag[0] <= 0):
        raise ValueError("a column of e is identically zero: its autocorrelation is undefined")
    return diag / diag[0]


@dataclass(frozen=True)
class WhitenessResult:
    """Outcome of :func:`whiteness_test` for each column of the sequence."""

    acf: np.ndarray  # (max_lag + 1, n)
    bound: float  # +- bound for the lags >= 1
    fraction_outside: np.ndarray  # (n,)
    q_statistic: np.ndarray  # (n,)
    p_value: np.ndarray  # (n,)
    level: float

    @property
    def white(self):
        """Per column: the portmanteau test does not reject whiteness at ``1 - level``."""
        return self.p_value > 1 - self.level


def whiteness_test(e, max_lag=20, level=0.95):
    """Autocorrelation whiteness test of each column of ``e`` (see the module docstring)."""
    e = _series(e)
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1); got {level}")
    if int(max_lag) < 1:
        raise ValueError(f"max_lag must be at least 1; got {max_lag}")
    n_samples = e.shape[0]
    acf = autocorrelation(e, max_lag)
    bound = stats.norm.ppf(0.5 + level / 2) / np.sqrt(n_samples)
    lags = acf[1:]
    q = n_samples * np.sum(lags**2, axis=0)
    return WhitenessResult(
        acf=acf,
        bound=float(bound),
        fraction_outside=np.mean(np.abs(lags) > bound, axis=0),
        q_statistic=q,
        p_value=stats.chi2.sf(q, df=lags.shape[0]),
        level=level,
    )
