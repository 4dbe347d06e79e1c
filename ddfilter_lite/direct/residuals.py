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

from ddfilter_lite import _checks
from ddfilter_lite.foundations.kalman import steady_state_kalman

__all__ = ["autocovariance", "autocorrelation", "WhitenessResult", "whiteness_test", "cross_correlation",
           "ResidualAnalysis", "residual_analysis", "oe_residual_autocorrelation"]


def _series(e, name="e"):
    return _checks.series(e, name, min_rows=2)


def autocovariance(e, max_lag):
    """Sample autocovariances :math:`\\hat R(\\tau) = \\frac1N \\sum_k e_{k+\\tau} e_k^\\top`, ``tau = 0..max_lag``.

    The mean is not removed (innovations have zero mean by construction).

    Parameters
    ----------
    e : array_like, shape (N,) or (N, n)
    max_lag : int
        ``0 <= max_lag < N``.

    Returns
    -------
    ndarray, shape (max_lag + 1, n, n)

    Raises
    ------
    ValueError
        For ``N < 2``, NaN or inf, or ``max_lag`` outside ``0 .. N-1``.

    Examples
    --------
    >>> print(autocovariance([1.0, -1.0, 1.0, -1.0], 1).ravel())  # R(1) = -3/4: three products over N = 4
    [ 1.   -0.75]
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
        Row 0 is 1.

    Raises
    ------
    ValueError
        As :func:`autocovariance`, and for a column that is identically zero.

    Examples
    --------
    An AR(1) sequence :math:`e_k = 0.8 e_{k-1} + w_k` has autocorrelation :math:`0.8^\\tau`:

    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> e = lfilter([1.0], [1.0, -0.8], np.random.default_rng(0).normal(size=100000))
    >>> print(np.round(autocorrelation(e, 2).ravel(), 2), [1.0, 0.8, 0.64])
    [1.   0.8  0.64] [1.0, 0.8, 0.64]
    """
    R = autocovariance(e, max_lag)
    diag = np.einsum("tii->ti", R)
    if np.any(diag[0] <= 0):
        raise ValueError("a column of e is identically zero: its autocorrelation is undefined")
    return diag / diag[0]


@dataclass(frozen=True)
class WhitenessResult:
    """Outcome of :func:`whiteness_test` for each column of the sequence.

    Attributes
    ----------
    acf : ndarray, shape (max_lag + 1, n)
        The autocorrelations, row 0 is 1.
    bound : float
        :math:`z_{(1+\\text{level})/2}/\\sqrt{N}`, the bound for the lags ``>= 1``.
    fraction_outside : ndarray, shape (n,)
        Fraction of the lags ``1 .. max_lag`` outside the bound.
    q_statistic : ndarray, shape (n,)
        Portmanteau statistic :math:`N\\sum_{\\tau=1}^{m}\\hat r(\\tau)^2`.
    p_value : ndarray, shape (n,)
        Its :math:`\\chi^2_m` upper tail, ``m = max_lag``.
    level : float

    Examples
    --------
    >>> import numpy as np
    >>> res = whiteness_test(np.random.default_rng(0).normal(size=(1000, 2)), max_lag=10)
    >>> res.acf.shape, round(res.bound, 4), res.white
    ((11, 2), 0.062, array([ True,  True]))
    """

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
    """Autocorrelation whiteness test of each column of ``e`` (see the module docstring).

    Parameters
    ----------
    e : array_like, shape (N,) or (N, n)
    max_lag : int, default 20
    level : float, default 0.95

    Returns
    -------
    WhitenessResult

    Raises
    ------
    ValueError
        For ``level`` outside (0, 1), ``max_lag < 1``, and as :func:`autocorrelation`.

    Examples
    --------
    White noise passes, the AR(1) sequence built from it does not:

    >>> import numpy as np
    >>> from scipy.signal import lfilter
    >>> w = np.random.default_rng(0).normal(size=1000)
    >>> whiteness_test(w).white, whiteness_test(lfilter([1.0], [1.0, -0.5], w)).white
    (array([ True]), array([False]))
    """
    from scipy import stats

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


