"""A plant behind the wire protocol, in lockstep: the fake hardware and the host's plant.

`FakeHardware` serves a simulated robot (a scenario's plant) over a `Link`:
after the host's ``Hello`` it answers with its own ``Hello`` and, when protocol and configuration hash
agree, the first measurement (six ``LegState`` and a ``BodyState``), then advances one control period
for each full round of six ``LegCommand`` and answers with the next measurement.  A ``Heartbeat`` with
state 3 (goodbye) ends it, as does the end of the scenario's run or a silent host.

When the configurations differ, each side finds the differing sections from the Hellos' digests, sends
its values of them (``ConfigValues``), and both stop with one line naming each key that differs and
its two values (`Greeting`).

`HostPlant` is the host's side: the plant protocol (``reset``, ``step``, ``signals``…) over the same
link, so the one runner, the controller and the supervisor drive it as any plant.  A measurement that does
not arrive by the deadline is the previous one again, with its old time stamp: the supervisor sees a
stale sample, which leads to hold and then stop.

Values cross the wire as float32, so a lockstep run equals the in-process run to float32 rounding
(``tests/test_hw_lockstep.py``).  With ``realtime=True`` the host paces its periods on the clock and the
fake runs on its own (`vtfic.hw.realtime`, with the leg-side watchdog).
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Sequence
from types import SimpleNamespace
from typing import Any, cast

import numpy as np

from ..analysis.metrics import RunMetrics
from ..interfaces import LEGS, STOP, Command, Measurement
from ..io import json_hash
from ..mcap_log import ROW_LEG
from ..sim.api import measure_run
from ..sim.runner import simulate
from ..sim.scenario import Built, build, controller_for, resolve
from ..validation import ConfigError, flat
from . import protocol as p
from .plant import HardwarePlant, operator_stop
from .realtime import serve_realtime
from .transport import NO_NONCE, Link, older

ROLE_HOST, ROLE_LEG, ROLE_FAKE = 0, 1, 2
LINK_FAULTS = {"packet-loss", "packet-delay", "jitter"}
STATUS_ENABLED = 0x27  # CiA 402 "operation enabled"


MISMATCH_WAIT_S = 2.0  # [s] after a configuration mismatch: how long a side waits for the peer's values
HELLO_REPEAT_S = 0.25  # [s] the host repeats its Hello this often until it is answered


def config_data(scenario) -> dict:
    """What both sides must agree on: the scenario's resolved dictionary without the host's controller (its
    name and options; the period stays, both sides run on it).  The robot side does not know which
    controller drives it, so the host may try any controller against the same fake."""
    data = scenario.model_dump(mode="json")
    data["control"] = {"period_ms": data["control"]["period_ms"]}
    return data


def config_hash(scenario) -> bytes:
    """SHA-256 of `config_data`'s canonical JSON."""
    return _digest(config_data(scenario))


def _digest(data) -> bytes:
    return bytes.fromhex(json_hash(data))


