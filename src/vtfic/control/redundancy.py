"""The body monitor: six force sensors, the IMU and the body's equations as one sensor.

Analytical redundancy in the style of flight controllers.  Each period, for one robot:

1. **Body equations.**  With the accelerometer's specific force f = (f_x, f_y, f_z)
   in body axes (≈ (0, 0, g) at rest), the gyro rates β̇, α̇, and each foot's
   acceleration relative to the body ü_i (from its measured velocity), a robot of
   mass m whose feet carry a moving mass m_l each, with its wheel contacts h below
   its centre of mass, obeys::

       Σ F_i       = m·f_z + m_l·Σ ü_i
       Σ x_i·F_i   = I_β·β̈ − h·m·f_x + m_l·Σ x_i·ü_i
       Σ y_i·F_i   = I_α·α̈ − h·m·f_y + m_l·Σ y_i·ü_i

   F_i is the contact force's body-z component (what the leg measures); the
   horizontal contact forces, whose sum m·(f_x, f_y) the accelerometer gives, act
   h below the centre of mass (r_i = (x_i, y_i, −h), M = Σ r_i × F_i, nose-up
   pitch = −rotation about y).  On the reduced plant m_l = 0 and f_x = f_y = 0.

   Every term is low-passed by one first-order filter at ``filter_hz`` (β̈ and α̈ are
   the filter's derivative of the rates, ``a·(ω − ω_f)/T``, so no raw difference is
   taken).  That derivative is centred half a period back, so the moment equations
   take the mid-period forces ½(F_k + F_k−1).  The three residuals
   ``e = b − Σ a_i·F_i`` with a_i = (1, x_i, y_i) lose what sampling can explain —
   ``sampling_slack`` times the filtered Σ |a_i|·|ΔF_i| per period: a force that
   jumps within a period (a touchdown, a kink) reaches the rates' difference
   quotient only in part — and are then divided by their noise levels σ (peak residuals of fault-free motion on the
   plant, ``RedundancyParams``).  A bias δ on leg i moves them along −W·a_i·δ.
2. **The IMU against itself.**  Each angle is compared with the integral of its own
   gyro rate, pulled towards the angle with time constant ``attitude_leak_time``:
   a step or a drift of the angle that the rate does not show leaves a residual.
3. **Detection.**  A two-sided CUSUM per normalised residual r:
   ``g⁺ ← max(0, g⁺ + r − ν)``, ``g⁻ ← max(0, g⁻ − r − ν)``; alarm at g > h
   (ν = ``cusum_drift``, h = ``cusum_threshold``).  A constant residual below ν
   noise levels never alarms; one of c > ν alarms after about h/(c − ν) periods.
4. **Isolation.**  The residual is projected onto the parity space left once the
   legs already judged wrong (set U) are fitted out.  Each candidate — a leg
   outside U, or the accelerometer, signature (1, 0, 0) — is fitted to it; the best
   is named when its misfit is below ``isolation_ratio`` of the next one's, and
   when it is also the one so named with the sampling slack left in the residual
   (the slack can take a whole component: a middle leg's force stepping within a
   period leaves a heave-only residual, the accelerometer's signature); an
   alarm waits up to ``isolation_time`` for that (the filtered residual turns into
   the fault's direction over a few filter time constants), the readings still in
   use.  An alarm of the IMU's own residuals names the IMU.  An alarm that no
   candidate explains in time leaves every leg in IC until it has stayed quiet for
   the recovery time.
5. **Estimates.**  A reading fallen to no contact in one period while the unfiltered heave
   equation still loads the leg is suspect: the equation's share stands in for it (`_stand_in`)
   until the CUSUM judges it.  A leg in U (judged wrong here, or rejected by the supervisor:
   stuck, dead, lost) gets its force from the equations and the other legs, by
   weighted least squares: with one leg from the heave equation alone (exact and
   instantaneous), with two from the heave and the filtered moment equations.
   With more than two the equations no longer determine them.
6. **Recovery.**  A leg leaves U once its reading has agreed with its estimate
   (|filtered difference| < ν·σ_heave) for the supervisor's recovery time; the IMU
   once its angles agree for as long with the gyro's own integral since it was
   judged wrong (and, if its accelerometer was named, once the heave equation
   holds again).
7. **Attitude envelope** (held while the IMU is judged wrong: every leg runs IC's law then, and
   the legs' plane standing in for the angles tilts with the ground).  |angle| > bound, or the
   attitude projected ``horizon`` ahead from its rate and angular acceleration (the largest |angle + rate·t +
   ½·acc·t²| for t ≤ h, the acceleration kept for ``acceleration_horizon``, then
   the rate it reached) beyond the bound, for roll or pitch, puts every leg in IC (the attitude
   controller stays on); it clears after both angles stayed below the recovery
   bound for the recovery time.  The acceleration is the gyro rates' difference
   quotient through a first-order low-pass (``acceleration_filter``).

While the IMU is judged wrong the body residuals are not evaluated (the
accelerometer is part of it) and U's legs cannot be estimated.  The attitude
handed to the controller is then taken from the leg kinematics: the plane
through the feet (relative to the ground under them), through the gyro's
integral — that plane anchors the integral with the time constant
``attitude_leak_time`` in place of the IMU's own angles, so a bump under one
wheel does not tilt the estimate at once.  The gyro's rates are kept: the fault
the IMU residual finds is in the angles.

The monitor is one kernel, which the controller's step calls inside its loop
(`vtfic.control.compiled`).  Its parameters travel as one float vector
(`pack`).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from ..interfaces import GRAVITY, leg_positions
from ..kernels import kernel
from .packing import Derived, Layout, Row, cycles, offsets, zero_blocks
from .params import ControllerParams

#: the filters start from the first sample, whose body accelerations they cannot know: nothing is judged for
#: this many filter time constants
WARMUP_TIME_CONSTANTS = 5.0
#: the residuals, in the order of `MonitorState.res` (normalised by their noise levels)
RESIDUALS = ("heave", "pitch", "roll", "imu_pitch", "imu_roll")
#: what isolation can name besides a leg
ACCELEROMETER = -2
NOBODY = -1


#: the monitor's parameters as the kernel reads them (`.packing`: named slots, generated offsets;
#: ``ctx`` is the number of legs, and the monitor is off unless six)
LAYOUT = Layout(
    "Monitor",
    ControllerParams,
    sections=(),
    derived=(
        Derived("ENABLED", lambda p, n: 1.0 if (p.redundancy.enabled and n == 6) else 0.0),
        Derived("ENVELOPE", lambda p, n: 1.0 if (p.envelope.enabled and n == 6) else 0.0),
        Derived(
            "MASS", lambda p, n: p.redundancy.mass if p.redundancy.mass is not None else 6.0 * p.target_force / GRAVITY
        ),
        Derived("INERTIA_PITCH", lambda p, n: p.redundancy.inertia_pitch),
        Derived("INERTIA_ROLL", lambda p, n: p.redundancy.inertia_roll),
        Derived("ALPHA", lambda p, n: 1.0 - math.exp(-2.0 * math.pi * p.redundancy.filter_hz * p.period)),  # low-pass
        Derived("NOISE_HEAVE", lambda p, n: p.redundancy.noise_heave),
        Derived("NOISE_PITCH", lambda p, n: p.redundancy.noise_pitch),
        Derived("NOISE_ROLL", lambda p, n: p.redundancy.noise_roll),
        Derived("NOISE_ATTITUDE", lambda p, n: p.redundancy.noise_attitude),
        Derived("CUSUM_DRIFT", lambda p, n: p.redundancy.cusum_drift),
        Derived("CUSUM_THRESHOLD", lambda p, n: p.redundancy.cusum_threshold),
        Derived("ISOLATION_RATIO", lambda p, n: p.redundancy.isolation_ratio),
        Derived("ATTITUDE_LEAK_TIME", lambda p, n: p.redundancy.attitude_leak_time),
        Derived("ENV_BOUND", lambda p, n: p.envelope.bound),
        Derived("ENV_RECOVER", lambda p, n: p.envelope.recover_bound),
        Derived("ENV_HORIZON", lambda p, n: p.envelope.horizon),
        Derived("ENV_CYCLES", lambda p, n: cycles(p.envelope.recover_time, p.period)),
        Derived(
            "ENV_ACC_ALPHA",
            lambda p, n: (
                p.period / (p.envelope.acceleration_filter + p.period) if p.envelope.acceleration_filter > 0 else 0.0
            ),
        ),
        Derived("ENV_ACC_HORIZON", lambda p, n: min(p.envelope.acceleration_horizon, p.envelope.horizon)),
        Derived("RECOVERY", lambda p, n: cycles(p.safety.recovery_time, p.period)),
        Derived("RESTART_GAP", lambda p, n: p.safety.hold_cycles),
        Derived("NO_CONTACT", lambda p, n: p.safety.stuck_min_force),
        Derived("DEAD_SHARE", lambda p, n: p.redundancy.dead_share if p.redundancy.dead_share is not None else -1.0),
        Derived("FORCE_MAX", lambda p, n: p.safety.force_max),
        Derived("PERIOD", lambda p, n: p.period),
        Derived("LEG_MASS", lambda p, n: p.redundancy.leg_mass),
        Derived("CONTACT_DEPTH", lambda p, n: p.redundancy.contact_depth),
        Derived("SAMPLING_SLACK", lambda p, n: p.redundancy.sampling_slack),
        Derived("ISO_CYCLES", lambda p, n: cycles(p.redundancy.isolation_time, p.period)),
        Derived(
            "WARMUP",
            lambda p, n: math.ceil(WARMUP_TIME_CONSTANTS / (2.0 * math.pi * p.redundancy.filter_hz * p.period)),
        ),
        Derived("LEG_X", lambda p, n: leg_positions(p.geometry.spacing)[0] if n == 6 else np.zeros(6), 6),  # [m]
        Derived("LEG_Y", lambda p, n: leg_positions(p.geometry.spacing)[1] if n == 6 else np.zeros(6), 6),
    ),
)
RP = LAYOUT.F  # the offsets into the monitor's vector
N_R = LAYOUT.sizes[0]


def pack(params: ControllerParams, n_legs: int) -> np.ndarray:
    """The monitor's parameters as the kernel reads them (off unless six legs)."""
    return LAYOUT.pack(params, n_legs)[0]


