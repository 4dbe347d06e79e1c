"""The RTS smoother and Table 3.1's densities against brute-force Gaussian conditioning (Appendix A)."""

import numpy as np
import pytest
import scipy.linalg as sla

from ddfilter_lite.foundations.densities import brute_force_density, table_3_1
from ddfilter_lite.foundations.kalman import kalman_filter
from ddfilter_lite.foundations.models import LinearStateSpace, random_model, simulate
from ddfilter_lite.foundations.smoother import joint_smoothing_covariance, rts_smoother


def _close(a, b, rel=1e-9):
    np.testing.assert_allclose(a, b, rtol=rel, atol=rel * max(1.0, np.max(np.abs(b))))


def reference_smoother(model, kf):
    """The backward pass as it was before its compiled kernel: LAPACK's Cholesky solve at every step."""
    n, nx = kf.x_filt.shape
    xs, Ps = kf.x_filt.copy(), kf.P_filt.copy()
    J = np.empty((max(n - 1, 0), nx, nx))
    for k in range(n - 2, -1, -1):
        A = model.at(k)[0]
        J[k] = sla.cho_solve(sla.cho_factor(kf.P_pred[k + 1]), A @ kf.P_filt[k]).T
        xs[k] = kf.x_filt[k] + J[k] @ (xs[k + 1] - kf.x_pred[k + 1])
        P = kf.P_filt[k] + J[k] @ (Ps[k + 1] - kf.P_pred[k + 1]) @ J[k].T
        Ps[k] = 0.5 * (P + P.T)
    return xs, Ps, J


@pytest.mark.parametrize("time_varying", [False, True], ids=["invariant", "time-varying"])
@pytest.mark.parametrize("seed", range(4))
def test_compiled_backward_pass_equals_the_step_by_step_rts_recursion_to_1e_12(seed, time_varying):
    rng = np.random.default_rng(100 + seed)
    nx, ny, nu, n = int(rng.integers(1, 5)), int(rng.integers(1, 3)), int(rng.integers(0, 2)), 120
    model = random_model(nx, ny, nu, rng)
    if time_varying:
        As = np.stack([model.A * (1 + 0.2 * np.sin(0.1 * k)) for k in range(n)])
        model = LinearStateSpace(As, model.C, model.Q, model.R, B=model.B, x0_mean=model.x0_mean, P0=model.P0)
    u = rng.normal(size=(n, nu)) if nu else None
    y = simulate(model, n, rng, u=u).y
    sm = rts_smoother(model, y, u)
    for got, want in zip((sm.x_smooth, sm.P_smooth, sm.J), reference_smoother(model, sm.filtered)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * max(1.0, np.max(np.abs(want))))
    np.testing.assert_array_equal(sm.P_smooth, np.swapaxes(sm.P_smooth, 1, 2))
    again = rts_smoother(model, y, u)
    for got, want in zip((again.x_smooth, again.P_smooth, again.J), (sm.x_smooth, sm.P_smooth, sm.J)):
        np.testing.assert_array_equal(got, want)   # the same bits on every run


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_smoothed_marginals_and_joint_equal_brute_force(seed):
    rng = np.random.default_rng(seed)
    model = random_model(3, 2, 1, rng)
    n = 9
    u = rng.normal(size=(n, 1))
    y = simulate(model, n, rng, u=u).y
    sm = rts_smoother(model, y, u)
    for k in range(n):
        m, c = brute_force_density(model, y, u, (k,), n - 1)
        _close(sm.x_smooth[k], m)
        _close(sm.P_smooth[k], c)
    m, c = brute_force_density(model, y, u, tuple(range(2, 7)), n - 1)
    _close(sm.x_smooth[2:7].ravel(), m)
    _close(joint_smoothing_covariance(sm, 2, 6), c)


def test_time_varying_model_is_smoothed_exactly():
    rng = np.random.default_rng(5)
    n = 7
    As = np.stack([np.array([[0.9 * np.cos(0.3 * k), 0.2], [-0.1, 0.7]]) for k in range(n)])
    Cs = np.stack([np.array([[1.0, 0.5 * k / n]]) for k in range(n)])
    model = LinearStateSpace(As, Cs, 0.3 * np.eye(2), [[0.4]], x0_mean=[1.0, 0.0], P0=2 * np.eye(2))
    y = simulate(model, n, rng).y
    sm = rts_smoother(model, y)
    m, c = brute_force_density(model, y, None, tuple(range(n)), n - 1)
    _close(sm.x_smooth.ravel(), m)
    _close(joint_smoothing_covariance(sm, 0, n - 1), c)


