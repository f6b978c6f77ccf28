"""The MuJoCo backend (extra vtfic[mujoco], installed by scripts/setup-venv.sh); every test here is marked
``mujoco`` and skips with a reason where the extra is absent."""

import importlib.util

import numpy as np
import pytest

from vtfic.kinematics import StewartKinematics

pytestmark = [pytest.mark.mujoco,
              pytest.mark.skipif(importlib.util.find_spec("mujoco") is None,
                                 reason="MuJoCo is not installed (pip install 'vtfic[mujoco]')")]

KIN = StewartKinematics()
GEO = KIN.geometry

# -- the MuJoCo model -------------------------------------------------------------------------
from vtfic.control import Command, VTFICController, preset  # noqa: E402
from vtfic.mujoco.params import MujocoParams  # noqa: E402

if importlib.util.find_spec("mujoco") is not None:
    from vtfic.mujoco.engine import mujoco  # noqa: E402
    from vtfic.mujoco.plant import MujocoPlant, MujocoWarning  # noqa: E402
from vtfic.sim.api import run_scenario  # noqa: E402
from vtfic.sim.runner import simulate  # noqa: E402
from vtfic.sim.scenario import load_scenario  # noqa: E402
from vtfic.terrain.field import TrackTerrain  # noqa: E402

G = 9.80665
MASS = 6 * 600.0 / G

# pinned counts (src/vtfic/mujoco/README.md): bodies incl. world, joints, dofs, actuators, sensors, equalities, tendons
COUNTS = {"closed": dict(nbody=92, njnt=127, nv=144, nu=42, nsensor=83, neq=30, ntendon=0),
          "tendon": dict(nbody=20, njnt=37, nv=54, nu=42, nsensor=83, neq=0, ntendon=36)}


def _plant(legs="tendon", speed=0.0, terrain=None, **kw):
    return MujocoPlant(terrain or TrackTerrain(), speed, params=MujocoParams(legs=legs), mass=MASS, **kw)


@pytest.mark.parametrize("legs", ["closed", "tendon"])
def test_model_counts_are_pinned(legs):
    m = _plant(legs).model
    assert {k: int(getattr(m, k)) for k in COUNTS[legs]} == COUNTS[legs]
    assert m.body_subtreemass[1] == pytest.approx(MASS)


@pytest.mark.parametrize("legs", ["closed", "tendon"])
def test_kinematics_agree_with_mujocos_geometry(legs):
    """After 0.3 s of motion, the struts' lengths in MuJoCo equal the IK of the plate's MuJoCo pose."""
    pl = _plant(legs)
    pl.reset()
    v = np.array([0.05, -0.05, 0.03, -0.03, 0.04, 0.0])
    for _ in range(300):
        pl.step(Command(v, np.zeros(6), np.zeros(6)), 1e-3)
    d, lay = pl.data, pl.layout
    mujoco.mj_forward(pl.model, d)
    R_WB = d.xmat[lay.trunk].reshape(3, 3)
    hips = d.xpos[lay.trunk] + (R_WB @ np.column_stack([pl.px, pl.py, np.zeros(6)]).T).T
    R_LP = np.einsum("ji,ljk->lik", R_WB, d.xmat[lay.plate_bodies].reshape(6, 3, 3))
    p_LP = (d.xpos[lay.plate_bodies] - hips) @ R_WB
    sensed = pl._lengths()
    ik = KIN.inverse(R_LP, p_LP)
    tol = 1e-9 if legs == "tendon" else 2e-3   # closed: the slide differs from the strut by the closure error
    np.testing.assert_allclose(sensed, ik, atol=tol)
    assert np.ptp(p_LP[:, 2]) > 0.005                      # the legs did move differently


