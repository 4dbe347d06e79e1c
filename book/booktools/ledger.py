"""The claims ledger on the book's pages: each notebook judges its claims, the build collects them.

A chapter notebook opens a :class:`ClaimsPage`, judges each claim of ``data/claims.json``
that belongs to it in the cell that computes the evidence (through
:func:`ddfilter_lite.claims.judge`), and ends with :meth:`ClaimsPage.show`, which

* displays the page's rows (claim, thesis location, verdict, deciding numbers, the book's
  settings), each under a MyST target ``claim-<id>`` that the ledger page links to;
* fails the notebook when one of its registered claims was not judged;
* writes the page's records as JSON into the build's claims folder (``$DDFILTER_CLAIMS_DIR``,
  else ``./claims``), from which :func:`collect` assembles ``_build/claims.json``.

Every verdict is also glued (myst-nb) under ``claim-<id>`` (the verdict) and
``claim-<id>-sentence`` (the deciding sentence), so the prose cites computed verdicts.

A page that judges a claim on numbers another page computes (the headline page judges the
Conclusion's claims on all three studies of Chapter 7) reads what that page exported with
:meth:`ClaimsPage.export` (per-replica arrays, into ``<claims folder>/replicas``) through
:func:`load_export`; :data:`READS_EXPORTS` names those pages and the pages they read, and the
build runs them after the others.
"""

from __future__ import annotations

import html
import json
import os
import re
from pathlib import Path

from ddfilter_lite import claims as claims_mod

__all__ = ["ENV_CLAIMS_DIR", "READS_EXPORTS", "ClaimsPage", "claims_dir", "target", "collect", "ledger_markdown",
           "judged_summary", "load_export", "stability_text", "by_chapter", "verdict_chart_html", "VERDICT_CLASSES",
           "coverage_markdown"]

ENV_CLAIMS_DIR = "DDFILTER_CLAIMS_DIR"

READS_EXPORTS = {"headline": ("ch07_univariate", "ch07_multivariate", "ch07_sweep", "beyond_estimate_b")}
"""Pages that judge claims on what other pages exported, and those pages: the build runs them last."""


def claims_dir():
    """Where pages write their records: the build's folder, else ``./claims``."""
    return Path(os.environ.get(ENV_CLAIMS_DIR, "claims"))


def target(claim_id):
    """The MyST target of a claim's row: ``claim-`` and the id with every non-alphanumeric run as ``-``."""
    return "claim-" + re.sub(r"[^a-z0-9]+", "-", claim_id.lower()).strip("-")


def _cell(text):
    return str(text).replace("|", "\\|").replace("\n", " ")


def _glue(name, value):
    try:
        from myst_nb import glue
    except ImportError:   # outside Jupyter Book's stack: nothing to glue into
        return
    try:
        glue(name, value, display=False)
    except Exception:     # no IPython kernel (plain Python): glue has nowhere to go
        pass


