"""Single-leg plant, terrain, runner and metrics against analytic results."""

import numpy as np
import pytest
import scipy.linalg

from vtfic.analysis.metrics import dev, step_response
from vtfic.control import Command, VTFICController, preset
from vtfic.plants.base import substeps
from vtfic.plants.single_leg import SingleLegPlant
from vtfic.sim.api import run_scenario
from vtfic.sim.runner import simulate
from vtfic.sim.scenario import load_scenario
from vtfic.terrain import Flat, paper_single_slope, trapezoid
from vtfic.validation import ConfigError


def test_period_must_be_whole_multiple_of_step():
    assert substeps(1e-3, 2.5e-4) == 4
    with pytest.raises(ConfigError, match="whole multiple"):
        substeps(1e-3, 3e-4)


def test_paper_single_slope_geometry():
    p = paper_single_slope()
    x = np.linspace(0, 2.5, 250001)
    h = p.height(x)
    assert h.max() == pytest.approx(0.1, abs=1e-9)
    touched = x[h > 1e-12]
    assert touched[0] == pytest.approx(0.57, abs=2e-5) and touched[-1] == pytest.approx(1.42, abs=2e-5)
    np.testing.assert_allclose(np.gradient(h, x)[1:-1], p.slope(x)[1:-1], atol=2e-4)
    # curvature is the derivative of the slope away from the fillet joints, where it jumps
    k_num = np.gradient(p.slope(x), x)
    joints = np.array([b for pair in p.tangents for b in pair])
    far = np.min(np.abs(x[:, None] - joints[None, :]), axis=1) > 1e-3
    np.testing.assert_allclose(k_num[far], p.curvature(x)[far], atol=1e-2)
    names = [ph.name for ph in p.phases(0.0, 2.42)]
    assert names == ["flat1", "upslope", "downslope", "flat2"]


def test_trapezoid_has_a_top_phase():
    t = trapezoid(0.4, 0.44, 0.2, 0.44, 0.12, 0.05)
    assert t.height(np.array([0.94]))[0] == pytest.approx(0.12)
    assert [ph.name for ph in t.phases(0, 3)] == ["flat1", "upslope", "top", "downslope", "flat2"]


def test_contact_is_unilateral():
    plant = SingleLegPlant(Flat(), 0.0, contact_model="P1")
    plant.reset()
    for _ in range(200):  # pull the foot up at 1 m/s: force must drop to 0 and never go negative
        m = plant.step(Command(np.array([1.0]), np.array([0.0]), np.array([0.0])), 1e-3)
        assert m.force[0] >= 0.0
    assert m.force[0] == 0.0 and m.foot_height[0] > 0


def _force_step_loop(T=1e-3, steps=2000, delta=100.0, t_step=0.5):
    """Analytic discrete loop of IC on flat P2 ground with the ideal actuator (velocity ramp)."""
    imp = preset("ic").impedance
    M, B, K = imp.M_d, imp.B_d, imp.K_d
    b, k = 4000.0, 5000.0
    xf, v, a = 0.0, 0.0, 0.0       # deviations from the 600 N equilibrium
    out = []
    for i in range(steps):
        t = i * T
        F = 600.0 - k * xf - b * v
        out.append(F)
        u = F - (600.0 + (delta if t >= t_step - 1e-12 else 0.0))
        a_new = a + T * (u - B * a - K * v) / M
        v_new = v + T * a_new
        xf += T * (v + v_new) / 2
        v, a = v_new, a_new
    return np.array(out)


def test_force_step_matches_analytic_discrete_and_continuous_response():
    sc = load_scenario("force-step", ["run.duration=1.999"])
    run = run_scenario(sc)
    f = run.result.leg("F_e", "RM")
    ref = _force_step_loop(steps=f.size)
    np.testing.assert_allclose(f, ref, rtol=1e-9, atol=1e-7)
    # continuous-time loop (poles −241.8, −6.70, −1.54 1/s for P2): the sampled loop differs by O(T)
    imp = preset("ic").impedance
    A = np.array([[0, 1, 0], [0, 0, 1], [0, -imp.K_d / imp.M_d, -imp.B_d / imp.M_d]], float)
    c = np.array([-5000.0, -4000.0, 0.0])
    Acl = A + np.outer([0, 0, 1 / imp.M_d], c)
    bu = np.array([0, 0, -100.0 / imp.M_d])     # the +100 N target step enters as u = … − ΔF^d
    t = run.result.time
    after = t >= 0.5
    x_ss = -np.linalg.solve(Acl, bu)
    cont = np.array([600.0 + c @ (x_ss - scipy.linalg.expm(Acl * (tt - 0.5)) @ x_ss) for tt in t[after]])
    assert np.max(np.abs(f[after] - cont)) < 0.01 * 100.0 + 2.0
    assert f[-1] == pytest.approx(700.0, abs=15.0)     # converging to the new target (creep mode 1.5 1/s)


def test_ic_converges_to_target_in_permanent_contact():
    run = run_scenario(load_scenario("force-step", ["run.duration=10"]))
    assert run.result.leg("F_e", "RM")[-1] == pytest.approx(700.0, abs=0.5)
    assert run.metrics.settling_s is not None and run.metrics.overshoot_pct > 0


