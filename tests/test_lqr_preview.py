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


@pytest.mark.parametrize("bandwidth", [None, 9.5])
@pytest.mark.parametrize("com_height", [0.0, 0.9])
def test_each_modal_gain_is_python_controls_dlqr(com_height, bandwidth):
    p = BodyLQRParams(enabled=True, com_height=com_height)
    gains = lqr.lqr_gains(p, T, bandwidth)
    for mode, (A, B) in enumerate(lqr.mode_models(p, T, bandwidth)):
        Q, R = lqr.mode_weights(p, mode, bandwidth is not None)
        K, _, poles = control.dlqr(A, B, Q, R)
        np.testing.assert_allclose(gains[mode], -np.asarray(K)[0], rtol=1e-8)
        assert np.max(np.abs(poles)) < 1
    assert lqr.closed_loop_radius(p, T, bandwidth) < 1


def _lag_model_by_hand(inertia: float, tip: float, w: float) -> tuple[np.ndarray, np.ndarray]:
    """One mode with the force loops' lag, discretised by python-control (zero-order hold) from the
    continuous [q, q̇, u_a], the integral row appended as the controller sums it."""
    sys = control.ss([[0, 1, 0], [tip / inertia, 0, -1 / inertia], [0, 0, -w]], [[0], [0], [w]], np.eye(3),
                     np.zeros((3, 1)))
    d = control.c2d(sys, T, method="zoh")
    A = np.zeros((4, 4))
    A[np.ix_([0, 1, 3], [0, 1, 3])] = d.A
    A[2] = (T, 0, 1, 0)
    B = np.zeros((4, 1))
    B[[0, 1, 3]] = d.B
    return A, B


@pytest.mark.parametrize("com_height", [0.0, 0.9])
def test_the_lag_model_is_python_controls_zero_order_hold(com_height):
    p = BodyLQRParams(enabled=True, com_height=com_height)
    tip = p.mass * 9.80665 * com_height
    for (A, B), inertia, k in zip(lqr.mode_models(p, T, 9.5), (p.mass, p.pitch_inertia, p.roll_inertia), (0, tip, tip)):
        A_ref, B_ref = _lag_model_by_hand(inertia, k, 9.5)
        np.testing.assert_allclose(A, A_ref, rtol=1e-10, atol=1e-15)
        np.testing.assert_allclose(B, B_ref, rtol=1e-10, atol=1e-15)


def test_the_force_loop_bandwidth_is_the_minus_3_db_point_of_the_impedance_law_on_the_contact():
    """scipy.signal's frequency response of F^e/F^d = (k^e + b^e·s)/(M^d·s³ + B^d·s² + (K^d + b^e)·s + k^e)
    is the oracle; at the defaults the loop's bandwidth is about 1.5 Hz."""
    from scipy import signal

    from vtfic.control.params import ContactModelParams, ImpedanceParams

    for imp, contact in [
        (ImpedanceParams(), ContactModelParams()),
        (ImpedanceParams(B_d=200.0), ContactModelParams(k_e=20000.0, b_e=1000.0)),
    ]:
        w = lqr.force_loop_bandwidth(imp, contact)
        num = [contact.b_e, contact.k_e]
        den = [imp.M_d, imp.B_d, imp.K_d + contact.b_e, contact.k_e]
        grid = np.linspace(0.01, w, 5000)
        _, h = signal.freqs(num, den, worN=np.append(grid, w * 1.001))
        assert np.abs(h[-2]) == pytest.approx(1 / np.sqrt(2), rel=1e-6)
        assert (np.abs(h[:-2]) > 1 / np.sqrt(2)).all()  # the first crossing
        assert np.abs(h[-1]) < 1 / np.sqrt(2)
    assert lqr.force_loop_bandwidth(ImpedanceParams(), ContactModelParams()) / (2 * np.pi) == pytest.approx(1.51, abs=0.01)


def test_the_ideal_loops_design_is_unstable_on_the_lagged_loops_and_the_lag_design_is_not():
    """Why ``force_loop: lag`` is the default: the gains designed for instantaneous force loops, run on
    the same modes with the loops' 1.5 Hz lag, have pitch and roll eigenvalues outside the unit circle."""
    p = BodyLQRParams(enabled=True)
    w = lqr.force_loop_bandwidth(*_defaults())
    ideal = lqr.lqr_gains(p, T)
    for m, (A, B) in enumerate(lqr.mode_models(p, T, w)):
        g_ideal = np.append(ideal[m], 0.0)[None, :]
        radius_ideal = np.max(np.abs(np.linalg.eigvals(A + B @ g_ideal)))
        if m > 0:
            assert radius_ideal > 1
    assert lqr.closed_loop_radius(p, T, w) < 1


def _defaults():
    from vtfic.control.params import ContactModelParams, ImpedanceParams

    return ImpedanceParams(), ContactModelParams()


