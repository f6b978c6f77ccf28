"""Protocol 2 on a live link: authenticated sessions (forged, replayed and foreign frames dropped and
counted), a configuration mismatch named key by key on both sides, the address policy, and the body
monitor fed by the accelerometer over UDP and over CANopen."""

import re
import subprocess
import sys
import threading
import time
import uuid

import numpy as np
import pytest

from vtfic.experiments import redundancy as exp
from vtfic.hw import lockstep
from vtfic.hw import protocol as p
from vtfic.hw.connect import hardware, udp_link
from vtfic.hw.lockstep import FakeHardware, run_against, run_on_host
from vtfic.hw.transport import Link, UdpTransport
from vtfic.sim.api import run_scenario
from vtfic.sim.scenario import scenario
from vtfic.validation import ConfigError

SC = scenario("single-slope").replace({"plant.kind": "hexapod", "run.x_end": 0.3})
KEY = b"0123456789abcdef0123456789abcdef"


@pytest.fixture(autouse=True, scope="module")
def _kernels_loaded():
    """The host's controller kernels loaded before any fake starts its 3 s wait for the first Hello (a
    first load under a busy machine can take longer than that)."""
    from vtfic.sim.scenario import controller_for, resolve
    lockstep._warm_up(controller_for(resolve(SC))[1])
    run_scenario(SC)


def _lockstep(sc, host_auth=None, fake_auth=None, host_sc=None, wrap=None, deadline=5.0, first_contact=3.0):
    """The fake (``sc``) in a thread and the host (``host_sc``, default ``sc``) here, over UDP on the
    loopback; ``wrap(transport)`` may stand between the host and its socket.  Returns (host's run or
    exception, fake's end or exception, fake)."""
    fake_end = UdpTransport()
    host_end = UdpTransport(peer=fake_end.address)
    fake = FakeHardware(sc, Link(fake_end, auth=fake_auth))
    ended = []

    def serve():
        try:
            ended.append(fake.serve(silence=2.0, first_contact=first_contact))
        except Exception as exc:   # what the fake's command line prints in one line
            ended.append(exc)
    server = threading.Thread(target=serve)
    server.start()
    try:
        try:
            run = run_on_host(host_sc or sc, Link(host_end if wrap is None else wrap(host_end), auth=host_auth),
                              deadline=deadline)
        except p.ProtocolError as exc:
            run = exc
    finally:
        server.join(30)
        fake_end.close()
        host_end.close()
    return run, ended[0], fake


def test_an_authenticated_run_equals_the_plain_one_and_rejects_nothing():
    plain, why, _ = _lockstep(SC)
    tagged, why_tagged, fake = _lockstep(SC, p.Auth(KEY), p.Auth(KEY))
    assert why == why_tagged == "goodbye"
    np.testing.assert_array_equal(tagged.result.signals["F_e"], plain.result.signals["F_e"])
    rejected = {k: v for k, v in fake.link.decoder.rejected.items() if v}
    assert rejected == {} and fake.link.counts["replayed"] == 0
    assert tagged.metrics.link["bad_tag"] == 0 and tagged.metrics.link["missed_measurements"] == 0


def test_a_host_with_another_key_or_none_is_told_so_in_one_line():
    """The robot drops a Hello it cannot authenticate, so only it can say why; the host is told to check the key."""
    quick = {"deadline": 0.5, "first_contact": 1.0}   # the kernels are loaded: the Hello comes at once
    other, why, fake = _lockstep(SC, p.Auth(b"another key, also 32 bytes long!"), p.Auth(KEY), **quick)
    assert isinstance(other, p.ProtocolError) and "no answer to Hello" in str(other) and "--key" in str(other)
    assert re.fullmatch(r"the host fell silent: \d+ frames? from the host failed authentication; give both sides "
                        r"the same --key", why), why   # each of the host's repeated Hellos
    none, why, fake = _lockstep(SC, None, p.Auth(KEY), **quick)
    assert isinstance(none, p.ProtocolError) and "no answer to Hello" in str(none)
    assert fake.link.decoder.rejected["no_tag"] >= 1 and "failed authentication" in why
    keyless_fake, why, _ = _lockstep(SC, p.Auth(KEY), None, **quick)
    assert isinstance(keyless_fake, p.ProtocolError)
    assert re.search(r"\d+ frames? from the host carried an authentication tag; give this side the same --key$", why)


