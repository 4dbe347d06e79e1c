"""Evidence for the claims of Section 7.2 (the multivariate comparison) and for the errata.

Small functions of Monte-Carlo arrays, each deciding one kind of claim:

- :func:`tukey_outside_share` and :func:`norm_outlier_shares`: how many replicas are
  outliers (Fig. 7.9's "many outliers, above all in Q and R");
- :func:`share_at_zero`: how many estimates sit on the positivity bound (Figs. 7.12-7.13);
- :func:`paired_difference_counting_failures`: the paired comparison of Section 7.2.3 with
  a failed fit counted *against* the solution that failed, not dropped;
- :func:`verdict_under_choices`: that comparison under each of the book's choices (failure
  rule, stability barrier, start of the filters), on runs of the same replicas;
- :func:`feedback_loop_cross_violations`: which sign of lag of the input-residual
  cross-correlation reveals feedback (the lag convention of Sections 7.1.6 and 7.2.2);
- :func:`constrained_als_estimates`: Monte-Carlo of the positivity-constrained ALS estimates
  against the unconstrained least-squares ones (the Conclusion's "unbiased").
"""

from __future__ import annotations

import numpy as np

from ddfilter_lite import _checks
from ddfilter_lite.claims.stability import Replicas
from ddfilter_lite.comparison.paired import paired_difference
from ddfilter_lite.direct.residuals import residual_analysis
from ddfilter_lite.foundations.models import simulate
from ddfilter_lite.standard.covariance import autocovariance_least_squares

__all__ = ["FAILURE_RULES", "verdict_under_choices", "selection_rule_effect", "tukey_outside_share", "norm_outlier_shares", "share_at_zero", "paired_difference_counting_failures",
           "feedback_loop_cross_violations", "constrained_als_estimates", "mean_fits_under_choices",
           "choices_replicas"]


def tukey_outside_share(values, k=1.5):
    """Share of the finite ``values`` outside Tukey's fences ``[q1 - k IQR, q3 + k IQR]``.

    Parameters
    ----------
    values : array_like
        One number per replica; NaN (a failed replica) is left out.
    k : float, default 1.5
        Fence width in interquartile ranges (1.5: the whiskers of a box plot such as Fig. 7.9).

    Returns
    -------
    float
        The fraction in [0, 1].

    Examples
    --------
    One value of seven lies far outside the fences:

    >>> round(tukey_outside_share([1.0, 2.0, 2.0, 3.0, 3.0, 4.0, 40.0]), 6), round(1 / 7, 6)
    (0.142857, 0.142857)
    """
    if not k > 0:
        raise ValueError(f"k (the fence width in IQRs) must be positive; got {k}")
    x = _checks.finite_values(values, "values", 4)
    q1, q3 = np.percentile(x, [25, 75])
    iqr = q3 - q1
    return float(np.mean((x < q1 - k * iqr) | (x > q3 + k * iqr)))


def norm_outlier_shares(arrays, keys=("A", "C", "Q", "R"), k=1.5):
    """Per matrix, the share of replicas whose spectral norm lies outside Tukey's fences (Fig. 7.9).

    Parameters
    ----------
    arrays : mapping
        ``key -> ndarray (n_replicas, r, c)`` of estimated matrices (NaN where a replica failed).
    keys : sequence of str
    k : float, default 1.5

    Returns
    -------
    dict
        ``key -> share`` in [0, 1].

    Examples
    --------
    >>> import numpy as np
    >>> A = np.ones((10, 2, 2))
    >>> A[0] *= 50.0
    >>> norm_outlier_shares({"A": A, "C": np.ones((10, 1, 2))}, keys=("A", "C"))
    {'A': 0.1, 'C': 0.0}
    """
    out = {}
    for key in keys:
        if key not in arrays:
            raise ValueError(f"arrays has no {key!r}; it has {sorted(arrays)}")
        stack = np.asarray(arrays[key], dtype=float)
        if stack.ndim != 3:
            raise ValueError(f"arrays[{key!r}] must have shape (n_replicas, r, c); got {stack.shape}")
        ok = np.all(np.isfinite(stack), axis=(1, 2))
        norms = np.full(stack.shape[0], np.nan)
        norms[ok] = np.linalg.norm(stack[ok], ord=2, axis=(1, 2))
        out[key] = tukey_outside_share(norms, k=k)
    return out


