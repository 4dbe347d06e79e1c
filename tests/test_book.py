"""The book build: every notebook executes, every thesis figure is rebuilt by the run, the HTML builds.

The session fixture runs the same build as ``./run book`` into a temporary folder. The
failure tests build small fake repositories to show that a raising cell, a figure the run
did not write, and a Sphinx warning each fail the build.
"""

import json
import os
import re
import shutil
import struct
from datetime import datetime
from pathlib import Path

import nbformat
import pytest

from booktools import build, figures
from ddfilter_lite.engine.backends import ONE_THREAD

ROOT = Path(__file__).resolve().parents[1]
CHAPTER_2 = ["2.1a", "2.1b", "2.1c", "2.2", "2.3a", "2.3b", "2.4", "2.5a", "2.5b", "2.5c"]
# every figure of every page: the thesis's numbers and the book's own figures (B<chapter>.<n>, no thesis number)
REBUILT = {"ch01_history": ["1.1"], "ch02_intuition": CHAPTER_2 + ["B2.1", "B2.2"],
           "ch03_kalman": ["3.1", "3.2", "3.3", "B3.1", "B3.2", "B3.3"],
           "ch04_lorenz": ["4.1", "4.2", "4.3", "4.4", "4.5", "B4.1"],
           "ch05_standard": ["B5.1", "B5.2", "B5.3", "B5.4"], "ch06_direct": ["B6.1", "B6.2", "B6.3"],
           "ch07_univariate": [f"7.{i}" for i in range(1, 9)],
           "ch07_multivariate": [f"7.{i}" for i in range(9, 15)] + ["B7.1", "B7.2"],
           "ch07_sweep": ["B7.3", "B7.4"], "beyond_estimate_b": ["B8.1", "B8.2"], "beyond_predicted": ["B8.3"],
           "beyond_partial_state": ["B8.4"]}

pytestmark = pytest.mark.book


