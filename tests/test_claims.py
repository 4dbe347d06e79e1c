"""The claims ledger: every rule gives each of its verdicts on inputs built for it, the registry in
data/claims.json is valid, the judge turns findings into the fixed vocabulary, and the ledger reports
registered claims that a run did not judge."""

import copy
import json

import numpy as np
import pytest

from ddfilter_lite import claims as cl
from ddfilter_lite import thesis_data
from ddfilter_lite.claims import (
    CENTRED_K,
    CONFIRMED,
    CONFIRMED_UNDER_SETTINGS,
    FEW_POINTS,
    NOT_TESTABLE,
    PARTLY,
    PILE_UP_SHARE,
    REFUTED,
    SAME_TOL,
    VERDICTS,
    ClaimError,
)

# -- the rules, one verdict at a time -----------------------------------------------------------------------------------


def status(finding):
    return finding.status


def test_same_holds_inside_the_band_and_at_its_edges():
    assert status(cl.same((-0.3, 0.4))) == "holds"
    assert status(cl.same((-SAME_TOL, SAME_TOL))) == "holds"          # the edges belong to the band
    assert status(cl.same((-2.0, 2.0), tol=2.0)) == "holds"


def test_same_fails_outside_and_is_undecided_across_the_edge():
    assert status(cl.same((1.2, 1.9))) == "fails"
    assert status(cl.same((-3.0, -1.0001))) == "fails"
    assert status(cl.same((0.5, 1.0001))) == "undecided"               # just past the edge: more replicas decide
    assert status(cl.same((-1.5, 1.5))) == "undecided"


def test_beats_every_verdict():
    assert status(cl.beats((0.01, 2.0))) == "holds"
    assert status(cl.beats((0.31, 0.54))) == "partial"                 # ahead, within the equivalence band
    assert status(cl.beats((0.2, SAME_TOL))) == "partial"              # the band's edge belongs to the band
    assert status(cl.beats((0.2, SAME_TOL + 1e-9))) == "holds"
    assert status(cl.beats((0.0, 2.0))) == "undecided"                 # zero is not above zero, band exceeded
    assert status(cl.beats((-0.4, 0.3))) == "fails"                    # the same, not better
    assert status(cl.beats((-SAME_TOL, SAME_TOL))) == "fails"
    assert status(cl.beats((-3.0, -0.1))) == "fails"                   # the other is better
    assert status(cl.beats((-0.2, 3.0))) == "undecided"


def test_beats_never_reads_as_the_same():
    # one difference reads as "beats" or as "the same" (issue 24 review): never as both
    grid = [(lo, hi) for lo in np.linspace(-2.5, 2.5, 21) for hi in np.linspace(-2.5, 2.5, 21) if lo <= hi]
    for ci in grid:
        b, s = cl.beats(ci).status, cl.same(ci).status
        assert not (b == "holds" and s == "holds"), ci
        if s == "holds" and ci[0] > 0:
            assert b == "partial" and "within the equivalence band" in cl.beats(ci).sentence, ci


def test_beats_any():
    assert status(cl.beats_any({"E1": (-0.2, 0.2), "multi": (1.0, 3.0)})) == "holds"
    assert status(cl.beats_any({"E1": (-0.2, 0.2), "E2": (0.3, 0.6)})) == "partial"   # ahead only within the band
    assert status(cl.beats_any({"E1": (1.2, 1.4), "E2": (0.3, 0.6)})) == "holds"
    assert status(cl.beats_any({"E1": (-0.2, 0.2), "E2": (-3.0, -1.0)})) == "fails"
    assert status(cl.beats_any({"E1": (-0.2, 0.2), "E2": (-0.5, 3.0)})) == "undecided"
    with pytest.raises(ClaimError, match="non-empty mapping"):
        cl.beats_any((0.1, 0.2))


def test_close_to_at_its_relative_tolerance():
    assert status(cl.close_to(23.4, 24.0)) == "holds"
    assert status(cl.close_to(26.4, 24.0)) == "holds"                   # exactly 10 %
    assert status(cl.close_to(26.41, 24.0)) == "fails"
    assert status(cl.close_to(24.0, 20.0)) == "fails"                   # 20 % off
    assert status(cl.close_to(24.0, 20.0, rel_tol=0.25)) == "holds"
    with pytest.raises(ClaimError, match="non-zero reference"):
        cl.close_to(0.1, 0.0)


def test_close_to_prints_a_tiny_tolerance_and_difference_with_their_digits():
    # a relative tolerance of 1e-6 is 0.0001 %, not "0 %"; a difference of 3e-9 relative is 3e-07 %
    sentence = cl.close_to(0.5 * (1 + 3e-9), 0.5, rel_tol=1e-6).sentence
    assert sentence.endswith("is 3e-07 % from 0.5, within 0.0001 %")
    assert cl.close_to(21.0, 20.0).sentence.endswith("is 5 % from 20, within 10 %")
    assert cl.close_to(20.5, 20.0).sentence.endswith("is 2.5 % from 20, within 10 %")


def test_matches_equals_and_intervals():
    assert status(cl.matches(1e-12)) == "holds"
    assert status(cl.matches(cl.MATCH_ATOL)) == "holds"
    assert status(cl.matches(2e-8)) == "fails"
    assert status(cl.matches(5e-7, atol=1e-6)) == "holds"
    with pytest.raises(ClaimError, match="non-negative"):
        cl.matches(-1.0)
    assert status(cl.equals(85.0, 75.0)) == "fails"
    assert status(cl.equals(15, 15)) == "holds"
    assert status(cl.equals("E6", "E6")) == "holds"
    assert status(cl.same_interval((82.0, 88.0), (82, 88))) == "holds"
    assert status(cl.same_interval((81.0, 83.0), (82, 88))) == "fails"
    with pytest.raises(ClaimError, match="low <= high"):
        cl.same_interval((3.0, 1.0), (1, 3))


