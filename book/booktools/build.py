"""Build the book: execute every notebook with papermill, check the figures, run jupyter-book.

Usage (through ``./run book``, which sets up the environment first)::

    python -m booktools.build                      # the whole book into ./_build/html
    python -m booktools.build --only ch02_intuition
    python -m booktools.build -p seed 7            # every notebook that declares `seed`

Steps, in order:

1. Stage the book sources (``_config.yml``, ``_toc.yml``, ``book/``) into
   ``<out>/_build/site``; the committed notebooks are never written to.
2. Execute each ``notebooks/*.ipynb`` with papermill into ``<out>/_build/site/notebooks``,
   with the figure folder, notebook name and a fresh run id in the environment, so that
   :func:`booktools.figures.show_figure` saves there and logs every figure. In the executed
   copy, papermill's injected parameters cell is tagged ``remove-cell``
   (:func:`booktools.cells.hide_injected_parameters`): the page does not show it; printed
   sentences longer than the output column are wrapped at spaces
   (:func:`booktools.cells.wrap_printed_outputs`).
3. Check the figures: every figure that ``data/thesis_figures.json`` assigns to an
   executed notebook, and every figure file the pages refer to, must have been written
   by this run. Write ``<out>/_build/figure-manifest.json``. Check the claims: every claim
   that ``data/claims.json`` assigns to an executed notebook must have been judged by it
   (:mod:`booktools.ledger`). Write ``<out>/_build/claims.json`` and the ledger page's table.
4. ``jupyter-book build`` with warnings as errors (jupyter-book does not execute
   anything: ``execute_notebooks: "off"``).

A cell that raises, a missing or stale figure, or a Sphinx warning fails the build with a
message naming what went wrong.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from booktools import cells, execution, figures, ledger, reference
from booktools.execution import (
    UnknownParameterError,
    check_parameters,
    declared_parameters,
    merge_stream_outputs,
    repo_root,
    run_notebook,
)
from ddfilter_lite.engine.backends import ONE_THREAD
from ddfilter_lite.engine.store import claim_lock, release_lock

__all__ = ["BuildError", "BuildReport", "DEFAULT_JOBS", "LOCK_NAME", "build_book", "interrupted_line",
           "execute_notebooks", "execution_order", "split_cores",
           "check_figures", "inline_figures", "write_downloads", "build_wheel", "tool_cache_dirs", "blas_info",
           "main"]

# notebooks run at once by default: the Monte-Carlo notebooks keep two cores busy only in their
# studies, and a second notebook fills the rest (kernel start, figures, serial cells)
DEFAULT_JOBS = 2

# the lock file of a build, in its _build folder: one build at a time per output folder
LOCK_NAME = ".build.lock"
# the notebooks executing now (name -> start time), for the one line a Ctrl-C prints
_RUNNING = {}

# an image path into the figure folder (prose that names a file does not count)
FIGURE_REF = re.compile(r"figures/(fig-b?\d+-\d+[a-z]?\.png)")


class BuildError(RuntimeError):
    """The book could not be built; the message lists every problem found."""


@dataclass
class NotebookRun:
    notebook: str
    seconds: float
    parameters: dict
    error: str | None = None


@dataclass
class BuildReport:
    run_id: str
    started_at: str
    site: Path
    html: Path | None
    notebooks: list = field(default_factory=list)
    figures: list = field(default_factory=list)
    jobs: int = 1
    notebook_seconds: float = 0.0   # from the first notebook's start to the last one's end


def _stage(root, site):
    if site.exists():
        shutil.rmtree(site)
    site.mkdir(parents=True)
    for name in ("_config.yml", "_toc.yml"):
        src = root / name
        if not src.is_file():
            raise BuildError(f"{src} is missing: the book needs it at the top of the repository")
        shutil.copy2(src, site / name)
    if (root / "book").is_dir():
        # the tooling package lives in book/ but is not a page of the book
        shutil.copytree(root / "book", site / "book", ignore=shutil.ignore_patterns("booktools", "__pycache__"))
    # the appendix is written from the package itself, so no module can be left off
    (site / "book").mkdir(exist_ok=True)
    for page, text in reference.reference_pages().items():
        (site / f"{page}.md").write_text(text, encoding="utf-8")
    (site / "notebooks").mkdir()
    (site / "figures").mkdir()


def tool_cache_dirs(build_dir):
    """Where the tools that can change a notebook's output keep their configuration and caches.

    Inside the build folder, one set per Python environment (keyed by the environment
    stamp ``./run`` writes, else by the interpreter's prefix and matplotlib's version), so
    that nothing outside the checkout (``~/.cache/matplotlib``, ``~/.config/matplotlib``,
    ``~/.ipython``, ``~/.jupyter``, ``~/.local/share/jupyter``, numba's compiled kernels) can change or break a build,
    and a replaced environment never reuses a font list that names another environment's
    fonts. Returns the environment variables to set.
    """
    import hashlib

    stamp = Path(sys.prefix) / ".environment.sha256"
    if stamp.is_file():
        key = stamp.read_text(encoding="utf-8").strip()[:12]
    else:
        from importlib import metadata

        key = hashlib.sha256(f"{sys.prefix}|{metadata.version('matplotlib')}".encode()).hexdigest()[:12]
    base = Path(build_dir).resolve() / ".cache" / f"env-{key}"
    return {"MPLCONFIGDIR": base / "matplotlib", "IPYTHONDIR": base / "ipython",
            "JUPYTER_CONFIG_DIR": base / "jupyter-config", "JUPYTER_DATA_DIR": base / "jupyter-data",
            "NUMBA_CACHE_DIR": base / "numba"}


def _tool_environment(build_dir, root=None):
    """:func:`tool_cache_dirs` of ``build_dir``, created; with ``root`` (the checkout whose notebooks
    run), numba's compiled kernels are the checkout's own (``root/_build``), shared by every build of
    it wherever it writes: numba keys each kernel by its source file's path and checks the file's
    stamp before it loads one, so a shared cache can only save compiling, never change a number,
    and a build into a fresh folder (the tests') does not compile every kernel again."""
    dirs = tool_cache_dirs(build_dir)
    if root is not None:
        dirs["NUMBA_CACHE_DIR"] = tool_cache_dirs(Path(root) / "_build")["NUMBA_CACHE_DIR"]
    for path in dirs.values():
        path.mkdir(parents=True, exist_ok=True)
    return dirs


def _with_tools(tools):
    """This process's environment with the tool folders ``tools`` (:func:`_tool_environment`) set."""
    return {**os.environ, **{k: str(v) for k, v in tools.items()}}


def _warm_up_matplotlib(env):
    # A fresh cache folder makes matplotlib build its font cache on first import, and say so on
    # stderr; do it here so no notebook cell prints it (stderr in a cell fails the book).
    subprocess.run([sys.executable, "-c", "import matplotlib.pyplot"], check=True, capture_output=True,
                   env=_with_tools(env))


def _warm_up_kernels(env, sources, jobs, log):
    # Compile the package's numba kernels into the build's cache before the first notebook starts
    # (ddfilter_lite.comparison.warmup): on a cold cache two notebooks that start together would
    # each compile the same kernels. A warm cache only loads them.
    if not any("ddfilter_lite" in src.read_text(encoding="utf-8") for src in sources):
        return None
    started = time.perf_counter()
    code = ("import json; from ddfilter_lite.comparison.warmup import warm_up; "
            f"print(json.dumps(warm_up({max(1, int(jobs))})))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**_with_tools(env), "DDFILTER_COMPILE_NOTICE": "0", **kernel_threads()})
    if done.returncode:
        raise BuildError(f"compiling the package's numba kernels failed:\n{done.stderr.strip()[-3000:]}")
    groups = json.loads(done.stdout.strip().splitlines()[-1])
    seconds = time.perf_counter() - started
    log(f"numba kernels ready in {seconds:.1f} s ("
        + ", ".join(f"{name} {t:.1f} s" for name, t in groups.items()) + ")")
    return seconds


def kernel_threads():
    """The BLAS and OpenMP thread counts every notebook's kernel starts with: one each, unless this
    process's environment sets them (then those).

    ``./run`` sets the same defaults; this covers a build started any other way (``python -m
    booktools.build``), whose kernels used to start with a BLAS thread per core. Two notebooks run
    at once on the cores, with one-thread Monte-Carlo workers beside them, so a second BLAS thread
    only competes (before the fits pinned one thread themselves, Chapter 4's grid of 14 networks,
    alone on an idle two-core machine, trained in 4.2 s on one thread against 6.4 s on two, and to
    other bits). The package's fits pin one thread themselves (the same bits anywhere:
    :func:`ddfilter_lite.engine.backends.one_blas_thread`); this covers a notebook's own arithmetic
    too, so its numbers do not depend on the machine's core count.

    Examples
    --------
    >>> import os
    >>> sorted(kernel_threads()) == sorted(ONE_THREAD)
    True
    >>> "OPENBLAS_NUM_THREADS" in os.environ or kernel_threads()["OPENBLAS_NUM_THREADS"] == "1"
    True
    """
    return {name: os.environ.get(name, one) for name, one in ONE_THREAD.items()}


def execute_notebooks(sources, site, run_id, parameters=None, log=print, jobs=1, results_dir=None):
    """Execute ``sources`` with papermill into ``site/notebooks``; returns a NotebookRun per notebook.

    A notebook whose cell raises is recorded with its error; the others still run. Up to
    ``jobs`` notebooks run at once, each in its own kernel with its own environment (figure
    folder, notebook name, run id); they start in the order of :func:`execution_order`, the pages
    of :data:`booktools.ledger.READS_EXPORTS` (which read what others export) after all the others have
    finished, and the runs are returned in the order of ``sources``. Every notebook computes the same numbers
    whatever ``jobs`` is (each draws from its own seeds); only the times change.
    """
    out_dir = site / "notebooks"
    tools = _tool_environment(site.parent, root=Path(sources[0]).resolve().parents[1] if sources else None)
    lock = threading.Lock()
    say = log

    def log(*args):   # one whole line at a time from the threads of several notebooks
        with lock:
            say(*args)

    order = execution_order(sources, site.parent)
    number = {src: i for i, src in enumerate(order, 1)}

    def task(src):
        def run():
            params = declared_parameters(src, parameters)
            log(f"[{number[src]}/{len(sources)}] executing {src.name}" + (f" with {params}" if params else ""))
            env = {
                **tools,
                figures.ENV_FIGURE_DIR: (site / "figures").resolve(),
                figures.ENV_FIGURE_URL: "../figures",
                figures.ENV_NOTEBOOK: src.stem,
                figures.ENV_RUN_ID: run_id,
                ledger.ENV_CLAIMS_DIR: (site / "claims").resolve(),
                "MPLBACKEND": "module://matplotlib_inline.backend_inline",
                "DDFILTER_RESULTS_DIR": Path(results_dir or site.parent / "montecarlo").resolve(),
                # stderr in a cell fails the book: a cold numba cache is not announced inside notebooks here
                "DDFILTER_COMPILE_NOTICE": "0",
                **kernel_threads(),
            }
            start = time.perf_counter()
            _RUNNING[src.stem] = start   # left there when Ctrl-C interrupts it, for the line main() prints
            error = run_notebook(src, out_dir / src.name, out_dir, params, env=env)
            _RUNNING.pop(src.stem, None)
            if error:
                error = f"{src.name}: {error}"
            if (out_dir / src.name).is_file():
                merge_stream_outputs(out_dir / src.name)
                cells.hide_injected_parameters(out_dir / src.name)   # papermill's "# Parameters" cell: not a page's
                cells.wrap_printed_outputs(out_dir / src.name)   # no printed sentence scrolls sideways
            seconds = time.perf_counter() - start
            log(f"      {src.name} {'FAILED' if error else 'ok'} in {seconds:.1f} s" + (f": {error}" if error else ""))
            return NotebookRun(src.stem, seconds, params, error)
        return run

    # a page that reads what other pages export (ledger.READS_EXPORTS) starts once they have all finished
    stems = {src.stem for src in sources}
    waiting = {src: set(ledger.READS_EXPORTS[src.stem]) & stems for src in order if src.stem in ledger.READS_EXPORTS}

    def then(key, _result):   # release a waiting page once every page it reads has ended
        for deps in waiting.values():
            deps.discard(key.stem)
        ready = [src for src, deps in waiting.items() if not deps]
        for src in ready:
            del waiting[src]
        return {src: task(src) for src in ready}

    first = {src: task(src) for src in order if src not in waiting or not waiting[src]}
    for src in [s for s, deps in waiting.items() if not deps]:
        del waiting[src]
    done = dict(execution.run_concurrently(first, jobs, then=then))
    return [done[src] for src in sources]


def split_cores(sources, parameters, jobs, cores=None):
    """``parameters`` with the cores split between the notebooks that run at once.

    With ``jobs`` notebooks at a time, every notebook that declares ``n_workers`` (the
    Monte-Carlo studies) gets ``n_workers = max(1, cores // jobs)`` unless the caller set it
    (``jobs`` counted as at most the number of notebooks: one notebook alone keeps its default):
    on two cores, two notebooks run their studies in their own kernels instead of four
    worker processes sharing two cores (which also start and load the compiled kernels
    anew in every notebook). The results do not depend on ``n_workers`` (each replica draws
    from its own seeds); the runtime table shows what each notebook was given.
    """
    import papermill as pm

    parameters = dict(parameters or {})
    at_once = min(jobs, len(sources))   # a notebook alone keeps its own n_workers
    if at_once <= 1 or "n_workers" in parameters:
        return parameters
    if any("n_workers" in pm.inspect_notebook(str(src)) for src in sources):
        parameters["n_workers"] = max(1, (cores or os.cpu_count() or 1) // at_once)
    return parameters


def execution_order(sources, build_dir):
    """The order in which :func:`execute_notebooks` starts ``sources``: the longest first.

    With several notebooks at once, starting the long ones first keeps the last minutes from
    being one long notebook alone. The lengths are the previous build's times (its
    ``figure-manifest.json`` in ``build_dir``). A notebook it did not time (a first build, or
    one after ``--only``) counts as longer than any timed one when it declares ``n_workers``
    (a Monte-Carlo study) and as shorter otherwise; ties go by name.
    """
    previous = {}
    try:
        manifest = json.loads((Path(build_dir) / "figure-manifest.json").read_text(encoding="utf-8"))
        previous = {r["notebook"]: float(r["seconds"]) for r in manifest.get("notebooks", [])
                    if not r.get("error")}
    except (OSError, ValueError, KeyError, TypeError):   # no previous build, or another layout: no times
        pass
    import papermill as pm

    def key(src):   # the previous time, else a Monte-Carlo notebook counts as the longest
        if src.stem in previous:
            estimate = previous[src.stem]
        else:
            estimate = float("inf") if "n_workers" in pm.inspect_notebook(str(src)) else 0.0
        return (-estimate, src.name)

    return sorted(sources, key=key)


def check_figures(site, run_id, executed, started):
    """Problems with the figures of this run (empty list when all is well).

    Parameters
    ----------
    site : Path
        The staged book (figures in ``site/figures``).
    run_id : str
        This run's id; records of other runs count as stale.
    executed : list of str
        Notebook names executed by this run.
    started : float
        ``time.time()`` at the start of the run; older files are stale.
    """
    folder = site / "figures"
    records = {r.file: r for r in figures.read_manifest(folder) if r.run_id == run_id}
    problems = []
    for info in figures.figure_registry().values():
        if info.notebook in executed and info.file not in records:
            problems.append(f"Fig. {info.figure} ({info.file}) was not written by notebook {info.notebook}")
    for name in records:
        path = folder / name
        if not path.is_file():
            problems.append(f"{name} is in the manifest but not on disk")
        elif path.stat().st_mtime < started - 1:
            problems.append(f"{name} is older than this run")
    referenced = set()
    for page in list(site.rglob("*.md")) + list((site / "notebooks").glob("*.ipynb")):
        referenced.update(FIGURE_REF.findall(page.read_text(encoding="utf-8")))
    for name in sorted(referenced - set(records)):
        problems.append(f"{name} is shown in the book but was not written by this run (stale or missing)")
    problems += inline_figures(site, executed)
    return problems, list(records.values())


def inline_figures(site, executed):
    """Figures an executed notebook shows without :func:`booktools.figures.show_figure` (so not in the registry).

    In the build, ``show_figure`` saves the figure and shows a MyST directive; an ``image/png``
    output is a figure drawn and left open in a cell, which the manifest never sees.
    """
    problems = []
    for name in sorted(executed):
        path = site / "notebooks" / f"{name}.ipynb"
        if not path.is_file():
            continue
        cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
        for i, cell in enumerate(cells):
            if any("image/png" in out.get("data", {}) for out in cell.get("outputs", [])):
                problems.append(f"{name}: cell [{i}] shows a figure that is not in the registry "
                                "(draw it through booktools.figures.show_figure)")
    return problems


def _cpu_model():
    import platform

    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def blas_info():
    """The BLAS/LAPACK that numpy and scipy use (from their build configuration) and the CPU.

    Returns rows ``(what, value)``. Results are bit-identical only for the same BLAS build on
    the same kind of CPU: OpenBLAS built with ``DYNAMIC_ARCH`` picks its kernels for the CPU
    it runs on, so the CPU and the SIMD extensions numpy found are part of the record.
    """
    import numpy as np
    import scipy

    rows = []
    for name, module in (("numpy", np), ("scipy", scipy)):
        try:
            deps = module.show_config(mode="dicts")["Build Dependencies"]
        except Exception as exc:  # an unusual build: say so rather than fail the report
            rows.append((f"{name} BLAS", f"unknown ({type(exc).__name__})"))
            continue
        for lib in ("blas", "lapack"):
            info = deps.get(lib, {})
            text = f"{info.get('name', '?')} {info.get('version', '')}".strip()
            if info.get("openblas configuration"):
                text += f" ({info['openblas configuration'].strip()})"
            rows.append((f"{name} {lib.upper()}", text))
    try:  # what is loaded and running, beside how it was built: OpenBLAS picks its kernels at run time
        from threadpoolctl import threadpool_info

        for pool in threadpool_info():
            if pool.get("user_api") == "blas":
                rows.append((f"BLAS loaded ({Path(pool.get('filepath', '?')).name})",
                             f"{pool.get('internal_api', '?')} {pool.get('version', '')}, kernels "
                             f"{pool.get('architecture', '?')}, {pool.get('num_threads', '?')} thread(s)"))
    except Exception as exc:  # threadpoolctl missing or an unusual library: say so
        rows.append(("BLAS loaded", f"unknown ({type(exc).__name__})"))
    simd = np.show_config(mode="dicts").get("SIMD Extensions", {})
    rows.append(("CPU", _cpu_model()))
    rows.append(("numpy SIMD found", ", ".join(simd.get("found", [])) or "none"))
    rows.append(("BLAS threads in every notebook's kernel",
                 ", ".join(f"{k}={v}" for k, v in kernel_threads().items())))
    return rows


def write_run_report(path, runs, run_id, jobs=1, wall=None):
    """The runtimes of this run, the package versions and the BLAS, as a Markdown fragment for the Reproduce page.

    ``jobs`` notebooks ran at once; ``wall`` is the time from the first notebook's start to the
    last one's end (the sum of the notebooks' own times when omitted).
    """
    import platform
    from importlib import metadata

    total = sum(r.seconds for r in runs)
    wall = total if wall is None else wall
    split = any("n_workers" in r.parameters for r in runs)
    at_once = (f"{jobs} notebooks at a time, each in its own kernel"
               + (" (each notebook that declares n_workers given its share of the cores)" if split else "")
               + ", so a notebook's own time includes waiting for the cores the others use"
               if jobs > 1 else "one notebook at a time")
    lines = [f"Run `{run_id[:8]}` on {platform.system()} {platform.machine()}, Python {platform.python_version()}, "
             f"{os.cpu_count()} cores, {at_once}.", "", "| notebook | seconds | parameters |", "| --- | --- | --- |"]
    lines += [f"| {r.notebook} | {r.seconds:.1f} | {r.parameters or 'defaults'} |" for r in runs]
    lines += [f"| **all {len(runs)} notebooks**, from the first start to the last end | **{wall:.1f}** | |",
              f"| sum of the notebooks' own times | {total:.1f} | |"]
    lines += ["", "| linear algebra | in use |", "| --- | --- |"]
    lines += [f"| {what} | {value.replace('|', '/')} |" for what, value in blas_info()]
    lines += ["", "| package | version |", "| --- | --- |"]
    for name in ("numpy", "scipy", "control", "clarabel", "matplotlib", "joblib", "papermill",
                 "jupyter-book", "sphinx-exercise"):
        try:
            lines.append(f"| {name} | {metadata.version(name)} |")
        except metadata.PackageNotFoundError:
            lines.append(f"| {name} | not installed |")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def build_wheel(root, folder):
    """Build the book's wheel (``ddfilter_lite``, ``booktools`` and the thesis data) into ``folder``; its path.

    Raises
    ------
    BuildError
        When pip cannot build it, with pip's last lines.
    """
    import tempfile

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        # build from a clean copy: setuptools leaves build/ behind, whose stale files could enter a later wheel
        src = Path(tmp) / "src"
        ignore = shutil.ignore_patterns("__pycache__", "*.egg-info")
        for part in ("ddfilter_lite", "book/booktools", "data"):
            shutil.copytree(Path(root) / part, src / part, ignore=ignore)
        for name in ("pyproject.toml", "README.md"):
            shutil.copy2(Path(root) / name, src / name)
        proc = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "--no-build-isolation",
                               "--disable-pip-version-check", "-q", "-w", str(folder)], capture_output=True, text=True)
    wheels = sorted(folder.glob("ddfilter_lite-*.whl"))
    if proc.returncode != 0 or not wheels:
        tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-20:])
        raise BuildError(f"could not build the ddfilter_lite wheel (exit {proc.returncode}):\n{tail}")
    return wheels[-1]


