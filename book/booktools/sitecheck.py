"""Check the built book in a real browser: headless Chromium driven by Playwright.

Every HTML page of the book is served from a local HTTP server and opened in Chromium.
On each page the check records a problem when

* the browser logs a console error, a script raises, or a request fails (status >= 400);
* an image does not load (zero natural size) or has no alt text;
* an internal link points to a file that is not in the site, or to an anchor that the
  target page does not define;
* MathJax has not rendered the page's equations: math left as source, raw TeX such as
  ``\\(`` or ``\\frac`` visible outside code, or a MathJax error box;
* an exercise solution is not folded when the page opens, or does not open on click;
* a displayed equation is wider than its column (clipped, or scrolling sideways) at 1280 px
  or at 400 px viewport width: the report names the equation by the start of its TeX and
  gives both widths (a display inside an element of class ``wide-display`` scrolls by
  design and is only counted);
* at 400 px, the page body is wider than the screen (the reader would scroll sideways);
* on a chapter page (``notebooks/*.html``), the first section heading (the first ``h2`` of
  the article, after the page title) is not within the first screen: 900 px at 1300 x 900.

Once per site it also checks that the search page finds a word (``"Kalman"``) and that
the theme switcher toggles dark mode. A screenshot of every page is saved on request.

Usage::

    python -m booktools.sitecheck _build/html --screenshots _build/screenshots

The browser is Debian's Chromium (``/usr/bin/chromium``, or ``$DDFILTER_CHROMIUM``);
``./run test`` installs it when missing. Playwright drives it: no browser is downloaded.
"""

from __future__ import annotations

import argparse
import functools
import html.parser
import http.server
import os
import re
import sys
import threading
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote, urljoin, urlsplit

__all__ = ["Problem", "NARROW", "WIDE", "FIRST_SCREEN", "SiteReport", "SiteCheckError", "check_site", "serve", "site_pages", "chromium_executable", "main"]

ENV_CHROMIUM = "DDFILTER_CHROMIUM"
CHROMIUM_ARGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
WIDE = {"width": 1280, "height": 900}
"""The viewport every page is opened at (and its displayed equations measured at)."""
NARROW = {"width": 400, "height": 900}
"""The small screen: displayed equations measured again, and the page body must not be wider."""
FIRST_SCREEN = {"width": 1300, "height": 900}
"""A chapter page's first section heading must lie within this first screen."""
_CHAPTER_PAGE = re.compile(r"(^|/)notebooks/[^/]+\.html$")
SKIPPED_PAGES = {"genindex.html", "search.html", "py-modindex.html"}
_REFRESH = re.compile(r"""<meta[^>]+http-equiv=["']refresh["'][^>]+content=["'][^"']*url=([^"']+)["']""", re.I)

# What the page reports about itself once MathJax has finished (or is known absent).
_PAGE_PROBE = r"""
async () => {
  const mj = window.MathJax;
  if (mj && mj.startup && mj.startup.promise) {  // typesetting done, or 20 s at most
    await Promise.race([mj.startup.promise, new Promise(done => setTimeout(done, 20000))]);
  }
  const main = document.querySelector('main') || document.body;
  const skip = new Set(['PRE', 'CODE', 'SCRIPT', 'STYLE', 'TEXTAREA', 'MJX-CONTAINER', 'MJX-ASSISTIVE-MML']);
  const raw = [];
  const walker = document.createTreeWalker(main, NodeFilter.SHOW_TEXT);
  const tex = /\\\(|\\\[|\$\$|\\begin\{|\\(frac|hat|mathbf|mathcal|top|sum|left|right|alpha|varepsilon|sigma)\b/;
  while (walker.nextNode()) {
    const node = walker.currentNode;
    let el = node.parentElement, inside = false;
    while (el && el !== main.parentElement) {
      if (skip.has(el.tagName) || el.classList.contains('highlight')) { inside = true; break; }
      el = el.parentElement;
    }
    if (!inside && tex.test(node.textContent)) { raw.push(node.textContent.trim().slice(0, 80)); }
  }
  // TeX that MathJax could not typeset: an error box, or an undefined macro that the
  // noundefined extension shows in red.
  const mathErrors = Array.from(document.querySelectorAll('mjx-merror')).map(e => e.getAttribute('data-mjx-error') || e.textContent);
  if (mj && mj.startup && mj.startup.document && mj.startup.toMML) {
    for (const item of mj.startup.document.math) {
      const mml = mj.startup.toMML(item.root);
      if (/mathcolor="red"/.test(mml)) { mathErrors.push('undefined macro in ' + item.math.slice(0, 80)); }
    }
  }
  return {
    images: Array.from(document.images).map(img => ({
      src: img.getAttribute('src'), ok: img.complete && img.naturalWidth > 0, alt: (img.getAttribute('alt') || '').trim()})),
    links: Array.from(document.querySelectorAll('a[href]')).map(a => a.href),
    mathSource: document.querySelectorAll('span.math, div.math').length,
    mathRendered: document.querySelectorAll('mjx-container').length,
    mathErrors: mathErrors,
    rawTex: raw.slice(0, 5),
    solutions: document.querySelectorAll('div.solution.dropdown').length,
    unfoldable: Array.from(document.querySelectorAll('div.solution:not(.dropdown)')).map(e => e.id || 'a solution'),
  };
}
"""


