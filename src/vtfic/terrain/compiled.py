"""The terrain look-up, compiled: a `TrackTerrain` packed into flat tables
(`TerrainTables`) and `sample`, the height, slope and curvature under one leg.

The tables hold the features (filleted polylines, cosine bumps, flat levels) with the legs they cover,
and the random road's rows, one per leg, in two flat arrays.  The arithmetic is that of
`LegSampler` (``ROAD_SAMPLER``) or of ``TrackTerrain.height`` (``ROAD_INTERP``,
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
    """A terrain as two flat arrays, so that a kernel's call costs numba two reference counts, not one per
    table (numba increfs and decrefs every array argument on each call; ``sample`` runs 12 times a period).

    ``i`` (int64): the header ``F, n, S, nx, road_mode``; then per feature ``kind, seg0, nseg`` and its
    ``cover`` of the n legs (1: the feature lies under leg j); then each segment's ``LINE`` / ``ARC``.
    ``f`` (float64): per feature ``par[3]`` (cosine: start, length, height; flat: level); per segment
    ``start`` (the first is −inf) and ``par[4]`` (line: x0, y0, k; arc: cx, cy, r, sign); the road's x
    grid (nx); the road heights under each leg's track (n × nx).  ``F`` features, ``S`` segments."""

    f: np.ndarray
    i: np.ndarray


HEADER = 5  # F, n, S, nx, road_mode
FEATURE_INTS = 3  # kind, seg0, nseg (then the n covers)
SEGMENT_FLOATS = 5  # start, par[4]


def terrain_tables(terrain: TrackTerrain, ys: np.ndarray, road_mode: int) -> TerrainTables:
    """Pack a terrain for legs at lateral positions ``ys`` [m]."""
    ys = np.asarray(ys, float)
    n = len(ys)
    features: list[tuple[int, int, int, np.ndarray, list[float]]]
    segments: list[tuple[int, float, list[float]]]
    features, segments = [], []  # (kind, seg0, nseg, cover, par), (kind, start, par)
    for f in terrain.features:
        cov = f.covers(ys)
        if not cov.any():
            continue
        prof = f.profile
        par = [0.0, 0.0, 0.0]
        s0 = len(segments)
        if isinstance(prof, FilletedPolyline):
            kind = POLYLINE
            for start, sk, prm in prof._segments:
                segments.append((LINE if sk == "line" else ARC, start, list(prm) + [0.0] * (4 - len(prm))))
        elif isinstance(prof, CosineBump):
            kind = COSINE
            par = [prof.start, prof.length, prof.height_]
        elif isinstance(prof, Flat):
            kind = FLAT
            par[0] = prof.level
        else:  # a new profile kind needs its compiled form here
            raise TypeError(f"the numba backend has no compiled form of terrain profile {type(prof).__name__}")
        features.append((kind, s0, len(segments) - s0, cov, par))
    road = terrain.road
    if road is not None:
        rows = np.array([road.track(y) for y in ys], float)
        road_x = np.asarray(road.x, float)
    else:
        rows, road_x = np.zeros((n, 0)), np.zeros(0)
    ints = [len(features), n, len(segments), len(road_x), road_mode]
    floats: list[float] = []
    for kind, s0, ns, cov, par in features:
        ints += [kind, s0, ns] + [int(c) for c in cov]
        floats += [float(v) for v in par]
    for kind, start, par in segments:
        ints.append(kind)
        floats += [float(start)] + [float(v) for v in par]
    packed = np.concatenate([np.array(floats, float), road_x, rows.ravel()])
    return TerrainTables(packed, np.array(ints, np.int64))


@kernel
def sample(tt, j, x, out):
    """(h, dh/dx, d²h/dx²) under leg j at x [m] into ``out`` (the road adds no curvature)."""
    fa, ia = tt.f, tt.i
    n_features, n, n_segments, nx = ia[0], ia[1], ia[2], ia[3]
    feature_ints = FEATURE_INTS + n
    seg_kinds = HEADER + n_features * feature_ints
    seg_floats = 3 * n_features
    h = 0.0
    s = 0.0
    c = 0.0
    if nx > 0:
        xs0 = seg_floats + SEGMENT_FLOATS * n_segments
        z0 = xs0 + nx + j * nx
        dx = fa[xs0 + 1] - fa[xs0]
        if ia[4] == ROAD_SAMPLER:
            u = (x - fa[xs0]) / dx
            k = min(max(int(math.floor(u)), 0), nx - 2)
            frac = min(max(u - k, 0.0), 1.0)
            h += fa[z0 + k] + frac * (fa[z0 + k + 1] - fa[z0 + k])
            s += (fa[z0 + k + 1] - fa[z0 + k]) / dx
        else:
            h += np.interp(x, fa[xs0 : xs0 + nx], fa[z0 : z0 + nx])
            k = int(min(max((x - fa[xs0]) // dx, 0), nx - 2))
            s += (fa[z0 + k + 1] - fa[z0 + k]) / dx
    for fi in range(n_features):
        rec = HEADER + fi * feature_ints
        if ia[rec + FEATURE_INTS + j] == 0:
            continue
        kind = ia[rec]
        if kind == POLYLINE:
            s0, ns = ia[rec + 1], ia[rec + 2]
            q = 0
            while q < ns - 1 and fa[seg_floats + SEGMENT_FLOATS * (s0 + q + 1)] <= x:
                q += 1
            p = seg_floats + SEGMENT_FLOATS * (s0 + q) + 1
            if ia[seg_kinds + s0 + q] == LINE:
                h += fa[p + 1] + fa[p + 2] * (x - fa[p])
                s += fa[p + 2]
            else:
                d = x - fa[p]
                r = fa[p + 2]
                sign = fa[p + 3]
                root = math.sqrt(max(r * r - d * d, 1e-18))
                h += fa[p + 1] - sign * root
                s += sign * d / root
                c += sign * r * r / root**3
        elif kind == COSINE:
            start, length, height = fa[3 * fi], fa[3 * fi + 1], fa[3 * fi + 2]
            if start <= x <= start + length:
                u = 2 * np.pi * (x - start) / length
                h += 0.5 * height * (1 - math.cos(u))
                s += 0.5 * height * math.sin(u) * 2 * np.pi / length
                c += 0.5 * height * math.cos(u) * (2 * np.pi / length) ** 2
        else:
            h += fa[3 * fi]
    out[0], out[1], out[2] = h, s, c
