"""Simulated CiA 402 leg drives and an IMU node on a CAN bus, with the robot's plant behind them.

`VirtualRobot` puts six `SimulatedDrive` (canopen ``LocalNode`` s with the object
dictionary of `vtfic.hw.cia402.leg_drive_od`) and an IMU node on a bus (python-can's ``virtual``
interface for ``--hw canopen+virtual://CHANNEL``, in the host's process) and runs a scenario's six-leg
plant.  Each SYNC advances the plant one control period with every drive's target velocity, then every
node sends its synchronous TPDOs.  Until all six drives have been enabled for the first time the robot
stands as reset (time does not pass): the set-up's SYNCs do not move it, so a run starts at t = 0.

A drive follows the CiA 402 state machine on its controlword (by RPDO at each SYNC, or by SDO):
- only in OPERATION ENABLED with CSV (0x6060 = 9) does its leg follow the target velocity; in any
  other state the leg holds (velocity 0);
- quick stop (controlword 0x0002) holds the leg; with 0x605A in 5–8 it stays in QUICK STOP ACTIVE
  until "enable operation" or "disable voltage";
- a fault (`SimulatedDrive.inject_fault`) sends EMCY (0x80 + id) with its code, passes through
  FAULT REACTION ACTIVE to FAULT, and holds until a fault reset (rising edge of bit 7) takes it to
  SWITCH ON DISABLED;
- its heartbeat consumer (0x1016: the host's node id and time-out, written by the host at set-up)
  treats a silent host as a fault: EMCY 0x8130 and QUICK STOP ACTIVE, so the leg holds.
Every node produces its heartbeat (0x1017) from the start.

The scenario's actuator and sensor faults (``faults:``) act here as in the fake hardware: inside the
plant, and on the state the drives and the IMU send.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ..interfaces import Command, Measurement
from ..sim.scenario import build
from . import cia402 as c


class SimulatedDrive:
    """One leg drive on ``network`` (see the module docstring)."""

    def __init__(self, network, node_id: int, cfg: c.CanConfig):
        import canopen

        self.cfg = cfg
        self.node = canopen.LocalNode(node_id, c.leg_drive_od(node_id, cfg))
        network.add_node(self.node)
        self.node.add_write_callback(self._on_sdo_write)
        self.state = c.SWITCH_ON_DISABLED
        self.controlword = 0
        self.mode = 0
        self.velocity = 0.0  # [m/s] what the leg was last told to do
        self.fault_code = 0
        self.emcy_sent: list[int] = []
        self.master_seen: float | None = None
        self.consumer: tuple[int, float] | None = None  # (node id, time-out [s]) from 0x1016
        self.mapped = False
        self.node.nmt.state = "PRE-OPERATIONAL"  # boot-up; starts the heartbeat producer (0x1017)

    # -- the state machine --------------------------------------------------------------------------
    def apply(self, controlword: int) -> None:
        """One controlword, as CiA 402's device control: a transition of `state`."""
        rising_reset = controlword & 0x80 and not self.controlword & 0x80
        self.controlword = controlword
        cmd = c.command_of(controlword)
        s = self.state
        if s in (c.FAULT, c.FAULT_REACTION_ACTIVE):
            if rising_reset and s == c.FAULT:
                self.state, self.fault_code = c.SWITCH_ON_DISABLED, 0
            return
        if cmd == "disable voltage":
            self.state = c.SWITCH_ON_DISABLED
        elif cmd == "quick stop":
            self.state = (
                c.QUICK_STOP_ACTIVE if s == c.OPERATION_ENABLED or s == c.QUICK_STOP_ACTIVE else c.SWITCH_ON_DISABLED
            )
        elif cmd == "shutdown" and s in (
            c.SWITCH_ON_DISABLED,
            c.READY_TO_SWITCH_ON,
            c.SWITCHED_ON,
            c.OPERATION_ENABLED,
        ):
            self.state = c.READY_TO_SWITCH_ON
        elif cmd == "switch on" and s in (c.READY_TO_SWITCH_ON, c.SWITCHED_ON, c.OPERATION_ENABLED):
            self.state = c.SWITCHED_ON
        elif cmd == "enable operation" and s in (c.READY_TO_SWITCH_ON, c.SWITCHED_ON, c.OPERATION_ENABLED):
            self.state = c.OPERATION_ENABLED if s != c.READY_TO_SWITCH_ON else c.SWITCHED_ON
        elif cmd == "enable operation" and s == c.QUICK_STOP_ACTIVE and 5 <= self._quick_stop_option() <= 8:
            self.state = c.OPERATION_ENABLED

    def inject_fault(self, code: int = c.EMCY_FOLLOWING_ERROR) -> None:
        """A drive fault: EMCY with ``code``, then FAULT REACTION ACTIVE → FAULT (at the next SYNC)."""
        if self.state in (c.FAULT, c.FAULT_REACTION_ACTIVE):
            return
        self.state, self.fault_code = c.FAULT_REACTION_ACTIVE, code
        self.node.emcy.send(code, 0x01)  # error register bit 0: generic error
        self.emcy_sent.append(code)

    def _quick_stop_option(self) -> int:
        return int.from_bytes(self.node.get_data(c.QUICK_STOP_OPTION, 0), "little", signed=True)

    def statusword(self) -> int:
        """The CiA 402 statusword (0x6041) of `state`, with bit 9 (remote) set."""
        return c.STATUS[self.state][1] | 0x0200  # bit 9: remote (controlled over the bus)

    def _on_sdo_write(self, index: int, subindex: int, od, data: bytes) -> None:
        if index == c.CONTROLWORD:
            self.apply(int.from_bytes(data, "little"))
        elif index == c.MODES_OF_OPERATION:
            self.mode = int.from_bytes(data, "little", signed=True)
            self.node.set_data(c.MODES_DISPLAY, 0, data)
        elif index == 0x1016 and subindex == 1:
            value = int.from_bytes(data, "little")
            self.consumer = ((value >> 16) & 0x7F, (value & 0xFFFF) / 1e3) if value & 0xFFFF else None

    # -- each SYNC ----------------------------------------------------------------------------------
    def on_sync(self, now: float) -> float:
        """Apply this cycle's RPDO, watch the host's heartbeat; the leg's velocity [m/s] for the plant."""
        node = self.node
        if not self.mapped and node.nmt.state == "OPERATIONAL":
            node.rpdo.read()  # the mapping the host wrote by SDO (local: no bus traffic)
            node.tpdo.read()
            self.mapped = True
        if self.state == c.FAULT_REACTION_ACTIVE:
            self.state = c.FAULT
        rp = node.rpdo[1] if self.mapped else None
        if rp is not None and rp.is_received:
            self.apply(int(rp["Controlword"].raw))
        if self.consumer is not None and self.master_seen is not None and now - self.master_seen > self.consumer[1]:
            if self.state == c.OPERATION_ENABLED:
                self.state = c.QUICK_STOP_ACTIVE
                node.emcy.send(c.EMCY_HEARTBEAT, 0x10)  # error register bit 4: communication
                self.emcy_sent.append(c.EMCY_HEARTBEAT)
        if self.state != c.OPERATION_ENABLED or self.mode != c.CSV or rp is None or not rp.is_received:
            self.velocity = 0.0  # the leg holds
        else:
            self.velocity = int(rp["Target velocity"].raw) * self.cfg.units.velocity
        return self.velocity

    def send_state(self, foot_height: float, foot_velocity: float, force: float) -> None:
        """Transmit TPDO1 (statusword, velocity actual value) and TPDO2 (position actual value, foot force) of a
        foot height [m], velocity [m/s] and force [N] in the drive's units (`Units`);
        nothing before the host's mapping has been read."""
        if not self.mapped:
            return
        u = self.cfg.units
        t1, t2 = self.node.tpdo[1], self.node.tpdo[2]
        t1["Statusword"].raw = self.statusword()
        t1["Velocity actual value"].raw = c.counts(foot_velocity, u.velocity)
        t2["Position actual value"].raw = c.counts(foot_height, u.position)
        t2["Foot force"].raw = c.counts(force, u.force)
        t1.transmit()
        t2.transmit()