def detectable_bias(params: ControllerParams, leg: int) -> float:
    """The smallest constant force bias [N] on ``leg`` that the CUSUM alarms on (noise-free).

    A bias δ settles the normalised residuals at δ·(1/σ_h, x_i/σ_β, y_i/σ_α); the
    CUSUM accumulates only a component above ν, so δ_min = ν / max_k |W_k·a_ik|.
    """
    rd = params.redundancy
    x, y = leg_positions(params.geometry.spacing)
    gain = max(1.0 / rd.noise_heave, abs(x[leg]) / rd.noise_pitch, abs(y[leg]) / rd.noise_roll)
    return rd.cusum_drift / gain


class _MonitorBlocks(NamedTuple):
    """The monitor's state as the kernels take it: six blocks of named rows and the CUSUM sums (a call from
    Python unboxes each array apiece; `vtfic.control.packing.Row`)."""

    leg_f: np.ndarray  # (B, len(MLF), n) float
    leg_b: np.ndarray  # (B, len(MLB), n) bool
    leg_i: np.ndarray  # (B, len(MLI), n) int64
    robot_f: np.ndarray  # (B, rows) float (packing.block_size)
    robot_b: np.ndarray  # (B, len(MRB)) bool
    robot_i: np.ndarray  # (B, rows) int64 (packing.block_size)
    g: np.ndarray  # (B, 5, 2) CUSUM sums (+, −) per residual


