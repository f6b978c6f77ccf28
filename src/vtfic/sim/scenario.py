"""Scenarios: YAML files validated on load, and how to build a simulation from one.

The schema is documented in ``docs/scenarios.md``.  Units are SI except where
a key says otherwise (``period_ms``, ``step_ms``, ``stroke_mm``): the files are
edited by people; values are converted to SI here, at the edge.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np
import yaml
from pydantic import field_validator, model_validator

from .. import kernels
from ..control import PRESET_OPTIONS, ControllerParams, VTFICController, api, preset
from ..interfaces import DEFAULT_SPACING, GRAVITY, LEGS, leg_positions, track_y
from ..mujoco.params import MujocoParams
from ..plants.base import substeps
from ..plants.hexapod import HexapodPlant
from ..plants.single_leg import SingleLegPlant
from ..sensors.preview import PreviewSensor, PreviewSensorSpec, ScanGeometry
from ..terrain.field import TrackProfile
from ..terrain.raycast import TerrainCaster
from ..validation import ConfigError, Params, field, merge, nest, validated
from .compiled import compiled_plant
from .faults import FaultInjector, FaultSpec
from .terrain_specs import FlatSpec, TerrainSpec


# -- plant ----------------------------------------------------------------------
class ActuatorSpec(Params):
    """The legs' actuators (``plant.actuator``): an ideal velocity follower or a servo of bandwidth [Hz] and
    damping ratio [-], the plant's velocity limit [m/s] and the leg length range ``stroke_mm`` [mm]."""

    kind: Literal["ideal", "servo"] | None = field(
        None,
        doc="ideal velocity follower, or servo (leg: 2nd-order position servo; hexapod: first-order "
        "velocity lag); null: ideal on the leg, servo on the hexapod",
    )
    bandwidth_hz: float = field(50.0, unit="Hz", gt=0, le=1000)
    damping_ratio: float = field(0.9, unit="-", gt=0, le=5)
    velocity_limit: float = field(1.0, unit="m/s", gt=0, le=10)
    stroke_mm: tuple[float, float] = field((400.0, 1200.0), unit="mm", doc="leg length range (min, max)")

    def lag_bandwidth(self, plant_kind: str) -> float | None:
        """The bandwidth [Hz] of the legs' lag behind their commands on a plant of ``plant_kind``, or None for
        an ideal actuator: ``kind: ideal``, or the single leg's default (null), which is ideal there and a
        servo on the other plants."""
        ideal = self.kind == "ideal" or (plant_kind == "leg" and self.kind != "servo")
        return None if ideal else self.bandwidth_hz

    @model_validator(mode="after")
    def _stroke(self):
        lo, hi = self.stroke_mm
        if not 0 <= lo < hi:
            raise ValueError(f"stroke_mm = {list(self.stroke_mm)}: need 0 ≤ min < max [mm]")
        return self