class ClaimsPage:
    """The claims one notebook judges; see the module docstring.

    Parameters
    ----------
    notebook : str
        The notebook's stem (``"ch05_standard"``); claims registered for it must all be judged.
    seed : int or sequence of int, optional
        The page's seed, recorded with every row that does not bring its own (through ``replicas``).
    """

    def __init__(self, notebook, seed=None):
        if notebook not in claims_mod.NOTEBOOKS:
            raise ValueError(f"notebook must be one of {list(claims_mod.NOTEBOOKS)}; got {notebook!r}")
        self.notebook = notebook
        self.seed = seed
        self.registry = claims_mod.load_claims()
        self.verdicts = []

    def _keep(self, verdict):
        if any(v.claim_id == verdict.claim_id for v in self.verdicts):
            raise claims_mod.ClaimError(f"claim {verdict.claim_id!r} is judged twice on {self.notebook}")
        owner = self.registry[verdict.claim_id].notebook
        if owner != self.notebook:
            raise claims_mod.ClaimError(f"claim {verdict.claim_id!r} belongs to {owner}, not {self.notebook}")
        self.verdicts.append(verdict)
        _glue(target(verdict.claim_id), verdict.verdict)
        _glue(target(verdict.claim_id) + "-sentence", verdict.sentence)
        return verdict

    def judge(self, claim_id, evidence=None, *, settings=(), context=None, extra=None, replicas=None,
              n_records=None):
        """Judge ``claim_id`` on ``evidence`` or on ``replicas`` (see :func:`ddfilter_lite.claims.judge`);
        returns the Verdict."""
        return self._keep(claims_mod.judge(claim_id, evidence, claims=self.registry, settings=settings,
                                           context=context, page=self.notebook, anchor=target(claim_id),
                                           extra=extra, replicas=replicas, seed=self.seed, n_records=n_records))

    def not_testable(self, claim_id, reason=None):
        """Record that ``claim_id`` cannot be computed here (the registry's reason unless one is given)."""
        return self._keep(claims_mod.not_testable(claim_id, reason, claims=self.registry, page=self.notebook,
                                                  anchor=target(claim_id), seed=self.seed))

    def export(self, name, groups, seed=None):
        """Write per-replica arrays for a page that reads them (:data:`READS_EXPORTS`, :func:`load_export`).

        ``groups`` maps a group (an experiment, a size) to a mapping ``array name -> array`` with one row per
        replica; ``seed`` is the run's seed. Written to ``<claims folder>/replicas/<notebook>.<name>.npz``.
        """
        import numpy as np

        folder = claims_dir() / "replicas"
        folder.mkdir(parents=True, exist_ok=True)
        flat = {f"{g}\x1f{k}": np.asarray(v) for g, arrays in groups.items() for k, v in arrays.items()}
        flat["\x1fseed"] = np.asarray(json.dumps(seed))
        path = folder / f"{self.notebook}.{name}.npz"
        np.savez(path, **flat)
        return path

    def records(self):
        return claims_mod.ledger_records(self.verdicts, self.registry)

    def markdown(self):
        """The page's rows as MyST: one targeted block per claim, in the registry's order."""
        blocks = []
        for rec in self.records():   # the verdict's sentence names the book's settings it depends on
            blocks.append(f"({target(rec['id'])})=\n"
                          f"**{rec['thesis_location']}** ({rec['id']}). {_label(rec)}{_cell(rec['claim'])}\n"
                          f"*Verdict:* **{rec['verdict']}**. {_cell(rec['sentence'])} "
                          f"*Judged on:* {stability_text(rec)}.\n")
        return "\n".join(blocks)

    def show(self):
        """Check that every claim of this notebook was judged, write the records, display the rows."""
        claims_mod.require_all_judged(self.verdicts, self.registry, notebooks=[self.notebook])
        folder = claims_dir()
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"{self.notebook}.json").write_text(json.dumps(self.records(), indent=1, ensure_ascii=False),
                                                     encoding="utf-8")
        try:
            from IPython.display import Markdown, display
        except ImportError:
            return self.markdown()
        counts = claims_mod.verdict_counts(self.verdicts)
        summary = ", ".join(f"{n} {k}" for k, n in counts.items() if n)
        display(Markdown(f"{judged_summary(self.records())} judged on this page: {summary}.\n\n" + self.markdown()))
        return None


def load_export(notebook, name):
    """What ``notebook`` exported under ``name`` (:meth:`ClaimsPage.export`): ``(groups, seed)``.

    Raises
    ------
    FileNotFoundError
        Naming the notebook to run first, when it has not exported in this build.
    """
    import numpy as np

    path = claims_dir() / "replicas" / f"{notebook}.{name}.npz"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: run {notebook} first in the same build "
                                f"(./run book --only {notebook} ... runs it before the pages that read it)")
    groups, seed = {}, None
    with np.load(path) as data:
        for key in data.files:
            group, _, array = key.partition("\x1f")
            if not group:
                seed = json.loads(str(data[key]))
            else:
                groups.setdefault(group, {})[array] = data[key]
    return groups, seed


def stability_text(rec):
    """A row's seed, replicas and stability in words: ``"seed [2022, 6], 1000 replicas; stable in 97 % of 200
    resamples"``, flagged ``"UNSTABLE"`` below the ledger's 90 %."""
    seed = "no random draws" if rec.get("seed") is None else f"seed {rec['seed']}"
    n = rec.get("replicas")
    if n is None:
        reps = "no replicas"
    elif n == 1:
        reps = "one record"
    elif isinstance(n, dict):
        reps = ", ".join(f"{k}: {v}" for k, v in n.items()) + " replicas"
    else:
        reps = f"{n} replicas"
    if rec.get("stability") is None:
        stab = "not resampled"
    else:
        pct = f"{100 * rec['stability']:.0f} %"
        flag = "" if rec.get("stable") else f" **UNSTABLE** (below {100 * claims_mod.STABLE_SHARE:.0f} %)"
        stab = f"same verdict in {pct} of {rec['resamples']} resamples{flag}"
    return f"{seed}; {reps}; {stab}"


