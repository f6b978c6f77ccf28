"""The paper's claims as data (vtfic.experiments.claims): C1–C11 registered, each verdict computed by its
rule from its experiment's results, C9's from the stability analysis like the others."""

import copy

import pytest

from vtfic import reference as paper
from vtfic.analysis.verdict import Verdict
from vtfic.experiments import claims

STABILITY = {   # the shape of results.json's "stability" (vtfic.experiments.registry): two contact models
    "error_N": 600.0,
    "popov": {"P1": {"holds": True}, "P2": {"holds": True}},
    "sampled": [{"model": "P1", "discretisation": "euler", "period_s": 1e-3, "K_max": 4.62e-5},
                {"model": "P2", "discretisation": "euler", "period_s": 1e-3, "K_max": 1.62e-3},
                {"model": "P1", "discretisation": "zoh", "period_s": 1e-3, "K_max": 5.5e-5}],
}


def test_every_claim_is_registered_with_its_evidence_and_a_rule_that_says_what_it_judges():
    assert list(claims.CLAIMS) == [f"C{i}" for i in range(1, 12)]
    for c in claims.CLAIMS.values():
        assert c.text and c.paper and c.evidence and c.rule.__doc__


def test_c9s_verdict_comes_from_the_stability_analysis():
    def judge(st):
        return claims.CLAIMS["C9"].evaluate({"stability": st})
    v = judge(STABILITY)
    assert v.verdict == "partly" and "P1 4.62e-05" in v.ours and v.evidence == "stability"
    below = copy.deepcopy(STABILITY)
    below["sampled"][0]["K_max"] = 0.5 * paper.PAPER_K     # the paper's K beyond the sampled bound
    assert judge(below).verdict == "does not hold"
    fails = copy.deepcopy(STABILITY)
    fails["popov"]["P2"]["holds"] = False
    assert judge(fails).verdict == "does not hold"
    unbounded = copy.deepcopy(STABILITY)
    for row in unbounded["sampled"]:
        row["K_max"] = float("inf")
    assert judge(unbounded).verdict == "holds"


def test_a_claim_without_its_experiment_is_not_judged_and_the_rest_keep_their_order():
    assert claims.verdicts({}) == []
    out = claims.verdicts({"stability": STABILITY, "hexapod_muddy_road": {
        "vtfic, trigger on": {"max_target_swing_N": 300.0}, "vtfic, trigger off": {"max_target_swing_N": 320.0}}})
    assert [v.id for v in out] == ["C7", "C9"] and out[0].verdict == "does not hold"


def test_a_verdict_is_typed_round_trips_through_results_json_and_refuses_an_unknown_verdict():
    v = claims.CLAIMS["C9"].evaluate({"stability": STABILITY})
    assert Verdict.from_dict(v.to_dict()) == v
    with pytest.raises(ValueError, match="verdict 'maybe'"):
        Verdict(**{**v.to_dict(), "verdict": "maybe"})
