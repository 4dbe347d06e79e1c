"""The fixed-interval (Rauch-Tung-Striebel) smoother: the state given the whole record.

The Kalman filter of :mod:`~ddfilter_lite.foundations.kalman` gives the filtering density
:math:`p(x_k \\mid Y_k)`; the smoother gives :math:`p(x_k \\mid Y_N)`, the "marginal smoothing"
row of the thesis's Table 3.1, by one backward pass over the filter's output
(Rauch, Tung and Striebel 1965; Särkkä 2013, Theorem 8.2):

.. math::

    J_k &= P_{k|k} A_k^\\top P_{k+1|k}^{-1},\\\\
    x_{k|N} &= x_{k|k} + J_k (x_{k+1|N} - x_{k+1|k}),\\\\
    P_{k|N} &= P_{k|k} + J_k (P_{k+1|N} - P_{k+1|k}) J_k^\\top,

for ``k = N-2 .. 0``, from :math:`x_{N-1|N} = x_{N-1|N-1}`. The lag-one cross-covariance
:math:`\\mathrm{Cov}(x_k, x_{k+1} \\mid Y_N) = J_k P_{k+1|N}` gives, by the Markov property,
every cross-covariance of the joint smoothing density,
:math:`\\mathrm{Cov}(x_i, x_j \\mid Y_N) = J_i J_{i+1} \\cdots J_{j-1} P_{j|N}` for ``i < j``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ddfilter_lite.foundations.kalman import (
    KalmanResult,
    _cho_solve,
    _cholesky,
    _product,
    _stack,
    _symmetrize,
    kalman_filter,
)

__all__ = ["SmootherResult", "rts_smoother", "joint_smoothing_covariance"]


@dataclass(frozen=True)
class SmootherResult:
    """Output of :func:`rts_smoother`; time first, ``N`` rows each.

    Attributes
    ----------
    x_smooth, P_smooth : (N, nx), (N, nx, nx)
        Smoothed means and covariances :math:`x_{k|N}`, :math:`P_{k|N}` (``N`` = the record).
    J : (N - 1, nx, nx)
        Smoother gains :math:`J_k = P_{k|k} A_k^\\top P_{k+1|k}^{-1}`.
    filtered : KalmanResult
        The forward pass it started from.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, rts_smoother
    >>> model = LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> res = rts_smoother(model, np.zeros((2, 1)))
    >>> res.x_smooth.shape, res.J.shape, round(float(res.J[0, 0, 0]), 6)
    ((2, 1), (1, 1, 1), 0.333333)
    """

    x_smooth: np.ndarray
    P_smooth: np.ndarray
    J: np.ndarray
    filtered: KalmanResult


def rts_smoother(model, y, u=None):
    """Fixed-interval smoothing of ``y`` under ``model``: :math:`p(x_k \\mid y_0, \\dots, y_{N-1})` for every ``k``.

    Parameters
    ----------
    model : LinearStateSpace
        With ``x0_mean`` and ``P0``, as for :func:`~ddfilter_lite.foundations.kalman.kalman_filter`.
    y : array_like, shape (N, ny)
    u : array_like, shape (N, nu), optional

    Returns
    -------
    SmootherResult

    Raises
    ------
    ValueError
        As :func:`~ddfilter_lite.foundations.kalman.kalman_filter` for bad data, and when a
        predicted covariance :math:`P_{k+1|k}` is singular (the gain :math:`J_k` is undefined).

    Examples
    --------
    A random walk with unit variances and two readings. The smoothed variance of
    ``x_0`` agrees with conditioning the joint Gaussian directly; the last sample's is the
    filtered one:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, brute_force_density
    >>> model = LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> y = np.array([[1.0], [2.0]])
    >>> res = rts_smoother(model, y)
    >>> print(np.round(res.P_smooth.ravel(), 6), np.round(res.filtered.P_filt.ravel(), 6))
    [0.4 0.6] [0.5 0.6]
    >>> mean, cov = brute_force_density(model, y, None, [0], 1)
    >>> print(np.round(res.x_smooth[0], 6), np.round(mean, 6), np.round(cov, 6))
    [0.8] [0.8] [[0.4]]
    """
    kf = kalman_filter(model, y, u)      # validates model, y and u
    xs, Ps, J, failed = _smoother_kernel(_stack(model.A), kf.x_filt, kf.P_filt, kf.x_pred, kf.P_pred)
    if failed >= 0:
        raise ValueError(f"the predicted covariance P_(k+1|k) at k = {failed} is singular: the smoother gain "
                         "J_k = P_(k|k) A' P_(k+1|k)^-1 is undefined (a state without process noise?)")
    return SmootherResult(xs, Ps, J, kf)


@njit(cache=True, nogil=True)
def _smoother_kernel(A, x_filt, P_filt, x_pred, P_pred):  # pragma: no cover - compiled; tested against brute force
    """The backward pass of :func:`rts_smoother` for ``k = N-2 .. 0``, compiled.

    Returns ``x_smooth, P_smooth, J`` and the first step (counting down) whose
    :math:`P_{k+1|k}` is not positive definite (-1 when none is).
    """
    n, nx = x_filt.shape
    xs = x_filt.copy()
    Ps = P_filt.copy()
    J = np.empty((max(n - 1, 0), nx, nx))
    L = np.zeros((nx, nx))
    AP = np.empty((nx, nx))
    Jt = np.empty((nx, nx))
    D = np.empty((nx, nx))
    T = np.empty((nx, nx))
    for k in range(n - 2, -1, -1):
        if not _cholesky(P_pred[k + 1], L):
            return xs, Ps, J, k
        _product(A[k if A.shape[0] > 1 else 0], P_filt[k], AP, False)
        _cho_solve(L, AP, Jt)                       # J' = P_(k+1|k)^-1 A P_(k|k)
        J[k] = Jt.T
        for i in range(nx):                         # x_(k|N) = x_(k|k) + J (x_(k+1|N) - x_(k+1|k))
            acc = 0.0
            for m in range(nx):
                acc += Jt[m, i] * (xs[k + 1, m] - x_pred[k + 1, m])
            xs[k, i] = x_filt[k, i] + acc
        D[:, :] = Ps[k + 1] - P_pred[k + 1]
        _product(J[k], D, T, False)                 # P_(k|N) = P_(k|k) + J (P_(k+1|N) - P_(k+1|k)) J'
        _product(T, J[k], Ps[k], True)
        Ps[k] += P_filt[k]
        _symmetrize(Ps[k])
    return xs, Ps, J, -1


def joint_smoothing_covariance(result, first, last):
    """Covariance of the stacked states ``[x_first; ..; x_last]`` given the whole record.

    Parameters
    ----------
    result : SmootherResult
    first, last : int
        ``0 <= first <= last < N``.

    Returns
    -------
    ndarray, shape ((last - first + 1) nx, (last - first + 1) nx)
        Block ``(i, j)`` is :math:`\\mathrm{Cov}(x_i, x_j \\mid Y_N)`; for ``i < j`` it is
        :math:`J_i \\cdots J_{j-1} P_{j|N}`.

    Raises
    ------
    TypeError
        When ``result`` is not a SmootherResult.
    ValueError
        Unless ``0 <= first <= last < N``.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, brute_force_density, rts_smoother
    >>> model = LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> y = np.array([[1.0], [2.0]])
    >>> print(np.round(joint_smoothing_covariance(rts_smoother(model, y), 0, 1), 6))
    [[0.4 0.2]
     [0.2 0.6]]
    >>> print(np.round(brute_force_density(model, y, None, [0, 1], 1)[1], 6))
    [[0.4 0.2]
     [0.2 0.6]]
    """
    if not isinstance(result, SmootherResult):
        raise TypeError(f"result must be a SmootherResult; got {type(result).__name__}")
    n, nx = result.x_smooth.shape
    if not (0 <= first <= last < n):
        raise ValueError(f"need 0 <= first <= last < N = {n}; got first = {first}, last = {last}")
    m = last - first + 1
    cov = np.zeros((m * nx, m * nx))
    for j in range(first, last + 1):
        block = result.P_smooth[j]
        bj = slice((j - first) * nx, (j - first + 1) * nx)
        cov[bj, bj] = block
        for i in range(j - 1, first - 1, -1):   # Cov(x_i, x_j) = J_i Cov(x_(i+1), x_j)
            block = result.J[i] @ block
            bi = slice((i - first) * nx, (i - first + 1) * nx)
            cov[bi, bj] = block
            cov[bj, bi] = block.T
    return cov
