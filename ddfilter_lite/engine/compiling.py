"""First use of the compiled kernels: numba compiles them once, says so, and caches them on disk.

Every kernel of the package is compiled with ``cache=True``: numba writes the machine code
to its cache folder (``NUMBA_CACHE_DIR``, which ``./run`` points at the checkout's
``_build/.cache/env-<key>/numba``, one per Python environment; otherwise ``__pycache__``
beside the sources) and a later process loads it instead of compiling again. A cold cache
costs tens of seconds on first use; :func:`compile_notice` makes that visible with one line
on stderr when the first compile starts and one with its time when the work is done.
"""

from __future__ import annotations

import os
import sys
import time
from contextlib import contextmanager

__all__ = ["ENV_NOTICE", "cache_location", "compile_notice", "compile_seconds", "kernel_array"]

ENV_NOTICE = "DDFILTER_COMPILE_NOTICE"   # "0" silences the notice (the book's build logs its own)


def kernel_array(a):
    """``a`` as a C-ordered, writable float64 array (a copy only when it is not one already).

    numba compiles one machine-code version of a kernel per argument type, and a read-only
    array (a model's frozen matrix) is a type of its own: passing every array through here
    keeps each kernel at one version, so a cold cache compiles it once, not once per mix of
    read-only and writable arguments. The values are unchanged.

    Examples
    --------
    >>> import numpy as np
    >>> frozen = np.eye(2)
    >>> frozen.flags.writeable = False
    >>> out = kernel_array(frozen)
    >>> out.flags.writeable, out.flags.c_contiguous, out.dtype.name, bool(np.all(out == frozen))
    (True, True, 'float64', True)
    >>> ready = np.zeros((2, 2))
    >>> kernel_array(ready) is ready
    True
    """
    import numpy as np

    return np.require(a, dtype=np.float64, requirements=("C", "W"))


def cache_location():
    """Where numba keeps the compiled kernels of this process (a folder, or a description).

    Examples
    --------
    >>> isinstance(cache_location(), str)
    True
    """
    from numba.core import config

    return config.CACHE_DIR or "__pycache__ beside the ddfilter_lite sources"


class _Watch:
    """Counts and times the outermost numba compiles of this process (nested ones are inside)."""

    def __init__(self):
        self.depth = 0
        self.started = 0.0
        self.seconds = 0.0
        self.count = 0
        self.announced = False


_WATCH = _Watch()


def compile_seconds():
    """``(count, seconds)``: the kernels this process compiled under :func:`compile_notice`, and the time.

    Examples
    --------
    >>> count, seconds = compile_seconds()
    >>> count >= 0 and seconds >= 0.0
    True
    """
    return _WATCH.count, _WATCH.seconds


def _say(text, stream):
    if os.environ.get(ENV_NOTICE, "1") != "0":
        print(f"ddfilter_lite: {text}", file=stream or sys.stderr, flush=True)


@contextmanager
def compile_notice(stream=None):
    """Report numba compiles while the block runs: a line when the first starts, one with the total time.

    Nothing is printed when every kernel comes from the disk cache (or was compiled before in
    this process). Set the environment variable ``DDFILTER_COMPILE_NOTICE=0`` to silence it.

    Parameters
    ----------
    stream : file, optional
        Where the lines go; default ``sys.stderr``.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> with compile_notice(out):
    ...     total = 1 + 1          # nothing compiled: nothing said
    >>> out.getvalue()
    ''
    """
    from numba.core import event

    before = _WATCH.count, _WATCH.seconds

    class Listener(event.Listener):
        def on_start(self, ev):
            if _WATCH.depth == 0:
                _WATCH.started = time.perf_counter()
                if not _WATCH.announced:
                    _WATCH.announced = True
                    _say(f"compiling the numba kernels (first use with this cache, {cache_location()}; "
                         "later processes load them from there) ...", stream)
            _WATCH.depth += 1

        def on_end(self, ev):
            _WATCH.depth -= 1
            if _WATCH.depth == 0:
                _WATCH.count += 1
                _WATCH.seconds += time.perf_counter() - _WATCH.started

    with event.install_listener("numba:compile", Listener()):
        try:
            yield
        finally:
            count, seconds = _WATCH.count - before[0], _WATCH.seconds - before[1]
            if count:
                _say(f"compiled {count} numba kernel{'s' if count > 1 else ''} in {seconds:.1f} s", stream)