def _label(rec):
    """The prefix that marks a question of the book (the thesis only raises it) in a row."""
    return "*The book's question (the thesis only raises it):* " if rec.get("kind", "claim") == "question" else ""


def judged_summary(records):
    """``"3 claims of the thesis"``, ``"1 question of the book"`` or both joined by "and", from ledger records."""
    n_q = sum(rec.get("kind", "claim") == "question" for rec in records)
    n_c = len(records) - n_q
    parts = [f"{n_c} claim{'' if n_c == 1 else 's'} of the thesis" if n_c or not n_q else "",
             f"{n_q} question{'' if n_q == 1 else 's'} of the book" if n_q else ""]
    return " and ".join(p for p in parts if p)


def collect(folder, executed, claims=None):
    """The records the executed notebooks wrote into ``folder``, and the problems with them.

    Returns
    -------
    records : list of dict
        In the registry's order.
    problems : list of str
        A notebook that wrote no records although claims are registered for it, and every
        registered claim of an executed notebook that has no verdict.
    """
    claims = claims_mod.load_claims() if claims is None else claims
    folder = Path(folder)
    by_id, problems = {}, []
    for nb in sorted(executed):
        path = folder / f"{nb}.json"
        if not path.is_file():
            continue
        for rec in json.loads(path.read_text(encoding="utf-8")):
            by_id[rec["id"]] = rec
    for c in claims_mod.unjudged_claims(list(by_id), claims, notebooks=[n for n in executed
                                                                        if n in claims_mod.NOTEBOOKS]):
        problems.append(f"claim {c.id} ({c.location}) registered for {c.notebook} was not judged by the run")
    order = list(claims)
    return sorted(by_id.values(), key=lambda r: order.index(r["id"])), problems


VERDICT_CLASSES = {claims_mod.CONFIRMED: "confirmed", claims_mod.CONFIRMED_UNDER_SETTINGS: "confirmed-settings",
                   claims_mod.PARTLY: "partly", claims_mod.REFUTED: "refuted", claims_mod.NOT_TESTABLE: "not-testable"}
"""Verdict -> the slug of its badge's CSS class (``ledger-v-<slug>``, ``book/_static/book.css``) and of a row's
``data-verdict`` (what the ledger page's filter, ``book/_static/ledger.js``, selects on)."""

KIND_NAMES = {"claim": "claims of the thesis", "question": "questions of the book"}


def _chapter_title(chapter):
    return "Conclusion" if chapter == "Conclusion" else f"Chapter {chapter}"


def _chapter_slug(chapter):
    return re.sub(r"[^a-z0-9]+", "-", str(chapter).lower()).strip("-")


def by_chapter(records):
    """The records grouped by chapter, chapters in the thesis's order (:data:`ddfilter_lite.claims.CHAPTERS`),
    each group in the records' order: one group, hence one heading, per chapter.

    Examples
    --------
    >>> [(ch, [r["id"] for r in rows]) for ch, rows in by_chapter(
    ...     [{"id": "a", "chapter": "Conclusion"}, {"id": "b", "chapter": "6"}, {"id": "c", "chapter": "Conclusion"}])]
    [('6', ['b']), ('Conclusion', ['a', 'c'])]
    """
    order = list(claims_mod.CHAPTERS)
    groups = {}
    for rec in records:
        groups.setdefault(rec["chapter"], []).append(rec)
    return sorted(groups.items(), key=lambda kv: (order.index(kv[0]) if kv[0] in order else len(order), str(kv[0])))


def _esc(text):
    return html.escape(" ".join(str(text).split()), quote=True)


def _flat(text):
    return " ".join(str(text).split())


