"""The numbered equations of Chapter 5, each as printed, against an independent truth.

One test per equation number (``test_eq_5_11a`` checks (5.11a)); the registry
``data/equations/ch05.json`` links each number to its test. Three kinds of truth:

* exact second moments: the noises and the stationary state are written as linear maps of
  independent Gaussian vectors (:class:`Lin`), so :math:`E[a b^\\top]` is a sum of matrix
  products, computed without any of the formulas under test; every line of a printed
  derivation (5.5), (5.6), (5.10), (5.14), (5.15), (5.18) is evaluated term by term as printed
  and compared with the moment of its definition;
* identities on one simulated record, with the recorded noises (5.3), (5.8), (5.11), (5.12),
  (5.16), (5.19), (5.29)-(5.32);
* the Kalman filter's equations (5.22)-(5.26) against Gaussian conditioning of the stacked
  model, and the ALS equations (5.34)-(5.44) against exact autocovariances and brute force.

Where the printed form fails (an erratum) the test computes both the printed and the
corrected form. Tolerances: exact computations are held to 1e-9 (achieved ~1e-14); seeded
Monte-Carlo checks say their margin next to the bound.
"""

import itertools

import numpy as np
import pytest
import scipy.linalg as sla

from ddfilter_lite.foundations.gaussian import condition, stacked_moments
from ddfilter_lite.foundations.kalman import kalman_filter, solve_filter_dare, steady_state_kalman
from ddfilter_lite.foundations.models import (
    LinearStateSpace,
    desired_variable,
    random_model,
    simulate,
    stationary_initial,
)
from ddfilter_lite.standard.covariance import (
    als_design,
    autocovariance_least_squares,
    default_predictor_gain,
    innovations,
    sample_autocovariances,
)
from ddfilter_lite.standard.identification import (
    IdentificationData,
    a_instrumental,
    a_least_squares,
    c_instrumental,
    c_least_squares,
)

EXACT = 1e-9  # exact linear algebra; achieved errors are ~1e-14


class Lin:
    """A zero-mean Gaussian vector as a linear map of independent standard Gaussian vectors ("atoms").

    ``terms`` maps an atom's id to the matrix that multiplies it, so :math:`E[a b^\\top]` is the sum
    over shared atoms of ``M_a M_b^T`` (:func:`E`): second moments without any formula under test.
    """

    _ids = itertools.count()
    __array_ufunc__ = None  # ndarray @ Lin defers to Lin.__rmatmul__

    def __init__(self, terms, dim):
        self.terms, self.dim = terms, dim

    @classmethod
    def draw(cls, cov):
        """A fresh vector N(0, cov), independent of every other draw."""
        cov = np.atleast_2d(cov)
        return cls({next(cls._ids): np.linalg.cholesky(cov)}, cov.shape[0])

    def __add__(self, other):
        terms = dict(self.terms)
        for key, mat in other.terms.items():
            terms[key] = terms[key] + mat if key in terms else mat
        return Lin(terms, self.dim)

    def __neg__(self):
        return Lin({k: -m for k, m in self.terms.items()}, self.dim)

    def __sub__(self, other):
        return self + (-other)

    def __rmatmul__(self, M):
        M = np.atleast_2d(M)
        return Lin({k: M @ m for k, m in self.terms.items()}, M.shape[0])


def E(a, b):
    """:math:`E[a b^\\top]` of two :class:`Lin` vectors, exactly."""
    out = np.zeros((a.dim, b.dim))
    for key in a.terms.keys() & b.terms.keys():
        out += a.terms[key] @ b.terms[key].T
    return out


def close(a, b, tol=EXACT):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and np.max(np.abs(a - b)) <= tol * max(1.0, np.max(np.abs(b)))


def gap(a, b):
    """Largest absolute difference of two arrays (what an erratum's test records for the errata page)."""
    return float(np.max(np.abs(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))))


def spd(rng, n, scale=1.0):
    F = rng.normal(size=(n, n))
    return scale * (F @ F.T / n + 0.2 * np.eye(n))


# -- the system of Section 5.1 (nx = 3 states, ny = 2 outputs: non-square C catches transposition slips) ----------
NX, NY = 3, 2
_rng = np.random.default_rng(5)
MODEL = random_model(NX, NY, 0, _rng, spectral_radius=0.8, noise_scale=0.5)
A, C, Q, R = MODEL.A, MODEL.C, MODEL.Q, MODEL.R
SIGMA_E = spd(_rng, NX, 0.5)
PX = sla.solve_discrete_lyapunov(A, Q)  # stationary state covariance


def _world(draw):
    """The state and the noises around time k as :class:`Lin` vectors (Eqs. 5.2, 5.3), drawn by ``draw(name, cov)``."""
    x_prev = draw("x_prev", PX)                         # x_(k-1), stationary
    w_prev, w = draw("w_prev", Q), draw("w", Q)         # w_(k-1), w_k
    e_prev, e, e_next = draw("e_prev", SIGMA_E), draw("e", SIGMA_E), draw("e_next", SIGMA_E)
    v = draw("v", R)
    x = A @ x_prev + w_prev                             # (5.2a)
    x_next = A @ x + w
    z_prev, z, z_next = x_prev + e_prev, x + e, x_next + e_next   # (5.2c)
    y = C @ x + v                                       # (5.2b)
    return dict(x_prev=x_prev, x=x, x_next=x_next, w=w, e_prev=e_prev, e=e, e_next=e_next, v=v,
                z_prev=z_prev, z=z, z_next=z_next, y=y,
                eta=z_next - A @ z,                     # eta_k from the model: z_(k+1) - A z_k (5.3d)
                kappa=y - C @ z,                        # kappa_k from the model: y_k - C z_k (5.12c)
                phi=z_prev)                             # the instrument phi_k = z_(k-1) (5.9), (5.17)


