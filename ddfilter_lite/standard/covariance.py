"""Noise covariances Q and R by autocovariance least squares (thesis Section 5.2.1).

The direct correlation method (Algorithm 4.2; Odelson, Rajamani and Rawlings 2006) runs a
stable but non-optimal one-step predictor with a user gain ``L`` (Eq. 5.28),

.. math::

    \\hat x^-_{k+1} = A(\\hat x^-_k + L\\epsilon_k) + B u_k,\\qquad \\epsilon_k = y_k - C\\hat x^-_k,

whose prediction error :math:`\\delta_k` obeys :math:`\\delta_{k+1} = \\bar A\\delta_k + w_k - ALv_k`
with :math:`\\bar A = A - ALC` (5.29)-(5.31). The autocovariances of the innovations are then
linear in the unknown covariances (5.33)-(5.35):

.. math::

    P_\\epsilon(0) = CP_\\delta C^\\top + R,\\qquad
    P_\\epsilon(\\tau) = C\\bar A^{\\tau}P_\\delta C^\\top - C\\bar A^{\\tau-1}ALR,\\quad \\tau \\ge 1,

and stacking lags ``0..m-1`` gives :math:`\\mathcal A\\,[\\mathrm{vec}\\,Q;\\ \\mathrm{vec}\\,R] = b`
(5.36)-(5.41) with :math:`\\mathcal A = [\\mathcal D,\\ \\mathcal D(AL\\otimes AL) + (I_{n_y}\\otimes\\Gamma)]`,
:math:`\\mathcal D = (C\\otimes\\mathcal O)(I - \\bar A\\otimes\\bar A)^{-1}`. The sample
autocovariances (5.43) give :math:`\\hat b`; the estimate is the least-squares solution
(5.42), or the constrained one (5.44) with :math:`Q \\succeq 0`, :math:`R \\succeq 0`.

Only the unique (and structurally free) elements of the symmetric ``Q`` and ``R`` are
unknowns: a basis matrix maps them to the vectorized matrices (a duplication matrix for a
full structure). The design matrix's rank tells which elements the data determine
(Section 7.2.1 of the thesis meets a full 3x3 ``Q`` seen through one output).

Solving paths: when both structures are diagonal, positive semidefiniteness is
non-negativity and the constrained problem is a non-negative least-squares problem
(:func:`scipy.optimize.nnls`); otherwise a semidefinite programme through cvxpy, compiled
once per problem shape and reused through ``Parameter`` objects.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
from scipy.optimize import nnls

from ddfilter_lite import _checks
from ddfilter_lite.foundations.recursion import state_recursion

__all__ = [
    "ALSResult",
    "ALSSolverError",
    "autocovariance_least_squares",
    "als_design",
    "innovations",
    "sample_autocovariances",
    "structure_basis",
    "default_predictor_gain",
    "DEFAULT_LAGS",
]

#: Default number of lags m (0..m-1) of the innovation autocovariance.
DEFAULT_LAGS = 15


class ALSSolverError(RuntimeError):
    """The constrained least-squares solver did not return an optimal solution."""


def structure_basis(structure, n, name):
    """Free elements of a symmetric ``n x n`` matrix and the basis mapping them to its ``vec``.

    Parameters
    ----------
    structure : {"full", "diagonal"} or array_like of bool, shape (n, n)
        A boolean mask marks the free elements (it must be symmetric); the others are zero.
    n : int
    name : str
        ``"Q"`` or ``"R"``, used in element names and messages.

    Returns
    -------
    basis : ndarray, shape (n * n, p)
        ``vec(M) = basis @ theta`` (column-major ``vec``).
    names : list of str
        ``"Q[i,j]"`` for each free element, ``i <= j``.
    pairs : list of (int, int)
    """
    if isinstance(structure, str):
        if structure == "full":
            mask = np.ones((n, n), dtype=bool)
        elif structure == "diagonal":
            mask = np.eye(n, dtype=bool)
        else:
            raise ValueError(f"{name}_structure must be 'full', 'diagonal' or a boolean mask; got {structure!r}")
    else:
        mask = np.asarray(structure, dtype=bool)
        if mask.shape != (n, n):
            raise ValueError(f"{name}_structure mask must have shape ({n}, {n}); got {mask.shape}")
        if not np.array_equal(mask, mask.T):
            raise ValueError(f"{name}_structure mask must be symmetric")
        if not np.all(np.diag(mask)):
            raise ValueError(f"{name}_structure mask must leave every diagonal element of {name} free")
    pairs = [(i, j) for j in range(n) for i in range(j + 1) if mask[i, j]]
    basis = np.zeros((n * n, len(pairs)))
    for col, (i, j) in enumerate(pairs):
        basis[i + j * n, col] = 1.0  # vec is column-major: entry (i, j) at i + j n
        basis[j + i * n, col] = 1.0
    return basis, [f"{name}[{i},{j}]" for i, j in pairs], pairs


def default_predictor_gain(A, C):
    """A stabilizing filter-form gain ``L`` for (5.28): the Kalman gain for ``Q = I``, ``R = I``.

    Any stabilizing ``L`` makes the ALS estimator unbiased (Section 5.2.1); this one is a
    neutral default that needs no knowledge of the true covariances.
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    P = sla.solve_discrete_are(A.T, C.T, np.eye(A.shape[0]), np.eye(C.shape[0]))
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + np.eye(C.shape[0]))


