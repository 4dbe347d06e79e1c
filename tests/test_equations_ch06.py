"""The numbered equations of Chapter 6, each as printed, against an independent truth.

One test per equation number (``test_eq_6_16`` checks (6.16)); the registry
``data/equations/ch06.json`` links each number to its test. The Kalman filter's equations
(6.9)-(6.16) are held to Gaussian conditioning of the stacked model (with B, D and G); the
reference equation (6.18), its polynomial form (6.19)-(6.24) and the regression (6.37) to the
time-varying Kalman filter started in steady state and to the package's filter; the counts
(6.26), (6.28) to sympy and to the sizes of real parameter blocks; the direct estimate (6.7),
(6.34) to the criterion and to theta_0 on a long record. Where the printed form fails, the test
computes the printed and the corrected form. Exact checks are held to 1e-9 (achieved ~1e-14).
"""

import numpy as np
import pytest
import sympy as sp
from scipy.signal import lfilter

from ddfilter_lite.direct import fit_oe, oe_residuals
from ddfilter_lite.direct.parameters import parameter_counts
from ddfilter_lite.foundations.gaussian import condition, stacked_moments
from ddfilter_lite.foundations.kalman import kalman_filter, solve_filter_dare, steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace, desired_variable, simulate, stationary_initial
from ddfilter_lite.standard.identification import IdentificationData

EXACT = 1e-9


def close(a, b, tol=EXACT):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and np.max(np.abs(a - b)) <= tol * max(1.0, np.max(np.abs(b)))


def gap(a, b):
    """Largest absolute difference of two arrays (what an erratum's test records for the errata page)."""
    return float(np.max(np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))))


def _model(seed, nx=3, ny=2, nu=1, nw=2, with_d=True):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(nx, nx))
    A *= 0.85 / np.max(np.abs(np.linalg.eigvals(A)))
    F = rng.normal(size=(nw, nw))
    return LinearStateSpace(A, rng.normal(size=(ny, nx)), F @ F.T / nw + 0.1 * np.eye(nw),
                            np.diag(rng.uniform(0.2, 1.0, ny)), B=rng.normal(size=(nx, nu)),
                            D=rng.normal(size=(ny, nu)) if with_d else None, G=rng.normal(size=(nx, nw)),
                            x0_mean=rng.normal(size=nx), P0=np.eye(nx))


FULL = _model(61)  # B, D and a G of shape 3 x 2: every matrix of (6.1) present


# -- (6.1), (6.2): the system ---------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def full_record():
    rng = np.random.default_rng(610)
    u = rng.normal(size=(4000, 1))
    return u, simulate(FULL, 4000, rng, u=u)


def test_eq_6_1a(full_record):
    u, tr = full_record
    m = FULL
    assert close(tr.x[1:], tr.x[:-1] @ m.A.T + u[:-1] @ m.B.T + tr.w[:-1] @ m.G.T)


def test_eq_6_1b(full_record):
    u, tr = full_record
    assert close(tr.y, tr.x @ FULL.C.T + u @ FULL.D.T + tr.v)
    assert np.max(np.abs(np.cov(tr.v.T) - FULL.R)) < 0.2  # achieved 0.006 (4000 samples)


SIMPLE = stationary_initial(LinearStateSpace(FULL.A, FULL.C, np.eye(3) * 0.2, FULL.R))


@pytest.fixture(scope="module")
def simple_record():
    rng = np.random.default_rng(62)
    tr = simulate(SIMPLE, 20_000, rng)
    sigma_e = np.diag([0.3, 0.2, 0.1])
    return tr, sigma_e, desired_variable(tr.x, sigma_e, rng)


def test_eq_6_2a(simple_record):
    tr, _, _ = simple_record   # as printed, without B (the text says B != 0; the check follows the equation)
    assert close(tr.x[1:], tr.x[:-1] @ SIMPLE.A.T + tr.w[:-1])


def test_eq_6_2b(simple_record):
    tr, _, _ = simple_record
    assert close(tr.y, tr.x @ SIMPLE.C.T + tr.v)


def test_eq_6_2c(simple_record):
    tr, sigma_e, z = simple_record
    e = z - tr.x
    assert np.max(np.abs(np.cov(e.T) - sigma_e)) < 0.05        # achieved 0.002 (20 000 samples)
    assert np.max(np.abs(e[1:].T @ e[:-1] / len(e))) < 0.05     # white: lag-1 covariance 0.002


