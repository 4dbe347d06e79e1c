"""The OE fit of the direct filter (thesis Section 6.3): output-error least squares of the reference equation.

**OE** (output error, :math:`H = I`, Eq. 6.36): the error of the reference equation (6.18)
(:mod:`~ddfilter_lite.direct.structure`) is :math:`z_k - \\hat z_k(\\theta)` with :math:`\\hat z`
produced by the filter's own recursion. A nonlinear least-squares problem
(:class:`OEProblem`), solved by Levenberg-Marquardt (:mod:`ddfilter_lite.direct.levenberg`)
with the exact Jacobian from the sensitivity recursion

.. math::

    \\frac{\\partial\\hat z_k}{\\partial\\theta_{ac}} = A^{[1]}\\frac{\\partial\\hat z_{k-1}}{\\partial\\theta_{ac}}
    + e_a\\,\\Phi_{k,c},

both recursions run in one compiled loop over time (:func:`oe_evaluate`; :func:`oe_residuals`
and :func:`oe_jacobian` evaluate them with ``lfilter`` and are the reference). The filter
starts from the measured first sample, :math:`\\hat z_{0|0} = z_0` (fixed, not estimated),
and is fitted on ``k = 1..N-1``. The start is data-only (:func:`oe_start`: the best of ARX,
:mod:`~ddfilter_lite.direct.arx`, and a few pseudo-linear-regression iterations), and the fit
is declared converged only when its first-order optimality (the relative offset) is below a
stated tolerance. With ``stable=True`` the problem carries the stability barrier of
:mod:`~ddfilter_lite.direct.barrier`. :func:`fit_oe` is the driver: it checks its arguments,
builds the problem and solves it from the data-only starts. Every fit reports whether the
barrier was active, whether the returned filter is stable, whether it converged and the
optimality it reached.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numba import njit

from ddfilter_lite import _checks
from ddfilter_lite.direct.arx import fit_arx
from ddfilter_lite.direct.barrier import BARRIER_WIDTH, RHO_MAX, _barrier_kernel, lyapunov_radius
from ddfilter_lite.direct.levenberg import OPTIMALITY_TOL, levenberg_marquardt
from ddfilter_lite.direct.structure import DirectFit, check_data, regressor_inputs
from ddfilter_lite.foundations.kalman import SteadyStateFilter
from ddfilter_lite.foundations.recursion import (
    MAX_POLYNOMIAL_ORDER,
    state_recursion_lfilter,
    transfer_coefficients,
)

__all__ = ["ConvergenceError", "OEProblem", "fit_oe", "oe_start", "oe_evaluate", "oe_residuals", "oe_jacobian",
           "PLR_ITERATIONS", "MAX_STARTS"]

#: Pseudo-linear-regression iterations tried by :func:`oe_start`.
PLR_ITERATIONS = 4
#: Data-only starts :func:`fit_oe` tries, best first, until one converges.
MAX_STARTS = 3


class ConvergenceError(RuntimeError):
    """The direct-filter optimization did not converge.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial, steady_state_kalman
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 2.0, np.random.default_rng(0))
    >>> from ddfilter_lite.direct import fit_oe
    >>> try:
    ...     fit_oe(data, max_nfev=1)
    ... except ConvergenceError as exc:
    ...     print(type(exc).__name__, isinstance(exc, RuntimeError))
    ConvergenceError True
    """


def _predict(theta, data):
    """OE estimates :math:`\\hat z_k`, ``k = 1..N-1``, from :math:`\\hat z_0 = z_0`; and the regressor :math:`\\Phi`."""
    nx = data.nx
    A1, Bw = theta[:, :nx], theta[:, nx:]
    ext = regressor_inputs(data)
    v = ext @ Bw.T
    v[0] += A1 @ data.z[0]
    zhat = state_recursion_lfilter(A1, v)
    phi = np.hstack([np.vstack([data.z[:1], zhat[:-1]]), ext])
    return zhat, phi


def oe_residuals(theta, data):
    """OE residuals :math:`z_k - \\hat z_k(\\theta)`, ``k = 1..N-1``, shape (N - 1, nx).

    Examples
    --------
    A filter that copies its output (``A1 = 0``, ``By0 = 1``) leaves no residual when ``z = y``:

    >>> import numpy as np
    >>> from ddfilter_lite.standard import IdentificationData
    >>> y = np.random.default_rng(0).normal(size=(10, 1))
    >>> print(np.abs(oe_residuals([[0.0, 1.0]], IdentificationData(y, y))).max())
    0.0
    """
    zhat, _ = _predict(np.asarray(theta, dtype=float), data)
    return data.z[1:] - zhat


def oe_jacobian(theta, data):
    """Exact Jacobian of the flattened OE residuals with respect to ``theta`` (row-major), by sensitivities.

    Returns
    -------
    ndarray, shape ((N - 1) nx, nx (nx + ny + nu))

    Examples
    --------
    The Jacobian agrees with central finite differences:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial, steady_state_kalman
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 2.0, np.random.default_rng(0))
    >>> theta, h = np.array([[0.4, 0.5]]), 1e-6
    >>> J = oe_jacobian(theta, data)
    >>> fd = (oe_residuals(theta + [[h, 0]], data) - oe_residuals(theta - [[h, 0]], data)).ravel() / (2 * h)
    >>> J.shape, bool(np.allclose(J[:, 0], fd, rtol=1e-5, atol=1e-7))
    ((4999, 2), True)
    """
    from scipy.signal import lfilter

    theta = np.asarray(theta, dtype=float)
    nx, nphi = theta.shape
    A1 = theta[:, :nx]
    _, phi = _predict(theta, data)
    n = phi.shape[0]
    J = np.empty((n, nx, nx, nphi))
    if nx <= MAX_POLYNOMIAL_ORDER:
        C, den = transfer_coefficients(A1)  # one common denominator det(I - A1 q^-1) for all sensitivities
        for i in range(nx):
            for a in range(nx):
                J[:, i, a, :] = -lfilter(C[:, i, a], den, phi, axis=0)
    else:
        for a in range(nx):
            for c in range(nphi):
                forcing = np.zeros((n, nx))
                forcing[:, a] = phi[:, c]
                J[:, :, a, c] = -state_recursion_lfilter(A1, forcing)  # d(z - zhat) / d theta_ac
    return J.reshape(n * nx, nx * nphi)


@njit(cache=True, nogil=True)
def _oe_kernel(theta, z, w, want_jac, want_hess, extra=0):  # pragma: no cover - compiled; tested against oe_jacobian
    """Residuals, sensitivities and the second-order term of the OE recursion in one pass (compiled).

    ``zhat_k = A1 zhat_(k-1) + Bw w_k`` for ``k = 1..N-1`` from ``zhat_0 = z_0``. The
    sensitivity ``S_k[:, j] = d zhat_k / d theta_j``, ``j = a nphi + c``, obeys
    ``S_k = A1 S_(k-1) + e_a Phi_(k,c)``; the second sensitivity ``T_k[:, j, l]`` obeys
    ``T_k = A1 T_(k-1) + e_b S_(k-1)[d, j] [d < nx] + e_a S_(k-1)[c, l] [c < nx]`` for
    ``l = b nphi + d``. Returns ``r = z - zhat`` flattened (row ``k nx + i``), ``J = -S`` of shape
    ``(r.size, p)``, ``S2 = -sum_k r_k' T_k`` and ``max |r|`` (``inf`` when some ``r`` is not finite);
    ``r`` and ``J`` carry ``extra`` more rows, zero, for the caller to fill (the barrier of :func:`fit_oe`).
    """
    nx, nphi = theta.shape
    n = w.shape[0]
    nw = w.shape[1]
    p = nx * nphi
    r = np.zeros(n * nx + extra)
    J = np.zeros((n * nx + extra, p)) if want_jac else np.zeros((0, p))
    amax = 0.0
    S2 = np.zeros((p, p))
    prev = z[0].copy()
    phi = np.empty(nphi)
    S = np.zeros((nx, p))
    S_new = np.zeros((nx, p))
    T = np.zeros((nx, p, p)) if want_hess else np.zeros((0, p, p))
    T_new = np.zeros((nx, p, p)) if want_hess else np.zeros((0, p, p))
    for k in range(n):
        for c in range(nx):
            phi[c] = prev[c]
        for c in range(nw):
            phi[nx + c] = w[k, c]
        for i in range(nx):
            acc = 0.0
            for c in range(nphi):
                acc += theta[i, c] * phi[c]
            prev[i] = acc
            ri = z[k + 1, i] - acc
            r[k * nx + i] = ri
            if not abs(ri) <= amax:  # also true for NaN
                amax = abs(ri) if np.isfinite(ri) else np.inf
        if want_hess:  # uses S = S_(k-1) before it is updated
            for i in range(nx):
                for j in range(p):
                    for m in range(p):
                        acc = 0.0
                        for q in range(nx):
                            acc += theta[i, q] * T[q, j, m]
                        T_new[i, j, m] = acc
            for j in range(p):
                a, c = j // nphi, j % nphi
                if c < nx:
                    for m in range(p):
                        T_new[a, j, m] += S[c, m]
                        T_new[a, m, j] += S[c, m]
            for i in range(nx):
                ri = r[k * nx + i]
                for j in range(p):
                    for m in range(p):
                        T[i, j, m] = T_new[i, j, m]
                        S2[j, m] -= ri * T_new[i, j, m]
        if want_jac:
            for i in range(nx):
                for j in range(p):
                    acc = 0.0
                    for m in range(nx):
                        acc += theta[i, m] * S[m, j]
                    S_new[i, j] = acc
                for c in range(nphi):
                    S_new[i, i * nphi + c] += phi[c]
            for i in range(nx):
                for j in range(p):
                    S[i, j] = S_new[i, j]
                    J[k * nx + i, j] = -S_new[i, j]
    return r, J, S2, amax


@njit(cache=True, nogil=True)
def _oe_second_order(theta, r, J):  # pragma: no cover - compiled; tested against the T recursion of _oe_kernel
    """The second-order term ``S2 = -sum_k r_k' T_k`` of :func:`_oe_kernel` by the adjoint recursion.

    ``r`` and ``J`` as :func:`_oe_kernel` returns them (flattened rows ``k nx + i``; rows past
    ``N - 1`` samples, the barrier's, are ignored).

    ``T_k = A1 T_(k-1) + F_k`` gives ``sum_k r_k' T_k = sum_k lam_k' F_k`` with the adjoint
    ``lam_k = r_k + A1' lam_(k+1)`` (backward from ``lam_(N-2) = r_(N-2)``). ``F_k[:, j, l]`` is
    ``e_a S_(k-1)[c, l] [c < nx]`` plus its transpose in ``(j, l)`` (``j = a nphi + c``), so
    ``S2 = -(G + G')`` with ``G[j, l] = sum_k lam_(k, a) S_(k-1)[c, l]``, ``S_(k-1) = -J_(k-1)``:
    ``O(N nx p^2)`` operations instead of the ``O(N nx^2 p^2)`` of the forward recursion of ``T``.
    """
    nx, nphi = theta.shape
    n = min(r.shape[0], J.shape[0]) // nx
    p = nx * nphi
    lam = np.empty((n, nx))
    nxt = np.zeros(nx)
    for k in range(n - 1, -1, -1):
        for i in range(nx):
            acc = r[k * nx + i]
            for q in range(nx):
                acc += theta[q, i] * nxt[q]
            lam[k, i] = acc
        for i in range(nx):
            nxt[i] = lam[k, i]
    G = np.zeros((p, p))
    for k in range(1, n):
        for a in range(nx):
            la = lam[k, a]
            for c in range(nx):
                j = a * nphi + c
                for m in range(p):
                    G[j, m] -= la * J[(k - 1) * nx + c, m]
    S2 = np.empty((p, p))
    for j in range(p):
        for m in range(p):
            S2[j, m] = -(G[j, m] + G[m, j])
    return S2


def oe_evaluate(theta, data, jacobian=True, hessian=False):
    """OE residuals and, optionally, their exact Jacobian and second-order term in one compiled pass.

    The same residuals and Jacobian as :func:`oe_residuals` and :func:`oe_jacobian` (which
    evaluate the recursions with ``lfilter`` and are kept as the reference), computed by a
    numba kernel that runs the filter recursion and its sensitivity recursions (module
    docstring) in one loop over time. With ``hessian`` it also returns
    :math:`S_2 = \\sum_k \\sum_i r_{k,i}\\nabla^2 r_{k,i}`, so that :math:`J^\\top J + S_2` is the exact
    Hessian of half the cost, from the second-order sensitivity recursion.

    Returns
    -------
    r : ndarray, shape (N - 1, nx)
    J : ndarray, shape ((N - 1) nx, nx (nx + ny + nu)), or None when ``jacobian`` is False
    S2 : ndarray, shape (nx (nx + ny + nu),) * 2; only when ``hessian`` is True

    Examples
    --------
    The compiled pass agrees with the ``lfilter`` reference:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial, steady_state_kalman
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 2.0, np.random.default_rng(0))
    >>> theta = np.array([[0.4, 0.5]])
    >>> r, J = oe_evaluate(theta, data)
    >>> bool(np.allclose(r, oe_residuals(theta, data))), bool(np.allclose(J, oe_jacobian(theta, data)))
    (True, True)
    """
    theta = np.ascontiguousarray(theta, dtype=float)
    hessian = bool(hessian)
    jacobian = bool(jacobian) or hessian
    r, J, _, _ = _oe_kernel(theta, data.z, regressor_inputs(data), jacobian, False, 0)   # as OEProblem calls it
    S2 = _oe_second_order(theta, r, J) if hessian else None
    r = r.reshape(data.n - 1, theta.shape[0])
    J = J if jacobian else None
    return (r, J, S2) if hessian else (r, J)


def oe_start(data, iterations=PLR_ITERATIONS):
    """A data-only starting point for :func:`fit_oe`: the best of ARX and pseudo-linear-regression iterates.

    Starting from ARX, each iteration regresses :math:`z_k` on
    :math:`\\Phi_k(\\theta) = [\\hat z_{k-1}(\\theta);\\ y_k;\\ u_{k-1}]`, the regressor built with the
    filter's own estimate instead of the measured :math:`z_{k-1}`; a fixed point of the
    iteration makes the OE residual orthogonal to its regressor, which removes the bias of
    ARX (the noise of :math:`z_{k-1}` is no longer in the regressor). Each candidate's
    ``A1`` is scaled into the disc :math:`\\rho \\le` ``rho_max - 1.5 barrier_width`` if needed;
    the candidate with the lowest OE cost is returned. Uses the data only.

    Returns
    -------
    ndarray, shape (nx, nx + ny + nu)

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial, steady_state_kalman
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 2.0, np.random.default_rng(0))
    >>> theta0 = oe_start(data)
    >>> theta0.shape, bool(np.max(np.abs(theta0[:, :1])) < 1)
    ((1, 2), True)
    """
    return _start_candidates(data, iterations)[0]


def _start_candidates(data, iterations=PLR_ITERATIONS):
    """ARX and the pseudo-linear-regression iterates (see :func:`oe_start`), by increasing OE cost."""
    nx = data.nx
    ext = regressor_inputs(data)
    theta = fit_arx(data).theta.copy()
    found = []
    for it in range(int(iterations) + 1):
        theta = _into_disc(theta, nx, RHO_MAX - 1.5 * BARRIER_WIDTH)
        r, _ = oe_evaluate(theta, data, jacobian=False)
        cost = float(np.sum(r**2)) if np.all(np.isfinite(r)) else np.inf
        if np.isfinite(cost):
            found.append((cost, it, theta.copy()))
        if it == int(iterations) or not np.isfinite(cost):
            break
        zhat = data.z[1:] - r
        phi = np.hstack([np.vstack([data.z[:1], zhat[:-1]]), ext])
        sol, *_ = np.linalg.lstsq(phi, data.z[1:], rcond=None)
        theta = sol.T
    found.sort(key=lambda c: (c[0], c[1]))
    return [c[2] for c in found]


def _into_disc(theta, nx, rho_target):
    rho = _checks.spectral_radius(theta[:, :nx])
    if rho > rho_target:
        theta = theta.copy()
        theta[:, :nx] *= rho_target / rho
    return theta


def _check_barrier(rho_max, barrier_width):
    if not 0 < rho_max < 1:
        raise ValueError(f"rho_max must be in (0, 1); got {rho_max}")
    if not 0 < barrier_width < rho_max:
        raise ValueError(f"barrier_width must be in (0, rho_max); got {barrier_width}")


class OEProblem:
    """The OE least-squares problem of one identification set (Eqs. 6.7, 6.36), with the barrier when ``stable``.

    The residuals are :math:`z_k - \\hat z_k(\\theta)`, ``k = 1..N-1``, and, with ``stable``, one
    more: the barrier of :mod:`~ddfilter_lite.direct.barrier`, of weight :math:`\\mu` equal to the
    data cost at ``start`` (comparable to the data cost inside the band). A trial parameter whose
    ``A1`` reaches ``rho_max`` (with ``stable``) or whose residuals exceed :math:`10^6` times the
    RMS of ``z`` is infeasible: every residual is ``inf``, and the solver rejects the step.

    Parameters
    ----------
    data : IdentificationData
    start : array_like, shape (nx, nx + ny + nu)
        The parameter that sets the barrier's weight (:func:`fit_oe`: its first start).
    stable, rho_max, barrier_width, newton
        As :func:`fit_oe`.

    Examples
    --------
    One Levenberg-Marquardt solve from the data-only start, then the fit it gives:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 2.0, np.random.default_rng(0))
    >>> problem = OEProblem(data, oe_start(data))
    >>> r = problem.residuals(oe_start(data).ravel(), jac=False)
    >>> r.shape, float(r[-1])                    # 4999 data residuals and the barrier's (zero: far inside)
    ((5000,), 0.0)
    >>> fit = problem.fit(problem.solve(oe_start(data)))
    >>> print(fit.converged, np.round(fit.theta, 2))
    True [[0.36 0.61]]
    """

    def __init__(self, data, start, stable=True, rho_max=RHO_MAX, barrier_width=BARRIER_WIDTH, newton=False):
        self.nphi = check_data(data)
        _check_barrier(rho_max, barrier_width)
        self.data, self.stable, self.newton = data, bool(stable), bool(newton)
        self.nx = data.nx
        start = np.asarray(start, dtype=float)
        if start.shape != (self.nx, self.nphi):
            raise ValueError(f"start must have shape ({self.nx}, {self.nphi}) = (nx, nx + ny + nu); got {start.shape}")
        self.rho_max, self.rho_safe = rho_max, rho_max - barrier_width
        scale = max(float(np.sqrt(np.mean(data.z**2))), 1e-12)
        self.big = 1e6 * scale
        r0, _ = oe_evaluate(start, data, jacobian=False)
        self.mu = float(np.sum(r0**2))  # barrier weight: comparable to the data cost inside the band
        self.n_res = (data.n - 1) * self.nx
        self.z, self.w = data.z, regressor_inputs(data)

    def _infeasible(self, jac):
        r = np.full(self.n_res + self.stable, np.inf)  # an infeasible trial step: rejected
        return (r, np.zeros((r.size, self.nx * self.nphi))) if jac else r

    def residuals(self, vec, jac):
        """The residuals at the flattened parameter ``vec``; with ``jac`` also their Jacobian.

        The interface of :func:`~ddfilter_lite.direct.levenberg.levenberg_marquardt`: returns
        ``r``, or ``(r, J)``, or ``(r, J, S2)`` with the second-order term where the barrier acts
        (or everywhere with ``newton``): there the Gauss-Newton model, which ignores the curvature
        of the barrier and of the large data residuals, crawled along the band.
        """
        nx, stable = self.nx, self.stable
        theta = vec.reshape(nx, self.nphi)
        hb = None
        if stable:  # the barrier first: past rho_max the recursion need not be run
            b, db, hb, has_hess = _barrier_kernel(theta, nx, self.mu, self.rho_safe, self.rho_max, jac, jac)
            if not np.isfinite(b):
                return self._infeasible(jac)
            hb = hb if has_hess else None
        r, J, _, amax = _oe_kernel(theta, self.z, self.w, jac, False, int(stable))
        if not amax < self.big:
            return self._infeasible(jac)
        if stable:  # the kernel left the last row for the barrier
            r[-1] = b
            if jac:
                J[-1] = db
        if not jac:
            return r
        if not (self.newton or hb is not None):
            return r, J
        S2 = _oe_second_order(theta, r, J)
        return r, J, (S2 if hb is None else S2 + hb)

    def solve(self, start, gtol=OPTIMALITY_TOL, max_nfev=2000):
        """Levenberg-Marquardt from ``start`` (normal equations; the SVD when they lose precision): an ``LMResult``."""
        fun = self.residuals
        sol = levenberg_marquardt(fun, np.asarray(start, dtype=float).ravel(), gtol=gtol, max_nfev=max_nfev, normal_equations=True)
        if sol.status == "stalled" and sol.nfev < max_nfev:  # the normal equations lost precision: use the SVD
            nfev = sol.nfev
            sol = levenberg_marquardt(fun, sol.x, gtol=gtol, max_nfev=max_nfev - nfev)
            sol = replace(sol, nfev=sol.nfev + nfev)
        return sol

    def fit(self, sol):
        """The :class:`~ddfilter_lite.direct.structure.DirectFit` of a solution of this problem."""
        data, nx, stable, rho_max = self.data, self.nx, self.stable, self.rho_max
        theta = sol.x.reshape(nx, self.nphi)
        rho = _checks.spectral_radius(theta[:, :nx])
        constrained = bool(stable and lyapunov_radius(theta[:, :nx], rho_max) > self.rho_safe)
        res = sol.residuals[: (data.n - 1) * nx].reshape(data.n - 1, nx)
        flt = SteadyStateFilter.from_theta(theta, data.ny, data.nu)
        message = sol.message + (f" (stability barrier active: rho(A1) = {rho:.4f}, Lyapunov radius "
                                 f"{lyapunov_radius(theta[:, :nx], rho_max):.4f})" if constrained else "")
        gradient = 2 * np.max(np.abs(sol.gradient)) / (data.n - 1)
        return DirectFit(flt, "OE", float(np.mean(np.sum(res**2, axis=1))), res, flt.is_stable(), constrained,
                         int(sol.nfev), message, converged=sol.converged, optimality=sol.optimality,
                         gradient_norm=float(gradient))


def _starts(data, init, stable, rho_max, barrier_width):
    """The starts of :func:`fit_oe`: the data-only candidates, or ``init`` checked."""
    nx, nphi = data.nx, data.nx + data.ny + data.nu
    if init is None:
        return [_into_disc(t, nx, rho_max - 1.5 * barrier_width) for t in _start_candidates(data)]
    theta0 = np.asarray(init, dtype=float)
    if theta0.shape != (nx, nphi):
        raise ValueError(f"init must have shape ({nx}, {nphi}) = (nx, nx + ny + nu); got {theta0.shape}")
    rho0 = _checks.spectral_radius(theta0[:, :nx])
    if rho0 >= 1:
        raise ValueError(f"the starting point is unstable: its A1 has spectral radius {rho0:.4g} >= 1")
    if stable and rho0 >= rho_max:
        raise ValueError(f"the starting point lies outside the stability barrier: rho(A1) = {rho0:.4g} >= "
                         f"rho_max = {rho_max}")
    return [theta0]


def fit_oe(data, stable=True, rho_max=RHO_MAX, barrier_width=BARRIER_WIDTH, init=None, max_nfev=2000,
           raise_on_failure=True, gtol=OPTIMALITY_TOL, newton=False):
    """OE estimate of the direct filter by nonlinear least squares (Eqs. 6.7, 6.36).

    Parameters
    ----------
    data : IdentificationData
    stable : bool, default True
        Keep :math:`\\rho(A^{[1]}) <` ``rho_max`` with a barrier on the Lyapunov radius (see
        :mod:`~ddfilter_lite.direct.barrier`). ``False`` returns the unconstrained optimum, stable or
        not (flagged in :attr:`~ddfilter_lite.direct.structure.DirectFit.stable`).
    rho_max : float, default :data:`~ddfilter_lite.direct.barrier.RHO_MAX` (0.9995)
    barrier_width : float, default :data:`~ddfilter_lite.direct.barrier.BARRIER_WIDTH` (0.004)
        The barrier acts for :math:`\\rho_L` (:func:`~ddfilter_lite.direct.barrier.lyapunov_radius`)
        in ``(rho_max - barrier_width, rho_max)``; below, the fit is the plain OE least-squares fit.
    init : array_like, shape (nx, nx + ny + nu), optional
        Starting parameter; must give a stable ``A1``. Default: the data-only candidates of
        :func:`oe_start` (ARX and its pseudo-linear-regression iterates), the one of lowest OE
        cost first; when a fit from it does not converge, the next ones are tried (at most
        :data:`MAX_STARTS`), and the converged fit of lowest cost is returned.
    max_nfev : int, default 2000
        Cap on residual evaluations per start (:attr:`~ddfilter_lite.direct.structure.DirectFit.n_iterations`
        counts all). The median aerospace fit
        needs about 30, the slowest of 1000 about 200.
    raise_on_failure : bool, default True
        Raise :class:`ConvergenceError` when the fit does not converge (relative offset above
        ``gtol``); with ``False`` the fit is returned with ``converged = False`` and its message.
    gtol : float, default :data:`~ddfilter_lite.direct.levenberg.OPTIMALITY_TOL` (1e-5)
        Tolerance on the relative offset (first-order optimality, see
        :mod:`ddfilter_lite.direct.levenberg`).
    newton : bool, default False
        Use the exact Hessian (second-order sensitivities) in the damped step everywhere; ``False``
        uses it only where the stability barrier acts (there the Gauss-Newton model, which ignores
        the curvature of the barrier and of the large data residuals, crawled along the band:
        7 of 1000 aerospace fits stopped at the cap), and the Gauss-Newton step elsewhere.

    Returns
    -------
    DirectFit

    Examples
    --------
    With enough data the OE fit approaches the Kalman filter's :math:`\\theta_0` (6.21):

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial, steady_state_kalman
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 2.0, np.random.default_rng(0))
    >>> fit = fit_oe(data)
    >>> fit.converged, fit.stable, fit.constrained, fit.optimality <= 1e-5
    (True, True, False, True)
    >>> print(np.round(fit.theta, 2), np.round(steady_state_kalman(model).filter.theta, 2))
    [[0.36 0.61]] [[0.36 0.6 ]]
    """
    check_data(data)
    _check_barrier(rho_max, barrier_width)
    starts = _starts(data, init, stable, rho_max, barrier_width)
    problem = OEProblem(data, starts[0], stable, rho_max, barrier_width, newton)
    # the best start first; the next data-only starts only if it does not converge (at most MAX_STARTS)
    tried, used = [], 0
    for start in starts[:MAX_STARTS]:
        tried.append(problem.solve(start, gtol, max_nfev))
        used += tried[-1].nfev
        if tried[-1].converged:
            break
    sol = replace(min(tried, key=lambda t: (not t.converged, t.cost)), nfev=used)
    if not sol.converged and raise_on_failure:
        raise ConvergenceError(f"the OE fit did not converge after {sol.nfev} evaluations: {sol.message}")
    return problem.fit(sol)
