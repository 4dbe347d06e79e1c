"""The equation ledger: every numbered equation of the thesis's Chapters 3-7 with what the book did with it.

Two kinds of data file (in ``data/``, read through :func:`ddfilter_lite.thesis_data.data_dir`):

* ``thesis_equation_numbers.json``: the numbers as the thesis's text prints them, with section and
  display line, written by :mod:`booktools.equation_numbers` from the transcription;
* ``equations/ch03.json`` ... ``equations/ch07.json``: one entry per number, schema::

      {"source": "...",
       "equations": [
         {"number": "3.12a",                 # as in thesis_equation_numbers.json
          "section": "3.1.4",                # as in thesis_equation_numbers.json
          "latex": "...",                    # the printed form: a verbatim piece of the display line
          "status": "checked-symbolically",  # one of STATUSES
          "function": "ddfilter_lite.m.f",   # implemented: the package function computing it
          "test": "tests/test_equations_ch03.py::test_eq_3_12a",   # every status but definition
          "reason": "one line",              # definition: why nothing is checked (optional otherwise)
          "follows": "text",                 # where text and equation disagree: which one the check follows
          "corrected_latex": "...",          # erratum: the form that holds
          "errata": "eq-3-12a",              # erratum: its row on the errata page
          "used_on": ["ch03_kalman"]}]}      # notebooks (stems) where the equation is used

:func:`problems` lists every way the files break the schema (the registry test asserts it is
empty); :func:`load` returns the entries by number. The errata page renders every *erratum*
entry under its MyST target :func:`target` (``eq-3-12a``) with the evidence its test records
(:func:`erratum_rows`), and the appendix page "The thesis's equations" is
:func:`appendix_markdown`.
"""

from __future__ import annotations

import ast
import importlib
import json
import re
from pathlib import Path

from ddfilter_lite import thesis_data

__all__ = ["STATUSES", "CHECKED", "FIELDS", "CHAPTER_FILES", "target", "thesis_numbers", "chapter_files",
           "load", "problems", "status_counts"]

STATUSES = ("implemented", "checked-symbolically", "checked-numerically", "erratum", "definition")
# the statuses that count as checked against an independent truth (the issue asks for >= 60 %)
CHECKED = ("implemented", "checked-symbolically", "checked-numerically")
FIELDS = ("number", "section", "latex", "status", "function", "test", "reason", "follows", "corrected_latex",
          "errata", "used_on")
CHAPTER_FILES = tuple(f"ch0{c}" for c in "34567")

_REPO = Path(__file__).resolve().parents[2]


def target(number):
    """The MyST target of an equation's row: ``eq-`` and the number with ``.`` as ``-`` (``3.12a`` -> ``eq-3-12a``).

    Examples
    --------
    >>> target("3.12a")
    'eq-3-12a'
    """
    return "eq-" + re.sub(r"[^a-z0-9]+", "-", str(number).lower()).strip("-")


def thesis_numbers():
    """The thesis's numbered equations, ``{number: record}`` in the order of the text.

    Examples
    --------
    >>> numbers = thesis_numbers()
    >>> len(numbers), numbers["3.7"]["section"]
    (349, '3.1.3')
    """
    data = thesis_data.load("thesis_equation_numbers")
    return {rec["number"]: rec for rec in data["equations"]}


def chapter_files(folder=None):
    """The registry files present, ``{stem: path}`` (``"ch03"``: ``data/equations/ch03.json``)."""
    folder = Path(folder) if folder else thesis_data.data_dir() / "equations"
    return {stem: folder / f"{stem}.json" for stem in CHAPTER_FILES if (folder / f"{stem}.json").is_file()}


def _read(path):
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def load(folder=None):
    """Every registry entry, ``{number: entry}`` with the entry's ``file`` added, across the files present.

    Raises
    ------
    ValueError
        When a number has entries in two places (:func:`problems` lists every other defect).

    Examples
    --------
    >>> all(e["status"] in STATUSES and e["file"] in CHAPTER_FILES for e in load().values())
    True
    """
    out = {}
    for stem, path in chapter_files(folder).items():
        for entry in _read(path)["equations"]:
            number = entry.get("number")
            if number in out:
                raise ValueError(f"equation ({number}) has entries in {out[number]['file']} and {stem}")
            out[number] = {**entry, "file": stem}
    return out


def _collapse(text):
    return re.sub(r"\s+", " ", str(text)).strip()


def _importable(dotted):
    parts = dotted.split(".")
    for i in range(len(parts) - 1, 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for name in parts[i:]:
                obj = getattr(obj, name)
        except AttributeError:
            return False
        return callable(obj)
    return False


def _test_exists(node, root):
    """Whether ``tests/x.py::name`` (or ``::Class::name``, a ``[param]`` suffix allowed) is defined in the file."""
    path, _, rest = node.partition("::")
    names = [re.sub(r"\[.*\]$", "", n) for n in rest.split("::")] if rest else []
    file = root / path
    if not names or not file.is_file() or not path.startswith("tests/"):
        return False
    scope = ast.parse(file.read_text(encoding="utf-8")).body
    for name in names:
        found = [n for n in scope if isinstance(n, ast.FunctionDef | ast.ClassDef) and n.name == name]
        if not found:
            return False
        scope = found[0].body
    return True


def _errata_targets(root):
    """The MyST targets written by hand in the errata notebook's markdown cells."""
    path = root / "notebooks" / "errata.ipynb"
    if not path.is_file():
        return set()
    nb = _read(path)
    text = "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")
    return set(re.findall(r"^\(([A-Za-z0-9_-]+)\)=\s*$", text, flags=re.M))


