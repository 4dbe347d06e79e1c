"""The comparison: Chapter 7 (experiments, Monte-Carlo runner, metrics, paired comparisons).

Modules:

- :mod:`~ddfilter_lite.comparison.experiments` -- the experiments of Chapter 7 and one replica of them
- :mod:`~ddfilter_lite.comparison.solutions` -- the registry of named solutions: one replica's data -> SteadyStateFilter
- :mod:`~ddfilter_lite.comparison.montecarlo` -- the Chapter 7 runs and the in-memory replicas, adapters over the engine
- :mod:`~ddfilter_lite.comparison.metrics` -- the NRMSE fit (Eq. 7.20) and the SNR (Eq. 7.4)
- :mod:`~ddfilter_lite.comparison.correlation_methods` -- ICM against DCM (ALS): the variance claim of Section 4.2.4
- :mod:`~ddfilter_lite.comparison.open_questions` -- the thesis's open questions as replicas: predicted or filtered, z = c2 x
- :mod:`~ddfilter_lite.comparison.warmup` -- compile the package's numba kernels once, before a run: warm_up
- :mod:`~ddfilter_lite.comparison.studies` -- seeded, resumable Monte-Carlo runs of any replica function
- :mod:`~ddfilter_lite.comparison.study_files` -- a Chapter 7 comparison described by a TOML file: the loader
- :mod:`~ddfilter_lite.comparison.paired` -- summaries and paired comparisons of Monte-Carlo results
- :mod:`~ddfilter_lite.comparison.evidence_univariate` -- the evidence numbers of the Section 7.1 and N_ID-sweep claims
- :mod:`~ddfilter_lite.comparison.residual_replicas` -- the direct filter's residual analysis over replicas (Sections
  7.1.6, 7.2.2), one replica at a time, stored and reused through the results store
- :mod:`~ddfilter_lite.comparison.evidence_multivariate` -- evidence for Section 7.2's claims and the errata: outliers,
  estimates on the bound, failures counted against the failing solution, the feedback lag sign, constrained ALS bias
- :mod:`~ddfilter_lite.comparison.evidence_headline` -- the direct solution against each rival over every study's
  stored fits: the Conclusion's rows and the headline page
"""

from ddfilter_lite.comparison.correlation_methods import (  # noqa: F401
    CORRELATION_METHODS,
    CorrelationStudy,
    correlation_methods_study,
    two_state_example,
)
from ddfilter_lite.comparison.evidence_headline import (  # noqa: F401
    median_loss_parts,
    paired_parts,
    paired_under_choices,
    parts_replicas,
    select_parts,
    study_groups,
)
from ddfilter_lite.comparison.evidence_multivariate import (  # noqa: F401
    FAILURE_RULES,
    choices_replicas,
    constrained_als_estimates,
    feedback_loop_cross_violations,
    mean_fits_under_choices,
    norm_outlier_shares,
    paired_difference_counting_failures,
    selection_rule_effect,
    share_at_zero,
    tukey_outside_share,
    verdict_under_choices,
)
from ddfilter_lite.comparison.evidence_univariate import (  # noqa: F401
    better_solution,
    estimate_spreads,
    fit_quantiles,
    fit_spreads,
    iqr,
    median_losses,
    paired_by_setting,
    paired_ci,
    paired_intervals,
    replica_share,
    replicas_for_halfwidth,
    residual_outside,
    residual_violation_lags,
    results_replicas,
    theta_parts,
)
from ddfilter_lite.comparison.experiments import (  # noqa: F401
    FILTER_STARTS,
    SOLUTIONS,
    STANDARD_SOLUTIONS,
    STATE_SOLUTIONS,
    Experiment,
    ExperimentReplica,
    aerospace_experiment,
    check_experiment_solutions,
    check_solutions,
    filter_order,
    multisine,
    refilter,
    replica_layout,
    run_replica,
    score_z,
    univariate_experiment,
)
from ddfilter_lite.comparison.metrics import (  # noqa: F401
    baseline_fit,
    filter_fit,
    nrmse_fit,
    snr,
)
from ddfilter_lite.comparison.montecarlo import (  # noqa: F401
    ExperimentResults,
    ReplicaRun,
    experiment_run_folder,
    load_experiment,
    replica_rngs,
    run_experiment,
    run_replicas,
    run_sweep,
)
from ddfilter_lite.comparison.open_questions import (  # noqa: F401
    ESTIMATE_B_SOLUTIONS,
    STORED_KINDS,
    delayed,
    estimate_b_replica,
    filtered_or_predicted_replica,
    partial_state_replica,
    predictor_theta,
    stored_name,
    subspace_filter_scalar,
)
from ddfilter_lite.comparison.paired import (  # noqa: F401
    columns,
    mean_with_error,
    paired_difference,
    summary_rows,
)
from ddfilter_lite.comparison.residual_replicas import (  # noqa: F401
    oe_arx_residual_replica,
    oe_residual_replica,
    stacked_replica_rows,
)
from ddfilter_lite.comparison.solutions import (  # noqa: F401
    REGISTRY,
    ReplicaData,
    baseline_solution,
    direct_arx_solution,
    direct_solution,
    standard_qhatrhat_solution,
    standard_qr_solution,
)
from ddfilter_lite.comparison.studies import (  # noqa: F401
    StudyReplica,
    StudyResults,
    cluster_client,
    run_study,
)
from ddfilter_lite.comparison.study_files import (  # noqa: F401
    StudyFileError,
    StudySettings,
    load_study,
    read_study,
    studies_dir,
)
from ddfilter_lite.comparison.warmup import WARM_UP, warm_up  # noqa: F401

