"""The wire protocol between the host (controller) and the leg computers: messages, framing, CRC, tags.

A frame is a 28-byte header, a payload, an optional 16-byte authentication tag and a CRC-32 trailer,
little-endian throughout (``docs/hardware.md`` has the byte tables)::

    magic "VTFC" | version u8 | type u8 | leg u8 | flags u8 | sequence u32 | echoed sequence u32
    | monotonic time stamp u64 [ns] | payload length u16 | reserved u16 (0) | payload
    | [tag 16 bytes, when flags has FLAG_TAG] | CRC-32 u32

The CRC is zlib's CRC-32 (IEEE 802.3, reflected, init and final XOR 0xFFFFFFFF; "123456789" →
0xCBF43926) over everything before it.  Physical values are float32 in SI units.

Protocol 2 (this one) differs from 1: ``BodyState`` carries the accelerometer's specific force (the body
monitor's input); ``Hello`` negotiates the version, carries a per-session nonce and a digest of each
configuration section; ``ConfigValues`` lets both sides name the keys that differ; frames may carry an
authentication tag.  A peer that speaks only protocol 1 is refused with a message that says so.

**Authentication** (`Auth`, optional; a key file given on both sides): the tag is HMAC-SHA256
truncated to 16 bytes over header and payload.  A ``Hello`` is tagged with the key itself; every other
frame with the session key of its direction, HMAC(key, "vtfic host to robot" ‖ host nonce ‖ robot nonce)
or HMAC(key, "vtfic robot to host" ‖ …), so frames recorded in an earlier session fail their tag in this
one, a frame sent back to its sender fails it there, and within a session the link drops any sequence
number not newer than the newest (`vtfic.hw.transport`).  A CRC protects against noise; the tag against
a sender that does not hold the key.

`Decoder` never raises on bad input: a frame that is truncated, has a wrong magic or version,
an unknown type, a payload of the wrong length, a bad CRC, a non-zero reserved field, a non-finite
value, a text that is not UTF-8, or (with a key) a missing or wrong tag is rejected, counted by
reason, and never returned.
"""

from __future__ import annotations

import hashlib
import hmac
import math
import struct
import zlib
from dataclasses import dataclass, fields
from typing import Any, ClassVar, cast

MAGIC = b"VTFC"
VERSION = 2  # the newest protocol this side speaks (2: accelerometer, negotiation, tags)
OLDEST = 2  # the oldest it still accepts: 1 has no accelerometer, so the body monitor is off
TAG_SIZE = 16  # [bytes] truncated HMAC-SHA256
MAX_TEXT = 1024  # [bytes] the longest ConfigValues text
HEADER = struct.Struct("<4sBBBBIIQHH")
TRAILER = struct.Struct("<I")
HEADER_SIZE, TRAILER_SIZE = HEADER.size, TRAILER.size  # 28, 4
BODY_LEG = 0xFF  # ``leg`` of a frame that is not about one leg
LEGS_PER_ROBOT = 6

# flags
FLAG_ENABLE = 0x01  # the sender's drives are (to be) enabled
FLAG_ESTOP = 0x02  # an emergency stop is latched at the sender
FLAG_FAILSAFE = 0x04  # the sender is applying its fail-safe command (watchdog)
FLAG_TAG = 0x80  # an authentication tag follows the payload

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
    mode: int  # MODE_*
    velocity: float  # commanded foot velocity Ẋ^c [m/s]
    position: float  # commanded foot position X^c [m]
    acceleration: float  # Ẍ^c [m/s²]
    velocity_limit: float  # [m/s]
    expiry: float  # [s] after its time stamp the command is stale