def test_centred_and_biased_at_k_standard_errors():
    # mean exactly k standard errors from the truth: still centred, not yet biased
    x = np.array([-1.0, 1.0, -1.0, 1.0])           # mean 0, sd 2/sqrt(3), se 1/sqrt(3)
    se = x.std(ddof=1) / np.sqrt(x.size)
    at_k = -CENTRED_K * se
    assert status(cl.centred(x, at_k)) == "holds"
    assert status(cl.biased(x, at_k)) == "fails"
    beyond_k = at_k * 1.001
    assert status(cl.centred(x, beyond_k)) == "fails"
    assert status(cl.biased(x, beyond_k)) == "holds"
    # seeded Monte-Carlo draws: unbiased draws are centred, shifted ones are biased
    rng = np.random.default_rng(4)
    draws = rng.normal(0.8, 0.1, size=400)
    assert status(cl.centred(draws, 0.8)) == "holds"
    assert status(cl.biased(draws + 0.05, 0.8)) == "holds"
    # NaN (failed replicas) are dropped, but two finite values are needed
    assert cl.centred(np.r_[draws, np.nan], 0.8).numbers["n"] == 400
    with pytest.raises(ClaimError, match="at least 2 finite"):
        cl.centred([np.nan, 1.0], 1.0)


def test_a_rule_applied_part_by_part_says_which_parts_hold():
    rng = np.random.default_rng(5)
    good, bad = rng.normal(1.0, 0.1, 300), rng.normal(1.3, 0.1, 300)
    f = cl.centred({"A": good, "C": bad}, {"A": 1.0, "C": 1.0})
    assert f.status == "partial" and [p[:2] for p in f.parts] == [("A", "holds"), ("C", "fails")]
    assert "holds for A" in f.sentence and "not for C" in f.sentence
    assert cl.centred({"A": good, "C": good}, 1.0).status == "holds"    # a scalar truth serves every part
    assert cl.centred({"A": bad, "C": bad}, 1.0).status == "fails"
    with pytest.raises(ClaimError, match="parts of truth"):
        cl.centred({"A": good}, {"B": 1.0})
    with pytest.raises(ClaimError, match="has no parts"):
        cl.centred({}, 1.0)
    # undecided parts: with a holding part it is partial, with only failing ones it fails
    assert cl.same({"a": (-0.1, 0.1), "b": (0.5, 1.5)}).status == "partial"
    assert cl.same({"a": (2.0, 3.0), "b": (0.5, 1.5)}).status == "fails"
    assert cl.same({"a": (0.5, 1.5), "b": (0.5, 1.5)}).status == "undecided"


def test_consistent_with_and_max_z_within():
    assert status(cl.consistent_with(0.87, 0.05, 1.0)) == "holds"       # -2.6 standard errors
    assert status(cl.consistent_with(0.80, 0.05, 1.0)) == "fails"       # -4
    with pytest.raises(ClaimError, match="se must be positive"):
        cl.consistent_with(1.0, 0.0, 1.0)
    f = cl.max_z_within(2.0, 1)
    assert f.status == "holds" and f.numbers["bound"] == pytest.approx(2.5758, abs=1e-4)  # 99 % two-sided, one normal
    assert status(cl.max_z_within(2.6, 1)) == "fails"
    assert status(cl.max_z_within(3.5, 100)) == "holds"                 # the bound grows with the number of entries


def test_inside_bounds_allows_the_chance_count_of_violations():
    # 25 lags at 99 % bounds: Binomial(25, 0.01) has its 99 % quantile at 2
    assert cl.inside_bounds(0, 25).status == "holds"
    assert cl.inside_bounds(2, 25).numbers["allowed"] == 2
    assert cl.inside_bounds(2, 25).status == "holds"
    assert cl.inside_bounds(3, 25).status == "fails"
    assert cl.inside_bounds(6, 50).status == "fails"
    with pytest.raises(ClaimError, match="n_outside <= n_lags"):
        cl.inside_bounds(30, 25)


def test_outside_at_exact_partial_and_failing():
    assert cl.outside_at([1], [1]).status == "holds"
    assert cl.outside_at([], []).status == "holds"
    assert cl.outside_at([1, 2], [1]).status == "partial"              # the expected lag and more
    assert cl.outside_at([1, 2, 3, 4, 5, 6], [-1]).status == "fails"
    assert cl.outside_at([], [1]).status == "fails"
    f = cl.outside_at({"e1": [1, 2, 3], "e2": [], "e3": [1]}, {"e1": [1], "e2": [], "e3": [1]})
    assert f.status == "partial" and [p[1] for p in f.parts] == ["partial", "holds", "holds"]


def test_within_beyond_white_and_none_found():
    assert cl.within(0.02, 0.0333).status == "holds"
    assert cl.within(-0.0333, 0.0333).status == "holds"                 # the bound itself is inside
    assert cl.within(0.2, 0.0333).status == "fails"
    assert cl.beyond(0.2, 0.0333).status == "holds"
    assert cl.beyond(0.0333, 0.0333).status == "fails"
    assert cl.white(0.5).status == "holds" and cl.white(cl.WHITE_ALPHA).status == "holds"
    assert cl.white(0.009).status == "fails"
    assert cl.not_white(1e-12).status == "holds" and cl.not_white(0.3).status == "fails"
    assert cl.none_found(0).status == "holds" and cl.none_found(1).status == "fails"


