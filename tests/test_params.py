"""Bad notebook parameters are refused by name, before the notebook's work: in ./run book and in plain papermill."""

from pathlib import Path

import nbformat
import papermill as pm
import pytest

from booktools import params
from booktools.execution import UnknownParameterError, check_parameters, run_notebook

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


@pytest.mark.parametrize(("kind", "value", "expected"), [
    ("count", "ten", "an integer >= 1"), ("count", 2.5, "an integer >= 1"), ("count", 0, "an integer >= 1"),
    ("count", True, "an integer >= 1"), ("seed", -1, "an integer >= 0"), ("counts", [], "non-empty list"),
    ("counts", [200, 0], "non-empty list"), ("positive?", float("nan"), "finite number > 0"),
    ("path?", 3, "folder as text"), ("one of E1,E3", "E7", "one of ['E1', 'E3']"),
    ("some of E1,E3", ["E1", "E1"], "distinct names"), ("some of E1,E3", "E1", "distinct names"),
    ("vectors", {"x1": []}, "mapping of names"),
])
def test_a_bad_value_is_refused_naming_the_parameter_and_what_it_expects(kind, value, expected):
    with pytest.raises(params.ParameterError, match="parameter 'p' must be") as info:
        params.check({"p": value}, {"p": kind})
    assert expected in str(info.value) and repr(value) in str(info.value)


@pytest.mark.parametrize(("kind", "value"), [("count", 7), ("seed", 0), ("counts", [200, 400]), ("positive?", None),
                                             ("positive?", 0.5), ("path?", "/tmp/x"), ("one of E1,E3", "E3"),
                                             ("some of E1,E3", ["E3"]), ("vectors", {"x2": [0.0, 1.0]})])
def test_a_good_value_passes_unchanged(kind, value):
    assert params.check_value("p", value, kind) is value


def test_an_unknown_kind_is_a_programming_error_not_a_pass():
    with pytest.raises(ValueError, match="unknown parameter kind"):
        params.check_value("p", 1, "cuont")


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_every_notebook_checks_each_of_its_parameters_right_after_declaring_them(path):
    nb = nbformat.read(path, as_version=4)
    declared = set(pm.inspect_notebook(str(path)))
    spec = params.notebook_spec(nb)
    assert set(spec) == declared, f"{path.name}: checks {sorted(spec)}, declares {sorted(declared)}"
    where = [i for i, c in enumerate(nb.cells) if params.CHECK_TAG in c.metadata.get("tags", [])]
    first = next(i for i, c in enumerate(nb.cells) if "parameters" in c.metadata.get("tags", []))
    assert where == [first + 1]
    # the defaults pass their own checks
    defaults = {}
    exec(nb.cells[first].source, {}, defaults)
    params.check(defaults, spec)


@pytest.mark.parametrize(("value", "expected"), [("ten", "an integer >= 1"), (2.5, "an integer >= 1")])
def test_run_book_refuses_a_bad_value_before_any_kernel_starts(value, expected):
    src = ROOT / "notebooks" / "ch07_univariate.ipynb"
    with pytest.raises(UnknownParameterError, match=f"ch07_univariate: parameter 'n_mc' must be {expected}"):
        check_parameters([src], {"n_mc": value})


def test_plain_papermill_gets_the_same_message_from_the_check_cell(tmp_path):
    src = ROOT / "notebooks" / "ch01_history.ipynb"
    error = run_notebook(src, tmp_path / "out.ipynb", tmp_path, {"seed": "ten"})
    # the check cell's position in the executed notebook (from 1): after papermill's injected parameters cell
    cells = nbformat.read(src, as_version=4).cells
    position = next(i for i, c in enumerate(cells) if params.CHECK_TAG in c.metadata.get("tags", [])) + 2
    assert position == 4   # title, parameters, injected parameters, check (the package links close the page)
    assert error is not None and f"cell {position} (position in the executed notebook)" in error, error
    assert "ParameterError: parameter 'seed' must be an integer >= 0 (a seed); got 'ten' (str)" in error, error


def test_a_subset_of_experiments_runs_and_keeps_each_study_s_replicas(tmp_path):
    """``experiments`` works for any subset (issue 27 item 7): beyond_predicted with E3 alone runs, and its E3
    replicas are those of the full run's E3 (each study draws from its own stream, not from its position in
    the subset)."""
    import numpy as np

    from ddfilter_lite.comparison.experiments import univariate_experiment
    from ddfilter_lite.comparison.open_questions import filtered_or_predicted_replica
    from ddfilter_lite.comparison.studies import run_study

    src = ROOT / "notebooks" / "beyond_predicted.ipynb"
    store = tmp_path / "store"
    error = run_notebook(src, tmp_path / "out.ipynb", tmp_path,
                         {"experiments": ["E3"], "n_mc": 8, "n_workers": 1, "results_dir": str(store)})
    assert error is None, error
    executed = nbformat.read(tmp_path / "out.ipynb", as_version=4)
    printed = "".join(o.get("text", "") for c in executed.cells for o in c.get("outputs", []))
    assert "The multivariate study is not among `experiments`" in printed
    # the notebook's E3 replicas, read back from its store, against E3 run as the third study of the full list
    seed = 2024
    before = sorted(p.relative_to(store) for p in store.rglob("*") if p.is_file() and "lock" not in p.name)
    alone = run_study("filtered-or-predicted-E3", filtered_or_predicted_replica, 8, [seed, 2], store,
                      args=(univariate_experiment("E3"),), n_workers=1, chunk_size=10, progress=False)
    after = sorted(p.relative_to(store) for p in store.rglob("*") if p.is_file() and "lock" not in p.name)
    assert after == before, "the notebook stored E3 under another stream than the full run's [seed, 2]"
    fresh = run_study("filtered-or-predicted-E3", filtered_or_predicted_replica, 8, [seed, 2], tmp_path / "fresh",
                      args=(univariate_experiment("E3"),), n_workers=1, chunk_size=10, progress=False)
    assert alone.arrays.keys() == fresh.arrays.keys()
    for key, value in fresh.arrays.items():
        np.testing.assert_array_equal(alone.arrays[key], value, err_msg=key)
