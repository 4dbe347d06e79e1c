"""A direct filter of any order for a scalar desired variable: output-error fit of a rational filter.

When the desired variable is not the whole state, :math:`z_k = C_2x_k` with ``C_2`` a row
(the thesis's future development 2b), the optimal filter :math:`\\hat z_{k|k} = C_2\\hat x_{k|k}` is
still the steady-state Kalman filter (6.18), seen through ``C_2``: a rational filter whose
denominator is :math:`\\det(I - A^{[1]}q^{-1})` (degree ``nx``), whose ``y`` numerator has
degree ``nx - 1`` and whose ``u`` numerator has delays ``1 .. nx``. A first-order recursion
in :math:`\\hat z` alone, the structure (6.18) with ``nz = 1``, cannot represent it when
``nx > 1``. This module fits the rational filter of a chosen order ``n`` directly,

.. math::

    F(q)\\,\\hat z_k &= \\sum_{i=1}^{n_y} B_{y,i}(q)\\,y_{i,k}\\\\
    &\\quad {}+ \\sum_{i=1}^{n_u} B_{u,i}(q)\\,u_{i,k},\\\\
    F &= 1 + \\sum_{j=1}^{n} f_jq^{-j},\\\\
    B_{y,i} &= \\sum_{j=0}^{n-1} b_{ij}q^{-j},\\\\
    B_{u,i} &= \\sum_{j=1}^{n} c_{ij}q^{-j},

by output error (the criterion of the thesis's OE, Eq. 6.36) with the exact Jacobian
:math:`\\partial\\hat z/\\partial b_{ij} = q^{-j}y_i/F`, :math:`\\partial\\hat z/\\partial c_{ij} = q^{-j}u_i/F`,
:math:`\\partial\\hat z/\\partial f_j = -q^{-j}\\hat z/F` (every one an ``lfilter`` call), started from the
ARX estimate of the same orders (linear least squares of :math:`z_k` on past ``z`` and the
inputs). With ``n = 1`` it is the structure (6.18) for a scalar ``z`` and the criterion is that of
:func:`~ddfilter_lite.direct.oe.fit_oe`, in its two choices:

* the fitted recursion starts from the measured first samples, :math:`\\hat z_k = z_k` for ``k < n``
  (fixed, not estimated), and is scored on ``k = n .. N-1``. A recursion from rest would have to
  explain the initial state's transient with the filter itself: on the aerospace system (a pole at
  0.994) at :math:`N_{ID} = 200` that drove the fitted pole onto the unit circle;
* a stability barrier of :func:`~ddfilter_lite.direct.oe.fit_oe`'s form and threshold (one extra
  residual :math:`\\sqrt{\\mu}\\,t^2/\\sqrt{1 - t}`, acting in ``(rho_max - barrier_width, rho_max)``,
  trial steps past ``rho_max`` rejected), since with few samples the unconstrained optimum can sit
  on or past the unit circle. It acts on the largest pole modulus of the denominator, where
  ``fit_oe`` uses the Lyapunov radius (a smooth stand-in for the spectral radius: it can lie above
  or below it, and reaches ``rho_max`` together with it); at ``n = 1`` the two coincide.

:meth:`RationalFilter.apply`, what the estimate is scored with, runs from rest over the whole record.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ddfilter_lite import _checks
from ddfilter_lite.direct.barrier import BARRIER_WIDTH, RHO_MAX

__all__ = ["RationalFilter", "RationalFit", "fit_rational_oe", "rational_sensitivity", "rational_filter_of"]


@dataclass(frozen=True)
class RationalFilter:
    """:math:`\\hat z = (B_y/F)\\,y + (B_u/F)\\,u` for a scalar ``z``; coefficients as in the module docstring.

    Attributes
    ----------
    f : ndarray, shape (n,)
        :math:`f_1 .. f_n` (the denominator is ``[1, *f]``).
    b : ndarray, shape (ny, n)
        ``y`` numerators, delays ``0 .. n-1``.
    c : ndarray, shape (nu, n)
        ``u`` numerators, delays ``1 .. n``.

    Examples
    --------
    :math:`\\hat z = 0.5/(1 - 0.5 q^{-1})\\, y` on a constant reading approaches 1:

    >>> import numpy as np
    >>> flt = RationalFilter(f=np.array([-0.5]), b=np.array([[0.5]]), c=np.zeros((0, 1)))
    >>> flt.order, flt.poles(), flt.is_stable()
    (1, array([0.5]), True)
    >>> print(flt.apply(np.ones((4, 1))).ravel())
    [0.5    0.75   0.875  0.9375]
    """

    f: np.ndarray
    b: np.ndarray
    c: np.ndarray

    @property
    def order(self):
        """The denominator's degree ``n``."""
        return self.f.size

    def poles(self):
        """Roots of the denominator ``[1, *f]`` in ``q`` (an ndarray of ``n`` complex or real values)."""
        return np.roots(np.concatenate([[1.0], self.f])) if self.order else np.zeros(0)

    def is_stable(self):
        """Whether every pole lies strictly inside the unit circle (a bool)."""
        return bool(np.all(np.abs(self.poles()) < 1.0))

    def apply(self, y, u=None):
        """The estimate :math:`\\hat z_k`, ``k = 0 .. N-1``, from rest; shape (N, 1).

        Parameters
        ----------
        y : array_like, shape (N, ny)
        u : array_like, shape (N, nu), optional
            Required when the filter has ``u`` numerators.
        """
        from scipy.signal import lfilter

        y = np.asarray(y, dtype=float)
        den = np.concatenate([[1.0], self.f])
        out = np.zeros(y.shape[0])
        for i in range(y.shape[1]):
            out += lfilter(self.b[i], den, y[:, i])
        if self.c.size:
            u = np.asarray(u, dtype=float)
            for i in range(u.shape[1]):
                out += lfilter(np.concatenate([[0.0], self.c[i]]), den, u[:, i])
        return out[:, None]


