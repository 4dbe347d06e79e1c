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
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from ddfilter_lite import claims as claims_mod

__all__ = ["ENV_CLAIMS_DIR", "ClaimsPage", "claims_dir", "target", "collect", "ledger_markdown", "judged_summary"]

ENV_CLAIMS_DIR = "DDFILTER_CLAIMS_DIR"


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
    """

    def __init__(self, notebook):
        if notebook not in claims_mod.NOTEBOOKS:
            raise ValueError(f"notebook must be one of {list(claims_mod.NOTEBOOKS)}; got {notebook!r}")
        self.notebook = notebook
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

    def judge(self, claim_id, evidence=None, *, settings=(), context=None):
        """Judge ``claim_id`` on ``evidence`` (see :func:`ddfilter_lite.claims.judge`); returns the Verdict."""
        return self._keep(claims_mod.judge(claim_id, evidence, claims=self.registry, settings=settings,
                                           context=context, page=self.notebook, anchor=target(claim_id)))

    def not_testable(self, claim_id, reason=None):
        """Record that ``claim_id`` cannot be computed here (the registry's reason unless one is given)."""
        return self._keep(claims_mod.not_testable(claim_id, reason, claims=self.registry, page=self.notebook,
                                                  anchor=target(claim_id)))

    def records(self):
        return claims_mod.ledger_records(self.verdicts, self.registry)

    def markdown(self):
        """The page's rows as MyST: one targeted block per claim, in the registry's order."""
        blocks = []
        for rec in self.records():   # the verdict's sentence names the book's settings it depends on
            blocks.append(f"({target(rec['id'])})=\n"
                          f"**{rec['thesis_location']}** ({rec['id']}). {_label(rec)}{_cell(rec['claim'])}\n"
                          f"*Verdict:* **{rec['verdict']}**. {_cell(rec['sentence'])}\n")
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


def ledger_markdown(records):
    """The Claims ledger page's body: counts per verdict, then every row with a link to where it was judged."""
    counts = claims_mod.verdict_counts(records)
    lines = ["| verdict | claims |", "| --- | --- |"]
    lines += [f"| {k} | {n} |" for k, n in counts.items()]
    lines += [f"| **all** | **{len(records)}** |", ""]
    chapter = None
    for rec in records:
        if rec["chapter"] != chapter:
            chapter = rec["chapter"]
            title = "Conclusion" if chapter == "Conclusion" else f"Chapter {chapter}"
            lines += ["", f"## {title}", "", "| thesis | claim | verdict | deciding numbers | computed in |",
                      "| --- | --- | --- | --- | --- |"]
        link = f"{{ref}}`{rec['page']} <{rec['anchor']}>`" if rec.get("anchor") else rec.get("page", "")
        lines.append(f"| {_cell(rec['thesis_location'])} | {_label(rec)}{_cell(rec['claim'])} | **{rec['verdict']}** | "
                     f"{_cell(rec['sentence'])} | {link} |")
    return "\n".join(lines) + "\n"
