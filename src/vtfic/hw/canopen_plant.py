"""The host's side of CANopen as a plant: ``--plant hw --hw canopen://CHANNEL`` or ``canopen+virtual://CHANNEL``.

`CanopenPlant` is the CANopen master of the six leg drives and the IMU (`vtfic.hw.cia402`)
behind the plant protocol, so the one runner, the controller and the supervisor drive it as any plant.

Set-up (`CanopenPlant.reset`; blocking SDO and NMT services are allowed here and only here):
1. every node to PRE-OPERATIONAL; on each drive by SDO: CSV mode (0x6060 = 9), the quick-stop option
   (0x605A), the heartbeat consumer of the host (0x1016) and the producer time (0x1017);
2. the PDO mappings written by SDO (RPDO1, TPDO1, TPDO2; the IMU's four TPDOs), all synchronous;
3. NMT start; the host's heartbeat producer starts;
4. the enable sequence (shutdown → switch on → enable operation), one step per SYNC, driven by the
   same cyclic state machine as the run, until every drive reports OPERATION ENABLED.

Each control period (`CanopenPlant.step`, which never calls a blocking helper): each drive's
RPDO1 (controlword and target velocity) is sent, then SYNC; the drives' and the IMU's TPDOs are
awaited until the period's deadline.  A leg whose drive is not OPERATION ENABLED (quick stop, fault),
whose TPDOs did not arrive, or whose heartbeat is older than ``heartbeat_timeout_ms`` reports a NaN
force: the supervisor rejects it and, after ``hold_cycles``, holds the leg.  A period in which nothing
arrived repeats the last measurement with its old time stamp (a stale sample, as over UDP).  EMCY
frames set the leg's fault bits (the last error code per leg in ``metrics.json`` → ``can``).
``Command.stop`` sends quick stop to every drive.  A drive in FAULT stays there until
`CanopenPlant.fault_reset`.

A frame that the canopen library cannot parse (an NMT command without its two bytes, a PDO shorter than
its mapping…) raises inside the bus's receive thread, and an exception there would end that thread: every
later frame would be lost.  So each frame's dispatch is guarded (`CanopenPlant._dispatch`): such a
frame is dropped and counted (``can.malformed_frames``, with the first error), as the wire's decoder
counts its rejections.  The fuzzer (``tests/fuzz/fuzz_wire.py canopen``) found this.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from typing import TYPE_CHECKING, cast
from urllib.parse import urlparse

import numpy as np

from ..interfaces import LEGS, Command, Measurement

try:  # the hw extra; without it, parse_url still answers and the plant says what to install
    from canopen.objectdictionary import ObjectDictionaryError
except ImportError:  # pragma: no cover

    class ObjectDictionaryError(Exception):  # type: ignore[no-redef]
        """Stands in for canopen's (never raised without it)."""


from ..validation import ConfigError
from . import cia402 as c
from .plant import HardwarePlant

if TYPE_CHECKING:
    from canopen.network import PeriodicMessageTask


def parse_url(url: str) -> tuple[str, str]:
    """(``canopen`` or ``canopen+virtual``, channel) of a ``--hw`` URL."""
    u = urlparse(url)
    if u.scheme not in ("canopen", "canopen+virtual") or not (u.netloc or u.path.strip("/")):
        raise ConfigError(
            f"--hw = {url!r}: a CANopen bus is canopen://CHANNEL (a real interface) or "
            "canopen+virtual://CHANNEL (python-can's virtual bus with simulated drives)"
        )
    return u.scheme, (u.netloc + u.path).strip("/")


