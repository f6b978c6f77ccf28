"""vtfic leaderboard: the same terrains for every preset through the sweep engine, the score as documented."""

import json
import math

import pytest

from vtfic import leaderboard as lb
from vtfic.analysis.tables.leaderboard import Leaderboard, PlantBoard, Terrain
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import load_scenario
from vtfic.validation import ConfigError


@pytest.mark.slow
def test_a_small_leaderboard_ranks_by_the_documented_score(tmp_path):
    res = lb.run(tmp_path / "lb", ("hexapod",), fast=True, workers=1, presets=("ic", "vtfic"),
                 only=("single-slope", "multi-slope", "random-0"))
    data = Leaderboard.model_validate(json.loads((tmp_path / "lb" / "leaderboard.json").read_text()))
    assert data.plants.keys() == {"hexapod"}
    terrains = data.plants["hexapod"].terrains
    assert len(terrains) == 4 and all(set(t.presets) == {"ic", "vtfic"} for t in terrains.values())
    table = data.plants["hexapod"].table
    assert table["ic"].score == pytest.approx(1.0)
    ratios = [(t.presets["vtfic"]["summary.dev_f_mean_N"] + 1.0) / (t.presets["ic"]["summary.dev_f_mean_N"] + 1.0)
              for t in terrains.values()]
    assert table["vtfic"].score == pytest.approx(math.exp(sum(map(math.log, ratios)) / len(ratios)))
    assert table["vtfic"].score < 1.0                       # VTFIC beats IC here
    # a cell equals the run itself, outside the sweep engine
    direct = run_scenario(load_scenario("single-slope", ["speed=2.0", "plant.kind=hexapod", "control.preset=vtfic"]))
    assert table["vtfic"].RM_2mps == pytest.approx([direct.metrics.dev_f["RM"][ph] for ph in
                                                    ("flat1", "upslope", "downslope", "flat2")])
    md = (tmp_path / "lb" / "leaderboard.md").read_text()
    assert "| 1 | vtfic |" in md and "| 2 | ic |" in md and "paper's VTFIC" in md
    assert res.paper.RM_2mps == [25.8, 91.7, 151.9, 108.7]


def test_the_score_needs_ic():
    with pytest.raises(ConfigError, match="must include 'ic'"):
        lb.run("unused", presets=("vtfic",))


def _terrain(family, **presets):
    return Terrain(family=family, robustness=False, presets=presets)


def _cell(dev=10.0, up=20.0, down=20.0, peak=1.0, trips=0, modes=0):
    return {"summary.dev_f_mean_N": dev, "dev_f.RM.upslope": up, "dev_f.RM.downslope": down,
            "dev_f.RM.flat1": 0.0, "dev_f.RM.flat2": 1.0, "summary.peak_attitude_deg": peak, "guard_trips": trips,
            "summary.mode_changes": modes}


def test_the_goals_name_each_miss_with_its_figures():
    """lb.goals: met when recommended is below IC and the paper everywhere; each broken goal names the terrain."""
    good = {"single slope 1 m/s": _terrain("single-slope", recommended=_cell(), ic=_cell(50, 200, 300)),
            "single slope 2 m/s": _terrain("single-slope", recommended=_cell(), ic=_cell(50, 200, 300)),
            "muddy road": _terrain("muddy-road", recommended=_cell(), ic=_cell(50))}
    table = lb._table(good, ("ic", "recommended"), "oracle")
    res = lb.goals(good, table, "recommended")
    assert all(g.met for g in (res.beats_ic, res.attitude, res.quiet, res.paper)) and res.oracle.met is None
    bad = {**good, "muddy road": _terrain("muddy-road", recommended=_cell(60, peak=1.6, trips=3), ic=_cell(50))}
    bad["single slope 2 m/s"] = _terrain("single-slope", recommended=_cell(up=95.0), ic=_cell(50, 200, 300))
    res = lb.goals(bad, lb._table(bad, ("ic", "recommended"), "oracle"), "recommended")
    assert res.beats_ic.misses == ["muddy road: summary.dev_f_mean_N 60.0 N ≥ IC's 50.0 N"]
    assert res.attitude.misses == ["muddy road: peak 1.60° > IC's 1.00° + 0.5°"]
    assert res.quiet.misses == ["muddy road: 3 guard trips (IC: 0)"]
    assert res.paper.misses == ["single slope 2 m/s, RM upslope: 95.0 N ≥ the paper's 91.7 N"]


def test_a_preset_with_a_run_above_5_degrees_is_marked_unsafe_and_never_best():
    """The lowest score does not make a preset best when one of its runs pitched the robot beyond 5°; it is
    ranked below every safe preset, unnumbered, with the run that made it unsafe."""
    from vtfic.report.leaderboard import markdown
    terrains = {"single slope 1 m/s": _terrain("single-slope", ic=_cell(50), vtfic=_cell(20), fcac=_cell(5)),
                "iso road D": _terrain("iso-road", ic=_cell(50), vtfic=_cell(20), fcac=_cell(5, peak=6.2))}
    table = lb._table(terrains, ("ic", "vtfic", "fcac"), "oracle")
    assert table["fcac"].score < table["vtfic"].score < table["ic"].score
    assert table["fcac"].unsafe_runs == ["iso road D 6.2°"] and table["vtfic"].unsafe_runs == []
    assert lb.ranking(table) == ["vtfic", "ic", "fcac"]
    board = PlantBoard(terrains=terrains, table=table, ranking=lb.ranking(table), best="vtfic")
    res = Leaderboard(fast=True, presets=["ic", "vtfic", "fcac"], plants={"hexapod": board}, unsafe_deg=lb.UNSAFE_DEG,
                      score="s", paper=lb.paper_row(), wall_s=0.0)
    md = markdown(res)
    assert "| 1 | vtfic |" in md and "| 2 | ic |" in md and "| — | fcac **unsafe** (1 runs > 5°) |" in md
    assert "Best on hexapod: **vtfic**" in md and "fcac is unsafe on hexapod: iso road D 6.2°" in md
