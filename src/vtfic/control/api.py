"""The controller API: what a controller is, for a user's controller as for the built-ins.

A controller is a class with four things (see ``docs/controllers.md`` for a tutorial):

``Params``
    a parameter model, a subclass of `vtfic.validation.Params` (pydantic), whose fields carry
    their units and ranges with `vtfic.validation.field`.  ``--set control.options.<field>=…``
    sets them, ``vtfic sweep`` and ``vtfic tune`` search over them, and a bad value is refused with the
    field, the value, the range and the unit.
``level``
    ``"target"``: the step returns per-leg target forces [N], which the built-in impedance law (eq. 17)
    tracks, as FDFE/FCAC and skyhook do; ``"velocity"``: it returns per-leg foot velocity commands [m/s]
    (Z up), which replace the law; ``"residual"``: per-leg offsets [N] added to the target F^di of a built-in
    preset's chain, the one its ``Params`` field ``base`` names (a residual policy); the stack is then that
    preset's, so zero offsets run the preset exactly.
``init(params, plant, observation) -> state``
    the state at the start of a run from the plant's facts (`PlantFacts`) and the first
    (checked) `Observation`.  The state is anything the controller likes (a dict, an array).
``step(params, state, observation) -> (state, output, diagnostics)``
    one control period: ``output`` is one value per leg (shape ``(n_legs,)``), ``diagnostics`` a dict of
    named per-leg arrays (or scalars), logged with the run (``diag.<name>`` in ``timeseries``).

The safety layer wraps every controller, whoever wrote it (`Wrapped`): the measurement checks and
the body monitor run before the step, so it sees checked values; the supervisor's degraded modes, the
attitude envelope, the body terms of the shared stack and the output guard run after it.  A leg the
supervisor has taken out of normal mode runs IC's law with the nominal target (or holds), whatever the
controller asked; a non-finite output hands its leg to IC for that period; the guard keeps every command
within the velocity, acceleration and stroke limits.  So a controller can never command beyond the
limits, and never emits NaN.

The stack's own options (``safety``, ``redundancy``, ``envelope``, ``attitude``, ``impedance``, …: the
sections of `vtfic.control.params.ControllerParams`) are set beside the controller's own fields in
``control.options``; a controller field may not take one of their names.  At the ``"velocity"`` level the
stack's attitude correction is off unless ``attitude.enabled`` is given: the controller owns the foot; a class
that sets ``attitude_correction = True`` keeps it on (``preview-mpc``, a per-leg plan that leaves the body's
height and attitude to the stack).

**A compiled step.**  A step written in numba-compatible numpy and marked `compiled_step` runs inside the
compiled loop of the reduced plants, one run as a batch of them (``vtfic sweep``, ``leaderboard``),
instead of the runner's Python loop; on MuJoCo and the hardware the same compiled function is called from
the Python loop.  Its form is fixed, so that one compiled loop serves every such controller
(`STEP_SIGNATURE`): ``step(p, state, force, height, velocity, body, info, modes, out, diag)``, arrays only,
returning nothing.  ``p`` holds the ``Params``' fields as floats in their declared order (`param_slots`
names them), ``state`` is the 1-D float array ``init`` returned (changed in place), ``body`` the body
measurement (8,) (zeros on the single leg), ``info`` (speed [m/s], time [s], nominal target F^d [N]), ``out``
the output per leg, ``diag`` (k, n) the diagnostics the class names in ``diagnostics``.  A step that raises
stops its run at that period, inside the compiled loop too (`vtfic.sim.compiled.STEP_EXCEPTIONS`); an index
out of range is not checked; a NaN output hands its leg to IC, as everywhere.
``examples/controllers/force_pd_numba.py`` is one; ``NUMBA_DISABLE_JIT=1`` runs it as Python.

A controller is named where a preset is named (``--controller``, ``control.controller`` in a scenario):
``package.module:Class``, ``path/to/file.py:Class``, the name of an entry point of the group
``vtfic.controllers`` (`find`), or a file that a loader of the group ``vtfic.controller_files``
(keyed by the file's suffix) turns into a controller class: ``policy.onnx``, a trained policy
(`vtfic.gym.policy`, the gym extra).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import importlib
import importlib.metadata
import importlib.util
import itertools
import sys
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import Any, cast

import numba
import numpy as np
from numba import types
from numba.core.errors import NumbaExperimentalFeatureWarning
from numba.experimental.function_type import _get_wrapper_address
from pydantic import BaseModel

from ..interfaces import LEGS, MODE_NAMES, Command, Measurement
from ..kernels import entry_point
from ..sensors.preview import PreviewSensorSpec, ScanGeometry
from ..validation import ConfigError, field_bounds, merge, validated
from . import compiled as core
from .controller import VTFICController
from .params import ControllerParams
from .presets import PRESET_OPTIONS
from .terrain_map import TerrainMap, TerrainPreview

LEVELS = {"target": 1, "velocity": 2, "residual": 3}
ENTRY_POINT_GROUP = "vtfic.controllers"
#: suffix (``onnx``) → a function of the file's path that returns a controller class
FILE_LOADER_GROUP = "vtfic.controller_files"
#: the stack's option sections (ControllerParams' fields): a controller's own field may not take one
STACK_SECTIONS = tuple(ControllerParams.model_fields)


#: a compiled step's form (`compiled_step`): (p, state, force, height, velocity, body, info, modes, out, diag)
STEP_SIGNATURE = types.void(
    *(types.float64[::1],) * 7,
    types.int64[::1],
    types.float64[::1],
    types.float64[:, ::1],
)
# the compiled loops take a compiled step as a first-class function, one loop for every such step
warnings.filterwarnings("ignore", category=NumbaExperimentalFeatureWarning, message=".*[Ff]irst-class function")


class CompiledStep(types.WrapperAddressProtocol):
    """A controller's step compiled by numba with `STEP_SIGNATURE` (`compiled_step`).

    The compiled loops take it as a first-class function (numba's wrapper-address protocol), so the loop
    is compiled, and cached, once for every compiled controller; calling it from Python calls the compiled
    function (under ``NUMBA_DISABLE_JIT=1``, the plain Python one)."""

    def __init__(self, fn: Callable[..., None]):
        self.py_func = fn
        self.__doc__, self.__name__, self.__qualname__ = fn.__doc__, fn.__name__, fn.__qualname__
        try:
            self.dispatcher = numba.njit(STEP_SIGNATURE, cache=True)(fn)
        except numba.core.errors.NumbaError as exc:
            lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
            raise ConfigError(
                f"compiled_step {fn.__qualname__}: numba cannot compile it: {' '.join(lines[:3])} "
                "(NUMBA_DISABLE_JIT=1 runs it as Python, to debug it)"
            ) from None
        # the runner's own calls pass arrays of exactly the signature's types: skip the dispatcher's typing
        overloads = getattr(self.dispatcher, "overloads", None)  # None under NUMBA_DISABLE_JIT=1
        self.entry = overloads[STEP_SIGNATURE.args].entry_point if overloads is not None else fn

    def __wrapper_address__(self) -> int:
        return _get_wrapper_address(self.dispatcher, STEP_SIGNATURE)

    def signature(self):
        """`STEP_SIGNATURE`."""
        return STEP_SIGNATURE

    def __call__(self, *args: Any) -> None:
        self.dispatcher(*args)


def compiled_step(fn: Callable[..., None]) -> CompiledStep:
    """Mark a controller's ``step`` as numba-compatible: it is compiled now with `STEP_SIGNATURE`, and runs
    inside the compiled loops (the module docstring gives its arguments)."""
    return CompiledStep(fn)


def param_slots(params: type[BaseModel]) -> type[IntEnum]:
    """The slots of a ``Params`` model's fields in a compiled step's ``p``: ``P = param_slots(MyParams)``,
    then ``p[P.k_pitch]`` (numba compiles an IntEnum's members in as constants)."""
    # the functional API returns the class; mypy types the call as an instance
    return cast(type[IntEnum], IntEnum(f"{params.__name__}Slots", list(params.model_fields), start=0))


def packed_params(params: BaseModel) -> np.ndarray:
    """A ``Params`` instance as a compiled step's ``p``: its fields as floats, in their declared order; a
    field that is not a number is refused in one line."""
    values = []
    for name in type(params).model_fields:
        value = getattr(params, name)
        if isinstance(value, bool | int | float):
            values.append(float(value))
        else:
            raise ConfigError(
                f"{type(params).__qualname__}.{name} = {value!r}: a compiled step's parameters must be numbers"
            )
    return np.array(values, dtype=float)


class ControllerFailure(RuntimeError):
    """A controller of the API raised, or returned an output of the wrong shape: the run stops here.

    The message names the controller and the control period; the runner records the stop."""

    def __init__(self, controller: str, period: int, time: float, why: str):
        self.controller, self.period, self.time = controller, period, time
        super().__init__(f"controller {controller} failed at period {period} (t = {time:.3f} s): {why}")


@dataclass(frozen=True)
class PlantFacts:
    """What a controller may know of the robot it runs on (SI), from the resolved scenario and the plant.

    Leg arrays are in the leg order ``leg_names`` (six legs: ``[LF, LM, LH, RH, RM, RF]``)."""

    leg_names: tuple[str, ...]
    leg_x: np.ndarray  # [m] legs' x in the body frame (forward)
    leg_y: np.ndarray  # [m] legs' y in the body frame (left)
    period: float  # [s] control period T
    target_force: float  # [N] nominal target F^d per leg at t = 0
    mass: float  # [kg] body mass carried by the legs
    inertia_roll: float | None  # [kg·m²] about x (None: the single leg)
    inertia_pitch: float | None  # [kg·m²] about y
    com_height: float  # [m] the wheel contacts' depth below the centre of mass
    velocity_limit: float  # [m/s] |Ẋ^c| limit of the guard
    acceleration_limit: float  # [m/s²] |ΔẊ^c|/T limit of the guard
    stroke: tuple[float, float] | None  # [m] commanded foot position range (leg frame); None: unlimited
    ground_stiffness: float  # [N/m] the controller's model of k^e
    ground_damping: float  # [N·s/m] its b^e
    stack_params: ControllerParams | None = None  # the safety stack's resolved parameters (BuiltinTargets)
    contact_radius: float = 0.0  # [m] the disc the ground's profile is dilated by where the wheel meets it: the
    #                             wheel's on MuJoCo, 0 on the reduced plants (a point contact under the hub)
    hip_height: float = 0.0  # [m] the body frame's origin above level ground at the nominal pose
    ground_mass: float = 0.0  # [kg] its m^e: the single leg's P1 contact (eq. 2), 0 under the others' P2
    actuator_lag: float = 0.0  # [s] the time constant of the foot's first-order lag behind its velocity command
    #                           (plant.actuator's bandwidth: 1/(2π·f)); 0: the foot follows within the period
    preview: PreviewSensorSpec | None = None  # the forward terrain sensor (None: none mounted)
    scan_geometry: ScanGeometry | None = None  # its beams, one column per track in ``scan_geometry.track_y``

    @property
    def n_legs(self) -> int:
        """The number of legs, ``len(leg_names)``."""
        return len(self.leg_names)


@dataclass(frozen=True)
class Observation(Measurement):
    """What a controller sees each period: the `Measurement` after the safety
    layer's checks (a rejected sample replaced by the last good value, a force judged wrong by the body
    monitor by its estimate), with the nominal target F^d(t) [N] and the legs' supervisor modes of the last
    period (`vtfic.interfaces.MODE_NAMES`: 0 normal, 1 IC, 2 estimated, 3 hold, 4 stop).  A controller whose
    class sets ``reads_preview = True`` also gets ``preview``, the terrain map's ground ahead of each leg
    (`vtfic.control.terrain_map.TerrainPreview`); the scenario must mount the sensor (``sensors.preview``),
    unless the class also sets ``preview_optional = True``: its ``preview`` is then None without a sensor."""

    target_force: float = 0.0
    modes: np.ndarray | None = None
    preview: TerrainPreview | None = None


@dataclass(frozen=True)
class ControllerRef:
    """A controller by name: a built-in preset (``cls`` None) or a class of this API, and where it came from."""

    name: str
    cls: Any = None
    source: str = "preset"  # preset | module | file | entry point

    @property
    def builtin(self) -> bool:
        """Whether this is a built-in preset (no class of this API)."""
        return self.cls is None

    @property
    def label(self) -> str:
        """A short name for titles and directory names: the preset's, or the class's."""
        return self.name if self.cls is None else self.cls.__name__

    @property
    def level(self) -> str:
        """What the controller's step returns: ``"target"`` (a preset's), ``"velocity"`` or ``"residual"``
        (its class's ``level``)."""
        return "target" if self.cls is None else self.cls.level

    @property
    def compiled(self) -> bool:
        """Whether the class's step is a `compiled_step` (it then runs inside the compiled loops)."""
        return self.cls is not None and isinstance(self.cls.step, CompiledStep)


def _check_class(cls: Any) -> Any:
    if not isinstance(cls, type):
        raise ConfigError(f"names {type(cls).__name__}, not a controller class")
    params = getattr(cls, "Params", None)
    if not (isinstance(params, type) and issubclass(params, BaseModel)):
        raise ConfigError("the class needs a Params model (a subclass of vtfic.validation.Params)")
    level = getattr(cls, "level", None)
    if level not in LEVELS:
        raise ConfigError(f"level = {level!r}: must be one of {', '.join(map(repr, LEVELS))}")
    for method in ("init", "step"):
        if not callable(getattr(cls, method, None)):
            raise ConfigError(f"the class needs a method {method}(params, …)")
    if level == "residual" and "base" not in params.model_fields:
        raise ConfigError("a residual controller's Params needs a field base: the preset whose targets it offsets")
    if isinstance(getattr(cls, "step"), CompiledStep):  # noqa: B009 (cls is a type: mypy sees no step)
        names = getattr(cls, "diagnostics", ())
        if not (isinstance(names, tuple) and all(isinstance(k, str) for k in names)):
            raise ConfigError("a compiled step's class needs diagnostics: a tuple of the names of diag's rows")
    clash = sorted(set(params.model_fields) & set(STACK_SECTIONS))
    if clash:
        raise ConfigError(
            f"Params field {clash[0]!r} takes the name of a safety-stack section "
            f"({', '.join(STACK_SECTIONS)}); rename it"
        )
    return cls


def _load_file(path: Path) -> Any:
    key = "vtfic_user_" + hashlib.sha256(str(path).encode()).hexdigest()[:12]
    if key in sys.modules:
        return sys.modules[key]
    spec = importlib.util.spec_from_file_location(key, path)
    # the caller passes an existing .py file: a spec with a source loader
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[key] = module
    try:
        spec.loader.exec_module(module)
    except BaseException:
        del sys.modules[key]
        raise
    return module


@functools.lru_cache(maxsize=8)
def _installed(group: str, path: tuple[str, ...]) -> dict[str, Any]:
    """Entry point name → entry point of ``group`` among the distributions on ``path`` (``sys.path``): read
    once per path, since reading them costs about 13 ms (a leaderboard looked one up 2,400 times, 2.8 s)."""
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=group)}