def _check_gain(A, C, L):
    A_bar = A - A @ L @ C
    rho = _checks.spectral_radius(A_bar)
    if rho >= 1.0:
        raise ValueError(
            f"the predictor gain L is not stabilizing: A - A L C has spectral radius {rho:.4g} >= 1 "
            "(choose L so that the predictor (5.28) is stable)")
    return A_bar, rho


def innovations(A, C, L, y, u=None, B=None, x0=None):
    """Innovations :math:`\\epsilon_k = y_k - C\\hat x^-_k` of the predictor (5.28), vectorized.

    Returns
    -------
    ndarray, shape (N, ny)
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    L = np.asarray(L, dtype=float)
    y = np.asarray(y, dtype=float)
    nx = A.shape[0]
    A_bar, _ = _check_gain(A, C, L)
    v = np.zeros((y.shape[0], nx))
    v[0] = np.zeros(nx) if x0 is None else np.asarray(x0, dtype=float)
    v[1:] = y[:-1] @ (A @ L).T  # x_{k+1} = A_bar x_k + A L y_k + B u_k
    if u is not None and np.size(u):
        v[1:] += np.asarray(u, dtype=float)[:-1] @ np.asarray(B, dtype=float).T
    x_prior = state_recursion(A_bar, v)
    return y - x_prior @ C.T


def sample_autocovariances(eps, m):
    """:math:`\\hat P_\\epsilon(\\tau) = \\frac{1}{N-\\tau}\\sum_i \\epsilon_{i+\\tau}\\epsilon_i^\\top`, ``tau = 0..m-1`` (5.43).

    Returns
    -------
    ndarray, shape (m, ny, ny)
    """
    n = eps.shape[0]
    return np.array([eps[tau:].T @ eps[: n - tau] / (n - tau) for tau in range(m)])


def _vec(M):
    return M.reshape(-1, order="F")


def als_design(A, C, L, m):
    """The design matrix :math:`\\mathcal A` of (5.36) for ``[vec Q; vec R]`` (full, column-major vec).

    Its rows are ``vec`` of the stacked autocovariances
    :math:`[P_\\epsilon(0); \\dots; P_\\epsilon(m-1)]` (shape ``(m ny, ny)``), Eq. (5.41).
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    L = np.asarray(L, dtype=float)
    nx, ny = A.shape[0], C.shape[0]
    A_bar, _ = _check_gain(A, C, L)
    AL = A @ L
    O = np.vstack([C @ np.linalg.matrix_power(A_bar, t) for t in range(m)])  # (5.38)
    Gamma = np.vstack([np.eye(ny)] + [-C @ np.linalg.matrix_power(A_bar, t - 1) @ AL for t in range(1, m)])  # (5.39)
    D = np.kron(C, O) @ np.linalg.inv(np.eye(nx * nx) - np.kron(A_bar, A_bar))  # (5.37)
    return np.hstack([D, D @ np.kron(AL, AL) + np.kron(np.eye(ny), Gamma)])  # (5.36)


@dataclass(frozen=True)
class ALSResult:
    """Estimates and diagnostics of :func:`autocovariance_least_squares`.

    Attributes
    ----------
    Q, R : ndarray
        Constrained estimates (5.44): symmetric positive semidefinite.
    Q_ls, R_ls : ndarray
        Unconstrained least-squares estimates (5.42); may be indefinite.
    method : str
        ``"nnls"`` or ``"sdp"`` (the constrained path taken).
    solver_status : str
        ``"optimal"``, or ``"optimal_inaccurate"`` when the SDP solver stopped short of its
        tolerances (the estimate is returned, and this says so).
    names : list of str
        The unknowns, ``Q[i,j]`` then ``R[i,j]``.
    rank, n_params : int
        Rank of the design matrix and number of unknowns; ``rank < n_params`` means some
        combinations of elements are not determined by the data.
    condition : float
        Condition number of the design matrix (``inf`` when rank deficient).
    identifiable : dict
        Per unknown: whether the data determine it (it is orthogonal to the design's null space).
    design, b : ndarray
        The reduced design matrix (unknowns = free elements) and :math:`\\hat b` (5.40).
    L : ndarray
        The predictor gain used (filter form, Eq. 5.28).
    m, n_used, burn_in : int
        Lags, innovations used, and initial innovations discarded.
    """

    Q: np.ndarray
    R: np.ndarray
    Q_ls: np.ndarray
    R_ls: np.ndarray
    method: str
    names: list
    rank: int
    n_params: int
    condition: float
    identifiable: dict
    design: np.ndarray = field(repr=False)
    b: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)
    m: int = 0
    n_used: int = 0
    burn_in: int = 0
    solver_status: str = "optimal"

    @property
    def fully_identifiable(self):
        return self.rank == self.n_params


