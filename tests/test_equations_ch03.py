"""Chapter 3's numbered equations, each checked as the thesis prints it (the equation ledger, ``data/equations/ch03.json``).

The independent truth is brute force: every state, noise and reading of the linear-Gaussian
model (3.1) is an affine function of one Gaussian vector ``z = [x_0; w_0..w_(n-1); v_0..v_n]``
with block-diagonal covariance (Assumptions 3.1-3.5), built here by iterating (3.1) and nothing
else. Expectations of products are then exact (``E[a b'] = L_a Sigma L_b' + m_a m_b'``) and any
density of the thesis is a Gaussian density of stacked pieces of ``z``, conditioned by the Schur
complement written below; none of it calls the package. The printed forms are transcribed close
to their LaTeX and compared with that truth; an erratum's test shows the printed form failing
by far more than its tolerance and the corrected form holding (recorded with
``record_property`` for the errata page).

As in the thesis, the readings of Section 3.2 start at ``y_1`` (``Y_k = y_(1:k)``), Section
3.1.5 sets ``B_k = 0`` ("the deterministic sub-system is not considered") and Section 3.1.3
sets ``D = 0``.
"""

import numpy as np
import pytest
import sympy as sp
from scipy import stats

from ddfilter_lite.foundations.gaussian import transition_matrix
from ddfilter_lite.foundations.kalman import KalmanFilter, kalman_filter
from ddfilter_lite.foundations.models import LinearStateSpace, simulate, simulate_many
from ddfilter_lite.foundations.moment_checks import simulate_many_noise

EXACT = 1e-9          # identities of exact linear algebra: achieved errors are ~1e-14
QUAD = 1e-7           # trapezoid quadrature of smooth Gaussians on a wide fine grid: achieved ~1e-12
FAILS = 1e-2          # a printed form counts as failing when it misses by more than this


# ---------------------------------------------------------------------------- brute-force truth
class Affine:
    """``L z + c`` for the model's Gaussian vector ``z``."""

    __array_ufunc__ = None    # ``matrix @ Affine`` goes to __rmatmul__

    def __init__(self, L, c):
        self.L, self.c = np.atleast_2d(L), np.asarray(c, dtype=float)

    def __add__(self, other):
        return Affine(self.L + other.L, self.c + other.c)

    def __sub__(self, other):
        return Affine(self.L - other.L, self.c - other.c)

    def __rmatmul__(self, M):
        return Affine(M @ self.L, M @ self.c)


class Model:
    """A random time-varying model (3.1) unrolled into affine maps of ``z`` for k = 0..n."""

    def __init__(self, rng, n=5, nx=3, nw=3, ny=2, nu=1, with_input=True, first_y=1):
        self.n, self.nx, self.ny = n, nx, ny
        self.A = [0.8 * np.linalg.qr(rng.normal(size=(nx, nx)))[0] + 0.1 * rng.normal(size=(nx, nx))
                  for _ in range(n + 1)]
        self.B = [rng.normal(size=(nx, nu)) * with_input for _ in range(n + 1)]
        self.G = [np.eye(nx, nw) + 0.3 * rng.normal(size=(nx, nw)) for _ in range(n + 1)]
        self.C = [rng.normal(size=(ny, nx)) for _ in range(n + 1)]
        spd = lambda d: (lambda M: M @ M.T + 0.2 * np.eye(d))(rng.normal(size=(d, d)) * 0.6)
        self.Q = [spd(nw) for _ in range(n + 1)]
        self.R = [spd(ny) for _ in range(n + 1)]
        self.P0, self.x0bar = spd(nx), rng.normal(size=nx)
        self.u = rng.normal(size=(n + 1, nu))
        nz = nx + n * nw + (n + 1) * ny
        self.mu = np.concatenate([self.x0bar, np.zeros(nz - nx)])
        blocks = [self.P0] + self.Q[:n] + self.R
        self.Sigma = np.zeros((nz, nz))
        i = 0
        for b in blocks:
            self.Sigma[i:i + len(b), i:i + len(b)] = b
            i += len(b)
        pick = lambda start, d: Affine(np.eye(nz)[start:start + d], np.zeros(d))
        self.W = [pick(nx + k * nw, nw) for k in range(n)]
        self.V = [pick(nx + n * nw + k * ny, ny) for k in range(n + 1)]
        self.X = [pick(0, nx)]
        for k in range(n):   # (3.1a), iterated
            xk = self.X[k]
            self.X.append(self.A[k] @ xk + self.G[k] @ self.W[k] + Affine(np.zeros((nx, nz)), self.B[k] @ self.u[k]))
        self.Y = {k: self.C[k] @ self.X[k] + self.V[k] for k in range(first_y, n + 1)}   # (3.1b), D = 0

    def mean(self, a):
        return a.L @ self.mu + a.c

    def E(self, a, b):
        """E[a b'] exactly."""
        return a.L @ self.Sigma @ b.L.T + np.outer(self.mean(a), self.mean(b))

    def stack(self, parts):
        return Affine(np.vstack([p.L for p in parts]), np.concatenate([p.c for p in parts]))

    def logpdf(self, parts, values):
        s = self.stack(parts)
        return stats.multivariate_normal(self.mean(s), s.L @ self.Sigma @ s.L.T).logpdf(np.concatenate(values))

    def conditional(self, parts, given, values):
        """Mean and covariance of ``parts`` given ``given = values`` (Schur complement)."""
        a, b = self.stack(parts), self.stack(given)
        Sab, Sbb = a.L @ self.Sigma @ b.L.T, b.L @ self.Sigma @ b.L.T
        gain = np.linalg.solve(Sbb, Sab.T).T
        return (self.mean(a) + gain @ (np.concatenate(values) - self.mean(b)),
                a.L @ self.Sigma @ a.L.T - gain @ Sab.T)

    def cond_logpdf(self, parts, at, given, values):
        m, c = self.conditional(parts, given, values)
        return stats.multivariate_normal(m, c).logpdf(np.concatenate(at))

    def draw(self, rng):
        """One draw of every state and reading: ``(x, y)`` dicts by time."""
        z = rng.multivariate_normal(self.mu, self.Sigma)
        return ({k: X.L @ z + X.c for k, X in enumerate(self.X)},
                {k: Y.L @ z + Y.c for k, Y in self.Y.items()})

    def f(self, x_next, x, k):
        """The transition density f(x_(k+1) | x_k) of (3.1a): N(A_k x_k + B_k u_k, G_k Q_k G_k')."""
        return stats.multivariate_normal(self.A[k] @ x + self.B[k] @ self.u[k],
                                         self.G[k] @ self.Q[k] @ self.G[k].T).logpdf(x_next)

    def g(self, y, x, k):
        """The observation density g(y_k | x_k) of (3.1b): N(C_k x_k, R_k)."""
        return stats.multivariate_normal(self.C[k] @ x, self.R[k]).logpdf(y)

    def mu0(self, x0):
        return stats.multivariate_normal(self.x0bar, self.P0).logpdf(x0)


