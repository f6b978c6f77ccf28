"""CANopen for the leg drives: the CiA 402 profile, the object dictionary and the bus configuration.

The robot's CAN layout is not known, so everything vendor-specific lives in a `CanConfig`
(YAML, default ``canopen.yaml`` beside this module; ``vtfic run … --hw-config FILE``): node ids,
unit scalings, the objects that carry the foot force and the IMU's readings, heartbeat times.

Each leg is one CiA 402 drive that takes the foot's vertical velocity in cyclic synchronous velocity
mode (CSV, 0x6060 = 9; the leg computer turns it into the six cylinders' motion).  Its PDOs:

| PDO | COB-ID | content (bits) |
|---|---|---|
| RPDO1 | 0x200 + id | controlword 0x6040 (16), target velocity 0x60FF (32) |
| TPDO1 | 0x180 + id | statusword 0x6041 (16), velocity actual 0x606C (32) |
| TPDO2 | 0x280 + id | position actual 0x6064 (32), foot force (``force_object``, 32) |

The IMU is one more node with four TPDOs (0x180/0x280/0x380/0x480 + id): roll and pitch, their rates,
the body's height and forward speed (each INTEGER32), and the accelerometer's specific force f_x, f_y,
f_z in body axes (INTEGER16 each: an IMU's usual width; the default 2 mm/s² per count reaches ±65 m/s²,
and a reading beyond saturates, as the sensor itself would).  The body monitor needs the last one.
Every TPDO is synchronous (transmission type 1: sent after each SYNC) and every RPDO applies at the
next SYNC.

The drive state machine (CiA 402, Fig. "state machine"): statusword masks and controlword commands
are below; `state_of` decodes a statusword.
"""

from __future__ import annotations

import math
from pathlib import Path

import yaml
from pydantic import model_validator

from ..validation import ConfigError, Params, field, validated

# --- CiA 402 --------------------------------------------------------------------------------------
CONTROLWORD, STATUSWORD = 0x6040, 0x6041
QUICK_STOP_OPTION, MODES_OF_OPERATION, MODES_DISPLAY = 0x605A, 0x6060, 0x6061
POSITION_ACTUAL, VELOCITY_ACTUAL, TARGET_VELOCITY = 0x6064, 0x606C, 0x60FF
ERROR_CODE = 0x603F
CSV = 9  # cyclic synchronous velocity

NOT_READY, SWITCH_ON_DISABLED, READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON", "SWITCH ON DISABLED", "READY TO SWITCH ON"
SWITCHED_ON, OPERATION_ENABLED, QUICK_STOP_ACTIVE = "SWITCHED ON", "OPERATION ENABLED", "QUICK STOP ACTIVE"
FAULT_REACTION_ACTIVE, FAULT = "FAULT REACTION ACTIVE", "FAULT"

#: state → (mask, value) of the statusword, and the statusword the simulated drive reports in it
STATUS = {
    NOT_READY: (0x4F, 0x00),
    SWITCH_ON_DISABLED: (0x4F, 0x40),
    READY_TO_SWITCH_ON: (0x6F, 0x21),
    SWITCHED_ON: (0x6F, 0x23),
    OPERATION_ENABLED: (0x6F, 0x27),
    QUICK_STOP_ACTIVE: (0x6F, 0x07),
    FAULT_REACTION_ACTIVE: (0x4F, 0x0F),
    FAULT: (0x4F, 0x08),
}

#: controlword commands
CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE_OPERATION = 0x06, 0x07, 0x0F
CW_QUICK_STOP, CW_DISABLE_VOLTAGE, CW_FAULT_RESET = 0x02, 0x00, 0x80

#: EMCY error codes (CiA 301 / 402) the simulated drives send
EMCY_HEARTBEAT = 0x8130  # life guard or heartbeat error
EMCY_FOLLOWING_ERROR = 0x8611


def counts(value: float, unit: float, bits: int = 32) -> int:
    """An SI value in a drive's integer units (``unit`` SI per count), saturated to a signed integer of
    ``bits``; NaN → 0."""
    if not math.isfinite(value):
        return 0
    top = 2 ** (bits - 1)
    return int(max(-top, min(top - 1, round(value / unit))))


def state_of(statusword: int) -> str:
    """The CiA 402 state a statusword reports."""
    for state, (mask, value) in STATUS.items():
        if statusword & mask == value:
            return state
    return NOT_READY