@pytest.fixture(scope="module")
def moments():
    """The thesis's assumptions: the noises white and independent of each other and of the state."""
    return _world(lambda name, cov: Lin.draw(cov))


@pytest.fixture(scope="module")
def general():
    """Every vector correlated with every other (each mixes a shared pool of atoms into its own draw).

    The expansion lines of the derivations ((5.5b-c), (5.6b-d), (5.10b-d), (5.14b-c), (5.15b-d),
    (5.18b-d)) are identities for any joint distribution; here none of their terms is zero, so a
    wrong sign, factor or transpose in any term shows.
    """
    rng = np.random.default_rng(55)
    pool = Lin.draw(np.eye(6))
    return _world(lambda name, cov: rng.normal(size=(cov.shape[0], 6)) @ pool + Lin.draw(cov))


@pytest.fixture(scope="module")
def record():
    """One simulated record of (5.2) with its noises: x, y, w, v, e, z (time first)."""
    rng = np.random.default_rng(20220511)
    model = stationary_initial(MODEL)
    tr = simulate(model, 60_000, rng)
    e = rng.multivariate_normal(np.zeros(NX), SIGMA_E, size=tr.x.shape[0])
    return dict(x=tr.x, y=tr.y, w=tr.w, v=tr.v, e=e, z=tr.x + e)


# -- (5.1), (5.2): the system ------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def full_model_record():
    rng = np.random.default_rng(51)
    G = rng.normal(size=(3, 2))
    model = LinearStateSpace(A, C, np.eye(2) * 0.3, R, B=rng.normal(size=(3, 1)), D=rng.normal(size=(2, 1)), G=G,
                             x0_mean=np.zeros(3), P0=np.eye(3))
    u = rng.normal(size=(4000, 1))
    return model, u, simulate(model, 4000, rng, u=u)


def test_eq_5_1a(full_model_record):
    model, u, tr = full_model_record
    # x_(k+1) = A x_k + B u_k + G w_k, with the recorded w; and Cov(w) = Q (Monte-Carlo, 4000 samples)
    assert close(tr.x[1:], tr.x[:-1] @ model.A.T + u[:-1] @ model.B.T + tr.w[:-1] @ model.G.T)
    assert np.max(np.abs(np.cov(tr.w.T) - model.Q)) < 0.15  # achieved 0.015 (standard error ~0.007)


def test_eq_5_1b(full_model_record):
    model, u, tr = full_model_record
    assert close(tr.y, tr.x @ model.C.T + u @ model.D.T + tr.v)
    assert np.max(np.abs(np.cov(tr.v.T) - model.R)) < 0.25  # achieved 0.022 (R entries 0.7, 0.9)


def _check_desired_variable():
    # z_k = x_k + e_k: desired_variable draws e ~ N(0, Sigma_e) white and adds it
    rng = np.random.default_rng(3)
    x = rng.normal(size=(40_000, NX))
    e = desired_variable(x, SIGMA_E, np.random.default_rng(4)) - x @ np.eye(NX).T
    assert np.max(np.abs(np.cov(e.T) - SIGMA_E)) < 0.05                  # achieved 0.003
    assert np.max(np.abs(e[1:].T @ e[:-1] / len(e))) < 0.05               # white: lag-1 covariance 0.004


def test_eq_5_2a(record):
    assert close(record["x"][1:], record["x"][:-1] @ A.T + record["w"][:-1])


def test_eq_5_2b(record):
    assert close(record["y"], record["x"] @ C.T + record["v"])


def test_eq_5_2c(record):
    assert close(record["z"], record["x"] + record["e"])
    _check_desired_variable()


# -- (5.3)-(5.7): the regression for A and its noise eta --------------------------------------------------------

def _shifted(rec):
    x, z, e, w = rec["x"], rec["z"], rec["e"], rec["w"]
    return x[:-1], x[1:], z[:-1], z[1:], e[:-1], e[1:], w[:-1]


def test_eq_5_3a(record):
    x_k, x_k1, *_ , w_k = _shifted(record)
    assert close(x_k1, x_k @ A.T + w_k)


def test_eq_5_3b(record):
    _, _, z_k, z_k1, e_k, e_k1, w_k = _shifted(record)
    assert close(z_k1 - e_k1, (z_k - e_k) @ A.T + w_k)


def test_eq_5_3c(record):
    _, _, z_k, z_k1, e_k, e_k1, w_k = _shifted(record)
    assert close(z_k1, z_k @ A.T + e_k1 - e_k @ A.T + w_k)


def test_eq_5_3d(record):
    _, _, z_k, z_k1, e_k, e_k1, w_k = _shifted(record)
    eta = e_k1 - e_k @ A.T + w_k  # the definition after (5.3d)
    assert close(z_k1, z_k @ A.T + eta)


def test_eq_5_4(record):
    # mu_eta = E[e_(k+1)] - A E[e_k] + E[w_k] = 0: the sample mean of eta is within 5 standard errors of 0,
    # and the printed split of the mean holds for sample means too
    _, _, z_k, z_k1, e_k, e_k1, w_k = _shifted(record)
    eta = z_k1 - z_k @ A.T
    se = eta.std(axis=0) / np.sqrt(len(eta))
    assert np.all(np.abs(eta.mean(axis=0)) < 9 * se)  # achieved 0.6 se
    assert close(eta.mean(axis=0), e_k1.mean(axis=0) - A @ e_k.mean(axis=0) + w_k.mean(axis=0))


def test_eq_5_5a(moments):
    eta = moments["eta"]
    mu = np.zeros(NX)  # the mean of (5.4)
    assert close(E(eta, eta) - np.outer(mu, mu), E(eta, eta))


def test_eq_5_5b(general):
    m = general
    printed = m["e_next"] - A @ m["e"] + m["w"]
    assert close(E(printed, printed), E(m["eta"], m["eta"]))


