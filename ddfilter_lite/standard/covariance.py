"""Noise covariances Q and R by autocovariance least squares (thesis Section 5.2.1).

The direct correlation method (Algorithm 4.2; Odelson, Rajamani and Rawlings 2006) runs a
stable but non-optimal one-step predictor with a user gain ``L`` (Eq. 5.28),

.. math::

    \\hat x^-_{k+1} &= A(\\hat x^-_k + L\\epsilon_k) + B u_k,\\\\
    \\epsilon_k &= y_k - C\\hat x^-_k,

whose prediction error :math:`\\delta_k` obeys :math:`\\delta_{k+1} = \\bar A\\delta_k + w_k - ALv_k`
with :math:`\\bar A = A - ALC` (5.29)-(5.31). The autocovariances of the innovations are then
linear in the unknown covariances (5.33)-(5.35):

.. math::

    P_\\epsilon(0) &= CP_\\delta C^\\top + R,\\\\
    P_\\epsilon(\\tau) &= C\\bar A^{\\tau}P_\\delta C^\\top - C\\bar A^{\\tau-1}ALR,\\\\
    &\\qquad \\tau \\ge 1,

and stacking lags ``0..m-1`` gives :math:`\\mathcal A\\,[\\mathrm{vec}\\,Q;\\ \\mathrm{vec}\\,R] = b`
(5.36)-(5.41) with :math:`\\mathcal A = [\\mathcal D,\\ \\mathcal D(AL\\otimes AL) + (I_{n_y}\\otimes\\Gamma)]`,
:math:`\\mathcal D = (C\\otimes\\mathcal O)(I - \\bar A\\otimes\\bar A)^{-1}`. The sample
autocovariances (5.43) give :math:`\\hat b`; the estimate is the least-squares solution
(5.42), or the constrained one (5.44) with :math:`Q \\succeq 0`, :math:`R \\succeq 0`.

Only the unique (and structurally free) elements of the symmetric ``Q`` and ``R`` are
unknowns: a basis matrix maps them to the vectorized matrices (a duplication matrix for a
full structure). The design matrix's rank tells which elements the data determine
(Section 7.2.1 of the thesis meets a full 3x3 ``Q`` seen through one output).

A unique answer when the data do not decide one. When the design has full column rank the
objective of (5.44) is strictly convex and its optimum is one point. When it is rank
deficient (rank ``r < p``; the aerospace example of Section 7.2 has rank 4 for the 7
unknowns of a full 3x3 ``Q`` and a scalar ``R``), the objective is flat along the null space
of :math:`\\mathcal A` and the optimal set

.. math::

    \\Theta^* = \\{\\theta:\\ & Q(\\theta) \\succeq 0,\\ R(\\theta) \\succeq 0,\\\\
    & \\|\\mathcal A\\theta - \\hat b\\|^2 = \\Phi^*\\}

is a convex set, not a point: which of its points a solver returns depends on its rounding,
hence on the machine, the library versions and, for a solver that reuses its previous
factorization, on what it solved before. The rule used instead (``selection="min-norm"``)
adds a small penalty on the null-space component of the unknowns,

.. math::

    \\hat\\theta &= \\arg\\min_{Q(\\theta)\\succeq 0,\\ R(\\theta)\\succeq 0}\\;
    \\frac{\\|\\mathcal A\\theta - \\hat b\\|^2}{\\|\\hat b\\|^2}\\\\
    &\\quad {}+ \\rho\\,\\frac{\\|N^\\top\\theta\\|^2}{\\|\\theta_{LS}\\|^2},\\\\
    \\rho &= 10^{-6},

where the columns of :math:`N` are an orthonormal basis of the null space of
:math:`\\mathcal A` (from its SVD; :math:`NN^\\top` does not depend on the basis chosen) and
:math:`\\theta_{LS}` is the minimum-norm unconstrained solution (5.42). Properties:

* unique: the Hessian :math:`2(\\mathcal A^\\top\\mathcal A/\\|\\hat b\\|^2 + \\rho NN^\\top/\\|\\theta_{LS}\\|^2)`
  is positive definite, so the problem is strongly convex;
* directions the data determine are not penalised: when :math:`\\theta_{LS}` is positive
  semidefinite, :math:`\\hat\\theta = \\theta_{LS}` exactly;
* near-optimal: its ALS objective exceeds :math:`\\Phi^*` by at most
  :math:`\\rho\\|N^\\top\\theta_{mn}\\|^2\\|\\hat b\\|^2/\\|\\theta_{LS}\\|^2`, where :math:`\\theta_{mn}` is the
  point of :math:`\\Theta^*` of least Euclidean norm (the free elements stacked, each
  off-diagonal element once), and as :math:`\\rho \\to 0` it tends to :math:`\\theta_{mn}`.

In words: among the covariances that fit the autocovariances as well as the data allow,
the one with the smallest undetermined part. The penalty is a Tikhonov term restricted to
the null space, in the spirit of the trace penalty that Rajamani and Rawlings's ALS
offers (a trace penalty alone is linear, so it does not in general make the optimum unique). When the
design has full rank nothing changes: the problem solved is (5.44) itself. The result
says which case applied (:attr:`ALSResult.selection`) next to the identifiability report
(:meth:`ALSResult.identifiability_report`); ``selection="solver"`` returns the solver's
point of :math:`\\Theta^*` instead, for comparison.

Solving paths: when both structures are diagonal, positive semidefiniteness is
non-negativity and the constrained problem is a non-negative least-squares problem
(:func:`scipy.optimize.nnls`); otherwise a semidefinite programme handed to Clarabel in
its own conic form (built here from the design, without a modelling layer). The penalty
enters either path as extra rows of the design with target zero. No state is kept
between solves: each builds its problem and a fresh solver that starts cold, so a solve
never depends on what the process solved before (a solver kept and re-solved would start
from its previous factorization, and the rounding would then change).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import nnls

from ddfilter_lite import _checks
from ddfilter_lite.foundations.kalman import solve_filter_dare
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
    "NULL_PENALTY",
    "SELECTIONS",
]

#: Default number of lags m (0..m-1) of the innovation autocovariance.
DEFAULT_LAGS = 15

#: Weight :math:`\\rho` of the null-space penalty of the minimum-norm rule (objective in units
#: of :math:`\\|\\hat b\\|^2`, unknowns in units of :math:`\\|\\theta_{LS}\\|`). On the aerospace
#: example it raises the ALS objective by a median 2e-7 and at most 1.4e-4 of its value (40
#: replicas), far below its sampling noise, and is large enough for the solver to resolve the
#: unique minimiser (to a median 4e-6 and at most 8e-4 relative to a 1e-13 solve).
NULL_PENALTY = 1e-6

#: Clarabel's settings, tried in order until one ends optimal: tight tolerances first (the
#: null-space penalty makes the objective nearly flat in some directions, so the rule needs
#: them to be resolved; "optimal_inaccurate" then means within 1e-10), then the 1e-10
#: tolerances with Clarabel's default reduced tolerances.
SOLVER_ATTEMPTS = (
    dict(tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12,
         reduced_tol_gap_abs=1e-10, reduced_tol_gap_rel=1e-10, reduced_tol_feas=1e-10),
    dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10),
)

#: The selection rules for a rank-deficient design (see :func:`autocovariance_least_squares`).
SELECTIONS = ("min-norm", "solver")


class ALSSolverError(RuntimeError):
    """The constrained least-squares solver did not return an optimal solution.

    Examples
    --------
    A solver failure is raised, never returned as an estimate; it is a RuntimeError:

    >>> issubclass(ALSSolverError, RuntimeError)
    True
    """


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
        The ``(i, j)`` of each free element, ``i <= j``, in the order of ``theta``
        (column by column of the upper triangle).

    Raises
    ------
    ValueError
        For an unknown structure string, or a mask that is not (n, n), not symmetric, or
        leaves a diagonal element fixed.

    Examples
    --------
    >>> basis, names, pairs = structure_basis("full", 2, "Q")
    >>> basis.shape, names, pairs
    ((4, 3), ['Q[0,0]', 'Q[0,1]', 'Q[1,1]'], [(0, 0), (0, 1), (1, 1)])
    >>> print(basis @ [1.0, 0.5, 2.0])  # vec of [[1, 0.5], [0.5, 2]]
    [1.  0.5 0.5 2. ]
    >>> structure_basis("diagonal", 2, "R")[1]
    ['R[0,0]', 'R[1,1]']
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

    Parameters
    ----------
    A : array_like, shape (nx, nx)
    C : array_like, shape (ny, nx)

    Returns
    -------
    L : ndarray, shape (nx, ny)
        Filter form, :math:`P C^\\top (C P C^\\top + I)^{-1}` with ``P`` the DARE solution;
        the predictor-form gain of (5.28) is ``A @ L``.

    Examples
    --------
    For a random walk read once per step (``A = C = 1``) the gain is that of ``Q = R = 1``,
    :math:`(\\sqrt 5 - 1)/2`:

    >>> import numpy as np
    >>> print(np.round(default_predictor_gain([[1.0]], [[1.0]]), 6), round(float(np.sqrt(5) - 1) / 2, 6))
    [[0.618034]] 0.618034
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    P = solve_filter_dare(A, C, np.eye(A.shape[0]), np.eye(C.shape[0]))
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

    Parameters
    ----------
    A : array_like, shape (nx, nx)
    C : array_like, shape (ny, nx)
    L : array_like, shape (nx, ny)
        Filter-form gain (the predictor's correction is ``A L``).
    y : array_like, shape (N, ny)
    u : array_like, shape (N, nu), optional
    B : array_like, shape (nx, nu), optional
        Needed when ``u`` is given.
    x0 : array_like, shape (nx,), optional
        :math:`\\hat x^-_0` (default zero).

    Returns
    -------
    ndarray, shape (N, ny)

    Raises
    ------
    ValueError
        When ``L`` does not stabilize ``A - A L C``.

    Examples
    --------
    With ``A = 0.9`` and ``L = 0.5`` the predictor's first prediction after reading 1 is
    ``0.9 * 0.5 * 1``:

    >>> import numpy as np
    >>> print(innovations([[0.9]], [[1.0]], [[0.5]], np.array([[1.0], [0.0]])).ravel())
    [ 1.   -0.45]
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

    Parameters
    ----------
    eps : ndarray, shape (N, ny)
    m : int
        Number of lags, ``m <= N``.

    Returns
    -------
    ndarray, shape (m, ny, ny)
        Entry ``tau`` is :math:`\\hat P_\\epsilon(\\tau)`.

    Examples
    --------
    >>> import numpy as np
    >>> print(sample_autocovariances(np.array([[1.0], [-1.0], [1.0], [-1.0]]), 2).ravel())
    [ 1. -1.]
    """
    n = eps.shape[0]
    return np.array([eps[tau:].T @ eps[: n - tau] / (n - tau) for tau in range(m)])


