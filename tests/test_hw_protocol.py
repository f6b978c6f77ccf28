"""The wire protocol (vtfic.hw.protocol): golden bytes with CRC vectors (written independently of the
encoder by tests/golden/hw/make_frames.py), round trips, tags, version negotiation, and fuzzing of
truncated, corrupt, forged and non-finite frames (never used, always counted)."""

import struct
import zlib
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vtfic.hw import protocol as p

GOLDEN = Path(__file__).parent / "golden" / "hw"

#: one message of each type; every float is exact in float32, so a round trip gives it back unchanged
EXAMPLES = {
    "leg_command": (p.LegCommand(p.MODE_VELOCITY, -0.125, -0.875, 2.5, 1.0, 0.0078125), 2, p.FLAG_ENABLE),
    "leg_state": (p.LegState(600.0, -0.875, 0.0625, (0.75, 0.5, 0.625, 0.75, 0.5, 0.625),
                             (0.0, 0.25, -0.25, 0.125, -0.125, 0.0), (0x27, 0x27, 0x27, 0x27, 0x27, 0x1237),
                             0x80000001, 1), 4, p.FLAG_ENABLE),
    "body_state": (p.BodyState(0.015625, -0.03125, 0.5, -0.25, 0.0, 1.5, (0.25, -0.5, 9.8125), 1), p.BODY_LEG, 0),
    "heartbeat": (p.Heartbeat(1), p.BODY_LEG, 0),
    "estop": (p.EStop(1), p.BODY_LEG, p.FLAG_ESTOP),
    "reset": (p.Reset(), p.BODY_LEG, 0),
    "hello": (p.Hello(2, 2, 0, 10, bytes(range(32)), bytes(range(16)), bytes(16), tuple(range(1, 11)) + (0,) * 6),
              p.BODY_LEG, 0),
    "config_values": (p.ConfigValues('{"values": {"speed": 1.5}, "final": true}'), p.BODY_LEG, 0),
}
KEY, HOST_NONCE, ROBOT_NONCE = bytes(range(100, 132)), bytes(range(16)), bytes(range(16, 32))


def _frame(name: str, auth=None) -> bytes:
    message, leg, flags = EXAMPLES[name]
    return p.encode(message, sequence=0x01020304, echo=0x0A0B0C0D, stamp_ns=1_234_567_890_123, leg=leg, flags=flags,
                    auth=auth)


def _session(key: bytes = KEY, host: bool = True) -> p.Auth:
    """A side of the session of HOST_NONCE and ROBOT_NONCE: the host's (it sends the tagged command) or
    the robot's (it receives it)."""
    auth = p.Auth(key)
    auth.begin(HOST_NONCE, ROBOT_NONCE, host)
    return auth


def _robot(key: bytes = KEY) -> p.Auth:
    return _session(key, host=False)