def share_at_zero(values, atol=1e-7):
    """Share of the finite ``values`` with ``|v| < atol``: estimates on the positivity bound.

    Examples
    --------
    >>> share_at_zero([0.0, 1e-9, 0.3, 0.5])
    0.5
    """
    if not atol > 0:
        raise ValueError(f"atol must be positive; got {atol}")
    x = _checks.finite_values(values, "values", 1)
    return float(np.mean(np.abs(x) < atol))


#: The two rules for a replica where a solution failed, as the pages name them.
FAILURE_RULES = ("failed replicas dropped", "failures counted against the failing solution")


def _same_replicas(base, other, name):
    """Raise unless ``other`` holds the same replicas (same data) as ``base``: paired comparisons need it."""
    if other.n != base.n:
        raise ValueError(f"setting {name!r} has {other.n} replicas, the base run {base.n}: they cannot be paired")
    a, b = base.arrays["snr_y"], other.arrays["snr_y"]
    if not np.array_equal(a, b, equal_nan=True):
        raise ValueError(f"setting {name!r} was not run on the base run's data (its SNRs differ): run it with the "
                         "same experiment and seed")


def verdict_under_choices(a, b, settings, level=0.95):
    """Paired mean-fit difference, solution ``a`` minus solution ``b``, under every setting and failure rule.

    Parameters
    ----------
    a, b : str
        Solution names (e.g. ``"Direct"``, ``"Standard QR"``).
    settings : dict
        Setting name -> ``(results_a, results_b)``: the
        :class:`~ddfilter_lite.comparison.montecarlo.ExperimentResults` that hold ``a`` and ``b``
        under that setting. The two may be different runs (e.g. a run of the Direct fit alone
        without its barrier, paired with the base run's Standard QR), but must hold the same
        replicas: the same simulated data, checked by their stored signal-to-noise ratios.
    level : float, default 0.95

    Returns
    -------
    dict
        ``{setting: {rule: result}}`` for each rule of :data:`FAILURE_RULES`: ``result`` is
        :func:`~ddfilter_lite.comparison.paired.paired_difference` of the replicas where both
        have a fit (rule one) or :func:`paired_difference_counting_failures` (rule two), of the
        fit averaged over the state components.

    Raises
    ------
    ValueError
        When a setting's two runs do not hold the same replicas, or a solution is missing.

    Examples
    --------
    Two synthetic runs of the same 40 replicas: Direct is 2 points better in every replica,
    and in the second setting four of its fits failed.

    >>> import numpy as np
    >>> from ddfilter_lite.comparison.montecarlo import ExperimentResults
    >>> rng = np.random.default_rng(0)
    >>> qr = rng.normal(50, 5, (40, 3))
    >>> snr_y = rng.uniform(1, 2, (40, 1))
    >>> def run(direct):
    ...     arrays = {"fit_Direct": direct, "fit_Standard_QR": qr, "snr_y": snr_y}
    ...     failed = np.c_[np.isnan(direct[:, 0]), np.zeros(40, bool)]
    ...     return ExperimentResults("toy", ("Direct", "Standard QR"), arrays, failed, np.full((40, 2), ""))
    >>> lost = qr + 2.0
    >>> lost[:4] = np.nan
    >>> out = verdict_under_choices("Direct", "Standard QR", {"all": (run(qr + 2.0), run(qr + 2.0)),
    ...                                                        "four lost": (run(lost), run(qr))})
    >>> [round(out[s][FAILURE_RULES[0]]["median"], 2) for s in out]
    [2.0, 2.0]
    >>> out["four lost"][FAILURE_RULES[0]]["n"], out["four lost"][FAILURE_RULES[1]]["failed_a"]
    (36, 4)
    """
    if not settings:
        raise ValueError("settings must name at least one setting -> (results_a, results_b)")
    out = {}
    for name, (res_a, res_b) in settings.items():
        _same_replicas(res_a, res_b, name)
        for res, sol in ((res_a, a), (res_b, b)):
            if sol not in res.solutions:
                raise ValueError(f"setting {name!r}: the run {res.experiment!r} has no solution {sol!r} "
                                 f"(it has {list(res.solutions)})")
        fa, fb = np.mean(res_a.fit(a), axis=1), np.mean(res_b.fit(b), axis=1)
        out[name] = {FAILURE_RULES[0]: paired_difference(fa, fb, level=level),
                     FAILURE_RULES[1]: paired_difference_counting_failures(fa, fb, level=level)}
    return out