def _vec(M):
    return M.reshape(-1, order="F")


def als_design(A, C, L, m):
    """The design matrix :math:`\\mathcal A` of (5.36) for ``[vec Q; vec R]`` (full, column-major vec).

    Its rows are ``vec`` of the stacked autocovariances
    :math:`[P_\\epsilon(0); \\dots; P_\\epsilon(m-1)]` (shape ``(m ny, ny)``), Eq. (5.41).

    Parameters
    ----------
    A : array_like, shape (nx, nx)
    C : array_like, shape (ny, nx)
    L : array_like, shape (nx, ny)
        Filter-form gain of the predictor (5.28).
    m : int
        Number of lags.

    Returns
    -------
    ndarray, shape (m ny ny, nx nx + ny ny)
        Columns for ``vec Q`` then ``vec R``.

    Raises
    ------
    ValueError
        When ``L`` does not stabilize ``A - A L C``.

    Examples
    --------
    The design maps the true ``[vec Q; vec R]`` onto the population autocovariances of the
    innovations, computed independently from the error system's Lyapunov equation:

    >>> import numpy as np
    >>> from ddfilter_lite.standard import innovation_autocovariances
    >>> A, C, L = [[0.9]], [[1.0]], [[0.3]]
    >>> design = als_design(A, C, L, 4)
    >>> acf = innovation_autocovariances(A, C, [[2.0]], [[0.5]], L, 4)
    >>> bool(np.allclose(design @ [2.0, 0.5], acf.ravel()))
    True
    """
    A = np.asarray(A, dtype=float)
    C = np.asarray(C, dtype=float)
    L = np.asarray(L, dtype=float)
    nx, ny = A.shape[0], C.shape[0]
    A_bar, _ = _check_gain(A, C, L)
    AL = A @ L
    blocks = [C]  # C A_bar^t, t = 0 .. m-1, each from the previous one
    for _ in range(1, m):
        blocks.append(blocks[-1] @ A_bar)
    O = np.vstack(blocks)  # (5.38)
    Gamma = np.vstack([np.eye(ny)] + [-blk @ AL for blk in blocks[:-1]])  # (5.39)
    D = _kron(C, O) @ np.linalg.inv(np.eye(nx * nx) - _kron(A_bar, A_bar))  # (5.37)
    return np.hstack([D, D @ _kron(AL, AL) + _kron(np.eye(ny), Gamma)])  # (5.36)


