"""The forward terrain sensor and the terrain map (issue 23, items 1–2), each against an independent oracle:
ranges against a brute-force march along the beam, the noise against its model's σ(d), the timing
against the stamps, the map's wheel-centre path against `WheelCentrePath` from the true terrain."""

import math

import numpy as np
import pytest

from vtfic.control.terrain_map import TerrainMap
from vtfic.interfaces import Measurement, leg_positions
from vtfic.sensors.preview import PreviewSensor, PreviewSensorSpec, ScanGeometry, body_to_world
from vtfic.sim.scenario import load_scenario
from vtfic.terrain.field import Feature, TrackTerrain, WheelCentrePath
from vtfic.terrain.profiles import ridge
from vtfic.terrain.raycast import TerrainCaster
from vtfic.validation import ConfigError

HIP = 1.0  # [m] the hip plane above level ground (leg length 0.8 + wheel 0.2)
RADIUS = 0.2


def _ridge_terrain(height=0.12):
    """A 12 cm ridge across every track from x = 3 to 5 m."""
    return TrackTerrain(features=(Feature(ridge(3.0, 2.0, height, 0.3, 0.3), 0.0, 10.0),))


def _tracks():
    return np.unique(leg_positions(1.2)[1])


def _brute_range(terrain, y, origin, direction, reach=4.0, step=2e-5):
    """The first s where the beam is at or below the track's ground, by a fine march (the oracle)."""
    s = np.arange(0.0, reach, step)
    x = origin[0] + s * direction[0]
    z = origin[2] + s * direction[2]
    below = z <= terrain.height(x, np.full_like(x, y))
    return s[np.argmax(below)] if below.any() else np.inf


@pytest.mark.parametrize("x_body", [1.0, 2.3, 3.6, 4.4])
def test_cast_ranges_match_a_brute_force_march_occlusion_included(x_body):
    terrain, ys = _ridge_terrain(), _tracks()
    spec = PreviewSensorSpec(enabled=True)
    geo = ScanGeometry.of(spec, ys, HIP)
    caster = TerrainCaster(terrain, ys, (-2.0, 10.0), 4.0)
    rot = body_to_world(0.03, -0.02)
    origin = np.array([x_body, 0.0, HIP]) + rot @ geo.origin
    dirs = geo.directions @ rot.T
    got = caster(origin, dirs)
    for t in range(len(ys)):
        for k in range(0, spec.beams, 5):
            want = _brute_range(terrain, ys[t], origin, dirs[t, k])
            assert got[t, k] == pytest.approx(want, abs=5e-5), (t, k)


def test_a_crest_hides_the_ground_behind_it():
    """A steep 30 cm ridge (faces of slope 1) seen from 1 m before it: its front face returns, and the ground
    in its shadow (from the apex at x = 3.3 m to where the line of sight over it lands, x ≈ 3.69 m) does not."""
    terrain = TrackTerrain(features=(Feature(ridge(3.0, 0.6, 0.3, 0.05, 0.05), 0.0, 10.0),))
    ys = _tracks()
    spec = PreviewSensorSpec(enabled=True, pitch=45.0, field_of_view=40.0, beams=96, range_max=8.0)
    geo = ScanGeometry.of(spec, ys, HIP)
    caster = TerrainCaster(terrain, ys, (-2.0, 10.0), 10.0)
    origin = np.array([1.2, 0.0, HIP]) + geo.origin
    rng = caster(origin, geo.directions)
    hit_x = origin[0] + rng * geo.directions[..., 0]
    assert np.any((hit_x > 3.0) & (hit_x < 3.3))  # the front face
    assert not np.any((hit_x > 3.36) & (hit_x < 3.66))  # its shadow
    assert np.any(hit_x > 3.85)  # the ground beyond the shadow


def test_noise_follows_its_model_and_dropout_its_rate():
    ys = _tracks()
    spec = PreviewSensorSpec(enabled=True, beams=64, dropout=0.1, bias_std_mm=0.0, lateral_noise=0.0)
    geo = ScanGeometry.of(spec, ys, HIP)
    flat = TrackTerrain()
    caster = TerrainCaster(flat, ys, (-2.0, 10.0), 4.0)
    sensor = PreviewSensor(spec, geo, caster, np.random.default_rng(1))
    origin = geo.origin + np.array([0.0, 0.0, HIP])
    true = caster(origin, geo.directions)
    depth = true * (geo.directions @ geo.axis)
    errors, lost = [], []
    for _ in range(400):
        scan = sensor.scan(0.0, np.array([0.0, 0.0, HIP]), 0.0, 0.0)
        measured = np.linalg.norm(scan.points - geo.origin, axis=-1)
        errors.append(measured - true)
        lost.append(~np.isfinite(measured))
    errors, lost = np.array(errors), np.array(lost)
    assert lost.mean() == pytest.approx(0.1, abs=0.01)
    # per beam the empirical σ within 12 % of σ(d) (400 draws less dropouts: ≈ 7 % standard error)
    sigma = np.nanstd(np.where(lost, np.nan, errors), axis=0)
    np.testing.assert_allclose(sigma, spec.noise_std(depth), rtol=0.12)
    # the model grows with distance: the farthest beam is noisier than the nearest
    assert spec.noise_std(depth).max() > 1.5 * spec.noise_std(depth).min()


