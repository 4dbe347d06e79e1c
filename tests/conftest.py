import time

import numpy as np
import pytest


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
