import os
import time
from pathlib import Path

import numpy as np
import pytest

from booktools.build import tool_cache_dirs

REPO = Path(__file__).resolve().parents[1]

# margins_plugin records how close each numerical assertion comes to its tolerance (off unless
# DDFILTER_MARGINS names a file; see benchmarks/margins.py)
pytest_plugins = ("margins_plugin",)

# matplotlib, IPython and Jupyter keep their configuration and caches inside the checkout's build
# folder, as the book build does: no state in the user's home can change a test's result
for _name, _path in tool_cache_dirs(Path(__file__).resolve().parents[1] / "_build").items():
    _path.mkdir(parents=True, exist_ok=True)
    os.environ[_name] = str(_path)


@pytest.fixture
def rng():
    return np.random.default_rng(20221213)


@pytest.fixture(scope="session")
def book(tmp_path_factory):
    """The whole book, built once per session as ``./run book`` builds it, into a temporary folder."""
    from booktools import build

    out = tmp_path_factory.mktemp("book")
    started = time.time()
    # the Monte-Carlo replicas in the checkout's own store: after `./run book` they are reused
    # (each block verified, its fingerprint covering code, data and numeric environment), and
    # every notebook still executes
    report = build.build_book(out=out, log=lambda *a: None, results_dir=REPO / "_build" / "montecarlo")
    return report, out, started


@pytest.fixture(scope="session")
def executed_export(tmp_path_factory):
    """Every chapter's export at the small parameters of ``test_grading.SMALL``, executed as
    ``./run export --execute`` runs it; returns the report and a pristine copy of both sets.

    Shared by the grading tests (both sets execute, the teacher's grades full marks) and the
    personal-answers test (whose first seed is this export's: its teacher answers are kept).
    """
    import shutil

    from test_grading import SMALL

    from booktools import teaching

    out = tmp_path_factory.mktemp("export")
    report = teaching.export_notebooks(out / "export", parameters=SMALL)
    pristine = out / "submissions"
    for who, paths in (("teacher", report.teacher), ("student", report.student)):
        (pristine / who).mkdir(parents=True)
        for path in paths:
            shutil.copy(path, pristine / who / path.name)
    teaching.execute_exported(report, log=lambda *a: None, jobs=2)
    return report, pristine


def pytest_collection_modifyitems(config, items):
    """Keep the tests that share an expensive fixture on one pytest-xdist worker.

    ``./run test`` runs the suite on two workers with ``--dist loadgroup``. A session or
    module fixture (the book build, the executed export, a fresh environment) is built once
    per worker that needs it, so every test using one of them joins the group named after
    it: the book's group is one worker's, while the other tests share both workers. The
    book wins over any other shared fixture a test also uses, and a session fixture (one that
    tests of several modules share, such as the executed export) over a module's. No effect
    without xdist.
    """
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        # the book first, then a session fixture (shared by several modules), then a module's
        shared = sorted((name != "book", defs[-1].scope != "session", name)
                        for name, defs in info.name2fixturedefs.items()
                        if defs and defs[-1].scope in ("session", "module") and defs[-1].baseid.startswith("tests"))
        if shared:
            item.add_marker(pytest.mark.xdist_group(shared[0][2]))


@pytest.fixture
def record_property(record_property):
    """pytest's ``record_property``, with numpy scalars stored as Python numbers.

    Under pytest-xdist a test's properties travel from the worker to the controller through
    execnet, which cannot serialize ``numpy.float64``: one such value made the whole run end in
    an INTERNALERROR. The equation ledger's erratum tests record their computed gaps this way.
    """
    def record(name, value):
        record_property(name, value.item() if isinstance(value, np.generic) else value)

    return record
