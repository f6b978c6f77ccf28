"""Terrain entries of a scenario (``terrain: {kind: …}``), each building a `TrackTerrain`.

Lateral placement: a feature lies on the band ``|y − lateral| ≤ width/2``;
``lateral: null`` (default) centres it on the track of leg RM (on the hexagon
only RM crosses a 0.3 m wide feature placed there, docs/equations.md §3).  The
single-leg plant samples the terrain on RM's track too, so every terrain runs
on every plant.  Lengths in m, stiffness in N/m, damping in N·s/m.
"""

from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from ..interfaces import LEGS, leg_positions, track_y
from ..terrain import CosineBump, Flat, iso8608, paper_single_slope, ridge, trapezoid
from ..terrain.field import Feature, Ground, TrackRoad, TrackTerrain
from ..validation import Params, field

WIDE = 1e3  # [m] a band wider than the robot


class _Band(Params):
    lateral: float | None = field(None, unit="m", ge=-5, le=5, doc="y of the band centre; null: RM's track")
    width: float = field(0.3, unit="m", gt=0, le=WIDE)

    def _terrain(self, profile, spacing: float) -> TrackTerrain:
        y = track_y("RM", spacing) if self.lateral is None else self.lateral
        return TrackTerrain(features=(Feature(profile, y, self.width),), reference_y=track_y("RM", spacing))


class FlatSpec(Params):
    """Flat ground at height ``level`` [m]."""

    kind: Literal["flat"] = "flat"
    level: float = field(0.0, unit="m", ge=-1, le=1, doc="ground height")

    def build(self, spacing: float, rng: np.random.Generator) -> TrackTerrain:
        """The flat terrain: one feature ``level`` [m] high across the whole robot (none at level 0), phases on RM's
        track; ``rng`` is unused."""
        return TrackTerrain(
            features=(Feature(Flat(self.level), 0.0, WIDE),) if self.level else (), reference_y=track_y("RM", spacing)
        )


class SingleSlopeSpec(_Band):
    """The paper's single slope (§4.1), corners rounded (docs/terrain.md)."""

    kind: Literal["single-slope"] = "single-slope"
    height: float = field(0.1, unit="m", gt=0, le=0.5)
    length: float = field(0.725, unit="m", gt=0, le=10)
    meet_x: float = field(0.57, unit="m", ge=0, le=50, doc="x where the foot meets the slope")
    leave_x: float = field(1.42, unit="m", gt=0, le=60, doc="x where the foot leaves it")
    apex_radius: float = field(0.1, unit="m", ge=0, le=2)

    @model_validator(mode="after")
    def _fits(self):
        if self.leave_x - self.meet_x < self.length:
            raise ValueError(
                f"leave_x − meet_x = {self.leave_x - self.meet_x:.3f} m must be ≥ length = {self.length} m [m]"
            )
        return self

    def build(self, spacing: float, rng: np.random.Generator) -> TrackTerrain:
        """The rounded single slope (`paper_single_slope`) on the band, phases on RM's track
        for the hexagon ``spacing`` [m]; ``rng`` is unused."""
        prof = paper_single_slope(self.height, self.length, self.meet_x, self.leave_x, self.apex_radius)
        return self._terrain(prof, spacing)


class RidgeSpec(_Band):
    """A symmetric ridge on a band: ramps from ``start`` [m] joining vertices ``length`` [m] apart, ``height`` [m],
    base and apex fillet radii [m] (0: sharp corners)."""

    kind: Literal["ridge"] = "ridge"
    start: float = field(0.6, unit="m", ge=0, le=50)
    length: float = field(0.725, unit="m", gt=0, le=10)
    height: float = field(0.1, unit="m", gt=0, le=0.5)
    base_radius: float = field(0.0, unit="m", ge=0, le=5)
    apex_radius: float = field(0.0, unit="m", ge=0, le=5)

    def build(self, spacing: float, rng: np.random.Generator) -> TrackTerrain:
        """The ridge (`ridge`) on the band, phases on RM's track for the hexagon ``spacing``
        [m]; ``rng`` is unused."""
        return self._terrain(ridge(self.start, self.length, self.height, self.base_radius, self.apex_radius), spacing)


