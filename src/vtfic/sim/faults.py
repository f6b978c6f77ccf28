"""Fault injection between the plant and the controller (scenario key ``faults:``).

Each fault has a ``kind``, a window ``[start, end)`` [s] and, where it applies
to one leg, ``leg`` (a leg name or ``all``).  Off by default; every random
choice comes from a generator seeded by the scenario seed, so a faulty run is
as deterministic as a clean one.  Degrees and milliseconds appear only here,
in the file-facing parameters, and are converted to SI on use.

Sensor faults change what the controller *sees* (the true contact force is
still logged as ``F_e``, the reading as ``F_sensor``); link faults lose or
delay whole measurement packets (a lost packet repeats the last one, with its
old time stamp); ``jitter`` varies the real control period by whole plant
steps; actuator and ``hole`` faults act inside the plant; ``preview-*`` faults change the forward terrain
sensor's scans (docs/preview.md).
"""

from __future__ import annotations

from collections import deque
from dataclasses import replace
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from ..interfaces import Measurement
from ..sensors.preview import Scan
from ..validation import Params, field

LEG = Literal["LF", "LM", "LH", "RH", "RM", "RF", "all"]


class _Fault(Params):
    start: float = field(0.5, unit="s", ge=0, doc="fault begins")
    end: float = field(1.0, unit="s", gt=0, doc="fault ends (exclusive)")

    @model_validator(mode="after")
    def _window(self):
        if self.end <= self.start:
            raise ValueError(f"end = {self.end}: must be > start = {self.start} [s]")
        return self

    def active(self, t: float) -> bool:
        return self.start <= t < self.end


class _LegFault(_Fault):
    leg: LEG = field("RM", doc="leg name, or 'all'")


class ForceDropout(_LegFault):
    """``force-dropout``: the leg's force reading is 0 N during the window (a dead sensor)."""

    kind: Literal["force-dropout"] = "force-dropout"  # a dead sensor reads 0 N


class ForceNaN(_LegFault):
    """``force-nan``: the leg's force reading is NaN during the window."""

    kind: Literal["force-nan"] = "force-nan"


class ForceSpike(_LegFault):
    """``force-spike``: each control period, with ``probability`` [-] per leg, ``amplitude`` [N] is added to the
    leg's force reading."""

    kind: Literal["force-spike"] = "force-spike"
    amplitude: float = field(8000.0, unit="N", doc="added to the reading")
    probability: float = field(0.05, unit="-", gt=0, le=1, doc="per cycle")


class ForceStuck(_LegFault):
    """``force-stuck``: the leg's force reading stays at its value of the window's first period (after the faults
    listed before this one)."""

    kind: Literal["force-stuck"] = "force-stuck"  # reading frozen at the onset value


class ForceBias(_LegFault):
    """``force-bias``: ``bias`` [N] is added to the leg's force reading."""

    kind: Literal["force-bias"] = "force-bias"
    bias: float = field(200.0, unit="N")


class ForceDrift(_LegFault):
    """``force-drift``: an offset growing at ``rate`` [N/s] from the window's start is added to the leg's force
    reading."""

    kind: Literal["force-drift"] = "force-drift"
    rate: float = field(500.0, unit="N/s")


class ForceNoise(_LegFault):
    """``force-noise``: zero-mean Gaussian noise of standard deviation ``std`` [N], drawn each period, is added to
    the leg's force reading."""

    kind: Literal["force-noise"] = "force-noise"
    std: float = field(30.0, unit="N", gt=0)


class ImuBias(_Fault):
    """``imu-bias``: constant offsets of the roll α and pitch β readings [deg] and of the accelerometer's f_z
    [m/s²]; only where the measurement has an attitude (the six-leg plants)."""

    kind: Literal["imu-bias"] = "imu-bias"
    roll_deg: float = field(2.0, unit="deg")
    pitch_deg: float = field(0.0, unit="deg")
    heave: float = field(0.0, unit="m/s²", doc="added to the accelerometer's f_z")


