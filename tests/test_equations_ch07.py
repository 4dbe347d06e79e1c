"""The numbered equations of Chapter 7, each as printed, against an independent truth.

One test per equation number (``test_eq_7_20`` checks (7.20)); the registry
``data/equations/ch07.json`` links each number to its test. The settings (7.2), (7.5), (7.6),
(7.21), (7.23) are held to the printed numbers, typed here from the thesis, and to simulations
of the package's experiments; the parameters of the three solutions (7.8), (7.11), (7.14) to a
sympy solution of the scalar DARE and to the filters the package fits; the filtering equations
(7.19), (7.24) to the Kalman filter and to Gaussian conditioning; the fit (7.20), (7.25) to its
formula written out. The printed transposes of theta (7.8b-c, 7.11b-c, 7.14b, 7.18) make the
product theta Phi_k of (7.19b) and (7.24b) undefined; those tests compute both forms.
"""

import functools

import numpy as np
import pytest
import sympy as sp
from scipy.signal import lfilter

from ddfilter_lite.comparison.experiments import aerospace_experiment, univariate_experiment
from ddfilter_lite.comparison.metrics import filter_fit, nrmse_fit, snr
from ddfilter_lite.direct import fit_oe
from ddfilter_lite.foundations.gaussian import condition, stacked_moments
from ddfilter_lite.foundations.kalman import kalman_filter, steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace, desired_variable, simulate
from ddfilter_lite.standard.solution import standard_solution

EXACT = 1e-9
EXPERIMENTS = ("E1", "E2", "E3", "E4", "E5", "E6")


def close(a, b, tol=EXACT):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and np.max(np.abs(a - b)) <= tol * max(1.0, np.max(np.abs(b)))


# -- (7.1): the system with input ----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def aero():
    """One record of the aerospace experiment (7.21)-(7.23) with its identification set."""
    e = aerospace_experiment()
    data, tr = e.identification(np.random.default_rng(721))
    return e, data, tr


def test_eq_7_1a(aero):
    e, _, tr = aero
    m = e.model
    assert close(tr.x[1:], tr.x[:-1] @ m.A.T + e.u[:-1] @ m.B.T + tr.w[:-1])


def test_eq_7_1b():
    rng = np.random.default_rng(71)
    m = LinearStateSpace([[0.5, 0.1], [0.0, 0.7]], [[1.0, 2.0]], np.eye(2), [[0.5]], B=[[1.0], [0.0]], D=[[0.3]],
                         x0_mean=np.zeros(2), P0=np.eye(2))
    u = rng.normal(size=(500, 1))
    tr = simulate(m, 500, rng, u=u)
    assert close(tr.y, tr.x @ m.C.T + u @ m.D.T + tr.v)


def test_eq_7_1c(aero):
    e, data, tr = aero
    assert data.z.shape == (e.n_id, 3) and np.max(np.abs(data.z - tr.x[:e.n_id])) > 0  # z on k <= N_ID only
    big = desired_variable(np.zeros((20_000, 3)), e.Sigma_e, np.random.default_rng(711))  # z - x = e
    assert np.max(np.abs(np.cov(big.T) - e.Sigma_e)) < 0.01                # achieved 0.0004
    assert np.max(np.abs(big[1:].T @ big[:-1] / len(big))) < 0.01          # white: achieved 0.0004


# -- (7.2)-(7.6): the univariate example and its experiments ------------------------------------------------

def test_eq_7_2a():
    assert all(univariate_experiment(n).model.A[0, 0] == 0.8 for n in EXPERIMENTS)


def test_eq_7_2b():
    assert all(univariate_experiment(n).model.B.size == 0 and univariate_experiment(n).u is None for n in EXPERIMENTS)


def test_eq_7_2c():
    assert all(univariate_experiment(n).model.C[0, 0] == 3.0 for n in EXPERIMENTS)


def test_eq_7_2d():
    assert all(not np.any(univariate_experiment(n).model.D) for n in EXPERIMENTS)


@pytest.fixture(scope="module")
def e3_record():
    e = univariate_experiment("E3")
    data, tr = e.identification(np.random.default_rng(73))
    return e, data, tr


def test_eq_7_3a(e3_record):
    _, _, tr = e3_record
    assert close(tr.x[1:], 0.8 * tr.x[:-1] + tr.w[:-1])


