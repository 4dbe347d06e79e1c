"""The study report: a Chapter 7 comparison run from a study file, written as one HTML page and CSV files.

``./run study FILE.toml [--out DIR] [--n-mc N] [--workers N] [--scheduler ADDR]`` loads the study
(:func:`ddfilter_lite.comparison.study_files.load_study`), runs its replicas with the engine
(:func:`~ddfilter_lite.comparison.montecarlo.run_experiment`: stored, resumable, local processes or a
Dask scheduler) and writes into ``DIR`` (default ``_build/studies/<name>``):

* ``index.html``: self-contained (figures embedded as SVG): the definition, the summary table, the
  paired comparisons with 95 % intervals, the Baseline's closed-form fit beside its Monte-Carlo mean,
  the fit boxplots and the failure counts;
* ``summary.csv``, ``paired.csv``, ``baseline.csv``, ``failures.csv``: the numbers of those tables;
* ``replicas/<name>.csv`` and ``.json``: every replica and solution with the seed and the definition
  (:func:`ddfilter_lite.engine.export.export_run`);
* ``results/``: the engine's stored run (a second call resumes or reuses it).

``./run compare-runs DIR_A DIR_B [--rtol R] [--atol A]`` prints what differs between two stored runs
(:func:`ddfilter_lite.engine.export.compare_runs`).
"""

from __future__ import annotations

import argparse
import base64
import csv
import html
import io
import sys
from pathlib import Path

import numpy as np

from booktools.execution import caller_path, lines_as_they_come
from ddfilter_lite.comparison.metrics import baseline_fit
from ddfilter_lite.comparison.montecarlo import experiment_run_folder, run_experiment
from ddfilter_lite.comparison.paired import mean_with_error, paired_difference
from ddfilter_lite.comparison.studies import cluster_client
from ddfilter_lite.comparison.study_files import load_study
from ddfilter_lite.engine.export import compare_runs, export_run

__all__ = ["study_tables", "render_html", "write_report", "run_study_file", "main"]

#: z of the 95 % normal interval of a Monte-Carlo mean.
Z95 = 1.959963984540054


def _fmt(x, digits=2):
    return "" if x is None or (isinstance(x, float) and np.isnan(x)) else (
        f"{x:.{digits}f}" if isinstance(x, float) else str(x))