def test_scans_are_taken_at_the_rate_and_delivered_after_the_latency():
    ys = _tracks()
    spec = PreviewSensorSpec(enabled=True, rate_hz=50.0, latency_ms=30.0, approach=False)
    geo = ScanGeometry.of(spec, ys, HIP)
    caster = TerrainCaster(TrackTerrain(), ys, (-2.0, 10.0), 4.0)
    sensor = PreviewSensor(spec, geo, caster, np.random.default_rng(0))
    delivered = []
    for k in range(200):
        t = k * 1e-3
        for scan in sensor.poll(t, np.array([t, 0.0, HIP]), 0.0, 0.0, 1.0):
            delivered.append((t, scan.time))
    stamps = [s for _, s in delivered]
    np.testing.assert_allclose(stamps, [0.0, 0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.14, 0.16], atol=1e-9)
    for t, stamp in delivered:
        assert t - stamp == pytest.approx(0.030, abs=1e-9)
    # with the approach (the default), the first poll also delivers the scans of the drive before t = 0:
    # every 20 ms over the last max_age, those older than the latency
    sensor = PreviewSensor(spec.replace(approach=True), geo, caster, np.random.default_rng(0))
    first = sensor.poll(0.0, np.array([0.0, 0.0, HIP]), 0.0, 0.0, 1.0)
    np.testing.assert_allclose([s.time for s in first], -np.arange(100, 1, -1) * 0.02, atol=1e-9)


def _drive(spec, terrain, speed=1.0, seconds=2.5, x0=0.0, seed=0, true_speed=None):
    """Drive a level body at constant speed over ``terrain``; the map fed what the robot measures."""
    ys = _tracks()
    px, py = leg_positions(1.2)
    geo = ScanGeometry.of(spec, ys, HIP)
    caster = TerrainCaster(terrain, ys, (-2.0, 12.0), spec.range_max * 1.5)
    sensor = PreviewSensor(spec, geo, caster, np.random.default_rng(seed))
    track = np.array([int(np.argmin(np.abs(ys - y))) for y in py])
    tmap = TerrainMap(spec, geo, px, track, RADIUS, 1e-3)
    true_speed = speed if true_speed is None else true_speed
    n = int(round(seconds / 1e-3))
    for k in range(n + 1):
        t = k * 1e-3
        xb = x0 + true_speed * t
        m = Measurement(
            force=np.zeros(6),
            foot_height=np.zeros(6),
            foot_velocity=np.zeros(6),
            speed=speed,
            time=t,
            body_height=HIP,
            pitch=0.0,
            roll=0.0,
            scans=sensor.poll(t, np.array([xb, 0.0, HIP]), 0.0, 0.0, true_speed),
        )
        if k == 0:
            tmap.reset(m)
        else:
            tmap.update(m)
    return tmap, xb, px, py, n * 1e-3


def _truth(terrain, xb, px, py, offsets):
    path = WheelCentrePath(terrain, py, RADIUS, (xb - 1.0, xb + 1.5), dx=5e-4)
    return np.array([np.interp(xb + px[j] + offsets, path.x, path.centre[j]) for j in range(6)])


def test_the_map_gives_each_leg_its_wheel_centre_path():
    """Noise-free and slip-free, the map's path ahead of each hub is the true wheel-centre path (from the
    terrain itself) to within the cell's discretisation; every leg's preview is valid."""
    terrain = _ridge_terrain()
    spec = PreviewSensorSpec(
        enabled=True, noise_a_mm=0.0, noise_b_mm=0.0, lateral_noise=0.0, dropout=0.0, bias_std_mm=0.0,
        odometry_slip=0.0, cell=0.01, beams=128,
    )
    spec = spec.replace(noise_a_mm=1e-3)  # a tiny σ: the cells' weights stay finite
    tmap, xb, px, py, t = _drive(spec, terrain, x0=2.0)
    view = tmap.preview(t)
    assert view.valid.all()
    # c(x), the wheel's lowest point (its hub less r), in the odometry frame (x̂ = x − 2 m without slip)
    np.testing.assert_allclose(view.height, _truth(terrain, xb, px, py, view.offsets), atol=2e-3)


