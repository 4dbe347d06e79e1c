"""How far each passing numerical assertion sits from its tolerance (issue 23: margins, not edges).

A test that passes with its achieved error at 90 % of its tolerance is a coin toss on another
CPU: OpenBLAS picks other kernels there (``OPENBLAS_CORETYPE``), and iterative computations
(fits, ALS and its SDP, Riccati iterations, network training) stop at another iterate. This
plugin records, for every numerical assertion that passes, its *use* of the tolerance:

- ``numpy.testing.assert_allclose(actual, desired, rtol, atol)``: the largest
  ``|actual - desired| / (atol + rtol |desired|)`` over the entries;
- ``pytest.approx``: ``|actual - expected| / tolerance``;
- a plain ``assert a <= b`` (``<``, ``>=``, ``>``) between two finite positive numbers:
  ``a / b`` for ``<``/``<=`` and ``b / a`` for ``>``/``>=`` (read from pytest's explanation of
  the passing assertion, so only literal numbers in it count).

A use of 1 is the edge; below 0.1 the assertion has the tenfold margin the project asks for.
Exact comparisons (a use of 0) are not recorded. The plugin is off unless ``DDFILTER_MARGINS``
names a file: each pytest process (an xdist worker too) then appends its records to that
file as JSON lines ``{"test", "site", "kind", "use"}``, and ``--margins`` prints the sites
with the largest use at the end of the run. ``benchmarks/margins.py`` runs the numerical
tests under several kernel types and writes the report ``tests/margins.md``.
"""

from __future__ import annotations

import inspect
import json
import math
import os
import re
from pathlib import Path

import numpy as np

TESTS = Path(__file__).resolve().parent
ENV = "DDFILTER_MARGINS"

_records: list[dict] = []
_current = {"test": None}


def _site():
    """``tests/file.py:line`` of the innermost frame in a test file (not this plugin)."""
    for frame in inspect.stack(context=0)[2:]:
        path = Path(frame.filename)
        if path.parent == TESTS and path.name != Path(__file__).name:
            return f"tests/{path.name}:{frame.lineno}"
    return None


def _record(kind, use, site=None):
    if use is None or not math.isfinite(use) or use <= 0:
        return
    site = site or _site()
    if site is None:
        return
    _records.append({"test": _current["test"], "site": site, "kind": kind, "use": float(use)})


def _allclose_use(actual, desired, rtol, atol):
    a = np.asarray(actual, dtype=complex if np.iscomplexobj(actual) else float)
    d = np.asarray(desired, dtype=complex if np.iscomplexobj(desired) else float)
    a, d = np.broadcast_arrays(a, d)
    finite = np.isfinite(a) & np.isfinite(d)
    if not finite.any():
        return None
    err = np.abs(a[finite] - d[finite])
    tol = atol + rtol * np.abs(d[finite])
    with np.errstate(divide="ignore", invalid="ignore"):
        use = np.where(tol > 0, err / np.where(tol > 0, tol, 1.0), np.where(err > 0, np.inf, 0.0))
    return float(np.max(use))


def _install():
    import _pytest.approx as approx_mod

    original_allclose = np.testing.assert_allclose

    def assert_allclose(actual, desired, rtol=1e-7, atol=0, equal_nan=True, err_msg="", verbose=True, **kw):
        original_allclose(actual, desired, rtol=rtol, atol=atol, equal_nan=equal_nan, err_msg=err_msg,
                          verbose=verbose, **kw)
        try:
            _record("assert_allclose", _allclose_use(actual, desired, rtol, atol))
        except (TypeError, ValueError):
            pass

    np.testing.assert_allclose = assert_allclose

    scalar_eq = approx_mod.ApproxScalar.__eq__

    def approx_eq(self, actual):
        result = scalar_eq(self, actual)
        if result and np.ndim(actual) == 0:
            try:
                tol = self.tolerance
                err = abs(actual - self.expected)
                if tol > 0:
                    _record("approx", float(err / tol))
            except (TypeError, ValueError, OverflowError):
                pass
        return result

    approx_mod.ApproxScalar.__eq__ = approx_eq


_NUMBER = r"[-+]?(?:\d+\.?\d*(?:e[-+]?\d+)?|inf)"
_COMPARISON = re.compile(rf"^({_NUMBER})\s*(<=|<|>=|>)\s*({_NUMBER})$", re.I)


def pytest_configure(config):
    if os.environ.get(ENV):
        _install()


def pytest_runtest_setup(item):
    _current["test"] = item.nodeid


def pytest_assertion_pass(item, lineno, orig, expl):
    """A passing ``assert a <= b`` between two literal positive numbers: its use of the bound."""
    if not os.environ.get(ENV):
        return
    m = _COMPARISON.match(expl.strip().splitlines()[0].strip()) if expl else None
    if not m:
        return
    a, op, b = float(m.group(1)), m.group(2), float(m.group(3))
    if not (a > 0 and b > 0 and math.isfinite(a) and math.isfinite(b)):
        return
    use = a / b if op in ("<", "<=") else b / a
    path = Path(str(item.fspath))
    _record("assert " + op, use, site=f"tests/{path.name}:{lineno}")


def pytest_sessionfinish(session):
    target = os.environ.get(ENV)
    if not target or not _records:
        return
    with open(target, "a", encoding="utf-8") as fh:
        for r in _records:
            fh.write(json.dumps(r) + "\n")


def worst_by_site(records):
    """The largest use per assertion site, with one test that reached it."""
    worst = {}
    for r in records:
        if r["site"] not in worst or r["use"] > worst[r["site"]]["use"]:
            worst[r["site"]] = r
    return sorted(worst.values(), key=lambda r: -r["use"])


def pytest_addoption(parser):
    parser.addoption("--margins", action="store_true",
                     help=f"print the numerical assertions closest to their tolerance (needs {ENV}=FILE)")


def pytest_terminal_summary(terminalreporter, config):
    if not config.getoption("--margins"):
        return
    target = os.environ.get(ENV)
    if not target or not Path(target).exists():
        terminalreporter.write_line(f"--margins: set {ENV}=FILE to record the margins")
        return
    records = [json.loads(line) for line in Path(target).read_text().splitlines() if line.strip()]
    terminalreporter.section("numerical assertions closest to their tolerance (use = achieved / tolerance)")
    for r in worst_by_site(records)[:30]:
        terminalreporter.write_line(f"{r['use']:9.3g}  {r['site']:40s} {r['kind']:16s} {r['test']}")
