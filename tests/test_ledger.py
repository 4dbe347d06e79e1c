"""The claims ledger's tooling: a page judges its claims, the build collects them and fails on an unjudged one."""

import json
import re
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
    assert "\n*The book's question (the thesis only raises it):* x\n" in md   # the question's row, labelled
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
    assert "*Judged on:* seed 7; 300 replicas; same verdict in 97 % of 200 resamples." in md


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


# -- issue 29: a ledger one can read -----------------------------------------------------------------------------------

def _mixed_records():
    """Records in the registry's own order, which is not the chapters' order (a question of Chapter 6 is
    registered after the Conclusion's claims, and the Conclusion has more after it)."""
    verdicts = list(claims_mod.VERDICTS)
    spec = [("1", "claim"), ("6", "claim"), ("7", "claim"), ("7", "claim"), ("Conclusion", "claim"),
            ("6", "question"), ("Conclusion", "question"), ("2", "claim"), ("Conclusion", "claim")]
    return [_rec(f"r{i}", kind=kind, verdict=verdicts[i % len(verdicts)], chapter=chapter)
            for i, (chapter, kind) in enumerate(spec)]


def test_the_ledger_has_one_heading_per_chapter_in_the_thesiss_order():
    md = ledger.ledger_markdown(_mixed_records())
    headings = [line for line in md.splitlines() if line.startswith("## ")]
    assert headings == ["## Summary", "## Chapter 1", "## Chapter 2", "## Chapter 6", "## Chapter 7", "## Conclusion"]
    # every row once, under its own chapter's heading, in the registry's order within the chapter
    sections = md.split("\n## ")[1:]
    rows = {s.splitlines()[0]: re.findall(r'<div class="ledger-row"[^>]* id="ledger-(r\d+)"', s) for s in sections}
    assert rows["Chapter 6"] == ["r1", "r5"] and rows["Conclusion"] == ["r4", "r6", "r8"]
    assert sorted(sum(rows.values(), [])) == sorted(r["id"] for r in _mixed_records())


def test_every_row_carries_what_the_filter_selects_on_and_its_numbers_folded():
    recs = _mixed_records()
    md = ledger.ledger_markdown(recs)
    cards = re.findall(r'<div class="ledger-row" data-chapter="([^"]+)" data-verdict="([^"]+)" data-kind="([^"]+)"', md)
    slug = {"1": "1", "2": "2", "6": "6", "7": "7", "Conclusion": "conclusion"}
    assert sorted(cards) == sorted((slug[r["chapter"]], ledger.VERDICT_CLASSES[r["verdict"]], r["kind"]) for r in recs)
    assert md.count('<details class="ledger-numbers"><summary>Deciding numbers</summary>') == len(recs)
    for r in recs:   # the deciding sentence sits inside its row's fold
        fold = md.split(f'id="ledger-{r["id"]}"', 1)[1].split("</details>", 1)[0]
        assert f"\n{r['sentence']}\n" in fold
    # the filter offers every verdict, both kinds and exactly the chapters present, each value one a row can have
    form = re.search(r'<form class="ledger-filter".*?</form>', md).group(0)
    values = {name: re.findall(r'<option value="([^"]*)"', body)
              for name, body in re.findall(r'<select name="(\w+)"[^>]*>(.*?)</select>', form)}
    assert values["chapter"] == ["", "1", "2", "6", "7", "conclusion"]
    assert values["verdict"] == [""] + [ledger.VERDICT_CLASSES[v] for v in claims_mod.VERDICTS]
    assert values["kind"] == ["", "claim", "question"]


def test_the_chart_counts_each_chapters_verdicts():
    recs = _mixed_records()
    chart = ledger.verdict_chart_html(recs)
    bars = re.findall(r'<div class="ledger-chart-row" data-chapter="([^"]+)" data-total="(\d+)">.*?'
                      r'style="width: ([\d.]+)%">(.*?)</span><span class="ledger-chart-total">', chart, re.S)
    assert [b[0] for b in bars] == ["1", "2", "6", "7", "Conclusion"]
    largest = max(int(b[1]) for b in bars)
    for chapter, total, width, segments in bars:
        mine = [r for r in recs if r["chapter"] == chapter]
        assert int(total) == len(mine)
        assert float(width) == pytest.approx(100 * len(mine) / largest, abs=0.05)
        got = {v: int(n) for v, n in re.findall(r'data-verdict="([^"]+)" data-count="(\d+)"', segments)}
        want = {v.replace("'", "&#x27;"): n for v, n in claims_mod.verdict_counts(mine).items() if n}
        assert got == want
    legend = re.search(r'<p class="ledger-legend">(.*?)</p>', chart).group(1)
    for verdict, n in claims_mod.verdict_counts(recs).items():
        assert f'ledger-v-{ledger.VERDICT_CLASSES[verdict]}">{verdict.replace(chr(39), "&#x27;")}</span>&nbsp;{n}' in legend


def test_every_verdict_has_a_badge_colour_in_light_and_dark_mode():
    css = (Path(__file__).resolve().parents[1] / "book" / "_static" / "book.css").read_text()
    for slug in ledger.VERDICT_CLASSES.values():
        assert re.search(rf"\.ledger-v-{slug} \{{ background: var\(--ledger-[\w-]+-bg\); color: var\(--ledger-[\w-]+-fg\); \}}",
                         css), slug
    light, dark = (re.search(rf"{sel} \{{(.*?)\}}", css, re.S).group(1) for sel in (":root", r'html\[data-theme="dark"\]'))
    assert set(re.findall(r"--ledger-[\w-]+", light)) == set(re.findall(r"--ledger-[\w-]+", dark))


