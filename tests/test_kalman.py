"""The Kalman filter against brute-force Gaussian conditioning, the DARE, python-control, and (6.18)."""

import control
import numpy as np
import pytest
import scipy.linalg as sla
from scipy import stats

from ddfilter_lite.foundations.gaussian import condition, stacked_moments, transition_matrix
from ddfilter_lite.foundations.kalman import (
    DetectabilityError,
    KalmanFilter,
    NoStabilizingSolutionError,
    SteadyStateFilter,
    filter_form_gain,
    kalman_filter,
    kalman_filter_many,
    solve_filter_dare,
    steady_state_kalman,
)
from ddfilter_lite.foundations.models import LinearStateSpace, random_model, simulate


def brute_force_posteriors(model, y, u):
    """x_k | y_0..y_k for every k, by conditioning the stacked joint Gaussian (Appendix A)."""
    n = y.shape[0]
    mean, cov = stacked_moments(model, n, u)
    out = []
    for k in range(n):
        idx = n * model.nx + np.arange((k + 1) * model.ny)
        m, c = condition(mean, cov, idx, y[: k + 1].ravel())
        sl = slice(k * model.nx, (k + 1) * model.nx)
        out.append((m[sl], c[sl, sl]))
    return out, mean, cov


def reference_filter(model, y, u):
    """The filter as it was before its compiled kernels: one step-API correction and prediction per sample."""
    kf = KalmanFilter(model)
    x, P = model.require_initial()
    n, nx, ny = y.shape[0], model.nx, model.ny
    out = {name: np.empty(shape) for name, shape in (
        ("x_pred", (n, nx)), ("P_pred", (n, nx, nx)), ("x_filt", (n, nx)), ("P_filt", (n, nx, nx)),
        ("innovations", (n, ny)), ("S", (n, ny, ny)), ("K", (n, nx, ny)))}
    loglik = 0.0
    for k in range(n):
        out["x_pred"][k], out["P_pred"][k] = x, P
        xf, Pf, e, S, K = kf.prior_to_filtered(x, P, y[k], k, u[k])
        out["x_filt"][k], out["P_filt"][k] = xf, Pf
        out["innovations"][k], out["S"][k], out["K"][k] = e, S, K
        loglik -= 0.5 * (ny * np.log(2 * np.pi) + np.linalg.slogdet(S)[1] + e @ np.linalg.solve(S, e))
        if k + 1 < n:
            x, P = kf.filtered_to_prior(xf, Pf, k, u[k])
    return out, loglik


def textbook_filter(model, y, u):
    """An independent recursion: the covariance form with an explicit inverse and (3.55b), no Joseph form."""
    x, P = model.require_initial()
    xs, Ps = [], []
    for k in range(y.shape[0]):
        A, B, C, D, G, Q, R = model.at(k)
        K = P @ C.T @ sla.inv(C @ P @ C.T + R)
        x = x + K @ (y[k] - C @ x - D @ u[k])
        P = P - K @ C @ P
        xs.append(x)
        Ps.append(P)
        x, P = A @ x + B @ u[k], A @ P @ A.T + G @ Q @ G.T
    return np.array(xs), np.array(Ps)


def _random_case(seed, time_varying):
    rng = np.random.default_rng(seed)
    nx, ny, nu = int(rng.integers(1, 5)), int(rng.integers(1, 4)), int(rng.integers(0, 3))
    model = random_model(nx, ny, nu, rng, spectral_radius=float(rng.uniform(0.5, 1.0)))
    n = 150
    if time_varying:   # a stack of A, C and R, and a noise input matrix G with fewer columns than states
        As = np.stack([model.A * (1 + 0.2 * np.sin(0.1 * k)) for k in range(n)])
        Cs = np.stack([model.C + 0.1 * np.cos(0.2 * k) for k in range(n)])
        Rs = np.stack([model.R * (1 + 0.5 * k / n) for k in range(n)])
        nw = max(1, nx - 1)
        G = rng.normal(size=(nx, nw))
        model = LinearStateSpace(As, Cs, np.eye(nw) * 0.3, Rs, B=model.B, D=rng.normal(size=(ny, nu)), G=G,
                                 x0_mean=rng.normal(size=nx), P0=model.P0)
    u = rng.normal(size=(n, nu))
    return model, simulate(model, n, rng, u=u if nu else None).y, u