def study_tables(results, experiment):
    """The report's numbers: summary, paired comparisons, Baseline closed form against Monte Carlo, failures.

    Parameters
    ----------
    results : ExperimentResults
    experiment : Experiment

    Returns
    -------
    dict of list of dict
        ``summary``: per solution and component of ``z``: ``n_ok``, ``n_failed``, ``mean``, ``se``,
        ``ci_low``/``ci_high`` (mean +- 1.96 se), ``median``, ``q1``, ``q3``.
        ``paired``: per solution against the Baseline (and Direct against Standard QR, when both ran)
        and component: the median paired difference of the fits, its 95 % sign-test interval, the
        Wilcoxon p-value, the fraction of replicas where the first is better, the pairs used.
        ``baseline``: per component, the closed form (:func:`~ddfilter_lite.comparison.metrics.baseline_fit`
        with ``C2``; ``None`` for a model with input, whose state spread the input changes), the Monte-Carlo
        mean and its 95 % interval, and whether the closed form is inside it.
        ``failures``: per solution and reason, the count.
    """
    nz = experiment.nz
    summary, paired, base, failures = [], [], [], []
    for j, sol in enumerate(results.solutions):
        fit = results.fit(sol)
        for c in range(nz):
            x = fit[:, c]
            ok = x[np.isfinite(x)]
            row = {"solution": sol, "component": c, "n_ok": int(ok.size), "n_failed": int(results.failed[:, j].sum())}
            if ok.size >= 2:
                m = mean_with_error(ok)
                q1, med, q3 = np.percentile(ok, [25, 50, 75])
                row.update(mean=m["mean"], se=m["se"], ci_low=m["mean"] - Z95 * m["se"],
                           ci_high=m["mean"] + Z95 * m["se"], median=float(med), q1=float(q1), q3=float(q3))
            summary.append(row)
        for reason, count in sorted(results.failure_counts()[sol].items()):
            failures.append({"solution": sol, "reason": reason, "count": count})
    pairs = [(s, "Baseline") for s in results.solutions if s != "Baseline" and "Baseline" in results.solutions]
    if "Direct" in results.solutions and "Standard QR" in results.solutions:
        pairs.append(("Direct", "Standard QR"))
    for a, b in pairs:
        for c in range(nz):
            row = {"first": a, "second": b, "component": c}
            try:
                d = paired_difference(results.fit(a)[:, c], results.fit(b)[:, c])
                row.update(median=d["median"], ci_low=d["ci"][0], ci_high=d["ci"][1], p_wilcoxon=d["p_wilcoxon"],
                           frac_first_better=d["frac_a_better"], n=d["n"])
            except ValueError as exc:
                row.update(note=str(exc))
            paired.append(row)
    if "Baseline" in results.solutions:
        closed = None
        if not experiment.model.nu:
            try:
                closed = baseline_fit(experiment.model, experiment.C2)
            except ValueError:
                closed = None
        for srow in summary:
            if srow["solution"] != "Baseline" or "mean" not in srow:
                continue
            c = srow["component"]
            cf = None if closed is None else float(closed[c])
            base.append({"component": c, "closed_form": cf, "mc_mean": srow["mean"], "ci_low": srow["ci_low"],
                         "ci_high": srow["ci_high"], "n": srow["n_ok"],
                         "inside": None if cf is None else bool(srow["ci_low"] <= cf <= srow["ci_high"])})
    return {"summary": summary, "paired": paired, "baseline": base, "failures": failures}


def _table(rows, columns, digits=2):
    if not rows:
        return "<p><em>none</em></p>"
    head = "".join(f"<th>{html.escape(label)}</th>" for _, label in columns)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(r.get(key), digits))}</td>" for key, _ in columns)
                   + "</tr>" for r in rows)
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _boxplot_svg(results, experiment):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    nz = experiment.nz
    fig, axes = plt.subplots(1, nz, figsize=(max(4.0, 1.3 * len(results.solutions)) * nz, 3.6), squeeze=False)
    for c in range(nz):
        ax = axes[0, c]
        data = [results.fit(s)[:, c][np.isfinite(results.fit(s)[:, c])] for s in results.solutions]
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(data) + 1), [s.replace(" ", "\n") for s in results.solutions], fontsize=8)
        ax.set_ylabel("NRMSE fit (%)")
        ax.set_title(f"z[{c}]" if nz > 1 else "z", fontsize=9)
        ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    buf = io.StringIO()
    fig.savefig(buf, format="svg")
    plt.close(fig)
    return base64.b64encode(buf.getvalue().encode("utf-8")).decode("ascii")