def test_eq_7_3b(e3_record):
    _, _, tr = e3_record
    assert close(tr.y, 3.0 * tr.x + tr.v)


def test_eq_7_3c(e3_record):
    e, data, tr = e3_record
    err = data.z - tr.x[:e.n_id]
    # e_k white with variance Sigma_e (Table 7.1 read as a standard deviation: 0.05265^2); 6000 samples
    assert abs(err.var() / 0.05265**2 - 1) < 0.2                           # achieved 0.017
    assert abs(np.mean(err[1:] * err[:-1]) / err.var()) < 0.2              # lag-1 correlation, achieved 0.003


def _snr_printed(signal, noise, i):
    """(7.4) exactly as printed: the sums run over k but their terms carry the index i."""
    n = len(signal)
    num = sum(signal[i] ** 2 for _k in range(1, n + 1)) / n
    den = n / sum(noise[i] ** 2 for _k in range(1, n + 1))
    return float(num * den)


def test_eq_7_4a(e3_record, record_property):
    e, _, tr = e3_record
    cx, v = 3.0 * tr.x[-4000:, 0], tr.v[-4000:, 0]
    corrected = (np.sum(cx**2) / 4000) * (4000 / np.sum(v**2))           # the sums over i = 1..N_VL
    assert corrected == pytest.approx(snr(cx, v)[0], rel=1e-12)
    truth = 9.0 * (e.model.Q[0, 0] / (1 - 0.64)) / e.model.R[0, 0]        # E[(Cx)^2] / E[v^2]
    assert abs(corrected / truth - 1) < 0.45                              # achieved 0.045 (4000 samples)
    printed = [_snr_printed(cx, v, i) for i in (0, 1, 2)]                # one sample's ratio, whatever i is
    record_property("printed_relative_error", float(max(abs(p / truth - 1) for p in printed)))
    record_property("corrected_relative_error", float(abs(corrected / truth - 1)))
    assert max(abs(p / truth - 1) for p in printed) > 0.5      # achieved 0.99


def test_eq_7_4b(e3_record, record_property):
    e, data, tr = e3_record
    x, err = tr.x[:e.n_id, 0], (data.z - tr.x[:e.n_id])[:, 0]
    corrected = (np.sum(x**2) / len(x)) * (len(x) / np.sum(err**2))
    assert corrected == pytest.approx(snr(x, err)[0], rel=1e-12)
    truth = (e.model.Q[0, 0] / (1 - 0.64)) / e.Sigma_e[0, 0]
    assert abs(corrected / truth - 1) < 0.45                              # achieved 0.045 (6000 samples)
    printed = [_snr_printed(x, err, i) for i in (0, 1, 2)]
    record_property("printed_relative_error", float(max(abs(p / truth - 1) for p in printed)))
    record_property("corrected_relative_error", float(abs(corrected / truth - 1)))
    assert max(abs(p / truth - 1) for p in printed) > 0.5      # achieved 126


def _setting(name, n, n_id):
    e = univariate_experiment(name)
    assert (e.n, e.n_id, e.n_vl) == (n, n_id, n - n_id)
    data, tr = e.identification(np.random.default_rng(75))
    assert tr.x.shape == (n, 1) and data.z.shape == (n_id, 1)
    return e, data, tr


def test_eq_7_5a():
    _, _, tr = _setting("E1", 10000, 6000)
    assert close(tr.x[1:], 0.8 * tr.x[:-1] + tr.w[:-1])


def test_eq_7_5b():
    _, _, tr = _setting("E1", 10000, 6000)
    assert close(tr.y, 3.0 * tr.x + tr.v)


def test_eq_7_5c():
    e, data, tr = _setting("E1", 10000, 6000)
    assert abs((data.z - tr.x[:6000]).var() / e.Sigma_e[0, 0] - 1) < 0.2  # achieved 0.008


def test_eq_7_6a():
    _, _, tr = _setting("E4", 4200, 200)
    assert close(tr.x[1:], 0.8 * tr.x[:-1] + tr.w[:-1])


def test_eq_7_6b():
    _, _, tr = _setting("E4", 4200, 200)
    assert close(tr.y, 3.0 * tr.x + tr.v)


