"""The body monitor (vtfic.control.redundancy): isolation of every leg and of the IMU, latency, the
estimated mode, the attitude envelope, its calibration, and the fault-free sweep on the reduced plant.

The MuJoCo figures (slower) are the redundancy experiment's; docs/redundancy.md quotes them.
"""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from vtfic.control import VTFICController, preset
from vtfic.control import redundancy as rd
from vtfic.experiments import redundancy as exp
from vtfic.interfaces import ESTIMATED, IC, LEGS, STOP, Measurement
from vtfic.sim.api import run_many, run_scenario
from vtfic.sim.scenario import REDUNDANCY, scenario
from vtfic.validation import ConfigError

ONSET = exp.FAULT_ONSET


def _slope(faults, **edits):
    return scenario("single-slope").replace({"speed": 1.0, "faults": faults, **edits})


def _first(run, reasons):
    return exp._found(run, ONSET, reasons)


@pytest.fixture(scope="module")
def cases():
    return exp.fault_cases("hexapod")


def test_a_200N_bias_on_each_leg_is_isolated_to_that_leg_within_200ms(cases):
    for leg in LEGS:
        row = cases[f"200 N bias {leg}"]
        assert row["named"] == leg, row
        assert row["latency_s"] <= 0.2, row
        assert row["max_mode"] == "estimated"


def test_a_500Nps_drift_within_500ms_and_a_2deg_imu_bias_within_300ms_are_named(cases):
    drift, imu = cases["500 N/s drift RM"], cases["2° IMU roll bias"]
    assert drift["named"] == "RM" and drift["latency_s"] <= 0.5
    assert imu["named"] == "IMU" and imu["latency_s"] <= 0.3
    assert imu["max_mode"] == "ic"            # every leg to IC, none held
    assert cases["0.6 m/s² accelerometer bias"]["named"] == "IMU"   # signature (1, 0, 0): no leg has it
    assert cases["baseline"]["monitor"]["detections"] == 0


def test_a_dead_force_sensor_stays_compliant_and_costs_the_other_legs_at_most_25_percent(cases):
    row = cases["RM force sensor dead"]
    assert row["named"] == "RM" and row["max_mode"] == "estimated"   # never hold
    assert max(row["other_legs_dev_ratio"].values()) <= 1.25, row["other_legs_dev_ratio"]


def test_without_the_monitor_the_dead_sensor_holds_its_leg_and_the_others_pay():
    """The guarantee the previous test checks, removed: the old rigid hold comes back."""
    dead = [{"kind": "force-dropout", "leg": "RM", "start": ONSET, "end": 10.0}]
    off = {"control.options.redundancy.enabled": False}
    base, faulty = run_many([_slope([], **off), _slope(dead, **off)])
    assert any(e["to"] == "hold" for e in faulty.metrics["mode_changes"])
    ratio = max(faulty.metrics["dev_f"][leg]["all"] / base.metrics["dev_f"][leg]["all"] for leg in LEGS if leg != "RM")
    assert ratio > 1.25


def test_an_imu_judged_wrong_gives_the_controller_the_legs_attitude():
    bias = [{"kind": "imu-bias", "roll_deg": 2.0, "start": ONSET, "end": 10.0}]
    on, off = run_many([_slope(bias), _slope(bias, **{"control.options.redundancy.enabled": False})])
    assert _first(on, exp.IMU)[1] == "IMU"
    assert on.metrics["max_abs_roll_deg"] < 0.6 * off.metrics["max_abs_roll_deg"]


def test_two_legs_estimated_keep_going_and_a_third_stops_the_robot():
    def dead(*legs):
        return [{"kind": "force-dropout", "leg": leg, "start": ONSET + 0.1 * k, "end": 10.0}
                for k, leg in enumerate(legs)]
    two, three = run_many([_slope(dead("RM", "LF")), _slope(dead("RM", "LF", "LH"))])
    modes = two.result.signals["mode"]
    assert modes.max() == ESTIMATED and (modes[-1] == ESTIMATED).sum() == 2
    assert three.result.signals["mode"].max() == STOP


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_the_attitude_envelope_fires_on_a_bound_or_a_fast_rate_and_clears_with_hysteresis(backend):
    p = preset("vtfic")
    c = VTFICController(p, (6,), LEGS, backend=backend)
    T, env = p.period, p.envelope
    # no accelerometer: the body equations are off, the envelope (angles and rates only) is not
    state = {"k": 0, "roll": 0.0}

    def go(rate, periods):
        """Roll at ``rate`` [rad/s] for ``periods`` (angle and gyro consistent, so the IMU stays trusted)."""
        for _ in range(periods):
            state["k"] += 1
            state["roll"] += rate * T
            c.step(Measurement(force=np.full(6, 600.0), foot_height=np.full(6, -0.9), foot_velocity=np.zeros(6),
                               speed=1.0, time=state["k"] * T, body_height=0.9, pitch=0.0, roll=state["roll"],
                               pitch_rate=0.0, roll_rate=rate))
    c.reset(Measurement(force=np.full(6, 600.0), foot_height=np.full(6, -0.9), foot_velocity=np.zeros(6),
                        speed=1.0, time=0.0, body_height=0.9, pitch=0.0, roll=0.0, pitch_rate=0.0, roll_rate=0.0,
                        ))
    go(0.0, 100)
    assert (c.diagnostics["mode"] == 0).all()
    go(0.6, 50)                      # 1.7°, rolling at 0.6 rad/s: past 5° within 0.1 s
    assert (c.diagnostics["mode"] == IC).all()
    assert state["roll"] < env.bound
    assert {e["reason"] for e in c.mode_changes} == {"attitude envelope"}
    hold = int(round(env.recover_time / T))
    go(0.3, 100)                     # to 3.4°, then stay there: above the 3° recovery bound
    go(0.0, hold + 50)
    assert (c.diagnostics["mode"] == IC).all()
    go(-0.5, 100)                    # back to ≈ 0.6°: clears after recover_time, then the supervisor's recovery
    go(0.0, hold + int(round(p.safety.recovery_time / T)) + 5)
    assert (c.diagnostics["mode"] == 0).all()
    assert c.monitor["envelope"] == 1 and c.monitor["detections"] == 0


