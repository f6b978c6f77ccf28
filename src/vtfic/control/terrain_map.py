"""The terrain map: the forward sensor's scans fused into the ground ahead of each leg, on the robot's side.

**Shape: 1-D, one row of cells per leg track.**  The robot drives straight on its wheels, so a leg only
meets the ground of its own track (the front and hind legs of a side share one); the controllers need
that profile and its wheel-centre path, not a surface.  A row costs O(cells) to fuse and to read, where a
2.5-D grid at the same resolution costs O(cells²) for ground no wheel touches.  A robot that turns would
need the 2.5-D grid; these plants do not turn.

**Robot-centred and registered by odometry.**  Each row is a ring of cells of ``cell`` metres in the
odometry frame, covering ``map_behind`` … ``map_ahead`` about the body centre; a cell that the ring
reuses for new ground starts empty.  The frame's x is the wheel speed integrated with the slip error
``odometry_slip`` (x̂ += v·(1 + slip)·T); its heights are the body height, pitch and roll the robot
measures (its state estimate and IMU).  The true pose is never read.  A scan is registered with the
odometry of the time it was taken (its stamp), from a short history, so its latency costs freshness,
not registration; a scan of the approach before the run (``approach``) by a steady drive at the first
measurement's speed.

**Fusion.**  Each return is a height measurement of the cell it falls in, with the sensor's variance
σ(d)² (`vtfic.sensors.preview.PreviewSensorSpec.noise_std`); a cell keeps the variance-weighted mean of
its returns (a Kalman filter on a constant), its variance and the time of its last return.  A cell is
valid while its age is below ``max_age`` and its standard deviation below ``max_std_mm``.

**What a leg reads** (`TerrainMap.preview`): its wheel-centre path ahead of its hub, c(x) = max over the
profile within r of x of (height + √(r² − u²) − r), the profile (interpolated linearly between cell
centres) dilated by the wheel's disc (as
`vtfic.terrain.field.WheelCentrePath` computes it from the true terrain), at ``cell`` steps from the hub
from ``look_behind`` behind the hub to ``look_ahead`` ahead of it; each sample valid only when every cell
under the disc is.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..interfaces import Measurement
from ..sensors.preview import PreviewSensorSpec, Scan, ScanGeometry, body_to_world


@dataclass(frozen=True)
class TerrainPreview:
    """The ground ahead of each leg, from the terrain map (`vtfic.control.api.Observation.preview`).

    ``offsets`` (K,) [m] ahead of each leg's hub (negative: behind it); ``height`` (n, K) [m] the
    wheel-centre path there (the wheel's lowest point: its hub less r), in the map's frame (heights as the
    robot measures them); ``std`` (n, K) [m] its uncertainty; ``age`` (n, K) [s] since the least recent
    cell under the wheel was seen; ``travel`` (n, K) [m] the odometry's distance since then (its registration
    error grows with it: ``spec.odometry_std``·travel); ``valid`` (n, K) whether every cell under the wheel
    is valid."""

    offsets: np.ndarray
    height: np.ndarray
    std: np.ndarray
    age: np.ndarray
    travel: np.ndarray
    valid: np.ndarray


class TerrainMap:
    """The map of `spec`'s sensor with ``geometry``, for legs at body-frame ``leg_x`` [m] on tracks
    ``leg_track`` (indices into ``geometry.track_y``) with wheels of radius ``wheel_radius`` [m] (0: a point
    foot, which reads its own cell), run every ``period`` [s].  ``hip_height`` [m]: the body frame's height
    where the measurement gives none (the single leg's fixed hip)."""

    def __init__(
        self,
        spec: PreviewSensorSpec,
        geometry: ScanGeometry,
        leg_x: np.ndarray,
        leg_track: np.ndarray,
        wheel_radius: float,
        period: float,
        hip_height: float = 0.0,
    ):
        self.spec, self.geometry = spec, geometry
        self.leg_x, self.leg_track = np.asarray(leg_x, float), np.asarray(leg_track, np.int64)
        self.radius, self.period = float(wheel_radius), float(period)
        self.hip_height = float(hip_height)
        self.cell = spec.cell
        self.size = int(math.ceil((spec.map_behind + spec.map_ahead) / spec.cell)) + 1
        tracks = len(geometry.track_y)
        self.mean = np.zeros((tracks, self.size))
        self.var = np.full((tracks, self.size), np.inf)
        self.stamp = np.full((tracks, self.size), -np.inf)
        self.seen_at = np.zeros((tracks, self.size))  # the odometry x̂ when the cell's last return was fused
        self.key = np.full((tracks, self.size), np.iinfo(np.int64).min, dtype=np.int64)
        behind = math.floor(spec.look_behind / spec.cell + 1e-9)
        self.offsets = spec.cell * np.arange(-behind, math.floor(spec.look_ahead / spec.cell + 1e-9) + 1)
        reach = int(math.floor(self.radius / spec.cell)) + 1
        self._disc = np.arange(-reach, reach + 1)  # cells about a sample's own
        self._history: deque[tuple[float, float, float, float, float]] = deque()
        keep = spec.latency_ms * 1e-3 + 2.0 / spec.rate_hz + 0.1
        self._history_length = int(math.ceil(keep / self.period)) + 2
        self.x = 0.0  # the body centre in the odometry frame [m]
        self.time = -np.inf
        self._first_speed = 0.0

    def reset(self, m: Measurement) -> None:
        """Start a run at ``m``: an empty map, the odometry at 0."""
        self.var[:] = np.inf
        self.stamp[:] = -np.inf
        self.key[:] = np.iinfo(np.int64).min
        self._history.clear()
        self.x, self.time = 0.0, float(m.time)
        self._first_speed = float(np.mean(m.speed))
        self._remember(m)
        self._fuse_all(m)

    def _remember(self, m: Measurement) -> None:
        z = self.hip_height if m.body_height is None else float(m.body_height)
        pitch = 0.0 if m.pitch is None else float(m.pitch)
        roll = 0.0 if m.roll is None else float(m.roll)
        self._history.append((float(m.time), self.x, z, pitch, roll))
        while len(self._history) > self._history_length:
            self._history.popleft()

    def update(self, m: Measurement) -> None:
        """One control period: the odometry advanced to ``m.time``, then ``m``'s scans fused."""
        dt = float(m.time) - self.time
        if dt > 0:
            speed = float(np.mean(m.speed))
            self.x += speed * (1.0 + self.spec.odometry_slip) * dt
            self.time = float(m.time)
        self._remember(m)
        self._fuse_all(m)

    def _fuse_all(self, m: Measurement) -> None:
        for scan in m.scans:
            self.fuse(scan)

    def _pose_at(self, time: float) -> tuple[float, float, float, float]:
        """The odometry pose (x̂, z, pitch, roll) at ``time`` [s], interpolated in the history (its ends
        beyond it)."""
        h = self._history
        if time <= h[0][0]:  # the approach's scans: a steady, level drive at the first speed (spec.approach)
            t0, x0, z0, pitch0, roll0 = h[0]
            return x0 + self._first_speed * (1.0 + self.spec.odometry_slip) * (time - t0), z0, pitch0, roll0
        for (t0, *a), (t1, *b) in zip(h, list(h)[1:]):
            if t0 <= time <= t1:
                w = (time - t0) / (t1 - t0) if t1 > t0 else 0.0
                return tuple(p + w * (q - p) for p, q in zip(a, b))  # type: ignore[return-value]
        return h[-1][1:]

    def fuse(self, scan: Scan) -> None:
        """A scan's returns into their cells, registered by the odometry at ``scan.time``."""
        x, z, pitch, roll = self._pose_at(scan.time)
        pts = scan.points
        rel = pts - self.geometry.origin
        depth = rel @ self.geometry.axis
        world = pts @ body_to_world(pitch, roll).T
        wx, wz = world[..., 0] + x, world[..., 2] + z
        good = np.isfinite(wx) & np.isfinite(wz)
        lo, hi = self.x - self.spec.map_behind, self.x + self.spec.map_ahead
        good &= (wx >= lo) & (wx < hi)
        if not good.any():
            return
        track = np.broadcast_to(np.arange(pts.shape[0])[:, None], good.shape)[good]
        key = np.floor(wx[good] / self.cell).astype(np.int64)
        info = 1.0 / self.spec.noise_std(depth[good]) ** 2
        slot = key % self.size
        fresh = self.key[track, slot] != key
        # a reused cell forgets the ground it held; then information-form fusion of every return
        self.var[track[fresh], slot[fresh]] = np.inf
        self.key[track, slot] = key
        prior_info = np.where(np.isfinite(self.var[track, slot]), 1.0 / self.var[track, slot], 0.0)
        flat = track * self.size + slot
        cells, first = np.unique(flat, return_index=True)
        sum_info = np.bincount(flat, info, minlength=self.mean.size)[cells]
        sum_iz = np.bincount(flat, info * wz[good], minlength=self.mean.size)[cells]
        p_info = prior_info[first]
        mean = self.mean.reshape(-1)
        var = self.var.reshape(-1)
        prior_mean = np.where(p_info > 0, mean[cells], 0.0)
        total = p_info + sum_info
        mean[cells] = (p_info * prior_mean + sum_iz) / total
        var[cells] = 1.0 / total
        self.stamp.reshape(-1)[cells] = scan.time
        self.seen_at.reshape(-1)[cells] = x

    def preview(self, time: float) -> TerrainPreview:
        """Each leg's wheel-centre path ahead of its hub at ``time`` [s] (module docstring); for a point
        contact (a radius below half a cell), the profile itself, interpolated between cell centres."""
        spec, c = self.spec, self.cell
        xs = self.x + self.leg_x[:, None] + self.offsets[None, :]  # (n, K) sample x in the odometry frame
        track = self.leg_track[:, None, None]
        if self.radius < 0.5 * c:
            below = np.floor(xs / c - 0.5).astype(np.int64)
            keys = below[..., None] + np.arange(2)  # the two cell centres about each sample
            frac = xs / c - 0.5 - below
            weights = np.stack([1.0 - frac, frac], axis=-1)
        else:
            keys = np.floor(xs / c).astype(np.int64)[..., None] + self._disc  # (n, K, D)
        slot = keys % self.size
        seen = self.key[track, slot] == keys
        age = np.where(seen, time - self.stamp[track, slot], np.inf)
        travel = np.where(seen, self.x - self.seen_at[track, slot], np.inf)
        var = np.where(seen, self.var[track, slot], np.inf)
        ok = seen & (age <= spec.max_age) & (var <= (1e-3 * spec.max_std_mm) ** 2)
        mean = np.where(seen, self.mean[track, slot], np.nan)
        if self.radius < 0.5 * c:
            height = np.sum(weights * mean, axis=2)
            std = np.sqrt(np.sum(weights**2 * var, axis=2))
            valid = np.all(ok, axis=2)
            oldest, farthest = np.max(age, axis=2), np.max(travel, axis=2)
        else:
            # the disc over the profile interpolated linearly between cell centres, maximised exactly: at the
            # centres, and inside each segment where the rim's slope equals the segment's (a wheel on a
            # piecewise-linear profile touches a facet at u* = r·m/√(1 + m²)); a maximum over the centres
            # alone scallops the path by c²/8r, whose curvature a feed-forward would read as terrain
            r = self.radius
            u = (keys + 0.5) * c - xs[..., None]
            inside = np.abs(u) <= r
            known = inside & seen
            lift = np.sqrt(np.clip(r * r - u * u, 0.0, None)) - r
            rim = np.where(known, mean + lift, -np.inf)
            m = (mean[..., 1:] - mean[..., :-1]) / c  # each segment's slope
            touch = r * m / np.sqrt(1.0 + m * m)
            within = known[..., 1:] & known[..., :-1] & (touch >= u[..., :-1]) & (touch <= u[..., 1:])
            facet = mean[..., :-1] + m * (touch - u[..., :-1]) + np.sqrt(np.clip(r * r - touch**2, 0.0, None)) - r
            facet = np.where(within, facet, -np.inf)
            height = np.maximum(np.max(rim, axis=2), np.max(facet, axis=2))
            best = np.argmax(rim, axis=2)[..., None]
            std = np.sqrt(np.take_along_axis(var, best, axis=2)[..., 0])
            valid = np.all(ok | ~inside, axis=2)
            oldest = np.max(np.where(inside, age, -np.inf), axis=2)
            farthest = np.max(np.where(inside, travel, -np.inf), axis=2)
        height = np.where(valid, height, np.nan)
        return TerrainPreview(self.offsets, height, std, oldest, farthest, valid)