class MonitorState(_MonitorBlocks):
    """The monitor's state for a batch of B robots of n legs: each row a named view into its block."""

    __slots__ = ()
    started = Row("robot_b")  # (B,) bool: the filters hold a first sample
    lf = Row("leg_f")  # (B, n) low-passed leg forces [N] (heave equation)
    lfm = Row("leg_f")  # (B, n) low-passed mid-period leg forces ½(F_k + F_k−1) [N] (moment equations)
    prev_force = Row("leg_f")  # (B, n) last readings [N]
    lv = Row("leg_f")  # (B, n) low-passed foot velocities relative to the body [m/s]
    lu = Row("robot_f", 3)  # (B, 3) low-passed Σ |a_i|·|ΔF_i| per period, per equation [N, N·m, N·m]
    prev_vel = Row("leg_f")  # (B, n) last foot velocities [m/s]
    lb = Row("robot_f", 3)  # (B, 3) low-passed m·f [N] (body axes)
    wf = Row("robot_f", 2)  # (B, 2) low-passed gyro rates (pitch, roll) [rad/s]
    prev_rate = Row("robot_f", 2)  # (B, 2) last gyro rates [rad/s]
    att_int = Row("robot_f", 2)  # (B, 2) gyro-integrated attitude [rad]
    res = Row("robot_f", 5)  # (B, 5) the latest normalised residuals (RESIDUALS)
    wrong = Row("leg_b")  # (B, n) bool: reading judged wrong by the residuals
    suspect = Row("leg_b")  # (B, n) bool: reading fell to no contact while the heave equation still loads the leg
    dev = Row("leg_f")  # (B, n) low-passed reading − estimate of the legs in U [N]
    good = Row("leg_i")  # (B, n) periods a wrong leg's reading has agreed with its estimate
    last_est = Row("leg_f")  # (B, n) the last estimates [N]
    imu = Row("robot_b")  # (B,) bool: the IMU judged wrong
    imu_good = Row("robot_i")  # (B,) int
    imu_kind = Row("robot_i")  # (B,) int: what was judged wrong — 1 its angles, 2 its accelerometer (0: nothing)
    imu_ref = Row("robot_f", 2)  # (B, 2) the gyro's own integral since the IMU was judged wrong [rad]
    alarm = Row("robot_b")  # (B,) bool: an alarm no candidate explained
    alarm_good = Row("robot_i")  # (B,) int
    env = Row("robot_b")  # (B,) bool: the attitude envelope holds every leg in IC
    env_quiet = Row("robot_i")  # (B,) int
    env_age = Row("robot_i")  # (B,) int: periods the envelope's acceleration filter has run
    env_rate = Row("robot_f", 2)  # (B, 2) the last gyro rates the envelope saw (pitch, roll) [rad/s]
    env_acc = Row("robot_f", 2)  # (B, 2) low-passed angular accelerations (pitch, roll) [rad/s²]
    counts = Row("robot_i", 3)  # (B, 3) int: detections (alarms), envelope activations, legs named
    estimable = Row("robot_b")  # (B,) bool: the last usable period's verdict (stands while samples are unusable)
    peak = Row("robot_f", 5)  # (B, 5) the largest |normalised residual| so far (calibration, false-alarm margin)
    age = Row("robot_i")  # (B,) int: usable periods seen
    pending = Row("robot_i")  # (B,) int: periods an alarm has waited for a candidate to stand out (0: none)
    gap = Row("robot_i")  # (B,) int: periods since the last sample the equations used (lost, stale, NaN)


MLF, MLB, MLI = (
    offsets(MonitorState, block, name) for block, name in (("leg_f", "MLF"), ("leg_b", "MLB"), ("leg_i", "MLI"))
)
MRF, MRB, MRI = (
    offsets(MonitorState, block, name) for block, name in (("robot_f", "MRF"), ("robot_b", "MRB"), ("robot_i", "MRI"))
)


COUNTS = ("detections", "envelope", "isolated")


def init_state(B: int, n: int) -> MonitorState:
    """The monitor's state before a run's first period for B robots of n legs: every filter, CUSUM, counter and
    flag at zero (not started, nothing judged wrong)."""

    return MonitorState(
        **zero_blocks(MonitorState, B, n),
        g=np.zeros((B, 5, 2)),
    )


def copy(s: MonitorState) -> MonitorState:
    """An independent copy of ``s`` (every array copied)."""
    return MonitorState(*(a.copy() for a in s))


def summary(s: MonitorState) -> dict:
    """The run's monitor counters (summed over a batch) and its peak residuals [noise levels]."""
    out: dict[str, Any] = {k: int(s.counts[:, i].sum()) for i, k in enumerate(COUNTS)}
    out["peak_residuals"] = {k: round(float(s.peak[:, i].max()), 4) for i, k in enumerate(RESIDUALS)}
    return out


# -- the kernel ----------------------------------------------------------------------------------------------
@kernel
def _project(G, nu, v, out):
    """``out`` = v minus its least-squares fit by the first ``nu`` columns of G (3 × 2), nu ≤ 2."""
    for k in range(3):
        out[k] = v[k]
    if nu == 1:
        gg = G[0, 0] * G[0, 0] + G[1, 0] * G[1, 0] + G[2, 0] * G[2, 0]
        if gg > 0.0:
            c = (G[0, 0] * v[0] + G[1, 0] * v[1] + G[2, 0] * v[2]) / gg
            for k in range(3):
                out[k] = v[k] - c * G[k, 0]
    elif nu == 2:
        c0, c1 = _solve2(G, v)
        for k in range(3):
            out[k] = v[k] - c0 * G[k, 0] - c1 * G[k, 1]


