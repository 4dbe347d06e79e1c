"""The discrete-time Kalman filter of thesis Chapter 3 and its steady state (Eq. 6.18).

Time-varying filter (Section 3.2.7), for ``k = 0 .. N-1`` from the prior
:math:`x_{0|-1} = \\bar x_0`, :math:`P_{0|-1} = P_0`:

.. math::

    e_k &= y_k - C_k x_{k|k-1} - D_k u_k,\\qquad S_k = C_k P_{k|k-1} C_k^\\top + R_k
        && (3.54)\\\\
    K_k &= P_{k|k-1} C_k^\\top S_k^{-1}
        && (3.53)\\\\
    x_{k|k} &= x_{k|k-1} + K_k e_k
        && (3.55a)\\\\
    P_{k|k} &= (I - K_k C_k) P_{k|k-1} (I - K_k C_k)^\\top + K_k R_k K_k^\\top
        && \\text{(Joseph form of 3.55b)}\\\\
    x_{k+1|k} &= A_k x_{k|k} + B_k u_k, \\qquad
    P_{k+1|k} = A_k P_{k|k} A_k^\\top + G_k Q_k G_k^\\top
        && (3.57)

The gain :math:`K_k` is the **filter form** (it maps the innovation to the *filtered*
estimate). The thesis prints (3.53) without the inverse of :math:`S_k`; see the errata.
The covariance update uses the Joseph form, algebraically equal to (3.55b) but symmetric
and positive semidefinite in floating point for any gain.

Steady state: :math:`P_\\infty` (the prior covariance) solves the DARE (5.27)/(6.17);
:math:`K_\\infty = P_\\infty C^\\top (C P_\\infty C^\\top + R)^{-1}` (filter form); the
predictor-form gain of python-control's ``dlqe`` is :math:`A K_\\infty`. The filter is then
the reference equation (6.18)

.. math::

    \\hat x_{k|k} = \\underbrace{(I - K_\\infty C) A}_{A^{[1]}} \\hat x_{k-1|k-1}
        + \\underbrace{K_\\infty}_{B_y^{[0]}} y_k
        + \\underbrace{(I - K_\\infty C) B}_{B_u^{[1]}} u_{k-1},

with parameter :math:`\\theta_0 = [A^{[1]}, B_y^{[0]}, B_u^{[1]}]` (6.21), (6.25):
:class:`SteadyStateFilter`, the one representation every solution of the thesis ends in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from numba import njit

from ddfilter_lite import _checks
from ddfilter_lite.foundations.models import check_covariance, check_input, check_model
from ddfilter_lite.foundations.recursion import state_recursion

__all__ = [
    "KalmanFilter",
    "KalmanResult",
    "kalman_filter",
    "kalman_filter_many",
    "filter_form_gain",
    "SteadyStateKalman",
    "steady_state_kalman",
    "SteadyStateFilter",
    "DetectabilityError",
    "NoStabilizingSolutionError",
    "UnstableFilterError",
    "unobservable_modes",
    "solve_filter_dare",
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


class NoStabilizingSolutionError(ValueError):
    """The DARE (5.27) has no stabilizing solution for these matrices.

    Examples
    --------
    A random walk without process noise: :math:`P_\\infty = 0`, the gain is zero and the
    filter keeps the unit pole.

    >>> from ddfilter_lite.foundations import LinearStateSpace, steady_state_kalman
    >>> try:
    ...     steady_state_kalman(LinearStateSpace(A=[[1.0]], C=[[1.0]], Q=[[0.0]], R=[[1.0]]))
    ... except NoStabilizingSolutionError:
    ...     print("no stabilizing solution")
    no stabilizing solution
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


