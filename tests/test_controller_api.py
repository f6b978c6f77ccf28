"""The controller API (vtfic.control.api): a user's controller named like a preset, wrapped by the same
safety stack as the built-ins, its failures recorded, its parameters validated, its diagnostics logged."""

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from vtfic.cli import EXIT_CONTROLLER_FAILED, main
from vtfic.control import api
from vtfic.interfaces import Measurement
from vtfic.sim.api import run_scenario
from vtfic.sim.results import load_run
from vtfic.sim.scenario import build, controller_for, resolve, scenario
from vtfic.trajectory import read_timeseries
from vtfic.validation import ConfigError

ROOT = Path(__file__).resolve().parents[1]
FAULTY = ROOT / "tests" / "controllers" / "faulty.py"
EXAMPLES = ROOT / "examples" / "controllers"
PD = f"{EXAMPLES / 'force_pd.py'}:ForcePD"
FLAT = scenario("flat").replace({"run.x_end": None, "run.duration": 0.3})


def faulty(name):
    return f"{FAULTY}:{name}"


def invoke(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def with_controller(name, **options):
    return FLAT.replace({"control.preset": name, "control.options": options})


# -- naming a controller ---------------------------------------------------------------------------------------
def test_a_preset_a_file_and_a_module_name_a_controller(monkeypatch):
    assert api.find("vtfic").builtin
    ref = api.find(PD)
    assert ref.cls.__name__ == "ForcePD" and ref.source == "file" and ref.level == "target"
    monkeypatch.syspath_prepend(str(EXAMPLES))
    assert api.find("admittance:Admittance").level == "velocity"
    assert api.find("admittance:Admittance").source == "module"


def test_an_entry_point_names_a_controller_and_vtfic_list_shows_it(monkeypatch):
    class EntryPoint:
        name, value = "pd", "force_pd:ForcePD"

        def load(self):
            return api.find(PD).cls
    monkeypatch.setattr(api, "entry_points", lambda: {"pd": EntryPoint()})
    assert api.find("pd").source == "entry point"
    out = invoke("list").output
    assert "installed controllers" in out and "pd" in out and "target-level" in out


@pytest.mark.parametrize("name, needle", [
    ("nope", "must be a preset or an installed controller"),
    ("missing.py:X", "no such file"),
    (f"{EXAMPLES / 'force_pd.py'}:Nope", "has no attribute 'Nope'"),
    (f"{FAULTY}:NotAController", "level = 'force'"),
    ("no_such_module_xyz:C", "importing no_such_module_xyz failed"),
    (f"{EXAMPLES / 'force_pd.py'}:", "class name is missing"),
])
def test_a_bad_controller_name_is_one_line_naming_the_field(name, needle):
    with pytest.raises(ConfigError) as exc:
        with_controller(name)
    assert needle in str(exc.value) and str(exc.value).startswith(f"control.preset = {name!r}: ")
    assert "\n" not in str(exc.value)


def test_the_scenario_key_controller_is_the_key_preset(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(f"name: mine\nterrain: {{kind: flat}}\ncontrol: {{controller: '{PD}'}}\n"
                    "run: {duration: 0.2}\n")
    r = invoke("run", str(path), "--out", str(tmp_path / "o"), "--quiet")
    assert r.exit_code == 0, r.output
    assert "ForcePD" in r.output


def test_a_relative_file_name_is_kept_absolute(monkeypatch):
    monkeypatch.chdir(EXAMPLES)
    sc = with_controller("force_pd.py:ForcePD")
    assert sc.control.preset == PD


# -- its parameters ----------------------------------------------------------------------------------------------
def test_its_options_are_validated_with_field_value_range_and_unit(tmp_path):
    r = invoke("run", "flat", "--controller", PD, "--set", "control.options.k_pitch=-5", "--out", str(tmp_path))
    assert r.exit_code == 2
    line = r.output.strip()
    assert "control.options.k_pitch" in line and "-5" in line and "N·m/rad" in line and "0" in line
    r = invoke("run", "flat", "--controller", PD, "--set", "control.options.k_yaw=1", "--out", str(tmp_path))
    assert r.exit_code == 2 and "control.options.k_yaw" in r.output and "ForcePD.Params" in r.output


def test_its_options_and_the_stacks_sections_are_set_side_by_side():
    sc = with_controller(PD, k_pitch=123.0, safety={"acceleration_limit": 20.0}, impedance={"velocity_limit": 0.5})
    assert sc.controller_options().k_pitch == 123.0
    assert sc.controller_params().impedance.velocity_limit == 0.5


# -- the safety layer wraps it -------------------------------------------------------------------------------------
def test_it_sees_the_checked_measurement_and_the_plants_facts():
    Recorder = api.find(faulty("Recorder")).cls
    r, controller = controller_for(resolve(with_controller(faulty("Recorder"))))
    m = Measurement(force=np.full(6, 600.0), foot_height=np.zeros(6), foot_velocity=np.zeros(6), speed=1.0,
                    time=0.0, body_height=0.0, pitch=0.0, roll=0.0, pitch_rate=0.0, roll_rate=0.0)
    controller.reset(m)
    bad = np.full(6, 600.0)
    bad[3] = np.nan
    controller.step(Measurement(**{**m.__dict__, "force": bad, "time": 0.001}))
    obs = Recorder.seen[-1]
    assert isinstance(obs, api.Observation)
    assert np.all(np.isfinite(obs.force)) and obs.force[3] == 600.0   # the last good value stands in
    assert obs.target_force == r.params.target_force and obs.modes.shape == (6,)
    facts = Recorder.facts[0]
    assert facts.n_legs == 6 and facts.mass == r.mass and facts.period == r.params.period
    assert facts.inertia_pitch == r.scenario.plant.inertia_pitch and facts.leg_x[0] > 0 > facts.leg_x[2]


@pytest.mark.parametrize("name", ["NaNVelocity", "CompiledNaNVelocity"])
def test_a_non_finite_output_hands_its_leg_to_ic_and_never_reaches_the_command(name):
    run = run_scenario(with_controller(faulty(name)))
    v = run.result.signals["cmd_velocity"]
    assert np.all(np.isfinite(v))
    modes = run.result.signals["mode"]
    assert np.all(modes[:, [0, 2]] == 1) and np.all(modes[:, [1, 3, 4, 5]] == 0)
    assert run.metrics.non_finite_commands == 0


@pytest.mark.parametrize("name", ["HugeVelocity", "HugeTarget", "CompiledHugeVelocity", "CompiledHugeTarget"])
def test_the_guard_keeps_any_output_within_the_limits(name):
    run = run_scenario(with_controller(faulty(name)))
    limit = run.resolved.params.impedance.velocity_limit
    assert np.max(np.abs(run.result.signals["cmd_velocity"])) <= limit + 1e-12
    assert run.metrics.commands_beyond_limits == 0


@pytest.mark.parametrize("name", ["HugeTarget", "CompiledHugeTarget"])
def test_a_runaway_target_hands_its_leg_to_ics_law_in_the_same_period(name):
    """A target beyond ±safety.target_limit (1e9 N here) never reaches the law: every leg runs IC's law
    from the first period, exactly as the `ic` preset commands it, and the mode change names the check.
    Without the check (null), the same controller drives the legs at the velocity limit."""
    run = run_scenario(with_controller(faulty(name)))
    ic = run_scenario(with_controller("ic"))
    assert np.all(run.result.signals["mode"] == 1)
    events = run.metrics.mode_changes
    assert len(events) == 6 and {e["reason"] for e in events} == {"target force implausible (beyond safety.target_limit)"}
    assert all(e["time"] == 0.0 for e in events)
    np.testing.assert_array_equal(run.result.signals["cmd_velocity"], ic.result.signals["cmd_velocity"])
    off = run_scenario(with_controller(faulty(name), safety={"target_limit": None}))
    assert np.all(off.result.signals["mode"] == 0)
    limit = off.resolved.params.impedance.velocity_limit
    assert np.max(np.abs(off.result.signals["cmd_velocity"])) == pytest.approx(limit)


# -- a failing controller --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("name, period, needle", [
    ("RaisesAt", 50, "step raised ZeroDivisionError: boom"),
    ("WrongShape", 0, "output of shape (3,), expected (6,)"),
    ("InitRaises", 0, "init raised RuntimeError: no start"),
    ("CompiledBadState", 0, "init returned a state of shape (2, 2): a compiled step's is 1-D"),
    ("CompiledRaisesAt", 50, "step raised ValueError: boom (in the compiled loop)"),
])
def test_a_failing_controller_is_named_with_its_period_and_the_run_directory_records_the_stop(tmp_path, name,
                                                                                           period, needle):
    out = tmp_path / "run"
    r = CliRunner().invoke(main, ["run", "flat", "--controller", faulty(name), "--out", str(out), "--set",
                                  "run.duration=0.3", "--set", "run.x_end=null", "--quiet"])
    assert r.exit_code == EXIT_CONTROLLER_FAILED
    line = r.output.strip()
    assert line.count("\n") == 0 and "Traceback" not in line
    assert f"controller {faulty(name)} failed at period {period}" in line and needle in line
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["status"] == "failed" and manifest["failure"]["period"] == period
    assert load_run(out).status == "incomplete" and needle in load_run(out).reason
    assert len(read_timeseries(out)["time"]) == period   # every period before the failure