# -- (6.9)-(6.16): the Kalman filter with B, D, G against Gaussian conditioning --------------------------------

@pytest.fixture(scope="module")
def cond():
    """Moments of x_(k-1), x_k and y_k given Y_(k-1), and of x_k given Y_k, k = 4, by conditioning (Eq. 3.12)."""
    rng = np.random.default_rng(69)
    n, k = 6, 4
    u = rng.normal(size=(n, 1))
    tr = simulate(FULL, n, rng, u=u)
    mean, cov = stacked_moments(FULL, n, u=u)
    nx, ny = FULL.nx, FULL.ny

    def given(last, rows):
        idx = list(range(n * nx, n * nx + (last + 1) * ny))
        keep = [i for i in range(len(mean)) if i not in set(idx)]
        m, P = condition(mean, cov, idx, tr.y[:last + 1].ravel())
        pos = [keep.index(r) for r in rows]
        return m[pos], P[np.ix_(pos, pos)]

    xk = list(range(k * nx, (k + 1) * nx))
    xk1 = list(range((k - 1) * nx, k * nx))
    yk = list(range(n * nx + k * ny, n * nx + (k + 1) * ny))
    m_joint, P_joint = given(k - 1, xk + yk)
    x_prev, P_prev = given(k - 1, xk1)
    x_filt, P_filt = given(k, xk)
    return dict(y=tr.y, u=u, k=k, x_prev=x_prev, P_prev=P_prev,
                x_prior=m_joint[:nx], P_prior=P_joint[:nx, :nx], y_prior=m_joint[nx:],
                Pxy=P_joint[:nx, nx:], S=P_joint[nx:, nx:], x_filt=x_filt, P_filt=P_filt,
                kf=kalman_filter(FULL, tr.y, u))


def _gain(P, C, R):
    return P @ C.T @ np.linalg.inv(C @ P @ C.T + R)


def test_eq_6_9a(cond):
    c, m, k = cond, FULL, cond["k"]
    K = _gain(c["P_prior"], m.C, m.R)
    printed = c["x_prior"] + K @ (c["y"][k] - m.C @ c["x_prior"] - m.D @ c["u"][k])
    assert close(printed, c["x_filt"])
    assert close(c["kf"].x_filt[k], c["x_filt"])


def test_eq_6_9b(cond):
    c = cond
    K = _gain(c["P_prior"], FULL.C, FULL.R)
    S = FULL.C @ c["P_prior"] @ FULL.C.T + FULL.R
    assert close(c["P_prior"] - K @ S @ K.T, c["P_filt"])
    assert close(c["kf"].P_filt[c["k"]], c["P_filt"])


def test_eq_6_9c(cond):
    test_eq_6_9b(cond)  # printed identical to (6.9b)


def test_eq_6_10a(cond, record_property):
    c = cond
    P, Cm, R = c["P_prior"], FULL.C, FULL.R
    K_true = c["Pxy"] @ np.linalg.inv(c["S"])   # the regression of x_k on y_k given Y_(k-1)
    printed = P @ Cm.T @ (Cm @ P @ Cm.T + R)
    corrected = P @ Cm.T @ np.linalg.inv(Cm @ P @ Cm.T + R)
    record_property("largest_gain_entry", float(np.max(np.abs(K_true))))
    record_property("printed_gap", gap(printed, K_true))
    record_property("corrected_gap", gap(corrected, K_true))
    assert gap(printed, K_true) > 0.1 * np.max(np.abs(K_true))
    assert close(corrected, K_true)
    assert close(c["kf"].K[c["k"]], K_true)


def test_eq_6_10b(cond, record_property):
    c = cond
    S = FULL.C @ c["P_prior"] @ FULL.C.T + FULL.R        # (6.11)
    K_true = c["Pxy"] @ np.linalg.inv(c["S"])
    printed, corrected = c["P_prior"] @ FULL.C.T @ S, c["P_prior"] @ FULL.C.T @ np.linalg.inv(S)
    record_property("printed_gap", gap(printed, K_true))
    record_property("corrected_gap", gap(corrected, K_true))
    assert gap(printed, K_true) > 0.1 * np.max(np.abs(K_true))
    assert close(corrected, K_true)


