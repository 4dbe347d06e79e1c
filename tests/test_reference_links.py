"""Chapter pages link to the reference entries of the package functions they call, and every link resolves."""

import importlib
import json
import re
from pathlib import Path

import pytest

from booktools import reference

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))
ROLE = re.compile(r"\{py:(func|class)\}`~?([\w.]+)`")


def documented(name, kind):
    """Whether the reference appendix documents ``name`` (autodoc :members: follows each module's __all__)."""
    module, _, attr = name.rpartition(".")
    modules = {m for mods in reference.reference_modules().values() for m in mods}
    if module not in modules:
        return False
    mod = importlib.import_module(module)
    obj = getattr(mod, attr, None)
    return attr in getattr(mod, "__all__", ()) and obj is not None and (kind == "class") == isinstance(obj, type)


def test_the_resolver_rejects_what_the_reference_does_not_document():
    assert documented("ddfilter_lite.direct.oe.fit_oe", "func")
    assert documented("ddfilter_lite.foundations.kalman.SteadyStateFilter", "class")
    assert not documented("ddfilter_lite.direct.oe.fit_oe", "class")
    assert not documented("ddfilter_lite.direct.oe._oe_kernel", "func")      # private: not in __all__
    assert not documented("ddfilter_lite.fits.fit_oe", "func")                 # no such module


def test_used_names_follow_the_imports_to_the_defining_module():
    nb = {"cells": [{"cell_type": "code", "source": "from ddfilter_lite import fit_oe, RHO_MAX\n%matplotlib inline\n"
                                                     "from ddfilter_lite.foundations.kalman import SteadyStateFilter"},
                    {"cell_type": "markdown", "source": "from ddfilter_lite import fit_arx"}]}
    assert reference.used_names(nb) == {"ddfilter_lite.direct.oe.fit_oe": "func",
                                        "ddfilter_lite.foundations.kalman.SteadyStateFilter": "class"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_every_page_links_the_functions_it_calls_and_every_link_resolves(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert reference.sync_links([path], check=True) == [], (
        f"{path.name}: the links cell is out of date with the notebook's imports; run "
        "`.venv/bin/python book/booktools/reference.py` to rewrite it")
    text = "".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "markdown")
    for kind, name in ROLE.findall(text):
        assert documented(name, kind), f"{path.name}: {{py:{kind}}}`{name}` does not resolve to a reference entry"
