"""Hand-computed checks of each controller part, equality and batching properties."""

import numpy as np
import pytest

from conftest import measurement
from vtfic.control import (PRESET_OPTIONS, ControllerParams, FCACParams, ImpedanceParams, PredictorParams,
                           VTFICController, preset)
from vtfic.control import fcac, fdfe, predictors
from vtfic.control.impedance import ImpedanceLaw
from vtfic.validation import ConfigError


# -- FCAC --------------------------------------------------------------------
def test_fcac_forms_by_hand():
    e = np.array([-200.0, -1.0, 0.0, 3.0, 800.0])
    relay = FCACParams(enabled=True, m=0.0, K=7.0)
    np.testing.assert_array_equal(fcac.feed(relay, e), [-7, -7, 0, 7, 7])
    log = FCACParams(enabled=True, form="log", K=2.0)
    np.testing.assert_allclose(fcac.feed(log, e), 2 * np.sign(e) * np.log1p(np.minimum(np.abs(e), 500)))
    lin = FCACParams(enabled=True, form="linear", K=0.5, error_saturation=None)
    np.testing.assert_allclose(fcac.feed(lin, e), 0.5 * e)
    half = FCACParams(enabled=True, m=0.5, K=1.0)
    np.testing.assert_allclose(fcac.feed(half, np.array([-4.0, 9.0])), [-2.0, 3.0])


def test_fcac_frozen_gain():
    p = FCACParams(enabled=True, error_saturation=None)
    assert fcac.frozen_gain(p, 600.0) == pytest.approx(1 + 3 * 4.5e-5 * 600**2)
    assert fcac.frozen_gain(FCACParams(enabled=True, m=0.0), 100.0) == 1.0


# -- event trigger ------------------------------------------------------------------
def test_trigger_threshold_and_window():
    counter = np.zeros(3, dtype=int)
    g, counter = fdfe.trigger(counter, np.array([149.9, 150.0, -10.0]), np.array([0.0, 0.0, -151.0]), 150.0, 3)
    np.testing.assert_array_equal(g, [False, True, True])
    quiet = np.zeros(3)
    seen = []
    for _ in range(4):
        g, counter = fdfe.trigger(counter, quiet, quiet, 150.0, 3)
        seen.append(g.copy())
    # an exceedance at t keeps Γ = 1 for the samples t+1, t+2 of the window (t − 3, t]…
    np.testing.assert_array_equal(np.array(seen)[:, 1], [True, True, False, False])


# -- slope and impact -------------------------------------------------------------
def test_slope_from_increment():
    th = fdfe.slope_from_increment(np.array([1e-3, -1e-3, 1e-3]), np.array([1.0, 1.0, 0.0]), 1e-3, 1.4)
    np.testing.assert_allclose(th, [np.pi / 4, -np.pi / 4, 0.0])


def test_paper_hit_speed_is_guarded_but_finite():
    th = np.array([0.0, 1e-12, -1e-12, np.radians(0.5), np.radians(15)])
    v = fdfe.hit_speed("paper", th, 1.0, np.zeros(5), 1e-6)
    assert np.all(np.isfinite(v))
    np.testing.assert_allclose(v[:3], 0.0)
    assert v[3] == pytest.approx(1 / np.sin(np.radians(0.5)))
    np.testing.assert_allclose(fdfe.hit_speed("normal", th, 2.0, 0.0, 1e-6), 2 * np.sin(th))
    np.testing.assert_allclose(fdfe.hit_speed("relative", th, 2.0, 0.5, 1e-6), 2 * np.sin(th) - 0.5 * np.cos(th))


def test_foot_path_slope_feeds_back_the_foot_velocity():
    """The flaw, in numbers: with θ from the foot path, printed F^dis ≈ 0.94·b^e·Ẋ^a."""
    p = preset("vtfic", fdfe={"slope": {"source": "foot-path"}, "force_form": "printed"}).fdfe
    coeff = fdfe.impact_coefficient(p.contact, 1e-3)
    xdot = 0.05
    theta = np.arctan(np.array([xdot * 1e-3 / (1.0 * 1e-3)]))
    dis = fdfe.disturbance_force(p, 500.0, 8.0, coeff, theta, theta, 1.0, np.array([xdot]), 1e-3)
    assert dis[0] / (p.contact.b_e * xdot) == pytest.approx(0.94, abs=0.01)


def test_ff_form_by_hand():
    p = preset("vtfic-ff").fdfe
    th, th_hat = np.array([0.1]), np.array([0.1 + 1e-4])
    dis = fdfe.disturbance_force(p, 500.0, 8.0, 0.0, th, th_hat, 2.0, np.zeros(1), 1e-3)
    v_hat = 2.0 * np.tan(th_hat)
    expected = 8.0 * v_hat + 500.0 * (v_hat - 2.0 * np.tan(th)) / 1e-3
    np.testing.assert_allclose(dis, expected)


# -- impedance law --------------------------------------------------------------------
def test_velocity_limit_with_anti_windup():
    law = ImpedanceLaw(ImpedanceParams(), 1e-3)
    x = v = a = np.zeros(2)
    for _ in range(200):
        x, v, a, sat = law.step(x, v, a, np.array([1e5, -1e5]))
    np.testing.assert_array_equal(v, [1.0, -1.0])
    assert sat.all()
    np.testing.assert_array_equal(a, [0.0, 0.0])  # no wind-up into the limit
    # leaving the limit is immediate once the input reverses
    x, v2, a, _ = law.step(x, v, a, np.array([-1e3, 1e3]))
    assert v2[0] < 1.0 and v2[1] > -1.0


