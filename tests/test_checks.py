"""The validator vocabulary (ddfilter_lite._checks): messages name the argument; the matrix helpers
agree with a second route (the characteristic polynomial, the transpose)."""

import numpy as np
import pytest

from ddfilter_lite import _checks


def test_finite_scalar_names_the_argument():
    assert _checks.finite_scalar("2.5", "g") == 2.5
    with pytest.raises(TypeError, match="g must be a real number; got 'a'"):
        _checks.finite_scalar("a", "g")
    with pytest.raises(ValueError, match="dt must be finite"):
        _checks.finite_scalar(np.inf, "dt")


def test_finite_names_the_argument_and_the_rows():
    with pytest.raises(ValueError, match=r"^y contains NaN or inf \(rows \[2\]\)$"):
        _checks.finite(np.array([[0.0], [1.0], [np.nan]]), "y", rows=True)
    with pytest.raises(ValueError, match="^M contains NaN or inf entries$"):
        _checks.finite(np.array([np.inf]), "M", suffix=" entries")


def test_series_promotes_a_vector_and_checks_the_length():
    assert _checks.series([1.0, 2.0], "e").shape == (2, 1)
    with pytest.raises(ValueError, match=r"e must have shape \(N,\) or \(N, n\) with N >= 2; got \(1,\)"):
        _checks.series([1.0], "e", min_rows=2)
    with pytest.raises(ValueError, match="e contains NaN"):
        _checks.series([1.0, np.nan], "e")
    assert np.isnan(_checks.series([1.0, np.nan], "e", check_finite=False)[1, 0])


def test_matrix_of_a_shape_and_square():
    assert _checks.matrix(np.zeros((2, 3)), "B", (2, None)).shape == (2, 3)
    with pytest.raises(ValueError, match=r"B must have shape \(2, 1\); got \(2, 3\)"):
        _checks.matrix(np.zeros((2, 3)), "B", (2, 1))
    with pytest.raises(ValueError, match=r"M must be a square matrix of shape \(n, n\); got shape \(2, 3\)"):
        _checks.matrix(np.zeros((2, 3)), "M", square=True)
    with pytest.raises(ValueError, match="must be a 2-D matrix"):
        _checks.matrix(np.zeros(3), "C")


def test_covariance_symmetric_psd():
    M = np.array([[2.0, 1.0], [1.0 + 1e-14, 2.0]])
    out = _checks.covariance(M, "Q")
    np.testing.assert_array_equal(out, out.T)
    with pytest.raises(ValueError, match="Q must be symmetric"):
        _checks.covariance([[1.0, 0.5], [0.0, 1.0]], "Q")
    with pytest.raises(ValueError, match="R must be positive semidefinite"):
        _checks.covariance([[1.0, 2.0], [2.0, 1.0]], "R")
    with pytest.raises(ValueError, match="P0 must be positive definite"):
        _checks.covariance([[1.0, 1.0], [1.0, 1.0]], "P0", definite=True)


def test_symmetrize_and_spectral_radius_against_second_routes():
    rng = np.random.default_rng(0)
    M = rng.normal(size=(4, 4))
    S = _checks.symmetrize(M)
    np.testing.assert_array_equal(S, S.T)
    np.testing.assert_allclose(S - M, 0.5 * (M.T - M))
    # the roots of the characteristic polynomial give the same largest modulus
    assert _checks.spectral_radius(M) == pytest.approx(np.max(np.abs(np.roots(np.poly(M)))), rel=1e-8)
    assert _checks.spectral_radius(np.zeros((0, 0))) == 0.0
    assert _checks.spectral_radius([[0.0, 1.0], [-1.0, 0.0]]) == pytest.approx(1.0)