# Where the displayed equations, the page body and the first section heading lie at the current viewport.
_LAYOUT_PROBE = r"""
() => {
  const px = v => parseFloat(v) || 0;
  const article = document.querySelector('article') || document.querySelector('main') || document.body;
  const artStyle = getComputedStyle(article);
  const artColumn = article.clientWidth - px(artStyle.paddingLeft) - px(artStyle.paddingRight);
  const source = new Map();   // mjx-container -> its TeX, from MathJax's own list of the page's math
  const mj = window.MathJax;
  if (mj && mj.startup && mj.startup.document && mj.startup.document.math) {
    for (const item of mj.startup.document.math) {
      if (item.typesetRoot) { source.set(item.typesetRoot, item.math); }
    }
  }
  const equations = [];
  let byDesign = 0;
  for (const c of document.querySelectorAll('mjx-container[display="true"]')) {
    if (c.getClientRects().length === 0) { continue; }        // folded away: measured when shown
    if (c.closest('.wide-display')) { byDesign += 1; continue; }
    const math = c.querySelector('mjx-math') || c;
    const width = Math.max(math.getBoundingClientRect().width, math.scrollWidth, c.scrollWidth,
                           c.getBoundingClientRect().width, px(c.style.minWidth), px(math.style.minWidth));
    const parent = c.parentElement;
    const ps = getComputedStyle(parent);
    const column = Math.min(parent.clientWidth - px(ps.paddingLeft) - px(ps.paddingRight), artColumn);
    const mml = c.querySelector('mjx-assistive-mml');
    let tex = source.get(c) || (mml ? mml.textContent : c.textContent) || '';
    tex = tex.replace(/\s+/g, ' ').trim();
    equations.push({tex: tex.slice(0, 60) + (tex.length > 60 ? '...' : ''), width: width, column: column});
  }
  const inner = window.innerWidth;
  // what makes the page too wide: the outermost elements reaching past the right edge, else the innermost
  // ones whose own content spills past it (a long line of a printout)
  const wide = [];
  if (document.documentElement.scrollWidth > inner + 1) {
    const reach = [], spill = [], clips = new Map();
    const clipped = el => {   // inside a box that clips or scrolls its overflow: not the page's overflow
      const chain = [];
      let hit = false;
      for (let a = el.parentElement; a && a !== document.body; a = a.parentElement) {
        if (clips.has(a)) { hit = clips.get(a); break; }
        chain.push(a);
        if (getComputedStyle(a).overflowX !== 'visible') { hit = true; break; }
      }
      for (const a of chain) { clips.set(a, hit); }
      return hit;
    };
    for (const el of document.body.querySelectorAll('*')) {
      if (clipped(el)) { continue; }
      if (getComputedStyle(el).position === 'fixed') { clips.set(el, true); continue; }   // never scrolls the page
      const r = el.getBoundingClientRect();
      if (r.width === 0) { continue; }
      const p = el.parentElement && el.parentElement.getBoundingClientRect();
      if (r.right > inner + 1) {
        if (!(p && p.right > inner + 1)) { reach.push([el, r.right]); }
      } else if (r.left + el.scrollWidth > inner + 1 && getComputedStyle(el).overflowX === 'visible') {
        spill.push([el, r.left + el.scrollWidth]);
      }
    }
    const innermost = spill.filter(([el]) => !spill.some(([d]) => d !== el && el.contains(d)) &&
                                             !reach.some(([d]) => el.contains(d) || d.contains(el)));
    for (const [el, right] of reach.concat(innermost).slice(0, 3)) {
      const cls = typeof el.className === 'string' ? el.className.trim() : '';
      wide.push(el.tagName.toLowerCase() + (el.id ? '#' + el.id : '') + (cls ? '.' + cls.split(/\s+/).join('.') : '')
                + ' (' + Math.round(right) + ' px)');
    }
  }
  let heading = null;
  const h2 = article.querySelector('h2');
  if (h2) {
    const r = h2.getBoundingClientRect();
    heading = {text: h2.textContent.replace(/[#¶\s]+$/, '').replace(/\s+/g, ' ').trim().slice(0, 60),
               top: r.top + window.scrollY, bottom: r.bottom + window.scrollY};
  }
  return {equations: equations, byDesign: byDesign, innerWidth: inner,
          scrollWidth: document.documentElement.scrollWidth,
          articleWidth: article.getBoundingClientRect().width, wide: wide, heading: heading};
}
"""


