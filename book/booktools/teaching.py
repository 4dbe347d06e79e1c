"""The teacher's export: student notebooks without solutions, teacher notebooks with them.

The chapter notebooks write exercises with sphinx-exercise's MyST directives::

    ```{exercise} Choosing g and h
    :label: ex-2-1

    Simulate each of the three problems ...
    ```

    ```{solution-start} ex-2-1
    :class: dropdown
    ```
    (markdown and code cells of the solution)
    ```{solution-end}
    ```

:func:`export_notebooks` writes two sets of notebooks that open in plain Jupyter:

* **student**: everything between ``{solution-start}`` and ``{solution-end}`` is removed
  (prose and code cells alike), and an empty code cell headed ``# Exercise 2.1: your
  answer`` takes its place;
* **teacher**: the solutions stay, each headed "Solution to Exercise 2.1".

A cell tagged ``teacher-only`` (:data:`TEACHER_ONLY_TAG`; a cell without exercise markup) is
left out of the student version: the claims rows of a chapter (``claims.show()``), whose
verdicts give the exercises' answers away and whose check would fail once the solutions
that judge some claims are removed.

In both, the exercise directives become ordinary markdown ("**Exercise 2.1** (Choosing g
and h)"), and papermill parameters given to the export (another ``seed`` per student, a
smaller ``n_mc``) are written into each notebook as papermill's injected-parameters cell.
``--execute`` runs every exported notebook and reports any that fail (``--jobs N``: up to N
at once).

Usage (``./run export`` sets up the environment first)::

    python -m booktools.teaching --out _build/teaching -p seed 7 --execute --jobs 2
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from booktools import answers as _answers
from booktools.execution import (
    caller_path,
    check_jobs,
    check_parameters,
    declared_parameters,
    jobs_argument,
    lines_as_they_come,
    parse_parameter_value,
    repo_root,
    run_concurrently,
    run_notebook,
)
from booktools.figures import ENV_FIGURES_UNDRAWN

__all__ = ["TEACHER_ONLY_TAG", "wheel_name", "install_command", "install_note", "ExerciseError", "ExportReport", "split_notebook", "export_notebooks", "execute_exported", "export_class", "main"]

TEACHER_ONLY_TAG = "teacher-only"
"""Cells with this tag stay in the teacher's version only."""

_EXERCISE = re.compile(r"```\{exercise\}[ \t]*(?P<title>[^\n]*)\n(?P<body>.*?)\n```[ \t]*(?=\n|$)", re.S)
_SOLUTION_START = re.compile(r"```\{solution-start\}[ \t]*(?P<label>[^\s`]*)[^\n]*\n(?:[ \t]*:[\w-]+:[^\n]*\n)*```[ \t]*(?:\n|$)")
_SOLUTION_END = re.compile(r"```\{solution-end\}[ \t]*\n```[ \t]*(?:\n|$)")
_LABEL = re.compile(r"^:label:[ \t]*(\S+)[ \t]*$", re.M)
_OPTION = re.compile(r"^:[\w-]+:[^\n]*$\n?", re.M)


class ExerciseError(ValueError):
    """A notebook's exercise markup is malformed (unclosed or unmatched solution)."""


@dataclass
class ExportReport:
    """What :func:`export_notebooks` wrote."""

    out: Path
    student: list = field(default_factory=list)
    teacher: list = field(default_factory=list)
    exercises: dict = field(default_factory=dict)   # notebook stem -> exercise labels
    solutions: dict = field(default_factory=dict)   # notebook stem -> removed solution texts
    executed: dict = field(default_factory=dict)    # exported path -> error or None

    def failures(self):
        return {k: v for k, v in self.executed.items() if v}


_number = _answers.exercise_number


def _exercise_label(body):
    """The ``:label:`` of an exercise directive's body, or None."""
    m = _LABEL.search(body)
    return m.group(1) if m else None


def _plain_exercise(match):
    body = match.group("body")
    label = _exercise_label(body)
    text = _OPTION.sub("", body).strip("\n")
    title = match.group("title").strip()
    head = f"**Exercise {_number(label)}**" + (f" ({title})" if title else "")
    return f"{head}\n\n{text}"


def _segments(source):
    """Split markdown ``source`` into ('text'|'start'|'end', text, label) pieces, in order."""
    pieces, pos = [], 0
    markers = sorted([(m.start(), m.end(), "start", m.group("label")) for m in _SOLUTION_START.finditer(source)]
                     + [(m.start(), m.end(), "end", None) for m in _SOLUTION_END.finditer(source)])
    for start, end, kind, label in markers:
        pieces.append(("text", source[pos:start], None))
        pieces.append((kind, source[start:end], label))
        pos = end
    pieces.append(("text", source[pos:], None))
    return pieces


