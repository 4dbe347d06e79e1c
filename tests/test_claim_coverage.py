"""The coverage registry (data/claim_coverage/, ddfilter_lite.claims.coverage): every checkable sentence of a chapter
has a ledger row or a one-line reason, every row of a covered chapter is cited, and the gists are the book's words."""

import json
import os
import shutil
from pathlib import Path

import pytest

from ddfilter_lite import thesis_data
from ddfilter_lite.claims import (
    CoverageError,
    copied_runs,
    coverage_counts,
    coverage_problems,
    load_claims,
    load_coverage,
    read_coverage_file,
)

FOLDER = thesis_data.data_dir() / "claim_coverage"
THESIS_TEXT = Path(os.environ.get("DDFILTER_THESIS_TEXT",
                                  "/work/shared/thesis/maurelli-2022-learning-to-filtering.txt"))


@pytest.fixture(scope="module")
def coverage():
    return load_coverage()


def test_chapters_1_to_4_have_coverage_files(coverage):
    assert {"1", "2", "3", "4"} <= set(coverage)
    for ch in ("1", "2", "3", "4"):
        assert coverage[ch].n_rows > 0 and coverage[ch].n_reasons > 0


def test_every_cited_row_exists_and_every_row_of_a_covered_chapter_is_cited(coverage):
    claims = load_claims()
    assert coverage_problems(coverage, claims) == []
    # every registry row of Chapters 1-4 is cited by its own chapter's file
    for ch in ("1", "2", "3", "4"):
        cited = {e.row for e in coverage[ch].entries if e.has_row}
        assert {c.id for c in claims.values() if c.chapter == ch} <= cited


def test_the_checks_find_a_missing_row_and_an_uncited_one(coverage):
    claims = load_claims()
    ch2 = coverage["2"]
    broken = dict(coverage)
    # drop every entry citing one row, and cite a row that does not exist
    from dataclasses import replace

    from ddfilter_lite.claims import CoverageEntry
    entries = [e for e in ch2.entries if e.row != "2.1-average-of-two"]
    entries.append(CoverageEntry("2.1", 16, "an invented gist", row="2.1-no-such-row"))
    broken["2"] = replace(ch2, entries=tuple(entries))
    problems = coverage_problems(broken, claims)
    assert any("'2.1-no-such-row' is not in the registry" in p for p in problems)
    assert any("'2.1-average-of-two'" in p and "cited by no entry" in p for p in problems)
    assert len(problems) == 2


def test_counts_add_up(coverage):
    counts = coverage_counts(coverage)
    for ch, c in counts.items():
        assert c["row"] + c["reason"] == c["sentences"] == len(coverage[ch].entries)


@pytest.mark.skipif(not THESIS_TEXT.is_file(), reason="the thesis's transcription lives outside the repository")
def test_no_gist_copies_the_thesis(coverage):
    text = THESIS_TEXT.read_text(encoding="utf-8")
    copied = {(ch, e.gist): runs for ch, c in coverage.items() for e in c.entries
              if (runs := copied_runs(e.gist, text, n=8))}
    assert not copied, copied


def test_the_copy_check_finds_a_copied_gist_and_passes_a_paraphrase():
    text = "Even if the initial guess is correct, the filter fails as soon as that rate of change changes."
    assert copied_runs("the filter fails as soon as that rate of change changes", text)
    assert copied_runs("a filter told a fixed rate breaks down when the rate moves", text) == []
    assert copied_runs("too short", text, n=8) == []


def test_the_loader_takes_any_chapter_file_it_finds(tmp_path):
    folder = tmp_path / "claim_coverage"
    folder.mkdir()
    for name in ("ch1.json", "ch2.json", "ch3.json", "ch4.json"):
        shutil.copy(FOLDER / name, folder / name)
    (folder / "ch5.json").write_text(json.dumps({"chapter": "5", "description": "d", "sentences": [
        {"section": "5.1", "page": 66, "gist": "a gist", "reason": "a definition"}]}))
    (folder / "conclusion.json").write_text(json.dumps({"chapter": "Conclusion", "description": "d", "sentences": [
        {"section": "Conclusion", "page": 120, "gist": "another gist", "row": "conclusion-direct-sometimes-superior"}]}))
    cov = load_coverage(folder)
    assert list(cov)[-2:] == ["5", "Conclusion"] and cov["5"].n_reasons == 1 and cov["Conclusion"].n_rows == 1
    assert load_coverage(tmp_path / "nothing-here") == {}


def _write(folder, name, data):
    path = folder / name
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return path


ENTRY = {"section": "2.1", "page": 16, "gist": "the gist"}


@pytest.mark.parametrize("data, message", [
    ("{not json", "ch2.json is not valid JSON"),
    ({"chapter": "2", "sentences": [{**ENTRY, "row": "r"}]}, "ch2.json: lacks ['description']"),
    ({"chapter": "3", "description": "d", "sentences": [{**ENTRY, "row": "r"}]}, "belongs in ch3.json"),
    ({"chapter": "2", "description": "d", "sentences": []}, "sentences must be a non-empty list"),
    ({"chapter": "2", "description": "d", "sentences": [{**ENTRY}]},
     "ch2.json, entry 0 ('the gist') must have exactly one of 'row' and 'reason'; it has neither"),
    ({"chapter": "2", "description": "d", "sentences": [{**ENTRY, "row": "r"}, {**ENTRY, "row": "r", "reason": "x"}]},
     "ch2.json, entry 1 ('the gist') must have exactly one of 'row' and 'reason'; it has 'row' and 'reason'"),
    ({"chapter": "2", "description": "d", "sentences": [{**ENTRY, "page": "16", "row": "r"}]},
     "ch2.json, entry 0 ('the gist'): page must be a positive integer"),
    ({"chapter": "2", "description": "d", "sentences": [{**ENTRY, "reason": " "}]},
     "ch2.json, entry 0 ('the gist'): reason must be a non-empty string"),
    ({"chapter": "2", "description": "d", "sentences": [{**ENTRY, "row": "r", "quote": "x"}]},
     "ch2.json, entry 0 ('the gist') has unknown field(s) ['quote']"),
    ({"chapter": "2", "description": "d", "sentences": [{"section": "2.1", "page": 16, "row": "r"}]},
     "ch2.json, entry 0 lacks the field 'gist'"),
])
def test_a_bad_file_is_refused_naming_the_file_and_the_entry(tmp_path, data, message):
    path = _write(tmp_path, "ch2.json", data)
    with pytest.raises(CoverageError) as exc:
        read_coverage_file(path)
    assert message in str(exc.value)


def test_a_file_that_is_no_chapters_is_refused(tmp_path):
    _write(tmp_path, "chapter2.json", {"chapter": "2", "description": "d", "sentences": [{**ENTRY, "row": "r"}]})
    with pytest.raises(CoverageError, match="chapter2.json .*not a chapter's coverage file"):
        load_coverage(tmp_path)
