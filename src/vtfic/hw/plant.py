"""What every plant on real or fake hardware shares: the host's own view of where the robot is.

The hardware reports forces, the feet under the hips and the body's attitude, height and speed; the
runner's logs also want each foot's x and the terrain under it, which only the host can know, from
odometry (the speed integrated) and the scenario's terrain.

It also ends a run whose link is lost (`HardwarePlant.hold_stop`): once the supervisor has stopped
the robot and no measurement comes, the host holds the stop for ``linger`` seconds (default
`STOP_LINGER_S`), then says why in ``ended``; the runner ends the run there and the run directory
records the stop.

An operator's Ctrl-C stops the robot the same way (`operator_stop`): the first commands the quick
stop to every leg, holds it for ``linger`` and ends the run, recorded as stopped; a second one is
honoured at once (``KeyboardInterrupt``: the plant closes, which stops the robot and says goodbye).
"""

from __future__ import annotations

import math
import signal
import sys
import threading
import time
from contextlib import contextmanager
from typing import cast

from ..interfaces import LEGS, Measurement, leg_positions
from ..plants.base import PlantBase, PlantFaults
from ..terrain.field import LegSampler
from .realtime import Pacer

STOP_LINGER_S = 0.5  # [s] a lost link's stop is held this long (wall clock), then the run ends
ANSWER_WITHIN = 0.8  # real time: the robot's answer is due within this fraction of the period
SILENT_WAIT_S = 0.005  # [s] not real time: the wait for a measurement once the robot has missed a whole deadline


class HardwarePlant(PlantBase):
    """Base of `HostPlant` and `CanopenPlant`."""

    leg_names = LEGS

    def __init__(self, resolved, realtime: bool = False):
        self.resolved = resolved
        self.period = self.dt = resolved.params.period  # one exchange per control period
        self.pacer = None
        if realtime:  # each period starts on the clock; its measurement must arrive before the next one
            self.pacer = Pacer(self.period)
        sc = resolved.scenario
        self.k_e = resolved.k_e
        self.px, self.py = leg_positions(sc.plant.spacing)
        self.sampler = LegSampler(resolved.terrain, self.py)
        self.faults = PlantFaults(6)
        self.stroke_hits = 0
        self.t = 0.0
        self._meas: Measurement | None = None
        self.linger = STOP_LINGER_S
        self.silent = 0  # control periods without a measurement, in a row
        self.ended: dict | None = None  # why the run ends early (the runner reads it), or None
        self._stop_wall: float | None = None
        self._stop_t = 0.0
        self.interrupted: tuple[float, float] | None = None  # an operator's stop: (wall clock, host time)
        self.announce = False  # say on stderr, after the first exchange, that the run is live (operator_stop)

    def interrupt(self) -> None:
        """The operator's stop (the first Ctrl-C): every leg quick-stops from the next period on."""
        if self.interrupted is None:
            self.interrupted = (time.monotonic(), self.t)

    def stop_commanded(self, stop: bool) -> bool:
        """Whether this period's command is the quick stop: the controller's, or the operator's."""
        return stop or self.interrupted is not None

    def hold_stop(self, stop: bool, fresh: bool) -> None:
        """After one exchange: whether the host commanded the stop and a fresh measurement came.  A stop held
        ``linger`` seconds with the link silent throughout ends the run (``ended``: the reason and the host's
        time of the stop [s])."""
        self.silent = 0 if fresh else self.silent + 1
        if self.announce:
            self.announce = False
            print(
                "the hardware run is live: Ctrl-C stops the robot, a second Ctrl-C quits at once",
                file=sys.stderr,
                flush=True,
            )
        if self.interrupted is not None:
            wall, t = self.interrupted
            if time.monotonic() - wall >= self.linger:
                self.ended = {
                    "reason": f"operator stop (Ctrl-C): every leg quick-stopped, held {self.linger:g} s",
                    "time_s": t,
                }
            return
        if not (stop and self.silent):
            self._stop_wall = None
            return
        now = time.monotonic()
        if self._stop_wall is None:
            self._stop_wall, self._stop_t = now, self.t
        elif now - self._stop_wall >= self.linger:
            self.ended = {
                "reason": f"link lost: no measurement for {self.silent} periods; the robot's stop was "
                f"held {self.linger:g} s",
                "time_s": self._stop_t,
            }

    def answer_due(self, period: float) -> float | None:
        """When this period's measurement is due (``time.monotonic()``), or None for the plant's own deadline.
        Real time: the period starts on the clock (the pacer waits for it) and the answer is due within
        `ANSWER_WITHIN` of it.  Otherwise, once the robot has been silent for a whole deadline it is
        gone: `SILENT_WAIT_S`, so that the supervisor's stop and the linger come in seconds, not minutes."""
        if self.pacer is not None:
            return self.pacer.wait() + ANSWER_WITHIN * period
        if self.silent:
            return time.monotonic() + SILENT_WAIT_S
        return None

    def _start_odometry(self) -> None:
        self.t, self.xb, self.steps = 0.0, self.resolved.scenario.run.x_start, 0

    def _advance_odometry(self, m: Measurement, period: float) -> None:
        """The body's x from the reported speed (trapezoid: exact at constant speed)."""
        # self._meas: set by reset(), which comes first (the plant protocol)
        if math.isfinite(m.speed) and math.isfinite(cast(Measurement, self._meas).speed):
            self.xb += 0.5 * (cast(Measurement, self._meas).speed + m.speed) * period

    def signals(self) -> dict:
        """The host's view for the logs, per leg (6,) unless noted: foot x [m] from odometry, the terrain height
        under it [m], the foot's height in the world from the last measurement (body height, attitude and the foot
        in the leg frame) [m], and the body's height [m], pitch and roll [rad] (scalars)."""
        m = cast(Measurement, self._meas)  # set by reset(), which comes first (the plant protocol)
        foot_x = self.xb + self.px
        h, _, _ = self.sampler.sample(foot_x)
        # the hardware always reports the body's attitude (HostPlant, CanopenPlant: a float, NaN when missing)
        world = (
            m.body_height
            + self.px * math.sin(cast(float, m.pitch))
            + self.py * math.sin(cast(float, m.roll))
            + m.foot_height
        )
        return {
            "foot_x": foot_x,
            "terrain_height": h,
            "foot_height": world,
            "body_height": m.body_height,
            "pitch": m.pitch,
            "roll": m.roll,
        }


@contextmanager
def operator_stop(plant: HardwarePlant):
    """Ctrl-C during a hardware run (module docstring): the first calls ``plant.interrupt()`` and says so on
    stderr; a second raises ``KeyboardInterrupt`` at once.  Only in the main thread (where signals arrive)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_sigint(_signum, _frame) -> None:
        if plant.interrupted is not None:
            raise KeyboardInterrupt
        plant.interrupt()
        print(
            f"stopping the robot (every leg quick-stops, held {plant.linger:g} s); Ctrl-C again to quit at once",
            file=sys.stderr,
            flush=True,
        )

    previous = signal.signal(signal.SIGINT, on_sigint)
    plant.announce = True
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