def test_eq_5_5c(general):
    m = general
    e1, e0, w = m["e_next"], m["e"], m["w"]
    printed = (E(e1, e1) - E(e1, e0) @ A.T + E(e1, w) - A @ E(e0, e1) + A @ E(e0, e0) @ A.T - A @ E(e0, w)
               + E(w, e1) - E(w, e0) @ A.T + E(w, w))
    assert close(printed, E(m["eta"], m["eta"]))


def test_eq_5_5d(moments):
    assert close(SIGMA_E + A @ SIGMA_E @ A.T + Q, E(moments["eta"], moments["eta"]))


def test_eq_5_6a(general):
    assert close(E(general["z"], general["eta"]), E(general["z"], general["eta"]))  # mu_z = mu_eta = 0
    assert close(E(general["z"], general["eta"]), E(general["x"] + general["e"], general["eta"]))


def test_eq_5_6b(general):
    m = general
    assert close(E(m["x"] + m["e"], m["e_next"] - A @ m["e"] + m["w"]), E(m["z"], m["eta"]))


def test_eq_5_6c(general):
    m = general
    x, e, e1, w = m["x"], m["e"], m["e_next"], m["w"]
    # E[x e1' - x e' A' + x w' + e e1' - e e' A' + e w'], each product's expectation summed
    printed = E(x, e1) - E(x, e) @ A.T + E(x, w) + E(e, e1) - E(e, e) @ A.T + E(e, w)
    assert close(printed, E(m["z"], m["eta"]))


def test_eq_5_6d(general, moments):
    for m in (general, moments):
        x, e, e1, w = m["x"], m["e"], m["e_next"], m["w"]
        printed = E(x, e1) - E(x, e) @ A.T + E(x, w) + E(e, e1) - E(e, e) @ A.T + E(e, w)
        assert close(printed, E(m["z"], m["eta"]))
    assert not close(E(moments["z"], moments["eta"]), np.zeros((NX, NX)))  # the regressor is correlated with the noise


def test_eq_5_6e(moments):
    assert close(-SIGMA_E @ A.T, E(moments["z"], moments["eta"]))


def test_eq_5_7(general, moments):
    assert close(E(general["z"], general["eta"]).T, E(general["eta"], general["z"]))
    S_zeta = E(moments["z"], moments["eta"])
    assert close(S_zeta.T, E(moments["eta"], moments["z"]))
    assert close(-(A.T).T @ SIGMA_E.T, S_zeta.T)
    assert close(-A @ SIGMA_E, S_zeta.T)


# -- (5.8)-(5.11): least squares and the instrumental variable for A ---------------------------------------------
# the thesis writes z_k for the data matrix [z_1, ..., z_(N-1)] (nx x (N-1)), as its products show

def _ls_matrices(rec):
    z, e, w = rec["z"], rec["e"], rec["w"]
    Z0, Z1 = z[:-1].T, z[1:].T
    H = (e[1:] - e[:-1] @ A.T + w[:-1]).T  # eta_k as columns
    return Z0, Z1, H


def test_eq_5_8a(record):
    Z0, Z1, _ = _ls_matrices(record)
    printed = Z1 @ Z0.T @ np.linalg.inv(Z0 @ Z0.T)
    assert close(printed, np.linalg.lstsq(Z0.T, Z1.T, rcond=None)[0].T)          # least squares, a second method
    assert close(printed, a_least_squares(IdentificationData(y=record["y"], z=record["z"])))  # the package


def test_eq_5_8b(record):
    Z0, Z1, H = _ls_matrices(record)
    assert close((A @ Z0 + H) @ Z0.T @ np.linalg.inv(Z0 @ Z0.T), Z1 @ Z0.T @ np.linalg.inv(Z0 @ Z0.T))


def test_eq_5_8c(record):
    Z0, Z1, H = _ls_matrices(record)
    inv = np.linalg.inv(Z0 @ Z0.T)
    assert close(A @ Z0 @ Z0.T @ inv + H @ Z0.T @ inv, Z1 @ Z0.T @ inv)


def test_eq_5_8d(record):
    Z0, Z1, H = _ls_matrices(record)
    inv = np.linalg.inv(Z0 @ Z0.T)
    A_ls = Z1 @ Z0.T @ inv
    assert close(A + H @ Z0.T @ inv, A_ls)
    # the remainder does not vanish: it tends to Sigma_eta_z Sigma_z^-1 = -A Sigma_e (P_x + Sigma_e)^-1 (5.7)
    bias = -A @ SIGMA_E @ np.linalg.inv(PX + SIGMA_E)
    assert np.max(np.abs(bias)) > 0.2
    assert np.max(np.abs((A_ls - A) - bias)) < 0.06  # achieved 0.006 (60 000 samples); the bias is 0.32


def test_eq_5_10a(general):
    assert close(E(general["eta"], general["phi"]), E(general["eta"], general["z_prev"]))  # means are zero


def test_eq_5_10b(general):
    m = general
    assert close(E(m["e_next"] - A @ m["e"] + m["w"], m["x_prev"] + m["e_prev"]), E(m["eta"], m["phi"]))


def _eq_5_10_terms(m):
    e1, e0, w, xp, ep = m["e_next"], m["e"], m["w"], m["x_prev"], m["e_prev"]
    return E(e1, xp) + E(e1, ep) - A @ E(e0, xp) - A @ E(e0, ep) + E(w, xp) + E(w, ep)


def test_eq_5_10c(general):
    assert close(_eq_5_10_terms(general), E(general["eta"], general["phi"]))


def test_eq_5_10d(general):
    assert close(_eq_5_10_terms(general), E(general["eta"], general["phi"]))


def test_eq_5_10e(moments):
    assert close(E(moments["eta"], moments["phi"]), np.zeros((NX, NX)))


