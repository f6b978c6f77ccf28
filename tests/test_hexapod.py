"""Six-leg plant, attitude control, terrain library and the conformance suite over every plant (mujoco included)."""

import numpy as np
import pytest

from vtfic.control import Command, VTFICController, preset
from vtfic.interfaces import LEGS, leg_positions, track_y
from vtfic.plants.hexapod import GRAVITY, HexapodPlant
from vtfic.sim.api import run_scenario
from vtfic.sim.runner import simulate
from vtfic.sim.scenario import build, builtin_names, load_scenario
from vtfic.terrain import iso8608, paper_single_slope
from vtfic.terrain.field import Feature, TrackRoad, TrackTerrain
from vtfic.validation import ConfigError

MIRROR = [LEGS.index(n) for n in ("RF", "RM", "RH", "LH", "LM", "LF")]


def test_hexagon_geometry_matches_the_papers_distances():
    x, y = leg_positions(1.2)
    i = {n: k for k, n in enumerate(LEGS)}
    assert np.hypot(x[i["RF"]] - x[i["RH"]], y[i["RF"]] - y[i["RH"]]) == pytest.approx(1.2)
    assert y[i["LM"]] - y[i["RH"]] == pytest.approx(np.sqrt(3) * 1.2 / 2)
    assert track_y("RM") == pytest.approx(-np.sqrt(3) * 1.2 / 3)


@pytest.mark.slow
def test_robot_at_rest_settles_at_mg_over_6_and_level():
    """Start tilted (1.5° roll, −1° pitch) and under-loaded (500 N per leg): IC + attitude PI must level it."""
    m = 400.0
    plant = HexapodPlant(TrackTerrain(), 0.0, mass=m, initial_force=500.0,
                         initial_attitude=(np.radians(1.5), np.radians(-1.0)))
    ctl = VTFICController(preset("ic", target_force=m * GRAVITY / 6), (6,))
    r = simulate(plant, ctl, 20.0)
    np.testing.assert_allclose(r.signals["F_e"][-1], m * GRAVITY / 6, rtol=0.01)
    assert abs(np.degrees(r.body["roll"][-1])) < 0.02 and abs(np.degrees(r.body["pitch"][-1])) < 0.02


