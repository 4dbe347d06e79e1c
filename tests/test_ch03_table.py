"""Table 3.1 on the Chapter 3 page: every row computed twice, and the rows disagree when the recursion is wrong."""

import numpy as np

from booktools.chapters import ch03
from ddfilter_lite.foundations.models import random_model, simulate


def test_table_3_1_rows_agree_with_brute_force():
    rng = np.random.default_rng(5)
    model = random_model(2, 1, 1, rng)
    u = rng.normal(size=(8, 1))
    traj = simulate(model, 8, rng, u=u)
    rows, worst = ch03.table_3_1_rows(model, traj.y, u, k=4, T=2, lag=3)
    assert [r[0] for r in rows] == list(ch03.TABLE_3_1_HOW)
    assert worst["mean"] < 1e-9 and worst["cov"] < 1e-9
    assert rows[6][2] == "x_2..x_4" and rows[4][3] == "y_0..y_7"


def test_table_3_1_rows_see_a_wrong_record():
    rng = np.random.default_rng(6)
    model = random_model(2, 1, 1, rng)
    u = rng.normal(size=(8, 1))
    traj = simulate(model, 8, rng, u=u)
    rows, _ = ch03.table_3_1_rows(model, traj.y, u, k=4, T=2, lag=3)
    # the brute force conditions on the record: feeding the recursion another one must show up in the means
    from ddfilter_lite.foundations import densities
    other = densities.table_3_1(model, traj.y + 1.0, u, k=4, T=2, lag=3)[0]
    mean, _ = densities.brute_force_density(model, traj.y, u, other.times, other.given)
    assert np.max(np.abs(other.mean - mean)) > 1e-3
