"""The real-browser check of the built book (headless Chromium through Playwright).

The first test opens every page of the book the session built and requires no problem at
all. The others break a copy of that site on purpose, one defect at a time, and require
the check to name the defect: a missing image, a broken link, a broken anchor, MathJax
missing, a solution that is not folded, a search index that is gone.
"""

import re
import shutil
from pathlib import Path

import pytest

from booktools import sitecheck

ROOT = Path(__file__).resolve().parents[1]
CHAPTER_PAGES = ["notebooks/ch01_history.html", "notebooks/ch02_intuition.html", "notebooks/ch03_kalman.html",
                 "notebooks/ch04_lorenz.html", "notebooks/ch05_standard.html", "notebooks/ch06_direct.html",
                 "notebooks/ch07_univariate.html", "notebooks/ch07_multivariate.html", "notebooks/ch07_sweep.html"]
PAGE = "notebooks/ch03_kalman.html"


def html_of(book):
    return book[1] / "_build" / "html"


@pytest.mark.book
def test_every_page_of_the_built_book_passes_in_a_real_browser(book):
    shots = ROOT / "_build" / "screenshots"
    report = sitecheck.check_site(html_of(book), screenshot_dir=shots)
    print(report.summary())
    assert report.ok, report.summary()
    assert set(CHAPTER_PAGES) <= set(report.pages)
    assert {s.name for s in report.screenshots} >= {p.replace("/", "__")[:-5] + ".png" for p in CHAPTER_PAGES}
    assert all(s.stat().st_size > 10_000 for s in report.screenshots)
    # the book's own scale: every thesis figure is an image, the chapters are full of equations
    assert report.images_checked >= 31 and report.equations_rendered >= 300 and report.links_checked >= 300


def _edit(path, pattern, replacement):
    """Replace the first match of regex ``pattern`` in file ``path``; the file must change."""
    text = path.read_text()
    new = re.sub(pattern, replacement, text, count=1)
    assert new != text, f"{pattern!r} not found in {path.name}"
    path.write_text(new)


def _break_image(site):
    (site / "_images" / "fig-3-1.png").unlink()
    return "image", r"fig-3-1\.png did not load"


def _break_link(site):
    _edit(site / PAGE, "<main", '<main><a href="ch99_missing.html">gone</a>')
    return "link", r"ch99_missing\.html points to copy\d+/notebooks/ch99_missing\.html, which is not in the site"


def _break_anchor(site):
    _edit(site / PAGE, "<main", '<main><a href="ch02_intuition.html#no-such-section">x</a>')
    return "anchor", r"ch02_intuition\.html has no anchor #no-such-section"


def _break_math(site):
    shutil.rmtree(site / "_static" / "mathjax")
    return "math", r"equations left unrendered|raw TeX visible"


def _break_math_macro(site):
    _edit(site / PAGE, r'<span class="math notranslate nohighlight">\\\((.*?)\\\)</span>',
          r'<span class="math notranslate nohighlight">\\(\\undefinedmacro \1\\)</span>')
    return "math", r"MathJax error: undefined macro in \\undefinedmacro"


def _break_solution(site):
    _edit(site / PAGE, 'class="solution dropdown admonition"', 'class="solution admonition"')
    return "solution", r"is not a dropdown: it is shown unfolded"


def _break_alt(site):   # on another figure than _break_image's: the two share a copy
    _edit(site / PAGE, r'<img alt="[^"]*" src="([^"]*fig-3-3\.png)"', r'<img alt="\1" src="\1"')
    return "alt", r"fig-3-3\.png has no alt text"


def _break_title_click(site):
    _edit(site / "_static" / "book.css", "pointer-events: none", "pointer-events: auto")
    return "solution", r"does not open when its title is clicked"


BREAKS = {
    "missing image": _break_image,
    "alt text missing": _break_alt,
    "broken link": _break_link,
    "broken anchor": _break_anchor,
    "MathJax missing": _break_math,
    "TeX error": _break_math_macro,
    "unfolded solution": _break_solution,
    "solution title swallowed by its link": _break_title_click,
}