def test_comparisons_and_ranges():
    assert cl.less_than(2.0, 6.0).status == "holds" and cl.less_than(6.0, 6.0).status == "fails"
    assert cl.greater_than(0.1, 0.0).status == "holds" and cl.greater_than(0.0, 0.0).status == "fails"
    assert cl.at_least(0.0, 0.0).status == "holds" and cl.at_least(-1e-9, 0.0).status == "fails"
    assert cl.at_most(6.0, 6.0).status == "holds" and cl.at_most(6.01, 6.0).status == "fails"
    assert cl.in_range(2, 2, 10).status == "holds" and cl.in_range(10, 2, 10).status == "fails"
    with pytest.raises(ClaimError, match="low < high"):
        cl.in_range(1, 3, 3)
    lo, hi = FEW_POINTS
    assert cl.a_few_points(lo).status == "holds" and cl.a_few_points(4.2).status == "holds"
    assert cl.a_few_points(1.3).status == "fails" and cl.a_few_points(hi).status == "fails"
    assert cl.piles_up(0.41).status == "holds" and cl.piles_up(PILE_UP_SHARE).status == "holds"
    assert cl.piles_up(0.0).status == "fails"
    with pytest.raises(ClaimError, match="fraction"):
        cl.piles_up(41)
    f = cl.piles_up({"R": 0.41, "Q[0,0]": 0.0})
    assert f.status == "partial" and "holds for R" in f.sentence


def test_monotone_series():
    assert cl.increasing([0.01, 0.02, 0.05]).status == "holds"
    assert cl.increasing([0.01, 0.03, 0.02, 0.05]).status == "partial"  # up overall, not at every step
    assert cl.increasing([0.05, 0.02]).status == "fails"
    assert cl.increasing([1.0, 1.0]).status == "fails"                  # flat is not increasing
    # every part only partly holds: the whole claim partly holds, it is not refuted
    f = cl.increasing({"a": [0.01, 0.03, 0.02, 0.05], "b": [1.0, 0.5, 2.0]})
    assert f.status == "partial" and [p[1] for p in f.parts] == ["partial", "partial"]
    assert cl.increasing({"a": [0.01, 0.03, 0.02, 0.05], "b": [2.0, 1.0]}).status == "partial"
    assert cl.decreasing([3.0, 2.0, 1.0]).status == "holds"
    assert cl.decreasing([3.0, 3.5, 1.0]).status == "partial"
    assert cl.decreasing([1.0, 2.0]).status == "fails"
    with pytest.raises(ClaimError, match=r"series must have shape \(N,\) or \(N, n\) with N >= 2; got \(1,\)"):
        cl.decreasing([1.0])
    with pytest.raises(ClaimError, match="series contains NaN or inf"):
        cl.decreasing([1.0, np.nan])


def test_least_and_greatest():
    q05 = {"Baseline": 80.0, "Standard QR": 78.0, "Standard QhatRhat": 40.0, "Direct": 77.0}
    assert cl.least(q05, "Standard QhatRhat").status == "holds"
    assert cl.least(q05, "Direct").status == "fails"
    assert cl.greatest(q05, "Baseline").status == "holds"
    assert cl.greatest({"a": 1.0, "b": 1.0}, "a").status == "fails"     # a tie is not "the largest"
    with pytest.raises(ClaimError, match="not among"):
        cl.least(q05, "ARX")


def test_bad_numbers_are_named():
    with pytest.raises(ClaimError, match="value must be a number"):
        cl.less_than("a lot", 1.0)
    with pytest.raises(ClaimError, match="must not be NaN"):
        cl.close_to(np.nan, 1.0)
    with pytest.raises(ClaimError, match=r"diff_ci must be a \(low, high\) pair"):
        cl.same(0.5)


def test_every_rule_has_a_docstring_and_named_tolerances():
    for name, rule in cl.RULES.items():
        assert rule.__doc__, f"rule {name} has no docstring"
        assert rule.__name__ == name


# -- the registry -------------------------------------------------------------------------------------------------------

def registry():
    return thesis_data.load("claims")


def test_the_shipped_registry_is_valid_and_covers_every_chapter():
    claims = cl.load_claims()
    assert len(claims) > 50
    chapters = {c.chapter for c in claims.values()}
    assert chapters == set(cl.CHAPTERS)
    assert {c.notebook for c in claims.values()} <= set(cl.NOTEBOOKS)
    for c in claims.values():
        assert c.rule in cl.RULES or c.rule == "not_testable", c.id
        assert c.location, c.id


def test_the_registry_has_the_cases_the_issue_names():
    claims = cl.load_claims()
    for cid in ("7.1.7-direct-few-samples", "7.1.7-qhatrhat-few-points-lower", "4.2.5-exact-two-step-no-better",
                "7.2.1-a-c-suffer", "7.2.1-q-r-pile-up-at-zero", "7.2.3-direct-beats-qr", "7.2.2-oe-over-arx",
                "7.1.6-oe-white", "7.1.6-arx-cross-at-minus-1", "7.2.2-oe-auto-violations", "4.2.5-lorenz-rmse-24",
                "4.2.4-gamma-as-printed", "4.2.4-p-is-innovation-covariance", "4.2.5-z-among-inputs",
                "7.2.3-e5-in-multivariate", "6.1-error-variance-name", "conclusion-sdp-unbiased",
                "7.1.1-table-as-variances"):
        assert cid in claims, cid