class VirtualRobot:
    """Six simulated leg drives, an IMU node and a scenario's plant on one bus (module docstring)."""

    def __init__(self, scenario, cfg: c.CanConfig, channel: str, interface: str = "virtual"):
        import canopen

        built = build(scenario)
        if len(built.plant.leg_names) != 6:
            raise ValueError(f"the virtual robot is a six-leg plant, not {scenario.plant.kind!r}")
        self.plant, self.cfg = built.plant, cfg
        self.injector = built.faults  # the scenario's faults, injected here as the fake hardware does
        self.period = built.resolved.params.period
        self.network = canopen.Network()
        self.network.NOTIFIER_CYCLE = 0.05  # [s] the receive thread's poll: a quick disconnect
        self.network.connect(interface=interface, channel=channel, receive_own_messages=False)
        self.drives = [SimulatedDrive(self.network, nid, cfg) for nid in cfg.leg_node_ids]
        self.imu = canopen.LocalNode(cfg.imu_node_id, c.imu_od(cfg))
        self.network.add_node(self.imu)
        self.imu.nmt.state = "PRE-OPERATIONAL"
        self.imu_mapped = False
        self._lock = threading.Lock()
        self.started = False  # all six drives enabled once: the plant's clock runs
        self.steps = 0
        self.measurement: Measurement = self.plant.reset()
        self.plant.step(Command(np.zeros(6), np.zeros(6), np.zeros(6)), self.period)  # load the kernels
        self.measurement = self.plant.reset()
        self.network.subscribe(0x80, self._on_sync)
        self.network.subscribe(0x700 + cfg.master_node_id, self._on_master_heartbeat)

    def _on_master_heartbeat(self, can_id, data, timestamp) -> None:
        now = time.monotonic()
        for d in self.drives:
            d.master_seen = now

    def _on_sync(self, can_id, data, timestamp) -> None:
        with self._lock:
            now = time.monotonic()
            velocity = np.array([d.on_sync(now) for d in self.drives])
            if self.started:
                held = np.array([d.state != c.OPERATION_ENABLED for d in self.drives])
                if self.injector is not None:
                    self.injector.apply_plant(self.steps * self.period, self.plant)
                m = self.plant.step(
                    Command(velocity=velocity, position=np.zeros(6), acceleration=np.zeros(6), stop=bool(held.all())),
                    self.period,
                )
                self.measurement = m if self.injector is None else self.injector.measure(m)
                self.steps += 1
            elif all(d.state == c.OPERATION_ENABLED for d in self.drives):
                self.started = True  # from the next SYNC on: this one's state is still the reset one
            m = self.measurement
            for j, d in enumerate(self.drives):
                d.send_state(float(m.foot_height[j]), float(m.foot_velocity[j]), float(m.force[j]))
            self._send_imu(m)

    def _send_imu(self, m: Measurement) -> None:
        imu = self.imu
        if not self.imu_mapped:
            if imu.nmt.state != "OPERATIONAL":
                return
            imu.tpdo.read()
            self.imu_mapped = True
        u = self.cfg.units
        f = np.full(3, np.nan) if m.specific_force is None else np.reshape(m.specific_force, 3)
        values = {
            "roll": (m.roll, u.angle),
            "pitch": (m.pitch, u.angle),
            "roll_rate": (m.roll_rate, u.rate),
            "pitch_rate": (m.pitch_rate, u.rate),
            "height": (m.body_height, u.length),
            "speed": (m.speed, u.speed),
            "f_x": (f[0], u.acceleration),
            "f_y": (f[1], u.acceleration),
            "f_z": (f[2], u.acceleration),
        }
        for k, group in enumerate(c.IMU_FIELDS, start=1):
            tp = imu.tpdo[k]
            for name in group:
                value, unit = values[name]
                tp[name].raw = c.counts(float(value or 0.0), unit, c.IMU_BITS.get(name, 32))
            tp.transmit()

    def close(self) -> None:
        """Stop every node's heartbeat producer and disconnect from the bus."""
        for node in [d.node for d in self.drives] + [self.imu]:
            node.nmt.stop_heartbeat()
        self.network.disconnect()