def split_notebook(nb, name="notebook"):
    """The student and teacher versions of notebook ``nb`` (an ``nbformat`` node).

    Returns
    -------
    student, teacher : NotebookNode
    labels : list of str
        The exercise labels found, in order.
    removed : list of str
        The solution texts (markdown and code) left out of the student version.

    Raises
    ------
    ExerciseError
        A solution that starts inside another, ends without starting, or never ends.
    """
    import copy

    import nbformat

    student, teacher = copy.deepcopy(nb), copy.deepcopy(nb)
    student.cells, teacher.cells = [], []
    labels, removed = [], []
    specs = {}  # label -> the answers its solution's answer cell defines
    inside = None  # label of the open solution
    for index, cell in enumerate(nb.cells):
        if TEACHER_ONLY_TAG in cell.metadata.get("tags", []):
            if _SOLUTION_START.search(cell.source) or _SOLUTION_END.search(cell.source):
                raise ExerciseError(f"{name}, cell {index}: a {TEACHER_ONLY_TAG!r} cell cannot hold exercise markup")
            teacher.cells.append(copy.deepcopy(cell))
            continue
        if cell.cell_type != "markdown":
            if inside is None:
                student.cells.append(copy.deepcopy(cell))
            else:
                removed.append(cell.source)
                label = _answers.answer_label(cell)
                if label is not None:
                    if label != inside:
                        raise ExerciseError(f"{name}, cell {index}: answer cell {label!r} inside solution {inside!r}")
                    specs[label] = _answers.answer_specs(cell)
            teacher.cells.append(copy.deepcopy(cell))
            continue
        student_text, teacher_text, placeholders = [], [], []
        for kind, text, label in _segments(cell.source):
            if kind == "start":
                if inside is not None:
                    raise ExerciseError(f"{name}, cell {index}: solution {label!r} starts inside solution {inside!r}")
                inside = label or "?"
                teacher_text.append(f"**Solution to Exercise {_number(inside)}**\n")
            elif kind == "end":
                if inside is None:
                    raise ExerciseError(f"{name}, cell {index}: a solution-end without a solution-start")
                placeholders.append((len(student_text), inside))
                inside = None
            else:
                plain = _EXERCISE.sub(_plain_exercise, text)
                labels += [_exercise_label(m.group("body")) for m in _EXERCISE.finditer(text)]
                teacher_text.append(plain)
                if inside is None:
                    student_text.append(plain)
                elif text.strip():
                    removed.append(text)
        # the student cell is cut where each solution ended: text before, answer cell, text after
        cut, start = [], 0
        for at, label in placeholders:
            cut.append(("md", "".join(student_text[start:at])))
            cut.append(("answer", label))
            start = at
        cut.append(("md", "".join(student_text[start:])))
        for kind, value in cut:
            if kind == "answer":
                student.cells += _answer_cells(value, specs.get(value))
            elif value.strip():
                student.cells.append(nbformat.v4.new_markdown_cell(value.strip("\n")))
        teacher_source = "".join(teacher_text).strip("\n")
        if teacher_source:
            teacher.cells.append(nbformat.v4.new_markdown_cell(teacher_source))
    if inside is not None:
        raise ExerciseError(f"{name}: solution {inside!r} is never closed by a solution-end")
    labels = [lab for lab in labels if lab]
    return student, teacher, labels, removed


def _answer_cells(label, specs):
    """The student's answer cell for exercise ``label`` (and its self-check when the answers are named)."""
    import nbformat

    head = f"# Exercise {_number(label)}: your answer\n"
    if not specs:
        return [nbformat.v4.new_code_cell(head)]
    body = "".join(f"{name} = None\n" for name in specs)
    meta = {"tags": [_answers.ANSWER_TAG + label], "ddfilter_lite": {"answers": specs}}
    check = nbformat.v4.new_code_cell(_answers.self_check_source(label),
                                      metadata={"tags": [_answers.SELF_CHECK_TAG], "ddfilter_lite": {"self_check": label}})
    return [nbformat.v4.new_code_cell(head + body, metadata=meta), check]


def wheel_name():
    """File name of the book's wheel (``ddfilter_lite`` with ``booktools`` and the thesis data)."""
    from importlib import metadata

    return f"ddfilter_lite-{metadata.version('ddfilter_lite')}-py3-none-any.whl"


