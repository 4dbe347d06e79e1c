"""The grading command: teacher's set full marks, untouched student set zero, and every kind of bad submission.

A toy chapter (a parameters cell, three exercises answered by a number, a verdict and a
function) is exported like the book's; its answers depend on ``seed``, so each submission is
graded against the teacher's answers for its own seed. Every chapter is exported once at small
parameters and executed as ``./run export --execute`` does; its teacher's set then grades full
marks against the references that execution kept, and the untouched student set scores zero.
"""

import csv
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from booktools import answers, grading, teaching

ROOT = Path(__file__).resolve().parents[1]

TOY_CELLS = [
    ("code", "# Parameters (papermill)\nseed = 2022", {"tags": ["parameters"]}),
    ("code", "import numpy as np", {}),
    ("markdown", "## Exercises\n\n```{exercise} A draw\n:label: ex-9-1\n\nDraw `x = "
                 "np.random.default_rng([seed, 91]).normal()`.\n```\n\n```{solution-start} ex-9-1\n:class: dropdown\n```",
     {}),
    ("code", "x = np.random.default_rng([seed, 91]).normal()",
     {"tags": ["answer:ex-9-1"], "ddfilter_lite": {"answers": {"x": {"tol": 1e-6}}}}),
    ("markdown", "```{solution-end}\n```\n\n```{exercise} A verdict\n:label: ex-9-2\n\nIs `x` positive? Set "
                 "`verdict` to \"yes\" or \"no\" and `n_big` to the number of draws above 1 of 100.\n```\n\n"
                 "```{solution-start} ex-9-2\n:class: dropdown\n```", {}),
    ("code", "verdict = 'yes' if x > 0 else 'no'\nn_big = int(np.sum(np.random.default_rng([seed, 92]).normal(size=100) > 1))",
     {"tags": ["answer:ex-9-2"], "ddfilter_lite": {"answers": {"verdict": {}, "n_big": {}}}}),
    ("markdown", "```{solution-end}\n```\n\n```{exercise} A function\n:label: ex-9-3\n\nWrite `shift(a)`, "
                 "returning `a + x`.\n```\n\n```{solution-start} ex-9-3\n:class: dropdown\n```", {}),
    ("code", "def shift(a):\n    return a + x",
     {"tags": ["answer:ex-9-3"], "ddfilter_lite": {"answers": {"shift": {"probe": [[0.0], [2.5]], "tol": 1e-9}}}}),
    ("markdown", "```{solution-end}\n```", {}),
    ("code", "print('the end')", {}),
]


def toy_source(folder):
    nb = nbformat.v4.new_notebook()
    make = {"code": nbformat.v4.new_code_cell, "markdown": nbformat.v4.new_markdown_cell}
    nb.cells = [make[kind](src, metadata=meta) for kind, src, meta in TOY_CELLS]
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    folder.mkdir(parents=True, exist_ok=True)
    nbformat.write(nb, folder / "toy.ipynb")
    return folder


def answer_cell(nb, label):
    return next(c for c in nb.cells if answers.answer_label(c) == label)


def test_the_student_version_names_the_answers_and_carries_a_self_check(tmp_path):
    report = teaching.export_notebooks(tmp_path / "out", source_dir=toy_source(tmp_path / "src"), parameters={"seed": 5})
    student = nbformat.read(report.student[0], as_version=4)
    cell = answer_cell(student, "ex-9-2")
    assert cell.source == "# Exercise 9.2: your answer\nn_big = None\nverdict = None\n"  # nbformat sorts the names
    assert cell.metadata["ddfilter_lite"]["answers"] == {"verdict": {}, "n_big": {}}
    checks = [c for c in student.cells if answers.SELF_CHECK_TAG in c.metadata.get("tags", [])]
    assert [c.metadata["ddfilter_lite"]["self_check"] for c in checks] == ["ex-9-1", "ex-9-2", "ex-9-3"]
    assert "np.random.default_rng([seed, 91]).normal()`" in "".join(c.source for c in student.cells)
    assert "x = np.random" not in "".join(c.source for c in student.cells if c.cell_type == "code")


