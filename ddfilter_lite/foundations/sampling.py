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

__all__ = ["mean_standard_error", "covariance_standard_error", "standardized_error", "max_normal_bound"]


def _n(n):
    n = int(n)
    if n < 2:
        raise ValueError(f"the number of draws n must be at least 2; got {n}")
    return n


def mean_standard_error(cov, n):
    """Standard errors :math:`\\sqrt{\\Sigma_{ii}/n}` of a sample mean of ``n`` draws.

    Parameters
    ----------
    cov : array_like, shape (..., d, d)
        Covariance of one draw.
    n : int
        Number of draws, at least 2.

    Returns
    -------
    ndarray, shape (..., d)

    Raises
    ------
    ValueError
        When ``n < 2``.

    Examples
    --------
    >>> print(mean_standard_error([[4.0, 0.0], [0.0, 9.0]], 100))
    [0.2 0.3]
    """
    return np.sqrt(np.einsum("...ii->...i", np.asarray(cov, dtype=float)) / _n(n))


def covariance_standard_error(cov_aa, cov_bb, cov_ab, n):
    """Standard errors of the sample cross-covariance of Gaussian ``a`` and ``b`` (Isserlis).

    Parameters
    ----------
    cov_aa : array_like, shape (..., da, da)
    cov_bb : array_like, shape (..., db, db)
    cov_ab : array_like, shape (..., da, db)
        Covariances of ``a``, of ``b``, and their cross-covariance.
    n : int
        Number of draws, at least 2.

    Returns
    -------
    ndarray, shape (..., da, db)
        Entry ``(i, j)`` is :math:`\\sqrt{(\\Sigma^{aa}_{ii}\\Sigma^{bb}_{jj} + (\\Sigma^{ab}_{ij})^2)/n}`.

    Raises
    ------
    ValueError
        When ``n < 2``.

    Examples
    --------
    Independent unit-variance ``a`` and ``b``: the sample covariance has standard error
    :math:`\\sqrt{1/n}`.

    >>> print(covariance_standard_error([[1.0]], [[1.0]], [[0.0]], 100))
    [[0.1]]
    """
    da = np.einsum("...ii->...i", np.asarray(cov_aa, dtype=float))
    db = np.einsum("...ii->...i", np.asarray(cov_bb, dtype=float))
    cov_ab = np.asarray(cov_ab, dtype=float)
    return np.sqrt((da[..., :, None] * db[..., None, :] + cov_ab**2) / _n(n))


def standardized_error(sample, truth, standard_error):
    """``(sample - truth) / standard_error``, elementwise (broadcast), as an ndarray of floats.

    Raises
    ------
    ValueError
        When a standard error is not positive.

    Examples
    --------
    >>> print(np.round(standardized_error([1.1, 0.9], 1.0, 0.05), 6))
    [ 2. -2.]
    """
    se = np.asarray(standard_error, dtype=float)
    if np.any(se <= 0):
        raise ValueError("standard errors must be positive")
    return (np.asarray(sample, dtype=float) - np.asarray(truth, dtype=float)) / se


def max_normal_bound(m, level=0.99):
    """Value that the largest :math:`|Z|` of ``m`` independent standard normals stays below with probability ``level``.

    Parameters
    ----------
    m : int
        Number of standard normals, at least 1.
    level : float, default 0.99

    Returns
    -------
    float
        :math:`\\Phi^{-1}(1/2 + \\mathrm{level}^{1/m}/2)`.

    Raises
    ------
    ValueError
        When ``m < 1``.

    Examples
    --------
    For one standard normal and level 0.95 this is the familiar 1.96:

    >>> round(max_normal_bound(1, level=0.95), 4)
    1.96
    >>> max_normal_bound(100) > max_normal_bound(10)
    True
    """
    from scipy import stats

    m = int(m)
    if m < 1:
        raise ValueError(f"m must be at least 1; got {m}")
    return float(stats.norm.ppf(0.5 + 0.5 * level ** (1.0 / m)))
