"""Table 3.1 of the thesis computed: the prediction, filtering and smoothing densities.

For the linear Gaussian model (3.1) every density of Table 3.1 is Gaussian. Each is
computed here twice:

* by recursions: the Kalman filter (:func:`~ddfilter_lite.foundations.kalman.kalman_filter`)
  forward, the model's moment propagation for predictions, and the Rauch-Tung-Striebel
  smoother (:func:`~ddfilter_lite.foundations.smoother.rts_smoother`) backward;
* by brute force: the joint Gaussian of all states and outputs (the stacked form, Eq. 3.12,
  :func:`~ddfilter_lite.foundations.gaussian.stacked_moments`) conditioned on the outputs
  that are given (Appendix A.2.2).

The rows, with ``Y_k = (y_0, .., y_k)`` and a record of ``N`` samples (indices ``0 .. N-1``):

==========================  ======================================  =========================
aim                         density                                 recursion
==========================  ======================================  =========================
marginal filtering          p(x_k | Y_k)                            Kalman filter
joint filtering             p(x_0:k | Y_k)                          smoother on Y_k
prediction                  p(x_k+1 | Y_k)                          filter, one time update
fixed-step prediction       p(x_k+T | Y_k), T >= 1                  filter, T time updates
marginal smoothing          p(x_k | Y_N-1)                          smoother on the record
joint smoothing             p(x_0:k | Y_N-1)                        smoother on the record
fixed-lag smoothing         p(x_k-l+1:k | Y_k), 1 <= l <= k + 1     smoother on Y_k
==========================  ======================================  =========================

The thesis prints the fixed-step condition as ``T > k``; any ``T >= 1`` defines the density
(see the errata).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddfilter_lite import _checks
from ddfilter_lite.foundations.gaussian import condition, stacked_moments
from ddfilter_lite.foundations.kalman import kalman_filter
from ddfilter_lite.foundations.models import check_input, check_model
from ddfilter_lite.foundations.smoother import joint_smoothing_covariance, rts_smoother

__all__ = ["Density", "table_3_1", "brute_force_density"]


@dataclass(frozen=True)
class Density:
    """One Gaussian density of Table 3.1: the states ``x_t`` for ``t`` in ``times`` given ``y_0 .. y_given``.

    Attributes
    ----------
    aim : str
        The row's name in Table 3.1 (``"marginal filtering"``, ...).
    pdf : str
        The density written out, e.g. ``"p(x_k | Y_k)"``.
    times : tuple of int
        The state indices, in stacking order.
    given : int
        Index of the last output conditioned on.
    mean : ndarray, shape (len(times) nx,)
        The states stacked in the order of ``times``.
    cov : ndarray, shape (len(times) nx, len(times) nx)
        Their joint covariance.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, table_3_1
    >>> model = LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> d = table_3_1(model, np.zeros((3, 1)), k=1, T=1, lag=1)[0]
    >>> d.aim, d.pdf, d.times, d.given, np.round(d.cov, 6)
    ('marginal filtering', 'p(x_k | Y_k)', (1,), 1, array([[0.6]]))
    """

    aim: str
    pdf: str
    times: tuple
    given: int
    mean: np.ndarray
    cov: np.ndarray


def _check(model, y, u, k, T, lag):
    check_model(model)
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] != model.ny:
        raise ValueError(f"y must have shape (N, {model.ny}) (time first); got {y.shape}")
    n = y.shape[0]
    for name, value in (("k", k), ("T", T), ("lag", lag)):
        if not isinstance(value, (int, np.integer)):
            raise TypeError(f"{name} must be an integer; got {value!r}")
    if not 0 <= k < n - 1:
        raise ValueError(f"k must satisfy 0 <= k < N - 1 = {n - 1} (smoothing needs samples after k); got {k}")
    if not 1 <= T or k + T > n - 1:
        raise ValueError(f"T must satisfy 1 <= T and k + T <= N - 1 = {n - 1}; got T = {T} with k = {k}")
    if not 1 <= lag <= k + 1:
        raise ValueError(f"lag must satisfy 1 <= lag <= k + 1 = {k + 1}; got {lag}")
    return y, check_input(u, n, model.nu)


def _predict(model, x, P, start, steps, u):
    for j in range(start, start + steps):
        A, B, C, D, G, Q, R = model.at(j)
        x, P = A @ x + B @ u[j], A @ P @ A.T + G @ Q @ G.T
    return x, _checks.symmetrize(P)


def table_3_1(model, y, u=None, *, k, T=2, lag=2):
    """Every density of Table 3.1 at time ``k`` of the record ``y``, by recursions.

    Parameters
    ----------
    model : LinearStateSpace
        With ``x0_mean`` and ``P0``.
    y : array_like, shape (N, ny)
    u : array_like, shape (N, nu), optional
    k : int
        The present, ``0 <= k < N - 1``.
    T : int, default 2
        Horizon of the fixed-step prediction, ``k + T <= N - 1``.
    lag : int, default 2
        Window of the fixed-lag smoother, ``1 <= lag <= k + 1``.

    Returns
    -------
    list of Density
        Seven densities, in the order of Table 3.1 (marginal filtering, joint filtering,
        prediction, fixed-step prediction, marginal smoothing, joint smoothing, fixed-lag
        smoothing).

    Raises
    ------
    TypeError
        When ``model`` is not a LinearStateSpace or ``k``, ``T``, ``lag`` are not integers.
    ValueError
        For a ``y`` of the wrong shape, or ``k``, ``T``, ``lag`` outside their ranges.

    Examples
    --------
    Each density computed by the recursions equals the one found by conditioning the
    stacked Gaussian (:func:`brute_force_density`):

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, random_model
    >>> model = random_model(2, 1, 0, np.random.default_rng(1))
    >>> y = np.random.default_rng(2).normal(size=(6, 1))
    >>> rows = table_3_1(model, y, k=3, T=2, lag=2)
    >>> [d.pdf for d in rows]
    ['p(x_k | Y_k)', 'p(x_0:k | Y_k)', 'p(x_k+1 | Y_k)', 'p(x_k+2 | Y_k)', 'p(x_k | Y_5)', 'p(x_0:k | Y_5)', 'p(x_k-1:k | Y_k)']
    >>> all(np.allclose(d.cov, brute_force_density(model, y, None, d.times, d.given)[1]) for d in rows)
    True
    >>> all(np.allclose(d.mean, brute_force_density(model, y, None, d.times, d.given)[0]) for d in rows)
    True
    """
    y, u = _check(model, y, u, k, T, lag)
    n = y.shape[0]
    now = kalman_filter(model, y[: k + 1], u[: k + 1])
    upto_k = rts_smoother(model, y[: k + 1], u[: k + 1])
    whole = rts_smoother(model, y, u)
    x1, P1 = _predict(model, now.x_filt[k], now.P_filt[k], k, 1, u)
    xT, PT = _predict(model, now.x_filt[k], now.P_filt[k], k, T, u)
    window = tuple(range(k - lag + 1, k + 1))
    last = n - 1
    return [
        Density("marginal filtering", "p(x_k | Y_k)", (k,), k, now.x_filt[k], now.P_filt[k]),
        Density("joint filtering", "p(x_0:k | Y_k)", tuple(range(k + 1)), k, upto_k.x_smooth.ravel(),
                joint_smoothing_covariance(upto_k, 0, k)),
        Density("prediction", "p(x_k+1 | Y_k)", (k + 1,), k, x1, P1),
        Density("fixed-step prediction", f"p(x_k+{T} | Y_k)", (k + T,), k, xT, PT),
        Density("marginal smoothing", f"p(x_k | Y_{last})", (k,), last, whole.x_smooth[k], whole.P_smooth[k]),
        Density("joint smoothing", f"p(x_0:k | Y_{last})", tuple(range(k + 1)), last, whole.x_smooth[: k + 1].ravel(),
                joint_smoothing_covariance(whole, 0, k)),
        Density("fixed-lag smoothing", f"p(x_k-{lag - 1}:k | Y_k)" if lag > 1 else "p(x_k | Y_k)", window, k,
                upto_k.x_smooth[window[0]: k + 1].ravel(), joint_smoothing_covariance(upto_k, window[0], k)),
    ]


def brute_force_density(model, y, u, times, given):
    """The Gaussian of the states at ``times`` given ``y_0 .. y_given``, by conditioning the stacked model.

    Independent of every recursion: the joint mean and covariance of all ``N`` states and
    outputs are built by stacking (Eq. 3.12), then conditioned (Appendix A.2.2).

    Parameters
    ----------
    model : LinearStateSpace
        With ``x0_mean`` and ``P0``.
    y : array_like, shape (N, ny)
    u : array_like, shape (N, nu) or None
    times : sequence of int
        State indices in ``0 .. N-1``.
    given : int
        Condition on ``y_0 .. y_given``, ``0 <= given < N``.

    Returns
    -------
    mean : ndarray, shape (len(times) nx,)
    cov : ndarray, shape (len(times) nx, len(times) nx)
        The states stacked in the order of ``times``.

    Raises
    ------
    ValueError
        When ``given`` or a time lies outside ``0 .. N-1``.

    Examples
    --------
    Given ``y_0 = 1`` of a state ``x_0 ~ N(0, 1)`` read with unit noise, ``x_0`` has mean 1/2
    and variance 1/2; the state one step later has variance ``1/2 + Q``:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> mean, cov = brute_force_density(model, np.array([[1.0], [0.0]]), None, [0, 1], 0)
    >>> print(np.round(mean, 6), np.round(cov, 6))
    [0.5 0.5] [[0.5 0.5]
     [0.5 1.5]]
    """
    y = np.asarray(y, dtype=float)
    n, nx, ny = y.shape[0], model.nx, model.ny
    if not 0 <= given < n:
        raise ValueError(f"given must index a sample of y, 0 <= given < {n}; got {given}")
    if any(not 0 <= t < n for t in times):
        raise ValueError(f"times must lie in 0 .. {n - 1}; got {tuple(times)}")
    mean, cov = stacked_moments(model, n, u)
    observed = n * nx + np.arange((given + 1) * ny)
    m, c = condition(mean, cov, observed, y[: given + 1].ravel())
    # condition() returns the other components in their original order: the states first
    idx = np.concatenate([np.arange(t * nx, (t + 1) * nx) for t in times])
    return m[idx], c[np.ix_(idx, idx)]
