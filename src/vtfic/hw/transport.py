"""Transports behind one interface, and the link that numbers, checks and counts frames.

A `Transport` moves whole frames (bytes): ``send(frame)`` never blocks, ``receive(deadline)``
returns the frames that arrived by ``deadline`` (a ``time.monotonic()`` value; a deadline in the past
polls).  Two transports exist so far:

* `InprocTransport` — a connected pair in one process, for unit tests;
* `UdpTransport` — a non-blocking UDP socket; a local endpoint must be on the loopback unless
  asked otherwise (``allow_remote``), and nothing is ever sent to a multicast address.

A `Link` sits on a transport: it stamps outgoing frames with its sequence number, the last
sequence it received and the monotonic clock, and it decodes incoming ones.  It drops what must not
be used and counts it: frames that fail to decode (by reason, `protocol.REJECTIONS`), frames
older than the newest one seen (``out_of_order``: stale, reordered, duplicated or replayed), frames
older than ``max_age`` (``late``), the sequence numbers never seen (``lost``), and Hellos that open no
new session (``replayed``: a nonce seen before, or an answer to a Hello this side did not send).

The link also keeps the session (`vtfic.hw.protocol`, "Authentication"): the host draws a nonce
for its opening Hello (`Link.open_session`); the side that receives an opening Hello draws its
own and answers with both; from then on both sides know both nonces, and with a key (``auth``) every
frame after the Hellos carries the session's tag.  Frames are decoded one by one, so a measurement in
the same datagram batch as the Hello that starts its session is already checked with the session key.
"""

from __future__ import annotations

import ipaddress
import os
import select
import socket
import time
from collections import deque
from typing import Protocol

from . import protocol as p


class Transport(Protocol):
    """What moves whole frames (bytes) for a `Link` (module docstring)."""

    def send(self, frame: bytes) -> None:
        """Send one frame without blocking; a frame that cannot be sent is lost."""
        ...

    def receive(self, deadline: float) -> list[bytes]:
        """The frames that arrived by ``deadline`` (``time.monotonic()`` [s]; one in the past polls)."""
        ...

    def close(self) -> None:
        """Release the transport."""
        ...


class InprocTransport:
    """One end of an in-process pair (`pair`)."""

    def __init__(self) -> None:
        self._inbox: deque[bytes] = deque()
        self.peer: InprocTransport | None = None

    @classmethod
    def pair(cls) -> tuple[InprocTransport, InprocTransport]:
        """Two connected ends: what one sends, the other receives."""
        a, b = cls(), cls()
        a.peer, b.peer = b, a
        return a, b

    def send(self, frame: bytes) -> None:
        """Append a copy of ``frame`` to the peer's inbox (nothing once closed)."""
        if self.peer is not None:
            self.peer._inbox.append(bytes(frame))

    def receive(self, deadline: float) -> list[bytes]:
        """Every frame in the inbox, oldest first; it never waits (``deadline`` is ignored)."""
        out = list(self._inbox)
        self._inbox.clear()
        return out

    def close(self) -> None:
        """Disconnect from the peer: later frames from this end go nowhere."""
        self.peer = None


def is_loopback(host: str) -> bool:
    """Whether ``host`` (an IP address) is this machine's loopback; `ProtocolError` for a name or a
    multicast address (never used)."""
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        raise p.ProtocolError(f"{host!r}: give an IP address (127.0.0.1 for this machine)") from None
    if ip.is_multicast:
        raise p.ProtocolError(f"{host}: multicast is never used")
    if ip.version != 4:
        raise p.ProtocolError(f"{host}: the link speaks IPv4 only (127.0.0.1 for this machine)")
    return ip.is_loopback


def _check_address(host: str, allow_remote: bool, what: str) -> None:
    try:
        loopback = is_loopback(host)
    except p.ProtocolError as exc:
        raise p.ProtocolError(f"{what} {exc}") from None
    if not loopback and not allow_remote:
        raise p.ProtocolError(f"{what} {host}: not a loopback address (allow_remote=True for a real robot)")


