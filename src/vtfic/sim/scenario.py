"""Scenarios: YAML files validated on load, and how to build a simulation from one.

The schema is documented in ``docs/scenarios.md``.  Units are SI except where
a key says otherwise (``period_ms``, ``step_ms``, ``stroke_mm``): the files are
edited by people; values are converted to SI here, at the edge.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Callable, Literal, Optional, Union

import yaml
from pydantic import Field, model_validator

from ..control import ControllerParams, PRESET_OPTIONS, VTFICController, preset
from ..plants.base import substeps
from ..plants.single_leg import SingleLegPlant
from ..terrain import CosineBump, Flat, Profile, paper_single_slope, ridge, trapezoid
from ..validation import ConfigError, Params, field, merge, nest, validated


# -- terrain ------------------------------------------------------------------
class FlatSpec(Params):
    kind: Literal["flat"] = "flat"
    level: float = field(0.0, unit="m", ge=-1, le=1, doc="ground height")

    def build(self) -> Profile:
        return Flat(self.level)


class SingleSlopeSpec(Params):
    """The paper's single slope (§4.1), corners rounded (see :mod:`vtfic.terrain.profiles`)."""

    kind: Literal["single-slope"] = "single-slope"
    height: float = field(0.1, unit="m", gt=0, le=0.5)
    length: float = field(0.725, unit="m", gt=0, le=10)
    meet_x: float = field(0.57, unit="m", ge=0, le=50, doc="x where the foot meets the slope")
    leave_x: float = field(1.42, unit="m", gt=0, le=60, doc="x where the foot leaves it")
    apex_radius: float = field(0.1, unit="m", ge=0, le=2)

    @model_validator(mode="after")
    def _fits(self):
        if self.leave_x - self.meet_x < self.length:
            raise ValueError(f"leave_x − meet_x = {self.leave_x - self.meet_x:.3f} m must be ≥ length "
                             f"= {self.length} m [m]")
        return self

    def build(self) -> Profile:
        return paper_single_slope(self.height, self.length, self.meet_x, self.leave_x, self.apex_radius)


class RidgeSpec(Params):
    kind: Literal["ridge"] = "ridge"
    start: float = field(0.6, unit="m", ge=0, le=50)
    length: float = field(0.725, unit="m", gt=0, le=10)
    height: float = field(0.1, unit="m", gt=0, le=0.5)
    base_radius: float = field(0.0, unit="m", ge=0, le=5)
    apex_radius: float = field(0.0, unit="m", ge=0, le=5)

    def build(self) -> Profile:
        return ridge(self.start, self.length, self.height, self.base_radius, self.apex_radius)


class TrapezoidSpec(Params):
    kind: Literal["trapezoid"] = "trapezoid"
    start: float = field(0.4, unit="m", ge=0, le=50)
    rise: float = field(0.44, unit="m", gt=0, le=10)
    top: float = field(0.1, unit="m", gt=0, le=10)
    fall: float = field(0.44, unit="m", gt=0, le=10)
    height: float = field(0.12, unit="m", gt=0, le=0.5)
    corner_radius: float = field(0.05, unit="m", ge=0, le=5)

    def build(self) -> Profile:
        return trapezoid(self.start, self.rise, self.top, self.fall, self.height, self.corner_radius)


class CosineSpec(Params):
    kind: Literal["cosine"] = "cosine"
    start: float = field(0.5, unit="m", ge=0, le=50)
    length: float = field(0.8, unit="m", gt=0, le=10)
    height: float = field(0.1, unit="m", gt=0, le=0.5)

    def build(self) -> Profile:
        return CosineBump(self.start, self.length, self.height)


TerrainSpec = Annotated[Union[FlatSpec, SingleSlopeSpec, RidgeSpec, TrapezoidSpec, CosineSpec],
                        Field(discriminator="kind")]