def write_downloads(site, sources, log=print):
    """Offer every notebook for download: source, executed, and the teacher's export.

    Copies the committed notebooks to ``site/downloads/source``, writes the student and
    teacher sets of :mod:`booktools.teaching` to ``site/downloads/student`` and
    ``site/downloads/teacher``, and writes ``site/book/downloads_table.md``, the table of
    ``{download}`` links that the Downloads page includes (the executed notebooks are the
    ones in ``site/notebooks``).
    """
    from booktools import teaching

    folder = site / "downloads"
    (folder / "source").mkdir(parents=True, exist_ok=True)
    wheel = build_wheel(repo_root(), folder)   # the package of this checkout, whatever book is built
    import nbformat

    for src in sources:
        # the source copy too opens with what to install (the committed notebook stays as it is)
        nb = nbformat.read(src, as_version=4)
        nb.cells.insert(0, nbformat.v4.new_markdown_cell(teaching.install_note()))
        nbformat.write(nb, folder / "source" / src.name)
    export = teaching.export_notebooks(folder, [s.stem for s in sources], source_dir=sources[0].parent)
    exercises = {stem: len(labels) for stem, labels in export.exercises.items()}
    lines = ["| notebook | source | executed | student | teacher |", "| --- | --- | --- | --- | --- |"]
    for src in sources:
        name = src.name
        executed = site / "notebooks" / name
        row = [f"{{doc}}`{src.stem} <../notebooks/{src.stem}>`", f"{{download}}`source <../downloads/source/{name}>`",
               f"{{download}}`executed <../notebooks/{name}>`" if executed.is_file() else "not executed"]
        n = exercises.get(src.stem, 0)
        if n:
            row += [f"{{download}}`student <../downloads/student/{name}>` ({n} exercise{'s' if n > 1 else ''})",
                    f"{{download}}`teacher <../downloads/teacher/{name}>`"]
        else:
            row += ["(no exercises)", "(no exercises)"]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", f"The package, with the thesis data, for running these notebooks outside the repository: "
              f"{{download}}`{wheel.name} <../downloads/{wheel.name}>` (install it with its notebooks' dependencies: `{teaching.install_command()}`; "
              f"add the `cluster` extra for a Dask scheduler: `{teaching.install_command(('book', 'cluster'))}`)."]
    (site / "book").mkdir(exist_ok=True)
    (site / "book" / "downloads_table.md").write_text("\n".join(lines) + "\n", encoding="utf-8")
    log(f"downloads: {len(sources)} notebooks, {sum(exercises.values())} exercises in the student and teacher sets")


