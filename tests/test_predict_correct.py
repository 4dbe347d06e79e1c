"""Algorithm 2.3's template: the generic loop and the scalar Gaussian-belief filter."""

import numpy as np
import pytest

from ddfilter_lite.foundations import gh
from ddfilter_lite.foundations.predict_correct import PredictCorrect, ScalarGaussianFilter, run_predict_correct


def test_scalar_gain_converges_to_riccati_fixed_point():
    q, r = 0.25, 2.25
    f = ScalarGaussianFilter(x0=0.0, P0=10.0, q=q, r=r)
    for _ in range(200):
        f.predict()
        f.correct(0.0)
    # prior variance P solves P = P - P^2/(P + r) + q, i.e. P^2 - q P - q r = 0
    P_prior = (q + np.sqrt(q * q + 4 * q * r)) / 2
    assert f.gain == pytest.approx(P_prior / (P_prior + r), rel=1e-12)


def test_scalar_filter_is_unbiased_and_beats_readings(rng):
    n_runs, n = 400, 60
    q, r = 0.1, 4.0
    errs_f, errs_z = [], []
    for _ in range(n_runs):
        x = 50 + np.cumsum(rng.normal(0, np.sqrt(q), n)) + 0.3 * np.arange(1, n + 1)
        z = x + rng.normal(0, np.sqrt(r), n)
        est = run_predict_correct(ScalarGaussianFilter(50.0, 1e-9, q, r, u=0.3), z).estimates
        errs_f.append(est[-1] - x[-1])
        errs_z.append(z[-1] - x[-1])
    errs_f = np.array(errs_f)
    assert abs(errs_f.mean()) < 4 * errs_f.std() / np.sqrt(n_runs)
    assert errs_f.var() < 0.5 * np.var(errs_z)


def test_gh_filter_satisfies_the_protocol():
    assert isinstance(gh.GHFilter(0, 0, 0.5, 0.2), PredictCorrect)
    with pytest.raises(TypeError, match="predict"):
        run_predict_correct(object(), [1.0])


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(P0=0.0), "P0 .* must be positive"),
        (dict(q=-1.0), "q .* must be non-negative"),
        (dict(r=0.0), "r .* must be positive"),
        (dict(dt=0.0), "dt .* must be positive"),
        (dict(x0=np.nan), "x0 must be finite"),
    ],
)
def test_scalar_filter_validation(kwargs, match):
    args = dict(x0=0.0, P0=1.0, q=0.1, r=1.0)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ScalarGaussianFilter(**args)


def test_run_rejects_bad_readings():
    with pytest.raises(ValueError, match="NaN or inf"):
        run_predict_correct(gh.GHFilter(0, 0, 0.5, 0.2), [1.0, np.nan])
    with pytest.raises(ValueError, match="non-empty 1-D"):
        run_predict_correct(gh.GHFilter(0, 0, 0.5, 0.2), [])