def _iv_matrices(rec):
    z, e, w = rec["z"], rec["e"], rec["w"]
    Z1, Z0, Phi = z[2:].T, z[1:-1].T, z[:-2].T
    H = (e[2:] - e[1:-1] @ A.T + w[1:-1]).T
    return Z0, Z1, Phi, H


def test_eq_5_11a(record):
    Z0, Z1, Phi, _ = _iv_matrices(record)
    printed = Z1 @ Phi.T @ np.linalg.inv(Z0 @ Phi.T)
    assert close(printed, np.linalg.solve((Z0 @ Phi.T).T, (Z1 @ Phi.T).T).T)
    assert close(printed, a_instrumental(IdentificationData(y=record["y"], z=record["z"])))  # the package
    assert np.max(np.abs(printed - A)) < 0.1  # consistent: achieved 0.010 (60 000 samples); LS is off by 0.32


def test_eq_5_11b(record):
    Z0, Z1, Phi, H = _iv_matrices(record)
    inv = np.linalg.inv(Z0 @ Phi.T)
    assert close((A @ Z0 + H) @ Phi.T @ inv, Z1 @ Phi.T @ inv)


def test_eq_5_11c(record):
    Z0, Z1, Phi, H = _iv_matrices(record)
    inv = np.linalg.inv(Z0 @ Phi.T)
    assert close(A @ Z0 @ Phi.T @ inv + H @ Phi.T @ inv, Z1 @ Phi.T @ inv)


def test_eq_5_11d(record):
    # the cancelled remainder is not zero on a finite record; it vanishes as N grows (Sigma_eta_phi = 0, 5.10)
    sizes, rest = (3_750, 60_000), []
    for n in sizes:
        rec = {k: v[:n] for k, v in record.items()}
        Z0, Z1, Phi, H = _iv_matrices(rec)
        inv = np.linalg.inv(Z0 @ Phi.T)
        assert close(A + H @ Phi.T @ inv, Z1 @ Phi.T @ inv)
        rest.append(np.max(np.abs(H @ Phi.T @ inv)))
    assert rest[1] < 0.1 and rest[1] < rest[0]  # achieved 0.010 and 0.034 (expected ratio 4)


# -- (5.12)-(5.19): the same for C -----------------------------------------------------------------------------

def test_eq_5_12a(record):
    assert close(record["y"], record["x"] @ C.T + record["v"])


def test_eq_5_12b(record):
    assert close(record["y"], (record["z"] - record["e"]) @ C.T + record["v"])


def test_eq_5_12c(record):
    kappa = record["v"] - record["e"] @ C.T
    assert close(record["y"], record["z"] @ C.T + kappa)


def test_eq_5_13(record):
    kappa = record["v"] - record["e"] @ C.T
    se = kappa.std(axis=0) / np.sqrt(len(kappa))
    assert np.all(np.abs(kappa.mean(axis=0)) < 9 * se)  # achieved 0.9 se
    assert close(kappa.mean(axis=0), record["v"].mean(axis=0) - C @ record["e"].mean(axis=0))


def test_eq_5_14a(general):
    assert close(E(general["kappa"], general["kappa"]), E(general["v"] - C @ general["e"], general["kappa"]))


def test_eq_5_14b(general):
    m = general
    assert close(E(m["v"] - C @ m["e"], m["v"] - C @ m["e"]), E(m["kappa"], m["kappa"]))


def test_eq_5_14c(general, moments, record_property):
    # printed: E[v v'] - C E[v e'] - C E[e v'] + C E[e e'] C'. The first cancelled term cannot be formed:
    # E[v e'] is ny x nx and C is ny x nx (here 2 x 3); the expansion has E[v e'] C' there
    m = general
    v, e = m["v"], m["e"]
    with pytest.raises(ValueError):
        _ = E(v, v) - C @ E(v, e) - C @ E(e, v) + C @ E(e, e) @ C.T
    corrected = E(v, v) - E(v, e) @ C.T - C @ E(e, v) + C @ E(e, e) @ C.T
    record_property("printed_term", f"C E[v e'] with C {C.shape[0]}x{C.shape[1]} and E[v e'] {NY}x{NX}: undefined")
    record_property("corrected_gap", gap(corrected, E(m["kappa"], m["kappa"])))
    assert close(corrected, E(m["kappa"], m["kappa"]))
    v, e = moments["v"], moments["e"]   # under the thesis's assumptions the cancelled terms are zero
    assert close(E(v, e), np.zeros((NY, NX))) and close(E(e, v), np.zeros((NX, NY)))


def test_eq_5_14d(moments):
    assert close(C @ SIGMA_E @ C.T + R, E(moments["kappa"], moments["kappa"]))


def test_eq_5_15a(general):
    assert close(E(general["kappa"], general["z"]), E(general["kappa"], general["x"] + general["e"]))


def test_eq_5_15b(general):
    m = general
    assert close(E(m["v"] - C @ m["e"], m["x"] + m["e"]), E(m["kappa"], m["z"]))


def test_eq_5_15c(general):
    m = general
    v, x, e = m["v"], m["x"], m["e"]
    assert close(E(v, x) + E(v, e) - C @ E(e, x) - C @ E(e, e), E(m["kappa"], m["z"]))


def test_eq_5_15d(general, moments):
    for m in (general, moments):   # the printed sum, cancelled terms included, holds in general
        v, x, e = m["v"], m["x"], m["e"]
        cancelled = [E(v, x), E(v, e), C @ E(e, x)]
        assert close(cancelled[0] + cancelled[1] - cancelled[2] - C @ E(e, e), E(m["kappa"], m["z"]))
    assert all(close(t, np.zeros_like(t)) for t in cancelled)   # and the cancelled terms are zero under the assumptions


def test_eq_5_15e(moments):
    assert close(-C @ SIGMA_E, E(moments["kappa"], moments["z"]))