def test_eq_7_6c():
    _, data, tr = _setting("E4", 4200, 200)
    assert np.max(np.abs(data.z - tr.x[:200])) > 0   # measured with noise, on the first 200 samples only


# -- (7.8)-(7.18): the parameters of the three solutions ------------------------------------------------------

@functools.lru_cache(maxsize=1)
def _scalar_dare_roots():
    """The roots in P of the scalar DARE P = a^2 P + q - a^2 P^2 c^2 / (c^2 P + r), solved by sympy."""
    P, a, c, q, r = sp.symbols("P a c q r")
    num = sp.numer(sp.together(a**2 * P + q - a**2 * P**2 * c**2 / (c**2 * P + r) - P))
    return (a, c, q, r), list(sp.roots(sp.Poly(sp.expand(num), P)))


def _scalar_theta(a, c, q, r):
    """[(1 - K c) a, K] with K = P c / (c^2 P + r) and P the positive root of the scalar DARE."""
    symbols, roots = _scalar_dare_roots()
    values = dict(zip(symbols, (float(a), float(c), float(q), float(r))))
    p = max(float(sp.re(root.subs(values).evalf(30))) for root in roots)
    K = p * c / (c**2 * p + r)
    return np.array([(1 - K * c) * a, K])


def _phi(zprev, y):
    return np.array([[zprev], [y]])  # [z_(k-1|k-1); y_k], 2 x 1 (the text after 7.19)


def _printed_vs_row(theta_values, flt, y, record_property):
    """The printed column theta (2 x 1) cannot multiply Phi_k (2 x 1); the row [theta_1, theta_2] gives the filter."""
    column = np.asarray(theta_values, dtype=float).reshape(2, 1)
    z = flt.apply(y)
    with pytest.raises(ValueError):
        _ = column @ _phi(z[9, 0], y[10, 0])
    row_gap = float(np.max(np.abs((column.T @ _phi(z[9, 0], y[10, 0]))[0] - z[10])))
    record_property("printed_shape", "2x1, times Phi_k 2x1 in (7.19b): undefined")
    record_property("row_form_gap", row_gap)
    return row_gap < 1e-12


def test_eq_7_8a():
    # the Baseline's theta is theta_0 of the true system: the steady-state Kalman filter of the model
    for name in EXPERIMENTS:
        m = univariate_experiment(name).model
        assert close(steady_state_kalman(m).filter.theta[0], _scalar_theta(0.8, 3.0, m.Q[0, 0], m.R[0, 0]))


def test_eq_7_8b(e3_record, record_property):
    e, _, tr = e3_record
    flt = steady_state_kalman(e.model).filter
    assert _printed_vs_row([flt.A1[0, 0], flt.By0[0, 0]], flt, tr.y, record_property)


def test_eq_7_8c(e3_record, record_property):
    e, _, tr = e3_record
    m = e.model
    ss = steady_state_kalman(m)
    values = [(1 - ss.K[0, 0] * 3.0) * 0.8, ss.K[0, 0]]
    assert close(values, _scalar_theta(0.8, 3.0, m.Q[0, 0], m.R[0, 0]))
    assert _printed_vs_row(values, ss.filter, tr.y, record_property)


def _theta_shape_check(theta):
    assert theta.shape == (1, 1 + 1 + 0)   # n_x (n_x + n_y + n_u) with n_x = n_y = 1, n_u = 0


def test_eq_7_9():
    assert all(univariate_experiment(n).model.nu == 0 for n in EXPERIMENTS)
    _theta_shape_check(steady_state_kalman(univariate_experiment("E1").model).filter.theta)


def test_eq_7_10():
    assert all((univariate_experiment(n).model.nx, univariate_experiment(n).model.ny) == (1, 1) for n in EXPERIMENTS)


@pytest.fixture(scope="module")
def e1_solutions():
    e = univariate_experiment("E1")
    data, tr = e.identification(np.random.default_rng(711))
    return e, data, tr, standard_solution(data), fit_oe(data)


def test_eq_7_11c(e1_solutions, record_property):
    e, _, tr, sol, _ = e1_solutions
    a, c, q, r = sol.A[0, 0], sol.C[0, 0], sol.Q[0, 0], sol.R[0, 0]
    expected = _scalar_theta(a, c, q, r)   # from the solution's own A_hat, C_hat, Q_hat, R_hat
    assert close(sol.filter.theta[0], expected, 1e-8)
    assert _printed_vs_row(expected, sol.filter, tr.y, record_property)


