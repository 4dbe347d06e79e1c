"""Executing notebooks with papermill: what the build and the teacher's export share.

The build (:mod:`booktools.build`) and the export (:mod:`booktools.teaching`) both run
notebooks with papermill, give them only the parameters they declare, and parse
command-line parameter values the same way; the helpers live here so that neither of the
two imports the other.
"""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["repo_root", "declared_parameters", "run_notebook", "parse_parameter_value", "merge_stream_outputs"]


def repo_root():
    """The repository checkout this package lives in."""
    return Path(__file__).resolve().parents[2]


def merge_stream_outputs(path):
    """Join consecutive stdout (or stderr) chunks of each cell into one output, in place.

    The kernel flushes a long-running cell's prints in several chunks; the book shows one
    block per cell instead of a stack of fragments.
    """
    import nbformat

    nb = nbformat.read(path, as_version=4)
    for cell in nb.cells:
        if cell.cell_type != "code":
            continue
        merged = []
        for out in cell.get("outputs", []):
            prev = merged[-1] if merged else None
            if (out.output_type == "stream" and prev is not None and prev.output_type == "stream"
                    and prev.name == out.name):
                prev.text += out.text
            else:
                merged.append(out)
        cell.outputs = merged
    nbformat.write(nb, path)


def declared_parameters(path, parameters):
    """The entries of ``parameters`` that notebook ``path`` declares in its ``parameters`` cell."""
    import papermill as pm

    declared = pm.inspect_notebook(str(path))
    return {k: v for k, v in (parameters or {}).items() if k in declared}


def run_notebook(src, dst, cwd, parameters=None):
    """Execute notebook ``src`` with papermill into ``dst``; ``None`` when it ran, else what went wrong."""
    import papermill as pm
    from papermill.exceptions import PapermillExecutionError

    try:
        pm.execute_notebook(str(src), str(dst), parameters=parameters or {}, kernel_name="python3", cwd=str(cwd),
                            progress_bar=False)
    except PapermillExecutionError as exc:
        return f"cell [{exc.exec_count}] raised {exc.ename}: {exc.evalue}"
    except Exception as exc:  # kernel death, bad notebook file, ...
        return f"could not be executed: {type(exc).__name__}: {exc}"
    return None


def parse_parameter_value(text):
    """A command-line parameter value: JSON when it parses (``7``, ``[1, 2]``, ``null``), else the text."""
    try:
        return json.loads(text)
    except json.JSONDecodeError:
        return text