class UdpTransport:
    """A non-blocking UDP endpoint bound to ``bind`` = (host, port); frames go to ``peer``.  With ``peer``
    None (the fake hardware's side) they go to whoever sent the opening Hello the link accepted
    (`adopt`), never merely to the first datagram's sender: anyone may send a datagram.

    A frame that cannot be sent (a full buffer, a peer not listening, a network that is down) is lost, as
    on a wire, and counted in ``send_errors``.  One receive takes at most `MAX_BATCH` datagrams."""

    MAX_FRAME = 2048
    MAX_BATCH = 256

    def __init__(
        self, bind: tuple[str, int] = ("127.0.0.1", 0), peer: tuple[str, int] | None = None, allow_remote: bool = False
    ):
        _check_address(bind[0], allow_remote, "bind")
        if peer is not None:
            _check_address(peer[0], allow_remote, "peer")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sock.bind(bind)
        self.address = self.sock.getsockname()
        self.peer = peer
        self.senders: list = []  # the sender of each datagram of the last receive
        self.send_errors = 0

    def adopt(self, index: int) -> None:
        """Answer from now on the sender of datagram ``index`` of the last receive (the link accepted its
        opening Hello)."""
        self.peer = self.senders[index]

    def send(self, frame: bytes) -> None:
        """Send ``frame`` to the peer as one datagram; nothing before there is a peer, and a frame that cannot be
        sent is counted in ``send_errors``."""
        if self.peer is None:
            return  # nobody has opened a session yet
        try:
            self.sock.sendto(frame, self.peer)
        except OSError:  # full buffer, peer not listening, network down: lost, as on a wire
            self.send_errors += 1

    def receive(self, deadline: float) -> list[bytes]:
        """The datagrams (at most `MAX_BATCH`, each up to `MAX_FRAME` bytes) waiting now, or else the
        first ones to come by ``deadline`` (``time.monotonic()`` [s]); their senders go to ``senders``."""
        out: list[bytes]
        out, self.senders = [], []
        while len(out) < self.MAX_BATCH:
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
            except ConnectionRefusedError:  # an ICMP error from an earlier send
                continue
            out.append(data)
            self.senders.append(sender)
        return out

    def close(self) -> None:
        """Close the socket."""
        self.sock.close()


NO_NONCE = bytes(16)


def older(sequence: int, than: int) -> bool:
    """Whether u32 ``sequence`` comes before ``than`` (serial-number arithmetic: they wrap at 2³²)."""
    return (sequence - than) & 0xFFFFFFFF >= 0x80000000


SESSION_HOLD_S = 1.0  # [s] while the session's peer was heard this recently, no opening Hello replaces it


