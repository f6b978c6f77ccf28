"""The MuJoCo model of the six-leg robot, built in code with ``mujoco.MjSpec``.

One free-floating trunk; on each of the six hexagon positions
(`vtfic.interfaces.leg_positions`) an inverted Stewart leg (`vtfic.kinematics`)
carries a lower plate; below the plate a vertical *passive slide* with
stiffness k^e and damping b^e (the paper's soft ground, made explicit because
MuJoCo's contact parameters cannot express it), a carrier, and a wheel on a
velocity-driven hinge.  The wheel's collision shape is a thin ellipsoid (radius r
in the rolling plane, half the wheel's width across: one contact point, the foot;
a cylinder is drawn).  Terrain comes from
the same `TrackTerrain` as the reduced plant: each
feature becomes a row of thin boxes whose top faces follow the profile every
``terrain_dx`` (the rounded corners included); a random road becomes a
heightfield.  See ``src/vtfic/mujoco/README.md`` for the counts and derivation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np

from ..interfaces import LEGS
from ..terrain.field import TrackTerrain
from .engine import mujoco
from .params import MujocoParams

TERRAIN_DX = 0.02  # [m] box length along x on curved parts of features
MERGE_SLOPE = 1e-4  # [-] neighbouring boxes whose slopes differ less are one box
BOX_THICKNESS = 0.06  # [m]
TRUNK_HALF_SIZE = (0.75, 0.55, 0.08)  # [m] the trunk drawn and its inertia (a solid box)


@dataclass
class Layout:
    """Indices into the compiled model (everything leg-major, legs in ``LEGS`` order)."""

    strut_actuators: np.ndarray  # (36,) actuator ids
    wheel_actuators: np.ndarray  # (6,)
    force_adr: np.ndarray  # (6,) sensordata address of each wheel's contact force (x, y, z)
    length_adr: int  # 36 strut lengths, then 36 rates
    rate_adr: int
    quat_adr: int
    gyro_adr: int
    acc_adr: int  # accelerometer: specific force in the IMU frame (x, y, z)
    pos_adr: int
    linvel_adr: int
    carrier_qpos: np.ndarray  # (6,) soft-ground slide qpos addresses
    carrier_bodies: np.ndarray  # (6,)
    wheel_bodies: np.ndarray  # (6,)
    wheel_geoms: np.ndarray  # (6,)
    plate_bodies: np.ndarray  # (6,)
    trunk: int
    closure_eqs: np.ndarray  # connect equality ids (closed legs)
    rod_bodies: np.ndarray  # (36,) closed legs: rod bodies (for the closure residual)


def _quat_z_to(v: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) rotating +z onto the unit vector v."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, v))
    axis = np.cross(z, v)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    ang = math.atan2(s, c)
    return np.concatenate([[math.cos(ang / 2)], math.sin(ang / 2) * axis / s])


def _quat_mat(q: np.ndarray) -> np.ndarray:
    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, float))
    return out.reshape(3, 3)


def _segments(profile, x0: float, x1: float) -> list[tuple[float, float, float, float]]:
    """The profile as straight pieces (x_a, h_a, x_b, h_b) [m]: sampled every ``TERRAIN_DX``, runs of
    equal slope merged into one piece (a seam between boxes on a straight face would give the
    wheel two contacts and a force ripple), flat ground at zero left out."""
    xs = np.arange(x0, x1 + 1e-9, TERRAIN_DX)
    h = profile.height(xs)
    pieces: list[list[float]] = []
    for i in range(len(xs) - 1):
        if abs(h[i]) < 1e-9 and abs(h[i + 1]) < 1e-9:
            continue
        slope = (h[i + 1] - h[i]) / (xs[i + 1] - xs[i])
        if pieces and abs(pieces[-1][2] - xs[i]) < 1e-12 and abs(pieces[-1][4] - slope) < MERGE_SLOPE:
            pieces[-1][2], pieces[-1][3] = xs[i + 1], h[i + 1]
        else:
            pieces.append([xs[i], h[i], xs[i + 1], h[i + 1], slope])
    return cast(list[tuple[float, float, float, float]], [tuple(p[:4]) for p in pieces])  # (x_a, h_a, x_b, h_b)


def _terrain(spec: mujoco.MjSpec, terrain: TrackTerrain, x_range: tuple[float, float], mu: float) -> None:
    """Ground plane, feature boxes, and a heightfield for a random road."""
    world = spec.worldbody
    x0, x1 = x_range
    ground = dict(friction=[mu, 0.005, 0.0001], rgba=[0.55, 0.5, 0.42, 1])
    if terrain.road is None:
        world.add_geom(
            name="ground",
            type=mujoco.mjtGeom.mjGEOM_PLANE,
            size=[x1 - x0 + 20, 10, 0.1],
            pos=[0.5 * (x0 + x1), 0, 0],
            **ground,
        )
    else:
        road = terrain.road
        xs = road.x[(road.x >= x0 - 2) & (road.x <= x1 + 2)]
        ys = np.linspace(-1.5, 1.5, 61)
        heights = terrain.height(xs[None, :].repeat(len(ys), 0), ys[:, None].repeat(len(xs), 1))
        lo, hi = float(heights.min()), float(heights.max())
        span = max(hi - lo, 1e-6)
        # MuJoCo rescales heightfield data to 0–1 and multiplies by size[2]: pass the data already in
        # 0–1 and put the minimum at the geom's z, so heights come out exactly
        spec.add_hfield(
            name="road",
            nrow=len(ys),
            ncol=len(xs),
            size=[0.5 * (xs[-1] - xs[0]), 1.5, span, 0.1],
            userdata=((heights - lo) / span).ravel().tolist(),
        )
        world.add_geom(
            name="ground",
            type=mujoco.mjtGeom.mjGEOM_HFIELD,
            hfieldname="road",
            pos=[0.5 * (xs[0] + xs[-1]), 0, lo],
            **ground,
        )
    for k, feat in enumerate(terrain.features):
        for i, (xa, ha, xb, hb) in enumerate(_segments(feat.profile, x0 - 2.0, x1 + 2.0)):
            dx, dh = xb - xa, hb - ha
            length = math.hypot(dx, dh)
            phi = math.atan2(dh, dx)
            normal = np.array([-math.sin(phi), 0.0, math.cos(phi)])
            mid = np.array([0.5 * (xa + xb), feat.y_center, 0.5 * (ha + hb)])
            world.add_geom(
                name=f"feature{k}_box{i}",
                type=mujoco.mjtGeom.mjGEOM_BOX,
                size=[0.5 * length, 0.5 * feat.width, 0.5 * BOX_THICKNESS],
                pos=mid - 0.5 * BOX_THICKNESS * normal,
                quat=[math.cos(-phi / 2), 0.0, math.sin(-phi / 2), 0.0],
                **{**ground, "rgba": [0.75, 0.6, 0.35, 1]},
            )


def build_spec(
    p: MujocoParams,
    terrain: TrackTerrain,
    x_range: tuple[float, float],
    *,
    mass: float,
    leg_x: np.ndarray,
    leg_y: np.ndarray,
    wheel_radius: float,
    k_e: float,
    b_e: float,
    dt: float,
) -> mujoco.MjSpec:
    """The model as an MjSpec: total mass ``mass`` [kg] (trunk = the rest after the legs), legs at
    (leg_x, leg_y) [m], soft ground k^e [N/m], b^e [N·s/m], time step ``dt`` [s].

    The trunk's inertia is a solid box of its mass; the legs add theirs, so the
    whole robot's inertia (`composite_inertia`) is larger than the reduced
    plant's default — the cross-check runs the reduced plant with this one.
    """
    geo = p.geometry
    spec = mujoco.MjSpec()
    spec.modelname = f"vtfic_hexapod_{p.legs}"
    opt = spec.option
    opt.timestep = dt
    opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    opt.iterations, opt.ls_iterations = 50, 20
    spec.visual.map.force = 2e-4  # contact-force arrows: 0.2 m per kN
    spec.stat.extent = 2.5
    _terrain(spec, terrain, x_range, p.friction)
    spec.worldbody.add_light(
        name="sun",
        pos=[0, 0, 6],
        dir=[0.2, 0.3, -1],
        diffuse=[0.9, 0.9, 0.9],
        type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
        castshadow=False,
    )

    closed = p.legs == "closed"
    housing, rod = p.housing_mass, p.rod_mass
    struts = 6 * (housing + rod)  # per leg
    trunk_mass = mass - 6 * (struts + p.plate_mass + p.carrier_mass + p.wheel_mass)
    if trunk_mass <= 0:
        raise ValueError(f"plant mass = {mass} kg: the legs alone weigh {mass - trunk_mass:.1f} kg [kg]")
    plate_mass = p.plate_mass
    if not closed:  # massless tendon struts: half their mass to the plate, half to the trunk
        plate_mass += 0.5 * struts
        trunk_mass += 6 * 0.5 * struts
    depth0 = geo.nominal_depth
    trunk = spec.worldbody.add_body(name="trunk", pos=[0, 0, 1.0])
    trunk.add_freejoint(name="root")
    a, b, c = 2 * np.array(TRUNK_HALF_SIZE)  # a solid box of the trunk's mass
    _inertial(
        trunk,
        trunk_mass,
        [trunk_mass * (b * b + c * c) / 12, trunk_mass * (a * a + c * c) / 12, trunk_mass * (a * a + b * b) / 12],
    )
    trunk.add_geom(
        name="trunk_box",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=list(TRUNK_HALF_SIZE),
        pos=[0, 0, 0.1],
        contype=0,
        conaffinity=0,
        mass=0,
        rgba=[0.25, 0.35, 0.55, 0.45],
    )
    trunk.add_site(name="imu", pos=[0, 0, 0])
    A, Bp = geo.base_anchors(), geo.plate_anchors()
    no_collide = dict(contype=0, conaffinity=0)
    for i, leg in enumerate(LEGS):
        hip = np.array([leg_x[i], leg_y[i], 0.0])
        trunk.add_geom(
            name=f"{leg}_base",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[geo.base_radius + 0.02, 0.01],
            pos=hip + [0, 0, 0.01],
            mass=0,
            rgba=[0.6, 0.6, 0.65, 1],
            **no_collide,
        )
        plate_pos = hip + [0, 0, -depth0]
        if closed:
            plate = None
            for j in range(6):
                a, b = hip + A[j], plate_pos + Bp[j]
                length = float(np.linalg.norm(b - a))
                up = (a - b) / length
                q = _quat_z_to(up)
                cyl = trunk.add_body(name=f"{leg}_cyl{j}", pos=a, quat=q)
                cyl.add_joint(name=f"{leg}_u{j}a", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[1, 0, 0])
                cyl.add_joint(name=f"{leg}_u{j}b", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
                cyl.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                    fromto=[0, 0, 0, 0, 0, -0.3],
                    size=[0.03, 0, 0],
                    mass=housing,
                    rgba=[0.8, 0.8, 0.82, 1],
                    **no_collide,
                )
                rbody = cyl.add_body(name=f"{leg}_rod{j}", pos=[0, 0, -length])
                rbody.add_joint(
                    name=f"{leg}_slide{j}",
                    type=mujoco.mjtJoint.mjJNT_SLIDE,
                    axis=[0, 0, -1],
                    ref=length,
                    range=list(geo.stroke),
                    limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                    armature=p.cylinder_armature,
                )
                rbody.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_CAPSULE,
                    fromto=[0, 0, 0, 0, 0, 0.35],
                    size=[0.018, 0, 0],
                    mass=rod,
                    rgba=[0.3, 0.3, 0.3, 1],
                    **no_collide,
                )
                if j == 0:  # the plate hangs on strut 0's ball; struts 1–5 close on it by connect
                    R_rod = _quat_mat(q)
                    plate = rbody.add_body(name=f"{leg}_plate", pos=R_rod.T @ (plate_pos - b), quat=_mat_quat(R_rod.T))
                    plate.add_joint(name=f"{leg}_ball0", type=mujoco.mjtJoint.mjJNT_BALL, pos=Bp[0])
                else:
                    eq = spec.add_equality(
                        name=f"{leg}_close{j}",
                        type=mujoco.mjtEq.mjEQ_CONNECT,
                        objtype=mujoco.mjtObj.mjOBJ_BODY,
                        name1=f"{leg}_rod{j}",
                        name2=f"{leg}_plate",
                    )
                    eq.data[:3] = [0.0, 0.0, 0.0]
                    eq.solref = [p.closure_solref, 1.0]
        else:
            plate = trunk.add_body(name=f"{leg}_plate", pos=plate_pos)
            for ax, name in ((0, "x"), (1, "y"), (2, "z")):
                axis = [0.0, 0.0, 0.0]
                axis[ax] = 1.0
                plate.add_joint(name=f"{leg}_plate_{name}", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=axis)
            plate.add_joint(name=f"{leg}_plate_rot", type=mujoco.mjtJoint.mjJNT_BALL)
            for j in range(6):
                trunk.add_site(name=f"{leg}_a{j}", pos=hip + A[j])
                plate.add_site(name=f"{leg}_b{j}", pos=Bp[j])
                ten = spec.add_tendon(
                    name=f"{leg}_strut{j}",
                    range=list(geo.stroke),
                    limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                    width=0.02,
                    armature=p.cylinder_armature,
                    rgba=[0.8, 0.8, 0.82, 1],
                )
                ten.wrap_site(f"{leg}_a{j}")
                ten.wrap_site(f"{leg}_b{j}")
        assert plate is not None  # closed legs: set at j == 0 of the loop over the six struts
        _inertial(plate, plate_mass, [0.03, 0.03, 0.05])
        plate.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[geo.plate_radius + 0.02, 0.012],
            mass=0,
            rgba=[0.6, 0.6, 0.65, 1],
            **no_collide,
        )
        carrier = plate.add_body(name=f"{leg}_carrier", pos=[0, 0, -geo.fork_length])
        carrier.add_joint(
            name=f"{leg}_ground",
            type=mujoco.mjtJoint.mjJNT_SLIDE,
            axis=[0, 0, 1],
            stiffness=[k_e, 0, 0],
            damping=[b_e, 0, 0],
            springref=0.0,
        )
        _inertial(carrier, p.carrier_mass, [0.005, 0.005, 0.005])
        wheel = carrier.add_body(name=f"{leg}_wheel")
        wheel.add_joint(name=f"{leg}_spin", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
        iw = 0.5 * p.wheel_mass * wheel_radius**2
        _inertial(wheel, p.wheel_mass, [0.5 * iw, iw, 0.5 * iw])
        # collision: a thin ellipsoid — round (radius r) in the rolling plane, w/2 across.  A sphere is
        # 2r = 0.4 m wide and touched the features on the neighbouring track; a cylinder chattered on
        # the boxes' edges (many contacts, the robot pitched by tens of degrees).
        wheel.add_geom(
            name=f"{leg}_wheel",
            type=mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            size=[wheel_radius, 0.5 * p.wheel_width, wheel_radius],
            friction=[p.friction, 0.005, 0.0001],
            solref=[p.contact_solref, 1.0],
            priority=1,
            mass=0,
            group=3,
            rgba=[0.1, 0.1, 0.1, 0.0],
        )
        wheel.add_geom(
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[wheel_radius, 0.5 * p.wheel_width, 0],
            quat=[math.cos(math.pi / 4), math.sin(math.pi / 4), 0, 0],
            mass=0,
            rgba=[0.12, 0.12, 0.12, 1],
            **no_collide,
        )
    _actuators_and_sensors(spec, p, closed, wheel_radius)
    return spec


def _inertial(body, mass: float, inertia) -> None:
    """Explicit mass [kg] and principal inertia [kg·m²] at the body's origin (an unset ``ipos`` is not
    the origin: it must be given)."""
    body.mass, body.inertia = mass, list(inertia)
    body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    body.explicitinertial = True


def _mat_quat(R: np.ndarray) -> np.ndarray:
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, float).ravel())
    return q


def _actuators_and_sensors(spec: mujoco.MjSpec, p: MujocoParams, closed: bool, wheel_radius: float) -> None:
    s = p.servo
    trn = mujoco.mjtTrn.mjTRN_JOINT if closed else mujoco.mjtTrn.mjTRN_TENDON
    for leg in LEGS:
        for j in range(6):
            act = spec.add_actuator(
                name=f"{leg}_cyl{j}", trntype=trn, target=f"{leg}_slide{j}" if closed else f"{leg}_strut{j}"
            )
            if s.kind == "pd":
                act.set_to_position(kp=s.kp, kv=s.kv)
            else:
                act.set_to_motor()
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            act.forcerange = [-s.force_limit, s.force_limit]
    for leg in LEGS:
        act = spec.add_actuator(name=f"{leg}_drive", trntype=mujoco.mjtTrn.mjTRN_JOINT, target=f"{leg}_spin")
        act.set_to_velocity(kv=p.wheel_gain)
    S = mujoco.mjtSensor
    for leg in LEGS:
        # found + force, net force in the world frame; the wheel as the second geom gives the force ON it
        spec.add_sensor(
            name=f"{leg}_force",
            type=S.mjSENS_CONTACT,
            reftype=mujoco.mjtObj.mjOBJ_GEOM,
            refname=f"{leg}_wheel",
            intprm=[3, 3, 1],
        )
    kind = (S.mjSENS_JOINTPOS, S.mjSENS_JOINTVEL) if closed else (S.mjSENS_TENDONPOS, S.mjSENS_TENDONVEL)
    obj = mujoco.mjtObj.mjOBJ_JOINT if closed else mujoco.mjtObj.mjOBJ_TENDON
    for k, what in enumerate(("length", "rate")):
        for leg in LEGS:
            for j in range(6):
                spec.add_sensor(
                    name=f"{leg}_{what}{j}",
                    type=kind[k],
                    objtype=obj,
                    objname=f"{leg}_slide{j}" if closed else f"{leg}_strut{j}",
                )
    spec.add_sensor(name="imu_quat", type=S.mjSENS_FRAMEQUAT, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")
    spec.add_sensor(name="imu_gyro", type=S.mjSENS_GYRO, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")
    spec.add_sensor(name="imu_acc", type=S.mjSENS_ACCELEROMETER, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")
    spec.add_sensor(name="trunk_pos", type=S.mjSENS_FRAMEPOS, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")
    spec.add_sensor(name="trunk_vel", type=S.mjSENS_FRAMELINVEL, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="imu")


def layout(m: mujoco.MjModel) -> Layout:
    """The `Layout` of a model compiled from `build_spec`: actuator, sensor, joint, body and geom ids
    looked up by name (each force address past its contact sensor's 'found' entry; rod bodies only for closed legs,
    ``m.neq > 0``)."""

    def ids(kind, names):
        return np.array([mujoco.mj_name2id(m, kind, n) for n in names])

    obj = mujoco.mjtObj

    def sadr(name):
        return int(m.sensor_adr[mujoco.mj_name2id(m, obj.mjOBJ_SENSOR, name)])

    closed = m.neq > 0
    carriers = ids(obj.mjOBJ_JOINT, [f"{leg}_ground" for leg in LEGS])
    return Layout(
        strut_actuators=ids(obj.mjOBJ_ACTUATOR, [f"{leg}_cyl{j}" for leg in LEGS for j in range(6)]),
        wheel_actuators=ids(obj.mjOBJ_ACTUATOR, [f"{leg}_drive" for leg in LEGS]),
        force_adr=np.array([sadr(f"{leg}_force") + 1 for leg in LEGS]),
        length_adr=sadr("LF_length0"),
        rate_adr=sadr("LF_rate0"),
        quat_adr=sadr("imu_quat"),
        gyro_adr=sadr("imu_gyro"),
        acc_adr=sadr("imu_acc"),
        pos_adr=sadr("trunk_pos"),
        linvel_adr=sadr("trunk_vel"),
        carrier_qpos=m.jnt_qposadr[carriers],
        carrier_bodies=ids(obj.mjOBJ_BODY, [f"{leg}_carrier" for leg in LEGS]),
        wheel_bodies=ids(obj.mjOBJ_BODY, [f"{leg}_wheel" for leg in LEGS]),
        wheel_geoms=ids(obj.mjOBJ_GEOM, [f"{leg}_wheel" for leg in LEGS]),
        plate_bodies=ids(obj.mjOBJ_BODY, [f"{leg}_plate" for leg in LEGS]),
        trunk=mujoco.mj_name2id(m, obj.mjOBJ_BODY, "trunk"),
        closure_eqs=np.arange(m.neq),
        rod_bodies=ids(obj.mjOBJ_BODY, [f"{leg}_rod{j}" for leg in LEGS for j in range(6)])
        if closed
        else np.zeros(0, int),
    )


def moving_leg_mass(m: mujoco.MjModel) -> float:
    """Mass [kg] that moves with one foot relative to the trunk: plate, carrier, wheel and the cylinder rods
    (LF's; the legs are alike)."""
    names = ["LF_plate", "LF_carrier", "LF_wheel"] + [f"LF_rod{j}" for j in range(6)]
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in names]
    return float(sum(m.body_mass[i] for i in ids if i >= 0))


def composite_inertia(m: mujoco.MjModel, d: mujoco.MjData) -> np.ndarray:
    """Inertia tensor [kg·m²] of the whole robot about its centre of mass, in the world frame."""
    bodies = range(1, m.nbody)
    mass = m.body_mass[1:]
    com = (mass[:, None] * d.xipos[1:]).sum(0) / mass.sum()
    total = np.zeros((3, 3))
    for b in bodies:
        R = d.ximat[b].reshape(3, 3)
        r = d.xipos[b] - com
        total += R @ np.diag(m.body_inertia[b]) @ R.T + m.body_mass[b] * (r @ r * np.eye(3) - np.outer(r, r))
    return total
