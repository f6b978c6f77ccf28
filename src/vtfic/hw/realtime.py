"""Real time: the host's paced loop and the fake hardware on its own clock, with the leg-side watchdog.

Host side (`Pacer`, used by `HostPlant` with ``realtime=True``): each
control period starts at ``t0 + k·T`` on the monotonic clock.  The pacer sleeps until shortly before,
then spins for the last ``SPIN`` seconds, and records how late the period started.  It asks for
SCHED_FIFO (priority 50) and falls back to the normal scheduler, saying so, where that is refused.  The
``timing`` block reports the lateness percentiles (p50, p99, p99.9, max), the missed deadlines (a
period that started more than a period late, or whose measurement did not arrive in time) and the time
the controller and runner take between two periods.

Leg side (`FakeHardware.serve_realtime`): the plant advances
one period every T on its own clock and applies the newest command of each leg; a whole round of six
commands is answered at once with the newest state (so the two clocks need no common phase).  The
watchdog:

* a command older than its ``expiry`` makes the leg hold (zero velocity), re-applied every cycle as
  the fail-safe command until a fresh one arrives;
* ``SILENCE`` without any frame from the host makes the robot quick-stop;
* ``EStop`` latches a quick stop until ``Reset``.  A reset clears every stored command, so nothing
  queued before it is ever replayed.
"""

from __future__ import annotations

import gc
import os
import time

import numpy as np

from ..interfaces import Command, Measurement
from . import protocol as p

SPIN = 150e-6  # [s] spun at the end of each wait (sleep is too coarse below this)
SILENCE = 0.05  # [s] without a frame from the host: quick stop
FIFO_PRIORITY = 50
RUN_MARGIN = 2.0  # [s] the fake runs this long past the scenario's end unless the host says goodbye first


def fifo_wanted() -> bool:
    """SCHED_FIFO is asked for unless ``VTFIC_SCHED_FIFO=0`` (the benchmark's "without" case)."""
    return os.environ.get("VTFIC_SCHED_FIFO", "1") != "0"


class RealtimeThread:
    """The calling thread at SCHED_FIFO (where permitted) with Python's cyclic garbage collector paused (a
    collection is a pause of milliseconds); `close` restores both.  ``note`` says what was granted."""

    def __init__(self, fifo: bool = True):
        self.fifo, self.note, self._old_policy = False, "not asked", None
        self._gc_was_enabled = gc.isenabled()
        gc.collect()
        gc.freeze()  # what exists now is never scanned again
        gc.disable()
        if not fifo:
            self.note = "normal scheduler (SCHED_FIFO not asked)"
            return
        if not hasattr(os, "sched_setscheduler"):
            self.note = "SCHED_FIFO is not available on this system"
            return
        try:
            self._old_policy = (os.sched_getscheduler(0), os.sched_getparam(0))
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(FIFO_PRIORITY))
            self.fifo, self.note = True, f"SCHED_FIFO priority {FIFO_PRIORITY}"
        except (PermissionError, OSError) as exc:
            self.note = f"SCHED_FIFO refused ({exc.strerror or exc}); the normal scheduler paces the loop"

    def close(self) -> None:
        """Restore the scheduling policy from before SCHED_FIFO, unfreeze what the start froze, and re-enable
        the garbage collector if it was enabled before."""
        if self.fifo and self._old_policy is not None:
            policy, param = self._old_policy
            os.sched_setscheduler(0, policy, param)
            self.fifo = False
        gc.unfreeze()  # frozen at the start whatever the collector's state
        if self._gc_was_enabled and not gc.isenabled():
            gc.enable()


class Pacer:
    """Starts control periods on the monotonic clock and measures their lateness."""

    def __init__(self, period: float, fifo: bool | None = None):
        self.period = period
        self.t0: float | None = None
        self.k = 0
        self.lateness: list[float] = []
        self.controller: list[float] = []
        self.missed = 0
        self._returned: float | None = None
        self.rt = RealtimeThread(fifo_wanted() if fifo is None else fifo)
        self.fifo_note = self.rt.note

    def wait(self) -> float:
        """Block until the next period starts; returns its scheduled start."""
        now = time.monotonic()
        if self._returned is not None:
            self.controller.append(now - self._returned)
        if self.t0 is None:
            self.t0 = now
        start = self.t0 + self.k * self.period
        while True:
            left = start - time.monotonic()
            if left <= SPIN:
                break
            time.sleep(left - SPIN)
        while time.monotonic() < start:
            pass
        late = time.monotonic() - start
        self.lateness.append(late)
        if late > self.period:
            self.missed += 1
        self.k += 1
        return start

    def returned(self) -> None:
        """The period's exchange is over: the controller's time starts."""
        self._returned = time.monotonic()

    def close(self) -> None:
        """Give back the real-time settings (`RealtimeThread.close`)."""
        self.rt.close()

    def timing(self) -> dict:
        """The ``timing`` block of metrics.json: ``realtime: true``, the scheduler note, the number of periods, the
        lateness percentiles (p50, p99, p99.9, max) [µs], the missed deadlines and the controller's time between
        two periods (p50, p99, max) [µs]; a percentile of no samples is None."""

        def pct(values, q):
            return float(np.percentile(values, q)) * 1e6 if values else None

        return {
            "realtime": True,
            "scheduler": self.fifo_note,
            "periods": len(self.lateness),
            "lateness_us": {
                "p50": pct(self.lateness, 50),
                "p99": pct(self.lateness, 99),
                "p99.9": pct(self.lateness, 99.9),
                "max": pct(self.lateness, 100),
            },
            "missed_deadlines": self.missed,
            "controller_us": {
                "p50": pct(self.controller, 50),
                "p99": pct(self.controller, 99),
                "max": pct(self.controller, 100),
            },
        }