def entry_points() -> dict[str, Any]:
    """The installed controllers: entry point name → its entry point (group ``vtfic.controllers``).  Read once
    per ``sys.path``: a package installed while a process runs is seen by the next process."""
    return dict(_installed(ENTRY_POINT_GROUP, tuple(sys.path)))


def file_loaders() -> dict[str, Any]:
    """The installed loaders of controller files: suffix → its entry point (group ``vtfic.controller_files``),
    read as `entry_points` is."""
    return dict(_installed(FILE_LOADER_GROUP, tuple(sys.path)))


def _loaded_suffix(name: str) -> str | None:
    """The suffix of a name that a file loader takes (``policy.onnx`` → ``onnx``), else None."""
    suffix = Path(name).suffix.lstrip(".")
    return suffix if suffix and suffix != "py" and ":" not in name and suffix in file_loaders() else None


def _absolute(file: str, beside: Path | None) -> Path:
    path = Path(file).expanduser()
    if beside is not None and not path.is_absolute() and (Path(beside) / path).is_file():
        path = Path(beside) / path
    return path.resolve()


def canonical(name: str, beside: Path | None = None) -> str:
    """A controller name as a scenario keeps it: a file path made absolute (a sweep's workers may start
    elsewhere), anything else unchanged.  ``beside``: a spec file's folder, against which a relative path
    is taken first (as a sweep's scenario path is)."""
    if _loaded_suffix(name):
        return str(_absolute(name, beside))
    path, sep, attr = name.rpartition(":")
    if sep and path.endswith(".py"):
        return f"{_absolute(path, beside)}:{attr}"
    return name