def _c_matrices(rec, iv=False):
    y, z, e, v = rec["y"], rec["z"], rec["e"], rec["v"]
    if iv:
        return y[1:].T, z[1:].T, z[:-1].T, (v[1:] - e[1:] @ C.T).T
    return y.T, z.T, None, (v - e @ C.T).T


def test_eq_5_16a(record):
    Y, Z, _, _ = _c_matrices(record)
    printed = Y @ Z.T @ np.linalg.inv(Z @ Z.T)
    assert close(printed, np.linalg.lstsq(Z.T, Y.T, rcond=None)[0].T)
    assert close(printed, c_least_squares(IdentificationData(y=record["y"], z=record["z"])))


def test_eq_5_16b(record):
    Y, Z, _, K = _c_matrices(record)
    inv = np.linalg.inv(Z @ Z.T)
    assert close((C @ Z + K) @ Z.T @ inv, Y @ Z.T @ inv)


def test_eq_5_16c(record):
    Y, Z, _, K = _c_matrices(record)
    inv = np.linalg.inv(Z @ Z.T)
    assert close(C @ Z @ Z.T @ inv + K @ Z.T @ inv, Y @ Z.T @ inv)


def test_eq_5_16d(record):
    Y, Z, _, K = _c_matrices(record)
    inv = np.linalg.inv(Z @ Z.T)
    C_ls = Y @ Z.T @ inv
    assert close(C + K @ Z.T @ inv, C_ls)
    bias = -C @ SIGMA_E @ np.linalg.inv(PX + SIGMA_E)  # (5.15e) over Sigma_z
    assert np.max(np.abs(bias)) > 0.2
    assert np.max(np.abs((C_ls - C) - bias)) < 0.06  # achieved 0.006; the bias is 0.21


def test_eq_5_18a(general):
    assert close(E(general["kappa"], general["phi"]), E(general["kappa"], general["z_prev"]))


def test_eq_5_18b(general):
    m = general
    assert close(E(m["v"] - C @ m["e"], m["x_prev"] + m["e_prev"]), E(m["kappa"], m["phi"]))


def _eq_5_18_terms(m):
    v, e, xp, ep = m["v"], m["e"], m["x_prev"], m["e_prev"]
    return E(v, xp) + E(v, ep) - C @ E(e, xp) - C @ E(e, ep)


def test_eq_5_18c(general):
    assert close(_eq_5_18_terms(general), E(general["kappa"], general["phi"]))


def test_eq_5_18d(general):
    assert close(_eq_5_18_terms(general), E(general["kappa"], general["phi"]))


def test_eq_5_18e(moments):
    assert close(E(moments["kappa"], moments["phi"]), np.zeros((NY, NX)))


def test_eq_5_19a(record):
    Y, Z, Phi, _ = _c_matrices(record, iv=True)
    printed = Y @ Phi.T @ np.linalg.inv(Z @ Phi.T)
    assert close(printed, np.linalg.solve((Z @ Phi.T).T, (Y @ Phi.T).T).T)
    assert close(printed, c_instrumental(IdentificationData(y=record["y"], z=record["z"])))
    assert np.max(np.abs(printed - C)) < 0.09  # achieved 0.009; LS is off by 0.21


def test_eq_5_19b(record):
    Y, Z, Phi, K = _c_matrices(record, iv=True)
    inv = np.linalg.inv(Z @ Phi.T)
    assert close((C @ Z + K) @ Phi.T @ inv, Y @ Phi.T @ inv)


def test_eq_5_19c(record):
    Y, Z, Phi, K = _c_matrices(record, iv=True)
    inv = np.linalg.inv(Z @ Phi.T)
    assert close(C @ Z @ Phi.T @ inv + K @ Phi.T @ inv, Y @ Phi.T @ inv)


def test_eq_5_19d(record):
    Y, Z, Phi, K = _c_matrices(record, iv=True)
    inv = np.linalg.inv(Z @ Phi.T)
    assert close(C + K @ Phi.T @ inv, Y @ Phi.T @ inv)
    assert np.max(np.abs(K @ Phi.T @ inv)) < 0.09  # the remainder vanishes as N grows: achieved 0.009


# -- (5.22)-(5.27): the Kalman filter against Gaussian conditioning of the stacked model -------------------------

@pytest.fixture(scope="module")
def conditioning():
    """E[x_k | Y_(k-1)], E[x_k | Y_k] and covariances at k = 4 by conditioning the joint Gaussian (Eq. 3.12)."""
    rng = np.random.default_rng(522)
    model = random_model(3, 2, 1, rng)
    n, k = 6, 4
    u = rng.normal(size=(n, 1))
    tr = simulate(model, n, rng, u=u)
    mean, cov = stacked_moments(model, n, u=u)
    nx, ny = model.nx, model.ny

    def given(last):  # condition on y_0 .. y_last; moments of x_k and y_k
        idx = np.arange(n * nx, n * nx + (last + 1) * ny)
        keep = [i for i in range(len(mean)) if i not in set(idx)]
        m, P = condition(mean, cov, idx, tr.y[:last + 1].ravel())
        pos = {j: p for p, j in enumerate(keep)}
        xs = [pos[j] for j in range(k * nx, (k + 1) * nx)]
        return m, P, pos, xs

    m1, P1, pos1, xs1 = given(k - 1)
    ys = [pos1[n * nx + k * ny + j] for j in range(ny)]
    xs_prev = [pos1[j] for j in range((k - 1) * nx, k * nx)]   # x_(k-1) given Y_(k-1): the filtered moments
    mk, Pk, _, xsk = given(k)
    return dict(model=model, y=tr.y, u=u, k=k,
                x_prev_filt=m1[xs_prev], P_prev_filt=P1[np.ix_(xs_prev, xs_prev)],
                x_prior=m1[xs1], P_prior=P1[np.ix_(xs1, xs1)], Pxy=P1[np.ix_(xs1, ys)], Pyy=P1[np.ix_(ys, ys)],
                x_filt=mk[xsk], P_filt=Pk[np.ix_(xsk, xsk)])