class PlantSpec(Params):
    """The plant: ``leg`` (single leg, body at fixed height), ``hexapod`` (the reduced six-leg body, the
    default) or ``mujoco`` (the 3D robot with Stewart legs; needs ``pip install vtfic[mujoco]``)."""

    kind: Literal["leg", "hexapod", "mujoco"] = field("hexapod", doc="plant; `--plant` on the CLI overrides it")
    contact_model: Literal["P1", "P2"] | None = field(
        None,
        doc="P1 with the m^e term (single leg only), P2 spring-damper; null: P1 on the leg, P2 on the "
        "hexapod (whose body mass is explicit)",
    )
    m_e: float = field(66.7, unit="kg", ge=0, le=1e4, doc="P1 mass term (single leg)")
    b_e: float = field(4000.0, unit="N·s/m", gt=0, le=1e7)
    k_e: float = field(5000.0, unit="N/m", gt=0, le=1e8)
    step_ms: float | None = field(
        None,
        unit="ms",
        gt=0,
        le=10,
        doc="integration step; null: 0.25 ms (leg), "
        "0.5 ms (hexapod); the control period must be a whole multiple of it",
    )
    body_height: float = field(0.8, unit="m", gt=0, le=5, doc="single leg: hip height")
    actuator: ActuatorSpec = ActuatorSpec()
    mass: float | None = field(
        None, unit="kg", gt=0, le=1e5, doc="hexapod body mass; null: m = 6·F^d/g so that Σ F^d = m·g"
    )
    inertia_roll: float = field(70.0, unit="kg·m²", gt=0, le=1e5)
    inertia_pitch: float = field(125.0, unit="kg·m²", gt=0, le=1e5)
    spacing: float = field(
        DEFAULT_SPACING, unit="m", gt=0, le=10, doc="front–hind leg spacing l (also sets RM's track)"
    )
    wheel_radius: float = field(0.2, unit="m", ge=0, le=2)
    leg_length: float = field(0.8, unit="m", gt=0, le=5, doc="hexapod nominal leg length")
    mujoco: MujocoParams = field(MujocoParams(), doc="the MuJoCo robot (kind: mujoco), docs/mujoco.md")

    @model_validator(mode="after")
    def _consistent(self):
        if self.kind != "leg" and self.contact_model == "P1":
            raise ValueError(
                f"contact_model = 'P1' with kind = {self.kind!r}: the m^e term double-counts the "
                "explicit body mass; use 'P2' or null"
            )
        return self

    def resolved_contact(self) -> str:
        """The contact model in use: ``contact_model``, else ``P1`` (eq. 2 with the m^e term) on the single leg
        and ``P2`` (the spring-damper) on the others."""
        return self.contact_model or ("P1" if self.kind == "leg" else "P2")

    def step(self) -> float:
        """Integration step [s]."""
        if self.step_ms is not None:
            return self.step_ms * 1e-3
        return {"leg": 0.25, "hexapod": 0.5, "mujoco": 1.0}[self.kind] * 1e-3


# -- control and run ----------------------------------------------------------------
class ControlSpec(Params):
    """The controller (``control``): a preset or a controller of the API, the control period T ``period_ms``
    [ms], the nominal target force F^d [N] and ``options`` over the preset's."""

    preset: str = field(
        "vtfic",
        doc="the controller (key `preset` or `controller`): a preset ("
        + ", ".join(PRESET_OPTIONS)
        + "), an installed controller (entry point group "
        "vtfic.controllers), module:Class or file.py:Class (vtfic.control.api; docs/controllers.md)",
    )
    period_ms: float = field(1.0, unit="ms", gt=0, le=100)
    target_force: float = field(600.0, unit="N", gt=0, le=1e5, doc="nominal F^d")
    options: dict[str, Any] = field(
        {}, doc="nested ControllerParams overrides (impedance, fdfe, fcac), and a controller of the API's own fields"
    )

    @model_validator(mode="before")
    @classmethod
    def _controller_key(cls, data: Any) -> Any:
        """``controller`` is another name of ``preset``; given beside it (a scenario's preset and
        ``--set control.controller=…``), it wins."""
        if isinstance(data, dict) and "controller" in data:
            data = {**data, "preset": data["controller"]}
            del data["controller"]
        return data

    @field_validator("preset")
    @classmethod
    def _controller(cls, name: str) -> str:
        return api.checked_name(name)

    @property
    def controller(self) -> api.ControllerRef:
        """The controller this names (`vtfic.control.api.find`)."""
        return api.find(self.preset)


class TargetStep(Params):
    """A step of the nominal target F^d by ``delta`` [N] at ``time`` [s] (``target_steps``)."""

    time: float = field(1.0, unit="s", ge=0)
    delta: float = field(100.0, unit="N", doc="change of F^d at ``time``")


class RunSpec(Params):
    """Where a run starts and when it ends (``run``): the foot's start x [m], an end x [m] or a duration [s]
    (exactly one, checked by `Scenario`), the initial contact and the backend."""

    x_start: float = field(0.0, unit="m", ge=-10, le=100, doc="foot x at t = 0")
    x_end: float | None = field(None, unit="m", doc="stop when the foot reaches this x")
    duration: float | None = field(None, unit="s", gt=0, le=600, doc="or stop after this time")
    initial_contact: Literal["settled", "touching"] = field(
        "settled",
        doc="'settled': start at the static deflection that carries F^d; "
        "'touching': foot on the surface with zero contact force",
    )
    backend: Literal["numpy", "numba"] = field(
        "numba",
        doc="'numba': controller, reduced plants and terrain compiled, one compiled loop per run "
        "(the default); 'numpy': the same kernels run uncompiled (NUMBA_DISABLE_JIT=1) in the runner's Python "
        "loop, with the reduced plants' numpy code, for debugging (docs/backends.md). MuJoCo always steps its "
        "own physics",
    )


