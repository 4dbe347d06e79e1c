"""The student export leaves out cells tagged teacher-only (a chapter's claims rows)."""

import nbformat
import pytest

from booktools import reference, teaching
from booktools.teaching import TEACHER_ONLY_TAG, ExerciseError, split_notebook


def _nb(*cells):
    nb = nbformat.v4.new_notebook()
    nb.cells = list(cells)
    return nb


def test_teacher_only_cells_are_left_out_of_the_student_version():
    rows = nbformat.v4.new_code_cell("claims.show()", metadata={"tags": [TEACHER_ONLY_TAG]})
    heading = nbformat.v4.new_markdown_cell("## Claims of this chapter", metadata={"tags": [TEACHER_ONLY_TAG]})
    nb = _nb(nbformat.v4.new_code_cell("x = 1"), heading, rows)
    student, teacher, _, _ = split_notebook(nb)
    assert [c.source for c in student.cells] == ["x = 1"]
    assert [c.source for c in teacher.cells] == ["x = 1", "## Claims of this chapter", "claims.show()"]


def test_a_teacher_only_cell_cannot_hold_exercise_markup():
    cell = nbformat.v4.new_markdown_cell("```{solution-start} ex-1-1\n```\ntext\n```{solution-end}\n```\n",
                                         metadata={"tags": [TEACHER_ONLY_TAG]})
    with pytest.raises(ExerciseError, match=TEACHER_ONLY_TAG):
        split_notebook(_nb(cell))


@pytest.mark.parametrize("name", ["ch01_history", "ch02_intuition", "ch03_kalman"])
def test_the_claims_rows_of_chapters_1_to_3_are_teacher_only(tmp_path, name):
    report = teaching.export_notebooks(tmp_path, [name])
    student = nbformat.read(report.student[0], as_version=4)
    teacher = nbformat.read(report.teacher[0], as_version=4)
    assert not any("claims.show()" in c.source for c in student.cells)
    # the claims rows are the last code; only the page's links to the functions it uses come after them
    assert [c for c in teacher.cells if c.cell_type == "code"][-1].source.strip().endswith("claims.show()")
    assert teacher.cells[-1].source.startswith(reference.LINKS_HEADING)
    assert student.cells[-1].source.startswith(reference.LINKS_HEADING)
