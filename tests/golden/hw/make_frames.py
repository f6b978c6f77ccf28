"""Writes the golden frames of protocol 2 beside this file, from the byte tables of docs/hardware.md
("Wire protocol"), with ``struct``, ``zlib`` and ``hmac`` only: it does not import vtfic, so the frames
are an independent statement of the layout that ``tests/test_hw_protocol.py`` holds ``encode`` to.

Run it (``python tests/golden/hw/make_frames.py``) only when the protocol's version changes, and say why
in the commit.  Every float below is exact in float32.
"""

import hashlib
import hmac
import struct
import zlib
from pathlib import Path

HERE = Path(__file__).parent
VERSION = 2
SEQ, ECHO, STAMP = 0x01020304, 0x0A0B0C0D, 1_234_567_890_123
KEY = bytes(range(100, 132))                       # the tagged example's key (32 bytes)
HOST_NONCE, ROBOT_NONCE = bytes(range(16)), bytes(range(16, 32))


def header(kind: int, leg: int, flags: int, length: int) -> bytes:
    # magic, version, type, leg, flags, sequence, echo, stamp [ns], payload length, reserved
    return b"VTFC" + struct.pack("<BBBBIIQHH", VERSION, kind, leg, flags, SEQ, ECHO, STAMP, length, 0)


PAYLOADS = {   # name: (type, leg, flags, payload)
    "leg_command": (1, 2, 0x01, struct.pack("<B3xfffff", 1, -0.125, -0.875, 2.5, 1.0, 0.0078125)),
    "leg_state": (2, 4, 0x01, struct.pack("<fff6f6f6HIB3x", 600.0, -0.875, 0.0625,
                                          0.75, 0.5, 0.625, 0.75, 0.5, 0.625, 0.0, 0.25, -0.25, 0.125, -0.125, 0.0,
                                          0x27, 0x27, 0x27, 0x27, 0x27, 0x1237, 0x80000001, 1)),
    "body_state": (3, 0xFF, 0, struct.pack("<6f3fB3x", 0.015625, -0.03125, 0.5, -0.25, 0.0, 1.5,
                                           0.25, -0.5, 9.8125, 1)),
    "heartbeat": (4, 0xFF, 0, struct.pack("<B3x", 1)),
    "estop": (5, 0xFF, 0x02, struct.pack("<B3x", 1)),
    "reset": (6, 0xFF, 0, b""),
    "hello": (7, 0xFF, 0, struct.pack("<HHBBxx32s16s16s16I", 2, 2, 0, 10, bytes(range(32)), HOST_NONCE, bytes(16),
                                      *range(1, 11), *([0] * 6))),
    "config_values": (8, 0xFF, 0, b'{"values": {"speed": 1.5}, "final": true}'),
}


def main() -> None:
    crcs = {}
    for name, (kind, leg, flags, payload) in PAYLOADS.items():
        body = header(kind, leg, flags, len(payload)) + payload
        crcs[name] = zlib.crc32(body)
        (HERE / f"{name}.bin").write_bytes(body + struct.pack("<I", crcs[name]))
    # a tagged LegCommand from the host in the session of HOST_NONCE and ROBOT_NONCE under KEY
    session = hmac.digest(KEY, b"vtfic host to robot" + HOST_NONCE + ROBOT_NONCE, "sha256")
    kind, leg, flags, payload = PAYLOADS["leg_command"]
    body = header(kind, leg, flags | 0x80, len(payload)) + payload
    body += hmac.digest(session, body, "sha256")[:16]
    crcs["leg_command_tagged"] = zlib.crc32(body)
    (HERE / "leg_command_tagged.bin").write_bytes(body + struct.pack("<I", crcs["leg_command_tagged"]))
    lines = ["# CRC-32 (IEEE, zlib.crc32) of each golden frame's header, payload and tag, and the standard check value",
             f"check_123456789 {zlib.crc32(b'123456789'):08x}"] + [f"{n} {c:08x}" for n, c in crcs.items()]
    (HERE / "crc32.txt").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
