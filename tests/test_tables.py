"""The typed results (vtfic.analysis.tables): a reproduction's results.json read and written without loss,
unknown or newer layouts refused with one line, and no string-path lookup of a result's field left in the
report or the experiments."""

import ast
import json
from pathlib import Path

import pytest
from pydantic import BaseModel

import vtfic
from vtfic import bench
from vtfic.analysis import metrics as metrics_mod
from vtfic.analysis import tables
from vtfic.analysis.tables import faults, hexapod, leaderboard, mujoco, reproduction, single_leg
from vtfic.report import front
from vtfic.report.single_leg import literal_section
from vtfic.validation import ConfigError

SRC = Path(vtfic.__file__).parent
MODULES = (faults, hexapod, leaderboard, mujoco, single_leg, reproduction, metrics_mod)


def _field_names() -> set[str]:
    """Every field name of every typed result (the tables' and a run's metrics')."""
    names: set[str] = set()
    for module in MODULES:
        for obj in vars(module).values():
            if isinstance(obj, type) and issubclass(obj, BaseModel) and obj.__module__ == module.__name__:
                names |= set(obj.model_fields)
    return names


def _string_paths(source: str, fields: set[str]) -> list[tuple[int, str]]:
    """(line, key) of every subscript or ``.get`` by a string constant that names a result's field."""
    found = []
    for node in ast.walk(ast.parse(source)):
        key = None
        if isinstance(node, ast.Subscript) and isinstance(node.slice, ast.Constant):
            key = node.slice.value
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "get"
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            key = node.args[0].value
        if isinstance(key, str) and key in fields:
            found.append((node.lineno, key))
    return found


#: (module, key) → why a string key there that happens to be a result's field name is not a path into a result
NOT_RESULTS = {
    ("report/compare.py", "plant"): "a run's scenario.yaml, as the user wrote it",
    ("report/page.py", "rows"): "the claims table the page is handed (claims_table), not a stored result",
    ("report/tune.py", "rows"): "the tune's summary handed to the page",
    ("report/tune.py", "error"): "a trial's row: runs.csv's columns",
    ("report/sweep.py", "status"): "a sweep's rows are runs.csv's columns, named by the user's metric paths",
    ("report/sweep.py", "error"): "a sweep's rows are runs.csv's columns",
    ("experiments/faults.py", "reason"): "a mode change's log entry (time, leg, from, to, reason)",
    ("experiments/redundancy.py", "reason"): "a mode change's log entry",
    ("experiments/faults.py", "roll"): "a trajectory's body signal (Result.body)",
    ("experiments/hexapod.py", "roll"): "a trajectory's body signal (Result.body)",
    ("experiments/mujoco.py", "hexapod"): "the cross-check's runs of one case, keyed by plant (data)",
    ("experiments/mujoco.py", "mujoco"): "the cross-check's runs of one case, keyed by plant (data)",
    ("experiments/registry.py", "plant"): "the keyword arguments of an experiment function",
    ("report/front.py", "hexapod"): "the leaderboard's boards, keyed by plant (data)",
    ("report/front.py", "mujoco"): "the leaderboard's boards, keyed by plant (data)",
}


def test_the_report_and_the_experiments_read_results_by_attribute_only():
    fields = _field_names()
    bad = [
        f"{path.relative_to(SRC)}:{line}: [{key!r}]"
        for folder in ("report", "experiments")
        for path in sorted((SRC / folder).glob("*.py"))
        for line, key in _string_paths(path.read_text(), fields)
        if (str(path.relative_to(SRC)), key) not in NOT_RESULTS
    ]
    assert not bad, "string-path lookups of result fields:\n" + "\n".join(bad)


def test_the_lookup_check_finds_a_string_path():
    fields = _field_names()
    assert {"table", "dev_f", "max_target_swing_N"} <= fields
    code = "x = res['table'][1.0]['vtfic'].dev_f['RM']\ny = run.metrics.get('dev_f')\nz = row.ratio_to_ic['upslope']\n"
    assert sorted(_string_paths(code, fields)) == [(1, "table"), (2, "dev_f")]