class SensorsSpec(Params):
    """Sensors beyond the legs' own: the forward terrain sensor (docs/preview.md)."""

    preview: PreviewSensorSpec = field(PreviewSensorSpec(), doc="the forward terrain sensor and its map")


class Scenario(Params):
    """A whole scenario: seed, forward speed v0 [m/s], plant, terrain, controller, run, steps of F^d and
    injected faults, validated together (one of ``run.x_end`` and ``run.duration``; on six legs
    6·F^d = m·g where ``plant.mass`` is given; the control period a whole multiple of the plant step; the
    target steps and the faults inside the run)."""

    name: str = "custom"
    description: str = ""
    seed: int = field(0, ge=0, doc="random seed (for random terrains and faults)")
    speed: float = field(1.0, unit="m/s", ge=0, le=10, doc="forward speed v0")
    plant: PlantSpec = PlantSpec()
    terrain: TerrainSpec = FlatSpec()
    control: ControlSpec = ControlSpec()
    run: RunSpec = RunSpec()
    target_steps: list[TargetStep] = field([], doc="steps of F^d during the run")
    faults: list[FaultSpec] = field([], doc="injected faults (docs/faults.md); none by default")
    sensors: SensorsSpec = SensorsSpec()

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
        if self.plant.kind != "leg" and self.plant.mass is not None:
            weight = self.plant.mass * GRAVITY
            if abs(6 * self.control.target_force - weight) > 1e-6 * weight:
                raise ValueError(
                    f"control.target_force = {self.control.target_force} N: six legs carry "
                    f"{6 * self.control.target_force:.1f} N but plant.mass = {self.plant.mass} kg "
                    f"weighs {weight:.1f} N; Σ F^d must equal m·g (set plant.mass: null to derive it) [N]"
                )
        try:
            substeps(period, self.plant.step())
        except ConfigError as exc:
            raise ValueError(f"control.period_ms / plant.step_ms: {exc}") from None
        total = self.duration()
        level = self.control.target_force
        for i, st in enumerate(self.target_steps):
            if st.time > total:
                raise ValueError(f"target_steps.{i}.time = {st.time}: must be ≤ the run's duration {total:.3f} s [s]")
            level += st.delta
            if level <= 0:
                raise ValueError(
                    f"target_steps.{i}.delta = {st.delta}: the target force would reach {level} N, must stay > 0 [N]"
                )
        legs = ("RM", "all") if self.plant.kind == "leg" else ("LF", "LM", "LH", "RH", "RM", "RF", "all")
        for i, f in enumerate(self.faults):
            if f.start >= total:
                raise ValueError(
                    f"faults.{i}.start = {f.start}: the fault window must begin inside the run "
                    f"(duration {total:.3f} s) [s]"
                )
            if getattr(f, "leg", "all") not in legs:
                raise ValueError(f"faults.{i}.leg = {f.leg!r}: the {self.plant.kind} plant has legs {', '.join(legs)}")
            if f.kind == "jitter" and f.max_steps >= round(self.control.period_ms / (self.plant.step() * 1e3)):
                raise ValueError(
                    f"faults.{i}.max_steps = {f.max_steps}: must be below the plant steps per "
                    f"control period ({round(self.control.period_ms / (self.plant.step() * 1e3))})"
                )
        return self

    def replace(self, changes: dict[str, Any] | None = None, **nested: Any) -> Scenario:
        """A validated copy with edits: dotted keys in ``changes`` and/or nested keyword values.

        ``sc.replace(speed=1.5, control={"preset": "ic"})`` or ``sc.replace({"plant.kind": "mujoco"})``;
        the result is validated as a whole (controller options included), so a bad edit raises
        `ConfigError` naming the key.
        """
        data = self.model_dump()
        for key, value in (changes or {}).items():
            data = merge(data, nest(key, value))
        data = merge(data, nested)
        out = validated(Scenario, data)
        out.controller_params()
        out.controller_options()
        return out

    def with_plant(self, kind: str) -> Scenario:
        """The same scenario on another plant kind."""
        if kind not in PLANT_KINDS:
            raise ConfigError(f"plant = {kind!r}: must be one of {', '.join(map(repr, PLANT_KINDS))}")
        return self if kind == self.plant.kind else self.replace(plant={"kind": kind})

    def duration(self) -> float:
        """Run length [s]."""
        if self.run.duration is not None:
            return self.run.duration
        # x_end: set when duration is not (the validator: exactly one of them)
        return (cast(float, self.run.x_end) - self.run.x_start) / self.speed

    def _stroke(self) -> list[float]:
        """The commanded foot position range in the controller's frame [m], from the leg's stroke."""
        lo, hi = (v * 1e-3 for v in self.plant.actuator.stroke_mm)
        if self.plant.kind == "leg":  # world foot height = hip height − leg length
            return [self.plant.body_height - hi, self.plant.body_height - lo]
        if self.plant.kind == "mujoco":  # the Stewart leg's level-plate range, not actuator.stroke_mm
            geo = self.plant.mujoco.geometry
            dmin, dmax = geo.level_depth_range()
            off = geo.fork_length + self.plant.wheel_radius
            return [-(dmax + off), -(dmin + off)]
        r = self.plant.wheel_radius  # foot relative to the hip plane = −leg length − r
        return [-hi - r, -lo - r]

    def _body_equations(self) -> dict:
        """The body monitor's mass, filter and noise levels (``REDUNDANCY``); its inertias come from the built
        plant (`build`)."""
        if self.plant.kind == "leg":
            return {}
        return {"mass": self.plant.mass, **REDUNDANCY[self.plant.kind]}

    def controller_params(self) -> ControllerParams:
        """The safety stack's and the built-in chain's parameters: the preset's (``ic``'s under a controller of
        the API, whose own fields are `controller_options`) with ``control.options`` and the plant's
        geometry, stroke, contact model and body equations."""
        c = self.control
        ref = c.controller
        _, options = api.split_options(ref, c.options)
        owns_foot = not ref.builtin and ref.level == "velocity" and not getattr(ref.cls, "attitude_correction", False)
        if owns_foot and "enabled" not in options.get("attitude", {}):
            options = merge(options, {"attitude": {"enabled": False}})  # the controller owns the foot
        geo = options.get("geometry", {}) if isinstance(options.get("geometry", {}), dict) else {}
        if "spacing" in geo and geo["spacing"] != self.plant.spacing:
            raise ConfigError(
                f"control.options.geometry.spacing = {geo['spacing']}: must equal plant.spacing "
                f"= {self.plant.spacing} (it is taken from the plant) [m]"
            )
        try:
            return preset(
                self.stack_preset(),
                **merge(
                    options,
                    {
                        "period": c.period_ms * 1e-3,
                        "target_force": c.target_force,
                        "geometry": {"spacing": self.plant.spacing},
                        "safety": {"stroke": self._stroke(), **options.get("safety", {})},
                        "redundancy": {**self._body_equations(), **options.get("redundancy", {})},
                        "fdfe": {
                            "slope": {
                                "observer_model": options.get("fdfe", {})
                                .get("slope", {})
                                .get("observer_model", self.plant.resolved_contact())
                            }
                        },
                    },
                ),
            )
        except ConfigError as exc:
            raise ConfigError(f"control.options: {exc}") from None

    def stack_preset(self) -> str:
        """The preset whose options the safety stack starts from: the named preset's; ``ic``'s under a controller
        of the API, except a residual one, which runs its ``base`` preset's stack and chain."""
        ref = self.control.controller
        return api.stack_preset(ref, None if ref.builtin else self.controller_options())

    def controller_options(self):
        """A controller of the API's own parameters (its ``Params`` from ``control.options``); None for a
        preset."""
        ref = self.control.controller
        if ref.builtin:
            return None
        own, _ = api.split_options(ref, self.control.options)
        return validated(ref.cls.Params, own, "control.options")


