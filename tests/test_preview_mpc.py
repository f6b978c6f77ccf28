"""``preview-mpc`` (issue 23, item 3): the per-leg MPC over the terrain map, solved by OSQP.

Its model against a brute-force integration of the actuator's lag; its program against scipy's trust-region
interior-point method on the same objective and constraints written from that integration (an independent
solver on an independent statement of the problem); its closed loop on the reduced robot and the single leg
against ``recommended``, IC and the paper; what it does where no plan exists."""

import numpy as np
import pytest
from scipy.optimize import LinearConstraint, minimize

from conftest import lockstep_run
from vtfic import reference
from vtfic.control import preview_mpc
from vtfic.control.preview_mpc import PreviewMPC, ProgramLayout, foot_matrices, ground_deviation, node_times
from vtfic.experiments.preview import CLEAN as CLEAN_SENSOR
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import load_scenario, scenario
from vtfic.validation import ConfigError

pytest.importorskip("osqp")


def _simulate(times, lag, commands, v0, dt=1e-5):
    """The foot's position and velocity at ``times`` under ``commands`` (each held until its node) through
    a first-order lag, v̇ = (w − v)/τ, by classical Runge–Kutta steps of ``dt``: the model's definition,
    integrated by brute force."""
    u, v, t, out = 0.0, v0, 0.0, []
    for end, w in zip(times, commands):
        while t < end - 1e-12:
            h = min(dt, end - t)
            if lag > 0:
                k1, k2 = (w - v) / lag, (w - (v + 0.5 * h * (w - v) / lag)) / lag
                k3 = (w - (v + 0.5 * h * k2)) / lag
                k4 = (w - (v + h * k3)) / lag
                u += h * (v + h * (k1 + k2 + k3) / 6.0)
                v += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6.0
            else:  # no lag: the foot moves at the command at once
                v = w
                u += v * h
            t += h
        out.append((u, v))
    return np.array(out)


@pytest.mark.parametrize("lag", [0.0, 0.0032, 0.012])
def test_the_foot_model_is_the_lag_integrated(lag):
    times = node_times(0.001, 0.05, 0.01)
    assert times[0] == pytest.approx(0.001) and times[-1] == pytest.approx(0.051)
    pos_w, pos_v, vel_w, vel_v, acc_w, acc_v = foot_matrices(times, lag)
    rng = np.random.default_rng(1)
    commands, v0 = 0.3 * rng.standard_normal(times.size), 0.2
    sim = _simulate(times, lag, commands, v0, dt=1e-5 if lag else 1e-3)
    # the matrices give the deviation from moving on at v0
    assert pos_w @ commands + pos_v * v0 == pytest.approx(sim[:, 0] - v0 * times, abs=1e-9)
    assert vel_w @ commands + vel_v * v0 == pytest.approx(sim[:, 1] - v0, abs=1e-9)
    if lag > 0:  # the lag's own law at each node's end
        assert acc_w @ commands + acc_v * v0 == pytest.approx((commands - sim[:, 1]) / lag, abs=1e-6)
    else:  # the ideal ramp: the first period's, then none within the longer intervals
        expected = np.zeros(times.size)
        expected[0] = (commands[0] - v0) / times[0]
        assert acc_w @ commands + acc_v * v0 == pytest.approx(expected, abs=1e-9)


def test_the_ground_deviation_integrates_the_slopes():
    speed, times = 2.0, node_times(0.001, 0.1, 0.01)
    s = speed * np.concatenate([[0.0], times])
    slopes = np.stack([0.3 + 4.0 * s, -0.1 * np.ones_like(s)], axis=1)  # c' of c = 0.3 s + 2 s², and a line
    g, g_rate = ground_deviation(slopes, speed, times)
    assert g[0] == pytest.approx(2.0 * s[1:] ** 2, rel=1e-9)  # the trapezoid rule is exact on a linear c'
    assert g_rate[0] == pytest.approx(speed * 4.0 * s[1:], rel=1e-9)
    assert g[1] == pytest.approx(0.0, abs=1e-15) and g_rate[1] == pytest.approx(0.0, abs=1e-15)