@kernel
def _solve2(G, v):
    """Least-squares coefficients of v on the two columns of G (0, 0 where they are parallel)."""
    a00 = G[0, 0] * G[0, 0] + G[1, 0] * G[1, 0] + G[2, 0] * G[2, 0]
    a01 = G[0, 0] * G[0, 1] + G[1, 0] * G[1, 1] + G[2, 0] * G[2, 1]
    a11 = G[0, 1] * G[0, 1] + G[1, 1] * G[1, 1] + G[2, 1] * G[2, 1]
    b0 = G[0, 0] * v[0] + G[1, 0] * v[1] + G[2, 0] * v[2]
    b1 = G[0, 1] * v[0] + G[1, 1] * v[1] + G[2, 1] * v[2]
    det = a00 * a11 - a01 * a01
    if abs(det) <= 1e-12 * (a00 * a11 + 1e-300):
        return 0.0, 0.0
    return (a11 * b0 - a01 * b1) / det, (a00 * b1 - a01 * b0) / det


@kernel
def monitor(rp, s, b, force, rel, vel, body, usable, lost, est):
    """One period of robot ``b``; returns whether the legs in U can be estimated.

    ``force`` (n,): the supervisor-checked readings [N]; ``rel``, ``vel`` (n,): foot
    heights [m] and velocities [m/s] relative to the body; ``body`` (8,): z, pitch, roll, pitch rate, roll rate,
    f_x, f_y, f_z — its angles and rates are replaced by the kinematic ones while the IMU is
    judged wrong; ``usable``: a fresh sample with a good body measurement;
    ``lost`` (n,) bool: readings the supervisor rejects.  ``est`` (n,) receives
    the force each leg should use: its reading, or for a leg in U its estimate.
    """
    fresh = usable and math.isfinite(body[5] + body[6] + body[7])
    if fresh and s.robot_i[b, MRI.GAP] > rp[RP.RESTART_GAP]:
        _restart(s, b)
    ok = _equations(rp, s, b, force, rel, vel, body, fresh, lost, est)
    s.robot_i[b, MRI.GAP] = 0 if fresh else s.robot_i[b, MRI.GAP] + 1
    # the envelope needs the angles only, not the accelerometer; while the IMU is judged wrong every leg runs
    # IC's law already, and the legs' plane that stands in for the angles tilts with the ground under them
    if s.robot_b[b, MRB.IMU]:
        s.robot_i[b, MRI.ENV_AGE] = 0  # its acceleration filter starts afresh once the IMU is good again
    elif usable and rp[RP.ENVELOPE] != 0.0:
        _envelope(rp, s, b, body)
    return ok


@kernel
def _restart(s, b):
    """After a gap longer than the supervisor's hold budget (an IMU outage), the filters hold the body as it
    was before it: they start again from the next sample, with the start's warm-up, as at a run's start.  (Kept,
    the first sample after an outage read as a step of every rate and angle: after a 0.3 s IMU NaN on the
    upslope its roll residual reached 212 noise levels, the IMU was judged wrong against a stale integral,
    and the robot stayed in IC to the end of the run.)  A judgement of the IMU stands."""
    s.robot_b[b, MRB.STARTED] = False
    s.robot_i[b, MRI.AGE], s.robot_i[b, MRI.ENV_AGE], s.robot_i[b, MRI.PENDING] = 0, 0, 0
    s.robot_i[b, MRI.GAP] = 0
    for k in range(5):
        s.g[b, k, 0], s.g[b, k, 1] = 0.0, 0.0


