"""CANopen on python-can's virtual bus: six simulated CiA 402 leg drives and an IMU node with the plant
behind them, and the host's master (vtfic.hw.canopen_plant) in the same process."""

import uuid

import numpy as np
import pytest

pytest.importorskip("canopen", reason="the hw extra is not installed (pip install 'vtfic[hw]')")

from vtfic.hw import cia402 as c  # noqa: E402
from vtfic.hw.can_sim import SimulatedDrive, VirtualRobot  # noqa: E402
from vtfic.hw.canopen_plant import CanopenPlant, parse_url  # noqa: E402
from vtfic.hw.connect import hardware  # noqa: E402
from vtfic.hw.lockstep import run_against  # noqa: E402
from vtfic.interfaces import Command  # noqa: E402
from vtfic.sim.api import run_scenario  # noqa: E402
from vtfic.sim.scenario import load_scenario, resolve  # noqa: E402
from vtfic.validation import ConfigError  # noqa: E402

CFG = c.load_config()
SC = load_scenario("single-slope", ["run.x_end=0.3"]).with_plant("hexapod")


@pytest.fixture
def bus():
    """A virtual robot and an enabled master on a fresh channel."""
    channel = f"vtfic-{uuid.uuid4().hex[:8]}"
    robot = VirtualRobot(SC, CFG, channel)
    plant = CanopenPlant(resolve(SC), CFG, channel, "virtual")
    plant.first = plant.reset()
    yield robot, plant
    plant.close()
    robot.close()


def step(plant, n=1, velocity=0.0, stop=False):
    for _ in range(n):
        m = plant.step(Command(np.full(6, velocity), np.zeros(6), np.zeros(6), stop=stop), plant.period)
    return m


def test_statusword_decoding_and_command_coding():
    words = {0x0000: c.NOT_READY, 0x0240: c.SWITCH_ON_DISABLED, 0x0221: c.READY_TO_SWITCH_ON,
             0x0233: c.SWITCHED_ON, 0x0237: c.OPERATION_ENABLED, 0x0217: c.QUICK_STOP_ACTIVE,
             0x020F: c.FAULT_REACTION_ACTIVE, 0x0208: c.FAULT}
    for word, state in words.items():
        assert c.state_of(word) == state, hex(word)
    assert [c.command_of(w) for w in (0x06, 0x07, 0x0F, 0x02, 0x00, 0x80)] == [
        "shutdown", "switch on", "enable operation", "quick stop", "disable voltage", "fault reset"]


def test_a_drive_follows_the_cia402_state_machine():
    import canopen
    net = canopen.Network()
    net.connect(interface="virtual", channel=f"sm-{uuid.uuid4().hex[:8]}")
    try:
        d = SimulatedDrive(net, 1, CFG)
        d.apply(c.CW_ENABLE_OPERATION)              # not allowed from SWITCH ON DISABLED
        assert d.state == c.SWITCH_ON_DISABLED
        for cw, state in ((c.CW_SHUTDOWN, c.READY_TO_SWITCH_ON), (c.CW_SWITCH_ON, c.SWITCHED_ON),
                          (c.CW_ENABLE_OPERATION, c.OPERATION_ENABLED), (c.CW_QUICK_STOP, c.QUICK_STOP_ACTIVE),
                          (c.CW_ENABLE_OPERATION, c.OPERATION_ENABLED),   # 0x605A = 6: back from quick stop
                          (c.CW_DISABLE_VOLTAGE, c.SWITCH_ON_DISABLED)):
            d.apply(cw)
            assert d.state == state, (hex(cw), d.state)
        d.inject_fault()
        assert d.state == c.FAULT_REACTION_ACTIVE
        d.on_sync(0.0)
        assert d.state == c.FAULT
        d.apply(c.CW_FAULT_RESET | c.CW_SHUTDOWN)   # a reset needs a rising edge of bit 7 ...
        assert d.state == c.SWITCH_ON_DISABLED
        d.inject_fault()
        d.on_sync(0.0)
        d.apply(c.CW_FAULT_RESET)                   # ... so holding bit 7 does not reset again
        assert d.state == c.FAULT
    finally:
        net.disconnect()