def _jupyter_book():
    exe = Path(sys.executable).with_name("jupyter-book")
    return [str(exe)] if exe.exists() else [sys.executable, "-c", "from jupyter_book.cli.main import main; main()"]


def build_book(root=None, out=None, only=None, parameters=None, html=True, log=print, jobs=DEFAULT_JOBS,
               results_dir=None):
    """Build the book; see the module docstring. Returns a :class:`BuildReport`.

    Parameters
    ----------
    root : path, optional
        Repository with ``_config.yml``, ``_toc.yml``, ``book/``, ``notebooks/``. Default:
        this checkout.
    out : path, optional
        Folder that receives ``_build/`` (default ``root``): ``<out>/_build/html`` is the book.
    only : list of str, optional
        Execute only these notebooks (stems); the HTML build then needs ``html=False``
        unless the table of contents lists no others.
    parameters : dict, optional
        Papermill parameters, given to every notebook that declares them.
    html : bool, default True
        Run jupyter-book after executing.
    jobs : int, default :data:`DEFAULT_JOBS`
        How many notebooks run at once (:func:`execute_notebooks`). The numbers do not depend
        on it; the times do.
    results_dir : path, optional
        Where the Monte-Carlo studies store their replicas (default ``<out>/_build/montecarlo``).
        The tests point it at the checkout's ``_build/montecarlo``, so that after ``./run book``
        they reuse the replicas it stored: every block is verified, and its fingerprint covers the
        code, the data and the numeric environment, so nothing stale or foreign is reused.

    Raises
    ------
    BuildError
        Listing failed cells, figure problems, or the jupyter-book failure.
    """
    jobs = execution.check_jobs(jobs)   # before anything is staged or run
    root = Path(root or repo_root()).resolve()
    out = Path(out or root).resolve()
    build = out / "_build"
    build.mkdir(parents=True, exist_ok=True)
    command = " ".join(["./run book" if Path(sys.argv[0]).name == "build.py" else Path(sys.argv[0]).name,
                        *sys.argv[1:]])
    holder = claim_lock(build / LOCK_NAME, command=command)
    if holder is not None:
        raise BuildError(f"another build is writing into {build}: pid {holder.get('pid')} on {holder.get('host')}, "
                         f"started {holder.get('started')} ({holder.get('command', 'command unknown')}); wait for it "
                         "to end, or build elsewhere with --out DIR")
    try:
        return _build_book(root, out, build, only, parameters, html, log, jobs, results_dir)
    finally:
        release_lock(build / LOCK_NAME)


