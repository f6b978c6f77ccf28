"""Reliability: measurement checks, degraded modes, output guard, faults, manifests, SIGKILL."""

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from conftest import measurement
from vtfic.control import VTFICController, preset
from vtfic.control import api
from vtfic.interfaces import HOLD, IC, STOP, VTFIC, Measurement
from vtfic.experiments.faults import PHASE_ONSET, WINDOW, detection, fault_case, kill_test
from vtfic.runs import run_to_dir
from vtfic.sim.api import run_many, run_scenario
from vtfic.sim.faults import FAULT_KINDS
from vtfic.sim.results import load_run
from vtfic.sim.scenario import controller_for, load_scenario, resolve, scenario

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)


SCRIPTED = f"{Path(__file__).parent / 'controllers' / 'faulty.py'}:Scripted"


@settings(max_examples=100, deadline=None)
@given(outputs=st.lists(st.lists(floats, min_size=6, max_size=6), min_size=1, max_size=20))
def test_the_guard_keeps_any_velocity_command_finite_and_within_every_limit(outputs):
    """Whatever a velocity-level controller returns (NaN, ±inf, 1e300 or fine), the command the robot gets is
    finite, within the velocity limit and the stroke, and changes by at most a_max·T per period except
    where the stroke's end stopped it."""
    sc = scenario("flat").replace({"control.preset": SCRIPTED, "control.options": {
        "safety": {"stroke": (-1.4, -0.6), "acceleration_limit": 200.0}}})
    api.find(SCRIPTED).cls.outputs = outputs
    _, c = controller_for(resolve(sc))
    m = Measurement(force=np.full(6, 600.0), foot_height=np.full(6, -1.0), foot_velocity=np.zeros(6), speed=1.0,
                    time=0.0, body_height=0.9, pitch=0.0, roll=0.0, pitch_rate=0.0, roll_rate=0.0)
    c.reset(m)
    v_prev = np.zeros(6)
    for k in range(len(outputs) + 1):
        cmd = c.step(Measurement(**{**m.__dict__, "time": 1e-3 * (k + 1)}))
        v, x = cmd.velocity, cmd.position
        assert np.all(np.isfinite(v)) and np.all(np.isfinite(x))
        assert np.all(np.abs(v) <= 1.0)
        assert np.all((x >= -1.4) & (x <= -0.6))
        at_end = (x <= -1.4 + 1e-12) | (x >= -0.6 - 1e-12)
        assert np.all((np.abs(v - v_prev) <= 0.2 + 1e-12) | (at_end & (v == 0.0)))
        v_prev = v


def _drive_into_the_end(braking):
    """A velocity-level controller asking +1 m/s of every leg from X^c = −1.0 m towards the stroke's end at
    −0.6 m, with ``safety.stroke_braking`` = ``braking``: the guard's commands (velocity, position) per period."""
    sc = scenario("flat").replace({"control.preset": SCRIPTED, "control.options": {
        "safety": {"stroke": (-1.4, -0.6), "acceleration_limit": 200.0, "stroke_braking": braking}}})
    api.find(SCRIPTED).cls.outputs = [np.ones(6)] * 700
    _, c = controller_for(resolve(sc))
    m = Measurement(force=np.full(6, 600.0), foot_height=np.full(6, -1.0), foot_velocity=np.zeros(6), speed=1.0,
                    time=0.0, body_height=0.9, pitch=0.0, roll=0.0, pitch_rate=0.0, roll_rate=0.0)
    c.reset(m)
    commands = [c.step(Measurement(**{**m.__dict__, "time": 1e-3 * (k + 1)})) for k in range(700)]
    return np.array([cmd.velocity[0] for cmd in commands]), np.array([cmd.position[0] for cmd in commands])


