"""The claims ledger: every quantitative or comparative claim of the thesis, judged by a rule.

A claim is data. ``data/claims.json`` holds one record per claim of Chapters 1-7 and of the
Conclusion: an id, the chapter, where the thesis makes it (section, equation, figure,
page), the claim in the book's own words, the kind of evidence that decides it, the id of
the rule that decides it (with any tolerance or thesis value the claim itself fixes), the
notebook that computes the evidence, and the settings the book chose that the verdict
depends on. :func:`load_claims` reads and validates the file.

A rule is a small pure function of numbers (the functions of :data:`RULES`). It returns a
:class:`Finding`: whether the rule holds, fails, holds for some parts only, or cannot be
decided from the numbers given, with the deciding numbers and a sentence. Tolerances are
named keyword arguments whose defaults are the module constants below (``SAME_TOL``,
``CENTRED_K``, ...), so a reader can see what "the same" or "centred" means.

:func:`judge` takes a claim id and the evidence numbers, applies the claim's rule and turns
the finding into a :class:`Verdict` of the fixed vocabulary :data:`VERDICTS`:

- *confirmed*: the rule holds and the evidence depends on no choice of the book;
- *confirmed under the book's settings*: it holds, with settings the thesis does not state
  (named in the verdict);
- *partly*: some parts hold and others do not (the verdict says which);
- *refuted*: the rule fails;
- *not testable here*: the claim cannot be computed (the record says why), or the numbers
  are too imprecise to decide (the verdict says so).

:func:`write_ledger` writes the judged claims as JSON records, and :func:`unjudged_claims`
lists the registered claims a run did not judge, so a build can fail on them. Nothing here
knows about notebooks or the book's tooling: numbers in, verdict out.
"""

from __future__ import annotations

import inspect
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ddfilter_lite import _checks, thesis_data
from ddfilter_lite.foundations.sampling import max_normal_bound

__all__ = [
    "CONFIRMED", "CONFIRMED_UNDER_SETTINGS", "PARTLY", "REFUTED", "NOT_TESTABLE", "VERDICTS",
    "CHAPTERS", "NOTEBOOKS", "COMPUTED_STATUS", "KINDS",
    "SAME_TOL", "CENTRED_K", "CLOSE_REL_TOL", "MATCH_ATOL", "RESIDUAL_ALPHA", "CHANCE_LEVEL", "WHITE_ALPHA",
    "FEW_POINTS", "PILE_UP_SHARE",
    "ClaimError", "Claim", "Finding", "Verdict", "RULES",
    "same", "beats", "beats_any", "close_to", "matches", "equals", "same_interval", "centred", "biased",
    "median_centred", "median_biased",
    "consistent_with", "max_z_within", "inside_bounds", "outside_at", "within", "beyond", "white", "not_white",
    "none_found", "less_than", "greater_than", "at_least", "at_most", "in_range", "a_few_points", "piles_up",
    "increasing", "decreasing", "least", "greatest",
    "claims_from_data", "load_claims", "judge", "not_testable", "ledger_records", "write_ledger",
    "unjudged_claims", "require_all_judged", "verdict_counts",
]

# -- the fixed verdict vocabulary --------------------------------------------------------------------------------------

CONFIRMED = "confirmed"
CONFIRMED_UNDER_SETTINGS = "confirmed under the book's settings"
PARTLY = "partly"
REFUTED = "refuted"
NOT_TESTABLE = "not testable here"
VERDICTS = (CONFIRMED, CONFIRMED_UNDER_SETTINGS, PARTLY, REFUTED, NOT_TESTABLE)

CHAPTERS = ("1", "2", "3", "4", "5", "6", "7", "Conclusion")
NOTEBOOKS = ("ch01_history", "ch02_intuition", "ch03_kalman", "ch04_lorenz", "ch05_standard", "ch06_direct",
             "ch07_univariate", "ch07_multivariate", "ch07_sweep", "errata",
             "beyond_estimate_b", "beyond_predicted", "beyond_partial_state")
COMPUTED_STATUS = ("yes", "partly", "no")
KINDS = ("claim", "question")
"""What a record is: a *claim* the thesis makes, or a *question* the thesis only raises (an open question, a future
development) that the book turns into a hypothesis of its own and judges."""

# -- named tolerances --------------------------------------------------------------------------------------------------

SAME_TOL = 1.0
"""Fit points: two solutions perform "the same" when the 95 % interval of their paired difference lies in +-1."""
CENTRED_K = 3.0
"""Standard errors: an estimator is "centred" on the truth when its mean is within 3 standard errors of it."""
CLOSE_REL_TOL = 0.10
"""Relative tolerance of "close to": within 10 % of the reference value."""
MATCH_ATOL = 1e-8
"""Absolute tolerance of "the same to rounding" for two computations of one quantity."""
RESIDUAL_ALPHA = 0.01
"""Level of the residual tests' bounds (99 % bounds, as in MATLAB's ``resid``): a white lag is outside with 1 %."""
CHANCE_LEVEL = 0.99
"""Violations are "by chance" while their count stays below the 99 % quantile of the count for white residuals."""
WHITE_ALPHA = 0.01
"""A portmanteau test rejects whiteness when its p-value is below 1 %."""
FEW_POINTS = (2.0, 6.0)
"""Fit points: "a few points" is a difference from 2 to 6 points."""
PILE_UP_SHARE = 0.2
"""Estimates "pile up" at a bound when at least a fifth of them sit on it."""


class ClaimError(ValueError):
    """A claim, a rule or the evidence for it is not what the ledger expects.

    Examples
    --------
    >>> try:
    ...     judge("no-such-claim", {})
    ... except ClaimError as exc:
    ...     print(type(exc).__name__, isinstance(exc, ValueError))
    ClaimError True
    """


# -- records -----------------------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Claim:
    """One claim of the thesis, as registered in ``data/claims.json``.

    Attributes
    ----------
    id, chapter : str
        Unique id (e.g. ``"7.1.7-qr-direct-same"``) and chapter (``"1"``-``"7"`` or ``"Conclusion"``).
    thesis_location : dict
        Where the thesis makes the claim: any of ``section``, ``equation``, ``figure``, ``table``, ``page``.
    claim : str
        The claim in the book's own words.
    evidence : str
        The kind of evidence that decides it.
    rule : str
        Id of the deciding rule (a key of :data:`RULES`, or ``"not_testable"``).
    rule_args : dict
        Arguments the claim fixes: tolerances and values quoted from the thesis.
    notebook : str
        The notebook that should compute the evidence (one of :data:`NOTEBOOKS`).
    computed : dict
        Whether that notebook computes the evidence now: ``status`` (yes, partly, no), ``where``, ``missing``.
    book_settings : tuple of str
        Choices of the book, not stated in the thesis, that the verdict depends on.
    reason : str or None
        Why the claim is not testable here (``rule == "not_testable"`` only).
    note : str or None
        Anything a reader of the verdict should know.
    kind : str
        ``"claim"`` (the thesis states it) or ``"question"`` (the thesis only raises it; the wording and the
        criterion are the book's), see :data:`KINDS`.

    Examples
    --------
    >>> c = load_claims()["2.1-average-of-two"]
    >>> c.chapter, c.rule, c.notebook
    ('2', 'equals', 'ch02_intuition')
    """

    id: str
    chapter: str
    thesis_location: dict
    claim: str
    evidence: str
    rule: str
    notebook: str
    computed: dict
    rule_args: dict = field(default_factory=dict)
    book_settings: tuple = ()
    reason: str | None = None
    note: str | None = None
    kind: str = "claim"

    @property
    def location(self):
        """The thesis location as one string, e.g. ``"Sec. 7.1.7, Fig. 7.7, p. 95"``."""
        loc = self.thesis_location
        parts = [f"Sec. {loc['section']}" if "section" in loc else None,
                 f"Eq. {loc['equation']}" if "equation" in loc else None,
                 f"Fig. {loc['figure']}" if "figure" in loc else None,
                 f"Table {loc['table']}" if "table" in loc else None,
                 f"p. {loc['page']}" if "page" in loc else None]
        return ", ".join(p for p in parts if p)


