"""The standard two-step solution (thesis Chapter 5): identify the system, then design a Kalman filter.

1. Identify ``A`` and ``C`` by instrumental variables from the dataset ``(y, z, u)``
   (Section 5.1, :mod:`ddfilter_lite.standard.identification`); ``B`` is given, as in the thesis's
   Section 7.2, or estimated jointly by IV on request.
2. Take the noise covariances as known (**Standard QR**) or estimate them by
   autocovariance least squares (**Standard QhatRhat**, Section 5.2.1,
   :mod:`ddfilter_lite.standard.covariance`).
3. Design the steady-state Kalman filter of the identified model (DARE 5.27) and return it
   as the reference equation (6.18), a :class:`~ddfilter_lite.foundations.kalman.SteadyStateFilter`
   with :math:`\\hat\\theta_{KF} = [(I - \\hat K\\hat C)\\hat A,\\ \\hat K,\\ (I - \\hat K\\hat C)B]`
   (Eq. 7.11).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ddfilter_lite.foundations.kalman import SteadyStateFilter, steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace
from ddfilter_lite.standard.covariance import DEFAULT_LAGS, ALSResult, autocovariance_least_squares
from ddfilter_lite.standard.identification import IdentificationData, a_instrumental, c_instrumental

__all__ = ["IdentifiedSystem", "identify_system", "estimate_noise", "design_filter", "StandardSolution", "standard_solution"]


@dataclass(frozen=True)
class IdentifiedSystem:
    """Step 1 of the standard solution: the identified ``A`` and ``C`` and the input matrix ``B``.

    ``B`` is given or IV-estimated, shape (nx, nu); (nx, 0) without input.

    Examples
    --------
    >>> import numpy as np
    >>> sys = IdentifiedSystem(np.array([[0.9]]), np.zeros((1, 0)), np.array([[1.0]]))
    >>> sys.nx, sys.nu
    (1, 0)
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray

    @property
    def nx(self):
        return self.A.shape[0]

    @property
    def nu(self):
        return self.B.shape[1]


def identify_system(data, B=None, estimate_B=False):
    """Identify ``A`` and ``C`` by instrumental variables (Section 5.1, Eqs. 5.11, 5.19); ``B`` given or by IV.

    Parameters
    ----------
    data : IdentificationData
    B : array_like, shape (nx, nu), optional
        Known input matrix; required when the data have inputs, unless ``estimate_B``.
    estimate_B : bool, default False
        Estimate ``B`` jointly with ``A`` by IV.

    Returns
    -------
    IdentifiedSystem

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 20000, 1.0, np.random.default_rng(0))
    >>> print(np.round(identify_system(data).A, 1))
    [[0.9]]
    """
    if not isinstance(data, IdentificationData):
        raise TypeError(f"data must be an IdentificationData; got {type(data).__name__}")
    if estimate_B:
        A, B = a_instrumental(data, estimate_B=True)
    else:
        A = a_instrumental(data, B=B)
        B = np.zeros((data.nx, 0)) if data.nu == 0 else np.asarray(B, dtype=float)
    return IdentifiedSystem(A, B, c_instrumental(data))


def estimate_noise(system, data, m=DEFAULT_LAGS, L=None, q_structure="full", r_structure="full",
                   selection="min-norm"):
    """Step 2 of Standard QhatRhat: ``Q`` and ``R`` by ALS (Section 5.2.1) on the identified system.

    The options are those of :func:`~ddfilter_lite.standard.covariance.autocovariance_least_squares`.

    Returns
    -------
    ALSResult

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 20000, 1.0, np.random.default_rng(0))
    >>> als = estimate_noise(identify_system(data), data)
    >>> als.Q.shape, als.R.shape
    ((1, 1), (1, 1))
    """
    nu = data.nu
    return autocovariance_least_squares(system.A, system.C, data.y, L=L, m=m, u=data.u if nu else None,
                                        B=system.B if nu else None, q_structure=q_structure,
                                        r_structure=r_structure, selection=selection)


def design_filter(system, Q, R):
    """Step 3: the steady-state Kalman filter (DARE 5.27) of the identified system as (6.18), Eq. (7.11).

    Returns
    -------
    SteadyStateFilter
        Its ``By0`` is the filter-form gain :math:`\\hat K`.

    Examples
    --------
    >>> import numpy as np
    >>> sys = IdentifiedSystem(np.array([[0.9]]), np.zeros((1, 0)), np.array([[1.0]]))
    >>> flt = design_filter(sys, [[1.0]], [[1.0]])
    >>> flt.theta.shape
    (1, 2)
    """
    model = LinearStateSpace(system.A, system.C, Q, R, B=system.B if system.nu else None)
    return steady_state_kalman(model, require_observable=False).filter