@dataclass(frozen=True)
class RationalFit:
    """Result of :func:`fit_rational_oe`: the filter, the ARX start, and how the optimizer stopped.

    Attributes
    ----------
    filter : RationalFilter
        The output-error estimate.
    start : RationalFilter
        The ARX start (denominator roots reflected inside the unit circle if needed).
    cost : float
        Mean squared residual :math:`z_k - \\hat z_k` over the scored samples ``n .. N-1``.
    optimality : float
        Largest absolute gradient entry of the half sum of squares at the solution.
    converged : bool
        The optimizer's own test (gradient, step or cost tolerance) was met.
    constrained : bool
        The stability barrier was active at the solution (largest pole modulus above
        ``rho_max - barrier_width``): the unconstrained optimum lies at or past the band.
    nfev : int
        Residual evaluations.
    message : str
        The optimizer's message.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 0.5, np.random.default_rng(0))
    >>> fit = fit_rational_oe(data.y, data.z, order=1)
    >>> fit.converged, fit.constrained, fit.filter.order, fit.start.order
    (True, False, 1, 1)
    """

    filter: RationalFilter
    start: RationalFilter
    cost: float
    optimality: float
    converged: bool
    constrained: bool
    nfev: int
    message: str


def _pack(flt):
    return np.concatenate([flt.f, flt.b.ravel(), flt.c.ravel()])


def _unpack(theta, n, ny, nu):
    f = theta[:n]
    b = theta[n: n + ny * n].reshape(ny, n)
    c = theta[n + ny * n:].reshape(nu, n)
    return RationalFilter(f, b, c)


def _arx(y, z, u, n):
    """ARX start: z_k on -z_(k-1..k-n), y_(k..k-n+1), u_(k-1..k-n); k = n .. N-1."""
    N = z.shape[0]
    cols = [-z[n - j: N - j] for j in range(1, n + 1)]
    cols += [y[n - j: N - j, i] for i in range(y.shape[1]) for j in range(n)]
    cols += [u[n - j: N - j, i] for i in range(u.shape[1]) for j in range(1, n + 1)]
    reg = np.column_stack(cols)
    theta = np.linalg.lstsq(reg, z[n:], rcond=None)[0]
    return _unpack(theta, n, y.shape[1], u.shape[1])


def _stabilized(flt, radius):
    """Pull any denominator root of modulus above ``radius`` onto the circle of that radius (a stable start)."""
    roots = flt.poles()
    if np.all(np.abs(roots) <= radius):
        return flt
    mod = np.abs(roots)
    roots = np.where(mod > radius, radius * roots / np.maximum(mod, 1e-300), roots)
    return RationalFilter(np.real(np.poly(roots))[1:], flt.b, flt.c)


