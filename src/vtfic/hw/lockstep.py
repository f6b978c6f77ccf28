"""A plant behind the wire protocol, in lockstep: the fake hardware and the host's plant.

:class:`FakeHardware` serves a simulated robot (a scenario's plant) over a :class:`~vtfic.hw.transport.Link`:
after the host's ``Hello`` (same protocol, same configuration hash) it answers with its own ``Hello`` and
the first measurement (six ``LegState`` and a ``BodyState``), then advances one control period for each
full round of six ``LegCommand`` and answers with the next measurement.  A ``Heartbeat`` with state 3
(goodbye) ends it, as does the end of the scenario's run or a silent host.

:class:`HostPlant` is the host's side: the plant protocol (``reset``, ``step``, ``signals``…) over the same
link, so the one runner, the controller and the supervisor drive it as any plant.  A measurement that does
not arrive by the deadline is the previous one again, with its old time stamp: the supervisor sees a
stale sample, which leads to hold and then stop.

Values cross the wire as float32, so a lockstep run equals the in-process run to float32 rounding
(``tests/test_hw_lockstep.py``).  With ``realtime=True`` the host paces its periods on the clock and the
fake runs on its own (:mod:`vtfic.hw.realtime`, with the leg-side watchdog).
"""

from __future__ import annotations

import time
from typing import Optional

import numpy as np

from ..interfaces import LEGS, Command, Measurement
from ..io import json_hash
from . import protocol as p
from .plant import HardwarePlant
from .transport import Link

ROLE_HOST, ROLE_LEG, ROLE_FAKE = 0, 1, 2
LINK_FAULTS = {"packet-loss", "packet-delay", "jitter"}
ANSWER_WITHIN = 0.8    # real time: the leg side's answer is due within this fraction of the period
STATUS_ENABLED = 0x27  # CiA 402 "operation enabled"
SILENT_WAIT_S = 0.005  # [s] lockstep: the wait for a measurement once the peer has missed a whole deadline


def config_hash(scenario) -> bytes:
    """SHA-256 of what both sides must agree on: the scenario's resolved dictionary without the host's
    controller (its name and options; the period stays, both sides run on it).  The robot side does not
    know which controller drives it, so the host may try any controller against the same fake."""
    data = scenario.model_dump(mode="json")
    data["control"] = {"period_ms": data["control"]["period_ms"]}
    return bytes.fromhex(json_hash(data))


def _states(m: Measurement) -> list[tuple[p.Message, int]]:
    """A measurement as six LegState and one BodyState (the reduced plants have no cylinders: zeros)."""
    out = []
    for j in range(6):
        force = float(m.force[j])
        out.append((p.LegState(force, float(m.foot_height[j]), float(m.foot_velocity[j]), (0.0,) * 6, (0.0,) * 6,
                               (STATUS_ENABLED,) * 6, 0, int(force > 0.0)), j))
    out.append((p.BodyState(float(m.roll), float(m.pitch), float(m.roll_rate or 0.0), float(m.pitch_rate or 0.0),
                            float(m.body_height), 0.0, float(m.speed)), p.BODY_LEG))
    return out