@kernel
def _equations(rp, s, b, force, rel, vel, body, fresh, lost, est):
    """Steps 1–6 of the module docstring (`monitor`'s arguments; ``fresh``: usable, with a finite
    accelerometer)."""
    n = force.shape[0]
    for j in range(n):
        est[j] = force[j]
    if rp[RP.ENABLED] == 0.0:
        return False
    nu = 0
    for j in range(n):
        if s.leg_b[b, MLB.WRONG, j] or lost[j]:
            nu += 1
    if not fresh:
        # nothing new to judge: the last estimates stand in
        for j in range(n):
            if s.leg_b[b, MLB.WRONG, j] or lost[j]:
                est[j] = s.leg_f[b, MLF.LAST_EST, j]
        return s.robot_b[b, MRB.ESTIMABLE]
    # the time since the last sample used, and the filter's gain over it: a lost packet's period is bridged (the
    # rates' integral and difference quotients over one period where two had passed gave a false alarm at 20 %
    # packet loss)
    steps = s.robot_i[b, MRI.GAP] + 1
    T, a = rp[RP.PERIOD] * steps, 1.0 - (1.0 - rp[RP.ALPHA]) ** steps
    m, sh, sp, sr, sa = rp[RP.MASS], rp[RP.NOISE_HEAVE], rp[RP.NOISE_PITCH], rp[RP.NOISE_ROLL], rp[RP.NOISE_ATTITUDE]
    nu_d, h = rp[RP.CUSUM_DRIFT], rp[RP.CUSUM_THRESHOLD]
    recovery = int(rp[RP.RECOVERY])
    # the plane through the feet: −rel_i = c + x_i·sinβ + y_i·sinα (Σx = Σy = Σxy = 0 on the hexagon)
    sxx, syy, sxr, syr = 0.0, 0.0, 0.0, 0.0
    for j in range(n):
        x, y = rp[RP.LEG_X + j], rp[RP.LEG_Y + j]
        sxx += x * x
        syy += y * y
        sxr -= x * rel[j]
        syr -= y * rel[j]
    kin_p = math.asin(min(max(sxr / sxx, -1.0), 1.0))
    kin_r = math.asin(min(max(syr / syy, -1.0), 1.0))
    if not s.robot_b[b, MRB.STARTED]:  # the first sample starts every filter: each residual starts at zero
        s.robot_b[b, MRB.STARTED] = True
        for j in range(n):
            s.leg_f[b, MLF.LF, j], s.leg_f[b, MLF.LFM, j], s.leg_f[b, MLF.PREV_FORCE, j] = force[j], force[j], force[j]
            s.leg_f[b, MLF.LV, j], s.leg_f[b, MLF.PREV_VEL, j] = vel[j], vel[j]
        for k in range(3):
            s.robot_f[b, MRF.LB + k] = m * body[5 + k]
        for k in range(2):
            s.robot_f[b, MRF.WF + k] = body[3 + k]
            s.robot_f[b, MRF.PREV_RATE + k] = body[3 + k]
            if s.robot_b[b, MRB.IMU]:  # a restart while the IMU is judged wrong: the legs' plane, not its angles
                s.robot_f[b, MRF.ATT_INT + k] = kin_p if k == 0 else kin_r
                s.robot_f[b, MRF.IMU_REF + k] = s.robot_f[b, MRF.ATT_INT + k]
            else:
                s.robot_f[b, MRF.ATT_INT + k] = body[1 + k]
    kin = (kin_p, kin_r)
    # -- the IMU against its own rates
    imu_ok = True  # recovery: the angles agree with the gyro's own integral since the judgement
    for k in range(2):
        step = 0.5 * T * (body[3 + k] + s.robot_f[b, MRF.PREV_RATE + k])
        s.robot_f[b, MRF.ATT_INT + k] += step
        s.robot_f[b, MRF.IMU_REF + k] += step
        toward = kin[k] if s.robot_b[b, MRB.IMU] else body[1 + k]  # a wrong IMU angle no longer anchors the integral
        s.robot_f[b, MRF.ATT_INT + k] += (T / rp[RP.ATTITUDE_LEAK_TIME]) * (toward - s.robot_f[b, MRF.ATT_INT + k])
        s.robot_f[b, MRF.RES + (3 + k)] = (body[1 + k] - s.robot_f[b, MRF.ATT_INT + k]) / sa
        imu_ok = imu_ok and abs(body[1 + k] - s.robot_f[b, MRF.IMU_REF + k]) / sa < nu_d
    # -- the body equations, filtered
    ml = rp[RP.LEG_MASS]
    leg_h, leg_p, leg_r = 0.0, 0.0, 0.0  # the feet's moving mass: m_l·Σ ü, m_l·Σ x·ü, m_l·Σ y·ü (filtered)
    leg_now = 0.0  # m_l·Σ ü over the last period (the instantaneous estimate's)
    for j in range(n):  # the rates' difference quotient is centred half a period back: so are the moments' forces
        s.leg_f[b, MLF.LF, j] += a * (force[j] - s.leg_f[b, MLF.LF, j])
        s.leg_f[b, MLF.LFM, j] += a * (0.5 * (force[j] + s.leg_f[b, MLF.PREV_FORCE, j]) - s.leg_f[b, MLF.LFM, j])
        acc = ml * a * (vel[j] - s.leg_f[b, MLF.LV, j]) / T
        s.leg_f[b, MLF.LV, j] += a * (vel[j] - s.leg_f[b, MLF.LV, j])
        leg_now += ml * (vel[j] - s.leg_f[b, MLF.PREV_VEL, j]) / T
        s.leg_f[b, MLF.PREV_VEL, j] = vel[j]
        leg_h += acc
        leg_p += rp[RP.LEG_X + j] * acc
        leg_r += rp[RP.LEG_Y + j] * acc
    for k in range(3):
        s.robot_f[b, MRF.LB + k] += a * (m * body[5 + k] - s.robot_f[b, MRF.LB + k])
    h_c = rp[RP.CONTACT_DEPTH]
    dp = a * (body[3] - s.robot_f[b, MRF.WF + 0]) / T
    dr = a * (body[4] - s.robot_f[b, MRF.WF + 1]) / T
    s.robot_f[b, MRF.WF + 0] += a * (body[3] - s.robot_f[b, MRF.WF + 0])
    s.robot_f[b, MRF.WF + 1] += a * (body[4] - s.robot_f[b, MRF.WF + 1])
    e = np.empty(3)
    e[0] = s.robot_f[b, MRF.LB + 2] + leg_h
    e[1] = rp[RP.INERTIA_PITCH] * dp - h_c * s.robot_f[b, MRF.LB + 0] + leg_p
    e[2] = rp[RP.INERTIA_ROLL] * dr - h_c * s.robot_f[b, MRF.LB + 1] + leg_r
    G = np.zeros((3, 2))
    cols = np.empty(2, dtype=np.int64)
    c = 0
    for j in range(n):
        x, y = rp[RP.LEG_X + j], rp[RP.LEG_Y + j]
        if s.leg_b[b, MLB.WRONG, j] or lost[j]:
            if c < 2:
                G[0, c], G[1, c], G[2, c] = 1.0 / sh, x / sp, y / sr
                cols[c] = j
            c += 1
        else:
            e[0] -= s.leg_f[b, MLF.LF, j]
            e[1] -= x * s.leg_f[b, MLF.LFM, j]
            e[2] -= y * s.leg_f[b, MLF.LFM, j]
    # what sampling can explain: within a period a force may change by |ΔF|, which the rates' difference
    # quotient sees only in part (a touchdown, a kink); that share of the filtered change is not evidence
    du0, du1, du2 = 0.0, 0.0, 0.0
    dropped, drops = NOBODY, 0  # a reading fallen to no contact in this period
    for j in range(n):
        if not (s.leg_b[b, MLB.WRONG, j] or lost[j]):
            if force[j] <= rp[RP.NO_CONTACT] < s.leg_f[b, MLF.PREV_FORCE, j]:
                dropped, drops = j, drops + 1
            step = abs(force[j] - s.leg_f[b, MLF.PREV_FORCE, j])
            du0 += step
            du1 += abs(rp[RP.LEG_X + j]) * step
            du2 += abs(rp[RP.LEG_Y + j]) * step
        s.leg_f[b, MLF.PREV_FORCE, j] = force[j]
    s.robot_f[b, MRF.LU + 0] += a * (du0 - s.robot_f[b, MRF.LU + 0])
    s.robot_f[b, MRF.LU + 1] += a * (du1 - s.robot_f[b, MRF.LU + 1])
    s.robot_f[b, MRF.LU + 2] += a * (du2 - s.robot_f[b, MRF.LU + 2])
    # the residual with what sampling can explain still in it: isolation's second look
    full0, full1, full2 = e[0] / sh, e[1] / sp, e[2] / sr
    for k in range(3):
        slack = rp[RP.SAMPLING_SLACK] * s.robot_f[b, MRF.LU + k]
        e[k] = math.copysign(max(abs(e[k]) - slack, 0.0), e[k])
    e[0], e[1], e[2] = e[0] / sh, e[1] / sp, e[2] / sr
    rho = np.empty(3)
    _project(G, min(nu, 2), e, rho)
    if s.robot_b[b, MRB.IMU]:  # an accelerometer judged wrong recovers once the heave equation holds again
        if s.robot_i[b, MRI.IMU_KIND] == 2:
            imu_ok = imu_ok and nu == 0 and abs(e[0]) < nu_d
        s.robot_i[b, MRI.IMU_GOOD] = s.robot_i[b, MRI.IMU_GOOD] + 1 if imu_ok else 0
        if s.robot_i[b, MRI.IMU_GOOD] >= recovery:
            s.robot_b[b, MRB.IMU], s.robot_i[b, MRI.IMU_GOOD], s.robot_i[b, MRI.IMU_KIND] = False, 0, 0
            s.robot_f[b, MRF.ATT_INT + 0], s.robot_f[b, MRF.ATT_INT + 1] = body[1], body[2]
    s.robot_i[b, MRI.AGE] += 1
    warm = s.robot_i[b, MRI.AGE] > rp[RP.WARMUP]
    judge = (not s.robot_b[b, MRB.IMU]) and nu <= 2 and warm
    for k in range(3):
        s.robot_f[b, MRF.RES + k] = rho[k] if judge else 0.0
    # -- CUSUM, then isolation
    body_alarm, imu_alarm = False, False
    for k in range(5):
        if (k < 3 and not judge) or (k >= 3 and (s.robot_b[b, MRB.IMU] or not warm)):
            s.g[b, k, 0], s.g[b, k, 1] = 0.0, 0.0
            continue
        r = s.robot_f[b, MRF.RES + k]
        s.robot_f[b, MRF.PEAK + k] = max(s.robot_f[b, MRF.PEAK + k], abs(r))
        s.g[b, k, 0] = max(0.0, s.g[b, k, 0] + r - nu_d)
        s.g[b, k, 1] = max(0.0, s.g[b, k, 1] - r - nu_d)
        if s.g[b, k, 0] > h or s.g[b, k, 1] > h:
            if k < 3:
                body_alarm = True
            else:
                imu_alarm = True
    if (imu_alarm or body_alarm) and s.robot_i[b, MRI.PENDING] == 0:
        s.robot_i[b, MRI.COUNTS + 0] += 1
    named = NOBODY
    if not body_alarm:
        s.robot_i[b, MRI.PENDING] = 0  # the residual fell back before anything stood out: that alarm is over
    if body_alarm and not imu_alarm:
        named = _isolate(rp, s, b, lost, G, min(nu, 2), rho, n)
        if named != NOBODY:
            # the slack may have taken a whole component (a step within a period: the middle leg's roll
            # equals the accelerometer's heave-only signature then): a candidate is named only if it also
            # explains the residual with that part left in
            full = np.empty(3)
            full[0], full[1], full[2] = full0, full1, full2
            _project(G, min(nu, 2), full, full)
            if _isolate(rp, s, b, lost, G, min(nu, 2), full, n) != named:
                named = NOBODY
        # the filtered residual turns into the fault's direction over a few filter time constants:
        # an alarm waits up to isolation_time for one candidate to stand out
        if named == NOBODY and s.robot_i[b, MRI.PENDING] < rp[RP.ISO_CYCLES]:
            s.robot_i[b, MRI.PENDING] += 1
            body_alarm = False
    if imu_alarm or body_alarm:
        s.robot_i[b, MRI.PENDING] = 0
        for k in range(5):
            s.g[b, k, 0], s.g[b, k, 1] = 0.0, 0.0
    if imu_alarm:
        _judge_imu(s, b, 1)
    elif body_alarm:
        if named == ACCELEROMETER:
            _judge_imu(s, b, 2)
        elif named >= 0:
            c = _judge_leg(rp, s, b, named, G, cols, c)
            nu += 1
        else:
            s.robot_b[b, MRB.ALARM] = True
        s.robot_i[b, MRI.ALARM_GOOD] = 0
    elif s.robot_b[b, MRB.ALARM]:
        s.robot_i[b, MRI.ALARM_GOOD] += 1
        if s.robot_i[b, MRI.ALARM_GOOD] >= recovery:
            s.robot_b[b, MRB.ALARM] = False
    # -- estimates of the legs in U: heave instantaneous, moments filtered
    estimable = nu <= 2 and not s.robot_b[b, MRB.IMU]
    heave = m * body[7] + leg_now  # what the six forces sum to, this period [N]
    _stand_in(rp, s, b, force, lost, est, dropped, drops, judge and nu == 0, heave)
    if estimable and nu > 0:
        y0 = heave
        y1 = rp[RP.INERTIA_PITCH] * dp - h_c * s.robot_f[b, MRF.LB + 0] + leg_p
        y2 = rp[RP.INERTIA_ROLL] * dr - h_c * s.robot_f[b, MRF.LB + 1] + leg_r
        scale = abs(y0)  # of the heave equation's terms [N]: what its round-off is relative to
        for j in range(n):
            if not (s.leg_b[b, MLB.WRONG, j] or lost[j]):
                x, y = rp[RP.LEG_X + j], rp[RP.LEG_Y + j]
                y0 -= force[j]
                scale += abs(force[j])
                y1 -= x * s.leg_f[b, MLF.LFM, j]
                y2 -= y * s.leg_f[b, MLF.LFM, j]
        v = np.empty(3)
        v[0], v[1], v[2] = y0 / sh, y1 / sp, y2 / sr
        if nu == 1:
            est[cols[0]] = y0
        else:
            c0, c1 = _solve2(G, v)
            est[cols[0]], est[cols[1]] = c0, c1
        # an airborne leg's estimate is a difference of forces of the robot's weight, zero up to round-off
        # (±1e-13 N); read as a force it flapped the contact flag (q^f: F > 0) and gave FDFE a 53° slope, so
        # an estimate within 1e-9 of the equation's scale is zero
        floor = 1e-9 * scale
        for k in range(nu):
            j = cols[k]
            est[j] = min(max(est[j], 0.0), rp[RP.FORCE_MAX])
            if est[j] <= floor:
                est[j] = 0.0
            s.leg_f[b, MLF.DEV, j] += a * ((force[j] - est[j]) - s.leg_f[b, MLF.DEV, j])
            s.leg_f[b, MLF.LAST_EST, j] = est[j]
            if s.leg_b[b, MLB.WRONG, j]:
                s.leg_i[b, MLI.GOOD, j] = s.leg_i[b, MLI.GOOD, j] + 1 if abs(s.leg_f[b, MLF.DEV, j]) < nu_d * sh else 0
                if s.leg_i[b, MLI.GOOD, j] >= recovery:
                    s.leg_b[b, MLB.WRONG, j], s.leg_i[b, MLI.GOOD, j], s.leg_f[b, MLF.DEV, j] = False, 0, 0.0
    for j in range(n):
        if not (s.leg_b[b, MLB.WRONG, j] or lost[j]):
            s.leg_f[b, MLF.DEV, j] = 0.0
    for k in range(2):
        s.robot_f[b, MRF.PREV_RATE + k] = body[3 + k]
    s.robot_b[b, MRB.ESTIMABLE] = estimable
    # -- while the IMU's angles are wrong the attitude is the gyro's integral, anchored to the legs' plane
    if s.robot_b[b, MRB.IMU]:
        body[1], body[2] = s.robot_f[b, MRF.ATT_INT + 0], s.robot_f[b, MRF.ATT_INT + 1]
    return estimable


