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


AERO = thesis_data.load("ch07_aerospace")
AERO_PLANT = stationary_initial(LinearStateSpace(AERO["A"], AERO["C"], AERO["Q"], AERO["R"]))
FULL_Q = [(i, j) for j in range(3) for i in range(j + 1)]


def aerospace_outputs(seed, n=None):
    return simulate(AERO_PLANT, n or int(AERO["N_ID"]), np.random.default_rng(seed)).y


def bits(res):
    return res.Q.tobytes() + res.R.tobytes()


def test_a_solve_does_not_depend_on_what_the_process_solved_before(rng):
    # solve A, then other data B (and other shapes), then A again: the same bits, rank deficient or not
    ya, yb = aerospace_outputs(1), aerospace_outputs(2)
    model = stationary_initial(random_model(2, 2, 0, rng))
    za, zb = simulate(model, 3000, rng).y, simulate(model, 3000, rng).y
    first = autocovariance_least_squares(AERO["A"], AERO["C"], ya)
    first_full = autocovariance_least_squares(model.A, model.C, za)
    assert first.selection == "min-norm" and first_full.selection == "unique" and first_full.method == "sdp"
    for _ in range(3):
        autocovariance_least_squares(AERO["A"], AERO["C"], yb)
        autocovariance_least_squares(AERO["A"], AERO["C"], yb, selection="solver")
        autocovariance_least_squares(model.A, model.C, zb, m=9)
    assert bits(autocovariance_least_squares(AERO["A"], AERO["C"], ya)) == bits(first)
    assert bits(autocovariance_least_squares(model.A, model.C, za)) == bits(first_full)
    assert not hasattr(covariance, "_SDP_CACHE")


def test_identifiable_problems_are_solved_as_5_44_with_no_rule():
    # the univariate example (NNLS path) and a full 2x2 Q and R (SDP path): selection "unique", the rule
    # does not change a bit, and a second method (cvxpy's SCS on (5.44) written here) agrees
    import cvxpy as cp

    tr = simulate(UNI, 150, np.random.default_rng(3))
    uni = autocovariance_least_squares([[0.8]], [[3.0]], tr.y)
    assert uni.fully_identifiable and uni.selection == "unique" and uni.method == "nnls"
    assert bits(autocovariance_least_squares([[0.8]], [[3.0]], tr.y, selection="solver")) == bits(uni)
    model = stationary_initial(random_model(2, 2, 0, np.random.default_rng(4)))
    y = simulate(model, 2000, np.random.default_rng(5)).y
    full = autocovariance_least_squares(model.A, model.C, y)
    assert full.fully_identifiable and full.selection == "unique" and full.method == "sdp"
    assert bits(autocovariance_least_squares(model.A, model.C, y, selection="solver")) == bits(full)
    for res, nx, ny in ((uni, 1, 1), (full, 2, 2)):
        Q, R = cp.Variable((nx, nx), symmetric=True), cp.Variable((ny, ny), symmetric=True)
        theta = cp.hstack([Q[i, j] for j in range(nx) for i in range(j + 1)]
                          + [R[i, j] for j in range(ny) for i in range(j + 1)])
        scale = np.linalg.norm(res.b)
        cp.Problem(cp.Minimize(cp.sum_squares(res.design @ theta / scale - res.b / scale)),
                   [Q >> 0, R >> 0]).solve(solver=cp.SCS, eps_abs=1e-11, eps_rel=1e-11, max_iters=200_000)
        size = np.linalg.norm(np.r_[res.Q.ravel(), res.R.ravel()])
        np.testing.assert_allclose(res.Q, Q.value, atol=1e-5 * size)
        np.testing.assert_allclose(res.R, R.value, atol=1e-5 * size)


def penalised_objective(design, b, theta, null, theta_ls):
    return (np.sum((design @ theta - b) ** 2) / np.sum(b ** 2)
            + covariance.NULL_PENALTY * np.sum((null.T @ theta) ** 2) / np.sum(theta_ls ** 2))


