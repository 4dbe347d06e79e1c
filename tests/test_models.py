"""LinearStateSpace validation, simulation and moment propagation (Eqs. 3.1, 3.11, 3.15-3.19)."""

import numpy as np
import pytest

from ddfilter_lite.foundations.models import LinearStateSpace, propagate_moments, random_model, simulate, simulate_many
from ddfilter_lite.foundations.sampling import (
    covariance_standard_error,
    max_normal_bound,
    mean_standard_error,
    standardized_error,
)


def small(**overrides):
    kw = dict(A=np.diag([0.9, 0.5]), C=[[1.0, 1.0]], Q=0.1 * np.eye(2), R=[[0.5]],
              B=[[1.0], [0.0]], x0_mean=[1.0, -1.0], P0=np.eye(2))
    kw.update(overrides)
    return LinearStateSpace(**kw)


@pytest.mark.parametrize(
    "overrides,match",
    [
        (dict(A=np.ones((2, 3))), r"A must be square"),
        (dict(C=[[1.0, 1.0, 1.0]]), r"C must have shape \(1, 2\)"),
        (dict(B=np.ones((3, 1))), r"B must have shape \(2, 1\)"),
        (dict(Q=np.eye(3)), r"Q must have shape \(2, 2\)"),
        (dict(R=np.eye(2)), r"R must have shape \(1, 1\)"),
        (dict(G=np.ones((2, 1)), Q=np.eye(2)), r"Q must have shape \(1, 1\)"),
        (dict(x0_mean=[1.0]), r"x0_mean must have shape \(2,\)"),
        (dict(P0=np.eye(3)), r"P0 must have shape \(2, 2\)"),
        (dict(Q=[[0.1, 0.05], [0.0, 0.1]]), "Q must be symmetric"),
        (dict(Q=[[0.1, 0.0], [0.0, -0.1]]), "Q must be positive semidefinite"),
        (dict(R=[[-1.0]]), "R must be positive semidefinite"),
        (dict(P0=[[1.0, 2.0], [2.0, 1.0]]), "P0 must be positive semidefinite"),
        (dict(A=[[np.nan, 0], [0, 1]]), "A contains NaN"),
        (dict(A=np.stack([np.eye(2)] * 5), C=np.stack([np.ones((1, 2))] * 4)), "share one length N"),
    ],
)
def test_bad_models_are_clear_errors(overrides, match):
    with pytest.raises(ValueError, match=match):
        small(**overrides)


def test_sizes_defaults_and_time_varying():
    m = LinearStateSpace(np.eye(2), [[1.0, 0.0]], np.eye(2), [[1.0]])
    assert (m.nx, m.ny, m.nu, m.nw) == (2, 1, 0, 2)
    np.testing.assert_array_equal(m.G, np.eye(2))  # G = None means G = I, made explicit
    tv = LinearStateSpace(np.stack([np.eye(2) * a for a in (0.5, 0.6, 0.7)]), [[1.0, 0.0]], np.eye(2), [[1.0]])
    assert not tv.time_invariant and tv.n_steps == 3
    np.testing.assert_array_equal(tv.at(2)[0], 0.7 * np.eye(2))
    with pytest.raises(IndexError, match="outside the model's time-varying horizon"):
        tv.at(3)


def test_simulation_input_and_initial_errors(rng):
    m = small()
    with pytest.raises(ValueError, match=r"pass u of shape \(5, 1\)"):
        simulate(m, 5, rng)
    with pytest.raises(ValueError, match=r"u must have shape \(5, 1\)"):
        simulate(m, 5, rng, u=np.zeros((4, 1)))
    with pytest.raises(ValueError, match="u contains NaN"):
        simulate(m, 2, rng, u=[[np.nan], [0.0]])
    with pytest.raises(ValueError, match="needs the initial condition"):
        simulate(LinearStateSpace(np.eye(1), [[1.0]], [[1.0]], [[1.0]]), 3, rng)
    with pytest.raises(ValueError, match="at least 1"):
        simulate(m, 0, rng, u=np.zeros((0, 1)))


