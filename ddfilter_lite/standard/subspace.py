"""Subspace identification of (A, B, C) and a stochastic realization from (y, u): N4SID.

The thesis's first future development: estimate ``B`` instead of taking it as known, with a
subspace method. N4SID (Van Overschee and De Moor 1994; 1996, Sec. 4.3) identifies from
inputs and outputs alone the *innovation form*

.. math::

    \\xi_{k+1} &= A_s\\xi_k + B_s u_k + K_p\\epsilon_k,\\\\
    y_k &= C_s\\xi_k + \\epsilon_k,

in a state basis of its own (:math:`\\xi = T^{-1}x` for an unknown :math:`T`). With ``i`` block
rows, the block Hankel matrices of past and future inputs and outputs (:math:`U_p, U_f, Y_p, Y_f`,
:math:`W_p = [U_p; Y_p]`) give the oblique projection :math:`\\mathcal O_i = Y_f/_{U_f}W_p`
(computed from one LQ factorization, never an ``N x N`` matrix); its SVD gives the extended
observability matrix :math:`\\Gamma_i = U_nS_n^{1/2}` and the Kalman-filter states
:math:`\\hat X_i = \\Gamma_i^+\\mathcal O_i`, :math:`\\hat X_{i+1} = \\Gamma_{i-1}^+\\mathcal O_{i+1}`. Least
squares on :math:`\\hat X_{i+1} = A_s\\hat X_i + B_sU_{i|i} + \\rho_w`, :math:`Y_{i|i} = C_s\\hat X_i + \\rho_v`
gives the matrices, and the residual covariances ``Q``, ``S``, ``R`` the stochastic part: the
**predictor-form** gain :math:`K_p = (A_sPC_s^\\top + S)(C_sPC_s^\\top + R)^{-1}` from the Riccati
equation with the cross-covariance ``S``. The thesis's model has no direct term
(:math:`y_k = Cx_k + v_k`), and none is estimated.

The book's own implementation: the maintained package ``nfoursid`` (1.0.2) was tried first. Its
state step takes a full SVD of a matrix with ``N`` columns, so its memory grows as ``N**2``
(a run with ``N = 50 000`` was killed on a 24 GiB machine) and one fit of ``N = 200`` samples
took 1.3 s, too slow for 1000 replicas; it also always estimates a direct term ``D``.

To filter the desired variable ``z = x`` the filter must be written in the true state's
basis; :func:`subspace_filter` estimates the change of basis from the identification set,
where ``z`` is measured: it runs the identified filter over the data and regresses ``z`` on
its filtered state, :math:`z_k \\approx H\\hat\\xi_{k|k}` (least squares; the regressor is a
function of ``y`` and ``u`` only, so the noise of ``z`` does not bias it). The result is the
reference equation (6.18) of the model :math:`(HA_sH^{-1}, HB_s, C_sH^{-1})` with the
filter-form gain :math:`HK_f`, :math:`K_f = A_s^{-1}K_p`: the gain comes straight from the
identified innovation form, with no ALS step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ddfilter_lite import _checks
from ddfilter_lite.foundations.kalman import SteadyStateFilter
from ddfilter_lite.standard.identification import IdentificationData

__all__ = ["SubspaceModel", "subspace_identification", "subspace_filter", "SubspaceFilter"]


@dataclass(frozen=True)
class SubspaceModel:
    """An innovation-form model identified by :func:`subspace_identification` (its own state basis).

    Attributes
    ----------
    A, B, C : ndarray
        :math:`A_s, B_s, C_s`.
    D : ndarray
        Zero: no direct term is estimated (the thesis's model has none).
    Q, R, S : ndarray
        Covariances of the state residuals, the output residuals, and their cross-covariance.
    K_pred : ndarray, shape (nx, ny)
        Predictor-form Kalman gain :math:`K_p` of the realization (``x_{k+1|k} = A x_{k|k-1} + ... + K_p e_k``).
    singular_values : ndarray
        Of the oblique projection :math:`\\mathcal O_i`, largest first: their drop tells the order.
    block_rows : int

    Examples
    --------
    The state basis is arbitrary, but the pole and the Markov parameter ``C B`` are not:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], B=[[1.0]], C=[[1.0]], Q=[[0.5]], R=[[0.5]]))
    >>> u = np.random.default_rng(1).normal(size=(5000, 1))
    >>> tr = simulate(model, 5000, np.random.default_rng(0), u=u)
    >>> sm = subspace_identification(tr.y, u, 1)
    >>> sm.nx, sm.block_rows, round(float(sm.A[0, 0]), 1), round(float((sm.C @ sm.B)[0, 0]), 1)
    (1, 10, 0.9, 1.0)
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    S: np.ndarray
    K_pred: np.ndarray
    singular_values: np.ndarray
    block_rows: int

    @property
    def nx(self):
        """The model order."""
        return self.A.shape[0]

    def steady_filter(self):
        """The reference equation (6.18) of this model in its own basis (filter-form gain ``K_filter``)."""
        Kf = self.K_filter
        IKC = np.eye(self.nx) - Kf @ self.C
        return SteadyStateFilter(IKC @ self.A, Kf, IKC @ self.B if self.B.shape[1] else None)

    @property
    def K_filter(self):
        """Filter-form gain :math:`K_f = A^{-1}K_p`, shape (nx, ny), the gain of the filtered estimate.

        Raises ``ValueError`` when ``A`` is singular.
        """
        try:
            return np.linalg.solve(self.A, self.K_pred)
        except np.linalg.LinAlgError:
            raise ValueError("the identified A is singular: the filter-form gain A^-1 K_p is undefined") from None