def filter_form_gain(P_prior, C, R):
    """Filter-form Kalman gain :math:`K = P C^\\top (C P C^\\top + R)^{-1}` (Eq. 3.53, with the inverse).

    Parameters
    ----------
    P_prior : array_like, shape (nx, nx)
        The prior covariance :math:`P_{k|k-1}`.
    C : array_like, shape (ny, nx)
    R : array_like, shape (ny, ny)

    Returns
    -------
    K : ndarray, shape (nx, ny)
    S : ndarray, shape (ny, ny)
        The innovation covariance :math:`C P C^\\top + R` (3.54).

    Raises
    ------
    ValueError
        When ``S`` is not positive definite (the innovation would be degenerate).

    Examples
    --------
    With prior variance 2 and reading variance 1 the gain is 2 / (2 + 1):

    >>> K, S = filter_form_gain([[2.0]], [[1.0]], [[1.0]])
    >>> print(np.round(K, 4), S)
    [[0.6667]] [[3.]]
    """
    P_prior = np.asarray(P_prior, dtype=float)
    C = np.asarray(C, dtype=float)
    S = C @ P_prior @ C.T + np.asarray(R, dtype=float)
    S = _checks.symmetrize(S)
    if S.shape == (1, 1) and S[0, 0] > 0:  # one output: LAPACK's potrf/potrs arithmetic (bit for bit), without the calls
        inv_root = 1.0 / math.sqrt(S[0, 0])
        return (C @ P_prior).T * inv_root * inv_root, S
    try:
        factor = sla.cho_factor(S)
    except np.linalg.LinAlgError:
        raise ValueError(
            "the innovation covariance C P C' + R is not positive definite: make R positive definite"
        ) from None
    K = sla.cho_solve(factor, C @ P_prior).T  # P C' S^-1, using S symmetric
    return K, S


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
        :math:`\\log p(y_0, \\dots, y_{N-1}) = \\sum_k \\log N(e_k; 0, S_k)`.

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
    y = np.asarray(_checks.real_array(y, "y"), dtype=float)
    if y.ndim != 2 or y.shape[1] != model.ny or y.shape[0] == 0:
        raise ValueError(f"y must have shape (N, {model.ny}) with N >= 1 (time first); got {y.shape}")
    _checks.finite(y, "y")
    n = y.shape[0]
    if model.n_steps is not None and n > model.n_steps:
        raise ValueError(f"y has {n} samples but the time-varying matrices cover {model.n_steps}")
    u = check_input(u, n, model.nu)
    x, P = model.require_initial()
    kf = KalmanFilter(model)
    nx, ny = model.nx, model.ny
    out = {name: np.empty(shape) for name, shape in (
        ("x_pred", (n, nx)), ("P_pred", (n, nx, nx)), ("x_filt", (n, nx)), ("P_filt", (n, nx, nx)),
        ("innovations", (n, ny)), ("S", (n, ny, ny)), ("K", (n, nx, ny)))}
    loglik = 0.0
    for k in range(n):
        out["x_pred"][k], out["P_pred"][k] = x, P
        xf, Pf, e, S, K = kf.prior_to_filtered(x, P, y[k], k, u[k])
        out["x_filt"][k], out["P_filt"][k] = xf, Pf
        out["innovations"][k], out["S"][k], out["K"][k] = e, S, K
        _, logdet = np.linalg.slogdet(S)
        loglik -= 0.5 * (ny * np.log(2 * np.pi) + logdet + e @ np.linalg.solve(S, e))
        if k + 1 < n:
            x, P = kf.filtered_to_prior(xf, Pf, k, u[k])
    return KalmanResult(loglik=float(loglik), **out)


