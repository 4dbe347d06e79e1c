"""Chapter 1: Table 1.1 checked against the thesis's bibliography; the timeline figure."""

import copy

import matplotlib

matplotlib.use("Agg")

from booktools import plots  # noqa: E402
from booktools.chapters import ch01  # noqa: E402
from ddfilter_lite import history, thesis_data  # noqa: E402


def test_table_1_1_has_the_printed_rows():
    rows = history.table_1_1()
    assert len(rows) == 17
    assert (rows[0].authors, rows[0].year, rows[0].ref) == ("Kolmogorov", 1941, 103)
    assert (rows[-1].authors, rows[-1].year, rows[-1].ref) == ("Julier & Uhlmann", 1997, 198)
    assert sum(r.exact for r in rows) == 12  # "exact" and "exact solution of ..." rows


def test_the_check_finds_the_four_disagreements_of_the_thesis():
    issues = history.check_history()
    by_kind = {(i.kind, i.where) for i in issues}
    assert by_kind == {
        ("reference", "Gordon, Salmond, & Smith (1993) [103]"),
        ("order", "Stratonovich (1960)"),
        ("order", "Kailath (1970)"),
        ("year", "Sec. 1.4.2: Del Moral names the particle filter"),
    }
    (ref,) = [i for i in issues if i.kind == "reference"]
    assert "[103] is Kolmogorov (1941)" in ref.detail and "the work meant is [84]" in ref.detail


def test_a_consistent_table_passes_and_each_kind_of_slip_is_caught():
    data = thesis_data.load("ch01_history")
    fixed = copy.deepcopy(data)
    rows = fixed["table_1_1"]
    rows[15]["ref"] = 84
    rows.sort(key=lambda r: r["year"])
    fixed["milestones"] = [m for m in fixed["milestones"] if m["ref"] != 68]
    assert history.check_history(fixed) == []
    wrong_year = copy.deepcopy(fixed)
    wrong_year["table_1_1"][0]["year"] = 1940     # Kolmogorov's [103] is from 1941
    kinds = sorted(i.kind for i in history.check_history(wrong_year))
    assert kinds == ["year"]
    missing = copy.deepcopy(fixed)
    missing["table_1_1"][0]["ref"] = 999
    assert [i.detail for i in history.check_history(missing)] == ["[999] is not in the transcribed bibliography"]


def test_scope_classes_follow_the_comment_column():
    scopes = {r.authors: history.scope_class(r) for r in history.table_1_1()}
    assert scopes["Wiener"] == "linear, stationary"
    assert scopes["Kalman"] == "linear, non-stationary"        # "LQG, non-stationary, discrete"
    assert scopes["Kailath"] == "linear, non-stationary"
    assert scopes["Zakai"] == scopes["Julier & Uhlmann"] == "nonlinear"


def test_the_timeline_draws_one_marker_per_row_and_milestone():
    fig, ax = plots.new_figure(width=8, height=5)
    ch01.draw_timeline(ax)
    data = thesis_data.load("ch01_history")
    markers = [ln for ln in ax.lines if ln.get_marker() in ("o", "D")]
    assert len(markers) == len(data["table_1_1"]) + len(data["milestones"])
    years = sorted(float(ln.get_xdata()[0]) for ln in markers)
    assert years[0] == 1900 and years[-1] == 1997
    open_markers = [ln for ln in markers if ln.get_marker() == "o" and ln.get_markerfacecolor() == "white"]
    assert len(open_markers) == 5   # the approximate solutions
    matplotlib.pyplot.close(fig)
