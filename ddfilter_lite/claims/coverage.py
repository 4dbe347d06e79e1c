"""The ledger's coverage registry: every quantitative or comparative sentence of the thesis, with its row or a reason.

One file per chapter in ``data/claim_coverage/`` (``ch1.json`` .. ``ch7.json``, ``conclusion.json``), each a JSON
object::

    {"chapter": "4", "description": "...",
     "sentences": [{"section": "4.2.2", "page": 49, "gist": "...", "row": "4.2.2-hankel-rank"},
                   {"section": "4.2.2", "page": 50, "gist": "...", "reason": "a citation of another work's result"}]}

Each entry is one checkable sentence of the thesis: where it is (``section``, ``page``), what it says in the book's
own words (``gist``, never the thesis's sentence copied), and exactly one of ``row`` (the id of the record of
``data/claims.json`` that judges it) or ``reason`` (one line: why it has no row). :func:`load_coverage` reads every
chapter file it finds, so a chapter's file plugs in without code changes; :func:`coverage_problems` checks the files
against the registry (every cited row exists, every record of a covered chapter is cited), :func:`coverage_counts`
counts rows and reasons per chapter for the ledger page, and :func:`copied_runs` finds runs of words a gist shares
with the thesis's text.
"""

from __future__ import annotations

import functools
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from ddfilter_lite import thesis_data
from ddfilter_lite.claims.records import CHAPTERS, ClaimError

__all__ = ["COVERAGE_FOLDER", "CoverageError", "CoverageEntry", "ChapterCoverage", "coverage_file_name",
           "read_coverage_file", "load_coverage", "coverage_problems", "coverage_counts", "copied_runs"]

COVERAGE_FOLDER = "claim_coverage"
"""The folder of the coverage files, inside the thesis data folder (:func:`ddfilter_lite.thesis_data.data_dir`)."""

_ENTRY_KEYS = {"section", "page", "gist", "row", "reason"}
_FILE_KEYS = {"chapter", "description", "sentences"}


class CoverageError(ClaimError):
    """A coverage file is not what the ledger expects; the message names the file and the entry.

    Examples
    --------
    >>> issubclass(CoverageError, ValueError)
    True
    """


@dataclass(frozen=True)
class CoverageEntry:
    """One checkable sentence of the thesis: where, its gist in the book's words, and its row or the reason for none.

    Examples
    --------
    >>> e = CoverageEntry("2.1", 16, "the mean of two readings", row="2.1-average-of-two")
    >>> e.has_row, e.reason is None
    (True, True)
    """

    section: str
    page: int
    gist: str
    row: str | None = None
    reason: str | None = None

    @property
    def has_row(self):
        """Whether a ledger row judges the sentence."""
        return self.row is not None


@dataclass(frozen=True)
class ChapterCoverage:
    """The coverage file of one chapter: its chapter, description, entries and the file it was read from.

    Examples
    --------
    >>> cov = ChapterCoverage("1", "d", (CoverageEntry("1.3", 10, "g", reason="a definition"),), "ch1.json")
    >>> cov.n_rows, cov.n_reasons
    (0, 1)
    """

    chapter: str
    description: str
    entries: tuple
    source: str

    @property
    def n_rows(self):
        """Entries with a row."""
        return sum(e.has_row for e in self.entries)

    @property
    def n_reasons(self):
        """Entries with a reason instead."""
        return len(self.entries) - self.n_rows


def coverage_file_name(chapter):
    """The file name of a chapter's coverage: ``"ch4.json"``, or ``"conclusion.json"`` for the Conclusion.

    Examples
    --------
    >>> coverage_file_name("4"), coverage_file_name("Conclusion")
    ('ch4.json', 'conclusion.json')
    """
    if chapter not in CHAPTERS:
        raise CoverageError(f"chapter {chapter!r} is not one of {list(CHAPTERS)}")
    return "conclusion.json" if chapter == "Conclusion" else f"ch{chapter}.json"