def test_eq_7_11b(e1_solutions, record_property):
    *_, tr, sol, _ = e1_solutions
    assert _printed_vs_row(sol.filter.theta[0], sol.filter, tr.y, record_property)


def test_eq_7_12(e1_solutions):
    sol = e1_solutions[3]
    assert sol.B.shape == (1, 0) and sol.filter.Bu1.shape == (1, 0)
    _theta_shape_check(sol.filter.theta)


def test_eq_7_13(e1_solutions):
    sol = e1_solutions[3]
    assert sol.A.shape == (1, 1) and sol.C.shape == (1, 1) and sol.filter.A1.shape == sol.filter.By0.shape == (1, 1)


def test_eq_7_14b(e1_solutions, record_property):
    *_, tr, _, fit = e1_solutions
    assert _printed_vs_row(fit.theta[0], fit.filter, tr.y, record_property)


def test_eq_7_15(e1_solutions):
    fit = e1_solutions[4]
    assert fit.filter.nu == 0
    _theta_shape_check(fit.theta)


def test_eq_7_16(e1_solutions):
    fit = e1_solutions[4]
    assert fit.filter.nz == fit.filter.ny == 1


def test_eq_7_17(e3_record, record_property):
    e, _, tr = e3_record
    flt = steady_state_kalman(e.model).filter
    th1, th2 = flt.A1[0, 0], flt.By0[0, 0]
    printed = lfilter([th2], [1.0, th1], tr.y[:, 0])    # theta_2 / (1 + theta_1 z^-1)
    corrected = lfilter([th2], [1.0, -th1], tr.y[:, 0])  # theta_2 / (1 - theta_1 z^-1)
    reference = flt.apply(tr.y)[:, 0]
    record_property("printed_gap", float(np.max(np.abs(printed - reference))))
    record_property("corrected_gap", float(np.max(np.abs(corrected - reference))))
    assert np.max(np.abs(printed - reference)) > 0.01   # achieved 0.18
    assert close(corrected, reference)


def test_eq_7_18(e3_record, record_property):
    e, _, tr = e3_record
    flt = steady_state_kalman(e.model).filter
    assert flt.theta.shape == (1, 2)                     # the package's theta: a row, so that theta Phi_k is defined
    assert _printed_vs_row(flt.theta[0], flt, tr.y, record_property)


# -- (7.19)-(7.25): filtering the validation set and scoring it ------------------------------------------------

def test_eq_7_19a():
    e = univariate_experiment("E5")
    m = LinearStateSpace(e.model.A, e.model.C, e.model.Q, e.model.R, x0_mean=[0.0], P0=[[1.0]])
    rng = np.random.default_rng(719)
    n, k = 8, 6
    y = simulate(m, n, rng).y
    kf = kalman_filter(m, y)
    x = np.zeros(n)
    x[0] = kf.x_filt[0, 0]
    for j in range(1, n):   # as printed, with the time-varying gains K_k
        x[j] = (1 - kf.K[j, 0, 0] * 3.0) * 0.8 * x[j - 1] + kf.K[j, 0, 0] * y[j, 0]
    assert close(x, kf.x_filt[:, 0])
    mean, cov = stacked_moments(m, n)    # and E[x_k | y_0..y_k] by Gaussian conditioning
    mk, _ = condition(mean, cov, np.arange(n, n + k + 1), y[:k + 1, 0])
    assert close(x[k], mk[k])


def _validation_loop(theta, y, u, n_id):
    """z_(k|k) = theta Phi_k for k = N_ID..N, from z = 0 at the start, Phi_k = [z_(k-1|k-1); y_k; u_(k-1)]."""
    nx = theta.shape[0]
    z = np.zeros((len(y), nx))
    prev = np.zeros(nx)
    for k in range(n_id, len(y)):
        phi = np.concatenate([prev, y[k], u[k - 1] if u is not None else np.zeros(0)])[:, None]
        z[k] = (theta @ phi)[:, 0]
        prev = z[k]
    return z[n_id:]