LAG, K_E, B_E = 0.0032, 5000.0, 4000.0


def _program(limits):
    params = PreviewMPC.Params().model_copy(update={"force_band": 150.0, "acceleration_cost": 2.0})
    times = node_times(0.001, 0.06, 0.01)
    return ProgramLayout(2, times, LAG, (K_E, B_E, 0.0), params, limits[:4]), params


def _solve_osqp(layout, q, low, up):
    import osqp

    solver = osqp.OSQP()
    solver.setup(layout.P, q, layout.A, low, up, verbose=False, eps_abs=1e-10, eps_rel=1e-10, max_iter=10**6)
    return solver.solve(raise_error=True).x.reshape(layout.n, -1)


def _reference_plan(params, times, ground, target, last, v0, u0, limits):
    """One leg's plan by scipy's trust-region interior-point method: the foot's response integrated by brute
    force (`_simulate`, not the layout's matrices), the force F = ground − k^e·(u − v0·t) − b^e·(v − v0) at the
    nodes, the soft constraints' slacks as variables."""
    vlim, alim, lo, hi, _ = limits
    n = times.size
    lengths = np.diff(np.concatenate([[0.0], times]))
    free = _simulate(times, LAG, np.zeros(n), v0)
    response = np.array([_simulate(times, LAG, np.eye(n)[k], 0.0) for k in range(n)])  # (k, node, [u, v])
    r_u, r_v = response[:, :, 0].T, response[:, :, 1].T
    f0 = ground - K_E * (free[:, 0] - v0 * times) - B_E * (free[:, 1] - v0)
    gain = -K_E * r_u - B_E * r_v  # F = f0 + gain·w
    diff = (np.eye(n) - np.eye(n, k=-1)) / lengths[:, None]
    first = np.zeros(n)
    first[0] = last / lengths[0]
    eye, zero = np.eye(n), np.zeros((n, n))
    w_of = np.hstack([eye, zero, zero])
    h = 2.0 * (gain.T @ gain + params.acceleration_cost**2 * diff.T @ diff)
    hess = np.zeros((3 * n, 3 * n))
    hess[:n, :n] = h
    lin = np.concatenate(
        [
            2.0 * gain.T @ (f0 - target) - 2.0 * params.acceleration_cost**2 * diff.T @ first,
            np.full(2 * n, params.slack_cost),
        ]
    )
    const = np.sum((f0 - target) ** 2) + params.acceleration_cost**2 * np.sum(first**2)

    def cost(x):
        return 0.5 * x @ hess @ x + lin @ x + const

    change = np.hstack([eye - np.eye(n, k=-1), zero, zero])
    shift = np.zeros(n)
    shift[0] = last
    constraints = [
        LinearConstraint(w_of, -vlim, vlim),
        LinearConstraint(change, shift - alim * lengths, shift + alim * lengths),
        LinearConstraint(np.hstack([r_u, zero, zero]), lo - u0 - free[:, 0], hi - u0 - free[:, 0]),
        LinearConstraint(np.hstack([gain, eye, zero]), params.min_force - f0, np.inf),
        LinearConstraint(np.hstack([-gain, zero, eye]), f0 - target - params.force_band, np.inf),
        LinearConstraint(np.hstack([gain, zero, eye]), target - f0 - params.force_band, np.inf),
        LinearConstraint(np.hstack([zero, eye, zero]), 0, np.inf),
        LinearConstraint(np.hstack([zero, zero, eye]), 0, np.inf),
    ]
    best = minimize(
        cost,
        np.concatenate([np.full(n, last), np.ones(2 * n)]),
        jac=lambda x: hess @ x + lin,
        hess=lambda x: hess,
        constraints=constraints,
        method="trust-constr",
        options={"maxiter": 20000, "gtol": 1e-12, "xtol": 1e-14},
    )
    return best.x[:n], cost(best.x)


