"""Chapter 1: the historical review of Table 1.1, checked against the thesis's bibliography.

Table 1.1 of the thesis (after Chen, 2003) lists landmark solutions of the stochastic
filtering problem with their year, the reference that introduced them, the method, the
kind of solution (exact or approximate) and its scope. ``data/ch01_history.json`` holds
the table as printed, the bibliography entries its reference numbers point to, and the
milestones of Sections 1.2-1.4. :func:`check_history` compares the three and reports
every disagreement (a reference number that names another work, a year the reference
does not carry, rows out of chronological order). The timeline that draws them
(Fig. 1.1) belongs to the book's tooling, ``booktools.chapters.ch01``.
"""

from __future__ import annotations

import unicodedata
from dataclasses import dataclass

from ddfilter_lite import thesis_data

__all__ = ["TableRow", "HistoryIssue", "table_1_1", "check_history", "scope_class"]

@dataclass(frozen=True)
class TableRow:
    """One row of Table 1.1 as printed.

    Attributes
    ----------
    authors : str
    year : int
    ref : int
        The bibliography number the row cites.
    method, solution, comment : str
        The method, the kind of solution (``"exact ..."`` or approximate) and its scope.

    Examples
    --------
    >>> row = TableRow("Kalman", 1960, 1, "Kalman filter", "exact", "linear, non-stationary")
    >>> row.exact, scope_class(row)
    (True, 'linear, non-stationary')
    """

    authors: str
    year: int
    ref: int
    method: str
    solution: str
    comment: str

    @property
    def exact(self):
        """Whether the row's solution is exact (its ``solution`` starts with ``"exact"``)."""
        return self.solution.startswith("exact")


@dataclass(frozen=True)
class HistoryIssue:
    """A disagreement between Table 1.1 (or the text) and the bibliography.

    Attributes
    ----------
    where : str
        The row or milestone concerned.
    kind : str
        ``"reference"``, ``"year"`` or ``"order"``.
    detail : str
        What disagrees.

    Examples
    --------
    A synthetic table whose second row is out of order and carries a year its reference does not:

    >>> data = {"bibliography": {"1": {"authors": ["Kalman"], "year": 1960}, "2": {"authors": ["Wiener"], "year": 1949}},
    ...         "table_1_1": [{"authors": "Kalman", "year": 1960, "ref": 1, "method": "Kalman filter",
    ...                        "solution": "exact", "comment": "linear, non-stationary"},
    ...                       {"authors": "Wiener", "year": 1942, "ref": 2, "method": "Wiener filter",
    ...                        "solution": "exact", "comment": "linear, stationary"}]}
    >>> for issue in check_history(data):
    ...     print(issue.kind, "|", issue.where, "|", issue.detail)
    year | Wiener (1942) [2] | the table says 1942, reference [2] is from 1949
    order | Wiener (1942) | listed after Kalman (1960) in a chronological table
    """

    where: str
    kind: str      # "reference", "year" or "order"
    detail: str


def _fold(text):
    return unicodedata.normalize("NFKD", text).encode("ascii", "ignore").decode().lower()


def table_1_1():
    """The rows of Table 1.1, in the printed order, as a list of :class:`TableRow`.

    Examples
    --------
    >>> rows = table_1_1()
    >>> all(isinstance(r, TableRow) for r in rows), len(rows) > 0
    (True, True)
    """
    return [TableRow(**row) for row in thesis_data.load("ch01_history")["table_1_1"]]


def scope_class(row):
    """The scope of a :class:`TableRow`, read off its comment, as a str.

    ``"nonlinear"`` when the comment starts with "nonlinear", ``"linear, non-stationary"``
    when it mentions "non-stationary" (LQG included), else ``"linear, stationary"``.

    Examples
    --------
    >>> scope_class(TableRow("Kalman", 1960, 1, "Kalman filter", "exact", "linear, non-stationary"))
    'linear, non-stationary'
    >>> scope_class(TableRow("X", 1970, 3, "EKF", "approximate", "nonlinear, non-Gaussian"))
    'nonlinear'
    """
    comment = row.comment.lower()
    if comment.startswith("nonlinear"):
        return "nonlinear"
    if "non-stationary" in comment:
        return "linear, non-stationary"
    return "linear, stationary"


def check_history(data=None):
    """Every disagreement of Table 1.1 and the milestones with the bibliography.

    A row's reference must be a work by its first author, carrying the row's year; rows
    must be in chronological order (the table is called chronological); a milestone's year
    must be its reference's year.

    Parameters
    ----------
    data : dict, optional
        The content of ``data/ch01_history.json`` (default: loaded with
        :func:`ddfilter_lite.thesis_data.load`).

    Returns
    -------
    list of HistoryIssue
        Empty when everything agrees.

    Examples
    --------
    >>> data = {"bibliography": {"1": {"authors": ["Kalman"], "year": 1960}, "2": {"authors": ["Wiener"], "year": 1949}},
    ...         "table_1_1": [{"authors": "Kalman", "year": 1960, "ref": 1, "method": "Kalman filter",
    ...                        "solution": "exact", "comment": "linear, non-stationary"},
    ...                       {"authors": "Wiener", "year": 1942, "ref": 2, "method": "Wiener filter",
    ...                        "solution": "exact", "comment": "linear, stationary"}]}
    >>> [(i.kind, i.where) for i in check_history(data)]
    [('year', 'Wiener (1942) [2]'), ('order', 'Wiener (1942)')]
    >>> data["table_1_1"] = data["table_1_1"][::-1]
    >>> data["table_1_1"][0]["year"] = 1949
    >>> check_history(data)
    []
    """
    data = data or thesis_data.load("ch01_history")
    bib = {int(k): v for k, v in data["bibliography"].items()}
    rows = [TableRow(**row) for row in data["table_1_1"]]
    issues = []
    for row in rows:
        where = f"{row.authors} ({row.year}) [{row.ref}]"
        entry = bib.get(row.ref)
        if entry is None:
            issues.append(HistoryIssue(where, "reference", f"[{row.ref}] is not in the transcribed bibliography"))
            continue
        first = _fold(row.authors.split("&")[0].split(",")[0].strip())
        if first not in {_fold(a) for a in entry["authors"]}:
            right = [k for k, v in bib.items() if first in {_fold(a) for a in v["authors"]} and v["year"] == row.year]
            hint = f"; the work meant is [{right[0]}] ({', '.join(bib[right[0]]['authors'])} {bib[right[0]]['year']})" if right else ""
            issues.append(HistoryIssue(where, "reference", f"[{row.ref}] is {', '.join(entry['authors'])} ({entry['year']}), "
                                                           f"not {row.authors}{hint}"))
        elif entry["year"] != row.year:
            issues.append(HistoryIssue(where, "year", f"the table says {row.year}, reference [{row.ref}] is from {entry['year']}"))
    for before, after in zip(rows, rows[1:]):
        if after.year < before.year:
            issues.append(HistoryIssue(f"{after.authors} ({after.year})", "order",
                                       f"listed after {before.authors} ({before.year}) in a chronological table"))
    for m in data.get("milestones", []):
        if m.get("ref") is not None and m["ref"] in bib and bib[m["ref"]]["year"] != m["year"]:
            issues.append(HistoryIssue(f"Sec. {m['section']}: {m['event']}", "year",
                                       f"the text says {m['year']}, reference [{m['ref']}] is from {bib[m['ref']]['year']}"))
    return issues
