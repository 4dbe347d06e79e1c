"""The noisy-scales computations of Section 2.1 against the thesis's numbers and brute force."""

import numpy as np
import pytest

from ddfilter_lite import thesis_data
from ddfilter_lite.foundations import scales

SCALES = thesis_data.load("ch02_scales")
WEIGHTS = thesis_data.load("ch02_weights")


@pytest.mark.parametrize("case", ["2.1a", "2.1b", "2.1c"])
def test_fig_2_1_intervals_match_thesis_text(case):
    c = SCALES["two_scales"]["cases"][case]
    r = SCALES["two_scales"]["readings_kg"]
    band = scales.consistent_interval([r["A"], r["B"]], [c["error_A_kg"], c["error_B_kg"]])
    assert [band.lo, band.hi] == c["thesis_interval_kg"]


def test_interval_brute_force(rng):
    for _ in range(50):
        v = rng.uniform(70, 90, 3)
        e = rng.uniform(0, 10, 3)
        band = scales.consistent_interval(v, e)
        grid = np.linspace(50, 110, 60001)
        ok = np.all(np.abs(grid[:, None] - v) <= e + 1e-12, axis=1)
        if ok.any():
            assert band.lo == pytest.approx(grid[ok].min(), abs=2e-3)
            assert band.hi == pytest.approx(grid[ok].max(), abs=2e-3)
        else:
            assert band.empty


def test_points_of_section_2_1():
    # 3 kg / 9 kg: neither the better scale (80) nor the average (85) is possible
    band = scales.consistent_interval([80, 90], [3, 9])
    assert 80 not in band and 85 not in band and band.midpoint == 82
    assert band.width < 2 * 3  # narrower than A's error bar alone
    # 1 kg / 9 kg: one weight left
    assert scales.consistent_interval([80, 90], [1, 9]) == scales.Interval(81.0, 81.0)
    # contradictory readings
    empty = scales.consistent_interval([80, 90], [1, 1])
    assert empty.empty and empty.width == 0
    with pytest.raises(ValueError, match="is empty"):
        _ = empty.midpoint


def test_inverse_variance_closed_form():
    mean, std = scales.inverse_variance_estimate([80, 90], [3, 9])
    assert mean == pytest.approx((80 / 9 + 90 / 81) / (1 / 9 + 1 / 81))
    assert std == pytest.approx((1 / 9 + 1 / 81) ** -0.5)
    with pytest.raises(ValueError, match="sigmas must be positive"):
        scales.inverse_variance_estimate([80, 90], [0, 1])


def test_least_squares_line_and_se_match_polyfit():
    t = np.array(WEIGHTS["reading_days"], dtype=float)
    y = np.array(WEIGHTS["readings_kg"])
    a, b = scales.least_squares_line(t, y)
    p, cov = np.polyfit(t, y, 1, cov="unscaled")
    resid = y - np.polyval(p, t)
    assert (b, a) == pytest.approx(tuple(p), rel=1e-12)
    se = np.sqrt(cov[0, 0] * np.sum(resid**2) / (t.size - 2))
    assert scales.slope_standard_error(t, y) == pytest.approx(se, rel=1e-10)


def test_fig_2_3_thresholds_decide_both_hypotheses():
    t = np.array(WEIGHTS["reading_days"], dtype=float)
    y = np.array(WEIGHTS["readings_kg"])
    thr = scales.hypothesis_error_thresholds(t, y)
    a, b = scales.least_squares_line(t, y)
    assert thr["constant"] == pytest.approx((78.5 - 71.8) / 2)
    assert scales.line_fits_all_bars(t, y, thr["least_squares_line"] + 1e-9, a, b)
    assert not scales.line_fits_all_bars(t, y, thr["least_squares_line"] - 1e-6, a, b)
    assert scales.constant_fits_all_bars(y, thr["constant"] + 1e-9)
    assert not scales.constant_fits_all_bars(y, thr["constant"] - 1e-6)
    chosen = SCALES["fig_2_3_error_kg"]["value"]
    assert thr["least_squares_line"] <= chosen < thr["constant"]


def test_admissible_slopes_against_brute_force():
    days = np.array([1.0, 2.0, 3.0])
    z = np.array(SCALES["three_days"]["readings_kg"])
    e = SCALES["three_days"]["error_kg"]
    (lo, hi), ((a_lo, b_lo), (a_hi, b_hi)) = scales.admissible_slope_range(days, z, e)
    # brute force: slope b admissible iff the intervals for a overlap
    bs = np.linspace(-15, 15, 30001)
    ok = [np.max(z - e - b * days) <= np.min(z + e - b * days) + 1e-12 for b in bs]
    assert lo == pytest.approx(bs[ok].min(), abs=1e-3)
    assert hi == pytest.approx(bs[ok].max(), abs=1e-3)
    assert scales.line_fits_all_bars(days, z, e + 1e-9, a_lo, b_lo)
    assert scales.line_fits_all_bars(days, z, e + 1e-9, a_hi, b_hi)
    with pytest.raises(ValueError, match="no straight line"):
        scales.admissible_slope_range(days, [0.0, 10.0, 0.0], 1.0)


def test_sampled_paths_are_admissible(rng):
    z = np.array([85.0, 81.0, 84.0])
    paths = scales.sample_admissible_paths(z, 10.0, 500, rng)
    assert paths.shape == (500, 3)
    assert np.all(np.abs(paths - z) <= 10.0)


@pytest.mark.parametrize("dist,sd", [("uniform", 5 / np.sqrt(3)), ("gaussian", 5.0)])
def test_simulated_readings_statistics(dist, sd, rng):
    n = 200_000
    z = scales.simulate_readings(85.0, 5.0, n, rng, distribution=dist)
    # mean within 4 standard errors, sd within 1 %
    assert abs(z.mean() - 85.0) < 4 * sd / np.sqrt(n)
    assert z.std() == pytest.approx(sd, rel=0.01)
    if dist == "uniform":
        assert z.min() >= 80.0 and z.max() <= 90.0
    run = scales.running_mean(z[:10])
    np.testing.assert_allclose(run, [z[: k + 1].mean() for k in range(10)])


def test_bad_inputs(rng):
    with pytest.raises(ValueError, match="readings must be a non-empty 1-D array"):
        scales.consistent_interval([], 1.0)
    with pytest.raises(ValueError, match="readings contains NaN"):
        scales.consistent_interval([1.0, np.nan], 1.0)
    with pytest.raises(ValueError, match="errors must be finite and non-negative"):
        scales.consistent_interval([1.0, 2.0], -1.0)
    with pytest.raises(ValueError, match=r"shape \(2,\) like readings"):
        scales.consistent_interval([1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="distribution must be"):
        scales.simulate_readings(85, 5, 10, rng, distribution="cauchy")
    with pytest.raises(ValueError, match="two distinct times"):
        scales.least_squares_line([1.0, 1.0], [2.0, 3.0])