@kernel
def _stand_in(rp, s, b, force, lost, est, dropped, drops, able, heave):
    """A reading that fell to no contact (``dropped``, the only one this period) while the heave equation,
    unfiltered, still puts more than ``dead_share`` of a leg's share of the weight on the leg is suspect: the
    equation's share stands in for it (``est``) for as long as both hold; the CUSUM judges the reading meanwhile.
    A dead sensor is bridged from its first period, where the CUSUM of the filtered residual takes 19 ms on
    MuJoCo's 3 Hz filter (the leg's law, reading 0 N, asked for 6 kN and pressed the wheel to 1.3 kN); a wheel
    that really lifts leaves the equation ≈ 0 on it; one that bounces for a period on MuJoCo's soft ground
    (the contact force 0 N for 1 ms, the wheel's 8 kg on the slide spring still pressing the leg) reads its
    load again at once.  ``able``: the equations are judged this period and no leg is in U; ``heave``
    [N]: m·f_z + m_l·Σü, what the six forces sum to."""
    if rp[RP.DEAD_SHARE] <= 0.0:  # off: nothing is ever suspect
        return
    n = force.shape[0]
    for j in range(n):
        if s.leg_b[b, MLB.SUSPECT, j] and (force[j] > rp[RP.NO_CONTACT] or s.leg_b[b, MLB.WRONG, j] or lost[j]):
            s.leg_b[b, MLB.SUSPECT, j] = False
    if drops == 1 and not (s.leg_b[b, MLB.WRONG, dropped] or lost[dropped]):
        s.leg_b[b, MLB.SUSPECT, dropped] = True
    count, sus = 0, NOBODY
    for j in range(n):
        if s.leg_b[b, MLB.SUSPECT, j]:
            count, sus = count + 1, j
    if count == 0:
        return
    if count > 1 or not able:  # the equation cannot give one leg's share
        for j in range(n):
            s.leg_b[b, MLB.SUSPECT, j] = False
        return
    carried = heave
    for j in range(n):
        if j != sus:
            carried -= force[j]
    if carried > rp[RP.DEAD_SHARE] * rp[RP.MASS] * GRAVITY / n:
        est[sus] = min(carried, rp[RP.FORCE_MAX])
    else:
        s.leg_b[b, MLB.SUSPECT, sus] = False  # the equation agrees: the wheel is off the ground


