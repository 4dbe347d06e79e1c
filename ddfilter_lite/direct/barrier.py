"""The stability barrier of the OE fit (thesis Section 6.3): the Lyapunov radius of ``A1`` and its barrier.

With few samples the unconstrained OE optimum (:mod:`~ddfilter_lite.direct.oe`) can sit on
or past the unit circle. With ``stable=True`` (the default of
:func:`~ddfilter_lite.direct.oe.fit_oe`, and what Chapter 7 uses) the least-squares problem
carries one extra residual, a barrier

.. math::

    b &= \\sqrt{\\mu}\\,\\frac{t^2}{\\sqrt{1 - t}},\\\\
    t &= \\frac{(\\rho_L(A^{[1]}) - \\rho_s)_+}{\\rho_{max} - \\rho_s},\\\\
    \\rho_s &= \\rho_{max} - w,

on the *Lyapunov radius* :math:`\\rho_L` (:func:`lyapunov_radius`), which is zero while
:math:`\\rho_L \\le \\rho_s` and grows without bound as :math:`\\rho(A^{[1]}) \\to \\rho_{max}`; trial
steps past :math:`\\rho_{max}` are rejected. :math:`\\rho_L` equals :math:`|a|` for a scalar and
is a smooth function of :math:`A^{[1]}` on the whole stable set. A barrier on the spectral
radius itself is not: it has cusps where two eigenvalues meet and turn into a complex
pair, and the fits that ended there could not pass a first-order optimality test (the
measured reason for replacing it). This plays the role of the constraints the thesis
imposed with MATLAB's ``fmincon``. The barrier's residual, its Jacobian row and its
curvature come from one compiled call (``_barrier_kernel``), with the exact gradient and
Hessian of the Lyapunov radius.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ddfilter_lite import _checks

__all__ = ["lyapunov_radius", "RHO_MAX", "BARRIER_WIDTH"]

#: Default bound on the spectral radius of an OE filter's ``A1`` (:func:`~ddfilter_lite.direct.oe.fit_oe`).
RHO_MAX = 0.9995
#: Default width of the zone below :data:`RHO_MAX` where the stability barrier acts.
BARRIER_WIDTH = 0.004


def lyapunov_radius(A, rho_max=RHO_MAX):
    """The Lyapunov radius of ``A`` relative to ``rho_max``, a smooth stand-in for the spectral radius.

    With :math:`M = A/\\rho_{max}` and :math:`P = \\sum_{k\\ge 0} M^k M^{\\top k}` (the solution of
    :math:`P = M P M^\\top + I`, finite exactly when :math:`\\rho(A) < \\rho_{max}`),

    .. math::

        \\rho_L(A) = \\rho_{max}\\sqrt{1 - n/\\mathrm{tr}\\,P}.

    For a scalar :math:`\\rho_L = |a|`; in general :math:`\\rho_L \\to \\rho_{max}` as
    :math:`\\rho(A) \\to \\rho_{max}`, and :math:`\\rho_L` is a rational (smooth) function of the entries
    of ``A`` on the whole stable set, where the spectral radius is not (it has cusps where two
    eigenvalues meet). Returns ``inf`` when :math:`\\rho(A) \\ge \\rho_{max}`. Its gradient and
    Hessian, which the barrier uses, are computed in closed form by the compiled kernels of this module.

    Examples
    --------
    For a scalar the Lyapunov radius is :math:`|a|`; at or past ``rho_max`` it is infinite:

    >>> round(lyapunov_radius([[-0.7]]), 10), lyapunov_radius([[1.2]]), lyapunov_radius(np.diag([RHO_MAX, 0.0]))
    (0.7, inf, inf)
    >>> import numpy as np
    >>> A = np.array([[0.5, 1.0], [0.0, 0.5]])
    >>> bool(max(abs(np.linalg.eigvals(A))) <= lyapunov_radius(A) < 1)
    True
    """
    A = np.ascontiguousarray(A, dtype=float)
    # at rho(A) = rho_max exactly the Lyapunov equation is singular (its solve raises): infinite, as past it
    if A.size and _checks.spectral_radius(A) >= rho_max:
        return np.inf
    value, _ = _lyapunov_kernel(A, float(rho_max), False)
    return value


@njit(cache=True, nogil=True)
def _lyapunov_kernel(A, rho_max, want_grad):  # pragma: no cover - compiled; tested by finite differences
    """The Lyapunov radius of ``A`` (:func:`lyapunov_radius`) and, with ``want_grad``, its gradient.

    :math:`\\partial\\rho_L/\\partial A = \\rho_{max}\\,(n/\\mathrm{tr}P^2)\\,X M P / (\\rho_{max}\\sqrt{1 - n/\\mathrm{tr}P})`
    with :math:`X = M^\\top X M + I`; zero when not asked for, or when the radius is zero or infinite.
    """
    n = A.shape[0]
    M = A / rho_max
    K = np.eye(n * n) - np.kron(M, M)
    grad = np.zeros((n, n))
    rhs = np.eye(n).copy().reshape(n * n)
    P = np.linalg.solve(K, rhs).reshape(n, n)
    P = 0.5 * (P + P.T)
    if not np.all(np.isfinite(P)) or np.min(np.linalg.eigvalsh(P)) <= 0:  # Lyapunov: P > 0 iff rho(M) < 1
        return np.inf, grad
    tau = np.trace(P)
    if tau <= n:
        return 0.0, grad
    value = rho_max * np.sqrt(1 - n / tau)
    if want_grad:
        X = np.linalg.solve(K.T.copy(), rhs).reshape(n, n)
        dvalue_dtau = rho_max * (n / tau**2) / (2 * np.sqrt(1 - n / tau))
        grad = dvalue_dtau * 2 * (X @ M @ P) / rho_max
    return value, grad


@njit(cache=True, nogil=True)
def _barrier_kernel(theta, nx, mu, rho_safe, rho_max, want_grad, want_hess):  # pragma: no cover - compiled
    """The stability barrier of :func:`~ddfilter_lite.direct.oe.fit_oe`: its residual ``b``, Jacobian row and ``b Hess(b)``, in one call.

    ``b = sqrt(mu) t^2 / sqrt(1 - t)``, ``t = (rho_L - rho_safe)_+ / width`` with ``rho_L`` the
    Lyapunov radius (:func:`lyapunov_radius`) of :math:`A^{[1]}` (the first ``nx`` columns of
    ``theta``): zero below the band, infinite at ``rho_max``, smooth (C^1 with its square C^3)
    on the whole stable set. Returns ``(b, row, hb, has_hess)``: ``row`` (length ``nx nphi``) is zero unless
    ``want_grad``; ``hb`` (``nx nphi`` square) holds the second-order term only when
    ``has_hess`` (``want_hess`` and ``b > 0``). The Hessian of the Lyapunov radius comes from
    ``_lyapunov_hessian_kernel``; tested by finite differences.
    """
    nphi = theta.shape[1]
    p = nx * nphi
    row = np.zeros(p)
    hb = np.zeros((p, p))
    A1 = np.ascontiguousarray(theta[:, :nx])
    rho_l, g = _lyapunov_kernel(A1, rho_max, want_grad)
    if not rho_l < rho_max:
        return np.inf, row, hb, False
    if rho_l <= rho_safe:
        return 0.0, row, hb, False
    width = rho_max - rho_safe
    t = (rho_l - rho_safe) / width
    b = np.sqrt(mu) * t**2 / np.sqrt(1 - t)
    if want_grad:
        coef = np.sqrt(mu) / width * (2 * t / np.sqrt(1 - t) + 0.5 * t**2 / (1 - t) ** 1.5)
        for i in range(nx):
            for j in range(nx):
                row[i * nphi + j] = coef * g[i, j]
    if not (want_hess and b > 0):
        return b, row, hb, False
    rho_h, gh, h = _lyapunov_hessian_kernel(A1, rho_max)
    t = (rho_h - rho_safe) / width
    c = np.sqrt(mu)
    d1 = c * (2 * t / np.sqrt(1 - t) + 0.5 * t**2 / (1 - t) ** 1.5) / width
    d2 = c * (2 / np.sqrt(1 - t) + 2 * t / (1 - t) ** 1.5 + 0.75 * t**2 / (1 - t) ** 2.5) / width**2
    gv = gh.reshape(-1)
    nn = nx * nx
    for a in range(nn):
        ia = (a // nx) * nphi + a % nx  # A1's entry a (row-major) in theta
        for e in range(nn):
            hb[ia, (e // nx) * nphi + e % nx] = b * (d2 * (gv[a] * gv[e]) + d1 * h[a, e])
    return b, row, hb, True


@njit(cache=True, nogil=True)
def _lyapunov_hessian_kernel(A, rho_max):  # pragma: no cover - compiled; tested by finite differences
    """Lyapunov radius, its gradient and its Hessian with respect to the entries of ``A`` (row-major).

    Differentiating :math:`\\tau = \\mathrm{tr}\\,P` twice: :math:`\\partial\\tau/\\partial M = G = 2XMP`
    (:func:`lyapunov_radius`), and in the direction :math:`F`,
    :math:`dG[F] = 2(dX\\,MP + XFP + XM\\,dP)` with :math:`dP = MdPM^\\top + FPM^\\top + MPF^\\top` and
    :math:`dX = M^\\top dX M + F^\\top XM + M^\\top XF`; then the chain rule through
    :math:`\\rho_L = \\rho_{max}\\sqrt{1 - n/\\tau}` and :math:`M = A/\\rho_{max}`. Only for a stable ``A`` (``A`` contiguous, float).
    """
    n = A.shape[0]
    nn = n * n
    M = A / rho_max
    Kinv = np.linalg.inv(np.eye(nn) - np.kron(M, M))
    eye = np.eye(n).reshape(nn)
    P = (Kinv @ eye).reshape(n, n)
    P = 0.5 * (P + P.T)
    X = (Kinv.T.copy() @ eye).reshape(n, n)
    X = 0.5 * (X + X.T)
    tau = np.trace(P)
    s = np.sqrt(1 - n / tau)
    MP = M @ P
    XM = X @ M
    G = 2 * X @ MP  # d tau / d M
    H = np.empty((nn, nn))
    PMt = MP.T.copy()
    KinvT = Kinv.T.copy()
    for f in range(nn):
        a, b = f // n, f % n  # F = e_a e_b'
        FPMt = np.zeros((n, n))
        FtXM = np.zeros((n, n))
        XF = np.zeros((n, n))
        FP = np.zeros((n, n))
        for j in range(n):
            FPMt[a, j] = PMt[b, j]  # (F P M')[a, j] = (P M')[b, j]
            FtXM[b, j] = XM[a, j]  # (F' X M)[b, j] = (X M)[a, j]
            XF[j, b] = X[j, a]  # (X F)[j, b] = X[j, a]
            FP[a, j] = P[b, j]
        dP = (Kinv @ (FPMt + FPMt.T).reshape(nn)).reshape(n, n)
        dX = (KinvT @ (FtXM + FtXM.T).reshape(nn)).reshape(n, n)
        H[f] = (2 * (dX @ MP + X @ FP + XM @ dP)).reshape(nn)
    h1 = rho_max * n / (2 * tau**2 * s)
    h2 = rho_max * n / 2 * (-2 / (tau**3 * s) - n / (2 * tau**4 * s**3))
    g = G.reshape(nn)
    return rho_max * s, h1 * G / rho_max, (h2 * np.outer(g, g) + h1 * H) / rho_max**2