def kalman_filter_many(model, y, u=None):
    """The time-varying Kalman filter of :func:`kalman_filter` over many records of one model at once.

    The gains and covariances do not depend on the measurements, so they are computed once
    (:func:`kalman_filter` on the first record) and every record's estimates follow from the
    same correction and prediction, applied to all records together:

    .. math::

        \\hat x_{k|k} = \\hat x_{k|k-1} + K_k (y_k - C_k \\hat x_{k|k-1} - D_k u_k), \\qquad
        \\hat x_{k+1|k} = A_k \\hat x_{k|k} + B_k u_k.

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
        up to rounding.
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
    >>> bool(np.allclose(x_filt[2], kalman_filter(model, y[2]).x_filt))
    True
    """
    check_model(model)
    y = np.asarray(y, dtype=float)
    if y.ndim != 3 or y.shape[0] == 0 or y.shape[1] == 0 or y.shape[2] != model.ny:
        raise ValueError(f"y must have shape (R, N, {model.ny}) with R, N >= 1 (records, time); got {y.shape}")
    _checks.finite(y, "y")
    n_rec, n = y.shape[:2]
    if u is not None and np.ndim(u) == 3:
        u = np.asarray(u, dtype=float)
        if u.shape != (n_rec, n, model.nu):
            raise ValueError(f"u must have shape ({n}, {model.nu}) or ({n_rec}, {n}, {model.nu}); got {u.shape}")
        _checks.finite(u, "u")
        first = u[0]
    else:
        u = check_input(u, n, model.nu)
        first = u
    moments = kalman_filter(model, y[0], first)
    x = np.broadcast_to(model.require_initial()[0], (n_rec, model.nx))
    out = np.empty((n_rec, n, model.nx))
    for k in range(n):
        A, B, C, D, _, _, _ = model.at(k)
        uk = u[:, k] if u.ndim == 3 else u[k]
        x = x + (y[:, k] - x @ C.T - uk @ D.T) @ moments.K[k].T
        out[:, k] = x
        x = x @ A.T + uk @ B.T
    return out, moments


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


@njit(cache=True, nogil=True)
def _solve_small(M, B):  # pragma: no cover - compiled; tested through solve_filter_dare
    """``M^{-1} B`` by Gaussian elimination with partial pivoting (``M`` small and square)."""
    n = M.shape[0]
    m = B.shape[1]
    LU = M.copy()
    X = B.copy()
    for k in range(n):
        p = k
        for i in range(k + 1, n):
            if abs(LU[i, k]) > abs(LU[p, k]):
                p = i
        if LU[p, k] == 0.0:
            return X, False
        if p != k:
            for j in range(n):
                LU[k, j], LU[p, j] = LU[p, j], LU[k, j]
            for j in range(m):
                X[k, j], X[p, j] = X[p, j], X[k, j]
        for i in range(k + 1, n):
            f = LU[i, k] / LU[k, k]
            for j in range(k, n):
                LU[i, j] -= f * LU[k, j]
            for j in range(m):
                X[i, j] -= f * X[k, j]
    for k in range(n - 1, -1, -1):
        for j in range(m):
            acc = X[k, j]
            for i in range(k + 1, n):
                acc -= LU[k, i] * X[i, j]
            X[k, j] = acc / LU[k, k]
    return X, True


@njit(cache=True, nogil=True)
def _doubling_kernel(A, C, Q, R, tol, max_iter):  # pragma: no cover - compiled; tested against scipy and closed forms
    """Doubling iterations for the filter DARE; returns ``(P, steps or -1, relative residual)``."""
    n = A.shape[0]
    eye = np.eye(n)
    RiC, ok = _solve_small(R, C)
    if not ok:
        return Q.copy(), -1, np.inf
    Ak = A.T.copy()
    G = C.T @ RiC
    G = 0.5 * (G + G.T)
    H = Q.copy()
    steps = -1
    for it in range(max_iter):
        W = eye + G @ H
        AG = np.empty((n, 2 * n))
        AG[:, :n] = Ak
        AG[:, n:] = G
        V, ok = _solve_small(W, AG)
        if not ok:
            return H, -1, np.inf
        V1 = np.ascontiguousarray(V[:, :n])
        V2 = np.ascontiguousarray(V[:, n:])
        H_new = H + Ak.T @ H @ V1
        G_new = G + Ak @ V2 @ Ak.T
        Ak = Ak @ V1
        H_new = 0.5 * (H_new + H_new.T)
        G = 0.5 * (G_new + G_new.T)
        change = np.max(np.abs(H_new - H))
        scale = max(1.0, np.max(np.abs(H_new)))
        H = H_new
        if not np.isfinite(change):
            return H, -1, np.inf
        # converged, and A_k (the closed loop raised to the power 2^k) has vanished: the
        # solution is the stabilizing one (A_k stays away from zero for any other fixed point)
        if change <= tol * scale and np.max(np.abs(Ak)) <= 1e-8:
            steps = it + 1
            break
    if steps < 0:
        return H, -1, np.inf
    P = H
    S = C @ P @ C.T + R
    CPA = C @ P @ A.T
    X, ok = _solve_small(S, CPA)
    if not ok:
        return P, -1, np.inf
    residual = A @ P @ A.T + Q - CPA.T @ X - P
    return P, steps, np.max(np.abs(residual)) / max(1.0, np.max(np.abs(P)))


