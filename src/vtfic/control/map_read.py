"""The terrain map's read, compiled (`vtfic.control.terrain_map.TerrainMap.preview`): a kernel module of
its own, so that the map's Python side can change without recompiling every kernel (`vtfic.kernels`)."""

from __future__ import annotations

import math

import numpy as np

from ..kernels import kernel


@kernel
def read(
    mean,
    var,
    stamp,
    seen_at,
    key,
    cell,
    radius,
    x,
    leg_x,
    leg_track,
    offsets,
    time,
    max_age,
    max_var,
    height,
    std,
    age,
    travel,
    valid,
):
    """`TerrainMap.preview` into (n, K) arrays.  A point contact (``radius`` below half a cell) reads the
    profile interpolated between the two cell centres about each sample; a wheel reads the path of its disc
    over the profile interpolated linearly between the cell centres within ``radius``, maximised exactly: at
    the centres, and inside each facet where the rim's slope equals the facet's (a wheel on a
    piecewise-linear profile touches a facet of slope m at u* = r·m/√(1 + m²); a maximum over the centres
    alone scallops the path by c²/8r, whose curvature a feed-forward would read as terrain).  ``std`` is
    the highest centre's (the interpolation's, on a point contact); ``age`` and ``travel`` the least recent
    cell's; a sample is valid only when every cell it reads is seen, younger than ``max_age`` [s] and of
    variance at most ``max_var`` [m²]."""
    size = mean.shape[1]
    reach = int(math.floor(radius / cell)) + 1
    for j in range(leg_x.shape[0]):
        tr = leg_track[j]
        for k in range(offsets.shape[0]):
            xs = x + leg_x[j] + offsets[k]
            ok = True
            oldest, farthest = -np.inf, -np.inf
            if radius < 0.5 * cell:
                below = int(math.floor(xs / cell - 0.5))
                frac = xs / cell - 0.5 - below
                h, v = 0.0, 0.0
                for q in range(2):
                    g = below + q
                    slot = g % size
                    w = 1.0 - frac if q == 0 else frac
                    if key[tr, slot] != g:
                        ok = False
                        oldest = farthest = v = np.inf
                        continue
                    a = time - stamp[tr, slot]
                    oldest = max(oldest, a)
                    farthest = max(farthest, x - seen_at[tr, slot])
                    ok = ok and a <= max_age and var[tr, slot] <= max_var
                    h += w * mean[tr, slot]
                    v += w * w * var[tr, slot]
                best, best_var = h, v
            else:
                own = int(math.floor(xs / cell))
                best, best_var = -np.inf, np.inf
                prev_known, prev_h, prev_u = False, 0.0, 0.0
                r2 = radius * radius
                for d in range(-reach, reach + 1):
                    g = own + d
                    u = (g + 0.5) * cell - xs
                    if abs(u) > radius:
                        prev_known = False
                        continue
                    slot = g % size
                    if key[tr, slot] != g:
                        ok = False
                        oldest = farthest = np.inf
                        prev_known = False
                        continue
                    a = time - stamp[tr, slot]
                    oldest = max(oldest, a)
                    farthest = max(farthest, x - seen_at[tr, slot])
                    ok = ok and a <= max_age and var[tr, slot] <= max_var
                    hm = mean[tr, slot]
                    rim = hm + math.sqrt(max(r2 - u * u, 0.0)) - radius
                    if rim > best:
                        best, best_var = rim, var[tr, slot]
                    if prev_known:
                        m = (hm - prev_h) / cell
                        touch = radius * m / math.sqrt(1.0 + m * m)
                        if prev_u <= touch <= u:
                            facet = prev_h + m * (touch - prev_u) + math.sqrt(max(r2 - touch * touch, 0.0)) - radius
                            best = max(best, facet)
                    prev_known, prev_h, prev_u = True, hm, u
            height[j, k] = best if ok else np.nan
            std[j, k] = math.sqrt(best_var)
            age[j, k] = oldest
            travel[j, k] = farthest
            valid[j, k] = ok