def test_the_loader_validates_the_registry():
    good = registry()
    cl.claims_from_data(good)                                      # the shipped file passes

    def broken(edit):
        data = copy.deepcopy(good)
        edit(data["claims"])
        return data

    cases = [
        (lambda cs: cs.append(copy.deepcopy(cs[0])), "used twice"),
        (lambda cs: cs[0].update(rule="looks_fine"), "unknown rule 'looks_fine'"),
        (lambda cs: cs[0].update(notebook="ch08_extra"), "notebook 'ch08_extra' is not one of"),
        (lambda cs: cs[0].update(chapter="9"), "chapter '9' is not one of"),
        (lambda cs: cs[0].pop("claim"), "lacks the field 'claim'"),
        (lambda cs: cs[0].update(verdict="confirmed"), "unknown field 'verdict'"),
        (lambda cs: cs[0].update(rule_args={"tolerance": 3}), "has no parameter"),
        (lambda cs: cs[0].update(computed={"status": "maybe"}), "computed must be an object"),
        (lambda cs: cs[0].update(computed={"status": "no"}), "computed.missing"),
        (lambda cs: cs[0].update(computed={"status": "yes"}), "computed.where"),
        (lambda cs: cs[0].update(thesis_location={"chapter": 1}), "thesis_location"),
        (lambda cs: cs[0].update(book_settings="n = 3"), "book_settings"),
        (lambda cs: cs[0].update(reason="because"), "only a not_testable claim has a reason"),
    ]
    for edit, message in cases:
        with pytest.raises(ClaimError, match=message):
            cl.claims_from_data(broken(edit))
    nt = next(i for i, c in enumerate(good["claims"]) if c["rule"] == "not_testable")
    with pytest.raises(ClaimError, match="must give its reason"):
        cl.claims_from_data(broken(lambda cs: cs[nt].pop("reason")))
    with pytest.raises(ClaimError, match="list 'claims'"):
        cl.claims_from_data({"claims": {}})


def test_the_loader_lists_every_problem_at_once():
    data = copy.deepcopy(registry())
    data["claims"][0]["rule"] = "nope"
    data["claims"][1]["notebook"] = "nowhere"
    with pytest.raises(ClaimError) as err:
        cl.claims_from_data(data)
    assert "nope" in str(err.value) and "nowhere" in str(err.value)


def test_the_registry_file_is_sourced_and_its_ids_are_unique():
    raw = json.loads((thesis_data.data_dir() / "claims.json").read_text())
    assert raw["source"] and raw["description"]
    ids = [c["id"] for c in raw["claims"]]
    assert len(ids) == len(set(ids))


# -- judging ------------------------------------------------------------------------------------------------------------

def small_registry():
    data = {"claims": [
        {"id": "7.1.7-same", "chapter": "7", "thesis_location": {"section": "7.1.7", "figure": "7.7", "page": 95},
         "claim": "QR and Direct perform the same.", "evidence": "paired interval", "rule": "same",
         "notebook": "ch07_univariate", "computed": {"status": "yes", "where": "cell 19"}, "scope": ["univariate"],
         "sides": [{"term": "Direct", "solutions": ["Direct"]}, {"term": "Standard QR", "solutions": ["Standard QR"]}]},
        {"id": "4.2.5-rmse", "chapter": "4", "thesis_location": {"section": "4.2.5", "page": 62},
         "claim": "The RMSE is 24.", "evidence": "validation RMSE", "rule": "close_to", "rule_args": {"reference": 24.0},
         "notebook": "ch04_lorenz", "computed": {"status": "yes", "where": "cell 7"}, "scope": ["lorenz"],
         "book_settings": ["n = 3 lags"]},
        {"id": "7.2.1-pile", "chapter": "7", "thesis_location": {"section": "7.2.1"}, "claim": "Q and R pile up at 0.",
         "evidence": "shares at zero", "rule": "piles_up", "notebook": "ch07_multivariate",
         "computed": {"status": "yes", "where": "cell 6"}, "scope": ["multivariate"]},
        {"id": "1.3-hard", "chapter": "1", "thesis_location": {"section": "1.3"}, "claim": "Kalman is easier.",
         "evidence": "-", "rule": "not_testable", "reason": "a judgement", "notebook": "ch01_history",
         "computed": {"status": "no", "missing": "nothing"}, "scope": ["thesis text"]},
    ]}
    return cl.claims_from_data(data)


def test_judge_gives_every_verdict_of_the_vocabulary():
    reg = small_registry()
    got = {
        cl.judge("7.1.7-same", {"diff_ci": (-0.3, 0.2)}, claims=reg).verdict,
        cl.judge("4.2.5-rmse", {"value": 23.4}, claims=reg).verdict,
        cl.judge("7.2.1-pile", {"share": {"R": 0.41, "Q[0,0]": 0.0}}, claims=reg).verdict,
        cl.judge("7.1.7-same", {"diff_ci": (1.5, 2.5)}, claims=reg).verdict,
        cl.judge("1.3-hard", claims=reg).verdict,
    }
    assert got == set(VERDICTS)


def test_verdicts_carry_their_numbers_settings_and_parts():
    reg = small_registry()
    v = cl.judge("4.2.5-rmse", {"value": 23.4}, claims=reg, settings=["capped training"], context={"n_networks": 14})
    assert v.verdict == CONFIRMED_UNDER_SETTINGS
    assert v.settings == ("n = 3 lags", "capped training")
    assert "n = 3 lags" in v.sentence and "capped training" in v.sentence
    assert v.evidence["value"] == 23.4 and v.evidence["reference"] == 24.0
    assert v.tolerances == {"rel_tol": cl.CLOSE_REL_TOL}
    assert v.page == "ch04_lorenz" and v.context == {"n_networks": 14}
    r = cl.judge("4.2.5-rmse", {"value": 30.0}, claims=reg)
    assert r.verdict == REFUTED and "The book's settings: n = 3 lags." in r.sentence
    c = cl.judge("7.1.7-same", {"diff_ci": np.array([-0.3, 0.2])}, claims=reg, anchor="fig-7-7")
    assert c.verdict == CONFIRMED and c.evidence["diff_ci"] == [-0.3, 0.2] and c.anchor == "fig-7-7"
    p = cl.judge("7.2.1-pile", {"share": {"R": 0.41, "Q[0,0]": 0.0}}, claims=reg)
    assert p.verdict == PARTLY and "holds for R" in p.sentence and "not for Q[0,0]" in p.sentence
    assert [x[:2] for x in p.parts] == [("R", "holds"), ("Q[0,0]", "fails")]
    u = cl.judge("7.1.7-same", {"diff_ci": (0.5, 1.5)}, claims=reg)
    assert u.verdict == NOT_TESTABLE and "precision" in u.sentence
    n = cl.judge("1.3-hard", claims=reg)
    assert n.verdict == NOT_TESTABLE and "a judgement" in n.sentence


