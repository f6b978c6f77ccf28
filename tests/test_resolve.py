"""`vtfic resolve`: every value a run uses, each with where it comes from (vtfic.sim.provenance)."""

from pathlib import Path

import yaml
from click.testing import CliRunner

from vtfic.cli import main
from vtfic.sim.provenance import explain
from vtfic.validation import flat
from vtfic.sim.scenario import build, load_scenario

PD = f"{Path(__file__).resolve().parents[1] / 'examples' / 'controllers' / 'force_pd.py'}:ForcePD"


def test_each_value_has_its_source(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("name: mine\nspeed: 0.5\nterrain: {kind: flat}\nplant: {kind: hexapod}\nrun: {duration: 1.0}\n"
                    "control: {preset: lqr-preview, options: {fcac: {K: 2.0e-5}}}\n")
    res = explain(str(path), ("speed=1.5", "control.options.impedance.velocity_limit=0.8"))
    s, c = res["scenario"], res["controller"]
    assert s["speed"] == (1.5, "user") and s["name"] == ("mine", "scenario") and s["seed"][1] == "default"
    assert s["control.options.fcac.K"] == (2.0e-5, "scenario")
    assert c["fcac.K"] == (2.0e-5, "scenario") and c["impedance.velocity_limit"] == (0.8, "user")
    assert c["fdfe.force_form"] == ("dob", "preset lqr-preview")
    assert c["attitude.lqr.mass"][1] == "plant facts" and c["redundancy.inertia_pitch"][1] == "plant facts"
    assert c["safety.stroke"][1] == "plant" and c["period"][1] == "default (control.period_ms)"
    assert c["impedance.B_d"][1] in ("default", "preset lqr-preview")


def test_the_values_are_the_runs_and_the_yaml_reads_back():
    r = CliRunner().invoke(main, ["resolve", "single-slope", "--plant", "hexapod", "--controller", PD, "--set",
                                  "control.options.k_pitch=123"])
    assert r.exit_code == 0, r.output
    data = yaml.safe_load(r.output)
    sc = load_scenario("single-slope", ["control.options.k_pitch=123"], control={"preset": PD}).with_plant("hexapod")
    run = build(sc).resolved
    assert data["controller"] == flat(run.params.model_dump(mode="json"))
    assert data["options"] == {"k_pitch": 123.0, "d_pitch": 200.0, "k_roll": 1000.0, "d_roll": 100.0}
    lines = {line.split(":")[0].strip(): line for line in r.output.splitlines() if line.startswith("  ")}
    assert lines["k_pitch"].endswith("# user") and lines["d_pitch"].endswith("# default")
    assert lines["control.preset"].endswith("# user") and lines["plant.kind"].endswith("# user")


def test_bad_input_is_one_line():
    r = CliRunner().invoke(main, ["resolve", "single-slope", "--set", "speed=-1"])
    assert r.exit_code == 2 and r.output.count("\n") == 1 and "speed = -1" in r.output