def test_eq_6_11(cond):
    c = cond
    assert close(FULL.C @ c["P_prior"] @ FULL.C.T + FULL.R, c["S"])   # Cov(y_k | Y_(k-1))
    assert close(c["kf"].S[c["k"]], c["S"])


def test_eq_6_12a(cond):
    c, m, k = cond, FULL, cond["k"]
    assert close(m.A @ c["x_prev"] + m.B @ c["u"][k - 1], c["x_prior"])
    assert close(c["kf"].x_pred[k], c["x_prior"])


def test_eq_6_12b(cond):
    c, m = cond, FULL
    assert close(m.A @ c["P_prev"] @ m.A.T + m.G @ m.Q @ m.G.T, c["P_prior"])
    assert close(c["kf"].P_pred[c["k"]], c["P_prior"])


def test_eq_6_13(cond):
    c, m, k = cond, FULL, cond["k"]
    # the step from k-1 to k, on the package's filtered estimate of k-1 and against the conditioning
    assert close(m.A @ c["kf"].x_filt[k - 1] + m.B @ c["u"][k - 1], c["x_prior"])


def test_eq_6_14(cond):
    test_eq_6_9a(cond)  # printed identical to (6.9a)


def test_eq_6_15(cond):
    c, m, k = cond, FULL, cond["k"]
    K = _gain(c["P_prior"], m.C, m.R)
    xp, y, u = c["x_prev"], c["y"], c["u"]
    printed = (m.A @ xp + m.B @ u[k - 1]
               + K @ (y[k] - m.C @ (m.A @ xp + m.B @ u[k - 1]) - m.D @ u[k]))
    assert close(printed, c["x_filt"])


def test_eq_6_16(cond):
    c, m, k = cond, FULL, cond["k"]
    K = _gain(c["P_prior"], m.C, m.R)
    I = np.eye(3)
    printed = ((I - K @ m.C) @ m.A @ c["x_prev"] + K @ c["y"][k] + (I - K @ m.C) @ m.B @ c["u"][k - 1]
               - K @ m.D @ c["u"][k])
    assert close(printed, c["x_filt"])
    kf = c["kf"]  # and on the whole record, with the package's time-varying gains K_k
    for j in range(1, len(c["y"])):
        Kj = kf.K[j]
        rhs = ((I - Kj @ m.C) @ m.A @ kf.x_filt[j - 1] + Kj @ c["y"][j] + (I - Kj @ m.C) @ m.B @ c["u"][j - 1]
               - Kj @ m.D @ c["u"][j])
        assert close(rhs, kf.x_filt[j])


def test_eq_6_17():
    m = SIMPLE  # G = I, as the text assumes
    P = solve_filter_dare(m.A, m.C, m.Q, m.R)
    printed = m.A @ P @ m.A.T + m.Q - m.A @ P @ m.C.T @ np.linalg.inv(m.C @ P @ m.C.T + m.R) @ m.C @ P @ m.A.T
    assert close(printed, P)
    Pk = np.eye(3)
    for _ in range(2000):  # the time-varying recursion (6.12b), (6.9b) converges to it
        K = _gain(Pk, m.C, m.R)
        Pk = m.A @ (Pk - K @ (m.C @ Pk @ m.C.T + m.R) @ K.T) @ m.A.T + m.Q
    assert close(Pk, P, 1e-8)


# -- (6.18)-(6.25): the steady-state reference equation and its polynomial form ----------------------------------

STEADY = stationary_initial(_model(618, nx=3, ny=2, nu=1, nw=3, with_d=False))
STEADY = LinearStateSpace(STEADY.A, STEADY.C, STEADY.Q, STEADY.R, B=STEADY.B, G=STEADY.G,
                          x0_mean=np.zeros(3), P0=STEADY.P0)