def paired_difference_counting_failures(a, b, level=0.95):
    """Median paired difference ``a - b`` with a failed fit counted against the solution that failed.

    The rule: a failed replica of one solution (NaN) counts as fit ``-inf``, the worst possible, so
    the other solution wins that replica whatever its fit; a replica where both failed is a tie
    (difference 0). No replica is dropped. The interval is the distribution-free sign-test interval
    of the median (order statistics), as in :func:`ddfilter_lite.comparison.paired.paired_difference`.

    Returns
    -------
    dict
        ``median``, ``ci`` (low, high; infinite only when failures decide the interval's end),
        ``frac_a_better``, ``n``, ``failed_a``, ``failed_b``, ``failed_both``.

    Examples
    --------
    A failed replica of ``b`` (NaN) counts as a win for ``a``, whatever ``a``'s fit:

    >>> import numpy as np
    >>> a = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    >>> b = np.array([2.0, 2.0, 2.0, np.nan, np.nan, np.nan, np.nan])
    >>> d = paired_difference_counting_failures(a, b)
    >>> d["median"], d["frac_a_better"], d["failed_b"], d["n"]
    (inf, 0.5714285714285714, 4, 7)
    """
    from scipy import stats

    a = np.asarray(a, dtype=float).ravel()
    b = np.asarray(b, dtype=float).ravel()
    if a.shape != b.shape:
        raise ValueError(f"a and b must be paired (same shape); got {a.shape} and {b.shape}")
    if np.any(np.isinf(a)) or np.any(np.isinf(b)):
        raise ValueError("a and b must be fits (finite) or NaN for a failed replica; got inf")
    fa, fb = np.isnan(a), np.isnan(b)
    with np.errstate(invalid="ignore"):  # -inf - -inf where both failed: set to a tie below
        d = np.where(fa, -np.inf, a) - np.where(fb, -np.inf, b)
    d[fa & fb] = 0.0
    n = d.size
    if n < 6:
        raise ValueError(f"too few paired replicas for a comparison: {n}")
    d = np.sort(d)
    k = int(stats.binom.ppf((1 - level) / 2, n, 0.5))
    lo, hi = d[max(k - 1, 0)], d[min(n - k, n - 1)]
    return {"median": float(np.median(d)), "ci": (float(lo), float(hi)), "frac_a_better": float(np.mean(d > 0)),
            "n": n, "failed_a": int(fa.sum()), "failed_b": int(fb.sum()), "failed_both": int((fa & fb).sum())}


def feedback_loop_cross_violations(gain=0.5, b=1.0, n=5000, max_lag=20, rng=None, level=0.99):
    """Which lags of the input-residual cross-correlation show feedback, on a loop where they must.

    The plant :math:`y_k = b\\,u_{k-1} + e_k` (white ``e``) runs in closed loop with the
    controller :math:`u_k = -g\\,y_{k-1} + r_k` (white reference ``r``): the input reacts to the
    past output, hence to the past residual. The plant's ``b`` is fitted by least squares (the
    right structure, consistent here since :math:`u_{k-1}` is independent of :math:`e_k`), and
    the residual-input cross-correlation is tested with
    :func:`~ddfilter_lite.direct.residuals.residual_analysis`, whose lag convention is Ljung's:
    :math:`\\hat R_{eu}(\\tau) = \\frac1N\\sum_k e_{k+\\tau}u_k`, positive ``tau`` = residual after
    the input.

    Returns
    -------
    dict
        ``negative``, ``positive``, ``zero``: number of lags outside the ``level`` bounds at
        ``tau < 0`` (residual before the input), ``tau > 0`` and ``tau = 0``; ``b_hat``; ``lags``
        (the violating lags).

    Examples
    --------
    In closed loop the input follows the residual: violations at negative lags, none at positive ones:

    >>> out = feedback_loop_cross_violations(n=2000, rng=0)
    >>> out["negative"] > 0, out["positive"], round(out["b_hat"], 1)
    (True, 0, 1.0)
    """
    for name, v in (("gain", gain), ("b", b)):
        if not np.isfinite(v):
            raise ValueError(f"{name} must be finite; got {v}")
    if not abs(gain * b) < 1:
        raise ValueError(f"the loop must be stable: |gain * b| < 1; got gain={gain}, b={b}")
    if int(n) < 10 * (max_lag + 1):
        raise ValueError(f"n must be at least 10 (max_lag + 1) = {10 * (max_lag + 1)}; got {n}")
    rng = np.random.default_rng(rng)
    n = int(n)
    e, r = rng.standard_normal(n), rng.standard_normal(n)
    y, u = np.zeros(n), np.zeros(n)
    for k in range(1, n):
        y[k] = b * u[k - 1] + e[k]
        u[k] = -gain * y[k - 1] + r[k]
    yk, uk1 = y[1:], u[:-1]
    b_hat = float(uk1 @ yk / (uk1 @ uk1))
    resid = yk - b_hat * uk1
    ra = residual_analysis(resid[:, None], u[1:, None], max_lag=max_lag, level=level)
    lags = sorted(lag for _, _, lag in ra.cross_violations)
    return {"negative": sum(lag < 0 for lag in lags), "positive": sum(lag > 0 for lag in lags),
            "zero": sum(lag == 0 for lag in lags), "b_hat": b_hat, "lags": lags}


