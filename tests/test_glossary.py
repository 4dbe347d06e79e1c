"""The glossary page: every verdict word and solution name is defined, every {term} names a term.

``book/glossary.md`` holds MyST ``{glossary}`` blocks. Sphinx matches a ``{term}`` role to a
glossary entry regardless of case, and the build (``-W``) fails on an undefined one; this test
finds a typo without building, and ties the page to the package's vocabulary: the verdicts of
:mod:`ddfilter_lite.claims` and the solutions registered in
:mod:`ddfilter_lite.comparison.solutions`.
"""

import re
from pathlib import Path

import nbformat
import pytest
import yaml

from ddfilter_lite import claims
from ddfilter_lite.comparison.solutions import REGISTRY

ROOT = Path(__file__).resolve().parents[1]
GLOSSARY = ROOT / "book" / "glossary.md"

_BLOCK = re.compile(r"^(`{3,})\{glossary\}[^\n]*\n(.*?)^\1\s*$", flags=re.M | re.S)
_TERM_ROLE = re.compile(r"\{term\}`([^`]+)`")


def glossary_terms(text):
    """The terms a MyST page defines, lower-cased as Sphinx matches them: the unindented lines of its glossaries."""
    terms = []
    for block in _BLOCK.finditer(text):
        for line in block.group(2).splitlines():
            if line.strip() and not line[0].isspace() and not line.startswith(":"):
                terms.append(line.strip().lower())
    return terms


def term_uses(text):
    """The targets of the {term} roles of a text: ``{term}`title <target>``` names ``target``."""
    out = []
    for body in _TERM_ROLE.findall(text):
        m = re.fullmatch(r"(?s).*?<([^<>]+)>\s*", body)
        out.append(" ".join((m.group(1) if m else body).split()).lower())
    return out


def _pages():
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        yield path.name, "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
    for path in sorted((ROOT / "book").glob("*.md")):
        yield path.name, path.read_text(encoding="utf-8")


TERMS = glossary_terms(GLOSSARY.read_text(encoding="utf-8"))


def test_the_parser_reads_grouped_terms_and_roles_with_titles():
    text = ("# G\n\n```{glossary}\n:sorted:\nDCM\nICM\n  Two methods, with $x$.\n\n  More text.\n\n"
            "Standard QhatRhat\n  A solution.\n```\n\nnot a term\n")
    assert glossary_terms(text) == ["dcm", "icm", "standard qhatrhat"]
    uses = term_uses("{term}`ICM`, {term}`Standard <Standard QhatRhat>` and {term}`the\nDCM <DCM>`")
    assert uses == ["icm", "standard qhatrhat", "dcm"]


def test_every_term_is_defined_once():
    doubles = sorted({t for t in TERMS if TERMS.count(t) > 1})
    assert not doubles, f"glossary terms defined twice: {doubles}"
    assert len(TERMS) >= 40, TERMS


def test_every_verdict_word_has_an_entry():
    # the five verdicts, and the ledger's mark of a verdict that resampling flips
    words = [*claims.VERDICTS, "UNSTABLE"]
    missing = [w for w in words if w.lower() not in TERMS]
    assert not missing, f"verdicts without a glossary entry: {missing}"


def test_every_registered_solution_has_an_entry():
    missing = [name for name in REGISTRY if name.lower() not in TERMS]
    assert not missing, f"solutions without a glossary entry: {missing}"
    assert claims.STANDARD_SOLUTION.lower() in TERMS and claims.ORACLE.lower() in TERMS


@pytest.mark.parametrize(("name", "text"), list(_pages()), ids=[name for name, _ in _pages()])
def test_every_term_role_names_a_defined_term(name, text):
    undefined = sorted({t for t in term_uses(text) if t not in TERMS})
    assert not undefined, f"{name} links to terms the glossary does not define: {undefined}"


@pytest.mark.parametrize(("name", "text"), [(n, t) for n, t in _pages() if n != GLOSSARY.name],
                         ids=[n for n, _ in _pages() if n != GLOSSARY.name])
def test_a_page_links_each_term_once(name, text):
    # only its first use: a page that links a term again links it where the reader already knows it
    uses = term_uses(text)
    again = sorted({t for t in uses if uses.count(t) > 1})
    assert not again, f"{name} links these terms more than once: {again}"


def test_a_typo_in_a_term_role_is_found():
    uses = term_uses("the {term}`NRMSE` fit and the {term}`portmantau p-value`")
    assert [t for t in uses if t not in TERMS] == ["portmantau p-value"]


def test_the_chapter_pages_link_to_the_glossary():
    # each chapter page links at least one term; Chapter 7's pages link the acronyms they use
    pages = dict(_pages())
    for stem in ("ch02_intuition", "ch03_kalman", "ch04_lorenz", "ch05_standard", "ch06_direct",
                 "ch07_univariate", "ch07_multivariate", "ch07_sweep", "headline"):
        assert term_uses(pages[f"{stem}.ipynb"]), f"{stem} links no glossary term"
    for stem in ("ch07_univariate", "ch07_multivariate"):
        used = set(term_uses(pages[f"{stem}.ipynb"]))
        missing = {"nrmse", "oe", "arx", "iv", "als", "n_id"} - used
        assert not missing, f"{stem} does not link {sorted(missing)}"


def test_the_glossary_is_in_the_table_of_contents_after_the_ledger():
    toc = yaml.safe_load((ROOT / "_toc.yml").read_text(encoding="utf-8"))
    about = next(p for p in toc["parts"] if p["caption"] == "About this book")
    files = [c["file"] for c in about["chapters"]]
    assert files[files.index("book/claims_ledger") + 1] == "book/glossary"
