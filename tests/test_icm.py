"""The indirect correlation method (Algorithm 4.1) against exact autocovariances, a second derivation and simulation."""

import numpy as np
import pytest

from ddfilter_lite.comparison.correlation_methods import (
    CORRELATION_METHODS,
    correlation_methods_study,
    two_state_example,
)
from ddfilter_lite.foundations.models import LinearStateSpace, simulate, stationary_initial
from ddfilter_lite.standard.covariance import als_design, default_predictor_gain, sample_autocovariances
from ddfilter_lite.standard.icm import (
    icm_from_autocovariances,
    indirect_correlation_method,
    innovation_autocovariances,
)

CASES = {
    "univariate": (np.array([[0.9]]), np.array([[1.0]]), np.array([[0.3]]), np.array([[1.5]]), "full"),
    "two-state, diagonal Q": (two_state_example().A, two_state_example().C, two_state_example().Q,
                              two_state_example().R, "diagonal"),
    "two outputs, full Q": (np.array([[0.8, 0.3], [-0.2, 0.6]]), np.eye(2), np.array([[0.5, 0.1], [0.1, 0.3]]),
                            np.array([[0.4, 0.05], [0.05, 0.2]]), "full"),
}


@pytest.mark.parametrize("case", CASES)
def test_population_autocovariances_agree_with_the_als_design_eq_4_19_and_5_36(case):
    A, C, Q, R, _ = CASES[case]
    L = default_predictor_gain(A, C)
    m = 6
    acf = innovation_autocovariances(A, C, Q, R, L, m)
    b = als_design(A, C, L, m) @ np.concatenate([Q.reshape(-1, order="F"), R.reshape(-1, order="F")])
    np.testing.assert_allclose(np.vstack(acf).reshape(-1, order="F"), b, atol=1e-12)


@pytest.mark.parametrize("case", CASES)
def test_icm_recovers_q_and_r_from_exact_autocovariances(case):
    A, C, Q, R, structure = CASES[case]
    L = default_predictor_gain(A, C)
    res = icm_from_autocovariances(A, C, L, innovation_autocovariances(A, C, Q, R, L, 8), q_structure=structure)
    assert res.identifiable
    np.testing.assert_allclose(res.Q, Q, atol=1e-10)
    np.testing.assert_allclose(res.R, R, atol=1e-10)


def test_icm_reports_an_undetermined_q():
    # a full 2x2 Q seen through one output: P C' gives 2 equations for 3 unknowns
    A, C = two_state_example().A, two_state_example().C
    L = default_predictor_gain(A, C)
    res = icm_from_autocovariances(A, C, L, innovation_autocovariances(A, C, np.diag([0.5, 0.3]), [[1.0]], L, 8))
    assert res.rank_q == 2 and len(res.q_names) == 3 and not res.identifiable


def test_sample_autocovariances_of_a_long_record_approach_eq_4_19():
    A, C, Q, R, _ = CASES["univariate"]
    model = stationary_initial(LinearStateSpace(A, C, Q, R))
    L = default_predictor_gain(A, C)
    from ddfilter_lite.standard.covariance import innovations
    y = simulate(model, 200_000, np.random.default_rng(4)).y
    sample = sample_autocovariances(innovations(A, C, L, y)[100:], 4)
    exact = innovation_autocovariances(A, C, Q, R, L, 4)
    # the standard error of a lag-tau sample autocovariance is about P(0) / sqrt(N)
    assert np.max(np.abs(sample - exact)) < 5 * exact[0, 0, 0] / np.sqrt(200_000)


def test_icm_is_unbiased_monte_carlo():
    model = two_state_example()
    truth = np.array([model.Q[0, 0], model.Q[1, 1], model.R[0, 0]])
    est = []
    for rng in [np.random.default_rng(s) for s in np.random.SeedSequence(8).spawn(150)]:
        res = indirect_correlation_method(model.A, model.C, simulate(model, 3000, rng).y, q_structure="diagonal")
        est.append([res.Q[0, 0], res.Q[1, 1], res.R[0, 0]])
    est = np.array(est)
    se = est.std(0, ddof=1) / np.sqrt(len(est))
    assert np.all(np.abs(est.mean(0) - truth) < 4 * se), (est.mean(0), truth, se)