def constrained_als_estimates(model, n_samples, n_replicas, rng, m=15, burn_in=200):
    """Monte-Carlo of ALS on the true ``A``, ``C``: constrained (PSD) and unconstrained estimates of Q, R.

    Each replica simulates ``burn_in + n_samples`` outputs of ``model`` (stationary start not
    required: the first ``burn_in`` are dropped; an input of the model is held at zero) and runs
    :func:`~ddfilter_lite.standard.covariance.autocovariance_least_squares` with the true ``A``
    and ``C`` and full Q, R.

    Returns
    -------
    dict of ndarray
        ``Q``, ``R`` (constrained, shape (n_replicas, nx, nx) and (n_replicas, ny, ny)), ``Q_ls``,
        ``R_ls`` (the unconstrained least-squares solution (5.42)).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.foundations import LinearStateSpace
    >>> model = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    >>> est = constrained_als_estimates(model, 2000, 3, np.random.default_rng(0))
    >>> est["Q"].shape, est["R_ls"].shape, bool(np.all(est["Q"] >= 0) and np.all(est["R"] >= 0))
    ((3, 1, 1), (3, 1, 1), True)
    """
    n_samples, n_replicas = int(n_samples), int(n_replicas)
    if n_replicas < 2:
        raise ValueError(f"n_replicas must be at least 2; got {n_replicas}")
    if n_samples < 2 * m:
        raise ValueError(f"n_samples must be at least 2 m = {2 * m}; got {n_samples}")
    rng = np.random.default_rng(rng)
    out = {"Q": [], "R": [], "Q_ls": [], "R_ls": []}
    for _ in range(n_replicas):
        u = np.zeros((burn_in + n_samples, model.nu)) if model.nu else None
        y = simulate(model, burn_in + n_samples, rng, u=u).y[burn_in:]
        res = autocovariance_least_squares(model.A, model.C, y, m=m)
        for key in out:
            out[key].append(getattr(res, key))
    return {key: np.array(v) for key, v in out.items()}


def selection_rule_effect(experiment, n_replicas, seed):
    """Standard QhatRhat with the ALS selection rule against the solver's own pick, on the same data.

    Where the ALS design is rank deficient (the multivariate example), ``selection="min-norm"``
    (the package's rule, unique) and ``selection="solver"`` (whichever optimal point a cold
    solver returns) can give different (Q, R) on the same identification set. Each replica
    fits both on one record of ``experiment`` and scores them on its validation set.

    Parameters
    ----------
    experiment : Experiment
    n_replicas : int
    seed : int or sequence of int

    Returns
    -------
    dict
        Per selection (``"min-norm"``, ``"solver"``): ``fit`` (n_replicas, nx) NRMSE fits, NaN
        where the fit failed; ``failed`` (n_replicas,) bool; ``trace_q`` (n_replicas,) the trace of
        Q_hat, NaN where it failed.

    Examples
    --------
    With a full-rank ALS design (this scalar example) both selections give the same filter:

    >>> import numpy as np
    >>> from ddfilter_lite.comparison import Experiment
    >>> from ddfilter_lite.foundations import LinearStateSpace, stationary_initial
    >>> model = stationary_initial(LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]]))
    >>> experiment = Experiment("demo", model, np.array([[0.5]]), n_id=300, n_vl=300)
    >>> out = selection_rule_effect(experiment, 2, 0)
    >>> sorted(out), bool(np.allclose(out["min-norm"]["fit"], out["solver"]["fit"]))
    (['min-norm', 'solver'], True)
    """
    from ddfilter_lite.comparison.metrics import filter_fit
    from ddfilter_lite.comparison.montecarlo import replica_rngs
    from ddfilter_lite.standard.solution import standard_solution

    n = int(n_replicas)
    out = {s: {"fit": np.full((n, experiment.model.nx), np.nan), "failed": np.zeros(n, bool),
               "trace_q": np.full(n, np.nan)} for s in ("min-norm", "solver")}
    B = experiment.model.B if experiment.model.nu else None
    for i, rng in enumerate(replica_rngs(seed, n)):
        data, tr = experiment.identification(rng)
        for sel, rec in out.items():
            try:
                sol = standard_solution(data, B=B, selection=sel)
                flt = sol.filter.require_stable()      # UnstableFilterError, counted below like any failure
                rec["fit"][i] = filter_fit(flt, tr.y, tr.x, experiment.n_id, tr.u if B is not None else None)
                rec["trace_q"][i] = float(np.trace(sol.Q))
            except Exception:   # counted: the Riccati equation may have no stabilizing solution
                rec["failed"][i] = True
    return out