def test_the_force_loop_option_resolves_to_a_bandwidth_and_the_ideal_gains_stay_as_designed():
    cp = preset("lqr-preview")
    assert lqr.loop_bandwidth(cp) == pytest.approx(lqr.force_loop_bandwidth(cp.impedance, cp.fdfe.contact))
    given = preset("lqr-preview", attitude={"lqr": {"force_loop_bandwidth": 3.0}})
    assert lqr.loop_bandwidth(given) == pytest.approx(2 * np.pi * 3.0)
    ideal = preset("lqr-preview", attitude={"lqr": {"force_loop": "ideal"}})
    assert lqr.loop_bandwidth(ideal) is None and lqr.wrench_lag(ideal) == 1.0
    np.testing.assert_array_equal(lqr.body_gains(ideal)[:, :3], lqr.lqr_gains(ideal.attitude.lqr, T))
    np.testing.assert_array_equal(lqr.body_gains(ideal)[:, 3], 0.0)
    assert lqr.wrench_lag(cp) == pytest.approx(np.exp(-lqr.loop_bandwidth(cp) * T))
    assert lqr.wrench_lag(preset("recommended")) == 1.0  # no LQR: no wrench fed back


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
    cp = preset("lqr-preview")
    w = lqr.loop_bandwidth(cp)
    np.testing.assert_allclose(res["body_lqr"]["gains"], lqr.lqr_gains(BodyLQRParams(enabled=True), T, w))
    assert res["body_lqr"]["force_loop_bandwidth_hz"] == pytest.approx(w / (2 * np.pi))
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


def _roll_reversal(anti_windup: bool, force_loop: str = "lag") -> np.ndarray:
    """The six shifts F^di − F^d of IC with the body LQR: the body held at a 3° roll (left side up) for
    0.5 s, then at −0.5° for 0.1 s; one row per period of the second part."""
    lq = {"enabled": True, "anti_windup": anti_windup, "force_loop": force_loop}
    c = VTFICController(preset("ic", attitude={"lqr": lq}), (6,))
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


@pytest.mark.parametrize("force_loop", ["ideal", "lag"])
def test_the_body_lqrs_integral_does_not_wind_up_while_the_clip_holds_its_wrench(force_loop):
    """3° asks a roll moment far beyond what the 150 N clip gives, so the shifts sit at the clip: left
    legs (y > 0) −150 N.  With anti-windup the integral stays where it was, and when the roll reverses
    the shifts reverse within a few periods; without it 0.5 s of 3° have wound up an integral that holds
    the old shifts through the whole 0.1 s of the reversed roll (what rolled MuJoCo's robot past 20° on
    class E roads).  With the force loops' lag the reversed shifts are smaller (the applied wrench's
    feedback divides the static gain), so only their sign is asked of it."""
    left = leg_positions()[1] > 0
    held = _roll_reversal(anti_windup=True, force_loop=force_loop)
    least = 100 if force_loop == "ideal" else 0
    assert (held[5:, left] > least).all() and (held[5:, ~left] < -least).all()
    wound = _roll_reversal(anti_windup=False, force_loop=force_loop)
    np.testing.assert_allclose(wound[:, left], -150.0)
    np.testing.assert_allclose(wound[:, ~left], 150.0)


def test_the_compiled_lqr_feeds_back_the_lagged_wrench_its_clipped_shifts_applied():
    """IC with the body LQR under a small rolling motion (no shift reaches the clip): every period's six
    shifts F^di − F^d are −M_α·y/Σy² with M_α = G·[α, α̇, ∫α, u_a] from `lqr.body_gains`, u_a the lag
    u_a⁺ = λ·u_a + (1 − λ)·(−Σ y·ΔF) of the shifts already applied, λ = `lqr.wrench_lag`, ∫α summed after
    the period's moment.  Worked out here from the recorded shifts; leaving u_a out misses them."""
    cp = preset("ic", attitude={"lqr": {"enabled": True}})
    c = VTFICController(cp, (6,))
    x, y = leg_positions()
    G, lam = lqr.body_gains(c.params)[2], lqr.wrench_lag(c.params)
    assert G[3] != 0.0 and 0.0 < lam < 1.0
    zero = np.zeros(6)

    def measured(i: int) -> Measurement:
        roll, rate = 0.003 * np.sin(8.0 * i * T), 0.003 * 8.0 * np.cos(8.0 * i * T)
        force = 600.0 + 0.1 * np.sin(np.arange(6) + i)
        return Measurement(force=force, foot_height=zero, foot_velocity=zero, speed=1.0, time=i * T,
                           body_height=0.0, pitch=0.0, roll=roll, pitch_rate=0.0, roll_rate=rate)

    c.reset(measured(0))
    applied, integral, worst, worst_without = 0.0, 0.0, 0.0, 0.0
    for i in range(1, 400):
        m = measured(i)
        c.step(m)
        shifts = c.diagnostics["F_di"] - c.params.target_force
        assert np.abs(shifts).max() < c.params.attitude.moment_force_limit
        moment = G[0] * m.roll + G[1] * m.roll_rate + G[2] * integral
        expected = -(moment + G[3] * applied) * y / float(y @ y)
        worst = max(worst, np.abs(shifts - expected).max() / np.abs(shifts).max())
        worst_without = max(worst_without, np.abs(shifts + moment * y / float(y @ y)).max() / np.abs(shifts).max())
        integral += T * m.roll
        applied = lam * applied + (1 - lam) * float(-(y @ shifts))
    assert worst < 1e-9
    assert worst_without > 1e-3
