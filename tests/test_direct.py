"""The direct solution (Chapter 6): OE and ARX fits, exact Jacobian, stability barrier, residual analysis."""

import numpy as np
import pytest
from scipy import stats

from ddfilter_lite import thesis_data
from ddfilter_lite.comparison.experiments import aerospace_experiment, univariate_experiment
from ddfilter_lite.comparison.montecarlo import run_replicas
from ddfilter_lite.direct import (
    ConvergenceError,
    OEProblem,
    fit_arx,
    fit_oe,
    lyapunov_radius,
    oe_evaluate,
    oe_jacobian,
    oe_residuals,
    oe_start,
)
from ddfilter_lite.direct.barrier import _barrier_kernel, _lyapunov_hessian_kernel, _lyapunov_kernel
from ddfilter_lite.direct.levenberg import OPTIMALITY_TOL, levenberg_marquardt, relative_offset
from ddfilter_lite.direct.residuals import cross_correlation, residual_analysis
from ddfilter_lite.foundations.kalman import steady_state_kalman
from ddfilter_lite.foundations.models import (
    LinearStateSpace,
    desired_variable,
    random_model,
    simulate,
    stationary_initial,
)
from ddfilter_lite.standard.identification import IdentificationData

E3 = thesis_data.load("ch07_univariate")["experiments"]["E3"]
UNI = stationary_initial(LinearStateSpace([[0.8]], [[3.0]], [[E3["Q"]]], [[E3["R"]]]))


def lyapunov_gradient(A, rho_max=0.9995):
    """The compiled gradient of the Lyapunov radius (what the barrier's Jacobian row is made of)."""
    return _lyapunov_kernel(np.ascontiguousarray(A, dtype=float), rho_max, True)[1]


def central_gradient(f, A, h):
    """Central finite differences of the scalar ``f`` at the matrix ``A``: the independent truth of a gradient."""
    num = np.empty_like(A)
    for idx in np.ndindex(A.shape):
        E = np.zeros_like(A)
        E[idx] = h
        num[idx] = (f(A + E) - f(A - E)) / (2 * h)
    return num


def five_point_gradient(f, A, h):
    """Five-point finite differences of the scalar ``f`` at ``A``: error O(h^4) from truncation and about
    eps |f| / h from rounding, against O(h^2) and eps |f| / h for :func:`central_gradient`. At h = 1e-4 both
    stay near 1e-12, where the central stencil at h = 1e-7 rounds to about 1e-9."""
    num = np.empty_like(A)
    for idx in np.ndindex(A.shape):
        E = np.zeros_like(A)
        E[idx] = h
        num[idx] = (-f(A + 2 * E) + 8 * f(A + E) - 8 * f(A - E) + f(A - 2 * E)) / (12 * h)
    return num


def dataset(model, n, Sigma_e, rng, u=None):
    tr = simulate(model, n, rng, u=u)
    return IdentificationData(tr.y, desired_variable(tr.x, np.atleast_2d(Sigma_e), rng), u)


def three_state():
    rng = np.random.default_rng(3)
    m = random_model(3, 1, 1, rng, spectral_radius=0.8)
    return m.with_initial(np.zeros(3), stationary_initial(LinearStateSpace(m.A, m.C, m.Q, m.R)).P0)


def test_oe_is_centred_on_theta_0_univariate():
    # seed 21, 120 datasets of 6000 samples: every parameter within 4 standard errors
    theta0 = steady_state_kalman(UNI).filter.theta
    run = run_replicas(lambda rng, i: fit_oe(dataset(UNI, 6000, E3["Sigma_e"], rng)).theta, 120, seed=21,
                       progress=False)
    assert run.n_failed == 0
    th = np.array(run.ok)
    se = th.std(0, ddof=1) / np.sqrt(len(th))
    assert np.all(np.abs(th.mean(0) - theta0) < 4 * se)


def test_oe_is_centred_on_theta_0_three_states_with_input():
    model = three_state()
    theta0 = steady_state_kalman(model).filter.theta

    def one(rng, i):
        u = rng.normal(size=(2000, 1))
        return fit_oe(dataset(model, 2000, 0.02 * np.eye(3), rng, u=u)).theta

    run = run_replicas(one, 30, seed=22, progress=False)
    th = np.array(run.ok)
    se = th.std(0, ddof=1) / np.sqrt(len(th))
    assert run.n_failed == 0 and np.all(np.abs(th.mean(0) - theta0) < 4 * se)


