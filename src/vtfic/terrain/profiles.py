"""Terrain profiles along the track: height h(x) [m], slope dh/dx [-], curvature d²h/dx² [1/m].

Every profile also names its phases (``flat1``, ``upslope``, ``downslope``,
``flat2``, …) as x-intervals; metrics pick samples by the foot's x.

Sharp corners make dh/dx jump and d²h/dx² a delta; the polyline profiles round
every corner with a circular fillet so that height, slope and curvature are
defined everywhere (the P1 contact model needs d²h/dx²).

**The paper's single slope** (§4.1): 0.1 m high, 0.725 m long, the foot meets it
at x = 0.57 m and leaves at 1.42 m.  0.85 m of contact on a 0.725 m slope means
the concave base corners are rounded: the base fillet radius is chosen so that
the rounded profile leaves the flat at 0.57 m and returns to it at 1.42 m
(R_base ≈ 0.46 m, tangent length 0.0625 m each side), and the apex is rounded
with ``apex_radius`` (0.1 m), its vertex raised so that the rounded peak is
exactly 0.1 m high.  The straight ramps join the vertices 0.725 m apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Phase:
    """A named phase of a run (``flat1``, ``upslope``, …): the x-interval [``x_start``, ``x_end``) [m]."""

    name: str
    x_start: float  # [m], inclusive
    x_end: float  # [m], exclusive


class Profile:
    """Base class: a terrain profile along x."""

    def height(self, x):
        """Height h [m] at each x [m] (an array of x's shape)."""
        raise NotImplementedError

    def slope(self, x):
        """Slope dh/dx [-] at each x [m]."""
        raise NotImplementedError

    def curvature(self, x):
        """Curvature d²h/dx² [1/m] at each x [m]."""
        raise NotImplementedError

    def phases(self, x_start: float, x_end: float) -> list[Phase]:
        """The phases between ``x_start`` and ``x_end`` [m]; by default one ``flat`` phase."""
        return [Phase("flat", x_start, x_end)]

    def phase_of(self, x, x_start: float, x_end: float) -> np.ndarray:
        """Phase name of each x (object array)."""
        x = np.asarray(x, float)
        out = np.full(x.shape, "", dtype=object)
        for ph in self.phases(x_start, x_end):
            out[(x >= ph.x_start) & (x < ph.x_end)] = ph.name
        return out


class Flat(Profile):
    """Flat ground at height ``level`` [m]."""

    def __init__(self, level: float = 0.0):
        self.level = float(level)

    def height(self, x):
        """``level`` [m] at each x [m]."""
        return np.full(np.shape(x), self.level)

    def slope(self, x):
        """Zero slope [-] at each x [m]."""
        return np.zeros(np.shape(x))

    def curvature(self, x):
        """Zero curvature [1/m] at each x [m]."""
        return np.zeros(np.shape(x))


class FilletedPolyline(Profile):
    """A polyline (x_i, h_i), flat beyond its ends, each vertex rounded by a fillet of radius r_i [m].

    Every vertex is a corner (the profile continues flat before the first and
    after the last), so ``radii`` has one entry per vertex.  Overlapping fillets
    are rejected.
    """

    def __init__(self, vertices: list[tuple[float, float]], radii: list[float], phase_names: list[str]):
        pts = np.asarray(vertices, float)
        if pts.ndim != 2 or pts.shape[0] < 2 or len(radii) != pts.shape[0]:
            raise ValueError("FilletedPolyline needs ≥ 2 vertices and one radius per vertex")
        if np.any(np.diff(pts[:, 0]) <= 0):
            raise ValueError("FilletedPolyline vertices must have increasing x")
        ext = np.vstack([[pts[0, 0] - 1.0, pts[0, 1]], pts, [pts[-1, 0] + 1.0, pts[-1, 1]]])
        angles = np.arctan2(np.diff(ext[:, 1]), np.diff(ext[:, 0]))
        corners = []
        for i, r in enumerate(radii, start=1):
            a1, a2 = angles[i - 1], angles[i]
            turn = a2 - a1
            t = r * math.tan(abs(turn) / 2.0)
            vx, vy = ext[i]
            p1 = (vx - t * math.cos(a1), vy - t * math.sin(a1))
            p2 = (vx + t * math.cos(a2), vy + t * math.sin(a2))
            sign = 1.0 if turn > 0 else -1.0  # +1: concave corner, centre above
            cx = p1[0] - sign * r * math.sin(a1)
            cy = p1[1] + sign * r * math.cos(a1)
            corners.append((p1, p2, cx, cy, r, sign, a1))
        for c, d in zip(corners[:-1], corners[1:]):
            if c[1][0] > d[0][0] + 1e-12:
                raise ValueError("terrain fillet radii too large: rounded corners overlap")
        segs: list[tuple[float, str, tuple[float, ...]]] = []  # (start, "line" | "arc", its parameters)
        start = -math.inf
        for p1, p2, cx, cy, r, sign, a_in in corners:
            segs.append((start, "line", (p1[0], p1[1], math.tan(a_in))))
            if p2[0] > p1[0]:
                segs.append((p1[0], "arc", (cx, cy, r, sign)))
            start = p2[0]
        segs.append((start, "line", (ext[-1][0], ext[-1][1], 0.0)))
        self._segments = segs
        self._breaks = np.array([sg[0] for sg in segs[1:]])
        self._vertices = pts
        self.tangents = [(c[0][0], c[1][0]) for c in corners]
        self.phase_names = phase_names

    def _eval(self, x, what: int):
        x = np.asarray(x, float)
        idx = np.searchsorted(self._breaks, x, side="right")
        out = np.zeros(x.shape)
        for j in set(idx.ravel().tolist()):  # only the segments that hold a query point
            _, kind, prm = self._segments[j]
            sel = idx == j
            xx = x[sel]
            if kind == "line":
                x0, y0, k = prm
                out[sel] = (y0 + k * (xx - x0), k, 0.0)[what]
            else:
                cx, cy, r, sign = prm
                dx = xx - cx
                s = np.sqrt(np.maximum(r * r - dx * dx, 1e-18))
                if what == 0:
                    out[sel] = cy - sign * s
                elif what == 1:
                    out[sel] = sign * dx / s
                else:
                    out[sel] = sign * r * r / s**3
        return out

    def height(self, x):
        """h [m] at each x [m], on the straight pieces and the fillet arcs."""
        return self._eval(x, 0)

    def slope(self, x):
        """dh/dx [-] at each x [m] (continuous across the fillets)."""
        return self._eval(x, 1)

    def curvature(self, x):
        """d²h/dx² [1/m] at each x [m]: 0 on the straight pieces, ±r²/(r² − (x − c_x)²)^(3/2) on a fillet of radius r
        centred at x = c_x (+ on a concave corner)."""
        return self._eval(x, 2)

    def feature_breaks(self) -> list[float]:
        """x of: first contact, interior vertices (apex etc.), last contact."""
        inner = [float(v) for v in self._vertices[1:-1, 0]]
        return [self.tangents[0][0]] + inner + [self.tangents[-1][1]]

    def phases(self, x_start: float, x_end: float) -> list[Phase]:
        """``phase_names`` over the intervals between ``x_start``, the `feature_breaks` and ``x_end`` [m]."""
        b = self.feature_breaks()
        edges = [x_start] + b + [x_end]
        return [Phase(n, lo, hi) for n, lo, hi in zip(self.phase_names, edges[:-1], edges[1:])]


def ridge(start: float, length: float, height: float, base_radius: float, apex_radius: float) -> FilletedPolyline:
    """A symmetric ridge (up-slope then down-slope) whose ramps join vertices ``length`` apart."""
    half = length / 2.0
    verts = [(start, 0.0), (start + half, height), (start + length, 0.0)]
    return FilletedPolyline(verts, [base_radius, apex_radius, base_radius], ["flat1", "upslope", "downslope", "flat2"])


def paper_single_slope(
    height: float = 0.1, length: float = 0.725, meet_x: float = 0.57, leave_x: float = 1.42, apex_radius: float = 0.1
) -> FilletedPolyline:
    """The paper's single slope, rounded so the foot meets it at ``meet_x`` and leaves at ``leave_x``.

    The vertex height is raised so the rounded peak is exactly ``height``
    (fixed-point iteration on the apex sag).
    """
    lead = (leave_x - meet_x - length) / 2.0
    if lead < 0:
        raise ValueError(f"terrain: leave_x − meet_x = {leave_x - meet_x:.3f} m must be ≥ length = {length} m")
    peak = height
    for _ in range(50):
        phi = math.atan(peak / (length / 2.0))
        sag = apex_radius * (1.0 / math.cos(phi) - 1.0)  # turn 2φ at the apex
        peak_new = height + sag
        if abs(peak_new - peak) < 1e-13:
            break
        peak = peak_new
    phi = math.atan(peak / (length / 2.0))
    base_radius = lead / math.tan(phi / 2.0) if lead > 0 else 0.0
    return ridge(meet_x + lead, length, peak, base_radius, apex_radius)


def trapezoid(
    start: float, rise: float, top: float, fall: float, height: float, corner_radius: float = 0.0
) -> FilletedPolyline:
    """A trapezoidal bump: ramps ``rise``/``fall`` long and a flat top ``top`` long [m]."""
    verts = [(start, 0.0), (start + rise, height), (start + rise + top, height), (start + rise + top + fall, 0.0)]
    return FilletedPolyline(verts, [corner_radius] * 4, ["flat1", "upslope", "top", "downslope", "flat2"])


class CosineBump(Profile):
    """h = (height/2)·(1 − cos(2π(x − start)/length)) on [start, start + length]."""

    def __init__(self, start: float, length: float, height: float):
        self.start, self.length, self.height_ = float(start), float(length), float(height)

    def _u(self, x):
        x = np.asarray(x, float)
        inside = (x >= self.start) & (x <= self.start + self.length)
        return 2 * np.pi * (x - self.start) / self.length, inside

    def height(self, x):
        """h [m] at each x [m]: the bump on [start, start + length], 0 outside."""
        u, inside = self._u(x)
        return np.where(inside, 0.5 * self.height_ * (1 - np.cos(u)), 0.0)

    def slope(self, x):
        """dh/dx [-] = (height/2)·(2π/length)·sin(2π(x − start)/length) on the bump, 0 outside."""
        u, inside = self._u(x)
        return np.where(inside, 0.5 * self.height_ * np.sin(u) * 2 * np.pi / self.length, 0.0)

    def curvature(self, x):
        """d²h/dx² [1/m] = (height/2)·(2π/length)²·cos(2π(x − start)/length) on the bump, 0 outside."""
        u, inside = self._u(x)
        return np.where(inside, 0.5 * self.height_ * np.cos(u) * (2 * np.pi / self.length) ** 2, 0.0)

    def phases(self, x_start: float, x_end: float) -> list[Phase]:
        """``flat1`` up to ``start``, ``upslope`` to the crest, ``downslope`` to ``start + length``, then ``flat2``
        up to ``x_end`` [m]."""
        mid = self.start + self.length / 2
        edges = [x_start, self.start, mid, self.start + self.length, x_end]
        names = ["flat1", "upslope", "downslope", "flat2"]
        return [Phase(n, lo, hi) for n, lo, hi in zip(names, edges[:-1], edges[1:])]
