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
from vtfic.control.compiled import REASONS, WHY_IMU
from vtfic.experiments import redundancy as exp
from vtfic.interfaces import ESTIMATED, IC, LEGS, STOP, Measurement
from vtfic.sim.api import run_batch, run_many, run_scenario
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
        assert row.named == leg, row
        assert row.latency_s <= 0.2, row
        assert row.max_mode == "estimated"


def test_an_alarm_that_acts_is_counted_once_and_the_envelope_is_not_an_alarm():
    """`redundancy.acted`: a bias named (one leg estimated) and an IMU judged wrong (six legs to IC at one
    time) are one alarm each that acted; a fault-free run has none."""
    bias = [{"kind": "force-bias", "leg": "LF", "bias": 200.0, "start": ONSET, "end": 10.0}]
    imu = [{"kind": "imu-bias", "roll_deg": 2.0, "start": ONSET, "end": 10.0}]
    clean, biased, tilted = run_many([_slope([]), _slope(bias), _slope(imu)])
    assert [exp.acted(r) for r in (clean, biased, tilted)] == [0, 1, 1]
    assert len(tilted.metrics.mode_changes) >= 6


def test_a_500Nps_drift_within_500ms_and_a_2deg_imu_bias_within_300ms_are_named(cases):
    drift, imu = cases["500 N/s drift RM"], cases["2° IMU roll bias"]
    assert drift.named == "RM" and drift.latency_s <= 0.5
    assert imu.named == "IMU" and imu.latency_s <= 0.3
    assert imu.max_mode == "ic"            # every leg to IC, none held
    assert cases["0.6 m/s² accelerometer bias"].named == "IMU"   # signature (1, 0, 0): no leg has it
    assert cases["baseline"].monitor.detections == 0


def test_a_dead_force_sensor_stays_compliant_and_costs_the_other_legs_at_most_25_percent(cases):
    row = cases["RM force sensor dead"]
    assert row.named == "RM" and row.max_mode == "estimated"   # never hold
    assert max(row.other_legs_dev_ratio.values()) <= 1.25, row.other_legs_dev_ratio


def test_a_middle_sensor_dying_at_a_kink_is_named_not_taken_for_the_accelerometer():
    """A middle leg (x = 0) whose force steps within a period leaves, once the sampling slack is taken off, a
    heave-only residual, the accelerometer's signature: before isolation took its second look (the residual
    with the slack in it) RM dying at 0.62 s, as it met the slope, judged the IMU wrong and every leg ran IC
    with RM at 0 N.  Every onset around both kinks, 10 ms apart: the dead leg is named first, and once its
    reading is back it returns to VTFIC straight from `estimated`, never through IC's law."""
    onsets = [round(t, 2) for t in np.arange(0.55, 0.70, 0.01)] + [round(t, 2) for t in np.arange(0.95, 1.10, 0.01)]
    keys = [(leg, t) for leg in ("RM", "LM") for t in onsets]
    specs = [
        _slope([{"kind": "force-dropout", "leg": leg, "start": t, "end": t + 0.3}]) for leg, t in keys
    ]
    for (leg, t), run in zip(keys, run_batch(specs)):
        changes = [e for e in run.metrics.mode_changes if e["time"] >= t - 1e-9]
        assert changes and changes[0]["leg"] == leg, (leg, t, changes[:1])
        assert changes[0]["reason"] in exp.WRONG, (leg, t, changes[0])
        own = [(e["from"], e["to"]) for e in changes if e["leg"] == leg]
        assert own == [("vtfic", "estimated"), ("estimated", "vtfic")], (leg, t, own)
        assert all(e["leg"] == leg for e in changes), (leg, t)   # no other leg changed mode