# -- plant ----------------------------------------------------------------------
class ActuatorSpec(Params):
    kind: Literal["ideal", "servo"] = field("ideal", doc="ideal velocity follower or position servo")
    bandwidth_hz: float = field(20.0, unit="Hz", gt=0, le=1000)
    damping_ratio: float = field(0.9, unit="-", gt=0, le=5)
    velocity_limit: float = field(1.0, unit="m/s", gt=0, le=10)
    stroke_mm: tuple[float, float] = field((400.0, 1200.0), unit="mm", doc="leg length range (min, max)")

    @model_validator(mode="after")
    def _stroke(self):
        lo, hi = self.stroke_mm
        if not 0 <= lo < hi:
            raise ValueError(f"stroke_mm = {list(self.stroke_mm)}: need 0 ≤ min < max [mm]")
        return self


class LegPlantSpec(Params):
    kind: Literal["leg"] = "leg"
    contact_model: Literal["P1", "P2"] = field("P1", doc="P1 with the m^e term, P2 spring-damper")
    m_e: float = field(66.7, unit="kg", ge=0, le=1e4)
    b_e: float = field(4000.0, unit="N·s/m", gt=0, le=1e7)
    k_e: float = field(5000.0, unit="N/m", gt=0, le=1e8)
    step_ms: float = field(0.25, unit="ms", gt=0, le=10, doc="integration step; the control period "
                           "must be a whole multiple of it")
    body_height: float = field(0.8, unit="m", gt=0, le=5)
    actuator: ActuatorSpec = ActuatorSpec()


# -- control and run ----------------------------------------------------------------
class ControlSpec(Params):
    preset: str = field("vtfic", doc="one of: " + ", ".join(PRESET_OPTIONS))
    period_ms: float = field(1.0, unit="ms", gt=0, le=100)
    target_force: float = field(600.0, unit="N", gt=0, le=1e5, doc="nominal F^d")
    options: dict[str, Any] = field({}, doc="nested ControllerParams overrides (impedance, fdfe, fcac)")

    @model_validator(mode="after")
    def _preset(self):
        if self.preset not in PRESET_OPTIONS:
            raise ValueError(f"preset = {self.preset!r}: must be one of {', '.join(PRESET_OPTIONS)}")
        return self


class TargetStep(Params):
    time: float = field(1.0, unit="s", ge=0)
    delta: float = field(100.0, unit="N", doc="change of F^d at ``time``")


class RunSpec(Params):
    x_start: float = field(0.0, unit="m", ge=-10, le=100, doc="foot x at t = 0")
    x_end: Optional[float] = field(None, unit="m", doc="stop when the foot reaches this x")
    duration: Optional[float] = field(None, unit="s", gt=0, le=600, doc="or stop after this time")
    initial_contact: Literal["settled", "touching"] = field(
        "settled", doc="'settled': start at the static deflection that carries F^d; "
        "'touching': foot on the surface with zero contact force")


class Scenario(Params):
    name: str = "custom"
    description: str = ""
    seed: int = field(0, ge=0, doc="random seed (for random terrains and faults)")
    speed: float = field(1.0, unit="m/s", ge=0, le=10, doc="forward speed v0")
    plant: LegPlantSpec = LegPlantSpec()
    terrain: TerrainSpec = FlatSpec()
    control: ControlSpec = ControlSpec()
    run: RunSpec = RunSpec()
    target_steps: list[TargetStep] = field([], doc="steps of F^d during the run")

    @model_validator(mode="after")
    def _consistent(self):
        run = self.run
        if (run.x_end is None) == (run.duration is None):
            raise ValueError("run: give exactly one of x_end [m] or duration [s]")
        if run.x_end is not None:
            if self.speed <= 0:
                raise ValueError(f"speed = {self.speed}: must be > 0 when run.x_end is used [m/s]")
            if run.x_end <= run.x_start:
                raise ValueError(f"run.x_end = {run.x_end}: must be > run.x_start = {run.x_start} [m]")
        period = self.control.period_ms * 1e-3
        try:
            substeps(period, self.plant.step_ms * 1e-3)
        except ConfigError as exc:
            raise ValueError(f"control.period_ms / plant.step_ms: {exc}") from None
        total = self.duration()
        level = self.control.target_force
        for i, st in enumerate(self.target_steps):
            if st.time > total:
                raise ValueError(f"target_steps.{i}.time = {st.time}: must be ≤ the run's duration "
                                 f"{total:.3f} s [s]")
            level += st.delta
            if level <= 0:
                raise ValueError(f"target_steps.{i}.delta = {st.delta}: the target force would reach "
                                 f"{level} N, must stay > 0 [N]")
        return self

    def duration(self) -> float:
        """Run length [s]."""
        if self.run.duration is not None:
            return self.run.duration
        return (self.run.x_end - self.run.x_start) / self.speed

    def controller_params(self) -> ControllerParams:
        c = self.control
        try:
            return preset(c.preset, **merge(c.options, {"period": c.period_ms * 1e-3,
                                                        "target_force": c.target_force}))
        except ConfigError as exc:
            raise ConfigError(f"control.options: {exc}") from None