@dataclass(frozen=True)
class LegState:
    """One leg's measurement: foot force and motion, the six cylinders, drive status and faults."""

    TYPE: ClassVar[int] = 2
    FORMAT: ClassVar[str] = "<fff6f6f6HIB3x"
    GROUPS: ClassVar[dict] = {"lengths": 6, "length_rates": 6, "status": 6}  # fields sent as 6 values
    force: float  # vertical foot force F^e [N]
    foot_position: float  # foot height in the leg frame [m]
    foot_velocity: float  # [m/s]
    lengths: tuple[float, ...]  # the six cylinder lengths [m]
    length_rates: tuple[float, ...]  # their velocities [m/s]
    status: tuple[int, ...]  # the six drives' CiA 402 status words
    faults: int  # fault bits (EMCY and watchdog)
    contact: int  # 1: the wheel touches the ground


@dataclass(frozen=True)
class BodyState:
    """The IMU: attitude, rates, height and the accelerometer's specific force; and the forward speed from
    the wheels' odometry (the estimator needs v0, and no other message carries it)."""

    TYPE: ClassVar[int] = 3
    FORMAT: ClassVar[str] = "<6f3fB3x"
    GROUPS: ClassVar[dict] = {"specific_force": 3}
    roll: float  # [rad]
    pitch: float  # [rad]
    roll_rate: float  # [rad/s]
    pitch_rate: float  # [rad/s]
    height: float  # [m]
    speed: float  # forward speed [m/s]
    specific_force: tuple[float, ...]  # (f_x, f_y, f_z) in body axes [m/s²], a − g: ≈ (0, 0, 9.81) at rest
    accelerometer: int = 1  # 1: specific_force is measured; 0: this robot has none (sent as zeros)


#: ``Heartbeat.state`` 3: the sender has stopped; a host's goodbye (the fake then stops serving)
GOODBYE = 3


@dataclass(frozen=True)
class Heartbeat:
    """The sender's state (type 4, 4-byte payload); `GOODBYE` from the host ends the fake hardware's serving."""

    TYPE: ClassVar[int] = 4
    FORMAT: ClassVar[str] = "<B3x"
    state: int  # the sender's state (0 idle, 1 running, 2 fail-safe, 3 stopped)


@dataclass(frozen=True)
class EStop:
    """An emergency stop with its ``reason`` (type 5, 4-byte payload); the real-time leg side latches a quick stop on
    it until `Reset`."""

    TYPE: ClassVar[int] = 5
    FORMAT: ClassVar[str] = "<B3x"
    reason: int  # 0 operator, 1 host watchdog, 2 leg watchdog, 3 fault


@dataclass(frozen=True)
class Reset:
    """Clears a latched emergency stop (nothing queued before it is replayed)."""

    TYPE: ClassVar[int] = 6
    FORMAT: ClassVar[str] = "<"


MAX_SECTIONS = 16


@dataclass(frozen=True)
class Hello:
    """The handshake: the versions the sender speaks, the SHA-256 of the configuration both sides must
    share and a digest of each of its sections (so a mismatch can be named), and the session's nonces.

    The host's ``peer_nonce`` is zeros; the robot's answer echoes the host's nonce there, so a recorded
    answer from an earlier session is told apart (and dropped)."""

    TYPE: ClassVar[int] = 7
    FORMAT: ClassVar[str] = "<HHBBxx32s16s16s16I"
    GROUPS: ClassVar[dict] = {"digests": MAX_SECTIONS}
    protocol: int  # the newest VERSION the sender speaks
    oldest: int  # the oldest it accepts
    role: int  # 0 host, 1 leg computer, 2 fake hardware
    sections: int  # how many configuration sections ``digests`` covers
    config_hash: bytes  # 32 bytes
    nonce: bytes  # 16 random bytes of the sender, new each session
    peer_nonce: bytes  # the nonce of the Hello this one answers (zeros for the first)
    digests: tuple[int, ...]  # the first 4 bytes of each section's SHA-256, sections in sorted order; 0 past them


