"""Config rejection catalogue: every bad scenario is rejected before anything runs, naming the key."""

import pytest

from vtfic.sim.scenario import builtin_names, load_scenario
from vtfic.validation import ConfigError

from vtfic.experiments.config_cases import CASES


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
