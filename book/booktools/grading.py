"""The grading command: a folder of submitted student notebooks, graded against the teacher's answers.

For each submitted notebook (``SUBMISSIONS/dan/ch06_direct.ipynb``, or
``SUBMISSIONS/dan_ch06_direct.ipynb`` in a flat folder: :func:`booktools.roster.submission_owner`),
:func:`grade_submissions`

1. finds the student and the chapter from the file's place and name, and the parameters: with
   a roster (``--roster``), the student's seed and the class's parameters from the roster,
   whatever the notebook's metadata claims (a mismatch is reported); without one, the
   parameters the export wrote into the notebook's metadata (reported as unverified);
2. takes the teacher's answers for those parameters: the teacher's notebook of that chapter,
   exported again and executed with its answers captured (:mod:`booktools.answers`), outside
   any sandbox, once per chapter and parameter set, and kept in ``OUT/references`` (or the
   ``references/`` of an executed export, ``--references``) with a keyed digest
   (:mod:`booktools.signing`): a stored file that fails it is recomputed, and the event is
   reported;
3. executes the submission in a sandbox (:mod:`booktools.sandbox`: bubblewrap where it works,
   else a reported weaker mode) that sees its own copy of the notebook and none of the
   grader's files, with every cell limited to ``timeout`` seconds (then interrupted, then
   killed with every process it started), its self-check cells removed and a capture cell
   closing each answer's section; the answers come back only as the outputs of those cells,
   read as data;
4. gives each exercise the weighted share of its answers that match the reference within
   their tolerance (:func:`booktools.answers.is_right`), an answer computed rightly from
   the student's own wrong upstream answer included where the exercise defines that
   dependency (:mod:`booktools.carry`).

Neither run the grader makes (the teacher's of step 2, the student's of step 3) draws its figures
(:data:`RUN_ENV`): the figures are made, but not drawn, linted or saved, since a grade reads
answers; a figure's pixels are the book build's check. So a figure that would fail the figure
lint costs a submission nothing.

A notebook that is not valid JSON is graded invalid without any reference being computed; a
cell that raises or hangs costs its exercises only. Submissions of a chapter whose own code is
identical or nearly so are flagged (:func:`flag_similar`); lines that are the book's published
solution do not count as own code, so students who ran it are not flagged as copies of each other
(their grade notes how many such lines they submitted). It writes ``OUT/grades.csv`` (one row
per student, notebook and exercise), ``OUT/lms.csv`` (one row per student: roster id, total,
per-exercise points), ``OUT/feedback/<student>.md``, ``OUT/summary.md`` and the executed
submissions in ``OUT/executed/``.

Why not nbgrader or otter-grader: both install beside the pinned stack, and nbgrader's SQLite
gradebook works offline, but each wants its own assignment format (nbgrader's solution markers
and checksummed test cells in a course folder, otter's ``# BEGIN QUESTION`` cells and, by
default, Docker) in place of the book's sphinx-exercise directives and export, and neither
computes a reference per student's seed outside the student's kernel.

``--jobs N`` grades up to N notebooks at once, each in its own sandbox; a reference several of
them need is computed once.

Usage (``./run grade`` sets up the environment first and resolves paths from where you stand)::

    python -m booktools.grading SUBMISSIONS --roster class/roster.json --references class/references --out grades
"""

from __future__ import annotations

import argparse
import csv
import difflib
import json
import re
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

from booktools import answers, carry
from booktools.execution import (
    caller_path,
    check_jobs,
    declared_parameters,
    jobs_argument,
    lines_as_they_come,
    repo_root,
    run_concurrently,
)
from booktools.figures import ENV_FIGURES_UNDRAWN
from booktools.roster import read_roster, submission_owner
from booktools.sandbox import detect_mode
from booktools.teaching import export_notebooks, split_notebook

__all__ = ["Grade", "SIMILARITY", "PUBLISHED_NOTE", "RUN_ENV", "reference_answers", "grade_notebook", "flag_similar", "grade_submissions",
           "write_report", "write_lms", "write_feedback", "main"]