def test_the_guard_brakes_a_leg_into_its_stroke_end_within_the_acceleration_limit():
    """Towards an end the command stays within √(2·a·room) (a = stroke_braking, room what is left of the stroke
    before the period), changing by at most a_max·T a period, and the leg crosses the end's last millimetre at
    under √(2·a·1 mm) ≈ 0.1 m/s, over 10 ms or more; without braking (null) it runs into the end at 1 m/s and stops there within
    one period, 5× beyond the acceleration limit (the behaviour before the braking)."""
    a, dv, T = 4.9, 0.2, 1e-3
    v, x = _drive_into_the_end(a)
    room = -0.6 - np.concatenate([[-1.0], x[:-1]])
    assert np.all(v <= np.sqrt(2 * a * np.maximum(room, 0.0)) + 1e-12)
    assert np.all(np.abs(np.diff(np.concatenate([[0.0], v]))) <= dv + 1e-12)
    assert x[-1] == pytest.approx(-0.6, abs=1e-3) and np.all(x <= -0.6)  # it does reach the end
    last_mm = room <= 1e-3
    assert v[last_mm].max() <= np.sqrt(2 * a * 1e-3) and last_mm[v > 0].sum() >= 10  # ≥ 10 ms to cross it
    v_off, x_off = _drive_into_the_end(None)
    stop = int(np.argmax(v_off == 0.0))
    assert v_off[stop - 1] == pytest.approx(1.0) and np.all(x_off <= -0.6)


@settings(max_examples=40, deadline=None)
@given(seq=st.lists(st.tuples(floats, floats, floats, floats, floats), min_size=1, max_size=30),
       name=st.sampled_from(["ic", "vtfic", "vtfic-ff", "vtfic-paper"]))
@pytest.mark.slow
def test_six_leg_controller_never_emits_bad_commands(seq, name):
    params = preset(name, safety={"stroke": (-1.4, -0.6)})
    c = VTFICController(params, (6,))
    c.reset(measurement(np.full(6, 600.0), -1.0, 0.0, 1.0))
    for k, (f, h, vel, roll, speed) in enumerate(seq):
        m = measurement(np.array([f, 600, 600, 600, 600, 600.0]), np.array([h, -1, -1, -1, -1, -1.0]), vel,
                        speed, t=1e-3 * (k + 1))
        m = type(m)(**{**m.__dict__, "body_height": 0.9, "pitch": 0.0, "roll": roll})
        cmd = c.step(m)
        assert np.all(np.isfinite(cmd.velocity)) and np.all(np.isfinite(cmd.position))
        assert np.all(np.abs(cmd.velocity) <= 1.0)
        assert np.all((cmd.position >= -1.4) & (cmd.position <= -0.6))


def _controller(n=1, **safety):
    c = VTFICController(preset("vtfic", safety=safety), (n,))
    c.reset(measurement(np.full(n, 600.0), -0.12, 0.0, 1.0))
    return c


def test_bad_sample_rejected_in_the_same_cycle_and_last_good_stands_in():
    c = _controller()
    c.step(measurement([610.0], -0.12, t=1e-3))
    for bad in (np.nan, np.inf, 1e6, -3000.0):
        c.step(measurement([bad], -0.12, t=c.state.last_time[0] + 1e-3))
        assert c.diagnostics["rejected"][0] == 1.0
        assert c.state.last_force[0, 0] == 610.0
        assert c.diagnostics["mode"][0] == VTFIC   # within the hold budget


def test_force_lost_degrades_to_hold_then_recovers_one_mode_at_a_time():
    c = _controller(hold_cycles=5, recovery_time=0.01)
    t = 0.0
    for k in range(6):
        t += 1e-3
        c.step(measurement([np.nan], -0.12, t=t))
    assert c.diagnostics["mode"][0] == HOLD
    assert c.mode_changes[-1]["reason"] == "force sensor lost" and c.mode_changes[-1]["time"] == pytest.approx(t)
    modes = []
    for k in range(40):
        t += 1e-3
        c.step(measurement([600.0], -0.12, t=t))
        modes.append(int(c.diagnostics["mode"][0]))
    assert modes[0] == HOLD and IC in modes and modes[-1] == VTFIC
    assert [e["to"] for e in c.mode_changes] == ["hold", "ic", "vtfic"]


