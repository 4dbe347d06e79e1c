"""Executing notebooks with papermill: what the build and the teacher's export share.

The build (:mod:`booktools.build`) and the export (:mod:`booktools.teaching`) both run
notebooks with papermill, give them only the parameters they declare, and parse
command-line parameter values the same way; the helpers live here so that neither of the
two imports the other.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

__all__ = ["repo_root", "declared_parameters", "check_parameters", "UnknownParameterError", "run_notebook",
           "parse_parameter_value", "merge_stream_outputs"]


class UnknownParameterError(ValueError):
    """A parameter was given that none of the selected notebooks declares (a typo, most often)."""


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


def check_parameters(sources, parameters):
    """Raise :class:`UnknownParameterError` when a parameter is declared by none of ``sources``.

    A mistyped name (``seeed`` for ``seed``) would otherwise do nothing, silently. The
    message names the unknown parameters and every parameter the notebooks do declare.
    """
    import papermill as pm

    if not parameters:
        return
    declared = {}
    for src in sources:
        for name in pm.inspect_notebook(str(src)):
            declared.setdefault(name, []).append(Path(src).stem)
    unknown = sorted(set(parameters) - set(declared))
    if unknown:
        known = ", ".join(f"{name} ({', '.join(stems)})" for name, stems in sorted(declared.items())) or "none"
        raise UnknownParameterError(
            f"parameter{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} declared by none of the selected "
            f"notebooks ({', '.join(Path(s).stem for s in sources)}); they declare: {known}")


def run_notebook(src, dst, cwd, parameters=None):
    """Execute notebook ``src`` with papermill into ``dst``; ``None`` when it ran, else what went wrong.

    The kernel talks to papermill over local IPC sockets (files in Jupyter's runtime folder),
    not TCP ports: nothing listens on the network, and the kernel has no reason to warn that
    its traffic is unencrypted.
    """
    import papermill as pm
    from papermill.exceptions import PapermillExecutionError
    from traitlets.config import Config

    config = Config()
    config.KernelManager.transport = "ipc"
    try:
        # the sockets live in a folder of their own, removed afterwards (by default they land in cwd)
        with tempfile.TemporaryDirectory(prefix="ddfilter-kernel-") as sockets:
            config.KernelManager.ip = os.path.join(sockets, "kernel")
            pm.execute_notebook(str(src), str(dst), parameters=parameters or {}, kernel_name="python3", cwd=str(cwd),
                                progress_bar=False, config=config)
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