def test_noise_and_slip_degrade_the_map_as_modelled():
    terrain = _ridge_terrain()
    base = dict(enabled=True, dropout=0.0, bias_std_mm=0.0)
    clean_slip = PreviewSensorSpec(**base, noise_a_mm=1e-3, noise_b_mm=0.0, lateral_noise=0.0, odometry_slip=0.0)
    noisy = PreviewSensorSpec(**base, odometry_slip=0.0)
    slipping = PreviewSensorSpec(**base, noise_a_mm=1e-3, noise_b_mm=0.0, lateral_noise=0.0, odometry_slip=0.05)

    def error(spec):
        tmap, xb, px, py, t = _drive(spec, terrain, x0=2.0)
        view = tmap.preview(t)
        return np.nanmax(np.abs(view.height - _truth(terrain, xb, px, py, view.offsets)))

    e_clean, e_noisy, e_slip = error(clean_slip), error(noisy), error(slipping)
    assert e_clean < 1e-3  # the cells' discretisation
    # the default sensor (σ ≈ 3–6 mm per return over the scanned range): each cell averages several returns,
    # so the path errs by a fraction of one return's σ, and well above the noise-free map
    assert 1e-3 < e_noisy < 0.01
    # 5 % slip mis-registers ground seen 1–2 m earlier by 5–10 cm: on the ridge's 12 % slopes, ~1 cm of height
    assert e_slip > 5e-3


def test_the_map_forgets_what_it_has_not_seen_lately():
    terrain = _ridge_terrain()
    spec = PreviewSensorSpec(enabled=True, max_age=0.05, rate_hz=10.0)
    tmap, *_rest, t = _drive(spec, terrain, seconds=0.45)
    # at 10 Hz the last scan is up to 0.1 s old: with max_age 0.05 s most of the map is stale at times
    ages = tmap.preview(t + 0.08).age
    assert np.all(tmap.preview(t + 0.08).valid == (ages <= 0.05))
    assert not tmap.preview(t + 0.08).valid.any()


def test_bad_sensor_settings_are_refused_in_one_line():
    with pytest.raises(ConfigError) as err:
        load_scenario("single-slope", ["sensors.preview.rate_hz=-5"])
    line = str(err.value)
    assert "sensors.preview.rate_hz" in line and "-5" in line and "Hz" in line and "\n" not in line.strip()
    with pytest.raises(ConfigError, match="sensors.preview.pitch"):
        load_scenario("single-slope", ["sensors.preview.pitch=95"])
    assert math.isfinite(PreviewSensorSpec().noise_std(1.0))


@pytest.mark.mujoco
def test_on_mujoco_the_map_is_the_scene_s_wheel_centre_path():
    """The sensor on the MuJoCo robot casts against the scene (mj_multiRay): driven over the single slope, the
    map under RM matches the wheel-centre path of the true profile to within the scene's own approximation of
    it (the slope's fillets are boxes there: about a millimetre)."""
    from vtfic.interfaces import Command
    from vtfic.sim.scenario import build, plant_facts

    sc = load_scenario("single-slope", [
        "sensors.preview.enabled=true", "speed=2.0", "sensors.preview.noise_a_mm=0.001",
        "sensors.preview.noise_b_mm=0", "sensors.preview.lateral_noise=0", "sensors.preview.dropout=0",
        "sensors.preview.bias_std_mm=0", "sensors.preview.odometry_slip=0"])
    built = build(sc, "mujoco")
    plant = built.plant
    facts = plant_facts(built.resolved, plant)
    geo = facts.scan_geometry
    track = np.array([int(np.argmin(np.abs(geo.track_y - y))) for y in facts.leg_y])
    tmap = TerrainMap(facts.preview, geo, facts.leg_x, track, facts.contact_radius, 1e-3, facts.hip_height)
    m = plant.reset()
    tmap.reset(m)
    hold = Command(np.zeros(6), np.zeros(6), np.zeros(6))
    for _ in range(300):  # 0.3 s: RM's hub at 0.6 m, on the slope's foot
        m = plant.step(hold, 1e-3)
        tmap.update(m)
    view = tmap.preview(m.time)
    hub = plant.signals()["foot_x"]
    rm = 4
    path = WheelCentrePath(built.terrain, facts.leg_y, RADIUS, (0.0, 3.0), dx=5e-4)
    truth = np.interp(hub[rm] + view.offsets, path.x, path.centre[rm])
    assert view.valid[rm].all()
    # the map's x is the odometry's: x̂ = x − x_start, the true hub at x_start + x̂ + 0 (RM sits at x = 0)
    np.testing.assert_allclose(view.height[rm], truth, atol=2.5e-3)
    assert np.ptp(view.height[rm]) > 0.02  # on the slope, not flat ground
