"""The direct one-step solution: Chapters 4 and 6 (fit the filter itself to the data).

Modules:

- :mod:`~ddfilter_lite.direct.structure` -- the reference equation (6.18) as a regression, and the fit it gives
- :mod:`~ddfilter_lite.direct.oe` -- the OE fit: the least-squares problem, its compiled sensitivities, the starts
- :mod:`~ddfilter_lite.direct.arx` -- the ARX fit: linear least squares on the measured z (Section 6.3)
- :mod:`~ddfilter_lite.direct.barrier` -- the OE fit's stability barrier on the Lyapunov radius of A1
- :mod:`~ddfilter_lite.direct.polynomial` -- a rational direct filter of any order for a scalar z = c2 x
- :mod:`~ddfilter_lite.direct.levenberg` -- Levenberg-Marquardt with first-order optimality (relative offset)
- :mod:`~ddfilter_lite.direct.residuals` -- residual analysis: whiteness and independence tests (Section 7.1.6)
- :mod:`~ddfilter_lite.direct.lorenz` -- the Lorenz-attractor direct filter and its EKF rival (Section 4.2.5)
- :mod:`~ddfilter_lite.direct.parameters` -- the direct filter's parameter counts (Eqs. 6.26, 6.28)
- :mod:`~ddfilter_lite.direct.replicas` -- one Monte-Carlo replica of each of Chapter 6's studies
"""

from ddfilter_lite.direct.arx import fit_arx  # noqa: F401
from ddfilter_lite.direct.barrier import (  # noqa: F401
    BARRIER_WIDTH,
    RHO_MAX,
    lyapunov_radius,
)
from ddfilter_lite.direct.levenberg import (  # noqa: F401
    OPTIMALITY_TOL,
    LMResult,
    levenberg_marquardt,
    relative_offset,
)
from ddfilter_lite.direct.lorenz import (  # noqa: F401
    LORENZ_PARAMETERS,
    LorenzData,
    Network,
    ekf_lorenz,
    fit_network,
    lag_matrix,
    lorenz_step,
    scan_lags,
    select_network,
    simulate_lorenz,
)
from ddfilter_lite.direct.oe import (  # noqa: F401
    MAX_STARTS,
    PLR_ITERATIONS,
    ConvergenceError,
    OEProblem,
    fit_oe,
    oe_evaluate,
    oe_jacobian,
    oe_residuals,
    oe_start,
)
from ddfilter_lite.direct.parameters import (  # noqa: F401
    ParameterCounts,
    parameter_counts,
)
from ddfilter_lite.direct.polynomial import (  # noqa: F401
    RationalFilter,
    RationalFit,
    fit_rational_oe,
    rational_filter_of,
    rational_sensitivity,
)
from ddfilter_lite.direct.replicas import (  # noqa: F401
    barrier_replica,
    oe_arx_replica,
    oe_replica,
)
from ddfilter_lite.direct.residuals import (  # noqa: F401
    ResidualAnalysis,
    WhitenessResult,
    autocorrelation,
    autocovariance,
    cross_correlation,
    oe_residual_autocorrelation,
    residual_analysis,
    whiteness_test,
)
from ddfilter_lite.direct.structure import DirectFit  # noqa: F401

__all__ = [
    "oe_arx_replica",
    "oe_replica",
    "barrier_replica",
    "RationalFilter",
    "RationalFit",
    "fit_rational_oe",
    "rational_filter_of",
    "rational_sensitivity",
    "DirectFit",
    "ConvergenceError",
    "OEProblem",
    "fit_arx",
    "fit_oe",
    "oe_start",
    "oe_evaluate",
    "oe_residuals",
    "oe_jacobian",
    "lyapunov_radius",
    "RHO_MAX",
    "BARRIER_WIDTH",
    "PLR_ITERATIONS",
    "MAX_STARTS",
    "LMResult",
    "levenberg_marquardt",
    "relative_offset",
    "OPTIMALITY_TOL",
    "autocovariance",
    "autocorrelation",
    "WhitenessResult",
    "whiteness_test",
    "cross_correlation",
    "ResidualAnalysis",
    "residual_analysis",
    "oe_residual_autocorrelation",
    "ParameterCounts",
    "parameter_counts",
    "LORENZ_PARAMETERS",
    "LorenzData",
    "lorenz_step",
    "simulate_lorenz",
    "lag_matrix",
    "scan_lags",
    "Network",
    "fit_network",
    "select_network",
    "ekf_lorenz",
]