def verdict_chart_html(records):
    """The verdict counts per chapter as an HTML/CSS bar chart (no image, no script): one bar per chapter, as
    long as its number of rows relative to the largest chapter, cut into one segment per verdict (its width the
    verdict's share of the chapter), then a legend with the totals of each verdict.

    Every segment carries ``data-verdict`` and ``data-count``; the chapter's row carries ``data-chapter`` and
    ``data-total``, so the chart can be checked against the records.
    """
    groups = by_chapter(records)
    largest = max((len(rows) for _, rows in groups), default=1)
    out = ['<div class="ledger-chart" role="img" aria-label="Verdicts per chapter">']
    for chapter, rows in groups:
        counts = claims_mod.verdict_counts(rows)
        label = "Concl." if chapter == "Conclusion" else f"Ch. {chapter}"
        out.append(f'<div class="ledger-chart-row" data-chapter="{_esc(chapter)}" data-total="{len(rows)}">'
                   f'<span class="ledger-chart-label">{label}</span>'
                   f'<span class="ledger-chart-bar" style="width: {100 * len(rows) / largest:.1f}%">')
        for verdict, n in counts.items():
            if n:
                out.append(f'<span class="ledger-seg ledger-v-{VERDICT_CLASSES[verdict]}" data-verdict="{_esc(verdict)}" '
                           f'data-count="{n}" style="width: {100 * n / len(rows):.1f}%" '
                           f'title="{_esc(_chapter_title(chapter))}: {n} {_esc(verdict)}">{n}</span>')
        out.append(f'</span><span class="ledger-chart-total">{len(rows)}</span></div>')
    totals = claims_mod.verdict_counts(records)
    out.append('<p class="ledger-legend">' + " ".join(
        f'<span class="ledger-badge ledger-v-{VERDICT_CLASSES[v]}">{_esc(v)}</span>&nbsp;{n}'
        for v, n in totals.items()) + "</p>")
    out.append("</div>")
    return "\n".join(out)


def _filter_html(records):
    """The ledger's filter: three selects (chapter, verdict, kind), hidden until ``ledger.js`` runs."""
    def select(name, label, options):
        opts = "".join(f'<option value="{_esc(v)}">{_esc(t)}</option>' for v, t in [("", "all"), *options])
        return (f'<label class="ledger-filter-field">{label} '
                f'<select name="{name}" data-filter="{name}">{opts}</select></label>')

    chapters = [(_chapter_slug(ch), _chapter_title(ch)) for ch, _ in by_chapter(records)]
    verdicts = [(VERDICT_CLASSES[v], v) for v in claims_mod.VERDICTS]
    kinds = [(k, KIND_NAMES[k]) for k in claims_mod.KINDS]
    return ('<form class="ledger-filter" hidden aria-label="Filter the rows">'
            + select("chapter", "Chapter", chapters) + select("verdict", "Verdict", verdicts)
            + select("kind", "Kind", kinds)
            + '<output class="ledger-shown" aria-live="polite"></output></form>')


def _row(rec):
    """One row as a card: raw HTML around MyST paragraphs (so the claim's maths and the link are parsed)."""
    kind = rec.get("kind", "claim")
    verdict = rec["verdict"]
    link = f"{{ref}}`{rec['page']} <{rec['anchor']}>`" if rec.get("anchor") else rec.get("page", "")
    kind_badge = ('<span class="ledger-kind">question of the book</span>' if kind == "question"
                  else '<span class="ledger-kind">claim of the thesis</span>')
    return [f'<div class="ledger-row" data-chapter="{_chapter_slug(rec["chapter"])}" '
            f'data-verdict="{VERDICT_CLASSES[verdict]}" data-kind="{_esc(kind)}" id="ledger-{_chapter_slug(rec["id"])}">',
            f'<p class="ledger-head"><span class="ledger-badge ledger-v-{VERDICT_CLASSES[verdict]}">{_esc(verdict)}</span> '
            f'<span class="ledger-where">{_esc(rec["thesis_location"])}</span> {kind_badge} '
            f'<code class="ledger-id">{_esc(rec["id"])}</code></p>',
            "",
            f"{_label(rec)}{_flat(rec['claim'])}",
            "",
            '<details class="ledger-numbers"><summary>Deciding numbers</summary>',
            "",
            _flat(rec["sentence"]),
            "",
            "</details>",
            "",
            f"*Judged on:* {_flat(stability_text(rec))}. *Computed in* {link}.",
            "",
            "</div>",
            ""]


