"""Evidence of the Section 7.1 and sweep claims: checked against brute force on small fake results."""

import math

import numpy as np
import pytest

from ddfilter_lite.comparison.evidence_univariate import (
    better_solution,
    estimate_spreads,
    fit_quantiles,
    fit_spreads,
    iqr,
    median_losses,
    paired_by_setting,
    paired_intervals,
    replicas_for_halfwidth,
    residual_violation_lags,
    theta_parts,
)
from ddfilter_lite.comparison.experiments import array_name
from ddfilter_lite.comparison.montecarlo import ExperimentResults
from ddfilter_lite.comparison.paired import paired_difference
from ddfilter_lite.direct.residuals import residual_analysis


def fake(fits, estimates=None, name="E0"):
    """ExperimentResults with the given fit columns (solution -> values) and A/C/Q/R estimates."""
    sols = tuple(fits)
    n = len(next(iter(fits.values())))
    arrays = {array_name("fit", s): np.asarray(v, float).reshape(n, 1) for s, v in fits.items()}
    for key, v in (estimates or {}).items():
        arrays[key] = np.asarray(v, float).reshape(n, 1, 1)
    failed = np.column_stack([~np.isfinite(np.asarray(v, float)) for v in fits.values()])
    return ExperimentResults(name, sols, arrays, failed, np.full(failed.shape, "", dtype=object))


def test_iqr_is_the_distance_of_the_quartiles_and_skips_failures():
    x = np.arange(1.0, 102.0)                       # 1..101: quartiles 26 and 76
    assert iqr(x) == pytest.approx(50.0)
    assert iqr(np.r_[x, np.nan]) == pytest.approx(50.0)
    with pytest.raises(ValueError, match="x needs at least 2 finite values; got 1"):
        iqr([np.nan, 1.0])


def test_estimate_spreads_follows_the_order_of_names():
    rng = np.random.default_rng(0)
    res = {f"E{i}": fake({"Baseline": rng.normal(size=400)},
                         {k: s * rng.normal(size=400) for k in "ACQR"}) for i, s in ((1, 1.0), (3, 2.0), (5, 4.0))}
    out = estimate_spreads(res, ["E1", "E3", "E5"])
    assert set(out) == set("ACQR")
    for series in out.values():
        assert series[0] < series[1] < series[2]
        # the normal IQR is 1.349 sigma: within Monte-Carlo error at n = 400
        assert series == pytest.approx([1.349, 2 * 1.349, 4 * 1.349], rel=0.2)
    with pytest.raises(ValueError, match="names"):
        estimate_spreads(res, ["E1", "E9"])


def test_fit_quantiles_and_spreads_match_numpy_on_finite_values():
    a = np.array([1.0, 2.0, 3.0, 4.0, np.nan])
    b = np.array([10.0, 20.0, 30.0, 40.0, 50.0])
    r = fake({"a": a, "b": b})
    assert fit_quantiles(r, ["a", "b"], 50) == {"a": 2.5, "b": 30.0}
    assert fit_spreads(r, ["a", "b"]) == {"a": pytest.approx(1.5), "b": pytest.approx(20.0)}
    with pytest.raises(ValueError, match="q must be"):
        fit_quantiles(r, ["a"], 101)


def test_paired_by_setting_is_paired_difference_per_key():
    rng = np.random.default_rng(1)
    res = {n: fake({"x": rng.normal(size=50) + 1, "y": rng.normal(size=50)}) for n in (50, 200)}
    out = paired_by_setting(res, "x", "y")
    for n, r in res.items():
        assert out[n] == paired_difference(r.fit("x")[:, 0], r.fit("y")[:, 0])
    assert paired_intervals(res, "x", "y") == {n: d["ci"] for n, d in out.items()}
    with pytest.raises(ValueError, match="non-empty mapping"):
        paired_by_setting({}, "x", "y")


def test_median_losses_and_the_better_solution():
    base = np.linspace(90, 91, 21)
    r = fake({"Baseline": base, "S": base - 2.0, "T": base - 5.0})
    assert median_losses({"E": r}, "S") == {"E": pytest.approx(2.0)}
    assert median_losses({"E": r}, "T") == {"E": pytest.approx(5.0)}
    assert better_solution(r, ["T", "S"]) == "S"


def test_replicas_for_halfwidth_scales_with_the_square():
    assert replicas_for_halfwidth(0.2, 1000, 0.1) == 4000     # halve the half-width: four times the replicas
    assert replicas_for_halfwidth(0.05, 1000, 0.1) == 250
    assert replicas_for_halfwidth(0.1, 1000, 0.1) == 1000
    assert replicas_for_halfwidth(0.1001, 3, 0.1) == math.ceil(3 * 1.001 ** 2)
    with pytest.raises(ValueError, match="target"):
        replicas_for_halfwidth(0.1, 10, 0)
    with pytest.raises(ValueError, match="n must"):
        replicas_for_halfwidth(0.1, 0, 0.1)


