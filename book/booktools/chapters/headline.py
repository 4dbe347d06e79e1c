"""Tables and sentences of the headline page: Direct against each rival, study by study."""

from __future__ import annotations

from booktools.report import and_list, markdown_table, zero_side
from ddfilter_lite.claims import SAME_TOL
from ddfilter_lite.claims.digits import interval_decimals, outward_ends, rounded_text

__all__ = ["paired_decimals", "paired_text", "comparison_table", "printed_side", "paired_side", "SIDE_WORDS", "side_words",
           "sides_by_study", "answer_sentence"]


def paired_decimals(d, most=4):
    """Decimals to print a paired result ``d`` with: the unit its interval's width determines, more where the
    interval would otherwise print on another side of zero than it lies
    (:func:`ddfilter_lite.claims.digits.interval_decimals`, about the median where an end is infinite), at most ``most``.
    A wide interval prints to whole points, a narrow one to thousandths; no digit below what the replicas determine
    unless zero needs it.

    Examples
    --------
    >>> paired_decimals({"median": 42.7, "ci": (38.3, 45.5)}), paired_decimals({"median": -0.008, "ci": (-0.0109, -0.0050)})
    (0, 3)
    >>> paired_decimals({"median": 13.6, "ci": (4.1, 22.4)})   # to tens the low end would print as 0
    0
    """
    return interval_decimals(d["ci"], d.get("median"), most)


def _decimals(d, digits):
    return paired_decimals(d) if digits is None else int(digits)


def paired_text(d, digits=None):
    """``"+0.40 [+0.31, +0.54]"``: a paired median with its interval, to ``digits`` decimals
    (``None``: :func:`paired_decimals`), the interval's ends rounded outward so it holds the computed one
    (:func:`~ddfilter_lite.claims.digits.outward_ends`).

    Examples
    --------
    >>> paired_text({"median": 0.4, "ci": (0.31, 0.54)}, digits=2), paired_text({"median": 0.4, "ci": (0.31, 0.54)})
    ('+0.40 [+0.31, +0.54]', '+0.4 [+0.3, +0.6]')
    >>> paired_text({"median": -0.008, "ci": (-0.0109, -0.0050)}), paired_text({"median": 13.6, "ci": (4.1, 22.4)})
    ('-0.008 [-0.011, -0.005]', '+14 [+4, +23]')
    """
    k = _decimals(d, digits)
    lo, hi = outward_ends(d["ci"], k, signed=True)
    return f"{rounded_text(d['median'], k, signed=True)} [{lo}, {hi}]"


def comparison_table(columns, first_header="part"):
    """A markdown table, one row per part, one column per ``{header: {part: paired result}}``.

    Examples
    --------
    >>> print(comparison_table({"Direct - X": {"E1": {"median": 1.0, "ci": (0.5, 1.5), "n": 9}}}))
    | part | Direct - X | paired replicas |
    | --- | --- | --- |
    | E1 | +1.0 [+0.5, +1.5] | 9 |
    <BLANKLINE>
    """
    headers = list(columns)
    parts = list(columns[headers[0]])
    rows = [(p, *(paired_text(columns[h][p]) for h in headers), columns[headers[0]][p]["n"]) for p in parts]
    return markdown_table(rows, [first_header, *headers, "paired replicas"])


def printed_side(ci, digits=2):
    """Where an interval lies against zero as :func:`paired_text` prints it with ``digits`` decimals (ends
    rounded outward): ``"above"``, ``"below"`` or ``"contains"``. An end that prints as zero counts as zero.

    Examples
    --------
    >>> printed_side((-0.004, -0.001)), printed_side((-0.02, -0.011)), printed_side((0.004, 0.3))
    ('contains', 'below', 'contains')
    >>> printed_side((-0.004, -0.001), digits=3), printed_side((0.31, 0.54))
    ('below', 'above')
    """
    return zero_side(tuple(float(t) for t in outward_ends(ci, int(digits))))


def paired_side(d, digits=None):
    """Where the interval of a paired result ``d`` lies against zero: ``"above"``, ``"below"`` or ``"contains"``.

    The interval as :func:`paired_text` prints it with ``digits`` decides (:func:`printed_side`). With
    ``digits=None`` (:func:`paired_decimals`) that is the side the computed interval lies on, as the
    ledger's rules decide (its low end above zero: ahead): the digits are chosen to show it.

    Examples
    --------
    >>> paired_side({"median": 13.6, "ci": (4.1, 22.4)}), paired_side({"median": -0.002, "ci": (-0.004, -0.001)}, digits=2)
    ('above', 'contains')
    """
    return printed_side(d["ci"], _decimals(d, digits))


SIDE_WORDS = {"above": "ahead of", "below": "behind", "contains": "not told apart from"}
"""The words of :func:`paired_side`'s answers: Direct is *ahead of*, *behind* or *not told apart from* a rival."""


