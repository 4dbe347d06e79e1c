"""The g-h filter (complementary, alpha-beta filter) of thesis Chapter 2.

The filter tracks a value ``x`` and its rate of change ``dx`` from noisy readings ``z``
taken every ``dt``. Each step predicts, then corrects on the residual
(Algorithm 2.2 of the thesis, Section 2.1):

.. math::

    \\bar x_k &= \\hat x_{k-1} + \\widehat{dx}_{k-1}\\, \\Delta t, && \\text{(predict)}\\\\
    \\overline{dx}_k &= \\widehat{dx}_{k-1}\\\\
    r_k &= z_k - \\bar x_k && \\text{(residual)}\\\\
    \\widehat{dx}_k &= \\overline{dx}_k + h\\, r_k / \\Delta t, && \\text{(correct)}\\\\
    \\hat x_k &= \\bar x_k + g\\, r_k

With ``h = 0`` the rate is never corrected and the filter is Algorithm 2.1 (fixed gain
rate). Written as a state recursion in ``s_k = [x_k, dx_k]`` the filter is

.. math::

    s_k &= (I - K H) F s_{k-1} + K z_k,\\\\
    F &= \\begin{bmatrix}1 & \\Delta t\\\\ 0 & 1\\end{bmatrix},\\\\
    H &= [1\\;\\; 0],\\; K = [g,\\; h/\\Delta t]^\\top,

which is the steady-state Kalman filter of a constant-velocity model in the filter form
of Eq. (6.18) (Chapter 3 computes the ``(g, h)`` implied by given noise covariances).
The filter is stable exactly when ``0 < g < 2`` and ``0 < h < 4 - 2 g``; gains outside
that region are accepted, since teaching shows them, but raise
:class:`GainRegionWarning`.

Two entry points, as in filterpy: :class:`GHFilter` for one step at a time and
:func:`gh_filter` for a whole array (evaluated with :func:`scipy.signal.lfilter`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from numba import njit

from ddfilter_lite import _checks
from ddfilter_lite.foundations.recursion import state_recursion

__all__ = [
    "GainRegionWarning",
    "GHFilter",
    "GHResult",
    "gh_filter",
    "gh_gains_from_noise",
    "gh_lag_error",
    "gh_rmse_grid",
    "settling_index",
    "gh_matrices",
    "gh_spectral_radius",
    "in_stability_region",
]


class GainRegionWarning(UserWarning):
    """The (g, h) pair lies outside the stability region 0 < g < 2, 0 < h < 4 - 2g.

    Examples
    --------
    ``h = 0`` never corrects the rate (Algorithm 2.1), outside the stability region:

    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     _ = gh_filter([1.0, 2.0], 0.0, 0.0, g=0.5, h=0.0)
    >>> [w.category.__name__ for w in caught]
    ['GainRegionWarning']
    """


def _check_dt(dt):
    dt = _checks.finite_scalar(dt, "dt")
    if dt <= 0:
        raise ValueError(f"dt (the time step) must be positive; got {dt}")
    return dt


def in_stability_region(g, h):
    """Whether the g-h filter with gains ``(g, h)`` is asymptotically stable.

    The eigenvalues of :math:`(I - KH)F` lie strictly inside the unit circle exactly when
    ``0 < g < 2`` and ``0 < h < 4 - 2 g`` (Jury's test on
    :math:`\\lambda^2 - (2 - g - h)\\lambda + (1 - g)`).

    Returns
    -------
    bool

    Raises
    ------
    ValueError
        When ``g`` or ``h`` is not a finite number.

    Examples
    --------
    >>> in_stability_region(0.5, 0.2), in_stability_region(1.0, 2.5), in_stability_region(0.5, 0.0)
    (True, False, False)
    """
    return bool(_stable(_checks.finite_scalar(g, "g"), _checks.finite_scalar(h, "h")))


def _stable(g, h):
    """Jury's conditions ``0 < g < 2`` and ``0 < h < 4 - 2 g``, elementwise for arrays of gains."""
    return (g > 0.0) & (g < 2.0) & (h > 0.0) & (h < 4.0 - 2.0 * g)


