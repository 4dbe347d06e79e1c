"""The repository keeps its promises: notebooks without outputs, parameters cells, sourced data, two commands."""

import json
from pathlib import Path

import nbformat
import pytest

from booktools import report
from ddfilter_lite import thesis_data

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert {p.stem for p in NOTEBOOKS} >= {"ch02_intuition", "ch03_kalman", "ch04_lorenz", "ch05_standard", "ch06_direct", "ch07_univariate", "ch07_multivariate", "ch07_sweep", "errata"}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_committed_without_outputs(path):
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, f"{path.name}: a code cell carries outputs"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_notebook_has_one_parameters_cell_with_seed(path):
    nb = nbformat.read(path, as_version=4)
    cells = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(cells) == 1
    assert "seed =" in cells[0].source


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_papermill_sees_every_parameter_the_cell_assigns(path):
    # papermill silently ignores a line it cannot parse (a comment with "<=" once hid n_lags)
    import ast

    import papermill as pm

    nb = nbformat.read(path, as_version=4)
    (cell,) = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assigned = {t.id for node in ast.parse(cell.source).body if isinstance(node, ast.Assign) for t in node.targets
                if isinstance(t, ast.Name)}
    assigned |= {e.id for node in ast.parse(cell.source).body if isinstance(node, ast.Assign) for t in node.targets
                 if isinstance(t, ast.Tuple) for e in t.elts}
    assert set(pm.inspect_notebook(str(path))) == assigned


def test_every_data_file_names_its_source():
    for path in sorted(thesis_data.data_dir().glob("*.json")):
        data = json.loads(path.read_text())
        assert "source" in data, f"{path.name} does not name its source"


def test_missing_data_file_is_a_clear_error():
    with pytest.raises(FileNotFoundError, match="available:"):
        thesis_data.load("no_such_file")


def test_loaded_data_is_a_private_copy():
    a = thesis_data.load("ch02_weights")
    a["readings_kg"][0] = -1
    assert thesis_data.load("ch02_weights")["readings_kg"][0] == 71.8


def test_ci_runs_the_readme_test_command():
    readme = (ROOT / "README.md").read_text()
    ci = (ROOT / ".ci" / "run").read_text()
    assert "./run test" in readme and "./run book" in readme
    assert "exec ./run test" in ci


def test_environment_pins_every_package():
    lines = [ln.strip() for ln in (ROOT / "environment.txt").read_text().splitlines()]
    reqs = [ln for ln in lines if ln and not ln.startswith("#")]
    assert reqs and all("==" in ln for ln in reqs)
    names = {ln.split("==")[0].lower() for ln in reqs}
    assert {"numpy", "scipy", "control", "cvxpy", "matplotlib", "jupyter-book", "papermill"} <= names


def test_markdown_table():
    text = report.markdown_table([(1, 2.5), ("a|b", "c")], ["x", "y"])
    assert text.splitlines() == ["| x | y |", "| --- | --- |", "| 1 | 2.5 |", "| a\\|b | c |"]
    with pytest.raises(ValueError, match="row 0 has 1 entries; expected 2"):
        report.markdown_table([(1,)], ["x", "y"])


def test_exercise_index_lists_every_exercise():
    import re

    labels = set()
    for path in NOTEBOOKS:
        labels.update(re.findall(r":label: (ex-[0-9]+-[0-9]+)", path.read_text()))
    index = (ROOT / "book" / "exercises.md").read_text()
    assert labels and labels == set(re.findall(r"\{ref\}`[^`<]*<(ex-[0-9]+-[0-9]+)>`", index))