def install_command(extras=("book",)):
    """The ``pip install`` line of the wheel with its ``extras`` (``book``: the notebooks; ``cluster``: Dask)."""
    return f'pip install "{wheel_name()}[{",".join(extras)}]"'


def install_note():
    """The first cell of every downloaded notebook: exactly what to install to run it outside the repository."""
    return (
        "**Running this notebook.** It needs the book's package `ddfilter_lite` (with the thesis's data and the "
        "book's plotting helpers `booktools`) and what the notebooks use (Jupyter's kernel, papermill, myst-nb, "
        f"matplotlib: the wheel's `book` extra). Download `{wheel_name()}` from the book's Downloads page and "
        "install it into a Python 3.11 environment:\n\n"
        f"```bash\n{install_command()}\n```\n\n"
        "then open this notebook in Jupyter from any folder. To run a Monte-Carlo notebook on a Dask cluster "
        f"(its `scheduler` parameter), run `{install_command(('book', 'cluster'))}` instead. "
        "In a checkout of the book's repository, `./run env` sets up `.venv` with all of it."
    )


def export_notebooks(out, notebooks=None, *, source_dir=None, parameters=None, include_all=False):
    """Write ``out/student/*.ipynb`` and ``out/teacher/*.ipynb``.

    Parameters
    ----------
    out : path
        Folder that receives ``student/`` and ``teacher/`` (created, existing files replaced).
    notebooks : list of str, optional
        Notebook stems to export. Default: every notebook of ``source_dir`` with exercises
        (every notebook with ``include_all``).
    source_dir : path, optional
        Folder of the chapter notebooks (default: this checkout's ``notebooks/``).
    parameters : dict, optional
        Papermill parameters written into every notebook that declares them.

    Returns
    -------
    ExportReport
    """
    import nbformat
    from papermill.parameterize import parameterize_notebook

    source_dir = Path(source_dir or repo_root() / "notebooks")
    available = {p.stem: p for p in sorted(source_dir.glob("*.ipynb"))}
    unknown = sorted(set(notebooks or ()) - set(available))
    if unknown:
        raise ValueError(f"no notebook named {unknown} in {source_dir}; have {sorted(available)}")
    chosen = list(available.values()) if notebooks is None else [available[n] for n in notebooks]
    read = {path: nbformat.read(path, as_version=4) for path in chosen}
    if notebooks is None and not include_all:  # by default only the notebooks that have exercises
        read = {path: nb for path, nb in read.items() if any("{exercise}" in c.source for c in nb.cells)}
    check_parameters(list(read), parameters)   # UnknownParameterError (a ValueError) names the typo
    out = Path(out)
    report = ExportReport(out=out)
    for sub in ("student", "teacher"):
        (out / sub).mkdir(parents=True, exist_ok=True)
    for path, nb in read.items():
        student, teacher, labels, removed = split_notebook(nb, path.name)
        params = declared_parameters(path, parameters)
        digest = _answers.source_digest(path)   # what its answers are computed from (stale references)
        for sub, version, bucket in (("student", student, report.student), ("teacher", teacher, report.teacher)):
            if params:
                version.metadata.setdefault("papermill", {})  # papermill records the parameters here
                for cell in version.cells:  # and reads the tags of every cell
                    cell.metadata.setdefault("tags", [])
                version = parameterize_notebook(version, params, report_mode=False)
                for cell in version.cells:
                    if not cell.metadata.get("tags"):
                        cell.metadata.pop("tags", None)
            version.cells.insert(0, nbformat.v4.new_markdown_cell(install_note()))
            version.metadata.setdefault("ddfilter_lite", {})["export"] = {"set": sub, "source": f"notebooks/{path.name}",
                                                                          "parameters": params, "digest": digest}
            target = out / sub / path.name
            nbformat.write(version, target)
            bucket.append(target)
        report.exercises[path.stem] = labels
        report.solutions[path.stem] = removed
    return report


