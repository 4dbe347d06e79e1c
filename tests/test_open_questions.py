"""The open questions' replicas: the predictor's theta_0, and the replicas' bookkeeping and consistency."""

import dataclasses

import numpy as np
import pytest

from ddfilter_lite.comparison.experiments import univariate_experiment
from ddfilter_lite.comparison.montecarlo import replica_rngs
from ddfilter_lite.comparison.open_questions import (
    delayed,
    filtered_or_predicted_replica,
    partial_state_replica,
    predictor_theta,
)
from ddfilter_lite.foundations.kalman import kalman_filter, steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace, random_model, simulate, stationary_initial


def test_the_predictor_is_a_times_the_filtered_estimate_plus_b_u():
    rng = np.random.default_rng(1)
    model = stationary_initial(random_model(3, 1, 1, rng))
    u = rng.normal(size=(80, 1))
    tr = simulate(model, 80, rng, u=u)
    filt = steady_state_kalman(model).filter.apply(tr.y, u)
    pred = predictor_theta(model).apply(delayed(tr.y), u)
    # x_(k|k-1) = A x_(k-1|k-1) + B u_(k-1), both recursions from rest
    np.testing.assert_allclose(pred[1:], filt[:-1] @ model.A.T + u[:-1] @ model.B.T, atol=1e-12)


def test_the_predictor_equals_the_kalman_filters_prior_in_steady_state():
    rng = np.random.default_rng(2)
    model = random_model(2, 1, 0, rng)
    ss = steady_state_kalman(model)
    started = LinearStateSpace(model.A, model.C, model.Q, model.R, x0_mean=np.zeros(2), P0=ss.P_prior)
    tr = simulate(stationary_initial(model), 60, rng)
    kf = kalman_filter(started, tr.y)
    np.testing.assert_allclose(predictor_theta(model).apply(delayed(tr.y)), kf.x_pred, atol=1e-10)


def test_delayed_shifts_by_one_sample():
    y = np.arange(6.0).reshape(3, 2)
    np.testing.assert_array_equal(delayed(y), [[0, 0], [0, 1], [2, 3]])


def test_filtered_or_predicted_replica_scores_both_against_their_optimum():
    exp = dataclasses.replace(univariate_experiment("E1", n_id=4000), n_vl=2000)
    out = [filtered_or_predicted_replica(exp, r) for r in replica_rngs([3, 1], 4)]
    for r in out:
        assert set(r) == {"fit_filtered", "fit_predicted", "fit_baseline_filtered", "fit_baseline_predicted",
                          "theta_error_filtered", "theta_error_predicted"}
        # no fitted filter beats the optimum of its own kind by more than sampling noise
        assert r["fit_filtered"][0] <= r["fit_baseline_filtered"][0] + 0.3
        assert r["fit_predicted"][0] <= r["fit_baseline_predicted"][0] + 0.3
        assert r["fit_predicted"][0] < r["fit_filtered"][0]     # y_k is worth having
        assert 0 <= r["theta_error_filtered"] < 0.1 and 0 <= r["theta_error_predicted"] < 0.2


def test_partial_state_replica_reports_every_order_and_the_subspace_route():
    model = stationary_initial(LinearStateSpace([[0.9, 0.2], [0.0, 0.7]], [[1.0, 0.0]], 0.1 * np.eye(2), [[0.2]],
                                                B=[[1.0], [0.5]]))
    exp = dataclasses.replace(univariate_experiment("E1"), model=model, Sigma_e=0.01 * np.eye(2), n_id=3000,
                              n_vl=2000, u=np.random.default_rng(0).normal(size=(5000, 1)))
    r = partial_state_replica(exp, [0.0, 1.0], np.random.default_rng(5))
    assert set(r) == {"fit_baseline", "fit_direct_1", "fit_direct_2", "converged_1", "converged_2", "fit_subspace"}
    assert r["fit_direct_2"] <= r["fit_baseline"] + 0.5 and r["fit_direct_2"] > r["fit_baseline"] - 3
    with pytest.raises(ValueError, match="c2 must have 2 entries"):
        partial_state_replica(exp, [1.0, 0.0, 0.0], np.random.default_rng(5))
