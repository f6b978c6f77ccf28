"""The paper's claims as data (vtfic.experiments.claims): C1–C11 registered, each verdict computed by its
rule from its experiment's results, C9's from the stability analysis like the others."""

import pytest

from vtfic import reference as paper
from vtfic.analysis.tables.single_leg import PopovCheck, SampledLoop, StabilityTable
from vtfic.analysis.tables.hexapod import MuddyRoad, MuddyRow
from vtfic.analysis.tables.reproduction import Reproduction
from vtfic.analysis.verdict import Verdict
from vtfic.experiments import claims

def _loop(model, discretisation, k_max):
    return SampledLoop(model=model, discretisation=discretisation, period_s=1e-3, rho={1.0: 0.998}, g_max=50.0,
                       K_max=k_max)


STABILITY = StabilityTable(   # results.json's "stability" (vtfic.analysis.stability.analysis_table): two models
    continuous={"P1": [-276.1, -5.6, -1.6], "P2": [-241.8, -6.7, -1.5]},
    popov={m: PopovCheck(holds=True, hurwitz=True, q=0.0, min_real=0.0, circle_holds=True) for m in ("P1", "P2")},
    sampled=[_loop("P1", "euler", 4.62e-5), _loop("P2", "euler", 1.62e-3), _loop("P1", "zoh", 5.5e-5)],
    error_N=600.0,
    power=3.0,
)


def test_every_claim_is_registered_with_its_evidence_and_a_rule_that_says_what_it_judges():
    assert list(claims.CLAIMS) == [f"C{i}" for i in range(1, 12)]
    for c in claims.CLAIMS.values():
        assert c.text and c.paper and c.evidence and c.rule.__doc__


def test_c9s_verdict_comes_from_the_stability_analysis():
    def judge(st):
        return claims.CLAIMS["C9"].evaluate(Reproduction(stability=st))
    v = judge(STABILITY)
    assert v.verdict == "partly" and "P1 4.62e-05" in v.ours and v.evidence == "stability"
    below = STABILITY.model_copy(deep=True)
    below.sampled[0].K_max = 0.5 * paper.PAPER_K     # the paper's K beyond the sampled bound
    assert judge(below).verdict == "does not hold"
    fails = STABILITY.model_copy(deep=True)
    fails.popov["P2"].holds = False
    assert judge(fails).verdict == "does not hold"
    unbounded = STABILITY.model_copy(deep=True)
    for row in unbounded.sampled:
        row.K_max = float("inf")
    assert judge(unbounded).verdict == "holds"


def test_a_claim_without_its_experiment_is_not_judged_and_the_rest_keep_their_order():
    assert claims.verdicts(Reproduction()) == []
    # the muddy road with only the swings C7 reads (model_construct: the other fields left unset)
    mud = MuddyRoad.model_construct(cases={"vtfic, trigger on": MuddyRow.model_construct(max_target_swing_N=300.0),
                                           "vtfic, trigger off": MuddyRow.model_construct(max_target_swing_N=320.0)})
    out = claims.verdicts(Reproduction.model_construct(stability=STABILITY, hexapod_muddy_road=mud))
    assert [v.id for v in out] == ["C7", "C9"] and out[0].verdict == "does not hold"


def test_a_verdict_is_typed_round_trips_through_results_json_and_refuses_an_unknown_verdict():
    v = claims.CLAIMS["C9"].evaluate(Reproduction(stability=STABILITY))
    assert Verdict.from_dict(v.to_dict()) == v
    with pytest.raises(ValueError, match="verdict 'maybe'"):
        Verdict(**{**v.to_dict(), "verdict": "maybe"})