#: The copies of the site the defects go into. MathJax missing leaves every equation unrendered, so it
#: has a copy of its own; the others sit together on one page, each a problem of its own kind or with a
#: message only it produces (the solution defects: the first dropdown unfolded, the other dropdowns'
#: titles swallowing the click), so none can hide another or be found because of another.
COPIES = [["MathJax missing"], [d for d in BREAKS if d != "MathJax missing"]]


@pytest.fixture(scope="module")
def broken_copies(book, tmp_path_factory):
    """Every defect of BREAKS in a copy of the built site (:data:`COPIES`), all checked in one browser session.

    The copies sit side by side under one folder (each with its own ``_static`` and images), so
    one Chromium start serves them all; the check reports every problem with its page, so each
    defect is looked for on its copy's page. Two page checks, not one per defect: each costs
    seconds of Chromium on a busy machine.
    """
    assert sorted(d for copy in COPIES for d in copy) == sorted(BREAKS)
    root = tmp_path_factory.mktemp("broken")
    expected = {}
    for i, defects in enumerate(COPIES):
        site = root / f"copy{i}"
        shutil.copytree(html_of(book), site)
        for defect in defects:
            expected[defect] = (f"copy{i}/{PAGE}", *BREAKS[defect](site))
    (root / "index.html").write_text("<html><body>broken copies of the book</body></html>")
    report = sitecheck.check_site(root, pages=sorted({page for page, _, _ in expected.values()}), site_checks=False)
    return expected, report


@pytest.mark.book
@pytest.mark.parametrize("defect", list(BREAKS))
def test_a_broken_copy_of_the_site_fails_the_check(broken_copies, defect):
    expected, report = broken_copies
    page, kind, message = expected[defect]
    found = [p for p in report.problems if p.page == page and p.kind == kind and re.search(message, p.detail)]
    assert found, f"{defect} not reported on {page}; got:\n{report.summary()}"


@pytest.mark.book
def test_a_site_without_search_index_fails_the_search_check(book, tmp_path):
    site = tmp_path / "html"
    shutil.copytree(html_of(book), site)
    (site / "searchindex.js").unlink()
    report = sitecheck.check_site(site, pages=[], site_checks=True)
    assert [p.kind for p in report.problems if p.page == "search.html"] , report.summary()
    assert any("searching for 'Kalman' listed no page" in p.detail for p in report.problems)


# --- without a browser ----------------------------------------------------------------