def cross_correlation(e, u, max_lag):
    """Normalized cross-correlation :math:`\\hat r_{e_i u_j}(\\tau)` for ``tau = -max_lag..max_lag``.

    :math:`\\hat R_{eu}(\\tau) = \\frac1N\\sum_k e_{k+\\tau}u_k^\\top`, divided by
    :math:`\\sqrt{\\hat R_{e_i}(0)\\hat R_{u_j}(0)}`; positive ``tau`` means the residual *follows*
    the input. Inputs are centred first.

    Returns
    -------
    lags : ndarray, shape (2 max_lag + 1,)
    ccf : ndarray, shape (2 max_lag + 1, ne, nu)

    Raises
    ------
    ValueError
        For lengths that differ, ``max_lag`` outside ``0 .. N-1``, or a zero column.

    Examples
    --------
    A residual that repeats the input one step later, :math:`e_k = u_{k-1}`, peaks at lag +1:

    >>> import numpy as np
    >>> u = np.random.default_rng(0).normal(size=1001)
    >>> lags, ccf = cross_correlation(u[:-1], u[1:], 2)
    >>> lags, np.round(ccf[:, 0, 0], 1) + 0.0
    (array([-2, -1,  0,  1,  2]), array([0., 0., 0., 1., 0.]))
    """
    e = _series(e, "e")
    u = _series(u, "u")
    n = e.shape[0]
    if u.shape[0] != n:
        raise ValueError(f"e and u must have the same length; got {n} and {u.shape[0]}")
    max_lag = int(max_lag)
    if not 0 <= max_lag < n:
        raise ValueError(f"max_lag must be in 0..N-1 = 0..{n - 1}; got {max_lag}")
    u = u - u.mean(axis=0)
    scale = np.sqrt(np.outer(np.sum(e**2, axis=0), np.sum(u**2, axis=0))) / n
    if np.any(scale <= 0):
        raise ValueError("a residual or input column is identically zero: its correlation is undefined")
    lags = np.arange(-max_lag, max_lag + 1)
    ccf = np.empty((lags.size, e.shape[1], u.shape[1]))
    for i, tau in enumerate(lags):
        if tau >= 0:
            ccf[i] = e[tau:].T @ u[: n - tau] / n
        else:
            ccf[i] = e[: n + tau].T @ u[-tau:] / n
    return lags, ccf / scale


@dataclass(frozen=True)
class ResidualAnalysis:
    """Whiteness and independence tests of residuals, in the style of MATLAB's ``resid`` (Sec. 7.1.6).

    Attributes
    ----------
    acf : ndarray (max_lag + 1, ne)
        Autocorrelation of each residual component, lags ``0..max_lag``.
    lags : ndarray (2 max_lag + 1,)
    ccf : ndarray (2 max_lag + 1, ne, nu)
        Cross-correlation of each residual component with each filter input.
    bound : float
        Normal-approximation bound :math:`z_{(1+\\text{level})/2}/\\sqrt{N}`.
    level : float
    auto_violations : list of (component, lag)
        Lags ``>= 1`` where the autocorrelation leaves the bounds.
    cross_violations : list of (component, input, lag)
        Every lag, negative ones included.
    white, independent : ndarray of bool
        Portmanteau tests at ``1 - level``: per component, and per (component, input) over
        the lags ``tau >= 0`` only (the residual at or after the input). At negative lags a
        filter's residual is correlated with its *later* inputs whenever those carry
        information about an earlier error (for a filter that uses ``y_k``, always), so
        those lags say nothing about the model; they are reported in
        :attr:`cross_violations` and shown in the plots.
    p_white, p_independent : ndarray
        The p-values of those portmanteau tests (chi-square with ``max_lag`` and ``max_lag + 1`` degrees of
        freedom): ``white`` is ``p_white > 1 - level``, ``independent`` is ``p_independent > 1 - level``.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> ra = residual_analysis(rng.normal(size=2000), rng.normal(size=2000), max_lag=10)
    >>> ra.white, ra.independent, ra.acf.shape, ra.ccf.shape
    (array([ True]), array([[ True]]), (11, 1), (21, 1, 1))
    """

    acf: np.ndarray
    lags: np.ndarray
    ccf: np.ndarray
    bound: float
    level: float
    auto_violations: list
    cross_violations: list
    white: np.ndarray
    independent: np.ndarray
    p_white: np.ndarray = None
    p_independent: np.ndarray = None

    @property
    def causal_violations(self):
        """Cross-correlation violations at lags ``tau >= 0``."""
        return [v for v in self.cross_violations if v[2] >= 0]

    def expected_violations(self):
        """Expected lags outside the bounds per component for white, independent residuals.

        Returns ``(auto, cross_causal)`` (floats): for lags ``1..M`` and for lags ``0..M``
        (``cross_causal`` per (component, input) pair), ``M = max_lag``.
        """
        m = self.acf.shape[0] - 1
        return (1 - self.level) * m, (1 - self.level) * (m + 1)