class _Attacker:
    """Between the host and its socket: after each of the host's frames, sometimes one more to the fake: a
    replay of an earlier frame of this session, a frame recorded in an earlier session, a forged command
    (tagged under another key), and once the earlier session's opening Hello."""

    def __init__(self, inner, recorded: list[bytes]):
        self.inner, self.recorded, self.mine = inner, recorded, []
        self.sent = {"replay": 0, "earlier_session": 0, "forged": 0, "hello": 0}
        self.forger = p.Auth(b"not the robot's key, 32 bytes!!!")
        self.forger.begin(bytes(16), bytes(16), host=True)

    def send(self, frame: bytes) -> None:
        self.inner.send(frame)
        self.mine.append(frame)
        n = len(self.mine)
        if n > 40 and n % 7 == 0:
            self.inner.send(self.mine[n - 13])
            self.sent["replay"] += 1
        elif n % 11 == 0 and n < len(self.recorded):
            self.inner.send(self.recorded[n])
            self.sent["earlier_session"] += 1
        elif n % 13 == 0:
            forged = p.LegCommand(p.MODE_VELOCITY, 1.0, 0.0, 0.0, 1.0, 1.0)
            self.inner.send(p.encode(forged, sequence=10 ** 6 + n, leg=n % 6, auth=self.forger))
            self.sent["forged"] += 1
        elif n == 300:
            self.inner.send(self.recorded[0])
            self.sent["hello"] += 1

    def __getattr__(self, name):
        return getattr(self.inner, name)


class _Recorder:
    def __init__(self, inner):
        self.inner, self.frames = inner, []

    def send(self, frame: bytes) -> None:
        self.frames.append(frame)
        self.inner.send(frame)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def test_forged_replayed_and_recorded_frames_are_all_dropped_counted_and_change_nothing():
    recorders = []
    clean, _, _ = _lockstep(SC, p.Auth(KEY), p.Auth(KEY), wrap=lambda t: recorders.append(_Recorder(t)) or recorders[0])
    attackers = []
    run, why, fake = _lockstep(SC, p.Auth(KEY), p.Auth(KEY),
                               wrap=lambda t: attackers.append(_Attacker(t, recorders[0].frames)) or attackers[0])
    sent = attackers[0].sent
    assert why == "goodbye" and all(sent.values()), sent
    counts, rejected = fake.link.counts, fake.link.decoder.rejected
    assert counts["out_of_order"] == sent["replay"]                      # a valid tag, an old sequence number
    assert rejected["bad_tag"] == sent["earlier_session"] + sent["forged"]   # another session's key, or none
    assert counts["replayed"] == sent["hello"]                           # the old Hello does not cut the session
    np.testing.assert_array_equal(run.result.signals["F_e"], clean.result.signals["F_e"])
    np.testing.assert_array_equal(run.result.signals["cmd_velocity"], clean.result.signals["cmd_velocity"])


def test_a_configuration_mismatch_names_each_key_on_both_sides():
    robot = SC.replace({"speed": 0.75, "seed": 7})
    host_error, fake_error, _ = _lockstep(robot, host_sc=SC)
    assert isinstance(host_error, p.ProtocolError) and isinstance(fake_error, p.ProtocolError)
    assert "seed = 0 here, 7 at the robot" in str(host_error) and "speed = 1.0 here, 0.75 at the robot" in str(host_error)
    assert "speed = 0.75 here, 1.0 at the host" in str(fake_error) and "seed = 7 here, 0 at the host" in str(fake_error)
    assert "terrain" not in str(host_error)   # only the keys that differ