# -- its diagnostics -------------------------------------------------------------------------------------------------
def test_its_diagnostics_are_logged_with_the_run(tmp_path):
    out = tmp_path / "run"
    r = invoke("run", "flat", "--controller", PD, "--out", str(out), "--set", "run.duration=0.2", "--set",
               "run.x_end=null", "--quiet")
    assert r.exit_code == 0, r.output
    header = read_timeseries(out)
    assert {f"diag.shift_{leg}" for leg in ("LF", "LM", "LH", "RH", "RM", "RF")} <= set(header)


def test_a_controller_that_returns_the_nominal_targets_runs_as_ic():
    """The wrapper's two phases around the user's step are IC's step when the step returns F^d on every leg:
    it adds nothing of its own to the chain."""
    mine = run_scenario(with_controller(f"{FAULTY}:Recorder"))
    ic = run_scenario(FLAT.replace({"control.preset": "ic"}))
    np.testing.assert_allclose(mine.result.signals["cmd_velocity"], ic.result.signals["cmd_velocity"],
                               rtol=0, atol=1e-12)


@pytest.mark.parametrize("base", ["recommended", "vtfic"])
def test_a_residual_controller_with_zero_offsets_runs_its_base_preset_exactly(base):
    slope = scenario("single-slope")
    mine = run_scenario(slope.replace({"control.preset": faulty("ZeroResidual"), "control.options.base": base}))
    preset = run_scenario(slope.replace({"control.preset": base}))
    np.testing.assert_array_equal(mine.result.signals["cmd_velocity"], preset.result.signals["cmd_velocity"])
    assert mine.metrics == preset.metrics
    offset = run_scenario(slope.replace({"control.preset": faulty("ZeroResidual"), "control.options.offset": 30.0}))
    # the first period sees the same measurement: the target differs by the offset alone
    np.testing.assert_allclose(offset.result.signals["F_di"][0] - preset.result.signals["F_di"][0], 30.0, atol=1e-9)
    assert offset.metrics.dev_f != preset.metrics.dev_f


