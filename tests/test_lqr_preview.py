"""The lqr-preview baseline: the body LQR against python-control's dlqr (per mode and as the six-input
full-body problem), and the wheelbase preview's hand-over, delay and fallback, compiled and uncompiled."""

import numpy as np
import pytest

from vtfic.control import VTFICController, preset
from vtfic.control import compiled as core
from vtfic.control import lqr
from vtfic.control.params import BodyLQRParams
from vtfic.control.preview import legs_ahead
from vtfic.interfaces import LEGS, Measurement, leg_positions
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import scenario
from vtfic.validation import ConfigError

control = pytest.importorskip("control")
T = 1e-3


@pytest.mark.parametrize("com_height", [0.0, 0.9])
def test_each_modal_gain_is_python_controls_dlqr(com_height):
    p = BodyLQRParams(enabled=True, com_height=com_height)
    gains = lqr.lqr_gains(p, T)
    for mode, (A, B) in enumerate(lqr.mode_models(p, T)):
        Q, R = lqr.mode_weights(p, mode)
        K, _, poles = control.dlqr(A, B, Q, R)
        np.testing.assert_allclose(gains[mode], -np.asarray(K)[0], rtol=1e-8)
        assert np.max(np.abs(poles)) < 1
    assert lqr.closed_loop_radius(p, T) < 1


def test_the_modal_gains_allocated_over_the_legs_are_the_six_input_full_body_lqr():
    """The full-body model (state [z, β, α, ż, β̇, α̇, ∫z, ∫β, ∫α], the six leg force shifts as inputs,
    R = r·I) solved by dlqr gives the shifts the controller makes from the three modal gains: the
    weights r/n, r/Σx², r/Σy² on the modal wrench are the same cost."""
    x, y = leg_positions()
    n, r = 6, 1e-4
    sx2, sy2 = float(x @ x), float(y @ y)
    assert sx2 == pytest.approx(sy2)   # one max_moment serves both angles on this hexagon
    p = BodyLQRParams(enabled=True, max_force=np.sqrt(n / r), max_moment=np.sqrt(sx2 / r))
    models = lqr.mode_models(p, T)
    A = np.zeros((9, 9))
    B6 = np.zeros((9, 6))
    Q = np.zeros((9, 9))
    alloc = [-np.ones(n), -x, -y]   # how each leg's shift enters each mode's −u: Σ ΔF, Σ x·ΔF, Σ y·ΔF
    for m, (Am, Bm) in enumerate(models):
        idx = [m, 3 + m, 6 + m]
        A[np.ix_(idx, idx)] = Am
        B6[idx] = Bm @ alloc[m][None, :]
        Q[np.ix_(idx, idx)] = lqr.mode_weights(p, m)[0]
    K6, _, _ = control.dlqr(A, B6, Q, r * np.eye(6))
    state = np.random.default_rng(1).normal(size=9)
    shifts_lqr = -np.asarray(K6) @ state
    G = lqr.lqr_gains(p, T)
    u = [G[m] @ state[[m, 3 + m, 6 + m]] for m in range(3)]
    shifts_controller = -u[0] / n - u[1] * x / sx2 - u[2] * y / sy2
    np.testing.assert_allclose(shifts_controller, shifts_lqr, rtol=1e-7, atol=1e-9 * np.abs(shifts_lqr).max())


def test_the_tracks_pair_the_front_and_hind_legs():
    ahead, dx = legs_ahead(1.2, 6)
    assert {LEGS[j]: LEGS[k] for j, k in enumerate(ahead) if k >= 0} == {"LH": "LF", "RH": "RF"}
    np.testing.assert_allclose(dx[ahead >= 0], 1.2)
    assert (legs_ahead(1.2, 1)[0] == -1).all()


def _drive(preview: bool, speed: float = 2.0, airborne: range = range(0), smoothing: float | None = None):
    """F^dis of every leg over 900 periods, and RF's terrain estimate: RF's
    foot follows a 3 Hz terrain wave and RH's its own 5 Hz one (the force constant but for a small ripple,
    so no reading looks stuck); RF is off the ground during ``airborne``."""
    fdfe = {"preview": {"enabled": preview, **({"smoothing": smoothing} if smoothing else {})}}
    c = VTFICController(preset("lqr-preview", fdfe=fdfe), (6,))
    zero = np.zeros(6)
    c.reset(Measurement(force=np.full(6, 650.0), foot_height=zero, foot_velocity=zero, speed=speed, time=0.0))
    out, terrain = [], []
    for i in range(1, 900):
        t = i * T
        height, vel = zero.copy(), zero.copy()
        height[5], vel[5] = 0.02 * np.sin(6 * np.pi * t), 0.02 * 6 * np.pi * np.cos(6 * np.pi * t)
        height[3], vel[3] = 0.01 * np.sin(10 * np.pi * t), 0.01 * 10 * np.pi * np.cos(10 * np.pi * t)
        force = 650.0 + 0.1 * np.sin(np.arange(6) + i)
        if i in airborne:
            force[5], height[5], vel[5] = 0.0, 0.0, 0.0
        c.step(Measurement(force=force, foot_height=height, foot_velocity=vel, speed=speed, time=t))
        out.append(c.diagnostics["F_dis"].copy())
        terrain.append(c.state.terrain_est[0, 5])
    return np.array(out), np.array(terrain)