# -- loading ------------------------------------------------------------------------
def builtin_names() -> list[str]:
    files = resources.files("vtfic.scenarios")
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".yaml"))


def _read_yaml(source: str) -> dict:
    path = Path(source)
    if source in builtin_names():
        text = resources.files("vtfic.scenarios").joinpath(source + ".yaml").read_text()
    elif path.suffix in (".yaml", ".yml") and path.exists():
        text = path.read_text()
    else:
        raise ConfigError(f"scenario = {source!r}: not a built-in scenario ({', '.join(builtin_names())}) "
                          "nor an existing .yaml file")
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"scenario {source!r}: malformed YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"scenario {source!r}: the top level must be a mapping of keys, got "
                          f"{type(data).__name__}")
    return data


def parse_set(assignment: str) -> dict:
    """``"control.period_ms=2"`` → ``{"control": {"period_ms": 2}}`` (value parsed as YAML)."""
    if "=" not in assignment:
        raise ConfigError(f"--set {assignment!r}: expected key=value (dotted keys reach nested fields)")
    key, raw = assignment.split("=", 1)
    if not key.strip():
        raise ConfigError(f"--set {assignment!r}: empty key")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    return nest(key.strip(), value)


def load_scenario(source: str, sets: tuple[str, ...] | list[str] = (), **overrides: Any) -> Scenario:
    """A validated scenario from a built-in name or a YAML path, with ``--set`` overrides applied.

    The whole scenario, controller options included, is validated before it is returned.
    """
    data = _read_yaml(source)
    for s in sets:
        data = merge(data, parse_set(s))
    data = merge(data, overrides)
    scenario = validated(Scenario, data)
    scenario.controller_params()  # validate the controller options now, not at run time
    return scenario


# -- building a simulation -----------------------------------------------------------
@dataclass
class Built:
    plant: Any
    controller: VTFICController
    terrain: Profile
    duration: float
    target: Callable[[float], float]
    x_range: tuple[float, float]


def build(scenario: Scenario, plant_kind: str | None = None) -> Built:
    """Plant, controller, terrain and target schedule for a scenario."""
    kind = plant_kind or scenario.plant.kind
    if kind != "leg":
        raise ConfigError(f"plant = {kind!r}: must be one of 'leg'")
    params = scenario.controller_params()
    terrain = scenario.terrain.build()
    ps = scenario.plant
    act = ps.actuator
    initial = params.target_force if scenario.run.initial_contact == "settled" else 0.0
    plant = SingleLegPlant(
        terrain, scenario.speed, contact_model=ps.contact_model, m_e=ps.m_e, b_e=ps.b_e, k_e=ps.k_e,
        dt=ps.step_ms * 1e-3, x_start=scenario.run.x_start, actuator=act.kind,
        bandwidth_hz=act.bandwidth_hz, damping_ratio=act.damping_ratio, velocity_limit=act.velocity_limit,
        body_height=ps.body_height, stroke=(act.stroke_mm[0] * 1e-3, act.stroke_mm[1] * 1e-3),
        initial_force=initial)
    steps = sorted((s.time, s.delta) for s in scenario.target_steps)
    f0 = params.target_force

    def target(t: float) -> float:
        return f0 + sum(d for ts, d in steps if t >= ts - 1e-12)

    duration = scenario.duration()
    x_end = scenario.run.x_start + scenario.speed * duration
    return Built(plant, VTFICController(params, (len(plant.leg_names),)), terrain, duration, target,
                 (scenario.run.x_start, x_end))
