"""A downloaded notebook runs outside the repository with the book's wheel installed whole.

The wheel is installed with its ``book`` and ``cluster`` extras into a fresh virtual
environment in a temporary folder, far from the checkout, by pip with the project's pins
(environment.txt) as constraints, from the indexes pip is configured with (the same ones
``./run`` sets up ``.venv`` from; releases already in pip's cache are not downloaded again). Nothing of the project's own environment is visible in it (no
``--system-site-packages``, no path entry), so a dependency that the wheel does not declare
fails the notebooks run there; the test asserts where every import came from. The one
environment serves the whole module (its set-up, about a minute, dominates the file's time).
"""

import ast
import json
import os
import subprocess
import sys
import time
import tomllib
from importlib import metadata
from pathlib import Path

import nbformat
import pytest

from booktools import teaching
from booktools.build import build_wheel

ROOT = Path(__file__).resolve().parents[1]

_WHERE = """
import json, ddfilter_lite, booktools
from ddfilter_lite import thesis_data
print(json.dumps({"ddfilter_lite": ddfilter_lite.__file__, "booktools": booktools.__file__,
                  "data": str(thesis_data.data_dir()), "n_data": len(list(thesis_data.data_dir().glob("*.json"))),
                  "n_equations": len(list(thesis_data.data_dir().glob("equations/*.json"))),
                  "n_studies": len(list(thesis_data.data_dir().glob("studies/*.toml"))),
                  "n_coverage": len(list(thesis_data.data_dir().glob("claim_coverage/*.json")))}))
"""


def _pins():
    pins = {}
    for line in (ROOT / "environment.txt").read_text(encoding="utf-8").splitlines():
        if "==" in line and not line.startswith("#"):
            name, version = line.split("==")
            pins[name.strip().lower().replace("_", "-")] = version.strip()
    return pins


def _declared():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    return project["dependencies"], project["optional-dependencies"]


@pytest.fixture(scope="module")
def fresh_env(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("elsewhere")
    wheel = build_wheel(ROOT, tmp / "dist")
    env_dir = tmp / "venv"
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    py = env_dir / "bin" / "python"
    # the project's pip installs into the fresh environment (--python): no pip of its own is needed there.
    # --no-compile: the same files, and Python compiles what the notebooks import when they import it
    # (measured: 19 s against 33 s to install, 3.4 s more at the first import)
    proc = subprocess.run([sys.executable, "-m", "pip", "--python", str(py), "install", "-q",
                           "--disable-pip-version-check", "--no-compile",
                           "-c", str(ROOT / "environment.txt"), f"{wheel}[book,cluster,parquet]"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-3000:]
    print(f"fresh environment with the wheel and its extras installed in {time.perf_counter() - t0:.0f} s")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("DDFILTER_", "PYTHON", "VIRTUAL_ENV", "NUMBA_"))}
    env["PATH"] = f"{env_dir / 'bin'}:{env.get('PATH', '/usr/bin:/bin')}"
    env["JUPYTER_PATH"] = str(env_dir / "share" / "jupyter")
    env["OPENBLAS_NUM_THREADS"] = "1"
    subprocess.run([str(py), "-m", "ipykernel", "install", "--sys-prefix", "--name", "python3"], check=True,
                   capture_output=True, env=env)
    return py, env, tmp, wheel


def test_every_dependency_range_holds_the_pinned_version():
    from packaging.requirements import Requirement

    pins = _pins()
    base, extras = _declared()
    for text in base + [r for group in extras.values() for r in group]:
        req = Requirement(text)
        name = req.name.lower().replace("_", "-")
        assert name in pins, f"{text} of pyproject.toml is not pinned in environment.txt"
        assert req.specifier.contains(pins[name]), f"environment.txt pins {name}=={pins[name]}, outside {text}"


def test_every_third_party_import_of_the_package_is_a_base_dependency():
    from packaging.requirements import Requirement

    base, _ = _declared()
    declared = {Requirement(r).name.lower().replace("_", "-") for r in base}
    owners = metadata.packages_distributions()
    # imported only for a Dask scheduler (the cluster extra) or a Parquet export (the parquet extra); scs
    # only where installed (cvxpy brings it), for numeric_environment to see its BLAS whatever was imported first
    optional = {"distributed", "pyarrow", "scs"}
    stdlib = set(sys.stdlib_module_names)
    missing = set()
    for path in (ROOT / "ddfilter_lite").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else []
            for top in {n.split(".")[0] for n in names} - stdlib - {"ddfilter_lite", "__future__"} - optional:
                dists = {d.lower().replace("_", "-") for d in owners.get(top, [top])}
                if not dists & declared and not any(_required_by(d, declared) for d in dists):
                    missing.add(f"{top} ({path.relative_to(ROOT)})")
    assert not missing, f"imported by ddfilter_lite but not among pyproject's dependencies: {sorted(missing)}"


def _required_by(dist, declared):
    # a package that a declared dependency itself requires (llvmlite by numba) comes with it
    for parent in declared:
        for req in metadata.requires(parent) or []:
            if "extra ==" not in req and req.split(";")[0].split("[")[0].split("<")[0].split(">")[0].split("=")[0] \
                    .split("~")[0].split("!")[0].strip().lower().replace("_", "-") == dist:
                return True
    return False


