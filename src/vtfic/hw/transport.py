"""Transports behind one interface, and the link that numbers, checks and counts frames.

A :class:`Transport` moves whole frames (bytes): ``send(frame)`` never blocks, ``receive(deadline)``
returns the frames that arrived by ``deadline`` (a ``time.monotonic()`` value; a deadline in the past
polls).  Two transports exist so far:

* :class:`InprocTransport` — a connected pair in one process, for unit tests;
* :class:`UdpTransport` — a non-blocking UDP socket; a local endpoint must be on the loopback unless
  asked otherwise (``allow_remote``), and nothing is ever sent to a multicast address.

A :class:`Link` sits on a transport: it stamps outgoing frames with its sequence number, the last
sequence it received and the monotonic clock, and it decodes incoming ones.  It drops what must not
be used and counts it: frames that fail to decode (by reason, :data:`protocol.REJECTIONS`), frames
older than the newest one seen (``out_of_order``: stale or reordered), frames older than ``max_age``
(``late``), and the sequence numbers never seen (``lost``).
"""

from __future__ import annotations

import ipaddress
import select
import socket
import time
from collections import deque
from typing import Optional, Protocol

from . import protocol as p


class Transport(Protocol):
    def send(self, frame: bytes) -> None: ...
    def receive(self, deadline: float) -> list[bytes]: ...
    def close(self) -> None: ...


class InprocTransport:
    """One end of an in-process pair (:meth:`pair`)."""

    def __init__(self):
        self._inbox: deque[bytes] = deque()
        self.peer: Optional["InprocTransport"] = None

    @classmethod
    def pair(cls) -> tuple["InprocTransport", "InprocTransport"]:
        a, b = cls(), cls()
        a.peer, b.peer = b, a
        return a, b

    def send(self, frame: bytes) -> None:
        if self.peer is not None:
            self.peer._inbox.append(bytes(frame))

    def receive(self, deadline: float) -> list[bytes]:
        out = list(self._inbox)
        self._inbox.clear()
        return out

    def close(self) -> None:
        self.peer = None


def _check_address(host: str, allow_remote: bool, what: str) -> None:
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise p.ProtocolError(f"{what} {host!r}: give an IP address (127.0.0.1 for this machine)") from None
    if ip.is_multicast:
        raise p.ProtocolError(f"{what} {host}: multicast is never used")
    if not ip.is_loopback and not allow_remote:
        raise p.ProtocolError(f"{what} {host}: not a loopback address (allow_remote=True for a real robot)")


class UdpTransport:
    """A non-blocking UDP endpoint bound to ``bind`` = (host, port); frames go to ``peer``, or to the
    address of the last frame received when ``peer`` is None (the fake hardware's side)."""

    MAX_FRAME = 2048

    def __init__(self, bind: tuple[str, int] = ("127.0.0.1", 0), peer: Optional[tuple[str, int]] = None,
                 allow_remote: bool = False):
        _check_address(bind[0], allow_remote, "bind")
        if peer is not None:
            _check_address(peer[0], allow_remote, "peer")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sock.bind(bind)
        self.address = self.sock.getsockname()
        self.peer = peer

    def send(self, frame: bytes) -> None:
        if self.peer is None:
            return   # nobody has spoken yet
        try:
            self.sock.sendto(frame, self.peer)
        except (BlockingIOError, ConnectionRefusedError):
            pass     # a full buffer or a peer not (yet) listening: the frame is lost, as on a wire

    def receive(self, deadline: float) -> list[bytes]:
        out = []
        while True:
            try:
                data, sender = self.sock.recvfrom(self.MAX_FRAME)
            except BlockingIOError:
                if out:
                    return out
                wait = deadline - time.monotonic()
                if wait <= 0:
                    return out
                ready, _, _ = select.select([self.sock], [], [], wait)
                if not ready:
                    return out
                continue
            except ConnectionRefusedError:   # an ICMP error from an earlier send
                continue
            if self.peer is None:
                self.peer = sender
            out.append(data)

    def close(self) -> None:
        self.sock.close()


class Link:
    """Frames over a transport: numbered, stamped, checked and counted (see the module docstring)."""

    def __init__(self, transport: Transport, max_age: float = float("inf")):
        self.transport, self.max_age = transport, max_age
        self.decoder = p.Decoder()
        self.sequence = 0
        self.last_received: Optional[int] = None   # the newest sequence number taken from the peer
        self.counts = dict.fromkeys(("received", "sent", "out_of_order", "late", "lost"), 0)

    def send(self, message: p.Message, leg: int = p.BODY_LEG, flags: int = 0) -> None:
        frame = p.encode(message, sequence=self.sequence, echo=self.last_received or 0,
                         stamp_ns=time.monotonic_ns(), leg=leg, flags=flags)
        self.sequence = (self.sequence + 1) & 0xFFFFFFFF
        self.transport.send(frame)
        self.counts["sent"] += 1

    def receive(self, deadline: float) -> list[p.Frame]:
        """The usable frames that arrived by ``deadline``, oldest first."""
        out = []
        now_ns = time.monotonic_ns()
        for data in self.transport.receive(deadline):
            frame = self.decoder.decode(data)
            if frame is None:
                continue
            seq = frame.header.sequence
            if self.last_received is not None:
                gap = (seq - self.last_received) & 0xFFFFFFFF
                if gap == 0 or gap >= 0x80000000:   # not newer than the newest: stale or reordered
                    self.counts["out_of_order"] += 1
                    continue
                self.counts["lost"] += gap - 1
            self.last_received = seq
            if (now_ns - frame.header.stamp_ns) * 1e-9 > self.max_age:
                self.counts["late"] += 1
                continue
            self.counts["received"] += 1
            out.append(frame)
        return out

    @property
    def counters(self) -> dict:
        """Every counter: the link's and the decoder's rejections by reason."""
        return {**self.counts, **self.decoder.rejected}

    def close(self) -> None:
        self.transport.close()