def _from_measured(flt, y, u, z):
    """The estimate with :math:`\\hat z_k = z_k` for ``k < n`` and the filter's recursion for ``k >= n``; (N,)."""
    from scipy.signal import lfilter

    n, N = flt.order, y.shape[0]
    den = np.concatenate([[1.0], flt.f])
    drive = np.zeros(N)
    for i in range(y.shape[1]):
        drive += np.convolve(y[:, i], flt.b[i])[:N]
    for i in range(u.shape[1]):
        drive[1:] += np.convolve(u[:, i], flt.c[i])[: N - 1]
    # the first n drives are F(q) z_k, so that the recursion from rest returns the measured z_0 .. z_(n-1)
    drive[:n] = np.convolve(z[:n], den)[:n]
    return lfilter([1.0], den, drive)


def _sensitivity_from_measured(flt, y, u, zhat):
    """:math:`\\partial\\hat z_k/\\partial\\theta` of :func:`_from_measured` on ``k = n .. N-1`` (the first ``n`` are data)."""
    from scipy.signal import lfilter

    n = flt.order
    den = np.concatenate([[1.0], flt.f])

    def delayed(x, j):
        return np.concatenate([np.zeros(j), x[: x.size - j]])[n:]

    drives = [-delayed(zhat, j) for j in range(1, n + 1)]
    drives += [delayed(y[:, i], j) for i in range(y.shape[1]) for j in range(n)]
    drives += [delayed(u[:, i], j) for i in range(u.shape[1]) for j in range(1, n + 1)]
    return lfilter([1.0], den, np.column_stack(drives), axis=0)


def _largest_pole(f):
    """The largest pole modulus of ``[1, *f]`` and its gradient with respect to ``f`` (a simple root)."""
    n = f.size
    if n == 1:
        return abs(f[0]), np.array([np.sign(f[0])])
    if f[-1] != 0:   # numpy.roots' companion matrix (leading 1, no zero root), without its general set-up
        companion = np.diag(np.ones(n - 1), -1)
        companion[0, :] = -f / 1.0
        roots = np.linalg.eigvals(companion)
    else:
        roots = np.roots(np.concatenate([[1.0], f]))
    r = roots[np.argmax(np.abs(roots))]
    dpoly = np.polyval(np.polyder(np.concatenate([[1.0], f])), r)
    dr = -(r ** np.arange(n - 1, -1, -1)) / dpoly          # d r / d f_j = -r^(n-j) / F'(r)
    rho = abs(r)
    return rho, np.real(np.conj(r) * dr) / max(rho, 1e-300)


def rational_sensitivity(flt, y, u=None):
    """:math:`\\partial\\hat z_k/\\partial\\theta` of :meth:`RationalFilter.apply`, shape (N, n (1 + ny + nu)).

    Columns in the order ``f_1..f_n``, then ``b`` row by row, then ``c`` row by row (the
    order of the fitted parameter vector); each is one ``lfilter`` of the module docstring's
    sensitivities.

    Parameters
    ----------
    flt : RationalFilter
    y : array_like, shape (N, ny)
    u : array_like, shape (N, nu), optional

    Returns
    -------
    ndarray, shape (N, n (1 + ny + nu))

    Examples
    --------
    The estimate is linear in ``b``, so its derivative with respect to ``b`` is the filter
    output divided by ``b``:

    >>> import numpy as np
    >>> flt = RationalFilter(f=np.array([-0.5]), b=np.array([[2.0]]), c=np.zeros((0, 1)))
    >>> y = np.random.default_rng(0).normal(size=(20, 1))
    >>> S = rational_sensitivity(flt, y)
    >>> S.shape, bool(np.allclose(S[:, 1], flt.apply(y)[:, 0] / 2.0))
    ((20, 2), True)
    """
    from scipy.signal import lfilter

    y = np.asarray(y, dtype=float)
    n = flt.order
    den = np.concatenate([[1.0], flt.f])

    def delayed(x, j):
        return np.concatenate([np.zeros(j), x[: x.size - j]])

    zf = lfilter([1.0], den, flt.apply(y, u)[:, 0])
    cols = [-delayed(zf, j) for j in range(1, n + 1)]
    for i in range(y.shape[1]):
        yf = lfilter([1.0], den, y[:, i])
        cols += [delayed(yf, j) for j in range(n)]
    if flt.c.size:
        u = np.asarray(u, dtype=float)
        for i in range(u.shape[1]):
            uf = lfilter([1.0], den, u[:, i])
            cols += [delayed(uf, j) for j in range(1, n + 1)]
    return np.column_stack(cols)