def _build_book(root, out, build, only, parameters, html, log, jobs, results_dir=None):
    site = build / "site"
    started = time.time()
    run_id = uuid.uuid4().hex
    _stage(root, site)
    sources = sorted((root / "notebooks").glob("*.ipynb"))
    if only:
        unknown = set(only) - {s.stem for s in sources}
        if unknown:
            raise BuildError(f"no notebook named {sorted(unknown)} in {root / 'notebooks'}; have {[s.stem for s in sources]}")
        sources = [s for s in sources if s.stem in set(only)]
    if not sources:
        raise BuildError(f"no notebooks found in {root / 'notebooks'}")
    try:
        check_parameters(sources, parameters)
    except UnknownParameterError as exc:
        raise BuildError(str(exc)) from None
    jobs = min(jobs, len(sources))   # how many notebooks can run at once
    parameters = split_cores(sources, parameters, jobs)
    _warm_up_matplotlib(_tool_environment(build))
    warm_up_seconds = _warm_up_kernels(_tool_environment(build, root), sources, jobs, log)
    phase = time.perf_counter()
    runs = execute_notebooks(sources, site, run_id, parameters, log, jobs=jobs, results_dir=results_dir)
    wall = time.perf_counter() - phase
    log(f"{len(runs)} notebooks in {wall:.1f} s, {jobs} at a time (their own times add up to "
        f"{sum(r.seconds for r in runs):.1f} s)")
    problems = [r.error for r in runs if r.error]
    # a notebook that failed is reported once, by its error; the figures it consequently
    # did not write are not listed again
    ran = {r.notebook for r in runs if not r.error}
    fig_problems, records = check_figures(site, run_id, ran, started)
    problems += fig_problems
    # every registered claim of every notebook that ran must have been judged by it
    claim_records, claim_problems = ledger.collect(site / "claims", ran)
    problems += claim_problems
    (build / "claims.json").write_text(json.dumps(claim_records, indent=1, ensure_ascii=False) + "\n",
                                       encoding="utf-8")
    report = BuildReport(run_id, datetime.fromtimestamp(started, UTC).isoformat(), site, None, runs, records,
                         jobs, wall)
    manifest = {
        "run_id": run_id,
        "started_at": report.started_at,
        "jobs": jobs,
        "notebook_seconds": wall,
        "kernel_warm_up_seconds": warm_up_seconds,   # before the first notebook (None: no notebook needs them)
        "notebooks": [asdict(r) for r in runs],
        "figures": [asdict(r) for r in records],
    }
    (build / "figure-manifest.json").write_text(json.dumps(manifest, indent=2), encoding="utf-8")
    if problems:
        raise BuildError("the book build failed:\n  - " + "\n  - ".join(problems))
    write_run_report(site / "book" / "build_report.md", runs, run_id, jobs, wall)
    (site / "book" / "claims_ledger_table.md").write_text(ledger.ledger_markdown(claim_records), encoding="utf-8")
    write_downloads(site, sources, log)
    log(f"{len(records)} figures written by run {run_id[:8]}; manifest in {build / 'figure-manifest.json'}")
    if html:
        html_dir = build / "html"
        if html_dir.exists():
            shutil.rmtree(html_dir)
        cmd = _jupyter_book() + ["build", str(site), "--path-output", str(out), "-W", "--keep-going", "--builder", "html"]
        log("running: jupyter-book build (warnings are errors)")
        env = _with_tools(_tool_environment(build, root))
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
        if proc.returncode != 0 or not (html_dir / "index.html").is_file():
            tail = "\n".join((proc.stdout + proc.stderr).splitlines()[-60:])
            raise BuildError(f"jupyter-book build failed (exit {proc.returncode}):\n{tail}")
        report.html = html_dir
        log(f"book built: {html_dir / 'index.html'}")
    return report