@dataclass(frozen=True)
class Finding:
    """What a rule found: ``status`` is ``"holds"``, ``"fails"``, ``"partial"`` or ``"undecided"``.

    ``numbers`` are the deciding numbers, ``sentence`` says what decided, and ``parts`` lists
    ``(name, status, sentence)`` for a rule applied part by part.

    Examples
    --------
    >>> f = less_than(3.0, 4.0)
    >>> f.status, f.sentence, f.numbers
    ('holds', '3 is less than 4', {'value': 3.0, 'reference': 4.0})
    """

    status: str
    numbers: dict
    sentence: str
    parts: tuple = ()


@dataclass(frozen=True)
class Verdict:
    """A judged claim: the verdict, the numbers that decided it and a sentence saying how.

    Examples
    --------
    >>> v = judge("2.1-average-of-two", {"value": (80 + 90) / 2})
    >>> v.claim_id, v.verdict, v.rule
    ('2.1-average-of-two', 'refuted', 'equals')
    """

    claim_id: str
    verdict: str
    sentence: str
    evidence: dict
    rule: str
    tolerances: dict = field(default_factory=dict)
    settings: tuple = ()
    parts: tuple = ()
    page: str | None = None
    anchor: str | None = None
    context: dict = field(default_factory=dict)


# -- helpers -----------------------------------------------------------------------------------------------------------

_STATUS = ("holds", "fails", "partial", "undecided")


def _plain(x):
    """``x`` with numpy scalars and arrays turned into JSON-ready Python values."""
    if isinstance(x, Mapping):
        return {str(k): _plain(v) for k, v in x.items()}
    if isinstance(x, np.ndarray):
        return [_plain(v) for v in x.tolist()]
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None if math.isnan(x) else ("inf" if x > 0 else "-inf")
    return x


def _number(x, name):
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ClaimError(f"{name} must be a number; got {x!r}") from None
    if math.isnan(v):
        raise ClaimError(f"{name} must not be NaN")
    return v


def _interval(ci, name, infinite=False):
    """``(low, high)`` as floats; with ``infinite``, an end may be infinite (failures decided it)."""
    try:
        lo, hi = (float(v) for v in ci)
    except (TypeError, ValueError):
        raise ClaimError(f"{name} must be a (low, high) pair of numbers; got {ci!r}") from None
    ok = (not (math.isnan(lo) or math.isnan(hi))) if infinite else (math.isfinite(lo) and math.isfinite(hi))
    if not ok or lo > hi:
        kind = "an interval (no NaN; an end may be infinite)" if infinite else "a finite interval"
        raise ClaimError(f"{name} must be {kind} with low <= high; got {ci!r}")
    return lo, hi


def _series(x, name, min_len=2):
    """``x`` flattened: at least ``min_len`` numbers, every one finite (checked by :mod:`ddfilter_lite._checks`,
    whose message is raised as a :class:`ClaimError`)."""
    try:
        return _checks.series(np.asarray(x, dtype=float).ravel(), name, min_rows=min_len)[:, 0]
    except ValueError as exc:
        raise ClaimError(str(exc)) from None


def _finite_values(x, name, min_len=2):
    """:func:`ddfilter_lite._checks.finite_values` (failed replicas, NaN, are dropped), raised as a ClaimError."""
    try:
        return _checks.finite_values(x, name, min_len)
    except ValueError as exc:
        raise ClaimError(str(exc)) from None


def _f(v):
    return f"{v:.4g}"


def _json_number(v):
    """``v`` for the evidence record: the float, or ``"inf"``/``"-inf"`` (strict JSON has no infinity)."""
    return v if math.isfinite(v) else ("inf" if v > 0 else "-inf")


def _percent(fraction):
    """``fraction`` as a percentage: one decimal from 0.1 % up, two significant digits below (never "0 %" for a
    tiny non-zero tolerance or difference)."""
    p = 100 * fraction
    return f"{p:.1f}".removesuffix(".0") if p == 0 or abs(p) >= 0.1 else f"{p:.2g}"


def _combine(parts):
    """Combine per-part findings: all hold, none holds, or which do."""
    status = [p[1] for p in parts]
    held = [p[0] for p in parts if p[1] == "holds"]
    failed = [p[0] for p in parts if p[1] in ("fails", "partial")]
    undecided = [p[0] for p in parts if p[1] == "undecided"]
    if not failed and not undecided:
        s, sentence = "holds", f"holds for every part ({', '.join(held)})"
    elif not held and not undecided and "partial" not in status:
        s, sentence = "fails", f"fails for every part ({', '.join(failed)})"
    elif held or "partial" in status:
        s = "partial"
        sentence = "holds for " + (", ".join(held) or "no part") + "; not for " + ", ".join(failed + undecided)
        if undecided:
            sentence += f" (undecided: {', '.join(undecided)})"
    elif failed:
        s, sentence = "fails", f"fails for {', '.join(failed)}; undecided for {', '.join(undecided)}"
    else:
        s, sentence = "undecided", f"undecided for every part ({', '.join(undecided)})"
    return s, sentence


def _by_part(arg_names):
    """Let a rule take mappings ``part -> value`` in ``arg_names``: it is then applied part by part."""

    def wrap(fn):
        sig = inspect.signature(fn)

        def rule(*args, **kwargs):
            bound = sig.bind(*args, **kwargs)
            bound.apply_defaults()
            keyed = [n for n in arg_names if isinstance(bound.arguments.get(n), Mapping)]
            if not keyed:
                return fn(**bound.arguments)
            keys = list(bound.arguments[keyed[0]])
            for n in keyed[1:]:
                if set(bound.arguments[n]) != set(keys):
                    raise ClaimError(f"{fn.__name__}: the parts of {n} ({sorted(bound.arguments[n])}) differ from "
                                     f"those of {keyed[0]} ({sorted(keys)})")
            if not keys:
                raise ClaimError(f"{fn.__name__}: {keyed[0]} has no parts")
            parts, numbers = [], {}
            for key in keys:
                call = {n: (v[key] if n in keyed else v) for n, v in bound.arguments.items()}
                found = fn(**call)
                parts.append((str(key), found.status, found.sentence))
                numbers[str(key)] = found.numbers
            status, sentence = _combine(parts)
            sentence += " (" + "; ".join(f"{name}: {text}" for name, _, text in parts) + ")"
            return Finding(status, numbers, sentence, tuple(parts))

        rule.__name__, rule.__qualname__, rule.__doc__ = fn.__name__, fn.__qualname__, fn.__doc__
        rule.__signature__ = sig
        rule.__wrapped__ = fn
        return rule

    return wrap


