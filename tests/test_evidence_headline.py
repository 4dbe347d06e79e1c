"""The headline's evidence: Direct against each rival over every study's stored fits, checked by hand."""

import numpy as np
import pytest

from ddfilter_lite import claims
from ddfilter_lite.comparison import evidence_headline as hl
from ddfilter_lite.comparison.evidence_multivariate import FAILURE_RULES


def _fits(shift, n=40, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(60, 5, n)
    return {"Baseline": q + 5, "Standard QR": q, "Standard QhatRhat": q - 2, "Direct": q + shift}


def _groups():
    uni = {"E1": _fits(0.0, seed=1), "E6": _fits(-1.0, seed=2)}
    multi = {"the book's settings": _fits(3.0, seed=3), "no stability barrier": _fits(2.0, seed=3)}
    sweep = {"univariate N_ID = 50": _fits(1.0, seed=4)}
    return hl.study_groups(uni, multi, sweep)


def test_study_groups_name_the_parts_as_the_ledger_does():
    g = _groups()
    assert sorted(g) == ["multivariate", "sweep: univariate N_ID = 50", "univariate: E1", "univariate: E6"]
    assert {claims.study_of(p) for p in g} == {"univariate", "multivariate", "sweep"}
    with pytest.raises(ValueError, match="not among the multivariate settings"):
        hl.study_groups({"E1": _fits(0)}, {"x": _fits(0)}, {"s": _fits(0)})


def test_paired_parts_and_losses_are_the_paired_medians():
    g = _groups()
    d = hl.paired_parts(g, "Direct", "Standard QhatRhat")
    # Direct = QR + shift and QhatRhat = QR - 2 in every replica: the difference is shift + 2 exactly
    assert d["univariate: E6"]["median"] == pytest.approx(1.0) and d["multivariate"]["ci"] == pytest.approx((5.0, 5.0))
    assert hl.median_loss_parts(g, "Direct")["univariate: E1"] == pytest.approx(5.0)
    with pytest.raises(ValueError, match="has no fits of 'Standard N4SID'"):
        hl.paired_parts(g, "Direct", "Standard N4SID")


def test_the_conclusion_row_judged_on_the_parts_with_the_oracle_beside_it():
    g = _groups()
    r = hl.parts_replicas(g, lambda s: {"diff_cis": {k: v["ci"] for k, v in hl.paired_parts(
        s, "Direct", "Standard QhatRhat").items()}}, seed=1)
    oracle = {"diff_cis": {k: v["ci"] for k, v in hl.paired_parts(g, "Direct", "Standard QR").items()}}
    v = claims.judge("conclusion-direct-sometimes-superior", replicas=r,
                     extra={"the oracle Standard QR (true Q and R)": oracle})
    assert v.verdict.startswith("confirmed") and v.stability == 1.0
    assert v.replicas == {"univariate: E1": 40, "univariate: E6": 40, "multivariate": 40,
                          "sweep: univariate N_ID = 50": 40}
    assert v.extra[0][0] == "the oracle Standard QR (true Q and R)"


def test_paired_under_choices_counts_failures_by_each_rule():
    by = {"s": {"Direct": np.r_[np.full(9, 60.0), np.nan], "Standard QR": np.full(10, 50.0)}}
    out = hl.paired_under_choices(by, "Direct", "Standard QR")["s"]
    assert out[FAILURE_RULES[0]]["median"] == 10.0 and out[FAILURE_RULES[0]]["n"] == 9
    assert out[FAILURE_RULES[1]]["failed_a"] == 1 and out[FAILURE_RULES[1]]["n"] == 10


def test_select_parts_keeps_the_few_sample_parts():
    g = _groups()
    few = hl.select_parts(g, lambda p: p.endswith("E6") or "N_ID = 50" in p)
    assert sorted(few) == ["sweep: univariate N_ID = 50", "univariate: E6"]
    with pytest.raises(ValueError, match="no part of"):
        hl.select_parts(g, lambda p: False)