def Phi(m, k, l):
    """(3.13a)-(3.13b) by explicit products: A_(k-1) A_(k-2) ... A_l, and I for k = l."""
    out = np.eye(m.nx)
    for i in range(l, k):
        out = m.A[i] @ out
    return out


def gap(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))))


@pytest.fixture
def model():
    return Model(np.random.default_rng(3))


@pytest.fixture
def model_b0():
    return Model(np.random.default_rng(4), with_input=False)   # Section 3.1.5: B_k = 0


# ------------------------------------------------------------------------ 3.1 the system model
def _noise_statistics(xs, ys, A, C):
    """Samples of x_0, w_0, w_1 (G = I), v_0, v_1 recovered from simulated records by (3.1)."""
    x0 = xs[:, 0]
    w0, w1 = xs[:, 1] - xs[:, 0] @ A.T, xs[:, 2] - xs[:, 1] @ A.T
    v0, v1 = ys[:, 0] - xs[:, 0] @ C.T, ys[:, 1] - xs[:, 1] @ C.T
    return x0, w0, w1, v0, v1


def _moment_z_scores(x0, w0, w1, v0, v1, m):
    """Standardized errors of every moment statement of (3.2)-(3.11) on the samples."""
    n = len(x0)
    zs = {}

    def mean_z(name, a, target):
        zs[name] = (a.mean(0) - target) / (a.std(0, ddof=1) / np.sqrt(n))

    def cov_z(name, a, b, target, Saa, Sbb, Sab):
        ca, cb = a - a.mean(0), b - b.mean(0)
        sample = ca.T @ cb / (n - 1)
        se = np.sqrt((np.outer(np.diag(Saa), np.diag(Sbb)) + Sab**2) / n)   # Gaussian (Isserlis) SE
        zs[name] = (sample - target) / se

    Z = lambda r, c: np.zeros((r, c))
    mean_z("3.2a w", w0, 0.0)
    mean_z("3.2b v", v0, 0.0)
    cov_z("3.3a Q", w0, w0, m.Q, m.Q, m.Q, m.Q)
    cov_z("3.3b R", v0, v0, m.R, m.R, m.R, m.R)
    cov_z("3.4 w0 w1", w0, w1, Z(m.nx, m.nx), m.Q, m.Q, Z(m.nx, m.nx))
    cov_z("3.5 v0 v1", v0, v1, Z(m.ny, m.ny), m.R, m.R, Z(m.ny, m.ny))
    cov_z("3.6 v0 w0", v0, w0, Z(m.ny, m.nx), m.R, m.Q, Z(m.ny, m.nx))
    cov_z("3.6 v1 w0", v1, w0, Z(m.ny, m.nx), m.R, m.Q, Z(m.ny, m.nx))
    mean_z("3.8a x0", x0, m.x0_mean)
    cov_z("3.8b P0", x0, x0, m.P0, m.P0, m.P0, m.P0)
    cov_z("3.9 x0 w0", x0, w0, Z(m.nx, m.nx), m.P0, m.Q, Z(m.nx, m.nx))
    cov_z("3.10 x0 v0", x0, v0, Z(m.nx, m.ny), m.P0, m.R, Z(m.nx, m.ny))
    for name, a in (("x0", x0 - m.x0_mean), ("w", w0), ("v", v0)):   # (3.7), (3.11): Gaussian shape
        s = (a - a.mean(0)) / a.std(0)
        zs[f"3.7/3.11 skew {name}"] = np.mean(s**3, 0) / np.sqrt(6 / n)
        zs[f"3.7/3.11 kurtosis {name}"] = (np.mean(s**4, 0) - 3) / np.sqrt(24 / n)
    return {k: float(np.max(np.abs(v))) for k, v in zs.items()}