def _rel(a, b):
    return np.max(np.abs(np.asarray(a) - np.asarray(b))) / max(1.0, np.max(np.abs(b)))


@pytest.mark.parametrize("time_varying", [False, True], ids=["invariant", "time-varying"])
@pytest.mark.parametrize("seed", range(6))
def test_compiled_filter_equals_the_step_by_step_recursion_3_53_to_3_57_to_1e_12(seed, time_varying):
    model, y, u = _random_case(seed, time_varying)
    res = kalman_filter(model, y, u if model.nu else None)
    ref, loglik = reference_filter(model, y, u)
    for name, want in ref.items():   # an innovation is y less its prediction: its rounding is relative to y
        scale = np.max(np.abs(y)) if name == "innovations" else np.max(np.abs(want))
        assert _rel(getattr(res, name), want) <= 1e-12 * max(1.0, scale) / max(1.0, np.max(np.abs(want))), name
    assert abs(res.loglik - loglik) <= 1e-12 * max(1.0, abs(loglik))
    x_book, P_book = textbook_filter(model, y, u)
    assert _rel(res.x_filt, x_book) <= 1e-12 and _rel(res.P_filt, P_book) <= 1e-12  # another arithmetic: rounding
    np.testing.assert_array_equal(res.P_filt, np.swapaxes(res.P_filt, 1, 2))         # symmetric, exactly
    assert np.min(np.linalg.eigvalsh(res.P_filt)) >= -1e-14 * np.max(np.abs(res.P_filt))
    again = kalman_filter(model, y, u if model.nu else None)                        # same input, same bits
    for name in ref:
        np.testing.assert_array_equal(getattr(again, name), getattr(res, name))
    assert again.loglik == res.loglik


