"""The compiled MuJoCo loop (`vtfic.sim.mujoco_loop`) against the runner's loop (`vtfic.sim.runner.simulate`) over
the same plant step: every logged signal, the body, the counters and the plant's own numbers equal, bit for bit.

The two loops share the per-period kernels (the measurement, the controller's step, the legs' `drive`); what
is compared is everything around them: the order of a period's work, the time, the logging, the stop's
deceleration, the warning and loop-closure checks, and ``mj_step`` called from compiled code."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytestmark = [pytest.mark.mujoco,
              pytest.mark.skipif(importlib.util.find_spec("mujoco") is None,
                                 reason="MuJoCo is not installed (pip install 'vtfic[mujoco]')")]

from vtfic.sim import mujoco_loop  # noqa: E402
from vtfic.sim.api import run_scenario  # noqa: E402
from vtfic.sim.runner import simulate  # noqa: E402
from vtfic.sim.scenario import build, load_scenario  # noqa: E402

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "controllers"


def _both(name: str, sets: list[str]):
    """(compiled loop, runner's loop) results and plants of one scenario, each from a fresh build."""
    sc = load_scenario(name, ["plant.kind=mujoco", *sets])
    fused, ref = build(sc), build(sc)
    assert mujoco_loop.loop_compiles(fused.plant, fused.controller)
    a = mujoco_loop.run_mujoco(fused.plant, fused.controller, fused.resolved)
    b = simulate(ref.plant, ref.controller, ref.resolved.duration, ref.resolved.target)
    return (a, fused.plant), (b, ref.plant)


def _assert_same(a, b):
    assert a.failure is None and b.failure is None
    assert np.array_equal(a.time, b.time)
    for group in ("signals", "body", "diagnostics"):
        x, y = getattr(a, group), getattr(b, group)
        assert set(x) == set(y), group
        for k in x:
            assert np.array_equal(x[k], y[k], equal_nan=True), f"{group}.{k}: max |Δ| {np.nanmax(np.abs(x[k] - y[k]))}"
    assert a.counters == b.counters


@pytest.mark.parametrize("name, sets", [
    ("single-slope", ["control.preset=vtfic", "speed=2.0"]),                  # guard trips, mode changes
    ("single-slope", ["control.preset=recommended", "plant.mujoco.legs=tendon"]),   # the body terms, tendon legs
    ("single-slope", ["control.preset=lqr-preview", "plant.actuator.kind=ideal", "run.x_end=1.6"]),   # no lag
    ("single-slope", ["control.period_ms=2", "run.x_end=1.2"]),               # two MuJoCo steps a period
    ("force-step", ["run.duration=0.8"]),                                     # a step of the target force
], ids=["vtfic-2mps", "recommended-tendon", "lqr-ideal", "period-2ms", "force-step"])
def test_the_compiled_mujoco_loop_equals_the_runner_s_loop_bit_for_bit(name, sets):
    (a, pa), (b, pb) = _both(name, sets)
    _assert_same(a, b)
    assert pa.t == pb.t and pa.speed_ref == pb.speed_ref and pa._steps == pb._steps
    assert pa.closure_stats() == pb.closure_stats()
    assert np.array_equal(pa.data.qpos, pb.data.qpos)


def test_a_stop_decelerates_the_wheels_in_the_compiled_loop_as_in_the_runner_s():
    """A controlled stop (``command.stop``) brings the wheels' speed reference down at the stop's deceleration in
    both loops.  To stop a fault-free run, readings above 700 N are taken as invalid and no leg may be held:
    at 2 m/s the legs' forces pass 700 N on the slope."""
    sets = ["speed=2.0", "control.options.safety.force_max=700", "control.options.safety.max_legs_in_hold=0"]
    (a, pa), (b, pb) = _both("single-slope", sets)
    _assert_same(a, b)
    assert any(e["to"] == "stop" for e in a.counters["mode_changes"])
    assert pa.speed_ref < 1.0, "the run stopped the robot"
    assert pa.speed_ref == pb.speed_ref


def test_runs_the_compiled_loop_cannot_take_go_to_the_runner_s():
    """The forward sensor, the adrc servos and a controller of the API keep the runner's loop (Python between
    the kernels); such a run still gives its result."""
    sc = load_scenario("single-slope", ["plant.kind=mujoco", "plant.mujoco.servo.kind=adrc", "run.x_end=0.8"])
    b = build(sc)
    assert not mujoco_loop.loop_compiles(b.plant, b.controller)
    assert run_scenario(sc).metrics.dev_f["RM"]["all"] > 0
    for sets in (["sensors.preview.enabled=true"], [f"control.controller={EXAMPLES / 'force_pd.py'}:ForcePD"]):
        b = build(load_scenario("single-slope", ["plant.kind=mujoco", *sets]))
        assert not mujoco_loop.loop_compiles(b.plant, b.controller), sets


def test_a_mujoco_warning_in_the_compiled_loop_fails_the_run_at_the_next_check(monkeypatch):
    """MuJoCo's warning counters are compared every 10 periods, as the plant's step does: a counter that moved
    since the reset raises `MujocoWarning` at that period (here the counters seen at the reset are made to
    differ from MuJoCo's, which reads as a warning counted in the first 10 ms)."""
    from vtfic.mujoco.plant import MujocoWarning

    sc = load_scenario("single-slope", ["plant.kind=mujoco", "run.x_end=0.5"])
    b = build(sc)
    real = mujoco_loop.prepare

    def seen_otherwise(*args, **kwargs):
        robot = real(*args, **kwargs)
        robot.warnings_seen[:] = -1
        return robot

    monkeypatch.setattr(mujoco_loop, "prepare", seen_otherwise)
    with pytest.raises(MujocoWarning, match=r"t = 0\.010 s"):
        mujoco_loop.run_mujoco(b.plant, b.controller, b.resolved)