def test_pages_leave_out_generated_index_and_static_files(tmp_path):
    for rel in ("index.html", "book/index.html", "genindex.html", "search.html", "_static/x.html", "_sources/a.html"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text("<html></html>")
    assert sitecheck.site_pages(tmp_path) == ["book/index.html", "index.html"]


def test_links_and_anchors_are_resolved_against_the_files(tmp_path):
    (tmp_path / "a.html").write_text('<html><h1 id="top">t</h1><a name="old"></a></html>')
    base = "http://127.0.0.1:1/"
    links = [base + "a.html#top", base + "a.html#old", base + "a.html#nope", base + "b.html", "https://example.org/x"]
    problems, checked = sitecheck._check_links("p.html", links, base, tmp_path, {})
    assert checked == 4
    assert sorted((p.kind, p.detail) for p in problems) == [
        ("anchor", "a.html#nope: a.html has no anchor #nope"),
        ("link", "b.html points to b.html, which is not in the site")]


def test_a_folder_that_is_not_a_built_book_is_refused(tmp_path):
    with pytest.raises(sitecheck.SiteCheckError, match="is not a built book .no index.html."):
        sitecheck.check_site(tmp_path)


def test_a_missing_browser_is_named(monkeypatch, tmp_path):
    monkeypatch.setenv(sitecheck.ENV_CHROMIUM, str(tmp_path / "no-chromium"))
    with pytest.raises(sitecheck.SiteCheckError, match="no Chromium at .*no-chromium.*apt-get install chromium"):
        sitecheck.chromium_executable()


# --- a tiny generated site: equations that do not fit, a page too wide for a phone, a late first heading ---------


_WIDE_SUM = " + ".join(f"a_{{{i}}} x_{{{i}}}" for i in range(1, 41))


def _mathjax_dir():
    """MathJax as the book serves it (sphinx-mathjax-offline's copy, in the environment's site-packages)."""
    import sysconfig

    found = Path(sysconfig.get_paths()["purelib"]) / "sphinx-mathjax-offline" / "static" / "mathjax"
    assert (found / "tex-chtml.js").is_file(), f"MathJax not found at {found}"
    return found


def _page(title, body):
    return ('<!DOCTYPE html><html><head><meta charset="utf-8">'
            '<meta name="viewport" content="width=device-width, initial-scale=1"><link rel="icon" href="data:,">'
            f"<title>{title}</title><style>body {{ margin: 0; font: 16px/1.5 sans-serif; }} "
            "main { display: block; max-width: 760px; margin: 0 auto; padding: 0 16px; } "
            ".wide-display { overflow-x: auto; }</style>"
            "<script>window.MathJax = {tex: {tags: 'none'}};</script>"
            '<script defer src="../_static/mathjax/tex-chtml.js"></script></head>'
            f'<body><main><article><h1 id="t">{title}</h1>{body}</article></main></body></html>')


TINY = {
    "notebooks/clean.html": _page("A clean page", "<p>Short prose and a short display:</p>"
                                  r"<div class='math'>\[x_{k+1} = A x_k + w_k.\]</div>"
                                  '<h2 id="s1">1.1 A section</h2><p>More prose.</p>'
                                  "<pre>short code</pre><table><tr><td>1</td><td>2</td></tr></table>"),
    "notebooks/wide_equation.html": _page("A clipped equation", "<p>The sum below is wider than any column.</p>"
                                          rf"<div class='math'>\[y = {_WIDE_SUM}\]</div>"
                                          '<h2 id="s1">1.1 A section</h2>'),
    "notebooks/narrow_equation.html": _page("Fits only when wide", "<p>Fits at 1280 px, not at 400 px.</p>"
                                            r"<div class='math'>\[y = a_1 x_1 + a_2 x_2 + a_3 x_3 + a_4 x_4 + "
                                            r"a_5 x_5 + a_6 x_6 + a_7 x_7 + a_8 x_8 + a_9 x_9\]</div>"
                                            '<h2 id="s1">1.1 A section</h2>'),
    "notebooks/tagged_equation.html": _page("A numbered equation", "<p>With its number.</p>"
                                            rf"<div class='math'>\[y = {_WIDE_SUM} \tag{{9.9}}\]</div>"
                                            '<h2 id="s1">1.1 A section</h2>'),
    "notebooks/scrolls_by_design.html": _page("An equation meant to scroll", "<p>A registry transcription.</p>"
                                              rf"<div class='math wide-display'>\[y = {_WIDE_SUM}\]</div>"
                                              '<h2 id="s1">1.1 A section</h2>'),
    "notebooks/wide_table.html": _page("A wide table", '<h2 id="s1">1.1 A section</h2>'
                                       "<table><tr>" + "".join(f"<td>column{i}_value</td>" for i in range(12))
                                       + "</tr></table>"),
    "notebooks/wide_pre.html": _page("A wide printout", '<h2 id="s1">1.1 A section</h2>'
                                     "<pre>" + "printed output that runs on " * 12 + "</pre>"),
    "notebooks/late_heading.html": _page("Code before content", '<div style="height: 1500px">a long preamble</div>'
                                         '<h2 id="s1">1.1 The first section</h2>'),
    "book/late_heading.html": _page("Not a chapter page", '<div style="height: 1500px">a long preamble</div>'
                                    '<h2 id="s1">A section</h2>'),
}


@pytest.fixture(scope="module")
def tiny_site(tmp_path_factory):
    """TINY's pages with the book's MathJax, checked in one browser session."""
    site = tmp_path_factory.mktemp("tiny")
    (site / "_static").mkdir()
    (site / "_static" / "mathjax").symlink_to(_mathjax_dir(), target_is_directory=True)
    (site / "index.html").write_text(_page("Home", "<p>home</p>"))
    for rel, text in TINY.items():
        (site / rel).parent.mkdir(parents=True, exist_ok=True)
        (site / rel).write_text(text)
    report = sitecheck.check_site(site, pages=list(TINY), site_checks=False)
    print(report.summary())
    return report


def _found(report, page, kind):
    return [p for p in report.problems if p.page == page and p.kind == kind]


def test_a_clean_tiny_page_passes(tiny_site):
    assert not [p for p in tiny_site.problems if p.page == "notebooks/clean.html"], tiny_site.summary()


def test_an_equation_wider_than_its_column_is_reported_at_both_widths_with_its_tex(tiny_site):
    found = _found(tiny_site, "notebooks/wide_equation.html", "equation")
    assert [re.match(r"at (\d+) px", p.detail).group(1) for p in found] == ["1280", "400"], tiny_site.summary()
    for p in found:
        wide, column = map(float, re.search(r"is (\d+) px wide in a (\d+) px column", p.detail).groups())
        assert wide > column > 300
        assert "'y = a_{1} x_{1} + a_{2} x_{2}" in p.detail and p.detail.endswith("...'")
    narrow = re.search(r"in a (\d+) px column", found[1].detail).group(1)
    assert int(narrow) <= 400 - 2 * 16
    # the page itself does not scroll: the display is the one thing too wide ... unless it pushes the body out
    tagged = _found(tiny_site, "notebooks/tagged_equation.html", "equation")
    assert [re.match(r"at (\d+) px", p.detail).group(1) for p in tagged] == ["1280", "400"], tiny_site.summary()


def test_an_equation_that_fits_only_on_a_wide_screen_is_reported_at_400_px(tiny_site):
    found = _found(tiny_site, "notebooks/narrow_equation.html", "equation")
    assert [re.match(r"at (\d+) px", p.detail).group(1) for p in found] == ["400"], tiny_site.summary()


def test_an_equation_marked_to_scroll_is_counted_not_reported(tiny_site):
    assert not _found(tiny_site, "notebooks/scrolls_by_design.html", "equation"), tiny_site.summary()
    assert tiny_site.wide_by_design == 2   # measured at 1280 and at 400 px


def test_a_table_or_printout_wider_than_a_phone_is_reported(tiny_site):
    for page in ("notebooks/wide_table.html", "notebooks/wide_pre.html"):
        found = _found(tiny_site, page, "overflow")
        assert len(found) == 1, tiny_site.summary()
        width = int(re.search(r"the page is (\d+) px wide", found[0].detail).group(1))
        assert width > 400 and "at 400 px" in found[0].detail
        assert re.search(r"reaching past the edge: (table|pre)", found[0].detail), found[0].detail
    # at 1280 px the same pages fit: nothing else is reported on them
    assert all(p.kind == "overflow" for p in tiny_site.problems if p.page in ("notebooks/wide_table.html",
                                                                               "notebooks/wide_pre.html"))


def test_a_chapter_page_whose_first_section_is_below_the_first_screen_is_reported(tiny_site):
    found = _found(tiny_site, "notebooks/late_heading.html", "heading")
    assert len(found) == 1, tiny_site.summary()
    assert "'1.1 The first section'" in found[0].detail
    assert int(re.search(r"starts (\d+) px down", found[0].detail).group(1)) > 1500
    assert not _found(tiny_site, "book/late_heading.html", "heading")   # only chapter pages
    assert not _found(tiny_site, "notebooks/wide_equation.html", "heading")
