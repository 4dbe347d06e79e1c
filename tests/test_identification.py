"""IV and LS identification of A and C (Section 5.1) against the truth and the bias formula (5.8d)."""

import numpy as np
import pytest

from ddfilter_lite import thesis_data
from ddfilter_lite.comparison.montecarlo import run_replicas
from ddfilter_lite.foundations.models import (
    LinearStateSpace,
    desired_variable,
    random_model,
    simulate,
    stationary_initial,
)
from ddfilter_lite.standard.identification import (
    IdentificationData,
    InstrumentError,
    a_instrumental,
    a_least_squares,
    c_instrumental,
    c_least_squares,
    least_squares_bias,
)

UNI = thesis_data.load("ch07_univariate")
E3 = UNI["experiments"]["E3"]
TRUTH = stationary_initial(LinearStateSpace([[0.8]], [[3.0]], [[E3["Q"]]], [[E3["R"]]]))


def uni_dataset(rng, n):
    tr = simulate(TRUTH, n, rng)
    return IdentificationData(tr.y, desired_variable(tr.x, [[E3["Sigma_e"]]], rng))


def test_iv_is_unbiased_and_ls_has_the_bias_of_eq_5_8d():
    # seed 5, 400 datasets of 4000 samples: IV within 4 standard errors of the truth,
    # LS within 4 standard errors of its limit A - A Se (Px + Se)^-1, far from the truth
    run = run_replicas(lambda rng, i: (lambda d: [a_instrumental(d)[0, 0], c_instrumental(d)[0, 0],
                                                  a_least_squares(d)[0, 0], c_least_squares(d)[0, 0]])(
        uni_dataset(rng, 4000)), 400, seed=5, progress=False)
    assert run.n_failed == 0
    est = np.array(run.ok)
    mean, se = est.mean(0), est.std(0, ddof=1) / np.sqrt(len(est))
    bias_A, bias_C = least_squares_bias([[0.8]], [[3.0]], [[E3["Q"]]], [[E3["Sigma_e"]]])
    assert abs(mean[0] - 0.8) < 4 * se[0]
    assert abs(mean[1] - 3.0) < 4 * se[1]
    assert abs(mean[2] - (0.8 + bias_A[0, 0])) < 4 * se[2] + 1e-3  # finite-N correction is O(1/N)
    assert abs(mean[3] - (3.0 + bias_C[0, 0])) < 4 * se[3] + 1e-3
    assert abs(mean[2] - 0.8) > 50 * se[2]


def test_multivariate_iv_with_known_and_estimated_B(rng):
    model = stationary_initial(random_model(3, 2, 1, rng))
    model = model.with_initial(np.zeros(3), model.P0)
    n = 40_000
    u = rng.normal(size=(n, 1))
    tr = simulate(model, n, rng, u=u)
    d = IdentificationData(tr.y, desired_variable(tr.x, 0.05 * np.eye(3), rng), u)
    A_iv = a_instrumental(d, B=model.B)
    A_j, B_j = a_instrumental(d, estimate_B=True)
    C_iv = c_instrumental(d)
    np.testing.assert_allclose(A_iv, model.A, atol=0.05)
    np.testing.assert_allclose(A_j, model.A, atol=0.05)
    np.testing.assert_allclose(B_j, model.B, atol=0.05)
    np.testing.assert_allclose(C_iv, model.C, atol=0.05)


def test_noise_free_z_recovers_the_matrices_exactly(rng):
    model = random_model(2, 1, 0, rng)
    tr = simulate(model.with_initial(np.zeros(2), np.eye(2)), 500, rng)
    d = IdentificationData(tr.x @ model.C.T, tr.x)  # y = C x exactly, z = x exactly
    np.testing.assert_allclose(c_instrumental(d), model.C, atol=1e-10)
    np.testing.assert_allclose(c_least_squares(d), model.C, atol=1e-10)


def test_singular_instrument_is_a_clear_error():
    n = 100
    z = np.column_stack([np.ones(n), np.ones(n)])  # collinear: z does not excite both states
    d = IdentificationData(np.ones((n, 1)), z)
    with pytest.raises(InstrumentError, match="does not excite every state direction"):
        a_instrumental(d)
    with pytest.raises(InstrumentError, match="condition number"):
        c_instrumental(d)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(y=np.ones((10, 1)), z=np.ones(10)), r"z must have shape \(N, nx\)"),
        (dict(y=np.ones((9, 1)), z=np.ones((10, 1))), r"y must have shape \(10, ny\)"),
        (dict(y=np.ones((10, 1)), z=np.ones((10, 1)), u=np.ones((9, 1))), r"u must have shape \(10, nu\)"),
        (dict(y=np.ones((10, 1)), z=np.r_[np.ones(9), np.nan][:, None]), r"z contains NaN or inf \(rows \[9\]\)"),
    ],
)
def test_bad_datasets(kwargs, match):
    with pytest.raises(ValueError, match=match):
        IdentificationData(**kwargs)


def test_inputs_need_B_or_estimation(rng):
    d = IdentificationData(rng.normal(size=(50, 1)), rng.normal(size=(50, 2)), rng.normal(size=(50, 1)))
    with pytest.raises(ValueError, match=r"pass B of shape \(2, 1\)"):
        a_instrumental(d)
    with pytest.raises(ValueError, match=r"B must have shape \(2, 1\)"):
        a_instrumental(d, B=np.ones((1, 2)))
    with pytest.raises(ValueError, match="at least"):
        a_instrumental(IdentificationData(np.ones((3, 1)), np.ones((3, 2))))
