"""Grid Bayes filter vs Kalman (Secs. 3.2.3-3.2.7); whiteness test; sampling errors; diagrams."""

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from booktools import diagrams  # noqa: E402
from ddfilter_lite.direct.residuals import autocovariance, whiteness_test  # noqa: E402
from ddfilter_lite.foundations import gh  # noqa: E402
from ddfilter_lite.foundations.bayes_grid import grid_bayes_filter  # noqa: E402
from ddfilter_lite.foundations.kalman import kalman_filter  # noqa: E402
from ddfilter_lite.foundations.models import LinearStateSpace, simulate  # noqa: E402
from ddfilter_lite.foundations.sampling import covariance_standard_error, max_normal_bound  # noqa: E402


def test_grid_recursion_equals_kalman_moments(rng):
    m = LinearStateSpace([[0.8]], [[1.5]], [[0.4]], [[0.6]], x0_mean=[1.0], P0=[[2.0]])
    tr = simulate(m, 8, rng)
    dens = grid_bayes_filter(0.8, 1.5, 0.4, 0.6, 1.0, 2.0, tr.y[:, 0], np.linspace(-12, 12, 3001))
    kf = kalman_filter(m, tr.y)
    mean, var = dens.moments()
    np.testing.assert_allclose(mean, kf.x_filt[:, 0], atol=1e-10)
    np.testing.assert_allclose(var, kf.P_filt[:, 0, 0], atol=1e-10)
    mp, vp = dens.moments("prior")
    np.testing.assert_allclose(mp, kf.x_pred[:, 0], atol=1e-10)
    np.testing.assert_allclose(vp, kf.P_pred[:, 0, 0], atol=1e-10)


def test_grid_filter_validation():
    with pytest.raises(ValueError, match="evenly spaced"):
        grid_bayes_filter(1, 1, 1, 1, 0, 1, [0.0], [0.0, 1.0, 3.0])
    with pytest.raises(ValueError, match="q must be positive"):
        grid_bayes_filter(1, 1, 0, 1, 0, 1, [0.0], np.linspace(-1, 1, 5))


def test_whiteness_accepts_white_and_rejects_ar1(rng):
    n = 4000
    white = rng.normal(size=(n, 2))
    ar = np.empty(n)
    ar[0] = 0
    e = rng.normal(size=n)
    for k in range(1, n):
        ar[k] = 0.5 * ar[k - 1] + e[k]
    tw = whiteness_test(white, max_lag=20)
    ta = whiteness_test(ar, max_lag=20)
    assert tw.bound == pytest.approx(1.959964 / np.sqrt(n), rel=1e-5)
    assert np.all(tw.fraction_outside <= 0.25)
    assert ta.acf[1, 0] == pytest.approx(0.5, abs=0.05) and not ta.white[0] and ta.p_value[0] < 1e-10


def test_whiteness_rejection_rate_is_its_level():
    # 400 white sequences: the portmanteau test rejects about 5 % (binomial 4-sigma band)
    rng = np.random.default_rng(11)
    p = np.array([whiteness_test(rng.normal(size=500), max_lag=10).p_value[0] for _ in range(400)])
    rate = np.mean(p < 0.05)
    assert abs(rate - 0.05) < 4 * np.sqrt(0.05 * 0.95 / 400)


def test_autocovariance_by_hand():
    e = np.array([1.0, -1.0, 2.0])
    R = autocovariance(e, 2)[:, 0, 0]
    np.testing.assert_allclose(R, [(1 + 1 + 4) / 3, (-1 - 2) / 3, 2 / 3])
    with pytest.raises(ValueError, match="max_lag must be in 0..N-1"):
        autocovariance(e, 3)
    with pytest.raises(ValueError, match="NaN"):
        whiteness_test([1.0, np.nan, 2.0])


def test_covariance_standard_error_by_simulation():
    rng = np.random.default_rng(3)
    S = np.array([[2.0, 0.8], [0.8, 1.0]])
    n, reps = 200, 3000
    draws = rng.multivariate_normal(np.zeros(2), S, size=(reps, n))
    c = draws - draws.mean(axis=1, keepdims=True)
    sample = np.einsum("rni,rnj->rij", c, c) / (n - 1)
    se = covariance_standard_error(S, S, S, n)
    np.testing.assert_allclose(sample.std(axis=0), se, rtol=0.06)
    assert max_normal_bound(1, 0.95) == pytest.approx(1.959964, rel=1e-5)


def test_gh_gains_from_noise_match_kalata_closed_form():
    for sa, sv, dt in ((0.1, 1.0, 1.0), (2.0, 0.3, 0.2), (1.0, 1.0, 1.0)):
        g, h = gh.gh_gains_from_noise(sa, sv, dt)
        lam = sa * dt**2 / sv
        r = (4 + lam - np.sqrt(8 * lam + lam**2)) / 4
        g_c = 1 - r**2
        assert g == pytest.approx(g_c, rel=1e-10)
        assert h == pytest.approx(2 * (2 - g_c) - 4 * np.sqrt(1 - g_c), rel=1e-9)
        assert gh.in_stability_region(g, h)
    with pytest.raises(ValueError, match="must be positive"):
        gh.gh_gains_from_noise(0.0, 1.0)


def test_bayesian_network_diagram():
    fig, ax = plt.subplots()
    parts = diagrams.bayesian_network(ax, n_steps=4)
    assert len(parts["hidden"]) == 4 and len(parts["observed"]) == 3 and len(parts["arrows"]) == 6
    assert all(p.get_facecolor()[:3] == (1.0, 1.0, 1.0) for p in parts["hidden"])
    assert all(p.get_facecolor()[0] < 1.0 for p in parts["observed"])
    with pytest.raises(ValueError, match="at least 2"):
        diagrams.bayesian_network(ax, n_steps=1)
    plt.close(fig)