class Greeting:
    """One side's part of the handshake: its Hello (configuration hash, a digest per top-level section) and,
    after a mismatch, the line that names what differs."""

    def __init__(self, scenario, role: int, link: Link):
        self.data, self.role, self.link = config_data(scenario), role, link
        self.hash = _digest(self.data)
        self.sections = sorted(self.data)
        if len(self.sections) > p.MAX_SECTIONS:
            raise p.ProtocolError(
                f"the configuration has {len(self.sections)} sections, Hello carries at most {p.MAX_SECTIONS}"
            )
        self.digests = [int.from_bytes(_digest(self.data[name])[:4], "little") for name in self.sections]

    def opening(self) -> p.Hello:
        """The host's first Hello, with a fresh session nonce."""
        self.link.open_session()
        return self.hello()

    def hello(self) -> p.Hello:
        """This side's Hello: the versions it speaks, its role, the configuration hash and the section digests
        (zeros past the last), the link's nonce and, on the robot side of a session, the host's nonce as
        ``peer_nonce`` (zeros from the host)."""
        link = self.link
        digests = tuple(self.digests) + (0,) * (p.MAX_SECTIONS - len(self.digests))
        # link.nonce: drawn by open_session (opening) or on the peer's opening Hello (greet) before any Hello
        return p.Hello(
            p.VERSION,
            p.OLDEST,
            self.role,
            len(self.sections),
            self.hash,
            cast(bytes, link.nonce),
            link.peer_nonce if link.peer_nonce is not None and self.role != ROLE_HOST else NO_NONCE,
            digests,
        )

    def differing(self, hello: p.Hello) -> list[str]:
        """The sections whose digests differ (all of them when the peer has other sections)."""
        if hello.sections != len(self.sections):
            return list(self.sections)
        return [name for name, ours, theirs in zip(self.sections, self.digests, hello.digests) if ours != theirs]

    def values(self, sections: list[str]) -> list[p.ConfigValues]:
        """Our values of ``sections`` as ConfigValues frames (a value too long for one frame goes as its digest)."""
        pairs = flat({name: self.data[name] for name in sections})
        chunks: list[dict[str, Any]]
        current: dict[str, Any]
        chunks, current = [], {}
        for key, value in sorted(pairs.items()):
            if len(json.dumps({key: value})) > p.MAX_TEXT // 2:
                value = {"sha256": hashlib.sha256(json.dumps(value, sort_keys=True).encode()).hexdigest()[:16]}
            if current and len(json.dumps({"values": {**current, key: value}, "final": False})) > p.MAX_TEXT:
                chunks.append(current)
                current = {}
            current[key] = value
        chunks.append(current)
        return [p.ConfigValues(json.dumps({"values": c, "final": k == len(chunks) - 1})) for k, c in enumerate(chunks)]

    def refuse(self, hello: p.Hello, peer: str, pending: Sequence[p.Frame] = ()) -> p.ProtocolError:
        """After a Hello with another configuration hash: send our values of the differing sections, take the
        peer's (from ``pending``, the frames that came after its Hello, then up to `MISMATCH_WAIT_S`),
        and return the error that names each key that differs."""
        sections = self.differing(hello)
        for message in self.values(sections):
            self.link.send(message)
        theirs: dict = {}
        end, final = time.monotonic() + MISMATCH_WAIT_S, False
        batch = list(pending)
        while not final and (batch or time.monotonic() < end):
            for frame in batch or self.link.receive(end):
                if isinstance(frame.message, p.ConfigValues):
                    try:
                        chunk = json.loads(frame.message.text)
                        values = chunk["values"]
                        final = final or chunk["final"] is True
                    except (ValueError, KeyError, TypeError):
                        continue  # not ours to trust: the keys below say what could be compared
                    if isinstance(values, dict):
                        theirs.update((k, v) for k, v in values.items() if isinstance(k, str))
            batch = []
        advice = "give both sides the same scenario and --set keys; the controller and its options may differ"
        if not theirs:
            return p.ProtocolError(
                f"Hello: the configuration differs from the {peer}'s in {', '.join(sections)} "
                f"(it sent no values); {advice}"
            )
        ours = flat({name: self.data[name] for name in sections})
        lines = [
            f"{key} = {json.dumps(ours.get(key))} here, {json.dumps(theirs.get(key))} at the {peer}"
            for key in sorted(set(ours) | set(theirs))
            if ours.get(key, ()) != theirs.get(key, ())
        ]
        shown = "; ".join(lines[:8]) + (f"; and {len(lines) - 8} more" if len(lines) > 8 else "")
        return p.ProtocolError(
            f"Hello: the configuration differs from the {peer}'s: {shown or ', '.join(sections)}; {advice}"
        )