class _CompiledSDP:
    """The constrained problem (5.44) for one shape, built once; data enter through Parameters."""

    def __init__(self, n_rows, nx, ny, q_pairs, r_pairs, q_mask, r_mask):
        import cvxpy as cp

        self.Q = cp.Variable((nx, nx), symmetric=True)
        self.R = cp.Variable((ny, ny), symmetric=True)
        theta = cp.hstack([self.Q[i, j] for i, j in q_pairs] + [self.R[i, j] for i, j in r_pairs])
        self.design = cp.Parameter((n_rows, len(q_pairs) + len(r_pairs)))
        self.b = cp.Parameter(n_rows)
        constraints = [self.Q >> 0, self.R >> 0]
        constraints += [self.Q[i, j] == 0 for i in range(nx) for j in range(i, nx) if not q_mask[i, j]]
        constraints += [self.R[i, j] == 0 for i in range(ny) for j in range(i, ny) if not r_mask[i, j]]
        self.problem = cp.Problem(cp.Minimize(cp.sum_squares(self.design @ theta - self.b)), constraints)
        assert self.problem.is_dpp()

    def solve(self, design, b):
        import cvxpy as cp

        self.design.value = design
        self.b.value = b
        try:
            with warnings.catch_warnings():
                # "Solution may be inaccurate" is reported through the status, checked below
                warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
                self.problem.solve(solver=cp.CLARABEL, tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        except cp.error.SolverError as exc:
            raise ALSSolverError(f"the SDP solver failed on the constrained ALS problem (5.44): {exc}") from None
        if self.problem.status not in ("optimal", "optimal_inaccurate") or self.Q.value is None:
            raise ALSSolverError(f"the constrained ALS problem (5.44) was not solved: status {self.problem.status!r}")
        self.status = self.problem.status
        return np.array(self.Q.value), np.array(self.R.value)


_SDP_CACHE: dict = {}


def _mask_key(mask):
    return tuple(map(tuple, np.asarray(mask, dtype=bool)))


def _unpack(theta, pairs, n):
    M = np.zeros((n, n))
    for value, (i, j) in zip(theta, pairs):
        M[i, j] = M[j, i] = value
    return M


def autocovariance_least_squares(A, C, y, L=None, m=DEFAULT_LAGS, u=None, B=None,
                                 q_structure="full", r_structure="full", burn_in=None, method="auto"):
    """Estimate Q and R from outputs ``y`` by autocovariance least squares (Section 5.2.1).

    Parameters
    ----------
    A : array_like, shape (nx, nx)
    C : array_like, shape (ny, nx)
        The (identified) system matrices the predictor uses.
    y : array_like, shape (N, ny)
    L : array_like, shape (nx, ny), optional
        Filter-form gain of the predictor (5.28), stabilizing (``A - A L C`` stable) and in
        general not optimal. Default: :func:`default_predictor_gain`.
    m : int, default 15
        Number of lags ``0..m-1`` in :math:`\\hat b` (5.41).
    u, B : optional
        Input and its known matrix, for the predictor.
    q_structure, r_structure : "full", "diagonal" or boolean mask
        Which elements of ``Q`` and ``R`` are unknown (the others are zero).
    burn_in : int, optional
        Initial innovations to discard (the predictor starts at zero). Default: enough for
        the predictor's transient to decay by a factor 1e-6, at most ``N // 10``.
    method : {"auto", "nnls", "sdp"}
        Constrained path: ``"auto"`` takes NNLS when both structures are diagonal.

    Returns
    -------
    ALSResult

    Raises
    ------
    ValueError
        Bad shapes, NaN or inf data, a non-stabilizing ``L``, or fewer samples than the
        lags need (at least ``2 m`` innovations after the burn-in).
    ALSSolverError
        When the constrained solver fails; no estimate is returned then.
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    y = np.asarray(y, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be square, shape (nx, nx); got {A.shape}")
    nx = A.shape[0]
    if C.ndim != 2 or C.shape[1] != nx:
        raise ValueError(f"C must have shape (ny, {nx}); got {C.shape}")
    ny = C.shape[0]
    if y.ndim != 2 or y.shape[1] != ny:
        raise ValueError(f"y must have shape (N, {ny}) (time first); got {y.shape}")
    for name, arr in (("A", A), ("C", C), ("y", y)):
        _checks.finite(arr, name)
    m = int(m)
    if m < 1:
        raise ValueError(f"m (the number of lags) must be at least 1; got {m}")
    L = default_predictor_gain(A, C) if L is None else np.asarray(L, dtype=float)
    if L.shape != (nx, ny):
        raise ValueError(f"L must have shape ({nx}, {ny}); got {L.shape}")
    A_bar, rho = _check_gain(A, C, L)
    n = y.shape[0]
    if burn_in is None:
        burn_in = 0 if rho < 1e-12 else min(int(math.ceil(math.log(1e-6) / math.log(rho))), n // 10)
    burn_in = int(burn_in)
    if n - burn_in < 2 * m:
        raise ValueError(
            f"too few samples for the requested lags: N = {n} samples ({n - burn_in} after a burn-in of "
            f"{burn_in}) but m = {m} lags need at least {2 * m}")
    eps = innovations(A, C, L, y, u=u, B=B)[burn_in:]
    b = _vec(np.vstack(sample_autocovariances(eps, m)))  # (5.40)-(5.41), (5.43)
    Bq, q_names, q_pairs = structure_basis(q_structure, nx, "Q")
    Br, r_names, r_pairs = structure_basis(r_structure, ny, "R")
    full = als_design(A, C, L, m)
    design = np.hstack([full[:, : nx * nx] @ Bq, full[:, nx * nx:] @ Br])
    names = q_names + r_names
    # identifiability: rank, conditioning, and which unknowns are orthogonal to the null space
    U, s, Vt = np.linalg.svd(design, full_matrices=True)
    tol = 1e-9 * s[0] if s.size and s[0] > 0 else 1e-300
    rank = int(np.sum(s > tol))
    null = Vt[rank:].T
    identifiable = {nm: bool(np.linalg.norm(null[i]) < 1e-6) for i, nm in enumerate(names)}
    condition = float(s[0] / s[-1]) if rank == len(names) else math.inf
    theta_ls = np.linalg.lstsq(design, b, rcond=None)[0]  # (5.42), minimum norm if rank deficient
    pq = len(q_pairs)
    Q_ls, R_ls = _unpack(theta_ls[:pq], q_pairs, nx), _unpack(theta_ls[pq:], r_pairs, ny)
    diagonal = all(i == j for i, j in q_pairs + r_pairs)
    if method == "auto":
        method = "nnls" if diagonal else "sdp"
    Q, R, status = _solve_constrained(design, b, q_pairs, r_pairs, nx, ny, method)
    return ALSResult(Q=Q, R=R, Q_ls=Q_ls, R_ls=R_ls, method=method, names=names, rank=rank,
                     n_params=len(names), condition=condition, identifiable=identifiable,
                     design=design, b=b, L=L, m=m, n_used=eps.shape[0], burn_in=burn_in, solver_status=status)


def _mask(pairs, n):
    mask = np.zeros((n, n), bool)
    for i, j in pairs:
        mask[i, j] = mask[j, i] = True
    return mask


def _solve_constrained(design, b, q_pairs, r_pairs, nx, ny, method):
    """Solve (5.44) by the NNLS path (diagonal structures only) or the cached SDP."""
    scale = max(np.linalg.norm(b), 1e-300)  # an O(1) objective for the solver
    pq = len(q_pairs)
    if method == "nnls":
        if not all(i == j for i, j in list(q_pairs) + list(r_pairs)):
            raise ValueError("method='nnls' needs diagonal structures for Q and R (PSD = non-negative)")
        theta, _ = nnls(design / scale, b / scale)
        return _unpack(theta[:pq], q_pairs, nx), _unpack(theta[pq:], r_pairs, ny), "optimal"
    if method == "sdp":
        q_mask, r_mask = _mask(q_pairs, nx), _mask(r_pairs, ny)
        key = (design.shape[0], nx, ny, _mask_key(q_mask), _mask_key(r_mask))
        if key not in _SDP_CACHE:
            _SDP_CACHE[key] = _CompiledSDP(design.shape[0], nx, ny, q_pairs, r_pairs, q_mask, r_mask)
        problem = _SDP_CACHE[key]
        Q, R = problem.solve(design / scale, b / scale)
        return _checks.symmetrize(Q), _checks.symmetrize(R), problem.status
    raise ValueError(f"method must be 'auto', 'nnls' or 'sdp'; got {method!r}")