def _entry(raw, where):
    if not isinstance(raw, Mapping):
        raise CoverageError(f"{where} is not an object")
    unknown = sorted(set(raw) - _ENTRY_KEYS)
    if unknown:
        raise CoverageError(f"{where} has unknown field(s) {unknown}; allowed: {sorted(_ENTRY_KEYS)}")
    for key in ("section", "page", "gist"):
        if key not in raw:
            raise CoverageError(f"{where} lacks the field {key!r}")
    if not isinstance(raw["section"], str) or not raw["section"].strip():
        raise CoverageError(f"{where}: section must be a non-empty string; got {raw['section']!r}")
    if not isinstance(raw["page"], int) or isinstance(raw["page"], bool) or raw["page"] < 1:
        raise CoverageError(f"{where}: page must be a positive integer; got {raw['page']!r}")
    if not isinstance(raw["gist"], str) or not raw["gist"].strip():
        raise CoverageError(f"{where}: gist must be a non-empty string")
    has = [k for k in ("row", "reason") if k in raw]
    if len(has) != 1:
        raise CoverageError(f"{where} must have exactly one of 'row' and 'reason'; it has "
                            + (" and ".join(repr(k) for k in has) if has else "neither"))
    value = raw[has[0]]
    if not isinstance(value, str) or not value.strip():
        raise CoverageError(f"{where}: {has[0]} must be a non-empty string; got {value!r}")
    return CoverageEntry(raw["section"], raw["page"], raw["gist"], **{has[0]: value})


def read_coverage_file(path):
    """Read and validate one chapter's coverage file.

    Raises
    ------
    CoverageError
        Naming the file (and the entry, by its index and gist) for invalid JSON, a missing or unknown field, a
        chapter that does not match the file's name, or an entry without exactly one of ``row`` and ``reason``.

    Examples
    --------
    >>> import json, tempfile, pathlib
    >>> with tempfile.TemporaryDirectory() as d:
    ...     p = pathlib.Path(d) / "ch2.json"
    ...     _ = p.write_text(json.dumps({"chapter": "2", "description": "x", "sentences": [
    ...         {"section": "2.1", "page": 16, "gist": "g", "row": "r", "reason": "why"}]}))
    ...     try:
    ...         read_coverage_file(p)
    ...     except CoverageError as exc:
    ...         print(exc)
    ch2.json, entry 0 ('g') must have exactly one of 'row' and 'reason'; it has 'row' and 'reason'
    """
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise CoverageError(f"{path.name} is not valid JSON: {exc}") from None
    if not isinstance(data, Mapping):
        raise CoverageError(f"{path.name} must hold a JSON object")
    missing, unknown = sorted(_FILE_KEYS - set(data)), sorted(set(data) - _FILE_KEYS)
    if missing or unknown:
        raise CoverageError(f"{path.name}: " + "; ".join(
            ([f"lacks {missing}"] if missing else []) + ([f"has unknown field(s) {unknown}"] if unknown else [])))
    chapter = data["chapter"]
    if chapter not in CHAPTERS:
        raise CoverageError(f"{path.name}: chapter {chapter!r} is not one of {list(CHAPTERS)}")
    if coverage_file_name(chapter) != path.name:
        raise CoverageError(f"{path.name}: chapter {chapter!r} belongs in {coverage_file_name(chapter)}")
    if not isinstance(data["description"], str) or not data["description"].strip():
        raise CoverageError(f"{path.name}: description must be a non-empty string")
    if not isinstance(data["sentences"], list) or not data["sentences"]:
        raise CoverageError(f"{path.name}: sentences must be a non-empty list")
    entries = []
    for i, raw in enumerate(data["sentences"]):
        gist = raw.get("gist") if isinstance(raw, Mapping) else None
        where = f"{path.name}, entry {i}" + (f" ({gist[:60]!r})" if isinstance(gist, str) else "")
        entries.append(_entry(raw, where))
    return ChapterCoverage(chapter, data["description"], tuple(entries), path.name)