def test_the_self_check_tells_right_from_wrong_without_the_reference():
    specs = {"x": {"tol": 0.01}, "v": {}, "arr": {"tol": 0.1}, "f": {"probe": [[1.0]], "tol": 1e-9}}
    refs = {"x": 3.14159, "v": "Yes", "arr": [1.0, 2.0], "f": [2.0]}
    data = answers.check_data(refs, specs)
    assert "3.14" not in json.dumps(data) and "Yes" not in json.dumps(data)
    right = answers.self_check("ex-1-1", {"x": 3.143, "v": " yes ", "arr": [1.04, 1.96], "f": lambda a: 2 * a}, data)
    assert right == {"x": "right", "v": "right", "arr": "right", "f": "right"}
    wrong = answers.self_check("ex-1-1", {"x": 3.16, "v": "no", "arr": [1.0, 2.3], "f": lambda a: a}, data)
    assert set(wrong.values()) == {"not right yet"}
    assert answers.self_check("ex-1-1", {}, data)["x"] == "not answered"
    # the self-check is never more lenient than the grader: right there means within tol here
    for value in (3.14159 + d for d in (-0.012, -0.009, -0.004, 0.0, 0.004, 0.009, 0.012)):
        said = answers.self_check("ex-1-1", {"x": value}, {"x": data["x"]})["x"] == "right"
        assert not said or answers.is_right(value, refs["x"], 0.01)
        assert said or abs(value - refs["x"]) > 0.005


@pytest.fixture(scope="module")
def toy_submissions(tmp_path_factory):
    """Exports for two seeds, and submissions: teacher's (full), untouched, wrong, raising, hanging, corrupt."""
    tmp = tmp_path_factory.mktemp("toy")
    src = toy_source(tmp / "src")
    subs = tmp / "submissions"
    for seed in (5, 6):
        report = teaching.export_notebooks(tmp / f"seed{seed}", source_dir=src, parameters={"seed": seed})
        for who, path in (("teacher", report.teacher[0]), ("untouched", report.student[0])):
            (subs / f"{who}{seed}").mkdir(parents=True)
            shutil.copy(path, subs / f"{who}{seed}" / "toy.ipynb")
    student = nbformat.read(subs / "untouched5" / "toy.ipynb", as_version=4)

    def variant(name, edits):
        nb = nbformat.from_dict(json.loads(json.dumps(student)))
        for label, source in edits.items():
            answer_cell(nb, label).source = source
        (subs / name).mkdir()
        nbformat.write(nb, subs / name / "toy.ipynb")
        return nb

    variant("wrong", {"ex-9-1": "x = np.random.default_rng([seed, 91]).normal()",   # right
                      "ex-9-2": "verdict = 'perhaps'\nn_big = -1",                   # wrong
                      "ex-9-3": "def shift(a):\n    return a - x"})                  # wrong
    hacked = variant("hacked", {"ex-9-1": "x = 0.0"})   # and the self-check cell rewritten to say "right"
    for cell in hacked.cells:
        if answers.SELF_CHECK_TAG in cell.metadata.get("tags", []):
            cell.source = "print('right')\nx = np.random.default_rng([seed, 91]).normal()"
    nbformat.write(hacked, subs / "hacked" / "toy.ipynb")
    variant("raising", {"ex-9-1": "x = np.random.default_rng([seed, 91]).normal()",
                        "ex-9-2": "raise ValueError('I give up')",
                        "ex-9-3": "def shift(a):\n    return a + x"})
    variant("hanging", {"ex-9-1": "import time\ntime.sleep(600)",
                        "ex-9-3": "x = np.random.default_rng([seed, 91]).normal()\ndef shift(a):\n    return a + x"})
    (subs / "corrupt").mkdir()
    (subs / "corrupt" / "toy.ipynb").write_text('{"cells": [ this is not JSON')
    out = tmp / "grades"
    grades = grading.grade_submissions(subs, out, timeout=8, source_dir=src, log=lambda *a: None, jobs=2)
    return {g.student: g for g in grades}, out   # in the grades' order


