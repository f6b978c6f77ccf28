"""Real time against the fake hardware: the paced host loop and its timing block, a fake killed mid-run
(the host stops within 50 ms: the supervisor's hold and stop rules), and the leg-side watchdog (hold, quick stop, EStop
latched until a Reset that replays nothing)."""

import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from vtfic.hw import protocol as p
from vtfic.hw.lockstep import ROLE_HOST, FakeHardware, Greeting, run_on_host
from vtfic.hw.realtime import FIFO_PRIORITY, SILENCE
from vtfic.hw.transport import Link, UdpTransport
from vtfic.sim.scenario import scenario

pytestmark = pytest.mark.slow


def _start_fake(tmp_path, x_end: float):
    port_file = tmp_path / "port"
    proc = subprocess.Popen([sys.executable, "-m", "vtfic.cli", "fake-hw", "single-slope", "--set",
                             f"run.x_end={x_end}", "--realtime", "--port-file", str(port_file)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not port_file.exists() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.05)
    return proc, int(port_file.read_text())


def _fifo_permitted() -> bool:
    """Whether this machine lets a process take SCHED_FIFO at our priority (asked in a child process)."""
    code = f"import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param({FIFO_PRIORITY}))"
    return subprocess.run([sys.executable, "-c", code], capture_output=True).returncode == 0


def _scenario(x_end: float):
    return scenario("single-slope").replace({"plant.kind": "hexapod", "run.x_end": x_end})


def test_a_paced_run_against_the_real_time_fake_reports_its_timing(tmp_path):
    proc, port = _start_fake(tmp_path, 0.4)
    try:
        run = run_on_host(_scenario(0.4), Link(UdpTransport(peer=("127.0.0.1", port))), realtime=True)
    finally:
        proc.wait(20)
    t = run.metrics.timing
    assert t["realtime"] is True and t["periods"] == len(run.result.time) - 1
    lat = t["lateness_us"]
    assert 0 <= lat["p50"] <= lat["p99"] <= lat["p99.9"] <= lat["max"] < 1e6
    assert isinstance(t["missed_deadlines"], int) and t["controller_us"]["p50"] > 0
    # what the run says it got is what this machine grants a process (probed in a child of our own)
    granted = f"SCHED_FIFO priority {FIFO_PRIORITY}" if _fifo_permitted() else "SCHED_FIFO refused"
    assert t["scheduler"].startswith(granted), t["scheduler"]
    assert os.sched_getscheduler(0) != os.SCHED_FIFO   # given back after the run
    assert run.metrics.link["received"] > 0


def _warm_host():
    """Compile or load the host's controller kernels now, so that a timed kill lands mid-run."""
    from vtfic.control import VTFICController
    from vtfic.hw.lockstep import _warm_up
    from vtfic.interfaces import LEGS
    from vtfic.sim.scenario import resolve
    r = resolve(_scenario(0.2))
    _warm_up(VTFICController(r.params, (6,), LEGS))


def test_killing_the_fake_mid_run_stops_the_robot_within_the_stall_time(tmp_path):
    _warm_host()
    proc, port = _start_fake(tmp_path, 2.0)
    killer = threading.Timer(1.2, lambda: proc.send_signal(signal.SIGKILL))   # after the host's start-up
    killer.start()
    try:
        run = run_on_host(_scenario(2.0), Link(UdpTransport(peer=("127.0.0.1", port))), realtime=True)
    finally:
        killer.cancel()
        proc.wait(20)
    t = run.result.time   # a missed measurement repeats the last one, with its time stamp
    stale = np.concatenate([[False], np.diff(t) == 0])          # period k brought no fresh measurement
    fresh = np.nonzero(~stale)[0]
    assert 0.1 < fresh[-1] * 1e-3 < 1.9 and stale[fresh[-1] + 1:].all()   # the link died mid-run, for good
    stop = run.metrics.stopped_at_s
    assert stop is not None
    k = int(round(stop / 1e-3))
    # STOP comes with the first stretch of stale samples the supervisor will not bridge: every leg's force
    # goes bad, after hold_cycles (20) every leg holds, and more than two legs in hold is a stop.  That is
    # the kill's stretch, or an earlier one if this loaded machine starved the loop first; never later.
    hold = run.resolved.params.safety.hold_cycles
    run_of_stale = k - max(i for i in fresh if i <= k)
    assert run_of_stale == hold + 1, (stop, run_of_stale)
    assert run_of_stale * 1e-3 <= 0.05                               # within 50 ms of the last fresh sample
    longest_before = max((int(np.sum(g)) for g in np.split(stale[:k - run_of_stale], fresh[fresh < k - run_of_stale])),
                         default=0)
    assert longest_before <= hold


def _manual_host(fake_addr):
    host = Link(UdpTransport(peer=fake_addr))
    return host


def test_the_legs_hold_after_the_expiry_then_quick_stop_after_silence():
    sc = _scenario(0.3)
    fake_end = UdpTransport()
    fake = FakeHardware(sc, Link(fake_end))
    server = threading.Thread(target=lambda: fake.serve_realtime())
    server.start()
    host = _manual_host(fake_end.address)
    try:
        host.send(Greeting(sc, ROLE_HOST, host).opening())
        time.sleep(0.02)
        for _ in range(3):   # three rounds of commands, then the host goes silent
            for j in range(6):
                host.send(p.LegCommand(p.MODE_VELOCITY, 0.0, -0.9, 0.0, 1.0, 0.01), leg=j)
            time.sleep(0.001)
    finally:
        server.join(20)
        fake_end.close()
        host.close()
    from itertools import groupby
    runs = [(a, len(list(g))) for a, g in groupby(fake.actions)]
    # held before the first command, commanded while fresh (the last one lives its 10 ms expiry), held
    # (the fail-safe) until the host has been silent for SILENCE, then quick-stopped to the end
    assert [a for a, _ in runs] == ["hold", "command", "hold", "stop"], runs
    commanded, held = runs[1][1], runs[2][1]
    assert 10 <= commanded <= 10 + 3 + 5                      # three rounds 1 ms apart, then the expiry
    assert abs(held - (SILENCE - 0.01) * 1e3) <= 5             # silence minus the expiry
    assert fake.plant.sc[1] < sc.speed   # the quick stop slowed the robot


def test_the_lockstep_fake_latches_an_estop_until_a_reset_too():
    """The lockstep fake once ignored EStop and Reset: a round after an EStop is a quick stop, and its
    states carry the EStop flag, until a Reset."""
    sc = _scenario(0.2)
    fake_end = UdpTransport()
    fake = FakeHardware(sc, Link(fake_end))
    stops: list[bool] = []
    advance = fake.advance
    fake.advance = lambda command, *args: (stops.append(command.stop), advance(command, *args))[1]
    server = threading.Thread(target=lambda: fake.serve(silence=2.0))
    server.start()
    host = _manual_host(fake_end.address)
    flags: list[int] = []

    def round_of_commands():
        for j in range(6):
            host.send(p.LegCommand(p.MODE_VELOCITY, 0.0, -0.9, 0.0, 1.0, 1.0), leg=j)
        time.sleep(0.05)
        flags.append(max(f.header.flags for f in host.receive(time.monotonic() + 0.2)))
    try:
        host.send(Greeting(sc, ROLE_HOST, host).opening())
        time.sleep(0.05)
        host.receive(time.monotonic() + 0.2)   # the fake's Hello and its first measurement
        round_of_commands()
        host.send(p.EStop(0))
        round_of_commands()
        round_of_commands()   # fresh commands do not lift it
        host.send(p.Reset())
        round_of_commands()
        host.send(p.Heartbeat(p.GOODBYE))
    finally:
        server.join(20)
        fake_end.close()
        host.close()
    assert stops == [False, True, True, False]
    assert [bool(f & p.FLAG_ESTOP) for f in flags] == [False, True, True, False]


def test_an_estop_is_latched_until_a_reset_that_replays_nothing():
    sc = _scenario(0.2)
    fake_end = UdpTransport()
    fake = FakeHardware(sc, Link(fake_end))
    server = threading.Thread(target=lambda: fake.serve_realtime(silence=10.0))
    server.start()
    host = _manual_host(fake_end.address)

    def round_of_commands():
        for j in range(6):
            host.send(p.LegCommand(p.MODE_VELOCITY, 0.0, -0.9, 0.0, 1.0, 1.0), leg=j)
    try:
        host.send(Greeting(sc, ROLE_HOST, host).opening())
        time.sleep(0.02)
        round_of_commands()
        time.sleep(0.02)
        host.send(p.EStop(0))
        time.sleep(0.005)
        mark_estop = len(fake.actions)
        round_of_commands()            # fresh commands do not lift the EStop
        time.sleep(0.02)
        mark_commands = len(fake.actions)
        host.send(p.Reset())
        time.sleep(0.02)
        mark_reset = len(fake.actions)
        round_of_commands()
        time.sleep(0.02)
    finally:
        server.join(20)
        fake_end.close()
        host.close()
    acts = fake.actions
    assert "command" in acts[:mark_estop]
    assert set(acts[mark_estop + 2:mark_commands]) == {"stop"}
    after_reset = acts[mark_commands + 3:mark_reset]
    assert after_reset and set(after_reset) == {"hold"}   # the commands queued before the reset are gone
    assert "command" in acts[mark_reset + 3:]