def load_coverage(folder=None):
    """Every chapter's coverage file found in ``folder`` (default: ``claim_coverage`` in the data folder), as a
    dict chapter -> :class:`ChapterCoverage` in the thesis's chapter order; an empty dict when there is none.

    Raises
    ------
    CoverageError
        For a file whose name is not a chapter's (``ch1.json`` .. ``ch7.json``, ``conclusion.json``), or an invalid
        file (see :func:`read_coverage_file`).

    Examples
    --------
    >>> cov = load_coverage()
    >>> "1" in cov and all(isinstance(c, ChapterCoverage) for c in cov.values())
    True
    """
    folder = Path(folder) if folder is not None else thesis_data.data_dir() / COVERAGE_FOLDER
    if not folder.is_dir():
        return {}
    names = {coverage_file_name(ch): ch for ch in CHAPTERS}
    out = {}
    for path in sorted(folder.glob("*.json")):
        if path.name not in names:
            raise CoverageError(f"{path.name} in {folder}: not a chapter's coverage file (expected one of "
                                f"{sorted(names)})")
        cov = read_coverage_file(path)
        out[cov.chapter] = cov
    return {ch: out[ch] for ch in CHAPTERS if ch in out}


def coverage_problems(coverage, claims):
    """What is wrong between the coverage files and the registry: a cited row that is not registered, and a
    registered record of a covered chapter that no entry of its chapter cites.

    Parameters
    ----------
    coverage : dict
        From :func:`load_coverage`.
    claims : dict
        From :func:`~ddfilter_lite.claims.registry.load_claims`.

    Returns
    -------
    list of str
        Empty when the two agree.

    Examples
    --------
    >>> from ddfilter_lite.claims import load_claims
    >>> cov = {"1": ChapterCoverage("1", "d", (CoverageEntry("1.3", 10, "g", row="no-such-row"),), "ch1.json")}
    >>> problems = coverage_problems(cov, load_claims())
    >>> problems[0]
    "ch1.json, entry 0 ('g'): row 'no-such-row' is not in the registry"
    >>> any("is cited by no entry" in p for p in problems)
    True
    """
    out = []
    for chapter, cov in coverage.items():
        cited = set()
        for i, e in enumerate(cov.entries):
            if e.has_row:
                cited.add(e.row)
                if e.row not in claims:
                    out.append(f"{cov.source}, entry {i} ({e.gist[:60]!r}): row {e.row!r} is not in the registry")
        for c in claims.values():
            if c.chapter == chapter and c.id not in cited:
                out.append(f"{cov.source}: the Chapter {chapter} row {c.id!r} ({c.location}) is cited by no entry")
    return out


def coverage_counts(coverage):
    """Per chapter: the checkable sentences, how many have a row and how many a reason.

    Examples
    --------
    >>> cov = {"2": ChapterCoverage("2", "d", (CoverageEntry("2.1", 16, "g", row="r"),
    ...                                        CoverageEntry("2.1", 16, "h", reason="a definition")), "ch2.json")}
    >>> coverage_counts(cov)
    {'2': {'sentences': 2, 'row': 1, 'reason': 1}}
    """
    return {ch: {"sentences": len(c.entries), "row": c.n_rows, "reason": c.n_reasons} for ch, c in coverage.items()}


def _words(text):
    return re.findall(r"[a-z0-9]+", text.lower())


def copied_runs(gist, text, n=8):
    """The runs of ``n`` consecutive words that ``gist`` shares with ``text`` (case and punctuation ignored).

    Examples
    --------
    >>> copied_runs("the filter fails as soon as that rate of change changes", "...the filter fails as soon "
    ...             "as that rate of change changes.", n=8)[:1]
    ['the filter fails as soon as that rate']
    >>> copied_runs("a fixed rate breaks once the rate moves", "the filter fails as soon as that rate changes")
    []
    """
    g = _words(gist)
    if len(g) < n:
        return []
    grams = _grams(text, int(n))
    return [" ".join(g[i:i + n]) for i in range(len(g) - n + 1) if tuple(g[i:i + n]) in grams]


@functools.lru_cache(maxsize=4)
def _grams(text, n):
    """The runs of ``n`` consecutive words of ``text``: made once per text (a whole thesis is checked
    against every gist)."""
    t = _words(text)
    return frozenset(tuple(t[i:i + n]) for i in range(len(t) - n + 1))