class Link:
    """Frames over a transport: numbered, stamped, checked, authenticated with ``auth`` and counted (see
    the module docstring)."""

    def __init__(self, transport: Transport, max_age: float = float("inf"), auth: p.Auth | None = None):
        self.transport, self.max_age, self.auth = transport, max_age, auth
        self.decoder = p.Decoder(auth)
        self.sequence = 0
        self.last_received: int | None = None  # the newest sequence number taken from the peer
        self.counts = dict.fromkeys(("received", "sent", "out_of_order", "late", "lost", "replayed"), 0)
        self.nonce: bytes | None = None  # this side's nonce of the session
        self.peer_nonce: bytes | None = None  # the peer's (None: no session yet)
        self._seen: set[bytes] = set()  # the nonces of every opening Hello taken
        self._opener = False  # this side opens sessions (the host): it answers none
        self._heard = -float("inf")  # when the last frame was taken [monotonic s]

    def open_session(self) -> bytes:
        """A fresh nonce for this side's opening Hello (the host); the session begins with the answer."""
        self.nonce, self.peer_nonce, self._opener = os.urandom(16), None, True
        return self.nonce

    def _greeted(self, hello: p.Hello) -> bool:
        """Whether ``hello`` starts a session (the module docstring); the session key follows from it.  An
        opening Hello is refused by a side that opens sessions itself, when its nonce was seen before, and
        while the current session's peer is still heard (a recorded Hello must not cut a live session).  The
        current session's own opening Hello again passes, and leaves the session as it is."""
        if hello.peer_nonce == NO_NONCE:  # an opening Hello: this side answers it with a nonce of its own
            if hello.nonce == self.peer_nonce and not self._opener:
                return True  # the same Hello repeated (our answer may be lost): the session stays
            live = self.peer_nonce is not None and time.monotonic() - self._heard < SESSION_HOLD_S
            if self._opener or live or hello.nonce in self._seen:
                return False
            self._seen.add(hello.nonce)
            self.peer_nonce, self.nonce = hello.nonce, os.urandom(16)
            host, robot, we_host = hello.nonce, self.nonce, False
        else:  # an answer: only to this side's newest opening Hello, once
            if self.nonce is None or self.peer_nonce is not None or hello.peer_nonce != self.nonce:
                return False
            self.peer_nonce = hello.nonce
            host, robot, we_host = self.nonce, hello.nonce, True
        if self.auth is not None:
            self.auth.begin(host, robot, we_host)
        self.last_received = None  # the session's numbering starts with this Hello
        return True

    def send(self, message: p.Message, leg: int = p.BODY_LEG, flags: int = 0) -> None:
        """Encode ``message`` about ``leg`` with ``flags``, this link's next sequence number (u32, wrapping), the
        last one received and the monotonic clock [ns], tagged with ``auth``; send it and count it."""
        frame = p.encode(
            message,
            sequence=self.sequence,
            echo=self.last_received or 0,
            stamp_ns=time.monotonic_ns(),
            leg=leg,
            flags=flags,
            auth=self.auth,
        )
        self.sequence = (self.sequence + 1) & 0xFFFFFFFF
        self.transport.send(frame)
        self.counts["sent"] += 1

    def receive(self, deadline: float) -> list[p.Frame]:
        """The usable frames that arrived by ``deadline``, oldest first.  Datagrams that were all dropped do
        not end the wait: an empty list means that nothing usable came by the deadline (a corrupt, forged or
        replayed frame must not look like a silent peer)."""
        while True:
            got = self.transport.receive(deadline)
            out = self._usable(got)
            if out or not got or time.monotonic() >= deadline:
                return out

    def _usable(self, datagrams: list[bytes]) -> list[p.Frame]:
        out = []
        now_ns = time.monotonic_ns()
        for index, data in enumerate(datagrams):
            frame = self.decoder.decode(data)
            if frame is None:
                continue
            if isinstance(frame.message, p.Hello):
                hello = frame.message
                # this session's answer again, to our repeated Hello: a duplicate, not a replay
                answer_again = self._opener and self.peer_nonce is not None
                if answer_again and hello.nonce == self.peer_nonce and hello.peer_nonce == self.nonce:
                    self.counts["out_of_order"] += 1
                    continue
                if not self._greeted(hello):
                    self.counts["replayed"] += 1
                    continue
                if hello.peer_nonce == NO_NONCE and hasattr(self.transport, "adopt"):
                    self.transport.adopt(index)  # answer the one who opened the session
            seq = frame.header.sequence
            if self.last_received is not None:
                gap = (seq - self.last_received) & 0xFFFFFFFF
                if gap == 0 or older(seq, self.last_received):  # not newer than the newest: stale or reordered
                    self.counts["out_of_order"] += 1
                    continue
                self.counts["lost"] += gap - 1
            self.last_received = seq
            if (now_ns - frame.header.stamp_ns) * 1e-9 > self.max_age:
                self.counts["late"] += 1
                continue
            self.counts["received"] += 1
            self._heard = time.monotonic()
            out.append(frame)
        return out

    def why_silent(self, peer: str = "robot") -> str:
        """What the dropped frames say about a peer that never answered (or never spoke): a clause to append
        to the message, empty when they say nothing."""
        rejected = self.decoder.rejected

        def frames(n: int) -> str:
            return f"{n} frame{'' if n == 1 else 's'}"

        if rejected["unexpected_tag"]:
            return (
                f": {frames(rejected['unexpected_tag'])} from the {peer} carried an authentication tag; give "
                "this side the same --key"
            )
        if rejected["no_tag"] or rejected["bad_tag"]:
            return (
                f": {frames(rejected['no_tag'] + rejected['bad_tag'])} from the {peer} failed authentication; "
                "give both sides the same --key"
            )
        if peer == "host":
            return ""
        return " (is the fake hardware running, with the same scenario and the same --key?)"

    @property
    def counters(self) -> dict:
        """Every counter: the link's and the decoder's rejections by reason."""
        return {**self.counts, **self.decoder.rejected}

    def close(self) -> None:
        """Close the transport."""
        self.transport.close()
