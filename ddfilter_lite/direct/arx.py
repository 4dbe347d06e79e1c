"""The ARX fit of the direct filter (thesis Section 6.3): linear least squares of the reference equation.

The regressor of the reference equation (6.18) (:mod:`~ddfilter_lite.direct.structure`)
holds the filter's own estimate :math:`\\hat z_{k-1|k-1}`; ARX puts the measured
:math:`z_{k-1}` in its place, which makes the fit a linear least-squares problem of
:math:`z_k` on :math:`[z_{k-1}; y_k;\\ u_{k-1}]`, ``k = 1..N-1``. Its implied noise model
:math:`H = 1/A(q)` and the noise in the regressor :math:`z_{k-1}` bias it; the OE fit
(:mod:`~ddfilter_lite.direct.oe`) starts from it.
"""

from __future__ import annotations

import numpy as np

from ddfilter_lite.direct.structure import DirectFit, check_data, regressor_inputs
from ddfilter_lite.foundations.kalman import SteadyStateFilter

__all__ = ["fit_arx"]


def fit_arx(data):
    """ARX estimate: least squares of :math:`z_k` on :math:`[z_{k-1}; y_k; u_{k-1}]`, ``k = 1..N-1``.

    Returns
    -------
    DirectFit

    Examples
    --------
    ARX regresses on the noisy ``z_(k-1)`` and is biased; OE (:func:`~ddfilter_lite.direct.oe.fit_oe`)
    is not (compare the Kalman filter's :math:`\\theta_0`):

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial, steady_state_kalman
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 2.0, np.random.default_rng(0))
    >>> print(np.round(fit_arx(data).theta, 2), np.round(steady_state_kalman(model).filter.theta, 2))
    [[0.21 0.69]] [[0.36 0.6 ]]
    """
    check_data(data)
    reg = np.hstack([data.z[:-1], regressor_inputs(data)])
    target = data.z[1:]
    theta_t, _, _, sv = np.linalg.lstsq(reg, target, rcond=None)
    cond = sv[0] / sv[-1] if sv[-1] > 0 else np.inf
    if not np.isfinite(cond) or cond > 1e12:
        raise ValueError(f"the ARX regressor [z_(k-1), y_k, u_(k-1)] is rank deficient (condition {cond:.3g})")
    theta = theta_t.T
    flt = SteadyStateFilter.from_theta(theta, data.ny, data.nu)
    res = target - reg @ theta_t
    return DirectFit(flt, "ARX", float(np.mean(np.sum(res**2, axis=1))), res, flt.is_stable(), False, 0,
                     "linear least squares")
