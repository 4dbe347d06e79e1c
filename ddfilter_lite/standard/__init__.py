"""The standard two-step solution: Chapter 5 (identify A and C, estimate Q and R, design the Kalman filter).

Modules:

- :mod:`~ddfilter_lite.standard.identification` -- IV and LS identification of A and C from the desired variable (Section 5.1)
- :mod:`~ddfilter_lite.standard.covariance` -- noise covariances by autocovariance least squares (Section 5.2.1)
- :mod:`~ddfilter_lite.standard.icm` -- Q and R by the indirect correlation method (Algorithm 4.1)
- :mod:`~ddfilter_lite.standard.subspace` -- N4SID: (A, B, C) and the innovation-form gain from (y, u)
- :mod:`~ddfilter_lite.standard.solution` -- the Standard QR and Standard QhatRhat filters (Eq. 7.11): identify, estimate, design
- :mod:`~ddfilter_lite.standard.datasets` -- simulated identification sets: model, desired variable, D_ID
- :mod:`~ddfilter_lite.standard.replicas` -- one Monte-Carlo replica of each of Chapter 5's studies
"""

from ddfilter_lite.standard.covariance import (  # noqa: F401
    DEFAULT_LAGS,
    NULL_PENALTY,
    SELECTIONS,
    ALSResult,
    ALSSolverError,
    als_design,
    autocovariance_least_squares,
    default_predictor_gain,
    innovations,
    sample_autocovariances,
    structure_basis,
)
from ddfilter_lite.standard.datasets import (  # noqa: F401
    SimulatedIdentification,
    simulate_identification,
)
from ddfilter_lite.standard.icm import (  # noqa: F401
    ICMResult,
    icm_from_autocovariances,
    indirect_correlation_method,
    innovation_autocovariances,
)
from ddfilter_lite.standard.identification import (  # noqa: F401
    MAX_CONDITION,
    IdentificationData,
    InstrumentError,
    a_instrumental,
    a_least_squares,
    c_instrumental,
    c_least_squares,
    least_squares_bias,
)
from ddfilter_lite.standard.replicas import (  # noqa: F401
    als_elements_replica,
    als_lags_replica,
    als_paths_replica,
    als_replica,
    identification_replica,
)
from ddfilter_lite.standard.solution import (  # noqa: F401
    IdentifiedSystem,
    StandardSolution,
    design_filter,
    estimate_noise,
    identify_system,
    standard_solution,
)
from ddfilter_lite.standard.subspace import (  # noqa: F401
    SubspaceFilter,
    SubspaceModel,
    subspace_filter,
    subspace_identification,
)

__all__ = [
    "SubspaceFilter",
    "SubspaceModel",
    "subspace_filter",
    "subspace_identification",
    "ICMResult",
    "icm_from_autocovariances",
    "indirect_correlation_method",
    "innovation_autocovariances",
    "IdentificationData",
    "a_least_squares",
    "a_instrumental",
    "c_least_squares",
    "c_instrumental",
    "least_squares_bias",
    "InstrumentError",
    "MAX_CONDITION",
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
    "StandardSolution",
    "standard_solution",
    "IdentifiedSystem",
    "identify_system",
    "estimate_noise",
    "design_filter",
    "SimulatedIdentification",
    "simulate_identification",
    "identification_replica",
    "als_replica",
    "als_paths_replica",
    "als_elements_replica",
    "als_lags_replica",
]