def execute_exported(report, *, log=print, jobs=1, references=None, teacher_figures=True):
    """Execute every notebook of ``report`` in place; errors go to ``report.executed``.

    The teacher notebooks run first, with their answers captured
    (:func:`booktools.answers.execute_captured`); the student notebooks' self-check cells then
    receive the digests of those answers, and run with papermill. The captured answers are
    also kept in ``OUT/references`` (:func:`booktools.answers.store_reference`), where
    ``./run grade --references`` finds them.

    ``jobs``: how many notebooks run at once (each in its own kernel). A student notebook
    starts once its chapter's teacher notebook has ended (its self-checks come from that run);
    with ``jobs=1`` every teacher notebook runs, then every student notebook. ``log`` gets one
    line per notebook as it ends (``[3/16] teacher/ch02_intuition.ipynb: ok (12.3 s)``), and
    ``report.executed`` comes out the same, in the order of ``report.teacher + report.student``.
    ``references``: the folder the teacher's answers go to (default ``OUT/references``).
    ``teacher_figures``: False when the executed teacher notebooks are thrown away (a class's
    export keeps only their answers, :func:`export_class`): their figures are then made but
    not drawn (:data:`booktools.figures.ENV_FIGURES_UNDRAWN`), so the figure lint does not run
    on them either. The student notebooks, handed out executed, always draw theirs.
    """
    jobs = check_jobs(jobs)
    paths = report.teacher + report.student
    waiting = {path.name: path for path in report.student}   # a student waits for its teacher of that name
    teachers = {path.name for path in report.teacher}
    references = Path(references) if references is not None else report.out / "references"
    env = None if teacher_figures else {ENV_FIGURES_UNDRAWN: "1"}
    tasks = {path: partial(_timed, _execute_teacher, report.out, path, references, env) for path in report.teacher}
    tasks.update({path: partial(_timed, run_notebook, path, path, path.parent)
                  for name, path in waiting.items() if name not in teachers})

    def then(path, _):
        student = waiting.get(path.name) if path in report.teacher else None
        return {student: partial(_timed, run_notebook, student, student, student.parent)} if student else {}

    for i, (path, (error, seconds)) in enumerate(run_concurrently(tasks, jobs, then=then), 1):
        report.executed[str(path)] = error
        log(f"[{i}/{len(paths)}] {path.parent.name}/{path.name}: {'FAILED ' + error if error else 'ok'} ({seconds:.1f} s)")
    for path in paths:   # in the order of the notebooks, whatever order they ended in
        if str(path) in report.executed:
            report.executed[str(path)] = report.executed.pop(str(path))
    return report


def _timed(fn, *args):
    start = time.perf_counter()
    return fn(*args), time.perf_counter() - start


def _execute_teacher(out, path, references, env=None):
    """Run teacher notebook ``path`` with its answers captured; store them and fill its student's self-checks."""
    import nbformat

    nb = nbformat.read(path, as_version=4)
    export = nb.metadata.get("ddfilter_lite", {}).get("export", {})
    prepared, specs = _answers.prepare(nb)
    # a cell may take as long as the grader allows the teacher's reference run
    values, errors = _answers.execute_captured(prepared, path.parent, keep=path, timeout=_answers.REFERENCE_TIMEOUT,
                                               env=env)
    error = _answers.error_text(errors)
    if error is None and all(label in values for label in specs):
        # one file per chapter and parameter set: teacher notebooks running at once never share one
        _answers.store_reference(references, Path(export.get("source", path.name)).stem,
                                 dict(export.get("parameters") or {}), values, specs, source=export.get("digest"))
    student = out / "student" / path.name
    if student.exists():
        nbformat.write(_answers.fill_self_checks(nbformat.read(student, as_version=4), values, specs), student)
    return error


def export_class(out, roster, notebooks=None, *, source_dir=None, parameters=None, execute=False, log=print, jobs=1):
    """A class's handout from a roster: ``out/students/<id>/*.ipynb`` (each with the student's seed),
    ``out/teacher/`` (the solutions, at the class's parameters), ``out/roster.json`` (every seed
    resolved, the notebooks and parameters: what ``./run grade --roster`` checks submissions
    against) and, with ``execute``, ``out/references/`` (the teacher's answers for every
    student's seed, keyed: :mod:`booktools.signing`) and the students' self-checks.

    Parameters
    ----------
    roster : Roster
        From :func:`booktools.roster.read_roster` (its ``class_seed`` is recorded).
    parameters : dict, optional
        The class's papermill parameters besides the seed (a ``seed`` here is an error: each
        student's comes from the roster).

    Returns
    -------
    dict
        Student id -> :class:`ExportReport` of that student's export.
    """
    import shutil

    from booktools.roster import write_roster

    parameters = dict(parameters or {})
    if "seed" in parameters:
        raise ValueError("parameters must not set seed with a roster: each student's seed comes from the roster "
                         "(a seed column, or drawn from --class-seed)")
    out = Path(out)
    teacher = export_notebooks(out / ".class-teacher", notebooks, source_dir=source_dir, parameters=parameters)
    (out / "teacher").mkdir(parents=True, exist_ok=True)
    for path in teacher.teacher:
        shutil.copy(path, out / "teacher" / path.name)
    shutil.rmtree(out / ".class-teacher")
    stems = sorted(teacher.exercises)
    roster.notebooks, roster.parameters = stems, parameters
    reports = {}
    for n, student in enumerate(roster.students, 1):
        work = out / ".class-work" / student.id
        report = export_notebooks(work, stems, source_dir=source_dir, parameters={**parameters, "seed": student.seed})
        if execute:
            # the teacher's runs give answers only (their notebooks are not kept): no figure drawn
            execute_exported(report, log=lambda line, sid=student.id: log(f"{sid} {line}"), jobs=jobs,
                             references=out / "references", teacher_figures=False)
        target = out / "students" / student.id
        target.mkdir(parents=True, exist_ok=True)
        for path in report.student:
            shutil.copy(path, target / path.name)
        reports[student.id] = report
        log(f"[{n}/{len(roster.students)}] {student.id}: seed {student.seed}, {len(report.student)} notebooks "
            f"in {target}")
    shutil.rmtree(out / ".class-work", ignore_errors=True)
    write_roster(roster, out / "roster.json")
    return reports


