"""Chapter 4's numbered equations, each checked as the thesis prints it (the equation ledger, ``data/equations/ch04.json``).

Independent truths: for the correlation methods of Section 4.2.4, the system (3.1) and the
predictor (4.17) unrolled into affine maps of one Gaussian vector ``z = [x_0; w; v]`` over a
long window, so that every innovation covariance is exact (``L Sigma L'``) without the error
model (4.18) or any Lyapunov equation; for Section 4.2.2, impulse responses by simulation and
transfer functions by ``scipy.signal.lfilter``; for Section 4.2.5, the Euler step of the Lorenz
equations derived with sympy. An erratum's test shows the printed form failing by far more
than its tolerance and the corrected form holding (recorded with ``record_property`` for the
errata page).
"""

import numpy as np
import pytest
import scipy.linalg as sla
import sympy as sp
from scipy.signal import lfilter

from ddfilter_lite import thesis_data
from ddfilter_lite.direct.lorenz import lag_matrix, lorenz_step, simulate_lorenz
from ddfilter_lite.foundations.models import LinearStateSpace, simulate
from ddfilter_lite.standard.covariance import innovations, sample_autocovariances
from ddfilter_lite.standard.icm import innovation_autocovariances

EXACT = 1e-9      # exact linear algebra and the window's transient (0.6^120): achieved errors ~1e-14
FAILS = 1e-3      # a printed form counts as failing when it misses by more than this (achieved: 0.06 and up)