# -- predictors -----------------------------------------------------------------------
def _run_predictor(p, series):
    state = predictors.init_state(p, ())
    return np.array([predictors.update(p, state, np.asarray(s)) for s in series]), state


def test_hold_linear_kalman_on_a_ramp():
    ramp = 0.01 * np.arange(400)
    hold, _ = _run_predictor(PredictorParams(kind="hold"), ramp)
    np.testing.assert_array_equal(hold, ramp)
    lin, _ = _run_predictor(PredictorParams(kind="linear"), ramp)
    np.testing.assert_allclose(lin[1:], ramp[1:] + 0.01)
    kal, _ = _run_predictor(PredictorParams(kind="kalman"), ramp)
    assert kal[-1] == pytest.approx(ramp[-1] + 0.01, rel=1e-4)
    rls, _ = _run_predictor(PredictorParams(kind="arima-rls"), ramp)
    assert rls[-1] == pytest.approx(ramp[-1] + 0.01, rel=1e-4)


def test_rls_covariance_guard_on_a_constant_series():
    """Without the trace cap P grows by 1/λ per step (e^100 after 20 000 steps) and overflows."""
    p = PredictorParams(kind="arima-rls", forgetting=0.995, covariance_trace_cap=1e4)
    state = predictors.init_state(p, (2,))
    for k in range(20000):
        pred = predictors.update(p, state, np.array([0.2, 0.2 + (k == 10000) * 0.5]))
    assert np.all(np.isfinite(pred)) and np.all(np.isfinite(state["P"]))
    assert np.all(np.trace(state["P"], axis1=-2, axis2=-1) <= 1e4 * (1 + 1e-12))
    np.testing.assert_allclose(state["P"], np.swapaxes(state["P"], -1, -2))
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
    ours, state = _run_predictor(p, series)
    oracle, params = one_step_forecasts(series, order=(2, 1, 0), start=n - 300)
    np.testing.assert_allclose(state["w"], params, atol=0.02)
    # forecasts of θ_{t+1} made at t = start … n−2 agree far inside the innovation std (0.01)
    diff = ours[n - 301:n - 1] - oracle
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


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_commands_never_alias_state_and_snapshot_replays(rng, backend):
    """A caller that overwrites its command (velocity, position, acceleration) changes nothing in the
    controller: its twin, stepped alike but left alone, gives the same next command."""
    a, b = (VTFICController(preset("vtfic"), (2,), backend=backend) for _ in range(2))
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
    """fdfe.dob_filter on a terrain ramp then a parabola: after the transient, ẏ is the ramp's slope (the
    parabola's, less Q's lag) and ÿ the parabola's curvature; a constant terrain gives no feed-forward."""
    from vtfic.control import fdfe
    from vtfic.control.params import DobParams
    p, T = DobParams(), 1e-3
    t = np.arange(0, 0.2, T)
    lag = 2 * p.zeta / p.omega   # [s] Q's velocity lag behind a steady acceleration
    for terrain, v_true, a_true in ((0.3 * t, 0.3, 0.0), (2.5 * t * t, 5.0 * (t[-1] - lag), 5.0)):
        y, v = terrain[0], 0.0
        for u in terrain:
            y, v, a = fdfe.dob_filter(p, y, v, u, T)
        assert v == pytest.approx(v_true, rel=0.02, abs=1e-3) and a == pytest.approx(a_true, abs=0.05)
    y, v, a = fdfe.dob_filter(p, 0.1, 0.0, 0.1, T)
    assert fdfe.dob_force(p, 8.0, 500.0, v, a) == 0.0
    assert fdfe.dob_force(p, 8.0, 500.0, 5.0, 1e4) == pytest.approx(8.0 * 1.0 + 500.0 * 200.0)   # saturated


def test_dob_needs_the_terrain_observer():
    from vtfic.control import preset
    from vtfic.validation import ConfigError
    with pytest.raises(ConfigError, match="slope.source must be 'terrain-observer'"):
        preset("dob", fdfe={"slope": {"source": "foot-path"}})


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_the_attitude_correction_ramps_its_velocity_and_trips_no_guard_from_a_tilted_start(backend):
    """A robot that starts pitched by 3° with its legs pressing 30 N above target: the correction's velocity
    changes by at most attitude.acceleration_limit·T per period and stays within rate_limit, so the output
    guard has nothing to catch; without the acceleration limit the first period asks 0.2 m/s of correction
    at once, which with the law's own start trips it."""
    from vtfic.control import VTFICController, preset
    from vtfic.interfaces import Measurement

    def drive(**attitude):
        cp = preset("ic", attitude=attitude)
        c = VTFICController(cp, (6,), backend=backend)
        zero = np.zeros(6)
        def m(t):
            return Measurement(force=np.full(6, 630.0), foot_height=np.full(6, -0.9), foot_velocity=zero,
                               speed=1.0, time=t, body_height=0.0, pitch=0.05, roll=0.0, pitch_rate=0.0,
                               roll_rate=0.0)
        c.reset(m(0.0))
        att = [np.zeros(6)]
        for i in range(1, 300):
            c.step(m(i * 1e-3))
            att.append(np.array(c.state["att"] if backend == "numpy" else c.compiled.state.att[0]))
        return cp, np.diff(np.array(att), axis=0) / 1e-3, sum(c.guard_trips.values())

    cp, rate, trips = drive()
    a = cp.attitude
    assert np.abs(rate).max() <= a.rate_limit * (1 + 1e-9) and np.abs(rate).max() > 0.5 * a.rate_limit
    assert np.abs(np.diff(rate, axis=0, prepend=0.0)).max() <= a.acceleration_limit * 1e-3 * (1 + 1e-9)
    assert trips == 0
    assert drive(acceleration_limit=1e4)[2] > 0
