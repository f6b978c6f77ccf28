"""Coverage-guided fuzzing (atheris, libFuzzer) of what a robot's host takes from a network or a bus.

    python tests/fuzz/fuzz_wire.py decoder STATS.json -max_total_time=30 [-seed=N]
    python tests/fuzz/fuzz_wire.py canopen STATS.json -max_total_time=30

``decoder``: :class:`vtfic.hw.protocol.Decoder` with and without a key, then the link's session and
sequence checks.  The first byte of each input picks how the rest is sealed, so that the fuzzer explores
past the CRC and the tag as well as before them: 0 raw, 1 with its CRC made right, 2 with its tag and CRC
made right (under the harness's session key).  Seeds: the golden frames.

``canopen``: a configured :class:`vtfic.hw.canopen_plant.CanopenPlant` on python-can's virtual bus; each
input is a sequence of CAN frames (11-bit id, up to 8 data bytes) handed to its network as the bus would,
then the measurement read.  Nothing may raise; every force is finite or NaN (a leg judged invalid).

Every input that raises is a crash (libFuzzer stops, exit code non-zero).  The totals (inputs, accepted,
rejections by reason) are written to STATS.json every 2,000 inputs.
"""

import json
import struct
import sys
import time
import zlib
from pathlib import Path

import atheris

with atheris.instrument_imports():
    from vtfic.hw import protocol as p
    from vtfic.hw import transport

GOLDEN = Path(__file__).resolve().parents[1] / "golden" / "hw"
KEY = bytes(range(100, 132))
STATS: dict = {"inputs": 0, "accepted": 0, "rejected": {}}


def _write(path: Path) -> None:
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(STATS, indent=1))
    tmp.replace(path)


def _decoder_target(stats_path: Path):
    auth, sender = p.Auth(KEY), p.Auth(KEY)   # the receiving side, and the peer whose tags the harness forges
    auth.begin(bytes(range(16)), bytes(range(16, 32)), host=False)
    sender.begin(bytes(range(16)), bytes(range(16, 32)), host=True)
    plain, keyed = p.Decoder(), p.Decoder(auth)

    class Wire:
        def __init__(self):
            self.inbox = []

        def receive(self, deadline):
            out, self.inbox = self.inbox, []
            return out

    wire = Wire()
    link = transport.Link(wire, auth=auth)

    def one(data: bytes) -> None:
        if not data:
            return
        mode, frame = data[0] % 3, data[1:]
        if mode >= 1 and len(frame) >= 4:
            body = frame[:-4]
            if mode == 2 and len(body) >= p.HEADER_SIZE + 16:
                head = body[:-16]
                tag = sender.tag(head[5], head) or bytes(16)
                body = head + tag
            frame = body + struct.pack("<I", zlib.crc32(body))
        for decoder in (plain, keyed):
            got = decoder.decode(frame)
            assert got is None or isinstance(got, p.Frame)
        wire.inbox.append(frame)
        for f in link.receive(time.monotonic()):
            assert isinstance(f, p.Frame)
        STATS["inputs"] += 1
        STATS["accepted"] = plain.accepted + keyed.accepted
        STATS["rejected"] = {"plain": plain.rejected, "keyed": keyed.rejected, "link": link.counts}
        if STATS["inputs"] % 2000 == 0:
            _write(stats_path)
    return one


def _canopen_target(stats_path: Path):
    import math
    import uuid

    from vtfic.hw import cia402 as c
    from vtfic.hw.can_sim import VirtualRobot
    from vtfic.hw.canopen_plant import CanopenPlant
    from vtfic.sim.scenario import load_scenario, resolve
    sc = load_scenario("flat", ["run.x_end=0.2"]).with_plant("hexapod")
    cfg = c.load_config()
    channel = f"fuzz-{uuid.uuid4().hex[:8]}"
    robot = VirtualRobot(sc, cfg, channel)
    plant = CanopenPlant(resolve(sc), cfg, channel, "virtual")
    plant.reset()
    robot.close()   # from here on, only the fuzzer speaks on the bus
    ids = [0x80 + 0x100 * k + n for n in list(cfg.leg_node_ids) + [cfg.imu_node_id] for k in (1, 2, 3, 4)]
    ids += [0x80 + n for n in cfg.leg_node_ids] + [0x700 + n for n in list(cfg.leg_node_ids) + [cfg.imu_node_id]]
    STATS["rejected"] = {"legs_invalid": 0, "measurements": 0, "imu_invalid": 0, "malformed_frames": 0}

    def one(data: bytes) -> None:
        fdp = atheris.FuzzedDataProvider(data)
        for _ in range(fdp.ConsumeIntInRange(1, 16)):
            can_id = ids[fdp.ConsumeIntInRange(0, len(ids) - 1)] if fdp.ConsumeBool() else fdp.ConsumeIntInRange(0, 0x7FF)
            payload = fdp.ConsumeBytes(fdp.ConsumeIntInRange(0, 8))
            plant.network.notify(can_id, bytearray(payload), time.time())
        before = plant.counters["legs_invalid"]
        m = plant._measurement()
        STATS["inputs"] += 1
        if m is not None:
            assert all(math.isnan(f) or math.isfinite(f) for f in m.force)
            STATS["rejected"]["measurements"] += 1
            STATS["rejected"]["imu_invalid"] += int(m.specific_force is None)
        STATS["rejected"]["legs_invalid"] += plant.counters["legs_invalid"] - before
        STATS["rejected"]["malformed_frames"] = plant.counters["malformed_frames"]
        if STATS["inputs"] % 2000 == 0:
            _write(stats_path)
    return one


def main() -> None:
    target, stats_path, rest = sys.argv[1], Path(sys.argv[2]), sys.argv[3:]
    one = (_decoder_target if target == "decoder" else _canopen_target)(stats_path)
    corpus = []
    if target == "decoder":   # the golden frames, each in every sealing mode, as seeds
        seeds = stats_path.parent / "seeds"
        seeds.mkdir(exist_ok=True)
        for path in sorted(GOLDEN.glob("*.bin")):
            for mode in (0, 1, 2):
                (seeds / f"{path.stem}-{mode}").write_bytes(bytes([mode]) + path.read_bytes())
        corpus = [str(seeds)]
    import atexit
    atexit.register(_write, stats_path)
    atheris.Setup([sys.argv[0], *rest, *corpus], one)
    try:
        atheris.Fuzz()
    finally:
        _write(stats_path)


if __name__ == "__main__":
    main()