#: the body monitor per plant kind: its residual filter, and the residuals' noise levels — the peaks of
#: fault-free motion over the calibration runs (``vtfic.experiments.redundancy.calibrate``;
#: docs/redundancy.md), never tuned per scenario.  Short spikes — a wheel's touchdown within a period on the
#: reduced plant; MuJoCo's unsprung wheels and tilted contact normals at the terrain's kinks — are spread
#: by a slow filter below a persistent fault's level.
REDUNDANCY = {
    "hexapod": {"filter_hz": 20.0, "noise_heave": 6.0, "noise_pitch": 4.0, "noise_roll": 4.0, "noise_attitude": 0.005},
    "mujoco": {
        "filter_hz": 3.0,
        "noise_heave": 89.0,
        "noise_pitch": 140.0,
        "noise_roll": 83.0,
        "noise_attitude": 0.005,
    },
}


# -- loading ------------------------------------------------------------------------
def builtin_names() -> list[str]:
    """The built-in scenarios' names, sorted: the ``.yaml`` files of `vtfic.scenarios` without the suffix."""
    files = resources.files("vtfic.scenarios")
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".yaml"))


def _read_yaml(source: str) -> dict:
    path = Path(source)
    if source in builtin_names():
        text = resources.files("vtfic.scenarios").joinpath(source + ".yaml").read_text()
    elif path.suffix in (".yaml", ".yml") and path.exists():
        text = path.read_text()
    else:
        near = difflib.get_close_matches(source, builtin_names(), n=1, cutoff=0.6)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise ConfigError(
            f"scenario = {source!r}: not a built-in scenario ({', '.join(builtin_names())}) "
            f"nor an existing .yaml file{hint}"
        )
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"scenario {source!r}: malformed YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"scenario {source!r}: the top level must be a mapping of keys, got {type(data).__name__}")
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