@dataclass(frozen=True)
class ConfigValues:
    """After a configuration mismatch: the sender's resolved values of the sections that differ, as a JSON
    object of dotted key → value (several frames when long; ``final`` marks the last)."""

    TYPE: ClassVar[int] = 8
    FORMAT: ClassVar[str] = ""  # variable: the UTF-8 text, at most MAX_TEXT bytes
    text: str


Message = LegCommand | LegState | BodyState | Heartbeat | EStop | Reset | Hello | ConfigValues
MESSAGES: dict[int, type[Message]] = {
    m.TYPE: m for m in (LegCommand, LegState, BodyState, Heartbeat, EStop, Reset, Hello, ConfigValues)
}
_PAYLOAD = {t: struct.Struct(m.FORMAT) for t, m in MESSAGES.items() if m.FORMAT}
TEXT_TYPES = {ConfigValues.TYPE}


class _Hmac:
    """HMAC-SHA256 under one key with its padded key blocks hashed once (RFC 2104: H((K⊕opad) ‖ H((K⊕ipad) ‖
    m))); a tag then costs two hash copies, not a new HMAC context: about 1.7 µs instead of 4.6 µs here."""

    def __init__(self, key: bytes):
        block = (hashlib.sha256(key).digest() if len(key) > 64 else key).ljust(64, b"\0")
        self.inner = hashlib.sha256(bytes(b ^ 0x36 for b in block))
        self.outer = hashlib.sha256(bytes(b ^ 0x5C for b in block))

    def digest(self, data: bytes) -> bytes:
        inner = self.inner.copy()
        inner.update(data)
        outer = self.outer.copy()
        outer.update(inner.digest())
        return outer.digest()


class Auth:
    """The tags of one side (module docstring): the shared ``key`` tags Hellos; `begin` derives the
    session's two keys from both nonces, one per direction, which tag everything else.  Two keys, so that a
    frame sent back to its own sender (reflected) fails its tag there."""

    def __init__(self, key: bytes):
        if len(key) < 16:
            raise ProtocolError(f"key: {len(key)} bytes, must be at least 16 (e.g. head -c 32 /dev/urandom)")
        self.key = key
        self._hello = _Hmac(key)
        self.sending: _Hmac | None = None
        self.receiving: _Hmac | None = None

    def begin(self, host_nonce: bytes, robot_nonce: bytes, host: bool) -> None:
        """The session of these nonces, for the host's side (``host``) or the robot's."""
        nonces = host_nonce + robot_nonce
        to_robot = _Hmac(self._hello.digest(b"vtfic host to robot" + nonces))
        to_host = _Hmac(self._hello.digest(b"vtfic robot to host" + nonces))
        self.sending, self.receiving = (to_robot, to_host) if host else (to_host, to_robot)

    @property
    def in_session(self) -> bool:
        """Whether `begin` has derived the session keys."""
        return self.sending is not None

    def tag(self, kind: int, data: bytes, sending: bool = True) -> bytes | None:
        """The tag of a frame of type ``kind`` over ``data`` (header and payload), one this side sends or (not
        ``sending``) one it receives; None before a session for anything but a Hello."""
        mac = self._hello if kind == Hello.TYPE else (self.sending if sending else self.receiving)
        return None if mac is None else mac.digest(data)[:TAG_SIZE]


@dataclass(frozen=True)
class Header:
    """A decoded frame's header fields; the magic, version, payload length and reserved field were checked and
    are not kept."""

    type: int
    leg: int
    flags: int
    sequence: int
    echo: int  # the last sequence number received from the peer
    stamp_ns: int  # sender's monotonic clock [ns]


@dataclass(frozen=True)
class Frame:
    """One accepted frame: its `Header` and its message."""

    header: Header
    message: Message


def payload_size(kind: type[Message]) -> int:
    """The payload's size [bytes] of a fixed-size message type."""
    return _PAYLOAD[kind.TYPE].size


