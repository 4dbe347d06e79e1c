"""The claims ledger's tooling: a page judges its claims, the build collects them and fails on an unjudged one."""

import json

import pytest

from booktools import ledger
from ddfilter_lite import claims as claims_mod


def _ch01_claims():
    return [c for c in claims_mod.load_claims().values() if c.notebook == "ch01_history"]


def _judge_all(page):
    for c in _ch01_claims():
        if c.rule == "not_testable":
            page.not_testable(c.id)
        elif c.id == "1.3-wiener-is-steady-kalman":
            page.judge(c.id, {"max_abs_diff": 3.9e-16})
        else:
            return c   # the first claim this helper does not know how to evidence
    return None


def test_a_page_with_an_unjudged_claim_fails(tmp_path, monkeypatch):
    monkeypatch.setenv(ledger.ENV_CLAIMS_DIR, str(tmp_path))
    page = ledger.ClaimsPage("ch01_history")
    page.judge("1.3-wiener-is-steady-kalman", {"max_abs_diff": 3.9e-16})
    with pytest.raises(claims_mod.ClaimError, match=r"were not judged by this run"):
        page.show()
    assert not (tmp_path / "ch01_history.json").exists()


def test_a_claim_of_another_page_or_judged_twice_is_refused():
    page = ledger.ClaimsPage("ch01_history")
    with pytest.raises(claims_mod.ClaimError, match="belongs to ch02_intuition"):
        page.judge("2.1-average-of-two", {"value": 85.0})
    page.judge("1.3-wiener-is-steady-kalman", {"max_abs_diff": 1e-16})
    with pytest.raises(claims_mod.ClaimError, match="judged twice"):
        page.judge("1.3-wiener-is-steady-kalman", {"max_abs_diff": 1e-16})
    with pytest.raises(ValueError, match="notebook must be one of"):
        ledger.ClaimsPage("ch99")


def test_collect_reports_every_unjudged_claim_and_the_ledger_links_rows(tmp_path, monkeypatch):
    monkeypatch.setenv(ledger.ENV_CLAIMS_DIR, str(tmp_path))
    registry = claims_mod.load_claims()
    mine = [c for c in registry.values() if c.notebook == "ch01_history"]
    # a registry of just the page's judged claim and one not-testable claim: show() succeeds
    small = {c.id: c for c in mine if c.id == "1.3-wiener-is-steady-kalman" or c.rule == "not_testable"}
    page = ledger.ClaimsPage("ch01_history")
    page.registry = small
    page.judge("1.3-wiener-is-steady-kalman", {"max_abs_diff": 3.9e-16})
    for c in small.values():
        if c.rule == "not_testable":
            page.not_testable(c.id)
    page.show()
    records = json.loads((tmp_path / "ch01_history.json").read_text())
    assert {r["id"] for r in records} == set(small)
    # against the whole registry, the claims this page left out are the build's problems
    got, problems = ledger.collect(tmp_path, ["ch01_history", "ch02_intuition"], registry)
    assert {r["id"] for r in got} == set(small)
    expected = {c.id for c in registry.values() if c.notebook in ("ch01_history", "ch02_intuition")} - set(small)
    assert len(problems) == len(expected) and all(any(i in p for p in problems) for i in expected)
    md = ledger.ledger_markdown(got)
    assert "## Chapter 1" in md and "{ref}`ch01_history <claim-1-3-wiener-is-steady-kalman>`" in md
    assert f"| **all** | **{len(got)}** |" in md


def test_targets_are_valid_myst_labels():
    assert ledger.target("7.1.7-QR vs Direct") == "claim-7-1-7-qr-vs-direct"


def test_questions_of_the_book_are_counted_and_labelled_apart():
    claim = {"id": "a", "kind": "claim", "claim": "x", "verdict": "refuted", "sentence": "s", "chapter": "7",
             "thesis_location": "p. 1", "page": "ch07_sweep", "anchor": "claim-a"}
    question = {**claim, "id": "b", "kind": "question", "anchor": "claim-b"}
    assert ledger.judged_summary([claim]) == "1 claim of the thesis"
    assert ledger.judged_summary([question, question]) == "2 questions of the book"
    assert ledger.judged_summary([claim, claim, question]) == "2 claims of the thesis and 1 question of the book"
    assert ledger.judged_summary([]) == "0 claims of the thesis"
    md = ledger.ledger_markdown([claim, question])
    assert "| *The book's question (the thesis only raises it):* x |" in md
    assert md.count("The book's question") == 1
