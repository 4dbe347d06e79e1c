"""The lfilter evaluation of s_k = M s_{k-1} + v_k against the plain loop."""

import numpy as np
import pytest

from ddfilter_lite.foundations.recursion import (
    MAX_POLYNOMIAL_ORDER,
    state_recursion,
    state_recursion_lfilter,
    state_recursion_loop,
)


def random_stable(n, rng, radius=0.95):
    M = rng.normal(size=(n, n))
    return radius * M / np.max(np.abs(np.linalg.eigvals(M)))


@pytest.mark.parametrize("n", range(1, MAX_POLYNOMIAL_ORDER + 2))
def test_matches_loop(n, rng):
    M = random_stable(n, rng)
    v = rng.normal(size=(5000, n))
    slow = state_recursion_loop(M, v)
    for fast in (state_recursion(M, v), state_recursion_lfilter(M, v)):  # compiled loop, lfilter
        np.testing.assert_allclose(fast, slow, rtol=0, atol=1e-11 * np.max(np.abs(slow)))


def test_repeated_and_complex_eigenvalues(rng):
    J = np.array([[0.9, 1.0, 0.0], [0.0, 0.9, 0.0], [0.0, 0.0, -0.5]])  # Jordan block
    R = np.array([[0.0, -0.8], [0.8, 0.0]])  # rotation, complex pair
    for M in (J, R):
        v = rng.normal(size=(2000, M.shape[0]))
        np.testing.assert_allclose(state_recursion(M, v), state_recursion_loop(M, v), atol=1e-10)
        np.testing.assert_allclose(state_recursion_lfilter(M, v), state_recursion_loop(M, v), atol=1e-10)


def test_initial_state_through_first_input():
    M = np.array([[0.5, 0.1], [0.0, 0.8]])
    v = np.zeros((4, 2))
    v[0] = [1.0, 2.0]
    expected = [np.linalg.matrix_power(M, k) @ v[0] for k in range(4)]
    np.testing.assert_allclose(state_recursion(M, v), expected, atol=1e-14)


@pytest.mark.parametrize(
    "M,v,match",
    [
        (np.eye(2), np.zeros((3, 3)), r"v must have shape \(N, 2\)"),
        (np.ones((2, 3)), np.zeros((3, 2)), r"M must be a square matrix"),
        (np.eye(2), np.full((3, 2), np.nan), "v contains NaN"),
        (np.array([[np.inf]]), np.zeros((3, 1)), "M contains NaN"),
    ],
)
def test_bad_shapes(M, v, match):
    with pytest.raises(ValueError, match=match):
        state_recursion(M, v)