def mean_fits_under_choices(solutions, settings):
    """The fit averaged over the state components, per setting and solution: ``{setting: {solution: (n,)}}``
    (NaN where the solution failed), from the settings of :func:`verdict_under_choices`.

    ``settings`` maps a setting to ``(results_a, results_b)`` as there; ``solutions`` is ``(a, b, ...)``: the
    first is read from ``results_a``, every other from ``results_b``.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison.montecarlo import ExperimentResults
    >>> run = ExperimentResults("toy", ("Direct", "Standard QR"), {"fit_Direct": np.ones((6, 3)),
    ...                         "fit_Standard_QR": np.zeros((6, 3)), "snr_y": np.ones((6, 1))},
    ...                         np.zeros((6, 2), bool), np.full((6, 2), ""))
    >>> out = mean_fits_under_choices(("Direct", "Standard QR"), {"base": (run, run)})
    >>> out["base"]["Direct"].shape, float(out["base"]["Standard QR"][0])
    ((6,), 0.0)
    """
    if len(solutions) < 2 or not settings:
        raise ValueError("need at least two solutions and one setting")
    out = {}
    for name, (res_a, res_b) in settings.items():
        _same_replicas(res_a, res_b, name)
        out[name] = {sol: np.mean((res_a if j == 0 else res_b).fit(sol), axis=1) for j, sol in enumerate(solutions)}
    return out


def choices_replicas(a, b, settings, seed=None, level=0.95):
    """:func:`verdict_under_choices` as :class:`~ddfilter_lite.claims.stability.Replicas`: one group (every
    setting holds the same replicas, resampled together), evidence ``{"diff_ci": {"<setting>, <rule>": ci}}``
    for the two failure rules of :data:`FAILURE_RULES`.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison.montecarlo import ExperimentResults
    >>> rng = np.random.default_rng(0)
    >>> qr = rng.normal(50, 5, (40, 3))
    >>> run = ExperimentResults("toy", ("Direct", "Standard QR"), {"fit_Direct": qr + 2, "fit_Standard_QR": qr,
    ...                         "snr_y": np.ones((40, 1))}, np.zeros((40, 2), bool), np.full((40, 2), ""))
    >>> r = choices_replicas("Direct", "Standard QR", {"base": (run, run)}, seed=1)
    >>> r.evidence(r.arrays())["diff_ci"]["base, " + FAILURE_RULES[0]]
    (2.0, 2.0)
    """
    fits = mean_fits_under_choices((a, b), settings)
    samples = {"multivariate": {f"{s}\x1f{sol}": v for s, by_sol in fits.items() for sol, v in by_sol.items()}}

    def evidence(groups):
        g = groups["multivariate"]
        out = {}
        for s in fits:
            fa, fb = g[f"{s}\x1f{a}"], g[f"{s}\x1f{b}"]
            ok = np.isfinite(fa) & np.isfinite(fb)
            d = np.sort(fa[ok] - fb[ok])
            from scipy import stats

            k = int(stats.binom.ppf((1 - level) / 2, d.size, 0.5))
            out[f"{s}, {FAILURE_RULES[0]}"] = (float(d[max(k - 1, 0)]), float(d[min(d.size - k, d.size - 1)]))
            out[f"{s}, {FAILURE_RULES[1]}"] = paired_difference_counting_failures(fa, fb, level=level)["ci"]
        return {"diff_ci": out}

    return Replicas(samples, evidence, seed=seed)