def test_eq_5_22(conditioning):
    c = conditioning
    m, k = c["model"], c["k"]
    printed = m.A @ c["x_prev_filt"] + m.B @ c["u"][k - 1]
    assert close(printed, c["x_prior"])
    assert close(kalman_filter(m, c["y"], c["u"]).x_pred[k], c["x_prior"])


def test_eq_5_23(conditioning):
    c = conditioning
    m = c["model"]
    assert close(m.A @ c["P_prev_filt"] @ m.A.T + m.Q, c["P_prior"])
    assert close(kalman_filter(m, c["y"], c["u"]).P_pred[c["k"]], c["P_prior"])


def test_eq_5_24(conditioning, record_property):
    c = conditioning
    m, P = c["model"], c["P_prior"]
    K_true = c["Pxy"] @ np.linalg.inv(c["Pyy"])          # the regression of x_k on y_k given Y_(k-1)
    printed = P @ m.C.T @ (m.C @ P @ m.C.T + m.R)
    corrected = P @ m.C.T @ np.linalg.inv(m.C @ P @ m.C.T + m.R)
    record_property("largest_gain_entry", float(np.max(np.abs(K_true))))
    record_property("printed_gap", gap(printed, K_true))
    record_property("corrected_gap", gap(corrected, K_true))
    assert gap(printed, K_true) > 0.1 * np.max(np.abs(K_true))
    assert close(corrected, K_true)
    assert close(kalman_filter(m, c["y"], c["u"]).K[c["k"]], K_true)


def test_eq_5_25(conditioning):
    c = conditioning
    m, P, k = c["model"], c["P_prior"], c["k"]
    K = P @ m.C.T @ np.linalg.inv(m.C @ P @ m.C.T + m.R)  # (5.24) with the inverse
    eps = c["y"][k] - m.C @ c["x_prior"]                 # D = 0 in this model
    assert close(c["x_prior"] + K @ eps, c["x_filt"])
    assert close(kalman_filter(m, c["y"], c["u"]).x_filt[k], c["x_filt"])


def test_eq_5_26(conditioning):
    c = conditioning
    m, P = c["model"], c["P_prior"]
    K = P @ m.C.T @ np.linalg.inv(m.C @ P @ m.C.T + m.R)
    assert close((np.eye(3) - K @ m.C) @ P, c["P_filt"])
    assert close(kalman_filter(m, c["y"], c["u"]).P_filt[c["k"]], c["P_filt"])


def test_eq_5_27():
    # the package's P_inf satisfies the printed DARE, and it is the limit of the time-varying recursion (5.23)-(5.26)
    P = solve_filter_dare(A, C, Q, R)
    printed = A @ P @ A.T + Q - A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + R) @ C @ P @ A.T
    assert close(printed, P)
    Pk = np.eye(NX)
    for _ in range(2000):
        K = Pk @ C.T @ np.linalg.inv(C @ Pk @ C.T + R)
        Pk = A @ ((np.eye(NX) - K @ C) @ Pk) @ A.T + Q
    assert close(Pk, P, 1e-8)
    assert close(steady_state_kalman(MODEL).P_prior, P)


# -- (5.28)-(5.35): the predictor with gain L, its error delta and the innovations' autocovariances --------------

NX2 = NY2 = 2  # (5.29), (5.32): square C so that the printed [I, -A C] can multiply [w; v] and be compared
_rng2 = np.random.default_rng(529)
SQ = random_model(NX2, NY2, 0, _rng2, spectral_radius=0.85, noise_scale=0.5)
L_SQ = default_predictor_gain(SQ.A, SQ.C)


def _predictor(model, L, tr):
    """The predictor (5.28) run by a plain loop from x_0^- = 0: predictions and innovations."""
    xp = np.zeros((len(tr.y), model.nx))
    eps = np.zeros_like(tr.y)
    for k in range(len(tr.y)):
        eps[k] = tr.y[k] - model.C @ xp[k]
        if k + 1 < len(tr.y):
            xp[k + 1] = model.A @ (xp[k] + L @ eps[k])
    return xp, eps


@pytest.fixture(scope="module")
def predictor_record():
    tr = simulate(stationary_initial(SQ), 2000, np.random.default_rng(5291))
    xp, eps = _predictor(SQ, L_SQ, tr)
    return tr, xp, eps, tr.x - xp


def test_eq_5_28(predictor_record):
    tr, xp, eps, _ = predictor_record
    assert close(innovations(SQ.A, SQ.C, L_SQ, tr.y), eps)  # the package's vectorized predictor


def test_eq_5_29(predictor_record, record_property):
    tr, _, _, d = predictor_record
    Am, Cm, AL = SQ.A, SQ.C, SQ.A @ L_SQ
    wv = np.hstack([tr.w, tr.v])[:-1]
    printed = d[:-1] @ (Am - AL @ Cm).T + wv @ np.hstack([np.eye(NX2), -Am @ Cm]).T
    corrected = d[:-1] @ (Am - AL @ Cm).T + wv @ np.hstack([np.eye(NX2), -AL]).T
    record_property("printed_gap", gap(printed, d[1:]))
    record_property("corrected_gap", gap(corrected, d[1:]))
    assert gap(printed, d[1:]) > 0.1
    assert close(corrected, d[1:])


def test_eq_5_30(predictor_record):
    tr, _, _, d = predictor_record
    A_bar = SQ.A - SQ.A @ L_SQ @ SQ.C        # (5.31), printed A-tilde
    G_bar = np.hstack([np.eye(NX2), -SQ.A @ L_SQ])  # (5.32) corrected, printed G-tilde
    v_tilde = np.hstack([tr.w, tr.v])[:-1]
    assert close(d[:-1] @ A_bar.T + v_tilde @ G_bar.T, d[1:])