__all__ = [
    "STANDARD_SOLUTIONS",
    "STATE_SOLUTIONS",
    "check_experiment_solutions",
    "filter_order",
    "score_z",
    "experiment_run_folder",
    "StudyFileError",
    "StudySettings",
    "load_study",
    "read_study",
    "studies_dir",
    "study_groups",
    "paired_parts",
    "median_loss_parts",
    "parts_replicas",
    "paired_under_choices",
    "select_parts",
    "choices_replicas",
    "mean_fits_under_choices",
    "paired_ci",
    "results_replicas",
    "residual_outside",
    "replica_share",
    "oe_arx_residual_replica",
    "oe_residual_replica",
    "stacked_replica_rows",
    "ESTIMATE_B_SOLUTIONS",
    "STORED_KINDS",
    "stored_name",
    "estimate_b_replica",
    "StudyResults",
    "StudyReplica",
    "ExperimentReplica",
    "check_solutions",
    "REGISTRY",
    "ReplicaData",
    "baseline_solution",
    "direct_solution",
    "direct_arx_solution",
    "standard_qhatrhat_solution",
    "standard_qr_solution",
    "cluster_client",
    "run_study",
    "delayed",
    "filtered_or_predicted_replica",
    "partial_state_replica",
    "predictor_theta",
    "subspace_filter_scalar",
    "tukey_outside_share",
    "norm_outlier_shares",
    "share_at_zero",
    "paired_difference_counting_failures",
    "feedback_loop_cross_violations",
    "constrained_als_estimates",
    "selection_rule_effect",
    "FAILURE_RULES",
    "verdict_under_choices",
    "CORRELATION_METHODS",
    "CorrelationStudy",
    "correlation_methods_study",
    "two_state_example",
    "SOLUTIONS",
    "Experiment",
    "univariate_experiment",
    "aerospace_experiment",
    "multisine",
    "run_replica",
    "replica_layout",
    "FILTER_STARTS",
    "refilter",
    "replica_rngs",
    "ReplicaRun",
    "run_replicas",
    "run_sweep",
    "ExperimentResults",
    "run_experiment",
    "load_experiment",
    "filter_fit",
    "nrmse_fit",
    "baseline_fit",
    "snr",
    "summary_rows",
    "paired_difference",
    "mean_with_error",
    "columns",
    "iqr",
    "estimate_spreads",
    "fit_quantiles",
    "fit_spreads",
    "paired_by_setting",
    "paired_intervals",
    "median_losses",
    "better_solution",
    "replicas_for_halfwidth",
    "residual_violation_lags",
    "theta_parts",
    "WARM_UP",
    "warm_up",
]