def test_rank_deficient_design_gets_the_min_norm_rule_and_says_so():
    y = aerospace_outputs(7)
    res = autocovariance_least_squares(AERO["A"], AERO["C"], y)
    solver = autocovariance_least_squares(AERO["A"], AERO["C"], y, selection="solver")
    assert (res.rank, res.n_params, res.selection, solver.selection) == (4, 7, "min-norm", "solver")
    report = res.identifiability_report()
    assert "rank 4 for 7 unknowns" in report and "Q[0,0]" in report and "R[0,0]" not in report
    assert "minimum-norm" in report
    # positive semidefinite as a model checks it (an eigenvalue of -1e-13 from the solver is set to zero)
    assert np.linalg.eigvalsh(res.Q).min() >= -1e-14 * np.abs(res.Q).max() and res.R[0, 0] >= 0
    LinearStateSpace(AERO["A"], AERO["C"], res.Q, res.R)
    # the rule stays (to its bound) on the optimal set of (5.44): the ALS objective of the returned point is
    # the solver's optimum plus at most rho |N' theta|^2 |b|^2 / |theta_LS|^2
    design, b = res.design, res.b
    _, null, _, _ = covariance._identifiability(design, res.names)
    theta_ls = np.linalg.lstsq(design, b, rcond=None)[0]
    t_rule, t_solver = covariance._theta(res.Q, res.R, FULL_Q, [(0, 0)]), covariance._theta(
        solver.Q, solver.R, FULL_Q, [(0, 0)])
    phi = lambda t: np.sum((design @ t - b) ** 2)
    bound = covariance.NULL_PENALTY * np.sum((null.T @ t_solver) ** 2) * np.sum(b ** 2) / np.sum(theta_ls ** 2)
    assert phi(t_rule) <= phi(t_solver) + bound + 1e-9 * phi(t_solver)
    # and has a smaller undetermined part than the solver's point
    assert np.linalg.norm(null.T @ t_rule) <= np.linalg.norm(null.T @ t_solver) + 1e-9
    # brute force: no PSD point near it (random directions, shrinking steps) has a lower penalised objective
    J = lambda t: penalised_objective(design, b, t, null, theta_ls)
    rng = np.random.default_rng(0)
    tried = 0
    for step in (1e-1, 1e-2, 1e-3):
        for _ in range(300):
            t = t_rule + step * np.linalg.norm(t_rule) * rng.normal(size=7) / np.sqrt(7)
            if np.linalg.eigvalsh(covariance._unpack(t[:6], FULL_Q, 3)).min() < 0 or t[6] < 0:
                continue
            tried += 1
            assert J(t) >= J(t_rule) - 1e-9, (step, J(t) - J(t_rule))
    assert tried >= 100


def psd_point_in_row_space(Vr, q_pairs):
    """The most interior PSD point (largest least eigenvalue) in the span of the rows of ``Vr``, norm <= 1."""
    import cvxpy as cp

    c, t = cp.Variable(Vr.shape[0]), cp.Variable()
    theta = Vr.T @ c
    Q = cp.bmat([[theta[q_pairs.index((min(i, j), max(i, j)))] if (min(i, j), max(i, j)) in q_pairs else 0
                  for j in range(3)] for i in range(3)])
    cp.Problem(cp.Maximize(t), [Q - t * np.eye(3) >> 0, theta[-1] >= t, cp.norm(c) <= 1]).solve(solver=cp.CLARABEL)
    return Vr.T @ c.value


def test_rule_returns_the_unconstrained_min_norm_solution_when_it_is_psd():
    # the rule penalises only the null space: when theta_LS (5.42) is PSD it is the answer, on both paths
    A, C = np.array(AERO["A"]), np.array(AERO["C"])
    L = default_predictor_gain(A, C)
    full = als_design(A, C, L, 15)
    for q_structure, method in (("full", "sdp"), ("diagonal", "nnls")):
        Bq, _, q_pairs = structure_basis(q_structure, 3, "Q")
        design = np.hstack([full[:, :9] @ Bq, full[:, 9:]])
        U, sv, Vt = np.linalg.svd(design)
        rank = int(np.sum(sv > 1e-9 * sv[0]))
        assert rank < design.shape[1]
        theta_r = psd_point_in_row_space(Vt[:rank], q_pairs)  # a PSD theta with no null-space part
        assert np.linalg.eigvalsh(covariance._unpack(theta_r[:-1], q_pairs, 3)).min() > 1e-4 and theta_r[-1] > 1e-4
        off_range = U[:, rank:] @ np.random.default_rng(1).normal(size=U.shape[0] - rank)
        b = design @ theta_r + 0.1 * np.linalg.norm(design @ theta_r) * off_range / np.linalg.norm(off_range)
        np.testing.assert_allclose(np.linalg.lstsq(design, b, rcond=None)[0], theta_r, atol=1e-12)
        rank_, null, _, _ = covariance._identifiability(design, list(range(design.shape[1])))
        Q, R, status, rule = covariance._estimate(design, b, q_pairs, [(0, 0)], 3, 1, method, "min-norm", rank_, null,
                                                  np.linalg.lstsq(design, b, rcond=None)[0])
        assert rule == "min-norm" and status == "optimal"
        # the SDP solver's accuracy (about 4e-7 |theta| here) against a tolerance ten times wider than that and
        # five orders below what a wrong rule gives (a null-space part of the order of |theta|)
        np.testing.assert_allclose(covariance._theta(Q, R, q_pairs, [(0, 0)]), theta_r,
                                   atol=1e-5 * np.linalg.norm(theta_r))