def test_after_an_imu_fault_the_robot_is_back_in_vtfic_within_two_recovery_times_with_no_alarm_of_its_own():
    """An IMU NaN (an outage: the monitor's filters restart after it, `redundancy._restart`) and a 2° roll bias
    (judged wrong; the envelope is held meanwhile and its filter starts afresh), 0.3 s each on the upslope.
    Before, the outage's first sample read as a step of every rate (a 212-noise-level roll residual): the IMU
    was judged wrong against a stale integral and the robot ran IC's law to the end; and the bias's end fired
    the envelope on a stale rate, which held IC's law for 0.5 s more."""
    from vtfic.experiments.faults import PHASE_ONSET, detection, fault_case

    faults = [fault_case(kind, PHASE_ONSET["upslope"], roll_deg=2.0) if kind == "imu-bias"
              else fault_case(kind, PHASE_ONSET["upslope"]) for kind in ("imu-nan", "imu-bias")]
    nan_run, bias_run = run_many([_slope([f]) for f in faults])
    recovery = 2 * 0.2 + 0.01   # the IMU's own test, then the supervisor's recovery time [s]
    for run, fault in ((nan_run, faults[0]), (bias_run, faults[1])):
        d = detection(run, fault)
        assert d.degraded and d.recovery_s is not None and d.recovery_s <= recovery, (fault["kind"], d)
        assert run.metrics.monitor.envelope == 0, fault["kind"]
    assert nan_run.metrics.monitor.detections == 0   # the outage alone: nothing judged


@pytest.mark.parametrize("rate", [0.1, 0.2])
def test_lost_packets_are_bridged_not_read_as_a_fault(rate):
    """A lost packet leaves the monitor a period with no sample: its filters, the rates' difference quotient
    and the gyro's integral must span the time that passed.  Taken as one period, 20 % loss on the single
    slope read as a roll residual of 10-21 noise levels at the apex: the IMU judged wrong, or an alarm naming
    nobody, and every leg in IC's law for 0.4-0.7 s, with no sensor at fault."""
    loss = [{"kind": "packet-loss", "rate": rate, "start": 0.0, "end": 10.0}]
    (run,) = run_many([_slope(loss, **{"control.preset": "vtfic"})])
    assert run.metrics.monitor.detections == 0, run.metrics.monitor
    assert run.metrics.mode_changes == []
    assert max(run.metrics.monitor.peak_residuals.values()) < 1.0   # the CUSUM's drift is 1.5


@pytest.mark.slow
def test_on_mujoco_a_dead_sensor_is_bridged_from_its_first_period_and_costs_the_others_at_most_25_percent():
    """MuJoCo's 3 Hz residual filter takes the CUSUM 19-23 ms to name a dead RM; the heave equation's share
    stands in from the first period (`redundancy._stand_in`).  Before, RM's law read 0 N meanwhile, asked for
    6 kN and pressed the wheel to 1.27 kN, and the other legs paid 1.55x.  The fault-free run's one-period
    contact bounce (0.919 s, RM's contact force 0 N for 1 ms) is read again at once and changes no mode."""
    dead = [{"kind": "force-dropout", "leg": "RM", "start": ONSET, "end": 10.0}]
    base, run = run_many([exp._spec("mujoco", []), exp._spec("mujoco", dead)])
    assert base.metrics.mode_changes == []
    assert _first(run, exp.WRONG)[1] == "RM"
    ratio = max(run.metrics.dev_f[leg]["all"] / base.metrics.dev_f[leg]["all"] for leg in LEGS if leg != "RM")
    assert ratio <= 1.25, ratio
    t, rm = run.result.time, run.result.leg_names.index("RM")
    window = (t >= ONSET) & (t < ONSET + 0.1)
    assert run.result.signals["F_e"][window, rm].max() < 1.5 * 600.0


