"""The compiled backend of the reduced plants: terrain look-up, single-leg and six-leg plant steps, and
one compiled closed loop per run.

The arithmetic is the reference plants' (`vtfic.plants.single_leg`, `vtfic.plants.hexapod`,
`vtfic.terrain.field.LegSampler` and `TrackTerrain`), transcribed in
the same order of operations; ``tests/test_backends.py`` checks every preset, plant, built-in scenario
and fault kind against the numpy backend.

* `compiled_plant` wraps a reference plant: its ``reset`` (run once) sets the initial state, then
  every ``step`` is one kernel call.  With faults, the runner's Python loop drives this plant and the
  compiled controller (the fault injector stays the reference one).
* `run_compiled` runs a whole fault-free run as one compiled loop: plant, controller, target
  schedule and logging (in chunks, so progress can be reported).

The terrain under the wheels comes from `vtfic.terrain.compiled`.
"""

from __future__ import annotations

import math
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import NamedTuple, cast

import numpy as np

from ..control import compiled as core
from ..control.api import ControllerFailure
from ..interfaces import GRAVITY, Measurement
from ..kernels import kernel
from ..plants.base import STOP_DECELERATION, Plant, PlantBase, substeps
from ..plants.hexapod import HexapodPlant
from ..plants.single_leg import SingleLegPlant
from ..terrain.compiled import ROAD_INTERP, ROAD_SAMPLER, TerrainTables, sample, terrain_tables
from ..terrain.field import TrackProfile
from ..trajectory import BODY_SIGNALS, SIGNALS, Result
from .runner import failure_record, period_count, run_counters, simulate

# -- six-leg reduced plant ---------------------------------------------------------------------------------
(H_T, H_SPEED, H_XB, H_Z, H_ZR, H_PITCH, H_PR, H_ROLL, H_RR, H_HITS) = range(10)
(HP_MASS, HP_IR, HP_IP, HP_R, HP_KE, HP_BE, HP_DT, HP_BW, HP_VLIM, HP_LO, HP_HI) = range(11)


@kernel
def _hex_force(sc, legs, hp, px, py, no_contact, tt, tmp):
    """Contact forces and the terrain under the wheels (HexapodPlant._update_force)."""
    speed = sc[H_SPEED]
    sp, cp = math.sin(sc[H_PITCH]), math.cos(sc[H_PITCH])
    sr, cr = math.sin(sc[H_ROLL]), math.cos(sc[H_ROLL])
    for j in range(6):
        sample(tt, j, sc[H_XB] + px[j], tmp)
        legs[3, j], legs[4, j] = tmp[0], tmp[1]
        world = sc[H_Z] + px[j] * sp + py[j] * sr + legs[0, j] - hp[HP_R]
        rate = sc[H_ZR] + px[j] * cp * sc[H_PR] + py[j] * cr * sc[H_RR] + legs[1, j]
        delta = tmp[0] - world
        f = hp[HP_KE] * delta + hp[HP_BE] * (tmp[1] * speed - rate)
        legs[2, j] = max(f, 0.0) if (delta > 0.0 and not no_contact[j]) else 0.0


@kernel
def hex_step(sc, legs, hp, px, py, tt, v_in, stop, period, stuck, vlimit, no_contact):
    """One control period of the six-leg plant (HexapodPlant.step); ``legs`` rows: u, u̇, F, h, dh/dx."""
    dt = hp[HP_DT]
    n = int(round(period / dt))
    v_cmd = np.empty(6)
    acc = np.empty(6)
    for j in range(6):
        v = min(max(v_in[j], -vlimit[j]), vlimit[j])
        v_cmd[j] = 0.0 if stuck[j] else v
        acc[j] = (v_cmd[j] - legs[1, j]) / period
    ideal = math.isnan(hp[HP_BW])
    alpha = 0.0 if ideal else 1.0 - math.exp(-2 * math.pi * hp[HP_BW] * dt)
    vlim = hp[HP_VLIM]
    tmp = np.empty(3)
    for _ in range(n):
        f = legs[2]
        fsum = 0.0
        for j in range(6):
            fsum += f[j]
        mx = np.dot(px, f)  # BLAS, as the reference's px @ f (the same rounding)
        my = np.dot(py, f)
        sc[H_ZR] += dt * (fsum / hp[HP_MASS] - GRAVITY)
        sc[H_PR] += dt * mx / hp[HP_IP]
        sc[H_RR] += dt * my / hp[HP_IR]
        for j in range(6):
            ud = legs[1, j] + acc[j] * dt if ideal else legs[1, j] + alpha * (v_cmd[j] - legs[1, j])
            ud = 0.0 if stuck[j] else min(max(ud, -vlim), vlim)
            u = legs[0, j] + dt * ud
            if u < hp[HP_LO] or u > hp[HP_HI]:
                sc[H_HITS] += 1
                u = min(max(u, hp[HP_LO]), hp[HP_HI])
                ud = 0.0
            legs[0, j], legs[1, j] = u, ud
        sc[H_Z] += dt * sc[H_ZR]
        sc[H_PITCH] += dt * sc[H_PR]
        sc[H_ROLL] += dt * sc[H_RR]
        if stop:
            sc[H_SPEED] = max(0.0, sc[H_SPEED] - STOP_DECELERATION * dt)
        sc[H_XB] += sc[H_SPEED] * dt
        sc[H_T] += dt
        _hex_force(sc, legs, hp, px, py, no_contact, tt, tmp)


# -- single-leg plant -----------------------------------------------------------------------------------------
(L_T, L_SPEED, L_XB, L_Z, L_ZD, L_ZDD, L_CMD, L_F, L_HITS) = range(9)
(LP_KE, LP_BE, LP_ME, LP_P1, LP_DT, LP_SERVO, LP_W, LP_ZETA, LP_VLIM, LP_BODY, LP_SMIN, LP_SMAX) = range(12)


