"""The equation ledger's registry: every numbered equation of Chapters 3-7 has one sound entry.

The thesis's numbers come from ``data/thesis_equation_numbers.json`` (extracted from the text
transcription by ``booktools.equation_numbers``), never from the package. The schema and its
checks are :func:`booktools.equations.problems`.
"""

import json
import re

import pytest

from booktools import equation_numbers, equations
from ddfilter_lite import thesis_data

NUMBERS = equations.thesis_numbers()


def test_the_numbers_file_holds_chapters_3_to_7_in_order_without_gaps():
    data = thesis_data.load("thesis_equation_numbers")
    recs = data["equations"]
    assert [r["number"] for r in recs] == list(NUMBERS)            # no number twice
    assert {r["chapter"] for r in recs} == {3, 4, 5, 6, 7}
    assert data["counts"] == {c: sum(r["chapter"] == int(c) for r in recs) for c in "34567"}
    equation_numbers._check_sequence(list(NUMBERS))                   # text order, no skipped number
    for r in recs:
        assert r["section"].split(".")[0] == str(r["chapter"]), r
        assert re.search(r"\(" + re.escape(r["number"]) + r"\)|\\tag\{" + re.escape(r["number"]) + "}", r["latex"]), r


def test_the_extractor_takes_labels_and_skips_references():
    text = ("CHAPTER 3\n3.1 A section\n"
            "$$\\begin{cases} x = 1 & (3.1a) \\\\ y = 2 & (3.1b) \\end{cases}$$\n"
            "$$z \\stackrel{(3.1a)}{=} 1 \\quad (3.2)$$\n3.1.1 Sub\n$$w = 0 \\tag{3.3}$$\n$$(3.4)$$\n")
    got = [(r["number"], r["section"]) for r in equation_numbers.extract(text)]
    assert got == [("3.1a", "3.1"), ("3.1b", "3.1"), ("3.2", "3.1"), ("3.3", "3.1.1"), ("3.4", "3.1.1")]
    with pytest.raises(ValueError, match="skips equation numbers"):
        equation_numbers.extract("CHAPTER 3\n$$x \\quad (3.1)$$\n$$y \\quad (3.3)$$\n")
    with pytest.raises(ValueError, match="labelled twice"):
        equation_numbers.extract("CHAPTER 3\n$$x \\quad (3.1)$$\n$$y \\quad (3.1)$$\n")


def test_every_chapter_file_exists():
    # fails until the branches writing Chapters 5-7 are merged: the ledger covers all five chapters
    missing = [s for s in equations.CHAPTER_FILES if s not in equations.chapter_files()]
    assert not missing, f"data/equations/ lacks {missing}"


def test_every_equation_of_a_registered_chapter_has_an_entry():
    entries = equations.load()
    chapters = {int(stem[2:]) for stem in equations.chapter_files()}
    assert chapters, "no registry file in data/equations/"
    missing = [n for n, r in NUMBERS.items() if r["chapter"] in chapters and n not in entries]
    assert not missing, f"numbered equations of the thesis without a registry entry: {missing}"


def test_the_registry_is_sound():
    assert equations.problems() == []


def test_at_least_60_percent_of_the_entries_are_checked():
    counts = equations.status_counts()
    checked = sum(counts[s] for s in equations.CHECKED)
    assert checked >= 0.6 * sum(counts.values()), counts


def _write(folder, entries, stem="ch03"):
    folder.mkdir(exist_ok=True)
    (folder / f"{stem}.json").write_text(json.dumps({"source": "test", "equations": entries}))
    return folder


def _entry(number, **kw):
    rec = NUMBERS[number]
    return {"number": number, "section": rec["section"], "latex": rec["latex"], **kw}


@pytest.mark.parametrize(("entry", "message"), [
    (_entry("3.7", status="unchecked"), "status 'unchecked'"),
    (_entry("3.7", status="maybe"), "is not one of"),
    (_entry("3.7", status="definition"), "needs a one-line 'reason'"),
    (_entry("3.7", status="checked-numerically"), "needs a 'test'"),
    (_entry("3.7", status="checked-numerically", test="tests/test_equation_registry.py::test_nothing_here"),
     "is not defined"),
    (_entry("3.7", status="implemented", test="tests/test_equation_registry.py::test_the_registry_is_sound"),
     "needs its 'function'"),
    (_entry("3.7", status="implemented", function="ddfilter_lite.no_such.thing",
            test="tests/test_equation_registry.py::test_the_registry_is_sound"), "does not import"),
    (_entry("3.7", status="erratum", test="tests/test_equation_registry.py::test_the_registry_is_sound",
            errata="eq-3-7"), "needs its 'corrected_latex'"),
    (_entry("3.7", status="erratum", test="tests/test_equation_registry.py::test_the_registry_is_sound",
            corrected_latex="x", errata="nowhere"), "errata anchor 'nowhere'"),
    (_entry("3.7", status="definition", reason="r", latex="x = y"), "not a verbatim piece"),
    (_entry("3.7", status="definition", reason="r", section="3.1"), "section '3.1'"),
    (_entry("3.7", status="definition", reason="r", colour="red"), "unknown fields"),
    (_entry("3.7", status="definition", reason="r", used_on=["no_such_page"]), "names no notebook"),
    (_entry("4.1a", status="definition", reason="r"), "belongs to chapter 4"),
    ({"number": "3.999", "status": "definition", "reason": "r"}, "not a numbered equation"),
])
def test_a_defective_entry_is_named(tmp_path, entry, message):
    found = equations.problems(_write(tmp_path / "eq", [entry]))
    assert any(message in p for p in found), found


