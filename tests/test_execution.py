"""Executing notebooks: the kernel's transport, and parameters checked before anything runs."""

import subprocess
import sys

import nbformat
import pytest

from booktools import execution, teaching

WARNING = "without encryption"

_RUN = """
import sys
import nbformat
from traitlets.config import Config
import papermill as pm
from booktools import execution
nb = nbformat.v4.new_notebook()
nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
nb.cells = [nbformat.v4.new_code_cell("print(6 * 7)")]
nbformat.write(nb, sys.argv[1] + "/in.ipynb")
if sys.argv[2] == "book":
    error = execution.run_notebook(sys.argv[1] + "/in.ipynb", sys.argv[1] + "/out.ipynb", sys.argv[1])
    assert error is None, error
else:   # papermill's default: a TCP kernel
    pm.execute_notebook(sys.argv[1] + "/in.ipynb", sys.argv[1] + "/out.ipynb", kernel_name="python3",
                        progress_bar=False)
print(nbformat.read(sys.argv[1] + "/out.ipynb", 4).cells[0].outputs[0].text, end="")
"""


@pytest.mark.parametrize("how", ["book", "tcp"])
def test_the_book_starts_kernels_that_do_not_warn(tmp_path, how):
    proc = subprocess.run([sys.executable, "-c", _RUN, str(tmp_path), how], capture_output=True, text=True,
                          cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip().endswith("42")
    if how == "book":
        assert WARNING not in proc.stderr, proc.stderr
    else:   # the control: a kernel over TCP does print the warning, so the test above can fail
        assert WARNING in proc.stderr


def _notebook(path, source, parameters=True):
    nb = nbformat.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3", "language": "python"}
    cell = nbformat.v4.new_code_cell(source)
    if parameters:
        cell.metadata["tags"] = ["parameters"]
    nb.cells = [cell]
    nbformat.write(nb, path)
    return path


def test_check_parameters_names_the_typo_and_what_is_declared(tmp_path):
    a = _notebook(tmp_path / "a.ipynb", "seed = 1\nn_mc = 10")
    b = _notebook(tmp_path / "b.ipynb", "seed = 2")
    execution.check_parameters([a, b], {"seed": 3, "n_mc": 5})      # declared by a, or both: fine
    with pytest.raises(execution.UnknownParameterError) as info:
        execution.check_parameters([a, b], {"seeed": 3, "nmc": 5, "seed": 1})
    assert str(info.value) == ("parameters nmc, seeed declared by none of the selected notebooks (a, b); "
                               "they declare: n_mc (a), seed (a, b)")
    execution.check_parameters([a], None)


def test_the_export_refuses_a_mistyped_parameter(tmp_path):
    src = tmp_path / "src"
    src.mkdir()
    _notebook(src / "n.ipynb", "seed = 1")
    with pytest.raises(execution.UnknownParameterError, match="seeed"):
        teaching.export_notebooks(tmp_path / "out", ["n"], source_dir=src, parameters={"seeed": 7})
    assert not (tmp_path / "out" / "student" / "n.ipynb").exists()


def test_kernels_are_not_interrupted_on_their_way_out(monkeypatch):
    # jupyter_client sends SIGINT before every shutdown request; the book's kernel manager skips it
    # once the kernel is shutting down (the notebook has ended), and interrupts as usual otherwise
    import asyncio

    from jupyter_client.manager import KernelManager

    calls = []

    async def interrupt(self):
        calls.append(self.shutting_down)

    monkeypatch.setattr(KernelManager, "_async_interrupt_kernel", interrupt)
    km = execution.EnvKernelManager()
    km.shutting_down = False
    asyncio.run(km._async_interrupt_kernel())
    km.shutting_down = True
    asyncio.run(km._async_interrupt_kernel())
    assert calls == [False]