def render_html(settings, results, tables, figure_svg_b64=None):
    """The report page as one self-contained HTML string (no external files; figures as data URIs).

    Examples
    --------
    >>> import numpy as np
    >>> from ddfilter_lite.comparison.study_files import load_study, studies_dir
    >>> from ddfilter_lite.engine.results import Results
    >>> s = load_study(studies_dir() / "E1.toml")
    >>> res = Results("E1", ("Baseline",), {"fit_Baseline": np.array([[80.0], [81.0]])}, np.zeros((2, 1), bool),
    ...               np.full((2, 1), ""))
    >>> page = render_html(s, res, study_tables(res, s.experiment))
    >>> page.startswith("<!DOCTYPE html>"), "Closed form" in page, "<script" in page
    (True, True, False)
    """
    e = settings.experiment
    m = e.model
    definition = [("name", e.name), ("description", settings.description), ("source", e.source),
                  ("states nx, outputs ny, inputs nu", f"{m.nx}, {m.ny}, {m.nu}"),
                  ("desired variable", "z = x (the whole state)" if e.C2 is None else f"z = C2 x, C2 = {e.C2.tolist()}"),
                  ("Sigma_e (covariance)", str(np.asarray(e.Sigma_e).tolist())),
                  ("Sigma_x (covariance)", "—" if e.Sigma_x is None else str(e.Sigma_x.tolist())),
                  ("N_ID, N_VL", f"{e.n_id}, {e.n_vl}"), ("seed", str(settings.seed)),
                  ("replicas", str(results.n)), ("solutions", ", ".join(results.solutions)),
                  ("direct barrier, filter start", f"{e.direct_barrier}, {e.filter_start}")]
    dl = "".join(f"<dt>{html.escape(k)}</dt><dd>{html.escape(str(v))}</dd>" for k, v in definition)
    summary = _table(tables["summary"], [("solution", "solution"), ("component", "z"), ("n_ok", "replicas"),
                                         ("n_failed", "failed"), ("mean", "mean fit (%)"), ("ci_low", "95 % low"),
                                         ("ci_high", "95 % high"), ("median", "median"), ("q1", "Q1"), ("q3", "Q3")])
    paired = _table(tables["paired"], [("first", "first"), ("second", "against"), ("component", "z"),
                                       ("median", "median difference"), ("ci_low", "95 % low"),
                                       ("ci_high", "95 % high"), ("frac_first_better", "share first better"),
                                       ("p_wilcoxon", "Wilcoxon p"), ("n", "pairs"), ("note", "note")], digits=3)
    base = _table(tables["baseline"], [("component", "z"), ("closed_form", "closed form (%)"),
                                       ("mc_mean", "Monte-Carlo mean (%)"), ("ci_low", "95 % low"),
                                       ("ci_high", "95 % high"), ("inside", "closed form inside"), ("n", "replicas")],
                  digits=3)
    failures = _table(tables["failures"], [("solution", "solution"), ("reason", "reason"), ("count", "replicas")])
    fig = ("" if figure_svg_b64 is None else
           f'<figure><img alt="Boxplots of the NRMSE fit of each solution over the replicas" '
           f'src="data:image/svg+xml;base64,{figure_svg_b64}"><figcaption>Fit of every solution over the '
           f'{results.n} replicas (validation set).</figcaption></figure>')
    title = html.escape(f"Study {e.name}: the Chapter 7 comparison")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>body{{font-family:sans-serif;max-width:60rem;margin:2rem auto;padding:0 1rem;line-height:1.4}}