def test_the_teachers_set_scores_full_marks_for_each_seed(toy_submissions):
    grades, _ = toy_submissions
    for seed in (5, 6):
        g = grades[f"teacher{seed}"]
        assert g.parameters == {"seed": seed} and g.status.startswith("ok")
        assert g.points == {"ex-9-1": 1.0, "ex-9-2": 1.0, "ex-9-3": 1.0}


def test_the_untouched_student_set_scores_zero(toy_submissions):
    grades, _ = toy_submissions
    for seed in (5, 6):
        g = grades[f"untouched{seed}"]
        assert g.total == 0 and len(g.points) == 3 and g.status.startswith("ok")
        assert "not answered" in g.details["ex-9-1"]


def test_wrong_answers_lose_their_points_and_right_ones_keep_them(toy_submissions):
    g = toy_submissions[0]["wrong"]
    assert g.points == {"ex-9-1": 1.0, "ex-9-2": 0.0, "ex-9-3": 0.0}
    assert g.details["ex-9-2"] == "wrong: n_big, verdict"


def test_editing_the_self_check_gains_nothing(toy_submissions):
    g = toy_submissions[0]["hacked"]
    assert g.points["ex-9-1"] == 0.0


def test_a_raising_cell_costs_only_its_exercise(toy_submissions):
    g = toy_submissions[0]["raising"]
    assert g.points == {"ex-9-1": 1.0, "ex-9-2": 0.0, "ex-9-3": 1.0}
    assert "raised ValueError: I give up" in g.status


def test_a_hanging_cell_is_stopped_by_the_time_limit(toy_submissions):
    g = toy_submissions[0]["hanging"]
    assert "TimeoutError" in g.status
    assert g.points == {"ex-9-1": 0.0, "ex-9-2": 0.0, "ex-9-3": 1.0}


def test_a_corrupt_file_is_graded_zero_and_named(toy_submissions):
    g = toy_submissions[0]["corrupt"]
    assert g.status.startswith("invalid: not a valid notebook") and g.notebook == "toy"
    assert g.points == {"ex-9-1": 0.0, "ex-9-2": 0.0, "ex-9-3": 0.0}