@pytest.fixture(scope="module")
def steady():
    """A record of a system with input, its steady Kalman quantities, and the Kalman filter started at P_inf.

    Started at the prior P_0 = P_inf, the time-varying filter has K_k = K_inf at every step, so its
    estimates are the truth for the steady-state equations, computed by a second code path.
    """
    rng = np.random.default_rng(6180)
    u = rng.normal(size=(400, 1))
    tr = simulate(STEADY, 400, rng, u=u)
    ss = steady_state_kalman(STEADY)
    at_inf = LinearStateSpace(STEADY.A, STEADY.C, STEADY.Q, STEADY.R, B=STEADY.B, G=STEADY.G,
                              x0_mean=np.zeros(3), P0=ss.P_prior)
    kf = kalman_filter(at_inf, tr.y, u)
    assert close(kf.K[-1], ss.K) and close(kf.K[1], ss.K)
    return tr, u, ss, kf


def _coefficients(ss, m):
    I = np.eye(m.nx)
    return dict(A0=I, A1=(I - ss.K @ m.C) @ m.A, By0=ss.K, Bu0=np.zeros((m.nx, m.nu)), Bu1=(I - ss.K @ m.C) @ m.B)


def test_eq_6_18(record_property):
    # a filter started at P_0 = I: its gains K_k are not K_inf in the first steps. The printed (6.18) mixes K_inf
    # and K_k; with K_inf in both places it is the steady-state filter (the package's SteadyStateFilter.apply)
    m = LinearStateSpace(STEADY.A, STEADY.C, STEADY.Q, STEADY.R, B=STEADY.B, G=STEADY.G, x0_mean=np.zeros(3),
                         P0=np.eye(3))
    rng = np.random.default_rng(6181)
    u = rng.normal(size=(60, 1))
    tr = simulate(m, 60, rng, u=u)
    ss = steady_state_kalman(m)
    K_k = kalman_filter(m, tr.y, u).K
    I = np.eye(3)
    printed, corrected = np.zeros((60, 3)), np.zeros((60, 3))
    for k in range(1, 60):
        printed[k] = ((I - ss.K @ m.C) @ m.A @ printed[k - 1] + ss.K @ tr.y[k]
                      + (I - K_k[k] @ m.C) @ m.B @ u[k - 1])
        corrected[k] = ((I - ss.K @ m.C) @ m.A @ corrected[k - 1] + ss.K @ tr.y[k]
                        + (I - ss.K @ m.C) @ m.B @ u[k - 1])
    reference = ss.filter.apply(tr.y[1:], u[1:], z0=np.zeros(3), u_prev=u[0])
    record_property("printed_gap", gap(printed[1:], reference))
    record_property("corrected_gap", gap(corrected[1:], reference))
    assert close(corrected[1:], reference)
    assert gap(printed[1:], reference) > 1e-3   # achieved 0.018; the corrected form is off by ~1e-14


def test_eq_6_19(steady):
    tr, u, ss, kf = steady
    c = _coefficients(ss, STEADY)
    x = kf.x_filt
    # A(z^-1) x_k = B_y(z^-1) y_k + B_u(z^-1) u_k with A(z^-1) = I - A[1] z^-1 (the sign corrected at (6.20a))
    lhs = x[1:] @ c["A0"].T - x[:-1] @ c["A1"].T
    rhs = tr.y[1:] @ c["By0"].T + u[1:] @ c["Bu0"].T + u[:-1] @ c["Bu1"].T
    assert close(lhs, rhs)


def test_eq_6_20a(steady, record_property):
    tr, u, ss, kf = steady
    c = _coefficients(ss, STEADY)
    x = kf.x_filt
    rhs = tr.y[1:] @ c["By0"].T + u[1:] @ c["Bu0"].T + u[:-1] @ c["Bu1"].T
    printed = x[1:] @ c["A0"].T + x[:-1] @ c["A1"].T       # A[0] + A[1] z^-1
    corrected = x[1:] @ c["A0"].T - x[:-1] @ c["A1"].T     # A[0] - A[1] z^-1
    record_property("printed_gap", gap(printed, rhs))
    record_property("corrected_gap", gap(corrected, rhs))
    assert gap(printed, rhs) > 0.1
    assert close(corrected, rhs)


def _regressed(steady):
    """x_(k|k) regressed on [x_(k-1|k-1), y_k, y_(k-1), u_k, u_(k-1)]: the coefficients the filter actually has.

    The relation is exact, so least squares returns it to rounding; its residual is that of A[0] = I on x_(k|k).
    """
    tr, u, ss, kf = steady
    x = kf.x_filt
    X = np.hstack([x[:-1], tr.y[1:], tr.y[:-1], u[1:], u[:-1]])
    coef, *_ = np.linalg.lstsq(X, x[1:], rcond=None)
    coef = coef.T
    return dict(A1=coef[:, :3], By0=coef[:, 3:5], By1=coef[:, 5:7], Bu0=coef[:, 7:8], Bu1=coef[:, 8:9],
                residual=np.max(np.abs(X @ coef.T - x[1:])))