def test_eq_3_2_to_3_11_simulated_noises_and_initial_state_have_the_assumed_moments(record_property):
    # seed 11, 40 000 records: the largest |z| over the 23 groups of statistics is 2.9 (3.9 at most
    # over 20 other seeds); the bound 7 leaves a wide margin, and Laplace noise of the same
    # covariances breaks it (the kurtosis z exceeds 50)
    m = LinearStateSpace(A=[[0.5, 0.2, 0.0], [0.0, 0.4, 0.1], [0.1, 0.0, 0.6]], C=[[1.0, 0.0, 0.5], [0.0, 1.0, -0.3]],
                         Q=[[0.5, 0.1, 0.0], [0.1, 0.4, 0.05], [0.0, 0.05, 0.3]], R=[[0.3, 0.05], [0.05, 0.2]],
                         x0_mean=[1.0, -2.0, 0.5], P0=[[1.0, 0.2, 0.0], [0.2, 0.8, 0.1], [0.0, 0.1, 0.6]])
    xs, ys = simulate_many(m, 3, 40_000, np.random.default_rng(11))
    z = _moment_z_scores(*_noise_statistics(xs, ys, m.A, m.C), m)
    record_property("largest_z", max(z.values()))
    assert max(z.values()) < 7, z
    xl, yl = simulate_many_noise(m, 3, 40_000, np.random.default_rng(11), noise="laplace")
    zl = _moment_z_scores(*_noise_statistics(xl, yl, m.A, m.C), m)
    assert zl["3.7/3.11 kurtosis w"] > 50 and zl["3.7/3.11 kurtosis v"] > 50


def test_eq_3_12_transition_equation_against_simulation(rng):
    n, nx = 6, 3
    As = np.stack([0.8 * np.linalg.qr(rng.normal(size=(nx, nx)))[0] for _ in range(n)])
    Bs = rng.normal(size=(n, nx, 1))
    Gs = np.stack([np.eye(nx) + 0.3 * rng.normal(size=(nx, nx)) for _ in range(n)])
    sysm = LinearStateSpace(As, rng.normal(size=(2, nx)), 0.2 * np.eye(nx), 0.1 * np.eye(2), B=Bs, G=Gs,
                            x0_mean=np.ones(nx), P0=np.eye(nx))
    u = rng.normal(size=(n, 1))
    tr = simulate(sysm, n, rng, u=u)
    Ph = lambda k, l: np.linalg.multi_dot([np.eye(nx)] + [As[i] for i in reversed(range(l, k))] + [np.eye(nx)])
    for k in range(1, n):
        a = Ph(k, 0) @ tr.x[0] + sum(Ph(k, i + 1) @ (Bs[i] @ u[i] + Gs[i] @ tr.w[i]) for i in range(k))      # (3.12a)
        b = Ph(k, 0) @ tr.x[0] + sum(Ph(k, i + 1) @ Bs[i] @ u[i] + Ph(k, i + 1) @ Gs[i] @ tr.w[i] for i in range(k))  # (3.12b)
        assert gap(a, tr.x[k]) < EXACT and gap(b, tr.x[k]) < EXACT


def test_eq_3_13_transition_matrix_products_identity_and_composition(rng):
    n, nx = 7, 3
    As = rng.normal(size=(n, nx, nx))
    sysm = LinearStateSpace(As, np.ones((1, nx)), np.eye(nx), [[1.0]])
    for k in range(n):
        assert gap(transition_matrix(sysm, k, k), np.eye(nx)) == 0                                        # (3.13b)
        for l in range(k):
            product = np.linalg.multi_dot([np.eye(nx)] + [As[i] for i in range(k - 1, l - 1, -1)])      # (3.13a)
            assert gap(transition_matrix(sysm, k, l), product) < EXACT * np.max(np.abs(product))
            for mm in range(l + 1):                                                                       # (3.13c)
                lhs = transition_matrix(sysm, k, l) @ transition_matrix(sysm, l, mm)
                assert gap(lhs, transition_matrix(sysm, k, mm)) < EXACT * np.max(np.abs(lhs))


def test_eq_3_14_the_state_is_markov(model, rng):
    m = model
    xs, _ = m.draw(rng)
    for k in (2, 4):
        past = [m.X[i] for i in range(1, k)]
        m_all, c_all = m.conditional([m.X[k]], past, [xs[i] for i in range(1, k)])
        m_last, c_last = m.conditional([m.X[k]], [m.X[k - 1]], [xs[k - 1]])
        assert gap(m_all, m_last) < EXACT and gap(c_all, c_last) < EXACT


# ------------------------------------------------------------ 3.1.5 propagation of the statistics
def test_eq_3_15_3_16_mean_propagation_line_by_line(model_b0):
    m = model_b0
    for k in range(1, m.n):
        A, G, C = m.A[k], m.G[k], m.C[k]
        truth = m.mean(m.X[k + 1])
        lines = [m.mean(A @ m.X[k] + G @ m.W[k]),                      # (3.15a)
                 A @ m.mean(m.X[k]) + G @ m.mean(m.W[k]),              # (3.15b)
                 A @ m.mean(m.X[k])]                                   # (3.15c)
        assert max(gap(v, truth) for v in lines) < EXACT
        truth_y = m.mean(m.Y[k])
        lines_y = [m.mean(C @ m.X[k] + m.V[k]),                        # (3.16a)
                   C @ m.mean(m.X[k]) + m.mean(m.V[k]),                # (3.16b)
                   C @ m.mean(m.X[k])]                                 # (3.16c)
        assert max(gap(v, truth_y) for v in lines_y) < EXACT