def residual_analysis(e, u, max_lag=25, level=0.99):
    """Whiteness test of residuals ``e`` and their independence from the filter inputs ``u``.

    Parameters
    ----------
    e : array_like, shape (N,) or (N, ne)
    u : array_like, shape (N,) or (N, nu)
        The inputs of the filter (for the direct filter: ``y_k`` and ``u_(k-1)``).
    max_lag : int, default 25
    level : float, default 0.99
        Confidence level of the bounds (MATLAB's ``resid`` default).

    Returns
    -------
    ResidualAnalysis

    Raises
    ------
    ValueError
        For ``level`` outside (0, 1), and as :func:`autocorrelation` and :func:`cross_correlation`.

    Examples
    --------
    Residuals that still contain the input fail the independence test:

    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> u = rng.normal(size=2000)
    >>> e = rng.normal(size=2000) + 0.5 * np.concatenate([[0.0], u[:-1]])
    >>> ra = residual_analysis(e, u, max_lag=10)
    >>> ra.independent, (0, 0, 1) in ra.causal_violations
    (array([[False]]), True)
    """
    from scipy import stats

    e = _series(e, "e")
    u = _series(u, "u")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1); got {level}")
    n = e.shape[0]
    acf = autocorrelation(e, max_lag)
    lags, ccf = cross_correlation(e, u, max_lag)
    bound = float(stats.norm.ppf(0.5 + level / 2) / np.sqrt(n))
    auto_v = [(i, int(t)) for t in range(1, max_lag + 1) for i in range(e.shape[1]) if abs(acf[t, i]) > bound]
    cross_v = [(i, j, int(lags[t])) for t in range(lags.size) for i in range(e.shape[1]) for j in range(u.shape[1])
               if abs(ccf[t, i, j]) > bound]
    q_auto = n * np.sum(acf[1:] ** 2, axis=0)
    q_cross = n * np.sum(ccf[lags >= 0] ** 2, axis=0)
    p_white, p_independent = stats.chi2.sf(q_auto, df=max_lag), stats.chi2.sf(q_cross, df=max_lag + 1)
    return ResidualAnalysis(
        acf=acf, lags=lags, ccf=ccf, bound=bound, level=level, auto_violations=auto_v, cross_violations=cross_v,
        white=p_white > 1 - level, independent=p_independent > 1 - level, p_white=p_white, p_independent=p_independent,
    )


def oe_residual_autocorrelation(model, Sigma_e, max_lag):
    """Autocorrelation of the residuals of the optimal direct filter, :math:`\\rho_k = z_k - \\hat z_{k|k}` (Section 6.3).

    At the optimum the OE residual is the filtering error plus the desired-variable noise,
    :math:`\\rho_k = \\delta_k + e_k`. The error obeys
    :math:`\\delta_k = A_1 \\delta_{k-1} + (I - K C) w_{k-1} - K v_k` with :math:`A_1 = (I - KC)A`
    and a noise independent of the past, so :math:`E[\\delta_{k+\\tau}\\delta_k^\\top] = A_1^\\tau P`
    (:math:`P = P_{k|k}` of the steady-state filter), and with :math:`e` white,

    .. math::

        E[\\rho_{k+\\tau}\\rho_k^\\top] = {}& A_1^\\tau P \\;(\\tau \\ge 1),\\\\
        & P + \\Sigma_e \\;(\\tau = 0):

    the residuals are coloured (the univariate lag-1 value is :math:`A_1 P / (P + \\Sigma_e)`,
    Exercise 6.2), so a whiteness test on them rejects even the optimal filter.

    Parameters
    ----------
    model : LinearStateSpace
        The true system (time invariant).
    Sigma_e : array_like, shape (nx, nx) (or a scalar when ``nx = 1``)
    max_lag : int
        Non-negative.

    Returns
    -------
    ndarray, shape (max_lag + 1, nx)
        Per component, the autocorrelations at lags ``0 .. max_lag`` (row 0 is 1), in the
        layout of :func:`autocorrelation`.

    Raises
    ------
    ValueError
        For a negative ``max_lag``, a ``Sigma_e`` that is not an (nx, nx) covariance, and as
        :func:`~ddfilter_lite.foundations.kalman.steady_state_kalman`.

    Examples
    --------
    The univariate lag-1 value is :math:`A_1 P/(P + \\Sigma_e)` with :math:`P = P_{k|k}`:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, steady_state_kalman
    >>> model = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]])
    >>> ss = steady_state_kalman(model)
    >>> A1, P = ss.filter.A1[0, 0], ss.P_filt[0, 0]
    >>> rho = oe_residual_autocorrelation(model, 0.5, 2)
    >>> print(np.round(rho.ravel(), 6), round(float(A1 * P / (P + 0.5)), 6))
    [1.       0.197247 0.071469] 0.197247
    """
    max_lag = int(max_lag)
    if max_lag < 0:
        raise ValueError(f"max_lag must be non-negative; got {max_lag}")
    ss = steady_state_kalman(model)
    nx = ss.P_filt.shape[0]
    Se = _checks.covariance(np.atleast_2d(np.asarray(Sigma_e, dtype=float)), "Sigma_e")
    if Se.shape != (nx, nx):
        raise ValueError(f"Sigma_e must have shape ({nx}, {nx}); got {Se.shape}")
    A1, P = ss.filter.A1, ss.P_filt
    var = np.diag(P + Se)
    out = np.empty((max_lag + 1, nx))
    out[0] = 1.0
    M = np.eye(nx)
    for tau in range(1, max_lag + 1):
        M = A1 @ M
        out[tau] = np.diag(M @ P) / var
    return out
