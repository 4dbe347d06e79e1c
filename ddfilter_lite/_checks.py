"""The validator vocabulary shared by the science modules (private).

Every public function of :mod:`ddfilter_lite` checks its arguments with these few helpers,
so that a bad argument gets the same kind of message everywhere, naming the caller's
argument and what is expected:

- :func:`finite_scalar`: a real, finite number;
- :func:`finite`: an array without NaN or inf;
- :func:`finite_values`: the finite entries of an array (NaN, a failed replica, left out), at least a few;
- :func:`vector`: a non-empty 1-D array;
- :func:`series`: a time series, time first, shape ``(N, n)`` (a 1-D array is one column);
- :func:`matrix`: a 2-D array, of a given shape or square;
- :func:`covariance`: a symmetric positive (semi)definite matrix, returned symmetrized;
- :func:`symmetrize` and :func:`spectral_radius` (:func:`spectral_radii` for a stack), the matrix operations the
  modules repeat (rounding makes computed covariances drift from symmetry; a filter or a model is
  stable when the spectral radius of its transition is below one).

The messages are plain English built from ``name``: ``"y contains NaN or inf"``,
``"M must be a square matrix of shape (n, n); got shape (2, 3)"``.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["finite_scalar", "finite", "finite_values", "vector", "series", "matrix", "covariance", "symmetrize", "spectral_radius",
           "spectral_radii", "worker_count", "count", "real_array"]


def finite_scalar(value, name):
    """``value`` as a float; ``TypeError`` if it is not a real number, ``ValueError`` if not finite."""
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a real number; got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite; got {value!r}")
    return out


def count(value, name, minimum=1):
    """``value`` as an int of at least ``minimum`` (a count: replicas, a block size, workers).

    ``TypeError`` unless a real number (a bool, a string or ``None`` is not a count);
    ``ValueError`` when it is not a whole number (``2.7`` is not silently 2) or below ``minimum``.
    """
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"{name} must be a whole number; got {value!r}")
    if not math.isfinite(float(value)) or float(value) != math.floor(float(value)):
        raise ValueError(f"{name} must be a whole number; got {value!r}")
    out = int(value)
    if out < minimum:
        raise ValueError(f"{name} must be at least {minimum}; got {out}")
    return out


def worker_count(n_workers):
    """``n_workers`` (processes of a Monte-Carlo run) as an int; ``ValueError`` unless a whole number, at least 1."""
    return count(n_workers, "n_workers")


def real_array(value, name):
    """``value`` as an array, refusing complex entries (``float()`` would silently drop the imaginary part).

    ``TypeError("<name> must be real; got complex entries ...")`` for a complex array or number; any
    other value is returned as ``np.asarray(value)`` for the caller's own conversion.
    """
    arr = np.asarray(value)
    if np.iscomplexobj(arr):
        raise TypeError(f"{name} must be real; got complex entries (dtype {arr.dtype}): the imaginary part "
                        "would be dropped")
    return arr


def finite(arr, name, *, rows=False, suffix=""):
    """``arr`` unchanged if every entry is finite, else ``ValueError("<name> contains NaN or inf")``.

    ``rows=True`` names the first five offending rows (time steps) of a 2-D array, or entries
    of a 1-D one; ``suffix`` ends the message (e.g. ``" entries"``, ``" readings"``).
    """
    bad = ~np.isfinite(arr)
    if bad.any():
        where = ""
        if rows:
            bad_rows = np.flatnonzero(bad.reshape(bad.shape[0], -1).any(axis=1))[:5].tolist()
            where = f" ({'entries' if bad.ndim == 1 else 'rows'} {bad_rows})"
        raise ValueError(f"{name} contains NaN or inf{suffix}{where}")
    return arr


def finite_values(value, name, min_len=2):
    """The finite entries of ``value``, flattened: NaN or inf (a failed replica) is dropped, not rejected.

    ``ValueError("<name> needs at least <min_len> finite values; got <count>")`` when fewer survive.
    """
    arr = np.asarray(real_array(value, name), dtype=float).ravel()
    arr = arr[np.isfinite(arr)]
    if arr.size < min_len:
        raise ValueError(f"{name} needs at least {min_len} finite values; got {arr.size}")
    return arr


def vector(value, name):
    """A non-empty, finite 1-D float array."""
    arr = np.asarray(real_array(value, name), dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise ValueError(f"{name} must be a non-empty 1-D array; got shape {arr.shape}")
    return finite(arr, name)


def series(value, name, *, min_rows=1, check_finite=True):
    """A time series, time first: shape ``(N, n)`` with ``N >= min_rows``; a 1-D array is ``(N, 1)``."""
    arr = np.asarray(real_array(value, name), dtype=float)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] < min_rows:
        raise ValueError(f"{name} must have shape (N,) or (N, n) with N >= {min_rows}; got {np.shape(value)}")
    return finite(arr, name) if check_finite else arr


def matrix(value, name, shape=None, *, square=False, check_finite=True, suffix=""):
    """A 2-D float array; ``shape`` (with ``None`` for a free dimension) or ``square`` constrain it."""
    arr = np.asarray(real_array(value, name), dtype=float)
    if square and (arr.ndim != 2 or arr.shape[0] != arr.shape[1]):
        raise ValueError(f"{name} must be a square matrix of shape (n, n); got shape {arr.shape}")
    if shape is not None:
        ok = arr.ndim == 2 and all(want is None or got == want for got, want in zip(arr.shape, shape))
        if not ok:
            expect = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
            raise ValueError(f"{name} must have shape {expect}; got {arr.shape}")
    if not square and shape is None and arr.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix; got shape {arr.shape}")
    return finite(arr, name, suffix=suffix) if check_finite else arr


def symmetrize(M):
    """:math:`(M + M^\\top) / 2`: the symmetric part, removing the asymmetry rounding leaves."""
    return 0.5 * (M + M.T)


def covariance(M, name, *, definite=False, rtol=1e-10):
    """A covariance matrix: finite, square, symmetric, positive (semi)definite; returned symmetrized.

    Symmetry is checked to ``rtol`` of the largest entry; an eigenvalue below
    ``-1e-12 * scale * n`` (or at most that, when ``definite``) is rejected.
    """
    M = np.asarray(real_array(M, name), dtype=float)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ValueError(f"{name} must be a square matrix; got shape {M.shape}")
    if M.shape == (1, 1):  # the univariate models: the same checks on the one entry, without array reductions
        v = float(M[0, 0])
        if not math.isfinite(v):
            raise ValueError(f"{name} contains NaN or inf")
        tol = 1e-12 * max(abs(v), 1e-300)
        if definite and v <= tol:
            raise ValueError(f"{name} must be positive definite; smallest eigenvalue {v:.3g}")
        if v < -tol:
            raise ValueError(f"{name} must be positive semidefinite; smallest eigenvalue {v:.3g}")
        return np.array([[v]])
    finite(M, name)
    scale = max(np.max(np.abs(M)), 1e-300) if M.size else 1e-300
    if M.size and np.max(np.abs(M - M.T)) > rtol * scale + 1e-300:
        raise ValueError(f"{name} must be symmetric; largest asymmetry {np.max(np.abs(M - M.T)):.3g}")
    M = symmetrize(M)
    if M.size:
        lam = np.linalg.eigvalsh(M)
        tol = 1e-12 * scale * M.shape[0]
        if definite and lam[0] <= tol:
            raise ValueError(f"{name} must be positive definite; smallest eigenvalue {lam[0]:.3g}")
        if lam[0] < -tol:
            raise ValueError(f"{name} must be positive semidefinite; smallest eigenvalue {lam[0]:.3g}")
    return M


def spectral_radius(M):
    """Largest eigenvalue modulus of the square matrix ``M`` (0.0 for an empty matrix)."""
    M = np.asarray(M)
    if M.size == 0:
        return 0.0
    if M.shape == (1, 1):  # the eigenvalue is the entry (the univariate filters: no LAPACK call)
        return float(abs(M[0, 0]))
    return float(np.max(np.abs(np.linalg.eigvals(M))))


def spectral_radii(M):
    """Largest eigenvalue modulus of each square matrix of the stack ``M``, shape ``(..., n, n)`` -> ``(...)``."""
    M = np.asarray(M)
    if M.ndim < 2 or M.shape[-1] != M.shape[-2]:
        raise ValueError(f"spectral_radii needs a stack of square matrices, shape (..., n, n); got {M.shape}")
    return np.abs(np.linalg.eigvals(M)).max(axis=-1)
