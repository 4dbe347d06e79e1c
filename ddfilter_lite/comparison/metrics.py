"""Performance measures of Chapter 7: the NRMSE fit (Eq. 7.20), its closed form for the Baseline, the SNR (Eq. 7.4)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ddfilter_lite import _checks
from ddfilter_lite.foundations.kalman import steady_state_kalman

__all__ = ["nrmse_fit", "baseline_fit", "snr"]


def _pair(a, b, names):
    # no finiteness check: a diverging filter's estimates are scored (-inf), not rejected
    a = _checks.series(a, names[0], check_finite=False) if np.ndim(a) in (1, 2) else np.asarray(a, dtype=float)
    b = _checks.series(b, names[1], check_finite=False) if np.ndim(b) in (1, 2) else np.asarray(b, dtype=float)
    if a.shape != b.shape or a.ndim != 2 or a.shape[0] < 2:
        raise ValueError(f"{names[0]} and {names[1]} must have the same shape (N, n), N >= 2; got {a.shape} and {b.shape}")
    return a, b


def nrmse_fit(z, z_hat):
    """NRMSE fit in percent, per component (Eq. 7.20): :math:`100(1 - \\|z - \\hat z\\| / \\|z - \\bar z\\|)`.

    100 is a perfect estimate, 0 is no better than the mean, negative is worse than the mean.
    Non-finite estimates (a diverging filter) give ``-inf``.

    Parameters
    ----------
    z : array_like, shape (N, n) or (N,)
        The true desired variable.
    z_hat : array_like, shape like ``z``
        Its estimate.

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ValueError
        When the shapes differ, ``N < 2``, or ``z`` is constant in a component.

    Examples
    --------
    A perfect estimate scores 100, the mean 0:

    >>> import numpy as np
    >>> z = np.array([1.0, 2.0, 3.0, 4.0])
    >>> print(nrmse_fit(z, z), nrmse_fit(z, np.full(4, z.mean())), np.round(nrmse_fit(z, z + 0.5), 4))
    [100.] [0.] [55.2786]
    """
    z, z_hat = _pair(z, z_hat, ("z", "z_hat"))
    spread = np.linalg.norm(z - z.mean(axis=0), axis=0)
    if np.any(spread == 0):
        raise ValueError("z is constant in a component: the NRMSE fit is undefined")
    with np.errstate(invalid="ignore", over="ignore"):
        err = np.linalg.norm(z - z_hat, axis=0)
    fit = 100.0 * (1.0 - err / spread)
    return np.where(np.isfinite(fit), fit, -np.inf)


def baseline_fit(model):
    """The NRMSE fit (7.20) the Baseline (the optimal steady-state filter) reaches on a long record, per state.

    On a long stationary record :math:`\\|x - \\hat x\\|^2 / N \\to P` (the filtered error
    covariance :math:`P_{k|k}` of the steady-state filter) and :math:`\\|x - \\bar x\\|^2 / N \\to \\Pi`
    (the stationary state covariance, :math:`\\Pi = A \\Pi A^\\top + G Q G^\\top`), so per component

    .. math::

        \\text{fit}_i \\to 100 \\left(1 - \\sqrt{P_{ii} / \\Pi_{ii}}\\right);

    for the univariate example :math:`\\Pi = Q / (1 - A^2)`. A finite validation set scatters
    around it (and sits slightly below: the square root is concave).

    Parameters
    ----------
    model : LinearStateSpace
        Time invariant with a stable ``A``.

    Returns
    -------
    ndarray, shape (nx,)

    Raises
    ------
    ValueError
        For a time-varying model or an unstable ``A``; the errors of
        :func:`~ddfilter_lite.foundations.kalman.steady_state_kalman`.

    Examples
    --------
    The closed form against the Kalman filter run over a long simulated record:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate, stationary_initial, steady_state_kalman
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> tr = simulate(model, 100000, np.random.default_rng(0))
    >>> x_hat = steady_state_kalman(model).filter.apply(tr.y)
    >>> print(np.round(baseline_fit(model), 1), np.round(nrmse_fit(tr.x, x_hat), 1))
    [66.3] [66.3]
    """
    if not model.time_invariant:
        raise ValueError("the closed-form Baseline fit needs a time-invariant model")
    A, _, _, _, G, Q, _ = model.at(0)
    if _checks.spectral_radius(A) >= 1:
        raise ValueError("the closed-form Baseline fit needs a stable A (a stationary state)")
    GQG = G @ Q @ G.T
    Pi = GQG / (1 - A**2) if model.nx == 1 else sla.solve_discrete_lyapunov(A, GQG)
    return 100 * (1 - np.sqrt(np.diag(steady_state_kalman(model).P_filt) / np.diag(Pi)))


def snr(signal, noise):
    """Signal-to-noise ratio of Eq. (7.4): mean square of the signal over that of the noise, per component.

    Parameters
    ----------
    signal, noise : array_like, shape (N, n) or (N,)
        E.g. ``C x`` and ``v`` (7.4a), or ``x`` and ``e`` (7.4b).

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ValueError
        When the shapes differ or ``N < 2``.

    Examples
    --------
    >>> import numpy as np
    >>> print(snr([[2.0], [-2.0]], [[1.0], [1.0]]))
    [4.]
    """
    s, n = _pair(signal, noise, ("signal", "noise"))
    return np.mean(s**2, axis=0) / np.mean(n**2, axis=0)