def find(name: str) -> ControllerRef:
    """The controller a name gives: a preset, ``module:Class``, ``file.py:Class`` or an entry point's name;
    a one-line `ConfigError` naming ``control.controller`` otherwise."""
    try:
        return lookup(name)
    except ConfigError as exc:
        raise ConfigError(f"control.controller = {name!r}: {exc}") from None


def checked_name(name: str) -> str:
    """A model validator's check of a controller name: the name as a scenario keeps it (`canonical`),
    or a ``ValueError`` with the reason alone (the model adds the field)."""
    name = canonical(name)
    try:
        lookup(name)  # refuses an unknown name, a missing file or a class that is no controller
    except ConfigError as exc:
        raise ValueError(str(exc)) from None
    return name


def lookup(name: str) -> ControllerRef:
    """`find` with the reason alone (a scenario's validator adds the field)."""
    if name in PRESET_OPTIONS:
        return ControllerRef(name)
    suffix = _loaded_suffix(name)
    if suffix:
        file = _absolute(name, None)
        if not file.is_file():
            raise ConfigError(f"no such file {file}")
        loader = file_loaders()[suffix]
        try:
            cls = loader.load()(file)
        except ConfigError:
            raise
        except Exception as exc:  # the loader or the file failed: one line
            raise ConfigError(f"loading {file} with {loader.value} failed: {type(exc).__name__}: {exc}") from None
        return ControllerRef(name, _check_class(cls), "file")
    path, sep, attr = name.rpartition(":")
    if sep:
        if not attr.isidentifier():
            raise ConfigError("expected module:Class or file.py:Class, the class name is missing")
        try:
            if path.endswith(".py"):
                file = Path(path).expanduser().resolve()
                if not file.is_file():
                    raise ConfigError(f"no such file {file}")
                module, source = _load_file(file), "file"
            else:
                module, source = importlib.import_module(path), "module"
        except ConfigError:
            raise
        except Exception as exc:  # the user's module failed to import: say so in one line
            raise ConfigError(f"importing {path} failed: {type(exc).__name__}: {exc}") from None
        if not hasattr(module, attr):
            raise ConfigError(f"{path} has no attribute {attr!r}")
        return ControllerRef(name, _check_class(getattr(module, attr)), source)
    eps = entry_points()
    if name in eps:
        try:
            cls = eps[name].load()
        except Exception as exc:
            raise ConfigError(f"loading entry point {eps[name].value} failed: {type(exc).__name__}: {exc}") from None
        return ControllerRef(name, _check_class(cls), "entry point")
    choices = ", ".join(list(PRESET_OPTIONS) + sorted(eps))
    files = "".join(f", file.{s}" for s in sorted(file_loaders()))
    raise ConfigError(f"must be a preset or an installed controller ({choices}), module:Class, file.py:Class{files}")


