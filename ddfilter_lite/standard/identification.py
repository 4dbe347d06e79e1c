"""Identification of A and C from the desired variable z (thesis Section 5.1).

During identification the state is measured with noise, :math:`z_k = x_k + e_k` (Eq. 5.2c,
:math:`e_k \\sim N(0, \\Sigma_e)` white). Substituting it into the model gives regressions
whose regressor is the noisy :math:`z_k` (Eqs. 5.3, 5.12):

.. math::

    z_{k+1} &= A z_k + B u_k + \\eta_k,\\\\
    \\eta_k &= e_{k+1} - A e_k + w_k;\\\\
    y_k &= C z_k + \\kappa_k,\\\\
    \\kappa_k &= v_k - C e_k.

Both noises are correlated with :math:`z_k` (:math:`\\Sigma_{\\eta z} = -A\\Sigma_e`, Eq. 5.7;
:math:`\\Sigma_{\\kappa z} = -C\\Sigma_e`, Eq. 5.15), so least squares is biased (5.8d),
(5.16d). The lagged :math:`\\phi_k = z_{k-1}` is uncorrelated with both (5.10), (5.18) and
serves as an instrument:

.. math::

    \\hat A_{IV} = {}&\\Big(\\sum_k z_{k+1}\\phi_k^\\top\\Big)\\\\
    &\\Big(\\sum_k z_k \\phi_k^\\top\\Big)^{-1} \\;(5.11),\\\\
    \\hat C_{IV} = {}&\\Big(\\sum_k y_k\\phi_k^\\top\\Big)\\\\
    &\\Big(\\sum_k z_k \\phi_k^\\top\\Big)^{-1}\\;(5.19).

Signals are time first: ``z`` (N, nx), ``y`` (N, ny), ``u`` (N, nu), row ``k`` at time ``k``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ddfilter_lite import _checks

__all__ = [
    "IdentificationData",
    "a_least_squares",
    "a_instrumental",
    "c_least_squares",
    "c_instrumental",
    "least_squares_bias",
    "InstrumentError",
    "MAX_CONDITION",
]

#: Largest condition number accepted for the moment matrix sum z_k phi_k'.
MAX_CONDITION = 1e10


class InstrumentError(ValueError):
    """The instrument matrix is singular: the data do not excite every direction of z.

    Examples
    --------
    A desired variable that never moves excites no direction:

    >>> import numpy as np
    >>> try:
    ...     a_instrumental(IdentificationData(y=np.ones((50, 1)), z=np.zeros((50, 1))))
    ... except InstrumentError as exc:
    ...     print(type(exc).__name__, isinstance(exc, ValueError))
    InstrumentError True
    """


@dataclass(frozen=True, init=False, eq=False)
class IdentificationData:
    """The identification dataset :math:`D_{ID} = (y, z, u)` of Section 5.1, validated.

    Parameters
    ----------
    y : array_like, shape (N, ny)
    z : array_like, shape (N, nx)
        Noisy measurements of the state (Eq. 5.2c), available only for identification.
    u : array_like, shape (N, nu), optional
        Stored as shape (N, 0) when omitted.

    Raises
    ------
    ValueError
        For shapes that disagree (time first) or NaN or inf samples.

    Examples
    --------
    >>> import numpy as np
    >>> data = IdentificationData(y=np.zeros((100, 2)), z=np.zeros((100, 3)))
    >>> data.n, data.nx, data.ny, data.nu
    (100, 3, 2, 0)
    """

    y: np.ndarray
    z: np.ndarray
    u: np.ndarray

    def __init__(self, y, z, u=None):
        y = np.asarray(y, dtype=float)
        z = np.asarray(z, dtype=float)
        if z.ndim != 2:
            raise ValueError(f"z must have shape (N, nx) (time first); got {z.shape}")
        n = z.shape[0]
        if y.ndim != 2 or y.shape[0] != n:
            raise ValueError(f"y must have shape ({n}, ny) like z, time first; got {y.shape}")
        u = np.zeros((n, 0)) if u is None else np.asarray(u, dtype=float)
        if u.ndim != 2 or u.shape[0] != n:
            raise ValueError(f"u must have shape ({n}, nu) like z, time first; got {u.shape}")
        for name, arr in (("y", y), ("z", z), ("u", u)):
            _checks.finite(arr, name, rows=True)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "u", u)

    @property
    def n(self):
        """Number of samples ``N``."""
        return self.z.shape[0]

    @property
    def nx(self):
        """Size of the desired variable ``z``."""
        return self.z.shape[1]

    @property
    def ny(self):
        """Number of outputs."""
        return self.y.shape[1]

    @property
    def nu(self):
        """Number of inputs (0 without ``u``)."""
        return self.u.shape[1]


def _solve_right(num, den, what):
    """``num @ inv(den)`` with a conditioning check naming ``what``."""
    cond = np.linalg.cond(den)
    if not np.isfinite(cond) or cond > MAX_CONDITION:
        raise InstrumentError(
            f"{what} is singular or nearly so (condition number {cond:.3g}): z does not excite every "
            "state direction (constant, too short, or collinear data)")
    return sla.solve(den.T, num.T).T


def _min_samples(data, need):
    if data.n < need:
        raise ValueError(f"the estimate needs at least {need} samples; the dataset has N = {data.n}")


def _known_input(data, B):
    if data.nu == 0:
        if B is not None and np.size(B):
            raise ValueError("B was given but the dataset has no input u")
        return np.zeros((data.n, data.nx))
    if B is None:
        raise ValueError(f"the dataset has {data.nu} input(s): pass B of shape ({data.nx}, {data.nu}) "
                         "or use estimate_B=True")
    B = np.asarray(B, dtype=float)
    if B.shape != (data.nx, data.nu):
        raise ValueError(f"B must have shape ({data.nx}, {data.nu}); got {B.shape}")
    return data.u @ B.T


def a_least_squares(data, B=None):
    """:math:`\\hat A_{LS}` (Eq. 5.8a): regress :math:`z_{k+1} - B u_k` on :math:`z_k`. Biased, see (5.8d).

    Parameters
    ----------
    data : IdentificationData
    B : array_like, shape (nx, nu), optional
        Known input matrix, required when the data have inputs.

    Returns
    -------
    ndarray, shape (nx, nx)

    Raises
    ------
    ValueError
        Too few samples, or a missing, unexpected or wrongly shaped ``B``.
    InstrumentError
        When :math:`\\sum z_k z_k^\\top` is singular or nearly so.

    Examples
    --------
    The scalar model ``A = 0.9``, ``C = 1``, ``Q = R = 1`` with state noise ``Sigma_e = 1``: the
    stationary state variance is :math:`P_x = 1/(1 - 0.81)` and least squares shrinks both
    estimates by :math:`\\Sigma_e/(P_x + \\Sigma_e)`.

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 20000, 1.0, np.random.default_rng(0))
    >>> bias_A, _ = least_squares_bias([[0.9]], [[1.0]], [[1.0]], [[1.0]])
    >>> print(np.round(a_least_squares(data), 2), np.round(0.9 + bias_A, 2))
    [[0.76]] [[0.76]]
    """
    _min_samples(data, data.nx + 1)
    z, bu = data.z, _known_input(data, B)
    target, reg = z[1:] - bu[:-1], z[:-1]
    return _solve_right(target.T @ reg, reg.T @ reg, "the regressor matrix sum z_k z_k'")


def a_instrumental(data, B=None, estimate_B=False):
    """:math:`\\hat A_{IV}` with instrument :math:`\\phi_k = z_{k-1}` (Eqs. 5.9-5.11).

    Parameters
    ----------
    data : IdentificationData
    B : array_like, shape (nx, nu), optional
        Known input matrix (the thesis's Section 7.2 setting); its term is subtracted.
    estimate_B : bool, default False
        Estimate ``A`` and ``B`` jointly, with regressor :math:`[z_k; u_k]` and instrument
        :math:`[z_{k-1}; u_k]` (the input is its own instrument, being independent of the noise).

    Returns
    -------
    A : ndarray, shape (nx, nx)
        Alone, or as the tuple ``(A, B)`` with ``B`` of shape (nx, nu) when ``estimate_B``.

    Raises
    ------
    ValueError
        Fewer than ``nx + nu + 2`` samples, a missing, unexpected or wrongly shaped ``B``, or
        ``estimate_B`` without an input.
    InstrumentError
        When :math:`\\sum z_k\\phi_k^\\top` is singular (z not exciting).

    Examples
    --------
    The instrument removes the bias of least squares (compare :func:`a_least_squares`):

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 20000, 1.0, np.random.default_rng(0))
    >>> print(np.round(a_instrumental(data), 2), np.round(a_least_squares(data), 2))  # truth 0.9
    [[0.91]] [[0.76]]
    """
    _min_samples(data, data.nx + data.nu + 2)
    z = data.z
    if estimate_B:
        if data.nu == 0:
            raise ValueError("estimate_B=True needs an input u in the dataset")
        reg = np.hstack([z[1:-1], data.u[1:-1]])  # [z_k; u_k], k = 1..N-2
        inst = np.hstack([z[:-2], data.u[1:-1]])  # [z_{k-1}; u_k]
        theta = _solve_right(z[2:].T @ inst, reg.T @ inst, "the instrument matrix sum [z_k; u_k][z_(k-1); u_k]'")
        return theta[:, :data.nx], theta[:, data.nx:]
    bu = _known_input(data, B)
    target = z[2:] - bu[1:-1]  # z_{k+1} - B u_k, k = 1..N-2
    reg, inst = z[1:-1], z[:-2]
    return _solve_right(target.T @ inst, reg.T @ inst, "the instrument matrix sum z_k z_(k-1)'")


def c_least_squares(data):
    """:math:`\\hat C_{LS}` (Eq. 5.16a): regress :math:`y_k` on :math:`z_k`. Biased, see (5.16d).

    Returns
    -------
    ndarray, shape (ny, nx)

    Raises
    ------
    ValueError
        With fewer than ``nx + 1`` samples.
    InstrumentError
        When :math:`\\sum z_k z_k^\\top` is singular or nearly so.

    Examples
    --------
    The scalar model ``A = 0.9``, ``C = 1``, ``Q = R = 1`` with state noise ``Sigma_e = 1``: the
    stationary state variance is :math:`P_x = 1/(1 - 0.81)` and least squares shrinks both
    estimates by :math:`\\Sigma_e/(P_x + \\Sigma_e)`.

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 20000, 1.0, np.random.default_rng(0))
    >>> _, bias_C = least_squares_bias([[0.9]], [[1.0]], [[1.0]], [[1.0]])
    >>> print(np.round(c_least_squares(data), 2), np.round(1.0 + bias_C, 2))
    [[0.84]] [[0.84]]
    """
    _min_samples(data, data.nx + 1)
    return _solve_right(data.y.T @ data.z, data.z.T @ data.z, "the regressor matrix sum z_k z_k'")


def c_instrumental(data):
    """:math:`\\hat C_{IV}` with instrument :math:`\\phi_k = z_{k-1}` (Eqs. 5.17-5.19).

    Returns
    -------
    ndarray, shape (ny, nx)

    Raises
    ------
    ValueError
        With fewer than ``nx + 2`` samples.
    InstrumentError
        When :math:`\\sum z_k\\phi_k^\\top` is singular or nearly so.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 20000, 1.0, np.random.default_rng(0))
    >>> print(np.round(c_instrumental(data), 2), np.round(c_least_squares(data), 2))
    [[1.]] [[0.84]]
    """
    _min_samples(data, data.nx + 2)
    y, z = data.y[1:], data.z
    return _solve_right(y.T @ z[:-1], z[1:].T @ z[:-1], "the instrument matrix sum z_k z_(k-1)'")


def least_squares_bias(A, C, Q, Sigma_e):
    """Asymptotic bias of :math:`\\hat A_{LS}` and :math:`\\hat C_{LS}` (Eqs. 5.8d, 5.16d, 5.7, 5.15).

    As :math:`N \\to \\infty` the sums in (5.8d) become moments:
    :math:`\\hat A_{LS} - A \\to \\Sigma_{\\eta z}\\Sigma_z^{-1} = -A\\Sigma_e(P_x + \\Sigma_e)^{-1}` and
    :math:`\\hat C_{LS} - C \\to -C\\Sigma_e(P_x + \\Sigma_e)^{-1}`, with :math:`P_x` the stationary
    state covariance (:math:`P_x = A P_x A^\\top + Q`, no input, ``G = I``).

    Parameters
    ----------
    A : array_like, shape (nx, nx)
        Stable.
    C : array_like, shape (ny, nx)
    Q : array_like, shape (nx, nx)
    Sigma_e : array_like, shape (nx, nx)

    Returns
    -------
    bias_A : ndarray, shape (nx, nx)
    bias_C : ndarray, shape (ny, nx)

    Raises
    ------
    ValueError
        When ``A`` has spectral radius at least one.

    Examples
    --------
    For ``A = 0.9``, ``C = 1``, ``Q = 1``, ``Sigma_e = 1``: :math:`P_x = 1/0.19` and the shrink
    factor is :math:`\\Sigma_e/(P_x + \\Sigma_e) = 0.19/1.19`:

    >>> import numpy as np
    >>> bias_A, bias_C = least_squares_bias([[0.9]], [[1.0]], [[1.0]], [[1.0]])
    >>> print(np.round(bias_A, 6), np.round(bias_C, 6), round(-0.9 * 0.19 / 1.19, 6), round(-0.19 / 1.19, 6))
    [[-0.143697]] [[-0.159664]] -0.143697 -0.159664
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    if _checks.spectral_radius(A) >= 1:
        raise ValueError("the stationary bias needs a stable A (spectral radius < 1)")
    Px = sla.solve_discrete_lyapunov(A, np.asarray(Q, dtype=float))
    Sigma_e = np.asarray(Sigma_e, dtype=float)
    Sz = Px + Sigma_e
    shrink = Sigma_e @ np.linalg.inv(Sz)
    return -A @ shrink, -C @ shrink