SIMILARITY = 0.95
"""Ratio (difflib) of two submissions' own code above which they are flagged as near-identical."""

PUBLISHED_NOTE = "the book's published solution:"
"""How a grade's note starts that counts the student's lines copied from the book's folded solutions (teachers only)."""
RUN_ENV = {ENV_FIGURES_UNDRAWN: "1"}
"""Added to the environment of the grader's kernels (the teacher's reference runs, the sandboxed submissions):
their figures are made but not drawn, linted or saved, since a grade reads answers, not pictures."""

_MIN_OWN_CODE = 40   # characters of a submission's own code below which it is too short to compare


@dataclass
class Grade:
    """The grade of one submitted notebook."""

    student: str
    path: str
    notebook: str = "?"
    parameters: dict = field(default_factory=dict)
    points: dict = field(default_factory=dict)    # label -> points (0..1, the weighted share of right answers)
    details: dict = field(default_factory=dict)   # label -> what was right or wrong
    answers: dict = field(default_factory=dict)   # label -> name -> {"verdict", "got", "expected", "convention"}
    notes: list = field(default_factory=list)     # roster mismatches, recomputed references, similar submissions
    status: str = "ok"
    own_code: str = ""

    @property
    def total(self):
        return round(sum(self.points.values()), 2)


_REFERENCE_LOCKS = {}   # reference file -> the lock of whoever computes it
_REFERENCE_LOCKS_GUARD = threading.Lock()


def _reference_lock(path):
    with _REFERENCE_LOCKS_GUARD:
        return _REFERENCE_LOCKS.setdefault(str(Path(path).resolve()), threading.Lock())


def reference_answers(stem, parameters, *, cache=None, source_dir=None, timeout=answers.REFERENCE_TIMEOUT,
                      events=None):
    """The teacher's answers ``{label: {name: value}}`` and specs of notebook ``stem`` for ``parameters``.

    With a ``cache`` folder, each chapter and parameter set is computed once: a grade that
    needs a reference another thread of this process is computing waits for it and reads the
    stored file (``./run grade --jobs N``). A stored file that fails its keyed digest
    (:class:`booktools.answers.ReferenceIntegrityError`), or was computed from another version of
    the chapter or the code (:class:`booktools.answers.StaleReferenceError`, by
    :func:`booktools.answers.source_digest`), is computed again and replaced; the event is
    appended to the list ``events``.

    Raises
    ------
    RuntimeError
        The teacher's notebook could not compute an answer (the grading would be meaningless).
    """
    if cache is None:
        return _compute_reference(stem, parameters, source_dir, timeout)
    source = answers.source_digest(Path(source_dir or repo_root() / "notebooks") / f"{stem}.ipynb")
    with _reference_lock(answers.reference_path(cache, stem, parameters)):
        try:
            stored = answers.load_reference(cache, stem, parameters, source=source)
        except (answers.ReferenceIntegrityError, answers.StaleReferenceError) as exc:
            stored = None
            if events is not None:
                events.append(f"{exc}: recomputed")
        if stored is not None:
            return stored
        values, specs = _compute_reference(stem, parameters, source_dir, timeout)
        answers.store_reference(cache, stem, parameters, values, specs, source=source)
        return values, specs


def _compute_reference(stem, parameters, source_dir, timeout):
    """Export the teacher's ``stem`` for ``parameters`` and run it with its answers captured."""
    import nbformat

    with tempfile.TemporaryDirectory(prefix="ddfilter-reference-") as tmp:
        report = export_notebooks(tmp, [stem], source_dir=source_dir, parameters=parameters)
        path = report.teacher[0]
        prepared, specs = answers.prepare(nbformat.read(path, as_version=4))
        values, errors = answers.execute_captured(prepared, path.parent, timeout=timeout, env=RUN_ENV)
    missing = [label for label in specs if label not in values]
    if missing or errors:
        raise RuntimeError(f"the teacher's {stem} with {parameters} did not compute {missing or 'every answer'}: {errors}")
    return values, specs


_LABELS = {}