def test_eq_3_18_3_19_covariance_propagation_line_by_line(model_b0):
    m = model_b0
    E = m.E
    const = lambda v: Affine(np.zeros((len(v), m.mu.size)), v)
    for k in range(1, m.n):
        A, G, C, x, w, v = m.A[k], m.G[k], m.C[k], m.X[k], m.W[k], m.V[k]
        xbar = m.mean(x)
        dx = x - const(xbar)
        Pk = E(dx, dx)
        x1 = m.X[k + 1]
        d1 = x1 - const(m.mean(x1))
        truth = E(d1, d1)                                                       # covariance of x_(k+1)
        e = A @ x + G @ w - const(A @ xbar)
        lines = [E(e, e),                                                       # (3.18b)
                 A @ Pk @ A.T + G @ E(w, w) @ G.T + A @ E(x, w) @ G.T + G @ E(w, x) @ A.T
                 - A @ np.outer(xbar, m.mean(w)) @ G.T - G @ np.outer(m.mean(w), xbar) @ A.T,   # (3.18c), first form
                 A @ Pk @ A.T + G @ E(w, w) @ G.T + A @ E(x, w) @ G.T + G @ E(w, x) @ A.T,   # (3.18c), second form
                 A @ Pk @ A.T + G @ m.Q[k] @ G.T]                              # (3.18d)
        assert max(gap(M, truth) for M in lines) < EXACT
        y = m.Y[k]
        dy = y - const(m.mean(y))
        truth_y = E(dy, dy)                                                     # (3.19a), the definition
        ey = C @ x + v - const(C @ xbar)
        lines_y = [E(ey, ey),                                                   # (3.19b)
                   C @ Pk @ C.T + E(v, v) + C @ E(x, v) + E(v, x) @ C.T
                   - C @ np.outer(xbar, m.mean(v)) - np.outer(m.mean(v), xbar) @ C.T,   # (3.19c), first form
                   C @ Pk @ C.T + E(v, v) + C @ E(x, v) + E(v, x) @ C.T,        # (3.19c), second form
                   C @ Pk @ C.T + m.R[k]]                                       # (3.19d)
        assert max(gap(M, truth_y) for M in lines_y) < EXACT


def test_eq_3_20_3_21_means_by_the_transition_matrix_printed_indices_fail(model_b0, record_property):
    m = model_b0
    printed, corrected = [], []
    for k in range(1, m.n):
        E_x1 = m.mean(m.X[k + 1])
        printed.append(gap(E_x1, Phi(m, k, 0) @ m.x0bar))                      # (3.20a)-(3.20b) as printed
        corrected.append(gap(m.mean(m.X[k]), Phi(m, k, 0) @ m.x0bar))          # E[x_k] = Phi_(k,0) x0_bar
        assert gap(m.mean(m.Y[k]), m.C[k] @ m.mean(m.X[k])) < EXACT             # (3.21a)
        printed.append(gap(m.mean(m.Y[k]), m.C[k] @ Phi(m, k - 1, 0) @ m.x0bar))  # (3.21b) as printed
        corrected.append(gap(m.mean(m.Y[k]), m.C[k] @ Phi(m, k, 0) @ m.x0bar))    # E[y_k] = C_k Phi_(k,0) x0_bar
    record_property("printed_min_gap", min(printed))
    record_property("corrected_max_gap", max(corrected))
    assert min(printed) > FAILS and max(corrected) < EXACT


def test_eq_3_22_3_23_cross_covariances(model_b0):
    m = model_b0
    const = lambda v: Affine(np.zeros((len(v), m.mu.size)), v)
    d = lambda a: a - const(m.mean(a))
    P = lambda k: m.E(d(m.X[k]), d(m.X[k]))
    for k in range(1, m.n + 1):
        for l in range(1, m.n + 1):
            Pkl = m.E(d(m.X[k]), d(m.X[l]))                                          # (3.22a), the definition
            Vkl = m.E(d(m.Y[k]), d(m.Y[l]))                                          # (3.23a), the definition
            delta = float(k == l)
            if k >= l:
                assert gap(Pkl, Phi(m, k, l) @ P(l)) < EXACT                         # (3.22b)
                assert gap(Vkl, m.C[k] @ Phi(m, k, l) @ P(l) @ m.C[l].T + m.R[k] * delta) < EXACT   # (3.23b)
            if k <= l:
                assert gap(Pkl, P(k) @ Phi(m, l, k).T) < EXACT                        # (3.22c)
                assert gap(Vkl, m.C[k] @ P(k) @ Phi(m, l, k).T @ m.C[l].T + m.R[k] * delta) < EXACT  # (3.23c)


# ------------------------------------------------------------------ 3.1.6 estimation criteria
def test_eq_3_28b_bayes_rule_on_example_3_1():
    var_x, var_n = 2.0, 0.5                      # Y = X + N (3.27), X and N independent Gaussians
    for x, y in ((0.3, 1.1), (-1.0, 0.4), (2.0, -0.7)):
        # p_(X|Y) by Gaussian conditioning of the joint of (X, Y)
        post_mean, post_var = var_x / (var_x + var_n) * y, var_x * var_n / (var_x + var_n)
        lhs = stats.norm(post_mean, np.sqrt(post_var)).pdf(x)
        rhs = (stats.norm(x, np.sqrt(var_n)).pdf(y) * stats.norm(0, np.sqrt(var_x)).pdf(x)
               / stats.norm(0, np.sqrt(var_x + var_n)).pdf(y))                           # (3.28b)
        assert abs(lhs - rhs) < EXACT * lhs


def _log_normal(z, mean, var):
    return -(z - mean) ** 2 / (2 * var) - sp.log(2 * sp.pi * var) / 2


def test_eq_3_28b_bayes_rule_on_example_3_1_symbolically():
    x, y = sp.symbols("x y", real=True)
    vx, vn = sp.symbols("sigma_x sigma_n", positive=True)     # Y = X + N (3.27), X ~ N(0, vx), N ~ N(0, vn)
    posterior = _log_normal(x, vx / (vx + vn) * y, vx * vn / (vx + vn))      # Gaussian conditioning of (X, Y)
    bayes = _log_normal(y, x, vn) + _log_normal(x, 0, vx) - _log_normal(y, 0, vx + vn)   # (3.28b), in logs
    assert sp.cancel(sp.expand_log(posterior - bayes, force=True)) == 0


