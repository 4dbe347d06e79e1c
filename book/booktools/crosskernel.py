"""The same verdicts and the same printed numbers on every machine (issue 23).

Readers rerun the book on their own machines, where OpenBLAS picks other kernels for the same
arithmetic (``OPENBLAS_CORETYPE``; the CPU decides when it is unset). Where a computation is
well conditioned that changes the last bits; where a fit is ill-conditioned it can move the
fitted numbers visibly, flip a fit between "converged" and "failed", and so move a Monte-Carlo
summary. A page may print a number only to the digits the computation determines, and a verdict
may not depend on the machine.

:func:`run_under_kernels` executes notebooks once per kernel type, each into its own folder with
its own Monte-Carlo results and claim records (no run reuses another's stored replicas), and
:func:`compare` reads the executed notebooks back:

- every verdict the notebooks judged (their claim records, :mod:`booktools.ledger`);
- every glued value *as the page prints it*: the role's format spec applied to the glued
  ``text/plain`` exactly as myst-nb does (``{glue:text}`name:.2f``` prints two decimals);
- everything a code cell printed or displayed (tables, lines), with the seconds masked.

Two runs agree when every verdict is the same and every printed number agrees to the digits it
prints (:func:`agree`: at most one unit of the last digit apart, since a value on a rounding
boundary rounds either way), and every stability share within its own sampling error
(:func:`stability_tolerance`).

Usage::

    python -m booktools.crosskernel --out _build/crosskernel --kernels default Prescott \\
        --only ch07_univariate ch07_multivariate -p n_mc 300 -p n_residual 300
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

from booktools.execution import lines_as_they_come, parse_parameter_value, repo_root, run_notebook
from booktools.ledger import ENV_CLAIMS_DIR

__all__ = ["CHECKED", "REDUCED", "KernelRun", "Difference", "agree", "stability_tolerance", "printed_glue", "printed_outputs",
           "verdicts", "run_under_kernels", "compare", "main"]

#: The notebooks the test suite checks across kernel types, and their reduced parameters: both
#: Chapter 7 studies, at a few hundred replicas (the residual analyses of 7.1.6 and 7.2.2 too) and one
#: worker per notebook (two run at once).
CHECKED = ("ch07_univariate", "ch07_multivariate")
REDUCED = {"n_mc": 200, "n_residual": 200, "n_workers": 1}

# {glue}`name`, {glue:text}`name:.2f`, {glue:md}`name` in markdown cells; the optional format spec
# after the last colon (myst-nb's PasteTextRole); only the text role takes one
_ROLE = re.compile(r"\{glue(?::(?P<kind>[a-z]*))?\}`(?P<body>[^`]+)`")


@dataclass
class KernelRun:
    """One execution of the notebooks under one ``OPENBLAS_CORETYPE`` (``"default"``: unset)."""

    kernel: str
    folder: Path
    errors: dict = field(default_factory=dict)   # notebook -> what went wrong


@dataclass
class Difference:
    notebook: str
    what: str        # "verdict", "glue" (a value in the prose) or "output" (what a cell printed)
    name: str
    values: dict     # kernel -> printed value

    def __str__(self):
        vals = "; ".join(f"{k}: {v}" for k, v in self.values.items())
        return f"{self.notebook} {self.what} {self.name}: {vals}"


def _glued_values(nb):
    """``name -> text/plain`` of every value a notebook glued."""
    values = {}
    for cell in nb.cells:
        for out in cell.get("outputs", []):
            meta = out.get("metadata", {}).get("scrapbook")
            if not meta:
                continue
            key = meta.get("mime_prefix", "") + "text/plain"
            if key in out.get("data", {}):
                values[meta["name"]] = out["data"][key]
    return values


# what differs between two runs of the same computation however the numbers come out: the seconds
# a step took, and the memory address in a default repr
_VOLATILE = re.compile(r"\b\d+(?:\.\d+)?\s*(?:s|ms|seconds?|min)\b|\bat 0x[0-9a-f]+\b")
# How a run got its replicas: computed ("in 12.3 s", masked to "in <time>") or read back from the store
# ("(stored results)", where a run of the same kernel type and seed had stored them): not a number of the run.
_OBTAINED = re.compile(r"\bin <time>|\(stored results\)")
# What the numba cache did on the way (ddfilter_lite.engine.compiling): how many kernels a run compiled depends
# on what an earlier run had cached, not on the computation.
_COMPILED = re.compile(r"\bcompiled \d+ numba kernels?\b")


def printed_outputs(nb):
    """``"cell N" -> text`` of what each code cell printed or displayed (tables, lines), times masked.

    Figures are left out (their pixels are the figure check's business); ``N`` counts code cells.
    """
    printed = {}
    code = [c for c in nb.cells if c.cell_type == "code"]
    for i, cell in enumerate(code, 1):
        parts = []
        for out in cell.get("outputs", []):
            if out.get("output_type") == "stream":
                parts.append(out.get("text", ""))
            elif "scrapbook" not in out.get("metadata", {}):
                data = out.get("data", {})
                text = data.get("text/markdown") or ("" if "image/png" in data else data.get("text/plain", ""))
                parts.append(text)
        text = _OBTAINED.sub("<computed or stored>", _VOLATILE.sub("<time>", "".join(parts)))
        text = _COMPILED.sub("compiled <cached> numba kernels", text).strip()
        if text:
            printed[f"cell {i}"] = text
    return printed


def printed_glue(nb):
    """``"name:spec" -> text`` for every inline glue role of the notebook's markdown, as the page prints it.

    A role naming a value the notebook did not glue is left out (the build's ``-W`` catches it).
    """
    from myst_nb.core.variables import format_plain_text

    glued = _glued_values(nb)
    printed = {}
    for cell in nb.cells:
        if cell.cell_type != "markdown":
            continue
        for m in _ROLE.finditer(cell.source):
            body, kind = m.group("body"), m.group("kind") or ""
            key, spec = body, ""
            if kind == "text" and ":" in body:
                key, spec = body.rsplit(":", 1)
            if key not in glued:
                continue
            text = glued[key]
            printed[f"{key}:{spec}" if spec else key] = format_plain_text(text, spec) if kind == "text" else text
    return printed


def run_under_kernels(notebooks, kernels, out, parameters=None, jobs=2, log=print, results_dir=None):
    """Execute ``notebooks`` (stems in ``notebooks/``) once per kernel type into ``out/<kernel>/``.

    A kernel type is an ``OPENBLAS_CORETYPE`` name (``"Prescott"``, ``"Haswell"``, ``"SkylakeX"``), or
    ``"default"``: the variable is removed from the kernel's environment, whatever this process has,
    so OpenBLAS picks what the CPU supports.

    Each run gets its own claim records and figure folder; the figures are made but not drawn, linted or
    saved (:data:`booktools.figures.ENV_FIGURES_UNDRAWN`): what is compared is printed text and verdicts. The Monte-Carlo replicas go to
    ``out/<kernel>/montecarlo``, or all to ``results_dir`` when it is given (the tests give the
    checkout's store, so the machine's own kernels reuse what ``./run book`` stored): the
    store's fingerprint covers the numeric environment, OpenBLAS's kernel type included, so a
    run never reuses replicas computed under another kernel type. Up to ``jobs`` notebooks run
    at once (each in its own kernel, :func:`booktools.execution.run_concurrently`).
    """
    from booktools import execution, figures
    from booktools.build import tool_cache_dirs

    root = repo_root()
    out = Path(out)
    runs = {kernel: KernelRun(kernel, out / kernel) for kernel in kernels}
    tools = tool_cache_dirs(root / "_build")

    def task(kernel, name):
        def run():
            folder = runs[kernel].folder
            (folder / "claims").mkdir(parents=True, exist_ok=True)
            env = {**tools,
                   "DDFILTER_RESULTS_DIR": Path(results_dir or folder / "montecarlo").resolve(),
                   ENV_CLAIMS_DIR: (folder / "claims").resolve(),
                   figures.ENV_FIGURE_DIR: (folder / "figures").resolve(),
                   figures.ENV_FIGURE_URL: "figures",
                   figures.ENV_NOTEBOOK: name,
                   figures.ENV_RUN_ID: f"crosskernel-{kernel}",
                   # the figures are made but not drawn: their pixels are the book build's check, not this one's
                   figures.ENV_FIGURES_UNDRAWN: "1",
                   "MPLBACKEND": "module://matplotlib_inline.backend_inline"}
            # "default": the CPU's own choice, so OPENBLAS_CORETYPE is removed from the kernel's environment
            # (a session that sets it would otherwise run the same kernel type twice)
            env["OPENBLAS_CORETYPE"] = None if kernel == "default" else kernel
            src = root / "notebooks" / f"{name}.ipynb"
            error = run_notebook(src, folder / f"{name}.ipynb", cwd=folder, parameters=parameters, env=env)
            log(f"{kernel}: {name} " + (f"failed: {error}" if error else "done"))
            return error
        return run

    tasks = {(k, n): task(k, n) for n in notebooks for k in kernels}
    for (kernel, name), error in execution.run_concurrently(tasks, jobs):
        if error:
            runs[kernel].errors[name] = error
    return list(runs.values())


def verdicts(folder):
    """``(notebook, claim id) -> verdict`` of the claim records of one run's folder."""
    found = {}
    for path in sorted((Path(folder) / "claims").glob("*.json")):
        for rec in json.loads(path.read_text(encoding="utf-8")):
            found[(path.stem, rec["id"])] = rec["verdict"]
    return found


_NUMBER = re.compile(r"[-+]?\d+(?:\.(\d+))?(?:[eE][-+]?\d+)?")
# A row's stability as the ledger prints it (booktools.ledger.stability_text): a share of R
# bootstrap resamples, itself a Monte-Carlo estimate with binomial error sqrt(p (1 - p) / R).
_STABILITY = re.compile(r"(\d+(?:\.\d+)?) % of (\d+) resamples")


def stability_tolerance(p_a, p_b, resamples):
    """Largest difference (in percent) two printed stability shares may show and still agree.

    Two standard errors of a share of ``resamples`` draws at the pair's mean share
    (:math:`2\\sqrt{p(1-p)/R}`), and never less than the 1.5 units of the last digit that any
    printed number is allowed: the share is printed to 1 %, finer than its own sampling error
    (about 3 % at 70 % of 200), so a few replicas that another BLAS kernel moves across a rule's edge
    can move it by more than one printed unit without the verdict or its stability changing.
    """
    p = min(max((p_a + p_b) / 200.0, 0.0), 1.0)
    return max(1.5, 200.0 * (p * (1 - p) / resamples) ** 0.5)


def agree(a, b):
    """Whether two printed texts agree to the digits they print.

    The texts must be the same outside their numbers, and each pair of numbers must differ by at
    most one unit of the last digit both print (of whole numbers that both end in zeros, the last
    non-zero digit both show: ``27000`` and ``26000`` are to thousands): a value
    that sits on a rounding boundary rounds either way on two machines, and that is all the
    printed digits can say. A difference of two units or more means the page prints digits the
    computation does not determine.
    """
    if a == b:
        return True
    if _NUMBER.sub("#", a) != _NUMBER.sub("#", b):
        return False
    # stability shares: compared within their binomial sampling error (stability_tolerance)
    shares = {}
    for sa, sb in zip(_STABILITY.finditer(a), _STABILITY.finditer(b)):
        if sa.group(2) != sb.group(2):
            return False
        pa, pb = float(sa.group(1)), float(sb.group(1))
        shares[sa.start(1)] = abs(pa - pb) <= stability_tolerance(pa, pb, int(sa.group(2)))
    for x, y in zip(_NUMBER.finditer(a), _NUMBER.finditer(b), strict=True):
        if x.start() in shares:
            if not shares[x.start()]:
                return False
            continue
        if x.group(0) == y.group(0):
            continue
        if "e" in x.group(0).lower() or "e" in y.group(0).lower():
            return False
        # to the digits both print (one run may print a digit more, where a number's sampling
        # error sits on a decade and the decimals chosen from it differ)
        decimals = min(len(x.group(1) or ""), len(y.group(1) or ""))
        if x.group(1) is None and y.group(1) is None:
            # whole numbers: rounded to tens or hundreds (a statistic printed to its sampling error,
            # ddfilter_lite.claims.digits) where both end in zeros; the unit is the last digit both show
            decimals = -min(_trailing_zeros(x.group(0)), _trailing_zeros(y.group(0)))
        if abs(float(x.group(0)) - float(y.group(0))) > 1.5 * 10.0 ** -decimals:
            return False
    return True


def _trailing_zeros(text):
    """Zeros that end a whole number's digits; a zero itself has as many as the number it is compared with."""
    digits = text.lstrip("+-")
    return len(digits) - len(digits.rstrip("0")) if digits.strip("0") else 99


def _differ(vals):
    first, *rest = vals.values()
    return any(not agree(first, v) for v in rest)


def compare(runs):
    """Every verdict and printed glued value that differs between the runs, as :class:`Difference` rows."""
    import nbformat

    diffs = []
    verdicts_by = {run.kernel: verdicts(run.folder) for run in runs}
    keys = sorted(set().union(*verdicts_by.values()))
    for key in keys:
        vals = {k: v.get(key, "(not judged)") for k, v in verdicts_by.items()}
        if len(set(vals.values())) > 1:
            diffs.append(Difference(key[0], "verdict", key[1], vals))
    notebooks = sorted({p.stem for run in runs for p in run.folder.glob("*.ipynb")})
    for name in notebooks:
        printed = {}
        for run in runs:
            path = run.folder / f"{name}.ipynb"
            printed[run.kernel] = printed_glue(nbformat.read(path, as_version=4)) if path.exists() else {}
        for key in sorted(set().union(*printed.values())):
            vals = {k: p.get(key, "(not glued)") for k, p in printed.items()}
            if _differ(vals):
                diffs.append(Difference(name, "glue", key, vals))
        outputs = {}
        for run in runs:
            path = run.folder / f"{name}.ipynb"
            outputs[run.kernel] = printed_outputs(nbformat.read(path, as_version=4)) if path.exists() else {}
        for key in sorted(set().union(*outputs.values()), key=lambda k: int(k.split()[1])):
            vals = {k: o.get(key, "(nothing printed)") for k, o in outputs.items()}
            if _differ(vals):
                diffs.append(Difference(name, "output", key, _first_difference(vals)))
    return diffs


def _first_difference(vals):
    """The first line where the printed texts differ, per run (a whole table would drown it)."""
    lines = {k: v.splitlines() for k, v in vals.items()}
    n = max(len(v) for v in lines.values())
    for i in range(n):
        row = {k: (v[i] if i < len(v) else "") for k, v in lines.items()}
        if _differ(row):
            return {k: f"line {i + 1}: {t}" for k, t in row.items()}
    return vals


def main(argv=None):
    lines_as_they_come()
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("_build/crosskernel"))
    ap.add_argument("--kernels", nargs="+", default=["default", "Prescott"])
    ap.add_argument("--only", nargs="+", default=list(CHECKED))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("-p", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"))
    args = ap.parse_args(argv)
    params = {**REDUCED, **{k: parse_parameter_value(v) for k, v in args.p}}
    runs = run_under_kernels(args.only, args.kernels, args.out, params, jobs=args.jobs)
    failed = [(r.kernel, n, e) for r in runs for n, e in r.errors.items()]
    for kernel, name, error in failed:
        print(f"error: {name} under {kernel}: {error}", file=sys.stderr)
    diffs = compare(runs)
    for d in diffs:
        print(d)
    print(f"{len(diffs)} differences between {', '.join(args.kernels)}")
    return 1 if diffs or failed else 0


if __name__ == "__main__":
    sys.exit(main())