def png_size(path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


def test_html_index_and_chapter_pages_exist(book):
    report, out, _ = book
    html = out / "_build" / "html"
    assert report.html == html
    for page in ("index.html", "notebooks/ch02_intuition.html", "notebooks/ch03_kalman.html", "notebooks/ch04_lorenz.html", "notebooks/ch05_standard.html", "notebooks/ch06_direct.html",
                 "notebooks/ch07_univariate.html", "notebooks/ch07_multivariate.html",
                 "notebooks/ch07_sweep.html", "notebooks/beyond_estimate_b.html", "notebooks/beyond_predicted.html",
                 "notebooks/beyond_partial_state.html",
                 "notebooks/errata.html", "notebooks/appendix_equations.html",
                 "book/reproduce.html", "book/references.html"):
        assert (html / page).is_file(), page


@pytest.mark.parametrize("notebook", sorted(REBUILT))
def test_manifest_lists_every_figure_written_by_this_run(book, notebook):
    report, out, started = book
    manifest = json.loads((out / "_build" / "figure-manifest.json").read_text())
    assert manifest["run_id"] == report.run_id
    recs = {r["figure"]: r for r in manifest["figures"]}
    for number in REBUILT[notebook]:
        rec = recs[number]
        assert rec["file"] == figures.figure_filename(number)
        assert rec["notebook"] == notebook
        assert rec["run_id"] == report.run_id
        assert datetime.fromisoformat(rec["written_at"]).timestamp() >= started - 1


@pytest.mark.parametrize("notebook", sorted(REBUILT))
def test_chapter_page_shows_every_figure_with_its_thesis_number(book, notebook):
    _, out, _ = book
    html = out / "_build" / "html"
    page = (html / "notebooks" / f"{notebook}.html").read_text()
    for number in REBUILT[notebook]:
        name = figures.figure_filename(number)
        assert f'src="../_images/{name}"' in page, number
        assert f"Figure {number}</strong>" in page, number
        w, h = png_size(html / "_images" / name)
        assert w > 300 and h > 200


def test_executed_notebooks_have_no_errors_or_stderr(book):
    report, _, _ = book
    for nb_path in sorted((report.site / "notebooks").glob("*.ipynb")):
        nb = nbformat.read(nb_path, as_version=4)
        for cell in nb.cells:
            for output in cell.get("outputs", []):
                assert output["output_type"] != "error", nb_path.name
                assert not (output["output_type"] == "stream" and output["name"] == "stderr"), (
                    f"{nb_path.name}: stderr output {output['text'][:200]!r}")


@pytest.mark.parametrize("notebook,least", [("ch02_intuition", 3), ("ch03_kalman", 2), ("ch04_lorenz", 2), ("ch05_standard", 2),
                                               ("ch06_direct", 2)])
def test_exercises_have_folded_solutions(book, notebook, least):
    _, out, _ = book
    page = (out / "_build" / "html" / "notebooks" / f"{notebook}.html").read_text()
    assert page.count('class="exercise admonition"') >= least
    assert page.count('class="solution dropdown admonition"') >= least


def test_reproduce_page_reports_this_runs_runtimes(book):
    report, out, _ = book
    page = (out / "_build" / "html" / "book" / "reproduce.html").read_text()
    assert f"Run <code class=\"docutils literal notranslate\"><span class=\"pre\">{report.run_id[:8]}" in page
    for run in report.notebooks:
        assert run.notebook in page


def test_errata_values_are_computed(book):
    _, out, _ = book
    page = (out / "_build" / "html" / "notebooks" / "errata.html").read_text()
    assert "(A + B)/2 = 85 kg" in page
    assert "1 lb/day = 1/2.2 = 0.4545 kg/day" in page
    assert "K_k = P C&#39;(C P C&#39; + R)^-1" in page or "K_k = P C'(C P C' + R)^-1" in page
    # the numbered equations' errata, rendered from the registry with the numbers their tests recorded
    assert 'id="erratum-eq-3-53a"' in page and "corrected gap = " in page


def test_committed_notebooks_untouched_by_the_build(book):
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        nb = nbformat.read(path, as_version=4)
        assert all(c.outputs == [] for c in nb.cells if c.cell_type == "code")


# the build wraps printed sentences (booktools.cells.wrap_printed_outputs); these pages have prints estimated wider
# than the output column that were not checked on an executed copy yet (a lined-up table or an array would stay
# wide): known possible failures until they are (a page that passes should leave this set)
WIDE_OUTPUT_PENDING: set[str] = set()   # every page's prints fit the output column
EXECUTED = sorted(p.stem for p in (ROOT / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize("notebook", [pytest.param(n, marks=pytest.mark.xfail(reason="prints not yet shortened"))
                                      if n in WIDE_OUTPUT_PENDING else n for n in EXECUTED])
def test_no_printed_line_scrolls_sideways(book, notebook):
    from booktools import cells

    report, _, _ = book
    nb = json.loads((report.site / "notebooks" / f"{notebook}.ipynb").read_text(encoding="utf-8"))
    wide = cells.wide_outputs(nb)
    assert not wide, f"{notebook}: printed lines (cell, length, start) wider than {cells.OUTPUT_WIDTH}: {wide}"


def test_no_page_displays_a_stray_verdict_path_or_artist_and_papermill_cell_is_removed(book):
    from booktools import cells

    report, out, _ = book
    for path in sorted((report.site / "notebooks").glob("*.ipynb")):
        nb = json.loads(path.read_text(encoding="utf-8"))
        assert cells.stray_displays(nb) == [], path.name
        for cell in nb["cells"]:
            if "injected-parameters" in cell["metadata"].get("tags", []):
                assert "remove-cell" in cell["metadata"]["tags"], path.name
    # on the page: no injected "# Parameters" cell, and the folded cells folded
    page = (out / "_build" / "html" / "notebooks" / "ch05_standard.html").read_text()
    assert "tag_injected-parameters" not in page and "tag_hide-input" in page


def test_no_glued_value_reads_as_a_numpy_repr(book):
    # {glue:text} prints a value's repr: a numpy scalar glued as it is reads "np.int64(3)" in a sentence
    report, _, _ = book
    numpy_repr = re.compile(r"\bnp\.[A-Za-z_]+\d*\(|\barray\(|\bnp\.(True|False)_")
    found = []
    for path in sorted((report.site / "notebooks").glob("*.ipynb")):
        for cell in json.loads(path.read_text(encoding="utf-8"))["cells"]:
            for out in cell.get("outputs", []):
                name = out.get("metadata", {}).get("scrapbook", {}).get("name")
                text = out.get("data", {}).get("application/papermill.record/text/plain", "")
                if name and numpy_repr.search(text):
                    found.append(f"{path.stem}: {name} = {text[:60]}")
    assert found == [], found


# --- the build fails when it should -------------------------------------------------


def fake_repo(tmp_path, notebooks, pages=None):
    root = tmp_path / "repo"
    (root / "notebooks").mkdir(parents=True)
    (root / "book").mkdir()
    shutil.copy(ROOT / "book" / "references.bib", root / "book" / "references.bib")
    (root / "_config.yml").write_text(
        "title: t\nexecute:\n  execute_notebooks: 'off'\nbibtex_bibfiles:\n  - book/references.bib\n"
        "sphinx:\n  config:\n    nb_render_markdown_format: myst\n    nb_output_stderr: warn\n"
    )
    chapters = "".join(f"  - file: notebooks/{name}\n" for name in notebooks)
    (root / "_toc.yml").write_text(f"format: jb-book\nroot: book/index\nchapters:\n{chapters}")
    (root / "book" / "index.md").write_text((pages or {}).get("index", "# Index\n\nHello.\n"))
    for name, sources in notebooks.items():
        nb = nbformat.v4.new_notebook()
        nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
        nb.cells = [nbformat.v4.new_markdown_cell(f"# {name}")] + [nbformat.v4.new_code_cell(s) for s in sources]
        nbformat.write(nb, root / "notebooks" / f"{name}.ipynb")
    return root


def test_a_raising_cell_fails_the_build_and_names_the_cell(tmp_path):
    root = fake_repo(tmp_path, {"good": ["x = 1"], "bad": ["y = 2", "raise ValueError('boom')"]})
    # the cell is named by its position in the executed notebook (title, y = 2, raise: the third)
    with pytest.raises(build.BuildError,
                       match=r"bad.ipynb: cell 3 \(position in the executed notebook\) raised ValueError: boom"):
        build.build_book(root=root, out=tmp_path, html=False, log=lambda *a: None)
    manifest = json.loads((tmp_path / "_build" / "figure-manifest.json").read_text())
    assert [n["error"] is None for n in manifest["notebooks"]] == [False, True]  # sorted: bad, good


def test_a_figure_not_written_by_the_run_fails_the_build(tmp_path):
    show_old = "from IPython.display import Markdown\nMarkdown('![old](../figures/fig-2-1a.png)')"
    root = fake_repo(tmp_path, {"stale": [show_old]})
    with pytest.raises(build.BuildError, match="fig-2-1a.png is shown in the book but was not written by this run"):
        build.build_book(root=root, out=tmp_path, html=False, log=lambda *a: None)


def test_a_notebook_that_stops_drawing_its_thesis_figures_fails(tmp_path):
    root = fake_repo(tmp_path, {"ch02_intuition": ["x = 1"]})
    with pytest.raises(build.BuildError, match=r"Fig. 2.5c \(fig-2-5c.png\) was not written by notebook ch02_intuition"):
        build.build_book(root=root, out=tmp_path, html=False, log=lambda *a: None)


def test_a_sphinx_warning_fails_the_build(tmp_path):
    root = fake_repo(tmp_path, {"fine": ["x = 1"]}, pages={"index": "# Index\n\nSee {doc}`no-such-page`.\n"})
    with pytest.raises(build.BuildError, match="(?s)jupyter-book build failed.*unknown document: 'no-such-page'"):
        build.build_book(root=root, out=tmp_path, log=lambda *a: None)


def test_stderr_in_a_cell_fails_the_build(tmp_path):
    root = fake_repo(tmp_path, {"noisy": ["import sys\nprint('oops', file=sys.stderr)"]})
    with pytest.raises(build.BuildError, match="(?s)jupyter-book build failed.*stderr was found in the cell outputs"):
        build.build_book(root=root, out=tmp_path, log=lambda *a: None)


def test_stream_chunks_are_merged(tmp_path):
    root = fake_repo(tmp_path, {"chunks": ["import sys, time\nfor i in range(3):\n    print(i, flush=True)\n    time.sleep(0.6)"]})
    report = build.build_book(root=root, out=tmp_path, html=False, log=lambda *a: None)
    nb = nbformat.read(report.site / "notebooks" / "chunks.ipynb", as_version=4)
    (out,) = nb.cells[1].outputs
    assert out.output_type == "stream" and out.text == "0\n1\n2\n"


def test_unknown_notebook_in_only_is_an_error(tmp_path):
    root = fake_repo(tmp_path, {"a": ["x = 1"]})
    with pytest.raises(build.BuildError, match=r"no notebook named \['b'\]"):
        build.build_book(root=root, out=tmp_path, only=["b"], html=False, log=lambda *a: None)


def test_parameters_reach_only_notebooks_that_declare_them(tmp_path):
    root = fake_repo(tmp_path, {"a": ["x = 1"], "b": ["y = 1"]})
    for name, var, want in (("a", "x", 5), ("b", "y", 2)):
        nb = nbformat.read(root / "notebooks" / f"{name}.ipynb", as_version=4)
        nb.cells[1].metadata["tags"] = ["parameters"]
        nb.cells.append(nbformat.v4.new_code_cell(f"assert {var} == {want}, {var}"))
        nbformat.write(nb, root / "notebooks" / f"{name}.ipynb")
    report = build.build_book(root=root, out=tmp_path, parameters={"x": 5, "y": 2}, html=False, log=lambda *a: None)
    assert [r.parameters for r in report.notebooks] == [{"x": 5}, {"y": 2}]


def test_a_parameter_no_notebook_declares_stops_the_build(tmp_path):
    root = fake_repo(tmp_path, {"a": ["seed = 1"]})
    nb = nbformat.read(root / "notebooks" / "a.ipynb", as_version=4)
    nb.cells[1].metadata["tags"] = ["parameters"]
    nbformat.write(nb, root / "notebooks" / "a.ipynb")
    with pytest.raises(build.BuildError, match=r"parameter seeed declared by none of the selected notebooks \(a\); "
                                               r"they declare: seed \(a\)"):
        build.build_book(root=root, out=tmp_path, parameters={"seeed": 3}, html=False, log=lambda *a: None)
    assert not (tmp_path / "_build" / "site" / "notebooks" / "a.ipynb").exists()   # nothing was executed


def test_a_failing_notebook_is_reported_once_not_by_its_missing_figures(tmp_path):
    # ch02_intuition owns Figs. 2.1a-2.5c in the registry; a raising cell must not list all of them
    root = fake_repo(tmp_path, {"ch02_intuition": ["raise RuntimeError('no data')"]})
    with pytest.raises(build.BuildError) as info:
        build.build_book(root=root, out=tmp_path, html=False, log=lambda *a: None)
    message = str(info.value)
    # named by its position (after the title cell), not its execution count [1]
    assert "ch02_intuition.ipynb: cell 2 (position in the executed notebook) raised RuntimeError: no data" in message
    assert "was not written" not in message and message.count("\n  - ") == 1


def test_downloads_page_offers_every_notebook_in_four_forms(book):
    _, out, _ = book
    html = out / "_build" / "html"
    page = (html / "book" / "downloads.html").read_text()
    downloads = html / "_downloads"
    for nb in sorted((ROOT / "notebooks").glob("*.ipynb")):
        assert f">{nb.stem}<" in page or f"{nb.stem}</span>" in page, f"{nb.stem} missing from the downloads page"
    files = {p.relative_to(downloads).parts[-1]: [] for p in downloads.rglob("*.ipynb")}
    for p in downloads.rglob("*.ipynb"):
        files[p.name].append(nbformat.read(p, as_version=4))
    # source (no outputs), executed (outputs), and for chapters with exercises student and teacher
    ch02 = files["ch02_intuition.ipynb"]
    assert len(ch02) == 4
    with_outputs = [nb for nb in ch02 if any(c.get("outputs") for c in nb.cells if c.cell_type == "code")]
    assert len(with_outputs) == 1
    sets = sorted(nb.metadata.get("ddfilter_lite", {}).get("export", {}).get("set", "-") for nb in ch02)
    assert sets == ["-", "-", "student", "teacher"]
    student = [nb for nb in ch02 if nb.metadata.get("ddfilter_lite", {}).get("export", {}).get("set") == "student"][0]
    assert "{solution-start}" not in "".join(c.source for c in student.cells)


def test_exercises_are_numbered_by_chapter_on_the_pages(book):
    import re

    _, out, _ = book
    found = 0
    for page in (out / "_build" / "html" / "notebooks").glob("*.html"):
        text = page.read_text()
        for chapter, n, shown in re.findall(r'id="ex-(\d+)-(\d+)">\s*<p class="admonition-title">'
                                            r'<span class="caption-number">Exercise ([\d.]+) </span>', text):
            assert shown == f"{chapter}.{n}", f"{page.name}: ex-{chapter}-{n} is titled Exercise {shown}"
            found += 1
        for chapter, n, shown in re.findall(r'href="#ex-(\d+)-(\d+)">\s*Exercise ([\d.]+)', text):
            assert shown == f"{chapter}.{n}", f"{page.name}: the solution of ex-{chapter}-{n} says Exercise {shown}"
    assert found >= 19


def test_key_equations_carry_thesis_numbers_and_are_linked(book):
    _, out, _ = book
    html = out / "_build" / "html" / "notebooks"
    ch03 = (html / "ch03_kalman.html").read_text()
    for label, tag in (("eq-3-1", r"\tag{3.1}"), ("eq-5-27", r"\tag{5.27}"), ("eq-6-18", r"\tag{6.18}")):
        assert f'id="{label}"' in ch03 and tag in ch03
    for page in ("ch02_intuition", "ch05_standard", "ch06_direct", "ch07_univariate"):
        assert 'href="ch03_kalman.html#eq-6-18"' in (html / f"{page}.html").read_text(), page


def test_notebooks_run_at_once_each_with_its_own_environment(tmp_path, monkeypatch):
    # three notebooks of about 1.5 s run three at a time: each sees its own name and run id, and
    # the build process's environment is left as it was; and BLAS on one thread in each kernel
    # although this process sets no thread count (./run's do; a build started otherwise gave the
    # kernels a BLAS thread per core: booktools.build.kernel_threads)
    for name in ONE_THREAD:
        monkeypatch.delenv(name, raising=False)
    cell = ("import os, time\nimport numpy\nfrom threadpoolctl import threadpool_info\ntime.sleep({s})\n"
            "print(os.environ['DDFILTER_NOTEBOOK'], os.environ['DDFILTER_RUN_ID'][:8], os.environ.get('MPLBACKEND'),\n"
            "      *sorted({{i['num_threads'] for i in threadpool_info() if i['user_api'] == 'blas'}}))")
    root = fake_repo(tmp_path, {"a": [cell.format(s=1.5)], "b": [cell.format(s=1.6)], "c": [cell.format(s=1.7)]})
    import threadpoolctl  # noqa: F401  (its import sets KMP_DUPLICATE_LIB_OK: before the snapshot, whatever ran first)

    before = dict(os.environ)
    report = build.build_book(root=root, out=tmp_path, html=False, log=lambda *a: None, jobs=3)
    assert dict(os.environ) == before
    assert [r.notebook for r in report.notebooks] == ["a", "b", "c"]     # in the order of the sources
    for name in "abc":
        nb = nbformat.read(report.site / "notebooks" / f"{name}.ipynb", as_version=4)
        assert nb.cells[1].outputs[0].text.split() == [name, report.run_id[:8], "module://matplotlib_inline.backend_inline",
                                                       "1"]
    total = sum(r.seconds for r in report.notebooks)
    assert report.jobs == 3 and report.notebook_seconds < total - 2    # they overlapped
    manifest = json.loads((tmp_path / "_build" / "figure-manifest.json").read_text())
    assert manifest["jobs"] == 3 and manifest["notebook_seconds"] == report.notebook_seconds
    # the next build starts the longest first, by this build's times
    sources = sorted((root / "notebooks").glob("*.ipynb"))
    by_time = sorted(report.notebooks, key=lambda r: -r.seconds)
    assert [s.stem for s in build.execution_order(sources, tmp_path / "_build")] == [r.notebook for r in by_time]
    # without a previous build, the notebooks that declare n_workers (Monte-Carlo studies) come first
    nb = nbformat.read(root / "notebooks" / "c.ipynb", as_version=4)
    nb.cells[1].source = "n_workers = 2\n" + nb.cells[1].source
    nb.cells[1].metadata["tags"] = ["parameters"]
    nbformat.write(nb, root / "notebooks" / "c.ipynb")
    assert [s.stem for s in build.execution_order(sources, tmp_path / "nothing")] == ["c", "a", "b"]
    # after a build of b alone, c (untimed, Monte-Carlo) still comes first and a (untimed) last
    partial = tmp_path / "partial"
    partial.mkdir()
    (partial / "figure-manifest.json").write_text(json.dumps({"notebooks": [{"notebook": "b", "seconds": 4.0}]}))
    assert [s.stem for s in build.execution_order(sources, partial)] == ["c", "b", "a"]
    with pytest.raises(ValueError, match="jobs must be an integer of at least 1"):
        build.build_book(root=root, out=tmp_path, html=False, log=lambda *a: None, jobs=0)


def test_the_run_report_gives_the_wall_time_and_the_sum():
    runs = [build.NotebookRun("a", 10.0, {}), build.NotebookRun("b", 30.0, {"seed": 7})]
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "report.md"
        build.write_run_report(path, runs, "0123456789", jobs=2, wall=31.5)
        text = path.read_text()
    assert "2 notebooks at a time" in text
    assert "| **all 2 notebooks**, from the first start to the last end | **31.5** | |" in text
    assert "| sum of the notebooks' own times | 40.0 | |" in text


def test_notebooks_run_at_once_split_the_cores(tmp_path):
    root = fake_repo(tmp_path, {"mc": ["n_workers = 2\nn_mc = 10"], "plain": ["x = 1"]})
    nb = nbformat.read(root / "notebooks" / "mc.ipynb", as_version=4)
    nb.cells[1].metadata["tags"] = ["parameters"]
    nbformat.write(nb, root / "notebooks" / "mc.ipynb")
    sources = sorted((root / "notebooks").glob("*.ipynb"))
    assert build.split_cores(sources, {}, 2, cores=2) == {"n_workers": 1}
    assert build.split_cores(sources, {"seed": 3}, 2, cores=8) == {"seed": 3, "n_workers": 4}
    assert build.split_cores(sources, {}, 3, cores=2) == {"n_workers": 1}
    assert build.split_cores(sources, {"n_workers": 2}, 2, cores=2) == {"n_workers": 2}   # the caller's choice
    assert build.split_cores(sources, {}, 1, cores=2) == {}                                # one at a time: defaults
    assert build.split_cores(sources[1:], {}, 2, cores=2) == {}                            # nobody declares it
    assert build.split_cores(sources[:1], {}, 2, cores=2) == {}                            # alone: its default
    report = build.build_book(root=root, out=tmp_path, html=False, log=lambda *a: None, jobs=2)
    assert [r.parameters for r in report.notebooks] == [{"n_workers": max(1, (os.cpu_count() or 1) // 2)}, {}]