def test_eq_3_52_to_3_55_the_scalar_update_by_completing_the_square():
    x, y, m, c = sp.symbols("x y m c", real=True)
    p, r = sp.symbols("p r", positive=True)
    log_joint = _log_normal(y, c * x, r) + _log_normal(x, m, p)               # g(y | x) p(x | Y_(k-1))
    S = c**2 * p + r                                                            # (3.54)
    K = p * c / S                                                               # (3.53) with the inverse of S
    # the posterior is Gaussian: its mean is where the log density is flat, its variance -1 / curvature
    assert sp.cancel(sp.diff(log_joint, x).subs(x, m + K * (y - c * m))) == 0           # (3.52a), (3.55a)
    assert sp.cancel(-1 / sp.diff(log_joint, x, 2) - (p - K * S * K)) == 0               # (3.52a), (3.55b)
    K_printed = p * c * S                                                                   # (3.53b) as printed
    assert sp.cancel(sp.diff(log_joint, x).subs(x, m + K_printed * (y - c * m))) != 0


# ------------------------------------------------------------- 3.2.1 the hidden Markov model
def test_eq_3_31_3_33_markov_and_conditional_independence(model, rng):
    m = model
    xs, ys = m.draw(rng)
    k = 3
    lhs = m.cond_logpdf([m.X[k]], [xs[k]], [m.X[i] for i in range(k)] + [m.Y[i] for i in range(1, k)],
                        [xs[i] for i in range(k)] + [ys[i] for i in range(1, k)])
    assert abs(lhs - m.f(xs[k], xs[k - 1], k - 1)) < EXACT                                  # (3.31)
    lhs = m.cond_logpdf([m.Y[k]], [ys[k]], [m.X[i] for i in range(k + 1)] + [m.Y[i] for i in range(1, k)],
                        [xs[i] for i in range(k + 1)] + [ys[i] for i in range(1, k)])
    assert abs(lhs - m.g(ys[k], xs[k], k)) < EXACT                                          # (3.33)


def test_eq_3_32_the_past_given_the_future_is_not_the_transition_density(model, rng, record_property):
    m = model
    xs, ys = m.draw(rng)
    k, T = 2, m.n
    given = [m.X[i] for i in range(k, T + 1)] + [m.Y[i] for i in range(k, T + 1)]
    lhs = m.cond_logpdf([m.X[k - 1]], [xs[k - 1]], given, [xs[i] for i in range(k, T + 1)] + [ys[i] for i in range(k, T + 1)])
    printed = m.f(xs[k - 1], xs[k], k - 1)                        # f(x_(k-1) | x_k): the transition density, reversed
    corrected = m.cond_logpdf([m.X[k - 1]], [xs[k - 1]], [m.X[k]], [xs[k]])   # p(x_(k-1) | x_k)
    record_property("printed_log_gap", abs(lhs - printed))
    record_property("corrected_log_gap", abs(lhs - corrected))
    assert abs(lhs - printed) > FAILS and abs(lhs - corrected) < EXACT


# ------------------------------------------------------------ 3.2.2-3.2.3 path densities
def _paths(m, rng, k):
    xs, ys = m.draw(rng)
    X = [m.X[i] for i in range(k + 1)]
    Y = [m.Y[i] for i in range(1, k + 1)]
    return xs, ys, X, Y, [xs[i] for i in range(k + 1)], [ys[i] for i in range(1, k + 1)]


def test_eq_3_34_to_3_40_path_densities(model, rng):
    m = model
    k = 3
    for _ in range(3):
        xs, ys, X, Y, xv, yv = _paths(m, rng, k)
        prior = m.logpdf(X, xv)                                                  # log p(x_(0:k))
        chain = m.mu0(xs[0]) + sum(m.cond_logpdf([m.X[i + 1]], [xs[i + 1]], X[:i + 1], xv[:i + 1]) for i in range(k))
        assert abs(prior - chain) < EXACT                                        # (3.34a)
        assert abs(prior - (m.mu0(xs[0]) + sum(m.f(xs[i + 1], xs[i], i) for i in range(k)))) < EXACT   # (3.34b)
        lik = m.cond_logpdf(Y, yv, X, xv)                                        # log p(y_(1:k) | x_(0:k))
        chain = sum(m.cond_logpdf([m.Y[i]], [ys[i]], Y[:i - 1] + X[:i + 1], yv[:i - 1] + xv[:i + 1]) for i in range(1, k + 1))
        assert abs(lik - chain) < EXACT                                          # (3.35a)
        assert abs(lik - sum(m.g(ys[i], xs[i], i) for i in range(1, k + 1))) < EXACT   # (3.35b)
        joint, evidence = m.logpdf(X + Y, xv + yv), m.logpdf(Y, yv)
        post = m.cond_logpdf(X, xv, Y, yv)
        assert abs(post - (lik + prior - evidence)) < EXACT                      # (3.36b)
        assert abs(joint - (lik + prior)) < EXACT                                # (3.38a)
        # (3.39): p(X_k, Y_k) = p(X_(k-1), Y_(k-1)) f(x_k | x_(k-1)) g(y_k | x_k)
        before = m.logpdf(X[:-1] + Y[:-1], xv[:-1] + yv[:-1])
        assert abs(joint - (before + m.f(xs[k], xs[k - 1], k - 1) + m.g(ys[k], xs[k], k))) < EXACT
        # (3.40b)-(3.40d), each against p(X_k | Y_k)
        fg = m.f(xs[k], xs[k - 1], k - 1) + m.g(ys[k], xs[k], k)
        post_before, ev_before = m.cond_logpdf(X[:-1], xv[:-1], Y[:-1], yv[:-1]), m.logpdf(Y[:-1], yv[:-1])
        pred_y = m.cond_logpdf([m.Y[k]], [ys[k]], Y[:-1], yv[:-1])               # p(y_k | Y_(k-1))
        lines = [before - evidence + fg,                                          # (3.40b)
                 post_before - ev_before + ev_before - pred_y + fg,               # (3.40c)
                 post_before - pred_y + fg]                                       # (3.40d)
        assert max(abs(post - v) for v in lines) < EXACT
    # (3.37b): p(X_k | Y_k) / p(X_k, Y_k) does not depend on X_k
    xs, ys, X, Y, xv, yv = _paths(m, rng, k)
    ratios = []
    for _ in range(3):
        other = [x + rng.normal(size=x.shape) for x in xv]
        ratios.append(m.cond_logpdf(X, other, Y, yv) - m.logpdf(X + Y, other + yv))
    assert np.ptp(ratios) < EXACT