def _states(m: Measurement) -> list[tuple[p.Message, int]]:
    """A measurement as six LegState and one BodyState (the reduced plants have no cylinders: zeros)."""
    out: list[tuple[p.Message, int]] = []
    for j in range(6):
        force = float(m.force[j])
        out.append(
            (
                p.LegState(
                    force,
                    float(m.foot_height[j]),
                    float(m.foot_velocity[j]),
                    (0.0,) * 6,
                    (0.0,) * 6,
                    (STATUS_ENABLED,) * 6,
                    0,
                    int(force > 0.0),
                ),
                j,
            )
        )
    f = m.specific_force
    measured = f is not None and bool(np.all(np.isfinite(f)))
    # a six-leg plant (the fake serves no other) reports its attitude and height; f is not None when measured
    out.append(
        (
            p.BodyState(
                float(cast(float, m.roll)),
                float(cast(float, m.pitch)),
                float(m.roll_rate or 0.0),
                float(m.pitch_rate or 0.0),
                float(cast(float, m.body_height)),
                float(m.speed),
                tuple(float(v) for v in np.reshape(cast(np.ndarray, f), 3)) if measured else (0.0, 0.0, 0.0),
                int(measured),
            ),
            p.BODY_LEG,
        )
    )
    return out


class FakeHardware:
    """A scenario's six-leg plant served over a link, one period per round of commands."""

    answered: int  # the command rounds answered in real time: set by serve_realtime (vtfic.hw.realtime)

    def __init__(self, scenario, link: Link, plant_kind: str | None = None, log=None):
        built = build(scenario, plant_kind)
        if len(built.plant.leg_names) != 6:
            raise p.ProtocolError(f"the fake hardware serves a six-leg plant, not {built.scenario.plant.kind!r}")
        self.plant, self.resolved, self.link = built.plant, built.resolved, link
        self.injector = built.faults  # the scenario's faults: the fake injects them, never the host
        self.greeting = Greeting(scenario, ROLE_FAKE, link)
        self._greeted_nonce: bytes | None = None
        self._first_sent: Measurement | None = None
        self.commanded = False  # a command has come since the last greeting
        self.period = self.resolved.params.period
        self.periods = int(round(self.resolved.duration / self.period))
        self.steps = 0
        self.plant.reset()  # load the compiled kernels now: a first call later would stall the clock
        self.plant.step(Command(np.zeros(6), np.zeros(6), np.zeros(6)), self.period)
        self.log = None if log is None else _FakeRows(self, log)

    def advance(self, command: Command, period: float, now: float) -> Measurement | None:
        """One period of the plant with the scenario's faults: actuator faults inside the plant, sensor and
        link faults on what is sent.  None when the link fault loses this period's state."""
        inj = self.injector
        if inj is not None:
            inj.apply_plant(now, self.plant)
        m = self.plant.step(command, period)
        if self.log is not None:
            self.log.record(m, command)
        if inj is None:
            return m
        before = inj._last_seen
        seen = inj.measure(m)
        return None if before is not None and seen is before else seen

    def greet(self, hello: p.Hello) -> Measurement | None:
        """Answer a host's Hello with ours; unless protocol and configuration match, stop with the reason
        (`ProtocolError`).  Then a reset plant, its first state sent (through the
        sensor faults); returns the plant's own first measurement.

        The same Hello again (the host repeats it until answered: a lossy link may have lost our answer) is
        answered again, with the same first state, while no command has come; it returns None."""
        if hello.nonce == self._greeted_nonce:
            if not self.commanded:
                self.link.send(self.greeting.hello())
                # a nonce greeted before: _first_sent was set with it (below)
                self.send_states(cast(Measurement, self._first_sent))
            return None
        self.link.send(self.greeting.hello())
        p.negotiate(hello)
        if hello.config_hash != self.greeting.hash:
            raise self.greeting.refuse(hello, "host")
        first = self.plant.reset()
        self._first_sent = self.injector.measure(first) if self.injector else first
        self.send_states(self._first_sent)
        self._greeted_nonce, self.commanded, self.steps = hello.nonce, False, 0
        return first

    def send_states(self, m: Measurement, flags: int = p.FLAG_ENABLE) -> None:
        """Send a measurement as six ``LegState`` frames (legs 0–5) and one ``BodyState``, each with ``flags``."""
        for message, leg in _states(m):
            self.link.send(message, leg=leg, flags=flags)

    def serve_realtime(self, **kw) -> str:
        """The plant on its own clock with the leg-side watchdog (`vtfic.hw.realtime.serve_realtime`)."""
        return serve_realtime(self, **kw)

    def serve(self, silence: float = 10.0, first_contact: float = 120.0) -> str:
        """Serve until goodbye, the end of the run, or ``silence`` [s] without a frame (``first_contact`` [s]
        before the first Hello: a host may be compiling its kernels); returns why."""
        link_faults = sorted({f.kind for f in (self.injector.faults if self.injector else [])} & LINK_FAULTS)
        if link_faults:
            raise ConfigError(
                f"faults: {', '.join(link_faults)} act on timing and packets; in lockstep every "
                "period waits for its answer, so they need fake-hw --realtime"
            )
        pending: dict[int, p.LegCommand] = {}
        started = estop = False  # an EStop latches a quick stop until a Reset, as on the real-time side
        now = 0.0
        while True:
            frames = self.link.receive(time.monotonic() + (silence if started else first_contact))
            p.refuse_foreign(self.link.decoder)
            if not frames:
                return "the host fell silent" + ("" if started else self.link.why_silent("host"))
            for frame in frames:
                msg = frame.message
                if isinstance(msg, p.Hello):
                    first = self.greet(msg)
                    if first is not None:  # a new session: nothing of an earlier one's round counts
                        now, started = first.time, True
                        pending.clear()
                elif isinstance(msg, p.Heartbeat) and msg.state == p.GOODBYE:
                    return "goodbye"
                elif isinstance(msg, p.EStop):
                    estop = True
                elif isinstance(msg, p.Reset):
                    estop = False
                    pending.clear()  # nothing heard before the reset is applied after it
                elif isinstance(msg, p.LegCommand) and started and 0 <= frame.header.leg < 6:
                    self.commanded = True
                    pending[frame.header.leg] = msg
                    if len(pending) == 6:
                        cmds = [pending[j] for j in range(6)]
                        command = Command(
                            velocity=np.array([c.velocity for c in cmds]),
                            position=np.array([c.position for c in cmds]),
                            acceleration=np.array([c.acceleration for c in cmds]),
                            stop=estop or any(c.mode == p.MODE_QUICK_STOP for c in cmds),
                        )
                        pending.clear()
                        m = self.advance(command, self.period, now)
                        now += self.period
                        # link faults are refused above, so no state is lost: advance returns one
                        self.send_states(cast(Measurement, m), p.FLAG_ENABLE | (p.FLAG_ESTOP if estop else 0))
                        self.steps += 1
                        if self.steps > self.periods + 1:
                            return "the run ended"


