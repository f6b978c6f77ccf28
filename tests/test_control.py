"""Hand-computed checks of each controller part, on the controllers' one source (the kernels of
vtfic.control.compiled, called from Python or through the controller's step), and batching properties."""

import numpy as np
import pytest

from conftest import measurement
from vtfic.control import (PRESET_OPTIONS, ControllerParams, FCACParams, ImpedanceParams, PredictorParams,
                           VTFICController, preset)
from vtfic.control import compiled as core
from vtfic.control import fcac, fdfe
from vtfic.validation import ConfigError


def _feed(p: FCACParams, errors) -> np.ndarray:
    f, ip = core.pack(ControllerParams(fcac=p), 1)
    return np.array([core._feed(f, ip, float(e)) for e in errors])


# -- FCAC --------------------------------------------------------------------
def test_fcac_forms_by_hand():
    e = np.array([-200.0, -1.0, 0.0, 3.0, 800.0])
    relay = FCACParams(enabled=True, m=0.0, K=7.0)
    np.testing.assert_array_equal(_feed(relay, e), [-7, -7, 0, 7, 7])
    log = FCACParams(enabled=True, form="log", K=2.0)
    np.testing.assert_allclose(_feed(log, e), 2 * np.sign(e) * np.log1p(np.minimum(np.abs(e), 500)))
    lin = FCACParams(enabled=True, form="linear", K=0.5, error_saturation=None)
    np.testing.assert_allclose(_feed(lin, e), 0.5 * e)
    half = FCACParams(enabled=True, m=0.5, K=1.0)
    np.testing.assert_allclose(_feed(half, [-4.0, 9.0]), [-2.0, 3.0])
    cubic = FCACParams(enabled=True)   # the paper's K = 4.5e-5, m = 3, |e| saturated at 500 N
    np.testing.assert_allclose(_feed(cubic, [150.0, -150.0, 600.0]), [151.875, -151.875, 4.5e-5 * 500.0**3])


def test_fcac_frozen_gain():
    p = FCACParams(enabled=True, error_saturation=None)
    assert fcac.frozen_gain(p, 600.0) == pytest.approx(1 + 3 * 4.5e-5 * 600**2)
    assert fcac.frozen_gain(FCACParams(enabled=True, m=0.0), 100.0) == 1.0