table{{border-collapse:collapse;margin:0.5rem 0;font-size:0.9rem}}th,td{{border:1px solid #ccc;padding:0.2rem 0.5rem;
text-align:right}}th{{background:#f3f3f3}}dt{{font-weight:bold}}dd{{margin:0 0 0.4rem 1rem}}
img{{max-width:100%}}</style></head>
<body><h1>{title}</h1>
<h2>Definition</h2><dl>{dl}</dl>
<h2>Summary</h2><p>NRMSE fit (Eq. 7.20) of z = C2 x on the validation set, per solution; the interval is
the mean's 95 % normal interval (mean &#177; 1.96 standard errors).</p>{summary}
<h2>Paired comparisons</h2><p>Every replica scores all solutions on the same data: the median of the
per-replica difference of the fits (first minus second) with its distribution-free 95 % interval.</p>{paired}
<h2>Closed form of the Baseline</h2><p>The fit the true model's steady-state filter reaches on a long
record, 100 (1 - sqrt(C2 P C2' / C2 Pi C2')) per component, beside its Monte-Carlo mean (a finite
validation set sits slightly below it). Not available for a system with input.</p>{base}
<h2>Fit over the replicas</h2>{fig}
<h2>Failures</h2>{failures}
</body></html>
"""


def _write_csv(path, rows):
    columns = list(dict.fromkeys(k for r in rows for k in r)) or ["none"]
    with path.open("w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=columns, restval="")
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(v) if isinstance(v, float) else v) for k, v in r.items()})


def write_report(settings, results, out, run_folder=None):
    """Write ``index.html`` and the CSV files of a study into ``out``; returns the HTML's path.

    ``run_folder``, the stored run, adds ``replicas/`` (every replica and solution, with the seed and
    the definition: :func:`~ddfilter_lite.engine.export.export_run`).
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    tables = study_tables(results, settings.experiment)
    for name in ("summary", "paired", "baseline", "failures"):
        _write_csv(out / f"{name}.csv", tables[name])
    if run_folder is not None:
        export_run(run_folder, out / "replicas")
    page = render_html(settings, results, tables, _boxplot_svg(results, settings.experiment))
    path = out / "index.html"
    path.write_text(page, encoding="utf-8")
    return path


def run_study_file(path, out=None, n_mc=None, n_workers=1, scheduler=None, progress=True):
    """Load a study file, run (or resume) its replicas, write its report; returns ``(html_path, results)``.

    Parameters
    ----------
    path : path
        The study file (TOML).
    out : path, optional
        The report folder (default ``_build/studies/<name>`` of the current folder); the stored run
        goes in its ``results/``.
    n_mc : int, optional
        Replicas (default: the file's ``n_mc``).
    n_workers : int, default 1
        Local processes.
    scheduler : str, optional
        A Dask scheduler address (``"tcp://host:port"``): the replicas run on its workers instead.
    """
    settings = load_study(path)
    out = Path("_build/studies") / settings.name if out is None else Path(out)
    n_mc = settings.n_mc if n_mc is None else int(n_mc)
    client = cluster_client(scheduler)
    results_dir = out / "results"
    chunk = max(1, min(50, -(-n_mc // (4 * max(1, int(n_workers))))))
    try:
        results = run_experiment(settings.experiment, n_mc, settings.seed, results_dir, n_workers=n_workers,
                                 chunk_size=chunk, solutions=settings.solutions, progress=progress, client=client)
    finally:
        if client is not None:
            client.close()
    folder = experiment_run_folder(settings.experiment, settings.seed, results_dir, settings.solutions)
    return write_report(settings, results, out, run_folder=folder), results


def main(argv=None):
    """The command lines ``study`` and ``compare-runs`` of ``./run``; returns the exit code."""
    lines_as_they_come()
    parser = argparse.ArgumentParser(prog="./run", description="A study from a file; two runs compared.")
    sub = parser.add_subparsers(dest="command", required=True)
    st = sub.add_parser("study", help="run the Chapter 7 comparison of a study file and write its report")
    st.add_argument("file", help="the study file (TOML; see data/studies/example-two-state.toml)")
    st.add_argument("--out", help="report folder (default _build/studies/<name>)")
    st.add_argument("--n-mc", type=int, help="replicas (default: the file's n_mc)")
    st.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    st.add_argument("--scheduler", help="a Dask scheduler address, tcp://host:port")
    cr = sub.add_parser("compare-runs", help="print what differs between two stored runs (exit 1 if anything)")
    cr.add_argument("run_a", help="a stored run's folder (results/<name>-<fingerprint>)")
    cr.add_argument("run_b")
    cr.add_argument("--rtol", type=float, default=0.0, help="relative tolerance (default 0: bit for bit)")
    cr.add_argument("--atol", type=float, default=0.0, help="absolute tolerance (default 0)")
    args = parser.parse_args(argv)
    if args.command == "study":
        try:
            page, results = run_study_file(caller_path(args.file), caller_path(args.out), args.n_mc, args.workers,
                                           args.scheduler)
        except (FileNotFoundError, ValueError, TypeError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        print(f"{results.n} replicas, {results.n_failed} with a failure; report: {page}")
        return 0
    try:
        diffs = compare_runs(caller_path(args.run_a), caller_path(args.run_b), args.rtol, args.atol)
    except (FileNotFoundError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if not diffs:
        print(f"no differences (rtol={args.rtol:g}, atol={args.atol:g})")
        return 0
    print(f"{len(diffs)} difference(s) (rtol={args.rtol:g}, atol={args.atol:g}):")
    for line in diffs:
        print(f"  {line}")
    return 1


if __name__ == "__main__":
    sys.exit(main())
