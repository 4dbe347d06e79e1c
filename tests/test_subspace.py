"""N4SID against systems with a known answer: exact without noise, consistent with noise, a second method."""

import numpy as np
import pytest

from ddfilter_lite.comparison.experiments import aerospace_experiment
from ddfilter_lite.foundations.kalman import steady_state_kalman
from ddfilter_lite.foundations.models import LinearStateSpace, simulate, stationary_initial
from ddfilter_lite.standard.identification import IdentificationData, a_instrumental
from ddfilter_lite.standard.subspace import subspace_filter, subspace_identification

A2 = np.array([[0.9, 0.2], [0.0, 0.7]])
B2 = np.array([[1.0], [0.5]])
C2 = np.array([[1.0, 0.0]])


def _markov(A, B, C, n=8):
    return np.array([(C @ np.linalg.matrix_power(A, j) @ B).ravel() for j in range(n)])


def test_an_almost_noise_free_system_is_recovered_exactly():
    # the book's aerospace system (7.21) with its noise scaled by 1e-4: basis-free invariants match
    m = aerospace_experiment().model
    rng = np.random.default_rng(2)
    quiet = stationary_initial(LinearStateSpace(m.A, m.C, m.Q * 1e-8, m.R * 1e-8, B=m.B))
    u = rng.normal(size=(3000, 1))
    s = subspace_identification(simulate(quiet, 3000, rng, u=u).y, u, 3)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(s.A).real), np.sort(np.linalg.eigvals(m.A).real),
                               atol=1e-3)
    np.testing.assert_allclose(_markov(s.A, s.B, s.C, 12), _markov(m.A, m.B, m.C, 12), atol=1e-4)
    assert np.allclose(s.D, 0)


def test_deterministic_and_stochastic_parts_are_consistent():
    model = stationary_initial(LinearStateSpace(A2, C2, 0.1 * np.eye(2), [[0.1]], B=B2))
    rng = np.random.default_rng(0)
    u = rng.normal(size=(40_000, 1))
    s = subspace_identification(simulate(model, 40_000, rng, u=u).y, u, 2)
    np.testing.assert_allclose(_markov(s.A, s.B, s.C), _markov(A2, B2, C2), atol=0.02)
    # the innovation form's impulse response C A^j K_p against the true Kalman predictor's (gain A K)
    Kp = steady_state_kalman(model).K_predictor
    np.testing.assert_allclose(_markov(s.A, s.K_pred, s.C), _markov(A2, Kp, C2), atol=0.02)


def test_n4sid_agrees_with_instrumental_variables_on_the_poles():
    # a second method: IV identification of A from the measured state z (Section 5.1)
    model = stationary_initial(LinearStateSpace(A2, C2, 0.1 * np.eye(2), [[0.1]], B=B2))
    rng = np.random.default_rng(4)
    n = 30_000
    u = rng.normal(size=(n, 1))
    tr = simulate(model, n, rng, u=u)
    z = tr.x + rng.normal(scale=0.1, size=tr.x.shape)
    A_iv = a_instrumental(IdentificationData(tr.y, z, u), B=B2)
    s = subspace_identification(tr.y, u, 2)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(s.A).real), np.sort(np.linalg.eigvals(A_iv).real),
                               atol=0.03)


def test_the_filter_is_written_in_the_basis_of_z_and_reaches_the_baseline():
    model = stationary_initial(LinearStateSpace(A2, C2, 0.1 * np.eye(2), [[0.1]], B=B2))
    rng = np.random.default_rng(6)
    n = 20_000
    u = rng.normal(size=(n, 1))
    tr = simulate(model, n, rng, u=u)
    z = tr.x + rng.normal(scale=0.2, size=tr.x.shape)
    sf = subspace_filter(IdentificationData(tr.y, z, u))
    theta0 = steady_state_kalman(model).filter.theta
    np.testing.assert_allclose(sf.filter.theta, theta0, atol=0.05)
    np.testing.assert_allclose(sf.A, A2, atol=0.05)   # the pole 0.7 is the less visible one in y
    np.testing.assert_allclose(sf.B, B2, atol=0.05)


def test_bad_input_is_named():
    rng = np.random.default_rng(0)
    y, u = rng.normal(size=(500, 1)), rng.normal(size=(500, 1))
    with pytest.raises(ValueError, match="nx must be at least 1"):
        subspace_identification(y, u, 0)
    with pytest.raises(ValueError, match="u must have 500 samples like y"):
        subspace_identification(y, u[:400], 2)
    with pytest.raises(ValueError, match="too few samples for 10 block rows"):
        subspace_identification(y[:60], u[:60], 2)
    with pytest.raises(ValueError, match="y contains NaN or inf"):
        subspace_identification(np.full((500, 1), np.nan), u, 2)
    with pytest.raises(TypeError, match="data must be an IdentificationData"):
        subspace_filter(y)
