"""Performance measures of Chapter 7: the NRMSE fit (Eq. 7.20), its closed form for the Baseline, the SNR (Eq. 7.4)."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from numba import njit

from ddfilter_lite import _checks
from ddfilter_lite.engine.compiling import kernel_array
from ddfilter_lite.foundations.kalman import SteadyStateFilter, steady_state_kalman
from ddfilter_lite.foundations.models import check_input

__all__ = ["nrmse_fit", "filter_fit", "baseline_fit", "snr"]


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
    with np.errstate(invalid="ignore", over="ignore"):
        err = np.linalg.norm(z - z_hat, axis=0)
    return _fit_percent(err, np.linalg.norm(z - z.mean(axis=0), axis=0))


def _fit_percent(err, spread):
    """(7.20) from the norms of the error and of the centred ``z``; ``-inf`` where not finite."""
    if np.any(spread == 0):
        raise ValueError("z is constant in a component: the NRMSE fit is undefined")
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        fit = 100.0 * (1.0 - err / spread)
    return np.where(np.isfinite(fit), fit, -np.inf)


def filter_fit(flt, y, z, start, u=None, restart=False):
    r"""NRMSE fit (7.20) on ``k >= start`` of the steady-state filter ``flt`` run on ``y`` (and ``u``).

    The same number as :func:`nrmse_fit` of ``z[start:]`` and the filter's estimates (up to
    rounding: the sums run in time order), computed in one compiled pass without forming the
    estimates: the Monte-Carlo replicas score five filters on every record, and each
    ``apply`` with its ``nrmse_fit`` cost several times the filtering itself.

    .. math::

        \hat z_k &= A^{[1]} \hat z_{k-1} + B^{[0]}_y y_k + B^{[1]}_u u_{k-1},\\
        \text{fit}_i &= 100 \left(1 - \frac{\|z_i - \hat z_i\|}{\|z_i - \bar z_i\|}\right)\\
        &\quad \text{ over } k \ge \texttt{start}.

    Parameters
    ----------
    flt : SteadyStateFilter
    y : array_like, shape (N, ny)
    z : array_like, shape (N, nz)
        The true desired variable (only ``k >= start`` is read).
    start : int
        First scored sample, ``0 <= start <= N - 2``.
    u : array_like, shape (N, nu), optional
        Required when the filter has an input.
    restart : bool, default False
        ``False``: the filter runs over the whole record from :math:`\hat z_{-1} = 0`,
        :math:`u_{-1} = 0` (:meth:`~ddfilter_lite.foundations.kalman.SteadyStateFilter.apply`
        on ``y``). ``True``: it starts from zero at ``k = start`` with the input before it
        known (``apply(y[start:], u[start:], u_prev=u[start - 1])``).

    Returns
    -------
    ndarray, shape (nz,)
        ``-inf`` where the estimates are not finite (a diverging filter).

    Raises
    ------
    ValueError
        For arrays of the wrong shape, non-finite data, a ``start`` out of range, or a
        ``z`` constant on the scored samples.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate, stationary_initial, steady_state_kalman
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> tr = simulate(model, 2000, np.random.default_rng(0))
    >>> flt = steady_state_kalman(model).filter
    >>> a, b = filter_fit(flt, tr.y, tr.x, 500), nrmse_fit(tr.x[500:], flt.apply(tr.y)[500:])
    >>> bool(abs(a[0] - b[0]) < 1e-10)
    True
    """
    if not isinstance(flt, SteadyStateFilter):
        raise TypeError(f"flt must be a SteadyStateFilter; got {type(flt).__name__}")
    y = _checks.matrix(y, "y", (None, flt.ny))
    n = y.shape[0]
    z = _checks.matrix(z, "z", (n, flt.nz))
    u = check_input(u, n, flt.nu, owner="the filter")
    if isinstance(start, bool) or int(start) != start or not 0 <= start <= n - 2:
        raise ValueError(f"start must be an integer in [0, N - 2] = [0, {n - 2}]; got {start!r}")
    start = int(start)
    if restart and flt.nu and start == 0:
        raise ValueError("restart=True needs start >= 1 when the filter has an input (u[start - 1] is used)")
    # writable float copies where needed: one compiled version of the kernel (engine.compiling.kernel_array)
    spread2, err2 = _filter_fit_kernel(kernel_array(flt.A1), kernel_array(flt.By0), kernel_array(flt.Bu1),
                                       kernel_array(y), kernel_array(u), kernel_array(z),
                                       start, start if restart else 0)
    with np.errstate(invalid="ignore", over="ignore"):
        return _fit_percent(np.sqrt(err2), np.sqrt(spread2))


@njit(cache=True, nogil=True)
def _filter_fit_kernel(A1, By0, Bu1, y, u, z, start, k0):  # pragma: no cover - compiled; tested against nrmse_fit
    n, nz = z.shape
    ny, nu = y.shape[1], u.shape[1]
    m = n - start
    mean = np.zeros(nz)
    for k in range(start, n):
        for i in range(nz):
            mean[i] += z[k, i]
    spread = np.zeros(nz)
    for i in range(nz):
        mean[i] /= m
    for k in range(start, n):
        for i in range(nz):
            d = z[k, i] - mean[i]
            spread[i] += d * d
    err = np.zeros(nz)
    s = np.zeros(nz)
    new = np.empty(nz)
    for k in range(k0, n):
        for i in range(nz):  # the order of apply's sums: the inputs' terms, then A1 times the state
            acc = 0.0
            for j in range(ny):
                acc += By0[i, j] * y[k, j]
            if k > 0:
                for j in range(nu):
                    acc += Bu1[i, j] * u[k - 1, j]
            for j in range(nz):
                acc += A1[i, j] * s[j]
            new[i] = acc
        for i in range(nz):
            s[i] = new[i]
            if k >= start:
                d = z[k, i] - s[i]
                err[i] += d * d
    return spread, err


def baseline_fit(model, C2=None):
    """The NRMSE fit (7.20) the Baseline (the optimal steady-state filter) reaches on a long record, per state.

    On a long stationary record :math:`\\|x - \\hat x\\|^2 / N \\to P` (the filtered error
    covariance :math:`P_{k|k}` of the steady-state filter) and :math:`\\|x - \\bar x\\|^2 / N \\to \\Pi`
    (the stationary state covariance, :math:`\\Pi = A \\Pi A^\\top + G Q G^\\top`), so per component

    .. math::

        \\text{fit}_i \\to 100 \\left(1 - \\sqrt{P_{ii} / \\Pi_{ii}}\\right);

    for the univariate example :math:`\\Pi = Q / (1 - A^2)`. A finite validation set scatters
    around it (and sits slightly below: the square root is concave). For a desired variable
    :math:`z = C_2 x` estimated as :math:`C_2 \\hat x`, :math:`P` and :math:`\\Pi` become
    :math:`C_2 P C_2^\\top` and :math:`C_2 \\Pi C_2^\\top`. Without input only: an input adds its
    own spread to the state's.

    Parameters
    ----------
    model : LinearStateSpace
        Time invariant with a stable ``A``.
    C2 : array_like, shape (nz, nx), optional
        The desired variable ``z = C2 x``; ``None`` is the whole state.

    Returns
    -------
    ndarray, shape (nx,) or (nz,)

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
    P = steady_state_kalman(model).P_filt
    if C2 is not None:
        C2 = np.atleast_2d(np.asarray(C2, dtype=float))
        if C2.shape[1] != model.nx:
            raise ValueError(f"C2 must have {model.nx} columns (z = C2 x); got shape {C2.shape}")
        P, Pi = C2 @ P @ C2.T, C2 @ Pi @ C2.T
    return 100 * (1 - np.sqrt(np.diag(P) / np.diag(Pi)))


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