def _reproduction() -> dict:
    """A small reproduction's results.json, as the typed models write it (built from the models' own
    defaults and a hand-made row, no simulation)."""
    row = {
        "dev_roll_deg": {"all": 0.1},
        "dev_pitch_deg": {"all": None},
        "max_abs_roll_deg": 0.5,
        "max_abs_pitch_deg": None,
        "non_finite_commands": 0,
        "max_abs_cmd_velocity": 0.2,
        "dev_f": {"RM": {"upslope": 71.2, "all": 40.0}},
        "suspension_s": {"RM": {"upslope": 0.0, "all": 0.0}},
        "max_pos_err_m": {"RM": 0.004},
        "target_swing_N": {"RM": 150.0},
        "mode_changes": 0,
        "guard_trips": 0,
        "commands_beyond_limits": 0,
    }
    muddy = {"ic": {**row, "max_target_swing_N": 0.0, "mean_dev_f_N": 50.0}}
    return {"schema_version": 1, "meta": reproduction.Meta(fast=True).to_json(), "hexapod_muddy_road": muddy}


def test_a_results_json_round_trips_exactly(tmp_path):
    data = _reproduction()
    path = tmp_path / "results.json"
    path.write_text(json.dumps(data))
    rep = reproduction.load(path)
    assert rep.hexapod_muddy_road.cases["ic"].dev_f["RM"]["upslope"] == 71.2
    assert json.loads(json.dumps(rep.to_json())) == data


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(schema_version=2), "schema_version = 2; this vtfic reads version 1"),
        (lambda d: d["hexapod_muddy_road"]["ic"].update(dev_f_RM=1.0), "hexapod_muddy_road.cases.ic.dev_f_RM"),
        (lambda d: d["hexapod_muddy_road"]["ic"].pop("mean_dev_f_N"), "mean_dev_f_N: Field required"),
        (lambda d: d.pop("meta"), "no 'meta' key"),
    ],
)
def test_a_results_json_of_another_layout_is_refused_in_one_line(tmp_path, edit, message):
    data = _reproduction()
    edit(data)
    path = tmp_path / "results.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ConfigError) as err:
        reproduction.load(path)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_file_without_a_schema_version_is_read_as_version_1(tmp_path):
    data = _reproduction()
    del data["schema_version"]
    path = tmp_path / "results.json"
    path.write_text(json.dumps(data))
    assert reproduction.load(path).schema_version == 1


def test_every_table_refuses_an_unknown_key():
    for module in MODULES:
        for obj in vars(module).values():
            if isinstance(obj, type) and issubclass(obj, tables.Table) and obj.__module__ == module.__name__:
                assert obj.model_config.get("extra") == "forbid", obj


def test_the_literal_sections_suspension_is_the_whole_runs_once():
    """The section once summed every phase and ``all`` too, twice the run's suspension."""
    phases = {"flat1": 0.0, "upslope": 0.1, "downslope": 0.25, "flat2": 0.0, "all": 0.35}
    row = single_leg.LegMetrics(
        dev_f=dict.fromkeys(phases, 10.0), suspension_s=phases, max_pos_err_m=0.01, max_abs_cmd_velocity=0.2
    )
    text = literal_section(single_leg.LiteralFailure(cases={"ic": row}))
    assert "| ic | 10.0 | 10.0 | 10.0 | 10.0 | 0.350 | 0.010 |" in text


ROOT = Path(__file__).parents[1]
DATA = ROOT / "docs" / "data"


def test_the_committed_reproduction_round_trips_exactly():
    """A whole reproduction's results.json (docs/data/reproduction.json) read into the typed models and written
    back: the same JSON, every number and key."""
    path = DATA / "reproduction.json"
    assert json.loads(json.dumps(reproduction.load(path).to_json())) == {
        "schema_version": 1,
        **json.loads(path.read_text()),
    }


def test_the_readmes_figures_are_generated_from_the_committed_reproduction():
    """README.md's figures are what `vtfic report --from docs/data/reproduction.json --readme README.md`
    writes, never edited by hand."""
    assert front.block(reproduction.load(DATA / "reproduction.json")) in (ROOT / "README.md").read_text()


def test_the_benchmarks_page_is_generated_from_the_committed_bench_json():
    """docs/benchmarks.md is what `vtfic bench --from docs/data/bench.json --docs docs/benchmarks.md` writes."""
    bench_json = json.loads((DATA / "bench.json").read_text())
    assert (ROOT / "docs" / "benchmarks.md").read_text() == bench.markdown(bench_json)