def command_of(controlword: int) -> str | None:
    """The device control command of a controlword (CiA 402 table "command coding"), or None."""
    if controlword & 0x80:
        return "fault reset"
    if controlword & 0x02 == 0:
        return "disable voltage"
    if controlword & 0x06 == 0x02:
        return "quick stop"
    if controlword & 0x0F == 0x06:
        return "shutdown"
    if controlword & 0x0F == 0x07:
        return "switch on"  # also "disable operation" from OPERATION ENABLED
    if controlword & 0x0F == 0x0F:
        return "enable operation"
    return None


# --- configuration --------------------------------------------------------------------------------
class Units(Params):
    """SI value of one count of each object (the drive's integer units)."""

    velocity: float = field(1e-6, unit="m/s per count", gt=0, doc="0x60FF and 0x606C")
    position: float = field(1e-6, unit="m per count", gt=0, doc="0x6064")
    force: float = field(1e-3, unit="N per count", gt=0, doc="the force object")
    angle: float = field(1e-6, unit="rad per count", gt=0, doc="IMU roll and pitch")
    rate: float = field(1e-6, unit="rad/s per count", gt=0, doc="IMU roll and pitch rates")
    length: float = field(1e-6, unit="m per count", gt=0, doc="IMU body height")
    speed: float = field(1e-6, unit="m/s per count", gt=0, doc="IMU forward speed")
    acceleration: float = field(2e-3, unit="m/s² per count", gt=0, doc="IMU specific force (INTEGER16)")


class ImuObjects(Params):
    roll: int = field(0x2100, ge=0x2000, le=0x5FFF, doc="manufacturer-specific object index")
    pitch: int = field(0x2101, ge=0x2000, le=0x5FFF)
    roll_rate: int = field(0x2102, ge=0x2000, le=0x5FFF)
    pitch_rate: int = field(0x2103, ge=0x2000, le=0x5FFF)
    height: int = field(0x2104, ge=0x2000, le=0x5FFF)
    speed: int = field(0x2105, ge=0x2000, le=0x5FFF)
    f_x: int = field(0x2106, ge=0x2000, le=0x5FFF, doc="specific force along the body's x (forward)")
    f_y: int = field(0x2107, ge=0x2000, le=0x5FFF, doc="… along y (left)")
    f_z: int = field(0x2108, ge=0x2000, le=0x5FFF, doc="… along z (up): ≈ +9.81 m/s² at rest")


class CanConfig(Params):
    """The CAN side of the robot (see the module docstring); defaults in ``canopen.yaml``."""

    interface: str = field("socketcan", doc="python-can interface of a real bus (canopen://CHANNEL)")
    bitrate: int = field(1_000_000, unit="bit/s", gt=0, le=1_000_000, doc="classic CAN")
    master_node_id: int = field(127, ge=1, le=127)
    leg_node_ids: tuple[int, int, int, int, int, int] = field(
        (1, 2, 3, 4, 5, 6), doc="node id per leg, in LF LM LH RH RM RF order"
    )
    imu_node_id: int = field(16, ge=1, le=127)
    force_object: int = field(0x2000, ge=0x2000, le=0x5FFF, doc="INTEGER32, the foot's vertical force")
    imu_objects: ImuObjects = ImuObjects()
    units: Units = Units()
    heartbeat_ms: int = field(10, unit="ms", ge=1, le=1000, doc="every node's producer time (0x1017)")
    heartbeat_timeout_ms: int = field(
        50, unit="ms", ge=2, le=5000, doc="a node silent this long is lost (host side, and 0x1016 on the drives)"
    )
    quick_stop_option: int = field(6, ge=0, le=8, doc="0x605A; 5–8 stay in QUICK STOP ACTIVE")
    state_timeout_s: float = field(2.0, unit="s", gt=0, le=60, doc="set-up: time allowed for one state change")
    allow_overload: bool = field(False, doc="run a real bus even if the cycle's frames exceed its capacity")

    @model_validator(mode="after")
    def _distinct(self):
        ids = list(self.leg_node_ids) + [self.imu_node_id, self.master_node_id]
        if len(set(ids)) != len(ids):
            raise ValueError(
                f"node ids must be distinct: legs {list(self.leg_node_ids)}, imu {self.imu_node_id}, "
                f"master {self.master_node_id}"
            )
        if any(not 1 <= i <= 127 for i in self.leg_node_ids):
            raise ValueError(f"leg_node_ids = {list(self.leg_node_ids)}: each must be in [1, 127]")
        if self.heartbeat_timeout_ms <= self.heartbeat_ms:
            raise ValueError(
                f"heartbeat_timeout_ms = {self.heartbeat_timeout_ms} must exceed heartbeat_ms = "
                f"{self.heartbeat_ms} [ms]"
            )
        return self