class _LegSide:
    """The fake's real-time state: the newest command per leg, the EStop latch, the round being heard."""

    def __init__(self, fake) -> None:
        self.fake, self.link = fake, fake.link
        self.newest: dict[int, tuple[p.LegCommand, float]] = {}  # leg → (command, arrival time)
        self.round: set[int] = set()  # legs heard since the last answer
        self.latest: Measurement | None = None  # the newest measurement: the answer to a whole round
        self.flags = p.FLAG_ENABLE
        self.estop = self.started = False
        self.last_heard = time.monotonic()
        self.begin, self.k = time.monotonic(), 0
        self.ended: str | None = None
        self.now = 0.0  # the plant's time [s]
        self.lost = False  # the newest period's state was lost (a link fault)

    def handle(self, frame: p.Frame) -> None:
        fake, msg = self.fake, frame.message
        self.last_heard = time.monotonic()
        if isinstance(msg, p.Hello):
            first = fake.greet(msg)
            if first is None:  # the same Hello again: answered again, the clock runs on
                return
            self.latest = first
            self.now = self.latest.time
            self.started, self.begin, self.k = True, time.monotonic(), 1
            self.newest.clear()
            self.round.clear()
        elif isinstance(msg, p.Heartbeat) and msg.state == p.GOODBYE:
            self.ended = "goodbye"
        elif isinstance(msg, p.EStop):
            self.estop = True
        elif isinstance(msg, p.Reset):
            self.estop = False
            self.newest.clear()  # nothing queued before the reset is replayed
        elif isinstance(msg, p.LegCommand) and 0 <= frame.header.leg < 6:
            fake.commanded = True
            if not self.estop:
                self.newest[frame.header.leg] = (msg, self.last_heard)
            self.round.add(frame.header.leg)
            if len(self.round) == 6 and self.latest is not None:  # a whole round: answer at once
                self.round.clear()
                if self.lost:  # the link fault lost this period's state: no answer
                    self.lost = False
                    return
                fake.answered += 1
                fake.send_states(self.latest, self.flags)


def serve_realtime(fake, silence: float = SILENCE, idle_timeout: float = 120.0) -> str:
    """Run ``fake``'s plant on its own clock with the watchdog (module docstring); returns why it ended.

    ``fake.actions`` records each period's decision: "command", "hold" (expired), "stop" (silent or
    EStop)."""
    period = fake.period
    leg = _LegSide(fake)
    fake.actions, fake.answered = [], 0
    rt = RealtimeThread(fifo_wanted())  # the leg side keeps its own clock: it gets the same priority
    fake.scheduler = rt.note
    try:
        return _serve(fake, leg, period, silence, idle_timeout)
    finally:
        rt.close()


def _serve(fake, leg: _LegSide, period: float, silence: float, idle_timeout: float) -> str:
    while True:
        target = leg.begin + leg.k * period
        while True:  # sleep in select() until shortly before the period's start, handling frames as they come
            deadline = target - SPIN if leg.started else time.monotonic() + idle_timeout
            for frame in fake.link.receive(deadline):
                leg.handle(frame)
            p.refuse_foreign(fake.link.decoder)
            if leg.ended:
                return leg.ended
            if leg.started:
                target = leg.begin + leg.k * period
            if time.monotonic() >= (target - SPIN if leg.started else deadline):
                break
        if not leg.started:
            if time.monotonic() - leg.last_heard > idle_timeout:
                return "no host" + fake.link.why_silent("host")
            continue
        while time.monotonic() < target:  # the last SPIN seconds: spin
            pass
        now = time.monotonic()
        silent = now - leg.last_heard > silence
        velocity, position, acceleration = np.zeros(6), np.zeros(6), np.zeros(6)
        held = False
        for j in range(6):
            entry = leg.newest.get(j)
            if entry is None or now - entry[1] > entry[0].expiry:
                held = True  # the fail-safe: hold this leg
                continue
            c = entry[0]
            velocity[j], position[j], acceleration[j] = c.velocity, c.position, c.acceleration
        stop = leg.estop or silent or any(e[0].mode == p.MODE_QUICK_STOP for e in leg.newest.values())
        fake.actions.append("stop" if stop else ("hold" if held else "command"))
        inj = fake.injector
        step = inj.period_for(leg.now) if inj is not None else period  # jitter: a period of whole plant steps
        state = fake.advance(Command(velocity, position, acceleration, stop=stop), step, leg.now)
        leg.now += step
        leg.lost = state is None  # a lost packet: the host gets nothing for this period
        if state is not None:
            leg.latest = state
        leg.flags = p.FLAG_ENABLE | (p.FLAG_FAILSAFE if held or silent else 0) | (p.FLAG_ESTOP if leg.estop else 0)
        fake.steps += 1
        leg.k += 1
        if fake.steps > fake.periods + int(round(RUN_MARGIN / period)):  # the host starts later than we do
            return "the run ended"
        if silent and now - leg.last_heard > idle_timeout:
            return "the host fell silent"
