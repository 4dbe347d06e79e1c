"""The ledger's rules: small pure functions of numbers, each returning a :class:`~ddfilter_lite.claims.records.Finding`.

A rule says whether it holds, fails, holds for some parts only, or cannot be decided from the numbers given,
with the deciding numbers and a sentence. Tolerances are named keyword arguments whose defaults are the
constants of :mod:`~ddfilter_lite.claims.records` (``SAME_TOL``, ``CENTRED_K``, ...), so a reader can see what
"the same" or "centred" means. A rule given mappings ``part -> value`` is applied part by part.

Two rules judge what a residual test shows on the *share of replicas* that show it, against what chance alone
gives a correct model (:func:`as_often_as_chance`, :func:`more_often_than_chance`, with
:func:`chance_all_inside`): one identification record is an illustration, not evidence.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping

import numpy as np

from ddfilter_lite import _checks
from ddfilter_lite.claims.digits import interval_se, interval_text_to_error, rounded_text, sampling_decimals
from ddfilter_lite.claims.records import (
    CENTRED_K,
    CHANCE_LEVEL,
    CLOSE_REL_TOL,
    FEW_POINTS,
    MAJORITY,
    MATCH_ATOL,
    PILE_UP_SHARE,
    RESIDUAL_ALPHA,
    SAME_TOL,
    WHITE_ALPHA,
    ClaimError,
    Finding,
    _plain,
)
from ddfilter_lite.foundations.sampling import max_normal_bound

__all__ = [
    "RULES", "COMPARATIVE_RULES",
    "same", "beats", "not_worse", "beats_any", "close_to", "matches", "equals", "same_interval", "centred", "biased",
    "median_centred", "median_biased",
    "consistent_with", "max_z_within", "inside_bounds", "outside_at", "within", "beyond", "white", "not_white",
    "none_found", "less_than", "greater_than", "at_least", "at_most", "in_range", "a_few_points", "piles_up",
    "increasing", "decreasing", "least", "greatest", "share_interval", "chance_all_inside", "as_often_as_chance",
    "more_often_than_chance",
]

# -- helpers -----------------------------------------------------------------------------------------------------------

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


def _ci(lo, hi, center=None):
    """``"[lo, hi]"``, a Monte-Carlo interval, each end to the digits its width determines
    (:func:`ddfilter_lite.claims.digits.interval_text_to_error`): the ends move with the replicas (and
    with the machine, where fits are ill-conditioned) by a fraction of that error, so finer digits
    would differ between two correct runs. Four significant digits where the width says nothing (zero,
    or an infinite end without a centre)."""
    se = interval_se((lo, hi), center)
    if not (se > 0 and math.isfinite(se)):
        return f"[{_f(lo)}, {_f(hi)}]"
    return interval_text_to_error((lo, hi), signed=False, most=12, center=center)


def _at_error(v, lo, hi):
    """``v`` (the centre of the interval ``[lo, hi]``) to the digits of :func:`_ci`."""
    se = interval_se((lo, hi), v)
    return rounded_text(v, sampling_decimals(se, 12)) if se > 0 and math.isfinite(se) else _f(v)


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
        return Finding("holds", numbers, f"the interval {_ci(lo, hi)} lies inside +-{_f(tol)}")
    if hi < -tol or lo > tol:
        return Finding("fails", numbers, f"the interval {_ci(lo, hi)} lies outside +-{_f(tol)}")
    return Finding("undecided", numbers,
                   f"the interval {_ci(lo, hi)} crosses the edge of +-{_f(tol)}: more replicas would decide")


@_by_part(["diff_ci"])
def beats(diff_ci, tol=SAME_TOL):
    """The first solution beats the second: the 95 % interval of their paired difference (first minus second)
    lies above zero *and* is not inside the equivalence band ``+-tol`` that :func:`same` reads as "the same".

    One difference never reads both as "beats" and as "the same". The outcomes:

    - holds (*beats*): the interval lies above zero and reaches beyond ``tol``;
    - partial (*ahead, within the equivalence band*): the interval lies above zero but inside ``+-tol``: the first
      is ahead, by less than the band in which :func:`same` holds;
    - fails: the interval lies below zero (the other is better), or contains zero inside ``+-tol`` (the same);
    - undecided: the interval contains zero and reaches beyond ``+-tol``.

    An end may be infinite (a failed fit counted against its solution can decide it, see
    :func:`~ddfilter_lite.comparison.evidence_multivariate.paired_difference_counting_failures`).

    Examples
    --------
    >>> beats((0.2, 1.9)).status, beats((0.2, 0.9)).status, beats((-0.3, 0.4)).status, beats((-3.0, 4.0)).status
    ('holds', 'partial', 'fails', 'undecided')
    >>> beats((0.2, 0.9)).sentence
    'the interval [0.2, 0.9] lies above zero but inside +-1: ahead, within the equivalence band'
    >>> same((0.2, 0.9)).status
    'holds'
    >>> beats({"E1": (1.2, 1.9), "E2": (-0.9, -0.2)}).status
    'partial'
    >>> beats((-float("inf"), 2.0)).status, beats((-float("inf"), -1.0)).status, beats((0.5, float("inf"))).status
    ('undecided', 'fails', 'holds')
    """
    lo, hi = _interval(diff_ci, "diff_ci", infinite=True)
    numbers = {"diff_ci": [_json_number(lo), _json_number(hi)], "tol": tol}
    if lo > 0 and hi > tol:
        return Finding("holds", numbers, f"the interval {_ci(lo, hi)} lies above zero and reaches beyond "
                                         f"+-{_f(tol)}")
    if lo > 0:
        return Finding("partial", numbers, f"the interval {_ci(lo, hi)} lies above zero but inside "
                                           f"+-{_f(tol)}: ahead, within the equivalence band")
    if hi < 0:
        return Finding("fails", numbers, f"the interval {_ci(lo, hi)} lies below zero: the other is better")
    if -tol <= lo and hi <= tol:
        return Finding("fails", numbers,
                       f"the interval {_ci(lo, hi)} contains zero and lies inside +-{_f(tol)}: the same, not better")
    return Finding("undecided", numbers, f"the interval {_ci(lo, hi)} contains zero and is too wide to decide")


@_by_part(["diff_ci"])
def not_worse(diff_ci, tol=SAME_TOL):
    """The first solution does at least as well as the second: the 95 % interval of their paired difference
    (first minus second) lies above ``-tol`` (the same within the band, or better).

    Fails when the interval lies below ``-tol``; undecided when it straddles ``-tol``.

    Examples
    --------
    >>> not_worse((24.3, 33.0)).status, not_worse((-0.5, 0.4)).status, not_worse((-3.0, -1.5)).status
    ('holds', 'holds', 'fails')
    >>> not_worse((-2.0, 0.5)).status
    'undecided'
    """
    lo, hi = _interval(diff_ci, "diff_ci", infinite=True)
    numbers = {"diff_ci": [_json_number(lo), _json_number(hi)], "tol": tol}
    if lo >= -tol:
        return Finding("holds", numbers, f"the interval {_ci(lo, hi)} lies above -{_f(tol)}: "
                                         + ("better" if lo > 0 else "at least as good"))
    if hi < -tol:
        return Finding("fails", numbers, f"the interval {_ci(lo, hi)} lies below -{_f(tol)}: worse")
    return Finding("undecided", numbers, f"the interval {_ci(lo, hi)} crosses -{_f(tol)}: more replicas "
                                         "would decide")


def beats_any(diff_cis, tol=SAME_TOL):
    """In at least one of several settings (a mapping ``setting -> interval``) the first solution beats the second
    (:func:`beats`: above zero and beyond the equivalence band).

    Partial when it beats nowhere but is ahead, within the equivalence band, somewhere; undecided when it beats
    nowhere for sure and some setting is undecided; fails otherwise.

    Examples
    --------
    >>> f = beats_any({"E1": (-0.5, 0.5), "E2": (0.3, 1.2)})
    >>> f.status, f.sentence
    ('holds', 'beats in E2')
    >>> f = beats_any({"E1": (-0.5, 0.5), "E2": (0.3, 0.6)})
    >>> f.status, f.sentence
    ('partial', 'beats in none of the settings; ahead, within the equivalence band, in E2')
    """
    if not isinstance(diff_cis, Mapping) or not diff_cis:
        raise ClaimError(f"diff_cis must be a non-empty mapping setting -> (low, high); got {diff_cis!r}")
    found = beats(diff_cis, tol=tol)
    won = [name for name, status, _ in found.parts if status == "holds"]
    ahead = [name for name, status, _ in found.parts if status == "partial"]
    undecided = [name for name, status, _ in found.parts if status == "undecided"]
    if won:
        return Finding("holds", found.numbers, f"beats in {', '.join(won)}", found.parts)
    if undecided:
        return Finding("undecided", found.numbers, f"beats nowhere for sure; undecided in {', '.join(undecided)}"
                       + (f"; ahead, within the equivalence band, in {', '.join(ahead)}" if ahead else ""),
                       found.parts)
    if ahead:
        return Finding("partial", found.numbers,
                       f"beats in none of the settings; ahead, within the equivalence band, in {', '.join(ahead)}",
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
                   f"median {_at_error(n['median'], lo, hi)}, {100 * level:g} % interval {_ci(lo, hi, n['median'])} "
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
                   f"median {_at_error(n['median'], lo, hi)}, {100 * level:g} % interval {_ci(lo, hi, n['median'])} "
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


def share_interval(shows, n, level=0.95):
    """The share ``shows / n`` with its Wilson score interval at ``level``.

    Examples
    --------
    >>> share, (lo, hi) = share_interval(201, 300)
    >>> round(share, 3), round(lo, 3), round(hi, 3)
    (0.67, 0.615, 0.721)
    >>> share_interval(0, 10)[1][0], round(share_interval(10, 10)[1][1], 12)
    (0.0, 1.0)
    """
    from scipy import stats

    k, m = int(_number(shows, "shows")), int(_number(n, "n"))
    if m < 1 or not 0 <= k <= m:
        raise ClaimError(f"need 0 <= shows <= n and n >= 1; got {k} of {m}")
    z = float(stats.norm.ppf(0.5 + level / 2))
    p = k / m
    centre = (p + z * z / (2 * m)) / (1 + z * z / m)
    half = z * math.sqrt(p * (1 - p) / m + z * z / (4 * m * m)) / (1 + z * z / m)
    return p, (max(0.0, centre - half), min(1.0, centre + half))


def chance_all_inside(n_lags, alpha=RESIDUAL_ALPHA):
    """The share of records on which a correct model keeps all ``n_lags`` tested lags inside bounds of level
    ``1 - alpha``: ``(1 - alpha) ** n_lags``.

    The sample correlations of a white residual (or of a residual independent of the input) at distinct lags are
    asymptotically independent normals, so each lag is outside its bound with probability ``alpha``.

    Examples
    --------
    Of 25 lags at 99 % bounds, a white residual keeps all inside on about 78 % of the records:

    >>> round(chance_all_inside(25), 3)
    0.778
    """
    m = int(_number(n_lags, "n_lags"))
    a = _number(alpha, "alpha")
    if m < 1 or not 0 < a < 1:
        raise ClaimError(f"need n_lags >= 1 and 0 < alpha < 1; got {m} and {a}")
    return (1 - a) ** m


def _share_numbers(shows, n, chance):
    c = _number(chance, "chance")
    if not 0 <= c <= 1:
        raise ClaimError(f"chance must be a probability in [0, 1]; got {c}")
    share, (lo, hi) = share_interval(shows, n)
    return {"shows": int(shows), "n": int(n), "share": share, "share_ci": [lo, hi], "chance": c}, share, lo, hi, c


@_by_part(["shows", "n", "chance"])
def as_often_as_chance(shows, n, chance, majority=MAJORITY):
    """Replicas show a feature that a correct model shows by ``chance`` (no lag outside the bounds) as often as
    chance gives: the 95 % interval of the share of the ``n`` replicas that show it reaches ``chance``.

    Partial when the share falls short of chance but more than ``majority`` of the replicas still show it (the
    one-record figure is typical, the residuals less white than a correct model's); fails otherwise.

    Examples
    --------
    White residuals tested at 25 lags keep them all inside on 78 % of the records:

    >>> c = chance_all_inside(25)
    >>> as_often_as_chance(232, 300, c).status, as_often_as_chance(201, 300, c).status
    ('holds', 'partial')
    >>> as_often_as_chance(90, 300, c).status
    'fails'
    >>> as_often_as_chance(201, 300, c).sentence
    '201 of 300 replicas show it (67 %, 95 % interval 61.5-72.1 %), fewer than the 77.8 % a correct model shows by chance; a majority (over 50 %) still does'
    """
    numbers, share, lo, hi, c = _share_numbers(shows, n, chance)
    numbers["majority"] = majority
    head = (f"{numbers['shows']} of {numbers['n']} replicas show it ({_percent(share)} %, 95 % interval "
            f"{_percent(lo)}-{_percent(hi)} %)")
    if hi >= c:
        return Finding("holds", numbers, f"{head}, as often as the {_percent(c)} % a correct model shows by chance")
    if lo > majority:
        return Finding("partial", numbers, f"{head}, fewer than the {_percent(c)} % a correct model shows by chance; "
                                           f"a majority (over {_percent(majority)} %) still does")
    return Finding("fails", numbers, f"{head}, fewer than the {_percent(c)} % a correct model shows by chance, "
                                     f"and no majority")


@_by_part(["shows", "n", "chance"])
def more_often_than_chance(shows, n, chance, majority=MAJORITY):
    """Replicas show a departure (a lag outside its bound) more often than ``chance``, the share a correct model
    shows it by: holds when the 95 % interval of the share lies above both ``chance`` and ``majority`` (most
    replicas show it).

    Partial when the interval lies above chance but does not reach a majority (a real feature that one record
    shows only sometimes); fails when it reaches down to chance (what a correct model shows).

    Examples
    --------
    A lag outside 99 % bounds by chance on 1 % of the records:

    >>> more_often_than_chance(240, 300, 0.01).status, more_often_than_chance(60, 300, 0.01).status
    ('holds', 'partial')
    >>> more_often_than_chance(4, 300, 0.01).status
    'fails'
    """
    numbers, share, lo, hi, c = _share_numbers(shows, n, chance)
    numbers["majority"] = majority
    head = (f"{numbers['shows']} of {numbers['n']} replicas show it ({_percent(share)} %, 95 % interval "
            f"{_percent(lo)}-{_percent(hi)} %)")
    if lo <= c:
        return Finding("fails", numbers, f"{head}, no more often than the {_percent(c)} % of chance")
    if lo > majority:
        return Finding("holds", numbers, f"{head}: most replicas, far above the {_percent(c)} % of chance")
    return Finding("partial", numbers, f"{head}: more often than the {_percent(c)} % of chance, but not in most "
                                       f"replicas")


RULES = {f.__name__: f for f in (
    same, beats, not_worse, beats_any, close_to, matches, equals, same_interval, centred, biased, median_centred,
    median_biased, consistent_with,
    max_z_within, inside_bounds, outside_at, within, beyond, white, not_white, none_found, less_than,
    greater_than, at_least, at_most, in_range, a_few_points, piles_up, increasing, decreasing, least, greatest,
    as_often_as_chance, more_often_than_chance)}
"""The rules, by id. ``"not_testable"`` is a rule id too: it needs no evidence (see
:func:`~ddfilter_lite.claims.registry.not_testable`)."""

COMPARATIVE_RULES = ("same", "beats", "not_worse", "beats_any", "least", "greatest")
"""Rules that compare solutions: a record using one must name the solutions on each side (``sides``)."""


def _parameters(rule_id):
    sig = inspect.signature(RULES[rule_id])
    required = [n for n, p in sig.parameters.items() if p.default is inspect.Parameter.empty]
    optional = {n: p.default for n, p in sig.parameters.items() if p.default is not inspect.Parameter.empty}
    return required, optional
