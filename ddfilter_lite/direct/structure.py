"""The direct filter's model structure (thesis Chapter 6): the reference equation as a regression.

The model of the direct filter is the structure of the steady-state Kalman filter, the
reference equation (6.18) (Section 6.3, Eqs. 6.35-6.39):

.. math::

    \\hat z_{k|k} &= A^{[1]}\\hat z_{k-1|k-1}\\\\
    &\\quad {}+ B_y^{[0]} y_k + B_u^{[1]} u_{k-1}\\\\
    &= \\theta_{DF}\\,\\Phi_k,\\\\
    \\Phi_k &= [\\hat z_{k-1|k-1};\\ y_k;\\ u_{k-1}],

with :math:`\\theta_{DF} = [A^{[1]}, B_y^{[0]}, B_u^{[1]}] \\in \\mathbb{R}^{n_x\\times(n_x+n_y+n_u)}`
and one dynamics matrix :math:`A^{[1]}` shared by all outputs (the common denominator
:math:`\\det(I - A^{[1]}q^{-1})`). The parameter is found by minimizing the estimation error
(6.7) on the identification set, in one of two noise-model structures (6.35): output error
(:mod:`~ddfilter_lite.direct.oe`, the filter's own estimate in the regressor) or ARX
(:mod:`~ddfilter_lite.direct.arx`, the measured :math:`z_{k-1}` in its place). Both return a
:class:`DirectFit`; both fit ``k = 1..N-1``, the first sample starting the recursion.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddfilter_lite.foundations.kalman import SteadyStateFilter
from ddfilter_lite.standard.identification import IdentificationData

__all__ = ["DirectFit"]


@dataclass(frozen=True)
class DirectFit:
    """A fitted direct filter and how it was obtained.

    Attributes
    ----------
    filter : SteadyStateFilter
        :math:`\\hat\\theta_{DF}` as the reference equation (6.18).
    structure : str
        ``"OE"`` or ``"ARX"``.
    cost : float
        :math:`J_N(\\hat\\theta)` of (6.7), mean squared error per sample (summed over components).
    residuals : ndarray, shape (N - 1, nx)
        :math:`z_k - \\hat z_k` (OE) or the equation errors (ARX), ``k = 1..N-1``.
    stable : bool
        Whether :math:`\\rho(A^{[1]}) < 1`.
    constrained : bool
        Whether the stability barrier was active: Lyapunov radius above ``rho_max - barrier_width`` (OE only).
    n_iterations : int
        Function evaluations of the optimizer (0 for ARX).
    message : str
    converged : bool
        OE: the first-order optimality test passed (``optimality <= gtol`` of
        :func:`~ddfilter_lite.direct.oe.fit_oe`). ARX: True (a linear least-squares solution is exact).
    optimality : float
        OE: relative offset of Bates and Watts at the returned parameter, the gradient in the
        Gauss-Newton metric, free of units (:mod:`ddfilter_lite.direct.levenberg`); 0 for ARX.
    gradient_norm : float
        OE: :math:`\\|\\nabla_\\theta J\\|_\\infty` of the minimized criterion (6.7) per sample
        (plus the barrier term when active), in the units of the data; 0 for ARX.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.direct import fit_arx
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 5000, 2.0, np.random.default_rng(0))
    >>> fit = fit_arx(data)
    >>> fit.structure, fit.residuals.shape, fit.stable, fit.converged, fit.theta.shape
    ('ARX', (4999, 1), True, True, (1, 2))
    """

    filter: SteadyStateFilter
    structure: str
    cost: float
    residuals: np.ndarray
    stable: bool
    constrained: bool
    n_iterations: int
    message: str
    converged: bool = True
    optimality: float = 0.0
    gradient_norm: float = 0.0

    @property
    def theta(self):
        return self.filter.theta


def check_data(data):
    """Type and size checks; returns the parameters per row of theta, nx + ny + nu."""
    if not isinstance(data, IdentificationData):
        raise TypeError(f"data must be an IdentificationData; got {type(data).__name__}")
    n_params_per_row = data.nx + data.ny + data.nu
    need = n_params_per_row + 2
    if data.n - 1 < need:
        raise ValueError(
            f"too few samples for the parameter count: each row of theta has {n_params_per_row} parameters, "
            f"the fit uses N - 1 = {data.n - 1} samples, at least {need} are needed")
    return n_params_per_row


def regressor_inputs(data):
    """[y_k, u_{k-1}] for k = 1..N-1, shape (N - 1, ny + nu): the part of the regressor the data fix."""
    return np.hstack([data.y[1:], data.u[:-1]])
