"""A cold numba cache is announced with its time; a second process loads the kernels silently."""

import os
import subprocess
import sys
import textwrap

_SCRIPT = textwrap.dedent("""
    import sys
    sys.path.insert(0, sys.argv[1])
    from ddfilter_lite.engine.compiling import compile_notice
    with compile_notice():
        from tiny_kernel import twice
        assert twice(21.0) == 42.0
""")


def _run(tmp_path, **extra):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), **extra}
    env.pop("NUMBA_DISABLE_JIT", None)
    return subprocess.run([sys.executable, "-c", _SCRIPT, str(tmp_path)], capture_output=True, text=True, env=env,
                          check=True)


def test_the_first_compile_says_so_and_a_second_process_does_not_compile(tmp_path):
    (tmp_path / "tiny_kernel.py").write_text("from numba import njit\n\n\n@njit(cache=True)\n"
                                             "def twice(x):\n    return 2.0 * x\n")
    first = _run(tmp_path, DDFILTER_COMPILE_NOTICE="1")
    assert "compiling the numba kernels" in first.stderr and str(tmp_path / "cache") in first.stderr, first.stderr
    assert "compiled 1 numba kernel in" in first.stderr, first.stderr
    assert list((tmp_path / "cache").rglob("*.nbi")), "numba wrote no cache index"
    second = _run(tmp_path, DDFILTER_COMPILE_NOTICE="1")
    assert second.stderr == "", second.stderr


def test_the_notice_can_be_silenced(tmp_path):
    (tmp_path / "tiny_kernel.py").write_text("from numba import njit\n\n\n@njit(cache=True)\n"
                                             "def twice(x):\n    return x + x\n")
    assert _run(tmp_path, DDFILTER_COMPILE_NOTICE="0").stderr == ""


# every compiled kernel of the package and the argument types it has been compiled for so far
_SIGNATURES = textwrap.dedent("""
    import importlib, json, pkgutil, sys
    import numpy as np
    import ddfilter_lite
    from numba.core.registry import CPUDispatcher
    from ddfilter_lite.comparison.warmup import WARM_UP

    modules = [importlib.import_module(m.name)
               for m in pkgutil.walk_packages(ddfilter_lite.__path__, "ddfilter_lite.")]
    kernels = {f"{m.__name__}.{k}": v for m in modules for k, v in vars(m).items()
               if isinstance(v, CPUDispatcher) and v.py_func.__module__ == m.__name__}

    def seen():
        return {k: sorted(map(str, d.signatures)) for k, d in kernels.items()}

    for group in WARM_UP.values():
        group()
    warmed = seen()
    from ddfilter_lite.comparison.experiments import aerospace_experiment, run_replica, univariate_experiment
    from ddfilter_lite.comparison.montecarlo import replica_rngs
    from ddfilter_lite.comparison.open_questions import estimate_b_replica
    for rng in replica_rngs([2022, 1], 3):
        run_replica(univariate_experiment("E6"), rng)
        run_replica(univariate_experiment("E1"), rng)
        run_replica(aerospace_experiment(), rng)
        run_replica(aerospace_experiment().variant(direct_barrier=False), rng)
        estimate_b_replica(aerospace_experiment(), rng)
    print(json.dumps({"warmed": warmed, "after": seen()}))
""")


def test_the_warm_up_compiles_every_kernel_version_the_chapter_7_replicas_use():
    """After :data:`~ddfilter_lite.comparison.warmup.WARM_UP`, the replicas of Chapter 7 and of the
    B-estimated study compile nothing new: every kernel version they use is one the warm-up made, so a
    cold cache is filled once, before the pages start, and no two pages compile the same kernel."""
    import json

    env = {**os.environ}
    env.pop("NUMBA_DISABLE_JIT", None)
    out = subprocess.run([sys.executable, "-c", _SIGNATURES], capture_output=True, text=True, env=env, check=True)
    seen = json.loads(out.stdout.strip().splitlines()[-1])
    new = {k: sorted(set(v) - set(seen["warmed"][k])) for k, v in seen["after"].items()}
    new = {k: v for k, v in new.items() if v}
    assert not new, f"kernel versions the warm-up did not compile: {new}"
    # and each kernel the replicas use has one version (read-only arrays do not make a second one)
    used = {k: v for k, v in seen["after"].items() if v}
    assert {"ddfilter_lite.direct.barrier._barrier_kernel", "ddfilter_lite.foundations.riccati._doubling_kernel",
            "ddfilter_lite.direct.oe._oe_kernel"} <= set(used)
    for name in ("ddfilter_lite.foundations.riccati._doubling_kernel", "ddfilter_lite.direct.oe._oe_kernel",
                 "ddfilter_lite.comparison.metrics._filter_fit_kernel"):
        assert len(used[name]) == 1, (name, used[name])


def test_warm_up_refuses_a_bad_worker_count():
    import pytest

    from ddfilter_lite.comparison.warmup import warm_up

    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises((ValueError, TypeError), match="workers"):
            warm_up(bad)
