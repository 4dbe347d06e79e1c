"""The headline page's sentences: a difference is called ahead or behind only when its interval, as printed,
lies on one side of zero (issue 24 review: "-0.00" was read as behind)."""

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


def test_a_difference_printed_as_minus_zero_is_not_called_behind():
    tiny = {"sweep: univariate N_ID = 6000": {"median": -0.002, "ci": (-0.004, -0.001), "n": 1000},
            "sweep: univariate N_ID = 50": {"median": 1.6, "ci": (1.1, 2.45), "n": 1000},
            "sweep: univariate N_ID = 100": {"median": -0.3, "ci": (-0.5, -0.1), "n": 1000}}
    sentence = hlt.answer_sentence(tiny, "sweep", "X", "size")
    assert "behind in univariate N_ID = 100," in sentence
    assert "not told apart in univariate N_ID = 6000" in sentence
    assert "ahead of X in 1 of 3 sizes (univariate N_ID = 50)" in sentence
    one = hlt.answer_sentence({"multivariate": tiny["sweep: univariate N_ID = 6000"]}, "multivariate", "X", "study")
    assert "not told apart from X: -0.00 [-0.00, -0.00]" in one and "behind" not in one
    assert hlt.side_words(tiny["sweep: univariate N_ID = 100"]) == "behind"
