"""Code out of the reader's way: the fold rule, the split of the bookkeeping, the widths of code and output."""

import ast
import json
from pathlib import Path

import pytest

from booktools import cells

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def code(source, tags=None):
    return {"cell_type": "code", "source": source, "metadata": {"tags": tags} if tags else {}, "outputs": []}


def markdown(source):
    return {"cell_type": "markdown", "source": source, "metadata": {}}


# -- the rule -------------------------------------------------------------------------------------------------------

def test_the_rule_folds_parameters_imports_and_bookkeeping_and_nothing_else():
    assert cells.fold_tag(code("seed = 1", ["parameters"])) == "hide-input"
    assert cells.fold_tag(code("params.check(globals(), {})", ["parameters-check"])) == "remove-input"
    assert cells.fold_tag(code("seed = 7", ["injected-parameters"])) == "remove-cell"
    assert cells.fold_tag(code("import numpy as np\nfrom myst_nb import glue\n")) == "hide-input"
    assert cells.fold_tag(code("from booktools.ledger import ClaimsPage\nclaims = ClaimsPage('ch', seed=1)")) == "hide-input"
    assert cells.fold_tag(code("v = claims.judge('x', {'value': 1})\nglue('a', 1, display=False)")) == "remove-input"
    assert cells.fold_tag(code("for k, v in d.items():\n    glue(k, v, display=False)")) == "remove-input"
    assert cells.fold_tag(code("claims.export('fits', fits, seed=1);")) == "remove-input"
    # what a reader should see stays open
    assert cells.fold_tag(code("x = np.ones(3)\nprint(x)")) is None
    assert cells.fold_tag(code("x = 1\nglue('x', x, display=False)")) is None     # mixed: to be split
    assert cells.fold_tag(code("for k in ks:\n    glue(k, 1)\n    print(k)")) is None
    assert cells.fold_tag(code("claims.show()")) is None
    assert cells.fold_tag(markdown("import numpy")) is None
    assert cells.fold_tag(code("")) is None