def _transition(g, h, dt):
    """``M = (I - KH)F`` of the g-h filter for (arrays of) gains, shape ``(..., 2, 2)``, entry by entry.

    :math:`M = [[1 - g, (1 - g)\\Delta t], [-h/\\Delta t, 1 - h]]`; written out (rather than as a
    matrix product) so that every entry is one rounding of its formula, as the compiled grid
    pass :func:`_gh_grid_kernel` computes it.
    """
    g, h = np.broadcast_arrays(np.asarray(g, dtype=float), np.asarray(h, dtype=float))
    k1 = h / dt
    M = np.empty(g.shape + (2, 2))
    M[..., 0, 0], M[..., 0, 1] = 1.0 - g, (1.0 - g) * dt
    M[..., 1, 0], M[..., 1, 1] = -k1, 1.0 - k1 * dt
    return M


def _check_gains(g, h, stacklevel):
    g = _checks.finite_scalar(g, "g")
    h = _checks.finite_scalar(h, "h")
    if not in_stability_region(g, h):
        warnings.warn(
            f"g = {g:g}, h = {h:g} lie outside the g-h stability region 0 < g < 2, 0 < h < 4 - 2g: "
            "errors are not damped (h = 0 never corrects the rate, as in Algorithm 2.1)",
            GainRegionWarning,
            stacklevel=stacklevel,
        )
    return g, h


def gh_matrices(g, h, dt=1.0):
    """Matrices of the g-h filter as the recursion ``s_k = M s_{k-1} + K z_k``.

    Parameters
    ----------
    g, h : float
    dt : float, default 1.0
        Positive.

    Returns
    -------
    M : ndarray, shape (2, 2)
        ``(I - K H) F``, the closed-loop transition of the estimate ``[x, dx]``.
    K : ndarray, shape (2,)
        The filter-form gain ``[g, h / dt]`` applied to the residual.
    F : ndarray, shape (2, 2)
        The constant-velocity prediction ``[[1, dt], [0, 1]]``.

    Examples
    --------
    The eigenvalues of ``M`` are the roots of :math:`\\lambda^2 - (2 - g - h)\\lambda + (1 - g)`:

    >>> import numpy as np
    >>> M, K, F = gh_matrices(0.5, 0.2)
    >>> print(M, K)
    [[ 0.5  0.5]
     [-0.2  0.8]] [0.5 0.2]
    >>> print(np.round(np.sort_complex(np.linalg.eigvals(M)), 6), np.round(np.sort_complex(np.roots([1, -1.3, 0.5])), 6))
    [0.65-0.278388j 0.65+0.278388j] [0.65-0.278388j 0.65+0.278388j]
    """
    g = _checks.finite_scalar(g, "g")
    h = _checks.finite_scalar(h, "h")
    dt = _check_dt(dt)
    F = np.array([[1.0, dt], [0.0, 1.0]])
    K = np.array([g, h / dt])
    return _transition(g, h, dt), K, F


def gh_spectral_radius(g, h, dt=1.0):
    """Spectral radius of the g-h filter's transition :math:`M = (I - KH)F` for arrays of gains.

    The numerical counterpart of :func:`in_stability_region`: the eigenvalues of every ``M``
    of :func:`gh_matrices`, computed by LAPACK for the whole array at once.

    Parameters
    ----------
    g, h : array_like
        Gains, broadcast against each other.
    dt : float, default 1.0
        Positive.

    Returns
    -------
    ndarray
        :math:`\\rho(M)` per gain pair, of the broadcast shape.

    Raises
    ------
    ValueError
        When a gain is not finite or ``dt`` is not positive.

    Examples
    --------
    >>> import numpy as np
    >>> rho = gh_spectral_radius([0.5, 1.0], [0.2, 2.5])
    >>> print(np.round(rho, 6), np.round(max(abs(np.linalg.eigvals(gh_matrices(0.5, 0.2)[0]))), 6))
    [0.707107 1.5     ] 0.707107
    """
    _checks.finite(np.asarray(g, dtype=float), "g")
    _checks.finite(np.asarray(h, dtype=float), "h")
    return _checks.spectral_radii(_transition(g, h, _check_dt(dt)))


