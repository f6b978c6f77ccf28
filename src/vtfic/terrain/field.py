"""Terrain as a height field over (x, y): a base ground plus features that each lie on a lateral band.

Legs keep a constant lateral position y, so every query is "height and dh/dx at
(x_i, y_i)".  A feature is a 1-D `Profile` along x
applied on the band ``|y − y_c| ≤ width/2`` (sharp lateral edges: on the hexagon
a 0.3 m or 0.42 m wide feature lies under one track only, see
docs/equations.md §3).  The base ground is flat or a set of random road
profiles, one per track, interpolated on a grid (ISO 8608, `vtfic.terrain.iso8608`).

``ground`` optionally overrides the contact stiffness/damping (the muddy road).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .profiles import Phase, Profile


@dataclass(frozen=True)
class Feature:
    """A 1-D ``profile`` along x applied on the band |y − ``y_center``| ≤ ``width``/2 [m]; ``defines_phases`` is
    False for clutter (stones) that must not set a run's phases."""

    profile: Profile
    y_center: float  # [m]
    width: float  # [m]
    name: str = "feature"
    defines_phases: bool = True  # False for clutter such as stones

    def covers(self, y: np.ndarray) -> np.ndarray:
        """Whether each lateral position ``y`` [m] lies on the band (a bool array of y's shape)."""
        return np.abs(np.asarray(y, float) - self.y_center) <= 0.5 * self.width


