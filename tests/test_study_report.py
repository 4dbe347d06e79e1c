"""./run study: a study file run through the engine and its report; the export of a run; two runs compared."""

import csv
import json
import re

import numpy as np
import pytest

from booktools.study_report import main, run_study_file, study_tables
from ddfilter_lite.comparison.metrics import baseline_fit
from ddfilter_lite.comparison.montecarlo import experiment_run_folder, run_experiment
from ddfilter_lite.comparison.study_files import load_study, studies_dir
from ddfilter_lite.engine.export import compare_runs, export_run, replica_rows

EXAMPLE = studies_dir() / "example-two-state.toml"
N_MC = 20


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    page, results = run_study_file(EXAMPLE, out, n_mc=N_MC, progress=False)
    return out, page, results


def test_report_of_the_two_state_example(example):
    out, page, results = example
    settings = load_study(EXAMPLE)
    assert results.n == N_MC and results.solutions == settings.solutions
    text = page.read_text(encoding="utf-8")
    # self-contained: the figure embedded, nothing fetched
    assert "data:image/svg+xml;base64," in text and not re.search(r'(src|href)="(https?:|//)', text)
    for heading in ("Summary", "Paired comparisons", "Closed form of the Baseline", "Failures"):
        assert f"<h2>{heading}</h2>" in text
    with (out / "summary.csv").open() as f:
        rows = list(csv.DictReader(f))
    assert [r["solution"] for r in rows] == list(settings.solutions)
    fit = results.fit("Direct")[:, 0]
    direct = next(r for r in rows if r["solution"] == "Direct")
    assert float(direct["mean"]) == pytest.approx(np.mean(fit[np.isfinite(fit)]), abs=0, rel=1e-15)
    with (out / "paired.csv").open() as f:
        paired = list(csv.DictReader(f))
    assert {(r["first"], r["second"]) for r in paired} >= {("Direct", "Baseline"), ("Direct", "Standard QR")}
    d = results.fit("Direct")[:, 0] - results.fit("Baseline")[:, 0]
    row = next(r for r in paired if (r["first"], r["second"]) == ("Direct", "Baseline"))
    assert float(row["median"]) == pytest.approx(np.median(d[np.isfinite(d)]))
    assert float(row["ci_low"]) <= float(row["median"]) <= float(row["ci_high"])


def test_baseline_closed_form_against_monte_carlo(example):
    out, _, results = example
    settings = load_study(EXAMPLE)
    closed = baseline_fit(settings.experiment.model, settings.experiment.C2)[0]
    x = results.fit("Baseline")[:, 0]
    mean, se = x.mean(), x.std(ddof=1) / np.sqrt(x.size)
    # Tolerance: the closed form lies within 3.29 standard errors of the Monte-Carlo mean (the 99.9 % interval;
    # a finite validation set biases the fit down by far less than one standard error at N_VL = 1000)
    assert abs(mean - closed) <= 3.29 * se, (closed, mean, se)
    with (out / "baseline.csv").open() as f:
        (row,) = list(csv.DictReader(f))
    assert float(row["closed_form"]) == closed and float(row["mc_mean"]) == pytest.approx(mean, rel=1e-14)
    assert (row["inside"] == "True") == (float(row["ci_low"]) <= closed <= float(row["ci_high"]))
    print(f"closed form {closed:.3f} %, Monte-Carlo mean {mean:.3f} +- {1.96 * se:.3f} % (95 %), n = {x.size}")


def test_a_second_call_reuses_the_stored_run(example):
    out, _, first = example
    _, again = run_study_file(EXAMPLE, out, n_mc=N_MC, progress=False)
    assert again.n_stored == N_MC and np.array_equal(again.fit("Direct"), first.fit("Direct"), equal_nan=True)