def _exercise_labels(source_dir, stem):
    """The exercise labels of chapter ``stem`` with named answers (read from the source; nothing is run)."""
    import nbformat

    key = (str(source_dir), stem)
    if key not in _LABELS:
        nb = nbformat.read(Path(source_dir) / f"{stem}.ipynb", as_version=4)
        _, teacher, labels, _ = split_notebook(nb, stem)
        tagged = {answers.answer_label(c) for c in teacher.cells}
        _LABELS[key] = [label for label in labels if label in tagged]
    return _LABELS[key]


def _normal_code(source):
    lines = [re.sub(r"#.*$", "", line).rstrip() for line in source.splitlines()]
    return "\n".join(" ".join(line.split()) for line in lines if line.strip())


def _own_code(nb, stem, source_dir):
    """The code a student wrote into notebook ``nb``, and how many of its lines the book publishes.

    Returns ``(own, published, lines)``: ``own`` is the code of the cells the export did not write, without
    the lines that appear in the chapter's published solutions (the folded ``{solution-start}`` blocks every
    reader of the book can open), so two students who both ran the book's solution are not taken for copies
    of each other; ``published`` counts the lines dropped for that reason, of ``lines`` own lines in all.
    """
    import nbformat

    student, _, _, removed = split_notebook(nbformat.read(Path(source_dir) / f"{stem}.ipynb", as_version=4), stem)
    given = {_normal_code(c.source) for c in student.cells if c.cell_type == "code"}
    published = {line for text in removed for line in _normal_code(text).splitlines()}
    own, dropped, lines = [], 0, 0
    for cell in nb.cells:
        if cell.get("cell_type") != "code" or answers.SELF_CHECK_TAG in cell.get("metadata", {}).get("tags", []):
            continue
        if "injected-parameters" in cell.get("metadata", {}).get("tags", []):
            continue
        code = _normal_code(cell.get("source", ""))
        code = [line for line in code.splitlines()
                if not re.fullmatch(r"\w+ = None", line) and not line.startswith("# Exercise")]
        if not code or "\n".join(code) in given:
            continue
        lines += len(code)
        kept = [line for line in code if line not in published]
        dropped += len(code) - len(kept)
        own.extend(kept)
    return "\n".join(own), dropped, lines


def _parameters(grade, claimed, roster, stem, source_dir):
    """The parameters to grade with: the roster's for this student (mismatches noted), else the claimed ones."""
    if roster is None:
        if claimed:
            grade.notes.append("no roster: the parameters are the notebook's own claim (unverified)")
        return dict(claimed)
    student = roster.by_id().get(grade.student)
    if student is None:
        grade.status = f"student {grade.student!r} is not on the roster"
        return None
    if roster.notebooks is not None and stem not in roster.notebooks:
        grade.status = f"{stem} was not assigned to this class (assigned: {', '.join(roster.notebooks)})"
        return None
    if roster.parameters is None:   # a roster of its own (CSV): the class's other parameters are the notebook's
        params = {k: v for k, v in claimed.items() if k != "seed"}
    else:
        params = dict(roster.parameters)
    params["seed"] = student.seed
    params = declared_parameters(Path(source_dir) / f"{stem}.ipynb", params)   # as the export gave them
    if claimed.get("seed") != student.seed:
        grade.notes.append(f"seed mismatch: the notebook claims seed {claimed.get('seed', 'none')}, the roster gives "
                           f"{grade.student} seed {student.seed}; graded against the roster's")
    for k, v in claimed.items():
        if k != "seed" and k in params and params[k] != v:
            grade.notes.append(f"parameter mismatch: the notebook claims {k} = {v!r}, the class has {params[k]!r}; "
                               f"graded with the class's")
    return params