# -- the rules ---------------------------------------------------------------------------------------------------------

@_by_part(["diff_ci"])
def same(diff_ci, tol=SAME_TOL):
    """Two solutions perform the same: the 95 % interval of their paired difference lies inside ``+-tol``.

    Fails when the interval lies wholly outside the band, is undecided when it overlaps the band's edge.

    Examples
    --------
    >>> same((-0.4, 0.6)).status, same((1.5, 2.5)).status, same((0.5, 1.5)).status
    ('holds', 'fails', 'undecided')
    >>> same((-0.4, 0.6)).sentence
    'the interval [-0.4, 0.6] lies inside +-1'
    """
    lo, hi = _interval(diff_ci, "diff_ci", infinite=True)
    numbers = {"diff_ci": [_json_number(lo), _json_number(hi)], "tol": tol}
    if -tol <= lo and hi <= tol:
        return Finding("holds", numbers, f"the interval [{_f(lo)}, {_f(hi)}] lies inside +-{_f(tol)}")
    if hi < -tol or lo > tol:
        return Finding("fails", numbers, f"the interval [{_f(lo)}, {_f(hi)}] lies outside +-{_f(tol)}")
    return Finding("undecided", numbers,
                   f"the interval [{_f(lo)}, {_f(hi)}] crosses the edge of +-{_f(tol)}: more replicas would decide")


@_by_part(["diff_ci"])
def beats(diff_ci, tol=SAME_TOL):
    """The first solution beats the second: the 95 % interval of their paired difference (first minus second)
    lies above zero.

    Fails when it lies below zero, or straddles zero inside ``+-tol`` (the two are then the same); undecided
    when it straddles zero and reaches beyond ``+-tol``. An end may be infinite (a failed fit counted
    against its solution can decide it, see
    :func:`~ddfilter_lite.comparison.evidence_multivariate.paired_difference_counting_failures`).

    Examples
    --------
    >>> beats((0.2, 0.9)).status, beats((-0.3, 0.4)).status, beats((-3.0, 4.0)).status
    ('holds', 'fails', 'undecided')
    >>> beats({"E1": (0.2, 0.9), "E2": (-0.9, -0.2)}).status
    'partial'
    >>> beats((-float("inf"), 2.0)).status, beats((-float("inf"), -1.0)).status
    ('undecided', 'fails')
    """
    lo, hi = _interval(diff_ci, "diff_ci", infinite=True)
    numbers = {"diff_ci": [_json_number(lo), _json_number(hi)], "tol": tol}
    if lo > 0:
        return Finding("holds", numbers, f"the interval [{_f(lo)}, {_f(hi)}] lies above zero")
    if hi < 0:
        return Finding("fails", numbers, f"the interval [{_f(lo)}, {_f(hi)}] lies below zero: the other is better")
    if -tol <= lo and hi <= tol:
        return Finding("fails", numbers,
                       f"the interval [{_f(lo)}, {_f(hi)}] contains zero and lies inside +-{_f(tol)}: the same, not better")
    return Finding("undecided", numbers, f"the interval [{_f(lo)}, {_f(hi)}] contains zero and is too wide to decide")


def beats_any(diff_cis, tol=SAME_TOL):
    """In at least one of several settings (a mapping ``setting -> interval``) the first solution beats the second.

    Examples
    --------
    >>> f = beats_any({"E1": (-0.5, 0.5), "E2": (0.3, 1.2)})
    >>> f.status, f.sentence
    ('holds', 'beats in E2')
    """
    if not isinstance(diff_cis, Mapping) or not diff_cis:
        raise ClaimError(f"diff_cis must be a non-empty mapping setting -> (low, high); got {diff_cis!r}")
    found = beats(diff_cis, tol=tol)
    won = [name for name, status, _ in found.parts if status == "holds"]
    undecided = [name for name, status, _ in found.parts if status == "undecided"]
    if won:
        return Finding("holds", found.numbers, f"beats in {', '.join(won)}", found.parts)
    if undecided:
        return Finding("undecided", found.numbers, f"beats nowhere for sure; undecided in {', '.join(undecided)}",
                       found.parts)
    return Finding("fails", found.numbers, "beats in none of the settings", found.parts)


@_by_part(["value", "reference"])
def close_to(value, reference, rel_tol=CLOSE_REL_TOL):
    """``value`` is within ``rel_tol`` (relative) of the non-zero ``reference``.

    Examples
    --------
    >>> close_to(10.5, 10.0).status, close_to(12.0, 10.0).status
    ('holds', 'fails')
    >>> close_to(10.5, 10.0).sentence
    '10.5 is 5 % from 10, within 10 %'
    """
    v, r = _number(value, "value"), _number(reference, "reference")
    if r == 0:
        raise ClaimError("close_to needs a non-zero reference; use within() for a value near zero")
    rel = abs(v - r) / abs(r)
    numbers = {"value": v, "reference": r, "relative_difference": rel, "rel_tol": rel_tol}
    verb = "within" if rel <= rel_tol else "not within"
    return Finding("holds" if rel <= rel_tol else "fails", numbers,
                   f"{_f(v)} is {_percent(rel)} % from {_f(r)}, {verb} {_percent(rel_tol)} %")


@_by_part(["max_abs_diff"])
def matches(max_abs_diff, atol=MATCH_ATOL):
    """Two computations of one quantity agree: their largest absolute difference is at most ``atol``.

    Examples
    --------
    >>> matches(1e-12).status, matches(1e-3).status
    ('holds', 'fails')
    """
    d = _number(max_abs_diff, "max_abs_diff")
    if d < 0:
        raise ClaimError(f"max_abs_diff must be non-negative; got {d}")
    ok = d <= atol
    return Finding("holds" if ok else "fails", {"max_abs_diff": d, "atol": atol},
                   f"largest difference {d:.2e} {'<=' if ok else '>'} {atol:.0e}")


@_by_part(["value", "reference"])
def equals(value, reference):
    """``value`` equals ``reference`` exactly (counts, sizes, years; floats to 1e-12 relative).

    Examples
    --------
    >>> equals(3, 3.0).status, equals("a", "b").status
    ('holds', 'fails')
    """
    if isinstance(value, str) or isinstance(reference, str):
        ok = value == reference
    else:
        v, r = _number(value, "value"), _number(reference, "reference")
        ok = math.isclose(v, r, rel_tol=1e-12, abs_tol=1e-12)
    return Finding("holds" if ok else "fails", {"value": _plain(value), "reference": _plain(reference)},
                   f"{value} {'equals' if ok else 'is not'} {reference}")