def test_export_one_row_per_replica_and_solution(example, tmp_path):
    out, _, results = example
    settings = load_study(EXAMPLE)
    folder = experiment_run_folder(settings.experiment, settings.seed, out / "results", settings.solutions)
    written = export_run(folder, tmp_path)
    with written["csv"].open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == N_MC * len(settings.solutions)
    assert {r["seed"] for r in rows} == {"1"} and {r["n_id"] for r in rows} == {"1000"}
    r = next(r for r in rows if r["replica"] == "7" and r["solution"] == "Standard QR")
    assert float(r["fit_0"]) == results.fit("Standard QR")[7, 0]   # repr round-trips: the same number
    assert float(r["theta_5"]) == results.theta("Standard QR")[7, 5]
    ident = json.loads(written["json"].read_text())
    assert ident["definition"]["C2"] == [[0.0, 1.0]] and ident["seed"] == 1
    assert len(replica_rows(folder)) == len(rows)
    # Parquet (the parquet extra, in the book's environment): the same rows and the same numbers, typed
    import pyarrow.parquet as pq

    table = pq.read_table(export_run(folder, tmp_path / "pq", formats=("parquet",))["parquet"]).to_pylist()
    assert len(table) == len(rows)
    t = next(t for t in table if t["replica"] == 7 and t["solution"] == "Standard QR")
    assert t["fit_0"] == results.fit("Standard QR")[7, 0] and t["theta_5"] == results.theta("Standard QR")[7, 5]
    assert t["seed"] == "1" and t["n_id"] == 1000   # the seed as text, as in the CSV (a seed may be a list)
    with pytest.raises(ValueError, match="formats"):
        export_run(folder, tmp_path, formats=("xlsx",))


def test_compare_runs(example, tmp_path, capsys):
    out, _, _ = example
    settings = load_study(EXAMPLE)
    folder = experiment_run_folder(settings.experiment, settings.seed, out / "results", settings.solutions)
    assert compare_runs(folder, folder) == []
    assert main(["compare-runs", str(folder), str(folder)]) == 0
    assert "no differences" in capsys.readouterr().out
    run_experiment(settings.experiment, N_MC, 2, tmp_path, solutions=settings.solutions, progress=False)
    other = experiment_run_folder(settings.experiment, 2, tmp_path, settings.solutions)
    diffs = compare_runs(folder, other)
    assert diffs[0] == "seed: 1 against 2"
    assert any(d.startswith("array fit_Direct: ") and f"of {N_MC} entries differ" in d for d in diffs)
    assert any(d.startswith("summary Baseline[0] mean: ") for d in diffs)
    # a huge tolerance leaves only the identity
    assert compare_runs(folder, other, atol=1e9) == ["seed: 1 against 2"]
    assert main(["compare-runs", str(folder), str(other), "--rtol", "1e-3"]) == 1
    printed = capsys.readouterr().out
    assert "difference(s) (rtol=0.001, atol=0)" in printed and "seed: 1 against 2" in printed
    assert main(["compare-runs", str(folder), str(tmp_path)]) == 2   # not a run's folder


def test_study_tables_without_baseline_closed_form_for_an_input():
    from ddfilter_lite.engine.results import Results

    e = load_study(studies_dir() / "aerospace.toml").experiment
    fits = {"fit_Baseline": 80 + np.arange(6.0)[:, None] * np.ones((1, 3))}
    res = Results("aerospace", ("Baseline",), fits, np.zeros((6, 1), bool), np.full((6, 1), ""))
    tables = study_tables(res, e)
    assert [r["closed_form"] for r in tables["baseline"]] == [None, None, None]
    assert [r["component"] for r in tables["summary"]] == [0, 1, 2]


def test_study_command_refuses_a_bad_file(tmp_path, capsys):
    assert main(["study", str(tmp_path / "none.toml")]) == 2
    assert "no study file" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "b"\nseed = 1\nn_mc = 5\n[system]\nA = [[0.9]]\n[sizes]\nN_ID = 50\nN_VL = 50\n')
    assert main(["study", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert "system.C is missing" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()   # refused before any work