def test_arx_is_least_squares_and_biased():
    rng = np.random.default_rng(5)
    d = dataset(UNI, 50_000, E3["Sigma_e"], rng)
    arx = fit_arx(d)
    reg = np.column_stack([d.z[:-1, 0], d.y[1:, 0]])
    coef, *_ = np.linalg.lstsq(reg, d.z[1:, 0], rcond=None)
    np.testing.assert_allclose(arx.theta[0], coef, rtol=1e-10)
    theta0 = steady_state_kalman(UNI).filter.theta[0]
    assert abs(arx.theta[0, 0] - theta0[0]) > 0.02  # the noisy regressor z_(k-1) biases A1
    assert abs(fit_oe(d).theta[0, 0] - theta0[0]) < 0.01


def test_exact_jacobian_matches_finite_differences(rng):
    model = three_state()
    d = dataset(model, 300, 0.02 * np.eye(3), rng, u=rng.normal(size=(300, 1)))
    theta = steady_state_kalman(model).filter.theta + 0.01 * rng.normal(size=(3, 5))
    J = oe_jacobian(theta, d)
    h = 1e-6
    num = np.empty_like(J)
    for j in range(theta.size):
        step = np.zeros(theta.size)
        step[j] = h
        num[:, j] = (oe_residuals(theta + step.reshape(3, 5), d).ravel()
                     - oe_residuals(theta - step.reshape(3, 5), d).ravel()) / (2 * h)
    np.testing.assert_allclose(J, num, rtol=1e-5, atol=1e-7 * np.max(np.abs(num)))


def test_stability_barrier_keeps_the_filter_stable():
    aero = thesis_data.load("ch07_aerospace")
    plant = LinearStateSpace(aero["A"], aero["C"], aero["Q"], aero["R"], B=aero["B"], x0_mean=np.zeros(3),
                             P0=0.1 * np.eye(3))
    k = np.arange(200)[:, None]
    unstable_free = 0
    for seed in range(12):
        rng = np.random.default_rng(seed)
        u = 0.1 * np.sin(2 * np.pi * k * np.arange(1, 8) / 200 + rng.uniform(0, 6, 7)).sum(1, keepdims=True) / 7
        d = dataset(plant, 200, aero["Sigma_e"], rng, u=u)
        free = fit_oe(d, stable=False, raise_on_failure=False)
        kept = fit_oe(d, raise_on_failure=False)
        unstable_free += not free.stable
        assert kept.stable and kept.filter.spectral_radius() < 0.9995
        assert kept.constrained == (lyapunov_radius(kept.filter.A1) > 0.9995 - 0.004)
        assert kept.converged and kept.optimality <= OPTIMALITY_TOL
    assert unstable_free >= 1  # the barrier was needed in at least one of these cases


def test_bad_input_and_non_convergence(rng):
    d = dataset(UNI, 300, E3["Sigma_e"], rng)
    with pytest.raises(ValueError, match="too few samples for the parameter count"):
        fit_oe(IdentificationData(d.y[:3], d.z[:3]))
    with pytest.raises(ValueError, match="starting point is unstable"):
        fit_oe(d, init=[[1.2, 0.3]])
    with pytest.raises(ValueError, match=r"init must have shape \(1, 2\)"):
        fit_oe(d, init=[[0.2]])
    with pytest.raises(ValueError, match=r"start must have shape \(1, 2\)"):
        OEProblem(d, [[0.2]])
    with pytest.raises(ValueError, match=r"barrier_width must be in \(0, rho_max\)"):
        OEProblem(d, [[0.5, 0.1]], barrier_width=1.0)
    with pytest.raises(ValueError, match=r"y must have shape \(300, ny\)"):
        IdentificationData(d.y[:-1], d.z)
    with pytest.raises(ValueError, match="z contains NaN"):
        IdentificationData(d.y, np.where(np.arange(300)[:, None] == 7, np.nan, d.z))
    with pytest.raises(ConvergenceError, match="did not converge after 1 evaluations"):
        fit_oe(d, init=[[0.5, 0.1]], max_nfev=1)
    fit = fit_oe(d, init=[[0.5, 0.1]], max_nfev=1, raise_on_failure=False)
    assert "evaluation cap of 1 reached" in fit.message
    assert not fit.converged and fit.optimality > OPTIMALITY_TOL  # a forced cap is reported as not converged
    full = fit_oe(d, init=[[0.5, 0.1]])
    assert full.converged and full.optimality <= OPTIMALITY_TOL
    with pytest.raises(TypeError, match="IdentificationData"):
        fit_arx((d.y, d.z))


