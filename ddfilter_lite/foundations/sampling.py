"""Standard errors of sample moments, to judge Monte-Carlo checks against theory.

For ``n`` independent draws of a Gaussian vector with covariance :math:`\\Sigma`:

* the sample mean of component ``i`` has standard error :math:`\\sqrt{\\Sigma_{ii}/n}`;
* the sample covariance of components ``i`` (of ``a``) and ``j`` (of ``b``) has standard
  error :math:`\\sqrt{(\\Sigma^{aa}_{ii}\\Sigma^{bb}_{jj} + (\\Sigma^{ab}_{ij})^2)/n}`
  (Isserlis' theorem).

Dividing an error by its standard error gives a roughly standard normal number; the largest
of ``m`` such numbers rarely exceeds :func:`max_normal_bound`.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

__all__ = ["mean_standard_error", "covariance_standard_error", "standardized_error", "max_normal_bound"]


def _n(n):
    n = int(n)
    if n < 2:
        raise ValueError(f"the number of draws n must be at least 2; got {n}")
    return n


def mean_standard_error(cov, n):
    """Standard errors of a sample mean; ``cov`` has shape (..., d, d), result (..., d)."""
    return np.sqrt(np.einsum("...ii->...i", np.asarray(cov, dtype=float)) / _n(n))


def covariance_standard_error(cov_aa, cov_bb, cov_ab, n):
    """Standard errors of the sample cross-covariance of Gaussian ``a`` and ``b`` (Isserlis)."""
    da = np.einsum("...ii->...i", np.asarray(cov_aa, dtype=float))
    db = np.einsum("...ii->...i", np.asarray(cov_bb, dtype=float))
    cov_ab = np.asarray(cov_ab, dtype=float)
    return np.sqrt((da[..., :, None] * db[..., None, :] + cov_ab**2) / _n(n))


def standardized_error(sample, truth, standard_error):
    """``(sample - truth) / standard_error``, elementwise."""
    se = np.asarray(standard_error, dtype=float)
    if np.any(se <= 0):
        raise ValueError("standard errors must be positive")
    return (np.asarray(sample, dtype=float) - np.asarray(truth, dtype=float)) / se


def max_normal_bound(m, level=0.99):
    """Value that the largest :math:`|Z|` of ``m`` independent standard normals stays below with probability ``level``."""
    m = int(m)
    if m < 1:
        raise ValueError(f"m must be at least 1; got {m}")
    return float(stats.norm.ppf(0.5 + 0.5 * level ** (1.0 / m)))