def test_enable_puts_every_drive_in_csv_with_the_configured_pdos(bus):
    robot, plant = bus
    assert [d.state for d in robot.drives] == [c.OPERATION_ENABLED] * 6
    for d in robot.drives:
        assert d.mode == c.CSV and d.consumer == (CFG.master_node_id, CFG.heartbeat_timeout_ms / 1e3)
        assert [v.index for v in d.node.rpdo[1].map] == [c.CONTROLWORD, c.TARGET_VELOCITY]
        assert [v.index for v in d.node.tpdo[2].map] == [c.POSITION_ACTUAL, CFG.force_object]
        assert d.node.tpdo[1].trans_type == 1                       # synchronous: sent after each SYNC
    assert np.allclose(plant.first.force, 600.0) and robot.steps == 0   # the set-up did not move the robot


def test_csv_applies_the_target_velocity_every_cycle(bus):
    robot, plant = bus
    m = step(plant, 30, velocity=0.002)
    assert [d.velocity for d in robot.drives] == [pytest.approx(0.002)] * 6
    assert robot.steps == 30 and np.all(np.isfinite(m.force))
    assert np.allclose(m.foot_velocity, robot.measurement.foot_velocity, atol=CFG.units.velocity)


def test_quick_stop_holds_every_leg(bus):
    robot, plant = bus
    m = step(plant, 3, velocity=0.002, stop=True)
    assert [d.state for d in robot.drives] == [c.QUICK_STOP_ACTIVE] * 6
    assert [d.velocity for d in robot.drives] == [0.0] * 6
    assert np.all(np.isnan(m.force))                  # not enabled: the supervisor holds the legs


def test_a_drive_fault_sends_emcy_and_a_fault_reset_enables_it_again(bus):
    robot, plant = bus
    step(plant, 2)
    robot.drives[4].inject_fault()
    m = step(plant, 3)
    assert robot.drives[4].state == c.FAULT and plant.fault_codes[4] == c.EMCY_FOLLOWING_ERROR
    assert plant.counters["emcy"] == 1
    assert np.isnan(m.force[4]) and np.all(np.isfinite(np.delete(m.force, 4)))
    m = step(plant, 5)
    assert robot.drives[4].state == c.FAULT           # latched: no reset without asking
    plant.fault_reset(4)
    m = step(plant, 6)
    assert robot.drives[4].state == c.OPERATION_ENABLED and np.isfinite(m.force[4])
    assert plant.fault_codes[4] == 0


def test_a_silent_host_makes_every_drive_hold(bus):
    """The drives' heartbeat consumer (0x1016): no heartbeat from the host → EMCY 0x8130, quick stop."""
    robot, plant = bus
    step(plant, 2, velocity=0.002)
    plant._heartbeat_task.stop()
    import time
    time.sleep(CFG.heartbeat_timeout_ms / 1e3 + 0.03)
    step(plant, 2, velocity=0.002)
    assert [d.state for d in robot.drives] == [c.QUICK_STOP_ACTIVE] * 6
    assert [d.velocity for d in robot.drives] == [0.0] * 6
    assert all(c.EMCY_HEARTBEAT in d.emcy_sent for d in robot.drives)


def test_a_silent_drive_makes_its_leg_hold_in_a_run():
    """RM's drive stops its heartbeat at 0.1 s: the host reports its force as NaN.  With the IMU's
    accelerometer on the bus the body monitor estimates RM's force from the body's equations (as in
    simulation), so RM goes to estimated, not hold; no other leg changes."""
    channel = f"hb-{uuid.uuid4().hex[:8]}"
    sc = load_scenario("single-slope", ["run.x_end=0.4"]).with_plant("hexapod")
    robot = VirtualRobot(sc, CFG, channel)

    class SilencedAt(CanopenPlant):
        def step(self, command, period):
            if abs(self.t - 0.1) < period / 2:
                robot.drives[4].node.nmt.stop_heartbeat()
            return super().step(command, period)
    try:
        run = run_against(sc, lambda r: SilencedAt(r, CFG, channel, "virtual"))
    finally:
        robot.close()
    changes = [(m["leg"], m["to"]) for m in run.metrics.mode_changes]
    assert ("RM", "estimated") in changes and all(leg == "RM" for leg, _ in changes), changes
    assert run.metrics.can["heartbeat_losses"] == 1 and run.metrics.non_finite_commands == 0