def _kron(a, b):
    """The Kronecker product of two matrices, entry for entry :func:`numpy.kron` (the same products).

    Written with one broadcast product: ``numpy.kron`` spent some 80 microseconds per call
    on these small matrices in its general n-dimensional set-up.
    """
    (p, q), (r, t) = a.shape, b.shape
    return (a[:, None, :, None] * b[None, :, None, :]).reshape(p * r, q * t)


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
    selection : str
        How the returned point was chosen: ``"unique"`` (the design has full column rank, so
        (5.44) has one optimum and no rule was needed), ``"min-norm"`` (rank deficient: (5.44)
        with the null-space penalty, whose unique solution is the optimal point with the
        smallest undetermined part; see the module docstring) or
        ``"solver"`` (rank deficient, no rule asked for: the solver's point).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> y = simulate(model, 5000, np.random.default_rng(0)).y
    >>> res = autocovariance_least_squares([[0.9]], [[1.0]], y, q_structure="diagonal", r_structure="diagonal")
    >>> res.names, res.method, res.fully_identifiable, res.selection
    (['Q[0,0]', 'R[0,0]'], 'nnls', True, 'unique')
    >>> res.identifiability_report()
    'ALS design rank 2 for 2 unknowns; every unknown is identifiable, the constrained optimum is unique'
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
    selection: str = "unique"

    @property
    def fully_identifiable(self):
        """Whether the design has full column rank: the data determine every unknown (a bool)."""
        return self.rank == self.n_params

    def identifiability_report(self):
        """One line of text (a str): rank, the unknowns the data do not determine, and the selection rule applied."""
        free = [nm for nm, ok in self.identifiable.items() if not ok]
        text = f"ALS design rank {self.rank} for {self.n_params} unknowns"
        if not free:
            return text + "; every unknown is identifiable, the constrained optimum is unique"
        return (text + f"; not determined by the data: {', '.join(free)}; "
                + {"min-norm": "returned the optimal (Q, R) with the smallest undetermined part (minimum-norm rule)",
                   "solver": "returned the solver's optimal point (no selection rule)"}[self.selection])


def _svec_rows(pairs, n):
    """Rows of Clarabel's PSD-triangle vector of the symmetric matrix whose free elements are ``pairs``.

    Clarabel's cone ``PSDTriangleConeT(n)`` holds the upper triangle column by column,
    off-diagonal entries times :math:`\\sqrt 2` (so the vector's norm is the Frobenius
    norm). Returns the dense ``(n (n + 1) / 2, len(pairs))`` map from the free elements
    (in the order of ``pairs``) to that vector.
    """
    index = {}
    for j in range(n):
        for i in range(j + 1):
            index[(i, j)] = len(index)
    S = np.zeros((len(index), len(pairs)))
    for col, (i, j) in enumerate(pairs):
        a, b = min(i, j), max(i, j)
        S[index[(a, b)], col] = 1.0 if a == b else math.sqrt(2.0)
    return S


def _clarabel_sdp(design, target, q_pairs, r_pairs, nx, ny, what):
    """Solve :math:`\\min_\\theta \\|D\\theta - t\\|^2` s.t. :math:`Q(\\theta) \\succeq 0, R(\\theta) \\succeq 0` with Clarabel.

    The problem goes to Clarabel in its own form, :math:`\\min \\tfrac12 x^\\top P x` s.t.
    :math:`Ax + s = b`, :math:`s \\in K`, with :math:`x = (\\theta, z)`, the residual
    :math:`z = D\\theta - t` as an equality (zero cone), :math:`P = \\mathrm{diag}(0, 2I)`, and one
    PSD-triangle cone for each of ``Q`` and ``R``. This is the conic form a modelling layer
    (cvxpy) builds for a sum of squares, written once here: cvxpy spent about 30 ms per
    solve canonicalizing it, against 1-4 ms for the solve itself.

    Every call builds a fresh solver and starts it cold, so the answer is a function of the
    data alone (never of what the process solved before). Tries the settings of
    :data:`SOLVER_ATTEMPTS` in order and keeps the first that ends ``Solved`` (status
    ``"optimal"``) or ``AlmostSolved`` (Clarabel's reduced tolerances: ``"optimal_inaccurate"``).

    Returns ``(theta, status)``; raises :class:`ALSSolverError` when every attempt fails.
    """
    import clarabel

    n_rows, n_theta = design.shape
    pq = len(q_pairs)
    P = _csc(np.diag(np.concatenate([np.zeros(n_theta), np.full(n_rows, 2.0)])))
    S_q = np.zeros((nx * (nx + 1) // 2, n_theta))
    S_q[:, :pq] = _svec_rows(q_pairs, nx)
    S_r = np.zeros((ny * (ny + 1) // 2, n_theta))
    S_r[:, pq:] = _svec_rows(r_pairs, ny)
    zeros = lambda rows: np.zeros((rows, n_rows))
    A = _csc(np.block([[design, -np.eye(n_rows)], [-S_q, zeros(S_q.shape[0])], [-S_r, zeros(S_r.shape[0])]]))
    b = np.concatenate([target, np.zeros(S_q.shape[0] + S_r.shape[0])])
    q = np.zeros(n_theta + n_rows)
    cones = [clarabel.ZeroConeT(n_rows), clarabel.PSDTriangleConeT(nx), clarabel.PSDTriangleConeT(ny)]
    statuses = {clarabel.SolverStatus.Solved: "optimal", clarabel.SolverStatus.AlmostSolved: "optimal_inaccurate"}
    errors = []
    for attempt in SOLVER_ATTEMPTS:
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        for key, value in attempt.items():
            setattr(settings, key, value)
        try:
            solution = _clarabel_solve(clarabel.DefaultSolver(P, q, A, b, cones, settings))
        except (RuntimeError, ValueError) as exc:  # Clarabel's own errors (bad data, a panic)
            errors.append(f"{type(exc).__name__}: {exc}")
            continue
        if solution.status in statuses:
            return np.array(solution.x[:n_theta]), statuses[solution.status]
        errors.append(f"status {solution.status}")
    raise ALSSolverError(f"the SDP solver failed on {what}: {'; then '.join(errors)}")


def _csc(M):
    """The nonzeros of the dense matrix ``M`` as a scipy CSC matrix, built from its arrays.

    The same ``data``, ``indices`` and ``indptr`` (int32, rows sorted in each column) as
    ``scipy.sparse.csc_matrix(M)``, without its general conversion path (which, with
    ``block_diag`` for ``P``, took most of the time of a small ALS solve outside the solver).
    """
    from scipy import sparse

    Mt = M.T
    nonzero = Mt != 0
    cols, rows = np.nonzero(nonzero)     # column-major order: by column, rows ascending
    indptr = np.zeros(M.shape[1] + 1, dtype=np.int32)
    np.cumsum(np.count_nonzero(nonzero, axis=1), out=indptr[1:])
    return sparse.csc_matrix((Mt[cols, rows], rows.astype(np.int32), indptr), shape=M.shape)


def _clarabel_solve(solver):
    """``solver.solve()`` (one place, so a test can replace it to simulate a breakdown)."""
    return solver.solve()


def _unpack(theta, pairs, n):
    M = np.zeros((n, n))
    for value, (i, j) in zip(theta, pairs):
        M[i, j] = M[j, i] = value
    return M


def autocovariance_least_squares(A, C, y, L=None, m=DEFAULT_LAGS, u=None, B=None,
                                 q_structure="full", r_structure="full", burn_in=None, method="auto",
                                 selection="min-norm"):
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
    selection : {"min-norm", "solver"}, default "min-norm"
        What to return when the design is rank deficient and (5.44) has a set of optimal
        ``(Q, R)``: ``"min-norm"`` the unique solution of (5.44) with the null-space penalty
        (see the module docstring: the optimal point with the smallest undetermined part,
        to within the penalty's weight :data:`NULL_PENALTY`); ``"solver"`` whichever optimal
        point the solver stops at (not a function of the data alone; kept for comparisons).
        No effect when the design has full column rank.

    Returns
    -------
    ALSResult

    Raises
    ------
    ValueError
        Bad shapes, NaN or inf data, constant data (an output that never changes: no
        autocovariance to fit, so Q and R cannot be determined), a non-stabilizing ``L``, fewer
        samples than the lags need (at least ``2 m`` innovations after the burn-in), a bad structure, an
        unknown ``method`` or ``selection``, or ``method="nnls"`` with a non-diagonal structure.
    ALSSolverError
        When the constrained solver fails; no estimate is returned then.

    Examples
    --------
    The scalar model ``A = 0.9``, ``C = 1`` with ``Q = 1`` and ``R = 1``, 50 000 outputs:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> y = simulate(model, 50000, np.random.default_rng(0)).y
    >>> res = autocovariance_least_squares([[0.9]], [[1.0]], y)
    >>> print(np.round(res.Q, 1), np.round(res.R, 1))
    [[1.]] [[1.]]
    """
    if selection not in SELECTIONS:
        raise ValueError(f"selection must be one of {SELECTIONS}; got {selection!r}")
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
    rank, null, identifiable, condition = _identifiability(design, names)
    theta_ls = np.linalg.lstsq(design, b, rcond=None)[0]  # (5.42), minimum norm if rank deficient
    pq = len(q_pairs)
    Q_ls, R_ls = _unpack(theta_ls[:pq], q_pairs, nx), _unpack(theta_ls[pq:], r_pairs, ny)
    diagonal = all(i == j for i, j in q_pairs + r_pairs)
    if method == "auto":
        method = "nnls" if diagonal else "sdp"
    if method not in ("nnls", "sdp"):
        raise ValueError(f"method must be 'auto', 'nnls' or 'sdp'; got {method!r}")
    constant = [j for j in range(ny) if y.shape[0] and np.ptp(y[:, j]) == 0]
    if constant:
        raise ValueError(f"y is constant in column(s) {constant}: constant data carry no autocovariance, so ALS "
                         "cannot determine Q and R from them")
    Q, R, status, rule = _estimate(design, b, q_pairs, r_pairs, nx, ny, method, selection, rank, null, theta_ls)
    return ALSResult(Q=Q, R=R, Q_ls=Q_ls, R_ls=R_ls, method=method, names=names, rank=rank,
                     n_params=len(names), condition=condition, identifiable=identifiable,
                     design=design, b=b, L=L, m=m, n_used=eps.shape[0], burn_in=burn_in, solver_status=status,
                     selection=rule)


def _solve_constrained(design, b, q_pairs, r_pairs, nx, ny, method):
    """Solve (5.44) for ``design, b`` by the NNLS path (diagonal structures only) or the SDP.

    The data are scaled by :math:`\\|\\hat b\\|` so that the solver sees an O(1) objective.
    """
    scale = max(np.linalg.norm(b), 1e-300)
    pq = len(q_pairs)
    if method == "nnls":
        if not all(i == j for i, j in list(q_pairs) + list(r_pairs)):
            raise ValueError("method='nnls' needs diagonal structures for Q and R (PSD = non-negative)")
        theta, _ = nnls(design / scale, b / scale)
        return _unpack(theta[:pq], q_pairs, nx), _unpack(theta[pq:], r_pairs, ny), "optimal"
    if method == "sdp":
        value, status = _clarabel_sdp(design / scale, b / scale, q_pairs, r_pairs, nx, ny,
                                      "the constrained ALS problem (5.44)")
        return _psd_part(_unpack(value[:pq], q_pairs, nx)), _psd_part(_unpack(value[pq:], r_pairs, ny)), status
    raise ValueError(f"method must be 'auto', 'nnls' or 'sdp'; got {method!r}")


def _psd_part(M):
    """Symmetrize; if an eigenvalue is negative (by the solver's tolerance), set it to zero.

    An interior-point solver meets ``M >> 0`` only to its tolerance (eigenvalues of -1e-13
    occur), which a model that checks its covariances rejects. Matrices that are already
    positive semidefinite are returned unchanged (bit for bit, once symmetric).
    """
    M = _checks.symmetrize(M)
    w, V = np.linalg.eigh(M)
    if w.min() >= 0:
        return M
    M = (V * np.maximum(w, 0.0)) @ V.T
    return _checks.symmetrize(M)


def _identifiability(design, names):
    """Rank, null-space basis, per-unknown identifiability and condition number of the design."""
    _, sv, Vt = np.linalg.svd(design, full_matrices=True)
    tol = 1e-9 * sv[0] if sv.size and sv[0] > 0 else 1e-300
    rank = int(np.sum(sv > tol))
    null = Vt[rank:].T
    identifiable = {nm: bool(np.linalg.norm(null[i]) < 1e-6) for i, nm in enumerate(names)}
    condition = float(sv[0] / sv[-1]) if rank == len(names) else math.inf
    return rank, null, identifiable, condition


def _estimate(design, b, q_pairs, r_pairs, nx, ny, method, selection, rank, null, theta_ls):
    """The constrained estimate (5.44) with the selection rule; returns ``Q, R, status, rule``.

    ``rank``, ``null`` and ``theta_ls`` are the design's rank, null-space basis
    (:func:`_identifiability`) and least-squares solution (5.42), computed once by the caller.
    """
    rule = "unique" if rank == design.shape[1] else selection
    if rule == "min-norm":  # rank deficient: (5.44) plus the null-space penalty, a strongly convex problem
        rows = _penalty_rows(design, b, null, theta_ls)
        design, b = np.vstack([design, rows]), np.concatenate([b, np.zeros(len(rows))])
    Q, R, status = _solve_constrained(design, b, q_pairs, r_pairs, nx, ny, method)
    return Q, R, status, rule


def _theta(Q, R, q_pairs, r_pairs):
    """The free elements of ``Q`` and ``R`` as one vector (the unknowns of the design)."""
    return np.array([Q[i, j] for i, j in q_pairs] + [R[i, j] for i, j in r_pairs])


def _penalty_rows(design, b, null, theta_ls, rho=NULL_PENALTY):
    """Rows appended to the design (target 0) that add :math:`\\rho\\|N^\\top\\theta\\|^2/s^2` to the objective.

    The constrained solvers scale design and target by :math:`\\|\\hat b\\|`; these rows are
    built so that after that scaling the objective is exactly (see the module docstring)
    :math:`\\|\\mathcal A\\theta - \\hat b\\|^2/\\|\\hat b\\|^2 + \\rho\\|N^\\top\\theta\\|^2/s^2`,
    :math:`s = \\|\\theta_{LS}\\|`.
    """
    s = max(float(np.linalg.norm(theta_ls)), 1e-300)
    return math.sqrt(rho) * max(np.linalg.norm(b), 1e-300) / s * null.T
