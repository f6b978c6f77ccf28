"""vtfic leaderboard: the same terrains for every preset through the sweep engine, the score as documented."""

import json
import math

import pytest

from vtfic import leaderboard as lb
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import load_scenario
from vtfic.validation import ConfigError


def test_a_small_leaderboard_ranks_by_the_documented_score(tmp_path):
    res = lb.run(tmp_path / "lb", ("hexapod",), fast=True, workers=1, presets=("ic", "vtfic"),
                 only=("single-slope", "multi-slope", "random-0"))
    data = json.loads((tmp_path / "lb" / "leaderboard.json").read_text())
    assert data["plants"].keys() == {"hexapod"}
    terrains = data["plants"]["hexapod"]["terrains"]
    assert len(terrains) == 4 and all(set(t["presets"]) == {"ic", "vtfic"} for t in terrains.values())
    table = data["plants"]["hexapod"]["table"]
    assert table["ic"]["score"] == pytest.approx(1.0)
    ratios = [(t["presets"]["vtfic"]["summary.dev_f_mean_N"] + 1.0) / (t["presets"]["ic"]["summary.dev_f_mean_N"] + 1.0)
              for t in terrains.values()]
    assert table["vtfic"]["score"] == pytest.approx(math.exp(sum(map(math.log, ratios)) / len(ratios)))
    assert table["vtfic"]["score"] < 1.0                       # VTFIC beats IC here
    # a cell equals the run itself, outside the sweep engine
    direct = run_scenario(load_scenario("single-slope", ["speed=2.0", "plant.kind=hexapod", "control.preset=vtfic"]))
    assert table["vtfic"]["RM_2mps"] == pytest.approx([direct.metrics["dev_f"]["RM"][ph] for ph in
                                                       ("flat1", "upslope", "downslope", "flat2")])
    md = (tmp_path / "lb" / "leaderboard.md").read_text()
    assert "| 1 | vtfic |" in md and "| 2 | ic |" in md and "paper's VTFIC" in md
    assert res["paper"]["RM_2mps"] == [25.8, 91.7, 151.9, 108.7]


def test_the_score_needs_ic():
    with pytest.raises(ConfigError, match="must include 'ic'"):
        lb.run("unused", presets=("vtfic",))
