"""The soak: the host against ``vtfic fake-hw --realtime`` in real time for many minutes, over a link that
loses, reorders, duplicates and stalls frames (``vtfic bench --soak MINUTES``).

The run is cut into segments of `SEGMENT_S` (one fake process and one host run each, back to back in
this process), so that the host's memory can be compared between the start of the second segment (every
cache warm, every per-run array allocated and touched once) and the end of the last: a leak grows it, the
run's own arrays do not.  Each segment draws its faults (`FaultyTransport`, on the host's socket, both
directions):

- a loss rate of 1–5 % per frame;
- reordering: 1 % of frames held back and delivered after the next one;
- duplicates: 1 % of frames delivered twice;
- stalls: every 1–3 s, nothing passes for 20 ms (the frames wait, then pass together).

It reports, over all segments: unsafe commands (a non-finite command, or one beyond the velocity limit or
the stroke: must be 0), the largest jump of the commanded velocity between two periods, missed deadlines,
the host's resident memory, the link's counters, the supervisor's mode changes, and whether the live
MCAP log of each segment holds every period.
"""

from __future__ import annotations

import importlib.util
import random
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import cast

import numpy as np

from ..mcap_log import LiveLog
from ..sim.scenario import load_scenario, resolve
from .connect import spawn_fake
from .lockstep import HostPlant, run_against
from .transport import Link, UdpTransport

SEGMENT_S = 60.0  # [s] of real time per segment
STALL_S = 0.020  # [s]


class FaultyTransport:
    """A transport with a bad network in front of it (module docstring); ``counts`` says what it did."""

    def __init__(
        self,
        inner,
        rng: random.Random,
        loss: float,
        reorder: float = 0.01,
        duplicate: float = 0.01,
        stall_every: tuple[float, float] = (1.0, 3.0),
    ):
        self.inner, self.rng = inner, rng
        self.loss, self.reorder, self.duplicate, self.stall_every = loss, reorder, duplicate, stall_every
        self.counts = {"dropped": 0, "reordered": 0, "duplicated": 0, "stalls": 0}
        self._held: dict[str, bytes | None] = {"out": None, "in": None}
        self._queued: list[bytes] = []
        self._stall_end = 0.0
        self._next_stall = time.monotonic() + rng.uniform(*stall_every)

    def _stalled(self) -> bool:
        now = time.monotonic()
        if now >= self._next_stall:
            self._stall_end, self._next_stall = now + STALL_S, now + STALL_S + self.rng.uniform(*self.stall_every)
            self.counts["stalls"] += 1
        return now < self._stall_end

    def _mangle(self, frames: list[bytes], way: str) -> list[bytes]:
        out = []
        for frame in frames:
            r = self.rng.random()
            if r < self.loss:
                self.counts["dropped"] += 1
                continue
            if r < self.loss + self.duplicate:
                self.counts["duplicated"] += 1
                out += [frame, frame]
            elif r < self.loss + self.duplicate + self.reorder and self._held[way] is None:
                self.counts["reordered"] += 1
                self._held[way] = frame
                continue
            else:
                out.append(frame)
            if self._held[way] is not None:  # the held frame goes after the one that overtook it
                out.append(cast(bytes, self._held[way]))  # not None: checked just above
                self._held[way] = None
        return out

    def send(self, frame: bytes) -> None:
        """During a stall, queue ``frame``; otherwise send the queued frames and ``frame``, through the loss,
        duplication and reordering of the way out."""
        if self._stalled():
            self._queued.append(frame)
            return
        for f in self._mangle(self._queued + [frame], "out"):
            self.inner.send(f)
        self._queued = []

    def receive(self, deadline: float) -> list[bytes]:
        """During a stall, sleep until its end or ``deadline`` (``time.monotonic()`` [s]) and return nothing (the
        frames wait in the socket); otherwise the inner transport's frames through the faults of the way in."""
        if self._stalled():  # nothing passes: what arrives waits in the socket until the stall ends
            time.sleep(max(0.0, min(deadline, self._stall_end) - time.monotonic()))
            return []
        return self._mangle(self.inner.receive(deadline), "in")

    def close(self) -> None:
        """Close the inner transport."""
        self.inner.close()