DEFAULT_CONFIG = Path(__file__).with_name("canopen.yaml")


def load_config(path: Path | None = None) -> CanConfig:
    """The CAN configuration from ``path`` (default: the shipped ``canopen.yaml``), validated."""
    path = Path(path) if path is not None else DEFAULT_CONFIG
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"--hw-config = {str(path)!r}: cannot be read ({exc})") from None
    return validated(CanConfig, data, "hw-config")


#: bits of a classic CAN data frame with n data bytes, before bit stuffing (11-bit id) and at worst with it
def frame_bits(n_bytes: int) -> tuple[int, int]:
    base = 47 + 8 * n_bytes
    return base, base + (34 + 8 * n_bytes - 1) // 4


def cycle_bits() -> tuple[int, int]:
    """Bits on the bus in one control cycle: SYNC, six RPDO1 (6 B), six TPDO1 (6 B) and TPDO2 (8 B),
    three IMU TPDOs (8 B) — without and with worst-case bit stuffing."""
    frames = [0] + [6] * 6 + [6] * 6 + [8] * 6 + [8] * 3
    lo = sum(frame_bits(n)[0] for n in frames)
    hi = sum(frame_bits(n)[1] for n in frames)
    return lo, hi


def check_bus_load(cfg: CanConfig, period: float) -> float:
    """The worst-case bus load of one cycle per ``period`` [s] on a real bus; beyond 100 % it is refused
    (``allow_overload`` lets it run, for a bus that is not really classic CAN at ``bitrate``)."""
    load = cycle_bits()[1] / (cfg.bitrate * period)
    if load > 1.0 and not cfg.allow_overload:
        lo, hi = cycle_bits()
        raise ConfigError(
            f"control.period = {period * 1e3:g} ms: one cycle is {lo}–{hi} bits on the bus, "
            f"{100 * load:.0f} % of {cfg.bitrate} bit/s; allowed: period ≥ "
            f"{1e3 * hi / cfg.bitrate:.2f} ms on classic CAN (or CAN FD, two buses, or a loop "
            "closed on the leg computer: docs/hardware.md)"
        )
    return load


# --- object dictionaries --------------------------------------------------------------------------
def _od():
    import canopen
    from canopen.objectdictionary import ODArray, ODRecord, ODVariable

    return canopen.objectdictionary, ODVariable, ODRecord, ODArray


def _var(od_mod, cls, name, index, subindex, data_type, access="rw", default=0):
    v = cls(name, index, subindex)
    v.data_type, v.access_type, v.default = data_type, access, default
    return v


def _pdo_records(od, kind: str, number: int, cob_id: int, mapping: list[tuple[int, int, int]]) -> None:
    """Communication (0x1400/0x1800 + n) and mapping (0x1600/0x1A00 + n) records of one PDO."""
    od_mod, ODVariable, ODRecord, ODArray = _od()
    com_base, map_base = (0x1400, 0x1600) if kind == "rpdo" else (0x1800, 0x1A00)
    com = ODRecord(f"{kind.upper()}{number} communication", com_base + number - 1)
    com.add_member(_var(od_mod, ODVariable, "Highest sub-index", com.index, 0, od_mod.UNSIGNED8, "ro", 6))
    com.add_member(_var(od_mod, ODVariable, "COB-ID", com.index, 1, od_mod.UNSIGNED32, "rw", cob_id))
    com.add_member(_var(od_mod, ODVariable, "Transmission type", com.index, 2, od_mod.UNSIGNED8, "rw", 1))
    com.add_member(_var(od_mod, ODVariable, "Inhibit time", com.index, 3, od_mod.UNSIGNED16, "rw", 0))
    com.add_member(_var(od_mod, ODVariable, "Event timer", com.index, 5, od_mod.UNSIGNED16, "rw", 0))
    com.add_member(_var(od_mod, ODVariable, "SYNC start value", com.index, 6, od_mod.UNSIGNED8, "rw", 0))
    od.add_object(com)
    mp = ODArray(f"{kind.upper()}{number} mapping", map_base + number - 1)
    mp.add_member(_var(od_mod, ODVariable, "Number of entries", mp.index, 0, od_mod.UNSIGNED8, "rw", len(mapping)))
    for k in range(1, 9):
        idx, sub, bits = mapping[k - 1] if k <= len(mapping) else (0, 0, 0)
        mp.add_member(
            _var(
                od_mod,
                ODVariable,
                f"Mapped object {k}",
                mp.index,
                k,
                od_mod.UNSIGNED32,
                "rw",
                (idx << 16) | (sub << 8) | bits,
            )
        )
    od.add_object(mp)


