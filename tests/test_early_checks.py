"""booktools.chapters.early_checks: the evidence of ledger rows of Chapters 2-4, each against a truth computed
another way (a closed form, the steady-state Kalman filter, a brute-force loop)."""

import numpy as np
import pytest

from booktools.chapters import early_checks as ec
from ddfilter_lite.foundations import LinearStateSpace, gh
from ddfilter_lite.foundations.kalman import steady_state_kalman

# -- Section 2.1: a fixed rate after the rate changes ------------------------------------------------------------------

@pytest.mark.parametrize("g, before, after", [(0.4, 1.0, -1.0), (0.2, 0.5, 1.5), (0.7, 1 / 2.2, 0.0)])
def test_the_fixed_rate_error_follows_its_closed_form(g, before, after):
    out = ec.rate_change_errors(72.7, before, after, change_day=5, n_days=200, g=g, h=0.2)
    dr = after - before
    # e_k = (1 - g)(e_{k-1} + dr) from the change on, e = 0 before it
    e, want = 0.0, []
    for k in range(1, 201):
        e = (1 - g) * (e + (dr if k > 5 else 0.0))
        want.append(abs(e))
    np.testing.assert_allclose(out["fixed"], want, atol=1e-9)
    assert out["offset"] == pytest.approx((1 - g) * abs(dr) / g)
    assert out["final_learned"] < 1e-6 * max(1.0, abs(dr))   # the learned rate recovers a ramp exactly


def test_rate_change_rejects_a_change_outside_the_record():
    with pytest.raises(ValueError, match="change_day"):
        ec.rate_change_errors(70.0, 1.0, 0.0, 0, 10, 0.4, 0.3)


# -- Section 2.1: gains judged out of sample ---------------------------------------------------------------------------

def test_the_tuned_pair_is_the_brute_force_minimum_of_the_training_records():
    gs, hs = np.linspace(0.1, 1.2, 6), np.linspace(0.02, 0.8, 5)
    rng = np.random.default_rng(3)
    out = ec.gains_out_of_sample(70.0, 0.45, 1.2, 12, (0.4, 1 / 3), gs, hs, 70.0, -1.0, 30, 30, rng)
    # redraw the same training records and score every stable pair with the plain filter
    rng = np.random.default_rng(3)
    days = np.arange(1, 13, dtype=float)
    truth = 70.0 + 0.45 * days
    train = truth + 1.2 * rng.standard_normal((30, 12))
    best, arg = np.inf, None
    for g in gs:
        for h in hs:
            if not gh.in_stability_region(g, h):
                continue
            mse = np.mean([np.mean((gh.gh_filter(z, x0=70.0, dx0=-1.0, g=g, h=h).estimates - truth) ** 2)
                           for z in train])
            if mse < best:
                best, arg = mse, (float(g), float(h))
    assert out["tuned"] == pytest.approx(arg)


def test_a_pair_scored_against_itself_differs_by_nothing():
    out = ec.gains_out_of_sample(70.0, 0.45, 1.0, 12, (0.4, 1 / 3), [0.4], [1 / 3], 70.0, -1.0, 10, 20,
                                 np.random.default_rng(0))
    assert out["tuned"] == pytest.approx((0.4, 1 / 3))
    np.testing.assert_array_equal(out["rms_pair"], out["rms_tuned"])
    assert out["diff"]["ci"] == (0.0, 0.0) or tuple(out["diff"]["ci"]) == (0.0, 0.0)


# -- Remarks 3.3-3.4 ---------------------------------------------------------------------------------------------------

def test_markov_checks_against_the_scalar_closed_forms():
    a, q, r = 0.8, 1.0, 0.5
    p = q / (1 - a**2)
    model = LinearStateSpace(A=[[a]], C=[[1.0]], Q=[[q]], R=[[r]], x0_mean=[0.0], P0=[[p]])
    out = ec.markov_checks(model, 60)
    assert out["state_old_weight"] < 1e-10 and out["state_cov_gap"] < 1e-10
    # given y_{k-1} alone: Var(y) - Cov(y_k, y_{k-1})^2 / Var(y)
    assert out["output_var_last"] == pytest.approx(p + r - (a * p) ** 2 / (p + r), rel=1e-10)
    # given the whole (long) past: the steady-state innovation variance C P_prior C' + R
    ss = steady_state_kalman(model)
    assert out["output_var_all"] == pytest.approx(float(ss.P_prior[0, 0]) + r, rel=1e-8)
    assert out["output_old_weight"] > 0.01