@kernel
def _leg_force(sc, lp, tt, no_contact, tmp):
    sample(tt, 0, sc[L_XB], tmp)
    delta = tmp[0] - sc[L_Z]
    if delta <= 0.0 or no_contact:
        return 0.0
    f = lp[LP_KE] * delta + lp[LP_BE] * (tmp[1] * sc[L_SPEED] - sc[L_ZD])
    if lp[LP_P1]:
        f += lp[LP_ME] * (tmp[2] * sc[L_SPEED] ** 2 - sc[L_ZDD])
    return max(f, 0.0)


@kernel
def leg_step(sc, lp, tt, v_in, p_in, stop, period, stuck, vlimit, no_contact):
    """One control period of the single-leg plant (SingleLegPlant.step)."""
    dt = lp[LP_DT]
    n = int(round(period / dt))
    v_cmd, p_cmd = v_in, p_in
    lo = lp[LP_BODY] - lp[LP_SMAX]
    hi = lp[LP_BODY] - lp[LP_SMIN]
    if stuck:
        v_cmd, p_cmd = 0.0, sc[L_Z]
    v_cmd = min(max(v_cmd, -vlimit), vlimit)
    for _ in range(n):
        if stop:
            sc[L_SPEED] = max(0.0, sc[L_SPEED] - STOP_DECELERATION * dt)
        sc[L_XB] += sc[L_SPEED] * dt
        sc[L_T] += dt
    if lp[LP_SERVO] == 0:
        acc = (v_cmd - sc[L_ZD]) / period
        for _ in range(n):
            sc[L_Z] += sc[L_ZD] * dt + 0.5 * acc * dt * dt
            sc[L_ZD] += acc * dt
        sc[L_ZD] = v_cmd
        sc[L_ZDD] = acc
    else:
        p0 = sc[L_CMD]
        w, zeta, vlim = lp[LP_W], lp[LP_ZETA], lp[LP_VLIM]
        for i in range(1, n + 1):
            ref = p0 + (p_cmd - p0) * i / n
            acc = w * w * (ref - sc[L_Z]) + 2 * zeta * w * (v_cmd - sc[L_ZD])
            zd = min(max(sc[L_ZD] + acc * dt, -vlim), vlim)
            z = sc[L_Z] + zd * dt
            if z < lo or z > hi:
                z = min(max(z, lo), hi)
                zd = 0.0
                sc[L_HITS] += 1
            sc[L_ZDD] = (zd - sc[L_ZD]) / dt
            sc[L_Z], sc[L_ZD] = z, zd
    sc[L_CMD] = p_cmd
    tmp = np.empty(3)
    sc[L_F] = _leg_force(sc, lp, tt, no_contact, tmp)


class _Compiled(PlantBase):
    """A reference plant whose steps run compiled; ``reset`` (once per run) stays the reference's."""

    HITS: int  # the stroke-hit counter's slot in ``sc`` (each subclass's)
    sc: np.ndarray  # the plant's state, set by each subclass's reset()

    def __init__(self, ref):
        self.ref = ref
        self.leg_names, self.dt, self.k_e = ref.leg_names, ref.dt, ref.k_e
        self.faults = ref.faults
        self.body_inertia, self.leg_mass, self.contact_depth = ref.body_inertia, ref.leg_mass, ref.contact_depth

    @property
    def stroke_hits(self) -> int:
        return int(self.sc[self.HITS])


class CompiledHexapod(_Compiled):
    """The six-leg reduced plant (`HexapodPlant`) with its steps compiled
    (`hex_step`): the body's state in ``sc``, the legs' in ``legs`` (5, 6), the terrain as tables along
    the six legs' tracks."""

    HITS = H_HITS

    def __init__(self, ref: HexapodPlant):
        super().__init__(ref)
        self.tt = terrain_tables(ref.terrain, ref.py, ROAD_SAMPLER)
        self.hp = np.array(
            [
                ref.mass,
                ref.i_roll,
                ref.i_pitch,
                ref.r,
                ref.k_e,
                ref.b_e,
                ref.dt,
                np.nan if ref.bandwidth is None else ref.bandwidth,
                ref.velocity_limit,
                -ref.stroke[1],
                -ref.stroke[0],
            ]
        )
        self.px, self.py = ref.px.copy(), ref.py.copy()

    def reset(self) -> Measurement:
        """Reset the reference plant, copy its state into the arrays and return the first measurement."""
        r = self.ref
        r.reset()
        self.faults = r.faults
        if self.preview_sensor is not None:
            self.preview_sensor.reset()
        self.sc = np.array(
            [r.t, r.speed, r.xb, r.z, r.z_rate, r.pitch, r.pitch_rate, r.roll, r.roll_rate, r.stroke_hits], float
        )
        self.legs = np.array([r.u, r.ud, r.force, r._h, r._s], float)
        return self._measurement()

    def _measurement(self) -> Measurement:
        sc, legs = self.sc, self.legs
        return Measurement(
            force=legs[2].copy(),
            foot_height=legs[0] - self.hp[HP_R],
            foot_velocity=legs[1].copy(),
            speed=float(sc[H_SPEED]),
            time=float(sc[H_T]),
            terrain_slope=self.terrain_slope(),
            body_height=float(sc[H_Z]),
            pitch=float(sc[H_PITCH]),
            roll=float(sc[H_ROLL]),
            pitch_rate=float(sc[H_PR]),
            roll_rate=float(sc[H_RR]),
            specific_force=np.array([0.0, 0.0, float(np.sum(legs[2])) / self.hp[HP_MASS]]),
            scans=self._scans(
                float(sc[H_T]),
                np.array([sc[H_XB], 0.0, sc[H_Z]]),
                float(sc[H_PITCH]),
                float(sc[H_ROLL]),
                float(sc[H_SPEED]),
            ),
        )

    def step(self, command, period: float) -> Measurement:
        """One control period [s] (a whole number of plant steps) under the command's foot velocities [m/s]
        and stop flag, with the plant's faults; returns the measurement at its end."""
        substeps(period, self.dt)
        f = self.faults
        hex_step(
            self.sc,
            self.legs,
            self.hp,
            self.px,
            self.py,
            self.tt,
            np.ascontiguousarray(np.asarray(command.velocity, float).reshape(6)),
            bool(command.stop),
            period,
            f.stuck,
            np.asarray(f.velocity_limit, float),
            f.no_contact,
        )
        return self._measurement()

    def terrain_slope(self) -> np.ndarray:
        """The terrain's slope dh/dx under each wheel now (6,) (the measurement's oracle field)."""
        return self.legs[4].copy()

    def signals(self) -> dict:
        """The plant's logged signals now: per leg (6,) ``foot_x``, ``terrain_height`` and ``foot_height`` (the
        wheel's lowest point, world) [m]; the body's ``body_height`` [m], ``pitch`` and ``roll`` [rad]."""
        sc, legs = self.sc, self.legs
        world = sc[H_Z] + self.px * math.sin(sc[H_PITCH]) + self.py * math.sin(sc[H_ROLL]) + legs[0] - self.hp[HP_R]
        return {
            "foot_x": sc[H_XB] + self.px,
            "terrain_height": legs[3].copy(),
            "foot_height": world,
            "body_height": float(sc[H_Z]),
            "pitch": float(sc[H_PITCH]),
            "roll": float(sc[H_ROLL]),
        }