def split_options(ref: ControllerRef, options: dict) -> tuple[dict, dict]:
    """``control.options`` as (the controller's own fields, the safety stack's sections)."""
    if ref.builtin:
        return {}, dict(options)
    own = {k: v for k, v in options.items() if k in ref.cls.Params.model_fields}
    stack = {k: v for k, v in options.items() if k not in own}
    unknown = sorted(set(stack) - set(STACK_SECTIONS))
    if unknown:
        fields = ", ".join(list(ref.cls.Params.model_fields) + list(STACK_SECTIONS))
        raise ConfigError(
            f"control.options.{unknown[0]}: not a field of {ref.cls.__name__}.Params nor a stack "
            f"section (one of: {fields})"
        )
    return own, stack


def stack_preset(ref: ControllerRef, own: BaseModel | None) -> str:
    """The preset whose options the safety stack starts from: a built-in's own; for a controller of the API
    ``ic``'s, except a residual one, whose stack and chain are its ``base`` preset's (``own``: its Params)."""
    if ref.builtin:
        return ref.name
    # a controller of the API passes its Params (None only for a built-in, returned above); a residual
    # one's has a field base (_check_class)
    return cast(Any, own).base if ref.level == "residual" else "ic"


def option_bounds(ref: ControllerRef, key: str) -> tuple[float, float]:
    """The declared range of the option ``control.options.<key>``: a field of the controller's own
    ``Params``, else of the stack (`ControllerParams`); for ``{range: [uniform]}`` in a sweep or a
    tune."""
    own = ref.cls.Params if not ref.builtin and key.split(".")[0] in ref.cls.Params.model_fields else None
    return field_bounds(own or ControllerParams, key, f"control.options.{key}")