def main(argv=None):
    execution.lines_as_they_come()
    parser = argparse.ArgumentParser(prog="python -m booktools.build", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="folder receiving _build/ (default: the repository)")
    parser.add_argument("--only", nargs="+", metavar="NOTEBOOK", help="execute only these notebooks (implies --no-html)")
    parser.add_argument("-p", "--parameter", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                        help="papermill parameter for every notebook that declares NAME (VALUE parsed as JSON)")
    parser.add_argument("--no-html", action="store_true", help="execute and check figures, skip jupyter-book")
    parser.add_argument("--jobs", type=execution.jobs_argument, default=DEFAULT_JOBS, metavar="N",
                        help=f"how many notebooks run at once (default {DEFAULT_JOBS}); the numbers do not depend on it")
    args = parser.parse_args(argv)
    params = {name: execution.parse_parameter_value(value) for name, value in args.parameter}

    def on_ctrl_c(signum, frame):   # from here on, the kernels' shutdown logs nothing: one line says it all
        import logging

        logging.disable(logging.CRITICAL)
        signal.default_int_handler(signum, frame)

    signal.signal(signal.SIGINT, on_ctrl_c)
    try:
        build_book(out=args.out, only=args.only, parameters=params, html=not (args.no_html or args.only),
                   jobs=args.jobs)
    except BuildError as exc:
        print(exc, file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(interrupted_line(Path(args.out or repo_root()).resolve() / "_build"), file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(130)   # the kernels are stopped; no thread's traceback after the one line
    return 0


def interrupted_line(build):
    """The one line a build stopped by Ctrl-C prints: what was interrupted, and what is kept."""
    running = sorted(_RUNNING)
    blocks = len(list((build / "montecarlo").glob("*/replicas_*.npz"))) if (build / "montecarlo").is_dir() else 0
    what = f"while executing {', '.join(running)}" if running else "outside the notebooks (staging or checks)"
    return (f"interrupted: the build into {build} stopped {what}; kept: {blocks} stored Monte-Carlo blocks in "
            f"{build / 'montecarlo'} (the next build reuses them); this build's pages are incomplete")


if __name__ == "__main__":
    sys.exit(main())
