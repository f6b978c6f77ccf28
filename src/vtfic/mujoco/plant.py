"""The MuJoCo plant: the `Plant` protocol over the 3D model.

Each control period the leg's commanded vertical foot velocity Ẋ^c is
integrated into a foot reference (as on the reduced plant, which follows the
velocity), turned into a level-plate pose, and through the inverse kinematics
into six cylinder lengths and rates for the servos.  The measurement comes back
the other way (MuJoCo's sensors are evaluated at the start of each physics step,
so a measurement describes the state one step, 1 ms, earlier — a one-sample
sensor latency): cylinder lengths (slide or tendon sensors) → forward kinematics
(warm-started Newton) → plate pose → foot height in the leg frame; the foot
force is the wheel's contact force (sensor, the ground's push on the wheel)
along the body's z axis; attitude and rates from the IMU site.

The foot is the *undeflected* wheel's lowest point, as on the reduced plant:
the soft ground's deflection δ lives in the passive slide below the plate, so
``foot_height`` (world) = carrier height − slide deflection − r lies δ below
the ground under load.  Any MuJoCo warning (solver, contact buffer, bad qacc, …)
raises `MujocoWarning`: the cumulative counters are checked every
``WARNING_EVERY`` periods and in `close` (the runner's end), so a warning
is reported at most 10 ms after it appeared and never missed.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path
from typing import Any, cast

import numpy as np

from ..interfaces import GRAVITY, LEGS, Command, Measurement, leg_positions
from ..kinematics import StewartKinematics
from ..plants.base import STOP_DECELERATION, PlantBase, PlantFaults, substeps
from ..terrain.compiled import ROAD_SAMPLER, terrain_tables
from ..terrain.field import LegSampler, TrackTerrain, WheelCentrePath
from . import model as M
from .compiled import CLOSURE_EVERY, WARNING_EVERY, closure, drive, sense
from .engine import mujoco
from .params import MujocoParams
from .servo import ADRC
from .video import Recorder

SETTLE_TIME = 0.3  # [s] at rest before t = 0, so the run starts from a static state


class MujocoWarning(RuntimeError):
    """MuJoCo raised a warning during the run (the run fails)."""


def warning_names(count: int) -> list[str]:
    """Names of MuJoCo's warning counters, in the order of ``MjData.warning`` (its first ``count``)."""
    members = mujoco.mjtWarning.__members__
    return sorted(members, key=lambda k: int(members[k]))[:count]