def test_judge_names_what_it_expected():
    reg = small_registry()
    with pytest.raises(ClaimError, match=r"needs evidence \['diff_ci'\]"):
        cl.judge("7.1.7-same", {}, claims=reg)
    with pytest.raises(ClaimError, match=r"does not use evidence \['n'\]"):
        cl.judge("7.1.7-same", {"diff_ci": (0, 0), "n": 1000}, claims=reg)
    with pytest.raises(ClaimError, match="fixed by the claim's rule_args"):
        cl.judge("4.2.5-rmse", {"value": 23.4, "reference": 23.4}, claims=reg)
    with pytest.raises(ClaimError, match="no registered claim '7.1.7-other'"):
        cl.judge("7.1.7-other", {}, claims=reg)
    with pytest.raises(ClaimError, match="takes no evidence"):
        cl.judge("1.3-hard", {"x": 1}, claims=reg)


def test_every_shipped_claim_can_be_judged_or_named_untestable():
    # each testable claim's rule gets exactly the evidence it still needs: the judge's error names it
    for c in cl.load_claims().values():
        if c.rule == "not_testable":
            assert cl.judge(c.id).verdict == NOT_TESTABLE
            continue
        with pytest.raises(ClaimError, match="needs evidence") as err:
            cl.judge(c.id, {})
        assert c.id in str(err.value)


def test_a_shipped_claim_judged_end_to_end():
    # the thesis's printed average of the two scales (Sec. 2.1): 75 kg against (80 + 90) / 2
    v = cl.judge("2.1-average-of-two", {"value": (80 + 90) / 2})
    assert v.verdict == REFUTED and v.evidence == {"value": 85.0, "reference": 75.0}


# -- the ledger ---------------------------------------------------------------------------------------------------------

def test_the_ledger_is_written_as_records(tmp_path):
    reg = small_registry()
    verdicts = [cl.judge("4.2.5-rmse", {"value": np.float64(23.4)}, claims=reg, anchor="cell-7"),
                cl.judge("7.1.7-same", {"diff_ci": (-0.3, 0.2)}, claims=reg)]
    path = cl.write_ledger(verdicts, tmp_path / "_build" / "claims.json", claims=reg)
    records = json.loads(path.read_text())
    assert [r["id"] for r in records] == ["7.1.7-same", "4.2.5-rmse"]        # the registry's order
    need = {"id", "chapter", "thesis_location", "claim", "verdict", "evidence", "page"}
    assert all(need <= set(r) for r in records)
    rmse = records[1]
    assert rmse["thesis_location"] == "Sec. 4.2.5, p. 62" and rmse["verdict"] == CONFIRMED_UNDER_SETTINGS
    assert rmse["page"] == "ch04_lorenz" and rmse["anchor"] == "cell-7" and rmse["evidence"]["value"] == 23.4
    assert cl.verdict_counts(records) == {**dict.fromkeys(VERDICTS, 0), CONFIRMED: 1, CONFIRMED_UNDER_SETTINGS: 1}
    with pytest.raises(ClaimError, match="judged twice"):
        cl.ledger_records(verdicts + verdicts[:1], claims=reg)


def test_unjudged_claims_are_reported():
    reg = small_registry()
    v = [cl.judge("7.1.7-same", {"diff_ci": (-0.3, 0.2)}, claims=reg)]
    assert [c.id for c in cl.unjudged_claims(v, claims=reg)] == ["4.2.5-rmse", "7.2.1-pile", "1.3-hard"]
    assert [c.id for c in cl.unjudged_claims(v, claims=reg, notebooks=["ch07_univariate", "ch04_lorenz"])] == [
        "4.2.5-rmse"]
    assert cl.unjudged_claims(["7.1.7-same", "4.2.5-rmse", "7.2.1-pile", "1.3-hard"], claims=reg) == []
    with pytest.raises(ClaimError, match="not registered"):
        cl.unjudged_claims(["7.9-nothing"], claims=reg)
    with pytest.raises(ClaimError, match="unknown notebooks"):
        cl.unjudged_claims(v, claims=reg, notebooks=["ch09"])
    with pytest.raises(ClaimError, match=r"3 registered claim\(s\) were not judged(.|\n)*4.2.5-rmse \(ch04_lorenz\)"):
        cl.require_all_judged(v, claims=reg)
    cl.require_all_judged(["7.1.7-same", "4.2.5-rmse", "7.2.1-pile", "1.3-hard"], claims=reg)
    # the shipped registry: a run that judged nothing leaves every claim unjudged
    assert len(cl.unjudged_claims([])) == len(cl.load_claims())


