"""A downloaded notebook runs outside the repository with the book's wheel installed.

The wheel is installed into a fresh virtual environment in a temporary folder, far from the
checkout; ``ddfilter_lite``, ``booktools`` and the thesis data then come from that
environment only. The third-party packages (numpy, scipy, papermill, ...) are taken from the
project's pinned environment through a path entry, which adds their folder to ``sys.path``
without running its ``.pth`` files, so the checkout's editable install stays invisible:
the test asserts where every import came from.
"""

import json
import os
import site
import subprocess
import sys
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
                  "data": str(thesis_data.data_dir()), "n_data": len(list(thesis_data.data_dir().glob("*.json")))}))
"""


@pytest.fixture(scope="module")
def fresh_env(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("elsewhere")
    wheel = build_wheel(ROOT, tmp / "dist")
    env_dir = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], check=True)
    py = env_dir / "bin" / "python"
    fresh_site = Path(subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
                                     capture_output=True, text=True, check=True).stdout.strip())
    # install the wheel alone into the fresh environment's site-packages
    proc = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--disable-pip-version-check", "-q",
                           "--target", str(fresh_site), str(wheel)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    (fresh_site / "zz_third_party.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    env = {k: v for k, v in os.environ.items() if not k.startswith(("DDFILTER_", "PYTHON", "VIRTUAL_ENV"))}
    env["PATH"] = f"{env_dir / 'bin'}:{env.get('PATH', '/usr/bin:/bin')}"
    env["JUPYTER_PATH"] = str(env_dir / "share" / "jupyter")
    subprocess.run([str(py), "-m", "ipykernel", "install", "--sys-prefix", "--name", "python3"], check=True,
                   capture_output=True, env=env)
    return py, env, tmp, wheel


def test_the_wheel_carries_the_package_and_the_data(fresh_env):
    py, env, tmp, wheel = fresh_env
    out = subprocess.run([str(py), "-c", _WHERE], capture_output=True, text=True, cwd=tmp, env=env, check=True)
    where = json.loads(out.stdout)
    venv = str(tmp / "venv")
    assert where["ddfilter_lite"].startswith(venv) and where["booktools"].startswith(venv), where
    assert where["data"].startswith(venv) and where["data"].endswith("ddfilter_lite/data"), where
    assert where["n_data"] == len(list((ROOT / "data").glob("*.json")))
    assert str(ROOT) not in out.stdout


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