@kernel
def _judge_leg(rp, s, b, j, G, cols, c):
    """Leg ``j``'s reading judged wrong: into U, its signature the next column of G (two at most are kept);
    returns the count of legs in U with columns."""
    s.leg_b[b, MLB.WRONG, j] = True
    s.leg_i[b, MLI.GOOD, j] = 0
    s.robot_i[b, MRI.COUNTS + 2] += 1
    if c < 2:
        G[0, c] = 1.0 / rp[RP.NOISE_HEAVE]
        G[1, c] = rp[RP.LEG_X + j] / rp[RP.NOISE_PITCH]
        G[2, c] = rp[RP.LEG_Y + j] / rp[RP.NOISE_ROLL]
        cols[c] = j
    return c + 1


@kernel
def _judge_imu(s, b, kind):
    """The IMU judged wrong (``kind`` 1: its angles, 2: its accelerometer); the gyro's own integral starts
    from the attitude held so far, for the recovery test."""
    s.robot_b[b, MRB.IMU], s.robot_i[b, MRI.IMU_GOOD], s.robot_i[b, MRI.IMU_KIND] = True, 0, kind
    s.robot_f[b, MRF.IMU_REF + 0], s.robot_f[b, MRF.IMU_REF + 1] = (
        s.robot_f[b, MRF.ATT_INT + 0],
        s.robot_f[b, MRF.ATT_INT + 1],
    )


