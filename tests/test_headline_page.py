"""The headline page's sentences and intervals (issue 24's review, then issue 23's re-read).

An interval is printed outward (its low end rounded down, its high end up), so the printed interval holds the
computed one, and to the digits its width determines, more where that would put the printed interval on another
side of zero than the computed one. A difference is called ahead or behind where its computed interval lies on one
side of zero, as the ledger's rules decide, which is then where its printed interval lies: the multivariate sweep's
N_ID = 800, +13.6 [+4.1, +22.4], printed "+10 [+0, +20]" to tens and was called "not told apart" on the page whose
ledger row said Direct beats the standard solution there.
"""

import numpy as np
import pytest

from booktools.chapters import headline as hlt
from ddfilter_lite.claims import rules


def _ends(text):
    return [float(t) for t in text.split("[")[1].rstrip("]").split(", ")]


@pytest.mark.parametrize(("ci", "digits", "side"), [
    ((-0.004, -0.001), 2, "contains"),      # printed [-0.01, +0.00]: to two decimals it reaches zero
    ((-0.0049, 0.0049), 2, "contains"),
    ((-0.02, -0.011), 2, "below"),          # printed [-0.02, -0.01]
    ((-0.02, -0.006), 2, "contains"),       # printed [-0.02, +0.00]: the high end rounded up reaches zero
    ((0.31, 0.54), 2, "above"),
    ((0.004, 0.3), 2, "contains"),          # printed [+0.00, +0.30]
    ((-0.004, -0.001), 3, "below"),         # at three decimals the same interval is below zero
])
def test_with_digits_given_the_side_is_that_of_the_interval_printed_outward(ci, digits, side):
    assert hlt.printed_side(ci, digits) == side
    lo, hi = _ends(hlt.paired_text({"median": sum(ci) / 2, "ci": ci}, digits))
    assert lo <= ci[0] and hi >= ci[1]      # outward: the printed interval holds the computed one
    assert (lo > 0) == (side == "above") and (hi < 0) == (side == "below")


def test_the_multivariate_sweep_at_800_is_ahead_as_its_ledger_row_says():
    d = {"median": 13.6, "ci": (4.1, 22.4), "n": 60}      # se 4.7: tens, where the low end would print as 0
    assert hlt.paired_text(d) == "+14 [+4, +23]" and hlt.side_words(d) == "ahead of"
    assert rules.beats(d["ci"]).status == "holds"         # the ledger's rule on the same interval
    oracle = {"median": -5.2, "ci": (-14.6, 1.6), "n": 59}
    assert hlt.paired_text(oracle) == "-10 [-20, +10]" and hlt.side_words(oracle) == "not told apart from"
    sentence = hlt.answer_sentence({"sweep: a": d, "sweep: b": {"median": 2.0, "ci": (1.0, 3.0)}}, "sweep", "X", "size")
    assert "ahead of X in 2 of 2 sizes (a and b)" in sentence


def test_with_digits_given_a_difference_printed_as_zero_is_not_called_behind():
    tiny = {"sweep: univariate N_ID = 6000": {"median": -0.002, "ci": (-0.004, -0.001), "n": 1000},
            "sweep: univariate N_ID = 50": {"median": 1.6, "ci": (1.1, 2.45), "n": 1000},
            "sweep: univariate N_ID = 100": {"median": -0.3, "ci": (-0.5, -0.1), "n": 1000}}
    sentence = hlt.answer_sentence(tiny, "sweep", "X", "size", digits=2)
    assert "behind in univariate N_ID = 100," in sentence
    assert "not told apart in univariate N_ID = 6000" in sentence
    assert "ahead of X in 1 of 3 sizes (univariate N_ID = 50)" in sentence
    one = hlt.answer_sentence({"multivariate": tiny["sweep: univariate N_ID = 6000"]}, "multivariate", "X", "study",
                              digits=2)
    assert "not told apart from X: +0.00 [-0.01, +0.00]" in one and "behind" not in one
    # to its own digits the same interval is below zero, and printed so
    own = hlt.answer_sentence({"multivariate": tiny["sweep: univariate N_ID = 6000"]}, "multivariate", "X", "study")
    assert "behind X: -0.002 [-0.004, -0.001]" in own
    assert hlt.side_words(tiny["sweep: univariate N_ID = 100"]) == "behind"


def test_each_interval_is_printed_to_the_digits_its_width_determines_and_more_where_zero_needs_them():
    """Issue 24's review: E2's Direct minus the oracle, [-0.0109, -0.0049] say, printed [-0.01, -0.00] at two decimals
    and was called "not told apart"; to its own digits (standard error 0.0015: thousandths) it is behind."""
    e2 = {"median": -0.0079, "ci": (-0.0109, -0.0049), "n": 1000}
    assert hlt.paired_text(e2) == "-0.008 [-0.011, -0.004]"
    assert hlt.side_words(e2) == "behind" and hlt.side_words(e2, digits=2) == "not told apart from"
    wide = {"median": 42.7, "ci": (38.3, 45.5)}     # standard error 1.8: whole points
    assert hlt.paired_text(wide) == "+43 [+38, +46]"
    # an end just below zero: tenths would print it as zero, so it prints to the digits that show it below
    near = {"median": -0.15, "ci": (-0.30, -0.004)}  # standard error 0.075: tenths
    assert hlt.paired_text(near) == "-0.150 [-0.300, -0.004]" and hlt.side_words(near) == "behind"
    assert hlt.side_words({"median": 0.15, "ci": (0.004, 0.30)}) == "ahead of"


def test_the_words_agree_with_the_printed_and_the_computed_interval_on_many_intervals():
    """For each interval: the printed one holds the computed one, and the side named is the side of zero both lie on."""
    rng = np.random.default_rng(24)
    for _ in range(2000):
        centre, half = rng.normal(0, 1) * 10.0 ** rng.integers(-3, 2), 10.0 ** rng.uniform(-4, 1.5)
        d = {"median": centre, "ci": (centre - half * rng.uniform(0.2, 1.8), centre + half * rng.uniform(0.2, 1.8))}
        lo, hi = _ends(hlt.paired_text(d))
        assert lo <= d["ci"][0] and hi >= d["ci"][1], (d, hlt.paired_text(d))
        expected = "ahead of" if lo > 0 else "behind" if hi < 0 else "not told apart from"
        computed = "ahead of" if d["ci"][0] > 0 else "behind" if d["ci"][1] < 0 else "not told apart from"
        assert hlt.side_words(d) == expected == computed, (d, hlt.paired_text(d))
        words = hlt.answer_sentence({"s: a": d, "s: b": d}, "s", "X", "part")
        assert {"ahead of": "ahead of X in 2 of 2", "behind": "behind in a and b",
                "not told apart from": "not told apart in a and b"}[expected] in words, words