class ImuDrift(_Fault):
    """``imu-drift``: offsets of the roll and pitch readings growing at [deg/s] and of f_z at [m/s³] from the
    window's start; only where the measurement has an attitude."""

    kind: Literal["imu-drift"] = "imu-drift"
    roll_deg_per_s: float = field(5.0, unit="deg/s")
    pitch_deg_per_s: float = field(0.0, unit="deg/s")
    heave_per_s: float = field(0.0, unit="m/s³", doc="the accelerometer's f_z drifts at this rate")


class ImuNaN(_Fault):
    """``imu-nan``: the roll and pitch readings and the accelerometer's specific force read NaN; only where the
    measurement has an attitude."""

    kind: Literal["imu-nan"] = "imu-nan"


class PacketLoss(_Fault):
    """``packet-loss``: measurement packets are lost, a long-run fraction ``rate`` [-] in bursts of mean length
    ``burst_length`` [packets] (Gilbert model; 1: independent losses); a lost packet repeats the last one
    delivered, time stamp included."""

    kind: Literal["packet-loss"] = "packet-loss"
    rate: float = field(0.05, unit="-", ge=0, le=1, doc="fraction of packets lost")
    burst_length: float = field(1.0, unit="packets", ge=1, doc="mean burst length (1: Bernoulli losses)")


class PacketDelay(_Fault):
    """``packet-delay``: the controller sees the measurement of ``delay_ms`` [ms] before, rounded to whole
    control periods (the oldest one kept while the run is younger than that)."""

    kind: Literal["packet-delay"] = "packet-delay"
    delay_ms: float = field(5.0, unit="ms", gt=0, le=1000)


class Jitter(_Fault):
    """``jitter``: each control period lasts the nominal period plus a uniformly drawn whole number of plant
    steps in [−``max_steps``, ``max_steps``] (at least one plant step)."""

    kind: Literal["jitter"] = "jitter"
    max_steps: int = field(1, unit="plant steps", ge=1, le=100, doc="period varies by up to ± this many plant steps")


class ActuatorSaturation(_LegFault):
    """``actuator-saturation``: the plant limits the leg's commanded velocity to ``velocity_limit`` [m/s]."""

    kind: Literal["actuator-saturation"] = "actuator-saturation"
    velocity_limit: float = field(0.05, unit="m/s", ge=0)


class ActuatorStuck(_LegFault):
    """``actuator-stuck``: the leg's actuator does not move (inside the plant)."""

    kind: Literal["actuator-stuck"] = "actuator-stuck"


class Hole(_LegFault):
    """``hole``: the ground under the leg drops away, so the plant gives it no contact force."""

    kind: Literal["hole"] = "hole"  # sudden loss of contact


class PreviewFrozen(_Fault):
    """``preview-frozen``: the forward sensor's driver repeats the last scan it delivered before the window,
    stamped afresh (its output frozen, its clock running: the map cannot tell by the stamps)."""

    kind: Literal["preview-frozen"] = "preview-frozen"


class PreviewBias(_Fault):
    """``preview-bias``: ``bias_mm`` [mm] is added to the height of every point the forward sensor returns."""

    kind: Literal["preview-bias"] = "preview-bias"
    bias_mm: float = field(20.0, unit="mm", ge=-1000, le=1000)


class PreviewDropout(_Fault):
    """``preview-dropout``: no scan of the forward sensor arrives (100 % dropout)."""

    kind: Literal["preview-dropout"] = "preview-dropout"


class PreviewLatency(_Fault):
    """``preview-latency``: each scan of the forward sensor arrives ``latency_ms`` [ms] later than its own
    latency, its stamp kept."""

    kind: Literal["preview-latency"] = "preview-latency"
    latency_ms: float = field(200.0, unit="ms", gt=0, le=5000)


class PreviewMisregistration(_Fault):
    """``preview-misregistration``: every point the forward sensor returns lies ``shift`` [m] further forward
    than the ground it saw (a calibration or a time-stamp error)."""

    kind: Literal["preview-misregistration"] = "preview-misregistration"
    shift: float = field(0.05, unit="m", ge=-2, le=2)


