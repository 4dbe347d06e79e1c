"""Markdown tables for the book's pages, shown with ``IPython.display.Markdown``, the mean +- error text, and
the words for a percentage and for where an interval lies against zero."""

from __future__ import annotations

import math

__all__ = ["markdown_table", "mean_pm", "quantile_se", "sampling_decimals", "quantile_text", "median_text", "median_ci_text", "median_interval_text", "percent_text", "interval_text", "zero_side", "zero_words", "and_list"]


def _cell(value):
    text = f"{value:.6g}" if isinstance(value, float) else str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def markdown_table(rows, headers):
    """A pipe table: ``headers`` is a list of column titles, ``rows`` a list of sequences.

    Raises
    ------
    ValueError
        When a row does not have one entry per header.
    """
    headers = list(headers)
    if not headers:
        raise ValueError("markdown_table needs at least one header")
    lines = ["| " + " | ".join(_cell(h) for h in headers) + " |", "|" + " --- |" * len(headers)]
    for i, row in enumerate(rows):
        row = list(row)
        if len(row) != len(headers):
            raise ValueError(f"row {i} has {len(row)} entries; expected {len(headers)} (one per header)")
        lines.append("| " + " | ".join(_cell(v) for v in row) + " |")
    return "\n".join(lines) + "\n"


def mean_pm(values, k=2, digits=4, *, spread="se"):
    """``"mean +- k * error"`` of the finite ``values``, e.g. ``"0.7981 +- 0.0042"``.

    ``spread`` is ``"se"`` (standard error of the mean, the default) or ``"sd"`` (standard
    deviation of the values); computed by :func:`ddfilter_lite.comparison.paired.mean_with_error`.
    """
    from ddfilter_lite.comparison.paired import mean_with_error

    if spread not in ("se", "sd"):
        raise ValueError(f"spread must be 'se' or 'sd'; got {spread!r}")
    st = mean_with_error(values)
    return f"{st['mean']:.{digits}f} +- {k * st[spread]:.{digits}f}"


def quantile_se(values, q):
    """Standard error of the sample ``q``-quantile of the finite ``values``, from the order statistics.

    The ``q``-quantile of ``n`` draws has a binomial rank: about :math:`\\sqrt{n q (1 - q)}` order
    statistics either side of rank :math:`nq` cover one standard error. The estimate is half the
    distance between the order statistics of ranks :math:`nq \\pm \\sqrt{nq(1-q)}` (clipped to the
    sample), so it needs no density estimate. ``nan`` for fewer than two finite values.
    """
    import numpy as np

    v = np.sort(np.asarray(values, dtype=float).ravel())
    v = v[np.isfinite(v)]
    n = v.size
    if not 0 < q < 1:
        raise ValueError(f"q must lie in (0, 1); got {q!r}")
    if n < 2:
        return math.nan
    half = math.sqrt(n * q * (1 - q))
    lo = min(n - 1, max(0, math.floor(n * q - half)))
    hi = min(n - 1, max(0, math.ceil(n * q + half)))
    return float(v[hi] - v[lo]) / 2


def sampling_decimals(se, most=4):
    """:func:`ddfilter_lite.claims.digits.sampling_decimals` (imported when called: the package is not
    loaded with this module)."""
    from ddfilter_lite.claims.digits import sampling_decimals as decimals

    return decimals(se, most)


def quantile_text(values, q, most=4):
    """The sample ``q``-quantile of ``values`` printed to its sampling error
    (:func:`ddfilter_lite.claims.digits.sampling_decimals`: the last digit's unit is the power of ten
    nearest the error, tens or hundreds where the error is that large)."""
    import numpy as np

    from ddfilter_lite.claims.digits import rounded_text

    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return "-"
    return rounded_text(np.quantile(v, q), sampling_decimals(quantile_se(v, q), most))


def median_interval_text(d, signed=True, most=4):
    """``"median [lo, hi]"`` of a paired difference (a dict with ``median`` and ``ci``, as
    :func:`ddfilter_lite.comparison.paired.paired_difference` returns), all three to the digits the
    interval's width determines (:func:`ddfilter_lite.claims.digits.interval_se`), its ends rounded outward so the
    printed interval holds the computed one, e.g. ``"+3 [+0, +6]"``.

    Examples
    --------
    >>> median_interval_text({"median": 3.16, "ci": (0.16, 5.67)}), median_interval_text({"median": 3.1, "ci": (2.61, 3.58)})
    ('+3 [+0, +6]', '+3.1 [+2.6, +3.6]')
    """
    return f"{median_text(d, signed, most)} {median_ci_text(d, signed, most)}"


