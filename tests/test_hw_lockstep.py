"""The fake hardware in lockstep over loopback UDP: the host's run equals the in-process run with every
value rounded to float32 on its way, exactly; and `vtfic fake-hw` with `vtfic run --plant hw`."""

import importlib.util
import json
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from click.testing import CliRunner

from conftest import lockstep_run
from vtfic.cli import main
from vtfic.trajectory import read_timeseries
from vtfic.control import VTFICController
from vtfic.hw.lockstep import FakeHardware, run_on_host
from vtfic.hw.transport import Link, UdpTransport
from vtfic.interfaces import LEGS, STOP, Command, Measurement
from vtfic.plants.base import PlantBase
from vtfic.sim.runner import simulate
from vtfic.sim.scenario import build, scenario

SC = scenario("single-slope").replace({"plant.kind": "hexapod", "run.x_end": 0.7})
#: the in-process UDP lockstep runs on one xdist worker, one after another (with tests/test_preview_mpc.py's):
#: CI once lost a loopback frame here (2026-12-25, link "lost" 1) after preview-mpc's CPU-heavy lockstep test
#: was added; whether the two ran at once is not known, so they no longer can
pytestmark = pytest.mark.xdist_group("udp-lockstep")


def f32(v):
    return np.asarray(v, float).astype(np.float32).astype(float)


class Float32Wire(PlantBase):
    """The in-process plant with what a wire does to values: commands and measurements in float32, and
    the host's clock (k periods) for the time stamp."""

    leg_names = LEGS

    def __init__(self, plant, period):
        self.plant, self.period = plant, period
        self.dt, self.k_e, self.faults, self.stroke_hits = period, plant.k_e, plant.faults, 0

    def _wire(self, m: Measurement) -> Measurement:
        scalar = lambda v: float(f32(0.0 if v is None else v))   # noqa: E731
        return Measurement(force=f32(m.force), foot_height=f32(m.foot_height), foot_velocity=f32(m.foot_velocity),
                           speed=scalar(m.speed), time=self.k * self.period, body_height=scalar(m.body_height),
                           pitch=scalar(m.pitch), roll=scalar(m.roll), pitch_rate=scalar(m.pitch_rate),
                           roll_rate=scalar(m.roll_rate),
                           specific_force=None if m.specific_force is None else f32(m.specific_force))

    def reset(self):
        self.k = 0
        return self._wire(self.plant.reset())

    def step(self, command, period):
        self.k += 1
        cmd = Command(f32(command.velocity), f32(command.position), f32(command.acceleration), command.stop)
        return self._wire(self.plant.step(cmd, period))

    def signals(self):
        return self.plant.signals()


def test_a_lockstep_run_equals_the_in_process_run_through_float32():
    fake_end = UdpTransport()
    host_end = UdpTransport(peer=fake_end.address)
    fake = FakeHardware(SC, Link(fake_end))
    why = []
    server = threading.Thread(target=lambda: why.append(fake.serve(10.0)))
    server.start()
    try:
        run = run_on_host(SC, Link(host_end))
    finally:
        server.join(20)
        fake_end.close()
        host_end.close()
    assert why == ["goodbye"]
    link = run.metrics.link
    assert link["missed_measurements"] == 0 and link["lost"] == 0 and link["bad_crc"] == 0
    b = build(SC)
    wire = Float32Wire(b.plant, b.resolved.params.period)
    ref = simulate(wire, VTFICController(b.resolved.params, (6,), LEGS), b.resolved.duration,
                   b.resolved.target)
    for name in ("F_e", "cmd_velocity", "cmd_position", "F_df", "mode"):
        np.testing.assert_array_equal(run.result.signals[name], ref.signals[name], err_msg=name)
    exact = build(SC)
    direct = simulate(exact.plant, exact.controller, exact.resolved.duration, exact.resolved.target)
    assert np.max(np.abs(direct.signals["F_e"] - ref.signals["F_e"])) > 0   # float32 does change the run


