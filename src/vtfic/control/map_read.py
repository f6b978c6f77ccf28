"""The terrain map's read (`vtfic.control.terrain_map.TerrainMap.preview`) and map-preview's fit of it
(`vtfic.control.map_preview.fit_motion`), compiled: a kernel module of its own, so that the map's Python side
can change without recompiling every kernel (`vtfic.kernels`)."""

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
    point = radius < 0.5 * cell
    r2 = radius * radius
    for j in range(leg_x.shape[0]):
        tr = leg_track[j]
        # what each cell under this leg's samples gives every sample alike, worked out once: whether it is
        # known, its age, its travel, whether it is usable, and the facet between it and the cell before it
        # (slope m, the rim's touch point u* and √(r² − u*²)); the samples then differ only in u
        first = int(math.floor((x + leg_x[j] + offsets[0]) / cell)) - reach - 1
        last = int(math.floor((x + leg_x[j] + offsets[offsets.shape[0] - 1]) / cell)) + reach + 1
        span = last - first + 1
        known = np.empty(span, np.bool_)
        usable = np.empty(span, np.bool_)
        cell_mean = np.empty(span)
        cell_var = np.empty(span)
        cell_age = np.empty(span)
        cell_travel = np.empty(span)
        slope = np.empty(span)
        touch = np.empty(span)
        touch_rim = np.empty(span)
        for c in range(span):
            g = first + c
            slot = g % size
            known[c] = key[tr, slot] == g
            cell_mean[c] = mean[tr, slot]
            cell_var[c] = var[tr, slot]
            cell_age[c] = time - stamp[tr, slot]
            cell_travel[c] = x - seen_at[tr, slot]
            usable[c] = cell_age[c] <= max_age and cell_var[c] <= max_var
            if c > 0 and not point:
                m = (cell_mean[c] - cell_mean[c - 1]) / cell
                touch[c] = radius * m / math.sqrt(1.0 + m * m)
                touch_rim[c] = math.sqrt(max(r2 - touch[c] * touch[c], 0.0))
                slope[c] = m
        for k in range(offsets.shape[0]):
            xs = x + leg_x[j] + offsets[k]
            ok = True
            oldest, farthest = -np.inf, -np.inf
            if point:
                below = int(math.floor(xs / cell - 0.5))
                frac = xs / cell - 0.5 - below
                h, v = 0.0, 0.0
                for q in range(2):
                    c = below + q - first
                    w = 1.0 - frac if q == 0 else frac
                    if not known[c]:
                        ok = False
                        oldest = farthest = v = np.inf
                        continue
                    oldest = max(oldest, cell_age[c])
                    farthest = max(farthest, cell_travel[c])
                    ok = ok and usable[c]
                    h += w * cell_mean[c]
                    v += w * w * cell_var[c]
                best, best_var = h, v
            else:
                own = int(math.floor(xs / cell))
                best, best_var = -np.inf, np.inf
                prev_known, prev_h, prev_u = False, 0.0, 0.0
                for d in range(-reach, reach + 1):
                    g = own + d
                    c = g - first
                    u = (g + 0.5) * cell - xs
                    if abs(u) > radius:
                        prev_known = False
                        continue
                    if not known[c]:
                        ok = False
                        oldest = farthest = np.inf
                        prev_known = False
                        continue
                    oldest = max(oldest, cell_age[c])
                    farthest = max(farthest, cell_travel[c])
                    ok = ok and usable[c]
                    hm = cell_mean[c]
                    rim = hm + math.sqrt(max(r2 - u * u, 0.0)) - radius
                    if rim > best:
                        best, best_var = rim, cell_var[c]
                    if prev_known:
                        m = slope[c]
                        if prev_u <= touch[c] <= u:
                            facet = prev_h + m * (touch[c] - prev_u) + touch_rim[c] - radius
                            best = max(best, facet)
                    prev_known, prev_h, prev_u = True, hm, u
            height[j, k] = best if ok else np.nan
            std[j, k] = math.sqrt(best_var)
            age[j, k] = oldest
            travel[j, k] = farthest
            valid[j, k] = ok


@kernel
def fit(offsets, height, std, centre, half_width, out):
    """The weighted least-squares quadratic of `vtfic.control.map_preview.fit_motion`: for each row i of
    ``centre`` (m, n) [m] and leg j, the fit in s = offset − centre[i, j] over leg j's samples of ``height``
    (n, K) [m] within ``half_width`` [m], weighted by 1/``std``², into ``out`` (4, m, n): c', c'', σ(c'),
    σ(c''); NaN where a sample of the window is not usable (not finite, or σ not positive) or fewer than four
    lie in it.  The sums are taken in u = s/half_width, so that the 3×3 normal matrix is well conditioned
    (its entries within a factor of the window's sample count of each other), solved by its adjugate."""
    for i in range(centre.shape[0]):
        for j in range(centre.shape[1]):
            sums = np.zeros(5)  # Σw·u^p, p = 0…4
            rhs = np.zeros(3)  # Σw·u^p·h, p = 0…2
            count = 0
            complete = True
            for k in range(offsets.shape[0]):
                s = offsets[k] - centre[i, j]
                if abs(s) > half_width + 1e-12:
                    continue
                count += 1
                h, sd = height[j, k], std[j, k]
                if not (math.isfinite(h) and math.isfinite(sd) and sd > 0):
                    complete = False
                    break
                u = s / half_width
                w = 1.0 / (sd * sd)
                p = w
                for q in range(5):
                    sums[q] += p
                    if q < 3:
                        rhs[q] += p * h
                    p *= u
            if not complete or count < 4:
                for q in range(4):
                    out[q, i, j] = np.nan
                continue
            a, b, c, d, e = sums[0], sums[1], sums[2], sums[3], sums[4]
            # the normal matrix [[a b c] [b c d] [c d e]] and its adjugate (symmetric)
            i00, i01, i02 = c * e - d * d, c * d - b * e, b * d - c * c
            i11, i12, i22 = a * e - c * c, b * c - a * d, a * c - b * b
            det = a * i00 + b * i01 + c * i02
            coef1 = (i01 * rhs[0] + i11 * rhs[1] + i12 * rhs[2]) / det
            coef2 = (i02 * rhs[0] + i12 * rhs[1] + i22 * rhs[2]) / det
            out[0, i, j] = coef1 / half_width
            out[1, i, j] = 2.0 * coef2 / (half_width * half_width)
            out[2, i, j] = math.sqrt(i11 / det) / half_width
            out[3, i, j] = 2.0 * math.sqrt(i22 / det) / (half_width * half_width)
