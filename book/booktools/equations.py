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
          "errata": "erratum-eq-3-12a",      # erratum: its row on the errata page (erratum_target)
          "used_on": ["ch03_kalman"]}]}      # notebooks (stems) where the equation is used

:func:`problems` lists every way the files break the schema (the registry test asserts it is
empty); :func:`load` returns the entries by number. The errata page renders every *erratum*
entry under its MyST target :func:`erratum_target` (``erratum-eq-3-12a``; the chapter pages
already use ``eq-3-1`` for their key equations) with the evidence its test records, computed
when the page is built (:func:`errata_markdown`), and the appendix page "The thesis's
equations" is :func:`appendix_markdown`.
"""

from __future__ import annotations

import ast
import functools
import importlib
import json
import os
import re
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from pathlib import Path

from ddfilter_lite import thesis_data

__all__ = ["STATUSES", "CHECKED", "FIELDS", "CHAPTER_FILES", "EquationCheckError", "erratum_target", "thesis_numbers",
           "chapter_files", "load", "problems", "status_counts", "run_tests", "require_passed", "errata_markdown",
           "appendix_markdown", "glue_counts"]

STATUSES = ("implemented", "checked-symbolically", "checked-numerically", "erratum", "definition")
# the statuses that count as checked against an independent truth (the issue asks for >= 60 %)
CHECKED = ("implemented", "checked-symbolically", "checked-numerically")
FIELDS = ("number", "section", "latex", "status", "function", "test", "reason", "follows", "corrected_latex",
          "errata", "used_on")
CHAPTER_FILES = tuple(f"ch0{c}" for c in "34567")

_REPO = Path(__file__).resolve().parents[2]


def erratum_target(number):
    """The MyST target of an erratum's row on the errata page (``3.12a`` -> ``erratum-eq-3-12a``).

    Examples
    --------
    >>> erratum_target("3.12a")
    'erratum-eq-3-12a'
    """
    return "erratum-eq-" + re.sub(r"[^a-z0-9]+", "-", str(number).lower()).strip("-")


def _erratum_anchor(e, hand_written=()):
    """The errata row an entry links to: its ``errata`` field when written by hand on the page, else its own target.

    ``eq-3-12a`` (the spelling of the schema's first version) is read as ``erratum-eq-3-12a``.
    """
    anchor = e.get("errata")
    return anchor if anchor in hand_written else erratum_target(e["number"])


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
    """Whether ``module.name`` imports as a callable its module exports (so the reference documents it)."""
    module, _, name = dotted.rpartition(".")
    try:
        mod = importlib.import_module(module)
    except ImportError:
        return False
    return callable(getattr(mod, name, None)) and name in getattr(mod, "__all__", ())


@functools.cache
def _parsed(file, mtime_ns):   # the modification time keys the cache: an edited test file is read again
    return ast.parse(Path(file).read_text(encoding="utf-8")).body


def _test_exists(node, root):
    """Whether ``tests/x.py::name`` (or ``::Class::name``, a ``[param]`` suffix allowed) is defined in the file."""
    path, _, rest = node.partition("::")
    names = [re.sub(r"\[.*\]$", "", n) for n in rest.split("::")] if rest else []
    file = root / path
    if not names or not file.is_file() or not path.startswith("tests/"):
        return False
    scope = _parsed(str(file.resolve()), file.stat().st_mtime_ns)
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
    ``errata`` anchor is the entry's own :func:`erratum_target` (rendered by the errata page from the
    registry; ``eq-3-12a`` is read as the same) or a target written in the errata notebook, and
    that ``used_on`` names notebooks.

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
                out.append(f"{where}: function {e['function']!r} does not import as a callable of ddfilter_lite "
                           "listed in its module's __all__")
            if status == "erratum":
                if not str(e.get("corrected_latex", "")).strip():
                    out.append(f"{where}: an erratum needs its 'corrected_latex'")
                anchor = e.get("errata")
                own = (erratum_target(number), erratum_target(number).removeprefix("erratum-"))
                if anchor not in own and anchor not in errata_targets:
                    out.append(f"{where}: errata anchor {anchor!r} is neither {own[0]!r} (rendered from "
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


class EquationCheckError(RuntimeError):
    """A test that decides an equation's status did not pass (or did not run) when the page was built."""


def _outcome(case):
    if case.find("failure") is not None or case.find("error") is not None:
        return "failed"
    return "skipped" if case.find("skipped") is not None else "passed"


def run_tests(nodes, root=None, timeout=1800):
    """Run the pytest ``nodes`` in one process and return what each did.

    Parameters
    ----------
    nodes : iterable of str
        Node ids as the registry names them (``tests/test_x.py::test_y``); a parametrized test
        named without brackets passes when every case passes.
    root : path, optional
        The repository (default this checkout).
    timeout : float
        Seconds before the run is stopped.

    Returns
    -------
    dict
        ``{node: {"outcome": "passed" | "failed" | "skipped" | "not run", "properties": {...}}}``,
        the properties being what the test recorded with pytest's ``record_property``.

    Examples
    --------
    >>> run_tests([])
    {}
    """
    nodes = sorted(set(nodes))
    if not nodes:
        return {}
    root = Path(root) if root else _REPO
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "junit.xml"
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-o", "junit_family=xunit1",
               f"--junitxml={xml}", *nodes]
        # the tests run as ./run test runs them: none of the build's variables (figure folder, notebook name)
        # (nor those of a pytest run this page may be built in: the book's own test builds it)
        env = {k: v for k, v in os.environ.items()
               if not (k.startswith(("DDFILTER_", "PYTEST_XDIST", "PYTEST_CURRENT")) and k != "DDFILTER_DATA_DIR")}
        proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=timeout, check=False, env=env)
        if not xml.is_file():
            raise EquationCheckError(f"pytest wrote no report (exit {proc.returncode}): {proc.stdout[-2000:]}")
        cases = list(ET.parse(xml).iter("testcase"))
    found = {}
    for case in cases:
        module = case.get("classname", "").split(".")
        # classname is "tests.test_x" (or "tests.test_x.TestClass"): the file is the part naming a test module
        i = max(j for j, part in enumerate(module) if part.startswith("test_") or j == 0)
        node = "/".join(module[: i + 1]) + ".py::" + "::".join(module[i + 1:] + [case.get("name").split("[")[0]])
        rec = found.setdefault(node, {"outcome": "passed", "properties": {}})
        if _outcome(case) != "passed":
            rec["outcome"] = _outcome(case)
        rec["properties"].update({p.get("name"): p.get("value") for p in case.iter("property")})
    return {n: found.get(n, {"outcome": "not run", "properties": {}}) for n in nodes}


