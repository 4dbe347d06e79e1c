"""The package's shape: two layers with one direction, no import cycles, a complete index, ruff.

The science package ``ddfilter_lite`` must import nothing of the book (``booktools``,
papermill, nbformat, jupyter-book, playwright); the tooling imports the science. The
Monte-Carlo fingerprint covers the science modules and the experiment data only, so an edit
of the tooling (or of the claims' text) reuses stored replicas and an edit of a science module
or of the experiment data discards them.
"""

import ast
import importlib
import json
import pkgutil
import re
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

import booktools
import ddfilter_lite

ROOT = Path(__file__).resolve().parents[1]
BOOK_ONLY = ("booktools", "papermill", "nbformat", "nbclient", "jupyter_book", "playwright", "sphinx", "myst_nb",
             "IPython", "matplotlib")


def _modules(package):
    return sorted(m.name for m in pkgutil.walk_packages(package.__path__, package.__name__ + "."))


def _imports(path, package_of):
    """Every module ``path`` imports (module level and inside functions), absolute names."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package_of.split(".")[: len(package_of.split(".")) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            out.add(mod)
            out.update(f"{mod}.{a.name}" for a in node.names)
    return out


def _graph():
    graph = {}
    for package in (ddfilter_lite, booktools):
        names = [package.__name__] + _modules(package)
        for name in names:
            spec = importlib.util.find_spec(name)
            path = Path(spec.origin)
            pkg = name if path.name == "__init__.py" else name.rsplit(".", 1)[0]
            graph[name] = _imports(path, pkg)
    known = set(graph)
    return {k: {m for m in v if m in known and m != k} for k, v in graph.items()}


def test_importing_the_science_loads_nothing_of_the_book():
    code = ("import sys, importlib, pkgutil, ddfilter_lite\n"
            "for m in pkgutil.walk_packages(ddfilter_lite.__path__, 'ddfilter_lite.'):\n"
            "    importlib.import_module(m.name)\n"
            f"bad = sorted(m for m in sys.modules if m.split('.')[0] in {BOOK_ONLY!r})\n"
            "print(bad)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert proc.stdout.strip() == "[]", f"the science package loads book tooling: {proc.stdout}"


def test_the_science_never_imports_the_tooling():
    for name, deps in _graph().items():
        if name.startswith("ddfilter_lite"):
            assert not any(d.startswith("booktools") for d in deps), f"{name} imports {sorted(deps)}"


def find_cycle(edges):
    """One import cycle of the graph ``edges`` (module -> modules it imports) as a list, or None.

    A package imports its own submodules to re-export them, and a submodule's
    ``from package import x`` goes through the package: those edges between a package and
    what it contains are not cycles of concepts and are skipped.
    """
    edges = {k: {d for d in v if not k.startswith(d + ".") and not d.startswith(k + ".")} for k, v in edges.items()}
    state, stack = {}, []

    def visit(n):
        state[n] = "open"
        stack.append(n)
        for d in sorted(edges.get(n, ())):
            if state.get(d) == "open":
                return stack[stack.index(d):] + [d]
            if d not in state:
                found = visit(d)
                if found:
                    return found
        stack.pop()
        state[n] = "done"
        return None

    for n in sorted(edges):
        if n not in state:
            found = visit(n)
            if found:
                return found
    return None


def test_no_import_cycles():
    cycle = find_cycle(_graph())
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_a_hidden_cycle(tmp_path):
    # the old build <-> teaching cycle was hidden in a function-local import: it must be found
    (tmp_path / "build.py").write_text("def f():\n    from tools import teaching\n")
    (tmp_path / "teaching.py").write_text("from tools.build import g\n")
    edges = {"tools.build": _imports(tmp_path / "build.py", "tools") & {"tools.teaching"},
             "tools.teaching": _imports(tmp_path / "teaching.py", "tools") & {"tools.build"}}
    assert find_cycle(edges) == ["tools.build", "tools.teaching", "tools.build"]
    assert find_cycle({"p": {"p.a"}, "p.a": {"p"}, "p.b": {"p.a"}}) is None


@pytest.mark.parametrize("package", [ddfilter_lite, booktools])
def test_the_package_index_lists_every_module(package):
    listed = set(re.findall(r":mod:`~?([\w.]+)`", package.__doc__))
    for sub in _modules(package):
        mod = importlib.import_module(sub)
        if hasattr(mod, "__path__"):   # a subpackage lists its own modules
            listed |= set(re.findall(r":mod:`~?([\w.]+)`", mod.__doc__ or ""))
    missing = set(_modules(package)) - listed
    assert not missing, f"{package.__name__}'s docstring does not list {sorted(missing)}"
    stale = {m for m in listed if m.startswith(package.__name__ + ".")} - set(_modules(package))
    assert not stale, f"{package.__name__}'s docstring lists modules that do not exist: {sorted(stale)}"


def test_every_public_name_is_re_exported_at_the_top():
    # thesis_data's load() and data_dir() keep their module's name: ddfilter_lite.thesis_data.load;
    # a private module's names (the validators of ddfilter_lite._checks) stay private
    for sub in _modules(ddfilter_lite):
        mod = importlib.import_module(sub)
        if hasattr(mod, "__path__") or sub == "ddfilter_lite.thesis_data" or sub.rsplit(".", 1)[-1].startswith("_"):
            continue  # private modules (ddfilter_lite._checks) are not re-exported
        for name in getattr(mod, "__all__", ()):
            assert getattr(ddfilter_lite, name, None) is getattr(mod, name), f"ddfilter_lite.{name} is not {sub}.{name}"
    assert ddfilter_lite.fit_oe is importlib.import_module("ddfilter_lite.direct.oe").fit_oe


def test_every_science_module_declares_all_with_real_names():
    for sub in _modules(ddfilter_lite):
        mod = importlib.import_module(sub)
        assert hasattr(mod, "__all__"), f"{sub} has no __all__"
        for name in mod.__all__:
            assert hasattr(mod, name), f"{sub}.__all__ names {name}, which it does not define"


def test_ruff_passes():
    proc = subprocess.run([str(Path(sys.executable).with_name("ruff")), "check", "--no-cache", "."], cwd=ROOT,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr


# -- the Monte-Carlo fingerprint covers the science, not the tooling -------------------------------------------------

_RUN = """
import dataclasses, json, sys
from ddfilter_lite.comparison.experiments import univariate_experiment
from ddfilter_lite.comparison.montecarlo import run_experiment
import ddfilter_lite
spec = dataclasses.replace(univariate_experiment("E1", n_id=200), n_vl=100)
res = run_experiment(spec, 3, seed=11, results_dir=sys.argv[1], chunk_size=3, progress=True,
                     solutions=("Baseline", "Standard QR"))
