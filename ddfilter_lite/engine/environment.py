"""The numeric environment a stored Monte-Carlo result was computed in, and the science it was computed by.

Two runs with the same seed give the same bits only with the same code and the same numeric
environment: the same numpy and scipy, the same BLAS library *and the same kernels* (OpenBLAS
picks them for the CPU at run time, or as ``OPENBLAS_CORETYPE`` says; the aerospace Standard
QhatRhat of one replica moves by 0.7 % in Q-hat between two kernel types), the same numba and
LLVM target for the compiled fits. :func:`numeric_environment` records these; its digest enters
every stored run's fingerprint, so a run under another kernel never reuses results computed
under another one, while a rerun in the same environment does.

:func:`science_sources` are the files whose bytes enter the fingerprint: the modules of
``ddfilter_lite`` and its data files, except the modules that only judge stored numbers
(:data:`NOT_IN_REPLICAS`) and the text-only data files.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import platform
from pathlib import Path

__all__ = ["numeric_environment", "environment_digest", "describe_environment", "science_sources",
           "hash_science_sources", "NOT_IN_REPLICAS"]

#: Modules of the package that never run inside a replica: they judge or summarize stored
#: numbers (the claims ledger's rules, the evidence of the pages), so editing them keeps the results.
NOT_IN_REPLICAS = ("claims/*.py", "comparison/evidence_*.py")

# Data files (in thesis_data.data_dir()) that no replica reads: the claims' text and the figure registry's
# captions. Every other data file (the experiments' definitions, data/ch07_*.json) enters the fingerprint.
_DATA_NOT_IN_REPLICAS = ("claims.json", "thesis_figures.json")

# the packages whose code computes (or compiles) a replica's numbers
_PACKAGES = ("numpy", "scipy", "numba", "llvmlite", "cvxpy", "clarabel", "scs", "osqp", "ecos", "threadpoolctl")


@functools.lru_cache(maxsize=1)
def numeric_environment():
    """What the numbers of a replica depend on besides the code: a JSON-ready dict.

    Keys: ``python``, ``machine``, ``packages`` (name -> version, of the packages installed
    among numpy, scipy, numba, llvmlite and the convex solvers), ``blas`` (one entry per BLAS
    library loaded, from ``threadpoolctl.threadpool_info()``: its API, version, the kernel
    type it uses, e.g. ``"Haswell"``, and its file name, sorted), ``openblas_coretype`` (the
    environment variable, or ``None``) and ``llvm_cpu`` (numba's compile target). Computed once
    per process. The BLAS libraries are loaded before it looks: numpy's, scipy's and, where SCS is
    installed, SCS's own (importing cvxpy loads it, as the tests' second methods do; no replica uses
    it), so the answer does not depend on what the process imported before its first call (a worker
    process and the process that started it see the same environment).

    Examples
    --------
    >>> env = numeric_environment()
    >>> sorted(env)
    ['blas', 'llvm_cpu', 'machine', 'openblas_coretype', 'packages', 'python']
    >>> env["packages"]["numpy"] == __import__("numpy").__version__
    True
    """
    from importlib import metadata

    import numpy  # noqa: F401  (loads numpy's BLAS)
    import scipy.linalg  # noqa: F401  (loads scipy's)
    from threadpoolctl import threadpool_info

    try:
        import scs  # noqa: F401  (loads SCS's own OpenBLAS, as importing cvxpy does)
    except ImportError:   # not installed: no process can load it
        pass

    packages = {}
    for name in _PACKAGES:
        try:
            packages[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    blas = sorted(({"api": str(info.get("internal_api")), "version": str(info.get("version")),
                    "kernel": str(info.get("architecture")), "library": Path(str(info.get("filepath"))).name}
                   for info in threadpool_info() if info.get("user_api") == "blas"),
                  key=lambda d: json.dumps(d, sort_keys=True))
    try:
        import llvmlite.binding as llvm

        llvm_cpu = os.environ.get("NUMBA_CPU_NAME") or llvm.get_host_cpu_name()
    except ImportError:  # no numba: nothing is compiled
        llvm_cpu = None
    return {"python": platform.python_version(), "machine": platform.machine(), "packages": packages,
            "blas": blas, "openblas_coretype": os.environ.get("OPENBLAS_CORETYPE"), "llvm_cpu": llvm_cpu}


def environment_digest(env=None):
    """A short digest (16 hex digits) of a numeric environment (default: this process's).

    Examples
    --------
    >>> environment_digest() == environment_digest(numeric_environment()), len(environment_digest())
    (True, 16)
    """
    env = numeric_environment() if env is None else env
    return hashlib.sha256(json.dumps(env, sort_keys=True).encode()).hexdigest()[:16]


def describe_environment(env):
    """One line naming a numeric environment: numpy, scipy and each BLAS with its kernel type.

    Examples
    --------
    >>> env = {"packages": {"numpy": "2.0.0", "scipy": "1.14.0"}, "openblas_coretype": None,
    ...        "blas": [{"api": "openblas", "version": "0.3.27", "kernel": "Haswell", "library": "libopenblas.so"}]}
    >>> describe_environment(env)
    'numpy 2.0.0, scipy 1.14.0, openblas 0.3.27 (kernel Haswell)'
    """
    packages = env.get("packages", {})
    parts = [f"{name} {packages[name]}" for name in ("numpy", "scipy") if name in packages]
    parts += [f"{b['api']} {b['version']} (kernel {b['kernel']})" for b in env.get("blas", [])]
    if env.get("openblas_coretype"):
        parts.append(f"OPENBLAS_CORETYPE={env['openblas_coretype']}")
    return ", ".join(parts)


def _package_root():
    return Path(__file__).resolve().parents[1]


def science_sources():
    """The files that produce the Monte-Carlo numbers: the modules of ``ddfilter_lite`` and its data files.

    The modules first, then the JSON files of the thesis data folder
    (:func:`~ddfilter_lite.thesis_data.data_dir`, e.g. ``data/ch07_univariate.json``, which defines
    the experiments). The book's tooling (``booktools``: build, figures, export, site check) lives
    outside the package; the modules of :data:`NOT_IN_REPLICAS` only read stored results, and the
    claims' and figures' registries (``data/claims.json``, ``data/thesis_figures.json``) hold text;
    editing any of these never invalidates stored results.

    Examples
    --------
    >>> names = [p.name for p in science_sources()]
    >>> "kalman.py" in names, "rules.py" in names   # the claims' rules judge stored numbers
    (True, False)
    >>> "ch07_univariate.json" in names, "claims.json" in names
    (True, False)
    """
    from ddfilter_lite import thesis_data

    root = _package_root()
    skip = {p for pattern in NOT_IN_REPLICAS for p in root.glob(pattern)}
    modules = sorted((p for p in root.rglob("*.py") if p not in skip), key=lambda p: p.relative_to(root).as_posix())
    data = sorted(p for p in thesis_data.data_dir().glob("*.json") if p.name not in _DATA_NOT_IN_REPLICAS)
    return modules + data


def hash_science_sources(h):
    """Feed every file of :func:`science_sources` (its path in the package or the data folder, and its bytes)
    into hash ``h``.

    Examples
    --------
    >>> import hashlib
    >>> a = hash_science_sources(hashlib.sha256()).hexdigest()
    >>> a == hash_science_sources(hashlib.sha256()).hexdigest(), len(a)
    (True, 64)
    """
    root = _package_root()
    for src in science_sources():
        key = src.relative_to(root).as_posix() if src.is_relative_to(root) else f"data/{src.name}"
        h.update(key.encode())
        h.update(src.read_bytes())
    return h


