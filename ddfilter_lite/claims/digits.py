"""A statistic printed to the digits its sampling error determines (issue 23).

A Monte-Carlo summary (a median, a quantile, the ends of a 95 % interval) is known only to its
standard error; the digits below it are set by the draw, and where a fit is ill-conditioned by the
machine too (another BLAS kernel moves a few replicas, and the summary moves by a fraction of its
error). Printing them makes two correct runs disagree on the page. The rule here: the unit of the
last printed digit is the power of ten nearest the standard error (within a factor
:math:`\\sqrt{10}` of it, by its logarithm), tens or hundreds when the error is that large.

Two runs that differ by less than that unit print numbers at most one unit apart, which is what
a rounding boundary can do and what :func:`booktools.crosskernel.agree` allows.

An interval is printed *outward* (its low end rounded down, its high end up), so the printed
interval always holds the computed one. Where a sentence names the side of zero an interval lies
on, :func:`interval_decimals` gives the digits that show that side (more than the error
determines when an end lies within a unit of zero; such an end can move across the unit on
another machine, so the pages checked across kernels print to the error only).
"""

from __future__ import annotations

import math

__all__ = ["Z95", "SIDE_DECIMALS", "sampling_decimals", "rounded_text", "rounded_end", "outward_ends", "interval_se",
           "interval_decimals",
           "interval_text_to_error"]

#: The normal quantile of a two-sided 95 % interval: an interval of width ``w`` around a roughly
#: normal estimate has standard error ``w / (2 Z95)``.
Z95 = 1.959963984540054


def sampling_decimals(se, most=4):
    """Decimals to print a statistic with standard error ``se``: its last digit's unit is the power of ten nearest ``se``.

    Negative for errors of about 10 or more (``-1``: to tens). At most ``most``; ``most`` when ``se``
    is zero or not finite (nothing says the digits are not determined).

    Examples
    --------
    >>> sampling_decimals(0.03), sampling_decimals(0.3), sampling_decimals(1.4), sampling_decimals(7.1), sampling_decimals(450)
    (2, 1, 0, -1, -3)
    >>> sampling_decimals(1e-9), sampling_decimals(0.0), sampling_decimals(float("inf"))
    (4, 4, 4)
    """
    if not (se > 0 and math.isfinite(se)):
        return most
    return int(min(most, -round(math.log10(se))))


def rounded_text(value, decimals, signed=False):
    """``value`` rounded to ``decimals`` (negative: to tens, hundreds, ...), ``"+"`` before a positive one if ``signed``.

    Never prints ``-0``; infinite values print as ``inf``/``-inf``.

    Examples
    --------
    >>> rounded_text(3.16, 0, signed=True), rounded_text(31.23, -1), rounded_text(-1022.0, -1), rounded_text(-0.4, 0)
    ('+3', '30', '-1020', '0')
    >>> rounded_text(0.5117, 1), rounded_text(float("-inf"), 1)
    ('0.5', '-inf')
    """
    value = float(value)
    sign = "+" if signed else ""
    if not math.isfinite(value):
        return f"{value:{sign}}"
    d = int(decimals)
    r = round(value, d) if d < 0 else value
    text = f"{r:{sign}.{max(d, 0)}f}"
    if float(text) == 0:   # "-0", "-0.0": a value that rounds to zero prints as zero
        text = f"{0.0:{sign}.{max(d, 0)}f}"
    return text


def interval_se(ci, center=None):
    """Standard error read off a 95 % interval ``(lo, hi)``: its width over :math:`2 z_{0.975}`.

    Where one end is infinite (a failure counted against a solution decides it), the finite half
    from ``center`` (the point estimate) to the finite end, over :math:`z_{0.975}`; ``nan`` when
    that is not available.

    Examples
    --------
    >>> round(interval_se((0.16, 5.67)), 3), round(interval_se((float("-inf"), 2.0), center=-1.0), 3)
    (1.406, 1.531)
    """
    lo, hi = (float(v) for v in ci)
    if math.isfinite(lo) and math.isfinite(hi):
        return (hi - lo) / (2 * Z95)
    if center is None or not math.isfinite(float(center)):
        return math.nan
    ends = [abs(e - float(center)) for e in (lo, hi) if math.isfinite(e)]
    return ends[0] / Z95 if ends else math.nan