class GHFilter:
    """One-step-at-a-time g-h filter (Algorithms 2.1-2.3).

    Parameters
    ----------
    x0 : float
        Initial estimate of the value (Algorithm 2.1's ``initialEstimate``).
    dx0 : float
        Initial estimate of its rate of change (the ``gainRate`` of Algorithms 2.1-2.2).
    g : float
        Gain on the residual for the value (``scaleFactor`` / ``weightScale``).
    h : float
        Gain on the residual for the rate (``rateScale``); ``h = 0`` is Algorithm 2.1.
    dt : float, default 1.0
        Time step between readings; must be positive.

    Attributes
    ----------
    x, dx : float
        Current (corrected) estimates.
    x_prior, dx_prior : float or None
        Last prediction, ``None`` before the first :meth:`predict`.
    residual : float or None
        Last residual ``z - x_prior``.

    Raises
    ------
    ValueError
        For non-finite arguments or a non-positive ``dt``.

    Warns
    -----
    GainRegionWarning
        When ``(g, h)`` lies outside the stability region.

    Examples
    --------
    >>> f = GHFilter(x0=72.7, dx0=1.0, g=0.4, h=1/3)
    >>> prediction, estimate = f.step(71.8)
    >>> round(prediction, 10), round(estimate, 10), round(f.dx, 10)
    (73.7, 72.94, 0.3666666667)
    """

    def __init__(self, x0, dx0, g, h, dt=1.0):
        self.g, self.h = _check_gains(g, h, stacklevel=3)
        self.dt = _check_dt(dt)
        self.x = _checks.finite_scalar(x0, "x0")
        self.dx = _checks.finite_scalar(dx0, "dx0")
        self.x_prior = None
        self.dx_prior = None
        self.residual = None

    def predict(self):
        """Predict the next value from the current estimate; returns the prediction."""
        self.x_prior = self.x + self.dx * self.dt  # Alg. 2.2, line 1
        self.dx_prior = self.dx  # Alg. 2.2, line 2
        return self.x_prior

    def correct(self, z):
        """Correct the prediction with the reading ``z``; returns the new estimate.

        Raises
        ------
        RuntimeError
            When no prediction has been made yet.
        ValueError
            For a non-finite ``z``.
        """
        if self.x_prior is None:
            raise RuntimeError("correct() needs a prediction: call predict() first")
        z = _checks.finite_scalar(z, "z (the measurement)")
        self.residual = z - self.x_prior  # Alg. 2.2, line 3
        self.dx = self.dx_prior + self.h * self.residual / self.dt  # line 4
        self.x = self.x_prior + self.g * self.residual  # line 5
        return self.x

    def step(self, z):
        """Predict, then correct with ``z``; returns ``(prediction, estimate)``."""
        prediction = self.predict()
        return prediction, self.correct(z)


@dataclass(frozen=True)
class GHResult:
    """Output of :func:`gh_filter`: one entry per reading, all shape (N,).

    Attributes
    ----------
    estimates : ndarray, shape (N,)
        Corrected values :math:`\\hat x_k`.
    rates : ndarray, shape (N,)
        Corrected rates :math:`\\widehat{dx}_k`.
    predictions : ndarray, shape (N,)
        Predictions :math:`\\bar x_k`, made before reading ``z_k``.
    residuals : ndarray, shape (N,)
        ``z - predictions``.

    Examples
    --------
    >>> res = gh_filter([1.0, 2.0, 3.0], x0=0.0, dx0=1.0, g=0.5, h=0.2)
    >>> print(res.predictions, res.residuals, res.estimates)
    [1. 2. 3.] [0. 0. 0.] [1. 2. 3.]
    """

    estimates: np.ndarray
    rates: np.ndarray
    predictions: np.ndarray
    residuals: np.ndarray


