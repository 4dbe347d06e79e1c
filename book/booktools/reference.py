"""The appendix *The ddfilter_lite reference*, written by the build from the package itself.

The appendix is an index page and one page per group of the package (the top-level modules,
then ``foundations``, ``standard``, ``direct`` and ``comparison``); Sphinx autodoc renders each
module's public names from their docstrings. It is generated at every build (into the staged
site), so a new module can never be left off. One page per group keeps every page small enough
for a browser to lay out quickly (one page for the whole package was 0.9 MB of HTML).
"""

from __future__ import annotations

import importlib
import pkgutil

__all__ = ["SECTIONS", "INDEX_PAGE", "reference_modules", "reference_pages", "reference_markdown"]

#: The subpackages in the thesis's order, with their section titles.
SECTIONS = {"foundations": "Foundations (Chapters 2-3)", "standard": "The standard solution (Chapter 5)",
            "direct": "The direct solution (Chapters 4 and 6)", "comparison": "The comparison (Chapter 7 and beyond)"}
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