def test_median_rules_for_heavy_tailed_estimates():
    rng = np.random.default_rng(7)
    heavy = 0.99 + 0.05 * rng.standard_cauchy(400)            # the mean is useless, the median is not
    assert cl.median_centred(heavy, 0.99).status == "holds"
    assert cl.median_biased(heavy, 0.99).status == "fails"
    assert cl.median_biased(heavy - 0.3, 0.99).status == "holds"
    f = cl.median_biased(np.arange(1.0, 21.0), 10.5)           # n = 20: the 95 % interval is [x_6, x_15]
    assert f.numbers["median_ci"] == [6.0, 15.0] and f.status == "fails"
    assert cl.median_biased(np.arange(1.0, 21.0), 15.5).status == "holds"
    assert cl.median_centred(np.arange(1.0, 21.0), 15.0).status == "holds"   # the interval's ends belong to it
    with pytest.raises(ClaimError, match="at least 6 finite"):
        cl.median_centred([1.0, 2.0, 3.0], 2.0)


def test_the_docstring_examples_hold():
    import doctest

    for module in (cl.records, cl.rules, cl.registry, cl.stability):
        result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
        assert result.attempted >= 3 and result.failed == 0, module.__name__


def test_a_question_of_the_book_is_kept_apart_from_the_thesis_claims():
    base = {"id": "fd1-q", "chapter": "Conclusion", "thesis_location": {"section": "Conclusion", "page": 106},
            "claim": "Direct beats QR once B is estimated.", "evidence": "paired interval", "rule": "beats",
            "notebook": "beyond_estimate_b", "computed": {"status": "yes", "where": "cell 3"},
            "scope": ["multivariate"], "sides": [{"term": "Direct", "solutions": ["Direct"]},
                                                 {"term": "Standard QR, B estimated",
                                                  "solutions": ["Standard QR, B estimated"]}]}
    reg = cl.claims_from_data({"claims": [{**base, "kind": "question"}, {**base, "id": "fd1-c"}]})
    assert reg["fd1-q"].kind == "question" and reg["fd1-c"].kind == "claim"   # the default: a claim of the thesis
    recs = cl.ledger_records([cl.judge(i, {"diff_ci": (0.5, 1.5)}, claims=reg) for i in reg], reg)
    assert [r["kind"] for r in recs] == ["question", "claim"]
    with pytest.raises(ClaimError, match="kind 'hypothesis' is not one of"):
        cl.claims_from_data({"claims": [{**base, "kind": "hypothesis"}]})
    # the registry's future developments and open questions are the book's questions
    registry = cl.load_claims()
    assert all(registry[i].kind == "question" for i in
               ("fd1-direct-needs-no-b", "fd1-subspace-standard-solution", "6.2-filtered-estimate-choice",
                "fd2b-direct-partial-state"))


def test_paired_rules_take_an_interval_end_decided_by_failures():
    # a failed fit counted against its solution can make an end of the interval infinite
    inf = float("inf")
    assert cl.beats((-inf, 2.0)).status == "undecided" and cl.beats((-inf, -1.0)).status == "fails"
    assert cl.beats((0.5, inf)).status == "holds"
    assert cl.same((-inf, 0.5)).status == "undecided" and cl.same((2.0, inf)).status == "fails"
    assert cl.beats((-inf, 2.0)).numbers["diff_ci"] == ["-inf", 2.0]    # strict JSON in the evidence
    with pytest.raises(ClaimError, match="no NaN"):
        cl.beats((float("nan"), 1.0))


# -- scope and sides (issue 24: the right comparator, the whole scope) ---------------------------------------------------

def _comparison(**changes):
    record = {"id": "c-demo", "chapter": "Conclusion", "thesis_location": {"section": "Conclusion", "page": 106},
              "claim": "Direct beats the standard solution.", "evidence": "paired intervals", "rule": "beats",
              "notebook": "headline", "computed": {"status": "yes", "where": "cell"},
              "scope": ["univariate", "multivariate"],
              "sides": [{"term": "the direct solution", "solutions": ["Direct"]},
                        {"term": "the standard solution", "solutions": ["Standard QhatRhat"]}],
              "extra_sides": [{"term": "the oracle", "solutions": ["Standard QR"]}]}
    record.update(changes)
    return {"claims": [{k: v for k, v in record.items() if v is not None}]}


def test_every_registered_comparison_names_its_scope_and_both_sides():
    # walks the registry: a comparative rule needs two sides, each in the thesis's terms with its solutions
    for c in cl.load_claims().values():
        assert c.scope and all(s in cl.STUDIES for s in c.scope), c.id
        if c.rule in cl.COMPARATIVE_RULES:
            assert len(c.sides) == 2 and all(s["term"] and s["solutions"] for s in c.sides), c.id
        for side in c.sides:   # "the standard solution" is never the oracle
            if "standard solution" in side["term"]:
                assert not any(s.startswith("Standard QR") for s in side["solutions"]), c.id


def test_a_comparison_without_its_sides_or_with_the_oracle_as_the_standard_solution_is_rejected():
    cl.claims_from_data(_comparison())
    with pytest.raises(ClaimError, match="must name its two sides"):
        cl.claims_from_data(_comparison(sides=None, extra_sides=None))
    with pytest.raises(ClaimError, match="the realizable 'Standard QhatRhat'"):
        cl.claims_from_data(_comparison(sides=[{"term": "the direct solution", "solutions": ["Direct"]},
                                               {"term": "the standard solution", "solutions": ["Standard QR"]}]))
    with pytest.raises(ClaimError, match="lacks the field 'scope'"):
        cl.claims_from_data(_comparison(scope=None))
    with pytest.raises(ClaimError, match="scope must be a non-empty list of distinct studies"):
        cl.claims_from_data(_comparison(scope=["univariate", "lab bench"]))
    with pytest.raises(ClaimError, match="a list of 2 sides"):
        cl.claims_from_data(_comparison(sides=[{"term": "the direct solution", "solutions": ["Direct"]}]))


