"""Results that travel: a stored run as a table (CSV, Parquet), and two runs compared.

A stored run (the folder ``results_dir/<name>-<fingerprint>/`` of
:func:`~ddfilter_lite.engine.runner.run_stored`) holds its arrays by replica and its identity in
``manifest.json`` (the seed, the definition of the experiment, the environment). :func:`replica_rows`
flattens it into one row per replica and solution (one per replica for a run without named
solutions), with the seed and the experiment's definition beside the numbers; :func:`export_run`
writes them as CSV (always) and Parquet (with ``pyarrow``: the package's ``parquet`` extra, in the
book's environment), with the whole definition as JSON beside them. :func:`compare_runs` lists what
differs between two runs: identity, replica counts, failures, every array and the summary table,
within tolerances. The command line is ``./run compare-runs`` (:mod:`booktools.study_report`).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ddfilter_lite.engine.results import array_name
from ddfilter_lite.engine.runner import load_run

__all__ = ["run_manifest", "replica_rows", "export_run", "summary_table", "compare_runs"]

#: The definition's scalar entries copied into every row (the whole definition goes beside, as JSON).
ROW_DEFINITION = ("experiment", "n_id", "n_vl", "direct_barrier", "filter_start", "source")


def run_manifest(folder):
    """The ``manifest.json`` of a stored run, as a dict.

    Raises
    ------
    FileNotFoundError
        When ``folder`` is not the folder of a stored run.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from ddfilter_lite.comparison import univariate_experiment, run_experiment
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = run_experiment(univariate_experiment("E2"), 2, [3, 1], d, solutions=("Baseline",), progress=False)
    ...     m = run_manifest(next(Path(d).iterdir()))
    >>> m["run"], m["seed"], m["definition"]["n_vl"]
    ('E2', [3, 1], 4000)
    """
    path = Path(folder) / "manifest.json"
    if not path.is_file():
        raise FileNotFoundError(f"{folder} has no manifest.json: not the folder of a stored run "
                                "(pass results_dir/<name>-<fingerprint>)")
    return json.loads(path.read_text(encoding="utf-8"))


def _seed_text(seed):
    return json.dumps(seed)


def _flat(prefix, value):
    value = np.asarray(value)
    if value.ndim == 0:
        return {prefix: float(value)}
    return {f"{prefix}_{j}": float(v) for j, v in enumerate(value.ravel())}


def replica_rows(folder, results=None):
    """One dict per replica and solution of the stored run in ``folder`` (per replica for a study).

    Columns: ``run``, ``seed`` (as JSON), ``replica``, then the definition's :data:`ROW_DEFINITION`
    entries, then with named solutions ``solution``, ``failed``, ``message``, ``fit_<i>`` (one per
    component of ``z``), ``theta_<j>`` and the replica's shared arrays (``snr_y_<i>``, ...); for a
    study every array flattened, ``failed`` and ``message``.

    Parameters
    ----------
    folder : path
        The run's folder.
    results : Results, optional
        Its loaded results (default: :func:`~ddfilter_lite.engine.runner.load_run` of ``folder``).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from ddfilter_lite.comparison import univariate_experiment, run_experiment
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = run_experiment(univariate_experiment("E2"), 2, 5, d, solutions=("Baseline",), progress=False)
    ...     rows = replica_rows(next(Path(d).iterdir()))
    >>> len(rows), rows[0]["solution"], rows[0]["seed"], rows[1]["replica"], rows[0]["n_id"]
    (2, 'Baseline', '5', 1, 200)
    """
    folder = Path(folder)
    manifest = run_manifest(folder)
    res = load_run(folder) if results is None else results
    definition = manifest.get("definition", {})
    head = {"run": manifest["run"], "seed": _seed_text(manifest["seed"])}
    head.update({k: definition[k] for k in ROW_DEFINITION if k in definition})
    rows = []
    per_solution = {array_name(kind, s) for s in res.solutions for kind in ("fit", "theta")}
    shared = [k for k in sorted(res.arrays) if k not in per_solution]
    for i in range(res.n):
        common = {}
        for k in shared:
            common.update(_flat(k, res.arrays[k][i]))
        if not res.solutions:
            rows.append({**head, "replica": i, "failed": bool(res.failed[i]), "message": str(res.messages[i]),
                         **common})
            continue
        for j, sol in enumerate(res.solutions):
            row = {**head, "replica": i, "solution": sol, "failed": bool(res.failed[i, j]),
                   "message": str(res.messages[i, j])}
            row.update(_flat("fit", np.atleast_1d(res.fit(sol)[i])))
            row.update(_flat("theta", np.atleast_1d(res.theta(sol)[i])))
            row.update(common)
            rows.append(row)
    return rows


def export_run(folder, out, formats=("csv",)):
    """Write the run in ``folder`` as tables into ``out``: ``<run>.csv`` (and ``<run>.parquet``) and ``<run>.json``.

    The JSON holds the manifest's identity: the run's name, seed, fingerprint folder, science hash,
    definition (the experiment's matrices) and environment.

    Parameters
    ----------
    folder : path
        The stored run.
    out : path
        A folder (created).
    formats : sequence of {"csv", "parquet"}
        Parquet needs ``pyarrow`` (``pip install ddfilter_lite[parquet]``; the book's environment has it).

    Returns
    -------
    dict
        Format -> path written (``"json"`` too).

    Raises
    ------
    ImportError
        For ``"parquet"`` without ``pyarrow``, saying so (the CSV is written first).
    ValueError
        For an unknown format.

    Examples
    --------
    >>> import csv, tempfile
    >>> from pathlib import Path
    >>> from ddfilter_lite.comparison import univariate_experiment, run_experiment
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = run_experiment(univariate_experiment("E2"), 3, 4, Path(d, "runs"), solutions=("Baseline", "Direct ARX"),
    ...                        progress=False)
    ...     written = export_run(next(Path(d, "runs").iterdir()), Path(d, "out"))
    ...     with written["csv"].open() as f:
    ...         rows = list(csv.DictReader(f))
    >>> sorted(written), len(rows), rows[1]["solution"], rows[1]["seed"]
    (['csv', 'json'], 6, 'Direct ARX', '4')
    """
    formats = tuple(formats)
    bad = [f for f in formats if f not in ("csv", "parquet")]
    if bad:
        raise ValueError(f"formats must be among ('csv', 'parquet'); got {bad}")
    folder, out = Path(folder), Path(out)
    out.mkdir(parents=True, exist_ok=True)
    manifest = run_manifest(folder)
    rows = replica_rows(folder)
    stem = manifest["run"].replace("/", "_")
    written = {}
    ident = {k: manifest.get(k) for k in ("run", "seed", "folder", "science", "definition", "environment_text",
                                          "replicas_requested_last")}
    written["json"] = out / f"{stem}.json"
    written["json"].write_text(json.dumps(ident, indent=1) + "\n", encoding="utf-8")
    columns = list(dict.fromkeys(k for row in rows for k in row))
    if "csv" in formats:
        written["csv"] = out / f"{stem}.csv"
        with written["csv"].open("w", newline="", encoding="utf-8") as f:
            w = csv.DictWriter(f, fieldnames=columns, restval="")
            w.writeheader()
            for row in rows:
                w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in row.items()})
    if "parquet" in formats:
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise ImportError("Parquet needs pyarrow, which is not installed: `pip install ddfilter_lite[parquet]` "
                              "(or pyarrow), or use the CSV written beside it") from None
        table = pa.table({k: [row.get(k) for row in rows] for k in columns})
        written["parquet"] = out / f"{stem}.parquet"
        pq.write_table(table, written["parquet"])
    return written


def summary_table(results):
    """Per solution and component of the fit: replicas, failures, mean, median (a run's summary table).

    Returns
    -------
    dict
        ``(solution, component) -> {"n_ok", "n_failed", "mean", "median"}``; for a study,
        ``(array, component)`` over its arrays.

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.engine.results import Results
    >>> res = Results("demo", ("Baseline",), {"fit_Baseline": np.array([[80.0], [82.0], [np.nan]])},
    ...               np.array([[False], [False], [True]]), np.array([[""], [""], ["ValueError: no"]]))
    >>> summary_table(res)[("Baseline", 0)]
    {'n_ok': 2, 'n_failed': 1, 'mean': 81.0, 'median': 81.0}
    """
    out = {}
    if results.solutions:
        items = [(s, results.fit(s), results.failed[:, j]) for j, s in enumerate(results.solutions)]
    else:
        items = [(k, v, results.failed) for k, v in sorted(results.arrays.items())]
    for name, values, failed in items:
        values = np.asarray(values, dtype=float).reshape(results.n, -1)
        for c in range(values.shape[1]):
            ok = values[np.isfinite(values[:, c]), c]
            out[(name, c)] = {"n_ok": int(ok.size), "n_failed": int(np.sum(failed)),
                              "mean": float(ok.mean()) if ok.size else float("nan"),
                              "median": float(np.median(ok)) if ok.size else float("nan")}
    return out


def _close(a, b, rtol, atol):
    return np.isclose(a, b, rtol=rtol, atol=atol, equal_nan=True)


def compare_runs(folder_a, folder_b, rtol=0.0, atol=0.0):
    """What differs between two stored runs, as lines of text (empty: none within the tolerances).

    Compared: the name, seed, definition and numeric environment of the manifests; the replica
    counts and solutions; the failure flags; every array (entries differing by more than
    ``atol + rtol * |b|``, with their count and largest difference); the summary table
    (:func:`summary_table`). The default tolerances are zero: bit for bit.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from ddfilter_lite.comparison import univariate_experiment, run_experiment
    >>> with tempfile.TemporaryDirectory() as d:
    ...     _ = run_experiment(univariate_experiment("E2"), 2, 5, Path(d, "a"), solutions=("Baseline",), progress=False)
    ...     _ = run_experiment(univariate_experiment("E2"), 2, 6, Path(d, "b"), solutions=("Baseline",), progress=False)
    ...     a, b = next(Path(d, "a").iterdir()), next(Path(d, "b").iterdir())
    ...     same, other = compare_runs(a, a), compare_runs(a, b)
    >>> same, other[0]
    ([], 'seed: 5 against 6')
    """
    rtol, atol = float(rtol), float(atol)
    if rtol < 0 or atol < 0:
        raise ValueError(f"rtol and atol must be >= 0; got rtol={rtol}, atol={atol}")
    ma, mb = run_manifest(folder_a), run_manifest(folder_b)
    diffs = []
    for key, label in (("run", "name"), ("seed", "seed"), ("environment_text", "numeric environment")):
        if ma.get(key) != mb.get(key):
            diffs.append(f"{label}: {_seed_text(ma.get(key))} against {_seed_text(mb.get(key))}"
                         if key == "seed" else f"{label}: {ma.get(key)!r} against {mb.get(key)!r}")
    da, db = ma.get("definition", {}), mb.get("definition", {})
    for key in sorted(set(da) | set(db)):
        if da.get(key) != db.get(key):
            diffs.append(f"definition.{key}: {json.dumps(da.get(key))[:120]} against {json.dumps(db.get(key))[:120]}")
    ra, rb = load_run(folder_a), load_run(folder_b)
    if ra.n != rb.n:
        diffs.append(f"replicas: {ra.n} against {rb.n} (the first {min(ra.n, rb.n)} are compared)")
    n = min(ra.n, rb.n)
    if ra.solutions != rb.solutions:
        diffs.append(f"solutions: {ra.solutions} against {rb.solutions}")
    if ra.failed.shape[1:] == rb.failed.shape[1:]:
        fa, fb = ra.failed[:n], rb.failed[:n]
        if not np.array_equal(fa, fb):
            diffs.append(f"failures: {int(np.sum(fa != fb))} replica-solution flag(s) differ "
                         f"({int(fa.sum())} against {int(fb.sum())} failures)")
    for key in sorted(set(ra.arrays) | set(rb.arrays)):
        if key not in ra.arrays or key not in rb.arrays:
            diffs.append(f"array {key}: only in {'A' if key in ra.arrays else 'B'}")
            continue
        a, b = ra.arrays[key][:n], rb.arrays[key][:n]
        if a.shape != b.shape:
            diffs.append(f"array {key}: shape {a.shape} against {b.shape}")
            continue
        bad = ~_close(a, b, rtol, atol)
        if bad.any():
            with np.errstate(invalid="ignore"):
                gap = np.nanmax(np.where(bad, np.abs(a - b), np.nan)) if np.isfinite(a[bad] - b[bad]).any() else np.nan
            diffs.append(f"array {key}: {int(bad.sum())} of {bad.size} entries differ beyond rtol={rtol:g}, "
                         f"atol={atol:g} (largest difference {gap:.6g})")
    sa, sb = summary_table(ra), summary_table(rb)
    for key in sorted(set(sa) & set(sb)):
        for stat in ("n_ok", "n_failed", "mean", "median"):
            x, y = sa[key][stat], sb[key][stat]
            if not _close(x, y, rtol, atol):
                diffs.append(f"summary {key[0]}[{key[1]}] {stat}: {x:.6g} against {y:.6g}")
    return diffs