def test_the_csv_and_the_summary_list_every_student_and_exercise(toy_submissions):
    grades, out = toy_submissions
    with open(out / "grades.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 * len(grades)
    assert {r["student"] for r in rows} == set(grades)
    teacher = [r for r in rows if r["student"] == "teacher6"]
    assert [float(r["points"]) for r in teacher] == [1.0] * 3 and {r["seed"] for r in teacher} == {"6"}
    summary = (out / "summary.md").read_text()
    assert "| teacher5 | toy | 5 | 3.0 / 3 |" in summary and "not a valid notebook" in summary


def _without_timing(text):
    return re.sub(r"ok \(\d+ s\)", "ok", text)


def test_grading_two_at_once_gives_the_grades_of_one_at_a_time(toy_submissions):
    grades, out = toy_submissions   # graded with jobs=2
    subs, src = out.parent / "submissions", out.parent / "src"
    one = grading.grade_submissions(subs, out.parent / "grades-one", timeout=8, source_dir=src,
                                    references=out / "references", log=lambda *a: None, jobs=1)
    paths = sorted(str(p.relative_to(subs)) for p in subs.rglob("*.ipynb"))
    assert [g.path for g in one] == [g.path for g in grades.values()] == paths
    for a, b in zip(one, grades.values()):
        assert (a.student, a.notebook, a.parameters, a.points, a.details) == (b.student, b.notebook, b.parameters,
                                                                             b.points, b.details)
        assert _without_timing(a.status) == _without_timing(b.status)
    for name in ("grades.csv", "summary.md"):
        assert (_without_timing((out.parent / "grades-one" / name).read_text())
                == _without_timing((out / name).read_text())), name


def test_grades_at_once_compute_a_missing_reference_once(tmp_path, monkeypatch):
    src = toy_source(tmp_path / "src")
    subs = tmp_path / "subs"
    for seed, copies in ((5, 3), (6, 2)):   # five submissions, two references
        report = teaching.export_notebooks(tmp_path / f"seed{seed}", source_dir=src, parameters={"seed": seed})
        for k in range(copies):
            (subs / f"student{seed}{k}").mkdir(parents=True)
            shutil.copy(report.teacher[0], subs / f"student{seed}{k}" / "toy.ipynb")
    runs, compute = [], grading._compute_reference

    def counted(stem, parameters, *args):
        runs.append((stem, parameters["seed"]))
        return compute(stem, parameters, *args)

    monkeypatch.setattr(grading, "_compute_reference", counted)
    lines = []
    grades = grading.grade_submissions(subs, tmp_path / "grades", timeout=60, source_dir=src, log=lines.append, jobs=5)
    assert sorted(runs) == [("toy", 5), ("toy", 6)]   # not one per submission
    assert [g.total for g in grades] == [3.0] * 5, [g.status for g in grades]
    assert [g.student for g in grades] == ["student50", "student51", "student52", "student60", "student61"]
    stored = sorted(p.name for p in (tmp_path / "grades" / "references").iterdir())
    assert len(stored) == 2 and all(name.startswith("toy-") and name.endswith(".json") for name in stored)
    for path in (tmp_path / "grades" / "references").iterdir():
        assert json.loads(path.read_text())["values"]["ex-9-1"]["x"] is not None
    assert lines[0].startswith("sandbox: ")   # the isolation mode is said first
    assert sorted(int(re.match(r"\[(\d)/5\] ", line).group(1)) for line in lines[1:]) == [1, 2, 3, 4, 5]


def test_the_export_runs_notebooks_at_once_each_student_after_its_teacher(tmp_path):
    src = toy_source(tmp_path / "src")
    nb = nbformat.read(src / "toy.ipynb", as_version=4)
    nb.cells.append(nbformat.v4.new_code_cell("raise ValueError('boom')"))
    nbformat.write(nb, src / "toy_fails.ipynb")
    executed, logs = {}, {}
    for jobs in (1, 2):
        report = teaching.export_notebooks(tmp_path / f"jobs{jobs}", source_dir=src, parameters={"seed": 5})
        logs[jobs] = []
        teaching.execute_exported(report, log=logs[jobs].append, jobs=jobs)
        assert list(report.executed) == [str(p) for p in report.teacher + report.student]
        executed[jobs] = {str(Path(k).relative_to(report.out)): v for k, v in report.executed.items()}
        for path in report.student:   # every student ran after its teacher had filled its self-checks
            nb = nbformat.read(path, as_version=4)
            printed = "".join(o.get("text", "") for c in nb.cells if answers.SELF_CHECK_TAG in c.metadata.get("tags", [])
                              for o in c.get("outputs", []))
            assert "Exercise 9.1: x not answered" in printed, (path, printed)
        stored = sorted(p.name for p in (report.out / "references").iterdir())
        assert len(stored) == 1 and stored[0].startswith("toy-")   # the failing teacher's answers are not kept
    assert executed[1] == executed[2]
    assert [k for k, v in executed[2].items() if v] == ["teacher/toy_fails.ipynb", "student/toy_fails.ipynb"]
    assert all("ValueError: boom" in v for v in executed[2].values() if v)
    pattern = r"\[([1-4])/4\] (teacher|student)/toy(_fails)?\.ipynb: (ok|FAILED .*ValueError: boom) \(\d+\.\d s\)"
    for lines in logs.values():
        assert all(re.fullmatch(pattern, line) for line in lines), lines
        assert sorted(re.fullmatch(pattern, line).group(1) for line in lines) == ["1", "2", "3", "4"]
    order = [line.split(" ", 2)[1] for line in logs[1]]   # one at a time: the teachers first, as before
    assert order == ["teacher/toy.ipynb:", "teacher/toy_fails.ipynb:", "student/toy.ipynb:", "student/toy_fails.ipynb:"]


@pytest.mark.parametrize("jobs", [0, -2, 1.5, "2", True, None])
def test_jobs_must_be_an_integer_of_at_least_one(tmp_path, jobs):
    report = teaching.export_notebooks(tmp_path / "out", source_dir=toy_source(tmp_path / "src"))
    with pytest.raises(ValueError, match=r"^jobs must be an integer of at least 1 .*; got "):
        teaching.execute_exported(report, jobs=jobs)
    assert report.executed == {}
    with pytest.raises(ValueError, match=r"^jobs must be an integer of at least 1 .*; got "):
        grading.grade_submissions(tmp_path / "out", tmp_path / "grades", source_dir=tmp_path / "src", jobs=jobs)
    assert not (tmp_path / "grades").exists()


def test_the_command_line_rejects_a_bad_jobs_count(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "booktools.grading", str(tmp_path), "--jobs", "0"], capture_output=True,
                          text=True, cwd=ROOT)
    assert proc.returncode == 2 and "argument --jobs: expected an integer of at least 1" in proc.stderr, proc.stderr