def fit_rational_oe(y, z, u=None, order=1, max_nfev=200, rho_max=RHO_MAX, barrier_width=BARRIER_WIDTH):
    """Fit the rational direct filter of ``order`` to the scalar desired variable ``z`` by output error.

    Parameters
    ----------
    y : array_like, shape (N, ny)
    z : array_like, shape (N,) or (N, 1)
        The measured desired variable on the identification set.
    u : array_like, shape (N, nu), optional
    order : int, default 1
        ``n``, the denominator's degree.
    max_nfev : int, default 200
    rho_max : float, default :data:`~ddfilter_lite.direct.barrier.RHO_MAX` (0.9995)
        Bound on the largest pole modulus (the stability barrier of the module docstring).
    barrier_width : float, default :data:`~ddfilter_lite.direct.barrier.BARRIER_WIDTH` (0.004)
        The barrier acts for pole moduli in ``(rho_max - barrier_width, rho_max)``.

    Returns
    -------
    RationalFit
        ``converged`` is the optimizer's own test (gradient, step or cost tolerance); ``optimality``
        is the largest absolute gradient entry of the data term at the solution; ``cost`` the mean
        squared residual of the recursion started from the measured first ``n`` samples;
        ``constrained`` whether the barrier was active.

    Raises
    ------
    ValueError
        For a ``y``, ``z`` or ``u`` of the wrong shape or with NaN or inf, ``order < 1``, fewer
        than ``10 n (1 + ny + nu)`` samples, or ``rho_max``, ``barrier_width`` out of range.

    Examples
    --------
    For a scalar state the rational filter of order 1 is the reference equation (6.18):
    ``f_1 = -A1`` and ``b = By0``, close to the Kalman filter's:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial, steady_state_kalman
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 0.5, np.random.default_rng(0))
    >>> fit = fit_rational_oe(data.y, data.z, order=1)
    >>> kf = rational_filter_of(steady_state_kalman(model).filter, [1.0])
    >>> print(np.round(fit.filter.f, 2), np.round(kf.f, 2), np.round(fit.filter.b, 2), np.round(kf.b, 2))
    [-0.37] [-0.36] [[0.6]] [[0.6]]
    """
    y = _checks.series(y, "y")
    z = np.asarray(z, dtype=float)
    if z.ndim == 2 and z.shape[1] == 1:
        z = z[:, 0]
    if z.ndim != 1 or z.shape[0] != y.shape[0]:
        raise ValueError(f"z must be a scalar series of {y.shape[0]} samples like y, shape (N,) or (N, 1); "
                         f"got {np.shape(z)}")
    _checks.finite(z, "z")
    u = np.zeros((y.shape[0], 0)) if u is None else _checks.series(u, "u")
    if u.shape[0] != y.shape[0]:
        raise ValueError(f"u must have {y.shape[0]} samples like y; got {u.shape[0]}")
    n = int(order)
    if n < 1:
        raise ValueError(f"order must be at least 1; got {order}")
    ny, nu = y.shape[1], u.shape[1]
    if y.shape[0] < 10 * n * (1 + ny + nu):
        raise ValueError(f"too few samples ({y.shape[0]}) for a filter of order {n} with {n * (1 + ny + nu)} "
                         "coefficients")
    if not 0 < rho_max < 1 or not 0 < barrier_width < rho_max:
        raise ValueError(f"need 0 < barrier_width < rho_max < 1; got rho_max={rho_max}, barrier_width={barrier_width}")
    rho_safe = rho_max - barrier_width
    start = _stabilized(_arx(y, z, u, n), rho_max - 1.5 * barrier_width)
    r0 = z[n:] - _from_measured(start, y, u, z)[n:]
    mu = float(np.sum(r0**2))     # barrier weight: comparable to the data cost inside the band
    scale = max(float(np.std(z)), 1e-12)

    last = {}

    def evaluate(theta):
        """Largest pole modulus, its gradient, the estimate and the barrier, for the last theta asked."""
        key = theta.tobytes()
        if key not in last:
            flt = _unpack(theta, n, ny, nu)
            rho, g = _largest_pole(flt.f)
            if rho >= rho_max:          # a trial step past the bound: the callers reject it
                last.clear()
                last[key] = (flt, rho, None, None, None)
                return last[key]
            t = max(rho - rho_safe, 0.0) / barrier_width
            b = np.sqrt(mu) * t**2 / np.sqrt(1 - t)
            db = np.sqrt(mu) / barrier_width * (2 * t / np.sqrt(1 - t) + 0.5 * t**2 / (1 - t) ** 1.5) * g
            last.clear()
            last[key] = (flt, rho, _from_measured(flt, y, u, z), b, db)
        return last[key]

    def residuals(theta):
        flt, rho, zhat, b, _ = evaluate(theta)
        if zhat is None:                # a large cost: the step is rejected
            return np.full(z.size - n + 1, 1e3 * scale)
        return np.concatenate([z[n:] - zhat[n:], [b]])

    def jacobian(theta):
        flt, rho, zhat, _, db = evaluate(theta)
        if zhat is None:
            return np.zeros((z.size - n + 1, theta.size))
        row = np.zeros(theta.size)
        row[:n] = db
        return np.vstack([-_sensitivity_from_measured(flt, y, u, zhat), row])

    sol = least_squares(residuals, _pack(start), jac=jacobian, method="trf", max_nfev=max_nfev, x_scale="jac")
    flt = _unpack(sol.x, n, ny, nu)
    data_res, data_jac = sol.fun[:-1], sol.jac[:-1]  # least_squares' Jacobian at sol.x (no second evaluation)
    constrained = bool(np.max(np.abs(flt.poles())) > rho_safe)
    return RationalFit(flt, start, float(np.mean(data_res ** 2)), float(np.max(np.abs(data_jac.T @ data_res))),
                       bool(sol.status > 0), constrained, int(sol.nfev), str(sol.message))