def _common(od, node_id: int, cfg: CanConfig) -> None:
    od_mod, ODVariable, ODRecord, ODArray = _od()
    od.add_object(_var(od_mod, ODVariable, "Device type", 0x1000, 0, od_mod.UNSIGNED32, "ro", 0x00020192))
    od.add_object(_var(od_mod, ODVariable, "Error register", 0x1001, 0, od_mod.UNSIGNED8, "ro", 0))
    od.add_object(
        _var(od_mod, ODVariable, "Producer heartbeat time", 0x1017, 0, od_mod.UNSIGNED16, "rw", cfg.heartbeat_ms)
    )
    hb = ODArray("Consumer heartbeat time", 0x1016)
    hb.add_member(_var(od_mod, ODVariable, "Number of entries", 0x1016, 0, od_mod.UNSIGNED8, "ro", 1))
    hb.add_member(_var(od_mod, ODVariable, "Consumer heartbeat time 1", 0x1016, 1, od_mod.UNSIGNED32, "rw", 0))
    od.add_object(hb)
    od.node_id = node_id


def leg_drive_od(node_id: int, cfg: CanConfig):
    """The object dictionary of one leg drive (the same on the host's RemoteNode and the simulated drive)."""
    od_mod, ODVariable, _, _ = _od()
    od = od_mod.ObjectDictionary()
    _common(od, node_id, cfg)
    for name, index, dt, access in (
        ("Controlword", CONTROLWORD, od_mod.UNSIGNED16, "rw"),
        ("Statusword", STATUSWORD, od_mod.UNSIGNED16, "ro"),
        ("Error code", ERROR_CODE, od_mod.UNSIGNED16, "ro"),
        ("Quick stop option code", QUICK_STOP_OPTION, od_mod.INTEGER16, "rw"),
        ("Modes of operation", MODES_OF_OPERATION, od_mod.INTEGER8, "rw"),
        ("Modes of operation display", MODES_DISPLAY, od_mod.INTEGER8, "ro"),
        ("Position actual value", POSITION_ACTUAL, od_mod.INTEGER32, "ro"),
        ("Velocity actual value", VELOCITY_ACTUAL, od_mod.INTEGER32, "ro"),
        ("Target velocity", TARGET_VELOCITY, od_mod.INTEGER32, "rw"),
        ("Foot force", cfg.force_object, od_mod.INTEGER32, "ro"),
    ):
        od.add_object(
            _var(
                od_mod,
                ODVariable,
                name,
                index,
                0,
                dt,
                access,
                cfg.quick_stop_option if index == QUICK_STOP_OPTION else 0,
            )
        )
    _pdo_records(od, "rpdo", 1, 0x200 + node_id, [(CONTROLWORD, 0, 16), (TARGET_VELOCITY, 0, 32)])
    _pdo_records(od, "tpdo", 1, 0x180 + node_id, [(STATUSWORD, 0, 16), (VELOCITY_ACTUAL, 0, 32)])
    _pdo_records(od, "tpdo", 2, 0x280 + node_id, [(POSITION_ACTUAL, 0, 32), (cfg.force_object, 0, 32)])
    return od


#: the IMU's TPDOs 1…4, each a group of readings
IMU_FIELDS = (("roll", "pitch"), ("roll_rate", "pitch_rate"), ("height", "speed"), ("f_x", "f_y", "f_z"))
IMU_BITS = {"f_x": 16, "f_y": 16, "f_z": 16}  # the rest are INTEGER32
ACCELEROMETER = ("f_x", "f_y", "f_z")


def imu_od(cfg: CanConfig):
    """The IMU node's object dictionary: the readings of `IMU_FIELDS` in four synchronous TPDOs."""
    od_mod, ODVariable, _, _ = _od()
    od = od_mod.ObjectDictionary()
    _common(od, cfg.imu_node_id, cfg)
    objs = cfg.imu_objects
    for name in (n for group in IMU_FIELDS for n in group):
        datatype = od_mod.INTEGER16 if IMU_BITS.get(name) == 16 else od_mod.INTEGER32
        od.add_object(_var(od_mod, ODVariable, name, getattr(objs, name), 0, datatype, "ro", 0))
    for k, group in enumerate(IMU_FIELDS, start=1):
        _pdo_records(
            od,
            "tpdo",
            k,
            (0x80 + 0x100 * k) + cfg.imu_node_id,
            [(getattr(objs, n), 0, IMU_BITS.get(n, 32)) for n in group],
        )
    return od
