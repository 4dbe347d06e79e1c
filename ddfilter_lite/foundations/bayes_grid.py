"""The Bayesian filtering recursion of Sections 3.2.3-3.2.6, evaluated on a grid.

For a scalar model the prediction (Chapman-Kolmogorov, Eq. 3.45) and the correction
(Bayes' rule, Eq. 3.47) can be computed numerically for *any* densities by discretizing
the state on a fine grid:

.. math::

    &p(x_{k+1} \\mid Y_k)\\\\
    &\\quad = \\int f(x_{k+1} \\mid x_k)\\, p(x_k \\mid Y_k)\\, dx_k,\\\\
    &p(x_k \\mid Y_k)\\\\
    &\\quad \\propto g(y_k \\mid x_k)\\, p(x_k \\mid Y_{k-1}).

For the linear Gaussian model these densities are Gaussian and the Kalman filter gives
their means and variances in closed form (Section 3.2.7); the grid filter is an
independent computation of the same quantities, and shows the densities themselves
(Fig. 3.2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["GridDensities", "grid_bayes_filter", "gaussian_pdf"]


def gaussian_pdf(x, mean, var):
    """Density of N(mean, var) at ``x`` (an ndarray shaped like ``x``).

    Raises
    ------
    ValueError
        When ``var`` is not positive.

    Examples
    --------
    >>> import numpy as np
    >>> print(np.round(gaussian_pdf([0.0, 1.0], 0.0, 1.0), 6), round(1 / np.sqrt(2 * np.pi), 6))
    [0.398942 0.241971] 0.398942
    """
    if var <= 0:
        raise ValueError(f"var must be positive; got {var}")
    return np.exp(-0.5 * (np.asarray(x) - mean) ** 2 / var) / np.sqrt(2 * np.pi * var)


@dataclass(frozen=True)
class GridDensities:
    """Output of :func:`grid_bayes_filter`.

    Attributes
    ----------
    grid : ndarray, shape (n_grid,)
    prior : ndarray, shape (N, n_grid)
        Row ``k``: :math:`p(x_k \\mid Y_{k-1})` on the grid (row 0 is the initial prior).
    likelihood : ndarray, shape (N, n_grid)
        Row ``k``: :math:`g(y_k \\mid x_k)` as a function of :math:`x_k` (not normalized).
    posterior : ndarray, shape (N, n_grid)
        Row ``k``: :math:`p(x_k \\mid Y_k)`, Eq. (3.47).

    Examples
    --------
    >>> import numpy as np
    >>> dens = grid_bayes_filter(1.0, 1.0, 1.0, 1.0, 2.0, 1.0, [1.0], np.linspace(-8, 8, 801))
    >>> dens.prior.shape, dens.posterior.shape
    ((1, 801), (1, 801))
    >>> mean, var = dens.moments("prior")
    >>> print(np.round(mean, 6), np.round(var, 6))
    [2.] [1.]
    """

    grid: np.ndarray
    prior: np.ndarray
    likelihood: np.ndarray
    posterior: np.ndarray

    def moments(self, which="posterior"):
        """Means and variances of the chosen densities, by numerical integration (Riemann sum).

        Parameters
        ----------
        which : {"posterior", "prior", "likelihood"}, default "posterior"

        Returns
        -------
        mean, var : ndarray, shape (N,)
        """
        dens = getattr(self, which)
        dx = self.grid[1] - self.grid[0]
        mean = dens @ self.grid * dx
        var = dens @ self.grid**2 * dx - mean**2
        return mean, var


def grid_bayes_filter(a, c, q, r, x0_mean, p0, y, grid):
    """Grid evaluation of (3.45)/(3.47) for ``x_{k+1} = a x_k + w``, ``y_k = c x_k + v``.

    Parameters
    ----------
    a, c : float
    q, r : float
        Variances of ``w`` and ``v`` (positive).
    x0_mean, p0 : float
        Prior of the state at the first reading.
    y : array_like, shape (N,)
    grid : array_like, shape (n,)
        Evenly spaced, wide enough to hold the densities.

    Returns
    -------
    GridDensities
        Prior, likelihood and posterior on ``grid`` at every step, shape (N, n) each.

    Raises
    ------
    ValueError
        For a grid that is not evenly spaced 1-D of at least 3 points, an empty or
        non-finite ``y``, or a non-positive ``q``, ``r`` or ``p0``.

    Examples
    --------
    The grid reproduces the Kalman filter: from the prior ``N(0, 1)`` a reading ``y = 1`` with
    unit noise gives the posterior ``N(1/2, 1/2)``, and the prediction with ``q = 1`` has variance 3/2.

    >>> import numpy as np
    >>> dens = grid_bayes_filter(1.0, 1.0, 1.0, 1.0, 0.0, 1.0, [1.0, 0.0], np.linspace(-8, 8, 801))
    >>> mean, var = dens.moments()
    >>> print(np.round(mean[0], 6), np.round(var[0], 6))
    0.5 0.5
    >>> print(np.round(dens.moments("prior")[1], 6))
    [1.  1.5]
    """
    grid = np.asarray(grid, dtype=float)
    if grid.ndim != 1 or grid.size < 3 or not np.allclose(np.diff(grid), grid[1] - grid[0]):
        raise ValueError("grid must be an evenly spaced 1-D array of at least 3 points")
    y = np.asarray(y, dtype=float)
    if y.ndim != 1 or y.size == 0 or not np.all(np.isfinite(y)):
        raise ValueError(f"y must be a non-empty finite 1-D array; got shape {y.shape}")
    for name, v in (("q", q), ("r", r), ("p0", p0)):
        if not v > 0:
            raise ValueError(f"{name} must be positive; got {v}")
    dx = grid[1] - grid[0]
    transition = gaussian_pdf(grid[:, None], a * grid[None, :], q)  # f(x' | x), rows x', cols x
    n = y.size
    prior = np.empty((n, grid.size))
    like = np.empty_like(prior)
    post = np.empty_like(prior)
    p = gaussian_pdf(grid, x0_mean, p0)
    for k in range(n):
        prior[k] = p
        like[k] = gaussian_pdf(y[k], c * grid, r)  # g(y_k | x_k) as a function of x_k
        unnorm = like[k] * p  # Bayes' rule (3.47), numerator
        evidence = unnorm.sum() * dx  # p(y_k | Y_{k-1})
        post[k] = unnorm / evidence
        p = transition @ post[k] * dx  # Chapman-Kolmogorov (3.45)
    return GridDensities(grid, prior, like, post)