class CanopenPlant(HardwarePlant):
    """The CANopen master as a plant (see the module docstring)."""

    def __init__(
        self, resolved, cfg: c.CanConfig, channel: str, interface: str, realtime: bool = False, deadline: float = 1.0
    ):
        import canopen

        super().__init__(resolved, realtime)
        self.cfg = cfg
        self.deadline = deadline  # [s] a period's TPDOs may take (not real time)
        self.network = canopen.Network()
        self.network.NOTIFIER_CYCLE = 0.05  # [s] the receive thread's poll: a quick disconnect
        try:
            self.network.connect(
                interface=interface, channel=channel, **({} if interface == "virtual" else {"bitrate": cfg.bitrate})
            )
        except Exception as exc:  # python-can raises its own errors and OSError by interface
            raise ConfigError(f"--hw: cannot open CAN channel {channel!r} on interface {interface!r}: {exc}") from None
        self.drives = [self.network.add_node(nid, c.leg_drive_od(nid, cfg)) for nid in cfg.leg_node_ids]
        self.imu = self.network.add_node(cfg.imu_node_id, c.imu_od(cfg))
        self._cond = threading.Condition()
        self._fresh: set[tuple[int, int]] = set()
        self._imu_pdos = tuple(range(1, len(c.IMU_FIELDS) + 1))
        self._expected = {(j, k) for j in range(6) for k in (1, 2)} | {(6, k) for k in self._imu_pdos}
        self.heartbeat_seen = [time.monotonic()] * 7
        self.fault_codes = [0] * 6
        self.counters = {
            "sync": 0,
            "missed_cycles": 0,
            "emcy": 0,
            "heartbeat_losses": 0,
            "legs_invalid": 0,
            "malformed_frames": 0,
        }
        self.first_malformed: str | None = None
        self._good: dict[tuple[int, int], bytes] = {}  # each TPDO's last data of the right length
        self._notify = self.network.notify
        # replaced on purpose: the listener looks it up per frame
        self.network.notify = self._dispatch  # type: ignore[method-assign]  # on purpose
        self._lost = [False] * 7
        self._reset_requested = [False] * 6
        self._heartbeat_task: PeriodicMessageTask | None = None
        self._closed = False
        for j, node in enumerate(self.drives + [self.imu]):  # heartbeats and EMCY are watched from the start
            # mypy cannot infer a lambda with a default (j=j); both match their callback types (false positives)
            node.nmt.add_heartbeat_callback(lambda _s, j=j: self._heartbeat(j))  # type: ignore[misc]  # j=j
            if j < 6:
                node.emcy.add_callback(lambda entry, j=j: self._emcy(j, entry))  # type: ignore[misc]  # j=j

    def _dispatch(self, can_id: int, data: bytearray, timestamp: float) -> None:
        """One received frame to the library's subscribers; a frame they cannot parse is dropped and counted
        (module docstring)."""
        try:
            self._notify(can_id, data, timestamp)
        except Exception as exc:  # noqa: BLE001 - any parse error of a foreign frame, in the receive thread
            self.counters["malformed_frames"] += 1
            if self.first_malformed is None:
                self.first_malformed = f"id 0x{can_id:03X}, {len(data)} bytes: {type(exc).__name__}: {exc}"

    # -- set-up (blocking services allowed) ---------------------------------------------------------
    def _configure(self) -> None:
        cfg = self.cfg
        self.network.nmt.state = "PRE-OPERATIONAL"  # broadcast
        consumer = (cfg.master_node_id << 16) | cfg.heartbeat_timeout_ms
        for node in self.drives:
            node.sdo[c.MODES_OF_OPERATION].raw = c.CSV
            node.sdo[c.QUICK_STOP_OPTION].raw = cfg.quick_stop_option
            node.sdo[0x1016][1].raw = consumer
            node.sdo[0x1017].raw = cfg.heartbeat_ms
            for number, entries in ((1, (c.CONTROLWORD, c.TARGET_VELOCITY)),):
                self._map(node.rpdo[number], 0x200 + cast(int, node.id), entries)  # added with its id (__init__)
            self._map(node.tpdo[1], 0x180 + cast(int, node.id), (c.STATUSWORD, c.VELOCITY_ACTUAL))
            self._map(node.tpdo[2], 0x280 + cast(int, node.id), (c.POSITION_ACTUAL, cfg.force_object))
            if node.sdo[c.MODES_DISPLAY].raw != c.CSV:
                raise ConfigError(f"leg drive {node.id}: refused CSV mode (0x6061 = {node.sdo[c.MODES_DISPLAY].raw})")
        objs = cfg.imu_objects
        for k, pair in enumerate(c.IMU_FIELDS, start=1):
            self._map(
                self.imu.tpdo[k],
                0x80 + 0x100 * k + cast(int, self.imu.id),  # added with its id (__init__)
                tuple(getattr(objs, n) for n in pair),
            )
        for j, node in enumerate(self.drives):
            node.tpdo[1].add_callback(lambda m, j=j: self._arrived(j, 1, m))
            node.tpdo[2].add_callback(lambda m, j=j: self._arrived(j, 2, m))
        for k in self._imu_pdos:
            self.imu.tpdo[k].add_callback(lambda m, k=k: self._arrived(6, k, m))
        self.network.nmt.state = "OPERATIONAL"
        # canopen annotates data as bytes, but hands it to can.Message, which takes a list of ints too
        self._heartbeat_task = self.network.send_periodic(
            0x700 + cfg.master_node_id,
            [0x05],  # type: ignore[arg-type]  # the stub (above)
            cfg.heartbeat_ms / 1e3,
        )

    @staticmethod
    def _map(pdo, cob_id: int, indices: tuple[int, ...]) -> None:
        pdo.read()
        pdo.clear()
        for index in indices:
            pdo.add_variable(index)
        pdo.cob_id, pdo.trans_type, pdo.enabled = cob_id, 1, True
        pdo.save()

    def reset(self) -> Measurement:
        """The set-up of the module docstring (steps 1–4), then the first measurement; `ConfigError` when
        the drives do not all reach OPERATION ENABLED within 3 × ``state_timeout_s`` [s] or nothing came."""
        self._configure()
        end = time.monotonic() + self.cfg.state_timeout_s * 3
        while not all(self._state(j) == c.OPERATION_ENABLED for j in range(6)):
            if time.monotonic() > end:
                states = {LEGS[j]: self._state(j) for j in range(6)}
                raise ConfigError(
                    f"--hw: the leg drives did not reach OPERATION ENABLED within "
                    f"{3 * self.cfg.state_timeout_s:g} s: {states}"
                )
            self._cycle(np.zeros(6), stop=False)
        self._start_odometry()
        m = self._measurement()
        if m is None:
            raise ConfigError("--hw: no measurement from the drives after enabling them")
        self._meas = m
        return m

    # -- callbacks (the network's receive thread) ---------------------------------------------------
    def _arrived(self, node: int, pdo: int, pdo_map) -> None:
        """A TPDO came.  One whose length is not its mapping's is dropped and counted (``malformed_frames``),
        and the map gets back its last good data: its values must never fail to decode in the loop."""
        size, got = (pdo_map.length + 7) // 8, len(pdo_map.data)
        if got != size:
            pdo_map.data = bytearray(self._good.get((node, pdo), bytes(size)))
            self.counters["malformed_frames"] += 1
            if self.first_malformed is None:
                self.first_malformed = f"TPDO{pdo} of node {node}: {got} bytes, mapped {size}"
            return
        self._good[(node, pdo)] = bytes(pdo_map.data)
        with self._cond:
            self._fresh.add((node, pdo))
            if self._fresh >= self._expected:
                self._cond.notify_all()

    def _heartbeat(self, node: int) -> None:
        self.heartbeat_seen[node] = time.monotonic()

    def _emcy(self, leg: int, entry) -> None:
        if entry.code:
            self.fault_codes[leg] = entry.code
            self.counters["emcy"] += 1

    # -- the cyclic path (non-blocking services only) -----------------------------------------------
    def _state(self, leg: int) -> str:
        tp = self.drives[leg].tpdo[1]
        try:
            return c.state_of(int(tp["Statusword"].raw)) if tp.is_received else c.NOT_READY
        except (ObjectDictionaryError, struct.error, ValueError):  # see _measurement
            return c.FAULT

    def _controlword(self, leg: int, stop: bool) -> int:
        """The next controlword of a leg's drive: the enable sequence, quick stop, or a requested fault reset."""
        state = self._state(leg)
        if state == c.FAULT:
            if self._reset_requested[leg]:
                self._reset_requested[leg] = False
                self.fault_codes[leg] = 0
                return c.CW_FAULT_RESET
            return c.CW_DISABLE_VOLTAGE
        if stop:
            return c.CW_QUICK_STOP
        return {
            c.SWITCH_ON_DISABLED: c.CW_SHUTDOWN,
            c.NOT_READY: c.CW_SHUTDOWN,
            c.READY_TO_SWITCH_ON: c.CW_SWITCH_ON,
            c.SWITCHED_ON: c.CW_ENABLE_OPERATION,
            c.OPERATION_ENABLED: c.CW_ENABLE_OPERATION,
            c.QUICK_STOP_ACTIVE: c.CW_QUICK_STOP,
        }.get(state, c.CW_DISABLE_VOLTAGE)

    def _cycle(self, velocity: np.ndarray, stop: bool, end: float | None = None) -> bool:
        """RPDOs, SYNC, and the wait for every TPDO until ``end``; whether all arrived."""
        unit = self.cfg.units.velocity
        for j, node in enumerate(self.drives):
            rp = node.rpdo[1]
            rp["Controlword"].raw = self._controlword(j, stop)
            rp["Target velocity"].raw = c.counts(float(velocity[j]), unit)
            rp.transmit()
        with self._cond:
            self._fresh.clear()
        self.network.sync.transmit()
        self.counters["sync"] += 1
        end = time.monotonic() + self.deadline if end is None else end
        with self._cond:
            return self._cond.wait_for(lambda: self._fresh >= self._expected, max(0.0, end - time.monotonic()))

    def fault_reset(self, leg: int) -> None:
        """Ask for a fault reset of a leg's drive at the next cycle; the enable sequence follows by itself."""
        self._reset_requested[leg] = True

    def _measurement(self) -> Measurement | None:
        """This cycle's measurement, or None (a stale sample) when none came or a map could not be decoded
        (a malformed TPDO read in the instant before `_arrived` restored it)."""
        try:
            return self._decode_measurement()
        except (ObjectDictionaryError, struct.error, ValueError):
            self.counters["malformed_frames"] += 1
            return None

    def _decode_measurement(self) -> Measurement | None:
        now = time.monotonic()
        with self._cond:
            fresh = set(self._fresh)
        if not fresh:
            return None
        u = self.cfg.units
        timeout = self.cfg.heartbeat_timeout_ms / 1e3
        force, height, velocity = np.empty(6), np.empty(6), np.empty(6)
        for j, node in enumerate(self.drives):
            t1, t2 = node.tpdo[1], node.tpdo[2]
            lost = now - self.heartbeat_seen[j] > timeout
            if lost and not self._lost[j]:
                self.counters["heartbeat_losses"] += 1
            self._lost[j] = lost
            valid = (j, 1) in fresh and (j, 2) in fresh and not lost and self._state(j) == c.OPERATION_ENABLED
            velocity[j] = int(t1["Velocity actual value"].raw) * u.velocity
            height[j] = int(t2["Position actual value"].raw) * u.position
            force[j] = int(t2["Foot force"].raw) * u.force if valid else math.nan
            self.counters["legs_invalid"] += int(not valid)
        imu = {name: int(self.imu.tpdo[k][name].raw) for k, pair in enumerate(c.IMU_FIELDS, start=1) for name in pair}
        imu_ok = all((6, k) in fresh for k in self._imu_pdos) and now - self.heartbeat_seen[6] <= timeout
        nan = math.nan
        f = np.array([imu[n] * u.acceleration for n in c.ACCELEROMETER]) if imu_ok else None
        return Measurement(
            force=force,
            foot_height=height,
            foot_velocity=velocity,
            speed=imu["speed"] * u.speed if imu_ok else nan,
            time=self.t,
            body_height=imu["height"] * u.length if imu_ok else nan,
            pitch=imu["pitch"] * u.angle if imu_ok else nan,
            roll=imu["roll"] * u.angle if imu_ok else nan,
            pitch_rate=imu["pitch_rate"] * u.rate if imu_ok else nan,
            roll_rate=imu["roll_rate"] * u.rate if imu_ok else nan,
            specific_force=f,
        )

    def step(self, command: Command, period: float) -> Measurement:
        """One control period of ``period`` [s]: each drive's RPDO1 (its controlword, the quick stop on the
        controller's or the operator's stop, and the commanded foot velocity [m/s]), SYNC, and the wait for every
        TPDO until `answer_due` (else ``deadline`` [s] after the SYNC).
        When not all of them arrived (or a map could not be decoded), the last measurement again with its old
        time stamp (``missed_cycles``)."""
        end = self.answer_due(period)
        stop = self.stop_commanded(bool(command.stop))
        complete = self._cycle(np.asarray(command.velocity, float).reshape(6), stop, end)
        self.steps += 1
        self.t = self.steps * period
        m = self._measurement() if complete else None
        self.hold_stop(stop, m is not None)  # a dead bus: the stop is held, then the run ends
        if self.pacer is not None:
            if m is None:
                self.pacer.missed += 1
            self.pacer.returned()
        if m is None:  # nothing whole arrived: the last measurement again, with its old time stamp
            self.counters["missed_cycles"] += 1
            return cast(Measurement, self._meas)  # set by reset(), which comes first (the plant protocol)
        self._advance_odometry(m, period)
        self._meas = m
        return m

    def extra_metrics(self) -> dict:
        """The ``can`` block (the counters, the first malformed frame, each leg's last EMCY code and CiA 402
        state) and the ``timing`` block (`Pacer.timing`, or only
        ``realtime: false`` when not in real time)."""
        timing = self.pacer.timing() if self.pacer is not None else {"realtime": False}
        states = {LEGS[j]: self._state(j) for j in range(6)}
        return {
            "can": {
                **self.counters,
                "first_malformed": self.first_malformed,
                "fault_codes": dict(zip(LEGS, self.fault_codes)),
                "states": states,
            },
            "timing": timing,
        }

    def close(self) -> None:
        """One last cycle of quick stop to every drive (the legs hold), then the host's heartbeat stops and
        the bus closes.  A host that dies without this is caught by each drive's heartbeat consumer."""
        if self._closed:
            return
        self._closed = True
        try:
            self._cycle(np.zeros(6), stop=True, end=time.monotonic() + 0.05)
        finally:
            if self._heartbeat_task is not None:
                self._heartbeat_task.stop()
                self._heartbeat_task = None
            if self.pacer is not None:
                self.pacer.close()
            self.network.disconnect()