def _delay() -> int:
    """Periods between RF and RH at 2 m/s, less the lead: (1.2 m / 2 m/s − lead) / 1 ms, rounded."""
    d = int(np.floor((0.6 - preset("lqr-preview").fdfe.preview.lead) / T + 0.5))
    assert 500 < d < 600
    return d


@pytest.mark.parametrize("smoothing", [None, 0.005])
def test_the_hind_leg_takes_the_front_legs_terrain_delayed_by_wheelbase_over_speed(smoothing):
    """RH's F^dis at step t is K^d·v̂ + B^d·â of a quadratic fitted (numpy.polyfit, the oracle) to RF's
    terrain estimate over the window centred d = (Δx/v0 − lead)/T periods back."""
    cp = preset("lqr-preview", fdfe={"preview": {"smoothing": smoothing or 0.02}})
    d, w = _delay(), int(round(cp.fdfe.preview.smoothing / T))
    dis, terrain = _drive(True, smoothing=smoothing)
    f, _ = core.pack(cp, 6)
    own, _ = _drive(False, smoothing=smoothing)
    rf, rh = LEGS.index("RF"), LEGS.index("RH")
    expected = []
    for row in range(d + w, len(dis)):   # row r is step r + 1; its window's centre is row r − d
        window = terrain[row - d - w:row - d + w + 1]
        c2, c1, _ = np.polyfit(np.arange(-w, w + 1) * T, window, 2)
        expected.append(core._dob_force(f, c1, 2 * c2))
    np.testing.assert_allclose(dis[d + w:, rh], expected, rtol=1e-6, atol=1e-6)
    assert np.abs(dis[d + w:, rh]).max() > 10.0
    np.testing.assert_allclose(dis[:d - w, rh], own[:d - w, rh], atol=1e-12)   # nothing seen yet: its own
    assert np.abs(dis[d + w:, rh] - own[d + w:, rh]).max() > 10.0           # its own wave is not what it uses
    np.testing.assert_allclose(dis[:, rf], own[:, rf], atol=1e-12)          # the leg ahead is not changed


PREVIEW_CASES = ({}, {"airborne": range(100, 180)}, {"speed": 0.1})


def _drives() -> list:
    return [_drive(True, **kw)[0] for kw in PREVIEW_CASES]


def test_the_preview_compiled_equals_it_run_uncompiled():
    """The step's preview code compiled here and the same source as plain Python (an uncompiled child)."""
    from vtfic import kernels
    for fast, slow in zip(_drives(), kernels.uncompiled(_drives)):
        np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9)


def test_the_hind_leg_falls_back_to_its_own_estimate_where_the_leg_ahead_was_off_the_ground():
    airborne = range(100, 180)
    (dis, _), (own, _) = _drive(True, airborne=airborne), _drive(False, airborne=airborne)
    rh, d = LEGS.index("RH"), _delay()
    w = int(round(preset("lqr-preview").fdfe.preview.smoothing / T))
    gap = np.array([i - 1 for i in airborne]) + d   # rows whose window's centre is a step of RF's flight
    np.testing.assert_allclose(dis[gap, rh], own[gap, rh], atol=1e-12)
    assert np.abs(own[gap, rh]).max() > 10.0   # its own wave: what it takes over the gap is visible
    later = np.arange(gap[-1] + w + 60, len(dis))
    assert np.abs(dis[later, rh] - own[later, rh]).max() > 10.0   # RF back on the ground: the preview again


def test_below_the_minimum_speed_every_leg_keeps_its_own_estimate():
    slow, _ = _drive(True, speed=0.1)
    np.testing.assert_allclose(slow, _drive(False, speed=0.1)[0], atol=1e-12)


def test_preview_needs_a_terrain_only_feed_forward():
    with pytest.raises(ConfigError, match=r"preview.*force_form.*'dob'.*'relative-impact'"):
        preset("vtfic", fdfe={"preview": {"enabled": True}})
    with pytest.raises(ConfigError, match=r"preview\.lead.*0\.5"):
        preset("lqr-preview", fdfe={"preview": {"lead": 0.5}})