FaultSpec = Annotated[
    ForceDropout
    | ForceNaN
    | ForceSpike
    | ForceStuck
    | ForceBias
    | ForceDrift
    | ForceNoise
    | ImuBias
    | ImuDrift
    | ImuNaN
    | PacketLoss
    | PacketDelay
    | Jitter
    | ActuatorSaturation
    | ActuatorStuck
    | Hole
    | PreviewFrozen
    | PreviewBias
    | PreviewDropout
    | PreviewLatency
    | PreviewMisregistration,
    Field(discriminator="kind"),
]
FAULT_KINDS = (
    "force-dropout",
    "force-nan",
    "force-spike",
    "force-stuck",
    "force-bias",
    "force-drift",
    "force-noise",
    "imu-bias",
    "imu-drift",
    "imu-nan",
    "packet-loss",
    "packet-delay",
    "jitter",
    "actuator-saturation",
    "actuator-stuck",
    "hole",
)
#: the forward terrain sensor's faults (they need ``sensors.preview``; the preview faults experiment runs them)
PREVIEW_FAULT_KINDS = (
    "preview-frozen",
    "preview-bias",
    "preview-dropout",
    "preview-latency",
    "preview-misregistration",
)


class FaultInjector:
    """Applies a scenario's faults each control period (see the module docstring)."""

    def __init__(self, faults: list, seed: int, leg_names: tuple[str, ...], period: float, plant_dt: float):
        self.faults = list(faults)
        self.leg_names = leg_names
        self.period, self.plant_dt = period, plant_dt
        self.rng = np.random.default_rng(np.random.SeedSequence([seed, 0xFA17]))
        self.injected = 0
        self._stuck_value: dict[int, np.ndarray] = {}
        self._history: deque = deque(maxlen=1024)
        self._last_seen: Measurement | None = None
        self._in_burst = False
        self._late_scans: deque = deque()  # (delivery time [s], scan) held back by preview-latency
        self._last_scan: Scan | None = None  # the last scan delivered unfrozen (preview-frozen repeats it)

    def _mask(self, f) -> np.ndarray:
        n = len(self.leg_names)
        if f.leg == "all":
            return np.ones(n, dtype=bool)
        if f.leg not in self.leg_names:
            return np.zeros(n, dtype=bool)
        return np.arange(n) == self.leg_names.index(f.leg)

    def apply_plant(self, t: float, plant) -> None:
        """Set the plant's fault state (``plant.faults``) for time t [s] from the active ``actuator-stuck``,
        ``actuator-saturation`` (the lowest active limit [m/s]) and ``hole`` faults, each affected leg counted
        as one injection."""
        flt = plant.faults
        flt.stuck[:] = False
        flt.velocity_limit[:] = np.inf
        flt.no_contact[:] = False
        for f in self.faults:
            if not f.active(t):
                continue
            if f.kind == "actuator-stuck":
                flt.stuck |= self._mask(f)
            elif f.kind == "actuator-saturation":
                flt.velocity_limit = np.where(
                    self._mask(f), np.minimum(flt.velocity_limit, f.velocity_limit), flt.velocity_limit
                )
            elif f.kind == "hole":
                flt.no_contact |= self._mask(f)
            else:
                continue
            self.injected += int(self._mask(f).sum())

    def measure(self, m: Measurement) -> Measurement:
        """The measurement the controller sees at time m.time."""
        t = m.time
        force = np.array(m.force, dtype=float)
        roll, pitch, accel = m.roll, m.pitch, m.specific_force
        for i, f in enumerate(self.faults):
            if not f.active(t):
                if f.kind == "force-stuck":
                    self._stuck_value.pop(i, None)
                continue
            k = f.kind
            if k.startswith("force-"):
                mask = self._mask(f)
                if k == "force-dropout":
                    force = np.where(mask, 0.0, force)
                elif k == "force-nan":
                    force = np.where(mask, np.nan, force)
                elif k == "force-spike":
                    hit = mask & (self.rng.random(force.shape) < f.probability)
                    force = np.where(hit, force + f.amplitude, force)
                    mask = hit
                elif k == "force-stuck":
                    held = self._stuck_value.setdefault(i, force.copy())
                    force = np.where(mask, held, force)
                elif k == "force-bias":
                    force = np.where(mask, force + f.bias, force)
                elif k == "force-drift":
                    force = np.where(mask, force + f.rate * (t - f.start), force)
                elif k == "force-noise":
                    force = np.where(mask, force + self.rng.normal(0.0, f.std, force.shape), force)
                self.injected += int(np.count_nonzero(mask))
            elif k.startswith("imu-") and roll is not None:
                heave = None
                if k == "imu-bias":
                    roll, pitch = roll + np.radians(f.roll_deg), pitch + np.radians(f.pitch_deg)
                    heave = f.heave
                elif k == "imu-drift":
                    roll = roll + np.radians(f.roll_deg_per_s) * (t - f.start)
                    pitch = pitch + np.radians(f.pitch_deg_per_s) * (t - f.start)
                    heave = f.heave_per_s * (t - f.start)
                else:
                    roll, pitch = np.nan, np.nan
                    accel = None if accel is None else np.full_like(np.asarray(accel, float), np.nan)
                if heave and accel is not None:
                    accel = np.asarray(accel, float) + np.array([0.0, 0.0, heave])
                self.injected += 1
        seen = replace(m, force=force, roll=roll, pitch=pitch, specific_force=accel, scans=self._scans(t, m.scans))
        self._history.append(seen)
        for f in self.faults:
            if f.active(t) and f.kind == "packet-delay":
                k = int(round(f.delay_ms * 1e-3 / self.period))
                seen = self._history[max(0, len(self._history) - 1 - k)]
                self.injected += 1
        for f in self.faults:
            if f.active(t) and f.kind == "packet-loss" and self._last_seen is not None:
                lost = self._lost(f)
                if lost:
                    self.injected += 1
                    return self._last_seen
        self._last_seen = seen
        return seen

    def _scans(self, t: float, scans: tuple) -> tuple:
        """The forward sensor's scans the robot receives at ``t`` [s] under the active ``preview-*`` faults."""
        active = [f for f in self.faults if f.kind.startswith("preview-") and f.active(t)]
        for f in active:
            if f.kind == "preview-latency":
                self._late_scans.extend((t + 1e-3 * f.latency_ms, scan) for scan in scans)
                scans = ()
        while self._late_scans and self._late_scans[0][0] <= t + 1e-12:
            scans = (*scans, self._late_scans.popleft()[1])
        out = []
        for scan in scans:
            points = scan.points
            for f in active:
                if f.kind == "preview-dropout":
                    points = None
                    break
                if f.kind == "preview-frozen" and self._last_scan is not None:
                    points = self._last_scan.points
                elif f.kind == "preview-bias":
                    points = points + np.array([0.0, 0.0, 1e-3 * f.bias_mm])
                elif f.kind == "preview-misregistration":
                    points = points + np.array([f.shift, 0.0, 0.0])
            if points is None:
                self.injected += 1
                continue
            if points is not scan.points:
                self.injected += 1
            if not any(f.kind == "preview-frozen" for f in active):
                self._last_scan = scan
            out.append(Scan(scan.time, points))
        return tuple(out)

    def _lost(self, f) -> bool:
        """Gilbert model: bursts of mean length L with long-run loss fraction ``rate``."""
        if f.rate <= 0:
            return False
        if f.burst_length <= 1.0:
            return bool(self.rng.random() < f.rate)
        p_exit = 1.0 / f.burst_length
        p_enter = min(1.0, f.rate * p_exit / max(1e-12, 1.0 - f.rate))
        self._in_burst = self.rng.random() < ((1 - p_exit) if self._in_burst else p_enter)
        return self._in_burst

    def period_for(self, t: float) -> float:
        """The real length of the coming control period [s] (jitter in whole plant steps)."""
        for f in self.faults:
            if f.active(t) and f.kind == "jitter":
                n = int(round(self.period / self.plant_dt))
                k = int(self.rng.integers(-f.max_steps, f.max_steps + 1))
                self.injected += int(k != 0)
                return max(1, n + k) * self.plant_dt
        return self.period
