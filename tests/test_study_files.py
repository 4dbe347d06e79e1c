"""Study files: the book's experiments read from data/studies are the thesis's experiments, array for array;
bad files are refused naming the key."""

import dataclasses

import numpy as np
import pytest

from ddfilter_lite.comparison.experiments import SOLUTIONS, aerospace_experiment, univariate_experiment
from ddfilter_lite.comparison.study_files import StudyFileError, load_study, studies_dir

MODEL_FIELDS = ("A", "B", "C", "D", "G", "Q", "R", "x0_mean", "P0")


def assert_same_experiment(a, b):
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if f.name == "model":
            for k in MODEL_FIELDS:
                xa, ya = np.asarray(getattr(x, k)), np.asarray(getattr(y, k))
                assert xa.shape == ya.shape and np.array_equal(xa, ya), k   # the same bits
        elif isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert x is not None and y is not None and x.shape == y.shape and np.array_equal(x, y), f.name
        else:
            assert x == y, f.name


@pytest.mark.parametrize("name", ["E1", "E2", "E3", "E4", "E5", "E6"])
def test_table_7_1_study_files_are_the_thesis_experiments(name):
    study = load_study(studies_dir() / f"{name}.toml")
    assert_same_experiment(study.experiment, univariate_experiment(name))
    assert study.seed == (2022, int(name[1:])) and study.n_mc == 1000 and study.solutions == SOLUTIONS


def test_aerospace_study_file_is_the_multivariate_example():
    study = load_study(studies_dir() / "aerospace.toml")
    assert_same_experiment(study.experiment, aerospace_experiment())
    assert study.seed == (2022, 7)


def test_example_two_state_file():
    study = load_study(studies_dir() / "example-two-state.toml")
    e = study.experiment
    assert e.nz == 1 and np.array_equal(e.C2, [[0.0, 1.0]]) and e.Sigma_x.shape == (2, 2)
    assert study.solutions == SOLUTIONS


BASE = {"name": "s", "seed": 1, "n_mc": 5, "sizes": {"N_ID": 100, "N_VL": 100},
        "system": {"A": [[0.9]], "C": [[1.0]], "Q": [[1.0]], "R": [[1.0]], "Sigma_e": [[0.1]]}}


def _with(path, value):
    doc = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    *head, last = path.split(".")
    table = doc
    for h in head:
        table = table.setdefault(h, {})
    if value is KeyError:
        del table[last]
    else:
        table[last] = value
    return doc


@pytest.mark.parametrize("path, value, match", [
    ("system.A", KeyError, "system.A is missing"),
    ("system.A", [[0.9, 0.1]], "system.A: expected a square matrix"),
    ("system.Q", [[1.0, 0.0], [0.0, 1.0]], r"system.Q: expected a covariance matrix of shape \(1, 1\)"),
    ("system.C", [[1.0, 2.0]], r"system.C: expected 1 column"),
    ("system.C2", [[1.0, 0.0]], r"system.C2: expected 1 column"),
    ("system.Sigma_e", [[-1.0]], "Sigma_e: .*positive semidefinite"),
    ("system.noise_values", "variance", "system.noise_values: expected one of"),
    ("system.Qq", 1.0, "unknown key.*system.Qq"),
    ("sizes.N_ID", 0, "sizes.N_ID: expected a whole number of at least 1"),
    ("n_mc", 2.5, "n_mc: expected a whole number"),
    ("seed", -1, "seed: expected a non-negative integer"),
    ("solutions", ["Direct", "Kalman"], r"solutions: expected names from .* unknown \['Kalman'\]"),
    ("input.kind", "white", "input.kind: expected 'none': the system has no B"),
    ("options.filter_start", "end", "options.filter_start: expected one of"),
    ("bogus", 1, "unknown key.*bogus"),
])
def test_bad_study_files_name_the_key(path, value, match):
    with pytest.raises(StudyFileError, match=match):
        load_study(_with(path, value))


def test_inputs_and_standard_deviations(tmp_path):
    doc = _with("system.B", [[1.0]])
    with pytest.raises(StudyFileError, match="input.kind: expected an input"):
        load_study(doc)
    doc["input"] = {"kind": "white", "covariance": [[4.0]], "seed": 3}
    u = load_study(doc).experiment.u
    assert u.shape == (200, 1) and np.array_equal(u, load_study(doc).experiment.u)  # drawn once, from its seed
    assert 3.0 < np.var(u) < 5.0
    np.savetxt(tmp_path / "u.csv", np.arange(200.0)[:, None], delimiter=",")
    doc["input"] = {"kind": "file", "path": "u.csv"}
    assert np.array_equal(load_study(doc, base=tmp_path).experiment.u[:, 0], np.arange(200.0))
    doc["input"] = {"kind": "file", "path": "missing.csv"}
    with pytest.raises(StudyFileError, match="input.path: expected an existing file"):
        load_study(doc, base=tmp_path)
    sd = _with("system.noise_values", "standard deviation")
    sd["system"].update(Q=0.5, R=2.0, Sigma_e=0.1)
    e = load_study(sd).experiment
    assert (e.model.Q[0, 0], e.model.R[0, 0], e.Sigma_e[0, 0]) == (0.25, 4.0, 0.1 ** 2)
    # z = x2 without a state measurement: the standard solutions are left out by default, refused when asked
    two = _with("system.A", [[0.6, 0.5], [0.0, 0.9]])
    two["system"].update(C=[[1.0, 0.0]], Q=[[0.1, 0.0], [0.0, 0.1]], C2=[[0.0, 1.0]])
    assert load_study(two).solutions == ("Baseline", "Direct", "Direct ARX")
    two["solutions"] = ["Standard QR"]
    with pytest.raises(StudyFileError, match="solutions: .*Sigma_x"):
        load_study(two)


def test_a_file_that_is_not_toml(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n", encoding="utf-8")
    with pytest.raises(StudyFileError, match="bad.toml: not a valid TOML file"):
        load_study(bad)
    with pytest.raises(FileNotFoundError, match="no study file"):
        load_study(tmp_path / "none.toml")
