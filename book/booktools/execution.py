"""Executing notebooks with papermill: what the build and the teacher's export share.

The build (:mod:`booktools.build`) and the export (:mod:`booktools.teaching`) both run
notebooks with papermill, give them only the parameters they declare, and parse
command-line parameter values the same way; the helpers live here so that neither of the
two imports the other.
"""

from __future__ import annotations

import json
import numbers
import os
import tempfile
from collections import deque
from pathlib import Path

from jupyter_client.manager import AsyncKernelManager
from traitlets import Dict

__all__ = ["CALLER_PWD_VARIABLE", "caller_path", "repo_root", "declared_parameters", "check_parameters", "UnknownParameterError", "run_notebook",
           "parse_parameter_value", "merge_stream_outputs", "kernel_config", "check_jobs", "jobs_argument", "run_concurrently"]


class UnknownParameterError(ValueError):
    """A parameter was given that none of the selected notebooks declares (a typo, most often)."""


def repo_root():
    """The repository checkout this package lives in."""
    return Path(__file__).resolve().parents[2]


CALLER_PWD_VARIABLE = "DDFILTER_CALLER_PWD"
"""Where the user stood when they typed ``./run`` (the script changes to the checkout first)."""


def caller_path(path):
    """``path`` as the user meant it: a relative path is taken from :data:`CALLER_PWD_VARIABLE`'s folder
    (set by ``./run``), else from this process's working folder. None stays None."""
    if path is None:
        return None
    path = Path(path).expanduser()
    base = os.environ.get(CALLER_PWD_VARIABLE)
    return path if path.is_absolute() or not base else Path(base) / path


def merge_stream_outputs(path):
    """Join consecutive stdout (or stderr) chunks of each cell into one output, in place.

    The kernel flushes a long-running cell's prints in several chunks; the book shows one
    block per cell instead of a stack of fragments.
    """
    import nbformat

    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        merged = []
        for out in cell.get("outputs", []):
            prev = merged[-1] if merged else None
            if (out.output_type == "stream" and prev is not None and prev.output_type == "stream"
                    and prev.name == out.name):
                prev.text += out.text
            else:
                merged.append(out)
        cell.outputs = merged
    nbformat.write(nb, path)


def declared_parameters(path, parameters):
    """The entries of ``parameters`` that notebook ``path`` declares in its ``parameters`` cell."""
    import papermill as pm

    declared = pm.inspect_notebook(str(path))
    return {k: v for k, v in (parameters or {}).items() if k in declared}


def check_parameters(sources, parameters):
    """Raise :class:`UnknownParameterError` when a parameter is declared by none of ``sources``, or is bad.

    A mistyped name (``seeed`` for ``seed``) would otherwise do nothing, silently. The
    message names the unknown parameters and every parameter the notebooks do declare. A
    value of the wrong type or out of range for what a notebook's check cell expects
    (:mod:`booktools.params`) is refused too, naming the notebook and the parameter.
    """
    import papermill as pm

    if not parameters:
        return
    declared = {}
    for src in sources:
        for name in pm.inspect_notebook(str(src)):
            declared.setdefault(name, []).append(Path(src).stem)
    unknown = sorted(set(parameters) - set(declared))
    if unknown:
        known = ", ".join(f"{name} ({', '.join(stems)})" for name, stems in sorted(declared.items())) or "none"
        raise UnknownParameterError(
            f"parameter{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} declared by none of the selected "
            f"notebooks ({', '.join(Path(s).stem for s in sources)}); they declare: {known}")
    # each value against what the notebook's own check cell expects (booktools.params), before any kernel starts
    import nbformat

    from booktools import params as checks

    for src in sources:
        spec = checks.notebook_spec(nbformat.read(src, as_version=4))
        for name, value in parameters.items():
            if name in spec:
                try:
                    checks.check_value(name, value, spec[name])
                except checks.ParameterError as exc:
                    raise UnknownParameterError(f"{Path(src).stem}: {exc}") from None