class CompiledSingleLeg(_Compiled):
    """The single-leg plant (`SingleLegPlant`) with its steps compiled
    (`leg_step`): its state in ``sc``, the terrain as tables along the one track of its
    `TrackProfile`."""

    HITS = L_HITS

    def __init__(self, ref: SingleLegPlant):
        super().__init__(ref)
        prof = ref.terrain
        if not isinstance(prof, TrackProfile):
            raise TypeError("the numba single-leg plant samples a TrackTerrain along one track (TrackProfile)")
        self.tt = terrain_tables(prof.terrain, np.array([prof.y]), ROAD_INTERP)
        self.lp = np.array(
            [
                ref.k_e,
                ref.b_e,
                ref.m_e,
                ref.contact_model == "P1",
                ref.dt,
                ref.actuator == "servo",
                ref.omega,
                ref.zeta,
                ref.velocity_limit,
                ref.body_height,
                ref.stroke[0],
                ref.stroke[1],
            ],
            float,
        )

    def reset(self) -> Measurement:
        """Reset the reference plant, copy its state into ``sc`` and return the first measurement."""
        r = self.ref
        r.reset()
        self.faults = r.faults
        if self.preview_sensor is not None:
            self.preview_sensor.reset()
        self.sc = np.array([r.t, r.speed, r.xb, r.z, r.zd, r.zdd, r.cmd_pos, r._force, r.stroke_hits], float)
        return self._measurement()

    def _terrain(self) -> np.ndarray:
        out = np.empty(3)
        sample(self.tt, 0, self.sc[L_XB], out)
        return out

    def terrain_slope(self) -> np.ndarray:
        """The terrain's slope dh/dx under the wheel now (1,) (the measurement's oracle field)."""
        return np.array([self._terrain()[1]])

    def _measurement(self) -> Measurement:
        sc = self.sc
        return Measurement(
            force=np.array([sc[L_F]]),
            foot_height=np.array([sc[L_Z]]),
            foot_velocity=np.array([sc[L_ZD]]),
            speed=float(sc[L_SPEED]),
            time=float(sc[L_T]),
            terrain_slope=self.terrain_slope(),
            scans=self._scans(float(sc[L_T]), np.array([sc[L_XB], 0.0, self.lp[9]]), 0.0, 0.0, float(sc[L_SPEED])),
        )

    def step(self, command, period: float) -> Measurement:
        """One control period [s] (a whole number of plant steps) under the command's foot velocity [m/s],
        position [m] (the servo's reference) and stop flag, with the plant's faults; returns the measurement at
        its end."""
        substeps(period, self.dt)
        f = self.faults
        leg_step(
            self.sc,
            self.lp,
            self.tt,
            float(np.asarray(command.velocity).reshape(-1)[0]),
            float(np.asarray(command.position).reshape(-1)[0]),
            bool(command.stop),
            period,
            bool(f.stuck[0]),
            float(f.velocity_limit[0]),
            bool(f.no_contact[0]),
        )
        return self._measurement()

    def signals(self) -> dict:
        """The plant's logged signals now, each (1,): ``foot_x``, ``terrain_height`` under the foot and
        ``foot_height`` (world) [m]."""
        sc = self.sc
        return {
            "foot_x": np.array([sc[L_XB]]),
            "terrain_height": np.array([self._terrain()[0]]),
            "foot_height": np.array([sc[L_Z]]),
        }


def compiled_plant(ref):
    """The compiled form of a reference reduced plant."""
    if isinstance(ref, HexapodPlant):
        return CompiledHexapod(ref)
    if isinstance(ref, SingleLegPlant):
        return CompiledSingleLeg(ref)
    raise TypeError(f"no compiled form of {type(ref).__name__}")


# -- one compiled closed loop -----------------------------------------------------------------------------------
LOG_ORDER = (
    "F_e",
    "F_d",
    "F_df",
    "F_di",
    "F_dis",
    "theta",
    "theta_hat",
    "gamma",
    "contact",
    "foot_height",
    "terrain_height",
    "foot_x",
    "cmd_velocity",
    "cmd_position",
    "F_sensor",
    "mode",
    "rejected",
)
assert set(LOG_ORDER) == set(SIGNALS)
_DIAG_ROWS = {name: core.DIAGNOSTICS.index(name) for name in core.DIAGNOSTICS}