class MujocoPlant(PlantBase):
    """The six-leg robot on MuJoCo (module docstring), moving at ``speed`` [m/s] from ``x_start`` over ``terrain``
    built up to ``x_end`` [m]: total ``mass`` [kg], hexagon ``spacing`` [m], ``wheel_radius`` [m], soft ground
    ``k_e`` [N/m] and ``b_e`` [N·s/m], physics step ``dt`` [s], control ``period`` [s], each leg carrying
    ``initial_force`` [N] at the start (None: m·g/6).  Each foot reference follows the commanded velocity through a
    first-order lag of ``bandwidth_hz`` [Hz] (None: no lag), within ``velocity_limit`` [m/s] and the legs' depth
    range.  ``body_inertia`` [kg·m²], ``leg_mass`` [kg] and ``contact_depth`` [m] are measured on the model after the
    first reset's settling."""

    leg_names = LEGS
    supports_video = True

    def __init__(
        self,
        terrain: TrackTerrain,
        speed: float,
        *,
        params: MujocoParams | None = None,
        mass: float = 367.1,
        spacing: float = 1.2,
        wheel_radius: float = 0.2,
        k_e: float = 5000.0,
        b_e: float = 4000.0,
        dt: float = 1e-3,
        x_start: float = 0.0,
        x_end: float = 5.0,
        velocity_limit: float = 1.0,
        bandwidth_hz: float | None = 50.0,
        initial_force: float | None = None,
        period: float = 1e-3,
        backend: str = "numba",
        centre_path_slope: bool = False,
    ):
        self.terrain, self.nominal_speed = terrain, float(speed)
        self.params = params = params if params is not None else MujocoParams()
        self.k_e, self.b_e = k_e, b_e  # as given: sim.scenario.resolve applies a terrain's soft ground
        self.r, self.dt, self.x_start, self.mass = wheel_radius, dt, x_start, mass
        self.velocity_limit = velocity_limit
        self.bandwidth = bandwidth_hz
        self._lag_period: float | None  # the period the lag was computed for (None: not yet)
        self._lag_period, self._lag = None, 0.0
        self.initial_force = mass * GRAVITY / 6.0 if initial_force is None else initial_force
        self.px, self.py = leg_positions(spacing)
        self.kin = StewartKinematics(params.geometry)
        self.fork = params.geometry.fork_length
        dmin, dmax = params.geometry.level_depth_range()
        self.foot_range = (-(dmax + self.fork + self.r), -(dmin + self.fork + self.r))  # foot in the leg frame
        self.spec = M.build_spec(
            params,
            terrain,
            (x_start, x_end),
            mass=mass,
            leg_x=self.px,
            leg_y=self.py,
            wheel_radius=wheel_radius,
            k_e=self.k_e,
            b_e=self.b_e,
            dt=dt,
        )
        self.model = self.spec.compile()
        self.data = mujoco.MjData(self.model)
        self.layout = M.layout(self.model)
        self.sampler = LegSampler(terrain, self.py)
        # the oracle's Measurement.terrain_slope: the wheel centre's path under each hub, not the profile's slope
        # there (the rolling wheel touches the profile ahead of or behind the hub; docs/controller.md, oracle)
        self.centre_path = (
            WheelCentrePath(terrain, self.py, wheel_radius, (x_start, x_end)) if centre_path_slope else None
        )
        # numba: the measurement (forward kinematics, plate twist, forces, attitude, terrain under the hubs)
        # is one kernel (mujoco.compiled.sense), equal to the numpy path to round-off
        if backend not in ("numba", "numpy"):
            raise ValueError(f"backend = {backend!r}: must be 'numba' or 'numpy'")
        self.compiled = backend == "numba"
        if self.compiled:
            self._tables = terrain_tables(terrain, self.py, ROAD_SAMPLER)
            self._J = np.empty((6, 6, 6))
            lay = self.layout
            self._adr = np.array(
                [lay.length_adr, lay.rate_adr, lay.quat_adr, lay.gyro_adr, lay.pos_adr, lay.linvel_adr], np.int64
            )
        self.closed = params.legs == "closed"
        self.adrc = ADRC(params.servo, period, 36) if params.servo.kind == "adrc" else None
        self.period = period
        self.video: Recorder | None = None
        self.reset()
        inertia = M.composite_inertia(self.model, self.data)  # level, at rest, after the reset's settling
        self.body_inertia = (float(inertia[0, 0]), float(inertia[1, 1]))
        self.leg_mass = M.moving_leg_mass(self.model)
        mass = self.model.body_mass[1:]
        # mass: rebound to the model's body masses (an array) just above
        com_z = float(mass @ self.data.xipos[1:, 2] / cast(Any, mass).sum())
        self.contact_depth = com_z - float(np.mean(self.data.xpos[self.layout.wheel_bodies, 2])) + self.r

    # -- reset ------------------------------------------------------------------------
    def reset(self) -> Measurement:
        """Back to t = 0: MuJoCo's data reset, faults cleared, the trunk placed at ``x_start`` with each soft-ground
        slide deflected to carry ``initial_force`` less the carrier's and wheel's weight, ``SETTLE_TIME`` [s] at rest
        with the servos holding the nominal legs, then forward speed v0 [m/s] set at ``x_start``.  Returns the first
        measurement."""
        m, d, lay = self.model, self.data, self.layout
        mujoco.mj_resetData(m, d)
        self.t = 0.0
        self.speed_ref = self.nominal_speed
        self.faults = PlantFaults(6)
        self._no_contact = np.zeros(6, dtype=bool)
        m.geom_contype[lay.wheel_geoms] = 1
        m.geom_conaffinity[lay.wheel_geoms] = 1
        h, _, _ = self.sampler.sample(self.x_start + self.px)
        unsprung = (self.params.carrier_mass + self.params.wheel_mass) * GRAVITY
        d0 = max(self.initial_force - unsprung, 0.0) / self.k_e  # the spring carries all but the wheel
        depth0 = self.params.geometry.nominal_depth
        z0 = float(np.mean(h)) + self.r + self.fork + depth0 - d0
        d.qpos[:3] = [self.x_start, 0.0, z0]
        d.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
        d.qpos[lay.carrier_qpos] = d0 + (h - np.mean(h))
        mujoco.mj_forward(m, d)
        R0, p0 = self.kin.geometry.level_pose(np.full(6, depth0))
        lengths = self._lengths().copy()
        self._R, self._p, _, _ = self.kin.forward(lengths, R0, p0)
        self.ref_foot = self._foot_from_pose()
        self.ref_rate = np.zeros(6)
        if self.adrc is not None:
            self.adrc.reset(lengths.ravel(), self._static_strut_forces().ravel())
        self._hold()
        # settle at rest with the servos holding the nominal legs, then start at v0 from x_start at
        # t = 0.  The settled trunk keeps a tilt of a few 0.01° (stiff legs on the ground share the load
        # unevenly); the controller's attitude loop answers it with a 1 ms velocity blip that the
        # ground's damper b^e turns into a force kick of a few 100 N in the first milliseconds.
        n = substeps(self.period, self.dt)
        for _ in range(int(round(SETTLE_TIME / self.period))):
            self._hold()  # the ADRC needs its updates; the PD set-points stay
            for _ in range(n):
                mujoco.mj_step(m, d)
        d.qpos[0] = self.x_start
        d.qvel[0] = self.nominal_speed
        spin = m.jnt_dofadr[[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_spin") for leg in LEGS]]
        d.qvel[spin] = self.nominal_speed / self.r
        d.ctrl[lay.wheel_actuators] = self.nominal_speed / self.r
        d.time = 0.0
        mujoco.mj_forward(m, d)
        self.stroke_hits = 0
        self._trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        if self.preview_sensor is not None:
            self.preview_sensor.reset()
        self._steps = 0
        self.closure_max = 0.0
        self._closure_sum, self._closure_n = 0.0, 0
        self._warnings = np.zeros(len(self.data.warning), int)
        self._meas = self._with_scans(self._measure())
        return self._meas

    def preview_caster(self, geometry, reach: float):
        """The forward sensor's rays cast against the scene (``mj_multiRay``) from the data's current state:
        the ground, the features and the robot's own legs and wheels (which occlude), the trunk it sits on
        excluded; inf where a ray meets nothing within ``reach`` [m] (`vtfic.sensors.preview.Caster`)."""
        trunk = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "trunk")
        count = geometry.directions.shape[0] * geometry.directions.shape[1]
        geomid, dist = np.empty(count, np.int32), np.empty(count)

        def cast(origin: np.ndarray, directions: np.ndarray) -> np.ndarray:
            vec = np.ascontiguousarray(directions, dtype=float).reshape(-1)
            mujoco.mj_multiRay(
                self.model,
                self.data,
                np.ascontiguousarray(origin, dtype=float),
                vec,
                None,
                1,
                trunk,
                geomid,
                dist,
                None,
                count,
                reach,
            )
            return np.where(geomid >= 0, dist, np.inf).reshape(directions.shape[:2])

        return cast

    def _with_scans(self, m: Measurement) -> Measurement:
        """``m`` with the forward sensor's scans now, taken from the trunk's true pose."""
        if self.preview_sensor is None:
            return m
        pitch, roll = cast(float, m.pitch), cast(float, m.roll)  # the MuJoCo plant always measures both
        # the trunk where the sensors (and the scene mj_multiRay casts against) last saw it: mj_step computes
        # both before it integrates, so qpos is one plant step ahead of them
        trunk = self.data.xpos[self._trunk].copy()
        return dataclasses.replace(m, scans=self._scans(self.t, trunk, pitch, roll, float(np.mean(m.speed))))

    def _static_strut_forces(self) -> np.ndarray:
        """Strut forces [N] (6, 6) that hold each leg's share of the weight at the current pose."""
        J = self.kin.jacobian(self._R, self._p)
        wrench = np.zeros((6, 6))
        wrench[:, 2] = self.initial_force
        # Jᵀ·f is the wrench the struts put on the plate; it balances the ground's push: Jᵀ·f = −W
        return np.linalg.solve(np.swapaxes(J, -1, -2), -wrench[..., None])[..., 0]

    # -- sensors --------------------------------------------------------------------------
    def _lengths(self) -> np.ndarray:
        a = self.layout.length_adr
        return self.data.sensordata[a : a + 36].reshape(6, 6)

    def _rates(self) -> np.ndarray:
        a = self.layout.rate_adr
        return self.data.sensordata[a : a + 36].reshape(6, 6)

    def _foot_from_pose(self) -> np.ndarray:
        """Foot height in the leg frame [m]: plate centre, fork along the plate's −z, minus r."""
        return self._p[:, 2] - self.fork * self._R[:, 2, 2] - self.r

    def _measure(self) -> Measurement:
        if self.compiled:
            return self._measure_compiled()
        d, lay = self.data, self.layout
        sd = d.sensordata
        self._R, self._p, _, J = self.kin.forward(self._lengths(), self._R, self._p)
        rate = self.kin.twist(J, self._rates())[:, 2]
        foot = self._foot_from_pose()
        R_WB: np.ndarray = np.zeros(9)
        mujoco.mju_quat2Mat(R_WB, sd[lay.quat_adr : lay.quat_adr + 4])
        R_WB = R_WB.reshape(3, 3)
        force_w = sd[lay.force_adr[:, None] + np.arange(3)]  # (6, 3) ground push on each wheel
        force = force_w @ R_WB[:, 2]
        gyro = sd[lay.gyro_adr : lay.gyro_adr + 3]
        self._R_WB = R_WB
        hub_x = d.xpos[lay.wheel_bodies, 0]
        h, s, _ = self.sampler.sample(hub_x)
        if self.centre_path is not None:
            s = self.centre_path.slope(hub_x)
        self._h, self._hub_x = h, hub_x
        return Measurement(
            force=force,
            foot_height=foot,
            foot_velocity=rate,
            speed=float(sd[lay.linvel_adr]),
            time=self.t,
            terrain_slope=s,
            body_height=float(sd[lay.pos_adr + 2]),
            pitch=math.asin(R_WB[2, 0]),
            roll=math.asin(R_WB[2, 1]),
            pitch_rate=-float(gyro[1]),
            roll_rate=float(gyro[0]),
            specific_force=sd[lay.acc_adr : lay.acc_adr + 3].copy(),
        )

    def _measure_compiled(self) -> Measurement:
        """`_measure` as one kernel (mujoco.compiled.sense); a failed forward kinematics is re-run on
        the numpy path from the same warm start, which raises its own error."""
        d, lay, kin = self.data, self.layout, self.kin
        foot, rate, force, hub_x, h, s = (np.empty(6) for _ in range(6))
        body, R_WB = np.empty(6), np.empty((3, 3))
        R0, p0 = self._R.copy(), self._p.copy()
        if (
            sense(
                d.sensordata,
                d.xpos,
                self._adr,
                lay.force_adr,
                lay.wheel_bodies,
                self._R,
                self._p,
                kin.p_LA_L,
                kin.p_PB_P,
                self.fork,
                self.r,
                self._tables,
                self._J,
                R_WB,
                foot,
                rate,
                force,
                hub_x,
                h,
                s,
                body,
            )
            < 0
        ):
            kin.forward(self._lengths(), R0, p0)  # raises KinematicsError
            raise AssertionError("the compiled forward kinematics failed where the numpy one converged")
        self._R_WB, self._h, self._hub_x = R_WB, h, hub_x
        if self.centre_path is not None:
            s = self.centre_path.slope(hub_x)
        speed, height, pitch, roll, pitch_rate, roll_rate = body.tolist()
        return Measurement(
            force=force,
            foot_height=foot,
            foot_velocity=rate,
            speed=speed,
            time=self.t,
            terrain_slope=s,
            body_height=height,
            pitch=pitch,
            roll=roll,
            pitch_rate=pitch_rate,
            roll_rate=roll_rate,
            specific_force=d.sensordata[lay.acc_adr : lay.acc_adr + 3].copy(),
        )

    def signals(self) -> dict:
        """Plant-side values to log: hub x [m], the true terrain height under each hub [m] and the foot's world
        height (carrier − slide deflection − r) [m], each ``(6,)``; the measured body height [m], pitch and roll
        [rad]."""
        d, lay = self.data, self.layout
        deflection = d.qpos[lay.carrier_qpos]
        axis_z = d.xmat[lay.carrier_bodies, 8]
        foot_world = d.xpos[lay.carrier_bodies, 2] - deflection * axis_z - self.r
        m = self._meas
        return {
            "foot_x": self._hub_x.copy(),
            "terrain_height": self._h.copy(),
            "foot_height": foot_world,
            "body_height": m.body_height,
            "pitch": m.pitch,
            "roll": m.roll,
        }

    def closure_residual(self) -> float:
        """Largest distance [m] between a strut's rod end and its ball on the plate, now (closed legs)."""
        if not self.closed:
            return 0.0
        d, lay = self.data, self.layout
        return float(closure(d.xpos, d.xmat, lay.rod_bodies, lay.plate_bodies, self.kin.p_PB_P))

    def closure_stats(self) -> dict:
        """Loop-closure residual over the run so far: mean and max [m]."""
        mean = self._closure_sum / self._closure_n if self._closure_n else 0.0
        return {"mean_m": mean, "max_m": self.closure_max}

    def extra_metrics(self) -> dict:
        """``loop_closure_m``: the loop-closure residual (zero for tendon legs, which have no closure)."""
        return {"loop_closure_m": self.closure_stats()}

    # -- control ------------------------------------------------------------------------------
    def _hold(self) -> None:
        """Cylinder set-points that hold the foot reference at rest (the reset's settling): the level plates' IK
        lengths, at zero rate; each period's set-points come from `drive` (`step`)."""
        d, lay = self.data, self.layout
        self._ell_ref = self.strut_lengths(self.ref_foot)
        if self.adrc is None:
            d.ctrl[lay.strut_actuators] = self._ell_ref.reshape(-1)
        else:
            zero = np.zeros(36)
            d.ctrl[lay.strut_actuators] = self.adrc.update(self._lengths().ravel(), self._ell_ref.ravel(), zero)

    def drive_constants(self, period: float) -> tuple:
        """`drive`'s arguments that stay the same from period to period, in its order after ``period``: the lag
        over one ``period`` [s], the foot range (lo, hi) [m], the IK's ``offset2`` [m²], the wheel radius and the
        fork [m], and the pd servos' lead kv/kp [s] (the plant's step, the compiled loop and the bound's
        rollouts all call `drive` with them)."""
        lo, hi = self.foot_range
        servo = self.params.servo
        return self.lag(period), lo, hi, self.kin.offset2, self.r, self.fork, servo.kv / servo.kp

    def lag(self, period: float) -> float:
        """The foot reference's first-order lag over one ``period`` [s]: the fraction of the step from its last rate
        to the new command it takes (1 without a lag)."""
        if self.bandwidth is None:
            return 1.0
        if period != self._lag_period:
            self._lag_period, self._lag = period, 1.0 - math.exp(-2 * math.pi * self.bandwidth * period)
        return self._lag

    #: the plant's own state beside MuJoCo's, what `snapshot` saves and `restore` puts back
    SNAPSHOT = (
        "t", "speed_ref", "ref_foot", "ref_rate", "_ell_ref", "_R", "_p", "_meas", "_steps", "stroke_hits", "_R_WB",
        "_h", "_hub_x", "closure_max", "_closure_sum", "_closure_n", "_warnings", "_no_contact", "_lag_period", "_lag",
    )  # fmt: skip

    def snapshot(self) -> tuple[np.ndarray, dict]:
        """The whole state now: MuJoCo's (``mjSTATE_INTEGRATION``: physics, controls, the solver's warm start) and
        the plant's own (`SNAPSHOT`), for `restore` (a look-ahead that leaves no trace; the ``pd`` servos)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return state, copy.deepcopy({k: getattr(self, k) for k in self.SNAPSHOT})

    def restore(self, snapshot: tuple[np.ndarray, dict]) -> None:
        """Back to a `snapshot`."""
        state, own = snapshot
        mujoco.mj_setState(self.model, self.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
        for k, v in copy.deepcopy(own).items():
            setattr(self, k, v)

    @property
    def servo_lengths(self) -> np.ndarray:
        """The struts' reference lengths [m] (6, 6) of the last period, from which the next period's set-point rates
        are taken."""
        return cast(np.ndarray, self._ell_ref)

    def strut_lengths(self, foot: np.ndarray) -> np.ndarray:
        """The six struts' lengths [m], ``(..., 6, 6)``, that put each level plate where its foot is at ``foot`` [m]
        in the leg frame, ``(..., 6)``."""
        return self.kin.level_lengths(-(np.asarray(foot) + self.r + self.fork))

    def _apply_faults(self) -> None:
        f, lay, m = self.faults, self.layout, self.model
        if not np.array_equal(f.no_contact, self._no_contact):
            self._no_contact = f.no_contact.copy()
            on = (~self._no_contact).astype(m.geom_contype.dtype)
            m.geom_contype[lay.wheel_geoms] = on
            m.geom_conaffinity[lay.wheel_geoms] = on

    def step(self, command: Command, period: float) -> Measurement:
        """One control ``period`` [s] (a whole number of ``dt``): the commanded foot velocities [m/s], clipped to the
        velocity and fault limits and lagged, advance the foot references (clipped to the depth range, counted in
        ``stroke_hits``), the servos get their cylinder set-points and the wheels the forward speed (decelerating on
        ``command.stop``).  MuJoCo then steps; warnings and the loop closure are checked every 10 periods, a video
        frame is captured when due, and the new measurement is returned."""
        n = substeps(period, self.dt)
        m, d, lay, flt = self.model, self.data, self.layout, self.faults
        self._apply_faults()
        vl = self.velocity_limit
        v = np.minimum(np.maximum(np.asarray(command.velocity, float).reshape(6), -vl), vl)
        if np.isfinite(flt.velocity_limit).any():
            v = np.clip(v, -flt.velocity_limit, flt.velocity_limit)
        old = self._ell_ref.copy() if self.adrc is not None else self._ell_ref
        self.stroke_hits += drive(
            self.ref_foot,
            self.ref_rate,
            self._ell_ref,
            v,
            flt.stuck,
            period,
            *self.drive_constants(period),
            d.ctrl,
            lay.strut_actuators,
            self.adrc is None,
        )
        if self.adrc is not None:
            rates = (self._ell_ref - old) / period
            lengths = self._lengths().ravel()
            d.ctrl[lay.strut_actuators] = self.adrc.update(lengths, self._ell_ref.ravel(), rates.ravel())
        if command.stop:
            self.speed_ref = max(0.0, self.speed_ref - STOP_DECELERATION * period)
        d.ctrl[lay.wheel_actuators] = self.speed_ref / self.r
        for _ in range(n):
            mujoco.mj_step(m, d)
        self.t += n * self.dt
        self._steps += 1
        if self._steps % WARNING_EVERY == 0:
            self._check_warnings()
        if self.closed and self._steps % CLOSURE_EVERY == 0:
            c = self.closure_residual()
            self.closure_max = max(self.closure_max, c)
            self._closure_sum += c
            self._closure_n += 1
        self._meas = self._with_scans(self._measure())
        if self.video is not None:
            self.video.maybe_capture(self)
        return self._meas

    def _check_warnings(self) -> None:
        counts = self.data.warning.number
        if np.any(counts != self._warnings):
            names = warning_names(len(counts))
            new = [names[k] for k in np.nonzero(counts != self._warnings)[0]]
            raise MujocoWarning(
                f"MuJoCo warning at t = {self.t:.3f} s: {', '.join(new)} (the run fails on any MuJoCo warning)"
            )

    # -- video ------------------------------------------------------------------------------------
    def attach_video(self, path: Path, fps: float = 30.0, width: int = 640, height: int = 480) -> None:
        """Record the run to ``path`` (MP4, or GIF by its suffix) at ``fps`` [frames/s], ``width`` × ``height`` [px];
        the first frame is captured now, the file written by `close`."""
        self.video = Recorder(self, Path(path), fps, width, height)

    def close(self) -> None:
        """Check the warning counters a last time; finish the video, if any (written atomically)."""
        self._check_warnings()
        if self.video is not None:
            self.video.finish()
            self.video = None