def grade_notebook(path, root, *, out, timeout=600, source_dir=None, references=None, roster=None, sandbox=None,
                   total_timeout=None, events=None):
    """Grade one submitted notebook; never raises for a bad submission (see :class:`Grade`).

    ``references``: folder of the teacher's answers (default ``out/references``), e.g. the
    ``references/`` folder an executed export wrote. ``roster``: a :class:`booktools.roster.Roster`
    (the student's seed comes from it). ``sandbox``: the sandbox mode (default: the strongest
    that works, :func:`booktools.sandbox.detect_mode`). ``events``: a list that receives the
    reference files found tampered with.
    """
    import nbformat

    source_dir = Path(source_dir or repo_root() / "notebooks")
    stems = [p.stem for p in source_dir.glob("*.ipynb")]
    student, named = submission_owner(path, root, stems)
    grade = Grade(student=student, path=str(Path(path).relative_to(root)))
    try:
        nb = nbformat.read(path, as_version=4)
        export = nb.metadata.get("ddfilter_lite", {}).get("export", {})
        claimed_stem = Path(str(export.get("source", ""))).stem or None
        claimed = dict(export.get("parameters") or {})
    except Exception as exc:  # not JSON, not a notebook: graded invalid, no reference is computed
        grade.notebook = named or "?"
        grade.status = f"invalid: not a valid notebook ({type(exc).__name__}: {str(exc)[:120]})"
        if named is not None:
            labels = _exercise_labels(source_dir, named)
            grade.points = dict.fromkeys(labels, 0.0)
            grade.details = dict.fromkeys(labels, "not graded (invalid file)")
        return grade
    grade.notebook = named or claimed_stem or "?"
    if named and claimed_stem and claimed_stem != named:
        grade.notes.append(f"chapter mismatch: the file is named {named}, its metadata says {claimed_stem}; "
                           f"graded as {named}")
    if grade.notebook == "?" or not (source_dir / f"{grade.notebook}.ipynb").exists():
        grade.status = "invalid: not a notebook of the teacher's export"
        return grade
    grade.parameters = _parameters(grade, claimed, roster, grade.notebook, source_dir)
    if grade.parameters is None:
        grade.parameters = {}
        return grade
    try:
        refs, specs = reference_answers(grade.notebook, grade.parameters, source_dir=source_dir, events=events,
                                        cache=Path(references) if references else Path(out) / "references")
    except RuntimeError as exc:  # the teacher's side failed: say so, grade the others
        grade.status = f"no reference: {exc}"[:300]
        return grade
    grade.points = dict.fromkeys(specs, 0.0)
    grade.details = dict.fromkeys(specs, "not graded")
    grade.own_code, published, lines = _own_code(nb, grade.notebook, source_dir)
    if published:
        grade.notes.append(f"{PUBLISHED_NOTE} {published} of {lines} lines of own code (not compared for copies)")
    prepared, found = answers.prepare(nb, reference_specs=specs)
    keep = Path(out) / "executed" / grade.path
    keep.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    values, errors = answers.execute_captured(prepared, keep.parent, timeout=timeout, keep=keep, env=RUN_ENV,
                                              sandbox=sandbox or detect_mode()[0], total_timeout=total_timeout)
    grade.status = answers.error_text(errors) or f"ok ({time.perf_counter() - start:.0f} s)"
    for label, names in specs.items():
        got = values.get(label)
        if got is None:
            grade.details[label] = "answer cell missing" if label not in found else "answer cell not reached"
            continue
        _score(grade, label, names, got, refs[label])
    return grade


