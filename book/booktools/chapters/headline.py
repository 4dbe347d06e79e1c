"""Tables and sentences of the headline page: Direct against each rival, study by study."""

from __future__ import annotations

from booktools.report import and_list, interval_text, markdown_table, zero_side
from ddfilter_lite.claims import SAME_TOL

__all__ = ["paired_text", "comparison_table", "printed_side", "SIDE_WORDS", "side_words", "sides_by_study",
           "answer_sentence"]


def paired_text(d, digits=2):
    """``"+0.40 [+0.31, +0.54]"``: a paired median with its interval.

    Examples
    --------
    >>> paired_text({"median": 0.4, "ci": (0.31, 0.54)})
    '+0.40 [+0.31, +0.54]'
    """
    return f"{d['median']:+.{digits}f} {interval_text(d['ci'], digits)}"


def comparison_table(columns, first_header="part"):
    """A markdown table, one row per part, one column per ``{header: {part: paired result}}``.

    Examples
    --------
    >>> print(comparison_table({"Direct - X": {"E1": {"median": 1.0, "ci": (0.5, 1.5), "n": 9}}}))
    | part | Direct - X | paired replicas |
    | --- | --- | --- |
    | E1 | +1.00 [+0.50, +1.50] | 9 |
    <BLANKLINE>
    """
    headers = list(columns)
    parts = list(columns[headers[0]])
    rows = [(p, *(paired_text(columns[h][p]) for h in headers), columns[headers[0]][p]["n"]) for p in parts]
    return markdown_table(rows, [first_header, *headers, "paired replicas"])


def printed_side(ci, digits=2):
    """Where an interval lies against zero *as printed* with ``digits`` decimals: ``"above"``, ``"below"`` or
    ``"contains"``. An end that rounds to zero counts as zero, so an interval printed ``[-0.00, -0.00]`` is not
    called below zero.

    Examples
    --------
    >>> printed_side((-0.004, -0.001)), printed_side((-0.02, -0.006)), printed_side((0.004, 0.3))
    ('contains', 'below', 'contains')
    >>> printed_side((-0.004, -0.001), digits=3), printed_side((0.31, 0.54))
    ('below', 'above')
    """
    lo, hi = (round(float(v), int(digits)) for v in ci)
    return zero_side((lo + 0.0, hi + 0.0))


SIDE_WORDS = {"above": "ahead of", "below": "behind", "contains": "not told apart from"}
"""The words of :func:`printed_side`'s answers: Direct is *ahead of*, *behind* or *not told apart from* a rival."""


def side_words(d, digits=2):
    """``"ahead of"``, ``"behind"`` or ``"not told apart from"`` for a paired result ``d`` (its ``ci``) as printed
    with ``digits`` decimals (:func:`printed_side`).

    Examples
    --------
    >>> side_words({"median": -0.001, "ci": (-0.003, -0.001)}), side_words({"median": 2.9, "ci": (1.7, 4.0)})
    ('not told apart from', 'ahead of')
    """
    return SIDE_WORDS[printed_side(d["ci"], digits)]


def sides_by_study(paired, digits=2):
    """``{study: {"above": [parts], "below": [...], "contains": [...]}}`` of paired results keyed by ledger part
    names (``"univariate: E6"``; a part without ``": "`` is its own study), each part placed by its interval as
    printed with ``digits`` decimals (:func:`printed_side`).

    Examples
    --------
    >>> s = sides_by_study({"univariate: E1": {"ci": (0.1, 0.2)}, "univariate: E2": {"ci": (-0.1, 0.2)},
    ...                     "univariate: E3": {"ci": (-0.004, -0.001)}, "multivariate": {"ci": (30.0, 40.0)}})
    >>> s["univariate"]["above"], s["univariate"]["contains"], s["univariate"]["below"], s["multivariate"]["above"]
    (['E1'], ['E2', 'E3'], [], ['multivariate'])
    """
    out = {}
    for part, d in paired.items():
        study, _, name = part.partition(": ")
        side = printed_side(d["ci"], digits)
        out.setdefault(study, {"above": [], "below": [], "contains": []})[side].append(name or study)
    return out


def answer_sentence(paired, study, rival, noun, band=SAME_TOL, digits=2):
    """One sentence: where Direct is ahead of ``rival`` (interval above zero), behind, or not told apart, in one
    study of :func:`sides_by_study`, with the largest and smallest median difference, and whether every interval
    lies inside the ``band`` of points the ledger reads as "the same". Sides are decided on the intervals as
    printed with ``digits`` decimals: a difference that rounds to zero is never called ahead or behind.

    Examples
    --------
    >>> p = {"univariate: E1": {"median": 0.2, "ci": (0.1, 0.3)}, "univariate: E2": {"median": -0.1, "ci": (-0.2, 0.1)}}
    >>> answer_sentence(p, "univariate", "Standard QhatRhat", "experiment")
    'In the univariate study Direct is ahead of Standard QhatRhat in 1 of 2 experiments (E1), behind in none, not told apart in E2; the median differences run from -0.10 to +0.20 points, every interval inside the band of 1 point that the ledger reads as the same.'
    >>> answer_sentence({"multivariate": {"median": 42.7, "ci": (38.3, 45.5)}}, "multivariate", "X", "study")
    'In the multivariate study Direct is ahead of X: +42.70 [+38.30, +45.50] points (median difference and 95 % interval).'
    >>> answer_sentence({"sweep: N = 6000": {"median": -0.002, "ci": (-0.004, -0.001)}}, "sweep", "X", "size")
    'In the sweep study Direct is not told apart from X: -0.00 [-0.00, -0.00] points (median difference and 95 % interval).'
    """
    sides = sides_by_study(paired, digits)[study]
    parts = [p for p in paired if p.partition(": ")[0] == study]
    meds = [paired[p]["median"] for p in parts]
    n = len(parts)

    def words(names):
        return and_list(names) if names else "none"

    head = f"In the {study} study Direct is ahead of {rival}"
    if n == 1:
        d = paired[parts[0]]
        return (f"In the {study} study Direct is {side_words(d, digits)} {rival}: {paired_text(d, digits)} points "
                f"(median difference and 95 % interval).")
    inside = all(-band <= paired[p]["ci"][0] and paired[p]["ci"][1] <= band for p in parts)
    tail = (f"; the median differences run from {min(meds):+.{digits}f} to {max(meds):+.{digits}f} points"
            + (f", every interval inside the band of {band:g} point{'' if band == 1 else 's'} that the ledger reads "
               "as the same." if inside else "."))
    return (f"{head} in {len(sides['above'])} of {n} {noun}s ({words(sides['above'])}), behind in "
            f"{words(sides['below'])}, not told apart in {words(sides['contains'])}" + tail)