def test_the_preview_and_body_lqr_compiled_equal_them_uncompiled_through_a_whole_run():
    """The muddy road at 2 m/s to x = 2.4 m (1.2 s): the hind legs take the front legs' terrain from 0.6 s on."""
    from test_backends import assert_metrics_equal
    sc = scenario("muddy-road").replace({"plant.kind": "hexapod", "control.preset": "lqr-preview",
                                         "speed": 2.0, "run.x_end": 2.4})
    a, b = run_scenario(sc, backend="numpy"), run_scenario(sc, backend="numba")   # numpy: an uncompiled child
    assert_metrics_equal(a.metrics.to_json(), b.metrics.to_json())
    own = run_scenario(sc.replace({"control.options": {"fdfe": {"preview": {"enabled": False}}}}), backend="numba")
    assert own.metrics.dev_f["RH"]["all"] != pytest.approx(b.metrics.dev_f["RH"]["all"], rel=1e-3)   # it took over
    assert own.metrics.dev_f["RM"]["all"] == pytest.approx(b.metrics.dev_f["RM"]["all"], rel=0.05)


@pytest.mark.slow
def test_preview_lowers_the_hind_legs_force_deviation_and_the_lqr_the_roll_on_the_muddy_road():
    runs = {name: run_scenario(scenario("muddy-road").replace({"plant.kind": "hexapod", "control.preset": name}))
            for name in ("recommended", "lqr-preview")}
    rec, lqrp = (runs[k].metrics.summary for k in ("recommended", "lqr-preview"))
    assert lqrp.dev_f_hind_N < 0.6 * rec.dev_f_hind_N
    assert lqrp.dev_f_front_N == pytest.approx(rec.dev_f_front_N, rel=0.05)
    assert lqrp.peak_attitude_deg < rec.peak_attitude_deg


def test_stability_reports_both_loops_of_a_preview_leg_and_the_body_lqr():
    from click.testing import CliRunner
    import json
    from vtfic.cli import main
    r = CliRunner().invoke(main, ["stability", "--period-ms", "1", "--json", "--preset", "lqr-preview"])
    assert r.exit_code == 0, r.output
    res = json.loads(r.output)
    robot = [row for row in res["preset_loop"] if row["actuator"].startswith("50 Hz")]
    assert {row["legs"] for row in robot} == {"own estimate", "preview (leg behind)"}
    assert max(row["rho"] for row in robot) < 1
    np.testing.assert_allclose(res["body_lqr"]["gains"], lqr.lqr_gains(BodyLQRParams(enabled=True), T))
    assert res["body_lqr"]["rho"] < 1


def test_a_scenario_gives_the_body_lqr_its_plants_mass_and_inertia_unless_told():
    from vtfic.sim.scenario import build
    sc = scenario("flat").replace({"plant.kind": "hexapod", "control.preset": "lqr-preview",
                                   "plant.inertia_pitch": 150.0})
    lq = build(sc).controller.params.attitude.lqr
    assert (lq.pitch_inertia, lq.roll_inertia, lq.com_height) == (150.0, 70.0, 0.0)
    assert lq.mass == pytest.approx(6 * 600.0 / 9.80665)
    told = sc.replace({"control.options": {"attitude": {"lqr": {"pitch_inertia": 90.0}}}})
    assert build(told).controller.params.attitude.lqr.pitch_inertia == 90.0


def _roll_reversal(anti_windup: bool) -> np.ndarray:
    """The six shifts F^di − F^d of IC with the body LQR: the body held at a 3° roll (left side up) for
    0.5 s, then at −0.5° for 0.1 s; one row per period of the second part."""
    c = VTFICController(preset("ic", attitude={"lqr": {"enabled": True, "anti_windup": anti_windup}}), (6,))
    zero = np.zeros(6)

    def measured(i: int, roll: float) -> Measurement:
        force = 600.0 + 0.1 * np.sin(np.arange(6) + i)   # a ripple, so that no reading looks stuck
        return Measurement(force=force, foot_height=zero, foot_velocity=zero, speed=1.0, time=i * T,
                           body_height=0.0, pitch=0.0, roll=roll, pitch_rate=0.0, roll_rate=0.0)

    c.reset(measured(0, 0.0))
    shifts = []
    for i in range(1, 601):
        c.step(measured(i, np.radians(3.0 if i <= 500 else -0.5)))
        if i > 500:
            shifts.append(c.diagnostics["F_di"] - c.params.target_force)
    return np.array(shifts)


def test_the_body_lqrs_integral_does_not_wind_up_while_the_clip_holds_its_wrench():
    """3° asks a roll moment far beyond what the 150 N clip gives, so the shifts sit at the clip: left
    legs (y > 0) −150 N.  With anti-windup the integral stays where it was, and when the roll reverses
    the shifts reverse within a few periods; without it 0.5 s of 3° have wound up an integral that holds
    the old shifts through the whole 0.1 s of the reversed roll (what rolled MuJoCo's robot past 20° on
    class E roads)."""
    left = leg_positions()[1] > 0
    held = _roll_reversal(anti_windup=True)
    assert (held[5:, left] > 100).all() and (held[5:, ~left] < -100).all()
    wound = _roll_reversal(anti_windup=False)
    np.testing.assert_allclose(wound[:, left], -150.0)
    np.testing.assert_allclose(wound[:, ~left], 150.0)
