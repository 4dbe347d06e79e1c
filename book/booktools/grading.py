"""The grading command: a folder of submitted student notebooks, graded against the teacher's answers.

For each submitted notebook (``SUBMISSIONS/alice/ch02_intuition.ipynb``, or
``SUBMISSIONS/alice_ch02_intuition.ipynb`` for a flat folder; the student is the first folder,
else the file name), :func:`grade_submissions`

1. reads the chapter and the parameters (the student's ``seed``) the export wrote into the
   notebook's metadata;
2. computes the reference: the teacher's notebook of that chapter, exported again for those
   parameters, executed with its answers captured (:mod:`booktools.answers`), once for each
   chapter and parameter set (kept in ``OUT/references``, or taken from the ``references/``
   folder of an executed export, ``--references``);
3. executes the submission in a fresh kernel, every cell limited to ``timeout`` seconds, with
   its self-check cells removed and a capture cell inserted after each answer cell: the
   grader's comparison never runs in the student's kernel, so editing a self-check gains
   nothing;
4. gives each exercise the share of its answers that match the reference within their
   tolerance.

A notebook that is not valid JSON, a cell that raises and a cell that hangs are reported in the
row of the notebook; the other exercises and notebooks are graded all the same. It writes
``OUT/grades.csv`` (one row per student, notebook and exercise), ``OUT/summary.md`` and the
executed submissions in ``OUT/executed/``.

Why not nbgrader or otter-grader: both install beside the pinned stack, and nbgrader's SQLite
gradebook works offline, but each wants its own assignment format (nbgrader's solution markers
and checksummed test cells in a course folder, otter's ``# BEGIN QUESTION`` cells and, by
default, Docker) in place of the book's sphinx-exercise directives and export, and neither
computes a reference per student's seed outside the student's kernel. The pieces this needs
(tagged answer cells, a capture cell, a comparison, a table) are a few hundred lines here.

``--jobs N`` grades up to N notebooks at once, each in its own kernel; a reference several of
them need is computed once.

Usage (``./run grade`` sets up the environment first)::

    python -m booktools.grading SUBMISSIONS --out _build/grades --timeout 600 --jobs 2
"""

from __future__ import annotations

import argparse
import csv
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from booktools import answers
from booktools.execution import check_jobs, jobs_argument, repo_root, run_concurrently
from booktools.teaching import export_notebooks

__all__ = ["Grade", "reference_answers", "grade_notebook", "grade_submissions", "write_report", "main"]


@dataclass
class Grade:
    """The grade of one submitted notebook."""

    student: str
    path: str
    notebook: str = "?"
    parameters: dict = field(default_factory=dict)
    points: dict = field(default_factory=dict)    # label -> points (0..1)
    details: dict = field(default_factory=dict)   # label -> what was right or wrong
    status: str = "ok"

    @property
    def total(self):
        return round(sum(self.points.values()), 2)


_REFERENCE_LOCKS = {}   # reference file -> the lock of whoever computes it
_REFERENCE_LOCKS_GUARD = threading.Lock()


def _reference_lock(path):
    with _REFERENCE_LOCKS_GUARD:
        return _REFERENCE_LOCKS.setdefault(str(Path(path).resolve()), threading.Lock())


def reference_answers(stem, parameters, *, cache=None, source_dir=None, timeout=answers.REFERENCE_TIMEOUT):
    """The teacher's answers ``{label: {name: value}}`` and specs of notebook ``stem`` for ``parameters``.

    With a ``cache`` folder, each chapter and parameter set is computed once: a grade that
    needs a reference another thread of this process is computing waits for it and reads the
    stored file (``./run grade --jobs N``).

    Raises
    ------
    RuntimeError
        The teacher's notebook could not compute an answer (the grading would be meaningless).
    """
    if cache is None:
        return _compute_reference(stem, parameters, source_dir, timeout)
    with _reference_lock(answers.reference_path(cache, stem, parameters)):
        stored = answers.load_reference(cache, stem, parameters)
        if stored is not None:
            return stored
        values, specs = _compute_reference(stem, parameters, source_dir, timeout)
        answers.store_reference(cache, stem, parameters, values, specs)
        return values, specs


def _compute_reference(stem, parameters, source_dir, timeout):
    """Export the teacher's ``stem`` for ``parameters`` and run it with its answers captured."""
    import nbformat

    with tempfile.TemporaryDirectory(prefix="ddfilter-reference-") as tmp:
        report = export_notebooks(tmp, [stem], source_dir=source_dir, parameters=parameters)
        path = report.teacher[0]
        prepared, specs = answers.prepare(nbformat.read(path, as_version=4))
        values, errors = answers.execute_captured(prepared, path.parent, timeout=timeout)
    missing = [label for label in specs if label not in values]
    if missing or errors:
        raise RuntimeError(f"the teacher's {stem} with {parameters} did not compute {missing or 'every answer'}: {errors}")
    return values, specs


def _student_of(path, root):
    rel = Path(path).relative_to(root)
    return rel.parts[0] if len(rel.parts) > 1 else rel.stem


def _guess_stem(path, known):
    return next((s for s in sorted(known, key=len, reverse=True) if s in Path(path).stem), None)