def test_eq_7_19b(e3_record):
    e, _, tr = e3_record
    flt = steady_state_kalman(e.model).filter
    z = _validation_loop(flt.theta, tr.y, None, e.n_id)
    assert close(z, flt.apply(tr.y[e.n_id:]))
    assert filter_fit(flt, tr.y, tr.x, e.n_id, restart=True)[0] == pytest.approx(nrmse_fit(tr.x[e.n_id:], z)[0],
                                                                                  rel=1e-10)


def _fit_printed(z, zhat):
    return (1 - np.linalg.norm(z - zhat) / np.linalg.norm(z - z.mean())) * 100


def test_eq_7_20():
    rng = np.random.default_rng(720)
    z = rng.normal(size=500)
    zhat = z + 0.3 * rng.normal(size=500)
    assert nrmse_fit(z, zhat)[0] == pytest.approx(_fit_printed(z, zhat), rel=1e-12)
    assert _fit_printed(z, z) == 100.0 and abs(_fit_printed(z, np.full(500, z.mean()))) < 1e-12


def test_eq_7_21():
    m = aerospace_experiment().model   # the printed numbers, typed from (7.21)
    assert close(m.A, [[0.9944, -0.1203, -0.4302], [0.0017, 0.9902, -0.0747], [0, 0.8187, 0]], 0)
    assert close(m.B, [[1], [1], [1]], 0) and close(m.C, [[0, 3, 0]], 0) and not np.any(m.D)
    assert close(m.Q, 0.01 * np.eye(3), 0) and close(m.R, [[0.01]], 0)


def test_eq_7_22a(aero):
    e, _, tr = aero
    assert close(tr.x[1:], tr.x[:-1] @ e.model.A.T + e.u[:-1] @ e.model.B.T + tr.w[:-1])


def test_eq_7_22b(aero):
    e, _, tr = aero
    assert close(tr.y, tr.x @ e.model.C.T + tr.v)


def test_eq_7_22c(aero):
    e, data, tr = aero
    err = data.z - tr.x[:e.n_id]
    assert data.z.shape == (200, 3) and np.max(np.abs(err)) > 0
    assert np.max(np.abs(np.cov(err.T) - e.Sigma_e)) < 0.04   # 200 samples: achieved 0.004


def test_eq_7_23():
    e = aerospace_experiment()
    assert close(e.Sigma_e, 0.04 * np.eye(3), 0)
    big = desired_variable(np.zeros((20_000, 3)), e.Sigma_e, np.random.default_rng(723))
    assert np.max(np.abs(big.mean(axis=0))) < 0.025           # mu_e = 0: achieved 0.0024 (standard error 0.0014)


def test_eq_7_24a(aero):
    e, _, tr = aero
    m = e.model
    kf = kalman_filter(m, tr.y[:300], e.u[:300])
    I = np.eye(3)
    x = kf.x_filt
    for k in range(1, 300):   # as printed, with the time-varying gains K_k and the input
        K = kf.K[k]
        assert close((I - K @ m.C) @ m.A @ x[k - 1] + K @ tr.y[k] + (I - K @ m.C) @ m.B @ e.u[k - 1], x[k])


def test_eq_7_24b(aero):
    # Phi_k = [z_(k-1|k-1); y_k; u_(k-1)] as (6.38) and (7.24a) have it; the text after (7.24) lists y_(k-1)
    # as the third block (an erratum of the text, on the errata page); the check follows the equations
    e, _, tr = aero
    flt = steady_state_kalman(e.model).filter
    z = _validation_loop(flt.theta, tr.y, e.u, e.n_id)
    assert close(z, flt.apply(tr.y[e.n_id:], e.u[e.n_id:], u_prev=e.u[e.n_id - 1]))
    assert close(filter_fit(flt, tr.y, tr.x, e.n_id, u=e.u, restart=True), nrmse_fit(tr.x[e.n_id:], z), 1e-10)


def test_eq_7_25(aero):
    e, _, tr = aero
    zhat = steady_state_kalman(e.model).filter.apply(tr.y, e.u)
    printed = [_fit_printed(tr.x[:, i], zhat[:, i]) for i in range(3)]   # per component of z
    assert close(nrmse_fit(tr.x, zhat), printed, 1e-12)
