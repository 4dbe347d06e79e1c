"""The teacher's export: student notebooks carry no solution (tests/test_grading.py executes both sets)."""

import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from booktools import answers, teaching

ROOT = Path(__file__).resolve().parents[1]

EXERCISE = """Text before.

```{exercise} Find x
:label: ex-9-1

Compute $x$.
```

```{solution-start} ex-9-1
:class: dropdown
```

The answer is forty-two, because SECRET-PROSE."""

AFTER = """The check shows it.

```{solution-end}
```

Text after the solution."""


def toy_notebook():
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("x = 1"), nbformat.v4.new_markdown_cell(EXERCISE),
                nbformat.v4.new_code_cell("secret_code = 42"), nbformat.v4.new_markdown_cell(AFTER),
                nbformat.v4.new_code_cell("print(x)")]
    return nb


def all_text(nb):
    return "\n".join(c.source for c in nb.cells)


def test_the_student_version_drops_every_solution_cell_and_keeps_an_answer_cell():
    student, teacher, labels, removed = teaching.split_notebook(toy_notebook())
    text = all_text(student)
    assert labels == ["ex-9-1"]
    assert "SECRET-PROSE" not in text and "secret_code" not in text and "The check shows it" not in text
    assert "solution-start" not in text and "solution-end" not in text and "{exercise}" not in text
    assert "**Exercise 9.1** (Find x)\n\nCompute $x$." in text
    assert [c.source for c in student.cells if c.cell_type == "code"] == ["x = 1", "# Exercise 9.1: your answer\n", "print(x)"]
    assert "Text after the solution." in text and "Text before." in text
    assert any("secret_code = 42" == s for s in removed)


def test_the_teacher_version_keeps_every_solution():
    _, teacher, _, _ = teaching.split_notebook(toy_notebook())
    text = all_text(teacher)
    for piece in ("SECRET-PROSE", "secret_code = 42", "The check shows it", "**Solution to Exercise 9.1**",
                  "Text after the solution."):
        assert piece in text
    assert "solution-start" not in text and "solution-end" not in text


@pytest.mark.parametrize("source, message", [
    ("```{solution-start} ex-1-1\n:class: dropdown\n```\n\nopen forever", "solution 'ex-1-1' is never closed"),
    ("```{solution-end}\n```\n", "a solution-end without a solution-start"),
    ("```{solution-start} a\n```\n```{solution-start} b\n```\n", "solution 'b' starts inside solution 'a'"),
])
def test_malformed_exercise_markup_is_an_error(source, message):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_markdown_cell(source)]
    with pytest.raises(teaching.ExerciseError, match=message):
        teaching.split_notebook(nb, "bad.ipynb")


def test_the_export_of_the_book_leaves_no_solution_text_in_the_student_set(tmp_path):
    report = teaching.export_notebooks(tmp_path)
    assert {p.stem for p in report.student} == {p.stem for p in report.teacher}
    assert len(report.student) >= 7
    for path in report.student:
        student = nbformat.read(path, as_version=4)
        teacher = nbformat.read(tmp_path / "teacher" / path.name, as_version=4)
        source = nbformat.read(ROOT / "notebooks" / path.name, as_version=4)
        n_exercises = len(report.exercises[path.stem])
        assert n_exercises >= 2, f"{path.stem} has {n_exercises} exercises; the book wants at least two per chapter"
        text = all_text(student)
        for marker in ("{solution-start}", "{solution-end}", "Solution to Exercise", ":class: dropdown"):
            assert marker not in text, f"{marker!r} left in student/{path.name}"
        answers = [c for c in student.cells if c.cell_type == "code" and c.source.startswith("# Exercise ")
                   and ": your answer\n" in c.source]
        assert len(answers) == n_exercises
        assert all(any(t.startswith("answer:") for t in c.metadata.get("tags", [])) for c in answers)
        # every line of a solution: the student set holds only its copies outside the solutions
        source_text, removed_text, teacher_text = all_text(source), "\n".join(report.solutions[path.stem]), all_text(teacher)
        for line in {ln for ln in removed_text.splitlines() if len(ln.strip()) > 25}:
            outside = source_text.count(line) - removed_text.count(line)
            assert text.count(line) == outside, f"student/{path.name} still holds solution text {line!r}"
            assert teacher_text.count(line) == source_text.count(line)
        # apart from the solutions, nothing is lost
        assert len(teacher.cells) >= len(source.cells) - 2 * n_exercises


def test_the_command_line_reports_what_it_wrote(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "booktools.teaching", "--out", str(tmp_path), "--only", "ch02_intuition",
                           "-p", "seed", "7"], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    assert "1 student and 1 teacher notebooks with 4 exercises" in proc.stdout
    nb = nbformat.read(tmp_path / "student" / "ch02_intuition.ipynb", as_version=4)
    digest = answers.source_digest(teaching.repo_root() / "notebooks" / "ch02_intuition.ipynb")
    assert nb.metadata["ddfilter_lite"]["export"] == {"set": "student", "source": "notebooks/ch02_intuition.ipynb",
                                                      "parameters": {"seed": 7}, "digest": digest}
    bad = subprocess.run([sys.executable, "-m", "booktools.teaching", "--out", str(tmp_path), "--only", "nope"],
                         capture_output=True, text=True, cwd=ROOT)
    assert bad.returncode == 2 and "no notebook named ['nope']" in bad.stderr
    for jobs, message in ((["--jobs", "two", "--execute"], "argument --jobs: expected an integer of at least 1"),
                          (["--jobs", "2"], "--jobs needs --execute")):
        bad = subprocess.run([sys.executable, "-m", "booktools.teaching", "--out", str(tmp_path), "--only",
                              "ch02_intuition", *jobs], capture_output=True, text=True, cwd=ROOT)
        assert bad.returncode == 2 and message in bad.stderr, bad.stderr
