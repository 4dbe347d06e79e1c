"""Where the blocks of a run are computed: this process, local worker processes, or a Dask cluster.

:func:`run_tasks` calls ``fn(*args)`` for every ``args`` of ``tasks`` and yields the results as
they finish (in any order). With ``n_workers = 1`` it runs them here; with more, in worker
processes (loky, the executor joblib uses), at most ``2 * n_workers`` submitted at a time, so a
lazy ``tasks`` (one that takes a block's lock as it yields it) is consumed only as workers free
up; with a Dask ``client``, on the cluster's workers.

The local workers are kept for the process's next run and have no idle timeout, and loky's
memory-growth restart is off in them. Either made a worker exit on its own; when one did so just as
new work arrived, loky's manager thread *warned*, and under ``-W error`` (this project's tests) the
warning killed that thread: the run then waited for ever (a whole test run stopped at 1455 of 1458
tests, in a two-worker study, with the exited worker never reaped). :func:`run_tasks` also checks
that thread while it waits: if it has stopped with work outstanding, or a worker dies, the run
raises :class:`WorkerDied` (blocks already stored are kept) instead of waiting.

Every local worker watches the process that started it: when that process dies (even by
SIGKILL), the worker exits within about a second. The workers start with one BLAS and OpenMP
thread (:data:`ONE_THREAD`, in their environment, so a library they load later obeys it too):
no oversubscription beside the worker processes. A Monte-Carlo block also runs inside
:func:`one_blas_thread` wherever it runs, this process included: the same bits in any process
(and so do the direct fits, :mod:`ddfilter_lite.direct.levenberg`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections import deque

__all__ = ["run_tasks", "one_blas_thread", "watch_parent", "WorkerDied"]

_WATCH_SECONDS = 0.5
#: Seconds an idle local worker waits for work before it exits (``None``: it waits for ever).
IDLE_TIMEOUT = None
# how often a waiting run checks that the local pool's manager thread is alive
_CHECK_SECONDS = 2.0
#: The environment every local worker starts with: one thread for each BLAS and for OpenMP.
ONE_THREAD = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS")}


class WorkerDied(RuntimeError):
    """The local worker pool stopped with work outstanding: a worker was killed, ran out of memory or crashed,
    or the pool's manager thread stopped. The blocks a stored run had finished are kept.

    Examples
    --------
    >>> import os
    >>> try:
    ...     list(run_tasks(os._exit, [(3,), (3,)], n_workers=2))
    ... except WorkerDied as exc:
    ...     print(str(exc).split(":")[0])
    a local worker process stopped without returning its result
    """


def watch_parent(parent_pid):
    """In a worker process: exit as soon as ``parent_pid`` is no longer this process's parent.

    Starts a daemon thread that checks ``os.getppid()`` every half second (a worker whose parent died
    is re-parented); the worker then exits at once (``os._exit``), dropping the block it was computing,
    whose lock the next run takes over.

    Examples
    --------
    >>> import os
    >>> watch_parent(os.getppid())   # in this process: its parent is alive, nothing happens
    """
    def watch():
        while True:
            time.sleep(_WATCH_SECONDS)
            if os.getppid() != parent_pid:
                os._exit(70)

    threading.Thread(target=watch, name="ddfilter-watch-parent", daemon=True).start()


_ONE_THREAD_LOCK = threading.Lock()
_one_thread_depth = 0
_one_thread_limits = None


@contextlib.contextmanager
def one_blas_thread():
    """A context in which BLAS and OpenMP use one thread (threadpoolctl), restored after.

    The package's fits run inside it wherever they are called (a Monte-Carlo block, the
    Levenberg-Marquardt solver, the Lorenz network's training), because OpenBLAS's LAPACK
    gives different last bits with one thread and with two: a network of Chapter 4 trained
    in a notebook with two BLAS threads took another path than the same network trained in a
    one-thread worker. Nested and concurrent uses share one limit, set by the first to enter
    (about 1.5 ms: threadpoolctl looks up the loaded libraries) and restored by the last to
    leave, so a fit inside a block costs nothing more.

    Examples
    --------
    >>> from threadpoolctl import threadpool_info
    >>> with one_blas_thread():
    ...     with one_blas_thread():
    ...         pass
    ...     inside = {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}
    >>> inside
    {1}
    """
    global _one_thread_depth, _one_thread_limits
    from threadpoolctl import threadpool_limits

    with _ONE_THREAD_LOCK:
        if _one_thread_depth == 0:
            _one_thread_limits = threadpool_limits(1)
        _one_thread_depth += 1
    try:
        yield
    finally:
        with _ONE_THREAD_LOCK:
            _one_thread_depth -= 1
            if _one_thread_depth == 0:
                _one_thread_limits.restore_original_limits()
                _one_thread_limits = None


def _init_worker(parent_pid):
    # Ctrl-C in a terminal reaches the whole process group: the run that started the worker stops,
    # and the worker, which ignores it, exits with its parent (no "worker unexpectedly terminated" report)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    watch_parent(parent_pid)
    # loky restarts a worker whose memory grew by 300 MB since its first task: an exit like an idle
    # timeout's, with the same warning race (module docstring); a run's memory is the caller's to size
    with contextlib.suppress(ImportError, AttributeError):
        from joblib.externals.loky import process_executor

        process_executor._USE_PSUTIL = False


def _executor(n_workers):
    # joblib's own reusable executor (loky's, with joblib's temporary-folder manager): loky keeps one
    # reusable executor per process, and a plain loky one left behind broke the next joblib.Parallel
    # of the process ("'_ReusablePoolExecutor' object has no attribute '_temp_folder_manager'",
    # the Lorenz network selection after a Monte-Carlo run)
    from joblib.executor import get_memmapping_executor

    return get_memmapping_executor(n_workers, timeout=IDLE_TIMEOUT, initializer=_init_worker,
                                   initargs=(os.getpid(),), env=ONE_THREAD)


def _manager_stopped(executor):
    thread = getattr(executor, "_executor_manager_thread", None)
    return thread is not None and not thread.is_alive()


def run_tasks(fn, tasks, n_workers=1, client=None):
    """``fn(*args)`` for every ``args`` in ``tasks``, yielded as each finishes; errors are raised here.

    Parameters
    ----------
    fn : callable
        Module-level (picklable) when it runs in workers.
    tasks : iterable of tuple
        Consumed lazily: at most ``2 * n_workers`` tasks are submitted ahead of the finished ones.
    n_workers : int, default 1
        1: in this process; more: local worker processes.
    client : distributed.Client, optional
        Run on the Dask cluster instead (every task submitted at once; ``n_workers`` ignored).

    Examples
    --------
    >>> sorted(run_tasks(pow, [(2, 3), (3, 2)]))
    [8, 9]
    """
    if client is not None:
        from distributed import as_completed

        futures = [client.submit(fn, *args, pure=False) for args in tasks]
        for future in as_completed(futures):
            yield future.result()
        return
    if n_workers == 1:
        for args in tasks:
            yield fn(*args)
        return
    from concurrent.futures import FIRST_COMPLETED, wait
    from concurrent.futures.process import BrokenProcessPool

    executor = _executor(n_workers)
    pending, queue = set(), iter(tasks)
    ahead = deque()

    def top_up():
        while len(pending) < 2 * n_workers:
            args = next(queue, None)
            if args is None:
                return
            pending.add(executor.submit(fn, *args))

    top_up()
    try:
        while pending:
            done, _ = wait(pending, timeout=_CHECK_SECONDS, return_when=FIRST_COMPLETED)
            if not done and _manager_stopped(executor):
                executor.shutdown(wait=False, kill_workers=True)   # the next run starts a fresh pool
                raise WorkerDied(f"the local worker pool's manager thread stopped with {len(pending)} tasks "
                                 "outstanding (an exception in it is printed above); stored blocks are kept: run "
                                 "again to resume")
            for future in done:
                pending.discard(future)
                try:
                    ahead.append(future.result())
                except BrokenProcessPool as exc:
                    raise WorkerDied(f"a local worker process stopped without returning its result: {exc}; "
                                     "stored blocks are kept: run again to resume, or with n_workers=1 to see "
                                     "the error in this process") from exc
            top_up()
            while ahead:
                yield ahead.popleft()
    finally:
        for future in pending:
            future.cancel()
