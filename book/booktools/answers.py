"""Graded answers: answer cells a grader can find, their values captured, the student's self-check.

An exercise's answer lives in named variables (or a function the student writes). The
solution's code cell that defines them carries the tag ``answer:ex-2-1`` and, in its
metadata, the specification of each answer::

    "metadata": {"tags": ["answer:ex-2-1"],
                 "ddfilter_lite": {"answers": {"best_g": {"tol": 0.02},
                                               "verdict": {},
                                               "lag": {"probe": [[0.4, 0.5, 0.2, 1.0]], "tol": 1e-9}}}}

* a number or an array is right within ``max(tol, rtol * |reference|)`` (``tol`` absolute,
  ``rtol`` relative, both default 0: exact); ``rtol`` is chosen from what different correct
  methods give (a mean removed or not, ``ddof`` 0 or 1), and ``convention`` states it in
  words (the student's feedback repeats it);
* ``weight`` (default 1) is the answer's share of its exercise's point;
* a string (a verdict) is right when it equals the reference, ignoring case and spaces;
* an answer with ``probe`` is a function: it is called with each argument list of ``probe``
  and its results are compared with those of the teacher's function.

:func:`capture` runs in the notebook's kernel (the grader inserts a cell calling it after each
answer cell) and displays the encoded values under :data:`CAPTURE_MIME`; :func:`is_right`
compares them outside the kernel. The student's self-check (:func:`self_check`) knows the
reference only as salted PBKDF2 digests of the reference quantized to steps of ``tol / 2``
(strings normalized first): it accepts a value within ``tol / 2`` of the reference, rejects one
farther than ``tol`` (the grader accepts up to ``tol``), and prints neither value. A digest of
a short verdict or a small integer can be inverted by trying values; the self-check hides the
answer from reading, and the grader never relies on it.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import re
import secrets
from pathlib import Path

__all__ = ["REFERENCE_TIMEOUT", "ANSWER_TAG", "SELF_CHECK_TAG", "CAPTURE_TAG", "CAPTURE_MIME", "answer_label", "answer_specs", "encode",
           "is_right", "capture", "capture_source", "self_check_source", "check_data", "self_check", "prepare", "captured",
           "cell_errors", "execute_captured", "error_text", "exercise_number", "fill_self_checks", "reference_path",
           "store_reference", "load_reference", "source_digest", "StaleReferenceError",
           "ReferenceIntegrityError", "tolerance"]

ANSWER_TAG = "answer:"
"""Prefix of the tag of an answer cell: ``answer:ex-2-1``."""
SELF_CHECK_TAG = "self-check"
"""Tag of the student's self-check cells (the grader removes them)."""
CAPTURE_TAG = "grader-capture"
"""Tag of the cells the grader inserts to read the answers."""
CAPTURE_MIME = "application/vnd.ddfilter-answers+json"
"""MIME type of the captured answers in a cell's outputs."""

REFERENCE_TIMEOUT = 1800
"""Seconds any one cell of the teacher's notebook may run while its answers are captured."""

_ITERATIONS = 20_000


def answer_label(cell):
    """The exercise label of an answer cell (``"ex-2-1"``), or None for any other cell."""
    for tag in cell.get("metadata", {}).get("tags", []):
        if tag.startswith(ANSWER_TAG):
            return tag[len(ANSWER_TAG):]
    return None


def answer_specs(cell):
    """The answers an answer cell defines: ``{name: {"tol": ..., "probe": ...}}`` (in order)."""
    specs = cell.get("metadata", {}).get("ddfilter_lite", {}).get("answers")
    if answer_label(cell) is not None and not specs:
        raise ValueError(f"answer cell {answer_label(cell)!r} has no metadata ddfilter_lite.answers naming its variables")
    return dict(specs or {})