def rational_filter_of(steady_filter, c2):
    """The rational form of ``c2 @`` a steady-state filter (6.18): the optimal filter of ``z = c2 x``.

    Parameters
    ----------
    steady_filter : SteadyStateFilter
        :math:`\\hat x_{k|k} = A_1\\hat x_{k-1|k-1}` :math:`{} + B_{y0}y_k + B_{u1}u_{k-1}`.
    c2 : array_like, shape (nx,)

    Returns
    -------
    RationalFilter
        Of order ``nx``: :math:`F = \\det(I - A_1q^{-1})`, numerators from the transfer functions.

    Examples
    --------
    The rational form gives the same estimates as the state form:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import SteadyStateFilter
    >>> sf = SteadyStateFilter(A1=[[0.5, 0.1], [0.0, 0.3]], By0=[[1.0], [0.5]])
    >>> y = np.random.default_rng(0).normal(size=(30, 1))
    >>> rf = rational_filter_of(sf, [1.0, 2.0])
    >>> rf.order, bool(np.allclose(rf.apply(y)[:, 0], sf.apply(y) @ [1.0, 2.0]))
    (2, True)
    """
    from scipy.signal import ss2tf

    A1 = steady_filter.A1
    nx = A1.shape[0]
    c2 = np.asarray(c2, dtype=float).reshape(1, nx)
    # x_k = A1 x_(k-1) + By0 y_k + Bu1 u_(k-1): in the shift q, x = (I - A1 q^-1)^-1 (By0 y + Bu1 q^-1 u)
    f = np.real(np.poly(A1))[1:]
    b = []
    for i in range(steady_filter.ny):
        # z = c2 x has, from y_i, the system with D = c2 By0 and one-step state x' = A1 x + A1 By0 y ...
        num, _ = ss2tf(A1, A1 @ steady_filter.By0[:, [i]], c2, c2 @ steady_filter.By0[:, [i]])
        b.append(np.real(num[0])[:nx])      # degree nx in q^-1: the last coefficient vanishes
    c = []
    for i in range(steady_filter.nu):
        num, _ = ss2tf(A1, steady_filter.Bu1[:, [i]], c2, np.zeros((1, 1)))
        c.append(np.real(num[0])[1:])        # delays 1 .. nx
    return RationalFilter(f, np.array(b).reshape(steady_filter.ny, nx), np.array(c).reshape(steady_filter.nu, nx))
