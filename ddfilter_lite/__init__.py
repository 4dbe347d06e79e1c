"""ddfilter_lite: the science of the executable companion book to

L. Maurelli, *Learning to filtering: a comparison of data-driven solutions to the
filtering design problem*, PhD thesis, University of Bergamo, 2022.

The package follows the thesis. Every solution of the filtering design problem ends as a
:class:`~ddfilter_lite.foundations.kalman.SteadyStateFilter`, the parameter matrix
:math:`\\theta = [A_1, B_{y0}, B_{u1}]` of the reference equation (6.18). The package
imports nothing of the book's tooling (``booktools``: build, figures, export, site check).

Every public name is re-exported here, so ``from ddfilter_lite import fit_oe`` works.

Modules, by subpackage (one concept each):

- :mod:`~ddfilter_lite.thesis_data` -- the thesis's numbers, shipped in ``data/``
- :mod:`~ddfilter_lite.history` -- Chapter 1: Table 1.1 checked against the thesis's bibliography
- :mod:`~ddfilter_lite.claims` -- the claims ledger: the thesis's claims as data, judged by rules with named tolerances
- :mod:`~ddfilter_lite._checks` -- (private) the argument validators every module uses: finite scalar,
  finite entries (failed replicas dropped), series, matrix of a shape, covariance, symmetrize, spectral radius

:mod:`~ddfilter_lite.foundations` (Chapters 2-3)

- :mod:`~ddfilter_lite.foundations.gh` -- the g-h filter, step API and batch (Algorithms 2.1-2.2)
- :mod:`~ddfilter_lite.foundations.predict_correct` -- the predict/correct template (Algorithm 2.3)
- :mod:`~ddfilter_lite.foundations.scales` -- the noisy-scales reasoning of Section 2.1
- :mod:`~ddfilter_lite.foundations.scenarios` -- the three tracking problems of Section 2.2, simulated
- :mod:`~ddfilter_lite.foundations.recursion` -- vectorized first-order linear recursions (``lfilter``)
- :mod:`~ddfilter_lite.foundations.models` -- linear Gaussian state-space models (Eq. 3.1): validation, simulation
- :mod:`~ddfilter_lite.foundations.gaussian` -- Gaussian conditioning on the stacked model (Appendix A, Eq. 3.12)
- :mod:`~ddfilter_lite.foundations.smoother` -- the Rauch-Tung-Striebel smoother: the state given the whole record
- :mod:`~ddfilter_lite.foundations.densities` -- Table 3.1: prediction, filtering and smoothing densities, computed
- :mod:`~ddfilter_lite.foundations.kalman` -- the Kalman filter, its steady state, the reference equation (6.18)
- :mod:`~ddfilter_lite.foundations.riccati` -- the filter's Riccati equation: the gain (3.53) and the DARE (5.27) solver
- :mod:`~ddfilter_lite.foundations.bayes_grid` -- the Bayesian recursion on a grid (Sections 3.2.3-3.2.6)
- :mod:`~ddfilter_lite.foundations.sampling` -- standard errors of sample moments, for Monte-Carlo checks
- :mod:`~ddfilter_lite.foundations.moment_checks` -- Chapter 3's moment statements checked by Monte-Carlo, any noise shape

:mod:`~ddfilter_lite.standard` (Chapter 5, the standard two-step solution)

- :mod:`~ddfilter_lite.standard.identification` -- IV and LS identification of A and C (Section 5.1)
- :mod:`~ddfilter_lite.standard.covariance` -- Q and R by autocovariance least squares (Section 5.2.1)
- :mod:`~ddfilter_lite.standard.icm` -- Q and R by the indirect correlation method (Algorithm 4.1)
- :mod:`~ddfilter_lite.standard.subspace` -- N4SID: (A, B, C) and the innovation-form gain from (y, u)
- :mod:`~ddfilter_lite.standard.solution` -- the Standard QR and Standard QhatRhat filters (Eq. 7.11)
- :mod:`~ddfilter_lite.standard.datasets` -- simulated identification sets (model, desired variable, D_ID)
- :mod:`~ddfilter_lite.standard.replicas` -- one Monte-Carlo replica of each of Chapter 5's studies

:mod:`~ddfilter_lite.direct` (Chapters 4 and 6, the direct one-step solution)

- :mod:`~ddfilter_lite.direct.structure` -- the reference equation (6.18) as a regression; the fit it gives
- :mod:`~ddfilter_lite.direct.oe` -- the OE fit of the reference equation: problem, sensitivities, starts (Section 6.3)
- :mod:`~ddfilter_lite.direct.arx` -- the ARX fit: linear least squares on the measured z (Section 6.3)
- :mod:`~ddfilter_lite.direct.barrier` -- the OE fit's stability barrier on the Lyapunov radius of A1
- :mod:`~ddfilter_lite.direct.polynomial` -- a rational direct filter of any order for a scalar z = c2 x
- :mod:`~ddfilter_lite.direct.levenberg` -- Levenberg-Marquardt with first-order optimality (relative offset)
- :mod:`~ddfilter_lite.direct.residuals` -- residual analysis: whiteness and independence (Section 7.1.6)
- :mod:`~ddfilter_lite.direct.lorenz` -- the Lorenz-attractor direct filter and its EKF rival (Section 4.2.5)
- :mod:`~ddfilter_lite.direct.parameters` -- the direct filter's parameter counts (Eqs. 6.26, 6.28)
- :mod:`~ddfilter_lite.direct.replicas` -- one Monte-Carlo replica of each of Chapter 6's studies

:mod:`~ddfilter_lite.engine` (the Monte-Carlo engine every run of the book goes through)

- :mod:`~ddfilter_lite.engine.seeds` -- one normal form per seed; replica ``i`` draws from child ``i``
- :mod:`~ddfilter_lite.engine.environment` -- the numeric environment (numpy, scipy, BLAS kernels) and the science sources
- :mod:`~ddfilter_lite.engine.blocks` -- a stored block: self-describing, checksummed, written atomically, verified
- :mod:`~ddfilter_lite.engine.store` -- a run's folder: verified blocks by replica index, manifest, block locks
- :mod:`~ddfilter_lite.engine.backends` -- this process, local workers that die with their parent, or Dask
- :mod:`~ddfilter_lite.engine.results` -- the one results type: arrays by replica, failures with type and message
- :mod:`~ddfilter_lite.engine.runner` -- the loop: missing replicas in blocks, stored, resumed, loaded verified
- :mod:`~ddfilter_lite.engine.export` -- a stored run as CSV (and Parquet) with its seed and definition; two runs compared

:mod:`~ddfilter_lite.comparison` (Chapter 7)

- :mod:`~ddfilter_lite.comparison.experiments` -- the experiments of Chapter 7 and one replica of them
- :mod:`~ddfilter_lite.comparison.solutions` -- the registry of named solutions: one replica's data -> SteadyStateFilter
- :mod:`~ddfilter_lite.comparison.montecarlo` -- the Chapter 7 runs and the in-memory replicas, over the engine
- :mod:`~ddfilter_lite.comparison.metrics` -- the NRMSE fit (Eq. 7.20) and the SNR (Eq. 7.4)
- :mod:`~ddfilter_lite.comparison.correlation_methods` -- ICM against DCM (ALS): the variance claim of Section 4.2.4
- :mod:`~ddfilter_lite.comparison.open_questions` -- the thesis's open questions as replicas: predicted or filtered, z = c2 x
- :mod:`~ddfilter_lite.comparison.warmup` -- compile the package's numba kernels once, before a run: warm_up
- :mod:`~ddfilter_lite.comparison.studies` -- seeded, resumable Monte-Carlo runs of any replica function
- :mod:`~ddfilter_lite.comparison.study_files` -- a Chapter 7 comparison described by a TOML file: the loader
- :mod:`~ddfilter_lite.comparison.paired` -- summaries and paired comparisons of Monte-Carlo results
- :mod:`~ddfilter_lite.comparison.evidence_univariate` -- the evidence numbers of the Section 7.1 and N_ID-sweep claims
- :mod:`~ddfilter_lite.comparison.residual_replicas` -- the residual analysis of the direct filter over replicas (7.1.6, 7.2.2), stored
- :mod:`~ddfilter_lite.comparison.evidence_multivariate` -- evidence for Section 7.2's claims and the errata
"""

from ddfilter_lite import claims, comparison, direct, engine, foundations, history, standard, thesis_data
from ddfilter_lite.claims import *  # noqa: F403
from ddfilter_lite.comparison import *  # noqa: F403
from ddfilter_lite.direct import *  # noqa: F403
from ddfilter_lite.engine import *  # noqa: F403
from ddfilter_lite.foundations import *  # noqa: F403
from ddfilter_lite.history import *  # noqa: F403
from ddfilter_lite.standard import *  # noqa: F403

__version__ = "0.1.0"

__all__ = [
    "claims", "comparison", "direct", "engine", "foundations", "history", "standard", "thesis_data",
    *foundations.__all__, *standard.__all__, *direct.__all__, *engine.__all__, *comparison.__all__, *history.__all__,
    *claims.__all__,
]