def test_eq_6_20b(steady):
    r = _regressed(steady)   # B_y(z^-1) = B_y^[0]: no lagged output
    assert close(r["By1"], np.zeros((3, 2)), 1e-8) and close(r["By0"], steady[2].K, 1e-8)


def test_eq_6_20c(steady):
    r = _regressed(steady)   # B_u(z^-1) = B_u^[0] + B_u^[1] z^-1
    c = _coefficients(steady[2], STEADY)
    assert close(r["Bu0"], c["Bu0"], 1e-8) and close(r["Bu1"], c["Bu1"], 1e-8)


def test_eq_6_21a(steady):
    r = _regressed(steady)   # with A[0] = I on x_(k|k) the relation is exact
    assert r["residual"] < 1e-9
    assert np.linalg.matrix_rank(np.hstack([steady[3].x_filt[:-1], steady[0].y[1:]])) == 5


def test_eq_6_21b(steady):
    ss = steady[2]
    printed = (np.eye(3) - ss.K @ STEADY.C) @ STEADY.A
    assert close(printed, _regressed(steady)["A1"], 1e-8)
    assert close(printed, ss.filter.A1)


def test_eq_6_21c(steady):
    ss = steady[2]
    assert close(ss.K, _regressed(steady)["By0"], 1e-8)
    assert close(ss.K, ss.filter.By0)


def test_eq_6_21d(steady):
    assert close(_regressed(steady)["Bu0"], np.zeros((3, 1)), 1e-8)
    # the package's filter does not react to the current input either: change u_k, x_(k|k) stays
    tr, u, ss, _ = steady
    u2 = u.copy()
    u2[200] += 5.0
    x1, x2 = ss.filter.apply(tr.y, u), ss.filter.apply(tr.y, u2)
    assert close(x1[:201], x2[:201]) and np.max(np.abs(x1[201] - x2[201])) > 0.1


def test_eq_6_21e(steady):
    ss = steady[2]
    printed = (np.eye(3) - ss.K @ STEADY.C) @ STEADY.B
    assert close(printed, _regressed(steady)["Bu1"], 1e-8)
    assert close(printed, ss.filter.Bu1)


UNI = stationary_initial(LinearStateSpace([[0.8]], [[3.0]], [[0.01]], [[0.158**2]], B=[[0.5]]))


def _mfd(ss, y, u, sign=-1.0):
    """x = B_y/A y + B_u/A u for one state, by scipy's lfilter, with A(z^-1) = 1 + sign A[1] z^-1."""
    a1, by0, bu1 = ss.filter.A1[0, 0], ss.filter.By0[0, 0], ss.filter.Bu1[0, 0]
    den = [1.0, sign * a1]
    return lfilter([by0], den, y[:, 0]) + lfilter([0.0, bu1], den, u[:, 0])


def test_eq_6_22():
    rng = np.random.default_rng(622)
    u = rng.normal(size=(300, 1))
    tr = simulate(UNI, 300, rng, u=u)
    ss = steady_state_kalman(UNI)
    assert close(_mfd(ss, tr.y, u), ss.filter.apply(tr.y, u)[:, 0])   # with the sign of (6.20a) corrected


def test_eq_6_24():
    rng = np.random.default_rng(624)
    u = rng.normal(size=(300, 1))
    tr = simulate(UNI, 300, rng, u=u)
    ss = steady_state_kalman(UNI)
    a1 = ss.filter.A1[0, 0]
    G0 = [(ss.filter.By0[0], [1.0, -a1]), (np.concatenate([[0.0], ss.filter.Bu1[0]]), [1.0, -a1])]
    yu = np.hstack([tr.y, u])
    printed = sum(lfilter(num, den, yu[:, j]) for j, (num, den) in enumerate(G0))  # G0 [y; u], one row
    assert close(printed, ss.filter.apply(tr.y, u)[:, 0])