def _flatten(message: Message) -> tuple:
    groups = getattr(message, "GROUPS", {})
    out: list[Any] = []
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
            args.append(tuple(values[k : k + n]))
            k += n
        else:
            args.append(values[k])
            k += 1
    return kind(*args)


_BYTES = {"config_hash": 32, "nonce": 16, "peer_nonce": 16}  # Hello's byte fields and their sizes


def _payload(message: Message) -> bytes:
    if message.TYPE in TEXT_TYPES:
        text = cast(ConfigValues, message).text.encode("utf-8")  # TEXT_TYPES holds only ConfigValues.TYPE
        if len(text) > MAX_TEXT:
            raise ProtocolError(f"{type(message).__name__}.text: {len(text)} bytes, at most {MAX_TEXT}")
        return text
    values = _flatten(message)
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            raise ProtocolError(f"{type(message).__name__}: {v!r} is not finite; every value sent must be")
    for name, size in _BYTES.items():
        value = getattr(message, name, None)
        if value is not None and len(value) != size:
            raise ProtocolError(f"{type(message).__name__}.{name}: {len(value)} bytes, must be {size}")
    try:
        return _PAYLOAD[message.TYPE].pack(*values)
    except struct.error as exc:
        raise ProtocolError(f"{type(message).__name__}: {exc}") from None


def encode(
    message: Message,
    *,
    sequence: int,
    echo: int = 0,
    stamp_ns: int = 0,
    leg: int = BODY_LEG,
    flags: int = 0,
    auth: Auth | None = None,
) -> bytes:
    """One frame, tagged when ``auth`` is given.  Raises `ProtocolError` for a value that cannot be
    sent (non-finite, out of its field's range, a wrong-length byte field, a text too long; with ``auth``,
    anything but a Hello before the session), so nothing unusable ever leaves."""
    if not 0 <= leg <= 0xFF:
        raise ProtocolError(f"leg = {leg}: must be 0…{LEGS_PER_ROBOT - 1} or {BODY_LEG}")
    payload = _payload(message)
    flags = (flags | FLAG_TAG) if auth is not None else (flags & ~FLAG_TAG)
    try:
        header = HEADER.pack(
            MAGIC,
            VERSION,
            message.TYPE,
            leg,
            flags,
            sequence & 0xFFFFFFFF,
            echo & 0xFFFFFFFF,
            stamp_ns,
            len(payload),
            0,
        )
    except struct.error as exc:
        raise ProtocolError(f"{type(message).__name__}: {exc}") from None
    body = header + payload
    if auth is not None:
        tag = auth.tag(message.TYPE, body)
        if tag is None:
            raise ProtocolError(f"{type(message).__name__}: no session yet; only a Hello may be sent before it")
        body += tag
    return body + TRAILER.pack(zlib.crc32(body))


REJECTIONS = (
    "truncated",
    "bad_magic",
    "bad_version",
    "bad_type",
    "bad_length",
    "bad_crc",
    "bad_reserved",
    "non_finite",
    "bad_text",
    "no_tag",
    "bad_tag",
    "unexpected_tag",
)


