"""Vectorized first-order linear recursions.

Every filter of the book, once in steady state, is a linear time-invariant recursion

.. math::

    s_k &= M s_{k-1} + v_k,\\\\
    &\\qquad k = 0, 1, \\dots, N-1,\\\\
    s_{-1} &= 0,

(the g-h filter of Chapter 2, the steady-state Kalman filter written as the reference
equation (6.18)). A Python loop over ``k`` costs microseconds per sample;
:func:`state_recursion` runs the same loop compiled (numba), and
:func:`state_recursion_lfilter` evaluates it with :func:`scipy.signal.lfilter` through
the transfer matrix from ``v`` to ``s``,

.. math::

    (I - M q^{-1})^{-1} &= \\frac{\\sum_{j=0}^{n-1} C_j q^{-j}}{a(q^{-1})},\\\\
    C_0 &= I,\\\\
    C_j &= M C_{j-1} + c_j I,

with :math:`a(q^{-1}) = 1 + c_1 q^{-1} + \\dots + c_n q^{-n}` the characteristic
polynomial of ``M`` (Cayley-Hamilton gives :math:`M C_{n-1} + c_n I = 0`). A non-zero
initial state ``s_0`` is handled by the caller by putting it in ``v_0``.

The polynomial form is accurate for the small state dimensions of the thesis (n <= 6);
for larger ``n`` the characteristic polynomial becomes ill conditioned and
:func:`state_recursion` falls back to the loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ddfilter_lite import _checks
from ddfilter_lite.engine.compiling import kernel_array

__all__ = ["state_recursion", "state_recursion_loop", "state_recursion_lfilter", "transfer_coefficients",
           "MAX_POLYNOMIAL_ORDER"]

#: Largest state dimension evaluated through the characteristic polynomial.
MAX_POLYNOMIAL_ORDER = 6


def _check(M, v):
    M = _checks.matrix(M, "M", square=True, check_finite=False)
    v = np.asarray(v, dtype=float)
    n = M.shape[0]
    if v.ndim != 2 or v.shape[1] != n:
        raise ValueError(f"v must have shape (N, {n}) (time first, one column per state); got shape {v.shape}")
    return _checks.finite(M, "M", suffix=" entries"), _checks.finite(v, "v", suffix=" entries")


def state_recursion_loop(M, v):
    """Reference loop for :math:`s_k = M s_{k-1} + v_k`, :math:`s_{-1} = 0`.

    Parameters
    ----------
    M : array_like, shape (n, n)
    v : array_like, shape (N, n)

    Returns
    -------
    s : ndarray, shape (N, n)

    Examples
    --------
    >>> import numpy as np
    >>> print(state_recursion_loop([[0.5]], np.ones((4, 1))).ravel())
    [1.    1.5   1.75  1.875]
    """
    M, v = _check(M, v)
    s = np.empty_like(v)
    prev = np.zeros(M.shape[0])
    for k in range(v.shape[0]):
        prev = M @ prev + v[k]
        s[k] = prev
    return s


def transfer_coefficients(M):
    """Numerator matrices ``C[j]`` and denominator ``a`` of :math:`(I - M q^{-1})^{-1}` (module docstring).

    ``C`` has shape (n, n, n) with ``C[j]`` multiplying :math:`q^{-j}`; the transfer function
    from input channel ``j`` to state ``i`` is ``lfilter(C[:, i, j], a, .)``.

    Examples
    --------
    For a scalar ``M = m`` the transfer function is :math:`1/(1 - m q^{-1})`:

    >>> C, a = transfer_coefficients([[0.5]])
    >>> print(C.ravel(), a)
    [1.] [ 1.  -0.5]
    """
    M = np.asarray(M, dtype=float)
    n = M.shape[0]
    a = np.asarray(np.real_if_close(np.poly(M)), dtype=float)  # [1, c_1, ..., c_n]
    C = np.empty((n, n, n))
    C[0] = np.eye(n)
    for j in range(1, n):
        C[j] = M @ C[j - 1] + a[j] * np.eye(n)
    return C, a


def state_recursion(M, v):
    """Evaluate :math:`s_k = M s_{k-1} + v_k`, :math:`s_{-1} = 0`, with ``lfilter``.

    Parameters
    ----------
    M : array_like, shape (n, n)
        Transition matrix of the recursion.
    v : array_like, shape (N, n)
        Input sequence, time first.

    Returns
    -------
    s : ndarray, shape (N, n)
        The state sequence; equal to :func:`state_recursion_loop` up to rounding.

    Examples
    --------
    With ``M = 1/2`` and unit inputs, :math:`s_k = 2 - 2^{-k}`:

    >>> import numpy as np
    >>> print(state_recursion([[0.5]], np.ones((4, 1))).ravel())
    [1.    1.5   1.75  1.875]
    >>> M, v = [[0.9, 0.2], [-0.1, 0.7]], np.random.default_rng(0).normal(size=(50, 2))
    >>> bool(np.allclose(state_recursion(M, v), state_recursion_loop(M, v)))
    True
    """
    M, v = _check(M, v)
    return _recursion_kernel(kernel_array(M), kernel_array(v))   # one compiled version (engine.compiling)


def state_recursion_lfilter(M, v):
    """:func:`state_recursion` through the characteristic polynomial and ``lfilter`` (module docstring).

    Kept as a second method for the tests; accurate for ``n <= MAX_POLYNOMIAL_ORDER`` (falls
    back to the loop beyond).

    Examples
    --------
    >>> import numpy as np
    >>> M, v = [[0.9, 0.2], [-0.1, 0.7]], np.random.default_rng(0).normal(size=(50, 2))
    >>> bool(np.allclose(state_recursion_lfilter(M, v), state_recursion_loop(M, v)))
    True
    """
    from scipy.signal import lfilter

    M, v = _check(M, v)
    n = M.shape[0]
    if n > MAX_POLYNOMIAL_ORDER or v.shape[0] == 0:
        return state_recursion_loop(M, v)
    C, a = transfer_coefficients(M)
    s = np.zeros_like(v)
    for j in range(n):  # input channel
        col = v[:, j]
        if not np.any(col):
            continue
        for i in range(n):  # state channel
            b = C[:, i, j]
            if np.any(b):
                s[:, i] += lfilter(b, a, col)
    return s


@njit(cache=True, nogil=True)
def _recursion_kernel(M, v):  # pragma: no cover - compiled; tested against state_recursion_loop
    N, n = v.shape
    s = np.empty((N, n))
    prev = np.zeros(n)
    cur = np.zeros(n)
    for k in range(N):
        for i in range(n):
            acc = v[k, i]
            for j in range(n):
                acc += M[i, j] * prev[j]
            cur[i] = acc
        for i in range(n):
            prev[i] = cur[i]
            s[k, i] = cur[i]
    return s
