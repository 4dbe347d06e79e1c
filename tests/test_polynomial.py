"""The rational direct filter for a scalar desired variable z = c2 x: exact form of the optimum, Jacobian, fit."""

import numpy as np
import pytest
from scipy.optimize import approx_fprime

from ddfilter_lite.comparison.metrics import nrmse_fit
from ddfilter_lite.direct.polynomial import (
    RationalFilter,
    fit_rational_oe,
    rational_filter_of,
    rational_sensitivity,
)
from ddfilter_lite.foundations.kalman import steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace, random_model, simulate, stationary_initial


def _system(seed=0):
    rng = np.random.default_rng(seed)
    model = random_model(3, 1, 1, rng)
    return stationary_initial(model), rng


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_optimal_filter_of_c2_x_is_rational_of_order_nx(seed):
    model, rng = _system(seed)
    base = steady_state_kalman(model).filter
    u = rng.normal(size=(300, 1))
    tr = simulate(model, 300, rng, u=u)
    c2 = rng.normal(size=3)
    rf = rational_filter_of(base, c2)
    assert rf.order == 3 and rf.b.shape == (1, 3) and rf.c.shape == (1, 3)
    np.testing.assert_allclose(rf.apply(tr.y, u)[:, 0], base.apply(tr.y, u) @ c2, atol=1e-10)


def test_the_sensitivities_equal_finite_differences():
    from ddfilter_lite.direct import polynomial as P

    model, rng = _system(3)
    u = rng.normal(size=(200, 2))
    y = rng.normal(size=(200, 2))
    flt = RationalFilter(np.array([-0.5, 0.06]), np.array([[0.3, -0.1], [0.2, 0.4]]),
                         np.array([[0.2, 0.05], [-0.3, 0.1]]))
    theta = P._pack(flt)
    J = rational_sensitivity(flt, y, u)
    for k in (5, 60, 199):
        fd = approx_fprime(theta, lambda th, k=k: P._unpack(th, 2, 2, 2).apply(y, u)[k, 0], 1e-7)
        np.testing.assert_allclose(J[k], fd, rtol=1e-5, atol=1e-6)


def test_a_long_record_reaches_the_baseline_with_the_right_order():
    model = stationary_initial(LinearStateSpace([[0.9, 0.2], [0.0, 0.7]], [[1.0, 0.0]], 0.1 * np.eye(2), [[0.2]],
                                                B=[[1.0], [0.5]]))
    rng = np.random.default_rng(8)
    n, n_id = 30_000, 20_000
    u = rng.normal(size=(n, 1))
    tr = simulate(model, n, rng, u=u)
    c2 = np.array([0.0, 1.0])                      # only the second state
    z = tr.x[:n_id] @ c2 + rng.normal(scale=0.1, size=n_id)
    base = steady_state_kalman(model).filter
    vl = slice(n_id, None)
    best = nrmse_fit(tr.x[vl] @ c2[:, None], (base.apply(tr.y, u) @ c2)[vl, None])[0]
    fit2 = fit_rational_oe(tr.y[:n_id], z, u[:n_id], order=2)
    assert fit2.converged and fit2.filter.is_stable()
    got = nrmse_fit(tr.x[vl] @ c2[:, None], fit2.filter.apply(tr.y, u)[vl])[0]
    assert best - 0.5 < got <= best + 0.2
    np.testing.assert_allclose(fit2.filter.f, rational_filter_of(base, c2).f, atol=0.05)


def test_bad_input_is_named():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(300, 1))
    with pytest.raises(ValueError, match="z must be a scalar series of 300 samples"):
        fit_rational_oe(y, np.zeros((300, 2)))
    with pytest.raises(ValueError, match="order must be at least 1"):
        fit_rational_oe(y, np.zeros(300), order=0)
    with pytest.raises(ValueError, match="too few samples"):
        fit_rational_oe(y[:20], np.zeros(20), order=2)
    with pytest.raises(ValueError, match="z contains NaN or inf"):
        fit_rational_oe(y, np.full(300, np.inf))


def test_the_fitted_recursion_starts_from_the_measured_samples_as_a_plain_loop_does():
    from ddfilter_lite.direct import polynomial as P

    rng = np.random.default_rng(4)
    y, u, z = rng.normal(size=(50, 2)), rng.normal(size=(50, 1)), rng.normal(size=50)
    flt = RationalFilter(np.array([-0.5, 0.06]), np.array([[0.3, -0.1], [0.2, 0.4]]), np.array([[0.2, 0.05]]))
    want = z.copy()
    for k in range(2, 50):     # F(q) zhat_k = B_y(q) y_k + B_u(q) u_k, zhat_0, zhat_1 the measured z
        want[k] = (-0.5 * -want[k - 1] - 0.06 * want[k - 2] + flt.b[:, 0] @ y[k] + flt.b[:, 1] @ y[k - 1]
                   + flt.c[0, 0] * u[k - 1, 0] + flt.c[0, 1] * u[k - 2, 0])
    np.testing.assert_allclose(P._from_measured(flt, y, u, z), want, atol=1e-12)
    theta = P._pack(flt)
    S = P._sensitivity_from_measured(flt, y, u, want)
    for k in (2, 20, 49):
        fd = approx_fprime(theta, lambda th, k=k: P._from_measured(P._unpack(th, 2, 2, 1), y, u, z)[k], 1e-7)
        np.testing.assert_allclose(S[k - 2], fd, rtol=1e-5, atol=1e-6)


def test_order_one_is_the_oe_fit_of_chapter_6_barrier_included():
    # the same criterion as fit_oe for a scalar z: the start z_0 and the barrier; on the aerospace system at
    # N_ID = 200, where the unconstrained optimum often sits on the unit circle (the barrier then acts)
    from ddfilter_lite.comparison.experiments import aerospace_experiment
    from ddfilter_lite.comparison.montecarlo import replica_rngs
    from ddfilter_lite.direct import fit_oe
    from ddfilter_lite.standard.identification import IdentificationData

    spec = aerospace_experiment()
    constrained = []
    for rng in replica_rngs([2025, 0], 6):
        tr = simulate(spec.model, spec.n, rng, u=spec.u)
        z = tr.x[:200, 0] + rng.normal(scale=np.sqrt(spec.Sigma_e[0, 0]), size=200)
        fit = fit_rational_oe(tr.y[:200], z, tr.u[:200], order=1)
        oe = fit_oe(IdentificationData(tr.y[:200], z[:, None], tr.u[:200]))
        np.testing.assert_allclose(_order_one_theta(fit.filter), oe.theta[0], rtol=1e-3, atol=1e-4)
        assert fit.converged and fit.constrained == oe.constrained
        constrained.append(fit.constrained)
    assert any(constrained) and not all(constrained)


def _order_one_theta(flt):
    """[A1, By0, Bu1] of an order-1 rational filter, the layout of fit_oe."""
    return np.array([-flt.f[0], flt.b[0, 0], flt.c[0, 0]])