# -- event trigger ------------------------------------------------------------------
def test_trigger_threshold_and_window():
    """Γ (16) through the step: on flat ground (the true slope 0, no foot motion) F^dis = 0, so Γ follows
    |F^e − F^d| ≥ ΔF_max = 150 N alone, and an exceedance at t keeps Γ = 1 for the window (t − W, t]."""
    p = preset("vtfic", fdfe={"slope": {"source": "oracle"}, "trigger": {"window": 3e-3}})
    c = VTFICController(p, (3,))
    c.reset(measurement([600.0] * 3, [-0.12] * 3))
    seen = []
    for k, force in enumerate(([749.9, 750.0, 600.0], [600.0] * 3, [600.0] * 3, [600.0] * 3, [600.0] * 3)):
        c.step(measurement(force, [-0.12] * 3, slope=0.0, t=1e-3 * (k + 1)))
        np.testing.assert_array_equal(c.diagnostics["F_dis"], 0.0)
        seen.append(c.diagnostics["gamma"].copy())
    np.testing.assert_array_equal(seen[0], [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(np.array(seen)[:, 1], [1.0, 1.0, 1.0, 0.0, 0.0])


# -- slope and impact -------------------------------------------------------------
def test_slope_from_the_foot_path_increment():
    """θ = arctan(ΔZ/(v0·T)) of (4)/(7): a foot rising 1 mm a period at 1 m/s and T = 1 ms is 45°; none at
    v0 = 0 (no run to divide by)."""
    p = preset("vtfic", fdfe={"slope": {"source": "foot-path"}})
    for speed, sign, theta in ((1.0, 1.0, np.pi / 4), (1.0, -1.0, -np.pi / 4), (0.0, 1.0, 0.0)):
        c = VTFICController(p, (1,))
        c.reset(measurement([600.0], [-0.12], speed=speed))
        c.step(measurement([600.0], [-0.12 + sign * 1e-3], speed=speed, t=1e-3))
        assert c.diagnostics["theta"][0] == pytest.approx(theta, abs=1e-12)


def _disturbance(fdfe_options: dict, theta, theta_hat, speed, foot_velocity, impedance=None):
    params = ControllerParams().replace(fdfe=fdfe_options, **({"impedance": impedance} if impedance else {}))
    f, ip = core.pack(params, 1)
    return np.array([core._disturbance(f, ip, float(a), float(b), speed, foot_velocity, params.period)
                     for a, b in zip(np.atleast_1d(theta), np.atleast_1d(theta_hat))])


def test_paper_hit_speed_is_guarded_but_finite():
    """The printed form (15) with the gravity feed-through off, K^d·Ẋ^a = 0: F^dis = y·v_hit·cosθ +
    B^d·(v0/cosθ − v0·cosθ)·sinθ, y the impact coefficient (closed form, tests/test_reference.py)."""
    th = np.array([0.0, 1e-12, -1e-12, np.radians(0.5), np.radians(15)])
    base = {"enabled": True, "force_form": "printed", "slope": {"source": "foot-path"}}
    con = ControllerParams().fdfe.contact
    y, B = fdfe.impact_coefficient(con, 1e-3), ImpedanceParams().B_d

    def expected(hit, v0):
        return y * hit * np.cos(th) + B * (v0 / np.cos(th) - v0 * np.cos(th)) * np.sin(th)
    paper = _disturbance({**base, "impact": {"v_hit": "paper"}}, th, th, 1.0, 0.0)
    assert np.all(np.isfinite(paper))
    guarded = np.where(np.abs(np.sin(th)) >= 1e-6, 1.0 / np.where(th == 0, 1.0, np.sin(th)), 0.0)
    np.testing.assert_allclose(paper, expected(guarded, 1.0), rtol=1e-12, atol=1e-9)
    assert paper[3] == pytest.approx(y / np.sin(np.radians(0.5)) * np.cos(np.radians(0.5)), rel=1e-3)
    normal = _disturbance({**base, "impact": {"v_hit": "normal"}}, th, th, 2.0, 0.0)
    np.testing.assert_allclose(normal, expected(2 * np.sin(th), 2.0), rtol=1e-12, atol=1e-9)
    relative = _disturbance({**base, "impact": {"v_hit": "relative"}}, th, th, 2.0, 0.5)
    np.testing.assert_allclose(relative, expected(2 * np.sin(th) - 0.5 * np.cos(th), 2.0) + 8.0 * 0.5,
                               rtol=1e-12, atol=1e-9)


def test_foot_path_slope_feeds_back_the_foot_velocity():
    """The flaw, in numbers: with θ from the foot path, printed F^dis ≈ 0.94·b^e·Ẋ^a."""
    p = preset("vtfic", fdfe={"slope": {"source": "foot-path"}, "force_form": "printed"}).fdfe
    xdot = 0.05
    theta = np.arctan(xdot * 1e-3 / (1.0 * 1e-3))
    dis = _disturbance(p.model_dump(), theta, theta, 1.0, xdot, impedance={"B_d": 500.0, "K_d": 8.0})
    assert dis[0] / (p.contact.b_e * xdot) == pytest.approx(0.94, abs=0.01)


def test_ff_form_by_hand():
    p = preset("vtfic-ff").fdfe
    th, th_hat = 0.1, 0.1 + 1e-4
    dis = _disturbance(p.model_dump(), th, th_hat, 2.0, 0.0, impedance={"B_d": 500.0, "K_d": 8.0})
    v_hat = 2.0 * np.tan(th_hat)
    expected = 8.0 * v_hat + 500.0 * (v_hat - 2.0 * np.tan(th)) / 1e-3
    np.testing.assert_allclose(dis, [expected])


# -- impedance law --------------------------------------------------------------------
def test_velocity_limit_with_anti_windup():
    """IC's law (17) driven by u = F^e − F^d = ∓600 N wants Ẋ = u/K^d = ∓75 m/s, reached at u/B^d = 1.2 m/s²:
    after 1.2 s the law's velocity has stopped at the 1 m/s limit with no acceleration wound up into it, and
    it leaves the limit at once when the force error reverses."""
    c = VTFICController(preset("ic"), (2,))
    c.reset(measurement([600.0, 600.0], [-0.12, -0.12]))
    for k in range(1200):
        c.step(measurement([0.0, 1200.0], [-0.12, -0.12], t=1e-3 * (k + 1)))
    np.testing.assert_array_equal(c.state.v[0], [-1.0, 1.0])
    np.testing.assert_array_equal(c.state.a[0], [0.0, 0.0])
    c.step(measurement([1200.0, 0.0], [-0.12, -0.12], t=1.201))
    assert c.state.v[0, 0] > -1.0 and c.state.v[0, 1] < 1.0


# -- predictors -----------------------------------------------------------------------
def _run_predictor(p, series, n=1):
    predictor = core.SlopePredictor(p, n)
    return np.array([predictor.update(s) for s in series]), predictor


def test_hold_linear_kalman_on_a_ramp():
    ramp = 0.01 * np.arange(400)
    hold, _ = _run_predictor(PredictorParams(kind="hold"), ramp)
    np.testing.assert_array_equal(hold[:, 0], ramp)
    lin, _ = _run_predictor(PredictorParams(kind="linear"), ramp)
    np.testing.assert_allclose(lin[1:, 0], ramp[1:] + 0.01)
    kal, _ = _run_predictor(PredictorParams(kind="kalman"), ramp)
    assert kal[-1, 0] == pytest.approx(ramp[-1] + 0.01, rel=1e-4)
    rls, _ = _run_predictor(PredictorParams(kind="arima-rls"), ramp)
    assert rls[-1, 0] == pytest.approx(ramp[-1] + 0.01, rel=1e-4)


def test_rls_covariance_guard_on_a_constant_series():
    """Without the trace cap P grows by 1/λ per step (e^100 after 20 000 steps) and overflows."""
    p = PredictorParams(kind="arima-rls", forgetting=0.995, covariance_trace_cap=1e4)
    predictor = core.SlopePredictor(p, 2)
    for k in range(20000):
        pred = predictor.update([0.2, 0.2 + (k == 10000) * 0.5])
    P = predictor.covariance
    assert np.all(np.isfinite(pred)) and np.all(np.isfinite(P))
    assert np.all(np.trace(P, axis1=-2, axis2=-1) <= 1e4 * (1 + 1e-12))
    np.testing.assert_allclose(P, np.swapaxes(P, -1, -2))
    np.testing.assert_allclose(pred, [0.2, 0.2], atol=1e-9)


def test_rls_matches_statsmodels_arima(rng):
    """Online AR(2) on differences with λ = 1 against the statsmodels ARIMA(2,1,0) oracle."""
    from vtfic.analysis.arima_oracle import one_step_forecasts
    n, phi = 3000, (0.6, -0.25)
    e = rng.normal(scale=0.01, size=n)
    d = np.zeros(n)
    for t in range(2, n):
        d[t] = phi[0] * d[t - 1] + phi[1] * d[t - 2] + e[t]
    series = np.cumsum(d)
    p = PredictorParams(kind="arima-rls", ar_order=2, forgetting=1.0, covariance_trace_cap=1e12,
                        initial_covariance=1e6)
    ours, predictor = _run_predictor(p, series)
    oracle, params = one_step_forecasts(series, order=(2, 1, 0), start=n - 300)
    np.testing.assert_allclose(predictor.weights[0], params, atol=0.02)
    # forecasts of θ_{t+1} made at t = start … n−2 agree far inside the innovation std (0.01)
    diff = ours[n - 301:n - 1, 0] - oracle
    assert np.sqrt(np.mean(diff**2)) < 1e-3


# -- composed controller ----------------------------------------------------------------
def _drive(params, shape, steps, rng, slope=False):
    c = VTFICController(params, shape)
    f = 600 + 200 * rng.standard_normal((steps,) + shape)
    h = np.cumsum(1e-4 * rng.standard_normal((steps,) + shape), axis=0) - 0.12
    v = rng.standard_normal((steps,) + shape) * 0.1
    speed = 1.0 + 0.5 * rng.random(shape[:-1]) if len(shape) > 1 else 1.3
    c.reset(measurement(f[0], h[0], v[0], speed))
    cmds = []
    for k in range(steps):
        cmd = c.step(measurement(f[k], h[k], v[k], speed, slope=np.full(shape, 0.1) if slope else None))
        cmds.append((cmd.velocity, cmd.position, c.diagnostics["F_di"]))
    return cmds, (f, h, v, speed)


@pytest.mark.parametrize("name", list(PRESET_OPTIONS))
def test_every_preset_with_fdfe_and_fcac_off_equals_ic(name, rng):
    """Apart from its impedance (the oracle and recommended shorten M^d), a preset is FDFE, FCAC and adaptive
    options over IC."""
    off = preset(name, fdfe={"enabled": False}, fcac={"enabled": False}, adaptive={"enabled": False},
                 impedance=ImpedanceParams().model_dump())
    seed = rng.integers(1 << 30)
    a, _ = _drive(off, (1,), 300, np.random.default_rng(seed))
    b, _ = _drive(preset("ic"), (1,), 300, np.random.default_rng(seed))
    for (va, xa, fa), (vb, xb, fb) in zip(a, b):
        np.testing.assert_array_equal(va, vb)
        np.testing.assert_array_equal(xa, xb)
        np.testing.assert_array_equal(fa, fb)


@pytest.mark.parametrize("name, predictor", [("vtfic", "arima-rls"), ("vtfic-ff", "arima-rls"),
                                             ("vtfic-ff", "kalman"), ("vtfic-paper", "arima-rls"),
                                             ("fcac", "hold")])
def test_batch_equals_loop(name, predictor, rng):
    params = preset(name, fdfe={"predictor": {"kind": predictor}})
    batch, (f, h, v, speed) = _drive(params, (3, 6), 200, rng)
    for b in range(3):
        c = VTFICController(params, (6,))
        c.reset(measurement(f[0, b], h[0, b], v[0, b], float(speed[b])))
        for k in range(200):
            cmd = c.step(measurement(f[k, b], h[k, b], v[k, b], float(speed[b])))
            np.testing.assert_array_equal(cmd.velocity, batch[k][0][b])
            np.testing.assert_array_equal(cmd.position, batch[k][1][b])


def test_commands_never_alias_state_and_snapshot_replays(rng):
    """A caller that overwrites its command (velocity, position, acceleration) changes nothing in the
    controller: its twin, stepped alike but left alone, gives the same next command."""
    a, b = (VTFICController(preset("vtfic"), (2,)) for _ in range(2))
    m0 = measurement([600, 600], [-0.12, -0.12])
    a.reset(m0)
    b.reset(m0)
    ms = [measurement(600 + 10 * rng.standard_normal(2), -0.12 + 1e-3 * k, 0.05, t=1e-3 * (k + 1))
          for k in range(50)]
    for m in ms:
        cmd = a.step(m)
        b.step(m)
        for arr in (cmd.velocity, cmd.position, cmd.acceleration):
            arr[:] = 99.0
    m1 = measurement([700, 500], [-0.07, -0.07], 0.05, t=0.06)
    snap = a.snapshot()
    ca, cb = a.step(m1), b.step(m1)
    for field in ("velocity", "position", "acceleration"):
        np.testing.assert_array_equal(getattr(ca, field), getattr(cb, field))
    a.restore(snap)
    np.testing.assert_array_equal(a.step(m1).velocity, cb.velocity)


def test_non_finite_inputs_never_give_non_finite_commands():
    c = VTFICController(preset("vtfic-paper"), (3,))
    c.reset(measurement([600, 600, 600], [-0.12, -0.12, -0.12]))
    for k in range(100):
        bad = [np.nan, np.inf, 1e300] if k % 3 == 0 else [600.0, -np.inf, 600.0]
        cmd = c.step(measurement(bad, [-0.12, np.nan, -0.1], [0.0, np.nan, 1e200]))
        assert np.all(np.isfinite(cmd.velocity)) and np.all(np.abs(cmd.velocity) <= 1.0)
        assert np.all(np.isfinite(cmd.position))
    assert c.rejected_samples > 0


def test_oracle_needs_terrain_slope():
    c = VTFICController(preset("vtfic", fdfe={"slope": {"source": "oracle"}}), (1,))
    c.reset(measurement([600.0], [-0.12]))
    with pytest.raises(ValueError, match="terrain_slope"):
        c.step(measurement([600.0], [-0.12]))
    cmd = c.step(measurement([600.0], [-0.12], slope=0.2))
    assert c.diagnostics["theta"][0] == pytest.approx(np.arctan(0.2))
    assert np.isfinite(cmd.velocity).all()


def test_params_reject_bad_values_with_key_and_unit():
    with pytest.raises(ConfigError, match=r"fcac\.K = -1.*>= 0.*N\^"):
        preset("vtfic", fcac={"K": -1})
    with pytest.raises(ConfigError, match=r"impedance\.discretisation = 'rk4'.*'euler', 'zoh'"):
        preset("ic", impedance={"discretisation": "rk4"})
    with pytest.raises(ConfigError, match="unknown key fdfe.slope.sauce"):
        preset("ic", fdfe={"slope": {"sauce": 1}})
    with pytest.raises(ConfigError, match="preset"):
        preset("nope")
    assert ControllerParams().with_path("fdfe.trigger.window", 0.05).fdfe.trigger.window == 0.05


def test_replace_is_validated():
    p = ControllerParams()
    assert p.replace(target_force=650.0, fcac={"m": 2.0}).fcac.m == 2.0
    assert p.replace(fcac={"m": 2.0}).fcac.K == p.fcac.K  # nested dicts merge
    with pytest.raises(ConfigError, match=r"period = -1.*s\]"):
        p.replace(period=-1)


def test_the_dob_q_filter_recovers_the_terrain_velocity_and_acceleration():
    """The 'dob' form's Q filter through the step, on a leg in contact at a constant force (so X̂^e is the
    foot's own height plus a constant deflection): on a terrain ramp its ẏ settles on the ramp's slope, on a
    parabola on the slope less Q's lag, with F^dis = K^d·(ẏ + τ·ÿ) + B^d·ÿ giving ÿ = the curvature."""
    T = 1e-3
    params = preset("dob")
    q, imp = params.fdfe.dob, params.impedance
    t = np.arange(0, 0.2, T)
    lag = 2 * q.zeta / q.omega   # [s] Q's velocity lag behind a steady acceleration
    for terrain, v_true, a_true in ((0.3 * t, 0.3, 0.0), (2.5 * t * t, 5.0 * (t[-1] - lag), 5.0)):
        c = VTFICController(params, (1,))
        c.reset(measurement([600.0], [terrain[0]]))
        for k, u in enumerate(terrain[1:]):
            c.step(measurement([600.0], [u], t=T * (k + 1)))
        v = c.state.dob_v[0, 0]
        a = (c.diagnostics["F_dis"][0] - imp.K_d * v) / (imp.K_d * q.lead + imp.B_d)
        assert v == pytest.approx(v_true, rel=0.02, abs=1e-3) and a == pytest.approx(a_true, abs=0.05)
    f, _ = core.pack(params, 1)
    assert core._dob_force(f, 0.0, 0.0) == 0.0
    v_max, a_max = q.velocity_max, q.acceleration_max
    assert core._dob_force(f, 5.0, 1e4) == pytest.approx(imp.K_d * (v_max + q.lead * a_max) + imp.B_d * a_max)


def test_dob_needs_the_terrain_observer():
    from vtfic.control import preset
    from vtfic.validation import ConfigError
    with pytest.raises(ConfigError, match="slope.source must be 'terrain-observer'"):
        preset("dob", fdfe={"slope": {"source": "foot-path"}})


def test_the_attitude_correction_ramps_its_velocity_and_trips_no_guard_from_a_tilted_start():
    """A robot that starts pitched by 3° with its legs pressing 30 N above target: the correction's velocity
    changes by at most attitude.acceleration_limit·T per period and stays within rate_limit, so the output
    guard has nothing to catch; without the acceleration limit the first period asks 0.2 m/s of correction
    at once, which with the law's own start trips it."""
    from vtfic.control import VTFICController, preset
    from vtfic.interfaces import Measurement

    def drive(**attitude):
        cp = preset("ic", attitude=attitude)
        c = VTFICController(cp, (6,))
        zero = np.zeros(6)
        def m(t):
            return Measurement(force=np.full(6, 630.0), foot_height=np.full(6, -0.9), foot_velocity=zero,
                               speed=1.0, time=t, body_height=0.0, pitch=0.05, roll=0.0, pitch_rate=0.0,
                               roll_rate=0.0)
        c.reset(m(0.0))
        att = [np.zeros(6)]
        for i in range(1, 300):
            c.step(m(i * 1e-3))
            att.append(c.state.att[0].copy())
        return cp, np.diff(np.array(att), axis=0) / 1e-3, sum(c.guard_trips.values())

    cp, rate, trips = drive()
    a = cp.attitude
    assert np.abs(rate).max() <= a.rate_limit * (1 + 1e-9) and np.abs(rate).max() > 0.5 * a.rate_limit
    assert np.abs(np.diff(rate, axis=0, prepend=0.0)).max() <= a.acceleration_limit * 1e-3 * (1 + 1e-9)
    assert trips == 0
    assert drive(acceleration_limit=1e4)[2] > 0


def test_a_preset_built_on_another_takes_its_options_and_copies_none():
    """Presets are data: lqr-preview is recommended's options plus its own two, recommended is dob's plus
    its tuned values; none repeats its base's options."""
    from vtfic.control.presets import PRESETS, _options
    for name, p in PRESETS.items():
        if p.base:
            base = _options(p.base)
            assert all(p.options.get(k) != v for k, v in base.items()), name
    assert preset("lqr-preview") == preset("recommended", fdfe={"preview": {"enabled": True}},
                                           attitude={"lqr": {"enabled": True}})
    assert preset("recommended").fdfe.force_form == "dob" and preset("recommended").impedance.M_d == 0.34


def test_a_leg_handed_back_to_vtfics_law_blends_its_target_in_over_the_ramp():
    """safety.handback_ramp: an estimator failure (a NaN slope for the oracle's source) puts the leg in IC
    (F^di = F^d); once the inputs are good for recovery_time, VTFIC's target F^di returns linearly over the
    ramp, not at once (0, the default)."""
    T, ramp, recovery = 1e-3, 0.05, 0.01

    def targets(handback):
        p = preset("vtfic", fdfe={"slope": {"source": "oracle"}},
                   safety={"handback_ramp": handback, "recovery_time": recovery})
        c = VTFICController(p, (1,))
        c.reset(measurement([600.0], [-0.12], slope=0.2))
        out, modes = [], []
        for k in range(200):
            slope = np.nan if 20 <= k < 30 else 0.2   # the estimator's input lost for 10 periods
            c.step(measurement([600.0], [-0.12], velocity=-0.05, slope=slope, t=T * (k + 1)))
            out.append(c.diagnostics["F_di"][0])
            modes.append(c.diagnostics["mode"][0])
        return np.array(out), np.array(modes)
    at_once, modes = targets(0.0)
    ramped, modes_r = targets(ramp)
    np.testing.assert_array_equal(modes, modes_r)
    back = int(np.flatnonzero((modes[1:] == 0) & (modes[:-1] == 1))[0]) + 1   # the first period back in VTFIC
    assert modes[back - 1] == 1 and abs(at_once[back] - 600.0) > 20.0   # VTFIC's target differs from F^d
    np.testing.assert_array_equal(ramped[:back], at_once[:back])   # nothing changes before the hand-back
    steps = int(round(ramp / T))
    w = (ramped[back:back + steps] - 600.0) / (at_once[back:back + steps] - 600.0)
    np.testing.assert_allclose(w, np.arange(1, steps + 1) / steps, atol=1e-9)
    np.testing.assert_array_equal(ramped[back + steps:], at_once[back + steps:])