def coverage_markdown(counts=None):
    """The coverage summary of the ledger page: per chapter with a coverage file (``data/claim_coverage/``), how
    many of its checkable sentences have a row and how many a one-line reason instead. Empty when no chapter has
    a file.

    Parameters
    ----------
    counts : dict, optional
        Chapter -> ``{"sentences", "row", "reason"}`` (:func:`ddfilter_lite.claims.coverage_counts`); default: the
        counts of the coverage files the data folder holds.

    Examples
    --------
    >>> print(coverage_markdown({"2": {"sentences": 3, "row": 2, "reason": 1}}))
    ### Coverage of the thesis's sentences
    <BLANKLINE>
    Each quantitative or comparative sentence of the chapters listed has a row on this page or a one-line reason why it has none (a definition, a citation of another work, history; `data/claim_coverage/`).
    <BLANKLINE>
    | chapter | checkable sentences | with a row | with a reason |
    | --- | --- | --- | --- |
    | Chapter 2 | 3 | 2 (67 %) | 1 |
    <BLANKLINE>
    """
    counts = claims_mod.coverage_counts(claims_mod.load_coverage()) if counts is None else counts
    if not counts:
        return ""
    order = list(claims_mod.CHAPTERS)
    lines = ["### Coverage of the thesis's sentences", "",
             "Each quantitative or comparative sentence of the chapters listed has a row on this page or a one-line "
             "reason why it has none (a definition, a citation of another work, history; `data/claim_coverage/`).", "",
             "| chapter | checkable sentences | with a row | with a reason |", "| --- | --- | --- | --- |"]
    for ch in sorted(counts, key=lambda c: order.index(c) if c in order else len(order)):
        c = counts[ch]
        share = f" ({100 * c['row'] / c['sentences']:.0f} %)" if c["sentences"] else ""
        lines.append(f"| {_chapter_title(ch)} | {c['sentences']} | {c['row']}{share} | {c['reason']} |")
    return "\n".join(lines) + "\n"


def ledger_markdown(records, coverage=None):
    """The Claims ledger page's body.

    A summary first: the verdicts per chapter as a bar chart (:func:`verdict_chart_html`), the two tallies per
    verdict (the thesis's claims, the book's own questions) and the rows whose verdict is unstable. Then a filter
    (chapter, verdict, kind; ``book/_static/ledger.js``) and every row as a card under its chapter's heading (one
    heading per chapter, in the thesis's order): a coloured verdict badge, where the thesis says it, the claim,
    the deciding numbers folded, what it was judged on and a link to where it was judged. Each card carries
    ``data-chapter``, ``data-verdict`` (:data:`VERDICT_CLASSES`) and ``data-kind`` for the filter. The summary
    ends with the coverage of the thesis's sentences (:func:`coverage_markdown`, from ``coverage``, the counts per
    chapter, by default those of the data folder's coverage files).
    """
    tallies = claims_mod.tallies(records)
    n_kind = {k: sum(tallies[k].values()) for k in tallies}
    lines = ["## Summary", "", verdict_chart_html(records), "",
             "| verdict | claims of the thesis | questions of the book |", "| --- | --- | --- |"]
    lines += [f"| {k} | {tallies['claim'][k]} | {tallies['question'][k]} |" for k in claims_mod.VERDICTS]
    lines += [f"| **all** | **{n_kind['claim']}** | **{n_kind['question']}** |", ""]
    shaky = [r for r in records if r.get("stable") is False]
    resampled = sum(r.get("stability") is not None for r in records)
    lines += [f"{resampled} of the {len(records)} rows rest on replicas and were resampled; "
              f"{len(shaky)} of them keep their verdict in fewer than {100 * claims_mod.STABLE_SHARE:.0f} % of the "
              "resamples" + (": " + ", ".join(f"{{ref}}`{r['id']} <{r['anchor']}>`" if r.get("anchor") else r["id"]
                                            for r in shaky) if shaky else "") + ".", ""]
    cov = coverage_markdown(coverage)
    lines += [cov] if cov else []
    lines += [_filter_html(records), ""]
    for chapter, rows in by_chapter(records):
        lines += [f"## {_chapter_title(chapter)}", ""]
        for rec in rows:
            lines += _row(rec)
    return "\n".join(lines) + "\n"