def test_smoothing_ends_where_filtering_ends_and_never_knows_less():
    rng = np.random.default_rng(3)
    model = random_model(2, 1, 0, rng)
    y = simulate(model, 30, rng).y
    sm, kf = rts_smoother(model, y), kalman_filter(model, y)
    _close(sm.x_smooth[-1], kf.x_filt[-1], rel=1e-15)
    for k in range(30):    # P_(k|k) - P_(k|N) is positive semidefinite: more data, less uncertainty
        assert np.linalg.eigvalsh(kf.P_filt[k] - sm.P_smooth[k]).min() > -1e-12


@pytest.mark.parametrize("k,T,lag", [(0, 1, 1), (4, 2, 3), (6, 3, 7), (8, 1, 2)])
def test_every_row_of_table_3_1_equals_brute_force(k, T, lag):
    rng = np.random.default_rng(11)
    model = random_model(2, 1, 1, rng)
    n = 10
    u = rng.normal(size=(n, 1))
    y = simulate(model, n, rng, u=u).y
    rows = table_3_1(model, y, u, k=k, T=T, lag=lag)
    assert [r.aim for r in rows] == ["marginal filtering", "joint filtering", "prediction", "fixed-step prediction",
                                     "marginal smoothing", "joint smoothing", "fixed-lag smoothing"]
    for row in rows:
        m, c = brute_force_density(model, y, u, row.times, row.given)
        _close(row.mean, m)
        _close(row.cov, c)
    assert rows[3].times == (k + T,) and rows[6].times == tuple(range(k - lag + 1, k + 1))


def test_smoothed_errors_have_the_smoothed_covariance_monte_carlo():
    # a second, sampling check: over many records the error x_k - x_(k|N) has covariance P_(k|N)
    rng = np.random.default_rng(21)
    model = LinearStateSpace([[0.95]], [[1.0]], [[0.5]], [[2.0]], x0_mean=[0.0], P0=[[1.0]])
    n, runs, k = 20, 2000, 10
    err = np.empty(runs)
    for i in range(runs):
        tr = simulate(model, n, rng)
        err[i] = tr.x[k, 0] - rts_smoother(model, tr.y).x_smooth[k, 0]
    P = rts_smoother(model, tr.y).P_smooth[k, 0, 0]   # the covariance does not depend on the data
    se = P * np.sqrt(2 / (runs - 1))                   # standard error of a Gaussian sample variance
    assert abs(err.var(ddof=1) - P) < 4 * se
    assert abs(err.mean()) < 4 * np.sqrt(P / runs)


def test_bad_arguments_are_named():
    rng = np.random.default_rng(0)
    model = random_model(2, 1, 0, rng)
    y = simulate(model, 6, rng).y
    with pytest.raises(ValueError, match=r"k must satisfy 0 <= k < N - 1 = 5"):
        table_3_1(model, y, k=5)
    with pytest.raises(ValueError, match=r"T must satisfy 1 <= T and k \+ T <= N - 1 = 5; got T = 4"):
        table_3_1(model, y, k=2, T=4)
    with pytest.raises(ValueError, match=r"lag must satisfy 1 <= lag <= k \+ 1 = 3; got 4"):
        table_3_1(model, y, k=2, lag=4)
    with pytest.raises(TypeError, match="k must be an integer"):
        table_3_1(model, y, k=2.0)
    with pytest.raises(ValueError, match=r"y must have shape \(N, 1\)"):
        rts_smoother(model, y.ravel())
    singular = LinearStateSpace([[1.0]], [[1.0]], [[0.0]], [[1.0]], x0_mean=[0.0], P0=[[0.0]])
    with pytest.raises(ValueError, match="P_\\(k\\+1\\|k\\) at k = 3 is singular"):
        rts_smoother(singular, np.zeros((5, 1)))
