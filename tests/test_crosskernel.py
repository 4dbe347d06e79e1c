"""The same verdicts and printed numbers under other BLAS kernels (issue 23; booktools.crosskernel)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import nbformat
import numpy as np
import pytest

from booktools import crosskernel
from booktools.crosskernel import KernelRun, agree, compare, printed_glue, printed_outputs
from booktools.report import (
    median_ci_text,
    median_interval_text,
    median_text,
    quantile_se,
    quantile_text,
    sampling_decimals,
)
from ddfilter_lite.claims.digits import interval_text_to_error, rounded_text


def test_agree_to_the_digits_printed():
    assert agree("fit 81.17 [80.90, 81.40]", "fit 81.18 [80.90, 81.39]")        # one unit: a rounding boundary
    assert not agree("fit 81.17", "fit 81.19")                                  # two units: too many digits printed
    assert agree("0.005 .. 0.019", "0.0050 .. 0.019")                           # to the digits both print
    assert not agree("0.005", "0.007")
    assert not agree("3 failed", "3 passed") and not agree("a 1", "a 1 2")      # words and layout exactly
    assert agree("214 failed", "215 failed") and not agree("214 failed", "216 failed")
    assert not agree("1e-05", "2e-05")                                          # exponents are never rounded digits
    assert agree("27000", "26000") and agree("-1020", "-1030") and not agree("-1020", "-1040")   # to thousands, tens
    assert not agree("27000", "26500") and not agree("0", "2")


def test_stability_shares_agree_within_their_binomial_error():
    """A share of 200 resamples has standard error sqrt(p (1 - p) / 200): 3.2 % at 70 %, 1.2 % at 97 %."""
    row = "seed [2022, 7]; 1000 replicas; same verdict in {} % of 200 resamples"
    assert crosskernel.stability_tolerance(70, 68, 200) == pytest.approx(2 * (0.69 * 0.31 / 200) ** 0.5 * 100)
    assert agree(row.format(70), row.format(68))          # the Haswell / Prescott pair of issue 23: 2 < 6.5
    assert agree(row.format(70), row.format(64))          # 6 points: inside two standard errors (6.6)
    assert not agree(row.format(70), row.format(60))      # 10 points: outside
    assert not agree(row.format(99), row.format(95))      # near 100 % the error is small (2.1 at 97 %)
    assert agree(row.format(100), row.format(99))         # one unit is always allowed
    assert not agree(row.format(70), row.format(70).replace("200", "100"))   # another count of resamples
    assert not agree(row.format(70) + " 81.17", row.format(70) + " 81.19")   # the other numbers stay strict


def _notebook(glued, markdown, printed=""):
    nb = nbformat.v4.new_notebook()
    code = nbformat.v4.new_code_cell("...")
    for name, value in glued.items():
        code.outputs.append(nbformat.v4.new_output(
            "display_data", data={"application/papermill.record/text/plain": value},
            metadata={"scrapbook": {"name": name, "mime_prefix": "application/papermill.record/"}}))
    if printed:
        code.outputs.append(nbformat.v4.new_output("stream", name="stdout", text=printed))
    nb.cells = [nbformat.v4.new_markdown_cell(markdown), code]
    return nb


def test_printed_glue_formats_as_the_page_does():
    nb = _notebook({"x": "0.123456", "v": "'confirmed'", "n": "200"},
                   "x is {glue:text}`x:.2f`, the verdict {glue:text}`v`, n = {glue:}`n`; {glue:text}`missing:.1f`")
    assert printed_glue(nb) == {"x:.2f": "0.12", "v": "confirmed", "n": "200"}


def test_printed_outputs_mask_the_seconds():
    a = printed_outputs(_notebook({}, "", "E6 done in 12.3 s, median 81.17\n"))
    b = printed_outputs(_notebook({}, "", "E6 done in 9.8 s, median 81.17\n"))
    assert a == b == {"cell 1": "E6 done <computed or stored>, median 81.17"}
    # one kernel type found the replicas stored by an earlier run, the other computed them
    c = printed_outputs(_notebook({}, "", "E1: 200 replicas (stored results); failed 0\n"))
    d = printed_outputs(_notebook({}, "", "E1: 200 replicas in 31.2 s; failed 0\n"))
    assert c == d == {"cell 1": "E1: 200 replicas <computed or stored>; failed 0"}


def _write_run(folder, verdict, value, table):
    (folder / "claims").mkdir(parents=True)
    (folder / "claims" / "ch07_univariate.json").write_text(json.dumps([{"id": "7.1.7-x", "verdict": verdict}]))
    nbformat.write(_notebook({"d": value}, "d = {glue:text}`d:+.2f`", table), folder / "ch07_univariate.ipynb")
    return KernelRun(folder.name, folder)


def test_compare_reports_a_flipped_verdict_a_printed_value_and_a_table(tmp_path):
    a = _write_run(tmp_path / "default", "confirmed", "0.4012", "| E6 | 81.17 |\n")
    same = _write_run(tmp_path / "same", "confirmed", "0.4049", "| E6 | 81.18 |\n")
    other = _write_run(tmp_path / "Prescott", "refuted", "0.4312", "| E6 | 81.47 |\n")
    assert compare([a, same]) == []
    diffs = {(d.what, d.name): d.values for d in compare([a, other])}
    assert diffs[("verdict", "7.1.7-x")] == {"default": "confirmed", "Prescott": "refuted"}
    assert diffs[("glue", "d:+.2f")] == {"default": "+0.40", "Prescott": "+0.43"}
    assert diffs[("output", "cell 1")] == {"default": "line 1: | E6 | 81.17 |", "Prescott": "line 1: | E6 | 81.47 |"}


def test_quantile_standard_error_matches_the_sampling_spread():
    # the spread of the sample median and 5 % quantile over 400 draws of n = 2000 normal values,
    # against the order-statistics estimate from each draw (its mean over the draws): the
    # asymptotic standard errors are sqrt(pi / 2 / n) = 0.028 and 0.049
    rng = np.random.default_rng(11)
    draws = rng.normal(size=(400, 2000))
    for q in (0.5, 0.05):
        spread = np.std(np.quantile(draws, q, axis=1))
        estimate = np.mean([quantile_se(d, q) for d in draws])
        assert estimate == pytest.approx(spread, rel=0.25)


def test_quantile_text_prints_no_digit_finer_than_the_sampling_error():
    # the last digit's unit is the power of ten nearest the error (within a factor sqrt(10))
    assert sampling_decimals(0.03) == 2 and sampling_decimals(0.0099) == 2 and sampling_decimals(0.0029) == 3
    assert sampling_decimals(40.0) == -2 and sampling_decimals(7.1) == -1 and sampling_decimals(3.0) == 0
    assert sampling_decimals(0.0) == 4 and sampling_decimals(float("nan")) == 4
    rng = np.random.default_rng(3)
    wide = 100 * rng.normal(size=200)
    assert quantile_text(wide, 0.05).endswith("0") and "." not in quantile_text(wide, 0.05)   # se about 20: tens
    assert quantile_text(rng.normal(size=20000), 0.5).count(".") == 1
    assert quantile_text([np.nan, np.inf], 0.5) == "-"
    with pytest.raises(ValueError, match="q must lie in"):
        quantile_se([1.0, 2.0], 1.5)


def test_rounded_text_to_tens_and_never_minus_zero():
    assert rounded_text(-1022.4, -1) == "-1020" and rounded_text(-1024.9, -1) == "-1020"   # the pair of issue 23
    assert rounded_text(-0.3, 0) == "0" and rounded_text(-0.3, 0, signed=True) == "+0"
    assert rounded_text(3.16, 1, signed=True) == "+3.2" and rounded_text(float("-inf"), 2) == "-inf"


def test_two_runs_closer_than_the_printed_unit_agree_on_the_page():
    """The guarantee behind the rule: values less than one printed unit apart print at most one unit apart."""
    rng = np.random.default_rng(5)
    for _ in range(2000):
        se = 10 ** rng.uniform(-3, 3)
        a = rng.normal(scale=100 * se)
        unit = 10.0 ** -sampling_decimals(se)
        b = a + rng.uniform(-0.999, 0.999) * unit
        d = sampling_decimals(se)
        assert agree(rounded_text(a, d), rounded_text(b, d))
    # and what they may not do: two units apart is a difference
    assert not agree(rounded_text(31.23, 0), rounded_text(32.64, 0))


def test_paired_medians_print_to_their_interval():
    """The multivariate page's no-barrier medians under SkylakeX and Prescott (200 replicas): +3.16 [+0.16,
    +5.67] against +3.07 [+0.39, +5.26], and the counted ones with an interval that failures made infinite."""
    skx = {"median": 3.16, "ci": (0.16, 5.67)}
    prescott = {"median": 3.07, "ci": (0.39, 5.26)}
    # ends rounded outward: the printed interval holds the computed one
    assert median_interval_text(skx) == "+3 [+0, +6]" and median_interval_text(prescott) == "+3 [+0, +6]"
    assert agree(median_interval_text(skx), median_interval_text(prescott))
    # an interval a fifth as wide (25 times the replicas) gives a decimal
    assert median_interval_text({"median": 3.12, "ci": (2.61, 3.58)}) == "+3.1 [+2.6, +3.6]"
    counted = {"median": -1.72, "ci": (-np.inf, 2.25)}
    assert median_text(counted) == "-2" and median_ci_text(counted) == "[-inf, +3]"   # 2.25 rounded up
    # the ALS-selection medians (100 replicas): the solver's pick moved one replica from a fit to a failure
    assert interval_text_to_error((31.23, 58.93), signed=False) == interval_text_to_error((32.64, 58.93), signed=False)


def test_a_variable_mapped_to_none_is_removed_from_the_kernel_environment(tmp_path, monkeypatch):
    """The cross-kernel check's "default" kernel type: OPENBLAS_CORETYPE removed, whatever this process has."""
    from booktools.execution import run_notebook

    monkeypatch.setenv("OPENBLAS_CORETYPE", "Prescott")
    monkeypatch.setenv("DDFILTER_TEST_KEPT", "kept")
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("import os; print(os.environ.get('OPENBLAS_CORETYPE', '(unset)'), "
                                          "os.environ['DDFILTER_TEST_KEPT'], os.environ['DDFILTER_TEST_ADDED'])")]
    src = tmp_path / "env.ipynb"
    nbformat.write(nb, src)
    assert run_notebook(src, tmp_path / "out.ipynb", tmp_path,
                        env={"OPENBLAS_CORETYPE": None, "DDFILTER_TEST_ADDED": "added"}) is None
    out = nbformat.read(tmp_path / "out.ipynb", as_version=4)
    assert out.cells[0].outputs[0]["text"].split() == ["(unset)", "kept", "added"]