def resident_mib() -> float:
    """This process's resident memory [MiB] (Linux: /proc/self/status VmRSS)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _mcap_periods(path: Path) -> int | None:
    """How many ``/body`` messages (one per period) the MCAP file holds; None when it has no summary or no
    statistics to count them from (a log cut short: the soak reports it as incomplete)."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    if summary is None or summary.statistics is None:
        return None
    channels = {cid: ch.topic for cid, ch in summary.channels.items()}
    return sum(n for cid, n in summary.statistics.channel_message_counts.items() if channels.get(cid) == "/body")


def soak(minutes: float, seed: int = 0, segment_s: float = SEGMENT_S, echo: Callable[[str], None] = print) -> dict:
    """The soak of the module docstring, ``minutes`` of real time in all; returns its figures."""
    rng = random.Random(seed)
    segments = max(1, int(round(minutes * 60.0 / segment_s)))
    sets = ["--set", "run.x_end=null", "--set", f"run.duration={segment_s:g}"]
    sc = load_scenario("flat", [s for s in sets if s != "--set"]).with_plant("hexapod")
    mcap = importlib.util.find_spec("foxglove") is not None and importlib.util.find_spec("mcap") is not None
    out: dict = {
        "minutes": minutes,
        "segments": segments,
        "segment_s": segment_s,
        "seed": seed,
        "unsafe_commands": 0,
        "largest_velocity_jump_m_s": 0.0,
        "missed_deadlines": 0,
        "periods": 0,
        "missed_measurements": 0,
        "faults": {},
        "link": {},
        "mode_changes": 0,
        "stopped_segments": 0,
        "mcap_complete": [] if mcap else None,
        "memory_mib": {},
    }
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(segments):
            if k == 1:
                out["memory_mib"]["start"] = resident_mib()
            fake, port = spawn_fake(["flat", *sets], "realtime", Path(tmp))
            faulty = FaultyTransport(UdpTransport(peer=("127.0.0.1", port)), rng, loss=rng.uniform(0.01, 0.05))
            live = None
            if mcap:
                live = LiveLog(resolve(sc), Path(tmp) / f"segment-{k}.mcap")
            try:
                link = Link(faulty)
                run = run_against(sc, lambda r, link=link: HostPlant(link, r, realtime=True), observer=live)
            finally:
                faulty.close()
                fake.wait(30)
            if live is not None:
                path = live.finish(run.result, run.metrics)
                # a LiveLog with a file: finish returns the file's path
                out["mcap_complete"].append(_mcap_periods(Path(cast(Path, path))) == len(run.result.time))
            v = run.result.signals["cmd_velocity"]
            m = run.metrics
            timing, link_counts = m.timing or {}, m.link or {}
            out["unsafe_commands"] += m.commands_beyond_limits + m.non_finite_commands
            out["largest_velocity_jump_m_s"] = max(
                out["largest_velocity_jump_m_s"], float(np.max(np.abs(np.diff(v, axis=0)), initial=0.0))
            )
            out["missed_deadlines"] += timing["missed_deadlines"]
            out["periods"] += len(run.result.time)
            out["missed_measurements"] += link_counts["missed_measurements"]
            out["mode_changes"] += len(m.mode_changes)
            out["stopped_segments"] += int(m.stopped_at_s is not None)
            for name, n in faulty.counts.items():
                out["faults"][name] = out["faults"].get(name, 0) + n
            for name, n in link_counts.items():
                out["link"][name] = out["link"].get(name, 0) + n
            echo(
                f"soak segment {k + 1}/{segments}: {len(run.result.time)} periods, loss {faulty.loss:.1%}, "
                f"{timing['missed_deadlines']} missed deadlines, "
                f"{len(m.mode_changes)} mode changes, memory {resident_mib():.0f} MiB"
            )
    out["memory_mib"]["end"] = resident_mib()
    if "start" in out["memory_mib"]:
        out["memory_mib"]["growth"] = out["memory_mib"]["end"] / out["memory_mib"]["start"] - 1.0
    return out
