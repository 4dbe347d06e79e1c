"""Tests of ddfilter_lite.comparison.evidence_multivariate against closed forms and a second method."""

import numpy as np
import pytest
from scipy import stats

from ddfilter_lite.comparison.evidence_multivariate import (
    constrained_als_estimates,
    feedback_loop_cross_violations,
    norm_outlier_shares,
    paired_difference_counting_failures,
    share_at_zero,
    tukey_outside_share,
    verdict_under_choices,
)
from ddfilter_lite.comparison.experiments import array_name
from ddfilter_lite.comparison.paired import paired_difference
from ddfilter_lite.foundations.models import LinearStateSpace, stationary_initial


def test_tukey_share_by_hand_and_normal_closed_form():
    assert tukey_outside_share([1, 2, 3, 4, 5, 6, 7, 8, 100, np.nan]) == pytest.approx(1 / 9)
    x = np.random.default_rng(0).standard_normal(400_000)
    # normal: fences at q3 + 1.5 IQR = 4 * 0.6745 sigma; two tails
    expected = 2 * stats.norm.sf(4 * stats.norm.ppf(0.75))
    assert tukey_outside_share(x) == pytest.approx(expected, abs=4 * np.sqrt(expected / x.size))
    with pytest.raises(ValueError, match="k"):
        tukey_outside_share(x, k=0)


def test_norm_outlier_shares_uses_the_spectral_norm():
    scales = np.r_[np.ones(9), 50.0]
    A = np.array([np.diag([s, -2 * s]) for s in scales])  # spectral norm 2 s
    A[0] = np.nan  # a failed replica is left out
    out = norm_outlier_shares({"A": A}, keys=("A",))
    assert out["A"] == pytest.approx(1 / 9)
    with pytest.raises(ValueError, match="no 'Q'"):
        norm_outlier_shares({"A": A}, keys=("Q",))


def test_share_at_zero():
    assert share_at_zero([0.0, 1e-9, 0.5, np.nan, 2.0]) == pytest.approx(0.5)


def test_counting_failures_equals_paired_difference_without_failures():
    rng = np.random.default_rng(1)
    a, b = rng.normal(80, 5, 101), rng.normal(79, 5, 101)
    got, ref = paired_difference_counting_failures(a, b), paired_difference(a, b)
    assert got["median"] == ref["median"] and got["ci"] == ref["ci"]


def test_failures_count_against_the_failing_solution():
    a = np.array([1.0, 2, 3, 4, 5, 6, np.nan, np.nan, 7.0])
    b = np.array([2.0, 3, 4, 5, 6, 7, 1.0, np.nan, np.nan])
    out = paired_difference_counting_failures(a, b)
    # differences: six -1, one -inf (a failed), one tie (both failed), one +inf (b failed)
    assert out["median"] == -1.0
    assert (out["failed_a"], out["failed_b"], out["failed_both"]) == (2, 2, 1)
    assert out["frac_a_better"] == pytest.approx(1 / 9)
    with pytest.raises(ValueError, match="paired"):
        paired_difference_counting_failures(a, b[:-1])


def test_feedback_shows_at_negative_lags_only():
    closed = feedback_loop_cross_violations(gain=0.5, n=20_000, rng=3)
    assert closed["negative"] >= 5 and -1 in closed["lags"]
    assert closed["positive"] <= 2  # 20 lags at 99 %: chance allows about 0.2
    assert closed["b_hat"] == pytest.approx(1.0, abs=0.05)
    open_loop = feedback_loop_cross_violations(gain=0.0, n=20_000, rng=3)
    assert open_loop["negative"] <= 2
    with pytest.raises(ValueError, match="stable"):
        feedback_loop_cross_violations(gain=2.0)


def test_constrained_als_is_biased_where_the_unconstrained_is_not():
    # univariate, identifiable, small R: the constrained R_hat hits zero and is biased upward
    model = stationary_initial(LinearStateSpace([[0.8]], [[3.0]], [[0.01]], [[0.0025]]))
    out = constrained_als_estimates(model, 200, 150, np.random.default_rng(4))
    r, r_ls = out["R"][:, 0, 0], out["R_ls"][:, 0, 0]
    z = (r.mean() - 0.0025) / (r.std(ddof=1) / np.sqrt(r.size))
    assert z > 4
    assert np.all(r >= 0) and np.mean(r == 0) > 0.1
    assert r_ls.mean() < r.mean()


def test_the_selection_rule_effect_compares_both_picks_on_the_same_data():
    from ddfilter_lite.comparison.evidence_multivariate import selection_rule_effect
    from ddfilter_lite.comparison.experiments import aerospace_experiment, univariate_experiment

    # identifiable (univariate): the two selections are the same estimate
    uni = selection_rule_effect(univariate_experiment("E1"), 3, seed=1)
    np.testing.assert_allclose(uni["min-norm"]["fit"], uni["solver"]["fit"], rtol=1e-6)
    # rank deficient (multivariate): both are reported, replica by replica, failures counted
    multi = selection_rule_effect(aerospace_experiment(), 4, seed=2)
    for rec in multi.values():
        assert rec["fit"].shape == (4, 3) and rec["failed"].shape == (4,)
        assert np.all(np.isnan(rec["trace_q"]) == rec["failed"])


def _results(name, fits, snr_seed=0):
    from ddfilter_lite.comparison.montecarlo import ExperimentResults

    n = next(iter(fits.values())).shape[0]
    arrays = {array_name("fit", s): f for s, f in fits.items()}
    arrays["snr_y"] = np.random.default_rng(snr_seed).uniform(1, 2, (n, 1))
    failed = np.array([np.isnan(f).any(axis=1) for f in fits.values()]).T
    return ExperimentResults(name, tuple(fits), arrays, failed, np.full(failed.shape, ""))


def test_verdict_under_choices_pairs_runs_of_the_same_replicas():
    rng = np.random.default_rng(3)
    n = 60
    qr = rng.normal(50, 5, (n, 3))
    direct = qr + rng.normal(1.0, 0.5, (n, 3))
    direct[:4] = np.nan  # four failed Direct fits
    base = _results("base", {"Direct": direct, "Standard QR": qr})
    alone = _results("no barrier", {"Direct": qr + 2.0})  # another run of Direct alone, same replicas
    out = verdict_under_choices("Direct", "Standard QR", {"base": (base, base), "no barrier": (alone, base)})
    drop, count = out["base"]["failed replicas dropped"], out["base"]["failures counted against the failing solution"]
    by_hand = paired_difference(direct.mean(axis=1), qr.mean(axis=1))  # the rule-one result is paired_difference's
    assert drop == by_hand and drop["n"] == n - 4
    assert count["n"] == n and count["failed_a"] == 4 and count["ci"][0] < drop["ci"][0]
    assert out["no barrier"]["failed replicas dropped"]["median"] == pytest.approx(2.0)
    other_data = _results("other", {"Direct": qr}, snr_seed=1)
    with pytest.raises(ValueError, match="not run on the base run's data"):
        verdict_under_choices("Direct", "Standard QR", {"x": (other_data, base)})
    with pytest.raises(ValueError, match="has no solution 'Standard QR'"):
        verdict_under_choices("Direct", "Standard QR", {"x": (alone, alone)})