def test_on_mujoco_legs_driven_into_their_stroke_ends_brake_keep_their_wheels_down_and_raise_no_alarm():
    """force-step asks 100 N more of every leg than the robot weighs, so ic-adaptive's adaptation extends all
    six to their stroke ends.  With the guard's braking (`safety.stroke_braking` at g/2, an option: off by
    default, docs/faults.md) the wheels stay on the ground and the body monitor stays quiet.  Without it the
    legs stop within a period from 0.5 m/s, the robot leaves the ground for 80 ms and the stop's impulse
    reaches the heave residual at 2.3 noise levels: an alarm with no fault, every leg in IC's law for 0.4 s."""
    sc = scenario("force-step").replace({"plant.kind": "mujoco", "control.preset": "ic-adaptive", "speed": 1.0})
    braked, unbraked = run_many([sc.replace({"control.options": {"safety": {"stroke_braking": 4.9}}}), sc])
    for run in (braked, unbraked):
        assert run.metrics.summary.stroke_end_s is not None  # both reach their ends
    assert braked.metrics.monitor.detections == 0 and braked.metrics.mode_changes == []
    assert braked.metrics.summary.liftoff_s == 0.0
    assert unbraked.metrics.monitor.detections >= 1 and unbraked.metrics.summary.liftoff_s > 0.05


def test_without_the_monitor_the_dead_sensor_holds_its_leg_and_the_others_pay():
    """The guarantee the previous test checks, removed: the old rigid hold comes back."""
    dead = [{"kind": "force-dropout", "leg": "RM", "start": ONSET, "end": 10.0}]
    off = {"control.options.redundancy.enabled": False}
    base, faulty = run_many([_slope([], **off), _slope(dead, **off)])
    assert any(e["to"] == "hold" for e in faulty.metrics.mode_changes)
    ratio = max(faulty.metrics.dev_f[leg]["all"] / base.metrics.dev_f[leg]["all"] for leg in LEGS if leg != "RM")
    assert ratio > 1.25


def test_an_imu_judged_wrong_gives_the_controller_the_legs_attitude():
    bias = [{"kind": "imu-bias", "roll_deg": 2.0, "start": ONSET, "end": 10.0}]
    on, off = run_many([_slope(bias), _slope(bias, **{"control.options.redundancy.enabled": False})])
    assert _first(on, exp.IMU)[1] == "IMU"
    assert on.metrics.max_abs_roll_deg < 0.6 * off.metrics.max_abs_roll_deg


def test_two_legs_estimated_keep_going_and_a_third_stops_the_robot():
    def dead(*legs):
        return [{"kind": "force-dropout", "leg": leg, "start": ONSET + 0.1 * k, "end": 10.0}
                for k, leg in enumerate(legs)]
    two, three = run_many([_slope(dead("RM", "LF")), _slope(dead("RM", "LF", "LH"))])
    modes = two.result.signals["mode"]
    assert modes.max() == ESTIMATED and (modes[-1] == ESTIMATED).sum() == 2
    assert three.result.signals["mode"].max() == STOP


def _level(**fields) -> Measurement:
    """A level, resting six-leg robot's measurement at 600 N per leg, with ``fields`` changed."""
    base = dict(force=np.full(6, 600.0), foot_height=np.full(6, -0.9), foot_velocity=np.zeros(6), speed=1.0,
                time=0.0, body_height=0.9, pitch=0.0, roll=0.0, pitch_rate=0.0, roll_rate=0.0)
    return Measurement(**{**base, **fields})


def _roll_through(c, roll, dt):
    """Step ``c`` through the roll angles ``roll`` [rad] (gyro: their derivative); the first period of
    envelope mode (every leg IC), or None."""
    rate = np.gradient(roll, dt)
    fired = None
    for k in range(len(roll)):
        c.step(_level(time=(k + 1) * dt, roll=roll[k], roll_rate=rate[k]))
        if fired is None and (c.diagnostics["mode"] == IC).all():
            fired = k
    return fired


def test_the_attitude_envelope_fires_on_a_bound_or_a_fast_rate_and_clears_with_hysteresis():
    # the rate-only projection (acceleration_filter 0): the gyro's rate steps here are not physical
    p = preset("vtfic").replace(envelope={"acceleration_filter": 0.0})
    c = VTFICController(p, (6,), LEGS)
    T, env = p.period, p.envelope
    # no accelerometer: the body equations are off, the envelope (angles and rates only) is not
    state = {"k": 0, "roll": 0.0}

    def go(rate, periods):
        """Roll at ``rate`` [rad/s] for ``periods`` (angle and gyro consistent, so the IMU stays trusted)."""
        for _ in range(periods):
            state["k"] += 1
            state["roll"] += rate * T
            c.step(_level(time=state["k"] * T, roll=state["roll"], roll_rate=rate))
    c.reset(_level())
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