def test_a_comparison_is_judged_on_a_part_of_every_study_of_its_scope():
    reg = cl.claims_from_data(_comparison())
    oracle = {"the oracle": {"diff_ci": {"univariate: E6": (-0.5, -0.1), "multivariate": (1.0, 3.0)}}}
    v = cl.judge("c-demo", {"diff_ci": cl.by_study({"univariate": {"E6": (1.3, 1.5)}, "multivariate": (30.0, 40.0)})},
                 claims=reg, extra=oracle)
    assert v.verdict == CONFIRMED
    # ahead in the univariate study only within the equivalence band: the claim holds in part
    v = cl.judge("c-demo", {"diff_ci": cl.by_study({"univariate": {"E6": (0.3, 0.5)}, "multivariate": (30.0, 40.0)})},
                 claims=reg, extra=oracle)
    assert v.verdict == PARTLY and "within the equivalence band" in v.sentence
    assert [e[0] for e in v.extra] == ["the oracle"] and v.extra[0][1] == "partial"   # shown, not deciding
    assert "Beside it, not deciding, the oracle" in v.sentence
    with pytest.raises(ClaimError, match=r"no part for \['multivariate'\]"):
        cl.judge("c-demo", {"diff_ci": {"univariate: E6": (0.3, 0.5)}}, claims=reg, extra=oracle)
    with pytest.raises(ClaimError, match="judge it part by part"):
        cl.judge("c-demo", {"diff_ci": (0.3, 0.5)}, claims=reg, extra=oracle)
    with pytest.raises(ClaimError, match="belong to no study of its scope"):
        cl.judge("c-demo", {"diff_ci": {"univariate: E6": (0.3, 0.5), "multivariate": (1.0, 2.0),
                                        "sweep: N_ID = 50": (1.0, 2.0)}}, claims=reg, extra=oracle)
    with pytest.raises(ClaimError, match="shows the extra sides"):   # the oracle may not be left out silently
        cl.judge("c-demo", {"diff_ci": {"univariate: E6": (0.3, 0.5), "multivariate": (1.0, 2.0)}}, claims=reg)


def test_the_conclusion_rows_are_judged_against_the_realizable_solution_over_every_study():
    reg = cl.load_claims()
    for cid in ("conclusion-direct-sometimes-superior", "7.1.7-direct-few-samples"):
        c = reg[cid]
        assert c.sides[1]["solutions"] == [cl.STANDARD_SOLUTION] and c.sides[0]["solutions"] == ["Direct"]
        assert [s["solutions"] for s in c.extra_sides] == [[cl.ORACLE]]
    assert set(reg["conclusion-direct-sometimes-superior"].scope) == {"univariate", "multivariate", "sweep"}
    assert "multivariate" in reg["conclusion-direct-viable"].scope


# -- replica shares (issue 24: distributions, not single records) -------------------------------------------------------

def test_chance_all_inside_is_the_binomial_share_and_matches_white_residuals():
    assert cl.chance_all_inside(25) == pytest.approx(0.99 ** 25)
    assert cl.chance_all_inside(1, alpha=0.05) == pytest.approx(0.95)
    # independent truth: white residuals of 2000 samples, 25 lags tested at 99 % bounds (the book's analysis)
    from ddfilter_lite.direct.residuals import residual_analysis

    rng = np.random.default_rng(11)
    n_rec, inside = 600, 0
    for _ in range(n_rec):
        e, u = rng.normal(size=2000), rng.normal(size=2000)
        inside += not residual_analysis(e, u, max_lag=25).auto_violations
    share, se = inside / n_rec, np.sqrt(0.78 * 0.22 / n_rec)
    assert abs(share - cl.chance_all_inside(25)) < 5 * se    # about 0.085: far from the observed gap


def test_as_often_as_chance_gives_each_verdict():
    c = cl.chance_all_inside(25)                       # 77.8 %
    assert cl.as_often_as_chance(233, 300, c).status == "holds"     # 77.7 %: what white residuals give
    assert cl.as_often_as_chance(201, 300, c).status == "partial"   # 67 %: a majority, below chance
    assert cl.as_often_as_chance(120, 300, c).status == "fails"     # 40 %: no majority
    assert cl.as_often_as_chance(300, 300, c).status == "holds"     # more often than chance is fine
    f = cl.as_often_as_chance({"OE": 233, "ARX": 120}, 300, c)
    assert f.status == "partial" and f.numbers["OE"]["chance"] == pytest.approx(c)
    with pytest.raises(ClaimError, match="0 <= shows <= n"):
        cl.as_often_as_chance(301, 300, c)
    with pytest.raises(ClaimError, match="chance must be a probability"):
        cl.as_often_as_chance(1, 300, 1.5)


def test_more_often_than_chance_gives_each_verdict():
    assert cl.more_often_than_chance(240, 300, 0.01).status == "holds"     # most replicas
    assert cl.more_often_than_chance(60, 300, 0.01).status == "partial"    # above chance, not most
    assert cl.more_often_than_chance(5, 300, 0.01).status == "fails"       # what chance gives
    assert cl.more_often_than_chance(0, 300, 0.01).status == "fails"


def test_share_interval_covers_like_a_95_percent_interval():
    rng = np.random.default_rng(3)
    p, n = 0.67, 300
    hits = sum(lo <= p <= hi for lo, hi in (cl.share_interval(rng.binomial(n, p), n)[1] for _ in range(2000)))
    assert 0.93 <= hits / 2000 <= 0.97