def _as_leg_array(value: Any, n: int) -> np.ndarray | None:
    arr = np.asarray(value, dtype=float)
    if arr.shape == ():
        return np.full(n, float(arr))
    return arr.reshape(n) if arr.size == n else None


#: the plain-Python steps that compiled loops call back (`python_bridge`), by slot
_BRIDGED: dict[int, Wrapped] = {}
_BRIDGE_SLOTS = itertools.count(1)


def _bridge_slot(controller: Wrapped) -> int:
    slot = next(_BRIDGE_SLOTS)
    _BRIDGED[slot] = controller
    return slot


def _call_back(p, state, force, height, velocity, body, info, modes, out, diag) -> None:
    _BRIDGED[int(p[0])]._bridged(force, height, velocity, body, info, modes, out)


def _bridge(p, state, force, height, velocity, body, info, modes, out, diag):
    with numba.objmode():  # the GIL taken, the arrays boxed: about 3 µs a period on the 2-core EPYC
        _call_back(p, state, force, height, velocity, body, info, modes, out, diag)


@functools.cache
def python_bridge() -> CompiledStep:
    """A compiled step that calls a plain-Python step back (`Wrapped._bridged`, the controller in the slot
    ``p[0]``), so that a controller of the API in plain Python runs inside the compiled loop: the plant, the
    checks and the stages compiled, only its own step in Python.  An exception there reaches the loop's
    `vtfic.sim.compiled.STEP_EXCEPTIONS` as any compiled step's does.  Compiled on first use."""
    return CompiledStep(_bridge)


def _terrain_map(ref: ControllerRef, facts: PlantFacts) -> TerrainMap | None:
    """The terrain map of a controller that reads the preview (its class's ``reads_preview``), else None."""
    if not getattr(ref.cls, "reads_preview", False):
        return None
    if facts.preview is None or facts.scan_geometry is None:
        if getattr(ref.cls, "preview_optional", False):  # it plans without the map where none is mounted
            return None
        raise ConfigError(
            f"control.controller = {ref.name}: it reads the terrain preview, so the scenario must mount the "
            "forward sensor: sensors.preview.enabled = true (allowed: true, false)"
        )
    if ref.compiled:
        raise ConfigError(
            f"control.controller = {ref.name}: a compiled step cannot read the terrain preview yet "
            "(allowed: a plain-Python step with reads_preview = True)"
        )
    geometry = facts.scan_geometry
    track = np.array([int(np.argmin(np.abs(geometry.track_y - y))) for y in facts.leg_y], dtype=np.int64)
    return TerrainMap(facts.preview, geometry, facts.leg_x, track, facts.contact_radius, facts.period, facts.hip_height)


