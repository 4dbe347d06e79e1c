"""The direct one-step solution (thesis Chapter 6): fit the filter itself to (y, u, z).

The model of the direct filter is the structure of the steady-state Kalman filter, the
reference equation (6.18) (Section 6.3, Eqs. 6.35-6.39):

.. math::

    \\hat z_{k|k} &= A^{[1]}\\hat z_{k-1|k-1}\\\\
    &\\quad {}+ B_y^{[0]} y_k + B_u^{[1]} u_{k-1}\\\\
    &= \\theta_{DF}\\,\\Phi_k,\\\\
    \\Phi_k &= [\\hat z_{k-1|k-1};\\ y_k;\\ u_{k-1}],

with :math:`\\theta_{DF} = [A^{[1]}, B_y^{[0]}, B_u^{[1]}] \\in \\mathbb{R}^{n_x\\times(n_x+n_y+n_u)}`
and one dynamics matrix :math:`A^{[1]}` shared by all outputs (the common denominator
:math:`\\det(I - A^{[1]}q^{-1})`). The parameter is found by minimizing the estimation error
(6.7) on the identification set, in one of two noise-model structures (6.35):

* **OE** (output error, :math:`H = I`, Eq. 6.36): the error is :math:`z_k - \\hat z_k(\\theta)`
  with :math:`\\hat z` produced by the filter's own recursion. A nonlinear least-squares
  problem, solved here by Levenberg-Marquardt (:mod:`ddfilter_lite.direct.levenberg`) with the
  exact Jacobian from the sensitivity recursion

  .. math::

      \\frac{\\partial\\hat z_k}{\\partial\\theta_{ac}} = A^{[1]}\\frac{\\partial\\hat z_{k-1}}{\\partial\\theta_{ac}}
      + e_a\\,\\Phi_{k,c},

  both recursions run in one compiled loop over time (:func:`oe_evaluate`; :func:`oe_residuals`
  and :func:`oe_jacobian` evaluate them with ``lfilter`` and are the reference). The filter
  starts from the measured first sample, :math:`\\hat z_{0|0} = z_0` (fixed, not estimated),
  and is fitted on ``k = 1..N-1``. The start is data-only (:func:`oe_start`: the best of ARX
  and a few pseudo-linear-regression iterations), and the fit is declared converged only
  when its first-order optimality (the relative offset) is below a stated tolerance.
* **ARX**: linear least squares of :math:`z_k` on :math:`[z_{k-1}; y_k; u_{k-1}]`, the measured
  :math:`z_{k-1}` standing in for the estimate. Its implied noise model :math:`H = 1/A(q)`
  and the noise in the regressor :math:`z_{k-1}` bias it.

With few samples the unconstrained OE optimum can sit on or past the unit circle. With
``stable=True`` (the default, and what Chapter 7 uses) the least-squares problem carries
one extra residual, a barrier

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
imposed with MATLAB's ``fmincon``. Every fit reports whether the barrier was active,
whether the returned filter is stable, whether it converged and the optimality it reached.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from ddfilter_lite import _checks
from ddfilter_lite.direct.levenberg import OPTIMALITY_TOL, levenberg_marquardt
from ddfilter_lite.foundations.kalman import SteadyStateFilter
from ddfilter_lite.foundations.recursion import (
    MAX_POLYNOMIAL_ORDER,
    state_recursion_lfilter,
    transfer_coefficients,
)
from ddfilter_lite.standard.identification import IdentificationData

__all__ = ["DirectFit", "ConvergenceError", "fit_arx", "fit_oe", "oe_start", "oe_evaluate", "oe_residuals",
           "oe_jacobian", "spectral_radius_gradient", "eigenvalue_moduli_gradient", "lyapunov_radius", "RHO_MAX", "BARRIER_WIDTH", "PLR_ITERATIONS",
           "MAX_STARTS"]

#: Default bound on the spectral radius of an OE filter's ``A1`` (:func:`fit_oe`).
RHO_MAX = 0.9995
#: Default width of the zone below :data:`RHO_MAX` where the stability barrier acts.
BARRIER_WIDTH = 0.004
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


@dataclass(frozen=True)
class DirectFit:
    """A fitted direct filter and how it was obtained.

    Attributes
    ----------
    filter : SteadyStateFilter
        :math:`\\hat\\theta_{DF}` as the reference equation (6.18).
    structure : str
        ``"OE"`` or ``"ARX"``.
    cost : float
        :math:`J_N(\\hat\\theta)` of (6.7), mean squared error per sample (summed over components).
    residuals : ndarray, shape (N - 1, nx)
        :math:`z_k - \\hat z_k` (OE) or the equation errors (ARX), ``k = 1..N-1``.
    stable : bool
        Whether :math:`\\rho(A^{[1]}) < 1`.
    constrained : bool
        Whether the stability barrier was active: Lyapunov radius above ``rho_max - barrier_width`` (OE only).
    n_iterations : int
        Function evaluations of the optimizer (0 for ARX).
    message : str
    converged : bool
        OE: the first-order optimality test passed (``optimality <= gtol`` of :func:`fit_oe`).
        ARX: True (a linear least-squares solution is exact).
    optimality : float
        OE: relative offset of Bates and Watts at the returned parameter, the gradient in the
        Gauss-Newton metric, free of units (:mod:`ddfilter_lite.direct.levenberg`); 0 for ARX.
    gradient_norm : float
        OE: :math:`\\|\\nabla_\\theta J\\|_\\infty` of the minimized criterion (6.7) per sample
        (plus the barrier term when active), in the units of the data; 0 for ARX.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial, steady_state_kalman
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 2.0, np.random.default_rng(0))
    >>> fit = fit_arx(data)
    >>> fit.structure, fit.residuals.shape, fit.stable, fit.converged, fit.theta.shape
    ('ARX', (4999, 1), True, True, (1, 2))
    """

    filter: SteadyStateFilter
    structure: str
    cost: float
    residuals: np.ndarray
    stable: bool
    constrained: bool
    n_iterations: int
    message: str
    converged: bool = True
    optimality: float = 0.0
    gradient_norm: float = 0.0

    @property
    def theta(self):
        return self.filter.theta


def _check_data(data):
    """Type and size checks; returns the parameters per row of theta, nx + ny + nu."""
    if not isinstance(data, IdentificationData):
        raise TypeError(f"data must be an IdentificationData; got {type(data).__name__}")
    n_params_per_row = data.nx + data.ny + data.nu
    need = n_params_per_row + 2
    if data.n - 1 < need:
        raise ValueError(
            f"too few samples for the parameter count: each row of theta has {n_params_per_row} parameters, "
            f"the fit uses N - 1 = {data.n - 1} samples, at least {need} are needed")
    return n_params_per_row


def _regressor_inputs(data):
    """[y_k, u_{k-1}] for k = 1..N-1, shape (N - 1, ny + nu)."""
    return np.hstack([data.y[1:], data.u[:-1]])


def fit_arx(data):
    """ARX estimate: least squares of :math:`z_k` on :math:`[z_{k-1}; y_k; u_{k-1}]`, ``k = 1..N-1``.

    Returns
    -------
    DirectFit

    Examples
    --------
    ARX regresses on the noisy ``z_(k-1)`` and is biased; OE (:func:`fit_oe`) is not
    (compare the Kalman filter's :math:`\\theta_0`):

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial, steady_state_kalman
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 2.0, np.random.default_rng(0))
    >>> print(np.round(fit_arx(data).theta, 2), np.round(steady_state_kalman(model).filter.theta, 2))
    [[0.21 0.69]] [[0.36 0.6 ]]
    """
    _check_data(data)
    reg = np.hstack([data.z[:-1], _regressor_inputs(data)])
    target = data.z[1:]
    theta_t, _, _, sv = np.linalg.lstsq(reg, target, rcond=None)
    cond = sv[0] / sv[-1] if sv[-1] > 0 else np.inf
    if not np.isfinite(cond) or cond > 1e12:
        raise ValueError(f"the ARX regressor [z_(k-1), y_k, u_(k-1)] is rank deficient (condition {cond:.3g})")
    theta = theta_t.T
    flt = SteadyStateFilter.from_theta(theta, data.ny, data.nu)
    res = target - reg @ theta_t
    return DirectFit(flt, "ARX", float(np.mean(np.sum(res**2, axis=1))), res, flt.is_stable(), False, 0,
                     "linear least squares")


def _split(theta_vec, nx, nphi):
    return theta_vec.reshape(nx, nphi)


def _predict(theta, data):
    """OE estimates :math:`\\hat z_k`, ``k = 1..N-1``, from :math:`\\hat z_0 = z_0`; and the regressor :math:`\\Phi`."""
    nx = data.nx
    A1, Bw = theta[:, :nx], theta[:, nx:]
    ext = _regressor_inputs(data)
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


def spectral_radius_gradient(A):
    """:math:`\\rho(A)` and its gradient :math:`\\partial\\rho/\\partial A` (simple dominant eigenvalue).

    Examples
    --------
    For a diagonal matrix the radius is the largest ``|a_ii|`` and moves with its sign:

    >>> import numpy as np
    >>> rho, grad = spectral_radius_gradient(np.diag([0.5, -0.8]))
    >>> print(round(rho, 6), np.round(grad, 6) + 0.0)
    0.8 [[ 0.  0.]
     [ 0. -1.]]
    """
    lam, V = np.linalg.eig(A)
    i = int(np.argmax(np.abs(lam)))
    rho = float(np.abs(lam[i]))
    lam_l, W = np.linalg.eig(A.T)
    j = int(np.argmin(np.abs(lam_l - lam[i])))
    v, w = V[:, i], W[:, j]  # A v = lam v, w' A = lam w'
    dlam = np.outer(w, v) / (w @ v)  # d lam / d A_ab = w_a v_b / (w' v)
    if rho == 0:
        return rho, np.zeros_like(A)
    return rho, np.real(np.conj(lam[i]) * dlam) / rho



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
    r, J, _, _ = _oe_kernel(theta, data.z, _regressor_inputs(data), jacobian, False)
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
    ext = _regressor_inputs(data)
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


def eigenvalue_moduli_gradient(A):
    """Moduli :math:`|\\lambda_i|` of the eigenvalues of ``A`` and their gradients, shape (n,) and (n, n, n).

    :math:`\\partial\\lambda_i/\\partial A_{ab} = (V^{-1})_{ia}V_{bi}` for simple eigenvalues
    (``V`` the right eigenvectors), and
    :math:`\\partial|\\lambda_i|/\\partial A = \\mathrm{Re}(\\bar\\lambda_i\\,\\partial\\lambda_i/\\partial A)/|\\lambda_i|`.

    Examples
    --------
    >>> import numpy as np
    >>> mod, grad = eigenvalue_moduli_gradient(np.diag([0.5, -0.8]))
    >>> print(np.round(mod, 6), np.round(grad[1], 6) + 0.0)
    [0.5 0.8] [[ 0.  0.]
     [ 0. -1.]]
    """
    A = np.asarray(A, dtype=float)
    lam, V = np.linalg.eig(A)
    Vinv = np.linalg.inv(V)
    mod = np.abs(lam)
    dlam = Vinv[:, :, None] * V.T[:, None, :]  # [i, a, b] = Vinv[i, a] V[b, i]
    with np.errstate(invalid="ignore", divide="ignore"):
        grad = np.real(np.conj(lam)[:, None, None] * dlam) / np.where(mod > 0, mod, 1.0)[:, None, None]
    return mod, grad


def lyapunov_radius(A, rho_max=RHO_MAX, gradient=False):
    """The Lyapunov radius of ``A`` relative to ``rho_max``, a smooth stand-in for the spectral radius.

    With :math:`M = A/\\rho_{max}` and :math:`P = \\sum_{k\\ge 0} M^k M^{\\top k}` (the solution of
    :math:`P = M P M^\\top + I`, finite exactly when :math:`\\rho(A) < \\rho_{max}`),

    .. math::

        \\rho_L(A) = \\rho_{max}\\sqrt{1 - n/\\mathrm{tr}\\,P}.

    For a scalar :math:`\\rho_L = |a|`; in general :math:`\\rho_L \\to \\rho_{max}` as
    :math:`\\rho(A) \\to \\rho_{max}`, and :math:`\\rho_L` is a rational (smooth) function of the entries
    of ``A`` on the whole stable set, where the spectral radius is not (it has cusps where two
    eigenvalues meet). Returns ``inf`` when :math:`\\rho(A) \\ge \\rho_{max}`. With ``gradient``, also
    :math:`\\partial\\rho_L/\\partial A = \\rho_{max}\\,(n/\\mathrm{tr}P^2)\\,X M P / (\\rho_{max}\\sqrt{1 - n/\\mathrm{tr}P})`
    with :math:`X = M^\\top X M + I`.

    Examples
    --------
    For a scalar the Lyapunov radius is :math:`|a|`; at or past ``rho_max`` it is infinite:

    >>> round(lyapunov_radius([[-0.7]]), 10), lyapunov_radius([[1.2]])
    (0.7, inf)
    >>> import numpy as np
    >>> A = np.array([[0.5, 1.0], [0.0, 0.5]])
    >>> bool(max(abs(np.linalg.eigvals(A))) <= lyapunov_radius(A) < 1)
    True
    """
    A = np.ascontiguousarray(A, dtype=float)
    value, grad = _lyapunov_kernel(A, float(rho_max), bool(gradient))
    return (value, grad) if gradient else value


@njit(cache=True, nogil=True)
def _lyapunov_kernel(A, rho_max, want_grad):  # pragma: no cover - compiled; tested by finite differences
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
    """The stability barrier of :func:`fit_oe`: its residual ``b``, Jacobian row and ``b Hess(b)``, in one call.

    ``b = sqrt(mu) t^2 / sqrt(1 - t)``, ``t = (rho_L - rho_safe)_+ / width`` with ``rho_L`` the
    Lyapunov radius (:func:`lyapunov_radius`) of :math:`A^{[1]}` (the first ``nx`` columns of
    ``theta``): zero below the band, infinite at ``rho_max``, smooth (C^1 with its square C^3)
    on the whole stable set. Returns ``(b, row, hb, has_hess)``: ``row`` (length ``nx nphi``) is zero unless
    ``want_grad``; ``hb`` (``nx nphi`` square) holds the second-order term only when
    ``has_hess`` (``want_hess`` and ``b > 0``). The Hessian of the Lyapunov radius comes from
    :func:`_lyapunov_hessian_kernel`; tested by finite differences.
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