def _score(grade, label, names, got, refs):
    """Points and verdicts of exercise ``label``: weighted right answers, carry-forward included."""
    verdicts, earned, total = {}, 0.0, 0.0
    for name, spec in names.items():
        weight = float(spec.get("weight", 1.0))
        total += weight
        value = got.get(name)
        tol, rtol = float(spec.get("tol", 0.0)), float(spec.get("rtol", 0.0))
        if answers.is_right(value, refs[name], tol, rtol):
            verdict = "right"
        elif isinstance(value, dict) and "missing" in value:
            verdict = f"wrong ({value['missing']})"
        else:
            verdict = "wrong"
            upstream_wrong = any(not answers.is_right(got.get(g), refs.get(g), float(names.get(g, {}).get("tol", 0)),
                                                      float(names.get(g, {}).get("rtol", 0)))
                                 for g in (spec.get("carry") or {}).get("given", []))
            if upstream_wrong:
                carried = carry.carried_reference(spec, grade.parameters, got)
                if carried is not None and answers.is_right(value, answers.encode(carried), tol, rtol):
                    verdict = "right (carried forward from your own " + ", ".join(spec["carry"]["given"]) + ")"
        if verdict.startswith("right"):
            earned += weight
        verdicts[name] = {"verdict": verdict, "got": value, "expected": refs[name], "weight": weight,
                          "convention": spec.get("convention", "")}
    grade.answers[label] = verdicts
    grade.points[label] = round(earned / total, 2) if total else 0.0
    wrong = [n if v["verdict"] == "wrong" else f"{n} {v['verdict'][len('wrong '):]}"
             for n, v in verdicts.items() if not v["verdict"].startswith("right")]
    carried = [n for n, v in verdicts.items() if "carried" in v["verdict"]]
    grade.details[label] = ("right" if not wrong else "wrong: " + ", ".join(wrong)) + (
        f" (carried forward: {', '.join(carried)})" if carried else "")


def flag_similar(grades, threshold=SIMILARITY):
    """Note, in each grade concerned, the other submissions of its chapter whose own code is (nearly) the same.

    The own code (:func:`_own_code`: the code cells the export did not write, comments and
    spacing dropped) of every two submissions of one chapter is compared line by line with
    difflib; a ratio of at least ``threshold`` (the share of lines in common) flags both. Returns the flagged pairs ``(path, path, ratio)``.
    """
    pairs = []
    by_chapter = {}
    for g in grades:
        if len(g.own_code) >= _MIN_OWN_CODE:
            by_chapter.setdefault(g.notebook, []).append(g)
    for group in by_chapter.values():
        for i, a in enumerate(group):
            for b in group[i + 1:]:
                if a.student == b.student:
                    continue
                # line by line (the lines normalized): a class's pairs in well under a second, where a
                # character-level comparison takes seconds a pair
                matcher = difflib.SequenceMatcher(None, a.own_code.splitlines(), b.own_code.splitlines(),
                                                  autojunk=False)
                if matcher.real_quick_ratio() < threshold or matcher.quick_ratio() < threshold:
                    continue
                ratio = matcher.ratio()
                if ratio >= threshold:
                    pairs.append((a.path, b.path, round(ratio, 3)))
                    a.notes.append(f"similar to {b.path} (own code {100 * ratio:.0f} % the same)")
                    b.notes.append(f"similar to {a.path} (own code {100 * ratio:.0f} % the same)")
    return pairs


def grade_submissions(submissions, out, *, timeout=600, source_dir=None, references=None, log=print, jobs=1,
                      roster=None, sandbox=None, total_timeout=None, reveal=False):
    """Grade every ``*.ipynb`` under ``submissions``; write the CSVs, the feedback and the summary into ``out``.

    ``references``: folder of the teacher's answers to use and extend (default
    ``out/references``); ``./run export --execute`` writes them into ``EXPORT/references``.
    ``roster``: a roster file (CSV, or the ``roster.json`` of ``./run export --roster``) or a
    :class:`booktools.roster.Roster`. ``sandbox``: ``"bwrap"``, ``"process"`` or None (the
    strongest that works). ``jobs``: how many notebooks are graded at once (each in its own
    sandbox); a missing reference is computed once however many grades need it
    (:func:`reference_answers`). ``reveal``: the feedback files show the expected values
    (after the deadline). ``log`` gets one line per notebook as it is graded.

    Returns
    -------
    list of Grade
        In the order of the submissions' paths (sorted), whatever ``jobs``.
    """
    jobs = check_jobs(jobs)
    submissions, out = Path(submissions), Path(out)
    if not submissions.is_dir():
        raise ValueError(f"submissions={str(submissions)!r} is not a folder of student notebooks")
    if roster is not None and not hasattr(roster, "students"):
        roster = read_roster(roster)
    mode, why = detect_mode(sandbox)
    from booktools.sandbox import Sandbox

    described = Sandbox(mode=mode, root=out).describe()
    log(f"sandbox: {described} ({why})")
    paths = sorted(p for p in submissions.rglob("*.ipynb") if ".ipynb_checkpoints" not in p.parts)
    out.mkdir(parents=True, exist_ok=True)
    events = []
    tasks = {i: partial(grade_notebook, path, submissions, out=out, timeout=timeout, source_dir=source_dir,
                        references=references, roster=roster, sandbox=mode, total_timeout=total_timeout,
                        events=events) for i, path in enumerate(paths)}
    grades = [None] * len(paths)
    for done, (i, grade) in enumerate(run_concurrently(tasks, jobs), 1):
        grades[i] = grade
        log(f"[{done}/{len(paths)}] {grade.path}: {grade.total}/{len(grade.points)} points, {grade.status}")
    flag_similar(grades)
    for event in events:
        log(f"reference integrity: {event}")
    write_report(grades, out, sandbox=described, events=events)
    write_lms(grades, out, roster)
    write_feedback(grades, out, roster, reveal=reveal)
    return grades


