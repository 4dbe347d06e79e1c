"""A Levenberg-Marquardt solver that states how it stopped, for the direct fits (Chapters 4 and 6).

Both direct filters of the book are nonlinear least-squares problems, :math:`\\min_x \\|r(x)\\|^2`:
the OE fit of the reference equation (6.18) (Eq. 6.36) and the Lorenz network (4.35). The
solver here is the damped Gauss-Newton method of Levenberg and Marquardt with Marquardt's
column scaling, the step computed from one SVD of the scaled Jacobian per iteration, so a
rejected step is retried with a larger damping at the cost of a matrix product. Its
purpose is that "converged" is a checked statement, not the absence of an error:

**First-order optimality.** At every iterate the solver measures the *relative offset* of
Bates and Watts (1981),

.. math::

    \\omega(x) = \\frac{\\|P_J\\,r\\|}{\\|r\\|},

the cosine of the angle between the residual vector and the tangent plane of the model
(:math:`P_J` projects on the column space of the Jacobian ``J``). It is the gradient
:math:`J^\\top r` measured in the Gauss-Newton metric, :math:`\\omega^2 = g^\\top(J^\\top J)^{-1}g / \\|r\\|^2`,
and it is free of the units of the data and of the parameters: :math:`\\omega^2` is the
fraction of the cost a full Gauss-Newton step would still remove. The fit is *converged*
when :math:`\\omega \\le` ``gtol``; stopping for any other reason (the evaluation cap, a
step too small to change the cost, a callback) is reported as such. The raw gradient
:math:`J^\\top r` is reported too.

**One BLAS thread.** The solver runs inside
:func:`~ddfilter_lite.engine.backends.one_blas_thread`: with two threads OpenBLAS's LAPACK
returns other last bits, and an iteration that many steps long turns them into another path (a
network of Chapter 4 ended about 1 % away in validation MSE). Run anywhere, the same fit gives the
same bits.

References: D. M. Bates and D. G. Watts, "A relative offset orthogonality convergence
criterion for nonlinear least squares", *Technometrics* 23 (1981) 179-183; H. B. Nielsen,
"Damping parameter in Marquardt's method", IMM-REP-1999-05 (the damping update).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ddfilter_lite.engine.backends import one_blas_thread

__all__ = ["LMResult", "levenberg_marquardt", "relative_offset", "OPTIMALITY_TOL"]

#: Default tolerance on the relative offset :math:`\omega` (module docstring): a full
#: Gauss-Newton step would remove at most a fraction ``1e-10`` of the cost. Stricter than the
#: ``1e-3`` Bates and Watts recommend for their measure (which is ``omega`` times
#: :math:`\sqrt{(N-p)/p}`, about 6 for the multivariate OE fit: ``omega`` about ``1.6e-4``),
#: and above the floor of working precision met in the worst-conditioned OE fits
#: (``omega`` about ``1e-6``, where no step decreases the cost any more).
OPTIMALITY_TOL = 1e-5


@dataclass(frozen=True)
class LMResult:
    """Result of :func:`levenberg_marquardt`.

    Attributes
    ----------
    x : ndarray
        The last accepted iterate (or the one chosen by the callback).
    residuals : ndarray
        :math:`r(x)`.
    cost : float
        :math:`\\|r(x)\\|^2`.
    optimality : float
        Relative offset :math:`\\omega(x)` (module docstring).
    gradient : ndarray
        :math:`J^\\top r` at ``x`` (half the gradient of the cost).
    converged : bool
        ``optimality <= gtol``.
    status : str
        ``"converged"``, ``"cap"`` (``max_nfev`` evaluations used), ``"stalled"`` (no step
        decreases the cost any more at the working precision) or ``"stopped"`` (the callback).
    nfev, njev : int
        Residual and Jacobian evaluations.
    message : str

    Examples
    --------
    >>> import numpy as np
    >>> def line(x, jac):  # residuals of y = x0 + x1 t through three points
    ...     t, y = np.array([0.0, 1.0, 2.0]), np.array([1.0, 2.0, 4.0])
    ...     r = x[0] + x[1] * t - y
    ...     return (r, np.column_stack([np.ones(3), t])) if jac else r
    >>> res = levenberg_marquardt(line, [0.0, 0.0])
    >>> res.status, res.converged, np.round(res.x, 6), round(res.cost, 6)
    ('converged', True, array([0.833333, 1.5     ]), 0.166667)
    """

    x: np.ndarray
    residuals: np.ndarray
    cost: float
    optimality: float
    gradient: np.ndarray
    converged: bool
    status: str
    nfev: int
    njev: int
    message: str


def relative_offset(r, J):
    """Relative offset :math:`\\|P_J r\\| / \\|r\\|` of residuals ``r`` and Jacobian ``J`` (module docstring).

    Examples
    --------
    The cosine of the angle between the residual and the Jacobian's column space:

    >>> round(relative_offset([1.0, 1.0], [[1.0], [0.0]]), 6), round(0.5 ** 0.5, 6)
    (0.707107, 0.707107)
    >>> relative_offset([0.0, 1.0], [[1.0], [0.0]])
    0.0
    """
    r = np.asarray(r, dtype=float).ravel()
    J = np.asarray(J, dtype=float)
    d = np.linalg.norm(J, axis=0)
    d[d == 0] = 1.0
    U, s, _ = np.linalg.svd(J / d, full_matrices=False)
    keep = s > s[0] * max(J.shape) * np.finfo(float).eps if s.size and s[0] > 0 else np.zeros(s.size, bool)
    nr = np.linalg.norm(r)
    return float(np.linalg.norm(U[:, keep].T @ r) / nr) if nr > 0 else 0.0


@njit(cache=True, nogil=True)
def _normal_model(gram, grad, d, cost, S2, use_s2):  # pragma: no cover - compiled; tested against the SVD path
    """The local model of one iteration from the normal equations (``normal_equations=True``).

    ``gram`` is :math:`J^\\top J` and ``grad`` is :math:`J^\\top r`, formed by the caller with numpy, whose
    ``J.T @ J`` is a symmetric rank-k update (half the flops of a general product, and exactly
    symmetric): the product inside the compiled function took twice as long on OpenBLAS's older
    kernels and was most of an iteration of Chapter 4's network training.

    Returns Marquardt's scaling ``d`` (running maximum of the column norms, the square roots of
    the diagonal of ``J'J``), the eigen-decomposition ``lam, V`` of the scaled ``J'J`` (or of the
    scaled Newton matrix ``J'J + S2`` when ``use_s2`` and it is positive definite), the
    coordinates ``c = V' D^-1 J'r``, the directions kept, the relative offset and the smallest
    kept eigenvalue. The same arithmetic as the SVD path, on a ``p x p`` matrix.
    """
    p = gram.shape[0]
    d_new = np.empty(p)
    dd = np.empty(p)
    for j in range(p):
        d_new[j] = max(d[j], np.sqrt(gram[j, j]))
        dd[j] = d_new[j] if d_new[j] > 0 else 1.0
    scale = np.outer(dd, dd)
    gram_s = gram / scale
    grad_s = grad / dd
    lam_g, V_g = np.linalg.eigh(gram_s)
    c_g = V_g.T @ grad_s
    keep = np.zeros(p, dtype=np.bool_)
    lam = np.empty(p)
    c = np.empty(p)
    top = lam_g[p - 1]
    acc = 0.0
    for j in range(p):
        keep[j] = top > 0 and lam_g[j] > top * 1e-14
        s = np.sqrt(max(lam_g[j], 0.0))
        ur = c_g[j] / (s if s > 0 else 1.0) if keep[j] else 0.0  # the coordinates U'r of the SVD
        acc += ur * ur
        lam[j] = s * s  # Gauss-Newton model: eigenvalues s^2, coordinates s U'r
        c[j] = s * ur
    omega = np.sqrt(acc) / np.sqrt(cost) if cost > 0 else 0.0
    V = V_g
    if use_s2:  # Newton model J'J + sum r_i Hess(r_i), where it is positive definite
        lam_n, V_n = np.linalg.eigh(gram_s + S2 / scale)
        if lam_n[0] > 1e-12 * lam_n[p - 1]:
            lam, V, c = lam_n, V_n, V_n.T @ grad_s
            keep[:] = True
    lam_min = np.inf
    for j in range(p):
        if keep[j]:
            lam_min = min(lam_min, lam[j])
    if lam_min == np.inf:
        lam_min = 0.0
    return d_new, dd, omega, lam, V, c, keep, lam_min


@njit(cache=True, nogil=True)
def _damped_step(x, lam, V, c, keep, dd, shift):  # pragma: no cover - compiled; the arithmetic of the loop
    """The damped step from ``x``: the trial point, the model's predicted decrease, and whether the step is negligible."""
    p = lam.size
    fc = np.zeros(p)
    predicted = 0.0
    for j in range(p):
        if keep[j]:
            f = 1.0 / (lam[j] + shift)
            fc[j] = f * c[j]
            predicted += c[j] ** 2 * f**2 * (lam[j] + 2 * shift)
    step = -(V @ fc) / dd
    eps = np.finfo(np.float64).eps
    small = np.sqrt(step @ step) <= eps * (np.sqrt(x @ x) + eps)
    return x + step, predicted, small


def levenberg_marquardt(fun, x0, gtol=OPTIMALITY_TOL, max_nfev=400, callback=None, normal_equations=False):
    """Minimize :math:`\\|r(x)\\|^2` by Levenberg-Marquardt, reporting first-order optimality.

    Parameters
    ----------
    fun : callable
        ``fun(x, jac) -> r`` when ``jac`` is False, ``(r, J)`` or ``(r, J, S2)`` when True;
        ``r`` flattened, ``J`` of shape ``(r.size, x.size)``, and optionally the second-order
        term :math:`S_2 = \\sum_i r_i \\nabla^2 r_i` of shape ``(x.size, x.size)``: with it the
        local model uses the exact Hessian :math:`J^\\top J + S_2` (a damped Newton step) wherever
        that Hessian is positive definite, and the Gauss-Newton model elsewhere; Newton steps
        converge quadratically on large-residual problems where Gauss-Newton crawls. A non-finite ``r`` marks an infeasible point (the
        step is rejected and the damping increased).
    x0 : array_like
        Starting point; ``fun(x0)`` must be finite.
    gtol : float, default :data:`OPTIMALITY_TOL`
        Convergence when the relative offset is at most ``gtol``.
    max_nfev : int, default 400
        Cap on residual evaluations (each Jacobian comes with one).
    callback : callable, optional
        ``callback(x, cost) -> bool`` after every accepted step; ``True`` stops the solver
        with status ``"stopped"`` (used for early stopping on held-out data).
    normal_equations : bool, default False
        Work with the eigen-decomposition of the scaled :math:`J^\\top J` instead of the SVD of
        the scaled ``J``: much cheaper for tall Jacobians, at the price of squaring their
        condition number (directions with eigenvalues below ``1e-14`` of the largest are
        dropped, in the step and in the relative offset).

    Returns
    -------
    LMResult

    Examples
    --------
    Rosenbrock's function as residuals :math:`r = [10(x_1 - x_0^2),\\ 1 - x_0]`, minimum at ``(1, 1)``:

    >>> import numpy as np
    >>> def rosenbrock(x, jac):
    ...     r = np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])
    ...     return (r, np.array([[-20 * x[0], 10.0], [-1.0, 0.0]])) if jac else r
    >>> res = levenberg_marquardt(rosenbrock, [-1.2, 1.0])
    >>> res.status, np.round(res.x, 6), res.cost < 1e-20
    ('converged', array([1., 1.]), True)
    """
    with one_blas_thread():   # the same bits whatever BLAS threads the caller has (module docstring)
        return _solve(fun, x0, gtol, max_nfev, callback, normal_equations)


def _solve(fun, x0, gtol, max_nfev, callback, normal_equations):
    """:func:`levenberg_marquardt`'s iteration, run on one BLAS thread."""
    x = np.array(x0, dtype=float).ravel()
    max_nfev = int(max_nfev)
    if max_nfev < 1:
        raise ValueError(f"max_nfev must be at least 1; got {max_nfev}")
    if not gtol > 0:
        raise ValueError(f"gtol must be positive; got {gtol}")
    out = fun(x, True)
    r, J, S2 = out if len(out) == 3 else (*out, None)
    nfev = njev = 1
    cost = float(r @ r)
    if not np.isfinite(cost):
        raise ValueError("the residuals at the starting point are not finite")
    d = np.zeros(x.size)  # Marquardt scaling: running maximum of the column norms
    mu, nu = None, 2.0
    status = None
    eps = np.finfo(float).eps
    while True:
        if normal_equations:  # one compiled call: J'J, J'r, the scaling, the eigen-decompositions
            d, dd, omega, lam, V, c, keep, lam_min = _normal_model(
                J.T @ J, J.T @ r, d, cost, S2 if S2 is not None else np.zeros((0, 0)), S2 is not None)
        else:
            d = np.maximum(d, np.linalg.norm(J, axis=0))
            dd = np.where(d > 0, d, 1.0)
            Js = J / dd
            U, s, Vt = np.linalg.svd(Js, full_matrices=False)
            keep = s > s[0] * max(J.shape) * eps if s[0] > 0 else np.zeros(s.size, bool)
            Ur = U.T @ r
            omega = float(np.linalg.norm(Ur[keep]) / np.sqrt(cost)) if cost > 0 else 0.0
            lam, V, c = s**2, Vt.T, s * Ur  # Gauss-Newton model: eigenvalues s^2, coordinates U'r
            if S2 is not None:  # Newton model J'J + sum r_i Hess(r_i), where it is positive definite
                lam_n, V_n = np.linalg.eigh(Js.T @ Js + S2 / np.outer(dd, dd))
                if lam_n[0] > 1e-12 * lam_n[-1]:
                    lam, V, c = lam_n, V_n, V_n.T @ (Js.T @ r)
                    keep = np.ones(lam.size, bool)
            lam_min = float(np.min(lam[keep])) if keep.any() else 0.0
        if omega <= gtol:
            status = "converged"
            break
        if nfev >= max_nfev:
            status = "cap"
            break
        if mu is None:
            mu = 1e-3 * float(np.max(np.abs(lam)))
        accepted = False
        while nfev < max_nfev:
            shift = mu + max(0.0, -lam_min) * 1.0001
            x_new, predicted, small = _damped_step(x, lam, V, c, keep, dd, shift)
            if predicted <= 4 * eps * cost or small:
                break
            r_new = fun(x_new, False)
            nfev += 1
            cost_new = float(r_new @ r_new)
            gain = (cost - cost_new) / predicted if np.isfinite(cost_new) else -1.0
            if gain > 0:
                mu *= max(1 / 3, 1 - (2 * gain - 1) ** 3)
                nu = 2.0
                accepted = True
                break
            mu *= nu
            nu *= 2.0
        if not accepted:
            status = "cap" if nfev >= max_nfev else "stalled"
            break
        x = x_new
        out = fun(x, True)
        r, J, S2 = out if len(out) == 3 else (*out, None)
        njev += 1
        cost = float(r @ r)
        if callback is not None and callback(x, cost):
            status = "stopped"
            omega = relative_offset(r, J)
            break
    messages = {"converged": f"converged: relative offset {omega:.2e} <= {gtol:g}",
                "cap": f"evaluation cap of {max_nfev} reached (relative offset {omega:.2e} > {gtol:g})",
                "stalled": f"no step decreases the cost at working precision (relative offset {omega:.2e})",
                "stopped": f"stopped by the callback (relative offset {omega:.2e})"}
    return LMResult(x, r, cost, omega, J.T @ r, status == "converged", status, nfev, njev, messages[status])
