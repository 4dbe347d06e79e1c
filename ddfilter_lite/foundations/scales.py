"""The noisy-scales reasoning of thesis Section 2.1, computed rather than drawn.

A reading ``v`` from a scale with maximum error ``e`` says the true weight lies in
``[v - e, v + e]``. Several readings of one weight admit only the intersection of their
intervals (Fig. 2.1); readings over several days admit a set of weight paths (Fig. 2.2);
a hypothesis about the path (constant weight, a straight line) is plausible when it
passes through every error bar (Fig. 2.3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from ddfilter_lite import _checks

__all__ = [
    "Interval",
    "consistent_interval",
    "inverse_variance_estimate",
    "least_squares_line",
    "slope_standard_error",
    "line_fits_all_bars",
    "constant_fits_all_bars",
    "hypothesis_error_thresholds",
    "admissible_slope_range",
    "sample_admissible_paths",
    "simulate_readings",
    "running_mean",
]


@dataclass(frozen=True)
class Interval:
    """A closed interval ``[lo, hi]``; empty when ``lo > hi``.

    Examples
    --------
    >>> iv = Interval(79.0, 81.0)
    >>> iv.width, iv.midpoint, 80.5 in iv, Interval(2.0, 1.0).empty
    (2.0, 80.0, True, True)
    """

    lo: float
    hi: float

    @property
    def empty(self):
        """Whether ``lo > hi``."""
        return self.lo > self.hi

    @property
    def width(self):
        """``hi - lo``, or 0.0 when empty."""
        return max(self.hi - self.lo, 0.0)

    @property
    def midpoint(self):
        """``(lo + hi) / 2``; ``ValueError`` when the interval is empty."""
        if self.empty:
            raise ValueError(f"the interval [{self.lo:g}, {self.hi:g}] is empty: it has no midpoint")
        return 0.5 * (self.lo + self.hi)

    def __contains__(self, value):
        return self.lo <= value <= self.hi


def _errors(errors, n):
    e = np.broadcast_to(np.asarray(errors, dtype=float), (n,)) if np.ndim(errors) == 0 else _checks.vector(errors, "errors")
    if e.shape != (n,):
        raise ValueError(f"errors must be a scalar or have shape ({n},) like readings; got shape {e.shape}")
    if not np.all(np.isfinite(e)) or np.any(e < 0):
        raise ValueError("errors must be finite and non-negative (they are maximum absolute errors)")
    return e


def consistent_interval(readings, errors):
    """Weights that every reading admits: the intersection of ``[v_i - e_i, v_i + e_i]``.

    Parameters
    ----------
    readings : array_like, shape (n,)
    errors : float or array_like, shape (n,)
        Maximum absolute error of each reading.

    Returns
    -------
    Interval
        Possibly empty (``Interval.empty``) when the readings contradict their errors.

    Raises
    ------
    ValueError
        For errors that are negative, not finite, or not shaped like ``readings``.

    Examples
    --------
    Fig. 2.1c: scale A reads 80 kg to within 1 kg, scale B reads 90 kg to within 9 kg.

    >>> consistent_interval([80, 90], [1, 9])
    Interval(lo=81.0, hi=81.0)
    """
    v = _checks.vector(readings, "readings")
    e = _errors(errors, v.size)
    return Interval(float(np.max(v - e)), float(np.min(v + e)))


def inverse_variance_estimate(readings, sigmas):
    """Combine readings with standard deviations ``sigmas`` by inverse-variance weights.

    The weighted mean is the best linear unbiased combination of independent readings;
    its standard deviation is ``(sum 1/sigma_i^2)^(-1/2)``, smaller than any single one
    (the "never throw information away" point of Section 2.1).

    Parameters
    ----------
    readings : array_like, shape (n,)
    sigmas : float or array_like, shape (n,)
        Positive standard deviations.

    Returns
    -------
    mean, std : float

    Raises
    ------
    ValueError
        When a sigma is zero, negative or not finite, or the shapes disagree.

    Examples
    --------
    Two readings of equal accuracy: their mean, with the standard deviation divided by :math:`\\sqrt 2`:

    >>> mean, std = inverse_variance_estimate([80.0, 82.0], [1.0, 1.0])
    >>> mean, round(std, 6), round(2 ** -0.5, 6)
    (81.0, 0.707107, 0.707107)
    """
    v = _checks.vector(readings, "readings")
    s = _errors(sigmas, v.size)
    if np.any(s == 0):
        raise ValueError("sigmas must be positive for inverse-variance weighting")
    w = 1.0 / s**2
    return float(np.sum(w * v) / np.sum(w)), float(np.sum(w) ** -0.5)


def least_squares_line(t, y):
    """Least-squares line ``y ~ intercept + slope * t``; returns ``(intercept, slope)`` as floats.

    Raises
    ------
    ValueError
        When ``t`` and ``y`` differ in shape or ``t`` has fewer than two distinct times.

    Examples
    --------
    >>> a, b = least_squares_line([0.0, 1.0, 2.0], [1.0, 3.0, 5.0])
    >>> round(a, 10), round(b, 10)
    (1.0, 2.0)
    """
    t = _checks.vector(t, "t")
    y = _checks.vector(y, "y")
    if t.shape != y.shape:
        raise ValueError(f"t and y must have the same shape; got {t.shape} and {y.shape}")
    if t.size < 2 or np.ptp(t) == 0:
        raise ValueError("a line needs at least two distinct times t")
    X = np.column_stack([np.ones_like(t), t])
    (intercept, slope), *_ = np.linalg.lstsq(X, y, rcond=None)
    return float(intercept), float(slope)


def line_fits_all_bars(t, y, error, intercept, slope):
    """Whether the line ``intercept + slope * t`` passes through every error bar ``[y_i - e_i, y_i + e_i]``.

    ``error`` is a scalar or one half-width per reading; returns a bool.

    Examples
    --------
    >>> line_fits_all_bars([0, 1, 2], [0.0, 1.2, 2.0], 0.1, intercept=0.0, slope=1.0)
    False
    >>> line_fits_all_bars([0, 1, 2], [0.0, 1.2, 2.0], 0.25, intercept=0.0, slope=1.0)
    True
    """
    t, y = _checks.vector(t, "t"), _checks.vector(y, "y")
    e = _errors(error, y.size)
    return bool(np.all(np.abs(intercept + slope * t - y) <= e))


def constant_fits_all_bars(y, error):
    """Whether some horizontal line (constant weight) passes through every error bar (a bool).

    Examples
    --------
    >>> constant_fits_all_bars([80.0, 82.0], 1.0), constant_fits_all_bars([80.0, 82.0], 0.5)
    (True, False)
    """
    y = _checks.vector(y, "y")
    return not consistent_interval(y, error).empty


def hypothesis_error_thresholds(t, y):
    """Error-bar half-widths at which the two hypotheses of Fig. 2.3 become plausible.

    Returns
    -------
    dict
        ``"least_squares_line"``: the smallest bar through which the least-squares line
        passes every reading (its largest absolute residual); ``"constant"``: the smallest
        bar admitting a constant weight (half the range of the readings). For any bar in
        between, the line fits and no constant does, which is what Fig. 2.3 argues.

    Examples
    --------
    For ``y = [0, 1, 1, 2]`` the least-squares line ``0.1 + 0.6 t`` misses by at most 0.3;
    a constant needs half the range, 1:

    >>> th = hypothesis_error_thresholds([0, 1, 2, 3], [0.0, 1.0, 1.0, 2.0])
    >>> round(th["least_squares_line"], 6), round(th["constant"], 6)
    (0.3, 1.0)
    """
    t, y = _checks.vector(t, "t"), _checks.vector(y, "y")
    a, b = least_squares_line(t, y)
    return {
        "least_squares_line": float(np.max(np.abs(y - a - b * t))),
        "constant": float(0.5 * np.ptp(y)),
    }


def admissible_slope_range(t, y, error):
    """Smallest and largest slope of a straight path inside every error bar (a linear program).

    Returns
    -------
    (slope_min, slope_max), ((a_min, b_min), (a_max, b_max))
        The extreme slopes and the (intercept, slope) of the lines that attain them.

    Raises
    ------
    ValueError
        When no straight line passes through all bars.
    RuntimeError
        When the linear program fails for another reason.

    Examples
    --------
    Two bars of half-width 1/2 at ``t = 0`` and ``t = 1`` around 0 and 2 admit slopes from
    1.5 - 0.5 = 1 to 2.5 + 0.5 = 3:

    >>> (lo, hi), lines = admissible_slope_range([0.0, 1.0], [0.0, 2.0], 0.5)
    >>> round(lo, 6), round(hi, 6)
    (1.0, 3.0)
    """
    t, y = _checks.vector(t, "t"), _checks.vector(y, "y")
    e = _errors(error, y.size)
    # |a + b t_i - y_i| <= e_i  as  A_ub [a, b] <= b_ub
    X = np.column_stack([np.ones_like(t), t])
    A_ub = np.vstack([X, -X])
    b_ub = np.concatenate([y + e, -(y - e)])
    lines = []
    for sign in (+1.0, -1.0):  # minimise slope, then maximise it
        res = linprog([0.0, sign], A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * 2, method="highs")
        if res.status == 2:
            raise ValueError("no straight line passes through every error bar")
        if not res.success:
            raise RuntimeError(f"linear program failed: {res.message}")
        lines.append((float(res.x[0]), float(res.x[1])))
    return (lines[0][1], lines[1][1]), tuple(lines)


def sample_admissible_paths(readings, errors, n_paths, rng):
    """Random day-by-day weight paths that every reading admits (Fig. 2.2).

    Each path draws the weight of each day uniformly inside that day's error bar.

    Returns
    -------
    ndarray, shape (n_paths, n_days)

    Raises
    ------
    ValueError
        For ``n_paths < 1`` or invalid errors.

    Examples
    --------
    >>> import numpy as np
    >>> paths = sample_admissible_paths([80.0, 81.0, 80.5], 1.0, 4, np.random.default_rng(0))
    >>> paths.shape, bool(np.all(np.abs(paths - [80.0, 81.0, 80.5]) <= 1.0))
    ((4, 3), True)
    """
    v = _checks.vector(readings, "readings")
    e = _errors(errors, v.size)
    if int(n_paths) < 1:
        raise ValueError(f"n_paths must be at least 1; got {n_paths}")
    return v + e * rng.uniform(-1.0, 1.0, size=(int(n_paths), v.size))


def simulate_readings(true_weight, error, n, rng, distribution="uniform"):
    """Readings of one scale of a fixed weight.

    Parameters
    ----------
    true_weight : float
    error : float
        ``"uniform"``: maximum absolute error (any value in ``[w - e, w + e]`` equally
        likely, the assumption Section 2.1 calls unrealistic); ``"gaussian"``: standard
        deviation.
    n : int
        Number of readings, at least 1.
    rng : numpy.random.Generator
    distribution : {"uniform", "gaussian"}, default "uniform"

    Returns
    -------
    ndarray, shape (n,)

    Raises
    ------
    ValueError
        For ``n < 1``, a negative or non-finite ``error``, or an unknown ``distribution``.

    Examples
    --------
    >>> import numpy as np
    >>> z = simulate_readings(80.0, 1.0, 1000, np.random.default_rng(0))
    >>> bool(np.all(np.abs(z - 80.0) <= 1.0)), round(float(z.mean()), 1)
    (True, 80.0)
    """
    if int(n) < 1:
        raise ValueError(f"n must be at least 1; got {n}")
    if not np.isfinite(error) or error < 0:
        raise ValueError(f"error must be finite and non-negative; got {error}")
    if distribution == "uniform":
        noise = rng.uniform(-error, error, size=int(n))
    elif distribution == "gaussian":
        noise = rng.normal(0.0, error, size=int(n))
    else:
        raise ValueError(f"distribution must be 'uniform' or 'gaussian'; got {distribution!r}")
    return true_weight + noise


def running_mean(x):
    """Mean of the first ``k`` entries, for ``k = 1..N``; an ndarray of shape (N,).

    Examples
    --------
    >>> print(running_mean([1.0, 2.0, 3.0, 6.0]))
    [1.  1.5 2.  3. ]
    """
    x = _checks.vector(x, "x")
    return np.cumsum(x) / np.arange(1, x.size + 1)


def slope_standard_error(t, y):
    """Standard error of the least-squares slope, from the residual variance (n - 2 dof), as a float.

    Raises
    ------
    ValueError
        With fewer than three points.

    Examples
    --------
    For ``y = [0, 1, 1, 2]`` at ``t = 0..3`` the residuals are ``[-0.1, 0.3, -0.3, 0.1]``: residual
    variance 0.2 / 2 over :math:`\\sum (t - \\bar t)^2 = 5`:

    >>> round(slope_standard_error([0, 1, 2, 3], [0.0, 1.0, 1.0, 2.0]), 6), round((0.1 / 5) ** 0.5, 6)
    (0.141421, 0.141421)
    """
    t, y = _checks.vector(t, "t"), _checks.vector(y, "y")
    if t.size < 3:
        raise ValueError("the slope's standard error needs at least three points")
    a, b = least_squares_line(t, y)
    s2 = np.sum((y - a - b * t) ** 2) / (t.size - 2)
    return float(np.sqrt(s2 / np.sum((t - t.mean()) ** 2)))