class TrapezoidSpec(_Band):
    """A trapezoidal bump on a band from ``start`` [m]: ramps ``rise`` and ``fall`` [m] long, a flat ``top`` [m]
    long, ``height`` [m], every corner rounded with ``corner_radius`` [m]."""

    kind: Literal["trapezoid"] = "trapezoid"
    start: float = field(0.4, unit="m", ge=0, le=50)
    rise: float = field(0.44, unit="m", gt=0, le=10)
    top: float = field(0.1, unit="m", gt=0, le=10)
    fall: float = field(0.44, unit="m", gt=0, le=10)
    height: float = field(0.12, unit="m", gt=0, le=0.5)
    corner_radius: float = field(0.05, unit="m", ge=0, le=5)

    def build(self, spacing: float, rng: np.random.Generator) -> TrackTerrain:
        """The trapezoid (`trapezoid`) on the band, phases on RM's track for the hexagon
        ``spacing`` [m]; ``rng`` is unused."""
        return self._terrain(
            trapezoid(self.start, self.rise, self.top, self.fall, self.height, self.corner_radius), spacing
        )


class CosineSpec(_Band):
    """A cosine bump on a band: ``height`` [m] over ``length`` [m] from ``start`` [m]
    (`CosineBump`)."""

    kind: Literal["cosine"] = "cosine"
    start: float = field(0.5, unit="m", ge=0, le=50)
    length: float = field(0.8, unit="m", gt=0, le=10)
    height: float = field(0.1, unit="m", gt=0, le=0.5)

    def build(self, spacing: float, rng: np.random.Generator) -> TrackTerrain:
        """The cosine bump on the band, phases on RM's track for the hexagon ``spacing`` [m]; ``rng`` is unused."""
        return self._terrain(CosineBump(self.start, self.length, self.height), spacing)


class BumpSpec(Params):
    """One speed bump on one leg's track (claim C10): meets at meet_x, flat again at meet_x + contact_length."""

    leg: Literal["LF", "LM", "LH", "RH", "RM", "RF"] = "RM"
    meet_x: float = field(0.4, unit="m", ge=0, le=50)
    height: float = field(0.12, unit="m", gt=0, le=0.5)
    length: float = field(0.82, unit="m", gt=0, le=5, doc="ramps' length (vertex to vertex)")
    contact_length: float = field(0.88, unit="m", gt=0, le=6, doc="meet to back-on-flat (rounded base corners)")
    width: float = field(0.42, unit="m", gt=0, le=2)

    @model_validator(mode="after")
    def _fits(self):
        if self.contact_length < self.length:
            raise ValueError(f"contact_length = {self.contact_length}: must be ≥ length = {self.length} [m]")
        return self


class MultiSlopeSpec(Params):
    """The paper's multi-slope course (§4.2): RM, RF, LM meet bumps at x = 0.4, 1.56, 2.38 m.

    The paper gives two heights (12 cm or 7 cm) without saying which bump has
    which: RM and LM get 12 cm, RF 7 cm (a documented guess).
    """

    kind: Literal["multi-slope"] = "multi-slope"
    bumps: list[BumpSpec] = field(
        [
            BumpSpec(leg="RM", meet_x=0.4, height=0.12),
            BumpSpec(leg="RF", meet_x=1.56, height=0.07),
            BumpSpec(leg="LM", meet_x=2.38, height=0.12),
        ]
    )
    reference_leg: Literal["LF", "LM", "LH", "RH", "RM", "RF"] = field("RM", doc="leg whose bump defines the phases")

    def build(self, spacing: float, rng: np.random.Generator) -> TrackTerrain:
        """One rounded slope per bump (`paper_single_slope`: met at ``meet_x``, flat again at
        ``meet_x + contact_length`` [m]) on its leg's track (hexagon ``spacing`` [m]), phases from
        ``reference_leg``'s track; ``rng`` is unused."""
        feats = tuple(
            Feature(
                paper_single_slope(b.height, b.length, b.meet_x, b.meet_x + b.contact_length),
                track_y(b.leg, spacing),
                b.width,
                name=f"bump {b.leg}",
            )
            for b in self.bumps
        )
        return TrackTerrain(features=feats, reference_y=track_y(self.reference_leg, spacing))