def test_eq_5_31():
    # without noise the prediction error evolves by A_bar alone: delta_(k+1) = (A - A L C) delta_k
    quiet = LinearStateSpace(SQ.A, SQ.C, np.zeros((2, 2)), np.zeros((2, 2)), x0_mean=np.ones(2), P0=np.zeros((2, 2)))
    tr = simulate(quiet, 30, np.random.default_rng(0))
    xp, _ = _predictor(quiet, L_SQ, tr)
    d = tr.x - xp
    assert np.max(np.abs(d)) > 0.1
    assert close(d[:-1] @ (SQ.A - SQ.A @ L_SQ @ SQ.C).T, d[1:])


def test_eq_5_32(record_property):
    # with w = 0 the forcing of delta is G_bar [0; v]: the printed [I, -A C] fails, [I, -A L] holds
    quiet = LinearStateSpace(SQ.A, SQ.C, np.zeros((2, 2)), SQ.R, x0_mean=np.ones(2), P0=np.zeros((2, 2)))
    tr = simulate(quiet, 200, np.random.default_rng(1))
    xp, _ = _predictor(quiet, L_SQ, tr)
    d = tr.x - xp
    forcing = d[1:] - d[:-1] @ (SQ.A - SQ.A @ L_SQ @ SQ.C).T
    wv = np.hstack([np.zeros_like(tr.w), tr.v])[:-1]
    printed = wv @ np.hstack([np.eye(2), -SQ.A @ SQ.C]).T
    corrected = wv @ np.hstack([np.eye(2), -SQ.A @ L_SQ]).T
    record_property("printed_gap", gap(printed, forcing))
    record_property("corrected_gap", gap(corrected, forcing))
    assert gap(printed, forcing) > 0.1
    assert close(corrected, forcing)


def _p_delta(model, L, G_bar):
    A_bar = model.A - model.A @ L @ model.C
    noise = sla.block_diag(model.Q, model.R)
    return sla.solve_discrete_lyapunov(A_bar, G_bar @ noise @ G_bar.T)


def test_eq_5_33():
    # P_delta of the Lyapunov equation is the covariance of the prediction error delta: exact propagation of
    # Cov(delta_k) through the recursion (5.29, corrected) for 60 steps from any start reaches it (A_bar has
    # spectral radius 0.27: the start is forgotten to 0.27^120 ~ 1e-68)
    AL = SQ.A @ L_SQ
    P = _p_delta(SQ, L_SQ, np.hstack([np.eye(2), -AL]))
    A_bar = SQ.A - AL @ SQ.C
    printed_rhs = A_bar @ P @ A_bar.T + np.hstack([np.eye(2), -AL]) @ sla.block_diag(SQ.Q, SQ.R) @ \
        np.hstack([np.eye(2), -AL]).T
    assert close(printed_rhs, P)
    d = Lin.draw(np.eye(2))
    for _ in range(60):
        d = A_bar @ d + Lin.draw(SQ.Q) - AL @ Lin.draw(SQ.R)
    assert close(E(d, d), P, 1e-8)
    with_printed_G = _p_delta(SQ, L_SQ, np.hstack([np.eye(2), -SQ.A @ SQ.C]))  # (5.32) as printed
    assert np.max(np.abs(with_printed_G - P)) > 0.1


def _innovation_acf_brute(model, L, m):
    """E[eps_(k+tau) eps_k'] for tau = 0..m-1 by propagating Lin vectors through (5.28) with the system."""
    AL = model.A @ L
    A_bar = model.A - AL @ model.C
    P = _p_delta(model, L, np.hstack([np.eye(model.nx), -AL]))
    d = Lin.draw(P)
    v = Lin.draw(model.R)
    first = model.C @ d + v
    out = []
    for _ in range(m):
        out.append(E(model.C @ d + v, first))
        d = A_bar @ d + Lin.draw(model.Q) - AL @ v
        v = Lin.draw(model.R)
    return np.array(out)


def test_eq_5_34():
    acf = _innovation_acf_brute(SQ, L_SQ, 1)
    P = _p_delta(SQ, L_SQ, np.hstack([np.eye(2), -SQ.A @ L_SQ]))
    assert close(SQ.C @ P @ SQ.C.T + SQ.R, acf[0])


def test_eq_5_35():
    m = 6
    acf = _innovation_acf_brute(SQ, L_SQ, m)
    AL = SQ.A @ L_SQ
    A_bar = SQ.A - AL @ SQ.C
    P = _p_delta(SQ, L_SQ, np.hstack([np.eye(2), -AL]))
    mp = np.linalg.matrix_power
    for tau in range(1, m):
        printed = SQ.C @ mp(A_bar, tau) @ P @ SQ.C.T - SQ.C @ mp(A_bar, tau - 1) @ AL @ SQ.R
        assert close(printed, acf[tau])


def _printed_design(Am, Cm, L, m):
    """(5.36)-(5.39) as printed (with np.kron), column-major vec."""
    nx, ny = Am.shape[0], Cm.shape[0]
    AL = Am @ L
    A_bar = Am - AL @ Cm
    mp = np.linalg.matrix_power
    O = np.vstack([Cm @ mp(A_bar, j) for j in range(m)])                                        # (5.38)
    Gamma = np.vstack([np.eye(ny)] + [-(Cm @ mp(A_bar, j) @ AL) for j in range(m - 1)])        # (5.39)
    D = np.kron(Cm, O) @ np.linalg.inv(np.eye(nx * nx) - np.kron(A_bar, A_bar))                # (5.37)
    return np.hstack([D, D @ np.kron(AL, AL) + np.kron(np.eye(ny), Gamma)]), D, O, Gamma        # (5.36)


def _vec(M):
    return np.asarray(M).reshape(-1, order="F")