def gap(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


# ----------------------------------------------------------- 4.2.2 system identification
@pytest.fixture
def lti(rng):
    A = np.array([[0.6, 0.3], [-0.2, 0.5]])
    return A, rng.normal(size=(2, 1)), rng.normal(size=(1, 2))


def test_eq_4_2_impulse_response_sum_equals_the_simulated_output(lti, rng):
    A, B, C = lti
    n = 60
    u = rng.normal(size=n)
    x, y = np.zeros(2), np.zeros(n)
    for k in range(n):                          # x_0 = 0, no noise
        y[k] = (C @ x)[0]
        x = A @ x + B[:, 0] * u[k]
    H = lambda i: (C @ np.linalg.matrix_power(A, i - 1) @ B)[0, 0]      # H_i = C A^(i-1) B (Ho-Kalman)
    for k in range(n):
        assert abs(y[k] - sum(H(i) * u[k - i] for i in range(1, k + 1))) < EXACT   # (4.2), u = 0 before time 0


def test_eq_4_4_4_6_transfer_function_and_hankel_factorization(lti):
    A, B, C = lti
    H = lambda i: C @ np.linalg.matrix_power(A, i - 1) @ B
    for z in (1.5, -2.0, 1.2 * np.exp(0.7j)):                            # |z| above the spectral radius 0.55
        series = sum(H(i) * z ** (-i) for i in range(1, 400))             # (4.3)
        assert gap(series, C @ np.linalg.inv(z * np.eye(2) - A) @ B) < EXACT   # (4.4)
    p = 5
    hankel = np.block([[H(i + j + 1) for j in range(p)] for i in range(p)])     # (4.5), p x p blocks
    obs = np.vstack([C @ np.linalg.matrix_power(A, i) for i in range(p)])
    ctr = np.hstack([np.linalg.matrix_power(A, j) @ B for j in range(p)])
    assert gap(hankel, obs @ ctr) < EXACT                                   # (4.6)
    assert np.linalg.matrix_rank(hankel, tol=1e-10) == 2                    # rank = n_x


# polynomials in z^-1, monic denominators: the true system (4.8) and a wrong model (4.9)
A0, B0, C0 = [1.0, -0.7, 0.12], [0.0, 1.0, 0.5], [1.0, 0.4]
A1, B1, C1 = [1.0, -0.5], [0.0, 0.8], [1.0, -0.2, 0.3]


def _system(rng, n=400):
    u, eta = rng.normal(size=n), rng.normal(size=n)
    return u, eta, lfilter(B0, A0, u) + lfilter(C0, A0, eta)          # y = G0 u + H0 eta (4.8)


def _predictor(a, b, c, u, y):
    """(4.11) with G = b/a, H = c/a: y_hat = H^-1 G u + (1 - H^-1) y = (b/c) u + ((c - a)/c) y."""
    m = max(len(a), len(c))
    a, c = np.pad(a, (0, m - len(a))), np.pad(c, (0, m - len(c)))
    return lfilter(b, c, u) + lfilter(c - a, c, y)


def test_eq_4_11_the_predictor_is_one_step_ahead_and_returns_the_noise_at_the_truth(rng):
    u, eta, y = _system(rng)
    assert gap(y - _predictor(A0, B0, C0, u, y), eta) < EXACT          # at theta_0 the prediction error is eta
    k = 200
    y2 = y.copy()
    y2[k] += 1.0
    assert _predictor(A1, B1, C1, u, y2)[k] == _predictor(A1, B1, C1, u, y)[k]   # y_hat_(k|k-1) ignores y_k
    assert gap(_predictor(A1, B1, C1, u, y2)[k + 1], _predictor(A1, B1, C1, u, y)[k + 1]) > FAILS


def test_eq_4_12_prediction_error_of_a_wrong_model(rng):
    u, eta, y = _system(rng)
    eps = y - _predictor(A1, B1, C1, u, y)                                      # (4.12), left: y_k - y_hat
    # H^-1(theta) [ (G0 - G(theta)) u + H0 eta ], with H0 driving the system's noise eta as (4.8) does
    inner = lfilter(B0, A0, u) - lfilter(B1, A1, u) + lfilter(C0, A0, eta)
    assert gap(eps, lfilter(A1, C1, inner)) < EXACT


def test_eq_4_15_the_estimate_converges_to_the_best_model_of_4_16(record_property):
    # data y_k = e_k + c e_(k-1) (MA(1)); model y_hat = theta y_(k-1) (not in the family); l = eps^2
    c, n = 0.8, 1_000_000
    e = np.random.default_rng(415).normal(size=n + 1)
    y = e[1:] + c * e[:-1]
    theta_star = c / (1 + c**2)           # (4.16): argmin E[(y_k - theta y_(k-1))^2] = r(1) / r(0)
    theta_hat = y[1:] @ y[:-1] / (y[:-1] @ y[:-1])   # (4.13)-(4.14): the least-squares minimizer of V_N
    record_property("theta_gap", abs(theta_hat - theta_star))
    assert abs(theta_hat - theta_star) < 0.01          # standard error about 1e-3 (~ 1 / sqrt(N)); achieved 9e-6


# ------------------------------------------------- 4.2.4 correlation methods, brute force
class Window:
    """(3.1) with A, C, Q, R, G = I and the predictor (4.17) with gain L, unrolled over n steps."""

    def __init__(self, A, C, Q, R, L, n=80):
        nx, ny = A.shape[0], C.shape[0]
        nz = nx + n * nx + n * ny
        self.Sigma = sla.block_diag(np.eye(nx), *([Q] * n), *([R] * n))
        E = np.eye(nz)
        self.W = [E[nx + k * nx: nx + (k + 1) * nx] for k in range(n)]
        self.V = [E[nx + n * nx + k * ny: nx + n * nx + (k + 1) * ny] for k in range(n)]
        x, xp = E[:nx], np.zeros((nx, nz))                       # x_0 ~ N(0, I), x_hat_0^- = 0
        self.X, self.Xp, self.eps, self.Xf = [], [], [], []
        for k in range(n):
            y = C @ x + self.V[k]
            xf = xp + L @ (y - C @ xp)                            # (4.17a)
            self.X.append(x), self.Xp.append(xp), self.Xf.append(xf), self.eps.append(y - C @ xp)
            x, xp = A @ x + self.W[k], A @ xf                     # (3.1a); (4.17b) with u = 0
        self.n = n

    def cov(self, a, b):
        return a @ self.Sigma @ b.T


@pytest.fixture
def icm_system():
    A = np.array([[0.7, 0.2], [-0.1, 0.5]])
    C = np.array([[1.0, 0.3], [0.2, 1.0]])                  # n_y = n_x = 2: the printed Gamma is conformable
    Q = np.array([[0.4, 0.1], [0.1, 0.3]])
    R = np.array([[0.2, 0.05], [0.05, 0.1]])
    L = np.array([[0.5, 0.0], [0.1, 0.4]])
    A_bar = A - A @ L @ C
    assert np.max(np.abs(np.linalg.eigvals(A_bar))) < 0.6
    return A, C, Q, R, L, A_bar, Window(A, C, Q, R, L)


def test_eq_4_17_the_package_innovations_are_the_printed_predictor(rng):
    m = LinearStateSpace(A=[[0.7, 0.2], [-0.1, 0.5]], C=[[1.0, 0.3]], Q=0.3 * np.eye(2), R=[[0.2]], B=[[1.0], [0.5]],
                         x0_mean=[0.0, 0.0], P0=np.eye(2))
    L = np.array([[0.5], [0.2]])
    u = rng.normal(size=(50, 1))
    tr = simulate(m, 50, rng, u=u)
    xp, eps = np.zeros(2), []
    for k in range(50):
        eps.append(tr.y[k] - m.C @ xp)
        xf = xp + L @ (tr.y[k] - m.C @ xp)                    # (4.17a)
        xp = m.A @ xf + m.B @ u[k]                            # (4.17b)
    assert gap(innovations(m.A, m.C, L, tr.y, u=u, B=m.B), np.array(eps)) < EXACT


def test_eq_4_18b_4_19_4_20_the_innovation_acf_against_brute_force(icm_system):
    A, C, Q, R, L, A_bar, w = icm_system
    k = w.n - 1
    for j in range(w.n):
        delta = w.X[j] - w.Xp[j]
        assert gap(w.eps[j], C @ delta + w.V[j]) < EXACT                             # (4.18b)
    delta = w.X[k] - w.Xp[k]
    P_true = w.cov(delta, delta)                              # covariance of the state prediction error
    P = sla.solve_discrete_lyapunov(A_bar, A @ L @ R @ L.T @ A.T + Q)                # (4.20)
    assert gap(P, P_true) < EXACT
    P0 = C @ P @ C.T + R
    pkg = innovation_autocovariances(A, C, Q, R, L, 6)
    for tau in range(6):
        truth = w.cov(w.eps[k], w.eps[k - tau])                                       # E[eps_k eps_(k-tau)']
        printed = P0 if tau == 0 else C @ np.linalg.matrix_power(A_bar, tau - 1) @ A @ (P @ C.T - L @ P0)   # (4.19)
        assert gap(printed, truth) < EXACT
        assert gap(pkg[tau], truth) < EXACT


def test_eq_4_18a_4_23_the_printed_gamma_fails(icm_system, record_property):
    A, C, Q, R, L, A_bar, w = icm_system
    printed_G, corrected_G = np.hstack([np.eye(2), -A @ C]), np.hstack([np.eye(2), -A @ L])
    gaps = {}
    for name, Gam in (("printed", printed_G), ("corrected", corrected_G)):
        # (4.18a): delta_(k+1) - A_bar delta_k - Gamma [w_k; v_k], as affine maps of z
        gaps[name] = max(gap(w.X[j + 1] - w.Xp[j + 1], A_bar @ (w.X[j] - w.Xp[j]) + Gam @ np.vstack([w.W[j], w.V[j]]))
                         for j in range(w.n - 1))
    k = w.n - 1
    delta = w.X[k] - w.Xp[k]
    P_true = w.cov(delta, delta)
    QR = sla.block_diag(Q, R)
    P_printed = sla.solve_discrete_lyapunov(A_bar, printed_G @ QR @ printed_G.T)    # (4.23) with the printed Gamma
    P_corrected = sla.solve_discrete_lyapunov(A_bar, corrected_G @ QR @ corrected_G.T)
    record_property("printed_gap", min(gaps["printed"], gap(P_printed, P_true)))
    record_property("corrected_gap", max(gaps["corrected"], gap(P_corrected, P_true)))
    assert gaps["printed"] > FAILS and gap(P_printed, P_true) > FAILS
    assert gaps["corrected"] < EXACT and gap(P_corrected, P_true) < EXACT             # (4.23) with Gamma = [I, -A L]


def test_eq_4_24_the_vectorized_lyapunov_solution(icm_system):
    A, C, Q, R, L, A_bar, w = icm_system
    Gam = np.hstack([np.eye(2), -A @ L])
    vec = lambda M: M.reshape(-1, order="F")                                         # column-wise stacking
    P_s = np.linalg.solve(np.eye(4) - np.kron(A_bar, A_bar), np.kron(Gam, Gam) @ vec(sla.block_diag(Q, R)))
    delta = w.X[-1] - w.Xp[-1]
    assert gap(P_s, vec(w.cov(delta, delta))) < EXACT


def test_eq_4_22_the_printed_acf_has_one_a_too_many(icm_system, record_property):
    A, C, Q, R, L, A_bar, w = icm_system
    k = w.n - 1
    delta = w.X[k] - w.Xp[k]
    P = w.cov(delta, delta)
    Ab = lambda t: np.linalg.matrix_power(A_bar, t)
    printed, corrected = [], []
    for tau in range(1, 6):
        truth = w.cov(w.eps[k], w.eps[k - tau])
        printed.append(gap(C @ Ab(tau) @ A @ P @ C.T - C @ Ab(tau - 1) @ A @ L @ R, truth))     # (4.22) as printed
        corrected.append(gap(C @ Ab(tau) @ P @ C.T - C @ Ab(tau - 1) @ A @ L @ R, truth))
    assert gap(C @ P @ C.T + R, w.cov(w.eps[k], w.eps[k])) < EXACT                                # tau = 0 holds
    record_property("printed_gap", max(printed))
    record_property("corrected_gap", max(corrected))
    assert max(printed) > FAILS and max(corrected) < EXACT


def test_eq_4_21_4_25_the_printed_estimator_divides_by_one_term_too_few(icm_system, rng, record_property):
    A, C, Q, R, L, A_bar, w = icm_system
    first, i = 60, 6                 # innovations eps_0..eps_i taken from the window's stationary end
    eps = [w.eps[first + j] for j in range(i + 1)]
    worst_printed, worst_corrected = 0.0, 0.0
    for tau in range(i):
        truth = w.cov(w.eps[-1], w.eps[-1 - tau])
        total = sum(w.cov(eps[k], eps[k - tau]) for k in range(tau, i + 1))   # E of the sum over k = tau..i
        worst_printed = max(worst_printed, gap(total / (i - tau), truth) / np.max(np.abs(truth)))
        worst_corrected = max(worst_corrected, gap(total / (i - tau + 1), truth))
    # the package's estimator (5.43) divides by the number of terms: on a record it is the corrected form
    e = rng.normal(size=(i + 1, 2))
    ours = [sum(np.outer(e[k], e[k - tau]) for k in range(tau, i + 1)) / (i - tau + 1) for tau in range(i)]
    assert gap(sample_autocovariances(e, i), np.array(ours)) < EXACT
    record_property("printed_relative_bias", worst_printed)
    record_property("corrected_gap", worst_corrected)
    assert worst_printed > FAILS and worst_corrected < EXACT


# ------------------------------------------------------------ 4.2.5 the Lorenz example
def test_eq_4_26abc_the_step_is_the_euler_step_of_the_lorenz_equations(rng):
    x1, x2, x3, tau, sigma, rho, beta = sp.symbols("x1 x2 x3 tau sigma rho beta")
    field = [sigma * (x2 - x1), x1 * (rho - x3) - x2, x1 * x2 - beta * x3]         # the Lorenz equations
    printed = [(1 - tau * sigma) * x1 + tau * sigma * x2,                            # (4.26a)
               (1 - tau) * x2 - tau * x1 * x3 + tau * rho * x1,                      # (4.26b)
               (1 - tau * beta) * x3 + tau * x1 * x2]                                # (4.26c)
    for xi, f, p in zip((x1, x2, x3), field, printed, strict=True):
        assert sp.expand(xi + tau * f - p) == 0
    step = sp.lambdify((x1, x2, x3, tau, sigma, rho, beta), printed, "numpy")
    params = thesis_data.load("ch04_lorenz")["parameters"]
    X = rng.normal(scale=10.0, size=(20, 3))
    ours = np.array(step(X[:, 0], X[:, 1], X[:, 2], params["tau"], params["sigma"], params["rho"], params["beta"])).T
    assert gap(lorenz_step(X, **params), ours) < EXACT


def test_eq_4_26de_4_27_4_28_outputs_and_noise_levels_of_the_simulation():
    lorenz = thesis_data.load("ch04_lorenz")
    assert (lorenz["sd_v"], lorenz["sd_e"]) == (0.02, 20.0)                          # (4.27), (4.28) transcribed
    n = 5000
    d = simulate_lorenz(n, np.random.default_rng(426), burn_in=200)
    assert gap(d.z_true, d.x[:, 1] * d.x[:, 2]) < EXACT                               # (4.26e), noise-free part
    v, e = d.y - d.x[:, 0], d.z - d.z_true                                            # (4.26d), (4.26e)
    # the standard error of a sample standard deviation is sd / sqrt(2 n) = 1 %: 10 % is ten of them;
    # a mean's standard error is sd / sqrt(n): the bound is ten of them
    assert abs(v.std() / 0.02 - 1) < 0.1 and abs(e.std() / 20.0 - 1) < 0.1
    assert abs(v.mean()) < 10 * 0.02 / np.sqrt(n) and abs(e.mean()) < 10 * 20.0 / np.sqrt(n)


def test_eq_4_33_4_34_regressors_are_the_lagged_samples(rng):
    s = rng.normal(size=30)
    for n_lags in (1, 3, 5):
        rows = lag_matrix(s, n_lags)
        for row, k in zip(rows, range(n_lags - 1, 30), strict=True):
            assert gap(row, [s[k - j] for j in range(n_lags)]) == 0                   # [s_k, s_(k-1), .., s_(k-n+1)]


def test_eq_4_31_4_35_a_network_fed_z_k_reads_off_the_answer(record_property):
    d = simulate_lorenz(4000, np.random.default_rng(431), burn_in=500)
    z = d.z
    sig = lambda x: 2 / (1 + np.exp(-2 * x))                                           # (4.36) as printed
    b = 1e-6       # one neuron, beta picking z_k out of Z_k: alpha sigma(b z_k) + zeta with alpha = 1/b, zeta = -1/b
    trivial = sig(b * z) / b - 1 / b                                                   # (4.35) with r = 1
    rmse = np.sqrt(np.mean((trivial - z) ** 2))
    record_property("trivial_member_rmse", rmse)
    record_property("noise_floor_sd_e", 20.0)
    # a member of the printed family returns the desired variable itself: its "error" is far below the
    # noise floor sd(e) = 20 that no filter of Y_k, U_k can beat (4.28)
    assert rmse < FAILS * 20.0


def test_eq_4_36_the_printed_activation_is_one_plus_tanh(record_property):
    x = sp.symbols("x", real=True)
    printed = 2 / (1 + sp.exp(-2 * x))
    corrected = 2 / (1 + sp.exp(-2 * x)) - 1
    diff_printed = sp.simplify((printed - sp.tanh(x)).rewrite(sp.exp))
    diff_corrected = sp.simplify((corrected - sp.tanh(x)).rewrite(sp.exp))
    record_property("printed_minus_tanh", str(diff_printed))
    record_property("corrected_minus_tanh", str(diff_corrected))
    assert diff_printed == 1 and diff_corrected == 0
    assert printed.subs(x, 0) == 1 and sp.tanh(x).subs(x, 0) == 0                    # sigma(0) = 1: not centred