def encode(value, spec=None):
    """``value`` as JSON data: numbers, strings, booleans, nested lists; ``{"missing": ...}`` when unset.

    With ``spec["probe"]``, ``value`` must be a function: the result is the list of its
    encoded results for each argument list of the probe.
    """
    import numpy as np

    spec = spec or {}
    if value is None or value is Ellipsis:
        return {"missing": "not answered"}
    if "probe" in spec:
        if not callable(value):
            return {"missing": f"expected a function, got {type(value).__name__}"}
        out = []
        for args in spec["probe"]:
            try:
                out.append(encode(value(*args)))
            except Exception as exc:  # the student's function raised
                out.append({"missing": f"raised {type(exc).__name__}: {exc}"})
        return out
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, str):
        return value
    if isinstance(value, (int, float, np.integer, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else {"nonfinite": repr(value)}
    if isinstance(value, dict):
        return {str(k): encode(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [encode(v) for v in (value.tolist() if isinstance(value, np.ndarray) else value)]
    return {"missing": f"cannot grade a {type(value).__name__}"}


def _normal(text):
    return " ".join(text.split()).casefold()


def tolerance(spec, reference):
    """The absolute tolerance of a number ``reference``: ``max(tol, rtol * |reference|)`` of ``spec``."""
    spec = spec or {}
    return max(float(spec.get("tol", 0.0)), float(spec.get("rtol", 0.0)) * abs(reference))


def is_right(student, reference, tol=0.0, rtol=0.0):
    """Whether encoded ``student`` matches encoded ``reference`` within ``max(tol, rtol * |reference|)``.

    ``tol`` is absolute, ``rtol`` relative to each number of the reference (a list is compared
    element by element, each against its own reference number).
    """
    if isinstance(reference, bool) or isinstance(student, bool):
        return isinstance(student, bool) and isinstance(reference, bool) and student == reference
    if isinstance(reference, float):
        bound = max(tol, rtol * abs(reference))
        return isinstance(student, float) and abs(student - reference) <= bound * (1 + 1e-9) + 1e-12
    if isinstance(reference, str):
        return isinstance(student, str) and _normal(student) == _normal(reference)
    if isinstance(reference, list):
        return (isinstance(student, list) and len(student) == len(reference)
                and all(is_right(s, r, tol, rtol) for s, r in zip(student, reference)))
    if isinstance(reference, dict) and "missing" not in reference:
        return (isinstance(student, dict) and set(student) == set(reference)
                and all(is_right(student[k], reference[k], tol, rtol) for k in reference))
    return student == reference and "missing" not in reference  # nonfinite values


def capture(label, namespace, specs):
    """Display the encoded answers ``specs`` of exercise ``label`` found in ``namespace`` (run in the kernel)."""
    from IPython.display import display

    values = {name: encode(namespace.get(name), spec) for name, spec in specs.items()}
    display({CAPTURE_MIME: {"label": label, "values": values}}, raw=True)


def capture_source(label, specs):
    """Source of the cell the grader inserts after answer cell ``label``."""
    return (f"import booktools.answers as _ddfilter_answers\n"
            f"_ddfilter_answers.capture({label!r}, globals(), {json.dumps(specs)})")


def self_check_source(label, data=None):
    """Source of the student's self-check cell; ``data`` from :func:`check_data` (None: not yet computed)."""
    if data is None:
        return (f"from booktools.answers import self_check\n"
                f"self_check({label!r}, globals(), None)  # the check data come with ./run export --execute")
    return f"from booktools.answers import self_check\nself_check({label!r}, globals(), {json.dumps(data)})"


def _digest(text, salt):
    return hashlib.pbkdf2_hmac("sha256", text.encode(), salt.encode(), _ITERATIONS).hex()[:24]


def _quantized(value, tol):
    """The candidate keys of an encoded scalar: the reference's key is one of the student's."""
    if isinstance(value, bool):
        return [f"b:{value}"]
    if isinstance(value, str):
        return [f"s:{_normal(value)}"]
    if isinstance(value, float):
        if tol <= 0:
            return [f"f:{value!r}"]
        q = round(value / (tol / 2))
        return [f"q:{q + d}" for d in (0, -1, 1)]
    return [f"x:{json.dumps(value, sort_keys=True)}"]


def _digests(reference, tol, salt):
    if isinstance(reference, list):
        return [_digests(r, tol, salt) for r in reference]
    return _digest(_quantized(reference, tol)[0], salt)


def check_data(references, specs):
    """The self-check data of one exercise: per answer a salt, its tolerance and digests of the reference."""
    data = {}
    for name, spec in specs.items():
        salt = secrets.token_hex(8)
        tol = float(spec.get("tol", 0.0))
        if spec.get("rtol"):   # one step for the whole answer: a power of ten, so it tells little of the size
            sizes = [abs(v) for v in _numbers(references[name])]
            if sizes and min(sizes) > 0:
                tol = max(tol, 10.0 ** math.floor(math.log10(float(spec["rtol"]) * min(sizes))))
        data[name] = {"salt": salt, "tol": tol, "digest": _digests(references[name], tol, salt)}
        if "probe" in spec:
            data[name]["probe"] = spec["probe"]
    return data


def _numbers(value):
    if isinstance(value, float):
        return [value]
    if isinstance(value, list):
        return [x for v in value for x in _numbers(v)]
    return []


def _matches(student, digest, tol, salt):
    if isinstance(digest, list):
        return (isinstance(student, list) and len(student) == len(digest)
                and all(_matches(s, d, tol, salt) for s, d in zip(student, digest)))
    if isinstance(student, (list, dict)) and not (isinstance(student, dict) and "nonfinite" in student):
        return False
    return any(_digest(key, salt) == digest for key in _quantized(student, tol))


def exercise_number(label):
    """``"ex-2-1"`` -> ``"2.1"``; other labels are returned unchanged (``"?"`` for none)."""
    m = re.fullmatch(r"ex-(\d+)-(\d+)", label or "")
    return f"{m.group(1)}.{m.group(2)}" if m else (label or "?")


def error_text(errors):
    """The ``(cell, name, value)`` errors of :func:`execute_captured` as one line (None when there are none).

    ``"cell [3] raised ValueError: bad"``, as the book build names a failing cell; an error of the
    kernel itself (cell 0) reads ``"KernelError: ..."``.
    """
    return "; ".join(f"cell [{c}] raised {e}: {v}" if c else f"{e}: {v}" for c, e, v in errors) or None


def self_check(label, namespace, data):
    """Tell the student whether each answer of exercise ``label`` is right, without showing the reference."""
    number = exercise_number(label)
    if data is None:
        print(f"Exercise {number}: no self-check data in this notebook (the export was not executed).")
        return None
    verdicts = {}
    for name, item in data.items():
        spec = {"probe": item["probe"]} if "probe" in item else {}
        value = encode(namespace.get(name), spec)
        if isinstance(value, dict) and "missing" in value:
            verdicts[name] = f"{value['missing']}"
        else:
            verdicts[name] = "right" if _matches(value, item["digest"], item["tol"], item["salt"]) else "not right yet"
    print(f"Exercise {number}: " + "; ".join(f"{name} {v}" for name, v in verdicts.items()))
    return verdicts


def _statement_label(cell, labels):
    """The label (of ``labels``) of the exercise whose statement markdown ``cell`` holds, or None."""
    if cell.get("cell_type") != "markdown":
        return None
    found = [f"ex-{m.group(1)}-{m.group(2)}" for m in re.finditer(r"\*\*Exercise (\d+)\.(\d+)\*\*", cell.get("source", ""))]
    found = [label for label in found if label in labels]
    return found[-1] if found else None


def _starts_section(cell):
    """Whether ``cell`` opens a new part of the notebook: an exercise statement, a heading, an answer cell."""
    if cell.get("cell_type") == "markdown":
        text = cell.get("source", "")
        return "**Exercise " in text or text.lstrip().startswith("#")
    return answer_label(cell) is not None


def prepare(nb, reference_specs=None):
    """A copy of notebook ``nb`` ready for grading: self-checks removed, a capture cell closing each answer's section.

    ``reference_specs`` (``{label: {name: spec}}``, the teacher's): the capture cells read
    those answers (names, probes), whatever a submission's metadata claims; an answer cell
    whose label the teacher has not is left as an ordinary cell.

    An exercise's section is its answer cell and every cell after it up to the next exercise
    statement, heading or answer cell: an answer set in a new cell below the tagged one (or
    below where the self-check was) is found by its variable's name all the same. With
    ``reference_specs`` the section opens at the exercise's statement (``**Exercise 2.1**``),
    so an answer is found even where the tagged cell was deleted.

    Returns
    -------
    nb : NotebookNode
    specs : dict
        ``{label: {name: spec}}`` of the answer cells found, in order.
    """
    import copy

    import nbformat

    out = copy.deepcopy(nb)
    out.cells, specs = [], {}
    pending = None

    def close():
        if pending is not None:
            out.cells.append(nbformat.v4.new_code_cell(capture_source(pending, specs[pending]),
                                                       metadata={"tags": [CAPTURE_TAG]}))

    for cell in nb.cells:
        if SELF_CHECK_TAG in cell.get("metadata", {}).get("tags", []):
            continue
        if CAPTURE_TAG in cell.get("metadata", {}).get("tags", []):
            continue   # a submission's own "capture" cell is not the grader's
        label = answer_label(cell) if cell.get("cell_type") == "code" else None
        if label is not None and reference_specs is not None and label not in reference_specs:
            label = None   # a tag the teacher's notebook has not: an ordinary cell
        if label is None and reference_specs is not None:
            label = _statement_label(cell, reference_specs)   # the section opens at the statement too
        if _starts_section(cell) and not (label is not None and label == pending):
            close()
            pending = None
        out.cells.append(copy.deepcopy(cell))
        if label is not None and label != pending:
            if label in specs:   # a second cell with the same tag: the first one's section ends here
                close()
            specs[label] = answer_specs(cell) if reference_specs is None else reference_specs[label]
            pending = label
    close()
    return out, specs


def captured(nb):
    """``{label: {name: encoded value}}`` read from the capture cells' outputs of an executed notebook."""
    values = {}
    for cell in nb.cells:
        if CAPTURE_TAG not in cell.get("metadata", {}).get("tags", []):
            continue
        for output in cell.get("outputs", []):
            data = output.get("data", {}).get(CAPTURE_MIME)
            if data:
                data = json.loads(data) if isinstance(data, str) else data
                values[data["label"]] = data["values"]
    return values


def cell_errors(nb):
    """``[(cell index, ename, evalue)]`` of the notebook's own cells that raised (capture cells excluded)."""
    errors, index = [], 0
    for cell in nb.cells:
        if CAPTURE_TAG in cell.get("metadata", {}).get("tags", []):
            continue
        index += 1
        for output in cell.get("outputs", []):
            if output.get("output_type") == "error":
                errors.append((index, output.get("ename", "?"), str(output.get("evalue", ""))[:200]))
    return errors


def execute_captured(nb, cwd, *, timeout=600, keep=None, sandbox=None, total_timeout=None, env=None):
    """Execute ``nb`` (from :func:`prepare`) in a fresh kernel; every cell has ``timeout`` seconds.

    A cell that raises does not stop the run; a cell that runs out of time is interrupted
    (reported as ``TimeoutError``) and the run goes on with the next cell; a cell that ignores
    the interrupt is killed with its kernel (:class:`booktools.sandbox.GuardedClient`), and the
    cells after it are not run.

    Parameters
    ----------
    nb : NotebookNode
        Executed in place.
    cwd : path
        Working folder of the kernel (without ``sandbox``).
    timeout : float
        Seconds per cell.
    keep : path, optional
        Where to write the executed notebook, capture cells removed.
    sandbox : str, optional
        Run the kernel in a :class:`booktools.sandbox.Sandbox` of this mode (``"bwrap"``,
        ``"process"``), its working folder a private copy of ``nb``; None: an ordinary
        kernel in ``cwd`` (the teacher's trusted notebooks).
    total_timeout : float, optional
        Seconds the whole notebook may run before its kernel is killed.
    env : mapping, optional
        Variables added to the kernel's environment (:func:`booktools.execution.kernel_config`;
        in a sandbox, to the sandbox's own minimal environment). The grader gives
        :data:`booktools.figures.ENV_FIGURES_UNDRAWN`: its runs read answers, not figures.

    Returns
    -------
    values : dict
        :func:`captured` of the executed notebook.
    errors : list
        :func:`cell_errors`, plus ``(0, "KernelError", ...)`` when the kernel could not run.
    """
    import tempfile

    import nbformat
    from nbclient.exceptions import CellTimeoutError, DeadKernelError

    from booktools.execution import kernel_config
    from booktools.sandbox import GuardedClient, Sandbox

    errors = []
    box = Sandbox.create(sandbox) if sandbox is not None else None
    try:
        with tempfile.TemporaryDirectory(prefix="ddfilter-kernel-") as sockets:
            if box is not None:
                sockets = str(box.sockets)
                nbformat.write(nb, box.work / "submission.ipynb")   # the kernel's own copy, nothing else
                box.seed_caches()
                cwd = box.work
            config = kernel_config(sockets, env)
            if box is not None:
                config.NotebookClient.kernel_manager_class = "booktools.sandbox.SandboxKernelManager"
                config.SandboxKernelManager.sandbox = box
                config.KernelManager.connection_file = os.path.join(sockets, "connection.json")
            client = GuardedClient(nb, timeout=timeout, kernel_name="python3", allow_errors=True,
                                   interrupt_on_timeout=True, resources={"metadata": {"path": str(cwd)}},
                                   config=config, total_timeout=total_timeout, sandbox=box)
            try:
                client.execute()
            except (CellTimeoutError, DeadKernelError) as exc:
                said = str(exc)
                if getattr(client, "total_expired", False):
                    said = f"the notebook ran longer than its {total_timeout} s and was killed"
                errors.append((0, type(exc).__name__, said[:200]))
            except Exception as exc:  # kernel start failure and the like
                log = box.root / "kernel.log" if box is not None else None
                said = log.read_text(errors="replace").strip().splitlines()[-1:] if log and log.exists() else []
                errors.append((0, "KernelError", f"{type(exc).__name__}: {exc} {' '.join(said)}"[:300]))
    finally:
        if box is not None:
            box.cleanup()
    for cell in nb.cells:  # an interrupted cell's KeyboardInterrupt is the time limit
        for output in cell.get("outputs", []):
            if output.get("output_type") == "error" and output.get("ename") == "KeyboardInterrupt":
                output["ename"], output["evalue"] = "TimeoutError", f"the cell ran longer than {timeout} s"
    errors = cell_errors(nb) + errors
    values = captured(nb)
    if keep is not None:
        kept = nbformat.from_dict(dict(nb))
        kept.cells = [c for c in nb.cells if CAPTURE_TAG not in c.get("metadata", {}).get("tags", [])]
        nbformat.write(kept, keep)
    return values, errors


def fill_self_checks(nb, references, specs):
    """Write the check data of ``references`` (``{label: {name: value}}``) into ``nb``'s self-check cells, in place."""
    for cell in nb.cells:
        if SELF_CHECK_TAG not in cell.get("metadata", {}).get("tags", []):
            continue
        label = cell.metadata.get("ddfilter_lite", {}).get("self_check")
        ref = references.get(label)
        if ref is None or any(isinstance(v, dict) and "missing" in v for v in ref.values()):
            continue
        cell.source = self_check_source(label, check_data(ref, specs[label]))
    return nb


def reference_path(folder, stem, parameters):
    """Where the teacher's answers of notebook ``stem`` for ``parameters`` are kept in ``folder``.

    One file per chapter and parameter set, named by a hash of both: the export's executed
    run (:func:`booktools.teaching.execute_exported`) writes them and the grader
    (:func:`booktools.grading.reference_answers`) reads them, so a teacher who executed the
    export does not compute the references a second time.
    """
    key = hashlib.sha256(json.dumps([stem, parameters or {}], sort_keys=True).encode()).hexdigest()[:16]
    return Path(folder) / f"{stem}-{key}.json"


class ReferenceIntegrityError(ValueError):
    """A stored reference file fails its keyed digest (:mod:`booktools.signing`): written by someone else."""


class StaleReferenceError(ValueError):
    """A stored reference file was computed from another version of the chapter or of the code (its
    :func:`source_digest` differs): its answers may no longer be the chapter's."""


def source_digest(notebook):
    """A digest of what the teacher's answers of chapter ``notebook`` (a path) are computed from.

    The SHA-256 of the source notebook's bytes, of every module of ``ddfilter_lite`` with its data
    files (:func:`ddfilter_lite.engine.hash_science_sources`) and of the book's tooling
    (``booktools``, which exports and runs it). A reference stored under another digest is stale:
    the chapter or the code changed between the export and the grading.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> (d / "a.ipynb").write_text("{}") and (d / "b.ipynb").write_text("{ }") and None
    >>> source_digest(d / "a.ipynb") == source_digest(d / "a.ipynb") != source_digest(d / "b.ipynb")
    True
    """
    from ddfilter_lite.engine import hash_science_sources

    h = hashlib.sha256(Path(notebook).read_bytes())
    hash_science_sources(h)
    for path in sorted(Path(__file__).resolve().parent.rglob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    return h.hexdigest()[:32]


def store_reference(folder, stem, parameters, values, specs, source=None):
    """Write the teacher's captured answers (see :func:`reference_path`) with their keyed digest; returns the path.

    ``source``: the :func:`source_digest` of the chapter the answers were computed from, kept in the
    file so that :func:`load_reference` can tell a stale file.

    The file is written under a temporary name and renamed: a grader reading it while it is
    written (another ``./run grade`` on the same folder) finds the whole file or none.
    """
    import os
    import uuid

    from booktools import signing

    path = reference_path(folder, stem, parameters)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
    payload = {"stem": stem, "parameters": parameters or {}, "values": values, "specs": specs, "source": source}
    try:
        tmp.write_text(json.dumps(signing.sign(payload)))
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_reference(folder, stem, parameters, source=None):
    """The stored ``(values, specs)`` of :func:`store_reference`, or None when there are none.

    ``source``: the current :func:`source_digest` of the chapter; when given, a file stored under
    another digest is refused as stale.

    Raises
    ------
    ReferenceIntegrityError
        The file exists but its keyed digest does not match its content (or it is not JSON, or
        it is the file of another chapter or parameter set): it was not written by this grader.
    StaleReferenceError
        The file is sound but was computed from another version of the chapter or the code.
    """
    from booktools import signing

    path = reference_path(folder, stem, parameters)
    if not path.exists():
        return None
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ReferenceIntegrityError(f"reference file {path} is not JSON ({exc})") from None
    if not signing.verify(data):
        raise ReferenceIntegrityError(f"reference file {path} fails its keyed digest (changed since the grader wrote it)")
    if data.get("stem") != stem or data.get("parameters") != (parameters or {}):
        raise ReferenceIntegrityError(f"reference file {path} holds {data.get('stem')} {data.get('parameters')}, "
                                      f"not {stem} {parameters or {}}")
    if source is not None and data.get("source") != source:
        raise StaleReferenceError(f"reference file {path} was computed from another version of {stem} or of the "
                                  f"code (source digest {data.get('source')}, now {source})")
    return data["values"], data["specs"]