def test_residual_bounds_and_rates():
    rng = np.random.default_rng(8)
    n, lags = 1000, 20
    # the bound is the normal approximation z_(0.995) / sqrt(N)
    ra = residual_analysis(rng.normal(size=n), rng.normal(size=n), max_lag=lags, level=0.99)
    assert ra.bound == pytest.approx(2.5758293 / np.sqrt(n), rel=1e-6)
    # white residuals independent of the input: about 1 % of lags outside, over many sequences
    outside_auto, outside_cross = 0, 0
    reps = 300
    for _ in range(reps):
        r = residual_analysis(rng.normal(size=n), rng.normal(size=n), max_lag=lags)
        outside_auto += len(r.auto_violations)
        outside_cross += len(r.causal_violations)
    for count, m in ((outside_auto, lags), (outside_cross, lags + 1)):
        rate = count / (reps * m)
        assert abs(rate - 0.01) < 4 * np.sqrt(0.01 * 0.99 / (reps * m)) + 0.002
    # a coloured residual is flagged, and so is one driven by the input
    e = np.convolve(rng.normal(size=n + 1), [1.0, 0.6])[:n]
    assert not residual_analysis(e, rng.normal(size=n)).white[0]
    u = rng.normal(size=n)
    driven = np.r_[0.0, 0.0, u[:-2]] + 0.5 * rng.normal(size=n)
    res = residual_analysis(driven, u)
    assert not res.independent[0, 0] and (0, 0, 2) in res.causal_violations

    # the p-values: the portmanteau statistic computed here from the correlations, and the flags they decide
    ra = residual_analysis(rng.normal(size=n), rng.normal(size=n), max_lag=lags)
    q_auto = n * np.sum(ra.acf[1:, 0] ** 2)
    q_cross = n * np.sum(ra.ccf[ra.lags >= 0, 0, 0] ** 2)
    assert ra.p_white[0] == pytest.approx(1 - stats.chi2.cdf(q_auto, lags), rel=1e-9)
    assert ra.p_independent[0, 0] == pytest.approx(1 - stats.chi2.cdf(q_cross, lags + 1), rel=1e-9)
    for r in (ra, res):
        assert np.array_equal(r.white, r.p_white > 0.01) and np.array_equal(r.independent, r.p_independent > 0.01)
    assert res.p_independent[0, 0] < 1e-6


def test_cross_correlation_lag_convention():
    u = np.random.default_rng(1).normal(size=500)
    e = np.r_[0.0, 0.0, 0.0, u[:-3]]  # e follows u by 3 steps
    lags, ccf = cross_correlation(e, u, 5)
    assert lags[np.argmax(ccf[:, 0, 0])] == 3
    with pytest.raises(ValueError, match="same length"):
        cross_correlation(e, u[:-1], 5)


