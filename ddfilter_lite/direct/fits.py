"""The direct one-step solution (thesis Chapter 6): fit the filter itself to (y, u, z).

The model of the direct filter is the structure of the steady-state Kalman filter, the
reference equation (6.18) (Section 6.3, Eqs. 6.35-6.39):

.. math::

    \\hat z_{k|k} = A^{[1]}\\hat z_{k-1|k-1} + B_y^{[0]} y_k + B_u^{[1]} u_{k-1}
                 = \\theta_{DF}\\,\\Phi_k, \\qquad
    \\Phi_k = [\\hat z_{k-1|k-1};\\ y_k;\\ u_{k-1}],

with :math:`\\theta_{DF} = [A^{[1]}, B_y^{[0]}, B_u^{[1]}] \\in \\mathbb{R}^{n_x\\times(n_x+n_y+n_u)}`
and one dynamics matrix :math:`A^{[1]}` shared by all outputs (the common denominator
:math:`\\det(I - A^{[1]}q^{-1})`). The parameter is found by minimizing the estimation error
(6.7) on the identification set, in one of two noise-model structures (6.35):

* **OE** (output error, :math:`H = I`, Eq. 6.36): the error is :math:`z_k - \\hat z_k(\\theta)`
  with :math:`\\hat z` produced by the filter's own recursion. A nonlinear least-squares
  problem, solved here with :func:`scipy.optimize.least_squares` and the exact Jacobian from
  the sensitivity recursion

  .. math::

      \\frac{\\partial\\hat z_k}{\\partial\\theta_{ac}} = A^{[1]}\\frac{\\partial\\hat z_{k-1}}{\\partial\\theta_{ac}}
      + e_a\\,\\Phi_{k,c},

  every recursion evaluated with ``lfilter``. The filter starts from the measured first
  sample, :math:`\\hat z_{0|0} = z_0` (fixed, not estimated), and is fitted on ``k = 1..N-1``.
* **ARX**: linear least squares of :math:`z_k` on :math:`[z_{k-1}; y_k; u_{k-1}]`, the measured
  :math:`z_{k-1}` standing in for the estimate. Its implied noise model :math:`H = 1/A(q)`
  and the noise in the regressor :math:`z_{k-1}` bias it.

With few samples the unconstrained OE optimum can sit on or past the unit circle. With
``stable=True`` (the default, and what Chapter 7 uses) the least-squares problem carries
one extra residual, a barrier on the spectral radius,
:math:`\\sqrt{\\mu}\\,(\\rho - \\rho_s)_+/\\sqrt{\\rho_{max} - \\rho}`, which is zero while
:math:`\\rho(A^{[1]}) \\le \\rho_s = \\rho_{max} - w` and grows without bound at
:math:`\\rho_{max}`; trial steps past :math:`\\rho_{max}` are rejected by the trust region.
This plays the role of the constraints the thesis imposed with MATLAB's ``fmincon``.
Its gradient uses the analytic derivative of the dominant eigenvalue. Every fit reports
whether the barrier was active and whether the returned filter is stable.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

from ddfilter_lite import _checks
from ddfilter_lite.foundations.kalman import SteadyStateFilter
from ddfilter_lite.foundations.recursion import MAX_POLYNOMIAL_ORDER, state_recursion, transfer_coefficients
from ddfilter_lite.standard.identification import IdentificationData

__all__ = ["DirectFit", "ConvergenceError", "fit_arx", "fit_oe", "oe_residuals", "oe_jacobian",
           "spectral_radius_gradient", "RHO_MAX", "BARRIER_WIDTH"]

#: Default bound on the spectral radius of an OE filter's ``A1`` (:func:`fit_oe`).
RHO_MAX = 0.9995
#: Default width of the zone below :data:`RHO_MAX` where the stability barrier acts.
BARRIER_WIDTH = 0.004


class ConvergenceError(RuntimeError):
    """The direct-filter optimization did not converge."""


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
        Whether the stability constraint was active (OE only).
    n_iterations : int
        Function evaluations of the optimizer (0 for ARX).
    message : str
    """

    filter: SteadyStateFilter
    structure: str
    cost: float
    residuals: np.ndarray
    stable: bool
    constrained: bool
    n_iterations: int
    message: str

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
    """
    _check_data(data)
    reg = np.hstack([data.z[:-1], _regressor_inputs(data)])
    target = data.z[1:]
    cond = np.linalg.cond(reg)
    if not np.isfinite(cond) or cond > 1e12:
        raise ValueError(f"the ARX regressor [z_(k-1), y_k, u_(k-1)] is rank deficient (condition {cond:.3g})")
    theta_t, *_ = np.linalg.lstsq(reg, target, rcond=None)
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
    zhat = state_recursion(A1, v)
    phi = np.hstack([np.vstack([data.z[:1], zhat[:-1]]), ext])
    return zhat, phi


def oe_residuals(theta, data):
    """OE residuals :math:`z_k - \\hat z_k(\\theta)`, ``k = 1..N-1``, shape (N - 1, nx)."""
    zhat, _ = _predict(np.asarray(theta, dtype=float), data)
    return data.z[1:] - zhat


def oe_jacobian(theta, data):
    """Exact Jacobian of the flattened OE residuals with respect to ``theta`` (row-major), by sensitivities.

    Returns
    -------
    ndarray, shape ((N - 1) nx, nx (nx + ny + nu))
    """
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
                J[:, :, a, c] = -state_recursion(A1, forcing)  # d(z - zhat) / d theta_ac
    return J.reshape(n * nx, nx * nphi)


def spectral_radius_gradient(A):
    """:math:`\\rho(A)` and its gradient :math:`\\partial\\rho/\\partial A` (simple dominant eigenvalue)."""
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


def fit_oe(data, stable=True, rho_max=RHO_MAX, barrier_width=BARRIER_WIDTH, init=None, max_nfev=400,
           raise_on_failure=True):
    """OE estimate of the direct filter by nonlinear least squares (Eqs. 6.7, 6.36).

    Parameters
    ----------
    data : IdentificationData
    stable : bool, default True
        Keep :math:`\\rho(A^{[1]}) <` ``rho_max`` with a barrier on the spectral radius (see
        the module docstring). ``False`` returns the unconstrained optimum, stable or not
        (flagged in :attr:`DirectFit.stable`).
    rho_max : float, default :data:`RHO_MAX` (0.9995)
    barrier_width : float, default :data:`BARRIER_WIDTH` (0.004)
        The barrier acts for :math:`\\rho` in ``(rho_max - barrier_width, rho_max)``; below, the
        fit is the plain OE least-squares fit.
    init : array_like, shape (nx, nx + ny + nu), optional
        Starting parameter; must give a stable ``A1``. Default: the ARX estimate, with its
        ``A1`` scaled into the unit disc if needed.
    max_nfev : int, default 400
    raise_on_failure : bool, default True
        Raise :class:`ConvergenceError` when the optimizer does not converge; with ``False``
        the fit is returned with its message.

    Returns
    -------
    DirectFit
    """
    nphi = _check_data(data)
    nx, ny, nu = data.nx, data.ny, data.nu
    if not 0 < rho_max < 1:
        raise ValueError(f"rho_max must be in (0, 1); got {rho_max}")
    if init is None:
        theta0 = fit_arx(data).theta.copy()
        rho0 = _checks.spectral_radius(theta0[:, :nx])
        if rho0 >= rho_max - barrier_width:
            theta0[:, :nx] *= (rho_max - 1.5 * barrier_width) / rho0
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
    rho_safe = rho_max - barrier_width
    scale = max(float(np.sqrt(np.mean(data.z**2))), 1e-12)
    big = 1e6 * scale
    cost0 = float(np.sum(oe_residuals(theta0, data) ** 2))
    mu = cost0 / barrier_width  # barrier weight: comparable to the data cost inside the band

    def barrier(theta):
        """sqrt(b), b = mu (rho - rho_safe)_+^2 / (rho_max - rho): zero below rho_safe, infinite at rho_max."""
        rho, g = spectral_radius_gradient(theta[:, :nx])
        if rho <= rho_safe:
            return 0.0, np.zeros((nx, nphi))
        if rho >= rho_max:
            return np.inf, np.zeros((nx, nphi))
        gap = rho_max - rho
        value = np.sqrt(mu) * (rho - rho_safe) / np.sqrt(gap)
        dvalue = np.sqrt(mu) * (1.0 / np.sqrt(gap) + 0.5 * (rho - rho_safe) / gap**1.5)
        grad = np.zeros((nx, nphi))
        grad[:, :nx] = dvalue * g
        return value, grad

    def fun(vec):
        theta = _split(vec, nx, nphi)
        with np.errstate(all="ignore"):
            r = oe_residuals(theta, data).ravel()
        if stable:
            r = np.append(r, barrier(theta)[0])
        ok = np.all(np.isfinite(r)) and np.max(np.abs(r)) < big
        return r if ok else np.full(r.size, big)  # an infeasible trial step: rejected by the trust region

    def jac(vec):
        theta = _split(vec, nx, nphi)
        with np.errstate(all="ignore"):
            J = oe_jacobian(theta, data)
        if stable:
            J = np.vstack([J, barrier(theta)[1].ravel()])
        return J if np.all(np.isfinite(J)) else np.zeros_like(J)

    sol = least_squares(fun, theta0.ravel(), jac=jac, method="dogbox", max_nfev=max_nfev, x_scale="jac")
    theta = _split(sol.x, nx, nphi)
    rho = _checks.spectral_radius(theta[:, :nx])
    constrained = bool(stable and rho > rho_safe)
    if sol.status <= 0 and raise_on_failure:
        raise ConvergenceError(f"the OE fit did not converge after {sol.nfev} evaluations: {sol.message}")
    res = oe_residuals(theta, data)
    flt = SteadyStateFilter.from_theta(theta, ny, nu)
    message = sol.message + (f" (stability barrier active: rho(A1) = {rho:.4f})" if constrained else "")
    return DirectFit(flt, "OE", float(np.mean(np.sum(res**2, axis=1))), res, flt.is_stable(), constrained,
                     int(sol.nfev), message)