@pytest.mark.slow
def test_fake_hw_and_run_with_the_hw_plant_from_the_command_line(tmp_path):
    """Both sides from the command line, each logging its side as MCAP while it runs (with the hw extra)."""
    port_file = tmp_path / "port"
    spec = ["single-slope", "--set", "run.x_end=0.4"]
    mcap = importlib.util.find_spec("foxglove") is not None and importlib.util.find_spec("mcap") is not None
    fake = subprocess.Popen([sys.executable, "-m", "vtfic.cli", "fake-hw", *spec, "--plant", "hexapod",
                             "--bind", "127.0.0.1:0", "--lockstep", "--port-file", str(port_file)]
                            + (["--mcap", str(tmp_path / "fake.mcap")] if mcap else []),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while not port_file.exists() and time.monotonic() < deadline and fake.poll() is None:
            time.sleep(0.05)
        port = int(port_file.read_text())
        r = CliRunner().invoke(main, ["run", *spec, "--plant", "hw", "--hw", f"udp://127.0.0.1:{port}",
                                      "--out", str(tmp_path / "run"), "--quiet"]
                               + (["--mcap", str(tmp_path / "host.mcap")] if mcap else []))
        assert r.exit_code == 0, r.output
        assert fake.wait(30) == 0
    finally:
        if fake.poll() is None:
            fake.kill()
    assert f"127.0.0.1:{port}" in fake.stdout.read()
    from vtfic.sim.results import load_run
    assert load_run(tmp_path / "run").status == "complete"
    if not mcap:
        return
    from mcap.reader import make_reader
    host_force = read_timeseries(tmp_path / "run")["F_e_RM"]

    def forces(path):
        with open(path, "rb") as fh:
            return [json.loads(m.data)["F_e"] for _, _, m in make_reader(fh).iter_messages(topics=["/legs/RM"])]
    host, fake_side = forces(tmp_path / "host.mcap"), forces(tmp_path / "fake.mcap")
    assert len(host) == len(host_force) and len(fake_side) == len(host_force) - 1   # one advance per command round
    assert host == pytest.approx(host_force.tolist(), rel=1e-9)
    assert host[1:] == pytest.approx(fake_side, rel=1e-6)              # what the fake sent, as float32


def test_the_fake_injects_the_scenarios_sensor_faults():
    from vtfic.experiments.faults import fault_case
    biased = SC.replace(faults=[fault_case("force-bias", 0.3, duration=10.0, bias=200.0)])
    a, b = lockstep_run(SC), lockstep_run(biased)
    rm = LEGS.index("RM")
    onset = int(np.argmax(a.result.time >= 0.3 - 1e-9))
    diff = b.result.signals["F_sensor"][:, rm] - a.result.signals["F_sensor"][:, rm]
    assert onset > 0 and np.all(diff[:onset] == 0)
    assert np.isclose(diff[onset], 200.0, atol=1e-3)   # the reading the host gets carries the bias
    assert b.metrics.link["missed_measurements"] == 0


def test_link_faults_need_the_real_time_fake_and_only_the_fake_injects():
    import pytest
    from vtfic.experiments.faults import fault_case
    from vtfic.hw import protocol as p
    from vtfic.hw.lockstep import ROLE_LEG, Greeting, HostPlant
    from vtfic.hw.transport import InprocTransport
    from vtfic.sim.scenario import resolve
    from vtfic.validation import ConfigError
    lossy = SC.replace(faults=[fault_case("packet-loss", 0.1)])
    with pytest.raises(ConfigError, match="need fake-hw --realtime"):
        FakeHardware(lossy, Link(InprocTransport.pair()[0])).serve(silence=0.1)
    faulty = SC.replace(faults=[fault_case("force-bias", 0.1)])
    host_end, robot_end = InprocTransport.pair()
    robot = Link(robot_end)
    host = HostPlant(Link(host_end), resolve(faulty), deadline=0.2)

    class AnsweringEnd(InprocTransport):   # a leg computer (not the fake) that answers the host's Hello at once
        def send(self, frame):
            super().send(frame)
            for _ in robot.receive(0.0):
                robot.send(Greeting(faulty, ROLE_LEG, robot).hello())
    answering = AnsweringEnd()
    answering.peer, robot_end.peer = robot_end, answering
    host.link.transport = answering
    with pytest.raises(p.ProtocolError, match="only the fake hardware"):
        host.reset()


def test_a_lost_link_ends_the_run_after_the_held_stop_and_the_run_says_so(tmp_path):
    """The fake dies mid-run: the supervisor stops the robot, the host holds the stop for its linger and
    ends the run (not 20 s later), with the periods before the end and the stop's time."""
    from vtfic.hw.plant import STOP_LINGER_S
    from vtfic.runs import write_run_dir
    from vtfic.sim.results import load_run
    sc = SC.replace({"run.x_end": None, "run.duration": 20.0})
    fake_end = UdpTransport()
    host_end = UdpTransport(peer=fake_end.address)
    fake = FakeHardware(sc, Link(fake_end))
    died = []

    def serve_then_die():
        try:
            fake.serve(10.0)
        except Exception:   # its socket closed under it: the peer is gone
            pass
    server = threading.Thread(target=serve_then_die)
    server.start()
    killer = threading.Timer(1.5, lambda: (died.append(time.monotonic()), fake_end.close()))
    killer.start()
    try:
        run = run_on_host(sc, Link(host_end), deadline=0.5)
        ended = time.monotonic()
    finally:
        killer.cancel()
        server.join(20)
        host_end.close()
    assert died, "the fake was not killed: the run ended before"
    assert ended - died[0] < 0.5 + STOP_LINGER_S + 2.0           # the first miss's deadline, the linger, slack
    stop = run.result.stopped
    assert stop is not None and "link lost" in stop["reason"]
    assert run.metrics.stopped_at_s is not None and stop["time_s"] >= run.metrics.stopped_at_s
    assert run.result.time[-1] < 19.0 and run.metrics.stopped["metrics_cover"].startswith("the periods before")
    assert (run.result.signals["mode"][-1] == STOP).all()       # every leg held in STOP at the end
    write_run_dir(run, tmp_path / "run")
    record = load_run(tmp_path / "run")
    assert record.status == "incomplete" and "stopped" in record.reason and "link lost" in record.reason


def test_a_host_without_a_fake_gets_one_line_and_its_exit_code(tmp_path):
    import socket
    from vtfic.cli import EXIT_PROTOCOL
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()   # nothing listens there now
    r = subprocess.run([sys.executable, "-m", "vtfic.cli", "run", "single-slope", "--plant", "hw", "--hw",
                        f"udp://127.0.0.1:{port}", "--out", str(tmp_path / "run"), "--quiet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == EXIT_PROTOCOL
    assert "Traceback" not in r.stderr and r.stderr.strip().count("\n") == 0
    assert r.stderr.startswith("error: no answer to Hello within 5.0 s")


def test_a_controller_of_the_api_drives_the_fake():
    """The fake knows no controller (the Hello's hash leaves it out): a user's controller drives it."""
    from pathlib import Path
    pd = f"{Path(__file__).resolve().parents[1] / 'examples' / 'controllers' / 'force_pd.py'}:ForcePD"
    run = lockstep_run(SC.replace({"run.x_end": 0.3, "control.preset": pd}))
    assert run.metrics.link["lost"] == 0 and run.result.failure is None and run.result.stopped is None
    assert run.result.diagnostics["shift"].shape == run.result.signals["F_e"].shape



def _live_host(tmp_path, port_file):
    """A fake (lockstep, a 120 s run) and a host from the command line; returns both once the host says its
    run is live."""
    spec = ["single-slope", "--set", "run.x_end=null", "--set", "run.duration=120"]
    fake = subprocess.Popen([sys.executable, "-m", "vtfic.cli", "fake-hw", *spec, "--lockstep", "--port-file",
                             str(port_file)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not port_file.exists() and time.monotonic() < deadline and fake.poll() is None:
        time.sleep(0.05)
    host = subprocess.Popen([sys.executable, "-m", "vtfic.cli", "run", *spec, "--plant", "hw", "--hw",
                             f"udp://127.0.0.1:{port_file.read_text()}", "--out", str(tmp_path / "run"), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = host.stderr.readline()
    assert first.startswith("the hardware run is live"), first
    time.sleep(0.5)
    return fake, host


def _interrupt(host, fake, times: int) -> tuple[int, float, str, int]:
    """Ctrl-C ``times`` to the host (50 ms apart): its exit code, the seconds from the last one to its end,
    its stderr, and the fake's exit code once it has ended."""
    import signal
    try:
        for k in range(times):
            time.sleep(0.05 * k)
            host.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        rc = host.wait(60)
        waited = time.monotonic() - t0
        return rc, waited, host.stderr.read(), fake.wait(30)   # the fake ends on the host's goodbye
    finally:
        for proc in (host, fake):
            if proc.poll() is None:
                proc.kill()


@pytest.mark.slow
def test_ctrl_c_stops_the_robot_and_a_second_quits_at_once(tmp_path):
    import json
    from vtfic.cli import EXIT_INTERRUPTED, EXIT_STOPPED
    (tmp_path / "a").mkdir()
    fake, host = _live_host(tmp_path / "a", tmp_path / "port_a")
    rc, waited, err, fake_rc = _interrupt(host, fake, times=1)
    assert rc == EXIT_STOPPED and "Traceback" not in err, err
    assert "stopping the robot" in err and "stopped: operator stop (Ctrl-C)" in err
    manifest = json.loads((tmp_path / "a" / "run" / "manifest.json").read_text())
    assert manifest["status"] == "stopped" and manifest["stop"]["reason"].startswith("operator stop")
    assert waited < 30   # the linger, then the run's files (figures of the periods before the stop)
    assert fake_rc == 0   # the host said goodbye

    (tmp_path / "b").mkdir()
    fake, host = _live_host(tmp_path / "b", tmp_path / "port_b")
    rc, waited, err, fake_rc = _interrupt(host, fake, times=2)
    assert rc == EXIT_INTERRUPTED and "Traceback" not in err, err
    assert err.strip().splitlines()[-1].startswith("interrupted: quit at once")
    assert waited < 5
    manifest = json.loads((tmp_path / "b" / "run" / "manifest.json").read_text())
    assert manifest["status"] == "interrupted"
    assert fake_rc == 0
