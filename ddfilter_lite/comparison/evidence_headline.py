"""Evidence for the headline: the direct solution against each rival, over every study's stored fits.

The chapter pages export, per replica, the fits of their solutions (:meth:`booktools.ledger.ClaimsPage.export`):
the six experiments of Table 7.1, the multivariate example (fit averaged over the states, under each of the
book's settings), the N_ID sweep of both systems and the multivariate example with B estimated. Here those
exports, a mapping ``group -> {solution: fits (n,)}`` per study, are put together under the part names of the
ledger (``"univariate: E6"``, ``"multivariate"``, ``"sweep: univariate N_ID = 50"``, see
:func:`ddfilter_lite.claims.by_study`) and reduced to the numbers the Conclusion's rows judge: paired intervals
of Direct minus a rival and median losses to the Baseline, with the per-replica fits as
:class:`~ddfilter_lite.claims.stability.Replicas` for the verdicts' stability.

A failed fit (NaN) is left out of its pair (the book's failure rule); :func:`paired_under_choices` also gives
the rule that counts it against the solution that failed.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ddfilter_lite.claims.stability import Replicas
from ddfilter_lite.comparison.evidence_multivariate import FAILURE_RULES, paired_difference_counting_failures
from ddfilter_lite.comparison.evidence_univariate import paired_ci

__all__ = ["study_groups", "paired_parts", "median_loss_parts", "parts_replicas", "paired_under_choices",
           "select_parts"]


def study_groups(univariate, multivariate, sweep, setting="the book's settings"):
    """The groups of fits under the ledger's part names, one part per experiment, study or size.

    Parameters
    ----------
    univariate : mapping experiment -> {solution: fits}
        The six experiments of Table 7.1 (part ``"univariate: <experiment>"``).
    multivariate : mapping setting -> {solution: fits}
        The multivariate example under the book's settings and its variants; ``setting`` picks the one of the
        part ``"multivariate"``.
    sweep : mapping size -> {solution: fits}
        The sweep's sizes, named ``"univariate N_ID = 50"`` etc. (part ``"sweep: <size>"``).

    Examples
    --------
    >>> import numpy as np
    >>> f = {"Direct": np.ones(6), "Standard QhatRhat": np.zeros(6)}
    >>> sorted(study_groups({"E6": f}, {"the book's settings": f}, {"univariate N_ID = 50": f}))
    ['multivariate', 'sweep: univariate N_ID = 50', 'univariate: E6']
    """
    for name, value in (("univariate", univariate), ("multivariate", multivariate), ("sweep", sweep)):
        if not isinstance(value, Mapping) or not value:
            raise ValueError(f"{name} must be a non-empty mapping group -> {{solution: fits}}")
    if setting not in multivariate:
        raise ValueError(f"setting {setting!r} is not among the multivariate settings {sorted(multivariate)}")
    out = {f"univariate: {k}": dict(v) for k, v in univariate.items()}
    out["multivariate"] = dict(multivariate[setting])
    out.update({f"sweep: {k}": dict(v) for k, v in sweep.items()})
    return out


def select_parts(groups, keep):
    """The groups whose part name ``keep(name)`` accepts (e.g. the few-sample parts).

    Examples
    --------
    >>> select_parts({"univariate: E5": 1, "univariate: E6": 2}, lambda name: name.endswith("E6"))
    {'univariate: E6': 2}
    """
    out = {k: v for k, v in groups.items() if keep(k)}
    if not out:
        raise ValueError(f"no part of {sorted(groups)} is kept")
    return out


def _fits(groups, part, solution):
    try:
        return np.asarray(groups[part][solution], dtype=float)
    except KeyError:
        raise ValueError(f"part {part!r} has no fits of {solution!r} (it has {sorted(groups[part])})") from None


def paired_parts(groups, a, b, level=0.95):
    """Per part, :func:`~ddfilter_lite.comparison.evidence_univariate.paired_ci` of ``a`` minus ``b``.

    Examples
    --------
    >>> import numpy as np
    >>> g = {"multivariate": {"Direct": np.arange(10.0) + 2, "Standard QhatRhat": np.arange(10.0)}}
    >>> paired_parts(g, "Direct", "Standard QhatRhat")["multivariate"]["ci"]
    (2.0, 2.0)
    """
    return {part: paired_ci(_fits(groups, part, a), _fits(groups, part, b), level) for part in groups}


def median_loss_parts(groups, solution, reference="Baseline"):
    """Per part, the median paired loss ``reference`` minus ``solution`` (points of fit).

    Examples
    --------
    >>> import numpy as np
    >>> g = {"univariate: E1": {"Baseline": np.full(8, 90.0), "Direct": np.full(8, 88.5)}}
    >>> median_loss_parts(g, "Direct")
    {'univariate: E1': 1.5}
    """
    return {part: paired_ci(_fits(groups, part, reference), _fits(groups, part, solution))["median"]
            for part in groups}


def parts_replicas(groups, evidence, seed=None):
    """The groups as :class:`~ddfilter_lite.claims.stability.Replicas` (each part resampled on its own, the
    solutions of a part together), with ``evidence(groups)`` the rule's evidence.

    Examples
    --------
    >>> import numpy as np
    >>> g = {"multivariate": {"Direct": np.arange(10.0) + 2, "Standard QhatRhat": np.arange(10.0)}}
    >>> r = parts_replicas(g, lambda s: {"diff_cis": {k: v["ci"] for k, v in
    ...                                  paired_parts(s, "Direct", "Standard QhatRhat").items()}}, seed=1)
    >>> r.counts(), r.evidence(r.arrays())
    ({'multivariate': 10}, {'diff_cis': {'multivariate': (2.0, 2.0)}})
    """
    return Replicas({k: {s: np.asarray(v) for s, v in sols.items()} for k, sols in groups.items()}, evidence,
                    seed=seed)


def paired_under_choices(by_setting, a, b, level=0.95):
    """Per setting of the multivariate example, ``a`` minus ``b`` under both failure rules of
    :data:`~ddfilter_lite.comparison.evidence_multivariate.FAILURE_RULES`: ``{setting: {rule: result}}``.

    Examples
    --------
    >>> import numpy as np
    >>> d = np.r_[np.full(9, 60.0), np.nan]
    >>> out = paired_under_choices({"base": {"Direct": d, "Standard QR": np.full(10, 50.0)}}, "Direct", "Standard QR")
    >>> out["base"][FAILURE_RULES[0]]["n"], out["base"][FAILURE_RULES[1]]["failed_a"]
    (9, 1)
    """
    out = {}
    for setting in by_setting:
        fa, fb = _fits(by_setting, setting, a), _fits(by_setting, setting, b)
        out[setting] = {FAILURE_RULES[0]: paired_ci(fa, fb, level),
                        FAILURE_RULES[1]: paired_difference_counting_failures(fa, fb, level)}
    return out