@kernel
def _target(t, f0, step_t, step_d):
    out = f0
    for k in range(step_t.shape[0]):
        if t >= step_t[k] - 1e-12:
            out += step_d[k]
    return out


@kernel
def _log_common(k, log, time, t, force, f_d, v, x, diag):
    time[k] = t
    n = force.shape[0]
    for j in range(n):
        log[0, k, j] = force[j]
        log[1, k, j] = f_d
        log[2, k, j] = diag[4, 0, j]  # F_df
        log[3, k, j] = diag[5, 0, j]  # F_di
        log[4, k, j] = diag[2, 0, j]  # F_dis
        log[5, k, j] = diag[0, 0, j]  # theta
        log[6, k, j] = diag[1, 0, j]  # theta_hat
        log[7, k, j] = diag[3, 0, j]  # gamma
        log[8, k, j] = diag[6, 0, j]  # contact
        log[12, k, j] = v[0, j]
        log[13, k, j] = x[0, j]
        log[14, k, j] = force[j]  # no faults in the compiled loop: the reading is the force
        log[15, k, j] = diag[7, 0, j]
        log[16, k, j] = diag[8, 0, j]


@kernel
def _log_user(k, user_log, user):
    """Period k's diagnostics of a compiled controller of the API (``user[3]``, (n_diag, n)) into
    ``user_log`` (n_diag, periods, n); nothing for a built-in (``user`` None)."""
    if user is None:
        return
    udiag = user[3]
    for i in range(udiag.shape[0]):
        for j in range(udiag.shape[1]):
            user_log[i, k, j] = udiag[i, j]


@kernel
def _loop_buffers(n, order):
    """One robot's measurement, target, output and work buffers for a compiled loop over n legs
    (the body measurement starts at zero: the single leg never fills it)."""
    m = (
        np.empty((1, n)),
        np.empty((1, n)),
        np.empty((1, n)),
        np.empty((1, n)),
        np.empty(1),
        np.zeros((1, 8)),
        np.empty(1),
        np.empty(1),
    )
    out = (np.empty((1, n)), np.empty((1, n)), np.empty((1, n)), np.zeros(1, dtype=np.bool_), np.empty((9, 1, n)))
    return m + out + (core.scratch(n, order),)


@kernel
def hex_loop(
    k0,
    k1,
    n_total,
    cf,
    ci,
    cs,
    sc,
    legs,
    hp,
    px,
    py,
    tt,
    f0,
    step_t,
    step_d,
    period,
    log,
    body_log,
    time,
    stuck,
    vlimit,
    no_contact,
    ext,
    stage,
    user,
    user_log,
):
    """Control periods k0…k1−1 of a fault-free six-leg run (runner.simulate, compiled).  ``ext``, ``stage``,
    ``user``: a compiled controller of the API (`vtfic.control.compiled.step_with`), whose diagnostics each
    period go to ``user_log`` (k, n, 6); `vtfic.control.compiled.NO_EXTERNAL`, None, None, None for a
    built-in."""
    force, rel, vel, slope, speed, body, tm, tgt, v, x, a, stop, diag, work = _loop_buffers(6, cs.pred_w.shape[2])
    for k in range(k0, k1):
        t = sc[H_T]
        f_d = _target(t, f0, step_t, step_d)
        for j in range(6):
            force[0, j], rel[0, j], vel[0, j], slope[0, j] = legs[2, j], legs[0, j] - hp[HP_R], legs[1, j], legs[4, j]
        speed[0] = sc[H_SPEED]
        body[0, 0], body[0, 1], body[0, 2], body[0, 3], body[0, 4] = (
            sc[H_Z],
            sc[H_PITCH],
            sc[H_ROLL],
            sc[H_PR],
            sc[H_RR],
        )
        body[0, 5], body[0, 6] = 0.0, 0.0  # the ideal accelerometer (HexapodPlant._measurement)
        body[0, 7] = np.sum(legs[2]) / hp[HP_MASS]
        tm[0] = t
        tgt[0] = f_d
        core.step_with(
            cf,
            ci,
            cs,
            force,
            rel,
            vel,
            slope,
            speed,
            body,
            tm,
            tgt,
            True,
            v,
            x,
            a,
            stop,
            diag,
            work,
            ext,
            stage,
            user,
        )
        _log_common(k, log, time, t, force[0], f_d, v, x, diag)
        _log_user(k, user_log, user)
        sp, sr = math.sin(sc[H_PITCH]), math.sin(sc[H_ROLL])
        for j in range(6):
            log[9, k, j] = sc[H_Z] + px[j] * sp + py[j] * sr + legs[0, j] - hp[HP_R]
            log[10, k, j] = legs[3, j]
            log[11, k, j] = sc[H_XB] + px[j]
        body_log[0, k], body_log[1, k], body_log[2, k] = sc[H_Z], sc[H_PITCH], sc[H_ROLL]
        if k < n_total - 1:
            hex_step(sc, legs, hp, px, py, tt, v[0], stop[0], period, stuck, vlimit, no_contact)


