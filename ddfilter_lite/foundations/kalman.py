"""The discrete-time Kalman filter of thesis Chapter 3 and its steady state (Eq. 6.18).

Time-varying filter (Section 3.2.7), for ``k = 0 .. N-1`` from the prior
:math:`x_{0|-1} = \\bar x_0`, :math:`P_{0|-1} = P_0`:

.. math::

    e_k &= y_k - C_k x_{k|k-1} - D_k u_k,\\\\
    S_k &= C_k P_{k|k-1} C_k^\\top + R_k \\quad (3.54)\\\\
    K_k &= P_{k|k-1} C_k^\\top S_k^{-1} \\quad (3.53)\\\\
    x_{k|k} &= x_{k|k-1} + K_k e_k \\quad (3.55a)\\\\
    P_{k|k} &= (I - K_k C_k) P_{k|k-1} (I - K_k C_k)^\\top\\\\
    &\\quad {}+ K_k R_k K_k^\\top\\\\
    &\\quad \\text{(Joseph form of 3.55b)}\\\\
    x_{k+1|k} &= A_k x_{k|k} + B_k u_k, \\quad (3.57)\\\\
    P_{k+1|k} &= A_k P_{k|k} A_k^\\top + G_k Q_k G_k^\\top

The gain :math:`K_k` is the **filter form** (it maps the innovation to the *filtered*
estimate). The thesis prints (3.53) without the inverse of :math:`S_k`; see the errata.
The covariance update uses the Joseph form, algebraically equal to (3.55b) but symmetric
and positive semidefinite in floating point for any gain.

The covariances and gains do not depend on the measurements: :func:`kalman_filter` computes
them in one compiled pass over time, then the estimates of the record in a second one (and
:func:`kalman_filter_many` the estimates of every record from the same gains).

Steady state: :math:`P_\\infty` (the prior covariance) solves the DARE (5.27)/(6.17)
(:mod:`~ddfilter_lite.foundations.riccati`, which also holds
:func:`~ddfilter_lite.foundations.riccati.filter_form_gain`,
:func:`~ddfilter_lite.foundations.riccati.solve_filter_dare` and
:class:`~ddfilter_lite.foundations.riccati.NoStabilizingSolutionError`, importable from here too);
:math:`K_\\infty = P_\\infty C^\\top (C P_\\infty C^\\top + R)^{-1}` (filter form); the
predictor-form gain of python-control's ``dlqe`` is :math:`A K_\\infty`. The filter is then
the reference equation (6.18)

.. math::

    \\hat x_{k|k} &= \\underbrace{(I - K_\\infty C) A}_{A^{[1]}} \\hat x_{k-1|k-1}\\\\
    &\\quad {}+ \\underbrace{K_\\infty}_{B_y^{[0]}} y_k
    + \\underbrace{(I - K_\\infty C) B}_{B_u^{[1]}} u_{k-1},

with parameter :math:`\\theta_0 = [A^{[1]}, B_y^{[0]}, B_u^{[1]}]` (6.21), (6.25):
:class:`SteadyStateFilter`, the one representation every solution of the thesis ends in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ddfilter_lite import _checks
from ddfilter_lite.foundations.models import check_covariance, check_input, check_model
from ddfilter_lite.foundations.recursion import state_recursion
from ddfilter_lite.foundations.riccati import (  # noqa: F401 - the Riccati names, importable from here too
    NoStabilizingSolutionError,
    _dare,
    _singular_dare,
    filter_form_gain,
    solve_filter_dare,
)

__all__ = [
    "KalmanFilter",
    "KalmanResult",
    "kalman_filter",
    "kalman_filter_many",
    "SteadyStateKalman",
    "steady_state_kalman",
    "SteadyStateFilter",
    "DetectabilityError",
    "UnstableFilterError",
    "unobservable_modes",
]


class DetectabilityError(ValueError):
    """(A, C) is unobservable, or undetectable (an unstable mode the output does not see).

    Examples
    --------
    A second random walk that the output never sees cannot be tracked:

    >>> from ddfilter_lite.foundations import LinearStateSpace, steady_state_kalman
    >>> model = LinearStateSpace(A=[[1.0, 0.0], [0.0, 1.0]], C=[[1.0, 0.0]], Q=[[1.0, 0.0], [0.0, 1.0]], R=[[1.0]])
    >>> try:
    ...     steady_state_kalman(model)
    ... except DetectabilityError as exc:
    ...     print(type(exc).__name__, "is a ValueError:", isinstance(exc, ValueError))
    DetectabilityError is a ValueError: True
    """


class UnstableFilterError(ValueError):
    """A designed or fitted filter is unstable: its ``A1`` has spectral radius at least one.

    Raised by :meth:`SteadyStateFilter.require_stable`; the Monte-Carlo failure accounting
    counts these failures by their type.

    Examples
    --------
    >>> from ddfilter_lite.foundations import SteadyStateFilter
    >>> try:
    ...     SteadyStateFilter(A1=[[1.5]], By0=[[1.0]]).require_stable()
    ... except UnstableFilterError as exc:
    ...     print(exc)
    unstable filter: spectral radius of A1 is 1.5000
    """


@dataclass(frozen=True)
class KalmanResult:
    """Output of :func:`kalman_filter`; time first, ``N`` rows each.

    Attributes
    ----------
    x_pred, P_pred : (N, nx), (N, nx, nx)
        Prior (predicted) means and covariances :math:`x_{k|k-1}`, :math:`P_{k|k-1}`.
    x_filt, P_filt : (N, nx), (N, nx, nx)
        Posterior (filtered) means and covariances :math:`x_{k|k}`, :math:`P_{k|k}`.
    innovations, S : (N, ny), (N, ny, ny)
        :math:`e_k = y_k - C x_{k|k-1} - D u_k` and their covariances.
    K : (N, nx, ny)
        Filter-form gains :math:`K_k`.
    loglik : float
        :math:`\\log p(y_0, \\dots, y_{N-1})` :math:`{} = \\sum_k \\log N(e_k; 0, S_k)`.

    Examples
    --------
    One reading ``y_0 = 0`` of ``N(0, P0 + R) = N(0, 2)``: the log-likelihood is
    ``-log(2 pi 2) / 2``.

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, kalman_filter
    >>> model = LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> res = kalman_filter(model, np.zeros((1, 1)))
    >>> print(round(res.loglik, 6), round(-0.5 * np.log(4 * np.pi), 6))
    -1.265512 -1.265512
    """

    x_pred: np.ndarray
    P_pred: np.ndarray
    x_filt: np.ndarray
    P_filt: np.ndarray
    innovations: np.ndarray
    S: np.ndarray
    K: np.ndarray
    loglik: float


class KalmanFilter:
    """Step API of the time-varying Kalman filter for a :class:`LinearStateSpace`.

    Method names follow the maths: :meth:`prior_to_filtered` is the correction (3.52)-(3.55),
    :meth:`filtered_to_prior` the prediction (3.57).

    Parameters
    ----------
    model : LinearStateSpace

    Raises
    ------
    TypeError
        When ``model`` is not a LinearStateSpace.

    Examples
    --------
    One correction and one prediction of a random walk with unit variances:

    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]])
    >>> kf = KalmanFilter(model)
    >>> x, P, e, S, K = kf.prior_to_filtered([0.0], [[1.0]], [1.0])
    >>> print(x, P, K)
    [0.5] [[0.5]] [[0.5]]
    >>> print(*kf.filtered_to_prior(x, P))
    [0.5] [[1.5]]
    """

    def __init__(self, model):
        check_model(model)
        self.model = model

    def prior_to_filtered(self, x_prior, P_prior, y, k=0, u=None):
        """Correction at step ``k`` (3.54), (3.53), (3.55a), Joseph form of (3.55b).

        Parameters
        ----------
        x_prior : array_like, shape (nx,)
        P_prior : array_like, shape (nx, nx)
        y : array_like, shape (ny,)
        k : int, default 0
            The step whose matrices are used.
        u : array_like, shape (nu,), optional
            Default zero.

        Returns
        -------
        x_filt : ndarray, shape (nx,)
        P_filt : ndarray, shape (nx, nx)
        e : ndarray, shape (ny,)
            The innovation.
        S : ndarray, shape (ny, ny)
            Its covariance.
        K : ndarray, shape (nx, ny)
            The filter-form gain.

        Raises
        ------
        ValueError
            For a ``y`` of the wrong shape, or an innovation covariance that is not positive definite.
        """
        A, B, C, D, G, Q, R = self.model.at(k)
        y = np.asarray(y, dtype=float)
        if y.shape != (self.model.ny,):
            raise ValueError(f"y must have shape ({self.model.ny},); got {y.shape}")
        u = np.zeros(self.model.nu) if u is None else np.asarray(u, dtype=float)
        K, S = filter_form_gain(P_prior, C, R)
        e = y - C @ x_prior - D @ u  # innovation
        x_filt = x_prior + K @ e  # (3.55a)
        IKC = np.eye(self.model.nx) - K @ C
        P_filt = IKC @ P_prior @ IKC.T + K @ R @ K.T  # Joseph form of (3.55b)
        return x_filt, _checks.symmetrize(P_filt), e, S, K

    def filtered_to_prior(self, x_filt, P_filt, k=0, u=None):
        """Prediction from step ``k`` to ``k + 1`` (3.57).

        Parameters
        ----------
        x_filt : array_like, shape (nx,)
        P_filt : array_like, shape (nx, nx)
        k : int, default 0
        u : array_like, shape (nu,), optional
            Default zero.

        Returns
        -------
        x_prior : ndarray, shape (nx,)
        P_prior : ndarray, shape (nx, nx)
        """
        A, B, C, D, G, Q, R = self.model.at(k)
        u = np.zeros(self.model.nu) if u is None else np.asarray(u, dtype=float)
        P = A @ P_filt @ A.T + G @ Q @ G.T
        return A @ x_filt + B @ u, _checks.symmetrize(P)


def kalman_filter(model, y, u=None):
    """Run the time-varying Kalman filter over ``y`` from the model's initial condition.

    Parameters
    ----------
    model : LinearStateSpace
        With ``x0_mean`` and ``P0``: the prior of the state at the first measurement.
    y : array_like, shape (N, ny)
    u : array_like, shape (N, nu), optional

    Returns
    -------
    KalmanResult
        Prior and filtered moments, innovations, filter-form gains and the log-likelihood.

    Notes
    -----
    The arguments are checked once, up front; then one compiled pass over time computes the
    covariances and gains (they do not depend on ``y``), each innovation covariance
    symmetrized and factored by Cholesky (a step whose ``S`` is not positive definite is an
    error naming it), each covariance update in Joseph form and symmetrized; a second pass
    computes the estimates, innovations and log-likelihood. Plain loops, no BLAS: the same
    bits on every run and with every OpenBLAS kernel.

    Raises
    ------
    ValueError
        For an empty, non-finite or wrongly shaped ``y`` or ``u``, more samples than the
        time-varying matrices cover, a model without initial condition, or an innovation
        covariance that is not positive definite.

    Examples
    --------
    For a random walk with ``Q = R = P0 = 1`` the gains are ratios of Fibonacci numbers,
    1/2, 3/5, 8/13, 21/34, tending to :math:`(\\sqrt 5 - 1)/2`:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> y = np.random.default_rng(0).normal(size=(4, 1))
    >>> res = kalman_filter(model, y)
    >>> print(np.round(res.K[:, 0, 0], 4), np.round([1 / 2, 3 / 5, 8 / 13, 21 / 34], 4))
    [0.5    0.6    0.6154 0.6176] [0.5    0.6    0.6154 0.6176]
    """
    check_model(model)
    y = np.asarray(_checks.real_array(y, "y"), dtype=float)
    if y.ndim != 2 or y.shape[1] != model.ny or y.shape[0] == 0:
        raise ValueError(f"y must have shape (N, {model.ny}) with N >= 1 (time first); got {y.shape}")
    _checks.finite(y, "y")
    n = _check_length(model, y.shape[0])
    u = check_input(u, n, model.nu)
    return _run(model, y[None], u[None], _covariances(model, n), full=True)[1]


def _check_length(model, n):
    """``n`` unchanged, or ``ValueError`` when the time-varying matrices cover fewer samples."""
    if model.n_steps is not None and n > model.n_steps:
        raise ValueError(f"y has {n} samples but the time-varying matrices cover {model.n_steps}")
    return n


def _stack(m):
    """A model matrix as a C-contiguous stack ``(T, rows, cols)``: ``T = 1`` when time invariant."""
    return np.ascontiguousarray(m if m.ndim == 3 else m[None], dtype=float)


def _covariances(model, n):
    """The data-independent half of the filter: ``(P_pred, P_filt, S, K, L, logdet)`` for ``k < n``.

    One compiled pass (:func:`_covariance_kernel`); ``L`` holds the Cholesky factors of ``S``.
    ``ValueError`` naming the step where ``S`` is not positive definite.
    """
    P0 = model.require_initial()[1]
    GQG = _noise_covariance_kernel(_stack(model.G), _stack(model.Q))
    out = _covariance_kernel(_stack(model.A), _stack(model.C), _stack(model.R), GQG, np.ascontiguousarray(P0), n)
    failed = out[-1]
    if failed >= 0:
        raise ValueError(f"the innovation covariance C P C' + R is not positive definite (or not finite) at step "
                         f"k = {failed}: make R positive definite")
    return out[:-1]


def _run(model, y, u, covariances, full):
    """The data-dependent half over records ``y`` (R, N, ny): ``(x_filt, KalmanResult of record 0 or None)``."""
    P_pred, P_filt, S, K, L, logdet = covariances
    x_filt, x_pred, e, loglik = _state_kernel(_stack(model.A), _stack(model.B), _stack(model.C), _stack(model.D),
                                              K, L, logdet, np.ascontiguousarray(model.x0_mean),
                                              np.ascontiguousarray(y), np.ascontiguousarray(u), full)
    if not full:
        return x_filt, None
    return x_filt, KalmanResult(x_pred=x_pred[0], P_pred=P_pred, x_filt=x_filt[0], P_filt=P_filt, innovations=e[0],
                                S=S, K=K, loglik=float(loglik[0]))


@njit(cache=True, nogil=True)
def _cholesky(M, L):  # pragma: no cover - compiled; tested against LAPACK through kalman_filter and rts_smoother
    """Lower Cholesky factor of the symmetric ``M`` into ``L``; False when ``M`` is not positive definite.

    A pivot that is not a finite positive number fails, the test of LAPACK's ``potrf``.
    """
    n = M.shape[0]
    for j in range(n):
        d = M[j, j]
        for i in range(j):
            d -= L[j, i] * L[j, i]
        if not (d > 0.0 and d < np.inf):
            return False
        d = math.sqrt(d)
        L[j, j] = d
        inv = 1.0 / d
        for i in range(j + 1, n):
            acc = M[i, j]
            for m in range(j):
                acc -= L[i, m] * L[j, m]
            L[i, j] = acc * inv
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True, nogil=True)
def _cho_solve(L, B, X):  # pragma: no cover - compiled; tested against LAPACK through kalman_filter and rts_smoother
    """``X = M^{-1} B`` from the lower Cholesky factor ``L`` of ``M`` (forward, then backward substitution).

    Each pivot divides as a product with its reciprocal, as OpenBLAS's triangular solves do.
    """
    n, m = B.shape
    for c in range(m):
        for i in range(n):
            acc = B[i, c]
            for j in range(i):
                acc -= L[i, j] * X[j, c]
            X[i, c] = acc * (1.0 / L[i, i])
        for i in range(n - 1, -1, -1):
            acc = X[i, c]
            for j in range(i + 1, n):
                acc -= L[j, i] * X[j, c]
            X[i, c] = acc * (1.0 / L[i, i])


@njit(cache=True, nogil=True)
def _product(X, Y, out, transpose):  # pragma: no cover - compiled; the arithmetic of every kernel's matrix products
    """``out = X Y`` (or ``X Y'`` when ``transpose``): each entry one sum over the inner index, in order."""
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            acc = 0.0
            for m in range(X.shape[1]):
                acc += X[i, m] * (Y[j, m] if transpose else Y[m, j])
            out[i, j] = acc


@njit(cache=True, nogil=True)
def _noise_covariance_kernel(G, Q):  # pragma: no cover - compiled; tested through kalman_filter
    """``G_k Q_k G_k'`` for every step of the stacks ``G`` (T, nx, nw) and ``Q`` (T, nw, nw) (``T`` 1 or N)."""
    T = max(G.shape[0], Q.shape[0])
    nx, nw = G.shape[1], G.shape[2]
    out = np.empty((T, nx, nx))
    GQ = np.empty((nx, nw))
    for t in range(T):
        g = G[t if G.shape[0] > 1 else 0]
        _product(g, Q[t if Q.shape[0] > 1 else 0], GQ, False)
        _product(GQ, g, out[t], True)
    return out


@njit(cache=True, nogil=True)
def _symmetrize(M):  # pragma: no cover - compiled; the arithmetic of _checks.symmetrize, in place
    n = M.shape[0]
    for i in range(n):
        for j in range(i + 1, n):
            s = 0.5 * (M[i, j] + M[j, i])
            M[i, j] = s
            M[j, i] = s


@njit(cache=True, nogil=True)
def _covariance_kernel(A, C, R, GQG, P0, n):  # pragma: no cover - compiled; tested against the step API
    """Covariances and gains of the filter for ``k = 0 .. n-1``: (3.54), (3.53), Joseph form of (3.55b), (3.57).

    Stacks ``(T, rows, cols)`` with ``T`` 1 (time invariant) or at least ``n``. Returns
    ``P_pred, P_filt, S, K, L`` (Cholesky factors of ``S``), ``logdet`` (of ``S``) and the
    first step whose ``S`` is not positive definite (-1 when none is).
    """
    nx = P0.shape[0]
    ny = C.shape[1]
    P_pred = np.empty((n, nx, nx))
    P_filt = np.empty((n, nx, nx))
    S_all = np.empty((n, ny, ny))
    K_all = np.empty((n, nx, ny))
    L_all = np.zeros((n, ny, ny))
    logdet = np.empty(n)
    P = P0.copy()
    CP = np.empty((ny, nx))
    Kt = np.empty((ny, nx))
    KC = np.empty((nx, nx))
    IKC = np.empty((nx, nx))
    KR = np.empty((nx, ny))
    T = np.empty((nx, nx))
    T2 = np.empty((nx, nx))
    for k in range(n):
        a = A[k if A.shape[0] > 1 else 0]
        c = C[k if C.shape[0] > 1 else 0]
        r = R[k if R.shape[0] > 1 else 0]
        S, L, Pf = S_all[k], L_all[k], P_filt[k]
        P_pred[k] = P
        _product(c, P, CP, False)          # C P (= (P C')', P symmetric)
        _product(c, CP, S, True)           # C P C'
        S += r                             # S = C P C' + R (3.54), symmetrized
        _symmetrize(S)
        if not _cholesky(S, L):
            return P_pred, P_filt, S_all, K_all, L_all, logdet, k
        ld = 0.0
        for i in range(ny):
            ld += math.log(L[i, i])
        logdet[k] = 2.0 * ld
        _cho_solve(L, CP, Kt)              # K' = S^-1 C P: the filter-form gain (3.53)
        K_all[k] = Kt.T
        _product(Kt.T, c, KC, False)
        for i in range(nx):
            for j in range(nx):
                IKC[i, j] = (1.0 if i == j else 0.0) - KC[i, j]
        _product(IKC, P, T, False)         # Joseph form: (I - K C) P (I - K C)' + K R K'
        _product(Kt.T, r, KR, False)
        _product(T, IKC, Pf, True)
        _product(KR, Kt.T, T2, True)
        Pf += T2
        _symmetrize(Pf)
        if k + 1 < n:                      # prediction (3.57): A P A' + G Q G'
            _product(a, Pf, T, False)
            _product(T, a, P, True)
            P += GQG[k if GQG.shape[0] > 1 else 0]
            _symmetrize(P)
    return P_pred, P_filt, S_all, K_all, L_all, logdet, -1


@njit(cache=True, nogil=True)
def _state_kernel(A, B, C, D, K, L, logdet, x0, y, u, full):  # pragma: no cover - compiled; tested against the step API
    """Estimates of every record ``y[r]`` (R, N, ny) from the gains ``K`` (3.55a), (3.57).

    ``u`` is (1 or R, N, nu). Returns ``x_filt`` (R, N, nx) and, when ``full``, ``x_pred``,
    the innovations and the log-likelihood of each record (empty arrays otherwise).
    """
    n_rec, n, ny = y.shape
    nx = x0.shape[0]
    nu = u.shape[2]
    m_full = n_rec if full else 0
    x_filt = np.empty((n_rec, n, nx))
    x_pred = np.empty((m_full, n, nx))
    e_all = np.empty((m_full, n, ny))
    loglik = np.zeros(m_full)
    x = np.empty(nx)
    xf = np.empty(nx)
    e = np.empty(ny)
    z = np.empty(ny)
    log2pi = ny * math.log(2.0 * math.pi)
    for rec in range(n_rec):
        ur = u[rec if u.shape[0] > 1 else 0]
        for i in range(nx):
            x[i] = x0[i]
        ll = 0.0
        for k in range(n):
            a = A[k if A.shape[0] > 1 else 0]
            b = B[k if B.shape[0] > 1 else 0]
            c = C[k if C.shape[0] > 1 else 0]
            d = D[k if D.shape[0] > 1 else 0]
            for i in range(ny):  # e = y - C x - D u (3.54)
                acc = 0.0
                for m in range(nx):
                    acc += c[i, m] * x[m]
                du = 0.0
                for m in range(nu):
                    du += d[i, m] * ur[k, m]
                e[i] = y[rec, k, i] - acc - du
            for i in range(nx):  # x_(k|k) = x_(k|k-1) + K e (3.55a)
                acc = 0.0
                for m in range(ny):
                    acc += K[k, i, m] * e[m]
                xf[i] = x[i] + acc
                x_filt[rec, k, i] = xf[i]
            if full:
                for i in range(nx):
                    x_pred[rec, k, i] = x[i]
                for i in range(ny):  # log N(e; 0, S) with S = L L'
                    e_all[rec, k, i] = e[i]
                    acc = e[i]
                    for m in range(i):
                        acc -= L[k, i, m] * z[m]
                    z[i] = acc * (1.0 / L[k, i, i])
                quad = 0.0
                for i in range(ny):
                    quad += z[i] * z[i]
                ll -= 0.5 * (log2pi + logdet[k] + quad)
            for i in range(nx):  # x_(k+1|k) = A x_(k|k) + B u (3.57)
                acc = 0.0
                for m in range(nx):
                    acc += a[i, m] * xf[m]
                bu = 0.0
                for m in range(nu):
                    bu += b[i, m] * ur[k, m]
                x[i] = acc + bu
        if full:
            loglik[rec] = ll
    return x_filt, x_pred, e_all, loglik


def kalman_filter_many(model, y, u=None):
    """The time-varying Kalman filter of :func:`kalman_filter` over many records of one model at once.

    The gains and covariances do not depend on the measurements, so they are computed once
    (the compiled covariance pass of :func:`kalman_filter`) and every record's estimates follow
    from the same correction and prediction, one compiled pass over the records:

    .. math::

        \\hat x_{k|k} &= \\hat x_{k|k-1} + K_k (y_k - C_k \\hat x_{k|k-1}\\\\
        &\\qquad {}- D_k u_k),\\\\
        \\hat x_{k+1|k} &= A_k \\hat x_{k|k} + B_k u_k.

    Parameters
    ----------
    model : LinearStateSpace
        With ``x0_mean`` and ``P0``.
    y : array_like, shape (R, N, ny)
        ``R`` records of ``N`` samples.
    u : array_like, shape (N, nu) or (R, N, nu), optional
        One input for every record, or one per record.

    Returns
    -------
    x_filt : ndarray, shape (R, N, nx)
        :math:`\\hat x_{k|k}` of every record; equal to ``kalman_filter(model, y[i], u).x_filt``
        bit for bit (one arithmetic for one record or many).
    moments : KalmanResult
        :func:`kalman_filter` of the first record: its covariances and gains are every record's.

    Raises
    ------
    ValueError
        For a ``y`` or ``u`` of the wrong shape or non-finite; the errors of :func:`kalman_filter`.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> y = np.random.default_rng(0).normal(size=(3, 5, 1))
    >>> x_filt, moments = kalman_filter_many(model, y)
    >>> bool(np.array_equal(x_filt[2], kalman_filter(model, y[2]).x_filt))
    True
    """
    check_model(model)
    y = np.asarray(y, dtype=float)
    if y.ndim != 3 or y.shape[0] == 0 or y.shape[1] == 0 or y.shape[2] != model.ny:
        raise ValueError(f"y must have shape (R, N, {model.ny}) with R, N >= 1 (records, time); got {y.shape}")
    _checks.finite(y, "y")
    n_rec, n = y.shape[0], _check_length(model, y.shape[1])
    if u is not None and np.ndim(u) == 3:
        u = np.asarray(u, dtype=float)
        if u.shape != (n_rec, n, model.nu):
            raise ValueError(f"u must have shape ({n}, {model.nu}) or ({n_rec}, {n}, {model.nu}); got {u.shape}")
        _checks.finite(u, "u")
        first = u[0]
    else:
        u = check_input(u, n, model.nu)
        first = u
    covariances = _covariances(model, n)
    moments = _run(model, y[:1], first[None], covariances, full=True)[1]
    uu = u if u.ndim == 3 else u[None]
    return _run(model, y, uu, covariances, full=False)[0], moments


def unobservable_modes(A, C, tol=1e-9):
    """Eigenvalues of ``A`` that ``C`` does not see (PBH test: rank [A - lambda I; C] < nx).

    Returns
    -------
    list of complex
        The unobservable eigenvalues (with repetition), empty when ``(A, C)`` is observable.

    Examples
    --------
    >>> unobservable_modes([[0.5, 0.0], [0.0, 0.9]], [[1.0, 0.0]])
    [(0.9+0j)]
    >>> unobservable_modes([[0.5, 0.0], [0.0, 0.9]], [[1.0, 1.0]])
    []
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    nx = A.shape[0]
    if nx == 1:  # [a - a; C] is the column C: its one singular value is the norm of C
        sv = math.sqrt(float(np.sum(C**2)))
        return [complex(A[0, 0])] if sv <= tol * max(1.0, sv) else []
    modes = []
    for lam in np.linalg.eigvals(A):
        M = np.vstack([A - lam * np.eye(nx), C.astype(complex)])
        sv = np.linalg.svd(M, compute_uv=False)
        if sv[-1] <= tol * max(1.0, sv[0]):
            modes.append(complex(lam))
    return modes


@dataclass(frozen=True)
class SteadyStateKalman:
    """Steady state of the Kalman filter of a time-invariant model.

    Attributes
    ----------
    P_prior : ndarray (nx, nx)
        :math:`P_\\infty`, the stabilizing solution of the DARE (5.27).
    P_filt : ndarray (nx, nx)
        :math:`(I - K_\\infty C) P_\\infty`, the steady filtered covariance.
    K : ndarray (nx, ny)
        Filter-form gain :math:`K_\\infty = P_\\infty C^\\top (C P_\\infty C^\\top + R)^{-1}`.
    K_predictor : ndarray (nx, ny)
        Predictor-form gain :math:`A K_\\infty` (python-control's ``dlqe`` ``L``).
    S : ndarray (ny, ny)
        Steady innovation covariance.
    filter : SteadyStateFilter
        The reference equation (6.18) with :math:`\\theta_0` of (6.21).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, steady_state_kalman
    >>> ss = steady_state_kalman(LinearStateSpace(A=[[0.5]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> P = (0.25 + np.sqrt(0.25**2 + 4)) / 2  # root of P**2 - P/4 - 1 = 0, the scalar DARE
    >>> print(np.round(ss.P_prior, 6), round(P, 6))
    [[1.132782]] 1.132782
    >>> print(np.round(ss.K_predictor, 6), np.round(0.5 * ss.K, 6))
    [[0.265564]] [[0.265564]]
    >>> print(np.round(ss.filter.A1, 6), np.round((1 - ss.K) * 0.5, 6))
    [[0.234436]] [[0.234436]]
    """

    P_prior: np.ndarray
    P_filt: np.ndarray
    K: np.ndarray
    K_predictor: np.ndarray
    S: np.ndarray
    filter: SteadyStateFilter


def steady_state_kalman(model, require_observable=True):
    """Solve the DARE (5.27)/(6.17) and build the steady-state filter (6.18).

    Parameters
    ----------
    model : LinearStateSpace
        Time invariant. ``R`` may be singular (an estimated ``R`` on its bound, say): the
        DARE is then solved on its symplectic pencil (which does not invert ``R``), checked,
        and, should that fail, by iterating the Riccati recursion to its fixed point, as long
        as ``C P C' + R`` stays positive definite.
    require_observable : bool, default True
        Refuse an unobservable ``(A, C)``. With ``False`` only an undetectable pair (an
        unobservable mode on or outside the unit circle) is refused.

    Returns
    -------
    SteadyStateKalman
        :math:`P_\\infty`, the filter-form gain ``K`` and the predictor-form gain ``A K``,
        and the filter (6.18).

    Raises
    ------
    DetectabilityError
        Unobservable (or, always, undetectable) ``(A, C)``, naming the modes.
    NoStabilizingSolutionError
        When the DARE has no stabilizing solution (e.g. an undisturbed mode on the unit circle).
    ValueError
        For a time-varying model.

    Examples
    --------
    A random walk with ``Q = R = 1``: the DARE :math:`P = P - P^2/(P + 1) + 1` gives
    :math:`P_\\infty = (1 + \\sqrt 5)/2` and :math:`K_\\infty = P_\\infty/(P_\\infty + 1) = (\\sqrt 5 - 1)/2`.

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> ss = steady_state_kalman(LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> print(np.round(ss.P_prior, 6), round((1 + np.sqrt(5)) / 2, 6))
    [[1.618034]] 1.618034
    >>> print(np.round(ss.K, 6), round((np.sqrt(5) - 1) / 2, 6))
    [[0.618034]] 0.618034
    """
    if not model.time_invariant:
        raise ValueError("a steady-state filter needs a time-invariant model; this one has time-varying matrices")
    A, B, C, D, G, Q, R = model.at(0)
    R = check_covariance(R, "R")
    R_definite = R.size == 0 or np.linalg.eigvalsh(R)[0] > 1e-12 * max(1.0, np.max(np.abs(R)))
    hidden = unobservable_modes(A, C)
    undetectable = [m for m in hidden if abs(m) >= 1 - 1e-9]
    if undetectable:
        raise DetectabilityError(
            f"(A, C) is not detectable: mode(s) {np.round(undetectable, 6).tolist()} are unstable and unobservable; "
            "no filter can track them")
    if hidden and require_observable:
        raise DetectabilityError(
            f"(A, C) is not observable: mode(s) {np.round(hidden, 6).tolist()} are invisible in y "
            "(they are stable, so pass require_observable=False to accept a detectable pair)")
    GQG = G @ Q @ G.T
    if R_definite:
        P = _dare(A, C, GQG, R)
    else:
        P = _singular_dare(A, C, GQG, R)
    P = _checks.symmetrize(P)
    K, S = filter_form_gain(P, C, R)
    residual = A @ P @ A.T + GQG - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) - P
    IKC = np.eye(model.nx) - K @ C
    closed = IKC @ A
    rho = _checks.spectral_radius(closed)
    if not np.all(np.isfinite(P)) or rho >= 1 - 1e-10 or np.max(np.abs(residual)) > 1e-8 * max(1.0, np.max(np.abs(P))):
        raise NoStabilizingSolutionError(
            f"the DARE (5.27) has no stabilizing solution (closed-loop spectral radius {rho:.6g}); "
            "is every mode on the unit circle driven by process noise?")
    P_filt = IKC @ P
    flt = SteadyStateFilter(A1=closed, By0=K, Bu1=IKC @ B)
    return SteadyStateKalman(P_prior=P, P_filt=_checks.symmetrize(P_filt), K=K, K_predictor=A @ K, S=S, filter=flt)


@dataclass(frozen=True, init=False, eq=False)
class SteadyStateFilter:
    """A steady-state linear filter in the reference form (6.18).

    .. math::

        \\hat z_k = A^{[1]} \\hat z_{k-1} + B_y^{[0]} y_k + B_u^{[1]} u_{k-1}

    Parameters
    ----------
    A1 : array_like, shape (nz, nz)
    By0 : array_like, shape (nz, ny)
        For a Kalman filter, the filter-form gain :math:`K_\\infty`.
    Bu1 : array_like, shape (nz, nu), optional
        No input when omitted (stored as shape (nz, 0)).

    Raises
    ------
    ValueError
        For shapes that do not fit together, or NaN or inf entries.

    Examples
    --------
    With ``A1 = By0 = 1/2`` a constant reading 1 is approached as :math:`1 - 2^{-(k+1)}`:

    >>> import numpy as np
    >>> flt = SteadyStateFilter(A1=[[0.5]], By0=[[0.5]])
    >>> print(flt.apply(np.ones((4, 1))).ravel())
    [0.5    0.75   0.875  0.9375]
    >>> print(flt.theta, flt.is_stable())
    [[0.5 0.5]] True
    """

    A1: np.ndarray
    By0: np.ndarray
    Bu1: np.ndarray

    def __init__(self, A1, By0, Bu1=None):
        A1 = np.asarray(A1, dtype=float)
        By0 = np.asarray(By0, dtype=float)
        if A1.ndim != 2 or A1.shape[0] != A1.shape[1]:
            raise ValueError(f"A1 must be square, shape (nz, nz); got {A1.shape}")
        nz = A1.shape[0]
        if By0.ndim != 2 or By0.shape[0] != nz:
            raise ValueError(f"By0 must have shape ({nz}, ny); got {By0.shape}")
        Bu1 = np.zeros((nz, 0)) if Bu1 is None else np.asarray(Bu1, dtype=float)
        if Bu1.ndim != 2 or Bu1.shape[0] != nz:
            raise ValueError(f"Bu1 must have shape ({nz}, nu); got {Bu1.shape}")
        for name, m in (("A1", A1), ("By0", By0), ("Bu1", Bu1)):
            _checks.finite(m, name)
        object.__setattr__(self, "A1", A1)
        object.__setattr__(self, "By0", By0)
        object.__setattr__(self, "Bu1", Bu1)

    @property
    def nz(self):
        """Number of estimated components (rows of ``A1``)."""
        return self.A1.shape[0]

    @property
    def ny(self):
        """Number of outputs the filter reads."""
        return self.By0.shape[1]

    @property
    def nu(self):
        """Number of inputs (0 without ``Bu1``)."""
        return self.Bu1.shape[1]

    @property
    def theta(self):
        """:math:`\\theta = [A^{[1]}, B_y^{[0]}, B_u^{[1]}]`, shape (nz, nz + ny + nu) (Eq. 6.25, transposed)."""
        return np.hstack([self.A1, self.By0, self.Bu1])

    @classmethod
    def from_theta(cls, theta, ny, nu=0):
        """The filter of a parameter matrix ``[A1, By0, Bu1]`` of shape (nz, nz + ny + nu).

        Raises
        ------
        ValueError
            When ``theta`` does not have that shape.
        """
        theta = np.asarray(theta, dtype=float)
        nz = theta.shape[0]
        if theta.ndim != 2 or theta.shape[1] != nz + ny + nu:
            raise ValueError(f"theta must have shape ({nz}, {nz + ny + nu}) = (nz, nz + ny + nu); got {theta.shape}")
        return cls(theta[:, :nz], theta[:, nz:nz + ny], theta[:, nz + ny:])

    def spectral_radius(self):
        """Spectral radius of ``A1`` (0.0 for a filter without state)."""
        return _checks.spectral_radius(self.A1) if self.nz else 0.0

    def is_stable(self):
        """Whether the filter's own dynamics decay (all eigenvalues of ``A1`` inside the unit circle)."""
        return self.spectral_radius() < 1.0

    def require_stable(self):
        """The filter itself if it is stable, else :class:`UnstableFilterError` with its spectral radius."""
        if not self.is_stable():
            raise UnstableFilterError(f"unstable filter: spectral radius of A1 is {self.spectral_radius():.4f}")
        return self

    def apply(self, y, u=None, z0=None, u_prev=None):
        """Filter the data: :math:`\\hat z_k` for ``k = 0 .. N-1`` (vectorized with ``lfilter``).

        Parameters
        ----------
        y : array_like, shape (N, ny)
        u : array_like, shape (N, nu), optional
        z0 : array_like, shape (nz,), optional
            :math:`\\hat z_{-1}`, the estimate before the first sample (default zero).
        u_prev : array_like, shape (nu,), optional
            :math:`u_{-1}` (default zero).

        Returns
        -------
        ndarray, shape (N, nz)
            Row ``k`` is :math:`\\hat z_k`.

        Raises
        ------
        ValueError
            For a ``y``, ``u``, ``z0`` or ``u_prev`` of the wrong shape, or non-finite data.
        """
        y = np.asarray(y, dtype=float)
        if y.ndim != 2 or y.shape[1] != self.ny:
            raise ValueError(f"y must have shape (N, {self.ny}) (time first); got {y.shape}")
        _checks.finite(y, "y")
        n = y.shape[0]
        u = check_input(u, n, self.nu, owner="the filter")
        z0 = np.zeros(self.nz) if z0 is None else np.asarray(z0, dtype=float)
        if z0.shape != (self.nz,):
            raise ValueError(f"z0 must have shape ({self.nz},); got {z0.shape}")
        v = y @ self.By0.T
        v[0] += self.A1 @ z0
        if self.nu:
            u_prev = np.zeros(self.nu) if u_prev is None else np.asarray(u_prev, dtype=float)
            if u_prev.shape != (self.nu,):
                raise ValueError(f"u_prev must have shape ({self.nu},); got {u_prev.shape}")
            v[0] += self.Bu1 @ u_prev
            v[1:] += u[:-1] @ self.Bu1.T
        return state_recursion(self.A1, v)
