"""Transports (in-process, UDP on the loopback) and the link's sequence checks and counters."""

import time

import pytest

from vtfic.hw import protocol as p
from vtfic.hw.transport import InprocTransport, Link, UdpTransport

HB = p.Heartbeat(1)


def _frames(n: int) -> list[bytes]:
    return [p.encode(HB, sequence=i, stamp_ns=time.monotonic_ns()) for i in range(n)]


def test_an_inproc_pair_carries_frames_both_ways():
    a, b = InprocTransport.pair()
    la, lb = Link(a), Link(b)
    la.send(p.BodyState(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, (0.0, 0.0, 9.75)))
    la.send(HB)
    got = lb.receive(time.monotonic())
    assert [f.message for f in got] == [p.BodyState(0.0, 0.0, 0.0, 0.0, 0.0, 1.0, (0.0, 0.0, 9.75)), HB]
    assert [f.header.sequence for f in got] == [0, 1]
    lb.send(HB)
    (back,) = la.receive(time.monotonic())
    assert back.header.echo == 1   # b echoes the last sequence it took from a


def test_udp_on_the_loopback_with_a_deadline():
    host = UdpTransport()
    leg = UdpTransport(peer=host.address)
    host.peer = leg.address
    try:
        lh, ll = Link(host), Link(leg)
        t0 = time.monotonic()
        assert lh.receive(t0 + 0.05) == []
        assert 0.04 <= time.monotonic() - t0 < 0.5   # waited for the deadline, not forever
        ll.send(p.LegState(600.0, -0.875, 0.0, (0.75,) * 6, (0.0,) * 6, (0x27,) * 6, 0, 1), leg=4)
        got = lh.receive(time.monotonic() + 1.0)
        assert len(got) == 1 and got[0].header.leg == 4 and got[0].message.force == 600.0
        assert host.address[0] == "127.0.0.1"
    finally:
        host.close()
        leg.close()


@pytest.mark.parametrize("bind, peer, words", [
    (("0.0.0.0", 0), None, "not a loopback"),
    (("127.0.0.1", 0), ("192.0.2.7", 9000), "not a loopback"),
    (("127.0.0.1", 0), ("239.1.2.3", 9000), "multicast"),
    (("localhost", 0), None, "IP address"),
])
def test_no_endpoint_off_the_loopback_and_never_multicast(bind, peer, words):
    with pytest.raises(p.ProtocolError, match=words):
        UdpTransport(bind, peer)


def _deliver(frames: list[bytes], **link) -> Link:
    a, b = InprocTransport.pair()
    lb = Link(b, **link)
    for f in frames:
        a.send(f)
    lb.kept = lb.receive(time.monotonic())
    return lb


def test_stale_reordered_and_duplicate_frames_are_dropped_and_counted():
    f = _frames(4)
    lb = _deliver([f[0], f[2], f[1], f[2], f[3]])
    assert [fr.header.sequence for fr in lb.kept] == [0, 2, 3]
    assert lb.counters["out_of_order"] == 2 and lb.counters["lost"] == 1 and lb.counters["received"] == 3


def test_lost_corrupt_and_late_frames_are_counted():
    f = _frames(6)
    bad = bytearray(f[1])
    bad[-1] ^= 0xFF
    lb = _deliver([f[0], bytes(bad), f[5]])
    assert lb.counters["bad_crc"] == 1 and lb.counters["lost"] == 4
    old = p.encode(HB, sequence=0, stamp_ns=time.monotonic_ns() - 2_000_000_000)
    lb = _deliver([old], max_age=1.0)
    assert lb.kept == [] and lb.counters["late"] == 1


def test_sequence_numbers_wrap_around():
    frames = [p.encode(HB, sequence=s, stamp_ns=time.monotonic_ns()) for s in (0xFFFFFFFE, 0xFFFFFFFF, 0, 1)]
    lb = _deliver(frames)
    assert len(lb.kept) == 4 and lb.counters["lost"] == 0 and lb.counters["out_of_order"] == 0