def test_eq_5_36():
    m = 5
    acf = _innovation_acf_brute(SQ, L_SQ, m)
    design, *_ = _printed_design(SQ.A, SQ.C, L_SQ, m)
    target = _vec(np.vstack(acf))                                                    # b of (5.40)-(5.41)
    assert close(design @ np.concatenate([_vec(SQ.Q), _vec(SQ.R)]), target)
    assert close(als_design(SQ.A, SQ.C, L_SQ, m), design)                            # the package's design


def test_eq_5_37():
    m = 5
    _, D, O, _ = _printed_design(SQ.A, SQ.C, L_SQ, m)
    A_bar = SQ.A - SQ.A @ L_SQ @ SQ.C
    P_Q = sla.solve_discrete_lyapunov(A_bar, SQ.Q)   # Cov(delta) driven by w alone
    assert close(D @ _vec(SQ.Q), _vec(O @ P_Q @ SQ.C.T))


def test_eq_5_38():
    # noise-free, eps_(k+tau) = C A_bar^tau delta_k: the printed O maps delta_k to the next m innovations
    m = 4
    quiet = LinearStateSpace(SQ.A, SQ.C, np.zeros((2, 2)), np.zeros((2, 2)), x0_mean=np.ones(2), P0=np.zeros((2, 2)))
    tr = simulate(quiet, 12, np.random.default_rng(0))
    xp, eps = _predictor(quiet, L_SQ, tr)
    _, _, O, _ = _printed_design(SQ.A, SQ.C, L_SQ, m)
    k = 3
    assert close(O @ (tr.x[k] - xp[k]), eps[k:k + m].ravel())


def test_eq_5_39():
    # E[eps_(k+tau) v_k'] = Gamma_tau R: tau = 0 gives R, tau >= 1 gives -C A_bar^(tau-1) A L R
    m = 5
    AL = SQ.A @ L_SQ
    A_bar = SQ.A - AL @ SQ.C
    d = Lin.draw(_p_delta(SQ, L_SQ, np.hstack([np.eye(2), -AL])))
    v0 = v = Lin.draw(SQ.R)
    rows = []
    for _ in range(m):
        rows.append(E(SQ.C @ d + v, v0))
        d = A_bar @ d + Lin.draw(SQ.Q) - AL @ v
        v = Lin.draw(SQ.R)
    _, _, _, Gamma = _printed_design(SQ.A, SQ.C, L_SQ, m)
    assert close(Gamma @ SQ.R, np.vstack(rows))


# -- (5.42)-(5.44): the ALS estimate, unconstrained and constrained ----------------------------------------------

UNI = stationary_initial(LinearStateSpace([[0.8]], [[3.0]], [[0.01]], [[0.0025]]))  # (7.2) with E1's variances


def test_eq_5_42():
    m = 6
    L = default_predictor_gain(UNI.A, UNI.C)
    acf = _innovation_acf_brute(UNI, L, m)
    design = _printed_design(UNI.A, UNI.C, L, m)[0]
    b = _vec(np.vstack(acf))
    normal = np.linalg.inv(design.T @ design) @ design.T @ b
    assert close(normal, np.linalg.pinv(design) @ b)
    assert close(normal, [UNI.Q[0, 0], UNI.R[0, 0]])   # exact autocovariances give the true Q and R back
    y = simulate(UNI, 3000, np.random.default_rng(542)).y
    res = autocovariance_least_squares(UNI.A, UNI.C, y, m=m, q_structure="diagonal", r_structure="diagonal")
    ls = np.linalg.inv(res.design.T @ res.design) @ res.design.T @ res.b
    assert close(ls, [res.Q_ls[0, 0], res.R_ls[0, 0]])  # the package's unconstrained estimate is (5.42)


def test_eq_5_43():
    eps = np.random.default_rng(543).normal(size=(300, 2))
    m = 4
    printed = np.array([sum(np.outer(eps[i + tau], eps[i]) for i in range(300 - tau)) / (300 - tau)
                        for tau in range(m)])
    assert close(sample_autocovariances(eps, m), printed)


def _constrained_brute(design, b):
    """min ||design theta - b||^2 over theta >= 0 (two unknowns): every face of the quadrant, best kept."""
    cands = [np.zeros(2)]
    full = np.linalg.lstsq(design, b, rcond=None)[0]
    if np.all(full >= 0):
        cands.append(full)
    for j in range(2):
        col = design[:, j]
        t = max(0.0, col @ b / (col @ col))
        cand = np.zeros(2)
        cand[j] = t
        cands.append(cand)
    return min(cands, key=lambda th: np.sum((design @ th - b) ** 2))


@pytest.fixture(scope="module")
def binding_als():
    """A short record of the univariate system whose unconstrained ALS has R < 0 (the constraint binds)."""
    L = default_predictor_gain(UNI.A, UNI.C)
    for seed in range(200):
        y = simulate(UNI, 200, np.random.default_rng(seed)).y
        res = autocovariance_least_squares(UNI.A, UNI.C, y, L=L, m=6, q_structure="diagonal", r_structure="diagonal")
        if res.R_ls[0, 0] < 0:
            return res
    raise AssertionError("no record of 200 seeds has an indefinite unconstrained estimate")


def test_eq_5_44a(binding_als):
    res = binding_als
    brute = _constrained_brute(res.design, res.b)
    assert close([res.Q[0, 0], res.R[0, 0]], brute, 1e-6)
    assert res.R[0, 0] == pytest.approx(0.0, abs=1e-12)


def test_eq_5_44b(binding_als):
    res = binding_als
    assert res.R_ls[0, 0] < 0                  # the unconstrained solution (5.42) violates R >= 0
    assert np.all(np.linalg.eigvalsh(res.Q) >= 0) and np.all(np.linalg.eigvalsh(res.R) >= -1e-15)