class FakeHardware:
    """A scenario's six-leg plant served over a link, one period per round of commands."""

    def __init__(self, scenario, link: Link, plant_kind: Optional[str] = None, log=None):
        from ..sim.scenario import build
        built = build(scenario, plant_kind)
        if len(built.plant.leg_names) != 6:
            raise p.ProtocolError(f"the fake hardware serves a six-leg plant, not {built.scenario.plant.kind!r}")
        self.plant, self.resolved, self.link = built.plant, built.resolved, link
        self.injector = built.faults   # the scenario's faults: the fake injects them, never the host
        self.hash = config_hash(scenario)
        self.period = self.resolved.params.period
        self.periods = int(round(self.resolved.duration / self.period))
        self.steps = 0
        self.plant.reset()   # load the compiled kernels now: a first call later would stall the clock
        self.plant.step(Command(np.zeros(6), np.zeros(6), np.zeros(6)), self.period)
        self.log = None if log is None else _FakeRows(self, log)

    def advance(self, command: Command, period: float, now: float) -> Optional[Measurement]:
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

    def greet(self, hello: p.Hello) -> Measurement:
        """Answer a host's Hello (refused unless protocol and configuration match): our Hello, a reset plant,
        its first state sent (through the sensor faults); returns the plant's own first measurement."""
        p.check_hello(hello, self.hash)
        self.link.send(p.Hello(p.VERSION, ROLE_FAKE, self.hash))
        first = self.plant.reset()
        self.send_states(self.injector.measure(first) if self.injector else first)
        self.steps = 0
        return first

    def send_states(self, m: Measurement, flags: int = p.FLAG_ENABLE) -> None:
        for message, leg in _states(m):
            self.link.send(message, leg=leg, flags=flags)

    def serve_realtime(self, **kw) -> str:
        """The plant on its own clock with the leg-side watchdog (:func:`vtfic.hw.realtime.serve_realtime`)."""
        from .realtime import serve_realtime
        return serve_realtime(self, **kw)

    def serve(self, silence: float = 10.0, first_contact: float = 120.0) -> str:
        """Serve until goodbye, the end of the run, or ``silence`` [s] without a frame (``first_contact`` [s]
        before the first Hello: a host may be compiling its kernels); returns why."""
        link_faults = sorted({f.kind for f in (self.injector.faults if self.injector else [])} & LINK_FAULTS)
        if link_faults:
            from ..validation import ConfigError
            raise ConfigError(f"faults: {', '.join(link_faults)} act on timing and packets; in lockstep every "
                              "period waits for its answer, so they need fake-hw --realtime")
        pending: dict[int, p.LegCommand] = {}
        started = False
        now = 0.0
        while True:
            frames = self.link.receive(time.monotonic() + (silence if started else first_contact))
            if not frames:
                return "the host fell silent"
            for frame in frames:
                msg = frame.message
                if isinstance(msg, p.Hello):
                    now = self.greet(msg).time
                    started = True
                elif isinstance(msg, p.Heartbeat) and msg.state == p.GOODBYE:
                    return "goodbye"
                elif isinstance(msg, p.LegCommand) and started and 0 <= frame.header.leg < 6:
                    pending[frame.header.leg] = msg
                    if len(pending) == 6:
                        cmds = [pending[j] for j in range(6)]
                        command = Command(velocity=np.array([c.velocity for c in cmds]),
                                          position=np.array([c.position for c in cmds]),
                                          acceleration=np.array([c.acceleration for c in cmds]),
                                          stop=any(c.mode == p.MODE_QUICK_STOP for c in cmds))
                        pending.clear()
                        m = self.advance(command, self.period, now)
                        now += self.period
                        self.send_states(m)
                        self.steps += 1
                        if self.steps > self.periods + 1:
                            return "the run ended"


class _FakeRows:
    """The fake's side of a run as rows for a live log (``vtfic fake-hw --mcap``): its plant's forces, feet
    and attitude, and the commands it applied; the controller's own signals are the host's (NaN here)."""

    def __init__(self, fake: FakeHardware, log):
        from ..mcap_log import ROW_LEG
        n = fake.periods + int(2.0 / fake.period) + 2   # the run, and the margin a real-time fake may serve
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

    def finish(self) -> Optional[object]:
        from types import SimpleNamespace
        done = SimpleNamespace(time=self.time[:self.k], counters={"periods": self.k})
        return self.log.finish(done, {"link": self.fake.link.counters})