@pytest.mark.slow
def test_mirrored_terrain_gives_the_mirrored_response():
    terr = TrackTerrain(features=(Feature(paper_single_slope(), track_y("RM"), 0.3),), reference_y=track_y("RM"))
    out = []
    for t in (terr, terr.mirrored()):
        plant = HexapodPlant(t, 1.0, mass=6 * 600 / GRAVITY, initial_force=600.0)
        out.append(simulate(plant, VTFICController(preset("vtfic"), (6,)), 1.8))
    a, b = out
    np.testing.assert_allclose(a.signals["F_e"], b.signals["F_e"][:, MIRROR], rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(a.body["roll"], -b.body["roll"], atol=1e-9)
    np.testing.assert_allclose(a.body["pitch"], b.body["pitch"], atol=1e-9)
    assert np.max(np.abs(a.body["roll"])) > np.radians(0.1)  # the slope did roll the body


def test_single_slope_lies_under_rm_only():
    sc = load_scenario("single-slope")
    terr = build(sc).terrain
    ys = leg_positions(1.2)[1]
    x = np.linspace(0, 3, 3001)
    for leg, y in zip(LEGS, ys):
        h = terr.height(x, np.full_like(x, y))
        assert (h.max() > 0.099) == (leg == "RM")


def test_multi_slope_bumps_where_the_paper_says():
    terr = build(load_scenario("multi-slope")).terrain
    x = np.linspace(0, 4, 400001)
    for leg, meet, top, flat, height in (("RM", 0.4, 0.84, 1.28, 0.12), ("RF", 1.56, 2.0, 2.44, 0.07),
                                          ("LM", 2.38, 2.82, 3.26, 0.12)):
        h = terr.height(x, np.full_like(x, track_y(leg)))
        on = x[h > 1e-9]
        assert on[0] == pytest.approx(meet, abs=1e-4) and on[-1] == pytest.approx(flat, abs=1e-4)
        assert x[np.argmax(h)] == pytest.approx(top, abs=1e-3) and h.max() == pytest.approx(height, abs=1e-6)
    assert terr.height(x, np.full_like(x, track_y("LF"))).max() == 0.0


def test_muddy_road_is_seeded_soft_and_stony():
    a = build(load_scenario("muddy-road")).terrain
    b = build(load_scenario("muddy-road")).terrain
    c = build(load_scenario("muddy-road", ["seed=8"])).terrain
    x = np.linspace(0, 3.5, 3501)
    ya = [a.height(x, np.full_like(x, y)) for y in leg_positions(1.2)[1]]
    yb = [b.height(x, np.full_like(x, y)) for y in leg_positions(1.2)[1]]
    yc = [c.height(x, np.full_like(x, y)) for y in leg_positions(1.2)[1]]
    np.testing.assert_array_equal(ya, yb)
    assert not np.array_equal(ya, yc)
    assert 0.004 < np.max(ya) < 0.0301  # overlapping stones may stack
    assert a.ground.k_e == 2500.0 and a.ground.b_e == 2000.0
    assert [p.name for p in a.phases(0, 3.5)] == ["flat"]


@pytest.mark.parametrize("road_class", list(iso8608.CLASS_GD0))
def test_iso8608_psd_matches_the_class(road_class):
    """Welch PSD of a 1 km profile against G_d(n): mean log10 error within ±0.1 (×1.26) on 0.05–2 cycles/m,
    log-log slope −2 ± 0.15 (statistical scatter of one realisation, 64 averaged segments)."""
    x, z = iso8608.profile(road_class, 1000.0, 0.02, np.random.default_rng(3))
    n, p = iso8608.welch_psd(z, 0.02, segment=2048)
    band = (n > 0.05) & (n < 2.0)
    err = np.log10(p[band] / iso8608.target_psd(road_class, n[band]))
    assert abs(np.mean(err)) < 0.1
    assert np.polyfit(np.log10(n[band]), np.log10(p[band]), 1)[0] == pytest.approx(-2.0, abs=0.15)


def test_iso8608_tracks_are_laterally_correlated():
    x, tracks = iso8608.correlated_tracks("C", [0.35, -0.35, 0.69, -0.69], 1000.0, 0.02, np.random.default_rng(1),
                                          correlation_length=1.0)
    rho = np.corrcoef(tracks[0.35], tracks[-0.35])[0, 1]
    assert rho == pytest.approx(np.exp(-0.7), abs=0.1)
    assert np.std(tracks[0.69]) == pytest.approx(np.std(tracks[-0.35]), rel=0.25)


def test_a_road_s_height_and_slope_are_those_of_the_nearest_track_point_by_point():
    """The road's vectorised height and slope against the definition taken one point at a time: np.interp on
    the track nearest y (the first of equals: y = 0 lies midway between two), the grid interval's quotient."""
    x, tracks = iso8608.correlated_tracks("E", [-0.35, 0.35, 0.69], 60.0, 0.02, np.random.default_rng(4))
    road = TrackRoad(x, tracks)
    rng = np.random.default_rng(5)
    xs = np.concatenate([rng.uniform(-2.0, 62.0, 400), [x[0], x[-1], x[7]]])
    ys = np.concatenate([rng.choice([-0.4, 0.0, 0.3, 0.7, 2.0], 400), [0.0, 0.35, -0.35]])
    keys = list(tracks)
    dx = x[1] - x[0]
    for xi, yi, h, g in zip(xs, ys, road.height(xs, ys), road.slope(xs, ys)):
        z = tracks[min(keys, key=lambda k: abs(k - yi))]
        assert h == np.interp(xi, x, z)
        k = min(max(int((xi - x[0]) // dx), 0), len(x) - 2)
        assert g == (z[k + 1] - z[k]) / dx
    assert road.track(0.0) is tracks[-0.35] and road.height(1.0, 0.35).shape == ()


def test_weight_must_be_carried():
    with pytest.raises(ConfigError, match=r"Σ F\^d must equal m·g"):
        load_scenario("single-slope", ["plant.mass=400"])
    load_scenario("single-slope", [f"plant.mass={6 * 600 / GRAVITY!r}"])
    with pytest.raises(ConfigError, match="P1.*hexapod"):
        load_scenario("single-slope", ["plant.contact_model=P1"])


# -- conformance suite over both plants ------------------------------------------------------
PLANTS = ["leg", "hexapod", "mujoco"]


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("scenario", builtin_names())
def test_every_builtin_scenario_runs_on_every_plant(plant, scenario):
    sets = ["run.duration=0.6"] if load_scenario(scenario).run.duration else ["run.x_end=0.6", "run.x_start=0.0"]
    run = run_scenario(load_scenario(scenario, sets), plant=plant)
    n = 1 if plant == "leg" else 6
    assert run.result.signals["F_e"].shape[1] == n
    assert run.metrics.non_finite_commands == 0
    assert run.metrics.max_abs_cmd_velocity <= 1.0 + 1e-12
    assert np.all(run.result.signals["F_e"] >= 0)


@pytest.mark.parametrize("plant", PLANTS)
def test_plants_are_deterministic_and_seeded(plant):
    a = run_scenario(load_scenario("iso8608-road", ["run.x_end=1.0"]), plant=plant)
    b = run_scenario(load_scenario("iso8608-road", ["run.x_end=1.0"]), plant=plant)
    c = run_scenario(load_scenario("iso8608-road", ["run.x_end=1.0", "seed=2"]), plant=plant)
    np.testing.assert_array_equal(a.result.signals["F_e"], b.result.signals["F_e"])
    assert not np.array_equal(a.result.signals["F_e"], c.result.signals["F_e"])


@pytest.mark.parametrize("plant", PLANTS)
def test_measurements_do_not_alias_plant_state(plant):
    built = build(load_scenario("single-slope"), plant)
    p = built.plant
    m = p.reset()
    n = len(p.leg_names)
    cmd = Command(np.zeros(n), np.asarray(m.foot_height, float).copy(), np.zeros(n))
    m1 = p.step(cmd, 1e-3)
    saved = {k: np.array(getattr(m1, k), copy=True) for k in ("force", "foot_height", "foot_velocity")}
    for k in saved:
        getattr(m1, k)[...] = 1e9  # a caller scribbling on its measurement
    m2 = p.step(cmd, 1e-3)
    for k, v in saved.items():
        assert np.all(np.abs(np.asarray(getattr(m2, k)) - v) < 1.0), k
    sig = p.signals()
    sig["foot_x"][...] = -5
    assert np.all(p.signals()["foot_x"] > -1)


@pytest.mark.parametrize("plant", PLANTS)
def test_period_must_be_a_whole_multiple_of_the_plant_step(plant):
    built = build(load_scenario("flat"), plant)
    n = len(built.plant.leg_names)
    with pytest.raises(ConfigError, match="whole multiple"):
        built.plant.step(Command(np.zeros(n), np.zeros(n), np.zeros(n)), built.plant.dt * 2.5)