def test_simulate_obeys_the_model_equations(rng):
    m = random_model(3, 2, 1, rng)
    u = rng.normal(size=(50, 1))
    tr = simulate(m, 50, rng, u=u)
    np.testing.assert_allclose(tr.x[1:], tr.x[:-1] @ m.A.T + u[:-1] @ m.B.T + tr.w[:-1] @ m.G.T, atol=1e-12)
    np.testing.assert_allclose(tr.y, tr.x @ m.C.T + tr.v, atol=1e-12)


def test_same_seed_same_trajectory():
    m = random_model(2, 1, 0, np.random.default_rng(1))
    a = simulate(m, 20, np.random.default_rng(5))
    b = simulate(m, 20, np.random.default_rng(5))
    np.testing.assert_array_equal(a.y, b.y)


def test_sample_moments_match_eq_3_18d_and_3_19d():
    # seed 7, 40 000 runs: every standardized error below the 99.9 % bound for its count
    rng = np.random.default_rng(7)
    m = random_model(3, 2, 1, rng)
    n_k, n_runs = 12, 40_000
    u = rng.normal(size=(n_k, 1))
    th = propagate_moments(m, n_k, u)
    xs, ys = simulate_many(m, n_k, n_runs, rng, u=u)
    c = lambda a: a - a.mean(0)
    sP = np.einsum("rki,rkj->kij", c(xs), c(xs)) / (n_runs - 1)
    sV = np.einsum("rki,rkj->kij", c(ys), c(ys)) / (n_runs - 1)
    checks = [
        standardized_error(xs.mean(0), th["x_mean"], mean_standard_error(th["P"], n_runs)),
        standardized_error(ys.mean(0), th["y_mean"], mean_standard_error(th["Vy"], n_runs)),
        standardized_error(sP, th["P"], covariance_standard_error(th["P"], th["P"], th["P"], n_runs)),
        standardized_error(sV, th["Vy"], covariance_standard_error(th["Vy"], th["Vy"], th["Vy"], n_runs)),
    ]
    for z in checks:
        assert np.max(np.abs(z)) < max_normal_bound(z.size, level=0.999)


def test_time_varying_simulation_and_moments(rng):
    As = np.stack([np.array([[0.5 + 0.04 * k, 0.1], [0.0, 0.8]]) for k in range(10)])
    m = LinearStateSpace(As, [[1.0, 0.0]], 0.2 * np.eye(2), [[0.3]], x0_mean=[1.0, 2.0], P0=np.eye(2))
    tr = simulate(m, 10, rng)
    for k in range(9):
        np.testing.assert_allclose(tr.x[k + 1], As[k] @ tr.x[k] + tr.w[k], atol=1e-12)
    th = propagate_moments(m, 10)
    np.testing.assert_allclose(th["x_mean"][3], As[2] @ As[1] @ As[0] @ [1.0, 2.0])


def test_check_model_returns_the_model_and_names_a_wrong_argument():
    from ddfilter_lite.foundations.models import check_model

    model = LinearStateSpace([[0.5]], [[1.0]], [[1.0]], [[1.0]])
    assert check_model(model) is model
    with pytest.raises(TypeError, match="plant must be a LinearStateSpace; got dict"):
        check_model({}, "plant")
    with pytest.raises(TypeError, match="model must be a LinearStateSpace; got list"):
        check_model([[0.5]])


def test_validated_model_arrays_are_read_only_copies():
    A = np.array([[0.9]])
    model = LinearStateSpace(A=A, C=[[1.0]], Q=[[1.0]], R=[[1.0]], x0_mean=[0.0], P0=[[1.0]])
    for name in ("A", "B", "C", "D", "G", "Q", "R", "x0_mean", "P0"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(model, name)[...] = -5.0
    A[0, 0] = 2.0   # the caller's array stays the caller's: the model holds a copy
    assert model.A[0, 0] == 0.9 and A.flags.writeable