class _FakeRows:
    """The fake's side of a run as rows for a live log (``vtfic fake-hw --mcap``): its plant's forces, feet
    and attitude, and the commands it applied; the controller's own signals are the host's (NaN here)."""

    def __init__(self, fake: FakeHardware, log):
        n = fake.periods + int(2.0 / fake.period) + 2  # the run, and the margin a real-time fake may serve
        self.log, self.fake, self.n, self.k = log, fake, n, 0
        self.time = log.allocate("time", (n,))
        self.rows = {f: log.allocate(f, (n, 6)) for f in ROW_LEG}
        for values in self.rows.values():
            values[:] = np.nan
        self.body = {b: log.allocate(b, (n,)) for b in ("roll", "pitch", "body_height")}
        log.start(self.time, self.rows, self.body, LEGS)

    def record(self, m: Measurement, command: Command) -> None:
        k = self.k
        if k >= self.n:
            return
        sig = self.fake.plant.signals()
        self.time[k] = m.time
        self.rows["F_e"][k] = m.force
        self.rows["cmd_velocity"][k] = command.velocity
        self.rows["cmd_position"][k] = command.position
        self.rows["mode"][k] = float(command.stop)
        self.rows["foot_x"][k] = sig["foot_x"]
        self.rows["foot_height"][k] = sig["foot_height"]
        for b in self.body:
            self.body[b][k] = sig[b]
        self.log.period(k)
        self.k += 1

    def finish(self) -> object | None:
        done = SimpleNamespace(time=self.time[: self.k], counters={"periods": self.k})
        return self.log.finish(done, RunMetrics(link=self.fake.link.counters))