class SiteCheckError(RuntimeError):
    """The browser check could not run (no site, no browser)."""


@dataclass(frozen=True)
class Problem:
    """One thing wrong with one page: ``kind`` is console, request, image, alt, link,
    anchor, math, equation (wider than its column), overflow (page body wider than a small
    screen), heading (first section heading below the first screen), solution, search or theme."""

    page: str
    kind: str
    detail: str

    def __str__(self):
        return f"{self.page}: [{self.kind}] {self.detail}"


@dataclass
class SiteReport:
    """What :func:`check_site` found."""

    pages: list
    problems: list = field(default_factory=list)
    screenshots: list = field(default_factory=list)
    links_checked: int = 0
    images_checked: int = 0
    equations_rendered: int = 0
    equations_measured: int = 0
    wide_by_design: int = 0
    seconds: float = 0.0

    @property
    def ok(self):
        return not self.problems

    def summary(self):
        head = (f"{len(self.pages)} pages, {self.images_checked} images, {self.links_checked} internal links, "
                f"{self.equations_rendered} equations rendered, {self.equations_measured} display widths measured "
                f"({self.wide_by_design} scrolling by design), {len(self.problems)} problems, {self.seconds:.1f} s")
        return "\n".join([head] + [f"  - {p}" for p in self.problems])


def chromium_executable():
    """The Chromium binary: ``$DDFILTER_CHROMIUM`` or Debian's ``/usr/bin/chromium``."""
    exe = Path(os.environ.get(ENV_CHROMIUM, "/usr/bin/chromium"))
    if not exe.is_file():
        raise SiteCheckError(
            f"no Chromium at {exe}: install Debian's package (apt-get install chromium; ./run test does it) "
            f"or set {ENV_CHROMIUM} to a Chromium binary")
    return str(exe)


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args):
        pass


class _QuietServer(http.server.ThreadingHTTPServer):
    def handle_error(self, request, client_address):
        if not isinstance(sys.exc_info()[1], (BrokenPipeError, ConnectionResetError)):   # a tab closed mid-reply
            super().handle_error(request, client_address)


@contextmanager
def serve(root):
    """Serve folder ``root`` on a free localhost port; yields the base URL (ending in ``/``)."""
    handler = functools.partial(_QuietHandler, directory=str(root))
    server = _QuietServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


def site_pages(html_dir):
    """The book's pages (relative paths), without Sphinx's generated index and search pages."""
    html_dir = Path(html_dir)
    pages = []
    for path in sorted(html_dir.rglob("*.html")):
        rel = path.relative_to(html_dir).as_posix()
        if rel.split("/")[0] in {"_static", "_sources", "_images", "_downloads"} or rel in SKIPPED_PAGES:
            continue
        pages.append(rel)
    return pages