@pytest.mark.parametrize("case", ["free", "band and velocity limit", "stroke", "acceleration limit, no stroke"])
def test_the_program_is_the_plan_an_independent_solver_finds(case):
    target, last, v0, u0 = 600.0, np.array([0.05, 0.0]), np.array([0.05, 0.0]), np.array([-0.6, -0.6])
    times = node_times(0.001, 0.06, 0.01)
    limits = (1.0, 200.0, -1.2, -0.4, 0.001)
    # the force the ground alone would give (before the foot's own motion): rising, and oscillating
    ground = np.stack([600.0 + 2e4 * times, 600.0 + 800.0 * np.sin(40 * times)])
    if case == "band and velocity limit":
        ground, limits = np.stack([600.0 + 3e5 * times, 600.0 - 4e4 * times]), (0.2, 200.0, -1.2, -0.4, 0.001)
    if case == "stroke":
        u0 = np.array([-0.4005, -1.1995])
        ground = np.stack([600.0 + 5e4 * times, 600.0 - 5e4 * times])
    if case == "acceleration limit, no stroke":
        ground, limits = np.stack([600.0 + 2e5 * times, 600.0 - 2e5 * times]), (1.0, 5.0, -np.inf, np.inf, 0.001)
    layout, params = _program(limits)
    phi = ground - layout.force_v * v0[:, None]  # the layout's φ: the foot's present velocity included
    plan = _solve_osqp(layout, *layout.vectors(phi, target, last, v0, u0))
    active = False
    for leg in range(2):
        w = plan[leg, : layout.N]
        ref, ref_cost = _reference_plan(params, times, ground[leg], target, last[leg], v0[leg], u0[leg], limits)
        force = phi[leg] - layout.force_rows @ w
        change = np.diff(np.concatenate([[last[leg]], w])) / layout.lengths
        over = np.maximum(params.min_force - force, 0) + np.maximum(np.abs(force - target) - params.force_band, 0)
        cost = np.sum((force - target) ** 2) + params.acceleration_cost**2 * np.sum(change**2)
        cost += params.slack_cost * np.sum(over)
        assert cost == pytest.approx(ref_cost, rel=1e-4), leg
        assert w == pytest.approx(ref, abs=1e-3), leg
        assert np.all(np.abs(w) <= limits[0] + 1e-6)
        pos = u0[leg] + v0[leg] * times + layout.pos_w @ w + layout.pos_v * v0[leg]
        assert np.all((pos >= limits[2] - 1e-6) & (pos <= limits[3] + 1e-6)), leg
        active |= bool(
            np.any(np.abs(w) > limits[0] - 1e-4)
            or np.any(over > 1e-3)
            or np.any(np.abs(pos - limits[2]) < 1e-4)
            or np.any(np.abs(pos - limits[3]) < 1e-4)
        )
    assert active == (case != "free")  # each constrained case binds a constraint