@kernel
def leg_loop(
    k0, k1, n_total, cf, ci, cs, sc, lp, tt, f0, step_t, step_d, period, log, time, ext, stage, user, user_log
):
    """Control periods k0…k1−1 of a fault-free single-leg run (runner.simulate, compiled); ``ext`` …
    ``user_log`` as in `hex_loop`."""
    force, rel, vel, slope, speed, body, tm, tgt, v, x, a, stop, diag, work = _loop_buffers(1, cs.pred_w.shape[2])
    tmp = np.empty(3)
    for k in range(k0, k1):
        t = sc[L_T]
        f_d = _target(t, f0, step_t, step_d)
        sample(tt, 0, sc[L_XB], tmp)
        force[0, 0], rel[0, 0], vel[0, 0], slope[0, 0] = sc[L_F], sc[L_Z], sc[L_ZD], tmp[1]
        speed[0] = sc[L_SPEED]
        tm[0] = t
        tgt[0] = f_d
        core.step_with(
            cf,
            ci,
            cs,
            force,
            rel,
            vel,
            slope,
            speed,
            body,
            tm,
            tgt,
            False,
            v,
            x,
            a,
            stop,
            diag,
            work,
            ext,
            stage,
            user,
        )
        _log_common(k, log, time, t, force[0], f_d, v, x, diag)
        _log_user(k, user_log, user)
        log[9, k, 0] = sc[L_Z]
        log[10, k, 0] = tmp[0]
        log[11, k, 0] = sc[L_XB]
        if k < n_total - 1:
            leg_step(sc, lp, tt, v[0, 0], x[0, 0], stop[0], period, False, np.inf, False)


CHUNK = 500  # control periods between progress reports


class HexRobot(NamedTuple):
    """Everything one six-leg robot's compiled loop reads and writes (the arguments of `hex_loop`)."""

    n: int
    cf: np.ndarray
    ci: np.ndarray
    cs: core.ControllerState
    sc: np.ndarray
    legs: np.ndarray
    hp: np.ndarray
    px: np.ndarray
    py: np.ndarray
    tt: TerrainTables
    f0: float
    step_t: np.ndarray
    step_d: np.ndarray
    period: float
    log: np.ndarray
    body_log: np.ndarray
    time: np.ndarray
    stuck: np.ndarray
    vlimit: np.ndarray
    no_contact: np.ndarray
    ext: np.ndarray
    stage: tuple | None
    user: tuple | None
    user_log: np.ndarray | None


class LegRobot(NamedTuple):
    """Everything one single-leg compiled loop reads and writes (the arguments of `leg_loop`)."""

    n: int
    cf: np.ndarray
    ci: np.ndarray
    cs: core.ControllerState
    sc: np.ndarray
    lp: np.ndarray
    tt: TerrainTables
    f0: float
    step_t: np.ndarray
    step_d: np.ndarray
    period: float
    log: np.ndarray
    time: np.ndarray
    ext: np.ndarray
    stage: tuple | None
    user: tuple | None
    user_log: np.ndarray | None


@kernel(nogil=True)
def hex_span(r, k0, k1):
    """Periods k0 … k1 − 1 of a six-leg robot's run (the GIL released, so a batch's threads share the cores)."""
    hex_loop(
        k0,
        k1,
        r.n,
        r.cf,
        r.ci,
        r.cs,
        r.sc,
        r.legs,
        r.hp,
        r.px,
        r.py,
        r.tt,
        r.f0,
        r.step_t,
        r.step_d,
        r.period,
        r.log,
        r.body_log,
        r.time,
        r.stuck,
        r.vlimit,
        r.no_contact,
        r.ext,
        r.stage,
        r.user,
        r.user_log,
    )


@kernel(nogil=True)
def leg_span(r, k0, k1):
    """`hex_span` for a single-leg robot."""
    leg_loop(
        k0,
        k1,
        r.n,
        r.cf,
        r.ci,
        r.cs,
        r.sc,
        r.lp,
        r.tt,
        r.f0,
        r.step_t,
        r.step_d,
        r.period,
        r.log,
        r.time,
        r.ext,
        r.stage,
        r.user,
        r.user_log,
    )


def targets(resolved) -> tuple[float, np.ndarray, np.ndarray]:
    """The nominal target force F^d [N] and its steps' times [s] and sizes [N], as the compiled loops' `_target`
    reads them."""
    steps = resolved.target_steps
    return (
        float(resolved.params.target_force),
        np.array([s[0] for s in steps], float),
        np.array([s[1] for s in steps], float),
    )


def prepare(plant: CompiledHexapod | CompiledSingleLeg, controller, resolved) -> HexRobot | LegRobot:
    """Reset a compiled plant and controller and allocate the logs of one run (``simulate``'s start)."""
    period = controller.params.period
    substeps(period, plant.dt)
    n = period_count(resolved.duration, period)
    meas = plant.reset()
    controller.reset(meas)
    legs = len(plant.leg_names)
    log = np.empty((len(LOG_ORDER), n, legs))
    time = np.empty(n)
    f0, step_t, step_d = targets(resolved)
    # a controller of the API (api.Wrapped) runs its safety stack's kernels with its own step
    stack = getattr(controller, "inner", controller)
    cf, ci, cs = stack.packed.f, stack.packed.i, stack.state
    api_loop = getattr(controller, "compiled_loop", None)
    ext, stage, user, user_log = (
        (core.NO_EXTERNAL, None, None, None) if api_loop is None else api_loop(n, plant.terrain_slope)
    )
    if isinstance(plant, CompiledHexapod):
        f = plant.faults
        return HexRobot(
            n,
            cf,
            ci,
            cs,
            plant.sc,
            plant.legs,
            plant.hp,
            plant.px,
            plant.py,
            plant.tt,
            f0,
            step_t,
            step_d,
            period,
            log,
            np.empty((3, n)),
            time,
            f.stuck,
            np.asarray(f.velocity_limit, float),
            f.no_contact,
            ext,
            stage,
            user,
            user_log,
        )
    return LegRobot(
        n, cf, ci, cs, plant.sc, plant.lp, plant.tt, f0, step_t, step_d, period, log, time, ext, stage, user, user_log
    )