def test_a_sound_entry_passes_and_a_double_entry_is_named(tmp_path):
    good = _entry("3.7", status="implemented", function="ddfilter_lite.foundations.models.simulate",
                  test="tests/test_equation_registry.py::test_the_registry_is_sound", used_on=["ch03_kalman"])
    assert equations.problems(_write(tmp_path / "eq", [good])) == []
    assert any("a second entry" in p for p in equations.problems(_write(tmp_path / "eq", [good, good])))
    with pytest.raises(ValueError, match=r"equation \(3.7\) has entries"):
        equations.load(_write(tmp_path / "eq2", [good, good]))


def test_a_missing_chapter_file_leaves_its_equations_unclaimed(tmp_path):
    folder = _write(tmp_path / "eq", [_entry("3.7", status="definition", reason="r")])
    assert set(equations.chapter_files(folder)) == {"ch03"}
    assert set(equations.load(folder)) == {"3.7"}


def _passed(entries):
    return {e["test"]: {"outcome": "passed", "properties": {"printed_gap": "0.5", "corrected_gap": "1e-15"}}
            for e in entries.values() if e.get("test")}


def test_every_erratum_has_a_row_on_the_errata_page_and_a_link_from_the_appendix():
    entries = equations.load()
    errata = [e for e in entries.values() if e["status"] == "erratum"]
    md = equations.errata_markdown(entries, results=_passed(entries))
    appendix = equations.appendix_markdown(entries)
    for e in errata:
        target = equations.erratum_target(e["number"])
        assert f"({target})=\n**Eq. ({e['number']})**" in md
        assert f"<{target}>`" in appendix
    assert "printed gap = 0.5; corrected gap = 1.00e-15" in md


def test_an_erratum_whose_test_did_not_pass_stops_the_page():
    entries = {n: e for n, e in equations.load().items() if e["status"] == "erratum"}
    results = _passed(entries)
    some = next(iter(results))
    results[some] = {"outcome": "failed", "properties": {}}
    with pytest.raises(equations.EquationCheckError, match="did not pass"):
        equations.errata_markdown(entries, results=results)
    del results[some]
    with pytest.raises(equations.EquationCheckError, match=r"\(not run\)"):
        equations.errata_markdown(entries, results=results)


def test_the_appendix_counts_and_lists_every_entry_by_chapter():
    entries = equations.load()
    md = equations.appendix_markdown(entries)
    counts = equations.status_counts(entries)
    for status, n in counts.items():
        assert f"| {status} | {n} |" in md
    assert f"| **all** | **{len(entries)}** |" in md
    rows = [line for line in md.splitlines() if re.match(r"\| \(\d\.\d+[a-z]?\) \|", line)]
    assert [re.match(r"\| \((\S+)\)", r).group(1) for r in rows] == [n for n in NUMBERS if n in entries]
    assert "$$\n\\mathbf{x}_0 \\sim \\mathcal{G}(\\bar{\\mathbf{x}}_0, \\mathbf{P}_0) \\qquad \\text{(3.7)}\n$$" in md   # one label
    assert all(r.count(" | ") == 4 for r in rows)
    labelled = re.findall(r"\\qquad \\text\{\((\d\.\d+[a-z]?)\)\}\n\$\$", md)
    assert labelled == [n for n in NUMBERS if n in entries and n != "3.28c"]   # (3.28c) lost its display in the text


def test_run_tests_reports_outcomes_and_recorded_numbers(tmp_path):
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_demo.py").write_text(
        "import pytest\n"
        "def test_ok(record_property):\n    record_property('gap', 0.25)\n"
        "def test_bad():\n    assert False\n"
        "@pytest.mark.parametrize('x', [1, 2])\ndef test_many(x):\n    assert x < 2\n")
    (tmp_path / "pyproject.toml").write_text("[tool.pytest.ini_options]\n")
    got = equations.run_tests(["tests/test_demo.py::test_ok", "tests/test_demo.py::test_bad",
                               "tests/test_demo.py::test_many"], root=tmp_path)
    assert got["tests/test_demo.py::test_ok"] == {"outcome": "passed", "properties": {"gap": "0.25"}}
    assert got["tests/test_demo.py::test_bad"]["outcome"] == "failed"
    assert got["tests/test_demo.py::test_many"]["outcome"] == "failed"      # one of its cases failed



#: The chapter pages of Chapters 3-7 and the chapter whose equations each uses.
CHAPTER_PAGES = {"ch03_kalman": 3, "ch04_lorenz": 4, "ch05_standard": 5, "ch06_direct": 6,
                 "ch07_univariate": 7, "ch07_multivariate": 7, "ch07_sweep": 7}


@pytest.mark.parametrize("page", sorted(CHAPTER_PAGES))
def test_each_chapter_page_links_its_equations_to_the_appendix(page):
    # the appendix renders the target "(equations-chapter-N)=" above each chapter's table
    chapter = CHAPTER_PAGES[page]
    assert f"(equations-chapter-{chapter})=" in equations.appendix_markdown()
    nb = json.loads((thesis_data.data_dir().parent / "notebooks" / f"{page}.ipynb").read_text(encoding="utf-8"))
    text = "".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")
    assert f"<equations-chapter-{chapter}>" in text


def test_recorded_evidence_may_be_a_numpy_scalar(record_property, request):
    # the erratum tests record numpy gaps; under pytest-xdist they travel to the controller, which
    # cannot serialize numpy.float64 (tests/conftest.py's record_property stores Python numbers)
    import numpy as np

    record_property("gap", np.float64(0.25))
    assert request.node.user_properties[-1] == ("gap", 0.25)
    assert type(request.node.user_properties[-1][1]) is float
