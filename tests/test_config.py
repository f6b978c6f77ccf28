"""Config rejection catalogue: every bad scenario is rejected before anything runs, naming the key."""

import pytest

from vtfic.sim.scenario import builtin_names, load_scenario
from vtfic.validation import ConfigError

# (override, substrings the message must contain: key path, value/range, unit)
CASES = [
    ("speed=-1", ["speed", "-1", ">= 0", "m/s"]),
    ("speed=fast", ["speed", "'fast'", "m/s"]),
    ("seed=-3", ["seed", "-3", ">= 0"]),
    ("foo=1", ["unknown key foo"]),
    ("terrain.heigth=0.1", ["unknown key terrain.heigth", "height"]),
    ("terrain.height=-0.1", ["terrain.height", "-0.1", "> 0", "[m]"]),
    ("terrain.height=2", ["terrain.height", "<= 0.5", "[m]"]),
    ("terrain.kind=bogus", ["terrain", "bogus", "single-slope"]),
    ("terrain.leave_x=1.0", ["leave_x", "length", "[m]"]),
    ("plant.contact_model=P3", ["plant.contact_model", "'P3'", "'P1', 'P2'"]),
    ("plant.step_ms=0.3", ["whole multiple", "0.3 ms", "[ms]"]),
    ("plant.step_ms=0", ["plant.step_ms", "> 0", "ms"]),
    ("plant.k_e=-5", ["plant.k_e", "> 0", "N/m"]),
    ("plant.actuator.kind=hydraulic", ["plant.actuator.kind", "'ideal', 'servo'"]),
    ("plant.actuator.stroke_mm=[900, 400]", ["stroke_mm", "min < max", "mm"]),
    ("plant.actuator.bandwidth_hz=0", ["plant.actuator.bandwidth_hz", "> 0", "Hz"]),
    ("control.period_ms=0", ["control.period_ms", "> 0", "ms"]),
    ("control.period_ms=1.1", ["whole multiple", "1.1 ms"]),
    ("control.target_force=0", ["control.target_force", "> 0", "[N]"]),
    ("control.preset=pid", ["preset", "'pid'", "vtfic-ff"]),
    ("control.options.fcac.K=-1", ["fcac.K", "-1", ">= 0"]),
    ("control.options.fcac.form=exp", ["fcac.form", "'exp'", "'power'"]),
    ("control.options.fdfe.trigger.delta_f_max=0", ["fdfe.trigger.delta_f_max", "> 0", "[N]"]),
    ("control.options.fdfe.predictor.ar_order=20", ["ar_order", "<= 8"]),
    ("control.options.fdfe.slope.source=gps", ["fdfe.slope.source", "'gps'", "terrain-observer"]),
    ("control.options.impedance.velocity_limit=0", ["impedance.velocity_limit", "> 0", "m/s"]),
    ("control.options.bogus=1", ["unknown key bogus"]),
    ("run.x_end=null", ["exactly one of x_end", "duration"]),
    ("run.x_end=-1", ["run.x_end", "x_start", "[m]"]),
    ("run.initial_contact=floating", ["run.initial_contact", "'settled', 'touching'"]),
    ("target_steps=[{time: 100, delta: 5}]", ["target_steps.0.time", "100", "duration", "[s]"]),
    ("target_steps=[{time: 0.1, delta: -900}]", ["target_steps.0.delta", "> 0", "[N]"]),
    ("target_steps=[{time: 0.1, delat: 5}]", ["unknown key target_steps.0.delat"]),
]


@pytest.mark.parametrize("override, needles", CASES, ids=[c[0] for c in CASES])
def test_rejected_with_key_value_range_unit(override, needles):
    with pytest.raises(ConfigError) as exc:
        load_scenario("single-slope", [override])
    msg = str(exc.value)
    for needle in needles:
        assert needle in msg, f"{needle!r} missing from: {msg}"


def test_speed_zero_with_x_end_is_inconsistent():
    with pytest.raises(ConfigError, match=r"speed = 0.*run.x_end.*m/s"):
        load_scenario("single-slope", ["speed=0"])


@pytest.mark.parametrize("text, needle", [
    ("speed: [1, 2", "malformed YAML"),
    ("- just\n- a list\n", "top level must be a mapping"),
    ("speed: 1\nspeed_typo: 2\n", "unknown key speed_typo"),
])
def test_bad_files(tmp_path, text, needle):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=needle):
        load_scenario(str(path))


def test_missing_file_and_bad_set_syntax(tmp_path):
    with pytest.raises(ConfigError, match="not a built-in scenario"):
        load_scenario(str(tmp_path / "nope.yaml"))
    with pytest.raises(ConfigError, match="key=value"):
        load_scenario("single-slope", ["speed"])


def test_builtins_load_and_speed_override():
    names = builtin_names()
    assert {"single-slope", "fcac-step", "force-step"} <= set(names)
    for name in names:
        load_scenario(name)
    assert load_scenario("single-slope", ["speed=1.5"]).speed == 1.5
    sc = load_scenario("single-slope", ["control.options.fdfe.predictor.kind=kalman"])
    assert sc.controller_params().fdfe.predictor.kind == "kalman"