def test_the_envelope_acts_on_a_tilt_still_speeding_up_before_the_rate_alone_would():
    """A roll from rest at a constant 4 rad/s²: the rate-only projection fires at ≈ 89 ms (0.9°).  With the
    angular acceleration kept for 30 ms it would fire at ≈ 69 ms; the acceleration filter's lag leaves most of
    those 20 ms."""
    T = 1e-3
    t = np.arange(1, 401) * T
    roll = np.where(t > 0.15, 0.5 * 4.0 * (t - 0.15) ** 2, 0.0)   # after the filter's warm-up
    when = {}
    for tau in (0.0, 0.02):
        c = VTFICController(preset("vtfic").replace(envelope={"acceleration_filter": tau}), (6,), LEGS)
        c.reset(_level())
        when[tau] = _roll_through(c, roll, T)
    assert when[0.0] is not None and when[0.02] is not None
    assert abs(t[when[0.0]] - 0.15 - 0.089) < 0.005
    assert t[when[0.0]] - t[when[0.02]] > 0.015
    assert roll[when[0.02]] < 0.2 * preset("vtfic").envelope.bound


def test_the_envelope_does_not_fire_on_a_braking_tilt_that_turns_within_the_bound():
    """A 3° roll oscillation at 7 rad/s stays within the 5° bound.  Its rate alone projects it to 5.2°
    (3°·√(1 + (0.2·7)²)); the projection that knows the tilt is braking keeps it within the bound.  It starts
    from rest at −3° (the filters settle first), and swings from there."""
    T = 1e-3
    t = np.arange(1, 2201) * T
    amplitude = np.radians(3.0)
    roll = -amplitude * np.cos(7.0 * np.maximum(t - 0.2, 0.0))
    fired = {}
    for tau in (0.0, 0.02):
        c = VTFICController(preset("vtfic").replace(envelope={"acceleration_filter": tau}), (6,), LEGS)
        c.reset(_level(roll=-amplitude))
        fired[tau] = _roll_through(c, roll, T)
    assert fired[0.0] is not None
    assert fired[0.02] is None


def test_the_projection_reach_is_the_largest_angle_within_the_horizon():
    """_reach against a brute-force maximum over a fine grid of t in [0, h] of the projection that keeps the
    acceleration for h_acc, then the rate it reached: an end of a piece, or the turning point of a braking tilt
    (whose far end may be back inside the bound)."""
    rng = np.random.default_rng(3)
    for _ in range(500):
        angle, rate, acc = rng.normal(0, 0.05), rng.normal(0, 0.5), rng.normal(0, 10)
        h = rng.uniform(0, 0.4)
        h_acc = rng.uniform(0, h)
        t = np.linspace(0.0, h, 20001)
        ta = np.minimum(t, h_acc)
        path = angle + rate * t + 0.5 * acc * ta ** 2 + acc * ta * (t - ta)
        assert rd._reach(angle, rate, acc, h, h_acc) == pytest.approx(np.max(np.abs(path)), abs=1e-7)
    assert rd._reach(0.05, 0.5, -10.0, 0.2, 0.2) == pytest.approx(0.0625)   # turns at 50 ms; far end at 0.05
    assert rd._reach(0.0, 0.0, 10.0, 0.2, 0.05) == pytest.approx(0.5 * 10 * 0.05 ** 2 + 0.5 * 0.15)