def test_compiled_kernel_matches_the_lfilter_reference(rng):
    model = three_state()
    d = dataset(model, 300, 0.02 * np.eye(3), rng, u=rng.normal(size=(300, 1)))
    theta = steady_state_kalman(model).filter.theta + 0.01 * rng.normal(size=(3, 5))
    r, J = oe_evaluate(theta, d)
    np.testing.assert_allclose(r, oe_residuals(theta, d), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(J, oe_jacobian(theta, d), rtol=1e-9, atol=1e-12 * np.max(np.abs(J)))
    # the second-order term against finite differences of the Jacobian
    r, J, S2 = oe_evaluate(theta, d, hessian=True)
    h = 1e-6
    num = np.empty_like(S2)
    for j in range(theta.size):
        e = np.zeros(theta.size)
        e[j] = h
        dJ = (oe_evaluate(theta + e.reshape(3, 5), d)[1] - oe_evaluate(theta - e.reshape(3, 5), d)[1]) / (2 * h)
        num[j] = r.ravel() @ dJ
    np.testing.assert_allclose(S2, num, rtol=1e-5, atol=1e-7 * np.max(np.abs(num)))


def test_lyapunov_radius_closed_forms_and_gradient(rng):
    assert lyapunov_radius(np.array([[-0.9]])) == pytest.approx(0.9, rel=1e-12)  # scalar: |a|
    assert lyapunov_radius(np.array([[0.9996]])) == np.inf  # past rho_max
    # at rho_max exactly (a singular Lyapunov equation) it is infinite too, not a LinAlgError
    assert lyapunov_radius(np.diag([0.9995, 0.0])) == lyapunov_radius(np.array([[0.9995]])) == np.inf
    # not an upper bound on the spectral radius: diag(0.9, 0) has rho = 0.9 and, by the closed form below,
    # rho_L = 0.9995 sqrt(1 - 2 / (1 / (1 - (0.9 / 0.9995)^2) + 1)) = 0.8253
    assert lyapunov_radius(np.diag([0.9, 0.0])) == pytest.approx(
        0.9995 * np.sqrt(1 - 2 / (1 / (1 - (0.9 / 0.9995) ** 2) + 1)), rel=1e-12) and lyapunov_radius(np.diag([0.9, 0.0])) < 0.83
    # diagonal: tr P = sum 1 / (1 - (a_i / rho_max)^2)
    a = np.array([0.99, 0.5, -0.3])
    tau = np.sum(1 / (1 - (a / 0.9995) ** 2))
    assert lyapunov_radius(np.diag(a)) == pytest.approx(0.9995 * np.sqrt(1 - 3 / tau), rel=1e-12)
    # it tends to rho_max with the spectral radius, and its gradient matches finite differences
    assert lyapunov_radius(np.diag([0.99949, 0.1])) > 0.998
    A = 0.3 * rng.normal(size=(3, 3))
    value, g = _lyapunov_kernel(A, 0.9995, True)
    assert value == lyapunov_radius(A)
    np.testing.assert_allclose(g, central_gradient(lyapunov_radius, A, 1e-7), atol=1e-7)
    assert not _lyapunov_kernel(A, 0.9995, False)[1].any()  # no gradient unless asked for


def test_relative_offset_is_the_gauss_newton_fraction_and_the_solver_reports_it():
    # linear least squares: one Gauss-Newton step solves it, the offset is zero at the solution
    rng = np.random.default_rng(4)
    X = rng.normal(size=(50, 3))
    y = X @ [1.0, -2.0, 0.5] + 0.1 * rng.normal(size=50)
    r0 = -y
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    expected = np.sqrt(1 - np.sum((y - X @ coef) ** 2) / np.sum(y**2))  # ||P_X y|| / ||y||
    assert relative_offset(r0, X) == pytest.approx(expected, rel=1e-12)
    sol = levenberg_marquardt(lambda x, jac: (X @ x - y, X) if jac else X @ x - y, np.zeros(3))
    assert sol.converged and sol.status == "converged" and sol.optimality <= OPTIMALITY_TOL
    np.testing.assert_allclose(sol.x, coef, rtol=1e-8)
    capped = levenberg_marquardt(lambda x, jac: (X @ x - y, X) if jac else X @ x - y, np.zeros(3), max_nfev=1)
    assert not capped.converged and capped.status == "cap"
    assert capped.optimality == pytest.approx(expected, rel=1e-12)
    normal = levenberg_marquardt(lambda x, jac: (X @ x - y, X) if jac else X @ x - y, np.zeros(3), max_nfev=1,
                                 normal_equations=True)
    assert normal.optimality == pytest.approx(expected, rel=1e-9)  # the same measure from X'X


def test_data_only_start_is_consistent_and_better_than_arx():
    # at large N the pseudo-linear-regression start is close to theta_0, ARX is biased (E3, N = 20000)
    rng = np.random.default_rng(31)
    d = dataset(UNI, 20_000, E3["Sigma_e"], rng)
    theta0 = steady_state_kalman(UNI).filter.theta
    start = oe_start(d)
    assert np.max(np.abs(start - theta0)) < 0.01 < np.max(np.abs(fit_arx(d).theta - theta0))
    fit = fit_oe(d)
    assert fit.converged and np.max(np.abs(fit.theta - theta0)) < 0.01


@pytest.mark.parametrize("name", ["E2", "aerospace"])
def test_every_direct_fit_of_a_seeded_chapter7_run_converges(name):
    # 40 seeded replicas of the identification data of Chapter 7: every OE fit reaches the tolerance
    spec = aerospace_experiment() if name == "aerospace" else univariate_experiment(name)

    def one(rng, i):
        tr, z = spec.simulate(rng)
        u = tr.u[: spec.n_id] if spec.model.nu else None
        fit = fit_oe(IdentificationData(tr.y[: spec.n_id], z, u), raise_on_failure=False)
        return fit.converged, fit.optimality, fit.stable

    run = run_replicas(one, 40, seed=[2022, 14], progress=False)
    out = np.array(run.ok)
    assert run.n_failed == 0 and out[:, 2].all()
    assert out[:, 0].all(), f"{int((~out[:, 0].astype(bool)).sum())} of 40 fits did not converge"
    assert np.all(out[:, 1] <= OPTIMALITY_TOL)


def test_adjoint_second_order_term_matches_the_forward_recursion(rng):
    # the adjoint S2 of oe_evaluate against the O(N nx^2 p^2) forward recursion of T in _oe_kernel
    from ddfilter_lite.direct.oe import _oe_kernel, _oe_second_order
    from ddfilter_lite.direct.structure import regressor_inputs

    model = three_state()
    d = dataset(model, 250, 0.02 * np.eye(3), rng, u=rng.normal(size=(250, 1)))
    theta = steady_state_kalman(model).filter.theta + 0.05 * rng.normal(size=(3, 5))
    r, J, S2_forward, amax = _oe_kernel(theta, d.z, regressor_inputs(d), True, True, 2)
    assert r.shape == (249 * 3 + 2,) and J.shape == (249 * 3 + 2, 15) and not r[-2:].any() and not J[-2:].any()
    assert amax == np.max(np.abs(r))
    S2 = _oe_second_order(theta, r, J)
    np.testing.assert_allclose(S2, S2_forward, rtol=1e-10, atol=1e-12 * np.max(np.abs(S2_forward)))
    np.testing.assert_allclose(S2, S2.T, atol=1e-14 * np.max(np.abs(S2)))
    assert np.array_equal(oe_evaluate(theta, d, hessian=True)[2], S2)


def test_lyapunov_radius_hessian_and_barrier_curvature_match_finite_differences(rng):
    def barrier(th, hess=True):  # (b, row, hb or None) of the compiled barrier
        b, row, hb, has_hess = _barrier_kernel(np.ascontiguousarray(th), 3, 50.0, 0.9955, 0.9995, True, hess)
        return b, row, (hb if has_hess else None)

    for A in (0.3 * rng.normal(size=(3, 3)), np.array([[0.99, -0.3, -0.4], [0.0, 0.09, 0.0], [0.0, 0.75, 0.0]])):
        value, g, H = _lyapunov_hessian_kernel(np.ascontiguousarray(A), 0.9995)
        assert value == pytest.approx(lyapunov_radius(A), rel=1e-13)
        np.testing.assert_allclose(g, lyapunov_gradient(A), atol=1e-14)
        num = np.empty((9, 9))
        for j in range(9):
            E = np.zeros(9)
            E[j] = 1e-6
            E = E.reshape(3, 3)
            num[j] = ((lyapunov_gradient(A + E) - lyapunov_gradient(A - E)) / 2e-6).ravel()
        np.testing.assert_allclose(H, num, atol=1e-6 * max(1.0, np.max(np.abs(num))))
    # the barrier's second-order term b Hess(b), in the band (rho_L > 0.9955), against differences of its row
    theta = np.hstack([np.array([[0.9975, -0.3, -0.4], [0.0, 0.09, 0.0], [0.0, 0.75, 0.0]]), rng.normal(size=(3, 2))])
    b, row, hb = barrier(theta)
    assert 0.9955 < lyapunov_radius(theta[:, :3]) < 0.9995 and b > 0 and hb is not None
    # its Jacobian row against differences of the residual b itself: zero off A1, the barrier's slope on it
    np.testing.assert_allclose(row.reshape(3, 5), central_gradient(lambda th: barrier(th, hess=False)[0], theta, 1e-8),
                               rtol=1e-5, atol=1e-6 * np.max(np.abs(row)))
    num = np.empty((15, 15))
    for j in range(15):
        e = np.zeros(15)
        e[j] = 1e-7
        plus = barrier(theta + e.reshape(3, 5), hess=False)[1]
        minus = barrier(theta - e.reshape(3, 5), hess=False)[1]
        num[j] = b * (plus - minus) / 2e-7
    np.testing.assert_allclose(hb, num, rtol=1e-5, atol=1e-6 * np.max(np.abs(num)))
    assert barrier(np.hstack([0.5 * np.eye(3), np.ones((3, 2))]))[2] is None


def test_compiled_normal_equations_path_matches_the_svd_path():
    # a nonlinear problem with a large residual (exponential fit), Gauss-Newton and Newton models:
    # the compiled normal-equations path and the SVD path reach the same point and optimality
    t = np.linspace(0, 3, 40)
    y = 2.0 * np.exp(-1.3 * t) + 0.3 * np.sin(7 * t)

    def fun(x, jac, second=False):
        e = np.exp(-x[1] * t)
        r = x[0] * e - y
        if not jac:
            return r
        J = np.column_stack([e, -x[0] * t * e])
        if not second:
            return r, J
        S2 = np.array([[0.0, -(r * t * e).sum()], [-(r * t * e).sum(), (r * x[0] * t**2 * e).sum()]])
        return r, J, S2

    for second in (False, True):
        f = lambda x, jac, second=second: fun(x, jac, second)  # noqa: E731
        svd = levenberg_marquardt(f, [1.0, 0.5], gtol=1e-8)
        normal = levenberg_marquardt(f, [1.0, 0.5], gtol=1e-8, normal_equations=True)
        assert svd.converged and normal.converged
        np.testing.assert_allclose(normal.x, svd.x, rtol=1e-8)
        _, J = fun(normal.x, True)
        assert relative_offset(normal.residuals, J) <= 1e-8 and normal.optimality <= 1e-8


def _aerospace_replica(index):
    """The identification data of replica ``index`` of the multivariate Chapter 7 run (seed [2022, 7])."""
    from ddfilter_lite.comparison.montecarlo import replica_rngs

    spec = aerospace_experiment()
    tr, z = spec.simulate(replica_rngs([2022, 7], index + 1)[index])
    return IdentificationData(tr.y[: spec.n_id], z, tr.u[: spec.n_id])


@pytest.mark.parametrize("index", [309, 876])
def test_replicas_that_crawled_near_the_barrier_now_converge(index):
    # two replicas of the seeded Chapter 7 run whose fits stopped at the evaluation cap with the barrier
    # active (the Gauss-Newton model ignored the curvature of the barrier and of the data; 60000
    # evaluations did not suffice): now they converge, and first-order optimality is checked
    # here with the lfilter reference Jacobian on the level set of the Lyapunov radius

    d = _aerospace_replica(index)
    fit = fit_oe(d)
    assert fit.converged and fit.optimality <= OPTIMALITY_TOL and fit.constrained and fit.stable
    assert fit.n_iterations < 2000
    # The default fit stops as soon as its own relative offset is below OPTIMALITY_TOL, so a
    # recomputation with another Jacobian lands on either side of that tolerance depending on the
    # CPU's BLAS kernels (1.009e-5 under OpenBLAS's Haswell kernels for replica 876). The check is
    # made on the fit polished from there to a hundredth of the tolerance (about 8e-8 reached on
    # the Haswell and Prescott kernels), where the recomputation has a hundredfold margin.
    polished = fit_oe(d, init=fit.theta, gtol=OPTIMALITY_TOL / 100)
    assert polished.converged and polished.constrained and polished.stable
    # stationarity on the level set of the Lyapunov radius through the fit (free of the barrier's weight):
    # the data residuals are orthogonal to the model's tangent directions that keep rho_L fixed
    theta = polished.theta
    row = np.zeros((3, 5))
    # the gradient of rho_L by five-point differences (independent of the barrier's analytic gradient the fit
    # uses). The central stencil at h = 1e-7 rounded to ~1e-9, and that error in the tangent directions,
    # times the large data gradient along the normal, put the check at 4e-7 to 1e-6 (a use of 0.044 to 0.097,
    # moving with the BLAS kernel type); five points at h = 1e-4 put it at 1e-8 to 8e-8.
    row[:, :3] = five_point_gradient(lyapunov_radius, theta[:, :3], 1e-4)
    _, _, Vt = np.linalg.svd(row.reshape(1, -1))
    tangent = Vt[1:].T  # 14 directions with d rho_L = 0
    r = oe_residuals(theta, d).ravel()
    assert relative_offset(r, oe_jacobian(theta, d) @ tangent) <= OPTIMALITY_TOL
    # and the data alone are not stationary: the barrier holds the fit (its direction carries the gradient)
    assert relative_offset(r, oe_jacobian(theta, d)) > 10 * OPTIMALITY_TOL