@pytest.mark.parametrize("legs", ["closed", "tendon"])
def test_standing_still_every_wheel_carries_a_sixth_of_the_weight(legs):
    """IC at rest on flat ground for 3 s: each wheel within 1 % of m·g/6, the body level within 0.05°."""
    pl = _plant(legs)
    ctl = VTFICController(preset("ic", target_force=600.0), (6,))
    r = simulate(pl, ctl, 3.0)
    f = r.signals["F_e"][-500:].mean(0)
    np.testing.assert_allclose(f, MASS * G / 6, rtol=0.01)
    assert f.sum() == pytest.approx(MASS * G, rel=0.002)
    assert np.degrees(np.max(np.abs(r.body["roll"]))) < 0.05 and np.degrees(np.max(np.abs(r.body["pitch"]))) < 0.05


def test_closed_chain_loop_closure_residual_stays_small():
    """Closed legs, IC at rest for 1 s: loop-closure residual below 0.5 mm mean and 2 mm max."""
    pl = _plant("closed")
    simulate(pl, VTFICController(preset("ic", target_force=600.0), (6,)), 1.0)
    stats = pl.closure_stats()
    assert 0 < stats["mean_m"] < 5e-4 and stats["max_m"] < 2e-3


@pytest.mark.parametrize("k_e,b_e", [(5000.0, 4000.0), (2500.0, 2000.0)])
def test_soft_ground_deflects_and_damps_like_the_reduced_contact(k_e, b_e):
    """Crossing the slope at 0.5 m/s, the sensed ground force equals k^e·δ + b^e·δ̇ + m_u·(g + δ̈-free)
    of the passive slide (δ its compression), i.e. the reduced plant's P2 law, within 3 % RMS."""
    sc = load_scenario("single-slope", ["speed=0.5", "run.x_end=1.6", f"plant.k_e={k_e}", f"plant.b_e={b_e}",
                                        f"control.options.fdfe.contact.k_e={k_e}",
                                        f"control.options.fdfe.contact.b_e={b_e}"])
    from vtfic.sim.scenario import build
    built = build(sc, "mujoco")
    pl = built.plant
    pl.reset()
    ctl = built.controller
    ctl.reset(pl._meas)
    lay, p = pl.layout, pl.params
    unsprung = (p.carrier_mass + p.wheel_mass) * G
    dof = pl.model.jnt_dofadr[[mujoco.mj_name2id(pl.model, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_ground")
                               for leg in pl.leg_names]]
    sensed, law = [], []
    meas = pl._meas
    for _ in range(int(built.resolved.duration / 1e-3)):
        # the sensor describes the state at the start of the step: record the law before stepping
        law.append(k_e * pl.data.qpos[lay.carrier_qpos] + b_e * pl.data.qvel[dof] + unsprung)
        meas = pl.step(ctl.step(meas, 600.0), 1e-3)
        sensed.append(meas.force)
    sensed, law = np.array(sensed[50:]), np.array(law[50:])
    contact = sensed > 50
    err = (sensed - law)[contact]
    assert np.sqrt(np.mean(err ** 2)) < 0.03 * 600.0
    assert np.mean(pl.data.qpos[lay.carrier_qpos]) == pytest.approx((600.0 - unsprung) / k_e, rel=0.15)


def test_any_mujoco_warning_fails_the_run():
    pl = _plant("tendon")
    pl.reset()
    pl.data.qvel[0] = np.nan       # MuJoCo warns (bad qvel) and resets the data
    with pytest.raises(MujocoWarning, match="mjWARN_BAD"):
        for _ in range(10):        # counters are checked every 10 periods
            pl.step(Command(np.zeros(6), np.zeros(6), np.zeros(6)), 1e-3)


def test_a_warning_in_the_last_periods_is_caught_at_close():
    pl = _plant("tendon")
    pl.reset()
    pl.step(Command(np.zeros(6), np.zeros(6), np.zeros(6)), 1e-3)
    pl.data.qvel[0] = np.nan
    pl.step(Command(np.zeros(6), np.zeros(6), np.zeros(6)), 1e-3)
    with pytest.raises(MujocoWarning, match="mjWARN_BAD"):
        pl.close()


@pytest.mark.slow
def test_cross_check_with_the_reduced_plant_on_flat_ground_and_the_single_slope():
    """Flat ground and the single slope at 0.5 m/s, IC and VTFIC, on both plants (the reduced one given
    MuJoCo's composite inertia) — tolerances and why:

    * static leg loads within 3 %: both carry m·g/6 through the same force law;
    * RM's dev_f on the up- and downslope within a factor 1.6 each way: MuJoCo has a real wheel
      rolling over the profile, leg inertia and a 1 ms sensor latency, the reduced plant a point foot;
    * peak roll within a factor 2; peak pitch below 1° (the reduced plant's foot moves at exactly v0
      and feels no slope reaction, MuJoCo's wheels drive the robot, so only MuJoCo pitches at all).
    """
    from vtfic.experiments.mujoco import cross_check
    res = cross_check(workers=1)
    for name, case in res.cases.items():
        assert case.static_load_rel_diff < 0.03, name
        if name.startswith("single-slope"):
            for phase in ("upslope", "downslope"):
                assert 1 / 1.6 < case.dev_f_ratio[phase] < 1.6, (name, phase, case.dev_f_ratio)
            h, j = case.hexapod, case.mujoco
            assert 0.5 < j.max_abs_roll_deg / h.max_abs_roll_deg < 2.0, name
            assert j.max_abs_pitch_deg < 1.0, name


@pytest.mark.slow
def test_video_is_rendered_offscreen(tmp_path):
    from vtfic.cli import main
    from click.testing import CliRunner
    video = tmp_path / "clip.mp4"
    res = CliRunner().invoke(main, ["run", "flat", "--plant", "mujoco", "--out", str(tmp_path / "run"),
                                    "--set", "run.x_end=0.4", "--video", str(video)])
    assert res.exit_code == 0, res.output
    import imageio.v2 as imageio
    frames = imageio.mimread(video)
    assert len(frames) >= 10 and frames[0].shape == (480, 640, 3)
    assert not list(tmp_path.glob("*.part*"))


def test_video_is_refused_on_a_plant_that_cannot_render(tmp_path):
    from vtfic.cli import main
    from click.testing import CliRunner
    res = CliRunner().invoke(main, ["run", "flat", "--out", str(tmp_path / "run"), "--set", "run.x_end=0.2",
                                    "--video", str(tmp_path / "x.mp4")])
    assert res.exit_code == 2 and "only the mujoco plant renders video" in res.output


@pytest.mark.parametrize("scenario,sets", [("single-slope", []), ("multi-slope", []), ("iso8608-road", [])])
def test_mujoco_ground_is_the_terrain_librarys(scenario, sets):
    """A ray cast down onto the MuJoCo ground finds the terrain library's height: boxes on features
    (within 1 mm, the 2 cm chords of the curved parts), the heightfield of a random road within 3 mm
    (its 0–1 rescaling undone; bilinear cells vs the road's own interpolation)."""
    from vtfic.sim.scenario import build
    built = build(load_scenario(scenario, sets + ["plant.kind=mujoco"]))
    pl, terr = built.plant, built.terrain
    m, d = pl.model, pl.data
    d.qpos[0] -= 10.0                                       # the robot out of the rays' way
    mujoco.mj_forward(m, d)
    wheel_group = np.array([1, 1, 1, 0, 1, 1], np.uint8)   # the wheels' collision shapes are group 3
    tol = 3e-3 if terr.road is not None else 1e-3
    geomid = np.zeros(1, np.int32)
    for y in pl.py[[1, 4, 5]]:
        for x in np.linspace(0.3, 3.0, 37):
            dist = mujoco.mj_ray(m, d, np.array([x, y, 2.0]), np.array([0.0, 0.0, -1.0]), wheel_group, 1, pl.layout.trunk,
                                 geomid)
            assert dist > 0, (x, y)
            assert 2.0 - dist == pytest.approx(float(terr.height(np.array(x), np.array(y))), abs=tol), (x, y)


def test_servo_bandwidths():
    """Foot-height response to a 2 mm sinusoid, robot standing: PD beyond 40 Hz, ADRC beyond its design
    bandwidth ω_c/2π = 15 Hz, both without a resonance above 1.5× (frequency response in the report)."""
    from vtfic.experiments.mujoco import servo_response
    freqs = (5.0, 15.0, 30.0, 40.0, 60.0, 80.0, 120.0)
    pd = servo_response("tendon", "pd", freqs)
    adrc = servo_response("tendon", "adrc", freqs)
    assert pd.bandwidth_hz is not None and pd.bandwidth_hz > 40.0
    assert adrc.bandwidth_hz is not None and adrc.bandwidth_hz > 15.0
    assert max(pd.gain) < 1.5 and max(adrc.gain) < 1.5


@pytest.mark.parametrize("scenario,sets", [("single-slope", ["speed=2.0"]), ("muddy-road", ["run.x_end=2.0"])])
def test_adrc_servo_holds_the_legs_like_the_pd_servo(scenario, sets):
    """The ADRC option on paper scenarios: no guard trips, RM's dev_f within 20 % of the PD servo's."""
    out = {}
    for servo in ("pd", "adrc"):
        r = run_scenario(load_scenario(scenario, sets + ["plant.kind=mujoco", f"plant.mujoco.servo.kind={servo}"]))
        out[servo] = r.metrics
    assert sum(out["adrc"].guard_trips_by_kind.values()) == 0
    for phase, v in out["pd"].dev_f["RM"].items():
        if v is not None and v > 20:
            assert out["adrc"].dev_f["RM"][phase] == pytest.approx(v, rel=0.2), phase


@pytest.mark.slow
def test_every_builtin_scenario_and_preset_runs_on_mujoco():
    """`--plant mujoco` takes every built-in scenario with every preset: 0.2 s each through the one runner,
    commands finite and within the velocity limit."""
    pytest.importorskip("mujoco")
    from vtfic.control import PRESET_OPTIONS
    from vtfic.sim.runner import simulate
    from vtfic.sim.scenario import build, builtin_names, load_scenario
    for name in builtin_names():
        for name_of_preset in PRESET_OPTIONS:
            b = build(load_scenario(name, [f"control.preset={name_of_preset}"]), "mujoco")
            res = simulate(b.plant, b.controller, 0.2, b.resolved.target)
            v = res.signals["cmd_velocity"]
            limit = b.controller.params.impedance.velocity_limit
            assert v.shape == (201, 6) and np.all(np.isfinite(v)), (name, name_of_preset)
            assert np.max(np.abs(v)) <= limit * (1 + 1e-12), (name, name_of_preset)
            assert np.all(np.isfinite(res.signals["F_e"])), (name, name_of_preset)


@pytest.mark.parametrize("check", [True, False])
def test_the_safety_layer_catches_the_paper_literal_preset_on_a_class_e_road(check):
    """``vtfic-paper`` on MuJoCo's class E road at 1 m/s (seed 2): its targets run away (1e9 N within a
    period).  The target check (``safety.target_limit``) hands each leg to IC's law in the period its target
    leaves ±10⁶ N, before the body moves, and the envelope has nothing to do.  Without the check the
    envelope must catch the body: it hands every leg to IC within milliseconds; with the failed law's leg
    velocities inherited, IC ran the legs into their stroke limits and the body reached 25°.  IC's law now
    starts at rest, and the peak stays below the 5° leaderboard mark (docs/redundancy.md)."""
    edits = ["plant.kind=mujoco", "control.preset=vtfic-paper", "terrain.road_class=E", "speed=1.0", "seed=2",
             "run.x_end=2.0"] + ([] if check else ["control.options.safety.target_limit=null"])
    run = run_scenario(load_scenario("iso8608-road", edits))
    m = run.metrics
    reasons = {e["reason"] for e in m.mode_changes}
    if check:
        assert reasons == {"target force implausible (beyond safety.target_limit)"} and m.monitor.envelope == 0
    else:
        assert m.monitor.envelope >= 1 and "target force implausible (beyond safety.target_limit)" not in reasons
    assert max(m.max_abs_pitch_deg, m.max_abs_roll_deg) < (1.0 if check else 5.0)