class Wrapped:
    """A controller of the API inside the safety layer, with the interface every runner drives
    (`vtfic.control.VTFICController`'s: ``reset``, ``step(m, target_force) -> Command``,
    ``diagnostics`` and the counters).

    The stages around the controller's step are the compiled step the built-ins run
    (`vtfic.control.compiled.step_with`): its phase 1 (the checks) before the controller's step, its
    phase 2 (modes, body terms, law, guard) after it, on one robot; the step itself runs in Python (a
    compiled step is called from Python).  In a compiled loop (`compiled_loop`: a fault-free run on a
    reduced plant) the loop runs those stages itself and calls the step between them: a compiled step
    directly, a plain-Python one back through `python_bridge` (`_bridged`)."""

    def __init__(self, ref: ControllerRef, params: BaseModel, stack: ControllerParams, facts: PlantFacts):
        self.ref, self.user_params, self.params, self.facts = ref, params, stack, facts
        self.name = ref.name
        self.level = LEVELS[ref.level]
        self.leg_names = facts.leg_names
        self.n = facts.n_legs
        self.inner = core.CompiledController(stack, (self.n,), self.leg_names)
        self.diagnostic_names: tuple[str, ...] = ()
        self.diagnostics: dict[str, np.ndarray] = {}
        self.state: Any = None
        self.periods = 0
        self.compiled = ref.compiled  # its step is a compiled_step: arrays in, arrays out
        self._info = np.zeros(3)  # speed [m/s], time [s], nominal target [N] (a compiled loop's)
        if self.compiled:
            self.diagnostic_names = tuple(ref.cls.diagnostics)
            self._p = packed_params(params)
            self._udiag = np.zeros((len(self.diagnostic_names), self.n))
        self._ext = np.zeros((1, self.n))
        self._has_body = False
        self.terrain_map = _terrain_map(ref, facts)
        self._out = core.new_outputs(1, self.n)  # phase 1 writes no output: a scratch set
        self._work: tuple = ()
        self._time = 0.0
        # the compiled step's entry point for these buffers (kernels.entry_point)
        self._step_with: Callable[..., Any] | None = None

    # counters: the safety layer's
    non_finite_commands = property(lambda self: self.inner.non_finite_commands)
    rejected_samples = property(lambda self: self.inner.rejected_samples)
    guard_trips = property(lambda self: self.inner.guard_trips)
    mode_changes = property(lambda self: self.inner.mode_changes)
    monitor = property(lambda self: self.inner.monitor)
    guard_log = property(lambda self: self.inner.guard_log)

    def _observe(self, m: Measurement, target: float, has_body: bool) -> Observation:
        """The checked measurement the stage-0 kernel left in the work buffers."""
        force, height, velocity, body, speed = core.checked_inputs(self._work)
        modes = cast(core.ControllerState, self.inner.state).mode[0]  # set by inner.reset(m), before any check
        obs = self._observation(force, height, velocity, body, speed, m.time, m.terrain_slope, target, modes, has_body)
        if self.terrain_map is None:
            return obs
        return dataclasses.replace(obs, preview=self.terrain_map.preview(float(m.time)))

    @staticmethod
    def _observation(force, height, velocity, body, speed, time, slope, target, modes, has_body) -> Observation:
        """An `Observation` of checked values (copies: a controller may keep it)."""
        body_kw: dict[str, Any] = {}
        if has_body:
            z, pitch, roll, pr, rr = (float(v) for v in body[:5])
            f = body[5:8]
            body_kw = dict(
                body_height=z,
                pitch=pitch,
                roll=roll,
                pitch_rate=pr,
                roll_rate=rr,
                specific_force=None if not np.all(np.isfinite(f)) else f.copy(),
            )
        return Observation(
            force=force.copy(),
            foot_height=height.copy(),
            foot_velocity=velocity.copy(),
            speed=float(speed),
            time=float(time),
            terrain_slope=slope,
            target_force=float(target),
            modes=modes.copy(),
            **body_kw,
        )

    def _stages(self, has_body: bool, out: tuple, phase: int) -> None:
        """The compiled step's phase 1 (checks) or 2 (the rest) on the loaded measurement."""
        inner = self.inner
        args = (
            inner.packed.f,
            inner.packed.i,
            inner.state,
            *inner._in,
            inner._target,
            has_body,
            *out,
            self._work,
            self._ext,
            (self.level, phase),
            None,  # the step runs in Python between the phases
        )
        if self._step_with is None:
            self._step_with = entry_point(core.step_with, args)
        self._step_with(*args)

    def _check(self, m: Measurement) -> bool:
        """Load ``m`` and run phase 1 (the checks) on it; returns whether it has a body."""
        has_body = self._has_body = core.load_measurement(m, self.inner._in)
        self._stages(has_body, self._out, 1)
        return has_body

    def _fail(self, why: str) -> ControllerFailure:
        return ControllerFailure(self.name, self.periods, self._time, why)

    def reset(self, m: Measurement) -> None:
        """Start a run at the first measurement: reset the safety layer, check ``m`` and give the controller's
        ``init`` the plant's facts and the checked observation (its exception becomes a
        `ControllerFailure`)."""
        self.inner.reset(m)
        assert self.inner.state is not None  # inner.reset(m) just above set it
        self._work = core.scratch(self.n, self.inner.state.pred_w.shape[2])
        self.periods, self._time = 0, float(m.time)
        if self.terrain_map is not None:
            self.terrain_map.reset(m)
        # the checks of the first sample see it twice (reset, then the first step) and accept it
        obs = self._observe(m, self.facts.target_force, self._check(m))
        try:
            self.state = self.ref.cls.init(self.user_params, self.facts, obs)
        except Exception as exc:
            raise self._fail(f"init raised {type(exc).__name__}: {exc}") from exc
        if self.compiled:
            state = np.asarray(self.state, dtype=float) if self.state is not None else np.zeros(0)
            if state.ndim != 1:
                raise self._fail(f"init returned a state of shape {state.shape}: a compiled step's is 1-D")
            self.state = np.array(state, dtype=float, order="C")  # a copy the step owns
            self._udiag[:] = 0.0
        self._ext[:] = 0.0
        self.inner.reset(m)  # the checks' counters start from the first step, as for a built-in
        self.diagnostics = {k: np.zeros(self.n) for k in core.DIAGNOSTICS}

    def _compiled_step(self, time: float, target: float) -> tuple[np.ndarray, dict]:
        """A compiled step called from Python on the checked measurement in the work buffers, with the
        arrays the compiled loop passes it (`vtfic.control.compiled._compiled_user`); ``time`` [s],
        ``target`` the nominal F^d [N]."""
        force, height, velocity, body, speed = core.checked_inputs(self._work)
        self._info[0], self._info[1], self._info[2] = speed, time, target
        mode = cast(core.ControllerState, self.inner.state).mode[0]
        try:
            self.ref.cls.step.entry(
                self._p, self.state, force, height, velocity, body, self._info, mode, self._ext[0], self._udiag
            )
        except Exception as exc:
            raise self._fail(f"step raised {type(exc).__name__}: {exc}") from exc
        return self._ext[0], dict(zip(self.diagnostic_names, self._udiag.copy()))

    def compiled_loop(self, periods: int, slope: Callable[[], np.ndarray | None]) -> tuple:
        """What a compiled loop takes to run this controller (`vtfic.sim.compiled.hex_loop`): its output
        buffer, the stage, the step with its buffers, and a diagnostics log (k, periods, n).

        A compiled step runs in the loop itself.  A plain-Python step runs through `python_bridge`, a
        compiled step that calls back into Python (`_bridged`) with the checked arrays, so that the plant, the
        checks and the stages stay compiled; its diagnostics, whose names only its first step gives, are
        logged on the Python side.  ``slope()``: the plant's terrain slope now (``Observation.terrain_slope``,
        read while the loop calls back)."""
        if self.compiled:
            user = (self.ref.cls.step, self._p, self.state, self._udiag, self._info)
            return self._ext, (self.level, 0), user, np.zeros((len(self.diagnostic_names), periods, self.n))
        self._slot = _bridge_slot(self)
        self._bridge_periods, self._slope = periods, slope
        self._bridge_log: dict[str, np.ndarray] = {}
        user = (python_bridge(), np.array([float(self._slot)]), np.zeros(0), np.zeros((0, self.n)), self._info)
        return self._ext, (self.level, 0), user, np.zeros((0, periods, self.n))

    def _bridged(self, force, height, velocity, body, info, modes, out) -> None:
        """One period of a plain-Python step called back from a compiled loop (`python_bridge`): the same
        observation, checks of the output and diagnostics as `step`'s; a failure raises `ControllerFailure`."""
        self._time = float(info[1])
        obs = self._observation(
            force, height, velocity, body, info[0], info[1], self._slope(), info[2], modes, self._has_body
        )
        output, extra = self._user_step(obs)
        out[:] = output
        if self.periods == 0:
            self._bridge_log = {k: np.full((self._bridge_periods, self.n), np.nan) for k in extra}
        for name, values in extra.items():
            self._bridge_log[name][self.periods] = values
        self.periods += 1

    def logged_diagnostics(self, log: np.ndarray) -> dict[str, np.ndarray]:
        """A compiled loop's diagnostics log (k, periods, n) by name (the trajectory's ``diagnostics``); a
        plain-Python step's come from the Python side (and its bridge slot is freed)."""
        if self.compiled:
            return {name: log[i] for i, name in enumerate(self.diagnostic_names)}
        _BRIDGED.pop(self._slot, None)
        return self._bridge_log

    def _user_step(self, obs: Observation) -> tuple[np.ndarray, dict]:
        try:
            state, output, diag = self.ref.cls.step(self.user_params, self.state, obs)
        except Exception as exc:
            raise self._fail(f"step raised {type(exc).__name__}: {exc}") from exc
        out = _as_leg_array(output, self.n)
        if out is None:
            what = {1: "target forces [N]", 2: "foot velocities [m/s]", 3: "target offsets [N]"}[self.level]
            raise self._fail(
                f"step returned an output of shape {np.shape(output)}, expected ({self.n},) ({what} per leg)"
            )
        diag = dict(diag or {})
        if self.periods == 0:
            self.diagnostic_names = tuple(diag)
        extra = {}
        for k in self.diagnostic_names:
            arr = _as_leg_array(diag.get(k, np.nan), self.n)
            if arr is None:
                raise self._fail(f"diagnostic {k!r} has shape {np.shape(diag[k])}, expected ({self.n},) or a number")
            extra[k] = arr
        self.state = state
        return out, extra

    def step(self, m: Measurement, target_force=None) -> Command:
        """One control period: the checks (phase 1), the controller's step on the checked observation, then
        phase 2 with its output; returns the guarded command (foot velocity [m/s], position [m], acceleration
        [m/s²] per leg, and the stop flag).  ``target_force``: F^d(t) [N], default the stack's nominal target."""
        target = self.params.target_force if target_force is None else float(target_force)
        self._time = float(m.time)
        has_body = self._check(m)
        if self.terrain_map is not None and self.periods > 0:  # reset fused the first measurement's scans
            self.terrain_map.update(m)
        out: np.ndarray | tuple  # the controller's output, then the step's output buffers
        if self.compiled:  # arrays in, arrays out: no Observation to build
            out, extra = self._compiled_step(self._time, target)
        else:
            out, extra = self._user_step(self._observe(m, target, has_body))
        inner = self.inner
        self._ext[0] = out
        inner._target[0] = target
        v, x, a, stop, diag = out = core.new_outputs(1, self.n)  # fresh: a caller may keep the command
        self._stages(has_body, out, 2)
        self.diagnostics = core.named_diagnostics(diag, (self.n,))
        self.diagnostics.update({f"diag.{k}": val for k, val in extra.items()})
        self.periods += 1
        return Command(
            velocity=v.reshape(self.n),
            position=x.reshape(self.n),
            acceleration=a.reshape(self.n),
            stop=bool(stop.any()),
        )


