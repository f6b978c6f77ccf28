"""Six-leg reduced-order plant: a rigid body with heave, pitch and roll on six wheeled legs.

The body moves forward at v0 (x_body = x_start + v0·t) and has small-angle
dynamics (docs/equations.md §3)::

    m·z̈ = Σ F_i − m·g,   I_pitch·β̈ = Σ x_i·F_i,   I_roll·α̈ = Σ y_i·F_i

(x forward, y left, β nose-up, α left-up).  Leg i sits at (x_i, y_i) on the
hexagon (`vtfic.interfaces.leg_positions`).  Each leg is a vertical actuator: its
foot position relative to the hip, u_i (Z up, u = −leg length), follows the
commanded velocity through a first-order lag of ``bandwidth_hz`` (None: ideal,
the velocity ramps to the command within a period as on the single leg), with a
velocity limit and stroke end stops.  The wheel's lowest point is the foot:

    X^a_i = z + x_i·sinβ + y_i·sinα + u_i − r_wheel.

Contact: unilateral spring-damper ``F_i = k^e·δ_i + b^e·(ḣ_i − Ẋ^a_i)``, δ_i = h(x_i, y_i) − X^a_i,
F_i ≥ 0, 0 when δ_i ≤ 0 — no m^e term, the body mass is explicit.  k^e and b^e are taken
as given: a scenario resolves a terrain's soft ``ground`` into them (``sim.scenario.resolve``).
Semi-implicit Euler on ``dt``.

Measurements: force F_i, foot_height = u_i − r (relative to the hip plane),
foot_velocity = u̇_i, body_height z, pitch β, roll α (and their rates), an ideal
accelerometer's specific force (0, 0, z̈ + g = Σ F_i / m) (the body equation itself:
on this plant the heave residual of `vtfic.control.redundancy` is exactly the
sensor error), the terrain slope under each foot (oracle only).
"""

from __future__ import annotations

import math

import numpy as np

from ..interfaces import GRAVITY, LEGS, Command, Measurement, leg_positions
from ..terrain.field import LegSampler, TrackTerrain
from .base import STOP_DECELERATION, PlantBase, PlantFaults, substeps