def solve_filter_dare(A, C, Q, R):
    """The stabilizing solution :math:`P_\\infty` of the filter DARE (5.27), for a nonsingular ``R``.

    .. math::

        P = A P A^\\top - A P C^\\top (C P C^\\top + R)^{-1} C P A^\\top + Q

    Solved by the structure-preserving doubling algorithm (Chu, Fan and Lin, 2005): with
    :math:`A_0 = A^\\top`, :math:`G_0 = C^\\top R^{-1} C`, :math:`H_0 = Q`,

    .. math::

        W_k = I + G_k H_k,\\quad
        A_{k+1} = A_k W_k^{-1} A_k,\\quad
        G_{k+1} = G_k + A_k W_k^{-1} G_k A_k^\\top,\\quad
        H_{k+1} = H_k + A_k^\\top H_k W_k^{-1} A_k,

    and :math:`H_k \\to P_\\infty` quadratically (the error falls as
    :math:`\\rho^{2^{k+1}}`, :math:`\\rho` the closed-loop spectral radius) while :math:`A_k`,
    the closed loop to the power :math:`2^k`, vanishes; both are required. Some ten steps of
    3 x 3 matrix products, compiled, where the QZ-based ``scipy.linalg.solve_discrete_are``
    spends most of a millisecond in Python. Where the doubling does not converge in 64
    steps (a closed-loop pole at modulus one, no stabilizing solution) or its answer does not
    satisfy the DARE to ``1e-10`` relative, scipy's solver is used instead, so the answer is the
    one scipy would give to within rounding.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
    C : array_like, shape (ny, nx)
    Q : array_like, shape (nx, nx)
        Symmetric positive semidefinite (``G Q G'`` for a model with a noise input matrix).
    R : array_like, shape (ny, ny)
        Symmetric positive definite.

    Returns
    -------
    P : ndarray, shape (nx, nx)
        Symmetric; the filter-form gain is then :math:`P C^\\top (C P C^\\top + R)^{-1}`
        (:func:`filter_form_gain`).

    Raises
    ------
    ValueError
        For shapes that do not fit, non-finite entries, or an ``R`` that is not positive
        definite (singular ``R``: use :func:`steady_state_kalman`, which handles it).
    NoStabilizingSolutionError
        When neither method finds a stabilizing solution.

    Examples
    --------
    The random walk read with noise, ``A = C = Q = R = 1``: :math:`P^2 = P + 1`, so
    :math:`P_\\infty` is the golden ratio.

    >>> import numpy as np
    >>> P = solve_filter_dare([[1.0]], [[1.0]], [[1.0]], [[1.0]])
    >>> print(f"{P[0, 0]:.12f} {(1 + np.sqrt(5)) / 2:.12f}")
    1.618033988750 1.618033988750
    """
    A = _checks.matrix(A, "A", square=True)
    nx = A.shape[0]
    C = _checks.matrix(C, "C", (None, nx))
    ny = C.shape[0]
    Q = _checks.matrix(Q, "Q", (nx, nx))
    R = _checks.matrix(R, "R", (ny, ny))
    Q = check_covariance(Q, "Q")
    R = check_covariance(R, "R")
    if ny and np.linalg.eigvalsh(R)[0] <= 1e-12 * max(1.0, np.max(np.abs(R))):
        raise ValueError("R must be positive definite for solve_filter_dare; a singular R is handled by steady_state_kalman")
    return _dare(A, C, Q, R)