@lru_cache(maxsize=64)
def _builtin(name: str) -> Scenario:
    return load_scenario(name)


def scenario(source: str) -> Scenario:
    """A validated scenario by built-in name or YAML path, to edit with `Scenario.replace`."""
    return _builtin(source) if source in builtin_names() else load_scenario(source)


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
    scenario.controller_options()
    return scenario


# -- building a simulation -----------------------------------------------------------
PLANT_KINDS = ("leg", "hexapod", "mujoco")
BACKENDS = ("numpy", "numba")


@dataclass(frozen=True)
class Resolved:
    """Every parameter of a scenario, resolved once: what plants, controller, metrics and figures read.

    The ground's contact parameters are those of the terrain where it overrides them
    (soft ground: the muddy road), else the plant's; nothing downstream resolves them again.
    """

    scenario: Scenario
    params: ControllerParams
    terrain: Any
    k_e: float  # [N/m] ground stiffness under the wheels
    b_e: float  # [N·s/m] ground damping
    mass: float  # [kg] six-leg body mass (m = 6·F^d/g unless given)
    initial_force: float  # [N] per leg at t = 0 (F^d when settled, 0 when touching)
    stroke: tuple[float, float]  # [m] leg length range (min, max)
    duration: float  # [s]
    x_range: tuple[float, float]  # [m] foot x of the reference leg at start and end
    target_steps: tuple[tuple[float, float], ...]  # (time [s], ΔF^d [N]), sorted
    backend: str

    def target(self, t: float) -> float:
        """F^d(t) [N]: the nominal target plus every step that has happened by t."""
        return self.params.target_force + sum(d for ts, d in self.target_steps if t >= ts - 1e-12)


def backend_of(scenario: Scenario, backend: str | None = None) -> str:
    """The backend a scenario runs on: ``backend`` if given, else ``VTFIC_BACKEND``, else ``run.backend``."""
    backend = backend or os.environ.get("VTFIC_BACKEND") or scenario.run.backend
    if backend not in BACKENDS:
        raise ConfigError(f"backend = {backend!r}: must be one of {', '.join(BACKENDS)}")
    return backend


def one_compiled_loop(scenario: Scenario, backend: str | None = None) -> bool:
    """Whether a run of ``scenario`` is one compiled loop: a reduced plant on ``numba`` without faults (a
    fault injector is Python, so a faulty run is the runner's loop over compiled parts).  A controller of the
    API runs in it too: a compiled step inside it, a plain-Python one called back from it
    (`vtfic.control.api.python_bridge`)."""
    return (
        backend_of(scenario, backend) == "numba"
        and scenario.plant.kind != "mujoco"
        and not scenario.faults
        and not scenario.sensors.preview.enabled  # the sensor and its map run in Python, period by period
    )