def _vectors() -> dict:
    out = {}
    for line in (GOLDEN / "crc32.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, crc = line.split()
            out[name] = int(crc, 16)
    return out


def test_the_crc_is_ieee_crc32():
    assert zlib.crc32(b"123456789") == 0xCBF43926   # the standard check value of CRC-32/ISO-HDLC
    assert _vectors()["check_123456789"] == 0xCBF43926


@pytest.mark.parametrize("name", EXAMPLES)
def test_frames_equal_the_golden_bytes_and_their_crc_vectors(name):
    frame = _frame(name)
    golden = (GOLDEN / f"{name}.bin").read_bytes()
    assert frame == golden
    assert struct.unpack_from("<I", golden, len(golden) - 4)[0] == _vectors()[name]
    assert zlib.crc32(golden[:-4]) == _vectors()[name]
    dec = p.Decoder().decode(golden)
    assert dec.message == EXAMPLES[name][0]
    assert (dec.header.sequence, dec.header.echo, dec.header.stamp_ns) == (0x01020304, 0x0A0B0C0D, 1_234_567_890_123)


def test_the_header_layout_is_the_documented_one():
    frame = _frame("leg_state")
    assert frame[:4] == b"VTFC" and frame[4] == p.VERSION and frame[5] == p.LegState.TYPE
    assert frame[6] == 4 and frame[7] == p.FLAG_ENABLE
    assert frame[8:12] == bytes([4, 3, 2, 1]) and frame[12:16] == bytes([0x0D, 0x0C, 0x0B, 0x0A])   # little-endian
    assert struct.unpack_from("<Q", frame, 16)[0] == 1_234_567_890_123
    assert struct.unpack_from("<HH", frame, 24) == (80, 0)
    assert len(frame) == p.HEADER_SIZE + 80 + p.TRAILER_SIZE == 112
    assert {k: p.payload_size(m) for k, m in p.MESSAGES.items() if m.FORMAT} == {1: 24, 2: 80, 3: 40, 4: 4, 5: 4,
                                                                                6: 0, 7: 136}


def test_a_tagged_frame_equals_its_golden_bytes_and_only_its_session_accepts_it():
    frame = _frame("leg_command", _session())
    assert frame == (GOLDEN / "leg_command_tagged.bin").read_bytes()
    assert frame[7] == p.FLAG_ENABLE | p.FLAG_TAG and len(frame) == p.HEADER_SIZE + 24 + p.TAG_SIZE + p.TRAILER_SIZE
    assert zlib.crc32(frame[:-4]) == _vectors()["leg_command_tagged"]
    assert p.Decoder(_robot()).decode(frame).message == EXAMPLES["leg_command"][0]
    other_session = p.Auth(KEY)
    other_session.begin(HOST_NONCE, bytes(16), host=False)   # an earlier session: another robot nonce
    assert _reject(frame, other_session) == "bad_tag"
    assert _reject(frame, _robot(b"k" * 32)) == "bad_tag"               # another key
    assert _reject(frame, _session()) == "bad_tag"                      # sent back to the host: reflected
    assert _reject(frame) == "unexpected_tag"                          # a side without the key
    assert _reject(_frame("leg_command"), _robot()) == "no_tag"        # an untagged frame to a side with one
    assert _reject(frame, p.Auth(KEY)) == "bad_tag"                     # before any session
    hello = _frame("hello", p.Auth(KEY))                                # a Hello is tagged with the key itself
    assert p.Decoder(p.Auth(KEY)).decode(hello).message == EXAMPLES["hello"][0]


@settings(max_examples=200, deadline=None)
@given(key=st.binary(min_size=16, max_size=150), data=st.binary(max_size=300))
def test_the_tag_is_hmac_sha256_as_the_standard_library_computes_it(key, data):
    import hmac
    auth = p.Auth(key)
    assert auth.tag(p.Hello.TYPE, data) == hmac.digest(key, data, "sha256")[:p.TAG_SIZE]
    auth.begin(HOST_NONCE, ROBOT_NONCE, host=True)
    to_robot = hmac.digest(key, b"vtfic host to robot" + HOST_NONCE + ROBOT_NONCE, "sha256")
    to_host = hmac.digest(key, b"vtfic robot to host" + HOST_NONCE + ROBOT_NONCE, "sha256")
    assert auth.tag(p.LegCommand.TYPE, data) == hmac.digest(to_robot, data, "sha256")[:p.TAG_SIZE]
    assert auth.tag(p.LegState.TYPE, data, sending=False) == hmac.digest(to_host, data, "sha256")[:p.TAG_SIZE]


def test_a_forged_tag_or_payload_is_always_rejected():
    """Every bit of a tagged frame flipped, and the CRC made right again: the tag catches what the CRC no
    longer can."""
    frame = _frame("leg_command", _session())
    for i in range(len(frame) - 4):
        for bit in range(8):
            bad = bytearray(frame[:-4])
            bad[i] ^= 1 << bit
            assert _reject(_resealed(bytes(bad)), _robot()) in p.REJECTIONS


def test_a_peer_of_protocol_1_is_refused_with_a_message_that_says_so():
    v1_hello = bytearray(_frame("hello")[:-4])
    v1_hello[4] = 1
    d = p.Decoder()
    assert d.decode(_resealed(bytes(v1_hello))) is None and d.rejected["bad_version"] == 1
    with pytest.raises(p.ProtocolError, match="speaks protocol 1, this side 2"):
        p.refuse_foreign(d)
    p.refuse_foreign(p.Decoder())   # nothing foreign seen: nothing to say
    hello = EXAMPLES["hello"][0]
    assert p.negotiate(hello) == 2
    from dataclasses import replace
    with pytest.raises(p.ProtocolError, match="speaks protocol 3, this side 2"):
        p.negotiate(replace(hello, protocol=3, oldest=3))
    assert p.negotiate(replace(hello, protocol=3, oldest=2)) == 2   # a newer peer that still speaks ours


def test_config_values_texts_are_bounded_and_must_be_utf8():
    with pytest.raises(p.ProtocolError, match="at most"):
        p.encode(p.ConfigValues("x" * (p.MAX_TEXT + 1)), sequence=0)
    frame = bytearray(_frame("config_values")[:-4])
    frame[p.HEADER_SIZE] = 0xFF   # not UTF-8
    assert _reject(_resealed(bytes(frame))) == "bad_text"
    long = bytearray(_frame("config_values")[:-4])
    struct.pack_into("<H", long, 24, p.MAX_TEXT + 1)
    assert _reject(_resealed(bytes(long))) == "bad_length"


f32 = st.floats(width=32, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(mode=st.integers(0, 3), v=st.lists(f32, min_size=5, max_size=5), seq=st.integers(0, 2**32 - 1),
       stamp=st.integers(0, 2**64 - 1), leg=st.integers(0, 5))
def test_leg_commands_round_trip(mode, v, seq, stamp, leg):
    msg = p.LegCommand(mode, *v)
    frame = p.Decoder().decode(p.encode(msg, sequence=seq, stamp_ns=stamp, leg=leg))
    assert frame.message == msg and frame.header.sequence == seq and frame.header.leg == leg


@settings(max_examples=200, deadline=None)
@given(v=st.lists(f32, min_size=15, max_size=15), status=st.lists(st.integers(0, 0xFFFF), min_size=6, max_size=6),
       faults=st.integers(0, 2**32 - 1), contact=st.integers(0, 1))
def test_leg_states_round_trip(v, status, faults, contact):
    msg = p.LegState(v[0], v[1], v[2], tuple(v[3:9]), tuple(v[9:15]), tuple(status), faults, contact)
    assert p.Decoder().decode(p.encode(msg, sequence=1)).message == msg


def _reject(frame: bytes, auth=None) -> str:
    d = p.Decoder(auth)
    assert d.decode(frame) is None and d.accepted == 0
    (reason,) = [k for k, n in d.rejected.items() if n]
    return reason


@pytest.mark.parametrize("name", EXAMPLES)
def test_every_truncation_and_every_bit_flip_is_rejected(name):
    frame = _frame(name)
    for n in range(len(frame)):
        assert _reject(frame[:n]) in ("truncated", "bad_length")
    assert _reject(frame + b"\0") == "bad_length"
    for i in range(len(frame)):
        for bit in range(8):
            bad = bytearray(frame)
            bad[i] ^= 1 << bit
            assert _reject(bytes(bad)) in p.REJECTIONS


def _resealed(body: bytes) -> bytes:
    return body + struct.pack("<I", zlib.crc32(body))


def test_a_well_sealed_frame_with_a_wrong_version_reserved_field_or_a_nan_is_rejected():
    frame = bytearray(_frame("body_state"))
    wrong_version = bytearray(frame[:-4])
    wrong_version[4] = p.VERSION + 1
    assert _reject(_resealed(bytes(wrong_version))) == "bad_version"
    reserved = bytearray(frame[:-4])
    reserved[26] = 1
    assert _reject(_resealed(bytes(reserved))) == "bad_reserved"
    nan = bytearray(frame[:-4])
    nan[p.HEADER_SIZE:p.HEADER_SIZE + 4] = struct.pack("<f", float("nan"))
    assert _reject(_resealed(bytes(nan))) == "non_finite"
    unknown = bytearray(frame[:-4])
    unknown[5] = 99
    assert _reject(_resealed(bytes(unknown))) == "bad_type"


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_never_raise_and_are_never_accepted(data):
    d = p.Decoder()
    assert d.decode(data) is None and sum(d.rejected.values()) == 1


def test_nothing_unusable_is_ever_sent():
    with pytest.raises(p.ProtocolError, match="not finite"):
        p.encode(p.BodyState(float("nan"), 0, 0, 0, 0, 0, (0.0, 0.0, 9.81)), sequence=0)
    with pytest.raises(p.ProtocolError, match="must be 6"):
        p.encode(p.LegState(0.0, 0.0, 0.0, (0.0,) * 5, (0.0,) * 6, (0,) * 6, 0, 0), sequence=0)
    hello = EXAMPLES["hello"][0]
    from dataclasses import replace
    with pytest.raises(p.ProtocolError, match="32"):
        p.encode(replace(hello, config_hash=b"short"), sequence=0)
    with pytest.raises(p.ProtocolError, match="nonce: 3 bytes, must be 16"):
        p.encode(replace(hello, nonce=b"abc"), sequence=0)
    with pytest.raises(p.ProtocolError, match="no session yet"):
        p.encode(p.Heartbeat(1), sequence=0, auth=p.Auth(KEY))
    with pytest.raises(p.ProtocolError, match="at least 16"):
        p.Auth(b"short")
    with pytest.raises(p.ProtocolError):
        p.encode(p.Heartbeat(300), sequence=0)   # a u8 field
