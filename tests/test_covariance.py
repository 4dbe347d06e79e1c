"""Autocovariance least squares (Section 5.2.1): design matrix, unbiasedness, paths, identifiability, errors."""

import numpy as np
import pytest

from ddfilter_lite import thesis_data
from ddfilter_lite.comparison.montecarlo import run_replicas
from ddfilter_lite.foundations.models import LinearStateSpace, random_model, simulate, stationary_initial
from ddfilter_lite.standard import covariance
from ddfilter_lite.standard.covariance import (
    ALSSolverError,
    als_design,
    autocovariance_least_squares,
    default_predictor_gain,
    innovations,
    sample_autocovariances,
    structure_basis,
)

E3 = thesis_data.load("ch07_univariate")["experiments"]["E3"]
UNI = stationary_initial(LinearStateSpace([[0.8]], [[3.0]], [[E3["Q"]]], [[E3["R"]]]))


def theoretical_autocovariances(A, C, Q, R, L, m):
    """P_eps(tau), tau = 0..m-1, from (5.33)-(5.35) with P_delta by fixed-point iteration (no Kronecker)."""
    A_bar = A - A @ L @ C
    P = np.zeros_like(A)
    for _ in range(5000):
        P = A_bar @ P @ A_bar.T + Q + A @ L @ R @ L.T @ A.T
    out = [C @ P @ C.T + R]
    for tau in range(1, m):
        out.append(C @ np.linalg.matrix_power(A_bar, tau) @ P @ C.T
                   - C @ np.linalg.matrix_power(A_bar, tau - 1) @ A @ L @ R)
    return np.array(out)


def test_design_matrix_reproduces_eqs_5_33_to_5_35(rng):
    model = random_model(3, 2, 0, rng)
    L = default_predictor_gain(model.A, model.C)
    m = 6
    design = als_design(model.A, model.C, L, m)
    b = design @ np.concatenate([model.Q.reshape(-1, order="F"), model.R.reshape(-1, order="F")])
    expected = theoretical_autocovariances(model.A, model.C, model.Q, model.R, L, m)
    np.testing.assert_allclose(b, np.vstack(expected).reshape(-1, order="F"), rtol=1e-10, atol=1e-12)


def test_sample_autocovariances_converge_to_the_design(rng):
    model = stationary_initial(random_model(2, 1, 0, rng))
    L = default_predictor_gain(model.A, model.C)
    tr = simulate(model, 200_000, rng)
    eps = innovations(model.A, model.C, L, tr.y)[100:]
    sample = sample_autocovariances(eps, 4)
    expected = theoretical_autocovariances(model.A, model.C, model.Q, model.R, L, 4)
    scale = expected[0, 0, 0]
    np.testing.assert_allclose(sample[:, 0, 0] / scale, expected[:, 0, 0] / scale, atol=0.02)


def test_innovations_match_the_predictor_loop(rng):
    model = random_model(2, 2, 1, rng)
    L = default_predictor_gain(model.A, model.C)
    tr = simulate(model, 300, rng, u=rng.normal(size=(300, 1)))
    fast = innovations(model.A, model.C, L, tr.y, u=tr.u, B=model.B)
    x = np.zeros(2)
    slow = []
    for k in range(300):  # (5.28): x_{k+1} = A (x_k + L eps_k) + B u_k
        e = tr.y[k] - model.C @ x
        slow.append(e)
        x = model.A @ (x + L @ e) + model.B @ tr.u[k]
    np.testing.assert_allclose(fast, slow, atol=1e-10)


def test_structure_basis_is_a_duplication_matrix(rng):
    M = rng.normal(size=(3, 3))
    M = M + M.T
    basis, names, pairs = structure_basis("full", 3, "Q")
    theta = np.array([M[i, j] for i, j in pairs])
    np.testing.assert_allclose(basis @ theta, M.reshape(-1, order="F"))
    assert names == ["Q[0,0]", "Q[0,1]", "Q[1,1]", "Q[0,2]", "Q[1,2]", "Q[2,2]"]
    assert structure_basis("diagonal", 3, "Q")[0].shape == (9, 3)
    mask = np.eye(3, dtype=bool)
    mask[0, 2] = mask[2, 0] = True
    assert structure_basis(mask, 3, "Q")[1] == ["Q[0,0]", "Q[1,1]", "Q[0,2]", "Q[2,2]"]
    with pytest.raises(ValueError, match="mask must be symmetric"):
        structure_basis(np.triu(np.ones((3, 3), bool)), 3, "Q")
    with pytest.raises(ValueError, match="'full', 'diagonal' or a boolean mask"):
        structure_basis("dense", 3, "Q")