class HexapodPlant(PlantBase):
    """The six-leg reduced-order plant (module docstring) moving at ``speed`` [m/s] over ``terrain``: body ``mass``
    [kg], roll and pitch inertias [kg·m²], hexagon ``spacing`` [m], ``wheel_radius`` [m], ground ``k_e`` [N/m] and
    ``b_e`` [N·s/m], step ``dt`` [s], actuator lag ``bandwidth_hz`` [Hz] (None: ideal), ``velocity_limit`` [m/s],
    leg-length ``stroke`` (min, max) [m] and nominal ``leg_length`` [m].  It starts at ``x_start`` [m], each leg
    carrying ``initial_force`` [N] (None: m·g/6), at ``initial_attitude`` (roll, pitch) [rad]."""

    leg_names = LEGS

    def __init__(
        self,
        terrain: TrackTerrain,
        speed: float,
        *,
        mass: float = 400.0,
        inertia_roll: float = 70.0,
        inertia_pitch: float = 125.0,
        spacing: float = 1.2,
        wheel_radius: float = 0.2,
        k_e: float = 5000.0,
        b_e: float = 4000.0,
        dt: float = 5e-4,
        x_start: float = 0.0,
        bandwidth_hz: float | None = 50.0,
        velocity_limit: float = 1.0,
        stroke: tuple[float, float] = (0.5, 1.1),
        leg_length: float = 0.8,
        initial_force: float | None = None,
        initial_attitude: tuple[float, float] = (0.0, 0.0),
    ):
        self.terrain, self.nominal_speed = terrain, float(speed)
        self.mass, self.i_roll, self.i_pitch = mass, inertia_roll, inertia_pitch
        self.body_inertia = (inertia_roll, inertia_pitch)
        self.px, self.py = leg_positions(spacing)
        self.r = wheel_radius
        self.k_e, self.b_e = k_e, b_e
        self.dt, self.x_start = dt, x_start
        self.bandwidth = bandwidth_hz
        self.velocity_limit = velocity_limit
        self.stroke = stroke
        self.leg_length = leg_length
        self.initial_force = mass * GRAVITY / 6.0 if initial_force is None else initial_force
        self.initial_attitude = initial_attitude
        self.sampler = LegSampler(terrain, self.py)
        self.reset()

    # -- state ----------------------------------------------------------------
    @property
    def foot_x(self) -> np.ndarray:
        """Each foot's x [m], ``(6,)``: the body's x plus the leg's x on the hexagon."""
        return self.xb + self.px

    def reset(self) -> Measurement:
        """Back to t = 0 at ``x_start`` and v0, faults cleared: the body at rest at ``initial_attitude``, every foot
        the static deflection initial_force/k^e [m] below the terrain, the body height such that the legs average
        ``leg_length``.  Returns the first measurement."""
        self.t = 0.0
        self.speed = self.nominal_speed
        self.xb = self.x_start
        self.faults = PlantFaults(6)
        h, _, _ = self.sampler.sample(self.foot_x)
        self.roll, self.pitch = self.initial_attitude
        self.roll_rate = self.pitch_rate = 0.0
        self.z_rate = 0.0
        d0 = self.initial_force / self.k_e
        tilt = self.px * math.sin(self.pitch) + self.py * math.sin(self.roll)
        self.z = float(np.mean(h - d0 + self.r + self.leg_length - tilt))
        self.u = (h - d0) + self.r - self.z - tilt  # hub relative to the hip plane, Z up
        self.ud = np.zeros(6)
        self.stroke_hits = 0
        if self.preview_sensor is not None:
            self.preview_sensor.reset()
        self._update_force()
        return self._measurement()

    def _foot_world(self) -> np.ndarray:
        return self.z + self.px * math.sin(self.pitch) + self.py * math.sin(self.roll) + self.u - self.r

    def _foot_world_rate(self) -> np.ndarray:
        return (
            self.z_rate
            + self.px * math.cos(self.pitch) * self.pitch_rate
            + self.py * math.cos(self.roll) * self.roll_rate
            + self.ud
        )

    def _update_force(self) -> None:
        h, s, _ = self.sampler.sample(self.foot_x)
        self._h, self._s = h, s
        delta = h - self._foot_world()
        f = self.k_e * delta + self.b_e * (s * self.speed - self._foot_world_rate())
        self.force = np.where((delta > 0.0) & ~self.faults.no_contact, np.maximum(f, 0.0), 0.0)

    def _measurement(self) -> Measurement:
        return Measurement(
            force=self.force.copy(),
            foot_height=self.u - self.r,
            foot_velocity=self.ud.copy(),
            speed=self.speed,
            time=self.t,
            terrain_slope=self._s.copy(),
            body_height=self.z,
            pitch=self.pitch,
            roll=self.roll,
            pitch_rate=self.pitch_rate,
            roll_rate=self.roll_rate,
            specific_force=np.array([0.0, 0.0, float(np.sum(self.force)) / self.mass]),
            scans=self._scans(self.t, np.array([self.xb, 0.0, self.z]), self.pitch, self.roll, self.speed),
        )

    def signals(self) -> dict:
        """Plant-side values to log: foot x [m], the true terrain height under each foot [m] and the foot's world
        height X^a [m], each ``(6,)``; body height z [m], pitch β and roll α [rad]."""
        return {
            "foot_x": self.foot_x,
            "terrain_height": self._h.copy(),
            "foot_height": self._foot_world(),
            "body_height": self.z,
            "pitch": self.pitch,
            "roll": self.roll,
        }

    # -- dynamics ---------------------------------------------------------------
    def step(self, command: Command, period: float) -> Measurement:
        """One control ``period`` [s] of semi-implicit Euler on ``dt``: heave, pitch and roll from the contact
        forces, each leg's velocity following the command (clipped to the fault limits; lag or ideal ramp, velocity
        limit, end stops counted in ``stroke_hits``), the body moving forward (decelerating on ``command.stop``) and
        the contact forces updated.  Returns the measurement."""
        n = substeps(period, self.dt)
        dt = self.dt
        flt = self.faults
        v_cmd = np.clip(np.asarray(command.velocity, float).reshape(6), -flt.velocity_limit, flt.velocity_limit)
        v_cmd = np.where(flt.stuck, 0.0, v_cmd)
        stop = bool(command.stop)
        lo, hi = -self.stroke[1], -self.stroke[0]
        if self.bandwidth is None:
            acc = (v_cmd - self.ud) / period
        else:
            alpha = 1.0 - math.exp(-2 * math.pi * self.bandwidth * dt)
        vlim = self.velocity_limit
        m, g = self.mass, GRAVITY
        for _ in range(n):
            f = self.force
            self.z_rate += dt * (f.sum() / m - g)
            self.pitch_rate += dt * float(self.px @ f) / self.i_pitch
            self.roll_rate += dt * float(self.py @ f) / self.i_roll
            if self.bandwidth is None:
                ud = self.ud + acc * dt
            else:
                ud = self.ud + alpha * (v_cmd - self.ud)
            ud = np.where(flt.stuck, 0.0, np.clip(ud, -vlim, vlim))
            u = self.u + dt * ud
            hit = (u < lo) | (u > hi)
            if hit.any():
                self.stroke_hits += int(hit.sum())
                u = np.clip(u, lo, hi)
                ud = np.where(hit, 0.0, ud)
            self.u, self.ud = u, ud
            self.z += dt * self.z_rate
            self.pitch += dt * self.pitch_rate
            self.roll += dt * self.roll_rate
            if stop:
                self.speed = max(0.0, self.speed - STOP_DECELERATION * dt)
            self.xb += self.speed * dt
            self.t += dt
            self._update_force()
        return self._measurement()