@_by_part(["interval", "reference"])
def same_interval(interval, reference, atol=MATCH_ATOL):
    """An interval ``(low, high)`` has the ends of ``reference`` to within ``atol``.

    Examples
    --------
    >>> same_interval((81.0, 81.0), (81.0, 81.0 + 1e-12)).status
    'holds'
    """
    lo, hi = _interval(interval, "interval")
    rlo, rhi = _interval(reference, "reference")
    ok = abs(lo - rlo) <= atol and abs(hi - rhi) <= atol
    return Finding("holds" if ok else "fails", {"interval": [lo, hi], "reference": [rlo, rhi], "atol": atol},
                   f"[{_f(lo)}, {_f(hi)}] {'is' if ok else 'is not'} [{_f(rlo)}, {_f(rhi)}]")


def _mean_z(estimates, truth):
    x = _finite_values(estimates, "estimates")
    t = _number(truth, "truth")
    mean, se = float(x.mean()), float(x.std(ddof=1) / np.sqrt(x.size))
    z = (mean - t) / se if se > 0 else (0.0 if mean == t else math.inf)
    return {"mean": mean, "se": se, "n": int(x.size), "truth": t, "z": z}


@_by_part(["estimates", "truth"])
def centred(estimates, truth, k=CENTRED_K):
    """Estimates are centred on the truth: their mean is within ``k`` standard errors of it.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).normal(1.0, 0.1, size=400)
    >>> centred(x, 1.0).status, centred(x, 1.1).status
    ('holds', 'fails')
    """
    n = _mean_z(estimates, truth)
    n["k"] = k
    ok = abs(n["z"]) <= k
    return Finding("holds" if ok else "fails", n,
                   f"mean {_f(n['mean'])} against {_f(n['truth'])}: {n['z']:+.1f} standard errors "
                   f"({'within' if ok else 'beyond'} {k:g}, n = {n['n']})")


@_by_part(["estimates", "truth"])
def biased(estimates, truth, k=CENTRED_K):
    """Estimates are biased: their mean is more than ``k`` standard errors from the truth.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).normal(1.0, 0.1, size=400)
    >>> biased(x, 1.1).status, biased(x, 1.0).status
    ('holds', 'fails')
    """
    n = _mean_z(estimates, truth)
    n["k"] = k
    ok = abs(n["z"]) > k
    return Finding("holds" if ok else "fails", n,
                   f"mean {_f(n['mean'])} against {_f(n['truth'])}: {n['z']:+.1f} standard errors "
                   f"({'beyond' if ok else 'within'} {k:g}, n = {n['n']})")


def _median_ci(estimates, truth, level):
    from scipy import stats

    x = np.sort(_finite_values(estimates, "estimates", min_len=6))
    t = _number(truth, "truth")
    n = x.size
    k = int(stats.binom.ppf((1 - level) / 2, n, 0.5))
    lo, hi = float(x[max(k - 1, 0)]), float(x[min(n - k, n - 1)])
    return {"median": float(np.median(x)), "median_ci": [lo, hi], "n": int(n), "truth": t, "level": level}, lo <= t <= hi


@_by_part(["estimates", "truth"])
def median_centred(estimates, truth, level=0.95):
    """Heavy-tailed estimates are centred on the truth in the median sense: the truth lies inside the
    distribution-free ``level`` interval of their median (order statistics of the sign test).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).standard_cauchy(size=400)
    >>> median_centred(x, 0.0).status, median_centred(x, 1.0).status
    ('holds', 'fails')
    """
    n, inside = _median_ci(estimates, truth, level)
    lo, hi = n["median_ci"]
    return Finding("holds" if inside else "fails", n,
                   f"median {_f(n['median'])}, {100 * level:g} % interval [{_f(lo)}, {_f(hi)}] "
                   f"{'contains' if inside else 'excludes'} the truth {_f(n['truth'])} (n = {n['n']})")


@_by_part(["estimates", "truth"])
def median_biased(estimates, truth, level=0.95):
    """Heavy-tailed estimates miss the truth in the median sense: the truth lies outside the distribution-free
    ``level`` interval of their median.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.random.default_rng(0).standard_cauchy(size=400)
    >>> median_biased(x, 1.0).status, median_biased(x, 0.0).status
    ('holds', 'fails')
    """
    n, inside = _median_ci(estimates, truth, level)
    lo, hi = n["median_ci"]
    return Finding("fails" if inside else "holds", n,
                   f"median {_f(n['median'])}, {100 * level:g} % interval [{_f(lo)}, {_f(hi)}] "
                   f"{'contains' if inside else 'excludes'} the truth {_f(n['truth'])} (n = {n['n']})")


@_by_part(["estimate", "se", "reference"])
def consistent_with(estimate, se, reference, k=CENTRED_K):
    """One estimate with standard error ``se`` is within ``k`` standard errors of ``reference``.

    Examples
    --------
    >>> consistent_with(1.02, 0.01, 1.0).status, consistent_with(1.05, 0.01, 1.0).status
    ('holds', 'fails')
    """
    e, s, r = _number(estimate, "estimate"), _number(se, "se"), _number(reference, "reference")
    if s <= 0:
        raise ClaimError(f"se must be positive; got {s}")
    z = (e - r) / s
    ok = abs(z) <= k
    return Finding("holds" if ok else "fails", {"estimate": e, "se": s, "reference": r, "z": z, "k": k},
                   f"{_f(e)} +- {_f(s)} is {z:+.1f} standard errors from {_f(r)}")


@_by_part(["max_abs_z", "n_entries"])
def max_z_within(max_abs_z, n_entries, level=CHANCE_LEVEL):
    """The largest of ``n_entries`` standardized errors stays below the ``level`` bound for that many normals.

    Examples
    --------
    The 99 % bound for the largest of 100 standard normals is about 3.9:

    >>> max_z_within(3.5, 100).status, max_z_within(4.5, 100).status
    ('holds', 'fails')
    >>> max_z_within(3.5, 100).sentence
    'largest |z| 3.50 <= 3.89, the 99 % bound for 100 normals'
    """
    z = _number(max_abs_z, "max_abs_z")
    n = int(_number(n_entries, "n_entries"))
    bound = max_normal_bound(n, level)
    ok = abs(z) <= bound
    return Finding("holds" if ok else "fails", {"max_abs_z": z, "n_entries": n, "bound": bound, "level": level},
                   f"largest |z| {z:.2f} {'<=' if ok else '>'} {bound:.2f}, the {100 * level:g} % bound for {n} normals")