def _lyapunov_radius_hessian(A, rho_max):
    """Lyapunov radius, its gradient and its Hessian with respect to the entries of ``A`` (row-major).

    Differentiating :math:`\\tau = \\mathrm{tr}\\,P` twice: :math:`\\partial\\tau/\\partial M = G = 2XMP`
    (:func:`lyapunov_radius`), and in the direction :math:`F`,
    :math:`dG[F] = 2(dX\\,MP + XFP + XM\\,dP)` with :math:`dP = MdPM^\\top + FPM^\\top + MPF^\\top` and
    :math:`dX = M^\\top dX M + F^\\top XM + M^\\top XF`; then the chain rule through
    :math:`\\rho_L = \\rho_{max}\\sqrt{1 - n/\\tau}` and :math:`M = A/\\rho_{max}`. Only for a stable ``A``.
    """
    return _lyapunov_hessian_kernel(np.ascontiguousarray(A, dtype=float), float(rho_max))


@njit(cache=True, nogil=True)
def _lyapunov_hessian_kernel(A, rho_max):  # pragma: no cover - compiled; tested by finite differences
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


def _into_disc(theta, nx, rho_target):
    rho = _checks.spectral_radius(theta[:, :nx])
    if rho > rho_target:
        theta = theta.copy()
        theta[:, :nx] *= rho_target / rho
    return theta