def _phi_column(zprev, y, uprev):
    return np.concatenate([zprev, y, uprev])[:, None]  # [z^T, y^T, u^T]^T, (nx + ny + nu) x 1


def test_eq_6_25(steady, record_property):
    tr, u, ss, _ = steady
    blocks = [ss.filter.A1, ss.filter.By0, ss.filter.Bu1]
    printed = np.hstack(blocks).T                      # [A1, By0, Bu1]^T: (nx + ny + nu) x nx = 6 x 3
    corrected = np.hstack(blocks)                      # 3 x 6
    x = ss.filter.apply(tr.y, u)
    phi = _phi_column(x[9], tr.y[10], u[9])
    with pytest.raises(ValueError):
        _ = printed @ phi                               # theta_0 Phi_k of (6.37) cannot be formed
    record_property("printed_shape", f"{printed.shape[0]}x{printed.shape[1]}, times Phi_k {phi.shape[0]}x1: undefined")
    record_property("corrected_gap", gap((corrected @ phi)[:, 0], x[10]))
    assert close((corrected @ phi)[:, 0], x[10])
    assert close(corrected, ss.filter.theta)


def test_eq_6_26a():
    for nx, ny, nu in [(1, 1, 0), (3, 2, 1), (2, 3, 2)]:
        m = stationary_initial(_model(626 + nx, nx, ny, max(nu, 1), nx, with_d=False))
        m = LinearStateSpace(m.A, m.C, m.Q, m.R, B=m.B[:, :nu] if nu else None, G=m.G)
        flt = steady_state_kalman(m).filter
        sizes = [flt.A1.size, flt.By0.size, flt.Bu1.size]        # the three free blocks of a real filter
        assert sizes == [nx * nx, nx * ny, nx * nu]
        assert sum(sizes) == flt.theta.size == parameter_counts(nx, ny, nu).shared


def test_eq_6_26b():
    nx, ny, nu = sp.symbols("n_x n_y n_u", positive=True, integer=True)
    assert sp.expand(nx * nx + nx * ny + nx * nu - nx * (nx + ny + nu)) == 0
    assert all(parameter_counts(a, b, c).shared == a * (a + b + c) for a in (1, 3) for b in (1, 2) for c in (0, 1))


def test_eq_6_28a():
    for nx, ny, nu in [(1, 1, 0), (3, 2, 1), (2, 3, 2)]:
        full = [np.eye(nx), np.zeros((nx, nx)), np.zeros((nx, ny)), np.zeros((nx, nu)), np.zeros((nx, nu))]
        count = nx * nx + nx * nx + nx * ny + nx * nu + nx * nu
        assert sum(b.size for b in full) == np.hstack(full).size == count == parameter_counts(nx, ny, nu).with_fixed


def test_eq_6_28b():
    nx, ny, nu = sp.symbols("n_x n_y n_u", positive=True, integer=True)
    assert sp.expand(nx * nx + nx * nx + nx * ny + nx * nu + nx * nu - nx * (2 * nx + ny + 2 * nu)) == 0
    assert all(parameter_counts(a, b, c).with_fixed == a * (2 * a + b + 2 * c)
               for a in (1, 3) for b in (1, 2) for c in (0, 1))


def test_eq_6_30(simple_record):
    # z_k = G0 [y; u] + rho_k with rho_k = delta_k + e_k (6.31), delta_k = x_k - x_(k|k) (6.29): exact on a record
    tr, _, z = simple_record
    xf = steady_state_kalman(SIMPLE).filter.apply(tr.y)
    rho = (tr.x - xf) + (z - tr.x)
    assert close(z, xf + rho)
    assert np.max(np.abs(rho)) > 0.1


# -- (6.7), (6.34), (6.37)-(6.39): the direct estimate and its use ----------------------------------------------

E3 = stationary_initial(LinearStateSpace([[0.8]], [[3.0]], [[0.1**2]], [[0.158**2]]))  # Table 7.1, E3
E3_SIGMA_E = np.array([[0.05265**2]])


@pytest.fixture(scope="module")
def direct_fit():
    rng = np.random.default_rng(67)
    tr = simulate(E3, 40_000, rng)
    data = IdentificationData(y=tr.y, z=desired_variable(tr.x, E3_SIGMA_E, rng))
    return data, fit_oe(data)