class _StepExceptions:
    """The first exception a compiled step (`vtfic.control.api.compiled_step`) raised in each robot's loop.

    numba's call of a first-class function cannot pass an exception up: it hands it to
    ``sys.unraisablehook`` and goes on.  While loops run (``with STEP_EXCEPTIONS:``), the hook keeps, for
    the robot the calling thread runs (`running`), the first exception with the time of its period (the
    step's ``info[1]``, set for that period); `finish` turns it into the run's failure, or raises it again if
    it is a ``KeyboardInterrupt`` (Ctrl-C while a plain-Python step was called back)."""

    def __init__(self) -> None:
        self.first: dict[int, tuple[float, BaseException | None]] = {}
        self._local = threading.local()
        self._previous = sys.unraisablehook
        self._depth = 0

    def running(self, robot) -> None:
        """The robot this thread runs next."""
        self._local.robot = robot

    def _hook(self, unraisable) -> None:
        robot = getattr(self._local, "robot", None)
        if robot is None or robot.user is None:
            self._previous(unraisable)
            return
        self.first.setdefault(id(robot), (float(robot.user[4][1]), unraisable.exc_value))

    def __enter__(self):
        if self._depth == 0:  # a nested block (a batch's fallback run) keeps the outer one's hook
            self._previous, sys.unraisablehook = sys.unraisablehook, self._hook
        self._depth += 1
        return self

    def __exit__(self, *exc) -> None:
        self._depth -= 1
        if self._depth == 0:
            sys.unraisablehook = self._previous


STEP_EXCEPTIONS = _StepExceptions()


def finish(robot, plant, controller) -> Result:
    """The trajectory of a run whose loop has finished (``simulate``'s end); ``robot``: a `HexRobot`, a
    `LegRobot` or a `vtfic.sim.mujoco_loop.MujocoRobot` (untyped here: that module imports this one).  A
    compiled step that raised (`STEP_EXCEPTIONS`) fails the run at its period, as the runner's loop does: the
    rows before it, and the failure."""
    plant.close()
    n = robot.n
    failure = None
    raised = STEP_EXCEPTIONS.first.pop(id(robot), None)
    if raised is not None:
        t, exc = raised
        if isinstance(exc, KeyboardInterrupt | SystemExit):  # Ctrl-C in a called-back step: not a failure
            raise exc
        if isinstance(exc, ControllerFailure):  # a plain-Python step's, called back (api.python_bridge)
            n, failure = exc.period, failure_record(exc)
        else:
            n = int(round((t - robot.time[0]) / robot.period))
            why = f"step raised {type(exc).__name__}: {exc} (in the compiled loop)"
            failure = failure_record(ControllerFailure(controller.name, n, t, why))
    signals = {name: robot.log[i][:n] for i, name in enumerate(LOG_ORDER)}
    body = {} if isinstance(robot, LegRobot) else {name: robot.body_log[i][:n] for i, name in enumerate(BODY_SIGNALS)}
    diagnostics: dict[str, np.ndarray] = {}  # a controller of the API's own (the MuJoCo loop runs built-ins only)
    if isinstance(robot, HexRobot | LegRobot) and robot.user is not None:
        diagnostics = controller.logged_diagnostics(robot.user_log)
    return Result(
        time=robot.time[:n],
        leg_names=tuple(plant.leg_names),
        signals=signals,
        counters=run_counters(controller, plant, 0),
        body=body,
        diagnostics={name: values[:n] for name, values in diagnostics.items()},
        failure=failure,
    )


def run_compiled(plant: CompiledHexapod | CompiledSingleLeg, controller, resolved, progress=None) -> Result:
    """A fault-free run as one compiled loop (equal to ``simulate`` with the same plant and controller).  A
    controller of the API whose ``init`` fails goes to ``simulate``, which records the failure as for any run."""
    try:
        robot = prepare(plant, controller, resolved)
    except ControllerFailure:
        # a compiled plant is a Plant (PlantBase): mypy does not match the protocol's attributes on it
        return simulate(cast(Plant, plant), controller, resolved.duration, resolved.target)
    span = hex_span if isinstance(robot, HexRobot) else leg_span
    with STEP_EXCEPTIONS:
        STEP_EXCEPTIONS.running(robot)
        for k0 in range(0, robot.n, CHUNK):
            span(robot, k0, min(robot.n, k0 + CHUNK))
            if id(robot) in STEP_EXCEPTIONS.first:  # a compiled step raised: the run stops there
                break
            if progress is not None:
                progress(k0 / robot.n)
    return finish(robot, plant, controller)


def run_robots(robots: list, workers: int = 1) -> None:
    """Run the whole loops of prepared robots of one kind, on ``workers`` threads (each calls the compiled
    loop of one robot after another, the GIL released while it runs, so the threads run on separate cores).

    Each robot is one call from Python (about 25 µs to unbox its arrays, against milliseconds of loop), not
    one compiled call over a ``numba.typed.List`` of robots: the typed list's methods are compiled afresh in
    every process (numba does not cache them), 5 s of every batch process's start on the 2-core machine."""
    if not robots:
        return
    kind = type(robots[0])
    if any(type(r) is not kind for r in robots):
        raise TypeError("run_robots: every robot of one batch must be of one plant kind")
    span = hex_span if kind is HexRobot else leg_span
    workers = max(1, min(int(workers), len(robots)))

    def share(first: int) -> None:
        for r in robots[first::workers]:
            STEP_EXCEPTIONS.running(r)
            span(r, 0, r.n)

    with STEP_EXCEPTIONS:
        if workers == 1:
            share(0)
            return
        with ThreadPoolExecutor(workers) as pool:
            for fut in [pool.submit(share, w) for w in range(workers)]:
                fut.result()


