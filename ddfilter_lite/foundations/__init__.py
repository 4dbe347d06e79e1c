"""Foundations: Chapters 2-3 (the g-h filter, models, the Kalman filter and its checks).

Modules:

- :mod:`~ddfilter_lite.foundations.gh` -- the g-h filter, step API and batch (Ch. 2, Algorithms 2.1-2.2)
- :mod:`~ddfilter_lite.foundations.predict_correct` -- the predict/correct template (Algorithm 2.3)
- :mod:`~ddfilter_lite.foundations.scales` -- the noisy-scales reasoning of Section 2.1
- :mod:`~ddfilter_lite.foundations.scenarios` -- the three tracking problems of Section 2.2, simulated
- :mod:`~ddfilter_lite.foundations.recursion` -- vectorized first-order linear recursions (``lfilter``)
- :mod:`~ddfilter_lite.foundations.models` -- linear Gaussian state-space models: definition, validation, simulation (Eq. 3.1)
- :mod:`~ddfilter_lite.foundations.gaussian` -- Gaussian conditioning and the stacked form of the model (Appendix A, Eq. 3.12)
- :mod:`~ddfilter_lite.foundations.smoother` -- the Rauch-Tung-Striebel smoother: the state given the whole record
- :mod:`~ddfilter_lite.foundations.densities` -- Table 3.1: prediction, filtering and smoothing densities, computed
- :mod:`~ddfilter_lite.foundations.kalman` -- the Kalman filter, its steady state and the reference equation (6.18) (Ch. 3)
- :mod:`~ddfilter_lite.foundations.riccati` -- the filter's Riccati equation: the gain (3.53) and the DARE (5.27) solver
- :mod:`~ddfilter_lite.foundations.bayes_grid` -- the Bayesian recursion on a grid (Sections 3.2.3-3.2.6)
- :mod:`~ddfilter_lite.foundations.sampling` -- standard errors of sample moments, for Monte-Carlo checks
- :mod:`~ddfilter_lite.foundations.moment_checks` -- Chapter 3's moment statements checked by Monte-Carlo, any noise shape
"""

from ddfilter_lite.foundations.bayes_grid import (  # noqa: F401
    GridDensities,
    gaussian_pdf,
    grid_bayes_filter,
)
from ddfilter_lite.foundations.densities import (  # noqa: F401
    Density,
    brute_force_density,
    table_3_1,
)
from ddfilter_lite.foundations.gaussian import (  # noqa: F401
    condition,
    stacked_moments,
    transition_matrix,
)
from ddfilter_lite.foundations.gh import (  # noqa: F401
    GainRegionWarning,
    GHFilter,
    GHResult,
    gh_filter,
    gh_gains_from_noise,
    gh_lag_error,
    gh_matrices,
    gh_rmse_grid,
    gh_spectral_radius,
    in_stability_region,
    settling_index,
)
from ddfilter_lite.foundations.kalman import (  # noqa: F401
    DetectabilityError,
    KalmanFilter,
    KalmanResult,
    SteadyStateFilter,
    SteadyStateKalman,
    UnstableFilterError,
    kalman_filter,
    kalman_filter_many,
    steady_state_kalman,
    unobservable_modes,
)
from ddfilter_lite.foundations.models import (  # noqa: F401
    LinearStateSpace,
    Trajectory,
    check_covariance,
    check_input,
    check_model,
    desired_variable,
    propagate_moments,
    random_model,
    simulate,
    simulate_many,
    stationary_initial,
)
from ddfilter_lite.foundations.moment_checks import (  # noqa: F401
    NOISE_SHAPES,
    conditional_mean_mse,
    moment_checks,
    simulate_many_noise,
)
from ddfilter_lite.foundations.predict_correct import (  # noqa: F401
    PredictCorrect,
    PredictCorrectRecord,
    ScalarGaussianFilter,
    run_predict_correct,
)
from ddfilter_lite.foundations.recursion import (  # noqa: F401
    MAX_POLYNOMIAL_ORDER,
    state_recursion,
    state_recursion_lfilter,
    state_recursion_loop,
    transfer_coefficients,
)
from ddfilter_lite.foundations.riccati import (  # noqa: F401
    NoStabilizingSolutionError,
    filter_form_gain,
    solve_filter_dare,
)
from ddfilter_lite.foundations.sampling import (  # noqa: F401
    covariance_standard_error,
    max_normal_bound,
    mean_standard_error,
    standardized_error,
)
from ddfilter_lite.foundations.scales import (  # noqa: F401
    Interval,
    admissible_slope_range,
    consistent_interval,
    constant_fits_all_bars,
    hypothesis_error_thresholds,
    inverse_variance_estimate,
    least_squares_line,
    line_fits_all_bars,
    running_mean,
    sample_admissible_paths,
    simulate_readings,
    slope_standard_error,
)
from ddfilter_lite.foundations.scenarios import (  # noqa: F401
    SCENARIOS,
    simulate_scenario,
)
from ddfilter_lite.foundations.smoother import (  # noqa: F401
    SmootherResult,
    joint_smoothing_covariance,
    rts_smoother,
)

__all__ = [
    "NOISE_SHAPES",
    "conditional_mean_mse",
    "moment_checks",
    "simulate_many_noise",
    "SmootherResult",
    "joint_smoothing_covariance",
    "rts_smoother",
    "Density",
    "brute_force_density",
    "table_3_1",
    "GainRegionWarning",
    "GHFilter",
    "GHResult",
    "gh_filter",
    "gh_gains_from_noise",
    "gh_lag_error",
    "gh_rmse_grid",
    "settling_index",
    "gh_matrices",
    "gh_spectral_radius",
    "in_stability_region",
    "PredictCorrect",
    "PredictCorrectRecord",
    "run_predict_correct",
    "ScalarGaussianFilter",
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
    "SCENARIOS",
    "simulate_scenario",
    "state_recursion",
    "state_recursion_lfilter",
    "state_recursion_loop",
    "transfer_coefficients",
    "MAX_POLYNOMIAL_ORDER",
    "LinearStateSpace",
    "Trajectory",
    "simulate",
    "simulate_many",
    "propagate_moments",
    "check_covariance",
    "check_model",
    "check_input",
    "random_model",
    "desired_variable",
    "stationary_initial",
    "condition",
    "stacked_moments",
    "transition_matrix",
    "KalmanFilter",
    "KalmanResult",
    "kalman_filter",
    "kalman_filter_many",
    "filter_form_gain",
    "SteadyStateKalman",
    "steady_state_kalman",
    "solve_filter_dare",
    "SteadyStateFilter",
    "DetectabilityError",
    "UnstableFilterError",
    "NoStabilizingSolutionError",
    "unobservable_modes",
    "GridDensities",
    "grid_bayes_filter",
    "gaussian_pdf",
    "mean_standard_error",
    "covariance_standard_error",
    "standardized_error",
    "max_normal_bound",
]