def test_als_is_unbiased_at_large_n():
    # seed 9, 150 datasets of 6000 samples, true A and C: means within 4 standard errors
    def one(rng, i):
        tr = simulate(UNI, 6000, rng)
        res = autocovariance_least_squares([[0.8]], [[3.0]], tr.y)
        return [res.Q_ls[0, 0], res.R_ls[0, 0], res.Q[0, 0], res.R[0, 0]]

    run = run_replicas(one, 150, seed=9, progress=False)
    est = np.array(run.ok)
    se = est.std(0, ddof=1) / np.sqrt(len(est))
    assert abs(est[:, 0].mean() - E3["Q"]) < 4 * se[0]
    assert abs(est[:, 1].mean() - E3["R"]) < 4 * se[1]
    np.testing.assert_allclose(est[:, 2:], est[:, :2], atol=1e-9)  # constraint inactive at this size


def test_multivariate_als_recovers_full_q_and_r():
    rng = np.random.default_rng(4)
    model = stationary_initial(random_model(2, 2, 0, rng))
    est = []
    for _ in range(20):
        tr = simulate(model, 20_000, rng)
        res = autocovariance_least_squares(model.A, model.C, tr.y)
        assert res.method == "sdp" and res.fully_identifiable
        est.append(np.concatenate([res.Q_ls.ravel(), res.R_ls.ravel()]))
    est = np.array(est)
    truth = np.concatenate([model.Q.ravel(), model.R.ravel()])
    se = est.std(0, ddof=1) / np.sqrt(len(est))
    assert np.all(np.abs(est.mean(0) - truth) < 4 * se + 1e-12)


def test_nnls_and_sdp_paths_agree_in_the_scalar_case():
    rng = np.random.default_rng(12)
    active = 0
    for _ in range(25):
        tr = simulate(UNI, 150, rng)
        a = autocovariance_least_squares([[0.8]], [[3.0]], tr.y, method="nnls")
        b = autocovariance_least_squares([[0.8]], [[3.0]], tr.y, method="sdp")
        active += a.Q_ls[0, 0] < 0 or a.R_ls[0, 0] < 0
        scale = a.Q[0, 0] + a.R[0, 0]
        assert abs(a.Q[0, 0] - b.Q[0, 0]) < 1e-6 * scale and abs(a.R[0, 0] - b.R[0, 0]) < 1e-6 * scale
    assert active >= 1  # the comparison covered a case with an active constraint


def test_constrained_estimates_are_psd_and_identifiability_is_reported():
    aero = thesis_data.load("ch07_aerospace")
    plant = stationary_initial(LinearStateSpace(aero["A"], aero["C"], aero["Q"], aero["R"]))
    tr = simulate(plant, 3000, np.random.default_rng(2))
    full = autocovariance_least_squares(aero["A"], aero["C"], tr.y)
    assert (full.rank, full.n_params) == (4, 7) and not full.fully_identifiable
    assert full.identifiable["R[0,0]"] and not full.identifiable["Q[0,0]"]
    assert np.min(np.linalg.eigvalsh(full.Q)) > -1e-7 and full.R[0, 0] >= -1e-9
    diag = autocovariance_least_squares(aero["A"], aero["C"], tr.y, q_structure="diagonal")
    assert diag.method == "sdp" or diag.method == "nnls"
    assert (diag.rank, diag.n_params) == (3, 4) and diag.condition == np.inf


def test_sdp_problem_is_compiled_once_per_shape(rng):
    model = random_model(2, 1, 0, rng)
    tr = simulate(stationary_initial(model), 500, rng)
    covariance._SDP_CACHE.clear()
    for _ in range(3):
        autocovariance_least_squares(model.A, model.C, tr.y, m=7)
    assert len(covariance._SDP_CACHE) == 1
    autocovariance_least_squares(model.A, model.C, tr.y, m=8)
    assert len(covariance._SDP_CACHE) == 2


def test_solver_failure_is_reported_not_returned(rng, monkeypatch):
    import cvxpy as cp

    model = random_model(2, 1, 0, rng)
    tr = simulate(stationary_initial(model), 500, rng)

    def broken(self, *args, **kwargs):
        raise cp.error.SolverError("simulated breakdown")

    monkeypatch.setattr(cp.Problem, "solve", broken)
    covariance._SDP_CACHE.clear()
    with pytest.raises(ALSSolverError, match="simulated breakdown"):
        autocovariance_least_squares(model.A, model.C, tr.y)
    covariance._SDP_CACHE.clear()


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(y=np.ones((20, 1)), m=15), r"too few samples for the requested lags: N = 20"),
        (dict(y=np.ones((500, 1)), L=[[-5.0]]), "predictor gain L is not stabilizing"),
        (dict(y=np.r_[np.ones(99), np.nan][:, None]), "y contains NaN"),
        (dict(y=np.ones((500, 2))), r"y must have shape \(N, 1\)"),
        (dict(y=np.ones((500, 1)), L=[[0.1, 0.2]]), r"L must have shape \(1, 1\)"),
        (dict(y=np.ones((500, 1)), m=0), "m .* must be at least 1"),
        (dict(y=np.ones((500, 1)), method="magic"), "method must be"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        autocovariance_least_squares([[0.8]], [[3.0]], **kwargs)