def grade_notebook(path, root, *, out, timeout=600, source_dir=None, references=None):
    """Grade one submitted notebook; never raises for a bad submission (see :class:`Grade`).

    ``references``: folder of the teacher's answers (default ``out/references``), e.g. the
    ``references/`` folder an executed export wrote.
    """
    import nbformat

    source_dir = Path(source_dir or repo_root() / "notebooks")
    grade = Grade(student=_student_of(path, root), path=str(Path(path).relative_to(root)))
    try:
        nb = nbformat.read(path, as_version=4)
        export = nb.metadata.get("ddfilter_lite", {}).get("export", {})
        grade.notebook = Path(export.get("source", "")).stem or "?"
        grade.parameters = dict(export.get("parameters") or {})
    except Exception as exc:  # not JSON, not a notebook
        nb, grade.status = None, f"not a valid notebook ({type(exc).__name__}: {str(exc)[:120]})"
        grade.notebook = _guess_stem(path, [p.stem for p in source_dir.glob("*.ipynb")]) or "?"
    if grade.notebook == "?" or not (source_dir / f"{grade.notebook}.ipynb").exists():
        grade.status = grade.status if nb is None else "not a notebook of the teacher's export"
        return grade
    try:
        refs, specs = reference_answers(grade.notebook, grade.parameters, source_dir=source_dir,
                                        cache=Path(references) if references else Path(out) / "references")
    except RuntimeError as exc:  # the teacher's side failed: say so, grade the others
        grade.status = f"no reference: {exc}"[:300]
        return grade
    grade.points = dict.fromkeys(specs, 0.0)
    grade.details = dict.fromkeys(specs, "not graded")
    if nb is None:
        return grade
    prepared, found = answers.prepare(nb)
    keep = Path(out) / "executed" / grade.path
    keep.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    values, errors = answers.execute_captured(prepared, keep.parent, timeout=timeout, keep=keep)
    grade.status = answers.error_text(errors) or f"ok ({time.perf_counter() - start:.0f} s)"
    for label, names in specs.items():
        got = values.get(label)
        if got is None:
            grade.details[label] = "answer cell missing" if label not in found else "answer cell not reached"
            continue
        right = [n for n, spec in names.items()
                 if answers.is_right(got.get(n), refs[label][n], float(spec.get("tol", 0.0)))]
        wrong = [n if not isinstance(got.get(n), dict) else f"{n} ({got[n].get('missing', 'not a value')})"
                 for n in names if n not in right]
        grade.points[label] = round(len(right) / len(names), 2)
        grade.details[label] = "right" if not wrong else "wrong: " + ", ".join(wrong)
    return grade


def grade_submissions(submissions, out, *, timeout=600, source_dir=None, references=None, log=print, jobs=1):
    """Grade every ``*.ipynb`` under ``submissions``; write the CSV and the summary into ``out``.

    ``references``: folder of the teacher's answers to use and extend (default
    ``out/references``); ``./run export --execute`` writes them into ``EXPORT/references``.
    ``jobs``: how many notebooks are graded at once (each in its own kernel); a missing
    reference is computed once however many grades need it (:func:`reference_answers`).
    ``log`` gets one line per notebook as it is graded.

    Returns
    -------
    list of Grade
        In the order of the submissions' paths (sorted), whatever ``jobs``.
    """
    jobs = check_jobs(jobs)
    submissions, out = Path(submissions), Path(out)
    if not submissions.is_dir():
        raise ValueError(f"submissions={str(submissions)!r} is not a folder of student notebooks")
    paths = sorted(p for p in submissions.rglob("*.ipynb") if ".ipynb_checkpoints" not in p.parts)
    out.mkdir(parents=True, exist_ok=True)
    tasks = {i: partial(grade_notebook, path, submissions, out=out, timeout=timeout, source_dir=source_dir,
                        references=references) for i, path in enumerate(paths)}
    grades = [None] * len(paths)
    for done, (i, grade) in enumerate(run_concurrently(tasks, jobs), 1):
        grades[i] = grade
        log(f"[{done}/{len(paths)}] {grade.path}: {grade.total}/{len(grade.points)} points, {grade.status}")
    write_report(grades, out)
    return grades


def write_report(grades, out):
    """Write ``out/grades.csv`` and ``out/summary.md``."""
    out = Path(out)
    with open(out / "grades.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["student", "file", "notebook", "seed", "exercise", "points", "max_points", "detail", "status"])
        for g in grades:
            seed = g.parameters.get("seed", "default")
            for label in g.points or {"-": 0}:
                w.writerow([g.student, g.path, g.notebook, seed, label, g.points.get(label, 0), 1 if g.points else 0,
                            g.details.get(label, ""), g.status])
    lines = ["# Grades", "", "| student | notebook | seed | points | status |", "| --- | --- | --- | --- | --- |"]
    for g in grades:
        lines.append(f"| {g.student} | {g.notebook} | {g.parameters.get('seed', 'default')} | "
                     f"{g.total} / {len(g.points)} | {g.status.replace('|', '/')} |")
    for g in grades:
        lines += ["", f"## {g.student}: {g.path}", ""]
        lines += [f"- {label}: {g.points[label]} ({g.details[label]})" for label in g.points] or [f"- {g.status}"]
    (out / "summary.md").write_text("\n".join(lines) + "\n")


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m booktools.grading", description=__doc__.splitlines()[0])
    parser.add_argument("submissions", type=Path, help="folder of submitted student notebooks")
    parser.add_argument("--out", type=Path, default=Path("_build/grades"), help="output folder (default _build/grades)")
    parser.add_argument("--timeout", type=float, default=600, help="seconds any one cell may run (default 600)")
    parser.add_argument("--references", type=Path, default=None,
                        help="folder of the teacher's answers, e.g. the references/ of an executed export "
                             "(default OUT/references; computed where missing)")
    parser.add_argument("--jobs", type=jobs_argument, default=1, metavar="N",
                        help="grade up to N notebooks at once, each in its own kernel (default 1)")
    args = parser.parse_args(argv)
    try:
        grades = grade_submissions(args.submissions, args.out, timeout=args.timeout, references=args.references,
                                   jobs=args.jobs)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"graded {len(grades)} notebooks: {args.out}/grades.csv, {args.out}/summary.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