def fit_oe(data, stable=True, rho_max=RHO_MAX, barrier_width=BARRIER_WIDTH, init=None, max_nfev=2000,
           raise_on_failure=True, gtol=OPTIMALITY_TOL, newton=False):
    """OE estimate of the direct filter by nonlinear least squares (Eqs. 6.7, 6.36).

    Parameters
    ----------
    data : IdentificationData
    stable : bool, default True
        Keep :math:`\\rho(A^{[1]}) <` ``rho_max`` with a barrier on the Lyapunov radius (see
        the module docstring). ``False`` returns the unconstrained optimum, stable or not
        (flagged in :attr:`DirectFit.stable`).
    rho_max : float, default :data:`RHO_MAX` (0.9995)
    barrier_width : float, default :data:`BARRIER_WIDTH` (0.004)
        The barrier acts for :math:`\\rho_L` (:func:`lyapunov_radius`) in ``(rho_max - barrier_width, rho_max)``; below, the
        fit is the plain OE least-squares fit.
    init : array_like, shape (nx, nx + ny + nu), optional
        Starting parameter; must give a stable ``A1``. Default: the data-only candidates of
        :func:`oe_start` (ARX and its pseudo-linear-regression iterates), the one of lowest OE
        cost first; when a fit from it does not converge, the next ones are tried (at most
        :data:`MAX_STARTS`), and the converged fit of lowest cost is returned.
    max_nfev : int, default 2000
        Cap on residual evaluations per start (:attr:`DirectFit.n_iterations` counts all). The median aerospace fit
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
    nphi = _check_data(data)
    nx, ny, nu = data.nx, data.ny, data.nu
    if not 0 < rho_max < 1:
        raise ValueError(f"rho_max must be in (0, 1); got {rho_max}")
    if not 0 < barrier_width < rho_max:
        raise ValueError(f"barrier_width must be in (0, rho_max); got {barrier_width}")
    if init is None:
        starts = [_into_disc(t, nx, rho_max - 1.5 * barrier_width) for t in _start_candidates(data)]
        theta0 = starts[0]
    else:
        theta0 = np.asarray(init, dtype=float)
        if theta0.shape != (nx, nphi):
            raise ValueError(f"init must have shape ({nx}, {nphi}) = (nx, nx + ny + nu); got {theta0.shape}")
        rho0 = _checks.spectral_radius(theta0[:, :nx])
        if rho0 >= 1:
            raise ValueError(f"the starting point is unstable: its A1 has spectral radius {rho0:.4g} >= 1")
        if stable and rho0 >= rho_max:
            raise ValueError(f"the starting point lies outside the stability barrier: rho(A1) = {rho0:.4g} >= "
                             f"rho_max = {rho_max}")
        starts = [theta0]
    rho_safe = rho_max - barrier_width
    scale = max(float(np.sqrt(np.mean(data.z**2))), 1e-12)
    big = 1e6 * scale
    newton = bool(newton)
    r0, _ = oe_evaluate(theta0, data, jacobian=False)
    mu = float(np.sum(r0**2))  # barrier weight: comparable to the data cost inside the band

    n_res = (data.n - 1) * nx
    z, w = data.z, _regressor_inputs(data)

    def infeasible(jac):
        r = np.full(n_res + stable, np.inf)  # an infeasible trial step: rejected
        return (r, np.zeros((r.size, nx * nphi))) if jac else r

    def fun(vec, jac):
        theta = vec.reshape(nx, nphi)
        hb = None
        if stable:  # the barrier first: past rho_max the recursion need not be run
            b, db, hb, has_hess = _barrier_kernel(theta, nx, mu, rho_safe, rho_max, jac, jac)
            if not np.isfinite(b):
                return infeasible(jac)
            hb = hb if has_hess else None
        r, J, _, amax = _oe_kernel(theta, z, w, jac, False, int(stable))
        if not amax < big:
            return infeasible(jac)
        if stable:  # the kernel left the last row for the barrier
            r[-1] = b
            if jac:
                J[-1] = db
        if not jac:
            return r
        # the exact Hessian where the barrier acts (the data's second-order term and the barrier's
        # curvature: see the notes of fit_oe), the Gauss-Newton model elsewhere
        if not (newton or hb is not None):
            return r, J
        S2 = _oe_second_order(theta, r, J)
        return r, J, (S2 if hb is None else S2 + hb)

    def solve(start):
        sol = levenberg_marquardt(fun, start.ravel(), gtol=gtol, max_nfev=max_nfev, normal_equations=True)
        if sol.status == "stalled" and sol.nfev < max_nfev:  # the normal equations lost precision: use the SVD
            nfev = sol.nfev
            sol = levenberg_marquardt(fun, sol.x, gtol=gtol, max_nfev=max_nfev - nfev)
            sol = replace(sol, nfev=sol.nfev + nfev)
        return sol

    # the best start first; the next data-only starts only if it does not converge (at most MAX_STARTS)
    tried, used = [], 0
    for start in starts[:MAX_STARTS]:
        tried.append(solve(start))
        used += tried[-1].nfev
        if tried[-1].converged:
            break
    sol = min(tried, key=lambda t: (not t.converged, t.cost))
    sol = replace(sol, nfev=used)
    theta = sol.x.reshape(nx, nphi)
    if not sol.converged and raise_on_failure:
        raise ConvergenceError(f"the OE fit did not converge after {sol.nfev} evaluations: {sol.message}")
    rho = _checks.spectral_radius(theta[:, :nx])
    constrained = bool(stable and lyapunov_radius(theta[:, :nx], rho_max) > rho_safe)
    res = sol.residuals[: (data.n - 1) * nx].reshape(data.n - 1, nx)
    flt = SteadyStateFilter.from_theta(theta, ny, nu)
    message = sol.message + (f" (stability barrier active: rho(A1) = {rho:.4f}, Lyapunov radius "
                             f"{lyapunov_radius(theta[:, :nx], rho_max):.4f})" if constrained else "")
    gradient = 2 * np.max(np.abs(sol.gradient)) / (data.n - 1)
    return DirectFit(flt, "OE", float(np.mean(np.sum(res**2, axis=1))), res, flt.is_stable(), constrained,
                     int(sol.nfev), message, converged=sol.converged, optimality=sol.optimality,
                     gradient_norm=float(gradient))