class _Anchors(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.ids = set()

    def handle_starttag(self, tag, attrs):
        for name, value in attrs:
            if name == "id" or (tag == "a" and name == "name"):
                self.ids.add(value)


def _anchors(path, cache):
    if path not in cache:
        parser = _Anchors()
        parser.feed(path.read_text(encoding="utf-8", errors="replace"))
        cache[path] = parser.ids
    return cache[path]


def _check_links(page, links, base, html_dir, cache):
    problems, checked = [], 0
    for href in sorted(set(links)):
        if not href.startswith(base):
            continue  # another site, mailto:, javascript:
        parts = urlsplit(href)
        rel = unquote(parts.path[len(urlsplit(base).path):])
        target = html_dir / rel
        if rel == "" or rel.endswith("/"):
            target = target / "index.html"
        checked += 1
        if not target.is_file():
            problems.append(Problem(page, "link", f"{href[len(base):]} points to {rel or 'index.html'}, which is not in the site"))
            continue
        frag = unquote(parts.fragment)
        if frag and target.suffix == ".html" and frag not in _anchors(target, cache):
            problems.append(Problem(page, "anchor", f"{href[len(base):]}: {target.name} has no anchor #{frag}"))
    return problems, checked


def _redirects(html_dir, pages):
    """Page -> target of its meta refresh, for the pages that only forward elsewhere."""
    found = {}
    for rel in pages:
        m = _REFRESH.search((html_dir / rel).read_text(encoding="utf-8", errors="replace"))
        if m:
            found[rel] = m.group(1).strip()
    return found


def _page_problems(rel, probe, base, html_dir, anchor_cache, report):
    """The problems of one page from what :data:`_PAGE_PROBE` returned; updates the report's counts."""
    problems = []
    for img in probe["images"]:
        if not img["ok"]:
            problems.append(Problem(rel, "image", f"{img['src']} did not load"))
        if not img["alt"] or img["alt"].rsplit("/", 1)[-1] == (img["src"] or "").rsplit("/", 1)[-1]:
            # Sphinx falls back to the file name when a notebook gives no alt text
            problems.append(Problem(rel, "alt", f"{img['src']} has no alt text"))
    link_problems, checked = _check_links(rel, probe["links"], base, html_dir, anchor_cache)
    problems += link_problems
    if probe["mathSource"] and not probe["mathRendered"]:
        problems.append(Problem(rel, "math", f"{probe['mathSource']} equations left unrendered (MathJax did not run)"))
    problems += [Problem(rel, "math", f"MathJax error: {err}") for err in probe["mathErrors"]]
    problems += [Problem(rel, "math", f"raw TeX visible: {text!r}") for text in probe["rawTex"]]
    problems += [Problem(rel, "solution", f"{label} is not a dropdown: it is shown unfolded") for label in probe["unfoldable"]]
    report.images_checked += len(probe["images"])
    report.links_checked += checked
    report.equations_rendered += probe["mathRendered"]
    return problems


def _check_solutions(page_obj, page, timeout_ms=3000):
    """Every solution dropdown of the page is folded and opens when its title is clicked.

    All titles are clicked first, then the bodies are waited for together: a page whose
    dropdowns are all broken costs one ``timeout_ms``, not one per solution.
    """
    problems, clicked = [], []
    solutions = page_obj.locator("div.solution.dropdown")
    for i in range(solutions.count()):
        sol = solutions.nth(i)
        body = sol.locator(":scope > :not(.admonition-title)").first
        label = sol.get_attribute("id") or f"solution {i + 1}"
        if body.count() == 0:
            problems.append(Problem(page, "solution", f"{label} has no content"))
            continue
        if body.is_visible():
            problems.append(Problem(page, "solution", f"{label} is open when the page loads (should be folded)"))
            continue
        # where a reader clicks: the title text (book.css keeps its link to the exercise from
        # swallowing the click)
        sol.locator(".admonition-title").first.click()
        clicked.append((label, body))
    deadline = time.perf_counter() + timeout_ms / 1000
    for label, body in clicked:
        try:
            body.wait_for(state="visible", timeout=max(1.0, 1000 * (deadline - time.perf_counter())))
        except Exception:
            problems.append(Problem(page, "solution", f"{label} does not open when its title is clicked"))
    return problems


def _check_search(browser_page, base, term):
    failed = []   # the search index is a script of the search page: without it no search can finish
    browser_page.on("response", lambda r: failed.append(r.status) if r.url.endswith("/searchindex.js")
                    and r.status >= 400 else None)
    browser_page.on("requestfailed", lambda r: failed.append(r.failure) if r.url.endswith("/searchindex.js") else None)
    browser_page.goto(f"{base}search.html?q={term}", wait_until="load")
    if failed:
        return [Problem("search.html", "search", f"searching for {term!r} listed no page: searchindex.js did not load "
                                                 f"({failed[0]})")]
    try:
        browser_page.wait_for_selector("ul.search li", timeout=15000)  # the first result
    except Exception:
        return [Problem("search.html", "search", f"searching for {term!r} listed no page")]
    return []


def _check_theme(browser_page, base, page):
    browser_page.goto(base + page, wait_until="load")
    button = browser_page.locator("button.theme-switch-button").first
    if button.count() == 0:
        return [Problem(page, "theme", "no theme switch button")]
    seen = set()
    for _ in range(3):  # the switcher cycles light -> dark -> auto
        button.click()
        seen.add(browser_page.evaluate("document.documentElement.dataset.theme"))
    return [] if "dark" in seen else [Problem(page, "theme", f"theme switcher never selects dark mode (saw {sorted(seen)})")]


def check_site(html_dir, *, pages=None, screenshot_dir=None, search_term="Kalman", site_checks=True,
               executable=None, timeout_ms=120000):
    """Open every page of the built book ``html_dir`` in headless Chromium; see the module docstring.

    Parameters
    ----------
    html_dir : path
        The built HTML book (``_build/html``).
    pages : list of str, optional
        Pages to open, relative to ``html_dir`` (default: every page but the generated
        index and search pages).
    screenshot_dir : path, optional
        Save a viewport screenshot of every page here, named after the page.
    search_term : str, default "Kalman"
        Word the search page must find.
    site_checks : bool, default True
        Also check search and the dark-mode switcher.
    executable : str, optional
        Chromium binary (default :func:`chromium_executable`).

    Returns
    -------
    SiteReport

    Raises
    ------
    SiteCheckError
        When ``html_dir`` has no ``index.html`` or no browser can be started.
    """
    from playwright.sync_api import sync_playwright

    html_dir = Path(html_dir).resolve()
    if not (html_dir / "index.html").is_file():
        raise SiteCheckError(f"{html_dir} is not a built book (no index.html); build it with ./run book")
    pages = site_pages(html_dir) if pages is None else list(pages)
    missing = [p for p in pages if not (html_dir / p).is_file()]
    if missing:
        raise SiteCheckError(f"pages not in {html_dir}: {missing}")
    executable = executable or chromium_executable()
    if screenshot_dir is not None:
        screenshot_dir = Path(screenshot_dir)
        screenshot_dir.mkdir(parents=True, exist_ok=True)
    report = SiteReport(pages=pages)
    everything = site_pages(html_dir)
    redirects = _redirects(html_dir, set(pages) | set(everything))
    landing = next((p for p in everything if p not in redirects), "index.html")
    start = time.perf_counter()
    anchor_cache = {}
    with serve(html_dir) as base, sync_playwright() as pw:
        try:
            browser = pw.chromium.launch(executable_path=executable, args=CHROMIUM_ARGS)
        except Exception as exc:
            raise SiteCheckError(f"could not start Chromium ({executable}): {exc}") from exc
        try:
            context = browser.new_context(viewport=WIDE)
            context.set_default_timeout(timeout_ms)
            for rel in pages:
                if rel in redirects:  # jupyter-book's root index.html forwards to the landing page
                    link_problems, checked = _check_links(rel, [urljoin(base + rel, redirects[rel])], base, html_dir,
                                                          anchor_cache)
                    report.problems += link_problems
                    report.links_checked += checked
                    continue
                report.problems += _open_page(context, rel, base, html_dir, anchor_cache, report, screenshot_dir)
            if site_checks:
                page_obj = context.new_page()
                report.problems += _check_search(page_obj, base, search_term)
                report.problems += _check_theme(page_obj, base, landing)
                page_obj.close()
        finally:
            browser.close()
    report.seconds = time.perf_counter() - start
    return report


def _layout(page_obj, viewport):
    """Resize the tab to ``viewport``, let it lay out again, and return :data:`_LAYOUT_PROBE`'s answer."""
    page_obj.set_viewport_size(viewport)
    page_obj.evaluate("() => new Promise(done => requestAnimationFrame(() => requestAnimationFrame(done)))")
    page_obj.evaluate("window.scrollTo(0, 0)")
    return page_obj.evaluate(_LAYOUT_PROBE)


def _equation_problems(rel, layout, viewport, report):
    """A problem for every displayed equation wider than its column at this viewport."""
    report.equations_measured += len(layout["equations"])
    report.wide_by_design += layout["byDesign"]
    return [Problem(rel, "equation", f"at {viewport['width']} px a displayed equation is {eq['width']:.0f} px wide in a "
                                     f"{eq['column']:.0f} px column (clipped or scrolling): {eq['tex']!r}")
            for eq in layout["equations"] if eq["width"] > eq["column"] + 1]


def _overflow_problems(rel, layout):
    """A problem when the page body (or its article) is wider than the small screen."""
    inner = layout["innerWidth"]
    if layout["scrollWidth"] <= inner + 1 and layout["articleWidth"] <= inner + 1:
        return []
    culprits = f"; reaching past the edge: {', '.join(layout['wide'])}" if layout["wide"] else ""
    return [Problem(rel, "overflow", f"at {inner} px the page is {layout['scrollWidth']} px wide and its article "
                                     f"{layout['articleWidth']:.0f} px: the reader scrolls sideways{culprits}")]


def _heading_problems(rel, layout, screen=FIRST_SCREEN):
    """A problem when the article's first section heading ends below the first screen."""
    heading = layout["heading"]
    if heading is None or heading["bottom"] <= screen["height"]:
        return []
    return [Problem(rel, "heading", f"the first section heading {heading['text']!r} starts {heading['top']:.0f} px down, "
                                    f"below the first screen ({screen['height']} px at {screen['width']} x "
                                    f"{screen['height']})")]


def _open_page(context, rel, base, html_dir, anchor_cache, report, screenshot_dir):
    """Open one page in a new tab and return its problems, browser events included.

    At :data:`WIDE` (the context's viewport): the page's own checks and its displayed equations; at
    :data:`FIRST_SCREEN`, on a chapter page, its first section heading; back at :data:`WIDE`, the
    solutions and the screenshot; at :data:`NARROW`, the displayed equations again and the body's width.
    """
    page_obj = context.new_page()
    events = []
    page_obj.on("console", lambda m: events.append(("console", m.text)) if m.type == "error" else None)
    page_obj.on("pageerror", lambda exc: events.append(("console", f"script error: {exc}")))
    page_obj.on("requestfailed", lambda r: events.append(("request", f"{r.url} failed: {r.failure}")))
    page_obj.on("response", lambda r: events.append(("request", f"{r.url} answered {r.status}")) if r.status >= 400 else None)
    page_obj.set_viewport_size(WIDE)
    page_obj.goto(base + rel, wait_until="load")
    probe = page_obj.evaluate(_PAGE_PROBE)
    problems = _page_problems(rel, probe, base, html_dir, anchor_cache, report)
    problems += _equation_problems(rel, _layout(page_obj, WIDE), WIDE, report)
    if _CHAPTER_PAGE.search(rel):
        problems += _heading_problems(rel, _layout(page_obj, FIRST_SCREEN))
        _layout(page_obj, WIDE)
    if probe["solutions"]:
        problems += _check_solutions(page_obj, rel)
    if screenshot_dir is not None:
        page_obj.evaluate("window.scrollTo(0, 0)")
        shot = screenshot_dir / (rel.replace("/", "__").removesuffix(".html") + ".png")
        page_obj.screenshot(path=str(shot))
        report.screenshots.append(shot)
    narrow = _layout(page_obj, NARROW)
    problems += _equation_problems(rel, narrow, NARROW, report)
    problems += _overflow_problems(rel, narrow)
    problems += [Problem(rel, kind, detail) for kind, detail in events]
    page_obj.close()
    return problems


def main(argv=None):
    from booktools.execution import lines_as_they_come

    lines_as_they_come()
    parser = argparse.ArgumentParser(prog="python -m booktools.sitecheck", description=__doc__.splitlines()[0])
    parser.add_argument("html", type=Path, nargs="?", default=Path("_build/html"), help="the built book (default _build/html)")
    parser.add_argument("--screenshots", type=Path, default=None, help="folder for a screenshot of every page")
    parser.add_argument("--page", action="append", default=None, help="check only this page (repeatable)")
    args = parser.parse_args(argv)
    try:
        report = check_site(args.html, pages=args.page, screenshot_dir=args.screenshots)
    except SiteCheckError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(report.summary())
    return 0 if report.ok else 1


if __name__ == "__main__":
    sys.exit(main())