def test_a_degenerate_innovation_covariance_is_refused_naming_its_step():
    # a perfect reading of an undisturbed random walk: P_(1|0) = 0 and R = 0, so S_1 = 0
    model = LinearStateSpace([[1.0]], [[1.0]], [[0.0]], [[0.0]], x0_mean=[0.0], P0=[[1.0]])
    with pytest.raises(ValueError, match=r"C P C' \+ R is not positive definite .* at step k = 1"):
        kalman_filter(model, np.ones((4, 1)))
    with pytest.raises(ValueError, match=r"at step k = 0"):
        kalman_filter(model.with_initial([0.0], [[0.0]]), np.ones((4, 1)))
    with pytest.raises(ValueError, match=r"at step k = 1"):
        kalman_filter_many(model, np.ones((2, 4, 1)))
    with pytest.raises(TypeError, match="model must be a LinearStateSpace"):
        kalman_filter("not a model", np.ones((4, 1)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_posteriors_equal_brute_force_conditioning(seed):
    rng = np.random.default_rng(seed)
    model = random_model(3, 2, 1, rng)
    n = 10
    u = rng.normal(size=(n, 1))
    tr = simulate(model, n, rng, u=u)
    res = kalman_filter(model, tr.y, u)
    post, mean, cov = brute_force_posteriors(model, tr.y, u)
    for k, (m, c) in enumerate(post):
        np.testing.assert_allclose(res.x_filt[k], m, rtol=1e-9, atol=1e-9 * np.max(np.abs(m)))
        np.testing.assert_allclose(res.P_filt[k], c, rtol=1e-9, atol=1e-9 * np.max(np.abs(c)))
    iy = slice(n * model.nx, None)
    brute = stats.multivariate_normal(mean[iy], cov[iy, iy]).logpdf(tr.y.ravel())
    assert res.loglik == pytest.approx(brute, rel=1e-10)


def test_time_varying_model_against_brute_force(rng):
    n = 8
    As = np.stack([np.array([[0.9 * np.cos(0.3 * k), 0.2], [-0.1, 0.7]]) for k in range(n)])
    Cs = np.stack([np.array([[1.0, 0.5 * k / n]]) for k in range(n)])
    Rs = np.stack([np.array([[0.2 + 0.05 * k]]) for k in range(n)])
    model = LinearStateSpace(As, Cs, 0.3 * np.eye(2), Rs, x0_mean=[1.0, 0.0], P0=2 * np.eye(2))
    tr = simulate(model, n, rng)
    res = kalman_filter(model, tr.y)
    for k, (m, c) in enumerate(brute_force_posteriors(model, tr.y, None)[0]):
        np.testing.assert_allclose(res.x_filt[k], m, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(res.P_filt[k], c, rtol=1e-9, atol=1e-12)


def test_many_records_at_once_equal_the_filter_record_by_record(rng):
    # kalman_filter_many against kalman_filter on each record: shared and per-record inputs, a time-varying model
    model = random_model(3, 2, 1, rng)
    n, n_rec = 12, 6
    u = rng.normal(size=(n, 1))
    trs = [simulate(model, n, rng, u=u) for _ in range(n_rec)]
    y = np.stack([t.y for t in trs])
    x_filt, moments = kalman_filter_many(model, y, u)
    for i in range(n_rec):
        one = kalman_filter(model, y[i], u)
        np.testing.assert_array_equal(x_filt[i], one.x_filt)        # one arithmetic for one record or many
        np.testing.assert_array_equal(moments.P_filt, one.P_filt)   # the covariances do not depend on y
        assert _rel(x_filt[i], reference_filter(model, y[i], u)[0]["x_filt"]) <= 1e-12
    u_each = rng.normal(size=(n_rec, n, 1))
    x_each, _ = kalman_filter_many(model, y, u_each)
    for i in range(n_rec):
        np.testing.assert_allclose(x_each[i], kalman_filter(model, y[i], u_each[i]).x_filt, rtol=1e-12, atol=1e-12)
    As = np.stack([np.array([[0.9 * np.cos(0.3 * k), 0.2], [-0.1, 0.7]]) for k in range(n)])
    tv = LinearStateSpace(As, np.array([[1.0, 0.5]]), 0.3 * np.eye(2), np.array([[0.2]]), x0_mean=[1.0, 0.0],
                          P0=2 * np.eye(2))
    y_tv = np.stack([simulate(tv, n, rng).y for _ in range(3)])
    np.testing.assert_allclose(kalman_filter_many(tv, y_tv)[0][1], kalman_filter(tv, y_tv[1]).x_filt, rtol=1e-12,
                               atol=1e-12)
    with pytest.raises(ValueError, match=r"y must have shape \(R, N, 2\)"):
        kalman_filter_many(model, y[0], u)
    with pytest.raises(ValueError, match="u must have shape"):
        kalman_filter_many(model, y, u_each[:2])
    with pytest.raises(ValueError, match="y contains NaN"):
        kalman_filter_many(model, np.full_like(y, np.nan), u)
    with pytest.raises(ValueError, match="y has 13 samples but the time-varying matrices cover 12"):
        kalman_filter_many(tv, np.zeros((2, 13, 1)))


def test_transition_matrix_eq_3_13():
    As = np.stack([np.eye(2) * (k + 1) for k in range(4)])
    m = LinearStateSpace(As, [[1.0, 0.0]], np.eye(2), [[1.0]])
    np.testing.assert_allclose(transition_matrix(m, 3, 1), As[2] @ As[1])
    np.testing.assert_allclose(transition_matrix(m, 2, 2), np.eye(2))
    with pytest.raises(ValueError, match="k >= l"):
        transition_matrix(m, 1, 2)


def test_gain_is_filter_form_with_the_inverse():
    P = np.array([[2.0, 0.3], [0.3, 1.0]])
    C = np.array([[1.0, 0.0]])
    K, S = filter_form_gain(P, C, [[0.5]])
    np.testing.assert_allclose(K, P @ C.T / (2.0 + 0.5))
    np.testing.assert_allclose(S, [[2.5]])
    with pytest.raises(ValueError, match="not positive definite"):
        filter_form_gain(np.zeros((2, 2)), C, [[0.0]])


def test_steady_state_is_the_limit_of_the_time_varying_filter(rng):
    model = random_model(3, 2, 1, rng).with_initial(np.zeros(3), 50 * np.eye(3))
    ss = steady_state_kalman(model)
    n = 200
    tr = simulate(model, n, rng, u=rng.normal(size=(n, 1)))
    res = kalman_filter(model, tr.y, tr.u)
    np.testing.assert_allclose(res.P_pred[-1], ss.P_prior, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res.K[-1], ss.K, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(res.P_filt[-1], ss.P_filt, rtol=1e-10, atol=1e-12)
    # the DARE (5.27) residual
    A, C, Q, R = model.A, model.C, model.Q, model.R
    P = ss.P_prior
    rhs = A @ P @ A.T + Q - A @ P @ C.T @ np.linalg.solve(C @ P @ C.T + R, C @ P @ A.T)
    np.testing.assert_allclose(rhs, P, rtol=1e-10, atol=1e-12)


def test_predictor_gain_matches_python_control_dlqe(rng):
    model = random_model(4, 2, 0, rng)
    ss = steady_state_kalman(model)
    L, P, E = control.dlqe(model.A, model.G, model.C, model.Q, model.R)
    np.testing.assert_allclose(ss.K_predictor, L, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ss.P_prior, P, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(model.A - L @ model.C)), np.sort_complex(E), atol=1e-9)


def test_reference_equation_6_18_equals_the_filter_to_1e_12(rng):
    model = random_model(3, 2, 2, rng)
    ss = steady_state_kalman(model)
    z0, u_prev = rng.normal(size=3), rng.normal(size=2)
    steady = model.with_initial(model.A @ z0 + model.B @ u_prev, ss.P_prior)
    n = 3000
    tr = simulate(steady, n, rng, u=rng.normal(size=(n, 2)))
    res = kalman_filter(steady, tr.y, tr.u)
    z = ss.filter.apply(tr.y, tr.u, z0=z0, u_prev=u_prev)
    np.testing.assert_allclose(z, res.x_filt, rtol=0, atol=1e-12 * np.max(np.abs(res.x_filt)))
    # theta_0 of Eq. (6.21)
    IKC = np.eye(3) - ss.K @ model.C
    np.testing.assert_allclose(ss.filter.theta, np.hstack([IKC @ model.A, ss.K, IKC @ model.B]))
    assert ss.filter.theta.size == 3 * (3 + 2 + 2)  # n_theta = nx (nx + ny + nu), Eq. (6.26b)


def test_steady_state_filter_from_theta_and_validation():
    f = SteadyStateFilter(np.array([[0.5]]), np.array([[0.4]]))
    g = SteadyStateFilter.from_theta(f.theta, ny=1)
    np.testing.assert_array_equal(g.theta, f.theta)
    assert f.is_stable() and f.nu == 0
    np.testing.assert_allclose(f.apply(np.ones((3, 1)))[:, 0], [0.4, 0.6, 0.7])
    with pytest.raises(ValueError, match=r"theta must have shape \(1, 3\)"):
        SteadyStateFilter.from_theta(np.ones((1, 2)), ny=1, nu=1)
    with pytest.raises(ValueError, match=r"By0 must have shape \(1, ny\)"):
        SteadyStateFilter(np.eye(1), np.ones((2, 1)))
    with pytest.raises(ValueError, match=r"y must have shape \(N, 1\)"):
        f.apply(np.ones((3, 2)))
    with pytest.raises(ValueError, match="y contains NaN"):
        f.apply(np.array([[1.0], [np.nan]]))
    h = SteadyStateFilter(np.eye(1) * 0.5, np.eye(1), np.eye(1))
    with pytest.raises(ValueError, match="pass u of shape"):
        h.apply(np.ones((3, 1)))


def test_undetectable_and_unobservable_pairs_are_refused():
    C = [[0.0, 1.0]]
    undetectable = LinearStateSpace(np.diag([1.2, 0.5]), C, np.eye(2), [[1.0]])
    with pytest.raises(DetectabilityError, match=r"not detectable: mode\(s\) \[\(1.2\+0j\)\]"):
        steady_state_kalman(undetectable)
    with pytest.raises(DetectabilityError, match="not detectable"):
        steady_state_kalman(undetectable, require_observable=False)
    hidden_stable = LinearStateSpace(np.diag([0.9, 0.5]), C, np.eye(2), [[1.0]])
    with pytest.raises(DetectabilityError, match="not observable.*require_observable=False"):
        steady_state_kalman(hidden_stable)
    ss = steady_state_kalman(hidden_stable, require_observable=False)
    assert ss.filter.is_stable()


@pytest.mark.parametrize("seed", range(4))
def test_doubling_dare_agrees_with_scipys_qz_solver_and_satisfies_5_27(seed):
    # random systems, stable and unstable, one to four states: the doubling answer against
    # scipy's Schur (QZ) method, and its own residual in (5.27)
    import scipy.linalg as sla

    rng = np.random.default_rng(seed)
    for _ in range(50):
        nx, ny = int(rng.integers(1, 5)), int(rng.integers(1, 4))
        A = rng.normal(size=(nx, nx))
        A *= rng.uniform(0.2, 1.3) / np.max(np.abs(np.linalg.eigvals(A)))
        C = rng.normal(size=(ny, nx))
        F = rng.normal(size=(nx, nx))
        Q = F @ F.T * rng.uniform(0.01, 10.0)
        M = rng.normal(size=(ny, ny))
        R = M @ M.T + 0.01 * np.eye(ny)
        P = solve_filter_dare(A, C, Q, R)
        np.testing.assert_allclose(P, sla.solve_discrete_are(A.T, C.T, Q, R), rtol=1e-9, atol=1e-9 * np.max(np.abs(P)))
        S = C @ P @ C.T + R
        residual = A @ P @ A.T - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) + Q - P
        assert np.max(np.abs(residual)) <= 1e-10 * max(1.0, np.max(np.abs(P)))
        assert np.allclose(P, P.T, rtol=0, atol=0)


def test_one_output_gain_is_lapacks_cholesky_solve_bit_for_bit_and_scalar_pbh(rng):
    # the one-output shortcut of filter_form_gain repeats potrf/potrs' arithmetic exactly
    import scipy.linalg as sla

    for _ in range(2000):
        nx = int(rng.integers(1, 4))
        F = rng.normal(size=(nx, nx))
        P, C, R = F @ F.T, rng.normal(size=(1, nx)), rng.uniform(0.01, 5.0, size=(1, 1))
        K, S = filter_form_gain(P, C, R)
        assert np.array_equal(K, sla.cho_solve(sla.cho_factor(S), C @ P).T)
    with pytest.raises(ValueError, match="not positive definite"):
        filter_form_gain([[1.0]], [[1.0]], [[-2.0]])
    # one state: unobservable exactly when C is (numerically) zero, as the PBH rank test says
    from ddfilter_lite.foundations.kalman import unobservable_modes

    assert unobservable_modes([[0.9]], [[0.0]]) == [0.9 + 0j]
    assert unobservable_modes([[0.9]], [[1e-12]]) == [0.9 + 0j]
    assert unobservable_modes([[0.9]], [[1e-6]]) == []
    assert unobservable_modes([[0.9]], [[0.5], [0.0]]) == []


def test_doubling_dare_closed_forms_and_errors():
    # scalar DARE P = a^2 P R / (P + R) + q: P^2 + (R (1 - a^2) - q) P - q R = 0
    for a, q, r in ((0.5, 1.0, 1.0), (0.99, 0.01, 4.0), (1.5, 2.0, 0.1), (1.0, 1.0, 1.0)):
        p = (-(r * (1 - a**2) - q) + np.sqrt((r * (1 - a**2) - q) ** 2 + 4 * q * r)) / 2
        np.testing.assert_allclose(solve_filter_dare([[a]], [[1.0]], [[q]], [[r]]), [[p]], rtol=1e-13)
    with pytest.raises(ValueError, match="R must be positive definite"):
        solve_filter_dare([[0.5]], [[1.0]], [[1.0]], [[0.0]])
    with pytest.raises(ValueError, match="C must have shape"):
        solve_filter_dare([[0.5]], [[1.0, 0.0]], [[1.0]], [[1.0]])
    with pytest.raises(ValueError, match="Q must have shape"):
        solve_filter_dare(np.eye(2), [[1.0, 0.0]], [[1.0]], [[1.0]])
    with pytest.raises(ValueError, match="NaN or inf"):
        solve_filter_dare([[np.nan]], [[1.0]], [[1.0]], [[1.0]])
    # an undriven random walk: P = 0 solves (5.27) but leaves the mode at 1; the doubling
    # refuses it (A_k does not vanish), and scipy's fallback finds no stabilizing solution
    with pytest.raises(NoStabilizingSolutionError):
        solve_filter_dare([[1.0]], [[1.0]], [[0.0]], [[1.0]])


def test_dare_without_stabilizing_solution_is_refused():
    # a random walk that no noise drives: the only solution P = 0 leaves the mode at 1
    walk = LinearStateSpace([[1.0]], [[1.0]], [[0.0]], [[1.0]])
    with pytest.raises(NoStabilizingSolutionError, match="no stabilizing solution"):
        steady_state_kalman(walk)
    rotation = LinearStateSpace([[0.0, -1.0], [1.0, 0.0]], [[1.0, 0.0]], np.zeros((2, 2)), [[1.0]])
    with pytest.raises(NoStabilizingSolutionError):
        steady_state_kalman(rotation)


def test_steady_state_needs_time_invariance_and_handles_singular_R():
    tv = LinearStateSpace(np.stack([np.eye(1) * 0.5] * 3), [[1.0]], [[1.0]], [[1.0]])
    with pytest.raises(ValueError, match="time-invariant"):
        steady_state_kalman(tv)
    # R = 0: the filter trusts the reading fully, P_prior = A^2 q0 + q, K = 1 / C (closed form)
    ss = steady_state_kalman(LinearStateSpace([[0.5]], [[2.0]], [[1.0]], [[0.0]]))
    np.testing.assert_allclose(ss.P_prior, [[1.0]], atol=1e-12)
    np.testing.assert_allclose(ss.K, [[0.5]], atol=1e-12)
    np.testing.assert_allclose(ss.filter.A1, [[0.0]], atol=1e-12)
    # singular R against the regular solver with a vanishing R
    A = np.array([[0.9, 0.2], [0.0, 0.7]])
    C = np.eye(2)
    R0 = np.diag([0.0, 0.3])
    near = steady_state_kalman(LinearStateSpace(A, C, 0.1 * np.eye(2), R0 + np.diag([1e-10, 0.0])))
    sing = steady_state_kalman(LinearStateSpace(A, C, 0.1 * np.eye(2), R0))
    np.testing.assert_allclose(sing.P_prior, near.P_prior, atol=1e-8)
    np.testing.assert_allclose(sing.K, near.K, atol=1e-8)


def test_filter_input_errors(rng):
    model = random_model(2, 1, 0, rng)
    with pytest.raises(ValueError, match=r"y must have shape \(N, 1\)"):
        kalman_filter(model, np.ones(5))
    with pytest.raises(ValueError, match="y contains NaN"):
        kalman_filter(model, np.array([[1.0], [np.nan]]))
    with pytest.raises(TypeError, match="LinearStateSpace"):
        KalmanFilter("not a model")
    with pytest.raises(ValueError, match=r"y must have shape \(1,\)"):
        KalmanFilter(model).prior_to_filtered(np.zeros(2), np.eye(2), np.zeros(2))


def test_joseph_update_equals_eq_3_55b_for_the_optimal_gain(rng):
    model = random_model(3, 2, 0, rng)
    P = model.P0 * 3.0
    xf, Pf, e, S, K = KalmanFilter(model).prior_to_filtered(np.zeros(3), P, np.ones(2))
    np.testing.assert_allclose(Pf, P - K @ S @ K.T, rtol=1e-12, atol=1e-14)  # (3.55b)
    np.testing.assert_allclose(Pf, Pf.T, rtol=0, atol=0)
    assert np.min(np.linalg.eigvalsh(Pf)) > 0


def test_a_singular_r_dare_is_solved_on_the_pencil_and_agrees_with_the_riccati_fixed_point(monkeypatch):
    from ddfilter_lite.foundations import riccati as K

    # the multivariate example with R_hat = 0 and a rank-one Q_hat, as ALS returns it
    A = np.array([[0.9418, 0.0, 0.0], [0.0, 0.9783, 0.0], [0.0, 0.0, 0.0654]])
    A = A + np.array([[0.0, 0.01, 0.0], [0.3, 0.0, 0.02], [0.0, 0.0, 0.0]])   # every mode seen through C
    C = np.array([[0.0, 3.0, 0.0]])
    q = np.array([0.2, 0.1, 0.05])
    model = LinearStateSpace(A, C, np.outer(q, q) + 1e-3 * np.eye(3), [[0.0]])
    fast = steady_state_kalman(model)
    iterated = K._riccati_iteration(A, C, model.Q, model.R)
    np.testing.assert_allclose(fast.P_prior, iterated, atol=1e-9)
    # when the pencil solver fails, the iteration takes over with the same answer
    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("pencil")
    monkeypatch.setattr(K.sla, "solve_discrete_are", broken)
    fallback = steady_state_kalman(model)
    np.testing.assert_allclose(fallback.P_prior, iterated, atol=1e-12)


_BITS = """
import hashlib, sys
import numpy as np
from ddfilter_lite.foundations import LinearStateSpace, kalman_filter, kalman_filter_many, rts_smoother
rng = np.random.default_rng(7)
A, C, B = 0.3 * rng.normal(size=(3, 3)), rng.normal(size=(2, 3)), rng.normal(size=(3, 1))
model = LinearStateSpace(A, C, np.diag(rng.uniform(0.1, 1, 3)), np.diag(rng.uniform(0.1, 1, 2)), B=B,
                         x0_mean=rng.normal(size=3), P0=np.eye(3))
y, u = rng.normal(size=(40, 2)), rng.normal(size=(40, 1))
res, sm = kalman_filter(model, y, u), rts_smoother(model, y, u)
h = hashlib.sha256()
for a in (res.x_pred, res.P_pred, res.x_filt, res.P_filt, res.innovations, res.S, res.K, np.float64(res.loglik),
          sm.x_smooth, sm.P_smooth, sm.J, kalman_filter_many(model, np.stack([y, -y]), u)[0]):
    h.update(np.ascontiguousarray(a).tobytes())
print(h.hexdigest())
"""


def test_the_compiled_kernels_give_the_bits_of_the_same_loops_run_as_python():
    # no BLAS and no reordering by the compiler (no fused multiply-add): the compiled filter, smoother and
    # many-record filter agree bit for bit with their own loops executed by the interpreter (NUMBA_DISABLE_JIT)
    import os
    import subprocess
    import sys

    def digest(**env):
        proc = subprocess.run([sys.executable, "-c", _BITS], capture_output=True, text=True,
                              env={**os.environ, "OPENBLAS_NUM_THREADS": "1", **env})
        assert proc.returncode == 0, proc.stderr
        return proc.stdout.strip()

    compiled = digest()
    assert len(compiled) == 64
    assert digest(NUMBA_DISABLE_JIT="1") == compiled
