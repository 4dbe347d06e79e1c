import os
import time
from pathlib import Path

import numpy as np
import pytest

from booktools.build import tool_cache_dirs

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
    report = build.build_book(out=out, log=lambda *a: None)
    return report, out, started
