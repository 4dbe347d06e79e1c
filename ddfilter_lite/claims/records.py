"""The ledger's vocabulary and records: verdicts, studies, tolerances, and the Claim, Finding and Verdict types.

A :class:`Claim` is one record of ``data/claims.json`` (what the thesis says, where, which rule decides it, the
studies its sentence covers and, for a comparison, the solutions on each side in the thesis's terms); a rule
returns a :class:`Finding`; :func:`~ddfilter_lite.claims.registry.judge` turns it into a :class:`Verdict` of the
fixed vocabulary :data:`VERDICTS`, with the seed, the replica count and the stability of the verdict under
resampling of the replicas (see :mod:`~ddfilter_lite.claims.stability`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "CONFIRMED", "CONFIRMED_UNDER_SETTINGS", "PARTLY", "REFUTED", "NOT_TESTABLE", "VERDICTS",
    "CHAPTERS", "NOTEBOOKS", "COMPUTED_STATUS", "KINDS", "STUDIES", "STANDARD_SOLUTION", "ORACLE",
    "SAME_TOL", "CENTRED_K", "CLOSE_REL_TOL", "MATCH_ATOL", "RESIDUAL_ALPHA", "CHANCE_LEVEL", "WHITE_ALPHA",
    "FEW_POINTS", "PILE_UP_SHARE", "MAJORITY", "STABLE_SHARE", "N_RESAMPLES",
    "ClaimError", "Claim", "Finding", "Verdict",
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
             "beyond_estimate_b", "beyond_predicted", "beyond_partial_state", "headline")
COMPUTED_STATUS = ("yes", "partly", "no")
KINDS = ("claim", "question")
"""What a record is: a *claim* the thesis makes, or a *question* the thesis only raises (an open question, a future
development) that the book turns into a hypothesis of its own and judges."""

STUDIES = ("univariate", "multivariate", "sweep", "lorenz", "worked example", "thesis text")
"""What a claim's sentence covers (its ``scope``): Section 7.1's six experiments of Table 7.1 (*univariate*),
Section 7.2's example (*multivariate*), the book's N_ID sweep of both systems (*sweep*), Chapter 4's Lorenz
attractor (*lorenz*), a chapter's own worked example or simulation (*worked example*, Chapters 1-3, 5, 6 and
the *Beyond* pages' studies), or the thesis's own text, tables and bibliography (*thesis text*). A claim whose
scope names several studies is judged on a part for each of them."""

STANDARD_SOLUTION = "Standard QhatRhat"
"""What "the standard solution" means in the thesis's terms: the realizable two-step solution (IV identification,
noise covariances estimated from data, Kalman design). A record whose side is "the standard solution" must name
this solution for it."""
ORACLE = "Standard QR"
"""The two-step solution given the true Q and R: an oracle a practitioner does not have (Section 7.1.7 calls it
viable only if estimating Q and R were no practical problem). It may stand beside the standard solution as a
labelled extra part of a comparison, never instead of it."""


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

MAJORITY = 0.5
"""Share of replicas: a residual analysis "shows" a feature when more than half of the replicas show it."""
STABLE_SHARE = 0.9
"""A verdict is *stable* when at least 90 % of the bootstrap resamples of its replicas give the same verdict."""
N_RESAMPLES = 200
"""Bootstrap resamples of the replicas drawn to measure a verdict's stability."""


class ClaimError(ValueError):
    """A claim, a rule or the evidence for it is not what the ledger expects.

    Examples
    --------
    >>> from ddfilter_lite.claims import judge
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
    scope : tuple of str
        The studies the claim's sentence covers (names of :data:`STUDIES`); a claim covering several is judged
        on a part for each.
    sides : tuple of dict
        For a comparison: the two sides, first then second (the rule's difference is first minus second), each
        ``{"term": <the thesis's words>, "solutions": [<solution names>]}``. Empty for a claim that compares
        nothing.
    extra_sides : tuple of dict
        Sides shown beside the comparison as labelled parts that do not decide it (the oracle Standard QR beside
        the standard solution), each ``{"term": ..., "solutions": [...]}``.

    Examples
    --------
    >>> from ddfilter_lite.claims import load_claims
    >>> c = load_claims()["2.1-average-of-two"]
    >>> c.chapter, c.rule, c.notebook, c.scope
    ('2', 'equals', 'ch02_intuition', ('worked example',))
    >>> [s["solutions"] for s in load_claims()["conclusion-direct-sometimes-superior"].sides]
    [['Direct'], ['Standard QhatRhat']]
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
    scope: tuple = ()
    sides: tuple = ()
    extra_sides: tuple = ()

    @property
    def comparative(self):
        """Whether the claim compares solutions (it names two sides)."""
        return bool(self.sides)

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
    >>> from ddfilter_lite.claims import less_than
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

    ``extra`` lists ``(label, status, sentence)`` for the labelled parts shown beside the verdict that do not
    decide it (the oracle). ``seed`` is the run's seed (None for a computation without random draws),
    ``replicas`` the number of replicas the verdict rests on (per part when the parts have their own; None when
    it rests on no replicas), ``stability`` the share of bootstrap resamples of those replicas that give the same
    verdict (None when it was not resampled) and ``resamples`` how many were drawn.

    Examples
    --------
    >>> from ddfilter_lite.claims import judge
    >>> v = judge("2.1-average-of-two", {"value": (80 + 90) / 2})
    >>> v.claim_id, v.verdict, v.rule, v.stability
    ('2.1-average-of-two', 'refuted', 'equals', None)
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
    extra: tuple = ()
    seed: object = None
    replicas: object = None
    stability: float | None = None
    resamples: int = 0



# -- helpers shared by the rules and the judge ----------------------------------------------------------------------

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