def require_passed(results):
    """Raise :class:`EquationCheckError` naming every node of ``results`` that did not pass.

    Examples
    --------
    >>> require_passed({"tests/t.py::test_a": {"outcome": "passed", "properties": {}}})
    >>> require_passed({"tests/t.py::test_a": {"outcome": "failed", "properties": {}}})
    Traceback (most recent call last):
        ...
    booktools.equations.EquationCheckError: equation checks that did not pass: tests/t.py::test_a (failed)
    """
    bad = [f"{n} ({r['outcome']})" for n, r in results.items() if r["outcome"] != "passed"]
    if bad:
        raise EquationCheckError("equation checks that did not pass: " + ", ".join(bad))


def _sort_key(number):
    c, n, letter = re.fullmatch(r"(\d)\.(\d+)([a-z]?)", number).groups()
    return int(c), int(n), letter


def _escape(text):
    return re.sub(r"([\\`*_\[\]<>|#])", r"\\\1", text)


def _text(value):
    """Registry prose as MyST text: the characters Markdown would read as markup escaped."""
    return _escape(" ".join(str(value).split()))


_LABEL = re.compile(r"\s*(?:\\quad\s*)?(?:\(\d\.\d+[a-z]?\)|\\tag\{\d\.\d+[a-z]?\})\s*$")


