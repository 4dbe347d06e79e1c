"""The comparison: Chapter 7 (experiments, Monte-Carlo runner, metrics, paired comparisons).

Modules:

- :mod:`~ddfilter_lite.comparison.experiments` -- the experiments of Chapter 7 and one replica of them
- :mod:`~ddfilter_lite.comparison.montecarlo` -- seeded, parallel, resumable Monte-Carlo runs with failure accounting
- :mod:`~ddfilter_lite.comparison.metrics` -- the NRMSE fit (Eq. 7.20) and the SNR (Eq. 7.4)
- :mod:`~ddfilter_lite.comparison.correlation_methods` -- ICM against DCM (ALS): the variance claim of Section 4.2.4
- :mod:`~ddfilter_lite.comparison.paired` -- summaries and paired comparisons of Monte-Carlo results
- :mod:`~ddfilter_lite.comparison.evidence_multivariate` -- evidence for Section 7.2's claims and the errata: outliers,
  estimates on the bound, failures counted against the failing solution, the feedback lag sign, constrained ALS bias
"""

from ddfilter_lite.comparison.correlation_methods import (  # noqa: F401
    CORRELATION_METHODS,
    CorrelationStudy,
    correlation_methods_study,
    two_state_example,
)
from ddfilter_lite.comparison.evidence_multivariate import (  # noqa: F401
    constrained_als_estimates,
    feedback_loop_cross_violations,
    norm_outlier_shares,
    paired_difference_counting_failures,
    share_at_zero,
    tukey_outside_share,
)
from ddfilter_lite.comparison.experiments import (  # noqa: F401
    SOLUTIONS,
    Experiment,
    aerospace_experiment,
    array_name,
    multisine,
    replica_layout,
    run_replica,
    univariate_experiment,
)
from ddfilter_lite.comparison.metrics import (  # noqa: F401
    baseline_fit,
    nrmse_fit,
    snr,
)
from ddfilter_lite.comparison.montecarlo import (  # noqa: F401
    ExperimentResults,
    ReplicaRun,
    load_experiment,
    replica_rngs,
    run_experiment,
    run_replicas,
    science_sources,
)
from ddfilter_lite.comparison.paired import (  # noqa: F401
    columns,
    mean_with_error,
    paired_difference,
    summary_rows,
)

__all__ = [
    "tukey_outside_share",
    "norm_outlier_shares",
    "share_at_zero",
    "paired_difference_counting_failures",
    "feedback_loop_cross_violations",
    "constrained_als_estimates",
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
    "array_name",
    "replica_rngs",
    "ReplicaRun",
    "run_replicas",
    "ExperimentResults",
    "run_experiment",
    "load_experiment",
    "science_sources",
    "nrmse_fit",
    "baseline_fit",
    "snr",
    "summary_rows",
    "paired_difference",
    "mean_with_error",
    "columns",
]