def test_a_long_section_is_sent_in_several_frames_and_compared_whole():
    a = lockstep.Greeting(SC, lockstep.ROLE_HOST, Link(UdpTransport()))
    frames = a.values(a.sections)
    assert len(frames) > 1 and all(len(f.text.encode()) <= p.MAX_TEXT for f in frames)
    import json
    merged = {}
    for f in frames:
        merged.update(json.loads(f.text)["values"])
    from vtfic.validation import flat
    assert set(merged) == set(flat(a.data)) and json.loads(frames[-1].text)["final"]
    a.link.close()


@pytest.mark.slow
def test_both_command_lines_name_the_differing_key_in_one_line_and_exit_5(tmp_path):
    from vtfic.cli import EXIT_PROTOCOL
    port_file = tmp_path / "port"
    fake = subprocess.Popen([sys.executable, "-m", "vtfic.cli", "fake-hw", "single-slope", "--set", "speed=0.5",
                             "--lockstep", "--port-file", str(port_file)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not port_file.exists() and time.monotonic() < deadline and fake.poll() is None:
            time.sleep(0.05)
        host = subprocess.run([sys.executable, "-m", "vtfic.cli", "run", "single-slope", "--plant", "hw", "--hw",
                               f"udp://127.0.0.1:{port_file.read_text()}", "--out", str(tmp_path / "run"),
                               "--quiet"], capture_output=True, text=True, timeout=120)
        fake_rc = fake.wait(30)
    finally:
        if fake.poll() is None:
            fake.kill()
    fake_err = fake.stderr.read()
    for rc, err, here, there in ((host.returncode, host.stderr, "1.0", "0.5"), (fake_rc, fake_err, "0.5", "1.0")):
        assert rc == EXIT_PROTOCOL and "Traceback" not in err and err.strip().count("\n") == 0, err
        assert f"speed = {here} here, {there} at the" in err


def test_a_non_loopback_address_needs_a_key_or_insecure(tmp_path):
    with pytest.raises(ConfigError, match="10.1.2.3 is not a loopback address.*--key FILE.*--insecure"):
        udp_link(("10.1.2.3", 0), key=None, option="--bind")
    with pytest.raises(ConfigError, match="0.0.0.0 is not a loopback"):
        udp_link(("0.0.0.0", 0), option="--bind")
    with pytest.raises(ConfigError, match="192.168.1.5 is not a loopback"):
        udp_link(peer=("192.168.1.5", 9000))
    with pytest.raises(ConfigError, match="multicast"):
        udp_link(peer=("239.1.1.1", 9000))
    short = tmp_path / "short.key"
    short.write_bytes(b"tooshort\n")
    with pytest.raises(ConfigError, match="8 bytes, must be at least 16"):
        udp_link(key=short)
    good = tmp_path / "robot.key"
    good.write_bytes(KEY + b"\n")
    good.chmod(0o600)
    link = udp_link(key=good)   # the loopback with a key: tagged
    assert link.auth is not None and link.auth.key == KEY
    link.close()
    with pytest.raises(ConfigError, match="--key and --insecure are the UDP link's"):
        with hardware("canopen+virtual://x", key=good):
            pass


def _bias(leg: str):
    return exp._spec("hexapod", [{"kind": "force-bias", "leg": leg, "bias": 200.0, "start": exp.FAULT_ONSET,
                                  "end": 10.0}]).replace({"run.x_end": 0.75})


def test_a_biased_leg_is_isolated_over_udp_as_in_simulation(monkeypatch):
    """The accelerometer crosses the wire, so the host's body monitor names the biased leg as it does in
    simulation, within 200 ms; without it (protocol 1's BodyState) the monitor has nothing to check."""
    sc = _bias("LH")
    sim_latency, sim_named = exp._found(run_scenario(sc), exp.FAULT_ONSET, exp.WRONG)
    hw_run, _, _ = _lockstep(sc)
    hw_latency, hw_named = exp._found(hw_run, exp.FAULT_ONSET, exp.WRONG)
    assert sim_named == hw_named == "LH" and hw_latency <= 0.2
    assert abs(hw_latency - sim_latency) <= 0.01, (hw_latency, sim_latency)
    states = lockstep._states
    monkeypatch.setattr(lockstep, "_states", lambda m: states(m.__class__(**{**m.__dict__, "specific_force": None})))
    blind, _, _ = _lockstep(sc)
    assert exp._found(blind, exp.FAULT_ONSET, ("force reading wrong (body residuals)",)) == (None, None)


@pytest.mark.slow
def test_a_biased_leg_is_isolated_over_canopen_within_200ms():
    sc = _bias("RF").with_plant("hexapod")
    with hardware(f"canopen+virtual://bias-{uuid.uuid4().hex[:8]}") as make_plant:
        run = run_against(sc, make_plant)
    latency, named = exp._found(run, exp.FAULT_ONSET, exp.WRONG)
    assert named == "RF" and latency <= 0.2, (latency, named)


class _SlowStart:
    """The host's socket, deaf for its first 0.6 s: the answer to its Hello comes after it was repeated."""

    def __init__(self, inner):
        self.inner, self.t0 = inner, time.monotonic()

    def receive(self, deadline):
        if time.monotonic() - self.t0 < 0.6:
            time.sleep(max(0.0, min(deadline, self.t0 + 0.6) - time.monotonic()))
            return []
        return self.inner.receive(deadline)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def test_a_repeated_hello_is_answered_once_more_and_never_puts_the_host_a_period_behind():
    plain, _, _ = _lockstep(SC)
    late, why, fake = _lockstep(SC, wrap=_SlowStart)
    link = late.metrics.link
    # the answer to the repeat is dropped as a duplicate (it once counted as a replay)
    assert why == "goodbye" and link["out_of_order"] >= 1 and link["replayed"] == 0
    np.testing.assert_array_equal(late.result.signals["F_e"], plain.result.signals["F_e"])


def test_the_fake_answers_whoever_opened_the_session_not_the_first_datagram():
    fake_end = UdpTransport()
    stranger, host = UdpTransport(peer=fake_end.address), UdpTransport(peer=fake_end.address)
    fake_link, host_link = Link(fake_end), Link(host)
    try:
        stranger.send(b"not a frame")
        assert fake_link.receive(time.monotonic() + 0.2) == [] and fake_end.peer is None
        greeting = lockstep.Greeting(SC, lockstep.ROLE_HOST, host_link)
        host_link.send(greeting.opening())
        (frame,) = fake_link.receive(time.monotonic() + 1.0)
        assert isinstance(frame.message, p.Hello) and fake_end.peer == host.address
    finally:
        for t in (fake_end, stranger, host):
            t.close()


def test_a_peers_config_values_of_any_shape_never_raise():
    a = lockstep.Greeting(SC, lockstep.ROLE_HOST, Link(UdpTransport()))
    other = SC.replace({"speed": 0.5})
    hello = lockstep.Greeting(other, lockstep.ROLE_LEG, a.link).hello()
    odd = [p.ConfigValues(t) for t in ('{"values": [[1, 2]], "final": false}', '[1, 2]', '"x"', "{",
                                       '{"values": {"speed": 0.5}, "final": true}')]
    frames = [p.Frame(p.Header(8, 255, 0, k, 0, 0), m) for k, m in enumerate(odd)]
    error = a.refuse(hello, "robot", frames)
    assert isinstance(error, p.ProtocolError) and "speed = 1.0 here, 0.5 at the robot" in str(error)
    a.link.close()


def test_a_state_that_echoes_an_earlier_period_is_dropped_as_stale():
    from vtfic.hw.transport import InprocTransport
    from vtfic.sim.scenario import build, resolve
    host_end, robot_end = InprocTransport.pair()
    host, robot = lockstep.HostPlant(Link(host_end), resolve(SC)), Link(robot_end)
    first = build(SC).plant.reset()

    def send_states():
        for message, leg in lockstep._states(first):
            robot.send(message, leg=leg)
    send_states()   # echoes 0: older than this period's first command, number 10
    assert host._collect(time.monotonic() + 0.05, since=10) is None and host.stale_answers == 7
    send_states()
    assert host._collect(time.monotonic() + 0.05, since=0) is not None   # echoes 0 ≥ 0: this period's
