"""No typed numbers in the prose: a number the run computes reaches the text through myst-nb's glue.

A markdown cell of a chapter notebook may not type a computed-looking number (a decimal such
as ``0.517`` or a percentage such as ``41 %``) outside math, code, glue roles and quotations,
nor, inside math, an approximate value typed as a result (``\\approx 2.89``).
Numbers that are not computed by the run (a value quoted from the thesis, a constant of the
model) are allowed one by one through the cell's metadata, each with its reason::

    "metadata": {"typed_numbers": {"0.994": "the thesis's pole radius, Sec. 7.2 (a quotation)"}}

Thesis quotations can also be written as block quotes (lines starting with ``>``).
"""

import re
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))

# spans whose numbers are not prose: display and inline math, code, roles (glue, eq, ref, ...),
# directive fences, link targets, HTML comments and attributes
_SKIP = re.compile(
    r"\$\$.*?\$\$|\$[^$\n]+\$|```.*?```|`[^`\n]*`|\{[\w:-]+\}`[^`]*`|\]\([^)]*\)|<!--.*?-->|<[^>]+>",
    flags=re.S,
)
# references to the thesis's numbered things: never computed
_REFERENCE = re.compile(
    r"(?:Eqs?\.|Equations?|Figs?\.|Figures?|Sections?|Secs?\.|Tables?|Algorithms?|Chapters?|Ch\.|Exercises?|Ex\.|"
    r"Lemmas?|Appendix|Assumptions?|pp?\.|Theorem|Part|version|v)\s*\(?\d+(?:\.\d+)*[a-z]?\)?"
    r"(?:\s*(?:-|–|,|and|to)\s*\(?\d+(?:\.\d+)*[a-z]?\)?)*",
    flags=re.I,
)
_EQUATION = re.compile(r"\(\d+\.\d+[a-z]?\)")           # (6.18), (4.19a)
_HEADING = re.compile(r"^(#+\s*)\d+(?:\.\d+)*", flags=re.M)   # "## 5.1 Identification": a section number
_DOTTED = re.compile(r"\b\d+(?:\.\d+){2,}\b")            # 7.1.7, 3.2.2: sections and versions
_NUMBER = re.compile(r"(?<![\w.])(?:\d+\.\d+|\d+(?:\.\d+)?\s?%)(?![\w.])")
# inside math, an approximate value is a result typed in: "$\sigma = 5/\sqrt{3} \approx 2.89$"
_MATH = re.compile(r"\$\$.*?\$\$|\$[^$\n]+\$", flags=re.S)
_APPROX = re.compile(r"\\approx\s*(-?\d+\.\d+)")


def typed_numbers(text):
    """The computed-looking numbers of a markdown text, outside math, code, roles, quotes and references."""
    lines = [ln for ln in text.splitlines() if not ln.lstrip().startswith(">")]
    text = "\n".join(lines)
    approx = [n for m in _MATH.finditer(text) for n in _APPROX.findall(m.group(0))]
    for pattern in (_SKIP, _HEADING, _REFERENCE, _EQUATION, _DOTTED):
        text = pattern.sub(" ", text)
    return [m.group(0).replace(" ", "") for m in _NUMBER.finditer(text)] + approx


def test_the_detector_finds_typed_numbers_and_ignores_the_rest():
    text = ("The median is 0.517 against 0.990, R is zero in 41 % of replicas. See Eq. (6.18), "
            "Sec. 7.1.7, Figs. 7.1-7.14, Table 7.1 and $\\rho = 0.994$; `x = 0.5`; "
            "{glue:text}`fit_gap` points; version 3.2.2.\n> the thesis reports 24.5\n## 5.1 Identification "
            "$\\sigma = 5/\\sqrt{3} \\approx 2.89$ and $$x \\approx 1$$")
    assert typed_numbers(text) == ["0.517", "0.990", "41%", "2.89"]


def _violations(path):
    nb = nbformat.read(path, as_version=4)
    out = []
    for i, cell in enumerate(nb.cells):
        if cell.cell_type != "markdown":
            continue
        allowed = {str(k).replace(" ", "") for k in cell.metadata.get("typed_numbers", {})}
        for reason in cell.metadata.get("typed_numbers", {}).values():
            assert str(reason).strip(), f"{path.name}, cell {i}: every allowed typed number needs a reason"
        for num in typed_numbers(cell.source):
            if num not in allowed:
                out.append(f"cell {i}: {num}")
    return out


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_no_typed_numbers_in_the_prose(path):
    bad = _violations(path)
    assert not bad, (f"{path.name} types numbers in its prose (glue them, or allow them in the cell's "
                     f"'typed_numbers' metadata with a reason): {bad}")