def test_the_residual_rows_of_7_1_6_are_judged_on_replicas():
    reg = cl.load_claims()
    assert reg["7.1.6-oe-white"].rule == "as_often_as_chance"
    assert reg["7.1.6-oe-independent"].rule == "as_often_as_chance"
    assert reg["7.1.6-arx-one-auto-violation"].rule == "more_often_than_chance"
    assert reg["7.1.6-arx-cross-at-minus-1"].rule == "more_often_than_chance"


# -- stability (issue 24: every row says how stable it is) --------------------------------------------------------------

def _replicas(d, seed=5):
    return cl.Replicas({"E6": {"d": d}}, lambda s: {"diff_ci": (float(np.quantile(s["E6"]["d"], 0.4)),
                                                                float(np.quantile(s["E6"]["d"], 0.6)))}, seed=seed)


def test_a_verdict_far_from_its_edge_is_stable_and_one_on_it_is_not():
    rng = np.random.default_rng(0)
    far = cl.judge("7.1.7-qr-direct-same", replicas=_replicas(rng.normal(0.0, 0.5, 400)))
    assert far.stability == 1.0 and far.resamples == cl.N_RESAMPLES and far.replicas == 400 and far.seed == 5
    # the upper end of the interval put just past the band's edge: the resamples split between "the same" and
    # "undecided", so the verdict survives about half of them
    d = rng.normal(0.0, 0.5, 400)
    d += cl.SAME_TOL + 1e-9 - np.quantile(d, 0.6)
    edge = cl.judge("7.1.7-qr-direct-same", replicas=_replicas(d))
    assert edge.verdict == NOT_TESTABLE and 0.2 < edge.stability < 0.8
    (far_rec,) = cl.ledger_records([far])
    (edge_rec,) = cl.ledger_records([edge])
    assert far_rec["stable"] is True and edge_rec["stable"] is False and edge_rec["stability"] == edge.stability


def test_stability_is_fixed_by_the_seed_and_differs_between_seeds():
    d = np.random.default_rng(1).normal(1.0, 0.5, 400)
    a = cl.judge("7.1.7-qr-direct-same", replicas=_replicas(d, seed=5))
    b = cl.judge("7.1.7-qr-direct-same", replicas=_replicas(d, seed=5))
    c = cl.judge("7.1.7-qr-direct-same", replicas=_replicas(d, seed=6))
    assert a.stability == b.stability and a.verdict == c.verdict
    assert cl.resampled_verdicts(lambda e: e["diff_ci"][0] > 0.9, _replicas(d, 5), "x", 50) != \
        cl.resampled_verdicts(lambda e: e["diff_ci"][0] > 0.9, _replicas(d, 6), "x", 50)


def test_a_resample_keeps_the_arrays_of_a_group_paired_and_draws_groups_apart():
    x = np.arange(50.0)
    arrays = cl.Replicas({"g": {"a": x, "b": 2 * x}, "h": {"c": x}}, lambda s: s).arrays()
    out = cl.resample(arrays, np.random.default_rng(0))
    assert np.array_equal(out["g"]["b"], 2 * out["g"]["a"])
    assert not np.array_equal(out["g"]["a"], out["h"]["c"])
    with pytest.raises(ClaimError, match="one row per replica, the same number each"):
        cl.Replicas({"g": {"a": x, "b": x[:10]}}, lambda s: s).arrays()


def test_the_stability_share_matches_a_direct_bootstrap():
    # independent check: the share of resamples whose median is above zero, computed by hand with the same draws
    d = np.random.default_rng(2).normal(0.1, 1.0, 300)
    r = cl.Replicas({"g": {"d": d}}, lambda s: {"m": float(np.median(s["g"]["d"]))}, seed=9)
    got = cl.resampled_verdicts(lambda e: e["m"] > 0, r, "label", 200)
    rng = np.random.default_rng(np.random.SeedSequence(cl.resample_entropy(9, "label")))
    want = [float(np.median(d[rng.integers(0, 300, 300)])) > 0 for _ in range(200)]
    assert got == want
    assert cl.stability_share(True, got) == pytest.approx(np.mean(want))


def test_a_verdict_on_no_replicas_records_its_seed_and_no_stability():
    v = cl.judge("2.1-average-of-two", {"value": 85.0}, seed=7)
    assert (v.seed, v.replicas, v.stability, v.resamples) == (7, None, None, 0)
    with pytest.raises(ClaimError, match="either evidence or replicas"):
        cl.judge("7.1.7-qr-direct-same", {"diff_ci": (0, 1)}, replicas=_replicas(np.zeros(10)))


def test_tallies_keep_the_questions_of_the_book_apart():
    t = cl.tallies([{"kind": "claim", "verdict": cl.REFUTED}, {"kind": "question", "verdict": cl.REFUTED},
                    {"kind": "question", "verdict": cl.CONFIRMED}])
    assert t["claim"][cl.REFUTED] == 1 and t["question"][cl.REFUTED] == 1 and sum(t["claim"].values()) == 1


def test_a_lazy_resample_gives_the_rows_of_an_eager_one():
    """A resample indexes each array when it is first read (ResampledGroup); the rows are those the same
    generator gives when every array of every group is indexed at once."""
    from ddfilter_lite.claims.stability import resample

    rng = np.random.default_rng(3)
    arrays = {"E1": {"a": rng.normal(size=(40, 2)), "b": np.arange(40.0)},
              "E2": {"c": rng.normal(size=(25, 1, 1)), "m": np.array(["x"] * 25, dtype=object)}}
    lazy = resample(arrays, np.random.default_rng(9))
    eager_rng = np.random.default_rng(9)
    for g, group in arrays.items():
        n = next(iter(group.values())).shape[0]
        idx = eager_rng.integers(0, n, size=n)
        for k, a in group.items():
            assert np.array_equal(lazy[g][k], a[idx])
        assert lazy[g].read() == sorted(group)