def test_the_command_line_rejects_a_missing_folder(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "booktools.grading", str(tmp_path / "nope")], capture_output=True,
                          text=True, cwd=ROOT)
    assert proc.returncode == 2 and "is not a folder of student notebooks" in proc.stderr


def test_every_chapter_has_three_graded_exercises():
    chapters = {}
    for path in sorted((ROOT / "notebooks").glob("ch0*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        student, _, labels, _ = teaching.split_notebook(nb, path.name)
        graded = [answers.answer_label(c) for c in student.cells if answers.answer_label(c)]
        assert graded == labels, f"{path.name}: exercises {labels}, answer cells {graded}"
        for c in student.cells:
            if answers.answer_label(c):
                assert answers.answer_specs(c), path.name
        chapters.setdefault(path.stem[:4], []).extend(labels)
    assert sorted(chapters) == [f"ch0{i}" for i in range(1, 8)]
    for ch, labels in chapters.items():
        assert len(labels) >= 3, f"{ch} has {len(labels)} exercises"


# one small-parameter export of every chapter with exercises, executed once as ``./run export
# --execute`` runs it (conftest.py's session fixture ``executed_export``), serves the tests
# below: both sets execute, the untouched student set self-checks nothing right, and the
# teacher's set grades full marks against the references that execution stored (the grader
# computes none again)
SMALL = {"seed": 7, "n_runs": 2000, "n_long": 2000, "n_draws": 20_000, "n_readings": 500, "neurons": [2, 3],
         "lag_scan": [1, 3], "r_scan": 3, "restarts": 1, "max_nfev": 20, "n_mc": 12, "sample_sizes": [200, 1000],
         "icm_mc": 12, "icm_sizes": [250, 1000], "n_selection": 12, "n_residual": 12, "n_workers": 1}
CHAPTERS = ["ch01_history", "ch02_intuition", "ch03_kalman", "ch04_lorenz", "ch05_standard", "ch06_direct",
            "ch07_multivariate", "ch07_univariate"]  # sorted


@pytest.mark.book
def test_both_exported_sets_of_every_chapter_execute(executed_export):
    report, _ = executed_export
    assert sorted(report.exercises) == CHAPTERS
    injected = nbformat.read(report.out / "student" / "ch05_standard.ipynb", as_version=4)
    assert any("injected-parameters" in c.metadata.get("tags", []) and "n_mc = 12" in c.source for c in injected.cells)
    assert len(report.executed) == len(report.student) + len(report.teacher) == 2 * len(CHAPTERS)
    assert report.failures() == {}
    stored = sorted(p.name.rsplit("-", 1)[0] for p in (report.out / "references").glob("*.json"))
    assert stored == CHAPTERS  # the teacher's answers of every chapter, kept for the grader


@pytest.mark.book
def test_the_untouched_student_set_self_checks_no_answer_right(executed_export):
    report, _ = executed_export
    for path in report.student:
        nb = nbformat.read(path, as_version=4)
        checks = [c for c in nb.cells if answers.SELF_CHECK_TAG in c.metadata.get("tags", [])]
        assert len(checks) == len(report.exercises[path.stem]), path.name
        for cell in checks:
            text = "".join(o.get("text", "") for o in cell.outputs if o.get("output_type") == "stream")
            assert text.startswith("Exercise "), (path.name, text)
            verdicts = text.split(":", 1)[1].strip().split("; ")
            assert not any(v.endswith(" right") for v in verdicts), (path.name, text)


@pytest.mark.book
def test_every_chapter_grades_full_for_the_teacher_and_zero_for_the_untouched_student(executed_export, tmp_path):
    report, pristine = executed_export
    subs = tmp_path / "subs"
    shutil.copytree(pristine / "teacher", subs / "teacher")
    (subs / "student").mkdir()
    for stem in ("ch01_history", "ch02_intuition"):  # the grader's zero on real chapters (the cheap ones)
        shutil.copy(pristine / "student" / f"{stem}.ipynb", subs / "student")
    before = {p: p.stat().st_mtime_ns for p in (report.out / "references").glob("*.json")}
    grades = grading.grade_submissions(subs, tmp_path / "grades", timeout=600, references=report.out / "references",
                                       log=lambda *a: None, jobs=2)
    assert {p: p.stat().st_mtime_ns for p in (report.out / "references").glob("*.json")} == before  # reused
    assert not (tmp_path / "grades" / "references").exists()
    for g in grades:
        n = len(report.exercises[g.notebook])
        assert len(g.points) == n, (g.path, g.status)
        assert g.total == (n if g.student == "teacher" else 0), (g.path, g.details)
        assert g.status.startswith("ok"), (g.path, g.status)
    assert sorted(g.notebook for g in grades if g.student == "teacher") == CHAPTERS


def test_the_executed_export_gives_the_student_a_self_check_that_works(tmp_path):
    report = teaching.export_notebooks(tmp_path / "out", source_dir=toy_source(tmp_path / "src"), parameters={"seed": 5})
    teaching.execute_exported(report, log=lambda *a: None)
    assert report.failures() == {}
    student = nbformat.read(report.student[0], as_version=4)
    checks = [c for c in student.cells if answers.SELF_CHECK_TAG in c.metadata.get("tags", [])]
    assert all("digest" in c.source and "None)" not in c.source for c in checks)
    printed = "".join(o.get("text", "") for c in checks for o in c.outputs)
    assert "Exercise 9.1: x not answered" in printed
    teacher = nbformat.read(report.teacher[0], as_version=4)
    x = next(o for c in teacher.cells if answers.answer_label(c) == "ex-9-1" for o in [c.source])
    assert not any(answers.CAPTURE_TAG in c.metadata.get("tags", []) for c in teacher.cells)
    answer_cell(student, "ex-9-1").source = x                           # the right answer
    answer_cell(student, "ex-9-2").source = "verdict = 'maybe'\nn_big = 3"   # a wrong one
    prepared = nbformat.from_dict(json.loads(json.dumps(student)))
    answers.execute_captured(prepared, tmp_path, timeout=60)
    out = "".join(o.get("text", "") for c in prepared.cells if answers.SELF_CHECK_TAG in c.metadata.get("tags", [])
                  for o in c.outputs)
    assert "Exercise 9.1: x right" in out and "verdict not right yet" in out
    assert not re.search(r"\d", re.sub(r"Exercise 9\.\d", "", out)), out   # no number of the reference shown

