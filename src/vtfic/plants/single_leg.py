"""Single-leg plant: a body moving forward at v0, fixed in height, one wheel on soft terrain.

Foot (wheel hub) height X^a [m], Z up.  The foot follows the commanded leg
motion through an actuator model:

* ``ideal`` — the foot velocity ramps linearly over each control period to the
  commanded velocity (constant acceleration within the period), so the foot's
  acceleration at a sample is that of the period just ended;
* ``servo`` — a second-order position servo, ``Ẍ = ω²(X^c − X) + 2ζω(Ẋ^c − Ẋ)`` with
  ω = 2π·bandwidth, tracking the command interpolated over the period, with a
  velocity limit and stroke end stops (leg length between ``stroke``).

Contact with the terrain under the foot (δ = X^e − X^a > 0 in contact, eq. 2):

* ``P1`` — ``F^e = m^e(Ẍ^e − Ẍ^a) + b^e(Ẋ^e − Ẋ^a) + k^e·δ`` (the paper's model);
* ``P2`` — Kelvin–Voigt ``F^e = b^e(Ẋ^e − Ẋ^a) + k^e·δ``;

unilateral: F^e = 0 out of contact and F^e ≥ 0 always.  Ẋ^e = h'(x)·v0 and
Ẍ^e = h''(x)·v0² at the foot's x.  The plant integrates on ``dt`` (a whole
fraction of the control period).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..interfaces import Command, Measurement
from ..terrain import Profile
from .base import STOP_DECELERATION, PlantBase, PlantFaults, substeps

if TYPE_CHECKING:
    from ..terrain.field import TrackProfile


class SingleLegPlant(PlantBase):
    """The single-leg plant (module docstring) moving at ``speed`` [m/s] over ``terrain``: ``contact_model`` ``"P1"``
    (else P2) with m^e [kg], b^e [N·s/m], k^e [N/m] (eq. 2), step ``dt`` [s], ``actuator`` ``"ideal"`` or else the
    servo (``bandwidth_hz`` [Hz], ``damping_ratio`` [-], ``velocity_limit`` [m/s], leg-length ``stroke`` (min, max)
    [m] below the body at ``body_height`` [m]).  It starts at ``x_start`` [m] at the static deflection that carries
    ``initial_force`` [N]."""

    leg_names = ("RM",)

    def __init__(
        self,
        terrain: Profile | TrackProfile,
        speed: float,
        *,
        contact_model: str = "P1",
        m_e: float = 66.7,
        b_e: float = 4000.0,
        k_e: float = 5000.0,
        dt: float = 2.5e-4,
        x_start: float = 0.0,
        actuator: str = "ideal",
        bandwidth_hz: float = 20.0,
        damping_ratio: float = 0.9,
        velocity_limit: float = 1.0,
        body_height: float = 0.8,
        stroke: tuple[float, float] = (0.4, 1.2),
        initial_force: float = 600.0,
    ):
        self.terrain, self.nominal_speed = terrain, float(speed)
        self.contact_model = contact_model
        self.m_e, self.b_e, self.k_e = m_e, b_e, k_e
        self.dt = dt
        self.x_start = x_start
        self.actuator = actuator
        self.omega = 2 * math.pi * bandwidth_hz
        self.zeta = damping_ratio
        self.velocity_limit = velocity_limit
        self.body_height = body_height
        self.stroke = stroke  # leg length range [m]: foot height in [body − max, body − min]
        self.initial_force = initial_force
        self.reset()

    # -- state -----------------------------------------------------------
    def reset(self) -> Measurement:
        """Back to t = 0 at ``x_start`` and v0, faults cleared, the foot at rest at the static deflection
        initial_force/k^e [m] below the terrain.  Returns the first measurement."""
        self.t = 0.0
        self.speed = self.nominal_speed
        self.xb = self.x_start
        self.faults = PlantFaults(1)
        x = self.x_start
        h = float(self.terrain.height(np.array(x)))
        # start at the static deflection that carries initial_force
        self.z = h - self.initial_force / self.k_e
        self.zd = 0.0
        self.zdd = 0.0
        self.cmd_pos = self.z
        self.stroke_hits = 0
        if self.preview_sensor is not None:
            self.preview_sensor.reset()
        self._force = self._contact_force(x, self.z, self.zd, self.zdd)
        return self._measurement()

    @property
    def x(self) -> float:
        """The foot's (the body's) x [m]."""
        return self.xb

    def _contact_force(self, x: float, z: float, zd: float, zdd: float) -> float:
        xs = np.array(x)
        h = float(self.terrain.height(xs))
        delta = h - z
        if delta <= 0.0 or self.faults.no_contact[0]:
            return 0.0
        hd = float(self.terrain.slope(xs)) * self.speed
        f = self.k_e * delta + self.b_e * (hd - zd)
        if self.contact_model == "P1":
            hdd = float(self.terrain.curvature(xs)) * self.speed**2
            f += self.m_e * (hdd - zdd)
        return max(f, 0.0)

    def _measurement(self) -> Measurement:
        x = np.array(self.x)
        return Measurement(
            force=np.array([self._force]),
            foot_height=np.array([self.z]),
            foot_velocity=np.array([self.zd]),
            speed=self.speed,
            time=self.t,
            terrain_slope=np.array([float(self.terrain.slope(x))]),
            scans=self._scans(self.t, np.array([self.xb, 0.0, self.body_height]), 0.0, 0.0, self.speed),
        )

    def signals(self) -> dict:
        """Plant-side values to log, each ``(1,)``: foot x [m], the true terrain height under the foot [m] and the
        foot height X^a [m]."""
        x = np.array(self.x)
        return {
            "foot_x": np.array([self.x]),
            "terrain_height": np.array([float(self.terrain.height(x))]),
            "foot_height": np.array([self.z]),
        }

    # -- dynamics --------------------------------------------------------
    def _advance(self, n: int, dt: float, stop: bool) -> None:
        """Forward motion over the period (a stop decelerates at STOP_DECELERATION)."""
        for _ in range(n):
            if stop:
                self.speed = max(0.0, self.speed - STOP_DECELERATION * dt)
            self.xb += self.speed * dt
            self.t += dt

    def step(self, command: Command, period: float) -> Measurement:
        """One control ``period`` [s]: the body moves forward (decelerating on ``command.stop``), then the foot
        follows the command over the period's ``dt`` steps (the ideal ramp to the commanded velocity, or the servo
        tracking the position command interpolated over the period, with its velocity limit and end stops).  The
        contact force (eq. 2) is evaluated at the period's end; returns the measurement."""
        n = substeps(period, self.dt)
        dt = self.dt
        v_cmd = float(np.asarray(command.velocity).reshape(-1)[0])
        p_cmd = float(np.asarray(command.position).reshape(-1)[0])
        lo = self.body_height - self.stroke[1]
        hi = self.body_height - self.stroke[0]
        flt = self.faults
        if flt.stuck[0]:
            v_cmd, p_cmd = 0.0, self.z
        v_cmd = float(np.clip(v_cmd, -flt.velocity_limit[0], flt.velocity_limit[0]))
        self._advance(n, dt, bool(command.stop))
        if self.actuator == "ideal":
            acc = (v_cmd - self.zd) / period
            for _ in range(n):
                self.z += self.zd * dt + 0.5 * acc * dt * dt
                self.zd += acc * dt
            self.zd = v_cmd  # remove round-off: the ramp ends exactly at the command
            self.zdd = acc
        else:
            p0 = self.cmd_pos
            w, zeta, vlim = self.omega, self.zeta, self.velocity_limit
            for i in range(1, n + 1):
                ref = p0 + (p_cmd - p0) * i / n
                acc = w * w * (ref - self.z) + 2 * zeta * w * (v_cmd - self.zd)
                zd = min(max(self.zd + acc * dt, -vlim), vlim)
                z = self.z + zd * dt
                if z < lo or z > hi:
                    z = min(max(z, lo), hi)
                    zd = 0.0
                    self.stroke_hits += 1
                self.zdd = (zd - self.zd) / dt
                self.z, self.zd = z, zd
        self.cmd_pos = p_cmd
        self._force = self._contact_force(self.x, self.z, self.zd, self.zdd)
        return self._measurement()