@_by_part(["n_outside", "n_lags"])
def inside_bounds(n_outside, n_lags, alpha=RESIDUAL_ALPHA, level=CHANCE_LEVEL):
    """A residual correlation stays inside its bounds: no more lags outside than chance allows.

    With ``n_lags`` tested lags and bounds of level ``1 - alpha``, the count of lags outside is allowed up to the
    ``level`` quantile of Binomial(``n_lags``, ``alpha``).

    Examples
    --------
    Of 25 lags tested at 99 % bounds, chance allows a few outside, not ten:

    >>> inside_bounds(1, 25).status, inside_bounds(10, 25).status
    ('holds', 'fails')
    """
    from scipy import stats

    out, n = int(_number(n_outside, "n_outside")), int(_number(n_lags, "n_lags"))
    if n < 1 or not 0 <= out <= n:
        raise ClaimError(f"need 0 <= n_outside <= n_lags and n_lags >= 1; got {out} of {n}")
    allowed = int(stats.binom.ppf(level, n, alpha))
    ok = out <= allowed
    return Finding("holds" if ok else "fails", {"n_outside": out, "n_lags": n, "allowed": allowed, "alpha": alpha},
                   f"{out} of {n} lags outside the bounds; chance allows {allowed}")


@_by_part(["lags_outside", "expected"])
def outside_at(lags_outside, expected):
    """The lags outside the bounds are exactly the ``expected`` ones.

    Partial when the expected lags are among those outside with others besides, or only some of them are outside.

    Examples
    --------
    >>> outside_at([1], [1]).status, outside_at([1, 5], [1]).status, outside_at([3], [1]).status
    ('holds', 'partial', 'fails')
    """
    got = sorted({int(v) for v in lags_outside})
    want = sorted({int(v) for v in expected})
    numbers = {"lags_outside": got, "expected": want}
    if got == want:
        return Finding("holds", numbers, f"outside exactly at {want or 'no lag'}")
    common = sorted(set(got) & set(want))
    if common:
        return Finding("partial", numbers,
                       f"outside at {got}, expected {want}: {common} as expected, "
                       f"extra {sorted(set(got) - set(want)) or 'none'}, missing {sorted(set(want) - set(got)) or 'none'}")
    return Finding("fails", numbers, f"outside at {got or 'no lag'}, expected {want or 'no lag'}")


@_by_part(["value", "bound"])
def within(value, bound):
    """``|value| <= bound`` (a correlation inside its confidence bound, a value near zero).

    Examples
    --------
    >>> within(-0.03, 0.05).status, within(0.08, 0.05).status
    ('holds', 'fails')
    """
    v, b = _number(value, "value"), _number(bound, "bound")
    ok = abs(v) <= b
    return Finding("holds" if ok else "fails", {"value": v, "bound": b},
                   f"|{_f(v)}| {'<=' if ok else '>'} {_f(b)}")


@_by_part(["value", "bound"])
def beyond(value, bound):
    """``|value| > bound`` (a correlation outside its confidence bound).

    Examples
    --------
    >>> beyond(0.08, 0.05).status, beyond(-0.03, 0.05).status
    ('holds', 'fails')
    """
    v, b = _number(value, "value"), _number(bound, "bound")
    ok = abs(v) > b
    return Finding("holds" if ok else "fails", {"value": v, "bound": b},
                   f"|{_f(v)}| {'>' if ok else '<='} {_f(b)}")


@_by_part(["p_value"])
def white(p_value, alpha=WHITE_ALPHA):
    """A sequence passes a whiteness (portmanteau) test: its p-value is at least ``alpha``.

    Examples
    --------
    >>> white(0.4).status, white(0.001).status
    ('holds', 'fails')
    """
    p = _number(p_value, "p_value")
    ok = p >= alpha
    return Finding("holds" if ok else "fails", {"p_value": p, "alpha": alpha},
                   f"portmanteau p-value {p:.3g} {'>=' if ok else '<'} {alpha:g}")


@_by_part(["p_value"])
def not_white(p_value, alpha=WHITE_ALPHA):
    """A sequence fails a whiteness (portmanteau) test: its p-value is below ``alpha``.

    Examples
    --------
    >>> not_white(0.001).status, not_white(0.4).status
    ('holds', 'fails')
    """
    p = _number(p_value, "p_value")
    ok = p < alpha
    return Finding("holds" if ok else "fails", {"p_value": p, "alpha": alpha},
                   f"portmanteau p-value {p:.3g} {'<' if ok else '>='} {alpha:g}")


@_by_part(["count"])
def none_found(count):
    """A check finds nothing: ``count == 0`` (disagreements, violations).

    Examples
    --------
    >>> none_found(0).status, none_found(2).sentence
    ('holds', '2 found')
    """
    c = int(_number(count, "count"))
    return Finding("holds" if c == 0 else "fails", {"count": c}, f"{c} found")


def _compare(value, reference, op, word):
    v, r = _number(value, "value"), _number(reference, "reference")
    ok = op(v, r)
    return Finding("holds" if ok else "fails", {"value": v, "reference": r},
                   f"{_f(v)} {'is' if ok else 'is not'} {word} {_f(r)}")


@_by_part(["value", "reference"])
def less_than(value, reference):
    """``value < reference``.

    Examples
    --------
    >>> less_than(1.0, 2.0).status, less_than(2.0, 2.0).status
    ('holds', 'fails')
    """
    return _compare(value, reference, lambda a, b: a < b, "less than")


@_by_part(["value", "reference"])
def greater_than(value, reference):
    """``value > reference``.

    Examples
    --------
    >>> greater_than(3.0, 2.0).status, greater_than(2.0, 2.0).status
    ('holds', 'fails')
    """
    return _compare(value, reference, lambda a, b: a > b, "greater than")


@_by_part(["value", "reference"])
def at_least(value, reference):
    """``value >= reference``.

    Examples
    --------
    >>> at_least(2.0, 2.0).status, at_least(1.0, 2.0).status
    ('holds', 'fails')
    """
    return _compare(value, reference, lambda a, b: a >= b, "at least")


@_by_part(["value", "reference"])
def at_most(value, reference):
    """``value <= reference``.

    Examples
    --------
    >>> at_most(2.0, 2.0).status, at_most(3.0, 2.0).status
    ('holds', 'fails')
    """
    return _compare(value, reference, lambda a, b: a <= b, "at most")


@_by_part(["value"])
def in_range(value, low, high):
    """``low <= value < high``.

    Examples
    --------
    >>> in_range(2.0, 2.0, 3.0).status, in_range(3.0, 2.0, 3.0).status
    ('holds', 'fails')
    """
    v, lo, hi = _number(value, "value"), _number(low, "low"), _number(high, "high")
    if lo >= hi:
        raise ClaimError(f"in_range needs low < high; got {lo}, {hi}")
    ok = lo <= v < hi
    return Finding("holds" if ok else "fails", {"value": v, "low": lo, "high": hi},
                   f"{_f(v)} {'is' if ok else 'is not'} in [{_f(lo)}, {_f(hi)})")