def _ledger_site(tmp_path, records):
    """A one-page Sphinx site (the book's theme, MyST, the book's CSS and ledger.js) whose page is the ledger of
    ``records`` as the book's build writes it: the include of ledger_markdown's output."""
    import subprocess
    import sys

    src, out = tmp_path / "src", tmp_path / "html"
    src.mkdir()
    static = Path(__file__).resolve().parents[1] / "book" / "_static"
    (src / "conf.py").write_text(
        "extensions = ['myst_parser']\n"
        "myst_enable_extensions = ['dollarmath', 'colon_fence']\n"
        "html_theme = 'sphinx_book_theme'\n"
        f"html_static_path = [{str(static)!r}]\n"
        "html_css_files = ['book.css']\nhtml_js_files = ['ledger.js']\n"
        f"html_favicon = {str(static / 'favicon.svg')!r}\nhtml_context = {{'default_mode': 'auto'}}\n"
        "root_doc = 'index'\nsuppress_warnings = ['ref.ref', 'myst.xref_missing']\n")
    (src / "index.md").write_text("# Claims ledger\n\n```{include} claims_ledger_table.md\n```\n")
    (src / "claims_ledger_table.md").write_text(ledger.ledger_markdown(records))
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-b", "html", "-q", str(src), str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0 and (out / "index.html").is_file(), proc.stdout + proc.stderr
    return out


def test_the_ledger_filter_shows_exactly_the_chosen_rows_in_a_real_browser(tmp_path):
    from playwright.sync_api import sync_playwright

    from booktools import sitecheck

    recs = [{**r, "anchor": None} for r in _mixed_records()]   # no chapter pages to link to in this site
    site = _ledger_site(tmp_path, recs)
    refuted = [r["id"] for r in recs if r["verdict"] == claims_mod.REFUTED]
    assert 0 < len(refuted) < len(recs)

    def visible(page):
        return sorted(page.evaluate("""() => Array.from(document.querySelectorAll('div.ledger-row'))
            .filter(r => r.offsetParent !== null).map(r => r.id.replace('ledger-', ''))"""))

    with sitecheck.serve(site) as base, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=sitecheck.chromium_executable(), args=sitecheck.CHROMIUM_ARGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 900})
            errors = []
            page.on("pageerror", lambda exc: errors.append(str(exc)))
            page.goto(base + "index.html", wait_until="load")
            assert page.locator("form.ledger-filter").is_visible()        # ledger.js ran and showed the form
            assert visible(page) == sorted(r["id"] for r in recs)
            page.select_option("select[data-filter=verdict]", "refuted")
            assert visible(page) == sorted(refuted)
            assert page.locator(".ledger-shown").text_content() == f"{len(refuted)} of {len(recs)} rows shown"
            # a chapter without a refuted row hides its heading; one with a refuted row keeps it
            shown_chapters = {r["chapter"] for r in recs if r["verdict"] == claims_mod.REFUTED}
            for chapter, title in (("1", "Chapter 1"), ("2", "Chapter 2"), ("6", "Chapter 6"), ("7", "Chapter 7"),
                                   ("Conclusion", "Conclusion")):
                assert page.get_by_role("heading", name=title).is_visible() == (chapter in shown_chapters), title
            page.select_option("select[data-filter=verdict]", "")       # back to all, then by chapter and kind
            page.select_option("select[data-filter=chapter]", "conclusion")
            page.select_option("select[data-filter=kind]", "question")
            assert visible(page) == [r["id"] for r in recs if r["chapter"] == "Conclusion" and r["kind"] == "question"]
            # the deciding numbers are folded until asked for
            row = page.locator("div.ledger-row:visible").first
            assert not row.locator("details.ledger-numbers > p").first.is_visible()
            row.locator("details.ledger-numbers > summary").click()
            assert row.locator("details.ledger-numbers > p").first.is_visible()
            assert not errors, errors
        finally:
            browser.close()
    # and the page passes the site check, at 400 px too: no card, chart or filter wider than a phone
    report = sitecheck.check_site(site, pages=["index.html"], site_checks=False)
    assert report.ok, report.summary()


def test_the_ledger_page_counts_the_coverage_per_chapter():
    recs = _mixed_records()
    md = ledger.ledger_markdown(recs, coverage={"4": {"sentences": 10, "row": 4, "reason": 6},
                                                "1": {"sentences": 5, "row": 5, "reason": 0}})
    table = md.split("### Coverage of the thesis's sentences", 1)[1].split("<form", 1)[0]
    assert table.index("| Chapter 1 | 5 | 5 (100 %) | 0 |") < table.index("| Chapter 4 | 10 | 4 (40 %) | 6 |")
    assert md.index("### Coverage") < md.index("## Chapter 1")   # in the summary, before the rows
    assert "### Coverage" not in ledger.ledger_markdown(recs, coverage={})
    # by default the counts of the data folder's coverage files
    counts = claims_mod.coverage_counts(claims_mod.load_coverage())
    default = ledger.ledger_markdown(recs)
    for ch, c in counts.items():
        assert f"| {ledger._chapter_title(ch)} | {c['sentences']} | {c['row']} (" in default
