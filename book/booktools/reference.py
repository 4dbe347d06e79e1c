"""The appendix *The ddfilter_lite reference*, written by the build from the package itself.

The appendix is an index page and one page per group of the package (the top-level modules,
then ``foundations``, ``standard``, ``direct``, ``engine``, ``comparison`` and ``claims``); Sphinx autodoc renders each
module's public names from their docstrings. It is generated at every build (into the staged
site), so a new module can never be left off. One page per group keeps every page small enough
for a browser to lay out quickly (one page for the whole package was 0.9 MB of HTML).
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path

__all__ = ["SECTIONS", "INDEX_PAGE", "LINKS_TAG", "reference_modules", "reference_pages", "reference_markdown",
           "used_names", "links_markdown", "sync_links"]

#: The subpackages in the thesis's order, with their section titles.
SECTIONS = {"foundations": "Foundations (Chapters 2-3)", "standard": "The standard solution (Chapter 5)",
            "direct": "The direct solution (Chapters 4 and 6)", "engine": "The Monte-Carlo engine",
            "comparison": "The comparison (Chapter 7 and beyond)",
            "claims": "The claims ledger (rules, registry, stability)"}
#: The appendix's index page, relative to the book's root (without suffix), as ``_toc.yml`` names it.
INDEX_PAGE = "book/reference"
_TOP = "package"


def reference_modules():
    """``{section title: [module names]}``: every public module of ``ddfilter_lite``, top-level ones first."""
    import ddfilter_lite

    out = {"The package": [f"ddfilter_lite.{m.name}" for m in pkgutil.iter_modules(ddfilter_lite.__path__)
                           if not m.ispkg and not m.name.startswith("_")]}
    for sub, title in SECTIONS.items():
        pkg = importlib.import_module(f"ddfilter_lite.{sub}")
        out[title] = [f"ddfilter_lite.{sub}.{m.name}" for m in pkgutil.iter_modules(pkg.__path__)
                      if not m.name.startswith("_")]
    return out


def _page_names():
    """``{section title: page path}`` in the order of :func:`reference_modules`."""
    keys = [_TOP, *SECTIONS]
    return {title: f"{INDEX_PAGE}_{key}" for key, title in zip(keys, reference_modules())}


def reference_pages():
    """``{page path without suffix: MyST source}``: the index page first, then one page per group."""
    modules = reference_modules()
    names = _page_names()
    index = ["# The ddfilter_lite reference", "",
             "Every public function and class of the science package, generated from its docstrings",
             "(Sphinx autodoc with napoleon's numpy style), one page per part of the package. The package",
             "re-exports every name at the top, so `from ddfilter_lite import fit_oe` works; each entry",
             "sits in the module that defines it. Equation numbers refer to the thesis. Examples marked",
             "`>>>` run as doctests in `./run test`.", ""]
    pages = {}
    for title, mods in modules.items():
        page = names[title]
        index.append(f"- [{title}]({page.rsplit('/', 1)[-1]}.md): " + ", ".join(f"`{m.rsplit('.', 1)[-1]}`" for m in mods))
        body = [f"# {title}", ""]
        for name in mods:
            body += ["```{eval-rst}", f".. automodule:: {name}", "   :members:", "```", ""]
        pages[page] = "\n".join(body)
    return {INDEX_PAGE: "\n".join(index) + "\n", **pages}


def reference_markdown():
    """Every page's MyST source joined (what the appendix documents, for checks)."""
    return "\n".join(reference_pages().values())


# -- links from the chapter pages to the reference ------------------------------------------------------------------

#: Tag of the markdown cell of a chapter notebook that links to the package functions it uses.
LINKS_TAG = "package-links"
#: The heading of that cell, the notebook's last: the links close the page, out of the reader's way.
LINKS_HEADING = "## Functions used on this page"


def used_names(nb):
    """The public functions and classes of ``ddfilter_lite`` a notebook imports, as ``{full name: kind}``.

    ``kind`` is ``"func"`` or ``"class"``; the full name is where the object is defined
    (``ddfilter_lite.direct.oe.fit_oe``), which is where the reference documents it.
    Constants and modules are left out: the reference documents them in their module.
    """
    import ast
    import inspect

    found = {}
    for cell in nb["cells"]:
        if cell["cell_type"] != "code":
            continue
        source = "".join(cell["source"]) if isinstance(cell["source"], list) else cell["source"]
        try:
            tree = ast.parse("\n".join(line for line in source.splitlines() if not line.lstrip().startswith(("%", "!"))))
        except SyntaxError:
            continue
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.module or "").split(".")[0] == "ddfilter_lite":
                mod = importlib.import_module(node.module)
                for alias in node.names:
                    obj = getattr(mod, alias.name, None)
                    if inspect.isfunction(obj) or inspect.isclass(obj):
                        if obj.__module__.split(".")[0] == "ddfilter_lite":
                            found[f"{obj.__module__}.{obj.__qualname__}"] = "class" if inspect.isclass(obj) else "func"
    return dict(sorted(found.items()))


def links_markdown(names):
    """The markdown of the links cell for ``{full name: kind}`` (:func:`used_names`)."""
    if not names:
        return ""
    roles = ", ".join(f"{{py:{kind}}}`~{name}`" for name, kind in names.items())
    return (f"{LINKS_HEADING}\n\nThe package functions and classes this page calls, each linked to its entry in the\n"
            f"{{doc}}`reference </{INDEX_PAGE}>`: {roles}.\n")


def sync_links(notebook_paths, check=False):
    """Write (or, with ``check``, only compare) the links cell of each notebook; returns the paths out of date.

    The cell is the markdown cell tagged :data:`LINKS_TAG`, the notebook's last cell (after
    the teacher's claims section): it is moved there, or added there when it is missing.
    """
    import json

    stale = []
    for path in notebook_paths:
        path = Path(path)
        nb = json.loads(path.read_text(encoding="utf-8"))
        text = links_markdown(used_names(nb))
        cells = [c for c in nb["cells"] if LINKS_TAG in c.get("metadata", {}).get("tags", [])]
        current = "".join(cells[0]["source"]) if cells else None
        last = bool(cells) and nb["cells"][-1] is cells[0] and len(cells) == 1
        if (current == text and last) or (not text and current is None):
            continue
        stale.append(path)
        if check:
            continue
        cell = cells[0] if cells else {"cell_type": "markdown", "id": "package-links",
                                       "metadata": {"tags": [LINKS_TAG]}, "source": []}
        cell["source"] = text.splitlines(keepends=True)
        nb["cells"] = [c for c in nb["cells"] if c not in cells] + [cell]
        path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n", encoding="utf-8")
    return stale


if __name__ == "__main__":
    import sys

    paths = sorted((Path(__file__).resolve().parents[2] / "notebooks").glob("*.ipynb"))
    out = sync_links(paths, check="--check" in sys.argv)
    print("\n".join(f"{'out of date' if '--check' in sys.argv else 'updated'}: {p.name}" for p in out) or "links up to date")
