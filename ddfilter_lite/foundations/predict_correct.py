"""The generic predict/correct template of Algorithm 2.3.

Algorithm 2.3 of the thesis names the steps every recursive (Bayesian) filter of the
book shares:

1. initialize the state and the belief in it;
2. predict the state at the next step from the system's behaviour and widen the belief
   by the uncertainty of that prediction;
3. take a reading with its own belief (accuracy), form the residual, and place the new
   estimate somewhere along the residual, weighted by the two beliefs.

:class:`PredictCorrect` is that template as a protocol: any object with ``predict()``
and ``correct(z)`` runs under :func:`run_predict_correct`. The g-h filter
(:class:`ddfilter_lite.foundations.gh.GHFilter`) fixes how far along the residual to go (``g``,
``h``); :class:`ScalarGaussianFilter` carries the belief as a variance and computes that
fraction, which is the one-dimensional Kalman filter that Chapter 3 derives in general.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ddfilter_lite import _checks

__all__ = ["PredictCorrect", "PredictCorrectRecord", "run_predict_correct", "ScalarGaussianFilter"]


@runtime_checkable
class PredictCorrect(Protocol):
    """A filter in the predict/correct form of Algorithm 2.3.

    Examples
    --------
    Any object with ``predict()`` and ``correct(z)`` qualifies:

    >>> from ddfilter_lite.foundations import GHFilter, ScalarGaussianFilter
    >>> isinstance(GHFilter(0.0, 0.0, 0.5, 0.2), PredictCorrect)
    True
    >>> isinstance(ScalarGaussianFilter(0.0, 1.0, 1.0, 1.0), PredictCorrect), isinstance(3.0, PredictCorrect)
    (True, False)
    """

    def predict(self) -> float:
        """Advance the state one step; return the prediction of the next reading."""

    def correct(self, z: float) -> float:
        """Blend the prediction with the reading ``z``; return the new estimate."""


@dataclass(frozen=True)
class PredictCorrectRecord:
    """What :func:`run_predict_correct` records, one entry per reading, shape (N,).

    Attributes
    ----------
    predictions : ndarray, shape (N,)
        What ``predict()`` returned before each reading.
    estimates : ndarray, shape (N,)
        What ``correct(z_k)`` returned.
    residuals : ndarray, shape (N,)
        ``z - predictions``.

    Examples
    --------
    >>> import numpy as np
    >>> rec = run_predict_correct(ScalarGaussianFilter(0.0, 1.0, 0.0, 1.0), [2.0, 1.0])
    >>> bool(np.allclose(rec.residuals, np.array([2.0, 1.0]) - rec.predictions))
    True
    """

    predictions: np.ndarray
    estimates: np.ndarray
    residuals: np.ndarray


def run_predict_correct(filt, z):
    """Run any :class:`PredictCorrect` filter over the readings ``z``.

    Parameters
    ----------
    filt : PredictCorrect
        Initialized filter (Algorithm 2.3, initialization lines 1-2). It is advanced in place.
    z : array_like, shape (N,)
        Readings, finite, at least one.

    Returns
    -------
    PredictCorrectRecord
        The predictions, the estimates and the residuals ``z - predictions``.

    Raises
    ------
    TypeError
        When ``filt`` lacks ``predict()`` or ``correct(z)``.
    ValueError
        For an empty, non-1-D or non-finite ``z``.

    Examples
    --------
    With ``q = 0`` and ``P0 = r`` the estimate after ``k`` readings is the mean of the prior
    guess and the ``k`` readings:

    >>> import numpy as np
    >>> z = np.array([2.0, 4.0, 6.0])
    >>> rec = run_predict_correct(ScalarGaussianFilter(x0=0.0, P0=1.0, q=0.0, r=1.0), z)
    >>> print(np.round(rec.estimates, 6), np.round(np.cumsum(z) / np.arange(2, 5), 6))
    [1. 2. 3.] [1. 2. 3.]
    """
    if not isinstance(filt, PredictCorrect):
        raise TypeError(f"filt must have predict() and correct(z) methods; got {type(filt).__name__}")
    z = np.asarray(z, dtype=float)
    if z.ndim != 1 or z.size == 0:
        raise ValueError(f"z must be a non-empty 1-D array of shape (N,); got shape {z.shape}")
    _checks.finite(z, "z", suffix=" readings")
    predictions = np.empty_like(z)
    estimates = np.empty_like(z)
    for k, zk in enumerate(z):
        predictions[k] = filt.predict()  # predict step, lines 1-2
        estimates[k] = filt.correct(zk)  # correct step, lines 3-5
    return PredictCorrectRecord(predictions, estimates, z - predictions)


class ScalarGaussianFilter:
    """Algorithm 2.3 with the belief carried as a Gaussian variance.

    Model: :math:`x_k = x_{k-1} + u\\,\\Delta t + w_k`, :math:`w_k \\sim N(0, q)`, readings
    :math:`z_k = x_k + v_k`, :math:`v_k \\sim N(0, r)`. Predict: :math:`\\bar x = \\hat x +
    u\\Delta t`, :math:`\\bar P = P + q`. Correct: :math:`K = \\bar P / (\\bar P + r)`
    (filter form), :math:`\\hat x = \\bar x + K (z - \\bar x)`, :math:`P = (1 - K)\\bar P`.

    Parameters
    ----------
    x0, P0 : float
        Initial estimate and its variance (``P0 > 0``).
    q : float
        Variance added by each prediction (``q >= 0``).
    r : float
        Variance of each reading (``r > 0``).
    u : float, default 0.0
        Known rate of change (kg/day in the weight example).
    dt : float, default 1.0
        Time step, positive.

    Attributes
    ----------
    x, P : float
        Current estimate and its variance.
    gain : float or None
        Filter-form gain of the last correction, ``None`` before the first.

    Raises
    ------
    ValueError
        For a non-finite argument, ``P0 <= 0``, ``q < 0``, ``r <= 0`` or ``dt <= 0``.

    Examples
    --------
    With ``q = r = 1`` the posterior variance settles where :math:`P = (P + 1)/(P + 2)`,
    :math:`P = (\\sqrt 5 - 1)/2`, and the gain equals it:

    >>> import numpy as np
    >>> f = ScalarGaussianFilter(x0=0.0, P0=1.0, q=1.0, r=1.0)
    >>> f.predict(), round(f.correct(1.0), 6), round(f.gain, 6)
    (0.0, 0.666667, 0.666667)
    >>> for z in range(20):
    ...     _ = f.predict(), f.correct(z)
    >>> round(f.gain, 6), round(f.P, 6), round(float(np.sqrt(5) - 1) / 2, 6)
    (0.618034, 0.618034, 0.618034)
    """

    def __init__(self, x0, P0, q, r, u=0.0, dt=1.0):
        x0, P0, q, r, u, dt = (_checks.finite_scalar(v, name) for name, v in
                               (("x0", x0), ("P0", P0), ("q", q), ("r", r), ("u", u), ("dt", dt)))
        if P0 <= 0:
            raise ValueError(f"P0 (the initial variance) must be positive; got {P0}")
        if q < 0:
            raise ValueError(f"q (the process variance) must be non-negative; got {q}")
        if r <= 0:
            raise ValueError(f"r (the reading variance) must be positive; got {r}")
        if dt <= 0:
            raise ValueError(f"dt (the time step) must be positive; got {dt}")
        self.x, self.P = float(x0), float(P0)
        self.q, self.r, self.u, self.dt = float(q), float(r), float(u), float(dt)
        self.gain = None

    def predict(self):
        """Time update :math:`\\bar x = \\hat x + u\\Delta t`, :math:`\\bar P = P + q`; returns :math:`\\bar x`."""
        self.x = self.x + self.u * self.dt
        self.P = self.P + self.q
        return self.x

    def correct(self, z):
        """Measurement update with the reading ``z`` (filter-form gain); returns the new estimate."""
        self.gain = self.P / (self.P + self.r)  # filter-form gain
        self.x = self.x + self.gain * (float(z) - self.x)
        self.P = (1.0 - self.gain) * self.P
        return self.x
