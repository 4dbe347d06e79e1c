"""Tests of the g-h filter (thesis Chapter 2, Algorithms 2.1-2.3)."""

import warnings

import numpy as np
import pytest

from ddfilter_lite import thesis_data
from ddfilter_lite.foundations import gh
from ddfilter_lite.foundations.predict_correct import run_predict_correct

WEIGHTS = np.array(thesis_data.load("ch02_weights")["readings_kg"])


def algorithm_2_2_transcribed(measurements, weight, gain_rate, weight_scale, rate_scale, time_step):
    """Algorithm 2.2 line by line, independent of the package (gain_scale read as rate_scale)."""
    estimates, predictions = [], []
    for z in measurements:
        weight = weight + gain_rate * time_step  # predict, line 1
        predictions.append(weight)
        residual = z - weight  # line 3
        gain_rate = gain_rate + rate_scale * residual / time_step  # line 4
        weight = weight + weight_scale * residual  # line 5
        estimates.append(weight)
    return np.array(estimates), np.array(predictions)


def quiet(fn, *args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", gh.GainRegionWarning)
        return fn(*args, **kwargs)


def test_algorithm_2_1_first_steps_by_hand():
    # x0 = 72.7, gain rate +1 kg/day, g = 0.4, h = 0 (Fig. 2.5a)
    res = quiet(gh.gh_filter, WEIGHTS, x0=72.7, dx0=1.0, g=0.4, h=0.0)
    # day 1: prediction 72.7 + 1 = 73.7; estimate 73.7 + 0.4 (71.8 - 73.7) = 72.94
    # day 2: prediction 72.94 + 1 = 73.94; estimate 73.94 + 0.4 (74.6 - 73.94) = 74.204
    np.testing.assert_allclose(res.predictions[:2], [73.7, 73.94], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.estimates[:2], [72.94, 74.204], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res.rates, 1.0, rtol=0, atol=1e-12)  # never corrected


def test_algorithm_2_2_first_steps_by_hand():
    # x0 = 72.7, rate -1 kg/day, g = 0.4, h = 1/3 (Fig. 2.5c)
    res = gh.gh_filter(WEIGHTS, x0=72.7, dx0=-1.0, g=0.4, h=1 / 3)
    # day 1: prediction 71.7; residual 0.1; rate -1 + 0.1/3; estimate 71.7 + 0.04
    # day 2: prediction 71.74 - 0.9666.. = 70.7733..; residual 3.8266..;
    #        rate -0.9666.. + 1.2755.. = 0.30888..; estimate 70.7733.. + 1.5306.. = 72.304
    np.testing.assert_allclose(res.predictions[:2], [71.7, 71.74 - 29 / 30], atol=1e-12)
    np.testing.assert_allclose(res.rates[:2], [-29 / 30, -29 / 30 + (74.6 - (71.74 - 29 / 30)) / 3], atol=1e-12)
    np.testing.assert_allclose(res.estimates[:2], [71.74, 72.304], atol=1e-12)


@pytest.mark.parametrize("dx0,h", [(1.0, 0.0), (-1.0, 0.0), (-1.0, 1 / 3)])
def test_batch_equals_transcribed_algorithm(dx0, h):
    res = quiet(gh.gh_filter, WEIGHTS, x0=72.7, dx0=dx0, g=0.4, h=h)
    est, pred = algorithm_2_2_transcribed(WEIGHTS, 72.7, dx0, 0.4, h, 1.0)
    np.testing.assert_allclose(res.estimates, est, rtol=1e-13)
    np.testing.assert_allclose(res.predictions, pred, rtol=1e-13)
    np.testing.assert_allclose(res.residuals, WEIGHTS - pred, atol=1e-12)


def test_batch_equals_step_api_on_long_random_data(rng):
    z = np.cumsum(rng.normal(size=3000)) + rng.normal(0, 2, 3000)
    for _ in range(5):
        g = rng.uniform(0.05, 1.9)
        h = rng.uniform(0.01, 3.9 - 2 * g) if 4 - 2 * g > 0.05 else 0.02
        dt = rng.uniform(0.1, 3.0)
        res = gh.gh_filter(z, x0=1.0, dx0=0.5, g=g, h=h, dt=dt)
        f = gh.GHFilter(x0=1.0, dx0=0.5, g=g, h=h, dt=dt)
        rec = run_predict_correct(f, z)
        scale = np.max(np.abs(rec.estimates))
        np.testing.assert_allclose(res.estimates, rec.estimates, rtol=0, atol=1e-11 * scale)
        np.testing.assert_allclose(res.predictions, rec.predictions, rtol=0, atol=1e-11 * scale)
        assert f.dx == pytest.approx(res.rates[-1], rel=1e-9, abs=1e-9)


def test_stability_region_matches_eigenvalues(rng):
    for g, h in rng.uniform([-0.5, -0.5], [2.5, 4.5], size=(2000, 2)):
        M, _, _ = gh.gh_matrices(g, h)
        rho = np.max(np.abs(np.linalg.eigvals(M)))
        if abs(rho - 1) > 1e-6:  # away from the boundary
            assert gh.in_stability_region(g, h) == (rho < 1), (g, h, rho)


def test_gains_outside_region_warn_but_run():
    with pytest.warns(gh.GainRegionWarning, match="outside the g-h stability region"):
        res = gh.gh_filter(WEIGHTS, 72.7, 1.0, g=2.5, h=0.1)
    assert np.all(np.isfinite(res.estimates))
    with pytest.warns(gh.GainRegionWarning, match="h = 0 never corrects the rate"):
        gh.GHFilter(72.7, 1.0, g=0.4, h=0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        gh.gh_filter(WEIGHTS, 72.7, 1.0, g=0.4, h=1 / 3)  # inside: silent


@pytest.mark.parametrize(
    "z,kwargs,match",
    [
        ([], {}, "empty"),
        ([1.0, np.nan, 2.0], {}, r"^z \(the measurements\) contains NaN or inf \(entries \[1\]\)$"),
        ([1.0, np.inf], {}, r"contains NaN or inf \(entries \[1\]\)"),
        ([[1.0, 2.0]], {}, r"1-D array of shape \(N,\)"),
        ([1.0, 2.0], {"dt": 0.0}, "dt .* must be positive"),
        ([1.0, 2.0], {"dt": -1.0}, "dt .* must be positive"),
        ([1.0, 2.0], {"dt": np.nan}, "dt must be finite"),
        ([1.0, 2.0], {"g": np.nan}, "g must be finite"),
        ([1.0, 2.0], {"x0": np.inf}, "x0 must be finite"),
    ],
)
def test_bad_input_is_a_clear_error(z, kwargs, match):
    args = dict(x0=0.0, dx0=0.0, g=0.5, h=0.2, dt=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        gh.gh_filter(z, **args)


def test_step_api_errors():
    f = gh.GHFilter(0.0, 0.0, 0.5, 0.2)
    with pytest.raises(RuntimeError, match="call predict"):
        f.correct(1.0)
    f.predict()
    with pytest.raises(ValueError, match="measurement"):
        f.correct(float("nan"))
    with pytest.raises(ValueError, match="dt .* must be positive"):
        gh.GHFilter(0.0, 0.0, 0.5, 0.2, dt=0)
    with pytest.raises(TypeError, match="g must be a real number"):
        gh.GHFilter(0.0, 0.0, "big", 0.2)


@pytest.mark.parametrize("g,h,a,dt", [(0.4, 1 / 3, 0.2, 1.0), (0.8, 0.5, -3.0, 0.1), (0.2, 0.05, 1.0, 2.0)])
def test_lag_error_formula_against_simulation(g, h, a, dt):
    k = np.arange(1, 4000)
    x = 0.5 * a * (k * dt) ** 2
    res = gh.gh_filter(x, 0.0, 0.0, g, h, dt)
    lag = gh.gh_lag_error(g, h, a, dt)
    np.testing.assert_allclose(x[-1] - res.predictions[-1], lag["prediction"], rtol=1e-6)
    np.testing.assert_allclose(x[-1] - res.estimates[-1], lag["estimate"], rtol=1e-6)


def test_lag_error_refuses_unstable_gains():
    with pytest.raises(ValueError, match="outside the stability region"):
        gh.gh_lag_error(0.4, 0.0, 1.0)


def test_rmse_grid_minimum_and_unstable_cells(rng):
    truth = np.cumsum(np.full(100, 0.5))
    z = truth + rng.normal(0, 1, 100)
    gs, hs = np.array([-0.1, 0.3, 0.6, 2.1]), np.array([0.05, 0.2])
    grid = gh.gh_rmse_grid(z, truth, gs, hs, 0.0, 0.5)
    assert np.all(np.isinf(grid[[0, 3]]))
    brute = np.sqrt(np.mean((gh.gh_filter(z, 0.0, 0.5, 0.6, 0.2).estimates - truth) ** 2))
    assert grid[2, 1] == pytest.approx(brute, rel=1e-12)
    with pytest.raises(ValueError, match="truth must have the shape"):
        gh.gh_rmse_grid(z, truth[:5], gs, hs, 0.0, 0.5)
    with pytest.raises(ValueError, match="gs contains NaN"):
        gh.gh_rmse_grid(z, truth, [0.5, np.nan], hs, 0.0, 0.5)


@pytest.mark.parametrize("dt", [1.0, 0.1])
def test_rmse_grid_equals_gh_filter_at_every_stable_pair_bit_for_bit(rng, dt):
    # the compiled grid pass runs gh_filter's recursion: every entry equals the batch filter's RMSE exactly
    truth = np.cumsum(np.full(60, 0.5 * dt))
    z = truth + rng.normal(0, 1, 60)
    gs, hs = np.linspace(-0.1, 2.1, 12), np.linspace(0.0, 4.2, 13)
    grid = gh.gh_rmse_grid(z, truth, gs, hs, z[0], 0.3, dt=dt)
    n_stable = 0
    for i, g in enumerate(gs):
        for j, h in enumerate(hs):
            if gh.in_stability_region(g, h):
                n_stable += 1
                assert grid[i, j] == np.sqrt(np.mean((gh.gh_filter(z, z[0], 0.3, g, h, dt).estimates - truth) ** 2))
            else:
                assert grid[i, j] == np.inf
    assert 40 < n_stable < grid.size


def test_settling_index():
    truth = np.zeros(6)
    assert gh.settling_index(np.array([3, 2, 0.5, 0.2, 0.1, 0.0]), truth, 1.0) == 2
    assert gh.settling_index(np.array([0.5, 2, 0.5, 0.2, 0.1, 0.0]), truth, 1.0) == 2
    assert gh.settling_index(np.zeros(6), truth, 1.0) == 0
    assert gh.settling_index(np.array([0, 0, 0, 0, 0, 5.0]), truth, 1.0) is None
    with pytest.raises(ValueError, match="tol must be non-negative"):
        gh.settling_index(truth, truth, -1)


def test_spectral_radius_of_an_array_of_gains_equals_each_matrix_s_eigenvalues():
    G, H = np.meshgrid(np.linspace(-0.2, 2.2, 25), np.linspace(-0.5, 4.5, 26))
    for dt in (1.0, 0.1):
        rho = gh.gh_spectral_radius(G, H, dt)
        assert rho.shape == G.shape
        loop = np.array([np.max(np.abs(np.linalg.eigvals(gh.gh_matrices(g, h, dt)[0])))
                         for g, h in zip(G.ravel(), H.ravel())]).reshape(G.shape)
        np.testing.assert_allclose(rho, loop, rtol=1e-12, atol=1e-15)
    # and below one exactly inside Jury's triangle, on the grid points off its edges
    inside = np.vectorize(gh.in_stability_region)(G, H)
    edge = (np.abs(G) < 0.02) | (np.abs(G - 2) < 0.02) | (np.abs(H) < 0.02) | (np.abs(H - 4 + 2 * G) < 0.04)
    assert np.array_equal((rho < 1)[~edge], inside[~edge]) and inside[~edge].sum() > 50
    with pytest.raises(ValueError, match="h contains NaN"):
        gh.gh_spectral_radius([0.5], [np.nan])