class HostPlant(HardwarePlant):
    """The host's side of the protocol as a plant (see the module docstring)."""

    def __init__(self, link: Link, resolved, deadline: float = 5.0, realtime: bool = False):
        super().__init__(resolved, realtime)
        self.link = link
        self.deadline = deadline                      # [s] a measurement may take before it counts as missed
        self.hash = config_hash(resolved.scenario)
        self.missed = 0

    def _collect(self, end: Optional[float] = None) -> Optional[Measurement]:
        legs: dict[int, p.LegState] = {}
        end = time.monotonic() + self.deadline if end is None else end
        complete: Optional[tuple[dict, p.BodyState]] = None
        polled = False
        while complete is None and (not polled or time.monotonic() < end):
            polled = True   # a deadline already passed still takes what has arrived
            for frame in self.link.receive(end):
                msg = frame.message
                if isinstance(msg, p.LegState) and 0 <= frame.header.leg < 6:
                    legs[frame.header.leg] = msg
                elif isinstance(msg, p.BodyState):   # the last frame of a cycle: the set is whole or dropped
                    if len(legs) == 6:
                        complete = (legs, msg)       # a newer whole set in the same batch replaces it
                    legs = {}
                elif isinstance(msg, p.Hello):
                    p.check_hello(msg, self.hash)
                    if self.resolved.scenario.faults and msg.role != ROLE_FAKE:
                        raise p.ProtocolError("the scenario injects faults (faults:), and only the fake hardware "
                                              f"injects them; the peer is role {msg.role}, not the fake")
        if complete is None:
            return None
        legs, body = complete
        ls = [legs[j] for j in range(6)]
        return Measurement(force=np.array([s.force for s in ls]), foot_height=np.array([s.foot_position for s in ls]),
                           foot_velocity=np.array([s.foot_velocity for s in ls]), speed=body.speed,
                           time=self.t, body_height=body.height, pitch=body.pitch, roll=body.roll,
                           pitch_rate=body.pitch_rate, roll_rate=body.roll_rate)

    def reset(self) -> Measurement:
        self._start_odometry()
        self.link.send(p.Hello(p.VERSION, ROLE_HOST, self.hash))
        m = self._collect()
        if m is None:
            raise p.ProtocolError(f"no answer to Hello within {self.deadline} s (is the fake hardware running, "
                                  "with the same scenario?)")
        self._meas = m
        return m

    def step(self, command: Command, period: float) -> Measurement:
        v = np.asarray(command.velocity, float).reshape(6)
        x = np.asarray(command.position, float).reshape(6)
        a = np.asarray(command.acceleration, float).reshape(6)
        mode = p.MODE_QUICK_STOP if command.stop else p.MODE_VELOCITY
        limit = float(self.resolved.params.impedance.velocity_limit)
        end = None
        if self.pacer is not None:   # real time: the period starts on the clock; the answer is due within it
            end = self.pacer.wait() + ANSWER_WITHIN * period
        elif self.silent:   # lockstep with a peer silent for a whole deadline: it is gone, do not wait again
            end = time.monotonic() + SILENT_WAIT_S
        for j in range(6):
            self.link.send(p.LegCommand(mode, float(v[j]), float(x[j]), float(a[j]), limit, 10 * period),
                           leg=j, flags=p.FLAG_ENABLE)
        self.steps += 1
        self.t = self.steps * period
        m = self._collect(end)
        self.hold_stop(command.stop, m is not None)
        if m is None:   # missed: the last measurement again, with its old time stamp (a stale sample)
            self.missed += 1
            if self.pacer is not None:
                self.pacer.missed += 1
                self.pacer.returned()
            return self._meas
        self._advance_odometry(m, period)
        self._meas = m
        if self.pacer is not None:
            self.pacer.returned()
        return m

    def extra_metrics(self) -> dict:
        timing = self.pacer.timing() if self.pacer is not None else {"realtime": False}
        return {"link": {**self.link.counters, "missed_measurements": self.missed}, "timing": timing}

    def close(self) -> None:
        self.link.send(p.Heartbeat(p.GOODBYE))
        if self.pacer is not None:
            self.pacer.close()


def _warm_up(controller) -> None:
    """Load the controller's compiled kernels (a first call takes a few 100 ms), then reset it."""
    m = Measurement(force=np.full(6, 600.0), foot_height=np.full(6, -1.0), foot_velocity=np.zeros(6), speed=1.0,
                    time=0.0, body_height=0.0, pitch=0.0, roll=0.0, pitch_rate=0.0, roll_rate=0.0)
    controller.reset(m)
    controller.step(m)


def run_on_host(scenario, link: Link, deadline: float = 5.0, realtime: bool = False):
    """The scenario's controller against the plant on the far side of ``link`` (:func:`run_against`)."""
    return run_against(scenario, lambda r: HostPlant(link, r, deadline, realtime))


def run_against(scenario, make_plant, observer=None, linger: Optional[float] = None):
    """The scenario's controller against ``make_plant(resolved)``, a plant on real or fake hardware
    (:class:`HostPlant` over a link, :class:`~vtfic.hw.canopen_plant.CanopenPlant` on a CAN bus);
    returns the :class:`Run`.

    Its metrics gain the plant's own blocks (``link`` or ``can``; ``timing``, real-time figures of
    :class:`~vtfic.hw.realtime.Pacer`) and ``stopped_at_s``: when the first leg reached STOP [s, the host's
    clock k·T], or None.  ``observer``: :func:`vtfic.sim.runner.simulate`'s (a live log).  ``linger``: how long a
    lost link's stop is held before the run ends [s] (default :data:`vtfic.hw.plant.STOP_LINGER_S`)."""
    from ..interfaces import STOP
    from ..sim.api import measure_run
    from ..sim.runner import simulate
    from ..sim.scenario import Built, controller_for, resolve
    r, controller = controller_for(resolve(scenario))   # the facts of the scenario's six-leg plant
    _warm_up(controller)   # before the first exchange: the leg side's clock starts with it
    plant = make_plant(r)
    if linger is not None:
        plant.linger = linger
    try:
        result = simulate(plant, controller, r.duration, r.target, observer=observer)   # closes the plant
    except BaseException:
        plant.close()   # the far side learns that the host is gone; buses and clocks are released
        raise
    run = measure_run(Built(plant, controller, r), result)
    stopped = np.nonzero((result.signals["mode"] == STOP).any(axis=1))[0]
    # on the host's clock (k·T): a stale sample keeps the time stamp of the last fresh one
    run.metrics["stopped_at_s"] = float(stopped[0] * r.params.period) if stopped.size else None
    return run