def test_eq_3_38b_the_printed_prior_has_one_transition_too_many(model, rng, record_property):
    m = model
    k = 3
    xs, ys, X, Y, xv, yv = _paths(m, rng, k)
    joint = m.logpdf(X + Y, xv + yv)
    lik = sum(m.g(ys[i], xs[i], i) for i in range(1, k + 1))
    # the printed product over i = 0..k needs an x_(k+1): its value moves with it, the left side does not
    printed = [lik + sum(m.f(xs[i + 1], xs[i], i) for i in range(k)) + m.f(x_next, xs[k], k) + m.mu0(xs[0])
               for x_next in (xs[k + 1], xs[k + 1] + 1.0)]
    corrected = lik + sum(m.f(xs[i + 1], xs[i], i) for i in range(k)) + m.mu0(xs[0])   # i = 0..k-1
    record_property("printed_log_gap", min(abs(joint - p) for p in printed))
    record_property("corrected_log_gap", abs(joint - corrected))
    assert min(abs(joint - p) for p in printed) > FAILS and abs(joint - corrected) < EXACT


# ----------------------------------------------- 3.2.3-3.2.6 the recursion, by quadrature (scalar)
@pytest.fixture
def scalar():
    return Model(np.random.default_rng(8), n=3, nx=1, nw=1, ny=1, nu=1)


GRID = np.linspace(-14, 14, 1201)    # covers every density below by more than 10 standard deviations


def _pdf_grid(m, parts, given, values):
    """p(parts | given = values) on GRID (one scalar part)."""
    mean, cov = m.conditional(parts, given, values) if given else (m.mean(m.stack(parts)), None)
    if cov is None:
        s = m.stack(parts)
        cov = s.L @ m.Sigma @ s.L.T
    return stats.norm(mean[0], np.sqrt(cov[0, 0])).pdf(GRID)


def _f(m, x_next, x, k):
    return np.exp(m.f(np.atleast_1d(x_next), np.atleast_1d(x), k))


def test_eq_3_36c_and_3_41_to_3_45_the_recursion_by_quadrature(scalar, rng):
    m = scalar
    xs, ys = m.draw(rng)
    k = 2
    Y = lambda j: [m.Y[i] for i in range(1, j + 1)]
    yv = lambda j: [ys[i] for i in range(1, j + 1)]
    trap = lambda v, axis=-1: np.trapezoid(v, GRID, axis=axis)
    F = np.exp(stats.norm(m.A[k - 1][0, 0] * GRID[None, :] + m.B[k - 1][0, 0] * m.u[k - 1][0],
                          np.sqrt(m.G[k - 1][0, 0] ** 2 * m.Q[k - 1][0, 0])).logpdf(GRID[:, None]))   # F[x_k, x_(k-1)]
    g_k = stats.norm(m.C[k][0, 0] * GRID, np.sqrt(m.R[k][0, 0])).pdf(ys[k][0])                        # g(y_k | x_k)
    post_before = _pdf_grid(m, [m.X[k - 1]], Y(k - 1), yv(k - 1))                                   # p(x_(k-1) | Y_(k-1))
    pred = _pdf_grid(m, [m.X[k]], Y(k - 1), yv(k - 1))                                              # p(x_k | Y_(k-1))
    assert gap(trap(F * post_before[None, :]), pred) < QUAD                                         # (3.43)
    evidence = np.exp(m.cond_logpdf([m.Y[k]], [ys[k]], Y(k - 1), yv(k - 1)))                        # p(y_k | Y_(k-1))
    # p(y_k | x_k, Y_(k-1)) by brute-force conditioning, on the grid
    at0 = m.conditional([m.Y[k]], [m.X[k]] + Y(k - 1), [np.zeros(1)] + yv(k - 1))
    at1 = m.conditional([m.Y[k]], [m.X[k]] + Y(k - 1), [np.ones(1)] + yv(k - 1))   # the mean is affine in x_k
    lik = stats.norm(at0[0][0] + (at1[0][0] - at0[0][0]) * GRID, np.sqrt(at0[1][0, 0])).pdf(ys[k][0])
    inner = trap(F * post_before[None, :])
    lines = [trap(lik * pred),                                                  # (3.41a)
             trap(lik * inner),                                                 # (3.41b)
             trap(g_k * inner),                                                 # (3.41c)
             trap(trap(post_before[None, :] * F * g_k[:, None]))]               # (3.41d)
    assert max(abs(v - evidence) for v in lines) < QUAD * evidence
    post = _pdf_grid(m, [m.X[k]], Y(k), yv(k))                                  # p(x_k | Y_k)
    lines = [g_k / evidence * trap(F * post_before[None, :]),                   # (3.42b)-(3.42c) (Markov: X_(k-1) -> x_(k-1))
             pred * g_k / evidence]                                             # (3.42d)
    assert max(gap(v, post) for v in lines) < QUAD
    # (3.42a)-(3.42b) integrate over the whole past X_(k-1) = (x_0, x_1): a double integral
    coarse = GRID[::10]
    mean01, cov01 = m.conditional([m.X[0], m.X[1]], Y(1), yv(1))
    mesh = np.stack(np.meshgrid(coarse, coarse, indexing="ij"), axis=-1)
    joint_past = stats.multivariate_normal(mean01, cov01).pdf(mesh)            # p(x_0, x_1 | Y_1) on a coarser grid
    Fc = F[::10, ::10]                                                          # f(x_2 | x_1) on the coarse grid
    at = slice(None, None, 10)
    integrated = np.trapezoid(np.trapezoid(joint_past[None, :, :] * Fc[:, None, :], coarse, axis=2), coarse, axis=1)
    assert gap(integrated * g_k[at] / evidence, post[at]) < QUAD     # coarse grid (step 0.23): achieved 4e-14
    # (3.45): p(x_(k+1) | Y_k) = int f(x_(k+1) | x_k) p(x_k | Y_k) dx_k
    F2 = np.exp(stats.norm(m.A[k][0, 0] * GRID[None, :] + m.B[k][0, 0] * m.u[k][0],
                           np.sqrt(m.G[k][0, 0] ** 2 * m.Q[k][0, 0])).logpdf(GRID[:, None]))
    assert gap(trap(F2 * post[None, :]), _pdf_grid(m, [m.X[k + 1]], Y(k), yv(k))) < QUAD
    # (3.36c) at k = 1: p(x_(0:1) | y_1) with the evidence as a double integral of likelihood times prior
    c1, a0, b0, u0 = m.C[1][0, 0], m.A[0][0, 0], m.B[0][0, 0], m.u[0][0]
    sd_f, sd_g, sd_0 = np.sqrt(m.G[0][0, 0] ** 2 * m.Q[0][0, 0]), np.sqrt(m.R[1][0, 0]), np.sqrt(m.P0[0, 0])
    lik_prior = lambda a, b: (stats.norm(c1 * b, sd_g).pdf(ys[1][0]) * stats.norm(a0 * a + b0 * u0, sd_f).pdf(b)
                              * stats.norm(m.x0bar[0], sd_0).pdf(a))            # g(y_1 | x_1) f(x_1 | x_0) mu(x_0)
    table = lik_prior(mesh[..., 0], mesh[..., 1])
    ev = np.trapezoid(np.trapezoid(table, coarse, axis=1), coarse)
    for a, b in ((xs[0][0], xs[1][0]), (0.0, 0.5)):
        post01 = np.exp(m.cond_logpdf([m.X[0], m.X[1]], [np.array([a]), np.array([b])], Y(1), yv(1)))
        assert abs(lik_prior(a, b) / ev - post01) < QUAD * post01     # achieved 6e-16 relative


