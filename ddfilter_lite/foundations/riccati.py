"""The Riccati equation of the Kalman filter: its gain and the stabilizing solution of the DARE.

The prior covariance of the time-varying filter (:mod:`~ddfilter_lite.foundations.kalman`)
obeys the Riccati difference equation

.. math::

    P_{k+1|k} &= A P_{k|k-1} A^\\top - A K_k S_k K_k^\\top A^\\top\\\\
    &\\quad {}+ G Q G^\\top,\\\\
    K_k &= P_{k|k-1} C^\\top S_k^{-1},\\\\
    S_k &= C P_{k|k-1} C^\\top + R,

with the filter-form gain :math:`K_k` (3.53) (:func:`filter_form_gain`). Its fixed point
:math:`P_\\infty` is the stabilizing solution of the discrete algebraic Riccati equation (DARE)
(5.27)/(6.17), which :func:`solve_filter_dare` computes for a nonsingular ``R`` (structure-
preserving doubling, compiled, with scipy's QZ solver as the fallback). A singular ``R`` (an
estimate on its bound) is solved on the symplectic pencil and, should that fail, by iterating the
recursion to its fixed point; :func:`~ddfilter_lite.foundations.kalman.steady_state_kalman`
chooses between the two and builds the steady-state filter (6.18) from the answer.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg as sla
from numba import njit

from ddfilter_lite import _checks
from ddfilter_lite.engine.compiling import kernel_array
from ddfilter_lite.foundations.models import check_covariance

__all__ = ["NoStabilizingSolutionError", "filter_form_gain", "solve_filter_dare"]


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

        P &= A P A^\\top\\\\
        &\\quad {}- A P C^\\top (C P C^\\top + R)^{-1} C P A^\\top\\\\
        &\\quad {}+ Q

    Solved by the structure-preserving doubling algorithm (Chu, Fan and Lin, 2005): with
    :math:`A_0 = A^\\top`, :math:`G_0 = C^\\top R^{-1} C`, :math:`H_0 = Q`,

    .. math::

        W_k &= I + G_k H_k,\\\\
        A_{k+1} &= A_k W_k^{-1} A_k,\\\\
        G_{k+1} &= G_k + A_k W_k^{-1} G_k A_k^\\top,\\\\
        H_{k+1} &= H_k + A_k^\\top H_k W_k^{-1} A_k,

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
    # writable copies where needed: one compiled version of the kernel (engine.compiling.kernel_array)
    P, steps, residual = _doubling_kernel(kernel_array(A), kernel_array(C), kernel_array(GQG), kernel_array(R),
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
