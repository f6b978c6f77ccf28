"""The wire protocol between the host (controller) and the leg computers: messages, framing, CRC.

A frame is a 28-byte header, a payload, and a CRC-32 trailer, little-endian throughout
(``docs/hardware.md`` has the byte tables)::

    magic "VTFC" | version u8 | type u8 | leg u8 | flags u8 | sequence u32 | echoed sequence u32
    | monotonic time stamp u64 [ns] | payload length u16 | reserved u16 (0) | payload | CRC-32 u32

The CRC is zlib's CRC-32 (IEEE 802.3, reflected, init and final XOR 0xFFFFFFFF; "123456789" →
0xCBF43926) over the header and the payload.  Physical values are float32 in SI units.

:class:`Decoder` never raises on bad input: a frame that is truncated, has a wrong magic or version,
an unknown type, a payload of the wrong length, a bad CRC, a non-zero reserved field or a
non-finite value is rejected, counted by reason, and never returned.
"""

from __future__ import annotations

import math
import struct
import zlib
from dataclasses import dataclass, fields
from typing import ClassVar, Optional, Union

MAGIC = b"VTFC"
VERSION = 1
HEADER = struct.Struct("<4sBBBBIIQHH")
TRAILER = struct.Struct("<I")
HEADER_SIZE, TRAILER_SIZE = HEADER.size, TRAILER.size   # 28, 4
BODY_LEG = 0xFF          # ``leg`` of a frame that is not about one leg
LEGS_PER_ROBOT = 6

# flags
FLAG_ENABLE = 0x01       # the sender's drives are (to be) enabled
FLAG_ESTOP = 0x02        # an emergency stop is latched at the sender
FLAG_FAILSAFE = 0x04     # the sender is applying its fail-safe command (watchdog)

# LegCommand.mode
MODE_IDLE, MODE_VELOCITY, MODE_HOLD, MODE_QUICK_STOP = 0, 1, 2, 3


class ProtocolError(ValueError):
    """A frame or a handshake that cannot be used (for the sender's side; the decoder only counts)."""


@dataclass(frozen=True)
class LegCommand:
    """The host's command to one leg: velocity-level, with position and acceleration for the drive's
    feed-forward, a velocity limit, and an expiry after which the leg holds."""
    TYPE: ClassVar[int] = 1
    FORMAT: ClassVar[str] = "<B3xfffff"
    mode: int                 # MODE_*
    velocity: float           # commanded foot velocity Ẋ^c [m/s]
    position: float           # commanded foot position X^c [m]
    acceleration: float       # Ẍ^c [m/s²]
    velocity_limit: float     # [m/s]
    expiry: float             # [s] after its time stamp the command is stale


@dataclass(frozen=True)
class LegState:
    """One leg's measurement: foot force and motion, the six cylinders, drive status and faults."""
    TYPE: ClassVar[int] = 2
    FORMAT: ClassVar[str] = "<fff6f6f6HIB3x"
    GROUPS: ClassVar[dict] = {"lengths": 6, "length_rates": 6, "status": 6}   # fields sent as 6 values
    force: float                      # vertical foot force F^e [N]
    foot_position: float              # foot height in the leg frame [m]
    foot_velocity: float              # [m/s]
    lengths: tuple[float, ...]        # the six cylinder lengths [m]
    length_rates: tuple[float, ...]   # their velocities [m/s]
    status: tuple[int, ...]           # the six drives' CiA 402 status words
    faults: int                       # fault bits (EMCY and watchdog)
    contact: int                      # 1: the wheel touches the ground


@dataclass(frozen=True)
class BodyState:
    """The IMU: attitude, rates, height and vertical acceleration; and the forward speed from the wheels'
    odometry (the estimator needs v0, and no other message carries it)."""
    TYPE: ClassVar[int] = 3
    FORMAT: ClassVar[str] = "<7f"
    roll: float               # [rad]
    pitch: float              # [rad]
    roll_rate: float          # [rad/s]
    pitch_rate: float         # [rad/s]
    height: float             # [m]
    vertical_acceleration: float   # [m/s²]
    speed: float              # forward speed [m/s]


#: ``Heartbeat.state`` 3: the sender has stopped; a host's goodbye (the fake then stops serving)
GOODBYE = 3


@dataclass(frozen=True)
class Heartbeat:
    TYPE: ClassVar[int] = 4
    FORMAT: ClassVar[str] = "<B3x"
    state: int                # the sender's state (0 idle, 1 running, 2 fail-safe, 3 stopped)


@dataclass(frozen=True)
class EStop:
    TYPE: ClassVar[int] = 5
    FORMAT: ClassVar[str] = "<B3x"
    reason: int               # 0 operator, 1 host watchdog, 2 leg watchdog, 3 fault


@dataclass(frozen=True)
class Reset:
    """Clears a latched emergency stop (nothing queued before it is replayed)."""
    TYPE: ClassVar[int] = 6
    FORMAT: ClassVar[str] = "<"


@dataclass(frozen=True)
class Hello:
    """The handshake: protocol version and the SHA-256 of the configuration both sides must share."""
    TYPE: ClassVar[int] = 7
    FORMAT: ClassVar[str] = "<HBx32s"
    protocol: int             # VERSION of the sender
    role: int                 # 0 host, 1 leg computer, 2 fake hardware
    config_hash: bytes        # 32 bytes