def _hankel(x, first, rows, cols):
    """Block Hankel matrix: block row ``r`` holds ``x[first + r : first + r + cols].T``."""
    return np.vstack([x[first + r: first + r + cols].T for r in range(rows)])


def _oblique(uf, wp, yf):
    """:math:`Y_f /_{U_f} W_p` from the LQ factorization of ``[U_f; W_p; Y_f]`` (Van Overschee-De Moor 1996, 2.1)."""
    m, p = uf.shape[0], wp.shape[0]
    R = np.linalg.qr(np.vstack([uf, wp, yf]).T, mode="r")        # [U_f; W_p; Y_f] = L Q', L = R'
    L = R.T
    L22 = L[m:m + p, m:m + p]
    L32 = L[m + p:, m:m + p]
    return L32 @ np.linalg.pinv(L22) @ wp


def subspace_identification(y, u, nx, block_rows=None):
    """Identify an innovation-form model of order ``nx`` from outputs ``y`` and inputs ``u`` (N4SID).

    Parameters
    ----------
    y : array_like, shape (N, ny)
        Time first; a 1-D array is one output.
    u : array_like, shape (N, nu) or None
        Time first; a 1-D array is one input.
    nx : int
        The model order.
    block_rows : int, optional
        Block rows ``i`` of the Hankel matrices (default ``max(2 nx, 10)``), ``i ny >= nx``.

    Returns
    -------
    SubspaceModel

    Raises
    ------
    ValueError
        Bad shapes, NaN or inf, too few samples, or an identified model whose Riccati
        equation has no stabilizing solution.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], B=[[1.0]], C=[[1.0]], Q=[[0.5]], R=[[0.5]]))
    >>> u = np.random.default_rng(1).normal(size=(5000, 1))
    >>> tr = simulate(model, 5000, np.random.default_rng(0), u=u)
    >>> sm = subspace_identification(tr.y, u, 1)
    >>> print(np.round(np.abs(np.linalg.eigvals(sm.A)), 1), np.round(sm.C @ sm.B, 1))  # truth 0.9 and C B = 1
    [0.9] [[1.]]
    """
    y = _checks.series(y, "y")
    n, ny = y.shape
    u = np.zeros((n, 0)) if u is None else _checks.series(u, "u")
    if u.shape[0] != n:
        raise ValueError(f"u must have {n} samples like y; got {u.shape[0]}")
    nu = u.shape[1]
    nx = int(nx)
    if nx < 1:
        raise ValueError(f"nx must be at least 1; got {nx}")
    i = max(2 * nx, 10) if block_rows is None else int(block_rows)
    if i < 2 or i * ny < nx + ny:
        raise ValueError(f"block_rows = {i} too small: need block_rows >= 2 and block_rows * ny >= nx + ny")
    j = n - 2 * i + 1
    if j < 2 * i * (nu + ny) + nx:
        raise ValueError(f"too few samples for {i} block rows: N = {n} leaves {j} Hankel columns, "
                         f"need at least {2 * i * (nu + ny) + nx}")
    # O_i = Y_f /_{U_f} W_p and O_(i+1) = Y_f^- /_{U_f^-} W_p^+ (past one block longer)
    U0, Y0 = _hankel(u, 0, 2 * i, j), _hankel(y, 0, 2 * i, j)
    up, uf, yp, yf = U0[: i * nu], U0[i * nu:], Y0[: i * ny], Y0[i * ny:]
    O_i = _oblique(uf, np.vstack([up, yp]), yf)
    O_next = _oblique(uf[nu:], np.vstack([U0[: (i + 1) * nu], Y0[: (i + 1) * ny]]), yf[ny:])
    Us, s, Vt = np.linalg.svd(O_i, full_matrices=False)
    if s[nx - 1] <= 1e-12 * s[0]:
        raise ValueError(f"the data show fewer than nx = {nx} states (singular values {s[:nx + 1]})")
    Gamma = Us[:, :nx] * np.sqrt(s[:nx])
    X = np.linalg.pinv(Gamma) @ O_i                      # states at times i .. i + j - 1
    X_next = np.linalg.pinv(Gamma[:-ny]) @ O_next        # states at times i + 1 .. i + j
    Ui, Yi = uf[:nu], yf[:ny]                             # u_k, y_k for k = i .. i + j - 1
    regress = np.vstack([X, Ui])
    AB = np.linalg.lstsq(regress.T, X_next.T, rcond=None)[0].T
    A, B = AB[:, :nx], AB[:, nx:]
    C = np.linalg.lstsq(X.T, Yi.T, rcond=None)[0].T
    rw = X_next - AB @ regress
    rv = Yi - C @ X
    Q, R, S = rw @ rw.T / j, rv @ rv.T / j, rw @ rv.T / j
    try:
        P = sla.solve_discrete_are(A.T, C.T, _checks.symmetrize(Q), _checks.symmetrize(R), s=S)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"the identified model has no stabilizing Riccati solution: {exc}") from None
    K_pred = np.linalg.solve((C @ P @ C.T + R).T, (A @ P @ C.T + S).T).T
    return SubspaceModel(A, B, C, np.zeros((ny, nu)), Q, R, S, K_pred, s, i)