def main(argv=None):
    lines_as_they_come()
    parser = argparse.ArgumentParser(prog="python -m booktools.teaching", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=None, help="output folder (default _build/teaching of the checkout)")
    parser.add_argument("--roster", type=Path, default=None,
                        help="class roster (CSV id,name[,email][,seed]): one folder per student, each with their seed")
    parser.add_argument("--class-seed", type=int, default=None,
                        help="with --roster: the seed the students' seeds are drawn from (default: a random one, "
                             "recorded in roster.json)")
    parser.add_argument("--only", nargs="+", metavar="NOTEBOOK", help="export only these notebooks (stems)")
    parser.add_argument("--notebooks", type=Path, default=None, metavar="DIR",
                        help="folder of the chapter notebooks (default: the checkout's notebooks/)")
    parser.add_argument("--all", action="store_true", help="export every notebook, also those without exercises")
    parser.add_argument("-p", "--parameter", nargs=2, action="append", default=[], metavar=("NAME", "VALUE"),
                        help="papermill parameter for every notebook that declares NAME (VALUE parsed as JSON)")
    parser.add_argument("--execute", action="store_true", help="run every exported notebook and report failures")
    parser.add_argument("--jobs", type=jobs_argument, default=1, metavar="N",
                        help="with --execute: run up to N notebooks at once, each in its own kernel (default 1)")
    args = parser.parse_args(argv)
    if args.jobs != 1 and not args.execute:
        parser.error("--jobs needs --execute (it says how many notebooks run at once)")

    params = {name: parse_parameter_value(value) for name, value in args.parameter}
    out = caller_path(args.out) if args.out else repo_root() / "_build" / "teaching"
    if args.class_seed is not None and args.roster is None:
        parser.error("--class-seed needs --roster (it draws the students' seeds)")
    if args.roster is not None:
        import secrets

        from booktools.roster import read_roster

        try:
            roster = read_roster(caller_path(args.roster),
                                 class_seed=args.class_seed if args.class_seed is not None else secrets.randbelow(2**31))
            reports = export_class(out, roster, args.only, parameters=params, execute=args.execute, jobs=args.jobs,
                                   source_dir=caller_path(args.notebooks))
        except (ValueError, ExerciseError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(f"{len(reports)} students' notebooks in {out}/students, the teacher's in {out}/teacher, "
              f"the roster in {out}/roster.json" + (f", the references in {out}/references" if args.execute else ""))
        failed = {k: v for r in reports.values() for k, v in r.failures().items()}
        if failed:
            print("failed:\n  - " + "\n  - ".join(f"{k}: {v}" for k, v in failed.items()), file=sys.stderr)
            return 1
        return 0
    try:
        report = export_notebooks(out, args.only, parameters=params, include_all=args.all,
                                  source_dir=caller_path(args.notebooks))
    except (ValueError, ExerciseError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    n_ex = sum(len(v) for v in report.exercises.values())
    print(f"{len(report.student)} student and {len(report.teacher)} teacher notebooks with {n_ex} exercises "
          f"in {report.out}/student and {report.out}/teacher")
    if args.execute:
        execute_exported(report, jobs=args.jobs)
        failed = report.failures()
        if failed:
            print("failed:\n  - " + "\n  - ".join(f"{k}: {v}" for k, v in failed.items()), file=sys.stderr)
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