class BuiltinTargets:
    """A built-in preset's target chain (FDFE, FCAC, skyhook, …: its per-leg F^di [N]) for a controller of the
    API that extends a built-in with a term of its own (``examples/controllers/extend_vtfic.py``).

    ``BuiltinTargets("vtfic", plant, **options)`` in ``init``, then ``targets(obs)`` once per period.  The
    chain takes the scenario's resolved stack (period, target, geometry, stroke, contact model) with the
    preset's options and ``options`` over them; it sees the observation the wrapper already checked.  Only
    its targets are used: a preset's body terms (``recommended``'s attitude correction) act on the foot
    velocity, which the stack of the wrapping controller owns."""

    def __init__(self, name: str, plant: PlantFacts, **options: Any):
        if name not in PRESET_OPTIONS:
            raise ConfigError(f"BuiltinTargets: preset = {name!r}: must be one of {', '.join(PRESET_OPTIONS)}")
        stack = plant.stack_params or ControllerParams()
        params = validated(ControllerParams, merge(merge(stack.model_dump(), PRESET_OPTIONS[name]), options))
        self.controller = VTFICController(params, (plant.n_legs,), plant.leg_names)
        self._started = False

    def targets(self, obs: Observation) -> np.ndarray:
        """This period's F^di per leg [N] for the nominal target ``obs.target_force``."""
        if not self._started:
            self.controller.reset(obs)
            self._started = True
        self.controller.step(obs, obs.target_force)
        return self.controller.diagnostics["F_di"].copy()


def describe(ref: ControllerRef) -> str:
    """One line for ``vtfic list``."""
    doc = (ref.cls.__doc__ or "").strip().splitlines()
    kind = f"{ref.source}, compiled step" if ref.compiled else ref.source
    return f"{ref.level}-level controller ({kind}){': ' + doc[0] if doc else ''}"


__all__ = [
    "STEP_SIGNATURE",
    "BuiltinTargets",
    "CompiledStep",
    "ControllerFailure",
    "ControllerRef",
    "LEGS",
    "MODE_NAMES",
    "Observation",
    "PlantFacts",
    "Wrapped",
    "canonical",
    "checked_name",
    "compiled_step",
    "describe",
    "entry_points",
    "find",
    "lookup",
    "option_bounds",
    "packed_params",
    "param_slots",
    "split_options",
    "stack_preset",
]
