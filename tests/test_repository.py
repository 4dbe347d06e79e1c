"""The repository keeps its promises: notebooks without outputs, parameters cells, sourced data, two commands."""

import ast
import json
import re
from pathlib import Path

import nbformat
import pytest

from booktools import build, figures, report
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


def test_benchmark_only_dependencies_are_pinned_apart_and_the_tests_never_import_them():
    lines = [ln.strip() for ln in (ROOT / "benchmarks" / "requirements.txt").read_text().splitlines()]
    reqs = [ln for ln in lines if ln and not ln.startswith("#")]
    assert reqs and all("==" in ln for ln in reqs)
    runtime = {ln.split("==")[0].lower() for ln in (ROOT / "environment.txt").read_text().splitlines() if "==" in ln}
    for name in (ln.split("==")[0].lower() for ln in reqs):
        assert name not in runtime, f"{name} is a benchmark-only dependency but environment.txt installs it"
        for path in sorted((ROOT / "tests").glob("*.py")) + sorted((ROOT / "ddfilter_lite").rglob("*.py")):
            imported = {m.split(".")[0] for m in re.findall(r"^\s*(?:from|import)\s+([\w.]+)", path.read_text(), re.M)}
            assert name not in imported, f"{path.name} imports {name}, which only the benchmarks install"


def test_markdown_table():
    text = report.markdown_table([(1, 2.5), ("a|b", "c")], ["x", "y"])
    assert text.splitlines() == ["| x | y |", "| --- | --- |", "| 1 | 2.5 |", "| a\\|b | c |"]
    with pytest.raises(ValueError, match="row 0 has 1 entries; expected 2"):
        report.markdown_table([(1,)], ["x", "y"])


def test_percent_text_never_rounds_a_nonzero_share_to_zero():
    # one replica in 1000 is 0.1 %, one in 3000 is 0.033 %: neither may read "0"
    assert report.percent_text(100 / 1000) == "0.1"
    assert report.percent_text(100 / 3000) == "less than 0.1"
    assert report.percent_text(100 / 3000, digits=2) == "0.03"
    assert report.percent_text(0) == "0.0" and report.percent_text(100) == "100.0"
    assert report.percent_text(100 - 100 / 3000) == "more than 99.9"
    assert report.percent_text(43.3) == "43.3"
    for bad in (-1, 101, float("nan")):
        with pytest.raises(ValueError, match="percent must be"):
            report.percent_text(bad)


def test_interval_words_follow_the_sign_of_the_ends():
    assert report.interval_text((-0.9371, 0.684)) == "[-0.94, +0.68]"
    assert [report.zero_words(ci) for ci in ((0.1, 2), (-2, -0.1), (-2.02, 0.68), (-1, 0), (0, 0))] == [
        "is above zero", "is below zero", "contains zero", "contains zero", "contains zero"]
    for bad in ((1, -1), (float("nan"), 1)):
        with pytest.raises(ValueError, match="lower one first"):
            report.zero_words(bad)


def test_exercise_index_lists_every_exercise():
    import re

    titles = {}   # label -> title, from the exercise directives of the notebooks' markdown cells
    for path in NOTEBOOKS:
        for cell in json.loads(path.read_text())["cells"]:
            if cell["cell_type"] == "markdown":
                titles.update({label: title.strip() for title, label in re.findall(
                    r"```\{exercise\}\s*(.*?)\n:label: (ex-[0-9]+-[0-9]+)", "".join(cell["source"]))})
    index = (ROOT / "book" / "exercises.md").read_text()
    listed = {label: title for title, label in re.findall(r"\{ref\}`Exercise [\d.]+: (.*?) <(ex-[0-9]+-[0-9]+)>`", index)}
    assert titles and listed == titles, f"book/exercises.md lists {sorted(listed)}; the notebooks have {sorted(titles)}"


# -- thin cells and the figure registry ------------------------------------------------

MAX_CELL_LINES = 20
FIGURE_NUMBER = re.compile(r"^B?[1-9]\d?\.\d+[a-z]?$")
# calls that open a figure: the plotting vocabulary, the chapter figure functions, matplotlib itself
DRAWS = re.compile(r"\bnew_figure\(|\bplot_residual_analysis\(|\bch\d\d\.\w+_figure\(|\bplt\.(figure|subplots)\(")


def _code_cells(path):
    return [(i, c.source) for i, c in enumerate(nbformat.read(path, as_version=4).cells) if c.cell_type == "code"]


def _figure_numbers(source):
    """String constants of a cell that look like figure numbers ("2.5c", "B5.1")."""
    tree = ast.parse(source)
    return {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
            and FIGURE_NUMBER.match(n.value)}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_code_cell_is_longer_than_twenty_lines(path):
    # the study code lives in tested functions (ddfilter_lite) and chapter figure functions (booktools.chapters);
    # a statement wrapped to the page's code column (booktools.cells.CODE_WIDTH) counts once
    from booktools.cells import logical_lines

    long = [(i, logical_lines(src)) for i, src in _code_cells(path) if logical_lines(src) > MAX_CELL_LINES]
    assert not long, f"{path.name}: code cells (index, logical lines) over {MAX_CELL_LINES}: {long}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_every_figure_of_a_page_goes_through_the_registry(path):
    registry = figures.figure_registry()
    cells = _code_cells(path)
    for i, src in cells:
        if DRAWS.search(src):
            assert "show_figure(" in src, f"{path.name} cell [{i}] draws a figure without show_figure"
    used = set().union(*(_figure_numbers(src) for i, src in cells if "show_figure" in src or "_figure(" in src))
    for number in used:
        assert number in registry, f"{path.name} shows figure {number}, which data/thesis_figures.json lacks"
        assert registry[number].notebook == path.stem, f"the registry assigns {number} to {registry[number].notebook}"
    assigned = {n for n, f in registry.items() if f.notebook == path.stem}
    assert assigned <= used, f"{path.name} never shows {sorted(assigned - used)}, which the registry assigns to it"


def test_book_figures_are_numbered_apart_and_say_so():
    for number, info in figures.figure_registry().items():
        if number.startswith("B"):
            assert info.note and info.book_only, number
            assert figures.figure_filename(number) == "fig-" + number.lower().replace(".", "-") + ".png"


def test_an_inline_figure_fails_the_figure_check(tmp_path):
    nb = nbformat.v4.new_notebook()
    shown = nbformat.v4.new_code_cell("show_figure(fig, '2.4')")
    inline = nbformat.v4.new_code_cell("fig, ax = plots.new_figure()")
    inline.outputs = [nbformat.v4.new_output("display_data", data={"image/png": "iVBORw0KGgo=", "text/plain": "<Figure>"})]
    nb.cells = [shown, inline]
    (tmp_path / "notebooks").mkdir()
    nbformat.write(nb, tmp_path / "notebooks" / "x.ipynb")
    problems = build.inline_figures(tmp_path, {"x"})
    assert problems == ["x: cell [1] shows a figure that is not in the registry "
                        "(draw it through booktools.figures.show_figure)"]
    inline.outputs = []
    nbformat.write(nb, tmp_path / "notebooks" / "x.ipynb")
    assert build.inline_figures(tmp_path, {"x"}) == []


def test_the_booktools_docstring_examples_run():
    # the package's examples run in test_architecture; these are the book tooling's own
    import doctest

    from booktools import answers
    from booktools.chapters import beyond, ch07

    for module in (report, answers, beyond, ch07):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
        assert result.failed == 0, module.__name__
        if module in (report, beyond):
            assert result.attempted > 0, f"{module.__name__} lost its examples"