#: The most decimals :func:`interval_decimals` goes to for an interval's side of zero to show (an end
#: closer to zero than that prints as zero).
SIDE_DECIMALS = 12


def rounded_end(value, decimals, up, signed=False):
    """An interval's end ``value`` rounded *outward* to ``decimals`` (negative: to tens, hundreds, ...): up for a
    high end (``up=True``), down for a low one, so the printed interval holds the computed one.

    A value on the grid already (within floating-point noise of it) is not moved. Never prints ``-0``;
    infinite values print as ``inf``/``-inf``.

    Examples
    --------
    >>> rounded_end(0.16, 0, up=False), rounded_end(5.67, 0, up=True), rounded_end(-0.004, 2, up=True, signed=True)
    ('0', '6', '+0.00')
    >>> rounded_end(0.29, 2, up=False), rounded_end(31.23, -1, up=False), rounded_end(58.93, -1, up=True)
    ('0.29', '30', '60')
    """
    value = float(value)
    if not math.isfinite(value):
        return rounded_text(value, decimals, signed)
    d = int(decimals)
    scaled = value * 10.0 ** d
    near = round(scaled)
    if abs(scaled - near) <= 1e-9 * max(1.0, abs(scaled)):
        k = near
    else:
        k = math.ceil(scaled) if up else math.floor(scaled)
    return rounded_text(k / 10.0 ** d if d >= 0 else k * 10.0 ** -d, d, signed)


def outward_ends(ci, decimals, signed=False):
    """The ends of the interval ``ci = (lo, hi)`` as text, rounded outward to ``decimals`` (:func:`rounded_end`).

    Examples
    --------
    >>> outward_ends((0.16, 5.67), 0), outward_ends((-0.0109, -0.0049), 3, signed=True)
    (('0', '6'), ('-0.011', '-0.004'))
    """
    lo, hi = ci
    return rounded_end(lo, decimals, up=False, signed=signed), rounded_end(hi, decimals, up=True, signed=signed)


def _side(lo, hi):
    return "above" if lo > 0 else "below" if hi < 0 else "contains"


def interval_decimals(ci, center=None, most=4):
    """Decimals to print the interval ``ci = (lo, hi)`` (and its centre) with, where the words beside it name its side of zero.

    :func:`sampling_decimals` of the interval's standard error (:func:`interval_se`, at most ``most``),
    then one more at a time while the interval printed outward (:func:`rounded_end`) lies on another
    side of zero than the computed one, up to :data:`SIDE_DECIMALS`: an interval above zero is not
    printed with a low end of zero. ``most`` where the width says nothing.

    Examples
    --------
    >>> interval_decimals((0.16, 5.67)), interval_decimals((4.1, 22.4)), interval_decimals((-14.6, 1.6))
    (1, 0, -1)
    >>> interval_decimals((-0.0109, -0.0049)), interval_decimals((-0.30, -0.004))
    (3, 3)
    """
    d = sampling_decimals(interval_se(ci, center), most)
    lo, hi = (float(v) for v in ci)
    while d < max(most, SIDE_DECIMALS):
        if _side(*(float(t) for t in outward_ends((lo, hi), d))) == _side(lo, hi):
            break
        d += 1
    return d


def interval_text_to_error(ci, signed=True, most=4, center=None):
    """``"[lo, hi]"`` with both ends to the digits the interval's own width determines (:func:`interval_se`),
    rounded outward (:func:`rounded_end`): the printed interval holds the computed one.

    Examples
    --------
    >>> interval_text_to_error((0.16, 5.67)), interval_text_to_error((31.23, 58.93), signed=False)
    ('[+0, +6]', '[30, 60]')
    >>> interval_text_to_error((2.61, 3.58)), interval_text_to_error((-14.6, 1.6))
    ('[+2.6, +3.6]', '[-20, +10]')
    """
    lo, hi = outward_ends(ci, sampling_decimals(interval_se(ci, center), most), signed)
    return f"[{lo}, {hi}]"