def test_attitude_lost_limits_every_leg_to_ic_and_too_many_holds_stop():
    c = VTFICController(preset("vtfic", safety={"hold_cycles": 2}), (6,))
    base = dict(body_height=0.9, pitch=0.0, roll=0.0)
    m0 = measurement(np.full(6, 600.0), -1.0)
    c.reset(type(m0)(**{**m0.__dict__, **base}))
    for k in range(4):
        m = measurement(np.full(6, 600.0), -1.0, t=1e-3 * (k + 1))
        cmd = c.step(type(m)(**{**m.__dict__, **base, "roll": np.nan}))
    np.testing.assert_array_equal(c.diagnostics["mode"], IC)
    assert {e["reason"] for e in c.mode_changes} == {"attitude sensor lost"}
    for k in range(4, 8):
        m = measurement(np.array([np.nan, np.nan, np.nan, 600, 600, 600]), -1.0, t=1e-3 * (k + 1))
        cmd = c.step(type(m)(**{**m.__dict__, **base}))
    np.testing.assert_array_equal(c.diagnostics["mode"], STOP)
    assert cmd.stop is True and np.all(np.abs(cmd.velocity) <= 1.0)
    for k in range(8, 400):  # the stop is latched
        m = measurement(np.full(6, 600.0), -1.0, t=1e-3 * (k + 1))
        cmd = c.step(type(m)(**{**m.__dict__, **base}))
    assert cmd.stop is True


def test_stale_packets_hold_then_stop():
    c = _controller(hold_cycles=3, stall_time=0.01)
    m = measurement([600.0], -0.12, t=1e-3)
    c.step(m)
    for _ in range(20):
        cmd = c.step(m)          # the same packet again: no fresh data
    assert c.diagnostics["mode"][0] == STOP and cmd.stop
    reasons = [e["reason"] for e in c.mode_changes]
    assert "supervisor stalled: no fresh data" in reasons or "measurements stale (link)" in reasons


def test_stop_decelerates_the_robot():
    sc = load_scenario("single-slope", faults=[{"kind": "force-nan", "leg": "all", "start": 0.3, "end": 2.0}])
    run = run_scenario(sc)
    x = run.result.leg("foot_x", "RM")
    speed_end = (x[-1] - x[-101]) / 0.1
    assert speed_end < 0.05
    assert any(e["to"] == "stop" for e in run.metrics.mode_changes)


def test_no_false_mode_changes_in_fault_free_runs():
    specs = [scenario("single-slope").replace(speed=v, control={"preset": p}) for v in (0.5, 1.0, 1.5, 2.0)
             for p in ("ic", "vtfic", "vtfic-ff")]
    specs += [scenario(s).replace(control={"preset": p}) for s in ("multi-slope", "muddy-road") for p in ("ic", "vtfic")]
    for spec, run in zip(specs, run_many(specs)):
        assert run.metrics.mode_changes == [], spec
        assert run.metrics.commands_beyond_limits == 0


# -- the fault matrix: each fault × each terrain phase ------------------------------------
SAME_CYCLE = {"force-nan", "imu-nan", "packet-delay"}  # a packet loss is random: its first loss comes later


@pytest.mark.parametrize("phase", list(PHASE_ONSET))
@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_fault_matrix(kind, phase):
    params = {"amplitude": 9000.0, "probability": 1.0} if kind == "force-spike" else {}
    f = fault_case(kind, PHASE_ONSET[phase], **params)
    end = min(2.42, f["end"] + 0.3)
    run = run_scenario(load_scenario("single-slope", [f"run.x_end={end}"], faults=[f]))
    m = run.metrics
    assert m.non_finite_commands == 0
    assert m.commands_beyond_limits == 0
    assert m.faults_injected > 0
    assert np.all(np.isfinite(run.result.signals["cmd_velocity"]))
    det = detection(run, f)
    if kind in SAME_CYCLE or kind == "force-spike":
        assert det.latency_s is not None and det.latency_s <= 1e-3 + 1e-9
    if kind in ("force-stuck",) and phase in ("upslope", "downslope"):
        assert det.latency_s is not None and det.latency_s < WINDOW  # the foot moves: stuck is seen