def test_a_residual_controller_needs_a_base_preset():
    with pytest.raises(ConfigError, match="field base"):
        api.find(faulty("ResidualWithoutBase"))


# -- the hardware host resolves what the simulation resolves --------------------------------------------------------
@pytest.mark.parametrize("name", ["vtfic", "lqr-preview", PD])
def test_the_hw_host_and_the_simulation_resolve_the_same_parameters(name):
    sc = scenario("single-slope").replace({"plant.kind": "hexapod", "control.preset": name})
    host, _ = controller_for(resolve(sc))          # the hardware host: the plant reports no facts
    sim = build(sc).resolved
    assert host.params == sim.params


def test_any_controller_may_drive_the_same_fake_but_not_at_another_period():
    from vtfic.hw.lockstep import config_hash
    sc = scenario("single-slope").replace({"plant.kind": "hexapod"})
    assert config_hash(sc) == config_hash(sc.replace({"control.preset": PD, "control.options": {"k_pitch": 1.0}}))
    assert config_hash(sc) != config_hash(sc.replace({"control.period_ms": 2.0}))
    assert config_hash(sc) != config_hash(sc.replace({"speed": 1.5}))


# -- sweep and tune over its own fields ----------------------------------------------------------------------------
def test_a_sweep_and_a_tune_search_its_fields_over_their_declared_ranges(tmp_path):
    from vtfic import sweep, tune
    spec = sweep.load_spec(EXAMPLES / "sweep-force-pd.yaml")
    assert spec.set["control.controller"] == PD     # relative to the spec
    assert spec.random.params["control.options.k_pitch"] == {"uniform": [0.0, 1e5]}
    assert spec.random.params["control.options.d_pitch"] == {"uniform": [0.0, 1e4]}
    t = tune.load_spec(EXAMPLES / "tune-force-pd.yaml")
    assert t.controller == PD and t.params["k_roll"] == {"uniform": [0.0, 1e5]}
    assert tune.preset_values(t) == {"k_pitch": 2000.0, "d_pitch": 200.0, "k_roll": 1000.0}   # its defaults
    bad = tmp_path / "bad.yaml"
    bad.write_text(f"scenario: flat\nset: {{control.controller: '{PD}'}}\nrandom:\n  params:\n"
                   "    control.options.k_pitch: {range: [loguniform]}\nmetrics: [max_abs_pitch_deg]\n")
    with pytest.raises(ConfigError, match=r"random.params.control.options.k_pitch.range = \[loguniform\]: .*low > 0"):
        sweep.load_spec(bad)
    bad.write_text("scenario: flat\nrandom:\n  params:\n    speed: {range: [uniform]}\nmetrics: [max_abs_pitch_deg]\n")
    assert sweep.load_spec(bad).random.params["speed"] == {"uniform": [0.0, 10.0]}   # a scenario field's range
    bad.write_text("scenario: flat\nrandom:\n  params:\n    description: {range: [uniform]}\n"
                   "metrics: [max_abs_pitch_deg]\n")
    with pytest.raises(ConfigError, match="description: the field has no range on both sides"):
        sweep.load_spec(bad)