class MuddyRoadSpec(Params):
    """Soft ground with small stones at random (seeded) positions and sizes (Figs. 13–14)."""

    kind: Literal["muddy-road"] = "muddy-road"
    k_e: float = field(2500.0, unit="N/m", gt=0, le=1e7, doc="soft-ground stiffness")
    b_e: float = field(2000.0, unit="N·s/m", gt=0, le=1e7, doc="soft-ground damping")
    stones_per_m: float = field(2.0, unit="1/m", ge=0, le=50, doc="per track")
    height_range: tuple[float, float] = field((0.005, 0.015), unit="m")
    length_range: tuple[float, float] = field((0.1, 0.25), unit="m")
    x_range: tuple[float, float] = field((0.3, 3.5), unit="m")

    @model_validator(mode="after")
    def _ranges(self):
        for name in ("height_range", "length_range", "x_range"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ValueError(f"{name} = {list(getattr(self, name))}: need 0 ≤ min ≤ max [m]")
        return self

    def build(self, spacing: float, rng: np.random.Generator) -> TrackTerrain:
        """Soft ground ``k_e`` [N/m], ``b_e`` [N·s/m] with stones drawn from ``rng`` on each distinct leg track: a
        Poisson number (``stones_per_m`` over ``x_range``), each a cosine bump of uniform length and height within
        the ranges [m] on a 0.2 m band, none defining phases."""
        ys = sorted(set(np.round(leg_positions(spacing)[1], 9)))
        feats = []
        x0, x1 = self.x_range
        for y in ys:
            count = rng.poisson(self.stones_per_m * (x1 - x0))
            for _ in range(count):
                length = rng.uniform(*self.length_range)
                feats.append(
                    Feature(
                        CosineBump(rng.uniform(x0, x1 - length), length, rng.uniform(*self.height_range)),
                        float(y),
                        0.2,
                        name="stone",
                        defines_phases=False,
                    )
                )
        return TrackTerrain(
            features=tuple(feats), ground=Ground(self.k_e, self.b_e), reference_y=track_y("RM", spacing)
        )


class ISO8608Spec(Params):
    """ISO 8608 random road, classes A–E, correlated tracks (see `vtfic.terrain.iso8608`)."""

    kind: Literal["iso8608"] = "iso8608"
    road_class: Literal["A", "B", "C", "D", "E"] = "C"
    length: float = field(30.0, unit="m", gt=1, le=2000)
    dx: float = field(0.01, unit="m", gt=0, le=0.5)
    correlation_length: float = field(1.0, unit="m", gt=0, le=100, doc="lateral correlation length")
    n_min: float = field(0.02, unit="cycles/m", gt=0)
    n_max: float = field(5.0, unit="cycles/m", gt=0)

    @model_validator(mode="after")
    def _band(self):
        if not self.n_min < self.n_max <= 0.5 / self.dx:
            raise ValueError(f"need n_min < n_max ≤ 1/(2·dx) = {0.5 / self.dx:g} cycles/m")
        return self

    def build(self, spacing: float, rng: np.random.Generator) -> TrackTerrain:
        """Correlated ISO 8608 profiles drawn from ``rng``, one per distinct leg track
        (`vtfic.terrain.iso8608.correlated_tracks`), as a road that starts 2 m behind x = 0 [m]; no features,
        so one flat phase."""
        ys = list(leg_positions(spacing)[1])
        x, tracks = iso8608.correlated_tracks(
            self.road_class, ys, self.length, self.dx, rng, self.correlation_length, n_min=self.n_min, n_max=self.n_max
        )
        return TrackTerrain(road=TrackRoad(x - 2.0, tracks), reference_y=track_y("RM", spacing))


TerrainSpec = Annotated[
    FlatSpec | SingleSlopeSpec | RidgeSpec | TrapezoidSpec | CosineSpec | MultiSlopeSpec | MuddyRoadSpec | ISO8608Spec,
    Field(discriminator="kind"),
]
TERRAIN_KINDS = ("flat", "single-slope", "ridge", "trapezoid", "cosine", "multi-slope", "muddy-road", "iso8608")
__all__ = ["TerrainSpec", "TERRAIN_KINDS", "LEGS"]