def resolve(scenario: Scenario, backend: str | None = None) -> Resolved:
    """Resolve a validated scenario.

    The backend is ``backend`` if given, else ``VTFIC_BACKEND`` (set by ``--backend`` on
    ``vtfic experiment`` and ``vtfic reproduce`` for all their runs), else ``run.backend``.
    """
    backend = backend_of(scenario, backend)
    params = scenario.controller_params()
    ps = scenario.plant
    terrain = scenario.terrain.build(ps.spacing, np.random.default_rng(scenario.seed))
    ground = terrain.ground
    k_e = ground.k_e if ground.k_e is not None else ps.k_e
    b_e = ground.b_e if ground.b_e is not None else ps.b_e
    mass = ps.mass if ps.mass is not None else 6.0 * params.target_force / GRAVITY
    f0 = params.target_force if scenario.run.initial_contact == "settled" else 0.0
    lo, hi = scenario.plant.actuator.stroke_mm
    duration = scenario.duration()
    x_start = scenario.run.x_start
    steps = tuple(sorted((float(s.time), float(s.delta)) for s in scenario.target_steps))
    return Resolved(
        scenario,
        params,
        terrain,
        float(k_e),
        float(b_e),
        float(mass),
        f0,
        (lo * 1e-3, hi * 1e-3),
        duration,
        (x_start, x_start + scenario.speed * duration),
        steps,
        backend,
    )


def _leg_plant(r: Resolved):
    sc, ps = r.scenario, r.scenario.plant
    act = ps.actuator
    return SingleLegPlant(
        TrackProfile(r.terrain, track_y("RM", ps.spacing)),
        sc.speed,
        contact_model=ps.resolved_contact(),
        m_e=ps.m_e,
        b_e=r.b_e,
        k_e=r.k_e,
        dt=ps.step(),
        x_start=sc.run.x_start,
        actuator=act.kind or "ideal",
        bandwidth_hz=act.bandwidth_hz,
        damping_ratio=act.damping_ratio,
        velocity_limit=act.velocity_limit,
        body_height=ps.body_height,
        stroke=r.stroke,
        initial_force=r.initial_force,
    )


def _hexapod_plant(r: Resolved):
    sc, ps = r.scenario, r.scenario.plant
    act = ps.actuator
    return HexapodPlant(
        r.terrain,
        sc.speed,
        mass=r.mass,
        inertia_roll=ps.inertia_roll,
        inertia_pitch=ps.inertia_pitch,
        spacing=ps.spacing,
        wheel_radius=ps.wheel_radius,
        k_e=r.k_e,
        b_e=r.b_e,
        dt=ps.step(),
        x_start=sc.run.x_start,
        bandwidth_hz=act.lag_bandwidth(ps.kind),
        velocity_limit=act.velocity_limit,
        stroke=r.stroke,
        leg_length=ps.leg_length,
        initial_force=r.initial_force,
    )


def _mujoco_plant(r: Resolved):
    try:
        from ..mujoco.plant import MujocoPlant
    except ImportError as exc:
        raise ConfigError(f"plant = 'mujoco' needs the MuJoCo extra: pip install 'vtfic[mujoco]' ({exc})") from None
    sc, ps = r.scenario, r.scenario.plant
    act = ps.actuator
    return MujocoPlant(
        r.terrain,
        sc.speed,
        params=ps.mujoco,
        mass=r.mass,
        spacing=ps.spacing,
        wheel_radius=ps.wheel_radius,
        k_e=r.k_e,
        b_e=r.b_e,
        dt=ps.step(),
        x_start=sc.run.x_start,
        x_end=r.x_range[1],
        velocity_limit=act.velocity_limit,
        bandwidth_hz=act.lag_bandwidth(ps.kind),
        initial_force=r.initial_force,
        period=r.params.period,
        backend=r.backend,
        centre_path_slope=r.params.fdfe.enabled and r.params.fdfe.slope.source == "oracle",
    )


#: the one plant registry: kind → builder from the resolved scenario
PLANTS: dict[str, Callable[[Resolved], Any]] = {"leg": _leg_plant, "hexapod": _hexapod_plant, "mujoco": _mujoco_plant}


class ResolvedView:
    """What a built simulation and a finished run both expose from their `Resolved`."""

    resolved: Resolved

    @property
    def scenario(self) -> Scenario:
        """The validated scenario."""
        return self.resolved.scenario

    @property
    def terrain(self):
        """The built terrain (the scenario's ``terrain`` built for the plant's leg spacing and the seed)."""
        return self.resolved.terrain

    @property
    def k_e(self) -> float:
        """Ground stiffness of the run [N/m] (the terrain's where it overrides the plant's)."""
        return self.resolved.k_e


