"""The indirect correlation method (ICM) for Q and R: Algorithm 4.1 of the thesis (Mehra 1970).

Like the direct correlation method (ALS, :mod:`~ddfilter_lite.standard.covariance`), the
ICM runs a stable, non-optimal one-step predictor with gain ``L`` (Eq. 4.17),
:math:`\\hat x^-_{k+1} = A(\\hat x^-_k + L\\epsilon_k) + Bu_k`, and reads the noise covariances
off the autocovariances of its innovations :math:`\\epsilon_k = y_k - C\\hat x^-_k`. With
:math:`\\bar A = A - ALC` and :math:`P` the steady covariance of the state prediction error
(the thesis calls it the innovation covariance; see the errata), Eq. (4.19) reads

.. math::

    P_\\epsilon(0) &= CPC^\\top + R,\\\\
    P_\\epsilon(\\tau) &= C\\bar A^{\\tau-1}A\\,(PC^\\top - L P_\\epsilon(0)),\\\\
    &\\qquad \\tau \\ge 1,

and :math:`P` solves the Lyapunov equation (4.20),
:math:`P = \\bar AP\\bar A^\\top + ALRL^\\top A^\\top + Q`. The ICM solves these in three steps
where ALS solves one least-squares problem (hence "indirect"):

1. **PC'** (step 4): stack (4.19) for ``tau = 1 .. m-1`` with :math:`P_\\epsilon(0)` replaced by
   its sample value, :math:`\\mathcal O\\,(PC^\\top) = [\\hat P_\\epsilon(1); \\dots] + \\mathcal O L\\hat P_\\epsilon(0)`,
   :math:`\\mathcal O = [CA;\\ C\\bar AA;\\ \\dots;\\ C\\bar A^{m-2}A]`, and take the least-squares
   :math:`\\widehat{PC^\\top}`.
2. **R** (step 5): :math:`\\hat R = \\hat P_\\epsilon(0) - C\\,\\widehat{PC^\\top}`.
3. **Q** (step 6): with :math:`\\hat R` fixed, :math:`\\mathrm{vec}\\,P = (I - \\bar A\\otimes\\bar A)^{-1}
   \\mathrm{vec}(Q + AL\\hat RL^\\top A^\\top)` is affine in ``Q``; :math:`PC^\\top = \\widehat{PC^\\top}`
   is then a linear system for the free elements of ``Q``, solved by least squares.

The thesis's step 6 multiplies (4.20) by ``C`` on both sides, which gives only
:math:`n_y^2` equations and leaves :math:`\\bar AP\\bar A^\\top` unknown; post-multiplying the
Lyapunov solution by :math:`C^\\top` alone, as here, gives :math:`n_x n_y` equations that
contain those (``C`` times them). The estimates are unconstrained (no
:math:`Q, R \\succeq 0`), like the least-squares ALS estimate (5.42) they are compared with.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ddfilter_lite import _checks
from ddfilter_lite.standard.covariance import (
    DEFAULT_LAGS,
    default_predictor_gain,
    innovations,
    sample_autocovariances,
    structure_basis,
)

__all__ = ["ICMResult", "indirect_correlation_method", "icm_from_autocovariances", "innovation_autocovariances"]


@dataclass(frozen=True)
class ICMResult:
    """Estimates of :func:`indirect_correlation_method`.

    Attributes
    ----------
    Q, R : ndarray
        Unconstrained estimates (symmetric; not necessarily positive semidefinite).
    PC : ndarray, shape (nx, ny)
        The intermediate estimate of :math:`PC^\\top` (step 4).
    rank_pc, rank_q : int
        Ranks of the step-4 matrix :math:`\\mathcal O` (needs ``nx``) and of the step-6 design
        (needs the number of free elements of ``Q``); lower ranks mean the step is not determined.
    q_names : list of str
    L : ndarray
        Filter-form predictor gain used (4.17).
    m, n_used, burn_in : int

    Examples
    --------
    >>> import numpy as np
    >>> acf = innovation_autocovariances([[0.9]], [[1.0]], [[2.0]], [[0.5]], None, 5)
    >>> res = icm_from_autocovariances([[0.9]], [[1.0]], None, acf)
    >>> res.q_names, res.m, res.rank_pc, res.rank_q
    (['Q[0,0]'], 5, 1, 1)
    """

    Q: np.ndarray
    R: np.ndarray
    PC: np.ndarray
    rank_pc: int
    rank_q: int
    q_names: list
    L: np.ndarray
    m: int
    n_used: int = 0
    burn_in: int = 0

    @property
    def identifiable(self):
        """Both steps determined (a bool): :math:`\\mathcal O` has full column rank and so has the Q design."""
        return self.rank_pc == self.PC.shape[0] and self.rank_q == len(self.q_names)


def _matrices(A, C, L):
    A = _checks.matrix(A, "A", square=True)
    nx = A.shape[0]
    C = _checks.matrix(C, "C", (None, nx))
    ny = C.shape[0]
    L = default_predictor_gain(A, C) if L is None else np.asarray(L, dtype=float)
    if L.shape != (nx, ny):
        raise ValueError(f"L must have shape ({nx}, {ny}); got {L.shape}")
    A_bar = A - A @ L @ C
    rho = _checks.spectral_radius(A_bar)
    if rho >= 1.0:
        raise ValueError(f"the predictor gain L is not stabilizing: A - A L C has spectral radius {rho:.4g} >= 1")
    return A, C, L, A_bar, rho


def innovation_autocovariances(A, C, Q, R, L, m):
    """The population autocovariances :math:`P_\\epsilon(0..m-1)` of the predictor's innovations (4.19)-(4.20).

    Computed from the error system :math:`\\delta_{k+1} = \\bar A\\delta_k + w_k - ALv_k`,
    :math:`\\epsilon_k = C\\delta_k + v_k` directly: :math:`P` from the discrete Lyapunov equation, then
    :math:`E[\\epsilon_{k+\\tau}\\epsilon_k^\\top] = C\\bar A^{\\tau}PC^\\top - C\\bar A^{\\tau-1}ALR`.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
    C : array_like, shape (ny, nx)
    Q : array_like, shape (nx, nx)
        Process noise covariance (``G = I``).
    R : array_like, shape (ny, ny)
    L : array_like, shape (nx, ny) or None
        Filter-form gain; ``None`` for
        :func:`~ddfilter_lite.standard.covariance.default_predictor_gain`.
    m : int
        Number of lags.

    Returns
    -------
    ndarray, shape (m, ny, ny)
        Entry ``tau`` is :math:`P_\\epsilon(\\tau)`.

    Raises
    ------
    ValueError
        For bad shapes, NaN or inf, or a non-stabilizing ``L``.

    Examples
    --------
    With the Kalman gain as ``L`` the innovations are white: every lag but zero vanishes,
    and lag zero is the innovation variance :math:`C P_\\infty C^\\top + R`:

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, steady_state_kalman
    >>> ss = steady_state_kalman(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> acf = innovation_autocovariances([[0.9]], [[1.0]], [[1.0]], [[1.0]], ss.K, 4)
    >>> bool(np.allclose(acf[1:], 0.0, atol=1e-12)), round(float(acf[0, 0, 0]), 6), round(float(ss.S[0, 0]), 6)
    (True, 2.4839, 2.4839)
    """
    import scipy.linalg as sla

    A, C, L, A_bar, _ = _matrices(A, C, L)
    Q, R = np.asarray(Q, dtype=float), np.asarray(R, dtype=float)
    AL = A @ L
    P = sla.solve_discrete_lyapunov(A_bar, Q + AL @ R @ AL.T)
    out = [C @ P @ C.T + R]
    power = np.eye(A.shape[0])          # A_bar^(tau - 1)
    for _ in range(1, m):
        out.append(C @ power @ (A_bar @ P @ C.T - AL @ R))
        power = A_bar @ power
    return np.array(out)


def icm_from_autocovariances(A, C, L, acf, q_structure="full"):
    """Steps 4-6 of Algorithm 4.1 from given autocovariances ``acf[tau]`` = :math:`P_\\epsilon(\\tau)`.

    With the population values of :func:`innovation_autocovariances` the estimates are the
    true ``Q`` and ``R`` (when identifiable); with sample values, the ICM estimate.

    Parameters
    ----------
    A : array_like, shape (nx, nx)
    C : array_like, shape (ny, nx)
    L : array_like, shape (nx, ny) or None
        The filter-form predictor gain the autocovariances belong to; ``None`` for
        :func:`~ddfilter_lite.standard.covariance.default_predictor_gain`.
    acf : array_like, shape (m, ny, ny), m >= 2
    q_structure : "full", "diagonal" or boolean mask, default "full"

    Returns
    -------
    ICMResult
        With ``n_used = burn_in = 0`` (no record was filtered).

    Raises
    ------
    ValueError
        For bad shapes, NaN or inf, a non-stabilizing ``L`` or a bad structure.

    Examples
    --------
    From the population autocovariances the method returns the true covariances:

    >>> import numpy as np
    >>> acf = innovation_autocovariances([[0.9]], [[1.0]], [[2.0]], [[0.5]], None, 5)
    >>> res = icm_from_autocovariances([[0.9]], [[1.0]], None, acf)
    >>> print(np.round(res.Q, 8), np.round(res.R, 8), res.identifiable)
    [[2.]] [[0.5]] True
    """
    A, C, L, A_bar, _ = _matrices(A, C, L)
    nx, ny = A.shape[0], C.shape[0]
    acf = np.asarray(acf, dtype=float)
    if acf.ndim != 3 or acf.shape[1:] != (ny, ny) or acf.shape[0] < 2:
        raise ValueError(f"acf must have shape (m, {ny}, {ny}) with m >= 2 lags; got {acf.shape}")
    _checks.finite(acf, "acf")
    m = acf.shape[0]
    # step 4: O (PC') = [P(1); ..; P(m-1)] + O L P(0)
    blocks, power = [], np.eye(nx)
    for _ in range(1, m):
        blocks.append(C @ power @ A)
        power = A_bar @ power
    O = np.vstack(blocks)
    rhs = np.vstack(list(acf[1:])) + O @ L @ acf[0]
    PC, _, rank_pc, _ = np.linalg.lstsq(O, rhs, rcond=None)
    # step 5
    R = acf[0] - C @ PC
    R = _checks.symmetrize(R)
    # step 6: vec(P) = S vec(Q + A L R L' A'), S = (I - A_bar (x) A_bar)^-1; vec(P C') = (C (x) I) vec(P)
    Bq, q_names, q_pairs = structure_basis(q_structure, nx, "Q")
    S = np.linalg.inv(np.eye(nx * nx) - np.kron(A_bar, A_bar))
    CI = np.kron(C, np.eye(nx))
    AL = A @ L
    design = CI @ S @ Bq
    target = PC.reshape(-1, order="F") - CI @ S @ (AL @ R @ AL.T).reshape(-1, order="F")
    q, _, rank_q, _ = np.linalg.lstsq(design, target, rcond=None)
    Q = (Bq @ q).reshape(nx, nx, order="F")
    return ICMResult(Q=_checks.symmetrize(Q), R=R, PC=PC, rank_pc=int(rank_pc), rank_q=int(rank_q), q_names=q_names,
                     L=L, m=m)


def indirect_correlation_method(A, C, y, L=None, m=DEFAULT_LAGS, u=None, B=None, q_structure="full", burn_in=None):
    """Estimate Q and R from outputs ``y`` by the indirect correlation method (Algorithm 4.1).

    Parameters
    ----------
    A : array_like, shape (nx, nx)
    C : array_like, shape (ny, nx)
    y : array_like, shape (N, ny)
    L : array_like, shape (nx, ny), optional
        Filter-form gain of the predictor (4.17); default
        :func:`~ddfilter_lite.standard.covariance.default_predictor_gain`, as for ALS.
    m : int, default 15
        Lags ``0 .. m-1`` of the sample autocovariance (4.21), ``m >= 2``.
    u, B : optional
        Input and its known matrix, for the predictor.
    q_structure : "full", "diagonal" or boolean mask, default "full"
    burn_in : int, optional
        Initial innovations discarded; default as for ALS (the predictor's transient decays
        by 1e-6, at most ``N // 10``).

    Returns
    -------
    ICMResult

    Raises
    ------
    ValueError
        For bad shapes, NaN or inf, a non-stabilizing ``L``, ``m < 2``, or fewer than
        ``2 m`` innovations after the burn-in.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, simulate, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> y = simulate(model, 50000, np.random.default_rng(0)).y
    >>> res = indirect_correlation_method([[0.9]], [[1.0]], y)
    >>> print(np.round(res.Q, 1), np.round(res.R, 1), res.n_used + res.burn_in)
    [[1.]] [[1.]] 50000
    """
    A, C, L, A_bar, rho = _matrices(A, C, L)
    y = np.asarray(y, dtype=float)
    if y.ndim != 2 or y.shape[1] != C.shape[0]:
        raise ValueError(f"y must have shape (N, {C.shape[0]}) (time first); got {y.shape}")
    _checks.finite(y, "y")
    m = int(m)
    if m < 2:
        raise ValueError(f"m (the number of lags) must be at least 2 for the ICM; got {m}")
    n = y.shape[0]
    if burn_in is None:
        burn_in = 0 if rho < 1e-12 else min(int(math.ceil(math.log(1e-6) / math.log(rho))), n // 10)
    burn_in = int(burn_in)
    if n - burn_in < 2 * m:
        raise ValueError(f"too few samples: N = {n} ({n - burn_in} after a burn-in of {burn_in}) but m = {m} lags "
                         f"need at least {2 * m}")
    eps = innovations(A, C, L, y, u=u, B=B)[burn_in:]
    res = icm_from_autocovariances(A, C, L, sample_autocovariances(eps, m), q_structure)
    return ICMResult(**{**res.__dict__, "n_used": eps.shape[0], "burn_in": burn_in})