def test_the_monitor_kernel_equals_its_uncompiled_form():
    """The compiled kernel and its Python source, stepped side by side through a bias, an alarm and isolation."""
    p = preset("vtfic").replace(redundancy=REDUNDANCY["hexapod"])
    rp = rd.pack(p, 6)
    rng = np.random.default_rng(5)
    states = [rd.init_state(1, 6), rd.init_state(1, 6)]
    for k in range(400):
        force = 600.0 + rng.normal(0.0, 2.0, 6)
        if k > 200:
            force[2] += 150.0
        rel = -0.9 + rng.normal(0.0, 1e-3, 6)
        vel = rng.normal(0.0, 1e-3, 6)
        true_sum = force.sum() - (150.0 if k > 200 else 0.0)
        body = np.array([0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, true_sum / rp[rd.R_MASS]])
        lost = np.zeros(6, dtype=np.bool_)
        outs = []
        for fn, s in zip((rd.monitor, rd.monitor.py_func), states):
            est, b = np.empty(6), body.copy()
            outs.append((fn(rp, s, 0, force, rel, vel, b, True, lost, est), est, b))
        assert outs[0][0] == outs[1][0]
        np.testing.assert_array_equal(outs[0][1], outs[1][1])
        np.testing.assert_array_equal(outs[0][2], outs[1][2])
    for a, b in zip(*states):
        np.testing.assert_array_equal(a, b)
    assert states[0].wrong[0, 2] and states[0].counts[0, 2] == 1     # LH named


@pytest.mark.slow
def test_the_stored_noise_levels_are_what_the_calibration_measures():
    measured = exp.calibrate("hexapod")
    assert measured == {k: REDUNDANCY["hexapod"][k] for k in measured}


def test_a_noise_level_is_a_validated_parameter_naming_its_unit():
    with pytest.raises(ConfigError, match=r"redundancy.noise_heave.*N"):
        scenario("single-slope").replace({"control.options.redundancy.noise_heave": -1.0})
    with pytest.raises(ConfigError, match=r"recover_bound = 0.2: must be < bound"):
        scenario("single-slope").replace({"control.options.envelope.recover_bound": 0.2})


@settings(max_examples=24, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(leg=st.integers(0, 5), factor=st.floats(0.0, 4.0).filter(lambda f: f < 0.7 or f > 1.6),
       sign=st.sampled_from([-1.0, 1.0]))
def test_constant_biases_above_the_detectable_size_are_isolated_and_below_it_never_trigger(leg, factor, sign):
    """On flat ground, with the plant's noise levels: a bias of ``factor`` × the detectable size."""
    sc = scenario("flat").replace({"run.x_end": None, "run.duration": 0.6})
    size = exp_bias = factor * rd.detectable_bias(sc.controller_params(), leg)
    fault = [{"kind": "force-bias", "leg": LEGS[leg], "bias": sign * exp_bias, "start": 0.2, "end": 10.0}]
    run = run_scenario(sc.replace({"faults": fault}))
    named = _named(run)
    if factor < 0.7:
        assert run.result.counters["monitor"]["detections"] == 0, size
    else:
        assert named == LEGS[leg], (size, run.result.counters["mode_changes"][:3])


def _named(run):
    return exp._found(run, 0.2, exp.WRONG)[1]


@pytest.mark.slow
def test_no_false_detection_in_the_fault_free_sweep_of_the_reduced_plant():
    """Every built-in six-leg scenario and ISO 8608 A–E × 5 seeds at 0.5–2 m/s, with vtfic and ic: no alarm
    anywhere, no envelope activation on the paper's scenarios, nothing past 8°."""
    res = exp.false_detections("hexapod", ("vtfic", "ic"))
    assert res["runs"] == 2 * 4 * (6 + 25)
    assert res["detections"] == 0, res["runs_with_detections"][:10]
    paper = ("single-slope", "multi-slope", "muddy-road")
    assert not [k for k in res["runs_with_envelope"] if k.split()[0] in paper]
    assert res["peak_attitude_deg"] <= 8.0