@dataclass
class Built(ResolvedView):
    """A simulation ready to run (`build`): the plant, the controller (a built-in's
    `VTFICController` or a `Wrapped`), the resolved scenario completed by
    the plant's facts, the fault injector (None without ``faults:``) and whether the run is one compiled loop."""

    plant: Any
    controller: Any
    resolved: Resolved
    faults: FaultInjector | None = None
    compiled_loop: bool = False  # the run is one compiled loop (`one_compiled_loop`)


def _plant_facts(r: Resolved, section: str, facts: dict) -> Resolved:
    """``r`` with the controller options at the dotted ``section`` taking the built plant's ``facts``, each
    one the scenario's ``control.options`` does not give."""
    given = r.scenario.control.options
    for key in section.split("."):
        given = given.get(key, {})
    missing = {k: v for k, v in facts.items() if k not in given}
    return dataclasses.replace(r, params=r.params.replace(**nest(section, missing))) if missing else r


def plant_facts(r: Resolved, plant=None) -> api.PlantFacts:
    """What a controller may know of its robot (`vtfic.control.api.PlantFacts`): the built plant's own
    body inertia and contact depth where it has them (MuJoCo computes them from its model), else the
    scenario's plant section (the reduced robot, and the hardware, which reports none)."""
    ps, cp = r.scenario.plant, r.params
    six = ps.kind != "leg"
    inertia = getattr(plant, "body_inertia", None) or ((ps.inertia_roll, ps.inertia_pitch) if six else None)
    x, y = leg_layout(ps)
    sensor = r.scenario.sensors.preview
    return api.PlantFacts(
        leg_names=LEGS if six else ("RM",),
        leg_x=x,
        leg_y=y,
        period=cp.period,
        target_force=cp.target_force,
        mass=r.mass,
        inertia_roll=inertia[0] if inertia else None,
        inertia_pitch=inertia[1] if inertia else None,
        com_height=float(getattr(plant, "contact_depth", 0.0) or 0.0),
        velocity_limit=cp.impedance.velocity_limit,
        acceleration_limit=cp.safety.acceleration_limit,
        stroke=cast(tuple[float, float], tuple(cp.safety.stroke)) if cp.safety.stroke is not None else None,
        ground_stiffness=cp.fdfe.contact.k_e,
        ground_damping=cp.fdfe.contact.b_e,
        ground_mass=cp.fdfe.contact.m_e if ps.resolved_contact() == "P1" else 0.0,
        stack_params=cp,
        contact_radius=ps.wheel_radius if ps.kind == "mujoco" else 0.0,
        hip_height=hip_height(r.scenario),
        actuator_lag=actuator_lag(ps),
        preview=sensor if sensor.enabled else None,
        scan_geometry=scan_geometry(r.scenario) if sensor.enabled else None,
    )


def actuator_lag(ps: PlantSpec) -> float:
    """The time constant [s] of the legs' velocity lag (``plant.actuator``): 1/(2π·``bandwidth_hz``) for the
    hexapod's and MuJoCo's first-order lag and for the single leg's servo (a second-order position loop,
    taken as that lag), unless ``kind: ideal``; 0 for the single leg's default, the ideal actuator, whose
    velocity ramps to the command within the period."""
    bandwidth = ps.actuator.lag_bandwidth(ps.kind)
    return 0.0 if bandwidth is None else 1.0 / (2.0 * math.pi * bandwidth)


def hip_height(sc: Scenario) -> float:
    """The hip plane's (the body frame's origin's) nominal height above level ground [m]: the single leg's
    hip, the hexapod's leg length and wheel, the MuJoCo trunk's nominal depth, fork and wheel."""
    ps = sc.plant
    if ps.kind == "leg":
        return ps.body_height
    if ps.kind == "mujoco":
        return ps.mujoco.geometry.nominal_depth + ps.mujoco.geometry.fork_length + ps.wheel_radius
    return ps.leg_length + ps.wheel_radius


def leg_layout(ps: PlantSpec) -> tuple[np.ndarray, np.ndarray]:
    """The legs' (x, y) [m] in the body frame: the hexagon's six, or the single leg at RM's track."""
    if ps.kind == "leg":
        return np.zeros(1), np.array([track_y("RM", ps.spacing)])
    return leg_positions(ps.spacing)


