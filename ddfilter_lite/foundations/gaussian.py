"""Gaussian computations of thesis Appendix A, and the stacked (batch) form of the model.

The Kalman filter is Gaussian conditioning done recursively. This module does it in one
shot, as an independent check: it writes every state and output of ``N`` steps as one
affine function of the independent Gaussians ``x_0, w_0..w_{N-2}, v_0..v_{N-1}``
(the transition equation (3.12)), forms their joint mean and covariance, and conditions
on the outputs with the partitioned-Gaussian formulas (Appendix A.2.2):

.. math::

    \\mu_{a|b} &= \\mu_a + \\Sigma_{ab}\\Sigma_{bb}^{-1}(b - \\mu_b),\\\\
    \\Sigma_{a|b} &= \\Sigma_{aa} - \\Sigma_{ab}\\Sigma_{bb}^{-1}\\Sigma_{ba}.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import block_diag, cho_factor, cho_solve

from ddfilter_lite import _checks
from ddfilter_lite.foundations.models import _check_steps, check_input

__all__ = ["condition", "stacked_moments", "transition_matrix"]


def condition(mean, cov, idx_b, value_b):
    """Condition a joint Gaussian on ``x[idx_b] = value_b`` (Appendix A.2.2).

    Parameters
    ----------
    mean : array_like, shape (n,)
    cov : array_like, shape (n, n)
    idx_b : array_like of int
        Indices of the observed components.
    value_b : array_like, shape (len(idx_b),)

    Returns
    -------
    mean_a : ndarray, shape (n - len(idx_b),)
    cov_a : ndarray, shape (n - len(idx_b), n - len(idx_b))
        Conditional mean and covariance of the other components, in their original order.

    Raises
    ------
    ValueError
        When shapes disagree or the covariance of the observed components is singular.

    Examples
    --------
    Unit variances with correlation 0.8, given the second component equals 1: mean 0.8 and
    variance :math:`1 - 0.8^2`.

    >>> import numpy as np
    >>> m, c = condition([0.0, 0.0], [[1.0, 0.8], [0.8, 1.0]], [1], [1.0])
    >>> print(np.round(m, 6), np.round(c, 6))
    [0.8] [[0.36]]
    """
    mean = np.asarray(mean, dtype=float)
    cov = np.asarray(cov, dtype=float)
    n = mean.size
    if cov.shape != (n, n):
        raise ValueError(f"cov must have shape ({n}, {n}) to match mean; got {cov.shape}")
    idx_b = np.asarray(idx_b, dtype=int)
    value_b = np.asarray(value_b, dtype=float)
    if value_b.shape != idx_b.shape:
        raise ValueError(f"value_b must have shape {idx_b.shape} like idx_b; got {value_b.shape}")
    idx_a = np.setdiff1d(np.arange(n), idx_b)
    S_bb = cov[np.ix_(idx_b, idx_b)]
    S_ab = cov[np.ix_(idx_a, idx_b)]
    try:
        factor = cho_factor(S_bb)
    except np.linalg.LinAlgError:
        raise ValueError("the covariance of the observed components is singular: cannot condition on them") from None
    gain = cho_solve(factor, S_ab.T).T
    mean_a = mean[idx_a] + gain @ (value_b - mean[idx_b])
    cov_a = cov[np.ix_(idx_a, idx_a)] - gain @ S_ab.T
    return mean_a, _checks.symmetrize(cov_a)


def transition_matrix(model, k, l):
    """:math:`\\Phi_{k,l} = A_{k-1} A_{k-2} \\cdots A_l`, :math:`\\Phi_{k,k} = I` (Eqs. 3.13a-b).

    Returns
    -------
    ndarray, shape (nx, nx)

    Raises
    ------
    ValueError
        When ``k < l``.

    Examples
    --------
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]])
    >>> print(transition_matrix(model, 3, 0).round(6), transition_matrix(model, 2, 2))
    [[0.729]] [[1.]]
    """
    if k < l:
        raise ValueError(f"Phi_(k,l) needs k >= l; got k = {k}, l = {l}")
    Phi = np.eye(model.nx)
    for i in range(l, k):
        Phi = model.at(i)[0] @ Phi
    return Phi


def stacked_moments(model, n, u=None):
    """Joint mean and covariance of ``[x_0, .., x_{N-1}, y_0, .., y_{N-1}]``, built by stacking (Eq. 3.12).

    Parameters
    ----------
    model : LinearStateSpace
        With ``x0_mean`` and ``P0``.
    n : int
        Number of steps ``N``.
    u : array_like, shape (N, nu), optional

    Returns
    -------
    mean : ndarray, shape (N (nx + ny),)
    cov : ndarray, shape (N (nx + ny), N (nx + ny))
        States first (block ``k`` is rows ``k nx .. (k+1) nx``), then outputs.

    Examples
    --------
    A random walk with unit variances: ``Var(x_k) = 1 + k``, ``Cov(x_0, x_1) = 1``, ``y = x + v``.

    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> mean, cov = stacked_moments(model, 2)
    >>> print(cov)
    [[1. 1. 1. 1.]
     [1. 2. 1. 2.]
     [1. 1. 2. 1.]
     [1. 2. 1. 3.]]
    """
    n = _check_steps(model, n)
    u = check_input(u, n, model.nu)
    x0_mean, P0 = model.require_initial()
    nx, nw = model.nx, model.nw
    # x = T0 x_0 + Tw w + Tu u   with w = [w_0 .. w_{N-2}], u = [u_0 .. u_{N-1}]
    T0 = np.zeros((n * nx, nx))
    Tw = np.zeros((n * nx, max(n - 1, 0) * nw))
    xu = np.zeros(n * nx)
    for k in range(n):
        T0[k * nx:(k + 1) * nx] = transition_matrix(model, k, 0)
        for i in range(k):
            A, B, C, D, G, Q, R = model.at(i)
            Phi = transition_matrix(model, k, i + 1)
            Tw[k * nx:(k + 1) * nx, i * nw:(i + 1) * nw] = Phi @ G
            xu[k * nx:(k + 1) * nx] += Phi @ B @ u[i]
    Qs = block_diag(*[model.at(i)[5] for i in range(n - 1)]) if n > 1 else np.zeros((0, 0))
    Rs = block_diag(*[model.at(k)[6] for k in range(n)])
    Cs = block_diag(*[model.at(k)[2] for k in range(n)])
    yu = np.concatenate([model.at(k)[3] @ u[k] for k in range(n)])
    x_mean = T0 @ x0_mean + xu
    Sxx = T0 @ P0 @ T0.T + Tw @ Qs @ Tw.T
    y_mean = Cs @ x_mean + yu
    Sxy = Sxx @ Cs.T
    Syy = Cs @ Sxx @ Cs.T + Rs
    mean = np.concatenate([x_mean, y_mean])
    cov = np.block([[Sxx, Sxy], [Sxy.T, Syy]])
    return mean, _checks.symmetrize(cov)