@kernel
def _reach(angle, rate, acc, h, h_acc):
    """The largest |angle| over 0 ≤ t ≤ h [rad] of the projection that keeps the angular acceleration for
    ``h_acc`` ≤ h and the rate it reaches after that: angle + rate·t + ½·acc·t² up to h_acc, then a straight
    line.  Its largest value is at an end of a piece, or at the turning point of a braking tilt (so a tilt
    being stopped is not extrapolated through its stop)."""
    at_acc = angle + rate * h_acc + 0.5 * acc * h_acc * h_acc
    far = max(abs(angle), abs(at_acc), abs(at_acc + (rate + acc * h_acc) * (h - h_acc)))
    if acc * rate < 0.0:
        turn = -rate / acc
        if turn < h_acc:
            far = max(far, abs(angle - 0.5 * rate * rate / acc))
    return far


@kernel
def _envelope(rp, s, b, body):
    """Step 7: the attitude envelope on the angles and rates the controller will use, projected ahead."""
    over, under = False, True
    h, h_acc, alpha, T = rp[RP.ENV_HORIZON], rp[RP.ENV_ACC_HORIZON], rp[RP.ENV_ACC_ALPHA], rp[RP.PERIOD]
    # the filter starts from the first rate, so its first time constants are not yet an acceleration
    settled = alpha > 0.0 and s.robot_i[b, MRI.ENV_AGE] * alpha >= WARMUP_TIME_CONSTANTS
    for k in range(2):
        ang, rate = body[1 + k], body[3 + k]
        if alpha > 0.0 and math.isfinite(rate):
            if s.robot_i[b, MRI.ENV_AGE] > 0:
                s.robot_f[b, MRF.ENV_ACC + k] += alpha * (
                    (rate - s.robot_f[b, MRF.ENV_RATE + k]) / T - s.robot_f[b, MRF.ENV_ACC + k]
                )
            s.robot_f[b, MRF.ENV_RATE + k] = rate
        acc = s.robot_f[b, MRF.ENV_ACC + k] if settled else 0.0
        over = over or _reach(ang, rate, acc, h, h_acc) > rp[RP.ENV_BOUND]
        under = under and abs(ang) < rp[RP.ENV_RECOVER]
    s.robot_i[b, MRI.ENV_AGE] += 1
    if over:
        if not s.robot_b[b, MRB.ENV]:
            s.robot_i[b, MRI.COUNTS + 1] += 1
        s.robot_b[b, MRB.ENV], s.robot_i[b, MRI.ENV_QUIET] = True, 0
    elif s.robot_b[b, MRB.ENV]:
        s.robot_i[b, MRI.ENV_QUIET] = s.robot_i[b, MRI.ENV_QUIET] + 1 if under else 0
        if s.robot_i[b, MRI.ENV_QUIET] >= rp[RP.ENV_CYCLES]:
            s.robot_b[b, MRB.ENV], s.robot_i[b, MRI.ENV_QUIET] = False, 0


@kernel
def _isolate(rp, s, b, lost, G, nu, rho, n):
    """The candidate that explains ``rho`` (a leg index, ACCELEROMETER) or NOBODY."""
    if nu >= 2:  # one parity direction left: every signature is parallel to it
        return NOBODY
    rr = rho[0] * rho[0] + rho[1] * rho[1] + rho[2] * rho[2]
    best, second, named = np.inf, np.inf, NOBODY
    w = np.empty(3)
    sig = np.empty(3)
    for cand in range(-1, n):
        if cand == -1:
            w[0], w[1], w[2] = 1.0 / rp[RP.NOISE_HEAVE], 0.0, 0.0
        else:
            if s.leg_b[b, MLB.WRONG, cand] or lost[cand]:
                continue
            w[0] = 1.0 / rp[RP.NOISE_HEAVE]
            w[1] = rp[RP.LEG_X + cand] / rp[RP.NOISE_PITCH]
            w[2] = rp[RP.LEG_Y + cand] / rp[RP.NOISE_ROLL]
        _project(G, nu, w, sig)
        ss = sig[0] * sig[0] + sig[1] * sig[1] + sig[2] * sig[2]
        misfit = rr
        if ss > 1e-12 * (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]):
            proj = rho[0] * sig[0] + rho[1] * sig[1] + rho[2] * sig[2]
            # a misfit below 1e-9 of the residual is a perfect fit: two candidates whose projected
            # signatures are parallel (the accelerometer and LM once RM is in U) both fit to round-off
            # (±5e-13), and round-off must not pick one of them
            misfit = max(rr - proj * proj / ss, 1e-9 * rr)
        if misfit < best:
            second, best = best, misfit
            named = ACCELEROMETER if cand == -1 else cand
        elif misfit < second:
            second = misfit
    if best <= rp[RP.ISOLATION_RATIO] * second:
        return named
    return NOBODY