def test_without_osqp_it_is_refused_in_one_line(monkeypatch):
    import builtins

    real = builtins.__import__

    def no_osqp(name, *args, **kwargs):
        if name == "osqp":
            raise ImportError("No module named 'osqp'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_osqp)
    with pytest.raises(ConfigError, match=r"needs OSQP: pip install 'vtfic\[mpc\]'"):
        preview_mpc._osqp()


def _run(speed, sets):
    return run_scenario(load_scenario("single-slope", [f"speed={speed}", *sets]))


@pytest.mark.parametrize("speed", [1.0, 2.0])
def test_on_the_reduced_robot_it_beats_recommended_and_the_paper_with_the_default_sensor(speed):
    mpc = _run(speed, ["control.controller=preview-mpc", "sensors.preview.enabled=true"])
    rec = _run(speed, ["control.preset=recommended"])
    paper = reference.TABLE2[speed]["vtfic"]
    for k, phase in enumerate(("upslope", "downslope")):
        ours = mpc.metrics.dev_f["RM"][phase]
        assert ours < paper[1 + k], phase
        assert ours < 0.8 * rec.metrics.dev_f["RM"][phase], phase
    diag = mpc.result.diagnostics
    assert np.all(diag["solved"] == 1.0)
    assert np.all(diag["preview_used"] == 0.0)  # the default sensor's map is too noisy to read: a reactive plan
    # every wheel keeps a contact force above the plan's minimum, and the guard never had to act
    assert np.min(mpc.result.signals["F_e"]) >= PreviewMPC.Params().min_force  # measured: 501, 278 N
    assert mpc.metrics.guard_trips == 0


#: the clean sensor of the preview experiment, as --set items
CLEAN = [f"{key}={value}" for key, value in CLEAN_SENSOR.items()]


def test_with_a_clean_map_the_legs_read_it_and_do_better_than_planning_on_flat_ground():
    sets = ["control.controller=preview-mpc", "sensors.preview.enabled=true"]
    clean, default = _run(2.0, sets + CLEAN), _run(2.0, sets)
    rm = clean.result.leg_names.index("RM")
    assert np.mean(clean.result.diagnostics["preview_used"][:, rm]) > 0.5  # measured: 0.87
    for phase in ("upslope", "downslope"):  # measured: 53.4 / 50.4 against 79.5 / 84.7
        assert clean.metrics.dev_f["RM"][phase] < 0.8 * default.metrics.dev_f["RM"][phase], phase


def test_on_the_single_leg_its_model_counts_the_ground_s_mass_and_the_loop_is_stable():
    """The single leg's P1 contact has m^e = 66.7 kg: a change of command changes the force by m^e·Δw/T, 17
    times b^e·Δw; a model without it rang and diverged (2529 N of dev_f)."""
    mpc = _run(1.0, ["plant.kind=leg", "control.controller=preview-mpc"])
    ic = _run(1.0, ["plant.kind=leg", "control.preset=ic"])
    paper = reference.TABLE2[1.0]["vtfic"]
    for k, phase in enumerate(("upslope", "downslope")):  # measured: 34.6 / 38.1; IC 427.9 / 541.9
        assert mpc.metrics.dev_f["RM"][phase] < paper[1 + k], phase
        assert mpc.metrics.dev_f["RM"][phase] < 0.2 * ic.metrics.dev_f["RM"][phase], phase
    assert np.all(mpc.result.diagnostics["solved"] == 1.0)


def test_a_foot_beyond_its_stroke_is_not_asked_the_impossible():
    """The stroke narrowed so that every foot starts beyond it: the stroke's bounds admit holding the last
    command, so every program is solved and every command stays within the limits (an infeasible program once
    returned 2·10⁹ m/s and poisoned every later one)."""
    run = _run(1.0, ["control.controller=preview-mpc", "control.options.safety.stroke=[-0.86,-0.74]"])
    diag, signals = run.result.diagnostics, run.result.signals
    assert run.result.failure is None and len(run.result.time) > 2000
    assert np.mean(diag["solved"][:, 0]) > 0.99  # measured: 0.999
    assert np.all(np.isfinite(signals["cmd_velocity"])) and np.max(np.abs(signals["cmd_velocity"])) <= 1.0


def test_an_estimator_without_a_disturbance_estimator_is_refused_in_one_line():
    r = _run(1.0, ["control.controller=preview-mpc", "control.options.estimator=ic"])
    assert r.result.failure is not None and "FDFE) is off" in r.result.failure["message"]


@pytest.mark.xdist_group("udp-lockstep")  # with tests/test_hw_lockstep.py's lockstep runs, one at a time
def test_it_drives_the_fake_hardware_as_it_drives_the_simulation():
    """Over UDP in lockstep with the fake robot (the wire's float32 values, the host's own loop), its run
    is the simulation's to within the wire's rounding, and still below the paper's printed figures."""
    sc = scenario("single-slope").replace({"plant.kind": "hexapod", "control.preset": "preview-mpc"})
    hw = lockstep_run(sc)
    sim = run_scenario(sc)
    assert hw.metrics.link["lost"] == 0 and hw.result.failure is None and hw.result.stopped is None
    assert np.all(hw.result.diagnostics["solved"] == 1.0)
    paper = reference.TABLE2[1.0]["vtfic"]
    for k, phase in enumerate(("upslope", "downslope")):
        ours, theirs = hw.metrics.dev_f["RM"][phase], sim.metrics.dev_f["RM"][phase]
        assert ours == pytest.approx(theirs, rel=0.05), phase  # measured: 19.9 / 19.5 against 20.2 / 19.2
        assert ours < paper[1 + k], phase