def write_report(grades, out, *, sandbox="", events=()):
    """Write ``out/grades.csv`` and ``out/summary.md``."""
    out = Path(out)
    with open(out / "grades.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["student", "file", "notebook", "seed", "exercise", "points", "max_points", "detail", "status",
                    "notes"])
        for g in grades:
            seed = g.parameters.get("seed", "default")
            for label in g.points or {"-": 0}:
                w.writerow([g.student, g.path, g.notebook, seed, label, g.points.get(label, 0), 1 if g.points else 0,
                            g.details.get(label, ""), g.status, "; ".join(g.notes)])
    lines = ["# Grades", "", f"Sandbox: {sandbox}", ""]
    if events:
        lines += ["Reference files that failed their keyed digest (recomputed):", ""] + [f"- {e}" for e in events] + [""]
    lines += ["| student | notebook | seed | points | status | notes |", "| --- | --- | --- | --- | --- | --- |"]
    for g in grades:
        lines.append(f"| {g.student} | {g.notebook} | {g.parameters.get('seed', 'default')} | "
                     f"{g.total} / {len(g.points)} | {g.status.replace('|', '/')} | "
                     f"{'; '.join(g.notes).replace('|', '/')} |")
    for g in grades:
        lines += ["", f"## {g.student}: {g.path}", ""]
        lines += [f"- {label}: {g.points[label]} ({g.details[label]})" for label in g.points] or [f"- {g.status}"]
    (out / "summary.md").write_text("\n".join(lines) + "\n")


def _columns(grades):
    cols = []
    for g in grades:
        for label in g.points:
            if (g.notebook, label) not in cols:
                cols.append((g.notebook, label))
    return sorted(cols, key=lambda c: (c[0], [int(x) if x.isdigit() else x for x in re.split(r"(\d+)", c[1])]))