FORCE_FAULTS = ("force-dropout", "force-nan", "force-stuck", "force-bias", "force-drift")


@pytest.mark.parametrize("phase", ["flat1", "upslope", "downslope"])
def test_a_force_sensor_fault_and_its_recovery_cost_the_other_legs_at_most_10_percent(phase):
    """RM's force sensor failing for 0.3 s in each phase: the other legs' dev_f over the whole run, and from the
    fault's end on (the recovery: estimated back to VTFIC), within 1.1x of the fault-free run's.  Before the
    monitor's second look, RM dying on the upslope was taken for the accelerometer (61x), and before estimated
    legs went straight back, the detour through IC's law cost 1.75-1.79x.  (On flat2 the fault-free deviation
    after the fault is under 1 N, 0.1 % of the target; ratios of it up to 2x are sub-newton, so not checked.)"""
    from vtfic.experiments.faults import case_spec, others_ratio, others_ratio_after

    faults = [fault_case(kind, PHASE_ONSET[phase]) for kind in FORCE_FAULTS]
    base, *runs = run_many([case_spec([])] + [case_spec([f]) for f in faults])
    for f, run in zip(faults, runs):
        assert others_ratio(run, base, "RM") <= 1.1, f
        assert others_ratio_after(run, base, f) <= 1.1, f


# -- results that are never lost ---------------------------------------------------------------
def test_manifest_verifies_and_detects_corruption(tmp_path):
    out = tmp_path / "run"
    run_to_dir(load_scenario("single-slope", ["run.x_end=0.5"]), out)
    rec = load_run(out)
    assert rec.ok and rec.manifest["status"] == "complete" and rec.metrics.dev_f
    assert set(rec.manifest["files"]) >= {"metrics.json", "timeseries.parquet", "scenario.yaml"}
    assert rec.manifest["versions"]["numpy"] and rec.manifest["seed"] == 0
    data = (out / "timeseries.parquet").read_bytes()
    (out / "timeseries.parquet").write_bytes(data[:-10])
    assert load_run(out).status == "corrupt"
    (out / "timeseries.parquet").unlink()
    assert load_run(out).status == "corrupt"
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["status"] = "running"
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert load_run(out).status == "incomplete"
    (out / "manifest.json").write_text("{not json")
    assert load_run(out).status == "corrupt"
    assert load_run(tmp_path / "nothing").status == "incomplete"


@pytest.mark.parametrize("victim", ["manifest.json"] + [pytest.param(v, marks=pytest.mark.slow)
                                                        for v in ("scenario.yaml", "timeseries.parquet", "metrics.json")])
def test_a_kill_while_a_result_file_is_written_leaves_an_incomplete_run(tmp_path, victim):
    """SIGKILL lands while ``victim`` is being written (proved: the process dies with -9 and its temporary
    file is left behind, open); the directory then loads as incomplete, never as complete or corrupt."""
    import os
    import subprocess
    import sys
    out = tmp_path / "run"
    env = {**os.environ, "VTFIC_KILL_ON_WRITE": victim}
    proc = subprocess.run([sys.executable, "-m", "vtfic.cli", "run", "single-slope", "--out", str(out),
                           "--set", "run.x_end=0.4"], env=env, capture_output=True, timeout=120)
    assert proc.returncode == -9, proc.stderr.decode()[-2000:]
    assert list(out.glob(f".{victim}.*.tmp")), "the kill did not land during the write"
    assert not (out / victim).exists() or victim == "manifest.json"
    rec = load_run(out)
    assert rec.status == "incomplete", rec.reason


def test_random_kills_never_leave_a_corrupt_run_that_loads():
    res = kill_test(trials=2, seed=5)
    assert res.corrupt == 0
    assert res.complete + res.incomplete == 2