def test_markov_checks_see_no_extra_information_in_noise_free_outputs_of_a_scalar_state():
    # y = x exactly (R = 0 would be singular; tiny R): the outputs are then (almost) Markov too
    model = LinearStateSpace(A=[[0.8]], C=[[1.0]], Q=[[1.0]], R=[[1e-10]], x0_mean=[0.0], P0=[[1.0]])
    out = ec.markov_checks(model, 8)
    assert out["output_var_last"] - out["output_var_all"] < 1e-8


def test_markov_checks_need_three_steps():
    model = LinearStateSpace(A=[[0.8]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    with pytest.raises(ValueError, match="n >= 3"):
        ec.markov_checks(model, 2)


# -- Eqs. (4.5)-(4.6) --------------------------------------------------------------------------------------------------

def test_hankel_blocks_are_the_closed_form_markov_parameters():
    lam, b, c = np.array([0.5, -0.3]), np.array([1.0, 2.0]), np.array([3.0, -1.0])
    out = ec.hankel_check(np.diag(lam), b[:, None], c[None, :], 5)
    h = [float(np.sum(c * b * lam ** (k - 1))) for k in range(1, 10)]   # H_k = sum_i c_i b_i lam_i^(k-1)
    want = np.array([[h[r + s] for s in range(5)] for r in range(5)])
    np.testing.assert_allclose(out["hankel"], want, atol=1e-14)
    assert out["max_abs_diff"] < 1e-12 and out["rank"] == 2 and out["minimal"]


def test_hankel_rank_drops_for_a_non_minimal_system_and_holds_for_a_random_minimal_one():
    rng = np.random.default_rng(7)
    A = np.diag([0.9, 0.5, -0.4])
    assert ec.hankel_check(A, [[1.0], [1.0], [0.0]], [[1.0, 1.0, 1.0]], 6)["rank"] == 2   # mode 3 not driven
    assert ec.hankel_check(A, [[1.0], [1.0], [1.0]], [[1.0, 0.0, 1.0]], 6)["rank"] == 2   # mode 2 not seen
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    A2 = Q @ A @ Q.T
    out = ec.hankel_check(A2, rng.normal(size=(3, 2)), rng.normal(size=(2, 3)), 5)
    assert out["rank"] == 3 == out["n_x"] and out["minimal"] and out["max_abs_diff"] < 1e-12


# -- Section 4.2.5: the direct filter is the minimum variance of its class ---------------------------------------------

def test_the_fir_class_minimum_approaches_the_kalman_filters_error_for_many_taps():
    a, q, r, sd_e = 0.9, 1.0, 1.0, 0.5
    model = LinearStateSpace(A=[[a]], C=[[1.0]], Q=[[q]], R=[[r]])
    out = ec.fir_class_check(model, [[1.0]], sd_e, 80, model, 200, 200, np.random.default_rng(0))
    ss = steady_state_kalman(model)
    p_filt = float(((1 - ss.K @ model.C) @ ss.P_prior)[0, 0])
    assert out["mse_min"] == pytest.approx(p_filt + sd_e**2, rel=1e-6)
    # the two-step filter of the exact model is the class's minimum
    assert out["mse_two_step"] == pytest.approx(out["mse_min"], rel=1e-10)


def test_the_direct_filter_reaches_the_class_minimum_and_a_wrong_model_does_not():
    true = LinearStateSpace(A=[[0.95, 0.1], [0.0, 0.7]], C=[[1.0, 0.0]], Q=[[0.2, 0.0], [0.0, 1.0]], R=[[0.5]])
    wrong = LinearStateSpace(A=[[0.8, 0.1], [0.0, 0.7]], C=[[1.0, 0.0]], Q=[[0.2, 0.0], [0.0, 1.0]], R=[[0.5]])
    out = ec.fir_class_check(true, [[0.0, 1.0]], 0.3, 6, wrong, 40000, 40000, np.random.default_rng(2))
    assert out["mse_min"] <= out["mse_direct"] <= 1.01 * out["mse_min"]
    assert out["mse_direct_vl"] == pytest.approx(out["mse_direct"], rel=0.05)
    assert out["mse_two_step"] > 1.05 * out["mse_min"]


# -- Eqs. (3.20)-(3.21) ------------------------------------------------------------------------------------------------

def test_transition_form_means_match_the_recursion_and_catch_a_wrong_mean():
    from ddfilter_lite.foundations import propagate_moments, random_model, simulate_many

    rng = np.random.default_rng(5)
    model = random_model(3, 2, 1, rng)
    u = rng.normal(size=(15, 1))
    xs, ys = simulate_many(model, 15, 3000, rng, u=u)
    z = ec.transition_form_z(model, xs, ys, u)
    assert max(float(np.abs(v).max()) for v in z.values()) < 4.5
    # with the sample means replaced by the recursion's means (3.15)-(3.16), every z is zero: the two routes agree
    theory = propagate_moments(model, 15, u)
    xs0 = np.broadcast_to(theory["x_mean"], xs.shape)
    ys0 = np.broadcast_to(theory["y_mean"], ys.shape)
    z0 = ec.transition_form_z(model, xs0, ys0, u)
    assert max(float(np.abs(v).max()) for v in z0.values()) < 1e-8
    # a shifted initial mean is caught
    shifted = model.with_initial(model.x0_mean + 0.3, model.P0)
    zs = ec.transition_form_z(shifted, xs, ys, u)
    assert float(np.abs(zs["state means, transition form (3.20)"]).max()) > 10


# -- Section 2.1: the truth between two readings -----------------------------------------------------------------------

def test_the_share_between_two_readings_is_one_half_for_symmetric_errors():
    from scipy import stats

    n = 40_000
    out = ec.between_share(n, np.random.default_rng(11), noises=("gaussian", "uniform", "laplace"))
    for v in out.values():
        # binomial(n, 1/2): within 4 standard deviations of n/2
        assert abs(v["shows"] - n / 2) < 4 * np.sqrt(n / 4)
        assert stats.binomtest(v["shows"], n, 0.5).pvalue > 1e-4
    with pytest.raises(ValueError, match="noise must be one of"):
        ec.between_share(10, np.random.default_rng(0), noises=("cauchy",))


# -- Section 1.3: whiteness record by record ---------------------------------------------------------------------------

def test_the_innovations_are_those_of_the_kalman_filter_record_by_record():
    from ddfilter_lite.foundations import kalman_filter

    model = LinearStateSpace(A=[[0.95]], C=[[1.0]], Q=[[1.0]], R=[[4.0]], x0_mean=[0.5], P0=[[3.0]])
    y = np.random.default_rng(4).normal(size=(3, 50, 1))
    e = ec._innovations(model, y)
    for i in range(3):
        np.testing.assert_allclose(e[i], kalman_filter(model, y[i]).innovations, atol=1e-12)


def test_whiteness_replicas_reject_at_the_tests_level_for_the_right_filter_and_often_for_a_mistuned_one():
    from scipy import stats

    truth = LinearStateSpace(A=[[0.95]], C=[[1.0]], Q=[[1.0]], R=[[4.0]], x0_mean=[0.0], P0=[[1 / (1 - 0.95**2)]])
    wrong = LinearStateSpace(A=[[0.95]], C=[[1.0]], Q=[[1.0]], R=[[0.4]], x0_mean=[0.0], P0=[[10.0]])
    p = ec.whiteness_replicas(truth, wrong, 1000, 200, 20, np.random.default_rng(9))
    # the right filter's p-values are uniform: rejections at 5 % follow a binomial(200, 0.05)
    k = int(np.sum(p["right"] < 0.05))
    assert stats.binomtest(k, 200, 0.05).pvalue > 1e-3
    assert np.mean(p["wrong"] < 0.01) > 0.9


# -- Section 4.2.2: prediction-error fits ------------------------------------------------------------------------------

def test_the_best_ar_model_from_the_impulse_responses_autocovariances():
    a, c, order = 0.7, 0.5, 3
    psi = np.r_[1.0, (a + c) * a ** np.arange(400)]          # ARMA(1,1) impulse response
    gamma = [float(psi[: len(psi) - k] @ psi[k:]) for k in range(order + 1)]
    R = np.array([[gamma[abs(i - j)] for j in range(order)] for i in range(order)])
    want = np.linalg.solve(R, gamma[1:])
    out = ec.pem_convergence(a, c, order, [300], 5, np.random.default_rng(0))
    np.testing.assert_allclose(out["theta_star"], want, atol=1e-10)
    # inside the family (c = 0, AR(1)) the best model is the truth
    assert ec.pem_convergence(0.6, 0.0, 1, [300], 5, np.random.default_rng(0))["theta_star"] == pytest.approx([0.6])


def test_the_prediction_error_fit_converges_like_one_over_root_n():
    out = ec.pem_convergence(0.7, 0.5, 2, [250, 1000, 4000], 200, np.random.default_rng(1))
    r = out["rms"]
    assert r[0] > r[1] > r[2]
    assert r[0] / r[2] == pytest.approx(4.0, rel=0.25)       # sqrt(4000 / 250)


def test_the_least_squares_ar1_estimate_reaches_the_cramer_rao_bound():
    out = ec.ar1_efficiency(0.8, 2000, 3000, np.random.default_rng(2))
    assert out["crb"] == pytest.approx((1 - 0.64) / 2000)
    assert out["variance"] == pytest.approx(out["crb"], rel=0.08)
    assert out["mean"] == pytest.approx(0.8, abs=5 * np.sqrt(out["crb"] / 3000) + 2 / 2000)


# -- Section 2.2: gains of one problem on another ----------------------------------------------------------------------

def test_mismatched_gains_against_a_brute_force_run_of_the_filter():
    gs, hs = np.linspace(0.1, 1.9, 7), np.linspace(0.02, 1.2, 6)
    small = (("train", 60, 1.0), ("balloon", 60, 1.0))
    out = ec.mismatched_gains(gs, hs, 4, np.random.default_rng(8), scenarios_=small)
    # redraw the same records and score the train's best pair on the balloon with the plain filter
    from ddfilter_lite.foundations import scenarios

    rng = np.random.default_rng(8)
    recs = {kind: [scenarios.simulate_scenario(kind, n, rng, dt=dt) for _ in range(4)] for kind, n, dt in small}
    g, h = out["best"]["train"]
    rms = np.mean([np.sqrt(np.mean((gh.gh_filter(z, x0=z[0], dx0=z[1] - z[0], g=g, h=h).estimates - t) ** 2))
                   for t, z in recs["balloon"]])
    assert out["rms"][("train", "balloon")] == pytest.approx(rms, rel=1e-9)
    for kind in ("train", "balloon"):
        assert out["rms"][(kind, kind)] == out["own"][kind] <= min(out["rms"][(d, kind)] for d in ("train", "balloon"))


def test_output_whiteness_replicas_reject_white_outputs_at_the_level_and_correlated_ones_always():
    from scipy import stats

    white = LinearStateSpace(A=[[0.0]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], B=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    p = ec.output_whiteness_replicas(white, 800, 300, 15, np.random.default_rng(12))
    assert p.shape == (300, 1)
    assert stats.binomtest(int(np.sum(p < 0.05)), 300, 0.05).pvalue > 1e-3
    corr = LinearStateSpace(A=[[0.9]], C=[[1.0]], Q=[[1.0]], R=[[1.0]], B=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    assert np.all(ec.output_whiteness_replicas(corr, 800, 50, 15, np.random.default_rng(13)) < 0.01)