def test_bad_input_is_named():
    A, C = np.array([[0.9]]), np.array([[1.0]])
    with pytest.raises(ValueError, match="at least 2 for the ICM"):
        indirect_correlation_method(A, C, np.zeros((100, 1)), m=1)
    with pytest.raises(ValueError, match="not stabilizing"):
        indirect_correlation_method(A, C, np.zeros((100, 1)), L=np.array([[-5.0]]))
    with pytest.raises(ValueError, match=r"y must have shape \(N, 1\)"):
        indirect_correlation_method(A, C, np.zeros(100))
    with pytest.raises(ValueError, match="too few samples"):
        indirect_correlation_method(A, C, np.zeros((20, 1)), m=15)
    with pytest.raises(ValueError, match=r"acf must have shape \(m, 1, 1\) with m >= 2"):
        icm_from_autocovariances(A, C, np.array([[0.5]]), np.zeros((1, 1, 1)))


def test_the_study_is_seeded_and_complete():
    model = two_state_example()
    a = correlation_methods_study(model, (200, 400), 12, seed=3, q_structure="diagonal")
    b = correlation_methods_study(model, (400,), 12, seed=3, q_structure="diagonal", n_workers=2)  # any workers
    assert a.names == ["Q[0,0]", "Q[1,1]", "R[0,0]"]
    for meth in CORRELATION_METHODS:
        assert a.estimates[meth][200].shape == (12, 3)
        np.testing.assert_array_equal(a.estimates[meth][400], b.estimates[meth][400])   # per-length seeding
        assert not a.failures[meth]
    assert np.all(np.isfinite(a.variance_ratio(400)))
    with pytest.raises(ValueError, match="at least 4 m = 60"):
        correlation_methods_study(model, (50,), 5, seed=1)


@pytest.mark.parametrize("case", ["univariate", "two-state, diagonal Q"])
def test_icm_and_dcm_coincide_when_the_steps_are_square(case):
    # With identity weighting, (Q, R) -> (PC', P_eps(0)) is one-to-one here; the lag-0 equation
    # then fixes P_eps(0) exactly and the other lags fit PC' - L P_eps(0) by least squares, which
    # is what the ICM's steps 4-6 do: the one-step and two-step estimates are the same numbers.
    from ddfilter_lite.standard.covariance import autocovariance_least_squares
    A, C, Q, R, structure = CASES[case]
    model = stationary_initial(LinearStateSpace(A, C, Q, R))
    y = simulate(model, 3000, np.random.default_rng(9)).y
    icm = indirect_correlation_method(A, C, y, q_structure=structure)
    als = autocovariance_least_squares(A, C, y, q_structure=structure)
    np.testing.assert_allclose(icm.Q, als.Q_ls, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(icm.R, als.R_ls, rtol=1e-9, atol=1e-12)


def test_icm_and_dcm_differ_when_a_step_is_overdetermined():
    from ddfilter_lite.standard.covariance import autocovariance_least_squares
    A, C, Q, R, _ = CASES["two outputs, full Q"]
    y = simulate(stationary_initial(LinearStateSpace(A, C, Q, R)), 3000, np.random.default_rng(9)).y
    icm, als = indirect_correlation_method(A, C, y), autocovariance_least_squares(A, C, y)
    assert np.max(np.abs(icm.Q - als.Q_ls)) > 1e-4


def test_the_bootstrap_interval_brackets_the_ratio_and_knows_equal_variances():
    A, C, Q, R, _ = CASES["two outputs, full Q"]
    model = stationary_initial(LinearStateSpace(A, C, Q, R))
    st = correlation_methods_study(model, (300,), 60, seed=5)
    low, high = st.variance_ratio_interval(300, n_boot=500)
    ratio = st.variance_ratio(300)
    assert np.all(low <= ratio) and np.all(ratio <= high)
    low, high = st.variance_ratio_interval(300, numerator="ICM", denominator="ICM", n_boot=200)
    np.testing.assert_allclose(low, 1.0)
    np.testing.assert_allclose(high, 1.0)