def problems(folder=None, root=None):
    """Every defect of the registry files present, as sentences naming the file and the number.

    Checked: the file's shape and ``source``; each entry's number (a thesis number of the file's
    chapter, once across all files), section (as in the numbers file), latex (a verbatim piece of
    the printed display, whitespace collapsed), status (one of :data:`STATUSES`; ``unchecked`` is
    named as such), the fields each status requires, that every ``function`` imports and is
    callable, that every ``test`` node is defined in its file (read by AST, not run), that every
    ``errata`` anchor is the entry's own :func:`target` (rendered by the errata page from the
    registry) or a target written in the errata notebook, and that ``used_on`` names notebooks.

    Parameters
    ----------
    folder : path, optional
        The registry folder (default ``data/equations``).
    root : path, optional
        The repository (where ``tests/`` and ``notebooks/`` are); default this checkout.

    Returns
    -------
    list of str
        Empty when the registry is sound.

    Examples
    --------
    >>> problems()
    []
    """
    root = Path(root) if root else _REPO
    numbers = thesis_numbers()
    notebooks = {p.stem for p in (root / "notebooks").glob("*.ipynb")}
    errata_targets = _errata_targets(root)
    out, seen = [], {}
    for stem, path in chapter_files(folder).items():
        data = _read(path)
        if not isinstance(data, dict) or set(data) != {"source", "equations"} or not data.get("source"):
            out.append(f"{stem}: the file must hold exactly 'source' (non-empty) and 'equations'")
            continue
        chapter = str(int(stem[2:]))
        for i, e in enumerate(data["equations"]):
            number = e.get("number")
            where = f"{stem} ({number})" if number else f"{stem} entry {i}"
            extra = set(e) - set(FIELDS)
            if extra:
                out.append(f"{where}: unknown fields {sorted(extra)}")
            if number not in numbers:
                out.append(f"{where}: not a numbered equation of the thesis")
                continue
            if numbers[number]["chapter"] != int(chapter):
                out.append(f"{where}: belongs to chapter {numbers[number]['chapter']}, not to {stem}")
            if number in seen:
                out.append(f"{where}: a second entry (the first is in {seen[number]})")
            seen[number] = stem
            printed = numbers[number]
            if e.get("section") != printed["section"]:
                out.append(f"{where}: section {e.get('section')!r}, the thesis has {printed['section']!r}")
            latex = _collapse(e.get("latex", ""))
            if not latex or latex not in _collapse(printed["latex"]):
                out.append(f"{where}: latex is not a verbatim piece of the printed display")
            status = e.get("status")
            if status == "unchecked":
                out.append(f"{where}: status 'unchecked' (every equation needs a computed status)")
                continue
            if status not in STATUSES:
                out.append(f"{where}: status {status!r} is not one of {list(STATUSES)}")
                continue
            if status == "definition":
                if not str(e.get("reason", "")).strip():
                    out.append(f"{where}: a definition needs a one-line 'reason'")
            elif not e.get("test"):
                out.append(f"{where}: status {status} needs a 'test' (a pytest node id)")
            if e.get("test") and not _test_exists(e["test"], root):
                out.append(f"{where}: test {e['test']!r} is not defined")
            if status == "implemented" and not e.get("function"):
                out.append(f"{where}: an implemented equation needs its 'function'")
            if e.get("function") and not (e["function"].startswith("ddfilter_lite.") and _importable(e["function"])):
                out.append(f"{where}: function {e['function']!r} does not import as a callable of ddfilter_lite")
            if status == "erratum":
                if not str(e.get("corrected_latex", "")).strip():
                    out.append(f"{where}: an erratum needs its 'corrected_latex'")
                anchor = e.get("errata")
                if anchor != target(number) and anchor not in errata_targets:
                    out.append(f"{where}: errata anchor {anchor!r} is neither {target(number)!r} (rendered from "
                               "the registry) nor a target of notebooks/errata.ipynb")
            if "follows" in e and e["follows"] not in ("text", "equation"):
                out.append(f"{where}: 'follows' must be 'text' or 'equation'")
            used = e.get("used_on", [])
            if not isinstance(used, list) or any(u not in notebooks for u in used):
                out.append(f"{where}: used_on {used!r} names no notebook of notebooks/")
    return out


def status_counts(entries=None):
    """How many entries have each status, ``{status: n}`` in the order of :data:`STATUSES`.

    Examples
    --------
    >>> sum(status_counts({"1": {"status": "erratum"}, "2": {"status": "erratum"}}).values())
    2
    """
    entries = load() if entries is None else entries
    return {s: sum(e["status"] == s for e in entries.values()) for s in STATUSES}