class HostPlant(HardwarePlant):
    """The host's side of the protocol as a plant (see the module docstring)."""

    def __init__(self, link: Link, resolved, deadline: float = 5.0, realtime: bool = False):
        super().__init__(resolved, realtime)
        self.link = link
        self.deadline = deadline  # [s] a measurement may take before it counts as missed
        self.greeting = Greeting(resolved.scenario, ROLE_HOST, link)
        self.missed = 0
        self.stale_answers = 0

    def _collect(self, end: float | None = None, since: int | None = None) -> Measurement | None:
        """The next whole measurement (six LegState, then the BodyState) by ``end``, or None.  ``since``: the
        sequence number of this period's first command; a state that echoes an older one answers an
        earlier period (a repeated answer to a repeated Hello, a late one) and is dropped
        (``stale_answers``), so the host never runs a period behind."""
        legs: dict[int, p.LegState] = {}
        end = time.monotonic() + self.deadline if end is None else end
        complete: tuple[dict, p.BodyState] | None = None
        polled = False
        while complete is None and (not polled or time.monotonic() < end):
            polled = True  # a deadline already passed still takes what has arrived
            frames = self.link.receive(end)
            for k, frame in enumerate(frames):
                msg = frame.message
                if isinstance(msg, (p.LegState, p.BodyState)) and since is not None and older(frame.header.echo, since):
                    self.stale_answers += 1
                    continue
                if isinstance(msg, p.LegState) and 0 <= frame.header.leg < 6:
                    legs[frame.header.leg] = msg
                elif isinstance(msg, p.BodyState):  # the last frame of a cycle: the set is whole or dropped
                    if len(legs) == 6:
                        complete = (legs, msg)  # a newer whole set in the same batch replaces it
                    legs = {}
                elif isinstance(msg, p.Hello):  # the answer to ours (the link drops any other)
                    p.negotiate(msg)
                    if msg.config_hash != self.greeting.hash:
                        raise self.greeting.refuse(msg, "robot", frames[k + 1 :])
                    if self.resolved.scenario.faults and msg.role != ROLE_FAKE:
                        raise p.ProtocolError(
                            "the scenario injects faults (faults:), and only the fake hardware "
                            f"injects them; the peer is role {msg.role}, not the fake"
                        )
        if complete is None:
            return None
        legs, body = complete
        ls = [legs[j] for j in range(6)]
        return Measurement(
            force=np.array([s.force for s in ls]),
            foot_height=np.array([s.foot_position for s in ls]),
            foot_velocity=np.array([s.foot_velocity for s in ls]),
            speed=body.speed,
            time=self.t,
            body_height=body.height,
            pitch=body.pitch,
            roll=body.roll,
            pitch_rate=body.pitch_rate,
            roll_rate=body.roll_rate,
            specific_force=np.array(body.specific_force) if body.accelerometer else None,
        )

    def reset(self) -> Measurement:
        """The handshake and the first measurement.  The Hello is sent again every `HELLO_REPEAT_S`
        until the answer comes or the deadline passes (on a lossy link one Hello may be lost)."""
        self._start_odometry()
        hello = self.greeting.opening()
        end = time.monotonic() + self.deadline
        while True:
            self.link.send(hello)
            m = self._collect(min(end, time.monotonic() + HELLO_REPEAT_S))
            if m is not None or time.monotonic() >= end:
                break
        if m is None:
            p.refuse_foreign(self.link.decoder)
            raise p.ProtocolError(f"no answer to Hello within {self.deadline} s{self.link.why_silent()}")
        self._meas = m
        return m

    def step(self, command: Command, period: float) -> Measurement:
        """One control period of ``period`` [s]: six ``LegCommand`` frames (velocity [m/s], position [m],
        acceleration [m/s²], the impedance's velocity limit [m/s], expiry 10 periods [s]; quick stop on the
        controller's or the operator's stop), then the next whole measurement by
        `answer_due` (else ``deadline`` [s]).  A missed one is the previous
        measurement again, with its old time stamp (``missed_measurements``)."""
        v = np.asarray(command.velocity, float).reshape(6)
        x = np.asarray(command.position, float).reshape(6)
        a = np.asarray(command.acceleration, float).reshape(6)
        stop = self.stop_commanded(command.stop)
        mode = p.MODE_QUICK_STOP if stop else p.MODE_VELOCITY
        limit = float(self.resolved.params.impedance.velocity_limit)
        end = self.answer_due(period)
        since = self.link.sequence
        for j in range(6):
            self.link.send(
                p.LegCommand(mode, float(v[j]), float(x[j]), float(a[j]), limit, 10 * period),
                leg=j,
                flags=p.FLAG_ENABLE,
            )
        self.steps += 1
        self.t = self.steps * period
        m = self._collect(end, since)
        self.hold_stop(stop, m is not None)
        if m is None:  # missed: the last measurement again, with its old time stamp (a stale sample)
            self.missed += 1
            if self.pacer is not None:
                self.pacer.missed += 1
                self.pacer.returned()
            return cast(Measurement, self._meas)  # set by reset(), which comes first (the plant protocol)
        self._advance_odometry(m, period)
        self._meas = m
        if self.pacer is not None:
            self.pacer.returned()
        return m

    def extra_metrics(self) -> dict:
        """The ``link`` block (`Link.counters`, the missed measurements and the stale answers) and the
        ``timing`` block (`Pacer.timing`, or only ``realtime: false`` when not in real time)."""
        timing = self.pacer.timing() if self.pacer is not None else {"realtime": False}
        return {
            "link": {**self.link.counters, "missed_measurements": self.missed, "stale_answers": self.stale_answers},
            "timing": timing,
        }

    def close(self) -> None:
        """Say goodbye (``Heartbeat`` state `GOODBYE`; with a key only within a session)
        and close the pacer (scheduler and garbage collector restored); the link itself is not closed."""
        if self.link.auth is None or self.link.auth.in_session:  # nothing is sent outside a session
            self.link.send(p.Heartbeat(p.GOODBYE))
        if self.pacer is not None:
            self.pacer.close()


