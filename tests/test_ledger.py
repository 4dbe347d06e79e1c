"""The claims ledger's tooling: a page judges its claims, the build collects them and fails on an unjudged one."""

import json
from pathlib import Path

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


# -- issue 24: two tallies, stability on the page, exports between pages, the ledger comparison ------------------------

def _rec(cid, kind="claim", verdict="refuted", stability=None, **more):
    return {"id": cid, "kind": kind, "claim": cid, "verdict": verdict, "sentence": f"s {cid}", "chapter": "7",
            "thesis_location": "p. 1", "page": "ch07_sweep", "anchor": f"claim-{cid}", "seed": 7,
            "replicas": None if stability is None else 300, "stability": stability,
            "resamples": 0 if stability is None else 200,
            "stable": None if stability is None else stability >= claims_mod.STABLE_SHARE, **more}


def test_the_ledger_page_counts_claims_and_questions_apart_and_flags_unstable_rows():
    recs = [_rec("a"), _rec("b", kind="question"), _rec("c", verdict="confirmed", stability=0.97),
            _rec("d", stability=0.6)]
    md = ledger.ledger_markdown(recs)
    assert "| verdict | claims of the thesis | questions of the book |" in md
    assert "| refuted | 2 | 1 |" in md            # the question is never among the thesis's refuted claims
    assert "| **all** | **3** | **1** |" in md
    assert "2 of the 4 rows rest on replicas and were resampled; 1 of them keep" in md
    assert "{ref}`d <claim-d>`" in md
    assert "same verdict in 60 % of 200 resamples **UNSTABLE**" in md
    assert "seed 7; 300 replicas; same verdict in 97 % of 200 resamples |" in md


def test_stability_text_says_what_a_row_rests_on():
    assert ledger.stability_text({"seed": None, "replicas": None, "stability": None}) == \
        "no random draws; no replicas; not resampled"
    assert ledger.stability_text({"seed": [2022, 6], "replicas": 1, "stability": None}) == \
        "seed [2022, 6]; one record; not resampled"
    text = ledger.stability_text({"seed": 1, "replicas": {"E1": 10, "E2": 12}, "stability": 0.95, "resamples": 200,
                                  "stable": True})
    assert text == "seed 1; E1: 10, E2: 12 replicas; same verdict in 95 % of 200 resamples"


def test_an_export_is_read_back_by_another_page(tmp_path, monkeypatch):
    import numpy as np

    monkeypatch.setenv(ledger.ENV_CLAIMS_DIR, str(tmp_path))
    page = ledger.ClaimsPage("ch07_univariate", seed=2022)
    fits = {"E1": {"Direct": np.arange(5.0), "Standard QhatRhat": np.ones(5)}, "E2": {"Direct": np.zeros(3)}}
    page.export("fits", fits, seed=[2022, 6])
    groups, seed = ledger.load_export("ch07_univariate", "fits")
    assert seed == [2022, 6] and sorted(groups) == ["E1", "E2"]
    assert np.array_equal(groups["E1"]["Direct"], fits["E1"]["Direct"]) and groups["E2"]["Direct"].shape == (3,)
    with pytest.raises(FileNotFoundError, match="run ch07_sweep first"):
        ledger.load_export("ch07_sweep", "fits")


def test_a_page_records_its_seed_on_every_row(tmp_path, monkeypatch):
    monkeypatch.setenv(ledger.ENV_CLAIMS_DIR, str(tmp_path))
    page = ledger.ClaimsPage("ch01_history", seed=11)
    v = page.judge("1.3-wiener-is-steady-kalman", {"max_abs_diff": 1e-16})
    assert v.seed == 11 and v.replicas is None and v.stability is None
    assert "seed 11; no replicas; not resampled" in page.markdown()


def test_a_page_that_reads_exports_runs_after_the_pages_it_reads(tmp_path, monkeypatch):
    import threading
    import time

    import nbformat

    from booktools import build

    events, lock = [], threading.Lock()
    for stem in ("ch07_univariate", "headline", "ch01_history"):
        nb = nbformat.v4.new_notebook()
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        nb.cells = [nbformat.v4.new_code_cell("seed = 1")]
        nb.cells[0].metadata["tags"] = ["parameters"]
        nbformat.write(nb, tmp_path / f"{stem}.ipynb")

    def fake_run(src, out, cwd, params, env=None):
        with lock:
            events.append(("start", Path(src).stem))
        time.sleep(0.4 if Path(src).stem == "ch07_univariate" else 0.05)
        with lock:
            events.append(("end", Path(src).stem))

    monkeypatch.setattr(build, "run_notebook", fake_run)
    monkeypatch.setattr(build, "merge_stream_outputs", lambda path: None)
    site = tmp_path / "_build" / "site"
    (site / "notebooks").mkdir(parents=True)
    sources = [tmp_path / f"{s}.ipynb" for s in ("ch01_history", "ch07_univariate", "headline")]
    runs = build.execute_notebooks(sources, site, "run", log=lambda *a: None, jobs=2)
    assert [r.notebook for r in runs] == ["ch01_history", "ch07_univariate", "headline"]
    assert events.index(("start", "headline")) > events.index(("end", "ch07_univariate"))
    assert events.index(("start", "ch01_history")) < events.index(("end", "ch07_univariate"))  # others do not wait


def test_ledger_diff_reports_changed_verdicts(tmp_path, capsys):
    from booktools import ledger_diff

    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps([_rec("x", verdict="refuted", stability=0.6), _rec("y", verdict="confirmed"),
                             _rec("z", verdict="partly")]))
    b.write_text(json.dumps([_rec("x", verdict="partly", stability=0.8), _rec("y", verdict="confirmed"),
                             _rec("w", verdict="confirmed")]))
    assert ledger_diff.main([str(a), str(b)]) == 0
    out = capsys.readouterr().out
    assert "x: refuted -> partly (stable in 60 % -> stable in 80 %" in out
    assert "only in the first ledger: z" in out and "only in the second ledger: w" in out
    assert "1 row changed its verdict, 1 kept it; 1 only in the first ledger, 1 only in the second." in out
    assert "y:" not in out
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"claims": []}))
    assert ledger_diff.main([str(a), str(bad)]) == 2
    assert "a ledger is a JSON list of records" in capsys.readouterr().err
    twice = tmp_path / "twice.json"
    twice.write_text(json.dumps([_rec("x"), _rec("x")]))
    with pytest.raises(ValueError, match="appears twice"):
        ledger_diff.load_ledger(twice)