def test_fcac_step_overshoot_from_the_creep_mode():
    """Reconstruction §4: ≈ 9 % overshoot for every order, settling far faster than the paper's seconds."""
    run = run_scenario(load_scenario("fcac-step", ["run.duration=3"]))
    assert 5.0 < run.metrics.overshoot_pct < 15.0
    assert run.metrics.settling_s < 1.0


def test_servo_actuator_respects_stroke_and_velocity():
    plant = SingleLegPlant(Flat(), 0.0, actuator="servo", stroke=(0.4, 0.9), velocity_limit=0.5)
    plant.reset()
    for k in range(500):
        m = plant.step(Command(np.array([0.0]), np.array([-10.0]), np.array([0.0])), 1e-3)
        assert abs(m.foot_velocity[0]) <= 0.5 + 1e-12
        assert 0.8 - 0.9 - 1e-12 <= m.foot_height[0] <= 0.8 - 0.4 + 1e-12
    assert plant.stroke_hits > 0


def test_runs_are_deterministic_and_single_slope_metrics_complete():
    a = run_scenario(load_scenario("single-slope", ["run.x_end=1.6", "plant.kind=leg"]))
    b = run_scenario(load_scenario("single-slope", ["run.x_end=1.6", "plant.kind=leg"]))
    for name in a.result.signals:
        np.testing.assert_array_equal(a.result.signals[name], b.result.signals[name])
    m = a.metrics
    assert set(m.dev_f["RM"]) == {"flat1", "upslope", "downslope", "flat2", "all"}
    assert m.non_finite_commands == 0 and m.max_abs_cmd_velocity <= 1.0


def test_paper_literal_fails_and_repairs_beat_ic_on_the_slope():
    """Claims C1/C2 in the single-leg model: the literal FDFE is worse than IC; the repairs are better.  The
    laws themselves, without the safety layer's target check (which hands a runaway leg to IC's law)."""
    devs = {}
    for name in ("ic", "vtfic-paper", "vtfic", "vtfic-ff"):
        sc = load_scenario("single-slope", ["plant.kind=leg", "plant.contact_model=P2"],
                           control={"preset": name, "options": {"safety": {"target_limit": None}}})
        devs[name] = run_scenario(sc).metrics.dev_f["RM"]
    for ph in ("upslope", "downslope"):
        assert devs["vtfic-paper"][ph] > devs["ic"][ph]
        assert devs["vtfic"][ph] < 0.5 * devs["ic"][ph]
        assert devs["vtfic-ff"][ph] < 0.5 * devs["ic"][ph]


def test_metric_helpers_by_hand():
    assert dev(np.array([598.0, 602.0]), 600.0) == pytest.approx(2.0)
    t = np.arange(0, 1.0, 0.1)
    f = np.array([0, 300, 500, 670, 620, 590, 600, 600, 600, 600], float)  # 670: outside ±60 N
    settling, over = step_response(t, f, 0.0, 0.0, 600.0)
    assert settling == pytest.approx(0.4) and over == pytest.approx(70 / 6)
    assert step_response(t, f * 0, 0.0, 0.0, 600.0)[0] is None


def test_simulate_rejects_incompatible_period():
    plant = SingleLegPlant(Flat(), 1.0, dt=3e-4)
    with pytest.raises(ConfigError):
        simulate(plant, VTFICController(preset("ic"), (1,)), 0.1)


def test_the_wheel_centre_path_follows_the_flanks_and_circles_a_sharp_apex():
    """A ridge with a sharp apex (radius 1 mm): on the flanks the centre's path has the profile's slope; over
    the apex it is the wheel's arc, c = h_apex + √(r² − (x − x_apex)²) − r, so its slope there is
    −(x − x_apex)/√(r² − (x − x_apex)²), where the profile's is a step."""
    from vtfic.terrain.field import Feature, TrackTerrain, WheelCentrePath
    from vtfic.terrain.profiles import ridge
    r, rise, half = 0.2, 0.2, 1.0
    terrain = TrackTerrain(features=(Feature(ridge(1.0, 2 * half, rise, 0.001, 0.001), 0.0, 1.0),))
    path = WheelCentrePath(terrain, np.zeros(6), r, (0.0, 4.0), dx=1e-3)
    flank = np.full(6, 1.4)
    np.testing.assert_allclose(path.slope(flank), terrain.slope(flank, 0.0), rtol=1e-6)
    apex = 1.0 + half
    phi = np.arctan(rise / half)
    for off in (-0.5, 0.0, 0.5):   # within the arc: |x − x_apex| < r·sin φ
        x = apex + off * r * np.sin(phi)
        expected = -(x - apex) / np.sqrt(r ** 2 - (x - apex) ** 2)
        np.testing.assert_allclose(path.slope(np.full(6, x)), expected, atol=2e-3)
    with pytest.raises(ValueError, match=r"wheel radius = 0.*> 0 \[m\]"):
        WheelCentrePath(terrain, np.zeros(6), 0.0, (0.0, 1.0))