def run_notebook(src, dst, cwd, parameters=None, env=None):
    """Execute notebook ``src`` with papermill into ``dst``; ``None`` when it ran, else what went wrong.

    ``env`` (a mapping of names to values) is added to this process's environment for the
    kernel alone (a name mapped to ``None`` is removed from it): this process's own ``os.environ`` is not changed, so notebooks that run at
    once from threads of one process (:func:`run_concurrently`) each see their own values.

    The kernel talks to papermill over local IPC sockets (files in Jupyter's runtime folder),
    not TCP ports: nothing listens on the network, and the kernel has no reason to warn that
    its traffic is unencrypted.

    The kernel starts in ``cwd`` without this process changing its own working folder
    (papermill's ``cwd=`` would ``os.chdir`` for the whole run): several notebooks may run at
    once from threads of one process (:func:`run_concurrently`).
    """
    import papermill as pm
    from papermill.exceptions import PapermillExecutionError

    try:
        # the sockets live in a folder of their own, removed afterwards (by default they land in cwd)
        with tempfile.TemporaryDirectory(prefix="ddfilter-kernel-") as sockets:
            config = kernel_config(sockets, env)
            # the kernel's folder goes to nbclient (resources), which starts the kernel there
            pm.execute_notebook(str(src), str(dst), parameters=parameters or {}, kernel_name="python3",
                                progress_bar=False, config=config,
                                resources={"metadata": {"path": str(Path(cwd).resolve())}})
    except PapermillExecutionError as exc:
        # the cell's position in the executed notebook (from 1, papermill's injected cell included),
        # not its execution count
        return f"cell {exc.cell_index + 1} (position in the executed notebook) raised {exc.ename}: {exc.evalue}"
    except Exception as exc:  # kernel death, bad notebook file, ...
        return f"could not be executed: {type(exc).__name__}: {exc}"
    return None


def kernel_config(sockets, env=None):
    """The traitlets config of the book's kernels: IPC sockets in the folder ``sockets``, and
    :class:`EnvKernelManager` with ``env`` added to the kernel's environment.

    Shared by :func:`run_notebook` and :func:`booktools.answers.execute_captured`.
    """
    from traitlets.config import Config

    config = Config()
    config.KernelManager.transport = "ipc"
    config.KernelManager.ip = os.path.join(sockets, "kernel")
    config.NotebookClient.kernel_manager_class = f"{__name__}.EnvKernelManager"
    config.EnvKernelManager.extra_env = {str(k): (None if v is None else str(v)) for k, v in (env or {}).items()}
    return config


class EnvKernelManager(AsyncKernelManager):
    """jupyter_client's kernel manager, with ``extra_env`` added to the kernel's environment (:func:`run_notebook`)."""

    extra_env = Dict(config=True, help="Variables added to the kernel's environment (this process's is kept; "
                                       "a variable mapped to None is removed).")

    async def start_kernel(self, **kw):
        env = {**kw.get("env", os.environ), **self.extra_env}
        kw["env"] = {k: v for k, v in env.items() if v is not None}   # None: removed from the kernel's environment
        await super().start_kernel(**kw)

    async def _async_interrupt_kernel(self):
        # jupyter_client interrupts (SIGINT) every kernel before asking it to shut down; here the
        # notebook has ended, so nothing runs that needs stopping, and the signal only risks a
        # "KeyboardInterrupt caught in kernel" on stderr when it lands while the kernel tidies up
        if self.shutting_down:
            return
        await super()._async_interrupt_kernel()


