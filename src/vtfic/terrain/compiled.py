"""The terrain look-up, compiled: a :class:`~vtfic.terrain.field.TrackTerrain` packed into flat tables
(:class:`TerrainTables`) and :func:`sample`, the height, slope and curvature under one leg.

The tables hold the features (filleted polylines, cosine bumps, flat levels) with the legs they cover,
and the random road's rows, one per leg.  The arithmetic is that of
:class:`~vtfic.terrain.field.LegSampler` (``ROAD_SAMPLER``) or of ``TrackTerrain.height`` (``ROAD_INTERP``,
``np.interp``), in the same order of operations.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..kernels import kernel
from .field import TrackTerrain
from .profiles import CosineBump, FilletedPolyline, Flat

POLYLINE, COSINE, FLAT = 0, 1, 2
LINE, ARC = 0, 1
#: road interpolation: the hexapod's LegSampler formula, or np.interp as TrackTerrain.height does (single leg)
ROAD_SAMPLER, ROAD_INTERP = 0, 1


class TerrainTables(NamedTuple):
    kind: np.ndarray        # (F,) POLYLINE / COSINE / FLAT
    cover: np.ndarray       # (F, n) the feature lies under leg j
    par: np.ndarray         # (F, 3) cosine: start, length, height; flat: level
    seg0: np.ndarray        # (F,) first segment of a polyline
    nseg: np.ndarray        # (F,)
    seg_start: np.ndarray   # (S,) x where the segment begins (the first is −inf)
    seg_kind: np.ndarray    # (S,) LINE / ARC
    seg_par: np.ndarray     # (S, 4) line: x0, y0, k; arc: cx, cy, r, sign
    road: np.ndarray        # (n, nx) road heights under each leg's track (0 × 0 without a road)
    road_x: np.ndarray      # (nx,) the road's x grid
    road_mode: int


def terrain_tables(terrain: TrackTerrain, ys: np.ndarray, road_mode: int) -> TerrainTables:
    """Pack a terrain for legs at lateral positions ``ys`` [m]."""
    ys = np.asarray(ys, float)
    kinds, covers, pars, seg0, nseg = [], [], [], [], []
    seg_start, seg_kind, seg_par = [], [], []
    for f in terrain.features:
        cov = f.covers(ys)
        if not cov.any():
            continue
        prof = f.profile
        par = np.zeros(3)
        s0, ns = len(seg_start), 0
        if isinstance(prof, FilletedPolyline):
            kind = POLYLINE
            for start, sk, prm in prof._segments:
                seg_start.append(start)
                seg_kind.append(LINE if sk == "line" else ARC)
                seg_par.append(list(prm) + [0.0] * (4 - len(prm)))
                ns += 1
        elif isinstance(prof, CosineBump):
            kind = COSINE
            par[:] = prof.start, prof.length, prof.height_
        elif isinstance(prof, Flat):
            kind = FLAT
            par[0] = prof.level
        else:   # a new profile kind needs its compiled form here
            raise TypeError(f"the numba backend has no compiled form of terrain profile {type(prof).__name__}")
        kinds.append(kind)
        covers.append(cov)
        pars.append(par)
        seg0.append(s0)
        nseg.append(ns)
    road = terrain.road
    if road is not None:
        rows = np.array([road._for(y) for y in ys], float)
        road_x = np.asarray(road.x, float)
    else:
        rows, road_x = np.zeros((0, 0)), np.zeros(0)
    n = len(ys)
    return TerrainTables(np.array(kinds, np.int64), np.array(covers, bool).reshape(len(kinds), n),
                         np.array(pars, float).reshape(len(kinds), 3), np.array(seg0, np.int64),
                         np.array(nseg, np.int64), np.array(seg_start, float), np.array(seg_kind, np.int64),
                         np.array(seg_par, float).reshape(len(seg_start), 4), rows, road_x, road_mode)


@kernel
def sample(tt, j, x, out):
    """(h, dh/dx, d²h/dx²) under leg j at x [m] into ``out`` (the road adds no curvature)."""
    h = 0.0
    s = 0.0
    c = 0.0
    if tt.road.shape[0] > 0:
        z = tt.road[j]
        xs = tt.road_x
        nx = xs.shape[0]
        dx = xs[1] - xs[0]
        if tt.road_mode == ROAD_SAMPLER:
            u = (x - xs[0]) / dx
            k = min(max(int(math.floor(u)), 0), nx - 2)
            frac = min(max(u - k, 0.0), 1.0)
            h += z[k] + frac * (z[k + 1] - z[k])
            s += (z[k + 1] - z[k]) / dx
        else:
            h += np.interp(x, xs, z)
            k = int(min(max((x - xs[0]) // dx, 0), nx - 2))
            s += (z[k + 1] - z[k]) / dx
    for fi in range(tt.kind.shape[0]):
        if not tt.cover[fi, j]:
            continue
        kind = tt.kind[fi]
        if kind == POLYLINE:
            s0, ns = tt.seg0[fi], tt.nseg[fi]
            q = 0
            while q < ns - 1 and tt.seg_start[s0 + q + 1] <= x:
                q += 1
            p = tt.seg_par[s0 + q]
            if tt.seg_kind[s0 + q] == LINE:
                h += p[1] + p[2] * (x - p[0])
                s += p[2]
            else:
                d = x - p[0]
                r = p[2]
                root = math.sqrt(max(r * r - d * d, 1e-18))
                h += p[1] - p[3] * root
                s += p[3] * d / root
                c += p[3] * r * r / root ** 3
        elif kind == COSINE:
            start, length, height = tt.par[fi, 0], tt.par[fi, 1], tt.par[fi, 2]
            if start <= x <= start + length:
                u = 2 * np.pi * (x - start) / length
                h += 0.5 * height * (1 - math.cos(u))
                s += 0.5 * height * math.sin(u) * 2 * np.pi / length
                c += 0.5 * height * math.cos(u) * (2 * np.pi / length) ** 2
        else:
            h += tt.par[fi, 0]
    out[0], out[1], out[2] = h, s, c