def test_it_runs_on_the_single_leg_without_a_body():
    sc = scenario("single-slope").replace({"plant.kind": "leg", "run.x_end": 0.3, "control.preset": PD})
    run = run_scenario(sc)
    assert run.result.leg_names == ("RM",) and run.result.diagnostics["shift"].shape == (len(run.result.time), 1)
    assert np.all(np.isfinite(run.result.signals["cmd_velocity"])) and run.result.failure is None


def test_compare_shows_its_diagnostics_beside_a_built_in(tmp_path):
    for name, controller in (("mine", PD), ("ic", "ic")):
        r = invoke("run", "flat", "--controller", controller, "--out", str(tmp_path / name), "--set",
                   "run.duration=0.2", "--set", "run.x_end=null", "--quiet")
        assert r.exit_code == 0, r.output
    r = invoke("compare", str(tmp_path / "mine"), str(tmp_path / "ic"), "--out", str(tmp_path / "cmp.html"))
    assert r.exit_code == 0, r.output
    page = (tmp_path / "cmp.html").read_text()
    assert "controller diagnostic diag.shift" in page and "run 1 RF" in page


def test_a_sweep_grid_ranks_a_controller_file_beside_a_preset(tmp_path):
    from vtfic import sweep
    spec = tmp_path / "grid.yaml"
    (tmp_path / "mine.py").write_text((EXAMPLES / "force_pd.py").read_text())   # beside the spec
    spec.write_text("scenario: flat\nset: {run.x_end: null, run.duration: 0.1}\n"
                    "grid: {control.preset: [ic, 'mine.py:ForcePD']}\nmetrics: [max_abs_pitch_deg]\n")
    loaded = sweep.load_spec(spec)
    assert loaded.grid["control.preset"] == ["ic", f"{(tmp_path / 'mine.py').resolve()}:ForcePD"]
    res = sweep.run(loaded, tmp_path / "out", workers=1)
    assert res["failed"] == 0
    rows = (tmp_path / "out" / "runs.csv").read_text().splitlines()
    assert len(rows) == 3 and "mine.py:ForcePD" in rows[2]