def _warm_up(controller) -> None:
    """Load the controller's compiled kernels (a first call takes a few 100 ms), then reset it."""
    m = Measurement(
        force=np.full(6, 600.0),
        foot_height=np.full(6, -1.0),
        foot_velocity=np.zeros(6),
        speed=1.0,
        time=0.0,
        body_height=0.0,
        pitch=0.0,
        roll=0.0,
        pitch_rate=0.0,
        roll_rate=0.0,
    )
    controller.reset(m)
    controller.step(m)


def run_on_host(scenario, link: Link, deadline: float = 5.0, realtime: bool = False):
    """The scenario's controller against the plant on the far side of ``link`` (`run_against`)."""
    return run_against(scenario, lambda r: HostPlant(link, r, deadline, realtime))


def run_against(scenario, make_plant, observer=None, linger: float | None = None):
    """The scenario's controller against ``make_plant(resolved)``, a plant on real or fake hardware
    (`HostPlant` over a link, `CanopenPlant` on a CAN bus);
    returns the `Run`.

    Its metrics gain the plant's own blocks (``link`` or ``can``; ``timing``, real-time figures of
    `Pacer`) and ``stopped_at_s``: when the first leg reached STOP [s, the host's
    clock k·T], or None.  ``observer``: `vtfic.sim.runner.simulate`'s (a live log).  ``linger``: how long a
    lost link's stop is held before the run ends [s] (default `vtfic.hw.plant.STOP_LINGER_S`)."""
    r, controller = controller_for(resolve(scenario))  # the facts of the scenario's six-leg plant
    _warm_up(controller)  # before the first exchange: the leg side's clock starts with it
    plant = make_plant(r)
    if linger is not None:
        plant.linger = linger
    try:
        with operator_stop(plant):
            result = simulate(plant, controller, r.duration, r.target, observer=observer)  # closes the plant
    except BaseException:
        plant.close()  # the far side learns that the host is gone; buses and clocks are released
        raise
    run = measure_run(Built(plant, controller, r), result)
    stopped = np.nonzero((result.signals["mode"] == STOP).any(axis=1))[0]
    # on the host's clock (k·T): a stale sample keeps the time stamp of the last fresh one
    run.metrics.stopped_at_s = float(stopped[0] * r.params.period) if stopped.size else None
    return run
