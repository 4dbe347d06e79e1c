"""The claims ledger: every quantitative or comparative claim of the thesis, judged by a rule.

A claim is data. ``data/claims.json`` holds one record per claim of Chapters 1-7 and of the
Conclusion: an id, the chapter, where the thesis makes it (section, equation, figure, page),
the claim in the book's own words, the studies its sentence covers (``scope``), for a
comparison the solutions on each side in the thesis's terms (``sides``: "the standard
solution" is the realizable Standard QhatRhat; the oracle Standard QR only as a labelled extra
part), the kind of evidence that decides it, the id of the rule that decides it (with any
tolerance or thesis value the claim itself fixes), the notebook that computes the evidence,
and the settings the book chose that the verdict depends on.

Three modules, one concept each:

- :mod:`~ddfilter_lite.claims.records` -- the vocabulary (verdicts, studies, named tolerances) and the
  records :class:`Claim`, :class:`Finding`, :class:`Verdict`;
- :mod:`~ddfilter_lite.claims.rules` -- the rules, small pure functions of numbers (:data:`RULES`);
- :mod:`~ddfilter_lite.claims.registry` -- the registry (:func:`load_claims`), the judge (:func:`judge`) and
  the ledger (:func:`write_ledger`, :func:`unjudged_claims`);

and :mod:`~ddfilter_lite.claims.stability`, the share of bootstrap resamples of a verdict's replicas that give
the same verdict; :mod:`~ddfilter_lite.claims.coverage`, the coverage registry (``data/claim_coverage/``): every
quantitative or comparative sentence of a chapter, with the row that judges it or the reason it has none; and
:mod:`~ddfilter_lite.claims.digits`, a statistic printed to the digits its sampling error determines (the rules'
intervals, the book's medians). Nothing here knows about notebooks or the book's tooling: numbers in, verdict out.
"""

from ddfilter_lite.claims import coverage, digits, records, registry, rules, stability
from ddfilter_lite.claims.coverage import *  # noqa: F403
from ddfilter_lite.claims.digits import *  # noqa: F403
from ddfilter_lite.claims.records import *  # noqa: F403
from ddfilter_lite.claims.registry import *  # noqa: F403
from ddfilter_lite.claims.rules import *  # noqa: F403
from ddfilter_lite.claims.stability import *  # noqa: F403

__all__ = [*digits.__all__, *records.__all__, *rules.__all__, *registry.__all__, *stability.__all__,
           *coverage.__all__]