@_by_part(["value"])
def a_few_points(value, low=FEW_POINTS[0], high=FEW_POINTS[1]):
    """A difference of fit is "a few points": ``low <= value < high`` (defaults :data:`FEW_POINTS`).

    Examples
    --------
    >>> a_few_points(3.5).status, a_few_points(0.5).status
    ('holds', 'fails')
    >>> a_few_points(3.5).sentence
    '3.5 is in [2, 6) fit points'
    """
    found = in_range(value, low, high)
    return Finding(found.status, found.numbers, found.sentence + " fit points")


@_by_part(["share"])
def piles_up(share, threshold=PILE_UP_SHARE):
    """Estimates pile up on a bound: the ``share`` of them sitting on it is at least ``threshold``.

    Examples
    --------
    >>> piles_up(0.35).status, piles_up(0.05).sentence
    ('holds', '5 % on the bound (less than 20 %)')
    """
    s = _number(share, "share")
    if not 0 <= s <= 1:
        raise ClaimError(f"share must be a fraction in [0, 1]; got {s}")
    ok = s >= threshold
    return Finding("holds" if ok else "fails", {"share": s, "threshold": threshold},
                   f"{100 * s:.0f} % on the bound ({'at least' if ok else 'less than'} {100 * threshold:.0f} %)")


def _monotone(series, sign, word):
    x = _series(series, "series")
    steps = np.diff(x) * sign
    numbers = {"series": x.tolist()}
    if np.all(steps > 0):
        return Finding("holds", numbers, f"{word} at every step: {', '.join(_f(v) for v in x)}")
    if (x[-1] - x[0]) * sign > 0:
        bad = [int(i) + 1 for i in np.flatnonzero(steps <= 0)]
        return Finding("partial", numbers,
                       f"{word} from first to last but not at step(s) {bad}: {', '.join(_f(v) for v in x)}")
    return Finding("fails", numbers, f"not {word}: {', '.join(_f(v) for v in x)}")


@_by_part(["series"])
def increasing(series):
    """A series increases at every step (partial when it only rises from first to last).

    Examples
    --------
    >>> increasing([1, 2, 3]).status, increasing([1, 3, 2, 4]).status, increasing([3, 2, 1]).status
    ('holds', 'partial', 'fails')
    """
    return _monotone(series, 1, "increasing")


@_by_part(["series"])
def decreasing(series):
    """A series decreases at every step (partial when it only falls from first to last).

    Examples
    --------
    >>> decreasing([3, 2, 1]).status, decreasing([1, 2, 3]).status
    ('holds', 'fails')
    """
    return _monotone(series, -1, "decreasing")


def _extreme(values, name, pick, word):
    if not isinstance(values, Mapping) or len(values) < 2:
        raise ClaimError(f"values must map at least two names to numbers; got {values!r}")
    if name not in values:
        raise ClaimError(f"{name!r} is not among the values {sorted(values)}")
    vals = {str(k): _number(v, f"values[{k!r}]") for k, v in values.items()}
    others = [v for k, v in vals.items() if k != name]
    ok = pick(vals[name], others)
    return Finding("holds" if ok else "fails", {"values": vals, "name": name},
                   f"{name} {_f(vals[name])} {'is' if ok else 'is not'} the {word} of "
                   + ", ".join(f"{k} {_f(v)}" for k, v in vals.items()))


def least(values, name):
    """``values[name]`` is strictly the smallest of ``values`` (a mapping name -> number).

    Examples
    --------
    >>> f = least({"Baseline": 1.0, "Direct": 2.0, "Standard QR": 1.5}, "Baseline")
    >>> f.status, f.sentence
    ('holds', 'Baseline 1 is the smallest of Baseline 1, Direct 2, Standard QR 1.5')
    """
    return _extreme(values, name, lambda v, o: all(v < x for x in o), "smallest")


def greatest(values, name):
    """``values[name]`` is strictly the largest of ``values`` (a mapping name -> number).

    Examples
    --------
    >>> greatest({"Baseline": 80.0, "Direct": 78.0}, "Baseline").status
    'holds'
    """
    return _extreme(values, name, lambda v, o: all(v > x for x in o), "largest")


RULES = {f.__name__: f for f in (
    same, beats, beats_any, close_to, matches, equals, same_interval, centred, biased, median_centred,
    median_biased, consistent_with,
    max_z_within, inside_bounds, outside_at, within, beyond, white, not_white, none_found, less_than,
    greater_than, at_least, at_most, in_range, a_few_points, piles_up, increasing, decreasing, least, greatest)}
"""The rules, by id. ``"not_testable"`` is a rule id too: it needs no evidence (see :func:`not_testable`)."""


def _parameters(rule_id):
    sig = inspect.signature(RULES[rule_id])
    required = [n for n, p in sig.parameters.items() if p.default is inspect.Parameter.empty]
    optional = {n: p.default for n, p in sig.parameters.items() if p.default is not inspect.Parameter.empty}
    return required, optional


# -- the registry ------------------------------------------------------------------------------------------------------

_REQUIRED = ("id", "chapter", "thesis_location", "claim", "evidence", "rule", "notebook", "computed")
_OPTIONAL = ("rule_args", "book_settings", "reason", "note", "kind")
_LOCATION_KEYS = ("section", "equation", "figure", "table", "page")


def _problems(record, i):
    where = f"claim {record.get('id', f'#{i}')!r}" if isinstance(record, Mapping) else f"claim #{i}"
    if not isinstance(record, Mapping):
        return [f"{where} is not an object"]
    out = [f"{where} lacks the field {k!r}" for k in _REQUIRED if k not in record]
    out += [f"{where} has the unknown field {k!r}" for k in record if k not in _REQUIRED + _OPTIONAL]
    if out:
        return out
    for k in ("id", "claim", "evidence", "rule", "notebook"):
        if not isinstance(record[k], str) or not record[k].strip():
            out.append(f"{where}: {k} must be a non-empty string")
    if record.get("kind", "claim") not in KINDS:
        out.append(f"{where}: kind {record.get('kind')!r} is not one of {list(KINDS)}")
    if record["chapter"] not in CHAPTERS:
        out.append(f"{where}: chapter {record['chapter']!r} is not one of {list(CHAPTERS)}")
    if record["notebook"] not in NOTEBOOKS:
        out.append(f"{where}: notebook {record['notebook']!r} is not one of {list(NOTEBOOKS)}")
    loc = record["thesis_location"]
    if not isinstance(loc, Mapping) or not loc or any(k not in _LOCATION_KEYS for k in loc):
        out.append(f"{where}: thesis_location must be an object with some of {list(_LOCATION_KEYS)}")
    comp = record["computed"]
    if not isinstance(comp, Mapping) or comp.get("status") not in COMPUTED_STATUS:
        out.append(f"{where}: computed must be an object whose status is one of {list(COMPUTED_STATUS)}")
    elif comp["status"] != "yes" and not comp.get("missing"):
        out.append(f"{where}: computed.status is {comp['status']!r}, so computed.missing must say what would compute it")
    elif comp["status"] != "no" and not comp.get("where"):
        out.append(f"{where}: computed.status is {comp['status']!r}, so computed.where must name the cell or variable")
    rule, args = record["rule"], record.get("rule_args", {})
    if not isinstance(args, Mapping):
        out.append(f"{where}: rule_args must be an object")
        args = {}
    if not isinstance(record.get("book_settings", []), list) or not all(
            isinstance(s, str) and s for s in record.get("book_settings", [])):
        out.append(f"{where}: book_settings must be a list of non-empty strings")
    if rule == "not_testable":
        if not record.get("reason"):
            out.append(f"{where}: a not_testable claim must give its reason")
        if args:
            out.append(f"{where}: a not_testable claim takes no rule_args")
    elif rule not in RULES:
        out.append(f"{where}: unknown rule {rule!r}; known: {sorted(RULES)} and 'not_testable'")
    else:
        required, optional = _parameters(rule)
        bad = [k for k in args if k not in required and k not in optional]
        if bad:
            out.append(f"{where}: rule {rule!r} has no parameter(s) {bad}; it takes {required + list(optional)}")
        if record.get("reason"):
            out.append(f"{where}: only a not_testable claim has a reason (put remarks in note)")
    return out