def test_the_wheel_carries_the_package_and_the_data(fresh_env):
    py, env, tmp, wheel = fresh_env
    out = subprocess.run([str(py), "-c", _WHERE], capture_output=True, text=True, cwd=tmp, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    where = json.loads(out.stdout)
    venv = str(tmp / "venv")
    assert where["ddfilter_lite"].startswith(venv) and where["booktools"].startswith(venv), where
    assert where["data"].startswith(venv) and where["data"].endswith("ddfilter_lite/data"), where
    assert where["n_data"] == len(list((ROOT / "data").glob("*.json")))
    assert where["n_equations"] == len(list((ROOT / "data").glob("equations/*.json"))) > 0
    assert where["n_studies"] == len(list((ROOT / "data").glob("studies/*.toml"))) > 0   # ./run study's files
    assert where["n_coverage"] == len(list((ROOT / "data").glob("claim_coverage/*.json"))) > 0   # the ledger's coverage
    # no path inside the checkout (a path test, not a substring one: a temporary folder beside a
    # checkout at /tmp/q1, say /tmp/q1_bt, shares its prefix)
    inside = [k for k in ("ddfilter_lite", "booktools", "data") if Path(where[k]).resolve().is_relative_to(ROOT)]
    assert not inside, {k: where[k] for k in inside}


@pytest.mark.parametrize("which", ["student", "teacher"])
def test_a_downloaded_notebook_runs_in_the_fresh_environment(fresh_env, which):
    py, env, tmp, wheel = fresh_env
    work = tmp / which
    report = teaching.export_notebooks(work, ["ch01_history"], parameters={})
    path = work / which / "ch01_history.ipynb"
    nb = nbformat.read(path, as_version=4)
    assert wheel.name in nb.cells[0].source and "pip install" in nb.cells[0].source
    # a last cell tells where the kernel found the package and the data
    nb.cells.append(nbformat.v4.new_code_cell(_WHERE))
    nbformat.write(nb, path)
    proc = subprocess.run([str(py), "-m", "papermill", str(path), str(work / "out.ipynb"), "-k", "python3",
                           "--cwd", str(work)], capture_output=True, text=True, cwd=work, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    executed = nbformat.read(work / "out.ipynb", as_version=4)
    assert not any(o.get("output_type") == "error" for c in executed.cells for o in c.get("outputs", []))
    where = json.loads(executed.cells[-1].outputs[0].text)
    assert all(where[k].startswith(str(tmp / "venv")) for k in ("ddfilter_lite", "booktools", "data")), where
    assert report.exercises["ch01_history"]


_BEYOND = {"n_mc": 10, "sizes": [200, 400], "n_mc_sweep": 8, "n_workers": 1}


@pytest.mark.parametrize(("stem", "parameters"), [("ch02_intuition", {"n_readings": 500}),
                                                    ("beyond_estimate_b", _BEYOND)])
def test_a_downloaded_source_notebook_runs_with_papermill_in_the_fresh_environment(fresh_env, stem, parameters):
    py, env, tmp, wheel = fresh_env
    work = tmp / f"downloaded-{stem}"
    work.mkdir()
    nb = nbformat.read(ROOT / "notebooks" / f"{stem}.ipynb", as_version=4)
    nb.cells.insert(0, nbformat.v4.new_markdown_cell(teaching.install_note()))
    assert f'pip install "{wheel.name}[book]"' in nb.cells[0].source
    nb.cells.append(nbformat.v4.new_code_cell(_WHERE))
    nbformat.write(nb, work / f"{stem}.ipynb")
    (work / "params.json").write_text(json.dumps({**parameters, "results_dir": str(work / "results")}
                                                 if "n_mc" in parameters else parameters))
    t0 = time.perf_counter()
    proc = subprocess.run([str(py), "-m", "papermill", f"{stem}.ipynb", "out.ipynb", "-k", "python3",
                           "-f", "params.json", "--cwd", str(work)], capture_output=True, text=True, cwd=work, env=env)
    assert proc.returncode == 0, proc.stderr[-3000:]
    print(f"{stem} ran in the fresh environment in {time.perf_counter() - t0:.0f} s")
    executed = nbformat.read(work / "out.ipynb", as_version=4)
    assert not any(o.get("output_type") == "error" for c in executed.cells for o in c.get("outputs", []))
    where = json.loads(executed.cells[-1].outputs[0].text)
    assert all(where[k].startswith(str(tmp / "venv")) for k in ("ddfilter_lite", "booktools", "data")), where


def test_every_package_folder_is_in_the_wheel():
    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"]["packages"])
    found = {".".join(p.parent.relative_to(ROOT).parts) for p in (ROOT / "ddfilter_lite").rglob("__init__.py")}
    found |= {".".join(("booktools",) + p.parent.relative_to(ROOT / "book" / "booktools").parts)
              for p in (ROOT / "book" / "booktools").rglob("__init__.py")}
    assert found <= listed, f"packages missing from [tool.setuptools] packages: {sorted(found - listed)}"


def test_every_data_file_is_in_the_wheel():
    """Every file under data/ matches a package-data pattern, so a new data folder cannot be left out of the wheel."""
    patterns = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["tool"]["setuptools"][
        "package-data"]["ddfilter_lite.data"]
    data = ROOT / "data"
    files = {p.relative_to(data).as_posix() for p in data.rglob("*") if p.is_file()}
    carried = {p.relative_to(data).as_posix() for pattern in patterns for p in data.glob(pattern) if p.is_file()}
    assert files <= carried, f"data files no package-data pattern carries into the wheel: {sorted(files - carried)}"