def side_words(d, digits=None):
    """``"ahead of"``, ``"behind"`` or ``"not told apart from"`` for a paired result ``d`` (:func:`paired_side`),
    which is where :func:`paired_text` with the same ``digits`` prints its interval.

    Examples
    --------
    >>> side_words({"median": -0.001, "ci": (-0.003, -0.001)}, digits=2), side_words({"median": 2.9, "ci": (1.7, 4.0)})
    ('not told apart from', 'ahead of')
    >>> side_words({"median": -0.008, "ci": (-0.0109, -0.0050)})   # printed [-0.011, -0.005]
    'behind'
    """
    return SIDE_WORDS[paired_side(d, digits)]


def sides_by_study(paired, digits=None):
    """``{study: {"above": [parts], "below": [...], "contains": [...]}}`` of paired results keyed by ledger part
    names (``"univariate: E6"``; a part without ``": "`` is its own study), each part placed by :func:`paired_side`.

    Examples
    --------
    >>> s = sides_by_study({"univariate: E1": {"ci": (0.1, 0.2)}, "univariate: E2": {"ci": (-0.1, 0.2)},
    ...                     "univariate: E3": {"ci": (-0.004, -0.001)}, "multivariate": {"ci": (30.0, 40.0)}},
    ...                    digits=2)
    >>> s["univariate"]["above"], s["univariate"]["contains"], s["univariate"]["below"], s["multivariate"]["above"]
    (['E1'], ['E2', 'E3'], [], ['multivariate'])
    """
    out = {}
    for part, d in paired.items():
        study, _, name = part.partition(": ")
        out.setdefault(study, {"above": [], "below": [], "contains": []})[paired_side(d, digits)].append(name or study)
    return out


def answer_sentence(paired, study, rival, noun, band=SAME_TOL, digits=None):
    """One sentence: where Direct is ahead of ``rival`` (interval above zero), behind, or not told apart, in one
    study of :func:`sides_by_study`, with the largest and smallest median difference, and whether every interval
    lies inside the ``band`` of points the ledger reads as "the same". Sides are :func:`paired_side`'s: with
    ``digits=None`` the computed intervals decide, as the ledger's rules do, and each is printed to digits
    that show that side (:func:`paired_decimals`); with ``digits`` given, the intervals as printed to them.

    Examples
    --------
    >>> p = {"univariate: E1": {"median": 0.2, "ci": (0.1, 0.3)}, "univariate: E2": {"median": -0.1, "ci": (-0.2, 0.1)}}
    >>> answer_sentence(p, "univariate", "Standard QhatRhat", "experiment")
    'In the univariate study Direct is ahead of Standard QhatRhat in 1 of 2 experiments (E1), behind in none, not told apart in E2; the median differences run from -0.1 to +0.2 points, every interval inside the band of 1 point that the ledger reads as the same.'
    >>> answer_sentence({"multivariate": {"median": 42.7, "ci": (38.3, 45.5)}}, "multivariate", "X", "study")
    'In the multivariate study Direct is ahead of X: +43 [+38, +46] points (median difference and 95 % interval).'
    >>> answer_sentence({"sweep: N = 6000": {"median": -0.002, "ci": (-0.004, -0.001)}}, "sweep", "X", "size", digits=2)
    'In the sweep study Direct is not told apart from X: +0.00 [-0.01, +0.00] points (median difference and 95 % interval).'
    >>> answer_sentence({"sweep: N = 6000": {"median": -0.002, "ci": (-0.004, -0.001)}}, "sweep", "X", "size")
    'In the sweep study Direct is behind X: -0.002 [-0.004, -0.001] points (median difference and 95 % interval).'
    """
    sides = sides_by_study(paired, digits)[study]
    parts = [p for p in paired if p.partition(": ")[0] == study]
    n = len(parts)

    def words(names):
        return and_list(names) if names else "none"

    head = f"In the {study} study Direct is ahead of {rival}"
    if n == 1:
        d = paired[parts[0]]
        return (f"In the {study} study Direct is {side_words(d, digits)} {rival}: {paired_text(d, digits)} points "
                f"(median difference and 95 % interval).")
    inside = all(-band <= paired[p]["ci"][0] and paired[p]["ci"][1] <= band for p in parts)
    lo, hi = min(parts, key=lambda p: paired[p]["median"]), max(parts, key=lambda p: paired[p]["median"])
    tail = (f"; the median differences run from {rounded_text(paired[lo]['median'], _decimals(paired[lo], digits), True)}"
            f" to {rounded_text(paired[hi]['median'], _decimals(paired[hi], digits), True)} points"
            + (f", every interval inside the band of {band:g} point{'' if band == 1 else 's'} that the ledger reads "
               "as the same." if inside else "."))
    return (f"{head} in {len(sides['above'])} of {n} {noun}s ({words(sides['above'])}), behind in "
            f"{words(sides['below'])}, not told apart in {words(sides['contains'])}" + tail)
