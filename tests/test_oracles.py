"""Independent oracles for the simulation: python-control simulates the sampled IC loop."""

import numpy as np
import pytest

from vtfic.analysis.stability import LOOP_STATES, force_loop, ic_loop, loop_radius
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import scenario

control = pytest.importorskip("control", reason="python-control is not installed (pip install 'vtfic[test]')")


@pytest.mark.parametrize("discretisation", ["euler", "zoh"])
def test_the_force_step_equals_python_controls_forced_response(discretisation):
    """force-step (single leg, flat, P2, ideal actuator, IC, +100 N at 0.5 s) is a linear loop: our run's
    contact force equals the state-space simulation of the loop by python-control."""
    sc = scenario("force-step").replace({"control.options.impedance.discretisation": discretisation})
    run = run_scenario(sc)
    cp = run.resolved.params
    T, k_e, b_e = cp.period, run.resolved.k_e, run.resolved.b_e
    A, B, C, D = ic_loop(cp.impedance, k_e, b_e, T, discretisation)
    t = run.result.time
    f_d = np.array([run.resolved.target(tk) for tk in t])
    h = np.zeros_like(t)
    z0 = -cp.target_force / k_e                     # settled: F^e = F^d on ground at h = 0
    x0 = np.array([z0, 0.0, 0.0, z0, 0.0])
    sys = control.ss(A, B, C, D, dt=T)
    response = control.forced_response(sys, T=t, U=np.vstack([f_d, h]), X0=x0)
    force = run.result.leg("F_e", "RM")
    assert np.ptp(force) > 50                        # the step moved the force: a response, not a constant
    np.testing.assert_allclose(force, np.ravel(response.outputs), rtol=1e-9, atol=1e-7)


LOOPS = {   # controllers whose loop through the measured force is linear in contact (fcac linear, not cubic)
    "dob, FCAC linear": ("dob", {"fcac": {"form": "linear", "K": 0.2}}),
    "ic-adaptive": ("ic-adaptive", {}),
    "dob + adaptive, tuned impedance": ("recommended", {"fcac": {"enabled": False}, "adaptive": {"enabled": True}}),
}


@pytest.mark.parametrize("case", list(LOOPS))
def test_the_whole_loop_of_a_baseline_equals_python_controls_forced_response(case):
    """force_loop carries the dob observer and Q filter, FCAC and the adaptive Φ_F: the force step of the
    single leg equals python-control's simulation of it, so the spectral radius the tune prunes on is the
    loop that runs."""
    name, options = LOOPS[case]
    sc = scenario("force-step").replace({"control.preset": name, **{f"control.options.{k}.{kk}": vv
                                                                     for k, v in options.items()
                                                                     for kk, vv in v.items()}})
    run = run_scenario(sc)
    cp = run.resolved.params
    T, k_e, b_e = cp.period, run.resolved.k_e, run.resolved.b_e
    A, B, C, D = force_loop(cp, k_e, b_e)
    t = run.result.time
    f_d = np.array([run.resolved.target(tk) for tk in t])
    z0, deflection = -cp.target_force / k_e, cp.target_force / cp.fdfe.contact.k_e
    settled = {"X_c": z0, "X_a": z0, "deflection": deflection, "F_prev": cp.target_force, "dob_y": z0 + deflection}
    names = [s for s in LOOP_STATES if s in LOOP_STATES[:5] or (cp.fdfe.enabled and s in LOOP_STATES[5:10])
             or (cp.adaptive.enabled and s == "phi_force")]
    assert len(names) == A.shape[0]
    response = control.forced_response(control.ss(A, B, C, D, dt=T), T=t, U=np.vstack([f_d, np.zeros_like(t)]),
                                       X0=np.array([settled.get(s, 0.0) for s in names]))
    force = run.result.leg("F_e", "RM")
    assert np.ptp(force) > 50
    np.testing.assert_allclose(force, np.ravel(response.outputs), rtol=1e-9, atol=1e-7)


def test_the_spectral_radius_predicts_which_q_filter_oscillates_on_flat_ground():
    """ω_q = 1300 rad/s at M^d = 0.35 kg·s: the reduced robot's loop (50 Hz actuator) has a radius above 1
    and the flat run trips the output guard; at 1000 rad/s it is below 1 and the run stays quiet."""
    for omega, unstable in ((1000.0, False), (1300.0, True)):
        sc = scenario("flat").replace({"plant.kind": "hexapod", "control.preset": "recommended",
                                       "control.options.fdfe.dob.omega": omega})
        run = run_scenario(sc)
        cp = run.resolved.params
        assert (loop_radius(cp, run.resolved.k_e, run.resolved.b_e, 0.0, 50.0) > 1.0) is unstable, omega
        assert (run.metrics.guard_trips > 0) is unstable, omega