@dataclass(frozen=True)
class SubspaceFilter:
    """Result of :func:`subspace_filter`: the filter in the desired variable's basis and its pieces.

    Attributes
    ----------
    filter : SteadyStateFilter
        The reference equation (6.18) in the basis of ``z``: ``A1`` :math:`= H(I - K_fC_s)A_sH^{-1}`,
        ``By0`` :math:`= HK_f` (filter form), ``Bu1`` :math:`= H(I - K_fC_s)B_s`.
    model : SubspaceModel
        The identified innovation form, in its own basis.
    H : ndarray, shape (nx, nx)
        The change of basis, :math:`z_k \\approx H\\hat\\xi_{k|k}`.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], B=[[1.0]], C=[[1.0]], Q=[[0.5]], R=[[0.5]]))
    >>> u = np.random.default_rng(1).normal(size=(5000, 1))
    >>> tr = simulate(model, 5000, np.random.default_rng(0), u=u)
    >>> from ddfilter_lite.standard import IdentificationData
    >>> sf = subspace_filter(IdentificationData(tr.y, tr.x + 0.1 * np.random.default_rng(2).normal(size=(5000, 1)), u))
    >>> round(float(sf.A[0, 0]), 1), round(float(sf.B[0, 0]), 1), round(float(sf.C[0, 0]), 1)
    (0.9, 1.0, 1.0)
    """

    filter: SteadyStateFilter
    model: SubspaceModel
    H: np.ndarray

    @property
    def A(self):
        """The identified ``A`` in the desired variable's basis, :math:`HA_sH^{-1}`."""
        return self.H @ self.model.A @ np.linalg.inv(self.H)

    @property
    def B(self):
        """The identified ``B`` in the desired variable's basis, :math:`HB_s`."""
        return self.H @ self.model.B

    @property
    def C(self):
        """The identified ``C`` in the desired variable's basis, :math:`C_sH^{-1}`."""
        return self.model.C @ np.linalg.inv(self.H)


def subspace_filter(data, block_rows=None):
    """The standard solution with (A, B, C) and the gain from N4SID: a filter of the desired variable.

    Parameters
    ----------
    data : IdentificationData
        ``y``, ``u`` identify the model; ``z`` (the noisy state, ``nz = nx``) fixes the basis.
    block_rows : int, optional
        See :func:`subspace_identification`.

    Returns
    -------
    SubspaceFilter
        ``.filter`` is the reference equation (6.18) in the basis of ``z``.

    Raises
    ------
    TypeError
        When ``data`` is not an IdentificationData.
    ValueError
        As :func:`subspace_identification`, when ``A_s`` is singular (no filter-form gain), or
        when the regression of ``z`` on the identified state is rank deficient.

    Examples
    --------
    Compared with the Kalman filter of the true model:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], B=[[1.0]], C=[[1.0]], Q=[[0.5]], R=[[0.5]]))
    >>> u = np.random.default_rng(1).normal(size=(5000, 1))
    >>> tr = simulate(model, 5000, np.random.default_rng(0), u=u)
    >>> from ddfilter_lite.foundations import steady_state_kalman
    >>> from ddfilter_lite.standard import IdentificationData
    >>> sf = subspace_filter(IdentificationData(tr.y, tr.x + 0.1 * np.random.default_rng(2).normal(size=(5000, 1)), u))
    >>> print(np.round(sf.filter.theta, 2), np.round(steady_state_kalman(model).filter.theta, 2))
    [[0.38 0.58 0.4 ]] [[0.36 0.6  0.4 ]]
    """
    if not isinstance(data, IdentificationData):
        raise TypeError(f"data must be an IdentificationData; got {type(data).__name__}")
    u = data.u if data.nu else None
    model = subspace_identification(data.y, u, data.nx, block_rows)
    base = model.steady_filter()
    A1, Kf, Bu1 = base.A1, base.By0, base.Bu1 if data.nu else None
    xi = base.apply(data.y, u)        # filtered state, identified basis
    H = np.linalg.lstsq(xi, data.z, rcond=None)[0].T             # z_k ~ H xi_k
    if np.linalg.matrix_rank(H) < model.nx:
        raise ValueError("the regression of z on the identified state is rank deficient: no change of basis")
    Hinv = np.linalg.inv(H)
    flt = SteadyStateFilter(H @ A1 @ Hinv, H @ Kf, H @ Bu1 if data.nu else None)
    return SubspaceFilter(flt, model, H)