# -- a batch of robots stepped from outside (vtfic.gym) -----------------------------------------------------------
#: rows of a batch's per-robot signals at the period's start (what a run logs beside the measurement)
(SIG_FOOT_HEIGHT, SIG_TERRAIN, SIG_FOOT_X) = range(3)
#: a batch's per-robot sums over the periods of one step (the reward's terms)
(SUM_FORCE, SUM_ATTITUDE, SUM_EFFORT) = range(3)
#: the parameters of a step's outcome (vtfic.gym.config.Layout.outcome_parameters: scales, weights, limits)
(
    OP_F0,
    OP_VLIM,
    OP_DIAG,
    OP_W_FORCE,
    OP_W_ATTITUDE,
    OP_W_EFFORT,
    OP_ATT_SCALE,
    OP_TIP,
    OP_HEIGHT,
    OP_ANGLE,
    OP_RATE,
    OP_SPEED,
    OP_THETA,
    OP_SIZE,
) = range(14)


@kernel
def _robot_terrain(tf, ti, toff, ioff, b):
    """Robot ``b``'s terrain tables out of a batch's concatenated ones."""
    return TerrainTables(tf[toff[b] : toff[b + 1]], ti[ioff[b] : ioff[b + 1]])


@kernel
def step_sums(sums, b, force, f_d, v, pitch, roll, op):
    """Add one period's reward terms of robot ``b`` to ``sums`` (vtfic.gym.config's reward): the mean squared
    force deviation (F^e − F^d)/F^d, (β² + α²)/θ_0² and the mean squared foot velocity Ẋ^c/v_lim."""
    dev = 0.0
    eff = 0.0
    n = force.shape[0]
    for j in range(n):
        e = (force[j] - f_d) / f_d
        dev += e * e
        u = v[j] / op[OP_VLIM]
        eff += u * u
    sums[b, SUM_FORCE] += dev / n
    sums[b, SUM_ATTITUDE] += (pitch * pitch + roll * roll) / (op[OP_ATT_SCALE] * op[OP_ATT_SCALE])
    sums[b, SUM_EFFORT] += eff / n


@kernel
def outcome(b, op, force, rel, rel0, vel, modes, body, z0, speed, target, diag, stop, sums, periods, obs, reward, done):
    """Robot ``b``'s observation row, reward and end after a step (the layout of vtfic.gym.config's docstring).

    ``body`` (5,): z, β, α, β̇, α̇ (empty for the single leg); ``diag`` the controller's diagnostics (9, B, n);
    ``sums`` the reward's terms over the step's ``periods``."""
    n = force.shape[0]
    k = 0
    for j in range(n):
        obs[b, k] = (force[j] - target) / target
        obs[b, k + n] = (rel[j] - rel0[j]) / op[OP_HEIGHT]
        obs[b, k + 2 * n] = vel[j] / op[OP_VLIM]
        obs[b, k + 3 * n] = modes[j] / 4.0
        k += 1
    k = 4 * n
    tipped = False
    if body.shape[0] > 0:
        obs[b, k] = (body[0] - z0) / op[OP_HEIGHT]
        obs[b, k + 1] = body[1] / op[OP_ANGLE]
        obs[b, k + 2] = body[2] / op[OP_ANGLE]
        obs[b, k + 3] = body[3] / op[OP_RATE]
        obs[b, k + 4] = body[4] / op[OP_RATE]
        k += 5
        tipped = abs(body[1]) > op[OP_TIP] or abs(body[2]) > op[OP_TIP]
    obs[b, k] = speed / op[OP_SPEED]
    obs[b, k + 1] = (target - op[OP_F0]) / op[OP_F0]
    k += 2
    if op[OP_DIAG] > 0.0:
        for j in range(n):
            obs[b, k + j] = (diag[5, b, j] - target) / target
            obs[b, k + n + j] = diag[2, b, j] / target
            obs[b, k + 2 * n + j] = diag[1, b, j] / op[OP_THETA]
    reward[b] = (
        -(
            op[OP_W_FORCE] * sums[b, SUM_FORCE]
            + op[OP_W_ATTITUDE] * sums[b, SUM_ATTITUDE]
            + op[OP_W_EFFORT] * sums[b, SUM_EFFORT]
        )
        / periods
    )
    done[b] = stop or tipped