def parse_parameter_value(text):
    """A command-line parameter value: JSON when it parses (``7``, ``[1, 2]``, ``null``), else the text."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text


def check_jobs(jobs):
    """``jobs`` (how many notebooks run at once) as an int; ValueError unless it is an integer of at least 1."""
    if isinstance(jobs, bool) or not isinstance(jobs, numbers.Integral) or jobs < 1:
        raise ValueError(f"jobs must be an integer of at least 1 (how many notebooks run at once); got {jobs!r}")
    return int(jobs)


def lines_as_they_come():
    """Make this process's stdout write each line as it is printed, wherever it goes.

    A command's progress lines ("[3/16] executing ...") go to ``sys.stdout``, which Python buffers in
    blocks of 8 KiB when it is a file or a pipe (``./run book | tee log``, a CI log, a test reading the
    output) rather than a terminal. Without this a reader of such a log sees nothing for minutes, then
    everything at once. Every book tool's ``main`` calls it first.
    """
    import sys

    reconfigure = getattr(sys.stdout, "reconfigure", None)
    if reconfigure is not None:   # a replaced stdout (a notebook, a capturing test) is left as it is
        reconfigure(line_buffering=True)


def jobs_argument(text):
    """``argparse`` type of a ``--jobs N`` option: :func:`check_jobs` of the integer ``text``."""
    import argparse

    try:
        return check_jobs(int(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer of at least 1 (how many notebooks run at once), "
                                         f"got {text!r}") from None


def run_concurrently(tasks, jobs=1, *, then=None):
    """Run the callables ``tasks`` (``{key: function}``), up to ``jobs`` at once; yield ``(key, result)`` as each ends.

    Each task is expected to drive its own kernel (a separate process), so threads suffice:
    they mostly wait. ``then(key, result)``, called as each task ends, may return more tasks
    (``{key: function}``) that can start now; they queue behind the tasks already waiting.
    With ``jobs=1`` everything runs in this thread, in that order (the tasks first, then what
    ``then`` adds, first come first served). An exception (a task's, or Ctrl-C here) cancels
    the tasks that have not started and stops the kernels of those running
    (:func:`_stop_kernels`) before it is raised: Ctrl-C never waits for a long notebook to end.
    """
    jobs = check_jobs(jobs)
    if jobs == 1:
        queue = deque(tasks.items())
        while queue:
            key, fn = queue.popleft()
            result = fn()
            yield key, result
            if then is not None:
                queue.extend((then(key, result) or {}).items())
        return
    from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait

    pool = ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="ddfilter-job")
    pending = {}   # future -> (submission number, key)
    finished = False
    try:
        for key, fn in tasks.items():
            pending[pool.submit(_in_own_context, fn)] = (len(pending), key)
        count = len(pending)
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in sorted(done, key=lambda f: pending[f][0]):
                _, key = pending.pop(future)
                result = future.result()
                yield key, result
                if then is not None:
                    for k, fn in (then(key, result) or {}).items():
                        pending[pool.submit(_in_own_context, fn)] = (count, k)
                        count += 1
        finished = True
    finally:
        if not finished:   # the kernels run in sessions of their own: Ctrl-C does not reach them
            for future in pending:
                future.cancel()
            _stop_kernels()
        pool.shutdown(wait=True, cancel_futures=True)


def _stop_kernels():
    """Kill the Jupyter kernels this process started, each with its process group (its own workers too).

    A task whose kernel dies returns at once (nbclient and papermill report the dead kernel).
    """
    import signal

    import psutil

    for child in psutil.Process().children():
        try:
            if not any("ipykernel" in part for part in child.cmdline()):
                continue
            group = os.getpgid(child.pid) if hasattr(os, "killpg") else None
            if group == child.pid and group != os.getpgrp():   # a session of its own, as jupyter_client starts it
                os.killpg(group, signal.SIGKILL)
            else:
                child.kill()
        except (psutil.Error, OSError):   # ended meanwhile
            pass


def _in_own_context(fn):
    """``fn()`` in a fresh :class:`contextvars.Context`; the event loops it leaves there are closed after it.

    nbclient runs its coroutines on the event loop jupyter_core keeps for the calling context;
    in a pool thread that loop would outlive the task unclosed (a ResourceWarning when the
    thread ends).
    """
    import asyncio
    import contextvars

    context = contextvars.Context()
    try:
        return context.run(fn)
    finally:
        for value in context.values():
            if isinstance(value, asyncio.AbstractEventLoop) and not value.is_closed() and not value.is_running():
                value.run_until_complete(value.shutdown_asyncgens())
                value.close()
        asyncio.set_event_loop(None)