def _check_measurements(z):
    arr = np.asarray(_checks.real_array(z, "z (the measurements)"), dtype=float)
    if arr.ndim != 1:
        raise ValueError(f"z (the measurements) must be a 1-D array of shape (N,); got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError("z (the measurements) is empty: the filter needs at least one reading")
    # the entries are named: a reading list is short and read by eye
    return _checks.finite(arr, "z (the measurements)", rows=True)


def gh_filter(z, x0, dx0, g, h, dt=1.0):
    """Run the g-h filter over an array of readings.

    Same arguments as :class:`GHFilter`, with ``z`` a 1-D array of ``N`` readings.
    The recursion ``s_k = M s_{k-1} + K z_k`` (see the module docstring) is evaluated
    with :func:`scipy.signal.lfilter`.

    Returns
    -------
    GHResult
        ``estimates`` and ``rates`` after each correction, the ``predictions`` made
        before each reading, and the ``residuals`` ``z - predictions``.

    Raises
    ------
    ValueError
        For an empty, non-finite or not 1-D ``z``, a non-positive ``dt``, or non-finite
        ``x0``, ``dx0``, ``g``, ``h``.

    Warns
    -----
    GainRegionWarning
        When ``(g, h)`` lies outside the stability region.

    Examples
    --------
    The batch run equals the step-by-step filter:

    >>> import numpy as np
    >>> z = np.random.default_rng(0).normal(size=20) + np.arange(20.0)
    >>> res = gh_filter(z, x0=0.0, dx0=1.0, g=0.4, h=0.1)
    >>> f = GHFilter(x0=0.0, dx0=1.0, g=0.4, h=0.1)
    >>> bool(np.allclose(res.estimates, [f.step(zk)[1] for zk in z]))
    True
    """
    z = _check_measurements(z)
    g, h = _check_gains(g, h, stacklevel=3)
    M, K, F = gh_matrices(g, h, dt)
    s0 = np.array([_checks.finite_scalar(x0, "x0"), _checks.finite_scalar(dx0, "dx0")])
    # Put s_0 in the input at k = 0 so the zero-state recursion starts from it.
    v = np.empty((z.size + 1, 2))
    v[0] = s0
    v[1:] = np.outer(z, K)
    s = state_recursion(M, v)
    predictions = s[:-1] @ F[0]  # x_{k-1} + dt * dx_{k-1}
    return GHResult(
        estimates=s[1:, 0].copy(),
        rates=s[1:, 1].copy(),
        predictions=predictions,
        residuals=z - predictions,
    )


def gh_lag_error(g, h, acceleration, dt=1.0):
    """Steady-state lag of the g-h filter tracking a constant acceleration (noise free).

    A g-h filter models constant velocity; under a constant acceleration ``a`` its error
    settles (for stable gains) at

    .. math::

        e_{\\text{pred}} &= \\frac{a\\,\\Delta t^2}{h},\\\\
        e_{\\text{est}} &= (1 - g)\\,\\frac{a\\,\\Delta t^2}{h},

    for the prediction and the corrected estimate (truth minus filter). Derived from the
    error recursion ``eps_k = (I - K H)(F eps_{k-1} + d)`` with
    ``d = [a dt^2 / 2, a dt]`` at its fixed point.

    Returns
    -------
    dict
        ``"prediction"`` and ``"estimate"`` lags (floats).

    Raises
    ------
    ValueError
        For gains outside the stability region, where no steady state exists, a
        non-positive ``dt``, or non-finite arguments.

    Examples
    --------
    A unit acceleration with ``h = 0.2`` leaves the prediction :math:`1/0.2 = 5` behind:

    >>> lag = gh_lag_error(0.5, 0.2, acceleration=1.0)
    >>> round(lag["prediction"], 6), round(lag["estimate"], 6)
    (5.0, 2.5)
    """
    g = _checks.finite_scalar(g, "g")
    h = _checks.finite_scalar(h, "h")
    a = _checks.finite_scalar(acceleration, "acceleration")
    dt = _check_dt(dt)
    if not in_stability_region(g, h):
        raise ValueError(f"g = {g:g}, h = {h:g} are outside the stability region: the lag grows without bound")
    pred = a * dt**2 / h
    return {"prediction": pred, "estimate": (1.0 - g) * pred}


def gh_rmse_grid(z, truth, gs, hs, x0, dx0, dt=1.0):
    """Root-mean-square error of the g-h estimate against ``truth`` on a (g, h) grid.

    Pairs outside the stability region get ``inf`` (they are not run), so the grid's
    minimum is always a usable filter.

    Parameters
    ----------
    z, truth : array_like, shape (N,)
        Readings and the true values.
    gs, hs : array_like
        Gains ``g`` (rows) and ``h`` (columns).
    x0, dx0 : float
        Initial estimates, as for :func:`gh_filter`.
    dt : float, default 1.0

    Returns
    -------
    ndarray, shape (len(gs), len(hs))
        Entry ``(i, j)`` is the RMSE of the estimates with ``gs[i], hs[j]``.

    Raises
    ------
    ValueError
        When ``z`` or ``truth`` is empty, non-finite or not 1-D, or their shapes differ.

    Examples
    --------
    Noise-free readings on a ramp are tracked exactly; ``g = 2.5`` is unstable and not run:

    >>> import numpy as np
    >>> truth = np.arange(10.0)
    >>> print(gh_rmse_grid(truth, truth, gs=[0.5, 2.5], hs=[0.2], x0=-1.0, dx0=1.0))
    [[ 0.]
     [inf]]
    """
    z = _check_measurements(z)
    truth = _check_measurements(truth)
    if truth.shape != z.shape:
        raise ValueError(f"truth must have the shape of z, {z.shape}; got {truth.shape}")
    gs = np.asarray(gs, dtype=float).ravel()
    hs = np.asarray(hs, dtype=float).ravel()
    for name, arr in (("gs", gs), ("hs", hs)):
        _checks.finite(arr, name)
    dt = _check_dt(dt)
    s0 = np.array([_checks.finite_scalar(x0, "x0"), _checks.finite_scalar(dx0, "dx0")])
    G, Hh = np.meshgrid(gs, hs, indexing="ij")
    stable = _stable(G, Hh)
    out = np.full((gs.size, hs.size), np.inf)
    if stable.any():
        # every stable pair's estimates in one compiled pass (the recursion of gh_filter), then the RMSE
        est = _gh_grid_kernel(z, s0, G[stable], Hh[stable], float(dt))
        out[stable] = np.sqrt(np.mean((est - truth) ** 2, axis=1))
    return out


@njit(cache=True, nogil=True)
def _gh_grid_kernel(z, s0, g, h, dt):  # pragma: no cover - compiled; tested against gh_filter
    """Estimates ``x_k`` of the g-h filter for each gain pair ``(g[p], h[p])``: shape ``(len(g), len(z))``.

    The recursion of :func:`gh_filter`, :math:`s_k = M s_{k-1} + K z_k` from :math:`s_0`, with
    :math:`M = (I - KH)F = [[1 - g, (1 - g)\\Delta t], [-h/\\Delta t, 1 - h]]` and :math:`K = [g, h/\\Delta t]`.
    """
    n_pairs, n = g.size, z.size
    est = np.empty((n_pairs, n))
    for p in range(n_pairs):
        k0, k1 = g[p], h[p] / dt
        m00, m01 = 1.0 - k0, (1.0 - k0) * dt
        m10, m11 = -k1, 1.0 - k1 * dt
        x, dx = s0[0], s0[1]
        for k in range(n):
            x_new = z[k] * k0 + m00 * x + m01 * dx
            dx = z[k] * k1 + m10 * x + m11 * dx
            x = x_new
            est[p, k] = x
    return est


def settling_index(estimates, truth, tol):
    """First index from which ``|estimates - truth| <= tol`` holds for good.

    Returns
    -------
    int or None
        ``0`` when the estimates are within ``tol`` throughout, ``None`` when the last
        estimate is still outside.

    Raises
    ------
    ValueError
        When the arrays are empty, non-finite, not 1-D or of different shapes, or ``tol < 0``.

    Examples
    --------
    >>> settling_index([5.0, 3.0, 1.5, 1.1, 0.9], truth=[1.0] * 5, tol=0.5)
    2
    >>> print(settling_index([1.0, 3.0], truth=[1.0, 1.0], tol=0.5))
    None
    """
    est = _check_measurements(estimates)
    tru = _check_measurements(truth)
    if est.shape != tru.shape:
        raise ValueError(f"estimates and truth must have the same shape; got {est.shape} and {tru.shape}")
    tol = _checks.finite_scalar(tol, "tol")
    if tol < 0:
        raise ValueError(f"tol must be non-negative; got {tol}")
    outside = np.flatnonzero(np.abs(est - tru) > tol)
    if outside.size == 0:
        return 0
    last = int(outside[-1])
    return None if last == est.size - 1 else last + 1


def gh_gains_from_noise(accel_std, meas_std, dt=1.0):
    """The (g, h) of the steady-state Kalman filter of a constant-velocity model.

    Model: position and velocity with a piecewise-constant white acceleration of standard
    deviation ``accel_std`` over each step (``G = [dt^2/2, dt]``), position readings with
    noise ``meas_std``. The steady-state filter-form gain (Chapter 3) is ``[g, h/dt]``:
    the g-h filter *is* this Kalman filter once its gain has settled.

    Returns
    -------
    g, h : float
        ``g = K[0]`` and ``h = K[1] dt`` of the filter-form gain ``K``.

    Raises
    ------
    ValueError
        When ``accel_std``, ``meas_std`` or ``dt`` is not positive.

    Examples
    --------
    The steady-state gains of this model satisfy Kalata's relations
    :math:`h = 2(2 - g) - 4\\sqrt{1 - g}` and :math:`h^2/(1 - g) = \\lambda^2` with the tracking
    index :math:`\\lambda = \\sigma_a \\Delta t^2 / \\sigma_m` (here 1):

    >>> g, h = gh_gains_from_noise(accel_std=1.0, meas_std=1.0)
    >>> print(round(g, 6), round(h, 6), round(2 * (2 - g) - 4 * (1 - g) ** 0.5, 6), round(h**2 / (1 - g), 6))
    0.75 0.5 0.5 1.0
    """
    from ddfilter_lite.foundations.kalman import steady_state_kalman
    from ddfilter_lite.foundations.models import LinearStateSpace

    accel_std = _checks.finite_scalar(accel_std, "accel_std")
    meas_std = _checks.finite_scalar(meas_std, "meas_std")
    dt = _check_dt(dt)
    if accel_std <= 0 or meas_std <= 0:
        raise ValueError(f"accel_std and meas_std must be positive; got {accel_std}, {meas_std}")
    F = np.array([[1.0, dt], [0.0, 1.0]])
    G = np.array([[dt**2 / 2], [dt]])
    model = LinearStateSpace(F, [[1.0, 0.0]], [[accel_std**2]], [[meas_std**2]], G=G)
    K = steady_state_kalman(model).K
    return float(K[0, 0]), float(K[1, 0] * dt)