def test_a_dead_bus_ends_the_run_after_the_held_stop():
    """The whole robot goes silent at 0.1 s (its bus disconnected): stale samples, the supervisor's stop,
    the linger, then the run ends with the reason and the stop's time, as on the UDP link."""
    import time
    from vtfic.hw.plant import STOP_LINGER_S
    channel = f"dead-{uuid.uuid4().hex[:8]}"
    sc = SC.replace({"run.x_end": None, "run.duration": 20.0})
    robot = VirtualRobot(sc, CFG, channel)
    died = []

    class DiesAt(CanopenPlant):
        def step(self, command, period):
            if not died and self.t >= 0.1:
                died.append(time.monotonic())
                robot.close()
            return super().step(command, period)
    run = run_against(sc, lambda r: DiesAt(r, CFG, channel, "virtual"))
    ended = time.monotonic()
    stop = run.result.stopped
    assert stop is not None and "link lost" in stop["reason"], stop
    assert ended - died[0] < 1.0 + STOP_LINGER_S + 2.0    # one whole deadline, the linger, slack
    assert run.result.time[-1] < 1.0 and run.metrics.stopped_at_s is not None


def test_the_cyclic_path_never_calls_a_blocking_sdo_service(bus, monkeypatch):
    import canopen.sdo.client as client
    robot, plant = bus

    def refuse(*args, **kwargs):
        raise AssertionError("an SDO transfer in the 1 kHz loop")
    monkeypatch.setattr(client.SdoClient, "upload", refuse)
    monkeypatch.setattr(client.SdoClient, "download", refuse)
    step(plant, 20, velocity=0.001)
    assert robot.steps == 20


def test_a_run_on_the_virtual_bus_matches_the_in_process_run():
    """The same scenario through the CAN master and through the plant directly: the values cross the bus as
    integer counts (1 µm, 1 µm/s, 1 mN, 1 µrad), so the runs agree to within that quantisation's effect."""
    sc = load_scenario("single-slope", ["run.x_end=0.8"]).with_plant("hexapod")
    with hardware(f"canopen+virtual://eq-{uuid.uuid4().hex[:8]}") as make_plant:
        can = run_against(sc, make_plant)
    ref = run_scenario(sc)
    assert can.metrics.can["missed_cycles"] == 0 and can.metrics.can["legs_invalid"] == 0
    assert can.metrics.mode_changes == [] and can.metrics.stopped_at_s is None
    for leg, phases in ref.metrics.dev_f.items():
        for ph, v in phases.items():
            if v is not None:
                assert can.metrics.dev_f[leg][ph] == pytest.approx(v, rel=0.02, abs=0.05), (leg, ph)
    assert can.metrics.max_abs_roll_deg == pytest.approx(ref.metrics.max_abs_roll_deg, rel=0.02)


def test_a_real_bus_must_fit_its_cycle_into_the_period():
    with pytest.raises(ConfigError) as exc:
        c.check_bus_load(CFG, 1e-3)
    assert "control.period = 1 ms" in str(exc.value) and "allowed: period ≥ 2.65 ms" in str(exc.value)
    assert c.check_bus_load(CFG, 5e-3) < 1.0
    assert c.check_bus_load(CFG.replace(allow_overload=True), 1e-3) > 1.0


def test_bad_configuration_and_urls_are_refused_by_name(tmp_path):
    bad = tmp_path / "can.yaml"
    bad.write_text("heartbeat_ms: 50\nheartbeat_timeout_ms: 20\n")
    with pytest.raises(ConfigError, match="heartbeat_timeout_ms = 20 must exceed heartbeat_ms = 50"):
        c.load_config(bad)
    bad.write_text("units: {velocity: -1}\n")
    with pytest.raises(ConfigError, match="hw-config.units.velocity"):
        c.load_config(bad)
    bad.write_text("leg_node_ids: [1, 2, 3, 4, 5, 16]\n")
    with pytest.raises(ConfigError, match="distinct"):
        c.load_config(bad)
    with pytest.raises(ConfigError, match="canopen://CHANNEL"):
        parse_url("canopen://")
    with pytest.raises(ConfigError, match="cannot open CAN channel"):
        CanopenPlant(resolve(SC), CFG, "vtfic-no-such-can", "socketcan")
