"""Chapter 6 page helpers: the full parameter (6.27) of a direct filter, the fixed blocks put back, and its free
parameter as a table with labelled blocks."""

import numpy as np

from booktools.chapters.ch06 import full_parameter, theta_table
from ddfilter_lite.foundations.kalman import SteadyStateFilter


def test_the_full_parameter_holds_the_fixed_blocks_and_the_free_ones_in_the_thesis_order():
    rng = np.random.default_rng(0)
    A1, By0, Bu1 = 0.1 * rng.normal(size=(3, 3)), rng.normal(size=(3, 2)), rng.normal(size=(3, 1))
    full = full_parameter(SteadyStateFilter(A1=A1, By0=By0, Bu1=Bu1))
    # counted by hand: A[0] 3x3, A[1] 3x3, B_y[0] 3x2, B_u[0] 3x1, B_u[1] 3x1
    assert full.shape == (3, 3 + 3 + 2 + 1 + 1) and full.size == 30
    assert np.array_equal(full[:, :3], np.eye(3)) and np.array_equal(full[:, 3:6], A1)
    assert np.array_equal(full[:, 6:8], By0) and not full[:, 8:9].any() and np.array_equal(full[:, 9:], Bu1)
    # without an input: only A[0], A[1] and B_y[0]
    assert full_parameter(SteadyStateFilter(A1=A1, By0=By0)).shape == (3, 3 + 3 + 2)


def test_the_theta_table_labels_each_block_and_keeps_the_thesis_order():
    rng = np.random.default_rng(1)
    A1, By0, Bu1 = 0.1 * rng.normal(size=(3, 3)), rng.normal(size=(3, 2)), rng.normal(size=(3, 1))
    flt = SteadyStateFilter(A1=A1, By0=By0, Bu1=Bu1)
    rows, headers = theta_table(flt, digits=3)
    assert headers == ["state", "A^[1] col 1", "A^[1] col 2", "A^[1] col 3", "B_y^[0] col 1", "B_y^[0] col 2",
                       "B_u^[1]"]
    assert [r[0] for r in rows] == ["1", "2", "3"]
    # the entries, read back, are theta row by row in the order [A1, By0, Bu1] (6.39a)
    np.testing.assert_allclose([[float(v) for v in r[1:]] for r in rows], flt.theta, atol=5e-4)
    # without an input the B_u^[1] block has no column
    assert theta_table(SteadyStateFilter(A1=A1, By0=By0))[1][-1] == "B_y^[0] col 2"