@pytest.mark.crosskernel
def test_chapter_7_gives_the_same_verdicts_and_printed_numbers_under_two_kernel_types(tmp_path):
    """Reduced Chapter 7 (both studies) under the machine's own OpenBLAS kernels and under Prescott's.

    "default" removes OPENBLAS_CORETYPE from the notebooks' environment (a session or CI job that sets it
    would otherwise compare one kernel type with itself or a chosen one): the CPU picks, SkylakeX on an
    AVX-512 machine, Haswell on one with AVX2 only (Zen), so on CI's unknown CPU too the pair is the
    CPU's own kernels against Prescott's, checked to be two kernel types below."""
    kernels = ["default", "Prescott"]
    store = Path(__file__).resolve().parents[1] / "_build" / "montecarlo"   # ./run book's replicas, if any
    runs = crosskernel.run_under_kernels(crosskernel.CHECKED, kernels, tmp_path, crosskernel.REDUCED,
                                         log=lambda *a: None, results_dir=store)
    assert not [r.errors for r in runs if r.errors]
    # the two runs really used two kernel types (OpenBLAS names its Prescott set "Katmai" in some builds)
    def architecture(**extra):
        env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"} | extra
        return subprocess.run([sys.executable, "-c", "import numpy, threadpoolctl; "
                               "print(threadpoolctl.threadpool_info()[0]['architecture'])"],
                              env=env, capture_output=True, text=True, check=True).stdout.strip()

    assert architecture() != architecture(OPENBLAS_CORETYPE="Prescott")
    verdicts = crosskernel.verdicts(runs[0].folder)
    assert len(verdicts) >= 30   # the rows these pages judge
    diffs = compare(runs)
    # every verdict must agree: strict
    flipped = [d for d in diffs if d.what == "verdict"]
    assert not flipped, "\n".join(map(str, flipped))
    # every glued value and printed line agrees to the digits it prints (stability shares within their binomial
    # error): strict. Between SkylakeX and Prescott the multivariate page printed paired medians (+3.16 against
    # +3.07 in intervals about five points wide) and its ALS-selection medians to two decimals, finer than the
    # replicas determine; they are now printed to their sampling error (ddfilter_lite.claims.digits)
    printed = [d for d in diffs if d.what != "verdict"]
    assert not printed, "printed numbers differ between kernel types:\n" + "\n".join(map(str, printed))


def test_an_undrawn_figure_is_made_closed_and_writes_nothing(tmp_path, monkeypatch):
    """The cross-kernel runs compare text and verdicts; their figures are made but not drawn (ENV_FIGURES_UNDRAWN)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from booktools import figures

    monkeypatch.setenv(figures.ENV_FIGURE_DIR, str(tmp_path))
    monkeypatch.setenv(figures.ENV_FIGURES_UNDRAWN, "1")
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    assert figures.show_figure(fig, "7.9") is None
    assert not plt.fignum_exists(fig.number) and not list(tmp_path.iterdir())
    with pytest.raises(KeyError, match="not in data/thesis_figures.json"):   # the number is still checked
        figures.show_figure(fig, "99.99")
    monkeypatch.setenv(figures.ENV_FIGURES_UNDRAWN, "0")          # any other value: drawn, linted, saved
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    try:
        figures.show_figure(fig, "7.9")
        drawn = (tmp_path / figures.figure_registry()["7.9"].file).exists()
    except figures.FigureLintError:
        drawn = True                                      # the lint ran on the drawn figure
    assert drawn