def _prose(value):
    """Registry prose with the test names it mentions as code (so a table cell can wrap them)."""
    parts = re.split(r"((?:tests/\S+::)?\btest_\w+)", " ".join(str(value).split()))
    return "".join(f"`{p}`" if i % 2 else _escape(p) for i, p in enumerate(parts))


def _sentence(value):
    """Registry prose as a sentence: first letter capitalized, a full stop at the end."""
    text = _prose(value)
    return (text[:1].upper() + text[1:] + ("" if text.endswith(".") else ".")) if text else ""


def _math(latex, inline=False):
    """A printed display as MathJax takes it: its own number, stray row separators dropped; in a table, bars as \\vert."""
    latex = _LABEL.sub("", " ".join(str(latex).split()))
    if "\\begin" not in latex:
        latex = latex.replace("&", "")
    if inline:
        latex = latex.replace("\\|", "\\Vert ").replace("|", "\\vert ")
        return f"${latex}$"
    return f"$$\n{latex}\n$$"


def _wide(display):
    """A display transcribed as the thesis prints it, in a box that scrolls sideways when it is wider than the
    column (class ``wide-display``, ``book/_static/book.css``): the transcription is not split by hand."""
    return f"```{{container}} wide-display\n{display}\n```"


def _number(value):
    try:
        x = float(value)
    except (TypeError, ValueError):
        return _text(value)
    return f"{x:.3g}" if x == 0 or 1e-3 <= abs(x) < 1e4 else f"{x:.2e}"


def errata_markdown(entries=None, results=None, numbers=None):
    """The errata page's section of numbered equations whose printed form fails its check.

    Every *erratum* entry of the registry, by chapter, under its :func:`erratum_target` (the
    appendix links there): the printed and corrected forms, the reason, and the evidence, the
    numbers its test recorded, from running the tests now (:func:`run_tests`).

    Raises
    ------
    EquationCheckError
        When an erratum's test does not pass: its evidence is missing.
    """
    entries = load() if entries is None else entries
    numbers = thesis_numbers() if numbers is None else numbers
    errata = sorted((e for e in entries.values() if e["status"] == "erratum"), key=lambda e: _sort_key(e["number"]))
    results = run_tests([e["test"] for e in errata]) if results is None else results
    require_passed({e["test"]: results.get(e["test"], {"outcome": "not run"}) for e in errata})
    blocks, chapter = [], None
    for e in errata:
        if numbers[e["number"]]["chapter"] != chapter:
            chapter = numbers[e["number"]]["chapter"]
            blocks.append(f"### Chapter {chapter}\n")
        props = results[e["test"]]["properties"]
        evidence = "; ".join(f"{_text(k.replace('_', ' '))} = {_number(v)}" for k, v in props.items())
        blocks.append(
            f"({erratum_target(e['number'])})=\n"
            f"**Eq. ({e['number']})**, Sec. {e['section']}. {_sentence(e.get('reason', ''))}\n\n"
            f"As printed:\n\n{_wide(_math(e['latex']))}\n\nThe form that holds:\n\n{_wide(_math(e['corrected_latex']))}\n\n"
            f"*Evidence, computed when this page was built:* the test `{e['test']}` passed"
            + (f"; it recorded {evidence}." if evidence else ".") + "\n")
    return "\n".join(blocks)


def _checked_by(e):
    parts = []
    if e.get("function"):
        parts.append(f"{{py:func}}`~{e['function']}`")
    if e.get("test"):
        parts.append(f"`{e['test'].removeprefix('tests/')}`")
    if e["status"] == "definition" or (e.get("reason") and e["status"] != "erratum"):
        parts.append(_prose(e.get("reason", "")))
    if e.get("follows"):
        parts.append(f"(the check follows the {e['follows']})")
    return "; ".join(parts)


