"""The solutions compared in Chapter 7, as values: named functions from one replica's data to a filter.

Every solution of Section 7.1.3 (and ARX, Section 7.1.6) is a function
``solution(replica) -> SteadyStateFilter`` (Eq. 7.7): it sees one replica's identification
set (:class:`ReplicaData`) and returns the reference equation (6.18) it designs.
:data:`REGISTRY` names them in the thesis's order; the replica of
:func:`~ddfilter_lite.comparison.experiments.run_replica` loops over it, scores every filter
with one function and records a failure with its reason. A new solution is one new function
and one entry here.

The two standard solutions share the IV identification of ``A`` and ``C`` of their replica
(:meth:`ReplicaData.identified`, computed once), then design with the true ``Q, R``
(Standard QR) or with their ALS estimates (Standard QhatRhat), by the steps of
:mod:`ddfilter_lite.standard.solution`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from ddfilter_lite.direct.arx import fit_arx
from ddfilter_lite.direct.oe import ConvergenceError, fit_oe
from ddfilter_lite.foundations.kalman import steady_state_kalman
from ddfilter_lite.standard.solution import design_filter, estimate_noise, identify_system

__all__ = ["ReplicaData", "REGISTRY", "baseline_solution", "standard_qr_solution", "standard_qhatrhat_solution",
           "direct_solution", "direct_arx_solution"]


@dataclass
class ReplicaData:
    """What a solution sees of one replica: the identification set and the experiment's known parts.

    Attributes
    ----------
    data : IdentificationData
        The identification set ``(y, z, u)`` of the replica (its first ``N_ID`` samples).
    model : LinearStateSpace
        The true system (the Baseline's model; Standard QR takes its ``Q`` and ``R``, every
        standard solution its input matrix ``B``).
    direct_barrier : bool
        Whether the Direct solution's OE fit keeps its filter stable with the barrier.
    als_lags : int
        ALS lags of Standard QhatRhat.
    baseline_filter : SteadyStateFilter, optional
        The true model's filter, when computed already.
    state_data : IdentificationData, optional
        The identification set with a measurement of the whole state, from which the standard
        solutions identify ``A`` and ``C`` (default: ``data``, whose ``z`` is the state, as in the thesis).
    values : dict
        What the solutions report beside their filter (the identified ``A, C``, the ALS ``Q, R``,
        the OE fit's optimality, gradient norm and evaluations), by the names of
        :func:`~ddfilter_lite.comparison.experiments.replica_layout`.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> e = univariate_experiment("E1")
    >>> data, _ = e.identification(np.random.default_rng(0))
    >>> replica = ReplicaData(data, e.model)
    >>> sorted(REGISTRY), REGISTRY["Standard QR"](replica).theta.shape
    (['Baseline', 'Direct', 'Direct ARX', 'Standard QR', 'Standard QhatRhat'], (1, 2))
    >>> sorted(replica.values)
    ['A', 'C']
    """

    data: object
    model: object
    direct_barrier: bool = True
    als_lags: int = 15
    baseline_filter: object = None
    values: dict = field(default_factory=dict)
    state_data: object = None
    _system: object = field(default=None, repr=False)

    @property
    def state_set(self):
        """The set the standard solutions identify from: ``state_data``, or ``data`` when not given."""
        return self.data if self.state_data is None else self.state_data

    @property
    def B(self):
        """The known input matrix, ``None`` without input."""
        return self.model.B if self.model.nu else None

    def identified(self):
        """The IV identification of ``A`` and ``C`` (with the known ``B``), once per replica."""
        if self._system is None:
            self._system = identify_system(self.state_set, B=self.B)
        return self._system


def baseline_solution(replica):
    """The Baseline: the steady-state Kalman filter of the true model (Section 7.1.3).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> e = univariate_experiment("E1")
    >>> data, _ = e.identification(np.random.default_rng(0))
    >>> baseline_solution(ReplicaData(data, e.model)).spectral_radius() < 1
    True
    """
    if replica.baseline_filter is None:
        replica.baseline_filter = steady_state_kalman(replica.model).filter
    return replica.baseline_filter


def standard_qr_solution(replica):
    """Standard QR: the IV-identified ``A, C`` with the true ``Q, R`` (Eq. 7.11); records ``A`` and ``C``.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> e = univariate_experiment("E1")
    >>> data, _ = e.identification(np.random.default_rng(0))
    >>> replica = ReplicaData(data, e.model)
    >>> standard_qr_solution(replica).theta.shape, sorted(replica.values)
    ((1, 2), ['A', 'C'])
    """
    system = replica.identified()
    replica.values["A"], replica.values["C"] = system.A, system.C
    return design_filter(system, replica.model.Q, replica.model.R)


def standard_qhatrhat_solution(replica):
    """Standard QhatRhat: the IV-identified ``A, C`` with the ALS ``Q, R`` (Section 5.2.1); records ``Q`` and ``R``.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> e = univariate_experiment("E1")
    >>> data, _ = e.identification(np.random.default_rng(0))
    >>> replica = ReplicaData(data, e.model)
    >>> standard_qhatrhat_solution(replica).theta.shape, sorted(replica.values)
    ((1, 2), ['Q', 'R'])
    """
    system = replica.identified()
    als = estimate_noise(system, replica.state_set, m=replica.als_lags)
    replica.values["Q"], replica.values["R"] = als.Q, als.R
    return design_filter(system, als.Q, als.R)


def direct_solution(replica):
    """Direct: the OE fit of the reference equation (Section 6.3), with the barrier when ``direct_barrier``.

    Records the fit's optimality, gradient norm and evaluations; a fit that did not converge raises
    :class:`~ddfilter_lite.direct.oe.ConvergenceError` (a failure of the solution, with its reason).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> e = univariate_experiment("E1")
    >>> data, _ = e.identification(np.random.default_rng(0))
    >>> replica = ReplicaData(data, e.model)
    >>> direct_solution(replica).theta.shape, sorted(replica.values)
    ((1, 2), ['gradient_Direct', 'nfev_Direct', 'optimality_Direct'])
    """
    fit = fit_oe(replica.data, stable=replica.direct_barrier, raise_on_failure=False)
    replica.values["optimality_Direct"], replica.values["gradient_Direct"] = fit.optimality, fit.gradient_norm
    replica.values["nfev_Direct"] = fit.n_iterations
    if not fit.converged:
        raise ConvergenceError(f"the OE fit did not converge after {fit.n_iterations} evaluations: {fit.message}")
    return fit.filter


def direct_arx_solution(replica):
    """Direct ARX: the linear least-squares fit of the reference equation (Section 7.1.6).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison.experiments import univariate_experiment
    >>> e = univariate_experiment("E1")
    >>> data, _ = e.identification(np.random.default_rng(0))
    >>> direct_arx_solution(ReplicaData(data, e.model)).theta.shape
    (1, 2)
    """
    return fit_arx(replica.data).filter


#: The solutions of Section 7.1.3 in the thesis's order, plus ARX (Section 7.1.6): name -> function.
REGISTRY = {"Baseline": baseline_solution, "Standard QR": standard_qr_solution,
            "Standard QhatRhat": standard_qhatrhat_solution, "Direct": direct_solution,
            "Direct ARX": direct_arx_solution}