def test_a_leg_handed_to_ic_starts_its_law_at_rest():
    """A leg whose law runs at the velocity limit when the envelope hands it to IC stops near where it was
    handed over: IC's law starts at rest, and the command brakes within the guard's and the attitude path's
    acceleration limits.  Inheriting the momentum, IC's law (B^d/K^d ≈ 6 s here) would carry it on for tenths
    of a metre."""
    # the attitude terms at zero gain: the command is the law's, plus the attitude path's return of what the
    # guard's braking ramp held back
    p = preset("vtfic").replace(impedance={"B_d": 50.0}, attitude={
        "kp_angle": 0.0, "ki_angle": 0.0, "kp_height": 0.0, "ki_height": 0.0, "moment_stiffness": 0.0,
        "moment_damping": 0.0})
    c = VTFICController(p, (6,), LEGS)
    T, limit = p.period, p.impedance.velocity_limit
    c.reset(_level())
    k = 0
    for _ in range(600):            # 300 N below target on every leg: the law runs the legs at the limit
        k += 1
        cmd = c.step(_level(time=k * T, force=np.full(6, 300.0)))
    assert (np.abs(cmd.velocity) > 0.95 * limit).all() and (c.diagnostics["mode"] == 0).all()
    start = cmd.position.copy()
    for i in range(100):            # tipped past the bound: every leg to IC
        k += 1
        cmd = c.step(_level(time=k * T, force=np.full(6, 300.0), roll=0.1))
        if i == 0:
            assert (c.diagnostics["mode"] == IC).all()
    assert (np.abs(cmd.position - start) < 0.02).all(), cmd.position - start


def test_an_airborne_legs_estimate_is_zero_not_round_off_and_gives_fdfe_no_slope():
    """The hole fault: RM's sensor reads nothing as its foot drops into a hole, so the monitor estimates RM's
    force from the body equations.  Airborne, that estimate is zero up to round-off of the robot's weight; read
    as ±1e-13 N it flapped the contact flag (q^f: F > 0), FDFE saw a 53° slope and RM's target went to
    −1700 N.  The estimate below the equation's round-off is zero, so the slope stays the course's."""
    from vtfic.experiments.faults import fault_case
    sc = scenario("single-slope").replace({"run.x_end": 0.8, "control.preset": "vtfic",
                                           "faults": [fault_case("hole", 0.6)]})
    run = run_scenario(sc)
    rm = LEGS.index("RM")
    estimated = run.result.signals["mode"][:, rm] == ESTIMATED
    assert estimated.sum() > 40   # the fault is in force: RM runs on its estimate for tens of periods
    assert np.abs(run.result.signals["theta"][:, rm]).max() < 0.2   # the course rises 0.1 m over 0.725 m: 0.137 rad
    assert run.result.signals["F_df"][:, rm].min() > 0.0


def test_two_candidates_that_both_fit_the_residual_are_a_tie_whatever_the_round_off():
    """With RM in U, the accelerometer's and LM's signatures are parallel once RM's is projected out, so a
    residual along them fits both to round-off.  Round-off then chose between them (the accelerometer on one
    backend, nobody on the other); the isolation now names neither, for any perturbation at round-off."""
    p = preset("vtfic").replace(redundancy=REDUNDANCY["hexapod"])
    rp = rd.pack(p, 6)
    s = rd.init_state(1, 6)
    rm, n = LEGS.index("RM"), len(LEGS)
    lost = np.zeros(n, dtype=np.bool_)
    lost[rm] = True
    sh, sp, sr = rp[rd.RP.NOISE_HEAVE], rp[rd.RP.NOISE_PITCH], rp[rd.RP.NOISE_ROLL]
    G = np.zeros((3, 2))
    G[:, 0] = 1.0 / sh, rp[rd.RP.LEG_X + rm] / sp, rp[rd.RP.LEG_Y + rm] / sr
    accel = np.array([1.0 / sh, 0.0, 0.0])
    along = np.empty(3)
    rd._project(G, 1, accel, along)
    rng = np.random.default_rng(3)
    named = {int(rd._isolate(rp, s, 0, lost, G, 1, 40.0 * along * (1.0 + 1e-15 * rng.standard_normal(3)), n))
             for _ in range(200)}
    assert named == {rd.NOBODY}


