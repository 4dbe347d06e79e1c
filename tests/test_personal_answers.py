"""Personal answers: the teacher's answers of three students' seeds differ, value by value.

The teacher's notebooks of Chapters 2, 3, 5 and 6 are executed (at small parameters) for three
seeds, as the grader computes its references: the first is the seed of the executed export
(conftest.py's ``executed_export``), whose teacher answers are kept and read here, the others
202 and 303; an answer value that is the same
for all three is a value one student can hand another. The allowlist names the few that must
be the same for everyone, each with its reason. Every other answer value must differ across
the three seeds (issue 26, item 4): the exercises whose page works on the thesis's fixed system
or data give each student their own (their own A, Q, R, readings or record length), while the
claims rows keep the page's system.
"""

import shutil
from functools import partial

import pytest
from test_grading import SMALL

from booktools import answers, grading
from booktools.execution import declared_parameters, repo_root, run_concurrently

SEEDS = (SMALL["seed"], 202, 303)   # the first: the executed export's
CHAPTERS = ["ch02_intuition", "ch03_kalman", "ch05_standard", "ch06_direct"]

ALLOWED = {
    ("ex-2-1", "g_increases"): "a yes/no verdict on the trade-off the exercise shows: right means the same for all",
    ("ex-3-2", "consistent"): "a yes/no verdict that the Kalman filter is consistent: true for every seed",
    ("ex-3-3", "right_form"): "the name of the covariance form that matches (the Joseph form): the lesson itself",
    ("ex-5-3", "more_precise"): "which of Q and R is estimated better: a verdict from two choices",
    ("ex-6-3", "arx_white_at_lag1"): "a yes/no verdict of a whiteness test",
    ("ex-6-3", "oe_white_at_lag1"): "a yes/no verdict of a whiteness test",
    ("ex-2-2", "lag"): "a function the student writes, probed at fixed arguments: the formula is the lesson",
    ("ex-5-2", "rank_m1"): "the rank of the m = 1 design is a property of the method, not of the data",
}


@pytest.fixture(scope="module")
def answers_by_seed(tmp_path_factory, executed_export):
    report, _ = executed_export
    cache = tmp_path_factory.mktemp("references")
    tasks, events = {}, []
    for stem in CHAPTERS:
        for seed in SEEDS:
            params = declared_parameters(repo_root() / "notebooks" / f"{stem}.ipynb", {**SMALL, "seed": seed})
            if seed == SMALL["seed"]:   # the export's teacher run: its answers are read, not computed again
                kept = answers.reference_path(report.out / "references", stem, params)
                assert kept.exists(), f"the executed export kept no answers of {stem} for {params}"
                shutil.copy(kept, answers.reference_path(cache, stem, params))
            tasks[stem, seed] = partial(grading.reference_answers, stem, params, cache=cache, events=events)
    computed = {key: values for key, (values, _) in run_concurrently(tasks, 2)}
    assert not events, events   # the export's answers were read as they were kept, none found stale or altered
    return computed


@pytest.mark.book
def test_no_answer_value_is_the_same_for_three_students(answers_by_seed):
    shared = set()
    for stem in CHAPTERS:
        for label, names in answers_by_seed[stem, SEEDS[0]].items():
            for name, value in names.items():
                if all(answers_by_seed[stem, seed][label][name] == value for seed in SEEDS[1:]):
                    shared.add((label, name))
    assert not shared - set(ALLOWED), f"the same for all three seeds: {sorted(shared - set(ALLOWED))}"
    personal = {(label, name) for stem in CHAPTERS for label, names in answers_by_seed[stem, SEEDS[0]].items()
                for name in names} - shared
    for key in (("ex-3-1", "P_inf"), ("ex-3-1", "K_inf"), ("ex-3-1", "pole"), ("ex-6-1", "n_two_state"),
                ("ex-6-1", "n_separate"), ("ex-6-1", "n_univariate"), ("ex-2-3", "n_needed"),
                ("ex-2-2", "lag_sim"), ("ex-3-2", "z_bound"), ("ex-2-4", "settle_day"), ("ex-2-4", "roughness_fast"),
                ("ex-5-1", "cov_formula"), ("ex-6-2", "acf_formula"), ("ex-6-3", "bound_99")):
        assert key in personal, key   # the exercises given personal systems