print(json.dumps({"package": ddfilter_lite.__file__, "fit": res.fit("Standard QR").tolist()}))
"""


def _copy_tree(dst):
    for part in ("ddfilter_lite", "book/booktools", "data"):
        shutil.copytree(ROOT / part, dst / part, ignore=shutil.ignore_patterns("__pycache__"))


def _run_in(tree, results):
    # the copy is first on the path, so its ddfilter_lite (and its data/) is the one imported
    env = {"PYTHONPATH": f"{tree}{':'}{tree / 'book'}", "PATH": "/usr/bin:/bin", "PYTHONDONTWRITEBYTECODE": "1",
           # what is tested is which stored results a run reuses, not the numbers: the kernels run as
           # Python (a copy of the package at another path would otherwise compile them all anew)
           "NUMBA_DISABLE_JIT": "1"}
    proc = subprocess.run([sys.executable, "-c", _RUN, str(results)], capture_output=True, text=True, env=env,
                          cwd=tree)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout.strip().splitlines()[-1])
    assert out["package"].startswith(str(tree)), out["package"]
    return proc.stdout, sorted(p.name for p in results.iterdir())


def test_the_fingerprint_covers_the_science_not_the_tooling(tmp_path):
    tree, results = tmp_path / "tree", tmp_path / "results"
    _copy_tree(tree)
    out, folders = _run_in(tree, results)
    assert "resuming" not in out and len(folders) == 1
    # an edit of the tooling (the site check, a docstring of the export): the replicas are reused
    for f in ("book/booktools/sitecheck.py", "book/booktools/teaching.py"):
        path = tree / f
        path.write_text(path.read_text() + "\n# an edit of the tooling\n")
    out, after_tooling = _run_in(tree, results)
    assert after_tooling == folders and "resuming, 3 of 3 replicas already stored" in out
    # an edit of what only judges or describes stored numbers (the claims' rules, the wording of a claim in
    # data/claims.json, a caption in data/thesis_figures.json): reused as well
    path = tree / "ddfilter_lite" / "claims" / "rules.py"
    path.write_text(path.read_text() + "\n# an edit of a rule's docstring\n")
    for name, key, field in (("claims.json", "claims", "claim"), ("thesis_figures.json", "figures", "caption")):
        _edit_json(tree / "data" / name, lambda d, key=key, field=field: d[key][0].update(
            {field: d[key][0][field] + " (reworded)"}))
    out, after_rules = _run_in(tree, results)
    assert after_rules == folders and "resuming" in out
    # an edit of the experiment data, even one that leaves E1's arrays as they were (E6's N_ID): not reused
    _edit_json(tree / "data" / "ch07_univariate.json", lambda d: d["experiments"]["E6"].update({"N_ID": 250}))
    out, after_data = _run_in(tree, results)
    assert "resuming" not in out and len(after_data) == 2 and folders[0] in after_data
    # an edit of a science module, even a comment: the stored replicas are not reused
    path = tree / "ddfilter_lite" / "direct" / "residuals.py"
    path.write_text(path.read_text() + "\n# an edit of the science\n")
    out, after_science = _run_in(tree, results)
    assert "resuming" not in out and len(after_science) == 3 and set(after_data) < set(after_science)


def _edit_json(path, change):
    data = json.loads(path.read_text(encoding="utf-8"))
    change(data)
    path.write_text(json.dumps(data, indent=2, ensure_ascii=False) + "\n", encoding="utf-8")


def _documented_twice(modules):
    """The names that two modules' ``__all__`` list for one object (a list, a tuple, a dict), or that a module lists for another's function or
    class under that object's own name: the reference (autodoc ``:members:`` follows ``__all__``) would document
    them twice. An alias under another name (``ExperimentResults = Results``) is its own entry."""
    seen, twice = {}, []
    for sub, mod in modules:
        for name in getattr(mod, "__all__", ()):
            obj = getattr(mod, name)
            if isinstance(obj, type | types.FunctionType):
                if obj.__module__ != sub and obj.__name__ == name:
                    twice.append(f"{sub}.{name} (defined in {obj.__module__})")
            elif not isinstance(obj, int | float | str | type(None)):
                if id(obj) in seen:
                    twice.append(f"{sub}.{name} (also {seen[id(obj)]})")
                seen[id(obj)] = f"{sub}.{name}"
    return twice


def test_no_name_is_documented_twice_in_the_reference():
    modules = [(sub, importlib.import_module(sub)) for sub in _modules(ddfilter_lite)]
    modules = [(sub, mod) for sub, mod in modules if not hasattr(mod, "__path__")]   # the reference documents modules
    assert _documented_twice(modules) == []
    # the check finds a re-export, and a shared object, and lets an alias under another name pass
    fake = types.ModuleType("p.b")
    fake.__all__ = ["solve_filter_dare", "SHARED", "Alias"]
    fake.solve_filter_dare = ddfilter_lite.solve_filter_dare
    fake.SHARED = ddfilter_lite.engine.environment.NOT_IN_REPLICAS
    fake.Alias = ddfilter_lite.engine.results.Results
    found = _documented_twice([("ddfilter_lite.engine.environment", ddfilter_lite.engine.environment), ("p.b", fake)])
    assert found == ["p.b.solve_filter_dare (defined in ddfilter_lite.foundations.riccati)",
                     "p.b.SHARED (also ddfilter_lite.engine.environment.NOT_IN_REPLICAS)"]


def test_the_readme_architecture_matches_the_tree():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    section = readme[readme.index("## Architecture"):]
    section = section[: section.index("\n## ", 4)] if "\n## " in section[4:] else section
    block = section[section.index("```"):section.index("```", section.index("```") + 3)]
    subpackages = {m.split(".")[1] for m in _modules(ddfilter_lite) if hasattr(importlib.import_module(m), "__path__")}
    named = set(re.findall(r"^\s+(\w+)/", block, flags=re.M))
    assert named == subpackages, f"README names {sorted(named)}; the package has {sorted(subpackages)}"
    for mod in _modules(booktools):
        short = mod.split(".")[1]
        assert re.search(rf"\b{short}\b", block), f"README's architecture does not mention booktools.{short}"
    layout = readme[readme.index("## Layout"):readme.index("## Architecture")]
    for path in _named_paths(layout + section):
        assert _exists(path), f"README names {path}, which does not exist (in the repository or the package)"
    # the layout table names every top-level entry of the repository (README.md itself and .gitignore aside)
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    top = {line.split("/")[0] for line in tracked.splitlines()} - {"README.md", ".gitignore"}
    rows = {name.split("/")[0] for cell in re.findall(r"^\| (.+?) \|", layout, flags=re.M)
            for name in re.findall(r"`([^`]+)`", cell)}
    assert top <= rows, f"README's layout table does not list {sorted(top - rows)}"


_EXTENSIONS = (".py", ".json", ".yml", ".toml", ".txt", ".md", ".ipynb")


def _named_paths(text):
    """The backquoted names in ``text`` that are paths: with a ``/`` or a file extension, not build outputs
    (``_build/``), commands (``./run``) or placeholders (``<module>``)."""
    out = []
    for name in re.findall(r"`([^`\s]+)`", text):
        if not ("/" in name or name.endswith(_EXTENSIONS)) or name.startswith(("_build/", "./", "/")) or "<" in name:
            continue
        out.append(name.replace("chNN", "ch01"))
    return out


def _exists(path):
    """``path`` (a glob allowed) exists from the top of the repository or, for a package-relative path such as
    ``comparison/experiments.py``, inside ``ddfilter_lite``."""
    return any(any(base.glob(path.rstrip("/"))) for base in (ROOT, ROOT / "ddfilter_lite"))


def test_the_readme_path_check_rejects_a_missing_path():
    assert _named_paths("`data/*.json`, `standard/`, `_build/claims.json`, `./run test`, `show_figure`, "
                        "`tests/test_<module>.py`, `book/booktools/chapters/chNN.py`, `_toc.yml`") == \
        ["data/*.json", "standard/", "book/booktools/chapters/ch01.py", "_toc.yml"]
    assert all(map(_exists, ["data/*.json", "standard/", "comparison/experiments.py", "_toc.yml", ".ci/run"]))
    assert not any(map(_exists, ["data/*.csv", "nonesuch/", "comparison/nonesuch.py", "_nonesuch.yml"]))


def test_the_table_of_contents_lists_every_reference_page_and_no_other():
    import yaml

    from booktools.reference import INDEX_PAGE, reference_pages

    def files(node):
        if isinstance(node, dict):
            yield from ([node["file"]] if "file" in node else [])
            for value in node.values():
                yield from files(value)
        elif isinstance(node, list):
            for item in node:
                yield from files(item)

    listed = [f for f in files(yaml.safe_load((ROOT / "_toc.yml").read_text())) if f == INDEX_PAGE or f.startswith(INDEX_PAGE + "_")]
    assert listed == list(reference_pages()), f"_toc.yml lists {listed}; the build writes {list(reference_pages())}"
    for page, text in reference_pages().items():
        assert not (ROOT / f"{page}.md").exists(), f"{page}.md is generated by the build and must not be committed"
        if page != INDEX_PAGE:
            assert text.count(".. automodule::") >= 1, f"{page} documents no module"


def test_every_public_name_has_a_docstring_and_the_reference_lists_every_module():
    import inspect

    from booktools.reference import reference_markdown

    documented = set(re.findall(r"\.\. automodule:: ([\w.]+)", reference_markdown()))
    for sub in _modules(ddfilter_lite):
        mod = importlib.import_module(sub)
        if hasattr(mod, "__path__") or sub.rsplit(".", 1)[-1].startswith("_"):
            continue
        assert sub in documented, f"the reference appendix does not document {sub}"
        for name in mod.__all__:
            obj = getattr(mod, name)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == sub:
                assert (obj.__doc__ or "").strip(), f"{sub}.{name} has no docstring"


def test_the_docstring_examples_run():
    import doctest

    failed, tried, where = 0, 0, []
    for sub in _modules(ddfilter_lite):
        mod = importlib.import_module(sub)
        result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE, verbose=False)
        failed, tried = failed + result.failed, tried + result.attempted
        where += [sub] if result.failed else []
    assert tried > 0 and failed == 0, f"{failed} of {tried} docstring examples failed, in {where} (doctest's report above)"


def test_every_public_function_and_class_has_an_example():
    """Each function and class a module of ddfilter_lite defines and lists in ``__all__`` shows a ``>>>`` example.

    Constants and data (anything neither a function nor a class) need none; names a module
    re-exports from another are checked where they are defined. The examples run in
    :func:`test_the_docstring_examples_run`.
    """
    import inspect

    checked, missing = 0, []
    for sub in _modules(ddfilter_lite):
        mod = importlib.import_module(sub)
        if hasattr(mod, "__path__") or sub.rsplit(".", 1)[-1].startswith("_"):
            continue
        for name in mod.__all__:
            obj = getattr(mod, name)
            if (inspect.isfunction(obj) or inspect.isclass(obj)) and obj.__module__ == sub:
                checked += 1
                if ">>>" not in (obj.__doc__ or ""):
                    missing.append(f"{sub}.{name}")
    assert checked > 0, "found no public function or class to check"
    assert not missing, (f"{len(missing)} of {checked} public functions and classes have no >>> example in their "
                         f"docstring (add an Examples section): {missing}")