def test_eq_3_47_the_printed_left_side_is_the_prior_not_the_posterior(scalar, rng, record_property):
    m = scalar
    xs, ys = m.draw(rng)
    k = 2
    Y = [m.Y[i] for i in range(1, k + 1)]
    yv = [ys[i] for i in range(1, k + 1)]
    prior = _pdf_grid(m, [m.X[k]], Y[:-1], yv[:-1])
    post = _pdf_grid(m, [m.X[k]], Y, yv)
    g_k = stats.norm(m.C[k][0, 0] * GRID, np.sqrt(m.R[k][0, 0])).pdf(ys[k][0])
    evidence = np.exp(m.cond_logpdf([m.Y[k]], [ys[k]], Y[:-1], yv[:-1]))
    rhs = g_k * prior / evidence
    record_property("printed_gap", gap(prior, rhs))              # left side p(x_k | Y_(k-1)), as printed
    record_property("corrected_gap", gap(post, rhs))             # left side p(x_k | Y_k)
    assert gap(prior, rhs) > FAILS and gap(post, rhs) < QUAD


# ----------------------------------------------------------- 3.2.7 the Kalman filter equations
def test_eq_3_48_3_51_densities_of_the_linear_gaussian_model(model, rng, record_property):
    m = model
    xs, ys = m.draw(rng)
    k = 2
    assert abs(m.logpdf([m.X[0]], [xs[0]]) - stats.multivariate_normal(m.x0bar, m.P0).logpdf(xs[0])) < EXACT   # (3.48a)
    assert abs(m.cond_logpdf([m.Y[k]], [ys[k]], [m.X[k]], [xs[k]])
               - stats.multivariate_normal(m.C[k] @ xs[k], m.R[k]).logpdf(ys[k])) < EXACT                      # (3.48c)
    true_f = m.cond_logpdf([m.X[k + 1]], [xs[k + 1]], [m.X[k]], [xs[k]])     # p(x_(k+1) | x_k) of the model
    GQG = m.G[k] @ m.Q[k] @ m.G[k].T
    printed = stats.multivariate_normal(m.A[k] @ xs[k], GQG).logpdf(xs[k + 1])              # (3.48b), (3.51b): no B u
    corrected = stats.multivariate_normal(m.A[k] @ xs[k] + m.B[k] @ m.u[k], GQG).logpdf(xs[k + 1])
    record_property("printed_log_gap", abs(true_f - printed))
    record_property("corrected_log_gap", abs(true_f - corrected))
    assert abs(true_f - printed) > FAILS and abs(true_f - corrected) < EXACT
    Y = [m.Y[i] for i in range(1, k + 1)]
    yv = [ys[i] for i in range(1, k + 1)]
    xf, Pf = m.conditional([m.X[k]], Y, yv)                                   # p(x_k | Y_k) = N(x_(k|k), P_(k|k))
    lhs = m.cond_logpdf([m.X[k + 1], m.X[k]], [xs[k + 1], xs[k]], Y, yv)
    assert abs(lhs - (true_f + stats.multivariate_normal(xf, Pf).logpdf(xs[k]))) < EXACT            # (3.51a)
    A = m.A[k]
    mean51c = np.concatenate([xf, A @ xf + m.B[k] @ m.u[k]])                                         # (3.51c)
    cov51c = np.block([[Pf, Pf @ A.T], [A @ Pf, A @ Pf @ A.T + GQG]])
    joint_mean, joint_cov = m.conditional([m.X[k], m.X[k + 1]], Y, yv)
    assert gap(mean51c, joint_mean) < EXACT and gap(cov51c, joint_cov) < EXACT