class Decoder:
    """Decodes frames; counts what it rejects (``rejected[reason]``) and what it accepts (``accepted``).

    With ``auth`` every frame must carry a valid tag (``no_tag``, ``bad_tag``); without, a tagged frame
    cannot be checked and is dropped (``unexpected_tag``: the peer holds a key this side lacks).
    ``foreign_version``: the version of the last Hello rejected for its version, for the error message."""

    def __init__(self, auth: Auth | None = None):
        self.auth = auth
        self.accepted = 0
        self.rejected = dict.fromkeys(REJECTIONS, 0)
        self.foreign_version: int | None = None

    def _reject(self, reason: str) -> None:
        self.rejected[reason] += 1

    def decode(self, data: bytes) -> Frame | None:
        """The frame in ``data``, or None (counted) when it must not be used."""
        if len(data) < HEADER_SIZE + TRAILER_SIZE:
            return self._reject("truncated")  # type: ignore[func-returns-value]  # None on purpose
        magic, version, kind, leg, flags, seq, echo, stamp, length, reserved = HEADER.unpack_from(data)
        if magic != MAGIC:
            return self._reject("bad_magic")  # type: ignore[func-returns-value]  # None on purpose
        if not OLDEST <= version <= VERSION:
            if kind == Hello.TYPE:
                self.foreign_version = version
            return self._reject("bad_version")  # type: ignore[func-returns-value]  # None on purpose
        if kind not in MESSAGES:
            return self._reject("bad_type")  # type: ignore[func-returns-value]  # None on purpose
        if length != _PAYLOAD[kind].size if kind not in TEXT_TYPES else length > MAX_TEXT:
            return self._reject("bad_length")  # type: ignore[func-returns-value]  # None on purpose
        tag = TAG_SIZE if flags & FLAG_TAG else 0
        size = HEADER_SIZE + length + tag + TRAILER_SIZE
        if len(data) != size:
            return self._reject(  # type: ignore[func-returns-value]  # None on purpose
                "truncated" if len(data) < size else "bad_length"
            )
        (crc,) = TRAILER.unpack_from(data, size - TRAILER_SIZE)
        if crc != zlib.crc32(data[: size - TRAILER_SIZE]):
            return self._reject("bad_crc")  # type: ignore[func-returns-value]  # None on purpose
        if reserved != 0:
            return self._reject("bad_reserved")  # type: ignore[func-returns-value]  # None on purpose
        if self.auth is None:
            if tag:
                return self._reject("unexpected_tag")  # type: ignore[func-returns-value]  # None on purpose
        elif not tag:
            return self._reject("no_tag")  # type: ignore[func-returns-value]  # None on purpose
        else:
            expected = self.auth.tag(kind, data[: HEADER_SIZE + length], sending=False)
            if expected is None or not hmac.compare_digest(expected, data[HEADER_SIZE + length : size - TRAILER_SIZE]):
                return self._reject("bad_tag")  # type: ignore[func-returns-value]  # None on purpose
        if kind in TEXT_TYPES:
            try:
                message: Message = cast(
                    "type[ConfigValues]", MESSAGES[kind]
                )(  # TEXT_TYPES: ConfigValues only
                    data[HEADER_SIZE : HEADER_SIZE + length].decode("utf-8")
                )
            except UnicodeDecodeError:
                return self._reject("bad_text")  # type: ignore[func-returns-value]  # None on purpose
        else:
            values = _PAYLOAD[kind].unpack_from(data, HEADER_SIZE)
            if any(isinstance(v, float) and not math.isfinite(v) for v in values):
                return self._reject("non_finite")  # type: ignore[func-returns-value]  # None on purpose
            message = _unflatten(MESSAGES[kind], values)
        self.accepted += 1
        return Frame(Header(kind, leg, flags, seq, echo, stamp), message)


def negotiate(hello: Hello) -> int:
    """The version both sides speak (the newest both know); `ProtocolError` when there is none."""
    agreed = min(VERSION, hello.protocol)
    if agreed < max(OLDEST, hello.oldest):
        raise ProtocolError(
            f"Hello: the peer speaks protocol {_versions(hello.oldest, hello.protocol)}, this side "
            f"{_versions(OLDEST, VERSION)}: update the older side"
        )
    return agreed


def refuse_foreign(decoder: Decoder) -> None:
    """Raise the clear message for a peer whose Hello was dropped for its version (it cannot read ours)."""
    v = decoder.foreign_version
    if v is not None:
        raise ProtocolError(
            f"Hello: the peer speaks protocol {v}, this side {_versions(OLDEST, VERSION)} "
            f"(protocol 2 carries the accelerometer for the body monitor): update the older side"
        )


def _versions(lo: int, hi: int) -> str:
    return str(hi) if lo == hi else f"{lo}…{hi}"