def test_residual_violation_lags_on_a_residual_built_to_violate():
    rng = np.random.default_rng(2)
    n = 4000
    u = rng.normal(size=n)
    e = rng.normal(size=n)
    e[3:] += 0.5 * u[:-3]                       # the residual follows the input 3 steps later: tau = +3
    ra = residual_analysis(e, u, max_lag=10)
    lags = residual_violation_lags(ra)
    assert 3 in lags["cross"] and 3 in lags["causal"]
    assert all(lag > 0 for lag in lags["causal"]) and 0 not in lags["cross"]
    assert lags["n_auto_lags"] == 10 and lags["n_cross_lags"] == 20
    assert lags["auto"] == sorted(lag for _, lag in ra.auto_violations)
    with pytest.raises(ValueError, match="input_index"):
        residual_violation_lags(ra, input_index=1)


def test_theta_parts_keys_every_experiment_solution_and_entry():
    r = fake({"S": np.zeros(4)})
    r.arrays[array_name("theta", "S")] = np.array([[0.1, 0.2]] * 4)
    est, truth = theta_parts({"E1": r}, {"E1": [[0.1, 0.25]]}, ["E1"], ["S"])
    assert sorted(est) == ["E1 S theta_1", "E1 S theta_2"]
    assert truth == {"E1 S theta_1": 0.1, "E1 S theta_2": 0.25}
    np.testing.assert_array_equal(est["E1 S theta_2"], [0.2] * 4)
    with pytest.raises(ValueError, match="theta0 has 3"):
        theta_parts({"E1": r}, {"E1": [1, 2, 3]}, ["E1"], ["S"])


# -- issue 24: replica evidence for the ledger's stability and the residual rows ----------------------------------------

def test_paired_ci_gives_the_numbers_of_paired_difference():
    from ddfilter_lite.comparison.evidence_univariate import paired_ci
    from ddfilter_lite.comparison.paired import paired_difference

    rng = np.random.default_rng(4)
    a, b = rng.normal(1.0, 2.0, 500), rng.normal(0.0, 2.0, 500)
    a[:7] = np.nan
    d, full = paired_ci(a, b), paired_difference(a, b)
    assert (d["median"], d["ci"], d["n"]) == (full["median"], full["ci"], full["n"])
    with pytest.raises(ValueError, match="too few paired replicas"):
        paired_ci(np.ones(3), np.zeros(3))


def _toy_results(n=40, seed=0):
    from ddfilter_lite.comparison.montecarlo import ExperimentResults

    rng = np.random.default_rng(seed)
    base = rng.normal(80, 3, (n, 1))
    arrays = {"fit_Baseline": base, "fit_Direct": base - rng.exponential(1.0, (n, 1)), "snr_y": np.ones((n, 1))}
    return ExperimentResults("toy", ("Baseline", "Direct"), arrays, np.zeros((n, 2), bool), np.full((n, 2), ""))


def test_results_replicas_resample_every_array_of_an_experiment_together():
    from ddfilter_lite.claims import resample
    from ddfilter_lite.comparison.evidence_univariate import results_replicas

    res = {"E1": _toy_results(40, 0), "E2": _toy_results(30, 1)}
    seen = []
    r = results_replicas(res, lambda rs: seen.append(rs) or {"n": {k: v.n for k, v in rs.items()}}, seed=3)
    assert r.counts() == {"E1": 40, "E2": 30} and r.evidence(r.arrays()) == {"n": {"E1": 40, "E2": 30}}
    groups = resample(r.arrays(), np.random.default_rng(0))
    r.evidence(groups)
    out = seen[-1]["E1"]
    # the loss of each resampled replica is one of the original replicas' losses: the pairs stayed together
    orig = set(np.round((res["E1"].fit("Baseline") - res["E1"].fit("Direct"))[:, 0], 12))
    assert set(np.round((out.fit("Baseline") - out.fit("Direct"))[:, 0], 12)) <= orig
    assert out.failed.shape == (40, 2) and out.solutions == ("Baseline", "Direct")


def test_replica_share_counts_replicas_with_no_lag_or_a_given_lag_outside():
    from ddfilter_lite.comparison.evidence_univariate import replica_share

    auto = np.zeros((10, 25), bool)
    auto[:3, 0] = True     # lag 1 outside in three replicas
    auto[2, 5] = True      # lag 6 outside in one of them
    assert replica_share(auto) == (7, 10) and replica_share(auto, at=1) == (3, 10)
    cross = np.zeros((4, 51), bool)
    cross[1, 24] = True    # tau = -1
    assert replica_share(cross, at=-1, max_lag=25) == (1, 4)
    with pytest.raises(ValueError, match="lag 30 is not among"):
        replica_share(auto, at=30)


def test_residual_outside_matches_the_one_record_analysis_of_replica_0():
    from ddfilter_lite.comparison.evidence_univariate import residual_outside
    from ddfilter_lite.comparison.experiments import univariate_experiment
    from ddfilter_lite.comparison.montecarlo import replica_rngs
    from ddfilter_lite.direct import fit_oe
    from ddfilter_lite.direct.residuals import residual_analysis

    e = univariate_experiment("E6")
    out = residual_outside(e, [2022, 6], 4, max_lag=10)
    d = e.identification(replica_rngs([2022, 6], 4)[0]).data
    lags = residual_violation_lags(residual_analysis(fit_oe(d).residuals, d.y[1:], max_lag=10))
    assert list(np.flatnonzero(out["OE auto"][0]) + 1) == lags["auto"]
    assert list(np.flatnonzero(out["OE cross"][0]) - 10) == lags["cross"]
    assert not out["OE cross"][:, 10].any() and not out["ARX cross"][:, 10].any()   # lag 0 never counted
