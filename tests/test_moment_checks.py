"""Tests of foundations.moment_checks against closed forms and seeded Monte-Carlo statistics."""

import numpy as np
import pytest

from ddfilter_lite.foundations.models import LinearStateSpace, random_model, simulate_many
from ddfilter_lite.foundations.moment_checks import conditional_mean_mse, moment_checks, simulate_many_noise
from ddfilter_lite.foundations.sampling import max_normal_bound


@pytest.fixture(scope="module")
def model():
    return random_model(2, 1, 1, np.random.default_rng(3), spectral_radius=0.8)


@pytest.mark.parametrize("noise", ["gaussian", "uniform", "laplace"])
def test_noise_shapes_have_the_model_covariances(noise):
    m = LinearStateSpace([[0.0]], [[1.0]], [[2.0]], [[0.5]], x0_mean=[1.0], P0=[[3.0]])
    x, y = simulate_many_noise(m, 2, 200_000, np.random.default_rng(0), noise=noise)
    # A = 0: x_0 ~ (1, 3), x_1 = w_0 ~ (0, 2), v ~ (0, 0.5): 5 standard errors of tolerance
    assert abs(x[:, 0, 0].mean() - 1.0) < 5 * np.sqrt(3 / 2e5)
    assert abs(x[:, 0, 0].var() - 3.0) < 0.06 and abs(x[:, 1, 0].var() - 2.0) < 0.05
    assert abs((y[:, 0, 0] - x[:, 0, 0]).var() - 0.5) < 0.015
    kurt = ((x[:, 1, 0] / np.sqrt(2.0)) ** 4).mean() - 3   # excess kurtosis: 0, -1.2, 3
    assert abs(kurt - {"gaussian": 0.0, "uniform": -1.2, "laplace": 3.0}[noise]) < 0.2


@pytest.mark.parametrize("noise,se", [("gaussian", "gaussian"), ("laplace", "empirical"), ("uniform", "empirical")])
def test_moment_checks_pass_for_the_right_formulas(model, noise, se):
    rng = np.random.default_rng(11)
    u = rng.normal(size=(25, 1))
    xs, ys = simulate_many_noise(model, 25, 5000, rng, u=u, noise=noise)
    checks = moment_checks(model, xs, ys, u, standard_errors=se)
    assert len(checks) == 10
    for name, z in checks.items():
        assert np.max(np.abs(z)) <= max_normal_bound(z.size, 0.999), name


def test_moment_checks_reject_wrong_formulas(model):
    rng = np.random.default_rng(12)
    u = rng.normal(size=(25, 1))
    xs, ys = simulate_many(model, 25, 5000, rng, u=u)
    wrong = LinearStateSpace(0.9 * model.A, model.C, model.Q, model.R, B=model.B, x0_mean=model.x0_mean, P0=model.P0)
    checks = moment_checks(wrong, xs, ys, u)
    assert np.max(np.abs(checks["state means (3.15)"])) > 10


def test_gaussian_and_empirical_standard_errors_agree_for_gaussian_draws(model):
    rng = np.random.default_rng(13)
    u = rng.normal(size=(25, 1))
    xs, ys = simulate_many(model, 25, 20_000, rng, u=u)
    a = moment_checks(model, xs, ys, u)
    b = moment_checks(model, xs, ys, u, standard_errors="empirical")
    for name in a:
        np.testing.assert_allclose(a[name], b[name], rtol=0.1, atol=0.05)


def test_moment_checks_bad_input(model):
    xs, ys = np.zeros((5, 10, 2)), np.zeros((5, 10, 1))
    with pytest.raises(ValueError, match="standard_errors"):
        moment_checks(model, xs, ys, np.zeros((10, 1)), standard_errors="bogus")
    with pytest.raises(ValueError, match="pair"):
        moment_checks(model, xs, ys, np.zeros((10, 1)), pairs=((3, 5),))
    with pytest.raises(ValueError, match="shapes"):
        moment_checks(model, xs, np.zeros((5, 10, 2)), np.zeros((10, 1)))
    with pytest.raises(ValueError, match="noise"):
        simulate_many_noise(model, 10, 5, np.random.default_rng(0), u=np.zeros((10, 1)), noise="cauchy")


def test_conditional_mean_has_the_closed_form_mse_and_the_least():
    mse, se, exact = conditional_mean_mse(2.0, 1.0, 400_000, np.random.default_rng(1))
    assert exact == pytest.approx(2.0 / 3.0)
    assert mse["conditional mean"] == pytest.approx(exact, rel=0.01)
    assert mse["the reading"] == pytest.approx(1.0, rel=0.01)          # var_n
    assert mse["the prior mean"] == pytest.approx(2.0, rel=0.01)       # var_x
    # a gain off by 20 %: MSE = g var_n + (0.2 g)^2 (var_x + var_n)
    assert mse["gain 20 % too small"] == pytest.approx(exact + (0.2 * 2 / 3) ** 2 * 3.0, rel=0.01)
    assert se["conditional mean"] == 0.0
    for name, m in mse.items():
        if name != "conditional mean":
            assert m - mse["conditional mean"] > 3 * se[name], name


def test_conditional_mean_bad_input():
    with pytest.raises(ValueError, match="var_n"):
        conditional_mean_mse(1.0, 0.0, 10, np.random.default_rng(0))
    with pytest.raises(ValueError, match="n_draws"):
        conditional_mean_mse(1.0, 1.0, 1, np.random.default_rng(0))