def scan_geometry(sc: Scenario) -> ScanGeometry:
    """The forward sensor's beams (`ScanGeometry`), one column per distinct leg track."""
    return ScanGeometry.of(sc.sensors.preview, np.unique(leg_layout(sc.plant)[1]), hip_height(sc))


def mount_preview_sensor(r: Resolved, plant) -> None:
    """The scenario's forward sensor on ``plant``, casting its rays against the plant's own ground (the
    terrain library on the reduced plants, the scene on MuJoCo; the approach's against the library on both),
    its errors drawn from the run's seed."""
    spec = r.scenario.sensors.preview
    if not spec.enabled:
        return
    geometry = scan_geometry(r.scenario)
    lo, hi = r.x_range
    library = TerrainCaster(r.terrain, geometry.track_y, (lo - 2.0, hi + spec.map_ahead + 2.0), spec.range_max * 1.5)
    scene = plant.preview_caster(geometry, spec.range_max * 1.5) if hasattr(plant, "preview_caster") else None
    seed = np.random.SeedSequence([r.scenario.seed, 0x5E])  # its own stream: the faults' draws stay as they were
    plant.preview_sensor = PreviewSensor(spec, geometry, scene or library, np.random.default_rng(seed), library)


#: the stack's keys the built plant's facts fill in unless the scenario gives them (`controller_for`)
PLANT_FACT_KEYS = {
    "redundancy": ("inertia_roll", "inertia_pitch", "leg_mass", "contact_depth"),
    "attitude.lqr": ("roll_inertia", "pitch_inertia", "mass", "com_height"),
}


def controller_for(r: Resolved, plant=None) -> tuple[Resolved, Any]:
    """The resolved scenario completed by its plant's facts, and its controller: the one place where both
    simulation (`build`) and the hardware host (`vtfic.hw.lockstep.run_against`) get them.

    The body equations take the plant's inertia, leg mass and contact depth unless the scenario gives them;
    so does the body LQR's model, with the resolved mass.  ``plant`` None (the hardware host, before the
    link is up): the scenario's plant section gives the facts."""
    facts = plant_facts(r, plant)
    inertia = (facts.inertia_roll, facts.inertia_pitch) if facts.inertia_roll is not None else ()
    body = dict(zip(("inertia_roll", "inertia_pitch"), inertia))
    r = _plant_facts(
        r, "redundancy", dict(body, leg_mass=getattr(plant, "leg_mass", 0.0), contact_depth=facts.com_height)
    )
    if r.params.attitude.lqr.enabled and inertia:
        r = _plant_facts(
            r,
            "attitude.lqr",
            dict(zip(("roll_inertia", "pitch_inertia"), inertia), mass=r.mass, com_height=facts.com_height),
        )
    legs = facts.leg_names
    ref = r.scenario.control.controller
    if ref.builtin:
        return r, VTFICController(r.params, (len(legs),), legs)
    # the facts with the stack as completed above (the plant's facts touch no other value they hold)
    return r, api.Wrapped(
        ref, r.scenario.controller_options(), r.params, dataclasses.replace(facts, stack_params=r.params)
    )


def build(scenario: Scenario, plant_kind: str | None = None, backend: str | None = None) -> Built:
    """Plant, controller and fault injector of a scenario (``plant_kind`` overrides its plant)."""
    if plant_kind is not None:
        scenario = scenario.with_plant(plant_kind)
    r = resolve(scenario, backend)
    if r.backend == "numpy" and kernels.compiled():
        raise ConfigError(
            "run.backend = numpy is the kernels' one source run uncompiled, which needs "
            "NUMBA_DISABLE_JIT=1 before Python starts: the CLI's --backend numpy sets it, and "
            "vtfic.sim.api.run_scenario runs such a scenario in an uncompiled child process"
        )
    compiled = r.backend == "numba" and scenario.plant.kind != "mujoco"
    if compiled:
        plant = compiled_plant(PLANTS[scenario.plant.kind](r))
    else:
        plant = PLANTS[scenario.plant.kind](r)
    mount_preview_sensor(r, plant)
    r, controller = controller_for(r, plant)
    legs = tuple(plant.leg_names)
    injector = (
        FaultInjector(scenario.faults, scenario.seed, legs, r.params.period, plant.dt) if scenario.faults else None
    )
    return Built(plant, controller, r, injector, one_compiled_loop(scenario, r.backend))