def median_ci_text(d, signed=True, most=4):
    """The interval of a paired difference (``median`` and ``ci`` as in :func:`median_interval_text`) to the
    digits its width determines, e.g. ``"[+2.6, +3.6]"``, rounded outward
    (:func:`ddfilter_lite.claims.digits.interval_text_to_error`); an infinite end (failures counted) is read from the median."""
    from ddfilter_lite.claims.digits import interval_text_to_error

    return interval_text_to_error(d["ci"], signed, most, center=d["median"])


def median_text(d, signed=True, most=4):
    """The median of a paired difference (``median`` and ``ci`` as in :func:`median_interval_text`) to the
    digits its interval determines, e.g. ``"+3"`` for a median 3.16 in [0.16, 5.67]."""
    from ddfilter_lite.claims.digits import interval_se, rounded_text

    return rounded_text(d["median"], sampling_decimals(interval_se(d["ci"], d["median"]), most), signed)


def percent_text(percent, digits=1):
    """A percentage (0 to 100) as text with ``digits`` decimals, never rounded to 0 or 100 when it is not.

    A share above 0 that would print as 0 reads ``"less than 0.1"`` (for ``digits=1``); one below 100
    that would print as 100 reads ``"more than 99.9"``.

    Raises
    ------
    ValueError
        When ``percent`` is not a finite number in [0, 100] or ``digits`` is negative.

    Examples
    --------
    >>> percent_text(0.1), percent_text(0.0), percent_text(0.04), percent_text(43.26), percent_text(99.99)
    ('0.1', '0.0', 'less than 0.1', '43.3', 'more than 99.9')
    """
    if not isinstance(digits, int) or digits < 0:
        raise ValueError(f"digits must be a non-negative integer; got {digits!r}")
    p = float(percent)
    if not math.isfinite(p) or not 0.0 <= p <= 100.0:
        raise ValueError(f"percent must be a finite number in [0, 100]; got {percent!r}")
    step = 10.0 ** -digits
    if 0.0 < p < step / 2:
        return f"less than {step:.{digits}f}"
    if 100.0 - step / 2 <= p < 100.0:
        return f"more than {100.0 - step:.{digits}f}"
    return f"{p:.{digits}f}"


def _bounds(ci):
    lo, hi = (float(x) for x in ci)
    if math.isnan(lo) or math.isnan(hi) or lo > hi:
        raise ValueError(f"an interval needs two numbers, the lower one first; got {ci!r}")
    return lo, hi


def interval_text(ci, digits=2, signed=True):
    """``"[lo, hi]"``, with signs unless ``signed=False``, e.g. ``"[-2.02, +0.68]"``, from an interval ``(lo, hi)``.

    Raises
    ------
    ValueError
        When ``ci`` is not two numbers with the lower one first.

    Examples
    --------
    >>> interval_text((-2.0213, 0.68)), interval_text([1, 3], digits=1), interval_text([1, 3], signed=False)
    ('[-2.02, +0.68]', '[+1.0, +3.0]', '[1.00, 3.00]')
    """
    lo, hi = _bounds(ci)
    sign = "+" if signed else ""
    return f"[{lo:{sign}.{digits}f}, {hi:{sign}.{digits}f}]"


def zero_side(ci):
    """Where an interval ``(lo, hi)`` lies against zero: ``"above"``, ``"below"`` or ``"contains"`` (an end on zero contains it).

    Raises
    ------
    ValueError
        When ``ci`` is not two numbers with the lower one first.

    Examples
    --------
    >>> zero_side((0.5, 2.0)), zero_side((-3.0, -0.1)), zero_side((0.0, 1.0))
    ('above', 'below', 'contains')
    """
    lo, hi = _bounds(ci)
    return "above" if lo > 0 else "below" if hi < 0 else "contains"


def zero_words(ci):
    """Where an interval ``(lo, hi)`` lies against zero: ``"is above zero"``, ``"is below zero"`` or ``"contains zero"``.

    An end on zero counts as containing it.

    Raises
    ------
    ValueError
        When ``ci`` is not two numbers with the lower one first.

    Examples
    --------
    >>> zero_words((0.5, 2.0)), zero_words((-3.0, -0.1)), zero_words((-2.02, 0.68)), zero_words((0.0, 1.0))
    ('is above zero', 'is below zero', 'contains zero', 'contains zero')
    """
    return {"above": "is above zero", "below": "is below zero", "contains": "contains zero"}[zero_side(ci)]


def and_list(items):
    """``"a"``, ``"a and b"``, ``"a, b and c"``: a non-empty list of words in prose.

    Raises
    ------
    ValueError
        When ``items`` is empty.

    Examples
    --------
    >>> and_list(["E1"]), and_list(["E1", "E2"]), and_list(["E1", "E2", "E3"])
    ('E1', 'E1 and E2', 'E1, E2 and E3')
    """
    items = [str(i) for i in items]
    if not items:
        raise ValueError("and_list needs at least one item")
    return items[0] if len(items) == 1 else ", ".join(items[:-1]) + " and " + items[-1]