def write_lms(grades, out, roster=None):
    """Write ``out/lms.csv``: one row per student (every roster student, submitted or not), ready to import.

    Columns: ``id``, ``name``, ``email``, ``total``, ``max_total``, then one column of points
    per notebook and exercise (``ch06_direct ex-6-1``), then ``notes``. A student with two
    files of one chapter is given the better (and the note says so).
    """
    cols = _columns(grades)
    people = [(s.id, s.name, s.email) for s in roster.students] if roster is not None else [
        (sid, "", "") for sid in dict.fromkeys(g.student for g in grades)]
    with open(Path(out) / "lms.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["id", "name", "email", "total", "max_total", *[f"{stem} {label}" for stem, label in cols], "notes"])
        for sid, name, email in people:
            mine = [g for g in grades if g.student == sid]
            best = {}
            notes = []
            for g in mine:
                if g.notebook in best and best[g.notebook].total >= g.total:
                    notes.append(f"{g.path} graded lower than another file of {g.notebook}")
                    continue
                best[g.notebook] = g
            points = {(stem, label): g.points.get(label, 0.0) for stem, g in best.items() for label in g.points}
            notes += [n for g in best.values() for n in g.notes] + [g.status for g in best.values()
                                                                    if not g.status.startswith("ok")]
            if not mine:
                notes.append("no submission")
            max_total = len([c for c in cols if c[0] in best]) if roster is None else len(cols)
            w.writerow([sid, name, email, round(sum(points.values()), 2), max_total,
                        *[points.get(c, 0.0) for c in cols], "; ".join(notes)])


def _shown(value):
    text = json.dumps(value)
    return text if len(text) <= 120 else text[:117] + "..."


def write_feedback(grades, out, roster=None, *, reveal=False):
    """Write ``out/feedback/<student>.md``: per notebook and exercise, what was right and what was wrong.

    The expected values appear only with ``reveal`` (after the deadline); the student's own
    values and each answer's convention always do.
    """
    folder = Path(out) / "feedback"
    folder.mkdir(parents=True, exist_ok=True)
    names = {s.id: s.name for s in roster.students} if roster is not None else {}
    for sid in dict.fromkeys(g.student for g in grades):
        lines = [f"# Feedback for {names.get(sid) or sid} ({sid})", ""]
        for g in (g for g in grades if g.student == sid):
            lines += [f"## {g.notebook} ({g.path}): {g.total} of {len(g.points)} points", "",
                      f"Run: {g.status}", ""]
            lines += [f"Note: {n}" for n in g.notes if not n.startswith(("similar to", PUBLISHED_NOTE))] + [""] if g.notes else []
            for label in g.points:
                lines.append(f"### Exercise {answers.exercise_number(label)}: {g.points[label]} of 1")
                lines.append("")
                for name, v in g.answers.get(label, {}).items():
                    line = f"- `{name}`: {v['verdict']}; your value {_shown(v['got'])}"
                    if reveal:
                        line += f"; expected {_shown(v['expected'])}"
                    if v["convention"]:
                        line += f" ({v['convention']})"
                    lines.append(line)
                if label not in g.answers:
                    lines.append(f"- {g.details.get(label, '')}")
                lines.append("")
        (folder / f"{sid}.md").write_text("\n".join(lines) + "\n")


def main(argv=None):
    lines_as_they_come()
    parser = argparse.ArgumentParser(prog="python -m booktools.grading", description=__doc__.splitlines()[0])
    parser.add_argument("submissions", type=Path, help="folder of submitted student notebooks")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default _build/grades of the checkout)")
    parser.add_argument("--timeout", type=float, default=600, help="seconds any one cell may run (default 600)")
    parser.add_argument("--total-timeout", type=float, default=None,
                        help="seconds a whole notebook may run before its kernel is killed (default: no limit)")
    parser.add_argument("--references", type=Path, default=None,
                        help="folder of the teacher's answers, e.g. the references/ of an executed export "
                             "(default OUT/references; computed where missing)")
    parser.add_argument("--roster", type=Path, default=None,
                        help="the class roster (CSV id,name[,email][,seed], or the roster.json of ./run export --roster)")
    parser.add_argument("--sandbox", choices=["bwrap", "process"], default=None,
                        help="isolation of the submitted notebooks (default: bwrap where it works, else process)")
    parser.add_argument("--reveal", action="store_true", help="the feedback files show the expected values")
    parser.add_argument("--notebooks", type=Path, default=None, metavar="DIR",
                        help="folder of the chapter notebooks the export used (default: the checkout's notebooks/)")
    parser.add_argument("--jobs", type=jobs_argument, default=1, metavar="N",
                        help="grade up to N notebooks at once, each in its own sandbox (default 1)")
    args = parser.parse_args(argv)
    out = caller_path(args.out) if args.out else repo_root() / "_build" / "grades"
    try:
        grades = grade_submissions(caller_path(args.submissions), out, timeout=args.timeout,
                                   references=caller_path(args.references), jobs=args.jobs,
                                   roster=caller_path(args.roster), sandbox=args.sandbox,
                                   total_timeout=args.total_timeout, reveal=args.reveal,
                                   source_dir=caller_path(args.notebooks))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"graded {len(grades)} notebooks: {out}/grades.csv, {out}/lms.csv, {out}/feedback/, {out}/summary.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