def test_eq_6_7(direct_fit):
    data, fit = direct_fit
    theta = fit.theta

    def J(th):  # (6.7): the mean of the squared estimation errors
        eps = oe_residuals(th, data)
        return np.sum(eps**2) / len(eps)

    assert J(theta) == pytest.approx(fit.cost, rel=1e-9)
    rng = np.random.default_rng(7)
    for _ in range(10):  # the estimate minimizes J: every small step raises it
        step = rng.normal(size=theta.shape) * 1e-3
        assert J(theta + step) > J(theta)


def test_eq_6_34a(direct_fit):
    # G(z^-1; theta_DF) -> G0(z^-1; theta_0): frequency responses B_y/(1 - A1 z^-1) within 5 % on a 40 000-sample record
    _, fit = direct_fit
    f0 = steady_state_kalman(E3).filter
    w = np.linspace(0, np.pi, 64)
    zi = np.exp(-1j * w)
    g = fit.filter.By0[0, 0] / (1 - fit.filter.A1[0, 0] * zi)
    g0 = f0.By0[0, 0] / (1 - f0.A1[0, 0] * zi)
    assert np.max(np.abs(g - g0) / np.abs(g0)) < 0.05    # achieved 0.0007


def test_eq_6_34b(direct_fit):
    _, fit = direct_fit
    theta0 = steady_state_kalman(E3).filter.theta
    assert np.max(np.abs(fit.theta - theta0)) < 0.03     # achieved 0.0005 (40 000 samples)


def test_eq_6_37(steady):
    tr, u, ss, _ = steady
    theta = ss.filter.theta
    z = np.zeros((400, 3))
    for k in range(1, 400):   # z_(k|k) = theta Phi_k, from z_(0|0) = 0, with the column regressor of (6.38) corrected
        z[k] = (theta @ _phi_column(z[k - 1], tr.y[k], u[k - 1]))[:, 0]
    assert close(z[1:], ss.filter.apply(tr.y[1:], u[1:], z0=np.zeros(3), u_prev=u[0]))


def test_eq_6_38(steady, record_property):
    tr, u, ss, _ = steady
    x = ss.filter.apply(tr.y, u)
    printed = np.hstack([x[9][None, :], tr.y[10][None, :], u[9][None, :]])  # [z^T]_(1 x nx) [y^T]_(1 x ny) [u^T]_(1 x nu)
    assert printed.shape == (1, 6)                                         # a row, not (nx + ny + nu) x 1
    with pytest.raises(ValueError):
        _ = ss.filter.theta @ printed
    corrected = _phi_column(x[9], tr.y[10], u[9])
    record_property("printed_shape", f"{printed.shape[0]}x{printed.shape[1]}: theta (3x6) Phi_k undefined")
    record_property("corrected_gap", gap((ss.filter.theta @ corrected)[:, 0], x[10]))
    assert corrected.shape == (6, 1) and close((ss.filter.theta @ corrected)[:, 0], x[10])


def test_eq_6_39a(direct_fit, record_property):
    data, fit = direct_fit
    blocks = [fit.filter.A1, fit.filter.By0, fit.filter.Bu1]
    nx, ny, nu = 1, 1, 0
    printed = np.hstack(blocks).T
    assert printed.shape == (nx + ny + nu, nx)                  # the transpose is not in R^(nx x (nx + ny + nu))
    assert printed.shape != (nx, nx + ny + nu)
    assert np.hstack(blocks).shape == (nx, nx + ny + nu) == fit.theta.shape
    x = fit.filter.apply(data.y)
    record_property("printed_shape", f"{printed.shape[0]}x{printed.shape[1]}, not 1x2 (n_x x (n_x + n_y + n_u))")
    record_property("corrected_gap", gap(np.hstack(blocks) @ _phi_column(x[9], data.y[10], np.zeros(0)), x[10][:, None]))
    assert close(np.hstack(blocks) @ _phi_column(x[9], data.y[10], np.zeros(0)), x[10][:, None])


def test_eq_6_39b(steady):
    # the entries theta_ij fill a Delta x Box = nx x (nx + ny + nu) array, as the package's theta of the 3-state filter
    theta = steady[2].filter.theta
    assert theta.shape == (3, 3 + 2 + 1)