Message = Union[LegCommand, LegState, BodyState, Heartbeat, EStop, Reset, Hello]
MESSAGES: dict[int, type] = {m.TYPE: m for m in (LegCommand, LegState, BodyState, Heartbeat, EStop, Reset, Hello)}
_PAYLOAD = {t: struct.Struct(m.FORMAT) for t, m in MESSAGES.items()}


@dataclass(frozen=True)
class Header:
    type: int
    leg: int
    flags: int
    sequence: int
    echo: int                 # the last sequence number received from the peer
    stamp_ns: int             # sender's monotonic clock [ns]


@dataclass(frozen=True)
class Frame:
    header: Header
    message: Message


def payload_size(kind: type) -> int:
    return _PAYLOAD[kind.TYPE].size


def _flatten(message: Message) -> tuple:
    groups = getattr(message, "GROUPS", {})
    out = []
    for f in fields(message):
        v = getattr(message, f.name)
        if f.name in groups:
            v = tuple(v)
            if len(v) != groups[f.name]:
                raise ProtocolError(f"{type(message).__name__}.{f.name}: {len(v)} values, must be {groups[f.name]}")
            out += v
        else:
            out.append(v)
    return tuple(out)


def _unflatten(kind: type, values: tuple) -> Message:
    groups = getattr(kind, "GROUPS", {})
    args, k = [], 0
    for f in fields(kind):
        n = groups.get(f.name)
        if n:
            args.append(tuple(values[k:k + n]))
            k += n
        else:
            args.append(values[k])
            k += 1
    return kind(*args)


def encode(message: Message, *, sequence: int, echo: int = 0, stamp_ns: int = 0, leg: int = BODY_LEG,
           flags: int = 0) -> bytes:
    """One frame.  Raises :class:`ProtocolError` for a value that cannot be sent (non-finite, out of
    its field's range, a wrong-length hash), so nothing unusable ever leaves."""
    values = _flatten(message)
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            raise ProtocolError(f"{type(message).__name__}: {v!r} is not finite; every value sent must be")
    if isinstance(message, Hello) and len(message.config_hash) != 32:
        raise ProtocolError(f"Hello.config_hash: {len(message.config_hash)} bytes, must be 32 (SHA-256)")
    if not 0 <= leg <= 0xFF:
        raise ProtocolError(f"leg = {leg}: must be 0…{LEGS_PER_ROBOT - 1} or {BODY_LEG}")
    try:
        payload = _PAYLOAD[message.TYPE].pack(*values)
        header = HEADER.pack(MAGIC, VERSION, message.TYPE, leg, flags, sequence & 0xFFFFFFFF,
                             echo & 0xFFFFFFFF, stamp_ns, len(payload), 0)
    except struct.error as exc:
        raise ProtocolError(f"{type(message).__name__}: {exc}") from None
    body = header + payload
    return body + TRAILER.pack(zlib.crc32(body))


REJECTIONS = ("truncated", "bad_magic", "bad_version", "bad_type", "bad_length", "bad_crc", "bad_reserved",
              "non_finite")


class Decoder:
    """Decodes frames; counts what it rejects (``rejected[reason]``) and what it accepts (``accepted``)."""

    def __init__(self):
        self.accepted = 0
        self.rejected = dict.fromkeys(REJECTIONS, 0)

    def _reject(self, reason: str) -> None:
        self.rejected[reason] += 1

    def decode(self, data: bytes) -> Optional[Frame]:
        """The frame in ``data``, or None (counted) when it must not be used."""
        if len(data) < HEADER_SIZE + TRAILER_SIZE:
            return self._reject("truncated")
        magic, version, kind, leg, flags, seq, echo, stamp, length, reserved = HEADER.unpack_from(data)
        if magic != MAGIC:
            return self._reject("bad_magic")
        if version != VERSION:
            return self._reject("bad_version")
        if kind not in MESSAGES:
            return self._reject("bad_type")
        if length != _PAYLOAD[kind].size:
            return self._reject("bad_length")
        if len(data) != HEADER_SIZE + length + TRAILER_SIZE:
            return self._reject("truncated" if len(data) < HEADER_SIZE + length + TRAILER_SIZE else "bad_length")
        (crc,) = TRAILER.unpack_from(data, HEADER_SIZE + length)
        if crc != zlib.crc32(data[:HEADER_SIZE + length]):
            return self._reject("bad_crc")
        if reserved != 0:
            return self._reject("bad_reserved")
        values = _PAYLOAD[kind].unpack_from(data, HEADER_SIZE)
        if any(isinstance(v, float) and not math.isfinite(v) for v in values):
            return self._reject("non_finite")
        self.accepted += 1
        return Frame(Header(kind, leg, flags, seq, echo, stamp), _unflatten(MESSAGES[kind], values))


def check_hello(hello: Hello, config_hash: bytes) -> None:
    """Refuse a peer that speaks another protocol version or runs another configuration."""
    if hello.protocol != VERSION:
        raise ProtocolError(f"Hello: the peer speaks protocol {hello.protocol}, this side {VERSION}")
    if hello.config_hash != config_hash:
        raise ProtocolError(f"Hello: configuration hash {hello.config_hash.hex()[:16]}… differs from ours "
                            f"{config_hash.hex()[:16]}…: the two sides resolve different scenarios (give both the same "
                            f"scenario and --set keys; the controller and its options may differ)")
