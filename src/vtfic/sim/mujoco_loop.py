"""A fault-free MuJoCo run as one compiled loop: `run_mujoco`, equal to ``simulate`` with the same plant and
controller (``tests/test_mujoco_loop.py``).

Why: the runner's loop (`vtfic.sim.runner.simulate`) spends more time in Python between two ``mj_step`` calls
than MuJoCo spends in them: the controller's call, the measurement's, the plant's step in numpy and the
logging, about 120 % of ``mj_step`` on the 2-core EPYC (docs/mujoco.md).  Here every period is compiled: the
measurement (`vtfic.mujoco.compiled.sense`), the controller's step (`vtfic.control.compiled.step_with`), the
log, the legs' references and servo set-points
(`vtfic.mujoco.compiled.drive`, `MujocoPlant.step`'s own kernel) and ``mj_step`` itself, which the loop calls
through MuJoCo's C library (``ctypes``: the model's and data's addresses, ``MjModel._address``).  MuJoCo's
warning counters and the closed legs' loop closure are checked every ``WARNING_EVERY`` periods, as
`MujocoPlant.step` does.

What still takes the runner's loop (`loop_compiles` is False): injected faults, the forward sensor, video, the
``adrc`` servos, the oracle's wheel-centre slopes, a live log, a plant whose MuJoCo library ctypes cannot
open, and a controller of the API. The last is a choice: this loop's variant for such a controller would be
one more compile of the controller's step (about 50 s on the 2-core machine, in every fresh install that runs
one), and a plain-Python step costs more than the runner's loop around it. A MuJoCo *error* (not a warning)
inside the loop ends the process (MuJoCo's error handler cannot unwind through compiled code); the sweep
engine runs a chunk whose worker died again, then says so.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from ..control import compiled as core
from ..kernels import kernel
from ..mujoco.compiled import (
    B_HEIGHT,
    B_PITCH,
    B_PITCH_RATE,
    B_ROLL,
    B_ROLL_RATE,
    B_SPEED,
    CLOSURE_EVERY,
    WARNING_EVERY,
    closure,
    drive,
    sense,
)
from ..plants.base import STOP_DECELERATION, substeps
from ..terrain.compiled import TerrainTables
from .compiled import CHUNK, LOG_ORDER, _log_common, _loop_buffers, _target, finish, targets
from .runner import period_count

if TYPE_CHECKING:  # MuJoCo is an extra: this module imports it only when a MuJoCo run asks for it
    from ..mujoco.plant import MujocoPlant

#: the loop's own numbers in ``MujocoRobot.sc``: time [s], wheel speed reference [m/s], stroke hits, periods
#: stepped, and the loop-closure residual's max [m], sum [m] and sample count
(M_T, M_SPEED_REF, M_HITS, M_STEPS, M_CLOSURE_MAX, M_CLOSURE_SUM, M_CLOSURE_N) = range(7)
#: ``mj_span``'s return codes at or above zero (below: `sense`'s forward-kinematics failures)
MJ_DONE, MJ_WARNING = 0, 1


@functools.cache
def mj_step_function():
    """MuJoCo's ``mj_step(const mjModel*, mjData*)`` from the C library the Python bindings load, or None where
    ctypes cannot open it (the runner's loop then runs)."""
    from ..mujoco.engine import mujoco

    folder = Path(mujoco.__file__).parent
    for path in sorted(folder.glob("libmujoco.so.*")) + sorted(folder.glob("libmujoco*.dylib")):
        try:
            fn = ctypes.CDLL(str(path)).mj_step
        except (OSError, AttributeError):
            continue
        fn.restype, fn.argtypes = None, (ctypes.c_void_p, ctypes.c_void_p)
        return fn
    return None


class MujocoRobot(NamedTuple):
    """Everything one MuJoCo robot's compiled loop reads and writes (`mj_span`).  The MuJoCo arrays are views of
    the plant's ``MjData``; the references, plate poses and terrain tables are the plant's own arrays, so the
    plant is where the loop left it."""

    n: int
    cf: np.ndarray
    ci: np.ndarray
    cs: core.ControllerState
    model: int  # the mjModel's address
    data: int  # the mjData's address
    substeps: int
    dt: float  # [s] MuJoCo's step
    period: float  # [s]
    sd: np.ndarray  # MjData.sensordata
    xpos: np.ndarray
    xmat: np.ndarray
    qpos: np.ndarray
    ctrl: np.ndarray
    warnings: np.ndarray  # MjData.warning.number (counters since the reset)
    warnings_seen: np.ndarray
    adr: np.ndarray  # sense's sensor addresses
    acc_adr: int
    force_adr: np.ndarray
    wheel_bodies: np.ndarray
    carrier_bodies: np.ndarray
    carrier_qpos: np.ndarray
    rod_bodies: np.ndarray
    plate_bodies: np.ndarray
    struts: np.ndarray  # the struts' actuators
    wheels: np.ndarray  # the wheels' actuators
    R: np.ndarray  # (6, 3, 3) plate rotations
    p: np.ndarray  # (6, 3) plate positions [m]
    R0: np.ndarray  # R and p before this period's forward kinematics (a failure leaves them as they were)
    p0: np.ndarray
    base: np.ndarray
    plate: np.ndarray
    J: np.ndarray
    R_WB: np.ndarray
    fork: float  # [m]
    r: float  # [m] wheel radius
    tt: TerrainTables
    closed: bool
    ref_foot: np.ndarray  # [m]
    ref_rate: np.ndarray  # [m/s]
    lengths: np.ndarray  # [m] the servos' last reference lengths
    stuck: np.ndarray  # no stuck leg: a faulty run takes the runner's loop
    lag: float
    foot_lo: float  # [m]
    foot_hi: float  # [m]
    offset2: np.ndarray  # [m²]
    lead: float  # [s] kv/kp
    velocity_limit: float  # [m/s]
    foot: np.ndarray  # the measurement, sense's outputs: foot height [m]
    rate: np.ndarray  # [m/s]
    force: np.ndarray  # [N]
    hub_x: np.ndarray  # [m]
    h: np.ndarray  # [m]
    s: np.ndarray  # [-]
    body: np.ndarray  # sense's body values
    sc: np.ndarray  # M_* numbers
    f0: float
    step_t: np.ndarray
    step_d: np.ndarray
    log: np.ndarray
    body_log: np.ndarray
    time: np.ndarray


@kernel
def mj_span(rb, mj_step, k0, k1):
    """Control periods k0 … k1 − 1 of a fault-free MuJoCo run (`runner.simulate` with `MujocoPlant.step`,
    compiled; module docstring).  Returns `MJ_DONE`, `MJ_WARNING` (MuJoCo counted a warning: the caller raises
    it) or `sense`'s code of a failed forward kinematics, each right after the period where it happened."""
    force, rel, vel, slope, speed, body, tm, tgt, v, x, a, stop, diag, work = _loop_buffers(6, rb.cs.pred_w.shape[2])
    sc, log, sd, ctrl = rb.sc, rb.log, rb.sd, rb.ctrl
    cmd = np.empty(6)
    for k in range(k0, k1):
        t = sc[M_T]
        f_d = _target(t, rb.f0, rb.step_t, rb.step_d)
        for j in range(6):
            force[0, j], rel[0, j], vel[0, j], slope[0, j] = rb.force[j], rb.foot[j], rb.rate[j], rb.s[j]
        speed[0] = rb.body[B_SPEED]
        body[0, 0], body[0, 1], body[0, 2] = rb.body[B_HEIGHT], rb.body[B_PITCH], rb.body[B_ROLL]
        body[0, 3], body[0, 4] = rb.body[B_PITCH_RATE], rb.body[B_ROLL_RATE]
        for c in range(3):
            body[0, 5 + c] = sd[rb.acc_adr + c]
        tm[0] = t
        tgt[0] = f_d
        core.step_with(
            rb.cf,
            rb.ci,
            rb.cs,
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
            core.NO_EXTERNAL,
            None,
            None,
        )
        _log_common(k, log, rb.time, t, force[0], f_d, v, x, diag)
        for j in range(6):  # MujocoPlant.signals: the foot's world height, the terrain and the hub under it
            c = rb.carrier_bodies[j]
            log[9, k, j] = rb.xpos[c, 2] - rb.qpos[rb.carrier_qpos[j]] * rb.xmat[c, 8] - rb.r
            log[10, k, j] = rb.h[j]
            log[11, k, j] = rb.hub_x[j]
        rb.body_log[0, k], rb.body_log[1, k], rb.body_log[2, k] = body[0, 0], body[0, 1], body[0, 2]
        if k == rb.n - 1:
            break
        vl = rb.velocity_limit
        for j in range(6):
            cmd[j] = min(max(v[0, j], -vl), vl)
        sc[M_HITS] += drive(
            rb.ref_foot,
            rb.ref_rate,
            rb.lengths,
            cmd,
            rb.stuck,
            rb.period,
            rb.lag,
            rb.foot_lo,
            rb.foot_hi,
            rb.offset2,
            rb.r,
            rb.fork,
            rb.lead,
            ctrl,
            rb.struts,
            True,
        )
        if stop[0]:
            sc[M_SPEED_REF] = max(0.0, sc[M_SPEED_REF] - STOP_DECELERATION * rb.period)
        for j in range(6):
            ctrl[rb.wheels[j]] = sc[M_SPEED_REF] / rb.r
        for _ in range(rb.substeps):
            mj_step(rb.model, rb.data)
        sc[M_T] += rb.substeps * rb.dt
        sc[M_STEPS] += 1
        steps = int(sc[M_STEPS])
        if steps % WARNING_EVERY == 0:
            for i in range(rb.warnings.shape[0]):
                if rb.warnings[i] != rb.warnings_seen[i]:
                    return MJ_WARNING
        if rb.closed and steps % CLOSURE_EVERY == 0:
            gap = closure(rb.xpos, rb.xmat, rb.rod_bodies, rb.plate_bodies, rb.plate)
            sc[M_CLOSURE_MAX] = max(sc[M_CLOSURE_MAX], gap)
            sc[M_CLOSURE_SUM] += gap
            sc[M_CLOSURE_N] += 1
        rb.R0[:] = rb.R
        rb.p0[:] = rb.p
        it = sense(
            sd,
            rb.xpos,
            rb.adr,
            rb.force_adr,
            rb.wheel_bodies,
            rb.R,
            rb.p,
            rb.base,
            rb.plate,
            rb.fork,
            rb.r,
            rb.tt,
            rb.J,
            rb.R_WB,
            rb.foot,
            rb.rate,
            rb.force,
            rb.hub_x,
            rb.h,
            rb.s,
            rb.body,
        )
        if it < 0:
            rb.R[:] = rb.R0
            rb.p[:] = rb.p0
            return it
    return MJ_DONE


def loop_compiles(plant: MujocoPlant, controller) -> bool:
    """Whether a fault-free run of ``controller`` on the MuJoCo ``plant`` can be one compiled loop (module
    docstring)."""
    return (
        not hasattr(controller, "compiled_loop")  # a controller of the API (vtfic.control.api.Wrapped)
        and plant.compiled
        and plant.adrc is None
        and plant.preview_sensor is None
        and plant.centre_path is None
        and plant.video is None
        and mj_step_function() is not None
    )


def prepare(plant: MujocoPlant, controller, resolved, duration: float | None = None) -> MujocoRobot:
    """Reset the plant and controller and allocate the logs of one run of ``duration`` [s] (default: the
    scenario's; ``simulate``'s start)."""
    period = controller.params.period
    n_sub = substeps(period, plant.dt)
    n = period_count(resolved.duration if duration is None else duration, period)
    meas = plant.reset()
    controller.reset(meas)
    d, lay, kin = plant.data, plant.layout, plant.kin
    body = np.array([meas.speed, meas.body_height, meas.pitch, meas.roll, meas.pitch_rate, meas.roll_rate], float)
    sc = np.zeros(7)
    sc[M_T], sc[M_SPEED_REF] = plant.t, plant.speed_ref
    lag, lo, hi, offset2, r, fork, lead = plant.drive_constants(period)
    f0, step_t, step_d = targets(resolved)
    return MujocoRobot(
        n=n,
        cf=controller.packed.f,
        ci=controller.packed.i,
        cs=controller.state,
        model=plant.model._address,
        data=d._address,
        substeps=n_sub,
        dt=float(plant.dt),
        period=float(period),
        sd=d.sensordata,
        xpos=d.xpos,
        xmat=d.xmat,
        qpos=d.qpos,
        ctrl=d.ctrl,
        warnings=d.warning.number,
        warnings_seen=plant._warnings,
        adr=plant._adr,
        acc_adr=int(lay.acc_adr),
        force_adr=lay.force_adr,
        wheel_bodies=lay.wheel_bodies,
        carrier_bodies=lay.carrier_bodies,
        carrier_qpos=np.asarray(lay.carrier_qpos, np.int64),
        rod_bodies=lay.rod_bodies if plant.closed else np.zeros(36, np.int64),
        plate_bodies=lay.plate_bodies,
        struts=lay.strut_actuators,
        wheels=lay.wheel_actuators,
        R=plant._R,
        p=plant._p,
        R0=np.empty((6, 3, 3)),
        p0=np.empty((6, 3)),
        base=kin.p_LA_L,
        plate=kin.p_PB_P,
        J=plant._J,
        R_WB=plant._R_WB,
        fork=float(fork),
        r=float(r),
        tt=plant._tables,
        closed=bool(plant.closed),
        ref_foot=plant.ref_foot,
        ref_rate=plant.ref_rate,
        lengths=plant.servo_lengths,
        stuck=np.zeros(6, np.bool_),
        lag=float(lag),
        foot_lo=float(lo),
        foot_hi=float(hi),
        offset2=offset2,
        lead=float(lead),
        velocity_limit=float(plant.velocity_limit),
        foot=np.array(meas.foot_height, float),
        rate=np.array(meas.foot_velocity, float),
        force=np.array(meas.force, float),
        hub_x=plant._hub_x,
        h=plant._h,
        s=np.array(meas.terrain_slope, float),
        body=body,
        sc=sc,
        f0=f0,
        step_t=step_t,
        step_d=step_d,
        log=np.empty((len(LOG_ORDER), n, 6)),
        body_log=np.empty((3, n)),
        time=np.empty(n),
    )


def _hand_back(robot: MujocoRobot, plant: MujocoPlant) -> None:
    """The plant's own numbers where the loop left them (its arrays are the loop's already)."""
    sc = robot.sc
    plant.t, plant.speed_ref = float(sc[M_T]), float(sc[M_SPEED_REF])
    plant.stroke_hits, plant._steps = int(sc[M_HITS]), int(sc[M_STEPS])
    plant.closure_max, plant._closure_sum, plant._closure_n = (
        float(sc[M_CLOSURE_MAX]),
        float(sc[M_CLOSURE_SUM]),
        int(sc[M_CLOSURE_N]),
    )


def run_mujoco(plant: MujocoPlant, controller, resolved, progress=None, duration: float | None = None):
    """A fault-free MuJoCo run as one compiled loop (module docstring), of ``duration`` [s] (default: the
    scenario's); the trajectory as ``simulate`` gives it."""
    robot = prepare(plant, controller, resolved, duration)
    step = mj_step_function()
    for k0 in range(0, robot.n, CHUNK):
        code = mj_span(robot, step, k0, min(robot.n, k0 + CHUNK))
        if code != MJ_DONE:
            _hand_back(robot, plant)
            if code == MJ_WARNING:
                plant._check_warnings()  # raises MujocoWarning, at the period MuJoCo counted it
            plant.kin.forward(plant._lengths(), plant._R, plant._p)  # raises the KinematicsError
            raise AssertionError("the compiled forward kinematics failed where the numpy one converged")
        if progress is not None:
            progress(k0 / robot.n)
    _hand_back(robot, plant)
    return finish(robot, plant, controller)
