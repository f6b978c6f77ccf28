"""The forward terrain sensor: a depth sensor on the body that looks at the ground ahead of the legs.

**Geometry.**  The sensor sits on the body at ``mount_x`` forward of its centre and ``mount_height`` above
the hip plane, its optical axis pitched ``pitch`` below the body's x axis.  It returns one column of
``beams`` points per leg track: beam k's depression below the body's x axis runs evenly over
``pitch ± field_of_view/2``, and its azimuth aims it at the track's y on level ground at the nominal pose
(`ScanGeometry`).  The track columns are what the legs need: the robot drives straight on its wheels, so a
leg only ever meets the ground of its own track.

**Timing.**  A scan is taken at every multiple of 1/``rate_hz`` from the body's true pose, and delivered
``latency_ms`` later with the time it was taken (a driver's stamp), so the map registers it by the
odometry of that time (`vtfic.control.terrain_map`).

**Errors** (`PreviewSensor.scan`), drawn from the run's seed:

- range noise along the beam, growing with the depth d (the distance along the optical axis):
  σ(d) = a + b·(d − d₀)².  The defaults a = 2.4 mm, b = 6.6 mm/m², d₀ = 0.77 m are those of a structured-light
  camera of the RealSense D435 kind, in the quadratic form of Nguyen, Izadi and Lovell, "Modeling Kinect
  sensor noise for improved 3D reconstruction and tracking" (3DIMPVT 2012), as the robot-centric elevation
  mapping of Fankhauser et al. (CLAWAR 2014; ANYbotics' elevation_mapping) uses it: 2.8 mm at 1 m, 12.4 mm
  at 2 m;
- lateral noise across the beam, σ_l = ``lateral_noise``·d (0.0022·d for that camera), in the beam's
  vertical plane (a lateral error along the track shifts the point in x; one across it is not seen by a
  map of the track);
- dropout: each return is lost with probability ``dropout`` (no value: NaN);
- a per-run bias of the heights, drawn once from N(0, ``bias_std_mm``²) (an extrinsic calibration error);
- returns outside [``range_min``, ``range_max``] along the beam are lost, as a depth camera loses them.

A plant supplies the true ranges along the beams by casting them against its own ground: the terrain
library on the reduced plants (`vtfic.terrain.raycast`), ``mj_multiRay`` on MuJoCo.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..validation import Params, field


class PreviewSensorSpec(Params):
    """The forward terrain sensor (scenario ``sensors.preview``), and the terrain map that fuses its scans.

    Defaults: a RealSense D435-type camera at the front of the body, 60 Hz, 30 ms latency."""

    enabled: bool = field(False, doc="mount the sensor (off: no scans, and no controller may read a preview)")
    rate_hz: float = field(60.0, unit="Hz", gt=0, le=1000, doc="scans per second")
    latency_ms: float = field(30.0, unit="ms", ge=0, le=2000, doc="from a scan's acquisition to its delivery")
    mount_x: float = field(0.8, unit="m", ge=-5, le=5, doc="forward of the body centre (body frame)")
    mount_height: float = field(0.3, unit="m", ge=0, le=5, doc="above the hip plane")
    pitch: float = field(60.0, unit="deg", gt=0, lt=90, doc="optical axis below the body's x axis")
    field_of_view: float = field(50.0, unit="deg", gt=0, lt=90, doc="vertical spread of each track's beams")
    beams: int = field(32, unit="", ge=2, le=512, doc="beams per leg track")
    range_min: float = field(0.3, unit="m", ge=0, le=20, doc="returns nearer than this along the beam are lost")
    range_max: float = field(2.5, unit="m", gt=0, le=20, doc="returns farther than this are lost")
    noise_a_mm: float = field(2.4, unit="mm", ge=0, le=1000, doc="σ(d) = a + b·(d − d₀)²: a")
    noise_b_mm: float = field(6.6, unit="mm/m²", ge=0, le=1000, doc="σ(d): b")
    noise_d0: float = field(0.77, unit="m", ge=0, le=20, doc="σ(d): d₀")
    lateral_noise: float = field(0.0022, unit="m/m", ge=0, le=1, doc="σ_l = this·d across the beam")
    dropout: float = field(0.02, unit="", ge=0, le=1, doc="probability that a return is lost")
    bias_std_mm: float = field(2.0, unit="mm", ge=0, le=1000, doc="per-run height bias ~ N(0, this²)")
    bias_mm: float = field(0.0, unit="mm", ge=-1000, le=1000, doc="a height bias added to the drawn one")
    # the map's side (the robot's computer), here because it must match the sensor it fuses
    cell: float = field(0.005, unit="m", gt=0, le=0.5, doc="terrain map cell along the track")
    map_behind: float = field(1.2, unit="m", gt=0, le=20, doc="map extent behind the body centre")
    map_ahead: float = field(3.0, unit="m", gt=0, le=50, doc="map extent ahead of the body centre")
    map_memory: float = field(
        0.2, unit="s", gt=0, le=60, doc="a cell's earlier returns fade with this time constant as new ones arrive"
    )
    innovation_gate: float = field(
        9.0, unit="", gt=0, le=1e6, doc="a scan whose mean normalised innovation² exceeds this is not fused"
    )
    innovation_floor_mm: float = field(
        1.0, unit="mm", ge=0, le=1000, doc="what a cell does not resolve, in the innovation's variance"
    )
    innovation_count: int = field(
        8, unit="", ge=1, le=100000, doc="returns into known cells of a track the test needs there"
    )
    max_age: float = field(2.0, unit="s", gt=0, le=60, doc="a cell older than this is not valid")
    max_std_mm: float = field(15.0, unit="mm", gt=0, le=1000, doc="a cell less certain than this is not valid")
    odometry_slip: float = field(
        0.01,
        unit="",
        ge=-0.5,
        le=0.5,
        doc="the map's odometry integrates the wheel speed × (1 + this): the wheels' unmodelled slip",
    )
    odometry_std: float = field(
        0.01,
        unit="",
        ge=0,
        le=0.5,
        doc="what the map believes of its odometry: σ of the slip, so ground seen d metres of travel ago is "
        "placed to within this·d (a controller's gate on the preview's registration)",
    )
    look_ahead: float = field(0.2, unit="m", gt=0, le=5, doc="the preview's extent ahead of each leg's hub")
    look_behind: float = field(0.1, unit="m", ge=0, le=5, doc="and behind it (a fit centred near the hub)")
    approach: bool = field(
        True,
        doc="a run starts at speed v0, so the robot has driven there: the sensor has the scans of a level, "
        "straight approach at v0 over the last max_age seconds (off: the map starts empty, and the ground the "
        "sensor cannot see from the first pose, under and behind it, stays unknown)",
    )

    def noise_std(self, depth: np.ndarray) -> np.ndarray:
        """σ(d) [m] of a range at depth ``depth`` [m] along the optical axis."""
        d = np.asarray(depth, float)
        return 1e-3 * (self.noise_a_mm + self.noise_b_mm * (d - self.noise_d0) ** 2)


@dataclass(frozen=True)
class ScanGeometry:
    """Each beam's direction in the body frame (x forward, y left, z up), for tracks at ``track_y`` [m].

    ``origin`` (3,) the sensor in the body frame [m]; ``directions`` (tracks, beams, 3) unit vectors;
    ``axis`` (3,) the optical axis (depth is the range times the cosine to it)."""

    origin: np.ndarray
    directions: np.ndarray
    axis: np.ndarray
    track_y: np.ndarray

    @staticmethod
    def of(spec: PreviewSensorSpec, track_y: np.ndarray, hip_height: float) -> ScanGeometry:
        """The beams of ``spec`` aimed at tracks ``track_y`` [m] on level ground ``hip_height`` [m] below the
        hip plane (the nominal leg length plus the wheel radius)."""
        track_y = np.asarray(track_y, float)
        origin = np.array([spec.mount_x, 0.0, spec.mount_height])
        drop = spec.mount_height + hip_height
        half = 0.5 * math.radians(spec.field_of_view)
        pitch = math.radians(spec.pitch)
        depression = np.linspace(pitch - half, pitch + half, spec.beams)
        ahead = drop / np.tan(depression)  # level-ground distance ahead of the mount
        d = np.empty((len(track_y), spec.beams, 3))
        d[..., 0] = ahead[None, :]
        d[..., 1] = track_y[:, None]
        d[..., 2] = -drop
        d /= np.linalg.norm(d, axis=2, keepdims=True)
        axis = np.array([math.cos(pitch), 0.0, -math.sin(pitch)])
        return ScanGeometry(origin, d, axis, track_y)


@dataclass(frozen=True)
class Scan:
    """One delivered scan: ``time`` [s] when it was taken (the driver's stamp), ``points`` (tracks, beams, 3)
    [m] in the body frame of that time, NaN where a return was lost."""

    time: float
    points: np.ndarray


#: a plant's ray caster: (origin (3,), directions (tracks, beams, 3), both in the world frame) → true
#: ranges (tracks, beams) [m] to the first hit, inf where a beam meets nothing within its reach
Caster = Callable[[np.ndarray, np.ndarray], np.ndarray]


def body_to_world(pitch: float, roll: float) -> np.ndarray:
    """The rotation (3, 3) of a body pitched ``pitch`` (nose up) and rolled ``roll`` (left side up) [rad]."""
    cb, sb, ca, sa = math.cos(pitch), math.sin(pitch), math.cos(roll), math.sin(roll)
    rot_pitch = np.array([[cb, 0.0, -sb], [0.0, 1.0, 0.0], [sb, 0.0, cb]])  # x forward tilts up
    rot_roll = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])  # y left tilts up
    return rot_pitch @ rot_roll


class PreviewSensor:
    """The sensor of ``spec`` with ``geometry``, taking its scans through a plant's ``caster``.

    `poll` each control period with the body's true pose; it returns the scans delivered since the last
    call.  The errors are drawn from ``rng`` (the run's seed).  ``approach_caster`` (default ``caster``) casts
    the approach's scans: on MuJoCo the terrain library, since the scene has the robot standing where the
    approach looks."""

    def __init__(
        self,
        spec: PreviewSensorSpec,
        geometry: ScanGeometry,
        caster: Caster,
        rng: np.random.Generator,
        approach_caster: Caster | None = None,
    ):
        if spec.range_min >= spec.range_max:
            raise ValueError(
                f"sensors.preview.range_min = {spec.range_min}: must be < range_max = {spec.range_max} [m]"
            )
        self.spec, self.geometry, self.caster, self.rng = spec, geometry, caster, rng
        # the approach's scans see the ground without the robot on it (MuJoCo's scene has the robot ahead)
        self.approach_caster = approach_caster or caster
        self.interval = 1.0 / spec.rate_hz
        self.latency = 1e-3 * spec.latency_ms
        self.reset()

    def reset(self) -> None:
        """A new run: no scan pending, a new bias drawn."""
        self.bias = 1e-3 * (self.spec.bias_mm + self.spec.bias_std_mm * self.rng.standard_normal())
        self.next_time = 0.0
        self.pending: deque[tuple[float, Scan]] = deque()
        self.taken = 0

    def approach(self, time: float, position: np.ndarray, speed: float, pitch: float, roll: float) -> None:
        """Queue the scans of the approach to the first pose (``spec.approach``): taken every 1/rate over the
        last ``max_age`` seconds before ``time`` [s] from poses ``speed`` [m/s] behind along x, at the first
        pose's height and attitude; `poll` then delivers those due."""
        if not self.spec.approach or speed <= 0:
            return
        count = int(math.floor(self.spec.max_age / self.interval))
        for k in range(count, 0, -1):
            t = time - k * self.interval
            where = np.asarray(position, float) - np.array([speed * (time - t), 0.0, 0.0])
            self.pending.append((t + self.latency, self.scan(t, where, pitch, roll, self.approach_caster)))

    def poll(self, time: float, position: np.ndarray, pitch: float, roll: float, speed: float) -> tuple[Scan, ...]:
        """Take the scans due at ``time`` [s] from the body's true pose (its centre's world ``position`` (3,)
        [m], ``pitch`` and ``roll`` [rad]) moving at ``speed`` [m/s]; return those whose delivery time has
        come, oldest first.  The first poll of a run queues its approach first (`approach`)."""
        if self.taken == 0:
            self.next_time = time
            self.approach(time, position, speed, pitch, roll)
        if time + 1e-12 >= self.next_time:
            self.pending.append((time + self.latency, self.scan(time, position, pitch, roll)))
            self.taken += 1
            self.next_time += self.interval * max(1, math.floor((time - self.next_time) / self.interval) + 1)
        out = []
        while self.pending and self.pending[0][0] <= time + 1e-12:
            out.append(self.pending.popleft()[1])
        return tuple(out)

    def scan(self, time: float, position: np.ndarray, pitch: float, roll: float, caster: Caster | None = None) -> Scan:
        """One scan from the true pose, with the sensor's errors (module docstring), cast by ``caster``
        (default the plant's)."""
        g, spec = self.geometry, self.spec
        rot = body_to_world(pitch, roll)
        origin = np.asarray(position, float) + rot @ g.origin
        true_range = (caster or self.caster)(origin, g.directions @ rot.T)
        depth = true_range * (g.directions @ g.axis)
        shape = true_range.shape
        with np.errstate(invalid="ignore"):
            measured = true_range + spec.noise_std(depth) * self.rng.standard_normal(shape)
            lost = ~np.isfinite(true_range) | (measured < spec.range_min) | (measured > spec.range_max)
        lost |= self.rng.random(shape) < spec.dropout
        # lateral noise: the point moves across the beam, in the beam's vertical plane (x, z)
        across = np.stack([g.directions[..., 2], np.zeros(shape), -g.directions[..., 0]], axis=-1)
        across /= np.maximum(np.linalg.norm(across, axis=-1, keepdims=True), 1e-12)
        shift = spec.lateral_noise * np.where(np.isfinite(depth), depth, 0.0) * self.rng.standard_normal(shape)
        points = g.origin + measured[..., None] * g.directions + shift[..., None] * across
        points[..., 2] += self.bias
        points[lost] = np.nan
        return Scan(time, points)