def appendix_markdown(entries=None, numbers=None, results=None):
    """The appendix page "The thesis's equations": counts per status, then each chapter's table and displays.

    Each row of a chapter's table: the number, its section, the status (an erratum links to its
    row on the errata page), what checks it (function, test, reason) and the chapter pages that
    cite it. Below the table, the chapter's equations as printed, each display under its own
    number. With ``results`` (from :func:`run_tests`) every test the entries name is required
    to have passed.
    """
    entries = load() if entries is None else entries
    numbers = thesis_numbers() if numbers is None else numbers
    if results is not None:
        require_passed({e["test"]: results.get(e["test"], {"outcome": "not run"})
                        for e in entries.values() if e.get("test")})
    hand_written = _errata_targets(_REPO)
    counts = status_counts(entries)
    lines = ["| status | equations |", "| --- | --- |"]
    lines += [f"| {s} | {n} |" for s, n in counts.items()]
    lines += [f"| **all** | **{len(entries)}** |", ""]
    missing = [n for n in numbers if n not in entries]
    if missing:
        lines += [f"Not yet registered: {len(missing)} numbered equations ({', '.join(missing[:10])}"
                  + (", ..." if len(missing) > 10 else "") + ").", ""]
    by_chapter = {}
    for number in sorted(entries, key=_sort_key):
        by_chapter.setdefault(numbers[number]["chapter"], []).append(entries[number])
    for chapter, rows in by_chapter.items():
        lines += ["", f"(equations-chapter-{chapter})=", f"## Chapter {chapter}", "",
                  "| Eq. | Sec. | status | checked by | cited on |", "| --- | --- | --- | --- | --- |"]
        displays = []
        for e in rows:
            number, status = e["number"], e["status"]
            if status == "erratum":
                status = f"{{ref}}`erratum <{_erratum_anchor(e, hand_written)}>`"
            used = ", ".join(f"{{doc}}`{nb} </notebooks/{nb}>`" for nb in e.get("used_on", []))
            lines.append(f"| ({number}) | {e['section']} | {status} | {_checked_by(e)} | {used} |")
            body = _math(e["latex"])[3:-3].strip()   # Sphinx wraps a display with rows in split: no \\tag
            displays.append(_wide(f"$$\n{body} \\qquad \\text{{({number})}}\n$$") if body
                            else f"({number}) is not in the transcription of the thesis.")
        lines += ["", f"### Chapter {chapter} as printed", "", *("\n\n".join(displays).split("\n")), ""]
    return "\n".join(lines) + "\n"


def glue_counts(entries=None):
    """Glue the counts (myst-nb) for the appendix's prose, and return them.

    Names: ``equations-<status>`` per status, ``equations-all`` (entries), ``equations-checked``
    (implemented or checked), ``equations-checked-percent`` and ``equations-numbers`` (numbered
    equations of the thesis's Chapters 3-7).

    Examples
    --------
    >>> glue_counts({"3.1a": {"status": "erratum"}})["equations-erratum"]
    1
    """
    entries = load() if entries is None else entries
    counts = status_counts(entries)
    checked = sum(counts[s] for s in CHECKED)
    out = {f"equations-{s}": n for s, n in counts.items()}
    out.update({"equations-all": len(entries), "equations-checked": checked,
                "equations-checked-percent": round(100 * checked / len(entries)) if entries else 0,
                "equations-numbers": len(thesis_numbers())})
    try:
        from myst_nb import glue
    except ImportError:   # outside Jupyter Book's stack: nothing to glue into
        return out
    for name, value in out.items():
        try:
            glue(name, value, display=False)
        except Exception:     # no IPython kernel (plain Python): glue has nowhere to go
            break
    return out