def claims_from_data(data):
    """Validate the contents of a claims file and build the :class:`Claim` records, by id.

    Raises
    ------
    ClaimError
        Listing every problem: missing or unknown fields, duplicate ids, unknown chapters, rules or notebooks,
        rule arguments the rule does not take.

    Examples
    --------
    >>> record = {"id": "2.1-demo", "chapter": "2", "thesis_location": {"section": "2.1"},
    ...           "claim": "The mean of two readings is below 90 kg.", "evidence": "the mean",
    ...           "rule": "less_than", "rule_args": {"reference": 90}, "notebook": "ch02_intuition",
    ...           "computed": {"status": "yes", "where": "the scales section"}}
    >>> claims = claims_from_data({"claims": [record]})
    >>> list(claims), claims["2.1-demo"].location
    (['2.1-demo'], 'Sec. 2.1')
    >>> judge("2.1-demo", {"value": 85.0}, claims=claims).verdict
    'confirmed'
    >>> try:
    ...     claims_from_data({"claims": [dict(record, rule="no_such_rule")]})
    ... except ClaimError as exc:
    ...     print("rejected")
    rejected
    """
    if not isinstance(data, Mapping) or not isinstance(data.get("claims"), list):
        raise ClaimError("a claims file must be an object with a list 'claims'")
    problems, seen = [], set()
    for i, record in enumerate(data["claims"]):
        problems += _problems(record, i)
        cid = record.get("id") if isinstance(record, Mapping) else None
        if cid in seen:
            problems.append(f"claim id {cid!r} is used twice")
        seen.add(cid)
    if problems:
        raise ClaimError("invalid claims:\n  " + "\n  ".join(problems))
    out = {}
    for r in data["claims"]:
        out[r["id"]] = Claim(id=r["id"], chapter=r["chapter"], thesis_location=dict(r["thesis_location"]),
                             claim=r["claim"], evidence=r["evidence"], rule=r["rule"], notebook=r["notebook"],
                             computed=dict(r["computed"]), rule_args=dict(r.get("rule_args", {})),
                             book_settings=tuple(r.get("book_settings", ())), reason=r.get("reason"),
                             note=r.get("note"), kind=r.get("kind", "claim"))
    return out


def load_claims(name="claims"):
    """The registered claims of ``data/<name>.json``, validated, as a dict id -> :class:`Claim`.

    Examples
    --------
    >>> claims = load_claims()
    >>> all(isinstance(c, Claim) for c in claims.values()), "2.1-average-of-two" in claims
    (True, True)
    """
    return claims_from_data(thesis_data.load(name))


# -- judging -----------------------------------------------------------------------------------------------------------

def _claim(claim_id, claims):
    claims = load_claims() if claims is None else claims
    if isinstance(claim_id, Claim):
        return claim_id
    if claim_id not in claims:
        close = [c for c in claims if c.split("-")[0] == str(claim_id).split("-")[0]]
        raise ClaimError(f"no registered claim {claim_id!r}" + (f"; claims of that section: {close}" if close else ""))
    return claims[claim_id]


def not_testable(claim_id, reason=None, *, claims=None, page=None, anchor=None):
    """The verdict *not testable here* for a claim, with the record's reason (or ``reason``).

    Examples
    --------
    >>> c = next(c for c in load_claims().values() if c.rule == "not_testable")
    >>> not_testable(c.id).verdict
    'not testable here'
    """
    c = _claim(claim_id, claims)
    why = reason or c.reason
    if not why:
        raise ClaimError(f"claim {c.id!r}: say why it is not testable here (reason)")
    return Verdict(c.id, NOT_TESTABLE, f"Not testable here: {why}", {}, c.rule, page=page or c.notebook,
                   anchor=anchor)


