"""The baselines beyond the paper and the recommended controller: ic-adaptive's law, recommended's loop
and its figures against the paper's Table 2 on the reduced robot."""

import numpy as np
import pytest

from conftest import measurement
from vtfic import reference as paper
from vtfic.analysis.stability import loop_radius, preset_loops
from vtfic.control import VTFICController, preset
from vtfic.interfaces import Measurement
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import scenario
from vtfic.validation import ConfigError


def test_the_adaptive_offset_integrates_the_error_in_contact_holds_in_flight_and_is_bounded():
    """Φ_F⁺ = Φ_F + η·(F^e − F^d) through the step, on three legs reading F^d + 100 N, F^d − 100 N and 0 N (in
    flight): the first two integrate to the limit, the airborne one holds."""
    params = preset("ic-adaptive", adaptive={"eta": 0.1, "limit": 50.0})
    c = VTFICController(params, (3,))
    c.reset(measurement([600.0] * 3, [-0.12] * 3))
    force = [700.0, 500.0, 0.0]
    c.step(measurement(force, [-0.12] * 3, t=1e-3))
    np.testing.assert_allclose(c.state.adapt[0], [10.0, -10.0, 0.0])
    for k in range(20):
        c.step(measurement(force, [-0.12] * 3, t=1e-3 * (k + 2)))
    np.testing.assert_allclose(c.state.adapt[0], [50.0, -50.0, 0.0])     # saturated at the limit; the airborne leg held


def test_the_adaptive_offset_removes_a_steady_force_error_that_ic_keeps():
    """The ground rising steadily under the foot (Kelvin–Voigt contact, the ideal actuator of the single
    leg): IC's velocity-level law is left with a steady error K^d·v, the adaptive offset integrates it out."""
    k, b, rate, T = 5000.0, 4000.0, 0.2, 1e-3
    errors = {}
    for name in ("ic", "ic-adaptive"):
        c = VTFICController(preset(name), (1,))
        z, v, ground = 0.0, 0.0, 600.0 / k
        force = k * (ground - z)
        c.reset(Measurement(force=np.array([force]), foot_height=np.array([z]), foot_velocity=np.zeros(1),
                            speed=1.0, time=0.0))
        for i in range(1, 6000):
            cmd = c.step(Measurement(force=np.array([force]), foot_height=np.array([z]), foot_velocity=np.array([v]),
                                     speed=1.0, time=i * T))
            v_new = float(cmd.velocity[0])
            z += 0.5 * T * (v + v_new)
            v = v_new
            ground += rate * T
            force = k * (ground - z) + b * (rate - v)
        errors[name] = force - 600.0
    assert errors["ic"] == pytest.approx(8.0 * rate, rel=0.05)   # K^d·v: the law needs F^e − F^d to move
    assert abs(errors["ic-adaptive"]) < 0.02 * abs(errors["ic"])


def test_adaptive_parameters_are_checked_with_their_unit():
    with pytest.raises(ConfigError, match=r"adaptive\.eta.*1\.5"):
        preset("ic-adaptive", adaptive={"eta": 1.5})


def test_recommended_has_a_stable_sampled_loop_on_every_ground_with_the_robots_actuator():
    """With the six-leg robot's 50 Hz actuator, at k^e, b^e × 0.5, 1, 2, FCAC frozen at 0 N and at its 500 N
    saturation.  (With the ideal actuator of the single leg, the stiff ground at the saturated FCAC gain is
    not: docs/controller.md.)"""
    rows = [r for r in preset_loops(preset("recommended")) if r["actuator"].startswith("50 Hz")]
    assert len(rows) == 6 and all(r["rho"] < 1.0 for r in rows)
    # and the check can fail: the same chain with a Q filter at 1300 rad/s is unstable
    assert loop_radius(preset("recommended", fdfe={"dob": {"omega": 1300.0}}), 5000.0, 4000.0, 0.0, 50.0) > 1.0


def test_recommended_beats_the_papers_table2_at_1_mps_on_the_reduced_robot():
    """RM's dev_f in every phase below the paper's printed VTFIC, without lift-off or guard trips."""
    run = run_scenario(scenario("single-slope").replace({"plant.kind": "hexapod", "control.preset": "recommended"}))
    m = run.metrics
    for phase, printed in zip(paper.PHASES, paper.TABLE2[1.0]["vtfic"]):
        assert m.dev_f["RM"][phase] < printed, phase
    assert m.summary.liftoff_s == 0.0 and m.guard_trips == 0 and m.summary.mode_changes == 0


def test_the_heave_skyhook_takes_its_damping_force_off_every_target():
    """A body rising at a steady 0.1 m/s on level ground: after the rate filter settles every leg's target
    is F^d − D_z·ż/6, the weight shared equally (no moment: level body)."""
    params = preset("ic", attitude={"heave_damping": 3000.0, "kp_height": 0.0, "ki_height": 0.0,
                                    "moment_force_limit": 1000.0})
    c = VTFICController(params, (6,))

    def m(k):
        return Measurement(force=np.full(6, 600.0), foot_height=np.full(6, -0.8), foot_velocity=np.zeros(6),
                           speed=0.0, time=k * 1e-3, body_height=0.9 + 0.1 * k * 1e-3, pitch=0.0, roll=0.0,
                           pitch_rate=0.0, roll_rate=0.0)
    c.reset(m(0))
    for k in range(1, 200):
        c.step(m(k))
    np.testing.assert_allclose(c.diagnostics["F_di"], 600.0 - 3000.0 * 0.1 / 6, rtol=1e-6)


def test_skyhook_lowers_the_bodys_motion_against_ic_on_the_single_slope():
    runs = {name: run_scenario(scenario("single-slope").replace({"plant.kind": "hexapod", "control.preset": name}))
            for name in ("ic", "skyhook")}
    ic, sky = runs["ic"].metrics, runs["skyhook"].metrics
    assert sky.dev_roll_deg["all"] < 0.9 * ic.dev_roll_deg["all"]
    assert sky.summary.peak_attitude_deg < ic.summary.peak_attitude_deg


def test_the_linear_loop_refuses_what_is_not_linear():
    from vtfic.analysis.stability import force_loop, is_linear
    assert is_linear(preset("dob")) and is_linear(preset("ic-adaptive")) and not is_linear(preset("vtfic"))
    for params in (preset("vtfic"), preset("dob", fdfe={"trigger": {"enabled": True}})):
        with pytest.raises(ValueError, match="the linear loop covers"):
            force_loop(params, 5000.0, 4000.0)