def _monitor_trace(seed: int):
    """The monitor stepped through a bias on LH from period 200: every period's (estimable, est, body), and the
    final state (a module-level function, so that an uncompiled child process can run it)."""
    p = preset("vtfic").replace(redundancy=REDUNDANCY["hexapod"])
    rp = rd.pack(p, 6)
    rng = np.random.default_rng(seed)
    s = rd.init_state(1, 6)
    trace = []
    for k in range(400):
        force = 600.0 + rng.normal(0.0, 2.0, 6)
        if k > 200:
            force[2] += 150.0
        rel = -0.9 + rng.normal(0.0, 1e-3, 6)
        vel = rng.normal(0.0, 1e-3, 6)
        true_sum = force.sum() - (150.0 if k > 200 else 0.0)
        body = np.array([0.9, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, true_sum / rp[rd.RP.MASS]])
        est = np.empty(6)
        trace.append((bool(rd.monitor(rp, s, 0, force, rel, vel, body, True, np.zeros(6, dtype=np.bool_), est)),
                      est, body))
    return trace, tuple(np.asarray(a) for a in s)


def test_the_monitor_kernel_compiled_equals_it_run_uncompiled():
    """The compiled kernel here and the same source run as plain Python (NUMBA_DISABLE_JIT=1, in a child
    process: callees included) through a bias, an alarm and isolation."""
    from vtfic import kernels
    (fast, fast_state), (slow, slow_state) = _monitor_trace(5), kernels.uncompiled(_monitor_trace, 5)
    for (ok_a, est_a, body_a), (ok_b, est_b, body_b) in zip(fast, slow):
        assert ok_a == ok_b
        np.testing.assert_allclose(est_a, est_b, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(body_a, body_b, rtol=1e-12, atol=1e-12)
    for a, b in zip(fast_state, slow_state):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
    final = rd.MonitorState(*fast_state)
    assert final.wrong[0, 2] and final.counts[0, 2] == 1     # LH named


@pytest.mark.slow
def test_the_stored_noise_levels_are_what_the_calibration_measures():
    measured = exp.calibrate("hexapod").to_json()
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
        assert run.metrics.monitor.detections == 0, size
    else:
        assert named == LEGS[leg], (size, run.result.counters["mode_changes"][:3])


def _named(run):
    return exp._found(run, 0.2, exp.WRONG)[1]


@pytest.mark.slow
def test_no_false_detection_in_the_fault_free_sweep_of_the_reduced_plant():
    """Every built-in six-leg scenario and ISO 8608 A–E × 5 seeds at 0.5–2 m/s, with vtfic and ic: no alarm
    anywhere, no envelope activation on the paper's scenarios, nothing past 8°."""
    res = exp.false_detections("hexapod", ("vtfic", "ic"))
    assert res.runs == 2 * 4 * (6 + 25)
    assert res.detections == 0, res.runs_with_detections[:10]
    assert res.acted == 0
    paper = ("single-slope", "multi-slope", "muddy-road")
    assert not [k for k in res.runs_with_envelope if k.split()[0] in paper]
    assert res.peak_attitude_deg <= 8.0


def test_an_imu_judged_wrong_leaves_every_leg_its_law_on_the_legs_attitude():
    """`redundancy.imu_fault_law`: a 2° roll bias for 0.3 s on the upslope.  With 'vtfic' every leg goes to
    `estimated` for the IMU and keeps VTFIC's law on the attitude from the legs, which costs RM less than
    half of what IC's law for every leg costs it ('ic', the default), and no leg runs IC."""
    from vtfic.experiments.faults import PHASE_ONSET, fault_case

    bias = [fault_case("imu-bias", PHASE_ONSET["upslope"], roll_deg=2.0)]
    keep, ic = run_many([_slope(bias, **{"control.options.redundancy.imu_fault_law": "vtfic"}), _slope(bias)])
    imu = REASONS[WHY_IMU]
    assert {(e["to"], e["reason"]) for e in keep.metrics.mode_changes if e["reason"] == imu} == {("estimated", imu)}
    assert IC not in keep.result.signals["mode"]
    assert {e["to"] for e in ic.metrics.mode_changes if e["reason"] == imu} == {"ic"}
    assert keep.metrics.dev_f["RM"]["all"] < 0.5 * ic.metrics.dev_f["RM"]["all"]
