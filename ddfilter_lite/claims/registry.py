"""The ledger's registry and judge: ``data/claims.json`` validated, claims judged, the ledger written.

:func:`load_claims` reads and validates the registry. Every record names the studies its sentence covers
(``scope``) and, for a comparison, the solutions on each side in the thesis's terms (``sides``; "the standard
solution" is the realizable Standard QhatRhat, the oracle Standard QR may only stand beside it in
``extra_sides``). :func:`judge` applies the claim's rule to the evidence numbers and turns the finding into a
:class:`~ddfilter_lite.claims.records.Verdict`:

- *confirmed*: the rule holds and the evidence depends on no choice of the book;
- *confirmed under the book's settings*: it holds, with settings the thesis does not state (named in the
  verdict);
- *partly*: some parts hold and others do not (the verdict says which);
- *refuted*: the rule fails;
- *not testable here*: the claim cannot be computed (the record says why), or the numbers are too imprecise to
  decide (the verdict says so).

A comparison whose scope names several studies must come with a part for each (part names ``"<study>: ..."``, see
:func:`by_study`). Given the per-replica numbers (:class:`~ddfilter_lite.claims.stability.Replicas`), the judge
also records the seed, the replica count and the share of bootstrap resamples that give the same verdict.
:func:`write_ledger` writes the judged claims as JSON records, and :func:`unjudged_claims` lists the registered
claims a run did not judge, so a build can fail on them. Nothing here knows about notebooks or the book's
tooling: numbers in, verdict out.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

from ddfilter_lite import thesis_data
from ddfilter_lite.claims.records import (
    _STATUS,
    CHAPTERS,
    COMPUTED_STATUS,
    CONFIRMED,
    CONFIRMED_UNDER_SETTINGS,
    KINDS,
    N_RESAMPLES,
    NOT_TESTABLE,
    NOTEBOOKS,
    ORACLE,
    PARTLY,
    REFUTED,
    STABLE_SHARE,
    STANDARD_SOLUTION,
    STUDIES,
    VERDICTS,
    Claim,
    ClaimError,
    Verdict,
    _plain,
)
from ddfilter_lite.claims.rules import COMPARATIVE_RULES, RULES, _parameters
from ddfilter_lite.claims.stability import Replicas, resampled_verdicts, stability_share

__all__ = [
    "claims_from_data", "load_claims", "judge", "not_testable", "by_study", "study_of", "ledger_records",
    "write_ledger", "unjudged_claims", "require_all_judged", "verdict_counts", "tallies",
]

# -- the registry ------------------------------------------------------------------------------------------------------

_REQUIRED = ("id", "chapter", "thesis_location", "claim", "evidence", "rule", "notebook", "computed", "scope")
_OPTIONAL = ("rule_args", "book_settings", "reason", "note", "kind", "sides", "extra_sides")


def _is_oracle(solution):
    """Whether a solution is given the true Q and R (Standard QR or a variant of it, "Standard QR, B estimated")."""
    return solution == ORACLE or solution.startswith(ORACLE + ",")


def _side_problems(where, sides, name, count=None):
    """Problems with a list of sides: each ``{"term": str, "solutions": [str, ...]}``; "the standard solution"
    must be the realizable :data:`STANDARD_SOLUTION`."""
    if not isinstance(sides, list) or (count is not None and len(sides) != count) or not sides:
        want = f"a list of {count}" if count else "a non-empty list of"
        return [f"{where}: {name} must be {want} sides {{'term': ..., 'solutions': [...]}}; got {sides!r}"]
    out = []
    for side in sides:
        if (not isinstance(side, Mapping) or set(side) != {"term", "solutions"} or not isinstance(side["term"], str)
                or not side["term"].strip() or not isinstance(side["solutions"], list) or not side["solutions"]
                or not all(isinstance(s, str) and s for s in side["solutions"])):
            out.append(f"{where}: each of {name} must be {{'term': <the thesis's words>, 'solutions': [names]}}; "
                       f"got {side!r}")
        elif "standard solution" in side["term"].lower() and any(map(_is_oracle, side["solutions"])):
            out.append(f"{where}: {name} says {side['term']!r}, which in the thesis's terms is the realizable "
                       f"{STANDARD_SOLUTION!r} (or a realizable variant), not {side['solutions']}: the oracle "
                       f"{ORACLE!r} only in extra_sides")
    return out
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
    scope = record["scope"]
    if (not isinstance(scope, list) or not scope or len(set(map(str, scope))) != len(scope)
            or any(s not in STUDIES for s in scope)):
        out.append(f"{where}: scope must be a non-empty list of distinct studies of {list(STUDIES)}; got {scope!r}")
    if "sides" in record:
        out += _side_problems(where, record["sides"], "sides", count=2)
    elif rule in COMPARATIVE_RULES:
        out.append(f"{where}: rule {rule!r} compares solutions, so the record must name its two sides "
                   "(sides: [{'term': ..., 'solutions': [...]}, {...}])")
    if "extra_sides" in record:
        if "sides" not in record:
            out.append(f"{where}: extra_sides only beside sides")
        out += _side_problems(where, record["extra_sides"], "extra_sides")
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
    ...           "computed": {"status": "yes", "where": "the scales section"}, "scope": ["worked example"]}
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
                             note=r.get("note"), kind=r.get("kind", "claim"), scope=tuple(r["scope"]),
                             sides=tuple(dict(s) for s in r.get("sides", ())),
                             extra_sides=tuple(dict(s) for s in r.get("extra_sides", ())))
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


def not_testable(claim_id, reason=None, *, claims=None, page=None, anchor=None, seed=None):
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
                   anchor=anchor, seed=_plain(seed))


def study_of(part):
    """The study a part of the evidence belongs to: the text before ``": "`` of its name, if it is a study of
    :data:`~ddfilter_lite.claims.records.STUDIES`, else None.

    Examples
    --------
    >>> study_of("univariate: E6"), study_of("multivariate"), study_of("E6")
    ('univariate', 'multivariate', None)
    """
    name = str(part).split(": ", 1)[0]
    return name if name in STUDIES else None


def by_study(parts):
    """One mapping of parts from parts grouped by study: ``{"univariate": {"E1": x}, "multivariate": y}`` becomes
    ``{"univariate: E1": x, "multivariate": y}``, the part names :func:`judge` checks a claim's scope against.

    Examples
    --------
    >>> by_study({"univariate": {"E1": 1, "E2": 2}, "sweep": {"N_ID = 50": 3}, "multivariate": 4})
    {'univariate: E1': 1, 'univariate: E2': 2, 'sweep: N_ID = 50': 3, 'multivariate': 4}
    """
    if not isinstance(parts, Mapping) or not parts:
        raise ClaimError(f"by_study needs a non-empty mapping study -> value or mapping of parts; got {parts!r}")
    out = {}
    for study, value in parts.items():
        if study not in STUDIES:
            raise ClaimError(f"by_study: {study!r} is not a study of {list(STUDIES)}")
        if isinstance(value, Mapping):
            if not value:
                raise ClaimError(f"by_study: the study {study!r} has no parts")
            out.update({f"{study}: {k}": v for k, v in value.items()})
        else:
            out[study] = value
    return out


def _check_scope(c, evidence):
    """A comparative claim whose scope names several studies needs a part of each study in every part-by-part
    argument (a claim that sets one study against another takes them as its two arguments instead)."""
    if len(c.scope) < 2 or not c.comparative:
        return
    keyed = {n: v for n, v in evidence.items() if isinstance(v, Mapping)}
    if not keyed:
        raise ClaimError(f"claim {c.id!r} covers the studies {list(c.scope)}: judge it part by part, a part per "
                         f"study (names '<study>: ...', see by_study); got no parts")
    for name, value in keyed.items():
        have = {study_of(k) for k in value}
        missing = [s for s in c.scope if s not in have]
        if missing:
            raise ClaimError(f"claim {c.id!r} covers the studies {list(c.scope)}, but the evidence {name!r} has no "
                             f"part for {missing} (its parts: {sorted(map(str, value))})")
        stray = sorted(str(k) for k in value if study_of(k) not in c.scope)
        if stray:
            raise ClaimError(f"claim {c.id!r}: the parts {stray} of {name!r} belong to no study of its scope "
                             f"{list(c.scope)}")


def _check_evidence(c, evidence, required):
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


def _find(c, evidence):
    found = RULES[c.rule](**{**c.rule_args, **evidence})
    if found.status not in _STATUS:
        raise ClaimError(f"rule {c.rule!r} returned the unknown status {found.status!r}")
    return found


def _verdict_of(status, settings):
    return {"holds": CONFIRMED_UNDER_SETTINGS if settings else CONFIRMED, "partial": PARTLY, "fails": REFUTED,
            "undecided": NOT_TESTABLE}[status]


def judge(claim_id, evidence=None, *, claims=None, settings=(), context=None, page=None, anchor=None,
          extra=None, replicas=None, seed=None, n_records=None, n_resamples=N_RESAMPLES):
    """Judge a registered claim on the evidence numbers.

    Parameters
    ----------
    claim_id : str or Claim
        The claim's id in ``data/claims.json``.
    evidence : dict, optional
        The rule's arguments that the claim's ``rule_args`` do not fix, by name (e.g. ``{"diff_ci": (lo, hi)}``).
        A value may be a mapping ``part -> value`` to judge the claim part by part. A claim whose scope names
        several studies needs a part of each (see :func:`by_study`). Omit it when ``replicas`` is given.
    claims : dict, optional
        The registry (default: :func:`load_claims`).
    settings : sequence of str
        Settings of this run the verdict depends on, added to the claim's ``book_settings``.
    context : dict, optional
        Numbers recorded with the verdict that do not decide it (failures, ...).
    page, anchor : str, optional
        Where the evidence is computed (default page: the claim's notebook) and the cell or figure label.
    extra : dict, optional
        ``term -> evidence`` for the record's ``extra_sides`` (the oracle beside the standard solution): judged by
        the same rule, shown beside the verdict as labelled parts, never deciding it.
    replicas : Replicas, optional
        The per-replica numbers the evidence is computed from (``replicas.evidence(...)``): the verdict then
        records their seed and count and its stability, the share of ``n_resamples`` bootstrap resamples of the
        replicas that give the same verdict.
    seed : int or sequence of int, optional
        The run's seed, recorded with a verdict that rests on no replicas (``replicas.seed`` otherwise).
    n_records : int, optional
        For evidence from simulated records that is not resampled (one identification record, as a thesis figure
        shows): how many records it rests on, recorded as the verdict's replica count.

    Returns
    -------
    Verdict

    Raises
    ------
    ClaimError
        For an unknown claim, a missing or unexpected piece of evidence (naming what the rule expects), a study
        of the claim's scope without a part, evidence for a not-testable claim, or a rule that cannot use the
        numbers.

    Examples
    --------
    The average of the two scales of Section 2.1, which the thesis prints as 75 kg:

    >>> judge("2.1-average-of-two", {"value": (80 + 90) / 2}).verdict
    'refuted'

    A paired comparison of Chapter 7, part by part (one interval per rival solution):

    >>> v = judge("7.1.7-baseline-best", {"diff_ci": {"vs QR": (1.1, 1.3), "vs Direct": (1.2, 1.5)}})
    >>> v.verdict
    "confirmed under the book's settings"

    On per-replica numbers, with the verdict's stability under resampling:

    >>> import numpy as np
    >>> from ddfilter_lite.claims import Replicas
    >>> d = np.random.default_rng(1).normal(0.5, 1.0, size=400)
    >>> r = Replicas({"E6": {"d": d}}, lambda s: {"diff_ci": (float(np.quantile(s["E6"]["d"], 0.45)),
    ...                                                        float(np.quantile(s["E6"]["d"], 0.55)))}, seed=1)
    >>> v = judge("7.1.7-qr-direct-same", replicas=r)
    >>> v.verdict, v.replicas, v.stability >= 0.9
    ("confirmed under the book's settings", 400, True)
    """
    c = _claim(claim_id, claims)
    if replicas is not None:
        if evidence is not None:
            raise ClaimError(f"claim {c.id!r}: give either evidence or replicas (whose evidence() makes it), not both")
        if not isinstance(replicas, Replicas):
            raise ClaimError(f"replicas must be a claims.Replicas; got {type(replicas).__name__}")
        evidence = replicas.evidence(replicas.arrays())
        if not isinstance(evidence, Mapping):
            raise ClaimError(f"claim {c.id!r}: replicas.evidence must return a dict of the rule's arguments")
    evidence = dict(evidence or {})
    if c.rule == "not_testable":
        if evidence or extra:
            raise ClaimError(f"claim {c.id!r} is registered as not testable ({c.reason}); it takes no evidence, "
                             f"got {sorted(evidence)}")
        return not_testable(c, claims=claims, page=page, anchor=anchor, seed=seed)
    if c.rule not in RULES:
        raise ClaimError(f"claim {c.id!r} names the unknown rule {c.rule!r}; known: {sorted(RULES)}")
    required, optional = _parameters(c.rule)
    _check_evidence(c, evidence, required)
    _check_scope(c, evidence)
    found = _find(c, evidence)
    terms = [s["term"] for s in c.extra_sides]
    extra = dict(extra or {})
    if sorted(extra) != sorted(terms):
        raise ClaimError(f"claim {c.id!r} shows the extra sides {terms} beside its verdict; got extra evidence for "
                         f"{sorted(extra)}")
    extras = []
    for term in terms:
        ev = dict(extra[term])
        _check_evidence(c, ev, required)
        f = _find(c, ev)
        extras.append((term, f.status, f.sentence))
    tolerances = {n: c.rule_args.get(n, d) for n, d in optional.items()}
    all_settings = tuple(dict.fromkeys([*c.book_settings, *settings]))
    verdict = _verdict_of(found.status, all_settings)
    lead = {CONFIRMED: "Confirmed", CONFIRMED_UNDER_SETTINGS: "Confirmed under the book's settings",
            PARTLY: "Partly", REFUTED: "Refuted", NOT_TESTABLE: "Not testable here at this precision"}[verdict]
    sentence = f"{lead}: {found.sentence}."
    if all_settings and verdict != NOT_TESTABLE:
        sentence += f" The book's settings: {'; '.join(all_settings)}."
    for term, status, text in extras:
        sentence += f" Beside it, not deciding, {term}: {text} ({status})."
    n_rep, share, drawn, run_seed = None, None, 0, seed
    if n_records is not None:
        if replicas is not None or int(n_records) < 1:
            raise ClaimError(f"claim {c.id!r}: n_records is a positive count for evidence given without replicas; "
                             f"got {n_records!r}")
        n_rep = int(n_records)
    if replicas is not None:
        counts = replicas.counts()
        n_rep = next(iter(counts.values())) if len(counts) == 1 else counts
        run_seed = replicas.seed if replicas.seed is not None else seed

        def decide(ev):
            ev = dict(ev)
            _check_evidence(c, ev, required)
            return _verdict_of(_find(c, ev).status, all_settings)

        drawn = int(n_resamples)
        share = stability_share(verdict, resampled_verdicts(decide, replicas, c.id, drawn))
    return Verdict(c.id, verdict, sentence, _plain({**found.numbers}), c.rule, _plain(tolerances), all_settings,
                   tuple((n, s, t) for n, s, t in found.parts), page or c.notebook, anchor, _plain(context or {}),
                   tuple(extras), _plain(run_seed), _plain(n_rep), share, drawn)


# -- the ledger --------------------------------------------------------------------------------------------------------

def ledger_records(verdicts, claims=None):
    """The judged ledger as JSON-ready records, in the registry's order.

    Each record has ``id``, ``chapter``, ``kind``, ``thesis_location`` (a string), ``claim``, ``scope``, ``sides``
    (the thesis's terms and the solutions, first then second), ``verdict``, ``sentence``, ``evidence``, ``rule``,
    ``tolerances``, ``settings``, ``parts``, ``extra`` (the labelled parts that do not decide), ``page``,
    ``anchor``, ``context``, ``seed``, ``replicas``, ``stability``, ``resamples`` and ``stable`` (False when the
    verdict survives fewer than :data:`~ddfilter_lite.claims.records.STABLE_SHARE` of the resamples; None when it
    was not resampled).

    Raises
    ------
    ClaimError
        When a verdict names an unregistered claim or one claim is judged twice.

    Examples
    --------
    >>> records = ledger_records([judge("2.1-average-of-two", {"value": (80 + 90) / 2})])
    >>> len(records), records[0]["id"], records[0]["verdict"], records[0]["stable"]
    (1, '2.1-average-of-two', 'refuted', None)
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
                    "scope": list(c.scope), "sides": [dict(s) for s in c.sides],
                    "verdict": v.verdict, "sentence": v.sentence, "evidence": v.evidence, "rule": v.rule,
                    "tolerances": v.tolerances, "settings": list(v.settings),
                    "parts": [list(p) for p in v.parts], "extra": [list(p) for p in v.extra], "page": v.page,
                    "anchor": v.anchor, "context": v.context, "seed": v.seed, "replicas": v.replicas,
                    "stability": v.stability, "resamples": v.resamples,
                    "stable": None if v.stability is None else bool(v.stability >= STABLE_SHARE)})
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

def tallies(records):
    """The verdict counts of the thesis's claims and of the book's own questions, apart: ``{"claim": counts,
    "question": counts}`` (each as :func:`verdict_counts`). A question of the book is never counted among the
    thesis's claims.

    Examples
    --------
    >>> t = tallies([{"kind": "claim", "verdict": "refuted"}, {"kind": "question", "verdict": "refuted"}])
    >>> t["claim"]["refuted"], t["question"]["refuted"], t["claim"]["confirmed"]
    (1, 1, 0)
    """
    out = {}
    for kind in KINDS:
        out[kind] = verdict_counts([r for r in records if (r.get("kind", "claim") if isinstance(r, Mapping)
                                                           else "claim") == kind])
    return out