@kernel(nogil=True)
def hex_batch(
    cf,
    ci,
    cs,
    sc,
    legs,
    hp,
    px,
    py,
    tf,
    ti,
    toff,
    ioff,
    target,
    ext,
    level,
    period,
    periods,
    stuck,
    vlimit,
    no_contact,
    m_force,
    m_rel,
    m_vel,
    m_slope,
    m_speed,
    m_body,
    m_time,
    out_v,
    out_x,
    out_a,
    out_stop,
    diag,
    work,
    sig,
    sums,
    op,
    reward_periods,
    rel0,
    z0,
    obs_target,
    obs,
    reward,
    done,
    ahead,
    view,
):
    """``periods`` control periods of B six-leg robots: each period one batch step of the controller, whose
    per-leg output ``ext`` (B, 6) enters at ``level`` (2 foot velocities, 3 target offsets; see
    `vtfic.control.compiled.step_with`), then each robot's plant step (`hex_step`); then each
    robot's `outcome` (its reward over ``reward_periods`` periods of ``sums``, which this adds to; its
    observation against the target ``obs_target`` (B,) [N] of the time it ends at).

    The measurement buffers ``m_*`` hold what the controller last saw, ``sig`` (B, 3, 6) the foot's world
    height, the terrain under it and its x [m] at that period's start (a run's logged signals).  ``ahead``
    (A,) [m]: the terrain's height under each leg that far ahead of the foot, relative to the foot's
    terrain, into ``view`` (B, 6, A) (the privileged observation)."""
    B = sc.shape[0]
    tmp = np.empty(3)
    for _ in range(periods):
        for b in range(B):
            for j in range(6):
                m_force[b, j], m_rel[b, j] = legs[b, 2, j], legs[b, 0, j] - hp[b, HP_R]
                m_vel[b, j], m_slope[b, j] = legs[b, 1, j], legs[b, 4, j]
            m_speed[b] = sc[b, H_SPEED]
            m_body[b, 0], m_body[b, 1], m_body[b, 2] = sc[b, H_Z], sc[b, H_PITCH], sc[b, H_ROLL]
            m_body[b, 3], m_body[b, 4] = sc[b, H_PR], sc[b, H_RR]
            m_body[b, 5], m_body[b, 6] = 0.0, 0.0  # the ideal accelerometer (HexapodPlant._measurement)
            m_body[b, 7] = np.sum(legs[b, 2]) / hp[b, HP_MASS]
            m_time[b] = sc[b, H_T]
            sp, sr = math.sin(sc[b, H_PITCH]), math.sin(sc[b, H_ROLL])
            for j in range(6):
                sig[b, SIG_FOOT_HEIGHT, j] = sc[b, H_Z] + px[j] * sp + py[j] * sr + legs[b, 0, j] - hp[b, HP_R]
                sig[b, SIG_TERRAIN, j] = legs[b, 3, j]
                sig[b, SIG_FOOT_X, j] = sc[b, H_XB] + px[j]
        core.step_with(
            cf,
            ci,
            cs,
            m_force,
            m_rel,
            m_vel,
            m_slope,
            m_speed,
            m_body,
            m_time,
            target,
            True,
            out_v,
            out_x,
            out_a,
            out_stop,
            diag,
            work,
            ext,
            (level, 0),
            None,
        )
        for b in range(B):
            step_sums(sums, b, m_force[b], target[b], out_v[b], m_body[b, 1], m_body[b, 2], op)
            hex_step(
                sc[b],
                legs[b],
                hp[b],
                px,
                py,
                _robot_terrain(tf, ti, toff, ioff, b),
                out_v[b],
                out_stop[b],
                period,
                stuck[b],
                vlimit[b],
                no_contact[b],
            )
    rel = np.empty(6)
    body = np.empty(5)
    for b in range(B):
        for j in range(6):
            rel[j] = legs[b, 0, j] - hp[b, HP_R]
        body[0], body[1], body[2], body[3], body[4] = (
            sc[b, H_Z],
            sc[b, H_PITCH],
            sc[b, H_ROLL],
            sc[b, H_PR],
            sc[b, H_RR],
        )
        outcome(
            b,
            op,
            legs[b, 2],
            rel,
            rel0[b],
            legs[b, 1],
            cs.leg_i[b, core.LI.MODE],
            body,
            z0[b],
            sc[b, H_SPEED],
            obs_target[b],
            diag,
            out_stop[b],
            sums,
            reward_periods,
            obs,
            reward,
            done,
        )
        tt = _robot_terrain(tf, ti, toff, ioff, b)
        for j in range(6):
            x = sc[b, H_XB] + px[j]
            for q in range(ahead.shape[0]):
                sample(tt, j, x + ahead[q], tmp)
                view[b, j, q] = tmp[0] - legs[b, 3, j]


@kernel(nogil=True)
def leg_batch(
    cf,
    ci,
    cs,
    sc,
    lp,
    tf,
    ti,
    toff,
    ioff,
    target,
    ext,
    level,
    period,
    periods,
    m_force,
    m_rel,
    m_vel,
    m_slope,
    m_speed,
    m_body,
    m_time,
    out_v,
    out_x,
    out_a,
    out_stop,
    diag,
    work,
    sig,
    sums,
    op,
    reward_periods,
    rel0,
    z0,
    obs_target,
    obs,
    reward,
    done,
    ahead,
    view,
):
    """`hex_batch` for B single-leg robots (no body: no attitude term, no tipping)."""
    B = sc.shape[0]
    tmp = np.empty(3)
    for _ in range(periods):
        for b in range(B):
            tt = _robot_terrain(tf, ti, toff, ioff, b)
            sample(tt, 0, sc[b, L_XB], tmp)
            m_force[b, 0], m_rel[b, 0], m_vel[b, 0], m_slope[b, 0] = sc[b, L_F], sc[b, L_Z], sc[b, L_ZD], tmp[1]
            m_speed[b] = sc[b, L_SPEED]
            m_time[b] = sc[b, L_T]
            sig[b, SIG_FOOT_HEIGHT, 0], sig[b, SIG_TERRAIN, 0], sig[b, SIG_FOOT_X, 0] = sc[b, L_Z], tmp[0], sc[b, L_XB]
        core.step_with(
            cf,
            ci,
            cs,
            m_force,
            m_rel,
            m_vel,
            m_slope,
            m_speed,
            m_body,
            m_time,
            target,
            False,
            out_v,
            out_x,
            out_a,
            out_stop,
            diag,
            work,
            ext,
            (level, 0),
            None,
        )
        for b in range(B):
            step_sums(sums, b, m_force[b], target[b], out_v[b], 0.0, 0.0, op)
            leg_step(
                sc[b],
                lp[b],
                _robot_terrain(tf, ti, toff, ioff, b),
                out_v[b, 0],
                out_x[b, 0],
                out_stop[b],
                period,
                False,
                np.inf,
                False,
            )
    one = np.empty(1)
    no_body = np.empty(0)
    for b in range(B):
        force, rel, vel = one.copy(), one.copy(), one.copy()
        force[0], rel[0], vel[0] = sc[b, L_F], sc[b, L_Z], sc[b, L_ZD]
        outcome(
            b,
            op,
            force,
            rel,
            rel0[b],
            vel,
            cs.leg_i[b, core.LI.MODE],
            no_body,
            z0[b],
            sc[b, L_SPEED],
            obs_target[b],
            diag,
            out_stop[b],
            sums,
            reward_periods,
            obs,
            reward,
            done,
        )
        tt = _robot_terrain(tf, ti, toff, ioff, b)
        sample(tt, 0, sc[b, L_XB], tmp)
        here = tmp[0]
        for q in range(ahead.shape[0]):
            sample(tt, 0, sc[b, L_XB] + ahead[q], tmp)
            view[b, 0, q] = tmp[0] - here
