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
    assert set(r) == {"fit_baseline", "fit_direct_1", "fit_direct_2", "converged_direct_1", "converged_direct_2",
                      "constrained_direct_1", "constrained_direct_2", "fit_subspace"}
    assert r["fit_direct_2"] <= r["fit_baseline"] + 0.5 and r["fit_direct_2"] > r["fit_baseline"] - 3
    with pytest.raises(ValueError, match="c2 must have 2 entries"):
        partial_state_replica(exp, [1.0, 0.0, 0.0], np.random.default_rng(5))


def test_estimate_b_replica_is_the_step_by_step_computation(monkeypatch):
    from ddfilter_lite.comparison import open_questions as oq
    from ddfilter_lite.comparison.experiments import aerospace_experiment
    from ddfilter_lite.comparison.metrics import nrmse_fit
    from ddfilter_lite.direct import fit_oe
    from ddfilter_lite.standard.solution import standard_solution
    from ddfilter_lite.standard.subspace import subspace_filter

    exp = aerospace_experiment()
    out = oq.estimate_b_replica(exp, np.random.default_rng(11))
    data, tr = exp.identification(np.random.default_rng(11))       # the same draws, recomputed by hand
    m, vl = exp.model, slice(exp.n_id, None)
    iv = standard_solution(data, Q=m.Q, R=m.R, estimate_B=True)
    filters = {"Baseline": steady_state_kalman(m).filter,
               "Standard QR": standard_solution(data, Q=m.Q, R=m.R, B=m.B).filter, "Standard QR, B estimated": iv.filter,
               "Standard QhatRhat, B estimated": standard_solution(data, estimate_B=True).filter,
               "Standard N4SID": subspace_filter(data).filter, "Direct": fit_oe(data).filter}
    for name, flt in filters.items():
        assert out[oq.stored_name("failed", name)] == 0.0
        np.testing.assert_allclose(out[oq.stored_name("fit", name)], nrmse_fit(tr.x[vl], flt.apply(tr.y, tr.u)[vl]),
                                   rtol=1e-9)
    np.testing.assert_allclose(out["B_iv"], iv.B, rtol=1e-12)
    np.testing.assert_allclose(out["B_n4sid"], subspace_filter(data).B, rtol=1e-9)

    class Unstable:        # a direct fit whose filter is unstable: counted as failed, its fit NaN
        filter = dataclasses.replace(filters["Direct"], A1=2 * np.eye(3))

    monkeypatch.setattr(oq, "fit_oe", lambda data: Unstable())
    out = oq.estimate_b_replica(exp, np.random.default_rng(11))
    assert out["failed_Direct"] == 1.0 and np.all(np.isnan(out["fit_Direct"])) and out["failed_Baseline"] == 0.0


def test_stored_name_names_every_array_and_rejects_an_unknown_kind():
    from ddfilter_lite.comparison.open_questions import stored_name

    assert stored_name("fit", "Standard QhatRhat, B estimated") == "fit_Standard_QhatRhat_B_estimated"
    assert stored_name("converged", "direct", 2) == "converged_direct_2"
    with pytest.raises(ValueError, match="kind must be one of"):
        stored_name("fits", "Direct")


def test_paired_rows_and_sweep_medians_against_hand_computed_values():
    from booktools.chapters import beyond

    a = np.array([[80.0, 82], [70, 72], [75, 75], [90, 92], [60, 60], [85, 85], [np.nan, 1]])
    b = np.full((7, 2), 70.0)
    table, d = beyond.paired_rows({"fit_A": a, "fit_B": b}, [("A", "B")])
    # state means minus 70 over the 6 finite replicas: 11, 1, 5, 21, -10, 15; sorted -10 1 5 11 15 21
    assert d[("A", "B")]["median"] == 8.0 and d[("A", "B")]["n"] == 6
    assert d[("A", "B")]["ci"] == (-10.0, 21.0)      # n = 6: the sign-test interval is the whole range
    assert "| A - B | +8.00 | [-10.00, +21.00] | 6 |" in table
    by_size = {200: {"fit_A": a}, 400: {"fit_A": a[:3]}}
    assert beyond.sweep_medians(by_size, ["A"]) == {"A": [78.0, 75.0]}


def test_partial_losses_are_medians_of_paired_losses():
    from booktools.chapters import beyond

    res = {"fit_baseline": np.array([80.0, 82, 84, 86]), "fit_direct_1": np.array([70.0, 81, np.nan, 80]),
           "fit_direct_2": np.array([81.0, 80, 80, 85])}
    # losses: order 1 -> 10, 1, 6 (median 6); order 2 -> -1, 2, 4, 1 (median 1.5)
    assert beyond.partial_losses({"z": res}, (1, 2)) == {"z": {1: 6.0, 2: 1.5}}


def test_names_and_where_words_never_say_in_no_experiment_for_a_split():
    from booktools.chapters import beyond

    among = ["E1", "E2", "E3", "multivariate"]
    assert beyond.names_words([], among) == "no experiment"
    assert beyond.names_words(among[::-1], among) == "every experiment"
    assert beyond.names_words(["multivariate", "E1"], among) == "E1 and multivariate"
    assert beyond.names_words(["E2"], among) == "E2"
    assert beyond.names_words(["E1", "E2", "E3"], among) == "E1, E2 and E3"
    assert beyond.names_words(["400"], ["400", "800"], noun="size") == "400"
    # a split: empty groups are left out, a group with every name reads "every"
    split = {"ahead": ["E1", "E2", "E3", "multivariate"], "behind": [], "level": []}
    assert beyond.where_words(split, among) == "ahead in every experiment"
    split = {"ahead": ["E1"], "behind": [], "level": ["E2", "E3", "multivariate"]}
    assert beyond.where_words(split, among, noun="size", prep="at") == "ahead at E1; level at E2, E3 and multivariate"
    with pytest.raises(ValueError, match="not among"):
        beyond.names_words(["E9"], among)
    with pytest.raises(ValueError, match="exactly one group"):
        beyond.where_words({"ahead": ["E1", "E2"], "level": ["E2", "E3", "multivariate"]}, among)
    with pytest.raises(ValueError, match="exactly one group"):
        beyond.where_words({"ahead": ["E1"]}, among)