def test_sync_writes_the_rule_and_takes_off_a_fold_it_does_not_give(tmp_path):
    nb = {"cells": [code("import numpy as np"), code("x = 1", ["hide-input", "keep-me"]),
                    code("glue('x', 1, display=False)")], "metadata": {}, "nbformat": 4, "nbformat_minor": 5}
    path = tmp_path / "nb.ipynb"
    path.write_text(json.dumps(nb))
    assert cells.sync_folds([path], check=True) == [path]
    assert json.loads(path.read_text()) == nb                       # check writes nothing
    assert cells.sync_folds([path]) == [path]
    tags = [c["metadata"].get("tags") for c in json.loads(path.read_text())["cells"]]
    assert tags == [["hide-input"], ["keep-me"], ["remove-input"]]
    assert cells.sync_folds([path], check=True) == []


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_every_notebook_folds_what_the_rule_says(path):
    assert cells.sync_folds([path], check=True) == [], (
        f"{path.name}: a cell's fold tags differ from booktools.cells.fold_tag; run `.venv/bin/python "
        "book/booktools/cells.py` to rewrite them")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_every_notebook_folds_its_parameters_and_imports(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    tagged = [c for c in nb["cells"] if {"parameters", "parameters-check"} & set(c.get("metadata", {}).get("tags", []))]
    imports = [c for c in nb["cells"] if c["cell_type"] == "code"
               and any(isinstance(s, ast.Import | ast.ImportFrom) for s in ast.parse("".join(c["source"])).body)]
    assert tagged and imports
    solution = [id(c) for c, inside in zip(nb["cells"], cells.in_solution(nb["cells"])) if inside]
    for cell in tagged + [c for c in imports if id(c) not in solution]:   # a solution is folded whole
        tags = cell["metadata"].get("tags", [])
        assert "hide-input" in tags or "remove-input" in tags, f"{path.name}: not folded: {''.join(cell['source'])[:80]!r}"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_cell_mixes_bookkeeping_with_what_a_reader_should_see(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    assert cells.mixed_bookkeeping(nb) == [], f"{path.name}: split the bookkeeping (cell, lines) into its own cell"


def test_mixed_cells_are_found_outside_solutions_only():
    nb = {"cells": [code("x = 1\nclaims.judge('a', {'value': x})"),
                    markdown("```{solution-start} ex-1-1\n:class: dropdown\n```"),
                    code("y = 2\nglue('y', y, display=False)"),
                    markdown("```{solution-end}\n```\n\n```{exercise} B\n:label: ex-1-2\n\nb\n```\n\n"
                             "```{solution-start} ex-1-2\n```"),
                    code("z = 3\nglue('z', z, display=False)"),
                    markdown("```{solution-end}\n```"),
                    code("w = 4\nglue('w', w, display=False)", ["teacher-only"]),
                    code("u = 5\n\nglue('u', u, display=False)")]}
    assert cells.in_solution(nb["cells"]) == [False, False, True, False, True, False, False, False]
    assert cells.mixed_bookkeeping(nb) == [(0, [2]), (7, [3])]


# -- the split ------------------------------------------------------------------------------------------------------

def test_bookkeeping_moves_to_the_end_unless_later_code_needs_it():
    src = ("x = [1, 2]\nglue('x', sum(x), display=False)\ny = 3\nv = claims.judge('a', {'value': y})\n"
           "print(v)\nglue('b', y, display=False)")
    parts = cells.split_bookkeeping(src)
    assert parts == ["x = [1, 2]\ny = 3",
                     "glue('x', sum(x), display=False)\nv = claims.judge('a', {'value': y})\n"
                     "glue('b', y, display=False)",
                     "print(v)"]
    assert [cells.fold_tag(code(p)) for p in parts] == [None, "remove-input", None]


def test_bookkeeping_does_not_move_past_code_that_changes_what_it_reads():
    src = "rows = [1]\nglue('n', len(rows), display=False)\nrows.append(2)\nx = rows\n"
    parts = cells.split_bookkeeping(src)
    assert parts == ["rows = [1]", "glue('n', len(rows), display=False)", "rows.append(2)\nx = rows"]
    assert cells.split_bookkeeping("x = 1\nprint(x)") == ["x = 1\nprint(x)"]
    assert cells.split_bookkeeping("glue('a', 1)\nglue('b', 2)") == ["glue('a', 1)\nglue('b', 2)"]


def test_a_split_computes_the_same_and_displays_nothing_new():
    claims = type("Claims", (), {"judge": staticmethod(lambda cid, ev: ("Verdict", cid))})()
    src = "a = 2\nclaims.judge('c', {'value': a})\nb = a * 3\nb + 1\n"
    parts = cells.split_bookkeeping(src)
    assert parts == ["a = 2\nb = a * 3\nb + 1", "claims.judge('c', {'value': a});"]
    # the judge's Verdict, which the cell did not show (not its last line), is not shown by its own cell either
    ns, shown = {"claims": claims, "glue": None}, []
    for p in parts:
        tree = ast.parse(p)
        exec(compile(ast.Module(tree.body[:-1], []), "<cell>", "exec"), ns)
        value = eval(compile(ast.Expression(tree.body[-1].value), "<cell>", "eval"), ns)
        if not p.rstrip().endswith(";"):
            shown.append(value)
    assert ns["b"] == 6 and shown == [7]


def test_imports_and_the_claims_setup_go_first_and_apart():
    src = ("import numpy as np\n\nrng = np.random.default_rng(1)\nfrom booktools.ledger import ClaimsPage\n"
           "claims = ClaimsPage('ch', seed=1)")
    first, *rest = cells.split_bookkeeping(src)
    assert cells.fold_tag(code(first)) == "hide-input" and rest == ["rng = np.random.default_rng(1)"]
    # a setup that needs what the code computes comes after it, as bookkeeping
    src = "from booktools.ledger import ClaimsPage\nseeds = {'a': 1}\nclaims = ClaimsPage('ch', seed=seeds)"
    assert cells.split_bookkeeping(src) == ["from booktools.ledger import ClaimsPage", "seeds = {'a': 1}",
                                            "claims = ClaimsPage('ch', seed=seeds)"]


# -- stray displays -------------------------------------------------------------------------------------------------

def test_a_last_line_that_returns_a_verdict_a_path_or_an_artist_is_found():
    assert cells.displays_last_value("claims.judge('a', {'value': 1})")
    assert cells.displays_last_value("x = 1\nclaims.export('fits', {},\n              seed=1)  # exported")
    assert cells.displays_last_value("show_figure(fig, '2.1')")
    assert cells.displays_last_value("ax.plot([1, 2])")
    assert not cells.displays_last_value("claims.judge('a', {'value': 1});")
    assert not cells.displays_last_value("show_figure(fig, '2.1');  # shown")
    assert not cells.displays_last_value("v = claims.judge('a', {})")
    assert not cells.displays_last_value("print(1)")
    assert not cells.displays_last_value("display(Markdown('x'))")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_cell_displays_a_verdict_a_path_or_an_artist(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    found = [i for i, c in enumerate(nb["cells"])
             if c["cell_type"] == "code" and cells.displays_last_value("".join(c["source"]))]
    assert not found, f"{path.name}: cells {found} end with a call whose value the page would show; end it with ;"


def test_stray_displays_are_found_in_executed_outputs():
    def result(text):
        return {"output_type": "execute_result", "data": {"text/plain": text}}

    nb = {"cells": [dict(code("x"), outputs=[result("Verdict(claim_id='a', verdict='confirmed')")]),
                    dict(code("y"), outputs=[result("PosixPath('/tmp/fits.json')")]),
                    dict(code("z"), outputs=[result("[None, None]")]),
                    dict(code("w"), outputs=[result("[<matplotlib.lines.Line2D at 0x7f>]")]),
                    dict(code("u"), outputs=[result("42"), result("array([1, 2])")])]}
    assert [i for i, _ in cells.stray_displays(nb)] == [0, 1, 2, 3]


# -- the injected parameters ----------------------------------------------------------------------------------------

def test_the_injected_parameters_cell_is_removed_from_the_page(tmp_path):
    nb = {"cells": [code("seed = 1", ["parameters"]), code("seed = 7\n", ["injected-parameters"]), code("x = 1")],
          "metadata": {}, "nbformat": 4, "nbformat_minor": 5}
    path = tmp_path / "executed.ipynb"
    path.write_text(json.dumps(nb))
    assert cells.hide_injected_parameters(path) == 1
    tags = [c["metadata"].get("tags") for c in json.loads(path.read_text())["cells"]]
    assert tags == [["parameters"], ["injected-parameters", "remove-cell"], None]
    assert cells.hide_injected_parameters(path) == 0


# -- widths ---------------------------------------------------------------------------------------------------------

def test_long_code_lines_are_found():
    nb = {"cells": [code("x = 1\n" + "y = " + "1" * 80), markdown("z" * 200), code("a" * 76)]}
    assert cells.long_code_lines(nb, width=76) == [(0, 2, 84)]


def test_wrapping_keeps_the_syntax_tree_and_fits_the_width():
    src = ("result = some_function(first_argument, second_argument, third_argument, fourth_argument)\n"
           "print(f\"the largest relative difference over {n} steps is {gap:.1e} and that is small enough\")\n"
           "from ddfilter_lite.foundations.kalman import kalman_filter, kalman_filter_many, steady_state_kalman\n"
           "x = 1  # a comment that is long enough to push this short line past the width of the column\n")
    out = cells.wrap_source(src, width=60)
    assert ast.dump(ast.parse(out)) == ast.dump(ast.parse(src))
    assert max(len(line) for line in out.splitlines()) <= 60, out
    assert cells.wrap_source("x = 1\n", 60) == "x = 1\n"
    assert cells.wrap_source("not python (\n", 5) == "not python (\n"   # left alone


def test_wrapping_never_splits_inside_an_fstring_field():
    src = 'print(f"value {np.max(np.abs(a - b)) / np.max(np.abs(b)):.3e} and more words to wrap")\n'
    out = cells.wrap_source(src, width=50)
    assert ast.dump(ast.parse(out)) == ast.dump(ast.parse(src))


def test_wide_outputs_are_found_in_printed_text_only():
    nb = {"cells": [dict(code("print"), outputs=[{"output_type": "stream", "name": "stdout", "text": "a\n" + "b" * 80}]),
                    dict(code("md"), outputs=[{"output_type": "display_data",
                                               "data": {"text/markdown": "c" * 300, "text/plain": "c" * 300}}]),
                    dict(code("rm", ["remove-cell"]), outputs=[{"output_type": "stream", "name": "stdout", "text": "d" * 90}]),
                    dict(code("res"), outputs=[{"output_type": "execute_result", "data": {"text/plain": "e" * 75}}])]}
    assert [(i, n) for i, n, _ in cells.wide_outputs(nb, width=74)] == [(0, 80), (3, 75)]


def test_logical_lines_count_a_wrapped_statement_once():
    assert cells.logical_lines("x = f(1,\n      2)\ny = 3\n") == 2
    assert cells.logical_lines("for k in ks:\n    print(k)\n") == 2
    assert cells.logical_lines("# a comment\n") == 0


def test_long_code_lines_skip_what_the_page_does_not_show_and_the_imports():
    nb = {"cells": [code("x = 1  # " + "c" * 80, ["remove-input"]),
                    code("from a import " + ", ".join(f"n{i}" for i in range(30))),
                    code("y = 2  # " + "c" * 80, ["hide-input"])]}
    assert [i for i, _, _ in cells.long_code_lines(nb, width=76)] == [2]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_no_code_line_a_page_shows_scrolls_sideways(path):
    nb = json.loads(path.read_text(encoding="utf-8"))
    long = cells.long_code_lines(nb)
    assert not long, (f"{path.name}: code lines (cell, line, length) longer than {cells.CODE_WIDTH} characters, "
                      f"the code column at 1280 px: {long}; rewrap them (booktools.cells.wrap_source)")


def test_a_printed_sentence_is_wrapped_and_a_lined_up_table_is_not():
    sentence = "the largest relative difference over 5000 steps is 4.7e-16, " * 2
    wrapped = cells.wrap_printed_line("  " + sentence.strip(), width=40)
    assert all(len(line) <= 40 for line in wrapped.split("\n"))
    assert wrapped.split("\n")[1].startswith("    ")   # continuations indented two more
    assert " ".join(wrapped.split()) == " ".join(sentence.split())   # every character kept
    assert cells.wrap_printed_line("name            value 1   value 2 " * 3, width=40) is None
    assert cells.wrap_printed_line("short", width=40) is None
    assert cells.wrap_printed_line("x" * 50, width=40) is None


def test_the_build_wraps_printed_sentences_in_the_executed_copy(tmp_path):
    long = "reference equation (6.18) vs time-varying filter over 5000 steps: largest relative difference 4.7e-16"
    table = "measurements y          lag-1 autocorrelation +0.690, portmanteau p 0, white: False and more"
    nb = {"cells": [dict(code("print"), outputs=[{"output_type": "stream", "name": "stdout",
                                                  "text": f"{long}\n{table}\nshort\n"}])],
          "metadata": {}, "nbformat": 4, "nbformat_minor": 5}
    path = tmp_path / "executed.ipynb"
    path.write_text(json.dumps(nb))
    assert cells.wide_outputs(nb) != []
    assert cells.wrap_printed_outputs(path) == 1
    out = json.loads(path.read_text())
    assert [n for _, n, _ in cells.wide_outputs(out)] == [len(table)]   # only the table is left, for a person
    assert out["cells"][0]["outputs"][0]["text"].endswith("short\n")


def test_the_downloads_keep_every_folded_cell(tmp_path):
    """The tags fold the HTML only: the student and teacher notebooks keep each cell and each line."""
    import nbformat

    from booktools import teaching

    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("seed = 1", metadata={"tags": ["parameters", "hide-input"]}),
                nbformat.v4.new_code_cell("import numpy as np", metadata={"tags": ["hide-input"]}),
                nbformat.v4.new_code_cell("x = np.ones(2)"),
                nbformat.v4.new_code_cell("glue('x', float(x.sum()), display=False)",
                                          metadata={"tags": ["remove-input"]})]
    student, teacher, _, _ = teaching.split_notebook(nb)
    for version in (student, teacher):
        assert [c.source for c in version.cells] == [c.source for c in nb.cells]
