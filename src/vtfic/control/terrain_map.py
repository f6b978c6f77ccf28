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
from typing import Any

import numpy as np

from ..interfaces import Measurement
from ..kernels import entry_point
from ..sensors.preview import PreviewSensorSpec, Scan, ScanGeometry, body_to_world
from .map_read import read


@dataclass(frozen=True)
class TerrainPreview:
    """The ground ahead of each leg, from the terrain map (`vtfic.control.api.Observation.preview`).

    ``offsets`` (K,) [m] ahead of each leg's hub (negative: behind it); ``height`` (n, K) [m] the
    wheel-centre path there (the wheel's lowest point: its hub less r), in the map's frame (heights as the
    robot measures them); ``std`` (n, K) [m] its uncertainty; ``age`` (n, K) [s] since the least recent
    cell under the wheel was seen; ``travel`` (n, K) [m] the odometry's distance since then (its registration
    error grows with it: ``spec.odometry_std``·travel); ``valid`` (n, K) whether every cell under the wheel
    is valid; ``newest`` [s] the stamp of the newest scan fused (−inf: none yet); ``repeated`` whether that
    scan repeated the one before it point for point (a frozen driver); ``rejected`` whether it failed the
    innovation test against the map and was left out."""

    offsets: np.ndarray
    height: np.ndarray
    std: np.ndarray
    age: np.ndarray
    travel: np.ndarray
    valid: np.ndarray
    newest: float = -np.inf
    repeated: bool = False
    rejected: bool = False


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
        self._history: deque[tuple[float, float, float, float, float]] = deque()
        keep = spec.latency_ms * 1e-3 + 2.0 / spec.rate_hz + 0.1
        self._history_length = int(math.ceil(keep / self.period)) + 2
        self.x = 0.0  # the body centre in the odometry frame [m]
        self.time = -np.inf
        self._first_speed = 0.0
        self._read: Any = None
        self.newest = -np.inf  # the stamp of the newest scan fused [s]
        self.repeated = False  # the newest scan repeated the one before, point for point
        self.rejected = False  # the newest scan failed the innovation test (`_inconsistent`)
        self._last_points: np.ndarray | None = None

    def reset(self, m: Measurement) -> None:
        """Start a run at ``m``: an empty map, the odometry at 0."""
        self.var[:] = np.inf
        self.stamp[:] = -np.inf
        self.key[:] = np.iinfo(np.int64).min
        self._history.clear()
        self.x, self.time = 0.0, float(m.time)
        self.newest, self.repeated, self.rejected, self._last_points = -np.inf, False, False, None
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

    def _inconsistent(self, height, info, track, slot, fresh) -> bool:
        """Whether a scan disagrees with the map it lands on (the innovation test; then it is not fused, and
        ``rejected`` says so): on any track, over its returns into cells already known (``innovation_count``
        at least), the mean of (z − mean)²/σ² above ``innovation_gate``, σ² the return's variance, the
        cell's, and ``innovation_floor_mm``² for what a cell does not resolve (the ground's slope within it,
        the odometry).  Per track, because a fault may show only where the ground is not flat, which may be
        one track's ground.  A biased, shifted or frozen sensor's scan fails it where the ground it lands on
        is known and not flat."""
        spec = self.spec
        known = ~fresh & np.isfinite(self.var[track, slot])
        t, sl = track[known], slot[known]
        var = 1.0 / info[known] + self.var[t, sl] + (1e-3 * spec.innovation_floor_mm) ** 2
        score = (height[known] - self.mean[t, sl]) ** 2 / var
        tracks = self.mean.shape[0]
        count = np.bincount(t, minlength=tracks)
        total = np.bincount(t, score, minlength=tracks)
        tested = count >= spec.innovation_count
        self.rejected = bool(np.any(total[tested] / count[tested] > spec.innovation_gate))
        return self.rejected

    def fuse(self, scan: Scan) -> None:
        """A scan's returns into their cells, registered by the odometry at ``scan.time``."""
        self.newest = max(self.newest, scan.time)
        # a driver that repeats itself: a real scan's noise never returns the same points twice
        self.repeated = self._last_points is not None and np.array_equal(scan.points, self._last_points, equal_nan=True)
        self._last_points = scan.points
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
        if self._inconsistent(wz[good], info, track, slot, fresh):
            return
        # a reused cell forgets the ground it held; then information-form fusion of every return
        self.var[track[fresh], slot[fresh]] = np.inf
        self.key[track, slot] = key
        prior_info = np.where(np.isfinite(self.var[track, slot]), 1.0 / self.var[track, slot], 0.0)
        # what a cell knows fades over map_memory: a sensor that changes (a bias, a shift) shows in the map
        # within that time, not diluted by every return the cell ever had
        prior_info *= np.exp(-np.maximum(scan.time - self.stamp[track, slot], 0.0) / self.spec.map_memory)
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
        """Each leg's path ahead of its hub at ``time`` [s] (module docstring; `read`)."""
        n, k = len(self.leg_x), len(self.offsets)
        height, std, age, travel = (np.empty((n, k)) for _ in range(4))
        valid = np.empty((n, k), dtype=np.bool_)
        spec = self.spec
        args = (
            self.mean,
            self.var,
            self.stamp,
            self.seen_at,
            self.key,
            self.cell,
            self.radius,
            self.x,
            self.leg_x,
            self.leg_track,
            self.offsets,
            float(time),
            spec.max_age,
            (1e-3 * spec.max_std_mm) ** 2,
            height,
            std,
            age,
            travel,
            valid,
        )
        if self._read is None:  # the compiled function for these types: no argument typing per call
            self._read = entry_point(read, args)
        self._read(*args)
        return TerrainPreview(self.offsets, height, std, age, travel, valid, self.newest, self.repeated, self.rejected)