def judge(claim_id, evidence=None, *, claims=None, settings=(), context=None, page=None, anchor=None):
    """Judge a registered claim on the evidence numbers.

    Parameters
    ----------
    claim_id : str or Claim
        The claim's id in ``data/claims.json``.
    evidence : dict
        The rule's arguments that the claim's ``rule_args`` do not fix, by name (e.g. ``{"diff_ci": (lo, hi)}``).
        A value may be a mapping ``part -> value`` to judge the claim part by part.
    claims : dict, optional
        The registry (default: :func:`load_claims`).
    settings : sequence of str
        Settings of this run the verdict depends on, added to the claim's ``book_settings``.
    context : dict, optional
        Numbers recorded with the verdict that do not decide it (replica counts, failures).
    page, anchor : str, optional
        Where the evidence is computed (default page: the claim's notebook) and the cell or figure label.

    Returns
    -------
    Verdict

    Raises
    ------
    ClaimError
        For an unknown claim, a missing or unexpected piece of evidence (naming what the rule expects), evidence
        for a not-testable claim, or a rule that cannot use the numbers.

    Examples
    --------
    The average of the two scales of Section 2.1, which the thesis prints as 75 kg:

    >>> judge("2.1-average-of-two", {"value": (80 + 90) / 2}).verdict
    'refuted'

    A paired comparison of Chapter 7, part by part (one interval per rival solution):

    >>> v = judge("7.1.7-baseline-best", {"diff_ci": {"vs QR": (0.1, 0.3), "vs Direct": (0.2, 0.5)}})
    >>> v.verdict
    "confirmed under the book's settings"
    """
    c = _claim(claim_id, claims)
    evidence = dict(evidence or {})
    if c.rule == "not_testable":
        if evidence:
            raise ClaimError(f"claim {c.id!r} is registered as not testable ({c.reason}); it takes no evidence, "
                             f"got {sorted(evidence)}")
        return not_testable(c, claims=claims, page=page, anchor=anchor)
    if c.rule not in RULES:
        raise ClaimError(f"claim {c.id!r} names the unknown rule {c.rule!r}; known: {sorted(RULES)}")
    required, optional = _parameters(c.rule)
    fixed = set(c.rule_args)
    needed = [n for n in required if n not in fixed]
    missing = [n for n in needed if n not in evidence]
    if missing:
        raise ClaimError(f"claim {c.id!r} (rule {c.rule!r}) needs evidence {missing}; expected exactly {needed}, "
                         f"got {sorted(evidence)}")
    clash = sorted(fixed & set(evidence))
    if clash:
        raise ClaimError(f"claim {c.id!r}: {clash} are fixed by the claim's rule_args and cannot come as evidence")
    extra = sorted(set(evidence) - set(needed))
    if extra:
        raise ClaimError(f"claim {c.id!r} (rule {c.rule!r}) does not use evidence {extra}; expected exactly {needed}"
                         " (numbers that do not decide go in context)")
    found = RULES[c.rule](**{**c.rule_args, **evidence})
    if found.status not in _STATUS:
        raise ClaimError(f"rule {c.rule!r} returned the unknown status {found.status!r}")
    tolerances = {n: c.rule_args.get(n, d) for n, d in optional.items()}
    all_settings = tuple(dict.fromkeys([*c.book_settings, *settings]))
    if found.status == "holds":
        verdict = CONFIRMED_UNDER_SETTINGS if all_settings else CONFIRMED
        lead = "Confirmed under the book's settings" if all_settings else "Confirmed"
        sentence = f"{lead}: {found.sentence}."
    elif found.status == "partial":
        verdict, sentence = PARTLY, f"Partly: {found.sentence}."
    elif found.status == "fails":
        verdict, sentence = REFUTED, f"Refuted: {found.sentence}."
    else:
        verdict, sentence = NOT_TESTABLE, f"Not testable here at this precision: {found.sentence}."
    if all_settings and verdict != NOT_TESTABLE:
        sentence += f" The book's settings: {'; '.join(all_settings)}."
    return Verdict(c.id, verdict, sentence, _plain({**found.numbers}), c.rule, _plain(tolerances), all_settings,
                   tuple((n, s, t) for n, s, t in found.parts), page or c.notebook, anchor, _plain(context or {}))


# -- the ledger --------------------------------------------------------------------------------------------------------

def ledger_records(verdicts, claims=None):
    """The judged ledger as JSON-ready records, in the registry's order.

    Each record has ``id``, ``chapter``, ``kind``, ``thesis_location`` (a string), ``claim``, ``verdict``, ``sentence``,
    ``evidence``, ``rule``, ``tolerances``, ``settings``, ``parts``, ``page``, ``anchor`` and ``context``.

    Raises
    ------
    ClaimError
        When a verdict names an unregistered claim or one claim is judged twice.

    Examples
    --------
    >>> records = ledger_records([judge("2.1-average-of-two", {"value": (80 + 90) / 2})])
    >>> len(records), records[0]["id"], records[0]["verdict"]
    (1, '2.1-average-of-two', 'refuted')
    """
    claims = load_claims() if claims is None else claims
    by_id = {}
    for v in verdicts:
        if v.claim_id not in claims:
            raise ClaimError(f"verdict for the unregistered claim {v.claim_id!r}")
        if v.claim_id in by_id:
            raise ClaimError(f"claim {v.claim_id!r} is judged twice")
        by_id[v.claim_id] = v
    out = []
    for cid, c in claims.items():
        if cid not in by_id:
            continue
        v = by_id[cid]
        out.append({"id": cid, "chapter": c.chapter, "kind": c.kind, "thesis_location": c.location, "claim": c.claim,
                    "verdict": v.verdict, "sentence": v.sentence, "evidence": v.evidence, "rule": v.rule,
                    "tolerances": v.tolerances, "settings": list(v.settings),
                    "parts": [list(p) for p in v.parts], "page": v.page, "anchor": v.anchor, "context": v.context})
    return out


def write_ledger(verdicts, path, claims=None):
    """Write :func:`ledger_records` to ``path`` as JSON (a list of records); returns the path.

    Examples
    --------
    >>> import json, tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     path = write_ledger([judge("2.1-average-of-two", {"value": 85.0})], Path(folder) / "ledger.json")
    ...     print(json.loads(path.read_text())[0]["verdict"])
    refuted
    """
    path = Path(path)
    records = ledger_records(verdicts, claims)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(records, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    return path


def unjudged_claims(judged, claims=None, notebooks=None):
    """The registered claims that a run did not judge, in the registry's order.

    Parameters
    ----------
    judged : iterable of Verdict or str
        The verdicts of the run (or the ids of the judged claims).
    notebooks : iterable of str, optional
        Only the claims of these notebooks count (a run of part of the book).

    Returns
    -------
    list of Claim
        Empty when every registered claim was judged; a build fails on a non-empty list.

    Examples
    --------
    >>> claims = load_claims()
    >>> left = unjudged_claims(["2.1-average-of-two"])
    >>> len(left) == len(claims) - 1, "2.1-average-of-two" in [c.id for c in left]
    (True, False)
    >>> unjudged_claims(list(claims))
    []
    """
    claims = load_claims() if claims is None else claims
    ids = {v.claim_id if isinstance(v, Verdict) else str(v) for v in judged}
    unknown = sorted(ids - set(claims))
    if unknown:
        raise ClaimError(f"judged claims that are not registered: {unknown}")
    if notebooks is not None:
        notebooks = set(notebooks)
        bad = sorted(notebooks - set(NOTEBOOKS))
        if bad:
            raise ClaimError(f"unknown notebooks {bad}; known: {list(NOTEBOOKS)}")
    return [c for cid, c in claims.items() if cid not in ids and (notebooks is None or c.notebook in notebooks)]


def require_all_judged(judged, claims=None, notebooks=None):
    """Raise :class:`ClaimError` listing every registered claim a run did not judge (see :func:`unjudged_claims`).

    This is the check a build runs after executing the notebooks: a claim without a verdict is an error.

    Examples
    --------
    >>> require_all_judged(list(load_claims()))
    >>> try:
    ...     require_all_judged([])
    ... except ClaimError:
    ...     print("a claim without a verdict is an error")
    a claim without a verdict is an error
    """
    missing = unjudged_claims(judged, claims, notebooks)
    if missing:
        lines = [f"{c.id} ({c.notebook}): {c.claim}" for c in missing]
        raise ClaimError(f"{len(missing)} registered claim(s) were not judged by this run:\n  " + "\n  ".join(lines))


def verdict_counts(verdicts):
    """How many verdicts of each kind, in the order of :data:`VERDICTS` (zeros included).

    Examples
    --------
    >>> verdict_counts([judge("2.1-average-of-two", {"value": 85.0})])
    {'confirmed': 0, "confirmed under the book's settings": 0, 'partly': 0, 'refuted': 1, 'not testable here': 0}
    """
    counts = dict.fromkeys(VERDICTS, 0)
    for v in verdicts:
        counts[v.verdict if isinstance(v, Verdict) else v["verdict"]] += 1
    return counts
