"""Independent oracles for the simulation: python-control simulates the sampled IC loop."""

import numpy as np
import pytest

from vtfic.analysis.stability import ic_loop
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import scenario

control = pytest.importorskip("control", reason="python-control is not installed (pip install 'vtfic[test]')")


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("discretisation", ["euler", "zoh"])
def test_the_force_step_equals_python_controls_forced_response(backend, discretisation):
    """force-step (single leg, flat, P2, ideal actuator, IC, +100 N at 0.5 s) is a linear loop: our run's
    contact force equals the state-space simulation of the loop by python-control."""
    sc = scenario("force-step").replace({"control.options.impedance.discretisation": discretisation})
    run = run_scenario(sc, backend=backend)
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