@dataclass(frozen=True)
class TrackRoad:
    """Random base profiles, one per track y, sampled on a common x grid [m]."""

    x: np.ndarray
    tracks: dict[float, np.ndarray]  # y → heights on x

    def _nearest(self, y) -> tuple[list[np.ndarray], np.ndarray]:
        """The tracks' heights in key order, and the index of the track nearest each y (the first of equals)."""
        keys = np.array(list(self.tracks), float)
        return list(self.tracks.values()), np.argmin(np.abs(np.ravel(y)[:, None] - keys[None, :]), axis=1)

    def track(self, y: float) -> np.ndarray:
        """The heights on ``x`` of the track nearest ``y`` [m] (the first of equals, in the tracks' order)."""
        tracks, nearest = self._nearest(np.array([y], float))
        return tracks[int(nearest[0])]

    def height(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Road height [m] at each (x, y) [m], linearly interpolated on the track nearest y (constant beyond the
        grid's ends)."""
        xs, out = np.ravel(np.asarray(x, float)), np.empty(np.size(x))
        tracks, nearest = self._nearest(y)
        for k, z in enumerate(tracks):
            on = nearest == k
            out[on] = np.interp(xs[on], self.x, z)
        return out.reshape(np.shape(x))

    def slope(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Road slope dh/dx [-] at each (x, y) [m]: the difference quotient of the grid interval holding x on the
        track nearest y (the end interval's beyond the grid)."""
        dx = self.x[1] - self.x[0]
        xs, out = np.ravel(np.asarray(x, float)), np.empty(np.size(x))
        at = np.clip((xs - self.x[0]) // dx, 0, len(self.x) - 2).astype(np.int64)
        tracks, nearest = self._nearest(y)
        for k, z in enumerate(tracks):
            on = nearest == k
            out[on] = (z[at[on] + 1] - z[at[on]]) / dx
        return out.reshape(np.shape(x))

    def mirrored(self) -> TrackRoad:
        """The same road reflected left-to-right (track y → −y)."""
        return TrackRoad(self.x, {-y: z for y, z in self.tracks.items()})


@dataclass(frozen=True)
class Ground:
    """Contact parameters of soft ground (None: the plant's own)."""

    k_e: float | None = None  # [N/m]
    b_e: float | None = None  # [N·s/m]


@dataclass(frozen=True)
class TrackTerrain:
    """Terrain as a height field (module docstring): the ``road`` (None: flat at 0) plus every feature whose band
    covers y; ``ground`` the soft ground's contact parameters; phases from the features on the track ``reference_y``
    [m]."""

    features: tuple[Feature, ...] = ()
    road: TrackRoad | None = None
    ground: Ground = field(default_factory=Ground)
    reference_y: float = 0.0  # track whose features define the phases [m]

    def _sum(self, what: str, x, y) -> np.ndarray:
        """Base road plus every feature covering y, for one of height / slope / curvature."""
        x = np.asarray(x, float)
        y = np.broadcast_to(np.asarray(y, float), x.shape)
        road = self.road is not None and what != "curvature"  # the road's curvature is not modelled
        out = getattr(self.road, what)(x, y) if road else np.zeros(x.shape)
        for f in self.features:
            cov = f.covers(y)
            if np.any(cov):
                out = out + np.where(cov, getattr(f.profile, what)(x), 0.0)
        return out

    def height(self, x, y) -> np.ndarray:
        """h [m] at (x, y)."""
        return self._sum("height", x, y)

    def slope(self, x, y) -> np.ndarray:
        """dh/dx [-] at (x, y)."""
        return self._sum("slope", x, y)

    def curvature(self, x, y) -> np.ndarray:
        """d²h/dx² [1/m] (features only; the random road contributes none)."""
        return self._sum("curvature", x, y)

    def phases(self, x_start: float, x_end: float) -> list[Phase]:
        """Phases along the reference track (the first feature on it), else one 'flat' phase."""
        on_ref = [f for f in self.features if f.defines_phases and f.covers(np.array(self.reference_y))]
        if not on_ref:
            return [Phase("flat", x_start, x_end)]
        return on_ref[0].profile.phases(x_start, x_end)

    def mirrored(self) -> TrackTerrain:
        """The same terrain reflected left-to-right (y → −y)."""
        return replace(
            self,
            features=tuple(replace(f, y_center=-f.y_center) for f in self.features),
            road=None if self.road is None else self.road.mirrored(),
            reference_y=-self.reference_y,
        )


class LegSampler:
    """Fast height/slope/curvature under legs at fixed lateral positions (the plants' hot path)."""

    def __init__(self, terrain: TrackTerrain, ys: np.ndarray):
        self.ys = np.asarray(ys, float)
        self.features = [(f.profile, np.nonzero(f.covers(self.ys))[0]) for f in terrain.features]
        self.features = [(p, idx) for p, idx in self.features if idx.size]
        road = terrain.road
        if road is not None:
            self._x0 = float(road.x[0])
            self._dx = float(road.x[1] - road.x[0])
            self._z = np.array([road.track(y) for y in self.ys])
            self._rows = np.arange(len(self.ys))
        self.road = road

    def sample(self, x: np.ndarray, curvature: bool = False):
        """(h, dh/dx, d²h/dx²) at the legs' x [m] (curvature zeros unless asked)."""
        n = len(self.ys)
        h, s, c = np.zeros(n), np.zeros(n), np.zeros(n)
        if self.road is not None:
            u = (x - self._x0) / self._dx
            k = np.clip(np.floor(u).astype(int), 0, self._z.shape[1] - 2)
            frac = np.clip(u - k, 0.0, 1.0)
            z0, z1 = self._z[self._rows, k], self._z[self._rows, k + 1]
            h += z0 + frac * (z1 - z0)
            s += (z1 - z0) / self._dx
        for prof, idx in self.features:
            xi = x[idx]
            h[idx] += prof.height(xi)
            s[idx] += prof.slope(xi)
            if curvature:
                c[idx] += prof.curvature(xi)
        return h, s, c


class WheelCentrePath:
    """The path of a rolling wheel's centre over the terrain, per leg track: the profile dilated by a disc of
    radius r, c(x) = max over |u| ≤ r of h(x + u) + √(r² − u²) − r (a wheel that rolls without lifting
    touches the profile where its rim is lowest above it).  On a slope's kink the centre's path is a circular
    arc of radius r, where the profile itself turns within a point.  ``slope(x)`` gives dc/dx [−] at the
    legs' hubs, interpolated on a grid of ``dx`` over ``x_range`` (built once, vectorised)."""

    def __init__(
        self, terrain: TrackTerrain, ys: np.ndarray, radius: float, x_range: tuple[float, float], dx: float = 2e-3
    ):
        if not radius > 0:
            raise ValueError(f"wheel radius = {radius}: must be > 0 [m]")
        self.ys = np.asarray(ys, float)
        lo, hi = x_range[0] - 2 * radius, x_range[1] + 2 * radius
        self.x = np.arange(lo, hi + dx, dx)
        u = np.arange(-radius, radius + dx / 2, dx)
        rim = np.sqrt(np.clip(radius**2 - u**2, 0.0, None)) - radius
        self.centre = np.empty((len(self.ys), len(self.x)))
        for k, y in enumerate(self.ys):
            h = terrain.height(self.x, np.full_like(self.x, y))
            # h(x + u) on the grid: shift by whole samples (u is on the same grid)
            shifts = np.rint(u / dx).astype(int)
            best = np.full(len(self.x), -np.inf)
            for shift, lift in zip(shifts, rim):
                shifted = np.roll(h, -shift)
                if shift > 0:
                    shifted[-shift:] = h[-1]
                elif shift < 0:
                    shifted[:-shift] = h[0]
                np.maximum(best, shifted + lift, out=best)
            self.centre[k] = best
        self.grad = np.gradient(self.centre, dx, axis=1)

    def slope(self, x: np.ndarray) -> np.ndarray:
        """dc/dx at each leg's hub x [m]."""
        return np.array([np.interp(xi, self.x, g) for xi, g in zip(np.asarray(x, float), self.grad)])


class TrackProfile:
    """A `TrackTerrain` seen along one track y, with the 1-D profile interface (single-leg plant)."""

    def __init__(self, terrain: TrackTerrain, y: float):
        self.terrain, self.y = terrain, float(y)

    def height(self, x):
        """h [m] at x [m] on the track."""
        return self.terrain.height(x, self.y)

    def slope(self, x):
        """dh/dx [-] at x [m] on the track."""
        return self.terrain.slope(x, self.y)

    def curvature(self, x):
        """d²h/dx² [1/m] at x [m] on the track (features only)."""
        return self.terrain.curvature(x, self.y)

    def phases(self, x_start: float, x_end: float):
        """The terrain's phases between ``x_start`` and ``x_end`` [m] (`TrackTerrain.phases`: along its
        reference track, not necessarily this one)."""
        return self.terrain.phases(x_start, x_end)
