"""The appendix *The ddfilter_lite reference*, written by the build from the package itself.

The page lists every module of the science package, grouped as the package is, and lets
Sphinx autodoc render each module's public names from their docstrings. It is generated at
every build (into the staged site), so a new module can never be left off.
"""

from __future__ import annotations

import importlib
import pkgutil

__all__ = ["SECTIONS", "reference_modules", "reference_markdown"]

#: The subpackages in the thesis's order, with their section titles.
SECTIONS = {"foundations": "Foundations (Chapters 2-3)", "standard": "The standard solution (Chapter 5)",
            "direct": "The direct solution (Chapters 4 and 6)", "comparison": "The comparison (Chapter 7 and beyond)"}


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


def reference_markdown():
    """The page's MyST source."""
    lines = ["# The ddfilter_lite reference", "",
             "Every public function and class of the science package, generated from its docstrings",
             "(Sphinx autodoc with napoleon's numpy style). The package re-exports every name at the top,",
             "so `from ddfilter_lite import fit_oe` works; the entries below sit in the module that defines",
             "them. Equation numbers refer to the thesis. Examples marked `>>>` run as doctests in",
             "`./run test`.", ""]
    for title, modules in reference_modules().items():
        lines += [f"## {title}", ""]
        for name in modules:
            lines += ["```{eval-rst}", f".. automodule:: {name}", "   :members:", "```", ""]
    return "\n".join(lines)
