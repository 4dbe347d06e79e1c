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
