"""Rays cast against the terrain library: the forward terrain sensor's true ranges on the reduced plants.

A beam of track t meets the ground where its height above the track's profile, g(s) = o_z + s·u_z −
h(o_x + s·u_x), first reaches zero.  ``cast`` marches along the beam by sphere tracing: g falls by at most
|u_z| + S·|u_x| per metre of beam, where S bounds the profile's slope, so a step of g/(|u_z| + S·|u_x|)
never passes the first hit, occlusions included (a crest hides the dip behind it).  Once g is within
``NEWTON_BAND`` the steps use the profile's own slope (Newton's method on g), which converges in one or two
steps.  The profile is read at the beam's x along the track: the beam reaches the track's y at its hit
(its azimuth aims it there), and the library's features vary across y only at their edges.
"""

from __future__ import annotations

import numpy as np

from ..kernels import kernel
from .compiled import ROAD_SAMPLER, TerrainTables, sample, terrain_tables
from .field import TrackTerrain

NEWTON_BAND = 0.01  # [m] above the ground, where the march switches to Newton steps
HIT_TOLERANCE = 1e-6  # [m]
MAX_STEPS = 200


@kernel
def cast(tt, rows, origin, directions, reach, max_slope, out):
    """The range [m] along each beam (tracks, beams, 3) from ``origin`` (3,) to track t's ground (the terrain
    row ``rows[t]``), inf beyond ``reach`` [m], into ``out`` (tracks, beams)."""
    hs = np.empty(3)
    for t in range(directions.shape[0]):
        row = rows[t]
        for k in range(directions.shape[1]):
            ux, uz = directions[t, k, 0], directions[t, k, 2]
            rate = abs(uz) + max_slope * abs(ux)
            s = 0.0
            hit = np.inf
            for _ in range(MAX_STEPS):
                if s > reach:
                    break
                sample(tt, row, origin[0] + s * ux, hs)
                g = origin[2] + s * uz - hs[0]
                if g <= HIT_TOLERANCE:
                    hit = s
                    break
                falling = -(uz - hs[1] * ux)  # −dg/ds: how fast the beam nears the ground here
                if g < NEWTON_BAND and falling > 0.0:
                    s += g / falling
                else:
                    s += g / rate
            out[t, k] = hit


class TerrainCaster:
    """A `vtfic.sensors.preview.Caster` for a `TrackTerrain` seen along tracks at ``track_y`` [m]: the terrain
    packed once (`terrain_tables`), its slope bound S taken over ``x_range`` [m] on a 1 cm grid, with a
    margin of 25 % and at least 0.5 (a step of the grid hides no steeper slope: the profiles are filleted)."""

    def __init__(self, terrain: TrackTerrain, track_y: np.ndarray, x_range: tuple[float, float], reach: float):
        self.track_y = np.asarray(track_y, float)
        self.tables: TerrainTables = terrain_tables(terrain, self.track_y, ROAD_SAMPLER)
        self.rows = np.arange(len(self.track_y), dtype=np.int64)
        x = np.arange(x_range[0], x_range[1] + 0.01, 0.01)
        steepest = max(float(np.max(np.abs(terrain.slope(x, np.full_like(x, y))))) for y in self.track_y)
        self.max_slope = max(0.5, 1.25 * steepest)
        self.reach = float(reach)

    def __call__(self, origin: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """True ranges (tracks, beams) [m] of world-frame beams ``directions`` from ``origin``."""
        out = np.empty(directions.shape[:2])
        cast(
            self.tables,
            self.rows,
            np.ascontiguousarray(origin),
            np.ascontiguousarray(directions),
            self.reach,
            self.max_slope,
            out,
        )
        return out