def _printed_update(x_prior, P_prior, y, C, R, D=0.0, u=0.0, inverse=True):
    """(3.52a)-(3.55b) as printed, with the gain (3.53a) with or without the inverse of S_k (3.54)."""
    S = C @ P_prior @ C.T + R                                                 # (3.54)
    K = P_prior @ C.T @ (np.linalg.inv(S) if inverse else S)                  # (3.53b) as printed: P C' S_k
    x_filt = x_prior + K @ (y - C @ x_prior - D * u)                          # (3.55a)
    P_filt = P_prior - K @ S @ K.T                                            # (3.55b)
    P_filt_c = P_prior - K @ S @ K.T                                          # (3.55c), printed identical to (3.55b)
    return x_filt, P_filt, P_filt_c, K


def test_eq_3_52_to_3_57_the_printed_kalman_recursion_against_brute_force_conditioning(model, rng):
    m = model
    xs, ys = m.draw(rng)
    x_pred, P_pred = m.A[0] @ m.x0bar + m.B[0] @ m.u[0], m.A[0] @ m.P0 @ m.A[0].T + m.G[0] @ m.Q[0] @ m.G[0].T
    for k in range(1, m.n + 1):
        Y = [m.Y[i] for i in range(1, k + 1)]
        yv = [ys[i] for i in range(1, k + 1)]
        truth_m, truth_P = m.conditional([m.X[k]], Y, yv)                     # p(x_k | Y_k)
        x_filt, P_filt, P_filt_c, K = _printed_update(x_pred, P_pred, ys[k], m.C[k], m.R[k])
        assert gap(x_filt, truth_m) < EXACT and gap(P_filt, truth_P) < EXACT and gap(P_filt_c, truth_P) < EXACT
        if k < m.n:
            x_pred = m.A[k] @ x_filt + m.B[k] @ m.u[k]                        # (3.57a)
            P_pred = m.A[k] @ P_filt @ m.A[k].T + m.G[k] @ m.Q[k] @ m.G[k].T  # (3.57b)
            pm, pP = m.conditional([m.X[k + 1]], Y, yv)                       # p(x_(k+1) | Y_k), (3.56a)
            assert gap(x_pred, pm) < EXACT and gap(P_pred, pP) < EXACT


def test_eq_3_53_the_gain_without_the_inverse_fails(model, rng, record_property):
    m = model
    xs, ys = m.draw(rng)
    x_pred, P_pred = m.A[0] @ m.x0bar + m.B[0] @ m.u[0], m.A[0] @ m.P0 @ m.A[0].T + m.G[0] @ m.Q[0] @ m.G[0].T
    truth_m, truth_P = m.conditional([m.X[1]], [m.Y[1]], [ys[1]])
    printed = _printed_update(x_pred, P_pred, ys[1], m.C[1], m.R[1], inverse=False)
    corrected = _printed_update(x_pred, P_pred, ys[1], m.C[1], m.R[1], inverse=True)
    gaps = [max(gap(r[0], truth_m), gap(r[1], truth_P)) for r in (printed, corrected)]
    record_property("printed_gap", gaps[0])
    record_property("corrected_gap", gaps[1])
    assert gaps[0] > FAILS and gaps[1] < EXACT


def test_eq_3_52_to_3_57_the_package_filter_equals_brute_force_conditioning(rng):
    # the package's convention: readings from y_0 (x_0 ~ N(x0_mean, P0) is the prior of step 0)
    m = Model(np.random.default_rng(5), first_y=0)
    n = m.n
    sysm = LinearStateSpace(np.stack(m.A[:n + 1]), np.stack(m.C[:n + 1]), np.stack(m.Q[:n + 1]), np.stack(m.R[:n + 1]),
                            B=np.stack(m.B[:n + 1]), G=np.stack(m.G[:n + 1]), x0_mean=m.x0bar, P0=m.P0)
    xs, ys = m.draw(rng)
    y = np.stack([ys[k] for k in range(n + 1)])
    res = kalman_filter(sysm, y, m.u[:n + 1])
    for k in range(n + 1):
        Y, yv = [m.Y[i] for i in range(k + 1)], [ys[i] for i in range(k + 1)]
        fm, fP = m.conditional([m.X[k]], Y, yv)
        assert gap(res.x_filt[k], fm) < EXACT and gap(res.P_filt[k], fP) < EXACT     # (3.52a), (3.55a)-(3.55b)
        if k:
            pm, pP = m.conditional([m.X[k]], Y[:-1], yv[:-1])
            assert gap(res.x_pred[k], pm) < EXACT and gap(res.P_pred[k], pP) < EXACT  # (3.56a), (3.57a)-(3.57b)
        S = m.C[k] @ res.P_pred[k] @ m.C[k].T + m.R[k]
        assert gap(res.S[k], S) < EXACT                                                 # (3.54)
        assert gap(res.K[k], res.P_pred[k] @ m.C[k].T @ np.linalg.inv(S)) < EXACT       # the gain with S_k^-1
    one = KalmanFilter(sysm).prior_to_filtered(res.x_pred[1], res.P_pred[1], y[1], k=1)
    assert gap(one[0], res.x_filt[1]) < EXACT
