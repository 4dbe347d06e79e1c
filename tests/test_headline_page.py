"""The headline page's sentences: a difference is called ahead or behind only when its interval, as printed,
lies on one side of zero (issue 24 review: "-0.00" was read as behind), and each interval is printed to the
digits its own width determines (issue 24 review: at two decimals an interval below zero printed as touching it)."""

import numpy as np
import pytest

from booktools.chapters import headline as hlt


@pytest.mark.parametrize(("ci", "digits", "side"), [
    ((-0.004, -0.001), 2, "contains"),      # printed [-0.00, -0.00]: rounds to zero, not behind
    ((-0.0049, 0.0049), 2, "contains"),
    ((-0.02, -0.006), 2, "below"),          # printed [-0.02, -0.01]: behind
    ((0.31, 0.54), 2, "above"),
    ((0.004, 0.3), 2, "contains"),          # printed [+0.00, +0.30]: the low end is zero as printed
    ((-0.004, -0.001), 3, "below"),         # at three decimals the same interval is below zero
])
def test_the_side_is_decided_on_the_printed_interval(ci, digits, side):
    assert hlt.printed_side(ci, digits) == side
    printed = [float(f"{v:.{digits}f}") for v in ci]      # what a reader sees
    assert (printed[0] > 0) == (side == "above") and (printed[1] < 0) == (side == "below")


def test_a_difference_printed_as_zero_is_not_called_behind():
    tiny = {"sweep: univariate N_ID = 6000": {"median": -0.002, "ci": (-0.004, -0.001), "n": 1000},
            "sweep: univariate N_ID = 50": {"median": 1.6, "ci": (1.1, 2.45), "n": 1000},
            "sweep: univariate N_ID = 100": {"median": -0.3, "ci": (-0.5, -0.1), "n": 1000}}
    sentence = hlt.answer_sentence(tiny, "sweep", "X", "size", digits=2)
    assert "behind in univariate N_ID = 100," in sentence
    assert "not told apart in univariate N_ID = 6000" in sentence
    assert "ahead of X in 1 of 3 sizes (univariate N_ID = 50)" in sentence
    one = hlt.answer_sentence({"multivariate": tiny["sweep: univariate N_ID = 6000"]}, "multivariate", "X", "study",
                              digits=2)
    assert "not told apart from X: +0.00 [+0.00, +0.00]" in one and "behind" not in one
    assert hlt.side_words(tiny["sweep: univariate N_ID = 100"]) == "behind"


def test_each_interval_is_printed_to_the_digits_its_width_determines_and_judged_as_printed():
    """Issue 24's review: E2's Direct minus the oracle, [-0.0109, -0.0049] say, printed [-0.01, -0.00] at two decimals
    and was called "not told apart"; to its own digits (standard error 0.0015: thousandths) it is behind."""
    e2 = {"median": -0.0079, "ci": (-0.0109, -0.0049), "n": 1000}
    assert hlt.paired_text(e2) == "-0.008 [-0.011, -0.005]"
    assert hlt.side_words(e2) == "behind" and hlt.side_words(e2, digits=2) == "not told apart from"
    wide = {"median": 42.7, "ci": (38.3, 45.5)}     # standard error 1.8: whole points
    assert hlt.paired_text(wide) == "+43 [+38, +46]"
    # an end within half a printed unit of zero prints as zero, so the interval is not called behind
    near = {"median": -0.15, "ci": (-0.30, -0.004)}  # standard error 0.075: tenths
    assert hlt.paired_text(near) == "-0.1 [-0.3, +0.0]" and hlt.side_words(near) == "not told apart from"


def test_the_words_agree_with_the_printed_interval_on_many_intervals():
    """What a reader sees decides: for each interval, the side named is the side of zero its printed ends lie on."""
    rng = np.random.default_rng(24)
    for _ in range(2000):
        centre, half = rng.normal(0, 1) * 10.0 ** rng.integers(-3, 2), 10.0 ** rng.uniform(-4, 1.5)
        d = {"median": centre, "ci": (centre - half * rng.uniform(0.2, 1.8), centre + half * rng.uniform(0.2, 1.8))}
        lo, hi = (float(t) for t in hlt.paired_text(d).split("[")[1].rstrip("]").split(", "))
        expected = "ahead of" if lo > 0 else "behind" if hi < 0 else "not told apart from"
        assert hlt.side_words(d) == expected, (d, hlt.paired_text(d))
        words = hlt.answer_sentence({"s: a": d, "s: b": d}, "s", "X", "part")
        assert {"ahead of": "ahead of X in 2 of 2", "behind": "behind in a and b",
                "not told apart from": "not told apart in a and b"}[expected] in words, words