def _dare(A, C, GQG, R):
    """:func:`solve_filter_dare` without the argument checks (``R`` positive definite)."""
    P, steps, residual = _doubling_kernel(np.ascontiguousarray(A, dtype=float), np.ascontiguousarray(C, dtype=float),
                                          np.ascontiguousarray(GQG, dtype=float), np.ascontiguousarray(R, dtype=float),
                                          1e-14, 64)
    if steps > 0 and residual <= 1e-10 and np.all(np.isfinite(P)):
        return P
    try:
        P = _checks.symmetrize(sla.solve_discrete_are(A.T, C.T, GQG, R))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise NoStabilizingSolutionError(f"the DARE (5.27) has no stabilizing solution: {exc}") from None
    K = np.linalg.solve(C @ P @ C.T + R, C @ P).T
    rho = _checks.spectral_radius((np.eye(A.shape[0]) - K @ C) @ A)
    if not np.all(np.isfinite(P)) or rho >= 1 - 1e-10:
        raise NoStabilizingSolutionError(
            f"the DARE (5.27) has no stabilizing solution (closed-loop spectral radius {rho:.6g}); "
            "is every mode on the unit circle driven by process noise?")
    return P


def _riccati_iteration(A, C, GQG, R, tol=1e-13, max_iter=100_000):
    """Fixed point of the prior-covariance recursion, for a singular (semidefinite) ``R``.

    The Schur-based DARE solver needs ``R`` nonsingular; a measurement without noise in some
    direction is still a valid Kalman problem as long as ``C P C' + R`` stays positive definite.
    """
    nx = A.shape[0]
    P = np.eye(nx) * max(1.0, float(np.trace(GQG)))
    for _ in range(max_iter):
        try:
            K, S = filter_form_gain(P, C, R)
        except ValueError:
            raise NoStabilizingSolutionError(
                "with this semidefinite R the innovation covariance C P C' + R becomes singular: "
                "the DARE (5.27) has no usable solution") from None
        P_new = A @ (P - K @ S @ K.T) @ A.T + GQG
        P_new = _checks.symmetrize(P_new)
        if np.max(np.abs(P_new - P)) <= tol * max(1.0, np.max(np.abs(P_new))):
            return P_new
        P = P_new
    raise NoStabilizingSolutionError(f"the Riccati recursion did not converge in {max_iter} steps (singular R)")


def _singular_dare(A, C, GQG, R):
    """The DARE with a singular ``R``: the QZ-based solver first, the Riccati iteration when it fails.

    scipy's ``solve_discrete_are`` works on the extended symplectic pencil, which does not
    invert ``R``, and is some hundred times faster than iterating the recursion near a pole
    of modulus close to one. Its answer is accepted only when it is a finite, positive
    semidefinite, stabilizing solution with ``C P C' + R`` positive definite and a small
    residual; otherwise the fixed point of the recursion (:func:`_riccati_iteration`) is used.
    """
    try:
        P = _checks.symmetrize(sla.solve_discrete_are(A.T, C.T, GQG, R))
    except (np.linalg.LinAlgError, ValueError):
        return _riccati_iteration(A, C, GQG, R)
    scale = max(1.0, float(np.max(np.abs(P)))) if np.all(np.isfinite(P)) else np.inf
    if np.isfinite(scale) and np.linalg.eigvalsh(P)[0] >= -1e-10 * scale:
        S = C @ P @ C.T + R
        if np.linalg.eigvalsh(S)[0] > 1e-12 * max(1.0, float(np.max(np.abs(S)))):
            K = np.linalg.solve(S, C @ P).T
            residual = A @ (P - K @ S @ K.T) @ A.T + GQG - P
            if (np.max(np.abs(residual)) <= 1e-10 * scale
                    and _checks.spectral_radius((np.eye(A.shape[0]) - K @ C) @ A) < 1 - 1e-10):
                return P
    return _riccati_iteration(A, C, GQG, R)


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