@dataclass(frozen=True)
class StandardSolution:
    """Result of :func:`standard_solution`: the filter and every intermediate estimate.

    Attributes
    ----------
    filter : SteadyStateFilter
        The steady-state Kalman filter (6.18) of the identified model; its ``By0`` is the
        filter-form gain :math:`\\hat K`.
    A, B, C : ndarray
        The identified (``B``: given or IV-estimated) system matrices; ``B`` is (nx, 0)
        without input.
    Q, R : ndarray
        The covariances used: given (Standard QR) or the constrained ALS estimate.
    als : ALSResult or None
        The ALS result, ``None`` for Standard QR.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 20000, 1.0, np.random.default_rng(0))
    >>> sol = standard_solution(data, Q=[[1.0]], R=[[1.0]])
    >>> sol.name, sol.als is None, sol.filter.theta.shape
    ('Standard QR', True, (1, 2))
    """

    filter: SteadyStateFilter
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    als: ALSResult | None

    @property
    def name(self):
        """``"Standard QR"`` or ``"Standard QhatRhat"``."""
        return "Standard QR" if self.als is None else "Standard QhatRhat"


def standard_solution(data, Q=None, R=None, B=None, estimate_B=False, m=DEFAULT_LAGS, L=None,
                      q_structure="full", r_structure="full", selection="min-norm", system=None):
    """The standard solution from an identification dataset.

    Parameters
    ----------
    data : IdentificationData
    Q, R : array_like, optional
        Known noise covariances (Standard QR). Both ``None``: estimated by ALS (Standard
        QhatRhat). Giving only one of them is an error.
    B : array_like, shape (nx, nu), optional
        Known input matrix; required when the data have inputs, unless ``estimate_B``.
    estimate_B : bool, default False
        Estimate ``B`` jointly with ``A`` by IV.
    m, L, q_structure, r_structure, selection
        ALS options, see :func:`ddfilter_lite.standard.covariance.autocovariance_least_squares`;
        ``selection`` is the rule that picks one (Q, R) when the data do not determine them
        (default ``"min-norm"``, unique; ``als.selection`` and ``als.identifiability_report()``
        say whether it was needed).
    system : tuple of array_like, optional
        ``(A, B, C)`` identified from these same ``data`` by an earlier call (the ``A``, ``B``,
        ``C`` of its :class:`StandardSolution`, with the same ``B`` / ``estimate_B``), used
        instead of identifying them again: the same result, without repeating the IV step.

    Returns
    -------
    StandardSolution

    Raises
    ------
    TypeError
        When ``data`` is not an IdentificationData.
    ValueError, InstrumentError, DetectabilityError, ~ddfilter_lite.foundations.riccati.NoStabilizingSolutionError, ALSSolverError
        From the steps, with their messages: a solver failure is never returned as an estimate.

    Examples
    --------
    With enough data the identified filter approaches the true steady-state Kalman filter
    (``By0`` is the gain, ``A1 = (1 - K) A``):

    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> from ddfilter_lite.standard import simulate_identification
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> data, _ = simulate_identification(model, 20000, 1.0, np.random.default_rng(0))
    >>> from ddfilter_lite.foundations import steady_state_kalman
    >>> sol = standard_solution(data)
    >>> sol.name
    'Standard QhatRhat'
    >>> print(np.round(sol.filter.theta, 2), np.round(steady_state_kalman(model).filter.theta, 2))
    [[0.37 0.59]] [[0.36 0.6 ]]
    """
    if not isinstance(data, IdentificationData):
        raise TypeError(f"data must be an IdentificationData; got {type(data).__name__}")
    if (Q is None) != (R is None):
        raise ValueError("give both Q and R (Standard QR) or neither (Standard QhatRhat: estimated by ALS)")
    if system is not None:
        A, B, C = (np.asarray(M, dtype=float) for M in system)
        if A.shape != (data.nx, data.nx) or B.shape != (data.nx, data.nu) or C.shape != (data.ny, data.nx):
            raise ValueError(f"system must be (A, B, C) of shapes ({data.nx}, {data.nx}), ({data.nx}, {data.nu}), "
                             f"({data.ny}, {data.nx}) for these data; got {A.shape}, {B.shape}, {C.shape}")
        system = IdentifiedSystem(A, B, C)
    else:
        system = identify_system(data, B=B, estimate_B=estimate_B)
    als = None
    if Q is None:
        als = estimate_noise(system, data, m=m, L=L, q_structure=q_structure, r_structure=r_structure,
                             selection=selection)
        Q, R = als.Q, als.R
    return StandardSolution(filter=design_filter(system, Q, R), A=system.A, B=system.B, C=system.C,
                            Q=np.asarray(Q, float), R=np.asarray(R, float), als=als)