def test_diagonal_q_with_rank_deficiency_uses_the_rule_on_the_nnls_path():
    y = aerospace_outputs(3)
    res = autocovariance_least_squares(AERO["A"], AERO["C"], y, q_structure="diagonal")
    assert (res.method, res.rank, res.n_params, res.selection) == ("nnls", 3, 4, "min-norm")
    assert np.all(np.diag(res.Q) >= 0) and res.R[0, 0] >= 0
    again = autocovariance_least_squares(AERO["A"], AERO["C"], y, q_structure="diagonal")
    assert bits(again) == bits(res)


def test_solver_failure_is_reported_not_returned(rng, monkeypatch):
    model = random_model(2, 1, 0, rng)
    tr = simulate(stationary_initial(model), 500, rng)

    def broken(solver):
        raise RuntimeError("simulated breakdown")

    monkeypatch.setattr(covariance, "_clarabel_solve", broken)
    with pytest.raises(ALSSolverError, match="simulated breakdown.*then RuntimeError: simulated breakdown"):
        autocovariance_least_squares(model.A, model.C, tr.y)


def test_a_solver_status_other_than_solved_is_an_error(rng, monkeypatch):
    # Clarabel stopping at its iteration cap (or any status but Solved / AlmostSolved) is no estimate
    model = random_model(2, 1, 0, rng)
    tr = simulate(stationary_initial(model), 500, rng)
    monkeypatch.setattr(covariance, "SOLVER_ATTEMPTS", (dict(max_iter=1),))
    with pytest.raises(ALSSolverError, match="status MaxIterations"):
        autocovariance_least_squares(model.A, model.C, tr.y)


def test_clarabel_form_agrees_with_a_modelling_layer_on_a_3x3_and_2x2_sdp():
    # second method: the same (5.44) written in cvxpy (its own canonicalization to Clarabel), with
    # a full 3x3 Q and 2x2 R whose unconstrained optimum is indefinite, so both cones are active
    import cvxpy as cp

    rng = np.random.default_rng(11)
    q_pairs = [(i, j) for j in range(3) for i in range(j + 1)]
    r_pairs = [(i, j) for j in range(2) for i in range(j + 1)]
    D = rng.normal(size=(40, 9))
    target = D @ rng.normal(size=9)
    theta_ls = np.linalg.lstsq(D, target, rcond=None)[0]
    assert np.linalg.eigvalsh(covariance._unpack(theta_ls[:6], q_pairs, 3)).min() < 0
    theta, status = covariance._clarabel_sdp(D, target, q_pairs, r_pairs, 3, 2, "a test problem")
    assert status == "optimal"
    Q, R = cp.Variable((3, 3), symmetric=True), cp.Variable((2, 2), symmetric=True)
    t = cp.hstack([Q[i, j] for i, j in q_pairs] + [R[i, j] for i, j in r_pairs])
    cp.Problem(cp.Minimize(cp.sum_squares(D @ t - target)), [Q >> 0, R >> 0]).solve(solver=cp.CLARABEL,
                                                                               **covariance.SOLVER_ATTEMPTS[0])
    np.testing.assert_allclose(theta, t.value, atol=1e-6 * np.linalg.norm(t.value))
    # and no worse an objective (the optimum is unique: D has full column rank)
    phi = lambda v: np.sum((D @ v - target) ** 2)
    assert phi(theta) <= phi(t.value) * (1 + 1e-9)
    for part, pairs, n in ((theta[:6], q_pairs, 3), (theta[6:], r_pairs, 2)):
        assert np.linalg.eigvalsh(covariance._unpack(part, pairs, n)).min() > -1e-8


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
        (dict(y=np.ones((500, 1)), selection="any"), "selection must be one of"),
    ],
)
def test_bad_input(kwargs, match):
    with pytest.raises(ValueError, match=match):
        autocovariance_least_squares([[0.8]], [[3.0]], **kwargs)


def test_the_kronecker_product_of_the_design_is_numpy_s_bit_for_bit():
    rng = np.random.default_rng(8)
    for shape_a, shape_b in (((1, 1), (15, 1)), ((3, 3), (3, 3)), ((2, 3), (30, 3)), ((2, 2), (4, 1))):
        a, b = rng.normal(size=shape_a), rng.normal(size=shape_b)
        assert covariance._kron(a, b).tobytes() == np.kron(a, b).tobytes()
        assert covariance._kron(a, b).shape == np.kron(a, b).shape


def test_als_on_constant_data_says_it_cannot_determine_q_and_r():
    for y in (np.zeros((500, 1)), np.ones((500, 1))):
        with pytest.raises(ValueError, match=r"y is constant in column\(s\) \[0\].*cannot determine Q and R"):
            autocovariance_least_squares([[0.9]], [[1.0]], y)
